//! The leaderboard's candidates of each track, loaded incrementally.
//!
//! A table is built from every `done`, not hidden submission of a track and its current
//! results. Reading all those results at every build made its cost grow with the challenge:
//! 12.5 s for 2,000,000 results rows (2,000 teams x 50 submissions x 20 sequences), after
//! every commit. But a scoring's results never change once committed (a rescore records a
//! new scoring and points the submission at it), so they are kept here by scoring id: a
//! build reads the candidates' keys (id, team, time, selection, current scoring: one small
//! row per submission), then the results of the scorings it has not seen, which after a new
//! result are that one submission's. What no other key refers to is dropped at each build,
//! so the store holds the current candidates' scores and no more.
//!
//! Nothing here can be out of date: a key names its scoring, the scoring's results were
//! committed with it, and everything else of a submission that a table shows (its team's
//! name, its method) is read again for the table's entries at each build.

use std::collections::{HashMap, HashSet};
use std::sync::{Arc, Mutex, PoisonError};

use crate::db::Db;
use crate::db::results;
use crate::db::submissions::{self, CandidateKey};
use crate::domain::ResultStatus;
use crate::ranking::{Candidate, Scores};

/// Scores by scoring id, per track.
#[derive(Debug, Default)]
pub struct CandidateStore {
    tracks: Mutex<HashMap<i64, HashMap<i64, Arc<Scores>>>>,
}

/// What a build read.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct Loaded {
    /// Candidates of the track.
    pub candidates: usize,
    /// Scorings whose results were read (not held from an earlier build).
    pub scorings_read: usize,
}

impl CandidateStore {
    /// The candidates of track `track_id`, oldest first, with their scores: the results of
    /// scorings not seen before are read, those held are reused.
    ///
    /// # Errors
    /// Database errors.
    pub async fn load(
        &self,
        db: &Db,
        track_id: i64,
    ) -> Result<(Vec<Candidate>, Loaded), sqlx::Error> {
        let keys = submissions::candidate_keys(db, track_id).await?;
        let missing: Vec<i64> = {
            let tracks = self.lock();
            let held = tracks.get(&track_id);
            let mut seen = HashSet::new();
            keys.iter()
                .filter_map(|k| k.scoring_id)
                .filter(|id| !held.is_some_and(|h| h.contains_key(id)) && seen.insert(*id))
                .collect()
        };
        let mut read: HashMap<i64, (String, Vec<ScoreParts>)> = HashMap::new();
        for row in results::scores_of(db, &missing).await? {
            let (_, parts) = read
                .entry(row.scoring_id)
                .or_insert_with(|| (row.robustness_mode.clone(), Vec::new()));
            if let (Some(q), Some(status)) = (row.sequence_id, row.status) {
                parts.push((q, status, row.ate, row.r_p, row.r_r));
            }
        }
        let loaded = Loaded {
            candidates: keys.len(),
            scorings_read: missing.len(),
        };
        let mut tracks = self.lock();
        let held = tracks.entry(track_id).or_default();
        for (id, (mode, parts)) in read {
            held.insert(
                id,
                Arc::new(Scores::new(Some(mode.parse().unwrap_or_default()), parts)),
            );
        }
        let current: HashSet<i64> = keys.iter().filter_map(|k| k.scoring_id).collect();
        held.retain(|id, _| current.contains(id));
        let empty = Arc::new(Scores::default());
        let candidates = keys
            .into_iter()
            .map(|k| {
                let scores = k
                    .scoring_id
                    .and_then(|id| held.get(&id).cloned())
                    .unwrap_or_else(|| Arc::clone(&empty));
                candidate(k, scores)
            })
            .collect();
        Ok((candidates, loaded))
    }

    /// How many scorings are held, over every track.
    pub fn held(&self) -> usize {
        self.lock().values().map(HashMap::len).sum()
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<i64, HashMap<i64, Arc<Scores>>>> {
        self.tracks.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

type ScoreParts = (i64, ResultStatus, Option<f64>, Option<f64>, Option<f64>);

fn candidate(k: CandidateKey, scores: Arc<Scores>) -> Candidate {
    Candidate {
        id: k.id,
        team_id: k.team_id,
        created_at: k.created_at,
        selected: k.selected,
        post_challenge: k.post_challenge,
        scores,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    async fn exec(db: &Db, sql: &str) {
        sqlx::query(sqlx::AssertSqlSafe(sql.to_owned()))
            .execute(db.sqlite_pool().expect("sqlite"))
            .await
            .expect(sql);
    }

    /// A done submission `sid` of team 1 with scoring `scoring` (results on sequences 1, 2).
    async fn scored(db: &Db, sid: &str, scoring: i64, ate: f64) {
        exec(db, &format!("INSERT OR IGNORE INTO submissions (id, track_id, team_id, user_id, method, status, created_at) VALUES ('{sid}', 1, 1, 1, 'm', 'done', {scoring})")).await;
        exec(db, &format!("INSERT INTO scorings (id, submission_id, status, params, evaluator_version, created_at) VALUES ({scoring}, '{sid}', 'done', '{{}}', 't', {scoring})")).await;
        for q in [1, 2] {
            exec(db, &format!("INSERT INTO results (scoring_id, submission_id, sequence_id, status, ate, r_p, r_r) VALUES ({scoring}, '{sid}', {q}, 'done', {ate}, 0.5, 0.5)")).await;
        }
        exec(
            db,
            &format!("UPDATE submissions SET scoring_id = {scoring} WHERE id = '{sid}'"),
        )
        .await;
    }

    #[tokio::test]
    async fn a_new_result_reads_one_scoring_and_a_rescore_replaces_what_is_held() {
        let dir = tempfile::tempdir().expect("dir");
        let db = Db::open(
            &dir.path().join("s.db"),
            std::time::Duration::from_secs(5),
            std::time::Duration::from_secs(60),
        )
        .await
        .expect("db");
        exec(
            &db,
            "INSERT INTO tracks (id, slug, name, created_at) VALUES (1, 't', 'T', 0)",
        )
        .await;
        for q in [1, 2] {
            exec(&db, &format!("INSERT INTO sequences (id, track_id, slug, name, gt_format, gt_sha256, poses, length_m, created_at) VALUES ({q}, 1, 's{q}', 's{q}', 'tum', 'x', 10, 1.0, 0)")).await;
        }
        exec(
            &db,
            "INSERT INTO teams (id, name, invite_code, created_at) VALUES (1, 'A', 'i', 0)",
        )
        .await;
        exec(
            &db,
            "INSERT INTO users (id, username, password_hash, created_at) VALUES (1, 'a', 'x', 0)",
        )
        .await;
        for n in 1..=50 {
            scored(&db, &format!("s{n:03}"), n, 0.1 * n as f64).await;
        }
        let store = CandidateStore::default();
        let (first, loaded) = store.load(&db, 1).await.expect("load");
        assert_eq!(
            loaded,
            Loaded {
                candidates: 50,
                scorings_read: 50
            }
        );
        assert_eq!(first[0].scores.get(1).map(|s| s.ate), Some(0.1));
        // Nothing new: nothing read.
        let (_, loaded) = store.load(&db, 1).await.expect("load");
        assert_eq!(loaded.scorings_read, 0);
        // One new submission scored: its scoring alone is read.
        scored(&db, "s051", 51, 9.0).await;
        let (_, loaded) = store.load(&db, 1).await.expect("load");
        assert_eq!(
            loaded,
            Loaded {
                candidates: 51,
                scorings_read: 1
            }
        );
        // A rescore of the first: its new scoring is read and shown, the old one dropped.
        scored(&db, "s001", 100, 7.0).await;
        let (now, loaded) = store.load(&db, 1).await.expect("load");
        assert_eq!(loaded.scorings_read, 1);
        assert_eq!(now[0].scores.get(1).map(|s| s.ate), Some(7.0));
        assert_eq!(store.held(), 51, "the replaced scoring is no longer held");
        db.close().await;
    }
}
