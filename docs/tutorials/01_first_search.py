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
# # 1. The first search and its report
#
# A reward-design search: a **searcher** (here MCTS, the rule of the RF-Agent paper) asks a
# **designer** for reward code, trains a PPO policy with each reward on a MuJoCo task, and
# measures the task's own score. The designer here is the offline programmatic one: no
# language model and no API key. The task is dm-control's cartpole swing-up: the pole starts
# hanging down, and the cart must swing it up and keep it balanced.
#
# This notebook does what one command does:
#
# ```bash
# rf-gym run --task cartpole-swingup --agent mcts --budget 12 --seed 0 \
#     --frames-per-candidate 200000 --reeval-seeds 3 --reeval-frames 200000 \
#     --run-dir runs/tutorials/first-search
# ```
#
# At its full size it takes two to four minutes on 2 CPU cores.

# %% tags=["parameters"]
import os

SIZE = os.environ.get("RF_GYM_TUTORIAL_SIZE", "full")  # "small": the test suite's size
BUDGET, FRAMES, REEVAL_SEEDS = {"full": (12, 200_000, 3), "small": (3, 2048, 1)}[SIZE]
RUN_DIR = "runs/tutorials/first-search"

# %% [markdown]
# ## Run the search
#
# `RunConfig` holds every option of a run; the command line is made from the same fields
# (`--frames-per-candidate` is `frames_per_candidate`). `run_search` lets the searcher act
# until `BUDGET` rewards are trained, writes the run folder, then trains the best reward
# again on `REEVAL_SEEDS` fresh seeds. The mean of those is **the run's score**: the score
# the search itself gave its best is biased upward, since it is the luckiest of many.
#
# MCTS runs under its paper's profile (`rf-agent`), whose final retraining would use the
# task's default 600,000 frames; `reeval_frames` keeps it as short as the search's.
# `overwrite=True` lets you run the notebook again: without it a folder that already holds
# a run is refused. `progress=True` shows the live view of the search when this runs as a
# script in a terminal (in Jupyter, rich draws it only with the `ipywidgets` package).

# %%
from rf_gym.lab import RunConfig, run_search

cfg = RunConfig.of(task="cartpole-swingup", agent="mcts", budget=BUDGET, seed=0,
                   frames_per_candidate=FRAMES, reeval_seeds=REEVAL_SEEDS,
                   reeval_frames=FRAMES, run_dir=RUN_DIR, overwrite=True)
summary = run_search(cfg, progress=False)

best, reeval = summary["best"], summary["reevaluation"]
print(f"{summary['candidates']} rewards trained, {summary['failed']} failed")
print(f"best: node {best['id']} ({best['operator']}), score {best['score']:.1f} "
      "in its own training")
print(f"the run's score: {reeval['mean']:.1f} ± {reeval['std']:.1f} on seeds {reeval['seeds']}")

# %% [markdown]
# The score is cartpole-swingup's own episode return, 0 to 1000: each of the episode's
# 1000 steps pays up to 1, the most when the pole is upright and the cart centred and still.
# A few hundred thousand frames per reward is short for this task, so expect scores far
# below 1000: what matters here is how the rewards compare.

# %% [markdown]
# ## Read the tree
#
# The run folder holds the search tree in `tree.sqlite`. Each node is one reward: the
# operator that made it (`init` writes one from scratch; `mutation`, `crossover`,
# `path_reasoning` and `different_thought` start from other nodes), its parent, its depth
# and its scaled score (the task's score mapped to 0-1).

# %%
from rf_gym import SearchTree

tree = SearchTree.load(cfg.folder())
print(tree.render())

# %% [markdown]
# The best node keeps what the designer wrote: a design thought in words, the reward code,
# and the training feedback that the designer reads before it writes the next reward (the
# value of each reward term at points of training, and the task's score).

# %%
node = tree.best()
print("thought:", node.thought, "\n")
print(node.code)
print(node.feedback)
tree.close()

# %% [markdown]
# ## The report
#
# `run_search` keeps `report.html` in the run folder up to date after each step;
# `write_report` (or `rf-gym report --run DIR`) writes it again. It is one self-contained
# HTML file: open it in a browser. In it, the tree is drawn with each node coloured by its
# score on the run's own range (a legend says which colour is which score); click a node to
# read its thought, its code, the diff against its parent, its feedback and its training
# curves. In a terminal, `rf-gym show --run DIR` prints the settings, the tree and the best.

# %%
from rf_gym.lab.report import write_report

report = write_report(cfg.folder())
print(f"report: {report.resolve()}")
print("the run folder:", sorted(p.name for p in cfg.folder().iterdir()))

# %% [markdown]
# What to try next: another searcher (`agent="greedy"` is Eureka's loop,
# `"evolutionary"` REvolve's), another task (`rf-gym tasks` lists them), or a larger budget.
# Tutorial 2 writes a searcher of your own and compares it with a built-in one.
