//! The durable state: SQLite through sqlx, schema in the root `migrations/` (embedded,
//! applied by [`Store::open`]), WAL journal, foreign keys on.
//!
//! Invariant: only this module speaks SQL. Every number a resumed search depends on is read
//! back from exact bits ([`crate::bits`]); the REAL columns are readable copies.
//!
//! Writes go through one in-process lock (`write`), so the coordinator's own connections
//! never race for SQLite's write lock (no `SQLITE_BUSY` on upgrading a read transaction);
//! readers are never blocked (WAL). One coordinator process per database file.

use std::collections::{HashMap, HashSet};
use std::path::Path;
use std::str::FromStr;
use std::sync::Arc;
use std::time::Duration;

use proto::{Best, EvaluationRow, EvaluationSource, FixedStatus, Job, JobResult, JobStatus, Phase};
use sqlx::sqlite::{
    SqliteConnectOptions, SqliteJournalMode, SqlitePool, SqlitePoolOptions, SqliteRow,
    SqliteSynchronous,
};
use sqlx::Row;

use crate::bits;
use crate::error::{Error, Result};
use crate::spec::{band_values, same_band};

/// The migrations of the root `migrations/` folder, embedded at compile time.
pub static MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("../migrations");

/// Largest page of `GET /v1/jobs/{id}/evaluations`.
pub const MAX_PAGE: u32 = 10_000;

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
    /// `L(d = 1, band)` once measured, exact.
    pub baseline: Option<f64>,
    /// The result once succeeded.
    pub result: Option<JobResult>,
    /// Why it failed.
    pub error: Option<String>,
}

/// A stored evaluation as a replay needs it: the point asked for and the value given.
#[derive(Debug, Clone, PartialEq)]
pub struct Replayed {
    /// Position in the job's rows.
    pub seq: u64,
    /// The search that asked for it.
    pub phase: Phase,
    /// Which of the phase's searches.
    pub start: u64,
    /// Its position in that search's sequence.
    pub step: u64,
    /// The unknowns, exact.
    pub x: Vec<f64>,
    /// The value the search was given, exact (NaN included).
    pub value: f64,
}

/// One simulated density vector of one experiment: its band energies.
#[derive(Debug, Clone, PartialEq)]
pub struct Simulation {
    /// Every band asked for so far with its `L`.
    pub bands: Vec<(proto::Band, f64)>,
    /// The worker's time step, s.
    pub time_step: f64,
    /// Its step count.
    pub steps: u64,
    /// Its `elapsed_s`.
    pub elapsed_s: f64,
    /// The worker that simulated it.
    pub worker: String,
}

impl Simulation {
    /// `L` for `band` (matched bit for bit), if it was asked for.
    pub fn energy(&self, band: &proto::Band) -> Option<f64> {
        self.bands
            .iter()
            .find(|(b, _)| same_band(b, band))
            .map(|(_, e)| *e)
    }

    /// Adds the bands of `other` this one lacks.
    fn merge(&mut self, other: &Simulation) {
        for (b, e) in &other.bands {
            if self.energy(b).is_none() {
                self.bands.push((*b, *e));
            }
        }
    }

    fn bands_blob(&self) -> Vec<u8> {
        let flat: Vec<f64> = self
            .bands
            .iter()
            .flat_map(|(b, e)| {
                let [a, c, d, f] = band_values(b);
                [a, c, d, f, *e]
            })
            .collect();
        bits::encode(&flat)
    }

    fn bands_from_blob(blob: &[u8]) -> Result<Vec<(proto::Band, f64)>> {
        let flat = bits::decode(blob, "simulations.bands")?;
        if !flat.chunks_exact(5).remainder().is_empty() {
            return Err(Error::Corrupt(
                "simulations.bands: not a whole number of bands".into(),
            ));
        }
        Ok(flat
            .chunks_exact(5)
            .map(|c| {
                (
                    proto::Band {
                        omega: [c[0], c[1]],
                        mu_over_pi: [c[2], c[3]],
                    },
                    c[4],
                )
            })
            .collect())
    }
}

/// Readable JSON of band energies: `[{"band": {...}, "energy": L}, ...]`.
pub fn bands_json(bands: &[(proto::Band, f64)]) -> String {
    let v: Vec<serde_json::Value> = bands
        .iter()
        .map(|(b, e)| serde_json::json!({"band": b, "energy": bits::readable(*e)}))
        .collect();
    serde_json::Value::Array(v).to_string()
}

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
    /// `(entry, job id)` of every `[[job]]` entry, in file order.
    pub jobs: Vec<(&'a str, &'a str)>,
    /// `(entry, request JSON)` of every `[[fixed]]` entry, in file order.
    pub fixed: Vec<(&'a str, &'a str)>,
}

/// What [`Store::save_campaign`] did.
#[derive(Debug, Clone)]
pub struct SavedCampaign {
    /// The campaign as stored now.
    pub campaign: CampaignRecord,
    /// Whether its name was new.
    pub created: bool,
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

/// A new evaluation row.
#[derive(Debug, Clone)]
pub struct NewEvaluation {
    /// The job (its `seq` is given by [`Store::record`]).
    pub job_id: String,
    /// The search that asked for it.
    pub phase: Phase,
    /// Which of the phase's searches.
    pub start: u64,
    /// Its position in that search's sequence.
    pub step: u64,
    /// Unknowns.
    pub x: Vec<f64>,
    /// `d(X)`.
    pub densities: Vec<f64>,
    /// Every band's energy (empty when the simulation failed).
    pub bands: Vec<(proto::Band, f64)>,
    /// `L` for the job's band; NaN when the simulation failed.
    pub band_energy: f64,
    /// The normalised value given to the search.
    pub value: f64,
    /// Worker or cache.
    pub source: EvaluationSource,
    /// The worker's URL for a worker evaluation.
    pub worker: Option<String>,
    /// The worker's `elapsed_s`, 0 for a cache hit.
    pub elapsed_s: f64,
    /// The worker's time step.
    pub time_step: Option<f64>,
    /// The worker's step count.
    pub steps: Option<u64>,
    /// The worker's `simulation_failed` message, or why nothing was simulated.
    pub failure: Option<String>,
}

/// A worker known to the store.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StoredWorker {
    /// Base URL.
    pub url: String,
    /// Slots.
    pub slots: u32,
    /// From `--worker` (health-checked) rather than registration.
    pub is_static: bool,
    /// Last registration or start.
    pub last_seen: String,
}

/// An evaluation row waiting for the next group commit ([`Store::record`]).
#[derive(Debug)]
struct PendingRow {
    row: NewEvaluation,
    simulation: Option<(String, Simulation)>,
    baseline: Option<f64>,
    reply: tokio::sync::oneshot::Sender<Result<u64>>,
}

fn lock_vec<T>(m: &std::sync::Mutex<Vec<T>>) -> std::sync::MutexGuard<'_, Vec<T>> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// The store: a pool of SQLite connections.
#[derive(Debug, Clone)]
pub struct Store {
    pool: SqlitePool,
    write: Arc<tokio::sync::Mutex<()>>,
    /// Rows waiting for the write lock, committed together by whoever gets it first.
    pending: Arc<std::sync::Mutex<Vec<PendingRow>>>,
    /// Per experiment fingerprint (loaded on first use), the density keys the simulation
    /// cache holds: a miss, the common case of a search, costs no query.
    known: Arc<std::sync::Mutex<HashMap<String, HashSet<Vec<u8>>>>>,
}

fn corrupt(what: &str, e: impl std::fmt::Display) -> Error {
    Error::Corrupt(format!("{what}: {e}"))
}

fn u64_of(v: i64, what: &str) -> Result<u64> {
    u64::try_from(v).map_err(|_| corrupt(what, format!("negative value {v}")))
}

fn i64_of(v: u64, what: &str) -> Result<i64> {
    i64::try_from(v).map_err(|_| Error::Internal(format!("{what}: {v} exceeds SQLite's i64")))
}

fn source_name(s: EvaluationSource) -> &'static str {
    match s {
        EvaluationSource::Worker => "worker",
        EvaluationSource::Cache => "cache",
    }
}

fn source_of(s: &str) -> Result<EvaluationSource> {
    match s {
        "worker" => Ok(EvaluationSource::Worker),
        "cache" => Ok(EvaluationSource::Cache),
        other => Err(corrupt("evaluations.source", other)),
    }
}

fn phase_of(s: &str) -> Result<Phase> {
    Phase::from_str(s).map_err(|e| corrupt("evaluations.phase", e))
}

fn json_floats(v: &[f64]) -> String {
    let r: Vec<Option<f64>> = v.iter().map(|&x| bits::readable(x)).collect();
    serde_json::to_string(&r).unwrap_or_else(|_| "[]".to_owned())
}

impl Store {
    /// Opens (creating if needed) the database at `path` and applies the migrations.
    /// `synchronous_full`: fsync every commit (survives power loss), else WAL's `NORMAL`
    /// (a commit survives a killed process; a power loss may drop the last commits, never
    /// corrupting the file, and a resume simulates those points again, to the same bits).
    pub async fn open(path: &Path, synchronous_full: bool) -> Result<Store> {
        let options = SqliteConnectOptions::new()
            .filename(path)
            .create_if_missing(true)
            .journal_mode(SqliteJournalMode::Wal)
            .synchronous(if synchronous_full {
                SqliteSynchronous::Full
            } else {
                SqliteSynchronous::Normal
            })
            .foreign_keys(true)
            .busy_timeout(Duration::from_secs(10));
        let pool = SqlitePoolOptions::new()
            .max_connections(4)
            .connect_with(options)
            .await?;
        MIGRATOR.run(&pool).await?;
        Ok(Store {
            pool,
            write: Arc::new(tokio::sync::Mutex::new(())),
            pending: Arc::default(),
            known: Arc::default(),
        })
    }

    /// Closes every connection.
    pub async fn close(&self) {
        self.pool.close().await;
    }

    // ----- jobs -----

    /// Inserts a new job in status `queued`.
    pub async fn insert_job(
        &self,
        id: &str,
        name: &str,
        spec: &str,
        fingerprint: &str,
    ) -> Result<()> {
        let _w = self.write.lock().await;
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
        .execute(&self.pool)
        .await?;
        Ok(())
    }

    fn job_of(row: &SqliteRow) -> Result<JobRecord> {
        let status: String = row.try_get("status")?;
        let status =
            JobStatus::from_str(&status).map_err(|e| corrupt("jobs.status", e.to_string()))?;
        let baseline = match row.try_get::<Option<Vec<u8>>, _>("baseline_bits")? {
            Some(b) => Some(bits::decode_one(&b, "jobs.baseline_bits")?),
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
                let direc_flat = bits::decode(
                    &row.try_get::<Option<Vec<u8>>, _>("result_direc")?
                        .unwrap_or_default(),
                    "jobs.result_direc",
                )?;
                if direc_flat.len() != n * n {
                    return Err(corrupt("jobs.result_direc", "not n x n"));
                }
                Some(JobResult {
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
                    direc: direc_flat.chunks(n.max(1)).map(<[f64]>::to_vec).collect(),
                    phases: row
                        .try_get::<Option<String>, _>("result_phases")?
                        .map(|p| serde_json::from_str(&p))
                        .transpose()
                        .map_err(|e| corrupt("jobs.result_phases", e))?,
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
        let current: Option<String> = sqlx::query_scalar("SELECT status FROM jobs WHERE id = ?")
            .bind(id)
            .fetch_optional(&mut *tx)
            .await?;
        let Some(current) = current else {
            return Ok(false);
        };
        if !from.iter().any(|s| s.as_str() == current) {
            return Ok(false);
        }
        let clear_result = matches!(to, JobStatus::Queued);
        sqlx::query(
            "UPDATE jobs SET status = ?, error = ?, updated_at = ?,
                result_x = CASE WHEN ? THEN NULL ELSE result_x END,
                result_fun = CASE WHEN ? THEN NULL ELSE result_fun END,
                result_direc = CASE WHEN ? THEN NULL ELSE result_direc END,
                result_phases = CASE WHEN ? THEN NULL ELSE result_phases END
             WHERE id = ?",
        )
        .bind(to.as_str())
        .bind(error)
        .bind(proto::timestamp::now())
        .bind(clear_result)
        .bind(clear_result)
        .bind(clear_result)
        .bind(clear_result)
        .bind(id)
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(true)
    }

    /// Records a finished search (status `succeeded`) if the job is still `running`.
    pub async fn finish(&self, id: &str, r: &JobResult) -> Result<bool> {
        let _w = self.write.lock().await;
        let direc: Vec<f64> = r.direc.iter().flatten().copied().collect();
        let phases = r
            .phases
            .as_ref()
            .map(serde_json::to_string)
            .transpose()
            .map_err(|e| Error::Internal(format!("result.phases: {e}")))?;
        let done = sqlx::query(
            "UPDATE jobs SET status = 'succeeded', updated_at = ?, error = NULL,
                result_x = ?, result_fun = ?, result_nfev = ?, result_nit = ?,
                result_status = ?, result_message = ?, result_direc = ?, result_phases = ?
             WHERE id = ? AND status = 'running'",
        )
        .bind(proto::timestamp::now())
        .bind(bits::encode(&r.x))
        .bind(bits::encode(&[r.fun]))
        .bind(i64_of(r.nfev, "nfev")?)
        .bind(i64_of(r.nit, "nit")?)
        .bind(i64::from(r.status))
        .bind(&r.message)
        .bind(bits::encode(&direc))
        .bind(phases)
        .bind(id)
        .execute(&self.pool)
        .await?;
        Ok(done.rows_affected() == 1)
    }

    /// The API view of a job: counts and the best point from its evaluations.
    pub async fn job_view(&self, job: &JobRecord) -> Result<Job> {
        let (nfev, last): (i64, Option<String>) =
            sqlx::query_as("SELECT COUNT(*), MAX(created_at) FROM evaluations WHERE job_id = ?")
                .bind(&job.id)
                .fetch_one(&self.pool)
                .await?;
        let best_row = sqlx::query(
            "SELECT x, densities, value_bits FROM evaluations
             WHERE job_id = ? AND value IS NOT NULL ORDER BY value ASC, seq ASC LIMIT 1",
        )
        .bind(&job.id)
        .fetch_optional(&self.pool)
        .await?;
        let best = match best_row {
            None => None,
            Some(r) => Some(Best {
                fun: bits::decode_one(&r.try_get::<Vec<u8>, _>("value_bits")?, "value_bits")?,
                x: bits::decode(&r.try_get::<Vec<u8>, _>("x")?, "evaluations.x")?,
                densities: bits::decode(
                    &r.try_get::<Vec<u8>, _>("densities")?,
                    "evaluations.densities",
                )?,
            }),
        };
        let (nfev, nit) = match &job.result {
            Some(r) => (r.nfev, r.nit),
            None => (u64_of(nfev, "count")?, 0),
        };
        Ok(Job {
            id: job.id.clone(),
            name: job.name.clone(),
            status: job.status,
            created_at: job.created_at.clone(),
            // Evaluation rows do not touch the job row; the newest of both is the last change.
            updated_at: match last {
                Some(l) if l > job.updated_at => l,
                _ => job.updated_at.clone(),
            },
            nfev,
            nit,
            baseline: job.baseline,
            best,
            result: job.result.clone(),
            error: job.error.clone(),
            progress: None,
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

    // ----- evaluations -----

    /// The job's stored evaluations in order, for a replay.
    pub async fn replay(&self, job_id: &str) -> Result<Vec<Replayed>> {
        let rows = sqlx::query(
            "SELECT seq, phase, start, step, x, value_bits FROM evaluations
             WHERE job_id = ? ORDER BY seq",
        )
        .bind(job_id)
        .fetch_all(&self.pool)
        .await?;
        let mut out = Vec::with_capacity(rows.len());
        for (i, r) in rows.iter().enumerate() {
            let seq = u64_of(r.try_get("seq")?, "evaluations.seq")?;
            if seq != i as u64 {
                return Err(corrupt(
                    "evaluations.seq",
                    format!("job {job_id} has a gap before seq {seq}"),
                ));
            }
            out.push(Replayed {
                seq,
                phase: phase_of(&r.try_get::<String, _>("phase")?)?,
                start: u64_of(r.try_get("start")?, "evaluations.start")?,
                step: u64_of(r.try_get("step")?, "evaluations.step")?,
                x: bits::decode(&r.try_get::<Vec<u8>, _>("x")?, "evaluations.x")?,
                value: bits::decode_one(&r.try_get::<Vec<u8>, _>("value_bits")?, "value_bits")?,
            });
        }
        Ok(out)
    }

    /// Stores one evaluation, the simulation it came from (merged into the shared cache when
    /// `simulation` is given) and, when `baseline` is given, the job's baseline, committed
    /// before this returns. Returns the row's `seq`: the job's next, taken inside the
    /// transaction under the write lock, so rows are numbered in commit order without gaps
    /// and a reader paging with `after` never skips one committed later.
    ///
    /// Group commit: rows recorded while another commit runs wait for the write lock
    /// together, and the first of them to get it commits them all in one transaction (one
    /// fsync); each caller returns once the transaction holding its row has committed.
    /// A failed transaction fails every row of it (none is stored).
    pub async fn record(
        &self,
        e: &NewEvaluation,
        simulation: Option<(&str, &Simulation)>,
        baseline: Option<f64>,
    ) -> Result<u64> {
        let (tx, rx) = tokio::sync::oneshot::channel();
        lock_vec(&self.pending).push(PendingRow {
            row: e.clone(),
            simulation: simulation.map(|(f, s)| (f.to_owned(), s.clone())),
            baseline,
            reply: tx,
        });
        // The commit runs in a task of its own: a caller that goes away (a cancelled
        // search) must not abort a transaction holding other callers' rows. Its own row
        // may then still be committed, which a resumed search replays like any other.
        let store = self.clone();
        tokio::spawn(async move {
            let _w = store.write.lock().await;
            let batch = std::mem::take(&mut *lock_vec(&store.pending));
            if !batch.is_empty() {
                store.commit_rows(batch).await;
            }
        });
        rx.await
            .unwrap_or_else(|_| Err(Error::Internal("store: the commit went away".into())))
    }

    /// Commits `batch` in one transaction and answers every row (under the write lock).
    async fn commit_rows(&self, batch: Vec<PendingRow>) {
        match self.insert_rows(&batch).await {
            Ok(seqs) => {
                for (p, seq) in batch.into_iter().zip(seqs) {
                    if let Some((fingerprint, _)) = &p.simulation {
                        self.remember(fingerprint, &p.row.densities);
                    }
                    let _ = p.reply.send(Ok(seq));
                }
            }
            Err(e) => {
                let n = batch.len();
                for p in batch {
                    let _ = p.reply.send(Err(Error::Internal(format!(
                        "store: the commit of a batch of {n} rows failed: {e}"
                    ))));
                }
            }
        }
    }

    async fn insert_rows(&self, batch: &[PendingRow]) -> Result<Vec<u64>> {
        let now = proto::timestamp::now();
        let mut tx = self.pool.begin().await?;
        let mut seqs = Vec::with_capacity(batch.len());
        for p in batch {
            seqs.push(
                Self::insert_row(&mut tx, &p.row, p.simulation.as_ref(), p.baseline, &now).await?,
            );
        }
        tx.commit().await?;
        Ok(seqs)
    }

    async fn insert_row(
        tx: &mut sqlx::Transaction<'_, sqlx::Sqlite>,
        e: &NewEvaluation,
        simulation: Option<&(String, Simulation)>,
        baseline: Option<f64>,
        now: &str,
    ) -> Result<u64> {
        let seq: i64 = sqlx::query_scalar(
            "SELECT COALESCE(MAX(seq) + 1, 0) FROM evaluations WHERE job_id = ?",
        )
        .bind(&e.job_id)
        .fetch_one(&mut **tx)
        .await?;
        if let Some((fingerprint, sim)) = simulation {
            Self::upsert_simulation(tx, fingerprint, &e.densities, sim, now).await?;
        }
        if let Some(b) = baseline {
            sqlx::query(
                "UPDATE jobs SET baseline_bits = ?, baseline = ?, baseline_source = ?,
                     updated_at = ? WHERE id = ?",
            )
            .bind(bits::encode(&[b]))
            .bind(bits::readable(b))
            .bind(source_name(e.source))
            .bind(now)
            .bind(&e.job_id)
            .execute(&mut **tx)
            .await?;
        }
        sqlx::query(
            "INSERT INTO evaluations (job_id, seq, phase, start, step, x, x_json, densities,
                 densities_json, band_energy, band_energies, value_bits, value, source, worker,
                 elapsed_s, time_step, steps, failure, created_at)
             VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
        )
        .bind(&e.job_id)
        .bind(seq)
        .bind(e.phase.as_str())
        .bind(i64_of(e.start, "start")?)
        .bind(i64_of(e.step, "step")?)
        .bind(bits::encode(&e.x))
        .bind(json_floats(&e.x))
        .bind(bits::encode(&e.densities))
        .bind(json_floats(&e.densities))
        .bind(bits::readable(e.band_energy))
        .bind((!e.bands.is_empty()).then(|| bands_json(&e.bands)))
        .bind(bits::encode(&[e.value]))
        .bind(bits::readable(e.value))
        .bind(source_name(e.source))
        .bind(&e.worker)
        .bind(e.elapsed_s)
        .bind(e.time_step)
        .bind(e.steps.map(|s| i64_of(s, "steps")).transpose()?)
        .bind(&e.failure)
        .bind(now)
        .execute(&mut **tx)
        .await?;
        u64_of(seq, "evaluations.seq")
    }

    /// Merges `sim` into the shared cache entry of `(fingerprint, densities)`.
    async fn upsert_simulation(
        tx: &mut sqlx::Transaction<'_, sqlx::Sqlite>,
        fingerprint: &str,
        densities: &[f64],
        sim: &Simulation,
        now: &str,
    ) -> Result<()> {
        let key = bits::encode(densities);
        // Common case: a new point.
        let inserted = sqlx::query(
            "INSERT INTO simulations (fingerprint, densities, bands, bands_json, time_step,
                 steps, elapsed_s, worker, created_at, updated_at)
             VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)
             ON CONFLICT (fingerprint, densities) DO NOTHING",
        )
        .bind(fingerprint)
        .bind(&key)
        .bind(sim.bands_blob())
        .bind(bands_json(&sim.bands))
        .bind(sim.time_step)
        .bind(i64_of(sim.steps, "steps")?)
        .bind(sim.elapsed_s)
        .bind(&sim.worker)
        .bind(now)
        .bind(now)
        .execute(&mut **tx)
        .await?;
        if inserted.rows_affected() == 1 {
            return Ok(());
        }
        // The point was simulated before for other bands: add the new ones.
        let r =
            sqlx::query("SELECT bands FROM simulations WHERE fingerprint = ? AND densities = ?")
                .bind(fingerprint)
                .bind(&key)
                .fetch_one(&mut **tx)
                .await?;
        let mut merged = Simulation {
            bands: Simulation::bands_from_blob(&r.try_get::<Vec<u8>, _>("bands")?)?,
            ..sim.clone()
        };
        merged.merge(sim);
        sqlx::query(
            "UPDATE simulations SET bands = ?, bands_json = ?, updated_at = ?
             WHERE fingerprint = ? AND densities = ?",
        )
        .bind(merged.bands_blob())
        .bind(bands_json(&merged.bands))
        .bind(now)
        .bind(fingerprint)
        .bind(&key)
        .execute(&mut **tx)
        .await?;
        Ok(())
    }

    /// Stores a job's baseline measured apart from its search, with the simulation it came
    /// from when it was simulated now, in one transaction.
    pub async fn record_baseline(
        &self,
        id: &str,
        baseline: f64,
        source: EvaluationSource,
        simulation: Option<(&str, &[f64], &Simulation)>,
    ) -> Result<()> {
        let _w = self.write.lock().await;
        let now = proto::timestamp::now();
        let mut tx = self.pool.begin().await?;
        if let Some((fingerprint, densities, sim)) = simulation {
            Self::upsert_simulation(&mut tx, fingerprint, densities, sim, &now).await?;
        }
        sqlx::query(
            "UPDATE jobs SET baseline_bits = ?, baseline = ?, baseline_source = ?, updated_at = ?
             WHERE id = ?",
        )
        .bind(bits::encode(&[baseline]))
        .bind(bits::readable(baseline))
        .bind(source_name(source))
        .bind(&now)
        .bind(id)
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        if let Some((fingerprint, densities, _)) = simulation {
            self.remember(fingerprint, densities);
        }
        Ok(())
    }

    fn known(&self) -> std::sync::MutexGuard<'_, HashMap<String, HashSet<Vec<u8>>>> {
        self.known.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Adds a committed cache key to the in-memory index (if its fingerprint is loaded).
    fn remember(&self, fingerprint: &str, densities: &[f64]) {
        if let Some(keys) = self.known().get_mut(fingerprint) {
            keys.insert(bits::encode(densities));
        }
    }

    /// Whether the cache may hold `key` for `fingerprint`, loading the fingerprint's keys
    /// on first use (under the write lock, so no insert races the load).
    async fn may_hold(&self, fingerprint: &str, key: &[u8]) -> Result<bool> {
        if let Some(keys) = self.known().get(fingerprint) {
            return Ok(keys.contains(key));
        }
        let _w = self.write.lock().await;
        let rows: Vec<Vec<u8>> =
            sqlx::query_scalar("SELECT densities FROM simulations WHERE fingerprint = ?")
                .bind(fingerprint)
                .fetch_all(&self.pool)
                .await?;
        let keys: HashSet<Vec<u8>> = rows.into_iter().collect();
        let hit = keys.contains(key);
        self.known().insert(fingerprint.to_owned(), keys);
        Ok(hit)
    }

    /// The cached simulation of `densities` (exact bits) for the experiment `fingerprint`.
    pub async fn simulation(
        &self,
        fingerprint: &str,
        densities: &[f64],
    ) -> Result<Option<Simulation>> {
        if !self.may_hold(fingerprint, &bits::encode(densities)).await? {
            return Ok(None);
        }
        let r = sqlx::query(
            "SELECT bands, time_step, steps, elapsed_s, worker FROM simulations
             WHERE fingerprint = ? AND densities = ?",
        )
        .bind(fingerprint)
        .bind(bits::encode(densities))
        .fetch_optional(&self.pool)
        .await?;
        match r {
            None => Ok(None),
            Some(r) => Ok(Some(Simulation {
                bands: Simulation::bands_from_blob(&r.try_get::<Vec<u8>, _>("bands")?)?,
                time_step: r.try_get("time_step")?,
                steps: u64_of(r.try_get("steps")?, "simulations.steps")?,
                elapsed_s: r.try_get("elapsed_s")?,
                worker: r.try_get("worker")?,
            })),
        }
    }

    /// A page of the job's evaluations: `seq > after`, at most `limit` rows, in order.
    pub async fn evaluations(
        &self,
        job_id: &str,
        after: Option<u64>,
        limit: u32,
    ) -> Result<Vec<EvaluationRow>> {
        let after = match after {
            Some(a) => i64_of(a, "after")?,
            None => -1,
        };
        let rows = sqlx::query(
            "SELECT seq, x, densities, band_energy, value_bits, source, worker, elapsed_s,
                 created_at, phase, start, step
             FROM evaluations WHERE job_id = ? AND seq > ? ORDER BY seq LIMIT ?",
        )
        .bind(job_id)
        .bind(after)
        .bind(i64::from(limit.min(MAX_PAGE)))
        .fetch_all(&self.pool)
        .await?;
        rows.iter()
            .map(|r| {
                Ok(EvaluationRow {
                    seq: u64_of(r.try_get("seq")?, "evaluations.seq")?,
                    x: bits::decode(&r.try_get::<Vec<u8>, _>("x")?, "evaluations.x")?,
                    densities: bits::decode(
                        &r.try_get::<Vec<u8>, _>("densities")?,
                        "evaluations.densities",
                    )?,
                    band_energy: r
                        .try_get::<Option<f64>, _>("band_energy")?
                        .unwrap_or(f64::NAN),
                    value: bits::decode_one(
                        &r.try_get::<Vec<u8>, _>("value_bits")?,
                        "evaluations.value_bits",
                    )?,
                    source: source_of(&r.try_get::<String, _>("source")?)?,
                    worker: r.try_get("worker")?,
                    elapsed_s: r.try_get("elapsed_s")?,
                    created_at: r.try_get("created_at")?,
                    phase: phase_of(&r.try_get::<String, _>("phase")?)?,
                    start: u64_of(r.try_get("start")?, "evaluations.start")?,
                    step: u64_of(r.try_get("step")?, "evaluations.step")?,
                })
            })
            .collect()
    }

    /// Stored evaluations per source, over every job.
    pub async fn evaluation_counts(&self) -> Result<[(EvaluationSource, u64); 2]> {
        let rows = sqlx::query("SELECT source, COUNT(*) AS n FROM evaluations GROUP BY source")
            .fetch_all(&self.pool)
            .await?;
        let mut out = [(EvaluationSource::Worker, 0), (EvaluationSource::Cache, 0)];
        for r in rows {
            let s = source_of(&r.try_get::<String, _>("source")?)?;
            let n = u64_of(r.try_get("n")?, "count")?;
            if let Some(e) = out.iter_mut().find(|(src, _)| *src == s) {
                e.1 = n;
            }
        }
        Ok(out)
    }

    /// Row counts of `jobs`, `evaluations` and `simulations` (for tests and checks).
    pub async fn row_counts(&self) -> Result<(u64, u64, u64)> {
        let mut out = [0u64; 3];
        for (i, t) in ["jobs", "evaluations", "simulations"].iter().enumerate() {
            let n: i64 = sqlx::query_scalar(&format!("SELECT COUNT(*) FROM {t}"))
                .fetch_one(&self.pool)
                .await?;
            out[i] = u64_of(n, t)?;
        }
        Ok((out[0], out[1], out[2]))
    }

    // ----- campaigns -----

    fn campaign_of(row: &SqliteRow) -> Result<CampaignRecord> {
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

    /// Stores a submission of campaign `c.name` in one transaction: the campaign (new, or
    /// the stored one of that name with its source replaced), the job of every `[[job]]`
    /// entry, and a row per `[[fixed]]` entry. A fixed row that is done with the same
    /// request is kept; any other is (re)set to `pending`. Rows of entries no longer in the
    /// campaign are deleted. Returns the campaign, whether it is new, and the fixed
    /// entries to evaluate: `(entry, request)` of every pending row.
    pub async fn save_campaign(&self, c: &NewCampaign<'_>) -> Result<SavedCampaign> {
        let _w = self.write.lock().await;
        let now = proto::timestamp::now();
        let mut tx = self.pool.begin().await?;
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
        for (position, (entry, job_id)) in c.jobs.iter().enumerate() {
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
        for entry in stored.keys() {
            if !c.fixed.iter().any(|(e, _)| e == entry) {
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
                Some((r, status)) if r == request && status != FixedStatus::Failed.as_str() => {
                    if status == FixedStatus::Pending.as_str() {
                        to_run.push(((*entry).to_owned(), (*request).to_owned()));
                    }
                    true
                }
                _ => false,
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
        Ok(SavedCampaign {
            campaign,
            created,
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

    fn fixed_of(r: &SqliteRow) -> Result<FixedRecord> {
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

    // ----- workers -----

    /// Records a worker's registration (or a static worker at start).
    pub async fn upsert_worker(&self, url: &str, slots: u32, is_static: bool) -> Result<()> {
        let _w = self.write.lock().await;
        let now = proto::timestamp::now();
        sqlx::query(
            "INSERT INTO workers (url, slots, static, first_seen, last_seen) VALUES (?, ?, ?, ?, ?)
             ON CONFLICT (url) DO UPDATE SET slots = excluded.slots, static = excluded.static,
                 last_seen = excluded.last_seen",
        )
        .bind(url)
        .bind(i64::from(slots))
        .bind(is_static)
        .bind(&now)
        .bind(&now)
        .execute(&self.pool)
        .await?;
        Ok(())
    }

    /// Every worker the store knows.
    pub async fn workers(&self) -> Result<Vec<StoredWorker>> {
        let rows = sqlx::query("SELECT url, slots, static, last_seen FROM workers ORDER BY url")
            .fetch_all(&self.pool)
            .await?;
        rows.iter()
            .map(|r| {
                Ok(StoredWorker {
                    url: r.try_get("url")?,
                    slots: u32::try_from(r.try_get::<i64, _>("slots")?)
                        .map_err(|e| corrupt("workers.slots", e))?,
                    is_static: r.try_get("static")?,
                    last_seen: r.try_get("last_seen")?,
                })
            })
            .collect()
    }
}
