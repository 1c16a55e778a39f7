"""The code style gate: ruff, the small-files rule (no module over ~400 lines), and result
pages that are generated from their JSON."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MAX_LINES = 400


@pytest.mark.skipif(shutil.which("ruff") is None, reason="ruff is in the dev extra")
def test_ruff_is_clean():
    result = subprocess.run(["ruff", "check", str(ROOT)], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout


def test_no_module_is_too_long():
    long = {str(p.relative_to(ROOT)): n for p in ROOT.glob("[!.]*/**/*.py")
            if ".venv" not in p.parts and (n := len(p.read_text().splitlines())) > MAX_LINES}
    assert not long, f"split these modules: {long}"


def test_result_pages_are_what_their_json_gives():
    """``docs/*.md`` result pages are generated (``python docs/generate.py``), never edited."""
    result = subprocess.run([sys.executable, str(ROOT / "docs" / "generate.py"), "--check"],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr


README_MAX_LINES = 300


def test_the_readme_is_a_short_guide_whose_test_command_ci_runs():
    """The README stays a user's guide (measured results live in ``docs/``), its links to
    files in the repository resolve, and ``.ci/run`` runs exactly its test command."""
    readme = (ROOT / "README.md").read_text()
    assert len(readme.splitlines()) <= README_MAX_LINES
    commands = re.findall(r"```bash\n(.+?)\n```", readme)
    assert commands[0].endswith("rf-gym run --task cartpole-swingup --agent mcts --budget 12 "
                                "--seed 0 --run-dir runs/demo")
    assert commands[1].endswith("python -m pytest -q")
    assert commands[1] in (ROOT / ".ci" / "run").read_text().splitlines()
    links = re.findall(r"\]\(((?!https?:)[^)#]+)\)", readme)
    missing = [link for link in links if not (ROOT / link).exists()]
    assert links and not missing, missing
