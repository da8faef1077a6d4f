//! Worker tokens (stored as SHA-256 hashes) and what a token's current job lets it read.

use crate::db::Ex;
use crate::db::lifecycle::Claim;
use crate::store::Kind;

/// A row of `worker_tokens`, without the hash.
#[derive(Debug, Clone, sqlx::FromRow, serde::Serialize, utoipa::ToSchema)]
pub struct WorkerTokenRow {
    pub id: i64,
    pub name: String,
    /// The tracks its workers take jobs of, comma-separated (`""`: every track).
    pub tracks: String,
    pub prefix: String,
    pub created_at: i64,
    pub last_used_at: Option<i64>,
    pub revoked_at: Option<i64>,
}

/// Stores a new token's hash; its id.
pub async fn insert(
    ex: impl Into<Ex<'_>>,
    name: &str,
    tracks: &str,
    token_hash: &str,
    prefix: &str,
    created_by: Option<i64>,
    now: i64,
) -> Result<i64, sqlx::Error> {
    dual!(ex, sqlx::query_scalar("INSERT INTO worker_tokens (name, tracks, token_hash, prefix, created_by, created_at) VALUES ($1, $6, $2, $3, $4, $5) RETURNING id")
        .bind(name)
        .bind(token_hash)
        .bind(prefix)
        .bind(created_by)
        .bind(now)
        .bind(tracks), fetch_one)
}

/// Every token, newest first.
pub async fn list(ex: impl Into<Ex<'_>>) -> Result<Vec<WorkerTokenRow>, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_as(
            "SELECT id, name, tracks, prefix, created_at, last_used_at, revoked_at FROM worker_tokens ORDER BY id DESC"
        ),
        fetch_all
    )
}

/// Revokes a token; false when there is no such live token.
pub async fn revoke(ex: impl Into<Ex<'_>>, id: i64, now: i64) -> Result<bool, sqlx::Error> {
    let r = dual!(
        ex,
        sqlx::query(
            "UPDATE worker_tokens SET revoked_at = $1 WHERE id = $2 AND revoked_at IS NULL"
        )
        .bind(now)
        .bind(id),
        execute
    )?;
    Ok(r == 1)
}

/// The id, name and tracks (comma-separated; `''` for every track) of a live token,
/// recording its use.
pub async fn use_token(
    ex: impl Into<Ex<'_>>,
    token_hash: &str,
    now: i64,
) -> Result<Option<(i64, String, String)>, sqlx::Error> {
    dual!(ex, sqlx::query_as("UPDATE worker_tokens SET last_used_at = $1 WHERE token_hash = $2 AND revoked_at IS NULL RETURNING id, name, tracks")
        .bind(now)
        .bind(token_hash), fetch_optional)
}

/// Records that `claim` was made through the worker API by token `token_id`.
pub async fn assign(
    ex: impl Into<Ex<'_>>,
    claim: &Claim,
    token_id: i64,
) -> Result<bool, sqlx::Error> {
    let r = dual!(ex, sqlx::query("UPDATE jobs SET worker_token_id = $1 WHERE submission_id = $2 AND lease_token = $3 AND state = 'running'")
        .bind(token_id)
        .bind(&claim.submission_id)
        .bind(claim.lease_token), execute)?;
    Ok(r == 1)
}

/// The state of the job of `submission_id` if its claim `lease_token` was made by token
/// `token_id` (running, or finished by that claim); `None` for any other job or claim.
pub async fn claim_state(
    ex: impl Into<Ex<'_>>,
    token_id: i64,
    submission_id: &str,
    lease_token: i64,
) -> Result<Option<String>, sqlx::Error> {
    dual!(ex, sqlx::query_scalar("SELECT state FROM jobs WHERE submission_id = $1 AND lease_token = $2 AND worker_token_id = $3")
        .bind(submission_id)
        .bind(lease_token)
        .bind(token_id), fetch_optional)
}

/// What kind of file `sha256` is for a job that token `token_id` holds now (running, lease
/// not expired at `now`): one of its submission's files, or its track's ground truth or
/// times. `None` for any other file, and once the job is finished or its lease lost.
pub async fn file_of_held_job(
    ex: impl Into<Ex<'_>>,
    token_id: i64,
    sha256: &str,
    now: i64,
) -> Result<Option<Kind>, sqlx::Error> {
    let kind: Option<String> = dual!(ex, sqlx::query_scalar(
        "SELECT 'upload' FROM jobs j JOIN submission_files f ON f.submission_id = j.submission_id \
         WHERE j.worker_token_id = $1 AND j.state = 'running' AND j.lease_expires_at > $2 AND f.sha256 = $3 \
         UNION ALL \
         SELECT 'gt' FROM jobs j JOIN submissions s ON s.id = j.submission_id JOIN sequences q ON q.track_id = s.track_id \
         WHERE j.worker_token_id = $1 AND j.state = 'running' AND j.lease_expires_at > $2 AND (q.gt_sha256 = $3 OR q.times_sha256 = $3) \
         LIMIT 1",
    )
    .bind(token_id)
    .bind(now)
    .bind(sha256), fetch_optional)?;
    Ok(kind.map(|k| {
        if k == "upload" {
            Kind::Upload
        } else {
            Kind::GroundTruth
        }
    }))
}
