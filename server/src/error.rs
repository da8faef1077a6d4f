//! The server's error type and its one mapping to HTTP statuses and the JSON envelope
//! `{"error": {"code", "message"}}`. 5xx bodies are fixed text; the cause is logged once, here.

use axum::Json;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};

/// Everything a request can fail with.
#[derive(Debug, thiserror::Error)]
pub enum ApiError {
    #[error("{0}")]
    BadRequest(String),
    #[error("{0}")]
    Unauthorized(String),
    #[error("{0}")]
    Forbidden(String),
    /// A track whose rules the team has not accepted (403, code `rules_not_accepted`).
    #[error("{0}")]
    RulesNotAccepted(String),
    #[error("{0}")]
    NotFound(String),
    #[error("{0}")]
    Conflict(String),
    /// A link that was used or has expired (410).
    #[error("{0}")]
    Gone(String),
    #[error("{0}")]
    PayloadTooLarge(String),
    #[error("{0}")]
    Unprocessable(String),
    #[error("{message}")]
    TooManyRequests {
        message: String,
        retry_after_s: Option<u64>,
    },
    #[error("{0}")]
    Unavailable(String),
    /// A write transaction that lost a race with another one (PostgreSQL's serialization
    /// failure or deadlock): [`retry_contention`] runs it again; a 503 once the tries are
    /// spent.
    #[error("the database is busy; try again in a moment")]
    Contention,
    #[error("database: {0}")]
    Database(sqlx::Error),
    #[error("internal: {0}")]
    Internal(String),
}

impl ApiError {
    /// The HTTP status and stable error code.
    pub fn status_and_code(&self) -> (StatusCode, &'static str) {
        match self {
            Self::BadRequest(_) => (StatusCode::BAD_REQUEST, "bad_request"),
            Self::Unauthorized(_) => (StatusCode::UNAUTHORIZED, "unauthorized"),
            Self::Forbidden(_) => (StatusCode::FORBIDDEN, "forbidden"),
            Self::RulesNotAccepted(_) => (StatusCode::FORBIDDEN, "rules_not_accepted"),
            Self::NotFound(_) => (StatusCode::NOT_FOUND, "not_found"),
            Self::Conflict(_) => (StatusCode::CONFLICT, "conflict"),
            Self::Gone(_) => (StatusCode::GONE, "gone"),
            Self::PayloadTooLarge(_) => (StatusCode::PAYLOAD_TOO_LARGE, "payload_too_large"),
            Self::Unprocessable(_) => (StatusCode::UNPROCESSABLE_ENTITY, "invalid_input"),
            Self::TooManyRequests { .. } => (StatusCode::TOO_MANY_REQUESTS, "too_many_requests"),
            Self::Unavailable(_) | Self::Contention => {
                (StatusCode::SERVICE_UNAVAILABLE, "unavailable")
            }
            Self::Database(_) | Self::Internal(_) => {
                (StatusCode::INTERNAL_SERVER_ERROR, "internal")
            }
        }
    }

    /// True for a 503 (try again later): the database or the store out of reach or busy.
    pub fn is_unavailable(&self) -> bool {
        matches!(self, Self::Unavailable(_) | Self::Contention)
    }

    /// A 404 for an object the caller may not see (never a 403: existence is not revealed).
    pub fn not_found(what: &str) -> Self {
        Self::NotFound(format!("{what} not found"))
    }

    /// Wraps any displayable internal failure.
    pub fn internal(e: impl std::fmt::Display) -> Self {
        Self::Internal(e.to_string())
    }

    /// The message shown to the user (fixed text for 5xx).
    pub fn public_message(&self) -> String {
        match self {
            Self::Database(_) | Self::Internal(_) => {
                "internal error; it has been logged".to_owned()
            }
            other => other.to_string(),
        }
    }
}

/// The body of every API error (SPEC 5): `{"error": {"code", "message"}}`.
#[derive(Debug, serde::Serialize, utoipa::ToSchema)]
pub struct ErrorEnvelope {
    pub error: ErrorDetail,
}

/// What went wrong: a stable code and a message for people.
#[derive(Debug, serde::Serialize, utoipa::ToSchema)]
pub struct ErrorDetail {
    /// e.g. `not_found`, `unprocessable`, `too_many_requests`.
    pub code: String,
    pub message: String,
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let (status, code) = self.status_and_code();
        if status.is_server_error() {
            tracing::error!(error = %self, "request failed");
        }
        let body = ErrorEnvelope {
            error: ErrorDetail {
                code: code.to_owned(),
                message: self.public_message(),
            },
        };
        let mut response = (status, Json(body)).into_response();
        if matches!(self, Self::Unavailable(_) | Self::Contention) {
            response
                .headers_mut()
                .insert(header::RETRY_AFTER, HeaderValue::from_static("1"));
        }
        if let Self::TooManyRequests {
            retry_after_s: Some(s),
            ..
        } = &self
            && let Ok(v) = HeaderValue::from_str(&s.to_string())
        {
            response.headers_mut().insert(header::RETRY_AFTER, v);
        }
        response
    }
}

/// What a database error means for the client.
enum DbTrouble {
    /// A transaction that lost a race (serialization failure, deadlock): run it again.
    Raced,
    /// Busy (locked, no pooled connection in time): try again.
    Busy,
    /// Cannot be written (disk full, read-only, unreachable, shutting down): try later.
    Unwritable,
    /// Anything else: a bug or a broken database (500).
    Other,
}

/// Classifies by engine: SQLite's primary result code (the low byte of the extended code
/// sqlx reports), or PostgreSQL's SQLSTATE.
fn trouble(e: &sqlx::Error) -> DbTrouble {
    match e {
        sqlx::Error::PoolTimedOut => DbTrouble::Busy,
        sqlx::Error::Io(_) | sqlx::Error::PoolClosed => DbTrouble::Unwritable,
        sqlx::Error::Database(d) => {
            if let Some(pg) = d.try_downcast_ref::<sqlx::postgres::PgDatabaseError>() {
                return match pg.code() {
                    // serialization failure, deadlock
                    "40001" | "40P01" => DbTrouble::Raced,
                    // lock not available (the lock timeout)
                    "55P03" => DbTrouble::Busy,
                    // connection exceptions, insufficient resources (disk full, out of
                    // memory, too many connections), shutting down, read-only after a failover
                    c if c.starts_with("08") || c.starts_with("53") || c.starts_with("57P") => {
                        DbTrouble::Unwritable
                    }
                    "25006" => DbTrouble::Unwritable,
                    _ => DbTrouble::Other,
                };
            }
            let primary = d
                .code()
                .and_then(|c| c.parse::<i32>().ok())
                .map(|c| c & 0xff);
            match primary {
                // SQLITE_BUSY, SQLITE_LOCKED
                Some(5 | 6) => DbTrouble::Busy,
                // SQLITE_READONLY, SQLITE_IOERR, SQLITE_FULL, SQLITE_CANTOPEN: the disk.
                Some(8 | 10 | 13 | 14) => DbTrouble::Unwritable,
                _ if d.message().contains("database is locked") => DbTrouble::Busy,
                _ => DbTrouble::Other,
            }
        }
        _ => DbTrouble::Other,
    }
}

impl From<sqlx::Error> for ApiError {
    /// A database held by another writer for longer than the busy timeout (or, on
    /// PostgreSQL, a transaction that lost a serialization race), or one that cannot be
    /// written (disk full, read-only, unreachable), is a 503 (try again) with a message that
    /// says which, not an internal error.
    fn from(e: sqlx::Error) -> Self {
        match trouble(&e) {
            DbTrouble::Raced => {
                tracing::debug!(error = %e, "transaction lost a race");
                Self::Contention
            }
            DbTrouble::Busy => {
                tracing::warn!(error = %e, "database busy");
                Self::Unavailable("the database is busy; try again in a moment".into())
            }
            DbTrouble::Unwritable => {
                tracing::error!(error = %e, "cannot write the database");
                Self::Unavailable(
                    "the server cannot write its database right now (its disk is full or read-only); try again later"
                        .into(),
                )
            }
            DbTrouble::Other => Self::Database(e),
        }
    }
}

/// A storage failure (disk full, read-only or broken data directory) as a 503 with a clear
/// message; the cause is logged.
pub fn storage_error(e: std::io::Error) -> ApiError {
    tracing::error!(error = %e, "cannot write to the data directory");
    ApiError::Unavailable(
        "the server cannot store files right now (its disk is full or read-only); try again later"
            .into(),
    )
}

/// Result of a handler.
pub type ApiResult<T> = Result<T, ApiError>;

/// How many times [`retry_contention`] runs a transaction that keeps losing races.
pub const CONTENTION_TRIES: u32 = 8;

/// Runs `transaction` (a closure that begins, does and commits one write transaction; a
/// `move || async move` over references, so that each try is a new future) again
/// while it fails with [`ApiError::Contention`], at most [`CONTENTION_TRIES`] times, after a
/// jittered backoff that doubles from about 10 ms (1.3 s in all on average, 1.9 s at most): PostgreSQL's
/// SERIALIZABLE transactions of concurrent requests (uploads of many teams at once, say) may
/// fail one another, and the loser is retried whole, so users see no 503 from contention. On
/// SQLite a write transaction holds the lock from its start and never loses such a race.
///
/// # Errors
/// The transaction's error; [`ApiError::Contention`] (a 503) once the tries are spent.
pub async fn retry_contention<T, F>(mut transaction: impl FnMut() -> F) -> ApiResult<T>
where
    F: std::future::Future<Output = ApiResult<T>>,
{
    let mut tries = 0;
    loop {
        match transaction().await {
            Err(ApiError::Contention) if tries + 1 < CONTENTION_TRIES => {
                tries += 1;
                let base_ms = 5u64 << tries.min(7);
                let wait = rand::random_range(base_ms / 2..=base_ms + base_ms / 2);
                tracing::debug!(tries, wait_ms = wait, "transaction retried after a race");
                tokio::time::sleep(std::time::Duration::from_millis(wait)).await;
            }
            other => return other,
        }
    }
}
