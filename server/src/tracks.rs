//! Track and sequence rules: who may see a track, the settings organisers may set and how
//! they are checked, creating and saving tracks, and validating and storing a ground truth as
//! a sequence. The API (`routes::tracks`), the organiser pages, the demo and the admin CLI all
//! call these, so each rule is written once; none of them knows about HTTP (a ground truth
//! arrives as a [`NewSequence`]).

use serde::{Deserialize, Serialize};
use slamboard_evaluator::formats::{self, Format};
use slamboard_evaluator::input::{Role, compat_read};
use slamboard_evaluator::{AlignMode, RobustnessMode};

use crate::audit::{self, Action, Actor};
use crate::clock::parse_rfc3339;
use crate::db::sequences::{self, SequenceRow};
use crate::db::tracks::{self, TrackRow};
use crate::domain::{Averaging, CountedEntry, Diagnostics, PrimaryMetric, Visibility};
use crate::error::{ApiError, ApiResult};
use crate::state::AppState;
use crate::store::Kind;
use crate::upload::multipart::Form;
use crate::upload::{IncomingFile, parse_named};

/// The track `slug` if the caller may see it (hidden tracks: organisers only; others 404).
///
/// # Errors
/// 404.
pub async fn visible_track(state: &AppState, slug: &str, organiser: bool) -> ApiResult<TrackRow> {
    match tracks::by_slug(&state.db, slug).await? {
        Some(t) if t.is_public() || organiser => Ok(t),
        _ => Err(ApiError::not_found(&format!("track '{slug}'"))),
    }
}

/// Track settings as sent by organisers; absent fields keep their value (defaults on create).
/// The closed sets are typed: an unknown value is refused with the list of allowed ones.
/// `daily_limit` / `total_limit` / `opens_at` / `closes_at` may be `null` to clear them.
#[derive(Debug, Default, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TrackSettings {
    pub slug: Option<String>,
    pub name: Option<String>,
    pub description: Option<String>,
    pub modality: Option<String>,
    pub visibility: Option<Visibility>,
    pub leaderboard_visibility: Option<Visibility>,
    pub diagnostics: Option<Diagnostics>,
    pub averaging: Option<Averaging>,
    /// `se3`, `sim3` or `none`.
    #[schema(value_type = Option<String>)]
    pub align: Option<AlignMode>,
    pub max_diff: Option<f64>,
    pub dt: Option<f64>,
    pub gap_max: Option<f64>,
    pub max_poses: Option<i64>,
    /// Least coverage (0-1, SPEC 3.6) at which a sequence is scored; below it the sequence
    /// fails without a number.
    pub min_coverage: Option<f64>,
    /// `spec` (SPEC 3.6), `rm-head`, `rm-dec2024` or `rm-superloc` (the official scripts'
    /// numbers, COMPAT.md). A change queues a rescore of the track.
    #[schema(value_type = Option<String>)]
    pub robustness_mode: Option<RobustnessMode>,
    pub primary_metric: Option<PrimaryMetric>,
    pub counted_entry: Option<CountedEntry>,
    /// Markdown texts of the track (rendered and sanitised on the pages): its overview (above
    /// the table), rules, how it is evaluated, and how to submit.
    pub overview: Option<String>,
    pub rules: Option<String>,
    pub evaluation: Option<String>,
    pub submission: Option<String>,
    /// Teams must accept the track's rules once before an upload (403 `rules_not_accepted`).
    pub require_rules: Option<bool>,
    /// When the private sequences are revealed and the final leaderboard opens (RFC 3339;
    /// `null`: at `closes_at`).
    #[serde(default, with = "double_option")]
    pub reveal_at: Option<Option<String>>,
    /// What the final leaderboard ranks on: `all` sequences (default) or the `private` ones.
    pub final_ranking: Option<crate::domain::FinalRanking>,
    /// How many submissions a team may select where `counted_entry` is `selected` (1 to 10,
    /// default 2).
    pub max_selected: Option<i64>,
    /// Accept submissions after `closes_at`: scored, marked `post_challenge`, shown in a
    /// table of their own and never ranked in the official one.
    pub post_challenge: Option<bool>,
    /// During the last this many hours before `closes_at` the public table stops changing
    /// (0 to 720; teams still see their own results).
    pub freeze_hours: Option<f64>,
    /// SPEC 3.9: rank differences with a Wilcoxon p below this are significant (0 to 0.5;
    /// default 0.05; 0 turns the rank bounds `ate_rank_ub` and `robustness_rank_ub` off).
    pub significance_alpha: Option<f64>,
    #[serde(default, with = "double_option")]
    pub daily_limit: Option<Option<i64>>,
    #[serde(default, with = "double_option")]
    pub total_limit: Option<Option<i64>>,
    #[serde(default, with = "double_option")]
    pub opens_at: Option<Option<String>>,
    #[serde(default, with = "double_option")]
    pub closes_at: Option<Option<String>>,
    /// An archived track is read-only: still public with its tables, it takes no submissions,
    /// and its other settings cannot change until it is unarchived.
    pub archived: Option<bool>,
}

mod double_option {
    use serde::{Deserialize, Deserializer};

    pub fn deserialize<'de, D: Deserializer<'de>, T: Deserialize<'de>>(
        d: D,
    ) -> Result<Option<Option<T>>, D::Error> {
        Option::<T>::deserialize(d).map(Some)
    }
}

/// Checks a slug: 1 to 64 of `a-z 0-9 _ -`, starting with a letter or digit.
///
/// # Errors
/// 422 saying what is allowed.
pub fn check_slug(what: &str, slug: &str) -> ApiResult<()> {
    let ok = (1..=64).contains(&slug.len())
        && slug
            .bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_' || b == b'-')
        && slug.as_bytes()[0].is_ascii_alphanumeric();
    if ok {
        Ok(())
    } else {
        Err(ApiError::Unprocessable(format!(
            "{what} slug must be 1 to 64 characters of a-z, 0-9, '_', '-'"
        )))
    }
}

/// Applies settings to a track row, validating every field (the rules for create and edit).
///
/// # Errors
/// 422 naming the first bad field.
pub fn apply(t: &mut TrackRow, s: TrackSettings) -> ApiResult<()> {
    if let Some(v) = s.name {
        if v.trim().is_empty() || v.chars().count() > 200 {
            return Err(ApiError::Unprocessable(
                "name must be 1 to 200 characters".into(),
            ));
        }
        t.name = v;
    }
    if let Some(v) = s.description {
        t.description = v;
    }
    if let Some(v) = s.modality {
        t.modality = v;
    }
    for (field, value, slot) in [
        ("overview", s.overview, &mut t.overview),
        ("rules", s.rules, &mut t.rules),
        ("evaluation", s.evaluation, &mut t.evaluation),
        ("submission", s.submission, &mut t.submission_text),
    ] {
        if let Some(v) = value {
            crate::markdown::check_length(field, &v)?;
            *slot = v;
        }
    }
    t.require_rules = s.require_rules.unwrap_or(t.require_rules);
    t.visibility = s.visibility.unwrap_or(t.visibility);
    t.leaderboard_visibility = s.leaderboard_visibility.unwrap_or(t.leaderboard_visibility);
    t.diagnostics = s.diagnostics.unwrap_or(t.diagnostics);
    t.averaging = s.averaging.unwrap_or(t.averaging);
    t.align = s.align.unwrap_or(t.align);
    t.primary_metric = s.primary_metric.unwrap_or(t.primary_metric);
    t.counted_entry = s.counted_entry.unwrap_or(t.counted_entry);
    t.max_diff = s.max_diff.unwrap_or(t.max_diff);
    t.dt = s.dt.unwrap_or(t.dt);
    t.gap_max = s.gap_max.unwrap_or(t.gap_max);
    t.max_poses = s.max_poses.unwrap_or(t.max_poses);
    t.robustness_mode = s.robustness_mode.unwrap_or(t.robustness_mode);
    if t.max_poses > 20_000_000 {
        return Err(ApiError::Unprocessable(
            "max_poses must be at most 20000000".into(),
        ));
    }
    t.params().validate().map_err(ApiError::Unprocessable)?;
    if let Some(v) = s.min_coverage {
        if !(0.0..=1.0).contains(&v) {
            return Err(ApiError::Unprocessable(
                "min_coverage must be between 0 and 1".into(),
            ));
        }
        t.min_coverage = v;
    }
    for (field, value, slot) in [
        ("daily_limit", s.daily_limit, &mut t.daily_limit),
        ("total_limit", s.total_limit, &mut t.total_limit),
    ] {
        if let Some(v) = value {
            if v.is_some_and(|n| n < 0) {
                return Err(ApiError::Unprocessable(format!(
                    "{field} must be >= 0 or null"
                )));
            }
            *slot = v;
        }
    }
    t.archived = s.archived.unwrap_or(t.archived);
    t.final_ranking = s.final_ranking.unwrap_or(t.final_ranking);
    t.post_challenge = s.post_challenge.unwrap_or(t.post_challenge);
    if let Some(n) = s.max_selected {
        if !(1..=10).contains(&n) {
            return Err(ApiError::Unprocessable(
                "max_selected must be 1 to 10".into(),
            ));
        }
        t.max_selected = n;
    }
    if let Some(h) = s.freeze_hours {
        if !(0.0..=720.0).contains(&h) {
            return Err(ApiError::Unprocessable(
                "freeze_hours must be 0 to 720".into(),
            ));
        }
        t.freeze_hours = h;
    }
    if let Some(a) = s.significance_alpha {
        if !(0.0..=0.5).contains(&a) {
            return Err(ApiError::Unprocessable(
                "significance_alpha must be 0 (off) to 0.5".into(),
            ));
        }
        t.significance_alpha = a;
    }
    for (value, slot) in [
        (s.opens_at, &mut t.opens_at),
        (s.closes_at, &mut t.closes_at),
        (s.reveal_at, &mut t.reveal_at),
    ] {
        if let Some(v) = value {
            *slot = v
                .map(|text| parse_rfc3339(&text))
                .transpose()
                .map_err(ApiError::Unprocessable)?;
        }
    }
    if let (Some(o), Some(c)) = (t.opens_at, t.closes_at)
        && o >= c
    {
        return Err(ApiError::Unprocessable(
            "opens_at must be before closes_at".into(),
        ));
    }
    Ok(())
}

/// Writes a track's settings (the leaderboards follow at once), recorded in the audit log
/// with the fields that changed. A new robustness mode is checked against every sequence's
/// ground truth first ([`check_mode`]) and, once saved, queues a rescore of the track: rows
/// of different modes are never ranked together, and until its rescore a row shows that it
/// is stale. Returns how many submissions were queued.
///
/// # Errors
/// 404 for a track that is gone; 409 for a change other than unarchiving to an archived
/// track; 422 when a ground truth cannot be scored in the new mode; database errors.
pub async fn save_track(state: &AppState, actor: &Actor, t: &TrackRow) -> ApiResult<usize> {
    let before = tracks::by_id(&state.db, t.id)
        .await?
        .ok_or_else(|| ApiError::not_found(&format!("track '{}'", t.slug)))?;
    if before.archived && t.archived && before != *t {
        return Err(ApiError::Conflict(format!(
            "track '{}' is archived: unarchive it first (archived: false)",
            t.slug
        )));
    }
    let mode_changed = before.robustness_mode != t.robustness_mode;
    if mode_changed {
        check_mode(state, t).await?;
    }
    let mut tx = state.db.begin_write().await?;
    tracks::update(&mut tx, t).await?;
    let action = Action::new("track.update", Some(&t.slug), &t.slug).diff(&before, t);
    audit::record(&mut tx, actor, state.now(), action).await?;
    tx.commit().await?;
    state.boards_changed().await;
    if mode_changed {
        return rescore_track(state, actor, t).await;
    }
    Ok(0)
}

/// Queues every finished submission of a track again, to be scored with the current evaluator
/// and the track's current parameters; returns how many (recorded in the audit log).
///
/// # Errors
/// 409 for an archived track; database errors.
pub async fn rescore_track(state: &AppState, actor: &Actor, track: &TrackRow) -> ApiResult<usize> {
    check_writable(track)?;
    let now = state.now();
    let mut tx = state.db.begin_write().await?;
    let queued = crate::db::lifecycle::requeue_track_scored(&mut tx, track.id, now).await?;
    let action = Action::new("track.rescore", Some(&track.slug), &track.slug).change(
        serde_json::Value::Null,
        serde_json::json!({"queued": queued}),
    );
    audit::record(&mut tx, actor, now, action).await?;
    tx.commit().await?;
    state.boards_changed().await;
    state.jobs_ready.notify_one();
    Ok(queued)
}

/// Checks that the track's robustness mode can score each of its sequences: the official
/// scripts read no KITTI ground truth, and `rm-head` reads a EuRoC one with its own CSV
/// reader (COMPAT.md).
///
/// # Errors
/// 422 naming the first sequence that cannot be scored.
pub async fn check_mode(state: &AppState, t: &TrackRow) -> ApiResult<()> {
    let mode = t.robustness_mode;
    if !mode.is_compat() {
        return Ok(());
    }
    let params = t.params();
    for seq in sequences::of_track(&state.db, t.id).await? {
        let refuse = |why: String| {
            ApiError::Unprocessable(format!(
                "robustness_mode {mode} cannot score sequence '{}': {why}",
                seq.slug
            ))
        };
        if seq.gt_format == Format::Kitti {
            return Err(refuse(
                "its ground truth is KITTI, which the official scripts cannot read".into(),
            ));
        }
        state
            .store
            .ensure(&[(Kind::GroundTruth, seq.gt_sha256.as_str())])
            .await
            .map_err(ApiError::internal)?;
        let path = state.store.path(Kind::GroundTruth, &seq.gt_sha256);
        let ext = if seq.gt_format == Format::Euroc {
            "csv"
        } else {
            "txt"
        };
        let (name, format) = (format!("{}.{ext}", seq.slug), seq.gt_format);
        tokio::task::spawn_blocking(move || {
            compat_read(
                mode,
                &path,
                &name,
                format,
                Role::GroundTruth,
                params.max_poses,
            )
            .map_err(|e| e.to_string())
        })
        .await
        .map_err(ApiError::internal)?
        .map_err(refuse)?;
    }
    Ok(())
}

/// Submissions a team may make per UTC day on a new track (SPEC 2): few enough that the
/// scores cannot be used to search the hidden ground truth.
pub const DEFAULT_DAILY_LIMIT: i64 = 5;
/// Submissions a team may make in all on a new track.
pub const DEFAULT_TOTAL_LIMIT: i64 = 100;
/// The coverage floor of a new track (SPEC 3.8).
pub const DEFAULT_MIN_COVERAGE: f64 = 0.5;
/// SPEC 3.9: the default level of rank significance.
pub const DEFAULT_SIGNIFICANCE_ALPHA: f64 = 0.05;

/// A track with the SPEC defaults.
pub fn default_track(slug: String, now: i64) -> TrackRow {
    let p = slamboard_evaluator::Params::default();
    TrackRow {
        id: 0,
        slug,
        name: String::new(),
        description: String::new(),
        modality: String::new(),
        opens_at: None,
        closes_at: None,
        visibility: Visibility::Public,
        leaderboard_visibility: Visibility::Public,
        daily_limit: Some(DEFAULT_DAILY_LIMIT),
        total_limit: Some(DEFAULT_TOTAL_LIMIT),
        primary_metric: PrimaryMetric::Ate,
        counted_entry: CountedEntry::Best,
        diagnostics: Diagnostics::Aggregate,
        averaging: Averaging::Mean,
        align: p.align,
        max_diff: p.max_diff,
        dt: p.dt,
        gap_max: p.gap_max,
        max_poses: i64::try_from(p.max_poses).unwrap_or(2_000_000),
        min_coverage: DEFAULT_MIN_COVERAGE,
        robustness_mode: p.robustness_mode,
        overview: String::new(),
        rules: String::new(),
        evaluation: String::new(),
        submission_text: String::new(),
        require_rules: false,
        reveal_at: None,
        final_ranking: crate::domain::FinalRanking::All,
        max_selected: 2,
        post_challenge: false,
        freeze_hours: 0.0,
        significance_alpha: DEFAULT_SIGNIFICANCE_ALPHA,
        archived: false,
        created_at: now,
    }
}

/// Creates a track from settings (slug and name required).
///
/// # Errors
/// 422 for bad settings, 409 for a taken slug.
pub async fn create_track(
    state: &AppState,
    actor: &Actor,
    mut s: TrackSettings,
) -> ApiResult<TrackRow> {
    let slug = s
        .slug
        .take()
        .ok_or_else(|| ApiError::Unprocessable("slug is required".into()))?;
    check_slug("track", &slug)?;
    if s.name.is_none() {
        return Err(ApiError::Unprocessable("name is required".into()));
    }
    let mut t = default_track(slug, state.now());
    apply(&mut t, s)?;
    let mut tx = state.db.begin_write().await?;
    if tracks::by_slug(&mut tx, &t.slug).await?.is_some() {
        return Err(ApiError::Conflict(format!("track '{}' exists", t.slug)));
    }
    t.id = tracks::insert(&mut tx, &t).await?;
    let action = Action::new("track.create", Some(&t.slug), &t.slug).change(
        serde_json::Value::Null,
        serde_json::to_value(&t).map_err(ApiError::internal)?,
    );
    audit::record(&mut tx, actor, state.now(), action).await?;
    tx.commit().await?;
    Ok(t)
}

/// A ground truth as an organiser sends it, before validation.
#[derive(Debug)]
pub struct NewSequence {
    pub slug: String,
    /// The slug when empty.
    pub name: String,
    pub category: String,
    pub description: String,
    pub format: Format,
    pub gt: IncomingFile,
    /// KITTI ground truth only: its `times.txt`.
    pub times: Option<IncomingFile>,
    /// `public` (default) or `private`.
    pub split: crate::domain::Split,
}

impl NewSequence {
    /// Reads the fields of a ground-truth upload form: `slug`, `name`, `category`,
    /// `description`, `format` (`auto` when empty), exactly one `file`, an optional `times`.
    ///
    /// # Errors
    /// 422 for an unknown format or not exactly one ground-truth file.
    pub fn from_form(mut form: Form) -> ApiResult<Self> {
        let split = match form.text("split").as_str() {
            "" => crate::domain::Split::Public,
            other => other.parse().map_err(|e: crate::domain::UnknownValue| {
                ApiError::Unprocessable(format!("split: {e}"))
            })?,
        };
        let GroundTruthForm { format, gt, times } = GroundTruthForm::from_form(&mut form)?;
        Ok(Self {
            slug: form.text("slug"),
            name: form.text("name"),
            category: form.text("category"),
            description: form.text("description"),
            format,
            gt,
            times,
            split,
        })
    }
}

/// The files of a ground-truth upload (a new sequence's or a replacement): `format` (`auto`
/// when empty), exactly one `file`, an optional `times`.
#[derive(Debug)]
pub struct GroundTruthForm {
    pub format: Format,
    pub gt: IncomingFile,
    pub times: Option<IncomingFile>,
}

impl GroundTruthForm {
    /// Takes the ground-truth fields out of a form.
    ///
    /// # Errors
    /// 422 for an unknown format or not exactly one ground-truth file.
    pub fn from_form(form: &mut Form) -> ApiResult<Self> {
        let format = match form.text("format").as_str() {
            "" => Format::Auto,
            other => other.parse().map_err(ApiError::Unprocessable)?,
        };
        let mut gt_files = form.take_files("file");
        if gt_files.len() != 1 {
            return Err(ApiError::Unprocessable(
                "send exactly one ground-truth file in the field 'file'".into(),
            ));
        }
        Ok(Self {
            format,
            gt: gt_files.remove(0),
            times: form.take_files("times").into_iter().next(),
        })
    }
}

/// Refuses a change to an archived track (409).
///
/// # Errors
/// [`ApiError::Conflict`].
pub fn check_writable(track: &TrackRow) -> ApiResult<()> {
    if track.archived {
        return Err(ApiError::Conflict(format!(
            "track '{}' is archived: unarchive it first (archived: false)",
            track.slug
        )));
    }
    Ok(())
}

/// A validated ground truth, stored: what a sequence row records of its file.
#[derive(Debug, Clone, PartialEq, Serialize)]
struct StoredGroundTruth {
    gt_format: Format,
    gt_sha256: String,
    times_sha256: Option<String>,
    poses: i64,
    duration_s: Option<f64>,
    length_m: f64,
}

impl StoredGroundTruth {
    fn of(s: &SequenceRow) -> Self {
        Self {
            gt_format: s.gt_format,
            gt_sha256: s.gt_sha256.clone(),
            times_sha256: s.times_sha256.clone(),
            poses: s.poses,
            duration_s: s.duration_s,
            length_m: s.length_m,
        }
    }

    fn write_to(self, s: &mut SequenceRow) {
        s.gt_format = self.gt_format;
        s.gt_sha256 = self.gt_sha256;
        s.times_sha256 = self.times_sha256;
        s.poses = self.poses;
        s.duration_s = self.duration_s;
        s.length_m = self.length_m;
    }
}

/// Validates a ground truth (and KITTI times) with the track's parameters and robustness
/// mode, then stores its files.
///
/// # Errors
/// 422 for a bad file, no stamps or no velocity sample; storage errors.
async fn store_ground_truth(
    state: &AppState,
    track: &TrackRow,
    format: Format,
    gt_file: IncomingFile,
    times_file: Option<IncomingFile>,
) -> ApiResult<StoredGroundTruth> {
    let params = track.params();
    let (gt_file, times_file, parsed, samples) = tokio::task::spawn_blocking(move || {
        let mut parsed = parse_named(
            gt_file.upload.path(),
            &gt_file.name,
            format,
            params.max_poses,
        )
        .map_err(|e| e.to_string())?;
        crate::upload::check_padding(
            gt_file.upload.path(),
            &gt_file.name,
            parsed.trajectory.len(),
        )?;
        if let Some(t) = &times_file {
            let file = std::fs::File::open(t.upload.path()).map_err(|e| e.to_string())?;
            let stamps = formats::parse_times_reader(&t.name, file, params.max_poses)
                .map_err(|e| e.to_string())?;
            formats::attach_times(&mut parsed, stamps, &t.name).map_err(|e| e.to_string())?;
        }
        let samples =
            slamboard_evaluator::ground_truth_velocity_samples(&parsed.trajectory, &params);
        compat_read(
            params.robustness_mode,
            gt_file.upload.path(),
            &gt_file.name,
            parsed.format,
            Role::GroundTruth,
            params.max_poses,
        )
        .map_err(|e| e.to_string())?;
        Ok::<_, String>((gt_file, times_file, parsed, samples))
    })
    .await
    .map_err(ApiError::internal)?
    .map_err(ApiError::Unprocessable)?;
    if parsed.trajectory.stamps().is_none() {
        return Err(ApiError::Unprocessable(format!(
            "{}: a KITTI ground truth needs its times.txt in the field 'times'",
            gt_file.name
        )));
    }
    if let Err(e) = samples {
        return Err(ApiError::Unprocessable(format!(
            "{}: {e}, so robustness cannot be scored",
            gt_file.name
        )));
    }
    let traj = &parsed.trajectory;
    let stored = StoredGroundTruth {
        gt_format: parsed.format,
        gt_sha256: gt_file.upload.sha256.clone(),
        times_sha256: times_file.as_ref().map(|t| t.upload.sha256.clone()),
        poses: i64::try_from(traj.len()).unwrap_or(i64::MAX),
        duration_s: traj.time_span().map(|(a, b)| b - a),
        length_m: traj.path_length(),
    };
    let store = &state.store;
    store
        .persist(Kind::GroundTruth, gt_file.upload)
        .await
        .map_err(crate::error::storage_error)?;
    if let Some(t) = times_file {
        store
            .persist(Kind::GroundTruth, t.upload)
            .await
            .map_err(crate::error::storage_error)?;
    }
    Ok(stored)
}

/// Validates and stores a ground truth (and KITTI times) as a new sequence of `track`, last
/// in its column order.
///
/// # Errors
/// 422 for a bad slug or file, no stamps or no velocity sample; 409 for a taken slug or an
/// archived track.
pub async fn add_ground_truth(
    state: &AppState,
    actor: &Actor,
    track: &TrackRow,
    new: NewSequence,
) -> ApiResult<SequenceRow> {
    check_slug("sequence", &new.slug)?;
    check_writable(track)?;
    let NewSequence {
        slug,
        name,
        category,
        description,
        format,
        gt: gt_file,
        times: times_file,
        split,
    } = new;
    let name = if name.is_empty() { slug.clone() } else { name };
    let stored = store_ground_truth(state, track, format, gt_file, times_file).await?;
    let mut seq = SequenceRow {
        id: 0,
        track_id: track.id,
        slug,
        name,
        category,
        description,
        gt_format: stored.gt_format,
        gt_sha256: String::new(),
        times_sha256: None,
        poses: 0,
        duration_s: None,
        length_m: 0.0,
        created_at: state.now(),
        split,
        position: 0,
        retired: false,
        data_url: String::new(),
    };
    stored.write_to(&mut seq);
    let mut tx = state.db.begin_write().await?;
    let existing = sequences::with_retired(&mut tx, track.id).await?;
    if existing.iter().any(|s| s.slug == seq.slug) {
        return Err(ApiError::Conflict(format!(
            "sequence '{}' exists in track '{}'",
            seq.slug, track.slug
        )));
    }
    seq.id = sequences::insert(&mut tx, &seq).await?;
    seq.position = existing.iter().map(|s| s.position).max().unwrap_or(0) + 1;
    let action = Action::new("sequence.create", Some(&track.slug), &seq.slug).change(
        serde_json::Value::Null,
        serde_json::to_value(&seq).map_err(ApiError::internal)?,
    );
    audit::record(&mut tx, actor, state.now(), action).await?;
    tx.commit().await?;
    state.boards_changed().await;
    Ok(seq)
}

/// The sequence `slug` of `track`, retired or not.
///
/// # Errors
/// 404.
pub async fn sequence_of(state: &AppState, track: &TrackRow, slug: &str) -> ApiResult<SequenceRow> {
    sequences::with_retired(&state.db, track.id)
        .await?
        .into_iter()
        .find(|s| s.slug == slug)
        .ok_or_else(|| ApiError::not_found(&format!("sequence '{slug}' of track '{}'", track.slug)))
}

/// An organiser's edit of a sequence; absent fields keep their value.
#[derive(Debug, Default, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SequencePatch {
    pub name: Option<String>,
    pub category: Option<String>,
    pub description: Option<String>,
    /// Its place among the track's sequences (1 is the first column); the others move up or
    /// down to make room.
    pub position: Option<i64>,
    /// Retired: left out of ranking, uploads and scoring, kept with its results in their
    /// history; `false` brings it back.
    pub retired: Option<bool>,
    /// `public` or `private`.
    pub split: Option<crate::domain::Split>,
    /// Where its sensor data can be downloaded (`http://` or `https://`; `""` removes it),
    /// shown on the track's data page.
    pub data_url: Option<String>,
}

/// Edits a sequence (recorded in the audit log); the leaderboards follow at once. A
/// sequence retired or brought back changes what the track's entries are scored on; their
/// stored results do not change (a rescore scores the sequences the track has then).
///
/// # Errors
/// 404, 409 for an archived track, 422 for a bad name or position.
pub async fn edit_sequence(
    state: &AppState,
    actor: &Actor,
    track: &TrackRow,
    slug: &str,
    patch: SequencePatch,
) -> ApiResult<SequenceRow> {
    check_writable(track)?;
    let mut tx = state.db.begin_write().await?;
    let old = sequences::with_retired(&mut tx, track.id).await?;
    let mut all = old.clone();
    let index = all.iter().position(|s| s.slug == slug).ok_or_else(|| {
        ApiError::not_found(&format!("sequence '{slug}' of track '{}'", track.slug))
    })?;
    let before = all[index].clone();
    let seq = &mut all[index];
    if let Some(name) = patch.name {
        if name.trim().is_empty() || name.chars().count() > 200 {
            return Err(ApiError::Unprocessable(
                "name must be 1 to 200 characters".into(),
            ));
        }
        seq.name = name;
    }
    for (field, value, slot) in [
        ("category", patch.category, &mut seq.category),
        ("description", patch.description, &mut seq.description),
    ] {
        if let Some(v) = value {
            if v.chars().count() > 2000 {
                return Err(ApiError::Unprocessable(format!(
                    "{field} must be at most 2000 characters"
                )));
            }
            *slot = v;
        }
    }
    if let Some(url) = patch.data_url {
        crate::names::check_link("data_url", &url)?;
        seq.data_url = url.trim().to_owned();
    }
    seq.retired = patch.retired.unwrap_or(seq.retired);
    seq.split = patch.split.unwrap_or(seq.split);
    if let Some(p) = patch.position {
        let n = i64::try_from(all.len()).unwrap_or(i64::MAX);
        if !(1..=n).contains(&p) {
            return Err(ApiError::Unprocessable(format!(
                "position must be 1 to {n} (the track's number of sequences)"
            )));
        }
        let moved = all.remove(index);
        all.insert(usize::try_from(p - 1).unwrap_or(0), moved);
    }
    // Positions 1..n in the new order; only the rows whose values changed are written.
    for (i, s) in all.iter_mut().enumerate() {
        s.position = i64::try_from(i).unwrap_or(i64::MAX) + 1;
        if old.iter().find(|o| o.id == s.id) != Some(s) {
            sequences::update(&mut tx, s).await?;
        }
    }
    let after = all
        .iter()
        .find(|s| s.slug == slug)
        .cloned()
        .ok_or_else(|| ApiError::internal("the edited sequence vanished"))?;
    let name = match (before.retired, after.retired) {
        (false, true) => "sequence.retire",
        (true, false) => "sequence.unretire",
        _ => "sequence.update",
    };
    let action = Action::new(name, Some(&track.slug), slug).diff(&before, &after);
    audit::record(&mut tx, actor, state.now(), action).await?;
    tx.commit().await?;
    state.boards_changed().await;
    Ok(after)
}

/// Deletes a sequence that has no results (one with results can be retired instead).
///
/// # Errors
/// 404, 409 when it has results or the track is archived.
pub async fn delete_sequence(
    state: &AppState,
    actor: &Actor,
    track: &TrackRow,
    slug: &str,
) -> ApiResult<()> {
    check_writable(track)?;
    let seq = sequence_of(state, track, slug).await?;
    let mut tx = state.db.begin_write().await?;
    let results = sequences::result_count(&mut tx, seq.id).await?;
    if results > 0 {
        return Err(ApiError::Conflict(format!(
            "sequence '{slug}' has results: retire it instead ({{\"retired\": true}}), which keeps them"
        )));
    }
    sequences::delete(&mut tx, seq.id).await?;
    let action = Action::new("sequence.delete", Some(&track.slug), slug).change(
        serde_json::to_value(&seq).map_err(ApiError::internal)?,
        serde_json::Value::Null,
    );
    audit::record(&mut tx, actor, state.now(), action).await?;
    tx.commit().await?;
    state.boards_changed().await;
    Ok(())
}

/// Replaces a sequence's ground truth with a new file, validated like a new one, then
/// rescores the track. The old file stays in the store and the results scored against it
/// stay in each submission's result history; the audit log records both files' hashes.
/// Returns the sequence and how many submissions were queued.
///
/// # Errors
/// 404, 409 for an archived track, 422 for a bad file.
pub async fn replace_ground_truth(
    state: &AppState,
    actor: &Actor,
    track: &TrackRow,
    slug: &str,
    files: GroundTruthForm,
) -> ApiResult<(SequenceRow, usize)> {
    check_writable(track)?;
    let mut seq = sequence_of(state, track, slug).await?;
    let GroundTruthForm { format, gt, times } = files;
    let stored = store_ground_truth(state, track, format, gt, times).await?;
    let before = StoredGroundTruth::of(&seq);
    stored.write_to(&mut seq);
    let mut tx = state.db.begin_write().await?;
    sequences::replace_ground_truth(&mut tx, &seq).await?;
    let action = Action::new("sequence.replace_ground_truth", Some(&track.slug), slug)
        .diff(&before, &StoredGroundTruth::of(&seq));
    audit::record(&mut tx, actor, state.now(), action).await?;
    tx.commit().await?;
    let queued = rescore_track(state, actor, track).await?;
    Ok((seq, queued))
}

/// Deletes a track that has no submissions, with its sequences, announcements and rules
/// acceptances (the audit log keeps its entries, and records the track's settings).
///
/// # Errors
/// 409 when it has submissions (archive it instead).
pub async fn delete_track(state: &AppState, actor: &Actor, track: &TrackRow) -> ApiResult<()> {
    let mut tx = state.db.begin_write().await?;
    if !tracks::delete_unused(&mut tx, track.id).await? {
        return Err(ApiError::Conflict(format!(
            "track '{}' has submissions: archive it instead (archived: true), which keeps them",
            track.slug
        )));
    }
    let action = Action::new("track.delete", Some(&track.slug), &track.slug).change(
        serde_json::to_value(track).map_err(ApiError::internal)?,
        serde_json::Value::Null,
    );
    audit::record(&mut tx, actor, state.now(), action).await?;
    tx.commit().await?;
    state.boards_changed().await;
    Ok(())
}

/// A new track with `track`'s settings and texts under a new slug and name, hidden (so that
/// its sequences can be added before anyone sees it), not archived, without sequences.
///
/// # Errors
/// 422 for a bad slug or name, 409 for a taken slug.
pub async fn clone_track(
    state: &AppState,
    actor: &Actor,
    track: &TrackRow,
    slug: String,
    name: String,
) -> ApiResult<TrackRow> {
    check_slug("track", &slug)?;
    let mut t = TrackRow {
        id: 0,
        slug,
        visibility: Visibility::Hidden,
        archived: false,
        created_at: state.now(),
        ..track.clone()
    };
    apply(
        &mut t,
        TrackSettings {
            name: Some(name),
            ..TrackSettings::default()
        },
    )?;
    let mut tx = state.db.begin_write().await?;
    if tracks::by_slug(&mut tx, &t.slug).await?.is_some() {
        return Err(ApiError::Conflict(format!("track '{}' exists", t.slug)));
    }
    t.id = tracks::insert(&mut tx, &t).await?;
    let action = Action::new("track.clone", Some(&t.slug), &t.slug).change(
        serde_json::json!({"from": track.slug}),
        serde_json::to_value(&t).map_err(ApiError::internal)?,
    );
    audit::record(&mut tx, actor, state.now(), action).await?;
    tx.commit().await?;
    Ok(t)
}
