//! SIGKILL the coordinator process mid-search and restart it on the same database.

#![allow(clippy::unwrap_used)]

use std::time::Duration;

use e2e::{coordinator, job, result_bits, tiny, worker};

const LONG: Duration = Duration::from_secs(90);

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigkilled_coordinator_resumes_bit_identically_without_resimulating() {
    let spec = job("restart", tiny(), 60);
    let dir = tempfile::tempdir().unwrap();
    // The uninterrupted reference on a fresh database, with its own worker.
    let reference = {
        let w = worker(1, &[]);
        let c = coordinator(&dir.path().join("reference.db"), &["--worker", &w.url], &[]);
        let id = c.api.create_job(&spec).await;
        let done = c.api.wait_done(&id, LONG).await;
        assert_eq!(done["status"], "succeeded", "{done}");
        done["result"].clone()
    };
    let nfev = reference["nfev"].as_u64().expect("nfev");
    assert!(nfev > 20, "too short a search to interrupt: {reference}");

    // The interrupted run: a fresh worker, so that its counter is this run's alone.
    let w = worker(1, &[]);
    let db = dir.path().join("killed.db");
    let mut first = coordinator(&db, &["--worker", &w.url], &[]);
    let id = first.api.create_job(&spec).await;
    let seen = first.api.wait_evaluations(&id, 10, LONG).await;
    first.kill();
    assert!(seen < nfev, "the search finished before the kill");
    tokio::time::sleep(Duration::from_millis(300)).await;
    let sims_at_kill = w.api.simulations().await;

    let mut second = coordinator(&db, &["--worker", &w.url], &[]);
    let done = second.api.wait_done(&id, LONG).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(result_bits(&done["result"]), result_bits(&reference));
    let rows = second.api.evaluations(&id).await;
    assert_eq!(rows.len() as u64, nfev);
    let from_worker = rows.iter().filter(|r| r["source"] == "worker").count() as u64;
    let sims = w.api.simulations().await;
    // Each stored worker row was simulated once; at most one more simulation (the point in
    // flight at the kill, never stored) may have run again. A re-simulated stored point
    // would push the count past that.
    assert!(
        sims == from_worker || sims == from_worker + 1,
        "{sims} simulations for {from_worker} stored worker rows"
    );
    // After the restart the worker simulated only rows not stored before the kill.
    let after = sims - sims_at_kill;
    assert!(
        after <= nfev - seen + 1,
        "{after} simulations after the restart, but {seen} of {nfev} rows were stored before"
    );
    assert_eq!(second.term(), Some(0), "graceful exit on SIGTERM");
}
