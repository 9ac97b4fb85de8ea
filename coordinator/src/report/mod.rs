//! Reports: everything the coordinator draws or writes for people, from stored results
//! only. The coordinator never simulates (ARCHITECTURE.md): the one picture that needs a
//! simulation, a job's best point's spectrum, is asked of the worker pool
//! (`"spectrum": true`) the first time a report needs it and kept in the `spectra` table.
//!
//! - This file: the report of one job ([`write`]), the same folder whoever asks
//!   (`coordinator run` when its job ends, `coordinator report JOB-FILE|--job ID`,
//!   `GET /v1/jobs/{id}/report`), its files named by [`job_files`]:
//!   - `README.md`: the job titled as a job: what it was asked (experiment, band, search),
//!     what it found (baseline, δ, the suppression in the band in dB, densities), the
//!     figures;
//!   - `result.json`: the job as `GET /v1/jobs/{id}` shows it (result included);
//!   - `evaluations.csv`: every evaluation, header
//!     `seq,source,worker,elapsed_s,band_energy,value,x0..x{n-1},d0..d{n-1},created_at,phase,start,step,g0..g{n-1}`
//!     (floats written shortest-round-trip, so they parse back to the stored bits; a
//!     non-finite value is written as `NaN`/`inf`; `g_i` is the row's gradient, empty
//!     when none was computed);
//!   - `job-NAME.png`: the density profile and the objective trace, as the campaign report
//!     draws a job (Figs. 4/5 A, B);
//!   - `spectrum.png`: the forward spectrum of the best point found (`best.densities`)
//!     beside the homogeneous column's, on one colour scale, the job's band outlined and
//!     the suppression in it stated, drawn from stored answers ([`best_spectrum`]).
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
    /// `README.md`.
    pub markdown: PathBuf,
    /// `result.json`.
    pub result: PathBuf,
    /// `evaluations.csv`.
    pub evaluations: PathBuf,
    /// `spectrum.png`, when a best point exists and its spectrum could be drawn.
    pub spectrum: Option<PathBuf>,
    /// `job-NAME.png`: the density profile and the objective trace (Figs. 4/5 A, B, as
    /// `coordinator report` draws them), when it could be drawn.
    pub figure: Option<PathBuf>,
}

/// The files of a job's report, [`write`]'s whoever asks: `README.md`, `result.json`,
/// `evaluations.csv`, `job-NAME.png` and `spectrum.png` (the last once the job has a best
/// point whose spectrum is stored or can be asked of the pool).
pub fn job_files(job_name: &str) -> [String; 5] {
    [
        "README.md".to_owned(),
        "result.json".to_owned(),
        "evaluations.csv".to_owned(),
        job_figure_name(job_name),
        "spectrum.png".to_owned(),
    ]
}

fn job_figure_name(job_name: &str) -> String {
    format!("job-{}.png", campaign::sanitize(job_name))
}

/// The suppression in the band in decibels: `10 log10(L_best / L_homogeneous)`, from the
/// stored band energies (the job's best value is `delta = L_best / L(X0)`). `None` when
/// `delta` is not finite and positive.
pub fn suppression_db(delta: f64) -> Option<f64> {
    (delta.is_finite() && delta > 0.0).then(|| 10.0 * delta.log10())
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

/// Writes the report of job `job_id` into `dir` (created if needed): the files of
/// [`job_files`]. `pool`: where to ask for the best point's and the homogeneous column's
/// spectra when they are not stored (none: draw them only if stored). `origin`: a line of
/// Markdown under the title saying where the data comes from (empty: none).
pub async fn write(
    store: &Store,
    pool: Option<&Pool>,
    job_id: &str,
    dir: &Path,
    origin: &str,
) -> Result<Report> {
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
            let ones = spec.homogeneous();
            let homogeneous = if best.densities == ones {
                None
            } else {
                best_spectrum(store, pool, job_id, &spec, &ones).await?
            };
            let path = dir.join("spectrum.png");
            let experiment = spec.request.experiment.clone();
            let band = *spec.objective.primary();
            let target = path.clone();
            let delta = best.fun;
            let drawn = tokio::task::spawn_blocking(move || {
                job_spectrum_png(
                    &target,
                    &experiment,
                    &band,
                    &answer,
                    homogeneous.as_ref(),
                    delta,
                )
            })
            .await
            .map_err(|e| Error::Internal(format!("spectrum thread: {e}")))?;
            match drawn {
                Ok(()) => spectrum = Some(path),
                Err(e) => tracing::warn!(error = %e, "spectrum.png not written"),
            }
        }
    }
    let markdown = dir.join("README.md");
    let md = job_markdown(
        &job,
        &spec,
        &view,
        origin,
        figure.is_some(),
        spectrum.is_some(),
    );
    std::fs::write(&markdown, md)?;
    Ok(Report {
        dir: dir.to_owned(),
        markdown,
        result,
        evaluations,
        spectrum,
        figure,
    })
}

/// `README.md` of a job's report.
fn job_markdown(
    job: &crate::store::JobRecord,
    spec: &JobSpec,
    view: &proto::Job,
    origin: &str,
    figure: bool,
    spectrum: bool,
) -> String {
    use std::fmt::Write as _;
    let mut md = String::new();
    let _ = writeln!(md, "# Job `{}`\n", job.name);
    let _ = writeln!(
        md,
        "Id `{}`, {}; created {}, last changed {}.\n",
        job.id, view.status, view.created_at, view.updated_at
    );
    if !origin.is_empty() {
        let _ = writeln!(md, "{origin}\n");
    }
    let r = &spec.request;
    let e = &r.experiment;
    let c = e.column;
    let band = spec.objective.primary();
    let _ = writeln!(md, "## What it was asked\n");
    let _ = writeln!(md, "| | |\n|---|---|");
    let _ = writeln!(
        md,
        "| column | K × K × N = {} × {} × {} cells, buffer {}, crystal {}, detector {} |",
        c.k, c.k, c.n, c.buffer, c.crystal, c.detector
    );
    let _ = writeln!(
        md,
        "| wave, window, direction, taper | {}, {}, {}, {} |",
        wire(&e.wave),
        wire(&e.window),
        wire(&e.direction),
        wire(&e.taper)
    );
    let _ = writeln!(
        md,
        "| band (`Ω = ω / ω_ref`, μ in units of π) | Ω ∈ [{}, {}), μ/π ∈ [{}, {}) |",
        band.omega[0], band.omega[1], band.mu_over_pi[0], band.mu_over_pi[1]
    );
    let _ = writeln!(
        md,
        "| relative densities allowed | [{}, {}] |",
        e.density_range[0], e.density_range[1]
    );
    let _ = writeln!(md, "| search | `{}` |", wire(&r.optimizer));
    let _ = writeln!(md, "| experiment fingerprint | `{}` |\n", spec.fingerprint);

    let _ = writeln!(md, "## What it found\n");
    let _ = writeln!(md, "| | |\n|---|---|");
    let fmt = |v: Option<f64>| v.map_or_else(|| "–".to_owned(), |x| format!("{x:.6e}"));
    let _ = writeln!(
        md,
        "| `L(X0, band)`, the homogeneous column's band energy | {} |",
        fmt(view.baseline)
    );
    if let Some(b) = &view.best {
        let _ = writeln!(md, "| best δ = `L / L(X0)` | {:.6} |", b.fun);
        let db = suppression_db(b.fun);
        let _ = writeln!(
            md,
            "| suppression in the band, `10 log10 δ` | {} |",
            db.map_or_else(|| "–".to_owned(), |d| format!("{d:.2} dB"))
        );
        let dens: Vec<String> = b.densities.iter().map(|d| format!("{d:.3}")).collect();
        let _ = writeln!(md, "| best densities | {} |", dens.join(" "));
    }
    if let Some(res) = &view.result {
        let _ = writeln!(md, "| final δ (the result's point) | {:.6} |", res.fun);
        let dens: Vec<String> = spec
            .map
            .densities(&res.x)
            .iter()
            .map(|d| format!("{d:.3}"))
            .collect();
        let _ = writeln!(
            md,
            "| final densities (drawn in panel A) | {} |",
            dens.join(" ")
        );
    }
    let _ = writeln!(md, "| evaluations | {} |", view.nfev);
    if let Some(err) = &view.error {
        let _ = writeln!(md, "| error | {} |", err.replace('|', "\\|"));
    }
    let _ = writeln!(md);
    let _ = writeln!(md, "## Figures\n");
    if spectrum {
        let _ = writeln!(
            md,
            "Forward spectrum of the best crystal beside the homogeneous column's, one colour \
             scale, the band outlined:\n\n![spectrum](spectrum.png)\n"
        );
    } else {
        let _ = writeln!(
            md,
            "No spectrum: no best point yet, or its spectrum is not stored and no worker was \
             asked (`coordinator run` and `GET /v1/jobs/{{id}}/report` ask one).\n"
        );
    }
    if figure {
        let f = job_figure_name(&job.name);
        let _ = writeln!(
            md,
            "(A) the densities along the column, (B) the objective of every evaluation, one \
             colour per search, the best so far in black:\n\n![{}]({f})\n",
            job.name
        );
    }
    let _ = writeln!(
        md,
        "Files: `result.json` (the job as the API shows it), `evaluations.csv` (every \
         evaluation)."
    );
    md
}

/// A wire value as its JSON text without quotes (`"P"` is `P`), for the Markdown.
fn wire<T: serde::Serialize>(v: &T) -> String {
    serde_json::to_string(v)
        .map(|s| s.trim_matches('"').to_owned())
        .unwrap_or_default()
}

/// The label of a trace point's search: `screen`, or the phase with its start when the
/// phase ran several (`polish 2`).
fn search_label(phase: proto::Phase, start: u64, several: bool) -> String {
    if several {
        format!("{} {start}", phase.as_str())
    } else {
        phase.as_str().to_owned()
    }
}

/// Draws `job-NAME.png` into `dir`: the result's densities (else the best so far's) and
/// every value in seq order, coloured by search.
async fn job_figure(
    store: &Store,
    job: &crate::store::JobRecord,
    spec: &JobSpec,
    view: &proto::Job,
    dir: &Path,
) -> Result<Option<PathBuf>> {
    let trace = trace(store, &job.id).await?;
    let densities = match (&view.result, &view.best) {
        (Some(r), _) => Some(spec.map.densities(&r.x)),
        (None, Some(b)) => Some(b.densities.clone()),
        (None, None) => None,
    };
    let path = dir.join(job_figure_name(&job.name));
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
            &trace,
        )
        .map(|_| ())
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

/// Every value of job `job_id` in seq order with the search that asked for it.
pub(crate) async fn trace(store: &Store, job_id: &str) -> Result<Vec<plot::charts::TracePoint>> {
    let mut rows = Vec::new();
    let mut after = None;
    loop {
        let page = store.evaluations(job_id, after, MAX_PAGE).await?;
        let Some(last) = page.last() else { break };
        after = Some(last.seq);
        rows.extend(page.iter().map(|r| (r.value, r.phase, r.start)));
    }
    let several = |phase: proto::Phase| {
        let mut starts = rows.iter().filter(|r| r.1 == phase).map(|r| r.2);
        let first = starts.next();
        starts.any(|s| Some(s) != first)
    };
    let many: Vec<proto::Phase> = proto::Phase::ALL
        .into_iter()
        .filter(|&p| several(p))
        .collect();
    Ok(rows
        .iter()
        .map(|&(value, phase, start)| plot::charts::TracePoint {
            value,
            search: search_label(phase, start, many.contains(&phase)),
        })
        .collect())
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
/// homogeneous branch at the answer's `equilibrium_overlap` and `bands` outlined (nothing
/// simulated here).
pub fn spectrum_png(
    path: &Path,
    experiment: &proto::Experiment,
    answer: &proto::EvaluationResponse,
    bands: &[proto::Band],
) -> std::result::Result<(), String> {
    let grid = answer
        .spectrum
        .as_ref()
        .map(grid_of)
        .ok_or("the answer carries no spectrum")?;
    let info = plot_info(experiment, answer.equilibrium_overlap)?;
    let bands: Vec<physics::spectrum::Band> = bands.iter().map(band_of).collect();
    plot::spectrum_png(path, &grid, &info, &bands)
        .map(|_| ())
        .map_err(|e| e.to_string())
}

/// A job's `spectrum.png`: the best crystal's spectrum (`best`) beside the homogeneous
/// column's (`homogeneous`, when stored) on one colour scale, `band` outlined on both, and
/// the suppression in the band, `10 log10 delta` dB, under the title.
pub fn job_spectrum_png(
    path: &Path,
    experiment: &proto::Experiment,
    band: &proto::Band,
    best: &proto::EvaluationResponse,
    homogeneous: Option<&proto::EvaluationResponse>,
    delta: f64,
) -> std::result::Result<(), String> {
    let grid = |a: &proto::EvaluationResponse| {
        a.spectrum
            .as_ref()
            .map(grid_of)
            .ok_or("the answer carries no spectrum")
    };
    let best_grid = grid(best)?;
    let homogeneous_grid = homogeneous.map(grid).transpose()?;
    let info = plot_info(experiment, best.equilibrium_overlap)?;
    let best_caption = format!("best crystal, δ = L / L(X0) = {delta:.4}");
    let mut panels = vec![plot::Panel {
        grid: &best_grid,
        caption: &best_caption,
    }];
    if let Some(g) = &homogeneous_grid {
        panels.push(plot::Panel {
            grid: g,
            caption: "homogeneous column (all densities 1)",
        });
    }
    let note = vec![match suppression_db(delta) {
        Some(db) => format!(
            "suppression in the {}: 10 log₁₀(L_best / L_homogeneous) = {db:.1} dB",
            plot::band_label(&band_of(band))
        ),
        None => format!(
            "{}: no finite suppression",
            plot::band_label(&band_of(band))
        ),
    }];
    plot::spectra_png(path, &panels, &info, &[band_of(band)], &note)
        .map(|_| ())
        .map_err(|e| e.to_string())
}

/// A wire band as the plot's.
fn band_of(b: &proto::Band) -> physics::spectrum::Band {
    physics::spectrum::Band {
        omega: (b.omega[0], b.omega[1]),
        mu_over_pi: (b.mu_over_pi[0], b.mu_over_pi[1]),
    }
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
