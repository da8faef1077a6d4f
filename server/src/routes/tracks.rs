//! Tracks and their sequences over HTTP: public listing, organiser creation and editing, GT
//! upload. The rules live in [`crate::tracks`].

use axum::Json;
use axum::extract::{Path, State};
use axum::http::StatusCode;
use serde::{Deserialize, Serialize};
use slamboard_evaluator::formats::Format;
use slamboard_evaluator::{AlignMode, RobustnessMode};

use crate::auth::{MaybeUser, Organiser};
use crate::clock::rfc3339;
use crate::db::sequences::{self, SequenceRow};
use crate::db::tracks::{self, TrackRow};
use crate::domain::{Averaging, CountedEntry, Diagnostics, PrimaryMetric, Visibility};
use crate::error::{ApiError, ApiResult};
use crate::routes::JsonBody;
use crate::state::AppState;
use crate::tracks::{
    NewSequence, SequencePatch, TrackSettings, add_ground_truth, apply, create_track, save_track,
    visible_track,
};
use crate::upload::multipart::{self, Upload};

/// A sequence as the public sees it: no ground-truth values but two static, public facts:
/// the path length (to the metre on `aggregate` tracks, as the track page shows it) and, for
/// a KITTI ground truth, the pose count that a stampless estimate must match.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, utoipa::ToSchema)]
pub struct SequenceResponse {
    pub slug: String,
    pub name: String,
    pub category: String,
    pub description: String,
    pub length_m: f64,
    /// The ground truth's pose count: KITTI sequences only (`null` otherwise, except for
    /// organisers).
    pub poses: Option<i64>,
    /// `public` or `private` (scored from the start, shown and ranked after the reveal).
    /// Teams upload every sequence either way.
    pub split: crate::domain::Split,
    /// Its column (1 is the first).
    pub position: i64,
    /// Retired: kept with its results, left out of ranking and uploads (listed to organisers
    /// only).
    pub retired: bool,
    /// Where its sensor data can be downloaded (`""`: the organisers gave no link).
    pub data_url: String,
}

impl SequenceResponse {
    fn new(s: &SequenceRow, t: &TrackRow, organiser: bool) -> Self {
        let full = organiser || t.full_diagnostics();
        Self {
            slug: s.slug.clone(),
            name: s.name.clone(),
            category: s.category.clone(),
            description: s.description.clone(),
            length_m: if full { s.length_m } else { s.length_m.round() },
            poses: (full || s.gt_format == Format::Kitti).then_some(s.poses),
            split: s.split,
            position: s.position,
            retired: s.retired,
            data_url: s.data_url.clone(),
        }
    }
}

/// A track with its settings and sequences.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, utoipa::ToSchema)]
pub struct TrackResponse {
    pub slug: String,
    pub name: String,
    pub description: String,
    pub modality: String,
    pub opens_at: Option<String>,
    pub closes_at: Option<String>,
    /// When the private sequences are revealed (`reveal_at`, else `closes_at`).
    pub reveal_at: Option<String>,
    /// What the final leaderboard ranks on: `all` or `private`.
    pub final_ranking: crate::domain::FinalRanking,
    /// Selections per team where `counted_entry` is `selected`.
    pub max_selected: i64,
    /// Submissions after the close are accepted and ranked apart.
    pub post_challenge: bool,
    /// The public table stops changing this many hours before the close.
    pub freeze_hours: f64,
    /// SPEC 3.9: rank differences with a Wilcoxon p below this are significant (0: the
    /// rank bounds are off).
    pub significance_alpha: f64,
    pub visibility: Visibility,
    pub leaderboard_visibility: Visibility,
    pub diagnostics: Diagnostics,
    pub primary_metric: PrimaryMetric,
    pub counted_entry: CountedEntry,
    pub averaging: Averaging,
    /// `se3`, `sim3` or `none`.
    #[schema(value_type = String)]
    pub align: AlignMode,
    pub max_diff: f64,
    pub dt: f64,
    pub gap_max: f64,
    pub max_poses: i64,
    pub min_coverage: f64,
    /// `spec` (SPEC 3.6) or the official script whose numbers R_p / R_r reproduce.
    #[schema(value_type = String)]
    pub robustness_mode: RobustnessMode,
    /// What a perfect estimate scores in that mode (the weights of the official modes do not
    /// sum to 1).
    pub robustness_max: f64,
    pub daily_limit: Option<i64>,
    pub total_limit: Option<i64>,
    /// The track's Markdown texts, as written.
    pub overview: String,
    pub rules: String,
    pub evaluation: String,
    pub submission: String,
    pub require_rules: bool,
    /// Read-only: still shown, takes no submissions or changes until unarchived.
    pub archived: bool,
    /// Its sequences in column order (organisers: the retired ones too).
    pub sequences: Vec<SequenceResponse>,
}

/// Whether the reader sees numbers at full precision (organisers, `full` tracks).
fn full_numbers(t: &TrackRow, organiser: bool) -> bool {
    organiser || t.full_diagnostics()
}

impl TrackResponse {
    /// Builds the response of a track and its sequences for a reader (`organiser` or not).
    pub fn new(t: &TrackRow, seqs: &[SequenceRow], organiser: bool) -> Self {
        Self {
            slug: t.slug.clone(),
            name: t.name.clone(),
            description: t.description.clone(),
            modality: t.modality.clone(),
            opens_at: t.opens_at.map(rfc3339),
            closes_at: t.closes_at.map(rfc3339),
            reveal_at: t.reveal_time().map(rfc3339),
            final_ranking: t.final_ranking,
            max_selected: t.max_selected,
            post_challenge: t.post_challenge,
            freeze_hours: t.freeze_hours,
            significance_alpha: t.significance_alpha,
            visibility: t.visibility,
            leaderboard_visibility: t.leaderboard_visibility,
            diagnostics: t.diagnostics,
            primary_metric: t.primary_metric,
            counted_entry: t.counted_entry,
            averaging: t.averaging,
            align: t.align,
            max_diff: t.max_diff,
            dt: t.dt,
            gap_max: t.gap_max,
            max_poses: t.max_poses,
            min_coverage: t.min_coverage,
            robustness_mode: t.robustness_mode,
            robustness_max: if full_numbers(t, organiser) {
                t.robustness_mode.max_score()
            } else {
                crate::leaderboard::shown(t, t.robustness_mode.max_score())
            },
            daily_limit: t.daily_limit,
            total_limit: t.total_limit,
            overview: t.overview.clone(),
            rules: t.rules.clone(),
            evaluation: t.evaluation.clone(),
            submission: t.submission_text.clone(),
            require_rules: t.require_rules,
            archived: t.archived,
            sequences: seqs
                .iter()
                .filter(|s| organiser || !s.retired)
                .map(|s| SequenceResponse::new(s, t, organiser))
                .collect(),
        }
    }
}

/// `GET /api/v1/tracks`: published tracks (all, for organisers) with their sequences.
pub async fn list(
    State(state): State<AppState>,
    who: MaybeUser,
) -> ApiResult<Json<Vec<TrackResponse>>> {
    let organiser = who.is_organiser();
    let listed = tracks::list(&state.db, organiser).await?;
    let mut seqs: std::collections::HashMap<i64, Vec<SequenceRow>> = Default::default();
    for s in sequences::all(&state.db).await? {
        seqs.entry(s.track_id).or_default().push(s);
    }
    Ok(Json(
        listed
            .iter()
            .map(|t| TrackResponse::new(t, seqs.get(&t.id).map_or(&[], Vec::as_slice), organiser))
            .collect(),
    ))
}

/// `GET /api/v1/tracks/{track}`.
pub async fn show(
    State(state): State<AppState>,
    who: MaybeUser,
    Path(slug): Path<String>,
) -> ApiResult<Json<TrackResponse>> {
    let organiser = who.is_organiser();
    let t = visible_track(&state, &slug, organiser).await?;
    let seqs = sequences::with_retired(&state.db, t.id).await?;
    Ok(Json(TrackResponse::new(&t, &seqs, organiser)))
}

/// `POST /api/v1/tracks` (organiser).
pub async fn create(
    State(state): State<AppState>,
    org: Organiser,
    JsonBody(s): JsonBody<TrackSettings>,
) -> ApiResult<(StatusCode, Json<TrackResponse>)> {
    let t = create_track(&state, &org.actor(), s).await?;
    Ok((StatusCode::CREATED, Json(TrackResponse::new(&t, &[], true))))
}

/// `PATCH /api/v1/tracks/{track}` (organiser): edit any setting; changed metric parameters
/// apply to new evaluations (rescore to apply them to old ones).
pub async fn update(
    State(state): State<AppState>,
    org: Organiser,
    Path(slug): Path<String>,
    JsonBody(s): JsonBody<TrackSettings>,
) -> ApiResult<Json<TrackResponse>> {
    if s.slug.as_ref().is_some_and(|new| *new != slug) {
        return Err(ApiError::Unprocessable(
            "a track's slug cannot change".into(),
        ));
    }
    let mut t = visible_track(&state, &slug, true).await?;
    apply(&mut t, s)?;
    save_track(&state, &org.actor(), &t).await?;
    let seqs = sequences::with_retired(&state.db, t.id).await?;
    Ok(Json(TrackResponse::new(&t, &seqs, true)))
}

/// `POST /api/v1/tracks/{track}/sequences` (organiser, multipart).
pub async fn add_sequence(
    State(state): State<AppState>,
    org: Organiser,
    Path(slug): Path<String>,
    Upload(body): Upload,
) -> ApiResult<(StatusCode, Json<SequenceCreated>)> {
    let track = visible_track(&state, &slug, true).await?;
    let form = multipart::read(&state.store, body).await?;
    let seq = add_ground_truth(&state, &org.actor(), &track, NewSequence::from_form(form)?).await?;
    let body = SequenceCreated {
        slug: seq.slug,
        poses: seq.poses,
        length_m: seq.length_m,
    };
    Ok((StatusCode::CREATED, Json(body)))
}

/// A new sequence (SPEC 5): its slug, pose count and GT path length.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct SequenceCreated {
    pub slug: String,
    pub poses: i64,
    pub length_m: f64,
}

/// `PATCH /api/v1/tracks/{track}/sequences/{slug}` (organiser): name, category,
/// description, position, split, retired.
pub async fn edit_sequence(
    State(state): State<AppState>,
    org: Organiser,
    Path((track, slug)): Path<(String, String)>,
    JsonBody(patch): JsonBody<SequencePatch>,
) -> ApiResult<Json<SequenceResponse>> {
    let t = visible_track(&state, &track, true).await?;
    let seq = crate::tracks::edit_sequence(&state, &org.actor(), &t, &slug, patch).await?;
    Ok(Json(SequenceResponse::new(&seq, &t, true)))
}

/// `DELETE /api/v1/tracks/{track}/sequences/{slug}` (organiser): only a sequence without
/// results (retire one that has them).
pub async fn delete_sequence(
    State(state): State<AppState>,
    org: Organiser,
    Path((track, slug)): Path<(String, String)>,
) -> ApiResult<Json<Removed>> {
    let t = visible_track(&state, &track, true).await?;
    crate::tracks::delete_sequence(&state, &org.actor(), &t, &slug).await?;
    Ok(Json(Removed { removed: slug }))
}

/// What a DELETE removed.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct Removed {
    pub removed: String,
}

/// `PUT /api/v1/tracks/{track}/sequences/{slug}/ground-truth` (organiser, multipart:
/// `file`, optional `format` and `times`): a new ground truth, validated like a new
/// sequence's; the track is rescored, earlier results stay in the history.
pub async fn replace_ground_truth(
    State(state): State<AppState>,
    org: Organiser,
    Path((track, slug)): Path<(String, String)>,
    Upload(body): Upload,
) -> ApiResult<Json<GroundTruthReplaced>> {
    let t = visible_track(&state, &track, true).await?;
    let mut form = multipart::read(&state.store, body).await?;
    let files = crate::tracks::GroundTruthForm::from_form(&mut form)?;
    let (seq, queued) =
        crate::tracks::replace_ground_truth(&state, &org.actor(), &t, &slug, files).await?;
    Ok(Json(GroundTruthReplaced {
        slug: seq.slug,
        poses: seq.poses,
        length_m: seq.length_m,
        rescoring: queued,
    }))
}

/// A replaced ground truth: the new file's pose count and path length, and how many
/// submissions were queued to be scored against it.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct GroundTruthReplaced {
    pub slug: String,
    pub poses: i64,
    pub length_m: f64,
    pub rescoring: usize,
}

/// `DELETE /api/v1/tracks/{track}` (organiser): only a track with no submissions; its
/// sequences and announcements go with it (their audit entries stay).
pub async fn delete(
    State(state): State<AppState>,
    org: Organiser,
    Path(slug): Path<String>,
) -> ApiResult<Json<Removed>> {
    let t = visible_track(&state, &slug, true).await?;
    crate::tracks::delete_track(&state, &org.actor(), &t).await?;
    Ok(Json(Removed { removed: slug }))
}

/// `POST /api/v1/tracks/{track}/clone` (organiser, JSON `{"slug", "name"}`): a new track with
/// this one's settings and texts, hidden, without sequences or submissions.
pub async fn clone(
    State(state): State<AppState>,
    org: Organiser,
    Path(slug): Path<String>,
    JsonBody(req): JsonBody<CloneRequest>,
) -> ApiResult<(StatusCode, Json<TrackResponse>)> {
    let t = visible_track(&state, &slug, true).await?;
    let new = crate::tracks::clone_track(&state, &org.actor(), &t, req.slug, req.name).await?;
    Ok((
        StatusCode::CREATED,
        Json(TrackResponse::new(&new, &[], true)),
    ))
}

/// The new track of a clone.
#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CloneRequest {
    pub slug: String,
    pub name: String,
}
