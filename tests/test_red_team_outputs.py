"""Where model- and candidate-controlled text and numbers leave rf_gym: the HTML report, the
JSON files, the terminal.

Three rules, each tried against hostile inputs:

* the report's embedded data cannot end or re-open a script (a thought, code or component
  name holding ``</script>`` or ``<!--<script>`` leaves the page's script running);
* no file holds ``NaN`` or ``Infinity``: a statistic that overflows is caught where it is
  computed (a finite reward component of 3e38 gives finite curves), and the JSON writer
  writes a non-finite float as ``null``;
* text printed on a terminal holds no control characters (escape sequences, C1 controls,
  bidirectional overrides), and rich markup in it is shown, not obeyed.
"""

from __future__ import annotations

import json
import math
import re
import sqlite3

import pytest
from test_report import chromium, needs_chromium

import rf_gym
from rf_gym.designers import ProgrammaticDesigner
from rf_gym.executors.cache import DB_NAME as CACHE_DB
from rf_gym.executors.cache import CachedExecutor, TrainingCache
from rf_gym.lab.cli import main
from rf_gym.lab.folders import SUMMARY_NAME
from rf_gym.lab.report import write_report
from rf_gym.lab.report_page import script_json
from rf_gym.lab.terminal import printable
from rf_gym.reward import RewardCodeError
from rf_gym.search.tree import DB_NAME, Node, SearchTree
from rf_gym.training import PPOConfig, jsonio
from rf_gym.training.result import curve_mean

HTML_BREAKERS = ("<!--<script>", "</script>", "<!--", "-->", "<script>", "</SCRIPT >", "]]>",
                 "\u2028", "\u2029", "a & b", "</scr\\ipt>")
"""Strings that end, open or confuse a script element (and the separators old JavaScript
reads as line ends)."""
HOSTILE_TEXT = "".join(HTML_BREAKERS)
OPENER = "<!--<script>"
"""Puts an HTML parser inside a script element into its "double escaped" state, where the
element's own ``</script>`` no longer ends it."""
TERMINAL_BREAKERS = ("\x1b]0;pwned\x07", "\x1b[2J", "\x9b31m", "\u202e", "\x00", "\x7f", "\r")
MARKUP = "[bold red]x[/]"
SMALL = PPOConfig(num_envs=8, frames_per_batch=256, minibatch_size=128, epochs=1,
                  eval_episodes=2)
TASK = "cartpole-balance"


def strict_loads(text: str):
    """``json.loads`` that refuses ``NaN``, ``Infinity`` and ``-Infinity``."""
    def refuse(name: str):
        raise ValueError(f"not JSON: {name}")

    return json.loads(text, parse_constant=refuse)


# ------------------------------------------------------------------------ the report
def hostile_run(folder) -> SearchTree:
    """A run folder whose tree's thoughts, code and component names hold every breaker
    (node 1) and the classic one alone, with no ``-->`` after it to close it (node 2)."""
    tree = SearchTree(TASK, 4, path=folder / DB_NAME)
    for i, parent, text, names in ((1, 0, HOSTILE_TEXT, HTML_BREAKERS),
                                   (2, 1, OPENER, (OPENER,))):
        tree.add(Node(i, parent, "init" if i == 1 else "mutation", thought=text,
                      code=f"# {text}\nx = {i}\n", score=float(i), scaled_score=0.1 * i,
                      curves={f"component/{n}": [[256, 1.0], [512, 2.0]] for n in names},
                      feedback=text))
    tree.close()
    (folder / SUMMARY_NAME).write_text("{}")  # finished: the page does not reload
    return SearchTree.load(folder)


def embedded_data(page: str) -> str:
    return re.search(r'<script id="data" type="application/json">(.*?)</script>', page,
                     re.DOTALL)[1]


@pytest.mark.parametrize("text", HTML_BREAKERS)
def test_embedded_data_holds_no_markup_and_parses_back_to_the_same_text(text):
    data = {"nodes": [{"thought": text, "curves": {text: [[1, 2.0]]}}], "best": None}
    out = script_json(data)
    assert not set("<>&\u2028\u2029") & set(out)
    assert strict_loads(out) == data


@needs_chromium
def test_a_hostile_thought_code_and_component_name_leave_the_pages_script_running(
        tmp_path):
    tree = hostile_run(tmp_path)
    page = write_report(tmp_path)
    text = page.read_text()
    assert text.count("</script>") == 2  # the data block's end and the script's
    nodes = strict_loads(embedded_data(text))["nodes"]
    assert [n["thought"] for n in nodes] == [HOSTILE_TEXT, OPENER]
    assert [n["code"] for n in nodes] == [n.code for n in tree.candidates]
    assert set(nodes[0]["curves"]) == {f"component/{b}" for b in HTML_BREAKERS}
    assert set(nodes[1]["curves"]) == {f"component/{OPENER}"}
    dom = chromium(tmp_path, "--dump-dom", f"{page.as_uri()}#node=1")
    assert '<h2 id="node-title">Node 1: init</h2>' in dom  # the script opened the panel

    def shown(s: str) -> str:  # text as Chromium serializes a text node
        return s.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")

    assert f'<p id="thought">{shown(HOSTILE_TEXT)}</p>' in dom
    assert f'<pre id="code">{shown(tree[1].code)}</pre>' in dom
    for name in HTML_BREAKERS:
        assert f"<b>component/{shown(name)}</b>" in dom  # each curve drawn, named
    dom = chromium(tmp_path, "--dump-dom", f"{page.as_uri()}#node=2")
    assert '<h2 id="node-title">Node 2: mutation</h2>' in dom
    assert f'<p id="thought">{shown(OPENER)}</p>' in dom
    assert '<span class="add">+x = 2</span>' in dom  # the diff against node 1


# -------------------------------------------------------------------------- numbers
def test_the_json_writer_writes_non_finite_floats_as_null():
    data = {"a": math.nan, "b": [math.inf, -math.inf, 1.5], "c": (2, {"d": float("nan")})}
    assert strict_loads(jsonio.dumps(data)) == {"a": None, "b": [None, None, 1.5],
                                                "c": [2, {"d": None}]}
    import numpy as np

    assert jsonio.dumps([np.float32("inf"), np.float64(2.0)]) == "[null, 2.0]"
    assert math.isnan(jsonio.number(None)) and jsonio.number(3) == 3.0


def test_a_batch_mean_sums_in_float64_and_a_non_finite_one_fails_the_training():
    import torch

    big = torch.full((64,), 3e38, dtype=torch.float32)
    assert curve_mean("component/big", big) == pytest.approx(3e38, rel=1e-6)
    assert math.isinf(float(big.mean()))  # what a float32 mean gives
    with pytest.raises(RewardCodeError, match="'score' curve") as caught:
        curve_mean("score", [1.0, math.inf])
    assert caught.value.kind == "nonfinite"


def reward(big: str) -> str:
    return ("import torch\n\ndef compute_reward(state, action):\n"
            "    upright = state['pole_angle_cos']\n"
            f"    big = {big}\n"
            "    return upright, {'upright': upright, 'big': big}\n")


HUGE = {
    "plus_3e38": reward("upright * 0.0 + 3e38"),
    "minus_3e38": reward("upright * 0.0 - 3e38"),
    "1e38_on_half": reward("torch.where(torch.arange(upright.shape[0]) % 2 == 0, "
                           "upright * 0.0 + 1e38, upright * 0.0)"),
}
"""Finite components whose float32 mean over a batch overflows."""


class Scripted(ProgrammaticDesigner):
    """The programmatic designer, its proposals' code replaced by ``codes`` in turn."""

    def __init__(self, codes: list[str]) -> None:
        super().__init__()
        self.codes = list(codes)

    def propose(self, request, tree):
        proposal = super().propose(request, tree)
        proposal.code = self.codes.pop(0)
        return proposal


def finite_numbers(value) -> bool:
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, dict):
        return all(finite_numbers(v) for v in value.values())
    if isinstance(value, (list, tuple)):
        return all(finite_numbers(v) for v in value)
    return True


def test_huge_finite_components_give_finite_statistics_and_strict_json_everywhere(
        tmp_path):
    """A real search whose candidates have a component of 3e38, of -3e38 and of 1e38 on half
    the batch: each training is ok with finite curves and feedback (or failed with the
    nonfinite kind), and the tree file, the cache entries and the report's data all parse
    with a strict JSON parser."""
    run_dir, cache_dir = tmp_path / "run", tmp_path / "cache"
    executor = CachedExecutor(rf_gym.InlineExecutor(), TrainingCache(cache_dir))
    env = rf_gym.parallel_env(task=TASK, slots=3, budget=3, frames_per_candidate=1024,
                              ppo=SMALL, designer=Scripted(list(HUGE.values())),
                              run_dir=run_dir, executor=executor)
    env.reset(seed=0)
    env.step({agent: {"operator": 0, "node": 0, "partners": [0, 0]} for agent in env.agents})
    tree = env.tree
    env.close()
    assert [n.code for n in tree.candidates] == list(HUGE.values())
    for node in tree.candidates:
        if node.ok:
            assert finite_numbers(node.curves) and math.isfinite(node.score), node.id
            assert "inf" not in node.feedback and "nan" not in node.feedback
            assert abs(node.curves["component/big"][0][1]) > 1e37
        else:
            assert node.failure == "reward_runtime" and "not a finite number" in node.error
    db = sqlite3.connect(run_dir / DB_NAME)
    texts = [t for (t,) in db.execute("SELECT json FROM nodes")]
    texts += [t for (t,) in db.execute("SELECT value FROM settings")]
    db.close()
    db = sqlite3.connect(cache_dir / CACHE_DB)
    entries = [t for (t,) in db.execute("SELECT result FROM trainings")]
    db.close()
    assert len(entries) == sum(n.ok for n in tree.candidates)
    (run_dir / SUMMARY_NAME).write_text("{}")
    for text in [*texts, *entries, embedded_data(write_report(run_dir).read_text())]:
        strict_loads(text)


def test_a_trained_result_with_one_seed_goes_through_the_cache_as_nan_again(tmp_path):
    """One seed has no standard error (NaN): stored as null, read back as NaN."""
    from rf_gym import TrainJob
    from rf_gym.training import TrainingPlan, train

    job = TrainJob(TASK, None, TrainingPlan(256, ppo=SMALL), reward_source="native")
    result = train(TASK, "native", TrainingPlan(frames=256, seeds=(0,), ppo=SMALL))
    cache = TrainingCache(tmp_path)
    cache.put(job, result)
    (text,) = [t for (t,) in cache._db.execute("SELECT result FROM trainings")]
    assert strict_loads(text)["score_se"] is None
    back = cache.get(job)
    assert math.isnan(back.score_se) and back.score == result.score
    cache.close()


# ------------------------------------------------------------------------- terminal
@pytest.mark.parametrize("breaker", TERMINAL_BREAKERS)
def test_printable_drops_control_characters_and_keeps_lines_and_tabs(breaker):
    out = printable(f"a\t{breaker}b\nc")
    assert out.startswith("a\t") and out.endswith("b\nc")
    assert not re.search("[\x00-\x08\x0b-\x1f\x7f-\x9f\u202a-\u202e\u2066-\u2069]", out)


def test_show_prints_no_control_characters_and_markup_literally(tmp_path, capsys):
    hostile = "".join(TERMINAL_BREAKERS) + MARKUP
    tree = SearchTree(TASK, 3, path=tmp_path / DB_NAME)
    tree.add(Node(1, 0, "init", thought=f"think {hostile}", code=f"# {hostile}\nx = 1\n",
                  score=1.0, scaled_score=0.5, feedback=hostile))
    tree.close()
    assert main(["show", "--run", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "thought: think " in out and "# ]0;pwned[2J31m" in out
    assert MARKUP in out
    assert not re.search("[\x00-\x08\x0b-\x1f\x7f-\x9f\u202a-\u202e\u2066-\u2069]", out)


def test_the_live_views_cells_show_markup_literally():
    from rich.console import Console

    from rf_gym.lab.live import LiveView

    view = LiveView("t", 2, 1024, enabled=False)
    view.planned({1: ("#1", MARKUP + "\x1b[2J")})
    console = Console(record=True, width=80, force_terminal=False)
    console.print(view._table())
    text = console.export_text()
    assert MARKUP in text and "\x1b" not in text
