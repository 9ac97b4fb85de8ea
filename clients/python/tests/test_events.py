"""`events`: the job's server-sent events (`GET /v1/jobs/{id}/events`)."""

from __future__ import annotations

import pytest

from conftest import tiny_job, unique

EVENTS_MISSING = "GET /v1/jobs/{id}/events is not on main yet"


@pytest.mark.skip(reason=EVENTS_MISSING)
def test_events_of_a_finished_job_replay_every_evaluation_then_its_status(client, done_job):
    evaluations, statuses = [], []
    for ev in client.events(done_job, read_timeout=30):
        if ev.event == "evaluation":
            evaluations.append(ev)
        elif ev.event == "status":
            statuses.append(ev.data)
            if ev.data["status"] in ("succeeded", "failed", "cancelled"):
                break
    assert [e.data["seq"] for e in evaluations] == list(range(done_job["nfev"]))
    assert [e.id for e in evaluations] == [str(i) for i in range(done_job["nfev"])]
    assert evaluations[0].data == client.evaluations(done_job)[0]
    assert statuses[-1]["status"] == "succeeded"


@pytest.mark.skip(reason=EVENTS_MISSING)
def test_events_continue_after_the_last_event_id(client, done_job):
    seqs = []
    for ev in client.events(done_job, last_event_id=4, read_timeout=30):
        if ev.event == "evaluation":
            seqs.append(ev.data["seq"])
        elif ev.event == "status" and ev.data["status"] == "succeeded":
            break
    assert seqs == list(range(5, done_job["nfev"]))


@pytest.mark.skip(reason=EVENTS_MISSING)
def test_events_follow_a_running_job_to_its_end(client):
    job = client.submit(tiny_job(unique("events"), maxfev=10))
    seen = []
    for ev in client.events(job, read_timeout=60):
        if ev.event == "evaluation":
            seen.append(ev.data["seq"])
        elif ev.event == "status" and ev.data["status"] in ("succeeded", "failed", "cancelled"):
            final = ev.data
            break
    assert final["status"] == "succeeded"
    assert seen == list(range(final["nfev"]))
