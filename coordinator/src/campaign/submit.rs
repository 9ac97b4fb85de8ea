//! Submitting a campaign ([`Campaigns::submit`], `POST /v1/campaigns`) and running one to
//! the end ([`Campaigns::run`], `coordinator run CAMPAIGN.toml`).

use std::time::Duration;

use proto::FixedStatus;

use super::{Campaign, FixedEntry};
use crate::error::{Error, Result};
use crate::fixed::FixedRunner;
use crate::jobs::{resumes, Jobs};
use crate::store::{CampaignJob, CampaignRecord, NewCampaign, Store};

/// The rule for a fixed evaluation submitted again: its stored row stands while the entry
/// makes the very same request (byte for byte) and it did not fail (a pending one is then
/// started again, a done one is used as it is); a changed or failed entry is evaluated
/// anew. So nothing is simulated twice however often a campaign is submitted, and an edit
/// to an entry is never answered with a stale result.
pub fn keeps_stored_fixed(stored_request: &str, status: FixedStatus, request: &str) -> bool {
    stored_request == request && status != FixedStatus::Failed
}

/// What [`Campaigns::submit`] did.
#[derive(Debug, Clone)]
pub struct Submitted {
    /// The campaign as stored now.
    pub campaign: CampaignRecord,
    /// Whether its name was new (`POST /v1/campaigns` answers 201, else 200).
    pub created: bool,
}

/// Campaigns as a service: what submitting and running one needs (the store, the job
/// runner, the runner of fixed evaluations), no more; cheap to clone.
#[derive(Clone)]
pub struct Campaigns {
    store: Store,
    jobs: Jobs,
    fixed: FixedRunner,
}

/// How a campaign run went.
#[derive(Debug, Clone, Default)]
pub struct RunSummary {
    /// The campaign's id in the store.
    pub campaign_id: String,
    /// `(campaign id, job id)` of every job.
    pub jobs: Vec<(String, String)>,
    /// Jobs that did not succeed: `(campaign id, why)`.
    pub failed_jobs: Vec<(String, String)>,
    /// Fixed evaluations that failed: `(id, why)`.
    pub failed_fixed: Vec<(String, String)>,
}

impl Campaigns {
    /// Campaigns stored in `store`, their jobs run by `jobs`, their fixed evaluations by
    /// `fixed`.
    pub fn new(store: Store, jobs: Jobs, fixed: FixedRunner) -> Campaigns {
        Campaigns { store, jobs, fixed }
    }

    /// Submits a parsed campaign (already validated and within the caps,
    /// [`Campaign::parse`]), stored whole or not at all: in one transaction
    /// ([`Store::save_campaign`], the submission lock held), the job of every job entry
    /// (found by its canonical request, resumed if it failed or was cancelled, else
    /// created), the campaign (new, or the one of the same name updated) and its entries.
    /// Once committed, starts the jobs created or resumed and every fixed evaluation not
    /// stored yet on the pool, in the background. Returns at once; nothing is simulated
    /// twice however often the same campaign is submitted.
    pub async fn submit(&self, campaign: &Campaign) -> Result<Submitted> {
        let _one_at_a_time = self.jobs.submission_lock().await;
        if self.jobs.is_closing() {
            return Err(Error::ShuttingDown);
        }
        let new_jobs = campaign
            .jobs
            .iter()
            .map(|j| self.jobs.new_job(&j.spec))
            .collect::<Result<Vec<_>>>()?;
        let requests = campaign
            .fixed
            .iter()
            .map(FixedEntry::request_json)
            .collect::<Result<Vec<_>>>()?;
        let saved = self
            .store
            .save_campaign(&NewCampaign {
                name: &campaign.name,
                source: &campaign.source,
                figure: campaign.figure.as_str(),
                description: &campaign.description,
                jobs: campaign
                    .jobs
                    .iter()
                    .zip(&new_jobs)
                    .map(|(j, n)| CampaignJob {
                        entry: &j.id,
                        spec: &n.spec,
                        new_id: &n.id,
                        name: &n.name,
                        fingerprint: &n.fingerprint,
                    })
                    .collect(),
                resume_job: resumes,
                fixed: campaign
                    .fixed
                    .iter()
                    .zip(&requests)
                    .map(|(f, r)| (f.id.as_str(), r.as_str()))
                    .collect(),
                keep_fixed: keeps_stored_fixed,
            })
            .await?;
        let started: Vec<_> = saved
            .jobs
            .iter()
            .map(|(_, id, found)| (id.as_str(), *found))
            .collect();
        self.jobs.start_submitted(&started).await;
        for (entry, request) in &saved.to_run {
            self.fixed.start(&saved.campaign.id, entry, request);
        }
        Ok(Submitted {
            campaign: saved.campaign,
            created: saved.created,
        })
    }

    /// Runs the whole campaign: [`Campaigns::submit`]s it (creating or resuming every job and
    /// starting every fixed evaluation not stored yet) and waits until every job and fixed
    /// evaluation is done. `progress` is called with a line of text as each job ends, and
    /// with the jobs still running every `every`.
    pub async fn run(
        &self,
        campaign: &Campaign,
        progress: &(dyn Fn(&str) + Sync),
        every: Duration,
    ) -> Result<RunSummary> {
        let submitted = self.submit(campaign).await?;
        let id = submitted.campaign.id;
        let mut summary = RunSummary {
            jobs: self.store.campaign_jobs(&id).await?,
            campaign_id: id.clone(),
            ..RunSummary::default()
        };
        progress(&format!(
            "{} jobs started, {} fixed evaluations",
            summary.jobs.len(),
            campaign.fixed.len()
        ));
        let mut last = std::time::Instant::now();
        let mut done = vec![false; summary.jobs.len()];
        let mut fixed_reported = false;
        loop {
            let mut active = 0;
            for (k, (entry, id)) in summary.jobs.iter().enumerate() {
                if self.jobs.is_active(id) {
                    active += 1;
                } else if !done[k] {
                    done[k] = true;
                    if let Some(rec) = self.store.job(id).await? {
                        let fun = rec.result.as_ref().map_or(f64::NAN, |r| r.fun);
                        let nfev = rec.result.as_ref().map_or(0, |r| r.nfev);
                        progress(&format!(
                            "{entry}: {}, delta {fun:.4}, nfev {nfev}",
                            rec.status
                        ));
                    }
                }
            }
            let fixed = self.fixed.in_flight(&id);
            if fixed == 0 && !fixed_reported && !campaign.fixed.is_empty() {
                fixed_reported = true;
                progress("fixed evaluations finished");
            }
            if active == 0 && fixed == 0 {
                break;
            }
            if last.elapsed() >= every {
                progress(&format!(
                    "{active} of {} jobs and {fixed} fixed evaluations still running",
                    summary.jobs.len()
                ));
                last = std::time::Instant::now();
            }
            tokio::time::sleep(Duration::from_millis(250)).await;
        }
        for (entry, id) in &summary.jobs {
            if let Some(rec) = self.store.job(id).await? {
                if rec.status != proto::JobStatus::Succeeded {
                    summary.failed_jobs.push((
                        entry.clone(),
                        format!(
                            "{}: {}",
                            rec.status,
                            rec.error.as_deref().unwrap_or("no error recorded")
                        ),
                    ));
                }
            }
        }
        for f in self.store.fixed_evaluations(&id).await? {
            match f.status {
                proto::FixedStatus::Done => {}
                proto::FixedStatus::Failed => summary.failed_fixed.push((
                    f.entry,
                    f.error.unwrap_or_else(|| "no error recorded".into()),
                )),
                proto::FixedStatus::Pending => summary.failed_fixed.push((
                    f.entry,
                    "not evaluated (the coordinator is stopping)".into(),
                )),
            }
        }
        Ok(summary)
    }
}
