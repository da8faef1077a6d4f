//! Leaderboards as the public and organisers see them: who may see a track's table, loading
//! and ranking its candidates (the rules are in [`crate::ranking`]), the SPEC 7 rounding of
//! shown numbers, and the exports (JSON, CSV, LaTeX). The API route and the pages both call
//! these.

use std::collections::BTreeMap;
use std::fmt::Write;
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::clock::rfc3339;
use crate::db::sequences::{self, SequenceRow};
use crate::db::submissions;
use crate::db::tracks::TrackRow;
use crate::domain::{Phase, PrimaryMetric};
use crate::error::{ApiError, ApiResult};
use crate::ranking::{self, Row};
use crate::state::AppState;
use crate::tracks::visible_track;
use slamboard_evaluator::RobustnessMode;

/// True when the caller may see the leaderboard of a track it may see: a public leaderboard,
/// or an organiser.
pub fn shows_leaderboard(track: &TrackRow, organiser: bool) -> bool {
    track.leaderboard_is_public() || organiser
}

/// The track `slug` if the caller may see its leaderboard: the track must be visible
/// ([`visible_track`]) and its leaderboard public, unless the caller is an organiser.
///
/// # Errors
/// 404, as for a track that does not exist.
pub async fn visible_leaderboard(
    state: &AppState,
    slug: &str,
    organiser: bool,
) -> ApiResult<TrackRow> {
    let track = visible_track(state, slug, organiser).await?;
    if shows_leaderboard(&track, organiser) {
        Ok(track)
    } else {
        Err(ApiError::not_found(&format!(
            "leaderboard of track '{slug}'"
        )))
    }
}

/// How many of `seqs` are private.
pub fn private_count(seqs: &[SequenceRow]) -> usize {
    seqs.iter()
        .filter(|s| s.split == crate::domain::Split::Private)
        .count()
}

/// The phase a reader gets for `asked` (`None`: the track's default, `final` once revealed):
/// the final leaderboard exists for others than organisers only after the reveal.
///
/// # Errors
/// 403 for `final` before the reveal.
pub fn phase_for(
    track: &TrackRow,
    asked: Option<Phase>,
    organiser: bool,
    now: i64,
) -> ApiResult<Phase> {
    match asked {
        None => Ok(track.default_phase(now)),
        Some(Phase::Final) if !organiser && !track.revealed(now) => {
            Err(ApiError::Forbidden(match track.reveal_time() {
                Some(t) => format!(
                    "the final leaderboard of track '{}' opens at {}",
                    track.slug,
                    crate::clock::human_utc(t)
                ),
                None => format!(
                    "track '{}' has no reveal time yet: only its public leaderboard is shown",
                    track.slug
                ),
            }))
        }
        Some(p) => Ok(p),
    }
}

/// Parses `?phase=`.
///
/// # Errors
/// 400 for another value.
pub fn parse_phase(text: Option<&str>) -> ApiResult<Option<Phase>> {
    text.filter(|t| !t.is_empty())
        .map(|t| {
            t.parse()
                .map_err(|e| ApiError::BadRequest(format!("phase: {e}")))
        })
        .transpose()
}

pub use crate::ranking::{Board, StaleJson};

/// Loads a track's candidates and ranks them on the sequences of `phase` (the others' results
/// are left out: they neither count nor show). Submissions made after the close of a
/// `post_challenge` track are ranked apart ([`Board::post_challenge`]); during a freeze the
/// table for others than organisers holds only what was submitted before it began.
///
/// The table is built once per change and shared by every format, page and standing that
/// asks for it ([`crate::cache::Memo`]); its candidates' scores are read incrementally
/// ([`crate::candidates`]).
///
/// # Errors
/// Database errors.
pub async fn rows(
    state: &AppState,
    track: &TrackRow,
    phase: Phase,
    organiser: bool,
) -> ApiResult<Arc<Board>> {
    let now = state.now();
    state
        .boards
        .memoized(&state.tables, (track.id, phase, organiser), now, || {
            build(state, track, phase, organiser, now)
        })
        .await
}

/// Builds what [`rows`] returns.
async fn build(
    state: &AppState,
    track: &TrackRow,
    phase: Phase,
    organiser: bool,
    now: i64,
) -> ApiResult<Board> {
    let started = std::time::Instant::now();
    // Whatever is built from this table changes at the opening, the reveal, the freeze's start
    // and the close, with no write to tell.
    for t in [
        track.opens_at,
        track.reveal_time(),
        track.freeze_start(),
        track.closes_at,
    ]
    .into_iter()
    .flatten()
    .filter(|&t| t > now)
    {
        state.boards.changes_at(t);
    }
    let all_seqs = sequences::of_track(&state.db, track.id).await?;
    let seqs = track.phase_sequences(&all_seqs, phase);
    let choose = track.phase_sequences(&all_seqs, Phase::Public);
    let private = private_count(&all_seqs);
    let (mut subs, _) = state.candidates.load(&state.db, track.id).await?;
    if !organiser
        && track.frozen(now)
        && let Some(start) = track.freeze_start()
    {
        subs.retain(|s| s.created_at < start);
    }
    if phase == Phase::Public && private > 0 {
        // The public table's entries are decided by the public sequences alone: a submission
        // whose only scored results are private is no entry there, so that neither the table
        // nor its count tells whether a private sequence scored.
        subs.retain(|s| s.scores.scored_on(&choose));
    }
    let mode = track.robustness_mode;
    let (stale, subs): (Vec<_>, Vec<_>) = subs
        .into_iter()
        .partition(|s| s.scores.robustness_mode.is_some_and(|m| m != mode));
    let (after, subs): (Vec<_>, Vec<_>) = subs.into_iter().partition(|s| s.post_challenge);
    // Ranking a large table is CPU work: off the async executor.
    let (t, columns) = (track.clone(), seqs.clone());
    let (rows, post_challenge, mut progress) = tokio::task::spawn_blocking(move || {
        // The leaders over time are drawn for the public phase only (the track page's figure).
        let progress = if phase == Phase::Public {
            ranking::leaders(&t, &seqs, &choose, &subs)
        } else {
            Vec::new()
        };
        (
            ranking::leaderboard(&t, &seqs, &choose, subs),
            ranking::leaderboard(&t, &seqs, &choose, after),
            progress,
        )
    })
    .await
    .map_err(ApiError::internal)?;
    // The text of the entries (team names, methods) is read for them alone, now.
    let ids: Vec<&str> = rows
        .iter()
        .chain(&post_challenge)
        .map(|r| r.submission.id.as_str())
        .chain(stale.iter().map(|s| s.id.as_str()))
        .chain(progress.iter().map(|l| l.submission_id.as_str()))
        .collect();
    let mut full: std::collections::HashMap<String, crate::db::submissions::SubmissionRow> =
        submissions::by_ids(&state.db, &ids)
            .await?
            .into_iter()
            .map(|s| (s.id.clone(), s))
            .collect();
    let with_text = |rows: Vec<Row<ranking::Candidate>>| -> Vec<Row> {
        rows.into_iter()
            .filter_map(|r| {
                let sub = full.get(&r.submission.id)?.clone();
                Some(r.with(sub))
            })
            .collect()
    };
    for lead in &mut progress {
        if let Some(s) = full.get(&lead.submission_id) {
            lead.team.clone_from(&s.team_name);
            lead.method.clone_from(&s.metadata.method);
        }
    }
    let (rows, post_challenge) = (with_text(rows), with_text(post_challenge));
    let stale = stale
        .iter()
        .filter_map(|c| {
            let s = full.remove(&c.id)?;
            Some(StaleJson {
                team: s.team_name,
                method: s.metadata.method,
                submission_id: s.id,
                robustness_mode: c.scores.robustness_mode.unwrap_or_default(),
            })
        })
        .collect();
    state
        .metrics
        .leaderboard_build(started.elapsed().as_secs_f64());
    Ok(Board {
        phase,
        seqs: columns,
        rows,
        post_challenge,
        stale,
        frozen: !organiser && track.frozen(now),
        private,
        progress,
    })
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

/// Rounds to 3 decimals where the track hides diagnostics (SPEC 7).
pub fn shown(track: &TrackRow, v: f64) -> f64 {
    if track.full_diagnostics() {
        v
    } else {
        (v * 1000.0).round() / 1000.0
    }
}

/// A mode's perfect score as the pages write it: 4 decimals, or the 3 of an `aggregate` track
/// (whose `robustness_max` is already rounded so).
pub fn max_shown(max: f64) -> String {
    ((max * 1e4).round() / 1e4).to_string()
}

/// Headline numbers of a sequence cell.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, utoipa::ToSchema)]
pub struct CellJson {
    pub ate: f64,
    pub r_p: f64,
    pub r_r: f64,
}

/// One row of the JSON leaderboard (SPEC 5).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, utoipa::ToSchema)]
pub struct RowJson {
    pub rank: usize,
    pub ate_rank: usize,
    pub robustness_rank: usize,
    /// SPEC 3.9: 1 + the entries of this table significantly better on ATE (the Wilcoxon
    /// signed-rank test over the sequences both have, p below the track's
    /// `significance_alpha`); `null` when that is 0.
    #[serde(default)]
    pub ate_rank_ub: Option<usize>,
    /// The same on R_p (over every sequence, 0 where missing or failed).
    #[serde(default)]
    pub robustness_rank_ub: Option<usize>,
    pub team: String,
    pub method: String,
    pub complete: bool,
    pub baseline: bool,
    pub submission_id: String,
    pub submitted_at: String,
    pub ate: Option<f64>,
    pub r_p: f64,
    pub r_r: f64,
    /// Sequence slug to its `CellJson`, or `null` for a missing or failed sequence.
    #[schema(value_type = Object)]
    pub sequences: BTreeMap<String, Option<CellJson>>,
    pub metadata: crate::db::submissions::Metadata,
}

/// A category of sequences (the group header of the paper's tables).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, utoipa::ToSchema)]
pub struct CategoryJson {
    pub category: String,
    pub sequences: Vec<String>,
}

/// The JSON leaderboard.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, utoipa::ToSchema)]
pub struct LeaderboardJson {
    pub track: String,
    /// `public` (the public sequences only) or `final` (after the reveal).
    pub phase: Phase,
    pub primary_metric: PrimaryMetric,
    /// The mode of every R_p / R_r in the table: `spec` (SPEC 3.6) or an official script's.
    #[schema(value_type = String)]
    pub robustness_mode: RobustnessMode,
    /// What a perfect estimate scores in that mode.
    pub robustness_max: f64,
    pub sequences: Vec<String>,
    /// The sequences by category, in the order of the paper-style table's columns.
    pub categories: Vec<CategoryJson>,
    pub rows: Vec<RowJson>,
    /// Entries scored under another robustness mode, awaiting their rescore (not ranked).
    pub stale: Vec<StaleJson>,
    /// Submissions after the close of a `post_challenge` track, ranked among themselves and
    /// never in `rows` (not in the CSV and LaTeX exports, which are the official table).
    pub post_challenge: Vec<RowJson>,
    /// The table is frozen: nothing submitted since the freeze began is in it yet.
    pub frozen: bool,
}

/// Converts a ranked board to the JSON form.
pub fn to_json(track: &TrackRow, board: &Board) -> LeaderboardJson {
    let r = |v: f64| shown(track, v);
    let (seqs, rows) = (&board.seqs, &board.rows);
    let row_json = |row: &Row| RowJson {
        rank: row.rank,
        ate_rank: row.ate_rank,
        robustness_rank: row.robustness_rank,
        ate_rank_ub: row.ate_rank_ub,
        robustness_rank_ub: row.robustness_rank_ub,
        team: row.submission.team_name.clone(),
        method: row.submission.metadata.method.clone(),
        complete: row.complete,
        baseline: row.submission.baseline,
        submission_id: row.submission.id.clone(),
        submitted_at: rfc3339(row.submission.created_at),
        ate: row.ate.map(r),
        r_p: r(row.r_p),
        r_r: r(row.r_r),
        sequences: seqs
            .iter()
            .zip(&row.sequences)
            .map(|(q, c)| {
                (
                    q.slug.clone(),
                    c.map(|c| CellJson {
                        ate: r(c.ate),
                        r_p: r(c.r_p),
                        r_r: r(c.r_r),
                    }),
                )
            })
            .collect(),
        metadata: row.submission.metadata.clone(),
    };
    LeaderboardJson {
        track: track.slug.clone(),
        phase: board.phase,
        primary_metric: track.primary_metric,
        robustness_mode: track.robustness_mode,
        robustness_max: r(track.robustness_mode.max_score()),
        stale: board.stale.clone(),
        sequences: seqs.iter().map(|s| s.slug.clone()).collect(),
        categories: {
            let (order, groups) = grouped(seqs);
            let mut at = 0;
            groups
                .into_iter()
                .map(|(category, n)| {
                    let members = order[at..at + n]
                        .iter()
                        .map(|&i| seqs[i].slug.clone())
                        .collect();
                    at += n;
                    CategoryJson {
                        category,
                        sequences: members,
                    }
                })
                .collect()
        },
        rows: rows.iter().map(row_json).collect(),
        post_challenge: board.post_challenge.iter().map(row_json).collect(),
        frozen: board.frozen,
    }
}

pub(crate) fn csv_field(s: &str) -> String {
    // Also defuses spreadsheet formulas.
    let s = if s.starts_with(['=', '+', '-', '@']) {
        format!("'{s}")
    } else {
        s.to_owned()
    };
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s
    }
}

fn num(v: Option<f64>) -> String {
    v.map_or_else(String::new, |v| v.to_string())
}

/// The CSV form: one line per row, one column per sequence and metric.
pub fn to_csv(lb: &LeaderboardJson) -> String {
    let mut out = String::from(
        "rank,ate_rank,robustness_rank,team,method,complete,baseline,submission_id,submitted_at,ate,r_p,r_r",
    );
    for s in &lb.sequences {
        let _ = write!(out, ",{s}_ate,{s}_r_p,{s}_r_r");
    }
    // The rank bounds come last, so that the columns before keep their places.
    out.push_str(",robustness_mode,robustness_max,phase,ate_rank_ub,robustness_rank_ub\n");
    for row in &lb.rows {
        let _ = write!(
            out,
            "{},{},{},{},{},{},{},{},{},{},{},{}",
            row.rank,
            row.ate_rank,
            row.robustness_rank,
            csv_field(&row.team),
            csv_field(&row.method),
            row.complete,
            row.baseline,
            row.submission_id,
            row.submitted_at,
            num(row.ate),
            row.r_p,
            row.r_r
        );
        for s in &lb.sequences {
            let c = row.sequences.get(s).cloned().flatten();
            let _ = write!(
                out,
                ",{},{},{}",
                num(c.as_ref().map(|c| c.ate)),
                num(c.as_ref().map(|c| c.r_p)),
                num(c.as_ref().map(|c| c.r_r))
            );
        }
        let ub = |u: Option<usize>| u.map_or_else(String::new, |u| u.to_string());
        let _ = writeln!(
            out,
            ",{},{},{},{},{}",
            lb.robustness_mode,
            lb.robustness_max,
            lb.phase,
            ub(row.ate_rank_ub),
            ub(row.robustness_rank_ub)
        );
    }
    out
}

fn latex_escape(s: &str) -> String {
    let mut out = String::new();
    for ch in s.chars() {
        match ch {
            '\\' => out.push_str("\\textbackslash{}"),
            '&' | '%' | '$' | '#' | '_' | '{' | '}' => {
                out.push('\\');
                out.push(ch);
            }
            '~' => out.push_str("\\textasciitilde{}"),
            '^' => out.push_str("\\textasciicircum{}"),
            c => out.push(c),
        }
    }
    out
}

/// The LaTeX form: a tabular like the paper's tables: a header row of categories over the
/// sequence columns (ATE per sequence in metres), the average, R_p / R_r and both ranks; the
/// best value of each number column in bold; `*` marks incomplete entries. With `rank_ub`
/// (and rank bounds on the track) two more columns give both ranks' bounds (SPEC 3.9).
pub fn to_latex(lb: &LeaderboardJson, rank_ub: bool) -> String {
    let rank_ub = rank_ub && lb.rows.iter().any(|r| r.ate_rank_ub.is_some());
    let extra = if rank_ub { 7 } else { 5 };
    let columns: Vec<&String> = lb.categories.iter().flat_map(|c| &c.sequences).collect();
    let mut out = String::new();
    let groups: Vec<String> = lb
        .categories
        .iter()
        .map(|c| "r".repeat(c.sequences.len()))
        .collect();
    let _ = writeln!(
        out,
        "\\begin{{tabular}}{{l|{}|{}}}",
        groups.join("|"),
        "r".repeat(extra)
    );
    out.push_str("\\hline\n");
    let mut head = vec![String::new()];
    head.extend(lb.categories.iter().map(|c| {
        format!(
            "\\multicolumn{{{}}}{{c|}}{{{}}}",
            c.sequences.len(),
            latex_escape(&c.category)
        )
    }));
    head.extend(std::iter::repeat_n(String::new(), extra));
    let _ = writeln!(out, "{} \\\\", head.join(" & "));
    let mut head = vec!["Method".to_owned()];
    head.extend(columns.iter().map(|s| latex_escape(s)));
    head.extend(["Avg ATE (m)", "$R_p$", "$R_r$", "ATE rank", "Rob. rank"].map(str::to_owned));
    if rank_ub {
        head.extend(["ATE rank (UB)", "Rob. rank (UB)"].map(str::to_owned));
    }
    let _ = writeln!(out, "{} \\\\", head.join(" & "));
    out.push_str("\\hline\n");
    // Best values as written (3 decimals): the lowest ATE, the highest R_p / R_r.
    let cell = |row: &RowJson, s: &str| row.sequences.get(s).cloned().flatten().map(|c| c.ate);
    let best = |values: Vec<Option<f64>>, lowest: bool| {
        values
            .into_iter()
            .flatten()
            .map(|v| format!("{v:.3}"))
            .min_by(|a, b| {
                let (x, y) = (
                    a.parse::<f64>().unwrap_or(0.0),
                    b.parse::<f64>().unwrap_or(0.0),
                );
                if lowest {
                    x.total_cmp(&y)
                } else {
                    y.total_cmp(&x)
                }
            })
    };
    let best_cells: Vec<Option<String>> = columns
        .iter()
        .map(|s| best(lb.rows.iter().map(|r| cell(r, s)).collect(), true))
        .collect();
    let best_ate = best(lb.rows.iter().map(|r| r.ate).collect(), true);
    let best_rp = best(lb.rows.iter().map(|r| Some(r.r_p)).collect(), false);
    let best_rr = best(lb.rows.iter().map(|r| Some(r.r_r)).collect(), false);
    let bold = |text: String, best: &Option<String>, suffix: &str| {
        if best.as_deref() == Some(text.as_str()) {
            format!("\\textbf{{{text}}}{suffix}")
        } else {
            format!("{text}{suffix}")
        }
    };
    for row in &lb.rows {
        let star = if row.complete { "" } else { "*" };
        let mut cells = vec![format!(
            "{}{star} ({})",
            latex_escape(&row.method),
            latex_escape(&row.team)
        )];
        for (s, b) in columns.iter().zip(&best_cells) {
            cells.push(
                cell(row, s).map_or_else(|| "--".to_owned(), |v| bold(format!("{v:.3}"), b, "")),
            );
        }
        cells.push(row.ate.map_or_else(
            || "--".to_owned(),
            |a| bold(format!("{a:.3}"), &best_ate, star),
        ));
        cells.push(bold(format!("{:.3}", row.r_p), &best_rp, ""));
        cells.push(bold(format!("{:.3}", row.r_r), &best_rr, ""));
        cells.push(row.ate_rank.to_string());
        cells.push(row.robustness_rank.to_string());
        if rank_ub {
            let ub = |u: Option<usize>| u.map_or_else(|| "--".to_owned(), |u| u.to_string());
            cells.push(ub(row.ate_rank_ub));
            cells.push(ub(row.robustness_rank_ub));
        }
        let _ = writeln!(out, "{} \\\\", cells.join(" & "));
    }
    out.push_str("\\hline\n\\end{tabular}\n");
    let _ = writeln!(
        out,
        "% phase: {} ({})",
        lb.phase,
        match lb.phase {
            Phase::Public => "ranked on the public sequences",
            Phase::Final => "the final leaderboard",
        }
    );
    let _ = writeln!(
        out,
        "% R_p / R_r: robustness mode {}{}, perfect score {}",
        lb.robustness_mode,
        if lb.robustness_mode.is_compat() {
            " (the official Robustness_Metric script's numbers)"
        } else {
            " (SPEC 3.6)"
        },
        max_shown(lb.robustness_max)
    );
    if rank_ub {
        out.push_str("% rank (UB): 1 + the entries significantly better (Wilcoxon signed-rank test over the sequences, SPEC 3.9)\n");
    }
    out
}

/// The export formats of a leaderboard.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Export {
    Json,
    Csv,
    Latex,
}

impl Export {
    /// The file name extension of the format.
    pub fn extension(self) -> &'static str {
        match self {
            Self::Json => "json",
            Self::Csv => "csv",
            Self::Latex => "tex",
        }
    }

    /// The `Content-Disposition` of a download of track `slug`'s leaderboard on the UTC day of
    /// `now`: `attachment; filename="{slug}-leaderboard-{YYYY-MM-DD}.{ext}"` (slugs are
    /// lowercase letters, digits and dashes, so the name needs no quoting).
    pub fn disposition(self, slug: &str, now: i64) -> String {
        let day = chrono::DateTime::from_timestamp_millis(now)
            .map_or_else(String::new, |t| t.format("%Y-%m-%d").to_string());
        format!(
            "attachment; filename=\"{slug}-leaderboard-{day}.{}\"",
            self.extension()
        )
    }

    /// The `Content-Type` of the format.
    pub fn content_type(self) -> &'static str {
        match self {
            Self::Json => "application/json",
            Self::Csv => "text/csv; charset=utf-8",
            Self::Latex => "text/x-tex; charset=utf-8",
        }
    }

    /// The leaderboard in this format (`rank_ub`: LaTeX's optional rank-bound columns).
    ///
    /// # Errors
    /// Internal errors only (JSON serialisation).
    pub fn render(self, lb: &LeaderboardJson, rank_ub: bool) -> ApiResult<String> {
        Ok(match self {
            Self::Json => serde_json::to_string(lb).map_err(ApiError::internal)?,
            Self::Csv => to_csv(lb),
            Self::Latex => to_latex(lb, rank_ub),
        })
    }
}
