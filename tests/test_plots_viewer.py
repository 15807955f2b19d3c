"""The interactive viewer (armgen.runtime.plots.viewer), tested as a person would use it: a real Tk window on a
virtual X screen (Xvfb, started here on a free display), a screenshot that must show the robot, a joint slider
dragged with the mouse (xdotool), a motion played with the Play button. Plus the headless mode and the
motion files.

Needs Debian's ``xvfb`` and ``xdotool`` (``apt-get install -y xvfb xdotool``); those tests are skipped with
that reason when they are missing. Screenshots use Pillow's ``ImageGrab`` (XCB, in Pillow's wheels).
"""

from __future__ import annotations

import json
import os
import queue
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("matplotlib")
pytest.importorskip("PIL")
from armgen.runtime import cli, sim, viewer
from PIL import Image

from tests.test_plots_viz import HOME, link_mask

ROOT = Path(__file__).resolve().parents[1]
INSTALL = "apt-get install -y xvfb xdotool"


@pytest.fixture(scope="module")
def robot(welding7):
    return welding7["c"]


def write_motion(path: Path, seconds: float = 1.5, rate: float = 500.0) -> tuple[np.ndarray, np.ndarray]:
    """A smooth motion from HOME, saved as the NPZ ``armgen simulate`` writes (t, q, q_ref, joint_names)."""
    t = np.arange(int(seconds * rate) + 1) / rate
    s = 0.5 - 0.5 * np.cos(np.pi * t / seconds)  # 0 → 1, at rest at both ends
    q = HOME + s[:, None] * np.radians([70.0, 10.0, -20.0, 10.0, 30.0, 20.0, 45.0])
    np.savez(path, t=t, q=q, q_ref=q, joint_names=np.array([f"q{i + 1}" for i in range(7)]))
    return t, q


# ---------------------------------------------------------------------------
# Under Xvfb


def _can_grab() -> bool:
    try:
        from PIL import ImageGrab, features  # noqa: F401

        return bool(features.check("xcb"))
    except ImportError:
        return False


@pytest.fixture(scope="module")
def display() -> Iterator[str]:
    """A fresh Xvfb server (1280×900, 24 bit) on a display number it picks itself (``-displayfd``)."""
    if shutil.which("Xvfb") is None:
        pytest.skip(f"Xvfb is not installed ({INSTALL})")
    if not _can_grab():
        pytest.skip("Pillow was built without XCB: ImageGrab cannot take an X screenshot")
    pytest.importorskip("tkinter", reason="this Python has no tkinter: the viewer needs Tk")

    read, write = os.pipe()
    server = subprocess.Popen(["Xvfb", "-displayfd", str(write), "-screen", "0", "1280x900x24", "-nolisten", "tcp",
                               "-noreset"], pass_fds=[write], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(write)
    number = b""
    deadline = time.monotonic() + 15
    try:
        while not number.endswith(b"\n") and time.monotonic() < deadline:
            chunk = os.read(read, 16)
            if not chunk:
                break
            number += chunk
    finally:
        os.close(read)
    if not number.strip().isdigit():
        server.kill()
        pytest.fail(f"Xvfb did not report a display (rc {server.poll()})")
    try:
        yield f":{number.decode().strip()}"
    finally:
        server.terminate()
        try:
            server.wait(5)
        except subprocess.TimeoutExpired:
            server.kill()


class ViewerProcess:
    """``python -m armgen.runtime.plots.viewer --trace`` on ``display``; its JSON events arrive on a queue."""

    def __init__(self, display: str, *args: str) -> None:
        self.env = {**os.environ, "DISPLAY": display}
        self.proc = subprocess.Popen([sys.executable, "-m", "armgen.runtime.plots.viewer", "--trace", "--exit-after",
                                      "60", *args], cwd=ROOT, env=self.env, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True)
        self.events: queue.Queue[dict[str, Any]] = queue.Queue()
        self.seen: list[dict[str, Any]] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            try:
                self.events.put(json.loads(line))
            except json.JSONDecodeError:
                pass

    def wait_for(self, event: str, pred: Callable[[dict[str, Any]], bool] = lambda e: True,
                 timeout: float = 20.0) -> dict[str, Any]:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                e = self.events.get(timeout=0.2)
            except queue.Empty:
                if self.proc.poll() is not None:
                    break
                continue
            self.seen.append(e)
            if e["event"] == event and pred(e):
                return e
        err = self.proc.stderr.read() if self.proc.poll() is not None and self.proc.stderr else ""
        raise AssertionError(f"no {event!r} event in {timeout} s; seen {[e['event'] for e in self.seen]}; {err}")

    def xdotool(self, *args: str) -> None:
        subprocess.run(["xdotool", *args], env=self.env, check=True, timeout=10)

    def screenshot(self) -> np.ndarray:
        from PIL import ImageGrab

        return np.asarray(ImageGrab.grab(xdisplay=self.env["DISPLAY"]).convert("RGB"))

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()


def crop(image: np.ndarray, box: dict[str, int]) -> np.ndarray:
    return image[box["y"]:box["y"] + box["height"], box["x"]:box["x"] + box["width"]]


def test_viewer_under_xvfb(display, robot, tmp_path):
    """Screenshot shows the robot in the drawing (link-coloured pixels there, none in the control panel);
    dragging q1's slider knob turns the robot, the printed tool pose is the forward kinematics of the new q;
    Play runs the loaded motion to its last sample; Escape closes the window."""
    if shutil.which("xdotool") is None:
        pytest.skip(f"xdotool is not installed ({INSTALL})")
    t, q = write_motion(tmp_path / "motion.npz")
    home = ",".join(f"{v:g}" for v in np.degrees(HOME))
    v = ViewerProcess(display, "--robot", "welding7", "--q", home, "--play", str(tmp_path / "motion.npz"))
    try:
        ready = v.wait_for("ready", timeout=30)
        time.sleep(0.3)
        shot = v.screenshot()
        Image.fromarray(shot).save(tmp_path / "viewer.png")
        canvas, window = ready["canvas"], ready["window"]
        assert canvas["width"] > 400 and canvas["height"] > 400
        in_canvas = link_mask(crop(shot, canvas))
        assert in_canvas.sum() > 1500, f"only {in_canvas.sum()} link-coloured pixels in the drawing"
        panel = {"x": canvas["x"] + canvas["width"], "y": window["y"],
                 "width": window["x"] + window["width"] - canvas["x"] - canvas["width"], "height": window["height"]}
        assert link_mask(crop(shot, panel)).sum() < 50
        slider = ready["sliders"][0]
        assert slider["name"] == "q1" and slider["from"] == -180.0 and slider["to"] == 180.0
        assert slider["value"] == pytest.approx(0.0)
        assert [s["value"] for s in ready["sliders"]] == pytest.approx(np.degrees(HOME), abs=0.051)

        # Drag q1's knob 80 px to the right, as a person would.
        x, y = slider["knob"]
        v.xdotool("mousemove", str(x), str(y), "mousedown", "1", "mousemove", str(x + 40), str(y),
                  "mousemove", str(x + 80), str(y), "mouseup", "1")
        pose = v.wait_for("pose", lambda e: e["q"][0] > 20.0)
        time.sleep(0.5)
        q_rad = np.array(pose["q"]) * np.pi / 180.0
        assert np.allclose(q_rad[1:], HOME[1:], atol=1e-3)
        T = robot.tool_pose(q_rad)
        assert pose["xyz_mm"] == pytest.approx(1000.0 * T[:3, 3], abs=0.01)
        turned = v.screenshot()
        Image.fromarray(turned).save(tmp_path / "viewer_jogged.png")
        after = link_mask(crop(turned, canvas))
        assert after.sum() > 1500 and (after ^ in_canvas).sum() > 500, "the drawing did not change"

        # Play the motion with the Play button; it ends on the motion's last sample.
        play = ready["play"]
        v.xdotool("mousemove", str(play["x"] + play["width"] // 2), str(play["y"] + play["height"] // 2),
                  "click", "1")
        v.wait_for("play")
        done = v.wait_for("played", timeout=20)
        assert done["t"] == pytest.approx(t[-1])
        assert done["q"] == pytest.approx(np.degrees(q[-1]), abs=1e-3)

        v.xdotool("key", "Escape")
        v.wait_for("closed", timeout=10)
        assert v.proc.wait(10) == 0
    finally:
        v.stop()


# ---------------------------------------------------------------------------
# Headless


def test_headless_writes_one_png_per_configuration_and_motion_frames(robot, tmp_path):
    write_motion(tmp_path / "motion.npz")
    out = tmp_path / "images"
    argv = ["--headless", "--out", str(out), "--q", "0,-30,60,-30,45,30,0", "--q", "60,-45,30,45,-30,20,90",
            "--play", str(tmp_path / "motion.npz"), "--frames", "3"]
    assert viewer.main(argv) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == ["motion_1.png", "motion_2.png", "motion_3.png", "pose_1.png", "pose_2.png"]
    masks = {}
    for p in out.iterdir():
        assert p.stat().st_size > 10_000
        masks[p.name] = link_mask(np.asarray(Image.open(p).convert("RGB")))
        assert masks[p.name].sum() > 800, p.name
    assert (masks["pose_1.png"] ^ masks["pose_2.png"]).sum() > 500
    assert (masks["motion_1.png"] ^ masks["motion_3.png"]).sum() > 300


def test_no_display_falls_back_to_images(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    run = subprocess.run([sys.executable, "-m", "armgen.runtime.plots.viewer", "--out", str(tmp_path)], cwd=ROOT,
                         env=env, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert "no DISPLAY" in run.stderr
    assert (tmp_path / "pose_1.png").stat().st_size > 10_000
    assert run.stdout.strip() == str(tmp_path / "pose_1.png")


def test_view_api_headless(robot, tmp_path):
    t = np.linspace(0.0, 1.0, 101)
    q = HOME + t[:, None] * 0.2
    files = viewer.view(robot, t=t, motion_q=q, points=robot.tool_pose(q[::50])[:, :3, 3], headless=True,
                        out=tmp_path)
    assert [p.name for p in files] == [f"motion_{k}.png" for k in range(1, 5)]


# ---------------------------------------------------------------------------
# Motions and arguments


def test_simulate_trajectory_npz_loads(robot, tmp_path):
    """The NPZ ``armgen simulate`` writes is a motion the viewer plays; its q_ref becomes the planned path."""
    config = sim.ControlConfig(controller="computed-torque", control_rate=1000.0)
    _, q_ref, qd_ref, qdd_ref = sim.smooth_reference(robot, 0.5, 1000.0, HOME)
    result = sim.simulate(robot, config, q_ref, qd_ref, qdd_ref)
    npz, _ = cli.write_trajectory(result, robot, tmp_path)
    m = viewer.load_motion(npz, robot)
    assert m.q.shape == result.q.shape and np.array_equal(m.t, result.t)
    assert m.path.shape == (len(m.t), 3) and m.planned is not None and m.planned.shape == (len(m.t), 3)
    assert np.allclose(m.path[-1], robot.tool_pose(result.q[-1])[:3, 3])
    assert m.index(0.0) == 0 and m.index(10.0) == len(m.t) - 1
    assert m.t[m.index(0.25)] <= m.t[0] + 0.25 < m.t[m.index(0.25) + 1]


@pytest.mark.parametrize("arrays, message", [
    ({"t": np.arange(3.0)}, "missing array"),
    ({"t": np.arange(3.0), "q": np.zeros((3, 6))}, r"q has shape \(3, 6\), expected \(K, 7\)"),
    ({"t": np.arange(4.0), "q": np.zeros((3, 7))}, r"t has shape \(4,\), expected \(3,\)"),
    ({"t": np.array([0.0, 1.0, 1.0]), "q": np.zeros((3, 7))}, "strictly increasing"),
    ({"t": np.arange(3.0), "q": np.zeros((3, 7)), "joint_names": np.array(list("abcdefg"))}, "joint_names"),
    ({"t": np.arange(3.0), "q": np.zeros((3, 7)), "points": np.zeros((2, 2))}, r"points has shape \(2, 2\)"),
    ({"t": np.arange(3.0), "q": np.zeros((3, 7)), "q_ref": np.zeros((2, 7))}, "q_ref has shape"),
])
def test_bad_motion_files(robot, tmp_path, arrays, message):
    path = tmp_path / "bad.npz"
    np.savez(path, **arrays)
    with pytest.raises(ValueError, match=message) as info:
        viewer.load_motion(path, robot)
    assert str(path) in str(info.value)


def test_bad_arguments(robot, tmp_path, capsys):
    (tmp_path / "text.npz").write_text("not an npz")
    with pytest.raises(ValueError, match="not an NPZ"):
        viewer.load_motion(tmp_path / "text.npz", robot)
    with pytest.raises(FileNotFoundError, match="no such motion file"):
        viewer.load_motion(tmp_path / "missing.npz", robot)
    with pytest.raises(ValueError, match="6 values, welding7 has 7 joints"):
        viewer.parse_q("0,0,0,0,0,0", robot)
    with pytest.raises(ValueError, match=r"q2 = 175 is outside its limits \[-170, 170\]"):
        viewer.parse_q("0,175,0,0,0,0,0", robot)
    assert viewer.parse_q("0, -30, 60, -30, 45, 30, 0", robot) == pytest.approx(HOME)
    assert viewer.main(["--headless", "--out", str(tmp_path), "--q", "1,2"]) == 2
    assert "2 values" in capsys.readouterr().err
