//! The report folder `coordinator run` writes for a finished job:
//! - `result.json`: the job as `GET /v1/jobs/{id}` shows it (result included);
//! - `evaluations.csv`: every evaluation, header
//!   `seq,source,worker,elapsed_s,band_energy,value,x0..x{n-1},d0..d{n-1},created_at`
//!   (floats written shortest-round-trip, so they parse back to the stored bits; a
//!   non-finite value is written as `NaN`/`inf`);
//! - `spectrum.png`: the forward spectrum of the best point found (`best.densities`),
//!   simulated once more in this process with the worker library (`worker::plot`).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::spec::JobSpec;
use crate::store::{Store, MAX_PAGE};

/// What was written.
#[derive(Debug, Clone)]
pub struct Report {
    /// The folder.
    pub dir: PathBuf,
    /// `result.json`.
    pub result: PathBuf,
    /// `evaluations.csv`.
    pub evaluations: PathBuf,
    /// `spectrum.png`, when a best point exists and it could be drawn.
    pub spectrum: Option<PathBuf>,
}

/// The job's evaluations as CSV.
pub async fn evaluations_csv(store: &Store, job_id: &str, dimension: usize) -> Result<String> {
    let mut out = String::from("seq,source,worker,elapsed_s,band_energy,value");
    for i in 0..dimension {
        let _ = write!(out, ",x{i}");
    }
    for i in 0..dimension {
        let _ = write!(out, ",d{i}");
    }
    out.push_str(",created_at\n");
    let mut after = None;
    loop {
        let page = store.evaluations(job_id, after, MAX_PAGE).await?;
        let Some(last) = page.last() else { break };
        after = Some(last.seq);
        for r in &page {
            let source = match r.source {
                proto::EvaluationSource::Worker => "worker",
                proto::EvaluationSource::Cache => "cache",
            };
            let _ = write!(
                out,
                "{},{source},{},{:?},{:?},{:?}",
                r.seq,
                r.worker.as_deref().unwrap_or(""),
                r.elapsed_s,
                r.band_energy,
                r.value
            );
            for v in r.x.iter().chain(&r.densities) {
                let _ = write!(out, ",{v:?}");
            }
            let _ = writeln!(out, ",{}", r.created_at);
        }
    }
    Ok(out)
}

/// Writes the report of job `job_id` into `dir` (created if needed).
pub async fn write(store: &Store, job_id: &str, dir: &Path) -> Result<Report> {
    let job = store
        .job(job_id)
        .await?
        .ok_or_else(|| Error::NotFound(format!("no job {job_id}")))?;
    let spec = JobSpec::from_stored(&job.spec)?;
    let view = store.job_view(&job).await?;
    std::fs::create_dir_all(dir)?;
    let result = dir.join("result.json");
    let json = serde_json::to_string_pretty(&view)
        .map_err(|e| Error::Internal(format!("result.json: {e}")))?;
    std::fs::write(&result, json + "\n")?;
    let evaluations = dir.join("evaluations.csv");
    std::fs::write(
        &evaluations,
        evaluations_csv(store, job_id, spec.dimension).await?,
    )?;
    let mut spectrum = None;
    if let Some(best) = view.best {
        let path = dir.join("spectrum.png");
        let experiment = spec.request.experiment.clone();
        let target = path.clone();
        let drawn =
            tokio::task::spawn_blocking(move || draw(&experiment, &best.densities, &target))
                .await
                .map_err(|e| Error::Internal(format!("spectrum thread: {e}")))?;
        match drawn {
            Ok(()) => spectrum = Some(path),
            Err(e) => tracing::warn!(error = %e, "spectrum.png not written"),
        }
    }
    Ok(Report {
        dir: dir.to_owned(),
        result,
        evaluations,
        spectrum,
    })
}

/// Simulates `densities` and draws the forward spectrum to `path`.
fn draw(experiment: &proto::Experiment, densities: &[f64], path: &Path) -> Result<()> {
    let fail = |e: worker::Error| Error::Internal(format!("spectrum.png: {e}"));
    let exp = worker::Experiment::try_from(experiment).map_err(fail)?;
    let prep = worker::evaluation::PreparedExperiment::new(&exp).map_err(fail)?;
    let ev = worker::evaluation::evaluate(&prep, densities, &[]).map_err(fail)?;
    let grid = ev.spectrum.energy(worker::experiment::Direction::Forward);
    worker::plot::spectrum_png(path, &grid, &worker::plot::PlotInfo::of(&prep)).map_err(fail)
}
