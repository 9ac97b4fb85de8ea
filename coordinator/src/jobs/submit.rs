//! How a job comes to be: [`Jobs::create`] (`POST /v1/jobs`: always a new job) and
//! [`Jobs::find_or_create`], the one rule for a job asked for again (campaigns over REST and
//! `coordinator run`, alone or in a campaign): the job whose canonical request is the
//! spec's, resumed if it failed or was cancelled, else left as it is; a new one only when no
//! job has that request. Callers that submit several jobs at once hold the submission lock
//! ([`Jobs::submission_lock`]) across them, so two submissions never both create a job.

use proto::JobStatus;
use tokio::sync::MutexGuard;

use super::Jobs;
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

    async fn insert(&self, spec: &JobSpec) -> Result<String> {
        if self.is_closing() {
            return Err(Error::ShuttingDown);
        }
        let id = uuid::Uuid::new_v4().simple().to_string();
        let name = spec.request.name.clone().unwrap_or_else(|| id.clone());
        self.inner
            .store
            .insert_job(&id, &name, &spec.canonical_json()?, &spec.fingerprint)
            .await?;
        self.start(&id)?;
        Ok(id)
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
            Some(rec) if matches!(rec.status, JobStatus::Failed | JobStatus::Cancelled) => {
                self.resume(&rec.id).await?;
                Ok((rec.id, Found::Resumed(rec.status)))
            }
            Some(rec) => Ok((rec.id, Found::Existing(rec.status))),
            None => Ok((self.insert(spec).await?, Found::Created)),
        }
    }
}
