//! The durable state: SQLite through sqlx, schema in the root `migrations/` (embedded,
//! applied by [`Store::open`]), WAL journal, foreign keys on.
//!
//! One file per table group: `jobs`, `evaluations` (rows, by group commit), `simulations`
//! (the shared cache and baselines), `spectra` (single points' full answers, for reports),
//! `campaigns` (with their jobs and fixed evaluations),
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

use proto::{Best, EvaluationRow, EvaluationSource, FixedStatus, JobResult, JobStatus, Phase};
use sqlx::sqlite::{
    SqliteConnectOptions, SqliteConnection, SqliteJournalMode, SqlitePool, SqlitePoolOptions,
    SqliteRow, SqliteSynchronous,
};
use sqlx::Row;

use crate::bits;
use crate::error::{Error, Result};
use crate::objective::{band_values, same_band};

mod campaigns;
mod evaluations;
mod jobs;
mod simulations;
mod spectra;
mod undo;
mod workers;

pub use campaigns::{CampaignJob, CampaignRecord, FixedRecord, NewCampaign, SavedCampaign};
use evaluations::PendingRow;
pub use evaluations::{NewEvaluation, Replayed};
pub use jobs::{EvaluationSummary, JobFilter, JobRecord};
pub use simulations::{bands_json, Simulation};
pub use undo::{PurgedKeys, UndoCandidate};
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
    /// The id of every job whose rows or status a commit changed, sent after the commit
    /// ([`Store::changes`]).
    changes: tokio::sync::broadcast::Sender<Arc<str>>,
}

/// Changes a slow [`Store::changes`] receiver may fall behind by before it is told it
/// lagged (it then reads the store again: nothing is lost, only the hint).
const CHANGE_BACKLOG: usize = 4096;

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
            changes: tokio::sync::broadcast::channel(CHANGE_BACKLOG).0,
        })
    }

    /// Job ids as their rows or status change, each sent once the change is committed (a
    /// reader that then reads the store sees it). A hint, not a log: a receiver that lags
    /// gets `RecvError::Lagged` and should read the store again.
    pub fn changes(&self) -> tokio::sync::broadcast::Receiver<Arc<str>> {
        self.changes.subscribe()
    }

    pub(super) fn changed(&self, job_id: &str) {
        // No receiver is the common case; the error only says so.
        let _ = self.changes.send(Arc::from(job_id));
    }

    /// Closes every connection.
    pub async fn close(&self) {
        self.pool.close().await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proto::{Phase, Phases, ScreenSummary, StartSummary};

    async fn store() -> (tempfile::TempDir, Store) {
        let dir = tempfile::tempdir().expect("dir");
        let s = Store::open(&dir.path().join("t.db"), false)
            .await
            .expect("open");
        (dir, s)
    }

    fn row(job: &str, phase: Phase, start: u64, step: u64, value: f64) -> NewEvaluation {
        NewEvaluation {
            job_id: job.into(),
            phase,
            start,
            step,
            x: vec![step as f64, -0.0],
            densities: vec![1.0, 0.4],
            bands: Vec::new(),
            band_energy: value,
            objective_energies: None,
            value,
            gradient: None,
            source: EvaluationSource::Worker,
            worker: Some("http://w".into()),
            elapsed_s: 0.01,
            time_step: Some(1e-7),
            steps: Some(3),
            failure: None,
        }
    }

    #[tokio::test]
    async fn job_life_cycle_and_result_round_trip() {
        let (_d, s) = store().await;
        s.insert_job("j", "name", "{\"spec\":1}", "fp")
            .await
            .expect("insert");
        let j = s.existing_job("j").await.expect("job");
        assert_eq!(
            (j.status, j.name.as_str(), j.baseline),
            (JobStatus::Queued, "name", None)
        );
        assert!(matches!(
            s.existing_job("nope").await,
            Err(Error::NotFound(_))
        ));
        assert_eq!(
            s.job_by_spec("{\"spec\":1}")
                .await
                .expect("by spec")
                .map(|j| j.id),
            Some("j".into())
        );
        // A transition from a status the job is not in does nothing.
        assert!(!s
            .transition("j", &[JobStatus::Running], JobStatus::Failed, None)
            .await
            .expect("t"));
        assert!(s
            .transition("j", &[JobStatus::Queued], JobStatus::Running, None)
            .await
            .expect("t"));
        let result = JobResult {
            x: vec![std::f64::consts::PI, 0.0],
            densities: vec![1.6, 0.4],
            fun: 0.25,
            nfev: 7,
            nit: 2,
            status: 0,
            message: "ok".into(),
            direc: Some(vec![vec![1.0, 0.0], vec![0.0, -0.0]]),
            jac: None,
            njev: None,
            terms: Some(vec![proto::Term {
                band: crate::spec::stripes()[3],
                goal: proto::Goal::Pass,
                theta: Some(0.3),
                floor_holds: Some(false),
            }]),
            phases: Some(Phases {
                screen: Some(ScreenSummary {
                    evaluations: 4,
                    exhaustive: true,
                    x: vec![0.0, 0.0],
                    fun: 0.5,
                }),
                starts: vec![StartSummary {
                    phase: Phase::Polish,
                    start: 0,
                    x0: vec![0.0, 0.0],
                    x: vec![0.1, 0.2],
                    fun: None,
                    nfev: 3,
                    nit: 1,
                    status: -1,
                    message: "failed: x".into(),
                }],
            }),
        };
        assert!(s.finish("j", &result).await.expect("finish"));
        let back = s.existing_job("j").await.expect("job");
        assert_eq!(back.status, JobStatus::Succeeded);
        let r = back.result.expect("result");
        assert_eq!(r, result);
        assert!(
            crate::bits::same_bits(&r.direc.as_ref().expect("direc")[1], &[0.0, -0.0]),
            "-0.0 survives"
        );
        // Finishing twice does nothing; resuming a succeeded job is not a transition here.
        assert!(!s.finish("j", &result).await.expect("again"));
        // Back to queued clears the result, phases included.
        assert!(s
            .transition("j", &[JobStatus::Succeeded], JobStatus::Queued, None)
            .await
            .expect("t"));
        assert_eq!(s.existing_job("j").await.expect("job").result, None);

        // An L-BFGS-B result: jac and njev instead of direc, exact.
        assert!(s
            .transition("j", &[JobStatus::Queued], JobStatus::Running, None)
            .await
            .expect("t"));
        let lbfgsb = JobResult {
            direc: None,
            jac: Some(vec![-0.0, 1.0 / 3.0]),
            njev: Some(7),
            phases: None,
            terms: None,
            ..result
        };
        assert!(s.finish("j", &lbfgsb).await.expect("finish"));
        let r = s
            .existing_job("j")
            .await
            .expect("job")
            .result
            .expect("result");
        assert_eq!(r, lbfgsb);
        assert!(crate::bits::same_bits(
            r.jac.as_deref().expect("jac"),
            &[-0.0, 1.0 / 3.0]
        ));
        assert!(s
            .transition("j", &[JobStatus::Succeeded], JobStatus::Queued, None)
            .await
            .expect("t"));
        assert_eq!(s.existing_job("j").await.expect("job").result, None);
    }

    #[tokio::test]
    async fn rows_replay_exactly_and_page_in_order() {
        let (_d, s) = store().await;
        s.insert_job("j", "j", "{}", "fp").await.expect("insert");
        let values = [1.0, f64::NAN, f64::INFINITY, 0.125];
        for (i, v) in values.iter().enumerate() {
            let phase = if i < 2 { Phase::Screen } else { Phase::Polish };
            let seq = s
                .record(&row("j", phase, i as u64 % 2, i as u64, *v), None, None)
                .await
                .expect("record");
            assert_eq!(seq, i as u64);
        }
        let replay = s.replay("j").await.expect("replay");
        assert_eq!(replay.len(), 4);
        for (r, v) in replay.iter().zip(values) {
            assert!(
                crate::bits::same_bits(&[r.value], &[v]),
                "{} vs {v}",
                r.value
            );
            assert!(crate::bits::same_bits(&r.x[1..], &[-0.0]));
        }
        assert_eq!(
            (replay[1].phase, replay[1].start, replay[1].step),
            (Phase::Screen, 1, 1)
        );
        let page = s.evaluations("j", Some(1), 2).await.expect("page");
        assert_eq!(page.iter().map(|r| r.seq).collect::<Vec<_>>(), [2, 3]);
        assert_eq!(page[0].phase, Phase::Polish);
        // The same (phase, start, step) twice is refused, and nothing of it is stored.
        assert!(s
            .record(&row("j", Phase::Polish, 0, 2, 9.0), None, None)
            .await
            .is_err());
        assert_eq!(s.replay("j").await.expect("replay").len(), 4);
    }

    #[tokio::test]
    async fn the_simulation_cache_merges_bands_and_keys_on_exact_bits() {
        let (_d, s) = store().await;
        s.insert_job("j", "j", "{}", "fp").await.expect("insert");
        let bands = crate::spec::stripes();
        let sim = |k: usize, e: f64| Simulation {
            bands: vec![(bands[k], e)],
            gradients: Vec::new(),
            smooth: None,
            time_step: 1e-7,
            steps: 3,
            elapsed_s: 0.01,
            worker: "http://w".into(),
            workers: Vec::new(),
            verified: true,
        };
        let mut r = row("j", Phase::Powell, 0, 0, 1.0);
        s.record(&r, Some(("fp", &sim(0, 2.0))), None)
            .await
            .expect("record");
        r.step = 1;
        s.record(&r, Some(("fp", &sim(3, 5.0))), None)
            .await
            .expect("record");
        let cached = s
            .simulation("fp", &r.densities)
            .await
            .expect("get")
            .expect("cached");
        assert_eq!(cached.energy(&bands[0]), Some(2.0));
        assert_eq!(cached.energy(&bands[3]), Some(5.0));
        assert_eq!(cached.energy(&bands[1]), None);
        // Another experiment, or densities one ulp away, miss.
        assert!(s
            .simulation("other", &r.densities)
            .await
            .expect("get")
            .is_none());
        let near = [1.0, f64::from_bits(0.4f64.to_bits() + 1)];
        assert!(s.simulation("fp", &near).await.expect("get").is_none());
    }

    /// A cached simulation without gradient answers only searches that need none; the
    /// richer answer, stored over it, answers both and keeps what was there.
    #[tokio::test]
    async fn the_cache_answers_a_gradient_only_from_an_entry_with_one() {
        let (_d, s) = store().await;
        s.insert_job("j", "j", "{}", "fp").await.expect("insert");
        let bands = crate::spec::stripes();
        let plain = Simulation {
            bands: vec![(bands[0], 2.0), (bands[1], 3.0)],
            gradients: Vec::new(),
            smooth: None,
            time_step: 1e-7,
            steps: 3,
            elapsed_s: 0.01,
            worker: "http://w".into(),
            workers: Vec::new(),
            verified: true,
        };
        let mut r = row("j", Phase::Powell, 0, 0, 1.0);
        s.record(&r, Some(("fp", &plain)), None)
            .await
            .expect("record");
        let cached = s
            .simulation("fp", &r.densities)
            .await
            .expect("get")
            .expect("cached");
        assert!(cached.answers(&bands[0], false));
        assert!(!cached.answers(&bands[0], true), "no gradient to give");

        let rich = Simulation {
            gradients: vec![
                (bands[0], vec![-1.5e-9, -0.0]),
                (bands[1], vec![2.0e-9, 1.0 / 3.0]),
            ],
            smooth: Some(false),
            worker: "http://v".into(),
            ..plain.clone()
        };
        r.step = 1;
        r.gradient = Some(vec![-0.75, -0.0]);
        s.record(&r, Some(("fp", &rich)), None)
            .await
            .expect("record");
        let cached = s
            .simulation("fp", &r.densities)
            .await
            .expect("get")
            .expect("cached");
        for b in &bands[..2] {
            assert!(cached.answers(b, false) && cached.answers(b, true));
        }
        assert!(!cached.answers(&bands[2], false));
        assert_eq!(cached.smooth, Some(false));
        assert!(crate::bits::same_bits(
            cached.gradient(&bands[0]).expect("gradient"),
            &[-1.5e-9, -0.0]
        ));
        assert!(crate::bits::same_bits(
            cached.gradient(&bands[1]).expect("gradient"),
            &[2.0e-9, 1.0 / 3.0]
        ));
        // The entry keeps the worker that made it.
        assert_eq!(cached.worker, "http://w");
        // A later answer without gradient takes nothing away.
        r.step = 2;
        r.gradient = None;
        s.record(&r, Some(("fp", &plain)), None)
            .await
            .expect("record");
        let cached = s
            .simulation("fp", &r.densities)
            .await
            .expect("get")
            .expect("cached");
        assert!(cached.answers(&bands[1], true));

        // Each row keeps its own gradient, exact, or none.
        let replay = s.replay("j").await.expect("replay");
        assert_eq!(replay[0].gradient, None);
        assert!(crate::bits::same_bits(
            replay[1].gradient.as_deref().expect("gradient"),
            &[-0.75, -0.0]
        ));
        assert!(crate::bits::same_bits(&replay[1].densities, &r.densities));
        let page = s.evaluations("j", None, 10).await.expect("page");
        assert_eq!(page[1].gradient, Some(vec![-0.75, -0.0]));
        assert_eq!(page[2].gradient, None);
    }

    #[tokio::test]
    async fn a_spectrum_is_kept_once_by_exact_bits() {
        let (_d, s) = store().await;
        let answer = proto::EvaluationResponse {
            band_energy: Vec::new(),
            group_velocity: None,
            time_step: 1e-7,
            steps: 10,
            particles: 100,
            simulated_particles: 100,
            w_ref: 5.3e5,
            equilibrium_overlap: 2.567e-7,
            fingerprint: "fp".into(),
            elapsed_s: 0.1,
            band_gradient: None,
            smooth: None,
            spectrum: Some(proto::SpectrumGrid {
                mu: vec![0.0, 0.5],
                omega: vec![0.0, 0.1, 0.2],
                energy: vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0 + 1e-15],
            }),
        };
        let d = [1.0, 0.1 + 0.2];
        assert_eq!(s.spectrum("fp", &d).await.expect("get"), None);
        s.put_spectrum("fp", &d, &answer, "http://w")
            .await
            .expect("put");
        assert_eq!(
            s.spectrum("fp", &d).await.expect("get"),
            Some(answer.clone())
        );
        // Keyed on exact bits: 0.3 is not 0.1 + 0.2; another experiment is another key.
        assert_eq!(s.spectrum("fp", &[1.0, 0.3]).await.expect("get"), None);
        assert_eq!(s.spectrum("other", &d).await.expect("get"), None);
        // The first answer stands.
        let second = proto::EvaluationResponse {
            elapsed_s: 9.0,
            ..answer.clone()
        };
        s.put_spectrum("fp", &d, &second, "http://v")
            .await
            .expect("put");
        assert_eq!(
            s.spectrum("fp", &d).await.expect("get"),
            Some(answer.clone())
        );
        // An answer without its spectrum is refused.
        let bare = proto::EvaluationResponse {
            spectrum: None,
            ..answer
        };
        assert!(s
            .put_spectrum("fp", &[2.0], &bare, "http://w")
            .await
            .is_err());
    }

    /// A database the previous release left (migrations 0001-0004, with a finished Powell
    /// job, its row and its cached simulation) opens with every row as it was and no
    /// gradient anywhere; the rebuilt table takes L-BFGS-B rows.
    #[tokio::test]
    async fn rows_stored_before_gradients_keep_their_bits_and_no_gradient() {
        let dir = tempfile::tempdir().expect("dir");
        let path = dir.path().join("old.db");
        let options = SqliteConnectOptions::new()
            .filename(&path)
            .create_if_missing(true)
            .foreign_keys(true);
        let pool = SqlitePool::connect_with(options).await.expect("pool");
        let folder = Path::new(env!("CARGO_MANIFEST_DIR")).join("../migrations");
        let mut before = sqlx::migrate::Migrator::new(folder.as_path())
            .await
            .expect("migrations");
        let old: Vec<_> = before
            .migrations
            .iter()
            .filter(|m| m.version < 5)
            .cloned()
            .collect();
        assert_eq!(old.len(), 4);
        before.migrations = old.into();
        before.run(&pool).await.expect("0001-0004");
        let x = [std::f64::consts::FRAC_PI_2, -0.0];
        let d = [1.0, 0.4];
        sqlx::query(
            "INSERT INTO jobs (id, name, spec, fingerprint, status, created_at, updated_at,
                 result_x, result_fun, result_nfev, result_nit, result_status,
                 result_message, result_direc)
             VALUES ('j', 'j', '{}', 'fp', 'succeeded', 't', 't', ?, ?, 1, 0, 0, 'ok', ?)",
        )
        .bind(bits::encode(&x))
        .bind(bits::encode(&[0.5]))
        .bind(bits::encode(&[1.0, 0.0, 0.0, 1.0]))
        .execute(&pool)
        .await
        .expect("job");
        sqlx::query(
            "INSERT INTO evaluations (job_id, seq, x, x_json, densities, densities_json,
                 band_energy, value_bits, value, source, worker, elapsed_s, created_at, phase,
                 start, step)
             VALUES ('j', 0, ?, '[]', ?, '[]', 2e-9, ?, 0.5, 'worker', 'http://w', 0.1, 't',
                 'polish', 1, 3)",
        )
        .bind(bits::encode(&x))
        .bind(bits::encode(&d))
        .bind(bits::encode(&[0.5]))
        .execute(&pool)
        .await
        .expect("row");
        let sim = Simulation {
            bands: vec![(crate::spec::stripes()[0], 2e-9)],
            gradients: Vec::new(),
            smooth: None,
            time_step: 1e-7,
            steps: 3,
            elapsed_s: 0.1,
            worker: "http://w".into(),
            // Filled by migration 0006 from `worker`; entries from before it count verified.
            workers: vec!["http://w".into()],
            verified: true,
        };
        sqlx::query(
            "INSERT INTO simulations (fingerprint, densities, bands, bands_json, time_step,
                 steps, elapsed_s, worker, created_at, updated_at)
             VALUES ('fp', ?, ?, '[]', 1e-7, 3, 0.1, 'http://w', 't', 't')",
        )
        .bind(bits::encode(&d))
        .bind(sim.bands_blob())
        .execute(&pool)
        .await
        .expect("simulation");
        pool.close().await;

        let s = Store::open(&path, false).await.expect("open and migrate");
        let replay = s.replay("j").await.expect("replay");
        assert_eq!(replay.len(), 1);
        let r = &replay[0];
        assert!(bits::same_bits(&r.x, &x) && bits::same_bits(&r.densities, &d));
        assert_eq!(
            (r.phase, r.start, r.step, r.value),
            (Phase::Polish, 1, 3, 0.5)
        );
        assert_eq!(r.gradient, None);
        assert_eq!(
            s.evaluations("j", None, 10).await.expect("page")[0].gradient,
            None
        );
        assert_eq!(s.simulation("fp", &d).await.expect("get"), Some(sim));
        let job = s.existing_job("j").await.expect("job");
        let result = job.result.expect("result");
        assert_eq!(result.direc, Some(vec![vec![1.0, 0.0], vec![0.0, 1.0]]));
        assert_eq!((result.jac, result.njev), (None, None));
        assert!(result.densities.is_empty(), "mapped from x by the view");
        // The rebuilt table keeps its rules, and takes the new phase.
        s.record(&row("j", Phase::Lbfgsb, 0, 0, 1.0), None, None)
            .await
            .expect("an lbfgsb row");
        assert!(s
            .record(&row("j", Phase::Polish, 1, 3, 1.0), None, None)
            .await
            .is_err());
    }

    #[tokio::test]
    async fn registered_workers_unseen_for_long_are_forgotten_static_ones_never() {
        let (_d, s) = store().await;
        s.upsert_worker("http://old", 1, false, proto::Trust::Untrusted)
            .await
            .expect("old");
        s.upsert_worker("http://fresh", 1, false, proto::Trust::Untrusted)
            .await
            .expect("fresh");
        s.upsert_worker("http://static", 1, true, proto::Trust::Untrusted)
            .await
            .expect("static");
        sqlx::query(
            "UPDATE workers SET last_seen = '2020-01-01T00:00:00.000Z' WHERE url != 'http://fresh'",
        )
        .execute(&s.pool)
        .await
        .expect("age");
        let n = s
            .forget_workers_unseen_since("2026-01-01T00:00:00.000Z")
            .await
            .expect("forget");
        assert_eq!(n, 1);
        let urls: Vec<String> = s
            .workers()
            .await
            .expect("workers")
            .into_iter()
            .map(|w| w.url)
            .collect();
        assert_eq!(urls, ["http://fresh", "http://static"]);
    }

    #[tokio::test]
    async fn workers_are_upserted_by_url() {
        let (_d, s) = store().await;
        s.upsert_worker("http://a", 2, true, proto::Trust::Untrusted)
            .await
            .expect("a");
        s.upsert_worker("http://b", 1, false, proto::Trust::Untrusted)
            .await
            .expect("b");
        s.upsert_worker("http://a", 4, true, proto::Trust::Untrusted)
            .await
            .expect("a again");
        let w = s.workers().await.expect("workers");
        assert_eq!(w.len(), 2);
        assert_eq!(
            (w[0].url.as_str(), w[0].slots, w[0].is_static),
            ("http://a", 4, true)
        );
        assert_eq!((w[1].url.as_str(), w[1].is_static), ("http://b", false));
        // Static workers are trusted, registered ones start as asked; a quarantine is kept
        // through the next registration, with its first reason.
        assert_eq!(
            (w[0].trust, w[1].trust),
            (proto::Trust::Trusted, proto::Trust::Untrusted)
        );
        s.worker_checked("http://b", None).await.expect("ok");
        s.worker_checked("http://b", Some("first"))
            .await
            .expect("bad");
        s.worker_checked("http://b", Some("second"))
            .await
            .expect("bad");
        let b = s
            .upsert_worker("http://b", 1, false, proto::Trust::Untrusted)
            .await
            .expect("b again");
        assert_eq!(
            (
                b.trust,
                b.verified,
                b.mismatches,
                b.quarantine_reason.as_deref()
            ),
            (proto::Trust::Quarantined, 1, 2, Some("first"))
        );
    }
}
