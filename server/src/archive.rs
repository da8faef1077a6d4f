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

/// Writes the zip of `track`'s submissions to a temporary file, rewound; how many
/// submissions it holds.
///
/// # Errors
/// Database and storage errors.
pub async fn track_zip(state: &AppState, track: &TrackRow) -> ApiResult<(std::fs::File, usize)> {
    let subs = submissions::of_track(&state.db, track.id).await?;
    let mut files = Vec::new();
    let mut results_json = Map::new();
    for s in &subs {
        for f in submissions::files(&state.db, &s.id).await? {
            files.push((s.id.clone(), f));
        }
        let mut seqs = Map::new();
        for r in results::of_submission(&state.db, &s.id).await? {
            let report = r
                .report
                .as_deref()
                .and_then(|t| serde_json::from_str::<Value>(t).ok())
                .unwrap_or(Value::Null);
            seqs.insert(
                r.slug.clone(),
                json!({"status": r.status, "error": r.error_for(true), "ate": r.ate, "r_p": r.r_p, "r_r": r.r_r, "report": report}),
            );
        }
        results_json.insert(
            s.id.clone(),
            json!({"team": s.team_name, "status": s.status, "sequences": seqs}),
        );
    }
    let needed: Vec<(Kind, &str)> = files
        .iter()
        .map(|(_, f)| (Kind::Upload, f.sha256.as_str()))
        .collect();
    state
        .store
        .ensure(&needed)
        .await
        .map_err(crate::error::storage_error)?;
    let entries: Vec<(String, std::path::PathBuf)> = files
        .iter()
        .map(|(id, f)| {
            (
                format!("files/{id}/{}.{}", f.slug, extension(f.format)),
                state.store.path(Kind::Upload, &f.sha256),
            )
        })
        .collect();
    let csv = csv(&subs);
    let results =
        serde_json::to_vec_pretty(&Value::Object(results_json)).map_err(ApiError::internal)?;
    let count = subs.len();
    let file = tokio::task::spawn_blocking(move || -> std::io::Result<std::fs::File> {
        let mut zip = zip::ZipWriter::new(tempfile::tempfile()?);
        let options = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Deflated)
            .large_file(true);
        zip.start_file("submissions.csv", options)?;
        zip.write_all(csv.as_bytes())?;
        zip.start_file("results.json", options)?;
        zip.write_all(&results)?;
        for (name, path) in entries {
            zip.start_file(name, options)?;
            std::io::copy(&mut std::fs::File::open(path)?, &mut zip)?;
        }
        let mut file = zip.finish()?;
        file.rewind()?;
        Ok(file)
    })
    .await
    .map_err(ApiError::internal)?
    .map_err(crate::error::storage_error)?;
    Ok((file, count))
}
