//! Users and the organiser role.

use sqlx::SqliteExecutor;

/// A row of `users`. Its `Debug` leaves the password hash out.
#[derive(Clone, sqlx::FromRow)]
pub struct UserRow {
    pub id: i64,
    pub username: String,
    pub password_hash: String,
    pub is_organiser: bool,
    pub created_at: i64,
}

impl std::fmt::Debug for UserRow {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("UserRow")
            .field("id", &self.id)
            .field("username", &self.username)
            .field("is_organiser", &self.is_organiser)
            .finish_non_exhaustive()
    }
}

/// Inserts a user; `Err` with a unique violation when the name is taken.
pub async fn insert(
    ex: impl SqliteExecutor<'_>,
    username: &str,
    password_hash: &str,
    organiser: bool,
    now: i64,
) -> Result<i64, sqlx::Error> {
    sqlx::query_scalar("INSERT INTO users (username, password_hash, is_organiser, created_at) VALUES (?, ?, ?, ?) RETURNING id")
        .bind(username)
        .bind(password_hash)
        .bind(organiser)
        .bind(now)
        .fetch_one(ex)
        .await
}

/// The user called `username`.
pub async fn by_name(
    ex: impl SqliteExecutor<'_>,
    username: &str,
) -> Result<Option<UserRow>, sqlx::Error> {
    sqlx::query_as("SELECT id, username, password_hash, is_organiser, created_at FROM users WHERE username = ?")
        .bind(username)
        .fetch_optional(ex)
        .await
}

/// The user with `id`.
pub async fn by_id(ex: impl SqliteExecutor<'_>, id: i64) -> Result<Option<UserRow>, sqlx::Error> {
    sqlx::query_as(
        "SELECT id, username, password_hash, is_organiser, created_at FROM users WHERE id = ?",
    )
    .bind(id)
    .fetch_optional(ex)
    .await
}

/// Makes an existing user an organiser, or updates their password.
pub async fn set_organiser(
    ex: impl SqliteExecutor<'_>,
    id: i64,
    password_hash: &str,
) -> Result<(), sqlx::Error> {
    sqlx::query("UPDATE users SET is_organiser = 1, password_hash = ? WHERE id = ?")
        .bind(password_hash)
        .bind(id)
        .execute(ex)
        .await?;
    Ok(())
}

/// Every username (for the look-alike check at registration).
pub async fn names(ex: impl SqliteExecutor<'_>) -> Result<Vec<String>, sqlx::Error> {
    sqlx::query_scalar("SELECT username FROM users")
        .fetch_all(ex)
        .await
}
