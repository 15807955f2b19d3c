"""Constants and small helpers shared by the test modules (no fixtures: those are in conftest.py)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parent.parent
ROBOTS = REPO / "robots"
GENERATED = REPO / "generated"
SHIPPED = ("puma560", "scara4", "welding7")
BACKENDS = ("c", "casadi")
PYTHON = sys.executable
KIN_FUNCTIONS = ("tool_pose", "jacobian", "link_poses")

# Random robots checked by the kinematics tests: (n, convention, seed).
RANDOM_CASES = [(n, conv, 1000 * n + k) for k, conv in enumerate(("standard", "modified")) for n in range(2, 9)]


def random_case_id(case: tuple[int, str, int]) -> str:
    n, conv, seed = case
    return f"{conv}-n{n}-seed{seed}"


def random_q(rng: np.random.Generator, robot: Any, count: int | None = None) -> np.ndarray:
    """Random joint coordinates for a loaded robot (or model), shape (n,) or (count, n).

    Revolute joints uniform in ±π [rad], prismatic in ±0.5 [m].
    """
    joints = robot.joints
    spans = np.array([np.pi if j.type == "revolute" else 0.5 for j in joints])
    shape = (len(joints),) if count is None else (count, len(joints))
    return rng.uniform(-1.0, 1.0, shape) * spans


def skew_vector(m: np.ndarray) -> np.ndarray:
    """The vector w of the skew-symmetric part of a 3x3 matrix, (m - mᵀ)/2 = [w]×."""
    a = 0.5 * (m - m.T)
    return np.array([a[2, 1], a[0, 2], a[1, 0]])


def fd_jacobian(tool_pose: Any, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Central finite-difference geometric Jacobian of a ``tool_pose`` function, shape (6, n).

    Rows 0-2: ∂p/∂q_i. Rows 3-5: ω_i from skew(ω_i) = (∂R/∂q_i) Rᵀ.
    """
    n = q.shape[0]
    rot = tool_pose(q)[:3, :3]
    jac = np.zeros((6, n))
    for i in range(n):
        step = np.zeros(n)
        step[i] = h
        plus, minus = tool_pose(q + step), tool_pose(q - step)
        jac[:3, i] = (plus[:3, 3] - minus[:3, 3]) / (2 * h)
        jac[3:, i] = skew_vector((plus[:3, :3] - minus[:3, :3]) / (2 * h) @ rot.T)
    return jac


def assert_close(actual: np.ndarray, expected: np.ndarray, atol: float, what: str) -> None:
    """``assert_allclose`` with an absolute tolerance only and a message naming the quantity."""
    np.testing.assert_allclose(actual, expected, rtol=0.0, atol=atol, err_msg=what)


def derive_files(model: Any, *, kinematics_only: bool = False) -> list[Any]:
    """``derive_model(model)``, or ``derive_model(model, dynamics=False)`` with ``kinematics_only``.

    The kinematics tests use ``kinematics_only`` for their own test robots: the
    kinematic functions are lowered and emitted as in a full derive (each
    function is its own straight-line code), and the tree compiles in a
    fraction of the time.
    """
    from armgen.derive.pipeline import derive_model

    return derive_model(model, dynamics=False) if kinematics_only else derive_model(model)


def derive_and_build(model: Any, out: Path, kinematics_only: bool = False) -> Path:
    """Derive ``model`` into ``out`` and compile its C extension into the cache (``$ARMGEN_CACHE_DIR``).

    Runs in worker processes of ``conftest.Derived.prebuild``.
    """
    from armgen.derive.emit import write_tree
    from armgen.runtime import load

    write_tree(derive_files(model, kinematics_only=kinematics_only), out)
    load(out, backend="c")
    return out


def model_at(model: Any, values: dict[str, float], name: str) -> Any:
    """``model`` (welding7's structure) rebuilt with a parametric build's parameter values by name (``a<i>``,
    ``d<i>``, ``link<i>_mass``, ``_com_<axis>``, ``_I<axis><axis>``; a length or centre of mass it does not name
    is 0, as in the parametric build): an independent build (other constants folded) to check it against."""
    import dataclasses

    from armgen.derive.model import Inertial

    joints = []
    for i, joint in enumerate(model.joints):
        tag = f"link{i + 1}"
        link = joint.link
        if link.mass:
            com = tuple(values.get(f"{tag}_com_{ax}", 0.0) for ax in "xyz")
            diag = [values[f"{tag}_I{ax}{ax}"] for ax in "xyz"]
            inertia = ((diag[0], 0.0, 0.0), (0.0, diag[1], 0.0), (0.0, 0.0, diag[2]))
            link = Inertial(mass=values[f"{tag}_mass"], com=com, inertia=inertia)  # type: ignore[arg-type]
        joints.append(dataclasses.replace(joint, a=values.get(f"a{i + 1}", 0.0), d=values.get(f"d{i + 1}", 0.0),
                                          link=link))
    return dataclasses.replace(model, name=name, joints=tuple(joints), elementary=())
