//! `coordinator bench`: the coordinator's overhead per evaluation.
//!
//! A real coordinator (fresh database in a temporary folder, an fsync per commit as `serve`
//! does by default, or WAL `synchronous = NORMAL` as with `serve --no-fsync`) and one
//! in-process worker service on loopback run a Powell search over a tiny column
//! (`k = 2, n = 8`, buffer 1, crystal 2, detector 3), so the physics is cheap and the
//! service's cost shows. For every evaluation simulated by the worker, the overhead is the
//! wall time of the objective call (the search asking for the point to the value returned:
//! cache lookup, queueing, HTTP both ways, JSON, the committed SQLite transaction, the
//! thread hand-offs) minus the worker's own `elapsed_s`.
//!
//! With `in_flight > 1` ([`run_concurrent`]) the worker is a stand-in that answers at once
//! (its energy a smooth function of the densities), so the coordinator is the bottleneck:
//! a global job's exhaustive screen keeps `in_flight` evaluations out, and the overhead per
//! evaluation is the screen's wall time over its layouts (the reciprocal of the
//! coordinator's throughput), each row committed as durably as `serve` commits it.

use std::time::{Duration, Instant};

use crate::app::{App, Config};
use crate::error::{Error, Result};
use crate::local::LocalWorker;
use crate::metrics::Served;

/// The benchmark's measurements, milliseconds.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BenchReport {
    /// Evaluations simulated by the worker and measured.
    pub evaluations: usize,
    /// Median overhead per evaluation.
    pub median_overhead_ms: f64,
    /// 10th percentile of the overhead.
    pub p10_overhead_ms: f64,
    /// 90th percentile of the overhead.
    pub p90_overhead_ms: f64,
    /// Median wall time per objective call.
    pub median_wall_ms: f64,
    /// Median worker `elapsed_s`.
    pub median_worker_ms: f64,
    /// Whole search, wall clock.
    pub total_s: f64,
}

/// The experiment of the benchmark (and of the tests): the tiny column.
pub fn tiny_experiment() -> proto::Experiment {
    proto::Experiment {
        column: proto::Column {
            k: 2,
            n: 8,
            buffer: 1,
            crystal: 2,
            detector: 3,
        },
        ..proto::Experiment::default()
    }
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// Hands every progress event of job `id` to `seen` until its search stops.
async fn watch(
    app: &App,
    id: &str,
    events: &mut tokio::sync::broadcast::Receiver<crate::jobs::Progress>,
    mut seen: impl FnMut(&crate::jobs::Progress),
) -> Result<()> {
    loop {
        match tokio::time::timeout(Duration::from_millis(200), events.recv()).await {
            Ok(Ok(p)) if p.job_id == id => seen(&p),
            Ok(Ok(_)) => {}
            Ok(Err(tokio::sync::broadcast::error::RecvError::Lagged(n))) => {
                return Err(Error::Internal(format!("bench: lost {n} progress events")))
            }
            Ok(Err(_)) => return Ok(()),
            Err(_) => {
                if !app.jobs().is_active(id) {
                    return Ok(());
                }
            }
        }
    }
}

/// What [`run_concurrent`] measured.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ConcurrentReport {
    /// Evaluations kept in flight (the stand-in's slots).
    pub in_flight: usize,
    /// Screen layouts evaluated (all from the stand-in).
    pub evaluations: usize,
    /// Screen wall time over its evaluations: the coordinator's cost per evaluation.
    pub overhead_ms: f64,
    /// Evaluations per second through the coordinator.
    pub per_second: f64,
    /// Median wall time of one evaluation, ask to value (queueing included).
    pub median_wall_ms: f64,
    /// Screen wall time.
    pub screen_s: f64,
}

/// A stand-in worker on loopback: answers every evaluation after `delay` with
/// `L = 1e-9 (1 + sum (d - 1.1)^2)` for each band.
async fn stand_in(delay: Duration) -> Result<(String, tokio::task::JoinHandle<()>)> {
    use axum::routing::{get, post};
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
    let url = format!("http://{}", listener.local_addr()?);
    let router = axum::Router::new()
        .route("/healthz", get(|| async { "ok" }))
        .route(
            "/v1/evaluate",
            post(
                move |axum::Json(req): axum::Json<proto::EvaluationRequest>| async move {
                    if !delay.is_zero() {
                        tokio::time::sleep(delay).await;
                    }
                    let l = 1e-9
                        * (1.0
                            + req
                                .densities
                                .iter()
                                .map(|d| (d - 1.1) * (d - 1.1))
                                .sum::<f64>());
                    axum::Json(proto::EvaluationResponse {
                        band_energy: vec![l; req.bands.len()],
                        group_velocity: None,
                        time_step: 1e-7,
                        steps: 1,
                        particles: 0,
                        simulated_particles: 0,
                        w_ref: 1.0,
                        equilibrium_overlap: 0.0,
                        fingerprint: req.experiment.fingerprint(),
                        elapsed_s: 0.0,
                        spectrum: None,
                        band_gradient: None,
                        smooth: None,
                    })
                },
            ),
        );
    let task = tokio::spawn(async move {
        let router = net::harden(router, net::Limits::default());
        let _ = net::serve(
            listener,
            router,
            net::Serve::default(),
            std::future::pending(),
        )
        .await;
    });
    Ok((url, task))
}

/// A global job whose exhaustive screen is all its work: `2^crystal` layouts of a tiny
/// column (one polish of one evaluation after it).
fn screen_job(name: &str, crystal: u32) -> proto::JobRequest {
    proto::JobRequest {
        name: Some(name.into()),
        experiment: proto::Experiment {
            column: proto::Column {
                k: 2,
                n: crystal + 6,
                buffer: 1,
                crystal,
                detector: 3,
            },
            ..proto::Experiment::default()
        },
        band: Some(crate::spec::stripes()[1]),
        objective: None,
        optimizer: proto::OptimizerOptions {
            method: proto::OptimizerMethod::Global,
            screen_budget: Some(1u64 << crystal),
            polish: Some(1),
            maxfev: Some(1),
            ..proto::OptimizerOptions::default()
        },
    }
}

/// Runs a global job's exhaustive screen of `2^crystal` layouts with `in_flight`
/// evaluations out at once against a stand-in worker, and measures the coordinator.
pub async fn run_concurrent(
    crystal: u32,
    in_flight: usize,
    synchronous_full: bool,
) -> Result<ConcurrentReport> {
    let dir = tempfile::tempdir()?;
    let (url, stand_in) = stand_in(Duration::ZERO).await?;
    let app = App::start(Config {
        db: dir.path().join("bench.db"),
        synchronous_full,
        workers: vec![url],
        static_slots: u32::try_from(in_flight.max(1)).unwrap_or(u32::MAX),
        ..Config::default()
    })
    .await?;
    let mut events = app.jobs().subscribe();
    let request = screen_job("bench-concurrent", crystal);
    let id = app.jobs().create(request).await?;
    let mut wall = Vec::new();
    let (mut first, mut last) = (None, None);
    watch(&app, &id, &mut events, |p| {
        if p.phase == proto::Phase::Screen {
            let now = Instant::now();
            // The first value's own wall time is when the screen's batch went out.
            first.get_or_insert(now - p.wall);
            last = Some(now);
            wall.push(p.wall.as_secs_f64() * 1e3);
        }
    })
    .await?;
    app.shutdown().await;
    stand_in.abort();
    let screen_s = match (first, last) {
        (Some(a), Some(b)) => (b - a).as_secs_f64(),
        _ => {
            return Err(Error::Internal(
                "bench: the screen evaluated nothing".into(),
            ))
        }
    };
    wall.sort_by(f64::total_cmp);
    let n = wall.len();
    Ok(ConcurrentReport {
        in_flight,
        evaluations: n,
        overhead_ms: screen_s * 1e3 / n as f64,
        per_second: n as f64 / screen_s,
        median_wall_ms: quantile(&wall, 0.5),
        screen_s,
    })
}

/// Runs a search of `evaluations` evaluations and measures it.
pub async fn run(evaluations: usize, synchronous_full: bool) -> Result<BenchReport> {
    let dir = tempfile::tempdir()?;
    let workers = LocalWorker::start_many(1, 1).await?;
    let app = App::start(Config {
        db: dir.path().join("bench.db"),
        synchronous_full,
        workers: workers.iter().map(|w| w.url.clone()).collect(),
        ..Config::default()
    })
    .await?;
    let mut events = app.jobs().subscribe();
    let request = proto::JobRequest {
        name: Some("bench".into()),
        experiment: tiny_experiment(),
        band: Some(crate::spec::stripes()[1]),
        objective: None,
        optimizer: proto::OptimizerOptions {
            ftol: Some(0.0),
            maxfev: Some(evaluations.max(1) as u64),
            ..proto::OptimizerOptions::default()
        },
    };
    let started = Instant::now();
    let id = app.jobs().create(request).await?;
    let mut overhead = Vec::new();
    let mut wall = Vec::new();
    let mut worker = Vec::new();
    watch(&app, &id, &mut events, |p| {
        if p.served == Served::Worker {
            let w = p.wall.as_secs_f64() * 1e3;
            overhead.push(w - p.worker_elapsed * 1e3);
            wall.push(w);
            worker.push(p.worker_elapsed * 1e3);
        }
    })
    .await?;
    let total_s = started.elapsed().as_secs_f64();
    let job = app.store().job(&id).await?;
    if let Some(j) = &job {
        if j.status != proto::JobStatus::Succeeded {
            return Err(Error::Internal(format!(
                "bench search ended {}: {}",
                j.status,
                j.error.as_deref().unwrap_or("")
            )));
        }
    }
    app.shutdown().await;
    for w in workers {
        w.stop().await;
    }
    for v in [&mut overhead, &mut wall, &mut worker] {
        v.sort_by(f64::total_cmp);
    }
    Ok(BenchReport {
        evaluations: overhead.len(),
        median_overhead_ms: quantile(&overhead, 0.5),
        p10_overhead_ms: quantile(&overhead, 0.1),
        p90_overhead_ms: quantile(&overhead, 0.9),
        median_wall_ms: quantile(&wall, 0.5),
        median_worker_ms: quantile(&worker, 0.5),
        total_s,
    })
}

/// What [`run_watch`] measured: how late a row's event reaches a client of
/// `GET /v1/jobs/{id}/events`, and what streaming the job's `evaluations.csv` costs.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct WatchReport {
    /// Evaluation events received (every row of the job).
    pub events: usize,
    /// Event latency, ms: receive time minus the row's `created_at` (taken when its commit
    /// began, so the commit itself is counted), median.
    pub event_latency_median_ms: f64,
    /// Its 90th percentile.
    pub event_latency_p90_ms: f64,
    /// Its 99th percentile.
    pub event_latency_p99_ms: f64,
    /// Its maximum.
    pub event_latency_max_ms: f64,
    /// Rows of the CSV (header aside).
    pub csv_rows: usize,
    /// Its size, MB.
    pub csv_mb: f64,
    /// Wall time to stream it, s.
    pub csv_s: f64,
    /// Resident memory of this process before the CSV request, MB.
    pub rss_before_mb: f64,
    /// The highest resident memory sampled (every 5 ms) while it streamed, MB.
    pub rss_peak_mb: f64,
}

/// Resident memory of this process, MB (Linux `/proc/self/status`; NaN elsewhere).
fn rss_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("VmRSS:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn epoch_now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// Serves a coordinator on loopback, runs a global job's exhaustive screen of `2^crystal`
/// layouts against the stand-in worker (`in_flight` at once) while a client follows its
/// events, then streams its `evaluations.csv` while sampling this process's memory.
/// `delay`: how long the stand-in takes per evaluation (0: at once, the coordinator is the
/// bottleneck; 25 ms: about a real worker's).
pub async fn run_watch(crystal: u32, in_flight: usize, delay: Duration) -> Result<WatchReport> {
    let dir = tempfile::tempdir()?;
    let (worker, stand_in) = stand_in(delay).await?;
    let app = App::start(Config {
        db: dir.path().join("bench.db"),
        synchronous_full: false,
        workers: vec![worker],
        static_slots: u32::try_from(in_flight.max(1)).unwrap_or(u32::MAX),
        ..Config::default()
    })
    .await?;
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
    let url = format!("http://{}", listener.local_addr()?);
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn(crate::api::serve(listener, app.clone(), async move {
        let _ = stopped.await;
    }));
    let request = screen_job("bench-watch", crystal);
    let client = reqwest::Client::new();
    let fail = |e: reqwest::Error| Error::Internal(format!("bench client: {e}"));
    let id = app.jobs().create(request).await?;
    let mut resp = client
        .get(format!("{url}/v1/jobs/{id}/events"))
        .send()
        .await
        .map_err(fail)?;
    let mut latency = Vec::new();
    let mut buf = String::new();
    'read: while let Some(chunk) = resp.chunk().await.map_err(fail)? {
        let now = epoch_now();
        buf.push_str(&String::from_utf8_lossy(&chunk));
        while let Some(end) = buf.find("\n\n") {
            let block: String = buf.drain(..end + 2).collect();
            let Some(data) = block.lines().find_map(|l| l.strip_prefix("data:")) else {
                continue;
            };
            let v: serde_json::Value = serde_json::from_str(data.trim())
                .map_err(|e| Error::Internal(format!("bench: event data: {e}")))?;
            if block.contains("event: status") || block.contains("event:status") {
                if v["status"] != "queued" && v["status"] != "running" {
                    break 'read;
                }
            } else if let Some(t) = v["created_at"]
                .as_str()
                .and_then(proto::timestamp::epoch_seconds)
            {
                latency.push((now - t) * 1e3);
            }
        }
    }
    latency.sort_by(f64::total_cmp);
    // The CSV, chunk by chunk, counted and dropped.
    let rss_before_mb = rss_mb();
    let peak = std::sync::Arc::new(std::sync::Mutex::new(rss_before_mb));
    let sampling = {
        let peak = std::sync::Arc::clone(&peak);
        tokio::spawn(async move {
            loop {
                let r = rss_mb();
                if let Ok(mut p) = peak.lock() {
                    *p = p.max(r);
                }
                tokio::time::sleep(Duration::from_millis(5)).await;
            }
        })
    };
    let started = Instant::now();
    let mut csv = client
        .get(format!("{url}/v1/jobs/{id}/evaluations.csv"))
        .send()
        .await
        .map_err(fail)?;
    let (mut bytes, mut lines) = (0usize, 0usize);
    while let Some(chunk) = csv.chunk().await.map_err(fail)? {
        bytes += chunk.len();
        lines += chunk.iter().filter(|&&b| b == b'\n').count();
    }
    let csv_s = started.elapsed().as_secs_f64();
    sampling.abort();
    let rss_peak_mb = peak.lock().map_or(f64::NAN, |p| *p);
    let _ = stop.send(());
    let _ = server.await;
    stand_in.abort();
    Ok(WatchReport {
        events: latency.len(),
        event_latency_median_ms: quantile(&latency, 0.5),
        event_latency_p90_ms: quantile(&latency, 0.9),
        event_latency_p99_ms: quantile(&latency, 0.99),
        event_latency_max_ms: latency.last().copied().unwrap_or(f64::NAN),
        csv_rows: lines.saturating_sub(1),
        csv_mb: bytes as f64 / 1e6,
        csv_s,
        rss_before_mb,
        rss_peak_mb,
    })
}
