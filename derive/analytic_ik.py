"""Derive-time side of the closed-form IK of welding7-type arms (``<robot>_ik_analytic.c``).

``structure_error(model)`` checks the structure that the closed form needs
(the same rules as ``armgen.runtime.ik_analytic.Geometry.from_joints``, which
the runtime applies to the manifest; the runtime never imports this module),
and ``template_context(model)`` computes every constant the generated C
folds in as a literal: DH lengths, twists' sines and cosines, offsets, the
inverse base pose, the inverse of ``Rx(α7) Tz(d7) · link7_T_tool``, the limits
with their 1e-12 rad slack and the reach tolerance. The numbers are computed
the way the runtime's numpy path computes them, so that the two paths agree
to rounding.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from armgen.runtime.core.spatial import pose  # the runtime's own builder: same floats

from .lower import float_literal
from .model import RobotModel

STRUCTURE_TOL = 1e-12  # as runtime/ik_analytic.py: exact zeros and ±90° [m or rad]
LIMIT_SLACK = 1e-12  # angles within this of a limit are accepted [rad]


def structure_error(model: RobotModel) -> str | None:
    """Why ``model`` is not a welding7-type arm (vertical shoulder, planar 3R, spherical wrist), or None.

    The structure: standard DH, 7 revolute joints; a1 = 0, α1 = ±90°;
    α2 = α3 = α4 = 0, d2..d6 = 0; a5 = a6 = a7 = 0; α5, α6 = ±90°;
    a2, a3 > 0, a4 >= 0. d1, d7, α7, the offsets, the base and the tool are free.
    """
    if model.convention != "standard":
        return f"dh_convention is {model.convention!r}, expected 'standard'"
    if len(model.joints) != 7:
        return f"has {len(model.joints)} joints, expected 7"
    for i, j in enumerate(model.joints):
        if j.type != "revolute":
            return f"joint {i + 1} is {j.type}, expected revolute"
        if j.placed or j.flip:
            return f"joint {i + 1} is {'placed by origin' if j.placed else 'flipped'}, expected a plain DH row"
    a = [j.a for j in model.joints]
    alpha = [j.alpha for j in model.joints]
    d = [j.d for j in model.joints]
    checks = [(0, "a", a[0], 0.0), (0, "|sin alpha|", abs(math.sin(alpha[0])), 1.0)]
    checks += [(i, "alpha", alpha[i], 0.0) for i in (1, 2, 3)]
    checks += [(i, "d", d[i], 0.0) for i in (1, 2, 3, 4, 5)]
    checks += [(i, "a", a[i], 0.0) for i in (4, 5, 6)]
    checks += [(i, "|sin alpha|", abs(math.sin(alpha[i])), 1.0) for i in (4, 5)]
    for i, key, value, want in checks:
        if abs(value - want) > STRUCTURE_TOL:
            return f"joint {i + 1}: {key} is {value!r}, expected {want!r}"
    for i in (1, 2):
        if a[i] <= STRUCTURE_TOL:
            return f"joint {i + 1}: a is {a[i]!r}, expected > 0"
    if a[3] < 0:
        return f"joint 4: a is {a[3]!r}, expected >= 0"
    return None


def _inv(t: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = t[:3, :3].T
    out[:3, 3] = -t[:3, :3].T @ t[:3, 3]
    return out


def template_context(model: RobotModel) -> dict[str, Any] | None:
    """The constants of ``<robot>_ik_analytic.c`` (numbers as C literals, the fixed chain products as
    data), or None when the structure does not match."""
    if structure_error(model) is not None:
        return None
    joints = model.joints
    a = [j.a for j in joints]
    alpha = [j.alpha for j in joints]
    d = [j.d for j in joints]
    off = [j.offset for j in joints]
    base = pose(model.base.xyz, model.base.rpy)
    tool = pose(model.tool.xyz, model.tool.rpy)
    base_inv = _inv(base)
    a7_fixed = np.eye(4)
    ca7, sa7 = math.cos(alpha[6]), math.sin(alpha[6])
    a7_fixed[:3, :3] = np.array([[1.0, 0.0, 0.0], [0.0, ca7, -sa7], [0.0, sa7, ca7]])
    a7_fixed[2, 3] = d[6]
    tool_inv = _inv(a7_fixed @ tool)
    # chain = base_inv @ T @ tool_inv, left to right as the runtime: first m = base_inv @ T, then m @ tool_inv.
    first = _left_product(base_inv, "m", "t")
    second = _right_product(tool_inv, "c", "m")
    sa1, sa5, sa6 = math.sin(alpha[0]), math.sin(alpha[4]), math.sin(alpha[5])
    limited, lo, hi = [], [], []
    for j in joints:
        lower, upper = j.limits.position
        both = math.isfinite(lower) and math.isfinite(upper)
        limited.append(1 if both else 0)
        lo.append(float_literal(lower - LIMIT_SLACK) if both else "0.0")
        hi.append(float_literal(upper + LIMIT_SLACK) if both else "0.0")
    links = (a[1], a[2], a[3])
    lit = float_literal
    return {
        "d1": lit(d[0]), "a2": lit(a[1]), "a3": lit(a[2]), "a4": lit(a[3]),
        "reach_tol": lit(1e-10 * max(1.0, a[1] + a[2] + a[3] + abs(d[0]) + abs(d[6]))),
        "r_min": lit(max(0.0, 2 * max(links) - sum(links))), "r_max": lit(sum(links)),
        "off": [lit(v) for v in off], "off234": lit(off[1] + off[2] + off[3]),
        "ca1": lit(math.cos(alpha[0])), "sa1": lit(sa1), "sigma1": lit(math.copysign(1.0, sa1)),
        "ca5": lit(math.cos(alpha[4])), "sa5": lit(sa5), "ca6": lit(math.cos(alpha[5])), "sa6": lit(sa6),
        "e56": lit(math.copysign(1.0, sa5) * math.copysign(1.0, sa6)), "e6": lit(math.copysign(1.0, sa6)),
        "chain_first": first, "chain_second": second,
        "limited": limited, "all_limited": all(limited), "lo": lo, "hi": hi,
    }


def _left_product(const: np.ndarray, name: str, var: str) -> dict[str, Any]:
    """``name = const @ var`` (3x4 blocks of rigid transforms; var's last row (0, 0, 0, 1)), as data:
    one entry per element of ``name``, each a list of terms (a coefficient literal or None for 1, and
    the entry of ``var`` or None for a constant term). templates/c/ik_analytic.c.jinja prints it."""
    rows = []
    for r in range(3):
        for c in range(4):
            terms = []
            for k in range(4):
                value = float(const[r][k])
                if value == 0.0:
                    continue
                if k == 3:
                    if c == 3:
                        terms.append({"coeff": float_literal(value), "ref": None})
                    continue
                terms.append({"coeff": None if value == 1.0 else float_literal(value), "ref": 4 * k + c})
            rows.append({"index": 4 * r + c, "terms": terms})
    return {"name": name, "var": var, "rows": rows}


def _right_product(const: np.ndarray, name: str, var: str) -> dict[str, Any]:
    """``name = var @ const`` (3x4 blocks of rigid transforms; var's last row (0, 0, 0, 1)), as data
    (see ``_left_product``)."""
    rows = []
    for r in range(3):
        for c in range(4):
            terms = []
            for k in range(4):
                value = float(const[k][c])
                if value == 0.0:
                    continue
                if k == 3:  # var's entry (r, 3) times const's (3, c): const's last row is (0, 0, 0, 1)
                    terms.append({"coeff": None, "ref": 4 * r + 3})
                    continue
                terms.append({"coeff": None if value == 1.0 else float_literal(value), "ref": 4 * r + k})
            rows.append({"index": 4 * r + c, "terms": terms})
    return {"name": name, "var": var, "rows": rows}
