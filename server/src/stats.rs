//! The organisers' statistics of the challenge and of each track: who takes part, how much is
//! submitted day by day, how often scoring fails, and how long submissions wait and take. One
//! read of the submissions' times (a few columns a row), folded here.

use serde::Serialize;

use crate::clock::utc_day_start;
use crate::db::tracks::TrackRow;
use crate::error::ApiResult;
use crate::state::AppState;

/// How many UTC days the per-day series cover, ending today.
pub const DAYS: i64 = 30;
const DAY_MS: i64 = 86_400_000;

/// One UTC day.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Day {
    /// `YYYY-MM-DD`.
    pub date: String,
    /// Submissions made that day (cancelled ones included).
    pub submissions: i64,
    /// Teams that submitted that day.
    pub active_teams: i64,
}

/// The statistics of the challenge (`track`: `null`) or of one track.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Stats {
    pub track: Option<String>,
    /// Accounts (not deleted); for a track, the accounts that submitted to it.
    pub users: i64,
    /// Teams; for a track, the teams that submitted to it.
    pub teams: i64,
    pub submissions: i64,
    pub done: i64,
    pub failed: i64,
    /// `failed / (done + failed)`; `null` before anything finished.
    pub failure_rate: Option<f64>,
    /// Median seconds from upload to a worker's claim, over the submissions claimed.
    pub median_queue_wait_s: Option<f64>,
    /// Median seconds from claim to finish, over the finished submissions.
    pub median_scoring_s: Option<f64>,
    /// The last [`DAYS`] UTC days, oldest first.
    pub days: Vec<Day>,
}

/// The median (numpy's, as the evaluator computes it), `None` of nothing.
fn median(mut v: Vec<f64>) -> Option<f64> {
    (!v.is_empty()).then(|| slamboard_evaluator::stats::median(&mut v))
}

/// The statistics now, of the challenge or of `track`.
///
/// # Errors
/// Database errors.
pub async fn of(state: &AppState, track: Option<&TrackRow>) -> ApiResult<Stats> {
    let rows = crate::db::submissions::times(&state.db, track.map(|t| t.id)).await?;
    let (users, teams) = match track {
        Some(_) => {
            let users: std::collections::HashSet<i64> = rows.iter().map(|r| r.user_id).collect();
            let teams: std::collections::HashSet<i64> = rows.iter().map(|r| r.team_id).collect();
            (users.len() as i64, teams.len() as i64)
        }
        None => crate::db::users::counts(&state.db).await?,
    };
    let today = utc_day_start(state.now());
    let first = today - (DAYS - 1) * DAY_MS;
    let mut days: Vec<(i64, std::collections::HashSet<i64>)> = (0..DAYS)
        .map(|_| (0, std::collections::HashSet::new()))
        .collect();
    let (mut done, mut failed) = (0, 0);
    let (mut waits, mut scorings) = (Vec::new(), Vec::new());
    for r in &rows {
        match r.status.as_str() {
            "done" => done += 1,
            "failed" => failed += 1,
            _ => {}
        }
        if let Some(s) = r.started_at {
            waits.push((s - r.created_at).max(0) as f64 / 1000.0);
            if let Some(f) = r.finished_at {
                scorings.push((f - s).max(0) as f64 / 1000.0);
            }
        }
        if r.created_at >= first
            && let Some(d) = usize::try_from((r.created_at - first) / DAY_MS)
                .ok()
                .and_then(|i| days.get_mut(i))
        {
            d.0 += 1;
            d.1.insert(r.team_id);
        }
    }
    let finished = done + failed;
    Ok(Stats {
        track: track.map(|t| t.slug.clone()),
        users,
        teams,
        submissions: rows.len() as i64,
        done,
        failed,
        failure_rate: (finished > 0).then(|| failed as f64 / finished as f64),
        median_queue_wait_s: median(waits),
        median_scoring_s: median(scorings),
        days: days
            .into_iter()
            .enumerate()
            .map(|(i, (n, teams))| Day {
                date: crate::clock::rfc3339(first + i as i64 * DAY_MS)[..10].to_owned(),
                submissions: n,
                active_teams: teams.len() as i64,
            })
            .collect(),
    })
}

#[cfg(test)]
mod tests {
    #[test]
    fn medians_of_odd_and_even_counts() {
        assert_eq!(super::median(vec![3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(super::median(vec![4.0, 1.0, 2.0, 3.0]), Some(2.5));
        assert_eq!(super::median(Vec::new()), None);
    }
}
