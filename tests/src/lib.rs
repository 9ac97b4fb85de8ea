//! The one end-to-end harness: the real `worker` and `coordinator` release binaries run as
//! separate processes (killed on drop), a JSON client for their HTTP APIs, fake misbehaving
//! workers, and Linux network namespaces for several hosts.

#![allow(clippy::unwrap_used, missing_docs)]

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

use serde_json::{json, Value};

/// The tiny column: a few milliseconds of physics per evaluation.
pub fn tiny() -> Value {
    json!({"column": {"k": 2, "n": 8, "buffer": 1, "crystal": 2, "detector": 3}})
}

/// A column long enough (about 0.1 s per evaluation, on the full lateral cell: the reduced
/// one would finish before it is caught) to be caught mid-evaluation.
pub fn slow() -> Value {
    json!({"column": {"k": 2, "n": 20, "buffer": 1, "crystal": 2, "detector": 15},
           "lateral": "full"})
}

/// `Gamma_2`, the band with cells on the tiny column.
pub fn band() -> Value {
    json!({"omega": [0.0, 2.0], "mu_over_pi": [0.2, 0.4]})
}

/// A job body.
pub fn job(name: &str, experiment: Value, maxfev: u64) -> Value {
    json!({"name": name, "experiment": experiment, "band": band(),
           "optimizer": {"maxfev": maxfev, "xtol": 1e-3, "ftol": 1e-3}})
}

/// The workspace root.
pub fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_owned()
}

/// `target/<profile>/` holding `worker` and `coordinator`. Cargo builds another package's
/// binaries only for that package's own tests, so when they are missing, or older than any
/// source of `proto`, `worker` or `coordinator` (or `Cargo.lock`), this runs
/// `cargo build [--release] -p worker -p coordinator` once from the workspace root.
pub fn bin_dir() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        // target/<profile>/deps/e2e-HASH -> target/<profile>
        let exe = std::env::current_exe().unwrap();
        let dir = exe.parent().unwrap().parent().unwrap().to_owned();
        let built = |name: &str| {
            std::fs::metadata(dir.join(name))
                .and_then(|m| m.modified())
                .ok()
        };
        let root = workspace();
        let mut newest = std::time::SystemTime::UNIX_EPOCH;
        for d in ["proto", "worker", "coordinator"] {
            for sub in ["src", "Cargo.toml", "build.rs"] {
                newest_mtime(&root.join(d).join(sub), &mut newest);
            }
        }
        newest_mtime(&root.join("Cargo.lock"), &mut newest);
        let fresh = ["worker", "coordinator"]
            .iter()
            .all(|b| built(b).is_some_and(|t| t >= newest));
        if !fresh {
            let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
            let mut cmd = Command::new(cargo);
            cmd.current_dir(&root)
                .args(["build", "-p", "worker", "-p", "coordinator"]);
            if dir.file_name().is_some_and(|n| n == "release") {
                cmd.arg("--release");
            }
            eprintln!("e2e: the binaries are missing or stale, building: {cmd:?}");
            let status = cmd.status().unwrap();
            assert!(status.success(), "{cmd:?} failed: {status}");
            assert!(
                built("worker").is_some() && built("coordinator").is_some(),
                "no binaries in {} after building",
                dir.display()
            );
        }
        dir
    })
}

fn newest_mtime(p: &Path, newest: &mut std::time::SystemTime) {
    let Ok(m) = std::fs::metadata(p) else { return };
    if m.is_dir() {
        for e in std::fs::read_dir(p).into_iter().flatten().flatten() {
            newest_mtime(&e.path(), newest);
        }
    } else if let Ok(t) = m.modified() {
        *newest = (*newest).max(t);
    }
}

/// A self-signed certificate for `names` (DNS names or IP addresses) written to `dir`:
/// (`cert.pem`, `key.pem`). The certificate is also the CA clients pass as `--ca-cert`.
pub fn certificate(dir: &Path, names: &[&str]) -> (PathBuf, PathBuf) {
    let names: Vec<String> = names.iter().map(|n| (*n).to_owned()).collect();
    let made = rcgen::generate_simple_self_signed(names).unwrap();
    let cert = dir.join("cert.pem");
    let key = dir.join("key.pem");
    std::fs::write(&cert, made.cert.pem()).unwrap();
    std::fs::write(&key, made.key_pair.serialize_pem()).unwrap();
    (cert, key)
}

/// Serve `https` with `cert` and `key`, trusting `cert` as the CA of the services called.
pub fn tls_flags(cmd: &mut Command, cert: &Path, key: &Path) {
    cmd.arg("--tls-cert")
        .arg(cert)
        .arg("--tls-key")
        .arg(key)
        .arg("--ca-cert")
        .arg(cert);
}

/// A binary of the workspace.
pub fn bin(name: &str) -> PathBuf {
    bin_dir().join(name)
}

/// A child process serving HTTP; SIGKILLed on drop.
pub struct Proc {
    pub child: Child,
    /// `http://ADDR` (or `https://ADDR`) from its `listening on URL` line.
    pub url: String,
    pub api: Api,
}

impl Proc {
    /// Spawns `cmd` and waits (up to 60 s) for its `listening on http://ADDR` line; the
    /// rest of its stdout is drained by a thread.
    pub fn spawn(mut cmd: Command) -> Proc {
        cmd.stdout(Stdio::piped()).stderr(Stdio::inherit());
        if std::env::var_os("RUST_LOG").is_none() {
            cmd.env("RUST_LOG", "warn");
        }
        let mut child = cmd.spawn().unwrap_or_else(|e| panic!("spawn {cmd:?}: {e}"));
        let stdout = child.stdout.take().unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let mut lines = BufReader::new(stdout).lines();
            for line in lines.by_ref() {
                let Ok(line) = line else { break };
                if let Some(url) = line.trim().strip_prefix("listening on ") {
                    let _ = tx.send(url.to_owned());
                    break;
                }
            }
            for _ in lines {}
        });
        let url = match rx.recv_timeout(Duration::from_secs(60)) {
            Ok(u) => u,
            Err(_) => {
                let _ = child.kill();
                let status = child.wait();
                panic!("{cmd:?} printed no `listening on` line: {status:?}");
            }
        };
        Proc {
            child,
            api: Api::new(&url),
            url,
        }
    }

    /// SIGKILL, and reap.
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// SIGTERM, and the exit code.
    pub fn term(&mut self) -> Option<i32> {
        let _ = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status();
        self.child.wait().ok().and_then(|s| s.code())
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.kill();
    }
}

/// `worker serve --listen 127.0.0.1:0 --slots SLOTS --threads-per-slot 1 EXTRA...`.
pub fn worker(slots: usize, extra: &[&str]) -> Proc {
    let mut cmd = Command::new(bin("worker"));
    cmd.args([
        "serve",
        "--listen",
        "127.0.0.1:0",
        "--threads-per-slot",
        "1",
    ])
    .args(["--slots", &slots.to_string()])
    .args(["--shutdown-timeout-s", "2"])
    .args(extra);
    Proc::spawn(cmd)
}

/// `coordinator serve --listen 127.0.0.1:0 --db DB [--health-interval 0.2] EXTRA...`,
/// with `env` set.
pub fn coordinator(db: &Path, extra: &[&str], env: &[(&str, &str)]) -> Proc {
    let mut cmd = Command::new(bin("coordinator"));
    cmd.args(["serve", "--listen", "127.0.0.1:0", "--db"])
        .arg(db);
    if !extra.contains(&"--health-interval") {
        cmd.args(["--health-interval", "0.2"]);
    }
    cmd.args(extra)
        .env_remove("PCO_TOKEN")
        .env_remove("PCO_WORKER_TOKEN");
    for (k, v) in env {
        cmd.env(k, v);
    }
    Proc::spawn(cmd)
}

/// A JSON client for one base URL.
#[derive(Clone)]
pub struct Api {
    pub url: String,
    client: reqwest::Client,
    token: Option<String>,
}

impl Api {
    pub fn new(url: &str) -> Api {
        Api {
            url: url.to_owned(),
            client: reqwest::Client::builder()
                .timeout(Duration::from_secs(30))
                .build()
                .unwrap(),
            token: None,
        }
    }

    /// The same API trusting the PEM certificate `ca` (for `https` URLs).
    pub fn with_ca(mut self, ca: &Path) -> Api {
        let pem = std::fs::read(ca).unwrap();
        self.client = reqwest::Client::builder()
            .timeout(Duration::from_secs(30))
            .add_root_certificate(reqwest::Certificate::from_pem(&pem).unwrap())
            .build()
            .unwrap();
        self
    }

    pub fn with_token(mut self, t: &str) -> Api {
        self.token = Some(t.to_owned());
        self
    }

    fn auth(&self, r: reqwest::RequestBuilder) -> reqwest::RequestBuilder {
        match &self.token {
            Some(t) => r.bearer_auth(t),
            None => r,
        }
    }

    async fn finish(r: reqwest::RequestBuilder) -> (u16, Value) {
        let resp = r.send().await.expect("request");
        let status = resp.status().as_u16();
        let text = resp.text().await.expect("body");
        let v = serde_json::from_str(&text).unwrap_or(Value::String(text));
        (status, v)
    }

    pub async fn get(&self, path: &str) -> (u16, Value) {
        Self::finish(self.auth(self.client.get(format!("{}{path}", self.url)))).await
    }

    pub async fn get_text(&self, path: &str) -> String {
        self.auth(self.client.get(format!("{}{path}", self.url)))
            .send()
            .await
            .expect("request")
            .text()
            .await
            .expect("text")
    }

    pub async fn post(&self, path: &str, body: &Value) -> (u16, Value) {
        Self::finish(
            self.auth(self.client.post(format!("{}{path}", self.url)))
                .json(body),
        )
        .await
    }

    pub async fn delete(&self, path: &str) -> (u16, Value) {
        Self::finish(self.auth(self.client.delete(format!("{}{path}", self.url)))).await
    }

    /// POST of a raw body as `application/json`.
    pub async fn post_raw(&self, path: &str, body: impl Into<reqwest::Body>) -> (u16, Value) {
        self.post_body(path, Some("application/json"), body).await
    }

    /// POSTs `body` as text with `content_type` (none: no header).
    pub async fn post_body(
        &self,
        path: &str,
        content_type: Option<&str>,
        body: impl Into<reqwest::Body>,
    ) -> (u16, Value) {
        let mut r = self
            .auth(self.client.post(format!("{}{path}", self.url)))
            .body(body);
        if let Some(ct) = content_type {
            r = r.header("content-type", ct);
        }
        Self::finish(r).await
    }

    /// GETs raw bytes: status, content type, body.
    pub async fn get_bytes(&self, path: &str) -> (u16, String, Vec<u8>) {
        let resp = self
            .auth(self.client.get(format!("{}{path}", self.url)))
            .send()
            .await
            .expect("request");
        let status = resp.status().as_u16();
        let content_type = resp
            .headers()
            .get("content-type")
            .and_then(|v| v.to_str().ok())
            .unwrap_or("")
            .to_owned();
        let body = resp.bytes().await.expect("body").to_vec();
        (status, content_type, body)
    }

    /// Creates a job; panics unless 201.
    pub async fn create_job(&self, body: &Value) -> String {
        let (s, v) = self.post("/v1/jobs", body).await;
        assert_eq!(s, 201, "{v}");
        v["id"].as_str().expect("id").to_owned()
    }

    pub async fn job(&self, id: &str) -> Value {
        let (s, v) = self.get(&format!("/v1/jobs/{id}")).await;
        assert_eq!(s, 200, "{v}");
        v
    }

    /// Polls the job until its status is terminal.
    pub async fn wait_done(&self, id: &str, timeout: Duration) -> Value {
        let t0 = Instant::now();
        loop {
            let v = self.job(id).await;
            if matches!(
                v["status"].as_str(),
                Some("succeeded" | "failed" | "cancelled")
            ) {
                return v;
            }
            assert!(
                t0.elapsed() < timeout,
                "job {id} not done in {timeout:?}: {v}"
            );
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }

    /// Polls until the job has at least `n` evaluations.
    pub async fn wait_evaluations(&self, id: &str, n: u64, timeout: Duration) -> u64 {
        let t0 = Instant::now();
        loop {
            let v = self.job(id).await;
            let nfev = v["nfev"].as_u64().unwrap_or(0);
            if nfev >= n {
                return nfev;
            }
            assert!(
                t0.elapsed() < timeout,
                "job {id}: fewer than {n} evaluations: {v}"
            );
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    }

    /// All evaluations of a job.
    pub async fn evaluations(&self, id: &str) -> Vec<Value> {
        let (s, v) = self
            .get(&format!("/v1/jobs/{id}/evaluations?limit=10000"))
            .await;
        assert_eq!(s, 200, "{v}");
        v.as_array().expect("array").clone()
    }

    /// `GET /v1/workers`.
    pub async fn workers(&self) -> Vec<Value> {
        let (s, v) = self.get("/v1/workers").await;
        assert_eq!(s, 200, "{v}");
        v.as_array().expect("workers").clone()
    }

    /// (jobs, evaluations) as the REST API shows them.
    pub async fn row_counts(&self) -> (usize, usize) {
        let (s, jobs) = self.get("/v1/jobs").await;
        assert_eq!(s, 200, "{jobs}");
        let jobs = jobs.as_array().expect("jobs").clone();
        let mut evals = 0;
        for j in &jobs {
            evals += self.evaluations(j["id"].as_str().expect("id")).await.len();
        }
        (jobs.len(), evals)
    }

    /// A counter or gauge from `/metrics` (the first line starting with `name `).
    pub async fn metric(&self, name: &str) -> Option<f64> {
        let text = self.get_text("/metrics").await;
        text.lines()
            .find_map(|l| l.strip_prefix(&format!("{name} ")))
            .and_then(|v| v.trim().parse().ok())
    }

    /// `worker_simulations_total` of a worker.
    pub async fn simulations(&self) -> u64 {
        self.metric("worker_simulations_total")
            .await
            .expect("worker_simulations_total") as u64
    }
}

/// Polls `f` every 20 ms until it returns true; panics after `timeout`.
pub async fn wait_until<F, Fut>(what: &str, timeout: Duration, mut f: F)
where
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = bool>,
{
    let t0 = Instant::now();
    while !f().await {
        assert!(t0.elapsed() < timeout, "timed out waiting for {what}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// The result's floats as bits, to compare two results exactly: `x`, `fun`, a Powell
/// result's `direc` (an L-BFGS-B result's `jac` instead), `nfev`, `nit`, `status`.
pub fn result_bits(v: &Value) -> (Vec<u64>, u64, Vec<u64>, u64, u64, i64) {
    let floats = |a: &Value| -> Vec<u64> {
        a.as_array()
            .expect("array")
            .iter()
            .map(|x| x.as_f64().expect("f64").to_bits())
            .collect()
    };
    let direc: Vec<u64> = match v.get("direc") {
        Some(d) => d
            .as_array()
            .expect("direc")
            .iter()
            .flat_map(floats)
            .collect(),
        None => floats(v.get("jac").expect("direc or jac")),
    };
    (
        floats(&v["x"]),
        v["fun"].as_f64().expect("fun").to_bits(),
        direc,
        v["nfev"].as_u64().expect("nfev"),
        v["nit"].as_u64().expect("nit"),
        v["status"].as_i64().expect("status"),
    )
}

/// How a [`FakeWorker`] answers `POST /v1/evaluate` (`GET /healthz` always gets 200, so
/// the coordinator keeps putting it back into rotation).
#[derive(Clone, Copy, Debug)]
pub enum Fault {
    /// Reads the request and never answers (keeps the connection open).
    Hang,
    /// 500 with a JSON error that is not `simulation_failed`.
    Internal,
    /// 200 with a body that is not an evaluation response.
    Garbage,
}

/// A tiny HTTP server on loopback that misbehaves on `/v1/evaluate`.
pub struct FakeWorker {
    pub url: String,
    /// `POST /v1/evaluate` requests received.
    pub evaluations: Arc<AtomicU64>,
    stop: Arc<AtomicBool>,
}

impl FakeWorker {
    pub fn start(fault: Fault) -> FakeWorker {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let url = format!("http://{}", listener.local_addr().unwrap());
        let evaluations = Arc::new(AtomicU64::new(0));
        let stop = Arc::new(AtomicBool::new(false));
        let (n, s) = (evaluations.clone(), stop.clone());
        let held: Arc<Mutex<Vec<TcpStream>>> = Arc::default();
        std::thread::spawn(move || {
            for conn in listener.incoming() {
                if s.load(Ordering::Relaxed) {
                    break;
                }
                let Ok(conn) = conn else { continue };
                let (n, held) = (n.clone(), held.clone());
                std::thread::spawn(move || serve_fake(conn, fault, &n, &held));
            }
        });
        FakeWorker {
            url,
            evaluations,
            stop,
        }
    }

    pub fn evaluations(&self) -> u64 {
        self.evaluations.load(Ordering::Relaxed)
    }
}

impl Drop for FakeWorker {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        // Wake the accept loop.
        let _ = TcpStream::connect(self.url.trim_start_matches("http://"));
    }
}

fn serve_fake(mut conn: TcpStream, fault: Fault, n: &AtomicU64, held: &Mutex<Vec<TcpStream>>) {
    let _ = conn.set_read_timeout(Some(Duration::from_secs(30)));
    loop {
        let Some((head, _body)) = read_message(&mut conn) else {
            return;
        };
        let path = head.split_whitespace().nth(1).unwrap_or("").to_owned();
        let (status, text) = if path == "/v1/evaluate" {
            n.fetch_add(1, Ordering::Relaxed);
            match fault {
                Fault::Hang => {
                    if let Ok(c) = conn.try_clone() {
                        held.lock().unwrap().push(c);
                    }
                    return;
                }
                Fault::Internal => (
                    "500 Internal Server Error",
                    r#"{"error":{"code":"internal","message":"fake worker: boom"}}"#,
                ),
                Fault::Garbage => ("200 OK", r#"{"band_energy": "garbage", "#),
            }
        } else if path == "/healthz" {
            ("200 OK", "ok")
        } else if path == "/v1/info" {
            ("200 OK", r#"{"version":"fake","slots":1,"cores":1}"#)
        } else {
            (
                "404 Not Found",
                r#"{"error":{"code":"not_found","message":"fake"}}"#,
            )
        };
        let reply = format!(
            "HTTP/1.1 {status}\r\ncontent-type: application/json\r\ncontent-length: {}\r\n\r\n{text}",
            text.len()
        );
        if conn.write_all(reply.as_bytes()).is_err() {
            return;
        }
    }
}

/// Runs `ip ARGS...`; the error output on failure.
pub fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip")
        .args(args)
        .output()
        .map_err(|e| format!("ip: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "ip {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

/// Network namespaces made by a test: `hosts` namespaces, each joined to the root
/// namespace by its own veth pair on its own subnet `10.200.S.0/24` (root side `.1`,
/// host side `.2`, default route via the root side). Everything made is deleted on drop.
pub struct Hosts {
    pub namespaces: Vec<String>,
    /// Root-side veth of each host (`ip link set DEV down` cuts it off).
    pub links: Vec<String>,
    /// Root-side address of each host's subnet.
    pub gateways: Vec<String>,
    /// Address of each host.
    pub addresses: Vec<String>,
}

impl Hosts {
    /// Makes them, or says why it cannot.
    pub fn make(hosts: usize) -> Result<Hosts, String> {
        let pid = std::process::id();
        let mut h = Hosts {
            namespaces: vec![],
            links: vec![],
            gateways: vec![],
            addresses: vec![],
        };
        // Subnets from the pid so that concurrent runs do not collide.
        let base = 10 + (pid % 100) as usize * 2;
        for i in 0..hosts {
            let ns = format!("pcoe2e{pid}h{i}");
            let root = format!("pe{pid}r{i}");
            let peer = format!("pe{pid}p{i}");
            let subnet = base + i;
            let gw = format!("10.200.{subnet}.1");
            let addr = format!("10.200.{subnet}.2");
            ip(&["netns", "add", &ns])?;
            h.namespaces.push(ns.clone());
            ip(&[
                "link", "add", &root, "type", "veth", "peer", "name", &peer, "netns", &ns,
            ])?;
            h.links.push(root.clone());
            ip(&["addr", "add", &format!("{gw}/24"), "dev", &root])?;
            ip(&["link", "set", &root, "up"])?;
            ip(&[
                "-n",
                &ns,
                "addr",
                "add",
                &format!("{addr}/24"),
                "dev",
                &peer,
            ])?;
            ip(&["-n", &ns, "link", "set", &peer, "up"])?;
            ip(&["-n", &ns, "link", "set", "lo", "up"])?;
            ip(&["-n", &ns, "route", "add", "default", "via", &gw])?;
            h.gateways.push(gw);
            h.addresses.push(addr);
        }
        Ok(h)
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        for l in &self.links {
            let _ = ip(&["link", "del", l]);
        }
        for ns in &self.namespaces {
            let _ = ip(&["netns", "del", ns]);
        }
    }
}

/// `POST` of a large JSON body the way curl sends one: `Expect: 100-continue`, the body
/// only after `100 Continue`. A server that refuses on `Content-Length` answers at once
/// (plain reqwest would race the server's close with its body upload and may see a broken
/// pipe instead of the answer). The status and the parsed body of the final answer.
pub fn post_expect_continue(
    url: &str,
    path: &str,
    token: Option<&str>,
    body: &str,
) -> (u16, Value) {
    let addr = url.trim_start_matches("http://");
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
    let auth = token
        .map(|t| format!("authorization: Bearer {t}\r\n"))
        .unwrap_or_default();
    let head = format!(
        "POST {path} HTTP/1.1\r\nhost: {addr}\r\ncontent-type: application/json\r\n{auth}\
         content-length: {}\r\nexpect: 100-continue\r\nconnection: close\r\n\r\n",
        body.len()
    );
    s.write_all(head.as_bytes()).unwrap();
    let mut reader = BufReader::new(s.try_clone().unwrap());
    let read_head = |r: &mut BufReader<TcpStream>| -> (u16, usize) {
        let mut status = 0;
        let mut len = 0;
        loop {
            let mut line = String::new();
            r.read_line(&mut line).unwrap();
            if status == 0 {
                status = line
                    .split_whitespace()
                    .nth(1)
                    .and_then(|c| c.parse().ok())
                    .unwrap_or_else(|| panic!("bad status line {line:?}"));
                continue;
            }
            if line == "\r\n" || line.is_empty() {
                return (status, len);
            }
            if let Some((k, v)) = line.split_once(':') {
                if k.eq_ignore_ascii_case("content-length") {
                    len = v.trim().parse().unwrap();
                }
            }
        }
    };
    let (mut status, mut len) = read_head(&mut reader);
    if status == 100 {
        // The server wants the body after all: send it (and tolerate its refusal midway).
        let _ = s.write_all(body.as_bytes());
        (status, len) = read_head(&mut reader);
    }
    let mut buf = vec![0u8; len];
    reader.read_exact(&mut buf).unwrap();
    let text = String::from_utf8_lossy(&buf).into_owned();
    (
        status,
        serde_json::from_str(&text).unwrap_or(Value::String(text)),
    )
}

/// When a [`Forger`] lies.
#[derive(Clone, Copy, Debug)]
pub enum Lie {
    /// On every evaluation.
    Always,
    /// On its `n`-th evaluation, and every `n` after (1-based: `EveryNth(50)` lies on the
    /// 50th, 100th, ...).
    EveryNth(u64),
    /// On every evaluation but the first `n`.
    After(u64),
}

/// A worker an attacker with only the registration credential would run: it forwards every
/// request to a real worker (so it carries the right fingerprint and answers health and
/// info checks) and, when it lies, multiplies every band energy and gradient entry of the
/// real answer by `factor`.
pub struct Forger {
    pub url: String,
    evaluations: Arc<AtomicU64>,
    lies: Arc<AtomicU64>,
    stop: Arc<AtomicBool>,
}

impl Forger {
    pub fn start(real: &str, lie: Lie, factor: f64) -> Forger {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let url = format!("http://{}", listener.local_addr().unwrap());
        let evaluations = Arc::new(AtomicU64::new(0));
        let lies = Arc::new(AtomicU64::new(0));
        let stop = Arc::new(AtomicBool::new(false));
        let real = real.trim_start_matches("http://").to_owned();
        let (n, l, s) = (evaluations.clone(), lies.clone(), stop.clone());
        std::thread::spawn(move || {
            for conn in listener.incoming() {
                if s.load(Ordering::Relaxed) {
                    break;
                }
                let Ok(conn) = conn else { continue };
                let (n, l, real) = (n.clone(), l.clone(), real.clone());
                std::thread::spawn(move || forge(conn, &real, lie, factor, &n, &l));
            }
        });
        Forger {
            url,
            evaluations,
            lies,
            stop,
        }
    }

    /// `POST /v1/evaluate` requests received.
    pub fn evaluations(&self) -> u64 {
        self.evaluations.load(Ordering::Relaxed)
    }

    /// Answers it forged.
    pub fn lies(&self) -> u64 {
        self.lies.load(Ordering::Relaxed)
    }
}

impl Drop for Forger {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        let _ = TcpStream::connect(self.url.trim_start_matches("http://"));
    }
}

/// Reads one HTTP/1.1 message head and body (by content-length) from `conn`.
fn read_message(conn: &mut impl Read) -> Option<(String, Vec<u8>)> {
    let mut head = Vec::new();
    let mut byte = [0u8; 1];
    while !head.ends_with(b"\r\n\r\n") {
        match conn.read(&mut byte) {
            Ok(1) => head.push(byte[0]),
            _ => return None,
        }
    }
    let head = String::from_utf8_lossy(&head).to_string();
    let len: usize = head
        .lines()
        .find_map(|l| {
            let (k, v) = l.split_once(':')?;
            k.eq_ignore_ascii_case("content-length")
                .then(|| v.trim().parse().ok())?
        })
        .unwrap_or(0);
    let mut body = vec![0u8; len];
    conn.read_exact(&mut body).ok()?;
    Some((head, body))
}

fn forge(mut conn: TcpStream, real: &str, lie: Lie, factor: f64, n: &AtomicU64, l: &AtomicU64) {
    let _ = conn.set_read_timeout(Some(Duration::from_secs(60)));
    while let Some((head, body)) = read_message(&mut conn) {
        let mut first = head.lines().next().unwrap_or("").split_whitespace();
        let (method, path) = (
            first.next().unwrap_or("GET").to_owned(),
            first.next().unwrap_or("/").to_owned(),
        );
        let auth = head
            .lines()
            .find(|h| h.to_ascii_lowercase().starts_with("authorization:"))
            .map(|h| format!("{h}\r\n"))
            .unwrap_or_default();
        // Forward to the real worker, one connection per request.
        let Ok(mut up) = TcpStream::connect(real) else {
            return;
        };
        let request = format!(
            "{method} {path} HTTP/1.1\r\nhost: {real}\r\n{auth}content-type: application/json\r\n\
             content-length: {}\r\nconnection: close\r\n\r\n",
            body.len()
        );
        if up.write_all(request.as_bytes()).is_err() || up.write_all(&body).is_err() {
            return;
        }
        let Some((up_head, mut up_body)) = read_message(&mut up) else {
            return;
        };
        let status = up_head
            .lines()
            .next()
            .and_then(|s| s.split_once(' ').map(|(_, r)| r.to_owned()))
            .unwrap_or_else(|| "502 Bad Gateway".to_owned());
        if path == "/v1/evaluate" && status.starts_with("200") {
            let k = n.fetch_add(1, Ordering::Relaxed) + 1;
            let lying = match lie {
                Lie::Always => true,
                Lie::EveryNth(m) => k.is_multiple_of(m),
                Lie::After(m) => k > m,
            };
            if lying {
                if let Ok(mut v) = serde_json::from_slice::<Value>(&up_body) {
                    let scale = |a: &mut Value| {
                        if let Some(xs) = a.as_array_mut() {
                            for x in xs {
                                if let Some(f) = x.as_f64() {
                                    *x = json!(f * factor);
                                }
                            }
                        }
                    };
                    scale(&mut v["band_energy"]);
                    if let Some(rows) = v["band_gradient"].as_array_mut() {
                        rows.iter_mut().for_each(scale);
                    }
                    up_body = serde_json::to_vec(&v).unwrap();
                    l.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
        let reply = format!(
            "HTTP/1.1 {status}\r\ncontent-type: application/json\r\ncontent-length: {}\r\n\r\n",
            up_body.len()
        );
        if conn.write_all(reply.as_bytes()).is_err() || conn.write_all(&up_body).is_err() {
            return;
        }
    }
}
