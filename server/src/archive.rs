//! One zip of every submission of a track, for organisers: to archive a challenge and to check
//! the winners' files. It holds `submissions.csv` (one line per submission: id, team, state,
//! times, flags and the Table 2 metadata), `results.json` (each submission's current results
//! per sequence, with the full `slamboard eval --json` reports) and `files/<id>/<sequence>.<ext>`
//! (the uploaded trajectories as stored). Entry names are built from ids and sequence slugs
//! only (both checked characters), never from the names the files were uploaded under, so the
//! zip unpacks safely anywhere. The zip is written to an anonymous temporary file off the async
//! executor, then streamed.

use std::io::{Seek, Write};

use serde_json::{Map, Value, json};
use slamboard_evaluator::formats::Format;

use crate::db::results;
use crate::db::submissions::{self, SubmissionRow};
use crate::db::tracks::TrackRow;
use crate::error::{ApiError, ApiResult};
use crate::state::AppState;
use crate::store::Kind;

/// The extension a stored file gets in the zip.
fn extension(format: Format) -> &'static str {
    match format {
        Format::Euroc => "csv",
        _ => "txt",
    }
}

/// The CSV of the submissions: fixed columns, then each metadata field.
fn csv(subs: &[SubmissionRow]) -> String {
    let field = crate::leaderboard::csv_field;
    let metadata = |s: &SubmissionRow| match serde_json::to_value(&s.metadata) {
        Ok(Value::Object(m)) => m,
        _ => Map::new(),
    };
    let names: Vec<String> = subs
        .first()
        .map(|s| metadata(s).keys().cloned().collect())
        .unwrap_or_default();
    let mut out = String::from(
        "id,team,status,error,created_at,finished_at,hidden,baseline,flagged,selected,post_challenge",
    );
    for n in &names {
        out.push(',');
        out.push_str(n);
    }
    out.push('\n');
    for s in subs {
        let time = |t: Option<i64>| t.map(crate::clock::rfc3339).unwrap_or_default();
        let cells = [
            s.id.clone(),
            s.team_name.clone(),
            s.status.to_string(),
            s.error.clone().unwrap_or_default(),
            time(Some(s.created_at)),
            time(s.finished_at),
            s.hidden.to_string(),
            s.baseline.to_string(),
            s.flagged.to_string(),
            s.selected.to_string(),
            s.post_challenge.to_string(),
        ];
        let m = metadata(s);
        let extra = names.iter().map(|n| match m.get(n) {
            Some(Value::String(v)) => v.clone(),
            Some(Value::Null) | None => String::new(),
            Some(other) => other.to_string(),
        });
        let line: Vec<String> = cells.into_iter().chain(extra).map(|c| field(&c)).collect();
        out.push_str(&line.join(","));
        out.push('\n');
    }
    out
}

/// A zip being written to an anonymous temporary file, and the options of its entries
/// (deflated, large files allowed).
fn new_zip() -> std::io::Result<(zip::ZipWriter<std::fs::File>, zip::write::SimpleFileOptions)> {
    let options = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated)
        .large_file(true);
    Ok((zip::ZipWriter::new(tempfile::tempfile()?), options))
}

/// Makes the uploads of these hashes local (a bucket's are fetched into the cache).
async fn fetch_uploads(state: &AppState, hashes: impl Iterator<Item = &str>) -> ApiResult<()> {
    let needed: Vec<(Kind, &str)> = hashes.map(|h| (Kind::Upload, h)).collect();
    state
        .store
        .ensure(&needed)
        .await
        .map_err(crate::error::storage_error)
}

/// A piece of the zip, sent to the thread that writes it.
enum Piece {
    /// Starts an entry of this name.
    Entry(String),
    /// Bytes of the current entry.
    Bytes(Vec<u8>),
    /// The whole content of this file, as the current entry's.
    File(std::path::PathBuf),
}

/// Writes the zip of `track`'s submissions to a temporary file, rewound; how many
/// submissions it holds.
///
/// Its cost grows with the track, never with a query per submission: the submissions are
/// read once (for the CSV), their results and files [`crate::db::IN_CHUNK`] submissions at a
/// time, and each chunk is handed to the writing thread as soon as it is read, so the memory
/// held is one chunk's reports, not the track's.
///
/// # Errors
/// Database and storage errors.
pub async fn track_zip(state: &AppState, track: &TrackRow) -> ApiResult<(std::fs::File, usize)> {
    let subs = submissions::of_track(&state.db, track.id).await?;
    let csv = csv(&subs);
    let heads: Vec<(String, Value)> = subs
        .into_iter()
        .map(|s| (s.id, json!({"team": s.team_name, "status": s.status})))
        .collect();
    let count = heads.len();
    let (tx, mut rx) = tokio::sync::mpsc::channel::<Piece>(8);
    let writer = tokio::task::spawn_blocking(move || -> std::io::Result<std::fs::File> {
        let (mut zip, options) = new_zip()?;
        while let Some(piece) = rx.blocking_recv() {
            match piece {
                Piece::Entry(name) => zip.start_file(name, options)?,
                Piece::Bytes(b) => zip.write_all(&b)?,
                Piece::File(path) => {
                    std::io::copy(&mut std::fs::File::open(path)?, &mut zip)?;
                }
            }
        }
        let mut file = zip.finish()?;
        file.rewind()?;
        Ok(file)
    });
    let fed = feed(state, &tx, csv, &heads).await;
    drop(tx);
    let written = writer.await.map_err(ApiError::internal)?;
    // A write error ends the writer, which ends the feed: the writer's error is the cause.
    let file = written.map_err(crate::error::storage_error)?;
    fed?;
    Ok((file, count))
}

/// Sends the zip's pieces: the CSV, `results.json` chunk by chunk, then every file.
async fn feed(
    state: &AppState,
    tx: &tokio::sync::mpsc::Sender<Piece>,
    csv: String,
    heads: &[(String, Value)],
) -> ApiResult<()> {
    let send = |piece: Piece| async move {
        tx.send(piece)
            .await
            .map_err(|_| ApiError::internal("the zip's writer stopped"))
    };
    send(Piece::Entry("submissions.csv".into())).await?;
    send(Piece::Bytes(csv.into_bytes())).await?;
    send(Piece::Entry("results.json".into())).await?;
    let mut text = String::from("{");
    let mut first = true;
    for chunk in heads.chunks(crate::db::IN_CHUNK) {
        let ids: Vec<&str> = chunk.iter().map(|(id, _)| id.as_str()).collect();
        let mut by_id: std::collections::HashMap<String, Map<String, Value>> =
            std::collections::HashMap::new();
        for r in results::of_submissions(&state.db, &ids).await? {
            let report = r
                .report
                .as_deref()
                .and_then(|t| serde_json::from_str::<Value>(t).ok())
                .unwrap_or(Value::Null);
            by_id.entry(r.submission_id.clone()).or_default().insert(
                r.slug.clone(),
                json!({"status": r.status, "error": r.error_for(true), "ate": r.ate, "r_p": r.r_p, "r_r": r.r_r, "report": report}),
            );
        }
        for (id, head) in chunk {
            let mut entry = head.clone();
            entry["sequences"] = Value::Object(by_id.remove(id).unwrap_or_default());
            text.push_str(if first { "\n" } else { ",\n" });
            first = false;
            text.push_str(&serde_json::to_string(id).map_err(ApiError::internal)?);
            text.push_str(": ");
            text.push_str(&serde_json::to_string(&entry).map_err(ApiError::internal)?);
        }
        send(Piece::Bytes(std::mem::take(&mut text).into_bytes())).await?;
    }
    send(Piece::Bytes(b"\n}\n".to_vec())).await?;
    for chunk in heads.chunks(crate::db::IN_CHUNK) {
        let ids: Vec<&str> = chunk.iter().map(|(id, _)| id.as_str()).collect();
        let files = submissions::files_of(&state.db, &ids).await?;
        fetch_uploads(state, files.iter().map(|f| f.file.sha256.as_str())).await?;
        for f in &files {
            let name = format!(
                "files/{}/{}.{}",
                f.submission_id,
                f.file.slug,
                extension(f.file.format)
            );
            send(Piece::Entry(name)).await?;
            send(Piece::File(state.store.path(Kind::Upload, &f.file.sha256))).await?;
        }
    }
    Ok(())
}

/// One submission's files as its team uploaded them, in a zip of `<sequence>.<ext>` entries
/// (named from the slugs), written to a temporary file off the executor and rewound: the
/// download of a team's own upload, for its team and organisers.
///
/// # Errors
/// Database and storage errors.
pub async fn submission_zip(state: &AppState, id: &str) -> ApiResult<std::fs::File> {
    let files = submissions::files(&state.db, id).await?;
    fetch_uploads(state, files.iter().map(|f| f.sha256.as_str())).await?;
    let entries: Vec<(String, std::path::PathBuf)> = files
        .iter()
        .map(|f| {
            (
                format!("{}.{}", f.slug, extension(f.format)),
                state.store.path(Kind::Upload, &f.sha256),
            )
        })
        .collect();
    let written = tokio::task::spawn_blocking(move || -> std::io::Result<std::fs::File> {
        let (mut zip, options) = new_zip()?;
        for (name, path) in entries {
            zip.start_file(name, options)?;
            std::io::copy(&mut std::fs::File::open(path)?, &mut zip)?;
        }
        let mut file = zip.finish()?;
        file.rewind()?;
        Ok(file)
    })
    .await
    .map_err(ApiError::internal)?;
    written.map_err(crate::error::storage_error)
}

/// A zip written by this module as a download named `name` (`Content-Disposition:
/// attachment`, never cached), streamed from its file.
///
/// # Errors
/// Storage errors (its size).
pub fn zip_download(file: std::fs::File, name: &str) -> ApiResult<axum::response::Response> {
    use axum::response::IntoResponse;
    let len = file.metadata().map_err(crate::error::storage_error)?.len();
    let body = axum::body::Body::from_stream(tokio_util::io::ReaderStream::new(
        tokio::fs::File::from_std(file),
    ));
    let header = axum::http::header::HeaderName::from_static;
    Ok((
        [
            (header("content-type"), crate::routes::ZIP.to_owned()),
            (header("content-length"), len.to_string()),
            (
                header("content-disposition"),
                format!("attachment; filename=\"{name}\""),
            ),
            (header("cache-control"), "no-store".to_owned()),
        ],
        body,
    )
        .into_response())
}
