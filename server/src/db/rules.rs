//! Who accepted a track's rules for a team, and when.

use crate::db::Ex;

/// Records that `user_id` accepted the rules of `track_id` for `team_id` (the first
/// acceptance is kept); true when this was the first.
pub async fn accept(
    ex: impl Into<Ex<'_>>,
    team_id: i64,
    track_id: i64,
    user_id: i64,
    now: i64,
) -> Result<bool, sqlx::Error> {
    let n = dual!(ex, sqlx::query(
        "INSERT INTO rules_acceptances (team_id, track_id, user_id, accepted_at) VALUES ($1, $2, $3, $4) ON CONFLICT (team_id, track_id) DO NOTHING",
    )
    .bind(team_id)
    .bind(track_id)
    .bind(user_id)
    .bind(now), execute)?;
    Ok(n > 0)
}

/// One acceptance: the team, who accepted, when.
#[derive(Debug, Clone, PartialEq, sqlx::FromRow, serde::Serialize, utoipa::ToSchema)]
pub struct Acceptance {
    pub team: String,
    pub username: String,
    pub accepted_at: i64,
}

/// The acceptance of `team_id` for `track_id`, if any.
pub async fn of_team(
    ex: impl Into<Ex<'_>>,
    team_id: i64,
    track_id: i64,
) -> Result<Option<Acceptance>, sqlx::Error> {
    dual!(ex, sqlx::query_as(
        "SELECT t.name AS team, u.username, r.accepted_at FROM rules_acceptances r JOIN teams t ON t.id = r.team_id \
         JOIN users u ON u.id = r.user_id WHERE r.team_id = $1 AND r.track_id = $2",
    )
    .bind(team_id)
    .bind(track_id), fetch_optional)
}

/// Every acceptance of a track's rules, earliest first.
pub async fn of_track(
    ex: impl Into<Ex<'_>>,
    track_id: i64,
) -> Result<Vec<Acceptance>, sqlx::Error> {
    dual!(ex, sqlx::query_as(
        "SELECT t.name AS team, u.username, r.accepted_at FROM rules_acceptances r JOIN teams t ON t.id = r.team_id \
         JOIN users u ON u.id = r.user_id WHERE r.track_id = $1 ORDER BY r.accepted_at, t.name",
    )
    .bind(track_id), fetch_all)
}
