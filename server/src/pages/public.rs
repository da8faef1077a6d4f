//! Public pages: the home page and a track's leaderboard with its robustness figures.

use std::collections::HashMap;

use axum::extract::{Path, State};
use axum::response::IntoResponse;
use serde::{Deserialize, Serialize};

use super::{PageError, PageResult, PageUser, plots, render};
use crate::cache::Clock;
use crate::db::tracks;
use crate::db::tracks::TrackRow;
use crate::domain::PrimaryMetric;
use crate::error::ApiError;
use crate::leaderboard::{Board, grouped, rows, shown, shows_leaderboard};
use crate::ranking::Row;
use crate::state::AppState;
use crate::tracks::visible_track;

/// How many entries the home page shows per track, and the figures draw.
pub const TOP: usize = 5;

fn fmt(v: Option<f64>) -> String {
    v.map_or_else(|| "—".to_owned(), |v| format!("{v:.3}"))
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
    opens_at: Option<i64>,
    closes_at: Option<i64>,
    sequences: usize,
    top: Vec<Entry>,
    /// The leaderboard is not public yet (the track is).
    leaderboard_hidden: bool,
}

/// `GET /`: the challenge, its tracks with deadlines and top entries.
pub async fn home(State(state): State<AppState>, user: PageUser) -> PageResult {
    let challenge = crate::challenge::get(&state).await?;
    let title = challenge.name.clone();
    let mut cards = Vec::new();
    for t in tracks::list(&state.db, user.is_organiser()).await? {
        let leaderboard_public = shows_leaderboard(&t, user.is_organiser());
        // A hidden leaderboard is not ranked at all for those who may not see it.
        let (seqs, ranked) = if leaderboard_public {
            let b = rows(&state, &t, t.default_phase(user.now), user.is_organiser()).await?;
            (b.seqs.clone(), b.rows.clone())
        } else {
            (
                crate::db::sequences::of_track(&state.db, t.id).await?,
                Vec::new(),
            )
        };
        let top = if leaderboard_public {
            ranked
                .iter()
                .take(3)
                .map(|r| Entry {
                    rank: r.rank,
                    team: r.submission.team_name.clone(),
                    method: r.submission.metadata.method.clone(),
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
            opens_at: t.opens_at,
            closes_at: t.closes_at,
            sequences: seqs.len(),
            top,
            leaderboard_hidden: !leaderboard_public,
        });
    }
    let now = user.now;
    let next = crate::challenge::next_event(&challenge.timeline, now).map(|(at, e)| {
        minijinja::context! { title => e.title, at => at, iso => crate::clock::rfc3339(at), left => crate::clock::countdown(at - now) }
    });
    let timeline: Vec<_> = challenge
        .timeline
        .iter()
        .map(|e| {
            let at = crate::clock::parse_rfc3339(&e.at).unwrap_or_default();
            minijinja::context! { title => e.title, at => at, past => at <= now }
        })
        .collect();
    let news = crate::pages::challenge::for_page(&state, None, user.is_organiser(), 5).await?;
    Ok(render(
        "home.html",
        &user,
        minijinja::context! {
            title => title, tracks => cards, timeline => timeline, next => next, announcements => news,
            discussion_url => challenge.discussion_url,
            overview => minijinja::Value::from_safe_string(crate::markdown::render(&challenge.overview)),
        },
    )?
    .into_response())
}

/// Query of the track page.
#[derive(Debug, Deserialize)]
pub struct TrackQuery {
    pub metric: Option<String>,
    /// `public` or `final`.
    pub phase: Option<String>,
    /// `visitor`: an organiser's preview of the page as the public sees it (a hidden track as
    /// it will look once published); ignored for everyone else.
    #[serde(rename = "as")]
    pub view: Option<String>,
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
    /// The column's best value (bold on the page).
    best: bool,
}

impl Cell {
    fn missing() -> Self {
        Self {
            text: "—".into(),
            sort: f64::NAN,
            best: false,
        }
    }
}

#[derive(Serialize)]
struct TableRow {
    rank: usize,
    /// The primary metric's rank bound (SPEC 3.9), where the track has them.
    rank_ub: Option<usize>,
    /// Not significantly apart from the row above on the primary metric.
    tied_above: bool,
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
    /// The reader's own team.
    mine: bool,
    submitted_at: i64,
    /// The submission's day (`2026-12-31`), its time as the pages write it, and RFC 3339.
    submitted_day: String,
    submitted_human: String,
    submitted_iso: String,
    /// The team's scored submissions on the track.
    entries: usize,
}

/// Marks the best shown value of each column bold: the lowest ATE, the highest R_p / R_r.
fn mark_best(rows: &mut [TableRow], metric: PrimaryMetric) {
    let better = |a: f64, b: f64| match metric {
        PrimaryMetric::Ate => a < b,
        PrimaryMetric::RP | PrimaryMetric::RR => a > b,
    };
    let columns = rows.first().map_or(0, |r| r.cells.len());
    let best_of = |values: Vec<f64>| {
        values
            .into_iter()
            .filter(|v| v.is_finite())
            .fold(None, |best: Option<f64>, v| match best {
                Some(b) if !better(v, b) => Some(b),
                _ => Some(v),
            })
    };
    for c in 0..columns {
        if let Some(b) = best_of(rows.iter().map(|r| r.cells[c].sort).collect()) {
            for r in rows.iter_mut() {
                r.cells[c].best = r.cells[c].sort == b;
            }
        }
    }
    if let Some(b) = best_of(rows.iter().map(|r| r.average.sort).collect()) {
        for r in rows.iter_mut() {
            r.average.best = r.average.sort == b;
        }
    }
}

fn table_rows(
    track: &TrackRow,
    order: &[usize],
    ranked: &[Row],
    metric: PrimaryMetric,
    team_id: Option<i64>,
) -> Vec<TableRow> {
    let value = |s: &crate::ranking::SequenceScore| match metric {
        PrimaryMetric::Ate => s.ate,
        PrimaryMetric::RP => s.r_p,
        PrimaryMetric::RR => s.r_r,
    };
    let mut out: Vec<(TableRow, f64)> = ranked
        .iter()
        .map(|r| {
            let cells = order
                .iter()
                .map(|&i| match &r.sequences[i] {
                    // The sort key is the number as shown: on `aggregate` tracks a full-precision
                    // key in the page would carry digits of the GT that SPEC 7 withholds.
                    Some(s) => Cell {
                        text: format!("{:.3}", shown(track, value(s))),
                        sort: shown(track, value(s)),
                        best: false,
                    },
                    None => Cell::missing(),
                })
                .collect();
            let avg = match metric {
                PrimaryMetric::Ate => r.ate,
                PrimaryMetric::RP => Some(r.r_p),
                PrimaryMetric::RR => Some(r.r_r),
            };
            let star = if r.complete { "" } else { "*" };
            let row = TableRow {
                rank: r.rank,
                // The bound of the metric shown (R_r has none of its own: R_p's).
                rank_ub: match metric {
                    PrimaryMetric::Ate => r.ate_rank_ub,
                    PrimaryMetric::RP | PrimaryMetric::RR => r.robustness_rank_ub,
                },
                // Ties are those of the table's own order (its primary metric's).
                tied_above: r.tied_above && metric == track.primary_metric,
                ate_rank: r.ate_rank,
                robustness_rank: r.robustness_rank,
                team: r.submission.team_name.clone(),
                method: r.submission.metadata.method.clone(),
                complete: r.complete,
                baseline: r.submission.baseline,
                submission_id: r.submission.id.clone(),
                cells,
                average: Cell {
                    text: format!("{}{star}", fmt(avg.map(|v| shown(track, v)))),
                    sort: avg.map_or(f64::NAN, |v| shown(track, v)),
                    best: false,
                },
                meta: r.submission.metadata.clone(),
                mine: team_id == Some(r.submission.team_id),
                submitted_at: r.submission.created_at,
                submitted_day: crate::clock::human_utc(r.submission.created_at)
                    .chars()
                    .take(10)
                    .collect(),
                submitted_human: crate::clock::human_utc(r.submission.created_at),
                submitted_iso: crate::clock::rfc3339(r.submission.created_at),
                entries: r.entries,
            };
            (row, r.r_r)
        })
        .collect();
    // Rows are ordered at full precision; only the shown numbers are rounded.
    match metric {
        PrimaryMetric::Ate => out.sort_by_key(|(r, _)| r.ate_rank),
        PrimaryMetric::RP => out.sort_by_key(|(r, _)| r.robustness_rank),
        PrimaryMetric::RR => {
            out.sort_by(|(a, ra), (b, rb)| b.complete.cmp(&a.complete).then(rb.total_cmp(ra)))
        }
    }
    let mut rows: Vec<TableRow> = out.into_iter().map(|(row, _)| row).collect();
    mark_best(&mut rows, metric);
    rows
}

/// `GET /tracks/{track}`: the paper-style table, a metric switch and Figure 5's curves.
pub async fn track(
    State(state): State<AppState>,
    user: PageUser,
    request: axum::http::HeaderMap,
    Path(slug): Path<String>,
    super::PageQuery(q): super::PageQuery<TrackQuery>,
) -> PageResult {
    let organiser = user.is_organiser();
    let asked: Option<PrimaryMetric> = q.metric.as_deref().and_then(|m| m.parse().ok());
    let phase = crate::leaderboard::parse_phase(q.phase.as_deref())?;
    let check = async || {
        let t = visible_track(&state, &slug, organiser).await?;
        // An unknown `?metric=` shows the track's own order, like no choice at all.
        let metric = asked.unwrap_or(t.primary_metric);
        let phase = page_phase(&t, phase, organiser, state.now())?;
        Ok::<_, PageError>((t, metric, phase))
    };
    if organiser && q.view.as_deref() == Some("visitor") {
        // Built for this request only (never cached: the track may be hidden).
        let t = visible_track(&state, &slug, true).await?;
        let metric = asked.unwrap_or(t.primary_metric);
        let phase = page_phase(&t, phase, false, state.now())?;
        let visitor = PageUser::anonymous(state.now());
        return Ok(track_page(&state, &t, metric, phase, &visitor)
            .await?
            .into_response());
    }
    if user.user.is_none() {
        // Anonymous visitors all see the same page: serve it from the cache, keyed by what
        // they asked for, so that a hit needs no query at all.
        let key = format!(
            "pub:{slug}:page:{}:{}",
            asked.map_or("default", PrimaryMetric::as_str),
            phase.map_or("default", crate::domain::Phase::as_str)
        );
        let (built, slug) = (state.clone(), slug.clone());
        let html = state
            .boards
            .get_or_build(&key, state.now(), Clock::Drawn, move || async move {
                let t = visible_track(&built, &slug, false).await?;
                let metric = asked.unwrap_or(t.primary_metric);
                let phase = page_phase(&t, phase, false, built.now())?;
                let visitor = PageUser::anonymous(built.now());
                let page = track_page(&built, &t, metric, phase, &visitor).await?;
                Ok::<_, PageError>(bytes::Bytes::from(page.0))
            })
            .await?;
        let html = match html.stale_for_s() {
            Some(age) => stale_note(&html, age),
            None => html,
        };
        return Ok(html.into_response(
            &request,
            [(axum::http::header::CONTENT_TYPE, "text/html; charset=utf-8")],
        ));
    }
    let (t, metric, phase) = check().await?;
    Ok(track_page(&state, &t, metric, phase, &user)
        .await?
        .into_response())
}

/// The phase a page shows for `asked`, as the API's ([`crate::leaderboard::phase_for`]), but
/// a final leaderboard asked for before its reveal is the public one with the reason, where
/// the API answers 403: a shared `?phase=final` link opens the track, not an error page.
pub(super) fn page_phase(
    t: &TrackRow,
    asked: Option<crate::domain::Phase>,
    organiser: bool,
    now: i64,
) -> Result<(crate::domain::Phase, Option<String>), PageError> {
    match crate::leaderboard::phase_for(t, asked, organiser, now) {
        Ok(phase) => Ok((phase, None)),
        Err(crate::error::ApiError::Forbidden(why)) => {
            let mut why = why;
            if let Some(first) = why.get_mut(..1) {
                first.make_ascii_uppercase();
            }
            Ok((crate::domain::Phase::Public, Some(why)))
        }
        Err(e) => Err(e.into()),
    }
}

async fn track_page(
    state: &AppState,
    t: &TrackRow,
    metric: PrimaryMetric,
    (phase, phase_refused): (crate::domain::Phase, Option<String>),
    user: &PageUser,
) -> Result<axum::response::Html<String>, PageError> {
    // A hidden leaderboard: the track's description, dates and sequences, no ranking.
    let hidden = !shows_leaderboard(t, user.is_organiser());
    let Board {
        seqs,
        rows: ranked,
        stale,
        post_challenge,
        frozen,
        private,
        ..
    } = if hidden {
        // A hidden leaderboard lists the sequences a visitor may know of.
        let all_seqs = crate::db::sequences::of_track(&state.db, t.id).await?;
        Board {
            phase,
            private: crate::leaderboard::private_count(&all_seqs),
            seqs: all_seqs,
            rows: Vec::new(),
            post_challenge: Vec::new(),
            stale: Vec::new(),
            frozen: false,
            progress: Vec::new(),
        }
    } else {
        (*rows(state, t, phase, user.is_organiser()).await?).clone()
    };
    let phases = (private > 0).then(|| {
        minijinja::context! {
            current => phase,
            revealed => t.revealed(user.now) || user.is_organiser(),
            reveal_at => t.reveal_time(),
            final_ranking => t.final_ranking,
            private => private,
        }
    });
    let sequence_list: Vec<_> = seqs
        .iter()
        .map(|s| minijinja::context! { slug => s.slug, name => s.name, category => s.category, length => format!("{:.0}", s.length_m) })
        .collect();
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
    let table = table_rows(
        t,
        &order,
        &ranked,
        metric,
        user.team.as_ref().map(|team| team.id),
    );
    let post_rows = table_rows(
        t,
        &order,
        &post_challenge,
        metric,
        user.team.as_ref().map(|team| team.id),
    );
    let last_updated = ranked.iter().filter_map(|r| r.submission.finished_at).max();
    let now = user.now;
    // The next date a visitor waits for: the opening, else the close.
    let deadline = match (t.opens_at, t.closes_at) {
        (Some(o), _) if o > now => Some(("Submissions open", o)),
        (_, Some(c)) if c > now => Some(("Submissions close", c)),
        _ => None,
    };
    let mut pos = Vec::new();
    let mut rot = Vec::new();
    for r in ranked.iter().take(TOP) {
        let reports = crate::figures::reports(state, &r.submission.id).await?;
        let (label, v, w) = crate::figures::labelled_curves(
            &r.submission,
            &reports,
            &seqs,
            t.full_diagnostics(),
            t.robustness_mode,
        );
        pos.push((label.clone(), v));
        rot.push((label, w));
    }
    let figures = (!ranked.is_empty()).then(|| plots::f1_figures(t.robustness_mode, &pos, &rot));
    let progress = if hidden {
        None
    } else {
        leader_progress(state, t, user.now).await?
    };
    let md = |text: &str| {
        (!text.trim().is_empty())
            .then(|| minijinja::Value::from_safe_string(crate::markdown::render(text)))
    };
    let texts = minijinja::context! {
        overview => md(&t.overview), rules => md(&t.rules), evaluation => md(&t.evaluation),
        submission => md(&t.submission_text), require_rules => t.require_rules,
    };
    let news = crate::pages::challenge::for_page(state, Some(t.id), user.is_organiser(), 5).await?;
    let ctx = minijinja::context! {
        texts => texts,
        announcements => news,
        track => minijinja::context! {
            slug => t.slug, name => t.name, description => t.description, modality => t.modality,
            opens_at => t.opens_at, closes_at => t.closes_at, primary_metric => t.primary_metric,
            averaging => t.averaging, diagnostics => t.diagnostics,
            robustness_mode => t.robustness_mode, robustness_compat => t.robustness_mode.is_compat(),
            robustness_max => crate::leaderboard::max_shown(shown(t, t.robustness_mode.max_score())),
        },
        stale => stale,
        metric => metric,
        phases => phases,
        phase_refused => phase_refused,
        post_rows => post_rows,
        frozen => frozen.then(|| minijinja::context! { since => t.freeze_start(), until => t.closes_at }),
        last_updated => last_updated,
        deadline => deadline.map(|(what, at)| minijinja::context! { what => what, at => at, iso => crate::clock::rfc3339(at), left => crate::clock::countdown(at - now) }),
        leaderboard_hidden => hidden,
        sequence_list => sequence_list,
        groups => groups.into_iter().map(|(category, span)| Group { category, span }).collect::<Vec<_>>(),
        columns => columns,
        rows => table,
        progress => progress,
        compare_top => (ranked.len() >= 2).then(|| format!("{},{}", ranked[0].submission.id, ranked[1].submission.id)),
        figure_position => figures.as_ref().map(|f| f.0.clone()),
        figure_rotation => figures.as_ref().map(|f| f.1.clone()),
    };
    let user = user.clone();
    tokio::task::spawn_blocking(move || render("track.html", &user, ctx))
        .await
        .map_err(|e| PageError(ApiError::internal(e)))?
}

/// The words of a primary metric on the pages' figures: its name with its unit, and whether
/// lower is better.
pub fn metric_words(metric: PrimaryMetric) -> (&'static str, bool) {
    match metric {
        PrimaryMetric::Ate => ("ATE (m), lower is better", true),
        PrimaryMetric::RP => ("R_p, higher is better", false),
        PrimaryMetric::RR => ("R_r, higher is better", false),
    }
}

/// The track page's progress figure: the leading entry's primary metric over time, on the
/// public phase's table as the public sees it (its public entries), with the same points as
/// a table (`None` before any entry).
async fn leader_progress(
    state: &AppState,
    t: &TrackRow,
    now: i64,
) -> Result<Option<minijinja::Value>, PageError> {
    let board = rows(state, t, crate::domain::Phase::Public, false).await?;
    let leads: Vec<_> = board
        .progress
        .iter()
        .filter_map(|l| Some((l, shown(t, l.value?))))
        .collect();
    if leads.is_empty() {
        return Ok(None);
    }
    let (words, lower) = metric_words(t.primary_metric);
    let points: Vec<(i64, f64, bool)> = leads.iter().map(|(l, v)| (l.at, *v, l.complete)).collect();
    let svg = plots::progress_figure(
        "progress-leader",
        &format!("The leading entry's {words}, over time"),
        words,
        lower,
        &points,
        false,
        now,
    );
    let table: Vec<_> = leads
        .iter()
        .map(|(l, v)| {
            minijinja::context! {
                at => l.at, value => format!("{v:.3}{}", if l.complete { "" } else { "*" }),
                method => l.method, team => l.team, id => l.submission_id,
            }
        })
        .collect();
    Ok(Some(
        minijinja::context! { svg => svg, rows => table, metric => words },
    ))
}

/// `GET /tracks/{track}/entries/{id}`: a method's public page, for a submission that is a
/// row of a leaderboard the caller may see (anything else is a 404): its description, links
/// and Table-2 metadata, the per-sequence numbers of its row at the row's precision, and its
/// F1 curves at the precision the track's figures use.
pub async fn entry(
    State(state): State<AppState>,
    user: PageUser,
    Path((slug, id)): Path<(String, String)>,
) -> PageResult {
    let organiser = user.is_organiser();
    let t = crate::leaderboard::visible_leaderboard(&state, &slug, organiser).await?;
    let board = rows(&state, &t, t.default_phase(user.now), organiser).await?;
    let Some(row) = board.rows.iter().find(|r| r.submission.id == id) else {
        return Err(ApiError::not_found("entry").into());
    };
    let (order, _) = grouped(&board.seqs);
    let f = |v: f64| format!("{:.3}", shown(&t, v));
    let sequences: Vec<_> = order
        .iter()
        .map(|&i| {
            let q = &board.seqs[i];
            let c = row.sequences[i];
            minijinja::context! {
                slug => q.slug, name => q.name, category => q.category,
                ate => c.map(|c| f(c.ate)), r_p => c.map(|c| f(c.r_p)), r_r => c.map(|c| f(c.r_r)),
            }
        })
        .collect();
    let reports = crate::figures::reports(&state, &row.submission.id).await?;
    let (label, v, w) = crate::figures::labelled_curves(
        &row.submission,
        &reports,
        &board.seqs,
        t.full_diagnostics(),
        t.robustness_mode,
    );
    let (fp, fr) = plots::f1_figures(t.robustness_mode, &[(label.clone(), v)], &[(label, w)]);
    let ctx = minijinja::context! {
        track => minijinja::context! { slug => t.slug, name => t.name },
        entry => minijinja::context! {
            rank => row.rank, ate_rank => row.ate_rank, robustness_rank => row.robustness_rank,
            team => row.submission.team_name, complete => row.complete, baseline => row.submission.baseline,
            submitted_at => row.submission.created_at, entries => row.entries,
            ate => row.ate.map(f), r_p => f(row.r_p), r_r => f(row.r_r),
            meta => row.submission.metadata,
            mine => user.team.as_ref().is_some_and(|team| team.id == row.submission.team_id),
            id => row.submission.id,
        },
        // The first entry of the table to compare this one with (itself excepted).
        compare_with => board.rows.iter().map(|r| &r.submission.id).find(|first| **first != row.submission.id),
        sequences => sequences,
        figures => [fp, fr],
        robustness => crate::pages::team::robustness_note(&t),
    };
    Ok(render("entry.html", &user, ctx)?.into_response())
}

/// `GET /tracks/{track}/sample.zip`: the track's sample submission ([`crate::sample`]), for
/// anyone who may see the track.
pub async fn sample(
    State(state): State<AppState>,
    user: PageUser,
    Path(slug): Path<String>,
) -> PageResult {
    let t = visible_track(&state, &slug, user.is_organiser()).await?;
    let bytes = crate::sample::for_track(&state, &t).await?;
    Ok((
        [
            (
                axum::http::header::CONTENT_TYPE,
                "application/zip".to_owned(),
            ),
            (
                axum::http::header::CONTENT_DISPOSITION,
                format!("attachment; filename=\"{}-sample.zip\"", t.slug),
            ),
        ],
        bytes,
    )
        .into_response())
}

/// The cached page served during a database outage, with a note at the top of its content
/// that it may be out of date and how old it is.
fn stale_note(page: &crate::cache::Rendered, age_s: u64) -> crate::cache::Rendered {
    let age = if age_s < 120 {
        format!("{age_s} seconds")
    } else {
        format!("{} minutes", age_s / 60)
    };
    let note = format!(
        "<p class=\"notice\" role=\"status\" id=\"stale\">The server cannot reach its database right now: this table was made {age} ago and may be out of date.</p>"
    );
    let text = String::from_utf8_lossy(page.bytes());
    let marker = "<main id=\"main\">";
    let noted = text.replacen(marker, &format!("{marker}{note}"), 1);
    page.with_bytes(bytes::Bytes::from(noted))
}

/// `GET /tracks/{track}/data`: what a team needs to take part in a track: each sequence in the
/// table's column order (name, category, description, split, duration and length at the
/// precision the track shows, the file it expects and where its sensor data is), the sample
/// submission, and the command that checks files locally. Private sequences are listed too:
/// teams upload every sequence. On `aggregate` tracks durations are whole seconds and lengths
/// whole metres (the API's precision); organisers and `full` tracks see a decimal more.
pub async fn data(
    State(state): State<AppState>,
    user: PageUser,
    headers: axum::http::HeaderMap,
    Path(slug): Path<String>,
) -> PageResult {
    let organiser = user.is_organiser();
    let t = visible_track(&state, &slug, organiser).await?;
    let seqs = crate::db::sequences::of_track(&state.db, t.id).await?;
    let (order, _) = crate::leaderboard::grouped(&seqs);
    let full = organiser || t.full_diagnostics();
    let mode = t.robustness_mode;
    let rows: Vec<minijinja::Value> = order
        .iter()
        .map(|&i| {
            let s = &seqs[i];
            let duration = s.duration_s.map(|d| {
                if full {
                    format!("{d:.1} s")
                } else {
                    format!("{d:.0} s")
                }
            });
            let length = if full {
                format!("{:.1} m", s.length_m)
            } else {
                format!("{:.0} m", s.length_m)
            };
            let files = if mode.is_compat() {
                if mode.reads_csv() {
                    format!("TUM {0}.txt, or EuRoC CSV {0}.csv", s.slug)
                } else {
                    format!("TUM {}.txt", s.slug)
                }
            } else if s.gt_format == slamboard_evaluator::Format::Kitti {
                format!(
                    "TUM {0}.txt in the ground truth's clock, or KITTI {0}.txt with exactly {1} poses",
                    s.slug, s.poses
                )
            } else {
                format!("TUM {0}.txt, or EuRoC CSV {0}.csv", s.slug)
            };
            minijinja::context! {
                slug => s.slug, name => s.name, category => s.category, description => s.description,
                split => s.split, duration => duration, length => length, files => files,
                data_url => (!s.data_url.is_empty()).then(|| s.data_url.clone()),
            }
        })
        .collect();
    let c = crate::challenge::get(&state).await?;
    let site = super::challenge::site(&state, &headers);
    let ctx = minijinja::context! {
        track => minijinja::context! { slug => t.slug, name => t.name, modality => t.modality },
        sequences => rows,
        discussion_url => c.discussion_url,
        challenge => c.name,
        site => site,
        compat => mode.is_compat().then(|| mode.to_string()),
        closes_at => t.closes_at,
    };
    Ok(render("data.html", &user, ctx)?.into_response())
}
