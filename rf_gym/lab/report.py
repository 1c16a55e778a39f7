"""``rf-gym report``: one self-contained HTML file for a run or a comparison.

A run's report draws its tree (nodes coloured by scaled score, failed ones hollow and red,
pruned ones dashed, operator and visits shown) and, for the selected node
(``report.html#node=N``), its design thought, a unified diff of its code against its
parent's (and against each partner's for a crossover), its code, feedback, training curves,
tokens and cost. A comparison's report shows its tables (with the CIs), its plots and a link
to each run's report. The CSS, the script and the plots are inline, so the file opens
offline. A run still going on (or killed) gets a report of what is there, and while it runs
the page reloads itself.
"""

from __future__ import annotations

import base64
import difflib
import html
import json
import time
from pathlib import Path

import envs
from rf_gym.lab.folders import CONFIG_NAME, REPORT_NAME, SUMMARY_NAME
from rf_gym.lab.references import HUMAN_NORMALIZED, RANDOM_NORMALIZED
from rf_gym.lab.report_page import render
from rf_gym.lab.watch import node_video_path
from rf_gym.meta.tree_image import layout
from rf_gym.search.operators import OPERATOR_INDEX
from rf_gym.search.tree import DB_NAME, ROOT, SearchTree, settings_score_kind
from rf_gym.training import jsonio

LIVE_SECONDS = 120
"""A run whose tree changed this recently is taken to be going on (the page reloads)."""
GAP_X, GAP_Y, RADIUS = 28, 54, 9
ABBREVIATIONS = {"init": "I", "mutation": "M", "crossover": "X", "path_reasoning": "P",
                 "different_thought": "D", "root": "R"}


class ReportError(ValueError):
    """The folder is neither a run nor a comparison, or its tree cannot be read."""


def write_report(folder: str | Path) -> Path:
    """Writes ``folder/report.html`` for a run folder or a comparison folder."""
    folder = Path(folder)
    if (folder / DB_NAME).is_file():
        return _run_report(folder)
    if (folder / "results.json").is_file():
        return _comparison_report(folder)
    raise ReportError(f"{folder} is neither a run folder (no {DB_NAME}) nor a comparison "
                      "folder (no results.json)")


def _run_report(folder: Path) -> Path:
    try:
        tree = SearchTree.load(folder)
    except Exception as exc:  # noqa: BLE001 - a damaged file gets a message, not a traceback
        raise ReportError(f"cannot read the tree in {folder}: {exc}") from None
    try:
        config = _json(folder / CONFIG_NAME)
        summary = _json(folder / SUMMARY_NAME)
        body, data, live = _run_body(folder, tree, config, summary)
    finally:
        tree.close()
    path = folder / REPORT_NAME
    path.write_text(render(f"rf_gym report: {folder.name}", body, data,
                           refresh_seconds=10 if live else None))
    return path


def _json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text()) if path.is_file() else None
    except ValueError:
        return None


def _run_body(folder: Path, tree: SearchTree, config: dict | None,
              summary: dict | None) -> tuple[str, dict, bool]:
    done, budget = len(tree) - 1, tree.capacity - 1
    live = summary is None and time.time() - (folder / DB_NAME).stat().st_mtime < LIVE_SECONDS
    agent = (config or {}).get("agent", "?")
    best = tree.best()
    head = (f"<header><h1>{html.escape(tree.task)} · {html.escape(str(agent))} · "
            f"{done}/{budget} candidates</h1><p>{_best_line(best, summary)}</p>"
            f'<p class="muted">{html.escape(profile_line(tree.settings))}</p></header>')
    if tree.settings.get("simulated"):
        head += (f'<div class="banner">Not trained: {html.escape(tree.settings["simulated"])}'
                 "</div>")
    if summary is None:
        state = "still going on (this page reloads)" if live else "stopped before it finished"
        head += (f'<div class="banner">This run is incomplete: {done} of {budget} candidates '
                 f"finished and it has no summary yet; it looks {state}.</div>")
    legend = (f'<div class="legend">{colour_legend(tree)}<span>Colour: score, from the '
              "run's lowest (dark) to its highest (yellow); hollow red: failed; dashed brown: "
              "pruned (stopped early). In each circle its operator (I init, M mutation, "
              "X crossover, P path reasoning, D different thought), under it its id. Click a "
              "node; scroll to zoom, drag to pan.</span></div>"
              '<div class="zoom"><button data-zoom="in">+</button><button data-zoom="out">'
              '−</button><button data-zoom="fit">fit</button></div>')
    head += _best_video(folder, best)
    body = (head + f'<main><div id="tree">{legend}{tree_svg(tree)}</div>'
            '<div id="panel"><p class="muted">Select a node.</p></div></main>')
    data = {"nodes": [_node_record(tree, n.id, folder) for n in tree.candidates],
            "best": best.id if best else None, "score_name": _score_name(tree.task)}
    return body, data, live


def profile_line(settings: dict) -> str:
    """The run's profile and score definition, in one line."""
    prof = settings.get("profile") or {"name": "controlled"}
    retry = prof.get("retry", {})
    parts = [f"profile: {prof['name']}"]
    if retry:
        parts.append(f"{retry['attempts']} attempts a candidate (feedback: {retry['feedback']}"
                     f"{', trainings retried' if retry.get('retry_training') else ''})")
        parts.append(f"self-verify: {prof['self_verify']}, thought-align: "
                     f"{'on' if prof['thought_align'] else 'off'}, prompts: {prof['prompts']}")
    parts.append(f"score: {settings_score_kind(settings)}")
    return "; ".join(parts)


def _best_line(best, summary: dict | None) -> str:
    if best is None:
        return "no candidate trained successfully yet"
    line = f"best: node {best.id} ({best.operator}), score {best.score:.2f}"
    if len(best.seed_scores) > 1:
        line += f" ± {best.score_se:.2f} over {len(best.seed_scores)} seeds"
    reeval = (summary or {}).get("reevaluation")
    if reeval:
        line += (f"; re-evaluated on seeds {reeval['seeds']}: "
                 f"{jsonio.number(reeval['mean']):.2f} ± {jsonio.number(reeval['std']):.2f} "
                 "(the run's score)")
    return html.escape(line)


def _diff(old: str, new: str, old_name: str, new_name: str) -> str:
    return "".join(difflib.unified_diff(old.splitlines(keepends=True),
                                        new.splitlines(keepends=True), old_name, new_name))


def _best_video(folder: Path, best) -> str:
    """The best node's video, playing, under the header (nothing if it has none)."""
    uri = None if best is None else video_uri(folder, best.id)
    if uri is None:
        return ""
    return (f'<section class="film"><h2>What the best reward (node {best.id}) made the robot '
            f'do</h2>{video_tag(uri)}</section>')


def video_uri(folder: Path, node_id: int) -> str | None:
    """Node ``node_id``'s video as a data URI (None if it has none)."""
    path = node_video_path(folder, node_id)
    if path is None:
        return None
    kind = "video/mp4" if path.suffix == ".mp4" else "image/webp"
    return f"data:{kind};base64,{base64.b64encode(path.read_bytes()).decode()}"


def video_tag(uri: str) -> str:
    """An element that plays ``uri`` on a loop (a ``<video>`` for MP4, an image for WebP)."""
    if uri.startswith("data:video/"):
        return f'<video class="film" src="{uri}" autoplay loop muted playsinline controls></video>'
    return f'<img class="film" alt="video" src="{uri}">'


def _node_record(tree: SearchTree, node_id: int, folder: Path | None = None) -> dict:
    n = tree[node_id]
    parent_code = tree[n.parent].code if n.parent != ROOT else ""
    others = [p for p in dict.fromkeys(n.partners) if p != n.parent and p < len(tree)]
    partner_diffs = {p: _diff(tree[p].code, n.code, f"node {p}", f"node {n.id}")
                     for p in others}
    return {"id": n.id, "parent": n.parent, "operator": n.operator, "variant": n.variant,
            "partners": others, "parent_drawn": n.parent in n.partners,
            "status": n.status, "failure": n.failure,
            "score": None if not n.ok else round(n.score, 3), "scaled": n.scaled_score,
            "depth": n.depth, "visits": tree.visits(n.id), "thought": n.thought, "code": n.code,
            "diff": _diff(parent_code, n.code, f"node {n.parent}", f"node {n.id}")
            if parent_code else "", "partner_diffs": partner_diffs,
            "feedback": n.feedback, "curves": n.curves, "tokens": n.tokens, "cost": n.cost,
            "frames": n.frames, "seeds": list(n.seeds), "seed_scores": list(n.seed_scores),
            "score_se": n.score_se,
            "video": None if folder is None else video_uri(folder, n.id)}


def tree_svg(tree: SearchTree) -> str:
    """The tree as SVG: leaves side by side, each parent above the middle of its children;
    each node's operator inside its circle, its id under it, its colour its score on the
    run's own range (:func:`score_range`)."""
    placed = layout(tree)
    leaves = 1 + max(int(v) for v, _ in placed.values())  # the last leaf stands rightmost
    width = GAP_X * max(leaves, 1) + 2 * GAP_X
    height = GAP_Y * (max(n.depth for n in tree) + 1) + GAP_Y
    pos = {i: (GAP_X + GAP_X * v, GAP_Y / 2 + GAP_Y * depth) for i, (v, depth) in placed.items()}
    low, high = score_range(tree)
    parts = [f'<svg id="tree-svg" viewBox="0 0 {width:.0f} {height:.0f}" '
             f'data-width="{width:.0f}" data-height="{height:.0f}" '
             f'width="{width:.0f}" height="{height:.0f}">']
    for n in tree.candidates:
        (x1, y1), (x2, y2) = pos[n.parent], pos[n.id]
        parts.append(f'<line class="edge" x1="{x1:.1f}" y1="{y1:.1f}" x2="{x2:.1f}" '
                     f'y2="{y2:.1f}"/>')
    for n in tree:
        cx, cy = pos[n.id]
        if n.id == ROOT:
            parts.append(f'<rect x="{cx - 8:.1f}" y="{cy - 8:.1f}" width="16" height="16" '
                         'fill="#23304a"/>')
            continue
        cls = "node pruned" if n.pruned else "node" if n.ok else "node failed"
        op = OPERATOR_INDEX.get(n.operator, -1)
        fill = _colour((n.score - low) / (high - low) if n.ok and high > low else 1.0)
        parts.append(f'<circle class="{cls}" data-id="{n.id}" data-op="{op}" cx="{cx:.1f}" '
                     f'cy="{cy:.1f}" r="{RADIUS}" fill="{fill}">'
                     f"<title>{html.escape(n.summary())}; visits {tree.visits(n.id)}</title>"
                     "</circle>")
        letter = ABBREVIATIONS.get(n.operator, "?")
        ink = "#1d2330" if n.ok and high > low and (n.score - low) / (high - low) > 0.6 \
            or not n.ok else "#ffffff"
        parts.append(f'<text class="op" x="{cx:.1f}" y="{cy + 3:.1f}" text-anchor="middle" '
                     f'style="fill:{ink}">{letter}</text>')
        parts.append(f'<text class="id" x="{cx:.1f}" y="{cy + RADIUS + 10:.1f}" '
                     f'text-anchor="middle">{n.id}</text>')
    parts.append("</svg>")
    return "".join(parts)


def score_range(tree: SearchTree) -> tuple[float, float]:
    """The lowest and highest score of the run's trained nodes (the colours' scale)."""
    scores = [n.score for n in tree.candidates if n.ok]
    return (min(scores), max(scores)) if scores else (0.0, 1.0)


def _score_name(task: str) -> str:
    try:
        return envs.make_task(task).score_name
    except KeyError:  # a task its script registered, not this process
        return "score"


def colour_legend(tree: SearchTree) -> str:
    """The colour scale as a bar from the run's lowest to its highest score, in the task's
    own units."""
    low, high = score_range(tree)
    stops = "".join(f'<stop offset="{i / 4:.2f}" stop-color="{_colour(i / 4)}"/>'
                    for i in range(5))
    name = html.escape(_score_name(tree.task))
    return (f'<svg class="scale" width="220" height="30"><defs><linearGradient id="scale">'
            f'{stops}</linearGradient></defs><rect x="10" y="2" width="200" height="12" '
            f'fill="url(#scale)"/><text x="10" y="26">{low:.1f}</text>'
            f'<text x="210" y="26" text-anchor="end">{high:.1f}</text>'
            f'<text x="110" y="26" text-anchor="middle">{name}</text></svg>')


def _colour(value: float) -> str:
    """A viridis-like colour for a scaled score in [0, 1]."""
    stops = [(0.267, 0.005, 0.329), (0.229, 0.322, 0.546), (0.128, 0.567, 0.551),
             (0.369, 0.789, 0.383), (0.993, 0.906, 0.144)]
    v = min(max(value, 0.0), 1.0) * (len(stops) - 1)
    i = min(int(v), len(stops) - 2)
    t = v - i
    rgb = [a + (b - a) * t for a, b in zip(stops[i], stops[i + 1], strict=True)]
    return "#" + "".join(f"{int(255 * c):02x}" for c in rgb)


def _comparison_report(folder: Path) -> Path:
    result = _json(folder / "results.json")
    if result is None:
        raise ReportError(f"{folder / 'results.json'} cannot be read")
    from rf_gym.lab import stats

    banner = (f'<div class="banner">Not trained: {html.escape(result["simulated"])}</div>'
              if result.get("simulated") else "")
    parts = [f"<header><h1>rf_gym comparison: {html.escape(folder.name)}</h1><p>"
             f"{len(result.get('runs', []))} runs</p></header>{banner}<section>",
             "<h2>Per task</h2>", _html_table(result.get("per_task", []), stats.PER_TASK_COLUMNS)]
    if result.get("references"):
        parts += [f'<p class="muted">{html.escape(text)}.</p>'
                  for text in (RANDOM_NORMALIZED, HUMAN_NORMALIZED)]
    if "aggregate" in result:
        parts += ["<h2>Random-normalized score, 95% stratified-bootstrap CIs</h2>",
                  _html_table(stats.aggregate_rows(result["aggregate"]),
                              ["arm", "IQM", "Mean", "Median"]),
                  "<h2>Probability of improvement</h2>",
                  _html_table([{"pair": k, "P": f"{v[0]:.2f} [{v[1]:.2f}, {v[2]:.2f}]"}
                               for k, v in result["improvement"].items()], ["pair", "P"])]
    for name in ("curves.png", "intervals.png", "profiles.png"):
        if (folder / name).is_file():
            png = base64.b64encode((folder / name).read_bytes()).decode()
            parts.append(f'<h2>{name[:-4]}</h2><img alt="{name}" '
                         f'src="data:image/png;base64,{png}">')
    parts.append("<h2>Runs</h2><ul>")
    for run in result.get("runs", []):
        sub = folder / run["task"] / f"{run.get('arm', run['agent'])}-s{run['seed']}"
        if (sub / DB_NAME).is_file():
            _run_report(sub)
            rel = sub.relative_to(folder) / REPORT_NAME
            parts.append(f'<li><a href="{html.escape(str(rel))}">{html.escape(str(rel.parent))}'
                         "</a></li>")
    parts.append("</ul></section>")
    path = folder / REPORT_NAME
    path.write_text(render(f"rf_gym comparison: {folder.name}", "".join(parts), {},
                           script=False))
    return path


def _html_table(rows: list[dict], columns: list[str]) -> str:
    head = "".join(f"<th>{html.escape(c)}</th>" for c in columns)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(r.get(c, '')))}</td>"
                                    for c in columns) + "</tr>" for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"
