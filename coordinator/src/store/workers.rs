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
}

impl Store {
    /// Forgets worker `url`; with `purge`, also every cached simulation it produced (rows of
    /// jobs that used them stay: they name the worker). Returns whether it was known, the
    /// simulations dropped and the jobs whose rows came from it, in one transaction.
    pub async fn remove_worker(&self, url: &str, purge: bool) -> Result<(bool, u64, Vec<String>)> {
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
        let purged = if purge {
            let fingerprints: Vec<String> =
                sqlx::query_scalar("SELECT DISTINCT fingerprint FROM simulations WHERE worker = ?")
                    .bind(url)
                    .fetch_all(&mut *tx)
                    .await?;
            let n = sqlx::query("DELETE FROM simulations WHERE worker = ?")
                .bind(url)
                .execute(&mut *tx)
                .await?
                .rows_affected();
            sqlx::query("DELETE FROM spectra WHERE worker = ?")
                .bind(url)
                .execute(&mut *tx)
                .await?;
            tx.commit().await?;
            // The in-memory index of cache keys is reloaded for those experiments.
            let mut known_keys = self.known();
            for f in fingerprints {
                known_keys.remove(&f);
            }
            n
        } else {
            tx.commit().await?;
            0
        };
        Ok((known || !jobs.is_empty(), purged, jobs))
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

    /// Records a worker's registration (or a static worker at start).
    pub async fn upsert_worker(&self, url: &str, slots: u32, is_static: bool) -> Result<()> {
        let _w = self.write.lock().await;
        let now = proto::timestamp::now();
        sqlx::query(
            "INSERT INTO workers (url, slots, static, first_seen, last_seen) VALUES (?, ?, ?, ?, ?)
             ON CONFLICT (url) DO UPDATE SET slots = excluded.slots, static = excluded.static,
                 last_seen = excluded.last_seen
             WHERE workers.static = 0 OR excluded.static = 1",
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
