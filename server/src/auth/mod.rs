//! Authentication and roles: passwords (argon2id, hashed off the async executor), API tokens
//! (random, prefixed, stored as SHA-256), and the extractors that decide who the caller is.
//! Roles are checked here and only here: handlers take [`CurrentUser`], [`TeamMember`] or
//! [`Organiser`] and never look at headers themselves.

pub mod accounts;

use std::sync::{Arc, OnceLock};

use argon2::Argon2;
use argon2::password_hash::{PasswordHash, PasswordHasher, PasswordVerifier, SaltString};
use axum::extract::FromRequestParts;
use axum::http::header;
use axum::http::request::Parts;
use rand::RngCore;
use sha2::{Digest, Sha256};

use crate::db::teams::TeamRow;
use crate::db::users::UserRow;
use crate::db::{teams, tokens, users};
use crate::error::ApiError;
use crate::state::AppState;

/// Prefix of every API token, so that leaked tokens are recognisable.
pub const TOKEN_PREFIX: &str = "slb_";

/// How long a password check waits for a free hashing slot before the request gets a 503.
const HASHING_WAIT: std::time::Duration = std::time::Duration::from_secs(1);

/// A password hashing job, run on one of the [`Hashing`] threads.
type Job = Box<dyn FnOnce() + Send>;

/// Password hashing: one dedicated thread per core, fed through a queue, and a semaphore with
/// as many slots. Each argon2id run takes 19 MiB and a core for about 40 ms, so without a cap
/// a flood of made-up logins (no account needed) fills the memory and the blocking pool. The
/// threads are dedicated so that the freed 19 MiB blocks are reused by the next hash on the
/// same thread's allocator arena, instead of being left behind in the arenas of every thread
/// of tokio's blocking pool (measured: 583 MB kept after a flood; `bench/login_flood.py`).
#[derive(Debug)]
pub struct Hashing {
    slots: Arc<tokio::sync::Semaphore>,
    jobs: std::sync::mpsc::Sender<Job>,
}

impl Default for Hashing {
    fn default() -> Self {
        let cores = std::thread::available_parallelism().map_or(2, std::num::NonZeroUsize::get);
        Self::with_slots(cores)
    }
}

impl Hashing {
    /// At most `slots` hashes at once, on as many threads.
    pub fn with_slots(slots: usize) -> Self {
        let slots = slots.max(1);
        let (jobs, queue) = std::sync::mpsc::channel::<Job>();
        let queue = Arc::new(std::sync::Mutex::new(queue));
        for i in 0..slots {
            let queue = Arc::clone(&queue);
            let spawned = std::thread::Builder::new()
                .name(format!("argon2-{i}"))
                .spawn(move || {
                    loop {
                        let next = queue
                            .lock()
                            .unwrap_or_else(std::sync::PoisonError::into_inner)
                            .recv();
                        match next {
                            Ok(job) => job(),
                            Err(_) => break, // the app is gone
                        }
                    }
                });
            if let Err(e) = spawned {
                tracing::error!(error = %e, "could not start a password hashing thread");
            }
        }
        Self {
            slots: Arc::new(tokio::sync::Semaphore::new(slots)),
            jobs,
        }
    }

    /// Runs `f` on a hashing thread once a slot is free (waiting up to a second); the slot
    /// is held until `f` returns, also when the request goes away.
    async fn run<T: Send + 'static>(
        &self,
        f: impl FnOnce() -> T + Send + 'static,
    ) -> Result<T, ApiError> {
        let busy = || {
            ApiError::Unavailable(
                "the server is busy checking passwords; try again in a moment".into(),
            )
        };
        let permit = tokio::time::timeout(HASHING_WAIT, Arc::clone(&self.slots).acquire_owned())
            .await
            .map_err(|_| busy())?
            .map_err(|_| busy())?;
        let (tx, rx) = tokio::sync::oneshot::channel();
        self.jobs
            .send(Box::new(move || {
                let _permit = permit;
                let _ = tx.send(f());
            }))
            .map_err(|_| busy())?;
        rx.await
            .map_err(|_| ApiError::internal("a password hashing thread stopped"))
    }

    /// Takes every slot (tests: a saturated server).
    pub async fn take_all(&self) -> Option<tokio::sync::OwnedSemaphorePermit> {
        let n = u32::try_from(self.slots.available_permits()).ok()?;
        Arc::clone(&self.slots).acquire_many_owned(n).await.ok()
    }
}

/// Hashes a password with argon2id (the crate's defaults: m = 19 MiB, t = 2, p = 1, OWASP's
/// minimum) on a blocking thread, in one of the [`Hashing`] slots.
///
/// # Errors
/// 503 when no slot frees within a second; internal errors.
pub async fn hash_password(hashing: &Hashing, password: String) -> Result<String, ApiError> {
    hashing
        .run(move || {
            let salt = new_salt().map_err(ApiError::internal)?;
            Argon2::default()
                .hash_password(password.as_bytes(), &salt)
                .map(|h| h.to_string())
                .map_err(ApiError::internal)
        })
        .await?
}

/// Checks a password against a stored hash, or against a fixed dummy hash when there is no
/// user, so that an unknown user and a wrong password take the same time and get the same
/// answer. Runs in one of the [`Hashing`] slots.
///
/// # Errors
/// 503 when no slot frees within a second.
pub async fn verify_password(
    hashing: &Hashing,
    password: String,
    hash: Option<String>,
) -> Result<bool, ApiError> {
    hashing
        .run(move || {
            let dummy = dummy_hash();
            let (stored, real) = match &hash {
                Some(h) => (h.as_str(), true),
                None => (dummy, false),
            };
            let ok = PasswordHash::new(stored).is_ok_and(|parsed| {
                Argon2::default()
                    .verify_password(password.as_bytes(), &parsed)
                    .is_ok()
            });
            ok && real
        })
        .await
}

fn dummy_hash() -> &'static str {
    static DUMMY: OnceLock<String> = OnceLock::new();
    DUMMY.get_or_init(|| {
        new_salt()
            .and_then(|salt| {
                Argon2::default()
                    .hash_password(b"not a password of anyone", &salt)
                    .map(|h| h.to_string())
            })
            .unwrap_or_default()
    })
}

fn new_salt() -> Result<SaltString, argon2::password_hash::Error> {
    let mut bytes = [0u8; 16];
    rand::rng().fill_bytes(&mut bytes);
    SaltString::encode_b64(&bytes)
}

/// A new random secret with `prefix`: 32 random bytes, hex.
pub fn random_secret(prefix: &str) -> String {
    let mut bytes = [0u8; 32];
    rand::rng().fill_bytes(&mut bytes);
    format!("{prefix}{}", hex::encode(bytes))
}

/// A new random identifier (submission ids): 12 random bytes, hex.
pub fn random_id() -> String {
    let mut bytes = [0u8; 12];
    rand::rng().fill_bytes(&mut bytes);
    hex::encode(bytes)
}

/// SHA-256 of a secret, hex: what the database stores for tokens and sessions.
pub fn hash_secret(secret: &str) -> String {
    hex::encode(Sha256::digest(secret.as_bytes()))
}

/// Checks a username: 3 to 32 of `A-Z a-z 0-9 _ . -`.
///
/// # Errors
/// A message saying what is allowed.
pub fn check_username(name: &str) -> Result<(), ApiError> {
    let ok = (3..=32).contains(&name.len())
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"_.-".contains(&b));
    if ok {
        Ok(())
    } else {
        Err(ApiError::Unprocessable(
            "username must be 3 to 32 characters of A-Z, a-z, 0-9, '_', '.', '-'".into(),
        ))
    }
}

/// Checks a password: 10 to 128 characters, and not guessable: zxcvbn's strength estimate
/// (which knows common passwords, keyboard walks, dates and the user's own names, given in
/// `context`) must be at least 3 of 4.
///
/// # Errors
/// A message saying what is required, with zxcvbn's advice when it has some.
pub fn check_password(password: &str, context: &[&str]) -> Result<(), ApiError> {
    let n = password.chars().count();
    if !(10..=128).contains(&n) {
        return Err(ApiError::Unprocessable(
            "password must be 10 to 128 characters".into(),
        ));
    }
    let estimate = zxcvbn::zxcvbn(password, context);
    if estimate.score() >= zxcvbn::Score::Three {
        return Ok(());
    }
    let advice = estimate
        .feedback()
        .map(|f| {
            let warning = f.warning().map(|w| format!(" {w}.")).unwrap_or_default();
            let tips: Vec<String> = f.suggestions().iter().map(ToString::to_string).collect();
            format!("{warning} {}", tips.join(" "))
        })
        .unwrap_or_default();
    Err(ApiError::Unprocessable(format!(
        "this password is too easy to guess.{}",
        advice.trim_end()
    )))
}

/// The authenticated caller (API token in `Authorization: Bearer`).
#[derive(Debug, Clone)]
pub struct CurrentUser {
    pub user: UserRow,
}

impl FromRequestParts<AppState> for CurrentUser {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, ApiError> {
        let Some(value) = parts.headers.get(header::AUTHORIZATION) else {
            return Err(ApiError::Unauthorized(
                "sign in: send 'Authorization: Bearer <token>' (POST /api/v1/tokens)".into(),
            ));
        };
        let token = value
            .to_str()
            .ok()
            .and_then(|v| v.strip_prefix("Bearer "))
            .map(str::trim)
            .ok_or_else(|| {
                ApiError::Unauthorized("the Authorization header must be 'Bearer <token>'".into())
            })?;
        let user_id = tokens::use_token(&state.db, &hash_secret(token), state.now())
            .await?
            .ok_or_else(|| ApiError::Unauthorized("the token is unknown or revoked".into()))?;
        let user = users::by_id(&state.db, user_id)
            .await?
            .ok_or_else(|| ApiError::Unauthorized("the token's user is gone".into()))?;
        Ok(Self { user })
    }
}

/// The caller, if authenticated; anonymous otherwise (public routes that show more to some).
#[derive(Debug, Clone)]
pub struct MaybeUser(pub Option<CurrentUser>);

impl FromRequestParts<AppState> for MaybeUser {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, ApiError> {
        if parts.headers.contains_key(header::AUTHORIZATION) {
            Ok(Self(Some(
                CurrentUser::from_request_parts(parts, state).await?,
            )))
        } else {
            Ok(Self(None))
        }
    }
}

impl MaybeUser {
    /// True for an organiser.
    pub fn is_organiser(&self) -> bool {
        self.0.as_ref().is_some_and(|u| u.user.is_organiser)
    }
}

/// A caller who belongs to a team.
#[derive(Debug, Clone)]
pub struct TeamMember {
    pub user: UserRow,
    pub team: TeamRow,
}

impl FromRequestParts<AppState> for TeamMember {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, ApiError> {
        let CurrentUser { user } = CurrentUser::from_request_parts(parts, state).await?;
        let team = teams::of_user(&state.db, user.id)
            .await?
            .ok_or_else(|| ApiError::Forbidden("you are not in a team".into()))?;
        Ok(Self { user, team })
    }
}

/// A caller with the organiser role.
#[derive(Debug, Clone)]
pub struct Organiser {
    pub user: UserRow,
}

impl FromRequestParts<AppState> for Organiser {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, ApiError> {
        let CurrentUser { user } = CurrentUser::from_request_parts(parts, state).await?;
        if !user.is_organiser {
            return Err(ApiError::Forbidden("this needs the organiser role".into()));
        }
        Ok(Self { user })
    }
}
