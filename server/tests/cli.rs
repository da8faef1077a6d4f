//! The `slamboard` binary's command line, run as a user runs it.

use std::process::Command;

fn slamboard(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_slamboard"))
        .args(args)
        .output()
        .expect("the binary runs")
}

#[test]
fn eval_json_prints_the_spec_report_with_evo_s_ate() {
    let gt = data("fr2_desk_groundtruth.txt");
    let est = data("fr2_desk_ORB.txt");
    let out = slamboard(&[
        "eval",
        "--gt",
        gt.to_str().expect("utf-8 path"),
        "--est",
        est.to_str().expect("utf-8 path"),
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(v["matched"], 2174);
    // evo_ape tum fr2_desk_groundtruth.txt fr2_desk_ORB.txt -a: rmse 0.008119...
    let rmse = v["ate"]["rmse"].as_f64().expect("number");
    assert!((rmse - 0.008119).abs() < 5e-7, "{rmse}");
    for key in [
        "r_p",
        "r_r",
        "gt_samples",
        "est_samples",
        "coverage",
        "f1_v",
        "f1_w",
    ] {
        assert!(v["robustness"].get(key).is_some(), "robustness.{key}");
    }
    assert_eq!(v["alignment"]["rotation"].as_array().map(Vec::len), Some(3));
    assert!(v["warnings"].as_array().is_some_and(|w| w.iter().any(|m| {
        m.as_str()
            .is_some_and(|s| s.contains("repeat the timestamp"))
    })));
}

/// The binary carries the licences of what it links: the notices CI regenerates from the
/// locked tree, each licence text with the crates it covers.
#[test]
fn licences_prints_the_notices_of_the_linked_crates() {
    let out = slamboard(&["--licences"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.starts_with("# Third-party licences\n"),
        "{}",
        &text[..200.min(text.len())]
    );
    for (licence, krate) in [
        ("## MIT License", "- tokio "),
        ("## Mozilla Public License 2.0", "- cssparser "),
        ("## ISC License", "- ring "),
    ] {
        // One section per distinct text (each copyright line makes its own).
        let heading = licence.trim_start_matches("## ");
        let section = text
            .split("\n## ")
            .filter(|s| s.lines().next() == Some(heading))
            .find(|s| s.contains(krate))
            .unwrap_or_else(|| panic!("{krate} under {licence}"));
        assert!(section.contains("```text\n"), "{licence} has its text");
    }
    assert!(
        !text.contains("slamboard-server"),
        "our own crates are not third parties"
    );
    assert!(
        !text.contains("- fantoccini "),
        "test-only crates are not linked"
    );
}

#[test]
fn eval_in_a_robustness_mode_prints_the_official_numbers_and_refuses_what_its_reader_misreads() {
    let (gt, est) = (
        data("freiburg1_xyz-groundtruth.txt"),
        data("freiburg1_xyz-rgbdslam.txt"),
    );
    let official: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(data("../official/rm-superloc.json")).expect("official outputs"),
    )
    .expect("json");
    let out = slamboard(&[
        "eval",
        "--robustness-mode",
        "rm-superloc",
        "--gt",
        gt.to_str().expect("utf-8"),
        "--est",
        est.to_str().expect("utf-8"),
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    let rb = &v["robustness"];
    assert_eq!(rb["mode"], "rm-superloc");
    assert_eq!(rb["r_p"], official[0]["R_p"]);
    assert_eq!(rb["r_r"], official[0]["R_r"]);
    assert_eq!(rb["f1_v"].as_array().map(Vec::len), Some(100));
    // The table names the mode and its maximum.
    let out = slamboard(&[
        "eval",
        "--robustness-mode",
        "rm-superloc",
        "--gt",
        gt.to_str().expect("utf-8"),
        "--est",
        est.to_str().expect("utf-8"),
    ]);
    let table = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        table.contains("of at most 0.9512 in mode rm-superloc"),
        "{table}"
    );
    // A tab-separated estimate, which SPEC 3.1 reads, is refused in the mode: exit 2.
    let dir = std::env::temp_dir().join(format!("slamboard-cli-mode-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let tabs = dir.join("tabs.txt");
    let text = std::fs::read_to_string(&est).expect("estimate");
    std::fs::write(&tabs, text.replace(' ', "\t")).expect("write");
    let out = slamboard(&[
        "eval",
        "--robustness-mode",
        "rm-head",
        "--gt",
        gt.to_str().expect("utf-8"),
        "--est",
        tabs.to_str().expect("utf-8"),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("tabs.txt:")
            && stderr.contains("robustness mode rm-head: fields are separated by a tab"),
        "{stderr}"
    );
    let out = slamboard(&[
        "eval",
        "--gt",
        gt.to_str().expect("utf-8"),
        "--est",
        tabs.to_str().expect("utf-8"),
        "--json",
    ]);
    assert!(
        out.status.success(),
        "spec mode reads it: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn eval_of_a_bad_file_exits_2_naming_file_and_line() {
    let dir = std::env::temp_dir().join(format!("slamboard-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let bad = dir.join("bad_est.txt");
    std::fs::write(&bad, "1.0 0 0 0 0 0 0 1\n2.0 0 0 0 0 0 1\n").expect("write");
    let gt = data("fr2_desk_groundtruth.txt");
    let out = slamboard(&[
        "eval",
        "--gt",
        gt.to_str().expect("utf-8"),
        "--est",
        bad.to_str().expect("utf-8"),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("bad_est.txt:2: expected 8 fields"),
        "{stderr}"
    );
    assert!(out.stdout.is_empty());
}

#[test]
fn eval_table_shows_the_headline_numbers() {
    let gt = data("freiburg1_xyz-groundtruth.txt");
    let est = data("freiburg1_xyz-ORB_kf_mono.txt");
    let out = slamboard(&[
        "eval",
        "--gt",
        gt.to_str().expect("utf-8"),
        "--est",
        est.to_str().expect("utf-8"),
        "--align",
        "sim3",
    ]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("matched poses: 32") && text.contains("sim3"),
        "{text}"
    );
    assert!(
        text.contains("0.009755"),
        "evo's sim3 ATE rmse appears: {text}"
    );
}

#[test]
fn admin_worker_token_creates_lists_and_revokes_and_a_worker_needs_one() {
    let dir = tempfile::tempdir().expect("dir");
    let d = dir.path().to_str().expect("utf-8");
    let created = slamboard(&[
        "admin",
        "worker-token",
        "--data-dir",
        d,
        "create",
        "--name",
        "lab-gpu-1",
    ]);
    let text = String::from_utf8_lossy(&created.stdout).into_owned();
    assert!(created.status.success(), "{text}");
    let secret = text
        .split_whitespace()
        .find(|w| w.starts_with("slbw_"))
        .expect("the token, once");
    assert_eq!(secret.len(), "slbw_".len() + 64);
    // The data options may come after the subcommand too.
    let listed = slamboard(&["admin", "worker-token", "list", "--data-dir", d]);
    let listed = String::from_utf8_lossy(&listed.stdout).into_owned();
    assert!(
        listed.contains("lab-gpu-1") && listed.contains("live"),
        "{listed}"
    );
    assert!(!listed.contains(secret), "the secret is never listed");
    let revoked = slamboard(&[
        "admin",
        "worker-token",
        "--data-dir",
        d,
        "revoke",
        "--id",
        "1",
    ]);
    assert!(revoked.status.success());
    assert!(
        String::from_utf8_lossy(
            &slamboard(&["admin", "worker-token", "--data-dir", d, "list"]).stdout
        )
        .contains("revoked")
    );
    let again = slamboard(&[
        "admin",
        "worker-token",
        "--data-dir",
        d,
        "revoke",
        "--id",
        "1",
    ]);
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("no live worker token 1"));
    let worker = Command::new(env!("CARGO_BIN_EXE_slamboard"))
        .args(["worker", "--server", "http://127.0.0.1:9", "--data-dir", d])
        .env_remove("SLAMBOARD_WORKER_TOKEN")
        .output()
        .expect("runs");
    assert!(!worker.status.success());
    assert!(String::from_utf8_lossy(&worker.stderr).contains("SLAMBOARD_WORKER_TOKEN"));
}

// ---- client subcommands against the app on a random port ----

mod common;

use common::{TestApp, data};

struct Running {
    app: TestApp,
    base: String,
    org: String,
    team: String,
    _served: common::Served,
}

/// The app with track `t` (fr1, fr2 from the real data) served on 127.0.0.1, with a worker.
async fn running() -> Running {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    app.standard_track(&org, serde_json::json!({})).await;
    let (team, _) = app.team("alice", "Alpha").await;
    let served = app.serve_tcp().await;
    let base = served.base();
    Running {
        app,
        base,
        org,
        team,
        _served: served,
    }
}

async fn cli(args: Vec<String>, token: Option<String>) -> std::process::Output {
    tokio::task::spawn_blocking(move || {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_slamboard"));
        cmd.args(&args)
            .env_remove("SLAMBOARD_TOKEN")
            .env_remove("SLAMBOARD_SERVER");
        if let Some(t) = token {
            cmd.env("SLAMBOARD_TOKEN", t);
        }
        cmd.output().expect("the binary runs")
    })
    .await
    .expect("join")
}

fn s(v: &[&str]) -> Vec<String> {
    v.iter().map(|x| (*x).to_owned()).collect()
}

fn out(o: &std::process::Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn validate_checks_files_offline_and_names_the_bad_line() {
    let dir = tempfile::tempdir().expect("dir");
    let good = dir.path().join("fr1.txt");
    std::fs::copy(data("freiburg1_xyz-rgbdslam.txt"), &good).expect("copy");
    let bad = dir.path().join("fr2.txt");
    std::fs::write(&bad, "1 0 0 0 0 0 0 1\n2 0 0 0 0 0 0\n").expect("write");
    let ok = cli(
        s(&[
            "validate",
            "--sequences",
            "fr1,fr2",
            good.to_str().expect("utf-8"),
        ]),
        None,
    )
    .await;
    assert!(ok.status.success(), "{}", out(&ok));
    let text = out(&ok);
    assert!(
        text.contains("fr1.txt: sequence fr1 (tum, 788 poses)")
            && text.contains("missing (the entry will be incomplete): fr2"),
        "{text}"
    );
    let no = cli(
        s(&[
            "validate",
            "--sequences",
            "fr1,fr2",
            good.to_str().expect("utf-8"),
            bad.to_str().expect("utf-8"),
        ]),
        None,
    )
    .await;
    assert_eq!(no.status.code(), Some(2));
    assert!(
        out(&no).contains("fr2.txt:2: expected 8 fields"),
        "{}",
        out(&no)
    );
    let unknown = cli(
        s(&[
            "validate",
            "--sequences",
            "a,b",
            good.to_str().expect("utf-8"),
        ]),
        None,
    )
    .await;
    assert_eq!(unknown.status.code(), Some(2));
    assert!(
        out(&unknown).contains("'fr1' is not a sequence of this track"),
        "{}",
        out(&unknown)
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn submit_wait_prints_the_results_and_the_leaderboard_has_the_row() {
    let r = running().await;
    let dir = tempfile::tempdir().expect("dir");
    let f1 = dir.path().join("fr1.txt");
    let f2 = dir.path().join("fr2.txt");
    std::fs::copy(data("freiburg1_xyz-rgbdslam.txt"), &f1).expect("copy");
    std::fs::copy(data("fr2_desk_ORB.txt"), &f2).expect("copy");
    let v = cli(
        s(&[
            "validate",
            "--server",
            &r.base,
            "--track",
            "t",
            f1.to_str().expect("utf-8"),
        ]),
        None,
    )
    .await;
    assert!(
        v.status.success(),
        "validate with the server's sequence list: {}",
        out(&v)
    );
    let none = cli(
        s(&[
            "submit",
            "--server",
            &r.base,
            "--track",
            "t",
            f1.to_str().expect("utf-8"),
        ]),
        None,
    )
    .await;
    assert_eq!(none.status.code(), Some(2));
    assert!(out(&none).contains("SLAMBOARD_TOKEN"));
    let o = cli(
        s(&[
            "submit",
            "--server",
            &r.base,
            "--track",
            "t",
            "--method",
            "CLI-SLAM",
            "--sensors",
            "RGB-D",
            "--wait",
            f1.to_str().expect("utf-8"),
            f2.to_str().expect("utf-8"),
        ]),
        Some(r.team.clone()),
    )
    .await;
    let text = out(&o);
    assert!(o.status.success(), "{text}");
    // Off a terminal the progress bar is not drawn; one line says what was sent.
    assert!(
        text.lines()
            .any(|l| l.starts_with("uploaded ") && l.ends_with(" KiB")),
        "the upload's size: {text}"
    );
    assert!(
        text.lines().any(|l| l == "done"),
        "each status change on a line of its own: {text}"
    );
    assert!(
        text.contains(": done") && text.contains("fr1") && text.contains("0.013"),
        "per-sequence results: {text}"
    );
    let id = String::from_utf8_lossy(&o.stdout)
        .lines()
        .find_map(|l| {
            l.strip_prefix("submission ")
                .and_then(|l| l.split_whitespace().next())
                .map(str::to_owned)
        })
        .expect("the id is printed");
    let st = cli(
        s(&["status", "--server", &r.base, &id]),
        Some(r.team.clone()),
    )
    .await;
    assert!(
        st.status.success() && out(&st).contains("done"),
        "{}",
        out(&st)
    );
    let other = cli(
        s(&["status", "--server", &r.base, &id]),
        Some("slb_not_a_token".into()),
    )
    .await;
    assert_eq!(other.status.code(), Some(1));
    let table = cli(
        s(&["leaderboard", "--server", &r.base, "--track", "t"]),
        None,
    )
    .await;
    assert!(
        out(&table).starts_with("public leaderboard of track t\n")
            && out(&table).contains("CLI-SLAM")
            && out(&table)
                .lines()
                .nth(2)
                .is_some_and(|l| l.starts_with("1 ")),
        "{}",
        out(&table)
    );
    // The final leaderboard before the reveal: refused with the server's reason.
    let early = cli(
        s(&[
            "leaderboard",
            "--server",
            &r.base,
            "--track",
            "t",
            "--phase",
            "final",
            "--format",
            "json",
        ]),
        None,
    )
    .await;
    assert!(!early.status.success());
    assert!(
        String::from_utf8_lossy(&early.stderr).contains("has no reveal time yet"),
        "{}",
        String::from_utf8_lossy(&early.stderr)
    );
    let public = cli(
        s(&[
            "leaderboard",
            "--server",
            &r.base,
            "--track",
            "t",
            "--phase",
            "public",
            "--format",
            "csv",
        ]),
        None,
    )
    .await;
    assert!(
        String::from_utf8_lossy(&public.stdout)
            .lines()
            .nth(1)
            .is_some_and(|l| l.ends_with(",public,1,1")),
        "the phase, then the rank bounds: {}",
        String::from_utf8_lossy(&public.stdout)
    );
    let csv = cli(
        s(&[
            "leaderboard",
            "--server",
            &r.base,
            "--track",
            "t",
            "--format",
            "csv",
        ]),
        None,
    )
    .await;
    assert!(
        String::from_utf8_lossy(&csv.stdout)
            .starts_with("rank,ate_rank,robustness_rank,team,method")
    );
    let tex = cli(
        s(&[
            "leaderboard",
            "--server",
            &r.base,
            "--track",
            "t",
            "--format",
            "latex",
        ]),
        None,
    )
    .await;
    assert!(String::from_utf8_lossy(&tex.stdout).contains("\\begin{tabular}"));
    let json = cli(
        s(&[
            "leaderboard",
            "--server",
            &r.base,
            "--track",
            "t",
            "--format",
            "json",
        ]),
        None,
    )
    .await;
    let lb: serde_json::Value = serde_json::from_slice(&json.stdout).expect("JSON");
    assert_eq!(lb["rows"][0]["submission_id"], id.as_str());
    drop(r.org);
}

/// What scripts read of the client: `--json` on every command that prints data, failures
/// that say why (the connection's own reason, a timeout), and the exit codes `--help` lists.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_client_prints_json_names_the_cause_of_a_failure_and_gives_up_after_its_timeout() {
    let r = running().await;
    let dir = tempfile::tempdir().expect("dir");
    let f1 = dir.path().join("fr1.txt");
    std::fs::copy(data("freiburg1_xyz-rgbdslam.txt"), &f1).expect("copy");
    let bad = dir.path().join("fr2.txt");
    std::fs::write(&bad, "1 0 0 0 0 0 0 1\n2 0 0 0 0 0 0\n").expect("write");
    let f1s = f1.to_str().expect("utf-8").to_owned();
    let json_of = |o: &std::process::Output| -> serde_json::Value {
        serde_json::from_slice(&o.stdout)
            .unwrap_or_else(|e| panic!("one JSON object on stdout ({e}): {}", out(o)))
    };

    let ok = cli(
        s(&[
            "validate", "--server", &r.base, "--track", "t", "--json", &f1s,
        ]),
        None,
    )
    .await;
    assert!(ok.status.success(), "{}", out(&ok));
    let v = json_of(&ok);
    assert_eq!(v["valid"], true, "{v}");
    assert_eq!(v["files"][0]["sequence"], "fr1", "{v}");
    assert_eq!(v["files"][0]["poses"], 788, "{v}");
    assert_eq!(v["missing"], serde_json::json!(["fr2"]), "{v}");
    let refused = cli(
        s(&[
            "validate",
            "--sequences",
            "fr1,fr2",
            "--json",
            &f1s,
            bad.to_str().expect("utf-8"),
        ]),
        None,
    )
    .await;
    assert_eq!(refused.status.code(), Some(2), "{}", out(&refused));
    let v = json_of(&refused);
    assert_eq!(v["valid"], false, "{v}");
    assert!(
        v["error"]
            .as_str()
            .is_some_and(|e| e.contains("fr2.txt:2: expected 8 fields")),
        "{v}"
    );

    let sub = cli(
        s(&[
            "submit",
            "--server",
            &r.base,
            "--track",
            "t",
            "--method",
            "JSON-SLAM",
            "--wait",
            "--json",
            &f1s,
        ]),
        Some(r.team.clone()),
    )
    .await;
    assert!(sub.status.success(), "{}", out(&sub));
    let v = json_of(&sub);
    assert_eq!(v["status"], "done", "{v}");
    assert_eq!(v["sequences"]["fr1"]["status"], "done", "{v}");
    let id = v["id"].as_str().expect("id").to_owned();
    let st = cli(
        s(&["status", "--server", &r.base, "--json", &id]),
        Some(r.team.clone()),
    )
    .await;
    assert!(st.status.success(), "{}", out(&st));
    assert_eq!(json_of(&st)["id"], id.as_str());
    let lb = cli(
        s(&["leaderboard", "--server", &r.base, "--track", "t", "--json"]),
        None,
    )
    .await;
    assert!(lb.status.success(), "{}", out(&lb));
    assert_eq!(json_of(&lb)["rows"][0]["submission_id"], id.as_str());

    // Nothing listens: the connection's own reason is in the message.
    let closed = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port");
    let gone = format!("http://{closed}");
    let o = cli(s(&["status", "--server", &gone, &id]), Some(r.team.clone())).await;
    assert_eq!(o.status.code(), Some(1), "{}", out(&o));
    assert!(out(&o).contains("Connection refused"), "{}", out(&o));
    // A server that takes the connection and never answers: given up after --timeout-s.
    let mute = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind");
    let mute_url = format!("http://{}", mute.local_addr().expect("addr"));
    let held = tokio::spawn(async move {
        let mut open = Vec::new();
        while let Ok((c, _)) = mute.accept().await {
            open.push(c);
        }
    });
    let started = std::time::Instant::now();
    let o = cli(
        s(&[
            "leaderboard",
            "--server",
            &mute_url,
            "--track",
            "t",
            "--timeout-s",
            "1",
        ]),
        None,
    )
    .await;
    let took = started.elapsed();
    held.abort();
    assert_eq!(o.status.code(), Some(1), "{}", out(&o));
    assert!(
        out(&o).contains("no answer within 1 s (--timeout-s)"),
        "{}",
        out(&o)
    );
    assert!(
        took < std::time::Duration::from_secs(10),
        "gave up after {took:?}"
    );

    let help = cli(s(&["--help"]), None).await;
    let text = out(&help);
    assert!(text.contains("Exit codes:"), "{text}");
    for line in [
        "  0  success",
        "  1  a failure on the way",
        "  2  the input",
    ] {
        assert!(text.contains(line), "{line}: {text}");
    }
    drop(r.org);
}

/// A balancer in front of the app that answers the first upload (read to its end) with a
/// JSON 503 and `Retry-After: 1`, as a replica whose database is out of reach does, and
/// passes everything else through; it records each upload's `Idempotency-Key`.
async fn flaky_front(app: String) -> (String, std::sync::Arc<std::sync::Mutex<Vec<String>>>) {
    use axum::body::Body;
    use axum::http::Request;
    let keys: std::sync::Arc<std::sync::Mutex<Vec<String>>> = std::sync::Arc::default();
    let seen = std::sync::Arc::clone(&keys);
    let http = slamboard_server::outbound::client();
    let front = axum::Router::new().fallback(move |req: Request<Body>| {
        let (http, app, seen) = (http.clone(), app.clone(), std::sync::Arc::clone(&seen));
        async move {
            let (parts, body) = req.into_parts();
            let bytes = axum::body::to_bytes(body, usize::MAX).await.expect("body");
            let upload = parts.method == "POST" && parts.uri.path().ends_with("/submissions");
            if upload {
                let key = parts
                    .headers
                    .get("idempotency-key")
                    .and_then(|v| v.to_str().ok())
                    .unwrap_or("")
                    .to_owned();
                let first = {
                    let mut k = seen.lock().expect("lock");
                    k.push(key);
                    k.len() == 1
                };
                if first {
                    return axum::response::Response::builder()
                        .status(503)
                        .header("retry-after", "1")
                        .header("content-type", "application/json")
                        .body(Body::from(r#"{"error":{"code":"unavailable","message":"the database is busy; try again in a moment"}}"#))
                        .expect("response");
                }
            }
            let mut forward = http.request(parts.method.clone(), format!("{app}{}", parts.uri));
            for (name, value) in &parts.headers {
                if name != "host" && name != "content-length" {
                    forward = forward.header(name, value);
                }
            }
            let answer = forward.body(bytes).send().await.expect("the app answers");
            let mut back = axum::response::Response::builder().status(answer.status().as_u16());
            for (name, value) in answer.headers() {
                if name != "content-length" && name != "transfer-encoding" {
                    back = back.header(name.as_str(), value.as_bytes());
                }
            }
            back.body(Body::from(answer.bytes().await.expect("body"))).expect("response")
        }
    });
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind");
    let addr = listener.local_addr().expect("addr");
    tokio::spawn(async move {
        let _ = axum::serve(listener, front).await;
    });
    (format!("http://{addr}"), keys)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn submit_retries_a_503_with_the_same_idempotency_key_and_says_so() {
    let r = running().await;
    let (front, keys) = flaky_front(r.base.clone()).await;
    let dir = tempfile::tempdir().expect("dir");
    let f1 = dir.path().join("fr1.txt");
    std::fs::copy(data("freiburg1_xyz-rgbdslam.txt"), &f1).expect("copy");
    let started = std::time::Instant::now();
    let o = cli(
        s(&[
            "submit",
            "--server",
            &front,
            "--track",
            "t",
            f1.to_str().expect("utf-8"),
        ]),
        Some(r.team.clone()),
    )
    .await;
    assert!(o.status.success(), "{}", out(&o));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("503") && stderr.contains("same Idempotency-Key"),
        "says it retried: {stderr}"
    );
    assert!(
        started.elapsed() >= std::time::Duration::from_secs(1),
        "Retry-After honoured"
    );
    let keys = keys.lock().expect("lock").clone();
    assert_eq!(keys.len(), 2, "{keys:?}");
    assert!(
        !keys[0].is_empty() && keys[0] == keys[1],
        "one key for both tries: {keys:?}"
    );
    let listed = r
        .app
        .get("/api/v1/submissions", Some(r.team.as_str()))
        .await
        .json();
    assert_eq!(
        listed.as_array().map(Vec::len),
        Some(1),
        "one submission: {listed}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn submit_wait_exits_non_zero_when_the_submission_fails() {
    let r = running().await;
    let dir = tempfile::tempdir().expect("dir");
    let f = dir.path().join("fr1.txt");
    // Valid TUM, but its stamps are nowhere near the GT's: every sequence fails to evaluate.
    std::fs::write(
        &f,
        "10.0 0 0 0 0 0 0 1\n11.0 1 0 0 0 0 0 1\n12.0 2 1 0 0 0 0 1\n",
    )
    .expect("write");
    let o = cli(
        s(&[
            "submit",
            "--server",
            &r.base,
            "--track",
            "t",
            "--wait",
            f.to_str().expect("utf-8"),
        ]),
        Some(r.team.clone()),
    )
    .await;
    assert_eq!(o.status.code(), Some(1), "{}", out(&o));
    assert!(
        out(&o).contains("failed") && out(&o).contains("does not cover enough"),
        "{}",
        out(&o)
    );
    assert_eq!(r.app.count("submissions").await, 1);
}

#[test]
fn admin_challenge_sets_the_texts_and_timeline_shows_them_and_announces() {
    let dir = tempfile::tempdir().expect("dir");
    let d = dir.path().to_str().expect("utf-8");
    let rules = dir.path().join("rules.md");
    std::fs::write(&rules, "# Rules\n\nOne account per team.\n").expect("rules");
    let timeline = dir.path().join("timeline.json");
    std::fs::write(
        &timeline,
        r#"[{"at": "2026-12-31T23:59:00Z", "title": "Submissions close"}, {"at": "2026-11-01T00:00:00+01:00", "title": "Open"}]"#,
    )
    .expect("timeline");
    let set = slamboard(&[
        "admin",
        "challenge",
        "--data-dir",
        d,
        "set",
        "--name",
        "Cave Challenge",
        "--rules-file",
        rules.to_str().expect("utf-8"),
        "--timeline-file",
        timeline.to_str().expect("utf-8"),
    ]);
    let text = String::from_utf8_lossy(&set.stdout).into_owned();
    assert!(
        set.status.success(),
        "{text} {}",
        String::from_utf8_lossy(&set.stderr)
    );
    assert!(
        text.contains("challenge 'Cave Challenge' saved (2 timeline events)"),
        "{text}"
    );
    let shown = slamboard(&["admin", "challenge", "--data-dir", d, "show"]);
    let c: serde_json::Value = serde_json::from_slice(&shown.stdout).expect("JSON");
    assert_eq!(c["name"], "Cave Challenge");
    assert_eq!(c["rules"], "# Rules\n\nOne account per team.\n");
    assert_eq!(
        c["timeline"][0]["at"], "2026-10-31T23:00:00.000Z",
        "sorted, in UTC"
    );
    // A bad timeline: exit 1 with the reason, nothing changed.
    std::fs::write(&timeline, r#"[{"at": "soon", "title": "x"}]"#).expect("timeline");
    let bad = slamboard(&[
        "admin",
        "challenge",
        "--data-dir",
        d,
        "set",
        "--timeline-file",
        timeline.to_str().expect("utf-8"),
    ]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("timeline[0].at"));
    let body = dir.path().join("news.md");
    std::fs::write(&body, "The **GT** of fr2 was replaced.").expect("body");
    let posted = slamboard(&[
        "admin",
        "challenge",
        "--data-dir",
        d,
        "announce",
        "--title",
        "fr2 replaced",
        "--body-file",
        body.to_str().expect("utf-8"),
    ]);
    assert!(
        posted.status.success(),
        "{}",
        String::from_utf8_lossy(&posted.stderr)
    );
    assert!(
        String::from_utf8_lossy(&posted.stdout).contains("announcement 1 posted: fr2 replaced")
    );
}

#[test]
fn admin_organiser_tools_work_on_the_data_dir_ask_before_deleting_and_are_audited() {
    let dir = tempfile::tempdir().expect("dir");
    let d = dir.path().to_str().expect("utf-8");
    create_chief(d);
    let ok = |args: &[&str]| {
        let o = slamboard(args);
        let text = String::from_utf8_lossy(&o.stdout).into_owned();
        assert!(
            o.status.success(),
            "{args:?}: {text} {}",
            String::from_utf8_lossy(&o.stderr)
        );
        text
    };
    ok(&[
        "admin",
        "create-track",
        "--data-dir",
        d,
        "--slug",
        "t",
        "--name",
        "First",
    ]);
    let cloned = ok(&[
        "admin",
        "clone-track",
        "--data-dir",
        d,
        "--track",
        "t",
        "--slug",
        "t2",
        "--name",
        "Second",
    ]);
    assert!(cloned.contains("track 't2' created from 't'"), "{cloned}");
    assert!(ok(&["admin", "archive-track", "--data-dir", d, "--track", "t"]).contains("archived"));
    let refused = slamboard(&["admin", "delete-track", "--data-dir", d, "--track", "t2"]);
    assert!(!refused.status.success());
    assert!(
        String::from_utf8_lossy(&refused.stderr).contains("--yes"),
        "{}",
        String::from_utf8_lossy(&refused.stderr)
    );
    assert!(
        ok(&[
            "admin",
            "delete-track",
            "--data-dir",
            d,
            "--track",
            "t2",
            "--yes"
        ])
        .contains("deleted")
    );
    let edit = || {
        slamboard(&[
            "admin",
            "edit-sequence",
            "--data-dir",
            d,
            "--track",
            "t",
            "--slug",
            "nope",
            "--name",
            "x",
        ])
    };
    let archived = edit();
    assert!(!archived.status.success());
    assert!(String::from_utf8_lossy(&archived.stderr).contains("archived"));
    assert!(
        ok(&[
            "admin",
            "archive-track",
            "--data-dir",
            d,
            "--track",
            "t",
            "--undo"
        ])
        .contains("unarchived")
    );
    let missing = edit();
    assert!(!missing.status.success());
    assert!(String::from_utf8_lossy(&missing.stderr).contains("sequence 'nope'"));
    let users = ok(&["admin", "users", "--data-dir", d, "--q", "chi"]);
    assert!(
        users.contains("chief") && users.contains("organiser"),
        "{users}"
    );
    // Nobody takes their own role away here either: the command line is not that organiser,
    // so it may, and the change is audited.
    let u = ok(&[
        "admin",
        "user",
        "--data-dir",
        d,
        "--username",
        "chief",
        "--disable",
    ]);
    assert!(u.contains("disabled"), "{u}");
    let zip_path = dir.path().join("t.zip");
    let exported = ok(&[
        "admin",
        "export",
        "--data-dir",
        d,
        "--track",
        "t",
        "--out",
        zip_path.to_str().expect("utf-8"),
    ]);
    assert!(exported.contains("0 submission(s)"), "{exported}");
    let zip = zip::ZipArchive::new(std::fs::File::open(&zip_path).expect("zip")).expect("a zip");
    let mut names: Vec<&str> = zip.file_names().collect();
    names.sort_unstable();
    assert_eq!(names, vec!["results.json", "submissions.csv"]);
    let audit = ok(&["admin", "audit", "--data-dir", d]);
    let actions: Vec<&str> = audit.lines().filter_map(|l| l.split("  ").nth(2)).collect();
    assert_eq!(
        actions,
        vec![
            "user.disable",
            "track.update",
            "track.delete",
            "track.update",
            "track.clone",
            "track.create",
            "user.create_organiser"
        ],
        "{audit}"
    );
    assert!(
        audit.lines().all(|l| l.contains("(slamboard admin)")),
        "{audit}"
    );
}

async fn cli_stdin(args: Vec<String>, token: Option<String>, input: &str) -> std::process::Output {
    let input = input.to_owned();
    tokio::task::spawn_blocking(move || {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_slamboard"));
        cmd.args(&args)
            .env_remove("SLAMBOARD_TOKEN")
            .env_remove("SLAMBOARD_SERVER")
            .stdin(std::process::Stdio::piped())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped());
        if let Some(t) = token {
            cmd.env("SLAMBOARD_TOKEN", t);
        }
        let mut child = cmd.spawn().expect("the binary runs");
        std::io::Write::write_all(child.stdin.as_mut().expect("stdin"), input.as_bytes())
            .expect("stdin");
        child.wait_with_output().expect("exits")
    })
    .await
    .expect("join")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn account_and_team_commands_drive_the_server() {
    let r = running().await;
    let base = r.base.clone();
    let run = |args: &[&str], token: &str| {
        cli(
            s(&[&args[..1], &["--server", &base], &args[1..]].concat()),
            Some(token.to_owned()),
        )
    };
    let show = run(&["team", "show"], &r.team).await;
    assert!(show.status.success(), "{}", out(&show));
    let v: serde_json::Value = serde_json::from_slice(&show.stdout).expect("json");
    assert_eq!(v["captain"], "alice");
    let old = v["invite"].as_str().expect("code").to_owned();
    let rotated = run(&["team", "new-invite"], &r.team).await;
    let v: serde_json::Value = serde_json::from_slice(&rotated.stdout).expect("json");
    let code = v["invite"].as_str().expect("code").to_owned();
    assert_ne!(code, old);
    // A second account joins with the new code, is removed only with --yes.
    r.app.register("bea", serde_json::json!({})).await;
    let bea = r.app.token("bea", "a-long-password").await;
    let stale = run(&["team", "join", &old], &bea).await;
    assert_eq!(stale.status.code(), Some(1), "{}", out(&stale));
    assert!(out(&stale).contains("not valid"), "{}", out(&stale));
    let joined = run(&["team", "join", &code], &bea).await;
    assert!(joined.status.success(), "{}", out(&joined));
    let ask = run(&["team", "remove", "bea"], &r.team).await;
    assert_eq!(ask.status.code(), Some(2));
    assert!(out(&ask).contains("--yes"));
    let removed = run(&["team", "remove", "bea", "--yes"], &r.team).await;
    assert!(removed.status.success(), "{}", out(&removed));
    assert_eq!(
        r.app.get("/api/v1/team", Some(&bea)).await.status.as_u16(),
        403
    );
    // The account: an address (the current password from standard input; it waits for its
    // link), notifications kept where not given, a password change.
    let no_password = run(&["account", "email", "alice@example.org"], &r.team).await;
    assert_eq!(no_password.status.code(), Some(2), "{}", out(&no_password));
    let email = cli_stdin(
        s(&["account", "--server", &base, "email", "alice@example.org"]),
        Some(r.team.clone()),
        "a-long-password\n",
    )
    .await;
    assert!(email.status.success(), "{}", out(&email));
    run(&["account", "notify", "--results", "true"], &r.team).await;
    let notify = run(&["account", "notify", "--announcements", "true"], &r.team).await;
    let v: serde_json::Value = serde_json::from_slice(&notify.stdout).expect("json");
    assert_eq!(v["pending_email"], "alice@example.org", "{v}");
    assert_eq!(
        v["notifications"],
        serde_json::json!({"results": true, "deadlines": false, "announcements": true})
    );
    let pw = cli_stdin(
        s(&["account", "--server", &base, "password"]),
        Some(r.team.clone()),
        "a-long-password\nanother-long-passphrase-7\n",
    )
    .await;
    assert!(pw.status.success(), "{}", out(&pw));
    r.app.token("alice", "another-long-passphrase-7").await;
    let _ = &r.org;
}

#[test]
fn admin_link_prints_a_working_link_on_the_public_address() {
    let dir = tempfile::tempdir().expect("dir");
    let d = dir.path().to_str().expect("utf-8");
    create_chief(d);
    let link = slamboard(&[
        "admin",
        "link",
        "--data-dir",
        d,
        "--username",
        "chief",
        "--public-url",
        "https://board.example.org",
    ]);
    let text = String::from_utf8_lossy(&link.stdout).into_owned();
    assert!(
        link.status.success(),
        "{text} {}",
        String::from_utf8_lossy(&link.stderr)
    );
    assert!(
        text.starts_with("https://board.example.org/reset/lnk_"),
        "{text}"
    );
    let verify = slamboard(&[
        "admin",
        "link",
        "--data-dir",
        d,
        "--username",
        "chief",
        "--purpose",
        "verify",
    ]);
    assert!(!verify.status.success());
    assert!(String::from_utf8_lossy(&verify.stderr).contains("no e-mail address"));
    let names = slamboard(&["admin", "team-name", "--data-dir", d]);
    assert!(String::from_utf8_lossy(&names.stdout).contains("0 team name(s) awaiting approval"));
    let audit = slamboard(&["admin", "audit", "--data-dir", d]);
    assert!(String::from_utf8_lossy(&audit.stdout).contains("user.reset_link"));
}

/// `slamboard admin create-organiser` of `chief` on the data directory `d`.
fn create_chief(d: &str) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_slamboard"))
        .args([
            "admin",
            "create-organiser",
            "--data-dir",
            d,
            "--username",
            "chief",
            "--password-stdin",
        ])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("runs");
    std::io::Write::write_all(
        child.stdin.as_mut().expect("stdin"),
        b"a-long-organiser-password\n",
    )
    .expect("password");
    assert!(child.wait().expect("exits").success());
}

/// A real HTTP worker process (`slamboard worker --server`) names itself, is listed by that
/// name, starts a job within about a second of its upload (its claim waits on the server),
/// and serves its own metrics on `--metrics-bind`.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_http_worker_process_is_listed_by_its_name_starts_at_once_and_serves_its_metrics() {
    let app = TestApp::with_config(|c| c.in_process_worker = false).await;
    let org = app.organiser().await;
    app.standard_track(&org, serde_json::json!({})).await;
    let (team, _) = app.team("alice", "Alpha").await;
    let served = app.serve_tcp().await;
    let token = app
        .worker_token(&org, serde_json::json!({"name": "lab", "tracks": ["t"]}))
        .await;
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port();
    let cache = tempfile::tempdir().expect("cache");
    /// The worker process, stopped however the test ends.
    struct Stopped(std::process::Child);
    impl Drop for Stopped {
        fn drop(&mut self) {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
    let _worker = Stopped(
        Command::new(env!("CARGO_BIN_EXE_slamboard"))
            .args([
                "worker",
                "--server",
                &served.base(),
                "--worker-name",
                "box-7",
            ])
            .args(["--metrics-bind", &format!("127.0.0.1:{port}")])
            .args(["--data-dir", &cache.path().display().to_string()])
            .env("SLAMBOARD_WORKER_TOKEN", &token)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .expect("the worker starts"),
    );
    let http = slamboard_server::outbound::client();
    let metrics = format!("http://127.0.0.1:{port}/metrics");
    let listed = std::time::Instant::now();
    loop {
        let workers = app.get("/api/v1/workers", Some(&org)).await.json();
        if workers.as_array().is_some_and(|w| {
            w.iter()
                .any(|w| w["name"] == "box-7" && w["kind"] == "http")
        }) {
            assert_eq!(workers[0]["tracks"], serde_json::json!(["t"]), "{workers}");
            break;
        }
        assert!(
            listed.elapsed() < std::time::Duration::from_secs(20),
            "not listed: {workers}"
        );
        tokio::time::sleep(std::time::Duration::from_millis(100)).await;
    }
    // Idle in its waiting claim: an upload is started at once, not at the next poll.
    tokio::time::sleep(std::time::Duration::from_millis(500)).await;
    let uploaded = std::time::Instant::now();
    let id = app
        .submit(
            &team,
            "t",
            &[
                ("fr1", "freiburg1_xyz-rgbdslam.txt"),
                ("fr2", "fr2_desk_ORB.txt"),
            ],
            "via-box-7",
        )
        .await
        .id();
    let mut started = None;
    loop {
        let s = app.submission(&id, &team).await;
        if started.is_none() && s["status"] != "queued" {
            started = Some(uploaded.elapsed());
        }
        if s["status"] == "done" {
            break;
        }
        assert!(
            uploaded.elapsed() < std::time::Duration::from_secs(60),
            "{s}"
        );
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    }
    let started = started.expect("it started");
    assert!(
        started < std::time::Duration::from_millis(1500),
        "started {started:?} after the upload"
    );
    let text = http
        .get(&metrics)
        .send()
        .await
        .expect("metrics")
        .text()
        .await
        .expect("text");
    assert!(
        text.contains("slamboard_worker_claims_total{result=\"job\"} 1"),
        "{text}"
    );
    assert!(
        text.contains("slamboard_evaluation_duration_seconds_count 1"),
        "{text}"
    );
    let jobs = app.get("/api/v1/queue", Some(&org)).await.text();
    assert!(jobs.contains("box-7"), "the queue names the worker: {jobs}");
}

/// A real HTTP worker process killed (SIGKILL) mid-job: it goes quiet in the registry while
/// its lease holds, and the server's reaper queues the job again within seconds of the lease's
/// end with no other worker claiming.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_killed_http_worker_process_shows_quiet_and_its_job_is_queued_again_by_the_server() {
    let app = TestApp::with_config(|c| c.in_process_worker = false).await;
    let org = app.organiser().await;
    app.standard_track(&org, serde_json::json!({})).await;
    let (team, _) = app.team("alice", "Alpha").await;
    let served = app.serve_tcp().await;
    let token = app
        .worker_token(&org, serde_json::json!({"name": "lab"}))
        .await;
    let id = app
        .submit(
            &team,
            "t",
            &[("fr1", "freiburg1_xyz-rgbdslam.txt")],
            "doomed",
        )
        .await
        .id();
    let cache = tempfile::tempdir().expect("cache");
    let mut worker = Command::new(env!("CARGO_BIN_EXE_slamboard"))
        .args([
            "worker",
            "--server",
            &served.base(),
            "--worker-name",
            "box-9",
        ])
        .args(["--data-dir", &cache.path().display().to_string()])
        .env("SLAMBOARD_WORKER_TOKEN", &token)
        .env("SLAMBOARD_TEST_EVAL_DELAY_MS", "60000")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("the worker starts");
    let q = format!("SELECT state FROM jobs WHERE submission_id = '{id}'");
    let started = std::time::Instant::now();
    while app.text(&q).await != "running" {
        assert!(
            started.elapsed() < std::time::Duration::from_secs(20),
            "never claimed"
        );
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    }
    worker.kill().expect("kill -9");
    let _ = worker.wait();
    let quiet = |body: &serde_json::Value| {
        body.as_array()
            .and_then(|w| w.iter().find(|w| w["name"] == "box-9"))
            .map(|w| (w["quiet"].clone(), w["job"].clone()))
    };
    let workers = app.get("/api/v1/workers", Some(&org)).await.json();
    assert_eq!(
        quiet(&workers),
        Some((serde_json::json!(false), serde_json::json!(id))),
        "{workers}"
    );
    // Half the lease (30 s) later: quiet, the job still running under the lease.
    app.clock.advance(16_000);
    let workers = app.get("/api/v1/workers", Some(&org)).await.json();
    assert_eq!(
        quiet(&workers),
        Some((serde_json::json!(true), serde_json::json!(id))),
        "{workers}"
    );
    assert_eq!(app.text(&q).await, "running");
    // The lease ends: the server's reaper queues it again, nobody claiming.
    app.clock.advance(15_000);
    let after = std::time::Instant::now();
    while app.text(&q).await != "queued" {
        assert!(
            after.elapsed() < slamboard_server::queue::REAP_INTERVAL * 3,
            "still running {:?} after the lease's end",
            after.elapsed()
        );
        tokio::time::sleep(std::time::Duration::from_millis(100)).await;
    }
}
