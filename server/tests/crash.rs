//! Crash tests with the real binary (SPEC 8): `kill -9` of the server (with its in-process
//! worker) right after uploads are acknowledged and again while the queue drains, a kill in
//! the middle of an upload, and a standalone worker killed mid-job. After restarts every
//! acknowledged submission is `done` exactly once and nothing half-uploaded is stored. And
//! the scaled setup: two replicas and two workers on PostgreSQL and an S3 server.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::{Value, json};

mod common;

fn data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data/real")
        .join(name)
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("port")
}

struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

impl Proc {
    /// SIGKILL: no shutdown code runs.
    fn kill9(mut self) {
        self.0.kill().expect("kill -9");
        self.0.wait().expect("reaped");
    }
}

fn slamboard(args: &[&str], delay_ms: Option<u64>) -> Proc {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_slamboard"));
    cmd.args(args).stdout(Stdio::null()).stderr(Stdio::null());
    if let Some(ms) = delay_ms {
        cmd.env("SLAMBOARD_TEST_EVAL_DELAY_MS", ms.to_string());
    }
    Proc(cmd.spawn().expect("the binary starts"))
}

fn serve(dir: &Path, port: u16, delay_ms: Option<u64>, worker: bool) -> Proc {
    let d = dir.to_str().expect("utf-8");
    let bind = format!("127.0.0.1:{port}");
    let in_process = if worker { "true" } else { "false" };
    slamboard(
        &[
            "serve",
            "--data-dir",
            d,
            "--bind",
            &bind,
            "--lease-s",
            "2",
            "--in-process-worker",
            in_process,
        ],
        delay_ms,
    )
}

/// Waits until `base` is ready: its `/readyz` (the database and the store answer).
async fn wait_healthy(http: &reqwest::Client, base: &str) {
    let started = Instant::now();
    while !http
        .get(format!("{base}/readyz"))
        .send()
        .await
        .is_ok_and(|r| r.status().is_success())
    {
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "server did not come up"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

async fn body(resp: reqwest::Response, status: u16) -> Value {
    let s = resp.status().as_u16();
    let text = resp.text().await.expect("body");
    assert_eq!(s, status, "{text}");
    serde_json::from_str(&text).expect("JSON")
}

/// Track `t` (with `settings` besides its slug, name and no limits) and its fr1 ground truth,
/// created by the organiser token `org`.
async fn track_with_fr1(http: &reqwest::Client, base: &str, org: &str, settings: Value) {
    fr1_track(http, base, org, "t", settings).await;
}

/// Track `slug` as [`track_with_fr1`] makes `t`.
async fn fr1_track(http: &reqwest::Client, base: &str, org: &str, slug: &str, settings: Value) {
    let mut track = json!({"slug": slug, "name": slug.to_uppercase(), "daily_limit": null, "total_limit": null});
    if let (Some(t), Some(extra)) = (track.as_object_mut(), settings.as_object()) {
        t.extend(extra.clone());
    }
    body(
        http.post(format!("{base}/api/v1/tracks"))
            .bearer_auth(org)
            .json(&track)
            .send()
            .await
            .expect("send"),
        201,
    )
    .await;
    let gt = std::fs::read(data("freiburg1_xyz-groundtruth.txt")).expect("gt");
    let form = reqwest::multipart::Form::new().text("slug", "fr1").part(
        "file",
        reqwest::multipart::Part::bytes(gt).file_name("gt.txt"),
    );
    body(
        http.post(format!("{base}/api/v1/tracks/{slug}/sequences"))
            .bearer_auth(org)
            .multipart(form)
            .send()
            .await
            .expect("send"),
        201,
    )
    .await;
}

/// Organiser, track `t` with the fr1 GT, and a team token; returns the team token.
async fn setup(dir: &Path, http: &reqwest::Client, base: &str) -> String {
    let org = body(
        http.post(format!("{base}/api/v1/tokens"))
            .json(&json!({"username": "org", "password": "organiser-password"}))
            .send()
            .await
            .expect("send"),
        201,
    )
    .await;
    let org = org["token"].as_str().expect("token").to_owned();
    track_with_fr1(http, base, &org, json!({})).await;
    body(
        http.post(format!("{base}/api/v1/register"))
            .json(&json!({"username": "alice", "password": "a-long-password", "team": "Alpha"}))
            .send()
            .await
            .expect("send"),
        201,
    )
    .await;
    let t = body(
        http.post(format!("{base}/api/v1/tokens"))
            .json(&json!({"username": "alice", "password": "a-long-password"}))
            .send()
            .await
            .expect("send"),
        201,
    )
    .await;
    let _ = dir;
    t["token"].as_str().expect("token").to_owned()
}

async fn upload(http: &reqwest::Client, base: &str, token: &str, method: &str) -> String {
    let est = std::fs::read(data("freiburg1_xyz-rgbdslam.txt")).expect("est");
    let form = reqwest::multipart::Form::new()
        .text("method", method.to_owned())
        .part(
            "file",
            reqwest::multipart::Part::bytes(est).file_name("fr1.txt"),
        );
    let v = body(
        http.post(format!("{base}/api/v1/tracks/t/submissions"))
            .bearer_auth(token)
            .multipart(form)
            .send()
            .await
            .expect("send"),
        202,
    )
    .await;
    v["id"].as_str().expect("id").to_owned()
}

async fn statuses(http: &reqwest::Client, base: &str, token: &str, ids: &[String]) -> Vec<String> {
    let mut out = Vec::new();
    for id in ids {
        let v = body(
            http.get(format!("{base}/api/v1/submissions/{id}"))
                .bearer_auth(token)
                .send()
                .await
                .expect("send"),
            200,
        )
        .await;
        out.push(v["status"].as_str().unwrap_or("").to_owned());
    }
    out
}

fn organiser(dir: &Path) {
    organiser_on(dir, None);
}

/// `slamboard admin create-organiser` for `org`, on the data directory's SQLite file or on
/// `database_url`.
fn organiser_on(dir: &Path, database_url: Option<&str>) {
    let mut args = vec![
        "admin",
        "create-organiser",
        "--data-dir",
        dir.to_str().expect("utf-8"),
        "--username",
        "org",
        "--password-stdin",
    ];
    if let Some(url) = database_url {
        args.extend(["--database-url", url]);
    }
    let mut child = Command::new(env!("CARGO_BIN_EXE_slamboard"))
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .expect("admin");
    use std::io::Write;
    child
        .stdin
        .take()
        .expect("stdin")
        .write_all(b"organiser-password\n")
        .expect("write");
    assert!(child.wait().expect("admin ends").success());
}

async fn sql_count(dir: &Path, sql: &'static str) -> i64 {
    let url = format!("sqlite://{}?mode=ro", dir.join("slamboard.db").display());
    let pool = sqlx::SqlitePool::connect(&url)
        .await
        .expect("read-only connection");
    let n: i64 = sqlx::query_scalar(sql)
        .fetch_one(&pool)
        .await
        .expect("count");
    pool.close().await;
    n
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn acknowledged_submissions_survive_kill_9_and_are_scored_exactly_once() {
    let dir = tempfile::tempdir().expect("dir");
    organiser(dir.path());
    let http = slamboard_server::outbound::client();
    let port = free_port();
    let base = format!("http://127.0.0.1:{port}");
    // Slow evaluations (400 ms each) so that the kills land while work is pending.
    let server = serve(dir.path(), port, Some(400), true);
    wait_healthy(&http, &base).await;
    let token = setup(dir.path(), &http, &base).await;
    let mut ids = Vec::new();
    for i in 0..6 {
        ids.push(upload(&http, &base, &token, &format!("run {i}")).await);
    }
    server.kill9(); // right after the 202s
    let server = serve(dir.path(), port, Some(400), true);
    wait_healthy(&http, &base).await;
    // Let the queue drain part way, then kill again.
    let started = Instant::now();
    loop {
        let s = statuses(&http, &base, &token, &ids).await;
        if s.iter().any(|x| x == "done") {
            assert!(
                s.iter().any(|x| x != "done"),
                "the kill must land mid-drain: {s:?}"
            );
            break;
        }
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "nothing was scored: {s:?}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    server.kill9();
    // A kill in the middle of an upload stores nothing of it.
    let server = serve(dir.path(), port, None, true);
    wait_healthy(&http, &base).await;
    {
        use tokio::io::AsyncWriteExt;
        let mut sock = tokio::net::TcpStream::connect(("127.0.0.1", port))
            .await
            .expect("connect");
        let head = format!(
            "POST /api/v1/tracks/t/submissions HTTP/1.1\r\nHost: localhost\r\nAuthorization: Bearer {token}\r\nContent-Type: multipart/form-data; boundary=xx\r\nContent-Length: 500000\r\n\r\n--xx\r\nContent-Disposition: form-data; name=\"file\"; filename=\"fr1.txt\"\r\n\r\n"
        );
        sock.write_all(head.as_bytes()).await.expect("write");
        sock.write_all(&vec![b'#'; 100_000]).await.expect("write");
        tokio::time::sleep(Duration::from_millis(300)).await;
        server.kill9();
    }
    let server = serve(dir.path(), port, None, true);
    wait_healthy(&http, &base).await;
    let started = Instant::now();
    loop {
        let s = statuses(&http, &base, &token, &ids).await;
        if s.iter().all(|x| x == "done") {
            break;
        }
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "not all scored after restarts: {s:?}"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    drop(server);
    assert_eq!(
        sql_count(dir.path(), "SELECT COUNT(*) FROM submissions").await,
        6,
        "every acknowledged submission, and no other"
    );
    assert_eq!(
        sql_count(dir.path(), "SELECT COUNT(*) FROM results").await,
        6,
        "one result each: scored exactly once"
    );
    assert_eq!(
        sql_count(dir.path(), "SELECT COUNT(*) FROM jobs WHERE state = 'done'").await,
        6
    );
    assert_eq!(
        std::fs::read_dir(dir.path().join("tmp"))
            .expect("tmp")
            .count(),
        0,
        "the half upload was cleared at start-up"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_standalone_worker_killed_mid_job_loses_its_lease_and_another_finishes() {
    let dir = tempfile::tempdir().expect("dir");
    organiser(dir.path());
    let http = slamboard_server::outbound::client();
    let port = free_port();
    let base = format!("http://127.0.0.1:{port}");
    let _server = serve(dir.path(), port, None, false);
    wait_healthy(&http, &base).await;
    let token = setup(dir.path(), &http, &base).await;
    let d = dir.path().to_str().expect("utf-8").to_owned();
    // A worker whose evaluations take 20 s: it is killed while it holds the job.
    let slow = slamboard(
        &["worker", "--data-dir", &d, "--lease-s", "2"],
        Some(20_000),
    );
    let id = upload(&http, &base, &token, "one").await;
    let started = Instant::now();
    while statuses(&http, &base, &token, std::slice::from_ref(&id)).await[0] != "running" {
        assert!(
            started.elapsed() < Duration::from_secs(20),
            "the worker never claimed the job"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    slow.kill9();
    let _fast = slamboard(&["worker", "--data-dir", &d, "--lease-s", "2"], None);
    let started = Instant::now();
    loop {
        let s = statuses(&http, &base, &token, std::slice::from_ref(&id)).await;
        if s[0] == "done" {
            break;
        }
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "the second worker did not finish the job: {s:?}"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    assert_eq!(
        sql_count(dir.path(), "SELECT attempts FROM jobs").await,
        2,
        "claimed twice: the dead worker's lease expired"
    );
    assert_eq!(
        sql_count(dir.path(), "SELECT COUNT(*) FROM results").await,
        1
    );
}

/// A worker token, made through the API by the organiser of [`setup`].
async fn worker_token(http: &reqwest::Client, base: &str) -> String {
    let org = body(
        http.post(format!("{base}/api/v1/tokens"))
            .json(&json!({"username": "org", "password": "organiser-password"}))
            .send()
            .await
            .expect("send"),
        201,
    )
    .await;
    let v = body(
        http.post(format!("{base}/api/v1/worker-tokens"))
            .bearer_auth(org["token"].as_str().expect("token"))
            .json(&json!({"name": "remote"}))
            .send()
            .await
            .expect("send"),
        201,
    )
    .await;
    v["token"].as_str().expect("token").to_owned()
}

/// `slamboard worker --server BASE` with its own cache directory.
fn remote_worker(base: &str, token: &str, cache: &Path, delay_ms: Option<u64>) -> Proc {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_slamboard"));
    cmd.args([
        "worker",
        "--server",
        base,
        "--data-dir",
        cache.to_str().expect("utf-8"),
    ])
    .env("SLAMBOARD_WORKER_TOKEN", token)
    .stdout(Stdio::null())
    .stderr(Stdio::null());
    if let Some(ms) = delay_ms {
        cmd.env("SLAMBOARD_TEST_EVAL_DELAY_MS", ms.to_string());
    }
    Proc(cmd.spawn().expect("the binary starts"))
}

async fn wait_status(
    http: &reqwest::Client,
    base: &str,
    token: &str,
    id: &str,
    want: &str,
    within: Duration,
) {
    let started = Instant::now();
    loop {
        let s = statuses(http, base, token, &[id.to_owned()]).await;
        if s[0] == want {
            return;
        }
        assert!(started.elapsed() < within, "{id} is {s:?}, not {want}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_remote_worker_killed_mid_job_loses_its_lease_and_another_finishes() {
    let dir = tempfile::tempdir().expect("dir");
    organiser(dir.path());
    let http = slamboard_server::outbound::client();
    let port = free_port();
    let base = format!("http://127.0.0.1:{port}");
    let _server = serve(dir.path(), port, None, false);
    wait_healthy(&http, &base).await;
    let token = setup(dir.path(), &http, &base).await;
    let wt = worker_token(&http, &base).await;
    let (c1, c2) = (
        tempfile::tempdir().expect("cache"),
        tempfile::tempdir().expect("cache"),
    );
    let slow = remote_worker(&base, &wt, c1.path(), Some(20_000));
    let id = upload(&http, &base, &token, "one").await;
    wait_status(
        &http,
        &base,
        &token,
        &id,
        "running",
        Duration::from_secs(20),
    )
    .await;
    slow.kill9();
    let _fast = remote_worker(&base, &wt, c2.path(), None);
    wait_status(&http, &base, &token, &id, "done", Duration::from_secs(30)).await;
    assert_eq!(
        sql_count(dir.path(), "SELECT attempts FROM jobs").await,
        2,
        "the dead worker's lease expired"
    );
    assert_eq!(
        sql_count(dir.path(), "SELECT COUNT(*) FROM results").await,
        1
    );
    assert!(
        c2.path().join("cache/gt").exists(),
        "the second worker fetched the ground truth itself"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_remote_worker_keeps_its_outcome_while_the_server_restarts() {
    let dir = tempfile::tempdir().expect("dir");
    organiser(dir.path());
    let http = slamboard_server::outbound::client();
    let port = free_port();
    let base = format!("http://127.0.0.1:{port}");
    let d = dir.path().to_str().expect("utf-8").to_owned();
    let bind = format!("127.0.0.1:{port}");
    // Leases of 20 s: the restart fits in one, so the job is not claimed again.
    let start = || {
        slamboard(
            &[
                "serve",
                "--data-dir",
                &d,
                "--bind",
                &bind,
                "--lease-s",
                "20",
                "--in-process-worker",
                "false",
            ],
            None,
        )
    };
    let server = start();
    wait_healthy(&http, &base).await;
    let token = setup(dir.path(), &http, &base).await;
    let wt = worker_token(&http, &base).await;
    let cache = tempfile::tempdir().expect("cache");
    let _worker = remote_worker(&base, &wt, cache.path(), Some(3_000));
    let id = upload(&http, &base, &token, "one").await;
    wait_status(
        &http,
        &base,
        &token,
        &id,
        "running",
        Duration::from_secs(20),
    )
    .await;
    // The worker has its claim once it has downloaded the job's files.
    let started = Instant::now();
    while !cache.path().join("cache/uploads").exists() {
        assert!(
            started.elapsed() < Duration::from_secs(20),
            "the worker never fetched the files"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    // The server dies while the worker scores, and is down when the outcome is ready.
    server.kill9();
    tokio::time::sleep(Duration::from_secs(4)).await;
    let _server = start();
    wait_healthy(&http, &base).await;
    wait_status(&http, &base, &token, &id, "done", Duration::from_secs(40)).await;
    assert_eq!(
        sql_count(dir.path(), "SELECT attempts FROM jobs").await,
        1,
        "scored once, by the same claim"
    );
    assert_eq!(
        sql_count(dir.path(), "SELECT COUNT(*) FROM results").await,
        1
    );
}

/// The scaled setup of the README: replicas and workers, each with its own data directory, on
/// one PostgreSQL and one S3 server (moto, started here: `SLAMBOARD_TEST_MOTO` names its
/// `moto_server`; `.ci/run` installs it).
mod scaleout {
    use super::*;

    use super::common;

    const KEY: &str = "testing";

    /// The folder of the processes' data directories and logs (said on stderr);
    /// SLAMBOARD_TEST_KEEP=1 keeps it.
    fn scratch_root() -> tempfile::TempDir {
        let root = tempfile::Builder::new()
            .disable_cleanup(std::env::var_os("SLAMBOARD_TEST_KEEP").is_some())
            .tempdir()
            .expect("dir");
        eprintln!(
            "processes' directories and logs in {}",
            root.path().display()
        );
        root
    }

    /// `root/name`, made.
    fn scratch(root: &tempfile::TempDir, name: &str) -> PathBuf {
        let d = root.path().join(name);
        std::fs::create_dir_all(&d).expect("dir");
        d
    }

    /// One scale-out test at a time: one of them stops the shared PostgreSQL for a while.
    static ONE_AT_A_TIME: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

    struct Moto {
        _proc: Proc,
        url: String,
    }

    /// Stops or starts the test PostgreSQL through the script `SLAMBOARD_TEST_PG_CTL`
    /// (`.ci/run` writes it; the outage part of the scale-out test needs it).
    fn pg_ctl(action: &str) {
        let script = std::env::var("SLAMBOARD_TEST_PG_CTL")
            .expect("SLAMBOARD_TEST_PG_CTL names a script that stops and starts the test PostgreSQL (.ci/run writes one)");
        let done = Command::new(&script)
            .arg(action)
            .stdout(Stdio::null())
            .status()
            .expect("the script runs");
        assert!(done.success(), "{script} {action} failed");
    }

    fn moto_or_skip() -> Option<String> {
        match std::env::var("SLAMBOARD_TEST_MOTO") {
            Ok(p) if !p.is_empty() => Some(p),
            _ if std::env::var_os("CI").is_some() => {
                panic!("the scale-out test needs SLAMBOARD_TEST_MOTO in CI (.ci/run installs moto)")
            }
            _ => {
                eprintln!(
                    "SKIPPED the scale-out test: set SLAMBOARD_TEST_MOTO=/path/to/moto_server"
                );
                None
            }
        }
    }

    async fn start_moto(bin: &str, port: u16, http: &reqwest::Client) -> Moto {
        let proc = Proc(
            Command::new(bin)
                .args(["-H", "127.0.0.1", "-p", &port.to_string()])
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .expect("moto starts"),
        );
        let url = format!("http://127.0.0.1:{port}");
        let started = Instant::now();
        while http.get(&url).send().await.is_err() {
            assert!(
                started.elapsed() < Duration::from_secs(30),
                "moto did not come up"
            );
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        Moto { _proc: proc, url }
    }

    /// A `slamboard` process on the shared database and bucket; its log in `dir/log`.
    fn process(args: &[&str], dir: &Path, db: &str, s3: &str, delay_ms: Option<u64>) -> Proc {
        let log = std::fs::File::create(dir.join("log")).expect("log");
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_slamboard"));
        cmd.args(args)
            .args([
                "--data-dir",
                dir.to_str().expect("utf-8"),
                "--database-url",
                db,
            ])
            .args([
                "--s3-endpoint",
                s3,
                "--s3-allow-http",
                "--s3-region",
                "us-east-1",
            ])
            .env("AWS_ACCESS_KEY_ID", KEY)
            .env("AWS_SECRET_ACCESS_KEY", KEY)
            .stdout(log.try_clone().expect("log"))
            .stderr(log);
        if !args.contains(&"--store") {
            cmd.args(["--store", "s3://slamboard-test"]);
        }
        if let Some(ms) = delay_ms {
            cmd.env("SLAMBOARD_TEST_EVAL_DELAY_MS", ms.to_string());
        }
        Proc(cmd.spawn().expect("the binary starts"))
    }

    fn replica(dir: &Path, port: u16, db: &str, s3: &str, trust_local_proxy: bool) -> Proc {
        let bind = format!("127.0.0.1:{port}");
        let mut args = vec![
            "serve",
            "--bind",
            &bind,
            "--in-process-worker",
            "false",
            "--lease-s",
            "2",
        ];
        if trust_local_proxy {
            args.extend(["--trusted-proxies", "127.0.0.1/32"]);
        }
        process(&args, dir, db, s3, None)
    }

    /// Sends `req()` until it is answered with something other than 503 (at most 20 times).
    async fn patiently(req: impl Fn() -> reqwest::RequestBuilder) -> reqwest::Response {
        for _ in 0..20 {
            let r = req().send().await.expect("send");
            if r.status() != 503 {
                return r;
            }
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
        panic!("503 twenty times");
    }

    fn est_form(method: &str) -> reqwest::multipart::Form {
        let est = std::fs::read(data("freiburg1_xyz-rgbdslam.txt")).expect("est");
        reqwest::multipart::Form::new()
            .text("method", method.to_owned())
            .part(
                "file",
                reqwest::multipart::Part::bytes(est).file_name("fr1.txt"),
            )
    }

    async fn pg(url: &str) -> sqlx::PgPool {
        sqlx::PgPool::connect(url).await.expect("test connection")
    }

    async fn scalar(pool: &sqlx::PgPool, sql: &'static str) -> i64 {
        sqlx::query_scalar(sql).fetch_one(pool).await.expect(sql)
    }

    async fn token_for(http: &reqwest::Client, base: &str, user: &str, password: &str) -> String {
        let v = body(
            patiently(|| {
                http.post(format!("{base}/api/v1/tokens"))
                    .json(&json!({"username": user, "password": password}))
            })
            .await,
            201,
        )
        .await;
        v["token"].as_str().expect("token").to_owned()
    }

    async fn register(http: &reqwest::Client, base: &str, user: &str, team: &str) -> String {
        body(
            patiently(|| {
                http.post(format!("{base}/api/v1/register"))
                    .json(&json!({"username": user, "password": "a-long-password", "team": team}))
            })
            .await,
            201,
        )
        .await;
        token_for(http, base, user, "a-long-password").await
    }

    async fn board(http: &reqwest::Client, base: &str) -> Value {
        body(
            http.get(format!("{base}/api/v1/tracks/t/leaderboard"))
                .send()
                .await
                .expect("send"),
            200,
        )
        .await
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn replicas_and_workers_on_postgresql_and_s3_lose_nothing_and_share_caches_limits_and_quotas()
     {
        let (Some(moto_bin), Some(pg_server)) = (
            moto_or_skip(),
            common::postgres_url_or_skip("the scale-out test"),
        ) else {
            return;
        };
        let _alone = ONE_AT_A_TIME.lock().await;
        let http = slamboard_server::outbound::client();
        let moto_port = free_port();
        let moto = start_moto(&moto_bin, moto_port, &http).await;
        assert!(
            http.put(format!("{}/slamboard-test", moto.url))
                .send()
                .await
                .expect("bucket")
                .status()
                .is_success()
        );
        let db = common::fresh_database(&pg_server).await;
        let root = scratch_root();
        let dir = |name: &str| scratch(&root, name);
        organiser_on(&dir("admin"), Some(&db));

        let (pa, pb) = (free_port(), free_port());
        let (a, b) = (
            format!("http://127.0.0.1:{pa}"),
            format!("http://127.0.0.1:{pb}"),
        );
        let _ra = replica(&dir("a"), pa, &db, &moto.url, true);
        let mut rb = Some(replica(&dir("b"), pb, &db, &moto.url, false));
        wait_healthy(&http, &a).await;
        wait_healthy(&http, &b).await;
        // A second process on a data directory in use is refused.
        let clash = Command::new(env!("CARGO_BIN_EXE_slamboard"))
            .args([
                "worker",
                "--data-dir",
                root.path().join("a").to_str().expect("utf-8"),
                "--database-url",
                &db,
            ])
            .args([
                "--store",
                "s3://slamboard-test",
                "--s3-endpoint",
                &moto.url,
                "--s3-allow-http",
            ])
            .env("AWS_ACCESS_KEY_ID", KEY)
            .env("AWS_SECRET_ACCESS_KEY", KEY)
            .output()
            .expect("runs");
        assert!(!clash.status.success());
        assert!(
            String::from_utf8_lossy(&clash.stderr).contains("in use by another slamboard process")
        );

        // The track (ground truth stored through A) and two teams (registered through B).
        let org = token_for(&http, &a, "org", "organiser-password").await;
        track_with_fr1(&http, &a, &org, json!({"diagnostics": "full"})).await;
        let alpha = register(&http, &b, "alice", "Alpha").await;
        let beta = register(&http, &b, "bob", "Beta").await;

        // Two workers with empty caches, slow enough to be caught mid-job.
        let mut w1 = Some(process(
            &["worker", "--lease-s", "2", "--worker-name", "lab-1"],
            &dir("w1"),
            &db,
            &moto.url,
            Some(1500),
        ));
        let _w2 = process(
            &["worker", "--lease-s", "2"],
            &dir("w2"),
            &db,
            &moto.url,
            Some(300),
        );

        // 10 uploads alternating between the replicas; every other one is sent twice at the
        // same moment, to both replicas, with one Idempotency-Key: one submission each.
        let mut ids = Vec::new();
        for i in 0..10 {
            let (first, second) = if i % 2 == 0 { (&a, &b) } else { (&b, &a) };
            let key = format!("key-{i}");
            let send = |base: &String| {
                let (http, alpha, key, base) =
                    (http.clone(), alpha.clone(), key.clone(), base.clone());
                async move {
                    let r = patiently(|| {
                        http.post(format!("{base}/api/v1/tracks/t/submissions"))
                            .bearer_auth(&alpha)
                            .header("Idempotency-Key", &key)
                            .multipart(est_form(&format!("m{i}")))
                    })
                    .await;
                    assert!(
                        r.status() == 202 || r.status() == 200,
                        "upload: {}",
                        r.status()
                    );
                    r.json::<Value>().await.expect("JSON")["id"]
                        .as_str()
                        .expect("id")
                        .to_owned()
                }
            };
            if i % 2 == 0 {
                let (x, y) = tokio::join!(send(first), send(second));
                assert_eq!(x, y, "one key, one submission");
                ids.push(x);
            } else {
                ids.push(send(first).await);
            }
            if i == 3 {
                // Worker 1 holds a job now or soon: kill it mid-job.
                let pool = pg(&db).await;
                // Named on the command line; the claim records the name.
                let name = "lab-1";
                let started = Instant::now();
                while sqlx::query_scalar::<_, i64>(
                    "SELECT COUNT(*) FROM jobs WHERE state = 'running' AND worker = $1",
                )
                .bind(name)
                .fetch_one(&pool)
                .await
                .expect("running jobs")
                    == 0
                {
                    assert!(
                        started.elapsed() < Duration::from_secs(30),
                        "no worker claimed a job"
                    );
                    tokio::time::sleep(Duration::from_millis(20)).await;
                }
                if let Some(w) = w1.take() {
                    w.kill9();
                }
                pool.close().await;
            }
            if i == 7 {
                // Replica B dies in the middle of an upload, while the queue drains, and
                // comes back: the half-sent upload leaves nothing behind.
                use tokio::io::AsyncWriteExt;
                let est = std::fs::read(data("freiburg1_xyz-rgbdslam.txt")).expect("est");
                let head = format!(
                    "POST /api/v1/tracks/t/submissions HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: Bearer {beta}\r\n\
                     Content-Type: multipart/form-data; boundary=XyZ\r\nContent-Length: {}\r\n\r\n\
                     --XyZ\r\nContent-Disposition: form-data; name=\"file\"; filename=\"fr1.txt\"\r\n\r\n",
                    est.len() * 2
                );
                let mut half = tokio::net::TcpStream::connect(("127.0.0.1", pb))
                    .await
                    .expect("connect");
                half.write_all(head.as_bytes()).await.expect("head");
                half.write_all(&est[..est.len() / 2])
                    .await
                    .expect("half the body");
                let tmp = root.path().join("b/tmp");
                let started = Instant::now();
                while std::fs::read_dir(&tmp).map_or(0, Iterator::count) == 0 {
                    assert!(
                        started.elapsed() < Duration::from_secs(10),
                        "the upload never reached tmp/"
                    );
                    tokio::time::sleep(Duration::from_millis(10)).await;
                }
                if let Some(r) = rb.take() {
                    r.kill9();
                }
                drop(half);
                rb = Some(replica(&root.path().join("b"), pb, &db, &moto.url, false));
                wait_healthy(&http, &b).await;
                assert_eq!(
                    std::fs::read_dir(&tmp).map_or(0, Iterator::count),
                    0,
                    "the half upload was cleared"
                );
            }
        }
        let pool = pg(&db).await;
        assert_eq!(
            scalar(&pool, "SELECT COUNT(*) FROM submissions").await,
            10,
            "no submission lost or doubled"
        );
        let started = Instant::now();
        while scalar(
            &pool,
            "SELECT COUNT(*) FROM submissions WHERE status = 'done'",
        )
        .await
            < 10
        {
            assert!(
                started.elapsed() < Duration::from_secs(90),
                "the queue did not drain"
            );
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        assert_eq!(
            scalar(
                &pool,
                "SELECT COUNT(*) FROM results r JOIN submissions s ON s.scoring_id = r.scoring_id"
            )
            .await,
            10,
            "one current result per submission and sequence"
        );
        assert_eq!(
            scalar(&pool, "SELECT COUNT(*) FROM jobs WHERE state = 'done'").await,
            10
        );
        assert_eq!(
            scalar(&pool, "SELECT COUNT(*) FROM jobs WHERE attempts = 2").await,
            1,
            "the job worker 1 held when killed was claimed again; no other twice"
        );
        // Worker 2 gave no name: it is `<hostname>-<pid>`.
        let host = std::fs::read_to_string("/proc/sys/kernel/hostname").expect("hostname");
        let w2_name = format!("{}-{}", host.trim(), _w2.0.id());
        let by_w2: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM jobs WHERE worker = $1")
            .bind(&w2_name)
            .fetch_one(&pool)
            .await
            .expect("count");
        assert!(by_w2 > 0, "jobs finished by {w2_name}");

        // Every object is named by its content; ground truth and uploads are both there.
        let listing = http
            .get(format!("{}/slamboard-test?list-type=2", moto.url))
            .send()
            .await
            .expect("list")
            .text()
            .await
            .expect("text");
        let keys: Vec<&str> = listing
            .split("<Key>")
            .skip(1)
            .filter_map(|k| k.split("</Key>").next())
            .collect();
        assert_eq!(
            keys.len(),
            2,
            "one ground truth and one (identical) upload: {keys:?}"
        );
        slamboard_server::outbound::install_tls();
        let bucket = object_store::aws::AmazonS3Builder::new()
            .with_endpoint(&moto.url)
            .with_allow_http(true)
            .with_region("us-east-1")
            .with_bucket_name("slamboard-test")
            .with_access_key_id(KEY)
            .with_secret_access_key(KEY)
            .build()
            .expect("client");
        for key in keys {
            // Nothing is readable without the credentials.
            let anonymous = http
                .get(format!("{}/slamboard-test/{key}", moto.url))
                .send()
                .await
                .expect("get");
            assert_eq!(anonymous.status(), 403, "{key} is private");
            use object_store::ObjectStoreExt;
            let bytes = bucket
                .get(&object_store::path::Path::from(key))
                .await
                .expect("get")
                .bytes()
                .await
                .expect("bytes");
            use sha2::Digest;
            let sha = hex::encode(sha2::Sha256::digest(&bytes));
            assert!(key.ends_with(&sha), "{key} holds {sha}");
        }
        // The workers scored from their own copies, downloaded from the bucket.
        assert!(
            std::fs::read_dir(root.path().join("w2/cache/gt"))
                .expect("worker 2's cache")
                .count()
                > 0
        );

        // A change made through A shows on B within 200 ms (the 1 s expiry alone would not).
        let before = board(&http, &b).await;
        let rows = before["rows"].as_array().map_or(0, Vec::len);
        assert!(rows > 0, "{before}");
        let shown = before["rows"][0]["submission_id"]
            .as_str()
            .expect("id")
            .to_owned();
        let hide = |hidden: bool| {
            http.patch(format!("{a}/api/v1/submissions/{shown}"))
                .bearer_auth(&org)
                .json(&json!({"hidden": hidden}))
                .send()
        };
        board(&http, &b).await;
        assert_eq!(hide(true).await.expect("send").status(), 200);
        let changed = Instant::now();
        while board(&http, &b).await["rows"][0]["submission_id"] == shown.as_str() {
            assert!(
                changed.elapsed() < Duration::from_millis(200),
                "B still shows the hidden entry"
            );
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        // With B's listener cut off, the expiry still bounds the staleness.
        sqlx::query("SELECT pg_terminate_backend(pid) FROM pg_stat_activity WHERE query LIKE 'LISTEN%' AND datname = current_database()")
            .execute(&pool).await.expect("terminate listeners");
        assert_eq!(hide(false).await.expect("send").status(), 200);
        let changed = Instant::now();
        while board(&http, &b).await["rows"][0]["submission_id"] != shown.as_str() {
            assert!(
                changed.elapsed() < Duration::from_millis(1500),
                "B stale past the expiry"
            );
            tokio::time::sleep(Duration::from_millis(20)).await;
        }

        // Login limits are one budget across replicas: the 21st attempt of one client and
        // name (one nobody has logged in as yet) is refused wherever it lands.
        let login = |base: &String, forwarded: Option<&str>| {
            let mut r = http
                .post(format!("{base}/api/v1/tokens"))
                .json(&json!({"username": "mallory", "password": "wrong-password"}));
            if let Some(f) = forwarded {
                r = r.header("X-Forwarded-For", f);
            }
            r.send()
        };
        for i in 0..20 {
            let r = login(if i % 2 == 0 { &a } else { &b }, None)
                .await
                .expect("send");
            assert_eq!(r.status(), 401, "attempt {}", i + 1);
        }
        let r = login(&b, None).await.expect("send");
        assert_eq!(r.status(), 429);
        assert!(r.headers().contains_key("retry-after"));
        assert_eq!(login(&a, None).await.expect("send").status(), 429);
        // A (trusting its local proxy) takes the forwarded address as the client; B, trusting
        // no proxy, ignores the header: a spoofed address buys nothing.
        assert_eq!(
            login(&a, Some("198.51.100.7"))
                .await
                .expect("send")
                .status(),
            401
        );
        assert_eq!(
            login(&b, Some("198.51.100.7"))
                .await
                .expect("send")
                .status(),
            429
        );

        // A quota of 3 holds across replicas: 8 uploads at once, split over A and B.
        body(
            http.patch(format!("{a}/api/v1/tracks/t"))
                .bearer_auth(&org)
                .json(&json!({"total_limit": 3}))
                .send()
                .await
                .expect("send"),
            200,
        )
        .await;
        let attempts = (0..8).map(|i| {
            let (http, beta) = (http.clone(), beta.clone());
            let base = if i % 2 == 0 { a.clone() } else { b.clone() };
            async move {
                patiently(|| {
                    http.post(format!("{base}/api/v1/tracks/t/submissions"))
                        .bearer_auth(&beta)
                        .multipart(est_form(&format!("q{i}")))
                })
                .await
                .status()
                .as_u16()
            }
        });
        let mut codes = futures_util::future::join_all(attempts).await;
        codes.sort_unstable();
        assert_eq!(codes, [202, 202, 202, 429, 429, 429, 429, 429]);

        // A read-only database (a failover's old primary) answers writes with 503, not 500.
        // (Altered from the server's maintenance database, with everyone reconnected.)
        let name = common::database_name(&db).to_owned();
        let maintenance = pg(&pg_server).await;
        let read_only = |on: bool| {
            let (maintenance, name) = (maintenance.clone(), name.clone());
            async move {
                let sql = format!(
                    "ALTER DATABASE {name} SET default_transaction_read_only = {}",
                    if on { "on" } else { "off" }
                );
                sqlx::query(sqlx::AssertSqlSafe(sql))
                    .execute(&maintenance)
                    .await
                    .expect("alter");
                sqlx::query(
                    "SELECT pg_terminate_backend(pid) FROM pg_stat_activity WHERE datname = $1",
                )
                .bind(&name)
                .execute(&maintenance)
                .await
                .expect("reconnect everyone");
            }
        };
        read_only(true).await;
        let r = http
            .post(format!("{b}/api/v1/register"))
            .json(&json!({"username": "carol", "password": "a-long-password", "team": "Gamma"}))
            .send()
            .await
            .expect("send");
        assert_eq!(r.status(), 503);
        assert!(r.headers().contains_key("retry-after"));
        read_only(false).await;
        maintenance.close().await;
        // PostgreSQL stopped: writes and readiness are 503 with Retry-After, liveness answers
        // at once, the leaderboards built before are served marked stale, and the replicas
        // recover by themselves once it is back.
        // (Once the queue is empty: a result stored after the table was built would make it
        // wrong, and then it is not served, stale or not.)
        let started = Instant::now();
        while scalar(
            &pool,
            "SELECT COUNT(*) FROM jobs WHERE state IN ('queued', 'running')",
        )
        .await
            > 0
        {
            assert!(
                started.elapsed() < Duration::from_secs(60),
                "the queue did not drain"
            );
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        board(&http, &b).await;
        let page = |base: &String| http.get(format!("{base}/tracks/t")).send();
        assert_eq!(page(&b).await.expect("send").status(), 200);
        pg_ctl("stop");
        let r = http
            .post(format!("{b}/api/v1/register"))
            .json(&json!({"username": "dora", "password": "a-long-password", "team": "Delta"}))
            .send()
            .await
            .expect("send");
        assert_eq!(r.status(), 503);
        assert!(r.headers().contains_key("retry-after"));
        let asked = Instant::now();
        let live = http.get(format!("{a}/healthz")).send().await.expect("send");
        assert_eq!(live.status(), 200, "liveness asks nothing of the database");
        assert!(
            asked.elapsed() < Duration::from_millis(500),
            "/healthz took {:?}",
            asked.elapsed()
        );
        let asked = Instant::now();
        let ready = http.get(format!("{a}/readyz")).send().await.expect("send");
        assert_eq!(ready.status(), 503);
        let ready: Value = ready.json().await.expect("JSON");
        assert_ne!(ready["database"], "ok", "{ready}");
        assert_eq!(ready["store"], "ok", "{ready}");
        assert!(
            asked.elapsed() < Duration::from_secs(3),
            "/readyz took {:?}",
            asked.elapsed()
        );
        // Until the replica has met the outage its table is simply still fresh; from then on
        // it is served marked stale (within a few seconds), never refused.
        let asked = Instant::now();
        let stale = loop {
            let r = http
                .get(format!("{b}/api/v1/tracks/t/leaderboard"))
                .send()
                .await
                .expect("send");
            assert_eq!(
                r.status(),
                200,
                "the cached table is served during the outage"
            );
            if r.headers()
                .get("warning")
                .is_some_and(|w| w.to_str().is_ok_and(|w| w.starts_with("110")))
            {
                break r;
            }
            assert!(
                asked.elapsed() < Duration::from_secs(15),
                "never marked stale: {:?}",
                r.headers()
            );
            tokio::time::sleep(Duration::from_millis(100)).await;
        };
        eprintln!("marked stale after {:?}", asked.elapsed());
        assert!(
            stale.json::<Value>().await.expect("JSON")["rows"]
                .as_array()
                .is_some_and(|r| !r.is_empty())
        );
        let asked = Instant::now();
        loop {
            let stale_page = page(&b).await.expect("send");
            assert_eq!(
                stale_page.status(),
                200,
                "the cached page is served during the outage"
            );
            let html = stale_page.text().await.expect("text");
            if html.contains("id=\"stale\"") && html.contains("may be out of date") {
                break;
            }
            assert!(
                asked.elapsed() < Duration::from_secs(15),
                "the page never says it may be out of date"
            );
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        pg_ctl("start");
        wait_healthy(&http, &a).await;
        wait_healthy(&http, &b).await;
        let pool = pg(&db).await;
        register(&http, &b, "carol", "Gamma").await;

        // The object store down: an upload is refused with 503 and nothing is committed.
        drop(moto);
        let gamma = token_for(&http, &a, "carol", "a-long-password").await;
        let count = scalar(&pool, "SELECT COUNT(*) FROM submissions").await;
        let r = http
            .post(format!("{a}/api/v1/tracks/t/submissions"))
            .bearer_auth(&gamma)
            .multipart(est_form("down"))
            .send()
            .await
            .expect("send");
        assert_eq!(r.status(), 503);
        assert!(r.text().await.expect("text").contains("cannot store files"));
        let ready = http.get(format!("{a}/readyz")).send().await.expect("send");
        assert_eq!(ready.status(), 503);
        let ready: Value = ready.json().await.expect("JSON");
        assert_eq!(ready["database"], "ok", "{ready}");
        assert!(
            ready["store"]
                .as_str()
                .is_some_and(|s| s.contains("s3://slamboard-test")),
            "{ready}"
        );
        assert_eq!(
            scalar(&pool, "SELECT COUNT(*) FROM submissions").await,
            count
        );
        // Back (moto keeps nothing across a restart: the bucket is made again): uploads work.
        let moto = start_moto(&moto_bin, moto_port, &http).await;
        assert!(
            http.put(format!("{}/slamboard-test", moto.url))
                .send()
                .await
                .expect("bucket")
                .status()
                .is_success()
        );
        let r = patiently(|| {
            http.post(format!("{a}/api/v1/tracks/t/submissions"))
                .bearer_auth(&gamma)
                .multipart(est_form("back"))
        })
        .await;
        assert_eq!(r.status(), 202);
        pool.close().await;
        drop(rb);
    }

    /// nginx running `docker/nginx.conf` in one process (`master_process off`, so that killing it
    /// leaves no worker behind; `SLAMBOARD_TEST_NGINX` names the binary; `.ci/run`
    /// installs it), its two `server` lines pointed at `upstreams` and its `listen` at a free
    /// port; its base URL.
    struct Nginx {
        _proc: Proc,
        url: String,
        _dir: tempfile::TempDir,
    }

    fn nginx_or_skip() -> Option<String> {
        match std::env::var("SLAMBOARD_TEST_NGINX") {
            Ok(p) if !p.is_empty() => Some(p),
            _ if std::env::var_os("CI").is_some() => {
                panic!(
                    "the balancer test needs SLAMBOARD_TEST_NGINX in CI (.ci/run installs nginx)"
                )
            }
            _ => {
                eprintln!("SKIPPED the balancer test: set SLAMBOARD_TEST_NGINX=/usr/sbin/nginx");
                None
            }
        }
    }

    async fn start_nginx(bin: &str, upstreams: [u16; 2], http: &reqwest::Client) -> Nginx {
        let shipped = std::fs::read_to_string(
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../docker/nginx.conf"),
        )
        .expect("docker/nginx.conf");
        let dir = tempfile::tempdir().expect("dir");
        let prefix = dir.path().display().to_string();
        for sub in ["body", "proxy", "fastcgi", "uwsgi", "scgi"] {
            let d = dir.path().join(sub);
            std::fs::create_dir_all(&d).expect("temp dir");
            // nginx's workers may run as nobody.
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(&d, std::fs::Permissions::from_mode(0o777)).expect("mode");
        }
        let port = free_port();
        let mut conf = shipped
            .replace(
                "server web1:8080",
                &format!("server 127.0.0.1:{}", upstreams[0]),
            )
            .replace(
                "server web2:8080",
                &format!("server 127.0.0.1:{}", upstreams[1]),
            )
            .replace("listen 8080;", &format!("listen 127.0.0.1:{port};"));
        assert!(
            !conf.contains("web1") && !conf.contains("8080;"),
            "the shipped file changed shape"
        );
        conf = conf.replacen(
            "http {",
            &format!(
                "http {{\n  access_log off;\n  client_body_temp_path {prefix}/body;\n  proxy_temp_path {prefix}/proxy;\n  fastcgi_temp_path {prefix}/fastcgi;\n  uwsgi_temp_path {prefix}/uwsgi;\n  scgi_temp_path {prefix}/scgi;"
            ),
            1,
        );
        let conf_path = dir.path().join("nginx.conf");
        std::fs::write(&conf_path, conf).expect("write");
        let proc = Proc(
            Command::new(bin)
                .args(["-p", &prefix, "-c", conf_path.to_str().expect("utf-8")])
                .args(["-g", &format!("daemon off; master_process off; pid {prefix}/nginx.pid; error_log {prefix}/error.log;")])
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .expect("nginx starts"),
        );
        let url = format!("http://127.0.0.1:{port}");
        let started = Instant::now();
        while !http
            .get(format!("{url}/healthz"))
            .send()
            .await
            .is_ok_and(|r| r.status() == 200)
        {
            assert!(
                started.elapsed() < Duration::from_secs(20),
                "nginx did not come up: {}",
                std::fs::read_to_string(dir.path().join("error.log")).unwrap_or_default()
            );
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        Nginx {
            _proc: proc,
            url,
            _dir: dir,
        }
    }

    /// A TCP relay to `target` that can be made to hang: accepted connections, new and old,
    /// then get no byte either way (an S3 server that stops answering without closing).
    async fn hanging_relay(target: u16) -> (u16, std::sync::Arc<std::sync::atomic::AtomicBool>) {
        use std::sync::atomic::AtomicBool;
        let hang = std::sync::Arc::new(AtomicBool::new(false));
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
            .await
            .expect("bind");
        let port = listener.local_addr().expect("addr").port();
        let flag = std::sync::Arc::clone(&hang);
        tokio::spawn(async move {
            while let Ok((client, _)) = listener.accept().await {
                let flag = std::sync::Arc::clone(&flag);
                tokio::spawn(async move {
                    let Ok(server) = tokio::net::TcpStream::connect(("127.0.0.1", target)).await
                    else {
                        return;
                    };
                    let (cr, cw) = client.into_split();
                    let (sr, sw) = server.into_split();
                    tokio::join!(
                        pump(cr, sw, std::sync::Arc::clone(&flag)),
                        pump(sr, cw, flag)
                    );
                });
            }
        });
        (port, hang)
    }

    /// Copies `from` to `to`, holding every chunk while `hang` is set.
    async fn pump(
        mut from: tokio::net::tcp::OwnedReadHalf,
        mut to: tokio::net::tcp::OwnedWriteHalf,
        hang: std::sync::Arc<std::sync::atomic::AtomicBool>,
    ) {
        use tokio::io::{AsyncReadExt, AsyncWriteExt};
        let mut buf = vec![0; 64 * 1024];
        loop {
            let Ok(n) = from.read(&mut buf).await else {
                return;
            };
            while hang.load(std::sync::atomic::Ordering::SeqCst) {
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
            if n == 0 || to.write_all(&buf[..n]).await.is_err() {
                return;
            }
        }
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn the_shipped_balancer_passes_answers_through_and_contention_store_faults_and_admin_behave()
     {
        let (Some(moto_bin), Some(pg_server), Some(nginx_bin)) = (
            moto_or_skip(),
            common::postgres_url_or_skip("the balancer test"),
            nginx_or_skip(),
        ) else {
            return;
        };
        let _alone = ONE_AT_A_TIME.lock().await;
        let http = slamboard_server::outbound::client();
        let moto = start_moto(&moto_bin, free_port(), &http).await;
        let db = common::fresh_database(&pg_server).await;
        let root = scratch_root();
        let dir = |name: &str| scratch(&root, name);

        // A bucket that does not exist: the server refuses to start, naming it.
        let started = Instant::now();
        let refused = Command::new(env!("CARGO_BIN_EXE_slamboard"))
            .args(["serve", "--bind", "127.0.0.1:0", "--data-dir"])
            .arg(dir("nobucket"))
            .args([
                "--database-url",
                &db,
                "--store",
                "s3://no-such-bucket",
                "--s3-endpoint",
                &moto.url,
            ])
            .args(["--s3-allow-http", "--s3-region", "us-east-1"])
            .env("AWS_ACCESS_KEY_ID", KEY)
            .env("AWS_SECRET_ACCESS_KEY", KEY)
            .output()
            .expect("runs");
        assert!(!refused.status.success());
        let said = String::from_utf8_lossy(&refused.stderr);
        assert!(said.contains("s3://no-such-bucket"), "{said}");
        assert!(started.elapsed() < Duration::from_secs(20));
        assert!(
            http.put(format!("{}/slamboard-test", moto.url))
                .send()
                .await
                .expect("bucket")
                .status()
                .is_success()
        );

        // Two replicas behind nginx with the shipped configuration.
        organiser_on(&dir("admin"), Some(&db));
        let (pa, pb) = (free_port(), free_port());
        let _ra = replica(&dir("a"), pa, &db, &moto.url, true);
        let _rb = replica(&dir("b"), pb, &db, &moto.url, true);
        wait_healthy(&http, &format!("http://127.0.0.1:{pa}")).await;
        wait_healthy(&http, &format!("http://127.0.0.1:{pb}")).await;
        let lb = start_nginx(&nginx_bin, [pa, pb], &http).await;
        let base = lb.url.clone();
        let org = token_for(&http, &base, "org", "organiser-password").await;
        fr1_track(&http, &base, &org, "t", json!({"diagnostics": "full"})).await;

        // 40 uploads from 8 teams at the same moment, through the balancer: every one is
        // accepted (a lost SERIALIZABLE race is retried by the server, never a 503).
        let mut teams = Vec::new();
        for i in 0..8 {
            teams.push(register(&http, &base, &format!("user{i}"), &format!("Team {i}")).await);
        }
        let uploads = (0..40).map(|i| {
            let (http, base, token) = (http.clone(), base.clone(), teams[i % 8].clone());
            async move {
                let r = http
                    .post(format!("{base}/api/v1/tracks/t/submissions"))
                    .bearer_auth(&token)
                    .multipart(est_form(&format!("m{i}")))
                    .send()
                    .await
                    .expect("send");
                let status = r.status().as_u16();
                (status, r.text().await.unwrap_or_default())
            }
        });
        let answers = futures_util::future::join_all(uploads).await;
        let refused: Vec<_> = answers.iter().filter(|(s, _)| *s != 202).collect();
        assert!(
            refused.is_empty(),
            "{} of 40 not accepted: {refused:?}",
            refused.len()
        );
        let pool = pg(&db).await;
        assert_eq!(scalar(&pool, "SELECT COUNT(*) FROM submissions").await, 40);

        // A quota of 3 under 8 simultaneous uploads of one team gives exactly 3.
        fr1_track(
            &http,
            &base,
            &org,
            "q",
            json!({"diagnostics": "full", "total_limit": 3}),
        )
        .await;
        let quota = register(&http, &base, "quota", "Quota").await;
        let attempts = (0..8).map(|i| {
            let (http, base, quota) = (http.clone(), base.clone(), quota.clone());
            async move {
                http.post(format!("{base}/api/v1/tracks/q/submissions"))
                    .bearer_auth(&quota)
                    .multipart(est_form(&format!("q{i}")))
                    .send()
                    .await
                    .expect("send")
                    .status()
                    .as_u16()
            }
        });
        let mut codes = futures_util::future::join_all(attempts).await;
        codes.sort_unstable();
        assert_eq!(codes, [202, 202, 202, 429, 429, 429, 429, 429]);

        // An idempotent replay of a 20 MB upload, through the balancer: the first
        // submission's id, not a 502.
        let first = body(
            http.post(format!("{base}/api/v1/tracks/t/submissions"))
                .bearer_auth(&teams[0])
                .header("Idempotency-Key", "replay-1")
                .multipart(est_form("replayed"))
                .send()
                .await
                .expect("send"),
            202,
        )
        .await;
        let large: Vec<u8> = std::iter::repeat_n(
            std::fs::read(data("freiburg1_xyz-rgbdslam.txt")).expect("est"),
            20 * 1024 * 1024
                / std::fs::metadata(data("freiburg1_xyz-rgbdslam.txt"))
                    .expect("size")
                    .len() as usize
                + 1,
        )
        .flatten()
        .collect();
        assert!(large.len() >= 20 * 1024 * 1024);
        let replay = http
            .post(format!("{base}/api/v1/tracks/t/submissions"))
            .bearer_auth(&teams[0])
            .header("Idempotency-Key", "replay-1")
            .multipart(reqwest::multipart::Form::new().part(
                "file",
                reqwest::multipart::Part::bytes(large).file_name("fr1.txt"),
            ))
            .send()
            .await
            .expect("send");
        let replayed = body(replay, 202).await;
        assert_eq!(replayed["id"], first["id"], "the same submission");

        // A worker scores everything; then a new ground truth for q's sequence, from
        // `slamboard admin` with the deployment's database and bucket options, rescores q
        // with the new file's numbers, and no data directory appears where it ran.
        let _w = process(
            &["worker", "--lease-s", "2"],
            &dir("w"),
            &db,
            &moto.url,
            None,
        );
        let wait_done = |n: i64| {
            let pool = pool.clone();
            async move {
                let started = Instant::now();
                while scalar(
                    &pool,
                    "SELECT COUNT(*) FROM submissions WHERE status = 'done'",
                )
                .await
                    < n
                {
                    let failed = scalar(
                        &pool,
                        "SELECT COUNT(*) FROM submissions WHERE status = 'failed'",
                    )
                    .await;
                    assert_eq!(failed, 0, "a submission failed");
                    assert!(
                        started.elapsed() < Duration::from_secs(120),
                        "the queue did not drain"
                    );
                    tokio::time::sleep(Duration::from_millis(100)).await;
                }
            }
        };
        wait_done(44).await;
        let gt = std::fs::read_to_string(data("freiburg1_xyz-groundtruth.txt")).expect("gt");
        let moved: String = gt
            .lines()
            .enumerate()
            .map(|(i, line)| {
                let mut f: Vec<String> = line.split_whitespace().map(str::to_owned).collect();
                if !line.starts_with('#') && f.len() == 8 && i % 7 == 0 {
                    let x: f64 = f[1].parse().expect("x");
                    f[1] = format!("{:.4}", x + 0.05);
                }
                f.join(" ") + "\n"
            })
            .collect();
        let new_gt = root.path().join("new-gt.txt");
        std::fs::write(&new_gt, moved).expect("write");
        let cwd = dir("admin-cwd");
        let admin = Command::new(env!("CARGO_BIN_EXE_slamboard"))
            .current_dir(&cwd)
            .args([
                "admin",
                "replace-ground-truth",
                "--track",
                "q",
                "--slug",
                "fr1",
                "--file",
            ])
            .arg(&new_gt)
            .args([
                "--yes",
                "--database-url",
                &db,
                "--store",
                "s3://slamboard-test",
                "--s3-endpoint",
                &moto.url,
            ])
            .args(["--s3-allow-http", "--s3-region", "us-east-1"])
            .env("AWS_ACCESS_KEY_ID", KEY)
            .env("AWS_SECRET_ACCESS_KEY", KEY)
            .output()
            .expect("runs");
        assert!(
            admin.status.success(),
            "{}",
            String::from_utf8_lossy(&admin.stderr)
        );
        assert_eq!(
            std::fs::read_dir(&cwd).expect("cwd").count(),
            0,
            "admin on PostgreSQL and S3 made no data directory"
        );
        let expected = Command::new(env!("CARGO_BIN_EXE_slamboard"))
            .args(["eval", "--json", "--gt"])
            .arg(&new_gt)
            .arg("--est")
            .arg(data("freiburg1_xyz-rgbdslam.txt"))
            .output()
            .expect("eval");
        let expected: Value = serde_json::from_slice(&expected.stdout).expect("eval JSON");
        let started = Instant::now();
        loop {
            // One team, so one entry: its best submission, scored against the new file.
            let rows = body(
                http.get(format!("{base}/api/v1/tracks/q/leaderboard"))
                    .send()
                    .await
                    .expect("send"),
                200,
            )
            .await;
            let ates: Vec<f64> = rows["rows"]
                .as_array()
                .expect("rows")
                .iter()
                .filter_map(|r| r["sequences"]["fr1"]["ate"].as_f64())
                .collect();
            let want = expected["ate"]["rmse"].as_f64().expect("rmse");
            if ates.len() == 1 && ates.iter().all(|a| (a - want).abs() <= 1e-9 * want) {
                break;
            }
            assert!(
                started.elapsed() < Duration::from_secs(60),
                "q not rescored against the new ground truth: {ates:?} vs {want}"
            );
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
        assert_eq!(
            scalar(
                &pool,
                "SELECT COUNT(*) FROM submissions WHERE status = 'failed'"
            )
            .await,
            0
        );

        // A store that hangs (accepts, never answers): an upload through a replica on it is
        // a 503 within its --s3-timeout-s (4 s here), and the replica keeps serving.
        let (relay, hang) = hanging_relay(
            moto.url
                .rsplit(':')
                .next()
                .expect("port")
                .parse()
                .expect("port"),
        )
        .await;
        let pc = free_port();
        let c = format!("http://127.0.0.1:{pc}");
        let _rc = process(
            &[
                "serve",
                "--bind",
                &format!("127.0.0.1:{pc}"),
                "--in-process-worker",
                "false",
                "--s3-timeout-s",
                "4",
            ],
            &dir("c"),
            &db,
            &format!("http://127.0.0.1:{relay}"),
            None,
        );
        wait_healthy(&http, &c).await;
        hang.store(true, std::sync::atomic::Ordering::SeqCst);
        let asked = Instant::now();
        let r = http
            .post(format!("{c}/api/v1/tracks/t/submissions"))
            .bearer_auth(&teams[1])
            .multipart(est_form("hung"))
            .send()
            .await
            .expect("send");
        let took = asked.elapsed();
        assert_eq!(r.status(), 503, "{}", r.text().await.unwrap_or_default());
        assert!(
            took < Duration::from_secs(7),
            "a hanging store held the upload {took:?}"
        );
        let live = http.get(format!("{c}/healthz")).send().await.expect("send");
        assert_eq!(live.status(), 200);
        let ready: Value = http
            .get(format!("{c}/readyz"))
            .send()
            .await
            .expect("send")
            .json()
            .await
            .expect("JSON");
        assert!(
            ready["store"]
                .as_str()
                .is_some_and(|s| s.contains("within")),
            "{ready}"
        );
        hang.store(false, std::sync::atomic::Ordering::SeqCst);

        // A bucket deleted under a running replica: a ground truth stored through it is a 503
        // naming the store, and the process goes on (a failed upload is an error, never an
        // abort).
        let gone = format!("{}/doomed", moto.url);
        assert!(
            http.put(&gone)
                .send()
                .await
                .expect("bucket")
                .status()
                .is_success()
        );
        let pd = free_port();
        let d = format!("http://127.0.0.1:{pd}");
        let _rd = process(
            &[
                "serve",
                "--bind",
                &format!("127.0.0.1:{pd}"),
                "--in-process-worker",
                "false",
                "--store",
                "s3://doomed",
                "--log-format",
                "json",
            ],
            &dir("d"),
            &db,
            &moto.url,
            None,
        );
        wait_healthy(&http, &d).await;
        assert!(
            http.delete(&gone)
                .send()
                .await
                .expect("delete")
                .status()
                .is_success()
        );
        body(
            http.post(format!("{d}/api/v1/tracks"))
                .bearer_auth(&org)
                .json(&json!({"slug": "g", "name": "G"}))
                .send()
                .await
                .expect("send"),
            201,
        )
        .await;
        let gt = std::fs::read(data("freiburg1_xyz-groundtruth.txt")).expect("gt");
        let r = http
            .post(format!("{d}/api/v1/tracks/g/sequences"))
            .bearer_auth(&org)
            .multipart(reqwest::multipart::Form::new().text("slug", "fr1").part(
                "file",
                reqwest::multipart::Part::bytes(gt).file_name("gt.txt"),
            ))
            .send()
            .await
            .expect("send");
        assert_eq!(r.status(), 503, "{}", r.text().await.unwrap_or_default());
        let live = http
            .get(format!("{d}/healthz"))
            .send()
            .await
            .expect("the process lives");
        assert_eq!(live.status(), 200);
        // Logs as collectors want them: a file gets no colour codes; JSON is one object a
        // line with the event's fields at the top.
        let text_log = std::fs::read_to_string(root.path().join("a/log")).expect("a's log");
        assert!(
            text_log.contains("request") && !text_log.contains('\u{1b}'),
            "no ANSI codes in a file"
        );
        let json_log = std::fs::read_to_string(root.path().join("d/log")).expect("d's log");
        let lines: Vec<Value> = json_log
            .lines()
            .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
            .collect();
        assert!(
            lines
                .iter()
                .any(|l| l["message"] == "request" && l["http.status"] == 503),
            "the upload's 503 logged with its fields at the top: {json_log}"
        );

        // The store down: the replicas' JSON 503 with Retry-After reaches the client through
        // the balancer unchanged, and both replicas stay in its rotation.
        drop(moto);
        for _ in 0..2 {
            let r = http
                .post(format!("{base}/api/v1/tracks/t/submissions"))
                .bearer_auth(&teams[2])
                .multipart(est_form("down"))
                .send()
                .await
                .expect("send");
            assert_eq!(r.status(), 503);
            assert!(r.headers().contains_key("retry-after"), "{:?}", r.headers());
            let e: Value = r
                .json()
                .await
                .expect("the replica's JSON, not nginx's page");
            assert_eq!(e["error"]["code"], "unavailable", "{e}");
        }
        // A GET answered 503 too (readiness, the store being down): passed through, not
        // tried on the other replica and counted against both.
        for _ in 0..2 {
            let r = http
                .get(format!("{base}/readyz"))
                .send()
                .await
                .expect("send");
            assert_eq!(r.status(), 503);
            assert!(r.headers().contains_key("retry-after"), "{:?}", r.headers());
            let ready: Value = r
                .json()
                .await
                .expect("the replica's JSON, not nginx's page");
            assert_eq!(ready["status"], "unavailable", "{ready}");
        }
        let asked = Instant::now();
        for _ in 0..4 {
            let r = http
                .get(format!("{base}/healthz"))
                .send()
                .await
                .expect("send");
            assert_eq!(
                r.status(),
                200,
                "a replica was taken out of rotation for a 503"
            );
        }
        assert!(asked.elapsed() < Duration::from_secs(2));
        pool.close().await;
    }
}
