//! Tracks and their settings (SPEC 2, 3.8).

use crate::db::{Ex, Tx};
use slamboard_evaluator::{AlignMode, Params, RobustnessMode};

use crate::domain::{Averaging, CountedEntry, Diagnostics, PrimaryMetric, Visibility};

/// A row of `tracks`: every setting of a track.
#[derive(Debug, Clone, PartialEq, sqlx::FromRow, serde::Serialize)]
pub struct TrackRow {
    pub id: i64,
    pub slug: String,
    pub name: String,
    pub description: String,
    pub modality: String,
    pub opens_at: Option<i64>,
    pub closes_at: Option<i64>,
    pub visibility: Visibility,
    pub leaderboard_visibility: Visibility,
    pub daily_limit: Option<i64>,
    pub total_limit: Option<i64>,
    pub primary_metric: PrimaryMetric,
    pub counted_entry: CountedEntry,
    pub diagnostics: Diagnostics,
    pub averaging: Averaging,
    #[sqlx(try_from = "String")]
    pub align: AlignMode,
    pub max_diff: f64,
    pub dt: f64,
    pub gap_max: f64,
    pub max_poses: i64,
    /// Least coverage (SPEC 3.6, 0-1) at which a sequence is scored.
    pub min_coverage: f64,
    /// SPEC 3.6's robustness or an official script's (COMPAT.md).
    #[sqlx(try_from = "String")]
    pub robustness_mode: RobustnessMode,
    /// Markdown shown on the track page, `/rules` and `/evaluation`.
    pub overview: String,
    pub rules: String,
    pub evaluation: String,
    /// How to submit (API field `submission`).
    pub submission_text: String,
    /// Teams must accept the rules before an upload.
    pub require_rules: bool,
    /// When private sequences are shown and the final leaderboard opens (`None`: at
    /// `closes_at`; with neither, never).
    pub reveal_at: Option<i64>,
    pub final_ranking: crate::domain::FinalRanking,
    /// How many submissions a team may select (`counted_entry = selected`).
    pub max_selected: i64,
    /// Submissions after `closes_at` are accepted, marked and ranked apart.
    pub post_challenge: bool,
    /// The public table stops changing this many hours before `closes_at`.
    pub freeze_hours: f64,
    /// SPEC 3.9: the level below which a rank difference is significant; 0 turns the rank
    /// bounds off.
    pub significance_alpha: f64,
    /// Read-only: still public, takes no submissions and no setting changes but this flag.
    pub archived: bool,
    pub created_at: i64,
}

impl TrackRow {
    /// The evaluator parameters of this track.
    pub fn params(&self) -> Params {
        Params {
            align: self.align,
            max_diff: self.max_diff,
            dt: self.dt,
            gap_max: self.gap_max,
            max_poses: usize::try_from(self.max_poses).unwrap_or(usize::MAX),
            robustness_mode: self.robustness_mode,
        }
    }

    /// True when the public may see the track.
    pub fn is_public(&self) -> bool {
        self.visibility == Visibility::Public
    }

    /// True when the public may see the track's leaderboard.
    pub fn leaderboard_is_public(&self) -> bool {
        self.leaderboard_visibility == Visibility::Public
    }

    /// True when participants get the full report (GT is public for this track).
    pub fn full_diagnostics(&self) -> bool {
        self.diagnostics == Diagnostics::Full
    }

    /// The start of the freeze (`freeze_hours` before `closes_at`), when there is one.
    pub fn freeze_start(&self) -> Option<i64> {
        self.closes_at
            .filter(|_| self.freeze_hours > 0.0)
            .map(|c| c - (self.freeze_hours * 3_600_000.0) as i64)
    }

    /// True while the public table is frozen: from [`Self::freeze_start`] to `closes_at`.
    pub fn frozen(&self, now: i64) -> bool {
        match (self.freeze_start(), self.closes_at) {
            (Some(f), Some(c)) => now >= f && now < c,
            _ => false,
        }
    }

    /// When the private sequences are revealed: `reveal_at`, else `closes_at`.
    pub fn reveal_time(&self) -> Option<i64> {
        self.reveal_at.or(self.closes_at)
    }

    /// True once the private sequences are revealed (at [`Self::reveal_time`]).
    pub fn revealed(&self, now: i64) -> bool {
        self.reveal_time().is_some_and(|t| now >= t)
    }

    /// The phase a leaderboard shows without `?phase=`: `final` once revealed.
    pub fn default_phase(&self, now: i64) -> crate::domain::Phase {
        if self.revealed(now) {
            crate::domain::Phase::Final
        } else {
            crate::domain::Phase::Public
        }
    }

    /// The sequences a leaderboard of `phase` ranks on: the public ones, or (final) all of
    /// them or the private ones as `final_ranking` says.
    pub fn phase_sequences(
        &self,
        seqs: &[crate::db::sequences::SequenceRow],
        phase: crate::domain::Phase,
    ) -> Vec<crate::db::sequences::SequenceRow> {
        use crate::domain::{FinalRanking, Phase, Split};
        seqs.iter()
            .filter(|s| match (phase, self.final_ranking) {
                (Phase::Public, _) => s.split == Split::Public,
                (Phase::Final, FinalRanking::All) => true,
                (Phase::Final, FinalRanking::Private) => s.split == Split::Private,
            })
            .cloned()
            .collect()
    }

    /// The sequences a reader may see results of: all for organisers and once revealed,
    /// else the public ones.
    pub fn visible_sequences(
        &self,
        seqs: &[crate::db::sequences::SequenceRow],
        organiser: bool,
        now: i64,
    ) -> Vec<crate::db::sequences::SequenceRow> {
        if organiser || self.revealed(now) {
            seqs.to_vec()
        } else {
            self.phase_sequences(seqs, crate::domain::Phase::Public)
        }
    }
}

/// `SELECT <every column> FROM tracks ` followed by the given SQL, as one static string.
macro_rules! select_tracks {
    ($tail:literal) => {
        concat!("SELECT ", "id, slug, name, description, modality, opens_at, closes_at, visibility, leaderboard_visibility, \
    daily_limit, total_limit, primary_metric, counted_entry, diagnostics, averaging, align, max_diff, dt, gap_max, max_poses, min_coverage, robustness_mode, overview, rules, evaluation, submission_text, require_rules, reveal_at, final_ranking, max_selected, post_challenge, freeze_hours, archived, created_at, significance_alpha", " FROM tracks ", $tail)
    };
}

/// Inserts a track (its `id` is ignored) and returns its id. Written as an insert of the
/// identity followed by [`update`], so the settings' column list exists once; call it inside
/// a transaction.
pub async fn insert(tx: &mut Tx, t: &TrackRow) -> Result<i64, sqlx::Error> {
    let id: i64 = dual!(
        &mut *tx,
        sqlx::query_scalar(
            "INSERT INTO tracks (slug, name, created_at) VALUES ($1, $2, $3) RETURNING id",
        )
        .bind(&t.slug)
        .bind(&t.name)
        .bind(t.created_at),
        fetch_one
    )?;
    update(&mut *tx, &TrackRow { id, ..t.clone() }).await?;
    Ok(id)
}

/// Writes every setting of a track (all but `id`, `slug` and `created_at`).
pub async fn update(ex: impl Into<Ex<'_>>, t: &TrackRow) -> Result<(), sqlx::Error> {
    dual!(ex, sqlx::query(
        "UPDATE tracks SET name = $1, description = $2, modality = $3, opens_at = $4, closes_at = $5, visibility = $6, \
         leaderboard_visibility = $7, daily_limit = $8, total_limit = $9, primary_metric = $10, counted_entry = $11, diagnostics = $12, \
         averaging = $13, align = $14, max_diff = $15, dt = $16, gap_max = $17, max_poses = $18, min_coverage = $19, robustness_mode = $20, \
         overview = $21, rules = $22, evaluation = $23, submission_text = $24, require_rules = $25, \
         reveal_at = $26, final_ranking = $27, max_selected = $28, post_challenge = $29, freeze_hours = $30, archived = $31, significance_alpha = $32 WHERE id = $33",
    )
    .bind(&t.name)
    .bind(&t.description)
    .bind(&t.modality)
    .bind(t.opens_at)
    .bind(t.closes_at)
    .bind(t.visibility)
    .bind(t.leaderboard_visibility)
    .bind(t.daily_limit)
    .bind(t.total_limit)
    .bind(t.primary_metric)
    .bind(t.counted_entry)
    .bind(t.diagnostics)
    .bind(t.averaging)
    .bind(t.align.to_string())
    .bind(t.max_diff)
    .bind(t.dt)
    .bind(t.gap_max)
    .bind(t.max_poses)
    .bind(t.min_coverage)
    .bind(t.robustness_mode.name())
    .bind(&t.overview)
    .bind(&t.rules)
    .bind(&t.evaluation)
    .bind(&t.submission_text)
    .bind(t.require_rules)
    .bind(t.reveal_at)
    .bind(t.final_ranking)
    .bind(t.max_selected)
    .bind(t.post_challenge)
    .bind(t.freeze_hours)
    .bind(t.archived)
    .bind(t.significance_alpha)
    .bind(t.id), execute)?;
    Ok(())
}

/// The track with this slug.
pub async fn by_slug(ex: impl Into<Ex<'_>>, slug: &str) -> Result<Option<TrackRow>, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_as(select_tracks!("WHERE slug = $1")).bind(slug),
        fetch_optional
    )
}

/// The track with this id.
pub async fn by_id(ex: impl Into<Ex<'_>>, id: i64) -> Result<Option<TrackRow>, sqlx::Error> {
    dual!(
        ex,
        sqlx::query_as(select_tracks!("WHERE id = $1")).bind(id),
        fetch_optional
    )
}

/// All tracks (or only public ones), in creation order.
pub async fn list(
    ex: impl Into<Ex<'_>>,
    include_hidden: bool,
) -> Result<Vec<TrackRow>, sqlx::Error> {
    let sql = if include_hidden {
        select_tracks!("ORDER BY id")
    } else {
        select_tracks!("WHERE visibility = 'public' ORDER BY id")
    };
    dual!(ex, sqlx::query_as(sql), fetch_all)
}

/// Deletes a track that has no submissions, with its sequences, announcements, rules
/// acceptances and disqualifications (inside `tx`); false when there is no such track or it
/// has submissions.
pub async fn delete_unused(tx: &mut Tx, id: i64) -> Result<bool, sqlx::Error> {
    let used: i64 = dual!(
        &mut *tx,
        sqlx::query_scalar("SELECT COUNT(*) FROM submissions WHERE track_id = $1").bind(id),
        fetch_one
    )?;
    if used > 0 {
        return Ok(false);
    }
    for sql in [
        "DELETE FROM sequences WHERE track_id = $1",
        "DELETE FROM announcements WHERE track_id = $1",
        "DELETE FROM rules_acceptances WHERE track_id = $1",
        "DELETE FROM disqualifications WHERE track_id = $1",
    ] {
        dual!(&mut *tx, sqlx::query(sql).bind(id), execute)?;
    }
    let n = dual!(
        &mut *tx,
        sqlx::query("DELETE FROM tracks WHERE id = $1").bind(id),
        execute
    )?;
    Ok(n > 0)
}
