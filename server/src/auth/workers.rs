//! Worker tokens: the credential of an evaluator worker that reaches the server over HTTP
//! (`slamboard worker --server URL`). A worker token opens the worker API and nothing else; an
//! API token (a person's) never opens the worker API.

use axum::extract::FromRequestParts;
use axum::http::header;
use axum::http::request::Parts;

use crate::audit::{self, Action, Actor};
use crate::db::{tokens, worker_tokens};
use crate::error::ApiError;
use crate::state::AppState;

/// Prefix of every worker token (API tokens start `slb_`).
pub const WORKER_TOKEN_PREFIX: &str = "slbw_";

/// Longest worker name.
const MAX_NAME: usize = 64;

/// A new worker token for `name`: its id and its secret (shown once; only its hash is kept).
///
/// # Errors
/// 422 for an empty or overlong name, database errors.
pub async fn create(
    state: &AppState,
    actor: &Actor,
    name: &str,
) -> Result<(i64, String), ApiError> {
    let name = name.trim();
    if name.is_empty() || name.chars().count() > MAX_NAME || name.chars().any(char::is_control) {
        return Err(ApiError::Unprocessable(format!(
            "a worker token needs a name of 1 to {MAX_NAME} printable characters (where the worker runs, say)"
        )));
    }
    let secret = super::random_secret(WORKER_TOKEN_PREFIX);
    let prefix: String = secret.chars().take(WORKER_TOKEN_PREFIX.len() + 8).collect();
    let mut tx = state.db.begin_write().await?;
    let id = worker_tokens::insert(
        &mut tx,
        name,
        &super::hash_secret(&secret),
        &prefix,
        actor.id,
        state.now(),
    )
    .await?;
    let action = Action::new("worker_token.create", None, id.to_string()).change(
        serde_json::Value::Null,
        serde_json::json!({"name": name, "prefix": prefix}),
    );
    audit::record(&mut tx, actor, state.now(), action).await?;
    tx.commit().await?;
    tracing::info!(worker_token.id = id, worker_token.name = %name, "worker token created");
    Ok((id, secret))
}

/// Revokes a worker token at once (recorded in the audit log); false when there is no such
/// live token.
///
/// # Errors
/// Database errors.
pub async fn revoke(state: &AppState, actor: &Actor, id: i64) -> Result<bool, ApiError> {
    let mut tx = state.db.begin_write().await?;
    if !worker_tokens::revoke(&mut tx, id, state.now()).await? {
        return Ok(false);
    }
    let action = Action::new("worker_token.revoke", None, id.to_string());
    audit::record(&mut tx, actor, state.now(), action).await?;
    tx.commit().await?;
    tracing::info!(worker_token.id = id, "worker token revoked");
    Ok(true)
}

/// The caller of a worker route: a live worker token.
#[derive(Debug, Clone)]
pub struct WorkerCaller {
    pub token_id: i64,
    pub name: String,
}

impl FromRequestParts<AppState> for WorkerCaller {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, ApiError> {
        let token = parts
            .headers
            .get(header::AUTHORIZATION)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.strip_prefix("Bearer "))
            .map(str::trim)
            .ok_or_else(|| {
                ApiError::Unauthorized(
                    "send 'Authorization: Bearer <worker token>' (organisers create them: POST /api/v1/worker-tokens)".into(),
                )
            })?;
        let hash = super::hash_secret(token);
        if let Some((token_id, name)) =
            worker_tokens::use_token(&state.db, &hash, state.now()).await?
        {
            return Ok(Self { token_id, name });
        }
        // A person's API token is known but not a worker's: forbidden rather than unknown.
        if tokens::is_live(&state.db, &hash).await? {
            return Err(ApiError::Forbidden(
                "the worker API needs a worker token, not an API token".into(),
            ));
        }
        Err(ApiError::Unauthorized(
            "the worker token is unknown or revoked".into(),
        ))
    }
}
