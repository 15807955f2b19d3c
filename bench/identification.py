"""``python -m bench.identification``: identification end to end on a simulated, perturbed welding7.

The fuller run of ``tests/test_identification_runtime.py``'s end-to-end test: an excitation optimised for
the nominal welding7 (10 s period, 5 harmonics), three periods run in armgen's closed-loop simulator (1 kHz
computed torque, 20-bit encoder with noise, 0.2 N·m disturbance torques, the 2 kHz current loop) on a welding7
whose links' masses were changed by up to ±20 %, centres of mass by up to 2 cm, with a 2 kg payload at the
tool; identified with the nominal model's base regressor (OLS, WLS, physically consistent); validated on a
second, differently seeded trajectory. Writes ``bench/results/identification.md``/``.json`` and the report
folder ``bench/results/identification/``.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from armgen.derive.identification import dynamic_parameters
from armgen.derive.model import load_model
from armgen.runtime import load, sim
from armgen.runtime.identification import optimise_excitation
from armgen.runtime.identification.estimate import JointLog, identify
from armgen.runtime.identification.report import Z95, validate, write_report
from armgen.testing.identification import derive_to, perturbed_model, welding7_ranges

from . import RESULTS_DIR, ROOT

LOWER, UPPER = welding7_ranges()
CONFIG = sim.ControlConfig(controller="computed-torque", control_rate=1000.0, bandwidth=10.0, disturbance_std=0.2,
                           seed=3)


def main(out: Path = RESULTS_DIR, iterations: int = 60) -> dict:
    start = time.monotonic()
    nominal = load("welding7")
    model = perturbed_model(load_model(ROOT / "robots" / "welding7.toml"), seed=1)
    with tempfile.TemporaryDirectory() as tmp:
        plant = load(derive_to(model, Path(tmp)))
        truth = nominal.to_base_parameters(np.array([p.value for p in dynamic_parameters(model)]))
        design = optimise_excitation(nominal, period=10.0, harmonics=5, samples=100, max_iterations=iterations,
                                     torque_fraction=0.7, position_margin=0.1, lower=LOWER, upper=UPPER)
        print(f"excitation: cond {design.initial_condition:.4g} -> {design.condition:.4g} in {design.iterations} "
              f"iterations ({time.monotonic() - start:.0f} s)", flush=True)

        def log_of(excitation, periods: int, what: str) -> JointLog:
            _, q, qd, qdd = excitation.sample(sim.effective_rate(CONFIG), periods)
            result = sim.simulate(plant, CONFIG, q, qd, qdd)
            return JointLog(result.t, result.q_meas, result.tau, what)

        log = log_of(design.excitation, 3, "simulated excitation (3 periods)")
        result = identify(nominal, log, cutoff=3.0, physical=True)
        other = optimise_excitation(nominal, period=10.0, harmonics=5, samples=100, max_iterations=3, seed=9,
                                    torque_fraction=0.7, position_margin=0.1, lower=LOWER, upper=UPPER)
        validation = validate(nominal, result, log_of(other.excitation, 1, "simulated validation trajectory"))
    report = write_report(result, out / "identification", nominal, validation=validation, truth=truth)
    wls = result.best
    big = np.abs(truth) > 0.05 * np.abs(truth).max()
    rel = np.abs(wls.theta - truth) / np.maximum(np.abs(truth), 1e-300)
    inside = np.abs(wls.theta - truth) <= Z95 * wls.std
    summary = {
        "condition_initial": design.initial_condition, "condition": design.condition, "iterations": design.iterations,
        "data_condition": result.condition, "samples": result.samples, "b": len(truth),
        "large_parameters": int(big.sum()), "large_relative_error_max": float(rel[big].max()),
        "large_relative_error_median": float(np.median(rel[big])),
        "nominal_relative_error_median": float(np.median((np.abs(nominal.base_parameters - truth) /
                                                          np.maximum(np.abs(truth), 1e-300))[big])),
        "within_95": int(inside.sum()),
        "validation_rms": {k: v.tolist() for k, v in validation.rms.items()},
        "seconds": time.monotonic() - start,
    }
    lines = ["# Identification end to end: a perturbed welding7, simulated", "", __doc__.split("\n\n")[1].strip(), "",
             f"- excitation: cond(W_b) {design.initial_condition:.4g} (random start) -> **{design.condition:.4g}** "
             f"({design.iterations} SLSQP iterations); of the data: {result.condition:.4g}, {result.samples} rows",
             f"- b = {len(truth)} base parameters; the {int(big.sum())} above 5 % of the largest: WLS relative error "
             f"median {summary['large_relative_error_median']:.2%}, max {summary['large_relative_error_max']:.2%} "
             f"(nominal model: median {summary['nominal_relative_error_median']:.1%})",
             f"- {int(inside.sum())} of {len(truth)} true values inside the WLS 95 % interval",
             "- validation torque RMS [N·m] per joint:", ""]
    joints = nominal.joint_names
    lines += ["| parameters | " + " | ".join(joints) + " |", "|---|" + "---|" * len(joints)]
    for k, v in validation.rms.items():
        lines.append(f"| {k} | " + " | ".join(f"{x:.3g}" for x in v) + " |")
    lines += ["", f"Full report: [identification/report.md](identification/report.md). "
              f"Run time {summary['seconds']:.0f} s.", ""]
    out.mkdir(parents=True, exist_ok=True)
    (out / "identification.md").write_text("\n".join(lines))
    (out / "identification.json").write_text(json.dumps(summary, indent=1) + "\n")
    print("\n".join(lines))
    print(report)
    return summary


if __name__ == "__main__":
    main(iterations=int(sys.argv[1]) if len(sys.argv) > 1 else 60)
