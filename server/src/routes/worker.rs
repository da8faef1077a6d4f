//! The worker API (`/api/v1/worker/...`): evaluator workers that reach the server over HTTP
//! only claim jobs, download the files of the job they hold, heartbeat and complete. The
//! leases, fencing and attempts are the queue's own (`crate::queue::Worker`); a worker token
//! opens these routes and nothing else, and `files` is the one route that serves ground
//! truth: only the files of the job the token holds, while it holds it (SPEC 7 amendment in
//! the book, docs/src/reference/amendments.md).

use axum::Json;
use axum::body::Body;
use axum::extract::{Path, State};
use axum::http::header;
use axum::response::{IntoResponse, Response};

use crate::auth::workers::WorkerCaller;
use crate::db::lifecycle::Claim;
use crate::db::submissions::{self, FileRow};
use crate::db::worker_tokens;
use crate::error::{ApiError, ApiResult};
use crate::queue::protocol::{ClaimResponse, ClaimedJob, Completion, LeaseAnswer, LeaseRef};
use crate::queue::{Outcome, QueueError, Worker};
use crate::routes::JsonBody;
use crate::state::AppState;

fn worker(state: &AppState, caller: &WorkerCaller) -> Worker {
    Worker::new(state.clone(), caller.worker_name.clone())
        .for_http(caller.started_at, caller.version.clone())
        .with_tracks(caller.tracks.clone())
}

/// `POST /api/v1/worker/claim?wait_s=&tracks=`: how long to wait for a job when none is
/// queued, and the tracks this worker takes (within its token's).
#[derive(Debug, Default, serde::Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ClaimQuery {
    /// Seconds to wait for a job when none is queued (a long poll): the answer comes as soon
    /// as one is, or with `job: null` at the end. At most a third of the lease and 25 s; 0
    /// (the default) answers at once.
    #[serde(default)]
    pub wait_s: Option<u64>,
    /// The tracks (slugs, comma-separated) this worker takes jobs of, within its token's.
    #[serde(default)]
    pub tracks: Option<String>,
}

/// The state of the job under the claim `r` if this token made that claim.
async fn claim_state(
    state: &AppState,
    caller: &WorkerCaller,
    r: &LeaseRef,
) -> ApiResult<Option<String>> {
    Ok(
        worker_tokens::claim_state(&state.db, caller.token_id, &r.submission_id, r.lease_token)
            .await?,
    )
}

/// The claim `r` if its job (in `job_state`) is still running under it; else 409.
fn current(r: &LeaseRef, job_state: Option<&str>) -> ApiResult<Claim> {
    match job_state {
        Some("running") => Ok(Claim {
            submission_id: r.submission_id.clone(),
            lease_token: r.lease_token,
            attempts: 0,
        }),
        _ => Err(ApiError::Conflict(format!(
            "stale lease: job {} is not held by this worker under lease {} (it expired and was claimed again, or finished)",
            r.submission_id, r.lease_token
        ))),
    }
}

/// The claim, if this token made it and it is the job's current one; else 409.
async fn own_claim(state: &AppState, caller: &WorkerCaller, r: &LeaseRef) -> ApiResult<Claim> {
    current(r, claim_state(state, caller, r).await?.as_deref())
}

/// `POST /api/v1/worker/claim`: the next queued job, claimed for this worker.
pub async fn claim(
    State(state): State<AppState>,
    caller: WorkerCaller,
    axum::extract::Query(q): axum::extract::Query<ClaimQuery>,
) -> ApiResult<Json<ClaimResponse>> {
    let caller = match q.tracks.as_deref() {
        Some(asked) => caller.narrowed(asked)?,
        None => caller,
    };
    let w = worker(&state, &caller);
    let wait = std::time::Duration::from_secs(q.wait_s.unwrap_or(0));
    let next = w.claim_waiting(wait).await?;
    let Some(claim) = next else {
        return Ok(Json(ClaimResponse { job: None }));
    };
    // Give the job back rather than hold one this worker is never told about.
    if let Err(e) = worker_tokens::assign(&state.db, &claim, caller.token_id).await {
        let _ = w.release(&claim).await;
        return Err(e.into());
    }
    let job = match w.job(&claim).await {
        Ok(job) => job,
        Err(e) => {
            let _ = w.release(&claim).await;
            return Err(e.into());
        }
    };
    tracing::info!(submission.id = %claim.submission_id, worker = %caller.worker_name, token = %caller.name, "job claimed by a remote worker");
    Ok(Json(ClaimResponse {
        job: Some(ClaimedJob {
            submission_id: claim.submission_id,
            lease_token: claim.lease_token,
            attempts: claim.attempts,
            lease_ms: w.lease_ms(),
            job_timeout_s: state.config.job_timeout_s,
            job,
        }),
    }))
}

/// `POST /api/v1/worker/heartbeat`: extends the lease; 409 once it is stale.
pub async fn heartbeat(
    State(state): State<AppState>,
    caller: WorkerCaller,
    JsonBody(r): JsonBody<LeaseRef>,
) -> ApiResult<Json<LeaseAnswer>> {
    let claim = own_claim(&state, &caller, &r).await?;
    if !worker(&state, &caller).heartbeat(&claim).await? {
        return Err(QueueError::StaleLease(r.submission_id).into());
    }
    Ok(Json(LeaseAnswer { ok: true }))
}

/// `POST /api/v1/worker/release`: gives the job back to the queue (a worker that stops).
pub async fn release(
    State(state): State<AppState>,
    caller: WorkerCaller,
    JsonBody(r): JsonBody<LeaseRef>,
) -> ApiResult<Json<LeaseAnswer>> {
    let claim = own_claim(&state, &caller, &r).await?;
    let ok = worker(&state, &caller).release(&claim).await?;
    Ok(Json(LeaseAnswer { ok }))
}

/// Refuses results that cannot be this job's: one per file at most, for the job's sequences;
/// a done result with a finite, non-negative ATE, R_p and R_r (when given) finite within
/// `[0, robustness_max]`, and a report that parses as the evaluator's. The message says what
/// is wrong without repeating the numbers.
fn check_outcome(files: &[FileRow], outcome: &Outcome, robustness_max: f64) -> Result<(), String> {
    let Outcome::Scored(results) = outcome else {
        return Ok(());
    };
    let mut seen = std::collections::HashSet::new();
    for r in results {
        let id = r.sequence_id;
        if !files.iter().any(|f| f.sequence_id == id) || !seen.insert(id) {
            return Err(format!(
                "result for sequence {id} is not one of this job's files, or repeated"
            ));
        }
        let done = r.status == crate::domain::ResultStatus::Done;
        if done && !r.ate.is_some_and(|a| a.is_finite() && a >= 0.0) {
            return Err(format!(
                "a done result needs an ATE that is a finite number of metres, 0 or more (sequence {id})"
            ));
        }
        for (name, v) in [("R_p", r.r_p), ("R_r", r.r_r)] {
            if v.is_some_and(|v| !(v.is_finite() && (0.0..=robustness_max).contains(&v))) {
                return Err(format!(
                    "{name} must lie in [0, {robustness_max:.4}], the track's robustness range (sequence {id})"
                ));
            }
        }
        if let Some(report) = &r.report
            && serde_json::from_str::<slamboard_evaluator::Report>(report).is_err()
        {
            return Err(format!(
                "the report of sequence {id} is not an evaluation report"
            ));
        }
        if done && r.report.is_none() {
            return Err(format!("a done result needs its report (sequence {id})"));
        }
    }
    Ok(())
}

/// `POST /api/v1/worker/complete`: stores the outcome, once. A repeat of a completion that
/// was stored is answered `ok: false`; a completion of a superseded claim is a 409.
pub async fn complete(
    State(state): State<AppState>,
    caller: WorkerCaller,
    JsonBody(c): JsonBody<Completion>,
) -> ApiResult<Json<LeaseAnswer>> {
    let r = LeaseRef {
        submission_id: c.submission_id.clone(),
        lease_token: c.lease_token,
    };
    let job_state = claim_state(&state, &caller, &r).await?;
    if matches!(job_state.as_deref(), Some("done" | "failed")) {
        return Ok(Json(LeaseAnswer { ok: false }));
    }
    let claim = current(&r, job_state.as_deref())?;
    let files = submissions::files(&state.db, &claim.submission_id).await?;
    let max = robustness_max(&state, &claim.submission_id).await?;
    let w = worker(&state, &caller);
    if let Err(why) = check_outcome(&files, &c.outcome, max) {
        // Results that cannot be are never stored or ranked: the job fails, with the reason
        // for organisers (an organiser's retry queues it again for another worker).
        tracing::warn!(submission.id = %c.submission_id, worker = %caller.name, reason = %why, "a remote worker's results were refused");
        let failed = Outcome::Failed(format!(
            "the results of worker '{}' were refused: {why}",
            caller.name
        ));
        w.complete(&claim, &failed).await?;
        return Err(ApiError::Unprocessable(why));
    }
    w.complete(&claim, &c.outcome).await?;
    tracing::info!(submission.id = %c.submission_id, worker = %caller.name, "job completed by a remote worker");
    Ok(Json(LeaseAnswer { ok: true }))
}

/// The largest R_p / R_r of the submission's track (its robustness mode's).
async fn robustness_max(state: &AppState, submission_id: &str) -> ApiResult<f64> {
    let sub = submissions::by_id(&state.db, submission_id)
        .await?
        .ok_or_else(|| ApiError::not_found("submission"))?;
    let track = crate::db::tracks::by_id(&state.db, sub.track_id)
        .await?
        .ok_or_else(|| ApiError::not_found("track"))?;
    Ok(track.robustness_mode.max_score())
}

/// `GET /api/v1/worker/files/{sha256}`: a file of the job this token holds now, streamed;
/// 404 for every other file (another job's, a finished job's, or after the lease was lost).
pub async fn file(
    State(state): State<AppState>,
    caller: WorkerCaller,
    Path(sha256): Path<String>,
) -> ApiResult<Response> {
    let not_found =
        || ApiError::NotFound("no such file among the files of the job this worker holds".into());
    if sha256.len() != 64
        || !sha256
            .bytes()
            .all(|b| b.is_ascii_hexdigit() && !b.is_ascii_uppercase())
    {
        return Err(not_found());
    }
    let now = worker(&state, &caller).queue_now().await?;
    let kind = worker_tokens::file_of_held_job(&state.db, caller.token_id, &sha256, now)
        .await?
        .ok_or_else(not_found)?;
    state
        .store
        .ensure(&[(kind, sha256.as_str())])
        .await
        .map_err(crate::error::storage_error)?;
    let file = tokio::fs::File::open(state.store.path(kind, &sha256))
        .await
        .map_err(crate::error::storage_error)?;
    let len = file
        .metadata()
        .await
        .map_err(crate::error::storage_error)?
        .len();
    let body = Body::from_stream(tokio_util::io::ReaderStream::new(file));
    Ok((
        [
            (header::CONTENT_TYPE, "application/octet-stream".to_owned()),
            (header::CONTENT_LENGTH, len.to_string()),
            (header::CACHE_CONTROL, "no-store".to_owned()),
        ],
        body,
    )
        .into_response())
}
