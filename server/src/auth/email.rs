//! E-mail addresses and the account links: verification (valid 24 h), password reset
//! (single use, valid 1 h), the account's own view and settings (address, notifications)
//! and its deletion.
//!
//! A link's secret is shown once (in the mail, or to the organiser who made it) and stored
//! as its SHA-256. A new link of a kind ends the user's earlier unused ones of that kind;
//! a password change ends every reset link.
//!
//! A reset request answers the same whether or not the account exists or has a verified
//! address, and no sooner than [`RESET_ANSWER_AFTER`] in either case, so neither its words
//! nor its time tell which names or addresses are registered.

use serde::{Deserialize, Serialize};

use crate::auth::{self, hash_secret, random_secret};
use crate::db::users::{self, UserRow};
use crate::db::{Tx, links, sessions, teams, tokens};
use crate::error::{ApiError, ApiResult};
use crate::mail::Mail;
use crate::mail_queue;
use crate::ratelimit;
use crate::state::AppState;

/// What ending sessions ended: web sessions and API tokens.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, utoipa::ToSchema)]
pub struct Ended {
    pub sessions_ended: u64,
    pub tokens_revoked: u64,
}

/// The purpose of a verification link.
pub const VERIFY: &str = "verify";
/// The purpose of a password-reset link.
pub const RESET: &str = "reset";
/// How long a verification link works, ms.
pub const VERIFY_MS: i64 = 24 * 3_600_000;
/// How long a reset link works, ms.
pub const RESET_MS: i64 = 3_600_000;
/// Longest address.
const MAX_EMAIL: usize = 254;

/// Checks an address: one `@`, no spaces, at most 254 characters, as SMTP takes it.
///
/// # Errors
/// 422 saying what is expected.
pub fn check_email(text: &str) -> ApiResult<String> {
    let t = text.trim();
    let bad = || ApiError::Unprocessable(format!("'{t}' is not an e-mail address"));
    if t.len() > MAX_EMAIL || t.chars().any(|c| c.is_whitespace() || c.is_control()) {
        return Err(bad());
    }
    let (_, domain) = t.split_once('@').ok_or_else(bad)?;
    if !domain.contains('.') || domain.starts_with('.') || domain.ends_with('.') {
        return Err(bad());
    }
    t.parse::<lettre::Address>().map_err(|_| bad())?;
    Ok(t.to_owned())
}

/// The page a link opens: `/verify/{secret}` or `/reset/{secret}`.
pub fn link_path(purpose: &str, secret: &str) -> String {
    format!("/{purpose}/{secret}")
}

/// A new link (ending the user's unused ones of its purpose); returns its secret.
async fn new_link(
    tx: &mut Tx,
    user_id: i64,
    purpose: &str,
    email: Option<&str>,
    now: i64,
) -> ApiResult<String> {
    let secret = random_secret("lnk_");
    let lifetime = if purpose == VERIFY {
        VERIFY_MS
    } else {
        RESET_MS
    };
    links::end_all(&mut *tx, user_id, purpose, now).await?;
    links::insert(
        &mut *tx,
        &hash_secret(&secret),
        user_id,
        purpose,
        email,
        now,
        now + lifetime,
    )
    .await?;
    Ok(secret)
}

/// Queues the verification mail of `email` for `user` (inside `tx`); nothing when mail is
/// off (an organiser then makes the link).
///
/// # Errors
/// Database errors.
pub async fn send_verification(
    state: &AppState,
    tx: &mut Tx,
    user_id: i64,
    username: &str,
    email: &str,
) -> ApiResult<()> {
    if state.mailer.is_none() {
        return Ok(());
    }
    let secret = new_link(tx, user_id, VERIFY, Some(email), state.now()).await?;
    let name = crate::challenge::name(&state.db).await?;
    let body = format!(
        "Hello {username},\n\nplease confirm that this is your address for {name}: open\n\n{}\n\nThe link works for 24 hours. If you did not give this address, ignore this mail.\n",
        state.link(&link_path(VERIFY, &secret))
    );
    let m = Mail {
        to: email.to_owned(),
        subject: format!("{name}: confirm your e-mail address"),
        body,
        unsubscribe: None,
    };
    mail_queue::queue(state, &mut *tx, &m).await?;
    Ok(())
}

/// Mails the confirmation link of the account's unconfirmed address again (a lost or expired
/// mail); returns the address. A new address waiting for its link is sent again by saving it
/// again on the account page (that asks for the password).
///
/// # Errors
/// 409 when there is no unconfirmed address or the server sends no mail, 429 over
/// [`ratelimit::CONFIRM_MAILS`], database errors.
pub async fn resend_verification(state: &AppState, user: &UserRow) -> ApiResult<String> {
    let email = match (&user.email, user.verified_email()) {
        (Some(e), None) => e.clone(),
        (Some(_), Some(_)) => {
            return Err(ApiError::Conflict(
                "your address is confirmed already".into(),
            ));
        }
        (None, _) => {
            return Err(ApiError::Conflict(
                "your account has no e-mail address to confirm: add one first".into(),
            ));
        }
    };
    if state.mailer.is_none() {
        return Err(ApiError::Conflict(
            "this server sends no mail: the organisers can make you a confirmation link".into(),
        ));
    }
    state
        .limiter
        .check(ratelimit::CONFIRM_MAILS, &format!("user:{}", user.id))
        .await?;
    let mut tx = state.db.begin_write().await?;
    send_verification(state, &mut tx, user.id, &user.username, &email).await?;
    tx.commit().await?;
    state.mail_ready.notify_one();
    Ok(email)
}

/// Takes a link for `purpose`: it must exist, be unused and unexpired; it is used up here
/// (inside `tx`).
async fn take_link(
    tx: &mut Tx,
    secret: &str,
    purpose: &str,
    now: i64,
) -> ApiResult<links::LinkRow> {
    let hash = hash_secret(secret);
    let link = links::get(&mut *tx, &hash)
        .await?
        .filter(|l| l.purpose == purpose)
        .ok_or_else(|| ApiError::NotFound("this link is not valid".into()))?;
    if link.used_at.is_some() {
        return Err(ApiError::Gone(
            "this link was already used or replaced by a newer one".into(),
        ));
    }
    if link.expires_at <= now {
        return Err(ApiError::Gone(
            "this link has expired: ask for a new one".into(),
        ));
    }
    if !links::use_link(&mut *tx, &hash, now).await? {
        return Err(ApiError::Gone("this link was already used".into()));
    }
    Ok(link)
}

/// Verifies an address through its link; returns the address.
///
/// # Errors
/// 404 for an unknown link, 410 for a used or expired one, 409 when the account's address
/// has changed since the link was sent.
pub async fn verify(state: &AppState, secret: &str) -> ApiResult<String> {
    let now = state.now();
    let mut tx = state.db.begin_write().await?;
    let link = take_link(&mut tx, secret, VERIFY, now).await?;
    let email = link.email.unwrap_or_default();
    // The link carries the address it confirms: the registration's, or a change that waits
    // for this confirmation (the account keeps its old address until then).
    ensure_unused(&mut tx, &email, link.user_id).await?;
    users::confirm_email(&mut tx, link.user_id, &email, now).await?;
    tx.commit().await?;
    Ok(email)
}

/// `POST /api/v1/account/password-reset` body: a username or an address.
#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ResetRequest {
    pub login: String,
}

/// Sends a reset link to the verified address of the account named (by username or
/// address), if there is one; the same answer otherwise.
///
/// # Errors
/// 429 over the limit of reset requests per client.
pub async fn request_reset(state: &AppState, login: &str, client: &str) -> ApiResult<()> {
    // The client's limit does not depend on the account, so its 429 may come at once.
    state.limiter.check(ratelimit::RESET, client).await?;
    let answer_at = tokio::time::Instant::now() + RESET_ANSWER_AFTER;
    let done = send_reset(state, login).await;
    tokio::time::sleep_until(answer_at).await;
    done
}

/// The least time a reset request takes to answer. An account with a confirmed address costs
/// a write (a link, a queued mail: a few ms, more on PostgreSQL) that an unknown login does
/// not, so without a floor the answer's time would tell which names and addresses are
/// registered; every answer waits until this long after the request was read.
pub const RESET_ANSWER_AFTER: std::time::Duration = std::time::Duration::from_millis(250);

/// [`request_reset`]'s work after the client's limit: finds the account and queues its mail.
async fn send_reset(state: &AppState, login: &str) -> ApiResult<()> {
    let login = login.trim();
    let user = match users::by_name(&state.db, login).await? {
        Some(u) => Some(u),
        None if login.contains('@') => users::by_email(&state.db, login).await?,
        None => None,
    };
    let Some(user) = user.filter(|u| u.disabled_at.is_none() && u.deleted_at.is_none()) else {
        return Ok(());
    };
    let Some(email) = user.verified_email().map(str::to_owned) else {
        return Ok(());
    };
    // Mail bombing an account from many addresses: past its own limit no mail goes, with the
    // same answer (a 429 here would tell that the account exists).
    let key = format!("user:{}", user.id);
    if state.mailer.is_none()
        || state
            .limiter
            .check(ratelimit::RESET_MAILS, &key)
            .await
            .is_err()
    {
        return Ok(());
    }
    let name = crate::challenge::name(&state.db).await?;
    let mut tx = state.db.begin_write().await?;
    let secret = new_link(&mut tx, user.id, RESET, None, state.now()).await?;
    let body = format!(
        "Hello {},\n\nsomeone (we hope you) asked to reset your password for {name}. To choose a new one, open\n\n{}\n\nThe link works once, for one hour. If you did not ask, ignore this mail: your password stays as it is.\n",
        user.username,
        state.link(&link_path(RESET, &secret))
    );
    let m = Mail {
        to: email,
        subject: format!("{name}: reset your password"),
        body,
        unsubscribe: None,
    };
    mail_queue::queue(state, &mut tx, &m).await?;
    tx.commit().await?;
    state.mail_ready.notify_one();
    Ok(())
}

/// `POST /api/v1/account/password-reset/confirm` body.
#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ResetConfirm {
    /// The secret of the link (the last part of `/reset/{token}`).
    pub token: String,
    pub new_password: String,
}

/// Sets a new password through a reset link (used up); every session and token of the
/// account ends.
///
/// # Errors
/// 404 / 410 for an unknown, used or expired link; 422 for a weak password.
pub async fn reset_password(state: &AppState, confirm: ResetConfirm) -> ApiResult<Ended> {
    let now = state.now();
    let user = match links::get(&state.db, &hash_secret(&confirm.token)).await? {
        Some(l) if l.purpose == RESET => users::by_id(&state.db, l.user_id).await?,
        _ => None,
    }
    .filter(|u| u.disabled_at.is_none() && u.deleted_at.is_none())
    .ok_or_else(|| ApiError::NotFound("this link is not valid".into()))?;
    auth::check_password(&confirm.new_password, &[&user.username])?;
    let hash = auth::hash_password(&state.hashing, confirm.new_password).await?;
    let mut tx = state.db.begin_write().await?;
    take_link(&mut tx, &confirm.token, RESET, now).await?;
    users::set_password(&mut tx, user.id, &hash).await?;
    let ended = Ended {
        sessions_ended: sessions::delete_all(&mut tx, user.id).await?,
        tokens_revoked: tokens::revoke_all(&mut tx, user.id, now).await?,
    };
    tx.commit().await?;
    tracing::info!(user.id = user.id, "password reset through a link");
    Ok(ended)
}

/// A link an organiser made, to hand out when mail is off.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct IssuedLink {
    pub url: String,
    pub expires_at: String,
}

/// `POST /api/v1/users/{id}/links` body.
#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct LinkRequest {
    /// `verify` (the user's address) or `reset` (the password).
    pub purpose: String,
}

/// An organiser makes a verification or reset link for a user (recorded in the audit log,
/// never its secret).
///
/// # Errors
/// 404 for an unknown user; 422 for another purpose, or a verification without an address.
pub async fn organiser_link(
    state: &AppState,
    actor: &crate::audit::Actor,
    user_id: i64,
    purpose: &str,
) -> ApiResult<IssuedLink> {
    let user = users::by_id(&state.db, user_id)
        .await?
        .filter(|u| u.deleted_at.is_none())
        .ok_or_else(|| ApiError::not_found("user"))?;
    let pending = links::pending_email(&state.db, user.id, state.now()).await?;
    let email = match purpose {
        VERIFY => Some(pending.or_else(|| user.email.clone()).ok_or_else(|| {
            ApiError::Unprocessable(format!("{} has no e-mail address to verify", user.username))
        })?),
        RESET => None,
        _ => {
            return Err(ApiError::Unprocessable(
                "purpose must be 'verify' or 'reset'".into(),
            ));
        }
    };
    let now = state.now();
    let mut tx = state.db.begin_write().await?;
    let secret = new_link(&mut tx, user.id, purpose, email.as_deref(), now).await?;
    let verb = if purpose == VERIFY {
        "user.verify_link"
    } else {
        "user.reset_link"
    };
    let action = crate::audit::Action::new(verb, None, user.username.clone());
    crate::audit::record(&mut tx, actor, now, action).await?;
    tx.commit().await?;
    let lifetime = if purpose == VERIFY {
        VERIFY_MS
    } else {
        RESET_MS
    };
    Ok(IssuedLink {
        url: state.link(&link_path(purpose, &secret)),
        expires_at: crate::clock::rfc3339(now + lifetime),
    })
}

/// Which notifications a user wants.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Notifications {
    /// A submission of the team is scored or fails.
    pub results: bool,
    /// A track's submissions close within 24 h.
    pub deadlines: bool,
    /// An announcement.
    pub announcements: bool,
}

/// The caller's account.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct Account {
    pub username: String,
    pub email: Option<String>,
    /// Mail goes only to a verified address.
    pub email_verified: bool,
    /// A new address asked for and not confirmed yet: the account keeps `email` until its
    /// link is opened (24 h).
    pub pending_email: Option<String>,
    pub team: Option<String>,
    /// The caller is their team's captain.
    pub captain: bool,
    pub notifications: Notifications,
    /// Whether this server sends mail (otherwise organisers hand out the links).
    pub mail_enabled: bool,
}

/// The account of `user`.
///
/// # Errors
/// Database errors.
pub async fn account(state: &AppState, user: &UserRow) -> ApiResult<Account> {
    let team = teams::of_user(&state.db, user.id).await?;
    Ok(Account {
        username: user.username.clone(),
        email: user.email.clone(),
        email_verified: user.verified_email().is_some(),
        pending_email: links::pending_email(&state.db, user.id, state.now())
            .await?
            .filter(|p| {
                !user
                    .email
                    .as_deref()
                    .is_some_and(|e| e.eq_ignore_ascii_case(p))
            }),
        captain: team.as_ref().is_some_and(|t| t.captain_id == Some(user.id)),
        team: team.map(|t| t.name),
        notifications: Notifications {
            results: user.notify_results,
            deadlines: user.notify_deadlines,
            announcements: user.notify_announcements,
        },
        mail_enabled: state.mailer.is_some(),
    })
}

/// `PATCH /api/v1/account` body: absent fields stay.
#[derive(Debug, Default, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct AccountPatch {
    /// A new address (it replaces the current one once confirmed by the link mailed to it;
    /// `""` removes the address at once). Needs `current_password`.
    pub email: Option<String>,
    pub notifications: Option<Notifications>,
    /// The account's password, asked for a change of address.
    pub current_password: Option<String>,
}

/// Changes the caller's address or notification choices.
///
/// A change of address asks for the current password (under the login limits), so a stolen
/// session or token cannot move the account to an address its thief reads and then reset
/// the password. The new address does not replace the old one at once: a link is mailed to
/// it, and the account's address changes when the link is opened (`pending_email` until
/// then). The old confirmed address is told, and every other session and token of the
/// account ends. An address that another account uses gets the same answer as a free one
/// (no 409 tells who is registered): the mail to it says that it is in use and nothing
/// changed, and its link could never be opened. `""` removes the address at once.
///
/// # Errors
/// 422 for a bad address or a change without `current_password`, 401 for a wrong one, 429
/// over the limits.
pub async fn update_account(
    state: &AppState,
    user: &UserRow,
    patch: AccountPatch,
    keep: crate::auth::accounts::Keep<'_>,
    client: &str,
) -> ApiResult<Account> {
    let email = match patch.email.as_deref().map(str::trim) {
        Some("") => Some(None),
        Some(e) => Some(Some(check_email(e)?)),
        None => None,
    };
    let current = user.email.as_deref();
    let changes = email
        .as_ref()
        .is_some_and(|e| match (e.as_deref(), current) {
            (Some(a), Some(b)) => !a.eq_ignore_ascii_case(b),
            (None, None) => false,
            _ => true,
        });
    if changes {
        let Some(password) = patch.current_password.filter(|p| !p.is_empty()) else {
            return Err(ApiError::Unprocessable(
                "give the account's current password (current_password) to change its address"
                    .into(),
            ));
        };
        crate::auth::accounts::check_current_password(state, user, password, client).await?;
    }
    if changes && email.as_ref().is_some_and(Option::is_some) {
        // Each change mails a link: not a way to mail strangers at will.
        state
            .limiter
            .check(ratelimit::EMAIL_CHANGE, &format!("user:{}", user.id))
            .await?;
    }
    let now = state.now();
    let mut tx = state.db.begin_write().await?;
    if let Some(email) = email.as_ref().filter(|_| changes) {
        links::end_all(&mut tx, user.id, VERIFY, now).await?;
        match email.as_deref() {
            Some(new) => ask_for_address(state, &mut tx, user, new).await?,
            None => users::set_email(&mut tx, user.id, None, None).await?,
        }
        if let Some(old) = user.verified_email() {
            let name = crate::challenge::name(&state.db).await?;
            let what = email.as_deref().map_or_else(
                || "the address of your account was removed".to_owned(),
                |new| format!("a change of your account's address to {new} was asked for (it takes effect once confirmed from that address)"),
            );
            let m = Mail {
                to: old.to_owned(),
                subject: format!("{name}: your account's address"),
                body: format!(
                    "Hello {},\n\n{what}. Every other session and API token of the account was ended.\n\nIf this was not you, reset your password now and tell the organisers.\n",
                    user.username
                ),
                unsubscribe: None,
            };
            mail_queue::queue(state, &mut tx, &m).await?;
        }
        crate::auth::accounts::end_others(&mut tx, user.id, keep, now).await?;
    }
    if let Some(n) = patch.notifications {
        let key = random_secret("");
        users::set_notifications(
            &mut tx,
            user.id,
            [n.results, n.deadlines, n.announcements],
            Some(&key[..32]),
        )
        .await?;
    }
    tx.commit().await?;
    state.mail_ready.notify_one();
    let fresh = users::by_id(&state.db, user.id)
        .await?
        .ok_or_else(|| ApiError::not_found("user"))?;
    account(state, &fresh).await
}

/// Records `new` as the address `user` asked for (a link that confirms it) and mails it: the
/// link, or, when another account uses the address, a notice that nothing changed (the link
/// is then never sent, and opening it would be refused anyway).
async fn ask_for_address(
    state: &AppState,
    tx: &mut Tx,
    user: &UserRow,
    new: &str,
) -> ApiResult<()> {
    if ensure_unused(tx, new, user.id).await.is_ok() {
        // Stored even with mail off: organisers then hand out its link from /admin/people.
        if state.mailer.is_none() {
            new_link(tx, user.id, VERIFY, Some(new), state.now()).await?;
            return Ok(());
        }
        return send_verification(state, tx, user.id, &user.username, new).await;
    }
    new_link(tx, user.id, VERIFY, Some(new), state.now()).await?;
    let name = crate::challenge::name(&state.db).await?;
    let m = Mail {
        to: new.to_owned(),
        subject: format!("{name}: this address already has an account"),
        body: format!(
            "Hello,\n\nsomeone asked to use this address for an account on {name}, but an account there uses it already, so nothing changed. If that account is yours, sign in to it (or reset its password from the sign-in page). If you did not ask, ignore this mail.\n"
        ),
        unsubscribe: None,
    };
    mail_queue::queue(state, &mut *tx, &m).await?;
    Ok(())
}

/// Refuses an address that another account uses.
///
/// # Errors
/// 409.
pub async fn ensure_unused(tx: &mut Tx, email: &str, user_id: i64) -> ApiResult<()> {
    match users::by_email(&mut *tx, email).await? {
        Some(other) if other.id != user_id => Err(ApiError::Conflict(
            "another account uses this e-mail address".into(),
        )),
        _ => Ok(()),
    }
}

/// Turns off one notification of the user whose unsubscribe links carry `key`; returns
/// their username.
///
/// # Errors
/// 404 for an unknown key or notification.
pub async fn unsubscribe(state: &AppState, key: &str, notice: &str) -> ApiResult<String> {
    let notice =
        crate::notify::notice_by_name(notice).ok_or_else(|| ApiError::not_found("notification"))?;
    let user = users::by_notify_key(&state.db, key)
        .await?
        .ok_or_else(|| ApiError::NotFound("this link is not valid".into()))?;
    let mut choice = [
        user.notify_results,
        user.notify_deadlines,
        user.notify_announcements,
    ];
    choice[match notice {
        users::Notice::Results => 0,
        users::Notice::Deadlines => 1,
        users::Notice::Announcements => 2,
    }] = false;
    users::set_notifications(&state.db, user.id, choice, None).await?;
    Ok(user.username)
}

/// `POST /api/v1/account/delete` body: the password, asked again.
#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct AccountDeletion {
    pub password: String,
}

/// Deletes the caller's account: it leaves its team (the captaincy passes on), every
/// session, token and link ends, and the row is anonymised (`deleted-<id>`, no address or
/// password), so the team's submissions and the audit log keep their references.
///
/// # Errors
/// 401 for a wrong password (under the login limits); 409 for the last organiser.
pub async fn delete_account(
    state: &AppState,
    user: &UserRow,
    password: String,
    client: &str,
) -> ApiResult<()> {
    state.limiter.check(ratelimit::LOGIN_CLIENT, client).await?;
    state
        .limiter
        .check(ratelimit::LOGIN, &format!("{client}:{}", user.username))
        .await?;
    if !auth::verify_password(&state.hashing, password, Some(user.password_hash.clone())).await? {
        return Err(ApiError::Unauthorized("the password is wrong".into()));
    }
    let now = state.now();
    let mut tx = state.db.begin_write().await?;
    if user.is_organiser && users::organiser_count(&mut tx).await? <= 1 {
        return Err(ApiError::Conflict(
            "the last organiser cannot delete their account; make another organiser first".into(),
        ));
    }
    if let Some(team) = teams::of_user(&mut tx, user.id).await? {
        crate::teamwork::leave_in(&mut tx, &team, user.id).await?;
    }
    sessions::delete_all(&mut tx, user.id).await?;
    tokens::revoke_all(&mut tx, user.id, now).await?;
    for purpose in [VERIFY, RESET] {
        links::end_all(&mut tx, user.id, purpose, now).await?;
    }
    users::anonymise(&mut tx, user.id, now).await?;
    tx.commit().await?;
    tracing::info!(user.id = user.id, "account deleted (anonymised)");
    Ok(())
}
