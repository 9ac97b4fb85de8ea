//! How a job comes to be: [`Jobs::create`] (`POST /v1/jobs`: always a new job) and
//! [`Jobs::find_or_create`], the one rule for a job asked for again (campaigns over REST and
//! `coordinator run`, alone or in a campaign): the job whose canonical request is the
//! spec's, resumed if it failed or was cancelled, else left as it is; a new one only when no
//! job has that request. Callers that submit several jobs at once hold the submission lock
//! ([`Jobs::submission_lock`]) across them, so two submissions never both create a job.

use proto::JobStatus;
use tokio::sync::MutexGuard;

use super::{lock, wait_done, Jobs, STOP_WAIT};
use crate::error::{Error, Result};
use crate::spec::JobSpec;

/// What [`Jobs::find_or_create`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Found {
    /// No job had the request: a new one was created.
    Created,
    /// The job had failed or been cancelled (its status then): it was resumed.
    Resumed(JobStatus),
    /// The job exists, queued, running or succeeded: left as it is.
    Existing(JobStatus),
}

/// Proof that the caller holds the submission lock.
pub type Submission<'a> = MutexGuard<'a, ()>;

/// The rule for a job asked for again: a failed or cancelled one is resumed, any other
/// left as it is.
pub fn resumes(status: JobStatus) -> bool {
    matches!(status, JobStatus::Failed | JobStatus::Cancelled)
}

/// A job as it would be stored if none had its request: for a caller that stores it in a
/// transaction of its own (a campaign, `Store::save_campaign`), then calls
/// [`Jobs::start_submitted`].
#[derive(Debug, Clone)]
pub struct NewJob {
    /// The id a new job gets.
    pub id: String,
    /// Its name (the request's, else the id).
    pub name: String,
    /// The canonical request JSON it is found by.
    pub spec: String,
    /// The experiment's fingerprint.
    pub fingerprint: String,
}

impl Jobs {
    /// The lock held while jobs are submitted (one campaign's entries together).
    pub async fn submission_lock(&self) -> Submission<'_> {
        self.inner.submissions.lock().await
    }

    /// Validates, stores and starts a new job; returns its id. Nothing is stored for an
    /// invalid request.
    pub async fn create(&self, request: proto::JobRequest) -> Result<String> {
        let spec = JobSpec::new(request)?;
        self.insert(&spec).await
    }

    /// `spec` as a [`NewJob`] with a fresh id.
    pub fn new_job(&self, spec: &JobSpec) -> Result<NewJob> {
        let id = uuid::Uuid::new_v4().simple().to_string();
        Ok(NewJob {
            name: spec.request.name.clone().unwrap_or_else(|| id.clone()),
            spec: spec.canonical_json()?,
            fingerprint: spec.fingerprint.clone(),
            id,
        })
    }

    async fn insert(&self, spec: &JobSpec) -> Result<String> {
        if self.is_closing() {
            return Err(Error::ShuttingDown);
        }
        let job = self.new_job(spec)?;
        self.inner
            .store
            .insert_job(&job.id, &job.name, &job.spec, &job.fingerprint)
            .await?;
        self.start(&job.id)?;
        Ok(job.id)
    }

    /// Starts the searches of jobs a caller stored itself (`Store::save_campaign`):
    /// `(id, status found)`, `None` for a job created. A created job is started, a resumed
    /// one ([`resumes`]) once its last search has stopped; any other is left as it is. A
    /// job that cannot be started now (the coordinator is stopping) stays `queued` and
    /// starts with the next start of the coordinator.
    pub async fn start_submitted(&self, jobs: &[(&str, Option<JobStatus>)]) {
        for &(id, found) in jobs {
            match found {
                None => {}
                Some(status) if resumes(status) => {
                    let stopping = lock(&self.inner.active).get(id).map(|a| a.done.clone());
                    if let Some(done) = stopping {
                        if !wait_done(done, STOP_WAIT).await {
                            tracing::warn!(job = %id, "still stopping; resumes at the next start");
                            continue;
                        }
                    }
                }
                Some(_) => continue,
            }
            if let Err(e) = self.start(id) {
                tracing::warn!(job = %id, error = %e, "not started; it resumes at the next start");
            }
        }
    }

    /// The job of `spec` (see the module docs), taking the submission lock.
    pub async fn find_or_create(&self, spec: &JobSpec) -> Result<(String, Found)> {
        let held = self.submission_lock().await;
        self.find_or_create_locked(spec, &held).await
    }

    /// [`Jobs::find_or_create`] for a caller that holds the submission lock.
    pub async fn find_or_create_locked(
        &self,
        spec: &JobSpec,
        _held: &Submission<'_>,
    ) -> Result<(String, Found)> {
        match self
            .inner
            .store
            .job_by_spec(&spec.canonical_json()?)
            .await?
        {
            Some(rec) if resumes(rec.status) => {
                self.resume(&rec.id).await?;
                Ok((rec.id, Found::Resumed(rec.status)))
            }
            Some(rec) => Ok((rec.id, Found::Existing(rec.status))),
            None => Ok((self.insert(spec).await?, Found::Created)),
        }
    }
}
