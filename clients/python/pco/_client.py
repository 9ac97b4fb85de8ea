"""The HTTP client of the coordinator's REST API (API.md, "Coordinator")."""

from __future__ import annotations

import io
import json
import os
import re
import sys
import tarfile
import time
from pathlib import Path
from typing import Any, Dict, Iterable, Iterator, List, NamedTuple, Optional, Union
from urllib.parse import quote

import requests

from . import __version__
from ._errors import ApiError, UnsafeArchive, WaitTimeout, from_response

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python < 3.11 only
    import tomli as tomllib

__all__ = ["Client", "Event", "Spectrum", "evaluate", "stripes", "load_job", "extract_tar",
           "parse_sse", "TERMINAL", "STRIPE_COLUMNS"]

Job = Dict[str, Any]
JobRef = Union[str, Dict[str, Any]]
PathLike = Union[str, "os.PathLike[str]"]

#: Job statuses after which nothing changes unless the job is resumed.
TERMINAL = frozenset({"succeeded", "failed", "cancelled"})

#: Most rows one ``GET /v1/jobs/{id}/evaluations`` page may ask for (the server's cap).
MAX_EVALUATIONS_PAGE = 10_000

#: Most jobs or campaigns one ``GET /v1/jobs`` or ``GET /v1/campaigns`` page may ask for.
MAX_LIST_PAGE = 1_000

#: The CSV's (and :meth:`Client.evaluations` rows') names of the band energies of SPEC's
#: five stripes Gamma_1..Gamma_5 (SPEC section 6).
STRIPE_COLUMNS = tuple(f"L_Gamma_{k}" for k in range(1, 6))


def stripes() -> List[Dict[str, List[float]]]:
    """SPEC's five stripes as bands: ``Gamma_k``: ``omega`` in ``[0, 2)``, ``mu_over_pi``
    in ``[0.2 (k - 1), 0.2 k)``, ``k = 1..5`` (SPEC section 6)."""
    return [{"omega": [0.0, 2.0], "mu_over_pi": [round(0.2 * k, 1), round(0.2 * (k + 1), 1)]}
            for k in range(5)]


class Spectrum(NamedTuple):
    """A spectrum grid (SPEC section 5) as numpy arrays: ``mu`` (wavenumbers in units of
    pi, ``mu_p / pi = 2 p / n_z``, shape ``(P,)``), ``omega`` (normalised frequencies
    ``Omega_q = w / w_ref = 8 q / n_t``, shape ``(Q,)``) and ``energy`` (``S(mu[p],
    omega[q])`` at ``energy[p, q]``, shape ``(P, Q)``; the wire's row-major list
    reshaped). Unpacks as ``mu, omega, energy = ...``; for ``matplotlib``'s
    ``pcolormesh(mu, omega, energy.T)``."""

    mu: Any
    omega: Any
    energy: Any


def _numpy() -> Any:
    try:
        import numpy
    except ImportError as e:  # pragma: no cover - numpy is a dependency
        raise ImportError("pco needs numpy for spectra and evaluations: pip install numpy") from e
    return numpy


def _spectrum_of(grid: Dict[str, Any]) -> Spectrum:
    """The wire's ``SpectrumGrid`` (``mu``, ``omega``, ``energy`` row-major) as a
    :class:`Spectrum`; a grid whose ``energy`` is not ``len(mu) * len(omega)`` values
    raises ``ValueError``."""
    np = _numpy()
    mu = np.asarray(grid["mu"], dtype=float)
    omega = np.asarray(grid["omega"], dtype=float)
    energy = np.asarray(grid["energy"], dtype=float)
    if energy.size != mu.size * omega.size:
        raise ValueError(f"spectrum: {mu.size} x {omega.size} grid with {energy.size} values")
    return Spectrum(mu, omega, energy.reshape(mu.size, omega.size))


def _float_or_none(text: str) -> Optional[float]:
    """A CSV cell written shortest-round-trip (``NaN``/``inf`` for non-finite, empty for
    missing) as a float, ``None`` when empty."""
    return None if text == "" else float(text)


def evaluate(worker_url: str, densities: Iterable[float], experiment: Optional[Dict[str, Any]] = None,
             bands: Optional[List[Dict[str, Any]]] = None, token: Optional[str] = None,
             gradient: bool = False, *, spectrum: bool = False, timeout: float = 600.0,
             http: Optional[requests.Session] = None) -> Dict[str, Any]:
    """One evaluation on a worker, directly: ``POST {worker_url}/v1/evaluate`` (API.md,
    "Worker"), no coordinator involved, nothing stored.

    Args:
        worker_url: the worker's base URL, e.g. ``"http://127.0.0.1:7171"``.
        densities: relative crystal densities, one per crystal layer (``column.crystal``
            of them), each inside the experiment's ``density_range``.
        experiment: the experiment (API.md ``Experiment``; omitted fields take SPEC's
            defaults); ``None`` is the default experiment.
        bands: the bands to integrate (``{"omega": [a, b], "mu_over_pi": [c, d]}``);
            ``None`` asks for SPEC's five stripes Gamma_1..5 (:func:`stripes`), so that
            ``band_energy[k - 1]`` is ``L(X, Gamma_k)``.
        token: the worker's token (its ``PCO_WORKER_TOKEN``, or the bearer derived for
            its URL), sent as ``Authorization: Bearer``; ``None`` sends none.
        gradient: also ask for ``band_gradient`` (``dL_b / dd_i``, the exact adjoint) and
            ``smooth``.
        spectrum: also ask for the forward spectrum grid.
        timeout: seconds allowed for the answer.

    Returns:
        The worker's answer as a dict (``band_energy``, ``group_velocity``, ``time_step``,
        ``steps``, ``w_ref``, ``fingerprint``, ...), with ``band_energy`` a numpy array of
        shape ``(len(bands),)``, ``band_gradient`` (when asked) one of shape
        ``(len(bands), len(densities))``, ``densities`` the array sent, and ``spectrum`` a
        :class:`Spectrum` when asked (else ``None``).

    Raises:
        pco.ApiError: the worker refused (``BadRequest`` naming the field,
            ``Unauthorized`` without the right token, ``PayloadTooLarge`` over its caps).
    """
    np = _numpy()
    if not re.match(r"^https?://", worker_url):
        raise ValueError(f"worker_url: expected http://HOST:PORT or https://..., got {worker_url!r}")
    d = np.asarray(list(densities), dtype=float)
    if d.ndim != 1:
        raise ValueError(f"densities: one value per crystal layer, got shape {d.shape}")
    body: Dict[str, Any] = {"densities": d.tolist(),
                            "bands": stripes() if bands is None else list(bands)}
    if experiment is not None:
        body["experiment"] = experiment
    if spectrum:
        body["spectrum"] = True
    if gradient:
        body["gradient"] = True
    headers = {"User-Agent": f"pco-client/{__version__}"}
    if token is not None:
        headers["Authorization"] = f"Bearer {token}"
    session = http if http is not None else requests.Session()
    try:
        resp = session.post(worker_url.rstrip("/") + "/v1/evaluate", json=body,
                            headers=headers, timeout=timeout)
    finally:
        if http is None:
            session.close()
    if resp.status_code >= 400:
        try:
            parsed = resp.json()
        except ValueError:
            parsed = None
        raise from_response(resp.status_code, resp.text, parsed)
    answer: Dict[str, Any] = resp.json()
    answer["densities"] = d
    answer["band_energy"] = np.asarray(
        [np.nan if v is None else v for v in answer.get("band_energy", [])], dtype=float)
    if answer.get("band_gradient") is not None:
        g = np.asarray(answer["band_gradient"], dtype=float)
        answer["band_gradient"] = g.reshape(len(answer["band_energy"]), d.size)
    grid = answer.get("spectrum")
    answer["spectrum"] = _spectrum_of(grid) if grid else None
    return answer


def _job_id(job: JobRef) -> str:
    """The id of a job given as its id or as a job dict (as returned by every method)."""
    if isinstance(job, dict):
        try:
            return str(job["id"])
        except KeyError:
            raise ValueError("a job dict without an 'id' (pass the job as returned by the "
                             "client, or its id)") from None
    return str(job)


def load_job(path: PathLike) -> Dict[str, Any]:
    """Reads a job file, the body of ``POST /v1/jobs`` as JSON (``.json``) or TOML
    (``.toml``, like ``examples/quick.toml``), into a dict.

    Raises ``ValueError`` for another extension, and for a campaign file (one with
    ``[[job]]`` or ``[[fixed]]`` entries: submit those with
    :meth:`Client.submit_campaign`).
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".json":
        with p.open("rb") as f:
            body = json.load(f)
    elif suffix == ".toml":
        with p.open("rb") as f:
            body = tomllib.load(f)
    else:
        raise ValueError(f"{p}: a job file is .json or .toml, not {suffix or 'without extension'!r}")
    if not isinstance(body, dict):
        raise ValueError(f"{p}: a job is a JSON object, not {type(body).__name__}")
    if "job" in body or "fixed" in body:
        raise ValueError(f"{p} is a campaign file ([[job]] / [[fixed]] entries): "
                         "submit it with Client.submit_campaign")
    return body


class Client:
    """A client of one coordinator.

    Args:
        url: the coordinator's base URL, e.g. ``"http://127.0.0.1:7070"``.
        token: the API's bearer token (the coordinator's ``PCO_TOKEN``), sent as
            ``Authorization: Bearer <token>`` on every request; ``None`` sends none (the
            environment is not read: pass ``os.environ["PCO_TOKEN"]`` to use it).
        timeout: seconds allowed for one ordinary request (connect and each read);
            reports get :attr:`report_timeout`.
        http: the ``requests`` client object to use (proxies, TLS settings, retries); a
            new one by default.

    Every method that takes a job takes its id or the job dict itself. An error answer
    raises :class:`pco.ApiError` (a subclass per status, e.g. :class:`pco.NotFound`)
    with the server's ``code`` and ``message``; a failure to connect raises ``requests``'
    own ``requests.ConnectionError``.
    """

    #: Seconds allowed for a report: the first report of a job may ask a worker for the
    #: best point's spectrum (the coordinator waits up to five minutes for it).
    report_timeout: float = 360.0

    def __init__(self, url: str, token: Optional[str] = None, *, timeout: float = 60.0,
                 http: Optional[requests.Session] = None) -> None:
        if not re.match(r"^https?://", url):
            raise ValueError(f"url: expected http://HOST:PORT or https://..., got {url!r}")
        self.url = url.rstrip("/")
        self.token = token
        self.timeout = timeout
        self._session = http if http is not None else requests.Session()
        self._session.headers.setdefault("User-Agent", f"pco-client/{__version__}")
        if token is not None:
            self._session.headers["Authorization"] = f"Bearer {token}"

    def __repr__(self) -> str:
        return f"pco.Client({self.url!r}{', token=...' if self.token else ''})"

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def close(self) -> None:
        """Closes the HTTP session's connections."""
        self._session.close()

    # -- HTTP ------------------------------------------------------------------------

    def _request(self, method: str, path: str, *, timeout: Optional[float] = None,
                 **kwargs: Any) -> requests.Response:
        """One request; a non-2xx answer raises its :class:`ApiError`."""
        resp = self._session.request(method, self.url + path,
                                     timeout=timeout if timeout is not None else self.timeout,
                                     **kwargs)
        if resp.status_code >= 400:
            text = resp.text
            try:
                parsed = resp.json()
            except ValueError:
                parsed = None
            raise from_response(resp.status_code, text, parsed)
        return resp

    def _json(self, method: str, path: str, **kwargs: Any) -> Any:
        return self._request(method, path, **kwargs).json()

    @staticmethod
    def _path(job: JobRef, tail: str = "") -> str:
        return f"/v1/jobs/{quote(_job_id(job), safe='')}{tail}"

    # -- jobs ------------------------------------------------------------------------

    def submit(self, job: Union[Dict[str, Any], PathLike]) -> Job:
        """Creates a job and starts its search: ``POST /v1/jobs``.

        Args:
            job: the request as a dict (``{"name", "experiment", "band", "optimizer"}``,
                API.md), or the path of a ``.json`` or ``.toml`` job file (see
                :func:`load_job`).

        Returns:
            The new job (status ``queued`` or ``running``); its ``"id"`` is what the other
            methods take (as does the dict itself).

        Raises:
            pco.BadRequest: invalid request; ``.message`` names the field.
        """
        body = job if isinstance(job, dict) else load_job(job)
        return self._json("POST", "/v1/jobs", json=body)

    def _pages(self, path: str, status: Optional[str], name: Optional[str],
               page_size: Optional[int]) -> Iterator[Dict[str, Any]]:
        """The elements of a filtered, paged list (``GET /v1/jobs``, ``GET
        /v1/campaigns``), following the ``x-next-cursor`` header to the last page, which
        has none."""
        params: Dict[str, Any] = {}
        if status is not None:
            params["status"] = status
        if name is not None:
            params["name"] = name
        if page_size is not None:
            if not 1 <= page_size <= MAX_LIST_PAGE:
                raise ValueError(f"page_size: 1 to {MAX_LIST_PAGE}, got {page_size}")
            params["limit"] = page_size
        seen = set()
        while True:
            resp = self._request("GET", path, params=params)
            page = resp.json()
            yield from page
            cursor = resp.headers.get("x-next-cursor")
            if not cursor or not page:
                return
            if cursor in seen:  # a server bug would otherwise loop for ever
                raise RuntimeError(f"GET {path}: the server repeated the cursor {cursor!r}")
            seen.add(cursor)
            params["cursor"] = cursor

    @staticmethod
    def _collect(items: Iterator[Dict[str, Any]], limit: Optional[int]) -> List[Dict[str, Any]]:
        out: List[Dict[str, Any]] = []
        if limit is not None and limit <= 0:
            return out
        for item in items:
            out.append(item)
            if limit is not None and len(out) >= limit:
                break
        return out

    @staticmethod
    def _page_size(limit: Optional[int], page_size: Optional[int]) -> Optional[int]:
        if page_size is None and limit is not None and limit > 0:
            return min(limit, MAX_LIST_PAGE)
        return page_size

    def iter_jobs(self, status: Optional[str] = None, name: Optional[str] = None,
                  page_size: Optional[int] = None) -> Iterator[Job]:
        """:meth:`jobs`, lazily: one request per page, as the iterator gets there."""
        return self._pages("/v1/jobs", status, name, page_size)

    def jobs(self, status: Optional[str] = None, name: Optional[str] = None,
             limit: Optional[int] = None, page_size: Optional[int] = None) -> List[Job]:
        """Jobs, newest first: ``GET /v1/jobs``, every page (the server answers at most
        ``page_size`` per request and the next page's cursor in ``x-next-cursor``).

        Args:
            status: only jobs of this status (``queued``, ``running``, ``succeeded``,
                ``failed``, ``cancelled``; another is a :class:`pco.BadRequest`).
            name: only jobs whose name contains this text (case-sensitive).
            limit: at most this many jobs (all when ``None``).
            page_size: jobs per request, 1 to 1000 (the server's default, 100, when
                ``None``, or ``limit`` when that is smaller).
        """
        return self._collect(
            self.iter_jobs(status, name, self._page_size(limit, page_size)), limit)

    def job(self, job: JobRef) -> Job:
        """One job: ``GET /v1/jobs/{id}``. Raises :class:`pco.NotFound` when unknown."""
        return self._json("GET", self._path(job))

    def cancel(self, job: JobRef) -> Job:
        """Cancels a queued or running job (``POST /v1/jobs/{id}/cancel``; the server
        waits for its search to stop) and returns it, ``cancelled``. Its evaluations stay:
        :meth:`resume` continues from them. Raises :class:`pco.Conflict` when the job has
        already finished."""
        return self._json("POST", self._path(job, "/cancel"))

    def resume(self, job: JobRef) -> Job:
        """Resumes a failed or cancelled job from its stored evaluations
        (``POST /v1/jobs/{id}/resume``) and returns it, queued or running again. Raises
        :class:`pco.Conflict` when the job is not failed or cancelled."""
        return self._json("POST", self._path(job, "/resume"))

    def wait(self, job: JobRef, progress: bool = True, timeout: Optional[float] = None,
             interval: float = 0.5, retry_for: float = 30.0) -> Job:
        """Waits for a job to finish, polling ``GET /v1/jobs/{id}``, and returns the job.

        A job that ends ``failed`` or ``cancelled`` is returned like a ``succeeded`` one,
        without raising: look at ``job["status"]`` (and ``job["error"]`` for why it
        failed).

        Args:
            progress: write a progress line (status, nfev, best value so far, phase) to
                stderr, rewritten in place on a terminal or in a notebook.
            timeout: give up after this many seconds, raising :class:`pco.WaitTimeout`
                (the job itself goes on); ``None`` waits for ever.
            interval: seconds between polls.
            retry_for: a coordinator that cannot be reached or answers 502/503/504 (a
                restart, say: its jobs resume by themselves) is asked again for up to this
                many seconds in a row before the error is raised.

        Raises:
            pco.WaitTimeout: ``timeout`` passed first.
            pco.NotFound: no such job.
        """
        job_id = _job_id(job)
        deadline = None if timeout is None else time.monotonic() + timeout
        line = _ProgressLine(sys.stderr) if progress else None
        failing_since: Optional[float] = None
        last: Job = job if isinstance(job, dict) else {"id": job_id}
        try:
            while True:
                try:
                    last = self.job(job_id)
                    failing_since = None
                except (requests.ConnectionError, requests.Timeout, ApiError) as e:
                    if isinstance(e, ApiError) and e.status not in (502, 503, 504):
                        raise
                    now = time.monotonic()
                    failing_since = failing_since or now
                    if now - failing_since > retry_for:
                        raise
                else:
                    if line is not None:
                        line.show(_progress_text(last))
                    if last.get("status") in TERMINAL:
                        return last
                if deadline is not None:
                    remaining = deadline - time.monotonic()
                    if remaining <= 0:
                        raise WaitTimeout(
                            f"job {job_id} still {last.get('status', 'unknown')} after "
                            f"{timeout} s", last)
                    time.sleep(min(interval, remaining))
                else:
                    time.sleep(interval)
        finally:
            if line is not None:
                line.end()

    # -- evaluations -----------------------------------------------------------------

    def iter_evaluations(self, job: JobRef, after: Optional[int] = None,
                         page_size: int = MAX_EVALUATIONS_PAGE) -> Iterator[Dict[str, Any]]:
        """Evaluation rows in ``seq`` order, fetched a page at a time.

        ``seq`` starts at 0 and the server answers the rows with ``seq > after``, so the
        first page is asked for *without* ``after`` (``after=0`` would skip row 0), each
        later one with ``after`` = the last ``seq`` received, until a page comes back
        shorter than ``page_size``.
        """
        if not 1 <= page_size <= MAX_EVALUATIONS_PAGE:
            raise ValueError(f"page_size: 1 to {MAX_EVALUATIONS_PAGE}, got {page_size}")
        path = self._path(job, "/evaluations")
        while True:
            params: Dict[str, Any] = {"limit": page_size}
            if after is not None:
                params["after"] = after
            page = self._json("GET", path, params=params)
            for row in page:
                yield row
            if len(page) < page_size:
                return
            after = page[-1]["seq"]

    def evaluations(self, job: JobRef, after: Optional[int] = None,
                    page_size: int = MAX_EVALUATIONS_PAGE,
                    stripes: bool = True) -> List[Dict[str, Any]]:
        """Every evaluated point of a job, in ``seq`` order (``GET
        /v1/jobs/{id}/evaluations``, all pages), as dicts: ``seq``, ``x``, ``densities``,
        ``band_energy``, ``value`` (the normalised objective; ``None`` when not finite),
        ``gradient``, ``source`` (``"worker"`` or ``"cache"``), ``worker``, ``elapsed_s``,
        ``created_at``, ``phase``, ``start``, ``step``, and, as the CSV names them,
        ``L_Gamma_1`` .. ``L_Gamma_5``: the row's band energies of SPEC's five stripes
        (``None`` where not stored: a failed simulation), read from ``GET
        .../evaluations.csv`` (one more request, streamed) after the JSON pages, so every
        row the pages gave has them.

        Args:
            after: only rows with ``seq > after`` (all when ``None``).
            page_size: rows per request (at most 10 000).
            stripes: add the five stripes' energies (``False``: the JSON rows as they are,
                one request fewer).
        """
        rows = list(self.iter_evaluations(job, after=after, page_size=page_size))
        if stripes and rows:
            energies = self._stripe_energies(job, after)
            for row in rows:
                values = energies.get(row["seq"])
                for k, name in enumerate(STRIPE_COLUMNS):
                    row[name] = None if values is None else values[k]
        return rows

    def _stripe_energies(self, job: JobRef,
                         after: Optional[int]) -> Dict[int, List[Optional[float]]]:
        """``seq -> [L_Gamma_1..5]`` from the streamed CSV (exact: the server writes floats
        shortest-round-trip), rows with ``seq > after`` only."""
        import csv

        resp = self._request("GET", self._path(job, "/evaluations.csv"), stream=True)
        out: Dict[int, List[Optional[float]]] = {}
        try:
            reader = csv.reader(resp.iter_lines(decode_unicode=True))
            header = next(reader, None)
            if header is None:
                return out
            try:
                seq_at = header.index("seq")
                cols = [header.index(name) for name in STRIPE_COLUMNS]
            except ValueError:
                return out  # a server without the stripes' columns
            for line in reader:
                if not line:
                    continue
                seq = int(line[seq_at])
                if after is not None and seq <= after:
                    continue
                out[seq] = [_float_or_none(line[c]) for c in cols]
        finally:
            resp.close()
        return out

    def evaluations_frame(self, job: JobRef) -> "Any":
        """Every evaluated point of a job as a ``pandas.DataFrame``, one row per
        evaluation in ``seq`` order.

        Read from ``GET /v1/jobs/{id}/evaluations.csv`` with ``pandas.read_csv`` rather
        than built from :meth:`evaluations`: the server streams the CSV in one response,
        and pandas parses it in C, where the JSON path would page through 10 000-row
        pages and build a Python dict per row (100 000 rows: one request instead of ten,
        and no million-entry dicts). Every float has the same bits as in
        :meth:`evaluations` (the server writes them shortest-round-trip; pandas before 3
        is asked for ``float_precision="round_trip"``, its default parser may differ in
        the last digit; pandas 3 parses exactly and deprecates the option).

        Columns, as the server writes them: ``seq, source, worker, elapsed_s,
        band_energy, value, x0..x{n-1}, d0..d{n-1}, created_at, phase, start, step,
        L_Gamma_1..L_Gamma_5, g0..g{n-1}`` (the band energies of SPEC's five stripes; NaN
        where not stored; then the row's ``gradient``, d value / d d_i, NaN where none was
        computed). ``created_at`` is parsed as UTC datetimes; a non-finite ``value`` is NaN
        or inf (JSON's ``null``), a cache hit's ``worker`` NaN.

        Needs pandas (``pip install 'pco-client[pandas]'``); the rest of the client does
        not.
        """
        pd = _pandas()
        resp = self._request("GET", self._path(job, "/evaluations.csv"), stream=True)
        try:
            resp.raw.decode_content = True
            frame = pd.read_csv(resp.raw, **_exact_floats(pd))
        finally:
            resp.close()
        if "created_at" in frame.columns:
            frame["created_at"] = pd.to_datetime(frame["created_at"], utc=True)
        return frame

    def best(self, job: JobRef) -> Dict[str, Any]:
        """The job's best point so far, ``GET /v1/jobs/{id}/best``: ``fun``, ``x``,
        ``densities``, ``stripes`` (its band energies in SPEC's five stripes Gamma_1..5)
        and ``theta`` (each over the homogeneous column's). Raises :class:`pco.NotFound`
        when the job has no finite value yet."""
        return self._json("GET", self._path(job, "/best"))

    def spectrum(self, job: JobRef) -> Spectrum:
        """The forward spectrum of the job's best point so far, ``GET
        /v1/jobs/{id}/spectrum``, as numpy arrays: a :class:`Spectrum` ``(mu, omega,
        energy)``, ``mu`` in units of pi (shape ``(P,)``), ``omega`` = w / w_ref (shape
        ``(Q,)``), ``energy[p, q]`` = ``S(mu[p], omega[q])`` (shape ``(P, Q)``).

        The first call for a best point asks a worker for it (seconds; the coordinator
        keeps the answer), so it is given :attr:`report_timeout`.

        Raises:
            pco.NotFound: no such job, or no finite value yet.
            pco.Unavailable: no worker answered.
        """
        return _spectrum_of(self._json("GET", self._path(job, "/spectrum"),
                                       timeout=self.report_timeout))

    def events(self, job: JobRef, last_event_id: Optional[Union[int, str]] = None,
               until_done: bool = True,
               read_timeout: Optional[float] = None) -> Iterator["Event"]:
        """The job's server-sent events, ``GET /v1/jobs/{id}/events``, as they come.

        The server sends first a ``status`` event (``data``: the job, as :meth:`job`
        answers it; no ``id``), then an ``evaluation`` event for every stored row
        (``id``: its ``seq``; ``data``: the row, as :meth:`iter_evaluations` gives it,
        without the stripes' energies :meth:`evaluations` adds), then,
        live, each new row and a ``status`` event at every change of status. It never
        closes the stream itself, so with ``until_done`` (the default) the iterator ends
        once the job has a final status (``succeeded``, ``failed``, ``cancelled``) and
        every one of its ``nfev`` rows has been yielded; ``until_done=False`` follows for
        ever (a cancelled job may be resumed): ``break`` out of the loop to stop.

        Args:
            last_event_id: continue after this evaluation's ``seq`` (sent as
                ``Last-Event-ID``, as a browser does on reconnecting); the status event
                still comes first.
            until_done: end once the job has finished and all its rows were yielded.
            read_timeout: seconds without a byte (an event, or the server's keep-alive
                comment every 15 s) before the iterator raises
                ``requests.ConnectionError`` (read timed out); ``None`` waits for ever.
        """
        headers = {"Accept": "text/event-stream"}
        if last_event_id is not None:
            headers["Last-Event-ID"] = str(last_event_id)
        resp = self._request("GET", self._path(job, "/events"), headers=headers,
                             stream=True, timeout=(self.timeout, read_timeout))
        # Rows seen: the seq of the last one (-1: none yet).
        last_seq = -1 if last_event_id is None else int(last_event_id)
        final: Optional[Dict[str, Any]] = None
        try:
            for ev in parse_sse(resp.iter_lines(decode_unicode=True)):
                yield ev
                if ev.event == "evaluation" and isinstance(ev.data, dict):
                    last_seq = max(last_seq, int(ev.data.get("seq", last_seq)))
                elif ev.event == "status" and isinstance(ev.data, dict):
                    final = ev.data if ev.data.get("status") in TERMINAL else None
                if until_done and final is not None and last_seq + 1 >= int(final.get("nfev", 0)):
                    return
        finally:
            resp.close()

    # -- reports and campaigns -------------------------------------------------------

    def report(self, job: JobRef, folder: PathLike) -> Path:
        """Downloads a job's report (``GET /v1/jobs/{id}/report``, a tar archive) and
        extracts it into ``folder`` (created if missing): ``README.md``, ``result.json``,
        ``evaluations.csv``, the PNGs. Works at any state of the job (an unfinished one
        shows what is stored). Returns the folder's path.

        Raises:
            pco.UnsafeArchive: a member with an absolute path, a ``..`` component, or
                that is a link or device; nothing is extracted then.
        """
        return self._extract(self._path(job, "/report"), folder)

    def submit_campaign(self, path: PathLike) -> Dict[str, Any]:
        """Submits a campaign file (TOML, ``examples/README.md``) as ``POST /v1/campaigns``
        with ``Content-Type: application/toml``, and returns the campaign: ``id``,
        ``name``, ``status``, ``jobs`` (each with its ``job_id``) and ``fixed``.

        A campaign is identified by its ``name``: submitting the same name again updates
        that campaign (same ``id``, same jobs) and simulates nothing already stored.

        Raises:
            pco.BadRequest: the file is invalid; ``.message`` names the entry and field.
            ValueError: the file has neither ``[[job]]`` nor ``[[fixed]]`` entries (a plain
                job file: :meth:`submit` takes it); nothing is sent.
        """
        text = Path(path).read_bytes()
        try:
            parsed = tomllib.loads(text.decode("utf-8"))
        except (UnicodeDecodeError, tomllib.TOMLDecodeError):
            parsed = None  # the server says what is wrong, naming the line
        if isinstance(parsed, dict) and "job" not in parsed and "fixed" not in parsed:
            # The server would store an empty campaign, "succeeded" at once.
            raise ValueError(f"{path}: no [[job]] or [[fixed]] entry: a campaign file has "
                             "some (examples/README.md); a plain job file is submitted "
                             "with Client.submit")
        return self._json("POST", "/v1/campaigns", data=text,
                          headers={"Content-Type": "application/toml"})

    def iter_campaigns(self, status: Optional[str] = None, name: Optional[str] = None,
                       page_size: Optional[int] = None) -> Iterator[Dict[str, Any]]:
        """:meth:`campaigns`, lazily."""
        return self._pages("/v1/campaigns", status, name, page_size)

    def campaigns(self, status: Optional[str] = None, name: Optional[str] = None,
                  limit: Optional[int] = None,
                  page_size: Optional[int] = None) -> List[Dict[str, Any]]:
        """Campaigns, newest first: ``GET /v1/campaigns``, every page; the arguments as
        :meth:`jobs`' (a campaign's status is ``running``, ``succeeded`` or ``failed``)."""
        return self._collect(
            self.iter_campaigns(status, name, self._page_size(limit, page_size)), limit)

    def campaign(self, campaign: JobRef) -> Dict[str, Any]:
        """One campaign: ``GET /v1/campaigns/{id}``. Raises :class:`pco.NotFound`."""
        return self._json("GET", f"/v1/campaigns/{quote(_job_id(campaign), safe='')}")

    def campaign_report(self, campaign: JobRef, folder: PathLike) -> Path:
        """Like :meth:`report`, for a campaign: ``GET /v1/campaigns/{id}/report``."""
        return self._extract(f"/v1/campaigns/{quote(_job_id(campaign), safe='')}/report",
                             folder)

    def workers(self) -> List[Dict[str, Any]]:
        """The worker pool: ``GET /v1/workers``."""
        return self._json("GET", "/v1/workers")

    def _extract(self, path: str, folder: PathLike) -> Path:
        resp = self._request("GET", path, timeout=self.report_timeout)
        return extract_tar(resp.content, folder)


# -- helpers -------------------------------------------------------------------------


class Event(NamedTuple):
    """One server-sent event: its ``event`` name (``"message"`` when the server gave
    none), its ``id`` (``None`` when none), and its ``data``, parsed as JSON when it is
    JSON, else the text."""

    event: str
    id: Optional[str]
    data: Any


def parse_sse(lines: Iterable[str]) -> Iterator[Event]:
    """Events of a ``text/event-stream`` given line by line (the WHATWG rules: ``field:
    value`` lines, one leading space of the value dropped, ``data`` lines joined by
    newlines, a blank line ending an event, ``:`` lines comments; the id carries over to
    later events until a new one is given)."""
    event, ident, data = "", None, []  # type: str, Optional[str], List[str]
    for line in lines:
        if line is None:
            continue
        if line == "":
            if data:
                text = "\n".join(data)
                try:
                    value: Any = json.loads(text)
                except ValueError:
                    value = text
                yield Event(event or "message", ident, value)
            event, data = "", []
            continue
        if line.startswith(":"):
            continue
        field, _, value = line.partition(":")
        if value.startswith(" "):
            value = value[1:]
        if field == "event":
            event = value
        elif field == "data":
            data.append(value)
        elif field == "id" and "\0" not in value:
            ident = value
    # An event cut off before its blank line is dropped, as the WHATWG rules say.


def _pandas() -> Any:
    try:
        import pandas
    except ImportError as e:
        raise ImportError(
            "pco.Client.evaluations_frame needs pandas: pip install 'pco-client[pandas]' "
            "(or pip install pandas); Client.evaluations returns the same rows as dicts "
            "without it") from e
    return pandas


def _exact_floats(pd: Any) -> Dict[str, Any]:
    """``read_csv`` arguments that parse every float to the bits it was printed from."""
    try:
        major = int(str(pd.__version__).split(".")[0])
    except ValueError:
        major = 0
    return {} if major >= 3 else {"float_precision": "round_trip"}


def _unsafe_reason(member: tarfile.TarInfo) -> Optional[str]:
    name = member.name
    if not name:
        return "an empty name"
    if name.startswith(("/", "\\")) or re.match(r"^[A-Za-z]:", name) or os.path.isabs(name):
        return "an absolute path"
    if ".." in re.split(r"[/\\]+", name):
        return "a '..' component"
    if not (member.isfile() or member.isdir()):
        return "neither a file nor a folder (a link or device)"
    return None


def extract_tar(data: bytes, folder: PathLike) -> Path:
    """Extracts a tar archive (bytes) into ``folder``, created if missing, after checking
    every member: an absolute path, a ``..`` component, or a member that is not a plain
    file or folder raises :class:`pco.UnsafeArchive` and nothing is extracted. Returns the
    folder's path."""
    dest = Path(folder)
    with tarfile.open(fileobj=io.BytesIO(data), mode="r:*") as tar:
        members = tar.getmembers()
        for m in members:
            reason = _unsafe_reason(m)
            if reason is not None:
                raise UnsafeArchive(f"report archive member {m.name!r}: {reason}; "
                                    "nothing extracted")
        dest.mkdir(parents=True, exist_ok=True)
        if hasattr(tarfile, "data_filter"):
            tar.extractall(dest, members=members, filter="data")
        else:  # pragma: no cover - Pythons before the extraction filters
            tar.extractall(dest, members=members)
    return dest


def _progress_text(job: Job) -> str:
    parts = [f"job {str(job.get('id', ''))[:8]}"]
    if job.get("name") and job.get("name") != job.get("id"):
        parts[0] += f" {job['name']}"
    parts.append(str(job.get("status", "?")))
    parts.append(f"nfev {job.get('nfev', 0)}")
    best = job.get("best") or {}
    fun = best.get("fun") if isinstance(best, dict) else None
    if fun is not None:
        parts.append(f"best {fun:.6g}")
    prog = job.get("progress")
    if isinstance(prog, dict) and prog.get("phase"):
        phase = str(prog["phase"])
        if phase == "screen" and prog.get("screen_total"):
            phase += f" {prog.get('screen_done', 0)}/{prog['screen_total']}"
        elif prog.get("starts_total"):
            phase += f" {prog.get('starts_done', 0)}/{prog['starts_total']} done"
        parts.append(phase)
    if job.get("status") == "failed" and job.get("error"):
        parts.append(f"error: {job['error']}")
    return ", ".join(parts)


class _ProgressLine:
    """One status line on a stream: rewritten in place (``\\r``) on a terminal or in a
    notebook; elsewhere (a log file) a new line when the text changes, at most every five
    seconds, and the last one always."""

    def __init__(self, stream: Any) -> None:
        self.stream = stream
        isatty = getattr(stream, "isatty", lambda: False)
        self.inplace = bool(isatty()) or "ipykernel" in sys.modules
        self.shown = ""
        self.pending = ""
        self.width = 0
        self.last_write = 0.0

    def show(self, text: str) -> None:
        if text == self.shown:
            return
        if self.inplace:
            self.stream.write("\r" + text.ljust(self.width))
            self.width = len(text)
            self.stream.flush()
            self.shown = text
        elif time.monotonic() - self.last_write >= 5.0:
            self._line(text)
        else:
            self.pending = text

    def _line(self, text: str) -> None:
        self.stream.write(text + "\n")
        self.stream.flush()
        self.shown, self.pending = text, ""
        self.last_write = time.monotonic()

    def end(self) -> None:
        if self.inplace:
            if self.shown:
                self.stream.write("\n")
                self.stream.flush()
        elif self.pending:
            self._line(self.pending)
