//! The HTTP API v1 (SPEC 5). Handlers are thin: extract, call a service, convert.

pub mod accounts;
pub mod admin;
pub mod leaderboard;
pub mod metrics;
pub mod submissions;
pub mod tracks;

use axum::extract::{DefaultBodyLimit, State};
use axum::http::StatusCode;
use axum::response::IntoResponse;
use axum::routing::{MethodRouter, delete, get, patch, post};
use axum::{Json, Router};

use crate::error::ApiError;
use crate::state::AppState;

/// Body limit of every route that does not take an upload.
pub const SMALL_BODY_LIMIT: usize = 64 * 1024;

/// What a route takes as its body.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BodyKind {
    None,
    Json,
    Multipart,
}

/// One API route as documented: the same table builds the router and the OpenAPI document,
/// so neither can list a route the other lacks.
#[derive(Debug, Clone, Copy)]
pub struct RouteDoc {
    pub method: &'static str,
    pub path: &'static str,
    pub tag: &'static str,
    pub summary: &'static str,
    /// `anyone`, `user`, `team member` or `organiser`.
    pub who: &'static str,
    pub body: BodyKind,
    /// The success status.
    pub status: u16,
}

const fn doc(
    method: &'static str,
    path: &'static str,
    tag: &'static str,
    who: &'static str,
    body: BodyKind,
    status: u16,
    summary: &'static str,
) -> RouteDoc {
    RouteDoc {
        method,
        path,
        tag,
        summary,
        who,
        body,
        status,
    }
}

/// Every API route with its handler.
pub fn catalog() -> Vec<(RouteDoc, MethodRouter<AppState>)> {
    use BodyKind::{Json as J, Multipart as M, None as N};
    vec![
        (
            doc(
                "GET",
                "/healthz",
                "service",
                "anyone",
                N,
                200,
                "Health: 200 when the database answers",
            ),
            get(healthz),
        ),
        (
            doc(
                "GET",
                "/api/v1/tracks",
                "tracks",
                "anyone",
                N,
                200,
                "Published tracks with their sequences (all tracks for organisers)",
            ),
            get(tracks::list),
        ),
        (
            doc(
                "POST",
                "/api/v1/tracks",
                "organisers",
                "organiser",
                J,
                201,
                "Create a track",
            ),
            post(tracks::create),
        ),
        (
            doc(
                "GET",
                "/api/v1/tracks/{track}",
                "tracks",
                "anyone",
                N,
                200,
                "One track with its settings and sequences",
            ),
            get(tracks::show),
        ),
        (
            doc(
                "PATCH",
                "/api/v1/tracks/{track}",
                "organisers",
                "organiser",
                J,
                200,
                "Edit a track's settings",
            ),
            patch(tracks::update),
        ),
        (
            doc(
                "GET",
                "/api/v1/tracks/{track}/leaderboard",
                "tracks",
                "anyone",
                N,
                200,
                "The ranked table; ?format=csv or ?format=latex",
            ),
            get(leaderboard::show),
        ),
        (
            doc(
                "POST",
                "/api/v1/tracks/{track}/sequences",
                "organisers",
                "organiser",
                M,
                201,
                "Add a sequence with its ground truth (multipart slug, name, category, format, file, times)",
            ),
            post(tracks::add_sequence),
        ),
        (
            doc(
                "POST",
                "/api/v1/tracks/{track}/submissions",
                "submissions",
                "team member",
                M,
                202,
                "Submit trajectories (one zip or files named <sequence>.<ext>, with metadata fields); honours Idempotency-Key",
            ),
            post(submissions::create),
        ),
        (
            doc(
                "GET",
                "/api/v1/tracks/{track}/submissions",
                "organisers",
                "organiser",
                N,
                200,
                "Every submission of a track",
            ),
            get(admin::track_submissions),
        ),
        (
            doc(
                "POST",
                "/api/v1/tracks/{track}/rescore",
                "organisers",
                "organiser",
                N,
                202,
                "Queue every finished submission of the track again",
            ),
            post(admin::rescore),
        ),
        (
            doc(
                "POST",
                "/api/v1/register",
                "accounts",
                "anyone",
                J,
                201,
                "Register; a new team name creates the team, an existing one needs its invitation code",
            ),
            post(accounts::register),
        ),
        (
            doc(
                "POST",
                "/api/v1/tokens",
                "accounts",
                "anyone",
                J,
                201,
                "Exchange a username and password for an API token (shown once)",
            ),
            post(accounts::create_token),
        ),
        (
            doc(
                "GET",
                "/api/v1/tokens",
                "accounts",
                "user",
                N,
                200,
                "The caller's API tokens (prefixes, times; never the secrets)",
            ),
            get(accounts::list_tokens),
        ),
        (
            doc(
                "DELETE",
                "/api/v1/tokens/{id}",
                "accounts",
                "user",
                N,
                200,
                "Revoke one of the caller's tokens",
            ),
            delete(accounts::revoke_token),
        ),
        (
            doc(
                "GET",
                "/api/v1/team",
                "accounts",
                "team member",
                N,
                200,
                "The caller's team: name, members, invitation code",
            ),
            get(accounts::team),
        ),
        (
            doc(
                "GET",
                "/api/v1/submissions",
                "submissions",
                "team member",
                N,
                200,
                "The caller's team's submissions",
            ),
            get(submissions::list),
        ),
        (
            doc(
                "GET",
                "/api/v1/submissions/{id}",
                "submissions",
                "team member",
                N,
                200,
                "A submission's status and per-sequence results (its team and organisers; others get 404)",
            ),
            get(submissions::show),
        ),
        (
            doc(
                "PATCH",
                "/api/v1/submissions/{id}",
                "organisers",
                "organiser",
                J,
                200,
                "Set the hidden, baseline and flagged flags",
            ),
            patch(admin::set_flags),
        ),
        (
            doc(
                "POST",
                "/api/v1/submissions/{id}/cancel",
                "submissions",
                "team member",
                N,
                200,
                "Cancel a queued submission",
            ),
            post(submissions::cancel),
        ),
        (
            doc(
                "GET",
                "/api/v1/queue",
                "organisers",
                "organiser",
                N,
                200,
                "Jobs by state and the most recent jobs",
            ),
            get(admin::queue),
        ),
        (
            doc(
                "GET",
                "/api/openapi.json",
                "service",
                "anyone",
                N,
                200,
                "This document",
            ),
            get(openapi_json),
        ),
    ]
}

/// Every API route, each with the body limit of its kind (uploads: the configured limit;
/// everything else: [`SMALL_BODY_LIMIT`]).
pub fn api(state: &AppState) -> Router<AppState> {
    let upload_limit = usize::try_from(state.config.upload_limit()).unwrap_or(usize::MAX);
    catalog()
        .into_iter()
        .fold(Router::new(), |router, (d, handler)| {
            let limit = if d.body == BodyKind::Multipart {
                upload_limit
            } else {
                SMALL_BODY_LIMIT
            };
            router.route(d.path, handler.layer(DefaultBodyLimit::max(limit)))
        })
}

/// The OpenAPI 3.1 document of [`catalog`].
pub fn openapi() -> serde_json::Value {
    let error = serde_json::json!({"description": "error", "content": {"application/json": {"schema": {"$ref": "#/components/schemas/Error"}}}});
    let mut paths = serde_json::Map::new();
    for (d, _) in catalog() {
        let params: Vec<serde_json::Value> = d
            .path
            .split('/')
            .filter_map(|seg| seg.strip_prefix('{').and_then(|s| s.strip_suffix('}')))
            .map(|name| serde_json::json!({"name": name, "in": "path", "required": true, "schema": {"type": "string"}}))
            .collect();
        let mut op = serde_json::json!({
            "summary": d.summary,
            "tags": [d.tag],
            "operationId": format!("{}_{}", d.method.to_lowercase(), d.path.trim_start_matches('/').replace(['/', '{', '}', '.'], "_")),
            "parameters": params,
            "x-slamboard-who": d.who,
            "responses": {d.status.to_string(): {"description": "success"}, "default": error},
        });
        if d.who != "anyone" {
            op["security"] = serde_json::json!([{"bearer": []}]);
        }
        match d.body {
            BodyKind::Json => {
                op["requestBody"] = serde_json::json!({"required": true, "content": {"application/json": {"schema": {"type": "object"}}}})
            }
            BodyKind::Multipart => {
                op["requestBody"] = serde_json::json!({"required": true, "content": {"multipart/form-data": {"schema": {"type": "object"}}}})
            }
            BodyKind::None => {}
        }
        let entry = paths
            .entry(d.path.to_owned())
            .or_insert_with(|| serde_json::json!({}));
        entry[d.method.to_lowercase()] = op;
    }
    serde_json::json!({
        "openapi": "3.1.0",
        "info": {"title": "slamboard API", "version": env!("CARGO_PKG_VERSION"), "description": "SLAM benchmark challenges: tracks, hidden ground truth, submissions, ranked leaderboards. Errors are {\"error\": {\"code\", \"message\"}}."},
        "paths": paths,
        "components": {
            "securitySchemes": {"bearer": {"type": "http", "scheme": "bearer", "description": "An API token from POST /api/v1/tokens"}},
            "schemas": {"Error": {"type": "object", "required": ["error"], "properties": {"error": {"type": "object", "required": ["code", "message"], "properties": {"code": {"type": "string"}, "message": {"type": "string"}}}}}},
        },
    })
}

async fn openapi_json() -> Json<serde_json::Value> {
    Json(openapi())
}

async fn healthz(State(state): State<AppState>) -> impl IntoResponse {
    if state.db.ping().await {
        (StatusCode::OK, Json(serde_json::json!({"status": "ok"})))
    } else {
        (
            StatusCode::SERVICE_UNAVAILABLE,
            Json(serde_json::json!({"status": "database unavailable"})),
        )
    }
}

/// The JSON 404 of unknown API routes.
pub async fn not_found() -> ApiError {
    ApiError::NotFound("no such route".into())
}

/// Parses a JSON body into `T`, turning every body problem into a 400/422 in the envelope.
#[derive(Debug)]
pub struct JsonBody<T>(pub T);

impl<T: serde::de::DeserializeOwned, S: Send + Sync> axum::extract::FromRequest<S> for JsonBody<T> {
    type Rejection = ApiError;

    async fn from_request(req: axum::extract::Request, state: &S) -> Result<Self, ApiError> {
        match Json::<T>::from_request(req, state).await {
            Ok(Json(v)) => Ok(Self(v)),
            Err(rejection) => {
                let status = rejection.status();
                let message = rejection.body_text();
                Err(match status {
                    StatusCode::PAYLOAD_TOO_LARGE => ApiError::PayloadTooLarge(message),
                    StatusCode::UNPROCESSABLE_ENTITY => ApiError::Unprocessable(message),
                    StatusCode::UNSUPPORTED_MEDIA_TYPE => ApiError::BadRequest(
                        "send the body as JSON with 'Content-Type: application/json'".into(),
                    ),
                    _ => ApiError::BadRequest(message),
                })
            }
        }
    }
}
