"""The page of ``soak/kill_resume.py`` and ``soak/llm_faults.py``: a run killed again and
again, and a search against a misbehaving LLM server."""

from __future__ import annotations

from .common import header, page, table

SUBJECT = "Reliability soaks"
SOURCES = ("kill_resume", "llm_faults")


def _yes(value: bool) -> str:
    return "yes" if value else "**no**"


def render(results: dict[str, dict]) -> str:
    lines = header("Reliability soaks", results)
    kill = results.get("kill_resume")
    if kill:
        phases = ", ".join(f"{n} {phase}" for phase, n in sorted(kill["kills_by_phase"].items()))
        lines += ["## Killed and resumed", "",
                  f"`rf-gym run` (`{kill['agent']}`, budget {kill['budget']}, short real "
                  "trainings on cartpole-balance, two workers) is killed with SIGKILL (its whole "
                  "process group) at random moments and resumed each time (`rf-gym resume`, "
                  "which does what `rf-gym run --resume` did at the measured commit); a "
                  "kill is `training` when a training worker used CPU just before it, else "
                  "`search` (start-up, the designer, the agent, a commit).", ""]
        lines += table(["kills (by phase)", "lives", "finished nodes lost", "trained twice",
                        "candidates", "exactly the budget", "same tree as uninterrupted"],
                       [[f"{kill['kills']} ({phases})", kill["lives"], kill["lost_nodes"],
                         kill["retrained_nodes"], kill["candidates"], _yes(kill["budget_exact"]),
                         _yes(kill["same_tree_as_uninterrupted"])]])
        lines += [""]
    faults = results.get("llm_faults")
    if faults:
        lines += ["## A misbehaving LLM server", "",
                  "A real search (MCTS, budget "
                  f"{faults['budget']}, real short trainings) against an OpenAI-compatible "
                  "server on 127.0.0.1 that answers requests with faults drawn from a seeded "
                  "schedule: replies slower than the client's timeout, storms of 429 with "
                  "`Retry-After`, 5xx, JSON cut in half, `choices: []`, 1 MB replies and "
                  "responses that stall half-way.", ""]
        lines += table(["fault", "injected", "in the designer's ledger"],
                       [[kind, n, faults["ledger"].get(kind, 0)]
                        for kind, n in sorted(faults["injected"].items())])
        lines += ["", f"{faults['requests']} requests; every fault counted under its kind: "
                  f"{_yes(faults['every_fault_counted'])}; the ledger in `summary.json`: "
                  f"{_yes(faults['ledger_in_summary'])}; the run completed its "
                  f"{faults['candidates']} candidates: {_yes(faults['complete'])}, "
                  f"{faults['failed_candidates']} failed (design calls that ran out of HTTP "
                  f"attempts: {faults['failed_calls']}); {faults['wall_s']} s."]
    return page(lines)


def headline(results: dict[str, dict]) -> str:
    parts = []
    kill = results.get("kill_resume")
    if kill:
        parts.append(f"{kill['kills']} SIGKILLs: {kill['lost_nodes']} nodes lost, "
                     f"{kill['retrained_nodes']} trained twice, same tree "
                     f"{'yes' if kill['same_tree_as_uninterrupted'] else 'NO'}")
    faults = results.get("llm_faults")
    if faults:
        parts.append(f"{sum(faults['injected'].values())} injected LLM faults, every one "
                     f"counted: {'yes' if faults['every_fault_counted'] else 'NO'}, run complete: "
                     f"{'yes' if faults['complete'] else 'NO'}")
    return "; ".join(parts)
