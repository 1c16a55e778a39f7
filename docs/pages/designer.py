"""The page that says what the offline designer is: a model of an LLM designer, what it
reproduces of one (the directions the landscape benchmark measures), what it cannot, and
how to confirm a searcher with a real model."""

from __future__ import annotations

from .common import header, page, table
from .landscape import SOURCES, merged

SUBJECT = "The offline designer"
__all__ = ["SOURCES", "SUBJECT", "render"]  # SOURCES: the landscape page's results

OPERATORS = ("mutation", "crossover", "path_reasoning", "different_thought")


def render(results: dict[str, dict]) -> str:
    result = merged(results)
    lines = header(
        "The offline designer: a model of an LLM designer", results,
        "`--designer programmatic` (the default; `rf_gym.designers.ProgrammaticDesigner`) "
        "writes every candidate without a language model, so a search runs with no key and "
        "no network, in tests, in class and in benchmarks. It is meant to behave, within a "
        "grammar, the way the papers report a model behaves, so that a searcher developed on "
        "it is ranked for the right reasons. This page says what it is, what of an LLM "
        "designer it reproduces (measured by `benchmarks/landscape.py`, the figures below), "
        "what it cannot, and how to check a searcher with a real model.")
    lines += [
        "", "## What it reads, and what it does with it", "",
        "It reads what a model would be shown and nothing else: the task description, the "
        "state-variable table, the feedback of the nodes it builds on and the path of their "
        "ancestors. The feedback is read as data: the `FeedbackView` "
        "(`rf_gym/training/feedback_view.py`) that the feedback text is written from, under "
        "the same `--feedback.*` switches, so hiding a part of the text hides it from the "
        "designer as well. It never reads the score function, the native reward or a table "
        "per task; a task registered with neither works unchanged (a test gives it a task "
        "whose simulator raises if reached).", "",
        "A candidate is a list of weighted terms over the state variables (maximize, "
        "minimize, keep near a target, stay in a band, gates, an action penalty), written out "
        "as readable reward code with one component per term. Each variable's role (goal, "
        "shaping, penalty) is guessed from words in its name and description. The operators "
        "apply general rules of reward engineering to the feedback "
        "(`rf_gym/designers/programmatic/diagnosis.py`):", "",
        "- **mutation** addresses the failure the parent's curves show, most serious first: "
        "penalties that outweigh a goal not yet reached are scaled down; a goal that stays "
        "low and does not rise gets a denser signal (a wider temperature or margin) or more "
        "weight, and a goal already met that outweighs it (paying, as an alive bonus does, "
        "for staying put) is scaled down; a term that gets worse as the score improves, or "
        "a shaping term that keeps "
        "rising while the score falls, is damped (a mechanism change removes it); a goal "
        "that is mostly met under an early plateau is sharpened. Flat components are "
        "rescaled or dropped and dominant ones scaled down. With nothing wrong it retunes "
        "one term, the one whose curve tracked the score least, and a mechanism change "
        "leaves the terms that tracked the score alone;",
        "- **crossover** keeps the main parent and takes from each partner the terms whose "
        "curves tracked that partner's score best;",
        "- **path reasoning** continues the changes along the path that raised the score and "
        "reverts those that lowered it;",
        "- **different thought** builds a fresh candidate away from the (variable, kind) "
        "pairs of the nodes it is given and of their subtrees.", "",
        "Each fix's size, and each step path reasoning pushes on, is drawn (seeded) around "
        "its rule's, so two refinements that read one failure, or one path, write two "
        "rewards, as two samples of a model would; a refinement that "
        "would give back one of its parents unchanged (a crossover of a node with itself, "
        "which RF-Agent's partner draw allows) has its numbers retuned instead. The "
        "figures below were measured before these changes, at the commits named at the "
        "top.",
    ]
    lines += _measured(result)
    lines += [
        "", "## What it cannot do", "",
        "- It does not understand language: a task description is read for a few words "
        "(upright, forward, centre, bounds such as `>= 1.2`), not understood. A task whose "
        "goal is said only in prose it cannot parse gets guessed roles.",
        "- It has no ideas outside its grammar: no new state features, no curricula, no "
        "reward terms over time, no code a model would write to compute a quantity the "
        "table does not list.",
        "- Its rules are fixed and few; a model reads the whole feedback text and can "
        "notice what no rule names.", "",
        "## Confirming a searcher with a real model", "",
        "Rank searchers offline, then rerun the comparison that matters with a model: the "
        "same command with `--designer llm` and an OpenAI-compatible endpoint, for example "
        "`rf-gym compare --task cartpole-swingup --agents mcts greedy best-first --seeds 0 1 2 "
        "--budget 16 --designer llm --llm.base-url http://localhost:11434/v1 --llm.model "
        "llama3.1` (the README's LLM section lists the options). The offline ranking is a "
        "hypothesis about a searcher; the one with a model is the result.",
    ]
    return page(lines)


def _measured(result: dict) -> list[str]:
    tasks = result.get("tasks", {})
    lines = ["", "## What it reproduces of an LLM designer, measured", "",
             "The papers report that with a model, children of good candidates are better "
             "than fresh samples, that reading the training feedback helps, and that "
             "refinement beats sampling. `benchmarks/landscape.py` measures each on this "
             "designer (scores are means over fresh seeds; intervals are 95%):", ""]
    rows = []
    for name, t in tasks.items():
        her = t.get("heritability", {})
        gain = t.get("gain_over_init", {})
        p = t.get("p_improvement", {})
        rows.append([
            name,
            ", ".join(f"{op} {_num(her.get(op))}" for op in OPERATORS if op in her),
            ", ".join(f"{op} {_ci(gain.get(op))}" for op in OPERATORS if op in gain),
            _ci(p.get("feedback>no_feedback"), ".2f"),
            _ci(p.get("best_first>init_only"), ".2f"),
            f"{_num(t.get('best_first_reeval_mean'), '.1f')} / "
            f"{_num(t.get('init_only_reeval_mean'), '.1f')} / "
            f"{_num(t.get('native_mean'), '.1f')}",
        ])
    lines += table(["task", "heritability (Spearman ρ)", "gain over a fresh init",
                    "P(feedback > hidden)", "P(best-first > init-only)",
                    "best-first / init-only / native"], rows)
    lines += ["", *_verdict(result), "", "The landscape page has every figure and the goals "
              "they are held to: [landscape.md](landscape.md)."]
    return lines


def _verdict(result: dict) -> list[str]:
    """Which of the papers' directions this measurement reproduces, read off its goals."""
    goals, p = result.get("goals", {}), result.get("aggregate", {}).get("p_improvement", {})
    gains = {op: goals.get(f"{op}_gains_over_init_on_2_tasks", {}).get("tasks_above_0", [])
             for op in OPERATORS[:3]}
    beat = [f"{op.replace('_', ' ')} on {', '.join(tasks)}" for op, tasks in gains.items()
            if tasks]
    lines = [("Reproduced: children better than a fresh init drawn at the same step, with the "
              f"interval above 0, for {'; '.join(beat)}." if beat else
              "Not reproduced: no refinement beats a fresh init with its interval above 0.")]
    for pair, words in (("feedback>no_feedback", "reading the feedback beats hiding it"),
                        ("best_first>init_only", "refining the best beats sampling afresh"),
                        ("best_first>worst_first", "refining the best beats refining the worst")):
        if pair in p:
            held = p[pair]["lo"] > 0.5
            lines.append(f"{'Reproduced' if held else 'Not reproduced'}: {words} "
                         f"(probability of improvement {_ci(p[pair], '.2f')} over all tasks).")
    return [" ".join(lines)]


def _num(x, fmt: str = ".2f") -> str:
    return "n/a" if x is None else format(x, fmt)


def _ci(cell: dict | None, fmt: str = "+.3f") -> str:
    if not cell:
        return "n/a"
    mean = cell.get("mean", cell.get("p"))
    return f"{format(mean, fmt)} [{format(cell['lo'], fmt)}, {format(cell['hi'], fmt)}]"
