//! Organisers' view of people: listing and searching users and teams, disabling accounts,
//! giving the organiser role, and disqualifying a team on a track. Each change is recorded in
//! the audit log ([`crate::audit`]) inside its own transaction.

use serde::Deserialize;
use serde_json::json;

use crate::audit::{self, Action, Actor};
use crate::db::teams::{self, TeamListRow};
use crate::db::tracks::TrackRow;
use crate::db::users::{self, UserListRow};
use crate::db::{sessions, tokens};
use crate::error::{ApiError, ApiResult};
use crate::state::AppState;

/// Rows per page of a listing (`?after=` the last id for the next page).
pub const PAGE: i64 = 50;

/// Longest search text.
const MAX_QUERY: usize = 100;

/// A search text, checked.
///
/// # Errors
/// 422 when longer than [`MAX_QUERY`] characters.
fn query(q: &str) -> ApiResult<&str> {
    if q.chars().count() > MAX_QUERY {
        return Err(ApiError::Unprocessable(format!(
            "q must be at most {MAX_QUERY} characters"
        )));
    }
    Ok(q.trim())
}

/// Query of the people listings: a search text and the last id of the previous page.
#[derive(Debug, Default, serde::Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct PeopleQuery {
    /// Text the name (or a member's or team's name) contains; all without it.
    #[serde(default)]
    #[param(required = false)]
    pub q: String,
    /// The last id of the previous page (0: the first page).
    #[serde(default)]
    #[param(required = false)]
    pub after: i64,
}

/// Users whose name or team contains `q`, [`PAGE`] at a time after id `after`.
///
/// # Errors
/// 422 for an overlong `q`, database errors.
pub async fn users(state: &AppState, q: &str, after: i64) -> ApiResult<Vec<UserListRow>> {
    Ok(users::search(&state.db, query(q)?, after, PAGE).await?)
}

/// Teams whose name or a member's name contains `q`, [`PAGE`] at a time after id `after`.
///
/// # Errors
/// 422 for an overlong `q`, database errors.
pub async fn teams(state: &AppState, q: &str, after: i64) -> ApiResult<Vec<TeamListRow>> {
    Ok(teams::search(&state.db, query(q)?, after, PAGE).await?)
}

/// An organiser's change to a user; absent fields keep their value.
#[derive(Debug, Default, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct UserPatch {
    /// Disabled: the user's sessions and API tokens end at once and they cannot sign in
    /// again; their team's submissions stay. `false` lets them sign in again.
    pub disabled: Option<bool>,
    /// The organiser role.
    pub organiser: Option<bool>,
}

/// Applies `patch` to user `id`. An organiser cannot disable themselves or take their own
/// role, so a challenge always keeps an organiser who can undo a change.
///
/// # Errors
/// 404 for an unknown user, 409 for a change to oneself, database errors.
pub async fn update_user(
    state: &AppState,
    actor: &Actor,
    id: i64,
    patch: UserPatch,
) -> ApiResult<UserListRow> {
    let now = state.now();
    let mut tx = state.db.begin_write().await?;
    let user = users::by_id(&mut tx, id)
        .await?
        .ok_or_else(|| ApiError::not_found("user"))?;
    let myself = actor.id == Some(id);
    if myself && (patch.disabled == Some(true) || patch.organiser == Some(false)) {
        return Err(ApiError::Conflict(
            "you cannot disable your own account or take your own organiser role".into(),
        ));
    }
    let state_of =
        |disabled: bool, organiser: bool| json!({"disabled": disabled, "organiser": organiser});
    let before = state_of(user.disabled_at.is_some(), user.is_organiser);
    let disabled = patch.disabled.unwrap_or(user.disabled_at.is_some());
    let organiser = patch.organiser.unwrap_or(user.is_organiser);
    if disabled != user.disabled_at.is_some() {
        users::set_disabled(&mut tx, id, disabled.then_some(now)).await?;
        if disabled {
            sessions::delete_all(&mut tx, id).await?;
            tokens::revoke_all(&mut tx, id, now).await?;
        }
    }
    if organiser != user.is_organiser {
        users::set_role(&mut tx, id, organiser).await?;
    }
    let after = state_of(disabled, organiser);
    let name = match (user.disabled_at.is_some(), disabled) {
        (false, true) => "user.disable",
        (true, false) => "user.enable",
        _ => "user.update",
    };
    let action = Action::new(name, None, format!("{} ({id})", user.username)).diff(&before, &after);
    audit::record(&mut tx, actor, now, action).await?;
    tx.commit().await?;
    tracing::info!(
        user.id = id,
        disabled,
        organiser,
        "user changed by an organiser"
    );
    users::search(&state.db, "", id - 1, 1)
        .await?
        .into_iter()
        .next()
        .ok_or_else(|| ApiError::not_found("user"))
}

/// A disqualification as organisers send it.
#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NewDisqualification {
    /// The team's name.
    pub team: String,
    /// Shown to the team on its submissions (1 to 500 characters).
    pub reason: String,
}

/// The team called `name`.
///
/// # Errors
/// 404.
async fn team_named(state: &AppState, name: &str) -> ApiResult<teams::TeamRow> {
    teams::by_name(&state.db, name)
        .await?
        .ok_or_else(|| ApiError::not_found(&format!("team '{name}'")))
}

/// Disqualifies a team on a track: its submissions are not entries there (SPEC 3.7), and the
/// team sees the reason on each of them. A second call replaces the reason.
///
/// # Errors
/// 404 for an unknown team, 422 for an empty or overlong reason.
pub async fn disqualify(
    state: &AppState,
    actor: &Actor,
    track: &TrackRow,
    new: NewDisqualification,
) -> ApiResult<teams::Disqualification> {
    let reason = new.reason.trim();
    if reason.is_empty() || reason.chars().count() > 500 {
        return Err(ApiError::Unprocessable(
            "reason must be 1 to 500 characters (the team is shown it)".into(),
        ));
    }
    let team = team_named(state, &new.team).await?;
    let now = state.now();
    let mut tx = state.db.begin_write().await?;
    let before = teams::disqualification(&mut tx, track.id, team.id).await?;
    teams::disqualify(&mut tx, track.id, team.id, reason, actor.id, now).await?;
    let action = Action::new("team.disqualify", Some(&track.slug), &team.name).change(
        before.map_or(serde_json::Value::Null, |r| json!({"reason": r})),
        json!({"reason": reason}),
    );
    audit::record(&mut tx, actor, now, action).await?;
    tx.commit().await?;
    state.boards_changed().await;
    Ok(teams::Disqualification {
        team: team.name,
        reason: reason.to_owned(),
        created_at: now,
    })
}

/// Lifts a team's disqualification on a track.
///
/// # Errors
/// 404 for an unknown team or one not disqualified there.
pub async fn requalify(
    state: &AppState,
    actor: &Actor,
    track: &TrackRow,
    team_name: &str,
) -> ApiResult<()> {
    let team = team_named(state, team_name).await?;
    let mut tx = state.db.begin_write().await?;
    let Some(reason) = teams::disqualification(&mut tx, track.id, team.id).await? else {
        return Err(ApiError::not_found(&format!(
            "a disqualification of team '{team_name}' on track '{}'",
            track.slug
        )));
    };
    teams::requalify(&mut tx, track.id, team.id).await?;
    let action = Action::new("team.requalify", Some(&track.slug), &team.name)
        .change(json!({"reason": reason}), serde_json::Value::Null);
    audit::record(&mut tx, actor, state.now(), action).await?;
    tx.commit().await?;
    state.boards_changed().await;
    Ok(())
}
