//! Load: 20 jobs submitted at once on the tiny column, two workers of two slots each.

#![allow(clippy::unwrap_used)]

use std::time::{Duration, Instant};

use e2e::{band, coordinator, tiny, wait_until, worker};
use serde_json::json;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn twenty_jobs_at_once_all_complete_on_a_busy_pool() {
    let dir = tempfile::tempdir().unwrap();
    let c = coordinator(&dir.path().join("c.db"), &[], &[]);
    let register = ["--coordinator", c.url.as_str(), "--heartbeat-s", "0.5"];
    let _w1 = worker(2, &register);
    let _w2 = worker(2, &register);
    wait_until(
        "both workers to register",
        Duration::from_secs(30),
        || async { c.api.workers().await.len() == 2 },
    )
    .await;
    // Distinct starts, so that the jobs do not just share cached points.
    let submits = (0..20).map(|i| {
        let api = c.api.clone();
        tokio::spawn(async move {
            let x0 = [0.6 + 0.05 * f64::from(i), 1.0 + 0.03 * f64::from(i)];
            let body = json!({"name": format!("load-{i}"), "experiment": tiny(), "band": band(),
                "optimizer": {"maxfev": 15, "xtol": 1e-2, "ftol": 1e-2, "x0": x0}});
            api.create_job(&body).await
        })
    });
    let mut ids = vec![];
    for s in submits.collect::<Vec<_>>() {
        ids.push(s.await.expect("submit"));
    }
    let mut unique = ids.clone();
    unique.sort();
    unique.dedup();
    assert_eq!(unique.len(), 20, "duplicate ids");
    // Watch the pool while the jobs run.
    let t0 = Instant::now();
    let mut max_in_flight = 0;
    loop {
        let busy: u64 = c
            .api
            .workers()
            .await
            .iter()
            .filter_map(|w| w["in_flight"].as_u64())
            .sum();
        max_in_flight = max_in_flight.max(busy);
        let (_, jobs) = c.api.get("/v1/jobs").await;
        let jobs = jobs.as_array().expect("jobs").clone();
        assert_eq!(jobs.len(), 20, "a job was lost or added");
        if jobs.iter().all(|j| {
            matches!(
                j["status"].as_str(),
                Some("succeeded" | "failed" | "cancelled")
            )
        }) {
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(90), "not done in 90 s");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    assert!(
        max_in_flight >= 2,
        "the pool was never busy: at most {max_in_flight} in flight"
    );
    let mut total = 0;
    for id in &ids {
        let done = c.api.job(id).await;
        assert_eq!(done["status"], "succeeded", "{done}");
        let rows = c.api.evaluations(id).await;
        assert_eq!(
            rows.len() as u64,
            done["result"]["nfev"].as_u64().expect("nfev")
        );
        total += rows.len();
    }
    println!("20 jobs, {total} evaluations, at most {max_in_flight} in flight");
    let ws = c.api.workers().await;
    for w in &ws {
        assert!(w["evaluations"].as_u64() >= Some(1), "an idle worker: {w}");
    }
}
