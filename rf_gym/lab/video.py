"""Videos of trained policies: rollouts drawn offscreen by MuJoCo's own renderer, with the
task's score and the reward's components written on each frame, side by side for several
policies, into an MP4 (H.264, through PyAV) or an animated WebP (Pillow).

MuJoCo picks its OpenGL at import (``MUJOCO_GL``) and ``envs`` turns it off in a headless
process, so a video is drawn in a child process started with ``MUJOCO_GL=egl`` (or the
``egl``/``osmesa``/``glfw`` already asked for): the search process never needs a GL context.

Encoding 300 frames of 320x240 (a cartpole rollout, crf 23, preset veryfast, 7 runs on 2 AMD
EPYC cores) took 0.28-0.67 s through PyAV and 0.33-0.61 s through imageio-ffmpeg's ffmpeg
binary, for 200 kB against 196 kB: the same cost, and PyAV runs no subprocess.

>>> panel = Panel("cartpole-swingup", result.policy, "native reward")   # doctest: +SKIP
>>> record([panel], "swingup.mp4").frames                                # doctest: +SKIP
251
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from fractions import Fraction
from pathlib import Path

import numpy as np

VIDEO_FORMATS = (".mp4", ".webp")
"""The file types a video is written as, by its suffix."""
GL_BACKENDS = ("egl", "osmesa", "glfw")
"""The ``MUJOCO_GL`` values that draw frames (``egl`` when none of them is set)."""
DEFAULT_FPS = 25
"""Frames a second a video aims at (every k-th control step, at the task's speed)."""
NO_GL_HINT = ("install Debian's libegl1 and libgl1-mesa-dri (EGL), or libosmesa6 with "
              "MUJOCO_GL=osmesa")


class VideoError(Exception):
    """A video could not be made: no offscreen OpenGL, a bad output path or size."""


@dataclasses.dataclass(frozen=True)
class Panel:
    """One rollout of a video: a trained policy on its task, with a caption.

    Attributes:
        task: The task's name.
        policy: The policy, as ``TrainingResult.policy`` keeps it.
        label: The caption's first line (which reward, which node, its score).
        code: Reward code whose components are written on the frames (None: the task's
            native reward is written).
        seed: Seeds the episode's initial state.
    """

    task: str
    policy: dict
    label: str
    code: str | None = None
    seed: int = 0


@dataclasses.dataclass(frozen=True)
class VideoInfo:
    """What :func:`record` wrote.

    Attributes:
        path: The video file.
        frames: Frames in it.
        width: Pixels across (all panels).
        height: Pixels down.
        fps: Frames a second (the rollout plays at the simulation's own speed).
        scores: Each panel's task score over the steps drawn.
    """

    path: Path
    frames: int
    width: int
    height: int
    fps: float
    scores: list[float]


def check_output(out: str | Path) -> Path:
    """``out`` if it names a video file type (:data:`VIDEO_FORMATS`).

    Raises:
        VideoError: another suffix.
    """
    out = Path(out)
    if out.suffix.lower() not in VIDEO_FORMATS:
        raise VideoError(f"a video is written as {' or '.join(VIDEO_FORMATS)}; got {out.name!r}")
    return out


def gl_environment(environ: dict[str, str] | None = None) -> dict[str, str]:
    """The child's environment: ``MUJOCO_GL`` a drawing backend (``egl`` by default) and
    PyOpenGL told the same."""
    env = dict(os.environ if environ is None else environ)
    backend = env.get("MUJOCO_GL", "").lower()
    if backend not in GL_BACKENDS:
        backend = "egl"
    env["MUJOCO_GL"] = backend
    if backend != "glfw":
        env["PYOPENGL_PLATFORM"] = backend
    return env


def record(panels: Sequence[Panel], out: str | Path, *, width: int = 320, height: int = 240,
           steps: int | None = None, fps: int = DEFAULT_FPS) -> VideoInfo:
    """Draws each panel's rollout, side by side, into the video file ``out``.

    Args:
        panels: The rollouts, left to right (all of one task's speed: the first sets it).
        out: ``.mp4`` or ``.webp``.
        width: Pixels across of one panel.
        height: Pixels down.
        steps: Control steps drawn (default: the task's episode length); an episode that
            ends sooner holds its last frame.
        fps: Frames a second aimed at.

    Raises:
        VideoError: no offscreen OpenGL (naming what to install), or a bad argument.
    """
    out = check_output(out)
    if not panels:
        raise VideoError("a video needs at least one policy")
    if width < 16 or height < 16 or steps is not None and steps < 1 or fps < 1:
        raise VideoError(f"a video needs width, height >= 16, steps >= 1 and fps >= 1; got "
                         f"{width}x{height}, steps={steps}, fps={fps}")
    out.parent.mkdir(parents=True, exist_ok=True)
    job = {"panels": [dataclasses.asdict(p) for p in panels], "out": str(out),
           "width": width, "height": height, "steps": steps, "fps": fps}
    with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as handle:
        json.dump(job, handle)
    try:
        proc = subprocess.run([sys.executable, "-m", "rf_gym.lab.video_frames", handle.name],
                              env=gl_environment(), capture_output=True, text=True,
                              check=False)
    finally:
        os.unlink(handle.name)
    if proc.returncode != 0:
        lines = [line for line in proc.stderr.splitlines() if line.strip()]
        errors = [line for line in lines if line.startswith("error: ")]
        raise VideoError((errors or lines or ["the video process failed"])[-1]
                         .removeprefix("error: "))
    info = json.loads(proc.stdout.strip().splitlines()[-1])
    return VideoInfo(Path(info["path"]), info["frames"], info["width"], info["height"],
                     info["fps"], info["scores"])


def write_video(frames: Sequence[np.ndarray], out: Path, fps: float) -> None:
    """Encodes ``[h, w, 3]`` uint8 frames: H.264 in an MP4 (yuv420p, as browsers play it),
    or an animated WebP that loops."""
    if out.suffix.lower() == ".webp":
        from PIL import Image

        images = [Image.fromarray(f) for f in frames]
        images[0].save(out, save_all=True, append_images=images[1:], loop=0, quality=80,
                       duration=max(1, round(1000 / fps)))
        return
    import av

    h, w = frames[0].shape[:2]
    with av.open(str(out), mode="w", options={"movflags": "+faststart"}) as container:
        stream = container.add_stream("libx264", rate=Fraction(fps).limit_denominator(1000))
        stream.width, stream.height, stream.pix_fmt = w - w % 2, h - h % 2, "yuv420p"
        stream.options = {"crf": "23", "preset": "veryfast"}
        for frame in frames:
            image = av.VideoFrame.from_ndarray(np.ascontiguousarray(frame[:h - h % 2,
                                                                          :w - w % 2]),
                                               format="rgb24")
            container.mux(stream.encode(image))
        container.mux(stream.encode())
