//! Teams, their invitation codes and members.

use crate::db::Ex;

/// A row of `teams`.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct TeamRow {
    pub id: i64,
    pub name: String,
    pub invite_code: String,
    pub created_at: i64,
    /// The member who manages the team (`None` once the last member has left).
    pub captain_id: Option<i64>,
    /// A new name waiting for an organiser's approval.
    pub pending_name: Option<String>,
}

impl TeamRow {
    /// Whether `name` is this team's (its shown name, or the name waiting for approval),
    /// whatever the case.
    pub fn is_named(&self, name: &str) -> bool {
        self.name.to_lowercase() == name.to_lowercase()
            || self
                .pending_name
                .as_ref()
                .is_some_and(|p| p.to_lowercase() == name.to_lowercase())
    }
}

/// The columns of [`TeamRow`] on `teams t`.
macro_rules! team_columns {
    () => {
        "t.id, t.name, t.invite_code, t.created_at, t.captain_id, t.pending_name"
    };
}

/// The team called `name` (case-insensitive).
pub async fn by_name(ex: impl Into<Ex<'_>>, name: &str) -> Result<Option<TeamRow>, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_as(concat!(
            "SELECT ",
            team_columns!(),
            " FROM teams t WHERE lower(t.name) = lower($1)"
        ))
        .bind(name),
        fetch_optional
    )
}

/// The team whose invitation code is `code`.
pub async fn by_invite(ex: impl Into<Ex<'_>>, code: &str) -> Result<Option<TeamRow>, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_as(concat!(
            "SELECT ",
            team_columns!(),
            " FROM teams t WHERE t.invite_code = $1"
        ))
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
    dual!(
        ex,
        sqlx::query_as(concat!(
            "SELECT ",
            team_columns!(),
            " FROM teams t JOIN team_members m ON m.team_id = t.id WHERE m.user_id = $1"
        ))
        .bind(user_id),
        fetch_optional
    )
}

/// Every team's name (for the look-alike check at registration).
pub async fn names(ex: impl Into<Ex<'_>>) -> Result<Vec<String>, sqlx::Error> {
    dual!(ex, sqlx::query_scalar("SELECT name FROM teams"), fetch_all)
}

/// A team as organisers list them.
#[derive(Debug, Clone, PartialEq, sqlx::FromRow, serde::Serialize, utoipa::ToSchema)]
pub struct TeamListRow {
    pub id: i64,
    pub name: String,
    pub created_at: i64,
    pub members: i64,
    pub submissions: i64,
}

/// Teams whose name or a member's name contains `q` (all with an empty `q`), by id, at most
/// `limit` from `after_id` on.
pub async fn search(
    ex: impl Into<Ex<'_>>,
    q: &str,
    after_id: i64,
    limit: i64,
) -> Result<Vec<TeamListRow>, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_as(
            "SELECT t.id, t.name, t.created_at, \
         (SELECT COUNT(*) FROM team_members m WHERE m.team_id = t.id) AS members, \
         (SELECT COUNT(*) FROM submissions s WHERE s.team_id = t.id) AS submissions \
         FROM teams t WHERE t.id > $1 AND (LOWER(t.name) LIKE $2 ESCAPE '\\' OR EXISTS (\
           SELECT 1 FROM team_members m JOIN users u ON u.id = m.user_id \
           WHERE m.team_id = t.id AND LOWER(u.username) LIKE $2 ESCAPE '\\')) \
         ORDER BY t.id LIMIT $3",
        )
        .bind(after_id)
        .bind(crate::db::users::contains_pattern(q))
        .bind(limit),
        fetch_all
    )
}

/// The team with `id`.
pub async fn by_id(ex: impl Into<Ex<'_>>, id: i64) -> Result<Option<TeamRow>, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_as(concat!(
            "SELECT ",
            team_columns!(),
            " FROM teams t WHERE t.id = $1"
        ))
        .bind(id),
        fetch_optional
    )
}

/// A team's disqualification from a track.
#[derive(Debug, Clone, PartialEq, sqlx::FromRow, serde::Serialize, utoipa::ToSchema)]
pub struct Disqualification {
    pub team: String,
    pub reason: String,
    pub created_at: i64,
}

/// Disqualifies a team on a track (a second call replaces the reason).
pub async fn disqualify(
    ex: impl Into<Ex<'_>>,
    track_id: i64,
    team_id: i64,
    reason: &str,
    by: Option<i64>,
    now: i64,
) -> Result<(), sqlx::Error> {
    dual!(ex, sqlx::query(
        "INSERT INTO disqualifications (track_id, team_id, reason, created_by, created_at) VALUES ($1, $2, $3, $4, $5) \
         ON CONFLICT (track_id, team_id) DO UPDATE SET reason = excluded.reason, created_by = excluded.created_by, created_at = excluded.created_at",
    )
    .bind(track_id)
    .bind(team_id)
    .bind(reason)
    .bind(by)
    .bind(now), execute)?;
    Ok(())
}

/// Lifts a disqualification; false when there was none.
pub async fn requalify(
    ex: impl Into<Ex<'_>>,
    track_id: i64,
    team_id: i64,
) -> Result<bool, sqlx::Error> {
    let n = dual!(
        ex,
        sqlx::query("DELETE FROM disqualifications WHERE track_id = $1 AND team_id = $2")
            .bind(track_id)
            .bind(team_id),
        execute
    )?;
    Ok(n > 0)
}

/// The teams disqualified on a track, by name.
pub async fn disqualified(
    ex: impl Into<Ex<'_>>,
    track_id: i64,
) -> Result<Vec<Disqualification>, sqlx::Error> {
    dual!(ex, sqlx::query_as(
        "SELECT t.name AS team, d.reason, d.created_at FROM disqualifications d JOIN teams t ON t.id = d.team_id \
         WHERE d.track_id = $1 ORDER BY t.name",
    )
    .bind(track_id), fetch_all)
}

/// Why a team is disqualified on a track (`None`: it is not).
pub async fn disqualification(
    ex: impl Into<Ex<'_>>,
    track_id: i64,
    team_id: i64,
) -> Result<Option<String>, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_scalar(
            "SELECT reason FROM disqualifications WHERE track_id = $1 AND team_id = $2"
        )
        .bind(track_id)
        .bind(team_id),
        fetch_optional
    )
}

/// A member of a team.
#[derive(Debug, Clone, PartialEq, sqlx::FromRow, serde::Serialize, utoipa::ToSchema)]
pub struct Member {
    #[serde(skip)]
    pub user_id: i64,
    pub username: String,
    pub joined_at: i64,
}

/// A team's members, in joining order.
pub async fn members(ex: impl Into<Ex<'_>>, team_id: i64) -> Result<Vec<Member>, sqlx::Error> {
    dual!(ex, sqlx::query_as("SELECT u.id AS user_id, u.username, m.joined_at FROM users u JOIN team_members m ON m.user_id = u.id WHERE m.team_id = $1 ORDER BY m.joined_at, u.id")
        .bind(team_id), fetch_all)
}

/// A member of one of several teams, for the organisers' list.
#[derive(Debug, Clone, PartialEq, sqlx::FromRow)]
pub struct ListedMember {
    pub team_id: i64,
    pub username: String,
    pub captain: bool,
}

/// The members of these teams (captains marked), by team in joining order, in queries of at
/// most [`crate::db::IN_CHUNK`] ids.
///
/// # Errors
/// Database errors.
pub async fn members_of(
    db: &crate::db::Db,
    team_ids: &[i64],
) -> Result<Vec<ListedMember>, sqlx::Error> {
    crate::fetch_in_chunks!(db, team_ids, ListedMember, |ph| format!(
        "SELECT m.team_id, u.username, (t.captain_id IS NOT NULL AND t.captain_id = u.id) AS captain \
         FROM team_members m JOIN users u ON u.id = m.user_id JOIN teams t ON t.id = m.team_id \
         WHERE m.team_id IN ({ph}) ORDER BY m.team_id, m.joined_at, u.id"
    ))
}

/// Takes a user out of their team; false when they were in none.
pub async fn remove_member(
    ex: impl Into<Ex<'_>>,
    team_id: i64,
    user_id: i64,
) -> Result<bool, sqlx::Error> {
    let n = dual!(
        ex,
        sqlx::query("DELETE FROM team_members WHERE team_id = $1 AND user_id = $2")
            .bind(team_id)
            .bind(user_id),
        execute
    )?;
    Ok(n > 0)
}

/// Sets the captain (`None`: the team has no members left).
pub async fn set_captain(
    ex: impl Into<Ex<'_>>,
    team_id: i64,
    user_id: Option<i64>,
) -> Result<(), sqlx::Error> {
    dual!(
        ex,
        sqlx::query("UPDATE teams SET captain_id = $1 WHERE id = $2")
            .bind(user_id)
            .bind(team_id),
        execute
    )?;
    Ok(())
}

/// Renames a team (any pending name is dropped).
pub async fn rename(ex: impl Into<Ex<'_>>, team_id: i64, name: &str) -> Result<(), sqlx::Error> {
    dual!(
        ex,
        sqlx::query("UPDATE teams SET name = $1, pending_name = NULL WHERE id = $2")
            .bind(name)
            .bind(team_id),
        execute
    )?;
    Ok(())
}

/// Sets or clears the name awaiting approval.
pub async fn set_pending_name(
    ex: impl Into<Ex<'_>>,
    team_id: i64,
    name: Option<&str>,
) -> Result<(), sqlx::Error> {
    dual!(
        ex,
        sqlx::query("UPDATE teams SET pending_name = $1 WHERE id = $2")
            .bind(name)
            .bind(team_id),
        execute
    )?;
    Ok(())
}

/// Replaces the invitation code.
pub async fn set_invite(
    ex: impl Into<Ex<'_>>,
    team_id: i64,
    code: &str,
) -> Result<(), sqlx::Error> {
    dual!(
        ex,
        sqlx::query("UPDATE teams SET invite_code = $1 WHERE id = $2")
            .bind(code)
            .bind(team_id),
        execute
    )?;
    Ok(())
}

/// The teams whose new name waits for approval.
pub async fn pending_renames(ex: impl Into<Ex<'_>>) -> Result<Vec<TeamRow>, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_as(concat!(
            "SELECT ",
            team_columns!(),
            " FROM teams t WHERE t.pending_name IS NOT NULL ORDER BY t.id"
        )),
        fetch_all
    )
}

/// Locks a team's row until the end of the transaction (a no-op update: PostgreSQL takes the
/// row lock; SQLite's write transaction holds the whole database already).
pub async fn lock(ex: impl Into<Ex<'_>>, team_id: i64) -> Result<(), sqlx::Error> {
    dual!(
        ex,
        sqlx::query("UPDATE teams SET id = id WHERE id = $1").bind(team_id),
        execute
    )?;
    Ok(())
}
