//! The audit log of organiser actions: append-only (the migration's triggers refuse any
//! UPDATE or DELETE of it), so this module has an insert and reads, nothing else.

use crate::db::Ex;

/// One entry as stored; `before` and `after` are JSON objects of the fields that changed.
#[derive(Debug, Clone, PartialEq, sqlx::FromRow)]
pub struct AuditRow {
    pub id: i64,
    pub at: i64,
    pub actor_id: Option<i64>,
    pub actor: String,
    pub action: String,
    pub track: Option<String>,
    pub target: String,
    pub before: Option<String>,
    pub after: Option<String>,
}

/// Appends an entry (its `id` is ignored); its id.
pub async fn insert(ex: impl Into<Ex<'_>>, e: &AuditRow) -> Result<i64, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_scalar(
            "INSERT INTO audit_log (at, actor_id, actor, action, track, target, before, after) \
         VALUES ($1, $2, $3, $4, $5, $6, $7, $8) RETURNING id",
        )
        .bind(e.at)
        .bind(e.actor_id)
        .bind(&e.actor)
        .bind(&e.action)
        .bind(&e.track)
        .bind(&e.target)
        .bind(&e.before)
        .bind(&e.after),
        fetch_one
    )
}

/// Up to `limit` entries older than `before_id` (all with `None`), newest first; with
/// `track`, only that track's.
pub async fn list(
    ex: impl Into<Ex<'_>>,
    track: Option<&str>,
    before_id: Option<i64>,
    limit: i64,
) -> Result<Vec<AuditRow>, sqlx::Error> {
    dual!(ex, sqlx::query_as(
        "SELECT id, at, actor_id, actor, action, track, target, before, after FROM audit_log \
         WHERE (CAST($1 AS TEXT) IS NULL OR track = $1) AND (CAST($2 AS BIGINT) IS NULL OR id < $2) \
         ORDER BY id DESC LIMIT $3",
    )
    .bind(track)
    .bind(before_id)
    .bind(limit), fetch_all)
}

/// The newest `limit` entries about `target` (a team's name, a submission's id), newest first.
pub async fn of_target(
    ex: impl Into<Ex<'_>>,
    target: &str,
    limit: i64,
) -> Result<Vec<AuditRow>, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_as(
            "SELECT id, at, actor_id, actor, action, track, target, before, after FROM audit_log \
         WHERE target = $1 ORDER BY id DESC LIMIT $2",
        )
        .bind(target)
        .bind(limit),
        fetch_all
    )
}
