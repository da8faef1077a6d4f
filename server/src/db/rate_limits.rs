//! The shared state of the rate limits on PostgreSQL: one GCRA arrival time per key.

use crate::db::Ex;

/// Counts one event for `key` if the limit allows it: the key's next arrival time moves one
/// `period_ms` past `max(now, its time)`, unless that would lie more than `window_ms` after
/// `now`. True when allowed. One statement (a row lock on PostgreSQL), so concurrent
/// processes cannot both take the last event.
///
/// # Errors
/// Database errors.
pub async fn take(
    ex: impl Into<Ex<'_>>,
    key: &str,
    now: i64,
    period_ms: i64,
    window_ms: i64,
) -> Result<bool, sqlx::Error> {
    let row: Option<(i64,)> = dual!(ex, sqlx::query_as(
        "INSERT INTO rate_limits (key, tat_ms) VALUES ($1, CAST($2 AS BIGINT) + CAST($3 AS BIGINT)) \
         ON CONFLICT (key) DO UPDATE SET tat_ms = CASE WHEN rate_limits.tat_ms > $2 THEN rate_limits.tat_ms ELSE $2 END + CAST($3 AS BIGINT) \
         WHERE CASE WHEN rate_limits.tat_ms > $2 THEN rate_limits.tat_ms ELSE $2 END + CAST($3 AS BIGINT) <= CAST($4 AS BIGINT) \
         RETURNING tat_ms",
    )
    .bind(key)
    .bind(now)
    .bind(period_ms)
    .bind(now + window_ms), fetch_optional)?;
    Ok(row.is_some())
}

/// The arrival time stored for `key` (to tell a refused client how long to wait).
///
/// # Errors
/// Database errors.
pub async fn arrival(ex: impl Into<Ex<'_>>, key: &str) -> Result<Option<i64>, sqlx::Error> {
    let row: Option<(i64,)> = dual!(
        ex,
        sqlx::query_as("SELECT tat_ms FROM rate_limits WHERE key = $1").bind(key),
        fetch_optional
    )?;
    Ok(row.map(|(t,)| t))
}

/// Deletes the keys whose arrival time has passed (they limit nothing).
///
/// # Errors
/// Database errors.
pub async fn forget_before(ex: impl Into<Ex<'_>>, now: i64) -> Result<u64, sqlx::Error> {
    dual!(
        ex,
        sqlx::query("DELETE FROM rate_limits WHERE tat_ms < $1").bind(now),
        execute
    )
}
