"""Derivatives of the dynamics and of the tool pose, for optimal control (issue 18).

``inverse_dynamics_derivatives(q, qd, qdd)`` → (∂τ/∂q, ∂τ/∂q̇); ∂τ/∂q̈ is D (``mass_matrix``).
``forward_dynamics_derivatives(q, qd, tau)`` → (∂q̈/∂q, ∂q̈/∂q̇, ∂q̈/∂τ = D⁻¹).
``tool_pose_derivative(q)`` → ∂base_T_tool/∂q_k for every k.

How: the Newton–Euler τ (derive/dynamics.py ``rnea``) is first reduced to a straight-line program by
CSE, then differentiated forward mode through that program (``forward_mode``): every temporary gets
one tangent per direction (q_k through the trig symbols, q̇_k), skipped where it is structurally zero
(a link's velocity does not depend on later joints). Value and tangents then share one CSE in the
lowering. welding7: 2,715 operations for both Jacobians of τ, against 4,859 for SymEngine's ``diff``
of the whole expressions and CasADi SX's 3,177-node ``jacobian`` of the same recursion.

Forward dynamics: with q̈ = FD(q, q̇, τ) from the unrolled LᵀΔL of ``forward_dynamics``,
τ(q, q̇, q̈(q, q̇, τ)) = τ gives ∂q̈/∂x = −D⁻¹ ∂τ/∂x (x = q, q̇) at that q̈, and ∂q̈/∂τ = D⁻¹: the
derivative program of τ at q̈, then 3n solves with the same factors.

Drive terms: reflected rotor inertia (on D's diagonal, constant) has no q or q̇ derivative; viscous b
adds b_k to ∂τ_k/∂q̇_k. Coulomb friction is piecewise constant in q̇ (c+ for q̇ > 0, −c− for q̇ < 0):
its derivative is 0 for q̇ ≠ 0, and at q̇ = 0 (a jump, no derivative) it is taken as 0 too, the
one-sided derivative on both sides, what a smooth-friction optimiser would use for the rest of it.
"""

from __future__ import annotations

import symengine as se

from .functions import Arg, Block, FunctionSpec, UnrolledLDL, flat, joint_unit, q_arg
from .kinematics import Chain, Matrix, cross, rotation

Expr = se.Basic
Tangents = dict[int, Expr]  # direction → tangent (a symbol or a number); absent: exactly 0


def trig_seeds(chain: Chain, qd: list[se.Symbol]) -> dict[se.Symbol, Tangents]:
    """The input tangents: direction k < n is q_k (ds_k = c_k, dc_k = −s_k; q_k itself for a prismatic
    joint), direction n + k is q̇_k."""
    n = chain.model.dof
    seeds: dict[se.Symbol, Tangents] = {}
    for k in range(n):
        s, c = chain.sin[k], chain.cos[k]
        if s is not None and c is not None:
            seeds[s] = {k: c}
            seeds[c] = {k: -s}
        else:
            seeds[chain.q[k]] = {k: se.Integer(1)}
        seeds[qd[k]] = {n + k: se.Integer(1)}
    return seeds


def forward_mode(exprs: list[Expr], seeds: dict[se.Symbol, Tangents], prefix: str
                 ) -> tuple[list[tuple[se.Symbol, Expr]], list[Tangents]]:
    """Forward-mode derivatives of ``exprs`` through their CSE'd straight-line program.

    Returns the assignments (value temporaries and tangent symbols, in evaluation order, names
    starting with ``prefix``) and, per expression, its tangents by direction (absent: exactly 0).
    The assignments depend on each other: ``inline`` turns them back into expressions of the
    inputs (a DAG in memory) for one CSE of the lowering, which a ``Block`` cannot do (its CSE
    temporaries are hoisted before all of its assignments).
    The tangent of ``t = e(s_1, …)`` in direction d is Σ_j ∂e/∂s_j · ds_j/dd over the s_j whose
    tangent in d is not zero; ∂e/∂s_j of a small expression (a CSE temporary) is cheap to form.
    """
    replacements, reduced = se.cse(exprs)
    rename = {sym: se.Symbol(f"{prefix}v{k}") for k, (sym, _) in enumerate(replacements)}
    values = list(se.DenseMatrix([e for _, e in replacements] + list(reduced)).xreplace(rename)) \
        if replacements else list(reduced)
    tangent: dict[se.Basic, Tangents] = dict(seeds)
    assigns: list[tuple[se.Symbol, Expr]] = []

    def tangents_of(e: Expr) -> Tangents:
        acc: dict[int, Expr] = {}
        for s in sorted(e.free_symbols & tangent.keys(), key=lambda x: x.name):
            partial = e.diff(s)
            for d, ts in tangent[s].items():
                acc[d] = acc.get(d, se.Integer(0)) + partial * ts
        return {d: v for d, v in sorted(acc.items()) if v != 0}

    for k, (sym, _) in enumerate(replacements):
        name, e = rename[sym], values[k]
        assigns.append((name, e))
        out: Tangents = {}
        for d, v in tangents_of(e).items():
            if v.is_Number or isinstance(v, se.Symbol):
                out[d] = v
            else:
                t = se.Symbol(f"{prefix}d{d}_{k}")
                assigns.append((t, v))
                out[d] = t
        tangent[name] = out
    return assigns, [tangents_of(e) for e in values[len(replacements):]]


def _viscous(chain: Chain) -> list[Expr]:
    """b_k [N·m·s/rad]: ∂(friction_k)/∂q̇_k; the Coulomb part's derivative is 0 (see the module doc)."""
    return [chain.value(j.drive.viscous, f"viscous{k + 1}", "N·m·s/rad") if j.drive.viscous else se.Integer(0)
            for k, j in enumerate(chain.model.joints)]


def _tau_jacobians(chain: Chain, qd: list[se.Symbol], qdd: list[Expr], prefix: str
                   ) -> tuple[list[list[Expr]], list[list[Expr]]]:
    """(∂τ/∂q, ∂τ/∂q̇) of τ = RNEA(q, q̇, q̈) + armature q̈ + friction(q̇), n×n nested lists, in the inputs."""
    from .dynamics import Dynamics

    n = chain.model.dof
    tau = list(Dynamics(chain).rnea(qd, qdd))
    assigns, tangents = forward_mode(tau, trig_seeds(chain, qd), prefix)
    zero = se.Integer(0)
    viscous = _viscous(chain)
    flat_d = inline(assigns, [tangents[i].get(d, zero) for i in range(n) for d in range(2 * n)])
    dq = [[flat_d[i * 2 * n + k] for k in range(n)] for i in range(n)]
    dqd = [[flat_d[i * 2 * n + n + k] + (viscous[i] if i == k else zero) for k in range(n)] for i in range(n)]
    return dq, dqd


def derivative_functions(chain: Chain, dynamics: bool = True) -> list[FunctionSpec]:
    """``tool_pose_derivative``; with ``dynamics``, ``inverse_dynamics_derivatives`` and
    ``forward_dynamics_derivatives``, compiled on the first call of either into their own extension
    (``<module>_derivatives``): they are the largest units after the Christoffel symbols."""
    specs = [_tool_pose_derivative(chain)]
    if dynamics:
        specs += [_inverse_dynamics_derivatives(chain), _forward_dynamics_derivatives(chain)]
    return specs


def _state_args(chain: Chain) -> tuple[Arg, Arg, Arg, Arg, str]:
    from .dynamics import StateSymbols

    model = chain.model
    n = model.dof
    st = StateSymbols.of(n)
    effort = "N·m" if all(j.type == "revolute" for j in model.joints) else "N·m or N"
    return (Arg("qd", (n,), joint_unit(model, "/s"), "joint velocities", tuple(st.qd)),
            Arg("qdd", (n,), joint_unit(model, "/s²"), "joint accelerations", tuple(st.qdd)),
            Arg("tau", (n,), effort, "joint torques/forces", tuple(st.tau)),
            q_arg(model, chain.q), effort)


def _inverse_dynamics_derivatives(chain: Chain) -> FunctionSpec:
    n = chain.model.dof
    qd_in, qdd_in, _, q_in, effort = _state_args(chain)
    dq, dqd = _tau_jacobians(chain, list(qd_in.values), list(qdd_in.values), "id_")
    return FunctionSpec(
        "inverse_dynamics_derivatives",
        "Partial derivatives of inverse_dynamics tau(q, qd, qdd): dtau/dq and dtau/dqd (dtau/dqdd is "
        "mass_matrix D); Coulomb friction's derivative is taken as 0, at qd = 0 too.",
        (q_in, qd_in, qdd_in),
        (Arg("dtau_dq", (n, n), f"{effort} per joint unit", "dtau_dq[i, k] = d tau_i / d q_k",
             tuple(dq[i][k] for i in range(n) for k in range(n))),
         Arg("dtau_dqd", (n, n), f"{effort} per joint unit/s", "dtau_dqd[i, k] = d tau_i / d qd_k (viscous b on "
             "the diagonal)", tuple(dqd[i][k] for i in range(n) for k in range(n)))),
        tuple(chain.trig), on_first_call="derivatives")


def _forward_dynamics_derivatives(chain: Chain) -> FunctionSpec:
    from .dynamics import Dynamics

    model = chain.model
    n = model.dof
    qd_in, qdd_in, tau_in, q_in, effort = _state_args(chain)
    dyn = Dynamics(chain)
    qd = list(qd_in.values)
    D = dyn.mass_matrix_newton_euler()
    h = dyn.rnea(qd, None) + dyn.friction(qd)
    ldl = UnrolledLDL(model, D)
    prelude = ldl.prelude
    rhs = []
    for k in range(n):
        s = se.Symbol(f"r{k}")
        prelude.append((s, tau_in.values[k] - h[k]))
        rhs.append(s)
    qdd = ldl.solve(rhs, "ldl_u", "ldl_x")  # q̈ = FD(q, q̇, τ), as forward_dynamics
    factor = list(ldl.steps)
    ldl.steps.clear()
    dq, dqd = _tau_jacobians(chain, qd, qdd, "fd_")
    assigns: list[tuple[se.Symbol, Expr]] = []
    # The columns of ∂τ/∂x as symbols, so that the solves below read them once each.
    columns: list[list[Expr]] = []
    for tag, jac in (("q", dq), ("qd", dqd)):
        for k in range(n):
            col = []
            for i in range(n):
                v = jac[i][k]
                if v.is_Number or isinstance(v, se.Symbol):
                    col.append(-v)
                else:
                    s = se.Symbol(f"g{tag}{i}_{k}")
                    assigns.append((s, -v))
                    col.append(s)
            columns.append(col)
    zero, one = se.Integer(0), se.Integer(1)
    sol = [ldl.solve(col, f"su{c}_", f"sx{c}_") for c, col in enumerate(columns)]
    inv = [ldl.solve([one if i == k else zero for i in range(n)], f"iu{k}_", f"ix{k}_") for k in range(n)]

    def rows(cols: list[list[Expr]]) -> tuple[Expr, ...]:
        return tuple(cols[k][i] for i in range(n) for k in range(n))

    unit = qdd_in.unit
    return FunctionSpec(
        "forward_dynamics_derivatives",
        "Partial derivatives of forward_dynamics qdd(q, qd, tau): dqdd/dq = -D^-1 dtau/dq, dqdd/dqd = "
        "-D^-1 dtau/dqd (at qdd = forward_dynamics), dqdd/dtau = D^-1; Coulomb friction's derivative taken as 0.",
        (q_in, qd_in, tau_in),
        (Arg("dqdd_dq", (n, n), f"{unit} per joint unit", "dqdd_dq[i, k] = d qdd_i / d q_k", rows(sol[:n])),
         Arg("dqdd_dqd", (n, n), f"{unit} per joint unit/s", "dqdd_dqd[i, k] = d qdd_i / d qd_k", rows(sol[n:])),
         Arg("dqdd_dtau", (n, n), f"{unit} per {effort}", "D^-1 (symmetric)", rows(inv))),
        tuple(chain.trig),
        (Block(tuple(prelude)), Block(tuple(factor), cse=False), Block(tuple(assigns)),
         Block(tuple(ldl.steps), cse=False)),
        on_first_call="derivatives", schedule=True)


def _tool_pose_derivative(chain: Chain) -> FunctionSpec:
    """∂base_T_tool/∂q_k in closed form: revolute k turns the tool about z_k through o_k, so
    ∂R/∂q_k = [z_k]× R and ∂p/∂q_k = z_k × (p − o_k); prismatic k moves it along z_k (∂R = 0, ∂p = z_k)."""
    model = chain.model
    n = model.dof
    T = chain.base_T_tool
    R = rotation(T)
    p = Matrix([T[0, 3], T[1, 3], T[2, 3]])
    zero = se.Integer(0)
    out: list[Matrix] = []
    for (z, o), joint in zip(chain.joint_axes(), model.joints, strict=True):
        rows = [[zero] * 4 for _ in range(4)]
        if joint.type == "revolute":
            dp = cross(z, p - o)
            for c in range(3):
                col = cross(z, Matrix([R[0, c], R[1, c], R[2, c]]))
                for r in range(3):
                    rows[r][c] = col[r]
        else:
            dp = z
        for r in range(3):
            rows[r][3] = dp[r]
        out.append(Matrix(rows))
    return FunctionSpec(
        "tool_pose_derivative",
        "Partial derivatives of tool_pose: dT_dq[k] = d base_T_tool / d q_k (4x4, last row 0); its translation "
        "column is jacobian's column k rows 0-2, its rotation [w_k]x R with w_k jacobian's rows 3-5.",
        (q_arg(model, chain.q),),
        (Arg("base_dT_tool_dq", (n, 4, 4), f"{joint_unit(model)}^-1 times m (translation column) or 1 (rotation)",
             "base_dT_tool_dq[k] = d base_T_tool / d q_k", flat(out)),),
        tuple(chain.trig))


def inline(assigns: list[tuple[se.Symbol, Expr]], exprs: list[Expr]) -> list[Expr]:
    """``exprs`` with the chained ``assigns`` substituted: expressions of the inputs only. Subtrees stay
    shared in memory, so this is linear in the program; the lowering's CSE names them again."""
    env: dict[se.Basic, Expr] = {}

    def sub(e: Expr) -> Expr:
        local = {s: env[s] for s in e.free_symbols if s in env}
        return e.xreplace(local) if local else e

    for sym, e in assigns:
        env[sym] = sub(e)
    return [sub(e) for e in exprs]
