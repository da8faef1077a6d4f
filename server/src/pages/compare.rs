//! `GET /tracks/{track}/compare?entries=ID,ID[,...]`: 2 to 5 entries of a leaderboard side by
//! side ([`crate::compare`]): per-sequence tables of each metric, every pair's test, the F1
//! curves of each sequence overlaid, and on `full` tracks (or for organisers) the aligned
//! trajectories over the ground truth.

use axum::extract::{Path, RawQuery, State};
use axum::response::IntoResponse;

use super::{PageResult, PageUser, plots, render};
use crate::compare::{CompareJson, CompareQuery};
use crate::figures::{curve_shown, sequence_curves, trajectories};
use crate::leaderboard::{grouped, rows};
use crate::state::AppState;

/// The figure label of an entry.
fn label(c: &CompareJson, e: usize) -> String {
    format!("{} ({})", c.entries[e].method, c.entries[e].team)
}

/// A method's name in a column header: at most 18 characters.
fn short(method: &str) -> String {
    let mut s: String = method.chars().take(18).collect();
    if method.chars().count() > 18 {
        s.push('…');
    }
    s
}

/// One metric's table: a row per sequence, a column per entry.
fn metric_table(
    c: &CompareJson,
    key: &str,
    metric: &str,
    value: fn(&crate::compare::CompareCell) -> Option<f64>,
    best: fn(&crate::compare::CompareBest) -> &Vec<usize>,
) -> minijinja::Value {
    let rows: Vec<_> = c
        .sequences
        .iter()
        .map(|s| {
            let cells: Vec<_> = (0..c.entries.len())
                .map(|e| {
                    let v = s.cells[e].as_ref().and_then(value);
                    let d = s.differences[e].as_ref().and_then(value);
                    minijinja::context! {
                        text => v.map_or_else(|| "—".to_owned(), |v| format!("{v:.3}")),
                        difference => d.map(|d| format!("{d:+.3}")),
                        best => v.is_some() && best(&s.best).contains(&e),
                    }
                })
                .collect();
            minijinja::context! { sequence => s.sequence, name => s.name, category => s.category, cells => cells }
        })
        .collect();
    minijinja::context! { key => key, metric => minijinja::Value::from_safe_string(metric.to_owned()), rows => rows }
}

/// The F1 curves of each entry, overlaid per sequence in column `order`, at the precision the
/// track's figures use (`full`, else [`crate::figures::CURVE_DECIMALS`]).
fn f1_per_sequence(
    c: &CompareJson,
    seqs: &[crate::db::sequences::SequenceRow],
    order: &[usize],
    reports: &[crate::figures::Reports],
    mode: slamboard_evaluator::RobustnessMode,
    full: bool,
) -> Vec<minijinja::Value> {
    let curves: Vec<_> = reports
        .iter()
        .map(|r| sequence_curves(r, seqs, mode))
        .collect();
    let mut f1 = Vec::new();
    for &i in order {
        let q = &seqs[i];
        let series = |rot: bool| -> Vec<(String, Vec<f64>)> {
            curves
                .iter()
                .enumerate()
                .filter_map(|(e, per)| {
                    let (v, w) = per[i].as_ref()?;
                    Some((label(c, e), curve_shown(if rot { w } else { v }, full)))
                })
                .collect()
        };
        let (pos, rot) = (series(false), series(true));
        if pos.is_empty() {
            continue;
        }
        let (fp, fr) = plots::f1_figures_as(mode, &pos, &rot, &format!("-{}", q.slug));
        f1.push(minijinja::context! { sequence => q.slug, name => q.name, figures => [fp, fr] });
    }
    f1
}

/// The entries' aligned trajectories overlaid on the ground truth, per sequence in column
/// `order`: for callers that may see the ground truth only (`full` tracks, organisers).
///
/// # Errors
/// Database errors.
async fn trajectory_overlays(
    state: &AppState,
    t: &crate::db::tracks::TrackRow,
    c: &CompareJson,
    seqs: &[crate::db::sequences::SequenceRow],
    order: &[usize],
    chosen: &[(&crate::ranking::Row, bool)],
    reports: &[crate::figures::Reports],
) -> Result<Vec<minijinja::Value>, crate::error::ApiError> {
    let mut plots_of = Vec::with_capacity(chosen.len());
    for ((row, _), r) in chosen.iter().zip(reports) {
        plots_of.push(trajectories(state, t, seqs, &row.submission, r).await?);
    }
    let mut paths = Vec::new();
    for &i in order {
        let q = &seqs[i];
        let mut gt = None;
        let mut series = Vec::new();
        for (e, plots_e) in plots_of.iter().enumerate() {
            if let Some(p) = plots_e.iter().find(|p| p.slug == q.slug) {
                gt.get_or_insert((p.gt.clone(), p.axes));
                series.push((label(c, e), p.est.clone()));
            }
        }
        if let Some((gt, axes)) = gt {
            let svg =
                plots::overlay_figure(&format!("trajectories-{}", q.slug), &gt, &series, axes);
            paths.push(minijinja::context! { sequence => q.slug, name => q.name, svg => svg });
        }
    }
    Ok(paths)
}

/// `GET /tracks/{track}/compare`.
pub async fn page(
    State(state): State<AppState>,
    user: PageUser,
    Path(slug): Path<String>,
    RawQuery(raw): RawQuery,
) -> PageResult {
    let asked = CompareQuery::parse(raw.as_deref())?;
    let organiser = user.is_organiser();
    let t = crate::leaderboard::visible_leaderboard(&state, &slug, organiser).await?;
    let phase = crate::leaderboard::parse_phase(asked.phase.as_deref())?;
    let (phase, _) = super::public::page_phase(&t, phase, organiser, user.now)?;
    let board = rows(&state, &t, phase, organiser).await?;
    let compared = crate::compare::compare(&state, &t, &board, &asked.entries, organiser).await?;
    let (c, chosen, reports) = (compared.json, compared.rows, compared.reports);
    let (order, _) = grouped(&board.seqs);
    let full = t.full_diagnostics();
    let f1 = f1_per_sequence(&c, &board.seqs, &order, &reports, t.robustness_mode, full);
    // Trajectories over the ground truth: only for readers who may see it (SPEC 7).
    let paths = if full || organiser {
        trajectory_overlays(&state, &t, &c, &board.seqs, &order, &chosen, &reports).await?
    } else {
        Vec::new()
    };
    let pairs: Vec<_> = c
        .pairs
        .iter()
        .map(|p| {
            let test = |x: &crate::compare::PairTest| {
                minijinja::context! {
                    p => if x.p < 0.001 { "< 0.001".to_owned() } else { format!("{:.3}", x.p) },
                    sequences => x.sequences,
                    better => x.better.map(|b| c.entries[b].method.clone()),
                    significant => x.significant,
                }
            };
            minijinja::context! {
                a => label(&c, p.a), b => label(&c, p.b), ate => test(&p.ate), robustness => test(&p.robustness),
            }
        })
        .collect();
    let mut tables = vec![
        metric_table(
            &c,
            "ate",
            "ATE (m), lower is better",
            |x| Some(x.ate),
            |b| &b.ate,
        ),
        metric_table(
            &c,
            "r_p",
            "R<sub>p</sub>, higher is better",
            |x| Some(x.r_p),
            |b| &b.r_p,
        ),
        metric_table(
            &c,
            "r_r",
            "R<sub>r</sub>, higher is better",
            |x| Some(x.r_r),
            |b| &b.r_r,
        ),
    ];
    if c.rpe_shown {
        tables.insert(
            1,
            metric_table(
                &c,
                "rpe",
                "RPE (m, translation RMSE), lower is better",
                |x| x.rpe,
                |b| &b.rpe,
            ),
        );
    }
    let ids = c
        .entries
        .iter()
        .map(|e| e.submission_id.as_str())
        .collect::<Vec<_>>()
        .join(",");
    let ctx = minijinja::context! {
        track => minijinja::context! { slug => t.slug, name => t.name, primary_metric => t.primary_metric },
        phase => c.phase,
        alpha => c.significance_alpha,
        entries => c.entries.iter().map(|e| minijinja::context! {
            id => e.submission_id, team => e.team, method => e.method, rank => e.rank,
            short => short(&e.method),
            ub => match t.primary_metric {
                crate::domain::PrimaryMetric::Ate => e.ate_rank_ub,
                _ => e.robustness_rank_ub,
            },
            complete => e.complete, baseline => e.baseline, post_challenge => e.post_challenge,
            ate => e.ate.map(|v| format!("{v:.3}")), r_p => format!("{:.3}", e.r_p), r_r => format!("{:.3}", e.r_r),
        }).collect::<Vec<_>>(),
        tables => tables,
        pairs => pairs,
        f1 => f1,
        trajectories => paths,
        csv => format!("/api/v1/tracks/{}/compare?entries={ids}&phase={}&format=csv", t.slug, c.phase),
        json => format!("/api/v1/tracks/{}/compare?entries={ids}&phase={}", t.slug, c.phase),
        robustness => crate::pages::team::robustness_note(&t),
    };
    let user = user.clone();
    Ok(
        tokio::task::spawn_blocking(move || render("compare.html", &user, ctx))
            .await
            .map_err(|e| super::PageError(crate::error::ApiError::internal(e)))??
            .into_response(),
    )
}
