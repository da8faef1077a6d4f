//! Public pages: the home page and a track's leaderboard with its robustness figures.

use std::collections::HashMap;

use axum::extract::{Path, Query, State};
use axum::response::IntoResponse;
use serde::{Deserialize, Serialize};

use super::{PageError, PageResult, PageUser, plots, render};
use crate::clock::rfc3339;
use crate::db::sequences::SequenceRow;
use crate::db::tracks::TrackRow;
use crate::db::{results, settings, tracks};
use crate::error::ApiError;
use crate::ranking::Row;
use crate::routes::leaderboard::{rows, shown};
use crate::state::AppState;
use crate::tracks::visible_track;

/// How many entries the home page shows per track, and the figures draw.
pub const TOP: usize = 5;

fn fmt(v: Option<f64>) -> String {
    v.map_or_else(|| "—".to_owned(), |v| format!("{v:.3}"))
}

fn when(ms: Option<i64>) -> Option<String> {
    ms.map(|m| rfc3339(m).replace(".000Z", " UTC").replace('T', " "))
}

#[derive(Serialize)]
struct Entry {
    rank: usize,
    team: String,
    method: String,
    ate: String,
    r_p: String,
    complete: bool,
}

#[derive(Serialize)]
struct TrackCard {
    slug: String,
    name: String,
    modality: String,
    description: String,
    opens_at: Option<String>,
    closes_at: Option<String>,
    sequences: usize,
    top: Vec<Entry>,
}

/// `GET /`: the challenge, its tracks with deadlines and top entries.
pub async fn home(State(state): State<AppState>, user: PageUser) -> PageResult {
    let title = settings::get(state.db.pool(), "challenge_name")
        .await?
        .unwrap_or_else(|| "slamboard SLAM challenge".into());
    let mut cards = Vec::new();
    for t in tracks::list(state.db.pool(), user.is_organiser()).await? {
        let (seqs, ranked) = rows(&state, &t).await?;
        let leaderboard_public = t.leaderboard_visibility == "public" || user.is_organiser();
        let top = if leaderboard_public {
            ranked
                .iter()
                .take(3)
                .map(|r| Entry {
                    rank: r.rank,
                    team: r.submission.team_name.clone(),
                    method: r.submission.method.clone(),
                    ate: fmt(r.ate.map(|v| shown(&t, v))),
                    r_p: fmt(Some(shown(&t, r.r_p))),
                    complete: r.complete,
                })
                .collect()
        } else {
            Vec::new()
        };
        cards.push(TrackCard {
            slug: t.slug.clone(),
            name: t.name.clone(),
            modality: t.modality.clone(),
            description: t.description.clone(),
            opens_at: when(t.opens_at),
            closes_at: when(t.closes_at),
            sequences: seqs.len(),
            top,
        });
    }
    Ok(render(
        "home.html",
        &user,
        minijinja::context! { title => title, tracks => cards },
    )?
    .into_response())
}

/// Query of the track page.
#[derive(Debug, Deserialize)]
pub struct TrackQuery {
    pub metric: Option<String>,
}

#[derive(Serialize)]
struct Group {
    category: String,
    span: usize,
}

#[derive(Serialize)]
struct Cell {
    text: String,
    sort: f64,
}

#[derive(Serialize)]
struct TableRow {
    rank: usize,
    ate_rank: usize,
    robustness_rank: usize,
    team: String,
    method: String,
    complete: bool,
    baseline: bool,
    submission_id: String,
    cells: Vec<Cell>,
    average: Cell,
    meta: crate::db::submissions::Metadata,
}

/// Sequences grouped by category (first appearance order): the column order of the table.
pub fn grouped(seqs: &[SequenceRow]) -> (Vec<usize>, Vec<(String, usize)>) {
    let mut categories: Vec<String> = Vec::new();
    for s in seqs {
        if !categories.contains(&s.category) {
            categories.push(s.category.clone());
        }
    }
    let mut order = Vec::new();
    let mut groups = Vec::new();
    for c in &categories {
        let members: Vec<usize> = seqs
            .iter()
            .enumerate()
            .filter(|(_, s)| &s.category == c)
            .map(|(i, _)| i)
            .collect();
        groups.push((
            if c.is_empty() {
                "uncategorised".to_owned()
            } else {
                c.clone()
            },
            members.len(),
        ));
        order.extend(members);
    }
    (order, groups)
}

/// The mean F1 curves (over all sequences; missing ones count as 0) of a submission.
///
/// # Errors
/// Database errors.
pub async fn curves(
    state: &AppState,
    submission_id: &str,
    n_sequences: usize,
) -> Result<(Vec<f64>, Vec<f64>), ApiError> {
    let mut v = [0.0; 10];
    let mut w = [0.0; 10];
    for (_, report) in results::reports_of(state.db.pool(), submission_id).await? {
        let Some(rb) = report
            .as_deref()
            .and_then(|r| serde_json::from_str::<slamboard_evaluator::Report>(r).ok())
            .and_then(|r| r.robustness)
        else {
            continue;
        };
        for j in 0..10 {
            v[j] += rb.f1_v.get(j).copied().unwrap_or(0.0);
            w[j] += rb.f1_w.get(j).copied().unwrap_or(0.0);
        }
    }
    let n = n_sequences.max(1) as f64;
    Ok((
        v.iter().map(|x| x / n).collect(),
        w.iter().map(|x| x / n).collect(),
    ))
}

fn table_rows(track: &TrackRow, order: &[usize], ranked: &[Row], metric: &str) -> Vec<TableRow> {
    let value = |s: &crate::ranking::SequenceScore| match metric {
        "r_p" => s.r_p,
        "r_r" => s.r_r,
        _ => s.ate,
    };
    let mut out: Vec<TableRow> = ranked
        .iter()
        .map(|r| {
            let cells = order
                .iter()
                .map(|&i| match &r.sequences[i] {
                    Some(s) => Cell {
                        text: format!("{:.3}", shown(track, value(s))),
                        sort: value(s),
                    },
                    None => Cell {
                        text: "—".into(),
                        sort: f64::NAN,
                    },
                })
                .collect();
            let avg = match metric {
                "r_p" => Some(r.r_p),
                "r_r" => Some(r.r_r),
                _ => r.ate,
            };
            let star = if r.complete { "" } else { "*" };
            TableRow {
                rank: r.rank,
                ate_rank: r.ate_rank,
                robustness_rank: r.robustness_rank,
                team: r.submission.team_name.clone(),
                method: r.submission.method.clone(),
                complete: r.complete,
                baseline: r.submission.baseline,
                submission_id: r.submission.id.clone(),
                cells,
                average: Cell {
                    text: format!("{}{star}", fmt(avg.map(|v| shown(track, v)))),
                    sort: avg.unwrap_or(f64::NAN),
                },
                meta: r.submission.metadata(),
            }
        })
        .collect();
    match metric {
        "ate" => out.sort_by_key(|r| r.ate_rank),
        "r_p" => out.sort_by_key(|r| r.robustness_rank),
        _ => out.sort_by(|a, b| {
            b.complete
                .cmp(&a.complete)
                .then(b.average.sort.total_cmp(&a.average.sort))
        }),
    }
    out
}

/// `GET /tracks/{track}`: the paper-style table, a metric switch and Figure 5's curves.
pub async fn track(
    State(state): State<AppState>,
    user: PageUser,
    Path(slug): Path<String>,
    Query(q): Query<TrackQuery>,
) -> PageResult {
    let organiser = user.is_organiser();
    let check = async || {
        let t = visible_track(&state, &slug, organiser).await?;
        if t.leaderboard_visibility != "public" && !organiser {
            return Err(PageError::from(ApiError::not_found("leaderboard")));
        }
        let metric = match q.metric.as_deref() {
            Some("r_p") => "r_p",
            Some("r_r") => "r_r",
            Some("ate") => "ate",
            _ => t.primary_metric.as_str(),
        }
        .to_owned();
        Ok((t, metric))
    };
    if user.user.is_none() {
        // Anonymous visitors all see the same page: serve it from the cache, keyed by what
        // they asked for, so that a hit needs no query at all.
        let asked = q
            .metric
            .as_deref()
            .filter(|m| matches!(*m, "ate" | "r_p" | "r_r"))
            .unwrap_or("default");
        let key = format!("pub:{slug}:page:{asked}");
        let html = state
            .boards
            .get_or_build(&key, state.now(), || async {
                let (t, metric) = check().await?;
                let page = track_page(&state, &t, &metric, &user).await?;
                Ok::<_, PageError>(bytes::Bytes::from(page.0))
            })
            .await?;
        return Ok((
            [(axum::http::header::CONTENT_TYPE, "text/html; charset=utf-8")],
            html,
        )
            .into_response());
    }
    let (t, metric) = check().await?;
    Ok(track_page(&state, &t, &metric, &user)
        .await?
        .into_response())
}

async fn track_page(
    state: &AppState,
    t: &TrackRow,
    metric: &str,
    user: &PageUser,
) -> Result<axum::response::Html<String>, PageError> {
    let (seqs, ranked) = rows(state, t).await?;
    let (order, groups) = grouped(&seqs);
    let columns: Vec<HashMap<&str, String>> = order
        .iter()
        .map(|&i| {
            HashMap::from([
                ("slug", seqs[i].slug.clone()),
                ("name", seqs[i].name.clone()),
                ("length", format!("{:.0}", seqs[i].length_m)),
            ])
        })
        .collect();
    let table = table_rows(t, &order, &ranked, metric);
    let mut pos = Vec::new();
    let mut rot = Vec::new();
    for r in ranked.iter().take(TOP) {
        let (v, w) = curves(state, &r.submission.id, seqs.len()).await?;
        let label = format!("{} ({})", r.submission.method, r.submission.team_name);
        pos.push((label.clone(), v));
        rot.push((label, w));
    }
    let figures = (!ranked.is_empty()).then(|| {
        (
            plots::f1_figure(
                "f1-position",
                "F1 of linear velocity against threshold",
                "m/s",
                &pos,
            ),
            plots::f1_figure(
                "f1-rotation",
                "F1 of angular velocity against threshold",
                "rad/s",
                &rot,
            ),
        )
    });
    let ctx = minijinja::context! {
        track => minijinja::context! {
            slug => t.slug, name => t.name, description => t.description, modality => t.modality,
            opens_at => when(t.opens_at), closes_at => when(t.closes_at), primary_metric => t.primary_metric,
            averaging => t.averaging, diagnostics => t.diagnostics,
        },
        metric => metric,
        groups => groups.into_iter().map(|(category, span)| Group { category, span }).collect::<Vec<_>>(),
        columns => columns,
        rows => table,
        figure_position => figures.as_ref().map(|f| f.0.clone()),
        figure_rotation => figures.as_ref().map(|f| f.1.clone()),
    };
    let user = user.clone();
    tokio::task::spawn_blocking(move || render("track.html", &user, ctx))
        .await
        .map_err(|e| PageError(ApiError::internal(e)))?
}
