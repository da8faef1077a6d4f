//! Authentication and roles: passwords (argon2id, hashed off the async executor), API tokens
//! (random, prefixed, stored as SHA-256), and the extractors that decide who the caller is.
//! Roles are checked here and only here: handlers take [`CurrentUser`], [`TeamMember`] or
//! [`Organiser`] and never look at headers themselves.

pub mod accounts;
pub mod email;
pub mod passwords;
pub mod workers;

pub use passwords::{Hashing, hash_password, verify_password};

use axum::extract::FromRequestParts;
use axum::http::header;
use axum::http::request::Parts;
use rand::Rng;
use sha2::{Digest, Sha256};

use crate::db::teams::TeamRow;
use crate::db::users::UserRow;
use crate::db::{teams, tokens, users};
use crate::error::ApiError;
use crate::state::AppState;

/// Prefix of every API token, so that leaked tokens are recognisable.
pub const TOKEN_PREFIX: &str = "slb_";

/// A new random secret with `prefix`: 32 random bytes, hex.
pub fn random_secret(prefix: &str) -> String {
    let mut bytes = [0u8; 32];
    rand::rng().fill_bytes(&mut bytes);
    format!("{prefix}{}", hex::encode(bytes))
}

/// A new random identifier (submission ids): 12 random bytes, hex.
pub fn random_id() -> String {
    let mut bytes = [0u8; 12];
    rand::rng().fill_bytes(&mut bytes);
    hex::encode(bytes)
}

/// SHA-256 of a secret, hex: what the database stores for tokens and sessions.
pub fn hash_secret(secret: &str) -> String {
    hex::encode(Sha256::digest(secret.as_bytes()))
}

/// Checks a username: 3 to 32 of `A-Z a-z 0-9 _ . -`.
///
/// # Errors
/// A message saying what is allowed.
pub fn check_username(name: &str) -> Result<(), ApiError> {
    let ok = (3..=32).contains(&name.len())
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"_.-".contains(&b));
    if ok {
        Ok(())
    } else {
        Err(ApiError::Unprocessable(
            "username must be 3 to 32 characters of A-Z, a-z, 0-9, '_', '.', '-'".into(),
        ))
    }
}

/// Checks a password: 10 to 128 characters, and not guessable: zxcvbn's strength estimate
/// (which knows common passwords, keyboard walks, dates and the user's own names, given in
/// `context`) must be at least 3 of 4.
///
/// # Errors
/// A message saying what is required, with zxcvbn's advice when it has some.
pub fn check_password(password: &str, context: &[&str]) -> Result<(), ApiError> {
    let n = password.chars().count();
    if !(10..=128).contains(&n) {
        return Err(ApiError::Unprocessable(
            "password must be 10 to 128 characters".into(),
        ));
    }
    let estimate = zxcvbn::zxcvbn(password, context);
    if estimate.score() >= zxcvbn::Score::Three {
        return Ok(());
    }
    let advice = estimate
        .feedback()
        .map(|f| {
            // zxcvbn's warnings end with a full stop or not; one is added where missing.
            let warning = f
                .warning()
                .map(|w| format!(" {}.", w.to_string().trim_end_matches('.')))
                .unwrap_or_default();
            let tips: Vec<String> = f.suggestions().iter().map(ToString::to_string).collect();
            format!("{warning} {}", tips.join(" "))
        })
        .unwrap_or_default();
    Err(ApiError::Unprocessable(format!(
        "this password is too easy to guess.{}",
        advice.trim_end()
    )))
}

/// The authenticated caller (API token in `Authorization: Bearer`).
#[derive(Debug, Clone)]
pub struct CurrentUser {
    pub user: UserRow,
    /// The SHA-256 of the token the request came with.
    pub token_hash: String,
}

impl FromRequestParts<AppState> for CurrentUser {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, ApiError> {
        let Some(value) = parts.headers.get(header::AUTHORIZATION) else {
            return Err(ApiError::Unauthorized(
                "sign in: send 'Authorization: Bearer <token>' (POST /api/v1/tokens)".into(),
            ));
        };
        let token = value
            .to_str()
            .ok()
            .and_then(|v| v.strip_prefix("Bearer "))
            .map(str::trim)
            .ok_or_else(|| {
                ApiError::Unauthorized("the Authorization header must be 'Bearer <token>'".into())
            })?;
        let token_hash = hash_secret(token);
        let user_id = tokens::use_token(&state.db, &token_hash, state.now())
            .await?
            .ok_or_else(|| ApiError::Unauthorized("the token is unknown or revoked".into()))?;
        // A disabled account's tokens are revoked with it; this is the second lock.
        let user = users::by_id(&state.db, user_id)
            .await?
            .filter(|u| u.disabled_at.is_none())
            .ok_or_else(|| ApiError::Unauthorized("the token's user is gone or disabled".into()))?;
        Ok(Self { user, token_hash })
    }
}

/// The caller, if authenticated; anonymous otherwise (public routes that show more to some).
#[derive(Debug, Clone)]
pub struct MaybeUser(pub Option<CurrentUser>);

impl FromRequestParts<AppState> for MaybeUser {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, ApiError> {
        if parts.headers.contains_key(header::AUTHORIZATION) {
            Ok(Self(Some(
                CurrentUser::from_request_parts(parts, state).await?,
            )))
        } else {
            Ok(Self(None))
        }
    }
}

impl MaybeUser {
    /// True for an organiser.
    pub fn is_organiser(&self) -> bool {
        self.0.as_ref().is_some_and(|u| u.user.is_organiser)
    }
}

/// A caller who belongs to a team.
#[derive(Debug, Clone)]
pub struct TeamMember {
    pub user: UserRow,
    pub team: TeamRow,
}

/// `user` with their team, for a route that finds out late that it needs one.
///
/// # Errors
/// 403 when the user is not in a team.
pub async fn team_member(state: &AppState, user: UserRow) -> Result<TeamMember, ApiError> {
    let team = teams::of_user(&state.db, user.id)
        .await?
        .ok_or_else(|| ApiError::Forbidden("you are not in a team".into()))?;
    Ok(TeamMember { user, team })
}

impl FromRequestParts<AppState> for TeamMember {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, ApiError> {
        let CurrentUser { user, .. } = CurrentUser::from_request_parts(parts, state).await?;
        team_member(state, user).await
    }
}

/// A caller with the organiser role.
#[derive(Debug, Clone)]
pub struct Organiser {
    pub user: UserRow,
}

impl FromRequestParts<AppState> for Organiser {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, ApiError> {
        let CurrentUser { user, .. } = CurrentUser::from_request_parts(parts, state).await?;
        if !user.is_organiser {
            return Err(ApiError::Forbidden("this needs the organiser role".into()));
        }
        Ok(Self { user })
    }
}

impl Organiser {
    /// The organiser as the audit log names them.
    pub fn actor(&self) -> crate::audit::Actor {
        crate::audit::Actor::user(&self.user)
    }
}

/// The client's address (see [`crate::ratelimit::client_key`]: the socket peer, or what a
/// trusted proxy says), as an extractor that never fails.
#[derive(Debug, Clone)]
pub struct ClientAddr(pub String);

impl FromRequestParts<AppState> for ClientAddr {
    type Rejection = std::convert::Infallible;

    async fn from_request_parts(
        parts: &mut Parts,
        state: &AppState,
    ) -> Result<Self, Self::Rejection> {
        Ok(Self(crate::ratelimit::client_key(
            parts,
            &state.config.trusted_proxies,
        )))
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_refused_password_says_why_in_sentences_with_one_full_stop_each() {
        let e = super::check_password("password12", &[]).expect_err("a very common password");
        let m = e.public_message();
        assert!(m.starts_with("this password is too easy to guess. "), "{m}");
        assert!(!m.contains(".."), "{m}");
        assert!(super::check_password("short", &[]).is_err());
        assert!(super::check_password("violet-harbour-quietly-47", &[]).is_ok());
    }
}
