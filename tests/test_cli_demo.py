"""The main job (``make demo``): every stage runs and writes what the README promises; ``armgen simulate``'s
own folder and formats."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from armgen.runtime import cli, demo
from armgen.runtime.plots import viewer


def test_demo_writes_the_weld_report(tmp_path) -> None:
    summary = demo.run(tmp_path, animation_fps=2.0)
    for name in ("summary.md", "summary.json", "motors.md", "motors.json", "robot.png", "weld_path.png",
                 "seam.png", "seam_error.png", "torques.png", "joints.png", "tracking.png", "weld.gif",
                 "trajectory.npz"):
        path = tmp_path / name
        assert path.exists() and path.stat().st_size > 500, name
    saved = json.loads((tmp_path / "summary.json").read_text())
    assert saved["robot"] == "welding7" and saved["motors_margin_pct"] == 10.0
    assert saved["motors_ok"] == saved["motors_status"].startswith("ok")
    errors = {round(row["rate_hz"]): row for row in summary["seam_errors"]}
    assert set(errors) == {5000, 167}
    assert set(errors[5000]["torque_noise"]) == {f"q{i}" for i in range(1, 8)}
    # The fast loop follows the seam within a tenth of a millimetre and better than the report's rate.
    assert errors[5000]["path_error_max_mm"] < 0.1
    assert errors[5000]["path_error_rms_mm"] < errors[167]["path_error_rms_mm"]
    text = (tmp_path / "summary.md").read_text()
    assert "| 5000.00 Hz |" in text and "EXAMPLE" in text and "Required margin 10 %" in text
    motors_md = (tmp_path / "motors.md").read_text()
    for run in ("planned", "executed 5000 Hz", "executed 166.67 Hz"):
        assert f"{run}: margin RMS / peak / speed [%]" in motors_md
    # The viewer replays the demo's weld from its trajectory (compressed npz).
    robot = demo.load("welding7")
    motion = viewer.load_motion(tmp_path / "trajectory.npz", robot)
    data = np.load(tmp_path / "trajectory.npz")
    assert motion.q.shape == data["q"].shape == (len(data["t"]), 7)
    np.testing.assert_array_equal(motion.path, data["path"])
    assert motion.planned is not None and motion.points is not None
    assert "r166.67_tau" in data.files


def test_demo_margin_is_checked() -> None:
    with pytest.raises(ValueError, match=r"margin must be a percentage in \[0, 100\), got 100"):
        demo.run("/nonexistent/never-written", margin=100)
    with pytest.raises(SystemExit):
        cli.main(["demo", "--margin", "abc"])


def test_simulate_writes_its_own_folder_and_compressed_npz(tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert cli.SIMULATE_OUT == Path("out") / "simulate"
    code = cli.main(["simulate", "--duration", "1", "--no-plots"])
    assert code == 0
    out = tmp_path / "out" / "simulate"
    assert {p.name for p in out.iterdir()} == {"summary.md", "summary.json", "trajectory.npz"}
    assert not (tmp_path / "out" / "summary.md").exists()  # the demo's files in out/ are never touched
    import zipfile

    with zipfile.ZipFile(out / "trajectory.npz") as z:
        assert all(i.compress_type == zipfile.ZIP_DEFLATED for i in z.infolist())
    robot = demo.load("welding7")
    motion = viewer.load_motion(out / "trajectory.npz", robot)  # npz round trip into the viewer's loader
    data = np.load(out / "trajectory.npz")
    np.testing.assert_array_equal(motion.q, data["q"])
    np.testing.assert_array_equal(motion.t, data["t"])
    assert cli.main(["simulate", "--duration", "1", "--no-plots", "--csv", "--out", "csvrun"]) == 0
    csv = np.loadtxt(tmp_path / "csvrun" / "trajectory.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(csv[:, 1:8], np.load(tmp_path / "csvrun" / "trajectory.npz")["q"], rtol=1e-9)
