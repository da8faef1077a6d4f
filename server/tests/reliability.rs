//! Reliability under bad input and faults (SPEC 8): a corpus of malformed files and requests,
//! each with its documented status and message and no change to the database; a database
//! held by another writer; a disk that fills up mid-job and a read-only upload store (real
//! tmpfs mounts: these two need root); a backup taken while in use and restored; and bounded
//! property-based fuzzing of the upload validation.

mod common;

use axum::http::StatusCode;
use common::{Multipart, TestApp, data};
use proptest::prelude::*;
use serde_json::json;

async fn counts(app: &TestApp) -> Vec<i64> {
    let mut v = Vec::new();
    for t in [
        "users",
        "teams",
        "tracks",
        "sequences",
        "submissions",
        "submission_files",
        "jobs",
        "results",
        "api_tokens",
    ] {
        v.push(app.count(t).await);
    }
    v
}

fn zip_of(entries: &[(&str, &[u8])]) -> Vec<u8> {
    common::zip_with(entries, zip::CompressionMethod::Deflated)
}

/// (case, files as (name, bytes), status, message).
type FileCase = (&'static str, Vec<(String, Vec<u8>)>, u16, &'static str);
/// (case, method, path, body, content type, status, message).
type RequestCase = (
    &'static str,
    &'static str,
    &'static str,
    Vec<u8>,
    Option<&'static str>,
    u16,
    &'static str,
);

#[tokio::test]
async fn every_malformed_upload_gets_its_status_and_message_and_changes_nothing() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    app.standard_track(&org, json!({})).await;
    let (token, _) = app.team("alice", "Alpha").await;
    let ok = "1305031102.1758 0 0 0 0 0 0 1\n";
    let long_line = format!("# {}\n", "x".repeat(5000));
    let kitti_rows = "1 0 0 0 0 1 0 0 0 0 1 0\n".repeat(3);
    let utf16: Vec<u8> = [0xFF, 0xFE]
        .into_iter()
        .chain(
            "1 0 0 0 0 0 0 1\n"
                .encode_utf16()
                .flat_map(u16::to_le_bytes),
        )
        .collect();
    let binary: Vec<u8> = (0..=255u8).cycle().take(2000).collect();
    let good_est = std::fs::read(data("freiburg1_xyz-rgbdslam.txt")).expect("est");
    let files: Vec<FileCase> = vec![
        (
            "7 fields",
            vec![(
                "fr1.txt".into(),
                format!("{ok}2 0 0 0 0 0 1\n").into_bytes(),
            )],
            422,
            "fr1.txt:2: expected 8 fields (timestamp tx ty tz qx qy qz qw), found 7",
        ),
        (
            "9 fields",
            vec![(
                "fr1.txt".into(),
                format!("{ok}2\t0 0 0 0 0 0 1 5\n").into_bytes(),
            )],
            422,
            "fr1.txt:2: expected 8 fields",
        ),
        (
            "7 fields on the first line",
            vec![("fr1.txt".into(), b"1 0 0 0 0 0 1\n".to_vec())],
            422,
            "fr1.txt:1: cannot detect the format: expected 8 fields (tum), 12 (kitti) or 8+ comma-separated (euroc), found 7",
        ),
        (
            "not a number",
            vec![(
                "fr1.txt".into(),
                format!("{ok}2 0 0 zero 0 0 0 1\n").into_bytes(),
            )],
            422,
            "fr1.txt:2: field 4 (tz) is not a number: 'zero'",
        ),
        (
            "trailing junk",
            vec![("fr1.txt".into(), b"1.0abc 0 0 0 0 0 0 1\n".to_vec())],
            422,
            "fr1.txt:1: field 1 (timestamp) is not a number",
        ),
        (
            "NaN",
            vec![("fr1.txt".into(), b"1 NaN 0 0 0 0 0 1\n".to_vec())],
            422,
            "fr1.txt:1: field 2 (tx) is not finite",
        ),
        (
            "inf",
            vec![("fr1.txt".into(), b"1 0 inf 0 0 0 0 1\n".to_vec())],
            422,
            "fr1.txt:1: field 3 (ty) is not finite",
        ),
        (
            "-infinity",
            vec![("fr1.txt".into(), b"1 0 -infinity 0 0 0 0 1\n".to_vec())],
            422,
            "is not finite",
        ),
        (
            "1e400",
            vec![("fr1.txt".into(), b"1 0 0 1e400 0 0 0 1\n".to_vec())],
            422,
            "fr1.txt:1: field 4 (tz) is not finite: '1e400'",
        ),
        (
            "hex float",
            vec![("fr1.txt".into(), b"1 0x1p3 0 0 0 0 0 1\n".to_vec())],
            422,
            "fr1.txt:1: field 2 (tx) is not a number: '0x1p3'",
        ),
        (
            "zero quaternion",
            vec![("fr1.txt".into(), b"1 0 0 0 0 0 0 0\n".to_vec())],
            422,
            "fr1.txt:1: quaternion has zero norm",
        ),
        (
            "unsorted stamps",
            vec![(
                "fr1.txt".into(),
                b"2 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n".to_vec(),
            )],
            422,
            "fr1.txt:2: timestamp 1 is smaller than the one before it (2)",
        ),
        (
            "huge line",
            vec![("fr1.txt".into(), format!("{ok}{long_line}").into_bytes())],
            422,
            "fr1.txt:2: line is longer than 4096 bytes",
        ),
        (
            "no newline at all",
            vec![("fr1.txt".into(), vec![b'1'; 10_000])],
            422,
            "fr1.txt:1: line is longer than 4096 bytes",
        ),
        (
            "empty file",
            vec![("fr1.txt".into(), Vec::new())],
            422,
            "fr1.txt: the file is empty",
        ),
        (
            "only comments",
            vec![("fr1.txt".into(), b"# a\n\n   \n# b\n".to_vec())],
            422,
            "fr1.txt: the file is empty",
        ),
        (
            "UTF-16",
            vec![("fr1.txt".into(), utf16)],
            422,
            "fr1.txt:1: the file is UTF-16 text",
        ),
        (
            "binary",
            vec![("fr1.txt".into(), binary)],
            422,
            "fr1.txt:1:",
        ),
        (
            "non-UTF-8 field",
            vec![("fr1.txt".into(), b"1 0 0 \xff 0 0 0 1\n".to_vec())],
            422,
            "fr1.txt:1: field 4 (tz) is not a number",
        ),
        (
            "unknown shape",
            vec![("fr1.txt".into(), b"1 2 3 4 5\n".to_vec())],
            422,
            "fr1.txt:1: cannot detect the format",
        ),
        (
            "mixed separators",
            vec![("fr1.txt".into(), b"1,0 0 0 0 0 0 1\n".to_vec())],
            422,
            "fr1.txt:1: field 2 (px) is not a number: '0 0 0 0 0 0 1'",
        ),
        (
            "euroc 7 columns",
            vec![(
                "fr1.csv".into(),
                b"1403715523912143104,0,0,0,1,0,0\n".to_vec(),
            )],
            422,
            "fr1.csv:1: expected at least 8 comma-separated fields",
        ),
        (
            "kitti wrong count",
            vec![("fr1.txt".into(), kitti_rows.into_bytes())],
            422,
            "must have exactly as many poses as the ground truth of 'fr1' (3000); it has 3",
        ),
        (
            "kitti not a rotation",
            vec![("fr1.txt".into(), b"1 0 0 0 0 1 0 0 0 0 -1 0\n".to_vec())],
            422,
            "fr1.txt:1: rotation part is not a rotation matrix",
        ),
        (
            "unknown sequence",
            vec![("seq9.txt".into(), ok.as_bytes().to_vec())],
            422,
            "seq9.txt: 'seq9' is not a sequence of this track (expected one of: fr1, fr2)",
        ),
        (
            "duplicate sequence",
            vec![
                ("fr1.txt".into(), good_est.clone()),
                ("fr1.tum".into(), good_est.clone()),
            ],
            422,
            "fr1.tum: sequence 'fr1' was already given by fr1.txt",
        ),
        (
            "bad zip",
            vec![("up.zip".into(), b"PK\x03\x04garbage".to_vec())],
            422,
            "up.zip: not a valid zip file",
        ),
        (
            "zip with a bad file",
            vec![("up.zip".into(), zip_of(&[("fr2.txt", b"1 0 0 0 0 0 0\n")]))],
            422,
            "fr2.txt:1: cannot detect the format",
        ),
        (
            "zip and a file",
            vec![
                ("up.zip".into(), zip_of(&[("fr2.txt", ok.as_bytes())])),
                ("fr1.txt".into(), good_est.clone()),
            ],
            422,
            "send one .zip, or one or more trajectory files, not both",
        ),
        (
            "empty zip",
            vec![("up.zip".into(), zip_of(&[]))],
            422,
            "up.zip: holds no trajectory file (it is empty)",
        ),
    ];
    let before = counts(&app).await;
    for (case, parts, status, message) in &files {
        let mut form = Multipart::default().text("method", case);
        for (name, bytes) in parts {
            form = form.file("file", name, bytes);
        }
        // A minute apart, so that the upload rate limit (20 a minute) does not answer instead.
        app.clock.advance(60_001);
        let r = app
            .multipart("/api/v1/tracks/t/submissions", Some(&token), form, &[])
            .await;
        assert_eq!(r.status.as_u16(), *status, "{case}: {}", r.text());
        assert!(
            r.error().1.contains(message),
            "{case}: expected '{message}' in '{}'",
            r.error().1
        );
    }
    // Requests that are wrong in themselves.
    let requests: Vec<RequestCase> = vec![
        (
            "text body on upload",
            "POST",
            "/api/v1/tracks/t/submissions",
            b"hello".to_vec(),
            Some("text/plain"),
            400,
            "send the upload as multipart/form-data",
        ),
        (
            "multipart without boundary",
            "POST",
            "/api/v1/tracks/t/submissions",
            b"--x\r\n".to_vec(),
            Some("multipart/form-data"),
            400,
            "",
        ),
        (
            "no files",
            "POST",
            "/api/v1/tracks/t/submissions",
            Multipart::default().text("method", "m").finish(),
            None,
            422,
            "no trajectory files",
        ),
        (
            "invalid JSON",
            "POST",
            "/api/v1/tracks",
            b"{\"slug\": ".to_vec(),
            Some("application/json"),
            400,
            "",
        ),
        (
            "JSON without content type",
            "POST",
            "/api/v1/tracks",
            b"{}".to_vec(),
            Some("text/plain"),
            400,
            "Content-Type: application/json",
        ),
        (
            "unknown JSON field",
            "PATCH",
            "/api/v1/tracks/t",
            b"{\"colour\": \"red\"}".to_vec(),
            Some("application/json"),
            422,
            "unknown field",
        ),
        (
            "wrong JSON type",
            "PATCH",
            "/api/v1/tracks/t",
            b"{\"daily_limit\": \"three\"}".to_vec(),
            Some("application/json"),
            422,
            "",
        ),
        (
            "missing JSON field",
            "POST",
            "/api/v1/register",
            b"{\"username\": \"zed\"}".to_vec(),
            Some("application/json"),
            422,
            "missing field",
        ),
        (
            "unknown track",
            "POST",
            "/api/v1/tracks/nope/submissions",
            Multipart::default()
                .file("file", "fr1.txt", ok.as_bytes())
                .finish(),
            None,
            404,
            "track 'nope' not found",
        ),
        (
            "GT without slug",
            "POST",
            "/api/v1/tracks/t/sequences",
            Multipart::default()
                .file("file", "gt.txt", ok.as_bytes())
                .finish(),
            None,
            422,
            "sequence slug",
        ),
        (
            "GT without file",
            "POST",
            "/api/v1/tracks/t/sequences",
            Multipart::default().text("slug", "x").finish(),
            None,
            422,
            "exactly one ground-truth file",
        ),
    ];
    for (case, method, path, body, ct, status, message) in requests {
        let content_type = ct.map_or_else(
            || format!("multipart/form-data; boundary={}", common::BOUNDARY),
            str::to_owned,
        );
        let who = if path.contains("/sequences")
            || path.starts_with("/api/v1/tracks/t") && method == "PATCH"
            || path == "/api/v1/tracks"
        {
            &org
        } else {
            &token
        };
        app.clock.advance(60_001);
        let r = app.raw(method, path, Some(who), &content_type, body).await;
        assert_eq!(r.status.as_u16(), status, "{case}: {}", r.text());
        assert!(
            r.error().1.contains(message),
            "{case}: expected '{message}' in '{}'",
            r.error().1
        );
    }
    assert!(files.len() + 11 >= 30, "a corpus of at least 30");
    assert_eq!(
        counts(&app).await,
        before,
        "no bad input changed the database"
    );
}

#[tokio::test]
async fn odd_but_valid_files_are_accepted_with_warnings() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    app.standard_track(&org, json!({})).await;
    let (token, _) = app.team("alice", "Alpha").await;
    let est = std::fs::read_to_string(data("freiburg1_xyz-rgbdslam.txt")).expect("est");
    let crlf_bom = format!("\u{feff}{}", est.replace('\n', "\r\n"));
    let r = app
        .multipart(
            "/api/v1/tracks/t/submissions",
            Some(&token),
            Multipart::default().file("file", "fr1.txt", crlf_bom.as_bytes()),
            &[],
        )
        .await;
    assert_eq!(r.status, StatusCode::ACCEPTED, "BOM and CRLF: {}", r.text());
    let dup = "1305031102.1758 0 0 0 0 0 0 1\n".repeat(5);
    let r = app
        .multipart(
            "/api/v1/tracks/t/submissions",
            Some(&token),
            Multipart::default().file("file", "fr2.txt", dup.as_bytes()),
            &[],
        )
        .await;
    assert_eq!(
        r.status,
        StatusCode::ACCEPTED,
        "duplicate-only stamps are kept (as evo does): {}",
        r.text()
    );
    let id = r.id();
    app.drain().await;
    let v = app.submission(&id, &org).await;
    assert_eq!(v["sequences"]["fr2"]["status"], "failed", "{v}");
    assert!(
        v["sequences"]["fr2"]["error"]
            .as_str()
            .is_some_and(|e| e.contains("poses matched")),
        "{v}"
    );
}

/// A second connection to the app's SQLite file that holds it (`BEGIN EXCLUSIVE`) until
/// [`let_go`].
async fn hold_database(app: &TestApp) -> sqlx::SqliteConnection {
    let url = format!("sqlite://{}", app.state.config.data.db_path().display());
    let mut other = <sqlx::SqliteConnection as sqlx::Connection>::connect(&url)
        .await
        .expect("second connection");
    sqlx::query("BEGIN EXCLUSIVE")
        .execute(&mut other)
        .await
        .expect("lock");
    other
}

/// Ends [`hold_database`]'s hold.
async fn let_go(other: &mut sqlx::SqliteConnection) {
    sqlx::query("ROLLBACK")
        .execute(&mut *other)
        .await
        .expect("unlock");
}

#[tokio::test]
async fn a_database_held_by_another_writer_gives_503_and_recovers() {
    let app = TestApp::with_config(|c| c.data.busy_timeout_ms = 300).await;
    let mut other = hold_database(&app).await;
    let body = json!({"username": "alice", "password": "a-long-password", "team": "Alpha"});
    let r = app
        .json("POST", "/api/v1/register", None, body.clone())
        .await;
    assert_eq!(r.status, StatusCode::SERVICE_UNAVAILABLE, "{}", r.text());
    assert_eq!(
        r.error(),
        (
            "unavailable".to_owned(),
            "the database is busy; try again in a moment".to_owned()
        )
    );
    assert_eq!(r.headers["retry-after"], "1");
    let_go(&mut other).await;
    assert_eq!(
        app.json("POST", "/api/v1/register", None, body)
            .await
            .status,
        StatusCode::CREATED
    );
}

/// A heartbeat that fails while the database is held by another writer does not drop the
/// evaluation: the worker scores on while its lease may hold, the next heartbeat renews it, and
/// the job is done on its first attempt.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_failed_heartbeat_within_the_lease_keeps_the_evaluation() {
    let app = TestApp::with_config(|c| {
        c.data.busy_timeout_ms = 100;
        c.lease_s = 3;
        c.in_process_worker = false;
    })
    .await;
    let org = app.organiser().await;
    app.standard_track(&org, json!({})).await;
    let (token, _) = app.team("alice", "Alpha").await;
    let id = app
        .submit(&token, "t", &[("fr1", "freiburg1_xyz-rgbdslam.txt")], "a")
        .await
        .id();
    let worker = app.worker().with_hook(std::sync::Arc::new(|_: &str| {
        std::thread::sleep(std::time::Duration::from_millis(2500));
    }));
    let job = tokio::spawn(async move { worker.process_next().await });
    tokio::time::sleep(std::time::Duration::from_millis(300)).await;
    // The database is held from before the first heartbeat (at 1 s) until after it.
    let mut other = hold_database(&app).await;
    tokio::time::sleep(std::time::Duration::from_millis(1200)).await;
    let_go(&mut other).await;
    let done = job.await.expect("join");
    assert_eq!(
        done.expect("scored through the failed heartbeat"),
        Some(id.clone())
    );
    assert_eq!(app.submission(&id, &org).await["status"], "done");
    assert_eq!(
        app.scalar(&format!(
            "SELECT attempts FROM jobs WHERE submission_id = '{id}'"
        ))
        .await,
        1,
        "no attempt lost"
    );
}

/// The server's reaper: a worker that claimed a job and died (no heartbeat, no completion)
/// gets its job queued again within seconds of the lease's end, with no other worker claiming.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_dead_worker_s_job_is_queued_again_by_the_server_without_a_claim() {
    let app = TestApp::with_config(|c| c.in_process_worker = false).await;
    let org = app.organiser().await;
    app.standard_track(&org, json!({})).await;
    let (token, _) = app.team("alice", "Alpha").await;
    let id = app
        .submit(&token, "t", &[("fr1", "freiburg1_xyz-rgbdslam.txt")], "a")
        .await
        .id();
    let _served = app.serve_tcp().await;
    let dead = app.worker();
    assert!(dead.claim().await.expect("claim").is_some());
    let q = format!("SELECT state FROM jobs WHERE submission_id = '{id}'");
    let state = || app.text(&q);
    assert_eq!(state().await, "running");
    // The lease (30 s) ends; nobody claims.
    app.clock.advance(31_000);
    let started = std::time::Instant::now();
    while state().await != "queued" {
        assert!(
            started.elapsed() < slamboard_server::queue::REAP_INTERVAL * 3,
            "still running {:?} after the lease's end",
            started.elapsed()
        );
        tokio::time::sleep(std::time::Duration::from_millis(100)).await;
    }
}

/// A real, small file system: a tmpfs of `size` mounted on a fresh directory (and unmounted
/// when dropped), so that "disk full" and "read-only" are the kernel's own ENOSPC and EROFS.
/// Mounting needs root, as the CI runs; elsewhere these tests fail saying so.
struct SmallDisk {
    dir: tempfile::TempDir,
}

fn mount(args: &[&str], target: &std::path::Path) {
    let status = std::process::Command::new("mount")
        .args(args)
        .arg(target)
        .status()
        .expect("run mount");
    assert!(
        status.success(),
        "mount {args:?} {} failed: these tests need root to mount a tmpfs (as the CI runs)",
        target.display()
    );
}

impl SmallDisk {
    fn new(size: &str) -> Self {
        let dir = tempfile::tempdir().expect("temp dir");
        mount(
            &["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"],
            dir.path(),
        );
        Self { dir }
    }

    fn path(&self) -> &std::path::Path {
        self.dir.path()
    }

    fn filler(&self) -> std::path::PathBuf {
        self.path().join("filler")
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = std::process::Command::new("umount")
            .arg("-l")
            .arg(self.dir.path())
            .status();
    }
}

/// Writes zeros to `path` until the file system is full.
fn fill(path: &std::path::Path) {
    use std::io::Write;
    let mut f = std::fs::File::create(path).expect("filler");
    let chunk = vec![0u8; 64 * 1024];
    while f.write_all(&chunk).is_ok() {}
    let _ = f.sync_all();
}

#[tokio::test]
async fn a_full_disk_gives_clear_503s_loses_no_submission_and_recovers_when_space_returns() {
    let disk = SmallDisk::new("8m");
    let data_dir = disk.path().join("data");
    let app = TestApp::with_config(|c| c.data.data_dir = data_dir).await;
    let org = app.organiser().await;
    app.standard_track(&org, json!({})).await;
    let (token, _) = app.team("alice", "Alpha").await;
    let r = app
        .submit(
            &token,
            "t",
            &[("fr1", "freiburg1_xyz-rgbdslam.txt")],
            "first",
        )
        .await;
    assert_eq!(r.status, StatusCode::ACCEPTED, "{}", r.text());
    let id = r.id();

    // The disk fills up while the submission is evaluated, so its result cannot be stored.
    let filled = std::sync::Arc::new(tokio::sync::Notify::new());
    let (filler, signal) = (disk.filler(), filled.clone());
    let worker = app.worker().with_hook(std::sync::Arc::new(move |_: &str| {
        fill(&filler);
        signal.notify_one();
    }));
    let job = tokio::spawn(async move { worker.process_next().await });
    tokio::time::timeout(std::time::Duration::from_secs(30), filled.notified())
        .await
        .expect("the evaluation started and filled the disk");
    tokio::time::sleep(std::time::Duration::from_millis(800)).await;

    // Meanwhile: uploads and database writes get a 503 that says why, reads go on.
    let before = counts(&app).await;
    let up = app
        .submit(
            &token,
            "t",
            &[("fr1", "freiburg1_xyz-rgbdslam.txt")],
            "second",
        )
        .await;
    assert_eq!(up.status, StatusCode::SERVICE_UNAVAILABLE, "{}", up.text());
    assert!(
        up.error().1.contains("disk is full or read-only"),
        "{}",
        up.text()
    );
    assert!(up.headers.contains_key("retry-after"));
    let edit = app
        .json(
            "PATCH",
            "/api/v1/tracks/t",
            Some(&org),
            json!({"daily_limit": 7}),
        )
        .await;
    assert_eq!(
        edit.status,
        StatusCode::SERVICE_UNAVAILABLE,
        "{}",
        edit.text()
    );
    assert!(
        edit.error().1.contains("cannot write its database"),
        "{}",
        edit.text()
    );
    assert_eq!(
        app.get("/api/v1/tracks/t/leaderboard", None).await.status,
        StatusCode::OK
    );
    assert_eq!(counts(&app).await, before, "nothing half-stored");
    assert_eq!(
        std::fs::read_dir(disk.path().join("data").join("tmp"))
            .expect("tmp")
            .count(),
        0,
        "the refused upload left no temporary file"
    );
    let status = app
        .get(&format!("/api/v1/submissions/{id}"), Some(&token))
        .await;
    assert_eq!(
        status.json()["status"],
        "running",
        "kept, neither lost nor failed"
    );
    assert!(
        !job.is_finished(),
        "the worker keeps its result and waits for space"
    );

    // Space returns: the kept result is stored (first attempt, one result), and every
    // connection of the pool writes again.
    std::fs::remove_file(disk.filler()).expect("free the disk");
    let done = tokio::time::timeout(std::time::Duration::from_secs(30), job)
        .await
        .expect("the result is stored once there is space")
        .expect("worker task");
    assert_eq!(done.expect("no queue error").as_deref(), Some(id.as_str()));
    let status = app
        .get(&format!("/api/v1/submissions/{id}"), Some(&token))
        .await;
    assert_eq!(status.json()["status"], "done", "{}", status.text());
    assert_eq!(app.count("results").await, 1);
    let attempts: i64 = sqlx::query_scalar("SELECT attempts FROM jobs WHERE submission_id = ?")
        .bind(&id)
        .fetch_one(app.state.db.sqlite_pool().expect("SQLite"))
        .await
        .expect("job");
    assert_eq!(attempts, 1, "the full disk cost no attempt");
    for limit in 1..=12 {
        let edit = app
            .json(
                "PATCH",
                "/api/v1/tracks/t",
                Some(&org),
                json!({"daily_limit": limit}),
            )
            .await;
        assert_eq!(
            edit.status,
            StatusCode::OK,
            "write {limit}: {}",
            edit.text()
        );
    }
    let again = app
        .submit(
            &token,
            "t",
            &[("fr1", "freiburg1_xyz-rgbdslam.txt")],
            "third",
        )
        .await;
    assert_eq!(again.status, StatusCode::ACCEPTED, "{}", again.text());
    assert_eq!(app.drain().await, 1);
    assert_eq!(app.count("results").await, 2);
}

#[tokio::test]
async fn a_connection_left_in_a_transaction_that_sqlite_ended_is_never_reused() {
    // What a full disk can do mid-transaction: SQLite rolls the transaction back itself, so
    // sqlx's ROLLBACK on drop fails and the connection returns to the pool still counting an
    // open transaction. Reused, every `BEGIN` on it would fail until a restart (seen with the
    // real binary on a full tmpfs: every upload a 500, the queue stuck).
    let app = TestApp::new().await;
    let mut tx = app.state.db.begin_write().await.expect("begin");
    let slamboard_server::db::Tx::Sqlite(inner) = &mut tx else {
        panic!("a SQLite test")
    };
    sqlx::query("ROLLBACK")
        .execute(&mut **inner)
        .await
        .expect("SQLite ends the transaction");
    drop(tx);
    for i in 0..16 {
        let tx = app
            .state
            .db
            .begin_write()
            .await
            .unwrap_or_else(|e| panic!("write transaction {i}: {e}"));
        tx.commit().await.expect("commit");
    }
    let org = app.organiser().await;
    let r = app
        .json(
            "POST",
            "/api/v1/tracks",
            Some(&org),
            json!({"slug": "after", "name": "After"}),
        )
        .await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
}

#[tokio::test]
async fn a_read_only_data_directory_gives_a_clear_503_and_stores_nothing() {
    let disk = SmallDisk::new("16m");
    let data_dir = disk.path().join("data");
    let app = TestApp::with_config(|c| {
        c.data.data_dir = data_dir.clone();
        c.data.db_connection_lifetime_s = 1;
    })
    .await;
    let org = app.organiser().await;
    app.standard_track(&org, json!({})).await;
    let (token, _) = app.team("alice", "Alpha").await;
    // The data directory made read-only by the kernel: a read-only bind mount of itself.
    // Files the server already holds open (the database) stay writable through the mount
    // below; every new file (an upload) is refused with EROFS.
    let dir = data_dir.to_str().expect("utf-8 path");
    mount(&["--bind", dir], &data_dir);
    mount(&["-o", "remount,bind,ro"], &data_dir);
    let before = counts(&app).await;
    let r = app
        .submit(&token, "t", &[("fr1", "freiburg1_xyz-rgbdslam.txt")], "x")
        .await;
    assert_eq!(r.status, StatusCode::SERVICE_UNAVAILABLE, "{}", r.text());
    // Its files, or its database rows when a connection opened read-only gets there first.
    assert!(
        r.error().1.contains("disk is full or read-only"),
        "{}",
        r.text()
    );
    assert!(r.headers.contains_key("retry-after"));
    assert_eq!(counts(&app).await, before);
    assert_eq!(
        std::fs::read_dir(data_dir.join("tmp"))
            .expect("tmp")
            .count(),
        0,
        "no temporary file left behind"
    );
    assert_eq!(
        app.get("/api/v1/tracks/t/leaderboard", None).await.status,
        StatusCode::OK,
        "reads go on"
    );
    mount(&["-o", "remount,bind,rw"], &data_dir);
    // A connection the pool opened while the disk was read-only is read-only for good
    // (SQLite's choice); it is renewed after its lifetime (1 s here, 60 s by default).
    tokio::time::sleep(std::time::Duration::from_millis(1100)).await;
    let r = app
        .submit(&token, "t", &[("fr1", "freiburg1_xyz-rgbdslam.txt")], "x")
        .await;
    assert_eq!(r.status, StatusCode::ACCEPTED, "{}", r.text());
    let _ = std::process::Command::new("umount")
        .arg("-l")
        .arg(&data_dir)
        .status();
}

#[tokio::test]
async fn a_backup_taken_in_use_restores_every_submission_and_result() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    app.standard_track(&org, json!({})).await;
    let (token, _) = app.team("alice", "Alpha").await;
    let a = app
        .submit(
            &token,
            "t",
            &[
                ("fr1", "freiburg1_xyz-rgbdslam.txt"),
                ("fr2", "fr2_desk_ORB.txt"),
            ],
            "a",
        )
        .await
        .id();
    app.drain().await;
    let b = app
        .submit(&token, "t", &[("fr1", "freiburg1_xyz-rgbdslam.txt")], "b")
        .await
        .id();
    // Taken while a submission is queued and the pool is open.
    let dest = tempfile::tempdir().expect("dir");
    let copy = dest.path().join("slamboard.db");
    app.state.db.backup(&copy).await.expect("backup");
    // Restore: the database copy plus the content-addressed files.
    for sub in ["uploads", "gt"] {
        copy_dir(
            &app.state.config.data.data_dir.join(sub),
            &dest.path().join(sub),
        );
    }
    let restored = slamboard_server::state::AppState::open(
        slamboard_server::config::ServeConfig::for_data_dir(dest.path().to_path_buf()),
        app.clock.clone(),
    )
    .await
    .expect("the copy opens");
    let n: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM results")
        .fetch_one(restored.db.sqlite_pool().expect("SQLite"))
        .await
        .expect("count");
    assert_eq!(n, 2, "both results of the finished submission");
    let first = slamboard_server::db::submissions::by_id(&restored.db, &a)
        .await
        .expect("query")
        .expect("a is there");
    assert_eq!(first.status.as_str(), "done");
    let second = slamboard_server::db::submissions::by_id(&restored.db, &b)
        .await
        .expect("query")
        .expect("b is there");
    assert_eq!(second.status.as_str(), "queued");
    // The restored copy is a working data directory: its queue finishes the second one.
    let w = slamboard_server::queue::Worker::new(restored.clone(), "restored");
    assert_eq!(
        w.process_next().await.expect("queue").as_deref(),
        Some(b.as_str())
    );
    let after = slamboard_server::db::submissions::by_id(&restored.db, &b)
        .await
        .expect("query")
        .expect("b");
    assert_eq!(after.status.as_str(), "done");
    assert!(
        app.state.db.backup(&copy).await.is_err(),
        "an existing destination is refused"
    );
}

fn copy_dir(from: &std::path::Path, to: &std::path::Path) {
    std::fs::create_dir_all(to).expect("dir");
    for e in std::fs::read_dir(from).expect("read").flatten() {
        let target = to.join(e.file_name());
        if e.path().is_dir() {
            copy_dir(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), target).expect("copy");
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// Any bytes under any name: the validation answers Ok or a 4xx, never panics.
    #[test]
    fn upload_validation_never_panics(bytes in prop::collection::vec(any::<u8>(), 0..2000), name in "[a-z0-9]{1,6}\\.(txt|csv|zip|tum)", zip_it in any::<bool>()) {
        let dir = tempfile::tempdir().expect("dir");
        let store = slamboard_server::store::Store::open(dir.path()).expect("store");
        let content = if zip_it { zip_of(&[(name.as_str(), bytes.as_slice())]) } else { bytes };
        let upload = store.write_temp(content.as_slice(), u64::MAX).expect("temp");
        let file_name = if zip_it { "up.zip".to_owned() } else { name };
        let files = vec![slamboard_server::upload::IncomingFile { name: file_name, upload }];
        let expected = vec![slamboard_server::upload::ExpectedSequence { id: 1, slug: "abc".into(), gt_poses: Some(10) }];
        let result = slamboard_server::upload::expand(&store, files, 1 << 20).and_then(|f| slamboard_server::upload::validate_submission(&expected, f, slamboard_server::upload::FileRules { max_poses: 1000, robustness_mode: Default::default() }));
        if let Err(e) = result {
            let (status, _) = e.status_and_code();
            prop_assert!(status.is_client_error(), "{e:?}");
        }
    }
}
