//! `GET /metrics` and the route-level middleware that names a request's matched route for
//! the layer that counts every request into [`crate::metrics::Metrics`].

use std::sync::{Arc, OnceLock};

use axum::extract::{MatchedPath, Request, State};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

use crate::state::AppState;

/// The route a request matched, told by the route-level [`track`] to the outermost layer
/// (`request_span` in the crate root), which logs and counts every request, also those no
/// route took or that never reached theirs (a timeout, the client gone).
#[derive(Debug, Clone, Default)]
pub struct MatchedRoute(Arc<OnceLock<String>>);

impl MatchedRoute {
    /// The matched route, or [`crate::metrics::UNMATCHED`].
    pub fn get(&self) -> &str {
        self.0
            .get()
            .map_or(crate::metrics::UNMATCHED, String::as_str)
    }
}

/// Route-level middleware: records the matched route on the request's span and for the
/// counting layer.
pub async fn track(path: MatchedPath, req: Request, next: Next) -> Response {
    tracing::Span::current().record("http.route", path.as_str());
    if let Some(slot) = req.extensions().get::<MatchedRoute>() {
        let _ = slot.0.set(path.as_str().to_owned());
    }
    next.run(req).await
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
