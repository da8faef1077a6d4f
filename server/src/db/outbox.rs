//! The outbox of mail to send, and the deadline reminders already queued.

use crate::db::Ex;

/// A mail waiting for the SMTP server.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct MailRow {
    pub id: i64,
    pub recipient: String,
    pub subject: String,
    pub body: String,
    /// The one-click unsubscribe link (notifications).
    pub unsubscribe: Option<String>,
    pub attempts: i64,
}

/// Queues a mail.
pub async fn insert(
    ex: impl Into<Ex<'_>>,
    recipient: &str,
    subject: &str,
    body: &str,
    unsubscribe: Option<&str>,
    now: i64,
) -> Result<(), sqlx::Error> {
    dual!(ex, sqlx::query("INSERT INTO mail_outbox (recipient, subject, body, unsubscribe, created_at, next_attempt_at) VALUES ($1, $2, $3, $4, $5, $5)")
        .bind(recipient)
        .bind(subject)
        .bind(body)
        .bind(unsubscribe)
        .bind(now), execute)?;
    Ok(())
}

/// Unsent mail due at `now`, oldest first, at most `limit`.
pub async fn due(ex: impl Into<Ex<'_>>, now: i64, limit: i64) -> Result<Vec<MailRow>, sqlx::Error> {
    dual!(ex, sqlx::query_as("SELECT id, recipient, subject, body, unsubscribe, attempts FROM mail_outbox WHERE sent_at IS NULL AND next_attempt_at <= $1 ORDER BY id LIMIT $2")
        .bind(now)
        .bind(limit), fetch_all)
}

/// Claims a due mail until `until` (another server's sender then leaves it); false when
/// someone else claimed it first.
pub async fn claim(
    ex: impl Into<Ex<'_>>,
    id: i64,
    now: i64,
    until: i64,
) -> Result<bool, sqlx::Error> {
    let n = dual!(ex, sqlx::query("UPDATE mail_outbox SET next_attempt_at = $1, attempts = attempts + 1 WHERE id = $2 AND sent_at IS NULL AND next_attempt_at <= $3")
        .bind(until)
        .bind(id)
        .bind(now), execute)?;
    Ok(n > 0)
}

/// The SMTP server took the mail: its body (which may hold a link) is cleared.
pub async fn sent(ex: impl Into<Ex<'_>>, id: i64, now: i64) -> Result<(), sqlx::Error> {
    dual!(
        ex,
        sqlx::query(
            "UPDATE mail_outbox SET sent_at = $1, body = '', last_error = NULL WHERE id = $2"
        )
        .bind(now)
        .bind(id),
        execute
    )?;
    Ok(())
}

/// A failed attempt: tried again at `retry_at`, or given up (`retry_at` `None`, body cleared).
pub async fn failed(
    ex: impl Into<Ex<'_>>,
    id: i64,
    error: &str,
    retry_at: Option<i64>,
) -> Result<(), sqlx::Error> {
    match retry_at {
        Some(at) => dual!(
            ex,
            sqlx::query(
                "UPDATE mail_outbox SET next_attempt_at = $1, last_error = $2 WHERE id = $3"
            )
            .bind(at)
            .bind(error)
            .bind(id),
            execute
        )?,
        None => dual!(
            ex,
            sqlx::query(
                "UPDATE mail_outbox SET sent_at = -1, body = '', last_error = $1 WHERE id = $2"
            )
            .bind(error)
            .bind(id),
            execute
        )?,
    };
    Ok(())
}

/// Records that the reminder of a track's deadline is queued; false when it already was.
pub async fn deadline_noticed(
    ex: impl Into<Ex<'_>>,
    track_id: i64,
    closes_at: i64,
    now: i64,
) -> Result<bool, sqlx::Error> {
    let n = dual!(ex, sqlx::query("INSERT INTO deadline_notices (track_id, closes_at, sent_at) VALUES ($1, $2, $3) ON CONFLICT DO NOTHING")
        .bind(track_id)
        .bind(closes_at)
        .bind(now), execute)?;
    Ok(n > 0)
}
