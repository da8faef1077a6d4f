//! A track's sample submission (`/tracks/{track}/sample.zip`): a zip of one file per sequence,
//! named as uploads must be, so that a newcomer sees the layout and can submit it at once.
//!
//! The demo stores a sample of real (synthetic-demo) estimates per track at seeding, which
//! scores like an entry. Any other track gets a layout sample: three placeholder poses per
//! sequence, built from the slugs alone, never from the ground truth (SPEC 7), which is why it
//! does not match any sequence's time span and fails if submitted (its README says so).

use std::io::Write;

use crate::db::sequences::SequenceRow;
use crate::db::settings;
use crate::db::tracks::TrackRow;
use crate::error::{ApiError, ApiResult};
use crate::state::AppState;
use crate::store::Kind;

/// The settings key of a track's stored sample (the SHA-256 of an upload in the store).
fn key(track_slug: &str) -> String {
    format!("sample_zip:{track_slug}")
}

/// A zip of `(file name, text)` entries, deflated.
///
/// # Errors
/// Internal errors only (writing to memory).
pub fn zip_of(files: &[(String, String)]) -> ApiResult<Vec<u8>> {
    let mut zip = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let options = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated);
    for (name, text) in files {
        zip.start_file(name.as_str(), options)
            .map_err(ApiError::internal)?;
        zip.write_all(text.as_bytes()).map_err(ApiError::internal)?;
    }
    Ok(zip.finish().map_err(ApiError::internal)?.into_inner())
}

/// Keeps `bytes` as track `slug`'s sample.
///
/// # Errors
/// Store or database errors.
pub async fn store(state: &AppState, slug: &str, bytes: &[u8]) -> ApiResult<()> {
    let sha = state
        .store
        .put_bytes(Kind::Upload, bytes)
        .await
        .map_err(ApiError::internal)?;
    settings::set(&state.db, &key(slug), &sha).await?;
    Ok(())
}

/// The layout sample of a track without a stored one.
///
/// # Errors
/// Internal errors only.
pub fn layout(track: &TrackRow, seqs: &[SequenceRow]) -> ApiResult<Vec<u8>> {
    let files: Vec<(String, String)> = seqs
        .iter()
        .map(|s| {
            (
                format!("{}.txt", s.slug),
                format!(
                    "{}0.0 0.0 0.0 0.0 0.0 0.0 0.0 1.0\n0.1 0.1 0.0 0.0 0.0 0.0 0.0 1.0\n0.2 0.2 0.0 0.0 0.0 0.0 0.0 1.0\n",
                    header(track, seqs, &s.slug, false)
                ),
            )
        })
        .collect();
    zip_of(&files)
}

/// The comment lines at the head of each file of a sample (a zip may hold only trajectory
/// files, so the explanation travels in them; `#` lines are comments in TUM files).
pub fn header(track: &TrackRow, seqs: &[SequenceRow], slug: &str, scores: bool) -> String {
    let list: Vec<&str> = seqs.iter().map(|s| s.slug.as_str()).collect();
    let what = if scores {
        "# These are estimates of a made-up method on the demo's synthetic sequences: they score.\n"
    } else {
        "# The poses are placeholders that match no sequence's time span: replace them with your\n\
         # estimate. Submitted as it is, the sequence fails (and may use up the quota).\n"
    };
    format!(
        "# Sample submission for track '{}' ({}), sequence '{slug}'.\n\
         # One file per sequence, named <sequence>.txt (TUM or KITTI) or <sequence>.csv (EuRoC),\n\
         # in one zip or uploaded one by one: {}. A missing sequence makes the entry incomplete.\n\
         {what}# TUM: timestamp tx ty tz qx qy qz qw\n",
        track.slug,
        track.name,
        list.join(", "),
    )
}

/// Track `track`'s sample: the stored one, else its layout sample.
///
/// # Errors
/// Store or database errors.
pub async fn for_track(state: &AppState, track: &TrackRow) -> ApiResult<Vec<u8>> {
    if let Some(sha) = settings::get(&state.db, &key(&track.slug)).await? {
        state
            .store
            .ensure(&[(Kind::Upload, sha.as_str())])
            .await
            .map_err(ApiError::internal)?;
        let path = state.store.path(Kind::Upload, &sha);
        return tokio::fs::read(path).await.map_err(ApiError::internal);
    }
    let seqs = crate::db::sequences::of_track(&state.db, track.id).await?;
    layout(track, &seqs)
}
