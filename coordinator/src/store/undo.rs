//! Undoing a worker's results (quarantine, `DELETE /v1/workers/{url}?purge=true`): the
//! cached simulations it contributed to, its stored spectra and fixed evaluations, and the
//! rows of every job from the first one that used any of them. The policy (which jobs, in
//! which order, stopped and restarted how) is `Jobs::undo_worker`'s.

use super::*;

/// The cache keys an undo dropped: per experiment fingerprint, the density bits.
pub type PurgedKeys = HashMap<String, HashSet<Vec<u8>>>;

/// A job an undo may have to roll back.
#[derive(Debug, Clone)]
pub struct UndoCandidate {
    /// The job.
    pub id: String,
    /// Its stored request (for the homogeneous column's densities).
    pub spec: String,
    /// Its experiment's fingerprint.
    pub fingerprint: String,
}

impl Store {
    /// Drops every cached simulation `url` contributed to, every spectrum it answered, and
    /// sends every fixed evaluation it answered back to `pending`, in one transaction.
    /// Returns the dropped cache keys and the campaigns whose fixed evaluations went back.
    pub async fn purge_worker_simulations(&self, url: &str) -> Result<(PurgedKeys, u64)> {
        let _w = self.write.lock().await;
        let mut tx = self.pool.begin().await?;
        // `instr` narrows; the exact test is on the newline-separated list.
        let rows = sqlx::query(
            "SELECT fingerprint, densities, worker, workers FROM simulations
             WHERE worker = ?1 OR instr(workers, ?1) > 0",
        )
        .bind(url)
        .fetch_all(&mut *tx)
        .await?;
        let mut keys = PurgedKeys::new();
        for r in &rows {
            let worker: String = r.try_get("worker")?;
            let workers: Option<String> = r.try_get("workers")?;
            let contributed = worker == url
                || workers
                    .as_deref()
                    .is_some_and(|w| w.lines().any(|l| l == url));
            if !contributed {
                continue;
            }
            let fingerprint: String = r.try_get("fingerprint")?;
            let densities: Vec<u8> = r.try_get("densities")?;
            sqlx::query("DELETE FROM simulations WHERE fingerprint = ? AND densities = ?")
                .bind(&fingerprint)
                .bind(&densities)
                .execute(&mut *tx)
                .await?;
            keys.entry(fingerprint).or_default().insert(densities);
        }
        sqlx::query("DELETE FROM spectra WHERE worker = ?")
            .bind(url)
            .execute(&mut *tx)
            .await?;
        let fixed = sqlx::query(
            "UPDATE fixed_evaluations SET status = 'pending', response = NULL, worker = NULL,
                 error = NULL, updated_at = ? WHERE worker = ?",
        )
        .bind(proto::timestamp::now())
        .bind(url)
        .execute(&mut *tx)
        .await?
        .rows_affected();
        tx.commit().await?;
        // The in-memory index of cache keys is reloaded for those experiments.
        let mut known = self.known();
        for f in keys.keys() {
            known.remove(f);
        }
        Ok((keys, fixed))
    }

    /// The jobs an undo of `url` may touch: those of an experiment in `fingerprints`, and
    /// those with a row `url` simulated.
    pub async fn undo_candidates(
        &self,
        url: &str,
        fingerprints: &[&str],
    ) -> Result<Vec<UndoCandidate>> {
        let rows = sqlx::query(
            "SELECT id, spec, fingerprint FROM jobs
             WHERE id IN (SELECT DISTINCT job_id FROM evaluations WHERE worker = ?)
                OR fingerprint IN (SELECT value FROM json_each(?))
             ORDER BY created_at, id",
        )
        .bind(url)
        .bind(serde_json::to_string(fingerprints).map_err(|e| Error::Internal(e.to_string()))?)
        .fetch_all(&self.pool)
        .await?;
        rows.iter()
            .map(|r| {
                Ok(UndoCandidate {
                    id: r.try_get("id")?,
                    spec: r.try_get("spec")?,
                    fingerprint: r.try_get("fingerprint")?,
                })
            })
            .collect()
    }

    /// The first row of job `id` that used a result of `url`'s: simulated by it, or
    /// served from one of the dropped cache entries `keys` (of the job's experiment).
    pub async fn first_invalid_row(
        &self,
        id: &str,
        url: &str,
        keys: Option<&HashSet<Vec<u8>>>,
    ) -> Result<Option<u64>> {
        let rows = sqlx::query(
            "SELECT seq, densities, source, worker FROM evaluations WHERE job_id = ?
             ORDER BY seq",
        )
        .bind(id)
        .fetch_all(&self.pool)
        .await?;
        for r in &rows {
            let worker: Option<String> = r.try_get("worker")?;
            let source: String = r.try_get("source")?;
            let bad = worker.as_deref() == Some(url)
                || (source == "cache"
                    && keys.is_some_and(|k| {
                        r.try_get::<Vec<u8>, _>("densities")
                            .is_ok_and(|d| k.contains(&d))
                    }));
            if bad {
                return Ok(Some(u64_of(r.try_get("seq")?, "evaluations.seq")?));
            }
        }
        Ok(None)
    }

    /// Rolls job `id` back to before row `from`: its rows from `from` on are deleted, its
    /// result and error cleared, its baseline too when `baseline`; a finished (succeeded or
    /// failed) job goes back to `queued`, a cancelled one stays cancelled. One transaction.
    pub async fn roll_back(&self, id: &str, from: u64, baseline: bool) -> Result<()> {
        let _w = self.write.lock().await;
        let mut tx = self.pool.begin().await?;
        sqlx::query("DELETE FROM evaluations WHERE job_id = ? AND seq >= ?")
            .bind(id)
            .bind(i64_of(from, "seq")?)
            .execute(&mut *tx)
            .await?;
        sqlx::query(
            "UPDATE jobs SET error = NULL, updated_at = ?1,
                status = CASE WHEN status IN ('succeeded', 'failed') THEN 'queued' ELSE status END,
                result_x = NULL, result_fun = NULL, result_nfev = NULL, result_nit = NULL,
                result_status = NULL, result_message = NULL, result_direc = NULL,
                result_phases = NULL, result_densities = NULL, result_jac = NULL,
                result_njev = NULL, result_terms = NULL,
                baseline_bits = CASE WHEN ?2 THEN NULL ELSE baseline_bits END,
                baseline = CASE WHEN ?2 THEN NULL ELSE baseline END,
                baseline_source = CASE WHEN ?2 THEN NULL ELSE baseline_source END
             WHERE id = ?3",
        )
        .bind(proto::timestamp::now())
        .bind(baseline)
        .bind(id)
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        self.changed(id);
        Ok(())
    }
}
