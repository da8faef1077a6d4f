//! The messages of the worker API (`/api/v1/worker/...`), shared by its routes
//! (`crate::routes::worker`) and its client ([`super::remote`]).

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::{Job, Outcome};

/// A claimed job: the fencing token of the claim and what scoring it needs.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct ClaimedJob {
    pub submission_id: String,
    /// Send it back with every heartbeat and the completion: a later claim of the same job
    /// (after this lease expired) makes it stale.
    pub lease_token: i64,
    pub attempts: i64,
    /// Heartbeat well within this (a third of it, say).
    pub lease_ms: i64,
    /// The time limit of one evaluation, seconds.
    pub job_timeout_s: u64,
    pub job: Job,
}

/// The answer of `claim`: a job, or none queued.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct ClaimResponse {
    pub job: Option<ClaimedJob>,
}

/// Which claim a heartbeat, completion or release is about.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct LeaseRef {
    pub submission_id: String,
    pub lease_token: i64,
}

/// A finished evaluation.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct Completion {
    pub submission_id: String,
    pub lease_token: i64,
    pub outcome: Outcome,
}

/// The answer of heartbeat, complete and release.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct LeaseAnswer {
    /// True when the request changed the job (false: it had already been done, e.g. a
    /// repeated completion, or a release of a superseded claim).
    pub ok: bool,
}
