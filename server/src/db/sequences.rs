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
}

fn public_split() -> crate::domain::Split {
    crate::domain::Split::Public
}

/// `SELECT <columns> FROM sequences ` followed by the given SQL, as one static string.
macro_rules! select_sequences {
    ($tail:literal) => {
        concat!("SELECT ", "id, track_id, slug, name, category, description, gt_format, gt_sha256, times_sha256, poses, duration_s, length_m, created_at, split", " FROM sequences ", $tail)
    };
}

/// Inserts a sequence (its `id` is ignored).
pub async fn insert(ex: impl Into<Ex<'_>>, s: &SequenceRow) -> Result<i64, sqlx::Error> {
    dual!(ex, sqlx::query_scalar(
        "INSERT INTO sequences (track_id, slug, name, category, description, gt_format, gt_sha256, times_sha256, poses, duration_s, length_m, created_at, split) \
         VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13) RETURNING id",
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

/// The sequences of a track in creation order (the column order of its tables).
pub async fn of_track(
    ex: impl Into<Ex<'_>>,
    track_id: i64,
) -> Result<Vec<SequenceRow>, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_as(select_sequences!("WHERE track_id = $1 ORDER BY id")).bind(track_id),
        fetch_all
    )
}

/// Every sequence of every track, by track then creation order (one query for a listing).
pub async fn all(ex: impl Into<Ex<'_>>) -> Result<Vec<SequenceRow>, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_as(select_sequences!("ORDER BY track_id, id")),
        fetch_all
    )
}
