//! The durable state: SQLite through sqlx, schema in the root `migrations/` (embedded,
//! applied by [`Store::open`]), WAL journal, foreign keys on.
//!
//! One file per table group: `jobs`, `evaluations` (rows, by group commit), `simulations`
//! (the shared cache and baselines), `campaigns` (with their jobs and fixed evaluations),
//! `workers`; this file holds the connection pool and the conversions they share.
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

mod campaigns;
mod evaluations;
mod jobs;
mod simulations;
mod workers;

pub use campaigns::{CampaignRecord, FixedRecord, NewCampaign, SavedCampaign};
use evaluations::PendingRow;
pub use evaluations::{NewEvaluation, Replayed};
pub use jobs::JobRecord;
pub use simulations::{bands_json, Simulation};
pub use workers::StoredWorker;

/// The migrations of the root `migrations/` folder, embedded at compile time.
pub static MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("../migrations");

/// Largest page of `GET /v1/jobs/{id}/evaluations`.
pub const MAX_PAGE: u32 = 10_000;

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
}
