"""Watching what a reward made the robot do: a video of a run's node (its kept policy, or
its reward trained again where none was kept), alone or beside the task's own reward.

>>> video_of_node("runs/demo").path                           # doctest: +SKIP
PosixPath('runs/demo/candidates/0007/video.mp4')
>>> video_of_node("runs/demo", beside="native").path          # doctest: +SKIP
PosixPath('runs/demo/candidates/0007/video-vs-native.mp4')
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import envs
from rf_gym.lab.folders import CANDIDATES_NAME
from rf_gym.lab.policies import policy_path
from rf_gym.lab.run_config import load_config
from rf_gym.lab.video import Panel, VideoError, VideoInfo, check_output, record
from rf_gym.meta.config import ConfigError
from rf_gym.search.node import Node
from rf_gym.search.tree import SearchTree

VIDEO_NAMES = ("video.mp4", "video.webp")
"""A node's own video in its ``candidates/<id>/`` folder (the report embeds it)."""
BESIDE = ("native", "sparse")
"""The task's own rewards a node's video can be set beside."""


@dataclasses.dataclass(frozen=True)
class VideoArgs:
    """Film a run's best reward (or any node's): its trained policy, drawn offscreen by
    MuJoCo, with the score and the reward's components on each frame."""

    run: Path
    """The run folder."""
    node: int | None = None
    """The node to film (default: the run's best)."""
    out: Path | None = None
    """The video file, .mp4 or .webp (default: the node's candidates/<id>/video.mp4)."""
    beside: str | None = None
    """Also train the task's native (or sparse) reward as the node was trained and film both
    side by side."""
    width: int = 320
    """Pixels across of each rollout."""
    height: int = 240
    """Pixels down."""
    steps: int | None = None
    """Control steps to film (default: the task's whole episode)."""

    def __post_init__(self) -> None:
        if self.node is not None and self.node < 1:
            raise ConfigError(f"invalid option node={self.node}: must be >= 1 (default: the "
                              "best)")
        if self.beside is not None and self.beside not in BESIDE:
            raise ConfigError(f"invalid option beside={self.beside!r}: must be one of "
                              f"{', '.join(BESIDE)}")
        for name in ("width", "height"):
            if getattr(self, name) < 16:
                raise ConfigError(f"invalid option {name}={getattr(self, name)}: must be >= 16")
        if self.steps is not None and self.steps < 1:
            raise ConfigError(f"invalid option steps={self.steps}: must be >= 1 (default: the "
                              "whole episode)")
        if self.out is not None:
            try:
                check_output(self.out)
            except VideoError as exc:
                raise ConfigError(f"invalid option out: {exc}") from None


def node_video_path(run_dir: str | Path, node_id: int) -> Path | None:
    """Node ``node_id``'s own video in the run folder, if it has one."""
    folder = Path(run_dir) / CANDIDATES_NAME / f"{node_id:04d}"
    return next((folder / n for n in VIDEO_NAMES if (folder / n).is_file()), None)


def video_of_node(run_dir: str | Path, node_id: int | None = None, out: str | Path | None = None,
                  beside: str | None = None, *, width: int = 320, height: int = 240,
                  steps: int | None = None, say: Callable[[str], None] = print) -> VideoInfo:
    """Films node ``node_id`` of a run (default: its best), beside ``beside`` if given.

    Raises:
        ConfigError: no such run, node, or trained candidate.
        VideoError: no offscreen OpenGL.
    """
    run_dir = Path(run_dir)
    cfg = load_config(run_dir)
    tree = SearchTree.load(run_dir)
    try:
        node = _node(tree, node_id, run_dir)
    finally:
        tree.close()
    spec = envs.make_task(cfg.search.task)
    seed = (node.seeds or [node.seed])[0]
    panels = [Panel(spec.name, _policy(run_dir, node, cfg.search.ppo, spec, say),
                    f"node {node.id} ({node.operator}), {spec.score_name} {node.score:.1f}",
                    node.code)]
    if beside is not None:
        say(f"training the {beside} reward as node {node.id} was trained ({node.frames:,} "
            f"frames, seed {seed}), to film beside it")
        result = _train(spec, beside, node.frames, seed, cfg.search.ppo)
        panels.append(Panel(spec.name, result.policy,
                            f"{beside} reward, {spec.score_name} {result.score:.1f}"))
    folder = run_dir / CANDIDATES_NAME / f"{node.id:04d}"
    out = Path(out) if out else folder / (f"video-vs-{beside}.mp4" if beside else VIDEO_NAMES[0])
    return record(panels, out, width=width, height=height, steps=steps)


def _node(tree: SearchTree, node_id: int | None, run_dir: Path) -> Node:
    if node_id is None:
        best = tree.best()
        if best is None:
            raise ConfigError(f"{run_dir}: no candidate trained successfully; nothing to film")
        return best
    if not 0 < node_id < len(tree):
        raise ConfigError(f"{run_dir}: node {node_id} is not a candidate (the tree has nodes "
                          f"1..{len(tree) - 1})")
    node = tree[node_id]
    if not node.ok:
        raise ConfigError(f"{run_dir}: node {node_id} has no trained policy (its status is "
                          f"{node.status})")
    return node


def _policy(run_dir: Path, node: Node, ppo, spec: envs.TaskSpec,
            say: Callable[[str], None]) -> dict:
    import json

    path = policy_path(run_dir, node)
    if path.is_file():
        return json.loads(path.read_text())
    seed = (node.seeds or [node.seed])[0]
    say(f"node {node.id} kept no policy (a training from before policies were kept); "
        f"training its reward again ({node.frames:,} frames, seed {seed})")
    from rf_gym.reward import compile_reward

    policy = _train(spec, compile_reward(node.code, spec), node.frames, seed, ppo).policy
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(policy))
    return policy


def _train(spec: envs.TaskSpec, reward, frames: int, seed: int, ppo):
    from rf_gym.training import TrainingPlan, train

    result = train(spec, reward, TrainingPlan(frames=frames, seeds=(seed,), ppo=ppo))
    if not result.ok:
        raise ConfigError(f"the training to film failed: {result.error}")
    return result


def cmd_video(args: VideoArgs) -> int:
    """``rf-gym video``: writes the video and prints its path and what it shows."""
    if not args.run.is_dir():
        raise ConfigError(f"--run: {args.run} is not a run folder")
    try:
        info = video_of_node(args.run, args.node, args.out, args.beside, width=args.width,
                             height=args.height, steps=args.steps)
    except (VideoError, FileNotFoundError) as exc:
        raise ConfigError(f"{exc}") from None
    scores = ", ".join(f"{s:.1f}" for s in info.scores)
    print(f"video: {info.path} ({info.frames} frames, {info.width}x{info.height}, "
          f"{info.fps:.0f} fps; task score over the filmed steps: {scores})")
    return 0
