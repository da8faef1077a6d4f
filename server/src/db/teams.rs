//! Teams, their invitation codes and members.

use crate::db::Ex;

/// A row of `teams`.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct TeamRow {
    pub id: i64,
    pub name: String,
    pub invite_code: String,
    pub created_at: i64,
}

/// The team called `name` (case-insensitive).
pub async fn by_name(ex: impl Into<Ex<'_>>, name: &str) -> Result<Option<TeamRow>, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_as(
            "SELECT id, name, invite_code, created_at FROM teams WHERE lower(name) = lower($1)"
        )
        .bind(name),
        fetch_optional
    )
}

/// The team whose invitation code is `code`.
pub async fn by_invite(ex: impl Into<Ex<'_>>, code: &str) -> Result<Option<TeamRow>, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_as(
            "SELECT id, name, invite_code, created_at FROM teams WHERE invite_code = $1"
        )
        .bind(code),
        fetch_optional
    )
}

/// Creates a team.
pub async fn insert(
    ex: impl Into<Ex<'_>>,
    name: &str,
    invite_code: &str,
    now: i64,
) -> Result<i64, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_scalar(
            "INSERT INTO teams (name, invite_code, created_at) VALUES ($1, $2, $3) RETURNING id",
        )
        .bind(name)
        .bind(invite_code)
        .bind(now),
        fetch_one
    )
}

/// Adds a user to a team.
pub async fn add_member(
    ex: impl Into<Ex<'_>>,
    team_id: i64,
    user_id: i64,
    now: i64,
) -> Result<(), sqlx::Error> {
    dual!(
        ex,
        sqlx::query("INSERT INTO team_members (team_id, user_id, joined_at) VALUES ($1, $2, $3)")
            .bind(team_id)
            .bind(user_id)
            .bind(now),
        execute
    )?;
    Ok(())
}

/// The team of a user, if any.
pub async fn of_user(ex: impl Into<Ex<'_>>, user_id: i64) -> Result<Option<TeamRow>, sqlx::Error> {
    dual!(ex, sqlx::query_as(
        "SELECT t.id, t.name, t.invite_code, t.created_at FROM teams t JOIN team_members m ON m.team_id = t.id WHERE m.user_id = $1",
    )
    .bind(user_id), fetch_optional)
}

/// Usernames of a team's members, in joining order.
pub async fn member_names(ex: impl Into<Ex<'_>>, team_id: i64) -> Result<Vec<String>, sqlx::Error> {
    dual!(ex, sqlx::query_scalar("SELECT u.username FROM users u JOIN team_members m ON m.user_id = u.id WHERE m.team_id = $1 ORDER BY m.joined_at, u.id")
        .bind(team_id), fetch_all)
}

/// Every team's name (for the look-alike check at registration).
pub async fn names(ex: impl Into<Ex<'_>>) -> Result<Vec<String>, sqlx::Error> {
    dual!(ex, sqlx::query_scalar("SELECT name FROM teams"), fetch_all)
}
