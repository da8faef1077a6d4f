#!/usr/bin/env python3
"""Print evo 1.38.1's statistics for the real-data cases of tests/evaluator_vs_evo.rs.

usage: bench/evo_reference.py [DATA_DIR]   (default ../shared/data/real)

Runs the evo command line (evo_ape / evo_rpe with --save_results) and prints each result's
full-precision statistics as a Rust literal, with the command that produced it.
"""
import json, os, subprocess, sys, tempfile, zipfile

data = sys.argv[1] if len(sys.argv) > 1 else "../shared/data/real"
cases = [
    ("fr1_rgbdslam_se3", "tum", "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt", ["-a"]),
    ("fr1_drift_se3", "tum", "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam_drift.txt", ["-a"]),
    ("fr1_orb_mono_sim3", "tum", "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-ORB_kf_mono.txt", ["-as"]),
    ("fr2_orb_se3", "tum", "fr2_desk_groundtruth.txt", "fr2_desk_ORB.txt", ["-a"]),
    ("fr2_orb_none", "tum", "fr2_desk_groundtruth.txt", "fr2_desk_ORB.txt", []),
    ("fr2_orb_mono_sim3", "tum", "fr2_desk_groundtruth.txt", "fr2_desk_ORB_kf_mono.txt", ["-as"]),
    ("kitti_orb_se3", "kitti", "KITTI_00_gt.txt", "KITTI_00_ORB.txt", ["-a"]),
    ("kitti_sptam_se3", "kitti", "KITTI_00_gt.txt", "KITTI_00_SPTAM.txt", ["-a"]),
    ("v102_se3", "euroc", "V102_groundtruth.csv", "V102.txt", ["-a"]),
]
metrics = [("ate", "evo_ape", "trans_part"), ("ate_rot_deg", "evo_ape", "angle_deg"),
           ("rpe_trans", "evo_rpe", "trans_part"), ("rpe_rot_deg", "evo_rpe", "angle_deg")]
keys = ["rmse", "mean", "median", "std", "min", "max", "sse"]
with tempfile.TemporaryDirectory() as tmp:
    for name, fmt, gt, est, flags in cases:
        print(f"    // {name}")
        for field, tool, rel in metrics:
            out = os.path.join(tmp, f"{name}_{field}.zip")
            cmd = [tool, fmt, f"{data}/{gt}", f"{data}/{est}", *flags, "-r", rel, "--save_results", out, "--no_warnings"]
            subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            with zipfile.ZipFile(out) as z:
                stats = json.loads(z.read("stats.json"))
            shown = " ".join(c if not c.startswith(data) else c[len(data) + 1:] for c in cmd[:-3])
            print(f"    // {shown}")
            print(f"    (\"{name}\", \"{field}\", [{', '.join(repr(float(stats[k])) for k in keys)}]),")
