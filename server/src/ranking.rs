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

use crate::db::results::ResultRow;
use crate::db::sequences::SequenceRow;
use crate::db::submissions::SubmissionRow;
use crate::db::tracks::TrackRow;
use crate::domain::{Averaging, CountedEntry, PrimaryMetric, ResultStatus};

/// Headline numbers of one sequence of an entry.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct SequenceScore {
    pub ate: f64,
    pub r_p: f64,
    pub r_r: f64,
}

/// One row of a leaderboard.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    pub rank: usize,
    pub ate_rank: usize,
    pub robustness_rank: usize,
    pub complete: bool,
    /// Mean ATE over the present sequences, metres; `None` when none is present.
    pub ate: Option<f64>,
    pub r_p: f64,
    pub r_r: f64,
    /// In the track's sequence order; `None` for a missing or failed sequence.
    pub sequences: Vec<Option<SequenceScore>>,
    pub submission: SubmissionRow,
    /// How many of the team's submissions were candidates (scored, not hidden) on the track.
    pub entries: usize,
}

struct Entry {
    complete: bool,
    ate: Option<f64>,
    r_p: f64,
    r_r: f64,
    sequences: Vec<Option<SequenceScore>>,
    submission: SubmissionRow,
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
    let by_key: HashMap<(&str, i64), &ResultRow> = results
        .iter()
        .map(|r| ((r.submission_id.as_str(), r.sequence_id), r))
        .collect();
    let e = entry(track, seqs, sub.clone(), &by_key);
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

fn entry(
    track: &TrackRow,
    seqs: &[SequenceRow],
    sub: SubmissionRow,
    results: &HashMap<(&str, i64), &ResultRow>,
) -> Entry {
    let sequences: Vec<Option<SequenceScore>> = seqs
        .iter()
        .map(|q| {
            let r = results.get(&(sub.id.as_str(), q.id))?;
            if r.status != ResultStatus::Done {
                return None;
            }
            Some(SequenceScore {
                ate: r.ate?,
                r_p: r.r_p.unwrap_or(0.0),
                r_r: r.r_r.unwrap_or(0.0),
            })
        })
        .collect();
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

/// The ranked table of a track from its candidates (`done`, not hidden submissions, any
/// order) and their results, on `seqs`. `choose` are the sequences that pick the entry of a
/// team that selected none where `counted_entry` is `selected` (the public ones).
pub fn leaderboard(
    track: &TrackRow,
    seqs: &[SequenceRow],
    choose: &[SequenceRow],
    candidates: Vec<SubmissionRow>,
    results: &[ResultRow],
) -> Vec<Row> {
    let by_key: HashMap<(&str, i64), &ResultRow> = results
        .iter()
        .map(|r| ((r.submission_id.as_str(), r.sequence_id), r))
        .collect();
    let cmp = primary(track);
    // The counted entry of each team.
    let mut best: HashMap<i64, Entry> = HashMap::new();
    let mut counts: HashMap<i64, usize> = HashMap::new();
    for sub in candidates {
        let e = entry(track, seqs, sub, &by_key);
        let team = e.submission.team_id;
        *counts.entry(team).or_default() += 1;
        let replace = match (best.get(&team), track.counted_entry) {
            (None, _) => true,
            (Some(cur), CountedEntry::Latest) => {
                (e.submission.created_at, &e.submission.id)
                    > (cur.submission.created_at, &cur.submission.id)
            }
            (Some(cur), CountedEntry::Best) => {
                cmp(&e, cur).then_with(|| earlier(&e, cur)) == Ordering::Less
            }
            (Some(cur), CountedEntry::Selected) => {
                match (e.submission.selected, cur.submission.selected) {
                    (true, false) => true,
                    (false, true) => false,
                    (true, true) => cmp(&e, cur).then_with(|| earlier(&e, cur)) == Ordering::Less,
                    (false, false) => {
                        let (a, b) = (
                            entry(track, choose, e.submission.clone(), &by_key),
                            entry(track, choose, cur.submission.clone(), &by_key),
                        );
                        cmp(&a, &b).then_with(|| earlier(&a, &b)) == Ordering::Less
                    }
                }
            }
        };
        if replace {
            best.insert(team, e);
        }
    }
    let mut entries: Vec<Entry> = best.into_values().collect();
    entries.sort_by(|a, b| {
        cmp(a, b)
            .then_with(|| earlier(a, b))
            .then_with(|| a.submission.id.cmp(&b.submission.id))
    });
    let (rank, ate_rank, rob_rank) = (
        ranks(&entries, cmp),
        ranks(&entries, by_ate),
        ranks(&entries, by_robustness),
    );
    entries
        .into_iter()
        .enumerate()
        .map(|(i, e)| Row {
            rank: rank[i],
            ate_rank: ate_rank[i],
            robustness_rank: rob_rank[i],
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
        let rows = leaderboard(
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
        let rows = leaderboard(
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
        let best = leaderboard(
            &track("ate", "best", "mean"),
            &seqs(),
            &seqs(),
            subs.clone(),
            &results,
        );
        assert_eq!(best.len(), 1);
        assert_eq!(best[0].submission.id, "good");
        let latest = leaderboard(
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
        let selected = leaderboard(
            &track("ate", "selected", "mean"),
            &seqs(),
            &seqs(),
            picked,
            &results,
        );
        assert_eq!(selected[0].submission.id, "newer");
        let none = leaderboard(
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
        let rows = leaderboard(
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
