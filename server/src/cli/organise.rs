//! `slamboard admin` commands for the organiser tools, on the database of `--data-dir` (or
//! `--database-url`) as `create-organiser` works: the audit log, people, sequences, tracks,
//! disqualifications, retries and the submissions zip. Each calls the same service as the API
//! and the pages, recorded in the audit log as `(slamboard admin)`; the destructive ones ask for
//! `--yes` first and otherwise say what they would do.

use std::path::PathBuf;

use clap::Subcommand;

use crate::audit::Actor;
use crate::config::DataArgs;
use crate::error::ApiError;
use crate::state::AppState;
use crate::tracks::{GroundTruthForm, SequencePatch, TrackSettings, visible_track};
use crate::upload::IncomingFile;

/// The organiser-tool commands of `slamboard admin`.
#[derive(Debug, Subcommand)]
pub enum OrganiseCommand {
    /// Print the audit log, newest first.
    Audit {
        #[command(flatten)]
        db: DataArgs,
        /// One track's entries only.
        #[arg(long)]
        track: Option<String>,
        #[arg(long, default_value_t = 50)]
        limit: i64,
    },
    /// List users whose name or team contains TEXT (all without it).
    Users {
        #[command(flatten)]
        db: DataArgs,
        #[arg(long, default_value = "")]
        q: String,
    },
    /// List teams whose name or a member's name contains TEXT.
    Teams {
        #[command(flatten)]
        db: DataArgs,
        #[arg(long, default_value = "")]
        q: String,
    },
    /// Disable or enable a user (a disabled user's sessions and tokens end at once), or give or
    /// take the organiser role.
    User {
        #[command(flatten)]
        db: DataArgs,
        #[arg(long)]
        username: String,
        #[arg(long, conflicts_with = "enable")]
        disable: bool,
        #[arg(long)]
        enable: bool,
        /// `true` or `false`.
        #[arg(long)]
        organiser: Option<bool>,
    },
    /// Make a password-reset or address-verification link for a user and print it (to hand
    /// out when the server sends no mail; it works once).
    Link {
        #[command(flatten)]
        db: DataArgs,
        #[arg(long)]
        username: String,
        /// `reset` or `verify`.
        #[arg(long, default_value = "reset")]
        purpose: String,
        /// The server's public address for the link (`--public-url` of `serve`).
        #[arg(long, env = "SLAMBOARD_PUBLIC_URL", value_parser = crate::config::PublicUrl::parse)]
        public_url: Option<crate::config::PublicUrl>,
    },
    /// Apply (`--approve`) or drop a team's new name awaiting approval; without either, list
    /// the names waiting.
    TeamName {
        #[command(flatten)]
        db: DataArgs,
        #[arg(long, requires = "decision")]
        team: Option<String>,
        #[arg(long, group = "decision")]
        approve: bool,
        #[arg(long, group = "decision")]
        refuse: bool,
    },
    /// Edit a sequence: name, category, description, column, retired.
    EditSequence {
        #[command(flatten)]
        db: DataArgs,
        #[arg(long)]
        track: String,
        #[arg(long)]
        slug: String,
        #[arg(long)]
        name: Option<String>,
        #[arg(long)]
        category: Option<String>,
        #[arg(long)]
        description: Option<String>,
        /// Its column, 1 being the first.
        #[arg(long)]
        position: Option<i64>,
        /// `true` (out of ranking and uploads, results kept) or `false`.
        #[arg(long)]
        retired: Option<bool>,
        /// Where its sensor data can be downloaded (`https://...`; `""` removes the link),
        /// shown on the track's data page.
        #[arg(long)]
        data_url: Option<String>,
    },
    /// Delete a sequence that has no results.
    DeleteSequence {
        #[command(flatten)]
        db: DataArgs,
        #[arg(long)]
        track: String,
        #[arg(long)]
        slug: String,
        /// Really delete.
        #[arg(long)]
        yes: bool,
    },
    /// Give a sequence a new ground truth and rescore the track (results against the old one
    /// stay in the history).
    ReplaceGroundTruth {
        #[command(flatten)]
        db: DataArgs,
        #[arg(long)]
        track: String,
        #[arg(long)]
        slug: String,
        #[arg(long)]
        file: PathBuf,
        /// `auto`, `tum`, `euroc` or `kitti`.
        #[arg(long, default_value = "auto")]
        format: String,
        /// KITTI only: its times.txt.
        #[arg(long)]
        times: Option<PathBuf>,
        /// Really replace and rescore.
        #[arg(long)]
        yes: bool,
    },
    /// Archive a track (read-only, still public), or unarchive it with `--undo`.
    ArchiveTrack {
        #[command(flatten)]
        db: DataArgs,
        #[arg(long)]
        track: String,
        #[arg(long)]
        undo: bool,
    },
    /// A new hidden track with this one's settings and texts, without sequences.
    CloneTrack {
        #[command(flatten)]
        db: DataArgs,
        #[arg(long)]
        track: String,
        #[arg(long)]
        slug: String,
        #[arg(long)]
        name: String,
    },
    /// Delete a track that has no submissions.
    DeleteTrack {
        #[command(flatten)]
        db: DataArgs,
        #[arg(long)]
        track: String,
        /// Really delete.
        #[arg(long)]
        yes: bool,
    },
    /// Disqualify a team on a track (`--lift` ends it).
    Disqualify {
        #[command(flatten)]
        db: DataArgs,
        #[arg(long)]
        track: String,
        #[arg(long)]
        team: String,
        /// Shown to the team.
        #[arg(long, required_unless_present = "lift")]
        reason: Option<String>,
        #[arg(long)]
        lift: bool,
    },
    /// Queue a failed submission again.
    Retry {
        #[command(flatten)]
        db: DataArgs,
        id: String,
    },
    /// Write every submission of a track to one zip (submissions.csv, results.json, files/).
    Export {
        #[command(flatten)]
        db: DataArgs,
        #[arg(long)]
        track: String,
        #[arg(long)]
        out: PathBuf,
    },
}

impl OrganiseCommand {
    /// Where the database of the command is.
    pub fn db(&self) -> &DataArgs {
        match self {
            Self::Audit { db, .. }
            | Self::Users { db, .. }
            | Self::Teams { db, .. }
            | Self::User { db, .. }
            | Self::Link { db, .. }
            | Self::TeamName { db, .. }
            | Self::EditSequence { db, .. }
            | Self::DeleteSequence { db, .. }
            | Self::ReplaceGroundTruth { db, .. }
            | Self::ArchiveTrack { db, .. }
            | Self::CloneTrack { db, .. }
            | Self::DeleteTrack { db, .. }
            | Self::Disqualify { db, .. }
            | Self::Retry { db, .. }
            | Self::Export { db, .. } => db,
        }
    }
}

/// What a destructive command says without `--yes`.
fn confirm(yes: bool, what: String) -> Result<(), ApiError> {
    if yes {
        Ok(())
    } else {
        Err(ApiError::Conflict(format!(
            "this would {what}; run it again with --yes to do it"
        )))
    }
}

/// A file from disk as an upload of the store.
fn incoming(state: &AppState, path: &std::path::Path) -> Result<IncomingFile, ApiError> {
    let file = std::fs::File::open(path)
        .map_err(|e| ApiError::BadRequest(format!("{}: {e}", path.display())))?;
    let upload = state
        .store
        .write_temp(file, u64::MAX)
        .map_err(ApiError::internal)?;
    Ok(IncomingFile {
        name: slamboard_evaluator::formats::display_name(path),
        upload,
    })
}

/// Every row of a listing read a page at a time (`page(after)` gives the rows after an id).
async fn every_page<T, F, Fut>(page: F, id: fn(&T) -> i64) -> Result<Vec<T>, ApiError>
where
    F: Fn(i64) -> Fut,
    Fut: std::future::Future<Output = Result<Vec<T>, ApiError>>,
{
    let full = usize::try_from(crate::people::PAGE).unwrap_or(usize::MAX);
    let mut all = Vec::new();
    let mut after = 0;
    loop {
        let rows = page(after).await?;
        let done = rows.len() < full;
        after = rows.last().map_or(after, id);
        all.extend(rows);
        if done {
            return Ok(all);
        }
    }
}

/// Runs a command; what to print.
///
/// # Errors
/// What the service refuses, as the API would.
pub async fn run(state: &AppState, command: OrganiseCommand) -> Result<String, ApiError> {
    let me = Actor::command_line("slamboard admin");
    match command {
        OrganiseCommand::Audit { track, limit, .. } => {
            let rows =
                crate::db::audit::list(&state.db, track.as_deref(), None, limit.clamp(1, 10_000))
                    .await?;
            let lines: Vec<String> = rows
                .into_iter()
                .map(|r| {
                    let e = crate::audit::AuditEntry::from(r);
                    let actor = match e.actor_id {
                        Some(id) => format!("{} (account {id})", e.actor),
                        None => e.actor,
                    };
                    format!(
                        "{}  {}  {}  {}  {}  {} -> {}",
                        e.at,
                        actor,
                        e.action,
                        e.track.unwrap_or_else(|| "-".into()),
                        e.target,
                        e.before,
                        e.after
                    )
                })
                .collect();
            Ok(lines.join("\n"))
        }
        OrganiseCommand::Users { q, .. } => {
            let mut out = format!(
                "{:>5}  {:<24} {:<24} {:>11}  role         account",
                "id", "username", "team", "submissions"
            );
            for u in every_page(|after| crate::people::users(state, &q, after), |u| u.id).await? {
                out.push_str(&format!(
                    "\n{:>5}  {:<24} {:<24} {:>11}  {:<12} {}",
                    u.id,
                    u.username,
                    u.team.as_deref().unwrap_or("-"),
                    u.submissions,
                    if u.is_organiser {
                        "organiser"
                    } else {
                        "participant"
                    },
                    if u.disabled_at.is_some() {
                        "disabled"
                    } else {
                        "active"
                    }
                ));
            }
            Ok(out)
        }
        OrganiseCommand::Teams { q, .. } => {
            let mut out = format!(
                "{:>5}  {:<32} {:>7} {:>11}",
                "id", "team", "members", "submissions"
            );
            for t in every_page(|after| crate::people::teams(state, &q, after), |t| t.id).await? {
                out.push_str(&format!(
                    "\n{:>5}  {:<32} {:>7} {:>11}",
                    t.id, t.name, t.members, t.submissions
                ));
            }
            Ok(out)
        }
        OrganiseCommand::User {
            username,
            disable,
            enable,
            organiser,
            ..
        } => {
            let user = crate::db::users::by_name(&state.db, &username)
                .await?
                .ok_or_else(|| ApiError::not_found(&format!("user '{username}'")))?;
            let disabled = match (disable, enable) {
                (true, _) => Some(true),
                (_, true) => Some(false),
                _ => None,
            };
            let patch = crate::people::UserPatch {
                disabled,
                organiser,
            };
            let u = crate::people::update_user(state, &me, user.id, patch).await?;
            Ok(format!(
                "user '{}': {}, {}",
                u.username,
                if u.disabled_at.is_some() {
                    "disabled"
                } else {
                    "active"
                },
                if u.is_organiser {
                    "organiser"
                } else {
                    "participant"
                }
            ))
        }
        OrganiseCommand::Link {
            username,
            purpose,
            public_url,
            ..
        } => {
            let user = crate::db::users::by_name(&state.db, &username)
                .await?
                .ok_or_else(|| ApiError::not_found(&format!("user '{username}'")))?;
            let link = crate::auth::email::organiser_link(state, &me, user.id, &purpose).await?;
            // The link's path on the public address (the state has no listening address).
            let path = link
                .url
                .find("/reset/")
                .or_else(|| link.url.find("/verify/"));
            let url = match (public_url, path) {
                (Some(u), Some(at)) => u.link(&link.url[at..]),
                _ => link.url,
            };
            Ok(format!("{url}\n(works once, until {})", link.expires_at))
        }
        OrganiseCommand::TeamName {
            team,
            approve,
            refuse,
            ..
        } => match team {
            None => {
                let waiting = crate::db::teams::pending_renames(&state.db).await?;
                let mut out = format!("{} team name(s) awaiting approval", waiting.len());
                for t in waiting {
                    out.push_str(&format!(
                        "\n{} -> {}",
                        t.name,
                        t.pending_name.unwrap_or_default()
                    ));
                }
                Ok(out)
            }
            Some(name) => {
                let t = crate::db::teams::by_name(&state.db, &name)
                    .await?
                    .ok_or_else(|| ApiError::not_found(&format!("team '{name}'")))?;
                let now =
                    crate::teamwork::review_rename(state, &me, t.id, approve && !refuse).await?;
                Ok(format!("team '{name}' is called '{now}'"))
            }
        },
        OrganiseCommand::EditSequence {
            track,
            slug,
            name,
            category,
            description,
            position,
            retired,
            data_url,
            ..
        } => {
            let t = visible_track(state, &track, true).await?;
            let patch = SequencePatch {
                name,
                category,
                description,
                position,
                retired,
                split: None,
                data_url,
            };
            let s = crate::tracks::edit_sequence(state, &me, &t, &slug, patch).await?;
            Ok(format!(
                "sequence '{}' of track '{track}': column {}, {}",
                s.slug,
                s.position,
                if s.retired { "retired" } else { "ranked" }
            ))
        }
        OrganiseCommand::DeleteSequence {
            track, slug, yes, ..
        } => {
            let t = visible_track(state, &track, true).await?;
            crate::tracks::sequence_of(state, &t, &slug).await?;
            confirm(yes, format!("delete sequence '{slug}' of track '{track}'"))?;
            crate::tracks::delete_sequence(state, &me, &t, &slug).await?;
            Ok(format!("sequence '{slug}' of track '{track}' deleted"))
        }
        OrganiseCommand::ReplaceGroundTruth {
            track,
            slug,
            file,
            format,
            times,
            yes,
            ..
        } => {
            let t = visible_track(state, &track, true).await?;
            crate::tracks::sequence_of(state, &t, &slug).await?;
            confirm(
                yes,
                format!("replace the ground truth of '{slug}' and rescore track '{track}'"),
            )?;
            let files = GroundTruthForm {
                format: format.parse().map_err(ApiError::Unprocessable)?,
                gt: incoming(state, &file)?,
                times: times.as_deref().map(|p| incoming(state, p)).transpose()?,
            };
            let (s, queued) =
                crate::tracks::replace_ground_truth(state, &me, &t, &slug, files).await?;
            Ok(format!(
                "sequence '{}': new ground truth of {} poses; {queued} submission(s) queued to be scored again",
                s.slug, s.poses
            ))
        }
        OrganiseCommand::ArchiveTrack { track, undo, .. } => {
            let mut t = visible_track(state, &track, true).await?;
            crate::tracks::apply(
                &mut t,
                TrackSettings {
                    archived: Some(!undo),
                    ..TrackSettings::default()
                },
            )?;
            crate::tracks::save_track(state, &me, &t).await?;
            Ok(format!(
                "track '{track}' {}",
                if undo { "unarchived" } else { "archived" }
            ))
        }
        OrganiseCommand::CloneTrack {
            track, slug, name, ..
        } => {
            let t = visible_track(state, &track, true).await?;
            let new = crate::tracks::clone_track(state, &me, &t, slug, name).await?;
            Ok(format!(
                "track '{}' created from '{track}' (hidden, no sequences)",
                new.slug
            ))
        }
        OrganiseCommand::DeleteTrack { track, yes, .. } => {
            let t = visible_track(state, &track, true).await?;
            confirm(yes, format!("delete track '{track}' and its sequences"))?;
            crate::tracks::delete_track(state, &me, &t).await?;
            Ok(format!("track '{track}' deleted"))
        }
        OrganiseCommand::Disqualify {
            track,
            team,
            reason,
            lift,
            ..
        } => {
            let t = visible_track(state, &track, true).await?;
            if lift {
                crate::people::requalify(state, &me, &t, &team).await?;
                return Ok(format!("team '{team}' requalified on track '{track}'"));
            }
            let new = crate::people::NewDisqualification {
                team,
                reason: reason.unwrap_or_default(),
            };
            let d = crate::people::disqualify(state, &me, &t, new).await?;
            Ok(format!("team '{}' disqualified on track '{track}'", d.team))
        }
        OrganiseCommand::Retry { id, .. } => {
            crate::submissions::retry(state, &me, &id).await?;
            Ok(format!("submission {id} queued again"))
        }
        OrganiseCommand::Export { track, out, .. } => {
            let t = visible_track(state, &track, true).await?;
            let (mut file, count) = crate::archive::track_zip(state, &t).await?;
            let mut dest = std::fs::File::create(&out)
                .map_err(|e| ApiError::BadRequest(format!("{}: {e}", out.display())))?;
            std::io::copy(&mut file, &mut dest).map_err(crate::error::storage_error)?;
            Ok(format!(
                "{count} submission(s) of track '{track}' written to {}",
                out.display()
            ))
        }
    }
}
