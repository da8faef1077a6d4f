//! The durable queue's table (SPEC 8): heartbeats and the organisers' views. The transitions
//! of a job (with its submission) are in [`crate::db::lifecycle`]; the rules (leases,
//! fencing, attempts) in `crate::queue`.

use crate::db::Ex;

use crate::db::lifecycle::Claim;
use crate::domain::JobState;

/// Extends a lease; false when the claim is no longer current: its lease has ended (whether or
/// not the job was claimed again since) or another claim holds it.
pub async fn heartbeat(
    ex: impl Into<Ex<'_>>,
    c: &Claim,
    now: i64,
    lease_ms: i64,
) -> Result<bool, sqlx::Error> {
    // A lease that has ended is ended, even while no other worker has claimed the job yet:
    // renewing it then would let a worker that was cut off for longer than its lease carry on
    // as if nothing happened.
    let r = dual!(ex, sqlx::query("UPDATE jobs SET lease_expires_at = $1 WHERE submission_id = $2 AND lease_token = $3 AND state = 'running' AND lease_expires_at > $4")
        .bind(now + lease_ms)
        .bind(&c.submission_id)
        .bind(c.lease_token)
        .bind(now), execute)?;
    Ok(r == 1)
}

/// Number of jobs in each state.
pub async fn counts(ex: impl Into<Ex<'_>>) -> Result<Vec<(String, i64)>, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_as("SELECT state, COUNT(*) FROM jobs GROUP BY state ORDER BY state"),
        fetch_all
    )
}

/// A job for the queue page.
#[derive(Debug, Clone, PartialEq, sqlx::FromRow, serde::Serialize)]
pub struct JobRow {
    pub submission_id: String,
    pub team: String,
    pub track: String,
    pub method: String,
    pub state: JobState,
    pub attempts: i64,
    pub worker: Option<String>,
    pub last_error: Option<String>,
    pub enqueued_at: i64,
    pub started_at: Option<i64>,
    pub finished_at: Option<i64>,
}

/// The most recent jobs, queued and running first, with their submission's team, track and
/// method; only those in `state` and of `track` (a slug) where given.
pub async fn recent(
    ex: impl Into<Ex<'_>>,
    state: Option<JobState>,
    track: Option<&str>,
    limit: i64,
) -> Result<Vec<JobRow>, sqlx::Error> {
    dual!(ex, sqlx::query_as(
        "SELECT j.submission_id, t.name AS team, tr.slug AS track, s.method, j.state, j.attempts, j.worker, j.last_error, \
         j.enqueued_at, j.started_at, j.finished_at FROM jobs j \
         JOIN submissions s ON s.id = j.submission_id JOIN teams t ON t.id = s.team_id JOIN tracks tr ON tr.id = s.track_id \
         WHERE (CAST($1 AS TEXT) IS NULL OR j.state = $1) AND (CAST($2 AS TEXT) IS NULL OR tr.slug = $2) \
         ORDER BY CASE j.state WHEN 'running' THEN 0 WHEN 'queued' THEN 1 ELSE 2 END, j.enqueued_at DESC LIMIT $3",
    )
    .bind(state.map(|s| s.to_string()))
    .bind(track)
    .bind(limit), fetch_all)
}
