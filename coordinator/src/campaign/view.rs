//! What a stored campaign looks like to its readers: [`view`] (`GET /v1/campaigns/{id}`)
//! and the stored answers of its fixed evaluations ([`fixed_responses`], for reports).

use super::Campaign;
use crate::error::{Error, Result};
use crate::store::{CampaignRecord, Store};

/// The campaign as `GET /v1/campaigns/{id}` shows it.
pub async fn view(store: &Store, c: &CampaignRecord) -> Result<proto::CampaignView> {
    let mut jobs = Vec::new();
    for (entry, job_id) in store.campaign_jobs(&c.id).await? {
        let rec = store
            .job(&job_id)
            .await?
            .ok_or_else(|| Error::Corrupt(format!("campaign_jobs: no job {job_id}")))?;
        let view = crate::jobs::view::stored_view(store, &rec).await?;
        jobs.push(proto::CampaignJobView {
            entry,
            job_id,
            status: view.status,
            nfev: view.nfev,
            fun: view.result.map(|r| r.fun),
        });
    }
    let fixed: Vec<proto::FixedView> = store
        .fixed_evaluations(&c.id)
        .await?
        .into_iter()
        .map(|f| proto::FixedView {
            entry: f.entry,
            status: f.status,
            error: f.error,
        })
        .collect();
    let status = proto::CampaignStatus::of(
        &jobs.iter().map(|j| j.status).collect::<Vec<_>>(),
        &fixed.iter().map(|f| f.status).collect::<Vec<_>>(),
    );
    Ok(proto::CampaignView {
        id: c.id.clone(),
        name: c.name.clone(),
        figure: c.figure.clone(),
        description: c.description.clone(),
        status,
        created_at: c.created_at.clone(),
        updated_at: c.updated_at.clone(),
        jobs,
        fixed,
    })
}

/// The stored answer of every fixed evaluation of `campaign` (in its order): the worker's
/// response when the campaign of that name holds one for the entry's very request, else
/// `None` (not run yet, failed, or stored for a request the entry no longer makes).
pub async fn fixed_responses(
    store: &Store,
    campaign: &Campaign,
) -> Result<Vec<Option<proto::EvaluationResponse>>> {
    let rows = match store.campaign_by_name(&campaign.name).await? {
        Some(c) => store.fixed_evaluations(&c.id).await?,
        None => Vec::new(),
    };
    let mut out = Vec::with_capacity(campaign.fixed.len());
    for f in &campaign.fixed {
        let request = f.request_json()?;
        let stored = rows
            .iter()
            .find(|r| r.entry == f.id && r.request == request)
            .and_then(|r| r.response.as_deref());
        out.push(match stored {
            None => None,
            Some(json) => Some(serde_json::from_str(json).map_err(|e| {
                Error::Corrupt(format!("fixed_evaluations.response of {}: {e}", f.id))
            })?),
        });
    }
    Ok(out)
}
