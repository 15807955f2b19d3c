"""The interactive viewer (the seed report's "GUI"): jog each joint, read the tool pose, play a motion.

    python -m armgen.runtime.plots.viewer [--robot welding7] [--q DEG,DEG,...] [--play trajectory.npz] [--autoplay]
                                    [--headless --out DIR [--frames N] [--gif]]

With a display it opens a Tk window: the robot drawn as its box links
(``armgen.runtime.plots.viz``; drag with the mouse to turn the view), one slider
per joint (the model's limits, degrees for revolute and mm for prismatic
joints), the tool pose in the base frame printed live (position in mm, roll /
pitch / yaw in degrees, ``R = Rz(yaw) Ry(pitch) Rx(roll)``), and, with a
motion loaded (``--play`` or *Open motion…*), play / pause, a time slider and
the tool path drawn as it grows. Keys: space plays or pauses, Home goes to
the start pose, Escape or Ctrl-Q quits.

A motion is an NPZ with arrays ``t`` (K,) [s] and ``q`` (K, n) [rad or m], the
``trajectory.npz`` that ``armgen simulate`` writes; optional arrays ``q_ref``
(K, n) (its tool path is drawn dashed as the plan), ``points`` (P, 3) [m]
(the seam's reference points), ``path`` (K, 3) [m] (the tool path followed;
default the tool positions of ``q``) and ``planned`` (K', 3) [m]. In Python::

    from armgen.runtime import viewer
    viewer.Viewer(robot, motion=viewer.motion_from_arrays(robot, t, q, points=pts)).run()
    viewer.view(robot, t=t, q=q)                      # the same; headless (no DISPLAY) it writes PNGs

Headless (``--headless``, ``headless=True``, or no ``DISPLAY``) it writes
images instead: one PNG per requested configuration (``--q``, repeatable;
default the start pose) and, with a motion, ``--frames`` PNGs at evenly
spaced times with the path followed so far (and the animation with
``--gif``).

``--trace`` prints one JSON line per event on stdout (``ready`` with the
window's and every slider's screen geometry, ``pose`` after each change,
``play``, ``pause``, ``played``, ``closed``): what the Xvfb test reads.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import sim
from ..core.robot import Robot, load
from . import viz

FPS = 25.0  # target redraw rate while playing [Hz]; frames are dropped to keep motion time = wall time
SPEEDS = ("0.25×", "0.5×", "1×", "2×", "4×")
DEFAULT_OUT = Path("out/viewer")


# ---------------------------------------------------------------------------
# Motions


@dataclass(frozen=True)
class Motion:
    """A motion to play: ``t`` (K,) [s] increasing, ``q`` (K, n) [rad or m]; optional ``path`` (K, 3) [m] the
    tool path followed (default: the tool positions of ``q``), ``planned`` (K', 3) [m] a planned path,
    ``points`` (P, 3) [m] the seam's reference points, all in the base frame; ``source`` where it came from."""

    t: np.ndarray
    q: np.ndarray
    path: np.ndarray
    planned: np.ndarray | None = None
    points: np.ndarray | None = None
    source: str = "arrays"

    @property
    def duration(self) -> float:
        """[s]"""
        return float(self.t[-1] - self.t[0])

    def index(self, time_s: float) -> int:
        """The sample shown at motion time ``time_s`` [s from the start]: the last one at or before it."""
        i = int(np.searchsorted(self.t, self.t[0] + time_s + 1e-12, side="right")) - 1
        return min(max(i, 0), len(self.t) - 1)


def motion_from_arrays(robot: Robot, t: Any, q: Any, *, q_ref: Any = None, path: Any = None, planned: Any = None,
                       points: Any = None, source: str = "arrays") -> Motion:
    """Check and package a motion (see ``Motion``); ``q_ref`` (K, n) gives ``planned`` as its tool path.

    Raises:
        ValueError: naming the array and the shape expected.
    """
    where = f"{source}: " if source != "arrays" else "viewer: "
    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    n = robot.dof
    if q.ndim != 2 or q.shape[1] != n or len(q) < 1:
        raise ValueError(f"{where}q has shape {q.shape}, expected (K, {n}) joint values of {robot.name} [rad or m]")
    if t.shape != (len(q),):
        raise ValueError(f"{where}t has shape {t.shape}, expected ({len(q)},) [s], one time per row of q")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q))):
        raise ValueError(f"{where}t and q must be finite")
    if len(t) > 1 and not np.all(np.diff(t) > 0):
        raise ValueError(f"{where}t must be strictly increasing [s]")

    def positions(name: str, a: Any, rows: int | None = None) -> np.ndarray | None:
        if a is None:
            return None
        a = np.asarray(a, dtype=float)
        if a.ndim != 2 or a.shape[1] != 3 or (rows is not None and len(a) != rows):
            want = f"({rows}, 3)" if rows is not None else "(P, 3)"
            raise ValueError(f"{where}{name} has shape {a.shape}, expected {want} positions in the base frame [m]")
        return a

    followed = positions("path", path, len(q))
    if followed is None:
        followed = robot.tool_pose(q).reshape(len(q), 4, 4)[:, :3, 3]
    plan = positions("planned", planned)
    if plan is None and q_ref is not None:
        q_ref = np.asarray(q_ref, dtype=float)
        if q_ref.shape != q.shape:
            raise ValueError(f"{where}q_ref has shape {q_ref.shape}, expected {q.shape} like q")
        plan = robot.tool_pose(q_ref).reshape(len(q), 4, 4)[:, :3, 3]
    return Motion(t, q, followed, plan, positions("points", points), source)


def load_motion(file: str | Path, robot: Robot) -> Motion:
    """A motion from an NPZ (``t``, ``q``; optional ``q_ref``, ``path``, ``planned``, ``points``,
    ``joint_names``): the format ``armgen simulate`` writes (``trajectory.npz``).

    Raises:
        FileNotFoundError, ValueError: naming the file and what is wrong with it.
    """
    file = Path(file)
    if not file.exists():
        raise FileNotFoundError(f"{file}: no such motion file")
    try:
        data = np.load(file, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise ValueError(f"{file}: not an NPZ file ({exc})") from None
    with data:
        missing = [k for k in ("t", "q") if k not in data.files]
        if missing:
            raise ValueError(f"{file}: missing array(s) {', '.join(missing)} (expected t (K,) [s] and q (K, n) "
                             f"[rad or m], as `armgen simulate` writes; has {', '.join(data.files) or 'none'})")
        if "joint_names" in data.files:
            names = [str(s) for s in data["joint_names"]]
            if names != robot.joint_names:
                raise ValueError(f"{file}: joint_names {names} are not {robot.name}'s {robot.joint_names}")
        arrays = {k: data[k] for k in ("q_ref", "path", "planned", "points") if k in data.files}
        return motion_from_arrays(robot, data["t"], data["q"], source=str(file), **arrays)


# ---------------------------------------------------------------------------
# Units


def display_scale(robot: Robot) -> np.ndarray:
    """Per joint: SI [rad or m] → slider units [deg or mm]."""
    return np.array([1000.0 if j.type == "prismatic" else 180.0 / math.pi for j in robot.joints])


def slider_range(robot: Robot) -> list[tuple[float, float]]:
    """Per joint the slider's (from, to) [deg or mm]: the model's limits, ±180° or ±1000 mm where infinite."""
    out = []
    for j, s in zip(robot.joints, display_scale(robot), strict=True):
        default = 180.0 if j.type == "revolute" else 1000.0
        lo = j.lower * s if math.isfinite(j.lower) else -default
        hi = j.upper * s if math.isfinite(j.upper) else default
        out.append((float(lo), float(hi)))
    return out


def parse_q(text: str, robot: Robot) -> np.ndarray:
    """``"0,-30,60,-30,45,30,0"`` [deg or mm] → q [rad or m], checked against the limits; or the name of one of
    the model's configurations (``"home"``, ``robot.poses()``)."""
    poses = robot.poses()
    if text.strip() in poses:
        return np.array(poses[text.strip()], dtype=float)
    try:
        values = [float(v) for v in text.replace(" ", "").split(",") if v != ""]
    except ValueError:
        names = ", ".join(poses)
        raise ValueError(f"--q {text!r}: expected {robot.dof} comma-separated numbers [deg or mm] or a "
                         f"configuration name ({names})") from None
    if len(values) != robot.dof:
        raise ValueError(f"--q {text!r}: {len(values)} values, {robot.name} has {robot.dof} joints")
    for (lo, hi), v, name in zip(slider_range(robot), values, robot.joint_names, strict=True):
        if not lo - 1e-9 <= v <= hi + 1e-9:
            raise ValueError(f"--q {text!r}: {name} = {v:g} is outside its limits [{lo:g}, {hi:g}]")
    return np.array(values) / display_scale(robot)


def has_display() -> bool:
    """True when an X display is named (``$DISPLAY``): Tk needs one."""
    return bool(os.environ.get("DISPLAY"))


# ---------------------------------------------------------------------------
# Headless


def render_images(robot: Robot, out: str | Path = DEFAULT_OUT, configs: Sequence[np.ndarray] = (),
                  motion: Motion | None = None, *, frames: int = 4, gif: bool = False) -> list[Path]:
    """The viewer without a display: ``pose_<k>.png`` per configuration in ``configs`` (q [rad or m]; default
    the start pose when there is no motion), and with a ``motion`` ``motion_<k>.png`` at ``frames`` evenly
    spaced times (the path followed so far drawn), plus ``motion.gif`` when ``gif``. Returns the paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    if not configs and motion is None:
        configs = [sim.default_home(robot)]
    scene_kw = {} if motion is None else {"path": motion.path, "planned": motion.planned, "points": motion.points}
    for k, q in enumerate(configs, start=1):
        s = viz.Scene(robot, q, bounds="workspace", dpi=100,
                      title=f"{robot.name}: q = [{', '.join(f'{v:.1f}' for v in q * display_scale(robot))}]",
                      **scene_kw)
        s.show_path(None)
        written.append(s.save(out / f"pose_{k}.png"))
    if motion is not None:
        s = viz.Scene(robot, motion.q[0], bounds="workspace", dpi=100, **scene_kw)
        for k, time_s in enumerate(np.linspace(0.0, motion.duration, max(1, frames)), start=1):
            i = motion.index(float(time_s))
            s.set_configuration(motion.q[i])
            s.show_path(i)
            s.title.set_text(f"{robot.name}: {Path(motion.source).name}, t = {motion.t[i] - motion.t[0]:.2f} s")
            written.append(s.save(out / f"motion_{k}.png"))
        if gif:
            anim = viz.animate(robot, motion.q, t=motion.t, out=out / "motion.gif", path=motion.path,
                               planned=motion.planned, points=motion.points, bounds="workspace", mp4=False)
            written += anim.files
    return written


# ---------------------------------------------------------------------------
# The Tk window


class Viewer:
    """The interactive viewer window (Tk, with the matplotlib scene embedded through ``FigureCanvasTkAgg``).

    Args:
        robot: the loaded robot.
        q: the start pose [rad or m] (default ``sim.default_home``, or the motion's first sample).
        motion: a motion to play (``load_motion``, ``motion_from_arrays``); *Open motion…* loads one too.
        trace: print JSON events on stdout (see the module doc).
        size: the drawing's size [in] at ``dpi``.

    Raises:
        tkinter.TclError: no display could be opened.
    """

    def __init__(self, robot: Robot, q: np.ndarray | None = None, motion: Motion | None = None, *,
                 trace: bool = False, size: tuple[float, float] = (6.6, 6.6), dpi: float = 90.0) -> None:
        import tkinter as tk

        from matplotlib.backends.backend_tkagg import FigureCanvasTkAgg
        from matplotlib.figure import Figure

        self.tk = tk
        self.robot = robot
        self.trace = trace
        self.motion = motion
        self.scale = display_scale(robot)
        self.ranges = slider_range(robot)
        self.resolution = 0.1  # slider step [deg or mm]
        start = q if q is not None else (motion.q[0] if motion is not None else sim.default_home(robot))
        self.home = np.asarray(start, dtype=float).copy()
        self.q = self.home.copy()
        self.playing = False
        self.index = 0  # the motion sample shown
        self._play_start = (0.0, 0.0)  # (wall clock, motion time) when play began
        self._after: str | None = None

        root = tk.Tk()
        self.root = root
        root.title(f"armgen viewer - {robot.name}")
        root.configure(background="white")
        root.protocol("WM_DELETE_WINDOW", self.close)
        for key in ("<Escape>", "<Control-q>"):
            root.bind(key, lambda _e: self.close())
        root.bind("<space>", lambda _e: self.toggle_play())
        root.bind("<Home>", lambda _e: self.go_home())

        left = tk.Frame(root, background="white")
        left.pack(side=tk.LEFT, fill=tk.BOTH, expand=True)
        self.fig = Figure(figsize=size, dpi=dpi, facecolor=viz.BACKGROUND)
        self.canvas = FigureCanvasTkAgg(self.fig, master=left)
        self.scene: viz.Scene
        self.canvas.get_tk_widget().pack(fill=tk.BOTH, expand=True)

        panel = tk.Frame(root, padx=10, pady=8)
        panel.pack(side=tk.RIGHT, fill=tk.Y)
        tk.Label(panel, text=f"{robot.name}: joints [deg, mm]", font=("TkDefaultFont", 10, "bold")).pack(anchor="w")
        self.vars: list[Any] = []
        self.sliders: list[Any] = []
        for i, (name, (lo, hi)) in enumerate(zip(robot.joint_names, self.ranges, strict=True)):
            row = tk.Frame(panel)
            row.pack(fill=tk.X)
            tk.Label(row, text=name, width=4, anchor="e").pack(side=tk.LEFT, anchor="s", pady=4)
            var = tk.DoubleVar(value=round(float(self.q[i] * self.scale[i]), 1))
            digits = len(str(int(max(abs(lo), abs(hi))))) + 1  # one decimal: the resolution
            scale = tk.Scale(row, from_=lo, to=hi, resolution=self.resolution, orient=tk.HORIZONTAL, length=250,
                             variable=var, command=self._on_slider, showvalue=True, digits=digits)
            scale.pack(side=tk.LEFT, fill=tk.X, expand=True)
            scale.bind("<ButtonPress-1>", lambda _e: self.pause())
            self.vars.append(var)
            self.sliders.append(scale)

        tk.Label(panel, text="tool pose (base frame)", font=("TkDefaultFont", 10, "bold")).pack(anchor="w",
                                                                                               pady=(10, 0))
        self.pos_text = tk.StringVar()
        self.rpy_text = tk.StringVar()
        tk.Label(panel, textvariable=self.pos_text, font=("TkFixedFont", 10), anchor="w").pack(fill=tk.X)
        tk.Label(panel, textvariable=self.rpy_text, font=("TkFixedFont", 10), anchor="w").pack(fill=tk.X)

        buttons = tk.Frame(panel)
        buttons.pack(fill=tk.X, pady=(8, 0))
        tk.Button(buttons, text="Home", command=self.go_home).pack(side=tk.LEFT)
        tk.Button(buttons, text="Save PNG…", command=self._save_dialog).pack(side=tk.LEFT, padx=4)

        tk.Label(panel, text="motion", font=("TkDefaultFont", 10, "bold")).pack(anchor="w", pady=(10, 0))
        self.motion_text = tk.StringVar()
        tk.Label(panel, textvariable=self.motion_text, anchor="w", justify=tk.LEFT, wraplength=300).pack(fill=tk.X)
        controls = tk.Frame(panel)
        controls.pack(fill=tk.X)
        tk.Button(controls, text="Open motion…", command=self._open_dialog).pack(side=tk.LEFT)
        self.play_button = tk.Button(controls, text="Play", width=6, command=self.toggle_play)
        self.play_button.pack(side=tk.LEFT, padx=4)
        self.speed = tk.StringVar(value="1×")
        tk.OptionMenu(controls, self.speed, *SPEEDS).pack(side=tk.LEFT)
        self.time_var = tk.DoubleVar(value=0.0)
        self.time_slider = tk.Scale(panel, from_=0.0, to=1.0, resolution=0.01, orient=tk.HORIZONTAL, length=290,
                                    variable=self.time_var, command=self._on_time, label="t [s]", digits=4)
        self.time_slider.pack(fill=tk.X)
        self.time_slider.bind("<ButtonPress-1>", lambda _e: self.pause())
        self.status = tk.StringVar(value="drag a slider to jog a joint; drag the drawing to turn the view")
        tk.Label(panel, textvariable=self.status, anchor="w", justify=tk.LEFT, wraplength=300,
                 foreground="#555").pack(fill=tk.X, pady=(10, 0))
        self._set_motion(motion, jump=q is None)
        self._show()

    # -- helpers

    def _motion_kw(self) -> dict[str, Any]:
        m = self.motion
        return {} if m is None else {"path": m.path, "planned": m.planned, "points": m.points}

    def _emit(self, event: str, **fields: Any) -> None:
        if self.trace:
            print(json.dumps({"event": event, **fields}), flush=True)

    def _set_motion(self, motion: Motion | None, jump: bool = True) -> None:
        """Take ``motion`` (None: none) and rebuild the drawing for its paths; ``jump``: go to its first sample."""
        self.pause()
        self.motion = motion
        self.index = 0
        if motion is not None and jump:
            self.q = motion.q[0].copy()
            self._set_sliders(self.q)
        self.fig.clear()
        self.scene = viz.Scene(self.robot, self.q, fig=self.fig, bounds="workspace", show_pose=False,
                               **self._motion_kw())
        self.scene.show_path(0 if motion is not None else None)
        self.time_var.set(0.0)
        if motion is None:
            self.motion_text.set("none loaded (an NPZ with t, q: `armgen simulate` writes trajectory.npz)")
            self.time_slider.configure(state="disabled")
            self.play_button.configure(state="disabled")
            return
        self.motion_text.set(f"{Path(motion.source).name}: {len(motion.t)} samples, {motion.duration:.2f} s")
        self.time_slider.configure(state="normal", to=max(motion.duration, 0.01))
        self.play_button.configure(state="normal")

    def _show(self) -> None:
        """Move the drawing to ``self.q``, print the pose, schedule a redraw."""
        self.scene.set_configuration(self.q)
        T = self.scene.base_T_tool
        p, r = 1000.0 * T[:3, 3], np.degrees(viz.rpy_from_matrix(T))
        self.pos_text.set(f"x {p[0]:8.1f}  y {p[1]:8.1f}  z {p[2]:8.1f} mm")
        self.rpy_text.set(f"roll {r[0]:6.1f}  pitch {r[1]:6.1f}  yaw {r[2]:6.1f} deg")
        self.canvas.draw_idle()
        self._emit("pose", q=[round(float(v), 4) for v in self.q * self.scale], xyz_mm=[round(float(v), 3) for v in p],
                   rpy_deg=[round(float(v), 3) for v in r], t=self._motion_time())

    def _motion_time(self) -> float | None:
        return None if self.motion is None else round(float(self.motion.t[self.index] - self.motion.t[0]), 4)

    def _set_sliders(self, q: np.ndarray) -> None:
        for var, v, s in zip(self.vars, q, self.scale, strict=True):
            var.set(round(float(v * s), 1))

    # -- callbacks

    def _on_slider(self, _value: str) -> None:
        if self.playing:
            return
        values = np.array([var.get() for var in self.vars])
        if np.max(np.abs(values - self.q * self.scale)) <= 0.5 * self.resolution + 1e-9:
            return  # the slider only shows what was set programmatically
        self.q = values / self.scale
        self._show()

    def _on_time(self, _value: str) -> None:
        if self.playing or self.motion is None:
            return
        i = self.motion.index(float(self.time_var.get()))
        if i != self.index:
            self.seek(i)

    def seek(self, index: int) -> None:
        """Show motion sample ``index`` (the robot, the sliders, the path so far)."""
        if self.motion is None:
            return
        self.index = int(index)
        self.q = self.motion.q[self.index].copy()
        self._set_sliders(self.q)
        self.scene.show_path(self.index)
        self._show()

    def go_home(self) -> None:
        """Back to the start pose."""
        self.pause()
        self.q = self.home.copy()
        self._set_sliders(self.q)
        self._show()

    def toggle_play(self) -> None:
        """Play from the time slider's time (from the start once at the end), or pause."""
        if self.playing:
            self.pause()
        else:
            self.play()

    def play(self) -> None:
        if self.motion is None or self.playing:
            return
        t0 = float(self.motion.t[self.index] - self.motion.t[0])
        if self.index >= len(self.motion.t) - 1:
            t0 = 0.0
        self.playing = True
        self.play_button.configure(text="Pause")
        self._play_start = (time.perf_counter(), t0)
        self._emit("play", t=t0)
        self._tick()

    def pause(self) -> None:
        if not self.playing:
            return
        self.playing = False
        self.play_button.configure(text="Play")
        if self._after is not None:
            self.root.after_cancel(self._after)
            self._after = None
        self._emit("pause", t=self._motion_time())

    def _tick(self) -> None:
        if not self.playing or self.motion is None:
            return
        wall0, t0 = self._play_start
        speed = float(self.speed.get().rstrip("×"))
        now = t0 + (time.perf_counter() - wall0) * speed
        self.index = self.motion.index(now)
        self.q = self.motion.q[self.index].copy()
        self._set_sliders(self.q)
        self.time_var.set(round(float(self.motion.t[self.index] - self.motion.t[0]), 2))
        self.scene.show_path(self.index)
        self._show()
        if self.index >= len(self.motion.t) - 1:
            self.playing = False
            self.play_button.configure(text="Play")
            self._after = None
            self._emit("played", t=self._motion_time(), q=[round(float(v), 4) for v in self.q * self.scale])
            return
        self._after = self.root.after(int(1000 / FPS), self._tick)

    def _open_dialog(self) -> None:
        from tkinter import filedialog, messagebox

        name = filedialog.askopenfilename(title="Open a motion", filetypes=[("NPZ motion", "*.npz"), ("all", "*")])
        if not name:
            return
        try:
            self._set_motion(load_motion(name, self.robot))
            self._show()
        except (OSError, ValueError) as exc:
            messagebox.showerror("armgen viewer", str(exc))

    def _save_dialog(self) -> None:
        from tkinter import filedialog

        name = filedialog.asksaveasfilename(title="Save the drawing", defaultextension=".png",
                                            filetypes=[("PNG", "*.png"), ("SVG", "*.svg")])
        if name:
            self.scene.save(name)
            self.status.set(f"saved {name}")

    def layout(self) -> dict[str, Any]:
        """Screen geometry (root-window pixels) of the window, the drawing, each slider and its knob, and the
        play button: for tests that drive the window as a person would."""

        def box(w: Any) -> dict[str, int]:
            return {"x": w.winfo_rootx(), "y": w.winfo_rooty(), "width": w.winfo_width(), "height": w.winfo_height()}

        sliders = []
        for name, s in zip(self.robot.joint_names, self.sliders, strict=True):
            kx, ky = s.coords()
            sliders.append({"name": name, **box(s), "from": float(s.cget("from")), "to": float(s.cget("to")),
                            "value": float(s.get()), "knob": [s.winfo_rootx() + int(kx), s.winfo_rooty() + int(ky)]})
        return {"window": box(self.root), "canvas": box(self.canvas.get_tk_widget()), "sliders": sliders,
                "play": box(self.play_button)}

    def close(self) -> None:
        """Close the window (ends ``run``)."""
        self.pause()
        self._emit("closed")
        self.root.quit()
        self.root.destroy()

    def run(self, *, autoplay: bool = False, exit_after: float | None = None) -> None:
        """The Tk main loop: returns when the window is closed (or after ``exit_after`` [s])."""
        self.root.update_idletasks()
        self.canvas.draw()

        def ready() -> None:
            self._emit("ready", **self.layout())
            if autoplay:
                self.play()

        self.root.after(200, ready)
        if exit_after is not None:
            self.root.after(int(1000 * exit_after), self.close)
        self.root.mainloop()


def view(robot: Robot, q: np.ndarray | None = None, *, t: Any = None, motion_q: Any = None,
         npz: str | Path | None = None, motion: Motion | None = None, headless: bool | None = None,
         out: str | Path = DEFAULT_OUT, configs: Sequence[np.ndarray] = (), points: Any = None,
         autoplay: bool = False) -> list[Path]:
    """Open the viewer, or write its images when ``headless`` (default: when there is no ``DISPLAY``).

    The motion comes from ``motion``, an ``npz`` file, or arrays ``t`` (K,) [s] and ``motion_q`` (K, n)
    [rad or m] (with seam ``points`` (P, 3) [m]). Returns the images written (none with a window).
    """
    if motion is None and npz is not None:
        motion = load_motion(npz, robot)
    elif motion is None and motion_q is not None:
        motion = motion_from_arrays(robot, t, motion_q, points=points)
    if headless is None:
        headless = not has_display()
    if headless:
        return render_images(robot, out, list(configs) or ([q] if q is not None else []), motion)
    Viewer(robot, q if q is not None else (configs[0] if configs else None), motion).run(autoplay=autoplay)
    return []


# ---------------------------------------------------------------------------
# Command line


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m armgen.runtime.plots.viewer``: see the module doc. Exit 0, or 2 on bad arguments/files."""
    parser = argparse.ArgumentParser(prog="python -m armgen.runtime.plots.viewer",
                                     description="Jog the robot's joints, read the tool pose, play a motion.")
    parser.add_argument("--robot", default="welding7", help="a shipped robot or a generated folder (welding7)")
    parser.add_argument("--q", action="append", default=[], metavar="DEG,DEG,...|NAME",
                        help="a configuration [deg, mm for prismatic] or the name of one in the model file "
                             "(home, ...); the start pose, or one image each headless")
    parser.add_argument("--play", type=Path, metavar="FILE.npz", help="a motion: t (K,) [s], q (K, n) [rad or m]")
    parser.add_argument("--autoplay", action="store_true", help="start playing the motion at once")
    parser.add_argument("--headless", action="store_true", help="write images instead of opening a window")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"headless output folder ({DEFAULT_OUT})")
    parser.add_argument("--frames", type=int, default=4, help="headless: images of the motion (4)")
    parser.add_argument("--gif", action="store_true", help="headless: also write the motion's animation")
    parser.add_argument("--trace", action="store_true", help="print JSON events on stdout (for tests)")
    parser.add_argument("--exit-after", type=float, metavar="S", help="close the window after S seconds")
    args = parser.parse_args(argv)
    try:
        robot = load(args.robot)
        configs = [parse_q(text, robot) for text in args.q]
        motion = load_motion(args.play, robot) if args.play is not None else None
    except (OSError, ValueError) as exc:
        print(f"viewer: {exc}", file=sys.stderr)
        return 2
    headless = args.headless or not has_display()
    if not headless:
        import tkinter

        try:
            window = Viewer(robot, configs[0] if configs else None, motion, trace=args.trace)
        except tkinter.TclError as exc:
            print(f"viewer: no window ({exc}); writing images to {args.out} instead", file=sys.stderr)
            headless = True
        else:
            window.run(autoplay=args.autoplay, exit_after=args.exit_after)
            return 0
    elif not args.headless:
        print(f"viewer: no DISPLAY; writing images to {args.out} instead", file=sys.stderr)
    for path in render_images(robot, args.out, configs, motion, frames=args.frames, gif=args.gif):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
