//! The `workers` table: the workers the coordinator knows.

use super::*;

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
    /// Its trust level (kept across restarts: a quarantined worker stays quarantined).
    pub trust: proto::Trust,
    /// Its values a re-evaluation reproduced.
    pub verified: u64,
    /// Its values a re-evaluation did not reproduce.
    pub mismatches: u64,
    /// Why it was quarantined.
    pub quarantine_reason: Option<String>,
}

impl Store {
    /// Forgets worker `url`. Returns whether it was known and the jobs with rows from it.
    /// (Undoing what it produced is [`Store::purge_worker_simulations`] and
    /// [`Store::roll_back`], run by `Jobs::undo_worker`.)
    pub async fn remove_worker(&self, url: &str) -> Result<(bool, Vec<String>)> {
        let _w = self.write.lock().await;
        let mut tx = self.pool.begin().await?;
        let known = sqlx::query("DELETE FROM workers WHERE url = ?")
            .bind(url)
            .execute(&mut *tx)
            .await?
            .rows_affected()
            == 1;
        let jobs: Vec<String> = sqlx::query_scalar(
            "SELECT DISTINCT job_id FROM evaluations WHERE worker = ? ORDER BY job_id",
        )
        .bind(url)
        .fetch_all(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok((known || !jobs.is_empty(), jobs))
    }

    /// Forgets every registered (not static) worker last seen before `cutoff` (RFC 3339);
    /// returns how many. Their rows and cached simulations stay, naming them.
    pub async fn forget_workers_unseen_since(&self, cutoff: &str) -> Result<u64> {
        let _w = self.write.lock().await;
        Ok(
            sqlx::query("DELETE FROM workers WHERE static = 0 AND last_seen < ?")
                .bind(cutoff)
                .execute(&self.pool)
                .await?
                .rows_affected(),
        )
    }

    /// Records a worker's registration (or a static worker at start) with the trust it
    /// starts with (`initial`, for a worker the store does not know yet; a static worker is
    /// always trusted) and returns the worker as stored: a known registered worker keeps
    /// its trust (a quarantined one stays quarantined) and its counts.
    pub async fn upsert_worker(
        &self,
        url: &str,
        slots: u32,
        is_static: bool,
        initial: proto::Trust,
    ) -> Result<StoredWorker> {
        let _w = self.write.lock().await;
        let now = proto::timestamp::now();
        let initial = if is_static {
            proto::Trust::Trusted
        } else {
            initial
        };
        sqlx::query(
            "INSERT INTO workers (url, slots, static, first_seen, last_seen, trust)
             VALUES (?, ?, ?, ?, ?, ?)
             ON CONFLICT (url) DO UPDATE SET slots = excluded.slots, static = excluded.static,
                 last_seen = excluded.last_seen,
                 trust = CASE WHEN excluded.static = 1 THEN 'trusted' ELSE workers.trust END
             WHERE workers.static = 0 OR excluded.static = 1",
        )
        .bind(url)
        .bind(i64::from(slots))
        .bind(is_static)
        .bind(&now)
        .bind(&now)
        .bind(initial.as_str())
        .execute(&self.pool)
        .await?;
        let row = sqlx::query(
            "SELECT url, slots, static, last_seen, trust, verified, mismatches,
                 quarantine_reason FROM workers WHERE url = ?",
        )
        .bind(url)
        .fetch_one(&self.pool)
        .await?;
        worker_of(&row)
    }

    /// Every worker the store knows.
    pub async fn workers(&self) -> Result<Vec<StoredWorker>> {
        let rows = sqlx::query(
            "SELECT url, slots, static, last_seen, trust, verified, mismatches,
                 quarantine_reason FROM workers ORDER BY url",
        )
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(worker_of).collect()
    }

    /// Books one check of a value of `url`'s: reproduced (`mismatch` is `None`) or not
    /// (the worker is quarantined, the first reason kept).
    pub async fn worker_checked(&self, url: &str, mismatch: Option<&str>) -> Result<()> {
        let _w = self.write.lock().await;
        let q = match mismatch {
            None => {
                sqlx::query("UPDATE workers SET verified = verified + 1 WHERE url = ?").bind(url)
            }
            Some(why) => sqlx::query(
                "UPDATE workers SET mismatches = mismatches + 1, trust = 'quarantined',
                     quarantine_reason = COALESCE(quarantine_reason, ?) WHERE url = ?",
            )
            .bind(why)
            .bind(url),
        };
        q.execute(&self.pool).await?;
        Ok(())
    }
}

fn worker_of(r: &SqliteRow) -> Result<StoredWorker> {
    let trust: String = r.try_get("trust")?;
    Ok(StoredWorker {
        url: r.try_get("url")?,
        slots: u32::try_from(r.try_get::<i64, _>("slots")?)
            .map_err(|e| corrupt("workers.slots", e))?,
        is_static: r.try_get("static")?,
        last_seen: r.try_get("last_seen")?,
        trust: proto::Trust::parse(&trust)
            .ok_or_else(|| corrupt("workers.trust", format!("unknown trust {trust:?}")))?,
        verified: u64_of(r.try_get("verified")?, "workers.verified")?,
        mismatches: u64_of(r.try_get("mismatches")?, "workers.mismatches")?,
        quarantine_reason: r.try_get("quarantine_reason")?,
    })
}
