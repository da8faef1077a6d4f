//! slamboard's server: the HTTP app, database access, durable queue and worker, auth, and the
//! `slamboard` command line. Scores come only from `slamboard-evaluator`.
//!
//! [`router`] builds the app for a state; [`run`] serves it on a listener with an in-process
//! worker until a shutdown future resolves, so tests start the real app on `127.0.0.1:0`.

pub mod archive;
pub mod audit;
pub mod auth;
pub mod book;
pub mod cache;
pub mod candidates;
pub mod challenge;
pub mod cli;
pub mod clock;
pub mod compare;
pub mod config;
pub mod db;
pub mod demo;
pub mod domain;
pub mod error;
pub mod figures;
pub mod ground_truths;
pub mod http;
pub mod leaderboard;
pub mod mail;
pub mod mail_queue;
pub mod markdown;
pub mod metrics;
pub mod names;
pub mod notify;
pub mod outbound;
pub mod pages;
pub mod people;
pub mod queue;
pub mod ranking;
pub mod ratelimit;
pub mod routes;
pub mod sample;
pub mod significance;
pub mod state;
pub mod stats;
pub mod store;
pub mod submissions;
pub mod teamwork;
pub mod tracks;
pub mod upload;

use std::future::Future;
use std::sync::Arc;

use axum::Router;
use axum::http::{HeaderValue, Request, header};
use tokio::net::TcpListener;
use tokio_util::sync::CancellationToken;
use tower_http::set_header::SetResponseHeaderLayer;

use crate::clock::SystemClock;
use crate::config::ServeConfig;
use crate::error::ApiError;
use crate::queue::Worker;
use crate::state::AppState;

/// The content security policy of every response: no inline script, nothing from elsewhere.
pub const CSP: &str = "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; object-src 'none'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'";

/// gzip or brotli, as the client accepts, for text answers (pages, JSON, CSV, LaTeX, SVG,
/// scripts, styles) of [`cache::COMPRESS_FROM`] bytes or more, at the fastest level: the
/// leaderboard JSON of 1,000 rows (600 KB) compresses in a few milliseconds and to about a
/// tenth (a cached table's gzip is made once per build instead: [`cache::Rendered`]). Files
/// (zips, uploads sent to workers), and a cached table while its gzip is being made
/// ([`cache::SendAsIs`]), are sent as they are. Session cookies are `SameSite=Lax`,
/// so another site cannot make a browser fetch a signed-in page to measure its compressed
/// size (BREACH).
fn compression()
-> tower_http::compression::CompressionLayer<impl tower_http::compression::Predicate> {
    use tower_http::compression::predicate::{Predicate, SizeAbove};
    let compressible = |_: axum::http::StatusCode,
                        _: axum::http::Version,
                        headers: &axum::http::HeaderMap,
                        extensions: &axum::http::Extensions| {
        extensions.get::<cache::SendAsIs>().is_none()
            && headers
                .get(header::CONTENT_TYPE)
                .and_then(|v| v.to_str().ok())
                .is_some_and(|t| {
                    t.starts_with("text/")
                        || t.starts_with("application/json")
                        || t.starts_with("application/atom+xml")
                        || t.starts_with("image/svg+xml")
                })
    };
    tower_http::compression::CompressionLayer::new()
        .quality(tower_http::CompressionLevel::Fastest)
        .compress_when(SizeAbove::new(cache::COMPRESS_FROM).and(compressible))
}

/// The whole app for `state`.
pub fn router(state: AppState) -> Router {
    // HSTS only where the public address is https (a localhost deployment must not pin it).
    let hsts = state
        .config
        .public_url
        .as_ref()
        .is_some_and(config::PublicUrl::is_https)
        .then(|| {
            SetResponseHeaderLayer::overriding(
                header::STRICT_TRANSPORT_SECURITY,
                HeaderValue::from_static("max-age=31536000"),
            )
        });
    routes::api(&state)
        .merge(pages::router(&state))
        .route("/metrics", axum::routing::get(routes::metrics::scrape))
        .route_layer(axum::middleware::from_fn(routes::metrics::track))
        .fallback(pages::not_found)
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            pages::with_caller_nav,
        ))
        .layer(compression())
        .layer(SetResponseHeaderLayer::overriding(
            header::CONTENT_SECURITY_POLICY,
            HeaderValue::from_static(CSP),
        ))
        .layer(SetResponseHeaderLayer::overriding(
            header::X_CONTENT_TYPE_OPTIONS,
            HeaderValue::from_static("nosniff"),
        ))
        .layer(SetResponseHeaderLayer::overriding(
            header::X_FRAME_OPTIONS,
            HeaderValue::from_static("DENY"),
        ))
        .layer(SetResponseHeaderLayer::overriding(
            header::REFERRER_POLICY,
            HeaderValue::from_static("same-origin"),
        ))
        .layer(tower_http::timeout::RequestBodyTimeoutLayer::new(
            std::time::Duration::from_secs(state.config.body_idle_timeout_s),
        ))
        .layer(tower_http::timeout::TimeoutLayer::with_status_code(
            axum::http::StatusCode::REQUEST_TIMEOUT,
            std::time::Duration::from_secs(state.config.request_timeout_s),
        ))
        .layer(tower::util::option_layer(hsts))
        .layer(axum::middleware::from_fn_with_state(
            Arc::clone(&state.metrics),
            request_span,
        ))
        .with_state(state)
}

/// One span per request, with its id (the client's `X-Request-Id` if it sent a sane one, a
/// random one otherwise, echoed in the response); logs method, matched route, status and
/// latency once the response is ready, and counts the request in the metrics: every request
/// the app reads, those no route took (404), those cut by a timeout (408) and those whose
/// client left first (499) too. Never logs headers or bodies.
async fn request_span(
    axum::extract::State(metrics): axum::extract::State<Arc<metrics::Metrics>>,
    mut req: Request<axum::body::Body>,
    next: axum::middleware::Next,
) -> axum::response::Response {
    use tracing::Instrument;
    let id = req
        .headers()
        .get("x-request-id")
        .and_then(|v| v.to_str().ok())
        .filter(|v| {
            !v.is_empty()
                && v.len() <= 64
                && v.bytes()
                    .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_')
        })
        .map_or_else(|| auth::random_id()[..16].to_owned(), str::to_owned);
    let span = tracing::info_span!("request", request.id = %id, http.method = %req.method(), http.route = tracing::field::Empty);
    let route = routes::metrics::MatchedRoute::default();
    req.extensions_mut().insert(route.clone());
    let mut pending = Pending {
        span: span.clone(),
        started: std::time::Instant::now(),
        answered: false,
        metrics: Arc::clone(&metrics),
        method: req.method().clone(),
        route,
    };
    let mut response = next.run(req).instrument(span.clone()).await;
    pending.answered = true;
    pending.count(response.status().as_u16());
    span.in_scope(|| {
        tracing::info!(
            http.status = response.status().as_u16(),
            http.duration_ms = pending.started.elapsed().as_millis() as u64,
            "request"
        )
    });
    if let Ok(v) = HeaderValue::from_str(&id) {
        response.headers_mut().insert("x-request-id", v);
    }
    response
}

/// A request on its way: when the client (or a balancer's timeout) closes the connection
/// before the answer is ready, the request's future is dropped, and this says so in the log
/// (`request abandoned`, with the time spent), so that every request leaves a line.
struct Pending {
    span: tracing::Span,
    started: std::time::Instant,
    answered: bool,
    metrics: Arc<metrics::Metrics>,
    method: axum::http::Method,
    route: routes::metrics::MatchedRoute,
}

impl Pending {
    fn count(&self, status: u16) {
        self.metrics.request(
            self.route.get(),
            self.method.as_str(),
            status,
            self.started.elapsed().as_secs_f64(),
        );
    }
}

impl Drop for Pending {
    fn drop(&mut self) {
        if !self.answered {
            self.count(metrics::ABANDONED);
            self.span.in_scope(|| {
                tracing::warn!(
                    http.duration_ms = self.started.elapsed().as_millis() as u64,
                    "request abandoned: the client closed the connection before the answer"
                );
            });
        }
    }
}

/// Opens the data directory, seeds the demo when asked, and serves the app on `listener`
/// with an in-process worker (unless turned off) until `shutdown` resolves; then stops
/// accepting, drains requests, stops the worker (giving back an unfinished job) and closes
/// the database.
///
/// # Errors
/// When the data directory cannot be opened or the server fails.
pub async fn run(
    config: ServeConfig,
    listener: TcpListener,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), ApiError> {
    let state = AppState::open(config, Arc::new(SystemClock)).await?;
    serve_state(state, listener, shutdown).await
}

/// As [`run`], for an already opened state (tests inject a clock or hooks this way).
///
/// # Errors
/// When the server fails.
pub async fn serve_state(
    state: AppState,
    listener: TcpListener,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), ApiError> {
    let addr = listener.local_addr().map_err(ApiError::internal)?;
    state.lock_data_dir()?;
    let leftovers = state.store.clear_tmp().map_err(ApiError::internal)?;
    if leftovers > 0 {
        tracing::info!(
            files = leftovers,
            "removed unfinished uploads left by an earlier stop"
        );
    }
    state.set_base_url(addr);
    if state.config.demo {
        demo::seed_once(&state, &state.config.base_url(addr)).await?;
    }
    let cancel = CancellationToken::new();
    let mail = match &state.mailer {
        Some(m) => {
            tracing::info!(server = %m.server(), "mail is on");
            let reminders = tokio::spawn(notify::run(state.clone(), cancel.clone()));
            let sender = tokio::spawn(mail_queue::run(state.clone(), cancel.clone()));
            Some((sender, reminders))
        }
        None => {
            tracing::info!(
                "mail is off (no --smtp-url): verification and password-reset links are made by organisers on /admin/people"
            );
            None
        }
    };
    let notifications = state.spawn_listener(&cancel);
    let reaper = tokio::spawn(queue::reap_until(state.clone(), cancel.clone()));
    let worker = state.config.in_process_worker.then(|| {
        let w = Worker::new(state.clone(), queue::default_worker_name());
        tokio::spawn(w.run(cancel.clone()))
    });
    tracing::info!(
        "slamboard listening on http://{addr} (public address {})",
        state.config.base_url(addr)
    );
    let app = router(state.clone());
    let stop = cancel.clone();
    tokio::spawn(async move {
        shutdown.await;
        stop.cancel();
    });
    http::serve(
        listener,
        app,
        state.config.connection_limits(),
        Arc::clone(&state.metrics),
        cancel.clone(),
    )
    .await;
    if let Some(w) = worker {
        let _ = w.await;
    }
    let _ = reaper.await;
    if let Some(l) = notifications {
        let _ = l.await;
    }
    if let Some((sender, reminders)) = mail {
        let _ = sender.await;
        let _ = reminders.await;
    }
    state.db.close().await;
    tracing::info!("slamboard stopped");
    Ok(())
}

/// Resolves on Ctrl-C or SIGTERM.
pub async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        () = ctrl_c => {}
        () = term => {}
    }
    tracing::info!("shutdown requested");
}

#[cfg(test)]
mod tests {
    use axum::body::Body;
    use axum::http::{Request, header};
    use axum::response::IntoResponse;
    use tower::ServiceExt;

    /// A request whose answer never comes (the client or the balancer gave up, and its
    /// future was dropped) still leaves a line in the log, with the time it had run.
    #[tokio::test]
    async fn a_request_dropped_before_its_answer_leaves_a_log_line() {
        #[derive(Clone, Default)]
        struct Lines(std::sync::Arc<std::sync::Mutex<Vec<u8>>>);
        impl std::io::Write for Lines {
            fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
                self.0
                    .lock()
                    .unwrap_or_else(std::sync::PoisonError::into_inner)
                    .extend_from_slice(b);
                Ok(b.len())
            }
            fn flush(&mut self) -> std::io::Result<()> {
                Ok(())
            }
        }
        let lines = Lines::default();
        let writer = lines.clone();
        let subscriber = tracing_subscriber::fmt()
            .with_writer(move || writer.clone())
            .with_ansi(false)
            .finish();
        let _guard = tracing::subscriber::set_default(subscriber);
        let metrics = std::sync::Arc::new(crate::metrics::Metrics::default());
        let app = axum::Router::new()
            .route(
                "/slow",
                axum::routing::get(|| async { std::future::pending::<&str>().await }),
            )
            .route_layer(axum::middleware::from_fn(crate::routes::metrics::track))
            .layer(axum::middleware::from_fn_with_state(
                std::sync::Arc::clone(&metrics),
                super::request_span,
            ));
        let request = Request::get("/slow").body(Body::empty()).expect("request");
        let gave_up =
            tokio::time::timeout(std::time::Duration::from_millis(50), app.oneshot(request)).await;
        assert!(gave_up.is_err(), "the handler never answers");
        let log = String::from_utf8(lines.0.lock().expect("lock").clone()).expect("utf-8");
        assert_eq!(log.matches("request abandoned").count(), 1, "{log}");
        assert!(log.contains("http.duration_ms"), "{log}");
        // Counted once, under its route, as a request the client left (499).
        let text = metrics.render(&[]);
        assert!(
            text.contains(
                r#"slamboard_http_requests_total{route="/slow",method="GET",status="499"} 1"#
            ),
            "{text}"
        );
    }

    /// The compression layer encodes a large text answer for a client that accepts gzip,
    /// except one marked [`crate::cache::SendAsIs`] (a cached table whose gzip is being made).
    #[tokio::test]
    async fn the_compression_layer_leaves_an_answer_marked_send_as_is_alone() {
        let text = "{\"rank\":1},".repeat(1000);
        for marked in [false, true] {
            let body = text.clone();
            let app = axum::Router::new()
                .route(
                    "/",
                    axum::routing::get(move || async move {
                        let mut r =
                            ([(header::CONTENT_TYPE, "application/json")], body).into_response();
                        if marked {
                            r.extensions_mut().insert(crate::cache::SendAsIs);
                        }
                        r
                    }),
                )
                .layer(super::compression());
            let request = Request::get("/")
                .header(header::ACCEPT_ENCODING, "gzip")
                .body(Body::empty())
                .expect("request");
            let response = app.oneshot(request).await.expect("answer");
            let encoding = response.headers().get(header::CONTENT_ENCODING).cloned();
            let bytes = axum::body::to_bytes(response.into_body(), usize::MAX)
                .await
                .expect("body");
            if marked {
                assert_eq!(encoding, None);
                assert_eq!(bytes, text.as_bytes());
            } else {
                assert_eq!(encoding.as_ref().map(|v| v.as_bytes()), Some(&b"gzip"[..]));
                assert!(bytes.len() < text.len() / 4);
            }
        }
    }
}
