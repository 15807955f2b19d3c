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
    """``Rz(yaw) Ry(pitch) Rx(roll)``, (3, 3), for rpy = (roll, pitch, yaw) [rad]."""
    roll, pitch, yaw = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch), math.cos(yaw), \
        math.sin(yaw)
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
    """(roll, pitch, yaw) [rad] with ``R = Rz(yaw) Ry(pitch) Rx(roll)``; pitch in [−π/2, π/2]. At pitch = ±π/2
    (gimbal lock) roll is set to 0 and yaw carries the whole rotation about z."""
    R = np.asarray(R, dtype=float)[:3, :3]
    pitch = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
    if math.hypot(R[0, 0], R[1, 0]) < 1e-9:
        return np.array([0.0, pitch, math.atan2(-R[0, 1], R[1, 1])])
    return np.array([math.atan2(R[2, 1], R[2, 2]), pitch, math.atan2(R[1, 0], R[0, 0])])
