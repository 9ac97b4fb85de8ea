//! Faulty workers: killed mid-evaluation, hanging, answering 500 or garbage; and an empty
//! pool, which the coordinator waits out (deploy/README.md, "Every worker is gone").

#![allow(clippy::unwrap_used)]

use std::time::{Duration, Instant};

use e2e::{coordinator, job, slow, wait_until, worker, FakeWorker, Fault};
use serde_json::json;

const LONG: Duration = Duration::from_secs(90);

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn job_completes_past_killed_hanging_500_and_garbage_workers() {
    let dir = tempfile::tempdir().unwrap();
    let healthy = worker(1, &[]);
    let mut doomed = worker(1, &[]);
    let hang = FakeWorker::start(Fault::Hang);
    let internal = FakeWorker::start(Fault::Internal);
    let garbage = FakeWorker::start(Fault::Garbage);
    let urls = [
        &doomed.url,
        &hang.url,
        &internal.url,
        &garbage.url,
        &healthy.url,
    ];
    let mut args = vec![
        "--eval-timeout",
        "1",
        "--attempts",
        "5",
        "--health-interval",
        "0.5",
    ];
    for u in urls {
        args.extend(["--worker", u.as_str()]);
    }
    let c = coordinator(&dir.path().join("c.db"), &args, &[]);
    let id = c.api.create_job(&job("faults", slow(), 10)).await;
    // Kill the doomed worker's process while it has an evaluation in flight.
    wait_until("the doomed worker to get work", LONG, || async {
        c.api
            .workers()
            .await
            .iter()
            .any(|w| w["url"] == json!(doomed.url) && w["in_flight"].as_u64() >= Some(1))
    })
    .await;
    doomed.kill();
    let done = c.api.wait_done(&id, LONG).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let rows = c.api.evaluations(&id).await;
    assert_eq!(
        rows.len() as u64,
        done["result"]["nfev"].as_u64().expect("nfev")
    );
    // Only real workers' answers were stored.
    for r in rows.iter().filter(|r| r["source"] == "worker") {
        assert!(
            r["worker"] == json!(healthy.url) || r["worker"] == json!(doomed.url),
            "{r}"
        );
    }
    // Every fault was actually hit.
    assert!(hang.evaluations() >= 1, "the hanging worker got no work");
    assert!(internal.evaluations() >= 1, "the 500 worker got no work");
    assert!(garbage.evaluations() >= 1, "the garbage worker got no work");
    let ws = c.api.workers().await;
    for u in [&doomed.url, &hang.url, &internal.url, &garbage.url] {
        let w = ws.iter().find(|w| w["url"] == json!(u)).expect("listed");
        assert!(w["failures"].as_u64() >= Some(1), "{w}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn with_every_worker_gone_the_job_waits_and_resumes_on_a_new_one() {
    let dir = tempfile::tempdir().unwrap();
    let c = coordinator(
        &dir.path().join("c.db"),
        // Registered workers taken as trusted: this test is about an empty pool, not about
        // checking values (which needs a second worker: tests/tests/forgery.rs).
        &[
            "--worker-expiry",
            "1.5",
            "--eval-timeout",
            "5",
            "--trust-registered",
        ],
        &[],
    );
    let register = ["--coordinator", c.url.as_str(), "--heartbeat-s", "0.3"];
    let mut first = worker(1, &register);
    wait_until("the worker to register", LONG, || async {
        !c.api.workers().await.is_empty()
    })
    .await;
    let id = c.api.create_job(&job("gone", slow(), 12)).await;
    c.api.wait_evaluations(&id, 2, LONG).await;
    first.kill();
    // Past the expiry the pool is empty; the job neither fails nor progresses.
    wait_until("the killed worker to leave the pool", LONG, || async {
        c.api
            .workers()
            .await
            .iter()
            .all(|w| w["healthy"] == json!(false) || w["url"] != json!(first.url))
    })
    .await;
    tokio::time::sleep(Duration::from_millis(500)).await;
    let stalled = c.api.job(&id).await;
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(2) {
        let now = c.api.job(&id).await;
        assert_eq!(now["status"], "running", "{now}");
        assert_eq!(
            now["nfev"], stalled["nfev"],
            "progress without a worker: {now}"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    // A worker returns (a new process, registering itself): the job completes.
    let second = worker(1, &register);
    let done = c.api.wait_done(&id, LONG).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let rows = c.api.evaluations(&id).await;
    assert_eq!(
        rows.len() as u64,
        done["result"]["nfev"].as_u64().expect("nfev")
    );
    assert!(rows.iter().any(|r| r["worker"] == json!(second.url)));
    assert_eq!(rows.last().expect("rows")["worker"], json!(second.url));
}
