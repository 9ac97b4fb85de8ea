//! Test harness: a real coordinator (in-process on `127.0.0.1:0` with a fresh database, or
//! the `coordinator` binary as a child process) and real worker services on loopback.

#![allow(dead_code)]

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use coordinator::local::LocalWorker;
use coordinator::{App, Config};
use serde_json::{json, Value};
use tokio::sync::oneshot;

/// The JSON client and the tiny column are the end-to-end harness's (tests/src/lib.rs).
// Each test binary that includes this module uses a different part of it.
#[allow(unused_imports)]
pub use e2e::{result_bits, tiny, Api};

/// `Gamma_i` of SPEC section 6.
pub fn stripe(i: usize) -> Value {
    let e = [0.0, 0.2, 0.4, 0.6, 0.8, 1.0];
    json!({"omega": [0.0, 2.0], "mu_over_pi": [e[i - 1], e[i]]})
}

/// A coordinator in this process.
pub struct TestApp {
    pub api: Api,
    pub app: App,
    pub dir: tempfile::TempDir,
    stop: Option<oneshot::Sender<()>>,
    task: tokio::task::JoinHandle<std::io::Result<()>>,
}

impl TestApp {
    /// Starts a coordinator on a fresh database with `workers` as static workers.
    pub async fn spawn(workers: &[String], tweak: impl FnOnce(&mut Config)) -> TestApp {
        let dir = tempfile::tempdir().expect("tempdir");
        let mut config = Config {
            db: dir.path().join("coordinator.db"),
            workers: workers.to_vec(),
            ..Config::default()
        };
        config.pool.health_interval = Duration::from_millis(200);
        tweak(&mut config);
        let app = App::start(config).await.expect("start");
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
            .await
            .expect("bind");
        let url = format!("http://{}", listener.local_addr().expect("addr"));
        let (tx, rx) = oneshot::channel::<()>();
        let task = tokio::spawn(coordinator::serve(listener, app.clone(), async move {
            let _ = rx.await;
        }));
        TestApp {
            api: Api::new(&url),
            app,
            dir,
            stop: Some(tx),
            task,
        }
    }

    pub async fn stop(mut self) {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
        let _ = (&mut self.task).await;
    }
}

/// One in-process worker of one slot.
pub async fn worker() -> LocalWorker {
    LocalWorker::start(worker::service::ServiceConfig {
        slots: 1,
        threads_per_slot: Some(1),
        shutdown_timeout: Duration::from_secs(5),
        ..Default::default()
    })
    .await
    .expect("worker")
}

/// `worker_simulations_total` of a worker.
pub async fn simulations(url: &str) -> u64 {
    Api::new(url).simulations().await
}

/// A worker service on its own runtime and thread, which [`KillableWorker::kill`] drops
/// at once: its connections close mid-request, as when the process dies.
pub struct KillableWorker {
    pub url: String,
    kill: Option<std::sync::mpsc::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl KillableWorker {
    pub fn start() -> KillableWorker {
        let (url_tx, url_rx) = std::sync::mpsc::channel();
        let (kill_tx, kill_rx) = std::sync::mpsc::channel::<()>();
        let thread = std::thread::spawn(move || {
            let rt = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(1)
                .enable_all()
                .build()
                .expect("runtime");
            rt.spawn(async move {
                let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
                    .await
                    .expect("bind");
                let url = format!("http://{}", listener.local_addr().expect("addr"));
                url_tx.send(url).expect("send url");
                let _ = worker::service::run(
                    listener,
                    worker::service::ServiceConfig {
                        slots: 1,
                        threads_per_slot: Some(1),
                        ..Default::default()
                    },
                    std::future::pending(),
                )
                .await;
            });
            let _ = kill_rx.recv();
            rt.shutdown_background();
        });
        let url = url_rx.recv().expect("url");
        KillableWorker {
            url,
            kill: Some(kill_tx),
            thread: Some(thread),
        }
    }

    pub fn kill(&mut self) {
        if let Some(k) = self.kill.take() {
            let _ = k.send(());
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for KillableWorker {
    fn drop(&mut self) {
        self.kill();
    }
}

/// The `coordinator` binary as a child process.
pub struct Process {
    pub child: Child,
    pub api: Api,
}

impl Process {
    /// `coordinator serve --listen 127.0.0.1:0 --db DB --worker W...`; waits for
    /// `listening on http://ADDR`.
    pub fn serve(db: &Path, workers: &[String], extra: &[&str]) -> Process {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_coordinator"));
        cmd.args(["serve", "--listen", "127.0.0.1:0", "--db"])
            .arg(db)
            .args(["--health-interval", "0.2"]);
        for w in workers {
            cmd.args(["--worker", w]);
        }
        cmd.args(extra)
            .env("RUST_LOG", "warn")
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit());
        let mut child = cmd.spawn().expect("spawn coordinator");
        let stdout = child.stdout.take().expect("stdout");
        let mut line = String::new();
        BufReader::new(stdout)
            .read_line(&mut line)
            .expect("read stdout");
        let url = line
            .trim()
            .strip_prefix("listening on ")
            .unwrap_or_else(|| panic!("unexpected first line {line:?}"))
            .to_owned();
        Process {
            child,
            api: Api::new(&url),
        }
    }

    /// SIGKILL.
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for Process {
    fn drop(&mut self) {
        self.kill();
    }
}

/// Path of a file in a temp dir.
pub fn file(dir: &tempfile::TempDir, name: &str) -> PathBuf {
    dir.path().join(name)
}

/// What a [`StandIn`] worker answers for a density vector.
pub enum Answer {
    /// 200 with this band energy for every band (and, to a gradient request, a zero
    /// gradient).
    Energy(f64),
    /// 200 with this band energy and this gradient in the densities for every band.
    Smooth(f64, Vec<f64>),
    /// 500 `simulation_failed`.
    Unstable,
    /// 422: the request refused.
    Reject,
}

/// A stand-in worker: `/healthz`, and `/v1/evaluate` answered by a function of the
/// densities after a delay. It counts requests per density vector (and those asking for
/// the gradient) and the most it had in flight at once.
pub struct StandIn {
    pub url: String,
    pub seen: std::sync::Arc<std::sync::Mutex<std::collections::HashMap<String, u64>>>,
    pub seen_gradient: std::sync::Arc<std::sync::Mutex<std::collections::HashMap<String, u64>>>,
    pub max_in_flight: std::sync::Arc<std::sync::atomic::AtomicU64>,
}

impl StandIn {
    /// Requests received in all.
    pub fn requests(&self) -> u64 {
        self.seen.lock().expect("lock").values().sum()
    }

    /// The largest number of requests received for one density vector.
    pub fn most_for_one_point(&self) -> u64 {
        self.seen
            .lock()
            .expect("lock")
            .values()
            .copied()
            .max()
            .unwrap_or(0)
    }
}

pub async fn stand_in(
    delay: Duration,
    answer: impl Fn(&[f64]) -> Answer + Send + Sync + 'static,
) -> StandIn {
    use axum::http::StatusCode;
    use axum::response::IntoResponse;
    use std::sync::atomic::{AtomicU64, Ordering};
    use std::sync::{Arc, Mutex};
    let seen: Arc<Mutex<std::collections::HashMap<String, u64>>> = Arc::default();
    let seen_gradient: Arc<Mutex<std::collections::HashMap<String, u64>>> = Arc::default();
    let gradients = Arc::clone(&seen_gradient);
    let max_in_flight = Arc::new(AtomicU64::new(0));
    let in_flight = Arc::new(AtomicU64::new(0));
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind");
    let url = format!("http://{}", listener.local_addr().expect("addr"));
    let answer = Arc::new(answer);
    let (counter, max, now) = (Arc::clone(&seen), Arc::clone(&max_in_flight), in_flight);
    let router = axum::Router::new()
        .route("/healthz", axum::routing::get(|| async { "ok" }))
        .route(
            "/v1/evaluate",
            axum::routing::post(
                move |axum::Json(req): axum::Json<proto::EvaluationRequest>| {
                    let gradients = Arc::clone(&gradients);
                    let (counter, max, now, answer) = (
                        Arc::clone(&counter),
                        Arc::clone(&max),
                        Arc::clone(&now),
                        Arc::clone(&answer),
                    );
                    async move {
                        *counter
                            .lock()
                            .expect("lock")
                            .entry(format!("{:?}", req.densities))
                            .or_default() += 1;
                        if req.gradient {
                            *gradients
                                .lock()
                                .expect("lock")
                                .entry(format!("{:?}", req.densities))
                                .or_default() += 1;
                        }
                        let n = now.fetch_add(1, Ordering::SeqCst) + 1;
                        max.fetch_max(n, Ordering::SeqCst);
                        tokio::time::sleep(delay).await;
                        now.fetch_sub(1, Ordering::SeqCst);
                        let reply = match answer(&req.densities) {
                            Answer::Energy(l) => Answer::Smooth(l, vec![0.0; req.densities.len()]),
                            other => other,
                        };
                        match reply {
                            Answer::Smooth(l, g) => {
                                let asked = req.gradient;
                                let r = proto::EvaluationResponse {
                                    band_gradient: asked.then(|| vec![g; req.bands.len()]),
                                    smooth: asked.then_some(true),
                                    band_energy: vec![l; req.bands.len()],
                                    group_velocity: None,
                                    time_step: 1e-7,
                                    steps: 10,
                                    particles: 32,
                                    simulated_particles: 16,
                                    w_ref: 1.0,
                                    equilibrium_overlap: 1e-7,
                                    fingerprint: req.experiment.fingerprint(),
                                    elapsed_s: delay.as_secs_f64(),
                                    spectrum: None,
                                };
                                axum::Json(serde_json::to_value(r).expect("json")).into_response()
                            }
                            Answer::Energy(_) => unreachable!("answered above"),
                            Answer::Unstable => (
                                StatusCode::INTERNAL_SERVER_ERROR,
                                axum::Json(json!({"error": {"code": "simulation_failed",
                                    "message": "stand-in: unstable"}})),
                            )
                                .into_response(),
                            Answer::Reject => (
                                StatusCode::UNPROCESSABLE_ENTITY,
                                axum::Json(json!({"error": {"code": "invalid_request",
                                    "message": "stand-in: refused"}})),
                            )
                                .into_response(),
                        }
                    }
                },
            ),
        );
    tokio::spawn(async move {
        let _ = axum::serve(listener, router).await;
    });
    StandIn {
        url,
        seen,
        seen_gradient,
        max_in_flight,
    }
}

/// Waits until job `id`'s screen has at least `n` layouts evaluated.
pub async fn wait_for_screen(api: &Api, id: &str, n: u64, timeout: Duration) {
    let t0 = std::time::Instant::now();
    loop {
        let v = api.job(id).await;
        if v["progress"]["screen_done"].as_u64().unwrap_or(0) >= n {
            return;
        }
        assert!(t0.elapsed() < timeout, "screen of {id} stuck: {v}");
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
}

/// The files of a tar archive by name.
pub fn untar(bytes: &[u8]) -> std::collections::BTreeMap<String, Vec<u8>> {
    let mut out = std::collections::BTreeMap::new();
    let mut archive = tar::Archive::new(bytes);
    for entry in archive.entries().expect("tar entries") {
        let mut entry = entry.expect("tar entry");
        let name = entry.path().expect("path").to_string_lossy().into_owned();
        let mut data = Vec::new();
        std::io::Read::read_to_end(&mut entry, &mut data).expect("read entry");
        out.insert(name, data);
    }
    out
}

/// PNG width and height, from the IHDR chunk.
pub fn png_size(bytes: &[u8]) -> (u32, u32) {
    assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"), "not a PNG");
    let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
    (be(&bytes[16..20]), be(&bytes[20..24]))
}
