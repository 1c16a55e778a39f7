"""The policy network of the ``learned`` searcher: one shared scorer for every tree node.

A tree's nodes have no fixed meaning by position, so a policy that reads the observation as
one flat vector must learn the same rule once per slot. Here each node slot is described by
the same features (its score relative to the best and the mean, depth, visits, operator,
status, self-verify, the feedback's flags, which operators are legal on it) and one small
network, shared by all slots, scores the five operators on it; the flat action
``operator * N + node`` takes the matching logit. The value head reads the same node
features, pooled (mean and max), with the tree's global features. It plugs into
``sb3_contrib.MaskablePPO`` as a policy class, so masking, PPO and saving are the library's.
"""

from __future__ import annotations

import torch
from gymnasium import spaces
from sb3_contrib.common.maskable.policies import MaskableActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from rf_gym.search.tree import STATUS_FAILED

OPERATORS = 5
OPERATOR_CODES = 6  # -1 (the root) and the five operators
STATUS_CODES = 4
NODE_FEATURES = 14 + OPERATOR_CODES + STATUS_CODES + OPERATORS
GLOBAL_FEATURES = 8


def node_features(obs: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
    """``([B, N, NODE_FEATURES], [B, GLOBAL_FEATURES])`` from a FlatActions observation."""
    score, status = obs["score"], obs["status"].long()
    batch, n = score.shape
    exists = (status > 0).float()
    scored = exists * (status != STATUS_FAILED).float()
    count = exists.sum(1, keepdim=True).clamp(min=1)
    best = (score * scored).max(1, keepdim=True).values
    mean = (score * scored).sum(1, keepdim=True) / scored.sum(1, keepdim=True).clamp(min=1)
    slot = torch.arange(n, device=score.device).expand(batch, n)
    mask = obs["action_mask"].reshape(batch, OPERATORS, n).transpose(1, 2).float()
    per_node = [
        exists, (slot == 0).float(), score, score - best, score - mean,
        (score >= best - 1e-6).float() * scored, obs["depth"].float() / 10,
        obs["visits"].float() / n, obs["self_verify"].float(),
        obs["components"].float() / 8, obs["flat_component"].float(),
        obs["dominant_component"].float(), (obs["failure"] > 0).float(), obs["frames"].float(),
    ]
    operator = nn.functional.one_hot(obs["operator"].long() + 1, OPERATOR_CODES).float()
    status_1h = nn.functional.one_hot(status.clamp(0, STATUS_CODES - 1), STATUS_CODES).float()
    nodes = torch.cat([torch.stack(per_node, -1), operator, status_1h, mask], -1)
    task = obs["task"].float()
    glob = torch.cat([obs["budget_left"].float() / n, count / n, best, mean,
                      task[:, :1] / 100, task[:, 1:2] / 10, task[:, 2:3] / 10,
                      torch.ones_like(best)], -1)
    return nodes, glob


class TreeFeatures(BaseFeaturesExtractor):
    """Flattens ``node_features`` (node block, then the global block) for SB3."""

    def __init__(self, observation_space: spaces.Dict) -> None:
        self.capacity = int(observation_space["score"].shape[0])
        super().__init__(observation_space, self.capacity * NODE_FEATURES + GLOBAL_FEATURES)

    def forward(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        nodes, glob = node_features(obs)
        return torch.cat([nodes.flatten(1), glob], -1)


def _split(flat: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The node block ``[B, N, F]`` and the global block of flat features, for any ``N``
    (a policy trained on one budget acts on trees of another)."""
    capacity = (flat.shape[1] - GLOBAL_FEATURES) // NODE_FEATURES
    nodes = flat[:, :capacity * NODE_FEATURES].reshape(-1, capacity, NODE_FEATURES)
    return nodes, flat[:, capacity * NODE_FEATURES:]


class NodeScorer(nn.Module):
    """Logits ``[B, 5 * N]`` (operator-major) from the flat features, one MLP for all
    nodes."""

    def __init__(self, hidden: int = 64) -> None:
        super().__init__()
        self.net = nn.Sequential(nn.Linear(NODE_FEATURES + GLOBAL_FEATURES, hidden), nn.Tanh(),
                                 nn.Linear(hidden, hidden), nn.Tanh(),
                                 nn.Linear(hidden, OPERATORS))
        nn.init.orthogonal_(self.net[-1].weight, gain=0.01)
        nn.init.zeros_(self.net[-1].bias)

    def forward(self, flat: torch.Tensor) -> torch.Tensor:
        nodes, glob = _split(flat)
        both = torch.cat([nodes, glob[:, None, :].expand(-1, nodes.shape[1], -1)], -1)
        return self.net(both).transpose(1, 2).flatten(1)


class PooledValue(nn.Module):
    """Mean- and max-pooled node features with the global ones (the value net's input)."""

    latent_dim = 2 * NODE_FEATURES + GLOBAL_FEATURES

    def forward(self, flat: torch.Tensor) -> torch.Tensor:
        nodes, glob = _split(flat)
        exists = nodes[..., :1]
        mean = (nodes * exists).sum(1) / exists.sum(1).clamp(min=1)
        top = (nodes + (exists - 1) * 1e3).max(1).values
        return torch.cat([mean, top, glob], -1)


class _Extractor(nn.Module):
    """SB3's ``mlp_extractor`` shape: the raw features for the policy, pooled for the value."""

    def __init__(self, capacity: int, hidden: int = 64) -> None:
        super().__init__()
        self.pool = PooledValue()
        self.value = nn.Sequential(nn.Linear(self.pool.latent_dim, hidden), nn.Tanh(),
                                   nn.Linear(hidden, hidden), nn.Tanh())
        self.latent_dim_pi = capacity * NODE_FEATURES + GLOBAL_FEATURES
        self.latent_dim_vf = hidden

    def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return features, self.forward_critic(features)

    def forward_actor(self, features: torch.Tensor) -> torch.Tensor:
        return features

    def forward_critic(self, features: torch.Tensor) -> torch.Tensor:
        return self.value(self.pool(features))


class TreePolicy(MaskableActorCriticPolicy):
    """``MaskableActorCriticPolicy`` with the shared node scorer (see the module docstring).
    Use as ``MaskablePPO(TreePolicy, env)`` on a :class:`rf_gym.meta.rl.FlatActions` env.

    ``zero_value_head=True`` starts the value head's output layer at zero, so the value of
    every tree starts at 0: a meta-step's reward is small and mostly 0, and an untrained
    head's varying outputs would otherwise steer the first updates as much as the rewards."""

    def __init__(self, observation_space: spaces.Dict, action_space: spaces.Discrete,
                 lr_schedule, zero_value_head: bool = False, **kwargs) -> None:
        kwargs.setdefault("features_extractor_class", TreeFeatures)
        kwargs.setdefault("ortho_init", False)
        self.zero_value_head = zero_value_head  # read by _build, which the base class calls
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)

    def _build_mlp_extractor(self) -> None:
        self.mlp_extractor = _Extractor(self.features_extractor.capacity)

    def _build(self, lr_schedule) -> None:
        super()._build(lr_schedule)
        self.action_net = NodeScorer()
        if self.zero_value_head:
            nn.init.zeros_(self.value_net.weight)
            nn.init.zeros_(self.value_net.bias)
        self.optimizer = self.optimizer_class(self.parameters(), lr=lr_schedule(1),
                                              **self.optimizer_kwargs)


SHORT_TRAINING = dict(gamma=0.0, n_steps=128, batch_size=128, n_epochs=10,
                      policy_kwargs=dict(zero_value_head=True))
"""``learner`` settings for a training of a few hundred meta-steps: each step scored by its
own gain (no discount past it), each update made on one whole rollout of 128 steps, and the
value head started at zero (:class:`TreePolicy`). ``benchmarks/learned_searcher.py
--short-training`` measures what they gain over random."""


def learner(env, budget: int, seed: int = 0, **settings):
    """``sb3_contrib.MaskablePPO`` with :class:`TreePolicy` and the settings the packaged
    searcher was trained with, on a (vector) env of :class:`rf_gym.meta.rl.FlatActions` at
    ``budget``: a rollout of four episodes, the undiscounted return (the best node's score
    when the budget is spent); ``settings`` (MaskablePPO's keywords) replace any of them."""
    from sb3_contrib import MaskablePPO
    from stable_baselines3.common.logger import Logger

    shipped = dict(n_steps=max(budget * 4, 32), batch_size=64, n_epochs=8, learning_rate=3e-3,
                   gamma=1.0, gae_lambda=0.95, ent_coef=0.0)
    model = MaskablePPO(TreePolicy, env, **{**shipped, **settings}, seed=seed, device="cpu",
                        verbose=0)
    # SB3's own logger makes an empty tempdir/SB3-<time> folder at every learn(); log nowhere.
    model.set_logger(Logger(folder=None, output_formats=[]))
    return model


def train_on_surrogate(tasks, budget: int, steps: int, seed: int = 0, **settings):
    """A :func:`learner` trained for ``steps`` meta-steps on the surrogate meta-envs of
    ``tasks`` (one env each, :func:`rf_gym.meta.rl.surrogate_env`: the return is the best node's
    noise-free estimate)."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    from rf_gym.meta.rl import surrogate_env

    venv = DummyVecEnv([lambda t=t: surrogate_env(t, budget) for t in tasks])
    model = learner(venv, budget, seed, **settings)
    model.learn(total_timesteps=steps)
    venv.close()
    return model


def action_logits(policy: TreePolicy, obs: dict[str, torch.Tensor]) -> torch.Tensor:
    """The policy's logits ``[B, 5 * N]`` for observations of any tree capacity ``N``
    (SB3's ``predict`` would insist on the capacity it was trained with)."""
    features = policy.features_extractor(obs)
    return policy.action_net(policy.mlp_extractor.forward_actor(features))
