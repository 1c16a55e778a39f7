"""A trained policy, kept small: the actor's mean network and the observation normalizer.

A training keeps its final policy in ``TrainingResult.policy`` as a JSON-ready dict
(:meth:`Policy.to_dict`: the weights as base64 float32), so that it travels with the result
from a worker, through the training cache and into the run folder. :class:`Policy` acts as
the training's final evaluation does: the deterministic action, the mean of the Gaussian.

>>> policy = Policy.from_dict(result.policy)                        # doctest: +SKIP
>>> action = policy.act(observation)                                # doctest: +SKIP
"""

from __future__ import annotations

import base64
import dataclasses
import json
from pathlib import Path

import numpy as np
import torch
from torch import nn

from rf_gym.training.activations import ACTIVATIONS, BATCH_INVARIANT
from rf_gym.training.normalize import EPSILON, ObservationNormalizer
from rf_gym.training.ppo import PPOConfig

FORMAT = 1
"""The version of the stored form (:meth:`Policy.to_dict`)."""


@dataclasses.dataclass(frozen=True, eq=False)
class Policy:
    """The deterministic policy of one trained seed.

    Attributes:
        obs_dim: Observation size.
        act_dim: Action size (actions in ``[-1, 1]``).
        hidden_sizes: Widths of the mean network's hidden layers.
        activation: Hidden activation (a key of ``ppo.ACTIVATIONS``).
        weights: The mean network's state dict, as float32 arrays.
        obs_mean: The normalizer's running mean (None: observations are not normalized).
        obs_var: The normalizer's running variance.
        clip: The normalizer's clip of normalized observations.
    """

    obs_dim: int
    act_dim: int
    hidden_sizes: tuple[int, ...]
    activation: str
    weights: dict[str, np.ndarray]
    obs_mean: np.ndarray | None = None
    obs_var: np.ndarray | None = None
    clip: float = 10.0

    @classmethod
    def from_training(cls, actor, normalizer: ObservationNormalizer | None,
                      cfg: PPOConfig) -> Policy:
        """The policy of a trained ``actor`` (a ``make_actor_critic`` actor) and its
        observation normalizer."""
        mean_net = actor[0].module[0]
        weights = {k: v.detach().cpu().numpy().astype(np.float32).copy()
                   for k, v in mean_net.state_dict().items()}
        first, last = mean_net[0], mean_net[-1]
        stats = (None, None) if normalizer is None else (normalizer.rms.mean.copy(),
                                                         normalizer.rms.var.copy())
        return cls(first.in_features, last.out_features, tuple(cfg.hidden_sizes),
                   cfg.activation, weights, *stats,
                   normalizer.clip if normalizer is not None else 10.0)

    def network(self) -> nn.Sequential:
        """The mean network with its weights loaded."""
        layers: list[nn.Module] = []
        n_in = self.obs_dim
        for width in self.hidden_sizes:
            act = ACTIVATIONS[self.activation]
            layers += [nn.Linear(n_in, width), BATCH_INVARIANT.get(act, act)()]
            n_in = width
        layers.append(nn.Linear(n_in, self.act_dim))
        net = nn.Sequential(*layers)
        net.load_state_dict({k: torch.from_numpy(v) for k, v in self.weights.items()})
        return net.eval()

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        """``obs`` as the trained networks saw it."""
        if self.obs_mean is None:
            return np.asarray(obs, np.float32)
        scaled = (obs - self.obs_mean) / np.sqrt(self.obs_var + EPSILON)
        return np.clip(scaled, -self.clip, self.clip).astype(np.float32)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The deterministic action in ``[-1, 1]^act_dim`` for an observation (or a batch)."""
        net = self.__dict__.get("_net")
        if net is None:
            net = self.network()
            object.__setattr__(self, "_net", net)
        with torch.no_grad():
            loc = net(torch.from_numpy(self.normalize(np.asarray(obs))))
        return loc.clamp(-1.0, 1.0).numpy()

    def to_dict(self) -> dict:
        """A JSON-ready dict (arrays as base64 float32 or float64)."""
        return {"format": FORMAT, "obs_dim": self.obs_dim, "act_dim": self.act_dim,
                "hidden_sizes": list(self.hidden_sizes), "activation": self.activation,
                "weights": {k: _encode(v) for k, v in self.weights.items()},
                "obs_mean": None if self.obs_mean is None else _encode(self.obs_mean),
                "obs_var": None if self.obs_var is None else _encode(self.obs_var),
                "clip": self.clip}

    @classmethod
    def from_dict(cls, record: dict) -> Policy:
        """The inverse of :meth:`to_dict`.

        Raises:
            ValueError: ``record`` is not a stored policy of a known format.
        """
        if not isinstance(record, dict) or record.get("format") != FORMAT:
            raise ValueError(f"not a stored policy of format {FORMAT}")
        stats = [None if record[k] is None else _decode(record[k])
                 for k in ("obs_mean", "obs_var")]
        return cls(int(record["obs_dim"]), int(record["act_dim"]),
                   tuple(int(w) for w in record["hidden_sizes"]), record["activation"],
                   {k: _decode(v) for k, v in record["weights"].items()}, *stats,
                   float(record["clip"]))

    def save(self, path: str | Path) -> Path:
        """Writes the policy to ``path`` as JSON."""
        path = Path(path)
        path.write_text(json.dumps(self.to_dict()))
        return path

    @classmethod
    def load(cls, path: str | Path) -> Policy:
        """Reads a policy :meth:`save` wrote."""
        return cls.from_dict(json.loads(Path(path).read_text()))

    def __repr__(self) -> str:
        stats = "normalized" if self.obs_mean is not None else "raw"
        return (f"Policy(obs_dim={self.obs_dim}, act_dim={self.act_dim}, "
                f"hidden_sizes={self.hidden_sizes}, activation={self.activation!r}, {stats})")


def _encode(array: np.ndarray) -> dict:
    array = np.ascontiguousarray(array)
    return {"dtype": str(array.dtype), "shape": list(array.shape),
            "data": base64.b64encode(array.tobytes()).decode("ascii")}


def _decode(record: dict) -> np.ndarray:
    raw = base64.b64decode(record["data"])
    return np.frombuffer(raw, dtype=np.dtype(record["dtype"])).reshape(record["shape"]).copy()
