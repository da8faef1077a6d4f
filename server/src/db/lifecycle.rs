//! The lifecycle of a submission and its queue job: one function per transition (queued,
//! running, done or failed, cancelled, queued again), each writing both rows. Call them inside
//! one write transaction.
//!
//! Every transition is conditional on the state it was decided from (SCALEOUT 2.4): the job
//! row is updated first, with the expected state (and, for a claimed job, the fencing token)
//! in its `WHERE`, and the submission row follows only when that update took effect. A
//! transition whose condition no longer holds writes nothing and returns `false`, so two
//! workers, a worker and an organiser, or a worker and the reaper can never both win.

use sqlx::AssertSqlSafe;

use crate::db::Tx;

use crate::domain::SubmissionStatus;

/// A claimed job: the submission and the fencing token of this claim.
#[derive(Debug, Clone, PartialEq, Eq, sqlx::FromRow)]
pub struct Claim {
    pub submission_id: String,
    pub lease_token: i64,
    pub attempts: i64,
}

/// A running job whose lease has expired, as the reaper read it.
#[derive(Debug, Clone, PartialEq, Eq, sqlx::FromRow)]
pub struct Expired {
    pub submission_id: String,
    pub lease_token: i64,
    pub attempts: i64,
}

/// How a claimed evaluation ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Final<'a> {
    /// Scored (some sequences may have failed).
    Done { evaluator_version: &'a str },
    /// The whole submission failed, with a message for its team.
    Failed {
        error: &'a str,
        evaluator_version: Option<&'a str>,
    },
}

async fn set_submission(
    tx: &mut Tx,
    id: &str,
    status: SubmissionStatus,
    error: Option<&str>,
    finished_at: Option<i64>,
    evaluator_version: Option<&str>,
) -> Result<(), sqlx::Error> {
    dual!(&mut *tx, sqlx::query("UPDATE submissions SET status = $1, error = $2, finished_at = $3, evaluator_version = COALESCE($4, evaluator_version) WHERE id = $5")
        .bind(status)
        .bind(error)
        .bind(finished_at)
        .bind(evaluator_version)
        .bind(id), execute)?;
    Ok(())
}

/// The submission's half of a transition, written only when the job's half (`job`) took
/// effect; returns whether it did. A job queued again wakes the workers (PostgreSQL).
async fn follow(
    tx: &mut Tx,
    job: u64,
    id: &str,
    status: SubmissionStatus,
    error: Option<&str>,
    finished_at: Option<i64>,
    evaluator_version: Option<&str>,
) -> Result<bool, sqlx::Error> {
    if job != 1 {
        return Ok(false);
    }
    set_submission(tx, id, status, error, finished_at, evaluator_version).await?;
    if status == SubmissionStatus::Queued {
        crate::db::notify_jobs(tx).await?;
    }
    Ok(true)
}

/// Queued: the job of a submission just inserted (in `queued`).
///
/// # Errors
/// Database errors (a second job for one submission is one).
pub async fn queue_new(tx: &mut Tx, submission_id: &str, now: i64) -> Result<(), sqlx::Error> {
    dual!(&mut *tx, sqlx::query(
        "INSERT INTO jobs (submission_id, state, attempts, enqueued_at) VALUES ($1, 'queued', 0, $2)",
    )
    .bind(submission_id)
    .bind(now), execute)?;
    crate::db::notify_jobs(tx).await
}

/// Queued again for a rescore, with fresh attempts: only a job that has ended `done` or
/// `failed` (a queued, running or cancelled one is left alone).
///
/// # Errors
/// Database errors.
pub async fn requeue_scored(
    tx: &mut Tx,
    submission_id: &str,
    now: i64,
) -> Result<bool, sqlx::Error> {
    let r = dual!(&mut *tx, sqlx::query(
        "UPDATE jobs SET state = 'queued', attempts = 0, lease_expires_at = NULL, worker = NULL, last_error = NULL, \
         enqueued_at = $1, started_at = NULL, finished_at = NULL WHERE submission_id = $2 AND state IN ('done', 'failed')",
    )
    .bind(now)
    .bind(submission_id), execute)?;
    follow(
        tx,
        r,
        submission_id,
        SubmissionStatus::Queued,
        None,
        None,
        None,
    )
    .await
}

/// [`requeue_scored`] for every scored submission of a track, in two statements and a
/// chunked third rather than three per submission (a rescore of a 100,000-submission track
/// was 300,000 statements in one transaction): the jobs that ended `done` or `failed` are
/// queued again, then the submissions whose job was. Returns how many.
///
/// # Errors
/// Database errors.
pub async fn requeue_track_scored(
    tx: &mut Tx,
    track_id: i64,
    now: i64,
) -> Result<usize, sqlx::Error> {
    let ids: Vec<String> = dual!(&mut *tx, sqlx::query_scalar(
        "UPDATE jobs SET state = 'queued', attempts = 0, lease_expires_at = NULL, worker = NULL, last_error = NULL, \
         enqueued_at = $1, started_at = NULL, finished_at = NULL WHERE state IN ('done', 'failed') \
         AND submission_id IN (SELECT id FROM submissions WHERE track_id = $2 AND status IN ('done', 'failed')) \
         RETURNING submission_id",
    )
    .bind(now)
    .bind(track_id), fetch_all)?;
    for chunk in ids.chunks(crate::db::IN_CHUNK) {
        let sql = format!(
            "UPDATE submissions SET status = 'queued', error = NULL, finished_at = NULL WHERE id IN ({})",
            crate::db::placeholders(chunk.len())
        );
        dual!(
            &mut *tx,
            {
                let mut q = sqlx::query(AssertSqlSafe(sql.clone()));
                for id in chunk {
                    q = q.bind(id);
                }
                q
            },
            execute
        )?;
    }
    if !ids.is_empty() {
        crate::db::notify_jobs(tx).await?;
    }
    Ok(ids.len())
}

/// Claims the oldest queued job. SQLite has one writer at a time, so the subquery's row is
/// still queued when the update runs.
const CLAIM: &str = "UPDATE jobs SET state = 'running', attempts = attempts + 1, lease_token = lease_token + 1, lease_expires_at = $1, \
     worker = $2, started_at = $3 \
     WHERE state = 'queued' AND submission_id = (SELECT j.submission_id FROM jobs j WHERE j.state = 'queued' \
       AND ($4 = '' OR EXISTS (SELECT 1 FROM submissions s JOIN tracks t ON t.id = s.track_id \
         WHERE s.id = j.submission_id AND instr($4, ',' || t.slug || ',') > 0)) \
     ORDER BY j.enqueued_at, j.rowid LIMIT 1) \
     RETURNING submission_id, lease_token, attempts";

/// [`CLAIM`] for PostgreSQL: the subquery locks the row it picks and skips rows that other
/// claimers hold, so concurrent workers never pick one job twice (without it, 8 workers on
/// 500 jobs claimed 486 of them twice or more: SCALEOUT 2.4).
const CLAIM_PG: &str = "UPDATE jobs SET state = 'running', attempts = attempts + 1, lease_token = lease_token + 1, lease_expires_at = $1, \
     worker = $2, started_at = $3 \
     WHERE state = 'queued' AND submission_id = (SELECT j.submission_id FROM jobs j WHERE j.state = 'queued' \
       AND ($4 = '' OR EXISTS (SELECT 1 FROM submissions s JOIN tracks t ON t.id = s.track_id \
         WHERE s.id = j.submission_id AND strpos($4, ',' || t.slug || ',') > 0)) \
     ORDER BY j.enqueued_at, j.rowid LIMIT 1 FOR UPDATE OF j SKIP LOCKED) \
     RETURNING submission_id, lease_token, attempts";

/// Whether a job of `tracks` (every track when empty) is queued: a read, for a waiting
/// claimer to look before it claims.
///
/// # Errors
/// Database errors.
pub async fn queued_exists(db: &crate::db::Db, tracks: &[String]) -> Result<bool, sqlx::Error> {
    let filter = track_filter(tracks);
    let n: i64 = dual!(db, pg => sqlx::query_scalar(if pg {
        "SELECT COUNT(*) FROM (SELECT 1 FROM jobs j WHERE j.state = 'queued' AND ($1 = '' OR EXISTS (SELECT 1 FROM submissions s JOIN tracks t ON t.id = s.track_id WHERE s.id = j.submission_id AND strpos($1, ',' || t.slug || ',') > 0)) LIMIT 1) q"
    } else {
        "SELECT COUNT(*) FROM (SELECT 1 FROM jobs j WHERE j.state = 'queued' AND ($1 = '' OR EXISTS (SELECT 1 FROM submissions s JOIN tracks t ON t.id = s.track_id WHERE s.id = j.submission_id AND instr($1, ',' || t.slug || ',') > 0)) LIMIT 1) q"
    })
    .bind(&filter), fetch_one)?;
    Ok(n > 0)
}

/// The tracks a claimer takes jobs of, as the claim statements read them: `,a,b,` for the
/// slugs `a` and `b`, `''` for every track.
pub fn track_filter(tracks: &[String]) -> String {
    if tracks.is_empty() {
        String::new()
    } else {
        format!(",{},", tracks.join(","))
    }
}

/// Running: claims the oldest queued job of `tracks` (every track when empty; one more
/// attempt, a new fencing token, a lease until `now + lease_ms`) and marks its submission
/// running.
///
/// # Errors
/// Database errors.
pub async fn claim_next(
    tx: &mut Tx,
    worker: &str,
    tracks: &[String],
    now: i64,
    lease_ms: i64,
) -> Result<Option<Claim>, sqlx::Error> {
    let filter = track_filter(tracks);
    let claim: Option<Claim> = dual!(&mut *tx, pg => sqlx::query_as(if pg { CLAIM_PG } else { CLAIM })
        .bind(now + lease_ms)
        .bind(worker)
        .bind(now)
        .bind(&filter), fetch_optional)?;
    if let Some(c) = &claim {
        dual!(
            &mut *tx,
            sqlx::query("UPDATE submissions SET status = 'running', started_at = $1 WHERE id = $2")
                .bind(now)
                .bind(&c.submission_id),
            execute
        )?;
    }
    Ok(claim)
}

/// Done or failed, for the holder of `claim`: the fenced update is the first statement, so a
/// worker whose lease was lost (and re-claimed by another) writes nothing and gets `false`.
/// The caller stores the results in the same transaction only after `true`.
///
/// # Errors
/// Database errors.
pub async fn finish_claimed(
    tx: &mut Tx,
    claim: &Claim,
    outcome: Final<'_>,
    now: i64,
) -> Result<bool, sqlx::Error> {
    let (status, error, version) = match outcome {
        Final::Done { evaluator_version } => {
            (SubmissionStatus::Done, None, Some(evaluator_version))
        }
        Final::Failed {
            error,
            evaluator_version,
        } => (SubmissionStatus::Failed, Some(error), evaluator_version),
    };
    let r = dual!(&mut *tx, sqlx::query(
        "UPDATE jobs SET state = $1, last_error = $2, finished_at = $3, lease_expires_at = NULL \
         WHERE submission_id = $4 AND lease_token = $5 AND state = 'running'",
    )
    .bind(status)
    .bind(error)
    .bind(now)
    .bind(&claim.submission_id)
    .bind(claim.lease_token), execute)?;
    follow(
        tx,
        r,
        &claim.submission_id,
        status,
        error,
        Some(now),
        version,
    )
    .await
}

/// Running jobs whose lease expired before `now`.
///
/// # Errors
/// Database errors.
pub async fn expired(tx: &mut Tx, now: i64) -> Result<Vec<Expired>, sqlx::Error> {
    dual!(&mut *tx, sqlx::query_as(
        "SELECT submission_id, lease_token, attempts FROM jobs WHERE state = 'running' AND lease_expires_at < $1",
    )
    .bind(now), fetch_all)
}

/// The condition shared by the reaper's two transitions: still running, still under the
/// claim the reaper read (`$1` submission, `$2` token), and still expired (`$3` now).
macro_rules! still_expired {
    () => {
        "submission_id = $1 AND lease_token = $2 AND state = 'running' AND lease_expires_at < $3"
    };
}

/// Queued again after a lost worker (keeping the attempt count), if `job` is still expired
/// under the same claim.
///
/// # Errors
/// Database errors.
pub async fn requeue_expired(tx: &mut Tx, job: &Expired, now: i64) -> Result<bool, sqlx::Error> {
    let sql = concat!(
        "UPDATE jobs SET state = 'queued', lease_expires_at = NULL, worker = NULL, ",
        "last_error = 'the worker stopped answering; the job was queued again' WHERE ",
        still_expired!()
    );
    let r = dual!(
        &mut *tx,
        sqlx::query(sql)
            .bind(&job.submission_id)
            .bind(job.lease_token)
            .bind(now),
        execute
    )?;
    follow(
        tx,
        r,
        &job.submission_id,
        SubmissionStatus::Queued,
        None,
        None,
        None,
    )
    .await
}

/// Failed after its last attempt was lost, if `job` is still expired under the same claim.
///
/// # Errors
/// Database errors.
pub async fn fail_expired(
    tx: &mut Tx,
    job: &Expired,
    error: &str,
    now: i64,
) -> Result<bool, sqlx::Error> {
    let sql = concat!(
        "UPDATE jobs SET state = 'failed', last_error = $4, finished_at = $3, lease_expires_at = NULL WHERE ",
        still_expired!()
    );
    let r = dual!(
        &mut *tx,
        sqlx::query(sql)
            .bind(&job.submission_id)
            .bind(job.lease_token)
            .bind(now)
            .bind(error),
        execute
    )?;
    follow(
        tx,
        r,
        &job.submission_id,
        SubmissionStatus::Failed,
        Some(error),
        Some(now),
        None,
    )
    .await
}

/// Queued again at a clean shutdown, without using up the attempt, if `claim` still holds
/// the job; a worker whose lease was taken over leaves the job and its submission alone.
///
/// # Errors
/// Database errors.
pub async fn release(tx: &mut Tx, claim: &Claim) -> Result<bool, sqlx::Error> {
    let r = dual!(&mut *tx, sqlx::query(
        "UPDATE jobs SET state = 'queued', attempts = attempts - 1, lease_expires_at = NULL, worker = NULL \
         WHERE submission_id = $1 AND lease_token = $2 AND state = 'running'",
    )
    .bind(&claim.submission_id)
    .bind(claim.lease_token), execute)?;
    follow(
        tx,
        r,
        &claim.submission_id,
        SubmissionStatus::Queued,
        None,
        None,
        None,
    )
    .await
}

/// Cancelled, if the job is still queued (a claimed one runs to its end).
///
/// # Errors
/// Database errors.
pub async fn cancel(tx: &mut Tx, submission_id: &str, now: i64) -> Result<bool, sqlx::Error> {
    let r = dual!(&mut *tx, sqlx::query(
        "UPDATE jobs SET state = 'cancelled', finished_at = $1, lease_expires_at = NULL WHERE submission_id = $2 AND state = 'queued'",
    )
    .bind(now)
    .bind(submission_id), execute)?;
    follow(
        tx,
        r,
        submission_id,
        SubmissionStatus::Cancelled,
        None,
        Some(now),
        None,
    )
    .await
}
