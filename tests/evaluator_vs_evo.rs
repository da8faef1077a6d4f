//! slamboard's numbers against evo 1.38.1 on the real trajectories of `../shared/data/real`.
//!
//! Every statistic of ATE (translation and rotation) and RPE (translation and rotation) must
//! agree with evo to 1e-9 relative. The reference values were produced by
//! `bench/evo_reference.py`, which runs the evo command written above each row with
//! `--save_results` and reads the full-precision `stats.json`.

use approx::assert_relative_eq;
use slamboard_evaluator::formats::{self, attach_times};
use slamboard_evaluator::stats::Stats;
use slamboard_evaluator::{AlignMode, Format, Params, Report, evaluate};
use slamboard_tests::real_data;

/// (case, metric, [rmse, mean, median, std, min, max, sse]) as evo printed them.
const EVO: &[(&str, &str, [f64; 7])] = &[
    // fr1_rgbdslam_se3
    // evo_ape tum freiburg1_xyz-groundtruth.txt freiburg1_xyz-rgbdslam.txt -a -r trans_part
    (
        "fr1_rgbdslam_se3",
        "ate",
        [
            0.013470088849733695,
            0.012024498709110232,
            0.011183186775061079,
            0.006070809205890624,
            0.0009550461813178077,
            0.03475954589500904,
            0.14243298549148023,
        ],
    ),
    // evo_ape tum freiburg1_xyz-groundtruth.txt freiburg1_xyz-rgbdslam.txt -a -r angle_deg
    (
        "fr1_rgbdslam_se3",
        "ate_rot_deg",
        [
            2.057699602015454,
            2.0246954819201015,
            2.0008410866936015,
            0.3670638331773976,
            0.7419583981755216,
            3.6395908313084084,
            3323.790206925627,
        ],
    ),
    // evo_rpe tum freiburg1_xyz-groundtruth.txt freiburg1_xyz-rgbdslam.txt -a -r trans_part
    (
        "fr1_rgbdslam_se3",
        "rpe_trans",
        [
            0.005764370848928318,
            0.004815609470203963,
            0.0041388577993644255,
            0.003168260834346895,
            0.00017106115346215636,
            0.020865814532330103,
            0.02605072948663607,
        ],
    ),
    // evo_rpe tum freiburg1_xyz-groundtruth.txt freiburg1_xyz-rgbdslam.txt -a -r angle_deg
    (
        "fr1_rgbdslam_se3",
        "rpe_rot_deg",
        [
            0.3536131610447985,
            0.3003065811400405,
            0.2621389996694454,
            0.1867035751882509,
            0.01693714352371137,
            1.6332960623334538,
            98.03313784865017,
        ],
    ),
    // fr1_drift_se3
    // evo_ape tum freiburg1_xyz-groundtruth.txt freiburg1_xyz-rgbdslam_drift.txt -a -r trans_part
    (
        "fr1_drift_se3",
        "ate",
        [
            0.013470118951368277,
            0.01202451606220223,
            0.011183137957357257,
            0.006070841624836825,
            0.0009555203012451527,
            0.034759897174092724,
            0.1424336220827485,
        ],
    ),
    // evo_ape tum freiburg1_xyz-groundtruth.txt freiburg1_xyz-rgbdslam_drift.txt -a -r angle_deg
    (
        "fr1_drift_se3",
        "ate_rot_deg",
        [
            2.0577024866830285,
            2.0246981434717886,
            2.000898816873237,
            0.36706532323744634,
            0.7420133583912549,
            3.639636704513841,
            3323.7995261056917,
        ],
    ),
    // evo_rpe tum freiburg1_xyz-groundtruth.txt freiburg1_xyz-rgbdslam_drift.txt -a -r trans_part
    (
        "fr1_drift_se3",
        "rpe_trans",
        [
            0.005764378833030764,
            0.004815612031956734,
            0.004138810593404495,
            0.003168271466962175,
            0.0001712580426439382,
            0.020865165925125582,
            0.026050801651263403,
        ],
    ),
    // evo_rpe tum freiburg1_xyz-groundtruth.txt freiburg1_xyz-rgbdslam_drift.txt -a -r angle_deg
    (
        "fr1_drift_se3",
        "rpe_rot_deg",
        [
            0.3536135361731567,
            0.3003084171178446,
            0.2621392221832407,
            0.18670133254226942,
            0.016909563098492793,
            1.633283747382841,
            98.03334584446938,
        ],
    ),
    // fr1_orb_mono_sim3
    // evo_ape tum freiburg1_xyz-groundtruth.txt freiburg1_xyz-ORB_kf_mono.txt -as -r trans_part
    (
        "fr1_orb_mono_sim3",
        "ate",
        [
            0.00975458189868511,
            0.008218698588816617,
            0.007909070259951356,
            0.005254032881924038,
            0.001876848097027465,
            0.027924001734076016,
            0.0030448597765809675,
        ],
    ),
    // evo_ape tum freiburg1_xyz-groundtruth.txt freiburg1_xyz-ORB_kf_mono.txt -as -r angle_deg
    (
        "fr1_orb_mono_sim3",
        "ate_rot_deg",
        [
            2.3718238676895185,
            2.337932793621365,
            2.398425757028739,
            0.3995231055289116,
            1.6174439505255604,
            3.1377126818815055,
            180.01755069893335,
        ],
    ),
    // evo_rpe tum freiburg1_xyz-groundtruth.txt freiburg1_xyz-ORB_kf_mono.txt -as -r trans_part
    (
        "fr1_orb_mono_sim3",
        "rpe_trans",
        [
            0.013834917845974076,
            0.01205827516547714,
            0.01114185876756802,
            0.0067825475920548625,
            0.0017835316098131222,
            0.030228647349587433,
            0.00593355350595041,
        ],
    ),
    // evo_rpe tum freiburg1_xyz-groundtruth.txt freiburg1_xyz-ORB_kf_mono.txt -as -r angle_deg
    (
        "fr1_orb_mono_sim3",
        "rpe_rot_deg",
        [
            0.8848489597243393,
            0.7877250571083381,
            0.6521635615683905,
            0.4030470393501372,
            0.18531357955894356,
            1.7399584217516801,
            24.27168812728261,
        ],
    ),
    // fr2_orb_se3
    // evo_ape tum fr2_desk_groundtruth.txt fr2_desk_ORB.txt -a -r trans_part
    (
        "fr2_orb_se3",
        "ate",
        [
            0.008118977562045396,
            0.007491776870216619,
            0.0074146298293173854,
            0.0031290695070394156,
            0.00034963619840638655,
            0.024299593694385224,
            0.14330528992361463,
        ],
    ),
    // evo_ape tum fr2_desk_groundtruth.txt fr2_desk_ORB.txt -a -r angle_deg
    (
        "fr2_orb_se3",
        "ate_rot_deg",
        [
            0.9890356583679113,
            0.959473081701525,
            0.9498012380328416,
            0.24000612286653536,
            0.1329505170355609,
            2.0248712164605105,
            2126.5883938795405,
        ],
    ),
    // evo_rpe tum fr2_desk_groundtruth.txt fr2_desk_ORB.txt -a -r trans_part
    (
        "fr2_orb_se3",
        "rpe_trans",
        [
            0.003490321374787296,
            0.003038087417500972,
            0.0027502883862044903,
            0.00171824565848989,
            0.0001319690055880846,
            0.019484678920166885,
            0.026472231989372555,
        ],
    ),
    // evo_rpe tum fr2_desk_groundtruth.txt fr2_desk_ORB.txt -a -r angle_deg
    (
        "fr2_orb_se3",
        "rpe_rot_deg",
        [
            0.28051922626732667,
            0.22955611958091923,
            0.1878184571190636,
            0.16122972513953604,
            0.006038945919658329,
            1.2594035027080106,
            170.99562189211144,
        ],
    ),
    // fr2_orb_none
    // evo_ape tum fr2_desk_groundtruth.txt fr2_desk_ORB.txt -r trans_part
    (
        "fr2_orb_none",
        "ate",
        [
            3.17399354190223,
            2.9496938875994747,
            2.594642464975095,
            1.1719816438389132,
            1.4603442833644174,
            5.066735062280106,
            21901.386898776578,
        ],
    ),
    // evo_ape tum fr2_desk_groundtruth.txt fr2_desk_ORB.txt -r angle_deg
    (
        "fr2_orb_none",
        "ate_rot_deg",
        [
            132.47858440681804,
            132.47716943107247,
            132.4539308513477,
            0.6122956519010668,
            130.88966897441395,
            134.51617878502748,
            38154950.759668425,
        ],
    ),
    // evo_rpe tum fr2_desk_groundtruth.txt fr2_desk_ORB.txt -r trans_part
    (
        "fr2_orb_none",
        "rpe_trans",
        [
            0.0034903213747872943,
            0.003038087417500967,
            0.002750288386204023,
            0.0017182456584898947,
            0.00013196900558823892,
            0.01948467892016712,
            0.026472231989372527,
        ],
    ),
    // evo_rpe tum fr2_desk_groundtruth.txt fr2_desk_ORB.txt -r angle_deg
    (
        "fr2_orb_none",
        "rpe_rot_deg",
        [
            0.28051922626732667,
            0.2295561195809192,
            0.18781845711906164,
            0.16122972513953607,
            0.0060389459196583985,
            1.259403502708011,
            170.99562189211142,
        ],
    ),
    // fr2_orb_mono_sim3
    // evo_ape tum fr2_desk_groundtruth.txt fr2_desk_ORB_kf_mono.txt -as -r trans_part
    (
        "fr2_orb_mono_sim3",
        "ate",
        [
            0.007729264783424151,
            0.007103615951625692,
            0.007099822211334254,
            0.0030463378840978545,
            0.0012163596984312152,
            0.015688557595242313,
            0.007049501022889132,
        ],
    ),
    // evo_ape tum fr2_desk_groundtruth.txt fr2_desk_ORB_kf_mono.txt -as -r angle_deg
    (
        "fr2_orb_mono_sim3",
        "ate_rot_deg",
        [
            0.8990557469372599,
            0.8644051078032178,
            0.856042831598476,
            0.24719434804344045,
            0.1968014079063722,
            1.3727157571729067,
            95.37954585990788,
        ],
    ),
    // evo_rpe tum fr2_desk_groundtruth.txt fr2_desk_ORB_kf_mono.txt -as -r trans_part
    (
        "fr2_orb_mono_sim3",
        "rpe_trans",
        [
            0.007069324681400412,
            0.005698826112083079,
            0.004931194320837705,
            0.004183148622186056,
            0.000570140246012192,
            0.035902583751541095,
            0.005847116119773673,
        ],
    ),
    // evo_rpe tum fr2_desk_groundtruth.txt fr2_desk_ORB_kf_mono.txt -as -r angle_deg
    (
        "fr2_orb_mono_sim3",
        "rpe_rot_deg",
        [
            0.387091383249909,
            0.33764218035227345,
            0.3039588717599408,
            0.18930794234075538,
            0.0542420238543898,
            0.9831285704635869,
            17.531249461400368,
        ],
    ),
    // kitti_orb_se3
    // evo_ape kitti KITTI_00_gt.txt KITTI_00_ORB.txt -a -r trans_part
    (
        "kitti_orb_se3",
        "ate",
        [
            1.303449714565045,
            1.1569971285389946,
            1.0656247695558074,
            0.6002822693968386,
            0.06931322021483205,
            3.587949120678975,
            7715.073440293025,
        ],
    ),
    // evo_ape kitti KITTI_00_gt.txt KITTI_00_ORB.txt -a -r angle_deg
    (
        "kitti_orb_se3",
        "ate_rot_deg",
        [
            0.7563005166348626,
            0.616516410542397,
            0.527891364129722,
            0.43806162465351683,
            0.11281953643424908,
            6.7525844536563655,
            2597.4087309096694,
        ],
    ),
    // evo_rpe kitti KITTI_00_gt.txt KITTI_00_ORB.txt -a -r trans_part
    (
        "kitti_orb_se3",
        "rpe_trans",
        [
            0.028120377017393467,
            0.019301310981394062,
            0.014709043438546707,
            0.0204503055722859,
            0.0003124002631130694,
            0.3027124905953364,
            3.5900304403455925,
        ],
    ),
    // evo_rpe kitti KITTI_00_gt.txt KITTI_00_ORB.txt -a -r angle_deg
    (
        "kitti_orb_se3",
        "rpe_rot_deg",
        [
            0.11497352125979238,
            0.05958345492311422,
            0.041074405275336325,
            0.09832966231153824,
            0.0022435537758794108,
            2.196615406942412,
            60.013854082576714,
        ],
    ),
    // kitti_sptam_se3
    // evo_ape kitti KITTI_00_gt.txt KITTI_00_SPTAM.txt -a -r trans_part
    (
        "kitti_sptam_se3",
        "ate",
        [
            3.7384879075826025,
            3.4909766330848586,
            3.642584641743261,
            1.3376748418045574,
            0.6947873474062781,
            7.7689774065712776,
            63466.341223376854,
        ],
    ),
    // evo_ape kitti KITTI_00_gt.txt KITTI_00_SPTAM.txt -a -r angle_deg
    (
        "kitti_sptam_se3",
        "ate_rot_deg",
        [
            1.7255397220511255,
            1.37712860994452,
            1.0407174490389552,
            1.0397134817095282,
            0.0866296938332659,
            9.979460604256174,
            13520.769976320667,
        ],
    ),
    // evo_rpe kitti KITTI_00_gt.txt KITTI_00_SPTAM.txt -a -r trans_part
    (
        "kitti_sptam_se3",
        "rpe_trans",
        [
            0.03491936757324094,
            0.023406450624852155,
            0.019159936772697353,
            0.025913322844850848,
            0.0009697613305206077,
            1.1360735895156642,
            5.535904531986603,
        ],
    ),
    // evo_rpe kitti KITTI_00_gt.txt KITTI_00_SPTAM.txt -a -r angle_deg
    (
        "kitti_sptam_se3",
        "rpe_rot_deg",
        [
            0.2963898432455661,
            0.24171640511349443,
            0.20101844220773246,
            0.17152293921846223,
            0.00405292071175594,
            2.5035551918825365,
            398.8251038732558,
        ],
    ),
    // v102_se3
    // evo_ape euroc V102_groundtruth.csv V102.txt -a -r trans_part
    (
        "v102_se3",
        "ate",
        [
            0.09172711520685733,
            0.08152162194619834,
            0.07791194901949527,
            0.042048648247395404,
            0.002619987097383053,
            0.25581673381397085,
            6.714263204009318,
        ],
    ),
    // evo_ape euroc V102_groundtruth.csv V102.txt -a -r angle_deg
    (
        "v102_se3",
        "ate_rot_deg",
        [
            2.71677136027806,
            2.3085053408437446,
            1.9547123911623374,
            1.432358096051056,
            0.221063365718752,
            9.911251434936856,
            5889.915605973626,
        ],
    ),
    // evo_rpe euroc V102_groundtruth.csv V102.txt -a -r trans_part
    (
        "v102_se3",
        "rpe_trans",
        [
            0.015076710159641309,
            0.006106922465380437,
            0.004183939336058221,
            0.013784508958960532,
            0.00011469502653256809,
            0.21740892442745743,
            0.18116382982255166,
        ],
    ),
    // evo_rpe euroc V102_groundtruth.csv V102.txt -a -r angle_deg
    (
        "v102_se3",
        "rpe_rot_deg",
        [
            0.35761559488592853,
            0.08987560074843895,
            0.033030032512071594,
            0.34613767505968457,
            0.0030677466329407386,
            4.939154960254687,
            101.9274642233764,
        ],
    ),
];

/// (case, GT file, GT format, estimate file, estimate format, alignment, pairs evo matched).
const CASES: &[(&str, &str, Format, &str, Format, AlignMode, usize)] = &[
    (
        "fr1_rgbdslam_se3",
        "freiburg1_xyz-groundtruth.txt",
        Format::Tum,
        "freiburg1_xyz-rgbdslam.txt",
        Format::Tum,
        AlignMode::Se3,
        785,
    ),
    (
        "fr1_drift_se3",
        "freiburg1_xyz-groundtruth.txt",
        Format::Tum,
        "freiburg1_xyz-rgbdslam_drift.txt",
        Format::Tum,
        AlignMode::Se3,
        785,
    ),
    (
        "fr1_orb_mono_sim3",
        "freiburg1_xyz-groundtruth.txt",
        Format::Tum,
        "freiburg1_xyz-ORB_kf_mono.txt",
        Format::Tum,
        AlignMode::Sim3,
        32,
    ),
    (
        "fr2_orb_se3",
        "fr2_desk_groundtruth.txt",
        Format::Tum,
        "fr2_desk_ORB.txt",
        Format::Tum,
        AlignMode::Se3,
        2174,
    ),
    (
        "fr2_orb_none",
        "fr2_desk_groundtruth.txt",
        Format::Tum,
        "fr2_desk_ORB.txt",
        Format::Tum,
        AlignMode::None,
        2174,
    ),
    (
        "fr2_orb_mono_sim3",
        "fr2_desk_groundtruth.txt",
        Format::Tum,
        "fr2_desk_ORB_kf_mono.txt",
        Format::Tum,
        AlignMode::Sim3,
        118,
    ),
    (
        "kitti_orb_se3",
        "KITTI_00_gt.txt",
        Format::Kitti,
        "KITTI_00_ORB.txt",
        Format::Kitti,
        AlignMode::Se3,
        4541,
    ),
    (
        "kitti_sptam_se3",
        "KITTI_00_gt.txt",
        Format::Kitti,
        "KITTI_00_SPTAM.txt",
        Format::Kitti,
        AlignMode::Se3,
        4541,
    ),
    (
        "v102_se3",
        "V102_groundtruth.csv",
        Format::Euroc,
        "V102.txt",
        Format::Tum,
        AlignMode::Se3,
        798,
    ),
];

fn run(
    gt: &str,
    gt_format: Format,
    est: &str,
    est_format: Format,
    align: AlignMode,
    times: Option<&str>,
) -> Report {
    let params = Params {
        align,
        ..Params::default()
    };
    let mut gt = formats::parse_path(&real_data(gt), gt_format, params.max_poses)
        .expect("the GT file parses");
    if let Some(times) = times {
        let stamps = formats::parse_times_path(&real_data(times), params.max_poses)
            .expect("times.txt parses");
        attach_times(&mut gt, stamps, times).expect("one stamp per pose");
    }
    let est = formats::parse_path(&real_data(est), est_format, params.max_poses)
        .expect("the estimate parses");
    evaluate(&gt.trajectory, &est.trajectory, &params).expect("the pair scores")
}

fn assert_stats(case: &str, metric: &str, got: &Stats) {
    let (_, _, want) = EVO
        .iter()
        .find(|(c, m, _)| *c == case && *m == metric)
        .expect("a reference row for every case and metric");
    let got_all = [
        got.rmse, got.mean, got.median, got.std, got.min, got.max, got.sse,
    ];
    for ((name, g), w) in ["rmse", "mean", "median", "std", "min", "max", "sse"]
        .iter()
        .zip(got_all)
        .zip(want)
    {
        assert_relative_eq!(g, *w, max_relative = 1e-9);
        assert!(
            ((g - w) / w).abs() <= 1e-9,
            "{case} {metric} {name}: slamboard {g} vs evo {w}"
        );
    }
}

#[test]
fn every_statistic_matches_evo_on_every_real_pair() {
    for &(case, gt, gtf, est, estf, align, pairs) in CASES {
        let r = run(gt, gtf, est, estf, align, None);
        assert_eq!(r.matched, pairs, "{case}: pairs");
        assert_stats(case, "ate", &r.ate);
        assert_stats(case, "ate_rot_deg", &r.ate_rot_deg);
        assert_stats(case, "rpe_trans", &r.rpe_trans);
        assert_stats(case, "rpe_rot_deg", &r.rpe_rot_deg);
    }
}

#[test]
fn auto_detection_reads_every_real_file_as_its_format() {
    for &(case, gt, gtf, est, estf, _, _) in CASES {
        for (file, format) in [(gt, gtf), (est, estf)] {
            let p = formats::parse_path(&real_data(file), Format::Auto, 2_000_000).expect("parses");
            assert_eq!(p.format, format, "{case}: {file}");
        }
    }
}

#[test]
fn kitti_without_times_has_no_robustness_and_says_why() {
    let r = run(
        "KITTI_00_gt.txt",
        Format::Kitti,
        "KITTI_00_ORB.txt",
        Format::Kitti,
        AlignMode::Se3,
        None,
    );
    assert!(r.robustness.is_none());
    assert!(
        r.warnings.iter().any(|w| w.contains("times.txt")),
        "{:?}",
        r.warnings
    );
}

#[test]
fn kitti_with_times_keeps_evo_numbers_and_gains_robustness() {
    let r = run(
        "KITTI_00_gt.txt",
        Format::Kitti,
        "KITTI_00_ORB.txt",
        Format::Kitti,
        AlignMode::Se3,
        Some("KITTI_00_gt_times.txt"),
    );
    assert_stats("kitti_orb_se3", "ate", &r.ate);
    assert_stats("kitti_orb_se3", "rpe_rot_deg", &r.rpe_rot_deg);
    let rb = r
        .robustness
        .as_ref()
        .and_then(|r| r.spec())
        .expect("GT stamps from times.txt give robustness");
    // KITTI 00 lasts about 470 s: a 0.2 s grid has about 2,350 velocity samples.
    assert!(rb.gt_samples > 2000, "{rb:?}");
    assert_eq!(
        rb.est_samples, rb.gt_samples,
        "the estimate takes the GT stamps, so it covers the grid"
    );
    assert!(rb.r_p > 0.0 && rb.r_p < 1.0 - (-10.0f64).exp(), "{rb:?}");
}

#[test]
fn real_estimates_have_plausible_robustness_with_full_reports() {
    let r = run(
        "fr2_desk_groundtruth.txt",
        Format::Tum,
        "fr2_desk_ORB.txt",
        Format::Tum,
        AlignMode::Se3,
        None,
    );
    let rb = r
        .robustness
        .as_ref()
        .and_then(|r| r.spec())
        .expect("TUM GT has stamps");
    assert_eq!(rb.f1_v.len(), 10);
    assert_eq!(rb.f1_w.len(), 10);
    assert!(rb.coverage > 0.9 && rb.coverage <= 1.0, "{rb:?}");
    // The GT has gaps of up to 12 s, which remove grid samples: fewer than span / dt.
    assert!(rb.gt_samples < 99 * 5, "{rb:?}");
    let json = serde_json::to_value(&r).expect("serialises");
    for key in [
        "matched",
        "alignment",
        "ate",
        "ate_rot_deg",
        "rpe_trans",
        "rpe_rot_deg",
        "robustness",
        "warnings",
    ] {
        assert!(json.get(key).is_some(), "report JSON has {key}");
    }
    assert_eq!(json["alignment"]["mode"], "se3");
}
