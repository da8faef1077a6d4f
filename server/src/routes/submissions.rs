//! Submissions: upload, the team's list, one submission's status and results, cancel. The
//! rules are in [`crate::submissions`].

use axum::Json;
use axum::extract::{Path, State};
use axum::http::{HeaderMap, StatusCode};
use serde::Serialize;

use crate::auth::{CurrentUser, TeamMember};
use crate::domain::SubmissionStatus;
use crate::error::{ApiError, ApiResult};
use crate::state::AppState;
pub use crate::submissions::SubmissionListItem;
use crate::submissions::{
    SubmissionResponse, admit, cancel_submission, describe, existing, submit_form, team_list,
    visible_submission,
};
use crate::upload::multipart::{self, Upload};

/// The answer to an upload or a cancel: the submission and its status.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct StatusResponse {
    pub id: String,
    pub status: SubmissionStatus,
}

/// `POST /api/v1/tracks/{track}/submissions` (team member, multipart). Honours
/// `Idempotency-Key`: the same key returns the first submission again.
pub async fn create(
    State(state): State<AppState>,
    who: TeamMember,
    Path(slug): Path<String>,
    headers: HeaderMap,
    Upload(body): Upload,
) -> ApiResult<(StatusCode, Json<StatusResponse>)> {
    let key = headers
        .get("idempotency-key")
        .and_then(|v| v.to_str().ok())
        .map(str::to_owned);
    if key.as_ref().is_some_and(|k| k.is_empty() || k.len() > 200) {
        return Err(ApiError::BadRequest(
            "Idempotency-Key must be 1 to 200 characters".into(),
        ));
    }
    // A repeated key is answered with the first submission, without storing the body again
    // (it is read to its end first: [`multipart::drain`]).
    if let Some(prev) = existing(&state, who.team.id, key.as_deref()).await? {
        multipart::drain(body).await;
        let (id, status) = (prev.id, prev.status);
        return Ok((StatusCode::ACCEPTED, Json(StatusResponse { id, status })));
    }
    let track = admit(&state, &who, &slug).await?;
    let form = multipart::read(&state.store, body).await?;
    let id = submit_form(&state, &who, &track, form, key.as_deref()).await?;
    let status = SubmissionStatus::Queued;
    Ok((StatusCode::ACCEPTED, Json(StatusResponse { id, status })))
}

/// `GET /api/v1/submissions/{id}`.
pub async fn show(
    State(state): State<AppState>,
    CurrentUser { user, .. }: CurrentUser,
    Path(id): Path<String>,
) -> ApiResult<Json<SubmissionResponse>> {
    let sub = visible_submission(&state, &user, &id).await?;
    Ok(Json(describe(&state, &sub, user.is_organiser).await?))
}

/// `GET /api/v1/submissions`: the caller's team's submissions, newest first, with their
/// scores and where they stand on the leaderboards.
pub async fn list(
    State(state): State<AppState>,
    who: TeamMember,
) -> ApiResult<Json<Vec<SubmissionListItem>>> {
    Ok(Json(team_list(&state, who.team.id, false).await?))
}

/// `POST /api/v1/submissions/{id}/cancel`.
pub async fn cancel(
    State(state): State<AppState>,
    CurrentUser { user, .. }: CurrentUser,
    Path(id): Path<String>,
) -> ApiResult<Json<StatusResponse>> {
    cancel_submission(&state, &user, &id).await?;
    let status = SubmissionStatus::Cancelled;
    Ok(Json(StatusResponse { id, status }))
}

/// `PATCH /api/v1/submissions/{id}/metadata`: its team (until the close) or an organiser
/// changes the method's name, description, links or Table-2 fields.
pub async fn edit(
    State(state): State<AppState>,
    CurrentUser { user, .. }: CurrentUser,
    Path(id): Path<String>,
    crate::routes::JsonBody(change): crate::routes::JsonBody<crate::submissions::MetadataChange>,
) -> ApiResult<Json<crate::domain::Metadata>> {
    let sub = crate::submissions::edit_metadata(&state, &user, &id, change).await?;
    Ok(Json(sub.metadata))
}

/// `POST /api/v1/submissions/{id}/withdrawal`: whether it is withdrawn from the leaderboard.
#[derive(Debug, Clone, serde::Deserialize, Serialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Withdrawal {
    pub withdrawn: bool,
}

/// `POST /api/v1/submissions/{id}/withdrawal`: its team withdraws it from the leaderboard
/// (`true`) or puts it back (`false`), until the close.
pub async fn withdrawal(
    State(state): State<AppState>,
    who: TeamMember,
    Path(id): Path<String>,
    crate::routes::JsonBody(w): crate::routes::JsonBody<Withdrawal>,
) -> ApiResult<Json<Withdrawal>> {
    let sub = crate::submissions::withdraw(&state, &who, &id, w.withdrawn).await?;
    Ok(Json(Withdrawal {
        withdrawn: sub.withdrawn,
    }))
}

/// `GET /api/v1/submissions/{id}/files.zip`: the files its team uploaded (`<sequence>.<ext>`),
/// for its team and organisers.
pub async fn files_zip(
    State(state): State<AppState>,
    CurrentUser { user, .. }: CurrentUser,
    Path(id): Path<String>,
) -> ApiResult<axum::response::Response> {
    let sub = visible_submission(&state, &user, &id).await?;
    let file = crate::archive::submission_zip(&state, &sub.id).await?;
    crate::archive::zip_download(file, &format!("{}-{}.zip", sub.track_slug, sub.id))
}
