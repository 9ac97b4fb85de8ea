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
        band: crate::spec::stripes()[1],
        optimizer: proto::OptimizerOptions {
            ftol: 0.0,
            maxfev: Some(evaluations.max(1) as u64),
            ..proto::OptimizerOptions::default()
        },
    };
    let started = Instant::now();
    let id = app.create_job(request).await?;
    let mut overhead = Vec::new();
    let mut wall = Vec::new();
    let mut worker = Vec::new();
    loop {
        match tokio::time::timeout(Duration::from_millis(200), events.recv()).await {
            Ok(Ok(p)) if p.job_id == id && p.served == Served::Worker => {
                let w = p.wall.as_secs_f64() * 1e3;
                overhead.push(w - p.worker_elapsed * 1e3);
                wall.push(w);
                worker.push(p.worker_elapsed * 1e3);
            }
            Ok(Ok(_)) => {}
            Ok(Err(tokio::sync::broadcast::error::RecvError::Lagged(n))) => {
                return Err(Error::Internal(format!("bench: lost {n} progress events")))
            }
            Ok(Err(_)) => break,
            Err(_) => {
                if !app.jobs().is_active(&id) {
                    break;
                }
            }
        }
    }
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
