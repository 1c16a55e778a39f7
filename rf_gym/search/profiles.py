"""Search profiles: everything around a searcher's decision rule that its paper fixed.

A searcher's paper ran its rule with its own retry policy, its own LLM features (thought
alignment, self-verify), its own prompts, its own definition of a candidate's score and its
own length of the final evaluation's trainings. A *paper* profile reproduces those, so that
``mcts``, ``greedy`` and ``evolutionary`` run as RF-Agent, Eureka and REvolve ran; the
``controlled`` profile gives every searcher the same retries, features and prompts, so that
a comparison isolates the search rule. The meta-environment reads the retry policy, the
features and the score; the designer reads the prompt style; the lab's re-evaluation reads
the final frames.

>>> PROFILES["eureka"].retry.attempts, PROFILES["eureka"].self_verify
(1, 'off')
>>> profile("controlled").prompts
'controlled'
>>> PROFILES["revolve"].score, PROFILES["rf-agent"].reeval_frames
('window', 'task')
"""

from __future__ import annotations

import dataclasses

from envs.registry import did_you_mean
from rf_gym.search.scoring import SCORES

SELF_VERIFY_WHEN = ("off", "before", "after")
"""When self-verify rates a candidate: never, before its training (a forecast from the code)
or after it (a judgement of the code and its training feedback)."""
RETRY_FEEDBACK = ("conversation", "fix", "none")
"""How a failed attempt is fed back (:attr:`RetryPolicy.feedback`)."""
PAPER = "paper"
"""The profile name that means "the profile of the searcher's own paper"."""
REEVAL_FRAMES = ("search", "task")
"""How long the final re-evaluation trains (:attr:`Profile.reeval_frames`)."""
TRAINING_RETRIED = ("reward_runtime", "training", "memory", "worker")
"""Failures of a training that a policy with ``retry_training`` designs again: whatever
crashed it, as RF-Agent retries (a training past its time limit is not retried)."""


@dataclasses.dataclass(frozen=True)
class RetryPolicy:
    """How often a candidate is designed again before it counts as failed."""

    attempts: int
    """Designer replies a candidate may take, the first included."""
    feedback: str
    """What the designer is told of a failed attempt (:data:`RETRY_FEEDBACK`):
    ``conversation`` (the failed reply and its error are appended to the conversation),
    ``fix`` (a fresh request showing only the failed code and its error, without the
    operator's context) or ``none`` (the next reply is asked for blind, from the original
    prompt)."""
    restart_after: int | None = None
    """After this many failed attempts in a row, the next one starts again from the original
    prompt; None: never."""
    retry_training: bool = False
    """A training that fails on the reward (an exception, NaN, the time limit) is a failed
    attempt too, and the candidate is designed again; False: it costs the candidate."""

    def redesigns(self, used: int) -> bool:
        """A candidate whose code was rejected after ``used`` replies is designed again."""
        return used < self.attempts

    def retrains(self, failure: str | None, used: int) -> bool:
        """A candidate whose training failed with ``failure`` after ``used`` replies is
        designed (and trained) again."""
        return self.retry_training and failure in TRAINING_RETRIED and self.redesigns(used)

    def __post_init__(self) -> None:
        if self.feedback not in RETRY_FEEDBACK:
            raise ValueError(f"feedback must be one of {', '.join(RETRY_FEEDBACK)}, "
                             f"got {self.feedback!r}")
        if self.attempts < 1:
            raise ValueError(f"attempts must be >= 1, got {self.attempts}")
        if self.restart_after is not None and self.restart_after < 1:
            raise ValueError(f"restart_after must be >= 1 or None, got {self.restart_after}")

    def fresh(self, attempt: int) -> bool:
        """Attempt ``attempt`` (0-based) starts from the original prompt: the first, every
        attempt after ``restart_after`` failures in a row, and every blind one."""
        if attempt == 0 or self.feedback == "none":
            return True
        return self.restart_after is not None and attempt % self.restart_after == 0

    def since_fresh(self, attempt: int) -> int:
        """The attempt that the conversation of attempt ``attempt`` began with."""
        while not self.fresh(attempt):
            attempt -= 1
        return attempt


@dataclasses.dataclass(frozen=True)
class Profile:
    """Retries, features and prompts of a search."""

    name: str
    """The profile's name (a key of :data:`PROFILES`)."""
    source: str
    """Whose procedure it follows."""
    retry: RetryPolicy
    """How failed designs and trainings are retried."""
    self_verify: str
    """When the designer rates a candidate (:data:`SELF_VERIFY_WHEN`)."""
    thought_align: bool
    """The designer rewrites each trained candidate's thought to match its code."""
    prompts: str
    """The LLM designer's prompt set (and the programmatic designer's reading of it)."""
    score: str = "final"
    """How a candidate's training is scored (:data:`rf_gym.search.scoring.SCORES`), unless
    the search's ``score`` option says otherwise."""
    reeval_frames: str = "search"
    """The frames of the final re-evaluation's trainings (:data:`REEVAL_FRAMES`): ``search``
    (the candidates' own) or ``task`` (the task's default, its benchmark length, however
    short the search's trainings were)."""

    def __post_init__(self) -> None:
        if self.self_verify not in SELF_VERIFY_WHEN:
            raise ValueError(f"self_verify must be one of {', '.join(SELF_VERIFY_WHEN)}, "
                             f"got {self.self_verify!r}")
        if self.score not in SCORES:
            raise ValueError(f"score must be one of {', '.join(SCORES)}, got {self.score!r}")
        if self.reeval_frames not in REEVAL_FRAMES:
            raise ValueError(f"reeval_frames must be one of {', '.join(REEVAL_FRAMES)}, "
                             f"got {self.reeval_frames!r}")

    def with_features(self, self_verify: bool | None = None,
                      thought_align: bool | None = None) -> Profile:
        """This profile with a feature switched on or off (None: as it is). Self-verify
        switched on runs when the profile runs it, or before training if it does not."""
        changes = {}
        if self_verify is not None:
            on = self.self_verify if self.self_verify != "off" else "before"
            changes["self_verify"] = on if self_verify else "off"
        if thought_align is not None:
            changes["thought_align"] = thought_align
        return dataclasses.replace(self, **changes) if changes else self

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


PROFILES: dict[str, Profile] = {
    "controlled": Profile(
        "controlled", "rf_gym: the same retries, features and prompts for every searcher",
        RetryPolicy(attempts=4, feedback="conversation"), "before", True, "controlled"),
    "rf-agent": Profile(
        "rf-agent", "RF-Agent (deng-ai-lab/RF-Agent, rfagent_algo.py)",
        RetryPolicy(attempts=9, feedback="fix", restart_after=3, retry_training=True),
        "after", True, "rf-agent", score="peak", reeval_frames="task"),
    "eureka": Profile(
        "eureka", "Eureka (eureka-research/Eureka, eureka.py)",
        RetryPolicy(attempts=1, feedback="none"), "off", False, "eureka", score="peak",
        reeval_frames="task"),
    "revolve": Profile(
        "revolve", "REvolve (RishiHazra/Revolve, main.py)",
        RetryPolicy(attempts=10, feedback="none"), "off", False, "revolve", score="window",
        reeval_frames="task"),
}
"""Every profile by name: ``controlled`` and one per paper. The papers' scores: RF-Agent
(``simulation_parallel``) and Eureka (``eureka.py``) take the maximum of the training's
success curve, in the search and in the final evaluation; REvolve (``rl_agent/evaluate.py``,
``calculate_average_around_max``) averages its logged measure over a window around the
maximum. Their final trainings: RF-Agent's ``test_max_iterations`` is the benchmark's own
length (the search's ``max_iterations`` often half of it), Eureka's final runs drop the
search's ``max_iterations`` and train for the task's default; REvolve's code has no final
evaluation, and RF-Agent's re-run of it trains its best for ``test_max_iterations`` too."""

def profile(name: str) -> Profile:
    """The profile ``name``; the message lists the choices if it is unknown."""
    try:
        return PROFILES[name]
    except KeyError:
        raise ValueError(f"unknown profile {name!r}.{did_you_mean(name, PROFILES)} The "
                         f"profiles are: {', '.join(PROFILES)} (or {PAPER!r}: the searcher's "
                         "own)") from None


def describe_difference(was: dict, now: dict) -> tuple[str, str]:
    """Two profiles (as :meth:`Profile.to_dict` gives them) by name, with the settings that
    differ where the names agree."""
    if was.get("name") != now["name"]:
        return str(was.get("name")), now["name"]
    keys = [k for k in now if was.get(k) != now[k]]
    return tuple(f"{d['name']} ({', '.join(f'{k}={d.get(k)!r}' for k in keys)})"
                 for d in (was, now))
