//! The outbox of mail (see `mail`): queuing a mail in the transaction of what caused it, and
//! the sender of each `serve` process.

use std::time::Duration;

use crate::db::{Ex, outbox};
use crate::mail::Mail;
use crate::state::AppState;

/// Most mails one pass of the sender takes.
const BATCH: i64 = 50;
/// Attempts before a mail is given up.
const MAX_ATTEMPTS: i64 = 8;
/// How long a claimed mail is left to its sender before another may take it, ms.
const CLAIM_MS: i64 = 120_000;
/// How often the sender looks for due mail without being woken.
const POLL: Duration = Duration::from_secs(5);

/// Queues `mail` in the transaction `ex` when mail is on; false when it is off.
///
/// # Errors
/// Database errors.
pub async fn queue(
    state: &AppState,
    ex: impl Into<Ex<'_>>,
    mail: &Mail,
) -> Result<bool, sqlx::Error> {
    if state.mailer.is_none() {
        return Ok(false);
    }
    outbox::insert(
        ex,
        &mail.to,
        &mail.subject,
        &mail.body,
        mail.unsubscribe.as_deref(),
        state.now(),
    )
    .await?;
    Ok(true)
}

/// Sends what is due; returns how many mails the SMTP server took.
///
/// # Errors
/// Database errors (a failed send is recorded on its row and retried later).
pub async fn send_due(state: &AppState) -> Result<usize, sqlx::Error> {
    let Some(mailer) = state.mailer.as_ref() else {
        return Ok(0);
    };
    let now = state.now();
    let mut sent = 0;
    for row in outbox::due(&state.db, now, BATCH).await? {
        if !outbox::claim(&state.db, row.id, now, now + CLAIM_MS).await? {
            continue;
        }
        match mailer.send(&row).await {
            Ok(()) => {
                outbox::sent(&state.db, row.id, state.now()).await?;
                sent += 1;
            }
            Err(e) => {
                let attempts = row.attempts + 1;
                let retry = (attempts < MAX_ATTEMPTS)
                    .then(|| state.now() + 30_000 * (1_i64 << (attempts - 1).min(10)));
                tracing::warn!(mail.id = row.id, attempts, error = %e, gave_up = retry.is_none(), "mail not sent");
                outbox::failed(&state.db, row.id, &e, retry).await?;
            }
        }
    }
    Ok(sent)
}

/// The sender: sends due mail when woken (a mail was queued) or every few seconds, until
/// `cancel`.
pub async fn run(state: AppState, cancel: tokio_util::sync::CancellationToken) {
    loop {
        if let Err(e) = send_due(&state).await {
            tracing::warn!(error = %e, "mail sender: database error");
        }
        tokio::select! {
            () = cancel.cancelled() => break,
            () = state.mail_ready.notified() => {}
            () = tokio::time::sleep(POLL) => {}
        }
    }
}
