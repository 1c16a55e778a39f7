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
# # 2. Writing your own searcher, and comparing it
#
# A searcher decides, at each step, which operator to apply to which node of the tree:
# write a new reward from scratch (`init`), change one (`mutation`), combine two
# (`crossover`), and so on. The designer then writes the reward and rf_gym trains it. Here
# you write a searcher of your own in twenty lines, run it, and compare it with Eureka's
# greedy loop on equal budgets and seeds. At its full size this takes about three minutes
# on 2 CPU cores.

# %% tags=["parameters"]
import os

SIZE = os.environ.get("RF_GYM_TUTORIAL_SIZE", "full")  # "small": the test suite's size
BUDGET, FRAMES, SEEDS, REEVAL_SEEDS = {"full": (10, 50_000, (0, 1), 2),
                                       "small": (3, 2048, (0,), 1)}[SIZE]
RUN_DIR = "runs/tutorials/own-searcher"

# %% [markdown]
# ## The searcher
#
# Subclass `agents.Agent` and implement `plan(obs, info, slots)`: it returns up to `slots`
# actions, and the runner trains them together, one per slot. `info["tree"]` is the whole
# search tree; a searcher should keep no state that the tree cannot rebuild, so that a
# resumed run takes the same decisions. `agents.make_action` builds one action: an
# operator, the node it acts on, and the tree's capacity (the size of the action's masks).
#
# This one is a hill climber: it writes rewards from scratch until two have trained; then
# each odd-numbered new node mutates the best so far, and each even-numbered one crosses it
# with the runner-up (a crossover's `partners` are its other parents). Choosing by the new
# node's number rather than by the slot keeps the decisions the same whether the runner
# asks for one action at a time or for several.

# %%
import agents
import rf_gym


class HillClimber(agents.Agent):
    """Inits until two rewards have trained; then mutates the best, and crosses it with the
    second best."""

    name = "hill-climber"

    def plan(self, obs, info, slots):
        tree = info["tree"]
        ranked = sorted(tree.ok_candidates(), key=lambda n: -n.score)
        if len(ranked) < 2:
            return [agents.make_action("init", rf_gym.ROOT, tree.capacity)
                    for _ in range(slots)]
        best, second = ranked[0].id, ranked[1].id
        actions = []
        for new_id in range(len(tree), len(tree) + slots):  # the ids the new nodes get
            if new_id % 2:
                actions.append(agents.make_action("mutation", best, tree.capacity))
            else:
                actions.append(agents.make_action("crossover", best, tree.capacity,
                                                  partners=(second,)))
        return actions


agents.register("hill-climber", HillClimber, overwrite=True)
print(agents.make("hill-climber", seed=0))

# %% [markdown]
# `agents.register` gives it a name that every part of rf_gym accepts, in this process.
# From the command line, put the class in a file and name it by path:
# `rf-gym run --agent my_searcher.py:HillClimber ...` (or `package.module:HillClimber`).
#
# ## One run of it
#
# `slots=2` trains two rewards at a time, one per core. With as many slots as the budget
# (the default is 8), the first step would spend the whole budget on `init` (the only legal
# operator on a tree that holds only the root), and every searcher would build the same
# tree.

# %%
from rf_gym import SearchTree
from rf_gym.lab import RunConfig, run_search

cfg = RunConfig.of(task="cartpole-swingup", agent="hill-climber", budget=BUDGET, seed=0,
                   slots=2, frames_per_candidate=FRAMES, reeval_seeds=0,
                   run_dir=f"{RUN_DIR}/single", overwrite=True)
summary = run_search(cfg, progress=False)
tree = SearchTree.load(cfg.folder())
print(tree.render())
tree.close()

# %% [markdown]
# ## Compared with a built-in searcher
#
# The built-in `greedy` is Eureka's loop: a fifth of the budget written from scratch, then
# in each of 4 more rounds as many mutations of the previous round's best.
#
# `rf_gym.lab.compare` runs every searcher on every seed with the same task, designer,
# budget and frames, retrains each run's best reward on fresh seeds, and trains the
# references: a policy on the task's own (native) reward, one on its sparse reward, and a
# random policy. It is `rf-gym compare`:
#
# ```bash
# rf-gym compare --task cartpole-swingup --agents my_searcher.py:HillClimber greedy \
#     --seeds 0 1 --budget 10 --frames-per-candidate 50000 --reeval-seeds 2 \
#     --profile controlled --slots 2 --run-dir runs/tutorials/own-searcher/compare
# ```
#
# `profile="controlled"` gives both searchers the same retries, designer features and
# prompts, so the comparison isolates the rule that picks operators and nodes. Under
# `--profile paper` (the lab's default), `greedy` would run as Eureka ran it and the hill
# climber, which has no paper, as `controlled`: two things would differ at once.

# %%
from rf_gym.lab import CompareConfig, compare

ccfg = CompareConfig.of(task="cartpole-swingup", agents=("hill-climber", "greedy"),
                        seeds=SEEDS, budget=BUDGET, frames_per_candidate=FRAMES,
                        reeval_seeds=REEVAL_SEEDS, profile="controlled", slots=2,
                        run_dir=f"{RUN_DIR}/compare", overwrite=True)
result = compare(ccfg, progress=False)
print(open(f"{RUN_DIR}/compare/per_task.md").read())

# %% [markdown]
# `per_task.md` has a row per searcher: the re-evaluated score (mean ± standard deviation
# over the run seeds), the searches' own best (biased upward: it is the luckiest of many
# trainings), failed candidates, and two normalized scores, defined under the table:
# random-normalized (0 is a random policy, 1 the native reward's training) and
# human-normalized (0 is the sparse reward's training, 1 the native reward's).
#
# `aggregate.md` holds rliable's interquartile mean with a bootstrap 95% confidence
# interval, and `improvement.md` the probability that one searcher beats the other. With
# this few seeds the intervals are wide: `docs/search_efficiency.md` says how many search
# seeds a difference of 0.05 needs. Read the intervals before the means.

# %%
print(open(f"{RUN_DIR}/compare/aggregate.md").read())
print(open(f"{RUN_DIR}/compare/improvement.md").read())

# %% [markdown]
# Each run has its own folder in the comparison's, with its tree and its report. The trees
# of seed 0 show how the two rules differ. Runs of two searchers on one seed begin with the
# same init rewards, and the same operator on the same node can give the same reward, so
# two runs can find the same best and report the same score even where their trees differ.
# Give them a larger budget and more seeds before drawing a conclusion.

# %%
for label in ("hill-climber", "greedy"):
    tree = SearchTree.load(f"{RUN_DIR}/compare/cartpole-swingup/{label}-s{SEEDS[0]}")
    print(f"{label}:\n{tree.render()}\n")
    tree.close()

# %% [markdown]
# The folder also holds `curves.png` (the best score so far against candidates, per
# searcher), `intervals.png` and `profiles.png`; `rf-gym report --run DIR` makes one HTML
# page of it all, with a link to each run's own report.

# %%
from IPython.display import Image, display

from rf_gym.lab.report import write_report

display(Image(filename=f"{RUN_DIR}/compare/curves.png"))
print(f"report: {write_report(ccfg.folder()).resolve()}")
