//! Prometheus metrics, kept in the app state and encoded by the prometheus-client crate
//! (OpenMetrics text): HTTP requests and latency by matched route and status, evaluation
//! durations and failures by kind; the queue depth by state is read from the database at
//! scrape time. Every name starts `slamboard_`. The middleware that counts requests and the
//! `/metrics` route are in `routes::metrics`.

use prometheus_client::encoding::EncodeLabelSet;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::Histogram;
use prometheus_client::metrics::info::Info;
use prometheus_client::registry::Registry;

use crate::domain::JobState;

const HTTP_BUCKETS: [f64; 10] = [0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 1.0, 5.0];
const EVAL_BUCKETS: [f64; 9] = [0.01, 0.05, 0.1, 0.5, 1.0, 5.0, 30.0, 120.0, 600.0];
const BUILD_BUCKETS: [f64; 10] = [0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 1.0, 5.0];

/// The route label of a request no route took: a 404, or one refused before routing (a
/// timeout, a limit). The path itself is never a label (one per URL a scanner tries).
pub const UNMATCHED: &str = "unmatched";

/// The status label of a request whose client closed the connection before the answer
/// (nginx's 499).
pub const ABANDONED: u16 = 499;

/// The commit the binary was built from (`SLAMBOARD_COMMIT` at build time, else the git
/// checkout's `HEAD`, else `unknown`: see `build.rs`).
pub const COMMIT: &str = env!("SLAMBOARD_COMMIT");

/// The `Content-Type` of [`Metrics::render`]'s text.
pub const CONTENT_TYPE: &str = "application/openmetrics-text; version=1.0.0; charset=utf-8";

#[derive(Debug, Clone, Hash, PartialEq, Eq, EncodeLabelSet)]
struct RequestLabels {
    route: String,
    method: String,
    status: u16,
}

#[derive(Debug, Clone, Hash, PartialEq, Eq, EncodeLabelSet)]
struct RouteLabels {
    route: String,
}

#[derive(Debug, Clone, Hash, PartialEq, Eq, EncodeLabelSet)]
struct KindLabels {
    kind: String,
}

#[derive(Debug, Clone, Hash, PartialEq, Eq, EncodeLabelSet)]
struct ReasonLabels {
    reason: &'static str,
}

#[derive(Debug, Clone, Hash, PartialEq, Eq, EncodeLabelSet)]
struct StateLabels {
    state: &'static str,
}

type HistogramFamily<L> = Family<L, Histogram, fn() -> Histogram>;

/// The metrics of one app.
#[derive(Debug)]
pub struct Metrics {
    registry: Registry,
    described: Vec<Described>,
    requests: Family<RequestLabels, Counter>,
    latency: HistogramFamily<RouteLabels>,
    evaluations: Histogram,
    builds: Histogram,
    failures: Family<KindLabels, Counter>,
    queue: Family<StateLabels, Gauge>,
    connections: Gauge,
    closed: Family<ReasonLabels, Counter>,
    claims: Family<ResultLabels, Counter>,
    heartbeats: Family<ResultLabels, Counter>,
}

#[derive(Debug, Clone, Hash, PartialEq, Eq, EncodeLabelSet)]
struct ResultLabels {
    result: &'static str,
}

/// One registered metric as the book's metrics page lists it.
#[derive(Debug, Clone)]
pub struct Described {
    /// The name a query uses (`_total` for counters, `_info` for info metrics).
    pub name: String,
    /// `counter`, `gauge`, `histogram`, `info`.
    pub kind: &'static str,
    /// Its labels (`route, method, status`), empty for none.
    pub labels: &'static str,
    pub help: &'static str,
}

/// The registry being filled, and what was put in it.
struct Registrar {
    registry: Registry,
    described: Vec<Described>,
}

impl Registrar {
    fn add(
        &mut self,
        name: &'static str,
        labels: &'static str,
        help: &'static str,
        metric: impl prometheus_client::registry::Metric,
    ) {
        use prometheus_client::metrics::MetricType;
        let (kind, scraped) = match metric.metric_type() {
            // The encoder adds these suffixes.
            MetricType::Counter => ("counter", format!("{name}_total")),
            MetricType::Info => ("info", format!("{name}_info")),
            MetricType::Gauge => ("gauge", name.to_owned()),
            MetricType::Histogram => ("histogram", name.to_owned()),
            _ => ("unknown", name.to_owned()),
        };
        self.described.push(Described {
            name: scraped,
            kind,
            labels,
            help,
        });
        self.registry.register(name, help, metric);
    }
}

impl Default for Metrics {
    fn default() -> Self {
        let requests = Family::<RequestLabels, Counter>::default();
        let latency: HistogramFamily<RouteLabels> =
            Family::new_with_constructor(|| Histogram::new(HTTP_BUCKETS));
        let evaluations = Histogram::new(EVAL_BUCKETS);
        let builds = Histogram::new(BUILD_BUCKETS);
        let failures = Family::<KindLabels, Counter>::default();
        let queue = Family::<StateLabels, Gauge>::default();
        let connections = Gauge::default();
        let closed = Family::<ReasonLabels, Counter>::default();
        let claims = Family::<ResultLabels, Counter>::default();
        let heartbeats = Family::<ResultLabels, Counter>::default();
        let mut r = Registrar {
            registry: Registry::default(),
            described: Vec::new(),
        };
        r.add(
            "slamboard_http_requests",
            "route, method, status",
            "HTTP requests by matched route, method and status",
            requests.clone(),
        );
        r.add(
            "slamboard_http_request_duration_seconds",
            "route",
            "HTTP request latency by matched route",
            latency.clone(),
        );
        r.add(
            "slamboard_evaluation_duration_seconds",
            "",
            "Duration of evaluation jobs",
            evaluations.clone(),
        );
        // How many builds there are follows the readers and the commits, as the request
        // latencies do; what was scored does not change it.
        r.add(
            "slamboard_leaderboard_build_duration_seconds",
            "",
            "Duration of leaderboard builds (reading the scores not held, ranking, the entries' text)",
            builds.clone(),
        );
        r.add(
            "slamboard_evaluation_failures",
            "kind",
            "Failed evaluations by kind (panic, timeout, worker_lost, sequence)",
            failures.clone(),
        );
        r.add(
            "slamboard_queue_jobs",
            "state",
            "Jobs in the queue by state (queued, running, cancelled, finished)",
            queue.clone(),
        );
        r.add(
            "slamboard_http_connections",
            "",
            "Open HTTP connections",
            connections.clone(),
        );
        r.add(
            "slamboard_http_connections_closed",
            "reason",
            "HTTP connections closed by the server, by reason (header_timeout, idle_timeout, evicted, refused, bad_request)",
            closed.clone(),
        );
        r.add(
            "slamboard_worker_claims",
            "result",
            "Claims of a job by the workers of this process (result: job, none)",
            claims.clone(),
        );
        r.add(
            "slamboard_worker_heartbeats",
            "result",
            "Lease renewals by the workers of this process (result: ok, stale, failed)",
            heartbeats.clone(),
        );
        r.add(
            "slamboard_build",
            "version, commit",
            "The version and commit of this binary",
            Info::new(vec![
                ("version", env!("CARGO_PKG_VERSION")),
                ("commit", COMMIT),
            ]),
        );
        Self {
            registry: r.registry,
            described: r.described,
            requests,
            latency,
            evaluations,
            builds,
            failures,
            queue,
            connections,
            closed,
            claims,
            heartbeats,
        }
    }
}

impl Metrics {
    /// Records a claim: whether it got a job.
    pub fn claim(&self, got_job: bool) {
        let result = if got_job { "job" } else { "none" };
        self.claims.get_or_create(&ResultLabels { result }).inc();
    }

    /// Records a lease renewal: `ok`, `stale` (the lease was lost) or `failed` (no answer).
    pub fn heartbeat(&self, result: &'static str) {
        self.heartbeats
            .get_or_create(&ResultLabels { result })
            .inc();
    }

    /// Records one HTTP request: `route` is the matched route ([`UNMATCHED`] for none),
    /// `status` the answer's ([`ABANDONED`] when the client left first).
    pub fn request(&self, route: &str, method: &str, status: u16, seconds: f64) {
        let labels = RequestLabels {
            route: route.to_owned(),
            method: method.to_owned(),
            status,
        };
        self.requests.get_or_create(&labels).inc();
        let route = RouteLabels {
            route: labels.route,
        };
        self.latency.get_or_create(&route).observe(seconds);
    }

    /// Records one evaluation job's duration.
    pub fn evaluation(&self, seconds: f64) {
        self.evaluations.observe(seconds);
    }

    /// Records one leaderboard build's duration.
    pub fn leaderboard_build(&self, seconds: f64) {
        self.builds.observe(seconds);
    }

    /// Sets the number of open HTTP connections.
    pub fn connections_open(&self, n: usize) {
        self.connections.set(i64::try_from(n).unwrap_or(i64::MAX));
    }

    /// Counts a connection the server closed, for `reason`.
    pub fn connection_closed(&self, reason: &'static str) {
        self.closed.get_or_create(&ReasonLabels { reason }).inc();
    }

    /// Counts a failure of `kind` (`panic`, `timeout`, `worker_lost`, `sequence`).
    pub fn failure(&self, kind: &str) {
        let kind = kind.to_owned();
        self.failures.get_or_create(&KindLabels { kind }).inc();
    }

    /// The exposition text, with the queue depth by state given by the caller: `queued`,
    /// `running`, `cancelled`, and `finished` for done and failed together (0 when none).
    /// Anyone may read `/metrics`, and how many jobs failed would count the submissions whose
    /// private sequences failed before the reveal; how many finished tells nothing of that.
    pub fn render(&self, queue: &[(String, i64)]) -> String {
        let count = |state: JobState| {
            queue
                .iter()
                .find(|(s, _)| s == state.as_str())
                .map_or(0, |(_, n)| *n)
        };
        for &state in JobState::ALL {
            let (label, n) = match state {
                JobState::Done | JobState::Failed => {
                    ("finished", count(JobState::Done) + count(JobState::Failed))
                }
                other => (other.as_str(), count(other)),
            };
            self.queue
                .get_or_create(&StateLabels { state: label })
                .set(n);
        }
        let mut out = String::new();
        // Writing to a String cannot fail.
        let _ = prometheus_client::encoding::text::encode(&mut out, &self.registry);
        out
    }
}

/// Every metric the registry holds, in its order, as the book's metrics page
/// (`docs/src/reference/metrics.md`) lists them (a test compares them).
pub fn markdown_list() -> String {
    Metrics::default()
        .described
        .iter()
        .map(|d| {
            let labels = if d.labels.is_empty() {
                String::new()
            } else {
                format!("{{{}}}", d.labels.replace(' ', ""))
            };
            format!("- `{}{labels}` ({}): {}.\n", d.name, d.kind, d.help)
        })
        .collect()
}

/// Serves `metrics` as `GET /metrics` on `addr` until `cancel`: a worker process's own
/// endpoint (`slamboard worker --metrics-bind`), which has no server of its own.
///
/// # Errors
/// When `addr` cannot be bound.
pub async fn serve(
    addr: std::net::SocketAddr,
    metrics: std::sync::Arc<Metrics>,
    cancel: tokio_util::sync::CancellationToken,
) -> std::io::Result<tokio::task::JoinHandle<()>> {
    let listener = tokio::net::TcpListener::bind(addr).await?;
    tracing::info!(%addr, "worker metrics at /metrics");
    let app = axum::Router::new().route(
        "/metrics",
        axum::routing::get(move || {
            let metrics = metrics.clone();
            async move {
                (
                    [(axum::http::header::CONTENT_TYPE, CONTENT_TYPE)],
                    metrics.render(&[]),
                )
            }
        }),
    );
    Ok(tokio::spawn(async move {
        let _ = axum::serve(listener, app)
            .with_graceful_shutdown(async move { cancel.cancelled().await })
            .await;
    }))
}
