"""The README's Python snippets run as written (at a smaller budget and frames), so its
guide stays true of the code."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import envs
from rf_gym.reward import compile_reward

README = Path(__file__).resolve().parents[1] / "README.md"
SMALLER = {  # the snippets' sizes, made test-sized; each must be found
    "budget=16,\n               frames_per_candidate=50_000)":
        "budget=2,\n               frames_per_candidate=2048)",
    "slots=8, budget=16)": "slots=2, budget=2, frames_per_candidate=2048)",
}


def snippets() -> list[str]:
    return re.findall(r"```python\n(.+?)```", README.read_text(), flags=re.S)


def test_the_front_ends_and_the_agent_snippets_run(tmp_path):
    """The Gymnasium loop, the PettingZoo loop (with the first snippet's agent) and the
    custom agent, one after another in a fresh interpreter, as a reader would paste them."""
    gym_loop, parallel_loop, agent, _ = snippets()
    script = "\n".join([gym_loop, parallel_loop, agent,
                        "assert agents.make('hill-climber', seed=0).plan is not None",
                        "print('best', best.id, best.score)"])
    for old, new in SMALLER.items():
        assert old in script, old
        script = script.replace(old, new)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          cwd=tmp_path, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.strip().splitlines()[-1].startswith("best ")


def test_the_reward_snippet_compiles_for_its_task():
    """As written: torch is in scope without an import."""
    code = snippets()[3]
    assert code.startswith("def compute_reward(state, action):")
    program = compile_reward(code, envs.make_task("cartpole-swingup"))
    assert set(program.component_names) == {"upright", "effort"}
