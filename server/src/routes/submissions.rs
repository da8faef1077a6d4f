//! Submissions: upload, the team's list, one submission's status and results, cancel.

use std::collections::BTreeMap;

use axum::Json;
use axum::extract::{Path, State};
use axum::http::{HeaderMap, StatusCode};
use serde::{Deserialize, Serialize};

use crate::auth::{CurrentUser, TeamMember};
use crate::clock::rfc3339;
use crate::db::submissions::{self, Metadata, SubmissionRow};
use crate::db::{jobs, results, sequences, tracks};
use crate::error::{ApiError, ApiResult};
use crate::ranking;
use crate::routes::leaderboard::shown;
use crate::routes::multipart;
use crate::state::AppState;
use crate::submit;
use crate::tracks::visible_track;
use crate::upload::{self, ExpectedSequence};

/// Reads the Table-2 metadata fields of a form (the method defaults to the team's name).
pub fn metadata_from(form: &multipart::Form, team: &str) -> Metadata {
    let method = form.text("method");
    Metadata {
        method: if method.is_empty() {
            team.to_owned()
        } else {
            method
        },
        description: form.text("description"),
        paper_url: form.text("paper_url"),
        code_url: form.text("code_url"),
        odometry_type: form.text("odometry_type"),
        sensors: form.text("sensors"),
        hardware: form.text("hardware"),
        runtime_ms: form.text("runtime_ms"),
        cpu_gpu: form.text("cpu_gpu"),
        ram: form.text("ram"),
    }
}

/// The expected sequences of a track, for validation.
///
/// # Errors
/// Database errors.
pub async fn expected(state: &AppState, track_id: i64) -> ApiResult<Vec<ExpectedSequence>> {
    Ok(sequences::of_track(state.db.pool(), track_id)
        .await?
        .into_iter()
        .map(|s| ExpectedSequence {
            id: s.id,
            slug: s.slug,
            gt_poses: usize::try_from(s.poses).ok(),
        })
        .collect())
}

/// Validates and queues a submission from a parsed form; returns its id.
///
/// # Errors
/// 404 track, 409 closed, 429 over the limit, 422 bad files (all problems listed).
pub async fn submit_form(
    state: &AppState,
    who: &TeamMember,
    slug: &str,
    mut form: multipart::Form,
    key: Option<&str>,
) -> ApiResult<String> {
    let track = visible_track(state, slug, who.user.is_organiser).await?;
    if let Some(prev) = submit::existing(state, who.team.id, key).await? {
        return Ok(prev.id);
    }
    state.limiter.check(
        crate::ratelimit::UPLOAD,
        &format!("team {}", who.team.id),
        state.now(),
    )?;
    submit::check_window(&track, state.now())?;
    submit::check_quota(state.db.pool(), &track, who.team.id, state.now()).await?;
    let metadata = metadata_from(&form, &who.team.name);
    let files = form.take_files("file");
    let expected = expected(state, track.id).await?;
    let (store, limit, max_poses) = (
        state.store.clone(),
        state.config.unzip_limit(),
        track.params().max_poses,
    );
    let accepted = tokio::task::spawn_blocking(move || {
        let files = upload::expand(&store, files, limit)?;
        upload::validate_submission(&expected, files, max_poses)
    })
    .await
    .map_err(ApiError::internal)??;
    submit::create(state, who, &track, &metadata, accepted, key, false).await
}

/// `POST /api/v1/tracks/{track}/submissions` (team member, multipart). Honours
/// `Idempotency-Key`: the same key returns the first submission again.
pub async fn create(
    State(state): State<AppState>,
    who: TeamMember,
    Path(slug): Path<String>,
    headers: HeaderMap,
    crate::routes::multipart::Upload(body): crate::routes::multipart::Upload,
) -> ApiResult<(StatusCode, Json<serde_json::Value>)> {
    let key = headers
        .get("idempotency-key")
        .and_then(|v| v.to_str().ok())
        .map(str::to_owned);
    if key.as_ref().is_some_and(|k| k.is_empty() || k.len() > 200) {
        return Err(ApiError::BadRequest(
            "Idempotency-Key must be 1 to 200 characters".into(),
        ));
    }
    if let Some(prev) = submit::existing(&state, who.team.id, key.as_deref()).await? {
        return Ok((
            StatusCode::ACCEPTED,
            Json(serde_json::json!({"id": prev.id, "status": prev.status})),
        ));
    }
    let form = multipart::read(&state.store, body).await?;
    let id = submit_form(&state, &who, &slug, form, key.as_deref()).await?;
    Ok((
        StatusCode::ACCEPTED,
        Json(serde_json::json!({"id": id, "status": "queued"})),
    ))
}

/// One sequence of a submission.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct SequenceResult {
    pub status: String,
    pub error: Option<String>,
    pub ate: Option<f64>,
    pub r_p: Option<f64>,
    pub r_r: Option<f64>,
    /// The full `slamboard eval --json` report: organisers and `full` tracks only.
    pub report: Option<serde_json::Value>,
}

/// A submission (SPEC 5).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct SubmissionResponse {
    pub id: String,
    pub track: String,
    pub team: String,
    pub status: String,
    pub error: Option<String>,
    pub created_at: String,
    pub finished_at: Option<String>,
    pub complete: Option<bool>,
    pub summary: Option<serde_json::Value>,
    pub sequences: BTreeMap<String, SequenceResult>,
    pub metadata: Metadata,
    pub hidden: bool,
    pub baseline: bool,
    pub flagged: bool,
    pub evaluator_version: Option<String>,
}

/// Builds a submission's response for a caller; `full` gives reports and full precision.
///
/// # Errors
/// Database errors.
pub async fn describe(
    state: &AppState,
    sub: &SubmissionRow,
    organiser: bool,
) -> ApiResult<SubmissionResponse> {
    let track = tracks::by_id(state.db.pool(), sub.track_id)
        .await?
        .ok_or_else(|| ApiError::not_found("track"))?;
    let seqs = sequences::of_track(state.db.pool(), track.id).await?;
    let res = results::of_submission(state.db.pool(), &sub.id).await?;
    let full = organiser || track.full_diagnostics();
    let r = |v: f64| if full { v } else { shown(&track, v) };
    let finished = matches!(sub.status.as_str(), "done" | "failed");
    let mut out = BTreeMap::new();
    if finished {
        for q in &seqs {
            let entry = match res.iter().find(|x| x.sequence_id == q.id) {
                Some(x) => SequenceResult {
                    status: x.status.clone(),
                    error: x.error.clone(),
                    ate: x.ate.map(r),
                    r_p: x.r_p.map(r),
                    r_r: x.r_r.map(r),
                    report: if full {
                        x.report
                            .as_deref()
                            .and_then(|j| serde_json::from_str(j).ok())
                    } else {
                        None
                    },
                },
                None => SequenceResult {
                    status: "missing".into(),
                    error: None,
                    ate: None,
                    r_p: None,
                    r_r: None,
                    report: None,
                },
            };
            out.insert(q.slug.clone(), entry);
        }
    }
    let summary = (sub.status == "done").then(|| ranking::summarize(&track, &seqs, sub, &res));
    Ok(SubmissionResponse {
        id: sub.id.clone(),
        track: sub.track_slug.clone(),
        team: sub.team_name.clone(),
        status: sub.status.clone(),
        error: sub.error.clone(),
        created_at: rfc3339(sub.created_at),
        finished_at: sub.finished_at.map(rfc3339),
        complete: summary.as_ref().map(|s| s.complete),
        summary: summary
            .map(|s| serde_json::json!({"ate": s.ate.map(r), "r_p": r(s.r_p), "r_r": r(s.r_r)})),
        sequences: out,
        metadata: sub.metadata(),
        hidden: sub.hidden,
        baseline: sub.baseline,
        flagged: sub.flagged,
        evaluator_version: sub.evaluator_version.clone(),
    })
}

/// The submission `id` if the caller may see it: its team's members and organisers. Others
/// get a 404, as for a submission that does not exist.
///
/// # Errors
/// 404.
pub async fn visible_submission(
    state: &AppState,
    user: &crate::db::users::UserRow,
    id: &str,
) -> ApiResult<SubmissionRow> {
    let sub = submissions::by_id(state.db.pool(), id)
        .await?
        .ok_or_else(|| ApiError::not_found("submission"))?;
    if user.is_organiser {
        return Ok(sub);
    }
    let team = crate::db::teams::of_user(state.db.pool(), user.id).await?;
    match team {
        Some(t) if t.id == sub.team_id => Ok(sub),
        _ => Err(ApiError::not_found("submission")),
    }
}

/// `GET /api/v1/submissions/{id}`.
pub async fn show(
    State(state): State<AppState>,
    CurrentUser { user }: CurrentUser,
    Path(id): Path<String>,
) -> ApiResult<Json<SubmissionResponse>> {
    let sub = visible_submission(&state, &user, &id).await?;
    Ok(Json(describe(&state, &sub, user.is_organiser).await?))
}

/// `GET /api/v1/submissions`: the caller's team's submissions, newest first.
pub async fn list(
    State(state): State<AppState>,
    who: TeamMember,
) -> ApiResult<Json<Vec<serde_json::Value>>> {
    let subs = submissions::of_team(state.db.pool(), who.team.id).await?;
    Ok(Json(
        subs.iter()
            .map(|s| {
                serde_json::json!({"id": s.id, "track": s.track_slug, "method": s.method, "status": s.status,
                    "created_at": rfc3339(s.created_at), "finished_at": s.finished_at.map(rfc3339)})
            })
            .collect(),
    ))
}

/// Cancels a queued submission (its team, or an organiser).
///
/// # Errors
/// 404 when not visible, 409 when it is no longer queued.
pub async fn cancel_submission(
    state: &AppState,
    user: &crate::db::users::UserRow,
    id: &str,
) -> ApiResult<()> {
    let sub = visible_submission(state, user, id).await?;
    let now = state.now();
    let mut tx = state.db.begin_write().await?;
    let current = submissions::by_id(&mut *tx, &sub.id)
        .await?
        .ok_or_else(|| ApiError::not_found("submission"))?;
    if current.status != "queued" {
        return Err(ApiError::Conflict(format!(
            "submission {} is {}; only queued submissions can be cancelled",
            sub.id, current.status
        )));
    }
    submissions::set_status(&mut *tx, &sub.id, "cancelled", None, Some(now), None).await?;
    jobs::finish(&mut *tx, &sub.id, "cancelled", None, now).await?;
    tx.commit().await?;
    state.boards.bump();
    Ok(())
}

/// `POST /api/v1/submissions/{id}/cancel`.
pub async fn cancel(
    State(state): State<AppState>,
    CurrentUser { user }: CurrentUser,
    Path(id): Path<String>,
) -> ApiResult<Json<serde_json::Value>> {
    cancel_submission(&state, &user, &id).await?;
    Ok(Json(serde_json::json!({"id": id, "status": "cancelled"})))
}
