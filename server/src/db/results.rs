//! Per-sequence results.

use sqlx::SqliteExecutor;

/// A result to store.
#[derive(Debug, Clone, PartialEq)]
pub struct NewResult {
    pub sequence_id: i64,
    pub status: &'static str,
    pub error: Option<String>,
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
    pub status: String,
    pub error: Option<String>,
    pub ate: Option<f64>,
    pub r_p: Option<f64>,
    pub r_r: Option<f64>,
    pub report: Option<String>,
    pub params: String,
    pub evaluator_version: String,
}

/// Replaces the results of a submission.
pub async fn delete_of(
    ex: impl SqliteExecutor<'_>,
    submission_id: &str,
) -> Result<(), sqlx::Error> {
    sqlx::query("DELETE FROM results WHERE submission_id = ?")
        .bind(submission_id)
        .execute(ex)
        .await?;
    Ok(())
}

/// Stores one result.
pub async fn insert(
    ex: impl SqliteExecutor<'_>,
    submission_id: &str,
    r: &NewResult,
    params: &str,
    evaluator_version: &str,
    now: i64,
) -> Result<(), sqlx::Error> {
    sqlx::query(
        "INSERT INTO results (submission_id, sequence_id, status, error, ate, r_p, r_r, report, params, evaluator_version, created_at) \
         VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
    )
    .bind(submission_id)
    .bind(r.sequence_id)
    .bind(r.status)
    .bind(&r.error)
    .bind(r.ate)
    .bind(r.r_p)
    .bind(r.r_r)
    .bind(&r.report)
    .bind(params)
    .bind(evaluator_version)
    .bind(now)
    .execute(ex)
    .await?;
    Ok(())
}

/// The shared `SELECT ... FROM ... JOIN ...` followed by the given SQL, as one static string.
macro_rules! select_results {
    ($tail:literal) => {
        concat!("SELECT r.submission_id, r.sequence_id, q.slug, r.status, r.error, r.ate, r.r_p, r.r_r, r.report, r.params, \
    r.evaluator_version FROM results r JOIN sequences q ON q.id = r.sequence_id", " ", $tail)
    };
}

/// The results of one submission.
pub async fn of_submission(
    ex: impl SqliteExecutor<'_>,
    submission_id: &str,
) -> Result<Vec<ResultRow>, sqlx::Error> {
    sqlx::query_as(select_results!("WHERE r.submission_id = ? ORDER BY q.id"))
        .bind(submission_id)
        .fetch_all(ex)
        .await
}

/// The headline results of every ranked candidate of a track (no reports: they are large).
pub async fn of_ranked_candidates(
    ex: impl SqliteExecutor<'_>,
    track_id: i64,
) -> Result<Vec<ResultRow>, sqlx::Error> {
    sqlx::query_as(
        "SELECT r.submission_id, r.sequence_id, q.slug, r.status, r.error, r.ate, r.r_p, r.r_r, NULL AS report, r.params, \
         r.evaluator_version FROM results r JOIN sequences q ON q.id = r.sequence_id JOIN submissions s ON s.id = r.submission_id \
         WHERE s.track_id = ? AND s.status = 'done' AND s.hidden = 0",
    )
    .bind(track_id)
    .fetch_all(ex)
    .await
}

/// The robustness curves (`f1_v`, `f1_w` from the reports) of chosen submissions.
pub async fn reports_of(
    ex: impl SqliteExecutor<'_>,
    submission_id: &str,
) -> Result<Vec<(String, Option<String>)>, sqlx::Error> {
    sqlx::query_as("SELECT q.slug, r.report FROM results r JOIN sequences q ON q.id = r.sequence_id WHERE r.submission_id = ? ORDER BY q.id")
        .bind(submission_id)
        .fetch_all(ex)
        .await
}
