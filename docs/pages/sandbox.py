"""The page of ``benchmarks/sandbox.py``: what the reward sandbox refuses and accepts, what it
guarantees, and what a compile costs."""

from __future__ import annotations

from .common import header, page, ratio, table

SUBJECT = "Reward sandbox"
SOURCES = ("sandbox", "sandbox_overhead")

GUARANTEES = """\
What the sandbox guarantees, each rule with the tests that try to break it
(`tests/test_sandbox_red_team.py`, `tests/test_red_team_sandbox.py`,
`tests/test_red_team_text.py`, `tests/test_llm_red_team.py`, `tests/test_red_team_outputs.py`,
`tests/reward_corpus.py`):

- **Candidate code never runs in the search process.** It is compiled there by
  RestrictedPython against whitelisted torch and math namespaces (never the real modules);
  its module code runs in the smoke-test child and in the training worker, and the
  component names and the signature check come from the child.
- **Nothing outlives its call.** Generators, coroutines and special methods such as
  `__del__` are refused, so no candidate code runs later from a suspended frame or a
  finalizer; a call that leaves torch's grad mode changed fails, and every training and
  smoke test starts from grad mode on, no inference mode and no torch-function mode; a
  training drops its program's namespace when it ends.
- **The deadline is enforced from outside the candidate's frames.** One call may make at
  most 1,000,000 loop iterations (`for`, `while`, comprehensions, `map`, `filter`, `zip`,
  `enumerate`, `reversed`), and a bare `except:` catches `Exception` only. When a call's
  time is up, a watchdog thread trips its budget; a check the compiler put at the top of
  every function, lambda, `except` handler and `finally` block (and every loop pass) then
  raises an error no handler can catch, so neither a `finally` block, nor recursion, nor a
  caught `RecursionError` carries the call on. It holds in every thread (a Ray task's), in
  every executor and in an in-process `train()`, where no call outlasts the training's own
  time limit either (`test_no_finally_block_handler_or_recursion_outlives_the_call_deadline`,
  `test_an_in_process_training_ends_at_its_own_time_limit_inside_a_call`,
  `test_a_ray_training_keeps_the_call_deadline_and_the_memory_limit`). The smoke test has
  an alarm, a CPU-time limit and a wall-clock kill.
- **No single operation runs longer than a deadline can stop.** One C-level operation
  cannot be interrupted, so its size is worked out before it runs: an integer of more than
  2^16 bits (`**`, `*`, `<<`, `pow`, `math.factorial`, `comb`, `perm`, `prod`, `lcm`), a
  repeated or joined sequence or a single tensor of more than 2^24 items (creation, repeat
  and expand ops, `@`, `matmul`, `mm`, `bmm`, `einsum`, `tensordot`, `diag`, `outer`,
  `kron`, `cdist`) is refused; elementwise broadcasting is bounded by the training's
  address-space limit (`test_no_single_operation_runs_longer_than_a_deadline_can_stop`).
- **A worker serves only while it is known to be healthy.** Before its first training of
  candidate code on a task, a worker trains that task once with the task's own reward, so
  every lazy import and set-up happens with no candidate code loaded; after any failed
  training, or a training of candidate code during which a module was imported, it is
  replaced by a fresh process. Ray trainings run in a spawned child of the Ray worker under
  the same rules and the job's address-space limit
  (`test_a_worker_whose_training_failed_is_replaced_and_the_next_job_trains`,
  `test_a_worker_proven_healthy_by_an_ok_training_is_kept`).
- **Reward code sees no hash order and no addresses.** `hash()` is refused; every door from
  a set to a sequence (`for`, comprehensions, unpacking, `*starred`, `list`, `tuple`,
  `dict`, `sorted`, `min`, `max`, `sum`, `enumerate`, `zip`, `map`, `filter`, `str.join`,
  `math.prod`) gives its items in one order, a set of items told apart only by identity is
  refused, and `str`, `repr`, `ascii`, `format`, f-strings, `%` and `str.format` show no
  `at 0x...` address. Random ops draw from a generator seeded from the training seed, so
  the trainer's own random stream never moves
  (`test_reward_code_sees_no_hash_order_and_no_addresses`, four `PYTHONHASHSEED`s).
- **Every string a candidate or a model controls is clipped before it is stored, shown or
  sent** (`rf_gym.reward.text_limits`): a name the code built at 100 characters in an
  error, an error's detail at 600 and its code line at 200, a result's, proposal's or
  node's error at 2,000, a design thought at 4,000, a node's feedback at 32,000; code and a
  model's reply are capped at 100,000; component names are 1-128 printable characters, at
  most 32 of them (`test_a_whole_llm_search_stores_and_sends_only_bounded_text`).
- **Replies are read in linear time, and every malformed reply is an `LLMError`.** No
  pattern that reads a reply's code, thought or rating can backtrack: a 100,000-character
  reply is read in milliseconds. A 200 response that is no chat completion (not JSON, no
  choices, content or token counts of the wrong type) is retried and counted in the
  backend's ledger by kind (`malformed`, `empty_choices`), then ends as an `LLMError`
  naming the field (`test_a_pathological_reply_at_the_cap_is_read_in_linear_time`,
  `test_a_malformed_reply_is_an_llm_error_counted_by_kind`).
- **Embedded report data cannot end or re-open a script, and no file holds `NaN`.** Every
  `<`, `>`, `&`, U+2028 and U+2029 in the report's data is a JSON `\\u` escape; a batch's
  curve means are summed in float64, a statistic that is not finite fails its training as
  `nonfinite`, and every JSON file is written with non-finite floats as `null`
  (`test_a_hostile_thought_code_and_component_name_leave_the_pages_script_running`,
  `test_huge_finite_components_give_finite_statistics_and_strict_json_everywhere`).
- **Control characters are stripped where model text meets a terminal.** `rf-gym show`,
  `run`, `train` and the live view drop C0/C1 controls (escape sequences included), DEL and
  bidirectional overrides, and show rich markup as text
  (`test_show_prints_no_control_characters_and_markup_literally`).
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


def _cost(result: dict) -> list[str]:
    """What the rules cost: the meta-step and a training against the baseline commit."""
    rows = [[label, f"{result[key]['baseline']:.{digits}f}", f"{result[key]['this']:.{digits}f}",
             ratio(result[key]["ratio"])]
            for key, label, digits in (("meta_step_ms", "meta-step at 64 nodes, ms", 3),
                                       ("training_s", "a candidate's training "
                                        f"({result['training_frames']:,} frames), s", 2))]
    return (["", "## What the rules cost", "",
             f"This checkout against commit `{result['baseline_commit']}`, alternating in one "
             f"run, median of {result['rounds']} rounds each (`benchmarks/sandbox_overhead.py`)."
             "", ""]
            + table(["figure", f"at `{result['baseline_commit']}`", "here", "ratio"], rows))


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
    if "sandbox_overhead" in results:
        lines += _cost(results["sandbox_overhead"])
    return page(lines)


def headline(results: dict[str, dict]) -> str:
    bad, good = results["sandbox"]["refused"], results["sandbox"]["accepted"]
    total = good["programs"] + good["probes"]
    passed = total - len(good["wrong_programs"]) - len(good["wrong_probes"])
    return (f"{bad['programs'] - len(bad['wrong'])} of {bad['programs']} hostile programs "
            f"refused, {passed} of {total} LLM-style programs and probes accepted; compile + "
            f"smoke test {good['programs_ms_median']:.1f} ms (median)")
