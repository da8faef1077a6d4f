//! The organiser pages' forms for the organiser tools: sequences (edit, reorder, retire,
//! delete, a new ground truth), tracks (archive, clone, delete), disqualifications, and people
//! (`/admin/people`: search, disable, the organiser role). Each form calls the same service as
//! its API route ([`crate::tracks`], [`crate::people`]), so the rules and the audit entries are
//! the same; destructive ones are behind a confirm step on the page (`<details>`, no script).
//! A refused action answers with the error page, which names the problem.

use std::collections::HashMap;

use axum::Form;
use axum::extract::{Path, State};
use axum::response::IntoResponse;

use super::admin::text;
use super::{PageResult, PageUser, render, see_other};
use crate::audit::Actor;
use crate::error::ApiError;
use crate::state::AppState;
use crate::tracks::{SequencePatch, TrackSettings, visible_track};
use crate::upload::multipart;

fn flag(f: &HashMap<String, String>, k: &str) -> Result<Option<bool>, ApiError> {
    match f.get(k).map(String::as_str) {
        None | Some("") => Ok(None),
        Some("true") => Ok(Some(true)),
        Some("false") => Ok(Some(false)),
        Some(other) => Err(ApiError::Unprocessable(format!(
            "{k} must be true or false, got '{other}'"
        ))),
    }
}

/// The organiser and their name for the audit log.
fn organiser(user: &PageUser) -> Result<Actor, super::PageError> {
    Ok(Actor::user(user.require_organiser()?))
}

/// `POST /admin/tracks/{track}/sequences/{slug}`: name, category, description, position,
/// retired (each only where the form sends it).
pub async fn edit_sequence(
    State(state): State<AppState>,
    user: PageUser,
    Path((track, slug)): Path<(String, String)>,
    Form(f): Form<HashMap<String, String>>,
) -> PageResult {
    let org = organiser(&user)?;
    let t = visible_track(&state, &track, true).await?;
    let position = match text(&f, "position").filter(|v| !v.is_empty()) {
        None => None,
        Some(v) => Some(v.parse().map_err(|_| {
            ApiError::Unprocessable(format!("position must be a whole number, got '{v}'"))
        })?),
    };
    let patch = SequencePatch {
        name: text(&f, "name"),
        category: text(&f, "category"),
        description: text(&f, "description"),
        position,
        retired: flag(&f, "retired")?,
        split: None,
        data_url: text(&f, "data_url"),
    };
    let seq = crate::tracks::edit_sequence(&state, &org, &t, &slug, patch).await?;
    let notice = if seq.retired {
        format!("Sequence {slug} retired: out of the ranking, its results kept.")
    } else {
        format!("Sequence {slug} saved.")
    };
    user.stash(&state, "notice", &notice).await?;
    Ok(see_other(&format!("/admin/tracks/{track}")))
}

/// `POST /admin/tracks/{track}/sequences/{slug}/delete`.
pub async fn delete_sequence(
    State(state): State<AppState>,
    user: PageUser,
    Path((track, slug)): Path<(String, String)>,
) -> PageResult {
    let org = organiser(&user)?;
    let t = visible_track(&state, &track, true).await?;
    crate::tracks::delete_sequence(&state, &org, &t, &slug).await?;
    user.stash(&state, "notice", &format!("Sequence {slug} deleted."))
        .await?;
    Ok(see_other(&format!("/admin/tracks/{track}")))
}

/// `POST /admin/tracks/{track}/sequences/{slug}/ground-truth` (multipart: `file`, `format`,
/// `times`).
pub async fn replace_ground_truth(
    State(state): State<AppState>,
    user: PageUser,
    Path((track, slug)): Path<(String, String)>,
    multipart::Upload(body): multipart::Upload,
) -> PageResult {
    let org = organiser(&user)?;
    let t = visible_track(&state, &track, true).await?;
    let mut form = multipart::read(&state.store, body).await?;
    let replaced = async {
        let files = crate::tracks::GroundTruthForm::from_form(&mut form)?;
        crate::tracks::replace_ground_truth(&state, &org, &t, &slug, files).await
    }
    .await;
    let (seq, queued) = match replaced {
        Ok(done) => done,
        // An unknown sequence is the 404 page; a refused file is the track's page.
        Err(e @ (ApiError::Database(_) | ApiError::Internal(_) | ApiError::NotFound(_))) => {
            return Err(e.into());
        }
        Err(e) => {
            return super::admin::ground_truth_refused(&state, &user, &track, &slug, &e).await;
        }
    };
    let notice = format!(
        "New ground truth of sequence {slug} saved ({} poses); rescore queued ({queued} submission{}).",
        seq.poses,
        if queued == 1 { "" } else { "s" }
    );
    user.stash(&state, "notice", &notice).await?;
    Ok(see_other(&format!("/admin/tracks/{track}")))
}

/// `POST /admin/tracks/{track}/archive` (`archived=true|false`).
pub async fn archive(
    State(state): State<AppState>,
    user: PageUser,
    Path(track): Path<String>,
    Form(f): Form<HashMap<String, String>>,
) -> PageResult {
    let org = organiser(&user)?;
    let mut t = visible_track(&state, &track, true).await?;
    let archived = flag(&f, "archived")?
        .ok_or_else(|| ApiError::Unprocessable("archived must be true or false".into()))?;
    crate::tracks::apply(
        &mut t,
        TrackSettings {
            archived: Some(archived),
            ..TrackSettings::default()
        },
    )?;
    crate::tracks::save_track(&state, &org, &t).await?;
    let notice = if archived {
        "Track archived: read-only, still public."
    } else {
        "Track unarchived."
    };
    user.stash(&state, "notice", notice).await?;
    Ok(see_other(&format!("/admin/tracks/{track}")))
}

/// `POST /admin/tracks/{track}/clone` (`slug`, `name`): to the new track's page.
pub async fn clone(
    State(state): State<AppState>,
    user: PageUser,
    Path(track): Path<String>,
    Form(f): Form<HashMap<String, String>>,
) -> PageResult {
    let org = organiser(&user)?;
    let t = visible_track(&state, &track, true).await?;
    let new = crate::tracks::clone_track(
        &state,
        &org,
        &t,
        text(&f, "slug").unwrap_or_default(),
        text(&f, "name").unwrap_or_default(),
    )
    .await?;
    let notice = format!(
        "Track {} created from {track} (hidden, no sequences yet).",
        new.slug
    );
    user.stash(&state, "notice", &notice).await?;
    Ok(see_other(&format!("/admin/tracks/{}", new.slug)))
}

/// `POST /admin/tracks/{track}/delete`: only a track without submissions.
pub async fn delete_track(
    State(state): State<AppState>,
    user: PageUser,
    Path(track): Path<String>,
) -> PageResult {
    let org = organiser(&user)?;
    let t = visible_track(&state, &track, true).await?;
    crate::tracks::delete_track(&state, &org, &t).await?;
    user.stash(&state, "notice", &format!("Track {track} deleted."))
        .await?;
    Ok(see_other("/admin"))
}

/// `POST /admin/tracks/{track}/disqualifications` (`team`, `reason`).
pub async fn disqualify(
    State(state): State<AppState>,
    user: PageUser,
    Path(track): Path<String>,
    Form(f): Form<HashMap<String, String>>,
) -> PageResult {
    let org = organiser(&user)?;
    let t = visible_track(&state, &track, true).await?;
    let new = crate::people::NewDisqualification {
        team: text(&f, "team").unwrap_or_default(),
        reason: text(&f, "reason").unwrap_or_default(),
    };
    let d = crate::people::disqualify(&state, &org, &t, new).await?;
    user.stash(&state, "notice", &format!("Team {} disqualified.", d.team))
        .await?;
    Ok(see_other(&format!("/admin/tracks/{track}")))
}

/// `POST /admin/tracks/{track}/disqualifications/{team}/delete`.
pub async fn requalify(
    State(state): State<AppState>,
    user: PageUser,
    Path((track, team)): Path<(String, String)>,
) -> PageResult {
    let org = organiser(&user)?;
    let t = visible_track(&state, &track, true).await?;
    crate::people::requalify(&state, &org, &t, &team).await?;
    user.stash(
        &state,
        "notice",
        &format!("Team {team}'s disqualification lifted."),
    )
    .await?;
    Ok(see_other(&format!("/admin/tracks/{track}")))
}

/// `GET /admin/people?q=&after=`: users and teams whose names contain `q`.
pub async fn people(
    State(state): State<AppState>,
    user: PageUser,
    super::PageQuery(q): super::PageQuery<crate::people::PeopleQuery>,
) -> PageResult {
    user.require_organiser()?;
    let notice = match user.take_any_stash(&state).await? {
        Some((k, v)) if k == "notice" => Some(v),
        _ => None,
    };
    let users = crate::people::users(&state, &q.q, q.after).await?;
    let listed = crate::people::teams(&state, &q.q, 0).await?;
    let ids: Vec<i64> = listed.iter().map(|t| t.id).collect();
    let members = crate::db::teams::members_of(&state.db, &ids).await?;
    let teams: Vec<_> = listed
        .iter()
        .map(|t| {
            let names: Vec<_> = members
                .iter()
                .filter(|m| m.team_id == t.id)
                .map(|m| minijinja::context! { username => m.username, captain => m.captain })
                .collect();
            minijinja::context! { id => t.id, name => t.name, created_at => t.created_at, submissions => t.submissions, members => names }
        })
        .collect();
    let next = (users.len() == usize::try_from(crate::people::PAGE).unwrap_or(usize::MAX))
        .then(|| users.last().map(|u| u.id))
        .flatten();
    let me = user.user.as_ref().map(|u| u.id);
    let renames: Vec<_> = crate::db::teams::pending_renames(&state.db)
        .await?
        .into_iter()
        .map(|t| minijinja::context! { id => t.id, name => t.name, pending => t.pending_name })
        .collect();
    Ok(render(
        "people.html",
        &user,
        minijinja::context! { users => users, teams => teams, q => q.q, next => next, me => me, notice => notice, renames => renames, mail_enabled => state.mailer.is_some() },
    )?
    .into_response())
}

/// `POST /admin/users/{id}` (`disabled` and / or `organiser`, `true` or `false`).
pub async fn update_user(
    State(state): State<AppState>,
    user: PageUser,
    super::PagePath(id): super::PagePath<i64>,
    Form(f): Form<HashMap<String, String>>,
) -> PageResult {
    let org = organiser(&user)?;
    let patch = crate::people::UserPatch {
        disabled: flag(&f, "disabled")?,
        organiser: flag(&f, "organiser")?,
    };
    let u = crate::people::update_user(&state, &org, id, patch).await?;
    let notice = match (u.disabled_at.is_some(), u.is_organiser) {
        (true, _) => format!("{} disabled: signed out everywhere.", u.username),
        (false, true) => format!("{} is an organiser.", u.username),
        (false, false) => format!("{} saved.", u.username),
    };
    user.stash(&state, "notice", &notice).await?;
    Ok(see_other("/admin/people"))
}
