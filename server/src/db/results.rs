//! Per-sequence results and their history. Each completed evaluation of a submission is a
//! scoring (outcome, parameters, evaluator version, time) that owns its per-sequence results;
//! nothing is deleted when a submission is rescored. The current results of a submission are
//! those of the scoring its row points at (`submissions.scoring_id`, the newest).

use crate::db::{Ex, Tx};

use crate::domain::ResultStatus;

/// A result to store (also what a remote worker sends back).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct NewResult {
    pub sequence_id: i64,
    pub status: ResultStatus,
    /// Why the sequence failed, without a number derived from the ground truth.
    pub error: Option<String>,
    /// The full diagnosis, for organisers and `full` tracks, when it says more than `error`.
    pub error_detail: Option<String>,
    pub ate: Option<f64>,
    pub r_p: Option<f64>,
    pub r_r: Option<f64>,
    pub report: Option<String>,
}

/// A stored result with its sequence's slug.
#[derive(Debug, Clone, PartialEq, sqlx::FromRow)]
pub struct ResultRow {
    pub submission_id: String,
    pub sequence_id: i64,
    pub slug: String,
    pub status: ResultStatus,
    pub error: Option<String>,
    pub error_detail: Option<String>,
    pub ate: Option<f64>,
    pub r_p: Option<f64>,
    pub r_r: Option<f64>,
    pub report: Option<String>,
}

impl ResultRow {
    /// The failure message for a reader who may (`full`) or may not see ground-truth-derived
    /// numbers.
    pub fn error_for(&self, full: bool) -> Option<&str> {
        match (&self.error_detail, full) {
            (Some(detail), true) => Some(detail),
            _ => self.error.as_deref(),
        }
    }
}

/// One scoring of a submission, for its history.
#[derive(Debug, Clone, PartialEq, sqlx::FromRow)]
pub struct ScoringRow {
    pub id: i64,
    pub status: ResultStatus,
    pub error: Option<String>,
    /// The track's metric parameters at the time, as JSON.
    pub params: String,
    pub evaluator_version: String,
    pub created_at: i64,
    /// The robustness mode the results were computed in (COMPAT.md).
    #[sqlx(try_from = "String")]
    pub robustness_mode: slamboard_evaluator::RobustnessMode,
}

/// Records a scoring of `submission_id` with its results and makes it the current one.
/// Call inside the transaction that finishes the job.
///
/// # Errors
/// Database errors.
pub async fn record_scoring(
    tx: &mut Tx,
    submission_id: &str,
    scoring: &ScoringRow,
    results: &[NewResult],
) -> Result<i64, sqlx::Error> {
    let id: i64 = dual!(&mut *tx, sqlx::query_scalar(
        "INSERT INTO scorings (submission_id, status, error, params, evaluator_version, created_at, robustness_mode) \
         VALUES ($1, $2, $3, $4, $5, $6, $7) RETURNING id",
    )
    .bind(submission_id)
    .bind(scoring.status)
    .bind(&scoring.error)
    .bind(&scoring.params)
    .bind(&scoring.evaluator_version)
    .bind(scoring.created_at)
    .bind(scoring.robustness_mode.name()), fetch_one)?;
    for r in results {
        dual!(&mut *tx, sqlx::query(
            "INSERT INTO results (scoring_id, submission_id, sequence_id, status, error, error_detail, ate, r_p, r_r, report) \
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10)",
        )
        .bind(id)
        .bind(submission_id)
        .bind(r.sequence_id)
        .bind(r.status)
        .bind(&r.error)
        .bind(&r.error_detail)
        .bind(r.ate)
        .bind(r.r_p)
        .bind(r.r_r)
        .bind(&r.report), execute)?;
    }
    dual!(
        &mut *tx,
        sqlx::query("UPDATE submissions SET scoring_id = $1 WHERE id = $2")
            .bind(id)
            .bind(submission_id),
        execute
    )?;
    Ok(id)
}

/// `SELECT <result columns> FROM results r JOIN sequences q ` followed by the given SQL.
macro_rules! select_results {
    ($report:literal, $tail:literal) => {
        concat!(
            "SELECT r.submission_id, r.sequence_id, q.slug, r.status, r.error, r.error_detail, r.ate, r.r_p, r.r_r, ",
            $report,
            " AS report FROM results r JOIN sequences q ON q.id = r.sequence_id ",
            $tail
        )
    };
}

/// The current results of one submission (none before its first scoring).
///
/// # Errors
/// Database errors.
pub async fn of_submission(
    ex: impl Into<Ex<'_>>,
    submission_id: &str,
) -> Result<Vec<ResultRow>, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_as(select_results!(
            "r.report",
            "JOIN submissions s ON s.scoring_id = r.scoring_id WHERE s.id = $1 ORDER BY q.id"
        ))
        .bind(submission_id),
        fetch_all
    )
}

/// A result with the scoring it belongs to (history).
#[derive(Debug, Clone, PartialEq, sqlx::FromRow)]
pub struct HistoryRow {
    pub scoring_id: i64,
    #[sqlx(flatten)]
    pub result: ResultRow,
}

/// The headline results of every scoring of a submission, in one query (no reports).
///
/// # Errors
/// Database errors.
pub async fn history_of(
    ex: impl Into<Ex<'_>>,
    submission_id: &str,
) -> Result<Vec<HistoryRow>, sqlx::Error> {
    dual!(ex, sqlx::query_as(
        "SELECT r.scoring_id, r.submission_id, r.sequence_id, q.slug, r.status, r.error, r.error_detail, r.ate, r.r_p, r.r_r, \
         NULL AS report FROM results r JOIN sequences q ON q.id = r.sequence_id WHERE r.submission_id = $1 ORDER BY q.id",
    )
    .bind(submission_id), fetch_all)
}

/// One result of a scoring as the ranking reads it, with the scoring's robustness mode; a
/// scoring without results gives one row with no sequence.
#[derive(Debug, Clone, PartialEq, sqlx::FromRow)]
pub struct ScoreRow {
    pub scoring_id: i64,
    pub robustness_mode: String,
    pub sequence_id: Option<i64>,
    pub status: Option<ResultStatus>,
    pub ate: Option<f64>,
    pub r_p: Option<f64>,
    pub r_r: Option<f64>,
}

/// The headline results of these scorings (any order), in queries of at most
/// [`crate::db::IN_CHUNK`] ids.
///
/// # Errors
/// Database errors.
pub async fn scores_of(db: &crate::db::Db, scorings: &[i64]) -> Result<Vec<ScoreRow>, sqlx::Error> {
    crate::fetch_in_chunks!(db, scorings, ScoreRow, |ph| format!(
        "SELECT g.id AS scoring_id, g.robustness_mode, r.sequence_id, r.status, r.ate, r.r_p, r.r_r \
         FROM scorings g LEFT JOIN results r ON r.scoring_id = g.id WHERE g.id IN ({ph})"
    ))
}

/// The current results of these submissions, with their reports, by submission, then in
/// sequence order, in queries of at most [`crate::db::IN_CHUNK`] ids.
///
/// # Errors
/// Database errors.
pub async fn of_submissions(
    db: &crate::db::Db,
    ids: &[&str],
) -> Result<Vec<ResultRow>, sqlx::Error> {
    crate::fetch_in_chunks!(db, ids, ResultRow, |ph| format!(
        "{}JOIN submissions s ON s.scoring_id = r.scoring_id WHERE s.id IN ({ph}) ORDER BY s.id, q.id",
        select_results!("r.report", "")
    ))
}

/// Every scoring of a submission, newest first.
///
/// # Errors
/// Database errors.
pub async fn scorings_of(
    ex: impl Into<Ex<'_>>,
    submission_id: &str,
) -> Result<Vec<ScoringRow>, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_as(
            "SELECT id, status, error, params, evaluator_version, created_at, robustness_mode FROM scorings \
         WHERE submission_id = $1 ORDER BY id DESC",
        )
        .bind(submission_id),
        fetch_all
    )
}

/// The current robustness curves (`f1_v`, `f1_w` in the reports) of a submission.
///
/// # Errors
/// Database errors.
pub async fn reports_of(
    ex: impl Into<Ex<'_>>,
    submission_id: &str,
) -> Result<Vec<(String, Option<String>)>, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_as(
            "SELECT q.slug, r.report FROM results r JOIN sequences q ON q.id = r.sequence_id \
         JOIN submissions s ON s.scoring_id = r.scoring_id WHERE s.id = $1 ORDER BY q.id",
        )
        .bind(submission_id),
        fetch_all
    )
}

/// How many scorings a submission has had (its first is 1).
pub async fn scoring_count(ex: impl Into<Ex<'_>>, submission: &str) -> Result<i64, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_scalar("SELECT COUNT(*) FROM scorings WHERE submission_id = $1")
            .bind(submission),
        fetch_one
    )
}
