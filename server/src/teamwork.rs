//! Team membership after registration: joining with an invitation code, leaving, the
//! captain (the creator; for teams made before captains existed, the earliest member;
//! transferable), who removes members, renames the team (waiting for an organiser's approval
//! when the challenge asks for it) and replaces the invitation code; the organiser's
//! `max_team_size`.
//!
//! Membership is read on every request (the extractors look the team up), so a removed
//! member's sessions and tokens lose the team at once. A team whose last member leaves keeps
//! its submissions and entries, without a captain; anyone with its code may join it again.

use serde::{Deserialize, Serialize};

use crate::audit::{self, Action, Actor};
use crate::auth::{self, TeamMember};
use crate::db::Tx;
use crate::db::teams::{self, Member, TeamRow};
use crate::db::users::UserRow;
use crate::error::{ApiError, ApiResult};
use crate::names;
use crate::state::AppState;

/// The caller's team as its members see it.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct TeamView {
    pub name: String,
    /// A new name waiting for an organiser's approval.
    pub pending_name: Option<String>,
    /// Usernames of the members, in joining order.
    pub members: Vec<String>,
    /// The captain's username.
    pub captain: Option<String>,
    /// The invitation code that lets others join.
    pub invite: String,
    /// The organiser's limit (`null`: none).
    pub max_team_size: Option<u32>,
}

/// The view of `team`.
///
/// # Errors
/// Database errors.
pub async fn view(state: &AppState, team: &TeamRow) -> ApiResult<TeamView> {
    let members = teams::members(&state.db, team.id).await?;
    let rules = crate::challenge::account_rules(&state.db).await?;
    Ok(TeamView {
        name: team.name.clone(),
        pending_name: team.pending_name.clone(),
        captain: members
            .iter()
            .find(|m| Some(m.user_id) == team.captain_id)
            .map(|m| m.username.clone()),
        members: members.into_iter().map(|m| m.username).collect(),
        invite: team.invite_code.clone(),
        max_team_size: rules.max_team_size,
    })
}

/// Compares two secrets in time that does not depend on where they differ.
pub fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// The team of an invitation code, checked in constant time against the stored code.
///
/// # Errors
/// 403 for an unknown code.
pub async fn team_of_code(ex: impl Into<crate::db::Ex<'_>>, code: &str) -> ApiResult<TeamRow> {
    let refused = || {
        ApiError::Forbidden(
            "this invitation code is not valid; ask your team for its current code".into(),
        )
    };
    let code = code.trim();
    let team = teams::by_invite(ex, code).await?.ok_or_else(refused)?;
    if constant_time_eq(code.as_bytes(), team.invite_code.as_bytes()) {
        Ok(team)
    } else {
        Err(refused())
    }
}

/// Refuses a join that would pass the organiser's limit.
///
/// # Errors
/// 409 naming the limit.
pub async fn check_room(state: &AppState, tx: &mut Tx, team: &TeamRow) -> ApiResult<()> {
    let Some(max) = crate::challenge::account_rules(&state.db)
        .await?
        .max_team_size
    else {
        return Ok(());
    };
    // Two joins at once must not both see room: the team's row is locked for the rest of the
    // transaction (PostgreSQL; SQLite's write transactions are serial already).
    teams::lock(&mut *tx, team.id).await?;
    let n = teams::members(&mut *tx, team.id).await?.len();
    if n >= max as usize {
        return Err(ApiError::Conflict(format!(
            "team '{}' is full: teams have at most {max} members",
            team.name
        )));
    }
    Ok(())
}

/// `POST /api/v1/team/join` body.
#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct JoinRequest {
    pub invite: String,
}

/// A user without a team joins the team of an invitation code (and becomes its captain when
/// it has none); returns the team as it is now.
///
/// # Errors
/// 409 when already in a team or the team is full; 403 for a wrong code.
pub async fn join(state: &AppState, user: &UserRow, code: &str) -> ApiResult<TeamRow> {
    crate::error::retry_contention(move || join_once(state, user, code)).await
}

/// One try of [`join`] (one transaction).
async fn join_once(state: &AppState, user: &UserRow, code: &str) -> ApiResult<TeamRow> {
    let mut tx = state.db.begin_write().await?;
    if let Some(t) = teams::of_user(&mut tx, user.id).await? {
        return Err(ApiError::Conflict(format!(
            "you are in team '{}': leave it first",
            t.name
        )));
    }
    let mut team = team_of_code(&mut tx, code).await?;
    check_room(state, &mut tx, &team).await?;
    teams::add_member(&mut tx, team.id, user.id, state.now()).await?;
    if team.captain_id.is_none() {
        teams::set_captain(&mut tx, team.id, Some(user.id)).await?;
        team.captain_id = Some(user.id);
    }
    tx.commit().await?;
    tracing::info!(user = %user.username, team = %team.name, "joined a team");
    Ok(team)
}

/// Takes `user_id` out of `team` inside `tx`; a leaving captain's role passes to the earliest
/// remaining member (none left: no captain).
///
/// # Errors
/// Database errors.
pub async fn leave_in(tx: &mut Tx, team: &TeamRow, user_id: i64) -> ApiResult<()> {
    teams::remove_member(&mut *tx, team.id, user_id).await?;
    if team.captain_id == Some(user_id) {
        let next = teams::members(&mut *tx, team.id)
            .await?
            .first()
            .map(|m| m.user_id);
        teams::set_captain(&mut *tx, team.id, next).await?;
    }
    Ok(())
}

/// The caller leaves their team.
///
/// # Errors
/// Database errors.
pub async fn leave(state: &AppState, who: &TeamMember) -> ApiResult<()> {
    crate::error::retry_contention(move || leave_once(state, who)).await
}

/// One try of [`leave`] (one transaction).
async fn leave_once(state: &AppState, who: &TeamMember) -> ApiResult<()> {
    let mut tx = state.db.begin_write().await?;
    // Read again inside the transaction: the captain may have changed since the request began.
    let team = teams::by_id(&mut tx, who.team.id)
        .await?
        .ok_or_else(|| ApiError::not_found("team"))?;
    leave_in(&mut tx, &team, who.user.id).await?;
    tx.commit().await?;
    Ok(())
}

/// The caller's team, read inside `tx`, if the caller is its captain.
async fn captains_team(tx: &mut Tx, who: &TeamMember, doing: &str) -> ApiResult<TeamRow> {
    let team = teams::by_id(&mut *tx, who.team.id)
        .await?
        .ok_or_else(|| ApiError::not_found("team"))?;
    if team.captain_id != Some(who.user.id) {
        return Err(ApiError::Forbidden(format!(
            "only the team's captain can {doing}"
        )));
    }
    Ok(team)
}

/// The member of `team` called `username`.
async fn member(tx: &mut Tx, team: &TeamRow, username: &str) -> ApiResult<Member> {
    teams::members(&mut *tx, team.id)
        .await?
        .into_iter()
        .find(|m| m.username == username)
        .ok_or_else(|| ApiError::NotFound(format!("'{username}' is not in team '{}'", team.name)))
}

/// `POST /api/v1/team/captain` body.
#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CaptainChange {
    pub username: String,
}

/// The captain hands the role to another member.
///
/// # Errors
/// 403 for a non-captain, 404 for someone outside the team.
pub async fn transfer_captain(state: &AppState, who: &TeamMember, username: &str) -> ApiResult<()> {
    crate::error::retry_contention(move || transfer_captain_once(state, who, username)).await
}

/// One try of [`transfer_captain`] (one transaction).
async fn transfer_captain_once(
    state: &AppState,
    who: &TeamMember,
    username: &str,
) -> ApiResult<()> {
    let mut tx = state.db.begin_write().await?;
    let team = captains_team(&mut tx, who, "name another captain").await?;
    let m = member(&mut tx, &team, username).await?;
    teams::set_captain(&mut tx, team.id, Some(m.user_id)).await?;
    tx.commit().await?;
    Ok(())
}

/// The captain removes a member: the member's sessions and tokens lose the team at once.
///
/// # Errors
/// 403 for a non-captain, 404 for someone outside the team, 422 for the captain themselves.
pub async fn remove_member(state: &AppState, who: &TeamMember, username: &str) -> ApiResult<()> {
    crate::error::retry_contention(move || remove_member_once(state, who, username)).await
}

/// One try of [`remove_member`] (one transaction).
async fn remove_member_once(state: &AppState, who: &TeamMember, username: &str) -> ApiResult<()> {
    let mut tx = state.db.begin_write().await?;
    let team = captains_team(&mut tx, who, "remove members").await?;
    let m = member(&mut tx, &team, username).await?;
    if m.user_id == who.user.id {
        return Err(ApiError::Unprocessable(
            "the captain leaves the team rather than removing themselves".into(),
        ));
    }
    teams::remove_member(&mut tx, team.id, m.user_id).await?;
    // The removed member knew the invitation code: a new one, so that removal ends the way
    // back in (the captain's team page shows the new code to hand to the others).
    teams::set_invite(&mut tx, team.id, &auth::random_secret("inv_")).await?;
    tx.commit().await?;
    tracing::info!(team = %team.name, member = %username, "member removed by the captain; invitation code replaced");
    Ok(())
}

/// `PATCH /api/v1/team` body.
#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TeamRename {
    pub name: String,
}

/// The new name, checked like a registration's: allowed characters, not another team's
/// name or a look-alike of one.
async fn checked_name(tx: &mut Tx, team: &TeamRow, asked: &str) -> ApiResult<String> {
    let name = names::team_name(asked.trim())?;
    let others: Vec<String> = teams::names(&mut *tx)
        .await?
        .into_iter()
        .filter(|n| n != &team.name)
        .collect();
    let same = others
        .iter()
        .find(|o| o.to_lowercase() == name.to_lowercase());
    if let Some(other) = same
        .map(String::as_str)
        .or_else(|| names::confusable_with(&name, others.iter().map(String::as_str)))
    {
        return Err(ApiError::Conflict(format!(
            "'{name}' is, or looks too much like, the existing team '{other}'; choose another name"
        )));
    }
    Ok(name)
}

/// The captain renames the team; where the challenge asks for approval the name waits for
/// an organiser. Returns whether it waits.
///
/// # Errors
/// 403 for a non-captain; 422 / 409 for a name refused as at registration.
pub async fn rename(state: &AppState, who: &TeamMember, asked: &str) -> ApiResult<bool> {
    crate::error::retry_contention(move || rename_once(state, who, asked)).await
}

/// One try of [`rename`] (one transaction).
async fn rename_once(state: &AppState, who: &TeamMember, asked: &str) -> ApiResult<bool> {
    let approve = crate::challenge::account_rules(&state.db)
        .await?
        .approve_team_names;
    let mut tx = state.db.begin_write().await?;
    let team = captains_team(&mut tx, who, "rename the team").await?;
    let name = checked_name(&mut tx, &team, asked).await?;
    if approve {
        teams::set_pending_name(&mut tx, team.id, Some(&name)).await?;
    } else {
        teams::rename(&mut tx, team.id, &name).await?;
    }
    tx.commit().await?;
    if !approve {
        state.boards.bump();
    }
    Ok(approve)
}

/// `POST /api/v1/teams/{id}/name` body.
#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct RenameReview {
    /// True applies the waiting name; false drops it.
    pub approve: bool,
}

/// An organiser applies or drops a team's waiting name (audited).
///
/// # Errors
/// 404 for an unknown team or one with no waiting name; 409 when the name was taken since.
pub async fn review_rename(
    state: &AppState,
    actor: &Actor,
    team_id: i64,
    approve: bool,
) -> ApiResult<String> {
    let mut tx = state.db.begin_write().await?;
    let team = teams::by_id(&mut tx, team_id)
        .await?
        .ok_or_else(|| ApiError::not_found("team"))?;
    let pending = team
        .pending_name
        .clone()
        .ok_or_else(|| ApiError::NotFound(format!("team '{}' has no name waiting", team.name)))?;
    let name = if approve {
        let name = checked_name(&mut tx, &team, &pending).await?;
        teams::rename(&mut tx, team.id, &name).await?;
        name
    } else {
        teams::set_pending_name(&mut tx, team.id, None).await?;
        team.name.clone()
    };
    let verb = if approve {
        "team.rename"
    } else {
        "team.rename_refused"
    };
    let action = Action::new(verb, None, team.name.clone()).change(
        serde_json::json!({"name": team.name}),
        serde_json::json!({"name": name, "asked": pending}),
    );
    audit::record(&mut tx, actor, state.now(), action).await?;
    tx.commit().await?;
    state.boards.bump();
    Ok(name)
}

/// An organiser renames a team (audited), checked like a captain's rename; a name waiting for
/// approval is dropped. Returns the new name.
///
/// # Errors
/// 404 for an unknown team; 422 / 409 for a name refused as at registration.
pub async fn organiser_rename(
    state: &AppState,
    actor: &Actor,
    team_id: i64,
    asked: &str,
) -> ApiResult<String> {
    crate::error::retry_contention(move || organiser_rename_once(state, actor, team_id, asked))
        .await
}

/// One try of [`organiser_rename`] (one transaction).
async fn organiser_rename_once(
    state: &AppState,
    actor: &Actor,
    team_id: i64,
    asked: &str,
) -> ApiResult<String> {
    let mut tx = state.db.begin_write().await?;
    let team = teams::by_id(&mut tx, team_id)
        .await?
        .ok_or_else(|| ApiError::not_found("team"))?;
    let name = checked_name(&mut tx, &team, asked).await?;
    teams::rename(&mut tx, team.id, &name).await?;
    teams::set_pending_name(&mut tx, team.id, None).await?;
    let action = Action::new("team.rename", None, team.name.clone()).change(
        serde_json::json!({"name": team.name}),
        serde_json::json!({"name": name}),
    );
    audit::record(&mut tx, actor, state.now(), action).await?;
    tx.commit().await?;
    state.boards.bump();
    Ok(name)
}

/// An organiser takes `username` out of a team (audited): as a captain's removal, the
/// invitation code is replaced; a removed captain's role passes to the earliest member left.
///
/// # Errors
/// 404 for an unknown team or someone outside it.
pub async fn organiser_remove_member(
    state: &AppState,
    actor: &Actor,
    team_id: i64,
    username: &str,
) -> ApiResult<()> {
    crate::error::retry_contention(move || {
        organiser_remove_member_once(state, actor, team_id, username)
    })
    .await
}

/// One try of [`organiser_remove_member`] (one transaction).
async fn organiser_remove_member_once(
    state: &AppState,
    actor: &Actor,
    team_id: i64,
    username: &str,
) -> ApiResult<()> {
    let mut tx = state.db.begin_write().await?;
    let team = teams::by_id(&mut tx, team_id)
        .await?
        .ok_or_else(|| ApiError::not_found("team"))?;
    let m = member(&mut tx, &team, username).await?;
    leave_in(&mut tx, &team, m.user_id).await?;
    teams::set_invite(&mut tx, team.id, &auth::random_secret("inv_")).await?;
    let action = Action::new("team.remove_member", None, team.name.clone()).change(
        serde_json::json!({"member": username}),
        serde_json::Value::Null,
    );
    audit::record(&mut tx, actor, state.now(), action).await?;
    tx.commit().await?;
    Ok(())
}

/// The captain replaces the invitation code: the old one is refused at once.
///
/// # Errors
/// 403 for a non-captain.
pub async fn rotate_invite(state: &AppState, who: &TeamMember) -> ApiResult<String> {
    crate::error::retry_contention(move || rotate_invite_once(state, who)).await
}

/// One try of [`rotate_invite`] (one transaction).
async fn rotate_invite_once(state: &AppState, who: &TeamMember) -> ApiResult<String> {
    let mut tx = state.db.begin_write().await?;
    let team = captains_team(&mut tx, who, "replace the invitation code").await?;
    let code = auth::random_secret("inv_");
    teams::set_invite(&mut tx, team.id, &code).await?;
    tx.commit().await?;
    Ok(code)
}
