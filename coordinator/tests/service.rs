//! The coordinator end to end: a real coordinator (in-process on `127.0.0.1:0`, or the
//! binary as a child process) and real worker services on loopback, on the tiny column.

mod support;

use std::time::Duration;

use axum::http::StatusCode;
use axum::routing::{get, post};
use serde_json::{json, Value};
use support::{
    png_size, result_bits, simulations, stripe, tiny, untar, Api, KillableWorker, Process, TestApp,
};

const LONG: Duration = Duration::from_secs(90);

fn job(name: &str, band: Value, maxfev: u64) -> Value {
    json!({"name": name, "experiment": tiny(), "band": band,
           "optimizer": {"maxfev": maxfev, "xtol": 1e-3, "ftol": 1e-3}})
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn search_end_to_end_over_rest() {
    let w = support::worker().await;
    let t = TestApp::spawn(std::slice::from_ref(&w.url), |_| {}).await;
    let id = t.api.create_job(&job("e2e", stripe(4), 40)).await;
    let done = t.api.wait_done(&id, LONG).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let result = &done["result"];
    let rows = t.api.evaluations(&id).await;
    assert_eq!(rows.len() as u64, result["nfev"].as_u64().expect("nfev"));
    assert_eq!(done["nfev"], result["nfev"]);
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r["seq"].as_u64(), Some(i as u64));
        assert_eq!(r["x"].as_array().map(Vec::len), Some(2));
    }
    // The default start is the homogeneous column: the first value is the baseline.
    assert_eq!(rows[0]["densities"], json!([1.0, 1.0]));
    assert_eq!(rows[0]["value"], json!(1.0));
    assert_eq!(rows[0]["source"], "worker");
    assert_eq!(rows[0]["band_energy"], done["baseline"]);
    assert_eq!(rows[0]["worker"], json!(w.url));
    // Best: the smallest stored value; the result is no worse than the start.
    let min = rows
        .iter()
        .filter_map(|r| r["value"].as_f64())
        .fold(f64::INFINITY, f64::min);
    assert_eq!(done["best"]["fun"].as_f64(), Some(min));
    assert!(result["fun"].as_f64().expect("fun") <= 1.0);
    assert_eq!(result["direc"].as_array().map(Vec::len), Some(2));
    // Paging.
    let (_, page) = t
        .api
        .get(&format!("/v1/jobs/{id}/evaluations?after=2&limit=3"))
        .await;
    let seqs: Vec<u64> = page
        .as_array()
        .expect("page")
        .iter()
        .filter_map(|r| r["seq"].as_u64())
        .collect();
    assert_eq!(seqs, vec![3, 4, 5]);
    // Listing, metrics, openapi, workers.
    let (s, list) = t.api.get("/v1/jobs").await;
    assert_eq!(s, 200);
    assert_eq!(list[0]["id"], json!(id));
    let metrics = t.api.get_text("/metrics").await;
    assert!(
        metrics.contains("coordinator_jobs{status=\"succeeded\"} 1"),
        "{metrics}"
    );
    assert!(metrics.contains(&format!(
        "coordinator_evaluations_stored{{source=\"worker\"}} {}",
        rows.iter().filter(|r| r["source"] == "worker").count()
    )));
    assert!(metrics.contains("coordinator_dispatch_seconds_count"));
    assert!(metrics.contains("coordinator_workers{healthy=\"true\"} 1"));
    let (s, doc) = t.api.get("/openapi.json").await;
    assert_eq!(s, 200);
    assert!(doc["paths"]["/v1/jobs/{id}/evaluations"].is_object());
    let (_, workers) = t.api.get("/v1/workers").await;
    assert_eq!(workers[0]["url"], json!(w.url));
    assert_eq!(
        workers[0]["evaluations"].as_u64(),
        Some(rows.iter().filter(|r| r["source"] == "worker").count() as u64)
    );
    t.stop().await;
    w.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_input_gets_4xx_and_stores_nothing() {
    // No worker: nothing here may reach one.
    let t = TestApp::spawn(&[], |c| c.max_body_bytes = 4096).await;
    let counts = || async { t.app.store().row_counts().await.expect("counts") };
    let before = counts().await;
    let band = stripe(1);
    let cases: Vec<(&str, u16, &str, &str)> = vec![
        ("{", 400, "invalid_request", "body"),
        ("[]", 400, "invalid_request", "body"),
        (r#"{"band": 1}"#, 400, "invalid_request", "band"),
        (
            r#"{"experiment": {}}"#,
            400,
            "invalid_request",
            "band: required",
        ),
        // Filters (SPEC section 6): each rule named with its field.
        (
            r#"{"band": {"omega": [0, 2], "mu_over_pi": [0, 1]}, "objective": {"stop": [{"omega": [0, 2], "mu_over_pi": [0, 1]}]}}"#,
            400,
            "invalid_request",
            "band, objective: give exactly one",
        ),
        (
            r#"{"objective": {"stop": []}}"#,
            400,
            "invalid_request",
            "objective.stop: at least one",
        ),
        (
            r#"{"objective": {"pass": [{"omega": [0, 2], "mu_over_pi": [0, 1]}]}}"#,
            400,
            "invalid_request",
            "missing field `stop`",
        ),
        (
            r#"{"objective": {"stop": [{"omega": [0, 2], "mu_over_pi": [0.6, 0.8]}], "pass": [{"omega": [0, 2], "mu_over_pi": [0.6, 0.8]}]}}"#,
            400,
            "invalid_request",
            "objective.pass[0]: the same band as objective.stop[0]",
        ),
        (
            r#"{"objective": {"stop": [{"omega": [0, 2], "mu_over_pi": [0.6, 0.8]}], "pass_at_least": 0}}"#,
            400,
            "invalid_request",
            "objective.pass_at_least: must be in (0, 1]",
        ),
        (
            r#"{"objective": {"stop": [{"omega": [0, 2], "mu_over_pi": [0.6, 0.8]}], "pass_at_least": 1.5}}"#,
            400,
            "invalid_request",
            "objective.pass_at_least",
        ),
        (
            r#"{"objective": {"stop": [{"omega": [0, 5], "mu_over_pi": [0.6, 0.8]}]}}"#,
            400,
            "invalid_request",
            "objective.stop[0].omega[1]",
        ),
        (
            r#"{"objective": {"stop": [{"omega": [0, 2], "mu_over_pi": [0.6, 0.8]}], "gain": 2}}"#,
            400,
            "invalid_request",
            "unknown field `gain`",
        ),
        (
            r#"{"band": {"omega": [0, 2], "mu_over_pi": [0, 1]}, "bnad": 1}"#,
            400,
            "invalid_request",
            "unknown field `bnad`",
        ),
        (
            r#"{"band": {"omega": [0, 2], "mu_over_pi": [0, 1]}, "experiment": {"wav": "P"}}"#,
            400,
            "invalid_experiment",
            "experiment",
        ),
        (
            r#"{"band": {"omega": [0, 2], "mu_over_pi": [0, 1]}, "experiment": {"column": {"k": 1}}}"#,
            400,
            "invalid_experiment",
            "column.k",
        ),
        (
            r#"{"band": {"omega": [0, 2], "mu_over_pi": [0, 1]}, "experiment": {"density_range": [0.4, 0.9]}}"#,
            400,
            "invalid_experiment",
            "density_range",
        ),
        (
            r#"{"band": {"omega": [2, 0], "mu_over_pi": [0, 1]}}"#,
            400,
            "invalid_request",
            "band.omega",
        ),
        (
            r#"{"band": {"omega": [0, 2], "mu_over_pi": [0, 1]}, "optimizer": {"x0": [1, 2, 3]}}"#,
            400,
            "invalid_request",
            "optimizer.x0",
        ),
        (
            r#"{"band": {"omega": [0, 2], "mu_over_pi": [0, 1]}, "optimizer": {"method": "nelder-mead"}}"#,
            400,
            "invalid_request",
            "optimizer.method",
        ),
        (
            r#"{"band": {"omega": [0, 2], "mu_over_pi": [0, 1]}, "optimizer": {"maxfev": 0}}"#,
            400,
            "invalid_request",
            "optimizer.maxfev",
        ),
        (
            r#"{"band": {"omega": [0, 2], "mu_over_pi": [0, 1]}, "optimizer": {"xtol": -1}}"#,
            400,
            "invalid_request",
            "optimizer.xtol",
        ),
        // L-BFGS-B's options, each checked and named; the other method's refused.
        (
            r#"{"band": {"omega": [0, 2], "mu_over_pi": [0, 1]}, "optimizer": {"method": "lbfgsb", "maxcor": 0}}"#,
            400,
            "invalid_request",
            "optimizer.maxcor",
        ),
        (
            r#"{"band": {"omega": [0, 2], "mu_over_pi": [0, 1]}, "optimizer": {"method": "lbfgsb", "gtol": -1e-5}}"#,
            400,
            "invalid_request",
            "optimizer.gtol",
        ),
        (
            r#"{"band": {"omega": [0, 2], "mu_over_pi": [0, 1]}, "optimizer": {"method": "lbfgsb", "ftol": -1}}"#,
            400,
            "invalid_request",
            "optimizer.ftol",
        ),
        (
            r#"{"band": {"omega": [0, 2], "mu_over_pi": [0, 1]}, "optimizer": {"method": "lbfgsb", "maxls": 0}}"#,
            400,
            "invalid_request",
            "optimizer.maxls",
        ),
        (
            r#"{"band": {"omega": [0, 2], "mu_over_pi": [0, 1]}, "optimizer": {"method": "lbfgsb", "maxfun": 0}}"#,
            400,
            "invalid_request",
            "optimizer.maxfun",
        ),
        (
            r#"{"band": {"omega": [0, 2], "mu_over_pi": [0, 1]}, "optimizer": {"method": "lbfgsb", "maxiter": 0}}"#,
            400,
            "invalid_request",
            "optimizer.maxiter",
        ),
        (
            r#"{"band": {"omega": [0, 2], "mu_over_pi": [0, 1]}, "optimizer": {"method": "lbfgsb", "maxfev": 9}}"#,
            400,
            "invalid_request",
            "optimizer.maxfev",
        ),
        (
            r#"{"band": {"omega": [0, 2], "mu_over_pi": [0, 1]}, "optimizer": {"method": "lbfgsb", "maxcor": -1}}"#,
            400,
            "invalid_request",
            "maxcor",
        ),
        (
            r#"{"band": {"omega": [0, 2], "mu_over_pi": [0, 1]}, "optimizer": {"maxcor": 5}}"#,
            400,
            "invalid_request",
            "optimizer.maxcor",
        ),
        (
            r#"{"band": {"omega": [0, 2], "mu_over_pi": [0, 1]}, "optimizer": {"polish_method": "lbfgsb"}}"#,
            400,
            "invalid_request",
            "optimizer.polish_method",
        ),
        (
            r#"{"band": {"omega": [0, 2], "mu_over_pi": [0, 1]}, "optimizer": {"method": "global", "polish_method": "bfgs"}}"#,
            400,
            "invalid_request",
            "polish_method",
        ),
    ];
    for (body, status, code, needle) in cases {
        let (s, v) = t.api.post_raw("/v1/jobs", body).await;
        assert_eq!(s, status, "{body}: {v}");
        assert_eq!(v["error"]["code"], code, "{body}: {v}");
        let msg = v["error"]["message"].as_str().expect("message");
        assert!(msg.contains(needle), "{body}: {msg}");
    }
    let big = format!(r#"{{"name": "{}", "band": {band}}}"#, "x".repeat(5000));
    let (s, v) = t.api.post_raw("/v1/jobs", big).await;
    assert_eq!(s, 413, "{v}");
    assert_eq!(v["error"]["code"], "too_large");
    // Other routes.
    let (s, v) = t.api.get("/v1/jobs/nope").await;
    assert_eq!((s, v["error"]["code"].as_str()), (404, Some("not_found")));
    let (s, _) = t.api.post("/v1/jobs/nope/cancel", &json!({})).await;
    assert_eq!(s, 404);
    let (s, _) = t.api.post("/v1/jobs/nope/resume", &json!({})).await;
    assert_eq!(s, 404);
    let (s, _) = t.api.get("/v1/jobs/nope/evaluations").await;
    assert_eq!(s, 404);
    let (s, v) = t.api.get("/v1/nothing").await;
    assert_eq!((s, v["error"]["code"].as_str()), (404, Some("not_found")));
    let (s, v) = t
        .api
        .post("/v1/workers", &json!({"url": "ftp://x", "slots": 1}))
        .await;
    assert_eq!(s, 400, "{v}");
    assert!(v["error"]["message"]
        .as_str()
        .expect("m")
        .starts_with("url"));
    let (s, v) = t
        .api
        .post(
            "/v1/workers",
            &json!({"url": "http://127.0.0.1:1", "slots": 0}),
        )
        .await;
    assert_eq!(s, 400, "{v}");
    let (s, _) = t
        .api
        .post("/v1/workers", &json!({"url": "http://127.0.0.1:1"}))
        .await;
    assert_eq!(s, 400);
    let (s, v) = t.api.post_raw("/v1/jobs/x/evaluations", "{}").await;
    assert_eq!(s, 405, "{v}");
    assert_eq!(counts().await, before);
    // A valid job with nobody to evaluate it waits (queued or running, never failed), and
    // conflicts are 409.
    let id = t.api.create_job(&job("waits", stripe(2), 5)).await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    let (_, v) = t.api.get(&format!("/v1/jobs/{id}")).await;
    assert_eq!(v["status"], "running", "{v}");
    let (s, v) = t
        .api
        .get(&format!("/v1/jobs/{id}/evaluations?offset=3"))
        .await;
    assert_eq!(s, 400, "{v}");
    let (s, v) = t
        .api
        .get(&format!("/v1/jobs/{id}/evaluations?limit=abc"))
        .await;
    assert_eq!(s, 400, "{v}");
    let (s, v) = t
        .api
        .post(&format!("/v1/jobs/{id}/resume"), &json!({}))
        .await;
    assert_eq!(
        (s, v["error"]["code"].as_str()),
        (409, Some("conflict")),
        "{v}"
    );
    let (s, v) = t
        .api
        .post(&format!("/v1/jobs/{id}/cancel"), &json!({}))
        .await;
    assert_eq!((s, v["status"].as_str()), (200, Some("cancelled")), "{v}");
    let (s, _) = t
        .api
        .post(&format!("/v1/jobs/{id}/cancel"), &json!({}))
        .await;
    assert_eq!(s, 409);
    assert_eq!(
        t.app.pool().queued(),
        0,
        "the abandoned evaluation left the queue"
    );
    t.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bearer_token_guards_the_api() {
    let t = TestApp::spawn(&[], |c| c.token = Some("s3cret".into())).await;
    let (s, v) = t.api.get("/v1/jobs").await;
    assert_eq!(
        (s, v["error"]["code"].as_str()),
        (401, Some("unauthorized"))
    );
    let (s, _) = t.api.post("/v1/jobs", &job("x", stripe(1), 1)).await;
    assert_eq!(s, 401);
    let wrong = Api::new(&t.api.url).with_token("nope");
    assert_eq!(wrong.get("/v1/workers").await.0, 401);
    let right = Api::new(&t.api.url).with_token("s3cret");
    assert_eq!(right.get("/v1/jobs").await.0, 200);
    // Probes stay open.
    assert_eq!(t.api.get("/healthz").await.0, 200);
    assert_eq!(t.api.get("/openapi.json").await.0, 200);
    assert_eq!(t.app.store().row_counts().await.expect("rows").0, 0);
    let refused = support::file(&t.dir, "refused.db");
    t.stop().await;
    // The binary refuses a non-loopback address without a token.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_coordinator"))
        .args(["serve", "--listen", "0.0.0.0:0", "--db"])
        .arg(&refused)
        .env_remove("PCO_TOKEN")
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("PCO_TOKEN"));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn killed_coordinator_resumes_bit_identically() {
    let w = support::worker().await;
    let spec = job("resume", stripe(2), 60);
    // The uninterrupted reference, on its own database.
    let reference = {
        let t = TestApp::spawn(std::slice::from_ref(&w.url), |_| {}).await;
        let id = t.api.create_job(&spec).await;
        let done = t.api.wait_done(&id, LONG).await;
        assert_eq!(done["status"], "succeeded", "{done}");
        t.stop().await;
        done["result"].clone()
    };
    let nfev = reference["nfev"].as_u64().expect("nfev");
    assert!(
        nfev > 20,
        "the search should be long enough to interrupt: {reference}"
    );

    let dir = tempfile::tempdir().expect("dir");
    let db = support::file(&dir, "killed.db");
    let mut first = Process::serve(&db, std::slice::from_ref(&w.url), &[]);
    let id = first.api.create_job(&spec).await;
    first.api.wait_evaluations(&id, 12, LONG).await;
    first.kill();
    // Let the evaluation that was in flight finish on the worker before counting.
    tokio::time::sleep(Duration::from_millis(500)).await;
    let sims_at_kill = simulations(&w.url).await;

    let second = Process::serve(&db, std::slice::from_ref(&w.url), &[]);
    let done = second.api.wait_done(&id, LONG).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(result_bits(&done["result"]), result_bits(&reference));
    let rows = second.api.evaluations(&id).await;
    assert_eq!(rows.len() as u64, nfev);
    // Rows stored before the kill were replayed, not simulated: the worker ran exactly one
    // simulation per row added after the restart (the in-flight point included).
    let metrics = second.api.get_text("/metrics").await;
    let replayed: u64 = metrics
        .lines()
        .find_map(|l| l.strip_prefix("coordinator_evaluations_total{source=\"replay\"} "))
        .and_then(|v| v.parse().ok())
        .expect("replay counter");
    let fresh: u64 = metrics
        .lines()
        .find_map(|l| l.strip_prefix("coordinator_evaluations_total{source=\"worker\"} "))
        .and_then(|v| v.parse().ok())
        .expect("worker counter");
    let cached: u64 = metrics
        .lines()
        .find_map(|l| l.strip_prefix("coordinator_evaluations_total{source=\"cache\"} "))
        .and_then(|v| v.parse().ok())
        .expect("cache counter");
    assert!(replayed >= 12, "{metrics}");
    assert_eq!(replayed + fresh + cached, nfev, "{metrics}");
    assert_eq!(simulations(&w.url).await - sims_at_kill, fresh);
    // SIGTERM: a graceful stop.
    let mut second = second;
    let pid = second.child.id().to_string();
    let _ = std::process::Command::new("kill")
        .args(["-TERM", &pid])
        .status();
    let status = second.child.wait().expect("wait");
    assert_eq!(status.code(), Some(0), "graceful exit on SIGTERM");
    w.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn worker_killed_mid_evaluation_is_retried_elsewhere() {
    let mut doomed = KillableWorker::start();
    let survivor = support::worker().await;
    // A column long enough (about 0.1 s per evaluation) to be caught in flight.
    let experiment =
        json!({"column": {"k": 2, "n": 20, "buffer": 1, "crystal": 2, "detector": 15}});
    let t = TestApp::spawn(&[doomed.url.clone(), survivor.url.clone()], |_| {}).await;
    let id = t
        .api
        .create_job(&json!({"experiment": experiment, "band": stripe(2),
                            "optimizer": {"maxfev": 8}}))
        .await;
    let t0 = std::time::Instant::now();
    loop {
        let (_, ws) = t.api.get("/v1/workers").await;
        let busy = ws
            .as_array()
            .expect("workers")
            .iter()
            .any(|w| w["url"] == json!(doomed.url) && w["in_flight"] == json!(1));
        if busy {
            break;
        }
        assert!(t0.elapsed() < LONG, "the doomed worker never got work");
        tokio::time::sleep(Duration::from_millis(2)).await;
    }
    doomed.kill();
    let done = t.api.wait_done(&id, LONG).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let rows = t.api.evaluations(&id).await;
    assert_eq!(
        rows.len() as u64,
        done["result"]["nfev"].as_u64().expect("nfev")
    );
    let (_, ws) = t.api.get("/v1/workers").await;
    let doomed_view = ws
        .as_array()
        .expect("workers")
        .iter()
        .find(|w| w["url"] == json!(doomed.url))
        .cloned()
        .expect("doomed listed");
    assert!(doomed_view["failures"].as_u64() >= Some(1), "{doomed_view}");
    assert_eq!(doomed_view["healthy"], json!(false));
    assert!(rows
        .last()
        .is_some_and(|r| r["worker"] == json!(survivor.url)));
    t.stop().await;
    survivor.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_jobs_on_one_column_share_the_baseline() {
    let w = support::worker().await;
    let t = TestApp::spawn(std::slice::from_ref(&w.url), |_| {}).await;
    let first = t.api.create_job(&job("g1", stripe(1), 6)).await;
    let d1 = t.api.wait_done(&first, LONG).await;
    assert_eq!(d1["status"], "succeeded");
    let sims = simulations(&w.url).await;
    let second = t.api.create_job(&job("g4", stripe(4), 6)).await;
    let d2 = t.api.wait_done(&second, LONG).await;
    assert_eq!(d2["status"], "succeeded");
    let r1 = t.api.evaluations(&first).await;
    let r2 = t.api.evaluations(&second).await;
    assert_eq!(r1[0]["source"], "worker");
    assert_eq!(r2[0]["source"], "cache");
    assert_eq!(r2[0]["worker"], Value::Null);
    assert_eq!(r2[0]["value"], json!(1.0));
    assert_eq!(r2[0]["densities"], r1[0]["densities"]);
    // Both searches start from the same point and move along the same first direction:
    // every point the second shares with the first is served from the cache.
    let worker_rows = r2.iter().filter(|r| r["source"] == "worker").count() as u64;
    assert_eq!(simulations(&w.url).await - sims, worker_rows);
    assert_ne!(d1["baseline"], d2["baseline"]);
    t.stop().await;
    w.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cancel_then_resume_is_exact() {
    let w = support::worker().await;
    let t = TestApp::spawn(std::slice::from_ref(&w.url), |_| {}).await;
    let spec = job("cancel", stripe(1), 30);
    let reference = t.api.create_job(&spec).await;
    let reference = t.api.wait_done(&reference, LONG).await;
    // Same spec on a fresh database: nothing cached.
    let u = TestApp::spawn(std::slice::from_ref(&w.url), |_| {}).await;
    let id = u.api.create_job(&spec).await;
    u.api.wait_evaluations(&id, 6, LONG).await;
    let (s, v) = u
        .api
        .post(&format!("/v1/jobs/{id}/cancel"), &json!({}))
        .await;
    assert_eq!((s, v["status"].as_str()), (200, Some("cancelled")), "{v}");
    let stored = u.api.evaluations(&id).await.len();
    let (s, v) = u
        .api
        .post(&format!("/v1/jobs/{id}/resume"), &json!({}))
        .await;
    assert_eq!(s, 200, "{v}");
    assert!(
        matches!(v["status"].as_str(), Some("queued" | "running")),
        "{v}"
    );
    let done = u.api.wait_done(&id, LONG).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(
        result_bits(&done["result"]),
        result_bits(&reference["result"])
    );
    let (s, _) = u
        .api
        .post(&format!("/v1/jobs/{id}/resume"), &json!({}))
        .await;
    assert_eq!(s, 409, "a succeeded job does not resume");
    let rows = u.api.evaluations(&id).await;
    assert!(rows.len() > stored);
    t.stop().await;
    u.stop().await;
    w.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn registered_workers_heartbeat_and_expire() {
    // Registered workers taken as trusted: this test is about heartbeats and expiry; with
    // one registered worker alone nothing could check its values (tests/tests/forgery.rs).
    let t = TestApp::spawn(&[], |c| {
        c.pool.worker_expiry = Duration::from_millis(600);
        c.pool.trust_registered = true;
    })
    .await;
    // A real worker registering itself.
    let w = coordinator::local::LocalWorker::start(worker::service::ServiceConfig {
        coordinator: Some(t.api.url.clone()),
        heartbeat: Duration::from_millis(100),
        ..Default::default()
    })
    .await
    .expect("worker");
    // A registration without heartbeats (of a worker that answers GET /v1/info: one that
    // does not is never registered).
    let silent = coordinator::local::LocalWorker::start(worker::service::ServiceConfig {
        slots: 3,
        threads_per_slot: Some(1),
        ..Default::default()
    })
    .await
    .expect("worker");
    let (s, v) = t
        .api
        .post(
            "/v1/workers",
            &json!({"url": format!("{}/", silent.url), "slots": 3}),
        )
        .await;
    assert_eq!(s, 200, "{v}");
    assert_eq!(v["url"], json!(silent.url));
    assert_eq!(v["slots"], 3);
    let t0 = std::time::Instant::now();
    loop {
        let (_, ws) = t.api.get("/v1/workers").await;
        let urls: Vec<String> = ws
            .as_array()
            .expect("workers")
            .iter()
            .filter_map(|w| w["url"].as_str().map(str::to_owned))
            .collect();
        if urls == vec![w.url.clone()] {
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(10), "{urls:?}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    // The registered worker evaluates.
    let id = t.api.create_job(&job("registered", stripe(2), 3)).await;
    let done = t.api.wait_done(&id, LONG).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    t.stop().await;
    w.stop().await;
    silent.stop().await;
}

/// The stored error of failed job `id`.
async fn job_error(t: &TestApp, id: &str) -> String {
    t.app
        .store()
        .job(id)
        .await
        .expect("job")
        .expect("exists")
        .error
        .expect("error")
}

/// A stub worker answering every evaluation with `status` and `body`.
async fn stub(status: StatusCode, body: Value) -> String {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind");
    let url = format!("http://{}", listener.local_addr().expect("addr"));
    let router = axum::Router::new()
        .route("/healthz", get(|| async { "ok" }))
        .route(
            "/v1/evaluate",
            post(move || {
                let body = body.clone();
                async move { (status, axum::Json(body)) }
            }),
        );
    tokio::spawn(async move {
        let _ = axum::serve(listener, router).await;
    });
    url
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn worker_failures_fail_the_job_with_the_cause() {
    // 5xx: retried, then the job fails naming the evaluation.
    let broken = stub(
        StatusCode::INTERNAL_SERVER_ERROR,
        json!({"error": {"code": "internal", "message": "boom"}}),
    )
    .await;
    let t = TestApp::spawn(std::slice::from_ref(&broken), |c| c.pool.max_attempts = 3).await;
    let id = t.api.create_job(&job("broken", stripe(1), 5)).await;
    let done = t.api.wait_done(&id, LONG).await;
    assert_eq!(done["status"], "failed");
    let (_, workers) = t.api.get("/v1/workers").await;
    assert_eq!(workers[0]["failures"], 3, "{workers}");
    let record = t.app.store().job(&id).await.expect("job").expect("exists");
    let err = record.error.expect("error");
    assert!(
        err.contains("evaluation seq 0 failed after 3 attempts"),
        "{err}"
    );
    assert!(err.contains("boom"), "{err}");
    // The REST view carries the same cause, so a user sees why without the log.
    assert_eq!(done["error"].as_str(), Some(err.as_str()), "{done}");
    t.stop().await;

    // 4xx: the job fails at once.
    let picky = stub(
        StatusCode::BAD_REQUEST,
        json!({"error": {"code": "invalid_request", "message": "densities[0]: no"}}),
    )
    .await;
    let t = TestApp::spawn(std::slice::from_ref(&picky), |_| {}).await;
    let id = t.api.create_job(&job("picky", stripe(1), 5)).await;
    let done = t.api.wait_done(&id, LONG).await;
    assert_eq!(done["status"], "failed");
    let err = job_error(&t, &id).await;
    assert!(
        err.contains("evaluation seq 0") && err.contains("rejected"),
        "{err}"
    );
    let (_, workers) = t.api.get("/v1/workers").await;
    assert_eq!(workers[0]["failures"], 0, "{workers}");
    t.stop().await;

    // A malformed 200: retried like a 5xx.
    let liar = stub(StatusCode::OK, json!({"band_energy": [1.0]})).await;
    let t = TestApp::spawn(std::slice::from_ref(&liar), |c| c.pool.max_attempts = 2).await;
    let id = t.api.create_job(&job("liar", stripe(1), 5)).await;
    assert_eq!(t.api.wait_done(&id, LONG).await["status"], "failed");
    let err = job_error(&t, &id).await;
    assert!(err.contains("malformed reply"), "{err}");
    t.stop().await;

    // The worker's deadline (504 deadline_exceeded): not tried again on another worker
    // (it would run as long there), and neither worker is marked failed.
    let slow_a = stub(
        StatusCode::GATEWAY_TIMEOUT,
        json!({"error": {"code": "deadline_exceeded", "message": "past max_eval_s 1 s"}}),
    )
    .await;
    let slow_b = stub(
        StatusCode::GATEWAY_TIMEOUT,
        json!({"error": {"code": "deadline_exceeded", "message": "past max_eval_s 1 s"}}),
    )
    .await;
    let t = TestApp::spawn(&[slow_a, slow_b], |_| {}).await;
    let id = t.api.create_job(&job("deadline", stripe(1), 5)).await;
    assert_eq!(t.api.wait_done(&id, LONG).await["status"], "failed");
    let err = job_error(&t, &id).await;
    assert!(
        err.contains("deadline_exceeded") || err.contains("max_eval_s"),
        "{err}"
    );
    let (_, workers) = t.api.get("/v1/workers").await;
    let failures: Vec<_> = workers
        .as_array()
        .expect("workers")
        .iter()
        .map(|w| w["failures"].clone())
        .collect();
    assert_eq!(failures, [json!(0), json!(0)], "{workers}");
    let evaluations: u64 = workers
        .as_array()
        .expect("workers")
        .iter()
        .map(|w| w["in_flight"].as_u64().unwrap_or(0))
        .sum();
    assert_eq!(evaluations, 0, "{workers}");
    t.stop().await;
}

/// Rows in `evaluations` of a database another process writes (0 before it exists).
async fn stored_evaluations(db: &std::path::Path) -> i64 {
    use sqlx::ConnectOptions;
    if !db.exists() {
        return 0;
    }
    let opts = sqlx::sqlite::SqliteConnectOptions::new()
        .filename(db)
        .read_only(true);
    let Ok(mut conn) = opts.connect().await else {
        return 0;
    };
    let n: Result<i64, _> = sqlx::query_scalar("SELECT COUNT(*) FROM evaluations")
        .fetch_one(&mut conn)
        .await;
    n.unwrap_or(0)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn run_command_reports_and_resumes_after_ctrl_c() {
    let dir = tempfile::tempdir().expect("dir");
    let job_file = support::file(&dir, "job.toml");
    std::fs::write(
        &job_file,
        r#"name = "cli"
[experiment.column]
k = 2
n = 8
buffer = 1
crystal = 2
detector = 3
[band]
omega = [0.0, 2.0]
mu_over_pi = [0.2, 0.4]
[optimizer]
maxfev = 300
xtol = 1e-6
ftol = 1e-9
"#,
    )
    .expect("write");
    let db = support::file(&dir, "cli.db");
    let run = || {
        let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_coordinator"));
        c.arg("run")
            .arg(&job_file)
            .args(["--local-workers", "1", "--quiet", "--json", "--db"])
            .arg(&db)
            .arg("--report")
            .arg(dir.path().join("report"));
        c
    };
    // Interrupt the first run with SIGINT once some evaluations are stored.
    let child = run()
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn");
    let t0 = std::time::Instant::now();
    loop {
        tokio::time::sleep(Duration::from_millis(100)).await;
        if stored_evaluations(&db).await >= 5 {
            break;
        }
        assert!(t0.elapsed() < LONG, "no evaluations stored");
    }
    let pid = child.id().to_string();
    let _ = std::process::Command::new("kill")
        .args(["-INT", &pid])
        .status();
    let out = child.wait_with_output().expect("wait");
    let stderr = String::from_utf8_lossy(&out.stderr);
    if out.status.code() == Some(130) {
        assert!(stderr.contains("run the same command again"), "{stderr}");
    } else {
        // The search happened to finish first.
        assert_eq!(out.status.code(), Some(0), "{stderr}");
    }
    // Second run: resumes (or finds the job finished) and writes the report.
    let out = run().output().expect("run");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    assert!(
        stderr.contains("resuming job") || stderr.contains("already finished"),
        "{stderr}"
    );
    let printed: Value = serde_json::from_slice(&out.stdout).expect("stdout is the job");
    assert_eq!(printed["status"], "succeeded");
    let report = dir.path().join("report");
    let result: Value = serde_json::from_str(
        &std::fs::read_to_string(report.join("result.json")).expect("result.json"),
    )
    .expect("json");
    assert_eq!(result["result"], printed["result"]);
    let csv = std::fs::read_to_string(report.join("evaluations.csv")).expect("csv");
    let nfev = printed["result"]["nfev"].as_u64().expect("nfev") as usize;
    assert_eq!(csv.lines().count(), nfev + 1);
    assert!(csv.starts_with(
        "seq,source,worker,elapsed_s,band_energy,value,x0,x1,d0,d1,created_at,phase,start,step,\
         g0,g1\n"
    ));
    let png = std::fs::read(report.join("spectrum.png")).expect("spectrum.png");
    assert_eq!(&png[..4], b"\x89PNG");
}

/// With stderr not a terminal (a log), `coordinator run` prints plain progress lines, one
/// per `--progress-every` and one at each phase change, and no escape codes anywhere.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn run_command_logs_plain_progress_when_stderr_is_not_a_terminal() {
    let dir = tempfile::tempdir().expect("dir");
    let job_file = support::file(&dir, "global.toml");
    std::fs::write(
        &job_file,
        r#"name = "logged"
[experiment.column]
k = 2
n = 10
buffer = 1
crystal = 4
[band]
omega = [0.0, 2.0]
mu_over_pi = [0.2, 0.4]
[optimizer]
method = "global"
screen_budget = 16
polish = 1
maxfev = 40
"#,
    )
    .expect("write");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_coordinator"))
        .arg("run")
        .arg(&job_file)
        .args(["--local-workers", "1", "--progress-every", "0.05", "--db"])
        .arg(support::file(&dir, "logged.db"))
        .arg("--report")
        .arg(dir.path().join("report"))
        .env("RUST_LOG", "info")
        .output()
        .expect("run");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    assert!(
        !stderr.contains('\x1b'),
        "escape codes in a log: {stderr:?}"
    );
    let lines: Vec<&str> = stderr
        .lines()
        .filter(|l| l.contains(" evaluations ("))
        .collect();
    assert!(
        lines
            .iter()
            .any(|l| l.contains("] screen: ") && l.contains("screen ")),
        "{stderr}"
    );
    assert!(lines.iter().any(|l| l.contains("] polish: ")), "{stderr}");
    assert!(lines.iter().any(|l| l.contains("best delta ")), "{stderr}");
    assert!(lines.iter().any(|l| l.contains(", ETA ")), "{stderr}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unstable_simulations_become_nan_values_and_the_search_goes_on() {
    // A worker whose simulations are unstable everywhere but at the homogeneous column.
    let w = support::stand_in(Duration::from_millis(1), |d| {
        if d.iter().all(|&v| v == 1.0) {
            support::Answer::Energy(2.5e-9)
        } else {
            support::Answer::Unstable
        }
    })
    .await;
    let url = w.url.clone();
    let t = TestApp::spawn(std::slice::from_ref(&url), |_| {}).await;
    let id = t.api.create_job(&job("unstable", stripe(1), 20)).await;
    let done = t.api.wait_done(&id, LONG).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let rows = t.api.evaluations(&id).await;
    assert_eq!(
        rows.len() as u64,
        done["result"]["nfev"].as_u64().expect("nfev")
    );
    assert_eq!(rows[0]["value"], json!(1.0));
    let nan_rows: Vec<&Value> = rows.iter().filter(|r| r["value"].is_null()).collect();
    assert!(!nan_rows.is_empty(), "{rows:?}");
    for r in &nan_rows {
        assert!(r["band_energy"].is_null() && r["source"] == "worker", "{r}");
    }
    // As SciPy's would, the search wanders into NaN and says so (status 3); JSON shows the
    // NaN result as null. The best stored point is still the start.
    assert_eq!(done["result"]["status"], json!(3), "{done}");
    assert_eq!(done["result"]["message"], "NaN result encountered.");
    assert_eq!(done["best"]["fun"], json!(1.0));
    // Unstable points are not cached: nothing but the baseline is in the shared cache.
    assert_eq!(t.app.store().row_counts().await.expect("rows").2, 1);
    t.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn jobs_share_one_slot_fairly() {
    // A stand-in of one slot, 5 ms per point, counting what it has in flight itself (a
    // real tiny-column worker answers in about 1 ms, faster than the polling below sees).
    let w = support::stand_in(Duration::from_millis(5), |d| {
        support::Answer::Energy(1e-9 * (1.0 + d.iter().map(|d| (d - 1.2) * (d - 1.2)).sum::<f64>()))
    })
    .await;
    let t = TestApp::spawn(std::slice::from_ref(&w.url), |_| {}).await;
    let mut ids = Vec::new();
    for (i, band) in [1, 2, 4].into_iter().enumerate() {
        ids.push(
            t.api
                .create_job(&job(&format!("fair-{i}"), stripe(band), 15))
                .await,
        );
    }
    let mut max_in_flight = 0;
    let mut first_done: Option<Vec<u64>> = None;
    let t0 = std::time::Instant::now();
    loop {
        let (_, ws) = t.api.get("/v1/workers").await;
        max_in_flight = max_in_flight.max(ws[0]["in_flight"].as_u64().expect("in_flight"));
        let mut views = Vec::new();
        for id in &ids {
            views.push(t.api.get(&format!("/v1/jobs/{id}")).await.1);
        }
        let done = views.iter().filter(|v| v["status"] == "succeeded").count();
        if done >= 1 && first_done.is_none() {
            first_done = Some(views.iter().filter_map(|v| v["nfev"].as_u64()).collect());
        }
        if done == ids.len() {
            break;
        }
        assert!(t0.elapsed() < LONG, "{views:?}");
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    let max_in_flight =
        max_in_flight.max(w.max_in_flight.load(std::sync::atomic::Ordering::SeqCst));
    assert_eq!(max_in_flight, 1, "one slot, one evaluation at a time");
    let (_, ws) = t.api.get("/v1/workers").await;
    assert_eq!(
        ws[0]["failures"], 0,
        "the worker was never sent more than its slots"
    );
    // Round-robin between searches: when the first finished, the others were close behind.
    let progress = first_done.expect("progress");
    assert!(progress.iter().all(|&n| n >= 8), "{progress:?}");
    t.stop().await;
}

/// Two jobs on one experiment ask for the same point at once (their common start, the
/// homogeneous column): it is simulated once, and the second job is served the first's
/// simulation, with the same bits. The stand-in worker is slow (300 ms), so the two requests
/// overlap whatever the scheduling; it counts the requests it gets per density vector.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_point_in_flight_for_one_job_is_not_simulated_again_for_another() {
    // A smooth bowl, so the searches move: L = 1e-9 (1 + sum (d - 1.2)^2).
    let w = support::stand_in(Duration::from_millis(300), |d| {
        support::Answer::Energy(1e-9 * (1.0 + d.iter().map(|d| (d - 1.2) * (d - 1.2)).sum::<f64>()))
    })
    .await;
    let (url, seen) = (w.url.clone(), std::sync::Arc::clone(&w.seen));
    // Two slots, so without de-duplication both requests would run at once.
    let t = TestApp::spawn(std::slice::from_ref(&url), |c| c.static_slots = 2).await;
    let first = t.api.create_job(&job("flight-g1", stripe(1), 3)).await;
    let second = t.api.create_job(&job("flight-g4", stripe(4), 3)).await;
    for id in [&first, &second] {
        let done = t.api.wait_done(id, LONG).await;
        assert_eq!(done["status"], "succeeded", "{done}");
    }
    let r1 = t.api.evaluations(&first).await;
    let r2 = t.api.evaluations(&second).await;
    assert_eq!(r1[0]["densities"], r2[0]["densities"]);
    let start = format!("{:?}", vec![1.0f64; 2]);
    let seen = seen.lock().expect("lock").clone();
    assert_eq!(seen.get(&start), Some(&1), "{seen:?}");
    // One of the two was served the other's simulation, with the same value.
    let sources = [r1[0]["source"].clone(), r2[0]["source"].clone()];
    assert!(
        sources.contains(&json!("worker")) && sources.contains(&json!("cache")),
        "{sources:?}"
    );
    assert_eq!(r1[0]["band_energy"], r2[0]["band_energy"]);
    // Every point either job simulated was requested once.
    assert!(seen.values().all(|&n| n == 1), "{seen:?}");
    t.stop().await;
}

/// The job view says what the job was asked: the request as stored with every default
/// filled in and the omitted column count derived; a running global job's progress names
/// the screen from its first view on.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_job_says_what_it_was_asked() {
    let w = support::worker().await;
    let t = TestApp::spawn(std::slice::from_ref(&w.url), |_| {}).await;
    let body = json!({"name": "asked",
        "experiment": {"column": {"k": 2, "n": 8, "buffer": 1, "crystal": 2}},
        "band": stripe(4), "optimizer": {"method": "global", "screen_budget": 4, "polish": 1,
                                         "maxfev": 4}});
    let (s, created) = t.api.post("/v1/jobs", &body).await;
    assert_eq!(s, 201, "{created}");
    let id = created["id"].as_str().expect("id").to_owned();
    for view in [created.clone(), t.api.job(&id).await] {
        let r = &view["request"];
        assert_eq!(r["name"], "asked", "{view}");
        assert_eq!(r["experiment"]["column"]["detector"], 3, "derived: {view}");
        assert_eq!(r["experiment"]["column"]["k"], 2);
        assert!(r["experiment"]["material"].is_object(), "{view}");
        assert_eq!(r["band"], stripe(4));
        assert_eq!(r["optimizer"]["method"], "global");
        assert_eq!(r["optimizer"]["xtol"], 1e-4, "defaults filled in: {view}");
        assert_eq!(r["optimizer"]["polish_method"], "powell", "{view}");
        // Queued: no progress yet; running: the screen first.
        match view["status"].as_str() {
            Some("running") => assert_eq!(view["progress"]["phase"], "screen", "{view}"),
            Some("queued") => assert!(view["progress"].is_null(), "{view}"),
            _ => {}
        }
    }
    // The same column spelled out is the same experiment: the same request, found again.
    let mut spelled = body.clone();
    spelled["experiment"]["column"]["detector"] = json!(3);
    let (_, again) = t.api.post("/v1/jobs", &spelled).await;
    assert_eq!(again["request"], created["request"]);
    let done = t.api.wait_done(&id, LONG).await;
    assert_eq!(done["request"], created["request"]);
    t.stop().await;
    w.stop().await;
}

/// The last `n` cells of a CSV line as float bits (an empty cell: `None`).
fn last_cells(line: &str, n: usize) -> Vec<Option<u64>> {
    let cells: Vec<&str> = line.split(',').collect();
    cells[cells.len() - n..]
        .iter()
        .map(|c| c.parse::<f64>().ok().map(f64::to_bits))
        .collect()
}

/// A filter job's report shows the trade: the README's table gives each objective band's Θ,
/// dB, floor, whether it holds and the shortfall exactly as the job view's terms say; F
/// stands where a band job has δ and its dB; `theta.png` and a spectrum with the filter's
/// two note lines are drawn; both CSVs end with the rows' band energies, bit for bit.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_filter_report_gives_every_band_its_theta() {
    let w = support::worker().await;
    let t = TestApp::spawn(std::slice::from_ref(&w.url), |_| {}).await;
    let tau: f64 = 0.7;
    // stripe(3) has no energy on this column: Θ would be 0 / 0.
    let objective = json!({"stop": [stripe(4)], "pass": [stripe(1), stripe(2)],
                           "pass_at_least": tau});
    let column4 = json!({"column": {"k": 2, "n": 10, "buffer": 1, "crystal": 4, "detector": 3}});
    let spec = json!({"name": "filter-report", "experiment": column4, "objective": objective,
                      "optimizer": {"maxfev": 12, "xtol": 1e-3, "ftol": 1e-3}});
    let id = t.api.create_job(&spec).await;
    let done = t.api.wait_done(&id, LONG).await;
    assert_eq!(done["status"], "succeeded", "{done}");

    let (s, content_type, bytes) = t.api.get_bytes(&format!("/v1/jobs/{id}/report")).await;
    assert_eq!((s, content_type.as_str()), (200, "application/x-tar"));
    let files = untar(&bytes);
    let mut names: Vec<String> = files.keys().cloned().collect();
    names.sort();
    let mut expected: Vec<String> = coordinator::report::filter_job_files("filter-report").into();
    expected.sort();
    assert_eq!(names, expected);
    assert_eq!(png_size(&files["theta.png"]), plot::charts::THETA_BARS_SIZE);
    // Best beside homogeneous, a note line for the stop bands and one for the pass bands.
    assert_eq!(png_size(&files["spectrum.png"]), plot::size(2, 2));
    assert!(files["job-filter-report.png"].starts_with(b"\x89PNG"));

    let md = String::from_utf8(files["README.md"].clone()).expect("utf-8");
    assert!(md.contains("| stop bands (`Ω = ω / ω_ref`, μ in units of π) | stop 1: Ω ∈ [0, 2), μ/π ∈ [0.6, 0.8) |"), "{md}");
    assert!(
        md.contains("pass 1: Ω ∈ [0, 2), μ/π ∈ [0, 0.2); pass 2: Ω ∈ [0, 2), μ/π ∈ [0.2, 0.4)"),
        "{md}"
    );
    assert!(md.contains("| pass floor `τ`"), "{md}");
    assert!(md.contains(coordinator::report::TERMS_HEADER), "{md}");
    assert!(
        md.contains("| best F |") && !md.contains("δ"),
        "F, not δ:\n{md}"
    );
    assert!(!md.contains("suppression in the band"), "{md}");
    assert!(
        md.contains("(theta.png)") && md.contains("(spectrum.png)"),
        "{md}"
    );

    let terms = done["best"]["terms"].as_array().expect("best.terms");
    let baselines = done["baselines"].as_array().expect("baselines");
    assert_eq!(terms.len(), 3);
    for (i, term) in terms.iter().enumerate() {
        let label = if i == 0 {
            "stop 1".to_owned()
        } else {
            format!("pass {i}")
        };
        let row = md
            .lines()
            .find(|l| l.starts_with(&format!("| {label} |")))
            .unwrap_or_else(|| panic!("no row {label}:\n{md}"));
        let cells: Vec<&str> = row.trim_matches('|').split(" | ").map(str::trim).collect();
        let theta = term["theta"].as_f64().expect("theta");
        let l0 = baselines[i].as_f64().expect("baseline");
        let pass = term["goal"] == "pass";
        let shortfall = (tau.log10() - theta.log10()).max(0.0);
        let want = [
            label.clone(),
            {
                let b = &term["band"];
                let n = |v: &Value| v.as_f64().expect("number");
                format!(
                    "Ω ∈ [{}, {}), μ/π ∈ [{}, {})",
                    n(&b["omega"][0]),
                    n(&b["omega"][1]),
                    n(&b["mu_over_pi"][0]),
                    n(&b["mu_over_pi"][1])
                )
            },
            term["goal"].as_str().expect("goal").to_owned(),
            format!("{l0:.6e}"),
            format!("{theta:.6e}"),
            format!("{:.2} dB", 10.0 * theta.log10()),
            if pass {
                format!("{tau}")
            } else {
                "–".to_owned()
            },
            match term["floor_holds"].as_bool() {
                Some(true) => "yes".to_owned(),
                Some(false) => "no".to_owned(),
                None => "–".to_owned(),
            },
            if pass {
                format!("{shortfall:.3}")
            } else {
                "–".to_owned()
            },
        ];
        assert_eq!(cells, want, "{row}");
        assert_eq!(pass, term["floor_holds"].is_boolean(), "{term}");
    }

    // Both CSVs: the band job's columns, then the rows' band energies, exact.
    let rows = t.api.evaluations(&id).await;
    let api_csv = t
        .api
        .get_text(&format!("/v1/jobs/{id}/evaluations.csv"))
        .await;
    let report_csv = String::from_utf8(files["evaluations.csv"].clone()).expect("csv");
    for csv in [&api_csv, &report_csv] {
        let mut lines = csv.lines();
        let header = lines.next().expect("header");
        assert!(header.ends_with(",L_stop0,L_pass0,L_pass1"), "{header}");
        let lines: Vec<&str> = lines.collect();
        assert_eq!(lines.len(), rows.len());
        for (line, row) in lines.iter().zip(&rows) {
            let want: Vec<Option<u64>> = row["band_energies"]
                .as_array()
                .expect("band_energies")
                .iter()
                .map(|v| v.as_f64().map(f64::to_bits))
                .collect();
            assert_eq!(want.len(), 3);
            assert_eq!(last_cells(line, 3), want, "{line}");
        }
    }
    t.stop().await;
    w.stop().await;
}
