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
    """``(pin.Model, tool_frame_id)`` from ``armgen.testing.references.pinocchio_model``."""
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    from armgen.testing.references import pinocchio_model as build

    return build(model)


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


def write_model_text(pm: Any, fid: int, path: Path) -> None:
    """Write the pin.Model in the plain format ``bench/cpp/pinocchio_bench.cpp`` reads.

    Per joint: type, name, parent, placement (R row-major, p) [m], the joint's
    total inertia in its own frame (mass [kg], COM [m], inertia about the COM
    [kg·m²]); then the tool frame (parent joint, placement); gravity [m/s²].
    """

    def numbers(values: Any) -> str:
        return " ".join(repr(float(v)) for v in np.asarray(values).ravel())

    lines = ["armgen-pin-model 1", f"gravity {numbers(pm.gravity.linear)}"]
    for jid in range(1, pm.njoints):
        joint = pm.joints[jid]
        code = _JOINT_CODES.get(joint.shortname())
        if code is None:
            raise ValueError(f"pinocchio C++ bench: unsupported joint {joint.shortname()}")
        placement, inertia = pm.jointPlacements[jid], pm.inertias[jid]
        lines.append(f"joint {code} {pm.names[jid]} {pm.parents[jid]} {numbers(placement.rotation)} "
                     f"{numbers(placement.translation)} {float(inertia.mass)!r} {numbers(inertia.lever)} "
                     f"{numbers(inertia.inertia)}")
    frame = pm.frames[fid]
    lines.append(f"frame {frame.name} {frame.parentJoint} {numbers(frame.placement.rotation)} "
                 f"{numbers(frame.placement.translation)}")
    path.write_text("\n".join(lines) + "\n")
