//! Time, injected wherever leases, quotas or deadlines are decided, so tests do not sleep.

use std::fmt::Debug;
use std::sync::Arc;
use std::sync::atomic::{AtomicI64, Ordering};

/// A source of the current time in milliseconds since the Unix epoch (UTC).
pub trait Clock: Send + Sync + Debug {
    fn now_ms(&self) -> i64;

    /// True for the real clock: where several machines share a PostgreSQL, the queue then
    /// measures leases on the database's clock instead (an injected clock is kept as is).
    fn is_system(&self) -> bool {
        false
    }
}

/// The shared clock of the app.
pub type SharedClock = Arc<dyn Clock>;

/// The system clock.
#[derive(Debug, Default, Clone, Copy)]
pub struct SystemClock;

impl Clock for SystemClock {
    fn now_ms(&self) -> i64 {
        chrono::Utc::now().timestamp_millis()
    }

    fn is_system(&self) -> bool {
        true
    }
}

/// A clock that moves only when told to (tests).
#[derive(Debug, Default)]
pub struct ManualClock(AtomicI64);

impl ManualClock {
    /// A clock at `ms`.
    pub fn at(ms: i64) -> Arc<Self> {
        Arc::new(Self(AtomicI64::new(ms)))
    }

    /// Moves the clock forward by `ms`.
    pub fn advance(&self, ms: i64) {
        self.0.fetch_add(ms, Ordering::SeqCst);
    }

    /// Sets the clock.
    pub fn set(&self, ms: i64) {
        self.0.store(ms, Ordering::SeqCst);
    }
}

impl Clock for ManualClock {
    fn now_ms(&self) -> i64 {
        self.0.load(Ordering::SeqCst)
    }
}

/// Milliseconds to an RFC 3339 UTC string (`2023-10-02T12:00:00.000Z`).
pub fn rfc3339(ms: i64) -> String {
    chrono::DateTime::from_timestamp_millis(ms).map_or_else(
        || ms.to_string(),
        |t| t.to_rfc3339_opts(chrono::SecondsFormat::Millis, true),
    )
}

/// Milliseconds as people read a deadline: `2026-03-01 12:00 UTC` (seconds only when not
/// zero).
pub fn human_utc(ms: i64) -> String {
    chrono::DateTime::from_timestamp_millis(ms).map_or_else(
        || ms.to_string(),
        |t| {
            if chrono::Timelike::second(&t) == 0 {
                t.format("%Y-%m-%d %H:%M UTC").to_string()
            } else {
                t.format("%Y-%m-%d %H:%M:%S UTC").to_string()
            }
        },
    )
}

/// How far `ms` is from `now`, as people say it: `in 3 days`, `5 minutes ago`, `in 2 hours`
/// (whole units, rounded down; under a minute: `in less than a minute` / `just now`).
pub fn relative(ms: i64, now: i64) -> String {
    let d = ms - now;
    let a = d.unsigned_abs() / 1000;
    let (n, unit) = match a {
        0..60 => {
            return if d > 0 {
                "in less than a minute".to_owned()
            } else {
                "just now".to_owned()
            };
        }
        60..3600 => (a / 60, "minute"),
        3600..172_800 => (a / 3600, "hour"),
        _ => (a / 86_400, "day"),
    };
    let s = if n == 1 { "" } else { "s" };
    if d > 0 {
        format!("in {n} {unit}{s}")
    } else {
        format!("{n} {unit}{s} ago")
    }
}

/// A countdown of `ms` milliseconds: `3 d 04:05:06` (days only when there are any). The
/// track page's script keeps it running in the same form.
pub fn countdown(ms: i64) -> String {
    let s = ms.max(0) / 1000;
    let (d, h, m, sec) = (s / 86_400, s / 3600 % 24, s / 60 % 60, s % 60);
    if d > 0 {
        format!("{d} d {h:02}:{m:02}:{sec:02}")
    } else {
        format!("{h:02}:{m:02}:{sec:02}")
    }
}

/// Parses RFC 3339 (with any offset) to milliseconds.
///
/// # Errors
/// A message when the text is not RFC 3339.
pub fn parse_rfc3339(s: &str) -> Result<i64, String> {
    chrono::DateTime::parse_from_rfc3339(s)
        .map(|t| t.timestamp_millis())
        .map_err(|e| format!("'{s}' is not an RFC 3339 time such as 2023-10-02T12:00:00Z: {e}"))
}

/// The start (00:00 UTC) of the day containing `ms`.
pub fn utc_day_start(ms: i64) -> i64 {
    ms.div_euclid(86_400_000) * 86_400_000
}

#[cfg(test)]
mod tests {
    #[test]
    fn relative_times_read_as_people_say_them() {
        use super::relative;
        let now = 1_000_000_000_000;
        let (min, hour, day) = (60_000, 3_600_000, 86_400_000);
        assert_eq!(relative(now + 3 * day + 5 * hour, now), "in 3 days");
        assert_eq!(relative(now - day - hour, now), "25 hours ago");
        assert_eq!(relative(now + min, now), "in 1 minute");
        assert_eq!(relative(now - 59 * min, now), "59 minutes ago");
        assert_eq!(relative(now + 30_000, now), "in less than a minute");
        assert_eq!(relative(now - 30_000, now), "just now");
        assert_eq!(relative(now + 2 * day, now), "in 2 days");
        assert_eq!(
            super::countdown(3 * day + 4 * hour + 5 * min + 6_999),
            "3 d 04:05:06"
        );
        assert_eq!(super::countdown(59_000), "00:00:59");
        assert_eq!(super::countdown(-5), "00:00:00");
    }

    use super::*;

    #[test]
    fn deadlines_read_as_utc_dates_and_times() {
        assert_eq!(human_utc(1_772_366_400_000), "2026-03-01 12:00 UTC");
        assert_eq!(human_utc(1_772_366_405_000), "2026-03-01 12:00:05 UTC");
    }
}
