//! The `slamboard` binary's command line, run as a user runs it.

use std::path::PathBuf;
use std::process::Command;

fn data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data/real")
        .join(name)
}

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
