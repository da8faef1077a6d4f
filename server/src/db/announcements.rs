//! Organisers' announcements, optionally for one track.

use crate::db::Ex;

/// An announcement with its track's slug (`None`: the whole challenge).
#[derive(Debug, Clone, PartialEq, sqlx::FromRow)]
pub struct AnnouncementRow {
    pub id: i64,
    pub track_id: Option<i64>,
    pub track_slug: Option<String>,
    pub title: String,
    pub body: String,
    pub created_at: i64,
}

/// Stores an announcement; its id.
pub async fn insert(
    ex: impl Into<Ex<'_>>,
    track_id: Option<i64>,
    title: &str,
    body: &str,
    created_by: Option<i64>,
    now: i64,
) -> Result<i64, sqlx::Error> {
    dual!(ex, sqlx::query_scalar("INSERT INTO announcements (track_id, title, body, created_by, created_at) VALUES ($1, $2, $3, $4, $5) RETURNING id")
        .bind(track_id)
        .bind(title)
        .bind(body)
        .bind(created_by)
        .bind(now), fetch_one)
}

/// The newest `limit` announcements a reader may see, newest first: the challenge's and, with
/// `track_id`, that track's only (else every track's); a hidden track's only for organisers.
pub async fn list(
    ex: impl Into<Ex<'_>>,
    track_id: Option<i64>,
    organiser: bool,
    limit: i64,
) -> Result<Vec<AnnouncementRow>, sqlx::Error> {
    dual!(ex, sqlx::query_as(
        "SELECT a.id, a.track_id, t.slug AS track_slug, a.title, a.body, a.created_at FROM announcements a \
         LEFT JOIN tracks t ON t.id = a.track_id \
         WHERE (a.track_id IS NULL OR t.visibility = 'public' OR $1) AND (CAST($2 AS BIGINT) IS NULL OR a.track_id IS NULL OR a.track_id = $2) \
         ORDER BY a.created_at DESC, a.id DESC LIMIT $3",
    )
    .bind(organiser)
    .bind(track_id)
    .bind(limit), fetch_all)
}

/// One announcement a reader may see (a hidden track's only for organisers).
pub async fn by_id(
    ex: impl Into<Ex<'_>>,
    id: i64,
    organiser: bool,
) -> Result<Option<AnnouncementRow>, sqlx::Error> {
    dual!(ex, sqlx::query_as(
        "SELECT a.id, a.track_id, t.slug AS track_slug, a.title, a.body, a.created_at FROM announcements a \
         LEFT JOIN tracks t ON t.id = a.track_id \
         WHERE a.id = $1 AND (a.track_id IS NULL OR t.visibility = 'public' OR $2)",
    )
    .bind(id)
    .bind(organiser), fetch_optional)
}

/// Deletes an announcement; what it was (`None` when there was none). Call it inside a
/// transaction.
pub async fn delete(
    tx: &mut crate::db::Tx,
    id: i64,
) -> Result<Option<AnnouncementRow>, sqlx::Error> {
    let row: Option<AnnouncementRow> = dual!(&mut *tx, sqlx::query_as(
        "SELECT a.id, a.track_id, t.slug AS track_slug, a.title, a.body, a.created_at FROM announcements a \
         LEFT JOIN tracks t ON t.id = a.track_id WHERE a.id = $1",
    )
    .bind(id), fetch_optional)?;
    if row.is_some() {
        dual!(
            &mut *tx,
            sqlx::query("DELETE FROM announcements WHERE id = $1").bind(id),
            execute
        )?;
    }
    Ok(row)
}
