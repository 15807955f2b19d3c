"""``python -m bench``: run the benchmarks, print the tables, write bench/results/.

Steps: select the functions the generated robot has (``bench.functions``);
make seeded inputs; build the CasADi SX reference and generate its C; compile
armgen's and CasADi's C under every flag set into one harness and time them
(no Python); time the Python calls; time Pinocchio C++ (cached build); check
that every implementation agrees; write ``<group>.md``/``.json`` per group.
Then the IK benchmark (``bench.ik``: armgen ``ik.solve`` vs Robotics Toolbox
``ik_LM``), written to ``ik.md``/``ik.json``. ``--only ik`` runs only that,
``--only functions`` only the function groups.
The scaling benchmark (``bench.scaling``: random chains of 2..12 joints, derive
and compile time, operation counts, C size, per-call dynamics against CasADi
and Pinocchio C++), written to ``scaling.md``/``.json``/``.png``, runs with
``--only scaling`` or, in a full run, only with ``--scaling`` (its first run
derives for tens of minutes; later runs reuse bench/.cache/scaling).
Then the simulation benchmark (``bench.sim``: the compiled closed loop vs the
same loop in Python around Pinocchio, and the tracking table at 166.67 Hz and
5 kHz), written to ``sim.md``/``sim.json``; ``--only sim`` runs only that.
Then the batched-rollouts benchmark (``bench.rollouts``: ``sim.simulate_batch`` vs one-at-a-time
``sim.simulate`` of the same variants), ``rollouts.md``/``.json``; ``--only rollouts`` runs only that.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from armgen.derive.model import RobotModel, load_model
from armgen.runtime import build, load

from . import CACHE_DIR, RESULTS_DIR, ROOT, charness, ik, pinocchio_cpp, pybench, report, scaling, system
from . import load as load_bench
from . import regressor as regressor_bench
from . import rollouts as rollouts_bench
from . import sim as sim_bench
from .casadi_ref import SXModel, generate_c, reference_function
from .functions import FUNCTIONS, Selected, make_inputs, others, select, throughput_entry, unlisted
from .pinocchio_ref import pinocchio_model, python_calls, write_model_text

DUMP = 256  # configurations whose outputs every implementation is checked on
TOLERANCE = 1e-12  # times max(1, max |reference|)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m bench", description=__doc__.splitlines()[0])
    p.add_argument("--robot", default="welding7", help="shipped robot (robots/<robot>.toml, generated/<robot>/)")
    p.add_argument("--group", action="append", choices=["kinematics", "dynamics"],
                   help="only these groups of functions (default: every group the robot has)")
    p.add_argument("--batch", type=int, default=100_000, help="N for the batch rows (default 100000)")
    p.add_argument("--samples", type=int, default=61, help="interleaved C samples per variant (default 61)")
    p.add_argument("--sample-ms", type=float, default=2.0, help="target length of one C sample [ms] (default 2)")
    p.add_argument("--rounds", type=int, default=41, help="interleaved Python rounds (default 41)")
    p.add_argument("--quick", action="store_true", help="few samples, for trying the bench out (noisier)")
    p.add_argument("--no-pinocchio-cpp", action="store_true",
                   help="skip Pinocchio C++ (its first build takes minutes; later runs use bench/.cache)")
    p.add_argument("--only", choices=["functions", "ik", "sim", "rollouts", "load", "scaling", "derivatives", "topp",
                                      "regressor", "sweep"],
                   help="only the function groups (kinematics, dynamics), only the IK benchmark, only the "
                        "simulation benchmark, only the batched rollouts, only the cold first load, only the scaling "
                        "benchmark, only the dynamics derivatives, only the time-optimal transit, only the "
                        "regressor or only the design-study benchmark on Dask (default: all but scaling and sweep)")
    p.add_argument("--scaling", action="store_true",
                   help="include the scaling benchmark in a full run (opt-in: its first run takes ~40 min)")
    p.add_argument("--scaling-n", type=lambda s: [int(x) for x in s.split(",")], default=list(scaling.NS),
                   help=f"joint counts of the scaling chains, comma-separated (default "
                        f"{','.join(map(str, scaling.NS))})")
    p.add_argument("--scaling-cap", type=float, default=scaling.CAP_S,
                   help=f"derive time cap per chain and variant [s] (default {scaling.CAP_S:.0f}; "
                        "beyond it: 'over cap')")
    p.add_argument("--scaling-fresh", action="store_true",
                   help="derive and compile again instead of reusing bench/.cache/scaling")
    p.add_argument("--scaling-blocks", type=int, default=9,
                   help="alternating harness/Pinocchio blocks per chain (default 9)")
    p.add_argument("--scaling-samples", type=int, default=41, help="C samples per variant per block (default 41)")
    p.add_argument("--sim-rounds", type=int, default=sim_bench.ROUNDS,
                   help=f"interleaved rounds of the simulation benchmark (default {sim_bench.ROUNDS}; at least 5)")
    p.add_argument("--ik-n", type=int, default=ik.N_DEFAULT,
                   help=f"IK targets per robot (default {ik.N_DEFAULT}; --quick: 1000)")
    p.add_argument("--sweep-n", type=int, default=8, help="variants per round of the sweep benchmark (default 8)")
    p.add_argument("--sweep-rounds", type=int, default=3, help="rounds of the sweep benchmark (default 3)")
    p.add_argument("--out", type=Path, default=RESULTS_DIR, help="results folder (default bench/results)")
    args = p.parse_args(argv)
    if args.quick:
        args.samples, args.sample_ms, args.rounds = 15, 1.0, 9
        if args.ik_n == ik.N_DEFAULT:
            args.ik_n = 1000
        args.scaling_blocks, args.scaling_samples = 3, 15
    if args.ik_n < 1:
        p.error("--ik-n must be at least 1")
    if args.sim_rounds < 5:
        p.error("--sim-rounds must be at least 5 (medians of at least 5 runs)")
    return args


def max_dev(a: np.ndarray, b: np.ndarray, scale: np.ndarray) -> float:
    """max over configurations k of |a_k − b_k|∞ / scale_k (a, b: (count, size); scale: (count,))."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.max(np.max(np.abs(a - b), axis=1) / scale))


def scales(s: Selected, ref: np.ndarray, args_rows: list[tuple[np.ndarray, ...]], pm: Any) -> np.ndarray:
    """Per configuration: max(1, |ref_k|∞), times cond(M(q_k)) for solves with M (``conditioned``)."""
    scale = np.maximum(1.0, np.max(np.abs(ref), axis=1))
    if s.spec.conditioned:
        import pinocchio as pin

        data = pm.createData()
        for k, a in enumerate(args_rows):
            m = np.array(pin.crba(pm, data, a[0]))
            scale[k] *= np.linalg.cond(np.triu(m) + np.triu(m, 1).T)
    return scale


def check_model(model: RobotModel, manifest: dict[str, Any]) -> None:
    """Refuse to compare against a model other than the one the code was generated from."""
    if json.loads(json.dumps(model.to_dict())) != manifest["model"]:
        raise SystemExit(f"bench: robots/{model.name}.toml differs from generated/{model.name}/manifest.json: "
                         "run `make derive` first")


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    started = time.monotonic()

    def phase(msg: str) -> None:
        print(f"[{time.monotonic() - started:5.0f} s] {msg}", flush=True)
    status = 0
    if args.only in (None, "functions"):
        status = run_functions(args, phase)
    if args.only in (None, "ik"):
        phase(f"IK benchmark (N = {args.ik_n:,} targets per robot) ...")
        status |= ik.main(args.ik_n, args.out, phase)
    if args.only in (None, "sim"):
        phase("simulation benchmark (welding7, 10 s at 5 kHz: compiled loop vs Pinocchio in Python) ...")
        status |= sim_bench.main(args.out, phase, args.sim_rounds)
    if args.only in (None, "rollouts"):
        phase("rollouts benchmark (sim.simulate_batch vs one-at-a-time sim.simulate, K = 8 and 16) ...")
        status |= rollouts_bench.main(args.out, phase)
    if args.only in (None, "load"):
        phase("cold first load (welding7 and a 7-joint chain, empty compile cache) ...")
        status |= load_bench.run(args, phase)
    if args.only in (None, "derivatives"):
        from . import derivatives

        phase("dynamics derivatives (armgen C vs CasADi SX jacobian C vs Pinocchio C++) ...")
        status |= derivatives.run(args, phase)
    if args.only in (None, "topp"):
        from . import topp

        phase("time-optimal transit (armgen motion.topp vs toppra vs the quintic, simulated) ...")
        status |= topp.run(args, phase)
    if args.only == "sweep":
        from . import sweep as sweep_bench  # Dask only here

        phase(f"design-study benchmark (variants per second, direct vs 1 and 2 Dask workers, "
              f"{args.sweep_n} variants x {args.sweep_rounds} rounds) ...")
        status |= sweep_bench.main(args.out, phase, args.sweep_n, args.sweep_rounds)
    if args.only in (None, "regressor"):
        # Its reference is Pinocchio C++: skipped, as the function tables' column is, without it.
        if args.no_pinocchio_cpp:
            phase("regressor benchmark skipped: --no-pinocchio-cpp")
        elif (why := pinocchio_cpp.available()) is not None:
            phase(f"regressor benchmark skipped: {why}")
        else:
            phase(f"regressor benchmark ({args.robot}: generated C vs Pinocchio C++ computeJointTorqueRegressor) "
                  "...")
            regressor_bench.run(args.robot, args.samples, args.sample_ms, args.quick, args.out)
    if args.only == "scaling" or (args.only is None and args.scaling):
        phase(f"scaling benchmark (random chains n = {', '.join(map(str, args.scaling_n))}) ...")
        status |= scaling.run(args, phase, args.out)
    print(f"bench finished in {time.monotonic() - started:.0f} s")
    return status


def run_functions(args: argparse.Namespace, phase: Callable[[str], None]) -> int:
    """The function groups (kinematics, dynamics): C harness, Pinocchio C++, Python; 1 on disagreement."""
    cc = build.compiler()
    if cc is None:
        raise SystemExit("bench: no C compiler ($CC, else cc)")
    robot = load(args.robot, backend="c")
    manifest = robot.manifest
    model = load_model(ROOT / "robots" / f"{args.robot}.toml")
    check_model(model, manifest)
    groups = tuple(args.group) if args.group else None
    funcs, skipped = select(manifest, groups)
    if not funcs:
        raise SystemExit("bench: nothing to benchmark: " + "; ".join(skipped))
    print(f"bench {args.robot}: {', '.join(s.name for s in funcs)}", flush=True)
    for s in skipped:
        print(f"  skipped {s}")
    extra = others(manifest, groups)
    if extra:
        print(f"  timed for armgen alone (no reference in the comparison set): {', '.join(o.name for o in extra)}")
    if rest := sorted(set(unlisted(manifest)) - {o.name for o in extra}):
        print(f"  generated but not benchmarked: {', '.join(rest)}")

    work = CACHE_DIR / f"run-{args.robot}"
    if work.exists():
        shutil.rmtree(work)
    dumps = work / "dumps"
    dumps.mkdir(parents=True)
    n = robot.dof
    inputs = make_inputs(manifest, args.batch)
    for role, arr in inputs.items():
        arr.tofile(work / f"inputs_{role}.bin")

    # 1. CasADi SX reference → C.
    phase("building the CasADi SX reference ...")
    sx = SXModel(model)
    cas_funcs = {s.name: reference_function(sx, s.name, s.spec.inputs) for s in funcs}
    cref_c = generate_c(list(cas_funcs.values()), work / "cref")

    # 2. The C harness: armgen and CasADi at every flag set, batch, libm floor.
    sets = charness.flag_sets()
    phase(f"compiling the C harness ({len(sets)} flag sets) ...")
    hb = charness.build_harness(work / "c", robot.path, args.robot, manifest["c_prefix"], n, cref_c, funcs, sets,
                                cc, extra)
    phase(f"timing C (no Python, {len(hb.variants)} variants) ...")
    c_json = charness.run_harness(hb, work, args.batch, args.samples, args.sample_ms * 1e6, DUMP, dumps)
    c_times = {v["name"]: v for v in c_json["variants"]}

    # 3. Pinocchio C++ (cached build).
    pm, fid = pinocchio_model(model)
    not_run = []
    pin_cpp: dict[str, Any] = {}
    if args.no_pinocchio_cpp:
        not_run.append("Pinocchio C++ (--no-pinocchio-cpp)")
    elif (why := pinocchio_cpp.available()) is not None:
        not_run.append(f"Pinocchio C++: {why}")
    else:
        binary = pinocchio_cpp.ensure_built()
        write_model_text(pm, fid, work / "pinocchio_model.txt")
        phase("timing Pinocchio C++ ...")
        cpp_json = pinocchio_cpp.run(binary, work / "pinocchio_model.txt", work, args.batch, args.samples,
                                     args.sample_ms * 1e6, DUMP, dumps, [s.name for s in funcs])
        pin_cpp = {v["name"].split("/", 1)[1]: v for v in cpp_json["variants"]}

    # 4. Python.
    phase("timing Python ...")
    pin_calls = python_calls(pm, fid)
    robot_cas = load(args.robot, backend="casadi")
    py_variants: dict[str, dict[str, pybench.PyVariant]] = {}
    all_py: list[pybench.PyVariant] = []
    for s in funcs:
        rows = pybench.rows_of(inputs, s.spec.inputs, pybench.CYCLE)
        batch_args = [tuple(inputs[r] for r in s.spec.inputs)]
        vs = {
            "armgen": pybench.PyVariant("armgen", getattr(robot, s.name), rows),
            "pinocchio": pybench.PyVariant("pinocchio", pin_calls[s.name].call, rows),
            "casadi_buffer": pybench.PyVariant("casadi_buffer",
                                               pybench.casadi_buffer_call(cas_funcs[s.name], s.out_size), rows),
            "casadi_backend": pybench.PyVariant("casadi_backend", getattr(robot_cas, s.name), rows[:32]),
            "batch": pybench.PyVariant("batch", getattr(robot, s.name), batch_args, evals=args.batch),
        }
        py_variants[s.name] = vs
        all_py += vs.values()
    extra_py = {o.name: pybench.PyVariant("armgen", getattr(robot, o.name),
                                          pybench.rows_of(inputs, o.inputs, pybench.CYCLE)) for o in extra}
    all_py += extra_py.values()
    floor = pybench.PyVariant("floor", id, pybench.rows_of(inputs, ("q",), pybench.CYCLE))
    all_py.append(floor)
    pybench.measure(all_py, args.rounds)

    # 5. Agreement and results.
    results = {}
    for s in funcs:
        group = s.spec.group
        res = results.setdefault(group, new_results(group, args, sets, hb, c_times, floor, skipped, not_run,
                                                   system.describe(cc), manifest))
        res["functions"][s.name] = function_results(s, sets, c_times, pin_cpp, py_variants[s.name], dumps, inputs,
                                                    robot, cas_funcs[s.name], pin_calls[s.name], pm)
    mkey = charness.math_flag_set(sets).key
    for o in extra:
        if o.group not in results:
            continue
        results[o.group].setdefault("others", {})[o.name] = {
            "inputs": list(o.inputs), "out_sizes": list(o.out_sizes), "ops": o.ops,
            "c": c_times[f"armgen_only/{o.name}/{mkey}"], "python": pybench.summary(extra_py[o.name])}
    failed = False
    for res in results.values():
        report.print_tables(res)
        md, js = report.write(res, args.out)
        print(f"\nwrote {md.relative_to(ROOT) if md.is_relative_to(ROOT) else md} and {js.name}")
        failed |= not all(f["agreement"]["ok"] for f in res["functions"].values())
    if failed:
        print("bench: implementations DISAGREE (see the agreement table)", file=sys.stderr)
        return 1
    return 0


def new_results(group: str, args: argparse.Namespace, sets: list[charness.FlagSet], hb: charness.Build,
                c_times: dict[str, Any], floor: pybench.PyVariant, skipped: list[str], not_run: list[str],
                sysinfo: dict[str, Any], manifest: dict[str, Any]) -> dict[str, Any]:
    mkey = charness.math_flag_set(sets).key
    return {
        "group": group,
        "robot": manifest["robot"],
        "dof": manifest["dof"],
        "system": sysinfo,
        "settings": {"n_batch": args.batch, "c_samples": args.samples, "sample_ms": args.sample_ms,
                     "python_rounds": args.rounds, "cycle": charness.CYCLE, "dump": DUMP,
                     "common_flags": list(charness.COMMON_FLAGS), "harness_flags": list(charness.HARNESS_FLAGS),
                     "tolerance": TOLERANCE},
        "flag_sets": [{"key": fs.key, "label": fs.label, "flags": list(fs.flags), "is_math_flags": fs.is_math_flags,
                       "libm_calls": hb.libm_calls[fs.key]} for fs in sets],
        "libm_sincos": c_times.get(f"libm_sincos/all/{mkey}"),
        "libm_sincos_n_inputs": c_times.get(f"libm_sincos_loopin/all/{mkey}"),
        "python_floor": pybench.summary(floor),
        "skipped": [x for x in skipped if x.split(":")[0] in {f.name for f in FUNCTIONS if f.group == group}],
        "not_run": not_run,
        "functions": {},
    }


def function_results(s: Selected, sets: list[charness.FlagSet], c_times: dict[str, Any], pin_cpp: dict[str, Any],
                     pv: dict[str, pybench.PyVariant], dumps: Path, inputs: dict[str, np.ndarray], robot: Any,
                     cas_fn: Any, pin_call: Any, pm: Any) -> dict[str, Any]:
    """Timings, flag table entries, agreement and targets of one function."""
    name, size = s.name, s.out_size
    mkey = charness.math_flag_set(sets).key

    def dump(variant: str) -> np.ndarray:
        return np.fromfile(dumps / f"{variant.replace('/', '__')}.bin").reshape(DUMP, size)

    ref_c = dump(f"armgen/{name}/{mkey}")
    args_rows = [tuple(inputs[r][k] for r in s.spec.inputs) for k in range(DUMP)]
    scale = scales(s, ref_c, args_rows, pm)
    first = sets[0].key
    flags = {}
    for fs in sets:
        flags[fs.key] = {
            "armgen": {**c_times[f"armgen/{name}/{fs.key}"],
                       "max_dev_vs_first": max_dev(dump(f"armgen/{name}/{fs.key}"), dump(f"armgen/{name}/{first}"),
                                                   scale)},
            "casadi": {**c_times[f"casadi/{name}/{fs.key}"],
                       "max_dev_vs_first": max_dev(dump(f"casadi/{name}/{fs.key}"), dump(f"casadi/{name}/{first}"),
                                                   scale)},
        }
    batch_py = getattr(robot, name)(*[inputs[r][:DUMP] for r in s.spec.inputs]).reshape(DUMP, size)
    cas_py = np.array([np.array(cas_fn(*a)).ravel() for a in args_rows])
    pin_py = np.array([pin_call.value(*a).ravel() for a in args_rows])
    agreement: dict[str, Any] = {
        "armgen_c_vs_casadi_c": max_dev(ref_c, dump(f"casadi/{name}/{mkey}"), scale),
        "armgen_python_vs_c": max_dev(batch_py, ref_c, scale),
        "casadi_python": max_dev(batch_py, cas_py, scale),
        "pinocchio_python": max_dev(batch_py, pin_py, scale),
        "tolerance": TOLERANCE,
        "scaled_by_condition": s.spec.conditioned,
    }
    if name in pin_cpp:
        pin_c = np.fromfile(dumps / f"pinocchio_{name}.bin").reshape(DUMP, size)
        agreement["pinocchio_cpp"] = max_dev(batch_py, pin_c, scale)
    worst_flags = max(f["armgen"]["max_dev_vs_first"] for f in flags.values())
    agreement["flags_max_dev"] = worst_flags
    agreement["ok"] = all(v <= agreement["tolerance"] for k, v in agreement.items()
                          if k not in ("tolerance",) and isinstance(v, float))
    c = {
        "armgen": c_times[f"armgen/{name}/{mkey}"],
        "casadi": c_times[f"casadi/{name}/{mkey}"],
        "pinocchio_cpp": pin_cpp.get(name),
        "batch": c_times[f"armgen_batch/{name}/{mkey}"],
        "loop": c_times[f"armgen_loop/{name}/{mkey}"],
        "loop_one_output": c_times[f"armgen_loopin/{name}/{mkey}"],
    }
    xt = charness.EXPERIMENT_KEY
    experiment = {
        "single": c_times[f"inline_trig/{name}/{xt}"],
        "batch": c_times[f"inline_trig_batch/{name}/{xt}"],
        "loop_one_output": c_times[f"inline_trig_loopin/{name}/{xt}"],
        "max_dev_vs_libm": max_dev(dump(f"inline_trig/{name}/{xt}"), ref_c, scale),
    }
    python = {k: pybench.summary(v) for k, v in pv.items()}
    med = {k: (v or {}).get("median_ns") for k, v in c.items()}
    targets = {
        "c_vs_casadi": med["armgen"] <= med["casadi"],
        "batch_vs_single": med["batch"] <= 1.5 * med["armgen"],
        "python_vs_pinocchio": python["armgen"]["median_ns"] <= python["pinocchio"]["median_ns"],
    }
    return {"doc": s.spec.doc, "pinocchio_call": s.spec.pinocchio, "c": c, "python": python, "flags": flags,
            "agreement": agreement, "targets": targets, "inline_trig_experiment": experiment,
            "throughput": throughput_entry(name, mkey, c_times)}


if __name__ == "__main__":
    sys.exit(main())
