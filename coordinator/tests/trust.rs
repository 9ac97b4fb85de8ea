//! Trust boundaries (issue 17): registration takes its own credential and nothing else,
//! never rewrites a static worker, refuses addresses with credentials and absurd sizes; a
//! worker can be removed with the cache entries it produced.

mod support;

use std::time::Duration;

use serde_json::{json, Value};
use support::{stripe, tiny, Api, TestApp};

const LONG: Duration = Duration::from_secs(120);

fn job(name: &str, maxfev: u64) -> Value {
    json!({"name": name, "experiment": tiny(), "band": stripe(4),
           "optimizer": {"maxfev": maxfev, "xtol": 1e-3, "ftol": 1e-3}})
}

fn registration(url: &str, slots: u64) -> Value {
    json!({"url": url, "slots": slots})
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn registration_takes_its_own_token_and_grants_nothing_else() {
    let t = TestApp::spawn(&["http://127.0.0.1:9".to_owned()], |c| {
        c.token = Some("user-token".into());
        c.register_token = Some("join-token".into());
        c.static_slots = 2;
    })
    .await;
    let w = support::worker().await;
    let user = Api::new(&t.api.url).with_token("user-token");
    let joiner = Api::new(&t.api.url).with_token("join-token");
    // The user's token does not register; the registration token does not read.
    let (s, _) = user.post("/v1/workers", &registration(&w.url, 1)).await;
    assert_eq!(s, 401);
    let (s, _) = joiner.get("/v1/jobs").await;
    assert_eq!(s, 401);
    let (s, _) = joiner.post("/v1/jobs", &job("planted", 3)).await;
    assert_eq!(s, 401);
    let (s, v) = joiner.post("/v1/workers", &registration(&w.url, 1)).await;
    assert_eq!(s, 200, "{v}");
    // A registration never changes a static worker.
    let (s, v) = joiner
        .post("/v1/workers", &registration("http://127.0.0.1:9", 64))
        .await;
    assert_eq!(s, 409, "{v}");
    let (_, ws) = user.get("/v1/workers").await;
    let fixed = ws
        .as_array()
        .expect("workers")
        .iter()
        .find(|w| w["url"] == "http://127.0.0.1:9")
        .cloned()
        .expect("the static worker");
    assert_eq!(fixed["slots"], 2);
    // Addresses and sizes.
    for (body, field) in [
        (registration("http://user:pw@127.0.0.1:7", 1), "url"),
        (
            registration(&format!("http://127.0.0.1:7/{}", "a".repeat(3000)), 1),
            "url",
        ),
        (registration("http://127.0.0.1:7", 1025), "slots"),
        (registration("http://127.0.0.1:7", 0), "slots"),
    ] {
        let (s, v) = joiner.post("/v1/workers", &body).await;
        assert_eq!(s, 400, "{body}: {v}");
        let m = v["error"]["message"].as_str().unwrap_or("");
        assert!(m.starts_with(field), "{m}");
    }
    // A JSON body must say it is JSON (415 otherwise, nothing stored).
    for content_type in [
        None,
        Some("text/plain"),
        Some("application/x-www-form-urlencoded"),
    ] {
        let (s, v) = user
            .post_body("/v1/jobs", content_type, job("typed", 3).to_string())
            .await;
        assert_eq!(s, 415, "{content_type:?}: {v}");
        assert_eq!(v["error"]["code"], "unsupported_media_type", "{v}");
    }
    let (s, v) = user
        .post_body(
            "/v1/jobs",
            Some("application/json; charset=utf-8"),
            job("typed", 3).to_string(),
        )
        .await;
    assert_eq!(s, 201, "{v}");
    let (_, jobs) = user.get("/v1/jobs").await;
    assert_eq!(jobs.as_array().map(Vec::len), Some(1), "{jobs}");
    // The scheme's name is case-insensitive.
    let r = reqwest::Client::new()
        .get(format!("{}/v1/jobs", t.api.url))
        .header("authorization", "bearer user-token")
        .send()
        .await
        .expect("send");
    assert_eq!(r.status(), 200);
    t.stop().await;
    w.stop().await;

    // PCO_TOKEN without PCO_REGISTER_TOKEN: registration is closed.
    let t = TestApp::spawn(&[], |c| c.token = Some("user-token".into())).await;
    let user = Api::new(&t.api.url).with_token("user-token");
    let (s, _) = user
        .post("/v1/workers", &registration("http://127.0.0.1:8", 1))
        .await;
    assert_eq!(s, 401);
    t.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_removed_worker_takes_its_cache_entries_with_it() {
    let w = support::worker().await;
    // Registered workers trusted: after the purge the worker comes back by registering,
    // and with no second worker nothing could check it (tests/tests/forgery.rs does).
    let t = TestApp::spawn(std::slice::from_ref(&w.url), |c| {
        c.pool.trust_registered = true;
    })
    .await;
    let first = t.api.create_job(&job("before", 6)).await;
    let before = t.api.wait_done(&first, LONG).await;
    assert_eq!(before["status"], "succeeded");
    let sims = support::simulations(&w.url).await;
    // The same job again is served from the cache: nothing simulated.
    let again = t.api.create_job(&job("cached", 6)).await;
    assert_eq!(t.api.wait_done(&again, LONG).await["status"], "succeeded");
    assert_eq!(support::simulations(&w.url).await, sims);

    let encoded: String = w
        .url
        .bytes()
        .map(|b| match b {
            b'a'..=b'z' | b'A'..=b'Z' | b'0'..=b'9' | b'.' | b'-' | b'_' => (b as char).to_string(),
            _ => format!("%{b:02X}"),
        })
        .collect();
    let client = reqwest::Client::new();
    let r = client
        .delete(format!("{}/v1/workers/{encoded}?purge=true", t.api.url))
        .send()
        .await
        .expect("delete");
    assert_eq!(r.status(), 200);
    let removed: Value = r.json().await.expect("json");
    assert_eq!(removed["url"], json!(w.url));
    assert!(
        removed["purged_simulations"]
            .as_u64()
            .is_some_and(|n| n > 0),
        "{removed}"
    );
    // Both jobs are named: the first simulated on it, the second was served from its cache
    // entries. Every row of theirs used one, so both are rolled back to their start, to
    // resume by themselves once a worker is there.
    let jobs = removed["jobs"].as_array().expect("jobs");
    assert!(jobs.contains(&json!(first)), "{removed}");
    assert!(jobs.contains(&json!(again)), "{removed}");
    for id in [&first, &again] {
        assert!(t.api.evaluations(id).await.is_empty(), "{id}");
        let j = t.api.job(id).await;
        assert!(j["status"] == "queued" || j["status"] == "running", "{j}");
        assert!(j["result"].is_null(), "{j}");
    }
    let (_, ws) = t.api.get("/v1/workers").await;
    assert_eq!(ws, json!([]));
    // Unknown worker; bad query.
    let (s, v) = t.api.get("/v1/workers").await;
    assert_eq!(s, 200, "{v}");
    let r = client
        .delete(format!(
            "{}/v1/workers/http%3A%2F%2F127.0.0.1%3A1",
            t.api.url
        ))
        .send()
        .await
        .expect("delete");
    assert_eq!(r.status(), 404);
    let r = client
        .delete(format!("{}/v1/workers/{encoded}?purge=maybe", t.api.url))
        .send()
        .await
        .expect("delete");
    assert_eq!(r.status(), 400);

    // Back in the pool, the purged points are simulated again, not served from the cache.
    let (s, _) = t.api.post("/v1/workers", &registration(&w.url, 1)).await;
    assert_eq!(s, 200);
    let third = t.api.create_job(&job("after", 6)).await;
    assert_eq!(t.api.wait_done(&third, LONG).await["status"], "succeeded");
    assert!(support::simulations(&w.url).await > sims);
    // The rolled-back jobs ended as they had.
    for id in [&first, &again] {
        let done = t.api.wait_done(id, LONG).await;
        assert_eq!(done["status"], "succeeded", "{done}");
        assert_eq!(done["result"], before["result"], "{id}");
    }
    t.stop().await;
    w.stop().await;
}

/// Issue 24: the coordinator presents to worker URL `u` the bearer derived for `u`, never
/// `PCO_WORKER_TOKEN` itself (a registrant naming any URL learned the token every worker
/// accepted), and the path to a real worker with that token still works.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_coordinator_presents_only_the_bearer_derived_for_each_url() {
    use tokio::io::{AsyncReadExt as _, AsyncWriteExt as _};
    // A listener that records the Authorization header of every request it gets.
    let spy = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind");
    let spy_url = format!("http://{}", spy.local_addr().expect("addr"));
    let (seen_tx, mut seen_rx) = tokio::sync::mpsc::unbounded_channel::<String>();
    tokio::spawn(async move {
        while let Ok((mut s, _)) = spy.accept().await {
            let seen_tx = seen_tx.clone();
            tokio::spawn(async move {
                let mut buf = Vec::new();
                let mut chunk = [0u8; 4096];
                while !buf.windows(4).any(|w| w == b"\r\n\r\n") {
                    match s.read(&mut chunk).await {
                        Ok(0) | Err(_) => return,
                        Ok(n) => buf.extend_from_slice(&chunk[..n]),
                    }
                }
                let head = String::from_utf8_lossy(&buf).to_string();
                let auth = head
                    .lines()
                    .find_map(|l| {
                        l.split_once(':')
                            .filter(|(k, _)| k.eq_ignore_ascii_case("authorization"))
                            .map(|(_, v)| v.trim().to_owned())
                    })
                    .unwrap_or_default();
                let _ = seen_tx.send(auth);
                let _ = s
                    .write_all(b"HTTP/1.1 200 OK\r\ncontent-length: 0\r\nconnection: close\r\n\r\n")
                    .await;
            });
        }
    });
    let w = coordinator::local::LocalWorker::start(worker::service::ServiceConfig {
        slots: 1,
        threads_per_slot: Some(1),
        token: Some("worker-secret".into()),
        shutdown_timeout: Duration::from_secs(5),
        ..Default::default()
    })
    .await
    .expect("worker");
    let t = TestApp::spawn(&[w.url.clone(), format!("{spy_url}/")], |c| {
        c.pool.worker_token = Some("worker-secret".into());
    })
    .await;
    let heard = tokio::time::timeout(LONG, seen_rx.recv())
        .await
        .expect("the spy was health-checked")
        .expect("a request");
    assert_eq!(
        heard,
        format!(
            "Bearer {}",
            net::credential::derived_bearer("worker-secret", &spy_url)
        )
    );
    assert!(!heard.contains("worker-secret"), "{heard}");
    // The real worker, which holds the token, opens for the bearer derived for its URL: a
    // job runs end to end on it.
    t.app.pool().remove(&spy_url);
    let id = t.api.create_job(&job("derived", 4)).await;
    let done = t.api.wait_done(&id, LONG).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert!(support::simulations(&w.url).await > 0);
    t.stop().await;
    w.stop().await;
}
