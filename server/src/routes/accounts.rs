//! Registration, API tokens and the caller's team (the rules are in `auth::accounts`).

use axum::Json;
use axum::extract::State;
use axum::http::StatusCode;
use serde::Serialize;

use crate::auth::ClientAddr;
use crate::auth::CurrentUser;
use crate::auth::TeamMember;
use crate::auth::accounts::{
    RegisterRequest, TokenRequest, authenticate, issue_token, register_user,
};
use crate::auth::email::{self, Account, AccountDeletion, AccountPatch, IssuedLink};
use crate::db::{teams, tokens};
use crate::error::{ApiError, ApiResult};
use crate::routes::JsonBody;
use crate::state::AppState;
use crate::teamwork::{self, TeamView};

/// A new account: its user, its team and the team's invitation code (both `null` for an
/// account registered without a team).
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct Registered {
    pub username: String,
    pub team: Option<String>,
    /// Give it to teammates: joining the team needs it.
    pub invite: Option<String>,
}

/// Registers a user and creates or joins a team (joining needs the team's invitation code).
pub async fn register(
    State(state): State<AppState>,
    ClientAddr(client): ClientAddr,
    JsonBody(req): JsonBody<RegisterRequest>,
) -> ApiResult<(StatusCode, Json<Registered>)> {
    let (team, invite) = register_user(&state, &req, &client).await?.unzip();
    let username = req.username;
    let body = Registered {
        username,
        team,
        invite,
    };
    Ok((StatusCode::CREATED, Json(body)))
}

/// A new API token, shown this once.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct NewToken {
    /// Send it as `Authorization: Bearer <token>`.
    pub token: String,
}

/// Issues an API token (shown once).
pub async fn create_token(
    State(state): State<AppState>,
    ClientAddr(client): ClientAddr,
    JsonBody(req): JsonBody<TokenRequest>,
) -> ApiResult<(StatusCode, Json<NewToken>)> {
    let user = authenticate(&state, &req.username, &req.password, &client).await?;
    let token = issue_token(&state, user.id).await?;
    Ok((StatusCode::CREATED, Json(NewToken { token })))
}

/// The caller's team: name, members, captain, invitation code, the size limit.
pub async fn team(State(state): State<AppState>, who: TeamMember) -> ApiResult<Json<TeamView>> {
    Ok(Json(teamwork::view(&state, &who.team).await?))
}

/// A revoked token.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct Revoked {
    pub id: i64,
    pub revoked: bool,
}

/// `GET /api/v1/tokens`: the caller's tokens.
pub async fn list_tokens(
    State(state): State<AppState>,
    who: crate::auth::CurrentUser,
) -> ApiResult<Json<Vec<tokens::TokenRow>>> {
    Ok(Json(tokens::of_user(&state.db, who.user.id).await?))
}

/// `DELETE /api/v1/tokens/{id}`: revokes one of the caller's tokens (another user's is 404).
pub async fn revoke_token(
    State(state): State<AppState>,
    who: crate::auth::CurrentUser,
    crate::routes::PathParams(id): crate::routes::PathParams<i64>,
) -> ApiResult<Json<Revoked>> {
    if !tokens::revoke(&state.db, who.user.id, id, state.now()).await? {
        return Err(ApiError::not_found("token"));
    }
    Ok(Json(Revoked { id, revoked: true }))
}

/// `POST /api/v1/account/password`: `{"current_password", "new_password"}`; every other
/// session and token of the caller ends, the token of this request stays.
pub async fn change_password(
    State(state): State<AppState>,
    who: crate::auth::CurrentUser,
    ClientAddr(client): ClientAddr,
    JsonBody(change): JsonBody<crate::auth::accounts::PasswordChange>,
) -> ApiResult<Json<crate::auth::accounts::Ended>> {
    let keep = crate::auth::accounts::Keep::Token(&who.token_hash);
    Ok(Json(
        crate::auth::accounts::change_password(&state, &who.user, change, keep, &client).await?,
    ))
}

/// `POST /api/v1/account/logout-everywhere`: every session and token of the caller ends,
/// this request's token too.
pub async fn log_out_everywhere(
    State(state): State<AppState>,
    who: crate::auth::CurrentUser,
) -> ApiResult<Json<crate::auth::accounts::Ended>> {
    Ok(Json(
        crate::auth::accounts::log_out_everywhere(&state, &who.user).await?,
    ))
}

/// `GET /api/v1/account`: the caller's account (address, notifications, team).
pub async fn account(State(state): State<AppState>, who: CurrentUser) -> ApiResult<Json<Account>> {
    Ok(Json(email::account(&state, &who.user).await?))
}

/// `PATCH /api/v1/account`: a new address (with `current_password`; it takes effect once
/// confirmed by mail) or notification choices.
pub async fn update_account(
    State(state): State<AppState>,
    who: CurrentUser,
    ClientAddr(client): ClientAddr,
    JsonBody(patch): JsonBody<AccountPatch>,
) -> ApiResult<Json<Account>> {
    let keep = crate::auth::accounts::Keep::Token(&who.token_hash);
    Ok(Json(
        email::update_account(&state, &who.user, patch, keep, &client).await?,
    ))
}

/// What an account deletion did.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct AccountDeleted {
    /// The name the account's row keeps (`deleted-<id>`).
    pub username: String,
}

/// `POST /api/v1/account/delete` `{"password"}`: deletes (anonymises) the caller's account.
pub async fn delete_account(
    State(state): State<AppState>,
    who: CurrentUser,
    ClientAddr(client): ClientAddr,
    JsonBody(d): JsonBody<AccountDeletion>,
) -> ApiResult<Json<AccountDeleted>> {
    email::delete_account(&state, &who.user, d.password, &client).await?;
    Ok(Json(AccountDeleted {
        username: format!("deleted-{}", who.user.id),
    }))
}

/// `POST /api/v1/account/verify` body.
#[derive(Debug, serde::Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct VerifyRequest {
    /// The secret of the link (the last part of `/verify/{token}`).
    pub token: String,
}

/// A verified address.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct Verified {
    pub email: String,
}

/// `POST /api/v1/account/verify`: confirms an address with the secret of its link.
pub async fn verify(
    State(state): State<AppState>,
    JsonBody(req): JsonBody<VerifyRequest>,
) -> ApiResult<Json<Verified>> {
    Ok(Json(Verified {
        email: email::verify(&state, &req.token).await?,
    }))
}

/// The answer to a reset request, the same whether or not the account exists.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct ResetRequested {
    pub status: String,
}

/// The one answer of a reset request.
pub const RESET_ANSWER: &str = "if an account with a verified address matches, a reset link is on its way; it works once, for one hour";

/// `POST /api/v1/account/password-reset` `{"login"}` (a username or an address): mails a
/// reset link to the account's verified address; 202 whatever the login.
pub async fn request_reset(
    State(state): State<AppState>,
    ClientAddr(client): ClientAddr,
    JsonBody(req): JsonBody<email::ResetRequest>,
) -> ApiResult<(StatusCode, Json<ResetRequested>)> {
    email::request_reset(&state, &req.login, &client).await?;
    Ok((
        StatusCode::ACCEPTED,
        Json(ResetRequested {
            status: RESET_ANSWER.into(),
        }),
    ))
}

/// `POST /api/v1/account/password-reset/confirm` `{"token", "new_password"}`.
pub async fn confirm_reset(
    State(state): State<AppState>,
    JsonBody(req): JsonBody<email::ResetConfirm>,
) -> ApiResult<Json<crate::auth::accounts::Ended>> {
    Ok(Json(email::reset_password(&state, req).await?))
}

/// `POST /api/v1/team/join` `{"invite"}`: a user without a team joins one.
pub async fn join(
    State(state): State<AppState>,
    who: CurrentUser,
    JsonBody(req): JsonBody<teamwork::JoinRequest>,
) -> ApiResult<Json<TeamView>> {
    let team = teamwork::join(&state, &who.user, &req.invite).await?;
    Ok(Json(teamwork::view(&state, &team).await?))
}

/// A team left.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct Left {
    pub team: String,
}

/// `POST /api/v1/team/leave`.
pub async fn leave(State(state): State<AppState>, who: TeamMember) -> ApiResult<Json<Left>> {
    teamwork::leave(&state, &who).await?;
    Ok(Json(Left {
        team: who.team.name,
    }))
}

/// The caller's team read again, after a change.
async fn fresh_view(state: &AppState, who: &TeamMember) -> ApiResult<Json<TeamView>> {
    let team = teams::by_id(&state.db, who.team.id)
        .await?
        .ok_or_else(|| ApiError::not_found("team"))?;
    Ok(Json(teamwork::view(state, &team).await?))
}

/// `POST /api/v1/team/captain` `{"username"}`: the captain hands the role on.
pub async fn transfer_captain(
    State(state): State<AppState>,
    who: TeamMember,
    JsonBody(req): JsonBody<teamwork::CaptainChange>,
) -> ApiResult<Json<TeamView>> {
    teamwork::transfer_captain(&state, &who, &req.username).await?;
    fresh_view(&state, &who).await
}

/// `DELETE /api/v1/team/members/{username}`: the captain removes a member.
pub async fn remove_member(
    State(state): State<AppState>,
    who: TeamMember,
    axum::extract::Path(username): axum::extract::Path<String>,
) -> ApiResult<Json<TeamView>> {
    teamwork::remove_member(&state, &who, &username).await?;
    fresh_view(&state, &who).await
}

/// `PATCH /api/v1/team` `{"name"}`: the captain renames the team (it may wait for approval:
/// then `pending_name` shows it).
pub async fn rename(
    State(state): State<AppState>,
    who: TeamMember,
    JsonBody(req): JsonBody<teamwork::TeamRename>,
) -> ApiResult<Json<TeamView>> {
    teamwork::rename(&state, &who, &req.name).await?;
    fresh_view(&state, &who).await
}

/// `POST /api/v1/team/invite`: the captain replaces the invitation code.
pub async fn rotate_invite(
    State(state): State<AppState>,
    who: TeamMember,
) -> ApiResult<Json<TeamView>> {
    teamwork::rotate_invite(&state, &who).await?;
    fresh_view(&state, &who).await
}

/// `POST /api/v1/users/{id}/links` `{"purpose": "verify"|"reset"}`: an organiser makes a
/// link to hand out (shown once).
pub async fn make_link(
    State(state): State<AppState>,
    org: crate::auth::Organiser,
    crate::routes::PathParams(id): crate::routes::PathParams<i64>,
    JsonBody(req): JsonBody<email::LinkRequest>,
) -> ApiResult<(StatusCode, Json<IssuedLink>)> {
    let link = email::organiser_link(&state, &org.actor(), id, &req.purpose).await?;
    Ok((StatusCode::CREATED, Json(link)))
}

/// A team's name after a review.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct TeamName {
    pub name: String,
}

/// `POST /api/v1/teams/{id}/name` `{"approve"}`: an organiser applies or drops a waiting name.
pub async fn review_rename(
    State(state): State<AppState>,
    org: crate::auth::Organiser,
    crate::routes::PathParams(id): crate::routes::PathParams<i64>,
    JsonBody(req): JsonBody<teamwork::RenameReview>,
) -> ApiResult<Json<TeamName>> {
    let name = teamwork::review_rename(&state, &org.actor(), id, req.approve).await?;
    Ok(Json(TeamName { name }))
}
