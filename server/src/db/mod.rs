//! Database access: every SQL statement of slamboard lives in this module's files, in small
//! functions that take an executor (a pool, a connection or a transaction).
//!
//! SQLite in WAL mode with `synchronous=FULL` (an acknowledged upload survives a power cut),
//! foreign keys on, and a busy timeout. Write transactions start with `BEGIN IMMEDIATE`, so a
//! read-then-write transaction never fails to upgrade its lock. Times are milliseconds since
//! the Unix epoch (UTC). Keeping all SQL here is what makes a PostgreSQL port (SPEC 10) small.

use std::path::Path;
use std::str::FromStr;
use std::sync::Arc;
use std::time::Duration;

use sqlx::pool::PoolConnection;
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};
use sqlx::{PgConnection, PgPool, Postgres, Sqlite, SqliteConnection, SqlitePool, Transaction};

/// Runs one query built by `$q` on whichever engine `$ex` (anything that converts into an
/// [`Ex`]) is, and awaits it: the builder expression is written once and type-checked for
/// each engine. `execute` gives the number of rows affected. The form `pg => $q` binds `pg`
/// (true on PostgreSQL) for the few statements whose text differs by dialect. Exported for
/// the tests' own SQL; use it inside a function that returns `Result<_, sqlx::Error>`.
#[macro_export]
macro_rules! dual {
    ($ex:expr, $pg:ident => $q:expr, execute) => {{
        let mut held = Into::<$crate::db::Ex<'_>>::into($ex).hold().await?;
        match held.conn() {
            $crate::db::Conn::Sqlite(e) => {
                let $pg = false;
                $q.execute(e).await.map(|r| r.rows_affected())
            }
            $crate::db::Conn::Pg(e) => {
                let $pg = true;
                $q.execute(e).await.map(|r| r.rows_affected())
            }
        }
    }};
    ($ex:expr, $pg:ident => $q:expr, $method:ident) => {{
        let mut held = Into::<$crate::db::Ex<'_>>::into($ex).hold().await?;
        match held.conn() {
            $crate::db::Conn::Sqlite(e) => {
                let $pg = false;
                $q.$method(e).await
            }
            $crate::db::Conn::Pg(e) => {
                let $pg = true;
                $q.$method(e).await
            }
        }
    }};
    ($ex:expr, $q:expr, $method:ident) => {
        $crate::dual!($ex, _pg => $q, $method)
    };
}

/// Rows for many keys without a query per key: `$sql` (a `String` built from `$ph`, the
/// placeholder list `$1, ..., $n` of one chunk) is run once per [`IN_CHUNK`] keys of `$keys`
/// (a slice of `&str` or `i64`), and the rows of every chunk are collected as `Vec<$row>`.
/// Evaluates to `Result<Vec<$row>, sqlx::Error>`.
#[macro_export]
macro_rules! fetch_in_chunks {
    ($db:expr, $keys:expr, $row:ty, |$ph:ident| $sql:expr) => {
        async {
            let mut out: Vec<$row> = Vec::new();
            for chunk in $keys.chunks($crate::db::IN_CHUNK) {
                let $ph = $crate::db::placeholders(chunk.len());
                let sql: String = $sql;
                let rows: Vec<$row> = $crate::dual!(
                    $db,
                    {
                        let mut q = sqlx::query_as(sqlx::AssertSqlSafe(sql.clone()));
                        for key in chunk {
                            q = q.bind(*key);
                        }
                        q
                    },
                    fetch_all
                )?;
                out.extend(rows);
            }
            Ok::<Vec<$row>, sqlx::Error>(out)
        }
        .await
    };
}

/// Keys per `IN (...)` list of [`fetch_in_chunks!`]: well under SQLite's 32,766 bound
/// parameters and PostgreSQL's 65,535, and short enough to plan quickly.
pub const IN_CHUNK: usize = 500;

/// `$1, $2, ... $n`.
pub fn placeholders(n: usize) -> String {
    (1..=n)
        .map(|i| format!("${i}"))
        .collect::<Vec<_>>()
        .join(", ")
}

pub mod announcements;
pub mod audit;
pub mod copy;
pub mod jobs;
pub mod lifecycle;
pub mod links;
pub mod outbox;
pub mod rate_limits;
pub mod results;
pub mod rules;
pub mod sequences;
pub mod sessions;
pub mod settings;
pub mod submissions;
pub mod teams;
pub mod tokens;
pub mod tracks;
pub mod users;
pub mod worker_tokens;
pub mod workers;

/// The oldest SQLite the server accepts: 3.7.0 to 3.51.2 have a WAL-reset race that can corrupt
/// a database when several connections of one process write and checkpoint at once (SQLite's
/// WAL page, "WAL-reset bug"). The bundled library is pinned in `Cargo.toml`; this is checked
/// again at start-up so that a build against an older library refuses to run.
pub const MIN_SQLITE: (u32, u32, u32) = (3, 51, 3);

/// True when the dotted `version` (`3.51.3`) is at least `min`; an unreadable one is not.
pub fn at_least(version: &str, min: (u32, u32, u32)) -> bool {
    let mut parts = version.split('.').map(str::parse::<u32>);
    let mut next = || parts.next().unwrap_or(Ok(0));
    match (next(), next(), next()) {
        (Ok(a), Ok(b), Ok(c)) => (a, b, c) >= min,
        _ => false,
    }
}

/// The embedded migrations of `migrations/`, applied at start-up.
pub static MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("../migrations");

/// Their PostgreSQL twins, `migrations/postgres/` (same versions; sqlx's resolver skips the
/// subfolder when it reads `migrations/`).
pub static PG_MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("../migrations/postgres");

/// How to open the database.
#[derive(Debug, Clone)]
pub struct Options {
    /// A `postgres://` URL, or `None` for the SQLite file `path`.
    pub url: Option<String>,
    /// The SQLite file (ignored with a URL).
    pub path: std::path::PathBuf,
    /// How long a statement waits for a lock (SQLite) or a pooled connection.
    pub busy_timeout: Duration,
    /// Connections are renewed after this.
    pub lifetime: Duration,
    /// Most pooled connections.
    pub max_connections: u32,
    /// Apply pending migrations at start-up.
    pub migrate: bool,
}

/// The database engine behind a [`Db`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Engine {
    Sqlite,
    Postgres,
}

#[derive(Debug, Clone)]
enum Pool {
    Sqlite(SqlitePool),
    Postgres(PgPool),
}

/// A handle on the database (cheap to clone): a SQLite file or a PostgreSQL server.
#[derive(Debug, Clone)]
pub struct Db {
    pool: Pool,
    /// SQLite: the connection that asks `PRAGMA data_version` (see [`Db::data_version`]),
    /// opened at its first use.
    watch: Option<Arc<Watch>>,
}

/// The options of a SQLite file and the one connection kept apart from the pool for
/// [`Db::data_version`] (its counter is per connection, so it cannot come from the pool).
#[derive(Debug)]
struct Watch {
    options: SqliteConnectOptions,
    conn: tokio::sync::Mutex<Option<sqlx::SqliteConnection>>,
}

/// An open write transaction on either engine.
#[derive(Debug)]
pub enum Tx {
    Sqlite(Transaction<'static, Sqlite>),
    Postgres(Transaction<'static, Postgres>),
}

impl Tx {
    /// Commits.
    ///
    /// # Errors
    /// When the commit fails (the transaction is then rolled back).
    pub async fn commit(self) -> Result<(), sqlx::Error> {
        match self {
            Self::Sqlite(t) => t.commit().await,
            Self::Postgres(t) => t.commit().await,
        }
    }

    /// Rolls back.
    ///
    /// # Errors
    /// When the database does not answer.
    pub async fn rollback(self) -> Result<(), sqlx::Error> {
        match self {
            Self::Sqlite(t) => t.rollback().await,
            Self::Postgres(t) => t.rollback().await,
        }
    }
}

/// Where a query runs: a pool (for a read or a single write) or an open transaction. Every
/// db function takes `impl Into<Ex<'_>>`, so callers pass `&state.db` or `&mut tx`.
#[derive(Debug)]
pub enum Ex<'a> {
    SqlitePool(&'a SqlitePool),
    Sqlite(&'a mut SqliteConnection),
    PgPool(&'a PgPool),
    Pg(&'a mut PgConnection),
}

/// A connection held for one query: taken from the pool, or the transaction's.
#[allow(
    missing_debug_implementations,
    reason = "sqlx's pooled connections are not Debug"
)]
pub enum Held<'a> {
    SqlitePooled(PoolConnection<Sqlite>),
    Sqlite(&'a mut SqliteConnection),
    PgPooled(PoolConnection<Postgres>),
    Pg(&'a mut PgConnection),
}

/// The connection a query runs on.
#[allow(
    missing_debug_implementations,
    reason = "sqlx's connections are not Debug"
)]
pub enum Conn<'a> {
    Sqlite(&'a mut SqliteConnection),
    Pg(&'a mut PgConnection),
}

impl<'a> Ex<'a> {
    /// A connection for one query (from the pool when this is one).
    ///
    /// # Errors
    /// When the pool has no connection within its acquire timeout.
    pub async fn hold(self) -> Result<Held<'a>, sqlx::Error> {
        Ok(match self {
            Self::SqlitePool(p) => Held::SqlitePooled(p.acquire().await?),
            Self::Sqlite(c) => Held::Sqlite(c),
            Self::PgPool(p) => Held::PgPooled(p.acquire().await?),
            Self::Pg(c) => Held::Pg(c),
        })
    }
}

impl Held<'_> {
    /// The connection.
    pub fn conn(&mut self) -> Conn<'_> {
        match self {
            Self::SqlitePooled(c) => Conn::Sqlite(c),
            Self::Sqlite(c) => Conn::Sqlite(c),
            Self::PgPooled(c) => Conn::Pg(c),
            Self::Pg(c) => Conn::Pg(c),
        }
    }
}

impl<'a> From<&'a Db> for Ex<'a> {
    fn from(db: &'a Db) -> Self {
        match &db.pool {
            Pool::Sqlite(p) => Self::SqlitePool(p),
            Pool::Postgres(p) => Self::PgPool(p),
        }
    }
}

impl<'a> From<&'a mut Tx> for Ex<'a> {
    fn from(tx: &'a mut Tx) -> Self {
        match tx {
            Tx::Sqlite(t) => Self::Sqlite(t),
            Tx::Postgres(t) => Self::Pg(t),
        }
    }
}

impl Db {
    /// Opens the database `options` name: PostgreSQL for a `postgres://` URL, else the SQLite
    /// file.
    ///
    /// # Errors
    /// When the database cannot be opened or a migration fails.
    pub async fn connect(options: &Options) -> Result<Self, sqlx::Error> {
        match options.url.as_deref().filter(|u| !u.is_empty()) {
            Some(url) => Self::open_postgres(url, options).await,
            None => {
                let db = Self::open_file(&options.path, options).await?;
                Ok(db)
            }
        }
    }

    async fn open_postgres(url: &str, options: &Options) -> Result<Self, sqlx::Error> {
        if !(url.starts_with("postgres://") || url.starts_with("postgresql://")) {
            return Err(sqlx::Error::Configuration(
                format!(
                    "the database URL must start with postgres:// (got '{}')",
                    redact(url)
                )
                .into(),
            ));
        }
        let connect = sqlx::postgres::PgConnectOptions::from_str(url)?
            .application_name("slamboard")
            // A statement that waits on a lock longer than the busy timeout gives up (55P03,
            // a 503), as SQLite's busy timeout does.
            .options([(
                "lock_timeout",
                format!("{}ms", options.busy_timeout.as_millis()),
            )]);
        let lifetime = options.lifetime;
        let pool = sqlx::postgres::PgPoolOptions::new()
            .max_connections(options.max_connections)
            .min_connections(1)
            .acquire_timeout(options.busy_timeout)
            .max_lifetime(lifetime)
            .before_acquire(move |conn, meta| {
                Box::pin(async move {
                    Ok(!sqlx::Connection::is_in_transaction(conn) && meta.age < lifetime)
                })
            })
            .connect_with(connect)
            .await?;
        let version: String = sqlx::query_scalar("SHOW server_version")
            .fetch_one(&pool)
            .await?;
        tracing::info!(postgres.version = %version, "database opened");
        if options.migrate {
            // sqlx holds an advisory lock while it migrates: replicas starting together
            // apply each migration once.
            PG_MIGRATOR.run(&pool).await?;
        }
        Ok(Self {
            pool: Pool::Postgres(pool),
            watch: None,
        })
    }

    /// Opens (creating it when missing) the database file and applies pending migrations.
    ///
    /// # Errors
    /// When the file cannot be opened or a migration fails.
    pub async fn open(
        path: &Path,
        busy_timeout: Duration,
        lifetime: Duration,
    ) -> Result<Self, sqlx::Error> {
        let options = Options {
            url: None,
            path: path.to_path_buf(),
            busy_timeout,
            lifetime,
            max_connections: 8,
            migrate: true,
        };
        Self::open_file(path, &options).await
    }

    async fn open_file(path: &Path, o: &Options) -> Result<Self, sqlx::Error> {
        let (busy_timeout, lifetime) = (o.busy_timeout, o.lifetime);
        let options = SqliteConnectOptions::from_str("sqlite://")?
            .filename(path)
            .create_if_missing(true)
            .journal_mode(SqliteJournalMode::Wal)
            .synchronous(SqliteSynchronous::Full)
            .foreign_keys(true)
            .busy_timeout(busy_timeout)
            .row_buffer_size(ROW_BUFFER);
        let watch_options = options.clone();
        let pool = SqlitePoolOptions::new()
            .max_connections(o.max_connections)
            .min_connections(1)
            // SQLite opens a database file it cannot write (on a read-only mount, say)
            // read-only without a word, and such a connection stays read-only when the disk
            // comes back. Connections are renewed after `lifetime`, which bounds how long
            // writes keep failing (with a 503) after a read-only spell.
            .max_lifetime(lifetime)
            // At each hand-out, two kinds of connection are closed instead of reused:
            // - one still counting an open transaction. When a COMMIT fails because the disk
            //   is full, SQLite has already rolled the transaction back, so sqlx's ROLLBACK on
            //   drop fails too and the connection comes back in that state: every later
            //   `BEGIN` on it would fail until a restart;
            // - one past its lifetime (sqlx checks `max_lifetime` only on release).
            .before_acquire(move |conn, meta| {
                Box::pin(async move {
                    Ok(!sqlx::Connection::is_in_transaction(conn) && meta.age < lifetime)
                })
            })
            .connect_with(options)
            .await?;
        let version: String = sqlx::query_scalar("SELECT sqlite_version()")
            .fetch_one(&pool)
            .await?;
        if !at_least(&version, MIN_SQLITE) {
            pool.close().await;
            return Err(sqlx::Error::Configuration(
                format!(
                    "SQLite {version} is older than {}.{}.{}, which fixes a WAL-reset race that can corrupt the database",
                    MIN_SQLITE.0, MIN_SQLITE.1, MIN_SQLITE.2
                )
                .into(),
            ));
        }
        tracing::info!(sqlite.version = %version, "database opened");
        if o.migrate {
            MIGRATOR.run(&pool).await?;
        }
        Ok(Self {
            pool: Pool::Sqlite(pool),
            watch: Some(Arc::new(Watch {
                options: watch_options,
                conn: tokio::sync::Mutex::default(),
            })),
        })
    }

    /// The SQLite pool, for tests and tools that speak SQLite itself (`None` on PostgreSQL).
    pub fn sqlite_pool(&self) -> Option<&SqlitePool> {
        match &self.pool {
            Pool::Sqlite(p) => Some(p),
            Pool::Postgres(_) => None,
        }
    }

    /// The PostgreSQL pool (`None` on SQLite), for `LISTEN`.
    pub fn pg_pool(&self) -> Option<&PgPool> {
        match &self.pool {
            Pool::Postgres(p) => Some(p),
            Pool::Sqlite(_) => None,
        }
    }

    /// The database server's clock, milliseconds since the Unix epoch (PostgreSQL; on SQLite,
    /// the file has no clock of its own and this is the local one).
    ///
    /// # Errors
    /// When the database does not answer.
    pub async fn now_ms(&self) -> Result<i64, sqlx::Error> {
        match &self.pool {
            Pool::Postgres(p) => {
                sqlx::query_scalar("SELECT (EXTRACT(EPOCH FROM clock_timestamp()) * 1000)::BIGINT")
                    .fetch_one(p)
                    .await
            }
            Pool::Sqlite(_) => Ok(chrono::Utc::now().timestamp_millis()),
        }
    }

    /// On PostgreSQL, waits for the session advisory lock `key` and returns the connection
    /// that holds it (detached from the pool: dropping or closing it releases the lock, as
    /// does the process's death). `None` on SQLite, whose one data directory has no rival.
    ///
    /// # Errors
    /// When the database does not answer.
    pub async fn advisory_lock(&self, key: i64) -> Result<Option<PgConnection>, sqlx::Error> {
        match &self.pool {
            Pool::Postgres(p) => {
                let mut conn = p.acquire().await?.detach();
                sqlx::query("SELECT pg_advisory_lock($1)")
                    .bind(key)
                    .execute(&mut conn)
                    .await?;
                Ok(Some(conn))
            }
            Pool::Sqlite(_) => Ok(None),
        }
    }

    /// A number that changes when a change to the database is committed by any other
    /// connection, in this process or another (a `slamboard worker` or `slamboard admin` on the
    /// same file or server). Lets a cache that must notice other processes' writes skip
    /// rebuilding what has not changed.
    ///
    /// On SQLite it is `PRAGMA data_version`, asked on a connection kept for it. On PostgreSQL
    /// it is a hash of `pg_current_snapshot()`: the oldest running and next transaction ids
    /// and the running ones, which change when a transaction that writes takes its id and
    /// again when it ends, and never for reads alone. (Notifications bring other processes'
    /// writes at once; this is the check behind them, and without it every cached table was
    /// rebuilt every second: 0.4 s of a core per second for a 100,000-submission track.) A
    /// version read while a write is under way differs from the one read after its commit, so
    /// what was built before the commit is never kept past it. `None` when the database
    /// cannot be asked: callers then assume a change.
    pub async fn data_version(&self) -> Option<i64> {
        if let Pool::Postgres(pool) = &self.pool {
            let snapshot: Result<String, _> =
                sqlx::query_scalar("SELECT pg_current_snapshot()::text")
                    .fetch_one(pool)
                    .await;
            return match snapshot {
                Ok(text) => {
                    use std::hash::{Hash, Hasher};
                    let mut h = std::collections::hash_map::DefaultHasher::new();
                    text.hash(&mut h);
                    Some(i64::from_ne_bytes(h.finish().to_ne_bytes()))
                }
                Err(e) => {
                    tracing::debug!(error = %e, "pg_current_snapshot failed");
                    None
                }
            };
        }
        let watch = self.watch.as_ref()?;
        let mut conn = watch.conn.lock().await;
        if conn.is_none() {
            *conn = sqlx::ConnectOptions::connect(&watch.options).await.ok();
        }
        let version = sqlx::query_scalar("PRAGMA data_version")
            .fetch_one(conn.as_mut()?)
            .await;
        match version {
            Ok(v) => Some(v),
            Err(e) => {
                tracing::debug!(error = %e, "PRAGMA data_version failed");
                *conn = None;
                None
            }
        }
    }

    /// The engine.
    pub fn engine(&self) -> Engine {
        match self.pool {
            Pool::Sqlite(_) => Engine::Sqlite,
            Pool::Postgres(_) => Engine::Postgres,
        }
    }

    /// The version of the SQLite library that serves this database (the bundled one).
    ///
    /// # Errors
    /// When the database does not answer.
    pub async fn sqlite_version(&self) -> Result<String, sqlx::Error> {
        match &self.pool {
            Pool::Sqlite(p) => {
                sqlx::query_scalar("SELECT sqlite_version()")
                    .fetch_one(p)
                    .await
            }
            Pool::Postgres(_) => Err(sqlx::Error::Configuration(
                "the database is PostgreSQL".into(),
            )),
        }
    }

    /// Starts a write transaction: `BEGIN IMMEDIATE` on SQLite (a read-then-write never fails
    /// to upgrade its lock), `SERIALIZABLE` on PostgreSQL (a read-then-write that raced
    /// another fails with a serialization error: a 503, try again).
    ///
    /// # Errors
    /// When the write lock cannot be had within the busy timeout.
    pub async fn begin_write(&self) -> Result<Tx, sqlx::Error> {
        Ok(match &self.pool {
            Pool::Sqlite(p) => Tx::Sqlite(p.begin_with("BEGIN IMMEDIATE").await?),
            Pool::Postgres(p) => {
                Tx::Postgres(p.begin_with("BEGIN ISOLATION LEVEL SERIALIZABLE").await?)
            }
        })
    }

    /// Starts a transaction of the queue's transitions: every one of them is a conditional
    /// write, correct at READ COMMITTED on PostgreSQL (`BEGIN IMMEDIATE` on SQLite).
    ///
    /// # Errors
    /// When the write lock cannot be had within the busy timeout.
    pub async fn begin_queue(&self) -> Result<Tx, sqlx::Error> {
        Ok(match &self.pool {
            Pool::Sqlite(p) => Tx::Sqlite(p.begin_with("BEGIN IMMEDIATE").await?),
            Pool::Postgres(p) => Tx::Postgres(p.begin().await?),
        })
    }

    /// True when the database answers a trivial query.
    pub async fn ping(&self) -> bool {
        async fn one(db: &Db) -> Result<i64, sqlx::Error> {
            dual!(
                db,
                sqlx::query_scalar("SELECT CAST(1 AS BIGINT)"),
                fetch_one
            )
        }
        one(self).await.is_ok()
    }

    /// Writes a consistent copy of the database to `dest` (`VACUUM INTO`), while it is in use.
    /// On PostgreSQL, `pg_dump` does this job.
    ///
    /// # Errors
    /// When `dest` exists or cannot be written.
    pub async fn backup(&self, dest: &Path) -> Result<(), sqlx::Error> {
        match &self.pool {
            Pool::Sqlite(p) => {
                sqlx::query("VACUUM INTO $1")
                    .bind(dest.to_string_lossy().into_owned())
                    .execute(p)
                    .await?;
                Ok(())
            }
            Pool::Postgres(_) => Err(sqlx::Error::Configuration(
                "on PostgreSQL, back up with pg_dump".into(),
            )),
        }
    }

    /// Closes the pool (checkpointing the WAL on SQLite).
    pub async fn close(&self) {
        if let Some(watch) = &self.watch
            && let Some(conn) = watch.conn.lock().await.take()
        {
            let _ = sqlx::Connection::close(conn).await;
        }
        match &self.pool {
            Pool::Sqlite(p) => p.close().await,
            Pool::Postgres(p) => p.close().await,
        }
    }
}

/// Rows a SQLite connection's worker thread may run ahead of the task reading them (sqlx's
/// default is 50): fewer hand-offs between the two threads on a large table. A 1,000-entry
/// leaderboard's JSON builds in a median 38 ms instead of 44 ms (40 builds each, two servers on
/// copies of one database, interleaved).
const ROW_BUFFER: usize = 1024;

/// The channel on which PostgreSQL tells workers that a job was queued.
pub const JOBS_CHANNEL: &str = "slamboard_jobs";

/// The channel on which a process says that leaderboards may have changed.
pub const BOARDS_CHANNEL: &str = "slamboard_boards";

/// How long a listener waits before connecting again after a failure.
const LISTEN_RETRY: std::time::Duration = std::time::Duration::from_secs(1);

/// Listens on PostgreSQL `channels` until `cancel`, calling `on(channel, true)` for each
/// notification. A lost connection is opened again; since notifications sent meanwhile are
/// lost, `on(channel, false)` is then called once for every channel (something may have
/// been missed).
pub async fn listen(
    pool: sqlx::PgPool,
    channels: &[&str],
    cancel: tokio_util::sync::CancellationToken,
    on: impl Fn(&str, bool) + Send,
) {
    let missed = || channels.iter().for_each(|c| on(c, false));
    while !cancel.is_cancelled() {
        let connected = async {
            let mut l = sqlx::postgres::PgListener::connect_with(&pool).await?;
            l.listen_all(channels.iter().copied()).await?;
            Ok::<_, sqlx::Error>(l)
        };
        let mut listener = match connected.await {
            Ok(l) => l,
            Err(e) => {
                tracing::warn!(error = %e, "cannot listen for notifications; polling");
                tokio::select! {
                    () = tokio::time::sleep(LISTEN_RETRY) => continue,
                    () = cancel.cancelled() => return,
                }
            }
        };
        missed();
        loop {
            tokio::select! {
                got = listener.try_recv() => match got {
                    Ok(Some(n)) => on(n.channel(), true),
                    // The connection was lost; `try_recv` reconnects on the next call.
                    Ok(None) => {
                        tracing::warn!("notifications interrupted; listening again");
                        missed();
                    }
                    Err(e) => {
                        tracing::warn!(error = %e, "notifications failed; listening again");
                        break;
                    }
                },
                () = cancel.cancelled() => return,
            }
        }
    }
}

/// On PostgreSQL, tells every listening worker, at commit, that a job is queued (a rolled
/// back transaction sends nothing). SQLite's workers share one process or poll.
///
/// # Errors
/// Database errors.
pub async fn notify_jobs(tx: &mut Tx) -> Result<(), sqlx::Error> {
    if let Tx::Postgres(t) = tx {
        sqlx::query("SELECT pg_notify($1, '')")
            .bind(JOBS_CHANNEL)
            .execute(&mut **t)
            .await?;
    }
    Ok(())
}

impl Db {
    /// On PostgreSQL, tells every listening process on `channel` (outside any transaction); a
    /// failure is logged, since listeners also poll.
    pub async fn notify(&self, channel: &str) {
        if let Some(pool) = self.pg_pool()
            && let Err(e) = sqlx::query("SELECT pg_notify($1, '')")
                .bind(channel)
                .execute(pool)
                .await
        {
            tracing::warn!(error = %e, channel, "cannot notify other processes");
        }
    }
}

/// `url` without its password, for messages.
pub fn redact(url: &str) -> String {
    match (url.find("://"), url.rfind('@')) {
        (Some(scheme), Some(at)) if at > scheme => {
            let userinfo = &url[scheme + 3..at];
            let user = userinfo.split(':').next().unwrap_or("");
            format!("{}{user}:***{}", &url[..scheme + 3], &url[at..])
        }
        _ => url.to_owned(),
    }
}

/// Applies the pending migrations of the database's engine (`slamboard migrate`).
///
/// # Errors
/// When a migration fails.
pub async fn migrate(db: &Db) -> Result<(), sqlx::Error> {
    match &db.pool {
        Pool::Sqlite(p) => MIGRATOR.run(p).await?,
        Pool::Postgres(p) => PG_MIGRATOR.run(p).await?,
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sqlite_versions_are_compared_by_number_not_text() {
        assert!(at_least("3.51.3", MIN_SQLITE));
        assert!(at_least("3.52.0", MIN_SQLITE));
        assert!(at_least("4.0", MIN_SQLITE));
        assert!(!at_least("3.51.2", MIN_SQLITE));
        assert!(!at_least("3.46.0", MIN_SQLITE));
        assert!(!at_least("3.9.10", MIN_SQLITE));
        assert!(!at_least("garbage", MIN_SQLITE));
    }

    #[tokio::test]
    async fn the_sqlite_inside_the_binary_has_the_wal_reset_fix() {
        let dir = tempfile::tempdir().expect("temp dir");
        let db = Db::open(
            &dir.path().join("v.db"),
            Duration::from_secs(1),
            Duration::from_secs(60),
        )
        .await
        .expect("opens");
        let version = db.sqlite_version().await.expect("answers");
        assert!(at_least(&version, (3, 51, 3)), "bundled SQLite {version}");
    }
}
