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
    /// When an organiser disabled the account (it cannot sign in; its submissions stay).
    pub disabled_at: Option<i64>,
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
    dual!(ex, sqlx::query_as("SELECT id, username, password_hash, is_organiser, created_at, disabled_at FROM users WHERE username = $1")
        .bind(username), fetch_optional)
}

/// The user with `id`.
pub async fn by_id(ex: impl Into<Ex<'_>>, id: i64) -> Result<Option<UserRow>, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_as(
            "SELECT id, username, password_hash, is_organiser, created_at, disabled_at FROM users WHERE id = $1",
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

/// A user as organisers list them: team and submission count, never the password hash.
#[derive(Debug, Clone, PartialEq, sqlx::FromRow, serde::Serialize, utoipa::ToSchema)]
pub struct UserListRow {
    pub id: i64,
    pub username: String,
    pub is_organiser: bool,
    pub disabled_at: Option<i64>,
    pub created_at: i64,
    pub team: Option<String>,
    pub submissions: i64,
}

/// `text` as a case-insensitive `LIKE` pattern that matches it anywhere (its `%`, `_` and
/// `\` taken literally, with `ESCAPE '\'`).
pub fn contains_pattern(text: &str) -> String {
    let mut p = String::from("%");
    for c in text.to_lowercase().chars() {
        if matches!(c, '%' | '_' | '\\') {
            p.push('\\');
        }
        p.push(c);
    }
    p.push('%');
    p
}

/// Users whose name or team's name contains `q` (all with an empty `q`), by id, at most
/// `limit` from `after_id` on.
pub async fn search(
    ex: impl Into<Ex<'_>>,
    q: &str,
    after_id: i64,
    limit: i64,
) -> Result<Vec<UserListRow>, sqlx::Error> {
    dual!(ex, sqlx::query_as(
        "SELECT u.id, u.username, u.is_organiser, u.disabled_at, u.created_at, t.name AS team, \
         (SELECT COUNT(*) FROM submissions s WHERE s.user_id = u.id) AS submissions \
         FROM users u LEFT JOIN team_members m ON m.user_id = u.id LEFT JOIN teams t ON t.id = m.team_id \
         WHERE u.id > $1 AND (LOWER(u.username) LIKE $2 ESCAPE '\\' OR LOWER(COALESCE(t.name, '')) LIKE $2 ESCAPE '\\') \
         ORDER BY u.id LIMIT $3",
    )
    .bind(after_id)
    .bind(contains_pattern(q))
    .bind(limit), fetch_all)
}

/// Disables (`Some(time)`) or enables (`None`) an account.
pub async fn set_disabled(
    ex: impl Into<Ex<'_>>,
    id: i64,
    disabled_at: Option<i64>,
) -> Result<(), sqlx::Error> {
    dual!(
        ex,
        sqlx::query("UPDATE users SET disabled_at = $1 WHERE id = $2")
            .bind(disabled_at)
            .bind(id),
        execute
    )?;
    Ok(())
}

/// Gives or takes the organiser role.
pub async fn set_role(ex: impl Into<Ex<'_>>, id: i64, organiser: bool) -> Result<(), sqlx::Error> {
    dual!(
        ex,
        sqlx::query("UPDATE users SET is_organiser = $1 WHERE id = $2")
            .bind(organiser)
            .bind(id),
        execute
    )?;
    Ok(())
}

/// How many enabled organisers there are.
pub async fn organiser_count(ex: impl Into<Ex<'_>>) -> Result<i64, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_scalar(
            "SELECT COUNT(*) FROM users WHERE is_organiser = TRUE AND disabled_at IS NULL"
        ),
        fetch_one
    )
}

/// Sets a user's password hash.
pub async fn set_password(ex: impl Into<Ex<'_>>, id: i64, hash: &str) -> Result<(), sqlx::Error> {
    dual!(
        ex,
        sqlx::query("UPDATE users SET password_hash = $1 WHERE id = $2")
            .bind(hash)
            .bind(id),
        execute
    )?;
    Ok(())
}
