//! Organiser operations: rescore, hide / flag / baseline, the queue, a track's submissions.

use axum::Json;
use axum::extract::{Path, State};
use axum::http::StatusCode;
use serde::Deserialize;

use crate::auth::Organiser;
use crate::clock::rfc3339;
use crate::db::{jobs, submissions};
use crate::error::{ApiError, ApiResult};
use crate::routes::JsonBody;
use crate::state::AppState;
use crate::tracks::visible_track;

/// Queues every finished submission of a track again, to be scored with the current evaluator
/// and the track's current parameters; returns how many.
///
/// # Errors
/// Database errors.
pub async fn rescore_track(state: &AppState, track_id: i64) -> ApiResult<usize> {
    let now = state.now();
    let mut tx = state.db.begin_write().await?;
    let ids = submissions::rescorable(&mut *tx, track_id).await?;
    for id in &ids {
        submissions::set_status(&mut *tx, id, "queued", None, None, None).await?;
        jobs::enqueue(&mut *tx, id, now).await?;
    }
    tx.commit().await?;
    state.boards.bump();
    state.jobs_ready.notify_one();
    Ok(ids.len())
}

/// Sets a submission's organiser flags (the leaderboards follow at once).
///
/// # Errors
/// Database errors.
pub async fn set_submission_flags(
    state: &AppState,
    id: &str,
    hidden: bool,
    baseline: bool,
    flagged: bool,
) -> ApiResult<()> {
    submissions::set_flags(state.db.pool(), id, hidden, baseline, flagged).await?;
    state.boards.bump();
    Ok(())
}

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

/// `PATCH /api/v1/submissions/{id}` body: the flags to change.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Flags {
    pub hidden: Option<bool>,
    pub baseline: Option<bool>,
    pub flagged: Option<bool>,
}

/// `PATCH /api/v1/submissions/{id}` (organiser): hide, flag, mark as baseline.
pub async fn set_flags(
    State(state): State<AppState>,
    _: Organiser,
    Path(id): Path<String>,
    JsonBody(f): JsonBody<Flags>,
) -> ApiResult<Json<serde_json::Value>> {
    let sub = submissions::by_id(state.db.pool(), &id)
        .await?
        .ok_or_else(|| ApiError::not_found("submission"))?;
    let (hidden, baseline, flagged) = (
        f.hidden.unwrap_or(sub.hidden),
        f.baseline.unwrap_or(sub.baseline),
        f.flagged.unwrap_or(sub.flagged),
    );
    set_submission_flags(&state, &id, hidden, baseline, flagged).await?;
    Ok(Json(
        serde_json::json!({"id": id, "hidden": hidden, "baseline": baseline, "flagged": flagged}),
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
                serde_json::json!({"id": s.id, "team": s.team_name, "method": s.method, "status": s.status, "hidden": s.hidden,
                    "baseline": s.baseline, "flagged": s.flagged, "created_at": rfc3339(s.created_at)})
            })
            .collect(),
    ))
}
