//! `slamboard copy-db`: every row of one database into another, empty one, on either engine
//! (typically an existing SQLite challenge into PostgreSQL). Files are not copied: they stay
//! where the store keeps them, under the data directory.
//!
//! The tables are copied in an order that satisfies their foreign keys, each in insertion
//! order, inside one transaction of the target; `submissions.scoring_id` (which points at a
//! later table) is set once the scorings exist. On PostgreSQL the identity counters are then
//! moved past the copied ids. [`TABLES`] lists every column of the schema; a test compares it
//! with the migrations.

use sqlx::{AssertSqlSafe, Row};

use crate::db::{Conn, Db, Engine, Ex, Tx};

/// How a column's values are read and written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// BIGINT / INTEGER.
    Int,
    /// DOUBLE PRECISION / REAL.
    Real,
    /// TEXT.
    Text,
    /// BOOLEAN / 0-1 INTEGER.
    Bool,
}

/// One table: its name, its columns, and the column(s) that give insertion order.
#[derive(Debug)]
pub struct Table {
    pub name: &'static str,
    pub columns: &'static [(&'static str, Kind)],
    pub order: &'static str,
    /// The identity column whose counter must follow the copied ids (PostgreSQL).
    pub identity: Option<&'static str>,
}

use Kind::{Bool, Int, Real, Text};

/// Every table and column, parents before children.
pub const TABLES: &[Table] = &[
    Table {
        name: "settings",
        columns: &[("key", Text), ("value", Text)],
        order: "key",
        identity: None,
    },
    Table {
        name: "users",
        columns: &[
            ("id", Int),
            ("username", Text),
            ("password_hash", Text),
            ("is_organiser", Bool),
            ("created_at", Int),
            ("disabled_at", Int),
            ("email", Text),
            ("email_verified_at", Int),
            ("deleted_at", Int),
            ("notify_results", Bool),
            ("notify_deadlines", Bool),
            ("notify_announcements", Bool),
            ("notify_key", Text),
        ],
        order: "id",
        identity: Some("id"),
    },
    Table {
        name: "teams",
        columns: &[
            ("id", Int),
            ("name", Text),
            ("invite_code", Text),
            ("created_at", Int),
            ("captain_id", Int),
            ("pending_name", Text),
        ],
        order: "id",
        identity: Some("id"),
    },
    Table {
        name: "team_members",
        columns: &[("team_id", Int), ("user_id", Int), ("joined_at", Int)],
        order: "team_id, user_id",
        identity: None,
    },
    Table {
        name: "api_tokens",
        columns: &[
            ("id", Int),
            ("user_id", Int),
            ("token_hash", Text),
            ("prefix", Text),
            ("created_at", Int),
            ("last_used_at", Int),
            ("revoked_at", Int),
        ],
        order: "id",
        identity: Some("id"),
    },
    Table {
        name: "tracks",
        columns: &[
            ("id", Int),
            ("slug", Text),
            ("name", Text),
            ("description", Text),
            ("modality", Text),
            ("opens_at", Int),
            ("closes_at", Int),
            ("visibility", Text),
            ("leaderboard_visibility", Text),
            ("daily_limit", Int),
            ("total_limit", Int),
            ("primary_metric", Text),
            ("counted_entry", Text),
            ("diagnostics", Text),
            ("averaging", Text),
            ("align", Text),
            ("max_diff", Real),
            ("dt", Real),
            ("gap_max", Real),
            ("max_poses", Int),
            ("created_at", Int),
            ("min_coverage", Real),
            ("robustness_mode", Text),
            ("overview", Text),
            ("rules", Text),
            ("evaluation", Text),
            ("submission_text", Text),
            ("require_rules", Bool),
            ("reveal_at", Int),
            ("final_ranking", Text),
            ("max_selected", Int),
            ("post_challenge", Bool),
            ("freeze_hours", Real),
            ("significance_alpha", Real),
            ("archived", Bool),
        ],
        order: "id",
        identity: Some("id"),
    },
    Table {
        name: "sequences",
        columns: &[
            ("id", Int),
            ("track_id", Int),
            ("slug", Text),
            ("name", Text),
            ("category", Text),
            ("description", Text),
            ("gt_format", Text),
            ("gt_sha256", Text),
            ("times_sha256", Text),
            ("poses", Int),
            ("duration_s", Real),
            ("length_m", Real),
            ("created_at", Int),
            ("split", Text),
            ("position", Int),
            ("retired", Bool),
            ("data_url", Text),
        ],
        order: "id",
        identity: Some("id"),
    },
    Table {
        // `scoring_id` is set after `scorings` (see the module doc).
        name: "submissions",
        columns: &[
            ("id", Text),
            ("track_id", Int),
            ("team_id", Int),
            ("user_id", Int),
            ("method", Text),
            ("description", Text),
            ("paper_url", Text),
            ("code_url", Text),
            ("odometry_type", Text),
            ("sensors", Text),
            ("hardware", Text),
            ("runtime_ms", Text),
            ("cpu_gpu", Text),
            ("ram", Text),
            ("status", Text),
            ("error", Text),
            ("hidden", Bool),
            ("baseline", Bool),
            ("flagged", Bool),
            ("idempotency_key", Text),
            ("created_at", Int),
            ("started_at", Int),
            ("finished_at", Int),
            ("evaluator_version", Text),
            ("selected", Bool),
            ("post_challenge", Bool),
            ("withdrawn", Bool),
        ],
        order: "rowid",
        identity: None,
    },
    Table {
        name: "submission_files",
        columns: &[
            ("submission_id", Text),
            ("sequence_id", Int),
            ("file_name", Text),
            ("format", Text),
            ("sha256", Text),
        ],
        order: "submission_id, sequence_id",
        identity: None,
    },
    Table {
        name: "scorings",
        columns: &[
            ("id", Int),
            ("submission_id", Text),
            ("status", Text),
            ("error", Text),
            ("params", Text),
            ("evaluator_version", Text),
            ("created_at", Int),
            ("robustness_mode", Text),
        ],
        order: "id",
        identity: Some("id"),
    },
    Table {
        name: "results",
        columns: &[
            ("scoring_id", Int),
            ("submission_id", Text),
            ("sequence_id", Int),
            ("status", Text),
            ("error", Text),
            ("ate", Real),
            ("r_p", Real),
            ("r_r", Real),
            ("report", Text),
            ("error_detail", Text),
        ],
        order: "scoring_id, sequence_id",
        identity: None,
    },
    Table {
        name: "worker_tokens",
        columns: &[
            ("id", Int),
            ("name", Text),
            ("token_hash", Text),
            ("prefix", Text),
            ("created_by", Int),
            ("created_at", Int),
            ("last_used_at", Int),
            ("revoked_at", Int),
            ("tracks", Text),
        ],
        order: "id",
        identity: Some("id"),
    },
    Table {
        name: "jobs",
        columns: &[
            ("submission_id", Text),
            ("state", Text),
            ("attempts", Int),
            ("lease_token", Int),
            ("lease_expires_at", Int),
            ("worker", Text),
            ("last_error", Text),
            ("enqueued_at", Int),
            ("started_at", Int),
            ("finished_at", Int),
            ("worker_token_id", Int),
        ],
        order: "rowid",
        identity: None,
    },
    Table {
        name: "sessions",
        columns: &[
            ("id_hash", Text),
            ("user_id", Int),
            ("created_at", Int),
            ("last_seen_at", Int),
            ("flash", Text),
            ("flash_at", Int),
        ],
        order: "id_hash",
        identity: None,
    },
    Table {
        name: "rate_limits",
        columns: &[("key", Text), ("tat_ms", Int)],
        order: "key",
        identity: None,
    },
    Table {
        name: "rules_acceptances",
        columns: &[
            ("team_id", Int),
            ("track_id", Int),
            ("user_id", Int),
            ("accepted_at", Int),
        ],
        order: "team_id, track_id",
        identity: None,
    },
    Table {
        name: "announcements",
        columns: &[
            ("id", Int),
            ("track_id", Int),
            ("title", Text),
            ("body", Text),
            ("created_by", Int),
            ("created_at", Int),
        ],
        order: "id",
        identity: Some("id"),
    },
    Table {
        name: "disqualifications",
        columns: &[
            ("track_id", Int),
            ("team_id", Int),
            ("reason", Text),
            ("created_by", Int),
            ("created_at", Int),
        ],
        order: "track_id, team_id",
        identity: None,
    },
    Table {
        name: "audit_log",
        columns: &[
            ("id", Int),
            ("at", Int),
            ("actor_id", Int),
            ("actor", Text),
            ("action", Text),
            ("track", Text),
            ("target", Text),
            ("before", Text),
            ("after", Text),
        ],
        order: "id",
        identity: Some("id"),
    },
    Table {
        name: "account_links",
        columns: &[
            ("token_hash", Text),
            ("user_id", Int),
            ("purpose", Text),
            ("email", Text),
            ("created_at", Int),
            ("expires_at", Int),
            ("used_at", Int),
        ],
        order: "created_at, token_hash",
        identity: None,
    },
    Table {
        name: "mail_outbox",
        columns: &[
            ("id", Int),
            ("recipient", Text),
            ("subject", Text),
            ("body", Text),
            ("unsubscribe", Text),
            ("created_at", Int),
            ("next_attempt_at", Int),
            ("attempts", Int),
            ("sent_at", Int),
            ("last_error", Text),
        ],
        order: "id",
        identity: Some("id"),
    },
    Table {
        name: "deadline_notices",
        columns: &[("track_id", Int), ("closes_at", Int), ("sent_at", Int)],
        order: "track_id, closes_at",
        identity: None,
    },
    Table {
        name: "submission_edits",
        columns: &[
            ("id", Int),
            ("submission_id", Text),
            ("at", Int),
            ("user_id", Int),
            ("actor", Text),
            ("organiser", Bool),
            ("action", Text),
            ("changes", Text),
        ],
        order: "id",
        identity: Some("id"),
    },
    Table {
        name: "workers",
        columns: &[
            ("name", Text),
            ("kind", Text),
            ("version", Text),
            ("tracks", Text),
            ("started_at", Int),
            ("last_contact_at", Int),
            ("job", Text),
        ],
        order: "name",
        identity: None,
    },
];

/// One value on its way between engines.
#[derive(Debug, Clone, PartialEq)]
enum Value {
    Int(Option<i64>),
    Real(Option<f64>),
    Text(Option<String>),
    Bool(Option<bool>),
}

fn decode<R: Row>(row: &R, columns: &[(&str, Kind)]) -> Result<Vec<Value>, sqlx::Error>
where
    usize: sqlx::ColumnIndex<R>,
    for<'r> Option<i64>: sqlx::Decode<'r, R::Database> + sqlx::Type<R::Database>,
    for<'r> Option<f64>: sqlx::Decode<'r, R::Database> + sqlx::Type<R::Database>,
    for<'r> Option<String>: sqlx::Decode<'r, R::Database> + sqlx::Type<R::Database>,
    for<'r> Option<bool>: sqlx::Decode<'r, R::Database> + sqlx::Type<R::Database>,
{
    columns
        .iter()
        .enumerate()
        .map(|(i, (_, kind))| {
            Ok(match kind {
                Int => Value::Int(row.try_get(i)?),
                Real => Value::Real(row.try_get(i)?),
                Text => Value::Text(row.try_get(i)?),
                Bool => Value::Bool(row.try_get(i)?),
            })
        })
        .collect()
}

/// Every row of `t` in `db`, in insertion order.
async fn read(db: &Db, t: &Table) -> Result<Vec<Vec<Value>>, sqlx::Error> {
    let names: Vec<&str> = t.columns.iter().map(|(n, _)| *n).collect();
    // Built from this module's constants only.
    let sql = format!(
        "SELECT {} FROM {} ORDER BY {}",
        names.join(", "),
        t.name,
        t.order
    );
    let mut held = Ex::from(db).hold().await?;
    match held.conn() {
        Conn::Sqlite(c) => sqlx::query(AssertSqlSafe(sql))
            .fetch_all(c)
            .await?
            .iter()
            .map(|r| decode(r, t.columns))
            .collect(),
        Conn::Pg(c) => sqlx::query(AssertSqlSafe(sql))
            .fetch_all(c)
            .await?
            .iter()
            .map(|r| decode(r, t.columns))
            .collect(),
    }
}

/// Binds `values` in order to the query `$q`.
macro_rules! bind_values {
    ($q:expr, $values:expr) => {{
        let mut q = $q;
        for v in $values {
            q = match v {
                Value::Int(x) => q.bind(*x),
                Value::Real(x) => q.bind(*x),
                Value::Text(x) => q.bind(x.clone()),
                Value::Bool(x) => q.bind(*x),
            };
        }
        q
    }};
}

/// Most values bound by one statement of [`write`]: under SQLite's 32,766 and PostgreSQL's
/// 65,535 parameters.
const VALUES_PER_INSERT: usize = 30_000;

/// Inserts `rows` of `t` in `tx`, as many rows per statement as [`VALUES_PER_INSERT`] allows
/// (one statement per row took 9 minutes for the 4.5 million rows of a 100,000-submission
/// challenge on PostgreSQL: a round trip each).
async fn write(tx: &mut Tx, t: &Table, rows: &[Vec<Value>]) -> Result<(), sqlx::Error> {
    let names: Vec<&str> = t.columns.iter().map(|(n, _)| *n).collect();
    let per_statement = (VALUES_PER_INSERT / names.len().max(1)).max(1);
    for chunk in rows.chunks(per_statement) {
        let tuples: Vec<String> = (0..chunk.len())
            .map(|r| {
                let marks: Vec<String> = (1..=names.len())
                    .map(|c| format!("${}", r * names.len() + c))
                    .collect();
                format!("({})", marks.join(", "))
            })
            .collect();
        let sql = format!(
            "INSERT INTO {} ({}) VALUES {}",
            t.name,
            names.join(", "),
            tuples.join(", ")
        );
        dual!(
            &mut *tx,
            bind_values!(
                sqlx::query(AssertSqlSafe(sql.clone())),
                chunk.iter().flatten()
            ),
            execute
        )?;
    }
    Ok(())
}

/// What was copied: rows per table.
pub type Copied = Vec<(&'static str, usize)>;

/// Copies every row of `from` into `to`, whose schema must be current and whose tables must
/// be empty; all or nothing.
///
/// # Errors
/// When `to` holds data, or a read or write fails (nothing is written then).
pub async fn copy(from: &Db, to: &Db) -> Result<Copied, sqlx::Error> {
    for t in ["users", "tracks", "submissions"] {
        let n: i64 = dual!(
            to,
            sqlx::query_scalar(AssertSqlSafe(format!("SELECT COUNT(*) FROM {t}"))),
            fetch_one
        )?;
        if n > 0 {
            return Err(sqlx::Error::Configuration(
                format!("the target database is not empty ({n} rows in {t}); copy into a new one")
                    .into(),
            ));
        }
    }
    let mut tx = to.begin_write().await?;
    let mut copied = Vec::with_capacity(TABLES.len());
    for t in TABLES {
        let rows = read(from, t).await?;
        write(&mut tx, t, &rows).await?;
        copied.push((t.name, rows.len()));
    }
    let links: Vec<(String, Option<i64>)> = dual!(
        from,
        sqlx::query_as("SELECT id, scoring_id FROM submissions WHERE scoring_id IS NOT NULL"),
        fetch_all
    )?;
    // A thousand submissions a statement, not one.
    for chunk in links.chunks(1000) {
        let cases: String = (0..chunk.len())
            .map(|i| format!(" WHEN ${} THEN ${}", 2 * i + 1, 2 * i + 2))
            .collect();
        let ids: Vec<String> = (0..chunk.len())
            .map(|i| format!("${}", 2 * chunk.len() + i + 1))
            .collect();
        let sql = format!(
            "UPDATE submissions SET scoring_id = CASE id{cases} END WHERE id IN ({})",
            ids.join(", ")
        );
        dual!(
            &mut tx,
            {
                let mut q = sqlx::query(AssertSqlSafe(sql.clone()));
                for (id, scoring) in chunk {
                    q = q.bind(id).bind(*scoring);
                }
                for (id, _) in chunk {
                    q = q.bind(id);
                }
                q
            },
            execute
        )?;
    }
    if to.engine() == Engine::Postgres {
        for t in TABLES {
            if let Some(col) = t.identity {
                let sql = format!(
                    "SELECT setval(pg_get_serial_sequence('{0}', '{col}'), COALESCE(MAX({col}), 1), MAX({col}) IS NOT NULL) FROM {0}",
                    t.name
                );
                dual!(&mut tx, sqlx::query(AssertSqlSafe(sql)), execute)?;
            }
        }
    }
    tx.commit().await?;
    if let Some(pool) = to.pg_pool() {
        // Statistics for the planner now, not at autovacuum's leisure: without them the
        // first leaderboard build of a copied 100,000-submission challenge took 36 s instead
        // of 5 (a scan of every result for each chunk of scorings), and autovacuum's analyze
        // transactions, minutes later, counted as changes to every cached table.
        sqlx::query("ANALYZE").execute(pool).await?;
    }
    Ok(copied)
}
