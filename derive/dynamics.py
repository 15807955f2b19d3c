"""Symbolic dynamics: D(q) q̈ + C(q, q̇) q̇ + g(q) + friction = τ.

Two independent routes, cross-checked in the tests:

* Euler–Lagrange, as the seed report does it: link inertia tensors rotated to
  the base frame, centre-of-mass Jacobians,
  ``D = Σ m_i Jv_iᵀ Jv_i + Jω_iᵀ R_i I_i R_iᵀ Jω_i``, ``P = -Σ m_i gᵀ p_ci``,
  ``g = ∂P/∂q``, Christoffel symbols
  ``c_ijk = ½ (∂d_kj/∂q_i + ∂d_ki/∂q_j − ∂d_ij/∂q_k)`` and
  ``C_kj = Σ_i c_ijk q̇_i``.
* Recursive Newton–Euler in link frames (Luh–Walker–Paul), which is far
  cheaper for τ(q, q̇, q̈) and C q̇ + g once CSE has run over it.

Derivatives never touch ``sin``/``cos``: expressions are polynomials in the
trig symbols of ``Chain`` and differentiate through ``Chain.diff``.
"""

from __future__ import annotations

from dataclasses import dataclass

import symengine as se

from .kinematics import Chain, Matrix, constant, cross, pose_matrix, rotation, translation, trig

Expr = se.Basic


def vec(values: list[Expr] | tuple[float, ...]) -> Matrix:
    return Matrix([constant(v) if isinstance(v, (int, float)) else v for v in values])


def mat3(values: tuple[tuple[float, ...], ...]) -> Matrix:
    return Matrix([[constant(v) for v in row] for row in values])


def transpose(m: Matrix) -> Matrix:
    return m.T


def dot(a: Matrix, b: Matrix) -> Expr:
    return sum((a[k] * b[k] for k in range(a.rows)), se.Integer(0))


@dataclass(frozen=True)
class StateSymbols:
    """Joint rates q̇ [rad/s or m/s], accelerations q̈, torques τ [N·m or N]."""

    qd: list[se.Symbol]
    qdd: list[se.Symbol]
    tau: list[se.Symbol]

    @classmethod
    def of(cls, n: int) -> StateSymbols:
        return cls([se.Symbol(f"qd{i + 1}") for i in range(n)], [se.Symbol(f"qdd{i + 1}") for i in range(n)],
                   [se.Symbol(f"tau{i + 1}") for i in range(n)])


class Dynamics:
    """Dynamics of one chain; quantities are computed on first use and kept."""

    def __init__(self, chain: Chain) -> None:
        self.chain = chain
        self.model = chain.model
        self.n = chain.model.dof
        self.state = StateSymbols.of(self.n)
        self._mass_matrix: Matrix | None = None
        self._christoffel: list[list[list[Expr]]] | None = None
        self._links: list[tuple[int, Expr, list[Matrix], list[Matrix], Matrix]] | None = None

    # -- Euler–Lagrange ---------------------------------------------------------

    def com_positions(self) -> list[Matrix]:
        """Centre of mass of each link in the base frame [m]."""
        out = []
        for i in range(self.n):
            frame = self.chain.frames[i + 1]
            _, com, _ = self.chain.inertial(i)
            out.append(rotation(frame) * com + translation(frame))
        return out

    def _link_terms(self) -> list[tuple[int, Expr, list[Matrix], list[Matrix], Matrix]]:
        """Per link with mass: (index l, m, Jv columns, Jω columns, R I Rᵀ), base frame.

        Column a of link l's centre-of-mass Jacobians, for a ≤ l (columns
        beyond l are zero).
        """
        if self._links is not None:
            return self._links
        coms = self.com_positions()
        links = []
        for li, joint in enumerate(self.model.joints):
            link = joint.link
            if link.mass == 0 and all(v == 0 for row in link.inertia for v in row):
                continue
            jac = self.chain.jacobian(coms[li], upto=li + 1)
            jv = [vec([jac[r, a] for r in range(3)]) for a in range(li + 1)]
            jw = [vec([jac[r + 3, a] for r in range(3)]) for a in range(li + 1)]
            rot = rotation(self.chain.frames[li + 1])
            mass, _, inertia_local = self.chain.inertial(li)
            inertia = rot * inertia_local * transpose(rot)  # R_l I_l R_lᵀ, base axes
            links.append((li, mass, jv, jw, inertia))
        self._links = links
        return links

    def mass_matrix(self) -> Matrix:
        """D(q), n×n [kg·m² / kg], symmetric positive definite; includes reflected rotor inertia."""
        if self._mass_matrix is not None:
            return self._mass_matrix
        n = self.n
        entries = [[se.Integer(0)] * n for _ in range(n)]
        for li, m, jv, jw, inertia in self._link_terms():
            for a in range(li + 1):
                for b in range(a, li + 1):
                    entries[a][b] = entries[a][b] + m * dot(jv[a], jv[b]) + dot(jw[a], inertia * jw[b])
        for k, joint in enumerate(self.model.joints):
            entries[k][k] = entries[k][k] + self.chain.value(joint.drive.reflected_inertia, f"armature{k + 1}",
                                                             "kg·m²" if joint.type == "revolute" else "kg")
        for a in range(n):
            for b in range(a):
                entries[a][b] = entries[b][a]
        self._mass_matrix = Matrix(entries)
        return self._mass_matrix

    def mass_matrix_newton_euler(self) -> Matrix:
        """D(q) by the Newton–Euler route: column j is RNEA(q, 0, e_j) without gravity.

        With q̈ = e_j (exact 0s and a 1), the recursion folds to just what
        column j needs; the lower triangle (torque on a distal joint from a
        proximal unit acceleration) is mirrored. Cheaper than the Jacobian
        formula after CSE, and it stays so for long chains (welding7: 416 ops
        against 872; a random 8-joint chain: 1,560 against 4,818 for ∂τ/∂q̈ of
        the symbolic RNEA). The tests check it against the Euler–Lagrange D.
        """
        n = self.n
        zero, one = se.Integer(0), se.Integer(1)
        entries = [[zero] * n for _ in range(n)]
        for j in range(n):
            column = self.rnea(None, [one if k == j else zero for k in range(n)], gravity=False)
            for i in range(j, n):
                entries[i][j] = entries[j][i] = column[i]
        for k, joint in enumerate(self.model.joints):
            entries[k][k] = entries[k][k] + self.chain.value(joint.drive.reflected_inertia, f"armature{k + 1}",
                                                             "kg·m²" if joint.type == "revolute" else "kg")
        return Matrix(entries)

    def mass_matrix_derivatives(self) -> dict[tuple[int, int, int], Expr]:
        """∂d_ab/∂q_k for a ≤ b, from closed-form Jacobian derivatives.

        Differentiating the assembled D would repeat the chain in every
        entry; instead, with z_k the joint axes (base frame):
        ∂Jv_a/∂q_k = z_k × Jv_a (revolute k ≤ a), z_a × Jv_k (revolute a < k),
        ∂z_a/∂q_k = z_k × z_a (revolute k < a), ∂(R I Rᵀ)/∂q_k = [z_k]× RIRᵀ − RIRᵀ [z_k]×.
        """
        n = self.n
        joints = self.model.joints
        axes = [z for z, _ in self.chain.joint_axes()]
        zero = se.Integer(0)
        revolute = [j.type == "revolute" for j in joints]
        out: dict[tuple[int, int, int], Expr] = {(a, b, k): zero for a in range(n) for b in range(a, n)
                                                 for k in range(n)}
        null = vec((0.0, 0.0, 0.0))
        for li, m, jv, jw, inertia in self._link_terms():
            def d_jv(a: int, k: int, li: int = li, jv: list[Matrix] = jv) -> Matrix:
                if k <= a:
                    return cross(axes[k], jv[a]) if revolute[k] else null
                if k <= li and revolute[a]:
                    return cross(axes[a], jv[k])
                return null

            def d_jw(a: int, k: int, jw: list[Matrix] = jw) -> Matrix:
                return cross(axes[k], jw[a]) if (revolute[a] and revolute[k] and k < a) else null

            for k in range(n):
                if k <= li and revolute[k]:
                    zk = axes[k]
                    skew = Matrix([[0, -zk[2], zk[1]], [zk[2], 0, -zk[0]], [-zk[1], zk[0], 0]])
                    d_inertia = skew * inertia - inertia * skew
                else:
                    d_inertia = None
                djv = [d_jv(a, k) for a in range(li + 1)]
                djw = [d_jw(a, k) for a in range(li + 1)]
                for a in range(li + 1):
                    for b in range(a, li + 1):
                        term = m * (dot(djv[a], jv[b]) + dot(jv[a], djv[b]))
                        term = term + dot(djw[a], inertia * jw[b]) + dot(jw[a], inertia * djw[b])
                        if d_inertia is not None:
                            term = term + dot(jw[a], d_inertia * jw[b])
                        out[a, b, k] = out[a, b, k] + term
        return out

    def potential_energy(self) -> Expr:
        """P(q) = -Σ m_i gᵀ p_ci [J], zero at the base-frame origin."""
        g = vec(self.model.gravity)
        total = se.Integer(0)
        for i, (joint, p) in enumerate(zip(self.model.joints, self.com_positions(), strict=True)):
            if joint.link.mass:
                total = total - self.chain.inertial(i)[0] * dot(g, p)
        return total

    def gravity_vector(self) -> Matrix:
        """g(q) = ∂P/∂q, shape (n, 1) [N·m or N]."""
        p = self.potential_energy()
        return Matrix([self.chain.diff(p, k) for k in range(self.n)])

    def christoffel(self) -> list[list[list[Expr]]]:
        """c[i][j][k] = ½ (∂d_kj/∂q_i + ∂d_ki/∂q_j − ∂d_ij/∂q_k); symmetric in i, j."""
        if self._christoffel is not None:
            return self._christoffel
        n = self.n
        dd = self.mass_matrix_derivatives()

        def dd_(a: int, b: int, k: int) -> Expr:
            return dd[min(a, b), max(a, b), k]

        half = se.Rational(1, 2)
        c = [[[se.Integer(0)] * n for _ in range(n)] for _ in range(n)]
        for i in range(n):
            for j in range(i, n):
                for k in range(n):
                    value = half * (dd_(k, j, i) + dd_(k, i, j) - dd_(i, j, k))
                    c[i][j][k] = value
                    c[j][i][k] = value
        self._christoffel = c
        return c

    def coriolis_matrix(self) -> Matrix:
        """C(q, q̇) with C_kj = Σ_i c_ijk q̇_i, n×n [N·m·s/rad]; Ḋ − 2C is skew-symmetric."""
        c = self.christoffel()
        qd = self.state.qd
        n = self.n
        return Matrix([[sum((c[i][j][k] * qd[i] for i in range(n)), se.Integer(0)) for j in range(n)]
                       for k in range(n)])

    # -- Friction -----------------------------------------------------------------

    def friction(self, qd: list[Expr]) -> Matrix:
        """Joint friction torques: viscous b q̇ + Coulomb f_c sign(q̇) [N·m or N]."""
        out = []
        for i, (joint, v) in enumerate(zip(self.model.joints, qd, strict=True)):
            term = se.Integer(0)
            if joint.drive.viscous:
                term = term + self.chain.value(joint.drive.viscous, f"viscous{i + 1}", "N·m·s/rad") * v
            drive = joint.drive
            if drive.asymmetric_coulomb:
                # c+ for v > 0, -c- for v < 0, 0 at rest: the mean times sign(v) plus half the difference
                # times sign(v)² (1 when moving).
                pos = self.chain.value(drive.coulomb, f"coulomb{i + 1}", "N·m")
                neg = self.chain.value(drive.coulomb_negative, f"coulomb_negative{i + 1}", "N·m")
                term = term + (pos + neg) / 2 * se.sign(v) + (pos - neg) / 2 * se.sign(v) ** 2
            elif drive.coulomb:
                term = term + self.chain.value(drive.coulomb, f"coulomb{i + 1}", "N·m") * se.sign(v)
            out.append(term)
        return Matrix(out)

    # -- Recursive Newton–Euler ---------------------------------------------------

    def link_motion(self, qd: list[Expr] | None, qdd: list[Expr] | None, gravity: bool = True
                    ) -> tuple[list[tuple[Matrix, Matrix, Matrix]], list[Matrix], list[Matrix], bool]:
        """The forward pass of ``rnea``: per link (ω, ω̇, v̇ of the frame origin), in link-frame axes, with gravity
        as a base acceleration -g; and (rotations of ``local``, p* of the recursion, standard-DH form?).

        ``qd``/``qdd`` None means zero. Link-frame recursion: standard DH after
        Luh, Walker and Paul (joint i on z of frame i-1), modified DH after
        Craig (joint i on z of frame i). ``identification.regressor`` shares it.
        """
        n = self.n
        zero = se.Integer(0)
        qd = qd if qd is not None else [zero] * n
        qdd = qdd if qdd is not None else [zero] * n
        z_axis = vec((0.0, 0.0, 1.0))
        base_R = rotation(pose_matrix(self.model.base))
        g = vec(self.model.gravity) if gravity else vec((0.0, 0.0, 0.0))
        w = vec((0.0, 0.0, 0.0))
        wd = vec((0.0, 0.0, 0.0))
        vd = transpose(base_R) * (-g)  # base acceleration -g stands in for gravity
        # Placed joints move at the end of their local transform, about an axis through the frame origin,
        # as modified DH rows do: Craig's recursion with that axis for z (validate keeps them out of
        # standard-DH chains).
        standard = self.model.convention == "standard" and not any(j.placed for j in self.model.joints)
        motions, rots, pstars = [], [], []
        for i, joint in enumerate(self.model.joints):
            local = self.chain.local[i]
            r = rotation(local)  # frame i axes in frame i-1
            rt = transpose(r)
            revolute = joint.type == "revolute"
            # The joint axis in its frame, pointing the way it moves for increasing q (flipped: reversed).
            z = (self.chain.axis(i) if joint.placed else z_axis) * joint.sign
            if standard:
                ca, sa = trig(joint.alpha)
                d = self.chain.dh_d(i)
                pstar = vec([self.chain.link_a(i), d * sa, d * ca])  # o_{i-1} → o_i in frame i
                if revolute:
                    w_new = rt * (w + z * qd[i])
                    wd_new = rt * (wd + z * qdd[i] + cross(w, z * qd[i]))
                    vd = cross(wd_new, pstar) + cross(w_new, cross(w_new, pstar)) + rt * vd
                else:
                    w_new = rt * w
                    wd_new = rt * wd
                    vd = (rt * (vd + z * qdd[i]) + cross(wd_new, pstar) + 2 * cross(w_new, rt * z * qd[i])
                          + cross(w_new, cross(w_new, pstar)))
                w, wd = w_new, wd_new
            else:
                p = translation(local)  # o_i in frame i-1
                vd = rt * (cross(wd, p) + cross(w, cross(w, p)) + vd)
                w_rot, wd_rot = rt * w, rt * wd
                if revolute:
                    w = w_rot + z * qd[i]
                    wd = wd_rot + cross(w_rot, z * qd[i]) + z * qdd[i]
                else:
                    w, wd = w_rot, wd_rot
                    vd = vd + 2 * cross(w, z * qd[i]) + z * qdd[i]
                pstar = p
            motions.append((w, wd, vd))
            rots.append(r)
            pstars.append(pstar)
        return motions, rots, pstars, standard

    def rnea(self, qd: list[Expr] | None, qdd: list[Expr] | None, gravity: bool = True) -> Matrix:
        """τ = D q̈ + C q̇ + g by recursive Newton–Euler (no friction), shape (n, 1).

        ``qd``/``qdd`` None means zero; the forward pass is ``link_motion``.
        """
        n = self.n
        zero = se.Integer(0)
        z_axis = vec((0.0, 0.0, 1.0))
        motions, rots, pstars, standard = self.link_motion(qd, qdd, gravity)
        forces, moments = [], []
        for i, (w, wd, vd) in enumerate(motions):
            m, com, inertia = self.chain.inertial(i)
            acc = cross(wd, com) + cross(w, cross(w, com)) + vd
            forces.append(acc * m)
            moments.append(inertia * wd + cross(w, inertia * w))
        tau = [zero] * n
        f = vec((0.0, 0.0, 0.0))
        nn = vec((0.0, 0.0, 0.0))
        for i in reversed(range(n)):
            joint = self.model.joints[i]
            z = (self.chain.axis(i) if joint.placed else z_axis) * joint.sign
            _, com, _ = self.chain.inertial(i)
            if standard:
                rn = rots[i + 1] if i + 1 < n else None
                f_child = rn * f if rn is not None else f
                n_child = rn * nn if rn is not None else nn
                nn = n_child + cross(pstars[i], f_child) + cross(pstars[i] + com, forces[i]) + moments[i]
                f = f_child + forces[i]
                axis = transpose(rots[i]) * z  # z_{i-1} in frame i
            else:
                if i + 1 < n:
                    rn = rots[i + 1]
                    f_child = rn * f
                    nn = moments[i] + rn * nn + cross(com, forces[i]) + cross(pstars[i + 1], f_child)
                else:
                    f_child = f
                    nn = moments[i] + cross(com, forces[i])
                f = f_child + forces[i]
                axis = z
            tau[i] = dot(nn, axis) if joint.type == "revolute" else dot(f, axis)
        return Matrix(tau)
