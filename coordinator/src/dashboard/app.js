// pco dashboard: plain JavaScript, no framework, no build step, no external request.
//
// Every datum comes from the coordinator's /v1 API, called with the bearer token kept in
// sessionStorage (asked for once, when a call answers 401). Views are hash routes:
// #/jobs, #/jobs/ID, #/campaigns, #/campaigns/ID, #/workers. Charts are drawn here, on
// canvas (the objective trace, the spectrum) and SVG (the density profile).
//
// The job view loads the history with the paged JSON, then follows the job's event stream
// (GET /v1/jobs/{id}/events) through fetch() and a stream reader, parsing the server-sent
// events itself: EventSource cannot send an Authorization header.
'use strict';

(function () {
  const TOKEN_KEY = 'pco.token';
  const SVG_NS = 'http://www.w3.org/2000/svg';
  const STATUSES = ['queued', 'running', 'succeeded', 'failed', 'cancelled'];
  const TERMINAL = new Set(['succeeded', 'failed', 'cancelled']);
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
  // Small DOM helpers.

  function el(tag, attrs, ...children) {
    const e = document.createElement(tag);
    setAttrs(e, attrs);
    append(e, children);
    return e;
  }

  function svg(tag, attrs, ...children) {
    const e = document.createElementNS(SVG_NS, tag);
    setAttrs(e, attrs);
    append(e, children);
    return e;
  }

  function setAttrs(e, attrs) {
    if (!attrs) return;
    for (const [k, v] of Object.entries(attrs)) {
      if (v === undefined || v === null || v === false) continue;
      if (k === 'text') e.textContent = v;
      else if (k === 'class') e.setAttribute('class', v);
      else if (k.startsWith('on') && typeof v === 'function') e.addEventListener(k.slice(2), v);
      else if (k === 'dataset') Object.assign(e.dataset, v);
      else e.setAttribute(k, v === true ? '' : String(v));
    }
  }

  function append(e, children) {
    for (const c of children.flat()) {
      if (c === undefined || c === null || c === false) continue;
      e.append(c instanceof Node ? c : document.createTextNode(String(c)));
    }
  }

  const $ = (sel, root) => (root || document).querySelector(sel);

  // ---------------------------------------------------------------------------------
  // Formatting.

  function fmt(v, digits) {
    if (v === null || v === undefined || Number.isNaN(v)) return '—';
    if (typeof v !== 'number') return String(v);
    if (!Number.isFinite(v)) return v > 0 ? '∞' : '−∞';
    const a = Math.abs(v);
    if (a !== 0 && (a < 1e-3 || a >= 1e5)) return v.toExponential((digits || 4) - 1);
    return Number(v.toPrecision(digits || 4)).toString();
  }

  function fmtTime(iso) {
    if (!iso) return '—';
    const d = new Date(iso);
    if (Number.isNaN(d.getTime())) return iso;
    const p = (n) => String(n).padStart(2, '0');
    return `${d.getFullYear()}-${p(d.getMonth() + 1)}-${p(d.getDate())} ` +
      `${p(d.getHours())}:${p(d.getMinutes())}:${p(d.getSeconds())}`;
  }

  function badge(status) {
    return el('span', { class: `badge ${status}`, text: status, dataset: { status } });
  }

  // The search method: the view's own `method` when the coordinator sends one, else
  // what its progress and result show (a screen means "global"; an L-BFGS-B phase, or a
  // result with `jac`, "lbfgsb").
  function methodOf(job) {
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

  function phaseOf(job) {
    if (job.progress) return job.progress.phase;
    return TERMINAL.has(job.status) ? '—' : job.status === 'queued' ? '—' : '…';
  }

  function progressOf(job) {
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
      campaigns: id === undefined ? campaignsView : campaignView,
      workers: workersView,
    };
    const f = routes[section];
    document.title = `pco: ${section}${id ? ` ${id}` : ''}`;
    if (!f || parts.length > 2 || (section === 'workers' && id !== undefined)) {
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
    const form = el('form', { class: 'login card', id: 'login' },
      el('h2', { text: 'Token required' }),
      errorBox(err),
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

  async function jobsView(view, _id, query) {
    const status = el('select', { id: 'status-filter', name: 'status' },
      el('option', { value: '', text: 'any status' }),
      STATUSES.map((s) => el('option', { value: s, text: s })));
    status.value = query.get('status') || '';
    const name = el('input', { id: 'name-filter', name: 'name', type: 'search', placeholder: 'name contains…', value: query.get('name') || '' });
    const tbody = el('tbody');
    const pager = el('div', { class: 'pager' });
    const count = el('span', { class: 'muted small' });
    view.main.replaceChildren(
      el('h2', { text: 'Jobs' }),
      el('div', { class: 'toolbar' }, status, name, el('span', { class: 'spacer' }), count),
      el('div', { class: 'card' },
        el('table', { id: 'jobs' },
          el('thead', null, el('tr', null,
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
        tbody.replaceChildren(...rows.map((j) => el('tr', { dataset: { id: j.id } },
          el('td', null, el('a', { href: `#/jobs/${encodeURIComponent(j.id)}`, text: j.name })),
          el('td', null, badge(j.status)),
          el('td', { text: methodOf(j) }),
          el('td', { text: phaseOf(j) }),
          el('td', null, progressCell(j)),
          el('td', { class: 'num', text: j.nfev }),
          el('td', { class: 'num', dataset: { best: j.best ? String(j.best.fun) : '' }, text: fmt(j.best && j.best.fun) }),
          el('td', { text: fmtTime(j.created_at) }))));
        if (rows.length === 0) {
          tbody.append(el('tr', null, el('td', { colspan: 8, class: 'muted', text: 'No jobs match.' })));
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
    const b = Number.isNaN(prev) ? v : Number.isNaN(v) ? prev : Math.min(prev, v);
    st.seq.push(r.seq);
    st.val.push(v);
    st.best.push(b);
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
    ui.trace = traceChart(ui.traceBox, st);
    ui.profile = el('div', { id: 'profile' });
    ui.stripes = el('div', { id: 'stripes' });
    ui.spectrumBox = el('div', { class: 'chart spectrum', id: 'spectrum' });
    ui.spectrumNote = el('p', { class: 'muted small', id: 'spectrum-note' });
    ui.spectrumButton = el('button', { type: 'button', id: 'spectrum-load', text: 'Draw the best point\'s spectrum' });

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
      el('div', { class: 'card' },
        el('h3', { text: 'Objective of every evaluation' }),
        ui.traceBox,
        el('div', { class: 'legend' },
          el('span', null, el('span', { class: 'swatch dots' }), 'value L̂ of each evaluation (log scale)'),
          el('span', null, el('span', { class: 'swatch best' }), 'best so far'))),
      el('div', { class: 'grid2' },
        el('div', { class: 'card' }, el('h3', { text: 'Best crystal: density profile' }), ui.profile),
        el('div', { class: 'card' }, el('h3', { text: 'Best crystal: the five stripes' }), ui.stripes)),
      el('div', { class: 'card', id: 'spectrum-card' },
        el('h3', { text: 'Spectrum of the best point (forward)' }),
        ui.spectrumBox, ui.spectrumNote, ui.spectrumButton));
    const onResize = () => { ui.trace.draw(); if (st.spectrum) drawSpectrum(ui.spectrumBox, st.spectrum); };
    window.addEventListener('resize', onResize);
    view.onDispose(() => window.removeEventListener('resize', onResize));
    return ui;
  }

  function updateHeader(ui, st, job) {
    const prevBest = st.job && st.job.best ? st.job.best.fun : null;
    st.job = job;
    document.title = `pco: ${job.name}`;
    ui.title.textContent = job.name;
    ui.status.replaceChildren(badge(job.status));
    let bestFun = job.best ? job.best.fun : null;
    if (st.bestFun !== null && (bestFun === null || st.bestFun < bestFun)) bestFun = st.bestFun;
    const p = progressOf(job);
    const facts = [
      ['id', el('span', { class: 'mono', text: job.id })],
      ['method', methodOf(job)],
      ['phase', phaseOf(job)],
      ['progress', p ? p.text : '—'],
      ['evaluations', el('span', { id: 'job-nfev', text: job.nfev })],
      ['best δ', el('span', { id: 'job-best', dataset: { best: bestFun === null ? '' : String(bestFun) }, title: bestFun === null ? '' : String(bestFun), text: fmt(bestFun, 6) })],
      ['final δ', job.result ? fmt(job.result.fun, 6) : '—'],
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
      drawStripes(ui.stripes, b);
    }).catch((e) => {
      if (isAbort(e) || view.dead) return;
      if (e instanceof ApiError && e.status === 401) { showLogin(e); return; }
      const densities = st.job && st.job.best ? st.job.best.densities : null;
      if (densities) drawProfile(ui.profile, densities);
      else ui.profile.replaceChildren(el('p', { class: 'muted', text: 'No finite value yet.' }));
      ui.stripes.replaceChildren(el('p', { class: 'muted', text: e.status === 404 && !densities ? 'No finite value yet.' : `${e.code}: ${e.message}` }));
    });
  }

  async function loadSpectrum(view, ui, st, base) {
    ui.spectrumButton.disabled = true;
    ui.spectrumNote.textContent = 'Asking a worker for the spectrum of the best point (a few seconds the first time)…';
    try {
      const s = await view.get(`${base}/spectrum`);
      if (view.dead) return;
      st.spectrum = s;
      drawSpectrum(ui.spectrumBox, s);
      const fun = st.job && st.job.best ? st.job.best.fun : null;
      ui.spectrumNote.textContent = `E(μ, Ω) of the best point${fun !== null ? ` (δ = ${fmt(fun, 6)})` : ''}, log colour scale over 6 decades; ${s.mu.length} × ${s.omega.length} grid.`;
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

  function canvasFor(box) {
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

  function niceStep(span, n) {
    const raw = span / Math.max(1, n);
    const p = Math.pow(10, Math.floor(Math.log10(raw)));
    const m = raw / p;
    return (m < 1.5 ? 1 : m < 3.5 ? 2 : m < 7.5 ? 5 : 10) * p;
  }

  // x = seq, y = value on a log scale; dots for every value (one path), a line for the best
  // so far. Redraws at most once a frame.
  function traceChart(box, st) {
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
        let lo = Infinity, hi = -Infinity;
        for (let i = 0; i < n; i++) {
          const v = st.val[i];
          if (v > 0 && v < Infinity) { if (v < lo) lo = v; if (v > hi) hi = v; }
        }
        if (!(lo < Infinity)) { lo = 0.1; hi = 10; }
        // A twentieth of the log range as margin above and below.
        let y0 = Math.log10(lo), y1 = Math.log10(hi);
        if (y1 - y0 < 0.2) { const m = (y0 + y1) / 2; y0 = m - 0.1; y1 = m + 0.1; }
        const pad = (y1 - y0) / 20;
        y0 -= pad; y1 += pad;
        const x0 = 0, x1 = Math.max(st.seq[n - 1], 1);
        const X = (s) => L + (s - x0) / (x1 - x0) * pw;
        const Y = (v) => T + (1 - (Math.log10(v) - y0) / (y1 - y0)) * ph;
        // Grid and axes: decades, and 2 and 5 (or every digit) within a short range.
        g.textAlign = 'right';
        g.textBaseline = 'middle';
        g.beginPath();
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
        if (labels < 2) for (const v of [lo, hi]) g.fillText(fmt(v, 3), L - 6, Y(v));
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
        // Dots: one path, whatever the count.
        const r = n > 5000 ? 1 : n > 500 ? 1.5 : 2.5;
        g.fillStyle = 'rgba(74, 103, 171, 0.55)';
        g.beginPath();
        for (let i = 0; i < n; i++) {
          const v = st.val[i];
          if (!(v > 0 && v < Infinity)) continue;
          g.rect(X(st.seq[i]) - r, Y(v) - r, 2 * r, 2 * r);
        }
        g.fill();
        // Best so far: a step line.
        g.strokeStyle = '#d9480f';
        g.lineWidth = 2;
        g.beginPath();
        let started = false;
        let lastY = 0;
        for (let i = 0; i < n; i++) {
          const b = st.best[i];
          if (!(b > 0 && b < Infinity)) continue;
          const x = X(st.seq[i]), y = Y(b);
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
        g.fillText('L̂ = L / L(X0)', 0, 0);
        g.restore();
      },
    };
    return chart;
  }

  // The crystal's relative densities, one bar per layer, with the homogeneous 1.
  function drawProfile(box, densities) {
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

  // L(X_best, Γk) and Θ_k = L(X_best, Γk) / L(X0, Γk): the job's row of Θ.
  function drawStripes(box, b) {
    const stripes = b.stripes || [];
    const theta = b.theta || [];
    const rows = [0, 1, 2, 3, 4].map((k) => el('tr', null,
      el('td', { text: `Γ${k + 1}` }),
      el('td', { class: 'small muted', text: `μ/π ∈ [${(0.2 * k).toFixed(1)}, ${(0.2 * (k + 1)).toFixed(1)})` }),
      el('td', { class: 'num', text: fmt(stripes[k]) }),
      el('td', { class: 'num', dataset: { theta: theta[k] === null || theta[k] === undefined ? '' : String(theta[k]) }, text: fmt(theta[k]) }),
      el('td', null, thetaBar(theta[k]))));
    box.replaceChildren(el('table', { id: 'stripes-table' },
      el('thead', null, el('tr', null, el('th', { text: 'stripe' }), el('th', { text: 'band' }),
        el('th', { class: 'num', text: 'L(X, Γk)' }), el('th', { class: 'num', text: 'Θk' }), el('th', { text: 'log Θ' }))),
      el('tbody', null, rows)),
    el('p', { class: 'muted small', text: 'Θk = L(X_best, Γk) / L(X0, Γk), Ω ∈ [0, 2); below 1 the crystal suppresses that stripe.' }));
  }

  function thetaBar(t) {
    if (!(t > 0)) return '';
    // log10 Θ from -3 to +1 onto the bar.
    const f = Math.min(1, Math.max(0, (Math.log10(t) + 3) / 4));
    const inner = el('span');
    inner.style.width = `${(f * 100).toFixed(1)}%`;
    if (t >= 1) inner.style.background = '#c23b32';
    return el('div', { class: 'bar' }, inner);
  }

  // A perceptual colour map (viridis-like anchors), t in [0, 1].
  const CMAP = [[68, 1, 84], [72, 40, 120], [62, 74, 137], [49, 104, 142], [38, 130, 142],
    [31, 158, 137], [53, 183, 121], [109, 205, 89], [180, 222, 44], [253, 231, 37]];

  function colour(t) {
    const x = Math.min(1, Math.max(0, t)) * (CMAP.length - 1);
    const i = Math.min(CMAP.length - 2, Math.floor(x));
    const f = x - i;
    const a = CMAP[i], b = CMAP[i + 1];
    return [a[0] + (b[0] - a[0]) * f, a[1] + (b[1] - a[1]) * f, a[2] + (b[2] - a[2]) * f];
  }

  // The spectrum as a heat map: mu/pi on x, Omega on y, log colour over 6 decades below
  // the grid's maximum.
  function drawSpectrum(box, s) {
    const P = s.mu.length, Q = s.omega.length;
    if (!P || !Q || s.energy.length !== P * Q) {
      box.replaceChildren(el('p', { class: 'error', text: `spectrum: ${P} × ${Q} grid with ${s.energy.length} values` }));
      return;
    }
    const { g, w, h } = canvasFor(box);
    let max = 0;
    for (const e of s.energy) if (e > max) max = e;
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
    // The grid's mu is already in units of pi (SpectrumGrid: mu_p / pi = 2 p / n_z).
    const mu0 = s.mu[0], mu1 = s.mu[P - 1];
    const om0 = s.omega[0], om1 = s.omega[Q - 1];
    // Cells centred on the grid values; the axes show mu/pi in [0, 1].
    const dmu = P > 1 ? (mu1 - mu0) / (P - 1) : 1, dom = Q > 1 ? (om1 - om0) / (Q - 1) : 1;
    const xa = 0, xb = 1;
    const ya = Math.min(0, om0 - dom / 2), yb = om1 + dom / 2;
    const X = (m) => L + (m - xa) / (xb - xa) * pw;
    const Y = (o) => T + (1 - (o - ya) / (yb - ya)) * ph;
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
    g.restore();
    g.strokeStyle = '#8d95a5';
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
    g.textAlign = 'center'; g.fillText('Ω = ω / ω0', 0, 0);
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

  function thetaCell(t, err) {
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
})();
