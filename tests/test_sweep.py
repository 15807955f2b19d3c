"""Design studies (``armgen sweep``): the study file, its variants, a study on a local Dask cluster of two workers
and one on a scheduler and workers started as separate processes, interrupted and resumed; every row checked
against the same variant run directly in this process.

Short: a 30 mm seam (2.7 s of motion) planned and simulated at 1 kHz, a few variants each.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")

from armgen.runtime import cli  # noqa: E402
from armgen.runtime.sweep import evaluate, report, results, runner, study  # noqa: E402

SEAM = """
[[seams]]
name = "short-line"
kind = "line"
start = [900.0, -15.0, 400.0]
end = [900.0, 15.0, 400.0]
normal = [0.0, 0.0, 1.0]
speed = 20.0
travel_angle = 10.0
approach = { distance = 20.0, speed = 50.0 }
retract = { distance = 20.0, speed = 50.0 }
"""

# Two control rates x two bandwidths, and a disturbance of 50 N·m per physics step that throws the light wrist
# out of its limits: a variant that fails with the simulator's error.
GRID = """
name = "grid"
robot = "welding7"
seams = "seam.toml"
physics_rate = 1000.0
max_path_error = 0.05
[sampling]
method = "grid"
[[axes]]
name = "control_rate"
values = [1000.0, 250.0]
[[axes]]
name = "bandwidth"
values = [2.0, 8.0]
[[axes]]
name = "disturbance_std"
values = [0.0, 50.0]
"""


def _write(folder: Path, text: str, name: str = "study.toml") -> Path:
    (folder / "seam.toml").write_text(SEAM, encoding="utf-8")
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


def _same(row: dict, direct: dict) -> None:
    """A row from the cluster (read back from CSV) equals the direct run's as written, bit for bit where numeric."""
    for key, raw in direct.items():
        if key in ("eval_s", "cpu_s", "worker"):
            continue
        value = results.parse_cell(key, results.cell(raw))
        got = row.get(key)
        if isinstance(value, float):
            assert isinstance(got, (int, float)) and (got == value or (math.isnan(got) and math.isnan(value))), key
        else:
            assert got == value, (key, got, value)


# ---------------------------------------------------------------------------
# The study file


@pytest.mark.parametrize(("text", "field", "words"), [
    ('robot = "welding7"\ncolour = 1', "colour", "unknown field"),
    ('robot = "welding7"\nmargin = "10"', "margin", "expected a number [%]"),
    ('[[axes]]\nname = "link_length"\nvalues = [1.0]', "axes[0].name", "parametric build"),
    ('[[axes]]\nname = "payload"\nvalues = [1.0]', "axes[0].name", "parametric build"),
    ('[[axes]]\nname = "bandwidth"\nvalues = [1.0]\nlow = 1.0\nhigh = 2.0', "axes[0]", "either values"),
    ('[[axes]]\nname = "bandwidth"\nlow = 1.0\nhigh = 2.0', "axes[0].levels", "needs levels"),
    ('[[axes]]\nname = "bandwidth"\nvalues = [-1.0]', "axes[0].values[0]", "(0, 100000] [Hz], got -1"),
    ('[[axes]]\nname = "controller"\nvalues = ["fast"]', "axes[0].values[0]", "one of report"),
    ('[sampling]\nmethod = "lhs"', "sampling.samples", "missing"),
    ('[sampling]\nmethod = "grid"\nsamples = 3', "sampling.samples", "every combination"),
    ('seams = "nowhere.toml"', "seams", "cannot read"),
    ('rates = [6000.0]', "rates[0]", "at most physics_rate"),
])
def test_study_file_errors_name_the_field(tmp_path, text, field, words) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(study.StudyError) as info:
        study.load(path)
    assert info.value.field == field and words in str(info.value), str(info.value)
    assert str(info.value).startswith("study.toml: ")


def test_variants_grid_random_lhs(tmp_path) -> None:
    grid = study.load(_write(tmp_path, GRID))
    variants = grid.variants()
    assert grid.count == len(variants) == 8
    assert [v.values for v in variants[:2]] == [{"control_rate": 1000.0, "bandwidth": 2.0, "disturbance_std": 0.0},
                                                {"control_rate": 1000.0, "bandwidth": 2.0, "disturbance_std": 50.0}]
    assert len({v.key for v in variants}) == 8
    assert [v.key for v in study.load(tmp_path / "study.toml").variants()] == [v.key for v in variants]
    # a fixed setting is part of every key
    changed = study.load(_write(tmp_path, GRID.replace("max_path_error = 0.05", "max_path_error = 0.06"), "b.toml"))
    assert not {v.key for v in changed.variants()} & {v.key for v in variants}

    axes = '[[axes]]\nname = "bandwidth"\nlow = 1.0\nhigh = 100.0\nscale = "log"\n' \
           '[[axes]]\nname = "seed"\nvalues = [1, 2, 3]\n'
    random = [study.load(_write(tmp_path, f'[sampling]\nmethod = "random"\nsamples = {n}\nseed = 7\n{axes}',
                                f"r{n}.toml")).variants() for n in (5, 9)]
    assert [v.values for v in random[0]] == [v.values for v in random[1][:5]]  # more samples keep the first
    assert all(1.0 <= v.values["bandwidth"] <= 100.0 and v.values["seed"] in (1, 2, 3) for v in random[1])
    n = 20
    lhs = study.load(_write(tmp_path, f'[sampling]\nmethod = "lhs"\nsamples = {n}\nseed = 7\n{axes}', "l.toml"))
    u = np.array([math.log(v.values["bandwidth"]) / math.log(100.0) for v in lhs.variants()])
    assert sorted(np.floor(u * n).astype(int)) == list(range(n))  # one variant in every stratum of the log range


def test_payload_folds_into_the_last_link_as_a_point_mass(tmp_path) -> None:
    s = study.load(_write(tmp_path, 'robot = "welding7_parametric"\n[[axes]]\nname = "payload"\nvalues = [3.0]'))
    names = list(s.parameters)
    p0 = np.array(s.nominal)
    p = evaluate.model_parameters(s, {"payload": 3.0})
    assert p is not None and evaluate.model_parameters(s, {}) is None

    def about_origin(q: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        m = q[names.index("link7_mass")]
        c = np.array([s.last_link["com"][0], s.last_link["com"][1], q[names.index("link7_com_z")]])
        inertia = np.diag([q[names.index(f"link7_I{a}{a}")] for a in "xyz"])
        return m, m * c, inertia + m * (c @ c * np.eye(3) - np.outer(c, c))

    # mass, first moment and inertia about the link frame's origin add: the link's plus the payload's at the tool
    m0, h0, i0 = about_origin(p0)
    m1, h1, i1 = about_origin(p)
    r = np.array(s.tool_xyz)
    assert m1 == pytest.approx(m0 + 3.0)
    np.testing.assert_allclose(h1, h0 + 3.0 * r, atol=1e-12)
    np.testing.assert_allclose(i1, i0 + 3.0 * (r @ r * np.eye(3) - np.outer(r, r)), atol=1e-12)
    assert not np.allclose(p, p0)


def test_text_columns_survive_the_csv_round_trip(tmp_path) -> None:
    # A variant key of 16 decimal digits (hex keys are, now and then) must come back as the same string, or a
    # resumed study no longer recognises the variant and runs it again.
    row = {"variant": 4, "key": "2250571184379656", "status": "pass", "reason": "", "rates_hz": "1000",
           "a3": 0.4, "payload": 6, "motors_ok": True, "margin_min_pct": math.nan}
    results.write_csv(tmp_path / "r.csv", [row], ["a3", "payload"])
    (back,) = results.read_rows(tmp_path / "r.csv")
    assert back["key"] == "2250571184379656" and back["rates_hz"] == "1000" and back["status"] == "pass"
    assert back["reason"] is None and back["a3"] == 0.4 and back["payload"] == 6 and back["motors_ok"] is True
    assert math.isnan(back["margin_min_pct"])


def test_pareto_mask_against_brute_force() -> None:
    rng = np.random.default_rng(3)
    points = rng.integers(0, 6, size=(60, 3)).astype(float)
    points[5, 1] = np.nan
    mask = report.pareto_mask(points)
    for i, a in enumerate(points):
        dominated = any(np.all(b <= a) and np.any(b < a) for j, b in enumerate(points) if j != i
                        and np.all(np.isfinite(b)))
        assert mask[i] == (np.all(np.isfinite(a)) and not dominated)


def test_a_variant_that_raises_is_a_row_and_the_batch_goes_on(tmp_path) -> None:
    s = study.load(_write(tmp_path, GRID))
    good = s.variants()[0]
    # made in Python, past the file's checks: the simulator refuses the bandwidth
    bad = study.Variant(99, "bad", {**good.values, "bandwidth": -1.0})
    rows = evaluate.evaluate_batch(s, [bad, good])
    assert rows[0]["status"] == "error" and rows[0]["variant"] == 99
    assert rows[0]["error"].startswith("ControlError: ControlConfig: bandwidth: expected a number in (0, 100000] "
                                       "[Hz], got -1") and "(at loop.py:" in rows[0]["error"]
    assert rows[1]["status"] in ("pass", "fail") and rows[1]["path_error_max_mm"] > 0


# ---------------------------------------------------------------------------
# On Dask


def test_study_on_a_local_cluster_of_two_workers(tmp_path) -> None:
    s = study.load(_write(tmp_path, GRID))
    out = tmp_path / "out"
    run = runner.run_study(s, out, workers=2, batch_size=2, progress=None)
    assert run.workers == 2 and run.evaluated == 8 and not run.interrupted
    rows = results.read_rows(out / "results.csv")
    assert [r["variant"] for r in rows] == list(range(8))
    assert len({r["worker"] for r in rows}) == 2  # both workers took tasks
    for row, variant in zip(rows, s.variants(), strict=True):
        direct = evaluate.evaluate_variant(s, variant)
        _same(row, direct)
        if variant.values["disturbance_std"] == 50.0:
            assert row["status"] == "fail" and "simulation at" in row["reason"] and "left its limits" in row["reason"]
        else:
            assert row["status"] in ("pass", "fail") and row["path_error_max_mm"] > 0
            assert row["motor_mass_kg"] > 0 and row["margin_min_pct"] < 100
    assert {r["status"] for r in rows} >= {"pass", "fail"}
    summary = (out / "summary.md").read_text(encoding="utf-8")
    assert "| lowest max path error [mm] |" in summary and "## Why variants failed" in summary
    for name in ("pareto.png", "sensitivity_control_rate.png", "sensitivity_bandwidth.png",
                 "sensitivity_disturbance_std.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    # run again: nothing left to do
    again = runner.run_study(s, out, workers=2, progress=None, plots=False)
    assert again.evaluated == 0 and again.resumed == 8


def _wait_for(condition, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.02)


def test_separate_scheduler_and_workers_interrupted_and_resumed(tmp_path) -> None:
    # More variants than the first run can finish before it is killed; one that fails.
    text = GRID.replace('values = [2.0, 8.0]', 'values = [2.0, 4.0, 8.0]').replace("physics_rate = 1000.0",
                                                                                  "physics_rate = 2000.0")
    path = _write(tmp_path, text)
    s = study.load(path)
    n = s.count
    # the workers with glibc's allocator defaults, as the README says to start them
    (tmp_path / "no-trim.yaml").write_text("distributed: {nanny: {pre-spawn-environ: {MALLOC_TRIM_THRESHOLD_: null}}}")
    env = dict(os.environ, PYTHONUNBUFFERED="1", DASK_CONFIG=str(tmp_path / "no-trim.yaml"))
    env.pop("MALLOC_TRIM_THRESHOLD_", None)
    scheduler_file = tmp_path / "scheduler.json"
    processes = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--no-dashboard",
                                   "--host", "127.0.0.1", "--port", "0", "--scheduler-file", str(scheduler_file)],
                                  env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        _wait_for(scheduler_file.exists, 60, "the scheduler file")
        processes += [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", "--scheduler-file",
                                        str(scheduler_file), "--nthreads", "1", "--no-dashboard", "--name", f"w{i}"],
                                       env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                      for i in range(2)]
        address = __import__("json").loads(scheduler_file.read_text())["address"]
        with distributed.Client(address, timeout="60s") as client:
            client.wait_for_workers(2, timeout=60)
            assert set(client.run(os.getenv, "MALLOC_TRIM_THRESHOLD_").values()) == {None}
        out = tmp_path / "out"
        command = [sys.executable, "-m", "armgen.runtime.cli", "sweep", str(path), "--out", str(out), "--scheduler",
                   address, "--batch", "1", "--quiet", "--no-plots"]
        first = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        _wait_for(lambda: len(results.read_parts(out)) >= 3 or first.poll() is not None, 120, "three rows")
        first.send_signal(signal.SIGKILL)
        first.wait(30)
        before = {p.name: p.read_bytes() for p in (out / "parts").glob("*.csv")}
        done = results.read_parts(out)
        assert 3 <= len(done) < n, f"the first run finished {len(done)} of {n} before it was killed"

        second = subprocess.run(command, env=env, capture_output=True, text=True, timeout=300)
        assert second.returncode == 0, second.stderr
        assert f"({n - len(done)} now, {len(done)} before)" in second.stdout
        # the first run's rows are untouched, and every variant was evaluated exactly once
        assert {p.name: p.read_bytes() for p in (out / "parts").glob("*.csv") if p.name in before} == before
        parts = results.read_parts(out)
        assert sorted(r["variant"] for r in parts) == list(range(n))
        rows = results.read_rows(out / "results.csv")
        assert [r["variant"] for r in rows] == list(range(n))
        variants = s.variants()
        for row in rows:
            if row["variant"] % 3 == 0 or row["status"] != "pass":  # a third of them, and every failure
                _same(row, evaluate.evaluate_variant(s, variants[row["variant"]]))
        failed = [r for r in rows if r["disturbance_std"] == 50.0]
        assert failed and all(r["status"] == "fail" and "simulation at" in r["reason"] for r in failed)
    finally:
        for p in reversed(processes):
            p.send_signal(signal.SIGINT)
        for p in reversed(processes):
            try:
                p.wait(15)
            except subprocess.TimeoutExpired:
                p.kill()


def test_cli_refuses_a_bad_study_file(tmp_path, capsys) -> None:
    path = _write(tmp_path, '[sampling]\nmethod = "sobol"')
    assert cli.main(["sweep", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("armgen: error: study.toml: sampling.method: expected one of 'grid', 'random', 'lhs'")


def test_parametric_variants_match_the_bound_robot_and_fail_where_unreachable(tmp_path) -> None:
    from armgen.runtime.core.robot import load
    from armgen.runtime.welding import execution, motors, planner, seams

    s = study.load(_write(tmp_path, 'robot = "welding7_parametric"\nseams = "seam.toml"\nphysics_rate = 1000.0\n'
                                    'rates = [1000.0]\n[[axes]]\nname = "a3"\nvalues = [0.1, 0.5]\n'
                                    '[[axes]]\nname = "payload"\nvalues = [4.0]'))
    short, long = (evaluate.evaluate_variant(s, v) for v in s.variants())
    assert short["status"] == "fail" and short["reason"].startswith("plan: start: seam 'short-line'")
    assert short["reachable"] is False
    # the same design by hand: a3 = 0.5 m, and 4 kg at the tool folded into link 7 (its centre of mass moves
    # along z from -0.1 m towards the tool at 0: m c / (m + 4); inertia about the new centre by parallel axes)
    robot = load("welding7_parametric")
    names = list(robot.parameters)
    p = np.array(robot.nominal_parameters, dtype=float)
    p[names.index("a3")] = 0.5
    m, c = p[names.index("link7_mass")], p[names.index("link7_com_z")]
    c_new = m * c / (m + 4.0)
    for axis in ("xx", "yy"):
        p[names.index(f"link7_I{axis}")] += m * (c - c_new) ** 2 + 4.0 * c_new**2
    p[names.index("link7_mass")], p[names.index("link7_com_z")] = m + 4.0, c_new
    view = robot.at(p)
    plan = planner.plan(view, seams.loads(SEAM), rate=1000.0)
    ex = execution.execute(view, plan, rate=1000.0, config=s.control, physics_rate=1000.0)
    sizing = motors.compare(view, {"planned": (plan.t, plan.q, plan.qd, plan.qdd),
                                   "executed": motors.Trajectory.from_sim(ex.result, "commanded", allow_failed=True)},
                            motors.example_catalogue(), min_margin=s.margin)
    assert long["path_error_max_mm"] == pytest.approx(ex.max_error_mm, rel=1e-9)
    assert long["peak_torque_q2_Nm"] == pytest.approx(float(np.max(np.abs(ex.result.tau[:, 1]))), rel=1e-9)
    assert long["motor_q2"] == sizing.joint("q2").label and long["motors_ok"] == sizing.ok
    mass = sum(next(iter(j.closest.values())).motor.mass for j in sizing.joints)
    assert long["motor_mass_kg"] == pytest.approx(mass)
    # and the payload is felt: q2 needs more torque than at the nominal link 7
    nominal = evaluate.evaluate_variant(s, study.Variant(9, "k", {"a3": 0.5}))
    assert long["peak_torque_q2_Nm"] > nominal["peak_torque_q2_Nm"] + 5.0
