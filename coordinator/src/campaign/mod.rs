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
    /// The file's entry id when this job is one value of a `pass_at_least` sweep (its own
    /// id is then `<entry>-tau<value>`); `None` for an entry that expands into one job.
    pub sweep: Option<String>,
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
    #[serde(default)]
    band: Option<toml::Value>,
    #[serde(default)]
    objective: Option<ObjectiveDe>,
    #[serde(default)]
    experiment: Option<toml::Value>,
    #[serde(default)]
    optimizer: Option<toml::Value>,
}

/// A job entry's filter: the API's `objective` with bands spelled as `band` is in a
/// campaign (a stripe's name or a table), and `pass_at_least` a number or a list (a sweep).
/// Bands stay raw TOML until [`band_of`] reads them, so an error names the field
/// (`objective.stop[0]`) rather than serde's "did not match any variant".
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ObjectiveDe {
    stop: Vec<toml::Value>,
    #[serde(default)]
    pass: Vec<toml::Value>,
    #[serde(default)]
    pass_at_least: Option<FloorDe>,
}

#[derive(Deserialize)]
#[serde(untagged)]
enum FloorDe {
    One(f64),
    Sweep(Vec<f64>),
}

/// A campaign's spelling of a band (`field` names it in errors): `Gamma_1`..`Gamma_5`
/// (or `G1`..`G5`), or a table `{ omega = [a, b], mu_over_pi = [c, d] }`. The band's
/// range is checked later, with the job ([`JobSpec::new`]).
fn band_of(field: &str, v: &toml::Value) -> std::result::Result<proto::Band, String> {
    match v {
        toml::Value::String(s) => {
            stripe_by_name(s).ok_or_else(|| format!("{field} {s:?} is not Gamma_1..Gamma_5"))
        }
        toml::Value::Table(_) => v.clone().try_into().map_err(|e| format!("{field}: {e}")),
        other => Err(format!(
            "{field}: a stripe's name (Gamma_1..Gamma_5) or a table {{ omega, mu_over_pi }}, \
             got {}",
            other.type_str()
        )),
    }
}

/// The id of the job that a sweep's value `tau` expands into: `<entry>-tau<tau>`, `tau`
/// in Rust's shortest round-trip spelling (`0.5`, `1`), so ids are readable and two
/// values give two ids exactly when they are different numbers.
pub fn sweep_id(entry: &str, tau: f64) -> String {
    format!("{entry}-tau{tau}")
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
            let named = |m: String| bad(format!("job {}: {m}", j.id));
            // One request per job: a band job, or a filter per value of `pass_at_least`.
            let mut requests: Vec<(String, Option<proto::Band>, Option<proto::Objective>)> =
                Vec::new();
            let mut swept = false;
            match (&j.band, &j.objective) {
                (Some(_), Some(_)) => {
                    return Err(named(
                        "band, objective: give exactly one (a band to suppress, or a filter)"
                            .to_owned(),
                    ))
                }
                (None, None) => {
                    return Err(named(
                        "band: required (or `objective`, a filter of stop and pass bands)"
                            .to_owned(),
                    ))
                }
                (Some(b), None) => {
                    requests.push((j.id.clone(), Some(band_of("band", b).map_err(named)?), None))
                }
                (None, Some(o)) => {
                    let list = |what: &str, raw: &[toml::Value]| {
                        raw.iter()
                            .enumerate()
                            .map(|(k, b)| band_of(&format!("objective.{what}[{k}]"), b))
                            .collect::<std::result::Result<Vec<_>, _>>()
                    };
                    let stop = list("stop", &o.stop).map_err(named)?;
                    let pass = list("pass", &o.pass).map_err(named)?;
                    let floors = match &o.pass_at_least {
                        None => vec![proto::DEFAULT_PASS_AT_LEAST],
                        Some(FloorDe::One(t)) => vec![*t],
                        Some(FloorDe::Sweep(ts)) => {
                            if ts.is_empty() {
                                return Err(named(
                                    "objective.pass_at_least: an empty list sweeps nothing \
                                     (give a number, or at least one value)"
                                        .to_owned(),
                                ));
                            }
                            swept = true;
                            ts.clone()
                        }
                    };
                    for (k, &tau) in floors.iter().enumerate() {
                        // Also false for NaN. Checked here too so that a sweep's error names
                        // the value's place in the list.
                        if !(tau > 0.0 && tau <= 1.0) {
                            let at = if swept {
                                format!("[{k}]")
                            } else {
                                String::new()
                            };
                            return Err(named(format!(
                                "objective.pass_at_least{at}: must be in (0, 1], got {tau}"
                            )));
                        }
                        let id = if swept {
                            sweep_id(&j.id, tau)
                        } else {
                            j.id.clone()
                        };
                        let objective = proto::Objective {
                            stop: stop.clone(),
                            pass: pass.clone(),
                            pass_at_least: tau,
                        };
                        requests.push((id, None, Some(objective)));
                    }
                }
            }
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
            for (id, band, objective) in requests {
                check_name(&format!("job {}: id {id:?}", j.id), &id)?;
                if !ids.insert(id.clone()) {
                    return Err(bad(format!("job[{i}]: duplicate id {id:?}")));
                }
                let spec = JobSpec::new(proto::JobRequest {
                    name: Some(id.clone()),
                    experiment: experiment.clone(),
                    band,
                    objective,
                    optimizer: optimizer.clone(),
                })
                .map_err(|e| e.prefixed(&format!("job {id}")))?;
                jobs.push(JobEntry {
                    group: j.group.clone().unwrap_or_else(|| j.id.clone()),
                    id,
                    run: j.run,
                    paper_delta: j.paper_delta,
                    note: j.note.clone(),
                    sweep: swept.then(|| j.id.clone()),
                    spec,
                });
            }
            if jobs.len() > MAX_JOBS {
                return Err(Error::TooLarge(format!(
                    "job: at most {MAX_JOBS} jobs, got more once job {}'s sweep expands",
                    j.id
                )));
            }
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
                sweep: None,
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

    const FRONT: &str = r#"
name = "t"
[experiment.column]
k = 2
n = 10
buffer = 1
crystal = 4
detector = 3
[[job]]
id = "front"
group = "g"
objective = { stop = ["Gamma_4"], pass = ["G1", { omega = [0.0, 2.0], mu_over_pi = [0.2, 0.4] }], pass_at_least = TAUS }
[[job]]
id = "alone"
group = "g"
band = "Gamma_4"
"#;

    fn front(taus: &str) -> Result<Campaign> {
        Campaign::parse(&FRONT.replace("TAUS", taus))
    }

    #[test]
    fn a_pass_at_least_list_sweeps_one_job_per_value() {
        let c = front("[0.1, 0.5, 1]").expect("parse");
        let ids: Vec<&str> = c.jobs.iter().map(|j| j.id.as_str()).collect();
        assert_eq!(ids, ["front-tau0.1", "front-tau0.5", "front-tau1", "alone"]);
        for (j, tau) in c.jobs.iter().zip([0.1_f64, 0.5, 1.0]) {
            assert_eq!(j.group, "g");
            assert_eq!(j.sweep.as_deref(), Some("front"));
            assert_eq!(j.spec.request.name.as_deref(), Some(j.id.as_str()));
            assert!(j.spec.request.band.is_none());
            let o = j.spec.request.objective.as_ref().expect("a filter");
            assert_eq!(o.pass_at_least.to_bits(), tau.to_bits());
            assert_eq!(o.stop, vec![stripes()[3]]);
            assert_eq!(o.pass, vec![stripes()[0], stripes()[1]]);
            assert_eq!(j.spec.objective.floor(), Some(tau));
        }
        // Different floors are different requests: each value is a job of its own.
        assert_ne!(
            c.jobs[0].spec.canonical_json().expect("json"),
            c.jobs[1].spec.canonical_json().expect("json")
        );
        let alone = &c.jobs[3];
        assert_eq!(alone.sweep, None);
        assert_eq!(alone.spec.request.band, Some(stripes()[3]));
    }

    #[test]
    fn a_single_floor_or_none_is_one_job_named_as_the_entry() {
        for (taus, want) in [("0.7", 0.7), ("1", 1.0)] {
            let c = front(taus).expect("parse");
            assert_eq!(c.jobs[0].id, "front");
            assert_eq!(c.jobs[0].sweep, None);
            assert_eq!(c.jobs[0].spec.objective.floor(), Some(want));
        }
        let text = FRONT.replace(", pass_at_least = TAUS", "");
        let c = Campaign::parse(&text).expect("parse");
        assert_eq!(
            c.jobs[0].spec.objective.floor(),
            Some(proto::DEFAULT_PASS_AT_LEAST)
        );
    }

    #[test]
    fn sweep_and_filter_errors_name_the_entry_and_field() {
        let err = |r: Result<Campaign>| match r {
            Ok(_) => panic!("accepted"),
            Err(e) => e.to_string(),
        };
        let m = err(front("[]"));
        assert!(
            m.contains("job front: objective.pass_at_least: an empty list"),
            "{m}"
        );
        for (taus, field, got) in [
            ("[0.5, 0.0]", "objective.pass_at_least[1]", "0"),
            ("[1.5]", "objective.pass_at_least[0]", "1.5"),
            ("[0.5, -0.1, 0.3]", "objective.pass_at_least[1]", "-0.1"),
            ("1.01", "objective.pass_at_least", "1.01"),
            ("nan", "objective.pass_at_least", "NaN"),
        ] {
            let m = err(front(taus));
            assert!(
                m.contains(&format!("job front: {field}: must be in (0, 1], got {got}")),
                "{taus}: {m}"
            );
        }
        // The same value twice is the same job twice.
        let m = err(front("[0.5, 0.5]"));
        assert!(m.contains("duplicate id \"front-tau0.5\""), "{m}");
        let bad_stop = FRONT.replace("stop = [\"Gamma_4\"]", "stop = [\"Gamma_7\"]");
        let m = err(Campaign::parse(&bad_stop.replace("TAUS", "0.5")));
        assert!(
            m.contains("job front: objective.stop[0] \"Gamma_7\" is not Gamma_1..Gamma_5"),
            "{m}"
        );
        let bad_pass = FRONT.replace("\"G1\"", "3");
        let m = err(Campaign::parse(&bad_pass.replace("TAUS", "0.5")));
        assert!(
            m.contains("job front: objective.pass[0]: a stripe's name"),
            "{m}"
        );
        // A band out of the spectrum: the job's own rules, naming the expanded job.
        let wide = FRONT.replace("omega = [0.0, 2.0]", "omega = [0.0, 9.0]");
        let m = err(Campaign::parse(&wide.replace("TAUS", "[0.5]")));
        assert!(
            m.contains("job front-tau0.5: objective.pass[1].omega[1]"),
            "{m}"
        );
        let both = FRONT.replace(
            "id = \"alone\"",
            "id = \"alone\"\nobjective = { stop = [\"G4\"] }",
        );
        let m = err(Campaign::parse(&both.replace("TAUS", "0.5")));
        assert!(
            m.contains("job alone: band, objective: give exactly one"),
            "{m}"
        );
        let neither = FRONT.replace("band = \"Gamma_4\"", "");
        let m = err(Campaign::parse(&neither.replace("TAUS", "0.5")));
        assert!(m.contains("job alone: band: required"), "{m}");
        let m = err(front("\"high\""));
        assert!(m.contains("job[0]"), "{m}");
    }
}
