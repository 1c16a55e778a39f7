"""The frames of a video (run in the process :mod:`rf_gym.lab.video` starts with a GL backend):
each panel's policy steps its task, MuJoCo draws it, and its caption is written on it — the
label, the task's score so far and the reward's value and components at that step."""

from __future__ import annotations

import json
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

import envs
from rf_gym.lab.video import NO_GL_HINT, Panel, write_video
from rf_gym.training.policy_io import Policy

CAPTION_ALPHA = 160
"""Opacity (of 255) of the dark box behind a caption."""


class NoGL(Exception):
    """MuJoCo's renderer found no OpenGL to draw with."""


class _Rollout:
    """One panel's episode: a task instance, its policy, and the reward it shows."""

    def __init__(self, panel: Panel, width: int, height: int) -> None:
        self.spec = envs.make_task(panel.task)
        self.instance = self.spec.make()
        self.policy = Policy.from_dict(panel.policy)
        self.program = None
        if panel.code is not None:
            from rf_gym.reward import compile_reward

            self.program = compile_reward(panel.code, self.spec)
        self.panel, self.width, self.height = panel, width, height
        self.obs, self.state = self.instance.reset(seed=panel.seed)
        self.score, self.done, self.steps = 0.0, False, 0
        self.shown: dict[str, float] = {}

    @property
    def dt(self) -> float:
        return self.instance.control_timestep or 0.04

    def step(self) -> None:
        if self.done:
            return
        action = self.policy.act(self.obs[None])[0]
        out = self.instance.step(action)
        self.steps += 1
        self.score = self.score + out.fitness if self.spec.score_reduction == "sum" \
            else max(self.score, out.fitness)
        self.shown = self._reward(out.state, action, out.native_reward)
        self.obs, self.state = out.observation, out.state
        self.done = out.terminated or out.diverged

    def _reward(self, state: dict, action: np.ndarray, native: float) -> dict[str, float]:
        if self.program is None:
            return {"native reward": native}
        import torch

        batch = {k: torch.from_numpy(np.asarray(v, np.float32)[None]) for k, v in state.items()}
        try:
            total, parts = self.program(batch, torch.from_numpy(action[None].astype(np.float32)))
        except Exception:  # noqa: BLE001 - a reward that fails here still shows its rollout
            return {"reward": math.nan}
        shown = {"reward": float(total.reshape(-1)[0])}
        shown |= {k: float(v.reshape(-1)[0]) for k, v in (parts or {}).items()}
        return shown

    def frame(self) -> np.ndarray:
        try:
            image = self.instance.render(self.width, self.height)
        except Exception as exc:  # noqa: BLE001 - every GL failure reads the same to a user
            raise NoGL(_first_line(exc)) from None
        return caption(np.ascontiguousarray(image), self.lines())

    def lines(self) -> list[str]:
        end = " (episode over)" if self.done else ""
        rows = [self.panel.label,
                f"{self.spec.score_name} {self.score:.1f}, step {self.steps}{end}"]
        return rows + [f"{name} {value:+.3f}" for name, value in self.shown.items()]

    def close(self) -> None:
        self.instance.close()


def check_gl() -> None:
    """Raises :class:`NoGL` unless MuJoCo can make an offscreen OpenGL context (dm-control
    would fail at its import, with a traceback, where this fails)."""
    try:
        import mujoco

        context = mujoco.GLContext(16, 16)
        context.make_current()
        context.free()
    except Exception as exc:  # noqa: BLE001 - every GL failure reads the same to a user
        raise NoGL(_first_line(exc)) from None


def _first_line(exc: Exception) -> str:
    return f"{type(exc).__name__}: {exc}".splitlines()[0]


def caption(image: np.ndarray, lines: Sequence[str]) -> np.ndarray:
    """``image`` with ``lines`` written top left on a translucent dark box."""
    from PIL import Image, ImageDraw, ImageFont

    size = max(8, image.shape[0] // 22)
    font = ImageFont.load_default(size=size)
    base = Image.fromarray(image).convert("RGBA")
    layer = Image.new("RGBA", base.size, (0, 0, 0, 0))
    draw = ImageDraw.Draw(layer)
    step = size + 2
    width = max(draw.textlength(line, font=font) for line in lines) + 8
    draw.rectangle((0, 0, width, step * len(lines) + 6), fill=(0, 0, 0, CAPTION_ALPHA))
    for i, line in enumerate(lines):
        draw.text((4, 3 + i * step), line, fill=(255, 255, 255, 255), font=font)
    return np.asarray(Image.alpha_composite(base, layer).convert("RGB"))


def render(panels: Sequence[Panel], width: int, height: int, steps: int | None,
           fps: int) -> tuple[list[np.ndarray], float, list[float]]:
    """The frames of every panel side by side, the frame rate they play at (the first
    task's speed) and each panel's score over the steps drawn."""
    check_gl()
    rollouts = [_Rollout(p, width, height) for p in panels]
    try:
        dt = rollouts[0].dt
        stride = max(1, round(1.0 / (fps * dt)))
        steps = steps or max(r.spec.episode_length for r in rollouts)
        frames = []
        for t in range(steps + 1):
            if t % stride == 0 or t == steps:
                frames.append(np.concatenate([r.frame() for r in rollouts], axis=1))
            if t < steps:
                for r in rollouts:
                    r.step()
        return frames, 1.0 / (stride * dt), [r.score for r in rollouts]
    finally:
        for r in rollouts:
            r.close()


def _main(job_path: str) -> int:
    job = json.loads(Path(job_path).read_text())
    panels = [Panel(**p) for p in job["panels"]]
    try:
        frames, fps, scores = render(panels, job["width"], job["height"], job["steps"],
                                     job["fps"])
    except NoGL as exc:
        print(f"error: MuJoCo could not draw offscreen with MUJOCO_GL="
              f"{os.environ.get('MUJOCO_GL')} ({exc}); {NO_GL_HINT}", file=sys.stderr)
        return 3
    out = Path(job["out"])
    write_video(frames, out, fps)
    h, w = frames[0].shape[:2]
    even = out.suffix.lower() == ".mp4"  # H.264's yuv420p drops an odd last row or column
    print(json.dumps({"path": str(out), "frames": len(frames), "width": w - w % 2 * even,
                      "height": h - h % 2 * even, "fps": fps, "scores": scores}))
    return 0


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1]))
