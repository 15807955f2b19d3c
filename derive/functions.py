"""Function specs: the symbolic results, named and shaped, ready to emit.

A ``FunctionSpec`` is what every emitter sees: ordered input symbols and
output expressions (row-major), with names, shapes and units. The same name
is used in the C symbol (``<robot>_<name>``), the CasADi Function, the
manifest and the runtime method.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import symengine as se

from .kinematics import Chain, TrigSymbol
from .model import ModelError, RobotModel

Expr = se.Basic


@dataclass(frozen=True)
class Arg:
    """One argument. ``values`` holds symbols (inputs) or expressions (outputs),
    flattened row-major to ``prod(shape)`` entries."""

    name: str
    shape: tuple[int, ...]
    unit: str
    doc: str
    values: tuple[Expr, ...]

    @property
    def size(self) -> int:
        return math.prod(self.shape)

    @property
    def storage(self) -> str:
        if len(self.shape) == 1:
            return "vector"
        dims = " x ".join(str(s) for s in self.shape)
        return f"{dims}, row-major (C order)"


@dataclass(frozen=True)
class Block:
    """Named intermediate quantities, evaluated in order before the outputs.

    With ``cse`` the block's expressions share one common-subexpression pass;
    without, each assignment is emitted as written (a scalar algorithm such
    as an LDLᵀ solve, already minimal).
    """

    assigns: tuple[tuple[se.Symbol, Expr], ...]
    cse: bool = True


@dataclass(frozen=True)
class FunctionSpec:
    """A function to emit.

    ``trig`` declares the sin/cos symbols the expressions may use. ``blocks``
    define intermediate symbols evaluated before the outputs (forward
    dynamics: D and τ − h, CSE'd together, then the LDLᵀ steps); the outputs
    are CSE'd last. Anything the outputs do not need is dropped.
    """

    name: str
    doc: str
    inputs: tuple[Arg, ...]
    outputs: tuple[Arg, ...]
    trig: tuple[TrigSymbol, ...] = ()
    blocks: tuple[Block, ...] = ()
    # Compiled into a second extension module on the first call, not by load(): for the O(n³)
    # Euler–Lagrange outputs, most of a cold build's compile time and needed by few users. A name instead
    # of True: an extension of its own, <module>_<name>, so that one group's first call does not compile
    # another's (the dynamics derivatives: "derivatives").
    on_first_call: bool | str = False
    # Emit the assignments critical path first (lower.critical_path_order), not in block order:
    # for a serial chain of divisions that would otherwise start after everything else.
    schedule: bool = False


def flat(matrices: list[se.DenseMatrix]) -> tuple[Expr, ...]:
    """Row-major entries of a list of matrices, concatenated."""
    return tuple(m[r, c] for m in matrices for r in range(m.rows) for c in range(m.cols))


def joint_unit(model: RobotModel, per: str = "") -> str:
    """Unit of the joint coordinates (``per="/s"``: rates, ``"/s²"``: accelerations)."""
    units = {j.unit + per for j in model.joints}
    if len(units) == 1:
        return units.pop()
    return f"rad{per} (revolute) or m{per} (prismatic): " + ", ".join(f"{j.name} {j.unit}{per}" for j in model.joints)


def q_arg(model: RobotModel, q: list[se.Symbol]) -> Arg:
    names = ", ".join(j.name for j in model.joints)
    return Arg("q", (model.dof,), joint_unit(model), f"joint coordinates ({names})", tuple(q))


def kinematics_functions(chain: Chain) -> list[FunctionSpec]:
    """``tool_pose``, ``jacobian``, both fused (``tool_pose_jacobian``) and ``link_poses`` of a chain."""
    model = chain.model
    n = model.dof
    base_T_tool = chain.base_T_tool
    point = se.DenseMatrix([base_T_tool[0, 3], base_T_tool[1, 3], base_T_tool[2, 3]])
    jac = chain.jacobian(point)
    q_in = q_arg(model, chain.q)
    trig = tuple(chain.trig)
    return [
        FunctionSpec(
            "tool_pose",
            "Pose of the tool frame in the base frame.",
            (q_in,),
            (Arg("base_T_tool", (4, 4), "m (translation column), 1 (rotation)",
                 "homogeneous transform base_T_tool", flat([base_T_tool])),),
            trig,
        ),
        FunctionSpec(
            "jacobian",
            "Geometric Jacobian of the tool origin in the base frame: rows (v; omega).",
            (q_in,),
            (Arg("base_J_tool", (6, n), "m/s and rad/s per unit joint rate",
                 "rows 0-2 linear velocity of the tool origin, rows 3-5 angular velocity, "
                 "both in base axes", flat([jac])),),
            trig,
        ),
        FunctionSpec(
            "tool_pose_jacobian",
            "tool_pose and jacobian in one call, sharing their common subexpressions (an IK iteration needs both).",
            (q_in,),
            (Arg("base_T_tool", (4, 4), "m (translation column), 1 (rotation)",
                 "homogeneous transform base_T_tool, as tool_pose", flat([base_T_tool])),
             Arg("base_J_tool", (6, n), "m/s and rad/s per unit joint rate",
                 "geometric Jacobian, rows (v; omega), as jacobian", flat([jac]))),
            trig,
        ),
        FunctionSpec(
            "link_poses",
            "Pose of every DH link frame 1..n in the base frame (for drawing and link-level checks).",
            (q_in,),
            (Arg("base_T_link", (n, 4, 4), "m (translation column), 1 (rotation)",
                 "base_T_link[i] is the frame of link i+1", flat(chain.frames[1:])),),
            trig,
        ),
    ]


def velocity_functions(chain: Chain) -> list[FunctionSpec]:
    """``jacobian_derivative`` J̇(q, q̇) and, for 7-joint arms, ``null_space_vector``."""
    model = chain.model
    n = model.dof
    qd = [se.Symbol(f"qd{i + 1}") for i in range(n)]
    q_in = q_arg(model, chain.q)
    qd_in = Arg("qd", (n,), joint_unit(model, "/s"), "joint velocities", tuple(qd))
    base_T_tool = chain.base_T_tool
    point = se.DenseMatrix([base_T_tool[0, 3], base_T_tool[1, 3], base_T_tool[2, 3]])
    jac = chain.jacobian(point)
    jdot = _jacobian_derivative(chain, point, jac, qd)
    trig = tuple(chain.trig)
    specs = [FunctionSpec(
        "jacobian_derivative", "Time derivative of the geometric Jacobian, dJ/dt = sum_k dJ/dq_k qd_k.",
        (q_in, qd_in),
        (Arg("base_Jdot_tool", (6, n), "m/s and rad/s per unit joint rate, per second",
             "J'(q, qd) of jacobian; J qdd + J' qd is the tool's spatial acceleration (v'; w')",
             tuple(jdot[r][c] for r in range(6) for c in range(n))),),
        trig)]
    if n == 7:
        specs.append(_null_space_vector(chain, q_in, jac, trig))
    return specs


def _jacobian_derivative(chain: Chain, point: se.DenseMatrix, jac: se.DenseMatrix,
                         qd: list[se.Symbol]) -> list[list[Expr]]:
    """dJ/dt in closed form, rows (v; ω), from the joint axes z_a through points o_a.

    Column a of J is (z_a × (p − o_a); z_a) (revolute) or (z_a; 0) (prismatic).
    Joints before a move its axis rigidly: ż_a = ω_a × z_a with
    ω_a = Σ_{k<a} z_k q̇_k (revolute k), ȯ_a = Σ_{k<a} J_k(o_a) q̇_k, and
    ṗ = J_v q̇. Cheaper than differentiating every entry.
    """
    from .kinematics import cross

    n = chain.model.dof
    zero = se.Integer(0)
    revolute = [j.type == "revolute" for j in chain.model.joints]
    axes = chain.joint_axes()
    p_dot = se.DenseMatrix([sum((jac[r, k] * qd[k] for k in range(n)), zero) for r in range(3)])
    cols = []
    for a, (z, o) in enumerate(axes):
        w = se.DenseMatrix([zero, zero, zero])
        o_dot = se.DenseMatrix([zero, zero, zero])
        for k in range(a):
            zk, ok = axes[k]
            if revolute[k]:
                w = w + zk * qd[k]
                o_dot = o_dot + cross(zk, o - ok) * qd[k]
            else:
                o_dot = o_dot + zk * qd[k]
        z_dot = cross(w, z)
        if revolute[a]:
            v = cross(z_dot, point - o) + cross(z, p_dot - o_dot)
            cols.append([v[0], v[1], v[2], z_dot[0], z_dot[1], z_dot[2]])
        else:
            cols.append([z_dot[0], z_dot[1], z_dot[2], zero, zero, zero])
    return [[cols[c][r] for c in range(n)] for r in range(6)]


def _null_space_vector(chain: Chain, q_in: Arg, jac: se.DenseMatrix, trig: tuple[TrigSymbol, ...]) -> FunctionSpec:
    """n_i = (-1)^i det(J without column i): the generalized cross product of J's six rows.

    All k×k minors of J's first k rows are built from the (k-1)×(k-1) ones by
    Laplace expansion along row k (Σ_k C(7, k)·k ≈ 440 products), so the
    seven 6×6 determinants share their work.
    """
    from itertools import combinations

    zero = se.Integer(0)
    entries: list[tuple[se.Symbol, Expr]] = []
    j_sym: dict[tuple[int, int], Expr] = {}
    for r in range(6):
        for c in range(7):
            if jac[r, c] == 0:
                j_sym[r, c] = zero
            else:
                s = se.Symbol(f"j{r}_{c}")
                entries.append((s, jac[r, c]))
                j_sym[r, c] = s
    steps: list[tuple[se.Symbol, Expr]] = []
    minors: dict[tuple[int, ...], Expr] = {(): se.Integer(1)}
    for k in range(1, 7):
        row = k - 1
        for cols in combinations(range(7), k):
            value = sum(((-1) ** (row + j) * j_sym[row, c] * minors[cols[:j] + cols[j + 1:]]
                         for j, c in enumerate(cols)), zero)
            if value == 0:
                minors[cols] = zero
            else:
                s = se.Symbol("m" + "".join(map(str, cols)))
                steps.append((s, value))
                minors[cols] = s
    full = tuple(range(7))
    out = tuple((-1) ** i * minors[tuple(c for c in full if c != i)] for i in range(7))
    return FunctionSpec(
        "null_space_vector", "Null-space vector of the 6x7 Jacobian: n_i = (-1)^i det(J without column i).",
        (q_in,),
        (Arg("n", (7,), "m³ (product of six Jacobian rows)",
             "J n = 0; |n| = sqrt(det(J J')), zero where J loses rank", out),),
        trig, (Block(tuple(entries)), Block(tuple(steps), cse=False)))


def dynamics_functions(chain: Chain, christoffel: bool = True) -> list[FunctionSpec]:
    """The dynamics functions: Euler–Lagrange quantities and Newton–Euler τ, q̈.

    ``christoffel=False`` leaves out ``christoffel_symbols`` and ``coriolis_matrix``,
    whose n³ outputs dominate derive and compile time for long chains (C q̇ stays,
    by Newton–Euler).
    """
    from .dynamics import Dynamics

    model = chain.model
    n = model.dof
    dyn = Dynamics(chain)
    st = dyn.state
    trig = tuple(chain.trig)
    q_in = q_arg(model, chain.q)
    qd_in = Arg("qd", (n,), joint_unit(model, "/s"), "joint velocities", tuple(st.qd))
    qdd_in = Arg("qdd", (n,), joint_unit(model, "/s²"), "joint accelerations", tuple(st.qdd))
    effort = "N·m" if all(j.type == "revolute" for j in model.joints) else "N·m or N"
    tau_in = Arg("tau", (n,), effort, "joint torques/forces", tuple(st.tau))

    D = dyn.mass_matrix_newton_euler()
    g = dyn.gravity_vector()
    friction = dyn.friction(st.qd)
    nle = dyn.rnea(st.qd, None)
    armature = se.DenseMatrix([
        chain.value(j.drive.reflected_inertia, f"armature{k + 1}", "kg·m²" if j.type == "revolute" else "kg") * a
        for k, (j, a) in enumerate(zip(model.joints, st.qdd, strict=True))])
    tau = dyn.rnea(st.qd, st.qdd) + armature + friction

    def spec(name: str, doc: str, inputs: tuple[Arg, ...], out: Arg) -> FunctionSpec:
        return FunctionSpec(name, doc, inputs, (out,), trig)

    specs = [
        spec("mass_matrix", "Joint-space inertia matrix D(q) (includes reflected rotor inertia), Newton-Euler.",
             (q_in,), Arg("D", (n, n), "kg·m² (revolute), kg (prismatic)", "mass matrix D(q), symmetric",
                          flat([D]))),
        spec("gravity_vector", "Gravity torques g(q) = dP/dq.", (q_in,),
             Arg("g", (n,), effort, "generalized gravity", flat([g]))),
        spec("coriolis_vector", "Coriolis and centrifugal torques C(q, qd) qd, recursive Newton-Euler.",
             (q_in, qd_in),
             Arg("Cqd", (n,), effort, "C(q, qd) qd", flat([dyn.rnea(st.qd, None, gravity=False)]))),
        spec("nonlinear_effects", "C(q, qd) qd + g(q) by recursive Newton-Euler (no friction).",
             (q_in, qd_in), Arg("h", (n,), effort, "C(q, qd) qd + g(q)", flat([nle]))),
        spec("inverse_dynamics", "Joint torques tau = D qdd + C qd + g + friction, recursive Newton-Euler.",
             (q_in, qd_in, qdd_in), Arg("tau", (n,), effort, "joint torques/forces", flat([tau]))),
        _forward_dynamics(model, q_in, qd_in, tau_in, qdd_in, trig, D, nle + friction),
        _kinetic_energy(q_in, qd_in, trig, D),
        spec("potential_energy", "Gravitational potential energy, zero at the base origin.", (q_in,),
             Arg("P", (), "J", "potential energy", (dyn.potential_energy(),))),
    ]
    if christoffel:
        # Both functions start from one block of the n²(n+1)/2 distinct symbols (i <= j): the
        # same Block, so lowering runs its CSE once for the two (the n³ outputs dominate the
        # derive time of long chains).
        c = dyn.christoffel()
        symbol = {(i, j, k): se.Symbol(f"c_{i + 1}_{j + 1}_{k + 1}")
                  for i in range(n) for j in range(i, n) for k in range(n)}
        block = Block(tuple((sym, c[i][j][k]) for (i, j, k), sym in symbol.items()))

        def cs(i: int, j: int, k: int) -> se.Symbol:
            return symbol[min(i, j), max(i, j), k]

        coriolis = tuple(sum((cs(i, j, k) * st.qd[i] for i in range(n)), se.Integer(0))
                         for k in range(n) for j in range(n))
        specs[2:2] = [
            FunctionSpec("christoffel_symbols", "Christoffel symbols of the first kind c[i][j][k] (symmetric in i, j).",
                         (q_in,), (Arg("c", (n, n, n), f"{effort}·s²",
                                       "c[i][j][k] = (dd_kj/dq_i + dd_ki/dq_j - dd_ij/dq_k)/2",
                                       tuple(cs(i, j, k) for i in range(n) for j in range(n) for k in range(n))),),
                         trig, (block,), on_first_call=True),
            FunctionSpec("coriolis_matrix", "Coriolis/centrifugal matrix C(q, qd), C[k][j] = sum_i c[i][j][k] qd[i].",
                         (q_in, qd_in), (Arg("C", (n, n), f"{effort}·s", "D' - 2C is skew-symmetric", coriolis),),
                         trig, (block,), on_first_call=True),
        ]
    return specs


def _forward_dynamics(model: RobotModel, q_in: Arg, qd_in: Arg, tau_in: Arg, qdd_in: Arg, trig: tuple[TrigSymbol, ...],
                      D: se.DenseMatrix, h: se.DenseMatrix) -> FunctionSpec:
    """q̈ = D⁻¹ (τ − h) by an unrolled tip-to-base LᵀΔL factorisation of the generated D (no inverse).

    D = Lᵀ Δ L with L unit lower triangular, pivots taken from the last joint back to the first
    (Featherstone's LTDL; Δ_j is the articulated inertia about joint j). For a serial chain the
    tip's block of D depends on the fewest joint angles (D_nn is often a constant, folded with its
    reciprocal), so the chain of n divisions can start while the base's entries are still being
    computed; with the critical-path ordering of the lowering (``schedule``) it overlaps them.
    Base-to-tip LDLᵀ started from D_11, the deepest entry, and ran its divisions alone at the end:
    welding7's forward_dynamics 245 -> 166 ns (bench/README.md, Simulation).
    """
    ldl = UnrolledLDL(model, D)
    prelude = ldl.prelude
    rhs = []
    for k in range(D.rows):
        s = se.Symbol(f"r{k}")
        prelude.append((s, tau_in.values[k] - h[k]))  # r = tau - h
        rhs.append(s)
    x = ldl.solve(rhs, "ldl_u", "ldl_x")
    steps = ldl.steps
    return FunctionSpec(
        "forward_dynamics", "Joint accelerations qdd = D^-1 (tau - C qd - g - friction), unrolled L'DL solve.",
        (q_in, qd_in, tau_in), (Arg("qdd", (D.rows,), qdd_in.unit, "joint accelerations", tuple(x)),),
        trig, (Block(tuple(prelude)), Block(tuple(steps), cse=False)), schedule=True)


class UnrolledLDL:
    """Tip-to-base D = Lᵀ Δ L of a symbolic D, unrolled (see ``_forward_dynamics``); solves reuse it.

    ``prelude``: the assignments D_ab = entry (constants folded, for a CSE'd block); ``steps``: the
    factorisation, then every ``solve`` (verbatim: already minimal, exact 0s and 1s folded).
    """

    def __init__(self, model: RobotModel, D: se.DenseMatrix) -> None:
        n = self.n = D.rows
        zero = se.Integer(0)
        self.prelude: list[tuple[se.Symbol, Expr]] = []
        d_sym: dict[tuple[int, int], Expr] = {}
        for a in range(n):
            for b in range(a + 1):
                entry = D[a, b]
                if entry.is_Number:
                    d_sym[a, b] = entry  # a constant (D_nn, structural zeros): folds into the steps
                else:
                    s = se.Symbol(f"D{a}_{b}")
                    self.prelude.append((s, entry))
                    d_sym[a, b] = s
        for j in range(n):
            if d_sym[j, j] == 0:
                raise _singular(model, j)
        self.steps: list[tuple[se.Symbol, Expr]] = []
        L: dict[tuple[int, int], Expr] = {}
        E: dict[tuple[int, int], Expr] = {}  # E_ji = Δ_j L_ji, kept to save a product per term
        self.inv_d: list[Expr] = [zero] * n
        # Δ_j = D_jj − Σ_{m>j} L_mj E_mj;  E_ji = D_ji − Σ_{m>j} L_mi E_mj (i < j);  L_ji = E_ji / Δ_j.
        for j in reversed(range(n)):
            dj = self.step(f"ldl_d{j}", d_sym[j, j] - sum((L[m, j] * E[m, j] for m in range(j + 1, n)), zero))
            if dj == 0:
                raise _singular(model, j)
            self.inv_d[j] = self.step(f"ldl_dinv{j}", 1 / dj)
            for i in range(j):
                E[j, i] = self.step(f"ldl_e{j}_{i}",
                                    d_sym[j, i] - sum((L[m, i] * E[m, j] for m in range(j + 1, n)), zero))
                L[j, i] = self.step(f"ldl_l{j}_{i}", E[j, i] * self.inv_d[j])
        self.L = L

    def step(self, name: str, value: Expr) -> Expr:
        if value == 0 or value.is_Number:
            return value
        s = se.Symbol(name)
        self.steps.append((s, value))
        return s

    def solve(self, rhs: list[Expr], u_name: str, x_name: str) -> list[Expr]:
        """x = D⁻¹ rhs: Lᵀ u = rhs (tip to base), then L x = Δ⁻¹ u (base to tip); steps named u_name{i}, x_name{i}."""
        n, L, zero = self.n, self.L, se.Integer(0)
        u: list[Expr] = [zero] * n
        for i in reversed(range(n)):
            u[i] = self.step(f"{u_name}{i}", rhs[i] - sum((L[m, i] * u[m] for m in range(i + 1, n)), zero))
        x: list[Expr] = [zero] * n
        for i in range(n):
            x[i] = self.step(f"{x_name}{i}", u[i] * self.inv_d[i] - sum((L[i, k] * x[k] for k in range(i)), zero))
        return x


def _singular(model: RobotModel, j: int) -> ModelError:
    joint = model.joints[j]
    return ModelError(
        f"{model.name}: joints[{j}] ({joint.name}): no inertia about (or along) this joint's axis, so D(q) "
        f"is singular for every q and forward dynamics is undefined: the links it moves have no mass off "
        f"its axis and no rotational inertia about it (mass on the axis does not count). Give the joint a "
        f"drive.rotor_inertia (reflected through its gear_ratio), or link {j + 1} or a later link inertia "
        f"about that axis; or derive kinematics only")


def _kinetic_energy(q_in: Arg, qd_in: Arg, trig: tuple[TrigSymbol, ...], D: se.DenseMatrix) -> FunctionSpec:
    """T = ½ q̇ᵀ D q̇ from the Newton–Euler D as a block: D's CSE is shared and the quadratic form
    costs ~n² more operations (expanding ½ q̇ᵀ D q̇ first doubled welding7's count, 965 against 500)."""
    n = D.rows
    prelude, d_sym = [], {}
    for a in range(n):
        for b in range(a + 1):
            if D[a, b] != 0:
                d_sym[a, b] = se.Symbol(f"D{a}_{b}")
                prelude.append((d_sym[a, b], D[a, b]))
    qd = qd_in.values
    zero = se.Integer(0)
    # ½ Σ_a q̇_a (D_aa q̇_a + 2 Σ_{b<a} D_ab q̇_b): the symmetric half once.
    terms = (qd[a] * (se.Rational(1, 2) * d_sym.get((a, a), zero) * qd[a]
                      + sum((d_sym.get((a, b), zero) * qd[b] for b in range(a)), zero)) for a in range(n))
    total = sum(terms, zero)
    return FunctionSpec("kinetic_energy", "Kinetic energy qd' D qd / 2.", (q_in, qd_in),
                        (Arg("T", (), "J", "kinetic energy", (total,)),), trig, (Block(tuple(prelude)),))


def with_parameters(chain: Chain, specs: list[FunctionSpec]) -> list[FunctionSpec]:
    """Append the parameter vector ``p`` (every symbol in ``chain.params``) to every function's inputs."""
    if not chain.params:
        return specs
    names = ", ".join(p.name for p in chain.params[:4]) + (", ..." if len(chain.params) > 4 else "")
    p_arg = Arg("p", (len(chain.params),), "m, kg, kg·m² (see the manifest's parameters)",
                f"model parameters ({names})", tuple(p.symbol for p in chain.params))
    return [dataclasses.replace(s, inputs=(*s.inputs, p_arg)) for s in specs]
