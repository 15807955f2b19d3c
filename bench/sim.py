"""Closed-loop simulation benchmark: armgen's compiled loop against the same loop in Python around Pinocchio.

``python -m bench --only sim`` (part of a plain ``python -m bench`` too).
See bench/README.md, section "Simulation".

The loop: welding7 tracking ``sim.smooth_reference`` from HOME for 10 s with
computed torque (τ = D(q̂)(q̈_ref + K_d ė + K_p e) + C(q̂, q̇̂)q̇̂ + g(q̂)), control
at 5 kHz, RK4 physics at the control rate, seven constant-velocity Kalman
filters on noisy encoder readings (σ = 1e-4 rad), torque saturation at the
effort limits and a joint-limit check every control step: the shipped control
file ``runtime/sim/controls/welding7.toml``.

- **armgen**: ``armgen.runtime.sim.simulate`` — one call into the compiled C
  loop (``generated/welding7/welding7_sim.c``), Python wrapper included.
- **Pinocchio in Python** (``PinocchioLoop``): the same steps written in
  Python/numpy around Pinocchio's Python bindings: ``pin.aba`` in RK4,
  ``pin.rnea`` for computed torque (as the compiled loop's inverse_dynamics), the same
  Kalman equations vectorised over the joints in numpy, the same rates,
  saturation and limit check. The model is ``armgen.testing.references.pinocchio_model``.

Before timing, both run without noise and their trajectories must agree
(max |Δq| ≤ ``AGREEMENT`` rad); the timed runs have the encoder noise on
(each loop draws its own normals). Times are medians over interleaved rounds;
the real-time factor is simulated time ÷ wall time. Then the tracking table:
each controller (report, pid, computed-torque) at 166.67 Hz and 5 kHz.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from armgen.derive.model import load_model
from armgen.runtime import Robot, build, load, sim

from . import ROOT, system
from . import report as bench_report
from .pinocchio_ref import pinocchio_model
from .pybench import wall_time

CONTROL_FILE = ROOT / "runtime" / "sim" / "controls" / "welding7.toml"
DURATION = 10.0  # [s] simulated per run
RATE = 5000.0  # [Hz] control = physics
HOME = np.radians([0.0, -30.0, 60.0, -30.0, 45.0, 30.0, 0.0])
AGREEMENT = 1e-9  # [rad] max |q_armgen − q_pinocchio| over the noise-free run
ROUNDS = 5  # interleaved rounds (each: armgen runs, one Pinocchio-loop run); medians over all runs
ARMGEN_PER_ROUND = 3
TARGET_RTF = 200.0  # issue 5: at least 200× real time
TARGET_RATIO = 20.0  # issue 5: at least 20× faster than the Pinocchio-in-Python loop
CONTROLLERS = ("report", "pid", "computed-torque")


def bench_config(noise: bool = True) -> sim.ControlConfig:
    """The loop the Python-around-Pinocchio copy reproduces (``PinocchioLoop``): computed torque, 5 kHz, RK4 at
    5 kHz, constant-velocity Kalman with process noise 10 (rad/s²)² s, unquantised encoders with σ = 1e-4 rad,
    no torque lag, saturation, limit check; ``noise=False``: encoder σ = 0 (for the agreement run). The shipped
    control file's loop (driven filter, 20-bit encoders, 2 kHz current-loop lag) is timed as well, compiled
    only (``shipped_config``)."""
    config = sim.load_control(CONTROL_FILE).with_(controller="computed-torque", control_rate=RATE, physics_rate=RATE,
                                                  integrator="rk4", kalman="constant-velocity", encoder_std=1e-4,
                                                  encoder_resolution=0.0, kalman_accel_psd=10.0, torque_bandwidth=0.0)
    return config if noise else config.with_(encoder_std=0.0, disturbance_std=0.0)


def shipped_config() -> sim.ControlConfig:
    """The shipped control file's loop at 5 kHz with RK4 at 5 kHz (what `make demo` and `armgen simulate` run)."""
    return sim.load_control(CONTROL_FILE).with_(controller="computed-torque", control_rate=RATE, physics_rate=RATE,
                                                integrator="rk4")


class PinocchioLoop:
    """The compiled loop (``templates/c/sim.c.jinja``) for computed torque + constant-velocity Kalman + RK4,
    written in Python around Pinocchio: the same equations in the same order, vectorised over the joints.

    Args:
        pm: the Pinocchio model (``armgen.testing.references.pinocchio_model``).
        robot: for the joint and effort limits.
        config: rates [Hz], encoder σ [rad], Kalman process noise, saturation, limit check, seed.
        kp, ki, kd: the gains the compiled run used (``SimResult.extra``) [1/s², 1/s³, 1/s].
    """

    def __init__(self, pm: Any, robot: Robot, config: sim.ControlConfig, kp: np.ndarray, ki: np.ndarray,
                 kd: np.ndarray) -> None:
        import pinocchio as pin

        if config.controller != "computed-torque" or config.kalman != "constant-velocity" or \
                config.integrator != "rk4" or config.disturbance_std != 0.0:
            raise ValueError("PinocchioLoop: only computed torque, constant-velocity Kalman, RK4, no disturbance")
        self.pin, self.pm, self.data = pin, pm, pm.createData()
        self.config = config
        self.kp, self.ki, self.kd = (np.asarray(g, dtype=float) for g in (kp, ki, kd))
        self.lower, self.upper = robot.lower, robot.upper
        self.effort = np.array([j.effort for j in robot.joints])
        physics = config.physics_rate or config.control_rate
        self.per_control = round(physics / config.control_rate)
        self.T = self.per_control / physics
        self.h = self.T / self.per_control

    def run(self, q_ref: np.ndarray, qd_ref: np.ndarray, qdd_ref: np.ndarray) -> dict[str, np.ndarray]:
        """Arrays at the control instants, as ``SimResult``: q, qd, q_est, qd_est, q_meas, tau (K, n)."""
        pin, pm, data = self.pin, self.pm, self.data
        c = self.config
        steps, n = q_ref.shape
        T, h, per_control = self.T, self.h, self.per_control
        enc = c.encoder_std
        rng = np.random.default_rng(c.seed)
        log = {k: np.zeros((steps, n)) for k in ("q", "qd", "q_est", "qd_est", "q_meas", "tau")}
        q, qd = q_ref[0].copy(), qd_ref[0].copy()
        est_q, est_v = q.copy(), qd.copy()
        p00, p01, p11 = np.full(n, enc * enc + 1e-12), np.zeros(n), np.ones(n)
        integral = np.zeros(n)
        r = enc * enc + 1e-18
        qa = c.kalman_accel_psd
        kp, ki, kd, effort = self.kp, self.ki, self.kd, self.effort
        for k in range(steps):
            # 1. measure
            y = q + enc * rng.standard_normal(n) if enc > 0.0 else q.copy()
            # 2. Kalman measurement update, H = [1 0]
            s = p00 + r
            k0, k1 = p00 / s, p01 / s
            innovation = y - est_q
            est_q = est_q + k0 * innovation
            est_v = est_v + k1 * innovation
            p00, p01, p11 = (1.0 - k0) * p00, (1.0 - k0) * p01, p11 - k1 * p01
            # 3. computed torque: D a + C qd + g in one Newton-Euler pass, as the compiled loop does
            e = q_ref[k] - est_q
            ed = qd_ref[k] - est_v
            integral += e * T
            accel = qdd_ref[k] + kd * ed + kp * e + ki * integral
            tau = pin.rnea(pm, data, est_q, est_v, accel)
            if c.saturate:
                tau = np.clip(tau, -effort, effort)
            # 4. log
            log["q"][k], log["qd"][k], log["q_est"][k], log["qd_est"][k] = q, qd, est_q, est_v
            log["q_meas"][k], log["tau"][k] = y, tau
            # 5. plant: RK4 on pin.aba under zero-order hold
            for _ in range(per_control):
                k1v = pin.aba(pm, data, q, qd, tau)
                v2 = qd + 0.5 * h * k1v
                k2v = pin.aba(pm, data, q + 0.5 * h * qd, v2, tau)
                v3 = qd + 0.5 * h * k2v
                k3v = pin.aba(pm, data, q + 0.5 * h * v2, v3, tau)
                v4 = qd + h * k3v
                k4v = pin.aba(pm, data, q + h * v3, v4, tau)
                q = q + h / 6.0 * (qd + 2.0 * v2 + 2.0 * v3 + v4)
                qd = qd + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
                if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
                    raise RuntimeError(f"PinocchioLoop: diverged at step {k}")
            if c.check_limits and (np.any(q < self.lower) or np.any(q > self.upper)):
                raise RuntimeError(f"PinocchioLoop: left the limits at step {k}")
            # 6. Kalman time update (constant velocity: no input)
            est_q = est_q + T * est_v
            p00, p01, p11 = (p00 + 2.0 * T * p01 + T * T * p11 + qa * T**3 / 3.0, p01 + T * p11 + qa * T * T / 2.0,
                             p11 + qa * T)
        return log


def _stats(times: list[float]) -> dict[str, Any]:
    a = np.array(times)
    med = float(np.median(a))
    return {"runs": len(times), "median_s": med, "q1_s": float(np.percentile(a, 25)),
            "q3_s": float(np.percentile(a, 75)), "min_s": float(a.min()), "max_s": float(a.max()),
            "real_time_factor": DURATION / med, "us_per_control_step": med / (DURATION * RATE) * 1e6,
            "times_s": times}


def agreement(robot: Robot, pm: Any) -> dict[str, Any]:
    """Both loops without noise over the full 10 s: the largest differences of their trajectories."""
    config = bench_config(noise=False)
    _, q, qd, qdd = sim.smooth_reference(robot, DURATION, RATE, HOME)
    ours = sim.simulate(robot, config, q, qd, qdd)
    theirs = PinocchioLoop(pm, robot, config, ours.extra["kp"], ours.extra["ki"], ours.extra["kd"]).run(q, qd, qdd)
    dev = {f"max_abs_{k}": float(np.max(np.abs(getattr(ours, k) - theirs[k])))
           for k in ("q", "qd", "q_est", "qd_est", "tau")}
    return {**dev, "tolerance_q_rad": AGREEMENT, "ok": dev["max_abs_q"] <= AGREEMENT,
            "max_abs_tracking_error_rad": float(np.max(np.abs(ours.q - ours.q_ref)))}


def timing(robot: Robot, pm: Any, rounds: int, log: Callable[[str], None],
           mj: MujocoRollout | None = None) -> dict[str, Any]:
    """Interleaved rounds: ``ARMGEN_PER_ROUND`` compiled runs (noise on), one compiled run without noise,
    one Pinocchio-loop run (noise on), one MuJoCo rollout replaying the first run's torques (with ``mj``)."""
    config = bench_config(noise=True)
    quiet = bench_config(noise=False)
    _, q, qd, qdd = sim.smooth_reference(robot, DURATION, RATE, HOME)
    first = sim.simulate(robot, config, q, qd, qdd)  # warm-up (and the gains)
    loop = PinocchioLoop(pm, robot, config, first.extra["kp"], first.extra["ki"], first.extra["kd"])
    euler = config.with_(integrator="semi-implicit-euler")
    shipped = shipped_config()
    times: dict[str, list[float]] = {"armgen": [], "armgen_shipped": [], "armgen_no_noise": [], "armgen_euler": [],
                                     "pinocchio_python": []}
    if mj is not None:
        # The torques the loop applied during step k (zero-order hold over the step), from its state at t = 0.
        mj.prepare(first.q, first.qd, first.tau)
        replay = mj.run()
        times["mujoco_rollout"] = []
    for r in range(rounds):
        for _ in range(ARMGEN_PER_ROUND):
            times["armgen"].append(wall_time(lambda: sim.simulate(robot, config, q, qd, qdd)))
        times["armgen_shipped"].append(wall_time(lambda: sim.simulate(robot, shipped, q, qd, qdd)))
        times["armgen_no_noise"].append(wall_time(lambda: sim.simulate(robot, quiet, q, qd, qdd)))
        times["armgen_euler"].append(wall_time(lambda: sim.simulate(robot, euler, q, qd, qdd)))
        times["pinocchio_python"].append(wall_time(lambda: loop.run(q, qd, qdd)))
        if mj is not None:
            times["mujoco_rollout"].append(wall_time(mj.run))
        log(f"  round {r + 1}/{rounds}: armgen {times['armgen'][-1] * 1e3:.1f} ms, Pinocchio loop "
            f"{times['pinocchio_python'][-1]:.2f} s per {DURATION:g} s simulated")
    out: dict[str, Any] = {k: _stats(v) for k, v in times.items()}
    if mj is not None:
        # How far the open-loop segments stray from the closed loop's path: whether both integrate the same arm.
        # Step i's state is armgen's sample i + 1 (the last step has no sample to compare with).
        out["mujoco_replay"] = {"max_abs_dq_rad": float(np.max(np.abs(replay[:-1] - first.q[1:]))),
                                "steps": len(replay), "segment_steps": MJ_SEGMENT}
    out["floor"] = floor()
    ratio = out["pinocchio_python"]["median_s"] / out["armgen"]["median_s"]
    out["ratio_pinocchio_over_armgen"] = ratio
    out["targets"] = {"rtf_at_least_200": out["armgen"]["real_time_factor"] >= TARGET_RTF,
                      "at_least_20x_pinocchio_python": ratio >= TARGET_RATIO}
    return out


MJ_CHECK_STATES = 8  # seeded states at which MuJoCo's M and bias forces must match armgen's
MJ_CHECK_RTOL = 1e-9  # relative to max(1, |armgen|): boundmass/boundinertia add 1e-9 kg, 1e-12 kg·m² to links 5, 6
MJ_SEGMENT = 5000  # steps (1 s) per rollout segment, each restarted on armgen's state
MJ_COMPILER = '<mujoco><compiler boundmass="1e-9" boundinertia="1e-12" discardvisual="true"/></mujoco>'


class MujocoRollout:
    """welding7 in MuJoCo, from armgen's URDF export, and its compiled RK4 rollout (``mujoco.rollout``).

    The model: ``armgen.derive.urdf_export.to_urdf`` with a ``<mujoco><compiler>`` element that bounds the
    massless links 5 and 6 (welding7's wrist; MuJoCo refuses a moving body without mass) to 1e-9 kg and
    1e-12 kg·m², RK4 at the loop's rate, armgen's gravity, contacts and joint limits disabled (armgen's loop
    has neither: it checks limits, it does not enforce them), so no constraint solver runs. ``check`` compares
    its M (mj_fullM) and bias forces (qfrc_bias = C q̇ + g) with armgen's mass_matrix and nonlinear_effects.

    The rollout replays the joint torques armgen's timed loop commanded, one per step, as qfrc_applied
    (control_spec mjSTATE_QFRC_APPLIED) from armgen's initial state: the same arm, integrator, rate and
    torque input, in one C call with no Python per step. What it leaves out is the controller and the
    estimator (one inverse_dynamics, the Kalman filters and the noise per step in armgen's loop), so it is
    the physics alone: a lower bound on what MuJoCo would need for the full loop.
    """

    def __init__(self, robot: Robot) -> None:
        import mujoco
        from armgen.derive.urdf_export import to_urdf

        self.mujoco = mujoco
        model = load_model(ROOT / "robots" / "welding7.toml")
        # The export carries its own <mujoco><compiler> (bounding the massless links); the bench's discards the
        # visuals too, so it replaces that element.
        text = re.sub(r"<mujoco>.*?</mujoco>", MJ_COMPILER, to_urdf(model), count=1, flags=re.S)
        self.m = mujoco.MjModel.from_xml_string(text)
        names = [mujoco.mj_id2name(self.m, mujoco.mjtObj.mjOBJ_JOINT, k) for k in range(self.m.njnt)]
        if names != [j.name for j in model.joints] or self.m.nv != robot.dof:
            raise SystemExit(f"bench sim: MuJoCo's joints {names} are not armgen's {[j.name for j in model.joints]}")
        self.m.opt.timestep = 1.0 / RATE
        self.m.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
        self.m.opt.gravity[:] = model.gravity
        self.m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT) | int(mujoco.mjtDisableBit.mjDSBL_LIMIT)
        self.d = mujoco.MjData(self.m)
        self.robot = robot
        self.spec = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)

    def check(self) -> dict[str, Any]:
        """max relative |M_mj − M_armgen| and |qfrc_bias − nonlinear_effects| over seeded states."""
        mj = self.mujoco
        rng = np.random.default_rng(7)
        n = self.robot.dof
        err_m = err_h = 0.0
        full = np.zeros((n, n))
        for _ in range(MJ_CHECK_STATES):
            q, qd = rng.uniform(-2.0, 2.0, n), rng.uniform(-2.0, 2.0, n)
            self.d.qpos[:], self.d.qvel[:] = q, qd
            mj.mj_forward(self.m, self.d)
            mj.mj_fullM(self.m, self.d, full)
            ours_m, ours_h = self.robot.mass_matrix(q), self.robot.nonlinear_effects(q, qd)
            err_m = max(err_m, float(np.max(np.abs(full - ours_m))) / max(1.0, float(np.max(np.abs(ours_m)))))
            scale_h = max(1.0, float(np.max(np.abs(ours_h))))
            err_h = max(err_h, float(np.max(np.abs(self.d.qfrc_bias - ours_h))) / scale_h)
        return {"states": MJ_CHECK_STATES, "max_rel_mass_matrix": err_m, "max_rel_bias": err_h,
                "tolerance": MJ_CHECK_RTOL, "ok": err_m <= MJ_CHECK_RTOL and err_h <= MJ_CHECK_RTOL}

    def prepare(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> None:
        """Segments of ``MJ_SEGMENT`` steps, each from armgen's state (``q``, ``qd``: K × n at the control
        instants) at its start, under armgen's torques ``tau`` (K × n, ``tau[k]`` held over step k); outputs
        preallocated. Open loop the arm falls away from the path within seconds (MuJoCo then resets a blown-up
        state), so each segment restarts on it: K steps in all, as in armgen's run."""
        mj = self.mujoco
        steps = len(tau)
        if steps % MJ_SEGMENT:
            raise SystemExit(f"bench sim: {steps} steps are not whole segments of {MJ_SEGMENT}")
        starts = range(0, steps, MJ_SEGMENT)
        self.state0 = np.zeros((len(starts), mj.mj_stateSize(self.m, self.spec)))
        for row, k in zip(self.state0, starts, strict=True):
            mj.mj_resetData(self.m, self.d)
            self.d.qpos[:], self.d.qvel[:], self.d.time = q[k], qd[k], k / RATE
            mj.mj_getState(self.m, self.d, row, self.spec)
        self.tau = np.ascontiguousarray(tau.reshape(len(starts), MJ_SEGMENT, tau.shape[1]), dtype=float)
        self.out = np.zeros((len(starts), MJ_SEGMENT, self.state0.shape[1]))

    def run(self) -> np.ndarray:
        """The rollout (one C call, one thread: one MjData); the joint angles after each step (steps × n)."""
        from mujoco import rollout

        spec = int(self.mujoco.mjtState.mjSTATE_QFRC_APPLIED)
        rollout.rollout(self.m, self.d, self.state0, self.tau, control_spec=spec, state=self.out)
        return self.out[:, :, 1:1 + self.m.nq].reshape(-1, self.m.nq)


def floor() -> dict[str, Any] | None:
    """What the dynamics calls alone cost per control step: the C single-call medians of forward_dynamics and
    inverse_dynamics from the functions benchmark's last results (bench/results/dynamics.json, C harness, no
    Python), and 4 FD + 1 ID (RK4 + computed torque); None when that file is missing."""
    path = ROOT / "bench" / "results" / "dynamics.json"
    if not path.exists():
        return None
    data = json.loads(path.read_text())
    ns = {f"{name}_ns": float(data["functions"][name]["c"]["armgen"]["median_ns"])
          for name in ("forward_dynamics", "inverse_dynamics")}
    step = 4 * ns["forward_dynamics_ns"] + ns["inverse_dynamics_ns"]
    return {**ns, "rk4_computed_torque_ns_per_step": step, "real_time_factor_bound": 1e9 / (step * RATE),
            "measured": data["system"]["date"], "source": "bench/results/dynamics.json"}


def alternation(result: sim.SimResult, settle: float = sim.SETTLE) -> list[float]:
    """Per joint, the fraction of control steps after ``settle`` [s] where Δq changes sign (about 1: the angle
    oscillates at the control rate's Nyquist frequency, period 2 steps)."""
    d = np.diff(result.q[result.t >= settle], axis=0)
    return np.mean(np.sign(d[1:]) != np.sign(d[:-1]), axis=0).tolist()


def tracking(robot: Robot, log: Callable[[str], None]) -> dict[str, sim.RateComparison]:
    """Each controller at 166.67 Hz and 5 kHz (physics 5 kHz), the shipped control file's other settings."""
    base = sim.load_control(CONTROL_FILE)
    out = {}
    for controller in CONTROLLERS:
        log(f"  tracking: {controller} at 166.67 Hz and 5 kHz ...")
        out[controller] = sim.compare_rates(robot, base.with_(controller=controller), HOME, duration=DURATION)
    return out


def _ms(x: float) -> str:
    return f"{x * 1e3:,.1f}"


def tables(res: dict[str, Any]) -> list[bench_report.Table]:
    t = res["timing"]
    rows = []
    for key, label in (("armgen", "armgen: sim.simulate (compiled C loop)"),
                       ("armgen_shipped", "armgen, the shipped control file (driven Kalman on 20-bit encoders, "
                                          "2 kHz current-loop lag): what the demo runs"),
                       ("armgen_no_noise", "armgen, encoder noise off"),
                       ("armgen_euler", "armgen, semi-implicit Euler physics (1 forward_dynamics per step)"),
                       ("pinocchio_python", "Python loop around Pinocchio (pin.aba RK4, pin.rnea computed torque)"),
                       ("mujoco_rollout", "MuJoCo compiled RK4 rollout, physics only: armgen's torques replayed "
                                          "(mujoco.rollout, qfrc_applied)")):
        if key not in t:
            continue
        s = t[key]
        rows.append([label, _ms(s["median_s"]), f"{_ms(s['q1_s'])} – {_ms(s['q3_s'])}", str(s["runs"]),
                     f"{s['real_time_factor']:,.1f}×", f"{s['us_per_control_step']:.2f}",
                     f"{s['median_s'] / t['armgen']['median_s']:.2f}×", _ms(s["min_s"]),
                     f"{DURATION / s['min_s']:,.1f}×"])
    f = t["floor"]
    if f is not None:
        floor_s = f["rk4_computed_torque_ns_per_step"] * 1e-9 * DURATION * RATE
        rows.append([f"floor: the dynamics calls alone, 4 forward_dynamics + 1 inverse_dynamics (C single calls, "
                     f"{f['source']}, {f['measured']})", _ms(floor_s), "–", "–",
                     f"{f['real_time_factor_bound']:,.1f}×", f"{f['rk4_computed_torque_ns_per_step'] / 1e3:.2f}",
                     f"{floor_s / t['armgen']['median_s']:.2f}×", "–", "–"])
    out: list[bench_report.Table] = [(
        f"Wall time of {DURATION:g} s simulated at {RATE:g} Hz (computed torque + 7 Kalman filters, RK4 at "
        f"{RATE:g} Hz; median over interleaved runs)",
        ["loop", "median [ms]", "quartiles [ms]", "runs", "real-time factor", "µs per control step", "vs armgen",
         "fastest run [ms]", "real-time factor, fastest run"],
        rows)]
    if "mujoco" in res:
        c, r = res["mujoco"]["check"], t["mujoco_replay"]
        out.append(("MuJoCo model (armgen's URDF export) against armgen, before timing",
                    ["states", "max rel. Δ M (mj_fullM − mass_matrix)",
                     "max rel. Δ bias (qfrc_bias − nonlinear_effects)", "tolerance", "ok",
                     f"replay max abs Δq [rad] (segments of {MJ_SEGMENT / RATE:g} s)"],
                    [[str(c["states"]), f"{c['max_rel_mass_matrix']:.1e}", f"{c['max_rel_bias']:.1e}",
                      f"{c['tolerance']:.0e}", "yes" if c["ok"] else "NO", f"{r['max_abs_dq_rad']:.1e}"]]))
    a = res["agreement"]
    out.append(("Agreement, noise off, 10 s (armgen − Pinocchio loop)",
                ["max abs Δq [rad]", "max abs Δq̇ [rad/s]", "max abs Δq_est [rad]", "max abs Δτ [N·m]",
                 "tolerance on q", "ok"],
                [[f"{a['max_abs_q']:.1e}", f"{a['max_abs_qd']:.1e}", f"{a['max_abs_q_est']:.1e}",
                  f"{a['max_abs_tau']:.1e}", f"{a['tolerance_q_rad']:.0e}", "yes" if a["ok"] else "NO"]]))
    out.append(("Targets (issue 5)", ["target", "value", "result"], [
        [f"armgen ≥ {TARGET_RTF:g}× real time", f"{t['armgen']['real_time_factor']:,.1f}×",
         "met" if t["targets"]["rtf_at_least_200"] else "MISSED"],
        [f"armgen ≥ {TARGET_RATIO:g}× faster than the Pinocchio-in-Python loop",
         f"{t['ratio_pinocchio_over_armgen']:.1f}×",
         "met" if t["targets"]["at_least_20x_pinocchio_python"] else "MISSED"]]))
    rows = []
    for controller, cmp in res["tracking"].items():
        lo, hi = (cmp["by_rate"][k]["all"] for k in cmp["by_rate"])
        rows.append([controller, f"{1e3 * lo['rms_error']:.4g}", f"{1e3 * hi['rms_error']:.4g}",
                     f"{cmp['overall_rms_ratio_low_over_high']:.3g}", f"{1e3 * lo['max_error']:.4g}",
                     f"{1e3 * hi['max_error']:.4g}", f"{lo['peak_torque']:.4g}", f"{hi['peak_torque']:.4g}",
                     "yes" if cmp["higher_rate_tracks_better"] else "no"])
    out.append((f"Tracking, all joints, t ≥ {res['settings']['settle_s']:g} s: 166.67 Hz vs 5 kHz (physics 5 kHz)",
                ["controller", "RMS 166.67 Hz [mrad]", "RMS 5 kHz [mrad]", "RMS ratio", "max 166.67 Hz [mrad]",
                 "max 5 kHz [mrad]", "peak τ 166.67 Hz [N·m]", "peak τ 5 kHz [N·m]", "5 kHz better"], rows))
    return out


def render_markdown(res: dict[str, Any], per_joint: dict[str, str]) -> str:
    s = res["system"]
    st = res["settings"]
    head = [
        "# armgen benchmark: closed-loop simulation (compiled loop vs Python around Pinocchio, and MuJoCo)",
        "",
        "Generated by `python -m bench --only sim` (also part of `make bench`); see bench/README.md, section "
        "Simulation.",
        "",
        f"- date: {s['date']}, armgen commit {s['git_commit']}",
        f"- CPU: {s['cpu']} ({s['logical_cpus']} logical CPUs; {', '.join(s['cpu_features'])}); "
        f"load average at start {', '.join(f'{x:.2f}' for x in s['load_average_at_start'] or [])}",
        f"- compiler: {s['cc_version']}; the loop is compiled with `{' '.join(st['sim_flags'])}`, the dynamics "
        f"with MATH_FLAGS `{' '.join(s['math_flags'])}`",
        f"- Python {s['python']}; " + ", ".join(f"{k} {v}" for k, v in s["versions"].items()),
        f"- loop: welding7, `{st['control_file']}` with " + ", ".join(f"{k} = {v}" for k, v in st['config'].items()),
        f"- reference: `sim.smooth_reference(robot, {DURATION:g}, {RATE:g}, HOME)`, HOME = (0, −30, 60, −30, 45, "
        "30, 0)°; timed runs with encoder noise on (σ = 1e-4 rad; each loop draws its own normals), the agreement "
        "run without",
        f"- {st['rounds']} interleaved rounds of {ARMGEN_PER_ROUND} armgen runs + 1 without noise + 1 with "
        "semi-implicit Euler + 1 Pinocchio-loop run; garbage collector off while timing",
        "",
    ]
    body = [bench_report.markdown_table(*t) for t in tables(res)]
    tail = ["", "## Tracking per joint", ""]
    for controller, table in per_joint.items():
        tail += [f"### {controller}", "", res["tracking"][controller]["verdict"], "", table, ""]
    tail += notes(res)
    return "\n".join(head) + "\n" + "\n".join(body) + "\n" + "\n".join(tail) + "\n"


def notes(res: dict[str, Any]) -> list[str]:
    t = res["timing"]
    return [
        "Notes:",
        "",
        f"- Per control step the compiled loop makes 4 forward_dynamics calls (RK4), one inverse_dynamics (the "
        f"computed-torque law in one Newton-Euler pass), 7 Gaussian draws (ziggurat) and the filter arithmetic: "
        f"{t['armgen']['us_per_control_step']:.2f} µs."
        + ("" if t["floor"] is None else
           f" The dynamics calls alone, as C single calls ({t['floor']['source']}, {t['floor']['measured']}): "
           f"forward_dynamics {t['floor']['forward_dynamics_ns']:.0f} ns, inverse_dynamics "
           f"{t['floor']['inverse_dynamics_ns']:.0f} ns: 4 FD + ID = "
           f"{t['floor']['rk4_computed_torque_ns_per_step']:.0f} ns per step, i.e. at most "
           f"{t['floor']['real_time_factor_bound']:.0f}× real time for RK4 at 5 kHz "
           "however thin the loop around them; in the loop the four calls depend on each other (RK4 stages), "
           "so they run at their latency, not their throughput."),
        "- The semi-implicit Euler row is not the benchmarked loop (first-order physics): it shows the cost of the "
        "three extra forward_dynamics calls RK4 makes.",
        "- The report loop is kinematic (its PID output is the joint angle, no torques), so its peak torque is 0 "
        "and its physics rate is irrelevant. With K_p = 1 and the estimate ≈ the angle it is q_{k+1} = q_ref,k − "
        "q_k + I_k: a closed-loop pole at z = −1, so the angle alternates every control step (Δq changes sign on "
        + ", ".join(f"{sim.rate_label(float(r))}: {min(v):.2f}–{max(v):.2f}"
                    for r, v in res["report_loop_sign_change_fraction"].items())
        + " of the steps, joints min–max), and the integral reset at 0.7 keeps I below the |q_ref| > 0.7 rad that "
        "q3 needs (home 60°). Its errors are therefore large at both rates and its rate comparison says little; "
        "the simulator reproduces the loop as the spec states it, it does not fix it.",
        "- Peak torque at 5 kHz is set by the encoder noise through the Kalman velocity estimate and K_d: the "
        "torque command is noisier at the higher rate even where it tracks better.",
        *([] if "mujoco_rollout" not in t else [
            f"- MuJoCo {res['mujoco']['version']}: welding7 from armgen's URDF export (links 5 and 6, massless, "
            "bounded to 1e-9 kg and 1e-12 kg·m² by `<compiler boundmass boundinertia>`), RK4 at "
            f"{RATE:g} Hz, armgen's gravity, contacts and joint limits disabled (armgen's loop has neither), its M "
            "and bias forces checked against armgen's mass_matrix and nonlinear_effects first (table above). The "
            "rollout (`mujoco.rollout`, one C call, one thread) replays the torques of armgen's first timed run "
            "as qfrc_applied, so it integrates the same arm under the same input, open loop: the physics alone, "
            "without the controller, the Kalman filters and the noise that armgen's time includes. A closed loop "
            "in MuJoCo would need a Python callback or a C controller per step on top. Open loop the arm falls "
            f"off the path within seconds, so the 10 s are {MJ_SEGMENT / RATE:g} s segments (one call, a batch), "
            "each started from armgen's state; the replay then stays on armgen's path (max abs Δq above).",
            "- armgen's compiled loop vs MuJoCo's rollout: "
            f"{t['mujoco_rollout']['median_s'] / t['armgen']['median_s']:.1f}× faster (medians), for more work "
            "per step."]),
        "- The machine is shared: the fastest-run columns are what an unloaded core gives; the median is what "
        "the targets are judged on. Ratios are from one run: compare them, not absolute times across runs.",
    ]


def write(res: dict[str, Any], per_joint: dict[str, str], folder: Path) -> tuple[Path, Path]:
    """``sim.md`` and ``sim.json``."""
    return bench_report.write_results(folder, "sim", render_markdown(res, per_joint), res)


def main(out: Path, log: Callable[[str], None], rounds: int = ROUNDS) -> int:
    """Run the simulation benchmark; write ``out/sim.md`` and ``out/sim.json``. 1 when the loops disagree."""
    cc = build.compiler()
    if cc is None:
        raise SystemExit("bench sim: no C compiler ($CC, else cc)")
    try:
        import pinocchio  # noqa: F401
    except ImportError as e:
        raise SystemExit("bench sim: needs pin (Pinocchio; `make bench` installs the bench extra)") from e
    robot = load("welding7", backend="c")
    pm, _ = pinocchio_model(load_model(ROOT / "robots" / "welding7.toml"))
    log("sim: checking that the compiled loop and the Pinocchio loop agree (10 s, no noise) ...")
    agree = agreement(robot, pm)
    log(f"  max |Δq| = {agree['max_abs_q']:.2e} rad (tolerance {AGREEMENT:g})")
    if not agree["ok"]:
        print(f"bench sim: the loops DISAGREE: max |Δq| = {agree['max_abs_q']:.3e} rad > {AGREEMENT:g}")
        return 1
    mj: MujocoRollout | None = None
    mj_check: dict[str, Any] | None = None
    try:
        import mujoco
    except ImportError:
        log("sim: mujoco not installed (the bench extra has it): no MuJoCo row")
    else:
        mj = MujocoRollout(robot)
        mj_check = mj.check()
        log(f"sim: MuJoCo {mujoco.__version__} against armgen: M {mj_check['max_rel_mass_matrix']:.1e}, "
            f"bias {mj_check['max_rel_bias']:.1e} (relative; tolerance {MJ_CHECK_RTOL:g})")
        if not mj_check["ok"]:
            print("bench sim: MuJoCo's model DISAGREES with armgen's (M or bias forces): not timed")
            return 1
    log(f"sim: timing ({rounds} interleaved rounds) ...")
    timed = timing(robot, pm, rounds, log, mj)
    comparisons = tracking(robot, log)
    config = bench_config()
    res = {
        "group": "sim",
        "system": system.describe(cc),
        "settings": {"duration_s": DURATION, "rate_hz": RATE, "rounds": rounds, "armgen_per_round": ARMGEN_PER_ROUND,
                     "settle_s": sim.SETTLE, "home_deg": np.degrees(HOME).tolist(),
                     "control_file": str(CONTROL_FILE.relative_to(ROOT)),
                     "config": dict(vars(config)), "sim_flags": list(build.IK_FLAGS),
                     "agreement_tolerance_rad": AGREEMENT},
        "agreement": agree,
        "timing": timed,
        "tracking": {k: c.to_dict() for k, c in comparisons.items()},
        **({"mujoco": {"version": mujoco.__version__, "check": mj_check, "compiler": MJ_COMPILER,
                       "disabled": ["contact", "limit"], "integrator": "RK4", "timestep_s": 1.0 / RATE}}
           if mj is not None else {}),
        "report_loop_sign_change_fraction": {f"{r:.4f}": alternation(comparisons["report"].results[r])
                                             for r in comparisons["report"].rates},
    }
    per_joint = {k: c.table() for k, c in comparisons.items()}
    for table in tables(res):
        bench_report.print_text_table(*table)
    for cmp in comparisons.values():
        print(f"\n{cmp.verdict()}")
    md, js = write(res, per_joint, out)
    print(f"\nwrote {md.relative_to(ROOT) if md.is_relative_to(ROOT) else md} and {js.name}")
    return 0 if math.isfinite(timed["armgen"]["median_s"]) else 1
