"""The search tree drawn as an image (``RewardDesignEnv.render()`` in ``rgb_array`` mode):
leaves side by side, each parent above its children, nodes coloured by score on the run's own
range with a colour bar, failed nodes hollow and red, each labelled with its id."""

from __future__ import annotations

import numpy as np

from rf_gym.search.tree import ROOT, SearchTree

SIZE = (640, 400)
"""Pixels across and down of the image."""


def layout(tree: SearchTree) -> dict[int, tuple[float, float]]:
    """``node id -> (x, depth)``: leaves at 0, 1, 2, ...; a parent at its children's mean."""
    x: dict[int, float] = {}
    leaves = 0

    def place(node: int) -> float:
        nonlocal leaves
        kids = tree.children(node)
        if not kids:
            x[node], leaves = float(leaves), leaves + 1
        else:
            x[node] = sum(place(k.id) for k in kids) / len(kids)
        return x[node]

    place(ROOT)
    return {i: (v, float(tree[i].depth)) for i, v in x.items()}


def draw_tree(tree: SearchTree, size: tuple[int, int] = SIZE) -> np.ndarray:
    """The tree as an ``[height, width, 3]`` uint8 image."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    width, height = size
    fig = Figure(figsize=(width / 100, height / 100), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.03, 0.05, 0.82, 0.85))
    pos = layout(tree)
    for n in tree.candidates:
        (x1, y1), (x2, y2) = pos[n.parent], pos[n.id]
        ax.plot([x1, x2], [y1, y2], color="#9aa3b2", lw=0.8, zorder=1)
    ok = [n for n in tree.candidates if n.ok]
    scores = [n.score for n in ok]
    low, high = (min(scores), max(scores)) if scores else (0.0, 1.0)
    points = ax.scatter([pos[n.id][0] for n in ok], [pos[n.id][1] for n in ok], c=scores,
                        cmap="viridis", vmin=low, vmax=high if high > low else low + 1,
                        s=60, edgecolors="#23304a", zorder=2)
    failed = [n for n in tree.candidates if not n.ok]
    ax.scatter([pos[n.id][0] for n in failed], [pos[n.id][1] for n in failed], s=60,
               facecolors="white", edgecolors="#c62828", zorder=2)
    ax.scatter([pos[ROOT][0]], [pos[ROOT][1]], marker="s", s=60, color="#23304a", zorder=2)
    if len(tree) <= 64:
        for n in tree.candidates:
            ax.annotate(str(n.id), pos[n.id], textcoords="offset points", xytext=(0, -11),
                        ha="center", fontsize=6)
    ax.invert_yaxis()
    ax.set_axis_off()
    best = tree.best()
    ax.set_title(f"{tree.task}: {len(tree) - 1} of {tree.capacity - 1} candidates"
                 + (f", best node {best.id} ({best.score:.1f})" if best else ""), fontsize=9)
    bar = fig.colorbar(points, cax=fig.add_axes((0.88, 0.1, 0.025, 0.75)))
    bar.set_label("score", fontsize=8)
    bar.ax.tick_params(labelsize=7)
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
