//! The `jobs` table: a job's record, its life-cycle transitions, its result, and the
//! summary of its evaluation rows its views are built from (`crate::jobs::view`).

use super::*;

/// Which jobs [`Store::job_page`] lists.
#[derive(Debug, Clone, Copy, Default)]
pub struct JobFilter<'a> {
    /// Only jobs in this status.
    pub status: Option<JobStatus>,
    /// Only jobs whose name contains this (case-sensitive).
    pub name: Option<&'a str>,
    /// Only jobs after (older than) this job, by id: the previous page's last.
    pub after: Option<&'a str>,
    /// At most this many.
    pub limit: u32,
}

/// [`Store::evaluation_summary`] of one job.
#[derive(Debug, Clone, PartialEq)]
pub struct EvaluationSummary {
    /// Rows stored.
    pub rows: u64,
    /// The newest row's `created_at`.
    pub last_created_at: Option<String>,
    /// The lowest finite value and its point.
    pub best: Option<Best>,
    /// A filter job's best row: `L` of every objective band (its `objective_energies`).
    pub best_energies: Option<Vec<f64>>,
}

/// A job as stored.
#[derive(Debug, Clone, PartialEq)]
pub struct JobRecord {
    /// Job id.
    pub id: String,
    /// Name (the id when the request had none).
    pub name: String,
    /// Canonical request JSON ([`crate::spec::JobSpec::canonical_json`]).
    pub spec: String,
    /// Experiment fingerprint.
    pub fingerprint: String,
    /// Life-cycle status.
    pub status: JobStatus,
    /// RFC 3339 creation time.
    pub created_at: String,
    /// RFC 3339 time of the last change.
    pub updated_at: String,
    /// `L(d = 1, b)` of every objective band once measured (a band job: one), exact.
    pub baseline: Option<Vec<f64>>,
    /// The result once succeeded.
    pub result: Option<JobResult>,
    /// Why it failed.
    pub error: Option<String>,
}

impl Store {
    /// Inserts a new job in status `queued`.
    pub async fn insert_job(
        &self,
        id: &str,
        name: &str,
        spec: &str,
        fingerprint: &str,
    ) -> Result<()> {
        let _w = self.write.lock().await;
        let mut conn = self.pool.acquire().await?;
        insert_job_in(&mut conn, id, name, spec, fingerprint).await
    }

    pub(super) fn job_of(row: &SqliteRow) -> Result<JobRecord> {
        let status: String = row.try_get("status")?;
        let status =
            JobStatus::from_str(&status).map_err(|e| corrupt("jobs.status", e.to_string()))?;
        let baseline = match row.try_get::<Option<Vec<u8>>, _>("baseline_bits")? {
            Some(b) => {
                let all = bits::decode(&b, "jobs.baseline_bits")?;
                if all.is_empty() {
                    return Err(corrupt("jobs.baseline_bits", "empty"));
                }
                Some(all)
            }
            None => None,
        };
        let result = match row.try_get::<Option<Vec<u8>>, _>("result_x")? {
            None => None,
            Some(x) => {
                let x = bits::decode(&x, "jobs.result_x")?;
                let fun: Vec<u8> = row
                    .try_get::<Option<Vec<u8>>, _>("result_fun")?
                    .ok_or_else(|| corrupt("jobs.result_fun", "missing"))?;
                let n = x.len();
                let blob = |column: &str| -> Result<Option<Vec<f64>>> {
                    row.try_get::<Option<Vec<u8>>, _>(column)?
                        .map(|b| bits::decode(&b, column))
                        .transpose()
                };
                // A Powell result has its direction set; an L-BFGS-B one its jac instead.
                let jac = blob("result_jac")?;
                let direc = match blob("result_direc")? {
                    Some(flat) if flat.len() == n * n => {
                        Some(flat.chunks(n.max(1)).map(<[f64]>::to_vec).collect())
                    }
                    Some(_) => return Err(corrupt("jobs.result_direc", "not n x n")),
                    None if jac.is_some() => None,
                    None => return Err(corrupt("jobs.result_direc", "missing")),
                };
                if jac.as_ref().is_some_and(|j| j.len() != n) {
                    return Err(corrupt("jobs.result_jac", "not one entry per unknown"));
                }
                Some(JobResult {
                    // Stored before densities were: the caller maps `x` (see
                    // `crate::jobs::view`).
                    densities: blob("result_densities")?.unwrap_or_default(),
                    fun: bits::decode_one(&fun, "jobs.result_fun")?,
                    nfev: u64_of(
                        row.try_get::<Option<i64>, _>("result_nfev")?.unwrap_or(0),
                        "jobs.result_nfev",
                    )?,
                    nit: u64_of(
                        row.try_get::<Option<i64>, _>("result_nit")?.unwrap_or(0),
                        "jobs.result_nit",
                    )?,
                    status: i32::try_from(
                        row.try_get::<Option<i64>, _>("result_status")?.unwrap_or(0),
                    )
                    .map_err(|e| corrupt("jobs.result_status", e))?,
                    message: row
                        .try_get::<Option<String>, _>("result_message")?
                        .unwrap_or_default(),
                    direc,
                    jac,
                    njev: row
                        .try_get::<Option<i64>, _>("result_njev")?
                        .map(|v| u64_of(v, "jobs.result_njev"))
                        .transpose()?,
                    phases: row
                        .try_get::<Option<String>, _>("result_phases")?
                        .map(|p| serde_json::from_str(&p))
                        .transpose()
                        .map_err(|e| corrupt("jobs.result_phases", e))?,
                    terms: row
                        .try_get::<Option<String>, _>("result_terms")?
                        .map(|p| serde_json::from_str(&p))
                        .transpose()
                        .map_err(|e| corrupt("jobs.result_terms", e))?,
                    x,
                })
            }
        };
        Ok(JobRecord {
            id: row.try_get("id")?,
            name: row.try_get("name")?,
            spec: row.try_get("spec")?,
            fingerprint: row.try_get("fingerprint")?,
            status,
            created_at: row.try_get("created_at")?,
            updated_at: row.try_get("updated_at")?,
            baseline,
            result,
            error: row.try_get("error")?,
        })
    }

    /// The job `id`, or [`Error::NotFound`] (404) naming it.
    pub async fn existing_job(&self, id: &str) -> Result<JobRecord> {
        self.job(id)
            .await?
            .ok_or_else(|| Error::NotFound(format!("no job {id}")))
    }

    /// The job `id`, if it exists.
    pub async fn job(&self, id: &str) -> Result<Option<JobRecord>> {
        let row = sqlx::query("SELECT * FROM jobs WHERE id = ?")
            .bind(id)
            .fetch_optional(&self.pool)
            .await?;
        row.as_ref().map(Self::job_of).transpose()
    }

    /// Every job, newest first.
    pub async fn jobs(&self) -> Result<Vec<JobRecord>> {
        let rows = sqlx::query("SELECT * FROM jobs ORDER BY created_at DESC, rowid DESC")
            .fetch_all(&self.pool)
            .await?;
        rows.iter().map(Self::job_of).collect()
    }

    /// One page of jobs, newest first, each with the summary of its rows, in one statement
    /// (the rows' counts and best are read for the page's jobs only, by the primary key).
    /// `filter.after`: the id of the last job of the previous page; it must exist.
    pub async fn job_page(
        &self,
        filter: &JobFilter<'_>,
    ) -> Result<Vec<(JobRecord, EvaluationSummary)>> {
        let rows = sqlx::query(
            "WITH page AS (
                 SELECT rowid AS r, * FROM jobs
                 WHERE (?1 IS NULL OR status = ?1)
                   AND (?2 IS NULL OR instr(name, ?2) > 0)
                   AND (?3 IS NULL OR (created_at, rowid) <
                        (SELECT created_at, rowid FROM jobs WHERE id = ?3))
                 ORDER BY created_at DESC, rowid DESC LIMIT ?4)
             SELECT page.*,
                 (SELECT COUNT(*) FROM evaluations e WHERE e.job_id = page.id) AS summary_rows,
                 (SELECT MAX(created_at) FROM evaluations e WHERE e.job_id = page.id)
                     AS summary_last,
                 b.x AS best_x, b.densities AS best_densities, b.value_bits AS best_value,
                 b.objective_energies AS best_energies
             FROM page LEFT JOIN evaluations b ON b.job_id = page.id AND b.seq = (
                 SELECT seq FROM evaluations e WHERE e.job_id = page.id AND e.value IS NOT NULL
                 ORDER BY e.value ASC, e.seq ASC LIMIT 1)
             ORDER BY page.created_at DESC, page.r DESC",
        )
        .bind(filter.status.map(|s| s.as_str()))
        .bind(filter.name)
        .bind(filter.after)
        .bind(i64::from(filter.limit))
        .fetch_all(&self.pool)
        .await?;
        rows.iter()
            .map(|r| {
                let best = match r.try_get::<Option<Vec<u8>>, _>("best_value")? {
                    None => None,
                    Some(v) => Some(Best {
                        fun: bits::decode_one(&v, "value_bits")?,
                        x: bits::decode(&r.try_get::<Vec<u8>, _>("best_x")?, "evaluations.x")?,
                        densities: bits::decode(
                            &r.try_get::<Vec<u8>, _>("best_densities")?,
                            "evaluations.densities",
                        )?,
                        terms: None,
                    }),
                };
                let summary = EvaluationSummary {
                    rows: u64_of(r.try_get("summary_rows")?, "count")?,
                    last_created_at: r.try_get("summary_last")?,
                    best,
                    best_energies: r
                        .try_get::<Option<Vec<u8>>, _>("best_energies")?
                        .map(|b| bits::decode(&b, "evaluations.objective_energies"))
                        .transpose()?,
                };
                Ok((Self::job_of(r)?, summary))
            })
            .collect()
    }

    /// Ids of jobs in any of `statuses`, oldest first.
    pub async fn job_ids_with_status(&self, statuses: &[JobStatus]) -> Result<Vec<String>> {
        let rows = sqlx::query("SELECT id, status FROM jobs ORDER BY created_at, rowid")
            .fetch_all(&self.pool)
            .await?;
        let mut out = Vec::new();
        for r in rows {
            let s: String = r.try_get("status")?;
            if statuses.iter().any(|st| st.as_str() == s) {
                out.push(r.try_get("id")?);
            }
        }
        Ok(out)
    }

    /// The newest job whose canonical spec is exactly `spec`.
    pub async fn job_by_spec(&self, spec: &str) -> Result<Option<JobRecord>> {
        let row = sqlx::query("SELECT * FROM jobs WHERE spec = ? ORDER BY created_at DESC LIMIT 1")
            .bind(spec)
            .fetch_optional(&self.pool)
            .await?;
        row.as_ref().map(Self::job_of).transpose()
    }

    /// Moves job `id` to `to` if its status is one of `from`; `error` replaces the stored
    /// error (cleared with `None`). Returns whether it moved.
    pub async fn transition(
        &self,
        id: &str,
        from: &[JobStatus],
        to: JobStatus,
        error: Option<&str>,
    ) -> Result<bool> {
        let _w = self.write.lock().await;
        let mut tx = self.pool.begin().await?;
        let moved = transition_in(&mut tx, id, from, to, error).await?;
        tx.commit().await?;
        if moved {
            self.changed(id);
        }
        Ok(moved)
    }

    /// Records a finished search (status `succeeded`) if the job is still `running`.
    pub async fn finish(&self, id: &str, r: &JobResult) -> Result<bool> {
        let _w = self.write.lock().await;
        let direc: Option<Vec<f64>> = r
            .direc
            .as_ref()
            .map(|d| d.iter().flatten().copied().collect());
        let phases = r
            .phases
            .as_ref()
            .map(serde_json::to_string)
            .transpose()
            .map_err(|e| Error::Internal(format!("result.phases: {e}")))?;
        let terms = r
            .terms
            .as_ref()
            .map(serde_json::to_string)
            .transpose()
            .map_err(|e| Error::Internal(format!("result.terms: {e}")))?;
        let done = sqlx::query(
            "UPDATE jobs SET status = 'succeeded', updated_at = ?, error = NULL,
                result_x = ?, result_fun = ?, result_nfev = ?, result_nit = ?,
                result_status = ?, result_message = ?, result_direc = ?, result_phases = ?,
                result_densities = ?, result_jac = ?, result_njev = ?, result_terms = ?
             WHERE id = ? AND status = 'running'",
        )
        .bind(proto::timestamp::now())
        .bind(bits::encode(&r.x))
        .bind(bits::encode(&[r.fun]))
        .bind(i64_of(r.nfev, "nfev")?)
        .bind(i64_of(r.nit, "nit")?)
        .bind(i64::from(r.status))
        .bind(&r.message)
        .bind(direc.as_deref().map(bits::encode))
        .bind(phases)
        .bind(bits::encode(&r.densities))
        .bind(r.jac.as_deref().map(bits::encode))
        .bind(r.njev.map(|n| i64_of(n, "njev")).transpose()?)
        .bind(terms)
        .bind(id)
        .execute(&self.pool)
        .await?;
        if done.rows_affected() == 1 {
            self.changed(id);
        }
        Ok(done.rows_affected() == 1)
    }

    /// What a job's evaluation rows say about it: how many, the newest `created_at`, and
    /// the row with the lowest finite value (ties: the first stored).
    pub async fn evaluation_summary(&self, job_id: &str) -> Result<EvaluationSummary> {
        let (rows, last): (i64, Option<String>) =
            sqlx::query_as("SELECT COUNT(*), MAX(created_at) FROM evaluations WHERE job_id = ?")
                .bind(job_id)
                .fetch_one(&self.pool)
                .await?;
        let best_row = sqlx::query(
            "SELECT x, densities, value_bits, objective_energies FROM evaluations
             WHERE job_id = ? AND value IS NOT NULL ORDER BY value ASC, seq ASC LIMIT 1",
        )
        .bind(job_id)
        .fetch_optional(&self.pool)
        .await?;
        let best_energies = match &best_row {
            None => None,
            Some(r) => r
                .try_get::<Option<Vec<u8>>, _>("objective_energies")?
                .map(|b| bits::decode(&b, "evaluations.objective_energies"))
                .transpose()?,
        };
        let best = match best_row {
            None => None,
            Some(r) => Some(Best {
                fun: bits::decode_one(&r.try_get::<Vec<u8>, _>("value_bits")?, "value_bits")?,
                x: bits::decode(&r.try_get::<Vec<u8>, _>("x")?, "evaluations.x")?,
                densities: bits::decode(
                    &r.try_get::<Vec<u8>, _>("densities")?,
                    "evaluations.densities",
                )?,
                terms: None,
            }),
        };
        Ok(EvaluationSummary {
            rows: u64_of(rows, "count")?,
            last_created_at: last,
            best,
            best_energies,
        })
    }

    /// Number of jobs per status (every status present, 0 included).
    pub async fn job_counts(&self) -> Result<Vec<(JobStatus, u64)>> {
        let rows = sqlx::query("SELECT status, COUNT(*) AS n FROM jobs GROUP BY status")
            .fetch_all(&self.pool)
            .await?;
        let mut out: Vec<(JobStatus, u64)> = JobStatus::ALL.iter().map(|s| (*s, 0)).collect();
        for r in rows {
            let s: String = r.try_get("status")?;
            let n: i64 = r.try_get("n")?;
            if let Some(e) = out.iter_mut().find(|(st, _)| st.as_str() == s) {
                e.1 = u64_of(n, "count")?;
            }
        }
        Ok(out)
    }
}

/// Inserts a new job in status `queued` on `conn` (the caller holds the write lock).
pub(super) async fn insert_job_in(
    conn: &mut SqliteConnection,
    id: &str,
    name: &str,
    spec: &str,
    fingerprint: &str,
) -> Result<()> {
    let now = proto::timestamp::now();
    sqlx::query(
        "INSERT INTO jobs (id, name, spec, fingerprint, status, created_at, updated_at)
         VALUES (?, ?, ?, ?, 'queued', ?, ?)",
    )
    .bind(id)
    .bind(name)
    .bind(spec)
    .bind(fingerprint)
    .bind(&now)
    .bind(&now)
    .execute(&mut *conn)
    .await?;
    Ok(())
}

/// [`Store::transition`] on `conn` (the caller holds the write lock, commits and sends the
/// change): whether job `id` moved.
pub(super) async fn transition_in(
    conn: &mut SqliteConnection,
    id: &str,
    from: &[JobStatus],
    to: JobStatus,
    error: Option<&str>,
) -> Result<bool> {
    let current: Option<String> = sqlx::query_scalar("SELECT status FROM jobs WHERE id = ?")
        .bind(id)
        .fetch_optional(&mut *conn)
        .await?;
    let Some(current) = current else {
        return Ok(false);
    };
    if !from.iter().any(|s| s.as_str() == current) {
        return Ok(false);
    }
    let clear_result = matches!(to, JobStatus::Queued);
    sqlx::query(
        "UPDATE jobs SET status = ?1, error = ?2, updated_at = ?3,
            result_x = CASE WHEN ?4 THEN NULL ELSE result_x END,
            result_fun = CASE WHEN ?4 THEN NULL ELSE result_fun END,
            result_direc = CASE WHEN ?4 THEN NULL ELSE result_direc END,
            result_phases = CASE WHEN ?4 THEN NULL ELSE result_phases END,
            result_densities = CASE WHEN ?4 THEN NULL ELSE result_densities END,
            result_jac = CASE WHEN ?4 THEN NULL ELSE result_jac END,
            result_njev = CASE WHEN ?4 THEN NULL ELSE result_njev END,
            result_terms = CASE WHEN ?4 THEN NULL ELSE result_terms END
         WHERE id = ?5",
    )
    .bind(to.as_str())
    .bind(error)
    .bind(proto::timestamp::now())
    .bind(clear_result)
    .bind(id)
    .execute(&mut *conn)
    .await?;
    Ok(true)
}
