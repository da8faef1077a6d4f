#!/usr/bin/env python3
"""Write a deterministic GT / estimate pair of TUM files for the eval benchmark.

usage: gen_pair.py N OUT_DIR [SHAPE]   (writes OUT_DIR/gt.txt and OUT_DIR/est.txt)

The GT is a smooth 3-D path sampled at 100 Hz with a slowly turning orientation; the estimate
is the GT seen through a rigid transform, with a small drift and noise. Fixed seed: the same N
and SHAPE give the same bytes. SHAPE is the file shape:
  6dec  stamps with 6 decimals, the estimate at the GT's stamps (the default);
  9dec  stamps with 9 decimals (nanosecond clocks written in seconds), same stamps;
  rate  6 decimals, the estimate at a third of the GT's rate (every third GT stamp).
"""
import sys
import numpy as np

n = int(sys.argv[1])
out = sys.argv[2]
shape = sys.argv[3] if len(sys.argv) > 3 else "6dec"
if shape not in ("6dec", "9dec", "rate"):
    sys.exit(f"unknown shape {shape!r} (6dec, 9dec or rate)")
stamp_fmt = "%.9f" if shape == "9dec" else "%.6f"
rng = np.random.default_rng(20230801)
t = 1_600_000_000.0 + np.arange(n) * 0.01
s = np.arange(n) * 0.01
pos = np.stack([10 * np.sin(s / 30), 8 * np.cos(s / 45), 0.5 * np.sin(s / 7)], axis=1)
yaw = s / 20
roll = 0.1 * np.sin(s / 3)
half = 0.5
# quaternion (x, y, z, w) of yaw then roll
cy, sy = np.cos(yaw * half), np.sin(yaw * half)
cr, sr = np.cos(roll * half), np.sin(roll * half)
q = np.stack([cy * sr, sy * sr * 0 + 0.0, sy * cr, cy * cr], axis=1)
q /= np.linalg.norm(q, axis=1)[:, None]


def write(path, stamps, p, quat):
    data = np.column_stack([stamps, p, quat])
    np.savetxt(path, data, fmt=[stamp_fmt] + ["%.9f"] * 7, delimiter=" ")


write(f"{out}/gt.txt", t, pos, q)
noise = rng.normal(scale=0.02, size=pos.shape)
drift = np.outer(s, [0.0005, -0.0003, 0.0001])
theta = 0.3
rot = np.array([[np.cos(theta), -np.sin(theta), 0], [np.sin(theta), np.cos(theta), 0], [0, 0, 1]])
est_pos = (pos + noise + drift) @ rot.T + np.array([3.0, -2.0, 1.0])
qn = q + rng.normal(scale=0.002, size=q.shape)
qn /= np.linalg.norm(qn, axis=1)[:, None]
every = 3 if shape == "rate" else 1
write(f"{out}/est.txt", t[::every], est_pos[::every], qn[::every])
