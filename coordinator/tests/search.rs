//! Global and multi-start searches end to end (issue 14): a real coordinator in-process,
//! real workers or stand-ins on loopback. What must hold: the same points and the same
//! result whatever the pool; every screen layout evaluated once; many evaluations in
//! flight for one job; a fair queue; a polish that fails does not fail the job.

mod support;

use std::collections::BTreeSet;
use std::time::Duration;

use serde_json::{json, Value};
use support::{result_bits, stand_in, stripe, Answer, TestApp};

const LONG: Duration = Duration::from_secs(120);

/// The tiny column with four crystal layers: 16 binary layouts.
fn column4() -> Value {
    json!({"column": {"k": 2, "n": 10, "buffer": 1, "crystal": 4, "detector": 3}})
}

fn global(name: &str, extra: Value) -> Value {
    let mut optimizer = json!({"method": "global", "polish": 2, "maxfev": 30,
                               "xtol": 1e-3, "ftol": 1e-3});
    if let (Some(o), Some(e)) = (optimizer.as_object_mut(), extra.as_object()) {
        o.extend(e.clone());
    }
    json!({"name": name, "experiment": column4(), "band": stripe(2), "optimizer": optimizer})
}

/// Every row's identity and value, exactly, without `seq` (the commit order, which
/// concurrent searches interleave by timing).
fn points(rows: &[Value]) -> BTreeSet<(String, u64, u64, String, String)> {
    rows.iter()
        .map(|r| {
            (
                r["phase"].as_str().unwrap_or("?").to_owned(),
                r["start"].as_u64().unwrap_or(u64::MAX),
                r["step"].as_u64().unwrap_or(u64::MAX),
                r["x"].to_string(),
                r["value"].to_string(),
            )
        })
        .collect()
}

/// Runs `spec` on a fresh coordinator over `workers` and returns (job, rows).
async fn run(workers: &[String], spec: &Value) -> (Value, Vec<Value>) {
    let t = TestApp::spawn(workers, |_| {}).await;
    let id = t.api.create_job(spec).await;
    let done = t.api.wait_done(&id, LONG).await;
    let rows = t.api.evaluations(&id).await;
    t.stop().await;
    (done, rows)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_global_search_gives_the_same_points_and_result_on_one_worker_or_three() {
    let one = support::worker().await;
    let three = [
        support::worker().await,
        support::worker().await,
        support::worker().await,
    ];
    let urls: Vec<String> = three.iter().map(|w| w.url.clone()).collect();
    // Exhaustive (16 <= 4096) and seeded (budget 10 < 16).
    for (name, extra) in [
        ("exhaustive", json!({})),
        ("seeded", json!({"screen_budget": 10, "seed": 3})),
    ] {
        let spec = global(name, extra);
        let (a, rows_a) = run(std::slice::from_ref(&one.url), &spec).await;
        let (b, rows_b) = run(&urls, &spec).await;
        assert_eq!(a["status"], "succeeded", "{a}");
        assert_eq!(b["status"], "succeeded", "{b}");
        assert_eq!(
            result_bits(&a["result"]),
            result_bits(&b["result"]),
            "{name}"
        );
        assert_eq!(a["result"]["phases"], b["result"]["phases"], "{name}");
        assert_eq!(points(&rows_a), points(&rows_b), "{name}: the same points");

        let screen: Vec<&Value> = rows_a.iter().filter(|r| r["phase"] == "screen").collect();
        let phases = &a["result"]["phases"];
        let expected = if name == "exhaustive" { 16 } else { 10 };
        assert_eq!(screen.len(), expected, "{name}");
        assert_eq!(phases["screen"]["evaluations"], expected as u64);
        assert_eq!(phases["screen"]["exhaustive"], name == "exhaustive");
        // Every screened point is a binary layout, each once.
        let layouts: BTreeSet<String> = screen.iter().map(|r| r["x"].to_string()).collect();
        assert_eq!(layouts.len(), expected);
        for r in &screen {
            for x in r["x"].as_array().expect("x") {
                let x = x.as_f64().expect("f64");
                assert!(x == 0.0 || x == std::f64::consts::PI, "{r}");
            }
        }
        // The result is the best point evaluated, no worse than the best layout.
        let best = rows_a
            .iter()
            .filter_map(|r| r["value"].as_f64())
            .fold(f64::INFINITY, f64::min);
        let fun = a["result"]["fun"].as_f64().expect("fun");
        assert_eq!(fun, best);
        assert!(fun <= phases["screen"]["fun"].as_f64().expect("screen fun"));
        // Two polishes from two distinct layouts, each starting on its layout.
        let starts = phases["starts"].as_array().expect("starts");
        assert_eq!(starts.len(), 2);
        assert_ne!(starts[0]["x0"], starts[1]["x0"]);
        assert_eq!(starts[0]["x0"], phases["screen"]["x"]);
        let nfev: u64 = starts
            .iter()
            .map(|s| s["nfev"].as_u64().expect("nfev"))
            .sum();
        assert_eq!(a["result"]["nfev"].as_u64(), Some(rows_a.len() as u64));
        assert_eq!(nfev + expected as u64, rows_a.len() as u64);
        // seq is the rows' order without gaps.
        for (i, r) in rows_b.iter().enumerate() {
            assert_eq!(r["seq"].as_u64(), Some(i as u64));
        }
    }
    one.stop().await;
    for w in three {
        w.stop().await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn multi_start_powell_runs_each_start_as_its_own_search_would() {
    let w = support::worker().await;
    let workers = std::slice::from_ref(&w.url);
    let options = json!({"maxfev": 25, "xtol": 1e-3, "ftol": 1e-3});
    let mut multi = json!({"name": "multi", "experiment": column4(), "band": stripe(2),
                           "optimizer": options.clone()});
    multi["optimizer"]["starts"] = json!(3);
    multi["optimizer"]["seed"] = json!(11);
    let (m, rows) = run(workers, &multi).await;
    assert_eq!(m["status"], "succeeded", "{m}");
    let starts = m["result"]["phases"]["starts"]
        .as_array()
        .expect("starts")
        .clone();
    assert_eq!(starts.len(), 3);
    assert!(m["result"]["phases"].get("screen").is_none());
    assert_eq!(
        rows.len() as u64,
        m["result"]["nfev"].as_u64().expect("nfev")
    );
    for (k, s) in starts.iter().enumerate() {
        assert_eq!(s["phase"], "powell");
        assert_eq!(s["start"], k as u64);
        // The same start as a job of its own: the same search, bit for bit.
        let mut single = json!({"name": format!("single-{k}"), "experiment": column4(),
                                "band": stripe(2), "optimizer": options.clone()});
        single["optimizer"]["x0"] = s["x0"].clone();
        let (one, _) = run(workers, &single).await;
        assert_eq!(one["status"], "succeeded", "{one}");
        assert_eq!(one["result"]["x"], s["x"], "start {k}");
        assert_eq!(one["result"]["fun"], s["fun"], "start {k}");
        assert_eq!(one["result"]["nfev"], s["nfev"], "start {k}");
        assert_eq!(one["result"]["status"], s["status"], "start {k}");
    }
    let best = starts
        .iter()
        .filter_map(|s| s["fun"].as_f64())
        .fold(f64::INFINITY, f64::min);
    assert!(m["result"]["fun"].as_f64().expect("fun") <= best);
    w.stop().await;
}

/// L = 1e-9 (1 + sum (d - t)^2) with t = (1.2, 1.2, 1.2, 1.0): the layouts with the first
/// three layers dense tie on the last one, and the screen's order (masks) puts last-light
/// (mask 7) first, last-dense (15) second.
fn bowl(d: &[f64]) -> f64 {
    let t = [1.2, 1.2, 1.2, 1.0];
    1e-9 * (1.0 + d.iter().zip(t).map(|(d, t)| (d - t) * (d - t)).sum::<f64>())
}

fn binary(d: &[f64]) -> bool {
    d.iter().all(|&v| v == 0.4 || v == 1.6)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_failed_polish_does_not_fail_the_job_and_the_screen_fills_the_pool() {
    // Refuses every non-binary point whose last layer is dense: the polish from mask 15
    // fails at its first line search, the one from mask 7 goes on.
    let w = stand_in(Duration::from_millis(50), |d| {
        if !binary(d) && d[3] == 1.6 {
            Answer::Reject
        } else {
            Answer::Energy(bowl(d))
        }
    })
    .await;
    let t = TestApp::spawn(std::slice::from_ref(&w.url), |c| c.static_slots = 8).await;
    let id = t.api.create_job(&global("one-fails", json!({}))).await;
    let done = t.api.wait_done(&id, LONG).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let starts = done["result"]["phases"]["starts"]
        .as_array()
        .expect("starts");
    let pi = std::f64::consts::PI;
    assert_eq!(starts[0]["x0"], json!([pi, pi, pi, 0.0]));
    assert_eq!(starts[1]["x0"], json!([pi, pi, pi, pi]));
    assert!(
        starts[0]["status"].as_i64().expect("status") >= 0,
        "{}",
        starts[0]
    );
    assert_eq!(starts[1]["status"], -1, "{}", starts[1]);
    assert!(
        starts[1]["message"]
            .as_str()
            .unwrap_or("")
            .contains("refused"),
        "{}",
        starts[1]
    );
    assert_eq!(done["result"]["fun"], starts[0]["fun"]);
    // The screen's 16 layouts went out together: the stand-in (50 ms each) saw 8 at once
    // (its slots).
    assert_eq!(w.max_in_flight.load(std::sync::atomic::Ordering::SeqCst), 8);
    // Nothing was simulated twice (the homogeneous baseline, the layouts, the polishes).
    assert_eq!(w.most_for_one_point(), 1);
    t.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_global_job_whose_every_layout_fails_ends_failed_with_the_reason() {
    let w = stand_in(Duration::from_millis(1), |d| {
        if binary(d) {
            Answer::Unstable
        } else {
            Answer::Energy(bowl(d))
        }
    })
    .await;
    let t = TestApp::spawn(std::slice::from_ref(&w.url), |_| {}).await;
    let id = t.api.create_job(&global("all-fail", json!({}))).await;
    let done = t.api.wait_done(&id, LONG).await;
    assert_eq!(done["status"], "failed", "{done}");
    let error = done["error"].as_str().unwrap_or("");
    assert!(
        error.contains("every one of the screen's 16 layouts failed"),
        "{error}"
    );
    t.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_large_screen_does_not_starve_a_powell_job_submitted_after_it() {
    // One slot, 10 ms per point: the global job's 64 layouts take 0.64 s at least.
    let w = stand_in(Duration::from_millis(10), |d| {
        Answer::Energy(bowl(&d[..4.min(d.len())]))
    })
    .await;
    let t = TestApp::spawn(std::slice::from_ref(&w.url), |_| {}).await;
    let mut big = global("big", json!({}));
    big["experiment"] =
        json!({"column": {"k": 2, "n": 12, "buffer": 1, "crystal": 6, "detector": 3}});
    let big_id = t.api.create_job(&big).await;
    support::wait_for_screen(&t.api, &big_id, 1, LONG).await;
    let small = json!({"name": "small", "experiment": column4(), "band": stripe(2),
                       "optimizer": {"maxfev": 3}});
    let small_id = t.api.create_job(&small).await;
    let done = t.api.wait_done(&small_id, LONG).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    // When the Powell job is done, the screen is still under way: the queue took turns.
    let big_view = t.api.job(&big_id).await;
    let progress = &big_view["progress"];
    assert_eq!(progress["phase"], "screen", "{big_view}");
    assert!(
        progress["screen_done"].as_u64().expect("done") < 64,
        "{big_view}"
    );
    assert_eq!(progress["screen_total"], 64);
    t.stop().await;
}

fn counter(metrics: &str, source: &str) -> u64 {
    let prefix = format!("coordinator_evaluations_total{{source=\"{source}\"}} ");
    metrics
        .lines()
        .find_map(|l| l.strip_prefix(prefix.as_str()))
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no {source} counter in {metrics}"))
}

/// SIGKILL in the middle of a global search (two workers, so several evaluations are in
/// flight when it dies): the restarted coordinator ends with the uninterrupted run's result
/// and points, bit for bit, and simulates none of the points it had stored.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_killed_global_search_resumes_bit_identically() {
    let workers = [support::worker().await, support::worker().await];
    let urls: Vec<String> = workers.iter().map(|w| w.url.clone()).collect();
    let spec = global("killed", json!({"polish": 3}));
    let (reference, reference_rows) = run(&urls, &spec).await;
    assert_eq!(reference["status"], "succeeded", "{reference}");
    let total = reference_rows.len() as u64;
    assert!(total > 40, "long enough to interrupt: {total}");

    for kill_at in [6, 30] {
        let dir = tempfile::tempdir().expect("dir");
        let db = support::file(&dir, "killed.db");
        let mut first = support::Process::serve(&db, &urls, &[]);
        let id = first.api.create_job(&spec).await;
        first.api.wait_evaluations(&id, kill_at, LONG).await;
        first.kill();
        // Let the evaluations that were in flight finish on the workers before counting.
        tokio::time::sleep(Duration::from_millis(500)).await;
        let mut sims_at_kill = 0;
        for u in &urls {
            sims_at_kill += support::simulations(u).await;
        }

        let second = support::Process::serve(&db, &urls, &[]);
        let done = second.api.wait_done(&id, LONG).await;
        assert_eq!(done["status"], "succeeded", "{done}");
        assert_eq!(
            result_bits(&done["result"]),
            result_bits(&reference["result"])
        );
        assert_eq!(done["result"]["phases"], reference["result"]["phases"]);
        let rows = second.api.evaluations(&id).await;
        assert_eq!(points(&rows), points(&reference_rows), "kill at {kill_at}");
        let metrics = second.api.get_text("/metrics").await;
        let (replayed, fresh, cached) = (
            counter(&metrics, "replay"),
            counter(&metrics, "worker"),
            counter(&metrics, "cache"),
        );
        assert!(replayed >= kill_at, "{metrics}");
        assert_eq!(replayed + fresh + cached, total, "{metrics}");
        let mut sims = 0;
        for u in &urls {
            sims += support::simulations(u).await;
        }
        assert_eq!(
            sims - sims_at_kill,
            fresh,
            "kill at {kill_at}: a stored point simulated again"
        );
    }
    for w in workers {
        w.stop().await;
    }
}

/// Group commit: rows recorded at once are numbered 0, 1, 2, ... in commit order without
/// gaps, every caller gets its own row's seq, and callers that go away mid-commit (a
/// cancelled search) lose nobody else's row.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn concurrent_rows_are_committed_together_and_numbered_without_gaps() {
    use coordinator::store::{NewEvaluation, Store};
    let dir = tempfile::tempdir().expect("dir");
    let store = Store::open(&dir.path().join("s.db"), true)
        .await
        .expect("open");
    store.insert_job("j", "j", "{}", "fp").await.expect("job");
    let row = |step: u64| NewEvaluation {
        job_id: "j".into(),
        phase: proto::Phase::Screen,
        start: 0,
        step,
        x: vec![step as f64],
        densities: vec![1.0],
        bands: Vec::new(),
        band_energy: 1.0,
        objective_energies: None,
        value: step as f64,
        gradient: None,
        source: proto::EvaluationSource::Worker,
        worker: None,
        elapsed_s: 0.0,
        time_step: None,
        steps: None,
        failure: None,
    };
    let mut kept = tokio::task::JoinSet::new();
    let mut dropped = Vec::new();
    for step in 0..200u64 {
        let (s, r) = (store.clone(), row(step));
        let task =
            tokio::spawn(async move { s.record(&r, None, None).await.map(|seq| (step, seq)) });
        if step % 7 == 3 {
            task.abort();
            dropped.push(step);
        } else {
            kept.spawn(async move { task.await.expect("task") });
        }
    }
    let mut got = Vec::new();
    while let Some(r) = kept.join_next().await {
        got.push(r.expect("join").expect("recorded"));
    }
    tokio::time::sleep(Duration::from_millis(200)).await;
    let rows = store.replay("j").await.expect("rows");
    // Every kept row is stored with the seq its caller was given; an aborted caller's row
    // may or may not be (its commit may already have been under way).
    for (step, seq) in &got {
        let r = rows
            .iter()
            .find(|r| r.step == *step)
            .expect("kept row stored");
        assert_eq!(r.seq, *seq);
    }
    assert!(rows.len() >= got.len() && rows.len() <= 200);
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r.seq, i as u64, "gap before seq {}", r.seq);
        assert_eq!(r.value, r.step as f64);
    }
    assert!(!dropped.is_empty());
    store.close().await;
}

/// Cancel in the middle of the screen, then resume: the same points and result as an
/// uninterrupted run, and no stored point asked of the worker again (the evaluations in
/// flight when the cancel reaches the searches are abandoned and asked again, once).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_cancelled_global_search_resumes_to_the_same_result() {
    let w = stand_in(Duration::from_millis(5), |d| Answer::Energy(bowl(d))).await;
    let spec = global("cancel", json!({"polish": 3}));
    let reference = {
        let w = stand_in(Duration::ZERO, |d| Answer::Energy(bowl(d))).await;
        run(std::slice::from_ref(&w.url), &spec).await
    };
    let t = TestApp::spawn(std::slice::from_ref(&w.url), |c| c.static_slots = 2).await;
    let id = t.api.create_job(&spec).await;
    support::wait_for_screen(&t.api, &id, 4, LONG).await;
    let (s, v) = t
        .api
        .post(&format!("/v1/jobs/{id}/cancel"), &json!({}))
        .await;
    assert_eq!(s, 200, "{v}");
    let cancelled = t.api.job(&id).await;
    assert_eq!(cancelled["status"], "cancelled", "{cancelled}");
    let at_cancel = t.api.evaluations(&id).await;
    assert!(
        at_cancel.len() < reference.1.len(),
        "cancelled before the end"
    );
    let (s, v) = t
        .api
        .post(&format!("/v1/jobs/{id}/resume"), &json!({}))
        .await;
    assert_eq!(s, 200, "{v}");
    let done = t.api.wait_done(&id, LONG).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(
        result_bits(&done["result"]),
        result_bits(&reference.0["result"])
    );
    assert_eq!(points(&t.api.evaluations(&id).await), points(&reference.1));
    let twice: Vec<String> = w
        .seen
        .lock()
        .expect("lock")
        .iter()
        .filter(|(_, &n)| n > 1)
        .map(|(d, _)| d.clone())
        .collect();
    // Abandoned points are the ones the worker had (or was sent while the stop reached
    // every task); each is asked at most once more.
    assert!(w.most_for_one_point() <= 2, "{twice:?}");
    for r in &at_cancel {
        let d: Vec<f64> = serde_json::from_value(r["densities"].clone()).expect("densities");
        assert!(
            !twice.contains(&format!("{d:?}")),
            "stored point {d:?} simulated again"
        );
    }
    t.stop().await;
}

/// A screen larger than its window (1,024 layouts out at once) keeps at most that many
/// waiting in the pool's queue, and still evaluates every layout once.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_large_screen_keeps_a_bounded_number_of_evaluations_queued() {
    let w = stand_in(Duration::ZERO, |d| Answer::Energy(bowl(&d[..4]))).await;
    let t = TestApp::spawn(std::slice::from_ref(&w.url), |_| {}).await;
    let mut spec = global("window", json!({"polish": 1, "maxfev": 1}));
    spec["experiment"] =
        json!({"column": {"k": 2, "n": 17, "buffer": 1, "crystal": 11, "detector": 3}});
    let id = t.api.create_job(&spec).await;
    let mut most = 0u64;
    loop {
        let queued = t
            .api
            .metric("coordinator_dispatch_queue")
            .await
            .unwrap_or(0.0) as u64;
        most = most.max(queued);
        let v = t.api.job(&id).await;
        if v["status"] != "queued" && v["status"] != "running" {
            assert_eq!(v["status"], "succeeded", "{v}");
            break;
        }
        tokio::time::sleep(Duration::from_millis(2)).await;
    }
    assert!(most > 100, "the screen should queue many: {most}");
    assert!(most <= 1024, "queued {most}");
    assert_eq!(w.most_for_one_point(), 1);
    assert_eq!(
        w.requests(),
        2048 + 1,
        "every layout and the baseline, once"
    );
    t.stop().await;
}

/// A multi-start job whose every search fails ends failed, saying why; the job does not
/// fail while one search still stands.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_multi_start_job_whose_every_search_fails_ends_failed_with_the_reason() {
    // Only the homogeneous column (the baseline, and start 0's first point) is answered.
    let w = stand_in(Duration::from_millis(1), |d| {
        if d.iter().all(|&v| v == 1.0) {
            Answer::Energy(bowl(d))
        } else {
            Answer::Reject
        }
    })
    .await;
    let t = TestApp::spawn(std::slice::from_ref(&w.url), |_| {}).await;
    let spec = json!({"name": "all-fail", "experiment": column4(), "band": stripe(2),
                      "optimizer": {"starts": 3, "maxfev": 20}});
    let id = t.api.create_job(&spec).await;
    let done = t.api.wait_done(&id, LONG).await;
    assert_eq!(done["status"], "failed", "{done}");
    let error = done["error"].as_str().unwrap_or("");
    assert!(
        error.contains("none of the 3 Powell searches") && error.contains("refused"),
        "{error}"
    );
    t.stop().await;
}

// ---------------------------------------------------------------------------------------
// L-BFGS-B: over the densities, with the gradient every evaluation carries.

/// [`bowl`] with its gradient in the densities, every band alike.
fn smooth_bowl(d: &[f64]) -> Answer {
    let t = [1.2, 1.2, 1.2, 1.0];
    let g = d.iter().zip(t).map(|(d, t)| 2e-9 * (d - t)).collect();
    Answer::Smooth(bowl(d), g)
}

/// A smooth objective L-BFGS-B takes many steps over (quartic terms and a coupling of
/// neighbours; its minimum `t` inside the box), with its gradient, every band alike.
fn quartic(d: &[f64]) -> Answer {
    let t = [1.2, 0.7, 1.3, 1.0];
    let e: Vec<f64> = d.iter().zip(t).map(|(d, t)| d - t).collect();
    let mut l = 1.0;
    let mut g = vec![0.0; d.len()];
    for i in 0..e.len() {
        l += e[i].powi(4);
        g[i] += 4.0 * e[i].powi(3);
        if i + 1 < e.len() {
            let c = e[i] - e[i + 1];
            l += 3.0 * c * c;
            g[i] += 6.0 * c;
            g[i + 1] -= 6.0 * c;
        }
    }
    Answer::Smooth(1e-9 * l, g.iter().map(|v| 1e-9 * v).collect())
}

/// Every row's identity and what its search was given, exactly: the densities asked for,
/// the value and the gradient (without `seq`, the commit order).
fn given(rows: &[Value]) -> BTreeSet<(String, u64, u64, String, String, String, String)> {
    rows.iter()
        .map(|r| {
            (
                r["phase"].as_str().unwrap_or("?").to_owned(),
                r["start"].as_u64().unwrap_or(u64::MAX),
                r["step"].as_u64().unwrap_or(u64::MAX),
                r["x"].to_string(),
                r["densities"].to_string(),
                r["value"].to_string(),
                r["gradient"].to_string(),
            )
        })
        .collect()
}

fn floats(v: &Value) -> Vec<f64> {
    serde_json::from_value(v.clone()).expect("numbers")
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// A real worker: the search runs over the densities within `density_range`, every row
/// carries `d value / d densities`, which is the worker's `band_gradient` row of the job's
/// band over the baseline, bit for bit; the result has `jac` (the gradient at its point)
/// and `njev` instead of `direc`, and `x` is its densities mapped back.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_lbfgsb_job_searches_the_densities_with_the_workers_gradient() {
    let w = support::worker().await;
    let t = TestApp::spawn(std::slice::from_ref(&w.url), |_| {}).await;
    let spec = json!({"name": "lbfgsb", "experiment": column4(), "band": stripe(2),
                      "optimizer": {"method": "lbfgsb", "maxfun": 6}});
    let id = t.api.create_job(&spec).await;
    let done = t.api.wait_done(&id, LONG).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let stored = t.app.store().existing_job(&id).await.expect("job");
    let stored: Value = serde_json::from_str(&stored.spec).expect("spec");
    let o = &stored["optimizer"];
    assert_eq!(
        (o["maxcor"].clone(), o["gtol"].clone(), o["maxls"].clone()),
        (json!(10), json!(1e-5), json!(20)),
        "SciPy's defaults, stored: {o}"
    );
    let r = &done["result"];
    assert!(r.get("direc").is_none(), "{r}");
    assert!(
        r["status"].as_i64().is_some_and(|s| (0..=2).contains(&s)),
        "{r}"
    );
    let rows = t.api.evaluations(&id).await;
    assert_eq!(r["nfev"].as_u64(), Some(rows.len() as u64));
    assert_eq!(r["njev"], r["nfev"]);
    // maxfun is checked between iterations, as SciPy does: one line search may pass it.
    assert!(rows.len() >= 2 && rows.len() <= 6 + 20, "{}", rows.len());
    for (i, row) in rows.iter().enumerate() {
        assert_eq!(row["phase"], "lbfgsb", "{row}");
        assert_eq!(
            (row["start"].as_u64(), row["step"].as_u64()),
            (Some(0), Some(i as u64))
        );
        let g = floats(&row["gradient"]);
        assert_eq!(g.len(), 4, "{row}");
        assert!(g.iter().all(|v| v.is_finite()), "{row}");
        let d = floats(&row["densities"]);
        assert!(d.iter().all(|v| (0.4..=1.6).contains(v)), "{row}");
        // x is the densities' X: d(x) gives them back.
        let x = floats(&row["x"]);
        for (xi, di) in x.iter().zip(&d) {
            assert!((1.0 - 0.6 * xi.cos() - di).abs() < 1e-12, "{row}");
        }
    }
    // It starts on the homogeneous column, which is the baseline.
    assert_eq!(floats(&rows[0]["densities"]), vec![1.0; 4]);
    assert_eq!(rows[0]["value"], json!(1.0));
    assert!(floats(&rows[0]["gradient"]).iter().any(|g| *g != 0.0));
    // The result is one of its points, with that point's gradient.
    let at = rows
        .iter()
        .find(|row| row["densities"] == r["densities"])
        .expect("the result's densities were evaluated");
    assert_eq!(bits(&floats(&r["jac"])), bits(&floats(&at["gradient"])));
    assert_eq!(r["fun"], at["value"]);
    assert_eq!(r["x"], at["x"]);

    // The stored gradient is the worker's, over the baseline: asked again directly, with
    // the bands the coordinator asks (the job's first, then the other stripes).
    let last = rows.last().expect("rows");
    let mut bands = vec![stripe(2)];
    bands.extend([1, 3, 4, 5].map(stripe));
    let (s, answer) = support::Api::new(&w.url)
        .post(
            "/v1/evaluate",
            &json!({"experiment": column4(), "densities": last["densities"], "bands": bands,
                    "gradient": true}),
        )
        .await;
    assert_eq!(s, 200, "{answer}");
    let baseline = done["baseline"].as_f64().expect("baseline");
    let band_gradient = floats(&answer["band_gradient"][0]);
    let want: Vec<f64> = band_gradient.iter().map(|g| g / baseline).collect();
    assert_eq!(bits(&floats(&last["gradient"])), bits(&want));
    let energy = answer["band_energy"][0].as_f64().expect("energy");
    assert_eq!(
        last["value"].as_f64().map(f64::to_bits),
        Some((energy / baseline).to_bits())
    );

    // The CSV carries it too, exactly.
    let csv = t
        .api
        .get_text(&format!("/v1/jobs/{id}/evaluations.csv"))
        .await;
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let g0 = header.iter().position(|c| *c == "g0").expect("g0");
    assert_eq!(&header[g0..], &["g0", "g1", "g2", "g3"]);
    let first: Vec<&str> = lines.next().expect("row").split(',').collect();
    let cells: Vec<f64> = first[g0..]
        .iter()
        .map(|c| c.parse().expect("number"))
        .collect();
    assert_eq!(bits(&cells), bits(&floats(&rows[0]["gradient"])));
    t.stop().await;
    w.stop().await;
}

/// Cancel an L-BFGS-B job in the middle, then resume: the same rows (values and gradients)
/// and result as an uninterrupted run, bit for bit, no stored point asked of the worker
/// again. A single search (whose first point is the baseline) and a multi-start one
/// (whose baseline, measured first with the gradient, serves start 0's first point),
/// and a filter (its baselines, one per band, and its chain-rule gradients).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_cancelled_lbfgsb_search_resumes_bit_identically() {
    let options = json!({"method": "lbfgsb", "maxfun": 12, "ftol": 0.0, "gtol": 0.0});
    let mut multi = options.clone();
    multi["starts"] = json!(2);
    multi["seed"] = json!(7);
    for (name, optimizer, searches) in [("single", options.clone(), 1), ("multi", multi, 2)] {
        let spec = json!({"name": name, "experiment": column4(), "band": stripe(2),
                          "optimizer": optimizer});
        cancel_and_resume(&spec, searches).await;
    }
    let filter = json!({"name": "filter", "experiment": column4(),
                        "objective": {"stop": [stripe(2)], "pass": [stripe(1)],
                                      "pass_at_least": 1.0},
                        "optimizer": options});
    cancel_and_resume(&filter, 1).await;
}

async fn cancel_and_resume(spec: &Value, searches: usize) {
    let reference = {
        let w = stand_in(Duration::ZERO, quartic).await;
        run(std::slice::from_ref(&w.url), spec).await
    };
    assert_eq!(reference.0["status"], "succeeded", "{}", reference.0);
    let total = reference.1.len() as u64;
    assert!(total >= 6, "long enough to interrupt: {total}");
    if searches > 1 {
        let starts = reference.0["result"]["phases"]["starts"]
            .as_array()
            .expect("starts")
            .clone();
        assert_eq!(starts.len(), searches);
        assert!(starts.iter().all(|s| s["phase"] == "lbfgsb"), "{starts:?}");
    }
    assert!(reference.1.iter().all(|r| r["gradient"].is_array()));

    let w = stand_in(Duration::from_millis(5), quartic).await;
    let t = TestApp::spawn(std::slice::from_ref(&w.url), |_| {}).await;
    let id = t.api.create_job(spec).await;
    t.api.wait_evaluations(&id, total / 2, LONG).await;
    let (s, v) = t
        .api
        .post(&format!("/v1/jobs/{id}/cancel"), &json!({}))
        .await;
    assert_eq!(s, 200, "{v}");
    let at_cancel = t.api.evaluations(&id).await;
    assert!((at_cancel.len() as u64) < total, "cancelled before the end");
    let (s, v) = t
        .api
        .post(&format!("/v1/jobs/{id}/resume"), &json!({}))
        .await;
    assert_eq!(s, 200, "{v}");
    let done = t.api.wait_done(&id, LONG).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(
        result_bits(&done["result"]),
        result_bits(&reference.0["result"])
    );
    assert_eq!(done["result"], reference.0["result"]);
    assert_eq!(given(&t.api.evaluations(&id).await), given(&reference.1));
    // Points stored before the cancel were replayed, not asked again.
    let seen = w.seen.lock().expect("lock").clone();
    for r in &at_cancel {
        let d = floats(&r["densities"]);
        assert_eq!(seen.get(&format!("{d:?}")), Some(&1), "{d:?} asked again");
    }
    t.stop().await;
}

/// A global job polished by L-BFGS-B: the screen asks for no gradient; each polish starts
/// on a screened layout, whose cached simulation has none, so that point is asked again
/// with the gradient, once; the richer answer then serves a later search that needs it.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_global_job_polishes_with_lbfgsb_and_the_cache_keeps_the_richer_answer() {
    let w = stand_in(Duration::ZERO, smooth_bowl).await;
    let t = TestApp::spawn(std::slice::from_ref(&w.url), |_| {}).await;
    let spec = json!({"name": "global-lbfgsb", "experiment": column4(), "band": stripe(2),
                      "optimizer": {"method": "global", "polish": 2,
                                    "polish_method": "lbfgsb", "maxfun": 10}});
    let id = t.api.create_job(&spec).await;
    let done = t.api.wait_done(&id, LONG).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let r = &done["result"];
    assert!(r.get("direc").is_none() && r["jac"].is_array(), "{r}");
    let phases = &r["phases"];
    assert_eq!(phases["screen"]["evaluations"], 16);
    let starts = phases["starts"].as_array().expect("starts");
    assert_eq!(starts.len(), 2);
    let rows = t.api.evaluations(&id).await;
    for row in &rows {
        match row["phase"].as_str() {
            Some("screen") => assert!(row["gradient"].is_null(), "{row}"),
            Some("polish") => assert_eq!(floats(&row["gradient"]).len(), 4, "{row}"),
            other => panic!("phase {other:?}"),
        }
    }
    // The best point is the bowl's minimum, inside the box, and its jac is its gradient.
    let best = rows
        .iter()
        .filter_map(|row| row["value"].as_f64())
        .fold(f64::INFINITY, f64::min);
    assert_eq!(r["fun"].as_f64(), Some(best));
    let at = rows
        .iter()
        .find(|row| row["densities"] == r["densities"] && row["gradient"].is_array())
        .expect("the result's point, with its gradient");
    assert_eq!(r["jac"], at["gradient"]);
    // Each polish's first point is its layout: simulated for the screen without gradient,
    // then once more with it; nothing else twice.
    for s in starts {
        assert_eq!(s["phase"], "polish");
        let layout: Vec<f64> = floats(&s["x0"])
            .iter()
            .map(|x| 1.0 - 0.6 * x.cos())
            .collect();
        let key = format!("{layout:?}");
        assert_eq!(w.seen.lock().expect("lock").get(&key), Some(&2), "{key}");
        assert_eq!(w.seen_gradient.lock().expect("lock").get(&key), Some(&1));
    }
    let twice = w
        .seen
        .lock()
        .expect("lock")
        .values()
        .filter(|n| **n > 1)
        .count();
    assert_eq!(twice, 2);
    let requests = w.requests();

    // A search from the best layout that needs the gradient is served from the cache now.
    let from = starts[0]["x0"].clone();
    let again = json!({"name": "from-cache", "experiment": column4(), "band": stripe(2),
                       "optimizer": {"method": "lbfgsb", "x0": from, "maxfun": 1}});
    let id = t.api.create_job(&again).await;
    let done = t.api.wait_done(&id, LONG).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let first = &t.api.evaluations(&id).await[0];
    assert_eq!(first["source"], "cache", "{first}");
    let polish_first = rows
        .iter()
        .find(|row| row["phase"] == "polish" && row["start"] == 0 && row["step"] == 0)
        .expect("polish 0 step 0");
    assert_eq!(first["gradient"], polish_first["gradient"]);
    assert_eq!(w.requests(), requests, "nothing simulated again");
    t.stop().await;
}

/// Unstable simulations give L-BFGS-B NaN values and NaN gradients, as SciPy would see
/// them; its line search then fails and it stops abnormally on its last iterate. The job's
/// `fun` is the value at that point (delta), beside its densities and `jac`, and every
/// failed row is stored without a gradient.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_lbfgsb_search_through_unstable_points_ends_on_its_last_good_one() {
    let w = stand_in(Duration::ZERO, |d| {
        if d.iter().all(|&v| v == 1.0) {
            smooth_bowl(d)
        } else {
            Answer::Unstable
        }
    })
    .await;
    let spec = json!({"name": "unstable", "experiment": column4(), "band": stripe(2),
                      "optimizer": {"method": "lbfgsb", "maxfun": 30}});
    let (done, rows) = run(std::slice::from_ref(&w.url), &spec).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let r = &done["result"];
    assert_eq!(r["status"], 2, "{r}");
    assert_eq!(r["densities"], json!([1.0, 1.0, 1.0, 1.0]), "{r}");
    assert_eq!(r["fun"], json!(1.0), "{r}");
    assert_eq!(r["jac"], rows[0]["gradient"], "{r}");
    assert!(rows.len() > 1);
    for row in &rows[1..] {
        assert!(row["value"].is_null() && row["gradient"].is_null(), "{row}");
    }
}

// ---------------------------------------------------------------------------------------
// The ranked screen: bit flips ranked by the gradient (`screen_flips`).

/// Ten crystal layers: 1024 layouts, more than the budgets below, so the screen is seeded.
fn column10() -> Value {
    json!({"column": {"k": 2, "n": 16, "buffer": 1, "crystal": 10, "detector": 3}})
}

/// A separable objective with both signs of slope (its minimum a mixed layout) and a
/// coupling term, with its gradient.
fn tilted(d: &[f64]) -> Answer {
    let w: Vec<f64> = (0..d.len())
        .map(|i| {
            if i % 3 == 1 {
                -1.0
            } else {
                0.4 + 0.1 * i as f64
            }
        })
        .collect();
    let mut l = 10.0;
    let mut g = vec![0.0; d.len()];
    for i in 0..d.len() {
        l += w[i] * d[i];
        g[i] += w[i];
        if i + 1 < d.len() {
            l += 0.05 * d[i] * d[i + 1];
            g[i] += 0.05 * d[i + 1];
            g[i + 1] += 0.05 * d[i];
        }
    }
    Answer::Smooth(1e-9 * l, g.iter().map(|v| 1e-9 * v).collect())
}

/// A global job whose screen ranks flips: gradients are asked at walkers' layouts only (a
/// screen row has one exactly when the walker stood there), the descent reaches the
/// separable minimum's layout within a budget far below 1024, and a cancelled run resumes
/// to the same rows and result, gradients included.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_ranked_screen_asks_gradients_at_its_walkers_and_resumes_bit_identically() {
    let spec = json!({"name": "ranked", "experiment": column10(), "band": stripe(2),
                      "optimizer": {"method": "global", "screen_budget": 120,
                                    "screen_flips": 2, "polish": 1,
                                    "polish_method": "lbfgsb", "maxfun": 6}});
    let reference = {
        let w = stand_in(Duration::ZERO, tilted).await;
        run(std::slice::from_ref(&w.url), &spec).await
    };
    assert_eq!(reference.0["status"], "succeeded", "{}", reference.0);
    let screen: Vec<&Value> = reference
        .1
        .iter()
        .filter(|r| r["phase"] == "screen")
        .collect();
    assert_eq!(screen.len(), 120);
    let with = screen.iter().filter(|r| r["gradient"].is_array()).count();
    assert!(
        with > 0 && with < 60,
        "{with} of 120 screen rows with a gradient"
    );
    // The minimum layout: dense (X = pi) exactly where the slope is negative.
    let target: Vec<f64> = (0..10)
        .map(|i| {
            if i % 3 == 1 {
                std::f64::consts::PI
            } else {
                0.0
            }
        })
        .collect();
    assert!(
        screen.iter().any(|r| floats(&r["x"]) == target),
        "the ranked descent did not reach the minimum's layout"
    );

    let w = stand_in(Duration::from_millis(5), tilted).await;
    let t = TestApp::spawn(std::slice::from_ref(&w.url), |_| {}).await;
    let id = t.api.create_job(&spec).await;
    t.api.wait_evaluations(&id, 50, LONG).await;
    let (s, v) = t
        .api
        .post(&format!("/v1/jobs/{id}/cancel"), &json!({}))
        .await;
    assert_eq!(s, 200, "{v}");
    let (s, v) = t
        .api
        .post(&format!("/v1/jobs/{id}/resume"), &json!({}))
        .await;
    assert_eq!(s, 200, "{v}");
    let done = t.api.wait_done(&id, LONG).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["result"], reference.0["result"]);
    assert_eq!(given(&t.api.evaluations(&id).await), given(&reference.1));
    t.stop().await;
}

/// SPEC section 6's filter, written here apart from the coordinator's own code:
/// `F = mean_s log10 Theta_s + 100 sum_p max(0, log10 tau - log10 Theta_p)^2`.
fn filter_value(l: &[f64], l0: &[f64], stops: usize, tau: f64) -> f64 {
    let log_theta: Vec<f64> = l.iter().zip(l0).map(|(a, b)| (a / b).log10()).collect();
    let mut stop = 0.0;
    for t in &log_theta[..stops] {
        stop += t;
    }
    let mut penalty = 0.0;
    for t in &log_theta[stops..] {
        let short = (tau.log10() - t).max(0.0);
        penalty += short * short;
    }
    stop / stops as f64 + 100.0 * penalty
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * a.abs().max(b.abs()).max(1.0)
}

/// A filter's global search on a real worker: the baselines are the homogeneous column's
/// energies of its bands, every stored value is SPEC's `F` of the row's stored band
/// energies and those baselines, the result's terms are its point's `Theta`s with the
/// floors checked, and the view's best carries the same terms.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_filter_stores_spec_f_of_its_band_energies() {
    let w = support::worker().await;
    let t = TestApp::spawn(std::slice::from_ref(&w.url), |_| {}).await;
    let tau = 0.7;
    let objective = json!({"stop": [stripe(4)], "pass": [stripe(1), stripe(2)],
                           "pass_at_least": tau});
    let spec = json!({"name": "filter", "experiment": column4(), "objective": objective,
                      "optimizer": {"method": "global", "polish": 1, "maxfev": 20,
                                    "xtol": 1e-3, "ftol": 1e-3}});
    let id = t.api.create_job(&spec).await;
    let done = t.api.wait_done(&id, LONG).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["request"]["objective"], objective, "{done}");
    assert!(done["request"].get("band").is_none(), "{done}");

    // The baselines: the homogeneous column's L of each band, asked of the worker directly.
    let bands = [stripe(4), stripe(1), stripe(2)];
    let (s, homogeneous) = support::Api::new(&w.url)
        .post(
            "/v1/evaluate",
            &json!({"experiment": column4(), "densities": [1.0, 1.0, 1.0, 1.0], "bands": bands}),
        )
        .await;
    assert_eq!(s, 200, "{homogeneous}");
    let l0 = floats(&homogeneous["band_energy"]);
    assert_eq!(bits(&floats(&done["baselines"])), bits(&l0));
    assert_eq!(
        done["baseline"].as_f64().map(f64::to_bits),
        Some(l0[0].to_bits())
    );

    let rows = t.api.evaluations(&id).await;
    assert!(
        rows.len() > 16,
        "the screen's 16 layouts and a polish: {}",
        rows.len()
    );
    for row in &rows {
        let l = floats(&row["band_energies"]);
        assert_eq!(l.len(), 3, "{row}");
        assert_eq!(
            row["band_energy"].as_f64().map(f64::to_bits),
            Some(l[0].to_bits())
        );
        let want = filter_value(&l, &l0, 1, tau);
        let got = row["value"].as_f64().expect("value");
        assert!(close(got, want), "{row}: stored {got}, formula {want}");
    }
    // Some layout pays the pass penalty and some does not: the rows tell the terms apart.
    let penalised = rows
        .iter()
        .filter(|r| {
            let l = floats(&r["band_energies"]);
            (1..3).any(|i| l[i] / l0[i] < tau)
        })
        .count();
    assert!(
        penalised > 0 && penalised < rows.len(),
        "{penalised} of {}",
        rows.len()
    );

    let r = &done["result"];
    let at = rows
        .iter()
        .find(|row| row["densities"] == r["densities"])
        .expect("the result's point was evaluated");
    assert_eq!(r["fun"], at["value"]);
    let l = floats(&at["band_energies"]);
    let terms = r["terms"].as_array().expect("terms");
    assert_eq!(terms.len(), 3, "{r}");
    for (i, term) in terms.iter().enumerate() {
        assert_eq!(term["band"], bands[i], "{term}");
        assert_eq!(term["goal"], if i == 0 { "stop" } else { "pass" });
        let theta = l[i] / l0[i];
        assert!(
            close(term["theta"].as_f64().expect("theta"), theta),
            "{term}"
        );
        if i == 0 {
            assert!(term["floor_holds"].is_null(), "{term}");
        } else {
            assert_eq!(term["floor_holds"], json!(theta >= tau), "{term}");
        }
    }
    assert_eq!(done["best"]["fun"], r["fun"]);
    assert_eq!(done["best"]["terms"], r["terms"]);
    t.stop().await;
    w.stop().await;
}

/// `F` of one stop band alone is `log10` of the band job's value, a monotone transform:
/// the global screen ranks the layouts alike and picks the same best layout, and the
/// polished designs end within 1 % of each other's delta.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_one_band_filter_screens_like_the_band_job() {
    let w = support::worker().await;
    let t = TestApp::spawn(std::slice::from_ref(&w.url), |_| {}).await;
    let optimizer = json!({"method": "global", "polish": 2, "maxfev": 40,
                           "xtol": 1e-4, "ftol": 1e-4});
    let band = t
        .api
        .create_job(
            &json!({"name": "band", "experiment": column4(), "band": stripe(2),
                            "optimizer": optimizer}),
        )
        .await;
    let filter = t
        .api
        .create_job(&json!({"name": "filter", "experiment": column4(),
                            "objective": {"stop": [stripe(2)]}, "optimizer": optimizer}))
        .await;
    let band = t.api.wait_done(&band, LONG).await;
    let filter = t.api.wait_done(&filter, LONG).await;
    assert_eq!(band["status"], "succeeded", "{band}");
    assert_eq!(filter["status"], "succeeded", "{filter}");
    let (b, f) = (&band["result"], &filter["result"]);
    assert_eq!(
        b["phases"]["screen"]["x"], f["phases"]["screen"]["x"],
        "the same best layout"
    );
    let screened = b["phases"]["screen"]["fun"].as_f64().expect("fun");
    let screened_f = f["phases"]["screen"]["fun"].as_f64().expect("fun");
    assert!(
        close(screened.log10(), screened_f),
        "{screened} {screened_f}"
    );
    let delta = b["fun"].as_f64().expect("delta");
    let delta_f = 10f64.powf(f["fun"].as_f64().expect("F"));
    assert!(
        (delta_f - delta).abs() <= 0.01 * delta,
        "band job delta {delta}, filter's 10^F {delta_f}"
    );
    // Its term is the band's Theta: 10^F.
    let theta = f["terms"][0]["theta"].as_f64().expect("theta");
    assert!(close(theta, delta_f), "{theta} {delta_f}");
    t.stop().await;
    w.stop().await;
}

/// L-BFGS-B on a filter: every row's gradient is `dF / dd` by the chain rule from the
/// worker's band gradients of every objective band, asked again directly here.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_lbfgsb_filter_takes_the_chain_rule_of_the_band_gradients() {
    let w = support::worker().await;
    let t = TestApp::spawn(std::slice::from_ref(&w.url), |_| {}).await;
    let tau: f64 = 0.9;
    let spec = json!({"name": "filter-lbfgsb", "experiment": column4(),
                      "objective": {"stop": [stripe(2)], "pass": [stripe(1)],
                                    "pass_at_least": tau},
                      "optimizer": {"method": "lbfgsb", "maxfun": 5}});
    let id = t.api.create_job(&spec).await;
    let done = t.api.wait_done(&id, LONG).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let l0 = floats(&done["baselines"]);
    let rows = t.api.evaluations(&id).await;
    assert!(rows.len() >= 2, "{}", rows.len());
    let worker = support::Api::new(&w.url);
    let mut penalised = 0;
    for row in &rows {
        let (s, answer) = worker
            .post(
                "/v1/evaluate",
                &json!({"experiment": column4(), "densities": row["densities"],
                        "bands": [stripe(2), stripe(1)], "gradient": true}),
            )
            .await;
        assert_eq!(s, 200, "{answer}");
        let l = floats(&answer["band_energy"]);
        assert_eq!(bits(&floats(&row["band_energies"])), bits(&l));
        let g: Vec<Vec<f64>> = (0..2)
            .map(|b| floats(&answer["band_gradient"][b]))
            .collect();
        // dF/dd_i = g_s / (L_s ln 10) - 200 shortfall g_p / (L_p ln 10).
        let ln10 = std::f64::consts::LN_10;
        let short = (tau.log10() - (l[1] / l0[1]).log10()).max(0.0);
        penalised += usize::from(short > 0.0);
        let want: Vec<f64> = (0..4)
            .map(|i| g[0][i] / (l[0] * ln10) - 200.0 * short * g[1][i] / (l[1] * ln10))
            .collect();
        let got = floats(&row["gradient"]);
        let scale = want.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for i in 0..4 {
            assert!(
                (got[i] - want[i]).abs() <= 1e-12 * scale,
                "{row}: gradient[{i}] {} against the chain rule {}",
                got[i],
                want[i]
            );
        }
    }
    // The pass band's penalty term took part (its Theta fell under the floor somewhere).
    assert!(
        penalised > 0,
        "no row under the floor: the test would not see that term"
    );
    t.stop().await;
    w.stop().await;
}
