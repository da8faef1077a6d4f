//! Accounts: registering (creating or joining a team), checking a password, issuing an API
//! token. The API (`routes::accounts`) and the pages (`pages::account`) both call these, so
//! each rule (registration closed, name checks, rate limits, invitation codes) is written once.

use serde::Deserialize;

use crate::auth::{self, TOKEN_PREFIX};
use crate::config::Registration;
use crate::db::{Tx, sessions, teams, tokens, users};
use crate::error::{ApiError, ApiResult};
use crate::names;
use crate::ratelimit;
use crate::state::AppState;

/// `POST /api/v1/register` body.
#[derive(Debug, Deserialize, utoipa::ToSchema)]
pub struct RegisterRequest {
    pub username: String,
    pub password: String,
    /// A new team's name, or the name of the team `invite` opens (then it may be left out).
    #[serde(default)]
    pub team: Option<String>,
    /// An invitation code: joins its team.
    #[serde(default)]
    pub invite: Option<String>,
    /// An e-mail address (required where the organisers ask for one), verified by a link
    /// mailed to it.
    #[serde(default)]
    pub email: Option<String>,
}

/// The registration rules, shared by the API and the register page; returns the team name and
/// its invitation code (`None`: registered without a team, to join one later).
///
/// # Errors
/// 403 when registration is closed or the invitation code is wrong, 422 for bad names or
/// passwords, 409 for a taken username.
pub async fn register_user(
    state: &AppState,
    req: &RegisterRequest,
    client: &str,
) -> ApiResult<Option<(String, String)>> {
    if state.config.registration == Registration::Closed {
        return Err(ApiError::Forbidden("registration is closed".into()));
    }
    state
        .limiter
        .check(state.config.registration_limit(), client)
        .await?;
    auth::check_username(&req.username)?;
    if req.username.to_ascii_lowercase().starts_with("deleted-") {
        return Err(ApiError::Unprocessable(
            "usernames starting with 'deleted-' are kept for deleted accounts".into(),
        ));
    }
    let rules = crate::challenge::account_rules(&state.db).await?;
    let email = match req
        .email
        .as_deref()
        .map(str::trim)
        .filter(|e| !e.is_empty())
    {
        Some(e) => Some(crate::auth::email::check_email(e)?),
        None if rules.require_email => {
            return Err(ApiError::Unprocessable(
                "an e-mail address is required to register".into(),
            ));
        }
        None => None,
    };
    let invite = req
        .invite
        .as_deref()
        .map(str::trim)
        .filter(|c| !c.is_empty());
    let asked = req.team.as_deref().map(str::trim).filter(|t| !t.is_empty());
    // Neither a team nor a code: an account without a team, which joins one later.
    let wants_team = asked.is_some() || invite.is_some();
    let team_name = asked.map(names::team_name).transpose()?.unwrap_or_default();
    auth::check_password(&req.password, &[&req.username, &team_name])?;
    let team_name = team_name.as_str();
    let hash = auth::hash_password(&state.hashing, req.password.clone()).await?;
    let now = state.now();
    // Whole again after a lost race (PostgreSQL): the checks above need no repeating.
    let (hash, email) = (&hash, &email);
    let team = crate::error::retry_contention(move || async move {
        let mut tx = state.db.begin_write().await?;
        if users::by_name(&mut tx, &req.username).await?.is_some() {
            return Err(ApiError::Conflict(format!(
                "username '{}' is taken",
                req.username
            )));
        }
        let usernames = users::names(&mut tx).await?;
        if let Some(other) = names::confusable_with(&req.username, usernames.iter().map(String::as_str))
        {
            return Err(ApiError::Conflict(format!(
                "username '{}' looks too much like the existing '{other}'; choose another",
                req.username
            )));
        }
        // An invitation code decides the team; a team name that is not the code's is a mistake
        // to point out, not to ignore.
        let by_code = match invite {
            Some(code) => Some(crate::teamwork::team_of_code(&mut tx, code).await?),
            None => None,
        };
        if let (Some(team), Some(asked)) = (&by_code, asked)
            && !team.is_named(&names::team_name(asked)?)
        {
            return Err(ApiError::Unprocessable(format!(
                "the invitation code is for team '{}', not '{asked}': leave the team name empty (or write '{}') to join it, or leave the code empty to create '{asked}'",
                team.name, team.name
            )));
        }
        let existing = match by_code {
            Some(team) => Some(team),
            None if wants_team => teams::by_name(&mut tx, team_name).await?,
            None => None,
        };
        let team = match existing {
            Some(team) => {
                let given = req.invite.as_deref().unwrap_or_default();
                if given.is_empty()
                    || !crate::teamwork::constant_time_eq(
                        given.trim().as_bytes(),
                        team.invite_code.as_bytes(),
                    )
                {
                    return Err(ApiError::Forbidden(format!(
                        "team '{}' exists: joining it needs its invitation code",
                        team.name
                    )));
                }
                crate::teamwork::check_room(state, &mut tx, &team).await?;
                Some((team.id, team.name, team.invite_code))
            }
            None if !wants_team => None,
            None => {
                let existing = teams::names(&mut tx).await?;
                if let Some(other) =
                    names::confusable_with(team_name, existing.iter().map(String::as_str))
                {
                    return Err(ApiError::Conflict(format!(
                        "team '{team_name}' looks too much like the existing team '{other}'; choose another name, or join '{other}' with its invitation code"
                    )));
                }
                let invite = auth::random_secret("inv_");
                // Where organisers approve team names, the new team's name waits for them like a
                // rename's: until then the team is shown under a neutral name of its own.
                let public = if rules.approve_team_names {
                    format!("New team {}", &auth::random_secret("")[..8])
                } else {
                    team_name.to_owned()
                };
                let id = teams::insert(&mut tx, &public, &invite, now).await?;
                if rules.approve_team_names {
                    teams::set_pending_name(&mut tx, id, Some(team_name)).await?;
                }
                Some((id, public, invite))
            }
        };
        if let Some(e) = email.as_deref() {
            crate::auth::email::ensure_unused(&mut tx, e, 0).await?;
        }
        let user_id = users::insert(&mut tx, &req.username, hash, false, now).await?;
        if let Some((team_id, _, _)) = &team {
            teams::add_member(&mut tx, *team_id, user_id, now).await?;
            if teams::by_id(&mut tx, *team_id)
                .await?
                .is_some_and(|t| t.captain_id.is_none())
            {
                teams::set_captain(&mut tx, *team_id, Some(user_id)).await?;
            }
        }
        if let Some(e) = email.as_deref() {
            users::set_email(&mut tx, user_id, Some(e), None).await?;
            crate::auth::email::send_verification(state, &mut tx, user_id, &req.username, e).await?;
        }
        tx.commit().await?;
        Ok(team)
    })
    .await?;
    state.mail_ready.notify_one();
    let team = team.map(|(_, name, invite)| (name, invite));
    let team_name = team.as_ref().map_or("", |(n, _)| n.as_str());
    tracing::info!(user = %req.username, team = %team_name, "user registered");
    Ok(team)
}

/// `POST /api/v1/tokens` body.
#[derive(Debug, Deserialize, utoipa::ToSchema)]
pub struct TokenRequest {
    pub username: String,
    pub password: String,
}

/// Checks a username and password; the same answer for an unknown user and a wrong password.
///
/// # Errors
/// 401 when they do not match; 429 over the login limits; 503 when every hashing slot is
/// busy for a second.
pub async fn authenticate(
    state: &AppState,
    username: &str,
    password: &str,
    client: &str,
) -> ApiResult<users::UserRow> {
    // Per client across usernames (a guesser who varies the name), then per name.
    state.limiter.check(ratelimit::LOGIN_CLIENT, client).await?;
    state
        .limiter
        .check(ratelimit::LOGIN, &format!("{client}:{username}"))
        .await?;
    let user = users::by_name(&state.db, username).await?;
    let ok = auth::verify_password(
        &state.hashing,
        password.to_owned(),
        user.as_ref().map(|u| u.password_hash.clone()),
    )
    .await?;
    match user {
        // Said only to whoever knows the password.
        Some(u) if ok && u.disabled_at.is_some() => Err(ApiError::Unauthorized(
            "this account is disabled: ask the organisers".into(),
        )),
        Some(u) if ok => Ok(u),
        _ => Err(ApiError::Unauthorized("wrong username or password".into())),
    }
}

/// Creates and stores a token for a user; returns the secret (stored only as its hash).
///
/// # Errors
/// Database errors.
pub async fn issue_token(state: &AppState, user_id: i64) -> ApiResult<String> {
    let token = auth::random_secret(TOKEN_PREFIX);
    tokens::insert(
        &state.db,
        user_id,
        &auth::hash_secret(&token),
        &token[..12],
        state.now(),
    )
    .await?;
    Ok(token)
}

/// A password change: the current password and the new one.
#[derive(Debug, serde::Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PasswordChange {
    pub current_password: String,
    pub new_password: String,
}

pub use crate::auth::email::Ended;

/// The session or token a request came with, which a password change keeps.
#[derive(Debug, Clone, Copy)]
pub enum Keep<'a> {
    /// A web session, by the hash of its cookie.
    Session(&'a str),
    /// An API token, by its hash.
    Token(&'a str),
}

/// Changes `user`'s password: the new one is checked like a registration's first (no hashing
/// for a weak one), then the current one is verified under the login limits; every other
/// session and API token of the user ends (the one the request came with stays).
///
/// # Errors
/// 422 for a weak new password, 401 for a wrong current one, 429 over the login limits.
pub async fn change_password(
    state: &AppState,
    user: &users::UserRow,
    change: PasswordChange,
    keep: Keep<'_>,
    client: &str,
) -> ApiResult<Ended> {
    auth::check_password(&change.new_password, &[&user.username])?;
    check_current_password(state, user, change.current_password, client).await?;
    let hash = auth::hash_password(&state.hashing, change.new_password).await?;
    let now = state.now();
    let mut tx = state.db.begin_write().await?;
    users::set_password(&mut tx, user.id, &hash).await?;
    crate::db::links::end_all(&mut tx, user.id, crate::auth::email::RESET, now).await?;
    let ended = end_others(&mut tx, user.id, keep, now).await?;
    tx.commit().await?;
    tracing::info!(user.id = user.id, "password changed; other sessions ended");
    Ok(ended)
}

/// Checks the caller's current password (for a change of password or address), under the
/// login limits of the client and of the account, so that a stolen session cannot guess it.
///
/// # Errors
/// 401 when it is wrong, 429 over the limits.
pub async fn check_current_password(
    state: &AppState,
    user: &users::UserRow,
    password: String,
    client: &str,
) -> ApiResult<()> {
    state.limiter.check(ratelimit::LOGIN_CLIENT, client).await?;
    state
        .limiter
        .check(ratelimit::LOGIN, &format!("{client}:{}", user.username))
        .await?;
    let ok =
        auth::verify_password(&state.hashing, password, Some(user.password_hash.clone())).await?;
    if ok {
        Ok(())
    } else {
        Err(ApiError::Unauthorized(
            "the current password is wrong".into(),
        ))
    }
}

/// Ends every other web session and API token of `user_id`: all but the one `keep` names.
///
/// # Errors
/// Database errors.
pub async fn end_others(tx: &mut Tx, user_id: i64, keep: Keep<'_>, now: i64) -> ApiResult<Ended> {
    Ok(match keep {
        Keep::Session(s) => Ended {
            sessions_ended: sessions::delete_all_but(&mut *tx, user_id, s).await?,
            tokens_revoked: tokens::revoke_all(&mut *tx, user_id, now).await?,
        },
        Keep::Token(t) => Ended {
            sessions_ended: sessions::delete_all(&mut *tx, user_id).await?,
            tokens_revoked: tokens::revoke_all_but(&mut *tx, user_id, t, now).await?,
        },
    })
}

/// Ends every session and revokes every API token of `user`, the caller's own too.
///
/// # Errors
/// Database errors.
pub async fn log_out_everywhere(state: &AppState, user: &users::UserRow) -> ApiResult<Ended> {
    let mut tx = state.db.begin_write().await?;
    let ended = Ended {
        sessions_ended: sessions::delete_all(&mut tx, user.id).await?,
        tokens_revoked: tokens::revoke_all(&mut tx, user.id, state.now()).await?,
    };
    tx.commit().await?;
    Ok(ended)
}
