//! The `evaluations` table: rows recorded by group commit, replayed in order, paged for the API.

use super::*;

/// A stored evaluation as a replay needs it: the point asked for and what the search was
/// given (the value, and the gradient of a search that asks for one).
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
    /// The densities, exact (what an L-BFGS-B search asks for).
    pub densities: Vec<f64>,
    /// The value the search was given, exact (NaN included).
    pub value: f64,
    /// `d value / d densities`, exact, when one was computed.
    pub gradient: Option<Vec<f64>>,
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
    /// `L` for the job's band (a filter's first stop band); NaN when the simulation failed.
    pub band_energy: f64,
    /// A filter job's `L` of every objective band (stop bands, then pass bands); `None` for
    /// a band job's row and a failed simulation.
    pub objective_energies: Option<Vec<f64>>,
    /// The normalised value given to the search.
    pub value: f64,
    /// `d value / d densities` (the job band's `band_gradient` row over the baseline);
    /// `None` when none was computed.
    pub gradient: Option<Vec<f64>>,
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

/// An evaluation row waiting for the next group commit ([`Store::record`]).
#[derive(Debug)]
pub(super) struct PendingRow {
    row: NewEvaluation,
    simulation: Option<(String, Simulation)>,
    baseline: Option<Vec<f64>>,
    reply: tokio::sync::oneshot::Sender<Result<u64>>,
}

pub(super) fn lock_vec<T>(m: &std::sync::Mutex<Vec<T>>) -> std::sync::MutexGuard<'_, Vec<T>> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl Store {
    /// The job's stored evaluations in order, for a replay.
    pub async fn replay(&self, job_id: &str) -> Result<Vec<Replayed>> {
        let rows = sqlx::query(
            "SELECT seq, phase, start, step, x, densities, value_bits, gradient FROM evaluations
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
                densities: bits::decode(
                    &r.try_get::<Vec<u8>, _>("densities")?,
                    "evaluations.densities",
                )?,
                value: bits::decode_one(&r.try_get::<Vec<u8>, _>("value_bits")?, "value_bits")?,
                gradient: gradient_of(r)?,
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
        baseline: Option<Vec<f64>>,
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
    pub(super) async fn commit_rows(&self, batch: Vec<PendingRow>) {
        match self.insert_rows(&batch).await {
            Ok(seqs) => {
                let mut jobs: Vec<String> = Vec::new();
                for (p, seq) in batch.into_iter().zip(seqs) {
                    if let Some((fingerprint, _)) = &p.simulation {
                        self.remember(fingerprint, &p.row.densities);
                    }
                    if !jobs.contains(&p.row.job_id) {
                        jobs.push(p.row.job_id.clone());
                    }
                    let _ = p.reply.send(Ok(seq));
                }
                for j in &jobs {
                    self.changed(j);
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

    pub(super) async fn insert_rows(&self, batch: &[PendingRow]) -> Result<Vec<u64>> {
        let now = proto::timestamp::now();
        let mut tx = self.pool.begin().await?;
        let mut seqs = Vec::with_capacity(batch.len());
        for p in batch {
            seqs.push(
                Self::insert_row(
                    &mut tx,
                    &p.row,
                    p.simulation.as_ref(),
                    p.baseline.as_deref(),
                    &now,
                )
                .await?,
            );
        }
        tx.commit().await?;
        Ok(seqs)
    }

    pub(super) async fn insert_row(
        tx: &mut sqlx::Transaction<'_, sqlx::Sqlite>,
        e: &NewEvaluation,
        simulation: Option<&(String, Simulation)>,
        baseline: Option<&[f64]>,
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
            .bind(bits::encode(b))
            .bind(b.first().and_then(|&v| bits::readable(v)))
            .bind(source_name(e.source))
            .bind(now)
            .bind(&e.job_id)
            .execute(&mut **tx)
            .await?;
        }
        sqlx::query(
            "INSERT INTO evaluations (job_id, seq, phase, start, step, x, x_json, densities,
                 densities_json, band_energy, band_energies, value_bits, value, gradient,
                 gradient_json, source, worker, elapsed_s, time_step, steps, failure,
                 created_at, objective_energies)
             VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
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
        .bind(e.gradient.as_deref().map(bits::encode))
        .bind(e.gradient.as_deref().map(json_floats))
        .bind(source_name(e.source))
        .bind(&e.worker)
        .bind(e.elapsed_s)
        .bind(e.time_step)
        .bind(e.steps.map(|s| i64_of(s, "steps")).transpose()?)
        .bind(&e.failure)
        .bind(now)
        .bind(e.objective_energies.as_deref().map(bits::encode))
        .execute(&mut **tx)
        .await?;
        u64_of(seq, "evaluations.seq")
    }

    /// A page of the job's evaluations: `seq > after`, at most `limit` rows, in order.
    pub async fn evaluations(
        &self,
        job_id: &str,
        after: Option<u64>,
        limit: u32,
    ) -> Result<Vec<EvaluationRow>> {
        self.evaluation_page(job_id, after, limit)
            .await?
            .iter()
            .map(row_of)
            .collect()
    }

    /// [`Store::evaluations`] with every band energy each row's simulation answered (the
    /// job's band and SPEC's five stripes; none for a failed simulation), as stored.
    pub async fn evaluations_with_bands(
        &self,
        job_id: &str,
        after: Option<u64>,
        limit: u32,
    ) -> Result<Vec<(EvaluationRow, Vec<(proto::Band, Option<f64>)>)>> {
        self.evaluation_page(job_id, after, limit)
            .await?
            .iter()
            .map(|r| {
                let bands = match r.try_get::<Option<String>, _>("band_energies")? {
                    None => Vec::new(),
                    Some(text) => bands_of_json(&text)?,
                };
                Ok((row_of(r)?, bands))
            })
            .collect()
    }

    async fn evaluation_page(
        &self,
        job_id: &str,
        after: Option<u64>,
        limit: u32,
    ) -> Result<Vec<SqliteRow>> {
        let after = match after {
            Some(a) => i64_of(a, "after")?,
            None => -1,
        };
        Ok(sqlx::query(
            "SELECT seq, x, densities, band_energy, band_energies, value_bits, gradient, source,
                 worker, elapsed_s, created_at, phase, start, step, objective_energies
             FROM evaluations WHERE job_id = ? AND seq > ? ORDER BY seq LIMIT ?",
        )
        .bind(job_id)
        .bind(after)
        .bind(i64::from(limit.min(MAX_PAGE)))
        .fetch_all(&self.pool)
        .await?)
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
}

/// One evaluation row as the API shows it.
fn row_of(r: &SqliteRow) -> Result<EvaluationRow> {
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
        band_energies: r
            .try_get::<Option<Vec<u8>>, _>("objective_energies")?
            .map(|b| bits::decode(&b, "evaluations.objective_energies"))
            .transpose()?,
        value: bits::decode_one(
            &r.try_get::<Vec<u8>, _>("value_bits")?,
            "evaluations.value_bits",
        )?,
        gradient: gradient_of(r)?,
        source: source_of(&r.try_get::<String, _>("source")?)?,
        worker: r.try_get("worker")?,
        elapsed_s: r.try_get("elapsed_s")?,
        created_at: r.try_get("created_at")?,
        phase: phase_of(&r.try_get::<String, _>("phase")?)?,
        start: u64_of(r.try_get("start")?, "evaluations.start")?,
        step: u64_of(r.try_get("step")?, "evaluations.step")?,
    })
}

/// A row's stored gradient, exact; `None` when none was computed.
fn gradient_of(r: &SqliteRow) -> Result<Option<Vec<f64>>> {
    r.try_get::<Option<Vec<u8>>, _>("gradient")?
        .map(|b| bits::decode(&b, "evaluations.gradient"))
        .transpose()
}

/// The readable `band_energies` JSON back as bands and energies (`null`: not finite).
fn bands_of_json(text: &str) -> Result<Vec<(proto::Band, Option<f64>)>> {
    #[derive(serde::Deserialize)]
    struct Entry {
        band: proto::Band,
        energy: Option<f64>,
    }
    let entries: Vec<Entry> =
        serde_json::from_str(text).map_err(|e| corrupt("evaluations.band_energies", e))?;
    Ok(entries.into_iter().map(|e| (e.band, e.energy)).collect())
}
