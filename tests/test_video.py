"""A training keeps its policy, and a video shows it: MuJoCo's own renderer on a real headless
EGL, the MP4 or WebP read back (its frame count, its size, that its frames differ), every
built-in task drawn, and the run folder's policies filmed by ``rf-gym video``."""

from __future__ import annotations

import functools
import json
import os
import subprocess
import sys

import av
import numpy as np
import pytest
from PIL import Image

import envs
from envs.builtin import BUILTIN_SPECS
from rf_gym.lab.cli import main
from rf_gym.lab.video import Panel, VideoError, gl_environment, record
from rf_gym.training import TrainingPlan, TrainingResult, train
from rf_gym.training.policy_io import Policy

FRAMES = 8192


@pytest.fixture(scope="module")
def trained():
    return train("cartpole-swingup", "native", TrainingPlan(frames=FRAMES, seeds=(0,)))


def read_mp4(path):
    with av.open(str(path)) as container:
        return [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]


def test_a_training_keeps_its_policy_and_it_survives_json(trained):
    assert trained.ok and trained.policy is not None
    again = TrainingResult.from_dict(json.loads(json.dumps(trained.to_dict())))
    policy, back = Policy.from_dict(trained.policy), Policy.from_dict(again.policy)
    spec = envs.make_task("cartpole-swingup")
    obs = np.random.default_rng(0).normal(size=(4, spec.observation_dim))
    actions = policy.act(obs)
    assert actions.shape == (4, spec.action_dim) and np.all(np.abs(actions) <= 1)
    np.testing.assert_array_equal(actions, back.act(obs))
    np.testing.assert_array_equal(actions[1], policy.act(obs[1:2])[0])
    assert policy.obs_mean is not None and not np.allclose(policy.obs_var, 1.0)


def test_every_builtin_task_draws_frames_that_change_as_it_steps():
    script = (
        "import numpy as np, envs\n"
        "for name in envs.list_tasks():\n"
        "    inst = envs.make_task(name).make(); inst.reset(seed=0)\n"
        "    a = inst.render(64, 48)\n"
        "    for _ in range(5): inst.step(np.ones(inst.action_dim))\n"
        "    b = inst.render(64, 48)\n"
        "    assert a.shape == (48, 64, 3) and a.dtype == np.uint8, (name, a.shape)\n"
        "    assert a.std() > 1 and not np.array_equal(a, b), name\n"
        "    print(name, inst.control_timestep)\n"
        "    inst.close()\n")
    out = subprocess.run([sys.executable, "-c", script], env=gl_environment(),
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert len(out.stdout.splitlines()) == len(BUILTIN_SPECS)  # a fresh process: built-ins


def test_a_video_is_an_mp4_of_the_frames_drawn(trained, tmp_path):
    panel = Panel("cartpole-swingup", trained.policy, "native reward")
    info = record([panel], tmp_path / "swingup.mp4", width=64, height=48, steps=40)
    frames = read_mp4(info.path)
    assert len(frames) == info.frames == 11  # every 4th of 40 steps at 0.01 s, and the last
    assert frames[0].shape == (48, 64, 3) and info.fps == pytest.approx(25)
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).mean() > 1
    assert info.scores[0] > 0


def test_two_rewards_side_by_side_in_an_animated_webp(trained, tmp_path):
    code = ("def compute_reward(state, action):\n"
            "    upright = (state['pole_angle_cos'] + 1) / 2\n"
            "    return upright, {'upright': upright}\n")
    panels = [Panel("cartpole-swingup", trained.policy, "designed", code),
              Panel("cartpole-swingup", trained.policy, "native")]
    info = record(panels, tmp_path / "both.webp", width=64, height=48, steps=12)
    image = Image.open(info.path)
    assert info.frames == 4 and image.size == (128, 48) and image.n_frames >= 2
    first = np.asarray(image.convert("RGB"))
    played = 0
    for i in range(image.n_frames):  # libwebp merges a frame that barely differs into the last
        image.seek(i)
        image.load()
        played += image.info["duration"]
    assert played == info.frames * 40  # 25 fps
    last = np.asarray(image.convert("RGB"))
    assert np.abs(first.astype(int) - last.astype(int)).mean() > 1


def test_no_gl_is_one_clear_error(trained, tmp_path, monkeypatch):
    monkeypatch.setenv("__EGL_VENDOR_LIBRARY_FILENAMES", str(tmp_path / "no-vendor.json"))
    with pytest.raises(VideoError, match="libegl1 and libgl1-mesa-dri"):
        record([Panel("cartpole-swingup", trained.policy, "x")], tmp_path / "x.mp4",
               width=32, height=32, steps=2)


def test_train_films_its_policy(tmp_path, capsys, monkeypatch):
    from rf_gym.lab import video

    small = functools.partial(video.record, width=48, height=32, steps=40)
    monkeypatch.setattr(video, "record", small)  # a whole episode at 320x240 takes 20 s
    out = tmp_path / "native.mp4"
    assert main(["train", "--task", "cartpole-swingup", "--frames-per-candidate", "2048",
                 "--video", str(out)]) == 0
    assert f"video: {out}" in capsys.readouterr().out
    assert len(read_mp4(out)) == 11


def test_a_run_keeps_its_policies_and_rf_gym_video_films_its_best(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["run", "--task", "cartpole-swingup", "--agent", "greedy", "--budget", "2",
                 "--frames-per-candidate", "1024", "--workers", "1", "--reeval-seeds", "0",
                 "--no-progress", "--run-dir", str(run)]) == 0
    assert len(list((run / "policies").glob("*.json"))) >= 1
    assert main(["video", "--run", str(run), "--width", "48", "--height", "32",
                 "--steps", "8"]) == 0
    assert "video: " in capsys.readouterr().out
    videos = list((run / "candidates").glob("*/video.mp4"))
    assert len(videos) == 1 and len(read_mp4(videos[0])) == 3
    assert main(["report", "--run", str(run)]) == 0
    page = (run / "report.html").read_text()
    assert page.count("data:video/mp4;base64,") >= 2  # under the header and in its node


@pytest.mark.slow
def test_a_node_without_a_policy_is_trained_again_to_film_it(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["run", "--task", "cartpole-swingup", "--agent", "random", "--budget", "1",
                 "--frames-per-candidate", "1024", "--workers", "1", "--reeval-seeds", "0",
                 "--no-progress", "--run-dir", str(run)]) == 0
    for path in (run / "policies").glob("*.json"):
        os.unlink(path)
    assert main(["video", "--run", str(run), "--out", str(tmp_path / "v.webp"), "--width", "32",
                 "--height", "32", "--steps", "4", "--beside", "native"]) == 0
    out = capsys.readouterr().out
    assert "kept no policy" in out and "training the native reward" in out
    assert Image.open(tmp_path / "v.webp").size == (64, 32)
