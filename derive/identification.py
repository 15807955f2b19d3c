"""Dynamic identification: the regressor Y(q, q̇, q̈) and the base parameters, derived once per robot.

τ is linear in the inertial and drive parameters, τ = Y(q, q̇, q̈) π. Per link
the ten standard parameters, in Pinocchio's order (``Inertia.toDynamicParameters``),
about the link frame origin in link-frame axes::

    m, m·cx, m·cy, m·cz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz     (I about the origin, not the COM)

then per joint its drive: reflected rotor inertia (armature), viscous and
Coulomb friction (a second Coulomb column, against negative q̇, where the
model's Coulomb is asymmetric). Names: ``m1``, ``mx1`` … ``Izz1``, ``armature1``,
``viscous1``, ``coulomb1``, ``coulomb_negative1`` (1-based link/joint index).

The regressor reuses the forward pass of the Newton–Euler recursion
(``Dynamics.link_motion``: ω, ω̇ and v̇ of each link frame, gravity as a
base acceleration) and writes each link's wrench about its frame origin as
A(ω, ω̇, v̇) π_link (6 × 10, exact)::

    f = m v̇ + (ω̇× + ω×ω×) h                        h = m c
    n = (L(ω̇) + ω× L(ω)) Ī − v̇× h                  L(ω) Ī = I ω, Ī = (Ixx, Ixy, Iyy, Ixz, Iyz, Izz)

carried back joint by joint (f' = R f, n' = R n + p × R f with the local
transform (R, p)) and projected on each joint axis. The same transforms as
``rnea``, so ``Y π`` equals ``inverse_dynamics`` to rounding; the tests check it
against Pinocchio's ``computeJointTorqueRegressor`` as well.

Base parameters (``base_parameters``): not every column of Y is independent
(a joint about the vertical sees no gravity from its own link's mass; a link's
Iyy and the previous link's Izz act together about a parallel axis ...). The
numerical rank of Y stacked at seeded random states is b; columns are taken
in the standard order, each kept when it is independent of those kept before
(a QR factorisation in that fixed column order: Gram–Schmidt with
re-orthogonalisation), so a distal parameter that depends on proximal ones is
folded into them: the classic regrouping (Khalil's rules: Izz(j−1) + Iyy(j),
Ixx(j) − Iyy(j), ...). The dependent columns are exact linear combinations,
Y_dep = Y_kept β (least squares over the stack; coefficients within
``SNAP_TOLERANCE`` of a number with at most eight decimals are snapped to it,
the others kept to 12 significant digits so the output is byte-deterministic
across BLAS builds), and base parameter k is π_kept,k + Σ_d β_kd π_d, with
Y π = Y_kept (K π), K = [I | β] (reordered): ``standard_to_base``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import symengine as se

from .dynamics import Dynamics
from .functions import Arg, FunctionSpec, joint_unit, q_arg
from .kinematics import Chain, Matrix, cross, rotation, translation
from .model import RobotModel

Expr = se.Basic

# Pinocchio's order of a link's ten parameters (Inertia.toDynamicParameters).
LINK_PARAMETERS = ("m", "mx", "my", "mz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")
# A column is dependent when, after removing its projection on the kept columns, less than this fraction of
# its norm is left; independent columns of the shipped robots leave > 1e-3, dependent ones < 1e-13. A geometry
# within rounding of a special one (URDF angles 1e-12 off a quarter turn) leaves directions at ~1e-8 that no
# experiment identifies: below the tolerance, so they fold like exact dependencies.
RANK_TOLERANCE = 1e-6
# A column whose norm is below this fraction of the largest column's (or exactly zero) is unidentifiable.
ZERO_COLUMN = 1e-10
# |β − snapped| below this (times max(1, |β|)) snaps a coefficient to a number with at most eight decimals
# (products of two lengths given in 0.1 mm: 0.0203² = 0.00041209).
SNAP_TOLERANCE = 1e-11
SIGNIFICANT = 12  # digits kept of a coefficient that does not snap
# The order in which columns are offered to the base set, per link from base to tip, then the drives: the
# inertia about the joint-side axes first, the first moments, the mass last, so that what folds is the mass and
# first moment of a link into the inertia and moments that carry it (Izz1R = Izz1 + a² m1 + ..., not m1R).
SELECTION_ORDER = ("Izz", "Ixx", "Ixy", "Ixz", "Iyz", "Iyy", "mx", "my", "mz", "m")
DRIVE_ORDER = ("viscous", "coulomb", "coulomb_negative", "armature")
SAMPLES_SEED = 17


@dataclass(frozen=True)
class DynamicParameter:
    """One standard parameter: name, unit, nominal value from the model, and the link/joint it belongs to."""

    name: str
    unit: str
    value: float
    joint: int  # 0-based link or joint index
    kind: str   # one of LINK_PARAMETERS, or "armature", "viscous", "coulomb", "coulomb_negative"


def dynamic_parameters(model: RobotModel) -> list[DynamicParameter]:
    """The standard parameter vector π with the model's nominal values: 10 per link, then the drives."""
    out: list[DynamicParameter] = []
    for k, joint in enumerate(model.joints):
        link = joint.link
        m = float(link.mass)
        c = np.array(link.com, dtype=float)
        inertia = np.array(link.inertia, dtype=float) + m * (c @ c * np.eye(3) - np.outer(c, c))  # about the origin
        values = (m, *(m * c), inertia[0, 0], inertia[0, 1], inertia[1, 1], inertia[0, 2], inertia[1, 2],
                  inertia[2, 2])
        units = ("kg", "kg·m", "kg·m", "kg·m") + ("kg·m²",) * 6
        for kind, unit, value in zip(LINK_PARAMETERS, units, values, strict=True):
            out.append(DynamicParameter(f"{kind}{k + 1}", unit, float(value), k, kind))
    for k, joint in enumerate(model.joints):
        drive = joint.drive
        revolute = joint.type == "revolute"
        out.append(DynamicParameter(f"armature{k + 1}", "kg·m²" if revolute else "kg", float(drive.reflected_inertia),
                                    k, "armature"))
        out.append(DynamicParameter(f"viscous{k + 1}", "N·m·s/rad" if revolute else "N·s/m", float(drive.viscous),
                                    k, "viscous"))
        effort = "N·m" if revolute else "N"
        out.append(DynamicParameter(f"coulomb{k + 1}", effort, float(drive.coulomb), k, "coulomb"))
        if model.joints[k].drive.asymmetric_coulomb:
            out.append(DynamicParameter(f"coulomb_negative{k + 1}", effort, float(drive.coulomb_negative or 0.0), k,
                                        "coulomb_negative"))
    return out


def _skew(v: Matrix) -> Matrix:
    return Matrix([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def _inertia_map(w: Matrix) -> Matrix:
    """L(ω), 3×6: I ω = L(ω) (Ixx, Ixy, Iyy, Ixz, Iyz, Izz)."""
    return Matrix([[w[0], w[1], 0, w[2], 0, 0], [0, w[0], w[1], 0, w[2], 0], [0, 0, 0, w[0], w[1], w[2]]])


def _link_wrench_columns(w: Matrix, wd: Matrix, vd: Matrix) -> list[tuple[Matrix, Matrix]]:
    """The ten columns (f, n) of a link's wrench about its frame origin, in its frame (A(ω, ω̇, v̇) above)."""
    zero3 = Matrix([0, 0, 0])
    sw = _skew(w)
    force_h = _skew(wd) + sw * sw
    moment_h = _skew(vd) * -1
    moment_i = _inertia_map(wd) + sw * _inertia_map(w)
    cols = [(vd, zero3)]
    cols += [(Matrix([force_h[r, a] for r in range(3)]), Matrix([moment_h[r, a] for r in range(3)])) for a in range(3)]
    cols += [(zero3, Matrix([moment_i[r, a] for r in range(3)])) for a in range(6)]
    return cols


def regressor_matrix(chain: Chain, dyn: Dynamics | None = None) -> list[list[Expr]]:
    """Y (n × p) as nested lists of expressions in q's trig symbols, q̇ and q̈ (``dyn.state``)."""
    model = chain.model
    dyn = dyn or Dynamics(chain)
    n = dyn.n
    st = dyn.state
    zero = se.Integer(0)
    motions, _, _, standard = dyn.link_motion(st.qd, st.qdd)
    z_axis = Matrix([0, 0, 1])
    axes = [(chain.axis(i) if j.placed else z_axis) * j.sign for i, j in enumerate(model.joints)]
    revolute = [j.type == "revolute" for j in model.joints]

    def shift(i: int, f: Matrix, m: Matrix) -> tuple[Matrix, Matrix]:
        """A wrench about link i's origin (frame i+1) to frame i, about its origin."""
        r = rotation(chain.local[i])
        p = translation(chain.local[i])
        rf = r * f
        return rf, r * m + cross(p, rf)

    def project(i: int, f: Matrix, m: Matrix) -> Expr:
        v = m if revolute[i] else f
        return sum((v[k] * axes[i][k] for k in range(3)), zero)

    params = dynamic_parameters(model)
    y = [[zero] * len(params) for _ in range(n)]
    for j, (w, wd, vd) in enumerate(motions):
        for c, (f, m) in enumerate(_link_wrench_columns(w, wd, vd)):
            col = 10 * j + c
            for i in reversed(range(j + 1)):
                if standard:  # joint i turns about z of frame i, through its origin: shift first
                    f, m = shift(i, f, m)
                    y[i][col] = project(i, f, m)
                else:  # joint i turns about its axis through frame i+1's origin
                    y[i][col] = project(i, f, m)
                    if i > 0:
                        f, m = shift(i, f, m)
    for col, p in enumerate(params):
        if p.kind in LINK_PARAMETERS:
            continue
        k = p.joint
        v = st.qd[k]
        term = {"armature": st.qdd[k], "viscous": v}.get(p.kind)
        if term is None:
            # 1 moving forwards (coulomb), -1 moving backwards (coulomb_negative)
            if model.joints[k].drive.asymmetric_coulomb:
                half = se.Rational(1, 2)
                term = half * (se.sign(v) + se.sign(v) ** 2) if p.kind == "coulomb" else \
                    half * (se.sign(v) - se.sign(v) ** 2)
            else:
                term = se.sign(v)
        y[k][col] = term
    return y


@dataclass(frozen=True)
class BaseParameters:
    """The base (identifiable) parameter set of a robot.

    ``kept``: indices into π of the b independent columns (Y_base = Y[:, kept]);
    ``standard_to_base``: K (b × p), π_base = K π; ``unidentifiable``: indices of
    the columns that are zero at every state; ``names``/``expressions`` of the b
    base parameters.
    """

    kept: tuple[int, ...]
    standard_to_base: np.ndarray
    unidentifiable: tuple[int, ...]
    names: tuple[str, ...]
    expressions: tuple[str, ...]
    rank: int
    samples: int
    residual: float  # max |Y − Y_base K| / max |Y| over the stack, with the emitted coefficients


def _snap(value: float) -> float:
    if abs(value) < SNAP_TOLERANCE:
        return 0.0
    for decimals in range(9):
        snapped = round(value, decimals)
        if abs(value - snapped) <= SNAP_TOLERANCE * max(1.0, abs(value)):
            return snapped + 0.0
    return float(f"{value:.{SIGNIFICANT}g}")


def _number(value: float) -> str:
    return f"{value:.{SIGNIFICANT}g}"


def random_states(model: RobotModel, samples: int, seed: int = SAMPLES_SEED) -> tuple[np.ndarray, ...]:
    """Seeded (q, q̇, q̈), each (samples, n): q uniform within the limits (±π where unlimited), q̇ and q̈ normal."""
    rng = np.random.default_rng(seed)
    n = model.dof
    lo = np.array([j.limits.position[0] if math.isfinite(j.limits.position[0]) else -math.pi for j in model.joints])
    hi = np.array([j.limits.position[1] if math.isfinite(j.limits.position[1]) else math.pi for j in model.joints])
    q = rng.uniform(lo, hi, (samples, n))
    return q, rng.normal(0.0, 1.0, (samples, n)), rng.normal(0.0, 2.0, (samples, n))


def numeric_regressor(chain: Chain, y: list[list[Expr]], dyn: Dynamics
                      ) -> Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]:
    """Y at numeric states: (q, qd, qdd) of shape (N, n) → (N, n, p), by SymEngine's Lambdify."""
    st = dyn.state
    symbols = [*chain.q, *(t.symbol for t in chain.trig), *st.qd, *st.qdd]
    flat = [e for row in y for e in row]
    fn = se.Lambdify(symbols, flat, cse=True)
    n, p = len(y), len(y[0])
    trig_of = [(chain.q.index(t.q), np.sin if t.func == "sin" else np.cos) for t in chain.trig]

    def evaluate(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        args = np.concatenate([q, np.stack([f(q[:, i]) for i, f in trig_of], axis=1) if trig_of
                               else np.zeros((len(q), 0)), qd, qdd], axis=1)
        return np.array([fn(row) for row in args], dtype=float).reshape(len(q), n, p)

    return evaluate


def base_parameters(model: RobotModel, params: list[DynamicParameter], stacked: np.ndarray) -> BaseParameters:
    """The base parameters from the regressor stacked at random states, ``stacked`` of shape (rows, p)."""
    rows, p = stacked.shape
    norms = np.linalg.norm(stacked, axis=0)
    scale = float(norms.max()) if p else 1.0
    unidentifiable = tuple(k for k in range(p) if norms[k] <= ZERO_COLUMN * scale)
    basis: list[np.ndarray] = []
    kept: list[int] = []
    rank_of = {kind: r for r, kind in enumerate(SELECTION_ORDER + DRIVE_ORDER)}
    order = sorted(range(p), key=lambda k: (params[k].kind in DRIVE_ORDER, params[k].joint, rank_of[params[k].kind]))
    for k in order:
        if k in unidentifiable:
            continue
        v = stacked[:, k] / norms[k]
        for _ in range(2):  # twice is enough (Kahan): orthogonal to the kept columns to rounding
            for u in basis:
                v = v - (u @ v) * u
        left = float(np.linalg.norm(v))
        if left > RANK_TOLERANCE:
            basis.append(v / left)
            kept.append(k)
    # The rank of the same column-normalised matrix the selection saw (columns of very different units: kg,
    # kg·m², N·m·s), to the same relative tolerance.
    identifiable = [k for k in range(p) if k not in unidentifiable]
    normalised = stacked[:, identifiable] / norms[identifiable]
    rank = int(np.linalg.matrix_rank(normalised, tol=RANK_TOLERANCE * np.linalg.norm(normalised, 2)))
    if rank != len(kept):
        raise ValueError(f"{model.name}: base parameters: the column selection kept {len(kept)} columns but the "
                         f"stacked regressor has numerical rank {rank}: a borderline-dependent column (tolerance "
                         f"{RANK_TOLERANCE:g}); more samples or another tolerance needed")
    kept.sort()  # the base parameters in the standard order
    w_kept = stacked[:, kept]
    beta, *_ = np.linalg.lstsq(w_kept, stacked, rcond=None)  # b × p, columns of kept are unit vectors
    k_matrix = np.vectorize(_snap)(beta)
    for row, col in enumerate(kept):
        k_matrix[:, col] = 0.0
        k_matrix[row, col] = 1.0
    for col in unidentifiable:
        k_matrix[:, col] = 0.0
    # Per column, relative to its norm: exact dependencies leave rounding, a folded near-dependency up to the
    # rank tolerance; snapping adds at most SNAP_TOLERANCE.
    # (The unidentifiable columns are below ZERO_COLUMN of the largest by definition.)
    misfit = np.linalg.norm(stacked - w_kept @ k_matrix, axis=0)[identifiable] / norms[identifiable]
    residual = float(np.max(misfit, initial=0.0))
    if residual > 10 * RANK_TOLERANCE:
        raise ValueError(f"{model.name}: base parameters: Y_base K misses Y by {residual:.3g} (relative); "
                         f"the regrouping is not exact")
    names, expressions = [], []
    for row, col in enumerate(kept):
        terms = []
        for d in range(p):
            coef = k_matrix[row, d]
            if coef == 0.0:
                continue
            name = params[d].name
            if coef == 1.0:
                terms.append(f"+ {name}")
            elif coef == -1.0:
                terms.append(f"- {name}")
            else:
                terms.append(f"{'-' if coef < 0 else '+'} {_number(abs(coef))}*{name}")
        text = " ".join(terms)
        expressions.append(text[2:] if text.startswith("+ ") else "-" + text[2:])
        names.append(params[col].name if len(terms) == 1 else f"{params[col].name}R")
    return BaseParameters(tuple(kept), k_matrix, unidentifiable, tuple(names), tuple(expressions), rank,
                          rows // model.dof, residual)


def stacked_regressor(chain: Chain, y: list[list[Expr]], dyn: Dynamics, samples: int | None = None) -> np.ndarray:
    """Y at seeded random states (``random_states``), stacked to (samples·n, p)."""
    model = chain.model
    p = len(y[0])
    samples = samples or max(40, 4 * p // model.dof + 10)
    evaluate = numeric_regressor(chain, y, dyn)
    q, qd, qdd = random_states(model, samples)
    return evaluate(q, qd, qdd).reshape(samples * model.dof, p)


@dataclass(frozen=True)
class Identification:
    """What derive emits for identification: the two functions and the manifest entries."""

    specs: list[FunctionSpec]
    manifest: dict[str, object]


def identification_functions(chain: Chain) -> Identification:
    """``regressor`` and ``base_regressor`` (both compiled on first call) and the manifest's parameter sets."""
    model = chain.model
    n = model.dof
    dyn = Dynamics(chain)
    st = dyn.state
    params = dynamic_parameters(model)
    y = regressor_matrix(chain, dyn)
    base = base_parameters(model, params, stacked_regressor(chain, y, dyn))
    trig = tuple(chain.trig)
    q_in = q_arg(model, chain.q)
    qd_in = Arg("qd", (n,), joint_unit(model, "/s"), "joint velocities", tuple(st.qd))
    qdd_in = Arg("qdd", (n,), joint_unit(model, "/s²"), "joint accelerations", tuple(st.qdd))
    p, b = len(params), len(base.kept)
    unit = "N·m (or N) per unit of each parameter (see the manifest's dynamic_parameters)"
    specs = [
        FunctionSpec("regressor", "Dynamic regressor Y(q, qd, qdd): inverse_dynamics = Y @ dynamic_parameters "
                                  "(10 inertial parameters per link, Pinocchio's order, then the drives).",
                     (q_in, qd_in, qdd_in),
                     (Arg("Y", (n, p), unit, "column k multiplies dynamic_parameters[k]",
                          tuple(y[r][c] for r in range(n) for c in range(p))),),
                     trig, on_first_call="identification"),
        FunctionSpec("base_regressor", "Base regressor: inverse_dynamics = Y_base @ base_parameters "
                                       "(the independent columns of regressor).",
                     (q_in, qd_in, qdd_in),
                     (Arg("Y_base", (n, b), unit.replace("dynamic_parameters", "base_parameters"),
                          "column k multiplies base_parameters[k]",
                          tuple(y[r][c] for r in range(n) for c in base.kept)),),
                     trig, on_first_call="identification"),
    ]
    # math.fsum: correctly rounded, so the manifest's values do not depend on the BLAS's summation order
    base_nominal = [math.fsum(float(k) * prm.value for k, prm in zip(row, params, strict=True))
                    for row in base.standard_to_base]
    manifest = {
        "dynamic_parameters": [{"name": prm.name, "unit": prm.unit, "value": prm.value, "joint": prm.joint,
                                "kind": prm.kind} for prm in params],
        "base_parameters": {
            "count": b,
            "method": (f"rank of the regressor stacked at {base.samples} seeded random states; columns kept in the "
                       f"standard order when independent of those kept before (relative residual > "
                       f"{RANK_TOLERANCE:g}); coefficients snapped within {SNAP_TOLERANCE:g} to at most eight "
                       f"decimals, else {SIGNIFICANT} significant digits"),
            "residual": float(f"{base.residual:.3g}"),
            "parameters": [{"name": name, "expression": expr, "value": float(value),
                            "unit": params[col].unit, "column": col}
                           for name, expr, value, col in zip(base.names, base.expressions, base_nominal, base.kept,
                                                             strict=True)],
            "unidentifiable": [params[k].name for k in base.unidentifiable],
            "standard_to_base": [[float(v) for v in row] for row in base.standard_to_base],
        },
    }
    return Identification(specs, manifest)
