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
    tracks: &[String],
) -> Result<(i64, String), ApiError> {
    let name = name.trim();
    if name.is_empty() || name.chars().count() > MAX_NAME || name.chars().any(char::is_control) {
        return Err(ApiError::Unprocessable(format!(
            "a worker token needs a name of 1 to {MAX_NAME} printable characters (where the worker runs, say)"
        )));
    }
    let tracks = known_tracks(state, tracks).await?;
    let secret = super::random_secret(WORKER_TOKEN_PREFIX);
    let prefix: String = secret.chars().take(WORKER_TOKEN_PREFIX.len() + 8).collect();
    let mut tx = state.db.begin_write().await?;
    let id = worker_tokens::insert(
        &mut tx,
        name,
        &tracks.join(","),
        &super::hash_secret(&secret),
        &prefix,
        actor.id,
        state.now(),
    )
    .await?;
    let action = Action::new("worker_token.create", None, id.to_string()).change(
        serde_json::Value::Null,
        serde_json::json!({"name": name, "prefix": prefix, "tracks": tracks.join(",")}),
    );
    audit::record(&mut tx, actor, state.now(), action).await?;
    tx.commit().await?;
    tracing::info!(worker_token.id = id, worker_token.name = %name, "worker token created");
    Ok((id, secret))
}

/// `tracks` (slugs, trimmed; empty ones dropped), each an existing track's, in their order
/// and without repeats: what a worker or a worker token may be limited to.
///
/// # Errors
/// 422 naming an unknown track; database errors.
pub async fn known_tracks(state: &AppState, tracks: &[String]) -> Result<Vec<String>, ApiError> {
    let mut out: Vec<String> = Vec::new();
    for t in tracks.iter().map(|t| t.trim()).filter(|t| !t.is_empty()) {
        if crate::db::tracks::by_slug(&state.db, t).await?.is_none() {
            return Err(ApiError::Unprocessable(format!(
                "tracks: there is no track '{t}'"
            )));
        }
        if !out.iter().any(|o| o == t) {
            out.push(t.to_owned());
        }
    }
    Ok(out)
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

/// The caller of a worker route: a live worker token, and what the worker says of itself in
/// the headers `X-Slamboard-Worker` (its `--worker-name`), `X-Slamboard-Worker-Started` (its
/// start, milliseconds since the epoch) and `X-Slamboard-Worker-Version`.
#[derive(Debug, Clone)]
pub struct WorkerCaller {
    pub token_id: i64,
    /// The token's name.
    pub name: String,
    /// The tracks the token is limited to (every track when empty).
    pub tracks: Vec<String>,
    /// The worker's own name: its header, or `remote:<token name>` without one.
    pub worker_name: String,
    pub started_at: Option<i64>,
    pub version: String,
}

/// Longest worker name.
pub const MAX_WORKER_NAME: usize = 64;

/// Whether `name` may name a worker: 1 to [`MAX_WORKER_NAME`] of `A-Z a-z 0-9 . _ : -`.
pub fn valid_worker_name(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= MAX_WORKER_NAME
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"._:-".contains(&b))
}

/// The tracks of a token's `tracks` column (`a,b`; empty for every track).
pub fn tracks_of(column: &str) -> Vec<String> {
    column
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(str::to_owned)
        .collect()
}

impl WorkerCaller {
    /// The caller taking jobs of the tracks it asked for (`a,b`; every track of its token
    /// when empty) within its token's; forbidden when none of them is the token's.
    ///
    /// # Errors
    /// [`ApiError::Forbidden`] when the token takes none of the asked tracks.
    pub fn narrowed(mut self, asked: &str) -> Result<Self, ApiError> {
        let asked = tracks_of(asked);
        if asked.is_empty() {
            return Ok(self);
        }
        let allowed: Vec<String> = if self.tracks.is_empty() {
            asked
        } else {
            asked
                .into_iter()
                .filter(|t| self.tracks.contains(t))
                .collect()
        };
        if allowed.is_empty() {
            return Err(ApiError::Forbidden(format!(
                "this worker token takes jobs of the tracks {} only",
                self.tracks.join(", ")
            )));
        }
        self.tracks = allowed;
        Ok(self)
    }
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
        if let Some((token_id, name, tracks)) =
            worker_tokens::use_token(&state.db, &hash, state.now()).await?
        {
            let said = |h: &str| {
                parts
                    .headers
                    .get(h)
                    .and_then(|v| v.to_str().ok())
                    .map(str::trim)
            };
            let worker_name = match said("x-slamboard-worker") {
                Some(n) if valid_worker_name(n) => n.to_owned(),
                Some(_) => {
                    return Err(ApiError::Unprocessable(format!(
                        "X-Slamboard-Worker must be 1 to {MAX_WORKER_NAME} of A-Z a-z 0-9 . _ : -"
                    )));
                }
                None => format!("remote:{name}"),
            };
            let started_at = said("x-slamboard-worker-started")
                .and_then(|v| v.parse::<i64>().ok())
                .filter(|&t| t > 0 && t <= state.now() + 60_000);
            let version: String = said("x-slamboard-worker-version")
                .unwrap_or("unknown")
                .chars()
                .filter(|c| c.is_ascii_graphic())
                .take(32)
                .collect();
            return Ok(Self {
                token_id,
                name,
                tracks: tracks_of(&tracks),
                worker_name,
                started_at,
                version,
            });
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
