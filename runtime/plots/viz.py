"""3D drawings of a robot as its box links, animations of a motion, joint plots.

    >>> from armgen.runtime import viz
    >>> viz.render(robot, q, points=seam_points, path=tool_xyz, out="out/robot.png")
    >>> viz.animate(robot, q_traj, rate=5000.0, out="out/weld.gif")      # + weld.mp4 where ffmpeg exists
    >>> viz.plot_joints(t, q_traj, qd_traj, tau, out="out/joints.png", robot=robot)

Frames and units: every position is in the **base frame** in metres (the
frame ``robot.tool_pose`` and ``robot.link_poses`` answer in). A link's box
(``manifest["model"]["joints"][i]["link"]["box"]``: ``size`` [m] along the
link-frame axes, ``center`` [m] in the link frame) is fixed to DH frame
``i + 1``; its 8 corners go to the base frame through
``base_T_link = robot.link_poses(q)[i]``. Links given by mass and centre of
mass only are drawn as a marker at the COM, massless links without a box as
a smaller one. Joint angles are radians (metres for prismatic joints) in the
API; plots show degrees (mm) like ``armgen.runtime.plots.timeseries``.

The drawing is a matplotlib ``Axes3D`` with equal aspect: one
``Poly3DCollection`` holds every box face (so matplotlib depth-sorts them
together), shaded by a fixed light in the base frame (Lambert, recomputed on
every update). A ``Scene`` keeps its artists; moving the robot only replaces
vertex arrays and face colours, which is what makes animations cheap.

matplotlib is imported only when something is drawn, on the Agg canvas (no
pyplot, no display), unless a caller hands a ``Figure`` of its own (the
interactive viewer embeds one in Tk). ``import armgen.runtime`` never imports
it.
"""

from __future__ import annotations

import math
import shutil
import subprocess
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import sim
from ..core.robot import Robot
from ..core.spatial import pose, rpy_from_matrix  # re-exported: viz.pose, viz.rpy_from_matrix
from . import timeseries

LINK_COLOR = "#e8772e"  # the boxes (the report's patches): an industrial orange
BASE_COLOR = "#5a5f66"  # the pedestal under DH frame 0
MARKER_COLOR = "#8a3d0c"  # links without a box: a marker at the COM
PATH_COLOR = "#1f5fbf"  # the tool path actually followed
PLANNED_COLOR = "#7f7f7f"  # a planned / reference tool path (dashed)
POINT_COLOR = "#12a150"  # the seam's reference points
BACKGROUND = "white"
LIGHT = (0.35, -0.55, 0.76)  # direction towards the light, base frame (left of and above the default camera)
AMBIENT = 0.5  # share of the colour that faces turned away from the light keep
PATH_DRAW_POINTS = 2000  # a drawn path keeps at most this many samples (plus the current one)
DEFAULT_FPS = 25.0

# Box corners: bit 0 → x, bit 1 → y, bit 2 → z (0: −size/2, 1: +size/2). Faces listed counter-clockwise
# seen from outside, so (v1 − v0) × (v2 − v0) is the outward normal.
BOX_CORNERS = np.array([[(i >> 0) & 1, (i >> 1) & 1, (i >> 2) & 1] for i in range(8)], dtype=float) - 0.5
BOX_FACES = np.array([[0, 4, 6, 2], [1, 3, 7, 5], [0, 1, 5, 4], [2, 6, 7, 3], [0, 2, 3, 1], [4, 5, 7, 6]])


# ---------------------------------------------------------------------------
# Geometry (numpy only)


def pose_text(base_T_tool: np.ndarray, sep: str = " | ") -> str:
    """``x 1400.0  y 0.0  z 800.0 mm | roll 0.0  pitch 90.0  yaw 0.0 deg``: the tool pose in the base frame
    (``sep`` between position and orientation: a newline for a narrow figure)."""
    p = 1000.0 * np.asarray(base_T_tool)[:3, 3]
    r = np.degrees(rpy_from_matrix(base_T_tool))
    return (f"x {p[0]:7.1f}  y {p[1]:7.1f}  z {p[2]:7.1f} mm{sep}"
            f"roll {r[0]:6.1f}  pitch {r[1]:6.1f}  yaw {r[2]:6.1f} deg")


def base_T_link0(robot: Robot) -> np.ndarray:
    """The model's base pose (DH frame 0 in the base frame), (4, 4)."""
    base = robot.manifest["model"].get("base") or {"xyz": (0, 0, 0), "rpy": (0, 0, 0)}
    return pose(base["xyz"], base["rpy"])


@dataclass(frozen=True)
class LinkShape:
    """How link ``index`` (0-based; fixed to DH frame ``index + 1``) is drawn.

    ``corners``: the box's 8 corners in the link frame [m], (8, 4) homogeneous, or None;
    ``size``: the box's edge lengths [m] along the link-frame axes, or None;
    ``com``: the centre of mass in the link frame [m]; ``mass`` [kg].
    """

    index: int
    corners: np.ndarray | None
    size: np.ndarray | None
    com: np.ndarray
    mass: float


def link_shapes(robot: Robot) -> list[LinkShape]:
    """Every link's box (or COM marker) from the manifest."""
    shapes = []
    for i, joint in enumerate(robot.manifest["model"]["joints"]):
        link = joint.get("link") or {}
        box = link.get("box")
        corners = size = None
        if box is not None:
            size = np.asarray(box["size"], dtype=float)
            corners = np.hstack([BOX_CORNERS * size + np.asarray(box["center"], dtype=float), np.ones((8, 1))])
        com = np.asarray(link.get("com") or (0.0, 0.0, 0.0), dtype=float)
        shapes.append(LinkShape(i, corners, size, com, float(link.get("mass") or 0.0)))
    return shapes


def _batch(robot: Robot, q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    shape = q.shape
    if q.ndim == 1:
        q = q[None, :]
    if q.ndim != 2 or q.shape[1] != robot.dof:
        raise ValueError(f"viz: q has shape {shape}, expected ({robot.dof},) or (K, {robot.dof}) - joint "
                         f"values of {robot.name} [rad or m]")
    if not np.all(np.isfinite(q)):
        raise ValueError("viz: q has non-finite values")
    return q


@dataclass(frozen=True)
class Geometry:
    """Everything the scene draws for K configurations, in the base frame [m].

    ``faces`` (K, F, 4, 3) box faces (F = 6 per box, boxes in link order);
    ``normals`` (K, F, 3) their outward unit normals; ``markers`` (K, M, 3) COM markers of the links
    without a box; ``origins`` (K, n + 2, 3) base, DH frames 0..n (the skeleton);
    ``tool`` (K, 4, 4) base_T_tool; ``axes`` (K, n, 2, 3) joint-axis segments.
    """

    faces: np.ndarray
    normals: np.ndarray
    markers: np.ndarray
    origins: np.ndarray
    tool: np.ndarray
    axes: np.ndarray


def geometry(robot: Robot, q: np.ndarray, shapes: Sequence[LinkShape] | None = None,
             axis_length: float = 0.15) -> Geometry:
    """The drawn geometry at one configuration ``q`` (n,) or a batch (K, n) [rad or m]: one batched C call to
    ``link_poses`` and one to ``tool_pose``, then numpy."""
    qb = _batch(robot, q)
    shapes = link_shapes(robot) if shapes is None else shapes
    T = robot.link_poses(qb).reshape(len(qb), robot.dof, 4, 4)  # base_T_link_i, i = 1..n
    boxes = [s for s in shapes if s.corners is not None]
    if boxes:
        idx = np.array([s.index for s in boxes])
        corners = np.stack([s.corners for s in boxes])  # (B, 8, 4)
        world = np.einsum("kbij,bvj->kbvi", T[:, idx, :3, :], corners)  # (K, B, 8, 3)
        faces = world[:, :, BOX_FACES, :].reshape(len(qb), 6 * len(boxes), 4, 3)
    else:
        faces = np.zeros((len(qb), 0, 4, 3))
    normals = np.cross(faces[:, :, 1] - faces[:, :, 0], faces[:, :, 2] - faces[:, :, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=-1, keepdims=True), 1e-15)
    plain = [s for s in shapes if s.corners is None]
    if plain:
        idx = np.array([s.index for s in plain])
        com = np.stack([np.append(s.com, 1.0) for s in plain])
        markers = np.einsum("kbij,bj->kbi", T[:, idx, :3, :], com)
    else:
        markers = np.zeros((len(qb), 0, 3))
    T0 = base_T_link0(robot)
    frames = np.concatenate([np.broadcast_to(T0, (len(qb), 1, 4, 4)), T], axis=1)  # DH frames 0..n
    origins = np.concatenate([np.zeros((len(qb), 1, 3)), frames[:, :, :3, 3]], axis=1)
    # Joint i moves about (slides along) z of DH frame i − 1 (standard) or of frame i (modified), through its origin.
    modified = robot.manifest["model"].get("convention", "standard") == "modified"
    carrier = frames[:, 1:] if modified else frames[:, :-1]
    z, o = carrier[:, :, :3, 2], carrier[:, :, :3, 3]
    axes = np.stack([o - axis_length * z, o + axis_length * z], axis=2)
    tool = robot.tool_pose(qb).reshape(len(qb), 4, 4)
    return Geometry(faces, normals, markers, origins, tool, axes)


def workspace_bounds(robot: Robot, samples: int = 1500, seed: int = 0, pad: float = 0.06) -> np.ndarray:
    """An axis-aligned box [m], (3, 2) rows (min, max), that holds the robot in every configuration: the
    extent of its boxes, frames and tool over ``samples`` seeded random configurations within the limits
    (±π where a revolute limit is infinite, ±1 m prismatic), padded by ``pad`` of the largest side."""
    lower, upper = robot.lower.copy(), robot.upper.copy()
    for i, j in enumerate(robot.joints):
        span = math.pi if j.type == "revolute" else 1.0
        lower[i] = lower[i] if math.isfinite(lower[i]) else -span
        upper[i] = upper[i] if math.isfinite(upper[i]) else span
    rng = np.random.default_rng(seed)
    q = rng.uniform(lower, upper, (samples, robot.dof))
    q = np.vstack([q, np.clip(np.zeros(robot.dof), lower, upper)])
    g = geometry(robot, q)
    pts = [g.faces.reshape(-1, 3), g.origins.reshape(-1, 3), g.tool[:, :3, 3]]
    return _bounds(np.vstack(pts), pad)


def _bounds(points: np.ndarray, pad: float, min_share: float = 0.5) -> np.ndarray:
    """The box (3, 2) around ``points`` (N, 3), padded by ``pad`` of its largest side, each side widened
    (about its middle) to at least ``min_share`` of the largest so that no axis is squashed flat."""
    points = points[np.all(np.isfinite(points), axis=1)]
    lo, hi = points.min(axis=0), points.max(axis=0)
    side = max(float(np.max(hi - lo)), 1e-3)
    mid, half = (lo + hi) / 2, np.maximum((hi - lo) / 2, min_share * side / 2)
    return np.stack([mid - half - pad * side, mid + half + pad * side], axis=1)


def _rgb(color: Any) -> np.ndarray:
    from matplotlib.colors import to_rgb

    return np.array(to_rgb(color))


def _shade(rgb: np.ndarray, normals: np.ndarray, light: np.ndarray) -> np.ndarray:
    """Per-face RGBA (F, 4): Lambert with ambient, two-sided (a face seen from behind is lit like its front)."""
    lam = np.abs(normals @ light)
    k = AMBIENT + (1.0 - AMBIENT) * lam
    out = np.empty((len(normals), 4))
    out[:, :3] = np.clip(rgb * k[:, None], 0.0, 1.0)
    out[:, 3] = 1.0
    return out


def _decimated(n_samples: int, max_points: int = PATH_DRAW_POINTS) -> np.ndarray:
    """Indices 0, s, 2s, … into a path of ``n_samples`` so that at most ``max_points`` are drawn."""
    step = max(1, -(-n_samples // max_points))
    return np.arange(0, n_samples, step)


def _path3(name: str, a: Any) -> np.ndarray | None:
    if a is None:
        return None
    a = np.asarray(a, dtype=float)
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"viz: {name} has shape {a.shape}, expected (K, 3) positions in the base frame [m]")
    return a


# ---------------------------------------------------------------------------
# The scene


def _add3d(ax: Any, collection: Any) -> None:
    """Add a 3D collection without letting it rescale the axes (matplotlib ≥ 3.10 autoscales by default and
    fails on an empty collection; older versions take no ``autolim``)."""
    try:
        ax.add_collection3d(collection, autolim=False)
    except TypeError:  # pragma: no cover - matplotlib < 3.10
        ax.add_collection3d(collection)


def _figure(size: tuple[float, float], dpi: float) -> Any:
    """A matplotlib Figure on the Agg canvas (no pyplot, no display)."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as exc:  # pragma: no cover - matplotlib is in the test extra
        raise ImportError("armgen.runtime.plots.viz: drawing needs matplotlib (pip install matplotlib)") from exc
    fig = Figure(figsize=size, dpi=dpi, facecolor=BACKGROUND)
    FigureCanvasAgg(fig)
    return fig


class Scene:
    """A robot drawn in a matplotlib 3D axes, ready to be moved.

    Args:
        robot: the loaded robot.
        q: the first configuration (n,) [rad or m]; default all zeros (clipped to the limits).
        fig: a Figure to draw into (e.g. one embedded in Tk); default a new Agg Figure of ``size`` [in], ``dpi``.
        bounds: the drawn region [m], (3, 2) rows (min, max) in the base frame; ``"workspace"`` (default:
            ``workspace_bounds``, fixed whatever the robot does) or ``"fit"`` (the robot at ``q`` with
            ``path``, ``planned`` and ``points``). The axes get equal aspect either way.
        colors: one colour per box link (default all ``LINK_COLOR``, alternately a little darker).
        joint_axes: draw each joint's axis as a dashed segment through its DH frame origin.
        tool_frame, base_frame: draw the tool / base frame as RGB (x, y, z) arrows.
        skeleton: a thin line through the base, the DH frame origins and the tool.
        pedestal: a flat plate under DH frame 0.
        path: the tool path actually followed, (K, 3) [m], drawn solid; ``show_path(k)`` grows it.
        planned: a planned / reference tool path, (K', 3) [m], drawn dashed, whole.
        points: the seam's reference points, (P, 3) [m], drawn as dots.
        title: a line at the top; ``show_pose``: the tool pose (mm, RPY deg) printed at the bottom.
        elev, azim: the camera [deg] (matplotlib's ``view_init``); zoom: matplotlib's box zoom.
    """

    def __init__(self, robot: Robot, q: Sequence[float] | np.ndarray | None = None, *, fig: Any = None,
                 size: tuple[float, float] = (6.4, 6.4), dpi: float = 100.0,
                 bounds: str | np.ndarray = "workspace", colors: Sequence[Any] | None = None,
                 joint_axes: bool = False, tool_frame: bool = True, base_frame: bool = True, skeleton: bool = True,
                 pedestal: bool = True, path: np.ndarray | None = None, planned: np.ndarray | None = None,
                 points: np.ndarray | None = None, title: str | None = None, show_pose: bool = True,
                 elev: float = 22.0, azim: float = -58.0, zoom: float = 1.05) -> None:
        from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

        self.robot = robot
        self.shapes = link_shapes(robot)
        self.fig = _figure(size, dpi) if fig is None else fig
        self.path = _path3("path", path)
        self.planned = _path3("planned", planned)
        self.points = _path3("points", points)
        if q is None:
            q = np.clip(np.zeros(robot.dof), robot.lower, robot.upper)
        self.q = _batch(robot, q)[0]
        self._light = np.asarray(LIGHT, dtype=float) / np.linalg.norm(LIGHT)
        g = geometry(robot, self.q, self.shapes)
        if isinstance(bounds, str):
            if bounds == "workspace":
                bounds = workspace_bounds(robot)
            elif bounds == "fit":
                pts = [g.faces.reshape(-1, 3), g.origins[0], g.tool[:, :3, 3], g.markers[0]]
                pts += [p for p in (self.path, self.planned, self.points) if p is not None]
                bounds = _bounds(np.vstack(pts), 0.08)
            else:
                raise ValueError(f"viz: bounds must be 'workspace', 'fit' or a (3, 2) array, got {bounds!r}")
        self.bounds = np.asarray(bounds, dtype=float)
        if self.bounds.shape != (3, 2):
            raise ValueError(f"viz: bounds has shape {self.bounds.shape}, expected (3, 2) rows (min, max) [m]")
        span = float(np.max(self.bounds[:, 1] - self.bounds[:, 0]))
        self.arrow = 0.08 * span  # frame arrows [m]

        ax = self.fig.add_subplot(projection="3d", computed_zorder=False)
        self.ax = ax
        ax.set_facecolor(BACKGROUND)
        ax.view_init(elev=elev, azim=azim)
        ax.set_xlim(*self.bounds[0])
        ax.set_ylim(*self.bounds[1])
        ax.set_zlim(*self.bounds[2])
        # Equal aspect: 1 m is as long on every axis. Zoomed a little past matplotlib's default margins.
        ax.set_box_aspect(tuple(self.bounds[:, 1] - self.bounds[:, 0]), zoom=zoom)
        ax.set_xlabel("x [m]", fontsize=8)
        ax.set_ylabel("y [m]", fontsize=8)
        ax.set_zlabel("z [m]", fontsize=8)
        ax.tick_params(labelsize=7, pad=0)
        for pane in (ax.xaxis.pane, ax.yaxis.pane, ax.zaxis.pane):
            pane.set_facecolor((0.96, 0.96, 0.97, 1.0))
        ax.margins(0)

        # Floor: a grid at the height of the base frame (z = 0), under everything.
        z0 = 0.0 if self.bounds[2, 0] <= 0.0 <= self.bounds[2, 1] else float(self.bounds[2, 0])
        xs = np.linspace(*self.bounds[0], 9)
        ys = np.linspace(*self.bounds[1], 9)
        grid = [[(x, ys[0], z0), (x, ys[-1], z0)] for x in xs] + [[(xs[0], y, z0), (xs[-1], y, z0)] for y in ys]
        _add3d(ax, Line3DCollection(grid, colors="0.82", linewidths=0.6, zorder=1))

        # Pedestal under DH frame 0 (fixed), then every box face of the links in one collection.
        thickness = [float(np.min(s.size)) for s in self.shapes if s.size is not None]
        th = float(np.median(thickness)) if thickness else 0.03 * span  # a typical link thickness [m]
        self._pedestal = np.zeros((0, 4, 3))
        if pedestal:  # a square plate 3 thicknesses wide, its top face on DH frame 0's x-y plane
            T0 = base_T_link0(robot)
            local = BOX_CORNERS * np.array([3 * th, 3 * th, 0.3 * th]) + [0, 0, -0.15 * th]
            world = (T0[:3, :3] @ local.T).T + T0[:3, 3]
            self._pedestal = world[BOX_FACES]
        n_boxes = sum(s.corners is not None for s in self.shapes)
        if colors is None:
            base = _rgb(LINK_COLOR)
            colors = [base * (1.0 if k % 2 == 0 else 0.86) for k in range(n_boxes)]
        if len(colors) != n_boxes:
            raise ValueError(f"viz: {len(colors)} colours for {n_boxes} box links")
        self._face_rgb = np.vstack([np.repeat(_rgb(BASE_COLOR)[None], len(self._pedestal), axis=0)]
                                   + [np.repeat(_rgb(c)[None], 6, axis=0) for c in colors])
        self.boxes = Poly3DCollection([], edgecolors=(0.2, 0.12, 0.05, 0.5), linewidths=0.4, zorder=3)
        _add3d(ax, self.boxes)

        (self.markers,) = ax.plot([], [], [], "o", color=MARKER_COLOR, markersize=7, zorder=4)
        (self.skeleton,) = ax.plot([], [], [], "-", color="0.25", lw=1.2, alpha=0.8, zorder=4,
                                   visible=skeleton)
        self.joint_axes = Line3DCollection([], colors="0.15", linestyles="--", linewidths=1.0, zorder=5)
        self.joint_axes.set_visible(joint_axes)
        _add3d(ax, self.joint_axes)
        rgb = ["#d62728", "#2ca02c", "#1f77b4"]
        self.tool_frame = Line3DCollection([], colors=rgb, linewidths=2.2, zorder=7)
        self.tool_frame.set_visible(tool_frame)
        _add3d(ax, self.tool_frame)
        base_arrows = [[(0, 0, 0), tuple(self.arrow * np.eye(3)[k])] for k in range(3)]
        self.base_frame = Line3DCollection(base_arrows, colors=rgb, linewidths=1.5, zorder=2)
        self.base_frame.set_visible(base_frame)
        _add3d(ax, self.base_frame)

        if self.planned is not None:
            d = self.planned[_decimated(len(self.planned))]
            ax.plot(d[:, 0], d[:, 1], d[:, 2], "--", color=PLANNED_COLOR, lw=1.0, zorder=5)
        (self.path_line,) = ax.plot([], [], [], "-", color=PATH_COLOR, lw=1.8, zorder=6)
        self._path_idx = _decimated(len(self.path)) if self.path is not None else np.zeros(0, dtype=int)
        if self.points is not None:
            p = self.points
            ax.plot(p[:, 0], p[:, 1], p[:, 2], "o", color=POINT_COLOR, markersize=5, markeredgecolor="k",
                    markeredgewidth=0.5, zorder=8)
        self.title = self.fig.text(0.02, 0.975, title or f"{robot.name}", fontsize=9, va="top")
        self.pose_label = self.fig.text(0.02, 0.015, "", fontsize=8, family="monospace", visible=show_pose)
        # A figure narrower than the one-line pose (~90 monospace characters at 8 pt, 6.5 in) gets it in two
        # lines, above the bottom margin's axis labels rather than over them.
        self._pose_sep = " | " if self.fig.get_figwidth() >= 6.5 else "\n     "
        bottom = 0.04 if self._pose_sep == " | " or not show_pose else 0.1
        self.fig.subplots_adjust(left=0.0, right=0.96, bottom=bottom, top=0.97)
        self.set_configuration(self.q)
        self.show_path(None if self.path is None else len(self.path) - 1)

    # -- moving

    def set_configuration(self, q: Sequence[float] | np.ndarray, geom: Geometry | None = None,
                          frame: int = 0) -> None:
        """Move the robot to ``q`` (n,) [rad or m] (or take frame ``frame`` of a precomputed ``geom``):
        replaces vertex arrays and face colours, redraws nothing (call ``draw`` or let the canvas do it)."""
        if geom is None:
            self.q = _batch(self.robot, q)[0]
            geom, frame = geometry(self.robot, self.q, self.shapes), 0
        else:
            self.q = np.asarray(q, dtype=float)
        faces = np.concatenate([self._pedestal, geom.faces[frame]])
        normals = np.cross(faces[:, 1] - faces[:, 0], faces[:, 2] - faces[:, 0])
        normals /= np.maximum(np.linalg.norm(normals, axis=-1, keepdims=True), 1e-15)
        self.boxes.set_verts(faces)
        self.boxes.set_facecolor(_shade(self._face_rgb, normals, self._light))
        m = geom.markers[frame]
        self.markers.set_data_3d(m[:, 0], m[:, 1], m[:, 2])
        o = np.vstack([geom.origins[frame], geom.tool[frame, :3, 3]])
        self.skeleton.set_data_3d(o[:, 0], o[:, 1], o[:, 2])
        self.joint_axes.set_segments(geom.axes[frame])
        T = geom.tool[frame]
        self.tool_frame.set_segments([[T[:3, 3], T[:3, 3] + self.arrow * T[:3, k]] for k in range(3)])
        self.base_T_tool = T
        self.pose_label.set_text("tool " + pose_text(T, self._pose_sep))

    def show_path(self, upto: int | None) -> None:
        """Draw the followed ``path`` up to sample ``upto`` (None: none of it)."""
        if self.path is None or upto is None or upto < 0:
            self.path_line.set_data_3d([], [], [])
            return
        upto = min(int(upto), len(self.path) - 1)
        idx = self._path_idx[: np.searchsorted(self._path_idx, upto, side="right")]
        p = np.vstack([self.path[idx], self.path[upto]])
        self.path_line.set_data_3d(p[:, 0], p[:, 1], p[:, 2])

    def set_path(self, path: np.ndarray | None, upto: int | None = None) -> None:
        """Replace the followed path (K, 3) [m] and draw it up to ``upto`` (default: all of it)."""
        self.path = _path3("path", path)
        self._path_idx = _decimated(len(self.path)) if self.path is not None else np.zeros(0, dtype=int)
        self.show_path(None if self.path is None else (len(self.path) - 1 if upto is None else upto))

    # -- output

    def draw(self) -> None:
        """Render the figure now (Agg)."""
        self.fig.canvas.draw()

    def rgba(self) -> np.ndarray:
        """The rendered image, (H, W, 4) uint8 (draws first)."""
        if self._background is not None:
            return self._blit()
        self.draw()
        return np.asarray(self.fig.canvas.buffer_rgba()).copy()

    # -- fast redraws: what never moves (axes, ticks, panes, floor, planned path, seam points) is drawn once

    _background: Any = None

    def _moving(self) -> list[Any]:
        return [self.boxes, self.markers, self.skeleton, self.joint_axes, self.path_line, self.tool_frame,
                self.title, self.pose_label]

    def freeze_background(self) -> None:
        """Draw everything that does not move once and keep it; later ``rgba()`` calls redraw only the robot,
        the growing path and the labels over it (~10× faster for a 3D scene, whose tick labels dominate).
        The moving parts are then drawn over the static ones (the robot in front of the seam's points)."""
        moving = self._moving()
        for a in moving:
            a.set_animated(True)
        self.draw()
        self._background = self.fig.canvas.copy_from_bbox(self.fig.bbox)

    def _blit(self) -> np.ndarray:
        canvas = self.fig.canvas
        canvas.restore_region(self._background)
        renderer = canvas.get_renderer()
        for a in self._moving():  # in zorder: the 3D collections project with the axes' fixed camera
            if not a.get_visible():
                continue
            if hasattr(a, "do_3d_projection"):
                a.do_3d_projection()
            a.draw(renderer)
        return np.asarray(canvas.buffer_rgba()).copy()

    def project(self, xyz: np.ndarray) -> np.ndarray:
        """Pixel coordinates (N, 2) (column, row from the top-left, as in ``rgba()``) of base-frame points
        (N, 3) [m] in the last drawn image."""
        from mpl_toolkits.mplot3d import proj3d

        xyz = np.atleast_2d(np.asarray(xyz, dtype=float))
        x, y, _ = proj3d.proj_transform(xyz[:, 0], xyz[:, 1], xyz[:, 2], self.ax.get_proj())
        disp = self.ax.transData.transform(np.column_stack([x, y]))
        height = self.fig.canvas.get_width_height()[1]
        return np.column_stack([disp[:, 0], height - disp[:, 1]])

    def save(self, out: str | Path, dpi: float | None = None) -> Path:
        """Write the figure: the format from the suffix (``.png``, ``.svg``, ``.pdf``, ``.jpg``)."""
        out = Path(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        self.fig.savefig(out, dpi=dpi or self.fig.dpi, facecolor=BACKGROUND)
        return out


def render(robot: Robot, q: Sequence[float] | np.ndarray, *, path: np.ndarray | None = None,
           planned: np.ndarray | None = None, points: np.ndarray | None = None, out: str | Path = "robot.png",
           bounds: str | np.ndarray = "fit", joint_axes: bool = False, title: str | None = None,
           size: tuple[float, float] = (6.4, 6.4), dpi: float = 110.0, elev: float = 22.0,
           azim: float = -58.0, **scene: Any) -> Path:
    """Draw ``robot`` at ``q`` (n,) [rad or m] and write ``out`` (PNG, SVG, … by suffix); returns the path.

    ``path`` (K, 3): the tool path actually followed, ``planned`` (K', 3): a planned path (dashed),
    ``points`` (P, 3): the seam's reference points, all in the base frame [m]. ``bounds="fit"`` frames the
    robot and those; ``"workspace"`` everything the robot can reach. Other keywords go to ``Scene``.
    """
    q = _batch(robot, q)[0]
    s = Scene(robot, q, path=path, planned=planned, points=points, bounds=bounds, joint_axes=joint_axes,
              title=title or f"{robot.name}: q = [{', '.join(f'{v:.1f}' for v in _display(robot, q))}]",
              size=size, dpi=dpi, elev=elev, azim=azim, **scene)
    return s.save(out)


def _display(robot: Robot, q: Sequence[float] | np.ndarray) -> np.ndarray:
    """Joint values in display units: deg (revolute), mm (prismatic)."""
    q = np.asarray(q, dtype=float)
    scale = np.array([1000.0 if j.type == "prismatic" else 180.0 / math.pi for j in robot.joints])
    return q * scale


# ---------------------------------------------------------------------------
# Animation


@dataclass
class Animation:
    """What ``animate`` wrote: ``files`` (the GIF, and the MP4 where ffmpeg exists), ``frames`` drawn at
    ``fps``, the motion's ``duration`` [s], the ``wall`` time [s] it took, and why a format was skipped."""

    files: list[Path]
    frames: int
    fps: float
    duration: float
    wall: float
    skipped: dict[str, str] = field(default_factory=dict)


def frame_indices(t: np.ndarray, fps: float) -> np.ndarray:
    """Sample indices of ``t`` (K,) [s, increasing] shown at ``fps``: the last sample at or before each frame
    time t0, t0 + 1/fps, …, and always the final sample."""
    t = np.asarray(t, dtype=float)
    times = np.arange(t[0], t[-1] + 1e-9, 1.0 / fps)
    idx = np.clip(np.searchsorted(t, times + 1e-12, side="right") - 1, 0, len(t) - 1)
    if idx[-1] != len(t) - 1:
        idx = np.append(idx, len(t) - 1)
    return idx


def ffmpeg_path() -> str | None:
    """The ffmpeg that MP4s are written with: matplotlib's ``animation.ffmpeg_path`` if it exists, else
    ``ffmpeg`` on PATH, else None."""
    try:
        import matplotlib

        configured = matplotlib.rcParams.get("animation.ffmpeg_path", "ffmpeg")
    except ImportError:  # pragma: no cover
        configured = "ffmpeg"
    return shutil.which(configured) or shutil.which("ffmpeg")


def _times(q: np.ndarray, rate: float | None, t: np.ndarray | None) -> np.ndarray:
    if t is not None:
        t = np.asarray(t, dtype=float)
        if t.shape != (len(q),):
            raise ValueError(f"viz: t has shape {t.shape}, expected ({len(q)},) like q's first axis")
        if len(t) > 1 and not np.all(np.diff(t) > 0):
            raise ValueError("viz: t must be strictly increasing [s]")
        return t
    if rate is None or not rate > 0:
        raise ValueError(f"viz: give the sample rate [Hz] > 0 or the times t, got rate={rate!r}")
    return np.arange(len(q)) / float(rate)


def animate(robot: Robot, q: np.ndarray, *, rate: float | None = None, t: np.ndarray | None = None,
            out: str | Path = "motion.gif", fps: float = DEFAULT_FPS, mp4: bool = True,
            path: np.ndarray | None = None, planned: np.ndarray | None = None, points: np.ndarray | None = None,
            bounds: str | np.ndarray = "fit", size: tuple[float, float] = (6.0, 6.0), dpi: float = 80.0,
            title: str | None = None, progress: Callable[[int, int], None] | None = None,
            speedup: float = 1.0, **scene: Any) -> Animation:
    """Animate a motion ``q`` (K, n) [rad or m] sampled at ``rate`` [Hz] (or at times ``t`` (K,) [s]).

    Frames are the samples nearest ``fps / speedup`` frames per second of motion time, played at ``fps``
    (``speedup`` 2: twice real time, half the frames); each shows the
    robot and the tool path followed so far (``path`` (K, 3) [m], default the tool positions of ``q``),
    with the ``planned`` path (dashed) and ``points`` (the seam's reference points) throughout.
    Writes ``out`` (a GIF, Pillow) and, when ``mp4`` and an ffmpeg exists, the same frames as H.264 to
    ``out`` with suffix ``.mp4``; without ffmpeg the MP4 is skipped silently (``Animation.skipped`` says so).
    ``bounds="fit"`` frames everything the motion reaches (fixed over the animation). ``progress(done, total)``
    is called after each frame. Only the moving parts are redrawn per frame (``Scene.freeze_background``).
    """
    from PIL import Image

    start = time.perf_counter()
    qb = _batch(robot, q)
    times = _times(qb, rate, t)
    if not 1.0 <= fps <= 60.0:
        raise ValueError(f"viz: fps must be in [1, 60], got {fps!r}")
    if not (isinstance(speedup, (int, float)) and 0.01 <= speedup <= 100.0):  # beyond: a still or a blur
        raise ValueError(f"viz: speedup must be in [0.01, 100] (× real time), got {speedup!r}")
    idx = frame_indices(times, fps / speedup)
    shapes = link_shapes(robot)
    geom = geometry(robot, qb[idx], shapes)
    path = _path3("path", path)
    if path is None:
        path = robot.tool_pose(qb).reshape(len(qb), 4, 4)[:, :3, 3]
    elif len(path) != len(qb):
        raise ValueError(f"viz: path has {len(path)} samples, q has {len(qb)}: they must match")
    if isinstance(bounds, str) and bounds == "fit":
        pts = [geom.faces.reshape(-1, 3), geom.origins.reshape(-1, 3), path]
        pts += [p for p in (_path3("planned", planned), _path3("points", points)) if p is not None]
        bounds = _bounds(np.vstack(pts), 0.06)
    s = Scene(robot, qb[idx[0]], path=path, planned=planned, points=points, bounds=bounds, size=size, dpi=dpi,
              title=title or f"{robot.name}", **scene)
    title_text = s.title.get_text()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    frames: list[Any] = []
    ffmpeg = ffmpeg_path() if mp4 else None
    skipped: dict[str, str] = {}
    if not mp4:
        skipped["mp4"] = "not asked for"
    elif ffmpeg is None:
        skipped["mp4"] = "no ffmpeg on PATH"
    pipe = None
    mp4_path = out.with_suffix(".mp4")
    # One palette for every frame, from a frame with the whole path drawn (so its colour is in it) and the
    # robot in its first pose: unchanged pixels keep their index, and the GIF stores only what changed.
    s.show_path(len(path) - 1)
    palette = Image.fromarray(s.rgba()[:, :, :3]).quantize(colors=255, method=Image.Quantize.MAXCOVERAGE,
                                                           dither=Image.Dither.NONE)
    s.freeze_background()
    pace = f" ({speedup:g}× real time)" if speedup != 1 else ""
    for k, i in enumerate(idx):
        s.set_configuration(qb[i], geom, k)
        s.show_path(int(i))
        s.title.set_text(f"{title_text}   t = {times[i] - times[0]:6.2f} s{pace}")
        rgba = s.rgba()
        if ffmpeg is not None and pipe is None:
            h, w = rgba.shape[:2]
            pipe = subprocess.Popen(
                [ffmpeg, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgba", "-s", f"{w}x{h}",
                 "-r", f"{fps:g}", "-i", "-", "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-c:v", "libx264",
                 "-pix_fmt", "yuv420p", "-movflags", "+faststart", str(mp4_path)],
                stdin=subprocess.PIPE, stderr=subprocess.PIPE)
        if pipe is not None and pipe.stdin is not None:
            pipe.stdin.write(rgba.tobytes())
        frames.append(Image.fromarray(rgba[:, :, :3]).quantize(palette=palette, dither=Image.Dither.NONE))
        if progress is not None:
            progress(k + 1, len(idx))
    files = []
    duration_ms = round(1000.0 / fps)
    frames[0].save(out, save_all=True, append_images=frames[1:], duration=duration_ms, loop=0, optimize=False,
                   disposal=1)
    files.append(out)
    if pipe is not None:
        assert pipe.stdin is not None and pipe.stderr is not None
        pipe.stdin.close()
        err = pipe.stderr.read().decode(errors="replace")
        if pipe.wait() == 0 and mp4_path.exists() and mp4_path.stat().st_size > 0:
            files.append(mp4_path)
        else:
            skipped["mp4"] = f"ffmpeg failed: {err.strip()[-300:]}"
    return Animation(files, len(idx), float(fps), float(times[-1] - times[0]), time.perf_counter() - start,
                     skipped)


# ---------------------------------------------------------------------------
# Joint plots


def plot_joints(t: np.ndarray, q: np.ndarray, qd: np.ndarray | None = None, tau: np.ndarray | None = None, *,
                out: str | Path = "joints.png", robot: Robot | None = None, title: str | None = None,
                max_points: int = 4000) -> Path:
    """Joint angles, speeds and torques over time: one row per joint, one column per quantity.

    ``t`` (K,) [s]; ``q`` (K, n) [rad or m], shown in deg (mm); ``qd`` (K, n) [rad/s or m/s], shown in deg/s
    (mm/s), default the numerical derivative of ``q``; ``tau`` (K, n) [N·m or N], column left out when None.
    With ``robot``: joint names and types, and its position, velocity and effort limits dotted. Long series
    are drawn as their min/max envelope (``timeseries.envelope``). Writes ``out`` (format by suffix).
    """
    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or t.shape != (len(q),):
        raise ValueError(f"plot_joints: expected t (K,) and q (K, n), got {t.shape} and {q.shape}")
    n = q.shape[1]
    if qd is None:
        qd = np.gradient(q, t, axis=0) if len(t) > 1 else np.zeros_like(q)
    qd = np.asarray(qd, dtype=float)
    columns: list[tuple[str, np.ndarray]] = [("angle", q), ("speed", qd)]
    if tau is not None:
        columns.append(("torque", np.asarray(tau, dtype=float)))
    for name, a in columns:
        if a.shape != q.shape:
            raise ValueError(f"plot_joints: {name} has shape {a.shape}, expected {q.shape} like q")
    labels = sim.joint_labels(n, robot)
    fig = timeseries.figure(4.6 * len(columns), 1.55 * n + 0.9)
    axes = fig.subplots(n, len(columns), sharex=True, squeeze=False)
    fig.suptitle(title or (f"{robot.name}: " if robot is not None else "") + "joint angles, speeds"
                 + (" and torques" if tau is not None else "") + " over time", fontsize=10)
    colors = ["tab:blue", "tab:purple", "tab:green"]
    for i, lab in enumerate(labels):
        s = lab.position_scale()
        speed_unit = "mm/s" if lab.prismatic else "deg/s"
        units = [lab.position_unit, speed_unit, lab.torque_unit]
        scales = [s, s, 1.0]
        limits: list[float | None] = [None, None, None]
        if robot is not None:
            j = robot.joints[i]
            limits = [None, j.velocity, j.effort]
            for bound in (j.lower, j.upper):
                if math.isfinite(bound):
                    axes[i, 0].axhline(s * bound, color="0.5", lw=0.6, ls=":")
        for c, (name, a) in enumerate(columns):
            ax = axes[i, c]
            y = scales[c] * a[:, i]
            if name == "torque":  # the signal over the light raw samples, and the noise figure
                effort = limits[2] if limits[2] is not None else math.inf
                timeseries.draw_torque(ax, t, y, effort=effort, unit=lab.torque_unit, max_points=max_points)
                ax.legend(loc="upper right", fontsize=6)
            else:
                ax.plot(*timeseries.envelope(t, y, max_points), color=colors[c], lw=0.9)
                timeseries.fit_ylim(ax, y)  # the data, not the limits, sets the scale; a near limit shows
            lim = limits[c]
            if lim is not None and math.isfinite(lim):
                for sign in (1, -1):
                    ax.axhline(sign * scales[c] * lim, color="0.5", lw=0.6, ls=":")
            ax.set_ylabel(f"{lab.name} [{units[c]}]", fontsize=8)
            ax.tick_params(labelsize=7)
            if i == 0:
                note = " (dotted: limit, where in range)" if robot is not None else ""
                ax.set_title(f"joint {name}{note}", fontsize=9)
            if i == n - 1:
                ax.set_xlabel("t [s]")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    return out
