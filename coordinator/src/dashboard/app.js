// pco dashboard: plain JavaScript modules, no framework, no build step, no external
// request. This module: the API, routing and the views; dom.js builds elements, lib.js
// holds the pure functions (tested by node, tests/browser/lib.test.mjs), draw.js the
// charts and panels.
//
// Every datum comes from the coordinator's /v1 API, called with the bearer token kept in
// sessionStorage (asked for once, when a call answers 401). Views are hash routes:
// #/jobs, #/jobs/ID, #/compare?ids=A,B, #/campaigns, #/campaigns/ID, #/workers.
//
// The job view loads the history with the paged JSON, then follows the job's event stream
// (GET /v1/jobs/{id}/events) through fetch() and a stream reader, parsing the server-sent
// events itself: EventSource cannot send an Authorization header.

import { el, $, badge } from './dom.js';
import {
  TERMINAL, fmt, fmtTime, methodOf, phaseOf, progressOf, nextBest, jobBands, ownBandRows,
  seriesColour, maxEnergy, suppressionText, isFilter, traceScale, termRows, termsText,
} from './lib.js';
import {
  traceChart, drawProfile, drawStripes, drawSpectrum, thetaCell, renderRequest,
  compareTrace, drawTerms,
} from './draw.js';

const TOKEN_KEY = 'pco.token';
const STATUSES = ['queued', 'running', 'succeeded', 'failed', 'cancelled'];
const PAGE = 50; // rows of a list page
const EVAL_PAGE = 10000; // the API's largest page of evaluations

// State the browser test (and a curious user) can read: window.pcoDash.
const exposed = {
  route: null,
  job: null, // the job view's state (points, events, first paint)
  errors: [], // messages shown
};
window.pcoDash = exposed;

// ---------------------------------------------------------------------------------
// Formatting.

function progressCell(job) {
  const p = progressOf(job);
  if (!p) return TERMINAL.has(job.status) ? '—' : '';
  return el('span', null, el('progress', { max: p.total, value: p.done }), ' ', el('span', { class: 'small', text: p.text }));
}

// ---------------------------------------------------------------------------------
// The API.

class ApiError extends Error {
  constructor(status, code, message) {
    super(message);
    this.status = status;
    this.code = code;
  }
}

function token() {
  try { return sessionStorage.getItem(TOKEN_KEY); } catch (_) { return null; }
}

function authHeaders(extra) {
  const h = Object.assign({}, extra);
  const t = token();
  if (t) h.Authorization = `Bearer ${t}`;
  return h;
}

async function errorOf(resp) {
  let code = `http_${resp.status}`;
  let message = `${resp.status} ${resp.statusText || ''}`.trim();
  try {
    const text = await resp.text();
    try {
      const j = JSON.parse(text);
      if (j && j.error) {
        code = j.error.code || code;
        message = j.error.message || message;
      }
    } catch (_) {
      if (text) message = `${message}: ${text.slice(0, 300)}`;
    }
  } catch (_) { /* keep the status line */ }
  return new ApiError(resp.status, code, message);
}

// fetch() of an API path with the bearer; non-2xx answers throw an ApiError carrying the
// server's code and message.
async function request(path, opts) {
  const o = opts || {};
  let resp;
  try {
    resp = await fetch(path, {
      method: o.method || 'GET',
      headers: authHeaders(Object.assign({ Accept: o.accept || 'application/json' }, o.headers)),
      body: o.body,
      signal: o.signal,
      cache: 'no-store',
    });
  } catch (e) {
    if (e && e.name === 'AbortError') throw e;
    throw new ApiError(0, 'unreachable', `cannot reach the coordinator: ${e && e.message}`);
  }
  if (!resp.ok) throw await errorOf(resp);
  return resp;
}

async function getJson(path, opts) {
  const resp = await request(path, opts);
  return resp.json();
}

// Saves what `path` answers as a file: a plain link cannot carry the bearer.
async function download(path, fileName) {
  const resp = await request(path, { accept: '*/*' });
  const blob = await resp.blob();
  const url = URL.createObjectURL(blob);
  const a = el('a', { href: url, download: fileName });
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 10000);
}

const isAbort = (e) => e && e.name === 'AbortError';

// ---------------------------------------------------------------------------------
// Views: each render gets a context whose signal and timers end with the view.

class View {
  constructor(main) {
    this.main = main;
    this.ctrl = new AbortController();
    this.timers = [];
    this.disposers = [];
    this.dead = false;
  }
  get signal() { return this.ctrl.signal; }
  get(path) { return getJson(path, { signal: this.signal }); }
  every(ms, fn) { this.timers.push(setInterval(() => { if (!this.dead) fn(); }, ms)); }
  later(ms, fn) { this.timers.push(setTimeout(() => { if (!this.dead) fn(); }, ms)); }
  onDispose(fn) { this.disposers.push(fn); }
  dispose() {
    this.dead = true;
    this.ctrl.abort();
    for (const t of this.timers) { clearInterval(t); clearTimeout(t); }
    for (const f of this.disposers) { try { f(); } catch (_) { /* ignore */ } }
  }
  // A failure of the whole view: the login form on 401, else the server's message.
  fail(err) {
    if (this.dead || isAbort(err)) return;
    if (err instanceof ApiError && err.status === 401) { showLogin(err); return; }
    this.main.replaceChildren(errorBox(err));
  }
}

function errorBox(err) {
  const code = err instanceof ApiError ? err.code : 'error';
  const message = (err && err.message) || String(err);
  exposed.errors.push(`${code}: ${message}`);
  return el('div', { class: 'error', role: 'alert', dataset: { code } },
    el('span', { class: 'code', text: `${code}:` }), el('span', { class: 'message', text: message }));
}

// A message that does not replace the view (a refused cancel, a failed refresh).
function notify(err) {
  if (isAbort(err)) return;
  if (err instanceof ApiError && err.status === 401) { showLogin(err); return; }
  const b = $('#banner');
  const code = err instanceof ApiError ? err.code : 'error';
  const message = (err && err.message) || String(err);
  exposed.errors.push(`${code}: ${message}`);
  b.replaceChildren(el('span', { class: 'code', text: `${code}: ` }), el('span', { class: 'message', text: message }),
    ' ', el('button', { type: 'button', class: 'link', text: 'dismiss', onclick: () => { b.hidden = true; } }));
  b.dataset.code = code;
  b.hidden = false;
}

function clearBanner() {
  const b = $('#banner');
  b.hidden = true;
  b.replaceChildren();
}

let current = null;

function parseHash() {
  const h = (location.hash || '').replace(/^#\/?/, '');
  const [path, query] = h.split('?');
  const parts = path.split('/').filter(Boolean).map((s) => {
    try { return decodeURIComponent(s); } catch (_) { return s; }
  });
  return { parts, query: new URLSearchParams(query || '') };
}

function render() {
  if (current) current.dispose();
  clearBanner();
  const main = $('#main');
  main.replaceChildren();
  const { parts, query } = parseHash();
  if (parts.length === 0) {
    history.replaceState(null, '', '#/jobs');
    parts.push('jobs');
  }
  const [section, id] = parts;
  for (const a of document.querySelectorAll('[data-nav]')) {
    a.classList.toggle('active', a.dataset.nav === section);
  }
  $('#forget-token').hidden = !token();
  exposed.route = parts.join('/');
  exposed.job = null;
  const view = new View(main);
  current = view;
  const routes = {
    jobs: id === undefined ? jobsView : jobView,
    compare: compareView,
    campaigns: id === undefined ? campaignsView : campaignView,
    workers: workersView,
  };
  const f = routes[section];
  document.title = `pco: ${section}${id ? ` ${id}` : ''}`;
  if (!f || parts.length > 2 || ((section === 'workers' || section === 'compare') && id !== undefined)) {
    view.fail(new ApiError(404, 'not_found', `no such page: #/${parts.join('/')}`));
    return;
  }
  try {
    const p = f(view, id, query);
    if (p && p.catch) p.catch((e) => view.fail(e));
  } catch (e) {
    view.fail(e);
  }
}

function showLogin(err) {
  if (current) current.dispose();
  const main = $('#main');
  const had = token();
  const input = el('input', { type: 'password', id: 'token', name: 'token', autocomplete: 'current-password', required: true });
  // The first time (no token held) the page asks; only a token the server refused is an
  // error, shown with the server's message.
  const form = el('form', { class: 'login card', id: 'login', dataset: { refused: had ? 'yes' : 'no' } },
    el('h2', { text: 'Token required' }),
    had ? errorBox(err) : '',
    el('p', { class: 'muted', text: had
      ? 'The coordinator refused the token this tab holds. Enter the right one (PCO_TOKEN).'
      : 'This coordinator has a token (PCO_TOKEN). It is kept in this tab only (sessionStorage) and sent as the bearer on every call.' }),
    el('label', { for: 'token', text: 'Token' }), input,
    el('div', { class: 'row' }, el('button', { type: 'submit', class: 'primary', text: 'Use token' })));
  form.addEventListener('submit', (ev) => {
    ev.preventDefault();
    const t = input.value.trim();
    if (!t) return;
    try { sessionStorage.setItem(TOKEN_KEY, t); } catch (_) { /* private mode */ }
    render();
  });
  current = null;
  main.replaceChildren(form);
  input.focus();
}

// ---------------------------------------------------------------------------------
// A paged list (jobs, campaigns): `limit` and `cursor`, the next page's cursor in the
// response header x-next-cursor (absent on the last page).

function pagedList(view, opts) {
  // opts: path, params() -> URLSearchParams, renderRows(rows), pager (an element)
  const state = { stack: [], cursor: null, next: null };

  async function load() {
    const q = opts.params();
    q.set('limit', String(PAGE));
    if (state.cursor) q.set('cursor', state.cursor);
    const resp = await request(`${opts.path}?${q}`, { signal: view.signal });
    const rows = await resp.json();
    if (view.dead) return;
    state.next = resp.headers.get('x-next-cursor');
    opts.renderRows(rows);
    opts.pager.replaceChildren(
      el('button', { type: 'button', text: '← Newer', disabled: state.stack.length === 0, onclick: prev }),
      el('span', { class: 'muted small', text: `page ${state.stack.length + 1}` }),
      el('button', { type: 'button', text: 'Older →', disabled: !state.next, onclick: next }));
  }

  function next() {
    state.stack.push(state.cursor);
    state.cursor = state.next;
    load().catch((e) => view.fail(e));
  }

  function prev() {
    state.cursor = state.stack.pop() || null;
    load().catch((e) => view.fail(e));
  }

  function reset() {
    state.stack = [];
    state.cursor = null;
    return load();
  }

  return { load, reset };
}

// ---------------------------------------------------------------------------------
// #/jobs

// The jobs picked for comparison, kept for the tab (sessionStorage), in the order picked.
const PICK_KEY = 'pco.compare';
function picked() {
  try {
    const v = JSON.parse(sessionStorage.getItem(PICK_KEY) || '[]');
    return Array.isArray(v) ? v.filter((x) => typeof x === 'string') : [];
  } catch (_) { return []; }
}
function setPicked(ids) {
  try { sessionStorage.setItem(PICK_KEY, JSON.stringify(ids)); } catch (_) { /* private mode */ }
}

async function jobsView(view, _id, query) {
  const status = el('select', { id: 'status-filter', name: 'status' },
    el('option', { value: '', text: 'any status' }),
    STATUSES.map((s) => el('option', { value: s, text: s })));
  status.value = query.get('status') || '';
  const name = el('input', { id: 'name-filter', name: 'name', type: 'search', placeholder: 'name contains…', value: query.get('name') || '' });
  const tbody = el('tbody');
  const pager = el('div', { class: 'pager' });
  const count = el('span', { class: 'muted small' });
  const compare = el('button', { type: 'button', id: 'compare', class: 'primary' });
  const clear = el('button', { type: 'button', id: 'compare-clear', class: 'link', text: 'clear' });
  const showPicked = () => {
    const n = picked().length;
    compare.textContent = `Compare selected (${n})`;
    compare.disabled = n < 2;
    clear.hidden = n === 0;
  };
  compare.addEventListener('click', () => {
    location.hash = `#/compare?ids=${picked().map(encodeURIComponent).join(',')}`;
  });
  clear.addEventListener('click', () => {
    setPicked([]);
    for (const c of tbody.querySelectorAll('input.pick')) c.checked = false;
    showPicked();
  });
  showPicked();
  view.main.replaceChildren(
    el('h2', { text: 'Jobs' }),
    el('div', { class: 'toolbar' }, status, name, el('span', { class: 'spacer' }), compare, clear, count),
    el('div', { class: 'card' },
      el('table', { id: 'jobs' },
        el('thead', null, el('tr', null,
          el('th', { class: 'pick', title: 'pick jobs to compare' }),
          ['name', 'status', 'method', 'phase', 'progress'].map((h) => el('th', { text: h })),
          el('th', { class: 'num', text: 'nfev' }), el('th', { class: 'num', text: 'best δ' }),
          el('th', { text: 'created' }))),
        tbody),
      pager));

  const list = pagedList(view, {
    path: '/v1/jobs',
    params() {
      const q = new URLSearchParams();
      if (status.value) q.set('status', status.value);
      if (name.value.trim()) q.set('name', name.value.trim());
      return q;
    },
    renderRows(rows) {
      const chosen = new Set(picked());
      tbody.replaceChildren(...rows.map((j) => el('tr', { dataset: { id: j.id } },
        el('td', { class: 'pick' }, el('input', {
          type: 'checkbox', class: 'pick', 'aria-label': `compare ${j.name}`, checked: chosen.has(j.id),
          onchange: (ev) => {
            const ids = picked().filter((x) => x !== j.id);
            if (ev.target.checked) ids.push(j.id);
            setPicked(ids);
            showPicked();
          },
        })),
        el('td', null, el('a', { href: `#/jobs/${encodeURIComponent(j.id)}`, text: j.name })),
        el('td', null, badge(j.status)),
        el('td', { text: methodOf(j) }),
        el('td', { text: phaseOf(j) }),
        el('td', null, progressCell(j)),
        el('td', { class: 'num', text: j.nfev }),
        el('td', { class: 'num', dataset: { best: j.best ? String(j.best.fun) : '' }, text: fmt(j.best && j.best.fun) }),
        el('td', { text: fmtTime(j.created_at) }))));
      if (rows.length === 0) {
        tbody.append(el('tr', null, el('td', { colspan: 9, class: 'muted', text: 'No jobs match.' })));
      }
      count.textContent = `${rows.length} shown`;
    },
    pager,
  });

  function filtersChanged() {
    const q = new URLSearchParams();
    if (status.value) q.set('status', status.value);
    if (name.value.trim()) q.set('name', name.value.trim());
    const s = q.toString();
    history.replaceState(null, '', `#/jobs${s ? `?${s}` : ''}`);
    list.reset().catch((e) => view.fail(e));
  }
  let debounce = null;
  status.addEventListener('change', filtersChanged);
  name.addEventListener('input', () => { clearTimeout(debounce); debounce = setTimeout(filtersChanged, 250); });
  view.onDispose(() => clearTimeout(debounce));

  await list.load();
  view.every(3000, () => list.load().catch(notify));
}

// ---------------------------------------------------------------------------------
// #/jobs/ID

async function jobView(view, id) {
  performance.mark('pco:job:start');
  const base = `/v1/jobs/${encodeURIComponent(id)}`;
  const st = {
    id,
    job: null,
    seq: [], // evaluation seq
    val: [], // value (NaN when null)
    best: [], // best so far at each point
    phase: [], // each row's phase (screen, polish, powell, lbfgsb)
    start: [], // and which of the phase's searches asked
    lastSeq: -1,
    bestFun: null,
    events: [], // {seq, created_at, received} of each evaluation event
    connectedAt: null, // Date.now() when the event stream last answered
    statusEvents: 0,
    stream: 'connecting',
    transport: null, // 'events' once the stream answered
    firstPaintMs: null,
    firstPaintSinceRouteMs: null,
    spectrum: null,
    scale: 'log', // the trace's axis: 'linear' for a filter's F (lib.js traceScale)
  };
  exposed.job = st;

  // Both at once: the header and the history.
  const jobP = view.get(base);
  const histP = loadHistory(view, base, st);
  const job = await jobP;
  if (view.dead) return;
  st.job = job;

  const ui = jobSkeleton(view, st, base);
  bestTracker(view, ui, st, base);
  updateHeader(ui, st, job);
  try {
    await histP;
  } catch (e) {
    if (isAbort(e)) return;
    notify(e);
  }
  if (view.dead) return;
  ui.trace.draw();
  requestAnimationFrame(() => {
    const t = performance.now();
    performance.mark('pco:job:painted');
    performance.measure('pco:job:first-paint', 'pco:job:start', 'pco:job:painted');
    st.firstPaintMs = t; // since navigation start
    st.firstPaintSinceRouteMs = performance.getEntriesByName('pco:job:first-paint').pop().duration;
    ui.traceBox.dataset.firstPaintMs = t.toFixed(1);
  });

  refreshBest(view, ui, st, base);
  if (TERMINAL.has(job.status) && job.best) loadSpectrum(view, ui, st, base);
  follow(view, ui, st, base);
  view.every(2000, () => {
    if (TERMINAL.has(st.job.status)) return;
    view.get(base).then((j) => updateHeader(ui, st, j)).catch(notify);
  });
}

async function loadHistory(view, base, st) {
  let after = null;
  for (;;) {
    const q = new URLSearchParams({ limit: String(EVAL_PAGE) });
    if (after !== null) q.set('after', String(after));
    const rows = await view.get(`${base}/evaluations?${q}`);
    for (const r of rows) addRow(st, r);
    if (rows.length < EVAL_PAGE) return;
    after = rows[rows.length - 1].seq;
  }
}

// Appends one evaluation row (ignoring any already held); true if it was new.
function addRow(st, r) {
  if (typeof r.seq !== 'number' || r.seq <= st.lastSeq) return false;
  const v = typeof r.value === 'number' ? r.value : NaN;
  const prev = st.best.length ? st.best[st.best.length - 1] : NaN;
  const b = nextBest(prev, v);
  st.seq.push(r.seq);
  st.val.push(v);
  st.best.push(b);
  st.phase.push(r.phase);
  st.start.push(typeof r.start === 'number' ? r.start : 0);
  st.lastSeq = r.seq;
  if (!Number.isNaN(b)) st.bestFun = b;
  return true;
}

function jobSkeleton(view, st, base) {
  const ui = {};
  ui.title = el('span', { id: 'job-name' });
  ui.status = el('span', { id: 'job-status' });
  ui.facts = el('dl', { class: 'facts', id: 'job-facts' });
  ui.cancel = el('button', { type: 'button', id: 'cancel', class: 'danger', text: 'Cancel' });
  ui.resume = el('button', { type: 'button', id: 'resume', text: 'Resume' });
  ui.csv = el('a', { href: `${base}/evaluations.csv`, id: 'csv', text: 'Evaluations (CSV)' });
  ui.report = el('a', { href: `${base}/report`, id: 'report', text: 'Report (tar)' });
  ui.streamState = el('span', { class: 'muted small', id: 'stream-state', text: 'live: connecting' });
  ui.message = el('div', { id: 'job-message' });
  ui.traceBox = el('div', { class: 'chart trace', id: 'trace', dataset: { points: '0' } });
  ui.traceLegend = el('div', { class: 'legend', id: 'trace-legend' });
  ui.trace = traceChart(ui.traceBox, st, ui.traceLegend);
  ui.request = el('div', { id: 'request' });
  ui.profile = el('div', { id: 'profile' });
  ui.stripes = el('div', { id: 'stripes' });
  ui.terms = el('div', { id: 'terms' });
  ui.termsCard = el('div', { class: 'card', id: 'terms-card', hidden: true },
    el('h3', { text: 'Filter: each objective band at the best point' }), ui.terms);
  ui.traceNote = el('p', { class: 'muted small', id: 'trace-note', text: 'Dots: the value L̂ of each evaluation (log scale), coloured by the phase of the search that asked (shades: its searches); line: the best so far.' });
  ui.spectrumBox = el('div', { class: 'chart spectrum', id: 'spectrum' });
  ui.homogeneousBox = el('div', { class: 'chart spectrum', id: 'spectrum-homogeneous' });
  ui.suppression = el('p', { id: 'spectrum-suppression' });
  ui.spectrumNote = el('p', { class: 'muted small', id: 'spectrum-note' });
  ui.spectrumButton = el('button', { type: 'button', id: 'spectrum-load', text: 'Draw the spectra' });

  ui.cancel.addEventListener('click', () => act(view, ui, st, `${base}/cancel`, ui.cancel));
  ui.resume.addEventListener('click', () => act(view, ui, st, `${base}/resume`, ui.resume).then(() => {
    if (!st.following) follow(view, ui, st, base);
  }));
  const name = () => (st.job && st.job.name ? st.job.name : st.id).replace(/[^A-Za-z0-9._-]+/g, '_');
  ui.csv.addEventListener('click', (ev) => {
    ev.preventDefault();
    download(`${base}/evaluations.csv`, `${name()}-evaluations.csv`).catch(notify);
  });
  ui.report.addEventListener('click', (ev) => {
    ev.preventDefault();
    ui.report.textContent = 'Report (tar): preparing…';
    download(`${base}/report`, `${name()}-report.tar`).catch(notify)
      .finally(() => { ui.report.textContent = 'Report (tar)'; });
  });
  ui.spectrumButton.addEventListener('click', () => loadSpectrum(view, ui, st, base));

  view.main.replaceChildren(
    el('h2', null, ui.title, ui.status),
    el('div', { class: 'toolbar' }, ui.cancel, ui.resume, ui.csv, ui.report, el('span', { class: 'spacer' }), ui.streamState),
    ui.message,
    el('div', { class: 'card' }, ui.facts),
    el('div', { class: 'card', id: 'request-card' }, el('h3', { text: 'Request' }), ui.request),
    el('div', { class: 'card' },
      el('h3', { text: 'Objective of every evaluation' }),
      ui.traceBox,
      ui.traceLegend,
      ui.traceNote),
    ui.termsCard,
    el('div', { class: 'grid2' },
      el('div', { class: 'card' }, el('h3', { text: 'Best crystal: density profile' }), ui.profile),
      el('div', { class: 'card' }, el('h3', { text: 'Best crystal: Θ of its band and the five stripes' }), ui.stripes)),
    el('div', { class: 'card', id: 'spectrum-card' },
      el('h3', { text: 'Spectrum of the best crystal beside the homogeneous column\'s (forward), one colour scale, the job\'s band outlined' }),
      el('div', { class: 'spectra' },
        el('div', { class: 'panel', id: 'spectrum-best-panel' }, el('h4', { text: 'best crystal' }), ui.spectrumBox),
        el('div', { class: 'panel', id: 'spectrum-homogeneous-panel' }, el('h4', { text: 'homogeneous column' }), ui.homogeneousBox)),
      ui.suppression, ui.spectrumNote, ui.spectrumButton));
  const onResize = () => { ui.trace.draw(); if (st.spectrum) drawSpectra(ui, st); };
  window.addEventListener('resize', onResize);
  view.onDispose(() => window.removeEventListener('resize', onResize));
  return ui;
}

function updateHeader(ui, st, job) {
  const prevBest = st.job && st.job.best ? st.job.best.fun : null;
  const hadRequest = ui.request.dataset.request;
  st.job = job;
  if (!hadRequest || (hadRequest === 'absent' && job.request)) renderRequest(ui.request, job);
  document.title = `pco: ${job.name}`;
  ui.title.textContent = job.name;
  ui.status.replaceChildren(badge(job.status));
  let bestFun = job.best ? job.best.fun : null;
  if (st.bestFun !== null && (bestFun === null || st.bestFun < bestFun)) bestFun = st.bestFun;
  const p = progressOf(job);
  // A filter's value is F (decades, any sign): its own names, a linear trace, the terms.
  const filter = isFilter(job);
  const value = filter ? 'F' : 'δ';
  const scale = traceScale(job);
  if (scale !== st.scale) {
    st.scale = scale;
    ui.traceNote.textContent = filter
      ? 'Dots: the value F of each evaluation (linear: F is in decades already, negative once the stop bands are suppressed), coloured by the phase of the search that asked (shades: its searches); line: the best so far.'
      : 'Dots: the value L̂ of each evaluation (log scale), coloured by the phase of the search that asked (shades: its searches); line: the best so far.';
    ui.trace.schedule();
  }
  const terms = (job.best && job.best.terms) || (job.result && job.result.terms);
  ui.termsCard.hidden = !filter;
  if (filter) {
    if (terms) drawTerms(ui.terms, termRows(job, terms));
    else ui.terms.replaceChildren(el('p', { class: 'muted', text: 'No finite value yet.' }));
  }
  const facts = [
    ['id', el('span', { class: 'mono', text: job.id })],
    ['method', methodOf(job)],
    ['phase', phaseOf(job)],
    ['progress', p ? p.text : '—'],
    ['evaluations', el('span', { id: 'job-nfev', text: job.nfev })],
    [`best ${value}`, el('span', { id: 'job-best', dataset: { best: bestFun === null ? '' : String(bestFun) }, title: bestFun === null ? '' : String(bestFun), text: fmt(bestFun, 6) })],
    [`final ${value}`, job.result ? fmt(job.result.fun, 6) : '—'],
    ['baseline L(X0)', fmt(job.baseline)],
    ['created', fmtTime(job.created_at)],
    ['updated', fmtTime(job.updated_at)],
  ];
  ui.facts.replaceChildren(...facts.map(([k, v]) => el('div', null, el('dt', { text: k }), el('dd', null, v))));
  ui.cancel.disabled = TERMINAL.has(job.status);
  ui.resume.disabled = !(job.status === 'failed' || job.status === 'cancelled');
  const msgs = [];
  if (job.error) msgs.push(el('div', { class: 'error', id: 'job-error' }, el('span', { class: 'code', text: 'failed:' }), job.error));
  if (job.result && job.result.message) msgs.push(el('p', { class: 'notice', text: `Result: ${job.result.message} (status ${job.result.status}, ${job.result.nit} iterations)` }));
  ui.message.replaceChildren(...msgs);
  if (bestFun !== prevBest && ui.bestChanged) ui.bestChanged();
}

async function act(view, ui, st, path, button) {
  button.disabled = true;
  try {
    const job = await getJson(path, { method: 'POST', signal: view.signal });
    if (!view.dead) updateHeader(ui, st, job);
  } catch (e) {
    notify(e);
    if (!view.dead && st.job) updateHeader(ui, st, st.job);
  }
}

// The live part: GET /events read through fetch (EventSource cannot send the bearer),
// from the last seq held, reconnecting with backoff.
function follow(view, ui, st, base) {
  st.following = true;
  let backoff = 250;
  const setState = (s) => { st.stream = s; ui.streamState.textContent = `live: ${s}`; ui.streamState.dataset.state = s; };

  const onEvent = (type, data, _id) => {
    backoff = 250;
    if (type === 'evaluation') {
      const received = Date.now();
      let row;
      try { row = JSON.parse(data); } catch (_) { return; }
      if (addRow(st, row)) {
        st.events.push({ seq: row.seq, created_at: row.created_at, received });
        if (st.events.length > 5000) st.events.splice(0, st.events.length - 5000);
        ui.trace.schedule();
        ui.liveBest();
      }
    } else if (type === 'status') {
      let job;
      try { job = JSON.parse(data); } catch (_) { return; }
      st.statusEvents += 1;
      const was = st.job && st.job.status;
      updateHeader(ui, st, job);
      if (TERMINAL.has(job.status) && was !== job.status) {
        refreshBest(view, ui, st, base);
        if (job.best) loadSpectrum(view, ui, st, base);
      }
    }
  };

  const connect = async () => {
    while (!view.dead) {
      setState('connecting');
      const headers = { Accept: 'text/event-stream' };
      if (st.lastSeq >= 0) headers['Last-Event-ID'] = String(st.lastSeq);
      try {
        const resp = await request(`${base}/events`, { headers, signal: view.signal, accept: 'text/event-stream' });
        st.transport = 'events';
        st.connectedAt = Date.now();
        setState('connected');
        await readEvents(resp, onEvent);
        // The server closed the stream: the job has ended, or the server restarts.
        if (st.job && TERMINAL.has(st.job.status)) { setState('finished'); break; }
      } catch (e) {
        if (isAbort(e) || view.dead) return;
        if (e instanceof ApiError && e.status === 401) { showLogin(e); return; }
        if (e instanceof ApiError && e.status >= 400 && e.status < 500) {
          // The job is gone, or the request is wrong: trying again would not help.
          setState('stopped');
          notify(e);
          break;
        }
        setState(`reconnecting (${e.message})`);
      }
      await sleep(backoff, view.signal);
      backoff = Math.min(backoff * 2, 10000);
      // After a gap, the header may be stale.
      view.get(base).then((j) => updateHeader(ui, st, j)).catch(() => {});
    }
    st.following = false;
  };
  connect();
}

function sleep(ms, signal) {
  return new Promise((resolve) => {
    const t = setTimeout(resolve, ms);
    if (signal) signal.addEventListener('abort', () => { clearTimeout(t); resolve(); }, { once: true });
  });
}

// Reads a text/event-stream body, calling onEvent(type, data, id) per dispatched event
// (the WHATWG rules: lines ended by CR, LF or CRLF; `:` comments; a blank line
// dispatches; `data` lines joined by LF).
async function readEvents(resp, onEvent) {
  const reader = resp.body.getReader();
  const decoder = new TextDecoder();
  let buf = '';
  let type = '';
  let data = [];
  let id = null;
  let sawCR = false;
  const line = (l) => {
    if (l === '') {
      if (data.length) onEvent(type || 'message', data.join('\n'), id);
      type = ''; data = [];
      return;
    }
    if (l[0] === ':') return;
    const i = l.indexOf(':');
    const field = i < 0 ? l : l.slice(0, i);
    let value = i < 0 ? '' : l.slice(i + 1);
    if (value[0] === ' ') value = value.slice(1);
    if (field === 'event') type = value;
    else if (field === 'data') data.push(value);
    else if (field === 'id') id = value;
  };
  for (;;) {
    const { value, done } = await reader.read();
    if (done) break;
    buf += decoder.decode(value, { stream: true });
    let start = 0;
    for (let i = 0; i < buf.length; i++) {
      const c = buf.charCodeAt(i);
      if (c === 10 || c === 13) {
        if (c === 10 && sawCR && i === start) { start = i + 1; sawCR = false; continue; }
        line(buf.slice(start, i));
        sawCR = c === 13;
        start = i + 1;
      } else {
        sawCR = false;
      }
    }
    buf = buf.slice(start);
  }
}

// The live best: the lower of the server's best and the rows held (both are minima over
// the same job's rows), shown at once; the stripes follow at most every 3 s.
function bestTracker(view, ui, st, base) {
  let timer = null;
  let last = 0;
  view.onDispose(() => clearTimeout(timer));
  ui.bestChanged = () => {
    if (timer) return;
    const wait = Math.max(0, 3000 - (Date.now() - last));
    timer = setTimeout(() => { timer = null; refreshBest(view, ui, st, base); }, wait);
  };
  ui.liveBest = () => {
    const b = st.bestFun;
    const shown = $('#job-best');
    const cur = shown && shown.dataset.best !== '' ? Number(shown.dataset.best) : null;
    if (b !== null && (cur === null || b < cur)) {
      shown.dataset.best = String(b);
      shown.title = String(b);
      shown.textContent = fmt(b, 6);
      ui.bestChanged();
    }
    const n = $('#job-nfev');
    if (n && st.job && !TERMINAL.has(st.job.status)) n.textContent = String(Math.max(st.seq.length, st.job.nfev));
  };
  ui.bestFetched = () => { last = Date.now(); };
}

// The stripes and Θ of the best point (GET /best), and its density profile.
function refreshBest(view, ui, st, base) {
  ui.bestFetched();
  view.get(`${base}/best`).then((b) => {
    drawProfile(ui.profile, b.densities);
    st.bestView = b;
    drawStripes(ui.stripes, b, ownBandRows(st.job, b));
  }).catch((e) => {
    if (isAbort(e) || view.dead) return;
    if (e instanceof ApiError && e.status === 401) { showLogin(e); return; }
    const densities = st.job && st.job.best ? st.job.best.densities : null;
    if (densities) drawProfile(ui.profile, densities);
    else ui.profile.replaceChildren(el('p', { class: 'muted', text: 'No finite value yet.' }));
    ui.stripes.replaceChildren(el('p', { class: 'muted', text: e.status === 404 && !densities ? 'No finite value yet.' : `${e.code}: ${e.message}` }));
  });
}

// The best crystal's spectrum and the homogeneous column's, side by side on one colour
// scale (the largest energy over both), the job's band outlined on both.
function drawSpectra(ui, st) {
  const { best, homogeneous } = st.spectrum;
  const bands = jobBands(st.job && st.job.request);
  const max = maxEnergy(best, homogeneous);
  drawSpectrum(ui.spectrumBox, best, bands, max);
  if (homogeneous) drawSpectrum(ui.homogeneousBox, homogeneous, bands, max);
}

async function loadSpectrum(view, ui, st, base) {
  ui.spectrumButton.disabled = true;
  ui.spectrumNote.textContent = 'Asking a worker for the spectra of the best point and the homogeneous column (a few seconds the first time)…';
  try {
    const [s, h] = await Promise.all([
      view.get(`${base}/spectrum`),
      view.get(`${base}/spectrum?point=homogeneous`).catch((e) => {
        if (isAbort(e) || (e instanceof ApiError && e.status === 401)) throw e;
        return e;
      }),
    ]);
    if (view.dead) return;
    const homogeneous = h instanceof Error ? null : h;
    st.spectrum = { best: s, homogeneous };
    drawSpectra(ui, st);
    if (!homogeneous) ui.homogeneousBox.replaceChildren(errorBox(h));
    const fun = st.job && st.job.best ? st.job.best.fun : null;
    const filter = isFilter(st.job);
    if (filter) {
      // No one suppression for a filter: each band's Θ in dB, the pass bands' floors.
      const rows = termRows(st.job, st.job.best && st.job.best.terms);
      ui.suppression.textContent = termsText(rows) || 'Θ of the bands: — (no best point yet)';
    } else {
      const line = suppressionText(fun);
      ui.suppression.textContent = line || 'suppression in the band: — (no finite positive δ)';
    }
    const bands = jobBands(st.job && st.job.request);
    const outline = bands.length
      ? `outlined: ${bands.map((b) => b.label).join(', ')} (the cells its energy sums)`
      : 'no band outlined: this coordinator does not report the job\'s request';
    const styles = filter ? ' (stop bands solid, pass bands dashed)' : '';
    ui.spectrumNote.textContent = `E(μ, Ω) of the best point${fun !== null ? ` (${filter ? 'F' : 'δ'} = ${fmt(fun, 6)})` : ''} and of the homogeneous column (all relative densities 1.0), Ω = ω / ω_ref, one log colour scale over 6 decades below the larger maximum; ${s.mu.length} × ${s.omega.length} grid; ${outline}${styles}; dashed white: the homogeneous branch.`;
  } catch (e) {
    if (isAbort(e) || view.dead) return;
    if (e instanceof ApiError && e.status === 401) { showLogin(e); return; }
    ui.spectrumNote.replaceChildren(errorBox(e));
  } finally {
    if (!view.dead) ui.spectrumButton.disabled = false;
  }
}

// ---------------------------------------------------------------------------------
// Charts.

// ---------------------------------------------------------------------------------
// #/compare?ids=A,B,...: several jobs side by side: their best-so-far traces over one
// axis, their best crystals' density profiles and their rows of Θ (their own band beside
// the five stripes).

async function compareView(view, _id, query) {
  const ids = (query.get('ids') || '').split(',').map((s) => s.trim()).filter(Boolean);
  const uniq = [...new Set(ids)];
  const head = el('h2', { text: `Compare ${uniq.length} job${uniq.length === 1 ? '' : 's'}` });
  if (uniq.length === 0) {
    view.main.replaceChildren(head, el('p', { class: 'muted', id: 'compare-empty',
      text: 'No job picked: tick jobs in the list (#/jobs) and press "Compare selected".' }));
    return;
  }
  const traceBox = el('div', { class: 'chart trace', id: 'compare-trace' });
  const legend = el('div', { class: 'legend', id: 'compare-legend' });
  const profiles = el('div', { class: 'profiles', id: 'compare-profiles' });
  const thetaBody = el('tbody');
  const notes = el('div', { id: 'compare-errors' });
  view.main.replaceChildren(head, notes,
    el('div', { class: 'card' }, el('h3', { text: 'Best so far' }), traceBox, legend),
    el('div', { class: 'card' }, el('h3', { text: 'Best crystals: density profiles' }), profiles),
    el('div', { class: 'card' }, el('h3', { text: 'Θ of each job\'s best crystal' }),
      el('table', { id: 'compare-theta' },
        el('thead', null, el('tr', null, el('th', { text: 'job' }), el('th', { text: 'status' }),
          el('th', { class: 'num', text: 'best δ' }), el('th', { text: 'own band' }), el('th', { class: 'num', text: 'Θ own' }),
          [1, 2, 3, 4, 5].map((k) => el('th', { class: 'num', text: `Γ${k}` })))),
        thetaBody),
      el('p', { class: 'muted small', text: 'Θ = L(X_best, Γ) / L(X0, Γ) (log colour: blue below 1, red above); "own": the job\'s band (from its request; δ itself when the coordinator reports none).' })));

  // One entry per job: its view, rows (seq, value, best so far) and best point.
  const jobs = uniq.map((id) => ({ id, job: null, seq: [], best: [], lastSeq: -1, bestView: null, error: null }));
  exposed.compare = jobs;

  async function loadJob(c) {
    const base = `/v1/jobs/${encodeURIComponent(c.id)}`;
    try {
      c.job = await view.get(base);
      for (;;) {
        const q = new URLSearchParams({ limit: String(EVAL_PAGE) });
        if (c.lastSeq >= 0) q.set('after', String(c.lastSeq));
        const rows = await view.get(`${base}/evaluations?${q}`);
        for (const r of rows) {
          if (typeof r.seq !== 'number' || r.seq <= c.lastSeq) continue;
          const v = typeof r.value === 'number' ? r.value : NaN;
          c.best.push(nextBest(c.best.length ? c.best[c.best.length - 1] : NaN, v));
          c.seq.push(r.seq);
          c.lastSeq = r.seq;
        }
        if (rows.length < EVAL_PAGE) break;
      }
      try {
        c.bestView = await view.get(`${base}/best`);
      } catch (e) {
        if (!(e instanceof ApiError) || e.status !== 404) throw e;
        c.bestView = null; // no finite value yet
      }
      c.error = null;
    } catch (e) {
      if (isAbort(e)) throw e;
      if (e instanceof ApiError && e.status === 401) throw e;
      c.error = e;
    }
  }

  function draw() {
    const shown = jobs.filter((c) => c.job);
    compareTrace(traceBox, shown.map((c) => ({ id: c.id, name: c.job.name, seq: c.seq, best: c.best })));
    legend.replaceChildren(...shown.map((c, i) => {
      const sw = el('span', { class: 'swatch' });
      sw.style.background = seriesColour(i);
      const last = c.best.length ? c.best[c.best.length - 1] : NaN;
      return el('span', { dataset: { job: c.id, best: Number.isNaN(last) ? '' : String(last), points: String(c.seq.length) } },
        sw, el('a', { href: `#/jobs/${encodeURIComponent(c.id)}`, text: c.job.name }), ` (${fmt(last, 4)})`);
    }));
    notes.replaceChildren(...jobs.filter((c) => c.error).map((c) => {
      const box = errorBox(c.error);
      box.dataset.job = c.id;
      box.prepend(el('span', { class: 'mono', text: `${c.id}: ` }));
      return box;
    }));
    profiles.replaceChildren(...shown.map((c, i) => {
      const box = el('div', { class: 'profile-box', dataset: { job: c.id } });
      const densities = c.bestView ? c.bestView.densities : c.job.best ? c.job.best.densities : null;
      drawProfile(box, densities);
      const sw = el('span', { class: 'swatch' });
      sw.style.background = seriesColour(i);
      return el('div', { class: 'profile-cell' }, el('h4', null, sw, c.job.name), box);
    }));
    thetaBody.replaceChildren(...shown.map((c) => {
      const b = c.bestView;
      const own = b ? ownBandRows(c.job, b) : [];
      const first = own[0];
      return el('tr', { dataset: { job: c.id } },
        el('td', null, el('a', { href: `#/jobs/${encodeURIComponent(c.id)}`, text: c.job.name })),
        el('td', null, badge(c.job.status)),
        el('td', { class: 'num', dataset: { best: b ? String(b.fun) : '' }, text: fmt(b && b.fun, 4) }),
        el('td', { class: 'small', text: own.length ? own.map((r) => r.label).join(', ') : '—' }),
        (() => {
          const td = thetaCell(first ? first.theta : null);
          td.dataset.thetaOwn = td.dataset.theta;
          delete td.dataset.theta;
          return td;
        })(),
        [0, 1, 2, 3, 4].map((k) => thetaCell(b && b.theta ? b.theta[k] : null)));
    }));
    traceBox.dataset.ready = String(jobs.every((c) => c.job || c.error));
  }

  await Promise.all(jobs.map(loadJob));
  if (view.dead) return;
  draw();
  const onResize = () => draw();
  window.addEventListener('resize', onResize);
  view.onDispose(() => window.removeEventListener('resize', onResize));
  view.every(3000, async () => {
    const live = jobs.filter((c) => c.error || !c.job || !TERMINAL.has(c.job.status));
    if (!live.length) return;
    try {
      await Promise.all(live.map(loadJob));
      if (!view.dead) draw();
    } catch (e) { notify(e); }
  });
}

// ---------------------------------------------------------------------------------
// #/campaigns

async function campaignsView(view) {
  const tbody = el('tbody');
  const pager = el('div', { class: 'pager' });
  view.main.replaceChildren(
    el('h2', { text: 'Campaigns' }),
    el('div', { class: 'card' },
      el('table', { id: 'campaigns' },
        el('thead', null, el('tr', null, ['name', 'figure', 'status', 'jobs', 'fixed', 'created'].map((h) => el('th', { text: h })))),
        tbody),
      pager));
  const list = pagedList(view, {
    path: '/v1/campaigns',
    params: () => new URLSearchParams(),
    renderRows(rows) {
      tbody.replaceChildren(...rows.map((c) => {
        const ok = c.jobs.filter((j) => j.status === 'succeeded').length;
        const fx = c.fixed.filter((f) => f.status === 'done').length;
        return el('tr', { dataset: { id: c.id } },
          el('td', null, el('a', { href: `#/campaigns/${encodeURIComponent(c.id)}`, text: c.name })),
          el('td', { text: c.figure }),
          el('td', null, badge(c.status)),
          el('td', { text: `${ok} / ${c.jobs.length} succeeded` }),
          el('td', { text: c.fixed.length ? `${fx} / ${c.fixed.length} done` : '—' }),
          el('td', { text: fmtTime(c.created_at) }));
      }));
      if (rows.length === 0) tbody.append(el('tr', null, el('td', { colspan: 6, class: 'muted', text: 'No campaigns.' })));
    },
    pager,
  });
  await list.load();
  view.every(5000, () => list.load().catch(notify));
}

// #/campaigns/ID: the jobs as Table 1 (paper δ beside ours) and the Θ matrices.
async function campaignView(view, id) {
  const base = `/v1/campaigns/${encodeURIComponent(id)}`;
  const bests = new Map(); // job_id -> {nfev, best | error}
  let c = await view.get(base);
  const head = el('div');
  const table = el('div', { class: 'card' });
  const thetas = el('div');
  const fixed = el('div');
  view.main.replaceChildren(head, table, thetas, fixed);

  async function fetchBests() {
    const todo = c.jobs.filter((j) => {
      const b = bests.get(j.job_id);
      return !b || b.nfev !== j.nfev || b.status !== j.status;
    });
    let next = 0;
    const worker = async () => {
      while (next < todo.length && !view.dead) {
        const j = todo[next++];
        try {
          const b = await view.get(`/v1/jobs/${encodeURIComponent(j.job_id)}/best`);
          bests.set(j.job_id, { nfev: j.nfev, status: j.status, best: b });
        } catch (e) {
          if (isAbort(e)) return;
          if (e instanceof ApiError && e.status === 401) throw e;
          bests.set(j.job_id, { nfev: j.nfev, status: j.status, error: e });
        }
      }
    };
    await Promise.all([worker(), worker(), worker(), worker()]);
  }

  function draw() {
    head.replaceChildren(
      el('h2', null, el('span', { text: c.name }), badge(c.status), el('span', { class: 'badge', text: c.figure })),
      c.description ? el('p', { class: 'muted', text: c.description }) : '',
      el('p', { class: 'small muted', text: `created ${fmtTime(c.created_at)}, updated ${fmtTime(c.updated_at)}` }));
    if (c.jobs.length) {
      const hasRun = c.jobs.some((j) => j.run !== undefined && j.run !== null);
      table.replaceChildren(el('h3', { text: 'Searches (Table 1 side by side)' }),
        el('table', { id: 'table1' },
          el('thead', null, el('tr', null,
            hasRun ? el('th', { text: 'run' }) : '',
            el('th', { text: 'entry' }), el('th', { text: 'status' }),
            el('th', { class: 'num', text: 'paper δ' }), el('th', { class: 'num', text: 'our δ' }),
            el('th', { class: 'num', text: 'best δ seen' }), el('th', { class: 'num', text: 'nfev' }),
            el('th', { text: 'best densities' }))),
          el('tbody', null, c.jobs.map((j) => {
            const b = bests.get(j.job_id);
            const best = b && b.best;
            return el('tr', { dataset: { job: j.job_id } },
              hasRun ? el('td', { text: j.run === undefined || j.run === null ? '—' : j.run }) : '',
              el('td', null, el('a', { href: `#/jobs/${encodeURIComponent(j.job_id)}`, text: j.entry })),
              el('td', null, badge(j.status)),
              el('td', { class: 'num', text: fmt(j.paper_delta, 3) }),
              el('td', { class: 'num', dataset: { fun: j.fun === null || j.fun === undefined ? '' : String(j.fun) }, text: fmt(j.fun, 3) }),
              el('td', { class: 'num', text: best ? fmt(best.fun, 3) : '—' }),
              el('td', { class: 'num', text: j.nfev }),
              el('td', { class: 'mono small', text: best && best.densities ? best.densities.map((d) => d.toFixed(2)).join(' ') : '—' }));
          }))),
        el('p', { class: 'muted small', text: 'our δ: the result\'s fun once the job succeeded; best δ seen: the lowest value evaluated so far; paper δ: the campaign file\'s paper_delta (a pattern to compare with, not a number to hit).' }));
    } else {
      table.replaceChildren(el('p', { class: 'muted', text: 'No searches in this campaign.' }));
    }
    // One Θ matrix per group (all jobs in one when the view has no groups).
    const groups = new Map();
    for (const j of c.jobs) {
      const g = j.group || 'all searches';
      if (!groups.has(g)) groups.set(g, []);
      groups.get(g).push(j);
    }
    thetas.replaceChildren(...[...groups].map(([g, jobs]) => el('div', { class: 'card theta-matrix', dataset: { group: g } },
      el('h3', { text: `Θ matrix: ${g}` }),
      el('table', null,
        el('thead', null, el('tr', null, el('th', { text: 'crystal optimised for' }),
          [1, 2, 3, 4, 5].map((k) => el('th', { class: 'num', text: `Γ${k}` })))),
        el('tbody', null, jobs.map((j) => {
          const b = bests.get(j.job_id);
          const theta = b && b.best && b.best.theta;
          return el('tr', null, el('td', null, el('a', { href: `#/jobs/${encodeURIComponent(j.job_id)}`, text: j.entry })),
            [0, 1, 2, 3, 4].map((k) => thetaCell(theta ? theta[k] : null, b && b.error)));
        }))),
      el('p', { class: 'muted small', text: 'Row: the best crystal of that search; column k: L(X, Γk) / L(X0, Γk) (log colour: blue below 1, red above).' }))));
    if (c.fixed.length) {
      fixed.replaceChildren(el('div', { class: 'card' }, el('h3', { text: 'Fixed evaluations' }),
        el('table', null,
          el('thead', null, el('tr', null, el('th', { text: 'entry' }), el('th', { text: 'status' }), el('th', { text: 'error' }))),
          el('tbody', null, c.fixed.map((f) => el('tr', null, el('td', { text: f.entry }), el('td', null, badge(f.status)), el('td', { text: f.error || '' })))))));
    } else {
      fixed.replaceChildren();
    }
  }

  draw();
  await fetchBests();
  if (!view.dead) draw();
  view.every(5000, async () => {
    if (c.status !== 'running') return;
    try {
      c = await view.get(base);
      await fetchBests();
      if (!view.dead) draw();
    } catch (e) { notify(e); }
  });
}

// ---------------------------------------------------------------------------------
// #/workers

async function workersView(view) {
  const tbody = el('tbody');
  view.main.replaceChildren(
    el('h2', { text: 'Workers' }),
    el('div', { class: 'card' },
      el('table', { id: 'workers' },
        el('thead', null, el('tr', null,
          el('th', { text: 'url' }), el('th', { text: 'health' }), el('th', { class: 'num', text: 'slots' }),
          el('th', { class: 'num', text: 'in flight' }), el('th', { text: '' }),
          el('th', { class: 'num', text: 'evaluations served' }), el('th', { class: 'num', text: 'failures' }),
          el('th', { text: 'last seen' }))),
        tbody)));
  const load = async () => {
    const ws = await view.get('/v1/workers');
    tbody.replaceChildren(...ws.map((w) => {
      const inner = el('span');
      inner.style.width = `${Math.min(100, (100 * w.in_flight) / Math.max(1, w.slots)).toFixed(0)}%`;
      return el('tr', { dataset: { url: w.url } },
        el('td', { class: 'mono', text: w.url }),
        el('td', null, badge(w.healthy ? 'healthy' : 'unhealthy')),
        el('td', { class: 'num', text: w.slots }),
        el('td', { class: 'num', text: w.in_flight }),
        el('td', null, el('div', { class: 'bar' }, inner)),
        el('td', { class: 'num', text: w.evaluations }),
        el('td', { class: 'num', text: w.failures }),
        el('td', { text: fmtTime(w.last_seen) }));
    }));
    if (ws.length === 0) tbody.append(el('tr', null, el('td', { colspan: 8, class: 'muted', text: 'No workers in the pool.' })));
  };
  await load();
  view.every(2000, () => load().catch(notify));
}

// ---------------------------------------------------------------------------------
// Start.

window.addEventListener('error', (ev) => notify(new ApiError(0, 'page', ev.message || 'script error')));
window.addEventListener('unhandledrejection', (ev) => notify(ev.reason instanceof Error ? ev.reason : new ApiError(0, 'page', String(ev.reason))));
window.addEventListener('hashchange', render);
document.addEventListener('DOMContentLoaded', () => {
  $('#forget-token').addEventListener('click', () => {
    try { sessionStorage.removeItem(TOKEN_KEY); } catch (_) { /* ignore */ }
    render();
  });
  render();
});
