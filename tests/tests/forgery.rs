//! Untrusted workers (API.md `GET /v1/workers`, `--verify-fraction`): a registered worker
//! that forges band energies changes no result. It is caught by re-evaluation on a trusted
//! worker and quarantined, or removed with `?purge=true`; either way everything it produced
//! is undone and the job ends bit-identical to a run that never saw it.

#![allow(clippy::unwrap_used)]

use std::path::Path;
use std::time::Duration;

use e2e::{coordinator, result_bits, worker, Api, Forger, Lie, Proc};
use serde_json::{json, Value};

const LONG: Duration = Duration::from_secs(180);

/// A Powell search of a few hundred evaluations of milliseconds each, so that a forger
/// taking every other one lies many times.
fn job() -> Value {
    json!({"name": "forged",
           "experiment": {"column": {"k": 2, "n": 10, "buffer": 1, "crystal": 4, "detector": 3}},
           "band": {"omega": [0.0, 2.0], "mu_over_pi": [0.2, 0.4]},
           "optimizer": {"maxfev": 200, "xtol": 1e-6, "ftol": 1e-6}})
}

/// The values the search was given, in order, as bits.
async fn values(api: &Api, id: &str) -> Vec<(Vec<u64>, u64)> {
    api.evaluations(id)
        .await
        .iter()
        .map(|r| {
            let x = r["x"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap().to_bits())
                .collect();
            (x, r["value"].as_f64().map_or(u64::MAX, f64::to_bits))
        })
        .collect()
}

fn serve(db: &Path, trusted: &str, extra: &[&str]) -> Proc {
    let mut args = vec!["--worker", trusted, "--worker-expiry", "600"];
    args.extend_from_slice(extra);
    coordinator(db, &args, &[])
}

async fn register(api: &Api, url: &str) {
    let (s, v) = api
        .post("/v1/workers", &json!({"url": url, "slots": 1}))
        .await;
    assert_eq!(s, 200, "{v}");
    assert_eq!(v["trust"], "untrusted", "{v}");
}

async fn worker_view(api: &Api, url: &str) -> Value {
    api.workers()
        .await
        .into_iter()
        .find(|w| w["url"] == json!(url))
        .unwrap_or(Value::Null)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn forged_values_are_caught_or_purged_and_every_job_ends_as_a_clean_run() {
    let dir = tempfile::tempdir().unwrap();
    let trusted = worker(1, &[]);
    let behind = worker(1, &[]);

    // The clean run: the trusted worker alone.
    let clean = serve(&dir.path().join("clean.db"), &trusted.url, &[]);
    let id = clean.api.create_job(&job()).await;
    let done = clean.api.wait_done(&id, LONG).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let want = result_bits(&done["result"]);
    let want_rows = values(&clean.api, &id).await;
    assert!(want_rows.len() > 100, "{} evaluations", want_rows.len());

    // 1. A forger that lies on every answer (band energies 1e-6 of the truth): its first
    // value would be the baseline, so it is checked at once.
    // 2. One that lies once in fifty: its honest values are stored (a few checked), and its
    // 50th is a new best, checked, caught; the rows from its first one are undone.
    for (name, lie) in [("always", Lie::Always), ("one in fifty", Lie::EveryNth(50))] {
        let forger = Forger::start(&behind.url, lie, 1e-6);
        let c = serve(&dir.path().join(format!("{name}.db")), &trusted.url, &[]);
        register(&c.api, &forger.url).await;
        let id = c.api.create_job(&job()).await;
        // The search may finish before the undo the quarantine set off has rolled it back:
        // done is succeeded with no row of the forger's left.
        let t0 = std::time::Instant::now();
        let done = loop {
            let done = c.api.job(&id).await;
            if done["status"] == "succeeded"
                && worker_view(&c.api, &forger.url).await["trust"] == "quarantined"
                && c.api
                    .evaluations(&id)
                    .await
                    .iter()
                    .all(|r| r["worker"] != json!(forger.url))
            {
                break done;
            }
            assert!(t0.elapsed() < LONG, "{name}: not done and undone: {done}");
            tokio::time::sleep(Duration::from_millis(100)).await;
        };
        assert!(forger.lies() >= 1, "{name}: the forger never lied");
        assert_eq!(result_bits(&done["result"]), want, "{name}: {done}");
        assert_eq!(values(&c.api, &id).await, want_rows, "{name}");
        let w = worker_view(&c.api, &forger.url).await;
        assert_eq!(w["trust"], "quarantined", "{name}: {w}");
        assert!(w["mismatches"].as_u64() >= Some(1), "{name}: {w}");
        assert!(
            w["quarantine_reason"]
                .as_str()
                .is_some_and(|r| r.contains("band_energy")),
            "{name}: {w}"
        );
        if let Lie::EveryNth(_) = lie {
            assert!(forger.evaluations() >= 50, "{name}");
        }
    }

    // 3. A forger that makes values worse (never a best, never checked with
    // --verify-fraction 0) spoils the search; `DELETE ?purge=true` names the job, rolls it
    // back to before the forger's first row, and it ends as the clean run.
    let forger = Forger::start(&behind.url, Lie::After(1), 1e3);
    let c = serve(
        &dir.path().join("purge.db"),
        &trusted.url,
        &["--verify-fraction", "0"],
    );
    register(&c.api, &forger.url).await;
    let id = c.api.create_job(&job()).await;
    let spoiled = c.api.wait_done(&id, LONG).await;
    assert!(forger.lies() >= 1, "the forger never lied");
    assert_ne!(
        values(&c.api, &id).await,
        want_rows,
        "the forgery went unnoticed"
    );
    assert_eq!(worker_view(&c.api, &forger.url).await["trust"], "untrusted");
    let segment: String = forger
        .url
        .bytes()
        .map(|b| match b {
            b':' => "%3A".to_owned(),
            b'/' => "%2F".to_owned(),
            _ => (b as char).to_string(),
        })
        .collect();
    let (s, removal) = c
        .api
        .delete(&format!("/v1/workers/{segment}?purge=true"))
        .await;
    assert_eq!(s, 200, "{removal}");
    assert_eq!(
        removal["jobs"],
        json!([id]),
        "{removal} (spoiled: {spoiled})"
    );
    assert!(
        removal["purged_simulations"].as_u64() >= Some(1),
        "{removal}"
    );
    let done = c.api.wait_done(&id, LONG).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(result_bits(&done["result"]), want, "{done}");
    assert_eq!(values(&c.api, &id).await, want_rows);
}
