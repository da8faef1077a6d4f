//! Team pages: the submit form, the team's submissions, one submission with live status,
//! per-sequence results, F1 curves and (on `full` tracks) a trajectory plot.

use axum::extract::{Path, State};
use axum::response::IntoResponse;
use serde_json::json;

use super::{PageResult, PageUser, plots, render, see_other};
use crate::clock::utc_day_start;
use crate::db::submissions::Metadata;
use crate::db::{sequences, submissions, tracks};
use crate::domain::SubmissionStatus;
use crate::error::ApiError;
use crate::figures;
use crate::state::AppState;
use crate::submissions::{
    admit, cancel_submission, describe, submit_form as submit_service, visible_submission,
};
use crate::tracks::visible_track;
use crate::upload::multipart::{self, Upload};

/// The odometry types of the SubT-MRS paper's Table 2, offered as choices on the submit form
/// (with "other" and free text). The API takes any text.
const ODOMETRY_TYPES: [&str; 7] = [
    "LiDAR",
    "LiDAR-inertial",
    "Visual",
    "Visual-inertial",
    "Thermal-inertial",
    "LiDAR-visual-inertial",
    "Wheel-inertial",
];

/// The sensors offered as check boxes (field `sensor_<index>`), with free text for others.
const SENSORS: [&str; 8] = [
    "LiDAR",
    "IMU",
    "RGB camera",
    "Stereo camera",
    "Depth camera",
    "Thermal camera",
    "Wheel odometry",
    "GNSS",
];

/// The form's choice fields as the metadata's free text: `odometry_type` is the choice, or
/// `odometry_type_other` for "other"; `sensors` is the checked boxes and the other text,
/// joined by ", ".
fn fold_choices(form: &mut multipart::Form) {
    if form.text("odometry_type") == "other" {
        let other = form.text("odometry_type_other");
        form.text.insert("odometry_type".into(), other);
    }
    if !form.text.contains_key("sensors") {
        let mut sensors: Vec<String> = SENSORS
            .iter()
            .enumerate()
            .filter(|(i, _)| !form.text(&format!("sensor_{i}")).is_empty())
            .map(|(_, s)| (*s).to_owned())
            .collect();
        let other = form.text("sensors_other");
        if !other.is_empty() {
            sensors.push(other);
        }
        form.text.insert("sensors".into(), sensors.join(", "));
    }
}

/// The choice fields for the form, from what was typed (`values`): the odometry choice (or
/// "other" and its text), and each sensor box checked or not, with the rest as other text.
fn choices(values: &serde_json::Value) -> minijinja::Value {
    let text = |k: &str| {
        values
            .get(k)
            .and_then(|v| v.as_str())
            .unwrap_or("")
            .trim()
            .to_owned()
    };
    let odometry = text("odometry_type");
    let known = ODOMETRY_TYPES.contains(&odometry.as_str());
    let typed: Vec<String> = text("sensors")
        .split(',')
        .map(|s| s.trim().to_owned())
        .filter(|s| !s.is_empty())
        .collect();
    let sensors: Vec<_> = SENSORS
        .iter()
        .enumerate()
        .map(|(i, s)| {
            minijinja::context! { field => format!("sensor_{i}"), label => s, checked => typed.iter().any(|t| t.eq_ignore_ascii_case(s)) }
        })
        .collect();
    let other_sensors: Vec<&String> = typed
        .iter()
        .filter(|t| !SENSORS.iter().any(|s| t.eq_ignore_ascii_case(s)))
        .collect();
    minijinja::context! {
        odometry_types => ODOMETRY_TYPES,
        odometry => if known || odometry.is_empty() { odometry.clone() } else { "other".to_owned() },
        odometry_other => if known { String::new() } else { odometry },
        sensors => sensors,
        sensors_other => other_sensors.iter().map(|s| s.as_str()).collect::<Vec<_>>().join(", "),
    }
}

async fn form_page(
    state: &AppState,
    user: &PageUser,
    slug: &str,
    error: Option<String>,
    values: serde_json::Value,
    notice: Option<String>,
) -> PageResult<axum::response::Html<String>> {
    let who = user.require_team()?;
    let t = visible_track(state, slug, who.user.is_organiser).await?;
    let now = state.now();
    let failed_count = !t.full_diagnostics();
    let (today, total) = submissions::quota_use(
        &state.db,
        who.team.id,
        t.id,
        utc_day_start(now),
        failed_count,
    )
    .await?;
    let seqs = sequences::of_track(&state.db, t.id).await?;
    // Why the window is shut, for the page to say in its own words (the API's message has
    // the raw RFC 3339 time).
    let closed = crate::submissions::check_window(&t, now).err().map(|_| {
        let (kind, at) = if t.archived {
            ("archived", None)
        } else if t.opens_at.is_some_and(|o| now < o) {
            ("opens", t.opens_at)
        } else {
            ("closed", t.closes_at)
        };
        minijinja::context! { kind => kind, at => at }
    });
    let daily_left = t.daily_limit.map(|l| (l - today).max(0));
    let total_left = t.total_limit.map(|l| (l - total).max(0));
    let used_up = if total_left == Some(0) {
        Some("This team has used all its submissions to this track.".to_owned())
    } else if daily_left == Some(0) {
        Some(format!(
            "This team has used today's submissions to this track; the next is possible at {} (midnight UTC).",
            crate::clock::human_utc(utc_day_start(now) + 86_400_000)
        ))
    } else {
        None
    };
    let accepted = if t.require_rules {
        crate::db::rules::of_team(&state.db, who.team.id, t.id).await?
    } else {
        None
    };
    let rules_needed = t.require_rules && accepted.is_none();
    let disabled = closed.is_some() || used_up.is_some() || rules_needed;
    let ctx = minijinja::context! {
        track => minijinja::context! { slug => t.slug, name => t.name },
        sequences => seqs.iter().map(|s| s.slug.clone()).collect::<Vec<_>>(),
        daily_left => daily_left,
        total_left => total_left,
        used_up => used_up,
        disabled => disabled,
        rules_needed => rules_needed,
        accepted => accepted.map(|a| minijinja::context! { by => a.username, at => a.accepted_at }),
        notice => notice,
        closes_at => t.closes_at,
        choices => choices(&values),
        failed_count => failed_count,
        min_coverage => (t.min_coverage > 0.0).then(|| format!("{}", (t.min_coverage * 1000.0).round() / 10.0)),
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
    let notice = user.take_stash(&state, "notice").await?;
    Ok(
        form_page(&state, &user, &slug, None, serde_json::json!({}), notice)
            .await?
            .into_response(),
    )
}

/// `POST /tracks/{track}/submit` (multipart): on success to the submission's page; on error
/// the form again, with the message (file and line) and what was typed.
pub async fn submit(
    State(state): State<AppState>,
    user: PageUser,
    Path(slug): Path<String>,
    Upload(body): Upload,
) -> PageResult {
    let who = user.require_team()?;
    // The checks that need no body come first; their refusal shows on the form.
    let track = match admit(&state, &who, &slug).await {
        Ok(t) => t,
        Err(e @ (ApiError::NotFound(_) | ApiError::Database(_) | ApiError::Internal(_))) => {
            return Err(e.into());
        }
        Err(e) => {
            let (status, _) = e.status_and_code();
            let page = form_page(
                &state,
                &user,
                &slug,
                Some(e.public_message()),
                json!({}),
                None,
            );
            return Ok((status, page.await?).into_response());
        }
    };
    let mut form = multipart::read(&state.store, body).await?;
    fold_choices(&mut form);
    let values: serde_json::Map<String, serde_json::Value> = Metadata::names()
        .iter()
        .map(|k| ((*k).to_owned(), form.text(k).into()))
        .collect();
    match submit_service(&state, &who, &track, form, None).await {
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
                    None,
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
    let subs = crate::submissions::team_list(&state, who.team.id, false).await?;
    let now = state.now();
    // The tracks whose final ranking counts the team's selected submissions.
    let mut selections = Vec::new();
    let mut progress = Vec::new();
    let mut seen = std::collections::HashSet::new();
    for s in &subs {
        if !seen.insert(s.track.clone()) {
            continue;
        }
        let Some(t) = tracks::by_slug(&state.db, &s.track).await? else {
            continue;
        };
        progress.extend(team_progress(&t, &subs, now));
        if t.counted_entry == crate::domain::CountedEntry::Selected {
            let n = subs
                .iter()
                .filter(|x| x.track == t.slug && x.selected)
                .count();
            selections.push(minijinja::context! {
                track => t.slug, max => t.max_selected, selected => n,
                until => t.closes_at, open => t.closes_at.is_none_or(|c| now < c),
            });
        }
    }
    let open: Vec<String> = selections
        .iter()
        .filter(|s| s.get_attr("open").is_ok_and(|v| v.is_true()))
        .filter_map(|s| s.get_attr("track").ok().map(|v| v.to_string()))
        .collect();
    let notice = user.take_stash(&state, "notice").await?;
    Ok(render(
        "submissions.html",
        &user,
        minijinja::context! { submissions => subs, selections => selections, open_tracks => open, notice => notice, progress => progress },
    )?
    .into_response())
}

/// The figure of a team's submissions on track `t` over time: each scored one's value of the
/// track's primary metric (as the list shows it) and the best so far, with the same points as
/// a table; `None` before the first scored submission.
fn team_progress(
    t: &crate::db::tracks::TrackRow,
    subs: &[crate::submissions::SubmissionListItem],
    now: i64,
) -> Option<minijinja::Value> {
    use crate::domain::PrimaryMetric;
    let mut points: Vec<(i64, f64, &crate::submissions::SubmissionListItem)> = subs
        .iter()
        .filter(|s| s.track == t.slug)
        .filter_map(|s| {
            let h = s.summary?;
            let v = match t.primary_metric {
                PrimaryMetric::Ate => h.ate?,
                PrimaryMetric::RP => h.r_p,
                PrimaryMetric::RR => h.r_r,
            };
            Some((crate::clock::parse_rfc3339(&s.created_at).ok()?, v, s))
        })
        .collect();
    if points.is_empty() {
        return None;
    }
    // The list is newest first: oldest first, and in the order made where times are equal.
    points.reverse();
    points.sort_by_key(|p| p.0);
    let (words, lower) = super::public::metric_words(t.primary_metric);
    let id = format!("progress-{}", t.slug);
    let svg = super::plots::progress_figure(
        &id,
        &format!(
            "Your submissions' {words} on {}, with the best so far",
            t.name
        ),
        words,
        lower,
        &points
            .iter()
            .map(|p| (p.0, p.1, p.2.complete != Some(false)))
            .collect::<Vec<_>>(),
        true,
        now,
    );
    let mut best: Option<f64> = None;
    let rows: Vec<_> = points
        .iter()
        .map(|(at, v, s)| {
            let improves = best.is_none_or(|b| if lower { *v < b } else { *v > b });
            if improves {
                best = Some(*v);
            }
            minijinja::context! {
                at => at, value => format!("{v:.3}"), best => format!("{:.3}", best.unwrap_or(*v)),
                method => s.method, id => s.id, improves => improves,
            }
        })
        .collect();
    Some(
        minijinja::context! { track => t.slug, name => t.name, svg => svg, rows => rows, metric => words, id => id },
    )
}

/// `POST /submissions/{id}/select`: `selected=true` or `false`, the team's choice for the
/// final ranking.
pub async fn select(
    State(state): State<AppState>,
    user: PageUser,
    Path(id): Path<String>,
    axum::Form(f): axum::Form<std::collections::HashMap<String, String>>,
) -> PageResult {
    let who = user.require_team()?;
    let selected = f.get("selected").is_some_and(|v| v == "true");
    crate::submissions::select(&state, &who, &id, selected).await?;
    let notice = if selected {
        format!("Submission {id} selected for the final ranking.")
    } else {
        format!("Submission {id} no longer selected.")
    };
    user.stash(&state, "notice", &notice).await?;
    Ok(see_other("/submissions"))
}

/// `POST /submissions/{id}/withdraw`: `withdrawn=true` takes the team's submission off the
/// leaderboard, `false` puts it back.
pub async fn withdraw(
    State(state): State<AppState>,
    user: PageUser,
    Path(id): Path<String>,
    axum::Form(f): axum::Form<std::collections::HashMap<String, String>>,
) -> PageResult {
    let who = user.require_team()?;
    let withdrawn = f.get("withdrawn").is_none_or(|v| v != "false");
    crate::submissions::withdraw(&state, &who, &id, withdrawn).await?;
    let notice = if withdrawn {
        "Withdrawn from the leaderboard: it stays here, with its results, and can be put back."
    } else {
        "Back on the leaderboard."
    };
    user.stash(&state, "notice", notice).await?;
    Ok(see_other(&format!("/submissions/{id}")))
}

/// `GET /submissions/{id}`: its team and organisers; others get the 404 page.
pub async fn submission(
    State(state): State<AppState>,
    user: PageUser,
    Path(id): Path<String>,
) -> PageResult {
    submission_page(&state, &user, &id, None).await
}

/// A refused edit of a submission's description: the message and what was typed.
#[derive(Debug)]
struct RefusedEdit {
    status: axum::http::StatusCode,
    message: String,
    typed: std::collections::HashMap<String, String>,
}

/// `POST /submissions/{id}/metadata`: its team (until the close) or an organiser changes the
/// method's name, description, links and Table-2 fields. A refused change shows the page again
/// with the reason and what was typed.
pub async fn edit_submission(
    State(state): State<AppState>,
    user: PageUser,
    Path(id): Path<String>,
    axum::Form(f): axum::Form<std::collections::HashMap<String, String>>,
) -> PageResult {
    let u = user.require()?;
    let field = |name: &str| f.get(name).cloned();
    let change = crate::submissions::MetadataChange {
        method: field("method"),
        description: field("description"),
        paper_url: field("paper_url"),
        code_url: field("code_url"),
        odometry_type: field("odometry_type"),
        sensors: field("sensors"),
        hardware: field("hardware"),
        runtime_ms: field("runtime_ms"),
        cpu_gpu: field("cpu_gpu"),
        ram: field("ram"),
    };
    match crate::submissions::edit_metadata(&state, u, &id, change).await {
        Ok(_) => {
            user.stash(&state, "notice", "Saved: the leaderboard and this page show the new text; the change is in the history below.")
                .await?;
            Ok(see_other(&format!("/submissions/{id}")))
        }
        Err(e @ (ApiError::Unprocessable(_) | ApiError::Conflict(_))) => {
            let refused = RefusedEdit {
                status: e.status_and_code().0,
                message: e.public_message(),
                typed: f,
            };
            submission_page(&state, &user, &id, Some(refused)).await
        }
        Err(e) => Err(e.into()),
    }
}

/// `GET /submissions/{id}/files.zip`: the files its team uploaded (its team and organisers).
pub async fn files_zip(
    State(state): State<AppState>,
    user: PageUser,
    Path(id): Path<String>,
) -> PageResult {
    let u = user.require()?;
    let sub = visible_submission(&state, u, &id).await?;
    let file = crate::archive::submission_zip(&state, &sub.id).await?;
    Ok(crate::archive::zip_download(
        file,
        &format!("{}-{}.zip", sub.track_slug, sub.id),
    )?)
}

async fn submission_page(
    state: &AppState,
    user: &PageUser,
    id: &str,
    refused: Option<RefusedEdit>,
) -> PageResult {
    let u = user.require()?;
    let sub = visible_submission(state, u, id).await?;
    let notice = if refused.is_some() {
        None
    } else {
        user.take_stash(state, "notice").await?
    };
    let own = user.team.as_ref().is_some_and(|t| t.id == sub.team_id);
    let view = describe(state, &sub, u.is_organiser).await?;
    let track = tracks::by_id(&state.db, sub.track_id)
        .await?
        .ok_or_else(|| ApiError::not_found("track"))?;
    let all_seqs = sequences::of_track(&state.db, track.id).await?;
    let seqs = track.visible_sequences(&all_seqs, u.is_organiser, state.now());
    // Private sequences not shown yet: the page says how many there are (the track page says
    // so too), never how they fared.
    let withheld = all_seqs.len().saturating_sub(seqs.len());
    // The sequences in the leaderboard's column order (by category, then position); results
    // of sequences no longer in the track come last.
    let (order, _) = crate::leaderboard::grouped(&seqs);
    let column = |slug: &str| {
        order
            .iter()
            .position(|&i| seqs[i].slug == slug)
            .unwrap_or(usize::MAX)
    };
    let mut in_order: Vec<_> = view.sequences.iter().collect();
    in_order.sort_by_key(|(slug, _)| column(slug));
    let live = sub.status.is_pending();
    let mut figures = Vec::new();
    let mut plots_xy = Vec::new();
    if view.status == SubmissionStatus::Done {
        let full = u.is_organiser || track.full_diagnostics();
        let mode = track.robustness_mode;
        // One read of the reports for the curves and the trajectory plots.
        let reports = figures::reports(state, &sub.id).await?;
        let (label, v, w) = figures::labelled_curves(&sub, &reports, &seqs, full, mode);
        let (fp, fr) = plots::f1_figures(mode, &[(label.clone(), v)], &[(label, w)]);
        figures.extend([fp, fr]);
        if track.full_diagnostics() {
            for p in figures::trajectories(state, &track, &seqs, &sub, &reports).await? {
                let svg = plots::trajectory_figure(
                    &format!("trajectory-{}", p.slug),
                    &p.gt,
                    &p.est,
                    p.axes,
                );
                let rmse = view
                    .sequences
                    .get(&p.slug)
                    .and_then(|r| r.ate)
                    .unwrap_or(0.0);
                let indexed = seqs
                    .iter()
                    .find(|q| q.slug == p.slug)
                    .is_some_and(|q| q.duration_s.is_none());
                let errors =
                    plots::error_figure(&format!("errors-{}", p.slug), &p.errors, rmse, indexed);
                plots_xy.push(minijinja::context! { slug => p.slug, svg => svg, errors => errors });
            }
        }
    }
    let f = |v: Option<f64>| v.map_or_else(|| "—".to_owned(), |v| format!("{v:.3}"));
    let results: Vec<_> = in_order
        .iter()
        .map(|(slug, r)| minijinja::context! { slug => slug, status => r.status, ate => f(r.ate), r_p => f(r.r_p), r_r => f(r.r_r), error => r.error })
        .collect();
    let details: Vec<_> = in_order
        .iter()
        .filter_map(|(slug, r)| {
            let report: slamboard_evaluator::Report =
                serde_json::from_value(r.report.clone()?).ok()?;
            Some(report_details(slug, &report))
        })
        .collect();
    let summary = view.summary.as_ref().map(|s| {
        minijinja::context! { ate => f(s.ate), r_p => f(Some(s.r_p)), r_r => f(Some(s.r_r)) }
    });
    let ctx = minijinja::context! {
        track_name => track.name,
        notice => notice,
        own => own,
        withheld => withheld,
        reveal_at => track.reveal_time(),
        sub => view,
        results => results,
        summary => summary,
        refresh => live.then_some(2),
        live => live,
        figures => figures,
        trajectories => plots_xy,
        details => details,
        full => track.full_diagnostics() || u.is_organiser,
        robustness => robustness_note(&track),
        editable => u.is_organiser || (own && !track.archived && track.closes_at.is_none_or(|c| state.now() < c)),
        closes_at => track.closes_at,
        edit_error => refused.as_ref().map(|r| r.message.clone()),
        typed => refused.as_ref().map(|r| r.typed.clone()),
        metadata_fields => metadata_fields(&sub.metadata),
    };
    let status = refused.map_or(axum::http::StatusCode::OK, |r| r.status);
    Ok((status, render("submission.html", user, ctx)?).into_response())
}

/// The edit form's fields: `(name, label, value, long)`, in Table 2's order.
fn metadata_fields(m: &crate::domain::Metadata) -> Vec<minijinja::Value> {
    let labels = [
        "Method",
        "Description",
        "Paper link",
        "Code link",
        "Odometry type",
        "Sensors",
        "Hardware",
        "Runtime per frame (ms)",
        "CPU / GPU use (%)",
        "Memory use",
    ];
    m.pairs()
        .iter()
        .zip(labels)
        .map(|((name, value), label)| minijinja::context! { name => name, label => label, value => value, long => *name == "description" })
        .collect()
}

/// Every number of one sequence's report, as the submission page's details table shows it
/// (organisers and `full` tracks only: the caller gives no report otherwise), with the 6
/// decimals evo_ape and evo_rpe print.
fn report_details(slug: &str, r: &slamboard_evaluator::Report) -> minijinja::Value {
    let stats = |s: &slamboard_evaluator::stats::Stats| {
        minijinja::context! {
            rmse => format!("{:.6}", s.rmse), mean => format!("{:.6}", s.mean),
            median => format!("{:.6}", s.median), std => format!("{:.6}", s.std),
            max => format!("{:.6}", s.max),
        }
    };
    minijinja::context! {
        slug => slug,
        matched => r.matched,
        coverage => r.robustness.as_ref().map(|rb| format!("{:.1}%", rb.coverage() * 100.0)),
        ate => stats(&r.ate),
        ate_rot => stats(&r.ate_rot_deg),
        rpe_trans => stats(&r.rpe_trans),
        rpe_rot => stats(&r.rpe_rot_deg),
        align => r.alignment.mode,
        scale => format!("{:.6}", r.alignment.scale),
        warnings => r.warnings,
    }
}

/// What the pages say next to R_p / R_r of a compatibility mode: its name and what a perfect
/// estimate scores there (nothing for `spec`, whose maximum is SPEC 3.6's `1 - e^-10`).
pub fn robustness_note(track: &crate::db::tracks::TrackRow) -> Option<String> {
    let mode = track.robustness_mode;
    mode.is_compat().then(|| {
        let max = crate::leaderboard::shown(track, mode.max_score());
        format!(
            "R_p / R_r in mode {mode}, the official Robustness_Metric script's numbers: at most {}, not SPEC 3.6 values",
            crate::leaderboard::max_shown(max)
        )
    })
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
