//! Organiser operations: rescore, hide / flag / baseline, the queue, a track's submissions.

use crate::auth::Organiser;
use crate::clock::rfc3339;
use crate::db::{jobs, submissions};
use crate::error::ApiResult;
use crate::routes::JsonBody;
use crate::state::AppState;
use crate::submissions::{FlagChange, rescore_track};
use crate::tracks::visible_track;
use axum::Json;
use axum::extract::{Path, State};
use axum::http::StatusCode;

/// `POST /api/v1/tracks/{track}/rescore`.
pub async fn rescore(
    State(state): State<AppState>,
    _: Organiser,
    Path(slug): Path<String>,
) -> ApiResult<(StatusCode, Json<serde_json::Value>)> {
    let track = visible_track(&state, &slug, true).await?;
    let n = rescore_track(&state, track.id).await?;
    Ok((
        StatusCode::ACCEPTED,
        Json(serde_json::json!({"track": slug, "queued": n})),
    ))
}

/// `PATCH /api/v1/submissions/{id}` (organiser): hide, flag, mark as baseline.
pub async fn set_flags(
    State(state): State<AppState>,
    _: Organiser,
    Path(id): Path<String>,
    JsonBody(change): JsonBody<FlagChange>,
) -> ApiResult<Json<serde_json::Value>> {
    let sub = crate::submissions::set_flags(&state, &id, change).await?;
    Ok(Json(
        serde_json::json!({"id": id, "hidden": sub.hidden, "baseline": sub.baseline, "flagged": sub.flagged}),
    ))
}

/// `GET /api/v1/queue` (organiser): jobs by state and the most recent ones.
pub async fn queue(
    State(state): State<AppState>,
    _: Organiser,
) -> ApiResult<Json<serde_json::Value>> {
    let counts: serde_json::Map<String, serde_json::Value> = jobs::counts(state.db.pool())
        .await?
        .into_iter()
        .map(|(k, v)| (k, serde_json::Value::from(v)))
        .collect();
    let recent: Vec<serde_json::Value> = jobs::recent(state.db.pool(), 100)
        .await?
        .into_iter()
        .map(|j| {
            let duration_ms = j.started_at.zip(j.finished_at).map(|(a, b)| b - a);
            serde_json::json!({"submission_id": j.submission_id, "state": j.state, "attempts": j.attempts, "worker": j.worker,
                "last_error": j.last_error, "enqueued_at": rfc3339(j.enqueued_at), "duration_ms": duration_ms})
        })
        .collect();
    Ok(Json(serde_json::json!({"counts": counts, "jobs": recent})))
}

/// `GET /api/v1/tracks/{track}/submissions` (organiser): every submission of a track.
pub async fn track_submissions(
    State(state): State<AppState>,
    _: Organiser,
    Path(slug): Path<String>,
) -> ApiResult<Json<Vec<serde_json::Value>>> {
    let track = visible_track(&state, &slug, true).await?;
    let subs = submissions::of_track(state.db.pool(), track.id).await?;
    Ok(Json(
        subs.iter()
            .map(|s| {
                serde_json::json!({"id": s.id, "team": s.team_name, "method": s.metadata.method, "status": s.status, "hidden": s.hidden,
                    "baseline": s.baseline, "flagged": s.flagged, "created_at": rfc3339(s.created_at)})
            })
            .collect(),
    ))
}
