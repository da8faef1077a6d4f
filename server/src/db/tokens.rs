//! API tokens, stored as SHA-256 hashes.

use sqlx::SqliteExecutor;

/// Stores a new token's hash.
pub async fn insert(
    ex: impl SqliteExecutor<'_>,
    user_id: i64,
    token_hash: &str,
    prefix: &str,
    now: i64,
) -> Result<i64, sqlx::Error> {
    sqlx::query_scalar("INSERT INTO api_tokens (user_id, token_hash, prefix, created_at) VALUES (?, ?, ?, ?) RETURNING id")
        .bind(user_id)
        .bind(token_hash)
        .bind(prefix)
        .bind(now)
        .fetch_one(ex)
        .await
}

/// The user id of a live (not revoked) token, recording its use.
pub async fn use_token(
    ex: impl SqliteExecutor<'_>,
    token_hash: &str,
    now: i64,
) -> Result<Option<i64>, sqlx::Error> {
    sqlx::query_scalar("UPDATE api_tokens SET last_used_at = ? WHERE token_hash = ? AND revoked_at IS NULL RETURNING user_id")
        .bind(now)
        .bind(token_hash)
        .fetch_optional(ex)
        .await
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
pub async fn of_user(
    ex: impl SqliteExecutor<'_>,
    user_id: i64,
) -> Result<Vec<TokenRow>, sqlx::Error> {
    sqlx::query_as("SELECT id, prefix, created_at, last_used_at, revoked_at FROM api_tokens WHERE user_id = ? ORDER BY id DESC")
        .bind(user_id)
        .fetch_all(ex)
        .await
}

/// Revokes one of a user's tokens; false when there is no such live token.
pub async fn revoke(
    ex: impl SqliteExecutor<'_>,
    user_id: i64,
    token_id: i64,
    now: i64,
) -> Result<bool, sqlx::Error> {
    let r = sqlx::query(
        "UPDATE api_tokens SET revoked_at = ? WHERE id = ? AND user_id = ? AND revoked_at IS NULL",
    )
    .bind(now)
    .bind(token_id)
    .bind(user_id)
    .execute(ex)
    .await?;
    Ok(r.rows_affected() == 1)
}
