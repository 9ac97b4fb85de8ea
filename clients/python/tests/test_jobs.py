"""Jobs against a real coordinator and worker: submit, wait, evaluations, cancel and
resume, reports, errors."""

from __future__ import annotations

import json
import math
import time

import pytest
import requests

import pco
from conftest import BAND, slow_experiment, tiny_experiment, tiny_job, unique


def seqs(rows):
    return [r["seq"] for r in rows]


def test_submit_returns_the_job_and_wait_returns_it_finished(client):
    name = unique("submit")
    job = client.submit(tiny_job(name, maxfev=10))
    assert job["name"] == name
    assert job["status"] in ("queued", "running")
    assert isinstance(job["id"], str) and job["id"]
    final = client.wait(job["id"], progress=False, timeout=180)
    assert final["id"] == job["id"]
    assert final["status"] == "succeeded", final
    assert final["result"] is not None and final["result"]["nfev"] == final["nfev"]
    assert client.job(job) == client.job(job["id"]) == final


def test_evaluations_are_every_row_from_seq_0_without_gaps(client, done_job):
    rows = client.evaluations(done_job)
    assert done_job["nfev"] > 3
    assert len(rows) == done_job["nfev"]
    assert seqs(rows) == list(range(done_job["nfev"]))
    fields = {"seq", "x", "densities", "band_energy", "value", "source", "worker",
              "elapsed_s", "created_at"}
    assert fields <= set(rows[0])
    assert all(len(r["x"]) == 2 and len(r["densities"]) == 2 for r in rows)
    # `best` is the best point evaluated; `result` is SciPy's (stopped by maxfev in a line
    # search it keeps the iterate, which may be worse than a point tried since), one of
    # the rows.
    best = min(rows, key=lambda r: r["value"])
    assert done_job["best"]["fun"] == best["value"]
    assert done_job["best"]["x"] == best["x"]
    result = done_job["result"]
    assert [r["value"] for r in rows if r["x"] == result["x"]][:1] == [result["fun"]]


@pytest.mark.parametrize("page_size", [1, 2, 3, 5])
def test_evaluations_paged_in_small_pages_are_the_same_rows(client, done_job, page_size):
    # Pages that divide nfev exactly end on a full page, then an empty one; others end
    # short: both must stop, and neither may skip row 0 or repeat a row.
    assert client.evaluations(done_job, page_size=page_size) == client.evaluations(done_job)


def test_evaluations_after_a_seq(client, done_job):
    rows = client.evaluations(done_job, after=2, page_size=2)
    assert seqs(rows) == list(range(3, done_job["nfev"]))
    assert client.evaluations(done_job, after=done_job["nfev"] - 1) == []


def test_the_servers_after_is_exclusive_so_the_first_page_has_none(stack, done_job):
    # What the client's paging relies on: `after=0` skips row 0.
    url = f"{stack.url}/v1/jobs/{done_job['id']}/evaluations"
    assert requests.get(url, timeout=30).json()[0]["seq"] == 0
    assert requests.get(url, params={"after": 0}, timeout=30).json()[0]["seq"] == 1


def test_a_page_size_over_the_servers_cap_is_refused_before_asking(client, done_job):
    with pytest.raises(ValueError):
        client.evaluations(done_job, page_size=10_001)


def test_submit_a_toml_job_file(client, tmp_path):
    name = unique("toml")
    path = tmp_path / "job.toml"
    path.write_text(f"""
name = "{name}"

[experiment]
column = {{ k = 2, n = 8, buffer = 1, crystal = 2, detector = 3 }}
wave = "P"

[band]
omega = [0.0, 2.0]
mu_over_pi = [0.2, 0.4]

[optimizer]
method = "powell"
maxfev = 8
xtol = 1e-3
""")
    job = client.submit(path)
    assert job["name"] == name
    assert client.wait(job, progress=False, timeout=180)["status"] == "succeeded"
    # The same file given as a string path, and as JSON, is the same request.
    again = client.submit(str(path))
    assert again["id"] != job["id"] and again["name"] == name
    client.wait(again, progress=False, timeout=180)


def test_submit_a_json_job_file(client, tmp_path):
    name = unique("json")
    path = tmp_path / "job.json"
    path.write_text(json.dumps(tiny_job(name, maxfev=6)))
    job = client.submit(path)
    assert job["name"] == name
    assert client.wait(job, progress=False, timeout=180)["status"] == "succeeded"


def test_a_campaign_file_given_to_submit_is_refused_naming_submit_campaign(client, tmp_path):
    path = tmp_path / "c.toml"
    path.write_text('name = "x"\n[[job]]\nid = "a"\nband = "Gamma_2"\n')
    with pytest.raises(ValueError, match="submit_campaign"):
        client.submit(path)
    with pytest.raises(ValueError, match=r"\.json or \.toml"):
        client.submit(tmp_path / "job.yaml")


def test_wait_prints_a_progress_line_on_stderr(client, capsys):
    job = client.submit(tiny_job(unique("progress"), maxfev=8))
    final = client.wait(job, timeout=180)
    err = capsys.readouterr().err
    last = err.strip().splitlines()[-1]
    assert "succeeded" in last and f"nfev {final['nfev']}" in last, err
    assert f"best {final['best']['fun']:.6g}" in last, err


def test_wait_without_progress_prints_nothing(client, capsys, done_job):
    client.wait(done_job, progress=False)
    assert capsys.readouterr().err == ""


def test_wait_times_out_with_the_job_as_last_seen(client):
    job = client.submit(tiny_job(unique("timeout"), maxfev=400,
                                 experiment=slow_experiment(confining_stress=1.1e5)))
    try:
        t0 = time.monotonic()
        with pytest.raises(pco.WaitTimeout) as e:
            client.wait(job, progress=False, timeout=0.5, interval=0.1)
        assert time.monotonic() - t0 < 5
        assert e.value.job["id"] == job["id"]
        assert e.value.job["status"] in ("queued", "running")
        assert isinstance(e.value, TimeoutError)
    finally:
        client.cancel(job)


def test_cancel_then_resume_continues_from_the_stored_evaluations(client):
    job = client.submit(tiny_job(unique("cancel"), maxfev=30,
                                 experiment=slow_experiment(confining_stress=1.2e5)))
    deadline = time.monotonic() + 120
    while client.job(job)["nfev"] < 2:
        assert time.monotonic() < deadline, "the job never got two evaluations"
        time.sleep(0.05)
    cancelled = client.cancel(job)
    assert cancelled["status"] == "cancelled"
    # wait returns a cancelled job, it does not raise
    assert client.wait(job, progress=False, timeout=5)["status"] == "cancelled"
    before = client.evaluations(job)
    assert len(before) == cancelled["nfev"] >= 2
    with pytest.raises(pco.Conflict) as e:
        client.cancel(job)
    assert e.value.status == 409 and e.value.code == "conflict"

    resumed = client.resume(job)
    assert resumed["id"] == job["id"] and resumed["status"] in ("queued", "running")
    with pytest.raises(pco.Conflict):
        client.resume(job)  # running again: not failed or cancelled
    final = client.wait(job, progress=False, timeout=240)
    assert final["status"] == "succeeded", final
    after = client.evaluations(job)
    assert len(after) == final["nfev"] > len(before)
    assert seqs(after) == list(range(final["nfev"]))
    # The rows stored before the cancel are kept as they were.
    assert after[:len(before)] == before


def test_cancel_of_a_finished_job_is_a_conflict(client, done_job):
    with pytest.raises(pco.Conflict) as e:
        client.cancel(done_job)
    assert e.value.code == "conflict" and e.value.message
    with pytest.raises(pco.Conflict):
        client.resume(done_job)


def test_unknown_job_is_not_found(client):
    for call in (client.job, client.evaluations, client.cancel, client.resume,
                 lambda j: client.report(j, "unused-folder")):
        with pytest.raises(pco.NotFound) as e:
            call("no-such-job")
        assert e.value.status == 404
        assert e.value.code == "not_found"
        assert isinstance(e.value, pco.ApiError) and isinstance(e.value, pco.ClientError)
        assert "no-such-job" in e.value.message


def test_bad_input_is_a_bad_request_with_the_servers_message(client, stack):
    raw = requests.post(f"{stack.url}/v1/jobs", json={"band": 1}, timeout=30)
    assert raw.status_code == 400
    expected = raw.json()["error"]
    with pytest.raises(pco.BadRequest) as e:
        client.submit({"band": 1})
    assert (e.value.status, e.value.code, e.value.message) == (
        400, expected["code"], expected["message"])
    assert e.value.code == "invalid_request"
    assert e.value.message.startswith("band")
    assert str(e.value) == f"400 invalid_request: {expected['message']}"


def test_an_invalid_experiment_has_its_own_code(client):
    bad = tiny_job(unique("bad"))
    bad["experiment"]["column"]["detector"] = 4  # buffer + crystal + detector != n - 2
    with pytest.raises(pco.BadRequest) as e:
        client.submit(bad)
    assert e.value.code == "invalid_experiment"
    assert "column" in e.value.message


def test_an_unknown_field_is_refused(client):
    job = tiny_job(unique("typo"))
    job["optimiser"] = job.pop("optimizer")
    with pytest.raises(pco.BadRequest) as e:
        client.submit(job)
    assert "optimiser" in e.value.message


def test_jobs_lists_newest_first(client, done_job):
    a = client.submit(tiny_job(unique("list-a"), maxfev=4))
    b = client.submit(tiny_job(unique("list-b"), maxfev=4))
    listed = client.jobs()
    ids = [j["id"] for j in listed]
    assert {a["id"], b["id"], done_job["id"]} <= set(ids)
    assert ids.index(b["id"]) < ids.index(a["id"]) < ids.index(done_job["id"])
    created = [j["created_at"] for j in listed]
    assert created == sorted(created, reverse=True)
    assert len(client.jobs(limit=2)) == 2
    client.wait(a, progress=False, timeout=180)
    client.wait(b, progress=False, timeout=180)


def test_report_extracts_result_and_evaluations(client, done_job, tmp_path):
    folder = client.report(done_job, tmp_path / "report")
    assert folder == tmp_path / "report"
    result = json.loads((folder / "result.json").read_text())
    assert json.dumps(result)  # parsed
    lines = (folder / "evaluations.csv").read_text().strip().splitlines()
    assert len(lines) == done_job["nfev"] + 1  # header + one row per evaluation
    assert lines[0].startswith("seq,")
    assert (folder / "README.md").is_file()
    # Every extracted path is inside the folder.
    for p in folder.rglob("*"):
        assert folder in p.resolve().parents


def test_campaign_submitted_as_toml(client, tmp_path):
    name = unique("campaign")
    path = tmp_path / "campaign.toml"
    path.write_text(f"""
name = "{name}"
description = "pco client test"

[experiment]
column = {{ k = 2, n = 8, buffer = 1 }}

[optimizer]
maxfev = 6
xtol = 1e-3

[[job]]
id = "g2"
band = {{ omega = [0.0, 2.0], mu_over_pi = [0.2, 0.4] }}
experiment = {{ column = {{ crystal = 2, detector = 3 }}, confining_stress = 1.3e5 }}

[[fixed]]
id = "homogeneous"
experiment = {{ column = {{ crystal = 2, detector = 3 }} }}
""")
    campaign = client.submit_campaign(path)
    assert campaign["name"] == name
    assert [j["entry"] for j in campaign["jobs"]] == ["g2"]
    assert [f["entry"] for f in campaign["fixed"]] == ["homogeneous"]
    job_id = campaign["jobs"][0]["job_id"]
    assert client.wait(job_id, progress=False, timeout=180)["status"] == "succeeded"
    assert client.job(job_id)["name"] == "g2"
    # The same name again is the same campaign, and its job the same job.
    again = client.submit_campaign(path)
    assert again["id"] == campaign["id"]
    assert again["jobs"][0]["job_id"] == job_id
    assert client.campaign(campaign["id"])["id"] == campaign["id"]
    assert campaign["id"] in [c["id"] for c in client.campaigns()]
    folder = client.campaign_report(campaign, tmp_path / "campaign-report")
    assert (folder / "README.md").is_file()


def test_a_bad_campaign_is_refused_naming_the_entry(client, tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(f'name = "{unique("bad-campaign")}"\n[[job]]\nid = "P-G9"\nband = "Gamma_9"\n')
    with pytest.raises(pco.BadRequest) as e:
        client.submit_campaign(path)
    assert "P-G9" in e.value.message and "Gamma_9" in e.value.message


def test_jobs_filtered_by_status_and_name(client, done_job):
    running = client.submit(tiny_job(unique("filter-running"), maxfev=400,
                                     experiment=slow_experiment(confining_stress=1.4e5)))
    try:
        succeeded = client.jobs(status="succeeded")
        assert done_job["id"] in [j["id"] for j in succeeded]
        assert succeeded and all(j["status"] == "succeeded" for j in succeeded)
        assert running["id"] not in [j["id"] for j in succeeded]
        named = client.jobs(name=done_job["name"])
        assert [j["id"] for j in named] == [done_job["id"]]
        assert client.jobs(name=unique("nobody")) == []
    finally:
        client.cancel(running)
    assert running["id"] in [j["id"] for j in client.jobs(status="cancelled")]


def test_jobs_follow_the_next_cursor_across_pages(client, stack):
    name = unique("paged")
    made = [client.submit(tiny_job(name, maxfev=3)) for _ in range(5)]
    for j in made:
        client.wait(j, progress=False, timeout=180)
    newest_first = [j["id"] for j in reversed(made)]
    # Two per page: three requests, the last without a cursor header.
    assert [j["id"] for j in client.jobs(name=name, page_size=2)] == newest_first
    assert [j["id"] for j in client.jobs(name=name, limit=3, page_size=2)] == newest_first[:3]
    raw = requests.get(f"{stack.url}/v1/jobs", params={"name": name, "limit": 2}, timeout=30)
    assert len(raw.json()) == 2 and raw.headers.get("x-next-cursor")
    last = requests.get(f"{stack.url}/v1/jobs", params={"name": name, "limit": 5}, timeout=30)
    assert len(last.json()) == 5 and "x-next-cursor" not in last.headers


def test_an_unknown_status_filter_is_a_bad_request(client):
    with pytest.raises(pco.BadRequest) as e:
        client.jobs(status="finished")
    assert e.value.message.startswith("status:") and "succeeded" in e.value.message


def test_list_limits_are_checked_and_clamped(client, done_job):
    with pytest.raises(ValueError):
        client.jobs(page_size=1001)
    with pytest.raises(ValueError):
        client.jobs(page_size=0)
    assert client.jobs(limit=0) == []
    # A limit over the server's page cap is asked for in pages of at most 1000.
    assert done_job["id"] in [j["id"] for j in client.jobs(limit=5000)]


def test_campaigns_filtered_and_paged(client, tmp_path):
    name = unique("camp-list")
    ids = []
    for i in range(3):
        path = tmp_path / f"c{i}.toml"
        path.write_text(f"""
name = "{name}-{i}"
[[fixed]]
id = "h"
experiment = {{ column = {{ k = 2, n = 8, buffer = 1, crystal = 2, detector = 3 }} }}
""")
        ids.append(client.submit_campaign(path)["id"])
    assert [c["id"] for c in client.campaigns(name=name, page_size=2)] == ids[::-1]
    assert [c["id"] for c in client.campaigns(name=name, limit=1)] == ids[-1:]
    with pytest.raises(pco.BadRequest):
        client.campaigns(status="queued")


def test_a_plain_job_file_given_to_submit_campaign_is_refused_naming_submit(client, tmp_path):
    from conftest import ROOT
    with pytest.raises(ValueError, match="Client.submit"):
        client.submit_campaign(ROOT / "examples" / "quick.toml")
    empty = tmp_path / "empty.toml"
    empty.write_text(f'name = "{unique("empty")}"\n[experiment]\nwave = "S"\n')
    with pytest.raises(ValueError, match="no \\[\\[job\\]\\]"):
        client.submit_campaign(empty)
    assert all(c["name"] != "quick" for c in client.campaigns())


def test_a_campaign_toml_syntax_error_is_the_servers_to_name(client, tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text('name = "broken"\n[[job]\n')
    with pytest.raises(pco.BadRequest) as e:
        client.submit_campaign(path)
    assert e.value.code == "invalid_request" and "line 2" in e.value.message


def test_best_is_the_jobs_best_row_with_its_stripes(client, done_job):
    best = client.best(done_job)
    assert best["fun"] == done_job["best"]["fun"]
    assert best["x"] == done_job["best"]["x"]
    assert len(best["stripes"]) == len(best["theta"]) == 5
    # Gamma_2 is the job's band: its stripe over the baseline is the normalised value.
    assert best["stripes"][1] / done_job["baseline"] == pytest.approx(best["fun"], rel=1e-12)
