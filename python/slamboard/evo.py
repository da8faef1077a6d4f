"""evo-shaped helpers, for porting scripts that call evo's ``main_ape.ape`` / ``main_rpe.rpe``.

They take evo's trajectory objects (``PoseTrajectory3D`` or ``PosePath3D``, already
associated, as evo's own functions take them: pose ``i`` of one with pose ``i`` of the
other) and return evo's statistics dict (``rmse mean median std min max sse``), computed by
slamboard. Where evo's functions would give a result object, ``result.stats`` is what these
return. evo need not be installed to call them: any objects with ``positions_xyz`` (N x 3)
and ``orientations_quat_wxyz`` (N x 4) do.

Only what the leaderboard computes is offered: ``pose_relation`` translation part or
rotation angle in degrees; alignment SE(3) (``align``) or Sim(3) (``align`` and
``correct_scale``); RPE between consecutive poses (evo's ``delta=1``, ``delta_unit=frames``).
Anything else raises ``NotImplementedError`` rather than giving a number evo would not.
"""

from __future__ import annotations

from typing import Any, Dict

import numpy as np

from . import evaluate

__all__ = ["ape", "rpe"]

_KEYS = ("rmse", "mean", "median", "std", "min", "max", "sse")
_RELATIONS = {"translation_part": "", "rotation_angle_deg": "_rot_deg"}


def _rows(traj: Any, name: str) -> np.ndarray:
    """N x 8 rows with NaN stamps: paired by index, as evo's functions pair them."""
    xyz = np.asarray(traj.positions_xyz, dtype=np.float64)
    wxyz = np.asarray(traj.orientations_quat_wxyz, dtype=np.float64)
    if xyz.ndim != 2 or xyz.shape[1] != 3 or wxyz.shape != (xyz.shape[0], 4):
        raise ValueError(f"{name}: positions_xyz must be N x 3 and orientations_quat_wxyz N x 4")
    rows = np.empty((xyz.shape[0], 8), dtype=np.float64)
    rows[:, 0] = np.nan
    rows[:, 1:4] = xyz
    rows[:, 4:7] = wxyz[:, 1:4]
    rows[:, 7] = wxyz[:, 0]
    return rows


def _relation(pose_relation: Any) -> str:
    name = getattr(pose_relation, "name", pose_relation)
    if name not in _RELATIONS:
        raise NotImplementedError(
            f"pose_relation {name!r}: slamboard computes translation_part and rotation_angle_deg"
        )
    return _RELATIONS[name]


def _align(align: bool, correct_scale: bool) -> str:
    if correct_scale and not align:
        raise NotImplementedError(
            "correct_scale without align (evo's scale-only correction) is not an alignment slamboard computes; pass align=True for Sim(3)"
        )
    if not align:
        return "none"
    return "sim3" if correct_scale else "se3"


def _report(traj_ref: Any, traj_est: Any, align: bool, correct_scale: bool, **unsupported: Any) -> dict:
    for key, value in unsupported.items():
        if value not in (None, False, -1):
            raise NotImplementedError(f"{key}={value!r} is not supported by slamboard.evo")
    ref, est = _rows(traj_ref, "traj_ref"), _rows(traj_est, "traj_est")
    if ref.shape[0] != est.shape[0]:
        raise ValueError(
            f"traj_ref has {ref.shape[0]} poses and traj_est {est.shape[0]}: associate them first "
            "(evo.core.sync.associate_trajectories), as evo's ape and rpe need"
        )
    return evaluate(ref, est, align=_align(align, correct_scale))


def _stats(report: dict, field: str) -> Dict[str, float]:
    return {k: float(report[field][k]) for k in _KEYS}


def ape(
    traj_ref: Any,
    traj_est: Any,
    pose_relation: Any = "translation_part",
    align: bool = False,
    correct_scale: bool = False,
    n_to_align: int = -1,
    align_origin: bool = False,
    **_names: Any,
) -> Dict[str, float]:
    """evo's ``main_ape.ape(...).stats``: the absolute pose error's statistics."""
    suffix = _relation(pose_relation)
    report = _report(traj_ref, traj_est, align, correct_scale, n_to_align=n_to_align, align_origin=align_origin)
    return _stats(report, "ate" + suffix)


def rpe(
    traj_ref: Any,
    traj_est: Any,
    pose_relation: Any = "translation_part",
    delta: float = 1,
    delta_unit: Any = "frames",
    align: bool = False,
    correct_scale: bool = False,
    n_to_align: int = -1,
    align_origin: bool = False,
    all_pairs: bool = False,
    **_names: Any,
) -> Dict[str, float]:
    """evo's ``main_rpe.rpe(...).stats`` between consecutive poses (``delta=1`` frame)."""
    suffix = _relation(pose_relation)
    unit = getattr(delta_unit, "name", delta_unit)
    if delta != 1 or unit != "frames":
        raise NotImplementedError("slamboard's RPE is between consecutive poses: delta=1, delta_unit=frames")
    report = _report(
        traj_ref, traj_est, align, correct_scale, n_to_align=n_to_align, align_origin=align_origin, all_pairs=all_pairs
    )
    return _stats(report, "rpe" + ("_trans" if suffix == "" else suffix))
