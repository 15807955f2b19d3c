"""Many rollouts per call (``sim.simulate_batch``): each rollout equals the same rollout run alone by
``sim.simulate`` (to the model calls' rounding: within 1e-12, relative and absolute), whatever its place in
the batch, its configuration, parameters, reference or fate."""

from __future__ import annotations

from pathlib import Path

import armgen.runtime as rt
import numpy as np
import pytest
from armgen.runtime import sim

CONTROLS = Path(sim.__file__).parent / "controls" / "welding7.toml"
HOME = np.radians([0.0, -30.0, 60.0, -30.0, 45.0, 30.0, 0.0])
LOGS = ("q", "qd", "q_est", "qd_est", "q_meas", "tau")


@pytest.fixture(scope="module")
def robot(welding7) -> rt.Robot:
    return welding7["c"]


def _reference(robot: rt.Robot, duration: float = 0.2, rate: float = 5000.0, seed: int = 0):
    _, q, qd, qdd = sim.smooth_reference(robot, duration, rate, HOME, seed=seed)
    return q, qd, qdd


def _assert_same(batch: list[sim.SimResult], alone: list[sim.SimResult], atol: float = 1e-12) -> None:
    assert len(batch) == len(alone)
    for k, (a, b) in enumerate(zip(batch, alone, strict=True)):
        assert (a.status, a.failed_at, a.failed_joint) == (b.status, b.failed_at, b.failed_joint), k
        assert a.limits_hit == b.limits_hit, k
        for name in (*LOGS, "t", "q_ref"):
            np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=atol, atol=atol,
                                       err_msg=f"rollout {k}: {name}")


def test_each_rollout_equals_its_run_alone(robot) -> None:
    """11 rollouts (a full group and a partial one) differing in seed, noise, gains and current loop."""
    base = sim.load_control(CONTROLS)
    configs = [base.with_(seed=k, encoder_std=3e-6 * (1 + k % 3), bandwidth=4.0 + k, torque_bandwidth=500.0 * k,
                          disturbance_std=0.5 * (k % 2)) for k in range(11)]
    refs = _reference(robot)
    _assert_same(sim.simulate_batch(robot, configs, *refs), [sim.simulate(robot, c, *refs) for c in configs])


@pytest.mark.parametrize("controller, kalman", [("pid", "driven"), ("pid", "none"), ("report", "driven"),
                                                ("computed-torque", "constant-velocity"), ("free", "ideal")])
def test_every_controller_and_filter(robot, controller: str, kalman: str) -> None:
    base = sim.load_control(CONTROLS).with_(controller=controller, kalman=kalman, control_rate=1000.0,
                                            physics_rate=5000.0)
    configs = [base.with_(seed=k) for k in range(3)]
    refs = _reference(robot, rate=1000.0)
    _assert_same(sim.simulate_batch(robot, configs, *refs, raise_on_failure=False),
                 [sim.simulate(robot, c, *refs, raise_on_failure=False) for c in configs])


def test_per_rollout_references_starts_and_a_failing_rollout(robot) -> None:
    """Rollout 1 saturates, rollout 2 leaves its limits (an unsaturated command of a huge gain): both as alone,
    and the others are not disturbed; a rollout that diverges likewise."""
    base = sim.load_control(CONTROLS)
    refs = [np.stack(a) for a in zip(*(_reference(robot, seed=s) for s in range(4)), strict=True)]
    wild = {"saturate": False, "kp": (1e15,) * 7, "kd": (0.0,) * 7}
    configs = [base, base.with_(bandwidth=60.0), base.with_(**wild), base.with_(seed=3)]
    q0 = refs[0][:, 0] + 1e-3
    batch = sim.simulate_batch(robot, configs, *refs, q0=q0)
    alone = [sim.simulate(robot, c, *(r[k] for r in refs), q0=q0[k], raise_on_failure=False)
             for k, c in enumerate(configs)]
    _assert_same(batch, alone)
    assert [r.status for r in batch] == ["ok", "saturated", "limit", "ok"]
    with pytest.raises(sim.SimulationError, match="simulation stopped at t = "):
        sim.simulate_batch(robot, configs, *refs, q0=q0, raise_on_failure=True)
    unlimited = [c.with_(check_limits=False) for c in configs[1:3]]
    batch = sim.simulate_batch(robot, unlimited, *(r[0] for r in refs))
    _assert_same(batch, [sim.simulate(robot, c, *(r[0] for r in refs), raise_on_failure=False) for c in unlimited])
    assert [r.status for r in batch] == ["saturated", "diverged"] and batch[1].failed_at == pytest.approx(4e-4)


def test_parametric_rollouts_each_at_its_parameters() -> None:
    parametric = rt.load("welding7_parametric")
    rng = np.random.default_rng(7)
    p = parametric.nominal_parameters * rng.uniform(0.9, 1.1, (3, len(parametric.parameters)))
    p[:, parametric.parameters.index("link7_mass")] = [2.0, 4.0, 6.0]  # the payload
    config = sim.load_control(CONTROLS)
    refs = _reference(parametric.at(p[0]))
    batch = sim.simulate_batch(parametric, config, *refs, p=p)
    _assert_same(batch, [sim.simulate(parametric.at(row), config, *refs) for row in p])
    assert np.max(np.abs(batch[0].tau - batch[2].tau)) > 1.0  # each lane saw its own p
    bound = parametric.at(p[1])
    _assert_same(sim.simulate_batch(bound, [config] * 2, *refs), [sim.simulate(bound, config, *refs)] * 2)


def test_batch_inputs_are_checked(robot) -> None:
    base = sim.load_control(CONTROLS)
    refs = _reference(robot)
    with pytest.raises(ValueError, match=r"rollout 1 has controller = 'pid', rollout 0 'computed-torque'"):
        sim.simulate_batch(robot, [base, base.with_(controller="pid")], *refs)
    with pytest.raises(ValueError, match=r"the rollouts' counts differ: configs 2, q0 3"):
        sim.simulate_batch(robot, [base, base], *refs, q0=np.tile(HOME, (3, 1)))
    with pytest.raises(ValueError, match=r"p given, but welding7 is not a parametric build"):
        sim.simulate_batch(robot, base, *refs, p=np.zeros(30))
    with pytest.raises(ValueError, match=r"welding7_parametric is a parametric build; give p"):
        sim.simulate_batch(rt.load("welding7_parametric"), base, *refs)


def test_log_rate_keeps_every_nth_row_and_the_step_a_run_stops_at(robot) -> None:
    """``log_rate``: the rows of every N-th control step, the same numbers as the full log's; a stopped run also
    keeps the step it stopped at; limits are still counted at every control step."""
    base = sim.load_control(CONTROLS).with_(bandwidth=60.0)  # saturates
    refs = _reference(robot)
    full, every5 = sim.simulate(robot, base, *refs), sim.simulate(robot, base.with_(log_rate=1000.0), *refs)
    assert every5.q.shape == (200, 7) and every5.t[1] == pytest.approx(1e-3)
    for name in (*LOGS, "t", "q_ref", "qdd_ref"):
        np.testing.assert_array_equal(getattr(every5, name), getattr(full, name)[::5], err_msg=name)
    assert every5.limits_hit == full.limits_hit and every5.status == full.status == "saturated"
    wild = base.with_(saturate=False, check_limits=False, kp=(1e15,) * 7, kd=(0.0,) * 7, log_rate=1000.0)
    stopped = sim.simulate(robot, wild, *refs, raise_on_failure=False)
    assert stopped.status == "diverged" and stopped.failed_at == pytest.approx(4e-4)
    np.testing.assert_allclose(stopped.t, [0.0, 4e-4])
    whole = sim.simulate(robot, wild.with_(log_rate=None), *refs, raise_on_failure=False)
    np.testing.assert_array_equal(stopped.q, whole.q[[0, 2]])
    calm = base.with_(log_rate=1000.0, check_limits=False)
    _assert_same(sim.simulate_batch(robot, [wild, calm], *refs), [stopped, sim.simulate(robot, calm, *refs)])
    with pytest.raises(sim.ControlError, match=r"log_rate: expected control_rate \(5000.0 Hz\) divided by a whole"):
        sim.simulate(robot, base.with_(log_rate=3000.0), *refs)
