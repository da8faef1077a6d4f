//! Rate limits for login, registration and upload (SPEC 7): a GCRA limiter per key on the
//! app's clock. A limit of N per window allows N at once and then one every window / N. Over
//! the limit a request gets 429 with `Retry-After`.
//!
//! With SQLite (one server process) the limiters are in memory (the governor crate). With
//! PostgreSQL every replica shares them through the `rate_limits` table, with the same GCRA
//! rule in one statement per event; should the database fail, the process falls back to its
//! in-memory limiter for that event.
//!
//! Keys are the client address (the socket peer, or the `X-Forwarded-For` address a
//! `--trusted-proxies` peer reports) plus, for login, the username, and the team for uploads.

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
/// Password-reset requests per client: 10 per hour.
pub const RESET: Limit = Limit {
    max: 10,
    window_ms: 3_600_000,
    what: "password reset requests",
};
/// Reset mails per account: 3 per hour (whoever asks; over it the request still gets the
/// same answer, and no mail goes).
pub const RESET_MAILS: Limit = Limit {
    max: 3,
    window_ms: 3_600_000,
    what: "password reset mails of an account",
};
/// Address changes (each mails a confirmation link) per account: 5 per hour.
pub const EMAIL_CHANGE: Limit = Limit {
    max: 5,
    window_ms: 3_600_000,
    what: "address changes",
};
/// Confirmation mails sent again on the account's request: 3 per hour.
pub const CONFIRM_MAILS: Limit = Limit {
    max: 3,
    window_ms: 3_600_000,
    what: "confirmation mails",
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
    /// The database whose `rate_limits` table holds the shared state (PostgreSQL).
    shared: Option<crate::db::Db>,
    /// When expired shared keys were last deleted, milliseconds.
    swept_at: std::sync::atomic::AtomicI64,
}

/// How often expired shared keys are deleted.
const SWEEP_EVERY_MS: i64 = 3_600_000;

impl RateLimiter {
    /// In-memory limiters on the app's clock.
    pub fn new(clock: SharedClock) -> Self {
        Self {
            clock: AppClock(clock),
            limiters: Mutex::default(),
            shared: None,
            swept_at: std::sync::atomic::AtomicI64::new(0),
        }
    }

    /// Limiters shared through `db`'s `rate_limits` table, on the app's clock.
    pub fn shared(clock: SharedClock, db: crate::db::Db) -> Self {
        Self {
            shared: Some(db),
            ..Self::new(clock)
        }
    }

    fn period_ms(limit: Limit) -> i64 {
        (limit.window_ms / i64::from(limit.max.max(1))).max(1)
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
            let period = Duration::from_millis(u64::try_from(Self::period_ms(limit)).unwrap_or(1));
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
    pub async fn check(&self, limit: Limit, key: &str) -> Result<(), ApiError> {
        if let Some(db) = &self.shared {
            match self.check_shared(db, limit, key).await {
                Ok(None) => return Ok(()),
                Ok(Some(wait_ms)) => return Err(Self::refused(limit, wait_ms)),
                Err(e) => {
                    tracing::warn!(error = %e, "shared rate limit unavailable; limiting in this process");
                }
            }
        }
        self.check_local(limit, key)
    }

    /// `None` when allowed, else the milliseconds to wait.
    async fn check_shared(
        &self,
        db: &crate::db::Db,
        limit: Limit,
        key: &str,
    ) -> Result<Option<i64>, sqlx::Error> {
        use crate::db::rate_limits;
        let now = self.clock.0.now_ms();
        let last = self.swept_at.load(std::sync::atomic::Ordering::Relaxed);
        if now - last > SWEEP_EVERY_MS
            && self
                .swept_at
                .compare_exchange(
                    last,
                    now,
                    std::sync::atomic::Ordering::Relaxed,
                    std::sync::atomic::Ordering::Relaxed,
                )
                .is_ok()
        {
            rate_limits::forget_before(db, now).await?;
        }
        let key = format!("{}|{key}", limit.what);
        let period = Self::period_ms(limit);
        if rate_limits::take(db, &key, now, period, limit.window_ms).await? {
            return Ok(None);
        }
        let tat = rate_limits::arrival(db, &key).await?.unwrap_or(now);
        Ok(Some((tat + period - now - limit.window_ms).max(1)))
    }

    fn check_local(&self, limit: Limit, key: &str) -> Result<(), ApiError> {
        let keyed = self.limiter(limit);
        if keyed.len() > 100_000 {
            keyed.retain_recent();
        }
        let Err(not_until) = keyed.check_key(&key.to_owned()) else {
            return Ok(());
        };
        let wait = not_until.wait_time_from(governor::clock::Clock::now(&self.clock));
        Err(Self::refused(
            limit,
            i64::try_from(wait.as_millis()).unwrap_or(i64::MAX),
        ))
    }

    fn refused(limit: Limit, wait_ms: i64) -> ApiError {
        let retry = u64::try_from(wait_ms).unwrap_or(0).div_ceil(1000).max(1);
        ApiError::TooManyRequests {
            message: format!("too many {}; try again in {retry} s", limit.what),
            retry_after_s: Some(retry),
        }
    }
}

/// The client's address as a key: the socket peer, or, when the peer is one of the
/// `trusted` proxies, the address its `X-Forwarded-For` names: the right-most address of the
/// header that is not itself a trusted proxy (entries further left were written by the
/// client and prove nothing). A header from any other peer is ignored.
pub fn client_key(parts: &axum::http::request::Parts, trusted: &[ipnet::IpNet]) -> String {
    let Some(peer) = parts
        .extensions
        .get::<axum::extract::ConnectInfo<std::net::SocketAddr>>()
        .map(|c| c.0.ip())
    else {
        return "unknown".to_owned();
    };
    let is_trusted = |ip: &std::net::IpAddr| trusted.iter().any(|n| n.contains(ip));
    if !is_trusted(&peer) {
        return peer.to_string();
    }
    let mut client = peer;
    let hops = parts
        .headers
        .get_all("x-forwarded-for")
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .map(str::trim)
        .collect::<Vec<_>>();
    for hop in hops.iter().rev() {
        let Ok(ip) = hop.parse::<std::net::IpAddr>() else {
            // A malformed entry: nothing left of it can be believed.
            break;
        };
        client = ip;
        if !is_trusted(&ip) {
            break;
        }
    }
    client.to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(peer: &str, forwarded: &[&str], trusted: &[&str]) -> String {
        let mut req = axum::http::Request::builder();
        for f in forwarded {
            req = req.header("x-forwarded-for", *f);
        }
        let (mut parts, ()) = req.body(()).expect("request").into_parts();
        parts.extensions.insert(axum::extract::ConnectInfo(
            format!("{peer}:40000")
                .parse::<std::net::SocketAddr>()
                .expect("addr"),
        ));
        let trusted: Vec<_> = trusted
            .iter()
            .map(|t| crate::config::parse_cidr(t).expect("cidr"))
            .collect();
        client_key(&parts, &trusted)
    }

    #[test]
    fn forwarded_addresses_count_only_from_trusted_proxies_and_only_the_hops_they_vouch_for() {
        // No trusted proxy: the header is anyone's to write.
        assert_eq!(key("203.0.113.9", &["198.51.100.1"], &[]), "203.0.113.9");
        // From an untrusted peer, even with proxies configured.
        assert_eq!(
            key("203.0.113.9", &["198.51.100.1"], &["10.0.0.0/8"]),
            "203.0.113.9"
        );
        // Behind the balancer: the address it saw.
        assert_eq!(
            key("10.0.0.2", &["198.51.100.1"], &["10.0.0.0/8"]),
            "198.51.100.1"
        );
        // A client that sends its own header gets it prefixed, not believed.
        assert_eq!(
            key("10.0.0.2", &["1.2.3.4, 198.51.100.1"], &["10.0.0.0/8"]),
            "198.51.100.1"
        );
        // Two proxies of ours: the right-most address that is not one of them.
        assert_eq!(
            key("10.0.0.2", &["198.51.100.1", "10.0.0.7"], &["10.0.0.0/8"]),
            "198.51.100.1"
        );
        // Garbage stops the walk at the last address vouched for.
        assert_eq!(
            key("10.0.0.2", &["nonsense, 10.0.0.7"], &["10.0.0.0/8"]),
            "10.0.0.7"
        );
        // No header from a trusted peer: the peer.
        assert_eq!(key("10.0.0.2", &[], &["10.0.0.0/8"]), "10.0.0.2");
    }

    #[tokio::test]
    async fn the_shared_limiter_allows_the_burst_then_one_per_period_like_the_local_one() {
        let dir = tempfile::tempdir().expect("dir");
        let db = crate::db::Db::open(
            &dir.path().join("r.db"),
            Duration::from_secs(5),
            Duration::from_secs(60),
        )
        .await
        .expect("db");
        let clock = crate::clock::ManualClock::at(1_000_000);
        let shared = RateLimiter::shared(clock.clone(), db);
        let local = RateLimiter::new(clock.clone());
        let limit = Limit {
            max: 3,
            window_ms: 3_000,
            what: "tries",
        };
        for limiter in [&shared, &local] {
            for _ in 0..3 {
                limiter.check(limit, "k").await.expect("within the burst");
            }
            let Err(ApiError::TooManyRequests { retry_after_s, .. }) =
                limiter.check(limit, "k").await
            else {
                panic!("the 4th is refused");
            };
            assert_eq!(retry_after_s, Some(1));
            limiter
                .check(limit, "other")
                .await
                .expect("another key is apart");
        }
        clock.advance(1_000);
        for limiter in [&shared, &local] {
            limiter
                .check(limit, "k")
                .await
                .expect("one more after a period");
            assert!(limiter.check(limit, "k").await.is_err());
        }
    }
}
