//! Command-line interface (SPEC 4): one clap structure; each subcommand in its own module.

use std::io::Read;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;

use clap::{Parser, Subcommand};

use crate::clock::SystemClock;
use crate::config::{DataArgs, LogFormat, ServeConfig};
use crate::state::AppState;

pub mod account;
pub mod client;
pub mod eval;
pub mod organise;

/// slamboard: SLAM benchmark challenges with evo-exact ATE and SubT-MRS robustness.
#[derive(Debug, Parser)]
#[command(name = "slamboard", version, about)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Evaluate one estimate against one ground truth with exactly the server's code.
    Eval(eval::EvalArgs),
    /// Run the web server with an in-process evaluator worker.
    Serve(Box<ServeConfig>),
    /// Run an evaluator worker only: on the server's database and files (the same data
    /// directory with SQLite, or the same PostgreSQL and bucket), or with `--server URL`
    /// through the worker API only (token in SLAMBOARD_WORKER_TOKEN).
    Worker(Box<WorkerArgs>),
    /// Administration: organisers and tracks.
    Admin(AdminArgs),
    /// Write a consistent copy of the database while the server runs (SQLite; on
    /// PostgreSQL use pg_dump).
    Backup(BackupArgs),
    /// Apply the pending database migrations and exit (for `serve --migrate skip`).
    Migrate(DataArgs),
    /// Copy every row of one database into a new, empty one (SQLite to PostgreSQL, say);
    /// files stay in the data directory.
    CopyDb(CopyDataArgs),
    /// Check trajectory files offline with the server's upload validation.
    Validate(client::ValidateArgs),
    /// Upload a submission to a server (token in SLAMBOARD_TOKEN).
    Submit(Box<client::SubmitArgs>),
    /// Show a submission's status and results (token in SLAMBOARD_TOKEN).
    Status(client::StatusArgs),
    /// Print a track's leaderboard as a table, CSV, JSON or LaTeX.
    Leaderboard(client::LeaderboardArgs),
    /// Your account on a server: address, notifications, password, reset links, deletion
    /// (token in SLAMBOARD_TOKEN).
    Account(account::AccountArgs),
    /// Your team on a server: join, leave, and the captain's tools (token in SLAMBOARD_TOKEN).
    Team(account::TeamArgs),
}

/// `slamboard worker`.
#[derive(Debug, Clone, clap::Args)]
pub struct WorkerArgs {
    #[command(flatten)]
    pub config: ServeConfig,
    /// This worker's name, recorded on every job it claims and in the registry of workers
    /// (the queue page, `GET /api/v1/workers`): `<hostname>-<pid>` by default; a worker through
    /// `--server` sends it with each request.
    #[arg(long, env = "SLAMBOARD_WORKER_NAME", default_value_t = crate::queue::default_worker_name())]
    pub worker_name: String,
    /// Take jobs of these tracks only (slugs, comma-separated; every track by default). A
    /// worker through `--server` is limited by its token as well.
    #[arg(long, env = "SLAMBOARD_WORKER_TRACKS", value_delimiter = ',')]
    pub tracks: Vec<String>,
    /// Serve this worker's metrics (evaluations and their durations, failures, claims,
    /// heartbeats) as `GET /metrics` on this address, e.g. `127.0.0.1:9101`.
    #[arg(long, env = "SLAMBOARD_WORKER_METRICS_BIND")]
    pub metrics_bind: Option<std::net::SocketAddr>,
    /// Work through this server's worker API (`https://board.example.org`) instead of its
    /// database: the worker then needs only HTTP(S) and a worker token (in
    /// SLAMBOARD_WORKER_TOKEN); `--data-dir` holds its cache of the jobs' files.
    #[arg(long = "server", env = "SLAMBOARD_WORKER_SERVER")]
    pub server: Option<String>,
}

/// `slamboard copy-db`.
#[derive(Debug, clap::Args)]
pub struct CopyDataArgs {
    /// The database to copy: `sqlite://PATH` (e.g. `sqlite://slamboard-data/slamboard.db`)
    /// or `postgres://...`. It is brought to the current schema first.
    #[arg(long)]
    pub from: String,
    /// The new, empty database: `postgres://...` or `sqlite://PATH`.
    #[arg(long)]
    pub to: String,
}

/// Opens `sqlite://PATH` or `postgres://...` (migrating it to the current schema).
async fn open_url(url: &str) -> Result<crate::db::Db, sqlx::Error> {
    let config = ServeConfig::for_data_dir(PathBuf::from("."));
    let mut options = config.db_options();
    match url.strip_prefix("sqlite://") {
        Some(path) => {
            options.url = None;
            options.path = PathBuf::from(path);
        }
        None => options.url = Some(url.to_owned()),
    }
    crate::db::Db::connect(&options).await
}

/// `slamboard admin`.
#[derive(Debug, clap::Args)]
pub struct AdminArgs {
    #[command(subcommand)]
    pub command: AdminCommand,
}

/// Administration commands.
#[derive(Debug, Subcommand)]
pub enum AdminCommand {
    /// Create an organiser (or give an existing user the role); the password is read from
    /// standard input.
    CreateOrganiser {
        #[command(flatten)]
        db: DataArgs,
        #[arg(long)]
        username: String,
        /// Read the password from standard input (required: passwords never go on the command line).
        #[arg(long, required = true)]
        password_stdin: bool,
    },
    /// Worker tokens of remote evaluator workers (`slamboard worker --server URL`).
    WorkerToken {
        #[command(flatten)]
        db: DataArgs,
        #[command(subcommand)]
        action: WorkerTokenAction,
    },
    /// The challenge's name, texts and timeline, and its announcements.
    Challenge {
        #[command(flatten)]
        db: DataArgs,
        #[command(subcommand)]
        action: ChallengeAction,
    },
    /// Create a track with the SPEC defaults (edit it further through the API).
    CreateTrack {
        #[command(flatten)]
        db: DataArgs,
        #[arg(long)]
        slug: String,
        #[arg(long)]
        name: String,
        #[arg(long, default_value = "")]
        modality: String,
    },
    #[command(flatten)]
    Organise(organise::OrganiseCommand),
}

/// `slamboard admin challenge ...`.
#[derive(Debug, Subcommand)]
pub enum ChallengeAction {
    /// Print the challenge (name, Markdown texts, timeline) as JSON.
    Show,
    /// Change the name, texts (Markdown files) or timeline (a JSON file of
    /// `[{"at": "2026-12-31T23:59:00Z", "title": "..."}]`); what is not given is kept.
    Set {
        #[arg(long)]
        name: Option<String>,
        #[arg(long)]
        overview_file: Option<PathBuf>,
        #[arg(long)]
        rules_file: Option<PathBuf>,
        #[arg(long)]
        evaluation_file: Option<PathBuf>,
        #[arg(long)]
        submission_file: Option<PathBuf>,
        #[arg(long)]
        timeline_file: Option<PathBuf>,
        /// Whether registration needs an e-mail address.
        #[arg(long)]
        require_email: Option<bool>,
        /// Most members of a team (0: no limit).
        #[arg(long)]
        max_team_size: Option<u32>,
        /// Whether a team's new name waits for an organiser's approval.
        #[arg(long)]
        approve_team_names: Option<bool>,
    },
    /// Post an announcement (its text, Markdown, from a file).
    Announce {
        #[arg(long)]
        title: String,
        #[arg(long)]
        body_file: PathBuf,
        /// For one track only.
        #[arg(long)]
        track: Option<String>,
    },
}

/// `slamboard admin worker-token ...`.
#[derive(Debug, Subcommand)]
pub enum WorkerTokenAction {
    /// Create a token (printed once) for the worker called NAME.
    Create {
        #[arg(long)]
        name: String,
        /// Limit its workers to these tracks (slugs, comma-separated): they claim, and read
        /// the files of, those tracks' jobs only. Every track by default.
        #[arg(long, value_delimiter = ',')]
        tracks: Vec<String>,
    },
    /// List the tokens (never their secrets).
    List,
    /// Revoke a token by its id.
    Revoke {
        #[arg(long)]
        id: i64,
    },
}

/// `slamboard backup`.
#[derive(Debug, clap::Args)]
pub struct BackupArgs {
    #[command(flatten)]
    pub db: DataArgs,
    /// Where to write the copy (must not exist).
    pub dest: PathBuf,
}

/// Starts logging (text or JSON, on standard output) at `info` unless `RUST_LOG` says
/// otherwise. Text has ANSI colours only on a terminal (a file or a pipe gets plain text);
/// JSON has one object a line with the event's fields at its top level (`message`,
/// `http.status`, ...), as log collectors expect.
pub fn init_tracing(format: LogFormat) {
    use std::io::IsTerminal;
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| "info,sqlx=warn,tower_http=warn".into());
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::stdout().is_terminal());
    let _ = match format {
        LogFormat::Json => builder.json().flatten_event(true).try_init(),
        LogFormat::Text => builder.try_init(),
    };
}

fn runtime() -> std::io::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
}

fn fail(e: impl std::fmt::Display) -> ExitCode {
    eprintln!("slamboard: {e}");
    ExitCode::from(1)
}

/// Runs a parsed command line and returns the process exit code.
pub fn run(cli: Cli) -> ExitCode {
    match cli.command {
        Command::Eval(args) => eval::run(&args),
        Command::Serve(config) => {
            init_tracing(config.log_format);
            let rt = match runtime() {
                Ok(rt) => rt,
                Err(e) => return fail(e),
            };
            rt.block_on(async move {
                let listener = match crate::http::bind(&config.bind).await {
                    Ok(l) => l,
                    Err(e) => return fail(format!("cannot listen on {}: {e}", config.bind)),
                };
                match crate::run(*config, listener, crate::shutdown_signal()).await {
                    Ok(()) => ExitCode::SUCCESS,
                    Err(e) => fail(e),
                }
            })
        }
        Command::Worker(args) => {
            let WorkerArgs {
                config,
                server,
                worker_name,
                tracks,
                metrics_bind,
            } = *args;
            init_tracing(config.log_format);
            let rt = match runtime() {
                Ok(rt) => rt,
                Err(e) => return fail(e),
            };
            if let Some(server) = server {
                let identity = crate::queue::remote::Identity {
                    name: worker_name,
                    started_at: crate::clock::Clock::now_ms(&SystemClock),
                    tracks,
                };
                return rt.block_on(remote_worker(&server, &config, identity, metrics_bind));
            }
            rt.block_on(async move {
                let state = match AppState::open(config, Arc::new(SystemClock)).await {
                    Ok(s) => s,
                    Err(e) => return fail(e),
                };
                if let Err(e) = state.lock_data_dir() {
                    return fail(e);
                }
                let tracks = match crate::auth::workers::known_tracks(&state, &tracks).await {
                    Ok(t) => t,
                    Err(e) => return fail(e.public_message()),
                };
                let cancel = tokio_util::sync::CancellationToken::new();
                let stop = cancel.clone();
                tokio::spawn(async move {
                    crate::shutdown_signal().await;
                    stop.cancel();
                });
                if let Some(addr) = metrics_bind
                    && let Err(e) =
                        crate::metrics::serve(addr, state.metrics.clone(), cancel.clone()).await
                {
                    return fail(format!("--metrics-bind {addr}: {e}"));
                }
                crate::queue::Worker::new(state.clone(), worker_name)
                    .with_tracks(tracks)
                    .run(cancel)
                    .await;
                state.db.close().await;
                ExitCode::SUCCESS
            })
        }
        Command::Admin(args) => admin(args),
        Command::Backup(args) => {
            let rt = match runtime() {
                Ok(rt) => rt,
                Err(e) => return fail(e),
            };
            rt.block_on(async move {
                if !args.db.database_url.is_empty() {
                    return fail("on PostgreSQL, back up with pg_dump");
                }
                if args.dest.exists() {
                    return fail(format!(
                        "{} exists; give a new file name",
                        args.dest.display()
                    ));
                }
                if !args.db.db_path().exists() {
                    return fail(format!(
                        "no database at {} (give the server's --data-dir)",
                        args.db.db_path().display()
                    ));
                }
                let db = match crate::db::Db::connect(&args.db.db_options()).await {
                    Ok(db) => db,
                    Err(e) => return fail(e),
                };
                let done = db.backup(&args.dest).await;
                db.close().await;
                match done {
                    Ok(()) => {
                        println!("backup written to {}", args.dest.display());
                        ExitCode::SUCCESS
                    }
                    Err(e) => fail(e),
                }
            })
        }
        Command::Migrate(args) => {
            let rt = match runtime() {
                Ok(rt) => rt,
                Err(e) => return fail(e),
            };
            rt.block_on(async move {
                let mut options = args.db_options();
                options.migrate = false;
                if options.url.is_none()
                    && let Err(e) = std::fs::create_dir_all(&args.data_dir)
                {
                    return fail(format!("data directory {}: {e}", args.data_dir.display()));
                }
                let db = match crate::db::Db::connect(&options).await {
                    Ok(db) => db,
                    Err(e) => return fail(e),
                };
                let done = crate::db::migrate(&db).await;
                db.close().await;
                match done {
                    Ok(()) => {
                        println!("database schema up to date");
                        ExitCode::SUCCESS
                    }
                    Err(e) => fail(e),
                }
            })
        }
        Command::CopyDb(args) => {
            init_tracing(LogFormat::Text);
            let rt = match runtime() {
                Ok(rt) => rt,
                Err(e) => return fail(e),
            };
            rt.block_on(async move {
                let from = match open_url(&args.from).await {
                    Ok(db) => db,
                    Err(e) => return fail(format!("--from {}: {e}", crate::db::redact(&args.from))),
                };
                let to = match open_url(&args.to).await {
                    Ok(db) => db,
                    Err(e) => return fail(format!("--to {}: {e}", crate::db::redact(&args.to))),
                };
                let copied = crate::db::copy::copy(&from, &to).await;
                from.close().await;
                to.close().await;
                match copied {
                    Ok(tables) => {
                        for (table, rows) in tables {
                            println!("{table}: {rows} rows");
                        }
                        println!("copied; point the server at the new database (files stay in the data directory)");
                        ExitCode::SUCCESS
                    }
                    Err(e) => fail(e),
                }
            })
        }
        Command::Validate(args) => client::validate(args),
        Command::Submit(args) => client::submit(*args),
        Command::Status(args) => client::status(args),
        Command::Leaderboard(args) => client::leaderboard(args),
        Command::Account(args) => account::account(args),
        Command::Team(args) => account::team(args),
    }
}

/// `slamboard worker --server URL`.
async fn remote_worker(
    server: &str,
    config: &ServeConfig,
    identity: crate::queue::remote::Identity,
    metrics_bind: Option<std::net::SocketAddr>,
) -> ExitCode {
    if !crate::auth::workers::valid_worker_name(&identity.name) {
        return fail(format!(
            "--worker-name must be 1 to {} of A-Z a-z 0-9 . _ : -",
            crate::auth::workers::MAX_WORKER_NAME
        ));
    }
    let Ok(token) = std::env::var("SLAMBOARD_WORKER_TOKEN") else {
        return fail(
            "set SLAMBOARD_WORKER_TOKEN to a worker token (organisers create them: slamboard admin worker-token create, or the admin page)",
        );
    };
    if let Err(e) = std::fs::create_dir_all(&config.data.data_dir) {
        return fail(format!(
            "data directory {}: {e}",
            config.data.data_dir.display()
        ));
    }
    let _lock = match crate::state::lock_dir(&config.data.data_dir) {
        Ok(l) => l,
        Err(e) => return fail(e),
    };
    let worker = match crate::queue::remote::RemoteWorker::new(
        server,
        token.trim(),
        identity,
        &config.data.data_dir,
        config.data.store.cache_limit_mb.saturating_mul(1024 * 1024),
    ) {
        Ok(w) => w,
        Err(e) => return fail(e),
    };
    let cancel = tokio_util::sync::CancellationToken::new();
    let stop = cancel.clone();
    tokio::spawn(async move {
        crate::shutdown_signal().await;
        stop.cancel();
    });
    if let Some(addr) = metrics_bind
        && let Err(e) = crate::metrics::serve(addr, worker.metrics(), cancel.clone()).await
    {
        return fail(format!("--metrics-bind {addr}: {e}"));
    }
    match worker.run(cancel).await {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => fail(e),
    }
}

fn admin(args: AdminArgs) -> ExitCode {
    let rt = match runtime() {
        Ok(rt) => rt,
        Err(e) => return fail(e),
    };
    rt.block_on(async move {
        let data = match &args.command {
            AdminCommand::CreateOrganiser { db, .. }
            | AdminCommand::CreateTrack { db, .. }
            | AdminCommand::WorkerToken { db, .. }
            | AdminCommand::Challenge { db, .. } => db,
            AdminCommand::Organise(c) => c.db(),
        };
        let mut config = data.serve_config();
        // On PostgreSQL with a bucket nothing lives in the data directory: a command's files
        // in transit (a new ground truth on its way to the bucket) go through a temporary
        // one, removed when it ends.
        let scratch = if config.data.dir_is_scratch() {
            match tempfile::Builder::new().prefix("slamboard-admin").tempdir() {
                Ok(t) => {
                    config.data.data_dir = t.path().to_path_buf();
                    Some(t)
                }
                Err(e) => return fail(format!("temporary directory: {e}")),
            }
        } else {
            None
        };
        let state = match AppState::open(config, Arc::new(SystemClock)).await {
            Ok(s) => s,
            Err(e) => return fail(e),
        };
        let result = match args.command {
            AdminCommand::CreateOrganiser { username, .. } => {
                let mut password = String::new();
                if let Err(e) = std::io::stdin().read_to_string(&mut password) {
                    return fail(e);
                }
                let password = password.trim_end_matches(['\r', '\n']).to_owned();
                create_organiser(&state, &username, password)
                    .await
                    .map(|()| format!("organiser '{username}' ready"))
            }
            AdminCommand::WorkerToken { action, .. } => worker_token(&state, action).await,
            AdminCommand::Challenge { action, .. } => challenge(&state, action).await,
            AdminCommand::Organise(c) => organise::run(&state, c).await,
            AdminCommand::CreateTrack {
                slug,
                name,
                modality,
                ..
            } => {
                let settings = crate::tracks::TrackSettings {
                    slug: Some(slug.clone()),
                    name: Some(name),
                    modality: Some(modality),
                    ..Default::default()
                };
                crate::tracks::create_track(
                    &state,
                    &crate::audit::Actor::command_line("slamboard admin"),
                    settings,
                )
                .await
                .map(|_| format!("track '{slug}' created"))
            }
        };
        state.db.close().await;
        drop(scratch);
        match result {
            Ok(msg) => {
                println!("{msg}");
                ExitCode::SUCCESS
            }
            Err(e) => fail(e.public_message()),
        }
    })
}

/// `slamboard admin challenge ...`: what to print.
async fn challenge(
    state: &AppState,
    action: ChallengeAction,
) -> Result<String, crate::error::ApiError> {
    use crate::error::ApiError;
    let read = |path: Option<PathBuf>| {
        path.map(|p| {
            std::fs::read_to_string(&p)
                .map_err(|e| ApiError::BadRequest(format!("{}: {e}", p.display())))
        })
        .transpose()
    };
    match action {
        ChallengeAction::Show => {
            let c = crate::challenge::get(state).await?;
            serde_json::to_string_pretty(&c).map_err(ApiError::internal)
        }
        ChallengeAction::Set {
            name,
            overview_file,
            rules_file,
            evaluation_file,
            submission_file,
            timeline_file,
            require_email,
            max_team_size,
            approve_team_names,
        } => {
            let timeline = read(timeline_file)?
                .map(|t| {
                    serde_json::from_str(&t)
                        .map_err(|e| ApiError::Unprocessable(format!("timeline file: {e}")))
                })
                .transpose()?;
            let patch = crate::challenge::ChallengePatch {
                name,
                overview: read(overview_file)?,
                rules: read(rules_file)?,
                evaluation: read(evaluation_file)?,
                submission: read(submission_file)?,
                timeline,
                require_email,
                max_team_size,
                approve_team_names,
            };
            let c = crate::challenge::update(
                state,
                &crate::audit::Actor::command_line("slamboard admin"),
                patch,
            )
            .await?;
            Ok(format!(
                "challenge '{}' saved ({} timeline events)",
                c.name,
                c.timeline.len()
            ))
        }
        ChallengeAction::Announce {
            title,
            body_file,
            track,
        } => {
            let body = read(Some(body_file))?.unwrap_or_default();
            let new = crate::challenge::NewAnnouncement { title, body, track };
            let a = crate::challenge::announce(
                state,
                &crate::audit::Actor::command_line("slamboard admin"),
                new,
            )
            .await?;
            Ok(format!("announcement {} posted: {}", a.id, a.title))
        }
    }
}

/// `slamboard admin worker-token ...`: what to print.
async fn worker_token(
    state: &AppState,
    action: WorkerTokenAction,
) -> Result<String, crate::error::ApiError> {
    use crate::db::worker_tokens;
    match action {
        WorkerTokenAction::Create { name, tracks } => {
            let (id, token) = crate::auth::workers::create(
                state,
                &crate::audit::Actor::command_line("slamboard admin"),
                &name,
                &tracks,
            )
            .await?;
            let limit = if tracks.is_empty() {
                String::new()
            } else {
                format!(", tracks {}", tracks.join(","))
            };
            Ok(format!(
                "worker token {id} for '{}'{limit} (shown once): {token}",
                name.trim()
            ))
        }
        WorkerTokenAction::List => {
            let rows = worker_tokens::list(&state.db).await?;
            let mut out = format!(
                "{:>4}  {:<24} {:<14} {:<24} {:<8} {}",
                "id", "name", "prefix", "created", "state", "tracks"
            );
            for t in rows {
                let state = if t.revoked_at.is_some() {
                    "revoked"
                } else {
                    "live"
                };
                let tracks = if t.tracks.is_empty() {
                    "every track"
                } else {
                    t.tracks.as_str()
                };
                out.push_str(&format!(
                    "\n{:>4}  {:<24} {:<14} {:<24} {state:<8} {tracks}",
                    t.id,
                    t.name,
                    t.prefix,
                    crate::clock::rfc3339(t.created_at)
                ));
            }
            Ok(out)
        }
        WorkerTokenAction::Revoke { id } => {
            if crate::auth::workers::revoke(
                state,
                &crate::audit::Actor::command_line("slamboard admin"),
                id,
            )
            .await?
            {
                Ok(format!("worker token {id} revoked"))
            } else {
                Err(crate::error::ApiError::NotFound(format!(
                    "no live worker token {id}"
                )))
            }
        }
    }
}

/// Creates an organiser, or gives an existing user the role and this password.
///
/// # Errors
/// 422 for a bad username or password.
pub async fn create_organiser(
    state: &AppState,
    username: &str,
    password: String,
) -> Result<(), crate::error::ApiError> {
    crate::auth::check_username(username)?;
    crate::auth::check_password(&password, &[username])?;
    let hash = crate::auth::hash_password(&state.hashing, password).await?;
    let mut tx = state.db.begin_write().await?;
    let (id, before) = match crate::db::users::by_name(&mut tx, username).await? {
        Some(u) => {
            crate::db::users::set_organiser(&mut tx, u.id, &hash).await?;
            (u.id, serde_json::json!({"organiser": u.is_organiser}))
        }
        None => (
            crate::db::users::insert(&mut tx, username, &hash, true, state.now()).await?,
            serde_json::Value::Null,
        ),
    };
    // The password is not recorded, only that it was set.
    let action =
        crate::audit::Action::new("user.create_organiser", None, format!("{username} ({id})"))
            .change(
                before,
                serde_json::json!({"organiser": true, "password": "set"}),
            );
    let actor = crate::audit::Actor::command_line("slamboard admin");
    crate::audit::record(&mut tx, &actor, state.now(), action).await?;
    tx.commit().await?;
    Ok(())
}
