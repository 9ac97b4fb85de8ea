//! The report archives of the REST API (`GET /v1/campaigns/{id}/report`,
//! `GET /v1/jobs/{id}/report`): the folder `coordinator report` would write, generated into
//! a temporary folder and returned as one tar archive ([`tar_dir`]), at most
//! [`CONCURRENT_REPORTS`] at a time ([`Reports`]).

use std::path::Path;
use std::sync::Arc;
use std::time::{SystemTime, UNIX_EPOCH};

use tokio::sync::Semaphore;

use crate::campaign::Campaign;
use crate::error::{Error, Result};
use crate::pool::Pool;
use crate::store::Store;

/// Reports (`GET .../report`) generated at once; more wait for a turn.
pub const CONCURRENT_REPORTS: usize = 2;

/// Report archives as a service: the store they read, the pool a missing spectrum is asked
/// of, and the turns.
#[derive(Clone)]
pub struct Reports {
    store: Store,
    pool: Pool,
    permits: Arc<Semaphore>,
}

/// A report as one tar archive.
#[derive(Debug, Clone)]
pub struct Archive {
    /// A file name for it, e.g. `campaign-fig2-report.tar`.
    pub file_name: String,
    /// The archive.
    pub bytes: Vec<u8>,
}

/// Every regular file of the (flat) folder `dir` as a tar archive, in name order, at the
/// archive's root: mode 0644, modified now, no owner (nothing of the server's file system
/// leaks into it).
pub fn tar_dir(dir: &Path) -> Result<Vec<u8>> {
    let mut names = Vec::new();
    for entry in std::fs::read_dir(dir)? {
        let entry = entry?;
        if entry.file_type()?.is_file() {
            names.push(entry.file_name());
        }
    }
    names.sort();
    let mtime = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let mut builder = tar::Builder::new(Vec::new());
    for name in names {
        let data = std::fs::read(dir.join(&name))?;
        let mut header = tar::Header::new_gnu();
        header.set_entry_type(tar::EntryType::Regular);
        header.set_size(data.len() as u64);
        header.set_mode(0o644);
        header.set_mtime(mtime);
        builder.append_data(&mut header, Path::new(&name), data.as_slice())?;
    }
    Ok(builder.into_inner()?)
}

/// What one archive holds: the report of `campaign` with these jobs, or a job's report
/// (the folder `coordinator run` writes, [`super::write`]).
enum Plan {
    Campaign {
        campaign: Campaign,
        found: Vec<Option<crate::store::JobRecord>>,
        origin: String,
    },
    Job {
        id: String,
        origin: String,
    },
}

impl Reports {
    /// Reports of `store`'s jobs and campaigns; best points' spectra asked of `pool`.
    pub fn new(store: Store, pool: Pool) -> Reports {
        Reports {
            store,
            pool,
            permits: Arc::new(Semaphore::new(CONCURRENT_REPORTS)),
        }
    }

    /// Generates a report into a temporary folder and archives it, on a task of its own holding
    /// a report permit: a client that gives up does not cut a report short, and at most
    /// [`CONCURRENT_REPORTS`] are made at once. The drawing and the archiving run on blocking
    /// threads; a best point's spectrum not stored yet is asked of the pool.
    async fn archive(&self, plan: Plan) -> Result<Vec<u8>> {
        let permit = Arc::clone(&self.permits)
            .acquire_owned()
            .await
            .map_err(|_| Error::ShuttingDown)?;
        let store = self.store.clone();
        let pool = self.pool.clone();
        tokio::spawn(async move {
            let _permit = permit;
            let dir = tempfile::tempdir()?;
            match plan {
                Plan::Job { id, origin } => {
                    super::write(&store, Some(&pool), &id, dir.path(), &origin).await?;
                }
                Plan::Campaign {
                    campaign,
                    found,
                    origin,
                } => {
                    let w =
                        super::campaign::write_jobs(&store, &campaign, found, dir.path(), &origin)
                            .await?;
                    for (file, why) in &w.failed {
                        tracing::warn!(%file, error = %why, "report figure not drawn");
                    }
                }
            }
            let path = dir.path().to_owned();
            let bytes = tokio::task::spawn_blocking(move || tar_dir(&path))
                .await
                .map_err(|e| Error::Internal(format!("archive thread: {e}")))??;
            drop(dir);
            Ok(bytes)
        })
        .await
        .map_err(|e| Error::Internal(format!("report task: {e}")))?
    }

    /// `GET /v1/campaigns/{id}/report`: the campaign report (`coordinator report`) of stored
    /// campaign `id`, with the jobs its last submission found, whatever their state.
    pub async fn campaign_archive(&self, id: &str) -> Result<Archive> {
        let rec = self.store.existing_campaign(id).await?;
        let campaign = Campaign::parse(&rec.source)
            .map_err(|e| Error::Corrupt(format!("campaigns.source of {id}: {e}")))?;
        let mapped = self.store.campaign_jobs(id).await?;
        let mut found = Vec::with_capacity(campaign.jobs.len());
        for j in &campaign.jobs {
            found.push(match mapped.iter().find(|(entry, _)| *entry == j.id) {
                Some((_, job_id)) => self.store.job(job_id).await?,
                None => None,
            });
        }
        let origin = format!(
            "Campaign `{}` of the coordinator, submitted {} (last {}); report made {}.",
            rec.id,
            rec.created_at,
            rec.updated_at,
            proto::timestamp::now()
        );
        let file_name = format!(
            "campaign-{}-report.tar",
            super::campaign::sanitize(&rec.name)
        );
        let bytes = self
            .archive(Plan::Campaign {
                campaign,
                found,
                origin,
            })
            .await?;
        Ok(Archive { file_name, bytes })
    }

    /// `GET /v1/jobs/{id}/report`: job `id`'s report, the files `coordinator run` writes
    /// ([`super::job_files`]), whatever its state.
    pub async fn job_archive(&self, id: &str) -> Result<Archive> {
        let job = self.store.existing_job(id).await?;
        let origin = format!(
            "Job `{}` of the coordinator; report made {}.",
            job.id,
            proto::timestamp::now()
        );
        let file_name = format!("job-{}-report.tar", super::campaign::sanitize(&job.id));
        let bytes = self
            .archive(Plan::Job {
                id: job.id.clone(),
                origin,
            })
            .await?;
        Ok(Archive { file_name, bytes })
    }
}
