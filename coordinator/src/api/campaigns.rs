//! The campaign routes: submit a campaign file, list and show campaigns, their reports.

use axum::extract::{Path, State};
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use axum::Json;

use super::{jobs, tar_response, ApiQuery, TomlText};
use crate::app::App;
use crate::campaign::{self, Campaign};
use crate::error::Result;

/// Submit a campaign (TOML, `examples/README.md`): every job is found by its canonical
/// request or created (a failed or cancelled one resumed), the campaign stored, and every
/// fixed evaluation not stored yet started on the pool. A name already stored updates that
/// campaign (200): its source is replaced, nothing stored is simulated again.
#[utoipa::path(post, path = "/v1/campaigns", tag = "campaigns",
    request_body(content(
        (String = "application/toml"),
        (String = "text/plain"),
    ), description = "The campaign file, TOML"),
    responses(
        (status = 201, description = "A new campaign, its jobs queued or running", body = proto::CampaignView),
        (status = 200, description = "The campaign of that name, updated", body = proto::CampaignView),
        (status = 400, description = "Malformed TOML, unknown field, invalid entry (the message names it)", body = proto::ErrorBody),
        (status = 413, description = "Body over the cap, or a column over the workers' cap", body = proto::ErrorBody),
        (status = 415, description = "Not sent as TOML", body = proto::ErrorBody),
    ))]
pub(super) async fn create_campaign(
    State(app): State<App>,
    TomlText(text): TomlText,
) -> Result<(StatusCode, Json<proto::CampaignView>)> {
    let parsed = Campaign::parse(&text)?;
    let submitted = app.campaigns().submit(&parsed).await?;
    let view = campaign::view(app.store(), &submitted.campaign).await?;
    let status = if submitted.created {
        StatusCode::CREATED
    } else {
        StatusCode::OK
    };
    Ok((status, Json(view)))
}

/// Campaigns, newest first, filtered and paged. A status filter is applied to each page
/// read (a campaign's status is its jobs'), so a filtered page may hold fewer than `limit`
/// while `x-next-cursor` says more may follow.
#[utoipa::path(get, path = "/v1/campaigns", tag = "campaigns",
    params(proto::ListQuery),
    responses(
        (status = 200, description = "One page of campaigns, newest first", body = Vec<proto::CampaignView>,
            headers(("x-next-cursor" = String, description = "The next page's cursor; absent on the last page"))),
        (status = 400, description = "Unknown status, bad limit or cursor, unknown parameter", body = proto::ErrorBody),
    ))]
pub(super) async fn list_campaigns(
    State(app): State<App>,
    ApiQuery(q): ApiQuery<proto::ListQuery>,
) -> Result<Response> {
    let status = jobs::list_status(&q, &["running", "succeeded", "failed"], |s| match s {
        "running" => Some(proto::CampaignStatus::Running),
        "succeeded" => Some(proto::CampaignStatus::Succeeded),
        "failed" => Some(proto::CampaignStatus::Failed),
        _ => None,
    })?;
    let limit = jobs::list_limit(&q)?;
    if let Some(c) = jobs::cursor(&q) {
        if app.store().campaign(c).await?.is_none() {
            return Err(jobs::bad_cursor("campaign", c));
        }
    }
    let page = app
        .store()
        .campaign_page(q.name.as_deref(), jobs::cursor(&q), limit + 1)
        .await?;
    let (page, next) = jobs::page_of(page, limit, |c| c.id.clone());
    let mut views = campaign::views(app.store(), &page).await?;
    if let Some(status) = status {
        views.retain(|v| v.status == status);
    }
    Ok(jobs::with_cursor(
        Json(views).into_response(),
        next.as_deref(),
    ))
}

/// One campaign.
#[utoipa::path(get, path = "/v1/campaigns/{id}", tag = "campaigns",
    params(("id" = String, Path, description = "Campaign id")),
    responses(
        (status = 200, description = "The campaign", body = proto::CampaignView),
        (status = 404, description = "No such campaign", body = proto::ErrorBody),
    ))]
pub(super) async fn get_campaign(
    State(app): State<App>,
    Path(id): Path<String>,
) -> Result<Json<proto::CampaignView>> {
    let c = app.store().existing_campaign(&id).await?;
    Ok(Json(campaign::view(app.store(), &c).await?))
}

/// The campaign's report folder (`coordinator report`) as a tar archive: `README.md` and
/// its PNG figures, of whatever is stored now (an unfinished campaign shows what there is).
#[utoipa::path(get, path = "/v1/campaigns/{id}/report", tag = "campaigns",
    params(("id" = String, Path, description = "Campaign id")),
    responses(
        (status = 200, description = "The report folder, files at the archive's root", content_type = "application/x-tar", body = String),
        (status = 404, description = "No such campaign", body = proto::ErrorBody),
    ))]
pub(super) async fn campaign_report(
    State(app): State<App>,
    Path(id): Path<String>,
) -> Result<Response> {
    Ok(tar_response(app.reports().campaign_archive(&id).await?))
}
