# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.8
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 3. What a reward does
#
# The same task, the same PPO and the same seeds, under two rewards: cartpole-swingup's own
# (native) reward, and one written by hand. Both policies are scored by the task's own
# score, whatever reward they were trained on, and then filmed side by side. At its full
# size this takes two to three minutes on 2 CPU cores.
#
# Videos are drawn offscreen by MuJoCo's renderer, which needs EGL (Debian's `libegl1` and
# `libgl1-mesa-dri`) or OSMesa (`libosmesa6`, with `MUJOCO_GL=osmesa`).

# %% tags=["parameters"]
import os

SIZE = os.environ.get("RF_GYM_TUTORIAL_SIZE", "full")  # "small": the test suite's size
FRAMES, SEEDS, FILMED_STEPS = {"full": (300_000, 2, None), "small": (2048, 1, 40)}[SIZE]
OUT_DIR = "runs/tutorials/what-a-reward-does"

# %% [markdown]
# ## The task and its state variables
#
# Reward code reads the task's named state variables (each with its meaning and units) and
# the action. `rf-gym tasks cartpole-swingup` prints the same.

# %%
import envs

task = envs.make_task("cartpole-swingup")
for name, var in task.state_variables.items():
    print(f"{name:22} {var.description}")

# %% [markdown]
# ## A reward written by hand
#
# A reward program is one batched torch function, `compute_reward(state, action)`, that
# returns the reward and a dict of its named terms; only `torch` and `math` are in scope.
# This one pays for the height of the pole alone: 1 when it points up, 0 when it hangs
# down. Unlike the native reward it says nothing of where the cart is or how fast things
# move. `compile_reward` checks it in the sandbox and runs it once on sample states; a
# mistake is a `RewardCodeError` that names the line.

# %%
from rf_gym.reward import compile_reward

HEIGHT_ONLY = '''
def compute_reward(state, action):
    height = (state["pole_angle_cos"] + 1.0) / 2.0
    return height, {"height": height}
'''
height_only = compile_reward(HEIGHT_ONLY, task)
print(height_only.component_names)

# %% [markdown]
# ## Train under each reward
#
# `train` runs one PPO training and measures the task's score of the final policy (a
# deterministic evaluation over 8 episodes). With `seeds=2` it trains two seeds together
# and gives their mean and standard error: one training is one draw from a wide
# distribution. `"native"` and `"sparse"` name the task's own rewards.

# %%
from rf_gym.training import TrainingPlan, train

results = {}
for name, reward in {"native": "native", "height only": height_only}.items():
    results[name] = train(task, reward, TrainingPlan(frames=FRAMES, seeds=tuple(range(SEEDS))))
    r = results[name]
    print(f"{name:12} score {r.score:6.1f} (seeds {r.seeds}: "
          f"{', '.join(f'{s:.1f}' for s in r.scores_by_seed())}), {r.wall_time:.0f} s")

# %% [markdown]
# The feedback is what a designer (a language model, or the offline one) reads before it
# writes the next reward: the value of each term at points of training, the task's score,
# and tips. The terms are the reward code's own values; "total" is what PPO learned from,
# scaled by a running estimate of the return's spread.

# %%
print(results["height only"].feedback)

# %% [markdown]
# ## Watch them side by side
#
# `record` draws each policy's rollout from the same initial state, left to right, into one
# video; each frame shows the task's score so far and what the reward paid at that step,
# term by term. From the command line: `rf-gym train --task cartpole-swingup --reward
# height_only.py --video height_only.mp4` films one training, and `rf-gym video --run DIR
# --beside native` films a search's best reward beside the native one.

# %%
from rf_gym.lab.video import Panel, record

panels = [Panel(task.name, r.policy, f"{name} reward, score {r.score:.0f}",
                HEIGHT_ONLY if name == "height only" else None)
          for name, r in results.items()]
video = record(panels, f"{OUT_DIR}/native-vs-height-only.mp4", steps=FILMED_STEPS)
print(f"video: {video.path.resolve()} ({video.frames} frames, {video.width}x{video.height})")
print("task score over the filmed steps:", [round(s, 1) for s in video.scores])

# %%
from IPython.display import Video, display

display(Video(str(video.path), embed=True, html_attributes="controls loop"))

# %% [markdown]
# What to look for: does the pole get up and stay up under each reward? Where is the cart
# when it does? A reward can be paid well by a behaviour its writer did not mean; the task's
# score, measured apart from the reward, is what tells. Try the sparse reward
# (`"sparse"`, paid only when the pole is up and the cart near the centre), or add to
# `HEIGHT_ONLY` a term for the cart's position, and train again.
