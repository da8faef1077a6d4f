#!/usr/bin/env python3
"""slamboard.evaluate against evo's main_ape.ape on the same in-memory trajectories (issue 49).

usage: python bench/python_vs_evo.py [POSES [RUNS]]   (default 1000000 poses, 5 runs)
       with slamboard and evo installed in that Python: pip install './python[evo]'

Builds one ground truth and one estimate of POSES poses (a smooth path, the estimate with a
small wobble, both at 100 Hz on the same stamps) as N x 8 arrays, and evo's PoseTrajectory3D
objects from the same arrays. Then, in this process, one after the other:

- slamboard.evaluate(gt, est, align="se3"): ATE and RPE (translation and rotation) and
  R_p / R_r, the median of RUNS runs;
- evo's main_ape.ape(ref, est, translation_part, align=True), the translation ATE alone, once
  on the objects as they are made (as evo's file_interface gives them: evo builds their SE(3)
  matrices on first use, inside ape), and once on objects whose matrices were built before
  the clock started (the figure for a script that has used them already).

For each it prints the wall time and the growth of resident memory while it ran (the peak of
/proc/self/statm sampled every millisecond by a thread, above the level before the call), and
the ratios evo / slamboard. Both ATE RMSEs are printed too: they agree to 1e-9.
"""

import statistics
import sys
import threading
import time

import numpy as np
from evo.core.metrics import PoseRelation
from evo.core.trajectory import PoseTrajectory3D
from evo.main_ape import ape

import slamboard

PAGE = 4096


def rss_bytes():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * PAGE


def measured(call):
    """(result, wall seconds, peak RSS growth in bytes) of call()."""
    base = rss_bytes()
    peak = [base]
    stop = threading.Event()

    def sample():
        while not stop.is_set():
            peak[0] = max(peak[0], rss_bytes())
            time.sleep(0.001)

    sampler = threading.Thread(target=sample)
    sampler.start()
    start = time.perf_counter()
    result = call()
    took = time.perf_counter() - start
    stop.set()
    sampler.join()
    peak[0] = max(peak[0], rss_bytes())
    return result, took, peak[0] - base


def pair(n):
    t = np.arange(n) * 0.01
    gt = np.zeros((n, 8))
    gt[:, 0] = t
    gt[:, 1] = 10 * np.sin(t / 50)
    gt[:, 2] = 10 * np.cos(t / 70)
    gt[:, 3] = 0.1 * t / (n * 0.01)
    half = t / 200
    gt[:, 6] = np.sin(half)  # qz: a slow turn about z
    gt[:, 7] = np.cos(half)  # qw
    est = gt.copy()
    est[:, 1:4] += 0.02 * np.stack([np.sin(3 * t), np.cos(5 * t), np.sin(7 * t)], axis=1)
    wobble = 0.001 * np.sin(11 * t)
    est[:, 4] = np.sin(wobble)
    est[:, 7] = gt[:, 7] * np.cos(wobble)
    est[:, 6] = gt[:, 6] * np.cos(wobble)
    return gt, est


def evo_trajectory(rows, matrices):
    wxyz = np.column_stack([rows[:, 7], rows[:, 4:7]])
    traj = PoseTrajectory3D(positions_xyz=rows[:, 1:4], orientations_quat_wxyz=wxyz, timestamps=rows[:, 0])
    if matrices:
        traj.poses_se3  # evo computes its matrices on first use: built here, before the clock runs
    return traj


def main():
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 1_000_000
    runs = int(sys.argv[2]) if len(sys.argv) > 2 else 5
    gt, est = pair(n)
    slamboard.evaluate(gt[:1000], est[:1000])  # load the module's code before it is measured
    ours = [measured(lambda: slamboard.evaluate(gt, est, align="se3")) for _ in range(runs)]
    report, s_secs, _ = sorted(ours, key=lambda r: r[1])[len(ours) // 2]
    s_mem = max(r[2] for r in ours)
    s_rmse = report["ate"]["rmse"]
    print(f"poses: {n} ground truth, {n} estimate (matched {report['matched']})")
    print(f"slamboard.evaluate         {s_secs * 1000:9.1f} ms  memory growth {s_mem / 1e6:7.1f} MB"
          f"  ATE rmse {s_rmse!r}  (median of {runs}: {', '.join(f'{r[1] * 1000:.0f}' for r in ours)} ms)")
    for label, matrices in (("as made", False), ("matrices built", True)):
        ref_traj, est_traj = evo_trajectory(gt, matrices), evo_trajectory(est, matrices)
        result, e_secs, e_mem = measured(lambda: ape(ref_traj, est_traj, PoseRelation.translation_part, align=True))
        e_rmse = result.stats["rmse"]
        print(f"evo ape, {label:<15} {e_secs * 1000:9.1f} ms  memory growth {e_mem / 1e6:7.1f} MB  ATE rmse {e_rmse!r}")
        print(f"  ratio evo / slamboard: time {e_secs / s_secs:.1f}x, memory growth {e_mem / max(s_mem, 1):.1f}x"
              f"  (ATE rmse relative difference {abs(s_rmse - e_rmse) / e_rmse:.1e})")
        del ref_traj, est_traj, result


if __name__ == "__main__":
    main()
