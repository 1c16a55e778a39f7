"""The tutorials in ``docs/tutorials`` run as written: each jupytext script is made into a
notebook and executed end to end in a real IPython kernel, at its small size in the default
suite and at its full size in the slow set, and what it says it writes is read back. A
stand-in chat server on 127.0.0.1 (``fake_llm_server``) answers the LLM tutorial."""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

import fake_llm_server as fake
import jupytext
import numpy as np
import pytest
from nbclient import NotebookClient

TUTORIALS = Path(__file__).resolve().parents[1] / "docs" / "tutorials"
SCRIPTS = sorted(TUTORIALS.glob("*.py"))
CELL_SECONDS = 600


def execute(script: Path, cwd: Path, size: str, monkeypatch, server) -> str:
    """Runs the script as a notebook in ``cwd`` at ``size``; returns its printed output."""
    monkeypatch.setenv("RF_GYM_TUTORIAL_SIZE", size)
    monkeypatch.setenv("RF_GYM_TUTORIAL_BASE_URL", server.base_url)
    monkeypatch.setenv("RF_GYM_TUTORIAL_MODEL", "fake-model")
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    notebook = jupytext.read(script)
    NotebookClient(notebook, timeout=CELL_SECONDS, kernel_name="python3",
                   resources={"metadata": {"path": str(cwd)}}).execute()
    return "".join(out.get("text", "") for cell in notebook.cells if cell.cell_type == "code"
                   for out in cell.get("outputs", ()) if out.get("name") == "stdout")


def printed_path(text: str, label: str) -> Path:
    """The absolute path the tutorial printed after ``label: ``."""
    match = re.search(rf"^{label}: (/\S+)", text, flags=re.M)
    assert match, f"no '{label}: PATH' line in:\n{text[-2000:]}"
    return Path(match.group(1))


def check_first_search(out: str, cwd: Path, server) -> None:
    report = printed_path(out, "report")
    assert report.is_relative_to(cwd) and report.is_file()
    page = report.read_text()
    assert "<svg" in page and "compute_reward" in page
    assert (report.parent / "tree.sqlite").is_file() and "the run's score:" in out


def check_own_searcher(out: str, cwd: Path, server) -> None:
    folder = cwd / "runs" / "tutorials" / "own-searcher"
    assert re.search(r"^\s*#\d+ mutation \(parent \d+", out, flags=re.M)  # its rule acted
    table = (folder / "compare" / "per_task.md").read_text()
    assert "| hill-climber |" in table and "| greedy |" in table
    assert (folder / "compare" / "curves.png").read_bytes()[:4] == b"\x89PNG"
    assert printed_path(out, "report").is_file()


def check_what_a_reward_does(out: str, cwd: Path, server) -> None:
    import av

    video = printed_path(out, "video")
    assert video.is_relative_to(cwd)
    with av.open(str(video)) as container:
        frames = [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
    said = int(re.search(r"\((\d+) frames, 640x240\)", out).group(1))
    assert len(frames) == said >= 2 and frames[0].shape[:2] == (240, 640)
    assert not np.array_equal(frames[0], frames[-1])  # the rollouts move


def check_local_llm_server(out: str, cwd: Path, server) -> None:
    bodies = list(server.requests)
    assert bodies and all(body["model"] == "fake-model" for body in bodies)
    assert len(bodies) >= 3  # the hello, then one request per reward
    assert fake.GOOD_CODE.strip() in out and printed_path(out, "report").is_file()


CHECKS: dict[str, Callable[[str, Path, object], None]] = {
    "01_first_search": check_first_search,
    "02_your_own_searcher": check_own_searcher,
    "03_what_a_reward_does": check_what_a_reward_does,
    "04_local_llm_server": check_local_llm_server,
}
"""What each tutorial writes, read back after it ran."""


def run_and_check(script: Path, size: str, tmp_path: Path, monkeypatch) -> None:
    assert script.stem in CHECKS, f"name what {script.name} writes in CHECKS"
    with fake.FakeLLMServer() as server:
        out = execute(script, tmp_path, size, monkeypatch, server)
        CHECKS[script.stem](out, tmp_path, server)


def versionless(text: str) -> list[str]:
    return [line for line in text.splitlines() if "_version:" not in line]


def test_the_tutorials_are_paired_scripts_with_a_size_and_an_index():
    """Each is a percent-format script paired with a notebook, which gives the same script
    back; its first code cell takes its size from ``RF_GYM_TUTORIAL_SIZE``, and the index
    names it."""
    assert len(SCRIPTS) >= 4
    index = (TUTORIALS / "README.md").read_text()
    for script in SCRIPTS:
        notebook = jupytext.read(script)
        back = jupytext.writes(jupytext.reads(jupytext.writes(notebook, "ipynb"), "ipynb"),
                               "py:percent")
        assert versionless(back) == versionless(script.read_text()), script.name
        assert notebook.metadata["jupytext"]["formats"] == "ipynb,py:percent"
        code = [c for c in notebook.cells if c.cell_type == "code"]
        assert "parameters" in code[0].metadata.get("tags", [])
        assert 'os.environ.get("RF_GYM_TUTORIAL_SIZE", "full")' in code[0].source
        assert notebook.cells[0].cell_type == "markdown"
        assert f"({script.name})" in index, script.name


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.stem)
def test_the_tutorial_runs_at_its_small_size(script, tmp_path, monkeypatch):
    run_and_check(script, "small", tmp_path, monkeypatch)


@pytest.mark.slow
@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.stem)
def test_the_tutorial_runs_at_its_full_size(script, tmp_path, monkeypatch):
    run_and_check(script, "full", tmp_path, monkeypatch)
