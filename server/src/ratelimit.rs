//! Rate limits for login, registration and upload (SPEC 7): a GCRA limiter per key (the
//! governor crate), in memory, on the app's clock. A limit of N per window allows N at once and
//! then one every window / N. Over the limit a request gets 429 with `Retry-After`.
//! Keys are the client address (the socket peer; `X-Forwarded-For` is not trusted) plus,
//! for login, the username, and the team for uploads.

use std::collections::HashMap;
use std::num::NonZeroU32;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use governor::Quota;
use governor::state::keyed::HashMapStateStore;

use crate::clock::SharedClock;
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
/// Logins per client, whatever the usernames: 60 per 5 minutes (three users' worth behind one
/// address), so that varying the name does not multiply a guesser's attempts.
pub const LOGIN_CLIENT: Limit = Limit {
    max: 60,
    window_ms: 5 * 60_000,
    what: "login attempts from your address",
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

/// The app's clock as governor's: milliseconds since the epoch, so tests move time.
#[derive(Debug, Clone)]
struct AppClock(SharedClock);

impl governor::clock::Clock for AppClock {
    type Instant = Duration;
    fn now(&self) -> Duration {
        Duration::from_millis(u64::try_from(self.0.now_ms()).unwrap_or(0))
    }
}

type Keyed = governor::RateLimiter<
    String,
    HashMapStateStore<String>,
    AppClock,
    governor::middleware::NoOpMiddleware<Duration>,
>;

/// Keyed GCRA limiters (the governor crate), one per [`Limit`], created at first use.
#[derive(Debug)]
pub struct RateLimiter {
    clock: AppClock,
    limiters: Mutex<HashMap<&'static str, Arc<Keyed>>>,
}

impl RateLimiter {
    /// Limiters on the app's clock.
    pub fn new(clock: SharedClock) -> Self {
        Self {
            clock: AppClock(clock),
            limiters: Mutex::default(),
        }
    }

    fn limiter(&self, limit: Limit) -> Arc<Keyed> {
        let mut map = self
            .limiters
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        let keyed = map.entry(limit.what).or_insert_with(|| {
            // `max` at once, then one more every window / max: "at most `max` per window"
            // as a steady rate (GCRA) rather than a window that refills all at once.
            let max = NonZeroU32::new(limit.max.max(1)).unwrap_or(NonZeroU32::MIN);
            let period = Duration::from_millis(
                u64::try_from(limit.window_ms / i64::from(max.get()))
                    .unwrap_or(1)
                    .max(1),
            );
            let quota = Quota::with_period(period)
                .unwrap_or_else(|| Quota::per_second(max))
                .allow_burst(max);
            Arc::new(governor::RateLimiter::hashmap_with_clock(
                quota,
                self.clock.clone(),
            ))
        });
        Arc::clone(keyed)
    }

    /// Counts one event for `key` under `limit`.
    ///
    /// # Errors
    /// 429 with the whole seconds until the next event is allowed.
    pub fn check(&self, limit: Limit, key: &str) -> Result<(), ApiError> {
        let keyed = self.limiter(limit);
        if keyed.len() > 100_000 {
            keyed.retain_recent();
        }
        let Err(not_until) = keyed.check_key(&key.to_owned()) else {
            return Ok(());
        };
        let wait = not_until.wait_time_from(governor::clock::Clock::now(&self.clock));
        let retry = wait.as_millis().div_ceil(1000).max(1);
        Err(ApiError::TooManyRequests {
            message: format!("too many {}; try again in {retry} s", limit.what),
            retry_after_s: Some(u64::try_from(retry).unwrap_or(1)),
        })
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
