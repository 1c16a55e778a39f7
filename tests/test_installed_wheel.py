"""The package as a user installs it: the wheel and the sdist hold every file of the source
tree's packages, and ``rf-gym`` from the installed wheel, outside the source tree, sends each
paper's own prompts.

The wheel goes into a fresh virtual environment without its dependencies; a ``.pth`` file
there puts this environment's site-packages after its own on ``sys.path``, so the
dependencies import while ``rf_gym`` is the installed copy (``.pth`` files inside an appended
path are not processed, so this environment's editable install of ``rf_gym`` stays out).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tarfile
import zipfile
from pathlib import Path

import fake_llm_server as fake
import pytest

import agents
from envs import make_task
from rf_gym.designers import DesignRequest, prompting
from rf_gym.search.profiles import PROFILES

ROOT = Path(__file__).parents[1]
PACKAGES = ("rf_gym", "envs", "agents")
"""The top-level packages ``setup.cfg`` ships."""
PROMPTS = ROOT / "rf_gym" / "designers" / "prompts"
PAPER_AGENTS = ("mcts", "greedy", "evolutionary")
"""The searchers with a paper, whose ``paper`` profile speaks that paper's prompt set."""
TASK = "cartpole-swingup"
SKIP = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info", "build", "dist")


def package_files() -> set[str]:
    """Every file of the packages in the source tree (bytecode aside), relative to it."""
    return {p.relative_to(ROOT).as_posix() for package in PACKAGES
            for p in (ROOT / package).rglob("*")
            if p.is_file() and "__pycache__" not in p.parts and p.suffix != ".pyc"}


def clean_env(tmp: Path) -> dict[str, str]:
    """The environment of a subprocess that must not see the source tree or a real key."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "OPENAI_API_KEY", "VIRTUAL_ENV")}
    env.update(PYTHONNOUSERSITE="1", MUJOCO_GL="disable",
               RF_GYM_CACHE_DIR=str(tmp / "cache"))
    return env


def run(argv: list[str], cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess:
    result = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True,
                            timeout=300)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-4000:]
    return result


def build(tmp: Path, env: dict[str, str]) -> dict[str, Path]:
    """The sdist and wheel of a copy of the source tree, and the wheel of the unpacked
    sdist, as ``python -m build --no-isolation`` makes them."""
    source, out = tmp / "source", tmp / "dist"
    for package in PACKAGES:
        shutil.copytree(ROOT / package, source / package, ignore=SKIP)
    for path in ROOT.iterdir():
        if path.is_file():
            shutil.copy2(path, source / path.name)
    hooks = "import setuptools.build_meta as b, sys; print(b.{}(sys.argv[1]))"
    sdist = out / run([sys.executable, "-c", hooks.format("build_sdist"), str(out)], source,
                      env).stdout.split()[-1]
    wheel = out / run([sys.executable, "-c", hooks.format("build_wheel"), str(out)], source,
                      env).stdout.split()[-1]
    with tarfile.open(sdist) as archive:
        archive.extractall(tmp / "unpacked", filter="data")
    unpacked, again = tmp / "unpacked" / sdist.name.removesuffix(".tar.gz"), tmp / "again"
    rebuilt = again / run([sys.executable, "-c", hooks.format("build_wheel"), str(again)],
                          unpacked, env).stdout.split()[-1]
    return {"sdist": sdist, "wheel": wheel, "wheel of the sdist": rebuilt}


def archive_files(path: Path) -> set[str]:
    """The package files an sdist or a wheel holds, relative to the source tree's root."""
    if path.suffix == ".whl":
        return {n for n in zipfile.ZipFile(path).namelist() if ".dist-info/" not in n}
    with tarfile.open(path) as archive:
        return {n.split("/", 1)[1] for n in archive.getnames() if "/" in n}


def install(wheel: Path, tmp: Path, env: dict[str, str]) -> Path:
    """A fresh virtual environment with ``wheel`` installed in it (not editable) and this
    environment's site-packages after its own; its ``bin`` folder."""
    venv = tmp / "venv"
    run([sys.executable, "-m", "venv", "--without-pip", str(venv)], tmp, env)
    python = venv / "bin" / "python"
    run([sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps",
         "--no-index", "--quiet", str(wheel)], tmp, env)
    site = run([str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
               tmp, env).stdout.strip()
    ours = {sysconfig.get_path("purelib"), sysconfig.get_path("platlib")}
    (Path(site) / "rf_gym_test_dependencies.pth").write_text("\n".join(sorted(ours)) + "\n")
    return venv / "bin"


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """The built archives, the installed wheel's ``bin`` folder, a working folder outside
    the source tree and the environment to run in."""
    tmp = tmp_path_factory.mktemp("installed_wheel")
    env = clean_env(tmp)
    archives = build(tmp, env)
    work = tmp / "work"
    work.mkdir()
    return archives, install(archives["wheel"], tmp, env), work, env


@pytest.mark.parametrize("kind", ["sdist", "wheel", "wheel of the sdist"])
def test_the_archives_hold_every_file_of_the_packages(installed, kind):
    expected = package_files()
    prompts = {f for f in expected if f.startswith("rf_gym/designers/prompts/")}
    assert prompts == {p.relative_to(ROOT).as_posix() for p in PROMPTS.rglob("*.txt")}
    assert {Path(f).parent.name for f in prompts} >= set(prompting.BORROWED) - {"controlled"}
    missing = expected - archive_files(installed[0][kind])
    assert not missing, f"{kind} lacks {sorted(missing)}"


def test_the_installed_package_is_the_wheels_not_the_source_tree(installed):
    _, bin_dir, work, env = installed
    probe = ("import json, sys, agents, envs, rf_gym; from rf_gym.designers import prompting; "
             "print(json.dumps({'files': [m.__file__ for m in (agents, envs, rf_gym)], "
             "'prompts': str(prompting.PROMPTS), "
             "'editable': [m for m in sys.modules if m.startswith('__editable__')]}))")
    found = json.loads(run([str(bin_dir / "python"), "-c", probe], work, env).stdout)
    venv = str(bin_dir.parent)
    assert all(f.startswith(venv) for f in [*found["files"], found["prompts"]]), found
    assert not found["editable"], found


def first_messages(prompt_set: str) -> list[dict[str, str]]:
    """An init request's messages in ``prompt_set``, rendered from the source tree."""
    request = DesignRequest("init", (), make_task(TASK), 0, profile=PROFILES[prompt_set])
    return prompting.render_messages(request)


def plain_lines(path: Path) -> list[str]:
    """A template's lines without a placeholder."""
    return [line for line in path.read_text(encoding="utf-8").splitlines()
            if line.strip() and "$" not in line]


@pytest.mark.parametrize("agent", PAPER_AGENTS)
def test_the_installed_rf_gym_sends_each_papers_own_prompts(installed, agent):
    """``rf-gym run --profile paper --designer llm`` from the wheel, against a loopback chat
    server: the paper's prompt set reaches the model, word for word, and the controlled
    set's system prompt does not."""
    _, bin_dir, work, env = installed
    prompt_set = PROFILES[agents.paper_profile(agent)].prompts
    assert prompt_set != prompting.CONTROLLED
    with fake.FakeLLMServer() as server:
        run([str(bin_dir / "rf-gym"), "run", "--task", TASK, "--agent", agent, "--budget", "2",
             "--designer", "llm", "--llm.base-url", server.base_url, "--llm.model",
             "fake-model", "--profile", "paper", "--executor", "surrogate",
             "--reeval-seeds", "0", "--no-report", "--no-progress",
             "--run-dir", str(work / agent)], work, env)
        requests = [body["messages"] for body in server.requests]
    assert first_messages(prompt_set) in requests
    systems = [messages[0]["content"] for messages in requests]
    assert all(line in systems[0] for line in plain_lines(PROMPTS / prompt_set / "system.txt"))
    controlled = plain_lines(PROMPTS / "system.txt")[0]
    assert not any(controlled in system for system in systems)
