use std::path::PathBuf;

use nalgebra::{UnitQuaternion, Vector3};
use serde_json::Value;

use super::reader::{check_tum, read_csv, read_tum};
use super::*;
use crate::formats::{Format, parse_path, parse_reader};
use crate::trajectory::Rotations;

fn shared(path: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data")
        .join(path)
}

fn json(path: &str) -> Value {
    let text = std::fs::read_to_string(shared(path)).expect("shared data beside the repository");
    serde_json::from_str(&text).expect("json")
}

fn mode_of(name: &str) -> Mode {
    name.parse().expect("a mode")
}

fn f64s(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

fn hex32(v: &Value) -> u32 {
    u32::from_str_radix(v.as_str().expect("hex"), 16).expect("hex")
}

#[test]
fn the_tables_are_the_official_float32_bits_on_the_official_grids() {
    let tables = json("official/f32_tables.json");
    for (name, rows) in tables.as_object().expect("object") {
        let grid = mode_of(name).grid().expect("a compatibility mode");
        let rows = rows.as_array().expect("rows");
        assert_eq!(grid.len(), rows.len(), "{name}");
        let s = grid.s_values();
        for (k, row) in rows.iter().enumerate() {
            let expected_s: f64 = row[0].as_str().expect("s").parse().expect("s");
            assert_eq!(s[k].to_bits(), expected_s.to_bits(), "{name} point {k}");
            assert_eq!(grid.table[k].0, hex32(&row[1]), "{name} threshold {k}");
            let w = if row[2].is_null() { 0 } else { hex32(&row[2]) };
            assert_eq!(grid.table[k].1, w, "{name} weight {k}");
        }
    }
    assert_eq!(
        Mode::RmHead.grid().map(|g| g.s_values()[18]),
        Some(0.9500000000000003)
    );
}

#[test]
fn every_official_output_is_reproduced_with_equal_bits() {
    let mut cases = 0;
    for name in ["rm-head", "rm-dec2024", "rm-superloc"] {
        let mode = mode_of(name);
        for case in json(&format!("official/{name}.json"))
            .as_array()
            .expect("cases")
        {
            let file = |key: &str| shared(&format!("real/{}", case[key].as_str().expect("name")));
            let label = format!("{name} {}", case["case"]);
            let (gt_path, est_path) = (file("gt"), file("est"));
            for p in [&gt_path, &est_path] {
                let bytes = std::fs::read(p).expect("file");
                check_tum(mode, "f.txt", bytes.as_slice()).expect("official TUM reader reads it");
            }
            let gt = parse_path(&gt_path, Format::Auto, 2_000_000)
                .expect("gt")
                .trajectory;
            let est = parse_path(&est_path, Format::Auto, 2_000_000)
                .expect("est")
                .trajectory;
            let r = score(&gt, &est, mode).expect(&label);
            assert_eq!(
                (r.r_p as f32).to_bits(),
                hex32(&case["R_p_f32_hex"]),
                "{label} R_p"
            );
            assert_eq!(
                (r.r_r as f32).to_bits(),
                hex32(&case["R_r_f32_hex"]),
                "{label} R_r"
            );
            assert_eq!(
                r.r_p.to_bits(),
                case["R_p"].as_f64().expect("R_p").to_bits(),
                "{label}"
            );
            assert_eq!(
                r.r_r.to_bits(),
                case["R_r"].as_f64().expect("R_r").to_bits(),
                "{label}"
            );
            assert_eq!(
                r.n_gt as u64,
                case["n_gt"].as_u64().expect("n_gt"),
                "{label}"
            );
            assert_eq!(
                r.matched as u64,
                case["matched"].as_u64().expect("m"),
                "{label}"
            );
            assert_eq!(r.n as u64, case["n"].as_u64().expect("n"), "{label}");
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(
                bits(&r.f1_v),
                bits(&f64s(&case["f1_trans"])),
                "{label} f1_trans"
            );
            assert_eq!(
                bits(&r.f1_w),
                bits(&f64s(&case["f1_rot"])),
                "{label} f1_rot"
            );
            cases += 1;
        }
    }
    assert_eq!(cases, 21);
}

#[test]
fn the_maximum_is_the_auc_of_f1_one_which_a_perfect_estimate_approaches() {
    let maxima: Vec<String> = [Mode::RmHead, Mode::RmDec2024, Mode::RmSuperloc]
        .iter()
        .map(|m| format!("{:.4}", m.max_score()))
        .collect();
    assert_eq!(maxima, ["0.7787", "1.0000", "0.9512"]);
    // The ground truth scored against itself (case S1) has N - 1 errors for N rows, so its
    // recall is (N - 1) / N and it stays just below: COMPAT.md's 0.7786, 0.9998, 0.9510.
    for name in ["rm-head", "rm-dec2024", "rm-superloc"] {
        let s1 = &json(&format!("official/{name}.json"))[6];
        assert_eq!(s1["case"], "S1");
        let r_p = s1["R_p"].as_f64().expect("R_p");
        assert!(
            r_p < mode_of(name).max_score() && r_p > mode_of(name).max_score() - 3e-4,
            "{name}"
        );
    }
    assert!((Mode::Spec.max_score() - (1.0 - (-10.0f64).exp())).abs() < 1e-12);
}

#[test]
fn the_official_tum_reader_reads_the_real_files_as_spec_3_1_does() {
    for name in ["freiburg1_xyz-groundtruth.txt", "fr2_desk_ORB.txt"] {
        let bytes = std::fs::read(shared(&format!("real/{name}"))).expect("file");
        let official = read_tum(Mode::RmHead, name, &bytes).expect("reads");
        let spec = parse_reader(name, bytes.as_slice(), Format::Tum, 2_000_000)
            .expect("reads")
            .trajectory;
        assert_eq!(official, spec);
    }
}

#[test]
fn tum_files_the_single_space_reader_would_misread_are_refused_naming_the_line() {
    let ok = "# t x y z qx qy qz qw\r\n1 0 0 0 0 0 0 1\r\n\n2 0 0 0 0 0 0 1\n";
    assert!(check_tum(Mode::RmDec2024, "e.txt", ok.as_bytes()).is_ok());
    for (text, line, what) in [
        ("1 0 0 0 0 0 0 1\n2\t0 0 0 0 0 0 1\n", 2, "tab"),
        ("1 0 0 0 0 0 0 1\n2 0  0 0 0 0 0 1\n", 2, "run of spaces"),
        (" 1 0 0 0 0 0 0 1\n", 1, "run of spaces"),
        ("1 0 0 0 0 0 0 1 \n", 1, "run of spaces"),
        ("\u{feff}1 0 0 0 0 0 0 1\n", 1, "byte-order mark"),
        ("1 0 0 0 0 0 0 1\n  # comment\n", 2, "run of spaces"),
    ] {
        let e = check_tum(Mode::RmHead, "e.txt", text.as_bytes()).expect_err(what);
        assert_eq!(e.line, Some(line), "{what}");
        let message = e.to_string();
        assert!(
            message.starts_with(&format!("e.txt:{line}: robustness mode rm-head:")),
            "{message}"
        );
        assert!(message.contains(what), "{message}");
    }
}

/// A smooth motion that starts at `t0` (orientation near the identity there), sampled at
/// `rate` Hz, as TUM text; `wobble` adds a high-frequency error.
fn tum_text(t0: f64, rate: f64, n: usize, wobble: f64) -> String {
    tum_text_from(t0, t0, rate, n, wobble)
}

/// [`tum_text`] of the motion that starts at `origin`, sampled from `start`.
fn tum_text_from(origin: f64, start: f64, rate: f64, n: usize, wobble: f64) -> String {
    let mut out = String::new();
    for i in 0..n {
        let stamp = start + i as f64 / rate;
        let t = stamp - origin;
        let q = UnitQuaternion::from_euler_angles(
            0.1 * t,
            0.05 * t + wobble * (7.0 * t).sin(),
            0.3 * t,
        );
        let c = q.coords;
        out.push_str(&format!(
            "{stamp:.6} {:.6} {:.6} {:.6} {:.9} {:.9} {:.9} {:.9}\n",
            t.sin() + wobble * (5.0 * t).cos(),
            0.5 * t,
            (0.5 * t).cos(),
            c.x,
            c.y,
            c.z,
            c.w
        ));
    }
    out
}

fn tum(text: &str) -> Trajectory {
    parse_reader("t.txt", text.as_bytes(), Format::Tum, 2_000_000)
        .expect("parses")
        .trajectory
}

#[test]
fn an_estimate_that_starts_late_is_shifted_onto_the_first_ground_truth_stamp() {
    // The first-stamp offset makes the estimate's first pose coincide with the GT's: an
    // estimate that starts 5 s late is matched 5 s too early, so it is scored against the
    // wrong poses and loses; one that starts at the GT's first stamp is perfect.
    let gt = tum(&tum_text(100.0, 10.0, 300, 0.0));
    let same = score(&gt, &tum(&tum_text(100.0, 10.0, 300, 0.0)), Mode::RmHead).expect("scores");
    assert_eq!(
        same.inliers_v,
        vec![299; 19],
        "every error of a perfect estimate is an inlier"
    );
    let late = score(
        &gt,
        &tum(&tum_text_from(100.0, 105.0, 10.0, 250, 0.0)),
        Mode::RmHead,
    )
    .expect("scores");
    assert_eq!(late.matched, 250);
    assert!(
        late.r_p < same.r_p - 0.1,
        "{} against {}",
        late.r_p,
        same.r_p
    );
    assert!(late.inliers_v[10] < 200, "{:?}", late.inliers_v);
    // The recall counts every GT row: 250 matched of 300.
    assert_eq!(late.n_gt, 300);
}

#[test]
fn duplicate_stamps_in_either_file_are_kept_and_matched_to_the_first_minimum() {
    let base = tum_text(0.0, 10.0, 50, 0.0);
    let mut lines: Vec<&str> = base.lines().collect();
    // The GT repeats its pose 10; the estimate repeats its pose 20.
    lines.insert(10, lines[10]);
    let gt_text = lines.join("\n");
    let gt = tum(&gt_text);
    let mut est_lines: Vec<&str> = base.lines().collect();
    est_lines.insert(20, est_lines[20]);
    let est = tum(&est_lines.join("\n"));
    let r = score(&gt, &est, Mode::RmDec2024).expect("scores");
    // 51 GT rows as read; the estimate (51 rows, the driver at equal counts) matches each of
    // its rows, its duplicate too, and a duplicated GT stamp matches its first copy.
    assert_eq!((r.n_gt, r.matched, r.n), (51, 51, 50));
    let pairs = first_minimum_matches(
        est.stamps().unwrap_or(&[]),
        gt.stamps().unwrap_or(&[]),
        0.0,
        0.2,
    );
    assert_eq!(pairs[10], (10, 10));
    assert_eq!(
        pairs[11],
        (11, 12),
        "GT row 11 is the duplicate of 10, row 12 is t = 1.1"
    );
    assert_eq!(
        pairs[20],
        (20, 21),
        "t = 2.0 is GT row 21 after the GT's duplicate"
    );
    assert_eq!(
        pairs[21],
        (21, 21),
        "the estimate's duplicate matches the same GT row"
    );
    // Every error is zero: a perfect score over 50 errors and 51 GT rows.
    assert_eq!(r.inliers_v.last(), Some(&50));
}

#[test]
fn the_fast_matching_equals_the_official_scan() {
    // A deterministic pseudo-random mix of rates, duplicates and gaps.
    let mut x: u64 = 0x2545_f491_4f6c_dd1d;
    let mut next = || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        (x % 1000) as f64 / 1000.0
    };
    for round in 0..40 {
        let mut long = Vec::new();
        let mut t = 1_400_000_000.0 + round as f64;
        for _ in 0..300 {
            let r = next();
            t += if r < 0.1 {
                0.0
            } else if r < 0.15 {
                2.0
            } else {
                0.033 * r
            };
            long.push(t);
        }
        let mut short = Vec::new();
        let mut t = long[0] + next() - 0.5;
        for _ in 0..120 {
            let r = next();
            t += if r < 0.1 { 0.0 } else { 0.1 * r };
            short.push(t);
        }
        let shift = next() - 0.5;
        for max_diff in [0.01, 0.2, 0.5] {
            let fast = first_minimum_matches(&short, &long, shift, max_diff);
            let mut unsorted = long.clone();
            unsorted.push(f64::MIN);
            let slow: Vec<_> = first_minimum_matches(&short, &unsorted, shift, max_diff);
            assert_eq!(fast, slow, "round {round}, max_diff {max_diff}");
        }
    }
}

#[test]
fn stamps_in_nanoseconds_are_read_as_seconds() {
    let text = tum_text(1_403_715_273.0, 20.0, 200, 0.0);
    let ns: String = text
        .lines()
        .map(|l| {
            let (t, rest) = l.split_once(' ').expect("fields");
            let t: f64 = t.parse().expect("stamp");
            format!("{} {rest}\n", (t * 1e9).round() as u64)
        })
        .collect();
    let gt = tum(&text);
    let r = score(&gt, &tum(&ns), Mode::RmSuperloc).expect("scores");
    assert_eq!((r.matched, r.n), (200, 199));
    assert_eq!(r, score(&gt, &gt, Mode::RmSuperloc).expect("scores"));
}

#[test]
fn fewer_than_two_matched_pairs_fail_with_a_message() {
    let gt = tum(&tum_text(0.0, 10.0, 100, 0.0));
    // One estimate pose only.
    let e = score(&gt, &tum(&tum_text(3.0, 10.0, 1, 0.0)), Mode::RmHead).expect_err("one pair");
    assert_eq!(
        e.to_string(),
        "1 pose pair(s) matched within 0.2 s after the first-stamp shift; rm-head needs at least 2"
    );
    let kitti = Trajectory::new(
        None,
        vec![Vector3::zeros(); 3],
        Rotations::Matrices(vec![nalgebra::Matrix3::identity(); 3]),
    );
    assert_eq!(
        score(&gt, &kitti, Mode::RmHead),
        Err(CompatError::NoStamps { mode: Mode::RmHead })
    );
    assert_eq!(score(&gt, &gt, Mode::Spec), Err(CompatError::NotCompat));
}

fn csv_of(text: &str, wxyz_columns: bool, header: &str) -> String {
    let mut out = format!("{header}\n");
    for l in text.lines() {
        let f: Vec<f64> = l.split(' ').map(|v| v.parse().expect("number")).collect();
        let q = if wxyz_columns {
            [f[7], f[4], f[5], f[6]]
        } else {
            [f[4], f[5], f[6], f[7]]
        };
        out.push_str(&format!(
            "{},{},{},{},{},{},{},{}\n",
            (f[0] * 1e9).round() as u64,
            f[1],
            f[2],
            f[3],
            q[0],
            q[1],
            q[2],
            q[3]
        ));
    }
    out
}

#[test]
fn a_csv_ground_truth_is_read_in_either_quaternion_order_by_the_first_row_guess() {
    let text = tum_text(100.0, 20.0, 200, 0.0);
    let est = tum(&text);
    let perfect = score(&est, &est, Mode::RmHead).expect("scores");
    let euroc_header = "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z []";
    // The trajectory's first orientation has w near 1, so both orders are guessed right.
    for (wxyz, header) in [(true, euroc_header), (false, "t,x,y,z,qx,qy,qz,qw")] {
        let csv = csv_of(&text, wxyz, header);
        let gt = read_csv(Mode::RmHead, "gt.csv", csv.as_bytes(), 2_000_000).expect("reads");
        assert_eq!(gt.len(), 200);
        let r = score(&gt, &est, Mode::RmHead).expect("scores");
        assert_eq!(r, perfect, "{header}");
    }
    // Named columns in another order are found by name.
    let mut shuffled = String::from("qw,qx,qy,qz,Time,tx,ty,tz\n");
    for l in text.lines() {
        let f: Vec<&str> = l.split(' ').collect();
        shuffled.push_str(&format!(
            "{},{},{},{},{},{},{},{}\n",
            f[7], f[4], f[5], f[6], f[0], f[1], f[2], f[3]
        ));
    }
    let gt = read_csv(Mode::RmHead, "gt.csv", shuffled.as_bytes(), 2_000_000).expect("reads");
    assert_eq!(score(&gt, &est, Mode::RmHead), Ok(perfect));
}

#[test]
fn the_quaternion_guess_misreads_a_w_first_file_whose_first_z_is_larger_than_w() {
    // A trajectory turned by more than 90 degrees about z at its start: |z| > |w| on the first
    // row, so the w-first columns are taken as x y z w, as the official reader does.
    let mut text = String::new();
    for i in 0..100 {
        let t = 100.0 + i as f64 * 0.05;
        let q = UnitQuaternion::from_euler_angles(0.0, 0.0, 2.5 + 0.4 * (t - 100.0));
        let c = q.coords;
        text.push_str(&format!(
            "{t} {} 0 0 {} {} {} {}\n",
            0.3 * t,
            c.x,
            c.y,
            c.z,
            c.w
        ));
    }
    let csv = csv_of(
        &text,
        true,
        "#timestamp [ns],p_RS_R_x [m],p_RS_R_y [m],p_RS_R_z [m],q_RS_w [],q_RS_x [],q_RS_y [],q_RS_z []",
    );
    let misread = read_csv(Mode::RmHead, "gt.csv", csv.as_bytes(), 2_000_000).expect("reads");
    let right = tum(&text);
    assert!(
        misread
            .unit_quaternion(0)
            .angle_to(&right.unit_quaternion(0))
            > 0.5
    );
    let r = score(&misread, &right, Mode::RmHead).expect("scores");
    assert!(
        r.r_r < Mode::RmHead.max_score(),
        "the misreading shows in R_r: {}",
        r.r_r
    );
}

#[test]
fn a_csv_without_a_header_row_or_with_missing_columns_is_refused() {
    let e =
        read_csv(Mode::RmHead, "e.csv", "1,0,0,0,1,0,0,0\n".as_bytes(), 10).expect_err("no header");
    assert!(
        e.to_string()
            .starts_with("e.csv:1: robustness mode rm-head: the first row is data"),
        "{e}"
    );
    let e = read_csv(Mode::RmHead, "e.csv", "a,b\n1,0,0,0,1,0,0\n".as_bytes(), 10)
        .expect_err("7 fields");
    assert!(
        e.to_string()
            .starts_with("e.csv:2: robustness mode rm-head: the row has 7"),
        "{e}"
    );
    let e = read_csv(
        Mode::RmHead,
        "e.csv",
        "a,b\n2,0,0,0,1,0,0,0\n1,0,0,0,1,0,0,0\n".as_bytes(),
        10,
    )
    .expect_err("decreasing");
    assert_eq!(e.line, Some(3));
}
