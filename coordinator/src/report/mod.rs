//! Reports: everything the coordinator draws or writes for people, from stored results
//! only. The coordinator never simulates (ARCHITECTURE.md): the one picture that needs a
//! simulation, a job's best point's spectrum, is asked of the worker pool
//! (`"spectrum": true`) the first time a report needs it and kept in the `spectra` table.
//!
//! - This file: the folder `coordinator run` writes for a finished job ([`write`]):
//!   - `result.json`: the job as `GET /v1/jobs/{id}` shows it (result included);
//!   - `evaluations.csv`: every evaluation, header
//!     `seq,source,worker,elapsed_s,band_energy,value,x0..x{n-1},d0..d{n-1},created_at,phase,start,step,g0..g{n-1}`
//!     (floats written shortest-round-trip, so they parse back to the stored bits; a
//!     non-finite value is written as `NaN`/`inf`; `g_i` is the row's gradient, empty
//!     when none was computed);
//!   - `job-NAME.png`: the density profile and the objective trace, as the campaign report
//!     draws a job (Figs. 4/5 A, B);
//!   - `spectrum.png`: the forward spectrum of the best point found (`best.densities`),
//!     drawn from the stored answer ([`best_spectrum`]).
//! - [`campaign`]: the campaign report (`coordinator report`): Markdown and PNG figures.
//! - [`archive`]: the report archives of the REST API, one tar each, made by [`Reports`].
//!
//! The drawing itself is the `plot` crate's, shared with the worker (one font).

use std::path::{Path, PathBuf};
use std::time::Duration;

use crate::error::{Error, Result};
use crate::pool::{Outcome, Pool};
use crate::spec::JobSpec;
use crate::store::{Store, MAX_PAGE};

pub mod archive;
pub mod campaign;
pub mod csv;

pub use archive::{tar_dir, Archive, Reports, CONCURRENT_REPORTS};

/// How long a report waits for the pool to answer its spectrum request before it goes on
/// without the picture (a later report asks again).
pub const SPECTRUM_WAIT: Duration = Duration::from_secs(300);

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
    /// `job-NAME.png`: the density profile and the objective trace (Figs. 4/5 A, B, as
    /// `coordinator report` draws them), when it could be drawn.
    pub figure: Option<PathBuf>,
}

/// The job's evaluations as CSV ([`csv::Columns`] without the stripes).
pub async fn evaluations_csv(store: &Store, job_id: &str, dimension: usize) -> Result<String> {
    let columns = csv::Columns {
        dimension,
        stripes: false,
    };
    let mut out = columns.header();
    let mut after = None;
    loop {
        let page = store.evaluations(job_id, after, MAX_PAGE).await?;
        let Some(last) = page.last() else { break };
        after = Some(last.seq);
        for r in &page {
            columns.write_row(&mut out, r, &[]);
        }
    }
    Ok(out)
}

/// Writes the report of job `job_id` into `dir` (created if needed). `pool`: where to ask
/// for the best point's spectrum when it is not stored (none: draw it only if stored).
pub async fn write(store: &Store, pool: Option<&Pool>, job_id: &str, dir: &Path) -> Result<Report> {
    let job = store.existing_job(job_id).await?;
    let spec = JobSpec::from_stored(&job.spec)?;
    let view = crate::jobs::view::stored_view(store, &job).await?;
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
    let figure = job_figure(store, &job, &spec, &view, dir).await?;
    let mut spectrum = None;
    if let Some(best) = &view.best {
        if let Some(answer) = best_spectrum(store, pool, job_id, &spec, &best.densities).await? {
            let path = dir.join("spectrum.png");
            let experiment = spec.request.experiment.clone();
            let target = path.clone();
            let drawn =
                tokio::task::spawn_blocking(move || spectrum_png(&target, &experiment, &answer))
                    .await
                    .map_err(|e| Error::Internal(format!("spectrum thread: {e}")))?;
            match drawn {
                Ok(()) => spectrum = Some(path),
                Err(e) => tracing::warn!(error = %e, "spectrum.png not written"),
            }
        }
    }
    Ok(Report {
        dir: dir.to_owned(),
        result,
        evaluations,
        spectrum,
        figure,
    })
}

/// Draws `job-NAME.png` into `dir`: the result's densities (else the best so far's) and
/// every value in seq order.
async fn job_figure(
    store: &Store,
    job: &crate::store::JobRecord,
    spec: &JobSpec,
    view: &proto::Job,
    dir: &Path,
) -> Result<Option<PathBuf>> {
    let mut values = Vec::new();
    let mut after = None;
    loop {
        let page = store.evaluations(&job.id, after, MAX_PAGE).await?;
        let Some(last) = page.last() else { break };
        after = Some(last.seq);
        values.extend(page.iter().map(|r| r.value));
    }
    let densities = match (&view.result, &view.best) {
        (Some(r), _) => Some(spec.map.densities(&r.x)),
        (None, Some(b)) => Some(b.densities.clone()),
        (None, None) => None,
    };
    let path = dir.join(format!("job-{}.png", campaign::sanitize(&job.name)));
    let experiment = &spec.request.experiment;
    let c = experiment.column;
    let range = experiment.density_range;
    let (target, name) = (path.clone(), job.name.clone());
    let drawn = tokio::task::spawn_blocking(move || {
        if !plot::register_font() {
            return Err("the embedded font did not load".to_owned());
        }
        plot::charts::job_figure(
            &target,
            &name,
            c.n,
            (1 + c.buffer)..(1 + c.buffer + c.crystal),
            range,
            densities.as_deref(),
            &values,
        )
        .map_err(|e| e.to_string())
    })
    .await
    .map_err(|e| Error::Internal(format!("figure thread: {e}")))?;
    Ok(match drawn {
        Ok(()) => Some(path),
        Err(e) => {
            tracing::warn!(error = %e, "job figure not written");
            None
        }
    })
}

/// The worker's full answer (spectrum included) for `densities` of job `job_id`'s
/// experiment: the stored one, else asked of `pool` once and stored. `None` when there is
/// no pool, it has no worker, or the worker could not answer within [`SPECTRUM_WAIT`]
/// (logged; the report goes on without the picture).
pub async fn best_spectrum(
    store: &Store,
    pool: Option<&Pool>,
    job_id: &str,
    spec: &JobSpec,
    densities: &[f64],
) -> Result<Option<proto::EvaluationResponse>> {
    if let Some(stored) = store.spectrum(&spec.fingerprint, densities).await? {
        return Ok(Some(stored));
    }
    let Some(pool) = pool.filter(|p| p.capacity() > 0) else {
        return Ok(None);
    };
    let request = proto::EvaluationRequest {
        experiment: spec.request.experiment.clone(),
        densities: densities.to_vec(),
        bands: Vec::new(),
        spectrum: true,
        gradient: false,
    };
    let tenant = format!("report {job_id}");
    let answer = tokio::time::timeout(SPECTRUM_WAIT, pool.evaluate(&tenant, &request)).await;
    match answer {
        Ok(Ok(Outcome::Simulated { response, worker })) if response.spectrum.is_some() => {
            store
                .put_spectrum(&spec.fingerprint, densities, &response, &worker)
                .await?;
            Ok(Some(response))
        }
        Ok(Ok(Outcome::Simulated { worker, .. })) => {
            tracing::warn!(%worker, job = job_id, "the worker answered without the spectrum");
            Ok(None)
        }
        Ok(Ok(Outcome::Unstable { message, worker })) => {
            tracing::warn!(%worker, job = job_id, %message, "the best point's spectrum went unstable");
            Ok(None)
        }
        Ok(Err(e)) => {
            tracing::warn!(job = job_id, error = %e, "the best point's spectrum was not answered");
            Ok(None)
        }
        Err(_) => {
            tracing::warn!(
                job = job_id,
                "the best point's spectrum took over {SPECTRUM_WAIT:?}"
            );
            Ok(None)
        }
    }
}

/// Draws the forward spectrum of a worker's `answer` for `experiment` to `path`, with the
/// homogeneous branch at the answer's `equilibrium_overlap` (nothing simulated here).
pub fn spectrum_png(
    path: &Path,
    experiment: &proto::Experiment,
    answer: &proto::EvaluationResponse,
) -> std::result::Result<(), String> {
    let grid = answer
        .spectrum
        .as_ref()
        .map(grid_of)
        .ok_or("the answer carries no spectrum")?;
    let info = plot_info(experiment, answer.equilibrium_overlap)?;
    plot::spectrum_png(path, &grid, &info).map_err(|e| e.to_string())
}

/// The wire grid as the plot's: the spacings from the axes themselves.
pub(crate) fn grid_of(s: &proto::SpectrumGrid) -> physics::spectrum::Grid {
    let d_mu = if s.mu.len() > 1 {
        std::f64::consts::PI * (s.mu[1] - s.mu[0])
    } else {
        std::f64::consts::PI
    };
    let d_omega = if s.omega.len() > 1 {
        s.omega[1] - s.omega[0]
    } else {
        1.0
    };
    physics::spectrum::Grid {
        mu_over_pi: s.mu.clone(),
        omega: s.omega.clone(),
        d_mu,
        d_omega,
        energy: s.energy.clone(),
    }
}

/// What the picture says besides the spectrum, the branch at the stored overlap.
fn plot_info(e: &proto::Experiment, overlap: f64) -> std::result::Result<plot::PlotInfo, String> {
    let exp = worker::wire::experiment_from_wire(e).map_err(|e| e.to_string())?;
    Ok(plot::PlotInfo {
        wave: exp.wave,
        window: exp.window,
        taper: exp.taper,
        column: exp.column,
        branch: plot::Branch::at_overlap(exp.wave, &exp.material, overlap),
    })
}
