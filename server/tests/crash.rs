//! Crash tests with the real binary (SPEC 8): `kill -9` of the server (with its in-process
//! worker) right after uploads are acknowledged and again while the queue drains, a kill in
//! the middle of an upload, and a standalone worker killed mid-job. After restarts every
//! acknowledged submission is `done` exactly once and nothing half-uploaded is stored.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::{Value, json};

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

async fn wait_healthy(http: &reqwest::Client, base: &str) {
    let started = Instant::now();
    while !http
        .get(format!("{base}/healthz"))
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
    body(
        http.post(format!("{base}/api/v1/tracks"))
            .bearer_auth(&org)
            .json(&json!({"slug": "t", "name": "T", "daily_limit": null, "total_limit": null}))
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
        http.post(format!("{base}/api/v1/tracks/t/sequences"))
            .bearer_auth(&org)
            .multipart(form)
            .send()
            .await
            .expect("send"),
        201,
    )
    .await;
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
    let mut child = Command::new(env!("CARGO_BIN_EXE_slamboard"))
        .args([
            "admin",
            "create-organiser",
            "--data-dir",
            dir.to_str().expect("utf-8"),
            "--username",
            "org",
            "--password-stdin",
        ])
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
    let http = reqwest::Client::new();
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
    let http = reqwest::Client::new();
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
