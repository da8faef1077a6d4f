//! API tokens, stored as SHA-256 hashes.

use crate::db::Ex;

/// Stores a new token's hash.
pub async fn insert(
    ex: impl Into<Ex<'_>>,
    user_id: i64,
    token_hash: &str,
    prefix: &str,
    now: i64,
) -> Result<i64, sqlx::Error> {
    dual!(ex, sqlx::query_scalar("INSERT INTO api_tokens (user_id, token_hash, prefix, created_at) VALUES ($1, $2, $3, $4) RETURNING id")
        .bind(user_id)
        .bind(token_hash)
        .bind(prefix)
        .bind(now), fetch_one)
}

/// The user id of a live (not revoked) token, recording its use.
pub async fn use_token(
    ex: impl Into<Ex<'_>>,
    token_hash: &str,
    now: i64,
) -> Result<Option<i64>, sqlx::Error> {
    dual!(ex, sqlx::query_scalar("UPDATE api_tokens SET last_used_at = $1 WHERE token_hash = $2 AND revoked_at IS NULL RETURNING user_id")
        .bind(now)
        .bind(token_hash), fetch_optional)
}

/// Whether a live API token has this hash (without recording a use).
pub async fn is_live(ex: impl Into<Ex<'_>>, token_hash: &str) -> Result<bool, sqlx::Error> {
    let n: i64 = dual!(
        ex,
        sqlx::query_scalar(
            "SELECT COUNT(*) FROM api_tokens WHERE token_hash = $1 AND revoked_at IS NULL"
        )
        .bind(token_hash),
        fetch_one
    )?;
    Ok(n > 0)
}

/// A row of `api_tokens`, without the hash.
#[derive(Debug, Clone, sqlx::FromRow, serde::Serialize, utoipa::ToSchema)]
pub struct TokenRow {
    pub id: i64,
    pub prefix: String,
    pub created_at: i64,
    pub last_used_at: Option<i64>,
    pub revoked_at: Option<i64>,
}

/// A user's tokens, newest first.
pub async fn of_user(ex: impl Into<Ex<'_>>, user_id: i64) -> Result<Vec<TokenRow>, sqlx::Error> {
    dual!(ex, sqlx::query_as("SELECT id, prefix, created_at, last_used_at, revoked_at FROM api_tokens WHERE user_id = $1 ORDER BY id DESC")
        .bind(user_id), fetch_all)
}

/// Revokes one of a user's tokens; false when there is no such live token.
pub async fn revoke(
    ex: impl Into<Ex<'_>>,
    user_id: i64,
    token_id: i64,
    now: i64,
) -> Result<bool, sqlx::Error> {
    let r = dual!(ex, sqlx::query(
        "UPDATE api_tokens SET revoked_at = $1 WHERE id = $2 AND user_id = $3 AND revoked_at IS NULL",
    )
    .bind(now)
    .bind(token_id)
    .bind(user_id), execute)?;
    Ok(r == 1)
}

/// Revokes every live token of a user; how many.
pub async fn revoke_all(ex: impl Into<Ex<'_>>, user_id: i64, now: i64) -> Result<u64, sqlx::Error> {
    dual!(
        ex,
        sqlx::query(
            "UPDATE api_tokens SET revoked_at = $1 WHERE user_id = $2 AND revoked_at IS NULL"
        )
        .bind(now)
        .bind(user_id),
        execute
    )
}

/// Revokes every live token of a user but the one hashed `keep`; how many.
pub async fn revoke_all_but(
    ex: impl Into<Ex<'_>>,
    user_id: i64,
    keep: &str,
    now: i64,
) -> Result<u64, sqlx::Error> {
    dual!(
        ex,
        sqlx::query(
            "UPDATE api_tokens SET revoked_at = $1 WHERE user_id = $2 AND revoked_at IS NULL AND token_hash <> $3"
        )
        .bind(now)
        .bind(user_id)
        .bind(keep),
        execute
    )
}
