"""slamboard's evaluator in Python: the numbers the leaderboard gives, from files or arrays.

``evaluate`` returns the report ``slamboard eval --json`` prints (same keys, equal values):
ATE and RPE as evo 1.38.1 computes them (to 1e-9 relative), R_p / R_r as SPEC 3.6 defines
them, or as the official robustness scripts compute them in a ``robustness_mode`` of
COMPAT.md. The computation is the server's Rust code, run without the GIL.

Arrays are N x 8 float64 rows ``t tx ty tz qx qy qz qw`` (TUM's column order, stamps in
seconds). A ``t`` column of NaN means no stamps: a KITTI trajectory without its times file,
paired with the ground truth by index, as evo does.
"""

from __future__ import annotations

import json
import os
from typing import Any, Optional, Union

import numpy as np

from . import _native
from ._native import EVALUATOR_VERSION, EvaluationError, TrajectoryError

__all__ = [
    "EVALUATOR_VERSION",
    "EvaluationError",
    "TrajectoryError",
    "evaluate",
    "read_trajectory",
]
__version__ = _native.__version__

PathLike = Union[str, "os.PathLike[str]"]
Trajectory = Union[PathLike, np.ndarray]


def read_trajectory(
    path: PathLike,
    format: Optional[str] = None,
    times: Optional[PathLike] = None,
    max_poses: int = 2_000_000,
) -> np.ndarray:
    """Reads a trajectory file as the server does: an N x 8 array ``t tx ty tz qx qy qz qw``.

    ``format`` is ``"tum"``, ``"kitti"``, ``"euroc"`` or None (detected, as the server does:
    ``.csv`` or commas is EuRoC, 8 fields TUM, 12 KITTI). ``times`` is a KITTI ``times.txt``;
    without it a KITTI file's ``t`` column is NaN. Quaternions are the unit quaternions the
    evaluator scores (a file's are normalised; a KITTI matrix's is its rotation's).

    Raises ``TrajectoryError`` (with ``.file`` and ``.line``) for a file the server would
    refuse, with the server's message.
    """
    return _native.read_trajectory(
        os.fspath(path),
        format or "auto",
        None if times is None else os.fspath(times),
        max_poses,
    )


def _side(value: Trajectory) -> Any:
    if isinstance(value, (str, os.PathLike)):
        return os.fspath(value)
    rows = np.ascontiguousarray(value, dtype=np.float64)
    return rows


def evaluate(
    gt: Trajectory,
    est: Trajectory,
    *,
    align: str = "se3",
    max_diff: float = 0.01,
    dt: float = 0.2,
    gap_max: float = 1.0,
    robustness_mode: str = "spec",
    max_poses: int = 2_000_000,
    gt_format: Optional[str] = None,
    est_format: Optional[str] = None,
    gt_times: Optional[PathLike] = None,
    est_times: Optional[PathLike] = None,
) -> dict:
    """Scores ``est`` against ``gt``: the report of ``slamboard eval --json`` as a dict.

    ``gt`` and ``est`` are file paths or N x 8 arrays (see the module's text). The keyword
    arguments are SPEC 3.8's parameters with their defaults: ``align`` (``"se3"``,
    ``"sim3"``, ``"none"``), ``max_diff`` (association, s), ``dt`` and ``gap_max``
    (robustness grid and largest bridged gap, s), ``robustness_mode`` (``"spec"``,
    ``"rm-head"``, ``"rm-dec2024"``, ``"rm-superloc"``), ``max_poses``; then the formats of
    the files (None detects) and KITTI times files.

    Keys: ``matched``, ``alignment``, ``ate``, ``ate_rot_deg``, ``rpe_trans``,
    ``rpe_rot_deg`` (each ``rmse mean median std min max sse``), ``robustness`` (None when
    the ground truth has no stamps) and ``warnings``.

    Raises ``TrajectoryError`` for a bad file or array, ``EvaluationError`` for a pair that
    cannot be scored, ``ValueError`` for a bad parameter.
    """
    text = _native.evaluate(
        _side(gt),
        _side(est),
        align=align,
        max_diff=float(max_diff),
        dt=float(dt),
        gap_max=float(gap_max),
        robustness_mode=robustness_mode,
        max_poses=max_poses,
        gt_format=gt_format or "auto",
        est_format=est_format or "auto",
        gt_times=None if gt_times is None else os.fspath(gt_times),
        est_times=None if est_times is None else os.fspath(est_times),
    )
    return json.loads(text)
