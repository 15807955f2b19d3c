"""A perturbed plant for identification tests and benchmarks: the "real" arm the nominal model mispredicts.

``perturbed_model`` scales each link's mass (and its inertia about the centre
of mass, as a solid of the same shape would scale) by a seeded factor in
1 ± ``mass``, moves each centre of mass by up to ``com`` [m] per axis, and
fixes a point ``payload`` [kg] at the tool frame's origin (on the last link). Its
true standard parameters are ``identification.dynamic_parameters`` of the result.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from armgen.derive.kinematics import pose_matrix
from armgen.derive.model import Inertial, RobotModel


def perturbed_model(model: RobotModel, seed: int = 0, *, mass: float = 0.2, com: float = 0.02,
                    payload: float = 2.0, name: str | None = None) -> RobotModel:
    """``model`` with its links' masses, centres of mass and a tool payload changed (module docstring)."""
    rng = np.random.default_rng(seed)
    joints = []
    n = model.dof
    tool = np.array(pose_matrix(model.tool).tolist(), dtype=float)[:3, 3]  # tool origin in the last link frame
    for k, joint in enumerate(model.joints):
        link = joint.link
        factor = float(rng.uniform(1.0 - mass, 1.0 + mass))
        m = link.mass * factor
        c = np.array(link.com) + (rng.uniform(-com, com, 3) if link.mass > 0 else 0.0)
        inertia = np.array(link.inertia) * factor
        if k == n - 1 and payload > 0:  # a point mass at the tool: parallel axis about the new centre of mass
            total = m + payload
            c_new = (m * c + payload * tool) / total

            def shift(mass_: float, r: np.ndarray) -> np.ndarray:
                return mass_ * (r @ r * np.eye(3) - np.outer(r, r))

            inertia = inertia + shift(m, c - c_new) + shift(payload, tool - c_new)
            m, c = total, c_new
        new = Inertial(mass=float(m), com=tuple(float(v) for v in c),
                       inertia=tuple(tuple(float(v) for v in row) for row in inertia))
        joints.append(dataclasses.replace(joint, link=new))
    return dataclasses.replace(model, name=name or f"{model.name}_perturbed", joints=tuple(joints), elementary=())


def derive_to(model: RobotModel, out: Path) -> Path:
    """Derive ``model`` with its dynamics into ``out/<name>`` (the folder to ``load``); returns it."""
    from armgen.derive.emit import write_tree
    from armgen.derive.pipeline import derive_model

    folder = Path(out) / model.name
    write_tree(derive_model(model, christoffel=False), folder)
    return folder


# welding7's wrist (Ry q5, Rz q6, Rx q7) locks at q6 = ±90°: q5 and q7 turn about one axis, D(q) is near singular
# (cond ~1e6: link 6 is small) and no closed loop follows a reference through it. Excitations stay within ±63°.
WELDING7_Q6_RANGE = 1.1  # [rad]


def welding7_ranges() -> tuple[list[float], list[float]]:
    """(lower, upper) [rad] for ``optimise_excitation`` on welding7: its limits, q6 kept off the wrist lock."""
    inf = float("inf")
    lower = [-inf] * 7
    upper = [inf] * 7
    lower[5], upper[5] = -WELDING7_Q6_RANGE, WELDING7_Q6_RANGE
    return lower, upper
