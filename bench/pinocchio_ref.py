"""Pinocchio as a reference: the model from ``tests/references.py``, Python calls, C++ model file.

The model is ``armgen.testing.references.pinocchio_model`` (the one the unit tests
check armgen against), so the benchmark and the tests agree on what
"the same robot" is.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from armgen.derive.model import RobotModel

from . import ROOT


def pinocchio_model(model: RobotModel) -> tuple[Any, int]:
    """``(pin.Model, tool_frame_id)`` from ``armgen.testing.references.pinocchio_model``, with the model's drive
    terms where it has any: ``armature`` = N² J_rotor (Pinocchio's crba, rnea and aba include it), and
    viscous / Coulomb friction (which Pinocchio's algorithms do not apply: ``python_calls`` adds them, as
    armgen's inverse and forward dynamics do; see ``friction_of``)."""
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    from armgen.testing.references import pinocchio_model as build

    pm, fid = build(model)
    drives = [j.drive for j in model.joints]
    if any(d.reflected_inertia for d in drives):
        pm.armature = np.array([d.reflected_inertia for d in drives])
    if any(d.viscous or d.coulomb or getattr(d, "coulomb_negative", None) for d in drives):
        pm.damping = np.array([d.viscous for d in drives])
        pm.friction = np.array([d.coulomb for d in drives])
        negative = np.array([d.coulomb if getattr(d, "coulomb_negative", None) is None else d.coulomb_negative
                             for d in drives])
        _FRICTION[id(pm)] = (pm, Friction(np.array(pm.damping), np.array(pm.friction), negative))
    return pm, fid


@dataclass(frozen=True)
class Friction:
    """Joint friction as armgen has it: ``viscous · q̇``, plus ``positive`` for q̇ > 0, ``−negative`` for q̇ < 0."""

    viscous: np.ndarray
    positive: np.ndarray
    negative: np.ndarray

    def __call__(self, qd: np.ndarray) -> np.ndarray:
        return self.viscous * qd + np.where(qd > 0, self.positive, 0.0) - np.where(qd < 0, self.negative, 0.0)


# Friction of the models pinocchio_model made, by id (the model is kept with it, so the id is not reused):
# pin.Model has no field for asymmetric Coulomb friction, and python_calls is given only the model.
_FRICTION: dict[int, tuple[Any, Friction]] = {}


def friction_of(pm: Any) -> Friction | None:
    """The friction ``pinocchio_model`` attached to ``pm``, or None (a frictionless model)."""
    entry = _FRICTION.get(id(pm))
    return entry[1] if entry is not None and entry[0] is pm else None


@dataclass
class PinCall:
    """A Pinocchio call for timing (``call(*args)``, what a user would write)
    and for checking (``value(*args)``: the result, row-major, as armgen's output)."""

    call: Callable[..., Any]
    value: Callable[..., np.ndarray]


def _sym(m: np.ndarray) -> np.ndarray:
    """Full symmetric matrix from Pinocchio's M (upper triangle authoritative)."""
    return np.triu(m) + np.triu(m, 1).T


def python_calls(pm: Any, fid: int) -> dict[str, PinCall]:
    """Pinocchio Python calls by armgen function name."""
    import pinocchio as pin

    data = pm.createData()
    fk, ufp = pin.forwardKinematics, pin.updateFramePlacement
    cfj, lwa = pin.computeFrameJacobian, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

    def tool_pose(q: np.ndarray) -> Any:
        fk(pm, data, q)
        return ufp(pm, data, fid)

    def tool_pose_value(q: np.ndarray) -> np.ndarray:
        return np.array(tool_pose(q).homogeneous)

    def jacobian(q: np.ndarray) -> Any:
        return cfj(pm, data, q, fid, lwa)

    crba, nle, grav, rnea, aba = (pin.crba, pin.nonLinearEffects, pin.computeGeneralizedGravity, pin.rnea, pin.aba)
    if (friction := friction_of(pm)) is not None:  # armgen's τ and q̈ include friction; Pinocchio's do not
        plain_rnea, plain_aba = rnea, aba

        def rnea(pm: Any, data: Any, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> Any:
            return plain_rnea(pm, data, q, qd, qdd) + friction(qd)

        def aba(pm: Any, data: Any, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> Any:
            return plain_aba(pm, data, q, qd, tau - friction(qd))
    return {
        "tool_pose": PinCall(tool_pose, tool_pose_value),
        "jacobian": PinCall(jacobian, lambda q: np.array(jacobian(q))),
        "mass_matrix": PinCall(lambda q: crba(pm, data, q), lambda q: _sym(np.array(crba(pm, data, q)))),
        "nonlinear_effects": PinCall(lambda q, qd: nle(pm, data, q, qd), lambda q, qd: np.array(nle(pm, data, q, qd))),
        "gravity_vector": PinCall(lambda q: grav(pm, data, q), lambda q: np.array(grav(pm, data, q))),
        "inverse_dynamics": PinCall(lambda q, qd, qdd: rnea(pm, data, q, qd, qdd),
                                    lambda q, qd, qdd: np.array(rnea(pm, data, q, qd, qdd))),
        "forward_dynamics": PinCall(lambda q, qd, tau: aba(pm, data, q, qd, tau),
                                    lambda q, qd, tau: np.array(aba(pm, data, q, qd, tau))),
    }


_JOINT_CODES = {f"JointModel{c}": c for c in ("RX", "RY", "RZ", "PX", "PY", "PZ")}
_UNALIGNED = {"JointModelRevoluteUnaligned": "RZ", "JointModelPrismaticUnaligned": "PZ"}


def _z_to(k: np.ndarray) -> np.ndarray:
    """A rotation R = [x y k] with R e_z = k (k a unit vector), orthonormal to rounding, shape (3, 3)."""
    k = k / np.linalg.norm(k)
    a = np.eye(3)[int(np.argmin(np.abs(k)))]  # the coordinate axis farthest from k: x well conditioned
    x = a - (a @ k) * k
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(k, x), k])


def aligned_joints(pm: Any, fid: int) -> tuple[list[tuple[str, Any, Any]], Any]:
    """The model's joints as z-axis joints for the C++ bench (which builds RX..PZ only): per joint
    (code, placement, inertia in the joint frame), and the tool frame's placement.

    A joint about / along a general unit axis k (``Revolute/PrismaticUnaligned``) is the same joint about z of
    its frame turned by R (R e_z = k): its placement becomes ``placement · R``, and what hangs off it (its
    inertia, its children's placements, the tool frame) is expressed in the turned frame (``R^T ·``). The
    outputs the bench compares (world poses, world-aligned Jacobian, joint-space M, τ, q̈) are unchanged.
    """
    import pinocchio as pin

    out = []
    # Per joint id: the turned frame in the joint's frame (R), None for an aligned joint (nothing recomputed,
    # so a model of aligned joints is written exactly as Pinocchio holds it).
    turns: list[Any] = [None]
    for jid in range(1, pm.njoints):
        joint = pm.joints[jid]
        name = joint.shortname()
        placement, inertia = pm.jointPlacements[jid], pm.inertias[jid]
        if name in _JOINT_CODES:
            code, turn = _JOINT_CODES[name], None
        elif name in _UNALIGNED:
            code, turn = _UNALIGNED[name], pin.SE3(_z_to(np.array(joint.extract().axis, dtype=float)), np.zeros(3))
        else:
            raise ValueError(f"pinocchio C++ bench: unsupported joint {name}")
        turns.append(turn)
        if turns[pm.parents[jid]] is not None:
            placement = turns[pm.parents[jid]].inverse() * placement
        if turn is not None:
            placement, inertia = placement * turn, turn.inverse().act(inertia)
        out.append((code, placement, inertia))
    frame = pm.frames[fid]
    parent_turn = turns[frame.parentJoint]
    return out, frame.placement if parent_turn is None else parent_turn.inverse() * frame.placement


def write_model_text(pm: Any, fid: int, path: Path) -> None:
    """Write the pin.Model in the plain format ``bench/cpp/pinocchio_bench.cpp`` reads.

    Per joint: type, name, parent, placement (R row-major, p) [m], the joint's
    total inertia in its own frame (mass [kg], COM [m], inertia about the COM
    [kg·m²]); then the tool frame (parent joint, placement); gravity [m/s²].
    Unaligned joints are written as z-axis joints of a turned frame (``aligned_joints``).
    The drive terms come last, each line only when the model has it (a model without drives is written as
    before, byte for byte): ``armature`` (N² J_rotor per joint [kg·m²], Pinocchio's ``model.armature``) and
    ``friction`` (viscous [N·m·s/rad] per joint, then Coulomb for q̇ > 0, then Coulomb for q̇ < 0 [N·m], as
    ``friction_of``), which the C++ adds to rnea's τ and subtracts from τ before aba, as ``python_calls`` does.
    """

    def numbers(values: Any) -> str:
        return " ".join(repr(float(v)) for v in np.asarray(values).ravel())

    joints, tool = aligned_joints(pm, fid)
    lines = ["armgen-pin-model 1", f"gravity {numbers(pm.gravity.linear)}"]
    for jid, (code, placement, inertia) in enumerate(joints, start=1):
        lines.append(f"joint {code} {pm.names[jid]} {pm.parents[jid]} {numbers(placement.rotation)} "
                     f"{numbers(placement.translation)} {float(inertia.mass)!r} {numbers(inertia.lever)} "
                     f"{numbers(inertia.inertia)}")
    frame = pm.frames[fid]
    lines.append(f"frame {frame.name} {frame.parentJoint} {numbers(tool.rotation)} "
                 f"{numbers(tool.translation)}")
    if np.any(np.asarray(pm.armature) != 0.0):
        lines.append(f"armature {numbers(pm.armature)}")
    if (friction := friction_of(pm)) is not None:
        lines.append(f"friction {numbers(friction.viscous)} {numbers(friction.positive)} "
                     f"{numbers(friction.negative)}")
    path.write_text("\n".join(lines) + "\n")
