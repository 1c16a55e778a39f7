"""PPO from TorchRL's parts: its policy and value modules, ``GAE`` and ``ClipPPOLoss``.

Experience comes from :class:`~rf_gym.training.rollout.Rollout` (a tight loop over the batched
simulator, measured faster than TorchRL's ``Collector`` in ``benchmarks/inner_loop.py``). The
loss is built with the options that cost time per minibatch switched off when unused (sampled
entropy at zero coefficient, explained-variance logging, functional parameter copies), and
the optimizer is fused Adam.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Mapping

import torch
from tensordict import TensorDictBase
from tensordict.nn import AddStateIndependentNormalScale, TensorDictModule
from torch import nn
from torchrl.data import Bounded
from torchrl.modules import IndependentNormal, ProbabilisticActor, ValueOperator
from torchrl.objectives import ClipPPOLoss

from envs.spec import PPO_TUNABLE
from rf_gym.training.activations import ACTIVATIONS

CRITIC_LOSSES = ("smooth_l1", "l2", "l1")
"""The value losses ClipPPOLoss takes (``loss_critic_type``)."""
TASK_TUNED: dict[str, float] = {name: t.usual for name, t in PPO_TUNABLE.items()}
"""The fields a task may set (``TaskSpec.ppo_defaults``, :data:`envs.spec.PPO_TUNABLE`), with
the value a task that sets none trains with."""
LOSS_KEYS = ("observation", "action", "action_log_prob", "advantage", "value_target")
"""What ClipPPOLoss reads once GAE has run; minibatches carry nothing else (indexing the
whole collected TensorDict costs ~35x more per minibatch)."""


@dataclasses.dataclass
class PPOConfig:
    """PPO hyperparameters. The defaults were chosen by ``benchmarks/tune_defaults.py`` (the
    best score after 60 s of one worker, over cartpole-swingup, cheetah-run and walker-walk)."""

    num_envs: int = 64
    """Task copies stepped together (the batch size B)."""
    frames_per_batch: int = 4096
    """Frames collected between two updates (across all copies)."""
    epochs: int = 5
    """Passes over each batch."""
    minibatch_size: int = 1024
    """Frames per gradient step."""
    lr: float = 1e-3
    """Adam learning rate."""
    anneal_lr: bool = False
    """Decay the learning rate linearly to 0 over the training (its frames, or its time
    budget when that binds first), as CleanRL's PPO does; from ``anneal_from`` on."""
    anneal_from: float = 0.0
    """With ``anneal_lr``, the fraction of the training the learning rate stays constant
    for before its linear decay to 0 begins (0: from the start, as CleanRL's PPO)."""
    gamma: float | None = None
    """Discount factor of GAE and of the reward scaler's returns; None: the task's own (its
    ``ppo_defaults``), else 0.99 (:data:`TASK_TUNED`)."""
    gae_lambda: float = 0.95
    """GAE lambda."""
    clip_epsilon: float | None = None
    """PPO ratio clipping; None: the task's own (its ``ppo_defaults``), else 0.2
    (:data:`TASK_TUNED`)."""
    entropy_coeff: float = 0.0
    """Entropy bonus weight (0 disables the entropy term entirely)."""
    critic_coeff: float = 0.5
    """Value loss weight."""
    critic_loss: str = "smooth_l1"
    """Value loss: smooth_l1 (robust to the reward scales candidates produce) or l2."""
    max_grad_norm: float = 0.5
    """Gradient clipping norm."""
    hidden_sizes: tuple[int, ...] = (64, 64)
    """Hidden layer widths of the actor and the critic MLPs."""
    activation: str = "tanh"
    """Hidden activation: tanh, relu or elu."""
    init_log_std: float | None = None
    """Initial log standard deviation of the Gaussian policy; None: the task's own (its
    ``ppo_defaults``), else 0 (:data:`TASK_TUNED`)."""
    normalize_observations: bool = True
    """Normalize observations by their running mean and std (Gymnasium's
    NormalizeObservation)."""
    scale_rewards: bool = True
    """Divide rewards by the running std of the discounted return (Gymnasium's
    NormalizeReward), so any reward scale trains alike; the feedback reports the reward's
    components unscaled and says that its total is the scaled reward PPO learned from."""
    backend: str = "auto"
    """Simulator backend: `auto` (the task's batched MuJoCo backend if it has one), `batched`
    or `instances` (per-copy reference implementations)."""
    physics_threads: int = 1
    """Threads of a batched simulator (a training worker owns one core)."""
    eval_episodes: int = 8
    """Deterministic evaluation episodes for the final score."""
    compile: bool = False
    """torch.compile the minibatch step. A worker process compiles it once and reuses it for
    every later training with the same network and loss settings (``build_learner``)."""

    def __post_init__(self) -> None:
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {sorted(ACTIVATIONS)}, "
                             f"got {self.activation!r}")
        for name in ("num_envs", "frames_per_batch", "epochs", "minibatch_size",
                     "physics_threads", "eval_episodes"):
            if getattr(self, name) < 1:
                raise ValueError(f"PPOConfig.{name} must be >= 1, got {getattr(self, name)}")
        if self.backend not in ("auto", "batched", "instances"):
            raise ValueError(f"PPOConfig.backend must be auto, batched or instances, "
                             f"got {self.backend!r}")
        for name, t in PPO_TUNABLE.items():
            value = getattr(self, name)
            if value is not None and not t.low < value <= t.high:
                raise ValueError(f"PPOConfig.{name} must be in ({t.low:g}, {t.high:g}] or "
                                 f"None (the task's own), got {value}")
        for name, high in (("lr", 1.0), ("max_grad_norm", float("inf"))):
            value = getattr(self, name)
            if not 0.0 < value <= high:  # NaN fails too
                raise ValueError(f"PPOConfig.{name} must be in (0, {high:g}], got {value}")
        if not 0.0 <= self.gae_lambda <= 1.0:
            raise ValueError(f"PPOConfig.gae_lambda must be in [0, 1], got {self.gae_lambda}")
        for name in ("critic_coeff", "entropy_coeff"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"PPOConfig.{name} must be >= 0, got {getattr(self, name)}")
        if self.critic_loss not in CRITIC_LOSSES:
            raise ValueError(f"PPOConfig.critic_loss must be one of {', '.join(CRITIC_LOSSES)}, "
                             f"got {self.critic_loss!r}")
        if not self.hidden_sizes or any(int(w) != w or w < 1 for w in self.hidden_sizes):
            raise ValueError(f"PPOConfig.hidden_sizes must be one or more widths >= 1, "
                             f"got {self.hidden_sizes}")
        if not 0.0 <= self.anneal_from < 1.0:
            raise ValueError(f"PPOConfig.anneal_from must be in [0, 1), got {self.anneal_from}")
        if self.frames_per_batch % self.num_envs:
            raise ValueError(f"frames_per_batch ({self.frames_per_batch}) must be a multiple "
                             f"of num_envs ({self.num_envs})")

    def for_task(self, defaults: Mapping[str, float]) -> PPOConfig:
        """This configuration with each field it leaves to the task (None) filled in: the
        task's ``ppo_defaults`` value, else the usual one (:data:`TASK_TUNED`)."""
        unknown = sorted(set(defaults) - set(TASK_TUNED))
        if unknown:
            raise ValueError(f"a task's ppo_defaults may set only {sorted(TASK_TUNED)}, "
                             f"got {unknown}")
        filled = {name: float(defaults.get(name, usual)) for name, usual in TASK_TUNED.items()
                  if getattr(self, name) is None}
        return dataclasses.replace(self, **filled) if filled else self

    def left_to_task(self) -> list[str]:
        """The fields this configuration leaves to the task (None), in :data:`TASK_TUNED`."""
        return [name for name in TASK_TUNED if getattr(self, name) is None]


def mlp(n_in: int, n_out: int, cfg: PPOConfig, out_gain: float) -> nn.Sequential:
    """The MLP of the actor and the critic: ``cfg.hidden_sizes`` and ``cfg.activation``,
    orthogonal weights (gain sqrt(2), ``out_gain`` for the last layer) and zero biases."""
    layers: list[nn.Module] = []
    for width in cfg.hidden_sizes:
        layers += [nn.Linear(n_in, width), ACTIVATIONS[cfg.activation]()]
        n_in = width
    layers.append(nn.Linear(n_in, n_out))
    for layer in layers:
        if isinstance(layer, nn.Linear):
            nn.init.orthogonal_(layer.weight, gain=2**0.5)
            nn.init.zeros_(layer.bias)
    nn.init.orthogonal_(layers[-1].weight, gain=out_gain)
    return nn.Sequential(*layers)


def make_actor_critic(obs_dim: int, act_dim: int, cfg: PPOConfig, device: torch.device):
    """Gaussian actor with a state-independent scale and a value critic, from a configuration
    resolved for its task (``cfg.for_task(spec.ppo_defaults)``: the task may set the initial
    log standard deviation)."""
    if cfg.init_log_std is None:
        raise ValueError("make_actor_critic needs a PPOConfig resolved for its task, but it "
                         "leaves ['init_log_std'] to the task (None); pass "
                         "cfg.for_task(spec.ppo_defaults)")
    body = nn.Sequential(
        mlp(obs_dim, act_dim, cfg, out_gain=0.01),
        AddStateIndependentNormalScale(act_dim, init_value=cfg.init_log_std, scale_mapping="exp"),
    ).to(device)
    actor = ProbabilisticActor(
        TensorDictModule(body, in_keys=["observation"], out_keys=["loc", "scale"]),
        in_keys=["loc", "scale"],
        spec=Bounded(-1.0, 1.0, (act_dim,), dtype=torch.float32, device=device),
        distribution_class=IndependentNormal,
        return_log_prob=True,
    )
    critic = ValueOperator(mlp(obs_dim, 1, cfg, out_gain=1.0).to(device), in_keys=["observation"])
    return actor, critic


def make_loss(actor, critic, cfg: PPOConfig) -> ClipPPOLoss:
    """ClipPPOLoss with per-minibatch extras off, and a GAE value estimator, from a
    configuration resolved for its task (``cfg.for_task(spec.ppo_defaults)``): the loss does
    not know the task, so it refuses to guess its clip or discount."""
    left = cfg.left_to_task()
    if left:
        raise ValueError(f"make_loss needs a PPOConfig resolved for its task, but it leaves "
                         f"{left} to the task (None); pass cfg.for_task(spec.ppo_defaults)")
    loss = ClipPPOLoss(
        actor,
        critic,
        clip_epsilon=cfg.clip_epsilon,
        entropy_bonus=cfg.entropy_coeff > 0,
        entropy_coeff=cfg.entropy_coeff if cfg.entropy_coeff > 0 else None,
        critic_coeff=cfg.critic_coeff,
        loss_critic_type=cfg.critic_loss,
        normalize_advantage=True,
        log_explained_variance=False,
        functional=False,
    )
    loss.set_keys(sample_log_prob="action_log_prob")
    loss.make_value_estimator(gamma=cfg.gamma, lmbda=cfg.gae_lambda)
    return loss


def _minibatches(data: TensorDictBase, cfg: PPOConfig, gen: torch.Generator
                 ) -> Iterator[TensorDictBase]:
    flat = data.reshape(-1).select(*LOSS_KEYS)
    n = flat.shape[0]
    for _ in range(cfg.epochs):
        perm = torch.randperm(n, generator=gen).to(flat.device)  # CPU generator, any device
        shuffled = flat[perm]  # one gather per epoch; each minibatch is then a slice (a view)
        for start in range(0, n - cfg.minibatch_size + 1, cfg.minibatch_size):
            yield shuffled[start:start + cfg.minibatch_size]


class PPOUpdater:
    """Owns the loss, the optimizer and one update step over a collected batch."""

    def __init__(self, actor, critic, cfg: PPOConfig, seed: int) -> None:
        self.cfg = cfg
        self.loss = make_loss(actor, critic, cfg)
        params = list(self.loss.parameters())
        self.optim = torch.optim.Adam(params, lr=cfg.lr, fused=True)  # CPU and CUDA
        self.params = params
        self.gen = torch.Generator().manual_seed(seed)
        self._terms = ["loss_objective", "loss_critic"] + (
            ["loss_entropy"] if cfg.entropy_coeff > 0 else [])
        self._backward = torch.compile(self._loss_backward) if cfg.compile else \
            self._loss_backward

    def _loss_backward(self, batch: TensorDictBase) -> torch.Tensor:
        """The compiled part: the loss and its gradients (the optimizer step stays eager, so
        an annealed learning rate never triggers a recompile)."""
        out = self.loss(batch)
        losses = torch.stack([out[k] for k in self._terms])
        losses.sum().backward()
        return losses.detach()

    def _step(self, batch: TensorDictBase) -> torch.Tensor:
        losses = self._backward(batch)
        nn.utils.clip_grad_norm_(self.params, self.cfg.max_grad_norm)
        self.optim.step()
        self.optim.zero_grad(set_to_none=True)
        return losses

    def reset(self, seed: int) -> None:
        """A fresh optimizer (moments and step counts zeroed in place, so a compiled step sees
        the same state layout), learning rate and minibatch order, for a new training."""
        for group in self.optim.param_groups:
            group["lr"] = self.cfg.lr
        for state in self.optim.state.values():
            for value in state.values():
                if torch.is_tensor(value):
                    value.zero_()
        self.optim.zero_grad(set_to_none=True)
        self.gen.manual_seed(seed)

    def set_progress(self, fraction: float) -> None:
        """With ``anneal_lr``, the learning rate for training ``fraction`` done."""
        if self.cfg.anneal_lr:
            start = self.cfg.anneal_from
            lr = self.cfg.lr * min(max((1.0 - fraction) / (1.0 - start), 0.0), 1.0)
            for group in self.optim.param_groups:
                group["lr"] = lr

    def update(self, data: TensorDictBase) -> dict[str, float]:
        """GAE over the batch, then ``epochs`` passes of clipped-PPO minibatch steps."""
        with torch.no_grad():
            self.loss.value_estimator(data)
        totals = torch.zeros(len(self._terms), device=data.device)
        steps = 0
        for batch in _minibatches(data, self.cfg, self.gen):
            totals += self._step(batch)
            steps += 1
        return {k: float(v) / max(steps, 1) for k, v in zip(self._terms, totals, strict=True)}


_REUSABLE: dict[str, tuple[ProbabilisticActor, ValueOperator, PPOUpdater]] = {}
_PER_TRAINING = ("num_envs", "frames_per_batch", "epochs", "eval_episodes", "backend",
                 "physics_threads", "init_log_std", "normalize_observations", "scale_rewards",
                 "lr", "anneal_lr", "anneal_from", "max_grad_norm")
"""PPOConfig fields that do not change the compiled update."""


def build_learner(obs_dim: int, act_dim: int, cfg: PPOConfig, device: torch.device,
                  seed: int, slot: int = 0
                  ) -> tuple[ProbabilisticActor, ValueOperator, PPOUpdater]:
    """The actor, the critic and the updater of one training, freshly initialized from the
    torch seed already set.

    With ``cfg.compile`` the process keeps them: a later training with the same shapes and
    loss settings gets the same modules, with freshly initialized weights copied in and the
    optimizer reset, so its compiled minibatch step is reused instead of compiled again;
    ``slot`` tells apart the seeds of one training, which each keep their own.
    """
    actor, critic = make_actor_critic(obs_dim, act_dim, cfg, device)
    if not cfg.compile:
        return actor, critic, PPOUpdater(actor, critic, cfg, seed)
    key = repr((slot, obs_dim, act_dim, str(device),
                dataclasses.replace(cfg, **{f: getattr(PPOConfig, f) for f in _PER_TRAINING})))
    if key not in _REUSABLE:
        _REUSABLE[key] = (actor, critic, PPOUpdater(actor, critic, cfg, seed))
        return _REUSABLE[key]
    kept_actor, kept_critic, updater = _REUSABLE[key]
    with torch.no_grad():
        kept_actor.load_state_dict(actor.state_dict())
        kept_critic.load_state_dict(critic.state_dict())
    updater.cfg = cfg
    updater.reset(seed)
    return kept_actor, kept_critic, updater
