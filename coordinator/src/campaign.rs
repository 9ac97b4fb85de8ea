//! Campaigns: many searches and fixed evaluations described in one TOML file
//! (`examples/README.md` documents the format), run together over one worker pool and one
//! database, then reported together ([`crate::figures`]).
//!
//! - [`Campaign::parse`]: the file, with the campaign-wide `experiment` and `optimizer`
//!   tables deep-merged under every entry's own, each entry validated (a job by
//!   [`JobSpec::new`], a fixed evaluation by the worker's own rules).
//! - [`run`]: creates (or finds again by canonical request, so a rerun resumes) every job,
//!   evaluates every fixed point not yet stored, and waits for all of it.
//!
//! A fixed evaluation is one density vector, no search: its worker response (band energies,
//! group velocity, the spectrum grid) is kept as JSON in [`fixed_dir`] beside the database,
//! one file per id, written atomically once the worker answered.

use std::path::{Path, PathBuf};
use std::time::Duration;

use serde::Deserialize;

use crate::error::{Error, Result};
use crate::spec::{stripes, JobSpec};
use crate::App;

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

/// A search of the campaign.
#[derive(Debug, Clone)]
pub struct CampaignJob {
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

/// A fixed evaluation of the campaign.
#[derive(Debug, Clone)]
pub struct FixedEvaluation {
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
    pub jobs: Vec<CampaignJob>,
    /// The fixed evaluations.
    pub fixed: Vec<FixedEvaluation>,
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

impl Campaign {
    /// Reads and parses a campaign file.
    pub fn read(path: &Path) -> Result<Campaign> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| Error::InvalidRequest(format!("{}: cannot read: {e}", path.display())))?;
        Campaign::parse(&text).map_err(|e| match e {
            Error::InvalidRequest(m) => Error::InvalidRequest(format!("{}: {m}", path.display())),
            other => other,
        })
    }

    /// Parses and validates a campaign.
    pub fn parse(text: &str) -> Result<Campaign> {
        let bad = |m: String| Error::InvalidRequest(m);
        let file: FileDe = toml::from_str(text).map_err(|e| bad(e.to_string()))?;
        let mut ids = std::collections::HashSet::new();
        let mut jobs = Vec::new();
        for (i, raw) in file.job.iter().enumerate() {
            let j: JobDe = raw
                .clone()
                .try_into()
                .map_err(|e| bad(format!("job[{i}]: {e}")))?;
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
                    .map_err(|e| bad(format!("job {}: experiment: {e}", j.id)))?;
            let optimizer: proto::OptimizerOptions =
                merge(file.optimizer.as_ref(), j.optimizer.as_ref())
                    .try_into()
                    .map_err(|e| bad(format!("job {}: optimizer: {e}", j.id)))?;
            let spec = JobSpec::new(proto::JobRequest {
                name: Some(j.id.clone()),
                experiment,
                band,
                optimizer,
            })
            .map_err(|e| bad(format!("job {}: {e}", j.id)))?;
            jobs.push(CampaignJob {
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
            if !ids.insert(f.id.clone()) {
                return Err(bad(format!("fixed[{i}]: duplicate id {:?}", f.id)));
            }
            let experiment: proto::Experiment =
                merge(file.experiment.as_ref(), f.experiment.as_ref())
                    .try_into()
                    .map_err(|e| bad(format!("fixed {}: experiment: {e}", f.id)))?;
            let domain = worker::Experiment::try_from(&experiment)
                .map_err(|e| bad(format!("fixed {}: {e}", f.id)))?;
            let nc = experiment.column.crystal as usize;
            let densities = f.densities.unwrap_or_else(|| vec![1.0; nc]);
            domain
                .validate_densities(&densities)
                .map_err(|e| bad(format!("fixed {}: {e}", f.id)))?;
            fixed.push(FixedEvaluation {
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
        })
    }
}

/// Where the fixed evaluations of database `db` are kept: `DB.fixed/` beside it.
pub fn fixed_dir(db: &Path) -> PathBuf {
    let mut s = db.as_os_str().to_owned();
    s.push(".fixed");
    PathBuf::from(s)
}

/// The file holding fixed evaluation `id`'s response.
pub fn fixed_path(db: &Path, campaign: &str, id: &str) -> PathBuf {
    fixed_dir(db).join(format!("{campaign}--{id}.json"))
}

/// A stored fixed evaluation.
pub fn load_fixed(db: &Path, campaign: &str, id: &str) -> Option<proto::EvaluationResponse> {
    let text = std::fs::read_to_string(fixed_path(db, campaign, id)).ok()?;
    serde_json::from_str(&text).ok()
}

/// How a campaign run went.
#[derive(Debug, Clone, Default)]
pub struct Outcome {
    /// `(campaign id, job id)` of every job.
    pub jobs: Vec<(String, String)>,
    /// Jobs that did not succeed: `(campaign id, why)`.
    pub failed_jobs: Vec<(String, String)>,
    /// Fixed evaluations that failed: `(id, why)`.
    pub failed_fixed: Vec<(String, String)>,
}

/// The id of every campaign job already in the store (`None` when not created yet).
pub async fn job_ids(app: &App, campaign: &Campaign) -> Result<Vec<Option<String>>> {
    let mut out = Vec::new();
    for j in &campaign.jobs {
        out.push(
            app.store()
                .job_by_spec(&j.spec.canonical_json()?)
                .await?
                .map(|r| r.id),
        );
    }
    Ok(out)
}

async fn evaluate_fixed(app: &App, db: &Path, campaign: &str, f: &FixedEvaluation) -> Result<()> {
    let path = fixed_path(db, campaign, &f.id);
    if path.exists() {
        return Ok(());
    }
    let request = proto::EvaluationRequest {
        experiment: f.experiment.clone(),
        densities: f.densities.clone(),
        bands: stripes().to_vec(),
        spectrum: true,
    };
    let response = match app.pool().evaluate(&request).await {
        Ok(crate::pool::Outcome::Simulated { response, .. }) => response,
        Ok(crate::pool::Outcome::Unstable { message, .. }) => {
            return Err(Error::Internal(format!("unstable: {message}")))
        }
        Err(e) => return Err(Error::Internal(format!("{e:?}"))),
    };
    std::fs::create_dir_all(fixed_dir(db))?;
    let json = serde_json::to_string(&response)
        .map_err(|e| Error::Internal(format!("fixed {}: {e}", f.id)))?;
    let tmp = path.with_extension("json.tmp");
    std::fs::write(&tmp, json)?;
    std::fs::rename(&tmp, &path)?;
    Ok(())
}

/// Runs the whole campaign on `app` (whose database is `db`): creates or resumes every job,
/// evaluates the fixed points concurrently with the searches, and waits until all are done.
/// `progress` is called with a line of text now and then.
pub async fn run(
    app: &App,
    db: &Path,
    campaign: &Campaign,
    progress: &(dyn Fn(&str) + Sync),
) -> Result<Outcome> {
    let mut outcome = Outcome::default();
    let existing = job_ids(app, campaign).await?;
    for (j, found) in campaign.jobs.iter().zip(existing) {
        let id = match found {
            Some(id) => {
                let rec = app
                    .store()
                    .job(&id)
                    .await?
                    .ok_or_else(|| Error::NotFound(id.clone()))?;
                match rec.status {
                    proto::JobStatus::Failed | proto::JobStatus::Cancelled => {
                        app.jobs().resume(&id).await?;
                    }
                    _ => {}
                }
                id
            }
            None => app.create_job(j.spec.request.clone()).await?,
        };
        outcome.jobs.push((j.id.clone(), id));
    }
    progress(&format!(
        "{} jobs started, {} fixed evaluations",
        outcome.jobs.len(),
        campaign.fixed.len()
    ));
    let fixed = futures_join(app, db, campaign).await;
    outcome.failed_fixed = fixed;
    let mut last = std::time::Instant::now();
    let mut done = vec![false; outcome.jobs.len()];
    loop {
        let mut active = 0;
        for (k, (cid, id)) in outcome.jobs.iter().enumerate() {
            if app.jobs().is_active(id) {
                active += 1;
            } else if !done[k] {
                done[k] = true;
                if let Some(rec) = app.store().job(id).await? {
                    let fun = rec.result.as_ref().map_or(f64::NAN, |r| r.fun);
                    let nfev = rec.result.as_ref().map_or(0, |r| r.nfev);
                    progress(&format!(
                        "{cid}: {}, delta {fun:.4}, nfev {nfev}",
                        rec.status
                    ));
                }
            }
        }
        if active == 0 {
            break;
        }
        if last.elapsed() > Duration::from_secs(60) {
            progress(&format!(
                "{active} of {} jobs still running",
                outcome.jobs.len()
            ));
            last = std::time::Instant::now();
        }
        tokio::time::sleep(Duration::from_millis(250)).await;
    }
    for (cid, id) in &outcome.jobs {
        let rec = app.store().job(id).await?;
        if let Some(rec) = rec {
            if rec.status != proto::JobStatus::Succeeded {
                outcome.failed_jobs.push((
                    cid.clone(),
                    format!(
                        "{}: {}",
                        rec.status,
                        rec.error.as_deref().unwrap_or("no error recorded")
                    ),
                ));
            }
        }
    }
    Ok(outcome)
}

async fn futures_join(app: &App, db: &Path, campaign: &Campaign) -> Vec<(String, String)> {
    let mut set = tokio::task::JoinSet::new();
    for f in campaign.fixed.clone() {
        let app = app.clone();
        let db = db.to_owned();
        let name = campaign.name.clone();
        set.spawn(async move {
            let r = evaluate_fixed(&app, &db, &name, &f).await;
            (f.id, r)
        });
    }
    let mut failed = Vec::new();
    while let Some(r) = set.join_next().await {
        match r {
            Ok((_, Ok(()))) => {}
            Ok((id, Err(e))) => failed.push((id, e.to_string())),
            Err(e) => failed.push(("?".into(), e.to_string())),
        }
    }
    failed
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
        assert_eq!(c.jobs[0].spec.request.band, stripes()[1]);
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
