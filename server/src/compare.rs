//! Comparing 2 to 5 entries of a leaderboard sequence by sequence: each entry's ATE, RPE,
//! R_p and R_r where the reader may see them, the difference to the first entry, the best of
//! each sequence and metric, and the Wilcoxon signed-rank test of every pair (SPEC 3.9). The
//! page (`/tracks/{track}/compare`) and the API (`/api/v1/tracks/{track}/compare`) both call
//! [`compare`].
//!
//! The rules, where no other document fixes them:
//! - Entries are rows of the table the reader may see (the official table or the one after
//!   the deadline, of the phase asked for); any other id is a 404, as on the entry page.
//! - Numbers are the table's: rounded to 3 decimals where the track hides diagnostics
//!   (SPEC 7), differences of the rounded numbers rounded again. RPE (the translational RPE
//!   RMSE of the report) is no headline number: it is shown on `full` tracks and to
//!   organisers, and is `null` for everyone else.
//! - p-values are computed at full precision, like the rank bounds, so the pair's verdict
//!   agrees with the table's "Rank (UB)"; where the track hides diagnostics they are written
//!   with 3 decimals (0 then means below 0.0005).

use std::fmt::Write;

use serde::{Deserialize, Serialize};

use crate::db::tracks::TrackRow;
use crate::domain::{Phase, PrimaryMetric};
use crate::error::{ApiError, ApiResult};
use crate::figures::Reports;
use crate::leaderboard::{Board, csv_field, grouped, shown};
use crate::ranking::Row;
use crate::significance::{Better, pair};
use crate::state::AppState;
use slamboard_evaluator::RobustnessMode;

/// Fewest and most entries of a comparison.
pub const FEWEST: usize = 2;
pub const MOST: usize = 5;

/// The query of both routes (documentation; the handlers read it with [`CompareQuery::parse`]
/// so that `entries` may also repeat, as a form of check boxes sends it).
#[derive(Debug, Default, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct CompareQuery {
    /// The submission ids of 2 to 5 entries, comma-separated (`entries=a,b`; repeating the
    /// parameter works too). The first is the one the others are compared with.
    pub entries: Option<String>,
    /// `json` (the default) or `csv` (the API only).
    pub format: Option<String>,
    /// `public` or `final`, as on the leaderboard.
    pub phase: Option<String>,
}

/// A parsed query: the entries in order, without repeats.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Asked {
    pub entries: Vec<String>,
    pub format: Option<String>,
    pub phase: Option<String>,
}

impl CompareQuery {
    /// Reads the raw query string: every `entries` value, split at commas.
    ///
    /// # Errors
    /// 400 when fewer than [`FEWEST`] or more than [`MOST`] distinct entries are named.
    pub fn parse(raw: Option<&str>) -> ApiResult<Asked> {
        let mut asked = Asked {
            entries: Vec::new(),
            format: None,
            phase: None,
        };
        for (key, value) in url::form_urlencoded::parse(raw.unwrap_or("").as_bytes()) {
            match key.as_ref() {
                "entries" => {
                    for id in value.split(',').map(str::trim).filter(|v| !v.is_empty()) {
                        if !asked.entries.iter().any(|e| e == id) {
                            asked.entries.push(id.to_owned());
                        }
                    }
                }
                "format" => asked.format = Some(value.into_owned()),
                "phase" => asked.phase = Some(value.into_owned()),
                _ => {}
            }
        }
        let n = asked.entries.len();
        if !(FEWEST..=MOST).contains(&n) {
            return Err(ApiError::BadRequest(format!(
                "a comparison takes {FEWEST} to {MOST} different entries (entries=ID,ID,...); {n} given"
            )));
        }
        Ok(asked)
    }
}

/// One compared entry: its row of the table.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, utoipa::ToSchema)]
pub struct CompareEntry {
    pub submission_id: String,
    pub team: String,
    pub method: String,
    /// Its rank in its table (the official one, or the one after the deadline).
    pub rank: usize,
    pub ate_rank: usize,
    pub robustness_rank: usize,
    pub ate_rank_ub: Option<usize>,
    pub robustness_rank_ub: Option<usize>,
    pub complete: bool,
    pub baseline: bool,
    /// Submitted after the close of a `post_challenge` track (ranked apart).
    pub post_challenge: bool,
    pub ate: Option<f64>,
    pub r_p: f64,
    pub r_r: f64,
}

/// An entry's numbers on one sequence, or their difference to the first entry's.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, utoipa::ToSchema)]
pub struct CompareCell {
    pub ate: f64,
    /// The translational RPE RMSE (m); `null` where the reader may not see it.
    pub rpe: Option<f64>,
    pub r_p: f64,
    pub r_r: f64,
}

/// For each metric, the entries (indices into `entries`) with the best value of a sequence:
/// the lowest ATE and RPE, the highest R_p and R_r (several when equal as shown).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, utoipa::ToSchema)]
pub struct CompareBest {
    pub ate: Vec<usize>,
    pub rpe: Vec<usize>,
    pub r_p: Vec<usize>,
    pub r_r: Vec<usize>,
}

/// One sequence of the comparison, in the table's column order.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, utoipa::ToSchema)]
pub struct CompareSequence {
    pub sequence: String,
    pub name: String,
    pub category: String,
    /// One per entry, in the order of `entries`; `null` for a missing or failed sequence.
    pub cells: Vec<Option<CompareCell>>,
    /// Each entry minus the first; `null` for the first entry and where either lacks it.
    pub differences: Vec<Option<CompareCell>>,
    pub best: CompareBest,
}

/// The Wilcoxon signed-rank test of a pair on one metric (SPEC 3.9).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, utoipa::ToSchema)]
pub struct PairTest {
    /// The two-sided p-value.
    pub p: f64,
    /// The sequences compared (both have an ATE; for R_p every sequence, 0 where missing).
    pub sequences: usize,
    /// The entry (index into `entries`) with the better mean over those sequences; `null`
    /// when equal.
    pub better: Option<usize>,
    /// p is below the track's `significance_alpha` (never when that is 0).
    pub significant: bool,
}

/// Every pair of the compared entries.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, utoipa::ToSchema)]
pub struct ComparePair {
    /// Indices into `entries`, `a` < `b`.
    pub a: usize,
    pub b: usize,
    pub ate: PairTest,
    pub robustness: PairTest,
}

/// The comparison (`GET /api/v1/tracks/{track}/compare`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, utoipa::ToSchema)]
pub struct CompareJson {
    pub track: String,
    pub phase: Phase,
    pub primary_metric: PrimaryMetric,
    #[schema(value_type = String)]
    pub robustness_mode: RobustnessMode,
    /// The level of the pairs' tests (0: the track has them off and no pair is significant).
    pub significance_alpha: f64,
    /// Whether RPE is shown (on `full` tracks and to organisers).
    pub rpe_shown: bool,
    pub entries: Vec<CompareEntry>,
    pub sequences: Vec<CompareSequence>,
    pub pairs: Vec<ComparePair>,
}

/// The rows of `board` named by `ids`, in their order, and whether each is of the table after
/// the deadline.
///
/// # Errors
/// 404 for an id that is no row the reader may see.
pub fn chosen<'a>(board: &'a Board, ids: &[String]) -> ApiResult<Vec<(&'a Row, bool)>> {
    ids.iter()
        .map(|id| {
            let official = board.rows.iter().find(|r| &r.submission.id == id);
            let after = || board.post_challenge.iter().find(|r| &r.submission.id == id);
            official
                .map(|r| (r, false))
                .or_else(|| after().map(|r| (r, true)))
                .ok_or_else(|| ApiError::not_found(&format!("entry '{id}' of this leaderboard")))
        })
        .collect()
}

/// The translational RPE RMSE of a submission's `reports` on each of `seqs`.
fn rpe_of(reports: &Reports, seqs: &[crate::db::sequences::SequenceRow]) -> Vec<Option<f64>> {
    let mut out = vec![None; seqs.len()];
    for (slug, report) in reports {
        if let Some(at) = seqs.iter().position(|q| &q.slug == slug) {
            out[at] = Some(report.rpe_trans.rmse);
        }
    }
    out
}

/// The indices of the best values (`lower` or higher), equal ones all marked.
fn best_of(values: &[Option<f64>], lower: bool) -> Vec<usize> {
    let best = values.iter().flatten().copied().reduce(|a, b| {
        if (lower && b < a) || (!lower && b > a) {
            b
        } else {
            a
        }
    });
    values
        .iter()
        .enumerate()
        .filter(|(_, v)| v.is_some() && *v == &best)
        .map(|(i, _)| i)
        .collect()
}

/// A comparison with what it was made from: the entries' rows (and whether each is a
/// post-challenge one) and their reports, read once for the figures as well.
#[derive(Debug)]
pub struct Compared<'b> {
    pub json: CompareJson,
    pub rows: Vec<(&'b Row, bool)>,
    pub reports: Vec<Reports>,
}

/// Compares the entries `ids` of `board` (a table of `track` the reader may see), reading
/// each entry's reports once.
///
/// # Errors
/// 404 for an id that is no row of the table; database errors.
pub async fn compare<'b>(
    state: &AppState,
    track: &TrackRow,
    board: &'b Board,
    ids: &[String],
    organiser: bool,
) -> ApiResult<Compared<'b>> {
    let rows = chosen(board, ids)?;
    let rpe_shown = track.full_diagnostics() || organiser;
    let mut reports = Vec::with_capacity(rows.len());
    for (r, _) in &rows {
        reports.push(crate::figures::reports(state, &r.submission.id).await?);
    }
    let rpe: Vec<Vec<Option<f64>>> = reports
        .iter()
        .map(|rep| {
            if rpe_shown {
                rpe_of(rep, &board.seqs)
            } else {
                vec![None; board.seqs.len()]
            }
        })
        .collect();
    let json = build(track, board, &rows, &rpe, rpe_shown);
    Ok(Compared {
        json,
        rows,
        reports,
    })
}

/// [`compare`] once the RPE values are read (`rpe[e][i]`, full precision).
fn build(
    track: &TrackRow,
    board: &Board,
    rows: &[(&Row, bool)],
    rpe: &[Vec<Option<f64>>],
    rpe_shown: bool,
) -> CompareJson {
    let r = |v: f64| shown(track, v);
    let entries = rows
        .iter()
        .map(|(row, after)| CompareEntry {
            submission_id: row.submission.id.clone(),
            team: row.submission.team_name.clone(),
            method: row.submission.metadata.method.clone(),
            rank: row.rank,
            ate_rank: row.ate_rank,
            robustness_rank: row.robustness_rank,
            ate_rank_ub: row.ate_rank_ub,
            robustness_rank_ub: row.robustness_rank_ub,
            complete: row.complete,
            baseline: row.submission.baseline,
            post_challenge: *after,
            ate: row.ate.map(r),
            r_p: r(row.r_p),
            r_r: r(row.r_r),
        })
        .collect();
    let (order, _) = grouped(&board.seqs);
    let sequences = order
        .iter()
        .map(|&i| {
            let q = &board.seqs[i];
            let cells: Vec<Option<CompareCell>> = rows
                .iter()
                .zip(rpe)
                .map(|((row, _), rpe)| {
                    row.sequences[i].map(|s| CompareCell {
                        ate: r(s.ate),
                        rpe: rpe[i].filter(|_| rpe_shown).map(r),
                        r_p: r(s.r_p),
                        r_r: r(s.r_r),
                    })
                })
                .collect();
            let first = cells[0];
            let differences = cells
                .iter()
                .enumerate()
                .map(|(e, c)| {
                    let (c, f) = (e > 0).then_some(((*c)?, first?))?;
                    Some(CompareCell {
                        ate: r(c.ate - f.ate),
                        rpe: c.rpe.zip(f.rpe).map(|(a, b)| r(a - b)),
                        r_p: r(c.r_p - f.r_p),
                        r_r: r(c.r_r - f.r_r),
                    })
                })
                .collect();
            let column = |f: fn(&CompareCell) -> Option<f64>| -> Vec<Option<f64>> {
                cells.iter().map(|c| c.as_ref().and_then(f)).collect()
            };
            let best = CompareBest {
                ate: best_of(&column(|c| Some(c.ate)), true),
                rpe: best_of(&column(|c| c.rpe), true),
                r_p: best_of(&column(|c| Some(c.r_p)), false),
                r_r: best_of(&column(|c| Some(c.r_r)), false),
            };
            CompareSequence {
                sequence: q.slug.clone(),
                name: q.name.clone(),
                category: q.category.clone(),
                cells,
                differences,
                best,
            }
        })
        .collect();
    let alpha = track.significance_alpha.max(0.0);
    let p_shown = |p: f64| {
        if track.full_diagnostics() {
            p
        } else {
            (p * 1000.0).round() / 1000.0
        }
    };
    let test = |a: usize, b: usize, values: &dyn Fn(&Row) -> Vec<Option<f64>>, better| {
        let o = pair(&values(rows[a].0), &values(rows[b].0), better);
        PairTest {
            p: p_shown(o.p),
            sequences: o.paired,
            better: o.first_better.map(|first| if first { a } else { b }),
            significant: o.significant(alpha),
        }
    };
    let ate = |row: &Row| -> Vec<Option<f64>> {
        row.sequences.iter().map(|s| s.map(|s| s.ate)).collect()
    };
    let r_p = |row: &Row| -> Vec<Option<f64>> {
        row.sequences
            .iter()
            .map(|s| Some(s.map_or(0.0, |s| s.r_p)))
            .collect()
    };
    let mut pairs = Vec::new();
    for a in 0..rows.len() {
        for b in a + 1..rows.len() {
            pairs.push(ComparePair {
                a,
                b,
                ate: test(a, b, &ate, Better::Lower),
                robustness: test(a, b, &r_p, Better::Higher),
            });
        }
    }
    CompareJson {
        track: track.slug.clone(),
        phase: board.phase,
        primary_metric: track.primary_metric,
        robustness_mode: track.robustness_mode,
        significance_alpha: alpha,
        rpe_shown,
        entries,
        sequences,
        pairs,
    }
}

fn num(v: Option<f64>) -> String {
    v.map_or_else(String::new, |v| v.to_string())
}

/// The CSV form: one line per sequence and entry (in the table's column order, then the
/// entries' order), with the difference to the first entry and the metrics it is best in
/// (`ate;r_p`). The pairs' tests are in the JSON form only.
pub fn to_csv(c: &CompareJson) -> String {
    let mut out = String::from(
        "sequence,category,submission_id,team,method,ate,rpe,r_p,r_r,ate_difference,rpe_difference,r_p_difference,r_r_difference,best\n",
    );
    for s in &c.sequences {
        for (e, entry) in c.entries.iter().enumerate() {
            let cell = s.cells[e];
            let diff = s.differences[e];
            let best: Vec<&str> = [
                ("ate", &s.best.ate),
                ("rpe", &s.best.rpe),
                ("r_p", &s.best.r_p),
                ("r_r", &s.best.r_r),
            ]
            .into_iter()
            .filter(|(_, b)| b.contains(&e))
            .map(|(m, _)| m)
            .collect();
            let _ = writeln!(
                out,
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                csv_field(&s.sequence),
                csv_field(&s.category),
                entry.submission_id,
                csv_field(&entry.team),
                csv_field(&entry.method),
                num(cell.map(|c| c.ate)),
                num(cell.and_then(|c| c.rpe)),
                num(cell.map(|c| c.r_p)),
                num(cell.map(|c| c.r_r)),
                num(diff.map(|c| c.ate)),
                num(diff.and_then(|c| c.rpe)),
                num(diff.map(|c| c.r_p)),
                num(diff.map(|c| c.r_r)),
                best.join(";"),
            );
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn entries_are_read_from_commas_and_repeats_without_duplicates() {
        let asked = CompareQuery::parse(Some("entries=a,b&entries=c&entries=a&phase=public"))
            .expect("three entries");
        assert_eq!(asked.entries, ["a", "b", "c"]);
        assert_eq!(asked.phase.as_deref(), Some("public"));
        for bad in [
            None,
            Some("entries=a"),
            Some("entries=a,a"),
            Some("entries=1,2,3,4,5,6"),
        ] {
            let e = CompareQuery::parse(bad).expect_err("outside 2..=5");
            assert!(e.to_string().contains("2 to 5"), "{e}");
        }
    }

    #[test]
    fn the_best_marks_every_equal_value() {
        assert_eq!(
            best_of(&[Some(0.2), None, Some(0.1), Some(0.1)], true),
            [2, 3]
        );
        assert_eq!(best_of(&[Some(0.2), None, Some(0.1)], false), [0]);
        assert!(best_of(&[None, None], true).is_empty());
    }
}
