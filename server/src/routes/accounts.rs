//! Registration, API tokens and the caller's team (the rules are in `auth::accounts`).

use axum::Json;
use axum::extract::State;
use axum::http::StatusCode;

use crate::auth::TeamMember;
use crate::auth::accounts::{
    RegisterRequest, TokenRequest, authenticate, issue_token, register_user,
};
use crate::db::{teams, tokens};
use crate::error::{ApiError, ApiResult};
use crate::ratelimit::ClientAddr;
use crate::routes::JsonBody;
use crate::state::AppState;

/// Registers a user and creates or joins a team (joining needs the team's invitation code).
pub async fn register(
    State(state): State<AppState>,
    ClientAddr(client): ClientAddr,
    JsonBody(req): JsonBody<RegisterRequest>,
) -> ApiResult<(StatusCode, Json<serde_json::Value>)> {
    let (team_name, invite) = register_user(&state, &req, &client).await?;
    Ok((
        StatusCode::CREATED,
        Json(serde_json::json!({"username": req.username, "team": team_name, "invite": invite})),
    ))
}

/// Issues an API token (shown once).
pub async fn create_token(
    State(state): State<AppState>,
    ClientAddr(client): ClientAddr,
    JsonBody(req): JsonBody<TokenRequest>,
) -> ApiResult<(StatusCode, Json<serde_json::Value>)> {
    let user = authenticate(&state, &req.username, &req.password, &client).await?;
    let token = issue_token(&state, user.id).await?;
    Ok((
        StatusCode::CREATED,
        Json(serde_json::json!({"token": token})),
    ))
}

/// The caller's team: name, members, invitation code.
pub async fn team(
    State(state): State<AppState>,
    who: TeamMember,
) -> ApiResult<Json<serde_json::Value>> {
    let members = teams::member_names(state.db.pool(), who.team.id).await?;
    Ok(Json(
        serde_json::json!({"name": who.team.name, "members": members, "invite": who.team.invite_code}),
    ))
}

/// `GET /api/v1/tokens`: the caller's tokens.
pub async fn list_tokens(
    State(state): State<AppState>,
    who: crate::auth::CurrentUser,
) -> ApiResult<Json<Vec<tokens::TokenRow>>> {
    Ok(Json(tokens::of_user(state.db.pool(), who.user.id).await?))
}

/// `DELETE /api/v1/tokens/{id}`: revokes one of the caller's tokens (another user's is 404).
pub async fn revoke_token(
    State(state): State<AppState>,
    who: crate::auth::CurrentUser,
    axum::extract::Path(id): axum::extract::Path<i64>,
) -> ApiResult<Json<serde_json::Value>> {
    if !tokens::revoke(state.db.pool(), who.user.id, id, state.now()).await? {
        return Err(ApiError::not_found("token"));
    }
    Ok(Json(serde_json::json!({"id": id, "revoked": true})))
}
