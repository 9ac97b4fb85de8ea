//! The `simulations` table: the cache of simulations shared by every job, keyed by experiment
//! fingerprint and the exact bits of the densities, and a job's baseline.

use super::*;

/// One simulated density vector of one experiment: its band energies, and their gradients
/// in the densities where a worker was asked for them.
#[derive(Debug, Clone, PartialEq)]
pub struct Simulation {
    /// Every band asked for so far with its `L`.
    pub bands: Vec<(proto::Band, f64)>,
    /// `dL_b / dd_i` of every band a worker returned a gradient for (`band_gradient`),
    /// one entry per crystal layer; empty when no worker was asked for one.
    pub gradients: Vec<(proto::Band, Vec<f64>)>,
    /// The worker's `smooth`, given with the gradients; `None` without them.
    pub smooth: Option<bool>,
    /// The worker's time step, s.
    pub time_step: f64,
    /// Its step count.
    pub steps: u64,
    /// Its `elapsed_s`.
    pub elapsed_s: f64,
    /// The worker that simulated it.
    pub worker: String,
    /// Every worker whose answer is in it (a cache entry merges several; the first is
    /// `worker`). Only filled when read from the store.
    pub workers: Vec<String>,
    /// Taken as true: its worker was trusted, or another worker reproduced it bit for bit.
    /// An unverified simulation is checked before it answers another evaluation.
    pub verified: bool,
}

impl Simulation {
    /// `L` for `band` (matched bit for bit), if it was asked for.
    pub fn energy(&self, band: &proto::Band) -> Option<f64> {
        self.bands
            .iter()
            .find(|(b, _)| same_band(b, band))
            .map(|(_, e)| *e)
    }

    /// `dL / dd_i` for `band` (matched bit for bit), if a worker returned it.
    pub fn gradient(&self, band: &proto::Band) -> Option<&[f64]> {
        self.gradients
            .iter()
            .find(|(b, _)| same_band(b, band))
            .map(|(_, g)| g.as_slice())
    }

    /// `L` of every one of `bands`; `None` when one is missing.
    pub fn energies(&self, bands: &[proto::Band]) -> Option<Vec<f64>> {
        bands.iter().map(|b| self.energy(b)).collect()
    }

    /// `dL_b / dd` of every one of `bands`; `None` when one is missing.
    pub fn gradients(&self, bands: &[proto::Band]) -> Option<Vec<&[f64]>> {
        bands.iter().map(|b| self.gradient(b)).collect()
    }

    /// Whether this simulation answers an evaluation of every one of `bands` (an
    /// objective's): [`Simulation::answers`] for each.
    pub fn answers_all(&self, bands: &[proto::Band], gradient: bool) -> bool {
        bands.iter().all(|b| self.answers(b, gradient))
    }

    /// Whether this simulation answers an evaluation of `band`: it has the band's energy,
    /// and its gradient too when `gradient` (a search that needs one is never answered by
    /// a simulation without it; one with it answers both kinds).
    pub fn answers(&self, band: &proto::Band, gradient: bool) -> bool {
        self.energy(band).is_some() && (!gradient || self.gradient(band).is_some())
    }

    /// Adds the bands and gradients of `other` this one lacks (both come from the same
    /// deterministic simulation, so what they share is the same bits).
    fn merge(&mut self, other: &Simulation) {
        for (b, e) in &other.bands {
            if self.energy(b).is_none() {
                self.bands.push((*b, *e));
            }
        }
        for (b, g) in &other.gradients {
            if self.gradient(b).is_none() {
                self.gradients.push((*b, g.clone()));
            }
        }
        if self.smooth.is_none() {
            self.smooth = other.smooth;
        }
        self.verified &= other.verified;
    }

    /// Whether `other` (a re-evaluation of the same point) reproduces this simulation: the
    /// same step and time step, and the same bits for every band and gradient both hold.
    /// `Err` says the first difference.
    pub fn agrees_with(&self, other: &Simulation) -> std::result::Result<(), String> {
        if self.steps != other.steps || self.time_step.to_bits() != other.time_step.to_bits() {
            return Err(format!(
                "steps/time_step {}/{:e} against {}/{:e}",
                self.steps, self.time_step, other.steps, other.time_step
            ));
        }
        for (b, e) in &self.bands {
            if let Some(o) = other.energy(b) {
                if e.to_bits() != o.to_bits() {
                    return Err(format!(
                        "band_energy of omega {:?} mu/pi {:?}: {e:e} against {o:e}",
                        b.omega, b.mu_over_pi
                    ));
                }
            }
        }
        for (b, g) in &self.gradients {
            if let Some(o) = other.gradient(b) {
                if let Some(i) = (0..g.len().min(o.len()))
                    .find(|&i| g[i].to_bits() != o[i].to_bits())
                    .or((g.len() != o.len()).then_some(g.len().min(o.len())))
                {
                    return Err(format!(
                        "band_gradient[{i}] of omega {:?} mu/pi {:?} differs",
                        b.omega, b.mu_over_pi
                    ));
                }
            }
        }
        if let (Some(a), Some(o)) = (self.smooth, other.smooth) {
            if a != o {
                return Err(format!("smooth {a} against {o}"));
            }
        }
        Ok(())
    }

    /// The gradients as stored: per band its four edges, then its entries; `None` when
    /// there are none.
    fn gradients_blob(&self) -> Option<Vec<u8>> {
        if self.gradients.is_empty() {
            return None;
        }
        let flat: Vec<f64> = self
            .gradients
            .iter()
            .flat_map(|(b, g)| band_values(b).into_iter().chain(g.iter().copied()))
            .collect();
        Some(bits::encode(&flat))
    }

    /// The gradients of a blob written by [`Simulation::gradients_blob`], `layers` entries
    /// per band (the length of the densities).
    fn gradients_from_blob(blob: &[u8], layers: usize) -> Result<Vec<(proto::Band, Vec<f64>)>> {
        let flat = bits::decode(blob, "simulations.gradients")?;
        let per = 4 + layers;
        if !flat.chunks_exact(per).remainder().is_empty() {
            return Err(Error::Corrupt(format!(
                "simulations.gradients: not a whole number of bands of {layers} layers"
            )));
        }
        Ok(flat
            .chunks_exact(per)
            .map(|c| {
                (
                    proto::Band {
                        omega: [c[0], c[1]],
                        mu_over_pi: [c[2], c[3]],
                    },
                    c[4..].to_vec(),
                )
            })
            .collect())
    }

    pub(super) fn bands_blob(&self) -> Vec<u8> {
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

/// Readable JSON of band gradients: `[{"band": {...}, "gradient": [...]}, ...]`; `None`
/// when there are none.
fn gradients_json(gradients: &[(proto::Band, Vec<f64>)]) -> Option<String> {
    if gradients.is_empty() {
        return None;
    }
    let v: Vec<serde_json::Value> = gradients
        .iter()
        .map(|(b, g)| {
            let g: Vec<Option<f64>> = g.iter().map(|&v| bits::readable(v)).collect();
            serde_json::json!({"band": b, "gradient": g})
        })
        .collect();
    Some(serde_json::Value::Array(v).to_string())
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
            "INSERT INTO simulations (fingerprint, densities, bands, bands_json, gradients,
                 gradients_json, smooth, time_step, steps, elapsed_s, worker, created_at,
                 updated_at, workers, verified)
             VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)
             ON CONFLICT (fingerprint, densities) DO NOTHING",
        )
        .bind(fingerprint)
        .bind(&key)
        .bind(sim.bands_blob())
        .bind(bands_json(&sim.bands))
        .bind(sim.gradients_blob())
        .bind(gradients_json(&sim.gradients))
        .bind(sim.smooth)
        .bind(sim.time_step)
        .bind(i64_of(sim.steps, "steps")?)
        .bind(sim.elapsed_s)
        .bind(&sim.worker)
        .bind(now)
        .bind(now)
        .bind(&sim.worker)
        .bind(sim.verified)
        .execute(&mut **tx)
        .await?;
        if inserted.rows_affected() == 1 {
            return Ok(());
        }
        // The point was simulated before for other bands, or without gradients: add the
        // new ones.
        let r = sqlx::query(
            "SELECT bands, gradients, smooth, workers, verified FROM simulations
             WHERE fingerprint = ? AND densities = ?",
        )
        .bind(fingerprint)
        .bind(&key)
        .fetch_one(&mut **tx)
        .await?;
        let mut merged = Simulation {
            bands: Simulation::bands_from_blob(&r.try_get::<Vec<u8>, _>("bands")?)?,
            gradients: match r.try_get::<Option<Vec<u8>>, _>("gradients")? {
                Some(blob) => Simulation::gradients_from_blob(&blob, densities.len())?,
                None => Vec::new(),
            },
            smooth: r.try_get("smooth")?,
            verified: r.try_get("verified")?,
            ..sim.clone()
        };
        merged.merge(sim);
        let mut workers: Vec<String> = r
            .try_get::<Option<String>, _>("workers")?
            .unwrap_or_default()
            .lines()
            .map(str::to_owned)
            .collect();
        if !workers.contains(&sim.worker) {
            workers.push(sim.worker.clone());
        }
        sqlx::query(
            "UPDATE simulations SET bands = ?, bands_json = ?, gradients = ?,
                 gradients_json = ?, smooth = ?, updated_at = ?, workers = ?, verified = ?
             WHERE fingerprint = ? AND densities = ?",
        )
        .bind(merged.bands_blob())
        .bind(bands_json(&merged.bands))
        .bind(merged.gradients_blob())
        .bind(gradients_json(&merged.gradients))
        .bind(merged.smooth)
        .bind(now)
        .bind(workers.join("\n"))
        .bind(merged.verified)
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
        baseline: &[f64],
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
        .bind(bits::encode(baseline))
        .bind(baseline.first().and_then(|&b| bits::readable(b)))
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
            "SELECT bands, gradients, smooth, time_step, steps, elapsed_s, worker, workers,
                 verified FROM simulations WHERE fingerprint = ? AND densities = ?",
        )
        .bind(fingerprint)
        .bind(bits::encode(densities))
        .fetch_optional(&self.pool)
        .await?;
        match r {
            None => Ok(None),
            Some(r) => Ok(Some(Simulation {
                bands: Simulation::bands_from_blob(&r.try_get::<Vec<u8>, _>("bands")?)?,
                gradients: match r.try_get::<Option<Vec<u8>>, _>("gradients")? {
                    Some(blob) => Simulation::gradients_from_blob(&blob, densities.len())?,
                    None => Vec::new(),
                },
                smooth: r.try_get("smooth")?,
                time_step: r.try_get("time_step")?,
                steps: u64_of(r.try_get("steps")?, "simulations.steps")?,
                elapsed_s: r.try_get("elapsed_s")?,
                workers: r
                    .try_get::<Option<String>, _>("workers")?
                    .unwrap_or_default()
                    .lines()
                    .map(str::to_owned)
                    .collect(),
                worker: r.try_get("worker")?,
                verified: r.try_get("verified")?,
            })),
        }
    }

    /// Marks the cached simulation of `densities` verified (another worker reproduced it).
    pub async fn mark_verified(&self, fingerprint: &str, densities: &[f64]) -> Result<()> {
        let _w = self.write.lock().await;
        sqlx::query("UPDATE simulations SET verified = 1 WHERE fingerprint = ? AND densities = ?")
            .bind(fingerprint)
            .bind(bits::encode(densities))
            .execute(&self.pool)
            .await?;
        Ok(())
    }
}
