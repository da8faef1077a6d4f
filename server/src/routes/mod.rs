//! The HTTP API v1 (SPEC 5). Handlers are thin: extract, call a service, convert.

pub mod accounts;
pub mod admin;
pub mod leaderboard;
pub mod multipart;
pub mod submissions;
pub mod tracks;

use axum::extract::{DefaultBodyLimit, State};
use axum::http::StatusCode;
use axum::response::IntoResponse;
use axum::routing::{get, post};
use axum::{Json, Router};

use crate::error::ApiError;
use crate::state::AppState;

/// Body limit of every route that does not take an upload.
pub const SMALL_BODY_LIMIT: usize = 64 * 1024;

/// Every API route.
pub fn api(state: &AppState) -> Router<AppState> {
    let upload_limit = usize::try_from(state.config.upload_limit()).unwrap_or(usize::MAX);
    let uploads = Router::new()
        .route(
            "/api/v1/tracks/{track}/submissions",
            post(submissions::create),
        )
        .route(
            "/api/v1/tracks/{track}/sequences",
            post(tracks::add_sequence),
        )
        .layer(DefaultBodyLimit::max(upload_limit));
    let small = Router::new()
        .route("/healthz", get(healthz))
        .route("/api/v1/tracks", get(tracks::list).post(tracks::create))
        .route(
            "/api/v1/tracks/{track}",
            get(tracks::show).patch(tracks::update),
        )
        .route("/api/v1/tracks/{track}/leaderboard", get(leaderboard::show))
        .route("/api/v1/tracks/{track}/rescore", post(admin::rescore))
        .route(
            "/api/v1/tracks/{track}/submissions",
            get(admin::track_submissions),
        )
        .route("/api/v1/register", post(accounts::register))
        .route("/api/v1/tokens", post(accounts::create_token))
        .route("/api/v1/team", get(accounts::team))
        .route("/api/v1/submissions", get(submissions::list))
        .route(
            "/api/v1/submissions/{id}",
            get(submissions::show).patch(admin::set_flags),
        )
        .route("/api/v1/submissions/{id}/cancel", post(submissions::cancel))
        .route("/api/v1/queue", get(admin::queue))
        .layer(DefaultBodyLimit::max(SMALL_BODY_LIMIT));
    uploads.merge(small)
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
