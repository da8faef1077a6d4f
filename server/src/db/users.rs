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
    /// The e-mail address, as given (unique whatever its case).
    pub email: Option<String>,
    /// When the address was confirmed through a link sent to it (`None` after a change).
    pub email_verified_at: Option<i64>,
    /// When the account was deleted (anonymised: `deleted-<id>`, no address or password).
    pub deleted_at: Option<i64>,
    /// Mail when one of the team's submissions is scored or fails.
    pub notify_results: bool,
    /// Mail 24 h before a track's submissions close.
    pub notify_deadlines: bool,
    /// Mail for each announcement.
    pub notify_announcements: bool,
    /// The key of the user's unsubscribe links (set at the first opt-in).
    pub notify_key: Option<String>,
}

/// The columns of [`UserRow`], for the queries that read one.
macro_rules! user_columns {
    () => {
        "id, username, password_hash, is_organiser, created_at, disabled_at, email, email_verified_at, deleted_at, notify_results, notify_deadlines, notify_announcements, notify_key"
    };
}

impl UserRow {
    /// The address mail may go to: set and verified.
    pub fn verified_email(&self) -> Option<&str> {
        self.email
            .as_deref()
            .filter(|_| self.email_verified_at.is_some())
    }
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
    dual!(
        ex,
        sqlx::query_as(concat!(
            "SELECT ",
            user_columns!(),
            " FROM users WHERE username = $1"
        ))
        .bind(username),
        fetch_optional
    )
}

/// The user with `id`.
pub async fn by_id(ex: impl Into<Ex<'_>>, id: i64) -> Result<Option<UserRow>, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_as(concat!(
            "SELECT ",
            user_columns!(),
            " FROM users WHERE id = $1"
        ))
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
    pub email: Option<String>,
    pub email_verified_at: Option<i64>,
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
         (SELECT COUNT(*) FROM submissions s WHERE s.user_id = u.id) AS submissions, u.email, u.email_verified_at \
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

/// The user whose address is `email` (any case).
pub async fn by_email(ex: impl Into<Ex<'_>>, email: &str) -> Result<Option<UserRow>, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_as(concat!(
            "SELECT ",
            user_columns!(),
            " FROM users WHERE lower(email) = lower($1)"
        ))
        .bind(email),
        fetch_optional
    )
}

/// The user whose unsubscribe links carry `key`.
pub async fn by_notify_key(
    ex: impl Into<Ex<'_>>,
    key: &str,
) -> Result<Option<UserRow>, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_as(concat!(
            "SELECT ",
            user_columns!(),
            " FROM users WHERE notify_key = $1"
        ))
        .bind(key),
        fetch_optional
    )
}

/// Sets the address (`None` removes it) and whether it is verified (when).
pub async fn set_email(
    ex: impl Into<Ex<'_>>,
    id: i64,
    email: Option<&str>,
    verified_at: Option<i64>,
) -> Result<(), sqlx::Error> {
    dual!(
        ex,
        sqlx::query("UPDATE users SET email = $1, email_verified_at = $2 WHERE id = $3")
            .bind(email)
            .bind(verified_at)
            .bind(id),
        execute
    )?;
    Ok(())
}

/// Makes `email` the account's address, confirmed at `now` (the address of a verification
/// link just opened).
pub async fn confirm_email(
    ex: impl Into<Ex<'_>>,
    id: i64,
    email: &str,
    now: i64,
) -> Result<(), sqlx::Error> {
    dual!(
        ex,
        sqlx::query("UPDATE users SET email = $3, email_verified_at = $1 WHERE id = $2")
            .bind(now)
            .bind(id)
            .bind(email),
        execute
    )?;
    Ok(())
}

/// The notification choices of a user, and the key of their unsubscribe links.
pub async fn set_notifications(
    ex: impl Into<Ex<'_>>,
    id: i64,
    choice: [bool; 3],
    key: Option<&str>,
) -> Result<(), sqlx::Error> {
    dual!(ex, sqlx::query("UPDATE users SET notify_results = $1, notify_deadlines = $2, notify_announcements = $3, notify_key = COALESCE(notify_key, $4) WHERE id = $5")
        .bind(choice[0])
        .bind(choice[1])
        .bind(choice[2])
        .bind(key)
        .bind(id), execute)?;
    Ok(())
}

/// Anonymises a user: `deleted-<id>`, no address, an unusable password, no notifications.
pub async fn anonymise(ex: impl Into<Ex<'_>>, id: i64, now: i64) -> Result<(), sqlx::Error> {
    dual!(ex, sqlx::query("UPDATE users SET username = $1, password_hash = '!', email = NULL, email_verified_at = NULL, \
         notify_results = FALSE, notify_deadlines = FALSE, notify_announcements = FALSE, notify_key = NULL, deleted_at = $2 WHERE id = $3")
        .bind(format!("deleted-{id}"))
        .bind(now)
        .bind(id), execute)?;
    Ok(())
}

/// Which notification a query asks about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Notice {
    Results,
    Deadlines,
    Announcements,
}

/// The verified addresses that asked for `notice`, with their unsubscribe keys; only the
/// members of `team` when given.
pub async fn subscribers(
    ex: impl Into<Ex<'_>>,
    notice: Notice,
    team: Option<i64>,
) -> Result<Vec<(String, String)>, sqlx::Error> {
    let which: i64 = match notice {
        Notice::Results => 0,
        Notice::Deadlines => 1,
        Notice::Announcements => 2,
    };
    dual!(ex, sqlx::query_as(
        "SELECT u.email, u.notify_key FROM users u WHERE \
         (($2 = 0 AND u.notify_results) OR ($2 = 1 AND u.notify_deadlines) OR ($2 = 2 AND u.notify_announcements)) \
         AND u.email IS NOT NULL AND u.email_verified_at IS NOT NULL AND u.notify_key IS NOT NULL \
         AND u.disabled_at IS NULL AND u.deleted_at IS NULL \
         AND (CAST($1 AS BIGINT) IS NULL OR EXISTS (SELECT 1 FROM team_members m WHERE m.user_id = u.id AND m.team_id = $1)) ORDER BY u.id")
        .bind(team)
        .bind(which), fetch_all)
}

/// How many accounts (not deleted) and teams there are.
pub async fn counts(ex: impl Into<Ex<'_>>) -> Result<(i64, i64), sqlx::Error> {
    dual!(
        ex,
        sqlx::query_as(
            "SELECT (SELECT COUNT(*) FROM users WHERE username NOT LIKE 'deleted-%'), (SELECT COUNT(*) FROM teams)"
        ),
        fetch_one
    )
}
