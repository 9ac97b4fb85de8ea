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
//!
//!   A filter job (SPEC section 6) trades stop bands against pass bands, so one band's
//!   suppression says little: its README gives every objective band's `Theta` (and in dB),
//!   its goal, the floor and whether it holds, the shortfall under it, and `F` instead of δ;
//!   `spectrum.png` outlines every stop band (solid) and pass band (dashed); `theta.png`
//!   ([`filter_job_files`]) draws the Θ bars; the trace in `job-NAME.png` is on a linear
//!   axis (F is in decades and negative once the stop bands are suppressed); the CSV ends
//!   with the rows' band energies ([`csv::Columns`]).
//! - [`campaign`]: the campaign report (`coordinator report`): Markdown and PNG figures.
//! - [`archive`]: the report archives of the REST API, one tar each, made by [`Reports`].
//!
//! The drawing itself is the `plot` crate's, shared with the worker (one font).

use std::path::{Path, PathBuf};
use std::time::Duration;

use crate::error::{Error, Result};
use crate::objective::Objective;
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
    /// `theta.png`, a filter job's Θ bars at its best point, when it has one.
    pub theta: Option<PathBuf>,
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

/// A filter job's report files: [`job_files`] and `theta.png`, the Θ bars of its best point
/// (written once it has one).
pub fn filter_job_files(job_name: &str) -> [String; 6] {
    let [a, b, c, d, e] = job_files(job_name);
    [a, b, c, d, e, THETA_PNG.to_owned()]
}

/// The file of a filter job's Θ bars.
const THETA_PNG: &str = "theta.png";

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
pub async fn evaluations_csv(store: &Store, job_id: &str, spec: &JobSpec) -> Result<String> {
    let columns = csv::Columns::of(spec, false);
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
    std::fs::write(&evaluations, evaluations_csv(store, job_id, &spec).await?)?;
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
            let filter = filter_outlines(&spec.objective, best.terms.as_deref());
            let target = path.clone();
            let delta = best.fun;
            let drawn = tokio::task::spawn_blocking(move || match filter {
                Some((outlines, note)) => draw_job_spectra(
                    &target,
                    &experiment,
                    &answer,
                    homogeneous.as_ref(),
                    &format!("best crystal, F = {delta:.4}"),
                    &outlines,
                    &note,
                ),
                None => job_spectrum_png(
                    &target,
                    &experiment,
                    &band,
                    &answer,
                    homogeneous.as_ref(),
                    delta,
                ),
            })
            .await
            .map_err(|e| Error::Internal(format!("spectrum thread: {e}")))?;
            match drawn {
                Ok(()) => spectrum = Some(path),
                Err(e) => tracing::warn!(error = %e, "spectrum.png not written"),
            }
        }
    }
    let theta = match (&view.best, spec.objective.floor()) {
        (Some(best), Some(floor)) => theta_png(dir, &spec.objective, best, floor).await?,
        _ => None,
    };
    let markdown = dir.join("README.md");
    let md = job_markdown(
        &job,
        &spec,
        &view,
        origin,
        Figures {
            job: figure.is_some(),
            spectrum: spectrum.is_some(),
            theta: theta.is_some(),
        },
    );
    std::fs::write(&markdown, md)?;
    Ok(Report {
        dir: dir.to_owned(),
        markdown,
        result,
        evaluations,
        spectrum,
        figure,
        theta,
    })
}

/// A filter's outlines for `spectrum.png` (stop solid, pass dashed) and the note under the
/// title: each band's Θ in dB at the best point (`terms`), the pass bands' with whether the
/// floor holds. `None` for a band job.
fn filter_outlines(
    objective: &Objective,
    terms: Option<&[proto::Term]>,
) -> Option<(Vec<plot::Outline>, Vec<String>)> {
    let floor = objective.floor()?;
    let (mut stop, mut pass) = (Vec::new(), Vec::new());
    let (mut stop_db, mut pass_db) = (Vec::new(), Vec::new());
    for (i, b) in objective.bands().iter().enumerate() {
        let term = terms.and_then(|t| t.get(i));
        let db = term
            .and_then(|t| t.theta)
            .and_then(suppression_db)
            .map_or_else(|| "–".to_owned(), |d| format!("{d:.1} dB"));
        match objective.goal(i) {
            proto::Goal::Stop => {
                stop.push(band_of(b));
                stop_db.push(db);
            }
            proto::Goal::Pass => {
                pass.push(band_of(b));
                let holds = match term.and_then(|t| t.floor_holds) {
                    Some(true) => "holds",
                    _ => "fails",
                };
                pass_db.push(format!("{db} {holds}"));
            }
        }
    }
    let mut note = vec![format!(
        "stop bands (solid), 10 log₁₀ Θ: {}",
        stop_db.join(", ")
    )];
    if !pass.is_empty() {
        note.push(format!(
            "pass bands (dashed), floor 10 log₁₀ τ = {:.1} dB: {}",
            10.0 * floor.log10(),
            pass_db.join(", ")
        ));
    }
    Some((plot::Outline::filter(&stop, &pass), note))
}

/// The label of objective band `i` in the terms table and under its Θ bar: `stop 1`,
/// `pass 2` (counted within its goal, from 1).
fn term_label(objective: &Objective, i: usize) -> String {
    let goal = objective.goal(i);
    let n = (0..=i).filter(|&k| objective.goal(k) == goal).count();
    match goal {
        proto::Goal::Stop => format!("stop {n}"),
        proto::Goal::Pass => format!("pass {n}"),
    }
}

/// Draws `theta.png` into `dir`: the Θ bars of a filter's best point (`best.terms`).
async fn theta_png(
    dir: &Path,
    objective: &Objective,
    best: &proto::Best,
    floor: f64,
) -> Result<Option<PathBuf>> {
    let terms = best.terms.as_deref().unwrap_or(&[]);
    let bars: Vec<plot::charts::ThetaBar> = (0..objective.bands().len())
        .map(|i| plot::charts::ThetaBar {
            label: term_label(objective, i),
            goal: match objective.goal(i) {
                proto::Goal::Stop => plot::charts::Goal::Stop,
                proto::Goal::Pass => plot::charts::Goal::Pass,
            },
            theta: terms.get(i).and_then(|t| t.theta).unwrap_or(f64::NAN),
        })
        .collect();
    let path = dir.join(THETA_PNG);
    let target = path.clone();
    let title = format!(
        "Θ = L(X, b) / L(X0, b) at the best point, F = {:.4}",
        best.fun
    );
    let drawn = tokio::task::spawn_blocking(move || {
        if !plot::register_font() {
            return Err("the embedded font did not load".to_owned());
        }
        plot::charts::theta_bars(&target, &title, &bars, floor)
            .map(|_| ())
            .map_err(|e| e.to_string())
    })
    .await
    .map_err(|e| Error::Internal(format!("theta thread: {e}")))?;
    Ok(match drawn {
        Ok(()) => Some(path),
        Err(e) => {
            tracing::warn!(error = %e, "theta.png not written");
            None
        }
    })
}

/// Which figures a report could draw, for its README to show or explain.
#[derive(Debug, Clone, Copy)]
struct Figures {
    /// `job-NAME.png`.
    job: bool,
    /// `spectrum.png`.
    spectrum: bool,
    /// `theta.png` (a filter job).
    theta: bool,
}

/// `README.md` of a job's report.
fn job_markdown(
    job: &crate::store::JobRecord,
    spec: &JobSpec,
    view: &proto::Job,
    origin: &str,
    figures: Figures,
) -> String {
    let Figures {
        job: figure,
        spectrum,
        theta,
    } = figures;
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
    let objective = &spec.objective;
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
    if let Some(floor) = objective.floor() {
        for (goal, name) in [(proto::Goal::Stop, "stop"), (proto::Goal::Pass, "pass")] {
            let listed: Vec<String> = objective
                .bands()
                .iter()
                .enumerate()
                .filter(|&(i, _)| objective.goal(i) == goal)
                .map(|(i, b)| format!("{}: {}", term_label(objective, i), band_text(b)))
                .collect();
            let _ = writeln!(
                md,
                "| {name} bands (`Ω = ω / ω_ref`, μ in units of π) | {} |",
                if listed.is_empty() {
                    "none".to_owned()
                } else {
                    listed.join("; ")
                }
            );
        }
        let _ = writeln!(
            md,
            "| pass floor `τ` (`pass_at_least`): a pass band should keep `Θ ≥ τ` | {floor} \
             ({:.2} dB) |",
            10.0 * floor.log10()
        );
        let _ = writeln!(
            md,
            "| objective (minimised) | `F = mean over stop bands of log10 Θ + 100 Σ over pass \
             bands of max(0, log10 τ − log10 Θ)²`, `Θ = L(X, b) / L(X0, b)` |"
        );
    } else {
        let _ = writeln!(
            md,
            "| band (`Ω = ω / ω_ref`, μ in units of π) | {} |",
            band_text(objective.primary())
        );
    }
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
    // A filter's value is F (decades, any sign), not a ratio: no dB of it, per band below.
    let (value, final_value) = if objective.is_filter() {
        ("best F", "final F (the result's point)")
    } else {
        ("best δ = `L / L(X0)`", "final δ (the result's point)")
    };
    if !objective.is_filter() {
        let _ = writeln!(
            md,
            "| `L(X0, band)`, the homogeneous column's band energy | {} |",
            fmt(view.baseline)
        );
    }
    if let Some(b) = &view.best {
        let _ = writeln!(md, "| {value} | {:.6} |", b.fun);
        if !objective.is_filter() {
            let db = suppression_db(b.fun);
            let _ = writeln!(
                md,
                "| suppression in the band, `10 log10 δ` | {} |",
                db.map_or_else(|| "–".to_owned(), |d| format!("{d:.2} dB"))
            );
        }
        let dens: Vec<String> = b.densities.iter().map(|d| format!("{d:.3}")).collect();
        let _ = writeln!(md, "| best densities | {} |", dens.join(" "));
    }
    if let Some(res) = &view.result {
        let _ = writeln!(md, "| {final_value} | {:.6} |", res.fun);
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
    if let Some(floor) = objective.floor() {
        let (terms, at) = match (&view.best, &view.result) {
            (Some(b), _) => (b.terms.as_deref(), "the best point (`best.terms`)"),
            (None, Some(r)) => (r.terms.as_deref(), "the result (`result.terms`)"),
            (None, None) => (None, ""),
        };
        if let Some(terms) = terms {
            let _ = writeln!(md, "### Each band at {at}\n");
            md.push_str(&terms_table(
                objective,
                terms,
                view.baselines.as_deref(),
                floor,
            ));
            let _ = writeln!(md);
        }
    }
    let _ = writeln!(md, "## Figures\n");
    if spectrum && objective.is_filter() {
        let _ = writeln!(
            md,
            "Forward spectrum of the best crystal beside the homogeneous column's, one colour \
             scale, every stop band outlined solid and every pass band dashed:\n\n\
             ![spectrum](spectrum.png)\n"
        );
    } else if spectrum {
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
    if theta {
        let _ = writeln!(
            md,
            "Θ of every objective band at the best point, one bar each (stop bands red, pass \
             bands blue, the floor black across each pass bar, the homogeneous column's Θ = 1 \
             dashed):\n\n![theta]({THETA_PNG})\n"
        );
    }
    let _ = writeln!(
        md,
        "Files: `result.json` (the job as the API shows it), `evaluations.csv` (every \
         evaluation)."
    );
    md
}

/// A band as the README writes it: `Ω ∈ [a, b), μ/π ∈ [c, d)`.
fn band_text(b: &proto::Band) -> String {
    format!(
        "Ω ∈ [{}, {}), μ/π ∈ [{}, {})",
        b.omega[0], b.omega[1], b.mu_over_pi[0], b.mu_over_pi[1]
    )
}

/// The columns of a filter's terms table, as [`terms_table`] writes its header.
pub const TERMS_HEADER: &str = "| band | Ω, μ/π | goal | `L(X0, b)` | Θ = `L / L(X0)` | \
                                10 log10 Θ | floor τ | floor holds | shortfall (decades) |";

/// A filter's terms as a Markdown table, one row per objective band ([`TERMS_HEADER`]): its
/// label, the band, its goal, its baseline, `Theta` (`{:.6e}`), `Theta` in dB (`{:.2}`), and
/// for a pass band the floor, whether it holds (`yes`/`no`) and the shortfall
/// `max(0, log10 tau - log10 Theta)` in decades (`{:.3}`; what the penalty squares); `–`
/// where a value is not known or does not apply.
fn terms_table(
    objective: &Objective,
    terms: &[proto::Term],
    baselines: Option<&[f64]>,
    floor: f64,
) -> String {
    use std::fmt::Write as _;
    let dash = || "–".to_owned();
    let mut out = format!("{TERMS_HEADER}\n|---|---|---|---|---|---|---|---|---|\n");
    for (i, t) in terms.iter().enumerate() {
        let theta = t.theta.filter(|v| v.is_finite());
        let pass = t.goal == proto::Goal::Pass;
        let shortfall = theta
            .filter(|&v| pass && v > 0.0)
            .map(|v| (floor.log10() - v.log10()).max(0.0));
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            term_label(objective, i),
            band_text(&t.band),
            match t.goal {
                proto::Goal::Stop => "stop",
                proto::Goal::Pass => "pass",
            },
            baselines
                .and_then(|b| b.get(i))
                .map_or_else(dash, |v| format!("{v:.6e}")),
            theta.map_or_else(dash, |v| format!("{v:.6e}")),
            theta
                .and_then(suppression_db)
                .map_or_else(dash, |d| format!("{d:.2} dB")),
            if pass { format!("{floor}") } else { dash() },
            match t.floor_holds {
                Some(true) => "yes".to_owned(),
                Some(false) => "no".to_owned(),
                None => dash(),
            },
            shortfall.map_or_else(dash, |v| format!("{v:.3}")),
        );
    }
    out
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
    let scale = if spec.objective.is_filter() {
        plot::charts::TraceScale::Filter
    } else {
        plot::charts::TraceScale::Ratio
    };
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
            scale,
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
    let best_caption = format!("best crystal, δ = L / L(X0) = {delta:.4}");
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
    let outlines = plot::Outline::plain(&[band_of(band)]);
    draw_job_spectra(
        path,
        experiment,
        best,
        homogeneous,
        &best_caption,
        &outlines,
        &note,
    )
}

/// The best crystal's spectrum (`best`, captioned `best_caption`) beside the homogeneous
/// column's (`homogeneous`, when stored) on one colour scale, `outlines` on both, `note`
/// under the title: a band job's `spectrum.png` and a filter's.
fn draw_job_spectra(
    path: &Path,
    experiment: &proto::Experiment,
    best: &proto::EvaluationResponse,
    homogeneous: Option<&proto::EvaluationResponse>,
    best_caption: &str,
    outlines: &[plot::Outline],
    note: &[String],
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
    let mut panels = vec![plot::Panel {
        grid: &best_grid,
        caption: best_caption,
    }];
    if let Some(g) = &homogeneous_grid {
        panels.push(plot::Panel {
            grid: g,
            caption: "homogeneous column (all densities 1)",
        });
    }
    plot::spectra_png_outlined(path, &panels, &info, outlines, note)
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
