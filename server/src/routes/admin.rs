//! Organiser operations: rescore, hide / flag / baseline, the queue, a track's submissions.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::audit::Actor;
use crate::auth::Organiser;
use crate::clock::rfc3339;
use crate::db::jobs;
use crate::domain::{JobState, SubmissionStatus};
use crate::error::{ApiError, ApiResult};
use crate::routes::{JsonBody, QueryParams};
use crate::state::AppState;
use crate::submissions::FlagChange;
use crate::tracks::rescore_track;
use crate::tracks::visible_track;
use axum::Json;
use axum::extract::{Path, State};
use axum::http::StatusCode;

/// `POST /api/v1/tracks/{track}/rescore`.
pub async fn rescore(
    State(state): State<AppState>,
    org: Organiser,
    Path(slug): Path<String>,
) -> ApiResult<(StatusCode, Json<Rescored>)> {
    let track = visible_track(&state, &slug, true).await?;
    let queued = rescore_track(&state, &org.actor(), &track).await?;
    let body = Rescored {
        track: slug,
        queued,
    };
    Ok((StatusCode::ACCEPTED, Json(body)))
}

/// A rescore: how many submissions were queued again.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct Rescored {
    pub track: String,
    pub queued: usize,
}

/// A submission's organiser flags and its team's selection.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct Flags {
    pub id: String,
    pub hidden: bool,
    pub baseline: bool,
    pub flagged: bool,
    pub selected: bool,
}

/// `PATCH /api/v1/submissions/{id}`: organisers hide, flag, mark as baseline; a member of
/// its team selects it for the final ranking (`{"selected": true|false}`). One change may
/// not mix the two.
pub async fn set_flags(
    State(state): State<AppState>,
    who: crate::auth::CurrentUser,
    Path(id): Path<String>,
    JsonBody(change): JsonBody<FlagChange>,
) -> ApiResult<Json<Flags>> {
    let sub = match (change.has_flags(), change.selected) {
        (true, Some(_)) => {
            return Err(ApiError::Unprocessable(
                "send the organiser flags and the selection in separate requests".into(),
            ));
        }
        (true, None) | (false, None) => {
            if !who.user.is_organiser {
                return Err(ApiError::Forbidden(
                    "the hidden, baseline and flagged flags are for organisers".into(),
                ));
            }
            crate::submissions::set_flags(&state, &Actor::user(&who.user), &id, change).await?
        }
        (false, Some(selected)) => {
            let member = crate::auth::team_member(&state, who.user).await?;
            crate::submissions::select(&state, &member, &id, selected).await?
        }
    };
    Ok(Json(Flags {
        id,
        hidden: sub.hidden,
        baseline: sub.baseline,
        flagged: sub.flagged,
        selected: sub.selected,
    }))
}

/// One job of the queue.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct QueueJob {
    pub submission_id: String,
    pub team: String,
    pub track: String,
    pub method: String,
    pub state: JobState,
    pub attempts: i64,
    pub worker: Option<String>,
    pub last_error: Option<String>,
    pub enqueued_at: String,
    /// From claim to finish, for a finished job.
    pub duration_ms: Option<i64>,
}

/// The queue: jobs by state and the most recent jobs.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct QueueResponse {
    /// State name to number of jobs.
    pub counts: BTreeMap<String, i64>,
    /// Running and queued first, then the newest.
    pub jobs: Vec<QueueJob>,
}

/// Query of the queue: one state, one track.
#[derive(Debug, Default, serde::Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct QueueQuery {
    /// Only jobs in this state.
    pub state: Option<JobState>,
    /// Only jobs of this track (its slug).
    pub track: Option<String>,
}

/// `GET /api/v1/queue?state=&track=` (organiser): jobs by state and the 100 most recent ones
/// (of that state and track, where given).
pub async fn queue(
    State(state): State<AppState>,
    _: Organiser,
    QueryParams(q): QueryParams<QueueQuery>,
) -> ApiResult<Json<QueueResponse>> {
    let counts = jobs::counts(&state.db).await?.into_iter().collect();
    let track = q.track.as_deref().filter(|t| !t.is_empty());
    let jobs = jobs::recent(&state.db, q.state, track, 100)
        .await?
        .into_iter()
        .map(|j| QueueJob {
            duration_ms: j.started_at.zip(j.finished_at).map(|(a, b)| b - a),
            submission_id: j.submission_id,
            team: j.team,
            track: j.track,
            method: j.method,
            state: j.state,
            attempts: j.attempts,
            worker: j.worker,
            last_error: j.last_error,
            enqueued_at: rfc3339(j.enqueued_at),
        })
        .collect();
    Ok(Json(QueueResponse { counts, jobs }))
}

/// One submission of a track, for organisers.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct TrackSubmission {
    pub id: String,
    pub team: String,
    pub method: String,
    pub status: SubmissionStatus,
    pub hidden: bool,
    pub baseline: bool,
    pub flagged: bool,
    /// Withdrawn from the leaderboard by its team (which may put it back until the close).
    pub withdrawn: bool,
    pub created_at: String,
}

/// `GET /api/v1/tracks/{track}/submissions?q=&status=&page=` (organiser): the track's
/// submissions, newest first, 50 a page (`page` from 1); `q` matches the team, the method or
/// the id (case-insensitive), `status` one state. `X-Total-Count` gives how many match.
pub async fn track_submissions(
    State(state): State<AppState>,
    _: Organiser,
    Path(slug): Path<String>,
    QueryParams(search): QueryParams<crate::submissions::SubmissionSearch>,
) -> ApiResult<(
    [(axum::http::HeaderName, String); 1],
    Json<Vec<TrackSubmission>>,
)> {
    let track = visible_track(&state, &slug, true).await?;
    let (found, total, _) = crate::submissions::search_track(&state, &track, &search).await?;
    let rows = found
        .into_iter()
        .map(|s| TrackSubmission {
            id: s.id,
            team: s.team_name,
            method: s.metadata.method,
            status: s.status,
            hidden: s.hidden,
            baseline: s.baseline,
            flagged: s.flagged,
            withdrawn: s.withdrawn,
            created_at: rfc3339(s.created_at),
        })
        .collect();
    let count = axum::http::HeaderName::from_static("x-total-count");
    Ok(([(count, total.to_string())], Json(rows)))
}

/// `GET /api/v1/tracks/{track}/submissions.zip` (organiser): every submission of the track
/// in one zip ([`crate::archive`]).
pub async fn track_zip(
    State(state): State<AppState>,
    _: Organiser,
    Path(slug): Path<String>,
) -> ApiResult<axum::response::Response> {
    track_zip_response(&state, &slug).await
}

/// The download of [`track_zip`], for the API (a bearer token) and the organiser's page (a
/// session, `GET /admin/tracks/{track}/submissions.zip`).
///
/// # Errors
/// 404 for an unknown track; storage and database errors.
pub async fn track_zip_response(
    state: &AppState,
    slug: &str,
) -> ApiResult<axum::response::Response> {
    let track = visible_track(state, slug, true).await?;
    let (file, _) = crate::archive::track_zip(state, &track).await?;
    crate::archive::zip_download(file, &format!("{}-submissions.zip", track.slug))
}

/// `POST /api/v1/worker-tokens`: what to call the worker.
#[derive(Debug, Clone, serde::Deserialize, utoipa::ToSchema)]
pub struct NewWorkerToken {
    /// Where the worker runs (shown in the queue and the token list).
    pub name: String,
    /// The tracks (slugs) its workers take jobs of and read files of; every track when absent
    /// or empty.
    #[serde(default)]
    pub tracks: Option<Vec<String>>,
}

/// A new worker token; `token` is shown once.
#[derive(Debug, Clone, serde::Serialize, utoipa::ToSchema)]
pub struct WorkerTokenCreated {
    pub id: i64,
    pub name: String,
    /// `slbw_...`: give it to the worker as `SLAMBOARD_WORKER_TOKEN`.
    pub token: String,
}

/// `POST /api/v1/worker-tokens` (organiser).
pub async fn create_worker_token(
    State(state): State<AppState>,
    org: Organiser,
    crate::routes::JsonBody(req): crate::routes::JsonBody<NewWorkerToken>,
) -> ApiResult<(axum::http::StatusCode, Json<WorkerTokenCreated>)> {
    let tracks = req.tracks.clone().unwrap_or_default();
    let (id, token) =
        crate::auth::workers::create(&state, &org.actor(), &req.name, &tracks).await?;
    Ok((
        axum::http::StatusCode::CREATED,
        Json(WorkerTokenCreated {
            id,
            name: req.name.trim().to_owned(),
            token,
        }),
    ))
}

/// `GET /api/v1/worker-tokens` (organiser): every worker token, never the secrets.
pub async fn list_worker_tokens(
    State(state): State<AppState>,
    _: Organiser,
) -> ApiResult<Json<Vec<crate::db::worker_tokens::WorkerTokenRow>>> {
    Ok(Json(crate::db::worker_tokens::list(&state.db).await?))
}

/// Whether a revocation changed anything.
#[derive(Debug, Clone, serde::Serialize, utoipa::ToSchema)]
pub struct WorkerTokenRevoked {
    pub revoked: bool,
}

/// `DELETE /api/v1/worker-tokens/{id}` (organiser): the worker's next request is refused; a
/// job it holds is claimed again when its lease expires.
pub async fn revoke_worker_token(
    State(state): State<AppState>,
    org: Organiser,
    crate::routes::PathParams(id): crate::routes::PathParams<i64>,
) -> ApiResult<Json<WorkerTokenRevoked>> {
    if crate::auth::workers::revoke(&state, &org.actor(), id).await? {
        Ok(Json(WorkerTokenRevoked { revoked: true }))
    } else {
        Err(crate::error::ApiError::NotFound(format!(
            "no live worker token {id}"
        )))
    }
}

/// `GET /api/v1/users?q=&after=` (organiser): users whose name or team contains `q`, 50 at a
/// time, with their team and submission count.
pub async fn users(
    State(state): State<AppState>,
    _: Organiser,
    QueryParams(q): QueryParams<crate::people::PeopleQuery>,
) -> ApiResult<Json<Vec<crate::db::users::UserListRow>>> {
    Ok(Json(crate::people::users(&state, &q.q, q.after).await?))
}

/// `PATCH /api/v1/users/{id}` (organiser): `{"disabled": bool, "organiser": bool}`.
pub async fn update_user(
    State(state): State<AppState>,
    org: Organiser,
    crate::routes::PathParams(id): crate::routes::PathParams<i64>,
    JsonBody(patch): JsonBody<crate::people::UserPatch>,
) -> ApiResult<Json<crate::db::users::UserListRow>> {
    Ok(Json(
        crate::people::update_user(&state, &org.actor(), id, patch).await?,
    ))
}

/// `GET /api/v1/teams?q=&after=` (organiser): teams whose name or a member's name contains
/// `q`, 50 at a time, with member and submission counts.
pub async fn teams(
    State(state): State<AppState>,
    _: Organiser,
    QueryParams(q): QueryParams<crate::people::PeopleQuery>,
) -> ApiResult<Json<Vec<crate::db::teams::TeamListRow>>> {
    Ok(Json(crate::people::teams(&state, &q.q, q.after).await?))
}

/// `POST /api/v1/tracks/{track}/disqualifications` (organiser): `{"team", "reason"}`.
pub async fn disqualify(
    State(state): State<AppState>,
    org: Organiser,
    Path(slug): Path<String>,
    JsonBody(new): JsonBody<crate::people::NewDisqualification>,
) -> ApiResult<(StatusCode, Json<crate::db::teams::Disqualification>)> {
    let track = visible_track(&state, &slug, true).await?;
    let d = crate::people::disqualify(&state, &org.actor(), &track, new).await?;
    Ok((StatusCode::CREATED, Json(d)))
}

/// `GET /api/v1/tracks/{track}/disqualifications` (organiser).
pub async fn disqualifications(
    State(state): State<AppState>,
    _: Organiser,
    Path(slug): Path<String>,
) -> ApiResult<Json<Vec<crate::db::teams::Disqualification>>> {
    let track = visible_track(&state, &slug, true).await?;
    Ok(Json(
        crate::db::teams::disqualified(&state.db, track.id).await?,
    ))
}

/// `DELETE /api/v1/tracks/{track}/disqualifications/{team}` (organiser).
pub async fn requalify(
    State(state): State<AppState>,
    org: Organiser,
    Path((slug, team)): Path<(String, String)>,
) -> ApiResult<Json<crate::routes::tracks::Removed>> {
    let track = visible_track(&state, &slug, true).await?;
    crate::people::requalify(&state, &org.actor(), &track, &team).await?;
    Ok(Json(crate::routes::tracks::Removed { removed: team }))
}

/// `POST /api/v1/submissions/{id}/retry` (organiser): a failed submission queued again.
pub async fn retry(
    State(state): State<AppState>,
    org: Organiser,
    Path(id): Path<String>,
) -> ApiResult<(StatusCode, Json<crate::routes::submissions::StatusResponse>)> {
    let sub = crate::submissions::retry(&state, &org.actor(), &id).await?;
    Ok((
        StatusCode::ACCEPTED,
        Json(crate::routes::submissions::StatusResponse {
            id: sub.id,
            status: sub.status,
        }),
    ))
}

/// `GET /api/v1/audit?track=&before=&limit=` (organiser): the audit log, newest first (at
/// most 500 entries a page; `before` the last id of the previous page).
pub async fn audit(
    State(state): State<AppState>,
    _: Organiser,
    QueryParams(q): QueryParams<crate::audit::AuditQuery>,
) -> ApiResult<Json<Vec<crate::audit::AuditEntry>>> {
    let limit = q.limit.unwrap_or(100).clamp(1, 500);
    let rows = crate::db::audit::list(&state.db, q.track.as_deref(), q.before, limit).await?;
    Ok(Json(
        rows.into_iter()
            .map(crate::audit::AuditEntry::from)
            .collect(),
    ))
}

/// A worker as the registry knows it (`GET /api/v1/workers`).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct WorkerInfo {
    pub name: String,
    /// `database` (claims from the database) or `http` (through the worker API).
    pub kind: String,
    pub version: String,
    /// The tracks it takes jobs of; empty for every track.
    pub tracks: Vec<String>,
    pub started_at: String,
    pub last_contact_at: String,
    /// The submission whose job it holds.
    pub job: Option<String>,
    /// Not heard of for longer than half a lease: stopped, cut off or stuck. Shown before
    /// its lease ends, after which the server's reaper queues its job again.
    pub quiet: bool,
}

/// The registry's workers as the API and the queue page show them.
///
/// # Errors
/// Database errors.
pub async fn workers_now(state: &AppState) -> ApiResult<Vec<WorkerInfo>> {
    let now = state.now();
    let quiet_after =
        i64::try_from(state.config.lease_s.saturating_mul(1000) / 2).unwrap_or(i64::MAX);
    Ok(crate::db::workers::list(&state.db, now)
        .await?
        .into_iter()
        .map(|w| WorkerInfo {
            quiet: now - w.last_contact_at > quiet_after,
            tracks: crate::auth::workers::tracks_of(&w.tracks),
            started_at: rfc3339(w.started_at),
            last_contact_at: rfc3339(w.last_contact_at),
            name: w.name,
            kind: w.kind,
            version: w.version,
            job: w.job,
        })
        .collect())
}

/// `GET /api/v1/workers` (organiser).
pub async fn list_workers(
    State(state): State<AppState>,
    _: Organiser,
) -> ApiResult<Json<Vec<WorkerInfo>>> {
    Ok(Json(workers_now(&state).await?))
}

/// Query of the statistics: one track, or the whole challenge.
#[derive(Debug, Default, serde::Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct StatsQuery {
    /// A track's slug; absent: the whole challenge.
    pub track: Option<String>,
}

/// `GET /api/v1/stats?track=`: the challenge's or a track's statistics (organisers).
pub async fn stats(
    State(state): State<AppState>,
    _: Organiser,
    QueryParams(q): QueryParams<StatsQuery>,
) -> ApiResult<Json<crate::stats::Stats>> {
    let track = match q.track.as_deref().filter(|t| !t.is_empty()) {
        Some(slug) => Some(visible_track(&state, slug, true).await?),
        None => None,
    };
    Ok(Json(crate::stats::of(&state, track.as_ref()).await?))
}
