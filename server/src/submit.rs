//! Accepting a submission (SPEC 5, 8): checks of window, quota and idempotency, then the
//! files, the submission and its queue entry are committed together before the 202.

use crate::auth::{TeamMember, random_id};
use crate::clock::{rfc3339, utc_day_start};
use crate::db::jobs;
use crate::db::submissions::{self, Metadata, SubmissionRow};
use crate::db::tracks::TrackRow;
use crate::error::{ApiError, ApiResult};
use crate::state::AppState;
use crate::store::Kind;
use crate::upload::AcceptedFile;

/// Refuses a submission outside the track's open window (409).
///
/// # Errors
/// [`ApiError::Conflict`] naming the window.
pub fn check_window(track: &TrackRow, now: i64) -> ApiResult<()> {
    if let Some(opens) = track.opens_at
        && now < opens
    {
        return Err(ApiError::Conflict(format!(
            "track '{}' opens at {}",
            track.slug,
            rfc3339(opens)
        )));
    }
    if let Some(closes) = track.closes_at
        && now >= closes
    {
        return Err(ApiError::Conflict(format!(
            "track '{}' closed at {}",
            track.slug,
            rfc3339(closes)
        )));
    }
    Ok(())
}

/// Refuses a submission over the track's daily (UTC) or total limit (429). Failed and
/// cancelled submissions do not count.
///
/// # Errors
/// [`ApiError::TooManyRequests`], with `Retry-After` until the next UTC midnight for the
/// daily limit.
pub async fn check_quota(
    ex: impl sqlx::SqliteExecutor<'_>,
    track: &TrackRow,
    team_id: i64,
    now: i64,
) -> ApiResult<()> {
    let day_start = utc_day_start(now);
    let (today, total) = submissions::quota_use(ex, team_id, track.id, day_start).await?;
    if let Some(limit) = track.total_limit
        && total >= limit
    {
        return Err(ApiError::TooManyRequests {
            message: format!(
                "your team has used all {limit} submissions of track '{}'",
                track.slug
            ),
            retry_after_s: None,
        });
    }
    if let Some(limit) = track.daily_limit
        && today >= limit
    {
        let next = day_start + 86_400_000;
        return Err(ApiError::TooManyRequests {
            message: format!(
                "your team has used its {limit} submissions of today (UTC) on track '{}'; the next one is possible at {}",
                track.slug,
                rfc3339(next)
            ),
            retry_after_s: Some(u64::try_from((next - now).div_euclid(1000)).unwrap_or(0) + 1),
        });
    }
    Ok(())
}

/// The submission a team already made with this `Idempotency-Key`, if any.
///
/// # Errors
/// Database errors.
pub async fn existing(
    state: &AppState,
    team_id: i64,
    key: Option<&str>,
) -> ApiResult<Option<SubmissionRow>> {
    match key {
        Some(k) => Ok(submissions::by_idempotency_key(state.db.pool(), team_id, k).await?),
        None => Ok(None),
    }
}

/// Stores validated files and creates the queued submission, all or nothing; returns its id.
///
/// # Errors
/// 409 / 429 when the window or quota no longer allow it (checked again inside the
/// transaction), database and storage errors.
pub async fn create(
    state: &AppState,
    who: &TeamMember,
    track: &TrackRow,
    metadata: &Metadata,
    files: Vec<AcceptedFile>,
    idempotency_key: Option<&str>,
    baseline: bool,
) -> ApiResult<String> {
    let store = state.store.clone();
    // Files first: content-addressed, so a file stored for a transaction that then fails is
    // harmless, while a committed submission always finds its files.
    let stored = tokio::task::spawn_blocking(move || {
        files
            .into_iter()
            .map(|f| {
                let sha = f.upload.sha256.clone();
                store
                    .persist(Kind::Upload, f.upload)
                    .map(|_| (f.sequence_id, f.file_name, f.format.to_string(), sha))
            })
            .collect::<std::io::Result<Vec<_>>>()
    })
    .await
    .map_err(ApiError::internal)?
    .map_err(crate::error::storage_error)?;
    let now = state.now();
    let id = random_id();
    let mut tx = state.db.begin_write().await?;
    if let Some(prev) =
        submissions::by_idempotency_key(&mut *tx, who.team.id, idempotency_key.unwrap_or("\u{0}"))
            .await?
    {
        return Ok(prev.id);
    }
    check_window(track, now)?;
    check_quota(&mut *tx, track, who.team.id, now).await?;
    submissions::insert(
        &mut *tx,
        &id,
        track.id,
        who.team.id,
        who.user.id,
        metadata,
        baseline,
        idempotency_key,
        now,
    )
    .await?;
    for (sequence_id, name, format, sha) in &stored {
        submissions::insert_file(&mut *tx, &id, *sequence_id, name, format, sha).await?;
    }
    jobs::enqueue(&mut *tx, &id, now).await?;
    tx.commit().await?;
    state.jobs_ready.notify_one();
    tracing::info!(submission.id = %id, track = %track.slug, team = %who.team.name, files = stored.len(), "submission queued");
    Ok(id)
}
