//! Users and the organiser role.

use crate::db::Ex;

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
    ex: impl Into<Ex<'_>>,
    username: &str,
    password_hash: &str,
    organiser: bool,
    now: i64,
) -> Result<i64, sqlx::Error> {
    dual!(ex, sqlx::query_scalar("INSERT INTO users (username, password_hash, is_organiser, created_at) VALUES ($1, $2, $3, $4) RETURNING id")
        .bind(username)
        .bind(password_hash)
        .bind(organiser)
        .bind(now), fetch_one)
}

/// The user called `username`.
pub async fn by_name(
    ex: impl Into<Ex<'_>>,
    username: &str,
) -> Result<Option<UserRow>, sqlx::Error> {
    dual!(ex, sqlx::query_as("SELECT id, username, password_hash, is_organiser, created_at FROM users WHERE username = $1")
        .bind(username), fetch_optional)
}

/// The user with `id`.
pub async fn by_id(ex: impl Into<Ex<'_>>, id: i64) -> Result<Option<UserRow>, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_as(
            "SELECT id, username, password_hash, is_organiser, created_at FROM users WHERE id = $1",
        )
        .bind(id),
        fetch_optional
    )
}

/// Makes an existing user an organiser, or updates their password.
pub async fn set_organiser(
    ex: impl Into<Ex<'_>>,
    id: i64,
    password_hash: &str,
) -> Result<(), sqlx::Error> {
    dual!(
        ex,
        sqlx::query("UPDATE users SET is_organiser = TRUE, password_hash = $1 WHERE id = $2")
            .bind(password_hash)
            .bind(id),
        execute
    )?;
    Ok(())
}

/// Every username (for the look-alike check at registration).
pub async fn names(ex: impl Into<Ex<'_>>) -> Result<Vec<String>, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_scalar("SELECT username FROM users"),
        fetch_all
    )
}
