//! End to end over a real socket: the server with its in-process worker on 127.0.0.1, an
//! organiser building a track from real ground truth, a team submitting a zip, and the
//! numbers checked against the evaluator (the code of `slamboard eval`) and against evo.

use std::io::Write;
use std::time::{Duration, Instant};

use reqwest::multipart::{Form, Part};
use serde_json::{Value, json};
use slamboard_evaluator::formats::{Format, parse_path};
use slamboard_evaluator::{Params, evaluate};
use slamboard_server::config::ServeConfig;
use slamboard_tests::real_data;

struct Server {
    base: String,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    handle: tokio::task::JoinHandle<()>,
    _dir: tempfile::TempDir,
}

async fn start() -> Server {
    let dir = tempfile::tempdir().expect("temp dir");
    let config = ServeConfig::for_data_dir(dir.path().to_path_buf());
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind");
    let base = format!("http://{}", listener.local_addr().expect("addr"));
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let handle = tokio::spawn(async move {
        slamboard_server::run(config, listener, async {
            let _ = rx.await;
        })
        .await
        .expect("server runs");
    });
    let client = slamboard_server::outbound::client();
    for _ in 0..100 {
        if client
            .get(format!("{base}/healthz"))
            .send()
            .await
            .is_ok_and(|r| r.status().is_success())
        {
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    Server {
        base,
        stop: Some(tx),
        handle,
        _dir: dir,
    }
}

async fn json(resp: reqwest::Response, expected: u16) -> Value {
    let status = resp.status().as_u16();
    let text = resp.text().await.expect("body");
    assert_eq!(status, expected, "{text}");
    serde_json::from_str(&text).expect("JSON")
}

fn report(gt: &str, est: &str) -> slamboard_evaluator::Report {
    let p = Params::default();
    let gt = parse_path(&real_data(gt), Format::Auto, p.max_poses).expect("gt");
    let est = parse_path(&real_data(est), Format::Auto, p.max_poses).expect("est");
    evaluate(&gt.trajectory, &est.trajectory, &p).expect("scores")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_team_s_zip_is_scored_like_slamboard_eval_and_ranked() {
    let mut server = start().await;
    let base = server.base.clone();
    let http = slamboard_server::outbound::client();

    // The organiser, created as the CLI does, and a track with two real sequences.
    let state = slamboard_server::state::AppState::open(
        ServeConfig::for_data_dir(server._dir.path().to_path_buf()),
        std::sync::Arc::new(slamboard_server::clock::SystemClock),
    )
    .await
    .expect("second handle on the same data dir");
    slamboard_server::cli::create_organiser(&state, "org", "organiser-password".into())
        .await
        .expect("organiser");
    let org = json(
        http.post(format!("{base}/api/v1/tokens"))
            .json(&json!({"username": "org", "password": "organiser-password"}))
            .send()
            .await
            .expect("send"),
        201,
    )
    .await;
    let org = org["token"].as_str().expect("token").to_owned();
    json(http.post(format!("{base}/api/v1/tracks")).bearer_auth(&org).json(&json!({"slug": "rgbd", "name": "RGB-D", "modality": "visual", "diagnostics": "full"})).send().await.expect("send"), 201).await;
    for (slug, file) in [
        ("fr1", "freiburg1_xyz-groundtruth.txt"),
        ("desk", "fr2_desk_groundtruth.txt"),
    ] {
        let form = Form::new()
            .text("slug", slug)
            .text("category", "visual")
            .part(
                "file",
                Part::bytes(std::fs::read(real_data(file)).expect("gt")).file_name(file),
            );
        let v = json(
            http.post(format!("{base}/api/v1/tracks/rgbd/sequences"))
                .bearer_auth(&org)
                .multipart(form)
                .send()
                .await
                .expect("send"),
            201,
        )
        .await;
        assert_eq!(v["slug"], slug);
    }

    // A team registers, gets a token and uploads one zip.
    json(
        http.post(format!("{base}/api/v1/register"))
            .json(&json!({"username": "alice", "password": "a-long-password", "team": "Alpha"}))
            .send()
            .await
            .expect("send"),
        201,
    )
    .await;
    let token = json(
        http.post(format!("{base}/api/v1/tokens"))
            .json(&json!({"username": "alice", "password": "a-long-password"}))
            .send()
            .await
            .expect("send"),
        201,
    )
    .await;
    let token = token["token"].as_str().expect("token").to_owned();
    let mut zip = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    for (name, file) in [
        ("fr1.txt", "freiburg1_xyz-rgbdslam.txt"),
        ("desk.txt", "fr2_desk_ORB.txt"),
    ] {
        zip.start_file(name, zip::write::SimpleFileOptions::default())
            .expect("entry");
        zip.write_all(&std::fs::read(real_data(file)).expect("est"))
            .expect("write");
    }
    let bytes = zip.finish().expect("zip").into_inner();
    let form = Form::new()
        .text("method", "ORB+RGBD")
        .part("file", Part::bytes(bytes).file_name("results.zip"));
    let started = Instant::now();
    let v = json(
        http.post(format!("{base}/api/v1/tracks/rgbd/submissions"))
            .bearer_auth(&token)
            .multipart(form)
            .send()
            .await
            .expect("send"),
        202,
    )
    .await;
    let id = v["id"].as_str().expect("id").to_owned();

    // The in-process worker scores it.
    let done = loop {
        let v = json(
            http.get(format!("{base}/api/v1/submissions/{id}"))
                .bearer_auth(&token)
                .send()
                .await
                .expect("send"),
            200,
        )
        .await;
        if v["status"] == "done" || v["status"] == "failed" {
            break v;
        }
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "still {} after 60 s",
            v["status"]
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    assert_eq!(done["status"], "done", "{done}");
    for (slug, gt, est) in [
        (
            "fr1",
            "freiburg1_xyz-groundtruth.txt",
            "freiburg1_xyz-rgbdslam.txt",
        ),
        ("desk", "fr2_desk_groundtruth.txt", "fr2_desk_ORB.txt"),
    ] {
        let expected = report(gt, est);
        let got: slamboard_evaluator::Report =
            serde_json::from_value(done["sequences"][slug]["report"].clone())
                .expect("a full report on a full-diagnostics track");
        assert_eq!(got.ate, expected.ate, "{slug}: identical to slamboard eval");
        assert_eq!(got.robustness, expected.robustness, "{slug}");
        assert_eq!(
            done["sequences"][slug]["ate"].as_f64(),
            Some(expected.ate.rmse)
        );
    }
    // evo_ape tum freiburg1_xyz-groundtruth.txt freiburg1_xyz-rgbdslam.txt -a: rmse 0.013470088849733695
    assert!(
        (done["sequences"]["fr1"]["ate"].as_f64().expect("ate") - 0.013470088849733695).abs()
            < 1e-11
    );

    let lb = json(
        http.get(format!("{base}/api/v1/tracks/rgbd/leaderboard"))
            .send()
            .await
            .expect("send"),
        200,
    )
    .await;
    assert_eq!(lb["rows"][0]["submission_id"], id.as_str());
    assert_eq!(
        (
            lb["rows"][0]["rank"].as_u64(),
            lb["rows"][0]["complete"].as_bool()
        ),
        (Some(1), Some(true))
    );

    if let Some(stop) = server.stop.take() {
        let _ = stop.send(());
    }
    tokio::time::timeout(Duration::from_secs(20), &mut server.handle)
        .await
        .expect("the server drains and stops")
        .expect("no panic");
}
