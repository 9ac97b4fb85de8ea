//! TLS end to end: a coordinator and a worker each serving `https` with a certificate made
//! here, the worker registering over TLS, the coordinator evaluating on it over TLS, and
//! `coordinator run` with an `https` `--worker`; clients without the CA, and plain HTTP,
//! are refused.

#![allow(clippy::unwrap_used)]

use std::process::Command;
use std::time::Duration;

use e2e::{bin, certificate, job, tiny, tls_flags, wait_until, Api, Proc};

const LONG: Duration = Duration::from_secs(90);

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn coordinator_and_worker_over_tls() {
    let dir = tempfile::tempdir().unwrap();
    let (cert, key) = certificate(dir.path(), &["localhost", "127.0.0.1"]);
    let tls = |cmd: &mut Command| tls_flags(cmd, &cert, &key);
    let mut c = Command::new(bin("coordinator"));
    c.args(["serve", "--listen", "127.0.0.1:0", "--db"])
        .arg(dir.path().join("c.db"))
        // One registered worker: taken as trusted (this test is about TLS; checking values
        // needs a second worker, tests/tests/forgery.rs).
        .args(["--health-interval", "0.2", "--trust-registered"])
        .env("PCO_TOKEN", "api-secret")
        .env("PCO_REGISTER_TOKEN", "join-secret")
        .env("PCO_WORKER_TOKEN", "worker-secret");
    tls(&mut c);
    let c = Proc::spawn(c);
    assert!(c.url.starts_with("https://127.0.0.1:"), "{}", c.url);
    let mut w = Command::new(bin("worker"));
    w.args(["serve", "--listen", "127.0.0.1:0", "--slots", "1"])
        .args(["--threads-per-slot", "1", "--heartbeat-s", "0.3"])
        .args(["--coordinator", &c.url])
        .env("PCO_REGISTER_TOKEN", "join-secret")
        .env("PCO_WORKER_TOKEN", "worker-secret");
    tls(&mut w);
    let w = Proc::spawn(w);
    assert!(w.url.starts_with("https://127.0.0.1:"), "{}", w.url);

    let api = Api::new(&c.url).with_ca(&cert).with_token("api-secret");
    wait_until("the worker to register over TLS", LONG, || async {
        api.workers()
            .await
            .iter()
            .any(|x| x["url"] == serde_json::json!(w.url) && x["healthy"] == true)
    })
    .await;
    let id = api.create_job(&job("tls", tiny(), 3)).await;
    let done = api.wait_done(&id, LONG).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let rows = api.evaluations(&id).await;
    assert!(!rows.is_empty());
    // Every simulated row came from the TLS worker (rows from the cache name none).
    let from_w = rows
        .iter()
        .filter(|r| r["worker"] == serde_json::json!(w.url))
        .count();
    assert!(from_w >= 1, "{rows:?}");
    assert!(
        rows.iter()
            .all(|r| r["worker"].is_null() || r["worker"] == serde_json::json!(w.url)),
        "{rows:?}"
    );

    // The worker's own API over TLS.
    let (status, _) = Api::new(&w.url)
        .with_ca(&cert)
        .with_token("worker-secret")
        .get("/v1/info")
        .await;
    assert_eq!(status, 200);
    // Without the CA: no connection; plain HTTP to the TLS port: no answer.
    let untrusting = reqwest::Client::new();
    let e = untrusting
        .get(format!("{}/healthz", c.url))
        .send()
        .await
        .unwrap_err();
    assert!(e.is_connect(), "{e:?}");
    let plain = c.url.replacen("https://", "http://", 1);
    assert!(reqwest::Client::new()
        .get(format!("{plain}/healthz"))
        .timeout(Duration::from_secs(5))
        .send()
        .await
        .is_err());

    // `coordinator run` with the TLS worker as its only worker.
    let job_file = dir.path().join("job.json");
    std::fs::write(&job_file, job("run-tls", tiny(), 3).to_string()).unwrap();
    let out = Command::new(bin("coordinator"))
        .arg("run")
        .arg(&job_file)
        .args(["--local-workers", "0", "--worker", &w.url, "--ca-cert"])
        .arg(&cert)
        .args(["--worker-wait", "20"])
        .env("PCO_WORKER_TOKEN", "worker-secret")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stdout}\n{stderr}");
    // Without the CA the run fails after its wait, naming the certificate problem.
    let out = Command::new(bin("coordinator"))
        .arg("run")
        .arg(&job_file)
        .args(["--local-workers", "0", "--worker", &w.url])
        .args(["--worker-wait", "1", "--db"])
        .arg(dir.path().join("other.db"))
        .env("PCO_WORKER_TOKEN", "worker-secret")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(stderr.contains(&w.url), "{stderr}");
    assert!(
        stderr.to_ascii_lowercase().contains("certificate"),
        "{stderr}"
    );
}

#[test]
fn tls_flags_are_usage_errors() {
    let dir = tempfile::tempdir().unwrap();
    let (cert, key) = certificate(dir.path(), &["localhost"]);
    for program in ["worker", "coordinator"] {
        let out = Command::new(bin(program))
            .args(["serve", "--listen", "127.0.0.1:0", "--tls-cert"])
            .arg(&cert)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{program}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains("--tls-key"), "{program}: {stderr}");
        let out = Command::new(bin(program))
            .args(["serve", "--listen", "127.0.0.1:0", "--tls-cert"])
            .arg(&key)
            .arg("--tls-key")
            .arg(&key)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{program}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains("--tls-cert"), "{program}: {stderr}");
    }
}
