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
function unit(name){
  // what a curve's values are measured in
  if(name === 'score' || name === 'checkpoint_score') return DATA.score_name || 'score';
  if(name === 'episode_length') return 'steps';
  return 'mean per step';
}
function tick(v){ const a = Math.abs(v); return a >= 1e6 ? (v / 1e6).toPrecision(3) + 'M'
  : a >= 1e3 ? (v / 1e3).toPrecision(3) + 'k' : v.toPrecision(3); }
function chart(name, points){
  // a sparkline with its axes: frames across, the curve's value (and unit) up
  if(!points || points.length < 1) return '';
  const w = 340, h = 110, L = 46, B = 28, xs = points.map(p => p[0]), ys = points.map(p => p[1]);
  const x0 = Math.min(...xs), x1 = Math.max(...xs), y0 = Math.min(...ys), y1 = Math.max(...ys);
  const sx = x => L + (x1 > x0 ? (x - x0) / (x1 - x0) : 0.5) * (w - L - 8);
  const sy = y => h - B - (y1 > y0 ? (y - y0) / (y1 - y0) : 0.5) * (h - B - 8);
  const path = points.map((p, i) => (i ? 'L' : 'M') + sx(p[0]).toFixed(1) + ',' + sy(p[1]).toFixed(1)).join(' ');
  const axes = `<line class="axis" x1="${L}" y1="${h - B}" x2="${w - 8}" y2="${h - B}"/>` +
    `<line class="axis" x1="${L}" y1="8" x2="${L}" y2="${h - B}"/>` +
    `<text class="tick" x="${L - 3}" y="${sy(y1) + 3}" text-anchor="end">${tick(y1)}</text>` +
    `<text class="tick" x="${L - 3}" y="${sy(y0) + 3}" text-anchor="end">${tick(y0)}</text>` +
    `<text class="tick" x="${sx(x0)}" y="${h - B + 12}" text-anchor="middle">${tick(x0)}</text>` +
    `<text class="tick" x="${sx(x1)}" y="${h - B + 12}" text-anchor="end">${tick(x1)}</text>` +
    `<text class="tick" x="${(L + w) / 2}" y="${h - 3}" text-anchor="middle">frames</text>`;
  return `<div class="chart"><b>${esc(name)}</b> <span class="muted">(${esc(unit(name))})</span><br>` +
    `<svg width="${w}" height="${h}"><rect width="${w}" height="${h}" fill="#fafbfc"/>${axes}` +
    `<path d="${path}" fill="none" stroke="#2f6fd6" stroke-width="1.5"/></svg></div>`;
}
function film(n){
  if(!n.video) return '';
  const tag = n.video.startsWith('data:video/')
    ? `<video class="film" src="${n.video}" autoplay loop muted playsinline controls></video>`
    : `<img class="film" alt="video of node ${n.id}" src="${n.video}">`;
  return `<h3>What this reward made the robot do</h3>${tag}`;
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
    film(n) + seedDots(n) + `<h3>Thought</h3><p id="thought">${esc(n.thought)}</p>` +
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
// zoom (wheel, buttons) and pan (drag) of the tree, by its viewBox
const svg = document.getElementById('tree-svg');
if(svg){
  const W = +svg.dataset.width, H = +svg.dataset.height, vb = svg.viewBox.baseVal;
  const box = document.getElementById('tree');
  const show = (x, y, w) => { const h = w * H / W; Object.assign(vb, {x, y, width: w, height: h});
    svg.setAttribute('width', Math.min(W, box.clientWidth - 4)); svg.setAttribute('height', Math.min(W, box.clientWidth - 4) * H / W); };
  const zoom = (k, cx, cy) => { const w = Math.min(Math.max(vb.width * k, 40), W);
    show(cx - (cx - vb.x) * w / vb.width, cy - (cy - vb.y) * w / vb.width, w); };
  const fit = () => show(0, 0, W);
  fit();
  // a wide tree opens at its natural size at the left (labels readable), not shrunk to fit
  if(W > box.clientWidth * 1.5) show(0, 0, Math.min(W, box.clientWidth - 4));
  svg.addEventListener('wheel', e => { e.preventDefault(); const r = svg.getBoundingClientRect();
    zoom(e.deltaY > 0 ? 1.25 : 0.8, vb.x + (e.clientX - r.left) / r.width * vb.width,
         vb.y + (e.clientY - r.top) / r.height * vb.height); }, {passive: false});
  let drag = null;
  svg.addEventListener('pointerdown', e => { if(e.target.tagName !== 'circle') drag = [e.clientX, e.clientY, vb.x, vb.y]; });
  window.addEventListener('pointerup', () => { drag = null; });
  window.addEventListener('pointermove', e => { if(!drag) return; const k = vb.width / svg.getBoundingClientRect().width;
    show(drag[2] - (e.clientX - drag[0]) * k, drag[3] - (e.clientY - drag[1]) * k, vb.width); });
  document.querySelectorAll('button[data-zoom]').forEach(b => b.addEventListener('click', () => {
    const z = b.dataset.zoom; if(z === 'fit') return fit();
    zoom(z === 'in' ? 0.8 : 1.25, vb.x + vb.width / 2, vb.y + vb.height / 2); }));
}
