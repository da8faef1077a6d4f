//! Team pages: the submit form, the team's submissions, one submission with live status,
//! per-sequence results, F1 curves and (on `full` tracks) a trajectory plot.

use axum::extract::{Path, State};
use axum::response::IntoResponse;

use super::{PageResult, PageUser, plots, render, see_other};
use crate::clock::{rfc3339, utc_day_start};
use crate::db::{sequences, submissions, tracks};
use crate::error::ApiError;
use crate::routes::multipart;
use crate::routes::submissions::{
    cancel_submission, describe, submit_form as submit_service, visible_submission,
};
use crate::state::AppState;
use crate::store::Kind;
use crate::tracks::visible_track;
use crate::upload::parse_named;

/// Plot points (x, y) in metres.
type Points = Vec<(f64, f64)>;

const META_FIELDS: [&str; 10] = [
    "method",
    "description",
    "paper_url",
    "code_url",
    "odometry_type",
    "sensors",
    "hardware",
    "runtime_ms",
    "cpu_gpu",
    "ram",
];

async fn form_page(
    state: &AppState,
    user: &PageUser,
    slug: &str,
    error: Option<String>,
    values: serde_json::Value,
) -> PageResult<axum::response::Html<String>> {
    let who = user.require_team()?;
    let t = visible_track(state, slug, who.user.is_organiser).await?;
    let now = state.now();
    let (today, total) =
        submissions::quota_use(state.db.pool(), who.team.id, t.id, utc_day_start(now)).await?;
    let seqs = sequences::of_track(state.db.pool(), t.id).await?;
    let closed = crate::submit::check_window(&t, now)
        .err()
        .map(|e| e.public_message());
    let ctx = minijinja::context! {
        track => minijinja::context! { slug => t.slug, name => t.name },
        sequences => seqs.iter().map(|s| s.slug.clone()).collect::<Vec<_>>(),
        daily_left => t.daily_limit.map(|l| (l - today).max(0)),
        total_left => t.total_limit.map(|l| (l - total).max(0)),
        closed => closed,
        error => error,
        values => values,
    };
    render("submit.html", user, ctx)
}

/// `GET /tracks/{track}/submit`.
pub async fn submit_form(
    State(state): State<AppState>,
    user: PageUser,
    Path(slug): Path<String>,
) -> PageResult {
    Ok(form_page(&state, &user, &slug, None, serde_json::json!({}))
        .await?
        .into_response())
}

/// `POST /tracks/{track}/submit` (multipart): on success to the submission's page; on error
/// the form again, with the message (file and line) and what was typed.
pub async fn submit(
    State(state): State<AppState>,
    user: PageUser,
    Path(slug): Path<String>,
    crate::routes::multipart::Upload(body): crate::routes::multipart::Upload,
) -> PageResult {
    let who = user.require_team()?;
    let form = multipart::read(&state.store, body).await?;
    let values: serde_json::Map<String, serde_json::Value> = META_FIELDS
        .iter()
        .map(|k| ((*k).to_owned(), form.text(k).into()))
        .collect();
    match submit_service(&state, &who, &slug, form, None).await {
        Ok(id) => Ok(see_other(&format!("/submissions/{id}"))),
        Err(e @ (ApiError::NotFound(_) | ApiError::Database(_) | ApiError::Internal(_))) => {
            Err(e.into())
        }
        Err(e) => {
            let (status, _) = e.status_and_code();
            Ok((
                status,
                form_page(
                    &state,
                    &user,
                    &slug,
                    Some(e.public_message()),
                    values.into(),
                )
                .await?,
            )
                .into_response())
        }
    }
}

/// `GET /submissions`: the team's submissions.
pub async fn submissions(State(state): State<AppState>, user: PageUser) -> PageResult {
    let who = user.require_team()?;
    let subs: Vec<_> = submissions::of_team(state.db.pool(), who.team.id)
        .await?
        .into_iter()
        .map(|s| minijinja::context! { id => s.id, track => s.track_slug, method => s.method, status => s.status, created_at => rfc3339(s.created_at) })
        .collect();
    Ok(render(
        "submissions.html",
        &user,
        minijinja::context! { submissions => subs },
    )?
    .into_response())
}

/// Aligned estimate and GT positions (x, y) of one sequence, for the plot on `full` tracks.
fn trajectory_points(
    state: &AppState,
    gt_seq: &crate::db::sequences::SequenceRow,
    file: &crate::db::submissions::FileRow,
    report: &slamboard_evaluator::Report,
    params: &slamboard_evaluator::Params,
) -> Option<(Points, Points)> {
    let gt = state
        .ground_truths
        .load(&state.store, gt_seq, params)
        .ok()?;
    let est = parse_named(
        &state.store.path(Kind::Upload, &file.sha256),
        &file.file_name,
        file.format.parse().ok()?,
        params.max_poses,
    )
    .ok()?;
    let gt_xy = gt.positions().iter().map(|p| (p[0], p[1])).collect();
    let est_xy = est
        .trajectory
        .positions()
        .iter()
        .map(|p| {
            let [x, y, _] = report.alignment.position([p[0], p[1], p[2]]);
            (x, y)
        })
        .collect();
    Some((gt_xy, est_xy))
}

/// `GET /submissions/{id}`: its team and organisers; others get the 404 page.
pub async fn submission(
    State(state): State<AppState>,
    user: PageUser,
    Path(id): Path<String>,
) -> PageResult {
    let u = user.require()?;
    let sub = visible_submission(&state, u, &id).await?;
    let view = describe(&state, &sub, u.is_organiser).await?;
    let track = tracks::by_id(state.db.pool(), sub.track_id)
        .await?
        .ok_or_else(|| ApiError::not_found("track"))?;
    let seqs = sequences::of_track(state.db.pool(), track.id).await?;
    let live = matches!(sub.status.as_str(), "queued" | "running");
    let mut figures = Vec::new();
    let mut plots_xy = Vec::new();
    if sub.status == "done" {
        let (v, w) = crate::pages::public::curves(&state, &sub.id, seqs.len()).await?;
        let label = format!("{} ({})", sub.method, sub.team_name);
        figures.push(plots::f1_figure(
            "f1-position",
            "F1 of linear velocity against threshold",
            "m/s",
            &[(label.clone(), v)],
        ));
        figures.push(plots::f1_figure(
            "f1-rotation",
            "F1 of angular velocity against threshold",
            "rad/s",
            &[(label, w)],
        ));
        if track.full_diagnostics() {
            let files = submissions::files(state.db.pool(), &sub.id).await?;
            let params = track.params();
            for (slug, report) in crate::db::results::reports_of(state.db.pool(), &sub.id).await? {
                let (Some(seq), Some(file), Some(report)) = (
                    seqs.iter().find(|s| s.slug == slug),
                    files.iter().find(|f| f.slug == slug),
                    report
                        .as_deref()
                        .and_then(|r| serde_json::from_str::<slamboard_evaluator::Report>(r).ok()),
                ) else {
                    continue;
                };
                let (seq, file) = (seq.clone(), file.clone());
                let st = state.clone();
                let pts = tokio::task::spawn_blocking(move || {
                    trajectory_points(&st, &seq, &file, &report, &params)
                })
                .await
                .map_err(ApiError::internal)?;
                if let Some((gt, est)) = pts {
                    plots_xy.push(minijinja::context! { slug => slug.clone(), svg => plots::trajectory_figure(&format!("trajectory-{slug}"), &gt, &est) });
                }
            }
        }
    }
    let f = |v: Option<f64>| v.map_or_else(|| "—".to_owned(), |v| format!("{v:.3}"));
    let results: Vec<_> = view
        .sequences
        .iter()
        .map(|(slug, r)| minijinja::context! { slug => slug, status => r.status, ate => f(r.ate), r_p => f(r.r_p), r_r => f(r.r_r), error => r.error })
        .collect();
    let summary = view.summary.as_ref().map(|s| {
        minijinja::context! { ate => f(s["ate"].as_f64()), r_p => f(s["r_p"].as_f64()), r_r => f(s["r_r"].as_f64()) }
    });
    let ctx = minijinja::context! {
        sub => view,
        results => results,
        summary => summary,
        refresh => live.then_some(2),
        live => live,
        figures => figures,
        trajectories => plots_xy,
        full => track.full_diagnostics() || u.is_organiser,
    };
    Ok(render("submission.html", &user, ctx)?.into_response())
}

/// `POST /submissions/{id}/cancel`.
pub async fn cancel(
    State(state): State<AppState>,
    user: PageUser,
    Path(id): Path<String>,
) -> PageResult {
    let u = user.require()?;
    cancel_submission(&state, u, &id).await?;
    Ok(see_other(&format!("/submissions/{id}")))
}
