//! Password hashing: argon2id on dedicated threads, at most one hash per core at a time (a
//! flood of logins waits for a slot, then gets a 503), off the async executor. Knows nothing
//! of the app state, which holds a [`Hashing`].

use std::sync::{Arc, OnceLock};

use argon2::Argon2;
use argon2::password_hash::phc::PasswordHash;
use argon2::password_hash::{PasswordHasher, PasswordVerifier};

use crate::error::ApiError;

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
    /// How many slots there are.
    total: u32,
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
            total: u32::try_from(slots).unwrap_or(u32::MAX),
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

    /// Takes every slot (tests: a saturated server), waiting for a check still in flight
    /// (a registration's hash finishing) rather than taking only the free ones.
    pub async fn take_all(&self) -> Option<tokio::sync::OwnedSemaphorePermit> {
        Arc::clone(&self.slots)
            .acquire_many_owned(self.total)
            .await
            .ok()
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
            // A 16-byte random salt from the operating system (getrandom).
            Argon2::default()
                .hash_password(password.as_bytes())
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
        Argon2::default()
            .hash_password(b"not a password of anyone")
            .map(|h| h.to_string())
            .unwrap_or_default()
    })
}
