//! Single-use account links (e-mail verification, password reset), stored as SHA-256.

use crate::db::Ex;

/// A stored link.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct LinkRow {
    pub user_id: i64,
    pub purpose: String,
    /// The address a verification link confirms.
    pub email: Option<String>,
    pub expires_at: i64,
    pub used_at: Option<i64>,
}

/// Stores a link by the hash of its secret.
pub async fn insert(
    ex: impl Into<Ex<'_>>,
    token_hash: &str,
    user_id: i64,
    purpose: &str,
    email: Option<&str>,
    now: i64,
    expires_at: i64,
) -> Result<(), sqlx::Error> {
    dual!(ex, sqlx::query("INSERT INTO account_links (token_hash, user_id, purpose, email, created_at, expires_at) VALUES ($1, $2, $3, $4, $5, $6)")
        .bind(token_hash)
        .bind(user_id)
        .bind(purpose)
        .bind(email)
        .bind(now)
        .bind(expires_at), execute)?;
    Ok(())
}

/// The address of `user_id`'s newest verification link that is neither used nor expired: an
/// address asked for and not confirmed yet (or the registration's).
pub async fn pending_email(
    ex: impl Into<Ex<'_>>,
    user_id: i64,
    now: i64,
) -> Result<Option<String>, sqlx::Error> {
    let found: Option<Option<String>> = dual!(ex, sqlx::query_scalar("SELECT email FROM account_links WHERE user_id = $1 AND purpose = 'verify' AND used_at IS NULL AND expires_at > $2 ORDER BY created_at DESC LIMIT 1")
        .bind(user_id)
        .bind(now), fetch_optional)?;
    Ok(found.flatten())
}

/// The link with this hash, used or not.
pub async fn get(ex: impl Into<Ex<'_>>, token_hash: &str) -> Result<Option<LinkRow>, sqlx::Error> {
    dual!(ex, sqlx::query_as("SELECT user_id, purpose, email, expires_at, used_at FROM account_links WHERE token_hash = $1")
        .bind(token_hash), fetch_optional)
}

/// Marks a link used; false when it already was (two uses racing: one wins).
pub async fn use_link(
    ex: impl Into<Ex<'_>>,
    token_hash: &str,
    now: i64,
) -> Result<bool, sqlx::Error> {
    let n = dual!(
        ex,
        sqlx::query(
            "UPDATE account_links SET used_at = $1 WHERE token_hash = $2 AND used_at IS NULL"
        )
        .bind(now)
        .bind(token_hash),
        execute
    )?;
    Ok(n > 0)
}

/// Ends a user's unused links of `purpose` (a new one replaces them; a password change ends
/// the reset links).
pub async fn end_all(
    ex: impl Into<Ex<'_>>,
    user_id: i64,
    purpose: &str,
    now: i64,
) -> Result<(), sqlx::Error> {
    dual!(ex, sqlx::query("UPDATE account_links SET used_at = $1 WHERE user_id = $2 AND purpose = $3 AND used_at IS NULL")
        .bind(now)
        .bind(user_id)
        .bind(purpose), execute)?;
    Ok(())
}
