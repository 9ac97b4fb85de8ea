//! Several hosts: workers in their own Linux network namespaces with their own addresses,
//! the coordinator in the root namespace on a veth address; one host is cut off mid-job.
//! Everything between machines is TLS, with a certificate made here for their addresses.
//! Needs root and iproute2; otherwise the test prints `SKIPPED:` with the reason.

#![allow(clippy::unwrap_used)]

use std::process::Command;
use std::time::Duration;

use e2e::{bin, certificate, ip, job, slow, tls_flags, wait_until, Hosts, Proc};
use serde_json::json;

const LONG: Duration = Duration::from_secs(90);

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn netns_hosts_or_skip() {
    if let Err(why) = ip(&["-V"]) {
        println!("SKIPPED: netns_hosts_or_skip: no `ip` command (install iproute2): {why}");
        eprintln!("SKIPPED: netns_hosts_or_skip: no `ip` command (install iproute2): {why}");
        return;
    }
    // Dropped last: the processes below die before their namespaces go.
    let hosts = match Hosts::make(2) {
        Ok(h) => h,
        Err(why) => {
            println!("SKIPPED: netns_hosts_or_skip: cannot make network namespaces: {why}");
            eprintln!("SKIPPED: netns_hosts_or_skip: cannot make network namespaces: {why}");
            return;
        }
    };
    let dir = tempfile::tempdir().unwrap();
    let token_file = dir.path().join("worker.token");
    std::fs::write(&token_file, "worker-secret\n").unwrap();
    let names: Vec<&str> = hosts
        .gateways
        .iter()
        .chain(&hosts.addresses)
        .map(String::as_str)
        .collect();
    let (cert, key) = certificate(dir.path(), &names);
    let tls = |cmd: &mut Command| tls_flags(cmd, &cert, &key);
    let mut cmd = Command::new(bin("coordinator"));
    cmd.args([
        "serve",
        "--listen",
        &format!("{}:0", hosts.gateways[0]),
        "--db",
    ])
    .arg(dir.path().join("c.db"))
    .args([
        "--eval-timeout",
        "2",
        "--worker-expiry",
        "2",
        "--health-interval",
        "0.2",
        // Registered workers taken as trusted: once host 0 is cut off one worker is left,
        // and nothing could check its values (tests/tests/forgery.rs tests the checks).
        "--trust-registered",
    ])
    .env("PCO_TOKEN", "api-secret")
    .env("PCO_REGISTER_TOKEN", "join-secret")
    .env("PCO_WORKER_TOKEN", "worker-secret");
    tls(&mut cmd);
    let c = Proc::spawn(cmd);
    assert!(c.url.starts_with("https://"), "{}", c.url);
    let anonymous = c.api.clone().with_ca(&cert);
    let api = anonymous.clone().with_token("api-secret");
    // Non-loopback without the token: 401.
    assert_eq!(anonymous.get("/v1/jobs").await.0, 401);
    let mut workers = vec![];
    for (ns, addr) in hosts.namespaces.iter().zip(&hosts.addresses) {
        let mut cmd = Command::new("ip");
        cmd.args(["netns", "exec", ns])
            .arg(bin("worker"))
            .args(["serve", "--listen", &format!("{addr}:0"), "--slots", "1"])
            .args([
                "--threads-per-slot",
                "1",
                "--heartbeat-s",
                "0.3",
                "--token-file",
            ])
            .arg(&token_file)
            .args(["--coordinator", &c.url])
            // The registration credential: a worker never holds the user's token.
            .env("PCO_REGISTER_TOKEN", "join-secret");
        tls(&mut cmd);
        let w = Proc::spawn(cmd);
        assert!(w.url.starts_with("https://"), "{}", w.url);
        assert!(w.url.contains(addr.as_str()), "{} vs {addr}", w.url);
        workers.push(w);
    }
    wait_until("both hosts to register", LONG, || async {
        api.workers().await.len() == 2
    })
    .await;
    let id = api.create_job(&job("hosts", slow(), 30)).await;
    // Cut host 0 off once it has done work and holds an evaluation.
    let cut_url = workers[0].url.clone();
    wait_until("host 0 to be busy after some evaluations", LONG, || async {
        api.workers().await.iter().any(|w| {
            w["url"] == json!(cut_url)
                && w["evaluations"].as_u64() >= Some(1)
                && w["in_flight"].as_u64() >= Some(1)
        })
    })
    .await;
    let nfev_at_cut = api.job(&id).await["nfev"].as_u64().unwrap_or(0);
    ip(&["link", "set", &hosts.links[0], "down"]).expect("link down");
    let done = api.wait_done(&id, LONG).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let rows = api.evaluations(&id).await;
    assert_eq!(
        rows.len() as u64,
        done["result"]["nfev"].as_u64().expect("nfev")
    );
    assert!(
        rows.len() as u64 > nfev_at_cut + 1,
        "the job was nearly done at the cut"
    );
    let from = |u: &str| rows.iter().filter(|r| r["worker"] == json!(u)).count();
    assert!(from(&cut_url) >= 1, "host 0 did no work");
    assert!(from(&workers[1].url) >= 1, "host 1 did no work");
    // Everything after the cut (bar the evaluation in flight) ran on host 1.
    for r in &rows[(nfev_at_cut as usize + 1).min(rows.len())..] {
        assert!(
            r["worker"] != json!(cut_url),
            "host 0 answered after the cut: {r}"
        );
    }
    drop(workers);
    drop(c);
    drop(hosts);
}
