//! The cost of rank significance (SPEC 3.9) in a table build: `ranking::leaderboard` of a
//! 1,000-entry, 20-sequence table (one submission per team, spread scores), with the rank
//! bounds on (`significance_alpha` 0.05) and off (0). Prints the median of 7 builds each and
//! the ratio. Run: `cargo bench -p slamboard-server --bench significance`.

use std::sync::Arc;
use std::time::Instant;

use slamboard_server::db::sequences::SequenceRow;
use slamboard_server::domain::ResultStatus;
use slamboard_server::ranking::{Candidate, Scores, leaderboard};

fn main() {
    let (entries, sequences) = (1000_i64, 20_i64);
    let seqs: Vec<SequenceRow> = (1..=sequences)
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
            length_m: 100.0,
            created_at: 0,
            split: slamboard_server::domain::Split::Public,
            position: 0,
            retired: false,
            data_url: String::new(),
        })
        .collect();
    // A deterministic spread: each entry's level plus per-sequence noise.
    let mut state = 0x9e37_79b9_7f4a_7c15_u64;
    let mut noise = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let candidates: Vec<Candidate> = (0..entries)
        .map(|e| {
            let level = 0.01 + 0.0001 * e as f64;
            let results: Vec<_> = (1..=sequences)
                .map(|q| {
                    let ate = level * (0.5 + noise());
                    let r = (0.9 - level * 10.0 * noise()).max(0.0);
                    (q, ResultStatus::Done, Some(ate), Some(r), Some(r))
                })
                .collect();
            Candidate {
                id: format!("sub{e:04}"),
                team_id: e,
                created_at: e,
                selected: false,
                post_challenge: false,
                scores: Arc::new(Scores::new(None, results)),
            }
        })
        .collect();
    let mut track = slamboard_server::tracks::default_track("t".into(), 0);
    track.id = 1;
    let mut time = |alpha: f64| {
        track.significance_alpha = alpha;
        let mut runs: Vec<f64> = (0..7)
            .map(|_| {
                let started = Instant::now();
                let rows = leaderboard(&track, &seqs, &seqs, candidates.clone());
                let took = started.elapsed().as_secs_f64();
                assert_eq!(rows.len(), entries as usize);
                took
            })
            .collect();
        runs.sort_by(f64::total_cmp);
        runs[3]
    };
    let off = time(0.0);
    let on = time(0.05);
    println!(
        "leaderboard build, {entries} entries x {sequences} sequences: significance off {:.1} ms, on {:.1} ms ({:.1}x)",
        off * 1e3,
        on * 1e3,
        on / off
    );
}
