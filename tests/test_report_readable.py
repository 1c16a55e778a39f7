"""A tree a class can read: colours on the run's own score range with a legend, labels that do
not overlap at 8 nor at 64 nodes (measured in real Chromium), zoom and pan, sparklines with
axes and units, the run drawn by ``RewardDesignEnv.render()`` as an image."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from doubles import fake_train
from PIL import Image
from test_report import chromium, needs_chromium

import agents
from rf_gym import InlineExecutor
from rf_gym.lab.report import _colour, score_range, write_report
from rf_gym.lab.runs import RunConfig, run_search
from rf_gym.search.tree import SearchTree

MEASURE = """<!doctype html><html><body><pre id="result">pending</pre>
<iframe id="page" src="%s" width="1280" height="900"></iframe><script>
document.getElementById('page').onload = () => {
  const doc = document.getElementById('page').contentDocument;
  const boxes = [...doc.querySelectorAll('#tree-svg text.id, #tree-svg circle.node')]
    .map(e => [e.tagName, e.getBoundingClientRect()]);
  let overlaps = 0;
  for(let i = 0; i < boxes.length; i++) for(let j = i + 1; j < boxes.length; j++){
    const [ta, a] = boxes[i], [tb, b] = boxes[j];
    if(ta === 'circle' && tb === 'circle') continue;
    const w = Math.min(a.right, b.right) - Math.max(a.left, b.left);
    const h = Math.min(a.bottom, b.bottom) - Math.max(a.top, b.top);
    if(w > 0.5 && h > 0.5) overlaps++;
  }
  const before = doc.getElementById('tree-svg').viewBox.baseVal.width;
  doc.querySelector('button[data-zoom="in"]').click();
  const after = doc.getElementById('tree-svg').viewBox.baseVal.width;
  document.getElementById('result').textContent = JSON.stringify({overlaps,
    labels: doc.querySelectorAll('#tree-svg text.id').length, zoomed: after < before,
    axes: doc.querySelectorAll('#panel line.axis').length,
    frames: doc.querySelectorAll('#panel text.tick').length});
};
</script></body></html>"""


def search(folder, budget: int):
    cfg = RunConfig.of(task="cartpole-swingup", agent="mcts", budget=budget, reeval_seeds=0,
                       run_dir=folder)
    run_search(cfg, agents.make("mcts"), progress=False,
               executor=InlineExecutor(train_fn=fake_train))
    return cfg.folder()


@pytest.fixture(scope="module", params=[8, 64], ids=["8 nodes", "64 nodes"])
def run(request, tmp_path_factory):
    return search(tmp_path_factory.mktemp("readable") / "run", request.param)


def test_colours_span_the_runs_own_scores_with_a_legend(run):
    tree = SearchTree.load(run)
    try:
        low, high = score_range(tree)
        scores = [n.score for n in tree.candidates if n.ok]
    finally:
        tree.close()
    assert (low, high) == (min(scores), max(scores)) and high > low
    page = write_report(run).read_text()
    assert f'fill="{_colour(0.0)}"' in page and f'fill="{_colour(1.0)}"' in page
    assert f">{low:.1f}</text>" in page and f">{high:.1f}</text>" in page


@needs_chromium
def test_labels_do_not_overlap_and_the_tree_zooms_in_chromium(run, tmp_path):
    page = write_report(run)
    wrapper = tmp_path / "measure.html"
    wrapper.write_text(MEASURE % page.as_uri())
    dom = chromium(tmp_path, "--allow-file-access-from-files", "--dump-dom", wrapper.as_uri())
    found = json.loads(re.search(r'<pre id="result">(.*?)</pre>', dom, re.S).group(1))
    tree = SearchTree.load(run)
    nodes = len(tree) - 1
    tree.close()
    assert found["labels"] == nodes and found["overlaps"] == 0, found
    assert found["zoomed"], found
    assert found["axes"] >= 2 and found["frames"] >= 5, found  # each chart: 2 axes, 5 labels


@needs_chromium
def test_a_screenshot_shows_the_tree_and_its_legend(run, tmp_path):
    page = write_report(run)
    shot = tmp_path / "shot.png"
    chromium(tmp_path, f"--screenshot={shot}", "--window-size=1280,900", page.as_uri())
    image = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    assert image.std() > 20
    yellow = np.array([int(_colour(1.0)[i:i + 2], 16) for i in (1, 3, 5)])
    assert (np.abs(image - yellow).sum(axis=-1) < 30).sum() > 50  # the legend's top end


def test_the_meta_env_draws_its_tree_as_an_image():
    import gymnasium as gym

    import rf_gym  # noqa: F401  (registers the env)

    env = gym.make("rf_gym/RewardDesign-v0", task="cartpole-swingup", budget=4,
                   executor=InlineExecutor(train_fn=fake_train), render_mode="rgb_array")
    obs, info = env.reset(seed=0)
    empty = env.render()
    agent = agents.make("mcts", seed=0)
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(agent.act(obs, info))
        done = terminated or truncated
    image = env.render()
    env.close()
    assert image.shape == (400, 640, 3) and image.dtype == np.uint8
    assert np.abs(image.astype(int) - empty.astype(int)).mean() > 0.5
    with pytest.raises(ValueError, match="render_mode"):
        rf_gym.RewardDesignEnv(task="cartpole-swingup", render_mode="human")
