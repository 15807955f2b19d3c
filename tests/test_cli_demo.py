"""The main job (``make demo``): every stage runs and writes what the README promises."""

from __future__ import annotations

import json

from armgen.runtime import demo


def test_demo_writes_the_weld_report(tmp_path) -> None:
    summary = demo.run(tmp_path, animation_fps=2.0)
    for name in ("summary.md", "summary.json", "motors.md", "motors.json", "robot.png", "weld_path.png",
                 "joints.png", "tracking.png", "weld.gif"):
        path = tmp_path / name
        assert path.exists() and path.stat().st_size > 500, name
    saved = json.loads((tmp_path / "summary.json").read_text())
    assert saved["robot"] == "welding7" and saved["motors_ok"]
    errors = {round(row["rate_hz"]): row for row in summary["seam_errors"]}
    assert set(errors) == {5000, 167}
    # The fast loop follows the seam within a tenth of a millimetre and better than the report's rate.
    assert errors[5000]["path_error_max_mm"] < 0.1
    assert errors[5000]["path_error_rms_mm"] < errors[167]["path_error_rms_mm"]
    text = (tmp_path / "summary.md").read_text()
    assert "| 5000.00 Hz |" in text and "EXAMPLE" in text
