//! The `simulations` table: the cache of simulations shared by every job, keyed by experiment
//! fingerprint and the exact bits of the densities, and a job's baseline.

use super::*;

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

impl Store {
    /// Merges `sim` into the shared cache entry of `(fingerprint, densities)`.
    pub(super) async fn upsert_simulation(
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

    pub(super) fn known(&self) -> std::sync::MutexGuard<'_, HashMap<String, HashSet<Vec<u8>>>> {
        self.known.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Adds a committed cache key to the in-memory index (if its fingerprint is loaded).
    pub(super) fn remember(&self, fingerprint: &str, densities: &[f64]) {
        if let Some(keys) = self.known().get_mut(fingerprint) {
            keys.insert(bits::encode(densities));
        }
    }

    /// Whether the cache may hold `key` for `fingerprint`, loading the fingerprint's keys
    /// on first use (under the write lock, so no insert races the load).
    pub(super) async fn may_hold(&self, fingerprint: &str, key: &[u8]) -> Result<bool> {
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
}
