// The report page's script: select a node, show its thought, diffs, code, feedback, curves.
const DATA = JSON.parse(document.getElementById('data').textContent);
const byId = Object.fromEntries(DATA.nodes.map(n => [n.id, n]));
function esc(s){return String(s ?? '').replace(/[&<>]/g, c => ({'&':'&amp;','<':'&lt;','>':'&gt;'}[c]));}
function diffHtml(text){
  if(!text) return '<p class="muted">(no parent code to compare with)</p>';
  return '<pre>' + text.split('\n').map(l => {
    const cls = l.startsWith('@@') ? 'hunk' : l.startsWith('+') && !l.startsWith('+++') ? 'add'
      : l.startsWith('-') && !l.startsWith('---') ? 'del' : '';
    return cls ? `<span class="${cls}">${esc(l)}</span>` : esc(l);}).join('\n') + '</pre>';
}
function chart(name, points){
  if(!points || points.length < 1) return '';
  const w = 320, h = 90, xs = points.map(p => p[0]), ys = points.map(p => p[1]);
  const x0 = Math.min(...xs), x1 = Math.max(...xs), y0 = Math.min(...ys), y1 = Math.max(...ys);
  const sx = x => 30 + (x1 > x0 ? (x - x0) / (x1 - x0) : 0.5) * (w - 40);
  const sy = y => h - 15 - (y1 > y0 ? (y - y0) / (y1 - y0) : 0.5) * (h - 25);
  const path = points.map((p, i) => (i ? 'L' : 'M') + sx(p[0]).toFixed(1) + ',' + sy(p[1]).toFixed(1)).join(' ');
  return `<div class="chart"><b>${esc(name)}</b> <span class="muted">${y0.toPrecision(3)} … ${y1.toPrecision(3)}</span><br>` +
    `<svg width="${w}" height="${h}"><rect width="${w}" height="${h}" fill="#fafbfc"/>` +
    `<path d="${path}" fill="none" stroke="#2f6fd6" stroke-width="1.5"/></svg></div>`;
}
function seedDots(n){
  // each seed's score as a dot, the mean as a bar, the standard error as a band
  const v = n.seed_scores || []; if(v.length < 1 || n.score === null) return '';
  const w = 320, h = 36, lo = Math.min(...v), hi = Math.max(...v);
  const sx = x => 10 + (hi > lo ? (x - lo) / (hi - lo) : 0.5) * (w - 20);
  const se = n.score_se ?? 0, mean = n.score;
  let svg = `<svg class="seeds" width="${w}" height="${h}"><rect width="${w}" height="${h}" fill="#fafbfc"/>`;
  if(se > 0) svg += `<rect x="${sx(Math.max(mean - se, lo)).toFixed(1)}" y="6" width="${Math.max(sx(Math.min(mean + se, hi)) - sx(Math.max(mean - se, lo)), 1).toFixed(1)}" height="${h - 12}" fill="#dbe6f7"/>`;
  svg += `<line x1="${sx(mean).toFixed(1)}" x2="${sx(mean).toFixed(1)}" y1="4" y2="${h - 4}" stroke="#2f6fd6" stroke-width="2"/>`;
  v.forEach((x, i) => { svg += `<circle class="seed" cx="${sx(x).toFixed(1)}" cy="${h / 2}" r="4" fill="#333"><title>seed ${n.seeds[i]}: ${x.toFixed(2)}</title></circle>`; });
  return `<h3>Seeds</h3><p>${v.length} seed${v.length > 1 ? 's' : ''}: ${v.map(x => x.toFixed(1)).join(', ')}` +
    (v.length > 1 ? `; mean ${mean} ± ${se.toFixed(2)} (standard error)` : '') + `</p>` + svg + '</svg>';
}
function select(id){
  const n = byId[id]; if(!n) return;
  document.querySelectorAll('circle.node').forEach(c => c.classList.toggle('selected', +c.dataset.id === id));
  const status = n.status === 'ok' ? `score ${n.score} (scaled ${n.scaled.toFixed(3)})`
    : n.status === 'pruned' ? `PRUNED after ${n.frames} frames, partial score ${n.score} (scaled ${n.scaled.toFixed(3)})`
    : `FAILED (${esc(n.failure)})`;
  let html = `<h2 id="node-title">Node ${n.id}: ${esc(n.operator)}${n.variant ? ' (' + esc(n.variant) + ')' : ''}</h2>` +
    `<p>${status}; parent ${n.parent}${n.parent_drawn ? ' (also drawn as a partner)' : ''}` +
    `${n.partners.length ? ', partners ' + n.partners.join(', ') : ''}; ` +
    `depth ${n.depth}, visits ${n.visits}; ${n.tokens} tokens, $${n.cost.toFixed(4)}</p>` +
    seedDots(n) + `<h3>Thought</h3><p id="thought">${esc(n.thought)}</p>` +
    `<h3>Diff against its parent (#${n.parent})</h3><div id="diff">${diffHtml(n.diff)}</div>`;
  for(const [pid, d] of Object.entries(n.partner_diffs || {}))
    html += `<h3>Diff against partner #${pid}</h3>${diffHtml(d)}`;
  html += `<h3>Code</h3><pre id="code">${esc(n.code)}</pre><h3>Feedback</h3><pre>${esc(n.feedback)}</pre><h3>Training curves</h3>` +
    Object.entries(n.curves || {}).map(([k, v]) => chart(k, v)).join('');
  document.getElementById('panel').innerHTML = html;
  history.replaceState(null, '', '#node=' + id);
}
document.querySelectorAll('circle.node').forEach(c => c.addEventListener('click', () => select(+c.dataset.id)));
const m = location.hash.match(/node=(\d+)/);
if(m) select(+m[1]); else if(DATA.best !== null) select(DATA.best);
