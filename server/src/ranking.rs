//! Leaderboard ranking (SPEC 3.7), in one place: every table, export and page is built from
//! [`leaderboard`].
//!
//! - An entry is a team's counted submission: `best` (complete before incomplete, then the
//!   primary metric, then the earlier) or `latest` (the newest `done` one).
//! - A missing or failed sequence makes the entry incomplete: no ATE for it (left out of the
//!   ATE average) and R_p = R_r = 0 (kept in the robustness averages).
//! - Averages: mean, or weighted by GT path length (`length_weighted`).
//! - Ranks: complete entries before incomplete ones; ATE ascending (`ate_rank`); R_p
//!   descending, ties by R_r (`robustness_rank`); `rank` is the rank under the track's primary
//!   metric, which also orders the table. Equal values share a rank (1, 2, 2, 4); on equal
//!   values the earlier submission is listed first. Ranks use full precision, also where the
//!   numbers are shown rounded.

use std::cmp::Ordering;
use std::collections::HashMap;
use std::sync::Arc;

use crate::db::results::ResultRow;
use crate::db::sequences::SequenceRow;
use crate::db::submissions::SubmissionRow;
use crate::db::tracks::TrackRow;
use crate::domain::{Averaging, CountedEntry, Phase, PrimaryMetric, ResultStatus};
use slamboard_evaluator::RobustnessMode;

/// Headline numbers of one sequence of an entry.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct SequenceScore {
    pub ate: f64,
    pub r_p: f64,
    pub r_r: f64,
}

/// What one scoring of a submission scored, per sequence: all the ranking needs of its
/// results. A scoring's results never change once committed (a rescore makes a new
/// scoring), so these are kept between builds ([`crate::candidates`]).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Scores {
    /// The mode its R_p / R_r were computed in (COMPAT.md), where known.
    pub robustness_mode: Option<RobustnessMode>,
    /// By sequence id, ascending; `None` for a failed sequence (a missing one is absent).
    by_sequence: Box<[(i64, Option<SequenceScore>)]>,
}

impl Scores {
    /// From `(sequence id, status, ate, r_p, r_r)` of a scoring's results, in any order. A
    /// result counts as scored when it is `done` with an ATE (a missing R_p / R_r is 0).
    pub fn new(
        robustness_mode: Option<RobustnessMode>,
        results: impl IntoIterator<Item = (i64, ResultStatus, Option<f64>, Option<f64>, Option<f64>)>,
    ) -> Self {
        let mut by_sequence: Vec<(i64, Option<SequenceScore>)> = results
            .into_iter()
            .map(|(q, status, ate, r_p, r_r)| {
                let score = match (status, ate) {
                    (ResultStatus::Done, Some(ate)) => Some(SequenceScore {
                        ate,
                        r_p: r_p.unwrap_or(0.0),
                        r_r: r_r.unwrap_or(0.0),
                    }),
                    _ => None,
                };
                (q, score)
            })
            .collect();
        by_sequence.sort_by_key(|&(q, _)| q);
        Self {
            robustness_mode,
            by_sequence: by_sequence.into_boxed_slice(),
        }
    }

    /// From a submission's current results (the scoring's mode is not in them).
    pub fn of_results<'a>(results: impl IntoIterator<Item = &'a ResultRow>) -> Self {
        Self::new(
            None,
            results
                .into_iter()
                .map(|r| (r.sequence_id, r.status, r.ate, r.r_p, r.r_r)),
        )
    }

    /// The numbers of sequence `q`: `None` when it failed or has no result.
    pub fn get(&self, q: i64) -> Option<SequenceScore> {
        self.by_sequence
            .binary_search_by_key(&q, |&(id, _)| id)
            .ok()
            .and_then(|i| self.by_sequence[i].1)
    }

    /// True when one of `seqs` scored (the test of an entry of the public table).
    pub fn scored_on(&self, seqs: &[SequenceRow]) -> bool {
        seqs.iter().any(|q| self.get(q.id).is_some())
    }

    /// How many results the scoring has (scored or failed).
    pub fn len(&self) -> usize {
        self.by_sequence.len()
    }

    /// True when the scoring has no result.
    pub fn is_empty(&self) -> bool {
        self.by_sequence.is_empty()
    }
}

/// A submission as the ranking sees it: who made it and when, whether it was selected, and
/// its current scores. The leaderboard's candidates of a track are held so between builds;
/// the full submission row is read only for the entries that make the table.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    pub id: String,
    pub team_id: i64,
    pub created_at: i64,
    pub selected: bool,
    pub post_challenge: bool,
    pub scores: Arc<Scores>,
}

impl Candidate {
    /// The candidate of `sub` with `scores`.
    pub fn of(sub: &SubmissionRow, scores: Arc<Scores>) -> Self {
        Self {
            id: sub.id.clone(),
            team_id: sub.team_id,
            created_at: sub.created_at,
            selected: sub.selected,
            post_challenge: sub.post_challenge,
            scores,
        }
    }
}

/// One row of a leaderboard: the ranked numbers of an entry and its submission (`S`: the
/// full row for the tables, a [`Candidate`] straight out of [`leaderboard`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Row<S = SubmissionRow> {
    pub rank: usize,
    pub ate_rank: usize,
    pub robustness_rank: usize,
    /// SPEC 3.9: 1 + the entries of the table significantly better on ATE / R_p; `None`
    /// when the track's `significance_alpha` is 0.
    pub ate_rank_ub: Option<usize>,
    pub robustness_rank_ub: Option<usize>,
    /// Not significantly apart from the row above on the primary metric (SPEC 3.9; false
    /// for the first row and when the rank bounds are off).
    pub tied_above: bool,
    pub complete: bool,
    /// Mean ATE over the present sequences, metres; `None` when none is present.
    pub ate: Option<f64>,
    pub r_p: f64,
    pub r_r: f64,
    /// In the track's sequence order; `None` for a missing or failed sequence.
    pub sequences: Vec<Option<SequenceScore>>,
    pub submission: S,
    /// How many of the team's submissions were candidates (scored, not hidden) on the track.
    pub entries: usize,
}

impl<S> Row<S> {
    /// The same row with another form of its submission.
    pub fn with<T>(self, submission: T) -> Row<T> {
        Row {
            rank: self.rank,
            ate_rank: self.ate_rank,
            robustness_rank: self.robustness_rank,
            ate_rank_ub: self.ate_rank_ub,
            robustness_rank_ub: self.robustness_rank_ub,
            tied_above: self.tied_above,
            complete: self.complete,
            ate: self.ate,
            r_p: self.r_p,
            r_r: self.r_r,
            sequences: self.sequences,
            submission,
            entries: self.entries,
        }
    }
}

struct Entry {
    complete: bool,
    ate: Option<f64>,
    r_p: f64,
    r_r: f64,
    sequences: Vec<Option<SequenceScore>>,
    submission: Candidate,
}

/// The track-level numbers of one submission, as its leaderboard row would show them.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    pub complete: bool,
    pub ate: Option<f64>,
    pub r_p: f64,
    pub r_r: f64,
}

/// Summarises one submission's results (the submission page uses the leaderboard's rules).
pub fn summarize(
    track: &TrackRow,
    seqs: &[SequenceRow],
    sub: &SubmissionRow,
    results: &[ResultRow],
) -> Summary {
    let scores = Scores::of_results(results.iter().filter(|r| r.submission_id == sub.id));
    let e = entry(track, seqs, Candidate::of(sub, Arc::new(scores)));
    Summary {
        complete: e.complete,
        ate: e.ate,
        r_p: e.r_p,
        r_r: e.r_r,
    }
}

fn weighted_mean(values: impl Iterator<Item = (f64, f64)>) -> Option<f64> {
    let (mut sum, mut weights) = (0.0, 0.0);
    for (v, w) in values {
        sum += v * w;
        weights += w;
    }
    (weights > 0.0).then(|| sum / weights)
}

fn entry(track: &TrackRow, seqs: &[SequenceRow], sub: Candidate) -> Entry {
    let sequences: Vec<Option<SequenceScore>> = seqs.iter().map(|q| sub.scores.get(q.id)).collect();
    let weight = |q: &SequenceRow| match track.averaging {
        Averaging::LengthWeighted => q.length_m.max(0.0),
        Averaging::Mean => 1.0,
    };
    let ate = weighted_mean(
        seqs.iter()
            .zip(&sequences)
            .filter_map(|(q, s)| s.map(|s| (s.ate, weight(q)))),
    );
    let rob = |f: fn(&SequenceScore) -> f64| {
        weighted_mean(
            seqs.iter()
                .zip(&sequences)
                .map(|(q, s)| (s.as_ref().map_or(0.0, f), weight(q))),
        )
        .unwrap_or(0.0)
    };
    Entry {
        complete: sequences.iter().all(Option::is_some),
        ate,
        r_p: rob(|s| s.r_p),
        r_r: rob(|s| s.r_r),
        sequences,
        submission: sub,
    }
}

fn by_ate(a: &Entry, b: &Entry) -> Ordering {
    b.complete
        .cmp(&a.complete)
        .then_with(|| match (a.ate, b.ate) {
            (Some(x), Some(y)) => x.total_cmp(&y),
            (Some(_), None) => Ordering::Less,
            (None, Some(_)) => Ordering::Greater,
            (None, None) => Ordering::Equal,
        })
}

fn by_robustness(a: &Entry, b: &Entry) -> Ordering {
    b.complete
        .cmp(&a.complete)
        .then_with(|| b.r_p.total_cmp(&a.r_p))
        .then_with(|| b.r_r.total_cmp(&a.r_r))
}

fn by_rotation(a: &Entry, b: &Entry) -> Ordering {
    b.complete
        .cmp(&a.complete)
        .then_with(|| b.r_r.total_cmp(&a.r_r))
        .then_with(|| b.r_p.total_cmp(&a.r_p))
}

fn primary(track: &TrackRow) -> fn(&Entry, &Entry) -> Ordering {
    match track.primary_metric {
        PrimaryMetric::Ate => by_ate,
        PrimaryMetric::RP => by_robustness,
        PrimaryMetric::RR => by_rotation,
    }
}

fn earlier(a: &Entry, b: &Entry) -> Ordering {
    a.submission.created_at.cmp(&b.submission.created_at)
}

/// Competition ranks (1, 2, 2, 4) of `entries` under `cmp`, indexed like `entries`.
/// SPEC 3.9's rank bounds of the entries on ATE (over the sequences both have) and R_p (over
/// every sequence, 0 where missing or failed), at full precision, and whether each entry is
/// not significantly apart from the one before it (in table order) on the primary metric;
/// `None` (and no ties) when the track's `significance_alpha` is 0.
fn rank_bounds(
    track: &TrackRow,
    entries: &[Entry],
) -> (Option<Vec<usize>>, Option<Vec<usize>>, Vec<bool>) {
    use crate::significance::{Better, paired_p, rank_bounds};
    let alpha = track.significance_alpha;
    if alpha <= 0.0 {
        return (None, None, Vec::new());
    }
    let ate: Vec<Vec<Option<f64>>> = entries
        .iter()
        .map(|e| e.sequences.iter().map(|s| s.map(|s| s.ate)).collect())
        .collect();
    let r_p: Vec<Vec<Option<f64>>> = entries
        .iter()
        .map(|e| {
            e.sequences
                .iter()
                .map(|s| Some(s.map_or(0.0, |s| s.r_p)))
                .collect()
        })
        .collect();
    let primary = match track.primary_metric {
        PrimaryMetric::Ate => &ate,
        PrimaryMetric::RP | PrimaryMetric::RR => &r_p,
    };
    let tied = (0..entries.len())
        .map(|i| i > 0 && paired_p(&primary[i - 1], &primary[i]) >= alpha)
        .collect();
    (
        Some(rank_bounds(&ate, Better::Lower, alpha)),
        Some(rank_bounds(&r_p, Better::Higher, alpha)),
        tied,
    )
}

fn ranks(entries: &[Entry], cmp: fn(&Entry, &Entry) -> Ordering) -> Vec<usize> {
    let mut order: Vec<usize> = (0..entries.len()).collect();
    order.sort_by(|&i, &j| cmp(&entries[i], &entries[j]));
    let mut out = vec![0; entries.len()];
    for (pos, &i) in order.iter().enumerate() {
        out[i] = if pos > 0 && cmp(&entries[order[pos - 1]], &entries[i]) == Ordering::Equal {
            out[order[pos - 1]]
        } else {
            pos + 1
        };
    }
    out
}

/// The order of a table's rows: the primary metric, then the earlier submission, then the id.
fn table_order(cmp: fn(&Entry, &Entry) -> Ordering, a: &Entry, b: &Entry) -> Ordering {
    cmp(a, b)
        .then_with(|| earlier(a, b))
        .then_with(|| a.submission.id.cmp(&b.submission.id))
}

/// True when `e` is its team's counted entry instead of `cur` (the track's `counted_entry`:
/// the latest, the best, or the best selected one, else the best on `choose`).
fn counts_instead(track: &TrackRow, choose: &[SequenceRow], e: &Entry, cur: &Entry) -> bool {
    let cmp = primary(track);
    let better = |a: &Entry, b: &Entry| cmp(a, b).then_with(|| earlier(a, b)) == Ordering::Less;
    match track.counted_entry {
        CountedEntry::Latest => {
            (e.submission.created_at, &e.submission.id)
                > (cur.submission.created_at, &cur.submission.id)
        }
        CountedEntry::Best => better(e, cur),
        CountedEntry::Selected => match (e.submission.selected, cur.submission.selected) {
            (true, false) => true,
            (false, true) => false,
            (true, true) => better(e, cur),
            (false, false) => better(
                &entry(track, choose, e.submission.clone()),
                &entry(track, choose, cur.submission.clone()),
            ),
        },
    }
}

/// One change of a table's leader (its first row), for the progress figure of a track page.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Lead {
    /// When this entry took the lead: the submission time of the candidate whose arrival
    /// changed the first row (milliseconds).
    pub at: i64,
    pub submission_id: String,
    /// The leader's value of the track's primary metric (mean ATE, R_p or R_r), full precision.
    pub value: Option<f64>,
    pub complete: bool,
    /// Its team and method (filled in with the table's texts).
    pub team: String,
    pub method: String,
}

/// The leaders of a table over time: `candidates` replayed in submission order, each team's
/// counted entry chosen as [`leaderboard`] chooses it, and a [`Lead`] each time another
/// submission heads the table. Linear in the candidates, except when the leading team's own
/// entry changes (the table is searched again then).
pub fn leaders(
    track: &TrackRow,
    seqs: &[SequenceRow],
    choose: &[SequenceRow],
    candidates: &[Candidate],
) -> Vec<Lead> {
    let cmp = primary(track);
    let mut order: Vec<&Candidate> = candidates.iter().collect();
    order.sort_by(|a, b| (a.created_at, &a.id).cmp(&(b.created_at, &b.id)));
    let mut counted: HashMap<i64, Entry> = HashMap::new();
    let mut leader: Option<i64> = None;
    let mut out: Vec<Lead> = Vec::new();
    for c in order {
        let e = entry(track, seqs, c.clone());
        let team = c.team_id;
        if counted
            .get(&team)
            .is_some_and(|cur| !counts_instead(track, choose, &e, cur))
        {
            continue;
        }
        counted.insert(team, e);
        let next = match leader {
            Some(l) if l != team => {
                if table_order(cmp, &counted[&team], &counted[&l]) == Ordering::Less {
                    team
                } else {
                    l
                }
            }
            // The leading team's entry changed (or the first arrived): search the table.
            _ => counted
                .iter()
                .min_by(|a, b| table_order(cmp, a.1, b.1))
                .map_or(team, |(t, _)| *t),
        };
        leader = Some(next);
        let head = &counted[&next];
        if out
            .last()
            .is_none_or(|l| l.submission_id != head.submission.id)
        {
            out.push(Lead {
                at: c.created_at,
                submission_id: head.submission.id.clone(),
                value: match track.primary_metric {
                    PrimaryMetric::Ate => head.ate,
                    PrimaryMetric::RP => Some(head.r_p),
                    PrimaryMetric::RR => Some(head.r_r),
                },
                complete: head.complete,
                team: String::new(),
                method: String::new(),
            });
        }
    }
    out
}

/// The ranked table of a track from its candidates (`done`, not hidden submissions, any
/// order), on `seqs`. `choose` are the sequences that pick the entry of a team that
/// selected none where `counted_entry` is `selected` (the public ones). One pass over the
/// candidates (each team's counted entry), then a sort of the entries: linear in the
/// candidates, `n log n` in the teams.
pub fn leaderboard(
    track: &TrackRow,
    seqs: &[SequenceRow],
    choose: &[SequenceRow],
    candidates: Vec<Candidate>,
) -> Vec<Row<Candidate>> {
    let cmp = primary(track);
    // The counted entry of each team.
    let mut best: HashMap<i64, Entry> = HashMap::new();
    let mut counts: HashMap<i64, usize> = HashMap::new();
    for sub in candidates {
        let e = entry(track, seqs, sub);
        let team = e.submission.team_id;
        *counts.entry(team).or_default() += 1;
        if best
            .get(&team)
            .is_none_or(|cur| counts_instead(track, choose, &e, cur))
        {
            best.insert(team, e);
        }
    }
    let mut entries: Vec<Entry> = best.into_values().collect();
    entries.sort_by(|a, b| table_order(cmp, a, b));
    let (rank, ate_rank, rob_rank) = (
        ranks(&entries, cmp),
        ranks(&entries, by_ate),
        ranks(&entries, by_robustness),
    );
    let (ate_ub, rob_ub, tied) = rank_bounds(track, &entries);
    entries
        .into_iter()
        .enumerate()
        .map(|(i, e)| Row {
            rank: rank[i],
            ate_rank: ate_rank[i],
            robustness_rank: rob_rank[i],
            ate_rank_ub: ate_ub.as_ref().map(|u| u[i]),
            robustness_rank_ub: rob_ub.as_ref().map(|u| u[i]),
            tied_above: tied.get(i).copied().unwrap_or(false),
            complete: e.complete,
            ate: e.ate,
            r_p: e.r_p,
            r_r: e.r_r,
            sequences: e.sequences,
            entries: counts.get(&e.submission.team_id).copied().unwrap_or(1),
            submission: e.submission,
        })
        .collect()
}

/// [`leaderboard`] of full submission rows and their current results (any order).
pub fn leaderboard_of(
    track: &TrackRow,
    seqs: &[SequenceRow],
    choose: &[SequenceRow],
    subs: Vec<SubmissionRow>,
    results: &[ResultRow],
) -> Vec<Row> {
    let mut by_sub: HashMap<&str, Vec<&ResultRow>> = HashMap::new();
    for r in results {
        by_sub.entry(r.submission_id.as_str()).or_default().push(r);
    }
    let candidates = subs
        .iter()
        .map(|s| {
            let scores =
                Scores::of_results(by_sub.get(s.id.as_str()).into_iter().flatten().copied());
            Candidate::of(s, Arc::new(scores))
        })
        .collect();
    let mut full: HashMap<String, SubmissionRow> =
        subs.into_iter().map(|s| (s.id.clone(), s)).collect();
    leaderboard(track, seqs, choose, candidates)
        .into_iter()
        .filter_map(|row| {
            let sub = full.remove(&row.submission.id)?;
            Some(row.with(sub))
        })
        .collect()
}

/// A track's ranked table and the entries left out of it.
#[derive(Debug, Clone)]
pub struct Board {
    /// The phase it ranks, and the sequences of that phase (its columns).
    pub phase: Phase,
    pub seqs: Vec<SequenceRow>,
    /// Submissions after the close of a `post_challenge` track, ranked among themselves.
    pub post_challenge: Vec<Row>,
    /// The table stopped changing for the freeze (what the reader sees of it).
    pub frozen: bool,
    /// How many of the track's sequences are private (in the columns or not).
    pub private: usize,
    pub rows: Vec<Row>,
    /// Candidates scored under another robustness mode than the track's (COMPAT.md): never
    /// ranked with the others; they are queued again and return once rescored.
    pub stale: Vec<StaleJson>,
    /// The table's leaders over time ([`leaders`]); empty but for the public phase.
    pub progress: Vec<Lead>,
}

/// A submission left out of the table because its numbers come from another robustness mode.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize, PartialEq, utoipa::ToSchema)]
pub struct StaleJson {
    pub team: String,
    pub method: String,
    pub submission_id: String,
    /// The mode its current results were computed in.
    #[schema(value_type = String)]
    pub robustness_mode: RobustnessMode,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn track(primary: &str, counted: &str, averaging: &str) -> TrackRow {
        let mut t = crate::tracks::default_track("t".into(), 0);
        t.id = 1;
        t.primary_metric = primary.parse().expect("a primary metric");
        t.counted_entry = counted.parse().expect("a counted entry");
        t.averaging = averaging.parse().expect("an averaging");
        t
    }

    fn seqs() -> Vec<SequenceRow> {
        (1..=2)
            .map(|i| SequenceRow {
                id: i,
                track_id: 1,
                slug: format!("s{i}"),
                name: String::new(),
                category: String::new(),
                description: String::new(),
                gt_format: slamboard_evaluator::formats::Format::Tum,
                gt_sha256: String::new(),
                times_sha256: None,
                poses: 10,
                duration_s: None,
                length_m: if i == 1 { 100.0 } else { 300.0 },
                created_at: 0,
                split: crate::domain::Split::Public,
                position: 0,
                retired: false,
                data_url: String::new(),
            })
            .collect()
    }

    fn sub(id: &str, team: i64, at: i64) -> SubmissionRow {
        SubmissionRow {
            id: id.into(),
            track_id: 1,
            track_slug: "t".into(),
            team_id: team,
            team_name: format!("team{team}"),
            user_id: 1,
            metadata: crate::db::submissions::Metadata {
                method: id.into(),
                ..Default::default()
            },
            status: crate::domain::SubmissionStatus::Done,
            error: None,
            hidden: false,
            baseline: false,
            flagged: false,
            created_at: at,
            started_at: None,
            finished_at: None,
            evaluator_version: None,
            selected: false,
            post_challenge: false,
            withdrawn: false,
        }
    }

    fn res(sub: &str, seq: i64, ate: f64, r: f64) -> ResultRow {
        ResultRow {
            submission_id: sub.into(),
            sequence_id: seq,
            slug: format!("s{seq}"),
            status: ResultStatus::Done,
            error: None,
            error_detail: None,
            ate: Some(ate),
            r_p: Some(r),
            r_r: Some(r),
            report: None,
        }
    }

    #[test]
    fn incomplete_entries_rank_after_complete_ones_and_count_zero_robustness() {
        let subs = vec![sub("a", 1, 1), sub("b", 2, 2)];
        // b is far better on s1 but lacks s2.
        let results = vec![
            res("a", 1, 0.5, 0.5),
            res("a", 2, 0.5, 0.5),
            res("b", 1, 0.01, 0.99),
        ];
        let rows = leaderboard_of(
            &track("ate", "best", "mean"),
            &seqs(),
            &seqs(),
            subs,
            &results,
        );
        assert_eq!(rows[0].submission.id, "a");
        assert_eq!(
            (rows[1].complete, rows[1].ate, rows[1].r_p),
            (false, Some(0.01), 0.495)
        );
        assert_eq!(
            (rows[1].rank, rows[1].ate_rank, rows[1].robustness_rank),
            (2, 2, 2)
        );
        assert_eq!(rows[1].sequences[1], None);
    }

    /// Candidates of `(id, team, time, ate)` on both sequences.
    fn candidates(list: &[(&str, i64, i64, f64)]) -> Vec<Candidate> {
        list.iter()
            .map(|&(id, team, at, ate)| {
                let results = [res(id, 1, ate, 0.5), res(id, 2, ate, 0.5)];
                Candidate::of(
                    &sub(id, team, at),
                    Arc::new(Scores::of_results(results.iter())),
                )
            })
            .collect()
    }

    #[test]
    fn the_leaders_over_time_follow_the_table_s_first_row_as_submissions_arrive() {
        let list = [
            ("a1", 1, 10, 0.5),
            ("b1", 2, 20, 0.4),  // b leads
            ("a2", 1, 30, 0.45), // a improves, still behind b
            ("a3", 1, 40, 0.3),  // a leads again
            ("b2", 2, 50, 0.35),
        ];
        let leads = |counted: &str| -> Vec<(i64, String, Option<f64>)> {
            leaders(
                &track("ate", counted, "mean"),
                &seqs(),
                &seqs(),
                &candidates(&list),
            )
            .into_iter()
            .map(|l| (l.at, l.submission_id, l.value))
            .collect()
        };
        let expect = |v: &[(i64, &str, f64)]| -> Vec<(i64, String, Option<f64>)> {
            v.iter()
                .map(|&(t, id, x)| (t, id.to_owned(), Some(x)))
                .collect()
        };
        assert_eq!(
            leads("best"),
            expect(&[(10, "a1", 0.5), (20, "b1", 0.4), (40, "a3", 0.3)])
        );
        // Counting each team's latest: a's worse a2 replaces a1 (b1 still leads); b's
        // latest b2 is behind a3.
        assert_eq!(
            leads("latest"),
            expect(&[(10, "a1", 0.5), (20, "b1", 0.4), (40, "a3", 0.3)])
        );
        // The leader's own worse submission hands the lead on where the latest counts.
        let list = [("a1", 1, 10, 0.2), ("b1", 2, 20, 0.4), ("a2", 1, 30, 0.9)];
        let got: Vec<_> = leaders(
            &track("ate", "latest", "mean"),
            &seqs(),
            &seqs(),
            &candidates(&list),
        )
        .into_iter()
        .map(|l| (l.at, l.submission_id))
        .collect();
        assert_eq!(got, [(10, "a1".to_owned()), (30, "b1".to_owned())]);
        // The final leader is the table's first row.
        let table = leaderboard(
            &track("ate", "latest", "mean"),
            &seqs(),
            &seqs(),
            candidates(&list),
        );
        assert_eq!(table[0].submission.id, "b1");
        assert!(leaders(&track("ate", "best", "mean"), &seqs(), &seqs(), &[]).is_empty());
    }

    #[test]
    fn equal_values_share_a_rank_and_the_earlier_is_listed_first() {
        let subs = vec![sub("late", 2, 20), sub("early", 1, 10), sub("worse", 3, 5)];
        let results = vec![
            res("late", 1, 0.1, 0.9),
            res("late", 2, 0.1, 0.9),
            res("early", 1, 0.1, 0.9),
            res("early", 2, 0.1, 0.9),
            res("worse", 1, 0.2, 0.8),
            res("worse", 2, 0.2, 0.8),
        ];
        let rows = leaderboard_of(
            &track("ate", "best", "mean"),
            &seqs(),
            &seqs(),
            subs,
            &results,
        );
        let ids: Vec<_> = rows
            .iter()
            .map(|r| (r.submission.id.as_str(), r.rank))
            .collect();
        assert_eq!(ids, vec![("early", 1), ("late", 1), ("worse", 3)]);
    }

    #[test]
    fn best_and_latest_choose_different_entries_per_team() {
        let subs = vec![sub("good", 1, 1), sub("newer", 1, 2)];
        let results = vec![
            res("good", 1, 0.1, 0.9),
            res("good", 2, 0.1, 0.9),
            res("newer", 1, 0.3, 0.7),
            res("newer", 2, 0.3, 0.7),
        ];
        let best = leaderboard_of(
            &track("ate", "best", "mean"),
            &seqs(),
            &seqs(),
            subs.clone(),
            &results,
        );
        assert_eq!(best.len(), 1);
        assert_eq!(best[0].submission.id, "good");
        let latest = leaderboard_of(
            &track("ate", "latest", "mean"),
            &seqs(),
            &seqs(),
            subs.clone(),
            &results,
        );
        assert_eq!(latest[0].submission.id, "newer");
        // Selected: the selected one counts even when it is worse; with none selected, the
        // best on the `choose` sequences (here the second only, where "newer" is better).
        let mut picked = subs.clone();
        picked[1].selected = true;
        let selected = leaderboard_of(
            &track("ate", "selected", "mean"),
            &seqs(),
            &seqs(),
            picked,
            &results,
        );
        assert_eq!(selected[0].submission.id, "newer");
        let none = leaderboard_of(
            &track("ate", "selected", "mean"),
            &seqs(),
            &seqs(),
            subs,
            &results,
        );
        assert_eq!(none[0].submission.id, "good", "none selected: the best");
    }

    #[test]
    fn primary_metric_orders_the_table_and_length_weighting_weighs_by_path_length() {
        let subs = vec![sub("accurate", 1, 1), sub("robust", 2, 2)];
        let results = vec![
            res("accurate", 1, 0.1, 0.5),
            res("accurate", 2, 0.1, 0.5),
            res("robust", 1, 0.3, 0.9),
            res("robust", 2, 0.5, 0.9),
        ];
        let rows = leaderboard_of(
            &track("r_p", "best", "length_weighted"),
            &seqs(),
            &seqs(),
            subs,
            &results,
        );
        assert_eq!(rows[0].submission.id, "robust");
        assert_eq!(
            (rows[0].rank, rows[0].ate_rank, rows[0].robustness_rank),
            (1, 2, 1)
        );
        // (0.3 * 100 + 0.5 * 300) / 400
        assert!((rows[0].ate.expect("present") - 0.45).abs() < 1e-12);
    }
}
