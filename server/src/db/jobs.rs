//! The durable queue's table (SPEC 8). The rules (leases, fencing, attempts) are in
//! `crate::queue`; this file holds their SQL.

use sqlx::SqliteExecutor;

/// A claimed job: the submission and the fencing token of this claim.
#[derive(Debug, Clone, PartialEq, Eq, sqlx::FromRow)]
pub struct Claim {
    pub submission_id: String,
    pub lease_token: i64,
    pub attempts: i64,
}

/// Queues (or re-queues, for a rescore) the job of a submission with fresh attempts.
pub async fn enqueue(
    ex: impl SqliteExecutor<'_>,
    submission_id: &str,
    now: i64,
) -> Result<(), sqlx::Error> {
    sqlx::query(
        "INSERT INTO jobs (submission_id, state, attempts, enqueued_at) VALUES (?, 'queued', 0, ?) \
         ON CONFLICT (submission_id) DO UPDATE SET state = 'queued', attempts = 0, lease_expires_at = NULL, worker = NULL, \
         last_error = NULL, enqueued_at = excluded.enqueued_at, started_at = NULL, finished_at = NULL",
    )
    .bind(submission_id)
    .bind(now)
    .execute(ex)
    .await?;
    Ok(())
}

/// Claims the oldest queued job: running, one more attempt, a new fencing token.
pub async fn claim(
    ex: impl SqliteExecutor<'_>,
    worker: &str,
    now: i64,
    lease_ms: i64,
) -> Result<Option<Claim>, sqlx::Error> {
    sqlx::query_as(
        "UPDATE jobs SET state = 'running', attempts = attempts + 1, lease_token = lease_token + 1, lease_expires_at = ?, \
         worker = ?, started_at = ? \
         WHERE submission_id = (SELECT submission_id FROM jobs WHERE state = 'queued' ORDER BY enqueued_at, rowid LIMIT 1) \
         RETURNING submission_id, lease_token, attempts",
    )
    .bind(now + lease_ms)
    .bind(worker)
    .bind(now)
    .fetch_optional(ex)
    .await
}

/// Extends a lease; false when the claim is no longer current (expired and re-claimed).
pub async fn heartbeat(
    ex: impl SqliteExecutor<'_>,
    c: &Claim,
    now: i64,
    lease_ms: i64,
) -> Result<bool, sqlx::Error> {
    let r = sqlx::query("UPDATE jobs SET lease_expires_at = ? WHERE submission_id = ? AND lease_token = ? AND state = 'running'")
        .bind(now + lease_ms)
        .bind(&c.submission_id)
        .bind(c.lease_token)
        .execute(ex)
        .await?;
    Ok(r.rows_affected() == 1)
}

/// True when `c` is still the current claim of a running job.
pub async fn is_current(ex: impl SqliteExecutor<'_>, c: &Claim) -> Result<bool, sqlx::Error> {
    let n: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM jobs WHERE submission_id = ? AND lease_token = ? AND state = 'running'")
        .bind(&c.submission_id)
        .bind(c.lease_token)
        .fetch_one(ex)
        .await?;
    Ok(n == 1)
}

/// Ends a job in a final state (`done`, `failed`, `cancelled`).
pub async fn finish(
    ex: impl SqliteExecutor<'_>,
    submission_id: &str,
    state: &str,
    error: Option<&str>,
    now: i64,
) -> Result<(), sqlx::Error> {
    sqlx::query("UPDATE jobs SET state = ?, last_error = ?, finished_at = ?, lease_expires_at = NULL WHERE submission_id = ?")
        .bind(state)
        .bind(error)
        .bind(now)
        .bind(submission_id)
        .execute(ex)
        .await?;
    Ok(())
}

/// Gives a claimed job back to the queue without using up the attempt (clean shutdown).
pub async fn release(ex: impl SqliteExecutor<'_>, c: &Claim) -> Result<bool, sqlx::Error> {
    let r = sqlx::query(
        "UPDATE jobs SET state = 'queued', attempts = attempts - 1, lease_expires_at = NULL, worker = NULL \
         WHERE submission_id = ? AND lease_token = ? AND state = 'running'",
    )
    .bind(&c.submission_id)
    .bind(c.lease_token)
    .execute(ex)
    .await?;
    Ok(r.rows_affected() == 1)
}

/// Running jobs whose lease expired before `now`: `(submission_id, attempts)`.
pub async fn expired(
    ex: impl SqliteExecutor<'_>,
    now: i64,
) -> Result<Vec<(String, i64)>, sqlx::Error> {
    sqlx::query_as(
        "SELECT submission_id, attempts FROM jobs WHERE state = 'running' AND lease_expires_at < ?",
    )
    .bind(now)
    .fetch_all(ex)
    .await
}

/// Puts an expired job back in the queue (keeping its attempt count).
pub async fn requeue_expired(
    ex: impl SqliteExecutor<'_>,
    submission_id: &str,
    now: i64,
) -> Result<bool, sqlx::Error> {
    let r = sqlx::query(
        "UPDATE jobs SET state = 'queued', lease_expires_at = NULL, worker = NULL, \
         last_error = 'the worker stopped answering; the job was queued again' \
         WHERE submission_id = ? AND state = 'running' AND lease_expires_at < ?",
    )
    .bind(submission_id)
    .bind(now)
    .execute(ex)
    .await?;
    Ok(r.rows_affected() == 1)
}

/// Number of jobs in each state.
pub async fn counts(ex: impl SqliteExecutor<'_>) -> Result<Vec<(String, i64)>, sqlx::Error> {
    sqlx::query_as("SELECT state, COUNT(*) FROM jobs GROUP BY state ORDER BY state")
        .fetch_all(ex)
        .await
}

/// A job for the queue page.
#[derive(Debug, Clone, PartialEq, sqlx::FromRow, serde::Serialize)]
pub struct JobRow {
    pub submission_id: String,
    pub state: String,
    pub attempts: i64,
    pub worker: Option<String>,
    pub last_error: Option<String>,
    pub enqueued_at: i64,
    pub started_at: Option<i64>,
    pub finished_at: Option<i64>,
}

/// The most recent jobs, queued and running first.
pub async fn recent(ex: impl SqliteExecutor<'_>, limit: i64) -> Result<Vec<JobRow>, sqlx::Error> {
    sqlx::query_as(
        "SELECT submission_id, state, attempts, worker, last_error, enqueued_at, started_at, finished_at FROM jobs \
         ORDER BY CASE state WHEN 'running' THEN 0 WHEN 'queued' THEN 1 ELSE 2 END, enqueued_at DESC LIMIT ?",
    )
    .bind(limit)
    .fetch_all(ex)
    .await
}
