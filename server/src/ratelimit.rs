//! Rate limits for login, registration and upload (SPEC 7): a fixed-window counter per key,
//! in memory, on the app's clock. Over the limit a request gets 429 with `Retry-After`.
//! Keys are the client address (the socket peer; `X-Forwarded-For` is not trusted) plus,
//! for login, the username, and the team for uploads.

use std::collections::HashMap;
use std::sync::Mutex;

use crate::error::ApiError;

/// One limit: at most `max` events per `window_ms`.
#[derive(Debug, Clone, Copy)]
pub struct Limit {
    pub max: u32,
    pub window_ms: i64,
    pub what: &'static str,
}

/// Logins per client and username: 20 per 5 minutes.
pub const LOGIN: Limit = Limit {
    max: 20,
    window_ms: 5 * 60_000,
    what: "login attempts",
};
/// Registrations per client: 10 per hour.
pub const REGISTER: Limit = Limit {
    max: 10,
    window_ms: 3_600_000,
    what: "registrations",
};
/// Uploads per team: 20 per minute.
pub const UPLOAD: Limit = Limit {
    max: 20,
    window_ms: 60_000,
    what: "uploads",
};

/// The counters.
#[derive(Debug, Default)]
pub struct RateLimiter {
    windows: Mutex<HashMap<String, (i64, u32)>>,
}

impl RateLimiter {
    /// Counts one event for `key` under `limit` at `now`.
    ///
    /// # Errors
    /// 429 with the seconds until the window ends.
    pub fn check(&self, limit: Limit, key: &str, now: i64) -> Result<(), ApiError> {
        let mut map = self
            .windows
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        if map.len() > 100_000 {
            map.retain(|_, (start, _)| now - *start < limit.window_ms.max(3_600_000));
        }
        let slot = map
            .entry(format!("{}:{key}", limit.what))
            .or_insert((now, 0));
        if now - slot.0 >= limit.window_ms {
            *slot = (now, 0);
        }
        if slot.1 >= limit.max {
            // Whole seconds until the window ends, rounded up.
            let retry = (slot.0 + limit.window_ms - now + 999).div_euclid(1000);
            return Err(ApiError::TooManyRequests {
                message: format!("too many {}; try again in {retry} s", limit.what),
                retry_after_s: Some(u64::try_from(retry).unwrap_or(1)),
            });
        }
        slot.1 += 1;
        Ok(())
    }
}

/// The client's address as a key: the socket peer when known.
pub fn client_key(parts: &axum::http::Extensions) -> String {
    parts
        .get::<axum::extract::ConnectInfo<std::net::SocketAddr>>()
        .map_or_else(|| "unknown".to_owned(), |c| c.0.ip().to_string())
}

/// The client's address (see [`client_key`]), as an extractor that never fails.
#[derive(Debug, Clone)]
pub struct ClientAddr(pub String);

impl<S: Send + Sync> axum::extract::FromRequestParts<S> for ClientAddr {
    type Rejection = std::convert::Infallible;

    async fn from_request_parts(
        parts: &mut axum::http::request::Parts,
        _: &S,
    ) -> Result<Self, Self::Rejection> {
        Ok(Self(client_key(&parts.extensions)))
    }
}
