//! The registry of workers: every evaluator worker, database or HTTP, reports itself at each
//! claim, heartbeat and completion (its name, kind, version, tracks, start, the job in hand),
//! so that an operator sees which are alive, which have gone quiet and what each holds.

use crate::db::Ex;

/// A worker as the registry last heard of it.
#[derive(Debug, Clone, PartialEq, sqlx::FromRow)]
pub struct WorkerRow {
    pub name: String,
    /// `database` (claims from the database) or `http` (through the worker API).
    pub kind: String,
    pub version: String,
    /// The tracks it takes jobs of, comma-separated; `''` for every track.
    pub tracks: String,
    pub started_at: i64,
    pub last_contact_at: i64,
    /// The job it holds, if any.
    pub job: Option<String>,
}

/// What a worker says of itself at a contact.
#[derive(Debug, Clone, Copy)]
pub struct Contact<'a> {
    pub name: &'a str,
    pub kind: &'a str,
    pub version: &'a str,
    pub tracks: &'a str,
    /// When it started, where it says (an HTTP worker may not: then its first contact).
    pub started_at: Option<i64>,
    pub now: i64,
    pub job: Option<&'a str>,
}

/// Records a contact: a new worker's row, or an update of a known one's.
///
/// # Errors
/// Database errors.
pub async fn touch(ex: impl Into<Ex<'_>>, c: Contact<'_>) -> Result<(), sqlx::Error> {
    dual!(
        ex,
        sqlx::query(
            "INSERT INTO workers (name, kind, version, tracks, started_at, last_contact_at, job) \
             VALUES ($1, $2, $3, $4, COALESCE(CAST($5 AS BIGINT), CAST($6 AS BIGINT)), CAST($6 AS BIGINT), $7) \
             ON CONFLICT (name) DO UPDATE SET kind = excluded.kind, version = excluded.version, \
             tracks = excluded.tracks, started_at = COALESCE(CAST($5 AS BIGINT), workers.started_at), \
             last_contact_at = excluded.last_contact_at, job = excluded.job"
        )
        .bind(c.name)
        .bind(c.kind)
        .bind(c.version)
        .bind(c.tracks)
        .bind(c.started_at)
        .bind(c.now)
        .bind(c.job),
        execute
    )?;
    Ok(())
}

/// How long a worker that is heard of no more stays listed.
pub const FORGET_AFTER_MS: i64 = 7 * 86_400_000;

/// Every worker heard of within [`FORGET_AFTER_MS`] of `now`, by name; older ones are
/// forgotten here.
///
/// # Errors
/// Database errors.
pub async fn list(db: &crate::db::Db, now: i64) -> Result<Vec<WorkerRow>, sqlx::Error> {
    dual!(
        db,
        sqlx::query("DELETE FROM workers WHERE last_contact_at < $1").bind(now - FORGET_AFTER_MS),
        execute
    )?;
    dual!(
        db,
        sqlx::query_as(
            "SELECT name, kind, version, tracks, started_at, last_contact_at, job FROM workers ORDER BY name"
        ),
        fetch_all
    )
}
