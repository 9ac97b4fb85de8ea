//! Campaigns: many searches and fixed evaluations described in one TOML file
//! (`examples/README.md` documents the format), run together over one worker pool and one
//! database, then reported together ([`crate::figures`]).
//!
//! - [`Campaign::parse`]: the file, with the campaign-wide `experiment` and `optimizer`
//!   tables deep-merged under every entry's own, each entry validated (a job by
//!   [`JobSpec::new`], a fixed evaluation by the worker's own rules); errors name the entry
//!   and keep their kind (400, or 413 for a column over the workers' cap).
//! - [`submit`]: what `POST /v1/campaigns` and `coordinator run` do: creates (or finds
//!   again by canonical request, so a rerun resumes) every job, stores the campaign and its
//!   entries, and starts every fixed evaluation not stored yet in the background
//!   ([`crate::fixed`]).
//! - [`run`]: [`submit`], then waits for all of it (`coordinator run`).
//! - [`view`]: the campaign as `GET /v1/campaigns/{id}` shows it.
//!
//! A campaign is identified by its `name`: submitting a name again updates that campaign
//! (its stored source and entries) rather than creating another. A fixed evaluation is one
//! density vector, no search: its worker request and response (band energies, group
//! velocity, the spectrum grid) are a row of `fixed_evaluations`, written in one statement
//! once the worker answered, and never asked for again while the entry's request is the
//! same.

use std::path::Path;

use serde::Deserialize;

use crate::error::{Error, Result};
use crate::spec::{stripes, JobSpec, MAX_NAME_LEN};

mod submit;
mod view;

pub use submit::{Campaigns, RunSummary, Submitted};
pub use view::{fixed_responses, view, views};

/// Most `[[job]]` entries a campaign may have (API.md; more is 413 before anything is
/// validated or stored).
pub const MAX_JOBS: usize = 1000;

/// Most `[[fixed]]` entries (fixed evaluations) a campaign may have (API.md; as
/// [`MAX_JOBS`]).
pub const MAX_FIXED: usize = 10_000;

/// Which paper figure or table an entry belongs to (decides how the report shows it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Figure {
    /// Table 1 and Figs. 4/5 (searches).
    Table1,
    /// Fig. 2: group velocity sweeps.
    Fig2,
    /// Fig. 3: full spectra of homogeneous columns.
    Fig3,
    /// Fig. 6: meander structures.
    Fig6,
    /// Anything else: listed, not plotted specially.
    Other,
}

/// A `[[job]]` entry of the campaign: one search.
#[derive(Debug, Clone)]
pub struct JobEntry {
    /// Campaign-unique id (also the job's name).
    pub id: String,
    /// Jobs of one group share a column; the report draws their Theta matrix.
    pub group: String,
    /// The paper's run number, if any.
    pub run: Option<u32>,
    /// The paper's final delta, if any.
    pub paper_delta: Option<f64>,
    /// Free text shown in the report.
    pub note: Option<String>,
    /// The validated job.
    pub spec: JobSpec,
}

/// A `[[fixed]]` entry of the campaign: one density vector evaluated once, no search.
#[derive(Debug, Clone)]
pub struct FixedEntry {
    /// Campaign-unique id.
    pub id: String,
    /// Group (a sweep, a set of spectra compared together).
    pub group: String,
    /// For Fig. 2 sweeps: the parameter swept (`density`, `young`, `poisson`, `stress`).
    pub parameter: Option<String>,
    /// The value of `parameter` here.
    pub value: Option<f64>,
    /// Free text shown in the report.
    pub note: Option<String>,
    /// The experiment.
    pub experiment: proto::Experiment,
    /// The crystal densities (all 1.0 when the file gives none).
    pub densities: Vec<f64>,
}

/// A parsed campaign.
#[derive(Debug, Clone)]
pub struct Campaign {
    /// Its name.
    pub name: String,
    /// What it reproduces.
    pub description: String,
    /// Which figure its entries belong to.
    pub figure: Figure,
    /// The searches.
    pub jobs: Vec<JobEntry>,
    /// The fixed evaluations.
    pub fixed: Vec<FixedEntry>,
    /// The TOML it was parsed from (stored with the campaign).
    pub source: String,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileDe {
    name: String,
    #[serde(default)]
    description: String,
    #[serde(default = "other")]
    figure: Figure,
    #[serde(default)]
    experiment: Option<toml::Value>,
    #[serde(default)]
    optimizer: Option<toml::Value>,
    #[serde(default)]
    job: Vec<toml::Value>,
    #[serde(default)]
    fixed: Vec<toml::Value>,
}

fn other() -> Figure {
    Figure::Other
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct JobDe {
    id: String,
    #[serde(default)]
    group: Option<String>,
    #[serde(default)]
    run: Option<u32>,
    #[serde(default)]
    paper_delta: Option<f64>,
    #[serde(default)]
    note: Option<String>,
    band: BandDe,
    #[serde(default)]
    experiment: Option<toml::Value>,
    #[serde(default)]
    optimizer: Option<toml::Value>,
}

#[derive(Deserialize)]
#[serde(untagged)]
enum BandDe {
    Stripe(String),
    Rect(proto::Band),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FixedDe {
    id: String,
    #[serde(default)]
    group: Option<String>,
    #[serde(default)]
    parameter: Option<String>,
    #[serde(default)]
    value: Option<f64>,
    #[serde(default)]
    note: Option<String>,
    #[serde(default)]
    experiment: Option<toml::Value>,
    #[serde(default)]
    densities: Option<Vec<f64>>,
}

/// `b` deep-merged over `a` (tables merge key by key, anything else is replaced).
fn merge(a: Option<&toml::Value>, b: Option<&toml::Value>) -> toml::Value {
    match (a, b) {
        (Some(toml::Value::Table(x)), Some(toml::Value::Table(y))) => {
            let mut out = x.clone();
            for (k, v) in y {
                let merged = merge(x.get(k), Some(v));
                out.insert(k.clone(), merged);
            }
            toml::Value::Table(out)
        }
        (_, Some(v)) | (Some(v), None) => v.clone(),
        (None, None) => toml::Value::Table(toml::map::Map::new()),
    }
}

/// `Gamma_1` .. `Gamma_5` (also `G1`..`G5`) as the SPEC's stripes.
pub fn stripe_by_name(name: &str) -> Option<proto::Band> {
    let digit = name
        .strip_prefix("Gamma_")
        .or_else(|| name.strip_prefix("G"))?;
    let i: usize = digit.parse().ok()?;
    (1..=5).contains(&i).then(|| stripes()[i - 1])
}

/// Whether a TOML text is a campaign (has `[[job]]` or `[[fixed]]`) rather than one job.
pub fn is_campaign(text: &str) -> bool {
    match toml::from_str::<toml::Value>(text) {
        Ok(toml::Value::Table(t)) => t.contains_key("job") || t.contains_key("fixed"),
        _ => false,
    }
}

impl Figure {
    /// The file's spelling, e.g. `table1`.
    pub fn as_str(self) -> &'static str {
        match self {
            Figure::Table1 => "table1",
            Figure::Fig2 => "fig2",
            Figure::Fig3 => "fig3",
            Figure::Fig6 => "fig6",
            Figure::Other => "other",
        }
    }
}

impl FixedEntry {
    /// The worker request: the experiment, the densities, the five stripes, with the
    /// spectrum grid (the report draws it).
    pub fn request(&self) -> proto::EvaluationRequest {
        proto::EvaluationRequest {
            experiment: self.experiment.clone(),
            densities: self.densities.clone(),
            bands: stripes().to_vec(),
            spectrum: true,
            gradient: false,
        }
    }

    /// [`FixedEntry::request`] as the JSON stored (and compared byte for byte: the
    /// same entry always gives the same text).
    pub fn request_json(&self) -> Result<String> {
        serde_json::to_string(&self.request())
            .map_err(|e| Error::Internal(format!("fixed {}: request: {e}", self.id)))
    }
}

/// Checks a campaign, job or fixed evaluation id or name: not empty, at most
/// [`MAX_NAME_LEN`] bytes, no control characters.
fn check_name(what: &str, name: &str) -> Result<()> {
    if name.is_empty() || name.len() > MAX_NAME_LEN || name.chars().any(char::is_control) {
        return Err(Error::InvalidRequest(format!(
            "{what}: must be 1 to {MAX_NAME_LEN} bytes without control characters"
        )));
    }
    Ok(())
}

impl Campaign {
    /// Reads and parses a campaign file.
    pub fn read(path: &Path) -> Result<Campaign> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| Error::InvalidRequest(format!("{}: cannot read: {e}", path.display())))?;
        Campaign::parse(&text).map_err(|e| e.prefixed(&path.display().to_string()))
    }

    /// Parses and validates a campaign. Errors name the entry (`job P-G4: ...`,
    /// `fixed[2]: ...`) and the field; an experiment's are `InvalidExperiment`, a column over
    /// the workers' default cap `TooLarge`, as are more than [`MAX_JOBS`] job or
    /// [`MAX_FIXED`] fixed entries (checked first, naming `job` or `fixed`), anything else
    /// `InvalidRequest`.
    pub fn parse(text: &str) -> Result<Campaign> {
        let bad = |m: String| Error::InvalidRequest(m);
        let file: FileDe = toml::from_str(text).map_err(|e| bad(e.to_string()))?;
        for (field, got, cap) in [
            ("job", file.job.len(), MAX_JOBS),
            ("fixed", file.fixed.len(), MAX_FIXED),
        ] {
            if got > cap {
                return Err(Error::TooLarge(format!(
                    "{field}: at most {cap} entries, got {got}"
                )));
            }
        }
        check_name("name", &file.name)?;
        let mut ids = std::collections::HashSet::new();
        let mut jobs = Vec::new();
        for (i, raw) in file.job.iter().enumerate() {
            let j: JobDe = raw
                .clone()
                .try_into()
                .map_err(|e| bad(format!("job[{i}]: {e}")))?;
            check_name(&format!("job[{i}]: id"), &j.id)?;
            if !ids.insert(j.id.clone()) {
                return Err(bad(format!("job[{i}]: duplicate id {:?}", j.id)));
            }
            let band = match &j.band {
                BandDe::Stripe(s) => stripe_by_name(s).ok_or_else(|| {
                    bad(format!("job {}: band {s:?} is not Gamma_1..Gamma_5", j.id))
                })?,
                BandDe::Rect(b) => *b,
            };
            let experiment: proto::Experiment =
                merge(file.experiment.as_ref(), j.experiment.as_ref())
                    .try_into()
                    .map_err(|e| {
                        Error::InvalidExperiment(format!("job {}: experiment: {e}", j.id))
                    })?;
            let optimizer: proto::OptimizerOptions =
                merge(file.optimizer.as_ref(), j.optimizer.as_ref())
                    .try_into()
                    .map_err(|e| bad(format!("job {}: optimizer: {e}", j.id)))?;
            let spec = JobSpec::new(proto::JobRequest {
                name: Some(j.id.clone()),
                experiment,
                band: Some(band),
                objective: None,
                optimizer,
            })
            .map_err(|e| e.prefixed(&format!("job {}", j.id)))?;
            jobs.push(JobEntry {
                group: j.group.unwrap_or_else(|| j.id.clone()),
                id: j.id,
                run: j.run,
                paper_delta: j.paper_delta,
                note: j.note,
                spec,
            });
        }
        let mut fixed = Vec::new();
        for (i, raw) in file.fixed.iter().enumerate() {
            let f: FixedDe = raw
                .clone()
                .try_into()
                .map_err(|e| bad(format!("fixed[{i}]: {e}")))?;
            check_name(&format!("fixed[{i}]: id"), &f.id)?;
            if !ids.insert(f.id.clone()) {
                return Err(bad(format!("fixed[{i}]: duplicate id {:?}", f.id)));
            }
            let experiment: proto::Experiment =
                merge(file.experiment.as_ref(), f.experiment.as_ref())
                    .try_into()
                    .map_err(|e| {
                        Error::InvalidExperiment(format!("fixed {}: experiment: {e}", f.id))
                    })?;
            let domain = crate::spec::validate_experiment(&experiment)
                .map_err(|e| e.prefixed(&format!("fixed {}", f.id)))?;
            let nc = experiment.column.crystal as usize;
            let densities = f.densities.unwrap_or_else(|| vec![1.0; nc]);
            domain
                .validate_densities(&densities)
                .map_err(|e| bad(format!("fixed {}: {e}", f.id)))?;
            fixed.push(FixedEntry {
                group: f.group.unwrap_or_else(|| f.id.clone()),
                id: f.id,
                parameter: f.parameter,
                value: f.value,
                note: f.note,
                experiment,
                densities,
            });
        }
        Ok(Campaign {
            name: file.name,
            description: file.description,
            figure: file.figure,
            jobs,
            fixed,
            source: text.to_owned(),
        })
    }

    /// One job as a campaign of one search named `id` (what `coordinator report` and
    /// `GET /v1/jobs/{id}/report` show for a job), figure Table 1.
    pub fn single(id: String, spec: JobSpec) -> Campaign {
        Campaign {
            name: id.clone(),
            description: String::new(),
            figure: Figure::Table1,
            jobs: vec![JobEntry {
                group: id.clone(),
                id,
                run: None,
                paper_delta: None,
                note: None,
                spec,
            }],
            fixed: Vec::new(),
            source: String::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn merges_and_validates() {
        let c = Campaign::parse(
            r#"
name = "t"
[experiment.column]
k = 2
n = 8
buffer = 1
crystal = 2
detector = 3
[optimizer]
maxfev = 5
[[job]]
id = "a"
band = "Gamma_2"
paper_delta = 0.5
[[job]]
id = "b"
band = { omega = [0.0, 2.0], mu_over_pi = [0.0, 0.2] }
experiment = { wave = "S" }
[[fixed]]
id = "f"
densities = [0.4, 1.0]
"#,
        )
        .expect("parse");
        assert_eq!(c.jobs.len(), 2);
        assert_eq!(c.jobs[0].spec.request.experiment.column.k, 2);
        assert_eq!(c.jobs[1].spec.request.experiment.column.crystal, 2);
        assert_eq!(c.jobs[0].spec.request.optimizer.maxfev, Some(5));
        assert_eq!(c.jobs[0].spec.request.band, Some(stripes()[1]));
        assert_eq!(c.fixed[0].densities, vec![0.4, 1.0]);
        assert!(is_campaign(
            "name = \"x\"\n[[job]]\nid = \"a\"\nband = \"G1\"\n"
        ));
        assert!(!is_campaign("[band]\nomega = [0.0, 2.0]\n"));
    }

    #[test]
    fn rejects_duplicates_and_bad_bands() {
        let dup = "name = \"t\"\n[[job]]\nid = \"a\"\nband = \"G1\"\n[[fixed]]\nid = \"a\"\n";
        assert!(Campaign::parse(dup).is_err());
        let bad = "name = \"t\"\n[[job]]\nid = \"a\"\nband = \"Gamma_6\"\n";
        assert!(Campaign::parse(bad).is_err());
    }
}
