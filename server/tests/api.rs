//! API tests, in-process on a fresh database each: every route with its error paths, the
//! submission lifecycle through the real worker, ranking, privacy, and the queue's rules
//! under an injected clock.

mod accounts;
mod common;
mod organiser;
mod selfservice;
mod teams;

use std::sync::Arc;
use std::time::Duration;

use axum::http::StatusCode;
use common::{Multipart, Reply, T0, TestApp, data, zip_with};
use serde_json::{Value, json};
use slamboard_evaluator::formats::{Format, parse_path};
use slamboard_evaluator::{Params, evaluate};
use slamboard_server::queue::{Outcome, QueueError};
use tokio_util::sync::CancellationToken;

const FR1_EST: &str = "freiburg1_xyz-rgbdslam.txt";
const FR2_EST: &str = "fr2_desk_ORB.txt";

fn library_ate(gt: &str, est: &str) -> f64 {
    let p = Params::default();
    let gt = parse_path(&data(gt), Format::Auto, p.max_poses).expect("gt");
    let est = parse_path(&data(est), Format::Auto, p.max_poses).expect("est");
    evaluate(&gt.trajectory, &est.trajectory, &p)
        .expect("scores")
        .ate
        .rmse
}

#[tokio::test]
async fn healthz_answers_ok_and_unknown_routes_get_the_json_envelope() {
    let app = TestApp::new().await;
    let r = app.get("/healthz", None).await;
    assert_eq!(
        (r.status, r.json()),
        (StatusCode::OK, json!({"status": "ok"}))
    );
    let r = app.get("/readyz", None).await;
    assert_eq!(
        (r.status, r.json()),
        (
            StatusCode::OK,
            json!({"status": "ok", "database": "ok", "store": "ok"})
        )
    );
    let r = app.get("/api/v1/nope", None).await;
    assert_eq!(r.status, StatusCode::NOT_FOUND);
    assert_eq!(r.error().0, "not_found");
    for h in [
        "content-security-policy",
        "x-content-type-options",
        "x-frame-options",
        "referrer-policy",
    ] {
        assert!(r.headers.contains_key(h), "{h} on every response");
    }
}

#[tokio::test]
async fn creating_tracks_needs_the_organiser_role_and_valid_settings() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let (member, _) = app.team("alice", "Alpha").await;
    let body = json!({"slug": "lidar", "name": "LiDAR"});
    assert_eq!(
        app.create_track("", body.clone()).await.status,
        StatusCode::UNAUTHORIZED
    );
    let anon = app.json("POST", "/api/v1/tracks", None, body.clone()).await;
    assert_eq!(
        (anon.status, anon.error().0.as_str()),
        (StatusCode::UNAUTHORIZED, "unauthorized")
    );
    assert_eq!(
        app.create_track(&member, body.clone()).await.status,
        StatusCode::FORBIDDEN
    );
    let r = app.create_track(&org, body.clone()).await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
    let t = r.json();
    assert_eq!(
        (
            t["align"].as_str(),
            t["max_diff"].as_f64(),
            t["dt"].as_f64(),
            t["gap_max"].as_f64()
        ),
        (Some("se3"), Some(0.01), Some(0.2), Some(1.0))
    );
    assert_eq!(
        app.create_track(&org, body).await.status,
        StatusCode::CONFLICT
    );
    let bad = app
        .create_track(
            &org,
            json!({"slug": "x", "name": "X", "primary_metric": "speed"}),
        )
        .await;
    assert_eq!(bad.status, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(bad.error().1.contains("primary_metric"), "{}", bad.text());
    let bad = app
        .create_track(&org, json!({"slug": "x", "name": "X", "dt": 0}))
        .await;
    assert!(bad.error().1.contains("dt"), "{}", bad.text());
    let bad = app
        .create_track(&org, json!({"slug": "Bad Slug", "name": "X"}))
        .await;
    assert_eq!(bad.status, StatusCode::UNPROCESSABLE_ENTITY);
    let bad = app
        .create_track(
            &org,
            json!({"slug": "x", "name": "X", "opens_at": "tomorrow"}),
        )
        .await;
    assert!(bad.error().1.contains("RFC 3339"), "{}", bad.text());
    let broken = app
        .raw(
            "POST",
            "/api/v1/tracks",
            Some(&org),
            "application/json",
            b"{not json".to_vec(),
        )
        .await;
    assert_eq!(
        (broken.status, broken.error().0.as_str()),
        (StatusCode::BAD_REQUEST, "bad_request")
    );
    let edit = app
        .json(
            "PATCH",
            "/api/v1/tracks/lidar",
            Some(&org),
            json!({"daily_limit": 3, "diagnostics": "full"}),
        )
        .await;
    assert_eq!(edit.status, StatusCode::OK, "{}", edit.text());
    assert_eq!(
        (
            edit.json()["daily_limit"].as_i64(),
            edit.json()["diagnostics"].as_str()
        ),
        (Some(3), Some("full"))
    );
    let edit = app
        .json(
            "PATCH",
            "/api/v1/tracks/lidar",
            Some(&member),
            json!({"daily_limit": 3}),
        )
        .await;
    assert_eq!(edit.status, StatusCode::FORBIDDEN);
}

#[tokio::test]
async fn hidden_tracks_are_404_to_the_public_and_listed_for_organisers() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    app.create_track(&org, json!({"slug": "open", "name": "Open"}))
        .await;
    app.create_track(
        &org,
        json!({"slug": "secret", "name": "Secret", "visibility": "hidden"}),
    )
    .await;
    for (track, seq) in [("open", "o1"), ("secret", "s1"), ("open", "o2")] {
        let r = app
            .add_sequence(&org, track, seq, "geo", "freiburg1_xyz-groundtruth.txt")
            .await;
        assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
    }
    // Each listed track carries its own sequences, in creation order.
    let listed = app.get("/api/v1/tracks", Some(&org)).await.json();
    let seqs_of = |slug: &str| -> Vec<String> {
        listed
            .as_array()
            .and_then(|a| a.iter().find(|t| t["slug"] == slug))
            .and_then(|t| t["sequences"].as_array())
            .map(|a| {
                a.iter()
                    .map(|s| s["slug"].as_str().unwrap_or("").to_owned())
                    .collect()
            })
            .unwrap_or_default()
    };
    assert_eq!(seqs_of("open"), ["o1", "o2"]);
    assert_eq!(seqs_of("secret"), ["s1"]);
    let public: Vec<String> = app
        .get("/api/v1/tracks", None)
        .await
        .json()
        .as_array()
        .expect("list")
        .iter()
        .map(|t| t["slug"].as_str().unwrap_or("").to_owned())
        .collect();
    assert_eq!(public, vec!["open"]);
    assert_eq!(
        app.get("/api/v1/tracks", Some(&org))
            .await
            .json()
            .as_array()
            .map(Vec::len),
        Some(2)
    );
    assert_eq!(
        app.get("/api/v1/tracks/secret/leaderboard", None)
            .await
            .status,
        StatusCode::NOT_FOUND
    );
    assert_eq!(
        app.get("/api/v1/tracks/secret/leaderboard", Some(&org))
            .await
            .status,
        StatusCode::OK
    );
    assert_eq!(
        app.get("/api/v1/tracks/nope/leaderboard", None)
            .await
            .status,
        StatusCode::NOT_FOUND
    );
}

#[tokio::test]
async fn ground_truth_upload_is_validated_and_reports_poses_and_length() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    app.create_track(&org, json!({"slug": "t", "name": "T"}))
        .await;
    let r = app
        .add_sequence(
            &org,
            "t",
            "fr1",
            "geometric",
            "freiburg1_xyz-groundtruth.txt",
        )
        .await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
    let v = r.json();
    assert_eq!(
        (v["slug"].as_str(), v["poses"].as_i64()),
        (Some("fr1"), Some(3000))
    );
    assert!(
        v["length_m"].as_f64().is_some_and(|l| l > 5.0 && l < 10.0),
        "fr1/xyz is about 7 m long: {v}"
    );
    assert_eq!(
        app.add_sequence(
            &org,
            "t",
            "fr1",
            "geometric",
            "freiburg1_xyz-groundtruth.txt"
        )
        .await
        .status,
        StatusCode::CONFLICT
    );
    let bad = Multipart::default().text("slug", "bad").file(
        "file",
        "bad_gt.txt",
        b"1 0 0 0 0 0 0 1\n2 0 0 0 0 0 1\n",
    );
    let r = app
        .multipart("/api/v1/tracks/t/sequences", Some(&org), bad, &[])
        .await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(
        r.error().1.contains("bad_gt.txt:2: expected 8 fields"),
        "{}",
        r.text()
    );
    // KITTI without times.txt has no stamps, hence no robustness: refused.
    let kitti = std::fs::read(data("KITTI_00_gt.txt")).expect("kitti");
    let r = app
        .multipart(
            "/api/v1/tracks/t/sequences",
            Some(&org),
            Multipart::default()
                .text("slug", "k")
                .file("file", "KITTI_00_gt.txt", &kitti),
            &[],
        )
        .await;
    assert!(r.error().1.contains("times.txt"), "{}", r.text());
    let times = std::fs::read(data("KITTI_00_gt_times.txt")).expect("times");
    let form = Multipart::default()
        .text("slug", "k")
        .file("file", "KITTI_00_gt.txt", &kitti)
        .file("times", "times.txt", &times);
    let r = app
        .multipart("/api/v1/tracks/t/sequences", Some(&org), form, &[])
        .await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
    // Two poses 0.1 s apart have no velocity sample on a 0.2 s grid.
    let short = Multipart::default().text("slug", "short").file(
        "file",
        "short.txt",
        b"0 0 0 0 0 0 0 1\n0.1 1 0 0 0 0 0 1\n",
    );
    let r = app
        .multipart("/api/v1/tracks/t/sequences", Some(&org), short, &[])
        .await;
    assert!(r.error().1.contains("no velocity sample"), "{}", r.text());
    let (member, _) = app.team("bob", "Beta").await;
    assert_eq!(
        app.add_sequence(&member, "t", "x", "", "freiburg1_xyz-groundtruth.txt")
            .await
            .status,
        StatusCode::FORBIDDEN
    );
    let listed = app.get("/api/v1/tracks/t", None).await.json();
    assert_eq!(listed["sequences"].as_array().map(Vec::len), Some(2));
    assert!(
        listed["sequences"][0]["poses"].is_null(),
        "no GT pose count in the public listing (only KITTI sequences have it)"
    );
    let length = listed["sequences"][0]["length_m"].as_f64().expect("length");
    assert_eq!(length, length.round(), "the path length to the metre");
}

#[tokio::test]
async fn registration_and_tokens_follow_the_rules() {
    let app = TestApp::new().await;
    let (_, invite) = app.team("alice", "Alpha").await;
    let join = |invite: Option<&str>| json!({"username": "bob", "password": "a-long-password", "team": "alpha", "invite": invite});
    let r = app.json("POST", "/api/v1/register", None, join(None)).await;
    assert_eq!(
        r.status,
        StatusCode::FORBIDDEN,
        "joining needs the invitation: {}",
        r.text()
    );
    assert_eq!(
        app.json("POST", "/api/v1/register", None, join(Some("inv_wrong")))
            .await
            .status,
        StatusCode::FORBIDDEN
    );
    let r = app
        .json("POST", "/api/v1/register", None, join(Some(&invite)))
        .await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
    assert_eq!(r.json()["team"], "Alpha");
    let again = app
        .json("POST", "/api/v1/register", None, join(Some(&invite)))
        .await;
    assert_eq!(again.status, StatusCode::CONFLICT);
    let short = app
        .json(
            "POST",
            "/api/v1/register",
            None,
            json!({"username": "carol", "password": "short", "team": "C"}),
        )
        .await;
    assert_eq!(short.status, StatusCode::UNPROCESSABLE_ENTITY);
    let wrong = app
        .json(
            "POST",
            "/api/v1/tokens",
            None,
            json!({"username": "alice", "password": "not-her-password"}),
        )
        .await;
    let unknown = app
        .json(
            "POST",
            "/api/v1/tokens",
            None,
            json!({"username": "nobody", "password": "not-her-password"}),
        )
        .await;
    assert_eq!(
        (wrong.status, unknown.status),
        (StatusCode::UNAUTHORIZED, StatusCode::UNAUTHORIZED)
    );
    assert_eq!(
        wrong.body, unknown.body,
        "the same answer for an unknown user and a wrong password"
    );
    let token = app.token("bob", "a-long-password").await;
    assert!(token.starts_with("slb_"));
    let team = app.get("/api/v1/team", Some(&token)).await.json();
    assert_eq!(team["members"], json!(["alice", "bob"]));
    assert_eq!(
        app.get("/api/v1/team", Some("slb_forged")).await.status,
        StatusCode::UNAUTHORIZED
    );
}

#[tokio::test]
async fn registration_can_be_closed() {
    let app =
        TestApp::with_config(|c| c.registration = slamboard_server::config::Registration::Closed)
            .await;
    let r = app
        .json(
            "POST",
            "/api/v1/register",
            None,
            json!({"username": "alice", "password": "a-long-password", "team": "A"}),
        )
        .await;
    assert_eq!(r.status, StatusCode::FORBIDDEN);
}

#[tokio::test]
async fn a_submission_is_queued_scored_by_the_worker_and_ranked() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app.standard_track(&org, json!({})).await;
    let (token, _) = app.team("alice", "Alpha").await;
    let r = app
        .submit(
            &token,
            &track,
            &[("fr1", FR1_EST), ("fr2", FR2_EST)],
            "RGBD-SLAM",
        )
        .await;
    assert_eq!(r.status, StatusCode::ACCEPTED, "{}", r.text());
    let id = r.id();
    assert_eq!(r.json()["status"], "queued");
    let queued = app.submission(&id, &token).await;
    assert_eq!(queued["status"], "queued");
    assert_eq!(app.drain().await, 1);
    let done = app.submission(&id, &token).await;
    assert_eq!(done["status"], "done", "{done}");
    assert_eq!(done["complete"], true);
    // Aggregate track: headline numbers to 3 decimals, no report, for the team.
    let ate = done["sequences"]["fr1"]["ate"].as_f64().expect("ate");
    assert_eq!(
        ate,
        (library_ate("freiburg1_xyz-groundtruth.txt", FR1_EST) * 1000.0).round() / 1000.0
    );
    assert!(done["sequences"]["fr1"]["report"].is_null());
    // Organisers see the full report, equal to the evaluator's.
    let full = app.submission(&id, &org).await;
    assert_eq!(
        full["sequences"]["fr2"]["report"]["ate"]["rmse"].as_f64(),
        Some(library_ate("fr2_desk_groundtruth.txt", FR2_EST))
    );
    assert_eq!(full["sequences"]["fr2"]["report"]["matched"], 2174);
    assert_eq!(
        full["evaluator_version"],
        slamboard_evaluator::EVALUATOR_VERSION
    );
    let lb = app.get("/api/v1/tracks/t/leaderboard", None).await.json();
    let row = &lb["rows"][0];
    assert_eq!(
        (
            row["rank"].as_u64(),
            row["team"].as_str(),
            row["method"].as_str(),
            row["complete"].as_bool()
        ),
        (Some(1), Some("Alpha"), Some("RGBD-SLAM"), Some(true))
    );
    let list = app.get("/api/v1/submissions", Some(&token)).await.json();
    assert_eq!(list.as_array().map(Vec::len), Some(1));
}

#[tokio::test]
async fn a_bad_file_is_a_422_naming_file_and_line_and_stores_nothing() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app.standard_track(&org, json!({})).await;
    let (token, _) = app.team("alice", "Alpha").await;
    let form = Multipart::default()
        .file(
            "file",
            "fr1.txt",
            &std::fs::read(data(FR1_EST)).expect("est"),
        )
        .file(
            "file",
            "fr2.txt",
            b"# comment\n1.0 0 0 0 0 0 0 1\n2.0 0 0 zero 0 0 0 1\n",
        );
    let r = app
        .multipart(
            &format!("/api/v1/tracks/{track}/submissions"),
            Some(&token),
            form,
            &[],
        )
        .await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(
        r.error(),
        (
            "invalid_input".to_owned(),
            "fr2.txt:3: field 4 (tz) is not a number: 'zero'".to_owned()
        )
    );
    // A real trajectory padded with 12 MB of comments: refused, naming the file and the
    // line at which its comment and blank lines pass 1 MiB; nothing is stored.
    let real = std::fs::read(data(FR1_EST)).expect("est");
    let comment = b"# padding padding padding padding padding padding padding padding\n";
    let mut padded = comment.repeat(100_000);
    padded.extend_from_slice(&real);
    padded.extend_from_slice(&comment.repeat(100_000));
    let form = Multipart::default().file("file", "fr1.txt", &padded);
    let r = app
        .multipart(
            &format!("/api/v1/tracks/{track}/submissions"),
            Some(&token),
            form,
            &[],
        )
        .await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.text());
    let line = 1024 * 1024 / comment.len() + 1;
    assert_eq!(
        r.error().1,
        format!(
            "fr1.txt:{line}: more than 1024 KiB of comment and blank lines; a trajectory file may carry at most that besides its poses"
        )
    );
    let form = Multipart::default()
        .file("file", "nope.txt", b"1 0 0 0 0 0 0 1\n")
        .file("file", "fr1.txt", b"1 0 0 0 0 0 0 1\n")
        .file("file", "fr1.csv", b"1,0,0,0,1,0,0,0\n");
    let r = app
        .multipart(
            &format!("/api/v1/tracks/{track}/submissions"),
            Some(&token),
            form,
            &[],
        )
        .await;
    let msg = r.error().1;
    assert!(
        msg.contains(
            "nope.txt: 'nope' is not a sequence of this track (expected one of: fr1, fr2)"
        ),
        "{msg}"
    );
    assert!(
        msg.contains("fr1.csv: sequence 'fr1' was already given by fr1.txt"),
        "{msg}"
    );
    let empty = app
        .multipart(
            &format!("/api/v1/tracks/{track}/submissions"),
            Some(&token),
            Multipart::default().text("method", "x"),
            &[],
        )
        .await;
    assert_eq!(empty.status, StatusCode::UNPROCESSABLE_ENTITY);
    let not_multipart = app
        .raw(
            "POST",
            &format!("/api/v1/tracks/{track}/submissions"),
            Some(&token),
            "text/plain",
            b"hello".to_vec(),
        )
        .await;
    assert_eq!(
        not_multipart.status,
        StatusCode::BAD_REQUEST,
        "{}",
        not_multipart.text()
    );
    assert_eq!(
        (
            app.count("submissions").await,
            app.count("jobs").await,
            app.count("submission_files").await
        ),
        (0, 0, 0)
    );
    let none = app.submit("", &track, &[("fr1", FR1_EST)], "x").await;
    assert_eq!(none.status, StatusCode::UNAUTHORIZED);
    let org_without_team = app.submit(&org, &track, &[("fr1", FR1_EST)], "x").await;
    assert_eq!(org_without_team.status, StatusCode::FORBIDDEN);
    assert_eq!(
        app.submit(&token, "nope", &[("fr1", FR1_EST)], "x")
            .await
            .status,
        StatusCode::NOT_FOUND
    );
}

#[tokio::test]
async fn a_zip_of_sequence_files_is_accepted_with_folders_ignored() {
    use std::io::Write;
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app.standard_track(&org, json!({})).await;
    let (token, _) = app.team("alice", "Alpha").await;
    let mut zip = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let opts = zip::write::SimpleFileOptions::default();
    zip.start_file("results/run1/fr1.txt", opts).expect("entry");
    zip.write_all(&std::fs::read(data(FR1_EST)).expect("est"))
        .expect("write");
    zip.add_directory("results/empty/", opts).expect("dir");
    let bytes = zip.finish().expect("zip").into_inner();
    let form = Multipart::default()
        .text("method", "zipped")
        .file("file", "results.zip", &bytes);
    let r = app
        .multipart(
            &format!("/api/v1/tracks/{track}/submissions"),
            Some(&token),
            form,
            &[],
        )
        .await;
    assert_eq!(r.status, StatusCode::ACCEPTED, "{}", r.text());
    app.drain().await;
    let id = r.id();
    let v = app.submission(&id, &token).await;
    assert_eq!(
        (v["status"].as_str(), v["complete"].as_bool()),
        (Some("done"), Some(false))
    );
    assert_eq!(v["sequences"]["fr2"]["status"], "missing");
    let lb = app.get("/api/v1/tracks/t/leaderboard", None).await.json();
    assert_eq!(lb["rows"][0]["sequences"]["fr2"], serde_json::Value::Null);
    let bad_zip =
        Multipart::default().file("file", "broken.zip", b"PK\x03\x04 definitely not a zip");
    let r = app
        .multipart(
            &format!("/api/v1/tracks/{track}/submissions"),
            Some(&token),
            bad_zip,
            &[],
        )
        .await;
    assert!(
        r.error().1.contains("broken.zip: not a valid zip file"),
        "{}",
        r.text()
    );
    // A zip of what a Mac adds beside the files, without the files: named, with what it held.
    let empty_zip = zip_with(
        &[("__MACOSX/._fr1.txt", b"x"), (".DS_Store", b"x")],
        zip::CompressionMethod::Stored,
    );
    let r = app
        .multipart(
            &format!("/api/v1/tracks/{track}/submissions"),
            Some(&token),
            Multipart::default().file("file", "results.zip", &empty_zip),
            &[],
        )
        .await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY);
    let message = r.error().1;
    assert!(
        message.contains(
            "results.zip: holds no trajectory file (it holds only __MACOSX/._fr1.txt, .DS_Store)"
        ),
        "{message}"
    );
}

#[tokio::test]
async fn limits_count_per_utc_day_and_failed_submissions_only_on_aggregate_tracks() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app
        .standard_track(&org, json!({"daily_limit": 1, "total_limit": 2}))
        .await;
    let (token, _) = app.team("alice", "Alpha").await;
    // A submission whose only sequence fails to evaluate ends `failed`.
    let far = "1000.0 0 0 0 0 0 0 1\n1001.0 1 0 0 0 0 0 1\n1002.0 2 1 0 0 0 0 1\n";
    let form = Multipart::default().file("file", "fr1.txt", far.as_bytes());
    let r = app
        .multipart(
            &format!("/api/v1/tracks/{track}/submissions"),
            Some(&token),
            form,
            &[],
        )
        .await;
    assert_eq!(r.status, StatusCode::ACCEPTED);
    let id = r.id();
    app.drain().await;
    let failed = app.submission(&id, &token).await;
    assert_eq!(failed["status"], "failed", "{failed}");
    let err = failed["sequences"]["fr1"]["error"].as_str().expect("error");
    assert!(
        err.contains("does not cover enough") && err.contains("1000 .. 1002"),
        "the message gives the estimate's span: {err}"
    );
    assert!(
        !err.contains("only 0"),
        "no matched count for a team: {err}"
    );
    let seen = app.submission(&id, &org).await;
    let detail = seen["sequences"]["fr1"]["error"].as_str().expect("error");
    assert!(
        detail.contains("only 0 poses matched")
            && detail.contains("the ground truth spans 1305031"),
        "organisers see the diagnosis, with the GT's span: {detail}"
    );
    assert!(
        !err.contains("ground truth spans") && !err.contains("1305031"),
        "on an aggregate track a team never sees the GT's span: {err}"
    );
    // On this `aggregate` track the failure used the day's one submission.
    let over = app.submit(&token, &track, &[("fr1", FR1_EST)], "one").await;
    assert_eq!(
        over.status,
        StatusCode::TOO_MANY_REQUESTS,
        "{}",
        over.text()
    );
    // Where the GT is public (`full`), failures are free.
    let r = app
        .json(
            "PATCH",
            &format!("/api/v1/tracks/{track}"),
            Some(&org),
            json!({"diagnostics": "full"}),
        )
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    let full = app.submission(&id, &token).await;
    let hint = full["sequences"]["fr1"]["error"].as_str().expect("error");
    assert!(
        hint.contains("1000 .. 1002") && hint.contains("the ground truth spans 1305031"),
        "on a full track the team sees both spans: {hint}"
    );
    assert_eq!(
        app.submit(&token, &track, &[("fr1", FR1_EST)], "one")
            .await
            .status,
        StatusCode::ACCEPTED
    );
    let over = app.submit(&token, &track, &[("fr1", FR1_EST)], "two").await;
    assert_eq!(over.status, StatusCode::TOO_MANY_REQUESTS);
    let retry: u64 = over.headers["retry-after"]
        .to_str()
        .expect("ascii")
        .parse()
        .expect("seconds");
    assert_eq!(
        retry,
        12 * 3600 + 1,
        "T0 is noon UTC: the next submission is possible at midnight"
    );
    app.clock.advance(12 * 3600 * 1000);
    assert_eq!(
        app.submit(&token, &track, &[("fr1", FR1_EST)], "next day")
            .await
            .status,
        StatusCode::ACCEPTED
    );
    app.clock.advance(24 * 3600 * 1000);
    let total = app
        .submit(&token, &track, &[("fr1", FR1_EST)], "third")
        .await;
    assert_eq!(total.status, StatusCode::TOO_MANY_REQUESTS);
    assert!(
        total.error().1.contains("all 2 submissions"),
        "{}",
        total.text()
    );
}

#[tokio::test]
async fn submissions_outside_the_window_are_a_409() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app
        .standard_track(
            &org,
            json!({"opens_at": "2026-03-02T00:00:00Z", "closes_at": "2026-03-03T00:00:00Z"}),
        )
        .await;
    let (token, _) = app.team("alice", "Alpha").await;
    let early = app
        .submit(&token, &track, &[("fr1", FR1_EST)], "early")
        .await;
    assert_eq!(early.status, StatusCode::CONFLICT);
    assert!(
        early
            .error()
            .1
            .contains("opens at 2026-03-02T00:00:00.000Z"),
        "{}",
        early.text()
    );
    app.clock.set(T0 + 24 * 3600 * 1000);
    assert_eq!(
        app.submit(&token, &track, &[("fr1", FR1_EST)], "in time")
            .await
            .status,
        StatusCode::ACCEPTED
    );
    app.clock.set(T0 + 48 * 3600 * 1000);
    assert_eq!(
        app.submit(&token, &track, &[("fr1", FR1_EST)], "late")
            .await
            .status,
        StatusCode::CONFLICT
    );
}

#[tokio::test]
async fn an_idempotency_key_returns_the_first_submission_again() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app.standard_track(&org, json!({})).await;
    let (token, _) = app.team("alice", "Alpha").await;
    let form = || {
        Multipart::default().file(
            "file",
            "fr1.txt",
            &std::fs::read(data(FR1_EST)).expect("est"),
        )
    };
    let path = format!("/api/v1/tracks/{track}/submissions");
    let a = app
        .multipart(
            &path,
            Some(&token),
            form(),
            &[("Idempotency-Key", "run-42")],
        )
        .await;
    let b = app
        .multipart(
            &path,
            Some(&token),
            form(),
            &[("Idempotency-Key", "run-42")],
        )
        .await;
    assert_eq!(
        (a.status, b.status),
        (StatusCode::ACCEPTED, StatusCode::ACCEPTED)
    );
    assert_eq!(a.json()["id"], b.json()["id"]);
    assert_eq!(app.count("submissions").await, 1);
}

#[tokio::test]
async fn another_team_s_submission_is_a_404_and_organisers_see_everything() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app.standard_track(&org, json!({})).await;
    let (alice, _) = app.team("alice", "Alpha").await;
    let (bob, _) = app.team("bob", "Beta").await;
    let id = app
        .submit(&alice, &track, &[("fr1", FR1_EST)], "a")
        .await
        .id();
    let path = format!("/api/v1/submissions/{id}");
    let theirs = app.get(&path, Some(&bob)).await;
    let missing = app
        .get("/api/v1/submissions/000000000000000000000000", Some(&bob))
        .await;
    assert_eq!(
        (theirs.status, missing.status),
        (StatusCode::NOT_FOUND, StatusCode::NOT_FOUND)
    );
    assert_eq!(
        theirs.body, missing.body,
        "another team's submission looks like no submission"
    );
    assert_eq!(app.get(&path, None).await.status, StatusCode::UNAUTHORIZED);
    assert_eq!(app.get(&path, Some(&org)).await.status, StatusCode::OK);
    assert_eq!(
        app.json("POST", &format!("{path}/cancel"), Some(&bob), json!({}))
            .await
            .status,
        StatusCode::NOT_FOUND
    );
    assert_eq!(
        app.get("/api/v1/submissions", Some(&bob)).await.json(),
        json!([])
    );
}

#[tokio::test]
async fn queued_submissions_can_be_cancelled_and_finished_ones_cannot() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app.standard_track(&org, json!({})).await;
    let (alice, _) = app.team("alice", "Alpha").await;
    let id = app
        .submit(&alice, &track, &[("fr1", FR1_EST)], "a")
        .await
        .id();
    let r = app
        .json(
            "POST",
            &format!("/api/v1/submissions/{id}/cancel"),
            Some(&alice),
            json!({}),
        )
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    assert_eq!(app.drain().await, 0, "a cancelled job is not evaluated");
    let r = app
        .json(
            "POST",
            &format!("/api/v1/submissions/{id}/cancel"),
            Some(&alice),
            json!({}),
        )
        .await;
    assert_eq!(r.status, StatusCode::CONFLICT);
    assert_eq!(app.submission(&id, &alice).await["status"], "cancelled");
}

#[tokio::test]
async fn organisers_hide_and_mark_baselines_and_the_leaderboard_follows() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app.standard_track(&org, json!({})).await;
    let (alice, _) = app.team("alice", "Alpha").await;
    let (bob, _) = app.team("bob", "Beta").await;
    let a = app
        .submit(
            &alice,
            &track,
            &[("fr1", FR1_EST), ("fr2", FR2_EST)],
            "full",
        )
        .await
        .id();
    app.submit(&bob, &track, &[("fr1", FR1_EST)], "half").await;
    app.drain().await;
    let lb = app.get("/api/v1/tracks/t/leaderboard", None).await.json();
    let teams: Vec<_> = lb["rows"]
        .as_array()
        .expect("rows")
        .iter()
        .map(|r| {
            (
                r["team"].as_str().unwrap_or("").to_owned(),
                r["complete"].as_bool(),
            )
        })
        .collect();
    assert_eq!(
        teams,
        vec![
            ("Alpha".to_owned(), Some(true)),
            ("Beta".to_owned(), Some(false))
        ]
    );
    let member = app
        .json(
            "PATCH",
            &format!("/api/v1/submissions/{a}"),
            Some(&alice),
            json!({"hidden": true}),
        )
        .await;
    assert_eq!(member.status, StatusCode::FORBIDDEN);
    let r = app
        .json(
            "PATCH",
            &format!("/api/v1/submissions/{a}"),
            Some(&org),
            json!({"baseline": true}),
        )
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    assert_eq!(
        app.get("/api/v1/tracks/t/leaderboard", None).await.json()["rows"][0]["baseline"],
        true
    );
    app.json(
        "PATCH",
        &format!("/api/v1/submissions/{a}"),
        Some(&org),
        json!({"hidden": true}),
    )
    .await;
    let lb = app.get("/api/v1/tracks/t/leaderboard", None).await.json();
    assert_eq!(lb["rows"].as_array().map(Vec::len), Some(1));
    assert_eq!(lb["rows"][0]["team"], "Beta");
    let csv = app
        .get("/api/v1/tracks/t/leaderboard?format=csv", None)
        .await;
    assert!(
        csv.text()
            .starts_with("rank,ate_rank,robustness_rank,team,method,complete"),
        "{}",
        csv.text()
    );
    assert_eq!(csv.text().lines().count(), 2);
    let tex = app
        .get("/api/v1/tracks/t/leaderboard?format=latex", None)
        .await
        .text();
    assert!(
        tex.contains("\\begin{tabular}") && tex.contains("half* (Beta)"),
        "{tex}"
    );
    assert_eq!(
        app.get("/api/v1/tracks/t/leaderboard?format=pdf", None)
            .await
            .status,
        StatusCode::BAD_REQUEST
    );
    let queue = app.get("/api/v1/queue", Some(&org)).await.json();
    assert_eq!(queue["counts"]["done"], 2);
    assert_eq!(
        app.get("/api/v1/queue", Some(&alice)).await.status,
        StatusCode::FORBIDDEN
    );
}

#[tokio::test]
async fn rescoring_applies_new_track_parameters() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app.standard_track(&org, json!({})).await;
    let (alice, _) = app.team("alice", "Alpha").await;
    let id = app
        .submit(&alice, &track, &[("fr2", FR2_EST)], "a")
        .await
        .id();
    app.drain().await;
    let before = app.submission(&id, &org).await["sequences"]["fr2"]["ate"].as_f64();
    app.json(
        "PATCH",
        "/api/v1/tracks/t",
        Some(&org),
        json!({"align": "none"}),
    )
    .await;
    let r = app
        .json("POST", "/api/v1/tracks/t/rescore", Some(&org), json!({}))
        .await;
    assert_eq!(
        (r.status, r.json()["queued"].as_u64()),
        (StatusCode::ACCEPTED, Some(1))
    );
    assert_eq!(app.submission(&id, &alice).await["status"], "queued");
    app.drain().await;
    let after = app.submission(&id, &org).await;
    // evo_ape tum fr2_desk_groundtruth.txt fr2_desk_ORB.txt (no alignment): rmse 3.173994
    assert!(
        (after["sequences"]["fr2"]["ate"].as_f64().expect("ate") - 3.173994).abs() < 1e-6,
        "{after}"
    );
    assert_ne!(before, after["sequences"]["fr2"]["ate"].as_f64());
    assert_eq!(
        after["sequences"]["fr2"]["report"]["alignment"]["mode"],
        "none"
    );
    assert_eq!(
        app.json("POST", "/api/v1/tracks/t/rescore", Some(&alice), json!({}))
            .await
            .status,
        StatusCode::FORBIDDEN
    );
}

#[tokio::test]
async fn rescoring_keeps_the_earlier_result_in_a_history_that_only_organisers_see() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app.standard_track(&org, json!({})).await;
    let (alice, _) = app.team("alice", "Alpha").await;
    let id = app
        .submit(&alice, &track, &[("fr2", FR2_EST)], "a")
        .await
        .id();
    app.drain().await;
    let first = app.submission(&id, &org).await["sequences"]["fr2"]["ate"].as_f64();
    app.clock.advance(60_000);
    app.json(
        "PATCH",
        "/api/v1/tracks/t",
        Some(&org),
        json!({"align": "none"}),
    )
    .await;
    app.json("POST", "/api/v1/tracks/t/rescore", Some(&org), json!({}))
        .await;
    app.drain().await;

    let v = app.submission(&id, &org).await;
    let history = v["history"].as_array().expect("organisers get the history");
    assert_eq!(history.len(), 2, "{v}");
    assert_eq!(history[0]["current"], true);
    assert_eq!(history[1]["current"], false);
    assert_eq!(history[0]["params"]["align"], "none");
    assert_eq!(history[1]["params"]["align"], "se3");
    assert_eq!(
        history[0]["sequences"]["fr2"]["ate"], v["sequences"]["fr2"]["ate"],
        "the current result is the newest scoring"
    );
    assert_eq!(history[1]["sequences"]["fr2"]["ate"].as_f64(), first);
    assert_ne!(history[0]["scored_at"], history[1]["scored_at"]);
    assert!(history[1]["evaluator_version"].is_string());
    assert_eq!(app.count("results").await, 2, "nothing was deleted");

    let team_view = app.submission(&id, &alice).await;
    assert!(team_view.get("history").is_none(), "{team_view}");
    let page = |cookie: String| {
        let (app, id) = (&app, &id);
        async move {
            app.get_with_cookie(&format!("/submissions/{id}"), &cookie)
                .await
                .text()
        }
    };
    let org_page = page(app.login_cookie("org", "organiser-password").await).await;
    assert!(
        org_page.contains(r#"id="history""#),
        "organisers see the history"
    );
    assert!(org_page.contains("align none") && org_page.contains("align se3"));
    let team_page = page(app.login_cookie("alice", "a-long-password").await).await;
    assert!(!team_page.contains(r#"id="history""#), "teams do not");
    // The leaderboard ranks the current (newest) result only.
    let lb = app.get("/api/v1/tracks/t/leaderboard", None).await.json();
    assert_eq!(lb["rows"].as_array().map(Vec::len), Some(1));
    let shown = lb["rows"][0]["sequences"]["fr2"]["ate"]
        .as_f64()
        .expect("ate");
    let current = v["sequences"]["fr2"]["ate"].as_f64().expect("ate");
    assert!((shown - current).abs() < 5e-4, "{shown} vs {current}");
}

// ---- the queue, with an injected clock ----

#[tokio::test]
async fn an_expired_lease_is_claimed_again_and_the_stale_completion_is_refused() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app.standard_track(&org, json!({})).await;
    let (alice, _) = app.team("alice", "Alpha").await;
    app.submit(&alice, &track, &[("fr1", FR1_EST)], "a").await;
    let (a, b) = (
        app.worker(),
        slamboard_server::queue::Worker::new(app.state.clone(), "other"),
    );
    let first = a.claim().await.expect("claim").expect("a job");
    assert!(
        b.claim().await.expect("claim").is_none(),
        "a leased job is not handed out twice"
    );
    app.clock.advance(29_000);
    assert!(
        b.claim().await.expect("claim").is_none(),
        "the lease (30 s) has not expired yet"
    );
    app.clock.advance(2_000);
    let second = b
        .claim()
        .await
        .expect("claim")
        .expect("the expired job again");
    assert_eq!(second.submission_id, first.submission_id);
    assert!(second.lease_token > first.lease_token);
    assert_eq!(second.attempts, 2);
    let outcome = a.evaluate(&first).await.expect("evaluates");
    match a.complete(&first, &outcome).await {
        Err(QueueError::StaleLease(id)) => assert_eq!(id, first.submission_id),
        other => panic!("a stale completion must be refused, got {other:?}"),
    }
    let outcome = b.evaluate(&second).await.expect("evaluates");
    b.complete(&second, &outcome)
        .await
        .expect("the current claim completes");
    assert_eq!(app.count("results").await, 1, "exactly one result");
}

#[tokio::test]
async fn a_job_whose_worker_keeps_dying_fails_after_three_attempts() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app.standard_track(&org, json!({})).await;
    let (alice, _) = app.team("alice", "Alpha").await;
    let id = app
        .submit(&alice, &track, &[("fr1", FR1_EST)], "a")
        .await
        .id();
    let w = app.worker();
    for attempt in 1..=3 {
        let c = w.claim().await.expect("claim").expect("job");
        assert_eq!(c.attempts, attempt);
        app.clock.advance(31_000); // the worker "dies": no heartbeat, no completion
    }
    assert!(w.claim().await.expect("claim").is_none());
    let v = app.submission(&id, &alice).await;
    assert_eq!(v["status"], "failed");
    assert!(
        v["error"]
            .as_str()
            .is_some_and(|e| e.contains("3 attempts")),
        "{v}"
    );
}

#[tokio::test]
async fn a_panicking_evaluation_fails_that_job_and_the_worker_goes_on() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app.standard_track(&org, json!({})).await;
    let (alice, _) = app.team("alice", "Alpha").await;
    let bad = app
        .submit(&alice, &track, &[("fr1", FR1_EST)], "crashes")
        .await
        .id();
    let good = app
        .submit(&alice, &track, &[("fr1", FR1_EST)], "fine")
        .await
        .id();
    let target = bad.clone();
    let w = app.worker().with_hook(Arc::new(move |id: &str| {
        if id == target {
            panic!("injected evaluator panic");
        }
    }));
    assert_eq!(
        w.process_next().await.expect("queue").as_deref(),
        Some(bad.as_str())
    );
    assert_eq!(
        w.process_next().await.expect("queue").as_deref(),
        Some(good.as_str())
    );
    let v = app
        .get(&format!("/api/v1/submissions/{bad}"), Some(&alice))
        .await
        .json();
    assert_eq!(v["status"], "failed");
    assert!(
        v["error"].as_str().is_some_and(|e| e.contains("crashed")),
        "{v}"
    );
    assert_eq!(
        app.get(&format!("/api/v1/submissions/{good}"), Some(&alice))
            .await
            .json()["status"],
        "done"
    );
}

#[tokio::test]
async fn an_evaluation_over_its_time_limit_fails_with_a_message() {
    let app = TestApp::with_config(|c| c.job_timeout_s = 1).await;
    let org = app.organiser().await;
    let track = app.standard_track(&org, json!({})).await;
    let (alice, _) = app.team("alice", "Alpha").await;
    let id = app
        .submit(&alice, &track, &[("fr1", FR1_EST)], "slow")
        .await
        .id();
    let w = app.worker().with_hook(Arc::new(|_: &str| {
        std::thread::sleep(Duration::from_millis(1500))
    }));
    w.process_next().await.expect("queue");
    let v = app.submission(&id, &alice).await;
    assert_eq!(v["status"], "failed");
    assert!(
        v["error"]
            .as_str()
            .is_some_and(|e| e.contains("time limit of 1 s")),
        "{v}"
    );
}

#[tokio::test]
async fn shutdown_mid_job_gives_the_job_back_instead_of_leaving_it_running() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app.standard_track(&org, json!({})).await;
    let (alice, _) = app.team("alice", "Alpha").await;
    let id = app
        .submit(&alice, &track, &[("fr1", FR1_EST)], "a")
        .await
        .id();
    let w = app.worker().with_hook(Arc::new(|_: &str| {
        std::thread::sleep(Duration::from_millis(300))
    }));
    let cancel = CancellationToken::new();
    let stop = cancel.clone();
    tokio::spawn(async move {
        tokio::time::sleep(Duration::from_millis(50)).await;
        stop.cancel();
    });
    assert_eq!(w.process_next_until(&cancel).await.expect("queue"), None);
    let running = app
        .scalar("SELECT COUNT(*) FROM jobs WHERE state = 'running'")
        .await;
    assert_eq!(running, 0);
    assert_eq!(app.submission(&id, &alice).await["status"], "queued");
    // Given back without using up an attempt; a later worker finishes it.
    let c = app.worker().claim().await.expect("claim").expect("job");
    assert_eq!(c.attempts, 1);
    let outcome = app.worker().evaluate(&c).await.expect("evaluates");
    assert!(matches!(outcome, Outcome::Scored(_)));
}

#[tokio::test]
async fn a_worker_stopping_after_its_lease_passed_to_another_leaves_that_worker_s_job_alone() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app.standard_track(&org, json!({})).await;
    let (alice, _) = app.team("alice", "Alpha").await;
    let id = app
        .submit(&alice, &track, &[("fr1", FR1_EST)], "a")
        .await
        .id();
    // Worker A claims the job and is slow; its lease expires and B claims the job.
    let slow = app.worker().with_hook(Arc::new(|_: &str| {
        std::thread::sleep(Duration::from_millis(400))
    }));
    let cancel = CancellationToken::new();
    let a = {
        let (slow, cancel) = (slow.clone(), cancel.clone());
        tokio::spawn(async move { slow.process_next_until(&cancel).await })
    };
    tokio::time::sleep(Duration::from_millis(100)).await;
    app.clock.advance(31_000);
    let b = slamboard_server::queue::Worker::new(app.state.clone(), "b");
    let second = b
        .claim()
        .await
        .expect("claim")
        .expect("the expired job, for B");
    assert_eq!(second.attempts, 2);
    // A is stopped now (shutdown): it no longer holds the job, so it must give nothing back.
    cancel.cancel();
    assert_eq!(a.await.expect("joins").expect("queue"), None);
    assert_eq!(
        app.submission(&id, &alice).await["status"],
        "running",
        "the submission is still B's running job"
    );
    let state = app
        .text(&format!(
            "SELECT state FROM jobs WHERE submission_id = '{id}'"
        ))
        .await;
    let token = app
        .scalar(&format!(
            "SELECT lease_token FROM jobs WHERE submission_id = '{id}'"
        ))
        .await;
    assert_eq!((state.as_str(), token), ("running", second.lease_token));
    let outcome = b.evaluate(&second).await.expect("evaluates");
    b.complete(&second, &outcome).await.expect("B completes");
    assert_eq!(app.submission(&id, &alice).await["status"], "done");
}

#[tokio::test]
async fn a_stored_value_outside_its_closed_set_is_an_error_not_a_default() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    app.standard_track(&org, json!({})).await;
    // `gt_format` has no CHECK in the schema; a damaged value must not read as `auto`.
    app.exec("UPDATE sequences SET gt_format = 'tumm'").await;
    let track = slamboard_server::db::tracks::by_slug(&app.state.db, "t")
        .await
        .expect("query")
        .expect("track");
    let read = slamboard_server::db::sequences::of_track(&app.state.db, track.id).await;
    let err = read.expect_err("an unknown format is a decoding error");
    assert!(
        err.to_string().contains("gt_format"),
        "names the column: {err}"
    );
}

#[tokio::test]
async fn an_unknown_track_setting_is_refused_with_the_allowed_values() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    app.standard_track(&org, json!({})).await;
    let r = app
        .json(
            "PATCH",
            "/api/v1/tracks/t",
            Some(&org),
            json!({"primary_metric": "rpe"}),
        )
        .await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY);
    let (_, message) = r.error();
    for allowed in ["ate", "r_p", "r_r"] {
        assert!(message.contains(allowed), "{message}");
    }
    let r = app
        .json(
            "PATCH",
            "/api/v1/tracks/t",
            Some(&org),
            json!({"align": "se4"}),
        )
        .await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.text());
}

// ---- OpenAPI and metrics ----

#[tokio::test]
async fn every_route_is_in_the_openapi_document_and_every_documented_route_exists() {
    let app = TestApp::new().await;
    let doc = app.get("/api/openapi.json", None).await.json();
    assert_eq!(doc["openapi"], "3.1.0");
    // Each schema name is one type's: two types of one name would leave one of them out.
    assert_eq!(
        slamboard_server::routes::schema_name_clashes(),
        Vec::<String>::new()
    );
    // The closed sets are listed as the API sends them (`queued`), never as Rust names.
    assert_eq!(
        doc["components"]["schemas"]["SubmissionStatus"]["enum"],
        json!(["queued", "running", "done", "failed", "cancelled"]),
        "{}",
        doc["components"]["schemas"]["SubmissionStatus"]
    );
    fn enums<'a>(v: &'a Value, out: &mut Vec<&'a Value>) {
        match v {
            Value::Object(m) => {
                if let Some(e) = m.get("enum") {
                    out.push(e);
                }
                m.values().for_each(|x| enums(x, out));
            }
            Value::Array(a) => a.iter().for_each(|x| enums(x, out)),
            _ => {}
        }
    }
    let mut found = Vec::new();
    enums(&doc, &mut found);
    assert!(found.len() >= 10, "{} enums", found.len());
    for e in found {
        for value in e.as_array().expect("an enum's values") {
            let text = value.as_str().unwrap_or_default();
            assert!(
                !text.starts_with(|c: char| c.is_ascii_uppercase()),
                "a Rust variant name in the document: {e}"
            );
        }
    }
    // Every query parameter a handler reads is documented, and every reference resolves.
    let query = |path: &str| -> Vec<String> {
        doc["paths"][path]["get"]["parameters"]
            .as_array()
            .expect("parameters")
            .iter()
            .filter(|p| p["in"] == "query")
            .map(|p| p["name"].as_str().expect("name").to_owned())
            .collect()
    };
    for (path, names) in [
        (
            "/api/v1/tracks/{track}/leaderboard",
            vec!["format", "phase", "rank_ub"],
        ),
        (
            "/api/v1/tracks/{track}/compare",
            vec!["entries", "format", "phase"],
        ),
        (
            "/api/v1/tracks/{track}/submissions",
            vec!["q", "status", "page"],
        ),
        ("/api/v1/queue", vec!["state", "track"]),
        ("/api/v1/announcements", vec!["track"]),
        ("/api/v1/users", vec!["q", "after"]),
        ("/api/v1/teams", vec!["q", "after"]),
        ("/api/v1/audit", vec!["track", "before", "limit"]),
    ] {
        assert_eq!(query(path), names, "{path}");
    }
    let text = doc.to_string();
    for r in text.split("#/components/schemas/").skip(1) {
        let name: String = r
            .chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
            .collect();
        assert!(
            doc["components"]["schemas"].get(&name).is_some(),
            "a $ref to {name} resolves"
        );
    }
    let catalog = slamboard_server::routes::catalog();
    let documented: usize = doc["paths"]
        .as_object()
        .expect("paths")
        .values()
        .map(|ops| ops.as_object().map_or(0, |o| o.len()))
        .sum();
    assert_eq!(
        documented,
        catalog.len(),
        "one operation per route of the router"
    );
    let schemas = doc["components"]["schemas"]
        .as_object()
        .expect("components.schemas");
    // Every `$ref` names a schema of the document, and no schema is an empty shell.
    let resolves = |v: &serde_json::Value| -> bool {
        let text = v.to_string();
        text.split("\"#/components/schemas/").skip(1).all(|rest| {
            rest.split('"')
                .next()
                .is_some_and(|name| schemas.contains_key(name))
        })
    };
    for (name, schema) in schemas {
        assert!(
            schema.get("properties").is_some()
                || schema.get("enum").is_some()
                || schema.get("oneOf").is_some()
                || schema.get("allOf").is_some(),
            "schema {name} describes its fields: {schema}"
        );
    }
    assert!(resolves(&doc["components"]), "every nested $ref resolves");
    for (route, _) in &catalog {
        let op = &doc["paths"][route.path][route.method.to_lowercase()];
        assert!(
            op["summary"].is_string(),
            "{} {} is documented",
            route.method,
            route.path
        );
        let content = &op["responses"][route.status.to_string()]["content"];
        if let Some(file) = route
            .also
            .iter()
            .find(|t| slamboard_server::routes::is_file(t))
        {
            assert_eq!(
                content[*file]["schema"]["format"], "binary",
                "{} {} is a file",
                route.method, route.path
            );
        } else {
            let ok = &content["application/json"]["schema"];
            assert!(
                ok.get("$ref").is_some()
                    || ok.get("items").is_some()
                    || route.path == "/api/openapi.json",
                "{} {} has a response schema: {ok}",
                route.method,
                route.path
            );
            assert!(resolves(ok), "{} {}: {ok}", route.method, route.path);
        }
        let takes_body = !matches!(route.body, slamboard_server::routes::BodyKind::None);
        let request = &op["requestBody"]["content"];
        if takes_body {
            let schema = request
                .as_object()
                .and_then(|c| c.values().next())
                .map(|m| &m["schema"]);
            assert!(
                schema.is_some_and(|s| s.get("$ref").is_some() && resolves(s)),
                "{} {} has a request schema: {request}",
                route.method,
                route.path
            );
        } else {
            assert!(
                request.is_null(),
                "{} {} takes no body",
                route.method,
                route.path
            );
        }
        let path = route.path.replace("{track}", "nope").replace("{id}", "0");
        let req = axum::http::Request::builder()
            .method(route.method)
            .uri(&path)
            .body(axum::body::Body::empty())
            .expect("request");
        let r = app.send(req).await;
        assert_ne!(
            r.status,
            StatusCode::METHOD_NOT_ALLOWED,
            "{} {path} is routed",
            route.method
        );
        let fallback = r.status == StatusCode::NOT_FOUND && r.text().contains("no such route");
        assert!(
            !fallback,
            "{} {path} reaches a handler, not the fallback",
            route.method
        );
    }
    let viewer = app.get("/api/docs", None).await;
    assert_eq!(viewer.status, StatusCode::OK);
    let docs_js = slamboard_server::pages::asset_url("docs.js");
    assert!(
        docs_js.starts_with("/static/docs.") && docs_js.ends_with(".js") && docs_js.len() == 26,
        "a content-hashed name: {docs_js}"
    );
    assert!(viewer.text().contains(&docs_js));
    let hashed = app.get(&docs_js, None).await;
    assert_eq!(hashed.status, StatusCode::OK);
    assert_eq!(
        hashed.headers["cache-control"],
        "public, max-age=31536000, immutable"
    );
    let plain = app.get("/static/docs.js", None).await;
    assert_eq!(plain.status, StatusCode::OK);
    assert_eq!(plain.headers["cache-control"], "public, max-age=3600");
    assert_eq!(plain.text(), hashed.text());
}

/// Parses Prometheus text: every sample line is `name{labels} value`; returns them.
fn samples(text: &str) -> Vec<(String, f64)> {
    text.lines()
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .map(|l| {
            let (name, value) = l
                .rsplit_once(' ')
                .unwrap_or_else(|| panic!("sample line: {l}"));
            let metric = name.split('{').next().unwrap_or_default();
            assert!(
                metric.starts_with("slamboard_")
                    && metric
                        .bytes()
                        .all(|b| b.is_ascii_alphanumeric() || b == b'_'),
                "metric name: {l}"
            );
            if let Some(labels) = name.strip_prefix(metric) {
                assert!(
                    labels.is_empty() || (labels.starts_with('{') && labels.ends_with('}')),
                    "labels: {l}"
                );
            }
            (
                name.to_owned(),
                value
                    .parse::<f64>()
                    .unwrap_or_else(|_| panic!("value: {l}")),
            )
        })
        .collect()
}

fn sample(all: &[(String, f64)], name: &str) -> f64 {
    all.iter().find(|(n, _)| n == name).map_or(0.0, |(_, v)| *v)
}

#[tokio::test]
async fn metrics_are_prometheus_text_and_move_when_a_submission_is_evaluated() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app.standard_track(&org, json!({})).await;
    let (token, _) = app.team("alice", "Alpha").await;
    let before = samples(&app.get("/metrics", None).await.text());
    assert_eq!(
        sample(&before, "slamboard_evaluation_duration_seconds_count"),
        0.0
    );
    app.submit(&token, &track, &[("fr1", FR1_EST)], "a").await;
    let queued = samples(&app.get("/metrics", None).await.text());
    assert_eq!(
        sample(&queued, "slamboard_queue_jobs{state=\"queued\"}"),
        1.0
    );
    app.drain().await;
    let after = samples(&app.get("/metrics", None).await.text());
    assert_eq!(
        sample(&after, "slamboard_evaluation_duration_seconds_count"),
        1.0
    );
    assert_eq!(
        sample(&after, "slamboard_queue_jobs{state=\"finished\"}"),
        1.0
    );
    assert!(
        !after
            .iter()
            .any(|(name, _)| name.contains("state=\"failed\"")),
        "failed jobs are not counted apart"
    );
    assert_eq!(
        sample(&after, "slamboard_queue_jobs{state=\"queued\"}"),
        0.0
    );
    assert_eq!(
        sample(
            &after,
            "slamboard_http_requests_total{route=\"/api/v1/tracks/{track}/submissions\",method=\"POST\",status=\"202\"}"
        ),
        1.0
    );
    assert!(
        sample(
            &after,
            "slamboard_http_request_duration_seconds_count{route=\"/api/v1/tokens\"}"
        ) >= 2.0
    );
}

/// What an operator watching `/metrics` sees of the traffic no route takes (scanners'
/// 404s) and of requests refused before the app reads them, and which build answers.
#[tokio::test]
async fn metrics_count_requests_no_route_took_and_requests_refused_before_the_app_and_name_the_build()
 {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let app = TestApp::new().await;
    for path in ["/nope", "/wp-login.php", "/api/v1/nope"] {
        assert_eq!(
            app.get(path, None).await.status,
            StatusCode::NOT_FOUND,
            "{path}"
        );
    }
    // A request line hyper cannot read, over a real socket: 400 before the app.
    let served = app.serve_tcp().await;
    let mut conn = tokio::net::TcpStream::connect(served.addr)
        .await
        .expect("connect");
    conn.write_all(b"GET /a b c HTTP/1.1\r\nHost: x\r\n\r\n")
        .await
        .expect("write");
    let mut answer = Vec::new();
    let _ = tokio::time::timeout(
        std::time::Duration::from_secs(5),
        conn.read_to_end(&mut answer),
    )
    .await;
    let answer = String::from_utf8_lossy(&answer);
    assert!(answer.starts_with("HTTP/1.1 400"), "{answer}");
    let m = samples(&app.get("/metrics", None).await.text());
    assert_eq!(
        sample(
            &m,
            r#"slamboard_http_requests_total{route="unmatched",method="GET",status="404"}"#
        ),
        3.0,
        "the paths are not labels: {m:?}"
    );
    assert!(
        !m.iter().any(|(n, _)| n.contains("wp-login")),
        "no label holds a path no route took"
    );
    assert_eq!(
        sample(
            &m,
            r#"slamboard_http_connections_closed_total{reason="bad_request"}"#
        ),
        1.0,
        "{m:?}"
    );
    let build = format!(
        r#"slamboard_build_info{{version="{}",commit="{}"}}"#,
        env!("CARGO_PKG_VERSION"),
        slamboard_server::metrics::COMMIT
    );
    assert_eq!(sample(&m, &build), 1.0, "{m:?}");
    assert_ne!(
        slamboard_server::metrics::COMMIT,
        "",
        "a commit or 'unknown'"
    );
}

/// SPEC 3.9 on a served table: every row has its rank bounds, the track's level turns them
/// off, and a level outside 0 to 0.5 is refused. (Two sequences: nothing can be significant,
/// so every bound is 1; the p-values themselves are the significance module's tests.)
#[tokio::test]
async fn leaderboard_rows_carry_rank_bounds_that_the_track_s_level_turns_off() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app.standard_track(&org, json!({})).await;
    let (a, _) = app.team("alice", "Alpha").await;
    let (b, _) = app.team("bob", "Beta").await;
    app.submit(&a, &track, &[("fr1", FR1_EST), ("fr2", FR2_EST)], "a")
        .await;
    app.submit(&b, &track, &[("fr1", FR1_EST)], "b").await;
    app.drain().await;
    let t = app
        .get(&format!("/api/v1/tracks/{track}"), None)
        .await
        .json();
    assert_eq!(t["significance_alpha"], 0.05, "{t}");
    let lb = app
        .get(&format!("/api/v1/tracks/{track}/leaderboard"), None)
        .await
        .json();
    for row in lb["rows"].as_array().expect("rows") {
        assert_eq!(row["ate_rank_ub"], 1, "{row}");
        assert_eq!(row["robustness_rank_ub"], 1, "{row}");
    }
    let page = app.get(&format!("/tracks/{track}"), None).await.text();
    assert!(
        page.contains("UB&nbsp;1") && page.contains("/evaluation#rank-significance"),
        "{page}"
    );
    let r = app
        .json(
            "PATCH",
            &format!("/api/v1/tracks/{track}"),
            Some(&org),
            json!({"significance_alpha": 0.7}),
        )
        .await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.text());
    assert!(
        r.text()
            .contains("significance_alpha must be 0 (off) to 0.5"),
        "{}",
        r.text()
    );
    let r = app
        .json(
            "PATCH",
            &format!("/api/v1/tracks/{track}"),
            Some(&org),
            json!({"significance_alpha": 0.0}),
        )
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    let lb = app
        .get(&format!("/api/v1/tracks/{track}/leaderboard"), None)
        .await
        .json();
    assert_eq!(lb["rows"][0]["ate_rank_ub"], Value::Null, "{lb}");
    let csv = app
        .get(
            &format!("/api/v1/tracks/{track}/leaderboard?format=csv"),
            None,
        )
        .await
        .text();
    assert!(
        csv.lines().nth(1).is_some_and(|l| l.ends_with(",,")),
        "{csv}"
    );
    let page = app.get(&format!("/tracks/{track}"), None).await.text();
    assert!(!page.contains("rank-ub-note"), "no bounds, no note");
}

#[tokio::test]
async fn tokens_are_listed_without_secrets_and_revoked_tokens_stop_working() {
    let app = TestApp::new().await;
    let (token, _) = app.team("alice", "Alpha").await;
    let second = app.token("alice", "a-long-password").await;
    let list = app.get("/api/v1/tokens", Some(&token)).await;
    assert_eq!(list.json().as_array().map(Vec::len), Some(2));
    assert!(
        !list.text().contains(&token[4..]),
        "secrets are never shown again"
    );
    let id = list.json()[0]["id"].as_i64().expect("id");
    let (bob, _) = app.team("bob", "Beta").await;
    let theirs = app
        .json(
            "DELETE",
            &format!("/api/v1/tokens/{id}"),
            Some(&bob),
            json!({}),
        )
        .await;
    assert_eq!(
        theirs.status,
        StatusCode::NOT_FOUND,
        "another user's token is a 404"
    );
    let r = app
        .json(
            "DELETE",
            &format!("/api/v1/tokens/{id}"),
            Some(&token),
            json!({}),
        )
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    // Tokens are listed newest first: `second` was revoked.
    assert_eq!(
        app.get("/api/v1/team", Some(&second)).await.status,
        StatusCode::UNAUTHORIZED
    );
    assert_eq!(
        app.get("/api/v1/team", Some(&token)).await.status,
        StatusCode::OK
    );
}

#[tokio::test]
async fn full_diagnostics_tracks_show_the_trajectory_plot_and_aggregate_ones_do_not() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app
        .standard_track(&org, json!({"diagnostics": "full"}))
        .await;
    let (alice, _) = app.team("alice", "Alpha").await;
    let id = app
        .submit(&alice, &track, &[("fr1", FR1_EST)], "a")
        .await
        .id();
    app.drain().await;
    let cookie = app.login_cookie("alice", "a-long-password").await;
    let page = app
        .get_with_cookie(&format!("/submissions/{id}"), &cookie)
        .await
        .text();
    assert!(
        page.contains("id=\"trajectory-fr1\"") && page.contains("<polyline"),
        "a top-down plot on a full track"
    );
    let full = app.submission(&id, &alice).await;
    assert!(
        full["sequences"]["fr1"]["report"]["ate"]["rmse"].is_f64(),
        "participants get the report on full tracks"
    );
    app.json(
        "PATCH",
        "/api/v1/tracks/t",
        Some(&org),
        json!({"diagnostics": "aggregate"}),
    )
    .await;
    let page = app
        .get_with_cookie(&format!("/submissions/{id}"), &cookie)
        .await
        .text();
    assert!(
        !page.contains("trajectory-fr1"),
        "no GT plot on an aggregate track"
    );
    assert!(page.contains("id=\"f1-position\""), "the F1 curves stay");
    let listed = app.get("/api/v1/tokens", Some(&alice)).await.json();
    assert!(
        listed
            .as_array()
            .expect("tokens")
            .iter()
            .any(|t| t["last_used_at"].is_i64()),
        "a token's last use is recorded"
    );
}

// ---- races: these run on SQLite and on PostgreSQL (SLAMBOARD_TEST_ENGINE=postgres) ----

/// `n` queued submissions (rows written directly: the race is in the queue, not the upload).
async fn queued_jobs(app: &TestApp, n: usize) -> Vec<String> {
    let org = app.organiser().await;
    app.standard_track(&org, json!({})).await;
    app.team("alice", "Alpha").await;
    let mut ids = Vec::with_capacity(n);
    for i in 0..n {
        let id = format!("race{i:08}");
        app.exec(&format!(
            "INSERT INTO submissions (id, track_id, team_id, user_id, method, status, created_at) \
             VALUES ('{id}', (SELECT id FROM tracks WHERE slug = 't'), (SELECT id FROM teams WHERE name = 'Alpha'), \
             (SELECT id FROM users WHERE username = 'alice'), 'm', 'queued', {T0})"
        ))
        .await;
        app.exec(&format!(
            "INSERT INTO jobs (submission_id, state, attempts, enqueued_at) VALUES ('{id}', 'queued', 0, {})",
            T0 + i64::try_from(i).expect("small")
        ))
        .await;
        ids.push(id);
    }
    ids
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn eight_concurrent_claimers_on_500_jobs_claim_each_exactly_once() {
    let app = Arc::new(TestApp::new().await);
    let ids = queued_jobs(&app, 500).await;
    let mut claimers = Vec::new();
    for w in 0..8 {
        let worker = slamboard_server::queue::Worker::new(app.state.clone(), format!("w{w}"));
        claimers.push(tokio::spawn(async move {
            let mut got = Vec::new();
            loop {
                match worker.claim().await {
                    Ok(Some(c)) => got.push(c.submission_id),
                    Ok(None) => break,
                    // A busy database (a lock or serialization conflict): try again, as the
                    // worker loop does.
                    Err(QueueError::Api(e)) if e.public_message().contains("busy") => {}
                    Err(e) => panic!("claim: {e}"),
                }
            }
            got
        }));
    }
    let mut claimed = Vec::new();
    for c in claimers {
        claimed.extend(c.await.expect("claimer"));
    }
    let total = claimed.len();
    claimed.sort();
    claimed.dedup();
    assert_eq!(total, 500, "every job claimed once, none twice");
    assert_eq!(claimed, ids);
    assert_eq!(
        app.scalar("SELECT COUNT(*) FROM jobs WHERE state = 'running' AND attempts = 1")
            .await,
        500
    );
}

#[tokio::test]
async fn a_late_heartbeat_is_refused_and_a_completion_after_the_reaper_read_keeps_its_result() {
    let app = TestApp::with_config(|c| c.lease_s = 30).await;
    let ids = queued_jobs(&app, 1).await;
    let worker = app.worker();
    let claim = worker.claim().await.expect("claim").expect("a job");
    assert_eq!(claim.submission_id, ids[0]);
    // The worker stalls past its lease; the reaper reads the job as expired...
    app.clock.advance(31_000);
    let now = app.state.now();
    let mut tx = app.state.db.begin_queue().await.expect("begin");
    let expired = slamboard_server::db::lifecycle::expired(&mut tx, now)
        .await
        .expect("read");
    tx.commit().await.expect("commit");
    assert_eq!(expired.len(), 1);
    // ...a heartbeat now is refused: the lease has ended, even before another claim...
    assert!(
        !slamboard_server::db::jobs::heartbeat(&app.state.db, &claim, now, 30_000)
            .await
            .expect("heartbeat"),
        "a lease that has ended is not renewed"
    );
    // ...but the outcome it finished lands before the reaper writes, and is kept: the
    // reaper's write is conditional on the claim it read.
    let outcome = Outcome::Failed("stopped by the test".into());
    worker
        .complete(&claim, &outcome)
        .await
        .expect("the holder completes");
    let mut tx = app.state.db.begin_queue().await.expect("begin");
    let requeued = slamboard_server::db::lifecycle::requeue_expired(&mut tx, &expired[0], now)
        .await
        .expect("reap");
    tx.commit().await.expect("commit");
    assert!(!requeued, "a finished job is not reaped");
    assert_eq!(
        app.text(&format!(
            "SELECT state FROM jobs WHERE submission_id = '{}'",
            ids[0]
        ))
        .await,
        "failed"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_quota_of_one_holds_under_ten_concurrent_uploads() {
    let app = Arc::new(TestApp::new().await);
    let org = app.organiser().await;
    app.standard_track(&org, json!({"total_limit": 1})).await;
    let (token, _) = app.team("alice", "Alpha").await;
    let mut uploads = Vec::new();
    for i in 0..10 {
        let (app, token) = (Arc::clone(&app), token.clone());
        uploads.push(tokio::spawn(async move {
            app.submit(&token, "t", &[("fr1", FR1_EST)], &format!("m{i}"))
                .await
                .status
        }));
    }
    let mut statuses = Vec::new();
    for u in uploads {
        statuses.push(u.await.expect("upload"));
    }
    let accepted = statuses
        .iter()
        .filter(|s| **s == StatusCode::ACCEPTED)
        .count();
    assert_eq!(accepted, 1, "{statuses:?}");
    assert!(
        statuses.iter().all(|s| [
            StatusCode::ACCEPTED,
            StatusCode::TOO_MANY_REQUESTS,
            StatusCode::SERVICE_UNAVAILABLE
        ]
        .contains(s)),
        "refused as over the quota, or busy (try again): {statuses:?}"
    );
    assert_eq!(app.count("submissions").await, 1);
}

/// Every `table.column` of a database's schema (the engine's own catalogue); PostgreSQL's
/// `rowid` columns stand for SQLite's implicit rowid and are left out.
async fn columns(db: &slamboard_server::db::Db) -> Result<Vec<String>, sqlx::Error> {
    let mut cols: Vec<String> = slamboard_server::dual!(db, pg => sqlx::query_scalar(if pg {
        "SELECT table_name || '.' || column_name FROM information_schema.columns \
         WHERE table_schema = 'public' AND table_name <> '_sqlx_migrations' AND column_name <> 'rowid'"
    } else {
        "SELECT m.name || '.' || p.name FROM sqlite_master m, pragma_table_info(m.name) p \
         WHERE m.type = 'table' AND m.name NOT LIKE 'sqlite_%' AND m.name <> '_sqlx_migrations'"
    }), fetch_all)?;
    cols.sort();
    Ok(cols)
}

#[tokio::test]
async fn both_migration_folders_give_the_same_tables_and_columns() {
    let Some(url) =
        common::postgres_url_or_skip("both_migration_folders_give_the_same_tables_and_columns")
    else {
        return;
    };
    let versions = |dir: &str| {
        let mut v: Vec<String> =
            std::fs::read_dir(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(dir))
                .expect("migrations")
                .filter_map(|e| {
                    let name = e.ok()?.file_name().into_string().ok()?;
                    name.ends_with(".sql").then_some(name)
                })
                .collect();
        v.sort();
        v
    };
    assert_eq!(
        versions("../migrations"),
        versions("../migrations/postgres"),
        "the same versions (and names) in both folders"
    );
    let dir = tempfile::tempdir().expect("dir");
    let sqlite = slamboard_server::db::Db::open(
        &dir.path().join("s.db"),
        Duration::from_secs(5),
        Duration::from_secs(60),
    )
    .await
    .expect("sqlite");
    let pg = slamboard_server::db::Db::connect(&slamboard_server::db::Options {
        url: Some(common::fresh_database(&url).await),
        path: dir.path().join("unused.db"),
        busy_timeout: Duration::from_secs(5),
        lifetime: Duration::from_secs(60),
        max_connections: 2,
        migrate: true,
    })
    .await
    .expect("postgres");
    let (s, p) = (
        columns(&sqlite).await.expect("sqlite schema"),
        columns(&pg).await.expect("postgres schema"),
    );
    assert!(s.len() > 80, "{s:?}");
    assert_eq!(s, p);
    // sqlx 0.9's `migrate!` reads only the files of `migrations/`, not its `postgres/` folder.
    let applied = |db: slamboard_server::db::Db| async move {
        async fn n(db: &slamboard_server::db::Db) -> Result<i64, sqlx::Error> {
            slamboard_server::dual!(
                db,
                sqlx::query_scalar("SELECT COUNT(*) FROM _sqlx_migrations"),
                fetch_one
            )
        }
        n(&db).await.expect("migrations table")
    };
    let files = i64::try_from(versions("../migrations").len()).expect("few");
    assert_eq!(applied(sqlite).await, files);
    assert_eq!(applied(pg).await, files);
}

/// The database URL's TLS settings work as libpq's: in CI the PostgreSQL accepts only TLS
/// over TCP, and the server connects with `sslmode=verify-full` against the run's CA; the
/// same URL without TLS, or with a certificate check that cannot pass, is refused with a
/// message that says why.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn postgresql_is_reached_over_verified_tls_and_plain_text_is_refused() {
    let Some(pg) = common::postgres_url_or_skip("the PostgreSQL TLS test") else {
        return;
    };
    let url = common::fresh_database(&pg).await;
    if std::env::var_os("CI").is_some() {
        assert!(
            url.contains("sslmode=verify-full"),
            "CI's PostgreSQL is reached over verified TLS: {url}"
        );
    }
    let app = TestApp::with_config(|c| c.data.database_url.clone_from(&url)).await;
    let r = app.get("/readyz", None).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    let Some((plain, _)) = url.split_once('?') else {
        return;
    };
    let open = |u: String| async move {
        let config = slamboard_server::config::ServeConfig::for_data_dir(std::env::temp_dir());
        let mut options = config.db_options();
        options.url = Some(u);
        slamboard_server::db::Db::connect(&options).await
    };
    let refused = open(format!("{plain}?sslmode=disable"))
        .await
        .expect_err("plain text refused");
    assert!(
        refused.to_string().contains("no encryption") || refused.to_string().contains("pg_hba"),
        "{refused}"
    );
    // Certificates checked against other CAs (the system's, not the run's): refused.
    let system = "/etc/ssl/certs/ca-certificates.crt";
    if url.contains("sslrootcert=") && std::path::Path::new(system).exists() {
        let query = url.split_once('?').map_or("", |(_, q)| q);
        let others: Vec<String> = query
            .split('&')
            .map(|kv| {
                if kv.starts_with("sslrootcert=") {
                    format!("sslrootcert={system}")
                } else {
                    kv.to_owned()
                }
            })
            .collect();
        let untrusted = open(format!("{plain}?{}", others.join("&")))
            .await
            .expect_err("an unknown CA is refused");
        assert!(
            untrusted.to_string().to_lowercase().contains("certificate")
                || untrusted.to_string().contains("UnknownIssuer"),
            "{untrusted}"
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_waiting_worker_on_postgres_wakes_when_another_process_queues_a_job() {
    let Some(pg) = common::postgres_url_or_skip(
        "a_waiting_worker_on_postgres_wakes_when_another_process_queues_a_job",
    ) else {
        return;
    };
    // Two app states on one database: a worker in one, the upload in the other (as on two
    // machines).
    let url = common::fresh_database(&pg).await;
    let worker_side = TestApp::with_config(|c| c.data.database_url.clone_from(&url)).await;
    let upload_side = TestApp::with_config(|c| c.data.database_url.clone_from(&url)).await;
    let org = worker_side.organiser().await;
    worker_side.standard_track(&org, json!({})).await;
    let (token, _) = worker_side.team("alice", "Alpha").await;
    let cancel = CancellationToken::new();
    let running = tokio::spawn(worker_side.worker().run(cancel.clone()));
    // The worker finds nothing and waits: its next poll is 2 s away.
    tokio::time::sleep(Duration::from_millis(300)).await;
    let r = upload_side
        .submit(&token, "t", &[("fr1", FR1_EST)], "woken")
        .await;
    assert_eq!(r.status, StatusCode::ACCEPTED, "{}", r.text());
    let id = r.id();
    let sent = std::time::Instant::now();
    let claimed = loop {
        let status = worker_side.submission(&id, &token).await["status"].clone();
        if status != "queued" {
            break sent.elapsed();
        }
        assert!(
            sent.elapsed() < Duration::from_secs(5),
            "the job was never claimed"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    };
    assert!(
        claimed < Duration::from_millis(1200),
        "claimed {claimed:?} after the commit: woken by the notification, not the 2 s poll"
    );
    cancel.cancel();
    running.await.expect("worker stops");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn replicas_starting_together_on_postgres_migrate_and_seed_the_demo_once() {
    let Some(pg) = common::postgres_url_or_skip(
        "replicas_starting_together_on_postgres_migrate_and_seed_the_demo_once",
    ) else {
        return;
    };
    let url = common::fresh_database(&pg).await;
    // Both open (and migrate) the empty database at once, then both seed.
    let (a, b) = tokio::join!(
        TestApp::with_config(|c| c.data.database_url.clone_from(&url)),
        TestApp::with_config(|c| c.data.database_url.clone_from(&url)),
    );
    let (sa, sb) = tokio::join!(
        slamboard_server::demo::seed_once(&a.state, "http://a"),
        slamboard_server::demo::seed_once(&b.state, "http://b"),
    );
    sa.expect("replica a");
    sb.expect("replica b");
    assert_eq!(a.count("tracks").await, 3, "three demo tracks, once");
    assert_eq!(
        b.count("submissions").await,
        15,
        "five teams per track, once"
    );
    let files = std::fs::read_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../migrations"))
        .expect("migrations")
        .filter(|e| {
            e.as_ref()
                .is_ok_and(|e| e.path().extension().is_some_and(|x| x == "sql"))
        })
        .count();
    assert_eq!(
        a.count("_sqlx_migrations").await,
        i64::try_from(files).expect("count")
    );
}

#[tokio::test]
async fn the_copy_lists_every_column_of_the_schema() {
    let dir = tempfile::tempdir().expect("dir");
    let db = slamboard_server::db::Db::open(
        &dir.path().join("s.db"),
        Duration::from_secs(5),
        Duration::from_secs(60),
    )
    .await
    .expect("sqlite");
    let mut listed: Vec<String> = slamboard_server::db::copy::TABLES
        .iter()
        .flat_map(|t| {
            t.columns
                .iter()
                .map(move |(c, _)| format!("{}.{c}", t.name))
        })
        .chain(["submissions.scoring_id".to_owned()])
        .collect();
    listed.sort();
    assert_eq!(listed, columns(&db).await.expect("schema"));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn copy_db_moves_a_sqlite_challenge_to_postgres_with_its_rankings_history_and_logins() {
    let Some(pg) = common::postgres_url_or_skip(
        "copy_db_moves_a_sqlite_challenge_to_postgres_with_its_rankings_history_and_logins",
    ) else {
        return;
    };
    let src = TestApp::with_config(|c| c.data.database_url.clear()).await;
    assert_eq!(src.state.db.engine(), slamboard_server::db::Engine::Sqlite);
    let org = src.organiser().await;
    src.standard_track(&org, json!({})).await;
    let (alice, _) = src.team("alice", "Alpha").await;
    let id = src
        .submit(&alice, "t", &[("fr1", FR1_EST), ("fr2", FR2_EST)], "a")
        .await
        .id();
    let failing = src
        .multipart(
            "/api/v1/tracks/t/submissions",
            Some(&alice),
            Multipart::default().file(
                "file",
                "fr1.txt",
                b"1 0 0 0 0 0 0 1\n2 1 0 0 0 0 0 1\n3 1 1 0 0 0 0 1\n",
            ),
            &[],
        )
        .await
        .id();
    src.drain().await;
    let r = src
        .json("POST", "/api/v1/tracks/t/rescore", Some(&org), json!({}))
        .await;
    assert!(r.status.is_success(), "{}", r.text());
    src.drain().await;
    let board = src.get("/api/v1/tracks/t/leaderboard", None).await.text();
    let seen = src
        .get(&format!("/api/v1/submissions/{id}"), Some(&org))
        .await
        .text();
    let failed = src
        .get(&format!("/api/v1/submissions/{failing}"), Some(&org))
        .await
        .text();
    assert!(seen.contains("\"history\""), "{seen}");
    let url = common::fresh_database(&pg).await;
    let dst = TestApp::with_config(|c| c.data.database_url.clone_from(&url)).await;
    assert_eq!(
        dst.state.db.engine(),
        slamboard_server::db::Engine::Postgres
    );
    let copied = slamboard_server::db::copy::copy(&src.state.db, &dst.state.db)
        .await
        .expect("copies");
    assert!(
        copied.iter().any(|(t, n)| *t == "results" && *n >= 4),
        "{copied:?}"
    );
    assert_eq!(
        dst.get("/api/v1/tracks/t/leaderboard", None).await.text(),
        board
    );
    assert_eq!(
        dst.get(&format!("/api/v1/submissions/{id}"), Some(&org))
            .await
            .text(),
        seen,
        "results, history and flags as they were (the old API token works too)"
    );
    assert_eq!(
        dst.get(&format!("/api/v1/submissions/{failing}"), Some(&org))
            .await
            .text(),
        failed
    );
    let again = dst.token("alice", "a-long-password").await;
    assert!(!again.is_empty(), "logins carry over");
    // New rows get new ids after the copied ones.
    let r = dst
        .create_track(&org, json!({"slug": "t2", "name": "After the copy"}))
        .await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
    // A second copy into a database that has data is refused.
    let err = slamboard_server::db::copy::copy(&src.state.db, &dst.state.db)
        .await
        .expect_err("not empty");
    assert!(err.to_string().contains("not empty"), "{err}");
}

/// A connection to the test database of `app` (PostgreSQL), beside the app's pool.
async fn side_connection(app: &TestApp) -> sqlx::PgConnection {
    <sqlx::PgConnection as sqlx::Connection>::connect(&app.state.config.data.database_url)
        .await
        .expect("a second connection")
}

#[tokio::test]
async fn on_postgres_a_lock_held_elsewhere_and_killed_connections_give_503_then_recover() {
    let Some(pg) = common::postgres_url_or_skip(
        "on_postgres_a_lock_held_elsewhere_and_killed_connections_give_503_then_recover",
    ) else {
        return;
    };
    let url = common::fresh_database(&pg).await;
    let app = TestApp::with_config(|c| {
        c.data.database_url.clone_from(&url);
        c.data.busy_timeout_ms = 300;
    })
    .await;
    let body = json!({"username": "alice", "password": "a-long-password", "team": "Alpha"});
    // Another session holds the users table: the registration waits 300 ms (lock_timeout),
    // then is the same 503 as a busy SQLite.
    let mut other = side_connection(&app).await;
    sqlx::query("BEGIN")
        .execute(&mut other)
        .await
        .expect("begin");
    sqlx::query("LOCK TABLE users IN ACCESS EXCLUSIVE MODE")
        .execute(&mut other)
        .await
        .expect("lock");
    let r = app
        .json("POST", "/api/v1/register", None, body.clone())
        .await;
    assert_eq!(r.status, StatusCode::SERVICE_UNAVAILABLE, "{}", r.text());
    assert_eq!(r.error().1, "the database is busy; try again in a moment");
    assert_eq!(r.headers["retry-after"], "1");
    sqlx::query("ROLLBACK")
        .execute(&mut other)
        .await
        .expect("unlock");
    // The server's sessions are killed (a failover or a restart of PostgreSQL): requests get
    // 503s, never 500s, and the pool's new connections serve the next ones.
    sqlx::query(
        "SELECT pg_terminate_backend(pid) FROM pg_stat_activity \
         WHERE datname = current_database() AND pid <> pg_backend_pid()",
    )
    .execute(&mut other)
    .await
    .expect("terminate");
    let mut statuses = Vec::new();
    for _ in 0..3 {
        statuses.push(app.get("/api/v1/tracks", None).await.status);
    }
    assert!(
        statuses
            .iter()
            .all(|s| *s == StatusCode::OK || *s == StatusCode::SERVICE_UNAVAILABLE),
        "{statuses:?}"
    );
    let r = app.json("POST", "/api/v1/register", None, body).await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
}

// ---- every SQL text of server/src/db, prepared on both engines ----

/// The Rust string literal starting at `src[i]` (a `"`), unescaped, and the index after it.
fn literal_at(src: &str, i: usize) -> (String, usize) {
    let b = src.as_bytes();
    let (mut out, mut j) = (String::new(), i + 1);
    while b[j] != b'"' {
        if b[j] == b'\\' {
            match b[j + 1] {
                b'\n' => {
                    j += 2;
                    while b[j].is_ascii_whitespace() {
                        j += 1;
                    }
                    continue;
                }
                b'n' => out.push('\n'),
                other => out.push(other as char),
            }
            j += 2;
        } else {
            let c = src[j..].chars().next().expect("a char");
            out.push(c);
            j += c.len_utf8();
        }
    }
    (out, j + 1)
}

/// The text inside the brackets that open at `src[i]`, and the index after the closer.
fn bracketed(src: &str, i: usize) -> (&str, usize) {
    let b = src.as_bytes();
    let (mut depth, mut j) = (0, i);
    loop {
        match b[j] {
            b'"' => {
                j = literal_at(src, j).1;
                continue;
            }
            b'(' | b'{' | b'[' => depth += 1,
            b')' | b'}' | b']' => {
                depth -= 1;
                if depth == 0 {
                    return (&src[i + 1..j], j + 1);
                }
            }
            _ => {}
        }
        j += 1;
    }
}

/// Splits at top-level commas.
fn arguments(s: &str) -> Vec<&str> {
    let b = s.as_bytes();
    let (mut parts, mut start, mut depth, mut j) = (Vec::new(), 0, 0, 0);
    while j < b.len() {
        match b[j] {
            b'"' => {
                j = literal_at(s, j).1;
                continue;
            }
            b'(' | b'{' | b'[' => depth += 1,
            b')' | b'}' | b']' => depth -= 1,
            b',' if depth == 0 => {
                parts.push(s[start..j].trim());
                start = j + 1;
            }
            _ => {}
        }
        j += 1;
    }
    if !s[start..].trim().is_empty() {
        parts.push(s[start..].trim());
    }
    parts
}

/// The engines a statement is for: `if pg { A } else { B }` makes A PostgreSQL's and B
/// SQLite's.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum For {
    Both,
    Sqlite,
    Postgres,
}

/// The SQL texts an expression of a db file can be, with their engines.
fn tagged_sql_texts(expr: &str, file: &str, before: usize) -> Vec<(For, String)> {
    if let Some(rest) = expr.trim().strip_prefix("if pg ") {
        let (a, end) = bracketed(rest, rest.find('{').expect("then"));
        let rest = &rest[end..];
        let (b, _) = bracketed(rest, rest.find('{').expect("else"));
        let mut out: Vec<_> = sql_texts(a, file, before)
            .into_iter()
            .map(|t| (For::Postgres, t))
            .collect();
        out.extend(
            sql_texts(b, file, before)
                .into_iter()
                .map(|t| (For::Sqlite, t)),
        );
        return out;
    }
    sql_texts(expr, file, before)
        .into_iter()
        .map(|t| (For::Both, t))
        .collect()
}

/// The SQL texts an expression of a db file can be: literals, `concat!`, the file's
/// `macro_rules!` and constants, `if COND { A } else { B }`; dynamic SQL gives none.
fn sql_texts(expr: &str, file: &str, before: usize) -> Vec<String> {
    let e = expr.trim();
    if e.starts_with('"') {
        return vec![literal_at(e, 0).0];
    }
    if let Some(rest) = e.strip_prefix("if ") {
        let (a, end) = bracketed(rest, rest.find('{').expect("then"));
        let rest = &rest[end..];
        let (b, _) = bracketed(rest, rest.find('{').expect("else"));
        return [a, b]
            .iter()
            .flat_map(|x| sql_texts(x, file, before))
            .collect();
    }
    if e.starts_with("AssertSqlSafe") {
        return Vec::new();
    }
    if let Some(bang) = e.find("!(") {
        let name = &e[..bang];
        let args = arguments(bracketed(e, bang + 1).0);
        if name == "concat" {
            return vec![
                args.iter()
                    .map(|a| sql_texts(a, file, before).concat())
                    .collect(),
            ];
        }
        let def = &file[file
            .find(&format!("macro_rules! {name} "))
            .unwrap_or_else(|| panic!("macro {name}"))..];
        let (rule, _) = bracketed(def, def.find('{').expect("rules"));
        let open = rule.find('(').expect("matcher");
        let (matcher, after) = bracketed(rule, open);
        let (mut body, _) = {
            let rest = &rule[after..];
            let at = rest.find('{').expect("body");
            let (b, e2) = bracketed(rest, at);
            (b.to_owned(), e2)
        };
        let params: Vec<&str> = arguments(matcher)
            .iter()
            .map(|p| p.trim_start_matches('$').split(':').next().unwrap_or(""))
            .collect();
        for (p, a) in params.iter().zip(&args) {
            body = body.replace(&format!("${p}"), a);
        }
        return sql_texts(&body, file, before);
    }
    let ident = e.trim_end_matches(';');
    // The nearest `let` before the call, or a constant of the file.
    let local = format!("let {ident} =");
    let constant = format!("const {ident}: &str =");
    let found = file[..before]
        .rfind(&local)
        .map(|at| at + local.len())
        .or_else(|| file.find(&constant).map(|at| at + constant.len()));
    if let Some(at) = found {
        let rest = &file[at..];
        return sql_texts(&rest[..rest.find(";\n").expect("end")], file, at);
    }
    panic!("cannot read the SQL of `{e}`");
}

/// Every SQL text of `server/src/db` but the engine-specific plumbing of `mod.rs` and the
/// generated statements of `copy.rs`.
fn every_statement() -> Vec<(String, For, String)> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src/db");
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).expect("db sources") {
        let path = entry.expect("entry").path();
        let name = path
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or("")
            .to_owned();
        if name == "mod.rs" || name == "copy.rs" {
            continue;
        }
        let file = std::fs::read_to_string(&path).expect("source");
        let mut at = 0;
        while let Some(found) = file[at..].find("sqlx::query") {
            let start = at + found;
            let open = start + file[start..].find('(').expect("call");
            let (arg, end) = bracketed(&file, open);
            for (engine, sql) in tagged_sql_texts(arg, &file, start) {
                out.push((
                    format!("{name}:{}", file[..start].lines().count() + 1),
                    engine,
                    sql,
                ));
            }
            at = end;
        }
    }
    out
}

#[tokio::test]
async fn every_sql_text_of_the_db_module_prepares_on_both_engines() {
    use sqlx::{Connection, Executor};
    let statements = every_statement();
    assert!(statements.len() > 50, "{} statements", statements.len());
    let dir = tempfile::tempdir().expect("dir");
    let path = dir.path().join("s.db");
    slamboard_server::db::Db::open(&path, Duration::from_secs(5), Duration::from_secs(60))
        .await
        .expect("migrated")
        .close()
        .await;
    let mut sqlite = sqlx::SqliteConnection::connect(&format!("sqlite://{}", path.display()))
        .await
        .expect("sqlite");
    let mut failures = Vec::new();
    for (at, _, sql) in statements.iter().filter(|(_, e, _)| *e != For::Postgres) {
        if let Err(e) = sqlite
            .prepare(sqlx::SqlSafeStr::into_sql_str(sqlx::AssertSqlSafe(
                sql.clone(),
            )))
            .await
        {
            failures.push(format!("SQLite, {at}: {e}\n  {sql}"));
        }
    }
    if let Some(pg) = common::postgres_url_or_skip(
        "every_sql_text_of_the_db_module_prepares_on_both_engines (PostgreSQL half)",
    ) {
        let url = common::fresh_database(&pg).await;
        let options = slamboard_server::db::Options {
            url: Some(url.clone()),
            path: path.clone(),
            busy_timeout: Duration::from_secs(5),
            lifetime: Duration::from_secs(60),
            max_connections: 1,
            migrate: true,
        };
        slamboard_server::db::Db::connect(&options)
            .await
            .expect("migrated")
            .close()
            .await;
        let mut pg = sqlx::PgConnection::connect(&url).await.expect("postgres");
        for (at, _, sql) in statements.iter().filter(|(_, e, _)| *e != For::Sqlite) {
            if let Err(e) = pg
                .prepare(sqlx::SqlSafeStr::into_sql_str(sqlx::AssertSqlSafe(
                    sql.clone(),
                )))
                .await
            {
                failures.push(format!("PostgreSQL, {at}: {e}\n  {sql}"));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

fn sha256_of(name: &str) -> String {
    use sha2::Digest;
    hex::encode(sha2::Sha256::digest(
        std::fs::read(data(name)).expect("file"),
    ))
}

/// A worker token is trusted to score, not to invent: results that cannot be (a negative or
/// infinite ATE, R_p outside the track's range, a sequence the job lacks, a report that is not
/// one) are refused with 422, never stored or ranked, and the job fails with the reason for
/// organisers.
#[tokio::test]
async fn impossible_results_from_a_worker_are_refused_and_fail_the_job_with_the_reason() {
    let app = TestApp::with_config(|c| c.in_process_worker = false).await;
    let org = app.organiser().await;
    let track = app.standard_track(&org, json!({})).await;
    let (a, _) = app.team("alice", "Alpha").await;
    let token = app.worker_token(&org, json!({"name": "rogue"})).await;
    let good_report = {
        let p = Params::default();
        let gt = parse_path(
            &data("freiburg1_xyz-groundtruth.txt"),
            Format::Auto,
            p.max_poses,
        )
        .expect("gt");
        let est = parse_path(&data(FR1_EST), Format::Auto, p.max_poses).expect("est");
        let report = evaluate(&gt.trajectory, &est.trajectory, &p).expect("scores");
        serde_json::to_string(&report).expect("json")
    };
    let result = |ate: f64, r_p: Option<f64>, sequence_id: Option<i64>, report: Option<&str>| {
        json!({"scored": [{"sequence_id": sequence_id, "status": "done", "error": null, "error_detail": null,
            "ate": ate, "r_p": r_p, "r_r": r_p, "report": report}]})
    };
    let cases = [
        ("ATE", result(-1000.0, Some(0.5), None, Some(&good_report))),
        ("R_p", result(0.01, Some(7.5), None, Some(&good_report))),
        (
            "not one of this job's files",
            result(0.01, Some(0.5), Some(999_999), Some(&good_report)),
        ),
        (
            "not an evaluation report",
            result(0.01, Some(0.5), None, Some("{\"ate\": 1}")),
        ),
    ];
    for (i, (what, outcome)) in cases.into_iter().enumerate() {
        let id = app
            .submit(
                &a,
                &track,
                &[("fr1", "freiburg1_xyz-rgbdslam.txt")],
                &format!("m{i}"),
            )
            .await
            .id();
        let job = app
            .json("POST", "/api/v1/worker/claim", Some(&token), json!({}))
            .await
            .json()["job"]
            .clone();
        assert_eq!(job["submission_id"], id.as_str(), "{job}");
        let mut outcome = outcome;
        if outcome["scored"][0]["sequence_id"].is_null() {
            outcome["scored"][0]["sequence_id"] = job["job"]["files"][0]["sequence_id"].clone();
        }
        let completion = json!({"submission_id": job["submission_id"], "lease_token": job["lease_token"], "outcome": outcome});
        let r = app
            .json("POST", "/api/v1/worker/complete", Some(&token), completion)
            .await;
        assert_eq!(
            r.status,
            StatusCode::UNPROCESSABLE_ENTITY,
            "{what}: {}",
            r.text()
        );
        assert!(r.text().contains(what), "{what}: {}", r.text());
        let seen = app.submission(&id, &org).await;
        assert_eq!(seen["status"], "failed", "{what}: {seen}");
        assert!(
            seen["error"]
                .as_str()
                .is_some_and(|e| e.contains("rogue") && e.contains(what)),
            "{seen}"
        );
        let board = app
            .get(&format!("/api/v1/tracks/{track}/leaderboard"), None)
            .await
            .json();
        assert_eq!(board["rows"], json!([]), "nothing ranked: {board}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_worker_api_serves_only_the_held_job_s_files_and_refuses_stale_completions() {
    let app = TestApp::with_config(|c| c.in_process_worker = false).await;
    let org = app.organiser().await;
    let track = app.standard_track(&org, json!({})).await;
    app.create_track(&org, json!({"slug": "u", "name": "Other"}))
        .await;
    let r = app
        .add_sequence(&org, "u", "v", "geometric", "V102_groundtruth.csv")
        .await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
    let (a, _) = app.team("alice", "Alpha").await;
    let (b, _) = app.team("bob", "Beta").await;
    let sa = app
        .submit(&a, &track, &[("fr1", "freiburg1_xyz-rgbdslam.txt")], "a")
        .await
        .id();
    app.clock.advance(1);
    let sb = app
        .submit(
            &b,
            &track,
            &[("fr1", "freiburg1_xyz-rgbdslam_drift.txt")],
            "b",
        )
        .await
        .id();
    let w1 = app.worker_token(&org, json!({"name": "lab-1"})).await;
    let w2 = app.worker_token(&org, json!({"name": "lab-2"})).await;
    let listed = app.get("/api/v1/worker-tokens", Some(&org)).await.text();
    assert!(
        listed.contains("lab-1") && !listed.contains(&w1),
        "names listed, secrets never"
    );

    // W1 claims the older submission and reads exactly its files and its track's GT.
    let claim = |token: &String| {
        let (app, token) = (&app, token.clone());
        async move {
            app.json("POST", "/api/v1/worker/claim", Some(&token), json!({}))
                .await
        }
    };
    let c1 = claim(&w1).await.json()["job"].clone();
    assert_eq!(c1["submission_id"], sa.as_str(), "{c1}");
    assert_eq!(
        c1["job"]["files"][0]["sha256"],
        sha256_of("freiburg1_xyz-rgbdslam.txt")
    );
    let file = |token: &str, sha: String| {
        let path = format!("/api/v1/worker/files/{sha}");
        let token = token.to_owned();
        let app = &app;
        async move { app.get(&path, Some(&token)).await }
    };
    let got = file(&w1, sha256_of("freiburg1_xyz-rgbdslam.txt")).await;
    assert_eq!(got.status, StatusCode::OK);
    assert_eq!(
        got.body,
        std::fs::read(data("freiburg1_xyz-rgbdslam.txt")).expect("file")
    );
    let gt = file(&w1, sha256_of("freiburg1_xyz-groundtruth.txt")).await;
    assert_eq!(gt.status, StatusCode::OK);
    assert_eq!(
        gt.body,
        std::fs::read(data("freiburg1_xyz-groundtruth.txt")).expect("gt")
    );
    // Not another job's file, not another track's GT.
    assert_eq!(
        file(&w1, sha256_of("freiburg1_xyz-rgbdslam_drift.txt"))
            .await
            .status,
        StatusCode::NOT_FOUND
    );
    assert_eq!(
        file(&w1, sha256_of("V102_groundtruth.csv")).await.status,
        StatusCode::NOT_FOUND
    );

    // W2 takes the other job; neither reads the other's submission file.
    let c2 = claim(&w2).await.json()["job"].clone();
    assert_eq!(c2["submission_id"], sb.as_str());
    assert_eq!(
        file(&w2, sha256_of("freiburg1_xyz-rgbdslam.txt"))
            .await
            .status,
        StatusCode::NOT_FOUND
    );
    assert_eq!(
        file(&w2, sha256_of("freiburg1_xyz-rgbdslam_drift.txt"))
            .await
            .status,
        StatusCode::OK
    );
    assert!(
        claim(&w1).await.json()["job"].is_null(),
        "nothing else queued"
    );

    let lease = |c: &serde_json::Value| json!({"submission_id": c["submission_id"], "lease_token": c["lease_token"]});
    let beat = app
        .json("POST", "/api/v1/worker/heartbeat", Some(&w1), lease(&c1))
        .await;
    assert_eq!(beat.status, StatusCode::OK, "{}", beat.text());
    // Another worker's claim is not W1's to extend or complete.
    assert_eq!(
        app.json("POST", "/api/v1/worker/heartbeat", Some(&w1), lease(&c2))
            .await
            .status,
        StatusCode::CONFLICT
    );

    // W1 goes quiet past its lease: W2's next claim takes the job over (attempt 2). Before
    // that claim, W1's lease has ended all the same: its heartbeat is refused.
    app.clock.advance(31_000);
    let ended = app
        .json("POST", "/api/v1/worker/heartbeat", Some(&w1), lease(&c1))
        .await;
    assert_eq!(
        ended.status,
        StatusCode::CONFLICT,
        "a lease that has ended is ended: {}",
        ended.text()
    );
    let mut done_b = lease(&c2);
    done_b["outcome"] = json!({"failed": "remote says no"});
    let r = app
        .json("POST", "/api/v1/worker/complete", Some(&w2), done_b.clone())
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    assert_eq!(r.json()["ok"], true);
    let again = app
        .json("POST", "/api/v1/worker/complete", Some(&w2), done_b)
        .await;
    assert_eq!(
        again.status,
        StatusCode::OK,
        "a repeated completion is answered, not stored twice"
    );
    assert_eq!(again.json()["ok"], false);
    let c3 = claim(&w2).await.json()["job"].clone();
    assert_eq!(c3["submission_id"], sa.as_str());
    assert_eq!(c3["attempts"], 2);
    // W1's late completion and heartbeat are stale; its file access ended with the lease.
    let mut late = lease(&c1);
    late["outcome"] = json!({"failed": "late"});
    let r = app
        .json("POST", "/api/v1/worker/complete", Some(&w1), late)
        .await;
    assert_eq!(r.status, StatusCode::CONFLICT, "{}", r.text());
    assert!(r.text().contains("stale lease"), "{}", r.text());
    assert_eq!(
        app.json("POST", "/api/v1/worker/heartbeat", Some(&w1), lease(&c1))
            .await
            .status,
        StatusCode::CONFLICT
    );
    assert_eq!(
        file(&w1, sha256_of("freiburg1_xyz-rgbdslam.txt"))
            .await
            .status,
        StatusCode::NOT_FOUND
    );
    assert_eq!(
        file(&w2, sha256_of("freiburg1_xyz-rgbdslam.txt"))
            .await
            .status,
        StatusCode::OK
    );
    assert_eq!(app.submission(&sb, &b).await["status"], "failed");

    // A revoked token is refused at once.
    let id: i64 = app
        .scalar("SELECT id FROM worker_tokens WHERE name = 'lab-1'")
        .await;
    assert_eq!(
        app.json(
            "DELETE",
            &format!("/api/v1/worker-tokens/{id}"),
            Some(&org),
            json!({})
        )
        .await
        .status,
        StatusCode::OK
    );
    assert_eq!(claim(&w1).await.status, StatusCode::UNAUTHORIZED);

    // W2 gives its job back; a real remote worker (over TCP, its own cache) then scores it
    // with the numbers the in-process evaluator gives.
    let r = app
        .json("POST", "/api/v1/worker/release", Some(&w2), lease(&c3))
        .await;
    assert_eq!(r.json()["ok"], true);
    let served = app.serve_tcp().await;
    let cache = tempfile::tempdir().expect("cache");
    let remote = slamboard_server::queue::remote::RemoteWorker::new(
        &served.base(),
        &w2,
        slamboard_server::queue::remote::Identity {
            name: "gpu-box-2".into(),
            started_at: T0,
            tracks: Vec::new(),
        },
        cache.path(),
        1 << 30,
    )
    .expect("remote worker");
    let cancel = CancellationToken::new();
    let running = tokio::spawn(remote.run(cancel.clone()));
    let started = std::time::Instant::now();
    while app.submission(&sa, &a).await["status"] != "done" {
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "the remote worker did not finish"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    cancel.cancel();
    running.await.expect("joins").expect("runs");
    let stored: f64 = app
        .text(&format!(
            "SELECT CAST(r.ate AS TEXT) FROM results r JOIN submissions s ON s.scoring_id = r.scoring_id WHERE s.id = '{sa}'"
        ))
        .await
        .parse()
        .expect("a number");
    let expected = library_ate("freiburg1_xyz-groundtruth.txt", FR1_EST);
    assert!(
        (stored - expected).abs() <= 1e-9 * expected,
        "{stored} vs {expected}"
    );
    assert!(
        cache.path().join("cache/uploads").exists(),
        "the files came through the worker's cache"
    );
}

// ---- the pages, part 1: what was seen broken ----

const FORM: Option<&str> = Some("application/x-www-form-urlencoded");

#[tokio::test]
async fn deadlines_read_utc_and_a_hidden_leaderboard_still_shows_its_track() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    app.standard_track(
        &org,
        json!({"closes_at": "2026-04-01T12:00:00Z", "opens_at": "2026-02-01T00:00:00Z", "leaderboard_visibility": "hidden", "description": "Drive the tunnel."}),
    )
    .await;
    let (a, _) = app.team("alice", "Alpha").await;
    app.submit(&a, "t", &[("fr1", FR1_EST)], "secret-method")
        .await;
    app.drain().await;
    let page = app.get("/tracks/t", None).await;
    assert_eq!(
        page.status,
        StatusCode::OK,
        "the track page of a hidden leaderboard is a page"
    );
    let html = page.text();
    assert!(
        html.contains(
            r#"closes <time datetime="2026-04-01T12:00:00.000Z">2026-04-01 12:00 UTC</time>"#
        ) && html.contains(
            r#"opens <time datetime="2026-02-01T00:00:00.000Z">2026-02-01 00:00 UTC</time>"#
        ),
        "{html}"
    );
    assert!(!html.contains("U C"));
    assert!(
        html.contains("Drive the tunnel.")
            && html.contains("hidden until the organisers publish it")
    );
    assert!(
        html.contains("<td>fr1</td>") && html.contains("<td>fr2</td>"),
        "its sequences are listed"
    );
    assert!(
        !html.contains("secret-method") && !html.contains("Alpha"),
        "and no entry of the hidden table"
    );
    let home = app.get("/", None).await.text();
    assert!(
        home.contains("Leaderboard hidden until the organisers publish it"),
        "{home}"
    );
    assert!(home.contains(">2026-04-01 12:00 UTC</time>"), "{home}");
    assert!(!home.contains("No ranked entry yet"));
    // The table itself stays hidden everywhere.
    assert_eq!(
        app.get("/api/v1/tracks/t/leaderboard", None).await.status,
        StatusCode::NOT_FOUND
    );
    // Organisers see the table.
    let cookie = app.login_cookie("org", "organiser-password").await;
    assert!(
        app.get_with_cookie("/tracks/t", &cookie)
            .await
            .text()
            .contains("secret-method")
    );
}

#[tokio::test]
async fn error_pages_keep_the_signed_in_navigation() {
    let app = TestApp::new().await;
    app.team("alice", "Alpha").await;
    let cookie = app.login_cookie("alice", "a-long-password").await;
    for path in ["/no-such-page", "/tracks/nope", "/admin"] {
        let r = app.get_with_cookie(path, &cookie).await;
        assert!(
            r.status == StatusCode::NOT_FOUND || r.status == StatusCode::FORBIDDEN,
            "{path}: {}",
            r.status
        );
        let html = r.text();
        assert!(
            html.contains("alice") && html.contains("/logout"),
            "{path} shows the signed-in navigation: {html}"
        );
        assert!(
            !html.contains("href=\"/login\""),
            "{path} offers no login to a signed-in user"
        );
    }
    let anonymous = app.get("/no-such-page", None).await.text();
    assert!(anonymous.contains("href=\"/login\""));
}

#[tokio::test]
async fn a_new_token_page_is_reached_by_redirect_and_shown_once() {
    let app = TestApp::new().await;
    app.team("alice", "Alpha").await;
    let cookie = app.login_cookie("alice", "a-long-password").await;
    let before = app.count("api_tokens").await;
    let post = app
        .with_headers(
            "POST",
            "/team/tokens",
            &[("cookie", cookie.clone())],
            FORM,
            Vec::new(),
        )
        .await;
    assert_eq!(post.status, StatusCode::SEE_OTHER);
    assert_eq!(
        post.headers.get("location").and_then(|v| v.to_str().ok()),
        Some("/team")
    );
    let first = app.get_with_cookie("/team", &cookie).await.text();
    let token = first
        .split("slb_")
        .nth(1)
        .map(|t| t.chars().take(64).collect::<String>())
        .expect("the new token is shown");
    let again = app.get_with_cookie("/team", &cookie).await.text();
    assert!(!again.contains(&token), "reloading shows it no more");
    assert_eq!(
        app.count("api_tokens").await,
        before + 1,
        "and creates no other token"
    );
}

#[tokio::test]
async fn an_invitation_code_decides_the_team_and_a_different_team_name_is_explained() {
    let app = TestApp::new().await;
    let reg = |body: serde_json::Value| app.json("POST", "/api/v1/register", None, body);
    let r = reg(json!({"username": "alice", "password": "a-long-password", "team": "Alpha"})).await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
    let code = r.json()["invite"].as_str().expect("code").to_owned();
    // The code alone joins its team.
    let r = reg(json!({"username": "bob", "password": "a-long-password", "invite": code})).await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
    assert_eq!(r.json()["team"], "Alpha");
    // A code with another team's name is a mistake the user is told about.
    let r = reg(json!({"username": "carol", "password": "a-long-password", "team": "Gamma", "invite": code})).await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY);
    let msg = r.error().1;
    assert!(
        msg.contains("for team 'Alpha', not 'Gamma'") && msg.contains("leave the team name empty"),
        "{msg}"
    );
    assert_eq!(app.count("teams").await, 1, "Gamma was not created");
    // The code with its own team's name (any case) joins too.
    let r = reg(
        json!({"username": "dave", "password": "a-long-password", "team": "alpha", "invite": code}),
    )
    .await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
    let r = reg(json!({"username": "erin", "password": "a-long-password", "invite": "inv_wrong"}))
        .await;
    assert_eq!(r.status, StatusCode::FORBIDDEN);
    // Neither: an account without a team, which joins one later (teams::).
    let r = reg(json!({"username": "frank", "password": "a-long-password"})).await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
    assert_eq!(r.json()["team"], Value::Null);
    assert_eq!(app.count("teams").await, 1, "no team was created");
}

#[tokio::test]
async fn a_kitti_ground_truth_without_times_names_the_form_field_and_a_running_page_refreshes_without_script()
 {
    let app = TestApp::with_config(|c| c.in_process_worker = false).await;
    let org = app.organiser().await;
    app.standard_track(&org, json!({})).await;
    let cookie = app.login_cookie("org", "organiser-password").await;
    let gt = std::fs::read(data("KITTI_00_gt.txt")).expect("gt");
    let form = Multipart::default()
        .text("slug", "k00")
        .text("format", "kitti")
        .file("file", "KITTI_00_gt.txt", &gt);
    let r = app
        .with_headers(
            "POST",
            "/admin/tracks/t/sequences",
            &[("cookie", cookie.clone())],
            Some(&format!(
                "multipart/form-data; boundary={}",
                common::BOUNDARY
            )),
            form.finish(),
        )
        .await;
    let html = r.text();
    assert!(
        html.contains("&#x27;KITTI times.txt&#x27;") || html.contains("'KITTI times.txt'"),
        "{html}"
    );
    assert!(!html.contains("field &#x27;times&#x27;") && !html.contains("field 'times'"));
    assert!(
        html.contains("required for a KITTI ground truth"),
        "the label says so"
    );
    // A queued submission's page refreshes itself with no script.
    let (a, _) = app.team("alice", "Alpha").await;
    let id = app.submit(&a, "t", &[("fr1", FR1_EST)], "m").await.id();
    let alice = app.login_cookie("alice", "a-long-password").await;
    let page = app
        .get_with_cookie(&format!("/submissions/{id}"), &alice)
        .await
        .text();
    assert!(
        page.contains(r#"<meta http-equiv="refresh" content="2">"#),
        "{page}"
    );
    app.drain().await;
    let done = app
        .get_with_cookie(&format!("/submissions/{id}"), &alice)
        .await
        .text();
    assert!(
        !done.contains("http-equiv=\"refresh\""),
        "a finished one does not"
    );
    // Every page names an icon, and the icon is there.
    assert!(done.contains(r#"<link rel="icon" href="/favicon.ico""#));
    let icon = app.get("/favicon.ico", None).await;
    assert_eq!(icon.status, StatusCode::OK);
    assert_eq!(
        icon.headers
            .get("content-type")
            .and_then(|v| v.to_str().ok()),
        Some("image/x-icon")
    );
    assert_eq!(&icon.body[..4], &[0, 0, 1, 0], "an ICO file");
}

#[tokio::test]
async fn a_refused_organiser_form_keeps_what_was_typed_and_shows_the_error_at_its_field() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    app.standard_track(&org, json!({})).await;
    let cookie = app.login_cookie("org", "organiser-password").await;
    let post = |path: &'static str, body: &'static str| {
        let (app, cookie) = (&app, cookie.clone());
        async move {
            app.with_headers(
                "POST",
                path,
                &[("cookie", cookie)],
                FORM,
                body.as_bytes().to_vec(),
            )
            .await
        }
    };
    let r = post("/admin/tracks/t", "name=Renamed+track&max_diff=abc&dt=0.2").await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY);
    let html = r.text();
    assert!(
        html.contains(r#"value="Renamed track""#) && html.contains(r#"value="abc""#),
        "typed values kept: {html}"
    );
    let field = html.find(r#"id="max_diff""#).expect("the field");
    let error = html
        .find(r#"id="settings-max_diff-error""#)
        .expect("an error at the field");
    let next = html.find(r#"id="gap_max""#).expect("the next field");
    assert!(
        field < error && error < next,
        "the message stands right after its field"
    );
    assert!(html.contains(r#"aria-describedby="settings-max_diff-error""#));
    assert_eq!(
        app.text("SELECT name FROM tracks WHERE slug = 't'").await,
        "Test track",
        "nothing saved"
    );
    // The new-track form.
    let r = post(
        "/admin/tracks",
        "slug=Bad+Slug%21&name=Neat+name&visibility=public",
    )
    .await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY);
    let html = r.text();
    assert!(
        html.contains(r#"value="Bad Slug!""#) && html.contains(r#"value="Neat name""#),
        "{html}"
    );
    assert!(html.contains(r#"id="track-slug-error""#), "{html}");
    assert!(html.contains(r#"<option value="public" selected>"#));
}

/// The official outputs (`../shared/data/official/`) of one mode, by case name.
fn official(mode: &str, case: &str) -> serde_json::Value {
    let text = std::fs::read_to_string(data(&format!("../official/{mode}.json")))
        .expect("official outputs");
    let all: serde_json::Value = serde_json::from_str(&text).expect("json");
    all.as_array()
        .and_then(|a| a.iter().find(|c| c["case"] == case))
        .cloned()
        .expect("case")
}

#[tokio::test]
async fn a_robustness_mode_scores_the_official_numbers_and_a_change_rescores_keeping_the_history() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app
        .standard_track(&org, json!({"diagnostics": "full"}))
        .await;
    let (alice, _) = app.team("alice", "Alpha").await;
    let id = app
        .submit(&alice, &track, &[("fr1", FR1_EST), ("fr2", FR2_EST)], "a")
        .await
        .id();
    app.drain().await;
    let lb = app.get("/api/v1/tracks/t/leaderboard", None).await.json();
    assert_eq!(lb["robustness_mode"], "spec");
    let spec_r_p = lb["rows"][0]["r_p"].as_f64().expect("r_p");
    let spec_fr1 = app.submission(&id, &org).await["sequences"]["fr1"]["r_p"].as_f64();
    assert!((lb["robustness_max"].as_f64().expect("max") - (1.0 - (-10f64).exp())).abs() < 1e-12);

    app.clock.advance(60_000);
    let r = app
        .json(
            "PATCH",
            "/api/v1/tracks/t",
            Some(&org),
            json!({"robustness_mode": "rm-head"}),
        )
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    assert_eq!(r.json()["robustness_mode"], "rm-head");
    assert_eq!(
        format!("{:.4}", r.json()["robustness_max"].as_f64().expect("max")),
        "0.7787"
    );
    // The change queued the track's rescore by itself.
    assert_eq!(app.submission(&id, &org).await["status"], "queued");
    assert_eq!(app.drain().await, 1);

    let v = app.submission(&id, &alice).await;
    for (slug, case) in [("fr1", "R1"), ("fr2", "R4")] {
        let want = official("rm-head", case);
        let seq = &v["sequences"][slug];
        assert_eq!(seq["r_p"].as_f64(), want["R_p"].as_f64(), "{slug}");
        assert_eq!(seq["r_r"].as_f64(), want["R_r"].as_f64(), "{slug}");
        let rb = &seq["report"]["robustness"];
        assert_eq!(rb["mode"], "rm-head");
        assert_eq!(
            (&rb["n_gt"], &rb["matched"], &rb["n"]),
            (&want["n_gt"], &want["matched"], &want["n"])
        );
        assert_eq!(rb["f1_v"], want["f1_trans"]);
        assert_eq!(rb["f1_w"], want["f1_rot"]);
        assert_eq!(rb["thresholds"].as_array().map(Vec::len), Some(19));
        assert_eq!(rb["inliers_w"].as_array().map(Vec::len), Some(19));
    }
    // The spec-mode results stay in the history, with the mode they were computed in.
    let history = app.submission(&id, &org).await["history"].clone();
    assert_eq!(history.as_array().map(Vec::len), Some(2), "{history}");
    assert_eq!(history[0]["params"]["robustness_mode"], "rm-head");
    assert_eq!(history[1]["params"]["robustness_mode"], "spec");
    assert_eq!(history[1]["sequences"]["fr1"]["r_p"].as_f64(), spec_fr1);
    assert_ne!(spec_fr1, official("rm-head", "R1")["R_p"].as_f64());

    let lb = app.get("/api/v1/tracks/t/leaderboard", None).await.json();
    assert_eq!(lb["robustness_mode"], "rm-head");
    let mean = (official("rm-head", "R1")["R_p"].as_f64().unwrap_or(0.0)
        + official("rm-head", "R4")["R_p"].as_f64().unwrap_or(0.0))
        / 2.0;
    assert_eq!(lb["rows"][0]["r_p"].as_f64(), Some(mean));
    assert_ne!(lb["rows"][0]["r_p"].as_f64(), Some(spec_r_p));
    let csv = app
        .get("/api/v1/tracks/t/leaderboard?format=csv", None)
        .await
        .text();
    let header = csv.lines().next().unwrap_or("");
    assert!(
        header.ends_with(",robustness_mode,robustness_max,phase,ate_rank_ub,robustness_rank_ub"),
        "{header}"
    );
    assert!(
        csv.lines().nth(1).unwrap_or("").contains(",rm-head,0.778")
            && csv.lines().nth(1).unwrap_or("").ends_with(",public,1,1"),
        "{csv}"
    );
    let tex = app
        .get("/api/v1/tracks/t/leaderboard?format=latex", None)
        .await
        .text();
    assert!(tex.contains("% R_p / R_r: robustness mode rm-head (the official Robustness_Metric script's numbers), perfect score 0.7787"), "{tex}");
    let page = app.get("/tracks/t", None).await.text();
    assert!(
        page.contains("in mode rm-head (the official Robustness_Metric script"),
        "the table says its mode"
    );
    assert!(page.contains("at most 0.7787"), "and its perfect score");
    assert!(
        page.contains("s (threshold e^(-10 s) m, rm-head)"),
        "the F1 figure draws the mode's axis"
    );
    let cookie = app.login_cookie("alice", "a-long-password").await;
    let sub_page = app
        .get_with_cookie(&format!("/submissions/{id}"), &cookie)
        .await
        .text();
    assert!(
        sub_page.contains("in mode rm-head, the official Robustness_Metric script"),
        "the submission page says its mode"
    );
    assert!(sub_page.contains("at most 0.7787"), "and its perfect score");
}

#[tokio::test]
async fn files_a_robustness_mode_cannot_read_are_refused_at_upload_naming_the_file() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    app.standard_track(&org, json!({"robustness_mode": "rm-dec2024"}))
        .await;
    let (alice, _) = app.team("alice", "Alpha").await;
    let upload = |name: &'static str, body: Vec<u8>| {
        let form = Multipart::default()
            .text("method", "m")
            .file("file", name, &body);
        app.multipart("/api/v1/tracks/t/submissions", Some(&alice), form, &[])
    };
    let tum = std::fs::read(data(FR1_EST)).expect("estimate");
    let tabs: Vec<u8> = String::from_utf8_lossy(&tum)
        .replace(' ', "\t")
        .into_bytes();
    let r = upload("fr1.txt", tabs).await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.text());
    let msg = r.error().1;
    assert!(
        msg.starts_with("fr1.txt:")
            && msg.contains("robustness mode rm-dec2024: fields are separated by a tab"),
        "{msg}"
    );
    let euroc = b"#t,x,y,z,qw,qx,qy,qz\n1305031102175304000,0,0,0,1,0,0,0\n1305031102275304000,0,0,0,1,0,0,0\n1305031102375304000,0,0,0,1,0,0,0\n".to_vec();
    let r = upload("fr1.csv", euroc).await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.text());
    assert!(
        r.error()
            .1
            .contains("fr1.csv: robustness mode rm-dec2024 reads TUM files only"),
        "{}",
        r.text()
    );
    // A KITTI estimate with as many poses as the ground truth (3000), which SPEC 3.1 takes.
    let kitti = "1 0 0 0 0 1 0 0 0 0 1 0\n".repeat(3000).into_bytes();
    let r = upload("fr1.txt", kitti).await;
    assert!(
        r.error().1.contains("cannot score KITTI files"),
        "{}",
        r.text()
    );
    assert_eq!(app.count("submissions").await, 0, "nothing was stored");
    // The official single-space file is accepted.
    let r = upload("fr1.txt", tum).await;
    assert_eq!(r.status, StatusCode::ACCEPTED, "{}", r.text());

    // A track with a KITTI sequence cannot switch to a compatibility mode.
    let r = app
        .create_track(&org, json!({"slug": "k", "name": "KITTI"}))
        .await;
    assert_eq!(r.status, StatusCode::CREATED);
    let form = Multipart::default()
        .text("slug", "kitti00")
        .file(
            "file",
            "KITTI_00_gt.txt",
            &std::fs::read(data("KITTI_00_gt.txt")).expect("gt"),
        )
        .file(
            "times",
            "times.txt",
            &std::fs::read(data("KITTI_00_gt_times.txt")).expect("times"),
        );
    let r = app
        .multipart("/api/v1/tracks/k/sequences", Some(&org), form, &[])
        .await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
    let r = app
        .json(
            "PATCH",
            "/api/v1/tracks/k",
            Some(&org),
            json!({"robustness_mode": "rm-superloc"}),
        )
        .await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.text());
    assert!(
        r.error()
            .1
            .contains("robustness_mode rm-superloc cannot score sequence 'kitti00'"),
        "{}",
        r.text()
    );
    let r = app.get("/api/v1/tracks/k", Some(&org)).await.json();
    assert_eq!(
        r["robustness_mode"], "spec",
        "the refused change was not saved"
    );
    let r = app
        .json(
            "PATCH",
            "/api/v1/tracks/k",
            Some(&org),
            json!({"robustness_mode": "rm-latest"}),
        )
        .await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.text());
}

#[tokio::test]
async fn a_result_scored_in_a_robustness_mode_the_track_has_left_is_never_ranked_and_is_queued_again()
 {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app
        .standard_track(&org, json!({"diagnostics": "full"}))
        .await;
    let (alice, _) = app.team("alice", "Alpha").await;
    let id = app
        .submit(&alice, &track, &[("fr1", FR1_EST)], "a")
        .await
        .id();
    let w = app.worker();
    let claim = w.claim().await.expect("claims").expect("a job");
    let outcome = w.evaluate(&claim).await.expect("scores in spec mode");
    // The mode changes while the job is being scored; its spec-mode results come back after.
    let r = app
        .json(
            "PATCH",
            "/api/v1/tracks/t",
            Some(&org),
            json!({"robustness_mode": "rm-superloc"}),
        )
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    w.complete(&claim, &outcome).await.expect("stored");
    let v = app.submission(&id, &org).await;
    assert_eq!(v["status"], "queued", "queued again at once: {v}");
    assert_eq!(v["history"][0]["params"]["robustness_mode"], "rm-superloc");
    assert_eq!(
        app.text("SELECT robustness_mode FROM scorings ORDER BY id DESC LIMIT 1")
            .await,
        "spec",
        "the scoring records the mode its results were computed in"
    );
    // Were it left done, the leaderboard would list it apart, not ranked.
    app.exec(&format!(
        "UPDATE submissions SET status = 'done' WHERE id = '{id}'"
    ))
    .await;
    app.exec("UPDATE jobs SET state = 'done'").await;
    app.json(
        "PATCH",
        "/api/v1/tracks/t",
        Some(&org),
        json!({"name": "Test track 2"}),
    )
    .await;
    let lb = app.get("/api/v1/tracks/t/leaderboard", None).await.json();
    assert_eq!(lb["rows"].as_array().map(Vec::len), Some(0), "{lb}");
    assert_eq!(lb["stale"][0]["submission_id"], id.as_str());
    assert_eq!(lb["stale"][0]["robustness_mode"], "spec");
    let page = app.get("/tracks/t", None).await.text();
    assert!(
        page.contains("Awaiting a rescore in mode rm-superloc"),
        "the page says why it is not ranked"
    );
    // Its rescore brings it back, ranked, in the track's mode.
    app.json("POST", "/api/v1/tracks/t/rescore", Some(&org), json!({}))
        .await;
    app.drain().await;
    let lb = app.get("/api/v1/tracks/t/leaderboard", None).await.json();
    assert_eq!(lb["stale"].as_array().map(Vec::len), Some(0), "{lb}");
    assert_eq!(
        lb["rows"][0]["r_p"].as_f64(),
        official("rm-superloc", "R1")["R_p"]
            .as_f64()
            .map(|v| v / 2.0)
    );
}

#[tokio::test]
async fn a_team_sees_its_scores_its_counted_entry_with_its_rank_and_what_organisers_did() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app.standard_track(&org, json!({})).await;
    let (alice, _) = app.team("alice", "Alpha").await;
    let (bob, _) = app.team("bob", "Bravo").await;
    let partial = app
        .submit(&alice, &track, &[("fr2", FR2_EST)], "partial")
        .await
        .id();
    app.clock.advance(1_000);
    let full = app
        .submit(
            &alice,
            &track,
            &[("fr1", FR1_EST), ("fr2", FR2_EST)],
            "full",
        )
        .await
        .id();
    app.clock.advance(1_000);
    app.submit(&bob, &track, &[("fr1", FR1_EST), ("fr2", FR2_EST)], "b")
        .await;
    app.drain().await;
    let list = app.get("/api/v1/submissions", Some(&alice)).await.json();
    assert_eq!(list[0]["id"], full.as_str(), "newest first: {list}");
    // The complete entry counts (best); its rank is the table's; both show their scores.
    assert_eq!(
        list[0]["standing"],
        json!({"counted": true, "rank": 1, "counted_submission": null})
    );
    assert_eq!(
        list[1]["standing"],
        json!({"counted": false, "rank": null, "counted_submission": full})
    );
    assert_eq!(list[0]["complete"], true);
    assert_eq!(list[1]["complete"], false);
    let lb = app.get("/api/v1/tracks/t/leaderboard", None).await.json();
    assert_eq!(
        list[0]["summary"]["ate"], lb["rows"][0]["ate"],
        "the list's numbers are the table's"
    );
    assert!(list[1]["summary"]["r_p"].as_f64().is_some());

    // An organiser hides the counted one and flags the other: the team sees both.
    let r = app
        .json(
            "PATCH",
            &format!("/api/v1/submissions/{full}"),
            Some(&org),
            json!({"hidden": true}),
        )
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    app.json(
        "PATCH",
        &format!("/api/v1/submissions/{partial}"),
        Some(&org),
        json!({"flagged": true}),
    )
    .await;
    let list = app.get("/api/v1/submissions", Some(&alice)).await.json();
    assert_eq!(
        (&list[0]["hidden"], &list[0]["standing"]["counted"]),
        (&json!(true), &json!(false))
    );
    assert_eq!(list[0]["standing"]["counted_submission"], partial.as_str());
    assert_eq!(
        list[1]["standing"],
        json!({"counted": true, "rank": 2, "counted_submission": null}),
        "incomplete: after bob"
    );
    assert_eq!(list[1]["flagged"], true);
    let one = app.submission(&partial, &alice).await;
    assert_eq!(one["standing"]["rank"], 2);

    let cookie = app.login_cookie("alice", "a-long-password").await;
    let page = app.get_with_cookie("/submissions", &cookie).await.text();
    assert!(
        page.contains(&format!(
            "href=\"/tracks/t#entry-{partial}\">counted, rank 2</a>"
        )),
        "{page}"
    );
    assert!(page.contains("hidden by an organiser") && page.contains("flagged by an organiser"));
    let table = app.get("/tracks/t", None).await.text();
    assert!(
        table.contains(&format!("id=\"entry-{partial}\"")),
        "the link's target is the row"
    );
    let hidden_page = app
        .get_with_cookie(&format!("/submissions/{full}"), &cookie)
        .await
        .text();
    assert!(
        hidden_page.contains("id=\"standing\"") && hidden_page.contains("hidden by an organiser")
    );

    // A hidden leaderboard tells the team no rank.
    app.json(
        "PATCH",
        "/api/v1/tracks/t",
        Some(&org),
        json!({"leaderboard_visibility": "hidden"}),
    )
    .await;
    let list = app.get("/api/v1/submissions", Some(&alice)).await.json();
    assert_eq!(
        list[1]["standing"],
        json!({"counted": false, "rank": null, "counted_submission": null})
    );
}

/// Visible text of a page: tags dropped, entities of the shown numbers left as they are.
fn visible(html: &str) -> String {
    let mut out = String::with_capacity(html.len());
    let mut in_tag = false;
    for c in html.chars() {
        match c {
            '<' => in_tag = true,
            '>' => {
                in_tag = false;
                out.push(' ');
            }
            c if !in_tag => out.push(c),
            _ => {}
        }
    }
    out.replace("&#x2f;", "/")
        .replace("&#x27;", "'")
        .replace("&quot;", "\"")
        .replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&amp;", "&")
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
}

#[tokio::test]
async fn an_entry_page_shows_a_ranked_method_at_its_row_s_precision_and_nothing_else() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app.standard_track(&org, json!({})).await;
    let (a, _) = app.team("alice", "Alpha").await;
    let form = Multipart::default()
        .text("method", "DeepLIO")
        .text(
            "description",
            "Learned LiDAR-inertial odometry with loop closure.",
        )
        .text("paper_url", "https://arxiv.org/abs/2301.00001")
        .text("odometry_type", "LiDAR-inertial")
        .file(
            "file",
            "fr1.txt",
            &std::fs::read(data(FR1_EST)).expect("estimate"),
        );
    let r = app
        .multipart(
            &format!("/api/v1/tracks/{track}/submissions"),
            Some(&a),
            form,
            &[],
        )
        .await;
    let id = r.id();
    let hidden = app
        .submit(&a, &track, &[("fr1", FR1_EST)], "hidden")
        .await
        .id();
    app.drain().await;
    app.json(
        "PATCH",
        &format!("/api/v1/submissions/{hidden}"),
        Some(&org),
        json!({"hidden": true}),
    )
    .await;
    let page = app
        .get(&format!("/tracks/{track}/entries/{id}"), None)
        .await;
    assert_eq!(page.status, StatusCode::OK, "{}", page.text());
    let html = page.text();
    let text = visible(&html);
    assert!(
        text.contains("DeepLIO") && text.contains("by Alpha"),
        "{text}"
    );
    assert!(text.contains("Learned LiDAR-inertial odometry with loop closure."));
    assert!(
        text.contains("Paper https://arxiv.org/abs/2301.00001"),
        "{text}"
    );
    assert!(html.contains(r#"href="https:&#x2f;&#x2f;arxiv.org&#x2f;abs&#x2f;2301.00001""#));
    assert!(text.contains("Odometry LiDAR-inertial"), "{text}");
    assert!(text.contains("Rank 1"), "{text}");
    // The track page's row carries the same metadata, and only the fields filled in.
    let board = app.get(&format!("/tracks/{track}"), None).await.text();
    assert!(
        board.contains(r#"<summary>DeepLIO* <span class="muted">Alpha</span></summary><dl class="meta"><dt>Odometry</dt><dd>LiDAR-inertial</dd><dt>Paper</dt>"#),
        "{board}"
    );
    assert!(!board.contains("<dt>Sensors</dt>"), "{board}");
    // The row's numbers, rounded as on this aggregate track; never the full precision.
    let row = &app.get("/api/v1/tracks/t/leaderboard", None).await.json()["rows"][0];
    let ate = row["sequences"]["fr1"]["ate"].as_f64().expect("ate");
    assert!(text.contains(&format!("fr1 geometric {ate:.3}")), "{text}");
    assert!(
        text.contains("fr2 visual — — —"),
        "a missing sequence: {text}"
    );
    let full = app.submission(&id, &org).await["sequences"]["fr1"]["ate"]
        .as_f64()
        .expect("full ate");
    assert!(
        !html.contains(&format!("{full:.6}")),
        "no full-precision ATE"
    );
    assert!(html.contains(r#"id="f1-position""#) && html.contains(r#"id="f1-rotation""#));
    // Its row links here.
    let board = app.get(&format!("/tracks/{track}"), None).await.text();
    assert!(board.contains(&format!(r#"href="/tracks/{track}/entries/{id}""#)));
    // A hidden submission, an unknown id or another track's path: the 404 page.
    for path in [
        format!("/tracks/{track}/entries/{hidden}"),
        format!("/tracks/{track}/entries/{}", "0".repeat(24)),
        format!("/tracks/nope/entries/{id}"),
    ] {
        assert_eq!(
            app.get(&path, None).await.status,
            StatusCode::NOT_FOUND,
            "{path}"
        );
    }
    // A hidden leaderboard hides its entry pages from all but organisers.
    app.json(
        "PATCH",
        &format!("/api/v1/tracks/{track}"),
        Some(&org),
        json!({"leaderboard_visibility": "hidden"}),
    )
    .await;
    let path = format!("/tracks/{track}/entries/{id}");
    assert_eq!(app.get(&path, None).await.status, StatusCode::NOT_FOUND);
    let cookie = app.login_cookie("org", "organiser-password").await;
    assert_eq!(
        app.get_with_cookie(&path, &cookie).await.status,
        StatusCode::OK
    );
}

#[tokio::test]
async fn a_full_track_s_submission_page_shows_every_number_of_the_report_and_an_aggregate_one_does_not()
 {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app
        .standard_track(&org, json!({"diagnostics": "full", "align": "sim3"}))
        .await;
    let (a, _) = app.team("alice", "Alpha").await;
    let id = app.submit(&a, &track, &[("fr1", FR1_EST)], "m").await.id();
    app.drain().await;
    let report = app.submission(&id, &a).await["sequences"]["fr1"]["report"].clone();
    let cookie = app.login_cookie("alice", "a-long-password").await;
    let html = app
        .get_with_cookie(&format!("/submissions/{id}"), &cookie)
        .await
        .text();
    assert!(html.contains(r#"id="details""#), "{html}");
    let text = visible(&html);
    let n = |k: &str, s: &str| format!("{:.6}", report[k][s].as_f64().expect("number"));
    let expected = format!(
        "fr1 {} {:.1}% {} {} {} {} {} {} {} {} sim3, scale {:.6}",
        report["matched"],
        report["robustness"]["coverage"].as_f64().expect("coverage") * 100.0,
        n("ate", "rmse"),
        n("ate", "mean"),
        n("ate", "median"),
        n("ate", "std"),
        n("ate", "max"),
        n("ate_rot_deg", "rmse"),
        n("rpe_trans", "rmse"),
        n("rpe_rot_deg", "rmse"),
        report["alignment"]["scale"].as_f64().expect("scale"),
    );
    assert!(text.contains(&expected), "{expected}\n{text}");
    assert!(
        html.contains(r#"id="errors-fr1""#),
        "the error-over-time plot"
    );
    assert!(html.contains(r#"id="trajectory-fr1""#));
    // On an aggregate track: the rounded headline numbers, no report, no plot of the GT.
    app.json(
        "PATCH",
        &format!("/api/v1/tracks/{track}"),
        Some(&org),
        json!({"diagnostics": "aggregate"}),
    )
    .await;
    let html = app
        .get_with_cookie(&format!("/submissions/{id}"), &cookie)
        .await
        .text();
    assert!(!html.contains(r#"id="details""#) && !html.contains("errors-fr1"));
    assert!(!html.contains(&n("ate", "rmse")), "no 6-decimal ATE");
    let ate = report["ate"]["rmse"].as_f64().expect("ate");
    assert!(visible(&html).contains(&format!("fr1 done {ate:.3}")));
}

/// `path` asked with `accept_encoding` until the answer comes encoded: a cached table is
/// answered as it is (the very bytes of `plain`, with `Vary` and no `Content-Encoding`) while
/// its gzip is being made, which takes milliseconds; anything else is encoded at once.
async fn encoded(app: &TestApp, path: &str, accept_encoding: &str, plain: &[u8]) -> Reply {
    let headers = [("accept-encoding", accept_encoding.to_owned())];
    let deadline = std::time::Instant::now() + Duration::from_secs(20);
    loop {
        let r = app
            .with_headers("GET", path, &headers, None, Vec::new())
            .await;
        if r.headers.contains_key("content-encoding") {
            return r;
        }
        assert_eq!(r.status, StatusCode::OK, "{path}");
        assert_eq!(r.body, plain, "{path}: as it is while its gzip is made");
        assert_eq!(
            r.headers.get_all("vary").iter().collect::<Vec<_>>(),
            ["accept-encoding"],
            "{path}"
        );
        assert!(
            std::time::Instant::now() < deadline,
            "{path} never came encoded for {accept_encoding}"
        );
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

#[tokio::test]
async fn exports_download_as_dated_files_and_text_answers_are_compressed() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app.standard_track(&org, json!({})).await;
    let (a, _) = app.team("alice", "Alpha").await;
    let (b, _) = app.team("bob", "Beta").await;
    app.submit(&a, &track, &[("fr1", FR1_EST), ("fr2", FR2_EST)], "both")
        .await;
    app.submit(&b, &track, &[("fr1", FR1_EST)], "one").await;
    app.drain().await;
    let day = chrono::DateTime::from_timestamp_millis(T0)
        .expect("T0")
        .format("%Y-%m-%d")
        .to_string();
    for (q, ext) in [
        ("", "json"),
        ("?format=csv", "csv"),
        ("?format=latex", "tex"),
    ] {
        let r = app
            .get(&format!("/api/v1/tracks/{track}/leaderboard{q}"), None)
            .await;
        assert_eq!(
            r.headers["content-disposition"],
            format!("attachment; filename=\"t-leaderboard-{day}.{ext}\"").as_str()
        );
    }
    let lb = app.get("/api/v1/tracks/t/leaderboard", None).await.json();
    assert_eq!(
        lb["categories"],
        json!([{"category": "geometric", "sequences": ["fr1"]}, {"category": "visual", "sequences": ["fr2"]}])
    );
    let tex = app
        .get("/api/v1/tracks/t/leaderboard?format=latex", None)
        .await
        .text();
    assert!(
        tex.contains(r"\multicolumn{1}{c|}{geometric} & \multicolumn{1}{c|}{visual}"),
        "{tex}"
    );
    // Both teams have fr1: the better of the two (equal files, equal numbers) is bold in both
    // rows; fr2 and the R_p of the complete entry are bold once.
    let rows: Vec<&str> = tex
        .lines()
        .filter(|l| l.contains("(Alpha)") || l.contains("(Beta)"))
        .collect();
    assert_eq!(rows.len(), 2, "{tex}");
    let fr1 = format!(
        "{:.3}",
        lb["rows"][0]["sequences"]["fr1"]["ate"]
            .as_f64()
            .expect("fr1")
    );
    assert!(
        rows.iter()
            .all(|r| r.contains(&format!(r"\textbf{{{fr1}}}"))),
        "{tex}"
    );
    let best_rp = format!("{:.3}", lb["rows"][0]["r_p"].as_f64().expect("r_p"));
    assert!(rows[0].contains(&format!(r"\textbf{{{best_rp}}}")), "{tex}");
    assert!(
        rows[1].matches(r"\textbf").count() == 1,
        "only its fr1: {}",
        rows[1]
    );
    // Compression: brotli or gzip as asked, for pages, JSON and CSV; none when not asked.
    for (path, enc) in [
        ("/tracks/t", "br"),
        ("/api/v1/tracks/t/leaderboard", "gzip"),
        ("/api/openapi.json", "br"),
        ("/static/style.css", "gzip"),
    ] {
        let plain = app.get(path, None).await;
        assert!(plain.headers.get("content-encoding").is_none());
        let r = encoded(&app, path, enc, &plain.body).await;
        assert_eq!(r.status, StatusCode::OK, "{path}");
        assert_eq!(
            r.headers
                .get("content-encoding")
                .map(|v| v.to_str().unwrap_or("")),
            Some(enc),
            "{path}: {:?}",
            r.headers
        );
        let decoded: Vec<u8> = match enc {
            "gzip" => {
                let mut out = Vec::new();
                std::io::Read::read_to_end(
                    &mut flate2::read::GzDecoder::new(&r.body[..]),
                    &mut out,
                )
                .expect("gzip");
                out
            }
            _ => {
                let mut out = Vec::new();
                brotli::BrotliDecompress(&mut &r.body[..], &mut out).expect("brotli");
                out
            }
        };
        assert!(
            r.body.len() < plain.body.len(),
            "{path} is smaller compressed"
        );
        if path != "/tracks/t" {
            assert_eq!(decoded, plain.body, "{path} decodes to the same bytes");
        }
    }
    // A browser's header: the cached tables (the JSON, the anonymous page) come as their
    // gzip, made once per build, which decodes to the table; caches are told they vary.
    let browser = [("accept-encoding", "gzip, deflate, br, zstd".to_owned())];
    for path in ["/api/v1/tracks/t/leaderboard", "/tracks/t"] {
        let plain = app.get(path, None).await;
        let r = encoded(&app, path, &browser[0].1, &plain.body).await;
        let again = app
            .with_headers("GET", path, &browser, None, Vec::new())
            .await;
        assert_eq!(r.status, StatusCode::OK, "{path}");
        assert_eq!(
            r.headers.get("content-encoding").map(|v| v.as_bytes()),
            Some(&b"gzip"[..]),
            "{path}"
        );
        assert_eq!(
            r.headers.get_all("vary").iter().collect::<Vec<_>>(),
            ["accept-encoding"],
            "{path}"
        );
        assert_eq!(r.body, again.body, "{path}");
        let mut decoded = Vec::new();
        std::io::Read::read_to_end(&mut flate2::read::GzDecoder::new(&r.body[..]), &mut decoded)
            .expect("gzip");
        assert_eq!(decoded, app.get(path, None).await.body, "{path}");
    }
    // Under 1 KiB (this CSV), and files (the sample zip), go as they are.
    for path in [
        "/api/v1/tracks/t/leaderboard?format=csv",
        "/tracks/t/sample.zip",
    ] {
        let r = app
            .with_headers(
                "GET",
                path,
                &[("accept-encoding", "gzip, br".to_owned())],
                None,
                Vec::new(),
            )
            .await;
        assert_eq!(r.status, StatusCode::OK, "{path}");
        assert!(r.headers.get("content-encoding").is_none(), "{path}");
    }
}

#[tokio::test]
async fn the_demo_has_participants_and_baselines_categories_that_differ_and_a_sample_that_scores() {
    let app = TestApp::new().await;
    slamboard_server::demo::seed_once(&app.state, "http://demo")
        .await
        .expect("seeded");
    app.drain().await;
    let lb = app
        .get("/api/v1/tracks/lidar/leaderboard", None)
        .await
        .json();
    let rows = lb["rows"].as_array().expect("rows");
    assert_eq!(rows.len(), 5);
    let baselines: Vec<&str> = rows
        .iter()
        .filter(|r| r["baseline"] == true)
        .filter_map(|r| r["method"].as_str())
        .collect();
    assert_eq!(
        baselines.len(),
        2,
        "two baselines, three participants: {baselines:?}"
    );
    // A LiDAR-only method does worse where geometry degenerates than in simulation; a camera
    // method worse in the dark than a LiDAR one there.
    let ate = |method: &str, seq: &str| {
        rows.iter()
            .find(|r| r["method"] == method)
            .and_then(|r| r["sequences"][seq]["ate"].as_f64())
            .expect("a number")
    };
    assert!(ate("KestrelLIO", "cave-01") > 2.0 * ate("KestrelLIO", "sim-tunnel"));
    let vis = app
        .get("/api/v1/tracks/visual/leaderboard", None)
        .await
        .json();
    let vrows = vis["rows"].as_array().expect("rows");
    let vate = |method: &str, seq: &str| {
        vrows
            .iter()
            .find(|r| r["method"] == method)
            .and_then(|r| r["sequences"][seq]["ate"].as_f64())
            .expect("a number")
    };
    assert!(vate("LumenVIO", "smoke") > 2.0 * vate("LumenVIO", "sim-office"));
    // The sample zip holds one file per sequence and scores as a complete entry.
    let sample = app.get("/tracks/lidar/sample.zip", None).await;
    assert_eq!(sample.status, StatusCode::OK);
    assert_eq!(
        sample.headers["content-disposition"],
        "attachment; filename=\"lidar-sample.zip\""
    );
    let mut zip = zip::ZipArchive::new(std::io::Cursor::new(sample.body.clone())).expect("zip");
    let mut names: Vec<String> = (0..zip.len())
        .map(|i| zip.by_index(i).expect("entry").name().to_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "cave-01.txt",
            "long-corridor.txt",
            "multi-floor.txt",
            "sim-tunnel.txt",
            "urban-night.txt"
        ]
    );
    let (token, _) = app.team("newcomer", "Newcomers").await;
    let r = app
        .multipart(
            "/api/v1/tracks/lidar/submissions",
            Some(&token),
            Multipart::default().file("file", "lidar-sample.zip", &sample.body),
            &[],
        )
        .await;
    assert_eq!(r.status, StatusCode::ACCEPTED, "{}", r.text());
    let id = r.id();
    app.drain().await;
    let done = app.submission(&id, &token).await;
    assert_eq!(done["status"], "done", "{done}");
    assert_eq!(done["complete"], true);
    // A track of real data gets a layout sample, built from its slugs alone.
    let org = app.organiser().await;
    app.standard_track(&org, json!({})).await;
    let layout = app.get("/tracks/t/sample.zip", None).await;
    let mut zip = zip::ZipArchive::new(std::io::Cursor::new(layout.body)).expect("zip");
    assert_eq!(zip.len(), 2);
    let mut text = String::new();
    std::io::Read::read_to_string(&mut zip.by_name("fr1.txt").expect("fr1"), &mut text)
        .expect("text");
    assert!(
        text.contains("placeholder") && text.ends_with("0.2 0.2 0.0 0.0 0.0 0.0 0.0 1.0\n"),
        "{text}"
    );
    assert!(!text.contains("1305031"), "nothing of the ground truth");
}

#[tokio::test]
async fn the_challenge_s_texts_render_sanitised_and_its_timeline_is_checked_and_sorted() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    app.standard_track(&org, json!({})).await;
    let attack = "**bold** <script>alert(1)</script> [x](javascript:alert(1)) <img src=x onerror=alert(1)> <a href=\"https://e.example\" onclick=\"alert(1)\">e</a>";
    let day = 86_400_000;
    let r = app
        .json(
            "PATCH",
            "/api/v1/challenge",
            Some(&org),
            json!({
                "name": "SubT-MRS SLAM Challenge",
                "overview": format!("# Welcome\n\n{attack}"),
                "rules": "1. One account per team.\n2. No ground truth.",
                "evaluation": "ATE after **SE(3)** alignment.",
                "submission": "Zip of `<sequence>.txt` files.",
                "timeline": [
                    {"at": slamboard_server::clock::rfc3339(T0 + 10 * day), "title": "Submissions close"},
                    {"at": "2026-03-02T02:00:00+02:00", "title": "Submissions open"},
                ],
            }),
        )
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    let c = r.json();
    assert_eq!(
        c["timeline"][0]["title"], "Submissions open",
        "sorted by time"
    );
    assert_eq!(c["timeline"][0]["at"], "2026-03-02T00:00:00.000Z", "in UTC");
    assert_eq!(app.get("/api/v1/challenge", None).await.json(), c);
    let home = app.get("/", None).await.text();
    assert!(home.contains("<h1>SubT-MRS SLAM Challenge</h1>"), "{home}");
    assert!(home.contains("<strong>bold</strong>") && home.contains("<h1>Welcome</h1>"));
    let lower = home.to_ascii_lowercase();
    for bad in ["<script>alert", "javascript:", "onerror", "onclick", "<img"] {
        assert!(!lower.contains(bad), "{bad} in the home page");
    }
    assert!(home.contains(r#"rel="nofollow noopener noreferrer""#));
    let text = visible(&home);
    assert!(
        text.contains("Next: Submissions open, 2026-03-02 00:00 UTC (in 12 hours)"),
        "{text}"
    );
    assert!(
        text.contains("Timeline 2026-03-02 00:00 UTC (in 12 hours) Submissions open"),
        "{text}"
    );
    let rules = visible(&app.get("/rules", None).await.text());
    assert!(
        rules.contains("One account per team.") && rules.contains("No ground truth."),
        "{rules}"
    );
    let evaluation = app.get("/evaluation", None).await.text();
    assert!(
        evaluation.contains("<strong>SE(3)</strong>")
            && evaluation.contains("<code><span>&lt;sequence&gt;.txt</span></code>"),
        "{evaluation}"
    );
    // Bad input: a line-exact message, nothing saved.
    for (body, needle) in [
        (
            json!({"timeline": [{"at": "next friday", "title": "x"}]}),
            "timeline[0].at",
        ),
        (
            json!({"timeline": [{"at": "2026-03-02T00:00:00Z", "title": ""}]}),
            "timeline[0].title must be 1 to 200",
        ),
        (json!({"name": "x".repeat(201)}), "name must be 1 to 200"),
        (
            json!({"rules": "x".repeat(50_001)}),
            "rules must be at most 50000",
        ),
    ] {
        let r = app
            .json("PATCH", "/api/v1/challenge", Some(&org), body)
            .await;
        assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.text());
        assert!(r.error().1.contains(needle), "{}", r.text());
    }
    let r = app
        .json(
            "PATCH",
            "/api/v1/challenge",
            Some(&org),
            json!({"banner": "x"}),
        )
        .await;
    assert!(r.status.is_client_error(), "unknown fields are refused");
    assert_eq!(
        app.get("/api/v1/challenge", None).await.json(),
        c,
        "unchanged"
    );
    // A track's texts: above its table, sanitised the same way.
    let r = app
        .json(
            "PATCH",
            "/api/v1/tracks/t",
            Some(&org),
            json!({"overview": format!("Tunnels. {attack}"), "rules": "Track rule **A**."}),
        )
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    assert_eq!(r.json()["rules"], "Track rule **A**.");
    let page = app.get("/tracks/t", None).await.text();
    assert!(page.contains(r#"id="track-overview""#) && page.contains("<strong>bold</strong>"));
    assert!(!page.to_ascii_lowercase().contains("<script>alert"));
    assert!(visible(&app.get("/rules", None).await.text()).contains("Track rule A"));
}

#[tokio::test]
async fn rules_must_be_accepted_once_per_team_before_an_upload_where_a_track_requires_it() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app
        .standard_track(&org, json!({"require_rules": true}))
        .await;
    let (a, invite) = app.team("alice", "Alpha").await;
    let r = app.submit(&a, &track, &[("fr1", FR1_EST)], "early").await;
    assert_eq!(r.status, StatusCode::FORBIDDEN, "{}", r.text());
    let (code, message) = r.error();
    assert_eq!(code, "rules_not_accepted");
    assert!(
        message.contains("/api/v1/tracks/t/accept-rules"),
        "{message}"
    );
    assert_eq!(app.count("submissions").await, 0);
    let r = app
        .json("POST", "/api/v1/tracks/t/accept-rules", Some(&a), json!({}))
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    assert_eq!(r.json()["accepted_by"], "alice");
    assert_eq!(
        app.submit(&a, &track, &[("fr1", FR1_EST)], "after")
            .await
            .status,
        StatusCode::ACCEPTED
    );
    // A second member of the team: already accepted, by alice.
    let r = app
        .json(
            "POST",
            "/api/v1/register",
            None,
            json!({"username": "amy", "password": "a-long-password", "team": "Alpha", "invite": invite}),
        )
        .await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
    let amy = app.token("amy", "a-long-password").await;
    let again = app
        .json(
            "POST",
            "/api/v1/tracks/t/accept-rules",
            Some(&amy),
            json!({}),
        )
        .await
        .json();
    assert_eq!(again["accepted_by"], "alice", "the first acceptance counts");
    // Organisers see who accepted when; a team does not.
    let list = app
        .get("/api/v1/tracks/t/rules-acceptances", Some(&org))
        .await
        .json();
    assert_eq!(list.as_array().map(Vec::len), Some(1), "{list}");
    assert_eq!(list[0]["team"], "Alpha");
    assert_eq!(
        app.get("/api/v1/tracks/t/rules-acceptances", Some(&a))
            .await
            .status,
        StatusCode::FORBIDDEN
    );
    // Another team in the browser: the form asks first and is disabled until then.
    app.team("bob", "Beta").await;
    let cookie = app.login_cookie("bob", "a-long-password").await;
    let form = app
        .get_with_cookie("/tracks/t/submit", &cookie)
        .await
        .text();
    assert!(
        form.contains(r#"id="accept-rules""#)
            && form.contains(r#"<fieldset disabled id="submit-fields">"#),
        "{form}"
    );
    let r = app
        .with_headers(
            "POST",
            "/tracks/t/accept-rules",
            &[("cookie", cookie.clone())],
            Some("application/x-www-form-urlencoded"),
            b"accept=yes".to_vec(),
        )
        .await;
    assert_eq!(r.status, StatusCode::SEE_OTHER);
    let form = app
        .get_with_cookie("/tracks/t/submit", &cookie)
        .await
        .text();
    assert!(
        form.contains("Rules accepted for your team.") && form.contains(r#"id="rules-accepted""#)
    );
    assert!(!form.contains("<fieldset disabled"), "the form is open now");
    let admin = app
        .get_with_cookie(
            "/admin/tracks/t",
            &app.login_cookie("org", "organiser-password").await,
        )
        .await
        .text();
    assert!(
        visible(&admin).contains("Rules accepted Team Accepted by When Alpha alice"),
        "{}",
        visible(&admin)
    );
}

/// Track `slug` (`settings` besides its slug, name and a close in 10 days) with a public
/// sequence fr1 and a private one fr2, as organiser `org` makes it.
async fn split_track(app: &TestApp, org: &str, slug: &str, name: &str, settings: Value) {
    let closes = slamboard_server::clock::rfc3339(T0 + 10 * 86_400_000);
    let mut track = json!({"slug": slug, "name": name, "closes_at": closes});
    if let (Some(t), Some(extra)) = (track.as_object_mut(), settings.as_object()) {
        t.extend(extra.clone());
    }
    let r = app.create_track(org, track).await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
    app.add_sequence(
        org,
        slug,
        "fr1",
        "geometric",
        "freiburg1_xyz-groundtruth.txt",
    )
    .await;
    let form = Multipart::default()
        .text("slug", "fr2")
        .text("category", "visual")
        .text("split", "private")
        .file(
            "file",
            "gt.txt",
            &std::fs::read(data("fr2_desk_groundtruth.txt")).expect("gt"),
        );
    let r = app
        .multipart(
            &format!("/api/v1/tracks/{slug}/sequences"),
            Some(org),
            form,
            &[],
        )
        .await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
}

/// What a team and visitors see of one submission before the reveal, on two tracks (the
/// team's chosen entry on `s`, its newest on `l`), each with a public and a private sequence:
/// the probe fails on the public sequence and, as `private_scores` says, scores or fails on
/// the private one. Ids, the address and nothing else are normalised.
async fn split_probe(private_scores: bool, tag: &str) -> Vec<(String, String)> {
    let app = TestApp::with_mail().await;
    let org = app.organiser().await;
    for (slug, counted) in [("s", "selected"), ("l", "latest")] {
        let name = slug.to_uppercase();
        split_track(&app, &org, slug, &name, json!({"counted_entry": counted})).await;
    }
    let email = format!("alice-{tag}@example.org");
    let r = app
        .register("alice", json!({"team": "Alpha", "email": email}))
        .await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
    app.send_mail().await;
    let confirm = crate::common::smtp()
        .mails_to(&email)
        .into_iter()
        .find_map(|m| m.link("/verify/"))
        .expect("a confirmation link");
    assert_eq!(app.get(&confirm, None).await.status, StatusCode::OK);
    let team = app.token("alice", "a-long-password").await;
    let n = json!({"notifications": {"results": true, "deadlines": false, "announcements": false}});
    assert_eq!(
        app.json("PATCH", "/api/v1/account", Some(&team), n)
            .await
            .status,
        StatusCode::OK
    );
    let far = "1000.0 0 0 0 0 0 0 1\n1001.0 1 0 0 0 0 0 1\n1002.0 2 1 0 0 0 0 1\n";
    let fr2 = std::fs::read(data(FR2_EST)).expect("est");
    let mut ids = Vec::new();
    for slug in ["s", "l"] {
        // A scored submission first, then the probe.
        let base = app
            .submit(&team, slug, &[("fr1", FR1_EST), ("fr2", FR2_EST)], "base")
            .await
            .id();
        app.clock.advance(1000);
        let private: &[u8] = if private_scores { &fr2 } else { far.as_bytes() };
        let form = Multipart::default()
            .text("method", "probe")
            .file("file", "fr1.txt", far.as_bytes())
            .file("file", "fr2.txt", private);
        let r = app
            .multipart(
                &format!("/api/v1/tracks/{slug}/submissions"),
                Some(&team),
                form,
                &[],
            )
            .await;
        assert_eq!(r.status, StatusCode::ACCEPTED, "{}", r.text());
        ids.push((base, r.id()));
        app.clock.advance(1000);
    }
    app.drain().await;
    app.send_mail().await;
    let (s_probe, l_probe) = (ids[0].1.clone(), ids[1].1.clone());
    let org_view = app.submission(&s_probe, &org).await;
    assert_eq!(
        org_view["sequences"]["fr2"]["status"],
        if private_scores { "done" } else { "failed" },
        "the probe's private outcome, as organisers see it: {org_view}"
    );
    let normalise = |text: String| {
        let mut t = text.replace(&email, "ADDRESS");
        for (i, (base, probe)) in ids.iter().enumerate() {
            t = t.replace(base.as_str(), &format!("BASE{i}"));
            t = t.replace(&base[..8], &format!("BASE{i}"));
            t = t.replace(probe.as_str(), &format!("PROBE{i}"));
            t = t.replace(&probe[..8], &format!("PROBE{i}"));
        }
        t
    };
    let cookie = app.login_cookie("alice", "a-long-password").await;
    let mut seen = Vec::new();
    let mut look = |what: &str, answer: String| seen.push((what.to_owned(), normalise(answer)));
    for probe in [&s_probe, &l_probe] {
        look(
            "submission JSON",
            app.get(&format!("/api/v1/submissions/{probe}"), Some(&team))
                .await
                .text(),
        );
        look(
            "submission page",
            app.get_with_cookie(&format!("/submissions/{probe}"), &cookie)
                .await
                .text(),
        );
    }
    look(
        "list JSON",
        app.get("/api/v1/submissions", Some(&team)).await.text(),
    );
    look(
        "list page",
        app.get_with_cookie("/submissions", &cookie).await.text(),
    );
    let select = app
        .json(
            "PATCH",
            &format!("/api/v1/submissions/{s_probe}"),
            Some(&team),
            json!({"selected": true}),
        )
        .await;
    look("select", format!("{} {}", select.status, select.text()));
    for slug in ["s", "l"] {
        for format in ["json", "csv", "latex"] {
            look(
                &format!("leaderboard {slug} {format}"),
                app.get(
                    &format!("/api/v1/tracks/{slug}/leaderboard?format={format}"),
                    None,
                )
                .await
                .text(),
            );
        }
        look(
            &format!("track page {slug}"),
            app.get(&format!("/tracks/{slug}"), None).await.text(),
        );
        look(
            &format!("track JSON {slug}"),
            app.get(&format!("/api/v1/tracks/{slug}"), None)
                .await
                .text(),
        );
    }
    look("home", app.get("/", None).await.text());
    let mut metrics: Vec<String> = app
        .get("/metrics", None)
        .await
        .text()
        .lines()
        .filter(|l| !l.contains("http") && !l.contains("duration") && !l.starts_with('#'))
        .map(str::to_owned)
        .collect();
    metrics.sort();
    look("metrics", metrics.join("\n"));
    let mut mails: Vec<String> = crate::common::smtp()
        .mails_to(&email)
        .into_iter()
        .filter(|m| !m.subject.contains("confirm"))
        .map(|m| {
            // The unsubscribe links carry a random per-user key.
            let body: Vec<&str> = m
                .body
                .split_whitespace()
                .map(|w| {
                    if w.contains("/unsubscribe/") {
                        "UNSUBSCRIBE"
                    } else {
                        w
                    }
                })
                .collect();
            normalise(format!("{}\n{}", m.subject, body.join(" ")))
        })
        .collect();
    mails.sort();
    look("mails", mails.join("\n---\n"));
    seen
}

/// The bit that leaked before: whether a private sequence scored. Two teams' submissions
/// that differ only in that (the public sequence fails in both) get byte-identical answers,
/// apart from ids, on every route a team or visitor has (the submission, the lists, the
/// selection, every export and page of both tracks, the home page), in the metrics a visitor
/// reads and in the result mails.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_private_sequence_that_scores_and_one_that_fails_look_the_same_before_the_reveal() {
    let scored = split_probe(true, "a").await;
    let failed = split_probe(false, "b").await;
    assert_eq!(scored.len(), failed.len());
    for ((what, a), (_, b)) in scored.iter().zip(&failed) {
        if a != b {
            let at = a.bytes().zip(b.bytes()).take_while(|(x, y)| x == y).count();
            let from = at.saturating_sub(200);
            panic!(
                "{what} tells whether the private sequence scored:\n scored: ...{}\n failed: ...{}",
                &a[from..(at + 200).min(a.len())],
                &b[from..(at + 200).min(b.len())]
            );
        }
    }
}

#[tokio::test]
async fn announcements_are_listed_where_they_belong_and_served_as_an_atom_feed() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    app.standard_track(&org, json!({})).await;
    app.create_track(
        &org,
        json!({"slug": "h", "name": "Hidden", "visibility": "hidden"}),
    )
    .await;
    let post = async |body: Value| {
        app.json("POST", "/api/v1/announcements", Some(&org), body)
            .await
    };
    let all =
        post(json!({"title": "Welcome", "body": "Read the **rules**. <script>x()</script>"})).await;
    assert_eq!(all.status, StatusCode::CREATED, "{}", all.text());
    let t = post(json!({"title": "fr2 fixed", "body": "New GT for fr2.", "track": "t"})).await;
    assert_eq!(t.json()["track"], "t");
    post(json!({"title": "Secret track news", "body": "x", "track": "h"})).await;
    assert_eq!(
        post(json!({"title": "", "body": "x"})).await.status,
        StatusCode::UNPROCESSABLE_ENTITY
    );
    assert_eq!(
        post(json!({"title": "x", "body": "x", "track": "nope"}))
            .await
            .status,
        StatusCode::NOT_FOUND
    );
    let titles = |v: Value| -> Vec<String> {
        v.as_array()
            .expect("list")
            .iter()
            .filter_map(|a| a["title"].as_str().map(str::to_owned))
            .collect()
    };
    assert_eq!(
        titles(app.get("/api/v1/announcements", None).await.json()),
        ["fr2 fixed", "Welcome"],
        "newest first; nothing of a hidden track"
    );
    assert_eq!(
        titles(app.get("/api/v1/announcements", Some(&org)).await.json()).len(),
        3
    );
    assert_eq!(
        titles(app.get("/api/v1/announcements?track=t", None).await.json()),
        ["fr2 fixed", "Welcome"]
    );
    let home = app.get("/", None).await.text();
    assert!(
        home.contains("Welcome")
            && home.contains("<strong>rules</strong>")
            && !home.contains("<script>x()")
    );
    assert!(
        app.get("/tracks/t", None)
            .await
            .text()
            .contains("New GT for fr2.")
    );
    // The feed: Atom that a reader parses, with the public announcements only.
    let r = app.get("/announcements.atom", None).await;
    assert_eq!(r.status, StatusCode::OK);
    assert!(
        r.headers["content-type"]
            .to_str()
            .unwrap_or("")
            .starts_with("application/atom+xml")
    );
    let feed = atom_syndication::Feed::read_from(&r.body[..]).expect("an Atom feed");
    let entries: Vec<&str> = feed.entries().iter().map(|e| e.title().as_str()).collect();
    assert_eq!(entries, ["fr2 fixed", "Welcome"]);
    let welcome = &feed.entries()[1];
    // Its id and link are its place on the announcements page, which has that anchor; the
    // organisers are its author; relative links resolve against the site.
    let anchor = format!("a-{}", all.json()["id"]);
    assert!(
        welcome.id().starts_with("http://")
            && welcome.id().ends_with(&format!("/announcements#{anchor}")),
        "{}",
        welcome.id()
    );
    // Its link is its own page.
    let own = format!("/announcements/{}", all.json()["id"]);
    assert!(
        welcome
            .links()
            .iter()
            .any(|l| l.rel() == "alternate" && l.href().ends_with(&own)),
        "{:?}",
        welcome.links()
    );
    assert!(
        welcome
            .authors()
            .first()
            .is_some_and(|a| a.name().starts_with("The organisers of ")),
        "{:?}",
        welcome.authors()
    );
    assert!(
        welcome
            .content()
            .and_then(|c| c.base())
            .is_some_and(|b| b.starts_with("http://"))
    );
    let page = app.get("/announcements", None).await;
    assert_eq!(page.status, StatusCode::OK);
    let page = page.text();
    assert!(
        page.contains(&format!("id=\"{anchor}\""))
            && page.contains("fr2 fixed")
            && page.contains("Welcome"),
        "{page}"
    );
    let html = welcome.content().and_then(|c| c.value()).unwrap_or("");
    assert!(
        html.contains("<strong>rules</strong>") && !html.contains("<script"),
        "{html}"
    );
    assert!(feed.links().iter().any(|l| l.rel() == "self"));
    // Deleted: gone from the list and the feed.
    let id = all.json()["id"].as_i64().expect("id");
    let r = app
        .raw(
            "DELETE",
            &format!("/api/v1/announcements/{id}"),
            Some(&org),
            "application/json",
            Vec::new(),
        )
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    assert_eq!(
        titles(app.get("/api/v1/announcements", None).await.json()),
        ["fr2 fixed"]
    );
}

#[tokio::test]
async fn before_the_reveal_nothing_of_a_private_sequence_reaches_a_team_or_visitor() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let day = 86_400_000;
    // (The close, and so the reveal, in 10 days: `split_track`'s.)
    let closes = slamboard_server::clock::rfc3339(T0 + 10 * day);
    split_track(&app, &org, "t", "Split", json!({"diagnostics": "full"})).await;
    let (a, _) = app.team("alice", "Alpha").await;
    let (b, _) = app.team("bob", "Beta").await;
    let sa = app
        .submit(&a, "t", &[("fr1", FR1_EST), ("fr2", FR2_EST)], "both")
        .await
        .id();
    // Beta uploads only the private sequence, far from its stamps: it fails to evaluate.
    let far = "1000.0 0 0 0 0 0 0 1\n1001.0 1 0 0 0 0 0 1\n1002.0 2 1 0 0 0 0 1\n";
    let sb = app
        .multipart(
            "/api/v1/tracks/t/submissions",
            Some(&b),
            Multipart::default().file("file", "fr2.txt", far.as_bytes()),
            &[],
        )
        .await
        .id();
    app.drain().await;
    // What organisers know: the private numbers and failure.
    let org_view = app.submission(&sa, &org).await;
    let private_ate = org_view["sequences"]["fr2"]["ate"]
        .as_f64()
        .expect("fr2 scored");
    let private_rp = org_view["sequences"]["fr2"]["r_p"]
        .as_f64()
        .expect("fr2 R_p");
    assert_eq!(app.submission(&sb, &org).await["status"], "failed");
    // Every sequence is listed with its split: teams upload them all.
    let listed = app.get("/api/v1/tracks/t", Some(&a)).await.json();
    assert_eq!(listed["sequences"][1]["split"], "private");
    assert_eq!(listed["reveal_at"], closes.as_str());
    // The leaderboard in every form: the public sequences only, and says so.
    let lb = app.get("/api/v1/tracks/t/leaderboard", None).await.json();
    assert_eq!(lb["phase"], "public");
    assert_eq!(lb["sequences"], json!(["fr1"]));
    assert!(
        lb["rows"]
            .as_array()
            .expect("rows")
            .iter()
            .all(|r| r["sequences"].get("fr2").is_none())
    );
    assert_eq!(
        lb["rows"][0]["complete"], true,
        "complete on the public sequences"
    );
    let csv = app
        .get("/api/v1/tracks/t/leaderboard?format=csv", None)
        .await
        .text();
    assert!(
        !csv.contains("fr2")
            && csv
                .lines()
                .next()
                .expect("header")
                .ends_with(",phase,ate_rank_ub,robustness_rank_ub")
    );
    let tex = app
        .get("/api/v1/tracks/t/leaderboard?format=latex", None)
        .await
        .text();
    assert!(!tex.contains("fr2") && tex.contains("% phase: public"));
    let r = app
        .get("/api/v1/tracks/t/leaderboard?phase=final", None)
        .await;
    assert_eq!(r.status, StatusCode::FORBIDDEN);
    assert!(
        r.error().1.contains("opens at 2026-03-11 12:00 UTC"),
        "{}",
        r.text()
    );
    // A page asked for the final table before the reveal shows the public one and says why.
    let page = app.get("/tracks/t?phase=final", None).await;
    assert_eq!(page.status, StatusCode::OK);
    let shown = visible(&page.text());
    assert!(
        shown.contains("The final leaderboard of track 't' opens at 2026-03-11 12:00 UTC; below is the public leaderboard."),
        "{shown}"
    );
    assert!(!shown.contains("fr2"), "still no private sequence: {shown}");
    let a_cookie = app.login_cookie("alice", "a-long-password").await;
    let b_cookie = app.login_cookie("bob", "a-long-password").await;
    let mut seen = vec![
        serde_json::to_string(&lb).expect("json"),
        csv,
        tex,
        app.get("/tracks/t", None).await.text(),
        app.get_with_cookie("/tracks/t", &a_cookie).await.text(),
        app.get_with_cookie(&format!("/tracks/t/entries/{sa}"), &a_cookie)
            .await
            .text(),
        app.get_with_cookie(&format!("/submissions/{sa}"), &a_cookie)
            .await
            .text(),
        app.get_with_cookie(&format!("/submissions/{sb}"), &b_cookie)
            .await
            .text(),
        app.get_with_cookie("/submissions", &a_cookie).await.text(),
        app.get("/api/v1/submissions", Some(&a)).await.text(),
        app.get("/", None).await.text(),
    ];
    // Both submission pages name the track and say alike that a private sequence is held back,
    // whether it scored or failed.
    for page in [&seen[6], &seen[7]] {
        let shown = visible(page);
        assert!(
            shown.contains("on Split"),
            "the heading names the track: {shown}"
        );
        assert!(
            shown.contains(
                "1 private sequence is scored too; its results are shown from 2026-03-11 12:00 UTC"
            ),
            "{shown}"
        );
    }
    // The team's own submission: public sequences only, the private failure withheld.
    let mine = app.submission(&sa, &a).await;
    assert_eq!(
        mine["sequences"]
            .as_object()
            .map(|o| o.keys().cloned().collect::<Vec<_>>()),
        Some(vec!["fr1".to_owned()])
    );
    let theirs = app.submission(&sb, &b).await;
    assert_eq!(
        theirs["status"], "done",
        "a private sequence's failure is not told: {theirs}"
    );
    assert_eq!(theirs["error"], Value::Null);
    assert!(theirs["sequences"].get("fr2").is_none());
    seen.push(mine.to_string());
    seen.push(theirs.to_string());
    for text in &seen {
        assert!(
            !text.contains("fr2 done") && !text.contains(r#""fr2":{"#),
            "fr2 results in {}",
            &text[..text.len().min(300)]
        );
        for n in [
            format!("{private_ate:.3}"),
            format!("{private_rp:.3}"),
            format!("{private_ate}"),
        ] {
            assert!(
                !text.contains(&n),
                "the private number {n} in {}",
                &text[..text.len().min(300)]
            );
        }
    }
    assert!(seen[4].contains(r#"id="phase-note""#) && seen[4].contains("final from"));
    // Organisers see the final leaderboard at any time.
    let final_org = app
        .get("/api/v1/tracks/t/leaderboard?phase=final", Some(&org))
        .await
        .json();
    assert_eq!(final_org["sequences"], json!(["fr1", "fr2"]));
    // After the reveal: the final leaderboard by default, the public one on request.
    app.clock.set(T0 + 10 * day + 1);
    let lb = app.get("/api/v1/tracks/t/leaderboard", None).await.json();
    assert_eq!(lb["phase"], "final");
    assert_eq!(lb["sequences"], json!(["fr1", "fr2"]));
    let fr2 = lb["rows"][0]["sequences"]["fr2"]["ate"]
        .as_f64()
        .expect("fr2 shown");
    assert!(
        (fr2 - private_ate).abs() < 1e-12,
        "full track: full precision"
    );
    let public = app
        .get("/api/v1/tracks/t/leaderboard?phase=public", None)
        .await
        .json();
    assert_eq!(public["sequences"], json!(["fr1"]));
    assert_eq!(
        app.submission(&sb, &b).await["status"],
        "failed",
        "now told"
    );
    assert!(app.submission(&sa, &a).await["sequences"]["fr2"]["ate"].is_number());
    // A final ranking on the private sequences only.
    app.json(
        "PATCH",
        "/api/v1/tracks/t",
        Some(&org),
        json!({"final_ranking": "private"}),
    )
    .await;
    let lb = app.get("/api/v1/tracks/t/leaderboard", None).await.json();
    assert_eq!(lb["sequences"], json!(["fr2"]));
    let page = app.get("/tracks/t", None).await.text();
    assert!(
        page.contains("ranked on the private sequences"),
        "the page says what it ranks"
    );
}

#[tokio::test]
async fn teams_select_their_final_entries_up_to_max_selected_until_the_close() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let day = 86_400_000;
    let closes = slamboard_server::clock::rfc3339(T0 + 5 * day);
    let track = app
        .standard_track(
            &org,
            json!({"counted_entry": "selected", "max_selected": 2, "closes_at": closes, "daily_limit": null}),
        )
        .await;
    let (a, _) = app.team("alice", "Alpha").await;
    // Three of Alpha's: the best one (both sequences), a worse one (fr1 only) and another.
    let best = app
        .submit(&a, &track, &[("fr1", FR1_EST), ("fr2", FR2_EST)], "best")
        .await
        .id();
    let worse = app
        .submit(&a, &track, &[("fr1", FR1_EST)], "worse")
        .await
        .id();
    let third = app
        .submit(&a, &track, &[("fr1", FR1_EST)], "third")
        .await
        .id();
    app.drain().await;
    let counted = || async {
        app.get("/api/v1/tracks/t/leaderboard", None).await.json()["rows"][0]["submission_id"]
            .as_str()
            .map(str::to_owned)
    };
    assert_eq!(
        counted().await.as_deref(),
        Some(best.as_str()),
        "none selected: the best"
    );
    let select = |id: String, on: bool| {
        let a = a.clone();
        let app = &app;
        async move {
            app.json(
                "PATCH",
                &format!("/api/v1/submissions/{id}"),
                Some(&a),
                json!({"selected": on}),
            )
            .await
        }
    };
    let r = select(worse.clone(), true).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    assert_eq!(r.json()["selected"], true);
    assert_eq!(
        counted().await.as_deref(),
        Some(worse.as_str()),
        "the selected one counts, though worse"
    );
    assert_eq!(app.submission(&worse, &a).await["selected"], true);
    assert_eq!(select(third.clone(), true).await.status, StatusCode::OK);
    let over = select(best.clone(), true).await;
    assert_eq!(over.status, StatusCode::CONFLICT);
    assert!(
        over.error().1.contains("selected 2 of at most 2"),
        "{}",
        over.text()
    );
    assert_eq!(select(third.clone(), false).await.status, StatusCode::OK);
    assert_eq!(select(best.clone(), true).await.status, StatusCode::OK);
    assert_eq!(
        counted().await.as_deref(),
        Some(best.as_str()),
        "the best of the selected"
    );
    // The organiser's flags and a team's selection do not mix, and are each one's own.
    let mixed = app
        .json(
            "PATCH",
            &format!("/api/v1/submissions/{best}"),
            Some(&org),
            json!({"selected": true}),
        )
        .await;
    assert_eq!(
        mixed.status,
        StatusCode::FORBIDDEN,
        "an organiser has no team to select for"
    );
    let flag = app
        .json(
            "PATCH",
            &format!("/api/v1/submissions/{best}"),
            Some(&a),
            json!({"flagged": true}),
        )
        .await;
    assert_eq!(flag.status, StatusCode::FORBIDDEN);
    // The page says what is selected and until when.
    let cookie = app.login_cookie("alice", "a-long-password").await;
    let page = visible(&app.get_with_cookie("/submissions", &cookie).await.text());
    assert!(page.contains("Final selection on t : 2 of at most 2 selected; it can change until 2026-03-06 12:00 UTC (in 5 days)"), "{page}");
    // After the close the selection is fixed.
    app.clock.set(T0 + 5 * day);
    let late = select(worse.clone(), false).await;
    assert_eq!(late.status, StatusCode::CONFLICT);
    assert!(
        late.error().1.contains("closed at 2026-03-06 12:00 UTC"),
        "{}",
        late.text()
    );
}

#[tokio::test]
async fn post_challenge_submissions_are_ranked_apart_and_a_freeze_holds_the_public_table() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let hour = 3_600_000;
    let closes = slamboard_server::clock::rfc3339(T0 + 48 * hour);
    let track = app
        .standard_track(
            &org,
            json!({"closes_at": closes, "post_challenge": true, "freeze_hours": 24, "daily_limit": null}),
        )
        .await;
    let (a, _) = app.team("alice", "Alpha").await;
    let (b, _) = app.team("bob", "Beta").await;
    app.submit(&a, &track, &[("fr1", FR1_EST)], "early").await;
    app.drain().await;
    // In the last 24 hours: Beta's entry is scored and Beta sees it, the public table does not.
    app.clock.set(T0 + 30 * hour);
    let late = app
        .submit(&b, &track, &[("fr1", FR1_EST), ("fr2", FR2_EST)], "late")
        .await
        .id();
    app.drain().await;
    assert_eq!(app.submission(&late, &b).await["status"], "done");
    let lb = app.get("/api/v1/tracks/t/leaderboard", None).await.json();
    assert_eq!(lb["frozen"], true);
    assert_eq!(lb["rows"].as_array().map(Vec::len), Some(1), "frozen: {lb}");
    let page = app.get("/tracks/t", None).await.text();
    assert!(page.contains(r#"id="frozen""#), "the page says so");
    let org_lb = app
        .get("/api/v1/tracks/t/leaderboard", Some(&org))
        .await
        .json();
    assert_eq!(
        org_lb["rows"].as_array().map(Vec::len),
        Some(2),
        "organisers see it all"
    );
    // After the close: the table has both; a new submission is accepted and ranked apart.
    app.clock.set(T0 + 48 * hour);
    let after = app
        .submit(&a, &track, &[("fr1", FR1_EST), ("fr2", FR2_EST)], "after")
        .await;
    assert_eq!(after.status, StatusCode::ACCEPTED, "{}", after.text());
    let after = after.id();
    app.drain().await;
    let mine = app.submission(&after, &a).await;
    assert_eq!(mine["post_challenge"], true);
    let lb = app.get("/api/v1/tracks/t/leaderboard", None).await.json();
    assert_eq!(lb["frozen"], false);
    let official: Vec<&str> = lb["rows"]
        .as_array()
        .expect("rows")
        .iter()
        .filter_map(|r| r["method"].as_str())
        .collect();
    assert_eq!(
        official,
        ["late", "early"],
        "the post-challenge entry is not in the official table"
    );
    assert_eq!(lb["post_challenge"][0]["method"], "after");
    assert!(
        !app.get("/api/v1/tracks/t/leaderboard?format=csv", None)
            .await
            .text()
            .contains(",after,")
    );
    let page = visible(&app.get("/tracks/t", None).await.text());
    assert!(
        page.contains("After the deadline") && page.contains("after"),
        "{page}"
    );
    // Without post_challenge, a late upload is refused as before.
    app.json(
        "PATCH",
        "/api/v1/tracks/t",
        Some(&org),
        json!({"post_challenge": false}),
    )
    .await;
    assert_eq!(
        app.submit(&a, &track, &[("fr1", FR1_EST)], "refused")
            .await
            .status,
        StatusCode::CONFLICT
    );
}

#[tokio::test]
async fn a_malformed_query_or_path_is_a_400_in_the_error_envelope_or_the_error_page() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    app.standard_track(&org, json!({})).await;
    for (path, names) in [
        ("/api/v1/audit?limit=ten", "limit"),
        ("/api/v1/queue?state=nope", "state"),
        (
            "/api/v1/tracks/t/leaderboard?format=csv&format=json",
            "format",
        ),
        ("/api/v1/tokens/abc", "abc"),
    ] {
        let method = if path.starts_with("/api/v1/tokens/") {
            "DELETE"
        } else {
            "GET"
        };
        let bearer = [("authorization", format!("Bearer {org}"))];
        let r = app
            .with_headers(method, path, &bearer, None, Vec::new())
            .await;
        assert_eq!(r.status, StatusCode::BAD_REQUEST, "{path}: {}", r.text());
        let (code, message) = r.error();
        assert_eq!(code, "bad_request", "{path}");
        assert!(message.contains(names), "{path}: {message}");
    }
    // Who may not use the route is told so first, before its query is read.
    assert_eq!(
        app.get("/api/v1/audit?limit=ten", None).await.status,
        StatusCode::UNAUTHORIZED
    );
    // A page answers with its error page.
    let cookie = app.login_cookie("org", "organiser-password").await;
    let page = app
        .get_with_cookie("/admin/audit?before=yesterday", &cookie)
        .await;
    assert_eq!(page.status, StatusCode::BAD_REQUEST);
    assert!(
        page.headers
            .get("content-type")
            .is_some_and(|v| v.as_bytes().starts_with(b"text/html")),
        "{:?}",
        page.headers
    );
    assert!(page.text().contains("before"), "{}", page.text());
}

#[tokio::test]
async fn a_team_withdraws_its_own_submission_from_the_table_and_puts_it_back() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app.standard_track(&org, json!({})).await;
    let (alice, _) = app.team("alice", "Alpha").await;
    let (bob, _) = app.team("bob", "Beta").await;
    let sample = app
        .submit(
            &alice,
            &track,
            &[("fr1", FR1_EST), ("fr2", FR2_EST)],
            "tried-the-sample",
        )
        .await
        .id();
    app.submit(
        &bob,
        &track,
        &[("fr1", FR1_EST), ("fr2", FR2_EST)],
        "BetaSLAM",
    )
    .await;
    assert_eq!(app.drain().await, 2);
    let methods = || async {
        let lb = app
            .get(&format!("/api/v1/tracks/{track}/leaderboard"), None)
            .await
            .json();
        lb["rows"]
            .as_array()
            .expect("rows")
            .iter()
            .filter_map(|r| r["method"].as_str().map(str::to_owned))
            .collect::<Vec<_>>()
    };
    assert_eq!(methods().await.len(), 2);
    let cookie = app.login_cookie("alice", "a-long-password").await;
    let withdraw = |value: &'static str| {
        let (app, cookie, sample) = (&app, cookie.clone(), sample.clone());
        async move {
            app.with_headers(
                "POST",
                &format!("/submissions/{sample}/withdraw"),
                &[("cookie", cookie)],
                Some("application/x-www-form-urlencoded"),
                format!("withdrawn={value}").into_bytes(),
            )
            .await
        }
    };
    // Another team cannot touch it.
    let bobs = app.login_cookie("bob", "a-long-password").await;
    let r = app
        .with_headers(
            "POST",
            &format!("/submissions/{sample}/withdraw"),
            &[("cookie", bobs)],
            Some("application/x-www-form-urlencoded"),
            b"withdrawn=true".to_vec(),
        )
        .await;
    assert_eq!(r.status, StatusCode::NOT_FOUND);
    assert_eq!(methods().await.len(), 2);
    // Its team withdraws it: gone from the table, still its team's, said so on its page.
    assert_eq!(withdraw("true").await.status, StatusCode::SEE_OTHER);
    assert_eq!(methods().await, ["BetaSLAM"]);
    let mine = app.submission(&sample, &alice).await;
    assert_eq!(
        (mine["status"].as_str(), mine["withdrawn"].as_bool()),
        (Some("done"), Some(true))
    );
    let page = visible(
        &app.get_with_cookie(&format!("/submissions/{sample}"), &cookie)
            .await
            .text(),
    );
    assert!(
        page.contains("Withdrawn from the leaderboard") && page.contains("withdrawn by the team"),
        "{page}"
    );
    assert!(page.contains("Put it back on the leaderboard"), "{page}");
    // And puts it back.
    assert_eq!(withdraw("false").await.status, StatusCode::SEE_OTHER);
    assert_eq!(methods().await.len(), 2);
    let mine = app.submission(&sample, &alice).await;
    assert!(
        mine.get("withdrawn").is_none(),
        "absent unless withdrawn: {mine}"
    );
}

/// A worker token limited to tracks claims those tracks' jobs only; every worker, database or
/// HTTP, is in the registry by its own name with the job in hand, and shown quiet once it has
/// not been heard of for half a lease; the queue page lists them by name.
#[tokio::test]
async fn workers_are_listed_by_name_limited_to_their_tracks_and_shown_quiet_before_the_lease_ends()
{
    let app = TestApp::with_config(|c| c.in_process_worker = false).await;
    let org = app.organiser().await;
    let t = app.standard_track(&org, json!({})).await;
    assert_eq!(
        app.create_track(&org, json!({"slug": "u", "name": "U track"}))
            .await
            .status,
        StatusCode::CREATED
    );
    let r = app
        .add_sequence(
            &org,
            "u",
            "fr1",
            "geometric",
            "freiburg1_xyz-groundtruth.txt",
        )
        .await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
    let (a, _) = app.team("alice", "Alpha").await;
    // The older job is on t, the newer on u.
    let on_t = app
        .submit(&a, &t, &[("fr1", FR1_EST), ("fr2", FR2_EST)], "on-t")
        .await
        .id();
    app.clock.advance(1000);
    let on_u = app.submit(&a, "u", &[("fr1", FR1_EST)], "on-u").await.id();
    // A token for an unknown track is refused; one for u takes u's job though t's is older.
    let create = |body: Value| app.json("POST", "/api/v1/worker-tokens", Some(&org), body);
    let r = create(json!({"name": "lab", "tracks": ["nope"]})).await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.text());
    assert!(
        r.text().contains("there is no track 'nope'"),
        "{}",
        r.text()
    );
    let r = create(json!({"name": "lab", "tracks": ["u"]})).await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
    let limited = r.json()["token"].as_str().expect("token").to_owned();
    let listed = app.get("/api/v1/worker-tokens", Some(&org)).await.json();
    assert_eq!(listed[0]["tracks"], "u", "{listed}");
    let claim = |token: &str, name: &str, query: &str| {
        let headers = vec![
            ("authorization", format!("Bearer {token}")),
            ("x-slamboard-worker", name.to_owned()),
            ("x-slamboard-worker-started", (T0 - 5000).to_string()),
            ("x-slamboard-worker-version", "9.9.9".to_owned()),
        ];
        let (app, path) = (&app, format!("/api/v1/worker/claim{query}"));
        async move {
            app.with_headers(
                "POST",
                &path,
                &headers,
                Some("application/json"),
                Vec::new(),
            )
            .await
        }
    };
    // Asking for a track outside the token's is refused.
    let r = claim(&limited, "gpu-box-1", "?tracks=t").await;
    assert_eq!(r.status, StatusCode::FORBIDDEN, "{}", r.text());
    let r = claim(&limited, "gpu-box-1", "").await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    assert_eq!(
        r.json()["job"]["submission_id"],
        on_u.as_str(),
        "{}",
        r.text()
    );
    // Nothing else of u: none for it, though t's job waits.
    let r = claim(&limited, "gpu-box-1", "").await;
    assert_eq!(r.json()["job"], Value::Null, "{}", r.text());
    // A database worker limited to t takes t's job.
    let db = slamboard_server::queue::Worker::new(app.state.clone(), "db-worker-1")
        .with_tracks(vec!["t".into()]);
    let c = db.claim().await.expect("claim").expect("t's job");
    assert_eq!(c.submission_id, on_t);
    // The registry: both by name, kind, version, tracks and job.
    let workers = app.get("/api/v1/workers", Some(&org)).await.json();
    let find = |name: &str| {
        workers
            .as_array()
            .expect("list")
            .iter()
            .find(|w| w["name"] == name)
            .cloned()
            .unwrap_or(Value::Null)
    };
    let http = find("gpu-box-1");
    assert_eq!(
        (
            &http["kind"],
            &http["version"],
            &http["tracks"],
            &http["job"],
            &http["quiet"]
        ),
        (
            &json!("http"),
            &json!("9.9.9"),
            &json!(["u"]),
            &Value::Null,
            &json!(false)
        ),
        "{workers}"
    );
    assert_eq!(
        http["started_at"],
        slamboard_server::clock::rfc3339(T0 - 5000)
    );
    let database = find("db-worker-1");
    assert_eq!(
        (&database["kind"], &database["tracks"], &database["job"]),
        (&json!("database"), &json!(["t"]), &json!(on_t)),
        "{workers}"
    );
    // Half a lease without a word: quiet, while its lease still holds.
    let lease_ms = db.lease_ms();
    app.clock.advance(lease_ms / 2 + 1000);
    let workers = app.get("/api/v1/workers", Some(&org)).await.json();
    let quiet: Vec<&str> = workers
        .as_array()
        .expect("list")
        .iter()
        .filter(|w| w["quiet"] == true)
        .filter_map(|w| w["name"].as_str())
        .collect();
    assert_eq!(quiet, ["db-worker-1", "gpu-box-1"], "{workers}");
    assert!(
        db.heartbeat(&c).await.expect("heartbeat"),
        "the lease still holds"
    );
    let page = app
        .get_with_cookie(
            "/admin/queue",
            &app.login_cookie("org", "organiser-password").await,
        )
        .await;
    let shown = visible(&page.text());
    assert!(
        shown.contains("db-worker-1")
            && shown.contains("gpu-box-1")
            && shown.contains("quiet")
            && shown.contains("working"),
        "{shown}"
    );
    // Only organisers see the registry.
    assert_eq!(
        app.get("/api/v1/workers", Some(&a)).await.status,
        StatusCode::FORBIDDEN
    );
    // The admin page's form limits a token too, and names a refused track at its field.
    let cookie = app.login_cookie("org", "organiser-password").await;
    let post = |body: &'static str| {
        let headers = vec![("cookie", cookie.clone())];
        let app = &app;
        async move {
            app.with_headers(
                "POST",
                "/admin/worker-tokens",
                &headers,
                Some("application/x-www-form-urlencoded"),
                body.as_bytes().to_vec(),
            )
            .await
        }
    };
    let r = post("name=page-box&tracks=t%2C+nope").await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY);
    let shown = visible(&r.text());
    assert!(shown.contains("there is no track 'nope'"), "{shown}");
    assert_eq!(
        post("name=page-box&tracks=t%2C+u").await.status,
        StatusCode::SEE_OTHER
    );
    let listed = app.get("/api/v1/worker-tokens", Some(&org)).await.json();
    assert_eq!(
        (&listed[0]["name"], &listed[0]["tracks"]),
        (&json!("page-box"), &json!("t,u"))
    );
}

/// A long poll: an HTTP worker waiting in its claim starts a job within a second of the
/// upload, over real TCP.
#[tokio::test]
async fn a_waiting_http_claim_gets_a_job_within_a_second_of_its_upload() {
    let app = TestApp::with_config(|c| c.in_process_worker = false).await;
    let org = app.organiser().await;
    let t = app.standard_track(&org, json!({})).await;
    let (a, _) = app.team("alice", "Alpha").await;
    let token = app.worker_token(&org, json!({"name": "poller"})).await;
    let served = app.serve_tcp().await;
    let url = format!("{}/api/v1/worker/claim?wait_s=8", served.base());
    let waiting = tokio::spawn(async move {
        let started = std::time::Instant::now();
        let r = slamboard_server::outbound::client()
            .post(url)
            .bearer_auth(token)
            .send()
            .await
            .expect("claim");
        let body: Value = r.json().await.expect("json");
        (body, std::time::Instant::now(), started)
    });
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let uploaded = std::time::Instant::now();
    let id = app
        .submit(&a, &t, &[("fr1", FR1_EST), ("fr2", FR2_EST)], "polled")
        .await
        .id();
    let (body, answered, started) = waiting.await.expect("the claim answered");
    assert_eq!(body["job"]["submission_id"], id.as_str(), "{body}");
    assert!(
        answered.duration_since(started) >= Duration::from_millis(1400),
        "it waited"
    );
    let delay = answered.duration_since(uploaded);
    assert!(
        delay < Duration::from_secs(1),
        "the job started {delay:?} after its upload"
    );
}

/// A TUM estimate of the fixtures with x moved by `amplitude` metres, back and forth along
/// the path: a worse estimate than the file's.
fn shaken(file: &str, amplitude: f64) -> Vec<u8> {
    let text = std::fs::read_to_string(data(file)).expect("estimate");
    let mut out = String::new();
    for (i, line) in text.lines().enumerate() {
        let mut fields: Vec<String> = line.split_whitespace().map(str::to_owned).collect();
        if line.starts_with('#') || fields.len() != 8 {
            continue;
        }
        let x: f64 = fields[1].parse().expect("x");
        fields[1] = format!("{:.6}", x + amplitude * (i as f64 * 0.1).sin());
        out.push_str(&fields.join(" "));
        out.push('\n');
    }
    out.into_bytes()
}

/// Submits the fr1 estimate moved by 5 cm ([`shaken`]) to track `t` as `method`.
async fn submit_shaken(app: &TestApp, token: &str, method: &str) -> Reply {
    app.multipart(
        "/api/v1/tracks/t/submissions",
        Some(token),
        Multipart::default()
            .text("method", method)
            .file("file", "fr1.txt", &shaken(FR1_EST, 0.05)),
        &[],
    )
    .await
}

/// Rounds as the tables do on `aggregate` tracks.
fn round3(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

#[tokio::test]
async fn a_comparison_puts_two_entries_side_by_side_with_differences_best_marks_tests_and_curves() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app.standard_track(&org, json!({})).await;
    let (a, _) = app.team("alice", "Alpha").await;
    let (b, _) = app.team("bob", "Beta").await;
    let sa = app
        .submit(
            &a,
            &track,
            &[("fr1", FR1_EST), ("fr2", FR2_EST)],
            "Alpha-SLAM",
        )
        .await
        .id();
    let sb = submit_shaken(&app, &b, "Beta-odometry").await.id();
    let hidden = app
        .submit(&b, &track, &[("fr2", FR2_EST)], "hidden")
        .await
        .id();
    app.drain().await;
    app.json(
        "PATCH",
        &format!("/api/v1/submissions/{hidden}"),
        Some(&org),
        json!({"hidden": true}),
    )
    .await;
    let board = app.get("/api/v1/tracks/t/leaderboard", None).await.json();
    let row = |id: &str| {
        board["rows"]
            .as_array()
            .and_then(|rows| rows.iter().find(|r| r["submission_id"] == id))
            .cloned()
            .expect("a row")
    };
    let (ra, rb) = (row(&sa), row(&sb));
    let ate = |r: &Value, s: &str| r["sequences"][s]["ate"].as_f64().expect("an ATE");
    // Beta first: it is the reference the other is compared with.
    let url = format!("/api/v1/tracks/t/compare?entries={sb},{sa}");
    let r = app.get(&url, None).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    let c = r.json();
    let ids: Vec<&str> = c["entries"]
        .as_array()
        .expect("entries")
        .iter()
        .filter_map(|e| e["submission_id"].as_str())
        .collect();
    assert_eq!(ids, [sb.as_str(), sa.as_str()]);
    assert_eq!(c["entries"][1]["method"], "Alpha-SLAM");
    assert_eq!(c["entries"][1]["rank"], ra["rank"]);
    let slugs: Vec<&str> = c["sequences"]
        .as_array()
        .expect("sequences")
        .iter()
        .filter_map(|s| s["sequence"].as_str())
        .collect();
    assert_eq!(slugs, ["fr1", "fr2"], "the table's column order");
    let fr1 = &c["sequences"][0];
    assert_eq!(fr1["cells"][0]["ate"].as_f64(), Some(ate(&rb, "fr1")));
    assert_eq!(fr1["cells"][1]["ate"].as_f64(), Some(ate(&ra, "fr1")));
    let difference = round3(ate(&ra, "fr1") - ate(&rb, "fr1"));
    assert_eq!(fr1["differences"][1]["ate"].as_f64(), Some(difference));
    assert!(fr1["differences"][0].is_null(), "the reference has none");
    assert!(
        ate(&ra, "fr1") < ate(&rb, "fr1"),
        "the shaken estimate is worse"
    );
    assert_eq!(fr1["best"]["ate"], json!([1]));
    // Beta has no fr2: no cell, no difference, and Alpha is the best there.
    let fr2 = &c["sequences"][1];
    assert!(
        fr2["cells"][0].is_null() && fr2["differences"][1].is_null(),
        "{fr2}"
    );
    assert_eq!(fr2["best"]["ate"], json!([1]));
    // RPE is no headline number on an aggregate track.
    assert_eq!(c["rpe_shown"], false);
    assert!(fr1["cells"][1]["rpe"].is_null());
    // One pair: one shared ATE sequence (never significant), R_p over both sequences.
    let pair = &c["pairs"][0];
    assert_eq!(c["pairs"].as_array().map(Vec::len), Some(1));
    assert_eq!((pair["a"].as_u64(), pair["b"].as_u64()), (Some(0), Some(1)));
    assert_eq!(pair["ate"]["sequences"], 1);
    assert_eq!(pair["ate"]["p"].as_f64(), Some(1.0));
    assert_eq!(pair["ate"]["significant"], false);
    assert_eq!(pair["robustness"]["sequences"], 2);
    let better_rp = if ra["r_p"].as_f64() > rb["r_p"].as_f64() {
        1
    } else {
        0
    };
    assert_eq!(pair["robustness"]["better"], better_rp);
    // Organisers see the RPE, as the report has it (rounded as the track's numbers are).
    let co = app.get(&url, Some(&org)).await.json();
    let report = &app.submission(&sa, &org).await["sequences"]["fr1"]["report"];
    let rpe = report["rpe_trans"]["rmse"].as_f64().expect("rpe");
    assert_eq!(co["rpe_shown"], true);
    assert_eq!(
        co["sequences"][0]["cells"][1]["rpe"].as_f64(),
        Some(round3(rpe))
    );
    // The CSV: one line per sequence and entry.
    let csv = app.get(&format!("{url}&format=csv"), None).await;
    assert_eq!(csv.status, StatusCode::OK);
    let text = csv.text();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 5, "{text}");
    assert!(
        lines[0].starts_with(
            "sequence,category,submission_id,team,method,ate,rpe,r_p,r_r,ate_difference"
        )
    );
    let alpha_fr1 = lines[2];
    assert!(
        alpha_fr1.starts_with(&format!(
            "fr1,geometric,{sa},Alpha,Alpha-SLAM,{},,",
            ate(&ra, "fr1")
        )),
        "{alpha_fr1}"
    );
    assert!(
        alpha_fr1.contains(&format!(",{difference},")),
        "{alpha_fr1}"
    );
    assert!(
        lines[3].starts_with(&format!("fr2,visual,{sb},Beta,Beta-odometry,,,,,")),
        "{}",
        lines[3]
    );
    // Bad requests say what is wrong; entries the reader may not see are a 404.
    for (path, status) in [
        (
            format!("/api/v1/tracks/t/compare?entries={sa}"),
            StatusCode::BAD_REQUEST,
        ),
        (
            format!("/api/v1/tracks/t/compare?entries={sa},{sb},a,b,c,d"),
            StatusCode::BAD_REQUEST,
        ),
        (format!("{url}&format=xml"), StatusCode::BAD_REQUEST),
        (
            format!("/api/v1/tracks/t/compare?entries={sa},{hidden}"),
            StatusCode::NOT_FOUND,
        ),
        (
            format!("/api/v1/tracks/t/compare?entries={sa},{}", "0".repeat(24)),
            StatusCode::NOT_FOUND,
        ),
        (
            format!("/api/v1/tracks/nope/compare?entries={sa},{sb}"),
            StatusCode::NOT_FOUND,
        ),
        (
            format!("/tracks/t/compare?entries={sa},{hidden}"),
            StatusCode::NOT_FOUND,
        ),
        (
            format!("/tracks/t/compare?entries={sa}"),
            StatusCode::BAD_REQUEST,
        ),
    ] {
        let r = app.get(&path, None).await;
        assert_eq!(r.status, status, "{path}: {}", r.text());
    }
    let r = app
        .get(&format!("/api/v1/tracks/t/compare?entries={sa}"), None)
        .await;
    assert!(
        r.text().contains("2 to 5 different entries"),
        "{}",
        r.text()
    );
    // The page, from the leaderboard's check boxes (repeated `entries`).
    let page = app
        .get(
            &format!("/tracks/t/compare?entries={sb}&entries={sa}"),
            None,
        )
        .await;
    assert_eq!(page.status, StatusCode::OK, "{}", page.text());
    let html = page.text();
    let text = visible(&html);
    assert!(text.contains("Compare 2 entries on Test track"), "{text}");
    assert!(text.contains(&format!("({difference:+.3})")), "{text}");
    assert!(html.contains(r#"id="compare-ate""#) && html.contains(r#"id="compare-pairs""#));
    assert!(
        !html.contains(r#"id="compare-rpe""#),
        "no RPE for visitors here"
    );
    for figure in ["f1-position-fr1", "f1-rotation-fr1", "f1-position-fr2"] {
        assert!(html.contains(&format!(r#"id="{figure}""#)), "{figure}");
    }
    // Both entries' curves on fr1, Alpha's alone on fr2.
    let fr1_figure = html.split(r#"id="f1-position-fr1""#).nth(1).unwrap_or("");
    let fr1_figure = fr1_figure.split("</svg>").next().unwrap_or("");
    assert_eq!(fr1_figure.matches(r#"class="curve""#).count(), 2);
    assert!(
        !html.contains("compare-trajectories"),
        "no GT plot on an aggregate track"
    );
    let cookie = app.login_cookie("org", "organiser-password").await;
    let html = app
        .get_with_cookie(&format!("/tracks/t/compare?entries={sb},{sa}"), &cookie)
        .await
        .text();
    assert!(html.contains(r#"id="compare-rpe""#), "organisers see RPE");
    assert!(
        html.contains(r#"id="trajectories-fr1""#),
        "and the trajectories"
    );
    // The track page: a box per row, a link to compare the first two, the leader's progress.
    let board_page = app.get("/tracks/t", None).await.text();
    assert!(board_page.contains(&format!(r#"name="entries" value="{sa}" form="compare""#)));
    assert!(board_page.contains(r#"id="compare-top""#), "{board_page}");
    assert!(board_page.contains(r#"id="progress-leader""#));
    assert!(
        visible(&board_page).contains("Alpha-SLAM Alpha"),
        "the progress table names the leader"
    );
    // The entry page links to a comparison with the leader.
    let entry = app
        .get(&format!("/tracks/t/entries/{sb}"), None)
        .await
        .text();
    assert!(
        entry.contains(&format!("/tracks/t/compare?entries={sa},{sb}")),
        "{entry}"
    );
}

#[tokio::test]
async fn a_full_track_s_comparison_shows_rpe_at_full_precision_and_the_trajectories() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app
        .standard_track(&org, json!({"diagnostics": "full"}))
        .await;
    let (a, _) = app.team("alice", "Alpha").await;
    let (b, _) = app.team("bob", "Beta").await;
    let sa = app.submit(&a, &track, &[("fr1", FR1_EST)], "A").await.id();
    let sb = submit_shaken(&app, &b, "B").await.id();
    app.drain().await;
    let c = app
        .get(&format!("/api/v1/tracks/t/compare?entries={sa},{sb}"), None)
        .await
        .json();
    let report = &app.submission(&sb, &org).await["sequences"]["fr1"]["report"];
    assert_eq!(c["rpe_shown"], true);
    assert_eq!(
        c["sequences"][0]["cells"][1]["rpe"].as_f64(),
        report["rpe_trans"]["rmse"].as_f64()
    );
    assert_eq!(
        c["sequences"][0]["cells"][1]["ate"].as_f64(),
        report["ate"]["rmse"].as_f64()
    );
    let html = app
        .get(&format!("/tracks/t/compare?entries={sa},{sb}"), None)
        .await
        .text();
    let plot = html.split(r#"id="trajectories-fr1""#).nth(1).unwrap_or("");
    let plot = plot.split("</svg>").next().unwrap_or("");
    // The ground truth and both estimates, each named.
    assert_eq!(plot.matches("<polyline").count(), 3, "{plot}");
    assert!(
        plot.contains(">A (Alpha)<") && plot.contains(">B (Beta)<"),
        "{plot}"
    );
}

#[tokio::test]
async fn a_team_follows_its_progress_on_its_submissions_page() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app.standard_track(&org, json!({})).await;
    let (a, _) = app.team("alice", "Alpha").await;
    submit_shaken(&app, &a, "first").await;
    app.submit(&a, &track, &[("fr1", FR1_EST)], "second").await;
    app.drain().await;
    let cookie = app.login_cookie("alice", "a-long-password").await;
    let html = app.get_with_cookie("/submissions", &cookie).await.text();
    assert!(html.contains(r#"id="progress-t""#), "{html}");
    let list = app.get("/api/v1/submissions", Some(&a)).await.json();
    let ates: Vec<f64> = list
        .as_array()
        .expect("list")
        .iter()
        .rev()
        .filter_map(|s| s["summary"]["ate"].as_f64())
        .collect();
    assert_eq!(ates.len(), 2);
    // The table behind the figure: oldest first, each value and the best so far.
    let table = html.split(r#"id="progress-t-table""#).nth(1).unwrap_or("");
    let table = visible(table.split("</table>").next().unwrap_or(""));
    let best = ates[0].min(ates[1]);
    assert!(
        table.contains(&format!("{:.3} {:.3} first", ates[0], ates[0]))
            && table.contains(&format!("{:.3} {best:.3} second", ates[1])),
        "{table}"
    );
    // A dot per submission and the step line of the best so far.
    let svg = html.split(r#"id="progress-t""#).nth(1).unwrap_or("");
    let svg = svg.split("</svg>").next().unwrap_or("");
    assert_eq!(svg.matches("<circle").count(), 2, "{svg}");
    assert!(svg.contains(r#"class="step""#));
}
