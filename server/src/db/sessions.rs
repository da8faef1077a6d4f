//! Server-side web sessions, keyed by the SHA-256 of the cookie value.

use crate::db::Ex;

/// Creates a session.
pub async fn insert(
    ex: impl Into<Ex<'_>>,
    id_hash: &str,
    user_id: i64,
    now: i64,
) -> Result<(), sqlx::Error> {
    dual!(ex, sqlx::query(
        "INSERT INTO sessions (id_hash, user_id, created_at, last_seen_at) VALUES ($1, $2, $3, $4)",
    )
    .bind(id_hash)
    .bind(user_id)
    .bind(now)
    .bind(now), execute)?;
    Ok(())
}

/// The user of a session seen after `idle_since` and created after `born_since` (the idle
/// and the absolute lifetime), refreshing its last-seen time.
pub async fn touch(
    ex: impl Into<Ex<'_>>,
    id_hash: &str,
    idle_since: i64,
    born_since: i64,
    now: i64,
) -> Result<Option<i64>, sqlx::Error> {
    dual!(ex, sqlx::query_scalar("UPDATE sessions SET last_seen_at = $1 WHERE id_hash = $2 AND last_seen_at >= $3 AND created_at >= $4 RETURNING user_id")
        .bind(now)
        .bind(id_hash)
        .bind(idle_since)
        .bind(born_since), fetch_optional)
}

/// Ends a session.
pub async fn delete(ex: impl Into<Ex<'_>>, id_hash: &str) -> Result<(), sqlx::Error> {
    dual!(
        ex,
        sqlx::query("DELETE FROM sessions WHERE id_hash = $1").bind(id_hash),
        execute
    )?;
    Ok(())
}

/// Ends every session of a user; how many.
pub async fn delete_all(ex: impl Into<Ex<'_>>, user_id: i64) -> Result<u64, sqlx::Error> {
    dual!(
        ex,
        sqlx::query("DELETE FROM sessions WHERE user_id = $1").bind(user_id),
        execute
    )
}

/// Ends every session of a user but the one hashed `keep`; how many.
pub async fn delete_all_but(
    ex: impl Into<Ex<'_>>,
    user_id: i64,
    keep: &str,
) -> Result<u64, sqlx::Error> {
    dual!(
        ex,
        sqlx::query("DELETE FROM sessions WHERE user_id = $1 AND id_hash <> $2")
            .bind(user_id)
            .bind(keep),
        execute
    )
}

/// Leaves a one-time message for the session's next page.
pub async fn set_flash(
    ex: impl Into<Ex<'_>>,
    id_hash: &str,
    flash: &str,
    now: i64,
) -> Result<(), sqlx::Error> {
    dual!(
        ex,
        sqlx::query("UPDATE sessions SET flash = $1, flash_at = $2 WHERE id_hash = $3")
            .bind(flash)
            .bind(now)
            .bind(id_hash),
        execute
    )?;
    Ok(())
}

/// The session's one-time message if it was left after `since`, removing it (whatever its
/// age).
pub async fn take_flash(
    db: &crate::db::Db,
    id_hash: &str,
    since: i64,
) -> Result<Option<String>, sqlx::Error> {
    let found: Option<(Option<String>, Option<i64>)> = dual!(
        db,
        sqlx::query_as("SELECT flash, flash_at FROM sessions WHERE id_hash = $1").bind(id_hash),
        fetch_optional
    )?;
    let Some((Some(flash), at)) = found else {
        return Ok(None);
    };
    dual!(
        db,
        sqlx::query("UPDATE sessions SET flash = NULL, flash_at = NULL WHERE id_hash = $1")
            .bind(id_hash),
        execute
    )?;
    Ok(at.is_some_and(|t| t >= since).then_some(flash))
}
