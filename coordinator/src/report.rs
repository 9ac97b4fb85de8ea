//! The report folder `coordinator run` writes for a finished job:
//! - `result.json`: the job as `GET /v1/jobs/{id}` shows it (result included);
//! - `evaluations.csv`: every evaluation, header
//!   `seq,source,worker,elapsed_s,band_energy,value,x0..x{n-1},d0..d{n-1},created_at,phase,start,step`
//!   (floats written shortest-round-trip, so they parse back to the stored bits; a
//!   non-finite value is written as `NaN`/`inf`);
//! - `spectrum.png`: the forward spectrum of the best point found (`best.densities`),
//!   simulated once more in this process with the worker library (`worker::plot`).
//!
//! And the report archives of the REST API ([`campaign_archive`], [`job_archive`]): the
//! folder `coordinator report` would write, generated into a temporary folder and returned
//! as one tar archive ([`tar_dir`]), one report at a time per [`App::report_permit`].

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use crate::campaign::Campaign;
use crate::error::{Error, Result};
use crate::spec::JobSpec;
use crate::store::{Store, MAX_PAGE};
use crate::App;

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
    out.push_str(",created_at,phase,start,step\n");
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
            let _ = writeln!(out, ",{},{},{},{}", r.created_at, r.phase, r.start, r.step);
        }
    }
    Ok(out)
}

/// Writes the report of job `job_id` into `dir` (created if needed).
pub async fn write(store: &Store, job_id: &str, dir: &Path) -> Result<Report> {
    let job = store.existing_job(job_id).await?;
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

/// A report as one tar archive.
#[derive(Debug, Clone)]
pub struct Archive {
    /// A file name for it, e.g. `campaign-fig2-report.tar`.
    pub file_name: String,
    /// The archive.
    pub bytes: Vec<u8>,
}

/// Every regular file of the (flat) folder `dir` as a tar archive, in name order, at the
/// archive's root: mode 0644, modified now, no owner (nothing of the server's file system
/// leaks into it).
pub fn tar_dir(dir: &Path) -> Result<Vec<u8>> {
    let mut names = Vec::new();
    for entry in std::fs::read_dir(dir)? {
        let entry = entry?;
        if entry.file_type()?.is_file() {
            names.push(entry.file_name());
        }
    }
    names.sort();
    let mtime = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let mut builder = tar::Builder::new(Vec::new());
    for name in names {
        let data = std::fs::read(dir.join(&name))?;
        let mut header = tar::Header::new_gnu();
        header.set_entry_type(tar::EntryType::Regular);
        header.set_size(data.len() as u64);
        header.set_mode(0o644);
        header.set_mtime(mtime);
        builder.append_data(&mut header, Path::new(&name), data.as_slice())?;
    }
    Ok(builder.into_inner()?)
}

/// What one archive holds: the report of `campaign` with these jobs, and for a job's
/// archive also that job's `coordinator run` folder.
struct Plan {
    campaign: Campaign,
    found: Vec<Option<crate::store::JobRecord>>,
    origin: String,
    job: Option<String>,
}

/// Generates a report into a temporary folder and archives it, on a task of its own holding
/// a report permit: a client that gives up does not cut a report short, and at most
/// [`crate::app::CONCURRENT_REPORTS`] are made at once. The drawing, the spectrum's
/// simulation and the archiving run on blocking threads.
async fn archive(app: &App, plan: Plan) -> Result<Vec<u8>> {
    let permit = app.report_permit().await?;
    let store = app.store().clone();
    tokio::spawn(async move {
        let _permit = permit;
        let dir = tempfile::tempdir()?;
        let w = crate::figures::write_jobs(
            &store,
            &plan.campaign,
            plan.found,
            dir.path(),
            &plan.origin,
        )
        .await?;
        for (file, why) in &w.failed {
            tracing::warn!(%file, error = %why, "report figure not drawn");
        }
        if let Some(id) = &plan.job {
            write(&store, id, dir.path()).await?;
        }
        let path = dir.path().to_owned();
        let bytes = tokio::task::spawn_blocking(move || tar_dir(&path))
            .await
            .map_err(|e| Error::Internal(format!("archive thread: {e}")))??;
        drop(dir);
        Ok(bytes)
    })
    .await
    .map_err(|e| Error::Internal(format!("report task: {e}")))?
}

/// `GET /v1/campaigns/{id}/report`: the campaign report (`coordinator report`) of stored
/// campaign `id`, with the jobs its last submission found, whatever their state.
pub async fn campaign_archive(app: &App, id: &str) -> Result<Archive> {
    let rec = app.store().existing_campaign(id).await?;
    let campaign = Campaign::parse(&rec.source)
        .map_err(|e| Error::Corrupt(format!("campaigns.source of {id}: {e}")))?;
    let mapped = app.store().campaign_jobs(id).await?;
    let mut found = Vec::with_capacity(campaign.jobs.len());
    for j in &campaign.jobs {
        found.push(match mapped.iter().find(|(entry, _)| *entry == j.id) {
            Some((_, job_id)) => app.store().job(job_id).await?,
            None => None,
        });
    }
    let origin = format!(
        "Campaign `{}` of the coordinator, submitted {} (last {}); report made {}.",
        rec.id,
        rec.created_at,
        rec.updated_at,
        proto::timestamp::now()
    );
    let file_name = format!(
        "campaign-{}-report.tar",
        crate::figures::sanitize(&rec.name)
    );
    let bytes = archive(
        app,
        Plan {
            campaign,
            found,
            origin,
            job: None,
        },
    )
    .await?;
    Ok(Archive { file_name, bytes })
}

/// `GET /v1/jobs/{id}/report`: job `id` reported as a one-job campaign plus its
/// `coordinator run` folder (`result.json`, `evaluations.csv`, `spectrum.png` once it has
/// a best point), whatever its state.
pub async fn job_archive(app: &App, id: &str) -> Result<Archive> {
    let job = app.store().existing_job(id).await?;
    let campaign = Campaign::single(job.name.clone(), JobSpec::from_stored(&job.spec)?);
    let origin = format!(
        "Job `{}` of the coordinator; report made {}.",
        job.id,
        proto::timestamp::now()
    );
    let file_name = format!("job-{}-report.tar", crate::figures::sanitize(&job.id));
    let bytes = archive(
        app,
        Plan {
            campaign,
            found: vec![Some(job)],
            origin,
            job: Some(id.to_owned()),
        },
    )
    .await?;
    Ok(Archive { file_name, bytes })
}
