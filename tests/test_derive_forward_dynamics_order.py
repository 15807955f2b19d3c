"""forward_dynamics' tip-to-base L'ΔL and the critical-path ordering of its straight-line code.

Accuracy against Pinocchio's aba is tests/test_derive_dynamics_pinocchio.py; here the structure
that makes it fast (bench/README.md, Simulation): the divisions start before the mass matrix is
complete, constant pivots fold, and the ordering is a deterministic, valid topological order.
"""

from __future__ import annotations

import numpy as np
import pytest
import symengine as se
from armgen.derive.functions import dynamics_functions
from armgen.derive.kinematics import Chain
from armgen.derive.lower import critical_path_order, lower
from armgen.derive.model import load_model
from armgen.derive.pipeline import resolve_model


@pytest.fixture(scope="module")
def welding7_fd():
    chain = Chain(load_model(resolve_model("welding7")))
    spec = next(s for s in dynamics_functions(chain, christoffel=False) if s.name == "forward_dynamics")
    return spec, lower(spec)


def test_divisions_interleave_with_the_mass_matrix(welding7_fd) -> None:
    """Base-to-tip LDLᵀ written after the prelude put every division after the last D entry."""
    _, low = welding7_fd
    names = [name for name, _ in low.assigns]
    divisions = [k for k, n in enumerate(names) if n.startswith("ldl_dinv")]
    last_d = max(k for k, n in enumerate(names) if n.startswith("D") and "_" in n)
    assert divisions and divisions[0] < last_d, (divisions[:3], last_d)
    assert len(divisions) == 6  # welding7's D_77 is a constant: its reciprocal folds, 6 divisions left


def test_constant_tip_pivot_folds(welding7_fd) -> None:
    _, low = welding7_fd
    names = {name for name, _ in low.assigns}
    assert "ldl_dinv6" not in names and "D6_6" not in names
    assert "ldl_dinv5" in names and "ldl_dinv0" in names


def test_order_is_a_deterministic_topological_permutation(welding7_fd) -> None:
    spec, low = welding7_fd
    body = [(se.Symbol(n), e) for n, e in low.assigns]
    shuffled_twice = critical_path_order(body)
    assert shuffled_twice == critical_path_order(body)
    assert sorted(str(s) for s, _ in shuffled_twice) == sorted(str(s) for s, _ in body)
    seen = {se.Symbol(name) for name, _, _ in low.loads} | {se.Symbol(t.symbol.name) for t in spec.trig}
    for sym, expr in shuffled_twice:
        assert expr.free_symbols <= seen, sym
        seen.add(sym)
    assert lower(spec).assigns == low.assigns  # the same code on every derive


def test_chain_of_divisions_runs_first() -> None:
    """A division chain fed by one input goes ahead of independent adds written before it."""
    x, y = se.symbols("x y")
    adds = [(se.Symbol(f"a{k}"), y + k) for k in range(5)]
    d1, d2 = se.symbols("d1 d2")
    body = [*adds, (d1, 1 / x), (d2, 1 / (d1 + 1))]
    order = [str(s) for s, _ in critical_path_order(body)]
    assert order[:2] == ["d1", "d2"]


def test_solves_the_mass_matrix(welding7_fd) -> None:
    from armgen.runtime import load

    robot = load("welding7")
    rng = np.random.default_rng(3)
    for _ in range(20):
        q, qd, tau = rng.uniform(-2, 2, (3, 7))
        rhs = tau - robot.nonlinear_effects(q, qd) - (robot.inverse_dynamics(q, qd, np.zeros(7))
                                                      - robot.nonlinear_effects(q, qd))
        expected = np.linalg.solve(robot.mass_matrix(q), rhs)
        cond = np.linalg.cond(robot.mass_matrix(q))
        got = robot.forward_dynamics(q, qd, tau)
        assert np.max(np.abs(got - expected)) <= 1e-15 * cond * max(1.0, float(np.max(np.abs(expected))))
