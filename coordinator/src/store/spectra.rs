//! The `spectra` table: the worker's full answer (spectrum grid included) for single points
//! a report draws, keyed like the simulation cache by experiment fingerprint and the exact
//! bits of the densities.

use super::*;

impl Store {
    /// The stored response for `densities` (exact bits) of the experiment `fingerprint`.
    pub async fn spectrum(
        &self,
        fingerprint: &str,
        densities: &[f64],
    ) -> Result<Option<proto::EvaluationResponse>> {
        let text: Option<String> = sqlx::query_scalar(
            "SELECT response FROM spectra WHERE fingerprint = ? AND densities = ?",
        )
        .bind(fingerprint)
        .bind(bits::encode(densities))
        .fetch_optional(&self.pool)
        .await?;
        text.map(|t| serde_json::from_str(&t).map_err(|e| corrupt("spectra.response", e)))
            .transpose()
    }

    /// Keeps `response` (which must carry its spectrum) as the answer for `densities`; a
    /// point stored before keeps its first answer (the same bits: workers are
    /// deterministic).
    pub async fn put_spectrum(
        &self,
        fingerprint: &str,
        densities: &[f64],
        response: &proto::EvaluationResponse,
        worker: &str,
    ) -> Result<()> {
        if response.spectrum.is_none() {
            return Err(Error::Internal(
                "put_spectrum: a response without its spectrum".into(),
            ));
        }
        let json = serde_json::to_string(response)
            .map_err(|e| Error::Internal(format!("spectra.response: {e}")))?;
        let _w = self.write.lock().await;
        sqlx::query(
            "INSERT INTO spectra (fingerprint, densities, response, worker, created_at)
             VALUES (?, ?, ?, ?, ?)
             ON CONFLICT (fingerprint, densities) DO NOTHING",
        )
        .bind(fingerprint)
        .bind(bits::encode(densities))
        .bind(json)
        .bind(worker)
        .bind(proto::timestamp::now())
        .execute(&self.pool)
        .await?;
        Ok(())
    }
}
