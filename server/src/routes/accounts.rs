//! Registration, API tokens and the caller's team (the rules are in `auth::accounts`).

use axum::Json;
use axum::extract::State;
use axum::http::StatusCode;
use serde::Serialize;

use crate::auth::ClientAddr;
use crate::auth::TeamMember;
use crate::auth::accounts::{
    RegisterRequest, TokenRequest, authenticate, issue_token, register_user,
};
use crate::db::{teams, tokens};
use crate::error::{ApiError, ApiResult};
use crate::routes::JsonBody;
use crate::state::AppState;

/// A new account: its user, its team and the team's invitation code.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct Registered {
    pub username: String,
    pub team: String,
    /// Give it to teammates: joining the team needs it.
    pub invite: String,
}

/// Registers a user and creates or joins a team (joining needs the team's invitation code).
pub async fn register(
    State(state): State<AppState>,
    ClientAddr(client): ClientAddr,
    JsonBody(req): JsonBody<RegisterRequest>,
) -> ApiResult<(StatusCode, Json<Registered>)> {
    let (team, invite) = register_user(&state, &req, &client).await?;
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

/// The caller's team.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct TeamResponse {
    pub name: String,
    /// Usernames of the members.
    pub members: Vec<String>,
    /// The invitation code that lets others join.
    pub invite: String,
}

/// The caller's team: name, members, invitation code.
pub async fn team(State(state): State<AppState>, who: TeamMember) -> ApiResult<Json<TeamResponse>> {
    let members = teams::member_names(&state.db, who.team.id).await?;
    Ok(Json(TeamResponse {
        name: who.team.name,
        members,
        invite: who.team.invite_code,
    }))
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
    axum::extract::Path(id): axum::extract::Path<i64>,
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
