//! Key-value settings (demo seeding marker, challenge name).

use crate::db::Ex;

/// The value of `key`, if set.
pub async fn get(ex: impl Into<Ex<'_>>, key: &str) -> Result<Option<String>, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_scalar("SELECT value FROM settings WHERE key = $1").bind(key),
        fetch_optional
    )
}

/// Sets `key` to `value`.
pub async fn set(ex: impl Into<Ex<'_>>, key: &str, value: &str) -> Result<(), sqlx::Error> {
    dual!(ex, sqlx::query("INSERT INTO settings (key, value) VALUES ($1, $2) ON CONFLICT (key) DO UPDATE SET value = excluded.value")
        .bind(key)
        .bind(value), execute)?;
    Ok(())
}
