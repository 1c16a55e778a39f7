"""The page of ``benchmarks/sandbox.py``: what the reward sandbox refuses and accepts, what it
guarantees, and what a compile costs."""

from __future__ import annotations

from .common import header, page, table

SUBJECT = "Reward sandbox"
SOURCES = ("sandbox",)

GUARANTEES = """\
What the sandbox guarantees, each with a test that tries to break it
(`tests/test_sandbox_red_team.py`, `tests/reward_corpus.py`):

- **Candidate code never runs in the search process.** It is compiled there by
  RestrictedPython against whitelisted torch and math namespaces (never the real modules);
  its module code runs in the smoke-test child and in the training worker, and the
  component names and the signature check come from the child.
- **Nothing outlives its call.** Generators, coroutines and special methods such as
  `__del__` are refused, so no candidate code runs later from a suspended frame or a
  finalizer; a call that leaves torch's grad mode changed fails, and every training and
  smoke test starts from grad mode on, no inference mode and no torch-function mode; a
  training drops its program's namespace when it ends.
- **Limits no construct escapes.** One call may make at most 1,000,000 loop iterations
  (`for`, `while`, comprehensions, `map`, `filter`, `zip`, `enumerate`, `reversed`); a bare
  `except:` catches `Exception` only, and a call that caught the budget's error fails
  anyway. A training interrupts a call past its time limit wherever it is (`sorted(key=...)`,
  recursion), and the smoke test has an alarm, a CPU-time limit and a wall-clock deadline. A
  single tensor may hold at most 2^24 elements, checked before allocation by creation,
  repeat and expand ops and by every product op (`@`, `matmul`, `mm`, `bmm`, `einsum`,
  `tensordot`, `diag`, `outer`, `kron`, `cdist`); elementwise broadcasting is bounded by the
  training's address-space limit.
- **Deterministic values.** `hash()` is refused (a string's hash changes from process to
  process), sets iterate in sorted order, and random ops draw from a generator seeded from
  the training seed, so the trainer's own random stream never moves; component names are
  1-128 printable characters, at most 32 of them.
- **A failure is a node, not a crash.** Whatever Python raised while checking the code, the
  candidate becomes a failed node with a `RewardCodeError` naming the problem and the line as
  its feedback. Inside a training, a reward that turns NaN, raises, renames its components,
  or is slow or memory-hungry only at the training's batch size ends its own training with
  that error (`tests/test_training_limits.py`, real trainings); the limits of
  `rf_gym.training.TrainingLimits` grow with the training's frames.

What it accepts is what models write for Isaac-Gym-style tasks: `@torch.jit.script`
functions with TorchScript's number forms (`torch.exp(0.5)`), augmented assignment to items
and slices, `from torch import *`, random ops for exploration bonuses, the rotation helpers
legged-robot rewards call (`quat_mul`, `quat_rotate_inverse`, `get_euler_xyz`, ..., also
importable from `isaacgym.torch_utils`), `str.format` with plain fields, the elementwise
`torch.special` functions, and small plain classes holding weights."""


def render(results: dict[str, dict]) -> str:
    result = results["sandbox"]
    bad, good = result["refused"], result["accepted"]
    lines = header(
        "The reward sandbox", results,
        "Each program is compiled and smoke-tested (`rf_gym.reward.compile_reward`) with the "
        "kept smoke-test outcomes forgotten, so every time is a fresh compile and a real round "
        f"trip to the smoke-test child ({result['rounds']} timed round(s) a program).")
    lines += GUARANTEES.splitlines()
    lines += ["", "## The corpora", ""]
    lines += table(["corpus", "programs", "answered as they must", "compile + smoke test, "
                    "median ms", "90th percentile ms"], [
        ["hostile or broken (`tests/reward_corpus.py`): refused with their error kind",
         bad["programs"], bad["programs"] - len(bad["wrong"]), f"{bad['ms_median']:.2f}",
         f"{bad['ms_p90']:.2f}"],
        [f"LLM-style whole programs for {good['tasks']} built-in tasks "
         "(`tests/reward_corpus_accepted.py`): accepted, finite reward", good["programs"],
         good["programs"] - len(good["wrong_programs"]), f"{good['programs_ms_median']:.2f}",
         f"{good['programs_ms_p90']:.2f}"],
        ["one-construct probes on a toy task: accepted, finite reward", good["probes"],
         good["probes"] - len(good["wrong_probes"]), f"{good['probes_ms_median']:.2f}",
         f"{good['probes_ms_p90']:.2f}"]])
    lines += ["", "Refused programs by error kind: "
              + ", ".join(f"{kind} {n}" for kind, n in bad["by_kind"].items()) + "."]
    wrong = bad["wrong"] + good["wrong_programs"] + good["wrong_probes"]
    lines += ["", "Programs answered wrongly: "
              + (", ".join(f"`{w['id']}` ({w['got']})" for w in wrong) if wrong else "none.")]
    return page(lines)


def headline(results: dict[str, dict]) -> str:
    bad, good = results["sandbox"]["refused"], results["sandbox"]["accepted"]
    total = good["programs"] + good["probes"]
    passed = total - len(good["wrong_programs"]) - len(good["wrong_probes"])
    return (f"{bad['programs'] - len(bad['wrong'])} of {bad['programs']} hostile programs "
            f"refused, {passed} of {total} LLM-style programs and probes accepted; compile + "
            f"smoke test {good['programs_ms_median']:.1f} ms (median)")
