//! Submissions, below the HTTP layer: accepting one (SPEC 5, 8: window, quota and
//! idempotency checks, then the files, the submission and its queue entry committed together
//! before the 202), describing one to a caller (with the SPEC 7 rounding), who may see it,
//! cancelling, rescoring a track and the organiser flags. The API (`routes::submissions`,
//! `routes::admin`), the pages, the demo and the CLI call these.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::audit::{self, Action, Actor};
use crate::auth::{TeamMember, random_id};
use crate::clock::{rfc3339, utc_day_start};
use crate::db::lifecycle;
use crate::db::results::{self, ResultRow};
use crate::db::sequences::{self, SequenceRow};
use crate::db::submissions::{self, Metadata, SubmissionRow};
use crate::db::tracks::{self, TrackRow};
use crate::domain::{ResultStatus, SubmissionStatus};
use crate::error::{ApiError, ApiResult};
use crate::leaderboard::shown;
use crate::ranking;
use crate::state::AppState;
use crate::store::Kind;
use crate::tracks::visible_track;
use crate::upload::multipart::Form;
use crate::upload::{self, AcceptedFile, ExpectedSequence};

/// Whether a new submission is a team's entry or an organiser's baseline (SPEC 3.7: shown,
/// marked, ranked like any other).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    Entry,
    Baseline,
}

/// Refuses a submission to an archived track or outside the track's open window (409); after
/// the close a `post_challenge` track still accepts them (marked `post_challenge`).
///
/// # Errors
/// [`ApiError::Conflict`] naming the window.
pub fn check_window(track: &TrackRow, now: i64) -> ApiResult<()> {
    if track.archived {
        return Err(ApiError::Conflict(format!(
            "track '{}' is archived: it takes no new submissions",
            track.slug
        )));
    }
    if let Some(opens) = track.opens_at
        && now < opens
    {
        return Err(ApiError::Conflict(format!(
            "track '{}' opens at {}",
            track.slug,
            rfc3339(opens)
        )));
    }
    if let Some(closes) = track.closes_at
        && now >= closes
        && !track.post_challenge
    {
        return Err(ApiError::Conflict(format!(
            "track '{}' closed at {}",
            track.slug,
            rfc3339(closes)
        )));
    }
    Ok(())
}

/// Refuses a submission over the track's daily (UTC) or total limit (429). Cancelled
/// submissions never count; failed ones count on `aggregate` tracks only.
///
/// # Errors
/// [`ApiError::TooManyRequests`], with `Retry-After` until the next UTC midnight for the
/// daily limit.
pub async fn check_quota(
    ex: impl Into<crate::db::Ex<'_>>,
    track: &TrackRow,
    team_id: i64,
    now: i64,
) -> ApiResult<()> {
    let day_start = utc_day_start(now);
    // On `aggregate` tracks a failed submission costs an attempt too: its failure says
    // something about the hidden ground truth (SECURITY.md).
    let failed_count = !track.full_diagnostics();
    let (today, total) =
        submissions::quota_use(ex, team_id, track.id, day_start, failed_count).await?;
    if let Some(limit) = track.total_limit
        && total >= limit
    {
        return Err(ApiError::TooManyRequests {
            message: format!(
                "your team has used all {limit} submissions of track '{}'",
                track.slug
            ),
            retry_after_s: None,
        });
    }
    if let Some(limit) = track.daily_limit
        && today >= limit
    {
        let next = day_start + 86_400_000;
        return Err(ApiError::TooManyRequests {
            message: format!(
                "your team has used its {limit} submissions of today (UTC) on track '{}'; the next one is possible at {}",
                track.slug,
                rfc3339(next)
            ),
            retry_after_s: Some(u64::try_from((next - now).div_euclid(1000)).unwrap_or(0) + 1),
        });
    }
    Ok(())
}

/// The submission a team already made with this `Idempotency-Key`, if any.
///
/// # Errors
/// Database errors.
pub async fn existing(
    state: &AppState,
    team_id: i64,
    key: Option<&str>,
) -> ApiResult<Option<SubmissionRow>> {
    match key {
        Some(k) => Ok(submissions::by_idempotency_key(&state.db, team_id, k).await?),
        None => Ok(None),
    }
}

/// Stores validated files and creates the queued submission, all or nothing; returns its id.
///
/// # Errors
/// 409 / 429 when the window or quota no longer allow it (checked again inside the
/// transaction), database and storage errors.
pub async fn create(
    state: &AppState,
    who: &TeamMember,
    track: &TrackRow,
    metadata: &Metadata,
    files: Vec<AcceptedFile>,
    idempotency_key: Option<&str>,
    role: Role,
) -> ApiResult<String> {
    // Files first: content-addressed, so a file stored for a transaction that then fails is
    // harmless, while a committed submission always finds its files.
    let mut stored = Vec::with_capacity(files.len());
    for f in files {
        let sha = f.upload.sha256.clone();
        state
            .store
            .persist(Kind::Upload, f.upload)
            .await
            .map_err(crate::error::storage_error)?;
        stored.push((f.sequence_id, f.file_name, f.format, sha));
    }
    let now = state.now();
    let id = random_id();
    let (id_ref, stored_ref) = (&id, &stored);
    let committed = crate::error::retry_contention(move || async move {
        let (id, stored) = (id_ref, stored_ref);
        let mut tx = state.db.begin_write().await?;
        if let Some(key) = idempotency_key
            && let Some(prev) = submissions::by_idempotency_key(&mut tx, who.team.id, key).await?
        {
            return Ok(Some(prev.id));
        }
        check_window(track, now)?;
        check_quota(&mut tx, track, who.team.id, now).await?;
        let inserted = submissions::insert(
            &mut tx,
            id,
            track.id,
            who.team.id,
            who.user.id,
            metadata,
            role == Role::Baseline,
            track.closes_at.is_some_and(|c| now >= c),
            idempotency_key,
            now,
        )
        .await;
        match (inserted, idempotency_key) {
            (Err(sqlx::Error::Database(e)), Some(key)) if e.is_unique_violation() => {
                // The same key committed by a request that ran at the same moment (on
                // PostgreSQL, another replica): that one is the submission.
                tx.rollback().await?;
                return submissions::by_idempotency_key(&state.db, who.team.id, key)
                    .await?
                    .map(|prev| Some(prev.id))
                    .ok_or(ApiError::Contention);
            }
            (inserted, _) => inserted?,
        }
        for (sequence_id, name, format, sha) in stored {
            submissions::insert_file(&mut tx, id, *sequence_id, name, *format, sha).await?;
        }
        lifecycle::queue_new(&mut tx, id, now).await?;
        tx.commit().await?;
        Ok(None)
    })
    .await?;
    if let Some(prev) = committed {
        return Ok(prev);
    }
    state.jobs_ready.notify_one();
    tracing::info!(submission.id = %id, track = %track.slug, team = %who.team.name, files = stored.len(), "submission queued");
    Ok(id)
}

/// The expected sequences of a track, for validation.
///
/// # Errors
/// Database errors.
pub async fn expected(state: &AppState, track_id: i64) -> ApiResult<Vec<ExpectedSequence>> {
    Ok(sequences::of_track(&state.db, track_id)
        .await?
        .into_iter()
        .map(|s| ExpectedSequence {
            id: s.id,
            slug: s.slug,
            gt_poses: usize::try_from(s.poses).ok(),
        })
        .collect())
}

/// The checks of an upload that need no body, run before the body is read (SPEC 7: cheap
/// checks first): the track, the team's upload rate, the open window and the quota. Returns
/// the track.
///
/// # Errors
/// 404 track, 429 too many uploads or over the quota, 409 outside the window, 403 rules not
/// accepted.
pub async fn admit(state: &AppState, who: &TeamMember, slug: &str) -> ApiResult<TrackRow> {
    let track = visible_track(state, slug, who.user.is_organiser).await?;
    state
        .limiter
        .check(crate::ratelimit::UPLOAD, &format!("team {}", who.team.id))
        .await?;
    check_window(&track, state.now())?;
    crate::challenge::check_rules(state, who, &track).await?;
    check_quota(&state.db, &track, who.team.id, state.now()).await?;
    Ok(track)
}

/// Validates and queues a submission from a parsed form, for a track that [`admit`] let in;
/// returns its id. The window and quota are checked again when it is stored.
///
/// # Errors
/// 422 bad files (all problems listed), 409 / 429 when the window or quota no longer allow it.
pub async fn submit_form(
    state: &AppState,
    who: &TeamMember,
    track: &TrackRow,
    mut form: Form,
    key: Option<&str>,
) -> ApiResult<String> {
    // A repeated `Idempotency-Key` is answered by the route before the body is read, and by
    // `create` inside its transaction (for two uploads with one key at once).
    let metadata = Metadata::from_fields(|name| form.text(name), &who.team.name);
    crate::names::check_link("paper_url", &metadata.paper_url)?;
    crate::names::check_link("code_url", &metadata.code_url)?;
    let files = form.take_files("file");
    let expected = expected(state, track.id).await?;
    let (store, limit, rules) = (
        state.store.clone(),
        state.config.unzip_limit(),
        upload::FileRules::from(&track.params()),
    );
    let accepted = tokio::task::spawn_blocking(move || {
        let files = upload::expand(&store, files, limit)?;
        upload::validate_submission(&expected, files, rules)
    })
    .await
    .map_err(ApiError::internal)??;
    create(state, who, track, &metadata, accepted, key, Role::Entry).await
}

/// What became of one sequence of a submission.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, utoipa::ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum SequenceStatus {
    Done,
    Failed,
    /// The submission had no file for it.
    Missing,
}

impl From<ResultStatus> for SequenceStatus {
    fn from(s: ResultStatus) -> Self {
        match s {
            ResultStatus::Done => Self::Done,
            ResultStatus::Failed => Self::Failed,
        }
    }
}

/// The track-level headline numbers of a submission (SPEC 5 `summary`).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, utoipa::ToSchema)]
pub struct Headline {
    /// Mean ATE over the present sequences, metres; `null` when none is present.
    pub ate: Option<f64>,
    pub r_p: f64,
    pub r_r: f64,
}

/// One earlier or current scoring of a submission (organisers only).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, utoipa::ToSchema)]
pub struct ScoringView {
    pub status: ResultStatus,
    pub error: Option<String>,
    pub evaluator_version: String,
    /// The track's metric parameters it was scored with.
    #[schema(value_type = Object)]
    pub params: serde_json::Value,
    pub scored_at: String,
    /// True for the scoring whose results are shown.
    pub current: bool,
    pub sequences: BTreeMap<String, SequenceResult>,
}

/// One sequence of a submission.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, utoipa::ToSchema)]
pub struct SequenceResult {
    pub status: SequenceStatus,
    pub error: Option<String>,
    pub ate: Option<f64>,
    pub r_p: Option<f64>,
    pub r_r: Option<f64>,
    /// The full `slamboard eval --json` report: organisers and `full` tracks only.
    #[schema(value_type = Option<Object>)]
    pub report: Option<serde_json::Value>,
}

/// A submission (SPEC 5).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, utoipa::ToSchema)]
pub struct SubmissionResponse {
    pub id: String,
    pub track: String,
    pub team: String,
    pub status: SubmissionStatus,
    pub error: Option<String>,
    pub created_at: String,
    pub finished_at: Option<String>,
    pub complete: Option<bool>,
    pub summary: Option<Headline>,
    pub sequences: BTreeMap<String, SequenceResult>,
    pub metadata: Metadata,
    pub hidden: bool,
    pub baseline: bool,
    pub flagged: bool,
    pub evaluator_version: Option<String>,
    /// Selected by its team for the final ranking (tracks whose counted entry is `selected`).
    pub selected: bool,
    /// Made after the track's close: shown apart, never ranked in the official table.
    pub post_challenge: bool,
    /// Withdrawn from the leaderboard by its own team (absent unless it was; the team may put
    /// it back on its page).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub withdrawn: bool,
    /// Where it stands on the track's leaderboard.
    pub standing: Standing,
    /// Why its team is disqualified on the track (its submissions are no entries there).
    pub disqualified: Option<String>,
    /// Every scoring, newest first: organisers only (absent for teams).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub history: Option<Vec<ScoringView>>,
    /// Its changes after the upload (description, withdrawal), oldest first: its team's and
    /// organisers'.
    #[serde(default)]
    pub edits: Vec<SubmissionEdit>,
}

/// What became of a submission on its track's leaderboard, for a reader who may see that
/// leaderboard (all `false` / `null` otherwise): whether it is its team's counted entry
/// (SPEC 3.7) and the row's rank, or which submission of the team counts instead. A hidden
/// submission is never counted (`hidden` says why).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, utoipa::ToSchema)]
pub struct Standing {
    pub counted: bool,
    /// The rank of the team's row, when this submission is the counted one.
    pub rank: Option<usize>,
    /// The team's counted submission on this track, when it is another one.
    pub counted_submission: Option<String>,
}

/// A team's row on `track` as `(rank, counted submission)`, when the reader may see the
/// leaderboard and the team has an entry.
///
/// # Errors
/// Database errors.
pub async fn team_row(
    state: &AppState,
    track: &TrackRow,
    team_id: i64,
    organiser: bool,
) -> ApiResult<Option<(usize, String)>> {
    if !crate::leaderboard::shows_leaderboard(track, organiser) {
        return Ok(None);
    }
    let phase = track.default_phase(state.now());
    let board = crate::leaderboard::rows(state, track, phase, organiser).await?;
    Ok(board
        .rows
        .iter()
        .find(|r| r.submission.team_id == team_id)
        .map(|r| (r.rank, r.submission.id.clone())))
}

fn standing(sub: &SubmissionRow, row: Option<&(usize, String)>) -> Standing {
    match row {
        Some((rank, id)) if *id == sub.id => Standing {
            counted: true,
            rank: Some(*rank),
            counted_submission: None,
        },
        Some((_, id)) => Standing {
            counted: false,
            rank: None,
            counted_submission: Some(id.clone()),
        },
        None => Standing::default(),
    }
}

/// One submission in the team's list (API and page): its headline numbers at the reader's
/// precision and where it stands.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct SubmissionListItem {
    pub id: String,
    pub track: String,
    pub method: String,
    pub status: SubmissionStatus,
    pub created_at: String,
    pub finished_at: Option<String>,
    pub complete: Option<bool>,
    pub summary: Option<Headline>,
    /// Withdrawn from the leaderboard by its team (absent unless it was).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub withdrawn: bool,
    pub hidden: bool,
    pub flagged: bool,
    pub selected: bool,
    pub post_challenge: bool,
    pub standing: Standing,
}

/// A team's submissions, newest first, with their scores and standings (one leaderboard
/// ranking per track, not per submission).
///
/// # Errors
/// Database errors.
pub async fn team_list(
    state: &AppState,
    team_id: i64,
    organiser: bool,
) -> ApiResult<Vec<SubmissionListItem>> {
    let subs = submissions::of_team(&state.db, team_id).await?;
    let mut rows: std::collections::HashMap<i64, Option<(usize, String)>> = Default::default();
    let mut out = Vec::with_capacity(subs.len());
    for sub in &subs {
        let row = match rows.entry(sub.track_id) {
            std::collections::hash_map::Entry::Occupied(e) => e.get().clone(),
            std::collections::hash_map::Entry::Vacant(e) => {
                let track = tracks::by_id(&state.db, sub.track_id)
                    .await?
                    .ok_or_else(|| ApiError::not_found("track"))?;
                e.insert(team_row(state, &track, team_id, organiser).await?)
                    .clone()
            }
        };
        let view = describe_as(state, sub, organiser, Some(row)).await?;
        out.push(SubmissionListItem {
            id: view.id,
            track: view.track,
            method: view.metadata.method,
            status: view.status,
            created_at: view.created_at,
            finished_at: view.finished_at,
            complete: view.complete,
            summary: view.summary,
            withdrawn: view.withdrawn,
            hidden: view.hidden,
            flagged: view.flagged,
            selected: view.selected,
            post_challenge: view.post_challenge,
            standing: view.standing,
        });
    }
    Ok(out)
}

/// The per-sequence view of `results` for every sequence of the track; `round` applies the
/// caller's precision and `full` says whether reports (when loaded) and the full failure
/// messages are included.
fn sequence_results(
    seqs: &[SequenceRow],
    res: &[ResultRow],
    round: &impl Fn(f64) -> f64,
    full: bool,
) -> BTreeMap<String, SequenceResult> {
    seqs.iter()
        .map(|q| {
            let entry = match res.iter().find(|x| x.sequence_id == q.id) {
                Some(x) => SequenceResult {
                    status: x.status.into(),
                    error: x.error_for(full).map(str::to_owned),
                    ate: x.ate.map(round),
                    r_p: x.r_p.map(round),
                    r_r: x.r_r.map(round),
                    report: if full {
                        x.report
                            .as_deref()
                            .and_then(|j| serde_json::from_str(j).ok())
                    } else {
                        None
                    },
                },
                None => SequenceResult {
                    status: SequenceStatus::Missing,
                    error: None,
                    ate: None,
                    r_p: None,
                    r_r: None,
                    report: None,
                },
            };
            (q.slug.clone(), entry)
        })
        .collect()
}

/// Every scoring of a submission with its per-sequence headline numbers, newest first.
async fn history(
    state: &AppState,
    sub: &SubmissionRow,
    seqs: &[SequenceRow],
) -> ApiResult<Vec<ScoringView>> {
    let scorings = results::scorings_of(&state.db, &sub.id).await?;
    let all = results::history_of(&state.db, &sub.id).await?;
    let mut out = Vec::with_capacity(scorings.len());
    for (i, g) in scorings.into_iter().enumerate() {
        let res: Vec<ResultRow> = all
            .iter()
            .filter(|h| h.scoring_id == g.id)
            .map(|h| h.result.clone())
            .collect();
        out.push(ScoringView {
            status: g.status,
            error: g.error,
            evaluator_version: g.evaluator_version,
            params: serde_json::from_str(&g.params).map_err(ApiError::internal)?,
            scored_at: rfc3339(g.created_at),
            current: i == 0,
            sequences: sequence_results(seqs, &res, &|v| v, true),
        });
    }
    Ok(out)
}

/// Builds a submission's response for a caller: organisers and `full` tracks get reports
/// and full precision, organisers also the history of scorings; teams on `aggregate`
/// tracks get the headline numbers rounded (SPEC 7).
///
/// # Errors
/// Database errors.
pub async fn describe(
    state: &AppState,
    sub: &SubmissionRow,
    organiser: bool,
) -> ApiResult<SubmissionResponse> {
    describe_as(state, sub, organiser, None).await
}

/// [`describe`], with the team's row on the track when the caller already has it (`None`:
/// looked up here, for a finished submission).
async fn describe_as(
    state: &AppState,
    sub: &SubmissionRow,
    organiser: bool,
    team_row_known: Option<Option<(usize, String)>>,
) -> ApiResult<SubmissionResponse> {
    let track = tracks::by_id(&state.db, sub.track_id)
        .await?
        .ok_or_else(|| ApiError::not_found("track"))?;
    let all_seqs = sequences::of_track(&state.db, track.id).await?;
    // Before the reveal a team sees its results on the public sequences only; what became of
    // a private one (scored, failed, its numbers) stays hidden, also in the status.
    let seqs = track.visible_sequences(&all_seqs, organiser, state.now());
    let withheld = seqs.len() < all_seqs.len();
    let all_res = results::of_submission(&state.db, &sub.id).await?;
    let shown_status = if withheld {
        public_status(sub.status, &all_res, &seqs)
    } else {
        sub.status
    };
    let error = if withheld && sub.status.is_scored() && !all_res.is_empty() {
        None
    } else {
        sub.error.clone()
    };
    let status = shown_status;
    let res: Vec<ResultRow> = all_res
        .into_iter()
        .filter(|r| seqs.iter().any(|q| q.id == r.sequence_id))
        .collect();
    let row = match team_row_known {
        Some(row) => row,
        None if status == SubmissionStatus::Done => {
            team_row(state, &track, sub.team_id, organiser).await?
        }
        None => None,
    };
    let full = organiser || track.full_diagnostics();
    let r = |v: f64| if full { v } else { shown(&track, v) };
    let sequences = if sub.status.is_scored() {
        sequence_results(&seqs, &res, &r, full)
    } else {
        BTreeMap::new()
    };
    let summary =
        (status == SubmissionStatus::Done).then(|| ranking::summarize(&track, &seqs, sub, &res));
    // Organisers see the history on every sequence, retired ones too.
    let history = if organiser {
        let with_retired = sequences::with_retired(&state.db, track.id).await?;
        Some(history(state, sub, &with_retired).await?)
    } else {
        None
    };
    let disqualified = crate::db::teams::disqualification(&state.db, track.id, sub.team_id).await?;
    Ok(SubmissionResponse {
        id: sub.id.clone(),
        track: sub.track_slug.clone(),
        team: sub.team_name.clone(),
        status,
        error,
        created_at: rfc3339(sub.created_at),
        finished_at: sub.finished_at.map(rfc3339),
        complete: summary.as_ref().map(|s| s.complete),
        summary: summary.map(|s| Headline {
            ate: s.ate.map(r),
            r_p: r(s.r_p),
            r_r: r(s.r_r),
        }),
        sequences,
        metadata: sub.metadata.clone(),
        hidden: sub.hidden,
        baseline: sub.baseline,
        flagged: sub.flagged,
        evaluator_version: sub.evaluator_version.clone(),
        selected: sub.selected,
        post_challenge: sub.post_challenge,
        withdrawn: sub.withdrawn,
        standing: standing(sub, row.as_ref()),
        disqualified,
        history,
        edits: edits(state, &sub.id).await?,
    })
}

/// The status a team or visitor is told before the reveal, from the results on the `shown`
/// (public) sequences alone, whatever became of the private ones (SECURITY.md, "What a
/// submission reveals"): `failed` when every public sequence it uploaded failed, `done`
/// otherwise (also when it uploaded none); a job that failed as a whole (no results) stays
/// `failed`; an unscored status (queued, running, cancelled) is told as it is.
pub fn public_status(
    raw: SubmissionStatus,
    results: &[ResultRow],
    shown: &[SequenceRow],
) -> SubmissionStatus {
    public_status_of(
        raw,
        results.iter().map(|r| (r.sequence_id, r.status)),
        shown,
    )
}

/// [`public_status`] from `(sequence id, result status)` pairs.
pub fn public_status_of(
    raw: SubmissionStatus,
    results: impl Iterator<Item = (i64, ResultStatus)>,
    shown: &[SequenceRow],
) -> SubmissionStatus {
    if !raw.is_scored() {
        return raw;
    }
    let (mut any, mut public, mut public_done) = (false, 0usize, false);
    for (sequence_id, status) in results {
        any = true;
        if shown.iter().any(|q| q.id == sequence_id) {
            public += 1;
            public_done |= status == ResultStatus::Done;
        }
    }
    if !any {
        raw
    } else if public > 0 && !public_done {
        SubmissionStatus::Failed
    } else {
        SubmissionStatus::Done
    }
}

/// The submission `id` if the caller may see it: its team's members and organisers. Others
/// get a 404, as for a submission that does not exist.
///
/// # Errors
/// 404.
pub async fn visible_submission(
    state: &AppState,
    user: &crate::db::users::UserRow,
    id: &str,
) -> ApiResult<SubmissionRow> {
    let sub = submissions::by_id(&state.db, id)
        .await?
        .ok_or_else(|| ApiError::not_found("submission"))?;
    if user.is_organiser {
        return Ok(sub);
    }
    let team = crate::db::teams::of_user(&state.db, user.id).await?;
    match team {
        Some(t) if t.id == sub.team_id => Ok(sub),
        _ => Err(ApiError::not_found("submission")),
    }
}

/// Cancels a queued submission (its team, or an organiser).
///
/// # Errors
/// 404 when not visible, 409 when it is no longer queued.
pub async fn cancel_submission(
    state: &AppState,
    user: &crate::db::users::UserRow,
    id: &str,
) -> ApiResult<()> {
    crate::error::retry_contention(move || cancel_once(state, user, id)).await
}

/// One try of [`cancel_submission`] (one transaction).
async fn cancel_once(
    state: &AppState,
    user: &crate::db::users::UserRow,
    id: &str,
) -> ApiResult<()> {
    let sub = visible_submission(state, user, id).await?;
    let now = state.now();
    let mut tx = state.db.begin_write().await?;
    if !lifecycle::cancel(&mut tx, &sub.id, now).await? {
        let current = submissions::by_id(&mut tx, &sub.id)
            .await?
            .map_or(sub.status, |s| s.status);
        return Err(ApiError::Conflict(format!(
            "submission {} is {current}; only queued submissions can be cancelled",
            sub.id
        )));
    }
    tx.commit().await?;
    state.boards_changed().await;
    Ok(())
}

/// A change of a submission's organiser flags, or (by its team) its selection; absent
/// fields keep their value.
#[derive(Debug, Clone, Copy, Default, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct FlagChange {
    pub hidden: Option<bool>,
    pub baseline: Option<bool>,
    pub flagged: Option<bool>,
    /// Its team's choice for the final ranking (`counted_entry = selected`): a team member,
    /// until the close, at most `max_selected`, only `done` submissions.
    pub selected: Option<bool>,
}

impl FlagChange {
    /// True when an organiser's flag is part of the change.
    pub fn has_flags(&self) -> bool {
        self.hidden.is_some() || self.baseline.is_some() || self.flagged.is_some()
    }
}

/// Selects (or unselects) a submission for the final ranking, for a member of its team.
///
/// # Errors
/// 404 another team's, 409 after the close, not `done`, over `max_selected`, or on a track
/// whose counted entry is not `selected`.
pub async fn select(
    state: &AppState,
    who: &TeamMember,
    id: &str,
    selected: bool,
) -> ApiResult<SubmissionRow> {
    crate::error::retry_contention(move || select_once(state, who, id, selected)).await
}

/// Whether the team may still change its submission on `track` (its texts, its withdrawal):
/// until the track closes, and never on an archived track.
///
/// # Errors
/// 409 saying why not.
fn check_team_may_change(track: &TrackRow, now: i64) -> ApiResult<()> {
    if track.archived {
        return Err(ApiError::Conflict(format!(
            "track '{}' is archived: its submissions are final",
            track.slug
        )));
    }
    if let Some(closes) = track.closes_at
        && now >= closes
    {
        return Err(ApiError::Conflict(format!(
            "track '{}' closed at {}: its submissions' texts and places on the leaderboard are final",
            track.slug,
            rfc3339(closes)
        )));
    }
    Ok(())
}

/// The submission `id` for a change by `user`: its team's member (who may change it until
/// the close), or an organiser (at any time). Answers it, its track, and whether the change
/// is an organiser's (recorded in the audit log too).
async fn changeable(
    state: &AppState,
    user: &crate::db::users::UserRow,
    id: &str,
) -> ApiResult<(SubmissionRow, TrackRow, bool)> {
    let sub = visible_submission(state, user, id).await?;
    let track = tracks::by_id(&state.db, sub.track_id)
        .await?
        .ok_or_else(|| ApiError::not_found("track"))?;
    let own = crate::db::teams::of_user(&state.db, user.id)
        .await?
        .is_some_and(|t| t.id == sub.team_id);
    if own || !user.is_organiser {
        check_team_may_change(&track, state.now())?;
    }
    Ok((sub, track, user.is_organiser && !own))
}

/// A change of a submission after its upload: its name in the history (`metadata`,
/// `withdrawn`, `restored`) and in the audit log, and the fields before and after.
struct Change {
    action: &'static str,
    audited: &'static str,
    before: serde_json::Value,
    after: serde_json::Value,
}

/// Records `change` of submission `id` in its history (and, for an organiser's, the audit
/// log), inside `tx`.
async fn record_change(
    tx: &mut crate::db::Tx,
    state: &AppState,
    user: &crate::db::users::UserRow,
    organiser: bool,
    (track, id): (&TrackRow, &str),
    change: Change,
) -> ApiResult<()> {
    let Change {
        action,
        audited,
        before,
        after,
    } = change;
    let changes = serde_json::json!({"before": before, "after": after}).to_string();
    submissions::record_edit(&mut *tx, id, state.now(), user, action, &changes).await?;
    if organiser {
        let entry = Action::new(audited, Some(&track.slug), id).change(before, after);
        audit::record(&mut *tx, &Actor::user(user), state.now(), entry).await?;
    }
    Ok(())
}

/// The team withdraws its own submission from the leaderboard (`true`: a tried sample, a
/// wrong upload), or puts it back (`false`), until the track closes. The submission, its
/// results and its quota use stay; only its place in the table goes. A submission an
/// organiser hid stays hidden either way. The change is in the submission's history. Returns
/// it as it now is.
///
/// # Errors
/// 404 for a submission of another team, 409 after the close.
pub async fn withdraw(
    state: &AppState,
    who: &TeamMember,
    id: &str,
    withdrawn: bool,
) -> ApiResult<SubmissionRow> {
    let sub = visible_submission(state, &who.user, id).await?;
    if sub.team_id != who.team.id {
        return Err(ApiError::not_found("submission"));
    }
    let track = tracks::by_id(&state.db, sub.track_id)
        .await?
        .ok_or_else(|| ApiError::not_found("track"))?;
    check_team_may_change(&track, state.now())?;
    if sub.withdrawn == withdrawn {
        return Ok(sub);
    }
    let mut tx = state.db.begin_write().await?;
    submissions::set_withdrawn(&mut tx, id, withdrawn).await?;
    let change = Change {
        action: if withdrawn { "withdrawn" } else { "restored" },
        audited: "submission.withdrawal",
        before: serde_json::json!({"withdrawn": sub.withdrawn}),
        after: serde_json::json!({"withdrawn": withdrawn}),
    };
    record_change(&mut tx, state, &who.user, false, (&track, id), change).await?;
    tx.commit().await?;
    state.boards_changed().await;
    Ok(SubmissionRow { withdrawn, ..sub })
}

/// A change of a submission's description (Table 2's fields): each field given replaces the
/// stored one, the others stay.
#[derive(Debug, Clone, Default, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MetadataChange {
    pub method: Option<String>,
    pub description: Option<String>,
    pub paper_url: Option<String>,
    pub code_url: Option<String>,
    pub odometry_type: Option<String>,
    pub sensors: Option<String>,
    pub hardware: Option<String>,
    pub runtime_ms: Option<String>,
    pub cpu_gpu: Option<String>,
    pub ram: Option<String>,
}

/// The longest description an edit keeps, and the longest of the other fields (characters).
pub const MAX_DESCRIPTION: usize = 10_000;
pub const MAX_FIELD: usize = 500;

/// `m` with `change` applied, checked: a method name, links that are `http(s)://`, and at
/// most [`MAX_DESCRIPTION`] / [`MAX_FIELD`] characters.
///
/// # Errors
/// 422 naming the field.
pub fn changed_metadata(m: &Metadata, change: MetadataChange) -> ApiResult<Metadata> {
    let mut out = m.clone();
    for (name, value, slot) in [
        ("method", change.method, &mut out.method),
        ("description", change.description, &mut out.description),
        ("paper_url", change.paper_url, &mut out.paper_url),
        ("code_url", change.code_url, &mut out.code_url),
        (
            "odometry_type",
            change.odometry_type,
            &mut out.odometry_type,
        ),
        ("sensors", change.sensors, &mut out.sensors),
        ("hardware", change.hardware, &mut out.hardware),
        ("runtime_ms", change.runtime_ms, &mut out.runtime_ms),
        ("cpu_gpu", change.cpu_gpu, &mut out.cpu_gpu),
        ("ram", change.ram, &mut out.ram),
    ] {
        let Some(v) = value else { continue };
        let limit = if name == "description" {
            MAX_DESCRIPTION
        } else {
            MAX_FIELD
        };
        if v.chars().count() > limit {
            return Err(ApiError::Unprocessable(format!(
                "{name} must be at most {limit} characters"
            )));
        }
        *slot = v.trim().to_owned();
    }
    if out.method.is_empty() {
        return Err(ApiError::Unprocessable(
            "method must not be empty: the table names the entry by it".into(),
        ));
    }
    crate::names::check_link("paper_url", &out.paper_url)?;
    crate::names::check_link("code_url", &out.code_url)?;
    Ok(out)
}

/// Edits a submission's description: its team until the track closes, an organiser at any
/// time (recorded in the audit log too). The leaderboard shows the new text at once; the
/// change is in the submission's history with the fields before and after. Returns the
/// submission as it now is.
///
/// # Errors
/// 404 for another team's, 409 after the close, 422 for a bad field.
pub async fn edit_metadata(
    state: &AppState,
    user: &crate::db::users::UserRow,
    id: &str,
    change: MetadataChange,
) -> ApiResult<SubmissionRow> {
    let (sub, track, organiser) = changeable(state, user, id).await?;
    let metadata = changed_metadata(&sub.metadata, change)?;
    if metadata == sub.metadata {
        return Ok(sub);
    }
    let mut tx = state.db.begin_write().await?;
    submissions::set_metadata(&mut tx, id, &metadata).await?;
    let (before, after) = audit::diff(&sub.metadata, &metadata);
    let change = Change {
        action: "metadata",
        audited: "submission.metadata",
        before,
        after,
    };
    record_change(&mut tx, state, user, organiser, (&track, id), change).await?;
    tx.commit().await?;
    state.boards_changed().await;
    Ok(SubmissionRow { metadata, ..sub })
}

/// One change of a submission after its upload, as its team and organisers see it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct SubmissionEdit {
    pub at: String,
    /// Who made it (a username).
    pub by: String,
    /// Made by an organiser (also in the audit log).
    pub organiser: bool,
    /// `metadata`, `withdrawn` or `restored`.
    pub action: String,
    /// The fields that changed, before and after.
    #[schema(value_type = Object)]
    pub before: serde_json::Value,
    #[schema(value_type = Object)]
    pub after: serde_json::Value,
}

/// The submission's history of changes, oldest first.
///
/// # Errors
/// Database errors.
pub async fn edits(state: &AppState, id: &str) -> ApiResult<Vec<SubmissionEdit>> {
    Ok(submissions::edits(&state.db, id)
        .await?
        .into_iter()
        .map(|e| {
            let changes: serde_json::Value =
                serde_json::from_str(&e.changes).unwrap_or(serde_json::Value::Null);
            SubmissionEdit {
                at: rfc3339(e.at),
                by: e.actor,
                organiser: e.organiser,
                action: e.action,
                before: changes["before"].clone(),
                after: changes["after"].clone(),
            }
        })
        .collect())
}

/// One try of [`select`] (one transaction).
async fn select_once(
    state: &AppState,
    who: &TeamMember,
    id: &str,
    selected: bool,
) -> ApiResult<SubmissionRow> {
    let sub = visible_submission(state, &who.user, id).await?;
    if sub.team_id != who.team.id {
        return Err(ApiError::not_found("submission"));
    }
    let track = tracks::by_id(&state.db, sub.track_id)
        .await?
        .ok_or_else(|| ApiError::not_found("track"))?;
    let now = state.now();
    if track.counted_entry != crate::domain::CountedEntry::Selected {
        return Err(ApiError::Conflict(format!(
            "track '{}' counts each team's {} submission: there is nothing to select",
            track.slug, track.counted_entry
        )));
    }
    if let Some(c) = track.closes_at
        && now >= c
    {
        return Err(ApiError::Conflict(format!(
            "the selection of track '{}' closed at {}",
            track.slug,
            crate::clock::human_utc(c)
        )));
    }
    // Before the reveal, selectable or not as the public sequences say (the status the team
    // is told), so that the answer tells nothing of a private sequence.
    let told = if track.revealed(now) {
        sub.status
    } else {
        let all_seqs = sequences::of_track(&state.db, track.id).await?;
        let public = track.visible_sequences(&all_seqs, false, now);
        let res = results::of_submission(&state.db, &sub.id).await?;
        public_status(sub.status, &res, &public)
    };
    if selected && told != SubmissionStatus::Done {
        return Err(ApiError::Conflict(format!(
            "submission {} is {told}: only a scored (done) submission can be selected",
            sub.id
        )));
    }
    let mut tx = state.db.begin_write().await?;
    if selected && !sub.selected {
        let n = submissions::selected_count(&mut tx, who.team.id, track.id).await?;
        if n >= track.max_selected {
            return Err(ApiError::Conflict(format!(
                "the team has selected {n} of at most {} submissions on track '{}': unselect one first",
                track.max_selected, track.slug
            )));
        }
    }
    submissions::set_selected(&mut tx, &sub.id, selected).await?;
    tx.commit().await?;
    state.boards_changed().await;
    Ok(SubmissionRow { selected, ..sub })
}

/// Changes a submission's organiser flags (the leaderboards follow at once); returns the
/// submission as it now is.
///
/// # Errors
/// 404 for an unknown submission, database errors.
pub async fn set_flags(
    state: &AppState,
    actor: &Actor,
    id: &str,
    change: FlagChange,
) -> ApiResult<SubmissionRow> {
    let mut tx = state.db.begin_write().await?;
    let mut sub = submissions::by_id(&mut tx, id)
        .await?
        .ok_or_else(|| ApiError::not_found("submission"))?;
    let flags = |s: &SubmissionRow| serde_json::json!({"hidden": s.hidden, "baseline": s.baseline, "flagged": s.flagged});
    let before = flags(&sub);
    sub.hidden = change.hidden.unwrap_or(sub.hidden);
    sub.baseline = change.baseline.unwrap_or(sub.baseline);
    sub.flagged = change.flagged.unwrap_or(sub.flagged);
    submissions::set_flags(&mut tx, id, sub.hidden, sub.baseline, sub.flagged).await?;
    let track = tracks::by_id(&mut tx, sub.track_id).await?.map(|t| t.slug);
    let action = Action::new("submission.flags", track.as_deref(), id).diff(&before, &flags(&sub));
    audit::record(&mut tx, actor, state.now(), action).await?;
    tx.commit().await?;
    state.boards_changed().await;
    Ok(sub)
}

/// Queues a failed submission again with fresh attempts (after a fixed worker or ground
/// truth), recorded in the audit log; returns it as it now is.
///
/// # Errors
/// 404 for an unknown submission, 409 when it has not failed or its track is archived.
pub async fn retry(state: &AppState, actor: &Actor, id: &str) -> ApiResult<SubmissionRow> {
    let mut tx = state.db.begin_write().await?;
    let sub = submissions::by_id(&mut tx, id)
        .await?
        .ok_or_else(|| ApiError::not_found("submission"))?;
    if sub.status != SubmissionStatus::Failed {
        return Err(ApiError::Conflict(format!(
            "submission {id} is {}: only a failed submission can be retried",
            sub.status
        )));
    }
    let track = tracks::by_id(&mut tx, sub.track_id)
        .await?
        .ok_or_else(|| ApiError::not_found("track"))?;
    crate::tracks::check_writable(&track)?;
    if !lifecycle::requeue_scored(&mut tx, id, state.now()).await? {
        return Err(ApiError::Conflict(format!(
            "submission {id} has no finished job to queue again"
        )));
    }
    let action = Action::new("submission.retry", Some(&track.slug), id).change(
        serde_json::json!({"status": sub.status, "error": sub.error}),
        serde_json::json!({"status": SubmissionStatus::Queued}),
    );
    audit::record(&mut tx, actor, state.now(), action).await?;
    tx.commit().await?;
    state.boards_changed().await;
    state.jobs_ready.notify_one();
    Ok(SubmissionRow {
        status: SubmissionStatus::Queued,
        error: None,
        ..sub
    })
}

/// A search of a track's submissions (organisers): a text (team, method or id), a state, a
/// page of [`SEARCH_PAGE`] from 1.
#[derive(Debug, Default, Clone, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct SubmissionSearch {
    /// Text the team, the method or the id contains.
    #[serde(default)]
    #[param(required = false)]
    pub q: String,
    /// Only submissions in this state (empty: any state, what a form's "any" sends).
    #[serde(default, deserialize_with = "empty_is_none")]
    pub status: Option<SubmissionStatus>,
    /// The page, from 1.
    pub page: Option<usize>,
}

/// An optional query value where an empty one means none.
fn empty_is_none<'de, D, T>(d: D) -> Result<Option<T>, D::Error>
where
    D: serde::Deserializer<'de>,
    T: std::str::FromStr,
    T::Err: std::fmt::Display,
{
    match Option::<String>::deserialize(d)? {
        None => Ok(None),
        Some(v) if v.is_empty() => Ok(None),
        Some(v) => v.parse().map(Some).map_err(serde::de::Error::custom),
    }
}

/// Submissions per page of [`search_track`].
pub const SEARCH_PAGE: usize = 50;

/// One page of a track's submissions matching `search`, newest first, and how many match,
/// with the track's [`submissions::SearchKey`]s (for the counts the organisers' page shows).
///
/// The match is read from one small row per submission and only the page's submissions are
/// read whole: at 100,000 submissions reading every full row took most of a second per
/// search. (`q` is matched in Rust, as Unicode lower case, which SQLite's `LIKE` and `lower`
/// do not do.)
///
/// # Errors
/// 422 for an overlong text or page 0; database errors.
pub async fn search_track(
    state: &AppState,
    track: &TrackRow,
    search: &SubmissionSearch,
) -> ApiResult<(Vec<SubmissionRow>, usize, Vec<submissions::SearchKey>)> {
    let q = search.q.trim().to_lowercase();
    if q.chars().count() > 100 {
        return Err(ApiError::Unprocessable(
            "q must be at most 100 characters".into(),
        ));
    }
    let page = search.page.unwrap_or(1);
    if page == 0 {
        return Err(ApiError::Unprocessable("page counts from 1".into()));
    }
    let keys = submissions::search_keys(&state.db, track.id).await?;
    let matching: Vec<&str> = keys
        .iter()
        .filter(|s| search.status.is_none_or(|st| s.status == st))
        .filter(|s| {
            q.is_empty()
                || s.team_name.to_lowercase().contains(&q)
                || s.method.to_lowercase().contains(&q)
                || s.id.contains(&q)
        })
        .map(|s| s.id.as_str())
        .collect();
    let total = matching.len();
    let shown: Vec<&str> = matching
        .into_iter()
        .skip((page - 1).saturating_mul(SEARCH_PAGE))
        .take(SEARCH_PAGE)
        .collect();
    let mut rows = submissions::by_ids(&state.db, &shown).await?;
    rows.sort_by_key(|r| shown.iter().position(|id| *id == r.id));
    Ok((rows, total, keys))
}
