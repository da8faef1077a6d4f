//! The challenge layer's API: its texts and timeline, announcements, rules acceptance.

use axum::Json;
use axum::extract::{Path, State};
use axum::http::StatusCode;
use serde::{Deserialize, Serialize};

use crate::auth::{MaybeUser, Organiser, TeamMember};
use crate::challenge::{self, Announcement, Challenge, ChallengePatch, NewAnnouncement};
use crate::clock::rfc3339;
use crate::db::{announcements, rules};
use crate::error::ApiResult;
use crate::routes::{JsonBody, QueryParams};
use crate::state::AppState;
use crate::tracks::visible_track;

/// `GET /api/v1/challenge`.
pub async fn show(State(state): State<AppState>) -> ApiResult<Json<Challenge>> {
    Ok(Json(challenge::get(&state).await?))
}

/// `PATCH /api/v1/challenge` (organiser).
pub async fn update(
    State(state): State<AppState>,
    org: Organiser,
    JsonBody(patch): JsonBody<ChallengePatch>,
) -> ApiResult<Json<Challenge>> {
    Ok(Json(challenge::update(&state, &org.actor(), patch).await?))
}

/// Query of the announcement list.
#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct AnnouncementQuery {
    /// A track's slug: that track's and the challenge's announcements.
    pub track: Option<String>,
}

/// `GET /api/v1/announcements[?track=]`: newest first (at most 100).
pub async fn list(
    State(state): State<AppState>,
    who: MaybeUser,
    QueryParams(q): QueryParams<AnnouncementQuery>,
) -> ApiResult<Json<Vec<Announcement>>> {
    let organiser = who.is_organiser();
    let track = match q.track.as_deref() {
        Some(slug) => Some(visible_track(&state, slug, organiser).await?.id),
        None => None,
    };
    let rows = announcements::list(&state.db, track, organiser, 100).await?;
    Ok(Json(rows.into_iter().map(Announcement::from).collect()))
}

/// `POST /api/v1/announcements` (organiser).
pub async fn create(
    State(state): State<AppState>,
    org: Organiser,
    JsonBody(new): JsonBody<NewAnnouncement>,
) -> ApiResult<(StatusCode, Json<Announcement>)> {
    let a = challenge::announce(&state, &org.actor(), new).await?;
    Ok((StatusCode::CREATED, Json(a)))
}

/// A deleted announcement.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct Deleted {
    pub id: i64,
    pub deleted: bool,
}

/// `DELETE /api/v1/announcements/{id}` (organiser).
pub async fn delete(
    State(state): State<AppState>,
    org: Organiser,
    crate::routes::PathParams(id): crate::routes::PathParams<i64>,
) -> ApiResult<Json<Deleted>> {
    challenge::delete_announcement(&state, &org.actor(), id).await?;
    Ok(Json(Deleted { id, deleted: true }))
}

/// A team's acceptance of a track's rules.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct RulesAccepted {
    pub track: String,
    pub team: String,
    /// Who accepted them first for the team.
    pub accepted_by: String,
    pub accepted_at: String,
}

/// `POST /api/v1/tracks/{track}/accept-rules` (team member): once per team; repeating it
/// changes nothing and answers the first acceptance.
pub async fn accept(
    State(state): State<AppState>,
    who: TeamMember,
    Path(slug): Path<String>,
) -> ApiResult<Json<RulesAccepted>> {
    let track = visible_track(&state, &slug, who.user.is_organiser).await?;
    let a = challenge::accept_rules(&state, &who, &track).await?;
    Ok(Json(RulesAccepted {
        track: track.slug,
        team: a.team,
        accepted_by: a.username,
        accepted_at: rfc3339(a.accepted_at),
    }))
}

/// `GET /api/v1/tracks/{track}/rules-acceptances` (organiser): who accepted when.
pub async fn acceptances(
    State(state): State<AppState>,
    _: Organiser,
    Path(slug): Path<String>,
) -> ApiResult<Json<Vec<RulesAccepted>>> {
    let track = visible_track(&state, &slug, true).await?;
    Ok(Json(
        rules::of_track(&state.db, track.id)
            .await?
            .into_iter()
            .map(|a| RulesAccepted {
                track: track.slug.clone(),
                team: a.team,
                accepted_by: a.username,
                accepted_at: rfc3339(a.accepted_at),
            })
            .collect(),
    ))
}
