"""slamboard.evaluate against `slamboard eval --json` (exactly) and evo 1.38.1 (to 1e-9) on
every real pair, arrays against files, errors, and the GIL."""

import json
import subprocess
import threading
import time

import numpy as np
import pytest
from evo.core import sync
from evo.core.metrics import PoseRelation, Unit
from evo.core.trajectory import PosePath3D
from evo.main_ape import ape as evo_ape
from evo.main_rpe import rpe as evo_rpe
from evo.tools import file_interface

import slamboard
import slamboard.evo

# (case, gt, est, format, align, gt_times): the pairs of tests/evaluator_vs_evo.rs.
CASES = [
    ("fr1_rgbdslam_se3", "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt", "tum", "se3", None),
    ("fr1_drift_se3", "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam_drift.txt", "tum", "se3", None),
    ("fr1_orb_mono_sim3", "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-ORB_kf_mono.txt", "tum", "sim3", None),
    ("fr2_orb_se3", "fr2_desk_groundtruth.txt", "fr2_desk_ORB.txt", "tum", "se3", None),
    ("fr2_orb_none", "fr2_desk_groundtruth.txt", "fr2_desk_ORB.txt", "tum", "none", None),
    ("fr2_orb_mono_sim3", "fr2_desk_groundtruth.txt", "fr2_desk_ORB_kf_mono.txt", "tum", "sim3", None),
    ("kitti_orb_se3", "KITTI_00_gt.txt", "KITTI_00_ORB.txt", "kitti", "se3", None),
    ("kitti_orb_se3_times", "KITTI_00_gt.txt", "KITTI_00_ORB.txt", "kitti", "se3", "KITTI_00_gt_times.txt"),
    ("kitti_sptam_se3", "KITTI_00_gt.txt", "KITTI_00_SPTAM.txt", "kitti", "se3", None),
    ("v102_se3", "V102_groundtruth.csv", "V102.txt", "euroc", "se3", None),
]
IDS = [c[0] for c in CASES]
METRICS = [
    ("ate", "ape", PoseRelation.translation_part),
    ("ate_rot_deg", "ape", PoseRelation.rotation_angle_deg),
    ("rpe_trans", "rpe", PoseRelation.translation_part),
    ("rpe_rot_deg", "rpe", PoseRelation.rotation_angle_deg),
]
KEYS = ["rmse", "mean", "median", "std", "min", "max", "sse"]


def cli(binary, *args):
    return subprocess.run([str(binary), "eval", *map(str, args)], capture_output=True, text=True)


def cli_report(binary, data, gt, est, align, times=None, mode="spec"):
    args = ["--gt", data / gt, "--est", data / est, "--align", align, "--robustness-mode", mode, "--json"]
    if times:
        args += ["--gt-times", data / times]
    out = cli(binary, *args)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def evo_trajectories(data, gt, est, fmt):
    """The pair as evo_ape / evo_rpe read and associate it (max_diff 0.01 s)."""
    if fmt == "kitti":
        return file_interface.read_kitti_poses_file(data / gt), file_interface.read_kitti_poses_file(data / est)
    if fmt == "euroc":
        ref = file_interface.read_euroc_csv_trajectory(data / gt)
    else:
        ref = file_interface.read_tum_trajectory_file(data / gt)
    est = file_interface.read_tum_trajectory_file(data / est)
    return sync.associate_trajectories(ref, est, max_diff=0.01)


def evo_stats(kind, relation, ref, est, align):
    flags = dict(align=align != "none", correct_scale=align == "sim3")
    if kind == "ape":
        return evo_ape(ref, est, relation, **flags).stats
    return evo_rpe(ref, est, relation, delta=1, delta_unit=Unit.frames, all_pairs=False, **flags).stats


def assert_close(got, want, rel=1e-9, what="", abs=1e-300):
    for k in KEYS:
        assert got[k] == pytest.approx(want[k], rel=rel, abs=abs), f"{what} {k}: {got[k]!r} vs evo {want[k]!r}"


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_evaluate_is_the_cli_report(binary, data, case):
    _, gt, est, _, align, times = case
    got = slamboard.evaluate(data / gt, data / est, align=align, gt_times=None if times is None else data / times)
    assert got == cli_report(binary, data, gt, est, align, times)


@pytest.mark.parametrize("mode", ["rm-head", "rm-dec2024", "rm-superloc"])
def test_robustness_modes_are_the_cli_report(binary, data, mode):
    gt, est = "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt"
    got = slamboard.evaluate(data / gt, data / est, robustness_mode=mode)
    want = cli_report(binary, data, gt, est, "se3", mode=mode)
    assert got == want
    assert got["robustness"]["mode"] == mode


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_every_statistic_matches_evo(data, case):
    name, gt, est, fmt, align, times = case
    report = slamboard.evaluate(data / gt, data / est, align=align, gt_times=None if times is None else data / times)
    ref, traj = evo_trajectories(data, gt, est, fmt)
    assert report["matched"] == ref.num_poses
    for field, kind, relation in METRICS:
        assert_close(report[field], evo_stats(kind, relation, ref, traj, align), what=f"{name} {field}")


@pytest.mark.parametrize("case", [c for c in CASES if c[3] != "kitti"], ids=[c[0] for c in CASES if c[3] != "kitti"])
def test_evo_helpers_match_evo(data, case):
    name, gt, est, fmt, align, _ = case
    ref, traj = evo_trajectories(data, gt, est, fmt)
    flags = dict(align=align != "none", correct_scale=align == "sim3")
    for field, kind, relation in METRICS:
        helper = slamboard.evo.ape if kind == "ape" else slamboard.evo.rpe
        assert_close(helper(ref, traj, relation, **flags), evo_stats(kind, relation, ref, traj, align), what=f"{name} {field}")


def test_evo_helpers_on_kitti_paths(data):
    """A PosePath3D holds KITTI's matrices as written (not quite orthonormal); the helper takes
    its quaternions. The ATE, which reads positions only, is evo's to 1e-9 relative; what reads
    the rotations (rotation angles, RPE) is within 1e-6 (m, deg) of evo's."""
    ref = file_interface.read_kitti_poses_file(data / "KITTI_00_gt.txt")
    est = file_interface.read_kitti_poses_file(data / "KITTI_00_ORB.txt")
    assert isinstance(ref, PosePath3D)
    for field, kind, relation in METRICS:
        helper = slamboard.evo.ape if kind == "ape" else slamboard.evo.rpe
        tolerance = dict(rel=1e-9) if field == "ate" else dict(rel=0, abs=1e-6)
        assert_close(helper(ref, est, relation, align=True), evo_stats(kind, relation, ref, est, "se3"), what=field, **tolerance)


def test_evo_helpers_refuse_what_they_do_not_compute(data):
    ref, est = evo_trajectories(data, "fr2_desk_groundtruth.txt", "fr2_desk_ORB.txt", "tum")
    with pytest.raises(NotImplementedError, match="pose_relation"):
        slamboard.evo.ape(ref, est, PoseRelation.full_transformation)
    with pytest.raises(NotImplementedError, match="scale-only"):
        slamboard.evo.ape(ref, est, correct_scale=True)
    with pytest.raises(NotImplementedError, match="delta=1"):
        slamboard.evo.rpe(ref, est, delta=2)
    with pytest.raises(ValueError, match="associate them first"):
        slamboard.evo.ape(ref, file_interface.read_tum_trajectory_file(data / "fr2_desk_ORB.txt"))


def tum_rows(path):
    """A TUM file's values as NumPy reads them (correctly rounded, as the server's parser)."""
    return np.loadtxt(path, comments="#")


def euroc_rows(path):
    raw = np.loadtxt(path, delimiter=",", comments="#")
    rows = np.empty((raw.shape[0], 8))
    rows[:, 0] = raw[:, 0] / 1e9
    rows[:, 1:4] = raw[:, 1:4]
    rows[:, 4:7] = raw[:, 5:8]
    rows[:, 7] = raw[:, 4]
    return rows


def without_warnings(report):
    return {k: v for k, v in report.items() if k != "warnings"}


@pytest.mark.parametrize("case", [c for c in CASES if c[3] != "kitti"], ids=[c[0] for c in CASES if c[3] != "kitti"])
def test_arrays_of_the_files_values_score_as_the_files(data, case):
    _, gt, est, fmt, align, _ = case
    gt_rows = euroc_rows(data / gt) if fmt == "euroc" else tum_rows(data / gt)
    from_files = slamboard.evaluate(data / gt, data / est, align=align)
    from_arrays = slamboard.evaluate(gt_rows, tum_rows(data / est), align=align)
    mixed = slamboard.evaluate(data / gt, tum_rows(data / est), align=align)
    assert without_warnings(from_arrays) == without_warnings(from_files)
    assert without_warnings(mixed) == without_warnings(from_files)
    assert len(from_arrays["warnings"]) == len(from_files["warnings"])


def test_read_trajectory_gives_the_rows_the_evaluator_scores(data):
    gt, est = data / "fr2_desk_groundtruth.txt", data / "fr2_desk_ORB.txt"
    rows = slamboard.read_trajectory(est)
    raw = tum_rows(est)
    assert rows.shape == raw.shape and rows.dtype == np.float64
    assert np.array_equal(rows[:, :4], raw[:, :4])
    norms = np.linalg.norm(raw[:, 4:], axis=1, keepdims=True)
    same_sign = np.sign(np.sum(rows[:, 4:] * raw[:, 4:], axis=1, keepdims=True))
    assert np.allclose(rows[:, 4:] * same_sign, raw[:, 4:] / norms, rtol=0, atol=1e-15)
    from_files = slamboard.evaluate(gt, est)
    from_arrays = slamboard.evaluate(slamboard.read_trajectory(gt), rows)
    for field in ("ate", "ate_rot_deg", "rpe_trans", "rpe_rot_deg"):
        for k in KEYS:
            assert from_arrays[field][k] == pytest.approx(from_files[field][k], rel=1e-12, abs=1e-15)
    assert from_arrays["robustness"]["r_p"] == pytest.approx(from_files["robustness"]["r_p"], rel=1e-12)


def test_kitti_reads_with_and_without_its_times(data):
    plain = slamboard.read_trajectory(data / "KITTI_00_gt.txt")
    timed = slamboard.read_trajectory(data / "KITTI_00_gt.txt", times=data / "KITTI_00_gt_times.txt")
    assert plain.shape == (4541, 8) and np.isnan(plain[:, 0]).all()
    assert np.array_equal(timed[:, 0], np.loadtxt(data / "KITTI_00_gt_times.txt"))
    assert np.array_equal(plain[:, 1:], timed[:, 1:])
    # Arrays without stamps pair by index, as the files do; positions alone decide the ATE.
    est = slamboard.read_trajectory(data / "KITTI_00_ORB.txt")
    got = slamboard.evaluate(plain, est)
    want = slamboard.evaluate(data / "KITTI_00_gt.txt", data / "KITTI_00_ORB.txt")
    assert got["matched"] == want["matched"] == 4541
    assert got["robustness"] is None
    assert_close(got["ate"], want["ate"], rel=1e-12)


BAD_LINES = [
    ("1.0 0 0 0 0 0 0 1\n2.0 0 0 0 0 0 1\n", 2, "expected 8 fields"),
    ("1.0 0 0 0 0 0 0 1\n2.0 0 0 x 0 0 0 1\n", 2, "is not a number"),
    ("2.0 0 0 0 0 0 0 1\n1.0 0 0 0 0 0 0 1\n", 2, "smaller than the one before it"),
    ("1.0 0 0 0 0 0 0 0\n", 1, "zero norm"),
    ("# only a comment\n", None, "empty"),
]


@pytest.mark.parametrize("text,line,message", BAD_LINES)
def test_bad_files_raise_with_file_and_line_as_the_cli_says(binary, data, tmp_path, text, line, message):
    bad = tmp_path / "h2_est.txt"
    bad.write_text(text)
    with pytest.raises(slamboard.TrajectoryError, match=message) as raised:
        slamboard.evaluate(data / "freiburg1_xyz-groundtruth.txt", bad)
    assert raised.value.file == "h2_est.txt"
    assert raised.value.line == line
    out = cli(binary, "--gt", data / "freiburg1_xyz-groundtruth.txt", "--est", bad)
    assert out.returncode == 2
    assert out.stderr.strip() == str(raised.value)
    with pytest.raises(slamboard.TrajectoryError, match=message):
        slamboard.read_trajectory(bad)
    assert isinstance(raised.value, ValueError)


def test_bad_array_rows_name_the_row(data):
    gt = slamboard.read_trajectory(data / "freiburg1_xyz-groundtruth.txt")
    bad = gt.copy()
    bad[41, 2] = np.inf
    with pytest.raises(slamboard.TrajectoryError, match="field 3 \\(ty\\) is not finite") as raised:
        slamboard.evaluate(gt, bad)
    assert (raised.value.file, raised.value.line) == ("est", 42)
    bad = gt.copy()
    bad[10, 0] = bad[9, 0] - 1
    with pytest.raises(slamboard.TrajectoryError, match="smaller than the one before") as raised:
        slamboard.evaluate(bad, gt)
    assert (raised.value.file, raised.value.line) == ("gt", 11)
    with pytest.raises(ValueError, match="shape \\(N, 8\\)"):
        slamboard.evaluate(gt, gt[:, :7])
    with pytest.raises(ValueError, match="times file goes with a KITTI file"):
        slamboard.evaluate(gt, gt, est_times=data / "KITTI_00_gt_times.txt")


def test_pairs_that_cannot_be_scored_and_bad_parameters(data):
    gt = slamboard.read_trajectory(data / "freiburg1_xyz-groundtruth.txt")
    late = gt.copy()
    late[:, 0] += 1e6
    with pytest.raises(slamboard.EvaluationError, match="only 0 poses matched"):
        slamboard.evaluate(gt, late)
    with pytest.raises(ValueError, match="align"):
        slamboard.evaluate(gt, gt, align="se2")
    with pytest.raises(ValueError, match="dt must be"):
        slamboard.evaluate(gt, gt, dt=0)
    with pytest.raises(ValueError, match="robustness_mode"):
        slamboard.evaluate(gt, gt, robustness_mode="official")
    with pytest.raises(TypeError):
        slamboard.evaluate(gt, gt, delta=2)


def test_evaluate_releases_the_gil():
    """While one thread scores a 300,000-pose pair, another runs Python without waiting."""
    n = 300_000
    t = np.arange(n) * 0.01
    rows = np.zeros((n, 8))
    rows[:, 0] = t
    rows[:, 1] = np.sin(t)
    rows[:, 2] = np.cos(t)
    rows[:, 7] = 1.0
    est = rows.copy()
    est[:, 1:4] += 0.01 * np.sin(7 * t)[:, None]
    slamboard.evaluate(rows, est)  # warm: page faults, thread start-up
    done = threading.Event()
    took = []

    def score():
        start = time.perf_counter()
        slamboard.evaluate(rows, est)
        took.append(time.perf_counter() - start)
        done.set()

    worker = threading.Thread(target=score)
    gaps, last = [], time.perf_counter()
    worker.start()
    while not done.is_set():
        now = time.perf_counter()
        gaps.append(now - last)
        last = now
    worker.join()
    assert took[0] > 0.05, f"the pair scored in {took[0]:.3f} s, too fast to tell"
    # Holding the GIL would stall this loop for the whole evaluation.
    assert max(gaps) < took[0] / 2, f"the main thread waited {max(gaps):.3f} s of {took[0]:.3f} s"
