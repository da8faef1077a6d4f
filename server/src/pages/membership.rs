//! The account and team pages beyond registration: the links mails carry (verification,
//! password reset, unsubscribe, invitations), the account settings and deletion, and the
//! team's management by its captain. Each form calls the same service as the API.

use std::collections::HashMap;

use axum::Form;
use axum::extract::{Path, State};
use axum::http::{HeaderMap, header};
use axum::response::IntoResponse;

use super::account::team_refused;
use super::{PageResult, PageUser, end_session, render, see_other};
use crate::auth::ClientAddr;
use crate::auth::email::{self, AccountPatch, Notifications};
use crate::error::ApiError;
use crate::state::AppState;
use crate::teamwork;

type Fields = HashMap<String, String>;

fn field(f: &Fields, name: &str) -> String {
    f.get(name).map(|v| v.trim().to_owned()).unwrap_or_default()
}

/// The page of a link: a title, a message or an error, an optional form, links onwards.
fn link_page(
    user: &PageUser,
    title: &str,
    outcome: Result<String, ApiError>,
    form: Option<minijinja::Value>,
    next: &[(&str, &str)],
) -> PageResult {
    let (status, message, error) = match outcome {
        Ok(m) => (axum::http::StatusCode::OK, Some(m), None),
        Err(e @ (ApiError::Database(_) | ApiError::Internal(_))) => return Err(e.into()),
        Err(e) => (e.status_and_code().0, None, Some(e.public_message())),
    };
    let next: Vec<_> = next
        .iter()
        .map(|(href, text)| minijinja::context! { href => href, text => text })
        .collect();
    let ctx = minijinja::context! { title => title, message => message, error => error, form => form, next => next };
    Ok((status, render("account_link.html", user, ctx)?).into_response())
}

fn form(action: &str, button: &str, fields: &[(&str, &str, &str, &str)]) -> minijinja::Value {
    let fields: Vec<_> = fields
        .iter()
        .map(|(name, label, kind, autocomplete)| minijinja::context! { name => name, label => label, type => kind, autocomplete => autocomplete })
        .collect();
    minijinja::context! { action => action, button => button, fields => fields }
}

/// `GET /verify/{token}`: confirms the address of the link.
pub async fn verify(
    State(state): State<AppState>,
    user: PageUser,
    Path(token): Path<String>,
) -> PageResult {
    let outcome = email::verify(&state, &token)
        .await
        .map(|e| format!("Your address {e} is confirmed."));
    link_page(
        &user,
        "E-mail address",
        outcome,
        None,
        &[("/team", "Your account")],
    )
}

/// `GET /reset`: asks for the username or address (or, with mail off, says whom to ask).
pub async fn reset_form(State(state): State<AppState>, user: PageUser) -> PageResult {
    if state.mailer.is_none() {
        let says = "This server sends no mail: ask the organisers for a reset link.".to_owned();
        return link_page(
            &user,
            "Reset your password",
            Ok(says),
            None,
            &[("/login", "Log in")],
        );
    }
    let f = form(
        "/reset",
        "Send me a reset link",
        &[("login", "Username or e-mail address", "text", "username")],
    );
    link_page(
        &user,
        "Reset your password",
        Ok(String::new()),
        Some(f),
        &[],
    )
}

/// `POST /reset`: mails a link when an account with a verified address matches (the same
/// answer otherwise).
pub async fn request_reset(
    State(state): State<AppState>,
    user: PageUser,
    ClientAddr(client): ClientAddr,
    Form(f): Form<Fields>,
) -> PageResult {
    let outcome = email::request_reset(&state, &field(&f, "login"), &client)
        .await
        .map(|()| format!("{}.", capitalised(crate::routes::accounts::RESET_ANSWER)));
    link_page(
        &user,
        "Reset your password",
        outcome,
        None,
        &[("/login", "Log in")],
    )
}

fn capitalised(text: &str) -> String {
    let mut c = text.chars();
    c.next()
        .map(|f| f.to_uppercase().chain(c).collect())
        .unwrap_or_default()
}

/// `GET /reset/{token}`: the new password's form (the link is used only when it is sent).
pub async fn reset_link_form(user: PageUser, Path(token): Path<String>) -> PageResult {
    let f = form(
        &format!("/reset/{token}"),
        "Set the new password",
        &[(
            "new_password",
            "New password (at least 10 characters, not easy to guess)",
            "password",
            "new-password",
        )],
    );
    link_page(
        &user,
        "Choose a new password",
        Ok(String::new()),
        Some(f),
        &[],
    )
}

/// `POST /reset/{token}`: sets the password; every session and token of the account ends.
pub async fn reset(
    State(state): State<AppState>,
    user: PageUser,
    Path(token): Path<String>,
    Form(f): Form<Fields>,
) -> PageResult {
    let confirm = email::ResetConfirm {
        token,
        new_password: f.get("new_password").cloned().unwrap_or_default(),
    };
    let outcome = email::reset_password(&state, confirm).await.map(|_| {
        "Your password is changed; every session and API token of the account has ended.".to_owned()
    });
    link_page(
        &user,
        "Choose a new password",
        outcome,
        None,
        &[("/login", "Log in")],
    )
}

/// `GET /join/{code}`: an invitation. Signed in without a team: a button joins; signed out:
/// links to register with the code or to log in.
pub async fn join_page(
    State(state): State<AppState>,
    user: PageUser,
    Path(code): Path<String>,
) -> PageResult {
    let team = match teamwork::team_of_code(&state.db, &code).await {
        Ok(t) => t,
        Err(e) => return link_page(&user, "Invitation", Err(e), None, &[]),
    };
    let title = format!("Join team {}", team.name);
    match (&user.user, &user.team) {
        (None, _) => {
            let register = format!("/register?invite={code}");
            link_page(
                &user,
                &title,
                Ok(format!(
                    "Register to join team {}, or log in first and open this link again.",
                    team.name
                )),
                None,
                &[
                    (&register, "Register with this invitation"),
                    ("/login", "Log in"),
                ],
            )
        }
        (Some(_), Some(mine)) => link_page(
            &user,
            &title,
            Err(ApiError::Conflict(format!(
                "you are in team '{}': leave it first (on your account page)",
                mine.name
            ))),
            None,
            &[("/team", "Your account")],
        ),
        (Some(_), None) => link_page(
            &user,
            &title,
            Ok(format!("You are invited to join team {}.", team.name)),
            Some(form(&format!("/join/{code}"), "Join the team", &[])),
            &[],
        ),
    }
}

/// `POST /join/{code}` and `POST /team/join` (`invite`): joins the team.
async fn join_with(state: &AppState, user: &PageUser, code: &str) -> PageResult {
    let u = user.require()?;
    let team = teamwork::join(state, u, code).await?;
    user.stash(state, "notice", &format!("You joined team {}.", team.name))
        .await?;
    Ok(see_other("/team"))
}

/// `POST /join/{code}`.
pub async fn join(
    State(state): State<AppState>,
    user: PageUser,
    Path(code): Path<String>,
) -> PageResult {
    join_with(&state, &user, &code).await
}

/// `POST /team/join` (`invite`).
pub async fn join_form(
    State(state): State<AppState>,
    user: PageUser,
    Form(f): Form<Fields>,
) -> PageResult {
    let code = field(&f, "invite");
    match join_with(&state, &user, &code).await {
        Err(super::PageError(e)) if user.user.is_some() => {
            team_refused(&state, &user, "join", e, vec![("invite", code)]).await
        }
        done => done,
    }
}

/// `GET /unsubscribe/{key}/{what}`: a button that turns the notification off (a mail
/// scanner's visit changes nothing).
pub async fn unsubscribe_form(
    user: PageUser,
    Path((key, what)): Path<(String, String)>,
) -> PageResult {
    if crate::notify::notice_by_name(&what).is_none() {
        return Err(ApiError::not_found("notification").into());
    }
    let f = form(&format!("/unsubscribe/{key}/{what}"), "Turn them off", &[]);
    link_page(
        &user,
        "Notifications",
        Ok(format!("Stop the {what} notifications?")),
        Some(f),
        &[],
    )
}

/// `POST /unsubscribe/{key}/{what}`.
pub async fn unsubscribe(
    State(state): State<AppState>,
    user: PageUser,
    Path((key, what)): Path<(String, String)>,
) -> PageResult {
    let outcome = email::unsubscribe(&state, &key, &what).await.map(|_| {
        format!("The {what} notifications are off. Your account page turns them on again.")
    });
    link_page(
        &user,
        "Notifications",
        outcome,
        None,
        &[("/team", "Your account")],
    )
}

/// `POST /account` (`email`, the `notify_*` checkboxes): the address and notifications.
pub async fn update_account(
    State(state): State<AppState>,
    user: PageUser,
    crate::auth::ClientAddr(client): crate::auth::ClientAddr,
    Form(f): Form<Fields>,
) -> PageResult {
    let u = user.require()?;
    let session = user
        .session
        .clone()
        .ok_or_else(|| crate::error::ApiError::Unauthorized("sign in first".into()))?;
    let new_email = field(&f, "email");
    let changed = !new_email.eq_ignore_ascii_case(u.email.as_deref().unwrap_or_default());
    let patch = AccountPatch {
        // The address only when it changes: saving the notifications asks no password.
        email: changed.then(|| new_email.clone()),
        notifications: Some(Notifications {
            results: f.contains_key("notify_results"),
            deadlines: f.contains_key("notify_deadlines"),
            announcements: f.contains_key("notify_announcements"),
        }),
        current_password: f.get("current_password").cloned(),
    };
    let keep = crate::auth::accounts::Keep::Session(&session);
    if let Err(e) = email::update_account(&state, u, patch, keep, &client).await {
        return team_refused(&state, &user, "account", e, vec![("email", new_email)]).await;
    }
    let notice = if changed && !new_email.is_empty() && state.mailer.is_some() {
        format!(
            "Saved. A confirmation link was mailed to {new_email}; the address changes when it is opened. Your other sessions were ended."
        )
    } else if changed {
        "Saved. Your other sessions were ended.".to_owned()
    } else {
        "Saved.".to_owned()
    };
    user.stash(&state, "notice", &notice).await?;
    Ok(see_other("/team"))
}

/// `POST /account/delete` (`password`): deletes the account and ends this session.
pub async fn delete_account(
    State(state): State<AppState>,
    user: PageUser,
    headers: HeaderMap,
    ClientAddr(client): ClientAddr,
    Form(f): Form<Fields>,
) -> PageResult {
    let u = user.require()?;
    let password = f.get("password").cloned().unwrap_or_default();
    match email::delete_account(&state, u, password, &client).await {
        Err(e) => team_refused(&state, &user, "delete", e, Vec::new()).await,
        Ok(()) => {
            let cookie = end_session(&state, &headers).await?;
            Ok(([(header::SET_COOKIE, cookie)], see_other("/")).into_response())
        }
    }
}

/// Back to the team page, saying what was done.
async fn done(state: &AppState, user: &PageUser, notice: &str) -> PageResult {
    user.stash(state, "notice", notice).await?;
    Ok(see_other("/team"))
}

/// `POST /team/leave`.
pub async fn leave(State(state): State<AppState>, user: PageUser) -> PageResult {
    if let Err(e) = teamwork::leave(&state, &user.require_team()?).await {
        return team_refused(&state, &user, "leave", e, Vec::new()).await;
    }
    done(&state, &user, "You left the team.").await
}

/// `POST /team/captain` (`username`).
pub async fn transfer_captain(
    State(state): State<AppState>,
    user: PageUser,
    Form(f): Form<Fields>,
) -> PageResult {
    let name = field(&f, "username");
    if let Err(e) = teamwork::transfer_captain(&state, &user.require_team()?, &name).await {
        return team_refused(&state, &user, "captain", e, Vec::new()).await;
    }
    done(&state, &user, &format!("{name} is the captain now.")).await
}

/// `POST /team/members/{username}/remove`.
pub async fn remove_member(
    State(state): State<AppState>,
    user: PageUser,
    Path(name): Path<String>,
) -> PageResult {
    if let Err(e) = teamwork::remove_member(&state, &user.require_team()?, &name).await {
        return team_refused(&state, &user, "members", e, Vec::new()).await;
    }
    done(&state, &user, &format!("{name} is no longer in the team.")).await
}

/// `POST /team/rename` (`name`).
pub async fn rename(
    State(state): State<AppState>,
    user: PageUser,
    Form(f): Form<Fields>,
) -> PageResult {
    let who = user.require_team()?;
    let name = field(&f, "name");
    let waits = match teamwork::rename(&state, &who, &name).await {
        Ok(waits) => waits,
        Err(e) => return team_refused(&state, &user, "rename", e, vec![("name", name)]).await,
    };
    let notice = if waits {
        "The new name waits for the organisers' approval."
    } else {
        "The team is renamed."
    };
    done(&state, &user, notice).await
}

/// `POST /team/invite`: a new invitation code.
pub async fn rotate_invite(State(state): State<AppState>, user: PageUser) -> PageResult {
    teamwork::rotate_invite(&state, &user.require_team()?).await?;
    let notice = "The invitation code is replaced; the old one no longer works.";
    done(&state, &user, notice).await
}

/// `POST /admin/users/{id}/links` (`purpose`): a link for the organiser to hand out, shown
/// once on the people page.
pub async fn make_link(
    State(state): State<AppState>,
    user: PageUser,
    super::PagePath(id): super::PagePath<i64>,
    Form(f): Form<Fields>,
) -> PageResult {
    let org = crate::audit::Actor::user(user.require_organiser()?);
    let link = email::organiser_link(&state, &org, id, &field(&f, "purpose")).await?;
    let notice = format!(
        "Hand out this link (it works once, until {}): {}",
        link.expires_at, link.url
    );
    user.stash(&state, "notice", &notice).await?;
    Ok(see_other("/admin/people"))
}

/// `POST /admin/teams/{id}/name` (`approve`: `true` or `false`).
pub async fn review_rename(
    State(state): State<AppState>,
    user: PageUser,
    super::PagePath(id): super::PagePath<i64>,
    Form(f): Form<Fields>,
) -> PageResult {
    let org = crate::audit::Actor::user(user.require_organiser()?);
    let approve = field(&f, "approve") == "true";
    let name = teamwork::review_rename(&state, &org, id, approve).await?;
    let notice = if approve {
        format!("The team is now called {name}.")
    } else {
        format!("The new name of {name} was refused.")
    };
    user.stash(&state, "notice", &notice).await?;
    Ok(see_other("/admin/people"))
}

/// `POST /admin/teams/{id}/rename` (`name`): an organiser renames a team.
pub async fn organiser_rename(
    State(state): State<AppState>,
    user: PageUser,
    super::PagePath(id): super::PagePath<i64>,
    back: axum::extract::RawQuery,
    Form(f): Form<Fields>,
) -> PageResult {
    let org = crate::audit::Actor::user(user.require_organiser()?);
    let name = teamwork::organiser_rename(&state, &org, id, &field(&f, "name")).await?;
    user.stash(&state, "notice", &format!("The team is now called {name}."))
        .await?;
    Ok(see_other(&back_to(&back, id)))
}

/// Where an organiser's team action returns: the team's page when its form says
/// `?back=team`, else the people page.
fn back_to(back: &axum::extract::RawQuery, id: i64) -> String {
    if back.0.as_deref() == Some("back=team") {
        format!("/admin/teams/{id}")
    } else {
        "/admin/people".to_owned()
    }
}

/// `POST /admin/teams/{id}/members/{username}/remove`: an organiser takes a member out.
pub async fn organiser_remove_member(
    State(state): State<AppState>,
    user: PageUser,
    Path((id, name)): Path<(i64, String)>,
    back: axum::extract::RawQuery,
) -> PageResult {
    let org = crate::audit::Actor::user(user.require_organiser()?);
    teamwork::organiser_remove_member(&state, &org, id, &name).await?;
    let notice = format!("{name} is no longer in the team; its invitation code was replaced.");
    user.stash(&state, "notice", &notice).await?;
    Ok(see_other(&back_to(&back, id)))
}

/// `POST /account/confirmation`: the confirmation mail of the account's address, again.
pub async fn resend_confirmation(State(state): State<AppState>, user: PageUser) -> PageResult {
    let u = user.require()?;
    match email::resend_verification(&state, u).await {
        Ok(to) => {
            let notice = format!(
                "A new confirmation link was mailed to {to}; the older ones no longer work."
            );
            user.stash(&state, "notice", &notice).await?;
            Ok(see_other("/team"))
        }
        Err(e) => team_refused(&state, &user, "account", e, Vec::new()).await,
    }
}
