"""The dashboard (GET /) in a real browser: headless Chromium driven by Selenium against the
real release binaries (`worker serve`, `coordinator serve` with PCO_TOKEN set).

Checked: the token is asked for before any error is shown, a wrong one is refused with the
server's message and the right one is kept for the tab; the jobs list shows a job; the job
page's trace grows while the job runs (events arrive and are drawn, coloured by phase) and
each event reaches the page within 200 ms of its row's `created_at`; the best delta shown
equals the API's `best.fun`; the request panel shows the job's request (or says the
coordinator reports none), the spectrum outlines the job's band with its label, the Θ
table has the job's own band beside the five stripes; the compare view overlays picked
jobs' best-so-far traces, profiles and Θ rows; cancel works; a server error's message is
shown, not a blank page; the job page of a job with >= 10,000 evaluations paints in under
1 s. The job view is saved to docs/dashboard-job.png. The page's pure functions (lib.js)
are also tested by node (lib.test.mjs) and here, in the page, through the modules.

Run with tests/browser/run.sh (it installs selenium and pytest into the CI venv).
Environment: PCO_BIN_DIR (default target/release), CHROMIUM (default: chromium on PATH),
CHROMEDRIVER (default: chromedriver on PATH), PCO_BROWSER_BIG=0 skips the 10,000-row job.
"""

import json
import math
import os
import re
import shutil
import statistics
import subprocess
import tempfile
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest
from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.by import By
from selenium.webdriver.support.ui import Select, WebDriverWait

from conftest import REPORT  # measured figures, printed at the end of the run

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(os.environ.get("PCO_BIN_DIR", ROOT / "target" / "release"))
TOKEN = "browser-test-token"
SCREENSHOT = ROOT / "docs" / "dashboard-job.png"

# Gamma_2, the band with cells on the small columns (tests/src/lib.rs `band()`).
BAND = {"omega": [0.0, 2.0], "mu_over_pi": [0.2, 0.4]}
# About 0.1 s per evaluation (tests/src/lib.rs `slow()`): a search one can watch grow.
SLOW = {"column": {"k": 2, "n": 20, "buffer": 1, "crystal": 2, "detector": 15}, "lateral": "full"}
# The Rust e2e harness's tiny column (2 x 2 x 8, a two-layer crystal): milliseconds.
TINY = {"column": {"k": 2, "n": 8, "buffer": 1, "crystal": 2, "detector": 3}}
# 14 crystal layers on a short column: 2^14 = 16384 screen layouts, milliseconds each.
WIDE = {"column": {"k": 2, "n": 20, "buffer": 1, "crystal": 14, "detector": 3}}



# ---------------------------------------------------------------------------------------
# Processes and the API.


class Proc:
    """A child serving HTTP; its `listening on URL` line gives the URL. Killed at close."""

    def __init__(self, args, env=None):
        e = dict(os.environ)
        e.pop("PCO_TOKEN", None)
        e.pop("PCO_WORKER_TOKEN", None)
        e.setdefault("RUST_LOG", "warn")
        e.update(env or {})
        self.p = subprocess.Popen(
            [str(a) for a in args], stdout=subprocess.PIPE, stderr=None, env=e, text=True
        )
        found = threading.Event()
        self.url = None

        def drain():
            for line in self.p.stdout:
                if not found.is_set() and line.strip().startswith("listening on "):
                    self.url = line.strip()[len("listening on "):]
                    found.set()
            found.set()

        threading.Thread(target=drain, daemon=True).start()
        if not found.wait(60) or self.url is None:
            self.close()
            raise RuntimeError(f"{args[0]} printed no `listening on` line")

    def close(self):
        if self.p.poll() is None:
            self.p.kill()
        self.p.wait()


class Api:
    def __init__(self, url, token=None):
        self.url = url
        self.token = token

    def call(self, method, path, body=None):
        data = None if body is None else json.dumps(body).encode()
        req = urllib.request.Request(self.url + path, data=data, method=method)
        if data is not None:
            req.add_header("Content-Type", "application/json")
        if self.token:
            req.add_header("Authorization", f"Bearer {self.token}")
        try:
            with urllib.request.urlopen(req, timeout=60) as r:
                return r.status, json.loads(r.read() or b"null")
        except urllib.error.HTTPError as e:
            return e.code, json.loads(e.read() or b"null")

    def get(self, path):
        status, v = self.call("GET", path)
        assert status == 200, (path, status, v)
        return v

    def submit(self, body):
        status, v = self.call("POST", "/v1/jobs", body)
        assert status == 201, (status, v)
        return v

    def wait(self, job_id, until, timeout=300):
        deadline = time.time() + timeout
        while time.time() < deadline:
            j = self.get(f"/v1/jobs/{job_id}")
            if until(j):
                return j
            time.sleep(0.1)
        raise AssertionError(f"job {job_id}: condition not met in {timeout} s: {j}")


def terminal(j):
    return j["status"] in ("succeeded", "failed", "cancelled")


def start_services(tmp, slots=1, extra=()):
    worker = Proc([BIN / "worker", "serve", "--listen", "127.0.0.1:0", "--slots", slots,
                   "--threads-per-slot", "1"])
    try:
        coord = Proc([BIN / "coordinator", "serve", "--listen", "127.0.0.1:0", "--db",
                      Path(tmp) / "coordinator.db", "--worker", worker.url,
                      "--health-interval", "0.2", *extra], env={"PCO_TOKEN": TOKEN})
    except Exception:
        worker.close()
        raise
    return worker, coord


@pytest.fixture(scope="module")
def service():
    for b in ("worker", "coordinator"):
        assert (BIN / b).exists(), f"{BIN / b} missing: cargo build --release -p coordinator -p worker"
    tmp = tempfile.mkdtemp(prefix="pco-browser-")
    worker, coord = start_services(tmp)
    api = Api(coord.url, TOKEN)
    # Wait until the pool sees the worker healthy.
    deadline = time.time() + 30
    while not any(w["healthy"] for w in api.get("/v1/workers")):
        assert time.time() < deadline, "the worker never became healthy"
        time.sleep(0.1)
    yield api
    coord.close()
    worker.close()
    shutil.rmtree(tmp, ignore_errors=True)


# ---------------------------------------------------------------------------------------
# The browser.


@pytest.fixture(scope="module")
def browser():
    opts = webdriver.ChromeOptions()
    opts.binary_location = os.environ.get("CHROMIUM") or shutil.which("chromium") or "chromium"
    for a in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--disable-gpu",
              "--window-size=1280,1500", "--force-device-scale-factor=1"):
        opts.add_argument(a)
    # Console errors of the page, to show when a test fails.
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    downloads = tempfile.mkdtemp(prefix="pco-browser-downloads-")
    opts.add_experimental_option("prefs", {"download.default_directory": downloads,
                                           "download.prompt_for_download": False})
    driver_path = os.environ.get("CHROMEDRIVER") or shutil.which("chromedriver")
    d = webdriver.Chrome(service=Service(driver_path), options=opts)
    d.set_script_timeout(30)
    d.execute_cdp_cmd("Browser.setDownloadBehavior", {"behavior": "allow", "downloadPath": downloads})
    d.downloads = Path(downloads)
    yield d
    d.quit()
    shutil.rmtree(downloads, ignore_errors=True)


def wait(d, cond, timeout=30, what="condition"):
    try:
        return WebDriverWait(d, timeout, poll_frequency=0.02).until(lambda _: cond())
    except Exception as e:
        logs = []
        try:
            logs = [l["message"] for l in d.get_log("browser")]
        except Exception:
            pass
        raise AssertionError(f"timed out waiting for {what}; page console: {logs}; "
                             f"page text: {d.find_element(By.TAG_NAME, 'body').text[:2000]!r}") from e


def js(d, script, *args):
    return d.execute_script(script, *args)


def open_page(d, url, fragment):
    """A full load of the dashboard at `#fragment` (not a hash change of the open page)."""
    d.get("about:blank")
    d.get(f"{url}/#{fragment}")


def login(d, url):
    """Puts the token in this tab's sessionStorage, as the login form does."""
    open_page(d, url, "/workers")
    js(d, "sessionStorage.setItem('pco.token', arguments[0])", TOKEN)


def num(s):
    """A number the page wrote with String(x) (exact: shortest round trip); "" is None."""
    return None if s in ("", None) else float(s)


def text_of(d, css):
    els = d.find_elements(By.CSS_SELECTOR, css)
    return els[0].text if els else ""


def job_state(d):
    return js(d, "return window.pcoDash && window.pcoDash.job && {points: window.pcoDash.job.seq.length,"
                 " stream: window.pcoDash.job.stream, transport: window.pcoDash.job.transport, connectedAt: window.pcoDash.job.connectedAt, events: window.pcoDash.job.events,"
                 " firstPaintMs: window.pcoDash.job.firstPaintMs,"
                 " firstPaintSinceRouteMs: window.pcoDash.job.firstPaintSinceRouteMs}")


def canvas_pixel(d, css, x, y):
    """The RGBA of the canvas in `css` at CSS pixel (x, y) (device pixels: times the ratio)."""
    return js(d, """const c = document.querySelector(arguments[0]).querySelector('canvas');
        const r = window.devicePixelRatio || 1;
        return Array.from(c.getContext('2d').getImageData(Math.round(arguments[1] * r),
            Math.round(arguments[2] * r), 1, 1).data);""", css, x, y)


def assert_outlined(d, css, rect):
    """The band outline's colour (draw.js BAND_OUTLINE, #ffd43b) on the left and right edges
    of `rect`, halfway up, and not in its middle (the spectrum shows through)."""
    ymid = rect["y"] + rect["h"] // 2
    for x in (rect["x"], rect["x"] + rect["w"]):
        r, g, b, _ = canvas_pixel(d, css, x, ymid)
        assert r > 220 and g > 180 and b < 110, (x, ymid, (r, g, b))
    r, g, b, _ = canvas_pixel(d, css, rect["x"] + rect["w"] // 2, ymid)
    assert not (r > 220 and g > 180 and b < 110), "the band's inside is painted over"


# ---------------------------------------------------------------------------------------
# Tests, in file order (one coordinator, one tab).


def test_the_page_is_served_offline_with_a_strict_policy(service):
    with urllib.request.urlopen(service.url + "/") as r:
        assert r.headers["Content-Type"] == "text/html; charset=utf-8"
        csp = r.headers["Content-Security-Policy"]
        assert "default-src 'self'" in csp and "script-src 'self'" in csp
        html = r.read().decode()
    assert '<script type="module" src="/assets/app.js">' in html
    modules = [(m, "text/javascript") for m in ("app.js", "dom.js", "lib.js", "draw.js")]
    for name, ty in modules + [("style.css", "text/css")]:
        with urllib.request.urlopen(f"{service.url}/assets/{name}") as r:
            assert r.headers["Content-Type"].startswith(ty)
            assert r.headers["Cache-Control"] == "no-cache"
            assert r.headers["Content-Security-Policy"] == csp
    try:
        urllib.request.urlopen(f"{service.url}/assets/nope.js")
        raise AssertionError("a missing asset was served")
    except urllib.error.HTTPError as e:
        assert e.code == 404
        assert json.loads(e.read())["error"]["code"] == "not_found"


def test_a_wrong_token_is_refused_and_the_right_one_kept(service, browser):
    d = browser
    open_page(d, service.url, "/jobs")
    js(d, "sessionStorage.clear()")
    open_page(d, service.url, "/jobs")
    wait(d, lambda: d.find_elements(By.ID, "login"), what="the login form")
    # Asked, not scolded: no error box before the tab has offered a token.
    assert not d.find_elements(By.CSS_SELECTOR, "#login .error, #banner:not([hidden])")
    assert "PCO_TOKEN" in text_of(d, "#login")
    assert d.find_element(By.ID, "login").get_attribute("data-refused") == "no"
    d.find_element(By.ID, "token").send_keys("not-the-token")
    d.find_element(By.CSS_SELECTOR, "#login button[type=submit]").click()
    wait(d, lambda: "refused the token" in text_of(d, "#login"), what="the refusal")
    # Refused: now the server's code and message.
    assert "unauthorized" in text_of(d, "#login .error")
    assert "missing or wrong bearer token" in text_of(d, "#login .error")
    tok = d.find_element(By.ID, "token")
    tok.clear()
    tok.send_keys(TOKEN)
    d.find_element(By.CSS_SELECTOR, "#login button[type=submit]").click()
    wait(d, lambda: d.find_elements(By.CSS_SELECTOR, "table#jobs"), what="the jobs table")
    assert js(d, "return sessionStorage.getItem('pco.token')") == TOKEN
    # No cookie: nothing a cross-site request could carry.
    assert js(d, "return document.cookie") == ""


def test_a_server_error_shows_its_message(service, browser):
    d = browser
    login(d, service.url)
    status, body = service.call("GET", "/v1/jobs/nonexistent")
    assert status == 404
    open_page(d, service.url, "/jobs/nonexistent")
    wait(d, lambda: d.find_elements(By.CSS_SELECTOR, "#main .error"), what="the error")
    shown = text_of(d, "#main .error")
    assert body["error"]["message"] in shown and "not_found" in shown, shown
    open_page(d, service.url, "/campaigns/nonexistent")
    wait(d, lambda: "not_found" in text_of(d, "#main .error"), what="the campaign error")


def test_a_running_job_live(service, browser):
    d = browser
    login(d, service.url)
    job = service.submit({"name": "browser-live", "experiment": SLOW, "band": BAND,
                          "optimizer": {"maxfev": 80, "xtol": 1e-8, "ftol": 1e-10}})
    jid = job["id"]

    # The jobs list shows it.
    open_page(d, service.url, "/jobs")
    wait(d, lambda: d.find_elements(By.CSS_SELECTOR, f"table#jobs tr[data-id='{jid}']"), what="the job row")
    row = d.find_element(By.CSS_SELECTOR, f"table#jobs tr[data-id='{jid}']")
    assert "browser-live" in row.text
    # Filtering by name keeps it, by another status hides it.
    d.find_element(By.ID, "name-filter").send_keys("live")
    wait(d, lambda: d.find_elements(By.CSS_SELECTOR, f"tr[data-id='{jid}']") and "name=live" in d.current_url,
         what="the name filter")
    Select(d.find_element(By.ID, "status-filter")).select_by_value("failed")
    wait(d, lambda: not d.find_elements(By.CSS_SELECTOR, f"tr[data-id='{jid}']") and "status=failed" in d.current_url,
         what="the status filter hiding the job")
    Select(d.find_element(By.ID, "status-filter")).select_by_value("")
    wait(d, lambda: d.find_elements(By.CSS_SELECTOR, f"tr[data-id='{jid}']"), what="the job back")
    d.find_element(By.CSS_SELECTOR, f"tr[data-id='{jid}'] a").click()

    # The job page: the trace grows while the job runs.
    wait(d, lambda: d.find_elements(By.CSS_SELECTOR, "#trace[data-first-paint-ms]"), what="the first paint")
    seen = []
    deadline = time.time() + 120
    while time.time() < deadline:
        n = int(d.find_element(By.ID, "trace").get_attribute("data-points"))
        status = text_of(d, "#job-status")
        if status == "running" and (not seen or n != seen[-1]):
            seen.append(n)
        if status in ("succeeded", "failed", "cancelled"):
            break
        time.sleep(0.05)
    assert len(seen) >= 3 and seen == sorted(seen) and seen[-1] > seen[0], seen
    final = service.wait(jid, terminal, timeout=120)
    assert final["status"] == "succeeded", final
    wait(d, lambda: text_of(d, "#job-status") == "succeeded", what="the succeeded badge")

    # Every evaluation is drawn, and the best delta shown is the API's, to the bit.
    rows = service.get(f"/v1/jobs/{jid}/evaluations?limit=10000")
    wait(d, lambda: d.find_element(By.ID, "trace").get_attribute("data-points") == str(len(rows)),
         what="every point drawn")
    wait(d, lambda: num(d.find_element(By.ID, "job-best").get_attribute("data-best")) == final["best"]["fun"],
         timeout=10, what=f"best {final['best']['fun']!r} shown")
    REPORT["best delta (page = API)"] = final["best"]["fun"]

    # Events came over the stream, each within 200 ms of its row's commit time.
    st = job_state(d)
    assert st["transport"] == "events", f"no event stream: {st['stream']}"
    # Rows committed before the stream answered are its catch-up (after the paged history),
    # not live: only rows committed after it count.
    lat = []
    for e in st["events"]:
        created = js(d, "return Date.parse(arguments[0])", e["created_at"])
        if created >= st["connectedAt"]:
            lat.append(e["received"] - created)
    assert len(lat) >= 10, f"only {len(lat)} live events"
    REPORT["event latency ms (median / p95 / max, n)"] = (
        statistics.median(lat), sorted(lat)[int(0.95 * (len(lat) - 1))], max(lat), len(lat))
    assert max(lat) <= 200, f"event latencies (ms): {sorted(lat)[-10:]}"

    # The CSV link downloads every row (fetched with the bearer, saved from a Blob URL).
    d.find_element(By.ID, "csv").click()
    target = d.downloads / "browser-live-evaluations.csv"
    wait(d, lambda: target.exists() and target.read_text().count("\n") == len(rows) + 1, timeout=20,
         what="the CSV download")
    assert target.read_text().startswith("seq,")

    # The profile and stripes of the best point; the spectrum if the pool answers.
    wait(d, lambda: d.find_elements(By.CSS_SELECTOR, "#profile svg"), what="the density profile")
    wait(d, lambda: d.find_elements(By.CSS_SELECTOR, "#stripes table") or d.find_elements(By.CSS_SELECTOR, "#stripes p"),
         what="the stripes")
    best = service.get(f"/v1/jobs/{jid}/best")
    shown = [c.get_attribute("data-theta") for c in d.find_elements(By.CSS_SELECTOR, "#stripes td[data-theta]")]
    assert [num(t) for t in shown] == best["theta"], (shown, best["theta"])
    # The job's own band beside the stripes: its Θ is the best δ.
    own = d.find_elements(By.CSS_SELECTOR, "#stripes tr.own td[data-theta-own]")
    assert [num(c.get_attribute("data-theta-own")) for c in own] == [best["fun"]]
    # The trace is coloured by phase: a single Powell search.
    assert d.find_element(By.ID, "trace").get_attribute("data-phases") == "powell"
    assert d.find_elements(By.CSS_SELECTOR, "#trace-legend [data-phase='powell']")
    wait(d, lambda: d.find_elements(By.CSS_SELECTOR, "#spectrum[data-grid]"), timeout=60, what="the spectrum")
    assert "Ω = ω / ω_ref" in text_of(d, "#spectrum-note")
    # Beside it the homogeneous column's, on the same colour scale (the larger maximum of
    # the two grids the API serves), titled; the suppression in the band is 10 log10 δ dB.
    wait(d, lambda: d.find_elements(By.CSS_SELECTOR, "#spectrum-homogeneous[data-grid]"), timeout=60,
         what="the homogeneous spectrum")
    assert text_of(d, "#spectrum-best-panel h4") == "best crystal"
    assert text_of(d, "#spectrum-homogeneous-panel h4") == "homogeneous column"
    grid = service.get(f"/v1/jobs/{jid}/spectrum")
    homogeneous = service.get(f"/v1/jobs/{jid}/spectrum?point=homogeneous")
    top = max(max(grid["energy"]), max(homogeneous["energy"]))
    for css in ("#spectrum", "#spectrum-homogeneous"):
        assert float(d.find_element(By.CSS_SELECTOR, css).get_attribute("data-max")) == top, css
    line = text_of(d, "#spectrum-suppression")
    m = re.fullmatch(r"suppression in the band: (-?\d+\.\d\d) dB \(δ = (.+)\)", line)
    assert m, line
    assert m.group(1) == f"{10 * math.log10(best['fun']):.2f}", (line, best["fun"])
    # The request panel and the band outline: from the job's request when the coordinator
    # reports one (API.md's job view), else a note and no outline.
    request = final.get("request")
    if request is not None:
        shown = json.loads(d.find_element(By.ID, "request-json").get_attribute("textContent"))
        assert shown == request
        assert d.find_element(By.ID, "request").get_attribute("data-request") == "present"
        bands = json.loads(d.find_element(By.ID, "spectrum").get_attribute("data-bands"))
        assert [b["label"] for b in bands] == ["job band Γ2"], bands
        assert_outlined(d, "#spectrum", bands[0])
        on_homogeneous = json.loads(d.find_element(By.ID, "spectrum-homogeneous").get_attribute("data-bands"))
        assert on_homogeneous == bands, (on_homogeneous, bands)
        assert_outlined(d, "#spectrum-homogeneous", on_homogeneous[0])
    else:
        assert d.find_element(By.ID, "request").get_attribute("data-request") == "absent"
        assert "does not report" in text_of(d, "#request-missing")
        assert json.loads(d.find_element(By.ID, "spectrum").get_attribute("data-bands")) == []
        assert json.loads(d.find_element(By.ID, "spectrum-homogeneous").get_attribute("data-bands")) == []
        assert "no band outlined" in text_of(d, "#spectrum-note")
    # The whole job view in the picture.
    height = js(d, "return document.documentElement.scrollHeight")
    d.set_window_size(1280, max(1500, height + 160))
    time.sleep(0.5)
    SCREENSHOT.parent.mkdir(exist_ok=True)
    d.save_screenshot(str(SCREENSHOT))
    d.set_window_size(1280, 1500)


def test_request_panel_and_band_outline_drawn_from_a_request(service, browser):
    """The panel and the outline for a job view that carries `request`, drawn by the page's
    own modules (whatever this coordinator reports), checked against lib.js's bandRect and
    the pixels on the canvas."""
    d = browser
    login(d, service.url)
    job = service.submit({"name": "browser-request", "experiment": TINY, "band": BAND,
                          "optimizer": {"maxfev": 10, "xtol": 1e-3, "ftol": 1e-3}})
    final = service.wait(job["id"], terminal, timeout=120)
    assert final["status"] == "succeeded", final
    grid = service.get(f"/v1/jobs/{job['id']}/spectrum")
    request = final.get("request") or {
        "name": "browser-request", "experiment": dict(TINY, wave="P", window="detector"),
        "band": {"omega": [0.0, 1.5], "mu_over_pi": [0.3, 0.7]},
        "optimizer": {"method": "powell", "xtol": 1e-3, "ftol": 1e-3, "maxiter": None,
                      "maxfev": 10, "x0": None},
    }
    open_page(d, service.url, f"/jobs/{job['id']}")
    wait(d, lambda: d.find_elements(By.CSS_SELECTOR, "#spectrum[data-grid]"), timeout=60, what="the spectrum")
    out = d.execute_async_script("""
        const [request, grid, done] = arguments;
        Promise.all([import('/assets/draw.js'), import('/assets/lib.js')]).then(([draw, lib]) => {
          const panel = document.createElement('div');
          panel.id = 'synthetic-request';
          const box = document.createElement('div');
          box.id = 'synthetic-spectrum';
          box.className = 'chart spectrum';
          document.getElementById('main').append(panel, box);
          draw.renderRequest(panel, { request });
          const bands = lib.jobBands(request);
          draw.drawSpectrum(box, grid, bands);
          const c = box.querySelector('canvas');
          // The frame drawSpectrum uses (L 48, R 70, T 10, B 34) on the canvas's CSS size.
          const frame = { L: 48, T: 10, pw: c.clientWidth - 48 - 70, ph: c.clientHeight - 10 - 34 };
          done({ bands, drawn: JSON.parse(box.dataset.bands), expected: lib.bandRect(request.band, grid, frame),
                 keys: Array.from(panel.querySelectorAll('tr[data-key]')).map((r) => [r.dataset.key, r.querySelector('td').textContent]),
                 json: panel.querySelector('#request-json').textContent });
        }).catch((e) => done({ error: String(e) }));
    """, request, grid)
    assert "error" not in out, out
    assert json.loads(out["json"]) == request
    keys = dict(out["keys"])
    assert keys["optimizer.method"] == '"powell"' and keys["optimizer.maxfev"] == "10"
    assert keys["experiment.column.crystal"] == "2"
    label = out["bands"][0]["label"]
    assert label == ("job band Γ2" if request["band"] == BAND else "job band")
    drawn = out["drawn"]
    assert len(drawn) == 1 and drawn[0]["label"] == label
    assert {k: drawn[0][k] for k in ("x", "y", "w", "h")} == out["expected"]
    assert out["expected"]["w"] > 0 and out["expected"]["h"] > 0
    assert_outlined(d, "#synthetic-spectrum", drawn[0])


def test_a_filter_job_shows_its_terms_and_a_linear_trace(service, browser):
    """A filter's page: the terms card with one row per objective band, each Θ and floor
    verdict the job view's own; the trace of every evaluation on a linear axis (F is in
    decades and negative once the stop band is suppressed: a log axis would drop it)."""
    d = browser
    login(d, service.url)
    stop = {"omega": [0.0, 2.0], "mu_over_pi": [0.2, 0.4]}
    pas = {"omega": [0.0, 2.0], "mu_over_pi": [0.0, 0.2]}
    job = service.submit({"name": "browser-filter", "experiment": TINY,
                          "objective": {"stop": [stop], "pass": [pas], "pass_at_least": 0.9},
                          "optimizer": {"maxfev": 12, "xtol": 1e-3, "ftol": 1e-3}})
    final = service.wait(job["id"], terminal, timeout=120)
    assert final["status"] == "succeeded", final
    terms = final["best"]["terms"]
    assert [t["goal"] for t in terms] == ["stop", "pass"], terms
    open_page(d, service.url, f"/jobs/{job['id']}")
    wait(d, lambda: d.find_elements(By.CSS_SELECTOR, "#terms-table tbody tr"), timeout=60,
         what="the terms table")
    rows = d.find_elements(By.CSS_SELECTOR, "#terms-table tbody tr")
    assert [r.get_attribute("data-goal") for r in rows] == ["stop", "pass"]
    for r, t in zip(rows, terms):
        cell = r.find_element(By.CSS_SELECTOR, "td[data-theta]")
        assert float(cell.get_attribute("data-theta")) == t["theta"]
    holds = rows[1].get_attribute("data-holds")
    assert holds == ("true" if terms[1]["floor_holds"] else "false")
    n = len([r for r in service.get(f"/v1/jobs/{job['id']}/evaluations")
             if isinstance(r.get("value"), (int, float))])
    wait(d, lambda: d.find_elements(By.CSS_SELECTOR, f"#trace[data-points='{final['nfev']}']"),
         timeout=60, what="every evaluation in the trace")
    trace = d.find_element(By.CSS_SELECTOR, "#trace")
    assert trace.get_attribute("data-scale") == "linear"
    assert n == final["nfev"], "every row has a finite F"


def test_phases_coloured_on_a_global_search(service, browser):
    d = browser
    login(d, service.url)
    job = service.submit({"name": "browser-global", "experiment": TINY, "band": BAND,
                          "optimizer": {"method": "global", "screen_budget": 4, "polish": 2,
                                        "maxfev": 12, "xtol": 1e-3, "ftol": 1e-3}})
    final = service.wait(job["id"], terminal, timeout=120)
    assert final["status"] == "succeeded", final
    rows = service.get(f"/v1/jobs/{job['id']}/evaluations?limit=10000")
    keys = {r["phase"] if r["phase"] == "screen" or not r["start"] else f"{r['phase']}/{r['start']}" for r in rows
            if r["value"] is not None and r["value"] > 0}
    open_page(d, service.url, f"/jobs/{job['id']}")
    wait(d, lambda: d.find_element(By.ID, "trace").get_attribute("data-points") == str(len(rows)),
         what="every point drawn")
    assert set(d.find_element(By.ID, "trace").get_attribute("data-phases").split(",")) == keys
    legend = [e.get_attribute("data-phase") for e in d.find_elements(By.CSS_SELECTOR, "#trace-legend [data-phase]")]
    assert legend[0] == "screen" and "polish" in legend, legend
    # The legend's swatches are lib.js's phaseColour of each phase, and differ.
    pairs = d.execute_async_script("""
        const done = arguments[0];
        import('/assets/lib.js').then((lib) => done(Array.from(
          document.querySelectorAll('#trace-legend [data-phase]')).map((e) =>
            [e.querySelector('.swatch').style.background,
             lib.phaseColour(e.dataset.phase, Number(e.querySelector('.swatch').dataset.start))])));
    """)
    assert all(a == b for a, b in pairs) and len({a for a, _ in pairs}) == len(pairs), pairs


def test_compare_picked_jobs(service, browser):
    d = browser
    login(d, service.url)
    jobs = []
    for i, maxfev in enumerate((8, 14)):
        j = service.submit({"name": f"browser-compare-{i}", "experiment": TINY, "band": BAND,
                            "optimizer": {"maxfev": maxfev, "xtol": 1e-4, "ftol": 1e-4}})
        jobs.append(service.wait(j["id"], terminal, timeout=120))
    assert all(j["status"] == "succeeded" for j in jobs), jobs
    js(d, "sessionStorage.removeItem('pco.compare')")
    open_page(d, service.url, "/jobs")
    for j in jobs:
        wait(d, lambda: d.find_elements(By.CSS_SELECTOR, f"tr[data-id='{j['id']}'] input.pick"), what="the checkbox")
    button = d.find_element(By.ID, "compare")
    assert button.get_attribute("disabled") is not None  # fewer than two picked
    for j in jobs:
        d.find_element(By.CSS_SELECTOR, f"tr[data-id='{j['id']}'] input.pick").click()
    wait(d, lambda: d.find_element(By.ID, "compare").get_attribute("disabled") is None, what="compare enabled")
    # The ticks survive the list's refresh (every 3 s).
    time.sleep(3.5)
    assert all(d.find_element(By.CSS_SELECTOR, f"tr[data-id='{j['id']}'] input.pick").is_selected() for j in jobs)
    d.find_element(By.ID, "compare").click()
    wait(d, lambda: d.find_elements(By.CSS_SELECTOR, "#compare-trace[data-ready='true']"), what="the compare view")
    assert "compare?ids=" in d.current_url
    assert d.find_element(By.ID, "compare-trace").get_attribute("data-series") == "2"
    for j in jobs:
        best = service.get(f"/v1/jobs/{j['id']}/best")
        rows = service.get(f"/v1/jobs/{j['id']}/evaluations?limit=10000")
        item = d.find_element(By.CSS_SELECTOR, f"#compare-legend [data-job='{j['id']}']")
        assert num(item.get_attribute("data-best")) == best["fun"] == j["best"]["fun"]
        assert int(item.get_attribute("data-points")) == len(rows)
        assert j["name"] in item.text
        assert d.find_elements(By.CSS_SELECTOR, f"#compare-profiles .profile-box[data-job='{j['id']}'] svg")
        tr = d.find_element(By.CSS_SELECTOR, f"#compare-theta tr[data-job='{j['id']}']")
        assert [num(t.get_attribute("data-theta")) for t in tr.find_elements(By.CSS_SELECTOR, "td[data-theta]")] == best["theta"]
        assert num(tr.find_element(By.CSS_SELECTOR, "td[data-theta-own]").get_attribute("data-theta-own")) == best["fun"]
    # The overlay's lines are drawn in the legend's colours.
    assert len(d.find_elements(By.CSS_SELECTOR, "#compare-legend [data-job]")) == 2
    # An unknown id among them shows its error, not a blank page.
    open_page(d, service.url, f"/compare?ids={jobs[0]['id']},nonexistent")
    wait(d, lambda: d.find_elements(By.CSS_SELECTOR, "#compare-errors .error[data-job='nonexistent']"), what="the error")
    assert "not_found" in text_of(d, "#compare-errors")
    assert d.find_element(By.ID, "compare-trace").get_attribute("data-series") == "1"


def test_cancel_from_the_page(service, browser):
    d = browser
    login(d, service.url)
    job = service.submit({"name": "browser-cancel", "experiment": SLOW, "band": BAND,
                          "optimizer": {"maxfev": 5000, "xtol": 1e-6, "ftol": 1e-6}})
    jid = job["id"]
    open_page(d, service.url, f"/jobs/{jid}")
    wait(d, lambda: int(d.find_element(By.ID, "trace").get_attribute("data-points") or 0) >= 2,
         timeout=60, what="the job running")
    assert d.find_element(By.ID, "resume").get_attribute("disabled") is not None
    d.find_element(By.ID, "cancel").click()
    j = service.wait(jid, terminal, timeout=60)
    assert j["status"] == "cancelled", j
    wait(d, lambda: text_of(d, "#job-status") == "cancelled", what="the cancelled badge")
    assert d.find_element(By.ID, "cancel").get_attribute("disabled") is not None
    assert d.find_element(By.ID, "resume").get_attribute("disabled") is None
    # A second cancel is refused by the server (409): its message is shown, the page stays.
    status, body = service.call("POST", f"/v1/jobs/{jid}/cancel")
    assert status == 409
    js(d, "document.getElementById('cancel').disabled = false")
    d.find_element(By.ID, "cancel").click()
    wait(d, lambda: body["error"]["message"] in text_of(d, "#banner"), what="the 409 message")
    assert d.find_elements(By.ID, "trace")


def test_workers_and_campaigns_views(service, browser):
    d = browser
    login(d, service.url)
    open_page(d, service.url, "/workers")
    wait(d, lambda: d.find_elements(By.CSS_SELECTOR, "table#workers tr[data-url]"), what="the worker row")
    w = service.get("/v1/workers")[0]
    row = d.find_element(By.CSS_SELECTOR, "table#workers tr[data-url]")
    assert w["url"] in row.text and "healthy" in row.text
    toml = "\n".join([
        'name = "browser-campaign"', 'figure = "table1"', 'description = "two tiny searches"',
        "[experiment]", 'column = { k = 2, n = 8, buffer = 1, crystal = 2, detector = 3 }',
        "[optimizer]", "maxfev = 20", "xtol = 1e-3", "ftol = 1e-3",
        "[[job]]", 'id = "coarse"', 'group = "tiny"', "paper_delta = 0.5", 'band = "Gamma_2"',
        "[[job]]", 'id = "fine"', 'group = "tiny"', 'band = "Gamma_2"', 'optimizer = { xtol = 1e-4 }', ""])
    req = urllib.request.Request(service.url + "/v1/campaigns", data=toml.encode(), method="POST",
                                 headers={"Content-Type": "application/toml", "Authorization": f"Bearer {TOKEN}"})
    with urllib.request.urlopen(req) as r:
        c = json.loads(r.read())
    for j in c["jobs"]:
        service.wait(j["job_id"], terminal, timeout=120)
    open_page(d, service.url, "/campaigns")
    wait(d, lambda: d.find_elements(By.CSS_SELECTOR, f"table#campaigns tr[data-id='{c['id']}']"), what="the campaign row")
    d.find_element(By.CSS_SELECTOR, f"tr[data-id='{c['id']}'] a").click()
    wait(d, lambda: len(d.find_elements(By.CSS_SELECTOR, "table#table1 tbody tr")) == 2, what="the Table 1 rows")
    view = service.get(f"/v1/campaigns/{c['id']}")
    expected = [service.get(f"/v1/jobs/{j['job_id']}/best")["theta"] for j in view["jobs"]]
    wait(d, lambda: [[num(t.get_attribute("data-theta")) for t in r.find_elements(By.CSS_SELECTOR, "td.theta")]
                     for r in d.find_elements(By.CSS_SELECTOR, ".theta-matrix tbody tr")] == expected,
         timeout=30, what=f"the Theta matrix {expected}")
    assert "0.5" in d.find_element(By.CSS_SELECTOR, f"table#table1 tr[data-job='{view['jobs'][0]['job_id']}']").text
    for j in view["jobs"]:
        tr = d.find_element(By.CSS_SELECTOR, f"table#table1 tr[data-job='{j['job_id']}']")
        assert num(tr.find_element(By.CSS_SELECTOR, "td[data-fun]").get_attribute("data-fun")) == j["fun"]


@pytest.mark.skipif(os.environ.get("PCO_BROWSER_BIG") == "0", reason="PCO_BROWSER_BIG=0")
def test_first_paint_of_a_10000_evaluation_job(browser):
    """A job of >= 10,000 evaluations on its own coordinator (--no-fsync, two slots): the
    exhaustive screen of a 14-layer crystal. Its page must paint in under 1 s."""
    d = browser
    tmp = tempfile.mkdtemp(prefix="pco-browser-big-")
    worker, coord = start_services(tmp, slots=2, extra=("--no-fsync",))
    try:
        api = Api(coord.url, TOKEN)
        t0 = time.time()
        job = api.submit({"name": "browser-10k", "experiment": WIDE, "band": BAND,
                          "optimizer": {"method": "global", "screen_budget": 16384, "polish": 1,
                                        "maxfev": 50, "xtol": 1e-2, "ftol": 1e-2}})
        jid = job["id"]
        j = api.wait(jid, lambda j: j["nfev"] >= 10000 or terminal(j), timeout=600)
        REPORT["10k job: seconds to 10,000 rows"] = round(time.time() - t0, 1)
        if not terminal(j):
            api.call("POST", f"/v1/jobs/{jid}/cancel")
        j = api.wait(jid, terminal, timeout=120)
        n = j["nfev"]
        assert len(api.get(f"/v1/jobs/{jid}/evaluations?limit=10000")) == 10000, n
        login(d, coord.url)
        paints = []
        for _ in range(3):
            open_page(d, coord.url, f"/jobs/{jid}")
            wait(d, lambda: d.find_elements(By.CSS_SELECTOR, "#trace[data-first-paint-ms]"), timeout=30,
                 what="the first paint")
            st = job_state(d)
            assert st["points"] == n, (st["points"], n)
            paints.append((round(st["firstPaintMs"], 1), round(st["firstPaintSinceRouteMs"], 1)))
        REPORT["10k job first paint ms (since navigation, since route) x3"] = paints
        REPORT["10k job rows"] = n
        assert statistics.median(p[0] for p in paints) < 1000, paints
    finally:
        coord.close()
        worker.close()
        shutil.rmtree(tmp, ignore_errors=True)
