"""Rigid-body poses: the one xyz/rpy -> 4×4 builder and its inverse, in the model file's convention.

``R = Rz(yaw) Ry(pitch) Rx(roll)`` with rpy = (roll, pitch, yaw) [rad], as ``robots/*.toml`` defines the base
and tool poses and the seam files their workpiece frame. numpy only.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = ["QUARTER_TOL", "axis_rotation", "cos_sin", "pose", "rotation_rpy", "rpy_from_matrix"]


QUARTER_TOL = 1e-12  # an angle this close (in quarter turns) to a multiple of 90° gets exact 0/±1 trig


def cos_sin(angle: float) -> tuple[float, float]:
    """(cos, sin) of ``angle`` [rad], exactly 0 and ±1 within ``QUARTER_TOL`` quarter turns of a multiple of 90°
    (as derive.kinematics.trig does symbolically), so quarter-turn products keep exact zeros."""
    quarter = angle / (math.pi / 2)
    k = round(quarter)
    if abs(quarter - k) < QUARTER_TOL:
        return [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)][k % 4]
    return math.cos(angle), math.sin(angle)


def axis_rotation(axis: Sequence[float], angle: float) -> np.ndarray:
    """(3, 3) rotation about the unit ``axis`` by ``angle`` [rad] (Rodrigues, trig by ``cos_sin``)."""
    c, s = cos_sin(angle)
    k = np.array(axis, dtype=float)
    skew = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return c * np.eye(3) + s * skew + (1.0 - c) * np.outer(k, k)


def rotation_rpy(rpy: Sequence[float]) -> np.ndarray:
    """``Rz(yaw) Ry(pitch) Rx(roll)``, (3, 3), for rpy = (roll, pitch, yaw) [rad]; trig by ``cos_sin``, so
    quarter-turn angles give exact 0/±1 entries."""
    roll, pitch, yaw = (float(v) for v in rpy)
    (cr, sr), (cp, sp), (cy, sy) = cos_sin(roll), cos_sin(pitch), cos_sin(yaw)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx


def pose(xyz: Sequence[float], rpy: Sequence[float]) -> np.ndarray:
    """``T(xyz) Rz(yaw) Ry(pitch) Rx(roll)``, (4, 4): xyz [m], rpy = (roll, pitch, yaw) [rad], the model's
    convention for its base and tool poses."""
    out = np.eye(4)
    out[:3, :3] = rotation_rpy(rpy)
    out[:3, 3] = [float(v) for v in xyz]
    return out


def rpy_from_matrix(R: np.ndarray) -> np.ndarray:
    """(roll, pitch, yaw) [rad] with ``R = Rz(yaw) Ry(pitch) Rx(roll)``, pitch in [−π/2, π/2], that recompose
    ``R`` to rounding even at and near gimbal lock (pitch ±90°).

    Yaw is taken first (at lock ill-determined: any value will do, and atan2 gives 0 there), then roll and
    pitch from ``Rz(yaw)ᵀ R = Ry(pitch) Rx(roll)``, whose entries stay of order 1 (Shoemake's method, as
    Eigen's eulerAngles): a locked-pitch test with a threshold would rebuild R only to that threshold.
    Rounding residue (< 1e-15) of an exact quarter-turn product is cleared first, so 90° stays exactly π/2.
    """
    r = np.asarray(R, dtype=float)[:3, :3]
    r = np.where(np.abs(r) < 1e-15, 0.0, r)
    r = np.where(np.abs(np.abs(r) - 1.0) < 1e-15, np.sign(r), r)
    yaw = math.atan2(r[1, 0], r[0, 0])
    # Exact trig only where atan2 gave the very float of a quarter turn (what a reader snaps too); near one,
    # the true cos/sin, so that the roll and pitch below fit the yaw every reader computes.
    quarter = round(yaw / (math.pi / 2))
    cy, sy = cos_sin(yaw) if yaw == quarter * (math.pi / 2) else (math.cos(yaw), math.sin(yaw))
    m = np.array([[cy, sy, 0.0], [-sy, cy, 0.0], [0.0, 0.0, 1.0]]) @ r  # Ry(pitch) Rx(roll)
    pitch = math.atan2(-m[2, 0], m[0, 0])
    roll = math.atan2(-m[1, 2], m[1, 1])
    return np.array([roll, pitch, yaw]) + 0.0  # + 0.0: no -0.0
