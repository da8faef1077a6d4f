//! Prometheus metrics (text exposition format), kept in the app state: HTTP requests and
//! latency by matched route and status, evaluation durations and failures by kind; the queue
//! depth by state is read from the database at scrape time. Every name starts `slamboard_`.
//! The middleware that counts requests and the `/metrics` route are in `routes::metrics`.

use std::collections::BTreeMap;
use std::fmt::Write;
use std::sync::Mutex;

const HTTP_BUCKETS: [f64; 10] = [0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 1.0, 5.0];
const EVAL_BUCKETS: [f64; 9] = [0.01, 0.05, 0.1, 0.5, 1.0, 5.0, 30.0, 120.0, 600.0];

#[derive(Debug, Clone, Default)]
struct Histogram {
    counts: Vec<u64>,
    sum: f64,
    count: u64,
}

impl Histogram {
    fn observe(&mut self, buckets: &[f64], v: f64) {
        if self.counts.is_empty() {
            self.counts = vec![0; buckets.len()];
        }
        for (slot, le) in self.counts.iter_mut().zip(buckets) {
            if v <= *le {
                *slot += 1;
            }
        }
        self.sum += v;
        self.count += 1;
    }

    fn write(&self, out: &mut String, name: &str, labels: &str, buckets: &[f64]) {
        let sep = if labels.is_empty() { "" } else { "," };
        for (le, c) in buckets
            .iter()
            .zip(self.counts.iter().chain(std::iter::repeat(&0)))
        {
            let _ = writeln!(out, "{name}_bucket{{{labels}{sep}le=\"{le}\"}} {c}");
        }
        let _ = writeln!(
            out,
            "{name}_bucket{{{labels}{sep}le=\"+Inf\"}} {}",
            self.count
        );
        let braces = if labels.is_empty() {
            String::new()
        } else {
            format!("{{{labels}}}")
        };
        let _ = writeln!(out, "{name}_sum{braces} {}", self.sum);
        let _ = writeln!(out, "{name}_count{braces} {}", self.count);
    }
}

#[derive(Debug, Default)]
struct Inner {
    requests: BTreeMap<(String, String, u16), u64>,
    latency: BTreeMap<String, Histogram>,
    evaluations: Histogram,
    failures: BTreeMap<String, u64>,
}

/// The counters of one app.
#[derive(Debug, Default)]
pub struct Metrics {
    inner: Mutex<Inner>,
}

fn escape(v: &str) -> String {
    v.replace('\\', "\\\\")
        .replace('"', "\\\"")
        .replace('\n', "\\n")
}

impl Metrics {
    fn with<T>(&self, f: impl FnOnce(&mut Inner) -> T) -> T {
        let mut guard = self
            .inner
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        f(&mut guard)
    }

    /// Records one HTTP request.
    pub fn request(&self, route: &str, method: &str, status: u16, seconds: f64) {
        self.with(|m| {
            *m.requests
                .entry((route.to_owned(), method.to_owned(), status))
                .or_default() += 1;
            m.latency
                .entry(route.to_owned())
                .or_default()
                .observe(&HTTP_BUCKETS, seconds);
        });
    }

    /// Records one evaluation job's duration.
    pub fn evaluation(&self, seconds: f64) {
        self.with(|m| m.evaluations.observe(&EVAL_BUCKETS, seconds));
    }

    /// Counts a failure of `kind` (`panic`, `timeout`, `worker_lost`, `sequence`, `all_sequences`).
    pub fn failure(&self, kind: &str) {
        self.with(|m| *m.failures.entry(kind.to_owned()).or_default() += 1);
    }

    /// The exposition text, with the queue depth given by the caller.
    pub fn render(&self, queue: &[(String, i64)]) -> String {
        let mut out = String::new();
        self.with(|m| {
            out.push_str("# HELP slamboard_http_requests_total HTTP requests by matched route, method and status.\n# TYPE slamboard_http_requests_total counter\n");
            for ((route, method, status), n) in &m.requests {
                let _ = writeln!(out, "slamboard_http_requests_total{{route=\"{}\",method=\"{method}\",status=\"{status}\"}} {n}", escape(route));
            }
            out.push_str("# HELP slamboard_http_request_duration_seconds HTTP request latency by matched route.\n# TYPE slamboard_http_request_duration_seconds histogram\n");
            for (route, h) in &m.latency {
                h.write(&mut out, "slamboard_http_request_duration_seconds", &format!("route=\"{}\"", escape(route)), &HTTP_BUCKETS);
            }
            out.push_str("# HELP slamboard_evaluation_duration_seconds Duration of evaluation jobs.\n# TYPE slamboard_evaluation_duration_seconds histogram\n");
            m.evaluations.write(&mut out, "slamboard_evaluation_duration_seconds", "", &EVAL_BUCKETS);
            out.push_str("# HELP slamboard_evaluation_failures_total Failed evaluations by kind.\n# TYPE slamboard_evaluation_failures_total counter\n");
            for (kind, n) in &m.failures {
                let _ = writeln!(out, "slamboard_evaluation_failures_total{{kind=\"{}\"}} {n}", escape(kind));
            }
        });
        out.push_str("# HELP slamboard_queue_jobs Jobs in the queue by state.\n# TYPE slamboard_queue_jobs gauge\n");
        for state in ["queued", "running", "done", "failed", "cancelled"] {
            let n = queue
                .iter()
                .find(|(s, _)| s == state)
                .map_or(0, |(_, n)| *n);
            let _ = writeln!(out, "slamboard_queue_jobs{{state=\"{state}\"}} {n}");
        }
        out
    }
}
