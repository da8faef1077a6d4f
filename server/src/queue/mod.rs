//! The evaluator worker and the rules of the durable queue (SPEC 8).
//!
//! A job is claimed with a lease (`lease_s`) that a heartbeat renews every third of it. A
//! worker that dies stops renewing; the next claim pass re-queues the job once the lease has
//! expired, and after [`MAX_ATTEMPTS`] claims it ends `failed`. Every claim increments a
//! fencing token, and a completion is accepted only with the current token, so a worker that
//! lost its lease cannot overwrite a newer result. An evaluator panic or a job over its time
//! limit fails that job with a message; the worker carries on with the next.

pub mod protocol;
pub mod remote;
pub mod scoring;

use std::sync::Arc;
use std::time::Duration;

use tokio_util::sync::CancellationToken;

use crate::db::jobs;
use crate::db::lifecycle::{self, Claim, Final};
use crate::db::results::{self, NewResult, ScoringRow};
use crate::db::sequences::SequenceRow;
use crate::db::submissions::FileRow;
use crate::db::{sequences, submissions, tracks};
use crate::domain::ResultStatus;
use crate::error::ApiError;
use crate::ground_truths::GroundTruths;
use crate::state::AppState;
use crate::store::{Kind, Store};

/// Claims after which a job that keeps losing its worker ends `failed`.
pub const MAX_ATTEMPTS: i64 = 3;
/// How often an idle worker looks for work when nothing wakes it.
pub const POLL_INTERVAL: Duration = Duration::from_secs(2);

/// Why a completion was refused.
#[derive(Debug, thiserror::Error)]
pub enum QueueError {
    #[error("the lease of job {0} was lost: another worker has it now")]
    StaleLease(String),
    #[error(transparent)]
    Api(#[from] ApiError),
}

impl From<QueueError> for ApiError {
    /// A lost lease is a 409 (the worker API's "stale lease").
    fn from(e: QueueError) -> Self {
        match e {
            QueueError::Api(e) => e,
            QueueError::StaleLease(_) => Self::Conflict(format!("stale lease: {e}")),
        }
    }
}

impl From<sqlx::Error> for QueueError {
    /// Through [`ApiError`]'s mapping, so a busy or unwritable database is `Unavailable`.
    fn from(e: sqlx::Error) -> Self {
        Self::Api(ApiError::from(e))
    }
}

/// What an evaluation ended with (`{"scored": [...]}` or `{"failed": "..."}` in the worker
/// API).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum Outcome {
    /// Per-sequence results (some may be `failed`).
    Scored(Vec<NewResult>),
    /// The whole job failed (panic, timeout, missing data).
    Failed(String),
}

/// The robustness mode that the results were computed in, read from their reports (`None`
/// when no report carries robustness).
fn scored_mode(results: &[NewResult]) -> Option<slamboard_evaluator::RobustnessMode> {
    #[derive(serde::Deserialize)]
    struct Probe {
        robustness: Option<ProbeMode>,
    }
    #[derive(serde::Deserialize)]
    struct ProbeMode {
        #[serde(default)]
        mode: slamboard_evaluator::RobustnessMode,
    }
    results
        .iter()
        .filter_map(|r| r.report.as_deref())
        .filter_map(|r| serde_json::from_str::<Probe>(r).ok())
        .find_map(|p| p.robustness.map(|m| m.mode))
}

/// Test hook: a function run inside the evaluation thread before scoring (to inject panics
/// and delays); `None` in production.
pub type EvalHook = Arc<dyn Fn(&str) + Send + Sync>;

/// The fault-injection hook of the crash tests: `SLAMBOARD_TEST_EVAL_DELAY_MS=N` makes every
/// evaluation sleep N ms first (so a test can kill a process mid-job). Unset in production.
pub fn hook_from_env() -> Option<EvalHook> {
    let ms: u64 = std::env::var("SLAMBOARD_TEST_EVAL_DELAY_MS")
        .ok()?
        .parse()
        .ok()?;
    tracing::warn!(delay_ms = ms, "test hook: every evaluation is delayed");
    Some(Arc::new(move |_: &str| {
        std::thread::sleep(Duration::from_millis(ms))
    }))
}

/// Longest long poll of a claim ([`Worker::claim_waiting`]).
pub const MAX_CLAIM_WAIT: Duration = Duration::from_secs(25);
/// How often a long poll looks for a job queued on another replica (this one's uploads wake
/// it at once).
const CLAIM_POLL: Duration = Duration::from_millis(400);

/// An evaluator worker.
#[derive(Clone)]
pub struct Worker {
    state: AppState,
    name: String,
    hook: Option<EvalHook>,
    /// The tracks it takes jobs of (every track when empty).
    tracks: Vec<String>,
    /// How the registry lists it: `database`, or `http` for the worker API's claims made on
    /// a remote worker's behalf.
    kind: &'static str,
    /// When it started (ms; `None`: an HTTP worker that did not say) and its version.
    started_at: Option<i64>,
    version: String,
    /// What it last told the registry, and when (ms): an unchanged report is written again
    /// only after [`Worker::report_every`], so that an idle worker's polls do not write (each
    /// commit would also count as a change of data for the cached tables).
    reported: Arc<std::sync::Mutex<Option<LastReport>>>,
}

/// The job a worker last reported to the registry, and when (ms).
type LastReport = (Option<String>, i64);

impl std::fmt::Debug for Worker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Worker")
            .field("name", &self.name)
            .finish_non_exhaustive()
    }
}

impl Worker {
    /// A worker called `name` on `state`.
    pub fn new(state: AppState, name: impl Into<String>) -> Self {
        let started_at = Some(state.now());
        Self {
            state,
            name: name.into(),
            hook: hook_from_env(),
            tracks: Vec::new(),
            kind: "database",
            started_at,
            version: env!("CARGO_PKG_VERSION").to_owned(),
            reported: Arc::default(),
        }
    }

    /// How often an unchanged report is written: a quarter of the lease, at most 10 s, so
    /// that a live worker is never shown quiet (after half a lease).
    fn report_every(&self) -> i64 {
        (self.lease_ms() / 4).min(10_000)
    }

    /// The worker takes jobs of these tracks only (slugs; every track when empty).
    pub fn with_tracks(mut self, tracks: Vec<String>) -> Self {
        self.tracks = tracks;
        self
    }

    /// The worker API's stand-in for a remote worker: listed as `http`, with the start and
    /// version it said (if it did).
    pub fn for_http(mut self, started_at: Option<i64>, version: String) -> Self {
        self.kind = "http";
        self.started_at = started_at;
        self.version = version;
        self
    }

    /// Tells the registry that this worker is alive and holds `job`. A registry that cannot
    /// be written is logged, never a reason to drop a job.
    async fn report(&self, job: Option<&str>) {
        let now = self.state.now();
        {
            let mut last = self
                .reported
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            if let Some((held, at)) = last.as_ref()
                && held.as_deref() == job
                && now - at < self.report_every()
            {
                return;
            }
            *last = Some((job.map(str::to_owned), now));
        }
        let tracks = self.tracks.join(",");
        let contact = crate::db::workers::Contact {
            name: &self.name,
            kind: self.kind,
            version: &self.version,
            tracks: &tracks,
            started_at: self.started_at,
            now,
            job,
        };
        if let Err(e) = crate::db::workers::touch(&self.state.db, contact).await {
            tracing::debug!(error = %e, worker = %self.name, "cannot update the worker registry");
        }
    }

    /// Installs a test hook.
    pub fn with_hook(mut self, hook: EvalHook) -> Self {
        self.hook = Some(hook);
        self
    }

    /// The time leases are measured on: the database's clock when several machines may
    /// share it (PostgreSQL with the real clock), else the app's (an injected one in tests).
    pub async fn queue_now(&self) -> Result<i64, QueueError> {
        if self.state.db.engine() == crate::db::Engine::Postgres && self.state.clock.is_system() {
            Ok(self.state.db.now_ms().await?)
        } else {
            Ok(self.state.now())
        }
    }

    pub fn lease_ms(&self) -> i64 {
        i64::try_from(self.state.config.lease_s.saturating_mul(1000)).unwrap_or(i64::MAX / 4)
    }

    /// Re-queues jobs whose lease expired, and fails those out of attempts. Each change is
    /// conditional on the claim the reaper read, so a job that its worker renewed or finished
    /// meanwhile, or that another reaper handled, is left alone.
    ///
    /// # Errors
    /// Database errors.
    pub async fn reap(&self) -> Result<(), QueueError> {
        let now = self.queue_now().await?;
        let mut tx = self.state.db.begin_queue().await?;
        let expired = lifecycle::expired(&mut tx, now).await?;
        let mut requeued = false;
        for job in &expired {
            let id = &job.submission_id;
            if job.attempts >= MAX_ATTEMPTS {
                let msg = format!(
                    "evaluation did not finish in {MAX_ATTEMPTS} attempts: the worker stopped answering each time"
                );
                if lifecycle::fail_expired(&mut tx, job, &msg, now).await? {
                    self.state.metrics.failure("worker_lost");
                    tracing::warn!(submission.id = %id, "job failed after {MAX_ATTEMPTS} attempts");
                }
            } else if lifecycle::requeue_expired(&mut tx, job, now).await? {
                tracing::warn!(submission.id = %id, attempts = job.attempts, "lease expired; job queued again");
                requeued = true;
            }
        }
        if requeued {
            crate::db::notify_jobs(&mut tx).await?;
        }
        tx.commit().await?;
        if requeued {
            self.state.jobs_ready.notify_one();
        }
        if !expired.is_empty() {
            self.state.boards_changed().await;
        }
        Ok(())
    }

    /// Claims the next job, if any, and marks its submission running.
    ///
    /// # Errors
    /// Database errors.
    pub async fn claim(&self) -> Result<Option<Claim>, QueueError> {
        self.reap().await?;
        let now = self.queue_now().await?;
        let mut tx = self.state.db.begin_queue().await?;
        let claim =
            lifecycle::claim_next(&mut tx, &self.name, &self.tracks, now, self.lease_ms()).await?;
        tx.commit().await?;
        self.report(claim.as_ref().map(|c| c.submission_id.as_str()))
            .await;
        self.state.metrics.claim(claim.is_some());
        Ok(claim)
    }

    /// Claims the next job like [`Worker::claim`], waiting up to `wait` (at most a third of
    /// the lease and [`MAX_CLAIM_WAIT`]) for one when none is queued: a long poll, woken by an
    /// upload on this process or finding a job queued on another replica every
    /// [`CLAIM_POLL`], reading the queue cheaply and claiming only when one of this worker's
    /// tracks waits.
    ///
    /// # Errors
    /// Database errors.
    pub async fn claim_waiting(&self, wait: Duration) -> Result<Option<Claim>, QueueError> {
        let lease = Duration::from_millis(u64::try_from(self.lease_ms()).unwrap_or(0));
        let deadline = tokio::time::Instant::now() + wait.min(MAX_CLAIM_WAIT).min(lease / 3);
        let mut next = self.claim().await?;
        while next.is_none() && tokio::time::Instant::now() < deadline {
            tokio::select! {
                () = self.state.jobs_ready.notified() => {}
                () = tokio::time::sleep(CLAIM_POLL) => {}
                () = tokio::time::sleep_until(deadline) => {}
            }
            if lifecycle::queued_exists(&self.state.db, &self.tracks).await? {
                next = self.claim().await?;
            }
        }
        Ok(next)
    }

    /// Extends the lease of `claim`; false when it is no longer the job's current claim.
    ///
    /// # Errors
    /// Database errors.
    pub async fn heartbeat(&self, claim: &Claim) -> Result<bool, QueueError> {
        let now = self.queue_now().await?;
        let held = jobs::heartbeat(&self.state.db, claim, now, self.lease_ms()).await?;
        self.report(held.then_some(claim.submission_id.as_str()))
            .await;
        self.state
            .metrics
            .heartbeat(if held { "ok" } else { "stale" });
        Ok(held)
    }

    /// Gives the job of `claim` back to the queue without using up its attempt (a worker
    /// that stops); false when the claim had been superseded.
    ///
    /// # Errors
    /// Database errors.
    pub async fn release(&self, claim: &Claim) -> Result<bool, QueueError> {
        let mut tx = self.state.db.begin_queue().await?;
        let released = lifecycle::release(&mut tx, claim).await?;
        tx.commit().await?;
        self.report(None).await;
        Ok(released)
    }

    /// What scoring a claimed job needs, read from the database.
    ///
    /// # Errors
    /// Database errors; 404 when the submission or its track is gone.
    pub async fn job(&self, claim: &Claim) -> Result<Job, QueueError> {
        let pool = &self.state.db;
        let sub = submissions::by_id(pool, &claim.submission_id)
            .await?
            .ok_or_else(|| ApiError::not_found("submission"))?;
        let track = tracks::by_id(pool, sub.track_id)
            .await?
            .ok_or_else(|| ApiError::not_found("track"))?;
        Ok(Job {
            sequences: sequences::of_track(pool, track.id).await?,
            files: submissions::files(pool, &sub.id).await?,
            params: track.params(),
            min_coverage: track.min_coverage,
            submission_id: sub.id,
        })
    }

    /// Scores a claimed job on a blocking thread with the time limit.
    pub async fn evaluate(&self, claim: &Claim) -> Result<Outcome, QueueError> {
        let job = self.job(claim).await?;
        score_job(
            &self.state.store,
            &self.state.ground_truths,
            job,
            self.hook.clone(),
            Duration::from_secs(self.state.config.job_timeout_s),
            &self.state.metrics,
        )
        .await
    }

    /// Stores an outcome if `claim` is still the job's current claim: the fenced transition
    /// comes first, then the scoring and its results, in one transaction.
    ///
    /// # Errors
    /// [`QueueError::StaleLease`] when another claim has superseded this one.
    pub async fn complete(&self, claim: &Claim, outcome: &Outcome) -> Result<(), QueueError> {
        let now = self.state.now();
        let id = &claim.submission_id;
        let version = slamboard_evaluator::EVALUATOR_VERSION;
        let all_failed = |results: &[NewResult]| {
            !results.is_empty() && results.iter().all(|r| r.status == ResultStatus::Failed)
        };
        let (fin, results): (Final<'_>, &[NewResult]) = match outcome {
            Outcome::Scored(results) if all_failed(results) => (
                Final::Failed {
                    error: "every sequence failed to evaluate; see the per-sequence errors",
                    evaluator_version: Some(version),
                },
                results,
            ),
            Outcome::Scored(results) => (
                Final::Done {
                    evaluator_version: version,
                },
                results,
            ),
            Outcome::Failed(msg) => (
                Final::Failed {
                    error: msg,
                    evaluator_version: Some(version),
                },
                &[],
            ),
        };
        let mut tx = self.state.db.begin_queue().await?;
        if !lifecycle::finish_claimed(&mut tx, claim, fin, now).await? {
            return Err(QueueError::StaleLease(id.clone()));
        }
        let sub = submissions::by_id(&mut tx, id)
            .await?
            .ok_or_else(|| ApiError::not_found("submission"))?;
        let track = tracks::by_id(&mut tx, sub.track_id)
            .await?
            .ok_or_else(|| ApiError::not_found("track"))?;
        let scoring = ScoringRow {
            id: 0,
            status: match fin {
                Final::Done { .. } => ResultStatus::Done,
                Final::Failed { .. } => ResultStatus::Failed,
            },
            error: match fin {
                Final::Done { .. } => None,
                Final::Failed { error, .. } => Some(error.to_owned()),
            },
            params: serde_json::to_string(&track.params()).map_err(ApiError::internal)?,
            evaluator_version: version.to_owned(),
            created_at: now,
            robustness_mode: scored_mode(results).unwrap_or(track.robustness_mode),
        };
        results::record_scoring(&mut tx, id, &scoring, results).await?;
        // Scored under a mode the track has since left (it changed during the evaluation):
        // kept in the history and queued again at once, so that modes never meet in a table.
        if scoring.robustness_mode != track.robustness_mode {
            lifecycle::requeue_scored(&mut tx, id, now).await?;
        }
        // What the team's mail and the public metrics tell is what the team is told: before
        // the reveal, the outcome of the public sequences alone.
        let all_seqs = crate::db::sequences::of_track(&mut tx, track.id).await?;
        let shown = track.visible_sequences(&all_seqs, false, now);
        let raw = match fin {
            Final::Done { .. } => crate::domain::SubmissionStatus::Done,
            Final::Failed { .. } => crate::domain::SubmissionStatus::Failed,
        };
        let told = crate::submissions::public_status_of(
            raw,
            results.iter().map(|r| (r.sequence_id, r.status)),
            &shown,
        );
        if scoring.robustness_mode == track.robustness_mode {
            let failed = told == crate::domain::SubmissionStatus::Failed;
            crate::notify::scored(&self.state, &mut tx, &sub, &track, failed).await?;
        }
        tx.commit().await?;
        self.report(None).await;
        self.state.mail_ready.notify_one();
        let public_failures = results.iter().filter(|r| {
            r.status == ResultStatus::Failed && shown.iter().any(|q| q.id == r.sequence_id)
        });
        for _ in public_failures {
            self.state.metrics.failure("sequence");
        }
        self.state.boards_changed().await;
        Ok(())
    }

    /// As [`Worker::complete`], but while the database cannot be written (disk full or
    /// read-only, or busy past its timeout) the outcome is kept and stored again every 0.25
    /// to 5 s, so a full disk costs neither the evaluation nor one of the job's attempts.
    /// Ends at success, a lost lease (another worker has claimed the job since), any other
    /// error, or `cancel` (the lease then expires and the job is claimed again).
    async fn complete_patiently(
        &self,
        claim: &Claim,
        outcome: &Outcome,
        cancel: &CancellationToken,
    ) -> Result<(), QueueError> {
        let mut wait = Duration::from_millis(250);
        loop {
            match self.complete(claim, outcome).await {
                Err(QueueError::Api(why)) if why.is_unavailable() => {
                    tracing::warn!(submission.id = %claim.submission_id, retry_in_ms = wait.as_millis() as u64, "result not stored yet: {why}");
                    tokio::select! {
                        () = tokio::time::sleep(wait) => {}
                        () = cancel.cancelled() => return Err(why.into()),
                    }
                    wait = (wait * 2).min(Duration::from_secs(5));
                }
                done => return done,
            }
        }
    }

    /// Processes one job: claim, evaluate (renewing the lease), complete. Returns the
    /// submission id, or `None` when the queue is empty.
    ///
    /// # Errors
    /// Database errors, or a lost lease.
    pub async fn process_next(&self) -> Result<Option<String>, QueueError> {
        self.process_next_until(&CancellationToken::new()).await
    }

    /// As [`Worker::process_next`], giving the job back (attempt not counted) when `cancel`
    /// fires mid-evaluation, so that shutdown leaves no job `running`.
    ///
    /// # Errors
    /// Database errors, or a lost lease.
    pub async fn process_next_until(
        &self,
        cancel: &CancellationToken,
    ) -> Result<Option<String>, QueueError> {
        let asked = std::time::Instant::now();
        let Some(claim) = self.claim().await? else {
            return Ok(None);
        };
        let started = std::time::Instant::now();
        let lease_ms = self.lease_ms();
        let lease = Duration::from_millis(u64::try_from(lease_ms).unwrap_or(0));
        // Until when the lease surely holds, measured from before the request that gave or
        // renewed it (so never later than the database's own end of it).
        let mut held_until = asked + lease;
        let beat = Duration::from_millis(u64::try_from(lease_ms / 3).unwrap_or(1000).max(10));
        let work = self.evaluate(&claim);
        tokio::pin!(work);
        let mut ticker = tokio::time::interval(beat);
        ticker.tick().await;
        let outcome = loop {
            tokio::select! {
                outcome = &mut work => match outcome {
                    Ok(outcome) => break outcome,
                    // The database or the store is out of reach before scoring began: give the
                    // job back without using up an attempt, and try again after the poll.
                    Err(QueueError::Api(why)) if why.is_unavailable() => {
                        let mut tx = self.state.db.begin_queue().await?;
                        lifecycle::release(&mut tx, &claim).await?;
                        tx.commit().await?;
                        return Err(QueueError::Api(why));
                    }
                    Err(e) => return Err(e),
                },
                _ = ticker.tick() => {
                    // A heartbeat that fails (the database busy or out of reach) does not drop
                    // the evaluation while the lease may still hold: the next tick tries again,
                    // and only at the lease's end does the worker give up.
                    let beat_at = std::time::Instant::now();
                    let renewed = async {
                        let now = self.queue_now().await?;
                        Ok::<_, QueueError>(jobs::heartbeat(&self.state.db, &claim, now, lease_ms).await?)
                    }
                    .await;
                    match renewed {
                        Ok(true) => held_until = beat_at + lease,
                        Ok(false) => {
                            return Err(QueueError::StaleLease(claim.submission_id.clone()));
                        }
                        Err(e) if std::time::Instant::now() < held_until => {
                            tracing::warn!(submission.id = %claim.submission_id, error = %e, "heartbeat failed; scoring on while the lease holds");
                        }
                        Err(e) => return Err(e),
                    }
                }
                () = cancel.cancelled() => {
                    let mut tx = self.state.db.begin_queue().await?;
                    let released = lifecycle::release(&mut tx, &claim).await?;
                    tx.commit().await?;
                    if released {
                        tracing::info!(submission.id = %claim.submission_id, "shutting down: job given back to the queue");
                    } else {
                        tracing::info!(submission.id = %claim.submission_id, "shutting down: the job's lease had passed to another worker");
                    }
                    return Ok(None);
                }
            }
        };
        self.complete_patiently(&claim, &outcome, cancel).await?;
        self.state
            .metrics
            .evaluation(started.elapsed().as_secs_f64());
        tracing::info!(submission.id = %claim.submission_id, eval.duration_ms = started.elapsed().as_millis() as u64, "job done");
        Ok(Some(claim.submission_id.clone()))
    }

    /// Runs until `cancel`: processes jobs, sleeps when there are none (woken by new work or
    /// after [`POLL_INTERVAL`]).
    pub async fn run(self, cancel: CancellationToken) {
        tracing::info!(worker = %self.name, "evaluator worker started");
        let listener = self.state.spawn_listener(&cancel);
        while !cancel.is_cancelled() {
            match self.process_next_until(&cancel).await {
                Ok(Some(_)) => continue,
                Ok(None) => {}
                Err(e) => tracing::error!(error = %e, "queue error"),
            }
            tokio::select! {
                () = self.state.jobs_ready.notified() => {}
                () = tokio::time::sleep(POLL_INTERVAL) => {}
                () = cancel.cancelled() => {}
            }
        }
        if let Some(l) = listener {
            let _ = l.await;
        }
        tracing::info!(worker = %self.name, "evaluator worker stopped");
    }
}

/// What a worker needs to score one job: the submission's files and its track's sequences
/// and settings. The worker API sends it to remote workers with their claim.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct Job {
    pub submission_id: String,
    pub sequences: Vec<SequenceRow>,
    pub files: Vec<FileRow>,
    /// The track's evaluation parameters (SPEC 3).
    #[schema(value_type = Object)]
    pub params: slamboard_evaluator::Params,
    pub min_coverage: f64,
}

/// How often the server looks for leases that ended ([`reap_until`]).
pub const REAP_INTERVAL: Duration = Duration::from_secs(2);

/// The server's reaper: every [`REAP_INTERVAL`] until `cancel`, jobs whose lease ended go back
/// to the queue (or fail, out of attempts), so that a dead worker's job is queued again within
/// seconds of its lease's end even when no other worker claims meanwhile (claims reap too).
/// Every replica runs one; each change is conditional on the claim it read, so they never
/// clash.
pub async fn reap_until(state: AppState, cancel: CancellationToken) {
    let reaper = Worker::new(state, "reaper".to_owned());
    loop {
        tokio::select! {
            () = tokio::time::sleep(REAP_INTERVAL) => {
                if let Err(e) = reaper.reap().await {
                    tracing::debug!(error = %e, "reaper: cannot look for ended leases now");
                }
            }
            () = cancel.cancelled() => return,
        }
    }
}

/// A worker's name when it is given none: `<hostname>-<pid>`, so that workers on several
/// machines, or in containers (where every process is PID 1), tell themselves apart.
pub fn default_worker_name() -> String {
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .map(|h| h.trim().to_owned())
        .filter(|h| !h.is_empty())
        .or_else(|| std::env::var("HOSTNAME").ok().filter(|h| !h.is_empty()))
        .unwrap_or_else(|| "localhost".to_owned());
    format!("{host}-{}", std::process::id())
}

/// Scores `job` (its files fetched into `store`'s reach first) on a blocking thread, within
/// `limit`; a panic or the time limit is a failed outcome. The in-process worker, the
/// `slamboard worker` command and remote workers all score through here.
///
/// # Errors
/// `Unavailable` when the files cannot be fetched now (the job should be given back).
pub async fn score_job(
    store: &Store,
    ground_truths: &Arc<GroundTruths>,
    job: Job,
    hook: Option<EvalHook>,
    limit: Duration,
    metrics: &crate::metrics::Metrics,
) -> Result<Outcome, QueueError> {
    let Job {
        submission_id: id,
        sequences: seqs,
        files,
        params,
        min_coverage,
    } = job;
    let mut needed: Vec<(Kind, &str)> = seqs
        .iter()
        .flat_map(crate::ground_truths::files_of)
        .collect();
    needed.extend(files.iter().map(|f| (Kind::Upload, f.sha256.as_str())));
    if let Err(e) = store.ensure(&needed).await {
        tracing::error!(submission.id = %id, error = %e, "cannot fetch the job's files");
        return match e.kind() {
            // A file that is gone or corrupt does not come back by waiting.
            std::io::ErrorKind::NotFound | std::io::ErrorKind::InvalidData => Ok(Outcome::Failed(
                "a stored file of this submission or track cannot be read; the organisers have been told".into(),
            )),
            _ => Err(QueueError::Api(ApiError::Unavailable(format!("cannot fetch the job's files: {e}")))),
        };
    }
    let (store, gts) = (store.clone(), Arc::clone(ground_truths));
    let hook_id = id.clone();
    let task = tokio::task::spawn_blocking(move || {
        if let Some(hook) = hook {
            hook(&hook_id);
        }
        scoring::score(&store, &gts, &seqs, &files, &params, min_coverage)
    });
    Ok(match tokio::time::timeout(limit, task).await {
        Ok(Ok(results)) => Outcome::Scored(results),
        Ok(Err(join)) if join.is_panic() => {
            let payload = join.into_panic();
            let msg = payload
                .downcast_ref::<&str>()
                .map(|s| (*s).to_owned())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown".to_owned());
            tracing::error!(submission.id = %id, panic = %msg, "evaluator panicked");
            metrics.failure("panic");
            Outcome::Failed(
                "the evaluator crashed on this submission; the organisers have been told".into(),
            )
        }
        Ok(Err(join)) => Outcome::Failed(format!("evaluation was interrupted: {join}")),
        Err(_) => {
            metrics.failure("timeout");
            Outcome::Failed(format!(
                "evaluation exceeded the time limit of {} s",
                limit.as_secs()
            ))
        }
    })
}
