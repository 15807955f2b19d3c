"""Drawing (armgen.runtime.plots.viz): the robot is in the picture where its links project, pictures change with q,
animations and joint plots are written headless, and the geometry under the drawing is right."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("matplotlib")
pytest.importorskip("PIL")
from armgen.runtime import viz
from PIL import Image

HOME = np.radians([0.0, -30.0, 60.0, -30.0, 45.0, 30.0, 0.0])
REACH_LEFT = np.radians([60.0, -45.0, 30.0, 45.0, -30.0, 20.0, 90.0])


@pytest.fixture(scope="module")
def robot(welding7):
    return welding7["c"]


def link_mask(rgb: np.ndarray) -> np.ndarray:
    """Pixels of the link colour (``viz.LINK_COLOR``, orange, at any shading): red about twice green, green
    well above blue. Excludes the white background, grey floor and pedestal, the blue path, green points and
    the red/green/blue frame arrows."""
    r, g, b = (rgb[..., k].astype(float) for k in range(3))
    return (r > 60) & (r > 1.45 * g) & (r < 2.8 * g) & (g > 1.5 * b + 5)


def box_centres(robot, q: np.ndarray) -> np.ndarray:
    """Base-frame centres [m] of the box links at q."""
    T = robot.link_poses(q)
    out = []
    for i, j in enumerate(robot.manifest["model"]["joints"]):
        box = j["link"]["box"] if j.get("link") else None
        if box is not None:
            out.append((T[i] @ np.append(box["center"], 1.0))[:3])
    return np.array(out)


def test_import_does_not_need_matplotlib():
    code = ("import sys, armgen.runtime, armgen.runtime.plots.viz, armgen.runtime.plots.viewer; "
            "print('matplotlib' in sys.modules, 'tkinter' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False", "False"]


def test_box_faces_point_outwards():
    """Every face's (v1 − v0) × (v2 − v0) points away from the box centre, and the faces cover all 8 corners
    3 times (a closed box)."""
    for f in viz.BOX_FACES:
        v = viz.BOX_CORNERS[f]
        n = np.cross(v[1] - v[0], v[2] - v[0])
        assert np.dot(n, v.mean(axis=0)) > 0
    assert np.bincount(viz.BOX_FACES.ravel()).tolist() == [3] * 8


def test_geometry_boxes_follow_link_poses(robot):
    """Box corners are link-frame corners mapped by base_T_link; markers for the two box-less links; the skeleton
    ends at the tool; joint axes run along z of DH frame i−1 (standard DH)."""
    g = viz.geometry(robot, HOME)
    T = robot.link_poses(HOME)
    shapes = viz.link_shapes(robot)
    boxes = [s for s in shapes if s.corners is not None]
    assert len(boxes) == 5 and g.faces.shape == (1, 30, 4, 3) and g.markers.shape == (1, 2, 3)
    for k, s in enumerate(boxes):
        corners = (T[s.index] @ s.corners.T).T[:, :3]
        faces = g.faces[0, 6 * k:6 * k + 6].reshape(-1, 3)
        assert np.allclose(np.sort(np.unique(faces.round(12), axis=0), axis=0),
                           np.sort(np.unique(corners.round(12), axis=0), axis=0))
        size = np.asarray(robot.manifest["model"]["joints"][s.index]["link"]["box"]["size"])
        local = (np.linalg.inv(T[s.index]) @ np.c_[corners, np.ones(8)].T).T[:, :3]
        assert np.allclose(np.ptp(local, axis=0), size)
    assert np.allclose(g.tool[0], robot.tool_pose(HOME))
    assert np.allclose(g.origins[0, -1], T[-1, :3, 3])
    axis = g.axes[0, 1]  # joint 2 turns about z of frame 1
    assert np.allclose((axis[1] - axis[0]) / np.linalg.norm(axis[1] - axis[0]), T[0, :3, 2])
    assert np.allclose(axis.mean(axis=0), T[0, :3, 3])
    assert np.allclose(np.linalg.norm(g.normals, axis=-1), 1.0)


def test_rpy_round_trip():
    rng = np.random.default_rng(1)
    for rpy in rng.uniform([-np.pi, -np.pi / 2 + 1e-3, -np.pi], [np.pi, np.pi / 2 - 1e-3, np.pi], (50, 3)):
        T = viz.pose([0.1, 0.2, 0.3], rpy)
        assert np.allclose(viz.rpy_from_matrix(T), rpy, atol=1e-9)
    assert "x  1400.0" in viz.pose_text(viz.pose([1.4, 0, 0.8], [0, 0, 0]))
    two_lines = viz.pose_text(viz.pose([1.4, 0, 0.8], [0, 0, 0]), "\n")
    assert two_lines.splitlines()[0].endswith("mm") and two_lines.splitlines()[1].startswith("roll")


def test_rpy_recomposes_at_and_near_gimbal_lock():
    # At pitch ±90° (and within 1e-12 of it) the angles are not unique, but they must rebuild R to rounding;
    # quarter turns give exact entries both ways.
    rng = np.random.default_rng(2)
    for sign in (1.0, -1.0):
        for dp in (0.0, 1e-12, 1e-9, 1e-6):
            rpy = (rng.uniform(-np.pi, np.pi), sign * (np.pi / 2 - dp), rng.uniform(-np.pi, np.pi))
            R = viz.pose([0, 0, 0], rpy)[:3, :3]
            assert np.abs(viz.pose([0, 0, 0], viz.rpy_from_matrix(R))[:3, :3] - R).max() < 1e-14, rpy
    R = viz.pose([0, 0, 0], [np.pi / 2, 0.0, -np.pi / 2])[:3, :3]
    assert set(np.unique(R)) <= {-1.0, 0.0, 1.0}
    assert tuple(viz.rpy_from_matrix(R)) == (np.pi / 2, 0.0, -np.pi / 2)


def test_render_shows_the_robot_where_its_links_project(robot, tmp_path):
    scene = viz.Scene(robot, HOME, bounds="fit", dpi=100)
    rgb = scene.rgba()[..., :3]
    mask = link_mask(rgb)
    h, w = mask.shape
    assert mask.sum() > 0.02 * h * w, "too few link-coloured pixels"
    px = scene.project(box_centres(robot, HOME))
    assert np.all((px >= 0) & (px < [w, h])), px
    for x, y in px.round().astype(int):  # each box centre lands on link-coloured pixels (itself or a box in front)
        window = mask[max(y - 3, 0):y + 4, max(x - 3, 0):x + 4]
        assert window.mean() > 0.5, (x, y)
    ys, xs = np.nonzero(mask)
    tool = scene.project(robot.tool_pose(HOME)[:3, 3][None])[0]
    base = scene.project(np.zeros((1, 3)))[0]
    lo, hi = np.minimum(tool, base) - 60, np.maximum(tool, base) + 60
    inside = (xs >= lo[0]) & (xs <= hi[0]) & (ys >= 0) & (ys <= h)
    assert inside.mean() > 0.98, "link pixels far from the robot"
    out = scene.save(tmp_path / "home.png")
    assert out.stat().st_size > 10_000


def test_render_writes_png_and_configurations_differ(robot, tmp_path):
    a = viz.render(robot, HOME, out=tmp_path / "a.png", bounds="workspace")
    b = viz.render(robot, REACH_LEFT, out=tmp_path / "b.png", bounds="workspace")
    assert a.stat().st_size > 10_000 and b.stat().st_size > 10_000
    ia, ib = (np.asarray(Image.open(p).convert("RGB")) for p in (a, b))
    assert ia.shape == ib.shape
    ma, mb = link_mask(ia), link_mask(ib)
    assert ma.sum() > 1000 and mb.sum() > 1000
    assert (ma ^ mb).sum() > 0.3 * max(ma.sum(), mb.sum()), "the two poses draw the same links"
    svg = viz.render(robot, HOME, out=tmp_path / "a.svg")
    assert svg.read_text().lstrip().startswith("<?xml") and "<path" in svg.read_text()


def test_render_points_path_and_box_less_links(robot, scara4, tmp_path):
    """Seam points (green) and the followed path (blue) are drawn; a robot with a box-less link renders too."""
    q = HOME + np.linspace(0, 0.3, 50)[:, None] * np.array([1, 0, 0, 0, 0, 0, 0])
    path = robot.tool_pose(q)[:, :3, 3]
    points = path[::10]
    scene = viz.Scene(robot, HOME, path=path, points=points, bounds="fit", dpi=100)
    rgb = scene.rgba()[..., :3].astype(int)
    blue = (rgb[..., 2] > 150) & (rgb[..., 0] < 80) & (rgb[..., 1] < 130)
    green = (rgb[..., 1] > 130) & (rgb[..., 0] < 60) & (rgb[..., 2] < 120)
    assert blue.sum() > 50 and green.sum() > 20
    for x, y in scene.project(points).round().astype(int):
        assert green[y - 2:y + 3, x - 2:x + 3].any(), (x, y)
    s4 = scara4["c"]
    assert any(s.corners is None and s.mass > 0 for s in viz.link_shapes(s4))
    out = viz.render(s4, np.array([0.3, -0.5, 0.05, 0.2]), out=tmp_path / "scara4.png", joint_axes=True)
    assert out.stat().st_size > 10_000


def test_render_errors(robot, tmp_path):
    with pytest.raises(ValueError, match=r"q has shape \(6,\), expected \(7,\)"):
        viz.render(robot, np.zeros(6), out=tmp_path / "x.png")
    with pytest.raises(ValueError, match="points has shape"):
        viz.render(robot, HOME, points=np.zeros((3, 2)), out=tmp_path / "x.png")
    with pytest.raises(ValueError, match="non-finite"):
        viz.render(robot, HOME * np.nan, out=tmp_path / "x.png")


def motion(robot, seconds: float, rate: float) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(int(seconds * rate)) / rate
    q = HOME + 0.35 * np.sin(2 * np.pi * t / seconds)[:, None] * np.array([1.0, 0.3, -0.3, 0.2, 0.5, 0.3, 1.0])
    return t, q


def test_animation_gif_frames_and_growing_path(robot, tmp_path):
    """A 3 s motion at 1 kHz at 10 fps: 31 frames, real-time frame duration, the path grows (more blue)."""
    t, q = motion(robot, 3.0, 1000.0)
    points = robot.tool_pose(q[::500])[:, :3, 3]
    seen = []
    anim = viz.animate(robot, q, rate=1000.0, out=tmp_path / "m.gif", fps=10, points=points, mp4=False,
                       progress=lambda done, total: seen.append((done, total)))
    assert anim.files == [tmp_path / "m.gif"] and anim.frames == 31 and seen[-1] == (31, 31)
    assert anim.skipped == {"mp4": "not asked for"}
    assert anim.duration == pytest.approx(t[-1])
    gif = Image.open(tmp_path / "m.gif")
    assert gif.n_frames == 31 and gif.info["duration"] == 100 and gif.info.get("loop") == 0
    assert (tmp_path / "m.gif").stat().st_size > 10_000
    blue = []
    links = []
    for k in (1, 15, 30):
        gif.seek(k)
        rgb = np.asarray(gif.convert("RGB")).astype(int)
        blue.append(int(((rgb[..., 2] > 150) & (rgb[..., 0] < 80) & (rgb[..., 1] < 130)).sum()))
        links.append(link_mask(rgb))
    assert blue[0] < blue[1] < blue[2], blue
    assert all(m.sum() > 500 for m in links) and (links[0] ^ links[1]).sum() > 200


def test_frame_indices_real_time():
    t = np.arange(5001) / 5000.0  # 1 s at 5 kHz
    idx = viz.frame_indices(t, 25.0)
    assert len(idx) == 26 and idx[0] == 0 and idx[-1] == 5000
    assert np.allclose(t[idx], np.arange(26) / 25.0)
    assert viz.frame_indices(np.array([0.0, 0.01]), 25.0).tolist() == [0, 1]


def test_animation_200_frames(robot, tmp_path):
    """10 s at 5 kHz, 20 fps: 201 frames (its wall time, ``anim.wall``, is not asserted: a shared machine)."""
    t, q = motion(robot, 10.0, 5000.0)
    anim = viz.animate(robot, q, t=t, out=tmp_path / "weld.gif", fps=20, mp4=True)
    assert anim.frames == 201
    assert Image.open(anim.files[0]).n_frames == 201
    if viz.ffmpeg_path() is None:
        assert anim.files == [tmp_path / "weld.gif"] and "ffmpeg" in anim.skipped["mp4"]
    else:
        assert anim.files == [tmp_path / "weld.gif", tmp_path / "weld.mp4"], anim.skipped
        assert (tmp_path / "weld.mp4").stat().st_size > 10_000


@pytest.mark.skipif(viz.ffmpeg_path() is None, reason="no ffmpeg on PATH: MP4s are skipped (GIF only)")
def test_animation_mp4_with_ffmpeg(robot, tmp_path):
    _, q = motion(robot, 1.0, 500.0)
    anim = viz.animate(robot, q, rate=500.0, out=tmp_path / "m.gif", fps=10)
    assert anim.files == [tmp_path / "m.gif", tmp_path / "m.mp4"], anim.skipped
    probe = subprocess.run([viz.ffmpeg_path(), "-i", str(tmp_path / "m.mp4")], capture_output=True, text=True)
    assert "h264" in probe.stderr and "Duration: 00:00:01" in probe.stderr


def test_animation_errors(robot, tmp_path):
    _, q = motion(robot, 1.0, 100.0)
    with pytest.raises(ValueError, match="rate"):
        viz.animate(robot, q, out=tmp_path / "m.gif")
    with pytest.raises(ValueError, match="strictly increasing"):
        viz.animate(robot, q, t=np.zeros(len(q)), out=tmp_path / "m.gif")
    with pytest.raises(ValueError, match="path has 3 samples"):
        viz.animate(robot, q, rate=100.0, path=np.zeros((3, 3)), out=tmp_path / "m.gif")
    with pytest.raises(ValueError, match="fps"):
        viz.animate(robot, q, rate=100.0, fps=200, out=tmp_path / "m.gif")


def test_plot_joints(robot, tmp_path):
    t, q = motion(robot, 2.0, 5000.0)
    qd = np.gradient(q, t, axis=0)
    tau = robot.inverse_dynamics(q, qd, np.gradient(qd, t, axis=0))
    out = viz.plot_joints(t, q, qd, tau, out=tmp_path / "joints.png", robot=robot)
    assert out.stat().st_size > 10_000
    img = Image.open(out)
    assert img.size[0] > 1000 and img.size[1] > 900  # 7 rows × 3 columns
    no_tau = viz.plot_joints(t, q, out=tmp_path / "joints2.svg")
    assert "<svg" in no_tau.read_text()
    with pytest.raises(ValueError, match="torque has shape"):
        viz.plot_joints(t, q, qd, tau[:, :3], out=tmp_path / "bad.png")
