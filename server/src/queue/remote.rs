//! `slamboard worker --server URL`: an evaluator worker that needs only HTTP(S) to the
//! server and a worker token (`SLAMBOARD_WORKER_TOKEN`), for machines outside the server's
//! network. It claims through the worker API, downloads the job's files (only those: the
//! server refuses any other) into its own cache, scores them with the same code as the
//! in-process worker ([`super::score_job`]), heartbeats, and completes. The server keeps the
//! leases and the fencing: a worker that dies loses its job when the lease expires, and a
//! completion of a superseded claim is refused (409).
//!
//! Network errors and server restarts are retried with a backoff (0.5 s doubling to 30 s);
//! an outcome is kept and sent again until the server stores it or says the claim is stale.

use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use futures_util::StreamExt;
use futures_util::future::BoxFuture;
use tempfile::TempPath;
use tokio_util::sync::CancellationToken;

use super::protocol::{ClaimResponse, ClaimedJob, Completion, LeaseRef};
use super::{EvalHook, Outcome, POLL_INTERVAL, QueueError, score_job};
use crate::error::ApiError;
use crate::ground_truths::GroundTruths;
use crate::store::{BlobStore, Store};

/// Longest wait between retries.
const MAX_BACKOFF: Duration = Duration::from_secs(30);

/// The worker API as a client.
#[derive(Clone)]
struct Api {
    http: reqwest::Client,
    server: String,
    token: String,
    /// Who this worker is, sent with every request (the server's registry of workers).
    identity: Identity,
}

/// What a remote worker says of itself: its name, start (ms) and version, and the tracks
/// it takes (within its token's; every track when empty).
#[derive(Debug, Clone)]
pub struct Identity {
    pub name: String,
    pub started_at: i64,
    pub tracks: Vec<String>,
}

impl Api {
    /// `req` with the token and this worker's identity headers.
    fn signed(&self, req: reqwest::RequestBuilder) -> reqwest::RequestBuilder {
        req.bearer_auth(&self.token)
            .header("x-slamboard-worker", &self.identity.name)
            .header(
                "x-slamboard-worker-started",
                self.identity.started_at.to_string(),
            )
            .header("x-slamboard-worker-version", env!("CARGO_PKG_VERSION"))
    }
}

/// How long a claim waits for a job on the server (a long poll; the server shortens it to a
/// third of the lease): a queued job starts at once instead of at the next poll.
const CLAIM_WAIT_S: u64 = 20;

impl std::fmt::Debug for Api {
    /// Without the token.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Api")
            .field("server", &self.server)
            .finish_non_exhaustive()
    }
}

/// What a request to the server came to.
#[derive(Debug)]
enum Answer<T> {
    Ok(T),
    /// 409: the claim is no longer this worker's.
    Stale,
    /// 401, 403, 404, 422: retrying will not help.
    Refused(String),
    /// The network, a restart, a 5xx or 429: try again later.
    Retry(String),
}

impl Api {
    fn url(&self, path: &str) -> String {
        format!("{}/api/v1/worker/{path}", self.server)
    }

    async fn post<T: serde::de::DeserializeOwned>(
        &self,
        path: &str,
        body: Option<&impl serde::Serialize>,
    ) -> Answer<T> {
        let mut req = self.signed(self.http.post(self.url(path)));
        if let Some(b) = body {
            req = req.json(b);
        }
        match req.send().await {
            Err(e) => Answer::Retry(e.to_string()),
            Ok(resp) => {
                let status = resp.status();
                if status.is_success() {
                    match resp.json::<T>().await {
                        Ok(v) => Answer::Ok(v),
                        Err(e) => Answer::Retry(format!("unreadable answer: {e}")),
                    }
                } else if status == reqwest::StatusCode::CONFLICT {
                    Answer::Stale
                } else if status.is_server_error()
                    || status == reqwest::StatusCode::TOO_MANY_REQUESTS
                {
                    Answer::Retry(format!("{status}"))
                } else {
                    let text = resp.text().await.unwrap_or_default();
                    Answer::Refused(format!("{status}: {text}"))
                }
            }
        }
    }
}

/// The job's files, downloaded through `GET /api/v1/worker/files/{sha256}`.
#[derive(Debug)]
struct HttpBlobs(Api);

impl BlobStore for HttpBlobs {
    fn put<'a>(&'a self, _: &'a str, _: TempPath) -> BoxFuture<'a, io::Result<Option<TempPath>>> {
        Box::pin(async {
            Err(io::Error::new(
                io::ErrorKind::Unsupported,
                "a remote worker stores no files",
            ))
        })
    }

    fn fetch<'a>(
        &'a self,
        key: &'a str,
        dest: &'a mut std::fs::File,
    ) -> BoxFuture<'a, io::Result<()>> {
        Box::pin(async move {
            let sha = key.rsplit('/').next().unwrap_or(key);
            let resp = self
                .0
                .signed(self.0.http.get(self.0.url(&format!("files/{sha}"))))
                .send()
                .await
                .map_err(io::Error::other)?;
            match resp.status() {
                s if s.is_success() => {}
                reqwest::StatusCode::NOT_FOUND => {
                    return Err(io::Error::new(
                        io::ErrorKind::NotFound,
                        format!("the server has no file {sha} for this job"),
                    ));
                }
                s => return Err(io::Error::other(format!("downloading {sha}: {s}"))),
            }
            let mut stream = resp.bytes_stream();
            while let Some(chunk) = stream.next().await {
                dest.write_all(&chunk.map_err(io::Error::other)?)?;
            }
            dest.flush()
        })
    }

    fn exists<'a>(&'a self, _: &'a str) -> BoxFuture<'a, io::Result<bool>> {
        Box::pin(async {
            Err(io::Error::new(
                io::ErrorKind::Unsupported,
                "a remote worker cannot list files",
            ))
        })
    }

    fn local_path(&self, _: &str) -> Option<PathBuf> {
        None
    }

    fn describe(&self) -> String {
        format!("{} (worker API)", self.0.server)
    }
}

/// Doubling waits from 0.5 s to [`MAX_BACKOFF`].
#[derive(Debug)]
struct Backoff(Duration);

impl Backoff {
    fn new() -> Self {
        Self(Duration::from_millis(500))
    }
    fn next(&mut self) -> Duration {
        let now = self.0;
        self.0 = (self.0 * 2).min(MAX_BACKOFF);
        now
    }
}

/// Sleeps `d`; false when cancelled first.
async fn pause(d: Duration, cancel: &CancellationToken) -> bool {
    tokio::select! {
        () = tokio::time::sleep(d) => true,
        () = cancel.cancelled() => false,
    }
}

/// A remote worker.
pub struct RemoteWorker {
    api: Api,
    store: Store,
    ground_truths: Arc<GroundTruths>,
    metrics: Arc<crate::metrics::Metrics>,
    hook: Option<EvalHook>,
}

impl std::fmt::Debug for RemoteWorker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RemoteWorker")
            .field("server", &self.api.server)
            .finish_non_exhaustive()
    }
}

impl RemoteWorker {
    /// A worker for the server at `server` (`https://board.example.org`) with `token`,
    /// caching files in `data_dir/cache/` (at most `cache_limit` bytes).
    ///
    /// # Errors
    /// When the data directory cannot be prepared.
    pub fn new(
        server: &str,
        token: &str,
        identity: Identity,
        data_dir: &Path,
        cache_limit: u64,
    ) -> io::Result<Self> {
        let api = Api {
            http: crate::outbound::client_builder()
                .connect_timeout(Duration::from_secs(10))
                .timeout(Duration::from_secs(600))
                .build()
                .map_err(io::Error::other)?,
            server: server.trim_end_matches('/').to_owned(),
            token: token.to_owned(),
            identity,
        };
        let store = Store::remote(data_dir, Arc::new(HttpBlobs(api.clone())), cache_limit)?;
        store.clear_tmp()?;
        Ok(Self {
            api,
            store,
            ground_truths: Arc::default(),
            metrics: Arc::default(),
            hook: super::hook_from_env(),
        })
    }

    /// Claims and scores jobs until `cancel`.
    ///
    /// # Errors
    /// When the server refuses the token (revoked, or not a worker token): retrying cannot help.
    pub async fn run(self, cancel: CancellationToken) -> Result<(), String> {
        tracing::info!(server = %self.api.server, "remote evaluator worker started");
        let mut backoff = Backoff::new();
        let mut claim = format!("claim?wait_s={CLAIM_WAIT_S}");
        if !self.api.identity.tracks.is_empty() {
            claim.push_str(&format!("&tracks={}", self.api.identity.tracks.join(",")));
        }
        while !cancel.is_cancelled() {
            let asked = tokio::time::Instant::now();
            let answer = tokio::select! {
                a = self.api.post::<ClaimResponse>(&claim, None::<&()>) => a,
                () = cancel.cancelled() => break,
            };
            match answer {
                Answer::Ok(ClaimResponse { job: Some(job) }) => {
                    backoff = Backoff::new();
                    self.metrics.claim(true);
                    self.work(job, &cancel).await;
                }
                Answer::Ok(ClaimResponse { job: None }) => {
                    self.metrics.claim(false);
                    // A server that answered at once (it does not wait) is asked again later.
                    if asked.elapsed() < Duration::from_secs(1) {
                        pause(POLL_INTERVAL, &cancel).await;
                    }
                }
                Answer::Refused(why) => {
                    return Err(format!("the server refused this worker: {why}"));
                }
                Answer::Stale => {
                    pause(POLL_INTERVAL, &cancel).await;
                }
                Answer::Retry(why) => {
                    let wait = backoff.next();
                    tracing::warn!(retry_in_ms = wait.as_millis() as u64, "cannot claim: {why}");
                    pause(wait, &cancel).await;
                }
            }
        }
        tracing::info!("remote evaluator worker stopped");
        Ok(())
    }

    async fn work(&self, c: ClaimedJob, cancel: &CancellationToken) {
        let lease = LeaseRef {
            submission_id: c.submission_id.clone(),
            lease_token: c.lease_token,
        };
        tracing::info!(submission.id = %c.submission_id, attempts = c.attempts, "job claimed");
        let beat = Duration::from_millis(u64::try_from(c.lease_ms / 3).unwrap_or(1000).max(10));
        let started = std::time::Instant::now();
        let scoring = score_job(
            &self.store,
            &self.ground_truths,
            c.job,
            self.hook.clone(),
            Duration::from_secs(c.job_timeout_s),
            &self.metrics,
        );
        tokio::pin!(scoring);
        let mut ticker = tokio::time::interval(beat);
        ticker.tick().await;
        let outcome = loop {
            tokio::select! {
                outcome = &mut scoring => {
                    self.metrics.evaluation(started.elapsed().as_secs_f64());
                    break outcome;
                }
                _ = ticker.tick() => match self.api.post::<serde_json::Value>("heartbeat", Some(&lease)).await {
                    Answer::Ok(_) => self.metrics.heartbeat("ok"),
                    Answer::Stale => {
                        self.metrics.heartbeat("stale");
                        tracing::warn!(submission.id = %lease.submission_id, "lease lost: another worker has the job");
                        return;
                    }
                    // The server is away: keep scoring, the completion decides.
                    Answer::Retry(why) | Answer::Refused(why) => {
                        self.metrics.heartbeat("failed");
                        tracing::warn!(submission.id = %lease.submission_id, "heartbeat failed: {why}");
                    }
                },
                () = cancel.cancelled() => {
                    self.give_back(&lease).await;
                    return;
                }
            }
        };
        let outcome = match outcome {
            Ok(o) => o,
            Err(e) => {
                // The files could not be fetched now: back to the queue, no attempt used.
                tracing::warn!(submission.id = %lease.submission_id, error = %e, "job given back");
                self.give_back(&lease).await;
                return;
            }
        };
        self.complete(&lease, outcome, cancel).await;
    }

    async fn give_back(&self, lease: &LeaseRef) {
        let _ = self
            .api
            .post::<serde_json::Value>("release", Some(lease))
            .await;
    }

    /// Sends the outcome until it is stored, refused, or the claim is stale.
    async fn complete(&self, lease: &LeaseRef, outcome: Outcome, cancel: &CancellationToken) {
        let body = Completion {
            submission_id: lease.submission_id.clone(),
            lease_token: lease.lease_token,
            outcome,
        };
        let mut backoff = Backoff::new();
        loop {
            match self
                .api
                .post::<serde_json::Value>("complete", Some(&body))
                .await
            {
                Answer::Ok(_) => {
                    tracing::info!(submission.id = %lease.submission_id, "job done");
                    return;
                }
                Answer::Stale => {
                    tracing::warn!(submission.id = %lease.submission_id, "outcome not stored: the lease was lost to another worker");
                    return;
                }
                Answer::Refused(why) => {
                    tracing::error!(submission.id = %lease.submission_id, "outcome refused: {why}");
                    return;
                }
                Answer::Retry(why) => {
                    let wait = backoff.next();
                    tracing::warn!(submission.id = %lease.submission_id, retry_in_ms = wait.as_millis() as u64, "outcome not stored yet: {why}");
                    if !pause(wait, cancel).await {
                        return;
                    }
                }
            }
        }
    }
}

impl From<QueueError> for io::Error {
    fn from(e: QueueError) -> Self {
        io::Error::other(ApiError::from(e).to_string())
    }
}

impl RemoteWorker {
    /// This worker's metrics (evaluations, claims, heartbeats), for `--metrics-bind`.
    pub fn metrics(&self) -> Arc<crate::metrics::Metrics> {
        self.metrics.clone()
    }
}
