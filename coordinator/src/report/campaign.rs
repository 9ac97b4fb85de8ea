//! The campaign report (`coordinator report`, `GET /v1/campaigns/{id}/report`): `README.md`
//! with PNG figures, from the database alone (jobs, evaluations, the simulation cache, the
//! stored fixed evaluations); nothing is simulated (a spectrum's dispersion branch comes
//! from the stored answer's `equilibrium_overlap`). The store is read first; the drawing
//! (the `plot` crate's charts) runs on a blocking thread.
//!
//! - Table 1 side by side: run, id, paper delta, our delta, nfev, wall time, worker time,
//!   final densities.
//! - Figs. 4/5: per job `job-ID.png`: (A) the density profile along the column with the
//!   crystal shaded, (B) the objective over evaluations; per group of jobs sharing one
//!   experiment `theta-GROUP.png` and a Markdown matrix
//!   `Theta_ik = L(X_f^i, Gamma_k) / L(X0, Gamma_k)` read from the stored band energies of the
//!   five stripes (no new simulation).
//! - Fig. 2: per swept parameter `fig2-PARAM.png`: log10 group velocity against log10 of the
//!   parameter (for Poisson's ratio, of `1 / (1 - nu^2)`) with the fitted exponent and the
//!   theory line `v ~ sigma^(1/6) rho^(-1/2) (E / (2 (1 - nu^2)))^(1/3)`.
//! - Figs. 3 and 6: `spectrum-ID.png` of every fixed evaluation outside Fig. 2, with the
//!   homogeneous branch; for Fig. 6 the suppression depth per frequency against the group's
//!   first entry (`depth-GROUP.png`) and the bands at least one decade deep.
//! - Filters ([`front`]): per group of filter jobs `front-GROUP.png`, stop `Theta` against
//!   pass `Theta` of every design (a `pass_at_least` sweep's floors), and a table of each
//!   design's terms, floors and shortfalls, beside the group's unconstrained band job.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::campaign::{Campaign, Figure, FixedEntry};
use crate::error::{Error, Result};
use crate::spec::{stripes, JobSpec};
use crate::store::{JobRecord, Simulation, Store, MAX_PAGE};

mod front;

/// What was written.
#[derive(Debug, Clone)]
pub struct Written {
    /// `README.md`.
    pub markdown: PathBuf,
    /// Every PNG.
    pub figures: Vec<PathBuf>,
    /// Figures that could not be drawn: `(file, why)`.
    pub failed: Vec<(String, String)>,
}

fn register_font() -> Result<()> {
    if plot::register_font() {
        Ok(())
    } else {
        Err(Error::Internal(
            "the embedded DejaVu Sans font did not load".into(),
        ))
    }
}

/// One job as the report needs it.
struct JobData {
    entry: String,
    group: String,
    run: Option<u32>,
    paper_delta: Option<f64>,
    spec: JobSpec,
    view: Option<proto::Job>,
    trace: Vec<plot::charts::TracePoint>,
    worker_s: f64,
    wall_s: Option<f64>,
    /// `L(X_f, Gamma_k) / L(X0, Gamma_k)`, k = 1..5, when stored.
    theta: Option<[f64; 5]>,
    /// `d(X_f)`: the result's point once finished, else the best point so far.
    final_densities: Option<Vec<f64>>,
    /// The stored simulations of the homogeneous column and of `d(X_f)`: the front reads
    /// an unconstrained design's `Theta` in a filter's bands from them.
    sims: Option<(Simulation, Simulation)>,
}

async fn job_data(
    store: &Store,
    c: &crate::campaign::JobEntry,
    rec: Option<JobRecord>,
) -> Result<JobData> {
    let mut d = JobData {
        entry: c.id.clone(),
        group: c.group.clone(),
        run: c.run,
        paper_delta: c.paper_delta,
        spec: c.spec.clone(),
        view: None,
        trace: Vec::new(),
        worker_s: 0.0,
        wall_s: None,
        theta: None,
        final_densities: None,
        sims: None,
    };
    let Some(rec) = rec else {
        return Ok(d);
    };
    let view = crate::jobs::view::stored_view(store, &rec).await?;
    let mut after = None;
    loop {
        let page = store.evaluations(&rec.id, after, MAX_PAGE).await?;
        let Some(last) = page.last() else { break };
        after = Some(last.seq);
        for r in &page {
            d.worker_s += r.elapsed_s;
        }
    }
    d.trace = super::trace(store, &rec.id).await?;
    if let (Some(a), Some(b)) = (
        proto::timestamp::epoch_seconds(&rec.created_at),
        proto::timestamp::epoch_seconds(&rec.updated_at),
    ) {
        d.wall_s = Some(b - a);
    }
    d.final_densities = match (&view.result, &view.best) {
        (Some(r), _) => Some(c.spec.map.densities(&r.x)),
        (None, Some(b)) => Some(b.densities.clone()),
        (None, None) => None,
    };
    if let Some(fin) = &d.final_densities {
        let ones = vec![1.0; c.spec.dimension];
        let base = store.simulation(&c.spec.fingerprint, &ones).await?;
        let opt = store.simulation(&c.spec.fingerprint, fin).await?;
        if let (Some(base), Some(opt)) = (base, opt) {
            let s = stripes();
            let mut t = [f64::NAN; 5];
            for k in 0..5 {
                if let (Some(a), Some(b)) = (opt.energy(&s[k]), base.energy(&s[k])) {
                    t[k] = a / b;
                }
            }
            d.theta = Some(t);
            d.sims = Some((base, opt));
        }
    }
    d.view = Some(view);
    Ok(d)
}

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "–".into(), |x| format!("{x:.digits$}"))
}

fn band_name(b: &proto::Band) -> String {
    for (i, s) in stripes().iter().enumerate() {
        if crate::objective::same_band(b, s) {
            return format!("Γ{}", i + 1);
        }
    }
    format!(
        "Ω∈[{}, {}), μ/π∈[{}, {})",
        b.omega[0], b.omega[1], b.mu_over_pi[0], b.mu_over_pi[1]
    )
}

/// A job's band, or a filter's bands (`stop Γ4 · pass Γ1, Γ2 ≥ 0.5`): Table 1's band
/// column, so a filter's row does not read as a one-band search.
fn objective_name(spec: &JobSpec) -> String {
    let o = &spec.objective;
    let Some(tau) = o.floor() else {
        return band_name(o.primary());
    };
    let names = |goal| {
        (0..o.bands().len())
            .filter(|&i| o.goal(i) == goal)
            .map(|i| band_name(&o.bands()[i]))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let pass = names(proto::Goal::Pass);
    if pass.is_empty() {
        format!("stop {}", names(proto::Goal::Stop))
    } else {
        format!("stop {} · pass {pass} ≥ {tau}", names(proto::Goal::Stop))
    }
}

/// Writes the report of `campaign` into `out` (created if needed): each job is the newest
/// one with the entry's canonical request, as [`crate::campaign::Campaigns::submit`] finds it; fixed
/// evaluations are the ones stored for the campaign of that name. `origin` is a line of
/// Markdown under the title saying where the data comes from.
pub async fn write(
    store: &Store,
    campaign: &Campaign,
    out: &Path,
    origin: &str,
) -> Result<Written> {
    let mut found = Vec::with_capacity(campaign.jobs.len());
    for j in &campaign.jobs {
        found.push(store.job_by_spec(&j.spec.canonical_json()?).await?);
    }
    write_jobs(store, campaign, found, out, origin).await
}

/// [`write`] with the job of every entry given (`None`: not run).
pub async fn write_jobs(
    store: &Store,
    campaign: &Campaign,
    found: Vec<Option<JobRecord>>,
    out: &Path,
    origin: &str,
) -> Result<Written> {
    let mut jobs = Vec::with_capacity(campaign.jobs.len());
    for (j, rec) in campaign.jobs.iter().zip(found) {
        jobs.push(job_data(store, j, rec).await?);
    }
    let fixed = crate::campaign::fixed_responses(store, campaign).await?;
    let campaign = campaign.clone();
    let out = out.to_owned();
    let origin = origin.to_owned();
    tokio::task::spawn_blocking(move || render(&campaign, &jobs, fixed, &out, &origin))
        .await
        .map_err(|e| Error::Internal(format!("report thread: {e}")))?
}

/// Draws the report (blocking: plotting, files, and a prepared column for S spectra).
fn render(
    campaign: &Campaign,
    jobs: &[JobData],
    fixed: Vec<Option<proto::EvaluationResponse>>,
    out: &Path,
    origin: &str,
) -> Result<Written> {
    std::fs::create_dir_all(out)?;
    register_font()?;
    let mut md = String::new();
    let mut w = Written {
        markdown: out.join("README.md"),
        figures: Vec::new(),
        failed: Vec::new(),
    };
    let _ = writeln!(md, "# Campaign `{}`\n", campaign.name);
    if !campaign.description.is_empty() {
        let _ = writeln!(md, "{}\n", campaign.description.trim());
    }
    if !origin.is_empty() {
        let _ = writeln!(md, "{origin}\n");
    }

    if !jobs.is_empty() {
        table1(&mut md, jobs);
        fig45(&mut md, jobs, out, &mut w);
        front::fronts(&mut md, jobs, out, &mut w);
    }
    if !campaign.fixed.is_empty() {
        fixed_sections(&mut md, campaign, fixed, out, &mut w);
    }
    if !w.failed.is_empty() {
        let _ = writeln!(md, "\n## Figures not drawn\n");
        for (f, e) in &w.failed {
            let _ = writeln!(md, "- `{f}`: {e}");
        }
    }
    std::fs::write(&w.markdown, md)?;
    Ok(w)
}

fn table1(md: &mut String, jobs: &[JobData]) {
    let _ = writeln!(md, "## Searches (Table 1 side by side)\n");
    let _ = writeln!(
        md,
        "δ is the final normalised band energy `L(X_f, Γ) / L(X0, Γ)` (the result's point, as \
         SciPy returns it; a search stopped by `maxfev` may have seen a lower value, the best \
         δ seen). Final densities, profiles and Θ are those of `X_f`. The paper's K, \
         materials and windows are unknown: its δ is a pattern to compare with, not a number \
         to hit. A filter job's band column names its stop and pass bands, and its δ \
         columns are its `F` (section \"Filter fronts\").\n"
    );
    let _ = writeln!(
        md,
        "| run | id | wave | N | Nb | Nc | Nd | band | paper δ | our δ | best δ seen | status \
         | nfev | wall s | worker s | final densities |"
    );
    let _ = writeln!(
        md,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for j in jobs {
        let e = &j.spec.request.experiment;
        let wave = match e.wave {
            proto::Wave::P => "P",
            proto::Wave::S => "S",
        };
        let (status, delta, best, nfev) = match &j.view {
            None => ("not run".to_string(), None, None, "–".into()),
            Some(v) => (
                v.status.to_string(),
                v.result.as_ref().map(|r| r.fun),
                v.best.as_ref().map(|b| b.fun),
                v.nfev.to_string(),
            ),
        };
        let dens = j.final_densities.as_ref().map_or_else(
            || "–".into(),
            |ds| {
                ds.iter()
                    .map(|d| format!("{d:.2}"))
                    .collect::<Vec<_>>()
                    .join(" ")
            },
        );
        let _ = writeln!(
            md,
            "| {} | {} | {wave} | {} | {} | {} | {} | {} | {} | {} | {} | {status} | {nfev} | {} | {} | {dens} |",
            j.run.map_or_else(|| "–".into(), |r| r.to_string()),
            j.entry,
            e.column.n,
            e.column.buffer,
            e.column.crystal,
            e.column.detector,
            objective_name(&j.spec),
            fmt_opt(j.paper_delta, 3),
            fmt_opt(delta, 3),
            fmt_opt(best, 3),
            fmt_opt(j.wall_s, 1),
            fmt_opt(Some(j.worker_s), 1),
        );
    }
    let _ = writeln!(md);
}

fn fig45(md: &mut String, jobs: &[JobData], out: &Path, w: &mut Written) {
    let _ = writeln!(md, "## Density profiles and objectives (Figs. 4/5 A, B)\n");
    for j in jobs {
        if j.view.is_none() {
            continue;
        }
        let file = format!("job-{}.png", sanitize(&j.entry));
        let path = out.join(&file);
        let c = j.spec.request.experiment.column;
        let crystal = (1 + c.buffer)..(1 + c.buffer + c.crystal);
        match plot::charts::job_figure(
            &path,
            &j.entry,
            c.n,
            crystal,
            j.spec.request.experiment.density_range,
            j.final_densities.as_deref(),
            &j.trace,
            if j.spec.objective.is_filter() {
                plot::charts::TraceScale::Filter
            } else {
                plot::charts::TraceScale::Ratio
            },
        ) {
            Ok(_) => {
                let _ = writeln!(md, "### {}\n\n![{}]({file})\n", j.entry, j.entry);
                w.figures.push(path);
            }
            Err(e) => w.failed.push((file, e.to_string())),
        }
    }
    // Theta per group.
    let mut groups: Vec<&str> = Vec::new();
    for j in jobs {
        if !groups.contains(&j.group.as_str()) {
            groups.push(&j.group);
        }
    }
    let _ = writeln!(md, "## Θ matrices (Figs. 4/5 C)\n");
    let _ = writeln!(
        md,
        "Row i: the crystal optimised for the row's band; column k: `L(X_f^i, Γk) / L(X0, Γk)`, \
         from the stored band energies of the five stripes.\n"
    );
    for g in groups {
        let members: Vec<&JobData> = jobs.iter().filter(|j| j.group == g).collect();
        let rows: Vec<(String, [f64; 5])> = members
            .iter()
            .filter_map(|j| {
                j.theta.map(|t| {
                    (
                        format!("{} ({})", j.entry, band_name(j.spec.objective.primary())),
                        t,
                    )
                })
            })
            .collect();
        if rows.is_empty() {
            continue;
        }
        let _ = writeln!(md, "### {g}\n");
        let _ = writeln!(md, "| optimised for | Γ1 | Γ2 | Γ3 | Γ4 | Γ5 |");
        let _ = writeln!(md, "|---|---|---|---|---|---|");
        for (name, t) in &rows {
            let cells: Vec<String> = t
                .iter()
                .map(|v| {
                    if v.is_finite() {
                        format!("{v:.3}")
                    } else {
                        "–".into()
                    }
                })
                .collect();
            let _ = writeln!(md, "| {name} | {} |", cells.join(" | "));
        }
        let file = format!("theta-{}.png", sanitize(g));
        let path = out.join(&file);
        match plot::charts::theta_figure(&path, g, &rows) {
            Ok(()) => {
                let _ = writeln!(md, "\n![Θ {g}]({file})\n");
                w.figures.push(path);
            }
            Err(e) => w.failed.push((file, e.to_string())),
        }
    }
}

/// `s` with every character but ASCII letters, digits, `-`, `_` and `.` replaced by `_`
/// (file names of figures and archives).
pub fn sanitize(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' || c == '.' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// Energy per frequency column of a spectrum, summed over every wavenumber.
fn column_energy(s: &proto::SpectrumGrid) -> Vec<f64> {
    let no = s.omega.len();
    (0..no)
        .map(|q| (0..s.mu.len()).map(|p| s.energy[p * no + q]).sum())
        .collect()
}

fn fixed_sections(
    md: &mut String,
    campaign: &Campaign,
    fixed: Vec<Option<proto::EvaluationResponse>>,
    out: &Path,
    w: &mut Written,
) {
    let loaded: Vec<(&FixedEntry, Option<proto::EvaluationResponse>)> =
        campaign.fixed.iter().zip(fixed).collect();
    let _ = writeln!(md, "## Fixed evaluations\n");
    let _ = writeln!(
        md,
        "| id | group | parameter | value | group velocity | L(Γ1..Γ5) |\n|---|---|---|---|---|---|"
    );
    for (f, r) in &loaded {
        let (v, l) = match r {
            None => ("not run".to_string(), "–".to_string()),
            Some(r) => (
                r.group_velocity
                    .map_or_else(|| "–".into(), |v| format!("{v:.4}")),
                r.band_energy
                    .iter()
                    .map(|e| format!("{e:.3e}"))
                    .collect::<Vec<_>>()
                    .join(" "),
            ),
        };
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {v} | {l} |",
            f.id,
            f.group,
            f.parameter.as_deref().unwrap_or("–"),
            fmt_opt(f.value, 4)
        );
    }
    let _ = writeln!(md);

    if campaign.figure == Figure::Fig2 {
        fig2(md, &loaded, out, w);
        return;
    }
    let _ = writeln!(md, "## Spectra\n");
    // The searches' bands, outlined on every spectrum (each once).
    let mut search_bands: Vec<proto::Band> = Vec::new();
    for j in &campaign.jobs {
        let b = *j.spec.objective.primary();
        if !search_bands
            .iter()
            .any(|s| crate::objective::same_band(s, &b))
        {
            search_bands.push(b);
        }
    }
    for (f, r) in &loaded {
        let Some((answer, spec)) = r.as_ref().and_then(|r| r.spectrum.as_ref().map(|s| (r, s)))
        else {
            continue;
        };
        let file = format!("spectrum-{}.png", sanitize(&f.id));
        let path = out.join(&file);
        match super::spectrum_png(&path, &f.experiment, answer, &search_bands) {
            Ok(()) => {
                let (lo, hi) = plot::decades(&super::grid_of(spec));
                let _ = writeln!(
                    md,
                    "### {}\n\n{}colour scale: {} decades.\n\n![{}]({file})\n",
                    f.id,
                    f.note
                        .as_deref()
                        .map(|n| format!("{n}. "))
                        .unwrap_or_default(),
                    hi - lo,
                    f.id
                );
                w.figures.push(path);
            }
            Err(e) => w.failed.push((file, e)),
        }
    }
    if campaign.figure == Figure::Fig6 {
        let bands: Vec<(String, proto::Band)> = campaign
            .jobs
            .iter()
            .flat_map(|j| j.spec.bands.first().map(|b| (j.id.clone(), *b)))
            .collect();
        band_deltas(md, &loaded, &bands);
        fig6(md, &loaded, out, w);
    }
}

/// `S` summed over the cells of `grid` inside `band` (SPEC section 5's rule: a coordinate
/// is inside `[a, b)` when `>= a - 1e-9` and `< b - 1e-9`), or `None` on an empty grid.
fn band_sum(grid: &proto::SpectrumGrid, band: &proto::Band) -> Option<f64> {
    let inside = |x: f64, [a, b]: [f64; 2]| x >= a - 1e-9 && x < b - 1e-9;
    let mut sum = 0.0;
    let mut cells = 0;
    for (p, &mu) in grid.mu.iter().enumerate() {
        if !inside(mu, band.mu_over_pi) {
            continue;
        }
        for (q, &om) in grid.omega.iter().enumerate() {
            if inside(om, band.omega) {
                sum += grid.at(p, q)?;
                cells += 1;
            }
        }
    }
    (cells > 0).then_some(sum)
}

/// For a Fig. 6 campaign with searches: every fixed entry's delta on each search's band,
/// `L(entry, band) / L(reference, band)` from the stored spectra (the forward spectrum,
/// the cells the band integral takes), the reference each group's first entry. So the
/// designed crystal's delta (the searches' table) can be read beside the hand-made ones.
fn band_deltas(
    md: &mut String,
    loaded: &[(&FixedEntry, Option<proto::EvaluationResponse>)],
    bands: &[(String, proto::Band)],
) {
    if bands.is_empty() {
        return;
    }
    let _ = writeln!(
        md,
        "## Fixed entries on the searches' bands
"
    );
    let _ = writeln!(
        md,
        "`delta = L(entry, band) / L(reference, band)` from the stored forward spectra, the \
         reference each group's first entry (compare with the searches' deltas above).\n"
    );
    let mut header = String::from("| group | entry |");
    let mut rule = String::from("|---|---|");
    for (id, b) in bands {
        let _ = write!(
            header,
            " `{id}`: Ω [{}, {}), μ/π [{}, {}) |",
            b.omega[0], b.omega[1], b.mu_over_pi[0], b.mu_over_pi[1]
        );
        rule.push_str("---|");
    }
    let _ = writeln!(md, "{header}\n{rule}");
    let mut reference: Option<(&str, &proto::SpectrumGrid)> = None;
    for (f, r) in loaded {
        let Some(grid) = r.as_ref().and_then(|r| r.spectrum.as_ref()) else {
            continue;
        };
        if reference.is_none_or(|(g, _)| g != f.group) {
            reference = Some((&f.group, grid));
        }
        let Some((_, rg)) = reference else { continue };
        let mut row = format!("| {} | `{}` |", f.group, f.id);
        for (_, b) in bands {
            match (band_sum(grid, b), band_sum(rg, b)) {
                (Some(e), Some(r)) if r > 0.0 => {
                    let _ = write!(row, " {:.3e} |", e / r);
                }
                _ => row.push_str(" n/a |"),
            }
        }
        let _ = writeln!(md, "{row}");
    }
    let _ = writeln!(md);
}

fn fig6(
    md: &mut String,
    loaded: &[(&FixedEntry, Option<proto::EvaluationResponse>)],
    out: &Path,
    w: &mut Written,
) {
    let _ = writeln!(md, "## Suppression depth (Fig. 6)\n");
    let _ = writeln!(
        md,
        "Depth at frequency Ω: `log10(E_ref(Ω) / E(Ω))`, `E(Ω)` the spectrum summed over \
         every wavenumber at that frequency, the reference the group's first entry. Bands \
         (Ω < 2.5) listed where the depth is at least one decade.\n"
    );
    let mut groups: Vec<&str> = Vec::new();
    for (f, _) in loaded {
        if !groups.contains(&f.group.as_str()) {
            groups.push(&f.group);
        }
    }
    for g in groups {
        let members: Vec<_> = loaded
            .iter()
            .filter(|(f, _)| f.group == g)
            .filter_map(|(f, r)| {
                r.as_ref()
                    .and_then(|r| r.spectrum.as_ref())
                    .map(|s| (*f, s))
            })
            .collect();
        if members.len() < 2 {
            continue;
        }
        let (rf, rs) = members[0];
        let er = column_energy(rs);
        let mut curves = Vec::new();
        let _ = writeln!(md, "### {g} (reference `{}`)\n", rf.id);
        for (f, s) in &members[1..] {
            if s.omega.len() != rs.omega.len() {
                continue;
            }
            let e = column_energy(s);
            let depth: Vec<(f64, f64)> = s
                .omega
                .iter()
                .zip(er.iter().zip(&e))
                .filter(|(&om, _)| om < 2.5)
                .map(|(&om, (&a, &b))| {
                    (
                        om,
                        if a > 0.0 && b > 0.0 {
                            (a / b).log10()
                        } else {
                            0.0
                        },
                    )
                })
                .collect();
            let max = depth.iter().map(|d| d.1).fold(f64::NEG_INFINITY, f64::max);
            let _ = writeln!(md, "- `{}`: deepest {max:.1} decades", f.id);
            let mut p = 0;
            while p < depth.len() {
                if depth[p].1 >= 1.0 {
                    let start = p;
                    while p < depth.len() && depth[p].1 >= 1.0 {
                        p += 1;
                    }
                    let (a, b) = (depth[start].0, depth[p - 1].0);
                    let m = depth[start..p].iter().map(|d| d.1).fold(0.0, f64::max);
                    let _ = writeln!(md, "  - Ω ∈ [{a:.3}, {b:.3}]: {m:.1} decades");
                } else {
                    p += 1;
                }
            }
            curves.push((f.id.clone(), depth));
        }
        let file = format!("depth-{}.png", sanitize(g));
        let path = out.join(&file);
        match plot::charts::lines_figure(
            &path,
            &format!("Suppression depth vs {}", rf.id),
            "frequency Ω = ω / ω_ref",
            "suppression depth (decades)",
            &curves,
            &[],
        ) {
            Ok(()) => {
                let _ = writeln!(md, "\n![depth {g}]({file})\n");
                w.figures.push(path);
            }
            Err(e) => w.failed.push((file, e.to_string())),
        }
    }
}

/// Least-squares slope and intercept.
fn fit(points: &[(f64, f64)]) -> Option<(f64, f64)> {
    let n = points.len() as f64;
    if points.len() < 2 {
        return None;
    }
    let mx = points.iter().map(|p| p.0).sum::<f64>() / n;
    let my = points.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = points.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = points.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    (sxx > 0.0).then(|| (sxy / sxx, my - sxy / sxx * mx))
}

fn fig2(
    md: &mut String,
    loaded: &[(&FixedEntry, Option<proto::EvaluationResponse>)],
    out: &Path,
    w: &mut Written,
) {
    let _ = writeln!(md, "## Wave speed scaling (Fig. 2)\n");
    let _ = writeln!(
        md,
        "Theory (zero friction): `v ~ sigma^(1/6) rho^(-1/2) (E / (2 (1 - nu^2)))^(1/3)`; \
         for Poisson's ratio the abscissa is `1 / (1 - nu^2)`.\n"
    );
    let _ = writeln!(
        md,
        "| parameter | points | fitted exponent | theory |\n|---|---|---|---|"
    );
    let mut params: Vec<&str> = Vec::new();
    for (f, _) in loaded {
        if let Some(p) = f.parameter.as_deref() {
            if !params.contains(&p) {
                params.push(p);
            }
        }
    }
    let mut pictures = Vec::new();
    for p in params {
        let theory = match p {
            "density" => -0.5,
            "young" => 1.0 / 3.0,
            "poisson" => 1.0 / 3.0,
            "stress" => 1.0 / 6.0,
            _ => f64::NAN,
        };
        let pts: Vec<(f64, f64)> = loaded
            .iter()
            .filter(|(f, _)| f.parameter.as_deref() == Some(p))
            .filter_map(|(f, r)| {
                let v = r.as_ref()?.group_velocity?;
                let x = f.value?;
                let x = if p == "poisson" {
                    1.0 / (1.0 - x * x)
                } else {
                    x
                };
                (x > 0.0 && v > 0.0).then(|| (x.log10(), v.log10()))
            })
            .collect();
        let fitted = fit(&pts);
        let _ = writeln!(
            md,
            "| {p} | {} | {} | {theory:.4} |",
            pts.len(),
            fitted.map_or_else(|| "–".into(), |(s, _)| format!("{s:.4}"))
        );
        if pts.is_empty() {
            continue;
        }
        let mx = pts.iter().map(|q| q.0).sum::<f64>() / pts.len() as f64;
        let my = pts.iter().map(|q| q.1).sum::<f64>() / pts.len() as f64;
        let (x0, x1) = pts.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, q| {
            (a.0.min(q.0), a.1.max(q.0))
        });
        let theory_line = vec![(x0, my + theory * (x0 - mx)), (x1, my + theory * (x1 - mx))];
        let mut lines = vec![(format!("theory, slope {theory:.3}"), theory_line)];
        if let Some((s, b)) = fitted {
            lines.push((
                format!("fit, slope {s:.3}"),
                vec![(x0, b + s * x0), (x1, b + s * x1)],
            ));
        }
        let xlabel = match p {
            "poisson" => "log10 1/(1 − ν²)  (ν dimensionless)".to_string(),
            "density" => "log10 density ρ  (kg/m³)".to_string(),
            "young" => "log10 Young's modulus E  (Pa)".to_string(),
            "stress" => "log10 confining stress σ  (Pa)".to_string(),
            _ => format!("log10 {p}"),
        };
        let file = format!("fig2-{}.png", sanitize(p));
        let path = out.join(&file);
        match plot::charts::lines_figure(
            &path,
            &format!("Group velocity vs {p}"),
            &xlabel,
            "log10 v (m/s)",
            &lines,
            &pts,
        ) {
            Ok(()) => {
                pictures.push(file);
                w.figures.push(path);
            }
            Err(e) => w.failed.push((file, e.to_string())),
        }
    }
    let _ = writeln!(md);
    for f in pictures {
        let _ = writeln!(md, "![{f}]({f})\n");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fit_of_a_line() {
        let (s, _) = fit(&[(0.0, 1.0), (1.0, 1.5), (2.0, 2.0)]).expect("fit");
        assert!((s - 0.5).abs() < 1e-12);
    }

    #[test]
    fn band_sum_takes_the_cells_the_band_integral_takes() {
        // mu/pi = 0, 0.5, 1 and Omega = 0, 0.5, 1.0, 1.5: S = 10 p + q.
        let grid = proto::SpectrumGrid {
            mu: vec![0.0, 0.5, 1.0],
            omega: vec![0.0, 0.5, 1.0, 1.5],
            energy: (0..3)
                .flat_map(|p| (0..4).map(move |q| (10 * p + q) as f64))
                .collect(),
        };
        // mu/pi [0.5, 1): row 1 only; Omega [0.5, 1.5): columns 1 and 2 (1.5 excluded).
        let band = proto::Band {
            omega: [0.5, 1.5],
            mu_over_pi: [0.5, 1.0],
        };
        assert_eq!(band_sum(&grid, &band), Some(11.0 + 12.0));
        let empty = proto::Band {
            omega: [0.6, 0.9],
            mu_over_pi: [0.5, 1.0],
        };
        assert_eq!(band_sum(&grid, &empty), None);
    }
}
