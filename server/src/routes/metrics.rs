//! `GET /metrics` and the route-level middleware that counts every request into
//! [`crate::metrics::Metrics`].

use std::time::Instant;

use axum::extract::{MatchedPath, Request, State};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

use crate::state::AppState;

/// Route-level middleware: counts the request under its matched route and records the route
/// on the request's span.
pub async fn track(
    State(state): State<AppState>,
    path: MatchedPath,
    req: Request,
    next: Next,
) -> Response {
    let started = Instant::now();
    let method = req.method().as_str().to_owned();
    tracing::Span::current().record("http.route", path.as_str());
    let response = next.run(req).await;
    state.metrics.request(
        path.as_str(),
        &method,
        response.status().as_u16(),
        started.elapsed().as_secs_f64(),
    );
    response
}

/// `GET /metrics`.
pub async fn scrape(State(state): State<AppState>) -> Response {
    let queue = crate::db::jobs::counts(&state.db).await.unwrap_or_default();
    (
        [(
            axum::http::header::CONTENT_TYPE,
            crate::metrics::CONTENT_TYPE,
        )],
        state.metrics.render(&queue),
    )
        .into_response()
}
