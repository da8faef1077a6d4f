//! The HTTP API v1 (SPEC 5). Handlers are thin: extract, call a service, convert.

pub mod accounts;
pub mod admin;
pub mod challenge;
pub mod leaderboard;
pub mod metrics;
pub mod submissions;
pub mod tracks;
pub mod worker;

use axum::extract::{DefaultBodyLimit, State};
use axum::http::StatusCode;
use axum::response::IntoResponse;
use axum::routing::{MethodFilter, MethodRouter, on};
use axum::{Json, Router};
use utoipa::ToSchema;
use utoipa::openapi::schema::{ArrayBuilder, ObjectBuilder, Schema};
use utoipa::openapi::{Ref, RefOr};

use crate::auth::accounts::{RegisterRequest, TokenRequest};
use crate::db::tokens::TokenRow;
use crate::domain::Metadata;
use crate::error::{ApiError, ErrorEnvelope};
use crate::leaderboard::LeaderboardJson;
use crate::state::AppState;
use crate::submissions::{FlagChange, SubmissionResponse};
use crate::tracks::TrackSettings;
use tracks::TrackResponse;

/// The content type of a route whose success body is a file (listed in its `also`): the
/// document then describes no JSON body for it.
pub const BINARY: &str = "application/octet-stream";

/// The content type of a route whose success body is a zip archive.
pub const ZIP: &str = "application/zip";

/// True for the content types of files ([`BINARY`], [`ZIP`]): a route that lists one in its
/// `also` answers with that file, never JSON.
pub fn is_file(content_type: &str) -> bool {
    content_type == BINARY || content_type == ZIP
}

/// Body limit of every route that does not take an upload.
pub const SMALL_BODY_LIMIT: usize = 64 * 1024;

/// The OpenAPI schemas collected while the document is built, by name.
pub type Components = Vec<(String, RefOr<Schema>)>;

/// Produces the schema of a body, registering the named schemas it refers to.
pub type SchemaFn = fn(&mut Components) -> RefOr<Schema>;

/// A named type: registered in `components`, referred to by `$ref`.
fn named<T: ToSchema>(components: &mut Components) -> RefOr<Schema> {
    T::schemas(components);
    components.push((T::name().into_owned(), T::schema()));
    RefOr::Ref(Ref::from_schema_name(T::name()))
}

/// An array of a named type.
fn list<T: ToSchema>(components: &mut Components) -> RefOr<Schema> {
    ArrayBuilder::new().items(named::<T>(components)).into()
}

/// Any JSON object (the OpenAPI document itself).
fn object(_: &mut Components) -> RefOr<Schema> {
    ObjectBuilder::new().into()
}

/// What a route takes as its body, with the body's schema.
#[derive(Debug, Clone, Copy)]
pub enum BodyKind {
    None,
    Json(SchemaFn),
    /// JSON up to the upload limit (a remote worker's results, with their reports).
    LargeJson(SchemaFn),
    Multipart(SchemaFn),
}

/// Who may call a route (the extractor its handler takes decides it; this documents it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Who {
    Anyone,
    /// Any logged-in user (API token).
    User,
    TeamMember,
    Organiser,
    /// An evaluator worker (worker token).
    Worker,
}

impl Who {
    /// As written in the document (`x-slamboard-who`).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Anyone => "anyone",
            Self::User => "user",
            Self::TeamMember => "team member",
            Self::Organiser => "organiser",
            Self::Worker => "worker",
        }
    }
}

/// One API route as documented: the same table builds the router and the OpenAPI document,
/// so neither can list a route the other lacks.
#[derive(Debug, Clone, Copy)]
pub struct RouteDoc {
    pub method: &'static str,
    pub path: &'static str,
    pub tag: &'static str,
    pub summary: &'static str,
    pub who: Who,
    pub body: BodyKind,
    /// The success status.
    pub status: u16,
    /// The success body (JSON).
    pub response: SchemaFn,
    /// Other content types of the success body (text).
    pub also: &'static [&'static str],
    /// The query parameters the handler reads (a `utoipa::IntoParams` type's).
    pub query: QueryFn,
}

/// The query parameters of a route, for the document.
pub type QueryFn = fn() -> Vec<utoipa::openapi::path::Parameter>;

/// No query parameters.
fn no_query() -> Vec<utoipa::openapi::path::Parameter> {
    Vec::new()
}

/// The query parameters of `T`.
fn query_of<T: utoipa::IntoParams>() -> Vec<utoipa::openapi::path::Parameter> {
    T::into_params(|| Some(utoipa::openapi::path::ParameterIn::Query))
}

/// One line of [`catalog`]: `METHOD "path" => handler, tag, who, body, status => response, summary`.
macro_rules! route {
    ($method:ident $path:literal => $handler:expr, $tag:literal, $who:ident, $body:expr, $status:literal => $response:expr, $summary:literal $(, also $also:expr)? $(, query $query:ty)?) => {
        (
            RouteDoc {
                method: stringify!($method),
                path: $path,
                tag: $tag,
                summary: $summary,
                who: Who::$who,
                body: $body,
                status: $status,
                response: $response,
                also: route!(@also $($also)?),
                query: route!(@query $($query)?),
            },
            on(MethodFilter::$method, $handler),
        )
    };
    (@also) => { &[] };
    (@also $also:expr) => { $also };
    (@query) => { no_query };
    (@query $query:ty) => { query_of::<$query> };
}

/// Every API route with its handler.
pub fn catalog() -> Vec<(RouteDoc, MethodRouter<AppState>)> {
    use BodyKind::{Json as J, LargeJson as LJ, Multipart as M, None as N};
    vec![
        route!(GET "/healthz" => healthz, "service", Anyone, N, 200 => named::<Health>, "Liveness: 200 while the process serves requests (it asks nothing else)"),
        route!(GET "/readyz" => readyz, "service", Anyone, N, 200 => named::<Readiness>, "Readiness: 200 when the database and the file store answer (each within 2 s), else 503 naming which failed"),
        route!(GET "/api/v1/tracks" => tracks::list, "tracks", Anyone, N, 200 => list::<TrackResponse>, "Published tracks with their sequences (all tracks for organisers)"),
        route!(POST "/api/v1/tracks" => tracks::create, "organisers", Organiser, J(named::<TrackSettings>), 201 => named::<TrackResponse>, "Create a track"),
        route!(GET "/api/v1/tracks/{track}" => tracks::show, "tracks", Anyone, N, 200 => named::<TrackResponse>, "One track with its settings and sequences"),
        route!(PATCH "/api/v1/tracks/{track}" => tracks::update, "organisers", Organiser, J(named::<TrackSettings>), 200 => named::<TrackResponse>, "Edit a track's settings"),
        route!(GET "/api/v1/tracks/{track}/leaderboard" => leaderboard::show, "tracks", Anyone, N, 200 => named::<LeaderboardJson>, "The ranked table; ?format=csv or ?format=latex (with ?rank_ub=true: the rank-bound columns)", also &["text/csv", "text/x-tex"], query leaderboard::LeaderboardQuery),
        route!(GET "/api/v1/tracks/{track}/compare" => leaderboard::compare, "tracks", Anyone, N, 200 => named::<crate::compare::CompareJson>, "2 to 5 entries of the leaderboard side by side: per sequence each one's numbers, the difference to the first, the best marked, and every pair's Wilcoxon signed-rank test (SPEC 3.9); ?entries=ID,ID (the first is the reference), ?format=csv, ?phase=", also &["text/csv"], query crate::compare::CompareQuery),
        route!(POST "/api/v1/tracks/{track}/sequences" => tracks::add_sequence, "organisers", Organiser, M(named::<GroundTruthUpload>), 201 => named::<tracks::SequenceCreated>, "Add a sequence with its ground truth"),
        route!(POST "/api/v1/tracks/{track}/submissions" => submissions::create, "submissions", TeamMember, M(named::<SubmissionUpload>), 202 => named::<submissions::StatusResponse>, "Submit trajectories (one zip or files named <sequence>.<ext>, with metadata fields); honours Idempotency-Key"),
        route!(GET "/api/v1/tracks/{track}/submissions" => admin::track_submissions, "organisers", Organiser, N, 200 => list::<admin::TrackSubmission>, "The track's submissions, newest first, 50 a page: ?q= (team, method or id), ?status=, ?page= (from 1); X-Total-Count says how many match", query crate::submissions::SubmissionSearch),
        route!(GET "/api/v1/tracks/{track}/submissions.zip" => admin::track_zip, "organisers", Organiser, N, 200 => object, "Every submission of the track in one zip: submissions.csv, results.json (full reports), files/<id>/<sequence>.<ext>", also &[ZIP]),
        route!(POST "/api/v1/tracks/{track}/rescore" => admin::rescore, "organisers", Organiser, N, 202 => named::<admin::Rescored>, "Queue every finished submission of the track again"),
        route!(POST "/api/v1/register" => accounts::register, "accounts", Anyone, J(named::<RegisterRequest>), 201 => named::<accounts::Registered>, "Register; a new team name creates the team, an existing one needs its invitation code"),
        route!(POST "/api/v1/tokens" => accounts::create_token, "accounts", Anyone, J(named::<TokenRequest>), 201 => named::<accounts::NewToken>, "Exchange a username and password for an API token (shown once)"),
        route!(GET "/api/v1/tokens" => accounts::list_tokens, "accounts", User, N, 200 => list::<TokenRow>, "The caller's API tokens (prefixes, times; never the secrets)"),
        route!(DELETE "/api/v1/tokens/{id}" => accounts::revoke_token, "accounts", User, N, 200 => named::<accounts::Revoked>, "Revoke one of the caller's tokens"),
        route!(POST "/api/v1/account/password" => accounts::change_password, "accounts", User, J(named::<crate::auth::accounts::PasswordChange>), 200 => named::<crate::auth::accounts::Ended>, "Change the caller's password (the current one is asked); every other session and token ends"),
        route!(POST "/api/v1/account/logout-everywhere" => accounts::log_out_everywhere, "accounts", User, N, 200 => named::<crate::auth::accounts::Ended>, "End every web session and revoke every API token of the caller, this one too"),
        route!(GET "/api/v1/account" => accounts::account, "accounts", User, N, 200 => named::<crate::auth::email::Account>, "The caller's account: address (verified or not), notification choices, team, whether mail is on"),
        route!(PATCH "/api/v1/account" => accounts::update_account, "accounts", User, J(named::<crate::auth::email::AccountPatch>), 200 => named::<crate::auth::email::Account>, "Change the address (a verification link is mailed to the new one; \"\" removes it) or the notification choices"),
        route!(POST "/api/v1/account/delete" => accounts::delete_account, "accounts", User, J(named::<crate::auth::email::AccountDeletion>), 200 => named::<accounts::AccountDeleted>, "Delete the caller's account (password asked): it leaves its team, its sessions and tokens end, its row is anonymised as deleted-<id>"),
        route!(POST "/api/v1/account/verify" => accounts::verify, "accounts", Anyone, J(named::<accounts::VerifyRequest>), 200 => named::<accounts::Verified>, "Confirm an address with the secret of its link (valid 24 h, once)"),
        route!(POST "/api/v1/account/password-reset" => accounts::request_reset, "accounts", Anyone, J(named::<crate::auth::email::ResetRequest>), 202 => named::<accounts::ResetRequested>, "Mail a password-reset link (valid 1 h, once) to the verified address of the account with this username or address; the same answer for any login"),
        route!(POST "/api/v1/account/password-reset/confirm" => accounts::confirm_reset, "accounts", Anyone, J(named::<crate::auth::email::ResetConfirm>), 200 => named::<crate::auth::accounts::Ended>, "Set a new password with a reset link's secret; every session and token of the account ends"),
        route!(GET "/api/v1/team" => accounts::team, "accounts", TeamMember, N, 200 => named::<crate::teamwork::TeamView>, "The caller's team: name (and a name awaiting approval), members, captain, invitation code, size limit"),
        route!(PATCH "/api/v1/team" => accounts::rename, "accounts", TeamMember, J(named::<crate::teamwork::TeamRename>), 200 => named::<crate::teamwork::TeamView>, "Captain: rename the team (waits in pending_name where organisers approve names)"),
        route!(POST "/api/v1/team/join" => accounts::join, "accounts", User, J(named::<crate::teamwork::JoinRequest>), 200 => named::<crate::teamwork::TeamView>, "Join the team of an invitation code (for a user without a team; refused when the team is full)"),
        route!(POST "/api/v1/team/leave" => accounts::leave, "accounts", TeamMember, N, 200 => named::<accounts::Left>, "Leave the team (a leaving captain's role passes to the earliest member; the team keeps its entries)"),
        route!(POST "/api/v1/team/captain" => accounts::transfer_captain, "accounts", TeamMember, J(named::<crate::teamwork::CaptainChange>), 200 => named::<crate::teamwork::TeamView>, "Captain: hand the captaincy to another member"),
        route!(DELETE "/api/v1/team/members/{username}" => accounts::remove_member, "accounts", TeamMember, N, 200 => named::<crate::teamwork::TeamView>, "Captain: remove a member (their sessions and tokens lose the team at once)"),
        route!(POST "/api/v1/team/invite" => accounts::rotate_invite, "accounts", TeamMember, N, 200 => named::<crate::teamwork::TeamView>, "Captain: replace the invitation code (the old one is refused at once)"),
        route!(GET "/api/v1/submissions" => submissions::list, "submissions", TeamMember, N, 200 => list::<submissions::SubmissionListItem>, "The caller's team's submissions"),
        route!(GET "/api/v1/submissions/{id}" => submissions::show, "submissions", TeamMember, N, 200 => named::<SubmissionResponse>, "A submission's status and per-sequence results (its team and organisers; others get 404)"),
        route!(PATCH "/api/v1/submissions/{id}" => admin::set_flags, "submissions", User, J(named::<FlagChange>), 200 => named::<admin::Flags>, "Organisers: set the hidden, baseline and flagged flags; its team: select it for the final ranking ({\"selected\": true|false})"),
        route!(PATCH "/api/v1/submissions/{id}/metadata" => submissions::edit, "submissions", User, J(named::<crate::submissions::MetadataChange>), 200 => named::<crate::domain::Metadata>, "Change the method's name, description, links or Table-2 fields: its team until the track closes, organisers at any time (audited); in the submission's edits"),
        route!(POST "/api/v1/submissions/{id}/withdrawal" => submissions::withdrawal, "submissions", TeamMember, J(named::<submissions::Withdrawal>), 200 => named::<submissions::Withdrawal>, "Its team withdraws it from the leaderboard (true) or puts it back (false), until the track closes; it still counts against the limits"),
        route!(GET "/api/v1/submissions/{id}/files.zip" => submissions::files_zip, "submissions", User, N, 200 => object, "The files its team uploaded, as <sequence>.<ext> in one zip (its team and organisers)", also &[ZIP]),
        route!(POST "/api/v1/submissions/{id}/cancel" => submissions::cancel, "submissions", TeamMember, N, 200 => named::<submissions::StatusResponse>, "Cancel a queued submission"),
        route!(GET "/api/v1/stats" => admin::stats, "organisers", Organiser, N, 200 => named::<crate::stats::Stats>, "The challenge's (or ?track='s) statistics: users, teams, submissions per day, active teams per day, failure rate, median queue wait and scoring time", query admin::StatsQuery),
        route!(GET "/api/v1/queue" => admin::queue, "organisers", Organiser, N, 200 => named::<admin::QueueResponse>, "Jobs by state and the most recent jobs", query admin::QueueQuery),
        route!(POST "/api/v1/worker-tokens" => admin::create_worker_token, "organisers", Organiser, J(named::<admin::NewWorkerToken>), 201 => named::<admin::WorkerTokenCreated>, "Create a worker token (shown once) for a remote evaluator worker"),
        route!(GET "/api/v1/worker-tokens" => admin::list_worker_tokens, "organisers", Organiser, N, 200 => list::<crate::db::worker_tokens::WorkerTokenRow>, "Every worker token (names, prefixes, times; never the secrets)"),
        route!(DELETE "/api/v1/worker-tokens/{id}" => admin::revoke_worker_token, "organisers", Organiser, N, 200 => named::<admin::WorkerTokenRevoked>, "Revoke a worker token"),
        route!(POST "/api/v1/worker/claim" => worker::claim, "workers", Worker, N, 200 => named::<crate::queue::protocol::ClaimResponse>, "Claim the next queued job of the token's tracks (job: null when none); ?wait_s= waits for one (a long poll); the worker names itself in X-Slamboard-Worker", query worker::ClaimQuery),
        route!(GET "/api/v1/workers" => admin::list_workers, "organisers", Organiser, N, 200 => list::<admin::WorkerInfo>, "Every worker heard of in the last 7 days, database or HTTP: name, kind, version, tracks, start, last contact, the job in hand, and whether it has gone quiet"),
        route!(POST "/api/v1/worker/heartbeat" => worker::heartbeat, "workers", Worker, J(named::<crate::queue::protocol::LeaseRef>), 200 => named::<crate::queue::protocol::LeaseAnswer>, "Extend the lease of a held job; 409 when the lease is stale"),
        route!(POST "/api/v1/worker/complete" => worker::complete, "workers", Worker, LJ(named::<crate::queue::protocol::Completion>), 200 => named::<crate::queue::protocol::LeaseAnswer>, "Store the outcome of a held job (once; a repeat is ok: false); 409 when the lease is stale"),
        route!(POST "/api/v1/worker/release" => worker::release, "workers", Worker, J(named::<crate::queue::protocol::LeaseRef>), 200 => named::<crate::queue::protocol::LeaseAnswer>, "Give a held job back to the queue without using up its attempt"),
        route!(GET "/api/v1/worker/files/{sha256}" => worker::file, "workers", Worker, N, 200 => object, "A file (upload or ground truth) of the job this worker holds, while it holds it", also &[BINARY]),
        route!(GET "/api/v1/challenge" => challenge::show, "challenge", Anyone, N, 200 => named::<crate::challenge::Challenge>, "The challenge: name, Markdown texts (overview, rules, evaluation, submission) and timeline"),
        route!(PATCH "/api/v1/challenge" => challenge::update, "organisers", Organiser, J(named::<crate::challenge::ChallengePatch>), 200 => named::<crate::challenge::Challenge>, "Edit the challenge's name, texts or timeline"),
        route!(GET "/api/v1/announcements" => challenge::list, "challenge", Anyone, N, 200 => list::<crate::challenge::Announcement>, "Announcements, newest first; ?track= for one track's and the challenge's", query challenge::AnnouncementQuery),
        route!(POST "/api/v1/announcements" => challenge::create, "organisers", Organiser, J(named::<crate::challenge::NewAnnouncement>), 201 => named::<crate::challenge::Announcement>, "Post an announcement (Markdown; optionally for one track)"),
        route!(DELETE "/api/v1/announcements/{id}" => challenge::delete, "organisers", Organiser, N, 200 => named::<challenge::Deleted>, "Delete an announcement"),
        route!(POST "/api/v1/tracks/{track}/accept-rules" => challenge::accept, "submissions", TeamMember, N, 200 => named::<challenge::RulesAccepted>, "Accept the track's rules for the caller's team (once; needed where the track requires it)"),
        route!(GET "/api/v1/tracks/{track}/rules-acceptances" => challenge::acceptances, "organisers", Organiser, N, 200 => list::<challenge::RulesAccepted>, "Who accepted the track's rules for which team, when"),
        route!(DELETE "/api/v1/tracks/{track}" => tracks::delete, "organisers", Organiser, N, 200 => named::<tracks::Removed>, "Delete a track that has no submissions (archive one that has: archived: true)"),
        route!(POST "/api/v1/tracks/{track}/clone" => tracks::clone, "organisers", Organiser, J(named::<tracks::CloneRequest>), 201 => named::<TrackResponse>, "A new hidden track with this one's settings and texts, without sequences"),
        route!(PATCH "/api/v1/tracks/{track}/sequences/{slug}" => tracks::edit_sequence, "organisers", Organiser, J(named::<crate::tracks::SequencePatch>), 200 => named::<tracks::SequenceResponse>, "Edit a sequence: name, category, description, position, split, retired"),
        route!(DELETE "/api/v1/tracks/{track}/sequences/{slug}" => tracks::delete_sequence, "organisers", Organiser, N, 200 => named::<tracks::Removed>, "Delete a sequence that has no results (retire one that has)"),
        route!(PUT "/api/v1/tracks/{track}/sequences/{slug}/ground-truth" => tracks::replace_ground_truth, "organisers", Organiser, M(named::<GroundTruthReplacement>), 200 => named::<tracks::GroundTruthReplaced>, "Replace a sequence's ground truth and rescore the track (earlier results stay in the history)"),
        route!(POST "/api/v1/tracks/{track}/disqualifications" => admin::disqualify, "organisers", Organiser, J(named::<crate::people::NewDisqualification>), 201 => named::<crate::db::teams::Disqualification>, "Disqualify a team on the track: its submissions are no entries; the team sees the reason"),
        route!(GET "/api/v1/tracks/{track}/disqualifications" => admin::disqualifications, "organisers", Organiser, N, 200 => list::<crate::db::teams::Disqualification>, "The teams disqualified on the track"),
        route!(DELETE "/api/v1/tracks/{track}/disqualifications/{team}" => admin::requalify, "organisers", Organiser, N, 200 => named::<tracks::Removed>, "Lift a team's disqualification"),
        route!(POST "/api/v1/submissions/{id}/retry" => admin::retry, "organisers", Organiser, N, 202 => named::<submissions::StatusResponse>, "Queue a failed submission again"),
        route!(GET "/api/v1/users" => admin::users, "organisers", Organiser, N, 200 => list::<crate::db::users::UserListRow>, "Users whose name or team contains ?q=, 50 at a time (?after= the last id)", query crate::people::PeopleQuery),
        route!(PATCH "/api/v1/users/{id}" => admin::update_user, "organisers", Organiser, J(named::<crate::people::UserPatch>), 200 => named::<crate::db::users::UserListRow>, "Disable or enable a user (sessions and tokens end at once), give or take the organiser role"),
        route!(POST "/api/v1/users/{id}/links" => accounts::make_link, "organisers", Organiser, J(named::<crate::auth::email::LinkRequest>), 201 => named::<crate::auth::email::IssuedLink>, "Make a verification or password-reset link for a user, to hand out when mail is off (shown once)"),
        route!(POST "/api/v1/teams/{id}/name" => accounts::review_rename, "organisers", Organiser, J(named::<crate::teamwork::RenameReview>), 200 => named::<accounts::TeamName>, "Apply (approve: true) or drop a team's name awaiting approval"),
        route!(GET "/api/v1/teams" => admin::teams, "organisers", Organiser, N, 200 => list::<crate::db::teams::TeamListRow>, "Teams whose name or a member's name contains ?q=, 50 at a time (?after= the last id)", query crate::people::PeopleQuery),
        route!(GET "/api/v1/audit" => admin::audit, "organisers", Organiser, N, 200 => list::<crate::audit::AuditEntry>, "The audit log of organiser actions, newest first; ?track=, ?before= (an id), ?limit= (<= 500)", query crate::audit::AuditQuery),
        route!(GET "/api/openapi.json" => openapi_json, "service", Anyone, N, 200 => object, "This document"),
    ]
}

/// The answer of `/healthz`.
#[derive(Debug, serde::Serialize, utoipa::ToSchema)]
pub struct Health {
    /// `ok`.
    pub status: String,
}

/// The answer of `/readyz`.
#[derive(Debug, serde::Serialize, utoipa::ToSchema)]
pub struct Readiness {
    /// `ok`, or `unavailable` (with 503).
    pub status: String,
    /// `ok`, or what failed (`no answer within 2 s`, the error).
    pub database: String,
    /// `ok`, or what failed.
    pub store: String,
}

/// How long `/readyz` waits for each of the database and the store.
pub const READY_WAIT: std::time::Duration = std::time::Duration::from_secs(2);

/// The multipart form of a submission (documentation only: the handler streams the parts).
#[derive(Debug, utoipa::ToSchema)]
#[expect(
    dead_code,
    reason = "describes a multipart form in the OpenAPI document"
)]
pub struct SubmissionUpload {
    /// One `.zip` of `<sequence>.<ext>` files, or one or more such files.
    #[schema(value_type = Vec<String>, format = Binary)]
    file: Vec<String>,
    #[serde(flatten)]
    metadata: Metadata,
}

/// The multipart form of a ground-truth upload (documentation only).
#[derive(Debug, utoipa::ToSchema)]
#[expect(
    dead_code,
    reason = "describes a multipart form in the OpenAPI document"
)]
pub struct GroundTruthUpload {
    /// Also the expected file stem of submissions.
    slug: String,
    name: Option<String>,
    category: Option<String>,
    description: Option<String>,
    /// `auto` (default), `tum`, `euroc` or `kitti`.
    format: Option<String>,
    /// The ground-truth trajectory.
    #[schema(value_type = String, format = Binary)]
    file: String,
    /// KITTI only: its `times.txt`.
    #[schema(value_type = Option<String>, format = Binary)]
    times: Option<String>,
}

/// The multipart form of a ground-truth replacement (documentation only).
#[derive(Debug, utoipa::ToSchema)]
#[expect(
    dead_code,
    reason = "describes a multipart form in the OpenAPI document"
)]
pub struct GroundTruthReplacement {
    /// `auto` (default), `tum`, `euroc` or `kitti`.
    format: Option<String>,
    /// The new ground-truth trajectory.
    #[schema(value_type = String, format = Binary)]
    file: String,
    /// KITTI only: its `times.txt`.
    #[schema(value_type = Option<String>, format = Binary)]
    times: Option<String>,
}

/// Every API route, each with the body limit of its kind (uploads: the configured limit;
/// everything else: [`SMALL_BODY_LIMIT`]).
pub fn api(state: &AppState) -> Router<AppState> {
    let upload_limit = usize::try_from(state.config.upload_limit()).unwrap_or(usize::MAX);
    catalog()
        .into_iter()
        .fold(Router::new(), |router, (d, handler)| {
            let limit = if matches!(d.body, BodyKind::Multipart(_) | BodyKind::LargeJson(_)) {
                upload_limit
            } else {
                SMALL_BODY_LIMIT
            };
            router.route(d.path, handler.layer(DefaultBodyLimit::max(limit)))
        })
}

fn to_json(schema: &RefOr<Schema>) -> serde_json::Value {
    // A schema is plain data: it always serialises (the completeness test would see a null).
    serde_json::to_value(schema).unwrap_or(serde_json::Value::Null)
}

/// The OpenAPI 3.1 document of [`catalog`], with the request and response schemas derived
/// from the handlers' own types.
pub fn openapi() -> serde_json::Value {
    document().0
}

/// The names that two different schemas were given (two types called `Deleted`, say): the
/// document keeps one of them, so each name must belong to one type (a test checks).
pub fn schema_name_clashes() -> Vec<String> {
    let mut seen: std::collections::BTreeMap<String, serde_json::Value> =
        std::collections::BTreeMap::new();
    let mut clashes = Vec::new();
    for (name, schema) in document().1 {
        let schema = to_json(&schema);
        match seen.get(&name) {
            Some(other) if *other != schema => clashes.push(name),
            Some(_) => {}
            None => {
                seen.insert(name, schema);
            }
        }
    }
    clashes.dedup();
    clashes
}

/// The document and every named schema as it was met.
fn document() -> (serde_json::Value, Components) {
    let mut components: Components = Vec::new();
    let error_ref = to_json(&named::<ErrorEnvelope>(&mut components));
    let error = serde_json::json!({"description": "error", "content": {"application/json": {"schema": error_ref}}});
    let mut paths = serde_json::Map::new();
    for (d, _) in catalog() {
        let mut params: Vec<serde_json::Value> = d
            .path
            .split('/')
            .filter_map(|seg| seg.strip_prefix('{').and_then(|s| s.strip_suffix('}')))
            .map(|name| serde_json::json!({"name": name, "in": "path", "required": true, "schema": {"type": "string"}}))
            .collect();
        params.extend(
            (d.query)()
                .iter()
                .map(|p| serde_json::to_value(p).unwrap_or(serde_json::Value::Null)),
        );
        let mut content = serde_json::Map::new();
        if d.also.iter().any(|t| is_file(t)) {
            // A file, never JSON.
            for file in d.also {
                content.insert(
                    (*file).into(),
                    serde_json::json!({"schema": {"type": "string", "format": "binary"}}),
                );
            }
        } else {
            content.insert(
                "application/json".into(),
                serde_json::json!({"schema": to_json(&(d.response)(&mut components))}),
            );
            for other in d.also {
                content.insert(
                    (*other).into(),
                    serde_json::json!({"schema": {"type": "string"}}),
                );
            }
        }
        let mut op = serde_json::json!({
            "summary": d.summary,
            "tags": [d.tag],
            "operationId": format!("{}_{}", d.method.to_lowercase(), d.path.trim_start_matches('/').replace(['/', '{', '}', '.'], "_")),
            "parameters": params,
            "x-slamboard-who": d.who.as_str(),
            "responses": {d.status.to_string(): {"description": "success", "content": content}, "default": error},
        });
        if d.who != Who::Anyone {
            op["security"] = serde_json::json!([{"bearer": []}]);
        }
        let body = match d.body {
            BodyKind::Json(f) | BodyKind::LargeJson(f) => Some(("application/json", f)),
            BodyKind::Multipart(f) => Some(("multipart/form-data", f)),
            BodyKind::None => None,
        };
        if let Some((media, f)) = body {
            op["requestBody"] = serde_json::json!({"required": true, "content": {media: {"schema": to_json(&f(&mut components))}}});
        }
        let entry = paths
            .entry(d.path.to_owned())
            .or_insert_with(|| serde_json::json!({}));
        entry[d.method.to_lowercase()] = op;
    }
    let schemas: std::collections::BTreeMap<String, serde_json::Value> = components
        .iter()
        .map(|(name, schema)| (name.clone(), to_json(schema)))
        .collect();
    let doc = serde_json::json!({
        "openapi": "3.1.0",
        "info": {"title": "slamboard API", "version": env!("CARGO_PKG_VERSION"), "description": "SLAM benchmark challenges: tracks, hidden ground truth, submissions, ranked leaderboards. Errors are {\"error\": {\"code\", \"message\"}}."},
        "paths": paths,
        "components": {
            "securitySchemes": {"bearer": {"type": "http", "scheme": "bearer", "description": "An API token from POST /api/v1/tokens"}},
            "schemas": schemas,
        },
    });
    (doc, components)
}

async fn openapi_json() -> Json<serde_json::Value> {
    Json(openapi())
}

/// Liveness (SPEC 5's `/healthz`): answered by the process alone, so that a balancer's or
/// Docker's check never waits on the database (readiness is [`readyz`]). The SPEC's "when the
/// database answers" moved to `/readyz`, which orchestrators ask before sending traffic.
async fn healthz() -> Json<Health> {
    Json(Health {
        status: "ok".to_owned(),
    })
}

/// Readiness: the database and the store asked at once, each for at most [`READY_WAIT`].
async fn readyz(State(state): State<AppState>) -> impl IntoResponse {
    let bounded = |what: &'static str, ok: bool, timed_out: bool, error: String| {
        if timed_out {
            format!("no answer within {} s", READY_WAIT.as_secs())
        } else if ok {
            "ok".to_owned()
        } else {
            tracing::warn!(check = what, error = %error, "not ready");
            error
        }
    };
    let (db, store) = tokio::join!(
        tokio::time::timeout(READY_WAIT, state.db.ping()),
        tokio::time::timeout(READY_WAIT, state.store.check()),
    );
    let database = match db {
        Ok(true) => bounded("database", true, false, String::new()),
        Ok(false) => bounded("database", false, false, "unavailable".into()),
        Err(_) => bounded("database", false, true, String::new()),
    };
    let store = match store {
        Ok(Ok(())) => bounded("store", true, false, String::new()),
        Ok(Err(e)) => bounded("store", false, false, e.to_string()),
        Err(_) => bounded("store", false, true, String::new()),
    };
    let ready = database == "ok" && store == "ok";
    let code = if ready {
        StatusCode::OK
    } else {
        StatusCode::SERVICE_UNAVAILABLE
    };
    let status = if ready { "ok" } else { "unavailable" }.to_owned();
    let mut response = (
        code,
        Json(Readiness {
            status,
            database,
            store,
        }),
    )
        .into_response();
    if !ready {
        response.headers_mut().insert(
            axum::http::header::RETRY_AFTER,
            axum::http::HeaderValue::from_static("1"),
        );
    }
    response
}

/// The JSON 404 of unknown API routes.
pub async fn not_found() -> ApiError {
    ApiError::NotFound("no such route".into())
}

/// Parses the query string into `T`; a malformed one (`?limit=ten`, `?state=nope`) is a 400
/// in the error envelope, not axum's plain-text rejection.
#[derive(Debug)]
pub struct QueryParams<T>(pub T);

impl<T: serde::de::DeserializeOwned, S: Send + Sync> axum::extract::FromRequestParts<S>
    for QueryParams<T>
{
    type Rejection = ApiError;

    async fn from_request_parts(
        parts: &mut axum::http::request::Parts,
        state: &S,
    ) -> Result<Self, ApiError> {
        axum::extract::Query::<T>::from_request_parts(parts, state)
            .await
            .map(|axum::extract::Query(v)| Self(v))
            .map_err(|rejection| ApiError::BadRequest(rejection.body_text()))
    }
}

/// Parses the path's parameters into `T`; one that does not parse (`/api/v1/tokens/abc` where
/// an id is a number) is a 400 in the error envelope, not axum's plain-text rejection.
#[derive(Debug)]
pub struct PathParams<T>(pub T);

impl<T: serde::de::DeserializeOwned + Send, S: Send + Sync> axum::extract::FromRequestParts<S>
    for PathParams<T>
{
    type Rejection = ApiError;

    async fn from_request_parts(
        parts: &mut axum::http::request::Parts,
        state: &S,
    ) -> Result<Self, ApiError> {
        axum::extract::Path::<T>::from_request_parts(parts, state)
            .await
            .map(|axum::extract::Path(v)| Self(v))
            .map_err(|rejection| ApiError::BadRequest(rejection.body_text()))
    }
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
