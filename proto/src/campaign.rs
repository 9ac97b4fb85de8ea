//! The coordinator's campaigns (an addition to API.md, documented in the repository's
//! README): `POST /v1/campaigns` takes a campaign file (TOML, `examples/README.md`) and
//! answers with a [`CampaignView`]; `GET /v1/campaigns` lists them, newest first,
//! `GET /v1/campaigns/{id}` shows one.
//!
//! Views only (the request is TOML text, not JSON); they accept unknown fields.

use serde::{Deserialize, Serialize};

use crate::job::JobStatus;

/// A campaign as the coordinator shows it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct CampaignView {
    /// Opaque campaign id.
    pub id: String,
    /// The file's `name`: a campaign's identity (a second submission of the same name
    /// updates this campaign).
    pub name: String,
    /// The file's `figure`: `table1`, `fig2`, `fig3`, `fig6` or `other`.
    #[cfg_attr(feature = "openapi", schema(schema_with = figure_schema))]
    pub figure: String,
    /// The file's `description`.
    pub description: String,
    /// `running` while a job is queued or running or a fixed evaluation is pending;
    /// then `succeeded` if every job succeeded and every fixed evaluation is done, else
    /// `failed`.
    pub status: CampaignStatus,
    /// RFC 3339 UTC time of the first submission.
    #[cfg_attr(feature = "openapi", schema(format = DateTime))]
    pub created_at: String,
    /// RFC 3339 UTC time of the last submission.
    #[cfg_attr(feature = "openapi", schema(format = DateTime))]
    pub updated_at: String,
    /// The searches (`[[job]]` entries), in file order.
    pub jobs: Vec<CampaignJobView>,
    /// The fixed evaluations (`[[fixed]]` entries), in file order.
    pub fixed: Vec<FixedView>,
}

/// One `[[job]]` entry of a campaign and the job it runs as.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct CampaignJobView {
    /// The entry's `id` (also the job's name).
    pub entry: String,
    /// The job (`GET /v1/jobs/{job_id}`).
    pub job_id: String,
    /// The job's status.
    pub status: JobStatus,
    /// Its evaluations so far.
    pub nfev: u64,
    /// `delta`, the result's `fun`, once the job succeeded; else `null`.
    #[serde(default)]
    #[cfg_attr(feature = "openapi", schema(required = true))]
    pub fun: Option<f64>,
    /// The paper's `delta` for this search when the campaign file gives it
    /// (`paper_delta`), else `null`: Table 1 side by side.
    #[serde(default)]
    #[cfg_attr(feature = "openapi", schema(required = true))]
    pub paper_delta: Option<f64>,
    /// The entry's group (jobs of one group share a column; one Θ matrix each), from the
    /// file as submitted; `null` when the stored file no longer parses.
    #[serde(default)]
    #[cfg_attr(feature = "openapi", schema(required = true))]
    pub group: Option<String>,
    /// The paper's run number when the file gives it (`run`), else `null`.
    #[serde(default)]
    #[cfg_attr(feature = "openapi", schema(required = true))]
    pub run: Option<u32>,
}

/// One `[[fixed]]` entry of a campaign: one density vector evaluated once, no search.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct FixedView {
    /// The entry's `id`.
    pub entry: String,
    /// `pending`, `done` or `failed`.
    pub status: FixedStatus,
    /// Why it failed, else `null`.
    #[serde(default)]
    #[cfg_attr(feature = "openapi", schema(required = true))]
    pub error: Option<String>,
}

/// Where a campaign is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum CampaignStatus {
    /// Something is still queued, running or pending.
    Running,
    /// Every job succeeded and every fixed evaluation is done.
    Succeeded,
    /// Nothing runs any more, and a job did not succeed or a fixed evaluation failed.
    Failed,
}

/// Where a fixed evaluation is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum FixedStatus {
    /// Not answered yet (waiting for or on a worker).
    Pending,
    /// Answered; its response is stored.
    Done,
    /// The worker pool gave up on it, or the simulation went unstable.
    Failed,
}

impl FixedStatus {
    /// Every status.
    pub const ALL: [FixedStatus; 3] =
        [FixedStatus::Pending, FixedStatus::Done, FixedStatus::Failed];

    /// The wire name, e.g. `"pending"` (also for storage).
    pub fn as_str(self) -> &'static str {
        match self {
            FixedStatus::Pending => "pending",
            FixedStatus::Done => "done",
            FixedStatus::Failed => "failed",
        }
    }
}

crate::names::wire_names!(FixedStatus, "fixed evaluation status");

/// The names a campaign file's `figure` takes ([`CampaignView::figure`], a plain string here:
/// the coordinator owns the set and its test checks it against this list).
pub const FIGURES: [&str; 5] = ["table1", "fig2", "fig3", "fig6", "other"];

/// [`CampaignView::figure`]'s schema: a string, one of [`FIGURES`].
#[cfg(feature = "openapi")]
fn figure_schema() -> utoipa::openapi::Object {
    utoipa::openapi::ObjectBuilder::new()
        .schema_type(utoipa::openapi::schema::Type::String)
        .description(Some(
            "The file's `figure`: `table1`, `fig2`, `fig3`, `fig6` or `other`.",
        ))
        .enum_values(Some(FIGURES))
        .build()
}

impl CampaignStatus {
    /// The campaign's status from its entries' ([`CampaignView::status`]).
    pub fn of(jobs: &[JobStatus], fixed: &[FixedStatus]) -> CampaignStatus {
        if jobs.iter().any(|s| !s.is_terminal()) || fixed.contains(&FixedStatus::Pending) {
            CampaignStatus::Running
        } else if jobs.iter().all(|s| *s == JobStatus::Succeeded)
            && fixed.iter().all(|s| *s == FixedStatus::Done)
        {
            CampaignStatus::Succeeded
        } else {
            CampaignStatus::Failed
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn status_names_round_trip_and_summarise() {
        for s in FixedStatus::ALL {
            assert_eq!(s.as_str().parse::<FixedStatus>(), Ok(s));
        }
        assert!("done ".parse::<FixedStatus>().is_err());
        use CampaignStatus as C;
        use FixedStatus as F;
        use JobStatus as J;
        assert_eq!(C::of(&[], &[]), C::Succeeded);
        assert_eq!(C::of(&[J::Succeeded], &[F::Pending]), C::Running);
        assert_eq!(C::of(&[J::Queued], &[F::Done]), C::Running);
        assert_eq!(C::of(&[J::Succeeded], &[F::Done]), C::Succeeded);
        assert_eq!(C::of(&[J::Cancelled], &[F::Done]), C::Failed);
        assert_eq!(C::of(&[J::Succeeded], &[F::Failed]), C::Failed);
    }
}
