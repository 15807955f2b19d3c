"""Seam descriptions: geometry, torch angles, weave, the default file, and clear errors for bad files."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from armgen.runtime import seams
from armgen.runtime.welding.seams import Move, Seam, SeamError, Weave

BASE = """
[[seams]]
name = "s"
kind = "polyline"
points = [[900, -80, 400], [980, -30, 400], [980, 30, 400]]
normal = [0, 0, 1]
speed = 15.0
"""


def _load(tmp_path: Path, text: str) -> list[Seam]:
    path = tmp_path / "seam.toml"
    path.write_text(text, encoding="utf-8")
    return seams.load(path)


# ---------------------------------------------------------------------------
# The default seam


def test_default_seam_is_a_woven_polyline_on_a_table() -> None:
    (seam,) = seams.load_default()
    assert seam.kind == "polyline" and len(seam.pieces) == 3
    np.testing.assert_allclose(seam.points[:, 2], 0.4)  # mm in the file, m inside
    assert 0.8 <= seam.points[:, 0].min() and seam.points[:, 0].max() <= 1.1
    assert seam.speed == pytest.approx(0.015)
    assert seam.travel_angle == pytest.approx(math.radians(10.0)) and seam.work_angle == 0.0
    assert seam.weave is not None and seam.weave.pattern == "sine"
    assert seam.weave.amplitude == pytest.approx(0.002) and seam.weave.frequency == pytest.approx(1.5)
    assert seam.approach == Move(0.05, 0.05) and seam.retract == Move(0.05, 0.05)
    assert 10.0 <= seam.length / seam.speed <= 20.0, "a 10-20 s weld"
    np.testing.assert_allclose(seam.reference_points, seam.points)


def test_default_seam_ships_with_the_package() -> None:
    assert seams.DEFAULT_SEAM_FILE.is_file()
    assert seams.DEFAULT_SEAM_FILE.parent.name == "seams"


# ---------------------------------------------------------------------------
# Torch orientation


@pytest.mark.parametrize("work, travel", [(0.0, 0.0), (30.0, 0.0), (0.0, 15.0), (-20.0, -10.0), (45.0, 25.0)])
def test_torch_angles_are_what_the_docstring_defines(work: float, travel: float) -> None:
    rng = np.random.default_rng(abs(int(work * 7 + travel)))
    n = rng.normal(size=3)
    n /= np.linalg.norm(n)
    t = np.cross(n, rng.normal(size=3))
    t /= np.linalg.norm(t)
    b = np.cross(n, t)
    r = seams.torch_rotation(t, n, math.radians(work), math.radians(travel))
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)
    u = -r[:, 2]  # from the tip up the torch
    # work angle: in the plane perpendicular to t, from the normal, positive towards b
    assert math.degrees(math.atan2(u @ b, u @ n)) == pytest.approx(work, abs=1e-9)
    # travel angle: out of that plane; positive = push (the torch axis z points forward along t)
    assert math.degrees(math.asin(r[:, 2] @ t)) == pytest.approx(travel, abs=1e-9)
    # no roll: x_tool is the travel direction made perpendicular to the torch axis
    assert r[:, 1] @ t == pytest.approx(0.0, abs=1e-12) and r[:, 0] @ t > 0


def test_pose_follows_the_travel_direction_and_points_into_the_surface() -> None:
    seam = Seam.line([0.9, -0.1, 0.4], [0.9, 0.1, 0.4], speed=0.01, travel_angle=math.radians(10))
    pose = seam.pose([0.0, 0.1, 0.2])
    np.testing.assert_allclose(pose[:, :3, 3], [[0.9, -0.1, 0.4], [0.9, 0.0, 0.4], [0.9, 0.1, 0.4]], atol=1e-15)
    z = pose[:, :3, 2]
    assert np.all(z[:, 2] < -0.98), "the torch points down into the table"
    assert np.all(z[:, 1] > 0), "pushed: leaning forward along +y"


# ---------------------------------------------------------------------------
# Weave


@pytest.mark.parametrize("pattern", ["sine", "zigzag"])
def test_weave_shape_reaches_unit_amplitude_and_is_zero_at_half_cycles(pattern: str) -> None:
    weave = Weave(pattern, 0.002, 2.0)
    x = np.linspace(0.0, 3.0, 30001)
    w = weave.shape(x)
    assert w.max() == pytest.approx(1.0, abs=1e-6) and w.min() == pytest.approx(-1.0, abs=1e-6)
    np.testing.assert_allclose(weave.shape(np.arange(7) / 2.0), 0.0, atol=1e-12)
    slope = np.diff(w) / np.diff(x)
    assert np.max(np.abs(np.diff(slope))) < 0.05, "continuous lateral velocity (zigzag peaks are rounded)"


def test_zigzag_is_straight_between_its_rounded_peaks() -> None:
    weave = Weave("zigzag", 1.0, 1.0, blend=0.2)
    x = np.linspace(0.0, 0.2, 101)  # straight part: |phase| < 0.25 - 0.05
    slope = np.diff(weave.shape(x)) / np.diff(x)
    np.testing.assert_allclose(slope, 1.0 / (0.25 - 0.025), rtol=1e-9)


def test_each_piece_holds_whole_half_cycles_so_the_woven_path_meets_every_reference_point() -> None:
    (seam,) = seams.load_default()
    assert seam.weave is not None
    np.testing.assert_allclose(seam.weave_offset(seam.reference_s), 0.0, atol=1e-15)
    np.testing.assert_allclose(seam.position(seam.reference_s), seam.reference_points, atol=1e-15)
    for k, piece in enumerate(seam.pieces):
        exact = 2.0 * piece.length * seam.weave.frequency / seam.speed
        assert piece.half_cycles == max(1, round(exact))
        assert seam.weave_frequency(k) == pytest.approx(seam.weave.frequency, rel=0.5 / exact)


def test_weave_is_across_the_seam_in_the_surface_plane() -> None:
    seam = Seam.line([0.9, -0.1, 0.4], [0.9, 0.1, 0.4], speed=0.01, weave=Weave("sine", 0.003, 1.0))
    s = np.linspace(0.0, seam.length, 4001)
    d = seam.position(s) - seam.centreline(s)
    np.testing.assert_allclose(d[:, 1:], 0.0, atol=1e-15)  # along -x only: across the seam, in the table
    assert np.abs(d[:, 0]).max() == pytest.approx(0.003, rel=1e-6)


# ---------------------------------------------------------------------------
# Arcs and circles


def test_three_point_arc_passes_its_points_in_order() -> None:
    a, via, c = [1.0, 0.0, 0.4], [0.0, 1.0, 0.4], [-1.0, 0.0, 0.4]
    for via_y, sign in ((1.0, 1.0), (-1.0, -1.0)):
        via = [0.0, via_y, 0.4]
        seam = Seam.arc(a, via, c, speed=0.01)
        (piece,) = seam.pieces
        assert piece.radius == pytest.approx(1.0) and seam.length == pytest.approx(math.pi)
        assert math.copysign(1.0, piece.sweep) == sign
        np.testing.assert_allclose(seam.centreline([0.0, seam.length / 2, seam.length]), [a, via, c], atol=1e-12)
        t = seam.tangent(np.linspace(0, seam.length, 9))
        np.testing.assert_allclose(t[:, 2], 0.0, atol=1e-12)
        assert t[0] @ (np.array(via) - a) > 0, "starts towards the via point"


def test_arc_about_a_centre_and_circles() -> None:
    arc = Seam.arc_about([0.9, 0.0, 0.4], 0.05, 0.0, math.radians(90), speed=0.01)
    np.testing.assert_allclose(arc.reference_points, [[0.95, 0.0, 0.4], [0.9, 0.05, 0.4]], atol=1e-12)
    assert arc.length == pytest.approx(0.05 * math.pi / 2)
    cw = Seam.circle([0.9, 0.0, 0.4], 0.05, direction="cw", speed=0.01)
    assert cw.length == pytest.approx(0.1 * math.pi) and cw.closed
    np.testing.assert_allclose(cw.centreline([cw.length / 4])[0], [0.9, -0.05, 0.4], atol=1e-12)
    np.testing.assert_allclose(cw.reference_points, [[0.95, 0.0, 0.4], [0.95, 0.0, 0.4]], atol=1e-12)
    through = Seam.circle_through([[0.95, 0.0, 0.4], [0.9, 0.05, 0.4], [0.85, 0.0, 0.4]], speed=0.01)
    assert through.pieces[0].sweep == pytest.approx(2 * math.pi)
    assert through.pieces[0].radius == pytest.approx(0.05)


def test_file_kinds_frame_and_units(tmp_path: Path) -> None:
    text = """
frame = { xyz = [100, 0, 0], rpy = [0, 0, 90] }
[[seams]]
name = "line"
kind = "line"
start = [800, 0, 400]
end = [800, 100, 400]
speed = 20
[[seams]]
name = "arc"
kind = "arc"
center = [0, 900, 400]
radius = 50
start_angle = 0
end_angle = -90
speed = 10
weave = { pattern = "zigzag", amplitude = 1.5, frequency = 2.0, blend = 0.3 }
[[seams]]
name = "circle"
kind = "circle"
points = [[850, 0, 400], [900, 50, 400], [950, 0, 400]]
speed = 10
"""
    line, arc, circle = _load(tmp_path, text)
    # the frame turns x into y and is 100 mm along base x: (800, 0, 400) -> (100, 800, 400) mm
    np.testing.assert_allclose(line.points, [[0.1, 0.8, 0.4], [0.0, 0.8, 0.4]], atol=1e-12)
    assert line.speed == pytest.approx(0.02)
    assert arc.weave == Weave("zigzag", 0.0015, 2.0, 0.3)
    assert arc.pieces[0].sweep == pytest.approx(-math.pi / 2) and arc.pieces[0].radius == pytest.approx(0.05)
    np.testing.assert_allclose(arc.reference_points[0], [0.1 - 0.9, 0.05, 0.4], atol=1e-12)
    assert circle.closed and circle.length == pytest.approx(0.1 * math.pi)
    assert circle.pieces[0].sweep < 0, "850 -> (900, 50) -> 950 in the frame runs clockwise about +z"


# ---------------------------------------------------------------------------
# Errors


BAD_FILES = [
    ('weave = { pattern = "sine", amplitude = "3mm", frequency = 1.5 }',
     'seam.toml: seams[0].weave.amplitude: expected a number [mm], got "3mm"'),
    ('kind = "spline"', "seams[0].kind: expected one of 'line', 'polyline', 'arc', 'circle', got 'spline'"),
    ("speed = -5", "seams[0].speed: expected a positive number [mm/s], got -5"),
    ("speed = true", "seams[0].speed: expected a number [mm/s], got true"),
    ("speed = nan", "seams[0].speed: expected a finite number [mm/s], got nan"),
    ('speed = "__import__(\'os\').getcwd()"', "seams[0].speed: expected a number [mm/s], got \"__import__"),
    ("sped = 15", "seams[0].sped: unknown field; expected one of "),
    ("points = [[900, -80, 400]]", "seams[0].points: expected at least 2 points, got 1"),
    ("points = [[900, -80, 400], [980, -30]]", "seams[0].points[1]: expected a point [x, y, z] of 3 numbers [mm], "
                                               "got [980, -30]"),
    ("points = [[900, -80, 400], [980, -30, 400], [980, -30, 400]]",
     "seams[0].points[2]: is 0 mm from points[1]; expected consecutive points at least 0.1 mm apart"),
    ("points = [[900, -80, 400], [980, -30, 480]]",
     "seams[0].points[1]: the piece from points[0] runs 40.3° out of the surface plane"),
    ("normal = [0, 0, 0]", "seams[0].normal: expected a nonzero direction"),
    ("work_angle = 95", "seams[0].work_angle: expected an angle within (-80, 80) [deg], got 95"),
    ('weave = { pattern = "square", amplitude = 2, frequency = 1 }',
     "seams[0].weave.pattern: expected one of 'sine', 'zigzag', got 'square'"),
    ('weave = { pattern = "zigzag", amplitude = 2, frequency = 1, blend = 0 }',
     "seams[0].weave.blend: expected a fraction of the period in (0, 1], got 0"),
    ('weave = "sine"', 'seams[0].weave: expected a table, got "sine"'),
    ("approach = { distance = -1, speed = 50 }", "seams[0].approach.distance: expected a positive number [mm], got -1"),
    ("retract = { distance = 50 }", "seams[0].retract.speed: missing; expected a number [mm/s]"),
]


def _with(line: str) -> str:
    key = line.split("=")[0].strip()
    kept = [row for row in BASE.strip().splitlines() if row.split("=")[0].strip() != key]
    return "\n".join([*kept, line]) + "\n"


@pytest.mark.parametrize("line, message", BAD_FILES, ids=[m.split(":")[1].strip() if m.startswith("seam.toml")
                                                           else m.split(":")[0] for _, m in BAD_FILES])
def test_bad_seam_files_name_the_field(tmp_path: Path, line: str, message: str) -> None:
    with pytest.raises(SeamError) as info:
        _load(tmp_path, _with(line))
    text = str(info.value)
    assert text.startswith("seam.toml: "), text
    assert message in text, text


WHOLE_BAD_FILES = [
    ("", "seam.toml: seams: missing; expected at least one [[seams]] table"),
    ("seams = 3", "seam.toml: seams: expected an array of tables ([[seams]]), got 3"),
    ("[[seams]\nkind = 'line'", "seam.toml: not valid TOML"),
    ("frame = { rpy = [0, 0] }\n" + BASE, "seam.toml: frame.rpy: expected an array of 3 numbers [deg], got [0, 0]"),
    (BASE.replace("polyline", "line"), "seam.toml: seams[0].points: unknown field"),
    (BASE + BASE.replace('"s"', '"t"').replace("[[seams]]", "[[seams]]"), None),  # two distinct names: fine
    (BASE + BASE, "seam.toml: seams[1].name: expected a unique name, got 's' again (seams[0])"),
    (BASE.replace("polyline", "arc").replace("[980, 30, 400]]", "[1060, 20, 400]]"),
     "seam.toml: seams[0].points: the three points are collinear; expected three points on a arc"),
    (BASE.replace("polyline", "arc") + "radius = 50\n", "seam.toml: seams[0].radius: given with points"),
    ('[[seams]]\nkind = "arc"\ncenter = [900, 0, 400]\nradius = 50\nstart_angle = 10\nend_angle = 10\nspeed = 10\n',
     "seam.toml: seams[0].end_angle: expected end_angle - start_angle nonzero and at most one turn"),
    ('[[seams]]\nkind = "circle"\nradius = 50\nspeed = 10\n',
     "seam.toml: seams[0].center: missing; expected either points"),
    ('[[seams]]\nkind = "circle"\ncenter = [900, 0, 400]\nradius = 50\ndirection = "left"\nspeed = 10\n',
     "seam.toml: seams[0].direction: expected one of 'ccw', 'cw', got 'left'"),
]


@pytest.mark.parametrize("text, message", WHOLE_BAD_FILES)
def test_bad_seam_files_whole(tmp_path: Path, text: str, message: str | None) -> None:
    if message is None:
        assert len(_load(tmp_path, text)) == 2
        return
    with pytest.raises(SeamError) as info:
        _load(tmp_path, text)
    assert message in str(info.value), str(info.value)


def test_missing_and_undecodable_files(tmp_path: Path) -> None:
    with pytest.raises(SeamError, match="no such seam file"):
        seams.load(tmp_path / "nope.toml")
    (tmp_path / "bin.toml").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(SeamError, match=r"bin\.toml: not UTF-8 text"):
        seams.load(tmp_path / "bin.toml")


@pytest.mark.parametrize("build, message", [
    (lambda: Seam.line([0.9, 0, 0.4], [0.9, 0, 0.4], speed=0.01), "Seam.line: end: is 0 m from start"),
    (lambda: Seam.line([0.9, 0, 0.4], [0.9, 0.1, 0.4], speed=0.0), "Seam.line: speed: expected a positive number"),
    (lambda: Seam.polyline([[0.9, 0, 0.4]], speed=0.01), "Seam.polyline: points: expected at least 2 points"),
    (lambda: Seam.line([0.9, 0, 0.4], [0.9, 0.1, 0.4], speed=0.01, travel_angle=2.0),
     "Seam.line: travel_angle: expected an angle within (-1.39626, 1.39626) [rad], got 2"),
    (lambda: Seam.arc([0, 0, 0.4], [0.1, 0, 0.4], [0.2, 0, 0.4], speed=0.01), "Seam.arc: points: the three points "
                                                                               "are collinear"),
    (lambda: Seam.arc([1, 0, 0], [0, 0, 1], [-1, 0, 0], speed=0.01), "Seam.arc: points: the arc's plane is 90°"),
    (lambda: Seam.circle([0.9, 0, 0.4], -0.05, speed=0.01), "Seam.circle: radius: expected a positive number"),
    (lambda: Weave("sine", 0.002, 0.0), "Weave: frequency: expected a positive number [Hz], got 0"),
    (lambda: Move(0.05, -1.0), "Move: speed: expected a positive number [m/s], got -1"),
    (lambda: Seam.line([0.9, 0, 0.4], [0.9, 0.1, 0.4], speed=0.01, weave="sine"),
     "Seam.line: weave: expected a Weave or None, got str"),
])
def test_python_api_errors(build, message: str) -> None:
    with pytest.raises(SeamError) as info:
        build()
    assert message in str(info.value), str(info.value)


# ---------------------------------------------------------------------------
# Issue 12: every number in a seam file finite and in a sane range, every reader failure a SeamError


@pytest.mark.parametrize("line, message", [
    # 1e300 mm loaded and gave NaN poses (squared distances overflowed)
    ("points = [[1e300, -80, 400], [980, -30, 400]]",
     "seams[0].points[0][0]: expected a finite number [mm] in a sane range (|x| <= 1e+06), got 1e+300"),
    # a 400-digit integer: OverflowError from math.isfinite
    ("speed = " + "9" * 400,
     "seams[0].speed: expected a finite number [mm/s] in a sane range (|x| <= 100000), got an integer of 400 digits"),
    ("points = [[900, -80, 400], [980, -30, " + "1" * 400 + "]]",
     "seams[0].points[1][2]: expected a finite number [mm] in a sane range (|x| <= 1e+06), got an integer of 400"),
    ("speed = 1e-300", "seams[0].speed: expected a speed of at least 0.001 [mm/s], got 1e-300"),
    ("speed = 1e300", "seams[0].speed: expected a finite number [mm/s] in a sane range (|x| <= 100000), got 1e+300"),
    ("normal = [1e200, 1e200, 0]",
     "seams[0].normal[0]: expected a finite number [direction] in a sane range (|x| <= 1e+06), got 1e+200"),
    ('weave = { pattern = "sine", amplitude = 5e5, frequency = 1 }',
     "seams[0].weave.amplitude: expected a weave amplitude of 0.001 mm to 1000 mm, got 500000 [mm]"),
    # 5e-324 mm is 0 m: the error came from Weave() and Move() and named no file
    ('weave = { pattern = "sine", amplitude = 5e-324, frequency = 1 }',
     "seams[0].weave.amplitude: expected a weave amplitude of 0.001 mm to 1000 mm, got 4.94066e-324 [mm]"),
    ('weave = { pattern = "sine", amplitude = 2, frequency = 5e-324 }',
     "seams[0].weave.frequency: expected a weave frequency of at least 0.001 [Hz], got 4.94066e-324"),
    ("approach = { distance = 5e-324, speed = 50 }",
     "seams[0].approach.distance: expected a distance of at least 0.001 mm, got 4.94066e-324 [mm]"),
    ('weave = { pattern = "sine", amplitude = 2, frequency = 1e9 }',
     "seams[0].weave.frequency: expected a finite number [Hz] in a sane range (|x| <= 1000), got 1e+09"),
    ("approach = { distance = 50, speed = 5e-324 }",
     "seams[0].approach.speed: expected a speed of at least 0.001 [mm/s], got 4.94066e-324"),
    ("approach = { distance = 1e300, speed = 50 }",
     "seams[0].approach.distance: expected a finite number [mm] in a sane range (|x| <= 1e+06), got 1e+300"),
    ('"" = 1', 'seams[0]."": unknown field; expected one of'),
])
def test_seam_numbers_in_range(tmp_path: Path, line: str, message: str) -> None:
    with pytest.raises(SeamError) as info:
        _load(tmp_path, _with(line))
    assert message in str(info.value), str(info.value)
    assert str(info.value).startswith("seam.toml: ")


def test_seam_frame_circle_and_whole_file_failures(tmp_path: Path) -> None:
    for text, message in (
            ("frame = { xyz = [0, 0, 1e300] }\n" + BASE,
             "seam.toml: frame.xyz[2]: expected a finite number [mm] in a sane range (|x| <= 1e+06)"),
            ("frame = { rpy = [0, 0, 1e20] }\n" + BASE,
             "seam.toml: frame.rpy[2]: expected a finite number [deg] in a sane range (|x| <= 3600)"),
            # three points a hair off a line: a circumradius of ~1e6 km, a seam no planner could sample
            (BASE.replace("polyline", "circle").replace("[[900, -80, 400], [980, -30, 400], [980, 30, 400]]",
                                                        "[[0, 0, 400], [1000, 1e-5, 400], [2000, 0, 400]]"),
             "seam.toml: seams[0].points: the three points are nearly collinear"),
            ("a = " + "[" * 2000 + "]" * 2000 + "\n", "seam.toml: not valid TOML: arrays or tables nested too deeply"),
            ("a = " + "9" * 5000 + "\n", "seam.toml: not valid TOML: an integer literal of more than 4300 digits")):
        with pytest.raises(SeamError) as info:
            _load(tmp_path, text)
        assert str(info.value).startswith(message), str(info.value)
    with pytest.raises(SeamError, match="is a folder"):
        seams.load(tmp_path)


def test_seam_python_api_ranges() -> None:
    with pytest.raises(SeamError, match=r"Seam.line: start: expected a finite number \[m\] in a sane "
                                         r"range \(\|x\| <= 1000\)"):
        Seam.line([1e300, 0, 0.4], [0.9, 0.1, 0.4], speed=0.01)
    with pytest.raises(SeamError, match=r"Seam.polyline: points\[1\]\[0\]: expected a finite number "
                                         r"\[m\] in a sane range \(\|x\| <= 1000\)"):
        Seam.polyline([[0.9, 0, 0.4], [-1e12, 0.1, 0.4]], speed=0.01)
    with pytest.raises(SeamError, match=r"Seam.line: speed: expected a finite number \[m/s\] in a sane "
                                         r"range \(\|x\| <= 100\), got an integer of 401 digits"):
        Seam.line([0.9, 0, 0.4], [0.9, 0.1, 0.4], speed=10**400)
    with pytest.raises(SeamError, match=r"Seam.circle: start_angle: expected a finite number \[rad\] in a "
                                         r"sane range \(\|x\| <= 62.8319\)"):
        Seam.circle([0.9, 0, 0.4], 0.05, speed=0.01, start_angle=1e300)
    with pytest.raises(SeamError, match=r"Seam.arc_about: reference: expected a finite number \[direction\] "
                                         r"in a sane range \(\|x\| <= 1e\+06\)"):
        Seam.arc_about([0.9, 0, 0.4], 0.05, 0.0, 1.0, speed=0.01, reference=[1e300, 0, 0])
    with pytest.raises(SeamError, match=r"Weave: amplitude: expected a weave amplitude of 1e-06 m to 1 m"):
        Weave("sine", 3.0, 1.0)
    with pytest.raises(SeamError, match=r"Move: speed: expected a speed of at least 1e-06 \[m/s\]"):
        Move(0.05, 1e-300)


def test_a_valid_seam_too_long_to_sample_is_a_planning_error(welding7) -> None:
    """The default seam at the slowest speed a file may give (1 µm/s): 1.2e9 samples at 5 kHz. The planner
    allocated them (a MemoryError from numpy); it refuses before sampling now."""
    from armgen.runtime import planner

    (seam,) = seams.loads(seams.DEFAULT_SEAM_FILE.read_text(encoding="utf-8").replace("speed = 15.0", "speed = 1e-3"),
                          "slow.toml")
    with pytest.raises(planner.PlanningError, match=r"seam 'table-polyline': the plan would need more than "
                                                    r"10,000,000 samples at 5000 Hz") as info:
        planner.plan(welding7["c"], seam)
    assert info.value.reason == "too-long"
