//! The front of a group of filter jobs (SPEC section 6, "Filters"): what the designs give up in their stop
//! bands to keep their pass bands above each floor `tau` (typically one `pass_at_least`
//! sweep), as a figure `front-GROUP.png` and a table, beside the group's unconstrained
//! design when it has one: a `band` job whose band is one of the filter's stop bands,
//! the point the front reaches when nothing is asked of the pass bands.
//!
//! A filter design's `Theta`s are its result's terms (the best point's while it runs), the
//! numbers the search minimised; the unconstrained design's come from the stored
//! simulations of its final point and the homogeneous column (every evaluation stores the
//! five stripes, so a filter over stripes reads them without a new simulation).

use std::fmt::Write as _;
use std::path::Path;

use super::{band_name, sanitize, JobData, Written};
use crate::objective::same_band;

/// A pass band this much under its floor still counts as keeping it in the report's
/// check (the objective's penalty is smooth, so the optimum sits a little under the
/// floor rather than on it).
pub const SHORTFALL_TOLERANCE: f64 = 0.05;

/// One row of the front: a filter design, or the unconstrained design.
struct Row<'a> {
    job: &'a JobData,
    /// The floor (`None`: the unconstrained band job).
    tau: Option<f64>,
    /// The objective at the design: a filter's `F`, a band job's `L^`.
    fun: Option<f64>,
    /// `Theta` of every stop band, then every pass band (`None`: not stored).
    theta: Vec<Option<f64>>,
    /// A filter's `floor_holds` per pass band.
    holds: Vec<Option<bool>>,
}

/// `10^(mean log10 Theta_s)`: the stop bands' `Theta` as the objective's first term reads
/// it; `None` unless every stop `Theta` is known and positive.
fn stop_theta(theta: &[Option<f64>]) -> Option<f64> {
    let logs: Option<Vec<f64>> = theta
        .iter()
        .map(|t| t.filter(|v| *v > 0.0 && v.is_finite()).map(f64::log10))
        .collect();
    let logs = logs?;
    (!logs.is_empty()).then(|| 10f64.powf(logs.iter().sum::<f64>() / logs.len() as f64))
}

/// `max(0, log10 tau - log10 Theta_p)`: decades under the floor (the penalty's argument).
fn shortfall(tau: f64, theta: f64) -> f64 {
    if theta > 0.0 {
        (tau.log10() - theta.log10()).max(0.0)
    } else {
        f64::INFINITY
    }
}

fn cell(v: Option<f64>, digits: usize) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.digits$}"),
        _ => "–".into(),
    }
}

/// Writes a front section per group that has filter jobs (the group's first filter job's
/// stop and pass bands; filter jobs of other bands are left out of it).
pub(super) fn fronts(md: &mut String, jobs: &[JobData], out: &Path, w: &mut Written) {
    let mut groups: Vec<&str> = Vec::new();
    for j in jobs {
        if j.spec.objective.is_filter() && !groups.contains(&j.group.as_str()) {
            groups.push(&j.group);
        }
    }
    if groups.is_empty() {
        return;
    }
    let _ = writeln!(md, "## Filter fronts\n");
    let _ = writeln!(
        md,
        "Each filter design minimised `F = mean_s log10 Θs + 100 Σp max(0, log10 τ − log10 Θp)²` \
         for its floor τ. Θ are the result's terms; the shortfall of a pass band is \
         `max(0, log10 τ − log10 Θp)` decades, and a design keeps its floors when every pass \
         band's `floor_holds` (Θp ≥ τ exactly) or its shortfall is at most \
         {SHORTFALL_TOLERANCE} decades. The unconstrained design (a band job of the group on a \
         stop band) has no floor: its Θ come from its stored simulation.\n"
    );
    for g in groups {
        front(md, g, jobs, out, w);
    }
}

fn front(md: &mut String, group: &str, jobs: &[JobData], out: &Path, w: &mut Written) {
    let members: Vec<&JobData> = jobs.iter().filter(|j| j.group == group).collect();
    let Some(first) = members.iter().find(|j| j.spec.objective.is_filter()) else {
        return;
    };
    let o = &first.spec.objective;
    let bands = o.bands().to_vec();
    let stops = (0..bands.len())
        .filter(|&i| o.goal(i) == proto::Goal::Stop)
        .count();
    let same_bands = |j: &JobData| {
        let b = j.spec.objective.bands();
        j.spec.objective.is_filter()
            && b.len() == bands.len()
            && b.iter().zip(&bands).all(|(x, y)| same_band(x, y))
            && (0..stops).all(|i| j.spec.objective.goal(i) == proto::Goal::Stop)
    };
    let mut rows: Vec<Row> = Vec::new();
    for j in members.iter().filter(|j| same_bands(j)) {
        let outcome = j.view.as_ref().and_then(|v| match (&v.result, &v.best) {
            (Some(r), _) => Some((r.fun, r.terms.clone())),
            (None, Some(b)) => Some((b.fun, b.terms.clone())),
            _ => None,
        });
        let (fun, terms) = match outcome {
            Some((f, t)) => (Some(f), t.unwrap_or_default()),
            None => (None, Vec::new()),
        };
        let theta = (0..bands.len())
            .map(|i| terms.get(i).and_then(|t| t.theta))
            .collect();
        let holds = (stops..bands.len())
            .map(|i| terms.get(i).and_then(|t| t.floor_holds))
            .collect();
        rows.push(Row {
            job: j,
            tau: j.spec.objective.floor(),
            fun,
            theta,
            holds,
        });
    }
    rows.sort_by(|a, b| a.tau.unwrap_or(0.0).total_cmp(&b.tau.unwrap_or(0.0)));
    // The unconstrained design: the first band job of the group on a stop band.
    let reference = members.iter().find(|j| {
        !j.spec.objective.is_filter()
            && bands[..stops]
                .iter()
                .any(|b| same_band(b, j.spec.objective.primary()))
    });
    let reference = reference.map(|j| {
        let theta = bands
            .iter()
            .map(|b| {
                let (base, opt) = j.sims.as_ref()?;
                let (l, l0) = (opt.energy(b)?, base.energy(b)?);
                Some(l / l0)
            })
            .collect();
        Row {
            job: j,
            tau: None,
            fun: j
                .view
                .as_ref()
                .and_then(|v| v.result.as_ref())
                .map(|r| r.fun),
            theta,
            holds: Vec::new(),
        }
    });

    let names: Vec<String> = bands.iter().map(band_name).collect();
    let _ = writeln!(md, "### {group}\n");
    let mut header = String::from("| design | τ | F (band job: δ) |");
    let mut rule = String::from("|---|---|---|");
    for (i, n) in names.iter().enumerate() {
        let goal = if i < stops { "stop" } else { "pass" };
        let _ = write!(header, " Θ {n} ({goal}) |");
        rule.push_str("---|");
    }
    header.push_str(" floor_holds | worst shortfall (decades) | floors kept? |");
    rule.push_str("---|---|---|");
    let _ = writeln!(md, "{header}\n{rule}");
    for r in rows.iter().chain(reference.as_ref()) {
        let mut line = format!(
            "| {} | {} | {} |",
            r.job.entry,
            r.tau.map_or_else(|| "none".into(), |t| format!("{t}")),
            cell(r.fun, 4)
        );
        for t in &r.theta {
            let _ = write!(line, " {} |", cell(*t, 4));
        }
        match r.tau {
            Some(tau) => {
                let holds: Vec<String> = r
                    .holds
                    .iter()
                    .map(|h| h.map_or_else(|| "–".into(), |h| h.to_string()))
                    .collect();
                let worst = r.theta[stops..]
                    .iter()
                    .map(|t| t.map_or(f64::INFINITY, |t| shortfall(tau, t)))
                    .fold(0.0, f64::max);
                let verdict = if r.holds.iter().all(|h| *h == Some(true)) {
                    "yes: every floor holds".to_string()
                } else if worst <= SHORTFALL_TOLERANCE {
                    format!("yes, within {SHORTFALL_TOLERANCE} decades (floor_holds false)")
                } else if worst.is_finite() {
                    format!("no: {worst:.3} decades under")
                } else {
                    "not known".to_string()
                };
                let _ = write!(
                    line,
                    " {} | {} | {verdict} |",
                    holds.join(", "),
                    cell(Some(worst), 4)
                );
            }
            None => {
                let lowest = r.theta[stops..]
                    .iter()
                    .map(|t| t.unwrap_or(f64::NAN))
                    .fold(f64::INFINITY, f64::min);
                let _ = write!(
                    line,
                    " – | – | unconstrained: meets any τ ≤ {} |",
                    cell(Some(lowest), 3)
                );
            }
        }
        let _ = writeln!(md, "{line}");
    }
    let _ = writeln!(md);

    let design = |r: &Row, label: String| plot::front::FrontDesign {
        label,
        stop: stop_theta(&r.theta[..stops]).unwrap_or(f64::NAN),
        pass: r.theta[stops..]
            .iter()
            .map(|t| t.unwrap_or(f64::NAN))
            .collect(),
    };
    let designs: Vec<_> = rows
        .iter()
        .map(|r| design(r, r.tau.map_or_else(String::new, |t| format!("τ={t}"))))
        .collect();
    let floors: Vec<f64> = rows.iter().filter_map(|r| r.tau).collect();
    let reference = reference
        .as_ref()
        .map(|r| design(r, format!("unconstrained ({})", r.job.entry)));
    let stop_names = names[..stops].join(", ");
    let title = format!("{group}: stop {stop_names} vs pass");
    let file = format!("front-{}.png", sanitize(group));
    let path = out.join(&file);
    match plot::front::front_figure(
        &path,
        &title,
        &names[stops..],
        &designs,
        &floors,
        reference.as_ref(),
    ) {
        Ok(()) => {
            let _ = writeln!(md, "![front {group}]({file})\n");
            w.figures.push(path);
        }
        Err(e) => w.failed.push((file, e.to_string())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stop_theta_is_the_geometric_mean_and_the_shortfall_counts_decades() {
        let g = stop_theta(&[Some(0.01), Some(1.0)]).expect("mean");
        assert!((g - 0.1).abs() < 1e-12, "{g}");
        assert_eq!(stop_theta(&[Some(0.1), None]), None);
        assert_eq!(stop_theta(&[Some(0.0)]), None);
        assert_eq!(shortfall(0.5, 0.6), 0.0);
        assert!((shortfall(0.5, 0.05) - 1.0).abs() < 1e-12);
        assert_eq!(shortfall(0.5, 0.0), f64::INFINITY);
    }
}
