//! E-mail: the SMTP transport (lettre). The outbox and its sender are `mail_queue`.
//!
//! A mail is queued in `mail_outbox` inside the transaction of what caused it, so a mail is
//! neither lost when the SMTP server is down nor sent for a change that rolled back. The
//! sender of each `serve` process sends what is due, claiming each row first (two replicas
//! never send the same mail), retries with a growing pause (30 s, 1 min, ... up to 8
//! attempts) and clears a mail's body once the server has taken it (a reset link does not
//! stay in the database).
//!
//! Without `--smtp-url` mail is off: nothing is queued, the log says so at start-up, and the
//! links that mail would carry (verification, password reset) are made by organisers on the
//! people page and handed out by them.

use std::time::Duration;

use lettre::message::header::{ContentType, HeaderName, HeaderValue};
use lettre::message::{Mailbox, Message};
use lettre::{AsyncSmtpTransport, AsyncTransport, Tokio1Executor};

use crate::db::outbox;

/// The configured SMTP server and sender address.
#[derive(Clone)]
pub struct Mailer {
    transport: AsyncSmtpTransport<Tokio1Executor>,
    from: Mailbox,
    /// The server, for the log (no credentials).
    server: String,
}

impl std::fmt::Debug for Mailer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Mailer")
            .field("server", &self.server)
            .field("from", &self.from.to_string())
            .finish_non_exhaustive()
    }
}

/// lettre's connection URL for ours: `smtp://` asks for STARTTLS unless `?tls=` says
/// otherwise (`tls=none` for a local relay without TLS, as in the tests), `smtps://` is TLS
/// from the start.
///
/// # Errors
/// A message saying what is expected.
pub fn transport_url(url: &str) -> Result<String, String> {
    let bad = || {
        "the SMTP URL must be smtp://[user:pass@]host[:port] (STARTTLS; ?tls=none for a local server without TLS) or smtps://[user:pass@]host[:port] (TLS)".to_owned()
    };
    let (scheme, _) = url.split_once("://").ok_or_else(bad)?;
    if scheme != "smtp" && scheme != "smtps" {
        return Err(bad());
    }
    let (base, query) = url.split_once('?').unwrap_or((url, ""));
    match (scheme, query) {
        ("smtp", "") => Ok(format!("{base}?tls=required")),
        ("smtp", "tls=none") => Ok(base.to_owned()),
        ("smtp", "tls=required" | "tls=opportunistic") | ("smtps", "") => Ok(url.to_owned()),
        _ => Err(bad()),
    }
}

impl Mailer {
    /// The mailer of `--smtp-url` / `--mail-from`; `None` when no SMTP URL is set.
    ///
    /// # Errors
    /// A bad URL or address, or an SMTP URL without a sender address.
    pub fn from_config(
        smtp_url: Option<&str>,
        mail_from: Option<&str>,
    ) -> Result<Option<Self>, String> {
        let Some(url) = smtp_url.filter(|u| !u.is_empty()) else {
            return Ok(None);
        };
        let from = mail_from
            .filter(|f| !f.is_empty())
            .ok_or("--smtp-url needs --mail-from (the sender address, e.g. 'Challenge <board@example.org>')")?
            .parse::<Mailbox>()
            .map_err(|e| format!("--mail-from is not an address: {e}"))?;
        let transport = AsyncSmtpTransport::<Tokio1Executor>::from_url(&transport_url(url)?)
            .map_err(|e| format!("--smtp-url: {e}"))?
            .timeout(Some(Duration::from_secs(20)))
            .build();
        let server = url
            .split_once("://")
            .map(|(s, rest)| {
                let host = rest.rsplit_once('@').map_or(rest, |(_, h)| h);
                format!("{s}://{}", host.split('?').next().unwrap_or(host))
            })
            .unwrap_or_default();
        Ok(Some(Self {
            transport,
            from,
            server,
        }))
    }

    /// Where mail goes, for the log (no credentials).
    pub fn server(&self) -> &str {
        &self.server
    }

    /// Hands one mail of the outbox to the SMTP server.
    ///
    /// # Errors
    /// What the server or the address refuses, as text.
    pub async fn send(&self, row: &outbox::MailRow) -> Result<(), String> {
        let to = row
            .recipient
            .parse::<Mailbox>()
            .map_err(|e| format!("recipient: {e}"))?;
        let mut message = Message::builder()
            .from(self.from.clone())
            .to(to)
            .subject(row.subject.clone())
            .header(ContentType::TEXT_PLAIN)
            .body(row.body.clone())
            .map_err(|e| e.to_string())?;
        if let Some(link) = &row.unsubscribe {
            let headers = message.headers_mut();
            headers.insert_raw(HeaderValue::new(
                HeaderName::new_from_ascii_str("List-Unsubscribe"),
                format!("<{link}>"),
            ));
        }
        self.transport
            .send(message)
            .await
            .map(|_| ())
            .map_err(|e| e.to_string())
    }
}

/// A mail to queue.
#[derive(Debug, Clone)]
pub struct Mail {
    pub to: String,
    pub subject: String,
    pub body: String,
    /// The one-click unsubscribe link of a notification.
    pub unsubscribe: Option<String>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn smtp_urls_ask_for_starttls_unless_told_and_anything_else_is_refused() {
        assert_eq!(
            transport_url("smtp://u:p@mail.example.org:587").as_deref(),
            Ok("smtp://u:p@mail.example.org:587?tls=required")
        );
        assert_eq!(
            transport_url("smtp://127.0.0.1:2525?tls=none").as_deref(),
            Ok("smtp://127.0.0.1:2525")
        );
        assert_eq!(
            transport_url("smtps://mail.example.org").as_deref(),
            Ok("smtps://mail.example.org")
        );
        for bad in [
            "http://x",
            "mail.example.org",
            "smtp://x?tls=maybe",
            "smtps://x?tls=none",
        ] {
            assert!(transport_url(bad).is_err(), "{bad}");
        }
        let m = Mailer::from_config(
            Some("smtp://u:secret@mail.example.org"),
            Some("Board <b@example.org>"),
        )
        .expect("valid")
        .expect("on");
        assert_eq!(m.server(), "smtp://mail.example.org");
        assert!(Mailer::from_config(Some("smtp://x"), None).is_err());
        assert!(Mailer::from_config(None, None).expect("off").is_none());
    }
}
