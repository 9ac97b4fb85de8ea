// The charts and panels, drawn on canvas (the objective trace, the spectrum, the compare
// overlay) and SVG (the density profile), and the tables of Θ and of the request. They
// take data and a box, and hold no state of the page.

import { el, svg } from './dom.js';
import {
  fmt, niceStep, colour, STRIPES, bandText, bandName, bandRect, spectrumAxes, maxEnergy,
  phaseColour, phaseKey, PHASES, flatten, seriesColour, traceRange, traceY,
} from './lib.js';

export function canvasFor(box) {
  let c = box.querySelector('canvas');
  if (!c) { c = el('canvas'); box.append(c); }
  const dpr = window.devicePixelRatio || 1;
  const w = Math.max(200, box.clientWidth || 600);
  const h = c.clientHeight || 300;
  if (c.width !== Math.round(w * dpr) || c.height !== Math.round(h * dpr)) {
    c.width = Math.round(w * dpr);
    c.height = Math.round(h * dpr);
  }
  const g = c.getContext('2d');
  g.setTransform(dpr, 0, 0, dpr, 0, 0);
  g.clearRect(0, 0, w, h);
  return { c, g, w, h };
}

// x = seq, y = value on a log scale (a filter's F, `st.scale === 'linear'`, on a linear
// one: it is in decades already and negative once the stop bands are suppressed); dots for
// every value (one path per phase and search, in its colour), a line for the best so far.
// Redraws at most once a frame. `legend`, when given, is refilled with the phases drawn.
export function traceChart(box, st, legend) {
  let pending = false;
  const chart = {
    schedule() {
      if (pending) return;
      pending = true;
      requestAnimationFrame(() => { pending = false; chart.draw(); });
    },
    draw() {
      const { g, w, h } = canvasFor(box);
      box.dataset.points = String(st.seq.length);
      box.dataset.lastSeq = String(st.lastSeq);
      const L = 62, R = 14, T = 10, B = 34;
      const pw = w - L - R, ph = h - T - B;
      const n = st.seq.length;
      g.font = '11px system-ui, sans-serif';
      g.fillStyle = '#4a5263';
      g.strokeStyle = '#c9ced8';
      g.lineWidth = 1;
      if (n === 0) {
        g.strokeRect(L + 0.5, T + 0.5, pw, ph);
        g.fillText('No evaluation yet.', L + 10, T + 20);
        return;
      }
      // A filter's F is in decades already and negative once its stop bands are
      // suppressed: a linear axis; a band job's value a log one (lib.js traceY).
      const scale = st.scale === 'linear' ? 'linear' : 'log';
      const [y0, y1] = traceRange(st.val, scale);
      const x0 = 0, x1 = Math.max(st.seq[n - 1], 1);
      const X = (s) => L + (s - x0) / (x1 - x0) * pw;
      // The pixel of a value, null where the axis cannot show it (not finite, or <= 0 on log).
      const Y = (v) => {
        const t = traceY(v, scale);
        return t === null ? null : T + (1 - (t - y0) / (y1 - y0)) * ph;
      };
      g.textAlign = 'right';
      g.textBaseline = 'middle';
      g.beginPath();
      if (scale === 'log') {
        // Grid and axes: decades, and 2 and 5 (or every digit) within a short range.
        const span = y1 - y0;
        const mantissas = span > 3 ? [1] : span > 1 ? [1, 2, 5] : [1, 2, 3, 4, 5, 6, 7, 8, 9];
        let lastLabel = Infinity;
        let labels = 0;
        for (let d = Math.floor(y0); d <= Math.ceil(y1); d++) {
          for (const m of mantissas) {
            const v = m * Math.pow(10, d);
            const lv = Math.log10(v);
            if (lv < y0 || lv > y1) continue;
            const y = Math.round(Y(v)) + 0.5;
            g.moveTo(L, y); g.lineTo(L + pw, y);
            if (lastLabel - y >= 14) {
              g.fillText(m === 1 ? (d === 0 ? '1' : `1e${d}`) : fmt(v, 2), L - 6, y);
              lastLabel = y;
              labels += 1;
            }
          }
        }
        if (labels < 2) {
          for (const v of [Math.pow(10, y0), Math.pow(10, y1)]) g.fillText(fmt(v, 3), L - 6, Y(v));
        }
      } else {
        const ystep = niceStep(y1 - y0, 6);
        for (let v = Math.ceil(y0 / ystep) * ystep; v <= y1; v += ystep) {
          const y = Math.round(Y(v)) + 0.5;
          g.moveTo(L, y); g.lineTo(L + pw, y);
          g.fillText(fmt(Math.abs(v) < ystep / 1e6 ? 0 : v, 3), L - 6, y);
        }
      }
      g.stroke();
      g.textAlign = 'center';
      g.textBaseline = 'top';
      const step = niceStep(x1 - x0, 8);
      for (let s = 0; s <= x1; s += step) g.fillText(String(Math.round(s)), X(s), T + ph + 6);
      g.fillText('evaluation (seq)', L + pw / 2, T + ph + 19);
      g.strokeStyle = '#8d95a5';
      g.strokeRect(L + 0.5, T + 0.5, pw, ph);
      g.save();
      g.beginPath();
      g.rect(L, T, pw, ph);
      g.clip();
      // Dots: one path per phase and search (API.md: each row's `phase` and `start`),
      // whatever the count, coloured by lib.js's phaseColour.
      const r = n > 5000 ? 1 : n > 500 ? 1.5 : 2.5;
      const groups = new Map();
      for (let i = 0; i < n; i++) {
        if (Y(st.val[i]) === null) continue;
        const phase = st.phase ? st.phase[i] : undefined;
        const sn = st.start ? st.start[i] : 0;
        const key = phaseKey(phase, sn);
        let gp = groups.get(key);
        if (!gp) { gp = { phase, start: sn, idx: [] }; groups.set(key, gp); }
        gp.idx.push(i);
      }
      g.globalAlpha = 0.6;
      for (const gp of groups.values()) {
        g.fillStyle = phaseColour(gp.phase, gp.start);
        g.beginPath();
        for (const i of gp.idx) g.rect(X(st.seq[i]) - r, Y(st.val[i]) - r, 2 * r, 2 * r);
        g.fill();
      }
      g.globalAlpha = 1;
      box.dataset.phases = [...groups.keys()].join(',');
      box.dataset.scale = scale;
      if (legend) phaseLegend(legend, groups);
      // Best so far: a step line.
      g.strokeStyle = '#d9480f';
      g.lineWidth = 2;
      g.beginPath();
      let started = false;
      let lastY = 0;
      for (let i = 0; i < n; i++) {
        const y = Y(st.best[i]);
        if (y === null) continue;
        const x = X(st.seq[i]);
        if (!started) { g.moveTo(x, y); started = true; } else if (y !== lastY) { g.lineTo(x, lastY); g.lineTo(x, y); }
        lastY = y;
      }
      if (started) g.lineTo(X(st.seq[n - 1]), lastY);
      g.stroke();
      g.restore();
      g.save();
      g.translate(14, T + ph / 2);
      g.rotate(-Math.PI / 2);
      g.textAlign = 'center';
      g.textBaseline = 'middle';
      g.fillStyle = '#4a5263';
      g.fillText(scale === 'log' ? 'L̂ = L / L(X0)' : 'F (filter objective)', 0, 0);
      g.restore();
    },
  };
  return chart;
}

// A filter's terms (lib.js termRows): band, goal, Θ, 10 log10 Θ, the floor, whether it
// holds and the shortfall in decades, one row per objective band.
export function drawTerms(box, rows) {
  const dash = (v, f) => (v === null || v === undefined ? '—' : f(v));
  const tr = rows.map((r) => el('tr', { dataset: { goal: r.goal, holds: r.holds === null ? '' : String(r.holds) } },
    el('td', { text: r.label }),
    el('td', { class: 'small muted', text: bandText(r.band) }),
    el('td', { text: r.goal }),
    el('td', { class: 'num', dataset: { theta: r.theta === null ? '' : String(r.theta) }, text: fmt(r.theta) }),
    el('td', { class: 'num', text: dash(r.db, (v) => `${(v === 0 ? 0 : v).toFixed(2)} dB`) }),
    el('td', { class: 'num', text: dash(r.floor, String) }),
    el('td', { text: dash(r.holds, (v) => (v ? 'yes' : 'no')) }),
    el('td', { class: 'num', text: dash(r.shortfall, (v) => v.toFixed(3)) })));
  box.replaceChildren(el('table', { id: 'terms-table' },
    el('thead', null, el('tr', null, ...['band', 'where', 'goal', 'Θ', '10 log₁₀ Θ', 'floor τ', 'floor holds', 'shortfall (decades)']
      .map((t) => el('th', { text: t })))),
    el('tbody', null, tr)),
  el('p', { class: 'muted small', text: 'Θ = L(X, b) / L(X0, b) at the best point; a stop band should fall far below 1, a pass band keep Θ ≥ τ. F = mean log₁₀ Θ of the stop bands + 100 Σ shortfall² of the pass bands.' }));
}

// The trace's legend: one swatch per phase drawn (searches of a phase as its shades), then
// the best so far.
function phaseLegend(box, groups) {
  const phases = new Map();
  for (const gp of groups.values()) {
    const ph = gp.phase || '?';
    if (!phases.has(ph)) phases.set(ph, []);
    phases.get(ph).push(gp.start);
  }
  const order = [...phases.keys()].sort((a, b) => (PHASES.indexOf(a) + 1 || 99) - (PHASES.indexOf(b) + 1 || 99));
  const key = order.map((ph) => `${ph}:${phases.get(ph).length}`).join(',');
  if (box.dataset.key === key) return;
  box.dataset.key = key;
  box.replaceChildren(
    ...order.map((ph) => {
      const starts = phases.get(ph).sort((a, b) => a - b);
      const sw = starts.slice(0, 4).map((sn) => {
        const e = el('span', { class: 'swatch dot', dataset: { start: String(sn) } });
        e.style.background = phaseColour(ph, sn);
        return e;
      });
      return el('span', { dataset: { phase: ph } }, ...sw,
        starts.length > 1 ? `${ph} (${starts.length} searches)` : ph);
    }),
    el('span', null, el('span', { class: 'swatch best' }), 'best so far'));
}

// The crystal's relative densities, one bar per layer, with the homogeneous 1.
export function drawProfile(box, densities) {
  if (!densities || densities.length === 0) {
    box.replaceChildren(el('p', { class: 'muted', text: 'No densities.' }));
    return;
  }
  const W = 480, H = 220, L = 40, R = 10, T = 10, B = 34;
  const pw = W - L - R, ph = H - T - B;
  const top = Math.max(1.6, ...densities) * 1.05;
  const n = densities.length;
  const bw = pw / n;
  const Y = (d) => T + ph * (1 - d / top);
  const s = svg('svg', { class: 'profile', viewBox: `0 0 ${W} ${H}`, role: 'img', 'aria-label': 'density profile' });
  for (let t = 0; t <= top; t += 0.4) {
    const y = Y(t);
    s.append(svg('line', { x1: L, x2: L + pw, y1: y, y2: y, stroke: '#e3e6ec' }),
      svg('text', { x: L - 5, y: y + 4, 'text-anchor': 'end', text: t.toFixed(1) }));
  }
  densities.forEach((d, i) => {
    const x = L + i * bw;
    const heavy = d >= 1;
    s.append(svg('rect', {
      x: x + bw * 0.1, width: bw * 0.8, y: Y(Math.max(d, 0)), height: Math.max(0, ph - (Y(Math.max(d, 0)) - T)),
      fill: heavy ? '#3b5ba9' : '#9db3e0',
    }, svg('title', { text: `layer ${i + 1}: ${d}` })));
    if (n <= 32 || i % Math.ceil(n / 16) === 0) {
      s.append(svg('text', { x: x + bw / 2, y: T + ph + 14, 'text-anchor': 'middle', text: String(i + 1) }));
    }
  });
  s.append(svg('line', { x1: L, x2: L + pw, y1: Y(1), y2: Y(1), stroke: '#d9480f', 'stroke-dasharray': '4 3' }),
    svg('text', { x: L + pw / 2, y: H - 4, 'text-anchor': 'middle', text: 'crystal layer (relative density d; dashed: homogeneous 1)' }));
  box.replaceChildren(s);
  box.dataset.layers = String(n);
}

// L(X_best, Γk) and Θ_k = L(X_best, Γk) / L(X0, Γk): the job's row of Θ, and beside the
// five stripes the job's own band(s) (`own`: lib.js ownBandRows).
export function drawStripes(box, b, own) {
  const stripes = b.stripes || [];
  const theta = b.theta || [];
  const known = (v) => v !== null && v !== undefined;
  const rows = [0, 1, 2, 3, 4].map((k) => el('tr', { dataset: { stripe: String(k + 1) } },
    el('td', { text: `Γ${k + 1}` }),
    el('td', { class: 'small muted', text: bandText(STRIPES[k]) }),
    el('td', { class: 'num', text: fmt(stripes[k]) }),
    el('td', { class: 'num', dataset: { theta: known(theta[k]) ? String(theta[k]) : '' }, text: fmt(theta[k]) }),
    el('td', null, thetaBar(theta[k]))));
  const ownRows = (own || []).map((r) => el('tr', { class: 'own', dataset: { goal: r.goal } },
    el('td', { text: r.label }),
    el('td', { class: 'small muted', text: r.band ? bandText(r.band) : 'not reported by this coordinator' }),
    el('td', { class: 'num', text: fmt(r.L) }),
    el('td', { class: 'num', dataset: { thetaOwn: known(r.theta) ? String(r.theta) : '' }, text: fmt(r.theta) }),
    el('td', null, thetaBar(r.theta))));
  box.replaceChildren(el('table', { id: 'stripes-table' },
    el('thead', null, el('tr', null, el('th', { text: 'band' }), el('th', { text: 'where' }),
      el('th', { class: 'num', text: 'L(X, Γ)' }), el('th', { class: 'num', text: 'Θ' }), el('th', { text: 'log Θ' }))),
    el('tbody', null, ownRows, rows)),
  el('p', { class: 'muted small', text: 'Θ = L(X_best, Γ) / L(X0, Γ), Ω = ω / ω_ref; below 1 the crystal suppresses that band. The job\'s own band first (its Θ is the best δ), then SPEC\'s five stripes.' }));
}

export function thetaBar(t) {
  if (!(t > 0)) return '';
  // log10 Θ from -3 to +1 onto the bar.
  const f = Math.min(1, Math.max(0, (Math.log10(t) + 3) / 4));
  const inner = el('span');
  inner.style.width = `${(f * 100).toFixed(1)}%`;
  if (t >= 1) inner.style.background = '#c23b32';
  return el('div', { class: 'bar' }, inner);
}

// The outline colours of a job's bands on the spectrum: its band or stop bands, its pass
// bands.
export const BAND_OUTLINE = '#ffd43b';
export const BAND_PASS = '#ff6b6b';
// The dash of a pass band's outline (pixels on, off).
export const PASS_DASH = [6, 4];

// The spectrum as a heat map: mu/pi on x, Omega = w / w_ref on y (SPEC section 4), log
// colour over 6 decades below the grid's maximum; `bands` (lib.js jobBands: {band, goal,
// label}) outlined with their labels. `max`: the top of the colour scale (default the
// grid's own maximum; lib.js maxEnergy over several grids to draw them on one scale).
export function drawSpectrum(box, s, bands, max) {
  const P = s.mu.length, Q = s.omega.length;
  if (!P || !Q || s.energy.length !== P * Q) {
    box.replaceChildren(el('p', { class: 'error', text: `spectrum: ${P} × ${Q} grid with ${s.energy.length} values` }));
    return;
  }
  const { g, w, h } = canvasFor(box);
  if (!(max > 0)) max = maxEnergy(s);
  const hiL = max > 0 ? Math.log10(max) : 0, loL = hiL - 6;
  const off = document.createElement('canvas');
  off.width = P; off.height = Q;
  const og = off.getContext('2d');
  const img = og.createImageData(P, Q);
  for (let p = 0; p < P; p++) {
    for (let q = 0; q < Q; q++) {
      const e = s.energy[p * Q + q];
      const t = e > 0 ? (Math.log10(e) - loL) / (hiL - loL) : 0;
      const [r, gg, b] = colour(t);
      const k = ((Q - 1 - q) * P + p) * 4; // Omega upwards
      img.data[k] = r; img.data[k + 1] = gg; img.data[k + 2] = b; img.data[k + 3] = 255;
    }
  }
  og.putImageData(img, 0, 0);
  const L = 48, R = 70, T = 10, B = 34;
  const pw = w - L - R, ph = h - T - B;
  const frame = { L, T, pw, ph };
  // The grid's mu is already in units of pi (SpectrumGrid: mu_p / pi = 2 p / n_z); cells
  // centred on the grid values, the axes show mu/pi in [0, 1] (lib.js spectrumAxes).
  const { mu0, om1, dmu, dom, xa, xb, ya, yb, X, Y } = spectrumAxes(s, frame);
  g.imageSmoothingEnabled = false;
  g.save();
  g.beginPath(); g.rect(L, T, pw, ph); g.clip();
  g.fillStyle = 'rgb(68, 1, 84)';
  g.fillRect(L, T, pw, ph);
  g.drawImage(off, X(mu0 - dmu / 2), Y(om1 + dom / 2), (P * dmu) / (xb - xa) * pw, (Q * dom) / (yb - ya) * ph);
  // The homogeneous branch Omega = sqrt(2 (1 - cos mu)).
  g.strokeStyle = 'rgba(255, 255, 255, 0.75)';
  g.setLineDash([5, 4]);
  g.lineWidth = 1.2;
  g.beginPath();
  for (let i = 0; i <= 100; i++) {
    const m = i / 100;
    const o = Math.sqrt(2 * (1 - Math.cos(m * Math.PI)));
    if (i === 0) g.moveTo(X(m), Y(o)); else g.lineTo(X(m), Y(o));
  }
  g.stroke();
  g.setLineDash([]);
  // The job's band(s), around the cells they sum (SPEC section 5's index rule), labelled.
  const outlined = [];
  for (const b of bands || []) {
    const rect = bandRect(b.band, s, frame);
    if (!rect) continue;
    g.strokeStyle = b.goal === 'pass' ? BAND_PASS : BAND_OUTLINE;
    g.lineWidth = 2;
    // A filter's pass bands dashed, its stop bands (and a band job's band) solid: the two
    // goals apart by stroke as well as colour.
    g.setLineDash(b.goal === 'pass' ? PASS_DASH : []);
    g.strokeRect(rect.x, rect.y, rect.w, rect.h);
    g.setLineDash([]);
    g.font = 'bold 11px system-ui, sans-serif';
    g.textAlign = 'left'; g.textBaseline = 'top';
    g.fillStyle = g.strokeStyle;
    g.fillText(b.label, rect.x + 4, rect.y + 4);
    outlined.push({ label: b.label, goal: b.goal, dash: b.goal === 'pass' ? PASS_DASH : [], ...rect });
  }
  box.dataset.bands = JSON.stringify(outlined);
  g.restore();
  g.strokeStyle = '#8d95a5';
  g.lineWidth = 1;
  g.strokeRect(L + 0.5, T + 0.5, pw, ph);
  g.fillStyle = '#4a5263';
  g.font = '11px system-ui, sans-serif';
  g.textAlign = 'center'; g.textBaseline = 'top';
  for (let m = 0; m <= 1.0001; m += 0.2) g.fillText(m.toFixed(1), X(m), T + ph + 6);
  g.fillText('μ / π', L + pw / 2, T + ph + 19);
  g.textAlign = 'right'; g.textBaseline = 'middle';
  const ostep = niceStep(yb - ya, 6);
  for (let o = Math.ceil(ya / ostep) * ostep; o <= yb; o += ostep) g.fillText(String(Number(o.toFixed(3))), L - 6, Y(o));
  g.save();
  g.translate(12, T + ph / 2); g.rotate(-Math.PI / 2);
  g.textAlign = 'center'; g.fillText('Ω = ω / ω_ref', 0, 0);
  g.restore();
  // Colour bar.
  const cx = L + pw + 14, cw = 12;
  for (let i = 0; i < ph; i++) {
    const [r, gg, b] = colour(1 - i / ph);
    g.fillStyle = `rgb(${r | 0}, ${gg | 0}, ${b | 0})`;
    g.fillRect(cx, T + i, cw, 1.5);
  }
  g.strokeRect(cx + 0.5, T + 0.5, cw, ph);
  g.fillStyle = '#4a5263';
  g.textAlign = 'left';
  for (let d = 0; d <= 6; d += 2) {
    const y = T + ph * (d / 6);
    g.fillText(`1e${Math.round(hiL - d)}`, cx + cw + 4, y);
  }
  box.dataset.grid = `${P}x${Q}`;
  box.dataset.max = String(max);
}

export function thetaCell(t, err) {
  const known = t !== null && t !== undefined;
  const td = el('td', { class: 'theta', dataset: { theta: known ? String(t) : '' }, text: known ? fmt(t, 3) : '—' });
  if (err && !(err.status === 404)) td.title = `${err.code}: ${err.message}`;
  if (t > 0) {
    // log10 Θ in [-3, 1] -> blue (suppressed) .. white (1) .. red (amplified)
    const l = Math.log10(t);
    const f = l < 0 ? Math.min(1, -l / 3) : Math.min(1, l);
    const c = l < 0 ? [255 - 180 * f, 255 - 130 * f, 255] : [255, 255 - 160 * f, 255 - 160 * f];
    td.style.backgroundColor = `rgb(${c[0] | 0}, ${c[1] | 0}, ${c[2] | 0})`;
    if (l < -2) td.style.color = '#fff';
  }
  return td;
}

// The job's request (API.md: the job view's `request`, the canonical job as stored, every
// default filled in), grouped by its parts, with the JSON to copy; a note when the
// coordinator reports none.
export function renderRequest(box, job) {
  const req = job && job.request;
  if (!req || typeof req !== 'object') {
    box.dataset.request = 'absent';
    box.replaceChildren(el('p', { class: 'muted', id: 'request-missing',
      text: 'This coordinator does not report the job\'s request (no `request` in the job view): its experiment, band and optimizer options are not shown.' }));
    return;
  }
  box.dataset.request = 'present';
  const parts = [];
  const order = ['name', 'band', 'objective', 'optimizer', 'experiment'];
  const keys = [...order.filter((k) => k in req), ...Object.keys(req).filter((k) => !order.includes(k))];
  const top = [];
  for (const k of keys) {
    const v = req[k];
    if (v && typeof v === 'object' && !Array.isArray(v) && !(v.omega && v.mu_over_pi)) {
      parts.push(el('div', { class: 'request-part', dataset: { part: k } },
        el('h4', { text: k }),
        el('table', { class: 'kv' }, el('tbody', null, flatten(v).map(([key, val]) =>
          el('tr', { dataset: { key: `${k}.${key}` } }, el('th', { text: key }), el('td', { class: 'mono', text: val })))))));
    } else {
      top.push(...flatten({ [k]: v }));
    }
  }
  box.replaceChildren(
    el('table', { class: 'kv', id: 'request-top' }, el('tbody', null, top.map(([key, val]) =>
      el('tr', { dataset: { key } }, el('th', { text: key }), el('td', { class: 'mono', text: val }))))),
    el('div', { class: 'request-parts' }, parts),
    el('details', null, el('summary', { text: 'The request as JSON (every default filled in)' }),
      el('pre', { id: 'request-json', class: 'mono small', text: JSON.stringify(req, null, 2) })));
}

// Several jobs' best-so-far traces over one log axis: `series` [{id, name, seq, best}],
// x = seq, each in lib.js seriesColour(i).
export function compareTrace(box, series) {
  const { g, w, h } = canvasFor(box);
  const L = 62, R = 14, T = 10, B = 34;
  const pw = w - L - R, ph = h - T - B;
  g.font = '11px system-ui, sans-serif';
  g.fillStyle = '#4a5263';
  g.strokeStyle = '#c9ced8';
  g.lineWidth = 1;
  let lo = Infinity, hi = -Infinity, x1 = 1;
  for (const s of series) {
    for (const b of s.best) if (b > 0 && b < Infinity) { if (b < lo) lo = b; if (b > hi) hi = b; }
    if (s.seq.length) x1 = Math.max(x1, s.seq[s.seq.length - 1]);
  }
  box.dataset.series = String(series.length);
  if (!(lo < Infinity)) {
    g.strokeRect(L + 0.5, T + 0.5, pw, ph);
    g.fillText('No finite value yet.', L + 10, T + 20);
    return;
  }
  let y0 = Math.log10(lo), y1 = Math.log10(hi);
  if (y1 - y0 < 0.2) { const m = (y0 + y1) / 2; y0 = m - 0.1; y1 = m + 0.1; }
  const pad = (y1 - y0) / 20;
  y0 -= pad; y1 += pad;
  const X = (s) => L + s / x1 * pw;
  const Y = (v) => T + (1 - (Math.log10(v) - y0) / (y1 - y0)) * ph;
  g.textAlign = 'right'; g.textBaseline = 'middle';
  g.beginPath();
  let lastLabel = Infinity;
  for (let d = Math.floor(y0); d <= Math.ceil(y1); d++) {
    for (const m of (y1 - y0 > 3 ? [1] : [1, 2, 5])) {
      const v = m * Math.pow(10, d);
      const lv = Math.log10(v);
      if (lv < y0 || lv > y1) continue;
      const y = Math.round(Y(v)) + 0.5;
      g.moveTo(L, y); g.lineTo(L + pw, y);
      if (lastLabel - y >= 14) { g.fillText(m === 1 ? (d === 0 ? '1' : `1e${d}`) : fmt(v, 2), L - 6, y); lastLabel = y; }
    }
  }
  g.stroke();
  g.textAlign = 'center'; g.textBaseline = 'top';
  const step = niceStep(x1, 8);
  for (let s = 0; s <= x1; s += step) g.fillText(String(Math.round(s)), X(s), T + ph + 6);
  g.fillText('evaluation (seq)', L + pw / 2, T + ph + 19);
  g.strokeStyle = '#8d95a5';
  g.strokeRect(L + 0.5, T + 0.5, pw, ph);
  g.save();
  g.beginPath(); g.rect(L, T, pw, ph); g.clip();
  series.forEach((s, i) => {
    g.strokeStyle = seriesColour(i);
    g.lineWidth = 2;
    g.beginPath();
    let started = false, lastY = 0;
    for (let k = 0; k < s.seq.length; k++) {
      const b = s.best[k];
      if (!(b > 0 && b < Infinity)) continue;
      const x = X(s.seq[k]), y = Y(b);
      if (!started) { g.moveTo(x, y); started = true; } else if (y !== lastY) { g.lineTo(x, lastY); g.lineTo(x, y); }
      lastY = y;
    }
    if (started) g.lineTo(X(s.seq[s.seq.length - 1]), lastY);
    g.stroke();
  });
  g.restore();
  g.save();
  g.translate(14, T + ph / 2); g.rotate(-Math.PI / 2);
  g.textAlign = 'center'; g.textBaseline = 'middle'; g.fillStyle = '#4a5263';
  g.fillText('best so far L̂', 0, 0);
  g.restore();
}
