//! Key-value settings (demo seeding marker, challenge name).

use sqlx::SqliteExecutor;

/// The value of `key`, if set.
pub async fn get(ex: impl SqliteExecutor<'_>, key: &str) -> Result<Option<String>, sqlx::Error> {
    sqlx::query_scalar("SELECT value FROM settings WHERE key = ?")
        .bind(key)
        .fetch_optional(ex)
        .await
}

/// Sets `key` to `value`.
pub async fn set(ex: impl SqliteExecutor<'_>, key: &str, value: &str) -> Result<(), sqlx::Error> {
    sqlx::query("INSERT INTO settings (key, value) VALUES (?, ?) ON CONFLICT (key) DO UPDATE SET value = excluded.value")
        .bind(key)
        .bind(value)
        .execute(ex)
        .await?;
    Ok(())
}
