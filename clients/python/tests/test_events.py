"""`events`: the job's server-sent events (`GET /v1/jobs/{id}/events`)."""

from __future__ import annotations

import pytest

from conftest import slow_experiment, tiny_job, unique


def test_events_of_a_finished_job_are_its_status_then_every_row(client, done_job):
    events = list(client.events(done_job, read_timeout=30))
    assert events[0].event == "status" and events[0].id is None
    assert events[0].data == client.job(done_job)
    rows = [e for e in events[1:]]
    assert all(e.event == "evaluation" for e in rows)
    assert [e.id for e in rows] == [str(i) for i in range(done_job["nfev"])]
    assert [e.data for e in rows] == client.evaluations(done_job, stripes=False)


def test_events_continue_after_the_last_event_id(client, done_job):
    events = list(client.events(done_job, last_event_id=4, read_timeout=30))
    assert events[0].event == "status"
    assert [e.data["seq"] for e in events[1:]] == list(range(5, done_job["nfev"]))


def test_events_follow_a_running_job_to_its_end(client):
    job = client.submit(tiny_job(unique("events"), maxfev=10,
                                 experiment=slow_experiment(confining_stress=1.5e5)))
    events = list(client.events(job, read_timeout=60))
    statuses = [e.data["status"] for e in events if e.event == "status"]
    assert statuses[0] in ("queued", "running") and statuses[-1] == "succeeded"
    final = client.job(job)
    rows = [e.data for e in events if e.event == "evaluation"]
    assert [r["seq"] for r in rows] == list(range(final["nfev"]))
    assert rows == client.evaluations(job, stripes=False)


def test_events_without_until_done_keep_following(client, done_job):
    # The server keeps the stream open after the last row: only a read timeout ends it.
    import requests
    seen = []
    with pytest.raises(requests.ConnectionError):  # requests' read timeout while streaming
        for ev in client.events(done_job, until_done=False, read_timeout=1.0):
            seen.append(ev)
    assert len(seen) == 1 + done_job["nfev"]


def test_a_bad_last_event_id_is_a_bad_request(client, done_job):
    import pco
    with pytest.raises(pco.BadRequest) as e:
        next(client.events(done_job, last_event_id="seven"))
    assert e.value.message.startswith("Last-Event-ID:")
