//! Notifications by mail, each opted into per user (`notify_results`, `notify_deadlines`,
//! `notify_announcements`): a team's submission scored or failed (its first scoring only, not
//! the organisers' rescores), a public track's submissions closing within 24 h (once per
//! deadline), an announcement (of the challenge or a public track). Only verified addresses
//! get mail. Each mail links to its page and to the page that turns the notification off.
//!
//! Mails carry no results: they say that a submission is scored and link to its page, so a
//! mailbox never holds more than the team sees there.

use crate::db::tracks::TrackRow;
use crate::db::users::{self, Notice};
use crate::db::{Tx, outbox};
use crate::error::ApiResult;
use crate::mail::Mail;
use crate::mail_queue;
use crate::state::AppState;

/// The path of the page that turns off `notice` for the user with `key`.
pub fn unsubscribe_path(key: &str, notice: Notice) -> String {
    format!("/unsubscribe/{key}/{}", notice_name(notice))
}

/// `results`, `deadlines` or `announcements`.
pub fn notice_name(notice: Notice) -> &'static str {
    match notice {
        Notice::Results => "results",
        Notice::Deadlines => "deadlines",
        Notice::Announcements => "announcements",
    }
}

/// The notice called `name`.
pub fn notice_by_name(name: &str) -> Option<Notice> {
    match name {
        "results" => Some(Notice::Results),
        "deadlines" => Some(Notice::Deadlines),
        "announcements" => Some(Notice::Announcements),
        _ => None,
    }
}

/// Queues `subject` / `body` (to which the two links are added) for every subscriber of
/// `notice` (the members of `team` only, when given). Returns how many mails were queued.
async fn send_to_subscribers(
    state: &AppState,
    tx: &mut Tx,
    notice: Notice,
    team: Option<i64>,
    subject: &str,
    body: &str,
    page: &str,
) -> ApiResult<usize> {
    if state.mailer.is_none() {
        return Ok(0);
    }
    let subscribers = users::subscribers(&mut *tx, notice, team).await?;
    for (to, key) in &subscribers {
        let off = state.link(&unsubscribe_path(key, notice));
        let text = format!(
            "{body}\n\n{}\n\n--\nYou get this mail because you asked for {} notifications. To stop them: {off}\n",
            state.link(page),
            notice_name(notice)
        );
        let m = Mail {
            to: to.clone(),
            subject: subject.to_owned(),
            body: text,
            unsubscribe: Some(off),
        };
        mail_queue::queue(state, &mut *tx, &m).await?;
    }
    Ok(subscribers.len())
}

/// A submission's scoring was stored (inside its transaction): its team's subscribers hear
/// of its first one.
///
/// # Errors
/// Database errors.
pub async fn scored(
    state: &AppState,
    tx: &mut Tx,
    submission: &crate::db::submissions::SubmissionRow,
    track: &TrackRow,
    failed: bool,
) -> ApiResult<()> {
    if state.mailer.is_none()
        || crate::db::results::scoring_count(&mut *tx, &submission.id).await? != 1
    {
        return Ok(());
    }
    let short = &submission.id[..submission.id.len().min(8)];
    let (subject, what) = if failed {
        (
            format!("Submission {short} on {} failed", track.name),
            "could not be scored; its page says why",
        )
    } else {
        (
            format!("Submission {short} on {} is scored", track.name),
            "is scored; its results are on its page",
        )
    };
    let method = submission.metadata.method.as_str();
    let body = format!(
        "Your team's submission {short} ({method}) on the track {} {what}:",
        track.name
    );
    send_to_subscribers(
        state,
        tx,
        Notice::Results,
        Some(submission.team_id),
        &subject,
        &body,
        &format!("/submissions/{}", submission.id),
    )
    .await?;
    Ok(())
}

/// An announcement was made (inside its transaction): the subscribers hear of it, unless it
/// belongs to a track the public cannot see.
///
/// # Errors
/// Database errors.
pub async fn announced(
    state: &AppState,
    tx: &mut Tx,
    track: Option<&TrackRow>,
    title: &str,
    body: &str,
) -> ApiResult<()> {
    if track.is_some_and(|t| t.visibility != crate::domain::Visibility::Public) {
        return Ok(());
    }
    let page = track.map_or_else(|| "/".to_owned(), |t| format!("/tracks/{}", t.slug));
    let subject = match track {
        Some(t) => format!("{}: {title}", t.name),
        None => title.to_owned(),
    };
    send_to_subscribers(
        state,
        tx,
        Notice::Announcements,
        None,
        &subject,
        body,
        &page,
    )
    .await?;
    Ok(())
}

/// How far ahead of a close the reminder goes, ms.
pub const DEADLINE_AHEAD_MS: i64 = 24 * 3_600_000;

/// Queues the reminders of the public tracks closing within 24 h that have not had theirs
/// (each deadline once, whichever server gets there first). Returns how many tracks.
///
/// # Errors
/// Database errors.
pub async fn deadline_reminders(state: &AppState) -> ApiResult<usize> {
    if state.mailer.is_none() {
        return Ok(0);
    }
    let now = state.now();
    let mut reminded = 0;
    for track in crate::db::tracks::list(&state.db, false).await? {
        let Some(closes) = track.closes_at else {
            continue;
        };
        if track.archived || closes <= now || closes - now > DEADLINE_AHEAD_MS {
            continue;
        }
        let mut tx = state.db.begin_write().await?;
        if !outbox::deadline_noticed(&mut tx, track.id, closes, now).await? {
            continue;
        }
        let hours = (closes - now + 1_800_000) / 3_600_000;
        let body = format!(
            "Submissions to the track {} close at {} (in about {hours} h).",
            track.name,
            crate::clock::rfc3339(closes)
        );
        send_to_subscribers(
            state,
            &mut tx,
            Notice::Deadlines,
            None,
            &format!("{} closes in about {hours} h", track.name),
            &body,
            &format!("/tracks/{}", track.slug),
        )
        .await?;
        tx.commit().await?;
        state.mail_ready.notify_one();
        reminded += 1;
    }
    Ok(reminded)
}

/// The reminder loop of a `serve` process with mail on: every minute, until `cancel`.
pub async fn run(state: AppState, cancel: tokio_util::sync::CancellationToken) {
    loop {
        if let Err(e) = deadline_reminders(&state).await {
            tracing::warn!(error = %e, "deadline reminders: database error");
        }
        tokio::select! {
            () = cancel.cancelled() => break,
            () = tokio::time::sleep(std::time::Duration::from_secs(60)) => {}
        }
    }
}
