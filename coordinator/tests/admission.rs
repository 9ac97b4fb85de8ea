//! Registration limits (a registrant holds only the registration credential and must not reach the metadata service or take over a real worker): addresses that are never workers, the allowed ranges,
//! the worker's own slots, identity, and registered workers that stop answering.

mod support;

use std::time::{Duration, Instant};

use serde_json::{json, Value};
use support::TestApp;
use tokio::sync::oneshot;

fn registration(url: &str, slots: u64) -> Value {
    json!({"url": url, "slots": slots})
}

fn message(v: &Value) -> String {
    v["error"]["message"].as_str().unwrap_or("").to_owned()
}

fn cidrs(list: &[&str]) -> Vec<coordinator::pool::admission::Cidr> {
    list.iter().map(|c| c.parse().expect("cidr")).collect()
}

/// A worker service bound to `addr` (port 0), stopped by dropping the sender.
async fn worker_at(
    addr: &str,
    slots: usize,
) -> (String, oneshot::Sender<()>, tokio::task::JoinHandle<()>) {
    let listener = tokio::net::TcpListener::bind(addr).await.expect("bind");
    let url = format!("http://{}", listener.local_addr().expect("addr"));
    let (tx, rx) = oneshot::channel::<()>();
    let task = tokio::spawn(async move {
        let _ = worker::service::run(
            listener,
            worker::service::ServiceConfig {
                slots,
                threads_per_slot: Some(1),
                shutdown_timeout: Duration::from_secs(1),
                ..Default::default()
            },
            async {
                let _ = rx.await;
            },
        )
        .await;
    });
    (url, tx, task)
}

async fn view(t: &TestApp, url: &str) -> Option<Value> {
    let (_, ws) = t.api.get("/v1/workers").await;
    ws.as_array()?
        .iter()
        .find(|w| w["url"] == json!(url))
        .cloned()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn addresses_that_are_never_workers_are_refused_and_others_need_an_allowed_range() {
    // Link-local (the cloud metadata address among them), multicast, unspecified and
    // broadcast: refused by default and even when every address is allowed.
    for allow in [None, Some(cidrs(&["0.0.0.0/0", "::/0"]))] {
        let t = TestApp::spawn(&[], |c| {
            if let Some(a) = allow.clone() {
                c.register_allow = a;
            }
        })
        .await;
        for url in [
            "http://169.254.169.254/latest",
            "http://224.0.0.1:7001",
            "http://0.0.0.0:7001",
            "http://255.255.255.255:7001",
            "http://[fe80::1]:7001",
        ] {
            let (s, v) = t.api.post("/v1/workers", &registration(url, 1)).await;
            assert_eq!(s, 400, "{url}: {v}");
            let m = message(&v);
            assert!(
                m.starts_with("url") && m.contains("never registered"),
                "{url}: {m}"
            );
        }
        let (_, ws) = t.api.get("/v1/workers").await;
        assert_eq!(ws, json!([]));
        t.stop().await;
    }

    // A public address: outside the default ranges; with --register-allow 8.8.8.0/24 the
    // address passes, and the registration then stands or falls by the worker's answer to
    // GET /v1/info (none here: 400 naming url, within the registration timeout).
    let t = TestApp::spawn(&[], |_| {}).await;
    let (s, v) = t
        .api
        .post("/v1/workers", &registration("http://8.8.8.8:7001", 1))
        .await;
    assert_eq!(s, 400, "{v}");
    let m = message(&v);
    assert!(
        m.starts_with("url") && m.contains("--register-allow"),
        "{m}"
    );
    t.stop().await;
    let t = TestApp::spawn(&[], |c| c.register_allow = cidrs(&["8.8.8.0/24"])).await;
    let t0 = Instant::now();
    let (s, v) = t
        .api
        .post("/v1/workers", &registration("http://8.8.8.8:7001", 1))
        .await;
    assert!(t0.elapsed() < Duration::from_secs(10), "{:?}", t0.elapsed());
    assert_eq!(s, 400, "{v}");
    let m = message(&v);
    assert!(
        m.starts_with("url") && m.contains("/v1/info") && !m.contains("--register-allow"),
        "{m}"
    );
    t.stop().await;

    // Accepted inside the ranges, refused outside: a worker on 127.0.0.2 with only
    // 127.0.0.2/32 allowed, and one on 127.0.0.1 (by address or by name) then refused.
    let (inside, stop_inside, task_inside) = worker_at("127.0.0.2:0", 1).await;
    let (outside, stop_outside, task_outside) = worker_at("127.0.0.1:0", 1).await;
    let t = TestApp::spawn(&[], |c| c.register_allow = cidrs(&["127.0.0.2/32"])).await;
    let (s, v) = t.api.post("/v1/workers", &registration(&inside, 1)).await;
    assert_eq!(s, 200, "{v}");
    let port = outside.rsplit(':').next().expect("port");
    for url in [outside.clone(), format!("http://localhost:{port}")] {
        let (s, v) = t.api.post("/v1/workers", &registration(&url, 1)).await;
        assert_eq!(s, 400, "{url}: {v}");
        assert!(message(&v).contains("--register-allow"), "{v}");
    }
    t.stop().await;
    for (stop, task) in [(stop_inside, task_inside), (stop_outside, task_outside)] {
        let _ = stop.send(());
        let _ = task.await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_registration_takes_the_workers_own_slots_and_never_another_workers_place() {
    let t = TestApp::spawn(&[], |_| {}).await;
    let (url, stop, task) = worker_at("127.0.0.1:0", 2).await;
    // The pool takes the worker's own slots, not a smaller claim...
    let (s, v) = t.api.post("/v1/workers", &registration(&url, 1)).await;
    assert_eq!(s, 200, "{v}");
    assert_eq!(v["slots"], 2, "{v}");
    // ...and a claim above them is refused: a registrant re-registering a real worker's
    // URL with 64 slots neither inflates nor takes it over.
    let (s, v) = t.api.post("/v1/workers", &registration(&url, 64)).await;
    assert_eq!(s, 409, "{v}");
    assert!(message(&v).starts_with("slots"), "{v}");
    assert_eq!(view(&t, &url).await.expect("listed")["slots"], 2);
    let (s, _) = t.api.post("/v1/workers", &registration(&url, 2)).await;
    assert_eq!(s, 200);

    // Another worker at the same address (a different account of itself) while the first
    // is registered: 409 naming url, until the entry is removed.
    let _ = stop.send(());
    let _ = task.await;
    let addr = url.trim_start_matches("http://").to_owned();
    let (again, stop, task) = worker_at(&addr, 3).await;
    assert_eq!(again, url);
    let (s, v) = t.api.post("/v1/workers", &registration(&url, 3)).await;
    assert_eq!(s, 409, "{v}");
    assert!(
        message(&v).starts_with("url") && message(&v).contains("another worker"),
        "{v}"
    );
    assert_eq!(view(&t, &url).await.expect("listed")["slots"], 2);
    let encoded = url.replace(':', "%3A").replace('/', "%2F");
    let r = reqwest::Client::new()
        .delete(format!("{}/v1/workers/{encoded}", t.api.url))
        .send()
        .await
        .expect("delete");
    assert_eq!(r.status(), 200);
    let (s, v) = t.api.post("/v1/workers", &registration(&url, 3)).await;
    assert_eq!(s, 200, "{v}");
    assert_eq!(v["slots"], 3);
    let _ = stop.send(());
    let _ = task.await;
    t.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_registered_worker_that_stops_answering_is_shown_unhealthy_with_its_error() {
    let t = TestApp::spawn(&[], |c| {
        c.pool.worker_expiry = Duration::from_secs(60);
    })
    .await;
    let (url, stop, task) = worker_at("127.0.0.1:0", 1).await;
    let (s, v) = t.api.post("/v1/workers", &registration(&url, 1)).await;
    assert_eq!(s, 200, "{v}");
    assert_eq!(v["healthy"], true);
    assert!(v.get("error").is_none(), "{v}");
    let _ = stop.send(());
    let _ = task.await;
    let t0 = Instant::now();
    let shown = loop {
        let w = view(&t, &url).await.expect("still listed before expiry");
        if w["healthy"] == false {
            break w;
        }
        assert!(t0.elapsed() < Duration::from_secs(10), "{w}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    let error = shown["error"].as_str().unwrap_or("");
    assert!(
        error.contains("health check") && error.contains(&url),
        "{shown}"
    );
    // Nor does a registration bring it back while it does not answer.
    let (s, v) = t.api.post("/v1/workers", &registration(&url, 1)).await;
    assert_eq!(s, 400, "{v}");
    assert!(message(&v).starts_with("url"), "{v}");
    t.stop().await;
}
