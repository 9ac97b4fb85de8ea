//! The `campaigns`, `campaign_jobs` and `fixed_evaluations` tables.

use super::*;

/// A campaign as stored (the last submission of its name).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CampaignRecord {
    /// Campaign id.
    pub id: String,
    /// The file's `name`, unique.
    pub name: String,
    /// The TOML as submitted.
    pub source: String,
    /// The file's `figure`.
    pub figure: String,
    /// The file's `description`.
    pub description: String,
    /// RFC 3339 time of the first submission.
    pub created_at: String,
    /// RFC 3339 time of the last submission.
    pub updated_at: String,
}

/// A submission of a campaign, for [`Store::save_campaign`].
#[derive(Debug, Clone)]
pub struct NewCampaign<'a> {
    /// The file's `name`.
    pub name: &'a str,
    /// The TOML as submitted.
    pub source: &'a str,
    /// The file's `figure`.
    pub figure: &'a str,
    /// The file's `description`.
    pub description: &'a str,
    /// Every `[[job]]` entry, in file order: its job is found by its canonical spec or
    /// created, in the campaign's transaction.
    pub jobs: Vec<CampaignJob<'a>>,
    /// The caller's rule for a job found by its spec: whether a job in this status is
    /// resumed (set back to `queued`, its result cleared); any other is left as it is.
    pub resume_job: fn(JobStatus) -> bool,
    /// `(entry, request JSON)` of every `[[fixed]]` entry, in file order.
    pub fixed: Vec<(&'a str, &'a str)>,
    /// The caller's rule for a fixed entry stored before: given its stored request and
    /// status and the entry's request now, whether the stored row stands (else it is set
    /// to `pending` with the new request).
    pub keep_fixed: fn(&str, FixedStatus, &str) -> bool,
}

/// A `[[job]]` entry of a [`NewCampaign`]: the job its request finds, or the one created.
#[derive(Debug, Clone)]
pub struct CampaignJob<'a> {
    /// The entry's id.
    pub entry: &'a str,
    /// The canonical request JSON the job is found by.
    pub spec: &'a str,
    /// The id, name and fingerprint of the job created when none has `spec`.
    pub new_id: &'a str,
    /// See `new_id`.
    pub name: &'a str,
    /// See `new_id`.
    pub fingerprint: &'a str,
}

/// What [`Store::save_campaign`] did.
#[derive(Debug, Clone)]
pub struct SavedCampaign {
    /// The campaign as stored now.
    pub campaign: CampaignRecord,
    /// Whether its name was new.
    pub created: bool,
    /// `(entry, job id, status found)` of every `[[job]]` entry in file order: the status
    /// is `None` for a job created, else the one the job had (a resumed one is `queued` now).
    pub jobs: Vec<(String, String, Option<JobStatus>)>,
    /// `(entry, request JSON)` of every fixed evaluation left pending.
    pub to_run: Vec<(String, String)>,
}

/// A fixed evaluation as stored.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FixedRecord {
    /// Its campaign.
    pub campaign_id: String,
    /// The entry's id.
    pub entry: String,
    /// The worker request (proto::EvaluationRequest JSON).
    pub request: String,
    /// Pending, done or failed.
    pub status: FixedStatus,
    /// The worker's response JSON once done.
    pub response: Option<String>,
    /// The worker that answered.
    pub worker: Option<String>,
    /// Why it failed.
    pub error: Option<String>,
}

impl Store {
    pub(super) fn campaign_of(row: &SqliteRow) -> Result<CampaignRecord> {
        Ok(CampaignRecord {
            id: row.try_get("id")?,
            name: row.try_get("name")?,
            source: row.try_get("source")?,
            figure: row.try_get("figure")?,
            description: row.try_get("description")?,
            created_at: row.try_get("created_at")?,
            updated_at: row.try_get("updated_at")?,
        })
    }

    /// Stores a submission of campaign `c.name` in one transaction, so that it is stored
    /// whole or not at all: the job of every `[[job]]` entry (the newest whose spec is the
    /// entry's, resumed where `c.resume_job` says so, or a new `queued` one), the campaign
    /// (new, or the stored one of that name with its source replaced), its entries' jobs,
    /// and a row per `[[fixed]]` entry. A stored fixed row stands where
    /// `c.keep_fixed` says so; any other is (re)set to `pending`. Rows of entries no longer
    /// in the campaign are deleted. Returns the campaign, whether it is new, and the fixed
    /// entries to evaluate: `(entry, request)` of every pending row.
    pub async fn save_campaign(&self, c: &NewCampaign<'_>) -> Result<SavedCampaign> {
        let _w = self.write.lock().await;
        let now = proto::timestamp::now();
        let mut tx = self.pool.begin().await?;
        let mut jobs = Vec::with_capacity(c.jobs.len());
        for j in &c.jobs {
            let found = sqlx::query(
                "SELECT id, status FROM jobs WHERE spec = ? ORDER BY created_at DESC LIMIT 1",
            )
            .bind(j.spec)
            .fetch_optional(&mut *tx)
            .await?;
            let (id, status) = match found {
                Some(r) => {
                    let id: String = r.try_get("id")?;
                    let status: String = r.try_get("status")?;
                    let status = JobStatus::from_str(&status)
                        .map_err(|e| corrupt(&format!("jobs.status of {id}"), e))?;
                    if (c.resume_job)(status) {
                        super::jobs::transition_in(
                            &mut tx,
                            &id,
                            &[status],
                            JobStatus::Queued,
                            None,
                        )
                        .await?;
                    }
                    (id, Some(status))
                }
                None => {
                    super::jobs::insert_job_in(&mut tx, j.new_id, j.name, j.spec, j.fingerprint)
                        .await?;
                    (j.new_id.to_owned(), None)
                }
            };
            jobs.push((j.entry.to_owned(), id, status));
        }
        let existing: Option<String> =
            sqlx::query_scalar("SELECT id FROM campaigns WHERE name = ?")
                .bind(c.name)
                .fetch_optional(&mut *tx)
                .await?;
        let created = existing.is_none();
        let id = match existing {
            Some(id) => {
                sqlx::query(
                    "UPDATE campaigns SET source = ?, figure = ?, description = ?, updated_at = ?
                     WHERE id = ?",
                )
                .bind(c.source)
                .bind(c.figure)
                .bind(c.description)
                .bind(&now)
                .bind(&id)
                .execute(&mut *tx)
                .await?;
                id
            }
            None => {
                let id = uuid::Uuid::new_v4().simple().to_string();
                sqlx::query(
                    "INSERT INTO campaigns (id, name, source, figure, description, created_at,
                         updated_at) VALUES (?, ?, ?, ?, ?, ?, ?)",
                )
                .bind(&id)
                .bind(c.name)
                .bind(c.source)
                .bind(c.figure)
                .bind(c.description)
                .bind(&now)
                .bind(&now)
                .execute(&mut *tx)
                .await?;
                id
            }
        };
        sqlx::query("DELETE FROM campaign_jobs WHERE campaign_id = ?")
            .bind(&id)
            .execute(&mut *tx)
            .await?;
        for (position, (entry, job_id, _)) in jobs.iter().enumerate() {
            sqlx::query(
                "INSERT INTO campaign_jobs (campaign_id, entry, position, job_id)
                 VALUES (?, ?, ?, ?)",
            )
            .bind(&id)
            .bind(entry)
            .bind(i64_of(position as u64, "position")?)
            .bind(job_id)
            .execute(&mut *tx)
            .await?;
        }
        let rows = sqlx::query(
            "SELECT entry, request, status FROM fixed_evaluations WHERE campaign_id = ?",
        )
        .bind(&id)
        .fetch_all(&mut *tx)
        .await?;
        let mut stored: HashMap<String, (String, String)> = HashMap::new();
        for r in rows {
            stored.insert(
                r.try_get("entry")?,
                (r.try_get("request")?, r.try_get("status")?),
            );
        }
        let entries: HashSet<&str> = c.fixed.iter().map(|(e, _)| *e).collect();
        for entry in stored.keys() {
            if !entries.contains(entry.as_str()) {
                sqlx::query("DELETE FROM fixed_evaluations WHERE campaign_id = ? AND entry = ?")
                    .bind(&id)
                    .bind(entry)
                    .execute(&mut *tx)
                    .await?;
            }
        }
        let mut to_run = Vec::new();
        for (position, (entry, request)) in c.fixed.iter().enumerate() {
            let position = i64_of(position as u64, "position")?;
            let keep = match stored.get(*entry) {
                Some((r, status)) => {
                    let status = FixedStatus::from_str(status)
                        .map_err(|e| corrupt(&format!("fixed_evaluations.status of {entry}"), e))?;
                    let keep = (c.keep_fixed)(r, status, request);
                    if keep && status == FixedStatus::Pending {
                        to_run.push(((*entry).to_owned(), (*request).to_owned()));
                    }
                    keep
                }
                None => false,
            };
            if keep {
                sqlx::query(
                    "UPDATE fixed_evaluations SET position = ? WHERE campaign_id = ? AND entry = ?",
                )
                .bind(position)
                .bind(&id)
                .bind(entry)
                .execute(&mut *tx)
                .await?;
                continue;
            }
            sqlx::query(
                "INSERT INTO fixed_evaluations (campaign_id, entry, position, request, status,
                     created_at, updated_at) VALUES (?, ?, ?, ?, 'pending', ?, ?)
                 ON CONFLICT (campaign_id, entry) DO UPDATE SET position = excluded.position,
                     request = excluded.request, status = 'pending', response = NULL,
                     worker = NULL, error = NULL, updated_at = excluded.updated_at",
            )
            .bind(&id)
            .bind(entry)
            .bind(position)
            .bind(request)
            .bind(&now)
            .bind(&now)
            .execute(&mut *tx)
            .await?;
            to_run.push(((*entry).to_owned(), (*request).to_owned()));
        }
        let row = sqlx::query("SELECT * FROM campaigns WHERE id = ?")
            .bind(&id)
            .fetch_one(&mut *tx)
            .await?;
        let campaign = Self::campaign_of(&row)?;
        tx.commit().await?;
        for (_, id, status) in &jobs {
            if status.is_some_and(c.resume_job) {
                self.changed(id);
            }
        }
        Ok(SavedCampaign {
            campaign,
            created,
            jobs,
            to_run,
        })
    }

    /// The campaign `id`, or [`Error::NotFound`] (404) naming it.
    pub async fn existing_campaign(&self, id: &str) -> Result<CampaignRecord> {
        self.campaign(id)
            .await?
            .ok_or_else(|| Error::NotFound(format!("no campaign {id}")))
    }

    /// The campaign `id`, if it exists.
    pub async fn campaign(&self, id: &str) -> Result<Option<CampaignRecord>> {
        let row = sqlx::query("SELECT * FROM campaigns WHERE id = ?")
            .bind(id)
            .fetch_optional(&self.pool)
            .await?;
        row.as_ref().map(Self::campaign_of).transpose()
    }

    /// The campaign named `name`, if it exists.
    pub async fn campaign_by_name(&self, name: &str) -> Result<Option<CampaignRecord>> {
        let row = sqlx::query("SELECT * FROM campaigns WHERE name = ?")
            .bind(name)
            .fetch_optional(&self.pool)
            .await?;
        row.as_ref().map(Self::campaign_of).transpose()
    }

    /// Every campaign, newest first.
    pub async fn campaigns(&self) -> Result<Vec<CampaignRecord>> {
        let rows = sqlx::query("SELECT * FROM campaigns ORDER BY created_at DESC, rowid DESC")
            .fetch_all(&self.pool)
            .await?;
        rows.iter().map(Self::campaign_of).collect()
    }

    /// One page of campaigns, newest first: names containing `name`, after (older than) the
    /// campaign `after` (which must exist), at most `limit`.
    pub async fn campaign_page(
        &self,
        name: Option<&str>,
        after: Option<&str>,
        limit: u32,
    ) -> Result<Vec<CampaignRecord>> {
        let rows = sqlx::query(
            "SELECT * FROM campaigns
             WHERE (?1 IS NULL OR instr(name, ?1) > 0)
               AND (?2 IS NULL OR (created_at, rowid) <
                    (SELECT created_at, rowid FROM campaigns WHERE id = ?2))
             ORDER BY created_at DESC, rowid DESC LIMIT ?3",
        )
        .bind(name)
        .bind(after)
        .bind(i64::from(limit))
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(Self::campaign_of).collect()
    }

    /// The `[[job]]` entries of campaigns `ids` in one statement: `(campaign id, entry,
    /// its job, the job's stored rows)`, in each campaign's file order.
    pub async fn campaign_entries(
        &self,
        ids: &[String],
    ) -> Result<Vec<(String, String, JobRecord, u64)>> {
        if ids.is_empty() {
            return Ok(Vec::new());
        }
        let marks = vec!["?"; ids.len()].join(", ");
        let sql = format!(
            "SELECT cj.campaign_id AS cj_campaign, cj.entry AS cj_entry, j.*,
                 (SELECT COUNT(*) FROM evaluations e WHERE e.job_id = j.id) AS cj_rows
             FROM campaign_jobs cj JOIN jobs j ON j.id = cj.job_id
             WHERE cj.campaign_id IN ({marks}) ORDER BY cj.campaign_id, cj.position"
        );
        let mut q = sqlx::query(&sql);
        for id in ids {
            q = q.bind(id);
        }
        let rows = q.fetch_all(&self.pool).await?;
        rows.iter()
            .map(|r| {
                Ok((
                    r.try_get("cj_campaign")?,
                    r.try_get("cj_entry")?,
                    Self::job_of(r)?,
                    u64_of(r.try_get("cj_rows")?, "count")?,
                ))
            })
            .collect()
    }

    /// The fixed evaluations of campaigns `ids` in one statement, in each one's file order.
    pub async fn fixed_of_campaigns(&self, ids: &[String]) -> Result<Vec<FixedRecord>> {
        if ids.is_empty() {
            return Ok(Vec::new());
        }
        let marks = vec!["?"; ids.len()].join(", ");
        let sql = format!(
            "SELECT * FROM fixed_evaluations WHERE campaign_id IN ({marks})
             ORDER BY campaign_id, position"
        );
        let mut q = sqlx::query(&sql);
        for id in ids {
            q = q.bind(id);
        }
        let rows = q.fetch_all(&self.pool).await?;
        rows.iter().map(Self::fixed_of).collect()
    }

    /// `(entry, job id)` of every `[[job]]` entry of the campaign, in file order.
    pub async fn campaign_jobs(&self, campaign_id: &str) -> Result<Vec<(String, String)>> {
        let rows = sqlx::query(
            "SELECT entry, job_id FROM campaign_jobs WHERE campaign_id = ? ORDER BY position",
        )
        .bind(campaign_id)
        .fetch_all(&self.pool)
        .await?;
        rows.iter()
            .map(|r| Ok((r.try_get("entry")?, r.try_get("job_id")?)))
            .collect()
    }

    /// Every fixed evaluation of the campaign, in file order.
    pub async fn fixed_evaluations(&self, campaign_id: &str) -> Result<Vec<FixedRecord>> {
        let rows =
            sqlx::query("SELECT * FROM fixed_evaluations WHERE campaign_id = ? ORDER BY position")
                .bind(campaign_id)
                .fetch_all(&self.pool)
                .await?;
        rows.iter().map(Self::fixed_of).collect()
    }

    pub(super) fn fixed_of(r: &SqliteRow) -> Result<FixedRecord> {
        let status: String = r.try_get("status")?;
        Ok(FixedRecord {
            campaign_id: r.try_get("campaign_id")?,
            entry: r.try_get("entry")?,
            request: r.try_get("request")?,
            status: FixedStatus::from_str(&status)
                .map_err(|e| corrupt("fixed_evaluations.status", e))?,
            response: r.try_get("response")?,
            worker: r.try_get("worker")?,
            error: r.try_get("error")?,
        })
    }

    /// Every pending fixed evaluation of every campaign (oldest campaign first, file order).
    pub async fn pending_fixed(&self) -> Result<Vec<FixedRecord>> {
        let rows = sqlx::query(
            "SELECT f.* FROM fixed_evaluations f JOIN campaigns c ON c.id = f.campaign_id
             WHERE f.status = 'pending' ORDER BY c.created_at, c.rowid, f.position",
        )
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(Self::fixed_of).collect()
    }

    /// Records the worker's answer to a pending fixed evaluation (`Ok((response JSON,
    /// worker))`) or why there is none (`Err`), in one statement, if the row is still
    /// pending with this request (a resubmission may have changed it meanwhile). Returns
    /// whether it was recorded.
    pub async fn finish_fixed(
        &self,
        campaign_id: &str,
        entry: &str,
        request: &str,
        outcome: std::result::Result<(&str, &str), &str>,
    ) -> Result<bool> {
        let _w = self.write.lock().await;
        let (status, response, worker, error) = match outcome {
            Ok((response, worker)) => (FixedStatus::Done, Some(response), Some(worker), None),
            Err(e) => (FixedStatus::Failed, None, None, Some(e)),
        };
        let done = sqlx::query(
            "UPDATE fixed_evaluations SET status = ?, response = ?, worker = ?, error = ?,
                 updated_at = ?
             WHERE campaign_id = ? AND entry = ? AND request = ? AND status = 'pending'",
        )
        .bind(status.as_str())
        .bind(response)
        .bind(worker)
        .bind(error)
        .bind(proto::timestamp::now())
        .bind(campaign_id)
        .bind(entry)
        .bind(request)
        .execute(&self.pool)
        .await?;
        Ok(done.rows_affected() == 1)
    }
}
