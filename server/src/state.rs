//! The application state shared by handlers and the worker.

use std::sync::Arc;

use tokio::sync::Notify;

use crate::clock::SharedClock;
use crate::config::ServeConfig;
use crate::db::Db;
use crate::store::Store;

/// Shared state (cheap to clone).
#[derive(Debug, Clone)]
pub struct AppState {
    pub db: Db,
    pub store: Store,
    pub clock: SharedClock,
    pub config: Arc<ServeConfig>,
    /// Woken when a job is queued.
    pub jobs_ready: Arc<Notify>,
    /// Prometheus counters.
    pub metrics: Arc<crate::metrics::Metrics>,
    /// Rendered leaderboards.
    pub boards: Arc<crate::cache::BoardCache>,
    /// The leaderboards' candidates and their scores, kept between builds.
    pub candidates: Arc<crate::candidates::CandidateStore>,
    /// Ranked tables by (track id, phase, organiser's view), kept until a change.
    pub tables: Arc<crate::cache::Memo<(i64, crate::domain::Phase, bool), crate::ranking::Board>>,
    /// Login, registration and upload rate limits.
    pub limiter: Arc<crate::ratelimit::RateLimiter>,
    /// The slots for password hashing (one per core).
    pub hashing: Arc<crate::auth::passwords::Hashing>,
    /// Parsed ground truths, for the worker and the trajectory plots.
    pub ground_truths: Arc<crate::ground_truths::GroundTruths>,
    /// The SMTP server, when mail is on.
    pub mailer: Option<Arc<crate::mail::Mailer>>,
    /// Woken when a mail is queued.
    pub mail_ready: Arc<Notify>,
    /// The base of absolute links (the public URL, or the listening address once known).
    base_url: Arc<std::sync::OnceLock<String>>,
    /// The exclusive lock on `DATA_DIR/.lock` of a `serve` or `worker` process, held while
    /// it runs (see [`AppState::lock_data_dir`]).
    data_dir_lock: Arc<std::sync::OnceLock<std::fs::File>>,
    /// Whether this process's notification listener runs.
    listening: Arc<std::sync::atomic::AtomicBool>,
}

/// Takes the exclusive lock on `data_dir/.lock`, or says which directory is in use.
///
/// # Errors
/// 503 naming the directory when another process holds it.
pub fn lock_dir(data_dir: &std::path::Path) -> Result<std::fs::File, crate::error::ApiError> {
    let path = data_dir.join(".lock");
    let file = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .map_err(crate::error::ApiError::internal)?;
    match file.try_lock() {
        Ok(()) => Ok(file),
        Err(std::fs::TryLockError::WouldBlock) => {
            Err(crate::error::ApiError::Unavailable(format!(
                "the data directory {} is in use by another slamboard process; with PostgreSQL or an S3 store each process needs its own --data-dir",
                data_dir.display()
            )))
        }
        Err(std::fs::TryLockError::Error(e)) => Err(crate::error::ApiError::internal(e)),
    }
}

/// Makes `path` readable by its owner only (the data directory 0700, the database 0600): it
/// holds the hidden ground truth, password hashes and sessions. SQLite gives its `-wal` and
/// `-shm` files the database file's mode.
#[cfg(unix)]
fn private(path: &std::path::Path, mode: u32) -> std::io::Result<()> {
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode))
}

#[cfg(not(unix))]
fn private(_: &std::path::Path, _: u32) -> std::io::Result<()> {
    Ok(())
}

impl AppState {
    /// Opens the database (migrating it) and the file store of `config.data.data_dir`.
    ///
    /// # Errors
    /// When the data directory, database or store cannot be opened.
    pub async fn open(
        config: ServeConfig,
        clock: SharedClock,
    ) -> Result<Self, crate::error::ApiError> {
        std::fs::create_dir_all(&config.data.data_dir).map_err(crate::error::ApiError::internal)?;
        private(&config.data.data_dir, 0o700).map_err(crate::error::ApiError::internal)?;
        let db = Db::connect(&config.db_options()).await?;
        for file in ["slamboard.db", "slamboard.db-wal", "slamboard.db-shm"] {
            let path = config.data.data_dir.join(file);
            if path.exists() {
                private(&path, 0o600).map_err(crate::error::ApiError::internal)?;
            }
        }
        let store = config
            .data
            .store
            .open(&config.data.data_dir)
            .map_err(crate::error::ApiError::Unavailable)?;
        if store.is_remote() {
            // A bucket that does not exist, or credentials it refuses, stop the start here
            // rather than fail the first upload.
            store.check().await.map_err(|e| {
                crate::error::ApiError::Unavailable(format!("the file store cannot be used: {e}"))
            })?;
        }
        tracing::info!(store = %store.describe(), "file store opened");
        let boards = Arc::new(crate::cache::BoardCache::new(Some(db.clone())));
        boards.set_stale_if_error_ms(
            i64::try_from(config.stale_if_error_s.saturating_mul(1000)).unwrap_or(i64::MAX),
        );
        let mailer = crate::mail::Mailer::from_config(
            config.smtp_url.as_deref(),
            config.mail_from.as_deref(),
        )
        .map_err(crate::error::ApiError::Unavailable)?;
        Ok(Self {
            mailer: mailer.map(Arc::new),
            mail_ready: Arc::new(Notify::new()),
            base_url: Arc::default(),
            data_dir_lock: Arc::default(),
            listening: Arc::default(),
            limiter: Arc::new(if db.engine() == crate::db::Engine::Postgres {
                crate::ratelimit::RateLimiter::shared(Arc::clone(&clock), db.clone())
            } else {
                crate::ratelimit::RateLimiter::new(Arc::clone(&clock))
            }),
            db,
            store,
            clock,
            config: Arc::new(config),
            jobs_ready: Arc::new(Notify::new()),
            metrics: Arc::default(),
            boards,
            candidates: Arc::default(),
            tables: Arc::default(),
            ground_truths: Arc::default(),
            hashing: Arc::default(),
        })
    }

    /// For `serve` and `worker`, before they touch `tmp/`: with a shared database or bucket
    /// the data directory is this process's scratch space, and another process using it would
    /// have its uploads in progress removed by `clear_tmp`; so it is locked, and a second
    /// process is refused. With SQLite and local files, `serve` and `worker` share it by
    /// design, and nothing is locked. The `admin`, `backup` and `migrate` commands never lock.
    ///
    /// # Errors
    /// 503 naming the directory when another process holds it.
    pub fn lock_data_dir(&self) -> Result<(), crate::error::ApiError> {
        if self.db.engine() == crate::db::Engine::Postgres || self.store.is_remote() {
            let file = lock_dir(&self.config.data.data_dir)?;
            let _ = self.data_dir_lock.set(file);
        }
        Ok(())
    }

    /// After a write that can change a leaderboard (its commit done): this process's
    /// caches at once, every other process's through PostgreSQL's `NOTIFY` (their 1 s expiry
    /// is the backstop).
    pub async fn boards_changed(&self) {
        self.boards.bump();
        self.db.notify(crate::db::BOARDS_CHANNEL).await;
    }

    /// On PostgreSQL, starts this process's one listener (once, however often called): new
    /// jobs wake the worker, changed leaderboards drop this process's cached tables.
    pub fn spawn_listener(
        &self,
        cancel: &tokio_util::sync::CancellationToken,
    ) -> Option<tokio::task::JoinHandle<()>> {
        let pool = self.db.pg_pool()?.clone();
        if self
            .listening
            .swap(true, std::sync::atomic::Ordering::SeqCst)
        {
            return None;
        }
        let (jobs, boards) = (Arc::clone(&self.jobs_ready), Arc::clone(&self.boards));
        Some(tokio::spawn(crate::db::listen(
            pool,
            &[crate::db::JOBS_CHANNEL, crate::db::BOARDS_CHANNEL],
            cancel.clone(),
            move |channel, heard| {
                if channel == crate::db::BOARDS_CHANNEL {
                    if heard {
                        boards.bump();
                    } else {
                        boards.bump_unsure();
                    }
                } else {
                    jobs.notify_one();
                }
            },
        )))
    }

    /// Now, in milliseconds.
    pub fn now(&self) -> i64 {
        self.clock.now_ms()
    }

    /// Records the listening address as the base of links when no public URL is set.
    pub fn set_base_url(&self, addr: std::net::SocketAddr) {
        let _ = self.base_url.set(self.config.base_url(addr));
    }

    /// The absolute link to `path` (which starts with `/`): on the public URL, or the
    /// listening address.
    pub fn link(&self, path: &str) -> String {
        let base = match (&self.config.public_url, self.base_url.get()) {
            (Some(u), _) => u.origin().to_owned(),
            (None, Some(b)) => b.clone(),
            (None, None) => "http://localhost".to_owned(),
        };
        format!("{base}{path}")
    }
}
