"""Fuzzes the worker and the coordinator from their /openapi.json with schemathesis.

Both services run as real processes on 127.0.0.1:0 with tokens configured; schemathesis runs
its examples, coverage and fuzzing phases with every check, a bounded number of examples per
operation and a fixed seed. A run fails on any 5xx, any response the document does not
describe, any schema-invalid request accepted, any schema-valid one refused (beyond the
rules JSON Schema cannot state, see RULES_BEYOND_SCHEMA), any token ignored. Afterwards the coordinator's jobs,
campaigns and workers are compared with what the fuzzer was told was created (its HAR
record): a row no 2xx answer announced is junk left by an invalid request, and fails the run.
"""

import argparse
import json
import os
import shutil
import sqlite3
import subprocess
import sys
import tempfile
import urllib.request

BIN = os.environ.get("PCO_BIN_DIR", "target/release")

TOKEN, REGISTER, WORKER = "fuzz-api", "fuzz-register", "fuzz-worker"

# Bodies that are schema-valid may still break rules JSON Schema cannot state: a band's
# min < max, a column's buffer + crystal + detector = n - 2, one density per crystal layer,
# an experiment's cost under the worker's caps, a campaign's TOML, a worker URL's form; and
# a list's cursor must be one the server gave, its status one of the jobs' or the
# campaigns' (SPEC.md and API.md state them; the 400 or 413 names the field and the rule).
# On the operations taking such input, positive_data_acceptance also takes 400 and 413;
# everywhere else it holds as schemathesis defines it.
RULES_BEYOND_SCHEMA = "^(POST /v1/(jobs|campaigns|workers|evaluate)|GET /v1/(jobs|campaigns))$"


def start(cmd, env):
    """Starts a service, returns (process, base URL) from its `listening on` line."""
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, env={**os.environ, **env}, text=True)
    line = proc.stdout.readline()
    if not line.startswith("listening on "):
        proc.kill()
        sys.exit(f"{cmd[0]} did not start: {line!r}")
    return proc, line.split()[-1]


def get(url, token):
    req = urllib.request.Request(url, headers={"Authorization": f"Bearer {token}"})
    with urllib.request.urlopen(req, timeout=30) as r:
        return json.loads(r.read()), r.headers


def post(url, token, body, content_type):
    req = urllib.request.Request(url, data=body.encode(), method="POST", headers={
        "Authorization": f"Bearer {token}", "Content-Type": content_type})
    with urllib.request.urlopen(req, timeout=30) as r:
        return json.loads(r.read())


TINY = {"column": {"k": 2, "n": 8, "buffer": 1, "crystal": 2, "detector": 3}}

CAMPAIGN = "\n".join([
    'name = "fuzz-campaign"', 'figure = "table1"', 'description = "one tiny search"',
    "[experiment]", "column = { k = 2, n = 8, buffer = 1, crystal = 2, detector = 3 }",
    "[optimizer]", "maxfev = 4",
    "[[job]]", 'id = "tiny"', 'group = "tiny"', 'band = "Gamma_2"', ""])

# The path parameters the fuzzer cannot guess: a job and a campaign made before it runs,
# and an asset that exists, so those operations reach more than their 404.
CONFIG = """
# A job's event stream stays open while the job may still change (a finished job can be
# resumed); read its first events, then move on.
max-stream-events = 3

[[operations]]
include-path-regex = "^/v1/jobs/[{]id[}]"
parameters = { "path.id" = "${PCO_FUZZ_JOB}" }

[[operations]]
include-path-regex = "^/v1/campaigns/[{]id[}]"
parameters = { "path.id" = "${PCO_FUZZ_CAMPAIGN}" }

[[operations]]
include-name = "GET /assets/{name}"
parameters = { "path.name" = "app.js" }

[[operations]]
include-name-regex = "@RULES@"
checks.positive_data_acceptance.expected-statuses = [
    "2xx", "400", "401", "404", "409", "413", "429", "5xx",
]
""".replace("@RULES@", RULES_BEYOND_SCHEMA)


def schemathesis(document, token, har, args, config, extra=()):
    cmd = [
        "st", "--config-file", config, "run", document,
        "-H", f"Authorization: Bearer {token}",
        "--checks", "all",
        "--phases", "examples,coverage,fuzzing",
        "--max-examples", str(args.max_examples),
        "--seed", str(args.seed),
        "--workers", "1",
        "--request-timeout", "30",
        "--no-color",
        "--report", "har", "--report-har-path", har,
        *extra,
    ]
    print("+", " ".join(cmd), flush=True)
    return subprocess.run(cmd).returncode


def har_entries(path):
    with open(path) as f:
        return json.load(f)["log"]["entries"]


def created(entries, method, path_suffix):
    """Bodies of the 2xx answers to `method` on URLs ending in `path_suffix`."""
    out = []
    for e in entries:
        req, resp = e["request"], e["response"]
        if req["method"] != method or not req["url"].split("?")[0].endswith(path_suffix):
            continue
        if 200 <= resp["status"] < 300:
            text = resp.get("content", {}).get("text") or "null"
            out.append((req, json.loads(text)))
    return out


def all_pages(base, path):
    items, cursor = [], None
    while True:
        url = f"{base}{path}?limit=1000" + (f"&cursor={cursor}" if cursor else "")
        page, headers = get(url, TOKEN)
        items += page
        cursor = headers.get("x-next-cursor")
        if not cursor:
            return items


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--max-examples", type=int, default=15)
    p.add_argument("--seed", type=int, default=20261218)
    args = p.parse_args()
    tmp = tempfile.mkdtemp(prefix="pco-fuzz-")
    procs = []
    failures = []
    try:
        # Small caps: schema-valid experiments are refused (413) or stopped (504) quickly
        # rather than simulated for minutes.
        worker, wurl = start(
            [f"{BIN}/worker", "serve", "--listen", "127.0.0.1:0", "--slots", "2",
             "--threads-per-slot", "1", "--max-work", "20000000", "--max-eval-s", "5",
             "--max-particles", "2000"],
            {"PCO_WORKER_TOKEN": WORKER, "RUST_LOG": "error"})
        procs.append(worker)
        db = os.path.join(tmp, "c.db")
        coord, curl = start(
            [f"{BIN}/coordinator", "serve", "--listen", "127.0.0.1:0", "--db", db,
             "--worker", wurl, "--attempts", "1"],
            {"PCO_TOKEN": TOKEN, "PCO_REGISTER_TOKEN": REGISTER,
             "PCO_WORKER_TOKEN": WORKER, "RUST_LOG": "error"})
        procs.append(coord)
        # What exists before the fuzzer runs (and is therefore no junk).
        seeded_job = post(f"{curl}/v1/jobs", TOKEN, json.dumps({
            "name": "fuzz-seed", "experiment": TINY,
            "band": {"omega": [0.0, 2.0], "mu_over_pi": [0.2, 0.4]},
            "optimizer": {"maxfev": 4}}), "application/json")
        seeded_campaign = post(f"{curl}/v1/campaigns", TOKEN, CAMPAIGN, "application/toml")
        config = os.path.join(tmp, "schemathesis.toml")
        with open(config, "w") as f:
            f.write(CONFIG)
        os.environ["PCO_FUZZ_JOB"] = seeded_job["id"]
        os.environ["PCO_FUZZ_CAMPAIGN"] = seeded_campaign["id"]

        runs = [
            ("worker", f"{wurl}/openapi.json", WORKER, os.path.join(tmp, "worker.har"), ()),
            ("coordinator", f"{curl}/openapi.json", TOKEN, os.path.join(tmp, "coord.har"),
             ("--exclude-name", "POST /v1/workers")),
            # Registration takes its own credential and nothing else.
            ("registration", f"{curl}/openapi.json", REGISTER, os.path.join(tmp, "reg.har"),
             ("--include-name", "POST /v1/workers")),
        ]
        for name, doc, token, har, extra in runs:
            if schemathesis(doc, token, har, args, config, extra) != 0:
                failures.append(f"schemathesis found failures on the {name}")

        # Junk: every stored job, campaign and worker was announced by a 2xx answer.
        coord_entries = har_entries(runs[1][3])
        job_ids = {body["id"] for _, body in created(coord_entries, "POST", "/v1/jobs")}
        job_ids.add(seeded_job["id"])
        campaigns = created(coord_entries, "POST", "/v1/campaigns") + [(None, seeded_campaign)]
        campaign_ids = {body["id"] for _, body in campaigns}
        for _, body in campaigns:
            job_ids |= {j["job_id"] for j in body.get("jobs", [])}
        registered = {json.loads(req["postData"]["text"])["url"].rstrip("/")
                      for req, _ in created(har_entries(runs[2][3]), "POST", "/v1/workers")}
        stored_jobs = {j["id"] for j in all_pages(curl, "/v1/jobs")}
        stored_campaigns = {c["id"] for c in all_pages(curl, "/v1/campaigns")}
        # Campaign jobs are listed by /v1/jobs too; those of campaigns the fuzzer saw made
        # count as announced.
        for cid in stored_campaigns & campaign_ids:
            view, _ = get(f"{curl}/v1/campaigns/{cid}", TOKEN)
            job_ids |= {j["job_id"] for j in view.get("jobs", [])}
        workers, _ = get(f"{curl}/v1/workers", TOKEN)
        stored_workers = {w["url"] for w in workers}
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True) as conn:
            rows = {r[0] for r in conn.execute("SELECT id FROM jobs")}
            orphans = conn.execute(
                "SELECT COUNT(*) FROM evaluations WHERE job_id NOT IN (SELECT id FROM jobs)"
            ).fetchone()[0]
        junk = {
            "jobs": sorted(stored_jobs - job_ids),
            "job rows": sorted(rows - job_ids),
            "campaigns": sorted(stored_campaigns - campaign_ids),
            "workers": sorted(stored_workers - registered - {wurl}),
        }
        print(f"announced: {len(job_ids)} jobs, {len(campaign_ids)} campaigns, "
              f"{len(registered)} registrations; stored: {len(rows)} jobs, "
              f"{len(stored_campaigns)} campaigns, {len(stored_workers)} workers, "
              f"{orphans} orphan evaluations")
        for what, ids in junk.items():
            if ids:
                failures.append(f"junk {what}: {ids[:5]} ({len(ids)})")
        if orphans:
            failures.append(f"{orphans} evaluations of no job")
        for proc, name in ((worker, "worker"), (coord, "coordinator")):
            if proc.poll() is not None:
                failures.append(f"the {name} exited during the run ({proc.returncode})")
    finally:
        for proc in procs:
            proc.terminate()
        for proc in procs:
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
        shutil.rmtree(tmp, ignore_errors=True)
    if failures:
        print("FUZZ FAILED:\n  " + "\n  ".join(failures))
        sys.exit(1)
    print("fuzz: no failures")


if __name__ == "__main__":
    main()
