//! Submissions, their uploaded files and their Table-2 metadata.

use crate::db::Ex;
use slamboard_evaluator::formats::Format;

use crate::domain::SubmissionStatus;

pub use crate::domain::Metadata;

/// A row of `submissions` with its team's name and track's slug.
#[derive(Debug, Clone, PartialEq, sqlx::FromRow)]
pub struct SubmissionRow {
    pub id: String,
    pub track_id: i64,
    pub track_slug: String,
    pub team_id: i64,
    pub team_name: String,
    pub user_id: i64,
    #[sqlx(flatten)]
    pub metadata: Metadata,
    pub status: SubmissionStatus,
    pub error: Option<String>,
    pub hidden: bool,
    pub baseline: bool,
    pub flagged: bool,
    pub created_at: i64,
    pub started_at: Option<i64>,
    pub finished_at: Option<i64>,
    pub evaluator_version: Option<String>,
    /// Selected by its team for the final ranking (`counted_entry = selected`).
    pub selected: bool,
    /// Made after the track's close (a `post_challenge` track): never ranked officially.
    pub post_challenge: bool,
    /// Withdrawn from the leaderboard by its own team (which may put it back).
    pub withdrawn: bool,
}

/// The shared `SELECT ... FROM ... JOIN ...` followed by the given SQL, as one static string.
macro_rules! select_submissions {
    ($tail:literal) => {
        concat!("SELECT s.id, s.track_id, tr.slug AS track_slug, s.team_id, t.name AS team_name, s.user_id, s.method, \
    s.description, s.paper_url, s.code_url, s.odometry_type, s.sensors, s.hardware, s.runtime_ms, s.cpu_gpu, s.ram, s.status, \
    s.error, s.hidden, s.baseline, s.flagged, s.created_at, s.started_at, s.finished_at, s.evaluator_version, s.selected, s.post_challenge, \
    s.withdrawn FROM submissions s JOIN teams t ON t.id = s.team_id JOIN tracks tr ON tr.id = s.track_id", " ", $tail)
    };
}

/// Inserts a queued submission.
#[expect(
    clippy::too_many_arguments,
    reason = "one column each; the caller is the upload service only"
)]
pub async fn insert(
    ex: impl Into<Ex<'_>>,
    id: &str,
    track_id: i64,
    team_id: i64,
    user_id: i64,
    m: &Metadata,
    baseline: bool,
    post_challenge: bool,
    idempotency_key: Option<&str>,
    now: i64,
) -> Result<(), sqlx::Error> {
    dual!(ex, sqlx::query(
        "INSERT INTO submissions (id, track_id, team_id, user_id, method, description, paper_url, code_url, odometry_type, sensors, \
         hardware, runtime_ms, cpu_gpu, ram, status, baseline, idempotency_key, created_at, post_challenge) \
         VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14, 'queued', $15, $16, $17, $18)",
    )
    .bind(id)
    .bind(track_id)
    .bind(team_id)
    .bind(user_id)
    .bind(&m.method)
    .bind(&m.description)
    .bind(&m.paper_url)
    .bind(&m.code_url)
    .bind(&m.odometry_type)
    .bind(&m.sensors)
    .bind(&m.hardware)
    .bind(&m.runtime_ms)
    .bind(&m.cpu_gpu)
    .bind(&m.ram)
    .bind(baseline)
    .bind(idempotency_key)
    .bind(now)
    .bind(post_challenge), execute)?;
    Ok(())
}

/// Records the uploaded file of one sequence.
pub async fn insert_file(
    ex: impl Into<Ex<'_>>,
    submission_id: &str,
    sequence_id: i64,
    file_name: &str,
    format: Format,
    sha256: &str,
) -> Result<(), sqlx::Error> {
    dual!(ex, sqlx::query("INSERT INTO submission_files (submission_id, sequence_id, file_name, format, sha256) VALUES ($1, $2, $3, $4, $5)")
        .bind(submission_id)
        .bind(sequence_id)
        .bind(file_name)
        .bind(format.to_string())
        .bind(sha256), execute)?;
    Ok(())
}

/// An uploaded file with its sequence's slug.
#[derive(
    Debug, Clone, PartialEq, sqlx::FromRow, serde::Serialize, serde::Deserialize, utoipa::ToSchema,
)]
pub struct FileRow {
    pub sequence_id: i64,
    pub slug: String,
    pub file_name: String,
    #[sqlx(try_from = "String")]
    #[schema(value_type = String)]
    pub format: Format,
    pub sha256: String,
}

/// The files of a submission.
pub async fn files(
    ex: impl Into<Ex<'_>>,
    submission_id: &str,
) -> Result<Vec<FileRow>, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_as(
            "SELECT f.sequence_id, q.slug, f.file_name, f.format, f.sha256 FROM submission_files f \
         JOIN sequences q ON q.id = f.sequence_id WHERE f.submission_id = $1 ORDER BY q.id",
        )
        .bind(submission_id),
        fetch_all
    )
}

/// The submission with this id.
pub async fn by_id(ex: impl Into<Ex<'_>>, id: &str) -> Result<Option<SubmissionRow>, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_as(select_submissions!("WHERE s.id = $1")).bind(id),
        fetch_optional
    )
}

/// The submission a team made with this idempotency key.
pub async fn by_idempotency_key(
    ex: impl Into<Ex<'_>>,
    team_id: i64,
    key: &str,
) -> Result<Option<SubmissionRow>, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_as(select_submissions!(
            "WHERE s.team_id = $1 AND s.idempotency_key = $2"
        ))
        .bind(team_id)
        .bind(key),
        fetch_optional
    )
}

/// A team's submissions, newest first.
pub async fn of_team(
    ex: impl Into<Ex<'_>>,
    team_id: i64,
) -> Result<Vec<SubmissionRow>, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_as(select_submissions!(
            "WHERE s.team_id = $1 ORDER BY s.created_at DESC, s.rowid DESC"
        ))
        .bind(team_id),
        fetch_all
    )
}

/// All submissions of a track, newest first (organiser views).
pub async fn of_track(
    ex: impl Into<Ex<'_>>,
    track_id: i64,
) -> Result<Vec<SubmissionRow>, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_as(select_submissions!(
            "WHERE s.track_id = $1 ORDER BY s.created_at DESC, s.rowid DESC"
        ))
        .bind(track_id),
        fetch_all
    )
}

/// Withdraws a submission from the leaderboard (or puts it back) for its team.
///
/// # Errors
/// Database errors.
pub async fn set_withdrawn(
    ex: impl Into<Ex<'_>>,
    id: &str,
    withdrawn: bool,
) -> Result<(), sqlx::Error> {
    dual!(
        ex,
        sqlx::query("UPDATE submissions SET withdrawn = $1 WHERE id = $2")
            .bind(withdrawn)
            .bind(id),
        execute
    )?;
    Ok(())
}

/// What the ranking needs of a leaderboard candidate (a `done`, not hidden submission of a
/// team not disqualified on its track), without its text: read for every candidate at every
/// build of a table.
#[derive(Debug, Clone, PartialEq, sqlx::FromRow)]
pub struct CandidateKey {
    pub id: String,
    pub team_id: i64,
    pub created_at: i64,
    pub selected: bool,
    pub post_challenge: bool,
    /// Its current scoring (whose results never change).
    pub scoring_id: Option<i64>,
}

/// The leaderboard candidates of a track, oldest first.
pub async fn candidate_keys(
    ex: impl Into<Ex<'_>>,
    track_id: i64,
) -> Result<Vec<CandidateKey>, sqlx::Error> {
    dual!(ex, sqlx::query_as(
        "SELECT s.id, s.team_id, s.created_at, s.selected, s.post_challenge, s.scoring_id FROM submissions s \
         WHERE s.track_id = $1 AND s.status = 'done' AND s.hidden = FALSE AND s.withdrawn = FALSE \
         AND NOT EXISTS (SELECT 1 FROM disqualifications d WHERE d.track_id = s.track_id AND d.team_id = s.team_id) \
         ORDER BY s.created_at, s.rowid"
    )
    .bind(track_id), fetch_all)
}

/// The submissions with these ids (any order; unknown ids are left out), in queries of at
/// most [`crate::db::IN_CHUNK`] ids.
///
/// # Errors
/// Database errors.
pub async fn by_ids(db: &crate::db::Db, ids: &[&str]) -> Result<Vec<SubmissionRow>, sqlx::Error> {
    crate::fetch_in_chunks!(db, ids, SubmissionRow, |ph| format!(
        "{} WHERE s.id IN ({ph})",
        select_submissions!("")
    ))
}

/// What the organisers' search of a track's submissions matches on, one small row each.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct SearchKey {
    pub id: String,
    pub team_name: String,
    pub method: String,
    pub status: SubmissionStatus,
}

/// The [`SearchKey`]s of a track's submissions, newest first.
///
/// # Errors
/// Database errors.
pub async fn search_keys(
    ex: impl Into<Ex<'_>>,
    track_id: i64,
) -> Result<Vec<SearchKey>, sqlx::Error> {
    dual!(ex, sqlx::query_as(
        "SELECT s.id, t.name AS team_name, s.method, s.status FROM submissions s JOIN teams t ON t.id = s.team_id \
         WHERE s.track_id = $1 ORDER BY s.created_at DESC, s.rowid DESC",
    )
    .bind(track_id), fetch_all)
}

/// A file of one of many submissions ([`files_of`]).
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct SubmissionFileRow {
    pub submission_id: String,
    #[sqlx(flatten)]
    pub file: FileRow,
}

/// The files of these submissions, by submission, then in sequence order, in queries of at
/// most [`crate::db::IN_CHUNK`] ids.
///
/// # Errors
/// Database errors.
pub async fn files_of(
    db: &crate::db::Db,
    ids: &[&str],
) -> Result<Vec<SubmissionFileRow>, sqlx::Error> {
    crate::fetch_in_chunks!(db, ids, SubmissionFileRow, |ph| format!(
        "SELECT f.submission_id, f.sequence_id, q.slug, f.file_name, f.format, f.sha256 FROM submission_files f \
         JOIN sequences q ON q.id = f.sequence_id WHERE f.submission_id IN ({ph}) ORDER BY f.submission_id, q.id"
    ))
}

/// Submissions of a team on a track that count against its limits (never cancelled ones;
/// failed ones when `failed_count`): `(since_day_start, total)`.
pub async fn quota_use(
    ex: impl Into<Ex<'_>>,
    team_id: i64,
    track_id: i64,
    day_start: i64,
    failed_count: bool,
) -> Result<(i64, i64), sqlx::Error> {
    dual!(ex, sqlx::query_as(
        "SELECT COUNT(*) FILTER (WHERE created_at >= $1), COUNT(*) FROM submissions \
         WHERE team_id = $2 AND track_id = $3 AND status <> 'cancelled' AND ($4 OR status <> 'failed')",
    )
    .bind(day_start)
    .bind(team_id)
    .bind(track_id)
    .bind(failed_count), fetch_one)
}

/// Sets or clears a submission's selection.
pub async fn set_selected(
    ex: impl Into<Ex<'_>>,
    id: &str,
    selected: bool,
) -> Result<(), sqlx::Error> {
    dual!(
        ex,
        sqlx::query("UPDATE submissions SET selected = $1 WHERE id = $2")
            .bind(selected)
            .bind(id),
        execute
    )?;
    Ok(())
}

/// Sets when a submission was made: the demo's history (entries of the past days).
///
/// # Errors
/// Database errors.
pub async fn backdate(ex: impl Into<Ex<'_>>, id: &str, created_at: i64) -> Result<(), sqlx::Error> {
    dual!(
        ex,
        sqlx::query("UPDATE submissions SET created_at = $1 WHERE id = $2")
            .bind(created_at)
            .bind(id),
        execute
    )?;
    Ok(())
}

/// How many submissions a team has selected on a track.
pub async fn selected_count(
    ex: impl Into<Ex<'_>>,
    team_id: i64,
    track_id: i64,
) -> Result<i64, sqlx::Error> {
    dual!(ex, sqlx::query_scalar(
        "SELECT COUNT(*) FROM submissions WHERE team_id = $1 AND track_id = $2 AND selected = TRUE",
    )
    .bind(team_id)
    .bind(track_id), fetch_one)
}

/// Sets the organiser flags.
pub async fn set_flags(
    ex: impl Into<Ex<'_>>,
    id: &str,
    hidden: bool,
    baseline: bool,
    flagged: bool,
) -> Result<(), sqlx::Error> {
    dual!(
        ex,
        sqlx::query(
            "UPDATE submissions SET hidden = $1, baseline = $2, flagged = $3 WHERE id = $4"
        )
        .bind(hidden)
        .bind(baseline)
        .bind(flagged)
        .bind(id),
        execute
    )?;
    Ok(())
}

/// Writes a submission's metadata (its team's or an organiser's edit).
pub async fn set_metadata(
    ex: impl Into<Ex<'_>>,
    id: &str,
    m: &crate::domain::Metadata,
) -> Result<(), sqlx::Error> {
    dual!(
        ex,
        sqlx::query(
            "UPDATE submissions SET method = $1, description = $2, paper_url = $3, code_url = $4, odometry_type = $5, \
             sensors = $6, hardware = $7, runtime_ms = $8, cpu_gpu = $9, ram = $10 WHERE id = $11"
        )
        .bind(&m.method)
        .bind(&m.description)
        .bind(&m.paper_url)
        .bind(&m.code_url)
        .bind(&m.odometry_type)
        .bind(&m.sensors)
        .bind(&m.hardware)
        .bind(&m.runtime_ms)
        .bind(&m.cpu_gpu)
        .bind(&m.ram)
        .bind(id),
        execute
    )?;
    Ok(())
}

/// One change in a submission's history, as stored.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct EditRow {
    pub at: i64,
    pub actor: String,
    pub organiser: bool,
    pub action: String,
    /// JSON: `{"field": {"before": ..., "after": ...}}`.
    pub changes: String,
}

/// Appends a change to a submission's history.
pub async fn record_edit(
    ex: impl Into<Ex<'_>>,
    id: &str,
    at: i64,
    user: &crate::db::users::UserRow,
    action: &str,
    changes: &str,
) -> Result<(), sqlx::Error> {
    dual!(
        ex,
        sqlx::query(
            "INSERT INTO submission_edits (submission_id, at, user_id, actor, organiser, action, changes) \
             VALUES ($1, $2, $3, $4, $5, $6, $7)"
        )
        .bind(id)
        .bind(at)
        .bind(user.id)
        .bind(&user.username)
        .bind(user.is_organiser)
        .bind(action)
        .bind(changes),
        execute
    )?;
    Ok(())
}

/// A submission's history of changes, oldest first.
pub async fn edits(ex: impl Into<Ex<'_>>, id: &str) -> Result<Vec<EditRow>, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_as(
            "SELECT at, actor, organiser, action, changes FROM submission_edits WHERE submission_id = $1 ORDER BY id"
        )
        .bind(id),
        fetch_all
    )
}

/// A submission's times and state, for the statistics.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct TimesRow {
    pub team_id: i64,
    pub user_id: i64,
    pub status: String,
    pub created_at: i64,
    pub started_at: Option<i64>,
    pub finished_at: Option<i64>,
}

/// Every submission's times and state: of one track, or of the challenge (`None`).
pub async fn times(
    ex: impl Into<Ex<'_>>,
    track_id: Option<i64>,
) -> Result<Vec<TimesRow>, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_as(
            "SELECT team_id, user_id, status, created_at, started_at, finished_at FROM submissions \
             WHERE CAST($1 AS BIGINT) IS NULL OR track_id = $1"
        )
        .bind(track_id),
        fetch_all
    )
}
