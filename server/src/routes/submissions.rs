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
