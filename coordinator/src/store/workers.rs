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
