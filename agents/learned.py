"""``LearnedAgent``: a searcher whose policy was trained by RL on the meta-environment.

The policy is a :class:`~agents.learned_policy.TreePolicy` saved by
``sb3_contrib.MaskablePPO`` (``examples/train_searcher.py`` trains one on the surrogate
meta-env over several tasks). The package ships one, trained on cartpole-swingup,
reacher-easy and finger-spin at a budget of 16; its scorer is shared by every node, so it
acts on trees of any budget. It takes one action per step (it decides after each result, as
it was trained to), and samples its action from the policy with a generator seeded by the
run seed and the tree's size, so a run repeats exactly.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from agents.base import Action, Agent, make_action

PACKAGED = Path(__file__).parent / "data" / "learned_searcher.zip"


class LearnedAgent(Agent):
    """A searcher learned by RL on the meta-env: a MaskablePPO policy (module docstring).

    It follows no paper: under ``--profile paper`` it runs the ``controlled`` profile.

    Args:
        seed: Seeds the action draws.
        path: The saved model (``MaskablePPO.save``); default: the packaged one.
        deterministic: Take the most likely legal action instead of sampling one.
    """

    name = "learned"

    def __init__(self, seed: int | None = 0, path: str | Path | None = None,
                 deterministic: bool = False) -> None:
        super().__init__(seed)
        self.path = Path(path) if path is not None else PACKAGED
        self.deterministic = deterministic
        self.policy = load_policy(self.path)
        self._features = None

    def plan(self, obs, info, slots: int) -> list[Action]:
        import torch

        from agents.learned_policy import action_logits
        from rf_gym.meta.rl import NodeFeatures

        tree = info["tree"]
        mask = np.asarray(obs["action_mask"]).reshape(-1).astype(bool)
        if not mask.any():
            raise ValueError("no legal action: the budget is spent")
        capacity = tree.capacity
        if self._features is None or self._features.capacity != capacity:
            self._features = NodeFeatures(capacity)
        task, frames = _task_of(tree)
        full = {**obs, **self._features.of(tree, task, frames)}
        batch = {k: torch.as_tensor(np.asarray(v))[None] for k, v in full.items()}
        with torch.no_grad():
            logits = action_logits(self.policy, batch)[0].double().numpy()
        logits[~mask] = -np.inf
        if self.deterministic:
            flat = int(np.argmax(logits))
        else:
            p = np.exp(logits - logits.max())
            flat = int(self.rng(tree).choice(len(p), p=p / p.sum()))
        op, node = divmod(flat, capacity)
        return [make_action(op, node, capacity)]

    def _params(self) -> dict:
        return {"seed": self.seed, "path": str(self.path), "deterministic": self.deterministic}


def _task_of(tree):
    """The tree's task spec and frames per candidate (for an unregistered task: zeros for
    its dimensions, which the policy then reads as an unknown task)."""
    import types

    import envs

    frames = tree.settings.get("frames_per_candidate")
    try:
        task = envs.make_task(tree.task)
    except KeyError:
        return types.SimpleNamespace(observation_dim=0, action_dim=0), int(frames or 1)
    return task, task.frames(frames)


def load_policy(path: Path):
    """The policy of a saved MaskablePPO model; a clear error if it is missing or not one."""
    if not path.is_file():
        raise FileNotFoundError(f"no learned searcher at {path}: train one with "
                                "examples/train_searcher.py (it saves a .zip), or pass the "
                                "path of one")
    from sb3_contrib import MaskablePPO

    from agents.learned_policy import TreePolicy

    try:
        model = MaskablePPO.load(path, device="cpu")
    except Exception as exc:  # noqa: BLE001 - any unreadable file means the same to a user
        raise ValueError(f"{path} is not a saved MaskablePPO model ({type(exc).__name__}: "
                         f"{exc})") from None
    if not isinstance(model.policy, TreePolicy):
        raise ValueError(f"{path} holds a {type(model.policy).__name__}, not the TreePolicy "
                         "of agents.learned_policy (train it with examples/train_searcher.py)")
    model.policy.set_training_mode(False)
    return model.policy
