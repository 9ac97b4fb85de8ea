// The dashboard's pure functions: no DOM, no fetch, no clock beyond Date parsing. Imported
// by the page's modules and by tests/browser/lib.test.mjs (node --test), so what the
// pictures are made of is tested outside the browser too.

export const TERMINAL = new Set(['succeeded', 'failed', 'cancelled']);

export function fmt(v, digits) {
  if (v === null || v === undefined || Number.isNaN(v)) return '—';
  if (typeof v !== 'number') return String(v);
  if (!Number.isFinite(v)) return v > 0 ? '∞' : '−∞';
  const a = Math.abs(v);
  if (a !== 0 && (a < 1e-3 || a >= 1e5)) return v.toExponential((digits || 4) - 1);
  return Number(v.toPrecision(digits || 4)).toString();
}

export function fmtTime(iso) {
  if (!iso) return '—';
  const d = new Date(iso);
  if (Number.isNaN(d.getTime())) return iso;
  const p = (n) => String(n).padStart(2, '0');
  return `${d.getFullYear()}-${p(d.getMonth() + 1)}-${p(d.getDate())} ` +
    `${p(d.getHours())}:${p(d.getMinutes())}:${p(d.getSeconds())}`;
}

// The search method: the view's own `method` when the coordinator sends one, else
// what its progress and result show (a screen means "global"; an L-BFGS-B phase, or a
// result with `jac`, "lbfgsb").
export function methodOf(job) {
  if (job.method) return job.method;
  const p = job.progress;
  const phases = job.result && job.result.phases;
  if ((p && (p.phase === 'screen' || p.phase === 'polish')) || (phases && phases.screen)) {
    return 'global';
  }
  const starts = (p && p.starts_total) || (phases && phases.starts && phases.starts.length) || 1;
  const lbfgsb = (p && p.phase === 'lbfgsb') || (job.result && job.result.jac);
  const local = lbfgsb ? 'lbfgsb' : 'powell';
  return starts > 1 ? `${local} ×${starts}` : local;
}

export function phaseOf(job) {
  if (job.progress) return job.progress.phase;
  return TERMINAL.has(job.status) ? '—' : job.status === 'queued' ? '—' : '…';
}

export function progressOf(job) {
  const p = job.progress;
  if (!p) return null;
  if (p.phase === 'screen' && p.screen_total > 0) {
    return { done: p.screen_done, total: p.screen_total, text: `${p.screen_done} / ${p.screen_total} layouts` };
  }
  if (p.starts_total > 0) {
    return {
      done: p.starts_done, total: p.starts_total,
      text: `${p.starts_done} / ${p.starts_total} searches (${p.starts_running} running)`,
    };
  }
  return null;
}

export function niceStep(span, n) {
  const raw = span / Math.max(1, n);
  const p = Math.pow(10, Math.floor(Math.log10(raw)));
  const m = raw / p;
  return (m < 1.5 ? 1 : m < 3.5 ? 2 : m < 7.5 ? 5 : 10) * p;
}

// A perceptual colour map (viridis-like anchors), t in [0, 1].
export const CMAP = [[68, 1, 84], [72, 40, 120], [62, 74, 137], [49, 104, 142], [38, 130, 142],
  [31, 158, 137], [53, 183, 121], [109, 205, 89], [180, 222, 44], [253, 231, 37]];

export function colour(t) {
  const x = Math.min(1, Math.max(0, t)) * (CMAP.length - 1);
  const i = Math.min(CMAP.length - 2, Math.floor(x));
  const f = x - i;
  const a = CMAP[i], b = CMAP[i + 1];
  return [a[0] + (b[0] - a[0]) * f, a[1] + (b[1] - a[1]) * f, a[2] + (b[2] - a[2]) * f];
}

// ---------------------------------------------------------------------------------
// Bands (SPEC section 6: mu in units of pi, Omega = w / w_ref).

// SPEC's five stripes Gamma_1..5: Omega in [0, 2), mu/pi in [0.2 (k - 1), 0.2 k).
export const STRIPES = [0, 1, 2, 3, 4].map((k) => ({
  omega: [0, 2],
  mu_over_pi: [Number((0.2 * k).toFixed(1)), Number((0.2 * (k + 1)).toFixed(1))],
}));

// Whether two bands are the same rectangle (to 1e-9, as the coordinator's same_band).
export function sameBand(a, b) {
  if (!a || !b || !a.omega || !b.omega || !a.mu_over_pi || !b.mu_over_pi) return false;
  const close = (x, y) => Math.abs(x - y) <= 1e-9;
  return close(a.omega[0], b.omega[0]) && close(a.omega[1], b.omega[1]) &&
    close(a.mu_over_pi[0], b.mu_over_pi[0]) && close(a.mu_over_pi[1], b.mu_over_pi[1]);
}

// 1..5 when the band is SPEC's stripe Gamma_k, else 0.
export function stripeIndex(band) {
  const i = STRIPES.findIndex((s) => sameBand(s, band));
  return i + 1;
}

// "Ω ∈ [0, 2), μ/π ∈ [0.2, 0.4)".
export function bandText(band) {
  if (!band || !band.omega || !band.mu_over_pi) return '—';
  const n = (v) => String(Number(Number(v).toPrecision(6)));
  return `Ω ∈ [${n(band.omega[0])}, ${n(band.omega[1])}), μ/π ∈ [${n(band.mu_over_pi[0])}, ${n(band.mu_over_pi[1])})`;
}

// "Γ2" for a stripe, else the band's text.
export function bandName(band) {
  const k = stripeIndex(band);
  return k ? `Γ${k}` : bandText(band);
}

// The bands a job's request names, each {band, goal, label}: its `band` (goal "band"), or
// its objective's stop and pass bands. [] without a request (a coordinator that does not
// report one).
export function jobBands(request) {
  if (!request) return [];
  if (request.objective) {
    const o = request.objective;
    return [
      ...(o.stop || []).map((band) => ({ band, goal: 'stop', label: `stop ${bandName(band)}` })),
      ...(o.pass || []).map((band) => ({ band, goal: 'pass', label: `pass ${bandName(band)}` })),
    ];
  }
  if (request.band) {
    const k = stripeIndex(request.band);
    return [{ band: request.band, goal: 'band', label: k ? `job band Γ${k}` : 'job band' }];
  }
  return [];
}

// The rows the Θ table adds for the job's own band(s), each {label, band, goal, theta, L}:
// for a job with `band` (or when the request is unknown and the result has no filter
// terms), Θ of that band is the job's best value δ = L(X, band) / L(X0, band) itself, and
// L = δ times the baseline; for a filter, each term's Θ once the result names it.
export function ownBandRows(job, best) {
  const request = job && job.request;
  const terms = job && job.result && job.result.terms;
  if ((request && request.objective) || terms) {
    const bands = request ? jobBands(request) : [];
    if (terms) {
      return terms.map((t) => ({
        label: `${t.goal} ${bandName(t.band)}`, band: t.band, goal: t.goal,
        theta: typeof t.theta === 'number' ? t.theta : null, L: null,
      }));
    }
    return bands.map((b) => ({ label: b.label, band: b.band, goal: b.goal, theta: null, L: null }));
  }
  const fun = best && typeof best.fun === 'number' ? best.fun : null;
  const base = job && typeof job.baseline === 'number' ? job.baseline : null;
  const band = request ? request.band : null;
  const k = band ? stripeIndex(band) : 0;
  return [{
    label: band ? (k ? `job band Γ${k}` : 'job band') : 'job band (δ)',
    band, goal: 'band', theta: fun, L: fun !== null && base !== null ? fun * base : null,
  }];
}

// Whether a job is a filter (SPEC section 6): its request names an objective, or its view
// carries what only a filter's has (baselines, terms). Its value is then F, in decades and
// negative once the stop bands are suppressed, not a ratio δ.
export function isFilter(job) {
  if (!job) return false;
  return Boolean((job.request && job.request.objective) || job.baselines
    || (job.best && job.best.terms) || (job.result && job.result.terms));
}

// The trace's axis for a job: 'linear' for a filter's F (a log axis would drop every
// negative value), 'log' for δ.
export function traceScale(job) {
  return isFilter(job) ? 'linear' : 'log';
}

// What the trace can draw of value `v` on `scale`: its position (log10 v on 'log', v on
// 'linear'), or null when it cannot be drawn there (non-finite; not positive on 'log').
export function traceY(v, scale) {
  if (typeof v !== 'number' || !Number.isFinite(v)) return null;
  if (scale === 'linear') return v;
  return v > 0 ? Math.log10(v) : null;
}

// The trace's y range in traceY's units over `values`, a twentieth of the span as margin,
// at least 0.2 wide; [-1, 1] when nothing can be drawn.
export function traceRange(values, scale) {
  let lo = Infinity, hi = -Infinity;
  for (const v of values) {
    const y = traceY(v, scale);
    if (y === null) continue;
    if (y < lo) lo = y;
    if (y > hi) hi = y;
  }
  if (!(lo < Infinity)) return [-1, 1];
  if (hi - lo < 0.2) { const m = (lo + hi) / 2; lo = m - 0.1; hi = m + 0.1; }
  const pad = (hi - lo) / 20;
  return [lo - pad, hi + pad];
}

// A filter's floor tau (the request's pass_at_least; SPEC's default 0.5 when not reported).
export function filterFloor(job) {
  const o = job && job.request && job.request.objective;
  return o && typeof o.pass_at_least === 'number' ? o.pass_at_least : 0.5;
}

// The rows of a filter's terms table, one per objective band of `terms` (the view's
// best.terms or result.terms), each {label, band, goal, theta, db, floor, holds,
// shortfall}: Θ, 10 log10 Θ, for a pass band the floor τ, whether Θ ≥ τ holds (the
// coordinator's verdict) and the shortfall max(0, log10 τ - log10 Θ) in decades (what the
// penalty squares); null where not known or not applicable. [] for no terms.
export function termRows(job, terms) {
  if (!Array.isArray(terms)) return [];
  const floor = filterFloor(job);
  return terms.map((t) => {
    const theta = typeof t.theta === 'number' && Number.isFinite(t.theta) ? t.theta : null;
    const pass = t.goal === 'pass';
    const log = theta !== null && theta > 0 ? Math.log10(theta) : null;
    return {
      label: `${t.goal} ${bandName(t.band)}`, band: t.band, goal: t.goal, theta,
      db: log === null ? null : 10 * log,
      floor: pass ? floor : null,
      holds: pass ? t.floor_holds === true : null,
      shortfall: pass && log !== null ? Math.max(0, Math.log10(floor) - log) : null,
    };
  });
}

// The line under a filter's spectra: each band's Θ in dB, a pass band's with whether its
// floor holds ("stop Γ4 −12.30 dB; pass Γ1 −1.20 dB (floor holds)").
export function termsText(rows) {
  if (!rows.length) return null;
  const db = (v) => (v === null ? '—' : `${(v === 0 ? 0 : v).toFixed(2)} dB`);
  return rows.map((r) => `${r.label} ${db(r.db)}${r.goal === 'pass' ? (r.holds ? ' (floor holds)' : ' (under the floor)') : ''}`).join('; ');
}

// The spectrum's cells a band sums, by index as SPEC section 5 assigns them (a cell is
// inside [a, b) when its coordinate is >= a - 1e-9 and < b - 1e-9): {p0, p1, q0, q1}
// inclusive on the grid's mu (units of pi) and omega axes, or null when it holds none.
export function bandCells(band, grid) {
  const inside = (v, [a, b]) => v >= a - 1e-9 && v < b - 1e-9;
  const range = (axis, iv) => {
    let lo = -1, hi = -1;
    for (let i = 0; i < axis.length; i++) {
      if (inside(axis[i], iv)) { if (lo < 0) lo = i; hi = i; }
    }
    return lo < 0 ? null : [lo, hi];
  };
  if (!band || !grid) return null;
  const p = range(grid.mu, band.mu_over_pi);
  const q = range(grid.omega, band.omega);
  if (!p || !q) return null;
  return { p0: p[0], p1: p[1], q0: q[0], q1: q[1] };
}

// The suppression in the band in decibels, 10 log10 delta (delta = the job's best value,
// L_best / L_homogeneous; coordinator/src/report suppression_db): null unless delta is
// finite and positive.
export function suppressionDb(delta) {
  return typeof delta === 'number' && Number.isFinite(delta) && delta > 0 ? 10 * Math.log10(delta) : null;
}

// The line under the two spectra: "suppression in the band: X dB (delta = ...)", X with
// two decimals; null when suppressionDb is.
export function suppressionText(delta) {
  const db = suppressionDb(delta);
  if (db === null) return null;
  return `suppression in the band: ${(db === 0 ? 0 : db).toFixed(2)} dB (δ = ${fmt(delta, 6)})`;
}

// The largest energy over several spectrum grids (the top of one shared colour scale), 0
// when none is positive.
export function maxEnergy(...grids) {
  let max = 0;
  for (const s of grids) for (const e of (s && s.energy) || []) if (e > max) max = e;
  return max;
}

// The spectrum plot's axes for a grid drawn in the frame {L, T, pw, ph} (pixels): cells
// centred on the grid values, mu/pi from 0 to 1 across, Omega upwards from 0 (or the first
// cell's lower edge) to the last cell's upper edge. X(mu/pi) and Y(Omega) give pixels.
export function spectrumAxes(grid, frame) {
  const P = grid.mu.length, Q = grid.omega.length;
  const mu0 = grid.mu[0], mu1 = grid.mu[P - 1];
  const om0 = grid.omega[0], om1 = grid.omega[Q - 1];
  const dmu = P > 1 ? (mu1 - mu0) / (P - 1) : 1;
  const dom = Q > 1 ? (om1 - om0) / (Q - 1) : 1;
  const xa = 0, xb = 1;
  const ya = Math.min(0, om0 - dom / 2), yb = om1 + dom / 2;
  const { L, T, pw, ph } = frame;
  const X = (m) => L + (m - xa) / (xb - xa) * pw;
  const Y = (o) => T + (1 - (o - ya) / (yb - ya)) * ph;
  return { P, Q, mu0, mu1, om0, om1, dmu, dom, xa, xb, ya, yb, X, Y };
}

// The pixel rectangle {x, y, w, h} (whole pixels, clipped to the frame) around the cells a
// band sums, or null when it sums none.
export function bandRect(band, grid, frame) {
  const c = bandCells(band, grid);
  if (!c) return null;
  const a = spectrumAxes(grid, frame);
  const left = a.X(grid.mu[c.p0] - a.dmu / 2), right = a.X(grid.mu[c.p1] + a.dmu / 2);
  const top = a.Y(grid.omega[c.q1] + a.dom / 2), bottom = a.Y(grid.omega[c.q0] - a.dom / 2);
  const clip = (v, lo, hi) => Math.min(hi, Math.max(lo, v));
  const x0 = Math.round(clip(left, frame.L, frame.L + frame.pw));
  const x1 = Math.round(clip(right, frame.L, frame.L + frame.pw));
  const y0 = Math.round(clip(top, frame.T, frame.T + frame.ph));
  const y1 = Math.round(clip(bottom, frame.T, frame.T + frame.ph));
  return { x: x0, y: y0, w: x1 - x0, h: y1 - y0 };
}

// ---------------------------------------------------------------------------------
// Traces.

// The best so far after `prev` when `v` comes (NaN: none yet; a NaN value changes
// nothing).
export function nextBest(prev, v) {
  if (Number.isNaN(prev)) return v;
  if (Number.isNaN(v)) return prev;
  return Math.min(prev, v);
}

// The best so far at every point of `values` (null and non-numbers count as NaN).
export function bestSoFar(values) {
  const out = new Array(values.length);
  let b = NaN;
  for (let i = 0; i < values.length; i++) {
    const v = typeof values[i] === 'number' ? values[i] : NaN;
    b = nextBest(b, v);
    out[i] = b;
  }
  return out;
}

// The phases of a search (API.md: an evaluation's `phase`), in the order they run, with
// their colours on the trace.
export const PHASES = ['screen', 'polish', 'powell', 'lbfgsb'];
const PHASE_RGB = {
  screen: [128, 134, 148], // grey: the binary layouts
  polish: [47, 138, 87], // green
  powell: [58, 96, 180], // blue
  lbfgsb: [150, 62, 170], // purple
};
const OTHER_RGB = [110, 110, 110];
// Searches of one phase (its `start`) take shades of its colour, four then again.
const SHADES = [0, 0.35, -0.3, 0.6];

// The colour "rgb(r, g, b)" of an evaluation of `phase`, search `start`.
export function phaseColour(phase, start) {
  const base = PHASE_RGB[phase] || OTHER_RGB;
  const s = SHADES[(Math.max(0, Math.floor(start) || 0)) % SHADES.length];
  const c = base.map((v) => Math.round(s >= 0 ? v + (255 - v) * s : v * (1 + s)));
  return `rgb(${c[0]}, ${c[1]}, ${c[2]})`;
}

// The key of an evaluation's colour group: "phase" or "phase/start" (the screen has one
// search, start 0).
export function phaseKey(phase, start) {
  return phase === 'screen' || !start ? String(phase || '?') : `${phase}/${start}`;
}

// Distinct colours for the jobs of a comparison, cycling after eight.
const SERIES = ['#d9480f', '#1c7ed6', '#2b8a3e', '#ae3ec9', '#e8590c', '#0b7285', '#5f3dc4', '#868e96'];
export function seriesColour(i) {
  return SERIES[((i % SERIES.length) + SERIES.length) % SERIES.length];
}

// ---------------------------------------------------------------------------------
// The request panel.

// A request flattened to [dotted key, shown value] pairs, objects opened, arrays of
// numbers or strings kept as one value ("[0.4, 1.6]"), bands written as bands.
export function flatten(obj, prefix) {
  const out = [];
  const p = prefix ? `${prefix}.` : '';
  for (const [k, v] of Object.entries(obj || {})) {
    const key = `${p}${k}`;
    if (v && typeof v === 'object' && !Array.isArray(v) && v.omega && v.mu_over_pi) {
      out.push([key, bandName(v) === bandText(v) ? bandText(v) : `${bandName(v)}: ${bandText(v)}`]);
    } else if (Array.isArray(v) && v.some((x) => x && typeof x === 'object')) {
      v.forEach((x, i) => {
        if (x && typeof x === 'object' && !Array.isArray(x)) out.push(...flatten({ [i]: x }, key));
        else out.push([`${key}.${i}`, JSON.stringify(x)]);
      });
    } else if (v && typeof v === 'object' && !Array.isArray(v)) {
      out.push(...flatten(v, key));
    } else {
      out.push([key, Array.isArray(v) ? `[${v.map((x) => JSON.stringify(x)).join(', ')}]` : JSON.stringify(v)]);
    }
  }
  return out;
}
