//! Sequences of a track and their hidden ground truth (by hash in the GT store).

use crate::db::Ex;
use slamboard_evaluator::formats::Format;

/// A row of `sequences` (also what a remote worker is sent of its job's sequences).
#[derive(
    Debug, Clone, PartialEq, sqlx::FromRow, serde::Serialize, serde::Deserialize, utoipa::ToSchema,
)]
pub struct SequenceRow {
    pub id: i64,
    pub track_id: i64,
    pub slug: String,
    pub name: String,
    pub category: String,
    pub description: String,
    #[sqlx(try_from = "String")]
    #[schema(value_type = String)]
    pub gt_format: Format,
    pub gt_sha256: String,
    pub times_sha256: Option<String>,
    pub poses: i64,
    pub duration_s: Option<f64>,
    pub length_m: f64,
    pub created_at: i64,
    /// `public` or `private` (shown and ranked only after the track's reveal).
    #[serde(default = "public_split")]
    pub split: crate::domain::Split,
    /// The column order of the track's tables (1, 2, ...; ties by creation).
    #[serde(default)]
    pub position: i64,
    /// Left out of ranking, uploads and scoring; kept with its results in their history.
    #[serde(default)]
    pub retired: bool,
    /// Where its sensor data can be downloaded (`http(s)://`, set by organisers; `""`: none).
    #[serde(default)]
    pub data_url: String,
}

fn public_split() -> crate::domain::Split {
    crate::domain::Split::Public
}

/// `SELECT <columns> FROM sequences ` followed by the given SQL, as one static string.
macro_rules! select_sequences {
    ($tail:literal) => {
        concat!("SELECT ", "id, track_id, slug, name, category, description, gt_format, gt_sha256, times_sha256, poses, duration_s, length_m, created_at, split, position, retired, data_url", " FROM sequences ", $tail)
    };
}

/// Inserts a sequence (its `id` and `position` are ignored: it goes last, not retired).
pub async fn insert(ex: impl Into<Ex<'_>>, s: &SequenceRow) -> Result<i64, sqlx::Error> {
    dual!(ex, sqlx::query_scalar(
        "INSERT INTO sequences (track_id, slug, name, category, description, gt_format, gt_sha256, times_sha256, poses, duration_s, length_m, created_at, split, position) \
         VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, \
         (SELECT COALESCE(MAX(position), 0) + 1 FROM sequences WHERE track_id = $1)) RETURNING id",
    )
    .bind(s.track_id)
    .bind(&s.slug)
    .bind(&s.name)
    .bind(&s.category)
    .bind(&s.description)
    .bind(s.gt_format.to_string())
    .bind(&s.gt_sha256)
    .bind(&s.times_sha256)
    .bind(s.poses)
    .bind(s.duration_s)
    .bind(s.length_m)
    .bind(s.created_at)
    .bind(s.split), fetch_one)
}

/// The sequences of a track that are not retired, in the column order of its tables.
pub async fn of_track(
    ex: impl Into<Ex<'_>>,
    track_id: i64,
) -> Result<Vec<SequenceRow>, sqlx::Error> {
    let mut all = with_retired(ex, track_id).await?;
    all.retain(|s| !s.retired);
    Ok(all)
}

/// Every sequence of a track, the retired ones too, in column order.
pub async fn with_retired(
    ex: impl Into<Ex<'_>>,
    track_id: i64,
) -> Result<Vec<SequenceRow>, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_as(select_sequences!(
            "WHERE track_id = $1 ORDER BY position, id"
        ))
        .bind(track_id),
        fetch_all
    )
}

/// Every sequence of every track (retired ones too), by track then column order (one query
/// for a listing).
pub async fn all(ex: impl Into<Ex<'_>>) -> Result<Vec<SequenceRow>, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_as(select_sequences!("ORDER BY track_id, position, id")),
        fetch_all
    )
}

/// Writes a sequence's name, category, description, position, split, retired flag and data
/// link.
pub async fn update(ex: impl Into<Ex<'_>>, s: &SequenceRow) -> Result<(), sqlx::Error> {
    dual!(ex, sqlx::query(
        "UPDATE sequences SET name = $1, category = $2, description = $3, position = $4, split = $5, retired = $6, data_url = $7 WHERE id = $8",
    )
    .bind(&s.name)
    .bind(&s.category)
    .bind(&s.description)
    .bind(s.position)
    .bind(s.split)
    .bind(s.retired)
    .bind(&s.data_url)
    .bind(s.id), execute)?;
    Ok(())
}

/// Points a sequence at a new ground truth (its file hashes and the numbers computed from it).
pub async fn replace_ground_truth(
    ex: impl Into<Ex<'_>>,
    s: &SequenceRow,
) -> Result<(), sqlx::Error> {
    dual!(ex, sqlx::query(
        "UPDATE sequences SET gt_format = $1, gt_sha256 = $2, times_sha256 = $3, poses = $4, duration_s = $5, length_m = $6 WHERE id = $7",
    )
    .bind(s.gt_format.to_string())
    .bind(&s.gt_sha256)
    .bind(&s.times_sha256)
    .bind(s.poses)
    .bind(s.duration_s)
    .bind(s.length_m)
    .bind(s.id), execute)?;
    Ok(())
}

/// How many results (of any scoring, current or past) a sequence has.
pub async fn result_count(ex: impl Into<Ex<'_>>, id: i64) -> Result<i64, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_scalar("SELECT COUNT(*) FROM results WHERE sequence_id = $1").bind(id),
        fetch_one
    )
}

/// Deletes a sequence (the caller checked that it has no results).
pub async fn delete(ex: impl Into<Ex<'_>>, id: i64) -> Result<bool, sqlx::Error> {
    let n = dual!(
        ex,
        sqlx::query("DELETE FROM sequences WHERE id = $1").bind(id),
        execute
    )?;
    Ok(n > 0)
}
