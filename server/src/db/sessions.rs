//! Server-side web sessions, keyed by the SHA-256 of the cookie value.

use sqlx::SqliteExecutor;

/// Creates a session.
pub async fn insert(
    ex: impl SqliteExecutor<'_>,
    id_hash: &str,
    user_id: i64,
    now: i64,
) -> Result<(), sqlx::Error> {
    sqlx::query(
        "INSERT INTO sessions (id_hash, user_id, created_at, last_seen_at) VALUES (?, ?, ?, ?)",
    )
    .bind(id_hash)
    .bind(user_id)
    .bind(now)
    .bind(now)
    .execute(ex)
    .await?;
    Ok(())
}

/// The user of a session seen after `idle_since` and created after `born_since` (the idle
/// and the absolute lifetime), refreshing its last-seen time.
pub async fn touch(
    ex: impl SqliteExecutor<'_>,
    id_hash: &str,
    idle_since: i64,
    born_since: i64,
    now: i64,
) -> Result<Option<i64>, sqlx::Error> {
    sqlx::query_scalar("UPDATE sessions SET last_seen_at = ? WHERE id_hash = ? AND last_seen_at >= ? AND created_at >= ? RETURNING user_id")
        .bind(now)
        .bind(id_hash)
        .bind(idle_since)
        .bind(born_since)
        .fetch_optional(ex)
        .await
}

/// Ends a session.
pub async fn delete(ex: impl SqliteExecutor<'_>, id_hash: &str) -> Result<(), sqlx::Error> {
    sqlx::query("DELETE FROM sessions WHERE id_hash = ?")
        .bind(id_hash)
        .execute(ex)
        .await?;
    Ok(())
}
