//! Database access: every SQL statement of slamboard lives in this module's files, in small
//! functions that take an executor (a pool, a connection or a transaction).
//!
//! SQLite in WAL mode with `synchronous=FULL` (an acknowledged upload survives a power cut),
//! foreign keys on, and a busy timeout. Write transactions start with `BEGIN IMMEDIATE`, so a
//! read-then-write transaction never fails to upgrade its lock. Times are milliseconds since
//! the Unix epoch (UTC). Keeping all SQL here is what makes a PostgreSQL port (SPEC 10) small.

use std::path::Path;
use std::str::FromStr;
use std::time::Duration;

use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};
use sqlx::{Sqlite, SqlitePool, Transaction};

pub mod jobs;
pub mod lifecycle;
pub mod results;
pub mod sequences;
pub mod sessions;
pub mod settings;
pub mod submissions;
pub mod teams;
pub mod tokens;
pub mod tracks;
pub mod users;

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

/// A handle on the database (cheap to clone).
#[derive(Debug, Clone)]
pub struct Db {
    pool: SqlitePool,
}

impl Db {
    /// Opens (creating it when missing) the database file and applies pending migrations.
    ///
    /// # Errors
    /// When the file cannot be opened or a migration fails.
    pub async fn open(
        path: &Path,
        busy_timeout: Duration,
        lifetime: Duration,
    ) -> Result<Self, sqlx::Error> {
        let options = SqliteConnectOptions::from_str("sqlite://")?
            .filename(path)
            .create_if_missing(true)
            .journal_mode(SqliteJournalMode::Wal)
            .synchronous(SqliteSynchronous::Full)
            .foreign_keys(true)
            .busy_timeout(busy_timeout);
        let pool = SqlitePoolOptions::new()
            .max_connections(8)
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
        MIGRATOR.run(&pool).await?;
        Ok(Self { pool })
    }

    /// The version of the SQLite library that serves this database (the bundled one).
    ///
    /// # Errors
    /// When the database does not answer.
    pub async fn sqlite_version(&self) -> Result<String, sqlx::Error> {
        sqlx::query_scalar("SELECT sqlite_version()")
            .fetch_one(&self.pool)
            .await
    }

    /// The connection pool, for reads.
    pub fn pool(&self) -> &SqlitePool {
        &self.pool
    }

    /// Starts a write transaction (`BEGIN IMMEDIATE`).
    ///
    /// # Errors
    /// When the write lock cannot be had within the busy timeout.
    pub async fn begin_write(&self) -> Result<Transaction<'static, Sqlite>, sqlx::Error> {
        self.pool.begin_with("BEGIN IMMEDIATE").await
    }

    /// True when the database answers a trivial query.
    pub async fn ping(&self) -> bool {
        sqlx::query_scalar::<_, i64>("SELECT 1")
            .fetch_one(&self.pool)
            .await
            .is_ok()
    }

    /// Writes a consistent copy of the database to `dest` (`VACUUM INTO`), while it is in use.
    ///
    /// # Errors
    /// When `dest` exists or cannot be written.
    pub async fn backup(&self, dest: &Path) -> Result<(), sqlx::Error> {
        sqlx::query("VACUUM INTO ?")
            .bind(dest.to_string_lossy().into_owned())
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    /// Closes the pool (checkpointing the WAL).
    pub async fn close(&self) {
        self.pool.close().await;
    }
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
