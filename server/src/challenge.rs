//! The challenge around the tracks: its name, Markdown texts (overview, rules, evaluation,
//! how to submit) and timeline, kept in `settings`; the organisers' announcements; and the
//! acceptance of a track's rules by a team (tracks with `require_rules`).

use serde::{Deserialize, Serialize};

use crate::audit::{self, Action, Actor};
use crate::auth::TeamMember;
use crate::clock::{parse_rfc3339, rfc3339};
use crate::db::announcements::{self, AnnouncementRow};
use crate::db::tracks::TrackRow;
use crate::db::{rules, settings};
use crate::error::{ApiError, ApiResult};
use crate::markdown::check_length;
use crate::state::AppState;

/// The name shown when organisers have not named the challenge.
pub const DEFAULT_NAME: &str = "slamboard SLAM challenge";
/// Most events of a timeline.
pub const MAX_EVENTS: usize = 50;
/// Longest title of an event or an announcement.
pub const MAX_TITLE: usize = 200;
/// Longest announcement body.
pub const MAX_ANNOUNCEMENT: usize = 10_000;

/// One dated event of the timeline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TimelineEvent {
    /// RFC 3339 (any offset; stored in UTC).
    pub at: String,
    pub title: String,
}

/// The challenge's texts (Markdown, as written) and its timeline, earliest first.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Challenge {
    pub name: String,
    pub overview: String,
    pub rules: String,
    pub evaluation: String,
    /// How to submit.
    pub submission: String,
    pub timeline: Vec<TimelineEvent>,
    /// Where participants talk (a forum, GitHub Discussions, a mailing list): `http(s)://` or
    /// `mailto:`, `""` for none; linked from the challenge's pages and each track's data page.
    #[serde(default)]
    pub discussion_url: String,
    #[serde(flatten)]
    pub accounts: AccountRules,
}

/// The organiser's rules for accounts and teams.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct AccountRules {
    /// Registration needs an e-mail address.
    pub require_email: bool,
    /// Most members of a team (`null`: no limit).
    pub max_team_size: Option<u32>,
    /// A team's new name waits for an organiser's approval.
    pub approve_team_names: bool,
}

/// The account rules as stored.
///
/// # Errors
/// Database errors.
pub async fn account_rules(db: &crate::db::Db) -> ApiResult<AccountRules> {
    let flag = |v: Option<String>| v.as_deref() == Some("true");
    Ok(AccountRules {
        require_email: flag(settings::get(db, &key("require_email")).await?),
        max_team_size: settings::get(db, &key("max_team_size"))
            .await?
            .and_then(|v| v.parse().ok())
            .filter(|n| *n > 0),
        approve_team_names: flag(settings::get(db, &key("approve_team_names")).await?),
    })
}

/// A change of the challenge: absent fields keep their value; `timeline` replaces the whole
/// timeline.
#[derive(Debug, Clone, Default, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ChallengePatch {
    pub name: Option<String>,
    pub overview: Option<String>,
    pub rules: Option<String>,
    pub evaluation: Option<String>,
    pub submission: Option<String>,
    pub timeline: Option<Vec<TimelineEvent>>,
    /// `http(s)://` or `mailto:`; `""` removes it.
    pub discussion_url: Option<String>,
    pub require_email: Option<bool>,
    /// `0` removes the limit.
    pub max_team_size: Option<u32>,
    pub approve_team_names: Option<bool>,
}

const TEXTS: [&str; 4] = ["overview", "rules", "evaluation", "submission"];

fn key(field: &str) -> String {
    format!("challenge_{field}")
}

/// The challenge's name ([`DEFAULT_NAME`] until organisers name it).
///
/// # Errors
/// Database errors.
pub async fn name(db: &crate::db::Db) -> ApiResult<String> {
    Ok(settings::get(db, &key("name"))
        .await?
        .filter(|n| !n.is_empty())
        .unwrap_or_else(|| DEFAULT_NAME.to_owned()))
}

/// The challenge as stored.
///
/// # Errors
/// Database errors.
pub async fn get(state: &AppState) -> ApiResult<Challenge> {
    let mut texts = Vec::with_capacity(TEXTS.len());
    for f in TEXTS {
        texts.push(settings::get(&state.db, &key(f)).await?.unwrap_or_default());
    }
    let timeline = match settings::get(&state.db, &key("timeline")).await? {
        Some(json) => serde_json::from_str(&json).map_err(ApiError::internal)?,
        None => Vec::new(),
    };
    let [overview, rules, evaluation, submission]: [String; 4] = texts
        .try_into()
        .map_err(|_| ApiError::internal("four texts"))?;
    Ok(Challenge {
        accounts: account_rules(&state.db).await?,
        name: name(&state.db).await?,
        overview,
        rules,
        evaluation,
        submission,
        timeline,
        discussion_url: settings::get(&state.db, &key("discussion_url"))
            .await?
            .unwrap_or_default(),
    })
}

fn check_title(field: &str, title: &str) -> ApiResult<()> {
    let n = title.trim().chars().count();
    if n == 0 || n > MAX_TITLE {
        return Err(ApiError::Unprocessable(format!(
            "{field} must be 1 to {MAX_TITLE} characters"
        )));
    }
    Ok(())
}

/// A timeline checked and normalised: times parsed (RFC 3339) and written in UTC, titles of 1
/// to [`MAX_TITLE`] characters, at most [`MAX_EVENTS`] events, sorted by time.
///
/// # Errors
/// 422 naming the event.
pub fn checked_timeline(events: Vec<TimelineEvent>) -> ApiResult<Vec<TimelineEvent>> {
    if events.len() > MAX_EVENTS {
        return Err(ApiError::Unprocessable(format!(
            "timeline may have at most {MAX_EVENTS} events"
        )));
    }
    let mut out = Vec::with_capacity(events.len());
    for (i, e) in events.into_iter().enumerate() {
        let at = parse_rfc3339(&e.at)
            .map_err(|m| ApiError::Unprocessable(format!("timeline[{i}].at: {m}")))?;
        check_title(&format!("timeline[{i}].title"), &e.title)?;
        out.push((at, e.title.trim().to_owned()));
    }
    out.sort_by_key(|(at, _)| *at);
    Ok(out
        .into_iter()
        .map(|(at, title)| TimelineEvent {
            at: rfc3339(at),
            title,
        })
        .collect())
}

/// Applies a change (all checks first, then every write in one transaction).
///
/// # Errors
/// 422 for a bad field; database errors.
pub async fn update(
    state: &AppState,
    actor: &Actor,
    patch: ChallengePatch,
) -> ApiResult<Challenge> {
    let mut writes: Vec<(String, String)> = Vec::new();
    if let Some(name) = patch.name {
        check_title("name", &name)?;
        writes.push((key("name"), name.trim().to_owned()));
    }
    for (field, value) in [
        ("overview", patch.overview),
        ("rules", patch.rules),
        ("evaluation", patch.evaluation),
        ("submission", patch.submission),
    ] {
        if let Some(v) = value {
            check_length(field, &v)?;
            writes.push((key(field), v));
        }
    }
    if let Some(url) = patch.discussion_url {
        let url = url.trim().to_owned();
        if let Some(address) = url.strip_prefix("mailto:") {
            if !address.contains('@')
                || address.chars().any(|c| c.is_whitespace() || c.is_control())
            {
                return Err(ApiError::Unprocessable(
                    "discussion_url: a mailto: link needs one address, e.g. mailto:challenge@example.org".into(),
                ));
            }
        } else {
            crate::names::check_link("discussion_url", &url)?;
        }
        writes.push((key("discussion_url"), url));
    }
    if let Some(events) = patch.timeline {
        let events = checked_timeline(events)?;
        writes.push((
            key("timeline"),
            serde_json::to_string(&events).map_err(ApiError::internal)?,
        ));
    }
    for (field, value) in [
        ("require_email", patch.require_email),
        ("approve_team_names", patch.approve_team_names),
    ] {
        if let Some(v) = value {
            writes.push((key(field), v.to_string()));
        }
    }
    if let Some(n) = patch.max_team_size {
        if n > 1000 {
            return Err(ApiError::Unprocessable(
                "max_team_size must be 1 to 1000 (0: no limit)".into(),
            ));
        }
        writes.push((key("max_team_size"), n.to_string()));
    }
    let mut tx = state.db.begin_write().await?;
    let (mut before, mut after) = (serde_json::Map::new(), serde_json::Map::new());
    for (k, v) in &writes {
        let old = settings::get(&mut tx, k).await?;
        if old.as_deref() != Some(v.as_str()) {
            // Recorded under the API's field names.
            let field = k.strip_prefix("challenge_").unwrap_or(k).to_owned();
            before.insert(
                field.clone(),
                old.map_or(serde_json::Value::Null, Into::into),
            );
            after.insert(field, v.clone().into());
        }
        settings::set(&mut tx, k, v).await?;
    }
    let action =
        Action::new("challenge.update", None, "challenge").change(before.into(), after.into());
    audit::record(&mut tx, actor, state.now(), action).await?;
    tx.commit().await?;
    state.boards.bump();
    get(state).await
}

/// The next event of a timeline after `now` with its time (ms).
pub fn next_event(timeline: &[TimelineEvent], now: i64) -> Option<(i64, &TimelineEvent)> {
    timeline
        .iter()
        .filter_map(|e| parse_rfc3339(&e.at).ok().map(|at| (at, e)))
        .find(|(at, _)| *at > now)
}

/// An announcement as the API gives it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Announcement {
    pub id: i64,
    /// The track it is for; `null` for the whole challenge.
    pub track: Option<String>,
    pub title: String,
    /// Markdown.
    pub body: String,
    pub created_at: String,
}

impl From<AnnouncementRow> for Announcement {
    fn from(a: AnnouncementRow) -> Self {
        Self {
            id: a.id,
            track: a.track_slug,
            title: a.title,
            body: a.body,
            created_at: rfc3339(a.created_at),
        }
    }
}

/// A new announcement.
#[derive(Debug, Clone, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NewAnnouncement {
    pub title: String,
    /// Markdown, at most 10,000 characters.
    pub body: String,
    /// A track's slug, for a notice about that track only.
    pub track: Option<String>,
}

/// Posts an announcement (`by`: the organiser; `None` from the command line).
///
/// # Errors
/// 422 for a bad title or body, 404 for an unknown track.
pub async fn announce(
    state: &AppState,
    actor: &Actor,
    new: NewAnnouncement,
) -> ApiResult<Announcement> {
    check_title("title", &new.title)?;
    if new.body.chars().count() > MAX_ANNOUNCEMENT {
        return Err(ApiError::Unprocessable(format!(
            "body must be at most {MAX_ANNOUNCEMENT} characters"
        )));
    }
    let track = match new.track.as_deref().filter(|s| !s.is_empty()) {
        Some(slug) => Some(crate::tracks::visible_track(state, slug, true).await?),
        None => None,
    };
    let now = state.now();
    let mut tx = state.db.begin_write().await?;
    let id = announcements::insert(
        &mut tx,
        track.as_ref().map(|t| t.id),
        new.title.trim(),
        &new.body,
        actor.id,
        now,
    )
    .await?;
    let slug = track.as_ref().map(|t| t.slug.as_str());
    let action = Action::new("announcement.create", slug, id.to_string()).change(
        serde_json::Value::Null,
        serde_json::json!({"title": new.title.trim(), "body": new.body}),
    );
    audit::record(&mut tx, actor, now, action).await?;
    crate::notify::announced(state, &mut tx, track.as_ref(), new.title.trim(), &new.body).await?;
    tx.commit().await?;
    state.mail_ready.notify_one();
    state.boards.bump();
    Ok(Announcement {
        id,
        track: track.map(|t| t.slug),
        title: new.title.trim().to_owned(),
        body: new.body,
        created_at: rfc3339(now),
    })
}

/// Deletes an announcement (recorded in the audit log with its text).
///
/// # Errors
/// 404 for an unknown one, database errors.
pub async fn delete_announcement(state: &AppState, actor: &Actor, id: i64) -> ApiResult<()> {
    let mut tx = state.db.begin_write().await?;
    let Some(gone) = announcements::delete(&mut tx, id).await? else {
        return Err(ApiError::not_found("announcement"));
    };
    let action = Action::new(
        "announcement.delete",
        gone.track_slug.as_deref(),
        id.to_string(),
    )
    .change(
        serde_json::json!({"title": gone.title, "body": gone.body}),
        serde_json::Value::Null,
    );
    audit::record(&mut tx, actor, state.now(), action).await?;
    tx.commit().await?;
    state.boards.bump();
    Ok(())
}

/// Whether `track` lets `who`'s team upload: its rules accepted, where it requires that.
///
/// # Errors
/// 403 `rules_not_accepted`.
pub async fn check_rules(state: &AppState, who: &TeamMember, track: &TrackRow) -> ApiResult<()> {
    if track.require_rules
        && rules::of_team(&state.db, who.team.id, track.id)
            .await?
            .is_none()
    {
        return Err(ApiError::RulesNotAccepted(format!(
            "the team has not accepted the rules of track '{}' yet: read them on /rules and accept them on the submit page or with POST /api/v1/tracks/{}/accept-rules",
            track.slug, track.slug
        )));
    }
    Ok(())
}

/// Records that `who` accepted `track`'s rules for the team; the acceptance that counts (the
/// team's first).
///
/// # Errors
/// Database errors.
pub async fn accept_rules(
    state: &AppState,
    who: &TeamMember,
    track: &TrackRow,
) -> ApiResult<rules::Acceptance> {
    rules::accept(&state.db, who.team.id, track.id, who.user.id, state.now()).await?;
    rules::of_team(&state.db, who.team.id, track.id)
        .await?
        .ok_or_else(|| ApiError::internal("an acceptance just recorded"))
}
