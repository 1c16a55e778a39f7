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
# # 4. A language model on your own machine
#
# The designer can be a language model: it reads the task's description, its state
# variables and the training feedback of earlier rewards, and writes the next reward's
# design thought and code. rf_gym talks to any server that speaks OpenAI's chat-completions
# API, so a model served on your machine needs no key and sends nothing out:
#
# | server, started with | base URL | model name |
# |---|---|---|
# | Ollama: `ollama pull llama3.1`, `ollama serve` | `http://127.0.0.1:11434/v1` | `llama3.1` |
# | vLLM: `vllm serve Qwen/Qwen2.5-7B-Instruct` | `http://127.0.0.1:8000/v1` | its name |
# | llama.cpp: `llama-server -m model.gguf` | `http://127.0.0.1:8080/v1` | `local` |
#
# Start one, then set `RF_GYM_TUTORIAL_BASE_URL` and `RF_GYM_TUTORIAL_MODEL` (or edit the
# cell below). No result here comes from a model: what the cells print is what your model
# wrote. The test suite runs this notebook against a stand-in server on 127.0.0.1 that
# answers every request with the same fixed reward. At its full size the trainings take
# about a minute on 2 CPU cores; your model's replies come on top, and how long they take
# depends on the model and the machine.

# %% tags=["parameters"]
import os

SIZE = os.environ.get("RF_GYM_TUTORIAL_SIZE", "full")  # "small": the test suite's size
BASE_URL = os.environ.get("RF_GYM_TUTORIAL_BASE_URL", "http://127.0.0.1:11434/v1")
MODEL = os.environ.get("RF_GYM_TUTORIAL_MODEL", "llama3.1")
BUDGET, FRAMES, REEVAL_SEEDS = {"full": (10, 100_000, 2), "small": (2, 2048, 0)}[SIZE]
RUN_DIR = "runs/tutorials/local-llm"

# %% [markdown]
# ## Is the server there?
#
# One short request through the same client the designer uses. A server that needs a key
# (vLLM started with `--api-key`) takes it from `OPENAI_API_KEY`; a local one needs none.
# `max_attempts=1` reports a missing server at once; the designer itself retries timeouts,
# 429 and 5xx replies with backoff.

# %%
from rf_gym.designers import LLMError, OpenAIBackend

backend = OpenAIBackend(BASE_URL, model=MODEL, max_attempts=1, timeout=120)
try:
    reply = backend.complete([{"role": "user", "content": "Say hello in five words."}])
except LLMError as exc:
    raise RuntimeError(f"no chat server answers at {BASE_URL} for model {MODEL!r} ({exc}); "
                       "start one, or set RF_GYM_TUTORIAL_BASE_URL and "
                       "RF_GYM_TUTORIAL_MODEL") from None
print(f"{MODEL} at {BASE_URL} replied ({reply.usage.prompt_tokens} prompt and "
      f"{reply.usage.completion_tokens} completion tokens):")
print(reply.text[:300])

# %% [markdown]
# ## A search with the model as designer
#
# `designer="llm"` with `llm={...}` is the command line's
# `--designer llm --llm.base-url URL --llm.model NAME`:
#
# ```bash
# rf-gym run --task cartpole-swingup --agent greedy --budget 10 --slots 2 \
#     --designer llm --llm.base-url http://127.0.0.1:11434/v1 --llm.model llama3.1 \
#     --llm.request-timeout 600 \
#     --frames-per-candidate 100000 --reeval-seeds 2 --reeval-frames 100000 \
#     --run-dir runs/tutorials/local-llm
# ```
#
# The searcher is Eureka's greedy loop in 5 rounds: a fifth of the budget written from
# scratch, then in each round as many mutations of the previous round's best (with a
# budget of 10, two a round, trained together in 2 slots). Under its paper's profile each
# reward is one reply with no second try: a reply without usable code, or code the sandbox
# refuses, becomes a failed node whose error is its feedback, and the search goes on.
# `profile="controlled"` gives each reward up to 4 attempts, with the failed reply and its
# error in the conversation.

# %%
from rf_gym.lab import RunConfig, run_search

cfg = RunConfig.of(task="cartpole-swingup", agent="greedy", budget=BUDGET, seed=0,
                   slots=2, designer="llm",
                   llm={"base_url": BASE_URL, "model": MODEL, "request_timeout": 600.0},
                   frames_per_candidate=FRAMES, reeval_seeds=REEVAL_SEEDS,
                   reeval_frames=FRAMES, run_dir=RUN_DIR, overwrite=True)
summary = run_search(cfg, progress=False)
print(f"{summary['candidates']} rewards, {summary['failed']} failed, "
      f"{summary['tokens']} tokens, cost {summary['cost']:.4f} USD")
if summary.get("reevaluation"):
    reeval = summary["reevaluation"]
    print(f"the run's score: {reeval['mean']:.1f} ± {reeval['std']:.1f} on seeds "
          f"{reeval['seeds']}")

# %% [markdown]
# The cost is 0 for a model that is not in rf_gym's price table
# (`rf_gym.designers.DEFAULT_PRICES`, OpenAI's models), as a local one is.
#
# ## What the model wrote
#
# Each node keeps the model's design thought and code, the tokens of its requests, and the
# error of a failed one. Read a thought against its code: does the code do what the
# thought says? Read the feedback of a parent against the change its child made.

# %%
from rf_gym import SearchTree

tree = SearchTree.load(cfg.folder())
print(tree.render(), "\n")
for node in tree.candidates:
    print(f"--- node {node.id} ({node.operator}, {node.status}), "
          f"{node.prompt_tokens} + {node.completion_tokens} tokens")
    print("thought:", node.thought[:400])
    print(node.code if node.ok else f"error: {node.error}")
tree.close()

# %% [markdown]
# ## What the run folder keeps
#
# `llm_cache/chat_cache.jsonl` holds every request and its reply: the same request again is
# answered from it, not by the model. `summary.json` counts every failed request by kind
# (timeouts, HTTP statuses, malformed replies), and the report shows each node's tokens
# beside its thought and code.

# %%
from rf_gym.lab.report import write_report

print(sorted(p.name for p in cfg.folder().iterdir()))
print(f"report: {write_report(cfg.folder()).resolve()}")
