//! What a stored campaign looks like to its readers: [`view`] (`GET /v1/campaigns/{id}`)
//! and the stored answers of its fixed evaluations ([`fixed_responses`], for reports).

use super::Campaign;
use crate::error::{Error, Result};
use crate::store::{CampaignRecord, Store};

/// The campaign as `GET /v1/campaigns/{id}` shows it.
pub async fn view(store: &Store, c: &CampaignRecord) -> Result<proto::CampaignView> {
    let mut views = views(store, std::slice::from_ref(c)).await?;
    views
        .pop()
        .ok_or_else(|| Error::Internal(format!("no view of campaign {}", c.id)))
}

/// The views of `campaigns`, in their order, from three statements whatever their number:
/// their entries with their jobs, their fixed evaluations, and nothing per row.
pub async fn views(
    store: &Store,
    campaigns: &[CampaignRecord],
) -> Result<Vec<proto::CampaignView>> {
    let ids: Vec<String> = campaigns.iter().map(|c| c.id.clone()).collect();
    let entries = store.campaign_entries(&ids).await?;
    let fixed = store.fixed_of_campaigns(&ids).await?;
    let mut out = Vec::with_capacity(campaigns.len());
    for c in campaigns {
        // The paper's delta of each entry, from the file as submitted (a source that no
        // longer parses shows none).
        let parsed = Campaign::parse(&c.source).ok();
        let entry_of = |entry: &str| {
            parsed
                .as_ref()
                .and_then(|p| p.jobs.iter().find(|j| j.id == entry))
        };
        let jobs: Vec<proto::CampaignJobView> = entries
            .iter()
            .filter(|(cid, ..)| *cid == c.id)
            .map(|(_, entry, job, rows)| proto::CampaignJobView {
                entry: entry.clone(),
                job_id: job.id.clone(),
                status: job.status,
                nfev: job.result.as_ref().map_or(*rows, |r| r.nfev),
                fun: job.result.as_ref().map(|r| r.fun),
                paper_delta: entry_of(entry).and_then(|j| j.paper_delta),
                group: entry_of(entry).map(|j| j.group.clone()),
                run: entry_of(entry).and_then(|j| j.run),
            })
            .collect();
        let fixed: Vec<proto::FixedView> = fixed
            .iter()
            .filter(|f| f.campaign_id == c.id)
            .map(|f| proto::FixedView {
                entry: f.entry.clone(),
                status: f.status,
                error: f.error.clone(),
            })
            .collect();
        let status = proto::CampaignStatus::of(
            &jobs.iter().map(|j| j.status).collect::<Vec<_>>(),
            &fixed.iter().map(|f| f.status).collect::<Vec<_>>(),
        );
        out.push(proto::CampaignView {
            id: c.id.clone(),
            name: c.name.clone(),
            figure: c.figure.clone(),
            description: c.description.clone(),
            status,
            created_at: c.created_at.clone(),
            updated_at: c.updated_at.clone(),
            jobs,
            fixed,
        });
    }
    Ok(out)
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
