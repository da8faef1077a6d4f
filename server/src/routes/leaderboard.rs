//! `GET /api/v1/tracks/{track}/leaderboard`: JSON (default), `?format=csv`, `?format=latex`.
//! The rules and exports are in [`crate::leaderboard`].

use axum::extract::{Path, RawQuery, State};
use axum::http::{HeaderMap, header};
use axum::response::Response;
use serde::Deserialize;

use crate::auth::MaybeUser;
use crate::cache::Clock;
use crate::error::{ApiError, ApiResult};
use crate::leaderboard::{Export, rows, to_json, visible_leaderboard};
use crate::routes::QueryParams;
use crate::state::AppState;

/// Query of the leaderboard route.
#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct LeaderboardQuery {
    /// `json` (the default), `csv` or `latex`.
    pub format: Option<String>,
    /// `public` or `final` (default: `final` once the track's private sequences are revealed).
    pub phase: Option<String>,
    /// LaTeX only: `true` adds the rank-bound columns (SPEC 3.9) where the track has them.
    pub rank_ub: Option<bool>,
}

/// `GET /api/v1/tracks/{track}/leaderboard`.
pub async fn show(
    State(state): State<AppState>,
    who: MaybeUser,
    request: HeaderMap,
    Path(slug): Path<String>,
    QueryParams(q): QueryParams<LeaderboardQuery>,
) -> ApiResult<Response> {
    let organiser = who.is_organiser();
    let format = match q.format.as_deref() {
        None | Some("json") => Export::Json,
        Some("csv") => Export::Csv,
        Some("latex") => Export::Latex,
        Some(other) => {
            return Err(ApiError::BadRequest(format!(
                "unknown format '{other}' (json, csv or latex)"
            )));
        }
    };
    let asked = crate::leaderboard::parse_phase(q.phase.as_deref())?;
    // Keyed by what the caller may see and asked for, so that a cached answer needs no query
    // at all; the visibility rules (and the reveal) run when the entry is built (refusals are
    // never cached).
    let rank_ub = format == Export::Latex && q.rank_ub == Some(true);
    let key = format!(
        "{}:{slug}:{format:?}:{}{}",
        if organiser { "org" } else { "pub" },
        asked.map_or("default", crate::domain::Phase::as_str),
        if rank_ub { ":ub" } else { "" }
    );
    let built = state.clone();
    let disposition = format.disposition(&slug, state.now());
    let body = state
        .boards
        .get_or_build(&key, state.now(), Clock::Free, move || async move {
            let track = visible_leaderboard(&built, &slug, organiser).await?;
            let phase = crate::leaderboard::phase_for(&track, asked, organiser, built.now())?;
            let board = rows(&built, &track, phase, organiser).await?;
            tokio::task::spawn_blocking(move || {
                let text = format.render(&to_json(&track, &board), rank_ub)?;
                Ok::<_, ApiError>(bytes::Bytes::from(text))
            })
            .await
            .map_err(ApiError::internal)?
        })
        .await?;
    Ok(body.into_response(
        &request,
        [
            (header::CONTENT_TYPE, format.content_type().to_owned()),
            (header::CONTENT_DISPOSITION, disposition),
        ],
    ))
}

/// `GET /api/v1/tracks/{track}/compare?entries=ID,ID[,...]`: 2 to 5 entries of the leaderboard
/// side by side ([`crate::compare`]); `?format=csv` for the CSV form. Built per request from
/// the cached table (an entry the caller may not see is a 404).
pub async fn compare(
    State(state): State<AppState>,
    who: MaybeUser,
    Path(slug): Path<String>,
    RawQuery(raw): RawQuery,
) -> ApiResult<Response> {
    use axum::response::IntoResponse;
    let asked = crate::compare::CompareQuery::parse(raw.as_deref())?;
    let csv = match asked.format.as_deref() {
        None | Some("json") => false,
        Some("csv") => true,
        Some(other) => {
            return Err(ApiError::BadRequest(format!(
                "unknown format '{other}' (json or csv)"
            )));
        }
    };
    let organiser = who.is_organiser();
    let phase = crate::leaderboard::parse_phase(asked.phase.as_deref())?;
    let track = visible_leaderboard(&state, &slug, organiser).await?;
    let phase = crate::leaderboard::phase_for(&track, phase, organiser, state.now())?;
    let board = rows(&state, &track, phase, organiser).await?;
    let c = crate::compare::compare(&state, &track, &board, &asked.entries, organiser)
        .await?
        .json;
    Ok(if csv {
        (
            [
                (header::CONTENT_TYPE, "text/csv; charset=utf-8".to_owned()),
                (
                    header::CONTENT_DISPOSITION,
                    format!("attachment; filename=\"{slug}-compare.csv\""),
                ),
            ],
            crate::compare::to_csv(&c),
        )
            .into_response()
    } else {
        axum::Json(c).into_response()
    })
}
