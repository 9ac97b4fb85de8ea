//! Submit over REST, poll to completion, read the stored evaluations back.

#![allow(clippy::unwrap_used)]

use std::time::Duration;

use e2e::{coordinator, job, tiny, worker};
use serde_json::json;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn submit_poll_and_read_evaluations() {
    let dir = tempfile::tempdir().unwrap();
    let w = worker(1, &[]);
    let c = coordinator(&dir.path().join("c.db"), &["--worker", &w.url], &[]);
    assert_eq!(c.api.get("/healthz").await.0, 200);
    let id = c.api.create_job(&job("rest", tiny(), 40)).await;
    let done = c.api.wait_done(&id, Duration::from_secs(60)).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let nfev = done["result"]["nfev"].as_u64().expect("nfev");
    assert!(nfev > 1, "{done}");
    let rows = c.api.evaluations(&id).await;
    assert_eq!(rows.len() as u64, nfev);
    assert_eq!(done["nfev"].as_u64(), Some(nfev));
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r["seq"].as_u64(), Some(i as u64), "{r}");
    }
    assert_eq!(rows[0]["densities"], json!([1.0, 1.0]));
    assert_eq!(rows[0]["worker"], json!(w.url));
    // Every row that came from the worker was simulated there exactly once.
    let simulated = rows.iter().filter(|r| r["source"] == "worker").count() as u64;
    assert_eq!(w.api.simulations().await, simulated);
}
