//! Organiser pages: tracks (create, edit every setting, publish), sequences and their ground
//! truth, rescore, hide / flag / baseline / cancel, and the queue.

use std::collections::HashMap;

use axum::Form;
use axum::extract::{Path, State};
use axum::response::IntoResponse;

use super::{PageResult, PageUser, render, see_other};
use crate::clock::rfc3339;
use crate::db::{jobs, sequences, submissions, tracks};
use crate::error::ApiError;
use crate::state::AppState;
use crate::tracks::rescore_track;
use crate::tracks::{
    NewSequence, TrackSettings, add_ground_truth, apply, create_track as create_track_service,
    visible_track,
};
use crate::upload::multipart;

/// `GET /admin`: tracks, the create form, the queue.
pub async fn index(State(state): State<AppState>, user: PageUser) -> PageResult {
    user.require_organiser()?;
    let (new_worker_token, notice) = match user.take_any_stash(&state).await? {
        Some((k, v)) if k == "worker_token" => (Some(v), None),
        Some((k, v)) if k == "notice" => (None, Some(v)),
        _ => (None, None),
    };
    index_page(&state, &user, None, new_worker_token, notice).await
}

async fn index_page(
    state: &AppState,
    user: &PageUser,
    refused: Option<Refusal>,
    new_worker_token: Option<String>,
    notice: Option<String>,
) -> PageResult {
    let all: Vec<_> = tracks::list(&state.db, true)
        .await?
        .into_iter()
        .map(|t| minijinja::context! { slug => t.slug, name => t.name, visibility => t.visibility, modality => t.modality })
        .collect();
    let counts: HashMap<String, i64> = jobs::counts(&state.db).await?.into_iter().collect();
    let recent: Vec<_> = jobs::recent(&state.db, None, None, 30)
        .await?
        .into_iter()
        .map(job_context)
        .collect();
    let status = if refused.is_some() {
        axum::http::StatusCode::UNPROCESSABLE_ENTITY
    } else {
        axum::http::StatusCode::OK
    };
    let workers: Vec<_> = crate::db::worker_tokens::list(&state.db)
        .await?
        .into_iter()
        .map(|t| minijinja::context! { id => t.id, name => t.name, tracks => t.tracks, prefix => t.prefix, created_at => rfc3339(t.created_at), last_used_at => t.last_used_at.map(rfc3339), revoked => t.revoked_at.is_some() })
        .collect();
    let form = refused.as_ref().map(|r| r.form);
    let mut challenge = crate::challenge::get(state).await?;
    let mut timeline_text = challenge
        .timeline
        .iter()
        .map(|e| format!("{} {}", e.at, e.title))
        .collect::<Vec<_>>()
        .join("\n");
    if let Some(r) = refused.as_ref().filter(|r| r.form == "challenge") {
        for (k, slot) in [
            ("name", &mut challenge.name),
            ("overview", &mut challenge.overview),
            ("rules", &mut challenge.rules),
            ("evaluation", &mut challenge.evaluation),
            ("submission", &mut challenge.submission),
            ("discussion_url", &mut challenge.discussion_url),
            ("timeline", &mut timeline_text),
        ] {
            if let Some(v) = r.typed.get(k) {
                slot.clone_from(v);
            }
        }
    }
    let news: Vec<_> = crate::db::announcements::list(&state.db, None, true, 50)
        .await?
        .into_iter()
        .map(|a| minijinja::context! { id => a.id, title => a.title, track => a.track_slug, at => a.created_at })
        .collect();
    let ctx = minijinja::context! {
        challenge => challenge,
        timeline_text => timeline_text,
        announcements => news,
        announcement => refused.as_ref().filter(|r| r.form == "announcement").map(|r| r.typed.clone()).unwrap_or_default(),
        tracks => all, counts => counts, jobs => recent, workers => workers, new_worker_token => new_worker_token, notice => notice,
        error => refused.as_ref().map(|r| r.message.clone()),
        error_form => form,
        error_field => refused.as_ref().and_then(|r| r.field.clone()),
        values => refused.as_ref().filter(|r| r.form == "track").map(|r| r.typed.clone()).unwrap_or_default(),
        worker_name => refused.as_ref().filter(|r| r.form == "worker").and_then(|r| r.typed.get("name").cloned()),
        worker_tracks => refused.as_ref().filter(|r| r.form == "worker").and_then(|r| r.typed.get("tracks").cloned()),
    };
    Ok((status, render("admin.html", user, ctx)?).into_response())
}

/// A form field, trimmed.
pub(super) fn text(f: &HashMap<String, String>, k: &str) -> Option<String> {
    f.get(k).map(|v| v.trim().to_owned())
}

fn number<T: std::str::FromStr>(
    f: &HashMap<String, String>,
    k: &str,
) -> Result<Option<T>, ApiError> {
    match text(f, k).filter(|v| !v.is_empty()) {
        None => Ok(None),
        Some(v) => v
            .parse()
            .map(Some)
            .map_err(|_| ApiError::Unprocessable(format!("{k} must be a number, got '{v}'"))),
    }
}

fn choice<T: std::str::FromStr>(f: &HashMap<String, String>, k: &str) -> Result<Option<T>, ApiError>
where
    T::Err: std::fmt::Display,
{
    match text(f, k).filter(|v| !v.is_empty()) {
        None => Ok(None),
        Some(v) => v
            .parse()
            .map(Some)
            .map_err(|e| ApiError::Unprocessable(format!("{k}: {e}"))),
    }
}

/// A `datetime-local` picker's value (`2026-12-31T23:59` or `2026-12-31T23:59:30`: no zone,
/// the form says the times are UTC) as RFC 3339 in UTC; any other text as it is, for the
/// parser to accept (an offset typed by hand) or refuse with its message.
fn from_picker(v: String) -> String {
    let b = v.as_bytes();
    let local = v.is_ascii()
        && b.get(10) == Some(&b'T')
        && b.get(4) == Some(&b'-')
        && b.iter().skip(11).all(|c| c.is_ascii_digit() || *c == b':');
    match v.len() {
        16 if local => format!("{v}:00Z"),
        19 if local => format!("{v}Z"),
        _ => v,
    }
}

/// A time as a `datetime-local` picker shows it, in UTC (`2026-12-31T23:59:00`).
fn to_picker(ms: Option<i64>) -> String {
    ms.map(|ms| rfc3339(ms).chars().take(19).collect())
        .unwrap_or_default()
}

/// Settings from a form: empty text keeps a setting; empty limits and times clear them.
fn settings_from(f: &HashMap<String, String>) -> Result<TrackSettings, ApiError> {
    let clearable_int = |k: &str| -> Result<Option<Option<i64>>, ApiError> {
        if f.contains_key(k) {
            Ok(Some(number(f, k)?))
        } else {
            Ok(None)
        }
    };
    let clearable_time = |k: &str| {
        f.contains_key(k)
            .then(|| text(f, k).filter(|v| !v.is_empty()).map(from_picker))
    };
    let keep = |k: &str| text(f, k).filter(|v| !v.is_empty());
    Ok(TrackSettings {
        archived: None,
        slug: keep("slug"),
        name: keep("name"),
        description: text(f, "description"),
        modality: text(f, "modality"),
        visibility: choice(f, "visibility")?,
        leaderboard_visibility: choice(f, "leaderboard_visibility")?,
        diagnostics: choice(f, "diagnostics")?,
        averaging: choice(f, "averaging")?,
        align: choice(f, "align")?,
        max_diff: number(f, "max_diff")?,
        dt: number(f, "dt")?,
        gap_max: number(f, "gap_max")?,
        max_poses: number(f, "max_poses")?,
        min_coverage: number(f, "min_coverage")?,
        robustness_mode: choice(f, "robustness_mode")?,
        primary_metric: choice(f, "primary_metric")?,
        counted_entry: choice(f, "counted_entry")?,
        daily_limit: clearable_int("daily_limit")?,
        total_limit: clearable_int("total_limit")?,
        opens_at: clearable_time("opens_at"),
        closes_at: clearable_time("closes_at"),
        overview: f.get("overview").cloned(),
        rules: f.get("rules").cloned(),
        evaluation: f.get("evaluation").cloned(),
        submission: f.get("submission").cloned(),
        require_rules: choice(f, "require_rules")?,
        reveal_at: clearable_time("reveal_at"),
        final_ranking: choice(f, "final_ranking")?,
        max_selected: number(f, "max_selected")?,
        post_challenge: choice(f, "post_challenge")?,
        freeze_hours: number(f, "freeze_hours")?,
        significance_alpha: number(f, "significance_alpha")?,
    })
}

/// `POST /admin/tracks`.
pub async fn create_track(
    State(state): State<AppState>,
    user: PageUser,
    Form(f): Form<HashMap<String, String>>,
) -> PageResult {
    let org = crate::audit::Actor::user(user.require_organiser()?);
    let result = match settings_from(&f) {
        Ok(s) => create_track_service(&state, &org, s).await,
        Err(e) => Err(e),
    };
    match result {
        Ok(t) => Ok(see_other(&format!("/admin/tracks/{}", t.slug))),
        Err(e @ (ApiError::Database(_) | ApiError::Internal(_))) => Err(e.into()),
        Err(e) => {
            let refusal = Refusal::new("track", &e, &["slug", "name", "modality", "visibility"], f);
            index_page(&state, &user, Some(refusal), None, None).await
        }
    }
}

/// A refused organiser form: which form, the message, the field it is about (when the message
/// names one of the form's fields), and what was typed, shown again.
#[derive(Debug, Default)]
struct Refusal {
    form: &'static str,
    message: String,
    field: Option<String>,
    typed: HashMap<String, String>,
}

impl Refusal {
    /// `e` for `form`, whose fields are `fields`: the field is the one the message starts
    /// with (`max_diff must be ...`, `visibility: ...`), quotes, or says must be something
    /// (`track slug must be ...`).
    fn new(
        form: &'static str,
        e: &ApiError,
        fields: &[&str],
        typed: HashMap<String, String>,
    ) -> Self {
        let message = e.public_message();
        let field = fields
            .iter()
            .find(|f| {
                message
                    .strip_prefix(**f)
                    .is_some_and(|rest| rest.starts_with(' ') || rest.starts_with(':'))
                    || message.contains(&format!("'{f}'"))
                    || message.contains(&format!(" {f} must"))
            })
            .map(|f| (*f).to_owned());
        Self {
            form,
            message,
            field,
            typed,
        }
    }
}

/// The fields of the track settings form.
const SETTINGS_FIELDS: &[&str] = &[
    "name",
    "modality",
    "description",
    "visibility",
    "leaderboard_visibility",
    "diagnostics",
    "primary_metric",
    "counted_entry",
    "averaging",
    "align",
    "max_diff",
    "dt",
    "gap_max",
    "max_poses",
    "min_coverage",
    "robustness_mode",
    "daily_limit",
    "total_limit",
    "opens_at",
    "closes_at",
    "overview",
    "rules",
    "evaluation",
    "submission",
    "require_rules",
    "reveal_at",
    "final_ranking",
    "max_selected",
    "post_challenge",
    "freeze_hours",
    "significance_alpha",
];

/// `1 submission`, `3 submissions`.
fn submissions_n(n: usize) -> String {
    format!("{n} submission{}", if n == 1 { "" } else { "s" })
}

async fn track_page(
    state: &AppState,
    user: &PageUser,
    slug: &str,
    refused: Option<Refusal>,
    notice: Option<String>,
) -> PageResult {
    let search = crate::submissions::SubmissionSearch::default();
    track_page_of(state, user, slug, refused, notice, &search).await
}

/// The track's organiser page with one page of its submissions (`search`).
async fn track_page_of(
    state: &AppState,
    user: &PageUser,
    slug: &str,
    refused: Option<Refusal>,
    notice: Option<String>,
    search: &crate::submissions::SubmissionSearch,
) -> PageResult {
    let t = visible_track(state, slug, true).await?;
    let seqs: Vec<_> = sequences::with_retired(&state.db, t.id)
        .await?
        .into_iter()
        .map(|s| minijinja::context! { slug => s.slug, name => s.name, category => s.category, description => s.description, position => s.position, retired => s.retired, poses => s.poses, length_m => format!("{:.1}", s.length_m), format => s.gt_format, times => s.times_sha256.is_some(), split => s.split })
        .collect();
    let disqualified = crate::db::teams::disqualified(&state.db, t.id).await?;
    let archived = t.archived;
    let (found, matching, all) = crate::submissions::search_track(state, &t, search).await?;
    let rescorable = all
        .iter()
        .filter(|s| {
            matches!(
                s.status,
                crate::domain::SubmissionStatus::Done | crate::domain::SubmissionStatus::Failed
            )
        })
        .count();
    let all_count = all.len();
    let page = search.page.unwrap_or(1);
    let pages = matching.div_ceil(crate::submissions::SEARCH_PAGE).max(1);
    let subs: Vec<_> = found
        .into_iter()
        .map(|s| minijinja::context! { id => s.id, team => s.team_name, method => s.metadata.method, status => s.status, hidden => s.hidden, baseline => s.baseline, flagged => s.flagged, withdrawn => s.withdrawn, created_at => rfc3339(s.created_at) })
        .collect();
    let fmt_time = to_picker;
    let mut track = serde_json::json!({
        "slug": t.slug, "name": t.name, "description": t.description, "modality": t.modality,
        "visibility": t.visibility, "leaderboard_visibility": t.leaderboard_visibility, "diagnostics": t.diagnostics,
        "averaging": t.averaging, "align": t.align, "max_diff": t.max_diff, "dt": t.dt, "gap_max": t.gap_max,
        "max_poses": t.max_poses, "min_coverage": t.min_coverage, "robustness_mode": t.robustness_mode,
        "robustness_max": format!("{:.4}", t.robustness_mode.max_score()), "primary_metric": t.primary_metric, "counted_entry": t.counted_entry,
        "daily_limit": t.daily_limit, "total_limit": t.total_limit, "opens_at": fmt_time(t.opens_at), "closes_at": fmt_time(t.closes_at),
        "overview": t.overview, "rules": t.rules, "evaluation": t.evaluation, "submission": t.submission_text,
        "require_rules": t.require_rules.to_string(),
        "reveal_at": fmt_time(t.reveal_at), "final_ranking": t.final_ranking,
        "max_selected": t.max_selected, "post_challenge": t.post_challenge.to_string(), "freeze_hours": t.freeze_hours,
        "significance_alpha": t.significance_alpha,
    });
    let acceptances: Vec<_> = crate::db::rules::of_track(&state.db, t.id)
        .await?
        .into_iter()
        .map(|a| minijinja::context! { team => a.team, by => a.username, at => a.accepted_at })
        .collect();
    // A refused settings form shows what was typed, not what is stored.
    if let Some(r) = refused.as_ref().filter(|r| r.form == "settings") {
        for f in SETTINGS_FIELDS {
            if let Some(v) = r.typed.get(*f) {
                track[*f] = serde_json::Value::String(v.clone());
            }
        }
    }
    let ctx = minijinja::context! {
        track => track,
        archived => archived,
        disqualified => disqualified,
        notice => notice,
        rescorable => rescorable,
        acceptances => acceptances,
        search => minijinja::context! { q => search.q, status => search.status, page => page, pages => pages, matching => matching, total => all_count },
        sequences => seqs,
        submissions => subs,
        error => refused.as_ref().map(|r| r.message.clone()),
        error_form => refused.as_ref().map(|r| r.form),
        error_field => refused.as_ref().and_then(|r| r.field.clone()),
        typed => refused.as_ref().filter(|r| r.form == "sequence" || r.form == "ground-truth").map(|r| r.typed.clone()).unwrap_or_default(),
    };
    let status = if refused.is_some() {
        axum::http::StatusCode::UNPROCESSABLE_ENTITY
    } else {
        axum::http::StatusCode::OK
    };
    Ok((status, render("admin_track.html", user, ctx)?).into_response())
}

/// `GET /admin/tracks/{track}`.
pub async fn track(
    State(state): State<AppState>,
    user: PageUser,
    Path(slug): Path<String>,
    super::PageQuery(search): super::PageQuery<crate::submissions::SubmissionSearch>,
) -> PageResult {
    user.require_organiser()?;
    let notice = user.take_stash(&state, "notice").await?;
    track_page_of(&state, &user, &slug, None, notice, &search).await
}

/// `POST /admin/tracks/{track}`: edit settings.
pub async fn update_track(
    State(state): State<AppState>,
    user: PageUser,
    Path(slug): Path<String>,
    Form(f): Form<HashMap<String, String>>,
) -> PageResult {
    let org = crate::audit::Actor::user(user.require_organiser()?);
    let mut t = visible_track(&state, &slug, true).await?;
    let result = settings_from(&f).and_then(|mut s| {
        s.slug = None;
        apply(&mut t, s)
    });
    match result {
        Ok(()) => {
            let queued = crate::tracks::save_track(&state, &org, &t).await?;
            let notice = if queued > 0 {
                format!(
                    "Saved. The robustness mode changed: rescore queued ({}).",
                    submissions_n(queued)
                )
            } else {
                "Saved.".to_owned()
            };
            user.stash(&state, "notice", &notice).await?;
            Ok(see_other(&format!("/admin/tracks/{slug}")))
        }
        Err(e) => {
            let refusal = Refusal::new("settings", &e, SETTINGS_FIELDS, f);
            track_page(&state, &user, &slug, Some(refusal), None).await
        }
    }
}

/// `POST /admin/tracks/{track}/sequences` (multipart GT upload).
pub async fn add_sequence(
    State(state): State<AppState>,
    user: PageUser,
    Path(slug): Path<String>,
    crate::upload::multipart::Upload(body): crate::upload::multipart::Upload,
) -> PageResult {
    let org = crate::audit::Actor::user(user.require_organiser()?);
    let t = visible_track(&state, &slug, true).await?;
    let form = multipart::read(&state.store, body).await?;
    let typed: HashMap<String, String> = ["slug", "name", "category", "format", "split"]
        .into_iter()
        .map(|k| (k.to_owned(), form.text(k)))
        .collect();
    match async { add_ground_truth(&state, &org, &t, NewSequence::from_form(form)?).await }.await {
        Ok(added) => {
            let notice = format!(
                "Ground truth of sequence {} saved ({} poses).",
                added.slug, added.poses
            );
            user.stash(&state, "notice", &notice).await?;
            Ok(see_other(&format!("/admin/tracks/{slug}")))
        }
        Err(e @ (ApiError::Database(_) | ApiError::Internal(_))) => Err(e.into()),
        Err(e) => {
            let mut refusal = Refusal::new("sequence", &e, &[], typed);
            refusal.message = in_form_words(&refusal.message);
            track_page(&state, &user, &slug, Some(refusal), None).await
        }
    }
}

/// `GET /admin/tracks/{track}/submissions.zip`: the API's download of every submission of the
/// track, for an organiser's browser session.
pub async fn track_zip(
    State(state): State<AppState>,
    user: PageUser,
    Path(slug): Path<String>,
) -> PageResult {
    user.require_organiser()?;
    Ok(crate::routes::admin::track_zip_response(&state, &slug).await?)
}

/// A refused new ground truth of sequence `seq` (its form in the sequences table): the track's
/// page again, the message at its top and in the sequence's opened form.
pub(super) async fn ground_truth_refused(
    state: &AppState,
    user: &PageUser,
    track: &str,
    seq: &str,
    e: &ApiError,
) -> PageResult {
    let mut refusal = Refusal::new(
        "ground-truth",
        e,
        &[],
        HashMap::from([("slug".to_owned(), seq.to_owned())]),
    );
    refusal.message = in_form_words(&refusal.message);
    track_page(state, user, track, Some(refusal), None).await
}

/// A message of the ground-truth service in the words of the form: its labels rather than
/// the API's field names.
fn in_form_words(message: &str) -> String {
    message
        .replace("the field 'times'", "'KITTI times.txt'")
        .replace("the field 'file'", "'Ground-truth file'")
}

/// `POST /admin/tracks/{track}/rescore`.
pub async fn rescore(
    State(state): State<AppState>,
    user: PageUser,
    Path(slug): Path<String>,
) -> PageResult {
    let org = crate::audit::Actor::user(user.require_organiser()?);
    let t = visible_track(&state, &slug, true).await?;
    let queued = rescore_track(&state, &org, &t).await?;
    let notice = format!("Rescore queued ({}).", submissions_n(queued));
    user.stash(&state, "notice", &notice).await?;
    Ok(see_other(&format!("/admin/tracks/{slug}")))
}

/// `POST /admin/submissions/{id}/flags`: `hidden`, `baseline`, `flagged` checkboxes, or
/// `cancel=1` to cancel a queued submission.
pub async fn set_flags(
    State(state): State<AppState>,
    user: PageUser,
    Path(id): Path<String>,
    Form(f): Form<HashMap<String, String>>,
) -> PageResult {
    let organiser = user.require_organiser()?;
    let sub = submissions::by_id(&state.db, &id)
        .await?
        .ok_or_else(|| ApiError::not_found("submission"))?;
    let notice = if f.contains_key("cancel") {
        crate::submissions::cancel_submission(&state, organiser, &id).await?;
        format!("Submission {id} cancelled.")
    } else {
        let on = |k: &str| {
            f.get(k)
                .is_some_and(|v| v == "on" || v == "1" || v == "true")
        };
        let change = crate::submissions::FlagChange {
            hidden: Some(on("hidden")),
            baseline: Some(on("baseline")),
            flagged: Some(on("flagged")),
            selected: None,
        };
        crate::submissions::set_flags(&state, &crate::audit::Actor::user(organiser), &id, change)
            .await?;
        format!("Flags of submission {id} saved.")
    };
    user.stash(&state, "notice", &notice).await?;
    Ok(see_other(&format!("/admin/tracks/{}", sub.track_slug)))
}

/// `POST /admin/worker-tokens`: a new worker token, shown once on the page that answers.
pub async fn create_worker_token(
    State(state): State<AppState>,
    user: PageUser,
    Form(f): Form<HashMap<String, String>>,
) -> PageResult {
    let org = user.require_organiser()?;
    let name = text(&f, "name").unwrap_or_default();
    let tracks: Vec<String> = text(&f, "tracks")
        .unwrap_or_default()
        .split(',')
        .map(str::to_owned)
        .collect();
    match crate::auth::workers::create(&state, &crate::audit::Actor::user(org), &name, &tracks)
        .await
    {
        Ok((_, token)) => {
            user.stash(&state, "worker_token", &token).await?;
            Ok(see_other("/admin"))
        }
        Err(e @ (ApiError::Database(_) | ApiError::Internal(_))) => Err(e.into()),
        Err(e) => {
            let refusal = Refusal::new("worker", &e, &["name", "tracks"], f);
            index_page(&state, &user, Some(refusal), None, None).await
        }
    }
}

/// `POST /admin/worker-tokens/{id}/revoke`.
pub async fn revoke_worker_token(
    State(state): State<AppState>,
    user: PageUser,
    super::PagePath(id): super::PagePath<i64>,
) -> PageResult {
    let org = crate::audit::Actor::user(user.require_organiser()?);
    crate::auth::workers::revoke(&state, &org, id).await?;
    user.stash(&state, "notice", "Worker token revoked.")
        .await?;
    Ok(see_other("/admin"))
}

/// The timeline box of the challenge form: one event a line, `<RFC 3339 time> <title>`.
///
/// # Errors
/// 422 naming the line.
fn timeline_from(text: &str) -> Result<Vec<crate::challenge::TimelineEvent>, ApiError> {
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, line)| {
            let (at, title) = line.trim().split_once(char::is_whitespace).ok_or_else(|| {
                ApiError::Unprocessable(format!(
                    "timeline line {}: write '<time> <title>', e.g. '2026-12-31T23:59:00Z Submissions close'",
                    i + 1
                ))
            })?;
            Ok(crate::challenge::TimelineEvent {
                at: at.to_owned(),
                title: title.trim().to_owned(),
            })
        })
        .collect()
}

/// The timeline's text with the event of the form's picker (`new_event_at`, in UTC, and
/// `new_event_title`) added as its last line.
fn timeline_with_new_event(f: &HashMap<String, String>) -> Option<String> {
    let at = text(f, "new_event_at").filter(|v| !v.is_empty());
    let title = text(f, "new_event_title").filter(|v| !v.trim().is_empty());
    let mut timeline = f.get("timeline").cloned();
    if let (Some(at), Some(title)) = (at, title) {
        let line = format!("{} {}", from_picker(at), title.trim());
        timeline = Some(match timeline {
            Some(t) if !t.trim().is_empty() => format!("{}\n{line}", t.trim_end()),
            _ => line,
        });
    }
    timeline
}

const CHALLENGE_FIELDS: &[&str] = &[
    "name",
    "discussion_url",
    "overview",
    "rules",
    "evaluation",
    "submission",
    "timeline",
    "max_team_size",
];

/// `POST /admin/challenge`: the challenge's name, texts and timeline.
pub async fn update_challenge(
    State(state): State<AppState>,
    user: PageUser,
    Form(f): Form<HashMap<String, String>>,
) -> PageResult {
    let org = crate::audit::Actor::user(user.require_organiser()?);
    let result = async {
        let patch = crate::challenge::ChallengePatch {
            name: text(&f, "name"),
            overview: f.get("overview").cloned(),
            rules: f.get("rules").cloned(),
            evaluation: f.get("evaluation").cloned(),
            submission: f.get("submission").cloned(),
            timeline: timeline_with_new_event(&f)
                .map(|t| timeline_from(&t))
                .transpose()?,
            discussion_url: f.get("discussion_url").cloned(),
            // The account rules' checkboxes are sent only when ticked: the form marks that it
            // carries them.
            require_email: f
                .contains_key("account_rules")
                .then(|| f.contains_key("require_email")),
            approve_team_names: f
                .contains_key("account_rules")
                .then(|| f.contains_key("approve_team_names")),
            max_team_size: number::<u32>(&f, "max_team_size")?
                .or_else(|| f.contains_key("account_rules").then_some(0)),
        };
        crate::challenge::update(&state, &org, patch).await
    }
    .await;
    match result {
        Ok(_) => {
            user.stash(&state, "notice", "Challenge saved.").await?;
            Ok(see_other("/admin"))
        }
        Err(e @ (ApiError::Database(_) | ApiError::Internal(_))) => Err(e.into()),
        Err(e) => {
            let refusal = Refusal::new("challenge", &e, CHALLENGE_FIELDS, f);
            index_page(&state, &user, Some(refusal), None, None).await
        }
    }
}

/// `POST /admin/announcements`.
pub async fn announce(
    State(state): State<AppState>,
    user: PageUser,
    Form(f): Form<HashMap<String, String>>,
) -> PageResult {
    let org = user.require_organiser()?;
    let new = crate::challenge::NewAnnouncement {
        title: text(&f, "title").unwrap_or_default(),
        body: f.get("body").cloned().unwrap_or_default(),
        track: text(&f, "track").filter(|t| !t.is_empty()),
    };
    match crate::challenge::announce(&state, &crate::audit::Actor::user(org), new).await {
        Ok(a) => {
            let notice = format!("Announcement \"{}\" posted.", a.title);
            user.stash(&state, "notice", &notice).await?;
            Ok(see_other("/admin"))
        }
        Err(e @ (ApiError::Database(_) | ApiError::Internal(_))) => Err(e.into()),
        Err(e) => {
            let refusal = Refusal::new("announcement", &e, &["title", "body", "track"], f);
            index_page(&state, &user, Some(refusal), None, None).await
        }
    }
}

/// `POST /admin/announcements/{id}/delete`.
pub async fn delete_announcement(
    State(state): State<AppState>,
    user: PageUser,
    super::PagePath(id): super::PagePath<i64>,
) -> PageResult {
    let org = crate::audit::Actor::user(user.require_organiser()?);
    crate::challenge::delete_announcement(&state, &org, id).await?;
    user.stash(&state, "notice", "Announcement deleted.")
        .await?;
    Ok(see_other("/admin"))
}

/// `GET /admin/audit?track=&before=`: the audit log, 100 entries a page, newest first.
pub async fn audit(
    State(state): State<AppState>,
    user: PageUser,
    super::PageQuery(q): super::PageQuery<crate::audit::AuditQuery>,
) -> PageResult {
    user.require_organiser()?;
    const PER_PAGE: i64 = 100;
    let track = q.track.filter(|t| !t.is_empty());
    let rows = crate::db::audit::list(&state.db, track.as_deref(), q.before, PER_PAGE).await?;
    let older = (rows.len() == usize::try_from(PER_PAGE).unwrap_or(usize::MAX))
        .then(|| rows.last().map(|r| r.id))
        .flatten();
    let entries = audit_contexts(rows);
    let tracks = track_slugs(&state).await?;
    Ok(render(
        "audit.html",
        &user,
        minijinja::context! { entries => entries, tracks => tracks, track => track, older => older },
    )?
    .into_response())
}

/// Audit entries as the audit page (and a team's page) lists them.
pub fn audit_contexts(rows: Vec<crate::db::audit::AuditRow>) -> Vec<minijinja::Value> {
    rows.into_iter()
        .map(|r| {
            let e = crate::audit::AuditEntry::from(r);
            let changes: Vec<_> = audit_changes(&e.before, &e.after)
                .into_iter()
                .map(|c| minijinja::context! { field => c.field, before => c.before, after => c.after })
                .collect();
            minijinja::context! { at => e.at, actor => e.actor, actor_id => e.actor_id, action => e.action, track => e.track, target => e.target, changes => changes }
        })
        .collect()
}

/// `GET /admin/stats` and `GET /admin/tracks/{track}/stats`: the challenge's or a track's
/// statistics ([`crate::stats`]), with the submissions of each day as a figure.
pub async fn stats_page(
    State(state): State<AppState>,
    user: PageUser,
    path: Option<Path<String>>,
) -> PageResult {
    user.require_organiser()?;
    let track = match path {
        Some(Path(slug)) => Some(crate::tracks::visible_track(&state, &slug, true).await?),
        None => None,
    };
    let s = crate::stats::of(&state, track.as_ref()).await?;
    let per_day: Vec<(String, i64)> = s
        .days
        .iter()
        .map(|d| (d.date.clone(), d.submissions))
        .collect();
    let teams_per_day: Vec<(String, i64)> = s
        .days
        .iter()
        .map(|d| (d.date.clone(), d.active_teams))
        .collect();
    let figure =
        super::plots::day_bars("submissions-per-day", "Submissions per day (UTC)", &per_day);
    let teams_figure = super::plots::day_bars(
        "teams-per-day",
        "Active teams per day (UTC)",
        &teams_per_day,
    );
    let seconds = |v: Option<f64>| {
        v.map_or_else(
            || "—".to_owned(),
            |v| {
                if v < 120.0 {
                    format!("{v:.1} s")
                } else {
                    format!("{:.1} min", v / 60.0)
                }
            },
        )
    };
    let tracks = if track.is_none() {
        tracks::list(&state.db, true)
            .await?
            .into_iter()
            .map(|t| minijinja::context! { slug => t.slug, name => t.name })
            .collect()
    } else {
        Vec::new()
    };
    let ctx = minijinja::context! {
        track => track.as_ref().map(|t| minijinja::context! { slug => t.slug, name => t.name }),
        stats => s.clone(),
        failure_rate => s.failure_rate.map_or_else(|| "—".to_owned(), |r| format!("{:.1} %", r * 100.0)),
        queue_wait => seconds(s.median_queue_wait_s),
        scoring => seconds(s.median_scoring_s),
        figure => minijinja::Value::from_safe_string(figure),
        teams_figure => minijinja::Value::from_safe_string(teams_figure),
        tracks => tracks,
    };
    Ok(render("stats.html", &user, ctx)?.into_response())
}

/// `GET /admin/teams/{id}`: one team for organisers: members and captain, submissions, rules
/// acceptances, disqualifications and its audit entries, with rename and member removal.
pub async fn team_page(
    State(state): State<AppState>,
    user: PageUser,
    super::PagePath(id): super::PagePath<i64>,
) -> PageResult {
    user.require_organiser()?;
    let team = crate::db::teams::by_id(&state.db, id)
        .await?
        .ok_or_else(|| ApiError::not_found("team"))?;
    let notice = user.take_stash(&state, "notice").await?;
    let members: Vec<_> = crate::db::teams::members(&state.db, id)
        .await?
        .into_iter()
        .map(|m| minijinja::context! { username => m.username, joined_at => m.joined_at, captain => team.captain_id == Some(m.user_id) })
        .collect();
    let subs = crate::submissions::team_list(&state, id, true).await?;
    let mut per_track = Vec::new();
    for t in tracks::list(&state.db, true).await? {
        let rules = crate::db::rules::of_team(&state.db, id, t.id).await?;
        let dq = crate::db::teams::disqualification(&state.db, t.id, id).await?;
        if t.require_rules || rules.is_some() || dq.is_some() {
            per_track.push(minijinja::context! {
                slug => t.slug, name => t.name, require_rules => t.require_rules,
                accepted => rules.map(|r| minijinja::context! { by => r.username, at => r.accepted_at }),
                disqualified => dq,
            });
        }
    }
    let audit = audit_contexts(crate::db::audit::of_target(&state.db, &team.name, 100).await?);
    let ctx = minijinja::context! {
        team => minijinja::context! { id => team.id, name => team.name, pending_name => team.pending_name, created_at => team.created_at },
        members => members, submissions => subs, tracks => per_track, audit => audit, notice => notice,
    };
    Ok(render("admin_team.html", &user, ctx)?.into_response())
}

/// One field an audited action changed, as the audit page shows it: the values as short text
/// (times in the site's format), `None` where the field was absent on that side.
#[derive(Debug, PartialEq)]
pub struct AuditChange {
    pub field: String,
    pub before: Option<String>,
    pub after: Option<String>,
}

/// What an audit entry changed, field by field: the fields of `before` and `after` (objects)
/// whose values differ, by name (those of `after` first, then the removed); a side that is not
/// an object is one field named `value`. Values that are epoch milliseconds under a name
/// ending in `_at` are shown as UTC times.
pub fn audit_changes(before: &serde_json::Value, after: &serde_json::Value) -> Vec<AuditChange> {
    use serde_json::Value;
    let fields = |v: &Value| -> Vec<(String, Value)> {
        match v {
            Value::Null => Vec::new(),
            Value::Object(m) => m.iter().map(|(k, v)| (k.clone(), v.clone())).collect(),
            other => vec![("value".to_owned(), other.clone())],
        }
    };
    let show = |field: &str, v: &Value| -> String {
        match v {
            Value::Null => "none".to_owned(),
            Value::String(s) => s.clone(),
            Value::Number(n) if field.ends_with("_at") && n.as_i64().is_some() => {
                crate::clock::human_utc(n.as_i64().unwrap_or_default())
            }
            other => other.to_string(),
        }
    };
    let (old, new) = (fields(before), fields(after));
    let mut names: Vec<&String> = new.iter().map(|(k, _)| k).collect();
    names.extend(
        old.iter()
            .map(|(k, _)| k)
            .filter(|k| !new.iter().any(|(n, _)| n == *k)),
    );
    names
        .into_iter()
        .filter_map(|name| {
            let b = old.iter().find(|(k, _)| k == name).map(|(_, v)| v);
            let a = new.iter().find(|(k, _)| k == name).map(|(_, v)| v);
            (b != a).then(|| AuditChange {
                field: name.clone(),
                before: b.map(|v| show(name, v)),
                after: a.map(|v| show(name, v)),
            })
        })
        .collect()
}

/// A job as the queue tables show it.
fn job_context(j: jobs::JobRow) -> minijinja::Value {
    let duration = j
        .started_at
        .zip(j.finished_at)
        .map(|(a, b)| format!("{:.2} s", (b - a) as f64 / 1000.0));
    minijinja::context! { id => j.submission_id, team => j.team, track => j.track, method => j.method, state => j.state, attempts => j.attempts, worker => j.worker, error => j.last_error, enqueued_at => rfc3339(j.enqueued_at), duration => duration }
}

/// Every track's slug (hidden ones too), for the filters of the organiser pages.
async fn track_slugs(state: &AppState) -> Result<Vec<String>, ApiError> {
    Ok(tracks::list(&state.db, true)
        .await?
        .into_iter()
        .map(|t| t.slug)
        .collect())
}

/// Seconds between reloads of the queue page.
const QUEUE_REFRESH_S: u32 = 10;

/// `GET /admin/queue?state=&track=`: the 200 most recent jobs with team, track, method,
/// attempts, duration and error; reloads itself; failed jobs have a retry.
pub async fn queue(
    State(state): State<AppState>,
    user: PageUser,
    super::PageQuery(q): super::PageQuery<HashMap<String, String>>,
) -> PageResult {
    user.require_organiser()?;
    let notice = match user.take_any_stash(&state).await? {
        Some((k, v)) if k == "notice" => Some(v),
        _ => None,
    };
    let job_state: Option<crate::domain::JobState> = match q.get("state").map(String::as_str) {
        None | Some("") => None,
        Some(s) => Some(s.parse().map_err(|e: crate::domain::UnknownValue| {
            ApiError::Unprocessable(format!("state: {e}"))
        })?),
    };
    let track = q.get("track").filter(|t| !t.is_empty()).cloned();
    let counts: HashMap<String, i64> = jobs::counts(&state.db).await?.into_iter().collect();
    let rows: Vec<_> = jobs::recent(&state.db, job_state, track.as_deref(), 200)
        .await?
        .into_iter()
        .map(job_context)
        .collect();
    let tracks = track_slugs(&state).await?;
    let states = ["queued", "running", "done", "failed", "cancelled"];
    Ok(render(
        "queue.html",
        &user,
        minijinja::context! { jobs => rows, counts => counts, tracks => tracks, states => states, state => job_state.map(|s| s.to_string()), track => track, refresh => QUEUE_REFRESH_S, notice => notice, workers => crate::routes::admin::workers_now(&state).await? },
    )?
    .into_response())
}

/// `POST /admin/submissions/{id}/retry`: a failed submission queued again.
pub async fn retry(
    State(state): State<AppState>,
    user: PageUser,
    Path(id): Path<String>,
) -> PageResult {
    let org = crate::audit::Actor::user(user.require_organiser()?);
    crate::submissions::retry(&state, &org, &id).await?;
    user.stash(&state, "notice", &format!("Submission {id} queued again."))
        .await?;
    Ok(see_other("/admin/queue"))
}

/// `POST /admin/markdown-preview` (organisers): `text` rendered as the published pages render
/// it (CommonMark, then the sanitiser's allow-list), as an HTML fragment, for the live preview
/// beside each Markdown field (web/static/app.js).
pub async fn markdown_preview(
    user: PageUser,
    Form(f): Form<HashMap<String, String>>,
) -> PageResult {
    user.require_organiser()?;
    let text = f.get("text").map_or("", String::as_str);
    crate::markdown::check_length("text", text)?;
    Ok((
        [
            (axum::http::header::CONTENT_TYPE, "text/html; charset=utf-8"),
            (axum::http::header::CACHE_CONTROL, "no-store"),
        ],
        crate::markdown::render(text),
    )
        .into_response())
}

#[cfg(test)]
mod tests {
    use super::{AuditChange, audit_changes};

    #[test]
    fn an_audit_entry_shows_the_fields_that_changed_with_times_in_the_site_format() {
        let before =
            serde_json::json!({"name": "A", "closes_at": 1_766_232_000_000_i64, "same": 1});
        let after = serde_json::json!({"name": "B", "closes_at": null, "same": 1, "public": true});
        let change = |field: &str, before: Option<&str>, after: Option<&str>| AuditChange {
            field: field.into(),
            before: before.map(Into::into),
            after: after.map(Into::into),
        };
        assert_eq!(
            audit_changes(&before, &after),
            vec![
                change("closes_at", Some("2025-12-20 12:00 UTC"), Some("none")),
                change("name", Some("A"), Some("B")),
                change("public", None, Some("true")),
            ]
        );
        // A created thing lists its fields; a deleted one lists what it was.
        assert_eq!(
            audit_changes(&serde_json::Value::Null, &serde_json::json!({"slug": "t"})),
            vec![change("slug", None, Some("t"))]
        );
        assert_eq!(
            audit_changes(&serde_json::json!("old"), &serde_json::Value::Null),
            vec![change("value", Some("old"), None)]
        );
    }
}
