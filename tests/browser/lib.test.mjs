// The dashboard's pure functions (coordinator/src/dashboard/lib.js) outside the browser:
//   node --test tests/browser/lib.test.mjs
// (tests/browser/run.sh runs it before the Selenium suite). lib.js is an ES module with no
// imports; it is loaded from its text as a data: URL, so no package.json is needed.

import { test } from 'node:test';
import assert from 'node:assert/strict';
import { readFileSync } from 'node:fs';

const src = readFileSync(new URL('../../coordinator/src/dashboard/lib.js', import.meta.url));
const lib = await import(`data:text/javascript;base64,${src.toString('base64')}`);

// The default P-wave detector window (SPEC section 5): n_z = 76, n_t = 116.
const grid = (nz, nt) => ({
  mu: Array.from({ length: Math.floor(nz / 2) + 1 }, (_, p) => (2 * p) / nz),
  omega: Array.from({ length: Math.ceil(nt / 2) }, (_, q) => (8 * q) / nt),
});
const G = grid(76, 116);
const band = (o0, o1, m0, m1) => ({ omega: [o0, o1], mu_over_pi: [m0, m1] });

test('band cells follow SPEC section 5: by index, [a, b) with the 1e-9 rule', () => {
  // mu/pi = 2p/76 in [0.2, 0.4): p = 8..15 (7.6 rounds up, 15.2 down); Omega = 8q/116 < 2: q <= 28.
  assert.deepEqual(lib.bandCells(band(0, 2, 0.2, 0.4), G), { p0: 8, p1: 15, q0: 0, q1: 28 });
  // A grid whose mu hits 0.6 exactly: mu = 0.6 pi belongs to Gamma_4, not Gamma_3.
  const g10 = grid(10, 16);
  assert.equal(lib.bandCells(lib.STRIPES[2], g10).p1, 2); // 0.4 only (0.6 excluded)
  assert.equal(lib.bandCells(lib.STRIPES[3], g10).p0, 3); // 0.6 included
  // Gamma_5 ends at mu = pi: the last column (mu/pi = 1) is outside [0.8, 1).
  assert.equal(lib.bandCells(lib.STRIPES[4], g10).p1, 4);
  // A band between two cells holds none.
  assert.equal(lib.bandCells(band(0, 2, 0.201, 0.202), g10), null);
});

test('band to pixels: the rectangle around the summed cells, inside the frame', () => {
  const frame = { L: 48, T: 10, pw: 500, ph: 300 };
  const a = lib.spectrumAxes(G, frame);
  assert.equal(a.X(0), 48);
  assert.equal(a.X(1), 548);
  assert.equal(a.Y(a.ya), 310);
  assert.equal(a.Y(a.yb), 10);
  const r = lib.bandRect(band(0, 2, 0.2, 0.4), G, frame);
  const dmu = 2 / 76, dom = 8 / 116;
  // Left edge half a cell before the first summed column (p = 8), right half after p = 15.
  assert.equal(r.x, Math.round(48 + (8 * dmu - dmu / 2) * 500));
  assert.equal(r.x + r.w, Math.round(48 + (15 * dmu + dmu / 2) * 500));
  // Bottom: the lowest row's lower edge is below Omega = 0, clipped to the frame.
  assert.equal(r.y + r.h, 310);
  const yb = 57 * dom + dom / 2; // the top of the last row (q = 57)
  assert.equal(r.y, Math.round(10 + (1 - (28 * dom + dom / 2 + dom / 2) / (yb + dom / 2)) * 300));
  assert.ok(r.w > 0 && r.h > 0 && r.x >= 48 && r.y >= 10);
  // Wider bands are wider, higher bands higher.
  const wide = lib.bandRect(band(0, 2, 0, 1), G, frame);
  assert.equal(wide.x, 48);
  assert.equal(wide.x + wide.w, Math.round(48 + (37 * dmu + dmu / 2) * 500));
  const high = lib.bandRect(band(2, 4, 0.2, 0.4), G, frame);
  assert.ok(high.y + high.h <= r.y + 1 && high.y === 10);
  assert.equal(lib.bandRect(band(0, 2, 0.201, 0.202), grid(10, 16), frame), null);
});

test('best so far: a running minimum that skips NaN and null', () => {
  assert.deepEqual(lib.bestSoFar([3, 2, 5, 1, 4]), [3, 2, 2, 1, 1]);
  const b = lib.bestSoFar([null, NaN, 2, null, 1]);
  assert.ok(Number.isNaN(b[0]) && Number.isNaN(b[1]));
  assert.deepEqual(b.slice(2), [2, 2, 1]);
  assert.deepEqual(lib.bestSoFar([]), []);
  assert.equal(lib.nextBest(NaN, 3), 3);
  assert.equal(lib.nextBest(3, NaN), 3);
  assert.equal(lib.nextBest(3, 4), 3);
});

test('phase colours: one hue per phase, shades per search, stable', () => {
  const hue = Object.fromEntries(lib.PHASES.map((p) => [p, lib.phaseColour(p, 0)]));
  assert.equal(new Set(Object.values(hue)).size, 4);
  for (const p of lib.PHASES) assert.match(lib.phaseColour(p, 0), /^rgb\(\d+, \d+, \d+\)$/);
  assert.equal(lib.phaseColour('powell', 1), lib.phaseColour('powell', 1));
  assert.notEqual(lib.phaseColour('powell', 1), lib.phaseColour('powell', 0));
  assert.equal(lib.phaseColour('powell', 4), lib.phaseColour('powell', 0)); // four shades, then again
  assert.notEqual(lib.phaseColour('polish', 1), lib.phaseColour('powell', 1));
  assert.equal(lib.phaseColour(undefined, 0), lib.phaseColour('something-new', 0));
  assert.equal(lib.phaseKey('screen', 0), 'screen');
  assert.equal(lib.phaseKey('polish', 2), 'polish/2');
  assert.equal(lib.phaseKey('powell', 0), 'powell');
});

test('a job\'s bands and its own row of Theta come from its request', () => {
  const g2 = lib.STRIPES[1];
  assert.deepEqual(g2, band(0, 2, 0.2, 0.4));
  assert.equal(lib.stripeIndex(g2), 2);
  assert.equal(lib.bandName(band(0, 1.5, 0.2, 0.4)), 'Ω ∈ [0, 1.5), μ/π ∈ [0.2, 0.4)');
  assert.deepEqual(lib.jobBands({ band: g2 }), [{ band: g2, goal: 'band', label: 'job band Γ2' }]);
  assert.deepEqual(lib.jobBands(undefined), []);
  const filter = { objective: { stop: [lib.STRIPES[3]], pass: [lib.STRIPES[0]] } };
  assert.deepEqual(lib.jobBands(filter).map((b) => b.label), ['stop Γ4', 'pass Γ1']);
  // A band job: Theta of its band is delta, L is delta times the baseline.
  const own = lib.ownBandRows({ request: { band: g2 }, baseline: 2e-9 }, { fun: 0.25 });
  assert.deepEqual(own, [{ label: 'job band Γ2', band: g2, goal: 'band', theta: 0.25, L: 5e-10 }]);
  // Without a request: delta, labelled as such.
  assert.equal(lib.ownBandRows({ baseline: 1 }, { fun: 0.5 })[0].label, 'job band (δ)');
  // A finished filter: its terms' Theta.
  const terms = [{ band: lib.STRIPES[3], goal: 'stop', theta: 0.01, floor_holds: true }];
  assert.deepEqual(lib.ownBandRows({ request: filter, result: { terms } }, { fun: -2 }).map((r) => [r.label, r.theta]),
    [['stop Γ4', 0.01]]);
  // A running filter: its bands, Theta not known yet.
  assert.deepEqual(lib.ownBandRows({ request: filter }, { fun: -2 }).map((r) => r.theta), [null, null]);
});

test('a filter job: F on a linear trace, its terms table from the view\'s terms', () => {
  const filter = { objective: { stop: [lib.STRIPES[3]], pass: [lib.STRIPES[0], lib.STRIPES[1]], pass_at_least: 0.5 } };
  const bandJob = { request: { band: lib.STRIPES[1] }, baseline: 1e-9 };
  assert.equal(lib.isFilter({ request: filter }), true);
  // Without the request (an older coordinator's view): what only a filter's view carries.
  assert.equal(lib.isFilter({ baselines: [1, 2] }), true);
  assert.equal(lib.isFilter({ best: { fun: -1, terms: [] } }), true);
  assert.equal(lib.isFilter(bandJob), false);
  assert.equal(lib.isFilter(null), false);
  assert.equal(lib.traceScale({ request: filter }), 'linear');
  assert.equal(lib.traceScale(bandJob), 'log');
  // F is negative once the stop band is suppressed: drawn on the linear axis, dropped by
  // the log one (as a delta of 0 or less would be).
  assert.equal(lib.traceY(-1.5, 'linear'), -1.5);
  assert.equal(lib.traceY(-1.5, 'log'), null);
  assert.equal(lib.traceY(0.01, 'log'), -2);
  assert.equal(lib.traceY(NaN, 'linear'), null);
  assert.equal(lib.traceY(Infinity, 'linear'), null);
  assert.equal(lib.traceY(null, 'linear'), null);
  const [lo, hi] = lib.traceRange([0.5, -2, NaN, -0.5, Infinity], 'linear');
  assert.ok(Math.abs(lo - (-2 - 2.5 / 20)) < 1e-12 && Math.abs(hi - (0.5 + 2.5 / 20)) < 1e-12, `${lo} ${hi}`);
  assert.deepEqual(lib.traceRange([-1, -1], 'linear').map((v) => Number(v.toFixed(12))), [-1.11, -0.89]);
  assert.deepEqual(lib.traceRange([NaN], 'linear'), [-1, 1]);
  // The log range of a band job is unchanged: decades of the positive values.
  const [a, b] = lib.traceRange([1, 0.01, -3], 'log');
  assert.ok(Math.abs(a - (-2.1)) < 1e-12 && Math.abs(b - 0.1) < 1e-12, `${a} ${b}`);

  const terms = [
    { band: lib.STRIPES[3], goal: 'stop', theta: 0.01, floor_holds: null },
    { band: lib.STRIPES[0], goal: 'pass', theta: 0.8, floor_holds: true },
    { band: lib.STRIPES[1], goal: 'pass', theta: 0.05, floor_holds: false },
  ];
  const rows = lib.termRows({ request: filter }, terms);
  assert.deepEqual(rows.map((r) => [r.label, r.goal, r.theta, r.floor, r.holds]), [
    ['stop Γ4', 'stop', 0.01, null, null],
    ['pass Γ1', 'pass', 0.8, 0.5, true],
    ['pass Γ2', 'pass', 0.05, 0.5, false],
  ]);
  assert.ok(Math.abs(rows[0].db - -20) < 1e-12, rows[0].db);
  assert.ok(Math.abs(rows[1].db - 10 * Math.log10(0.8)) < 1e-12);
  // Shortfall in decades: none above the floor, one decade at 0.05 under 0.5; a stop band
  // has none.
  assert.equal(rows[0].shortfall, null);
  assert.equal(rows[1].shortfall, 0);
  assert.ok(Math.abs(rows[2].shortfall - 1) < 1e-12, rows[2].shortfall);
  // Θ not known: no dB, no shortfall, the floor not held.
  const missing = lib.termRows({ request: filter }, [{ band: lib.STRIPES[0], goal: 'pass', theta: null, floor_holds: false }]);
  assert.deepEqual([missing[0].db, missing[0].shortfall, missing[0].holds], [null, null, false]);
  // The floor: the request's, else SPEC's default.
  assert.equal(lib.termRows({ request: { objective: { stop: [], pass: [] } } }, terms)[1].floor, 0.5);
  assert.equal(lib.termRows({ request: { objective: { ...filter.objective, pass_at_least: 0.7 } } }, terms)[1].floor, 0.7);
  assert.deepEqual(lib.termRows({ request: filter }, undefined), []);
  assert.equal(lib.termsText(rows),
    'stop Γ4 -20.00 dB; pass Γ1 -0.97 dB (floor holds); pass Γ2 -13.01 dB (under the floor)');
  assert.equal(lib.termsText([]), null);
});

test('the request is flattened to dotted keys', () => {
  const flat = lib.flatten({ experiment: { column: { k: 3 }, wave: 'P', density_range: [0.4, 1.6] },
    optimizer: { maxiter: null, x0: [1, 2] } });
  assert.deepEqual(flat, [['experiment.column.k', '3'], ['experiment.wave', '"P"'],
    ['experiment.density_range', '[0.4, 1.6]'], ['optimizer.maxiter', 'null'], ['optimizer.x0', '[1, 2]']]);
});

test('numbers are shown with four digits, exponents outside [1e-3, 1e5)', () => {
  assert.equal(lib.fmt(0.123456), '0.1235');
  assert.equal(lib.fmt(1.5e-9), '1.500e-9');
  assert.equal(lib.fmt(null), '—');
  assert.equal(lib.fmt(Infinity), '∞');
});

test('the suppression in the band is 10 log10 delta dB, printed with two decimals', () => {
  assert.equal(lib.suppressionDb(1), 0);
  assert.equal(lib.suppressionDb(0.01), -20);
  assert.ok(Math.abs(lib.suppressionDb(0.5) - 10 * Math.log10(0.5)) < 1e-12);
  assert.equal(lib.suppressionDb(10), 10);
  for (const bad of [0, -1, NaN, Infinity, null, undefined, '0.5']) assert.equal(lib.suppressionDb(bad), null, String(bad));
  assert.equal(lib.suppressionText(0.01), 'suppression in the band: -20.00 dB (δ = 0.01)');
  assert.equal(lib.suppressionText(0.123456789), 'suppression in the band: -9.08 dB (δ = 0.123457)');
  assert.equal(lib.suppressionText(1), 'suppression in the band: 0.00 dB (δ = 1)');
  assert.equal(lib.suppressionText(0.99999), 'suppression in the band: -0.00 dB (δ = 0.99999)');
  assert.equal(lib.suppressionText(null), null);
});

test('one colour scale: the largest energy over every grid', () => {
  assert.equal(lib.maxEnergy({ energy: [1, 3, 2] }, { energy: [0, 5] }), 5);
  assert.equal(lib.maxEnergy({ energy: [0, -1] }, null), 0);
  assert.equal(lib.maxEnergy(), 0);
});
