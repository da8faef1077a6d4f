//! Register, log in and out, the team page with its API tokens.

use axum::Form;
use axum::extract::State;
use axum::http::{HeaderMap, header};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;

use super::{PageResult, PageUser, end_session, render, see_other, start_session};
use crate::auth::ClientAddr;
use crate::auth::accounts::{RegisterRequest, authenticate, issue_token, register_user};
use crate::clock::rfc3339;
use crate::db::tokens;
use crate::state::AppState;

/// `GET /register`, with `?invite=` filled in from an invitation link.
pub async fn register_form(
    State(state): State<AppState>,
    user: PageUser,
    super::PageQuery(q): super::PageQuery<std::collections::HashMap<String, String>>,
) -> PageResult {
    let rules = crate::challenge::account_rules(&state.db).await?;
    Ok(render(
        "register.html",
        &user,
        minijinja::context! { form => minijinja::context! { invite => q.get("invite") }, require_email => rules.require_email },
    )?
    .into_response())
}

/// The register form.
#[derive(Debug, Deserialize)]
pub struct RegisterForm {
    pub username: String,
    pub password: String,
    #[serde(default)]
    pub team: String,
    #[serde(default)]
    pub invite: String,
    #[serde(default)]
    pub email: String,
}

/// `POST /register`: creates the user (and team, or joins one), logs in, shows the team page.
pub async fn register(
    State(state): State<AppState>,
    user: PageUser,
    headers: HeaderMap,
    ClientAddr(client): ClientAddr,
    Form(f): Form<RegisterForm>,
) -> PageResult {
    if state.config.registration == crate::config::Registration::Closed {
        return Err(crate::error::ApiError::Forbidden("registration is closed".into()).into());
    }
    let req = RegisterRequest {
        username: f.username.clone(),
        password: f.password,
        team: Some(f.team.clone()),
        invite: Some(f.invite.clone()).filter(|s| !s.is_empty()),
        email: Some(f.email.clone()).filter(|s| !s.is_empty()),
    };
    match register_user(&state, &req, &client).await {
        Ok(_) => {
            let created = authenticate(&state, &req.username, &req.password, &client).await?;
            let cookie = start_session(&state, &headers, created.id).await?;
            Ok(([(header::SET_COOKIE, cookie)], see_other("/team")).into_response())
        }
        Err(e) => {
            let (status, _) = e.status_and_code();
            let require_email = crate::challenge::account_rules(&state.db)
                .await?
                .require_email;
            let ctx = minijinja::context! { error => e.public_message(), form => minijinja::context! { username => f.username, team => f.team, invite => f.invite, email => f.email }, require_email => require_email };
            Ok((status, render("register.html", &user, ctx)?).into_response())
        }
    }
}

/// `GET /login`.
pub async fn login_form(user: PageUser) -> PageResult {
    Ok(render("login.html", &user, minijinja::context! {})?.into_response())
}

/// The login form.
#[derive(Debug, Deserialize)]
pub struct LoginForm {
    pub username: String,
    pub password: String,
}

/// `POST /login`: a new session (the old one, if any, is dropped).
pub async fn login(
    State(state): State<AppState>,
    user: PageUser,
    headers: HeaderMap,
    ClientAddr(client): ClientAddr,
    Form(f): Form<LoginForm>,
) -> PageResult {
    match authenticate(&state, &f.username, &f.password, &client).await {
        Ok(u) => {
            let cookie = start_session(&state, &headers, u.id).await?;
            let to = if u.is_organiser { "/admin" } else { "/team" };
            Ok(([(header::SET_COOKIE, cookie)], see_other(to)).into_response())
        }
        Err(e) => Ok((
            e.status_and_code().0,
            render(
                "login.html",
                &user,
                minijinja::context! { error => e.public_message(), username => f.username },
            )?,
        )
            .into_response()),
    }
}

/// `POST /logout`.
pub async fn logout(State(state): State<AppState>, headers: HeaderMap) -> PageResult {
    let cookie = end_session(&state, &headers).await?;
    Ok(([(header::SET_COOKIE, cookie)], see_other("/")).into_response())
}

/// A refused form of the team page: which form (its `id` without `-form`), the message, and
/// what was typed into its text fields (never a password), to fill them in again.
pub(super) struct Refused {
    pub form: &'static str,
    pub message: String,
    pub typed: Vec<(&'static str, String)>,
}

/// The team page again after a refused form, with the refusal's status: the message at the
/// top of the page (in view on arrival) and beside the form, what was typed kept. A refused
/// credential is a 403 here, not a 401, which pages turn into the login page while the
/// user is signed in. Database and internal errors stay errors.
pub(super) async fn team_refused(
    state: &AppState,
    user: &PageUser,
    form: &'static str,
    e: crate::error::ApiError,
    typed: Vec<(&'static str, String)>,
) -> PageResult {
    use crate::error::ApiError;
    let e = match e {
        e @ (ApiError::Database(_) | ApiError::Internal(_)) => return Err(e.into()),
        e if e.is_unavailable() => return Err(e.into()),
        ApiError::Unauthorized(m) => ApiError::Forbidden(m),
        e => e,
    };
    let status = e.status_and_code().0;
    let refused = Refused {
        form,
        message: e.public_message(),
        typed,
    };
    let page = team_page(state, user, None, None, Some(refused)).await?;
    Ok((status, page).into_response())
}

async fn team_page(
    state: &AppState,
    user: &PageUser,
    new_token: Option<String>,
    notice: Option<String>,
    refused: Option<Refused>,
) -> PageResult {
    let u = user.require()?;
    let team = match &user.team {
        Some(t) => Some(crate::teamwork::view(state, t).await?),
        None => None,
    };
    let account = crate::auth::email::account(state, u).await?;
    let toks: Vec<_> = tokens::of_user(&state.db, u.id)
        .await?
        .into_iter()
        .map(|t| minijinja::context! { id => t.id, prefix => t.prefix, created_at => rfc3339(t.created_at), last_used_at => t.last_used_at.map(rfc3339), revoked => t.revoked_at.is_some() })
        .collect();
    let invite_link = team
        .as_ref()
        .map(|t| state.link(&format!("/join/{}", t.invite)));
    let ctx = minijinja::context! {
        captain => account.captain,
        account => account,
        invite_link => invite_link,
        team => team,
        tokens => toks,
        new_token => new_token,
        notice => notice,
        refused => refused.map(|r| minijinja::context! {
            form => r.form,
            message => r.message,
            typed => r.typed.into_iter().collect::<std::collections::BTreeMap<_, _>>(),
        }),
    };
    Ok(render("team.html", user, ctx)?.into_response())
}

/// `GET /team`, with a new token if the post that led here made one.
pub async fn team(State(state): State<AppState>, user: PageUser) -> PageResult {
    let (new_token, notice) = match user.take_any_stash(&state).await? {
        Some((k, v)) if k == "api_token" => (Some(v), None),
        Some((k, v)) if k == "notice" => (None, Some(v)),
        _ => (None, None),
    };
    team_page(&state, &user, new_token, notice, None).await
}

/// `POST /team/tokens`: a new API token, shown once on the page it redirects to.
pub async fn create_token(State(state): State<AppState>, user: PageUser) -> PageResult {
    let u = user.require()?;
    let token = issue_token(&state, u.id).await?;
    user.stash(&state, "api_token", &token).await?;
    Ok(see_other("/team"))
}

/// `POST /team/tokens/{id}/revoke`.
pub async fn revoke_token(
    State(state): State<AppState>,
    user: PageUser,
    super::PagePath(id): super::PagePath<i64>,
) -> PageResult<Response> {
    let u = user.require()?;
    if !tokens::revoke(&state.db, u.id, id, state.now()).await? {
        return Err(crate::error::ApiError::not_found("token").into());
    }
    user.stash(&state, "notice", "Token revoked.").await?;
    Ok(see_other("/team"))
}

/// `POST /account/password` (`current_password`, `new_password`): every other session and
/// token ends; this browser stays signed in.
pub async fn change_password(
    State(state): State<AppState>,
    user: PageUser,
    ClientAddr(client): ClientAddr,
    Form(f): Form<std::collections::HashMap<String, String>>,
) -> PageResult {
    let u = user.require()?;
    let session = user
        .session
        .clone()
        .ok_or_else(|| crate::error::ApiError::Unauthorized("sign in first".into()))?;
    let change = crate::auth::accounts::PasswordChange {
        current_password: f.get("current_password").cloned().unwrap_or_default(),
        new_password: f.get("new_password").cloned().unwrap_or_default(),
    };
    let keep = crate::auth::accounts::Keep::Session(&session);
    let ended = match crate::auth::accounts::change_password(&state, u, change, keep, &client).await
    {
        Ok(ended) => ended,
        Err(e) => return team_refused(&state, &user, "password", e, Vec::new()).await,
    };
    let notice = format!(
        "Password changed; signed out elsewhere ({} other session{}, {} token{} revoked).",
        ended.sessions_ended,
        if ended.sessions_ended == 1 { "" } else { "s" },
        ended.tokens_revoked,
        if ended.tokens_revoked == 1 { "" } else { "s" }
    );
    user.stash(&state, "notice", &notice).await?;
    Ok(see_other("/team"))
}

/// `POST /account/logout-everywhere`: every session (this one too) and API token ends.
pub async fn log_out_everywhere(
    State(state): State<AppState>,
    user: PageUser,
    headers: HeaderMap,
) -> PageResult {
    let u = user.require()?;
    crate::auth::accounts::log_out_everywhere(&state, u).await?;
    let cookie = end_session(&state, &headers).await?;
    Ok(([(header::SET_COOKIE, cookie)], see_other("/login")).into_response())
}
