//! The client side of the command line (SPEC 4): `validate` (offline, with exactly the
//! server's upload validation), `submit` (with a progress bar, `--wait` for the results),
//! `status` and `leaderboard`. The token comes from `SLAMBOARD_TOKEN`, never from a flag.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use futures_util::StreamExt;
use serde_json::Value;

use crate::store::Store;
use crate::upload::{self, ExpectedSequence, FileRules, IncomingFile};

/// Where the server is, and how long to wait for it.
#[derive(Debug, Clone, clap::Args)]
pub struct ServerArgs {
    /// Base URL of the slamboard server.
    #[arg(
        long,
        env = "SLAMBOARD_SERVER",
        default_value = "http://127.0.0.1:8080"
    )]
    pub server: String,
    #[command(flatten)]
    pub wait: Wait,
}

/// How long the client waits for a server (`--timeout-s`), for every command that asks one.
#[derive(Debug, Clone, Copy, clap::Args)]
pub struct Wait {
    /// Seconds to wait for the server: to connect, and for each answer (an upload's bytes may
    /// take longer, as long as the connection moves: a read or write that stalls this long
    /// ends it).
    #[arg(long, env = "SLAMBOARD_TIMEOUT_S", default_value_t = 30, value_parser = clap::value_parser!(u64).range(1..=3600))]
    pub timeout_s: u64,
}

impl ServerArgs {
    /// The server's URL of `path` (`/api/v1/...`).
    pub(super) fn url(&self, path: &str) -> String {
        format!("{}{path}", self.server.trim_end_matches('/'))
    }

    /// An HTTP client bounded by `--timeout-s`: to connect, and for each read from the
    /// server. A request made with [`ServerArgs::bounded`] is bounded as a whole too.
    pub(super) fn client(&self) -> CliResult<reqwest::Client> {
        client_with_timeout(self.wait.timeout_s)
    }

    /// `req` bounded as a whole by `--timeout-s` (not for uploads).
    pub(super) fn bounded(&self, req: reqwest::RequestBuilder) -> reqwest::RequestBuilder {
        req.timeout(Duration::from_secs(self.wait.timeout_s))
    }

    /// A failed request to `url` as the user reads it: its cause ("Connection refused", "invalid
    /// peer certificate: UnknownIssuer"), or that no answer came within `--timeout-s`.
    pub(super) fn failed(&self, url: &str, e: &reqwest::Error) -> Failure {
        // reqwest's message names the URL; without one (a body cut later) it is added.
        let what = crate::outbound::describe(e);
        let what = if e.url().is_some() {
            what
        } else {
            format!("{url}: {what}")
        };
        if e.is_timeout() {
            runtime_error(format!(
                "no answer within {} s (--timeout-s): {what}",
                self.wait.timeout_s
            ))
        } else {
            runtime_error(what)
        }
    }

    /// `GET url` (bounded) with the token if given: the JSON answer, or the server's error.
    pub(super) async fn get_json(
        &self,
        http: &reqwest::Client,
        url: &str,
        token: Option<&str>,
    ) -> CliResult<Value> {
        let mut req = self.bounded(http.get(url));
        if let Some(t) = token {
            req = req.bearer_auth(t);
        }
        let resp = req.send().await.map_err(|e| self.failed(url, &e))?;
        json_or_error(resp).await
    }
}

fn client_with_timeout(timeout_s: u64) -> CliResult<reqwest::Client> {
    let t = Duration::from_secs(timeout_s);
    crate::outbound::client_builder()
        .connect_timeout(t)
        .read_timeout(t)
        .build()
        .map_err(|e| {
            runtime_error(format!(
                "cannot set up HTTPS: {}",
                crate::outbound::describe(&e)
            ))
        })
}

/// `slamboard validate`.
#[derive(Debug, clap::Args)]
pub struct ValidateArgs {
    /// The track's sequence slugs (or give --server and --track to fetch them).
    #[arg(long, value_delimiter = ',', conflicts_with = "track")]
    pub sequences: Vec<String>,
    /// Base URL of a server to fetch the sequence list from.
    #[arg(long, env = "SLAMBOARD_SERVER", requires = "track")]
    pub server: Option<String>,
    /// Track whose sequences to fetch.
    #[arg(long)]
    pub track: Option<String>,
    // `--timeout-s`, used with --server.
    #[command(flatten)]
    pub wait: Wait,
    /// Print the outcome as one JSON object (`valid`, `files`, `missing`, or `error`).
    #[arg(long)]
    pub json: bool,
    /// Most poses accepted per file.
    #[arg(long, default_value_t = 2_000_000)]
    pub max_poses: usize,
    /// The track's robustness mode (spec, rm-head, rm-dec2024, rm-superloc), whose official
    /// reader must read the files too; with --server, the track's own.
    #[arg(long, default_value = "spec", conflicts_with = "track")]
    pub robustness_mode: slamboard_evaluator::RobustnessMode,
    /// Trajectory files, or one zip.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
}

/// `slamboard submit`.
#[derive(Debug, clap::Args)]
pub struct SubmitArgs {
    #[command(flatten)]
    pub server: ServerArgs,
    /// Track to submit to.
    #[arg(long)]
    pub track: String,
    /// The Table-2 metadata of the method.
    #[command(flatten)]
    pub metadata: crate::domain::Metadata,
    /// Make a retry of this command return the first submission instead of a second one.
    #[arg(long)]
    pub idempotency_key: Option<String>,
    /// Follow the submission to `done` or `failed` and print its results (exit 1 on failed).
    #[arg(long)]
    pub wait: bool,
    /// Print the server's JSON answer (with --wait: the finished submission) instead of text.
    #[arg(long)]
    pub json: bool,
    /// Trajectory files named <sequence>.<ext>, or one zip.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
}

/// `slamboard status`.
#[derive(Debug, clap::Args)]
pub struct StatusArgs {
    #[command(flatten)]
    pub server: ServerArgs,
    /// Submission id.
    pub id: String,
    /// Print the server's JSON answer instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Output formats of `slamboard leaderboard`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum LeaderboardFormat {
    Table,
    Csv,
    Json,
    Latex,
}

/// `slamboard leaderboard`.
#[derive(Debug, clap::Args)]
pub struct LeaderboardArgs {
    #[command(flatten)]
    pub server: ServerArgs,
    #[arg(long)]
    pub track: String,
    #[arg(long, value_enum, default_value = "table")]
    pub format: LeaderboardFormat,
    /// The same as `--format json`: the server's JSON answer.
    #[arg(long, conflicts_with = "format")]
    pub json: bool,
    /// `public` (the public sequences) or `final` (after the reveal); the server's default
    /// when not given (`final` once the track's private sequences are revealed).
    #[arg(long, value_parser = ["public", "final"])]
    pub phase: Option<String>,
}

/// A failure of a client command: the message and the exit code.
#[derive(Debug)]
pub(super) struct Failure(String, u8);

pub(super) type CliResult<T> = Result<T, Failure>;

pub(super) fn usage(msg: impl Into<String>) -> Failure {
    Failure(msg.into(), 2)
}

pub(super) fn runtime_error(msg: impl Into<String>) -> Failure {
    Failure(msg.into(), 1)
}

fn finish(r: CliResult<()>) -> ExitCode {
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure(msg, code)) => {
            eprintln!("{msg}");
            ExitCode::from(code)
        }
    }
}

pub(super) fn block_on<F: std::future::Future<Output = CliResult<()>>>(f: F) -> ExitCode {
    finish(block_on_result(f))
}

fn block_on_result<T, F: std::future::Future<Output = CliResult<T>>>(f: F) -> CliResult<T> {
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| runtime_error(e.to_string()))?
        .block_on(f)
}

pub(super) fn token() -> CliResult<String> {
    std::env::var("SLAMBOARD_TOKEN")
        .ok()
        .filter(|t| !t.is_empty())
        .ok_or_else(|| {
            usage("set SLAMBOARD_TOKEN to an API token (from the team page or POST /api/v1/tokens)")
        })
}

pub(super) async fn json_or_error(resp: reqwest::Response) -> CliResult<Value> {
    let status = resp.status();
    let body: Value = resp.json().await.unwrap_or(Value::Null);
    if status.is_success() {
        Ok(body)
    } else {
        let msg = body["error"]["message"]
            .as_str()
            .unwrap_or("(no message)")
            .to_owned();
        let code = if status.as_u16() == 422 { 2 } else { 1 };
        Err(Failure(format!("server answered {status}: {msg}"), code))
    }
}

async fn fetch_sequences(
    server: &ServerArgs,
    http: &reqwest::Client,
    track: &str,
) -> CliResult<(Vec<ExpectedSequence>, FileRules)> {
    let t = server
        .get_json(http, &server.url(&format!("/api/v1/tracks/{track}")), None)
        .await?;
    let seqs = t["sequences"]
        .as_array()
        .map(|a| {
            a.iter()
                .enumerate()
                .filter_map(|(i, s)| {
                    Some(ExpectedSequence {
                        id: i as i64,
                        slug: s["slug"].as_str()?.to_owned(),
                        gt_poses: None,
                    })
                })
                .collect()
        })
        .unwrap_or_default();
    let max_poses = t["max_poses"]
        .as_u64()
        .and_then(|n| usize::try_from(n).ok())
        .unwrap_or(2_000_000);
    let robustness_mode = t["robustness_mode"]
        .as_str()
        .and_then(|m| m.parse().ok())
        .unwrap_or_default();
    Ok((
        seqs,
        FileRules {
            max_poses,
            robustness_mode,
        },
    ))
}

/// What `validate` found: the accepted files and the sequences no file is for.
#[derive(Debug, serde::Serialize)]
struct Checked {
    files: Vec<CheckedFile>,
    missing: Vec<String>,
}

#[derive(Debug, serde::Serialize)]
struct CheckedFile {
    file: String,
    sequence: String,
    format: String,
    poses: usize,
}

impl Checked {
    /// One line per accepted file, then the missing sequences.
    fn lines(&self) -> Vec<String> {
        let mut lines: Vec<String> = self
            .files
            .iter()
            .map(|f| {
                format!(
                    "{}: sequence {} ({}, {} poses)",
                    f.file, f.sequence, f.format, f.poses
                )
            })
            .collect();
        if !self.missing.is_empty() {
            lines.push(format!(
                "missing (the entry will be incomplete): {}",
                self.missing.join(", ")
            ));
        }
        lines
    }
}

/// Validates files as the server would (without the GT pose count of KITTI files, which
/// only the server knows).
fn validate_files(
    expected: &[ExpectedSequence],
    files: &[PathBuf],
    rules: FileRules,
) -> CliResult<Checked> {
    let dir = tempfile::tempdir().map_err(|e| runtime_error(e.to_string()))?;
    let store = Store::open(dir.path()).map_err(|e| runtime_error(e.to_string()))?;
    let mut incoming = Vec::new();
    for path in files {
        let file =
            std::fs::File::open(path).map_err(|e| usage(format!("{}: {e}", path.display())))?;
        let upload = store
            .write_temp(file, u64::MAX)
            .map_err(|e| runtime_error(e.to_string()))?;
        let name = path.file_name().map_or_else(
            || path.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        incoming.push(IncomingFile { name, upload });
    }
    let expanded = upload::expand(&store, incoming, 4 * 1024 * 1024 * 1024)
        .map_err(|e| usage(e.public_message()))?;
    let accepted = upload::validate_submission(expected, expanded, rules)
        .map_err(|e| usage(e.public_message()))?;
    let missing = expected
        .iter()
        .filter(|s| !accepted.iter().any(|a| a.slug == s.slug))
        .map(|s| s.slug.clone())
        .collect();
    let files = accepted
        .into_iter()
        .map(|a| CheckedFile {
            file: a.file_name,
            sequence: a.slug,
            format: a.format.to_string(),
            poses: a.poses,
        })
        .collect();
    Ok(Checked { files, missing })
}

/// `slamboard validate`.
pub fn validate(args: ValidateArgs) -> ExitCode {
    let json = args.json;
    let done = block_on_result(async move {
        let (expected, rules) = match (&args.server, &args.track) {
            (Some(server), Some(track)) => {
                let server = ServerArgs {
                    server: server.clone(),
                    wait: args.wait,
                };
                fetch_sequences(&server, &server.client()?, track).await?
            }
            _ if !args.sequences.is_empty() => (
                args.sequences
                    .iter()
                    .enumerate()
                    .map(|(i, s)| ExpectedSequence {
                        id: i as i64,
                        slug: s.clone(),
                        gt_poses: None,
                    })
                    .collect(),
                FileRules {
                    max_poses: args.max_poses,
                    robustness_mode: args.robustness_mode,
                },
            ),
            _ => {
                return Err(usage(
                    "give --sequences SLUG[,SLUG...] or --server URL --track SLUG",
                ));
            }
        };
        let files = args.files.clone();
        tokio::task::spawn_blocking(move || validate_files(&expected, &files, rules))
            .await
            .map_err(|e| runtime_error(e.to_string()))?
    });
    match (done, json) {
        (Ok(checked), true) => {
            let mut v = serde_json::to_value(&checked).unwrap_or(Value::Null);
            v["valid"] = Value::Bool(true);
            println!("{v}");
            ExitCode::SUCCESS
        }
        (Ok(checked), false) => {
            for l in checked.lines() {
                println!("{l}");
            }
            println!("valid");
            ExitCode::SUCCESS
        }
        // Refused files are the answer, on standard output; the exit code says which.
        (Err(Failure(msg, code)), true) => {
            println!("{}", serde_json::json!({"valid": false, "error": msg}));
            ExitCode::from(code)
        }
        (Err(f), false) => finish(Err(f)),
    }
}

/// The upload's progress bar (indicatif). On a terminal it is drawn in place; elsewhere
/// (a log, a pipe) indicatif draws nothing and [`finish_upload`] prints one line instead.
fn upload_bar(total: u64) -> indicatif::ProgressBar {
    let style = indicatif::ProgressStyle::with_template(
        "uploading [{bar:30}] {percent:>3}% {binary_bytes}/{binary_total_bytes}",
    )
    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
    .progress_chars("#-");
    indicatif::ProgressBar::new(total).with_style(style)
}

fn finish_upload(bar: &indicatif::ProgressBar, total: u64) {
    if bar.is_hidden() {
        eprintln!("uploaded {} KiB", total.div_ceil(1024));
    } else {
        bar.finish();
    }
}

fn zip_files(files: &[PathBuf]) -> CliResult<Vec<u8>> {
    if files.len() == 1
        && files[0]
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("zip"))
    {
        return std::fs::read(&files[0]).map_err(|e| usage(format!("{}: {e}", files[0].display())));
    }
    let mut zip = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    for path in files {
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .ok_or_else(|| usage(format!("{}: not a file", path.display())))?;
        let bytes = std::fs::read(path).map_err(|e| usage(format!("{}: {e}", path.display())))?;
        zip.start_file(name, zip::write::SimpleFileOptions::default())
            .map_err(|e| runtime_error(e.to_string()))?;
        zip.write_all(&bytes)
            .map_err(|e| runtime_error(e.to_string()))?;
    }
    Ok(zip
        .finish()
        .map_err(|e| runtime_error(e.to_string()))?
        .into_inner())
}

fn print_results(v: &Value) {
    println!(
        "submission {} on {}: {}",
        v["id"].as_str().unwrap_or(""),
        v["track"].as_str().unwrap_or(""),
        v["status"].as_str().unwrap_or("")
    );
    if let Some(e) = v["error"].as_str() {
        println!("error: {e}");
    }
    let num = |x: &Value| {
        x.as_f64()
            .map_or_else(|| "-".to_owned(), |f| format!("{f:.3}"))
    };
    if v["summary"].is_object() {
        println!(
            "average: ATE {} m, R_p {}, R_r {}{}",
            num(&v["summary"]["ate"]),
            num(&v["summary"]["r_p"]),
            num(&v["summary"]["r_r"]),
            if v["complete"] == true {
                ""
            } else {
                " (incomplete*)"
            }
        );
    }
    if let Some(seqs) = v["sequences"].as_object() {
        println!(
            "{:<24}{:<9}{:>10}{:>8}{:>8}  message",
            "sequence", "status", "ATE (m)", "R_p", "R_r"
        );
        for (slug, r) in seqs {
            println!(
                "{slug:<24}{:<9}{:>10}{:>8}{:>8}  {}",
                r["status"].as_str().unwrap_or(""),
                num(&r["ate"]),
                num(&r["r_p"]),
                num(&r["r_r"]),
                r["error"].as_str().unwrap_or("")
            );
        }
    }
}

/// `slamboard submit`.
pub fn submit(args: SubmitArgs) -> ExitCode {
    block_on(async move {
        let token = token()?;
        let http = args.server.client()?;
        let (expected, rules) = fetch_sequences(&args.server, &http, &args.track).await?;
        let files = args.files.clone();
        let checked = tokio::task::spawn_blocking(move || validate_files(&expected, &files, rules))
            .await
            .map_err(|e| runtime_error(e.to_string()))??;
        for l in checked.lines() {
            eprintln!("{l}");
        }
        let body = bytes::Bytes::from(zip_files(&args.files)?);
        // One key for every try: a retried upload that the server had stored already is
        // answered with that submission, never stored twice.
        let key = args
            .idempotency_key
            .clone()
            .unwrap_or_else(|| format!("cli-{}", hex::encode(rand::random::<[u8; 16]>())));
        let started = std::time::Instant::now();
        let mut tries = 0;
        let resp = loop {
            tries += 1;
            let sent = send_upload(&http, &token, &args, &key, body.clone()).await;
            let wait = match &sent {
                Ok(r) if matches!(r.status().as_u16(), 502..=504) => {
                    let asked = r
                        .headers()
                        .get(reqwest::header::RETRY_AFTER)
                        .and_then(|v| v.to_str().ok())
                        .and_then(|v| v.trim().parse::<u64>().ok());
                    Some((format!("the server answered {}", r.status()), asked))
                }
                Err(e) if !e.is_builder() => Some((
                    format!("the upload failed ({})", crate::outbound::describe(e)),
                    None,
                )),
                _ => None,
            };
            match wait {
                Some((why, asked))
                    if tries < UPLOAD_TRIES && started.elapsed() < UPLOAD_PATIENCE =>
                {
                    let backoff = Duration::from_secs(asked.unwrap_or(1 << (tries - 1)).min(30));
                    eprintln!(
                        "{why}; trying again in {} s with the same Idempotency-Key (try {} of {UPLOAD_TRIES})",
                        backoff.as_secs(),
                        tries + 1
                    );
                    tokio::time::sleep(backoff).await;
                }
                _ => {
                    let url = args
                        .server
                        .url(&format!("/api/v1/tracks/{}/submissions", args.track));
                    break sent.map_err(|e| args.server.failed(&url, &e))?;
                }
            }
        };
        let v = json_or_error(resp).await?;
        let id = v["id"].as_str().unwrap_or_default().to_owned();
        if !args.wait {
            if args.json {
                println!("{v}");
            } else {
                println!("submission {id} {}", v["status"].as_str().unwrap_or(""));
            }
            return Ok(());
        }
        if !args.json {
            println!("submission {id} {}", v["status"].as_str().unwrap_or(""));
        }
        let waiting = indicatif::ProgressBar::new_spinner().with_style(
            indicatif::ProgressStyle::with_template("{msg:<10} {spinner} {elapsed}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_spinner()),
        );
        let mut last = String::new();
        loop {
            let url = args.server.url(&format!("/api/v1/submissions/{id}"));
            let v = args.server.get_json(&http, &url, Some(&token)).await?;
            let status = v["status"].as_str().unwrap_or("").to_owned();
            if status != last {
                // Off a terminal, each change of status is a line of its own.
                if waiting.is_hidden() {
                    eprintln!("{status}");
                }
                waiting.set_message(status.clone());
                last = status.clone();
            }
            if matches!(status.as_str(), "done" | "failed" | "cancelled") {
                waiting.finish();
                if args.json {
                    println!("{v}");
                } else {
                    print_results(&v);
                }
                return if status == "done" {
                    Ok(())
                } else {
                    Err(runtime_error(format!("submission {id} {status}")))
                };
            }
            waiting.tick();
            tokio::time::sleep(Duration::from_millis(500)).await;
        }
    })
}

/// How many times `slamboard submit` sends an upload answered 502, 503 or 504, or cut off.
const UPLOAD_TRIES: u32 = 6;
/// Past this, no new try starts.
const UPLOAD_PATIENCE: Duration = Duration::from_secs(120);

/// Sends the upload once, with a progress bar.
async fn send_upload(
    http: &reqwest::Client,
    token: &str,
    args: &SubmitArgs,
    key: &str,
    body: bytes::Bytes,
) -> reqwest::Result<reqwest::Response> {
    let total = body.len() as u64;
    let chunks: Vec<Result<bytes::Bytes, std::io::Error>> = (0..body.len())
        .step_by(64 * 1024)
        .map(|at| Ok(body.slice(at..(at + 64 * 1024).min(body.len()))))
        .collect();
    let progress = upload_bar(total);
    let ticks = progress.clone();
    let stream =
        futures_util::stream::iter(chunks).map(move |c: Result<bytes::Bytes, std::io::Error>| {
            if let Ok(b) = &c {
                ticks.inc(b.len() as u64);
            }
            c
        });
    let part =
        reqwest::multipart::Part::stream_with_length(reqwest::Body::wrap_stream(stream), total)
            .file_name("submission.zip");
    let mut form = reqwest::multipart::Form::new().part("file", part);
    for (name, value) in args.metadata.pairs() {
        if !value.is_empty() {
            form = form.text(name, value.to_owned());
        }
    }
    let sent = http
        .post(
            args.server
                .url(&format!("/api/v1/tracks/{}/submissions", args.track)),
        )
        .bearer_auth(token)
        .header("Idempotency-Key", key)
        .multipart(form)
        .send()
        .await;
    finish_upload(&progress, total);
    sent
}

/// `slamboard status ID`.
pub fn status(args: StatusArgs) -> ExitCode {
    block_on(async move {
        let token = token()?;
        let url = args.server.url(&format!("/api/v1/submissions/{}", args.id));
        let v = args
            .server
            .get_json(&args.server.client()?, &url, Some(&token))
            .await?;
        if args.json {
            println!("{v}");
        } else {
            print_results(&v);
        }
        Ok(())
    })
}

/// `slamboard leaderboard`.
pub fn leaderboard(args: LeaderboardArgs) -> ExitCode {
    block_on(async move {
        let phase = args
            .phase
            .as_deref()
            .map_or_else(String::new, |p| format!("phase={p}"));
        let base = args
            .server
            .url(&format!("/api/v1/tracks/{}/leaderboard", args.track));
        let format = if args.json {
            LeaderboardFormat::Json
        } else {
            args.format
        };
        let json_url = if phase.is_empty() {
            base.clone()
        } else {
            format!("{base}?{phase}")
        };
        let http = args.server.client()?;
        let s = &args.server;
        match format {
            LeaderboardFormat::Csv | LeaderboardFormat::Latex => {
                let fmt = if format == LeaderboardFormat::Csv {
                    "csv"
                } else {
                    "latex"
                };
                let and = if phase.is_empty() { "" } else { "&" };
                let url = format!("{base}?format={fmt}{and}{phase}");
                let resp = s
                    .bounded(http.get(&url))
                    .send()
                    .await
                    .map_err(|e| s.failed(&url, &e))?;
                if !resp.status().is_success() {
                    return json_or_error(resp).await.map(|_| ());
                }
                print!("{}", resp.text().await.map_err(|e| s.failed(&url, &e))?);
            }
            LeaderboardFormat::Json => println!("{}", s.get_json(&http, &json_url, None).await?),
            LeaderboardFormat::Table => {
                let lb = s.get_json(&http, &json_url, None).await?;
                println!(
                    "{} leaderboard of track {}",
                    lb["phase"].as_str().unwrap_or("public"),
                    lb["track"].as_str().unwrap_or("")
                );
                let num = |x: &Value| {
                    x.as_f64()
                        .map_or_else(|| "-".to_owned(), |f| format!("{f:.3}"))
                };
                println!(
                    "{:<5}{:<28}{:<20}{:>10}{:>8}{:>8}{:>6}{:>6}",
                    "rank", "method", "team", "ATE (m)", "R_p", "R_r", "ATE#", "Rob#"
                );
                for r in lb["rows"].as_array().into_iter().flatten() {
                    let star = if r["complete"] == true { "" } else { "*" };
                    println!(
                        "{:<5}{:<28}{:<20}{:>10}{:>8}{:>8}{:>6}{:>6}",
                        r["rank"].to_string(),
                        format!("{}{star}", r["method"].as_str().unwrap_or("")),
                        r["team"].as_str().unwrap_or(""),
                        num(&r["ate"]),
                        num(&r["r_p"]),
                        num(&r["r_r"]),
                        r["ate_rank"].to_string(),
                        r["robustness_rank"].to_string()
                    );
                }
            }
        }
        Ok(())
    })
}
