"""Weld seams: geometry, torch orientation and weave, from a TOML file or from Python.

A seam is a path on a workpiece surface that the torch tip follows at a set
travel speed, with the torch held at set work and travel angles, optionally
weaving across the seam, and with straight approach and retract moves along
the torch axis. Kinds:

* ``line``: from ``start`` to ``end``;
* ``polyline``: through ``points`` (the seed report's "desire points"), one
  straight piece per pair of consecutive points;
* ``arc``: through three ``points`` (start, a point on the arc, end), or
  about a ``center`` with a ``radius`` from ``start_angle`` to ``end_angle``;
* ``circle``: a full turn about a ``center`` with a ``radius`` (starting at
  ``start_angle``, turning ``direction`` "ccw" or "cw" about the normal), or
  through three ``points`` (it starts at the first and passes the other two).

Units. Inside a ``Seam`` everything is SI: metres, radians, seconds, m/s.
A seam file takes welders' units: lengths [mm], speeds [mm/s], angles [deg],
weave frequency [Hz]. Positions and directions are in the robot's base frame
(``base_T_tool`` is the tool frame in the base frame) or, in a file, in an
optional workpiece ``frame`` given as ``{ xyz = [mm], rpy = [deg] }`` with
``R = Rz(yaw) Ry(pitch) Rx(roll)`` as in the robot model file.

Frames along the seam. At arc length ``s`` [m] from the seam start the
*centreline* point is ``c(s)``, the unit travel direction (tangent) ``t(s)``,
the unit surface normal ``n`` (pointing out of the work surface, towards the
torch), and the lateral direction ``b = n × t`` (in the surface plane, to the
left of the travel direction seen from the torch side). Every piece must lie
in the surface plane: each line piece and the plane of each arc perpendicular
to ``n`` within ``PLANE_TOLERANCE``.

Torch angles (``torch_rotation``). Let ``u`` be the unit vector from the tip
back up the torch, so the tool axis ``z_tool = −u`` is the torch direction,
pointing into the work. With the work angle ``α_w`` and the travel angle
``α_t``::

    u = cos α_t (cos α_w · n + sin α_w · b) − sin α_t · t

* work angle ``α_w``: the tilt of the torch in the plane perpendicular to the
  travel direction (spanned by ``n`` and ``b``), measured from the surface
  normal: the angle between ``n`` and the projection of ``u`` onto that
  plane. Positive leans the torch body towards ``+b`` (it then points
  towards ``−b``). ``0`` is perpendicular to the surface.
* travel angle ``α_t``: the tilt in the travel plane, the angle between
  ``u`` and the plane perpendicular to ``t``. Positive is *push* (forehand:
  the torch body trails, the torch points forward along ``t``); negative is
  *drag* (backhand).

Both must lie in (−80°, 80°). The tool frame is completed with ``x_tool`` =
the travel direction made perpendicular to ``z_tool`` and ``y_tool = z_tool ×
x_tool``: the torch does not roll about its own axis relative to the seam.

Weave (``Weave``). The torch tip oscillates across the seam, along ``b`` in
the surface plane, by ``amplitude · w(phase)`` with ``w`` a unit sine or a
rounded zigzag (see ``Weave.shape``). The phase advances with the distance
travelled, not with time, so at the seam's travel speed ``v`` the weave runs
at ``frequency`` [Hz] (spatial wavelength ``v / frequency``), slows with the
torch at the start and end of each piece and stops where it stops. Each piece
(a line of a polyline, an arc, the circle) holds a whole number of half
cycles (the nearest to ``2 · length · frequency / v``, at least one), so the
weave is zero at every reference point: the woven path passes through them
exactly. The frequency per piece is therefore within half a half-cycle of
the one asked for (``Seam.weave_frequency(piece)`` says what it is).

Reference points (``Seam.reference_points``): the ends of every piece, which
the woven tool path passes through: a line's start and end, a polyline's
points, an arc's start and end, a circle's start (= end). A three-point arc's
middle point lies on the centreline.

Approach and retract (``Move``): straight moves along the torch axis at the
seam's start and end poses, ``distance`` [m] back from the surface at
``speed`` [m/s]: the approach comes down the torch axis onto the start point,
the retract goes back up it from the end point.

Loading never evaluates anything in the file: every value must already be a
TOML number, string, array or table of the documented kind, and every error
names the file, the field path, what was expected and what was there::

    seam.toml: seams[0].weave.amplitude: expected a number [mm], got "3mm"

A seam file::

    frame = { xyz = [0, 0, 0], rpy = [0, 0, 0] }   # optional: workpiece frame in the base frame [mm, deg]

    [[seams]]
    name = "fillet"
    kind = "polyline"                  # "line" | "polyline" | "arc" | "circle"
    points = [[900, -80, 400], [980, -30, 400], [980, 30, 400]]   # [mm]
    normal = [0, 0, 1]                 # surface normal, towards the torch (any length)
    speed = 15.0                       # travel speed [mm/s]
    work_angle = 0.0                   # [deg]
    travel_angle = 10.0                # [deg], + push, − drag
    weave = { pattern = "sine", amplitude = 2.0, frequency = 1.5 }   # optional [mm, Hz]
    approach = { distance = 50.0, speed = 50.0 }                     # optional [mm, mm/s]
    retract = { distance = 50.0, speed = 50.0 }                      # optional

In Python (SI units)::

    >>> import math
    >>> from armgen.runtime import seams
    >>> seam = seams.Seam.polyline([[0.9, -0.08, 0.4], [0.98, -0.03, 0.4], [0.98, 0.03, 0.4]],
    ...                            normal=(0, 0, 1), speed=0.015, travel_angle=math.radians(10),
    ...                            weave=seams.Weave("sine", 0.002, 1.5))
    >>> round(seam.length, 4)
    0.1543
    >>> seam.pose([0.0]).shape          # base_T_tool at s = 0
    (1, 4, 4)
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..core import tomlfile
from ..core.spatial import rotation_rpy
from ..core.tomlfile import InputError, Number, Table, number_problem

__all__ = [
    "DEFAULT_SEAM_FILE",
    "KINDS",
    "PATTERNS",
    "Move",
    "Piece",
    "Seam",
    "SeamError",
    "Weave",
    "load",
    "load_default",
    "loads",
    "parse",
    "torch_rotation",
]

KINDS = ("line", "polyline", "arc", "circle")
PATTERNS = ("sine", "zigzag")
DEFAULT_SEAM_FILE = Path(__file__).resolve().parent / "seams" / "default.toml"
PLANE_TOLERANCE = math.radians(1.0)
"""Largest angle [rad] between a piece and the surface plane (a line piece's direction, an arc's plane)."""
MAX_TORCH_ANGLE = math.radians(80.0)
"""Work and travel angles must lie strictly within ±MAX_TORCH_ANGLE [rad]."""
MIN_PIECE_LENGTH = 1e-4
"""Shortest piece [m] (0.1 mm): shorter ones are an error (repeated points)."""
# Sane ranges, checked on every number as it is read (file or Python). Each is far outside any weld and
# keeps the geometry's arithmetic (squared distances, weave half cycles, sample counts) finite.
MAX_COORDINATE = 1e3
"""Largest |coordinate|, radius or move distance [m]: 1 km from the base, beyond any arm's reach."""
MAX_DIRECTION = 1e6
"""Largest |component| of a direction given at any length (normal, reference): its squared length stays finite."""
MAX_ANGLE = math.radians(3600.0)
"""Largest |angle| [rad] (ten turns) for start/end angles and the frame's rpy: past it a typo, and sin/cos lose
digits."""
MIN_SPEED, MAX_SPEED = 1e-6, 100.0
"""Travel and move speeds [m/s]: 1 µm/s (a weld taking days per mm is a unit slip) to 100 m/s (no arm's tool)."""
MIN_WEAVE_AMPLITUDE, MAX_WEAVE_AMPLITUDE = 1e-6, 1.0
"""Weave amplitude [m]: 1 µm (less is no weave, and 5e-324 mm was 0 m) to 1 m (a bead is millimetres wide)."""
MIN_WEAVE_FREQUENCY, MAX_WEAVE_FREQUENCY = 1e-3, 1e3
"""Weave frequency [Hz]: a cycle per 1000 s to 1 kHz (torch weavers run at a few Hz)."""
MIN_MOVE_DISTANCE = 1e-6
"""Shortest approach or retract [m] (1 µm; 5e-324 mm was 0 m)."""
_UNIT_SCALE = {"mm": 1e-3, "m": 1.0, "mm/s": 1e-3, "m/s": 1.0, "deg": math.pi / 180.0, "rad": 1.0,
               "direction": 1.0, "Hz": 1.0}
_UNIT_LIMIT = {"mm": MAX_COORDINATE, "m": MAX_COORDINATE, "mm/s": MAX_SPEED, "m/s": MAX_SPEED, "deg": MAX_ANGLE,
               "rad": MAX_ANGLE, "direction": MAX_DIRECTION, "Hz": MAX_WEAVE_FREQUENCY}


class SeamError(InputError):
    """A seam description is invalid: ``source: field.path: expected X, got Y`` (``tomlfile.InputError``)."""


# ---------------------------------------------------------------------------
# Small geometry helpers


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def torch_rotation(tangent: np.ndarray, normal: np.ndarray, work_angle: float, travel_angle: float) -> np.ndarray:
    """Tool orientations ``base_R_tool`` from the travel direction, the surface normal and the torch angles.

    See the module docstring for the definitions: ``z_tool`` is the torch
    direction (into the work), ``x_tool`` the travel direction made
    perpendicular to it, ``y_tool = z_tool × x_tool``.

    Args:
        tangent: travel directions ``t`` in the base frame, shape (3,) or (N, 3) (normalised here).
        normal: surface normal ``n`` (towards the torch), shape (3,) or (N, 3); its component along ``t``
            is removed first (pieces may lie up to ``PLANE_TOLERANCE`` out of the surface plane).
        work_angle: ``α_w`` [rad], tilt in the plane perpendicular to the travel direction (+: body towards n × t).
        travel_angle: ``α_t`` [rad], tilt in the travel plane (+: push, −: drag).

    Returns:
        Rotation matrices (columns x, y, z of the tool frame in base axes), shape (3, 3) or (N, 3, 3).
    """
    t = _unit(np.asarray(tangent, dtype=float))
    n = np.broadcast_to(np.asarray(normal, dtype=float), t.shape)
    n = _unit(n - np.sum(n * t, axis=-1, keepdims=True) * t)  # a piece slightly out of the surface plane
    b = np.cross(n, t)
    cw, sw, ct, st = math.cos(work_angle), math.sin(work_angle), math.cos(travel_angle), math.sin(travel_angle)
    u = ct * (cw * n + sw * b) - st * t
    z = -u
    x = _unit(t - np.sum(t * z, axis=-1, keepdims=True) * z)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=-1)


# ---------------------------------------------------------------------------
# Weave, moves, pieces


@dataclass(frozen=True)
class Weave:
    """A weave across the seam (along ``b = n × t``, in the surface plane).

    Attributes:
        pattern: ``"sine"`` or ``"zigzag"``.
        amplitude: peak offset from the centreline [m] (the weave is ±amplitude wide).
        frequency: oscillations per second at the seam's travel speed [Hz].
        blend: zigzag only: the fraction of each period, in (0, 1], spent in the
            rounded peaks (half of it around each peak). The zigzag is a triangle
            wave whose peaks are replaced by parabolic arcs, so the lateral
            velocity is continuous and the lateral acceleration bounded; it still
            reaches ±amplitude exactly. 1 gives a wave of parabolic arcs.
    """

    pattern: str
    amplitude: float
    frequency: float
    blend: float = 0.2

    def __post_init__(self) -> None:
        _check_weave(self, _Ctx("Weave", "", "m", 1.0))

    def shape(self, phase: np.ndarray) -> np.ndarray:
        """The unit waveform ``w(phase)`` in [−1, 1], ``phase`` in cycles (0 at a zero crossing going up).

        Both patterns are zero at every half-integer phase and odd about it.
        """
        x = np.asarray(phase, dtype=float)
        if self.pattern == "sine":
            return np.sin(2.0 * math.pi * x)
        delta = self.blend / 4.0  # half-width of each rounded peak [cycles]
        slope = 1.0 / (0.25 - delta / 2.0)  # rise per cycle on the straight parts
        half = np.mod(x, 1.0)
        sign = np.where(half < 0.5, 1.0, -1.0)
        quarter = 0.25 - np.abs(np.mod(x, 0.5) - 0.25)  # distance from the nearest zero crossing [cycles]
        over = np.maximum(quarter - (0.25 - delta), 0.0)
        return sign * slope * (quarter - over * over / (2.0 * delta))


@dataclass(frozen=True)
class Move:
    """A straight approach or retract move along the torch axis.

    Attributes:
        distance: how far from the surface point along the torch axis the move starts (approach)
            or ends (retract) [m].
        speed: its top speed [m/s].
    """

    distance: float
    speed: float

    def __post_init__(self) -> None:
        _check_move(self, _Ctx("Move", "", "m", 1.0))


@dataclass(frozen=True, eq=False)
class Piece:
    """One smooth piece of a seam centreline: a straight line or a circular arc, parametrised by arc length.

    Attributes:
        kind: ``"line"`` or ``"arc"``.
        start: arc length of the piece's first point from the seam start [m].
        length: the piece's length [m].
        p0, p1: line: its end points [m], base frame.
        centre, radius: arc: its centre [m] and radius [m].
        e1, e2: arc: orthonormal in-plane axes; the arc is ``centre + r (cos θ e1 + sin θ e2)``.
        theta0, sweep: arc: start angle and signed sweep [rad] (the arc runs θ0 → θ0 + sweep).
        half_cycles: whole weave half cycles on this piece (0 without a weave).
    """

    kind: str
    start: float
    length: float
    p0: np.ndarray
    p1: np.ndarray
    centre: np.ndarray | None = None
    radius: float = 0.0
    e1: np.ndarray | None = None
    e2: np.ndarray | None = None
    theta0: float = 0.0
    sweep: float = 0.0
    half_cycles: int = 0

    def centreline(self, s: np.ndarray) -> np.ndarray:
        """Centreline points at arc lengths ``s`` [m] from the piece start, shape (N, 3) [m]."""
        s = np.asarray(s, dtype=float).reshape(-1, 1)
        if self.kind == "line":
            return self.p0 + (s / self.length) * (self.p1 - self.p0)
        assert self.centre is not None and self.e1 is not None and self.e2 is not None
        theta = self.theta0 + self.sweep * s / self.length
        return self.centre + self.radius * (np.cos(theta) * self.e1 + np.sin(theta) * self.e2)

    def tangent(self, s: np.ndarray) -> np.ndarray:
        """Unit travel directions at arc lengths ``s`` [m] from the piece start, shape (N, 3)."""
        s = np.asarray(s, dtype=float).reshape(-1, 1)
        if self.kind == "line":
            return np.broadcast_to(_unit(self.p1 - self.p0), (s.shape[0], 3)).copy()
        assert self.e1 is not None and self.e2 is not None
        theta = self.theta0 + self.sweep * s / self.length
        return math.copysign(1.0, self.sweep) * (-np.sin(theta) * self.e1 + np.cos(theta) * self.e2)


@dataclass(frozen=True, eq=False)
class Seam:
    """A weld seam in the robot's base frame (SI units); see the module docstring for every definition.

    Build one with ``Seam.line``, ``Seam.polyline``, ``Seam.arc``,
    ``Seam.arc_about`` or ``Seam.circle``, or load a file with ``load``.

    Attributes:
        name: a label for messages and reports.
        kind: ``"line"``, ``"polyline"``, ``"arc"`` or ``"circle"``.
        points: the defining points [m], shape (K, 3), base frame (for an arc
            or circle about a centre: its start, and its end if different).
        normal: unit surface normal ``n`` (towards the torch), base frame.
        speed: travel speed along the centreline [m/s].
        work_angle, travel_angle: torch angles [rad].
        weave: the weave, or None.
        approach, retract: the moves along the torch axis, or None.
        pieces: the centreline's pieces in order.
    """

    name: str
    kind: str
    points: np.ndarray
    normal: np.ndarray
    speed: float
    work_angle: float
    travel_angle: float
    weave: Weave | None
    approach: Move | None
    retract: Move | None
    pieces: tuple[Piece, ...] = field(repr=False)

    # -- constructors ---------------------------------------------------------------------------------

    @classmethod
    def line(cls, start: Sequence[float], end: Sequence[float], *, normal: Sequence[float] = (0.0, 0.0, 1.0),
             speed: float, work_angle: float = 0.0, travel_angle: float = 0.0, weave: Weave | None = None,
             approach: Move | None = None, retract: Move | None = None, name: str = "seam") -> Seam:
        """A straight seam from ``start`` to ``end`` [m]; the options as in ``Seam.polyline``."""
        ctx = _Ctx("Seam.line", "", "m", 1.0)
        pts = np.array([_vector_arg(ctx, "start", start), _vector_arg(ctx, "end", end)])
        n = _normal_arg(ctx, "normal", normal)
        return _build_polyline(ctx, "line", name, pts, n, _process(ctx, speed, work_angle, travel_angle, weave,
                                                                   approach, retract))

    @classmethod
    def polyline(cls, points: Any, *, normal: Sequence[float] = (0.0, 0.0, 1.0), speed: float,
                 work_angle: float = 0.0, travel_angle: float = 0.0, weave: Weave | None = None,
                 approach: Move | None = None, retract: Move | None = None, name: str = "seam") -> Seam:
        """A seam through ``points`` [m], shape (K, 3), K >= 2, one straight piece per consecutive pair.

        Args:
            points: the reference ("desire") points in the base frame [m].
            normal: surface normal towards the torch (normalised here).
            speed: travel speed [m/s].
            work_angle, travel_angle: torch angles [rad] (module docstring).
            weave: optional weave; approach, retract: optional moves.
            name: label.

        Raises:
            SeamError: naming the argument and what was expected.
        """
        ctx = _Ctx("Seam.polyline", "", "m", 1.0)
        pts = _points_arg(ctx, "points", points, 2)
        n = _normal_arg(ctx, "normal", normal)
        return _build_polyline(ctx, "polyline", name, pts, n, _process(ctx, speed, work_angle, travel_angle, weave,
                                                                       approach, retract))

    @classmethod
    def arc(cls, start: Sequence[float], via: Sequence[float], end: Sequence[float], *,
            normal: Sequence[float] = (0.0, 0.0, 1.0), speed: float, work_angle: float = 0.0,
            travel_angle: float = 0.0, weave: Weave | None = None, approach: Move | None = None,
            retract: Move | None = None, name: str = "seam") -> Seam:
        """A circular arc from ``start`` through ``via`` to ``end`` [m]; options as in ``Seam.polyline``.

        The arc's plane must be perpendicular to ``normal`` (within ``PLANE_TOLERANCE``).
        """
        ctx = _Ctx("Seam.arc", "", "m", 1.0)
        pts = _points_arg(ctx, "points", [start, via, end], 3)
        n = _normal_arg(ctx, "normal", normal)
        return _build_arc3(ctx, "arc", name, pts, n, _process(ctx, speed, work_angle, travel_angle, weave,
                                                              approach, retract))

    @classmethod
    def arc_about(cls, centre: Sequence[float], radius: float, start_angle: float, end_angle: float, *,
                  reference: Sequence[float] | None = None, normal: Sequence[float] = (0.0, 0.0, 1.0),
                  speed: float, work_angle: float = 0.0, travel_angle: float = 0.0, weave: Weave | None = None,
                  approach: Move | None = None, retract: Move | None = None, name: str = "seam") -> Seam:
        """An arc about ``centre`` [m] of ``radius`` [m] from ``start_angle`` to ``end_angle`` [rad].

        Angles are measured in the surface plane about ``normal`` (right hand:
        positive is counter-clockwise seen from the torch side) from
        ``reference`` projected into the plane (default: the base x axis, or
        y where x is along the normal). ``end_angle < start_angle`` runs
        clockwise; the sweep may not exceed one turn.
        """
        ctx = _Ctx("Seam.arc_about", "", "m", 1.0)
        n = _normal_arg(ctx, "normal", normal)
        c = _vector_arg(ctx, "centre", centre)
        r = _positive(ctx, "radius", radius, "m")
        a0 = _finite(ctx, "start_angle", start_angle, "rad")
        a1 = _finite(ctx, "end_angle", end_angle, "rad")
        ref = None if reference is None else _vector_arg(ctx, "reference", reference, "direction")
        return _build_about(ctx, "arc", name, c, r, a0, a1 - a0, ref, n,
                            _process(ctx, speed, work_angle, travel_angle, weave, approach, retract))

    @classmethod
    def circle(cls, centre: Sequence[float], radius: float, *, start_angle: float = 0.0, direction: str = "ccw",
               reference: Sequence[float] | None = None, normal: Sequence[float] = (0.0, 0.0, 1.0),
               speed: float, work_angle: float = 0.0, travel_angle: float = 0.0, weave: Weave | None = None,
               approach: Move | None = None, retract: Move | None = None, name: str = "seam") -> Seam:
        """A full circle about ``centre`` [m] of ``radius`` [m], from ``start_angle`` [rad] (as in
        ``arc_about``), turning ``direction`` ``"ccw"`` or ``"cw"`` about the normal."""
        ctx = _Ctx("Seam.circle", "", "m", 1.0)
        n = _normal_arg(ctx, "normal", normal)
        c = _vector_arg(ctx, "centre", centre)
        r = _positive(ctx, "radius", radius, "m")
        a0 = _finite(ctx, "start_angle", start_angle, "rad")
        if direction not in ("ccw", "cw"):
            raise ctx.error("direction", f"expected 'ccw' or 'cw', got {direction!r}")
        sweep = 2.0 * math.pi * (1.0 if direction == "ccw" else -1.0)
        ref = None if reference is None else _vector_arg(ctx, "reference", reference, "direction")
        return _build_about(ctx, "circle", name, c, r, a0, sweep, ref, n,
                            _process(ctx, speed, work_angle, travel_angle, weave, approach, retract))

    @classmethod
    def circle_through(cls, points: Any, **options: Any) -> Seam:
        """A full circle through three ``points`` [m]: it starts at the first and passes the second, then the
        third; options as in ``Seam.polyline``."""
        ctx = _Ctx("Seam.circle_through", "", "m", 1.0)
        pts = _points_arg(ctx, "points", points, 3)
        n = _normal_arg(ctx, "normal", options.pop("normal", (0.0, 0.0, 1.0)))
        name = options.pop("name", "seam")
        return _build_arc3(ctx, "circle", name, pts, n, _process(ctx, **options))

    # -- geometry -------------------------------------------------------------------------------------

    @property
    def length(self) -> float:
        """Centreline length [m]."""
        last = self.pieces[-1]
        return last.start + last.length

    @property
    def closed(self) -> bool:
        """True for a full circle (it ends where it starts)."""
        return self.kind == "circle"

    @property
    def reference_points(self) -> np.ndarray:
        """The points the woven tool path passes through exactly (the ends of the pieces), (P, 3) [m]."""
        return np.array([self.pieces[0].p0] + [p.p1 for p in self.pieces])

    @property
    def reference_s(self) -> np.ndarray:
        """Arc lengths [m] of ``reference_points`` from the seam start, (P,)."""
        return np.array([0.0] + [p.start + p.length for p in self.pieces])

    def weave_frequency(self, piece: int) -> float:
        """The weave frequency [Hz] on piece ``piece`` at the travel speed (0 without a weave)."""
        p = self.pieces[piece]
        return 0.0 if self.weave is None else p.half_cycles * self.speed / (2.0 * p.length)

    def locate(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Piece indices and arc lengths within the piece [m] for seam arc lengths ``s`` [m] (clipped to [0, L]).

        A point at a piece boundary belongs to the later piece (the last point to the last piece).
        """
        s = np.clip(np.asarray(s, dtype=float).reshape(-1), 0.0, self.length)
        starts = np.array([p.start for p in self.pieces])
        index = np.clip(np.searchsorted(starts, s, side="right") - 1, 0, len(self.pieces) - 1)
        return index, s - starts[index]

    def _per_piece(self, s: np.ndarray, what: str) -> np.ndarray:
        index, local = self.locate(s)
        out = np.empty((index.shape[0], 3))
        for k, piece in enumerate(self.pieces):
            sel = index == k
            if sel.any():
                out[sel] = getattr(piece, what)(local[sel])
        return out

    def centreline(self, s: np.ndarray) -> np.ndarray:
        """Centreline points ``c(s)`` [m], base frame, shape (N, 3), for arc lengths ``s`` [m] from the start."""
        return self._per_piece(s, "centreline")

    def tangent(self, s: np.ndarray) -> np.ndarray:
        """Unit travel directions ``t(s)``, shape (N, 3)."""
        return self._per_piece(s, "tangent")

    def lateral(self, s: np.ndarray) -> np.ndarray:
        """Unit lateral directions ``b(s) = n × t(s)`` (the weave direction), shape (N, 3).

        ``n`` is first made perpendicular to ``t`` (as in ``torch_rotation``).
        """
        t = self.tangent(s)
        n = self.normal - (t @ self.normal)[:, None] * t
        return _unit(np.cross(n, t))

    def weave_offset(self, s: np.ndarray) -> np.ndarray:
        """Signed weave offsets along ``b`` [m], shape (N,) (zeros without a weave)."""
        index, local = self.locate(s)
        if self.weave is None:
            return np.zeros(index.shape[0])
        half = np.array([p.half_cycles for p in self.pieces], dtype=float)
        lengths = np.array([p.length for p in self.pieces])
        phase = 0.5 * half[index] * local / lengths[index]
        return self.weave.amplitude * self.weave.shape(phase)

    def piece_samples(self, piece: int, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Everything along one piece at arc lengths ``s`` [m] from *its* start (its ends included).

        Unlike the seam-level methods, a point at the end of a piece belongs to this piece (its
        tangent, hence its torch orientation, is this piece's).

        Returns:
            ``(position, base_R_tool, centre, offset)``: woven tool tip positions (N, 3) [m], tool
            orientations (N, 3, 3), centreline points (N, 3) [m] and signed weave offsets along ``b`` (N,) [m].
        """
        p = self.pieces[piece]
        s = np.clip(np.asarray(s, dtype=float).reshape(-1), 0.0, p.length)
        centre, t = p.centreline(s), p.tangent(s)
        n = self.normal - (t @ self.normal)[:, None] * t
        b = _unit(np.cross(n, t))
        offset = np.zeros(s.shape[0]) if self.weave is None else (
            self.weave.amplitude * self.weave.shape(0.5 * p.half_cycles * s / p.length))
        rot = torch_rotation(t, self.normal, self.work_angle, self.travel_angle)
        return centre + offset[:, None] * b, rot, centre, offset

    def position(self, s: np.ndarray) -> np.ndarray:
        """Tool tip positions on the woven path, ``c(s) + offset(s) b(s)`` [m], shape (N, 3)."""
        return self.centreline(s) + self.weave_offset(s)[:, None] * self.lateral(s)

    def rotation(self, s: np.ndarray) -> np.ndarray:
        """Tool orientations ``base_R_tool`` along the seam (from ``t(s)``, ``n`` and the angles), (N, 3, 3)."""
        return torch_rotation(self.tangent(s), self.normal, self.work_angle, self.travel_angle)

    def pose(self, s: np.ndarray) -> np.ndarray:
        """Tool poses ``base_T_tool`` on the woven path at arc lengths ``s`` [m], shape (N, 4, 4)."""
        s = np.asarray(s, dtype=float).reshape(-1)
        out = np.zeros((s.shape[0], 4, 4))
        out[:, :3, :3] = self.rotation(s)
        out[:, :3, 3] = self.position(s)
        out[:, 3, 3] = 1.0
        return out

    def describe(self) -> str:
        """One line: name, kind, length [mm], speed [mm/s], angles [deg], weave."""
        weave = "no weave" if self.weave is None else (
            f"{self.weave.pattern} weave ±{self.weave.amplitude * 1e3:g} mm at {self.weave.frequency:g} Hz")
        return (f"seam {self.name!r}: {self.kind}, {self.length * 1e3:.1f} mm, {len(self.pieces)} piece(s), "
                f"{self.speed * 1e3:g} mm/s, work {math.degrees(self.work_angle):g}°, travel "
                f"{math.degrees(self.travel_angle):g}°, {weave}")


# ---------------------------------------------------------------------------
# Validation and construction (shared by the Python API and the file loader)


@dataclass(frozen=True)
class _Ctx:
    """Where values come from, for messages: source (file name or function), field path, length unit and scale."""

    source: str
    path: str
    unit: str  # length unit of the input: "mm" (files) or "m" (Python)
    scale: float  # input length unit in metres
    angle_unit: str = "rad"

    def where(self, key: str) -> str:
        if not key:
            return self.path
        return f"{self.path}.{key}" if self.path else key

    def error(self, key: str, msg: str) -> SeamError:
        return SeamError(self.source, self.where(key) or None, detail=msg)

    def length(self, metres: float) -> str:
        return f"{metres / self.scale:.6g} {self.unit}"


def _spec(unit: str) -> Number:
    """The declaration of a number in ``unit``: its sane magnitude (``_UNIT_LIMIT``, in that unit). Subnormals
    pass here: the minimum of each quantity (speed, amplitude, distance) refuses them with its own message."""
    limit = _UNIT_LIMIT.get(unit)
    return Number(unit, math.inf if limit is None else limit / _UNIT_SCALE[unit], allow_subnormal=True)


def _finite(ctx: _Ctx, key: str, value: Any, unit: str) -> float:
    """``value`` as a float: a real number, finite, and within the sane range of ``unit`` (``_UNIT_LIMIT``)."""
    problem = number_problem(value, _spec(unit))
    if problem:
        raise SeamError(ctx.source, ctx.where(key), problem.expected, value, detail=problem.text)
    return float(value)


def _check_limit(ctx: _Ctx, key: str, magnitude: float, unit: str, shown: str) -> None:
    bound = _spec(unit).bound
    if magnitude > bound:
        raise ctx.error(key, f"expected a finite number [{unit}] in a sane range (|x| <= {bound:g}), got {shown}")


def _positive(ctx: _Ctx, key: str, value: Any, unit: str) -> float:
    out = _finite(ctx, key, value, unit)
    if out <= 0.0:
        raise ctx.error(key, f"expected a positive number [{unit}], got {value:g}")
    return out


def _vector_arg(ctx: _Ctx, key: str, value: Any, unit: str | None = None) -> np.ndarray:
    unit = ctx.unit if unit is None else unit
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ctx.error(key, f"expected 3 numbers [{unit}], got {_show(value)}") from None
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ctx.error(key, f"expected 3 finite numbers [{unit}], got {_show(value)}")
    _check_limit(ctx, key, float(np.max(np.abs(arr))), unit, _show(value))
    return arr


def _normal_arg(ctx: _Ctx, key: str, value: Any) -> np.ndarray:
    arr = _vector_arg(ctx, key, value, "direction")
    norm = float(np.linalg.norm(arr))
    if norm < 1e-9:
        raise ctx.error(key, f"expected a nonzero direction, got {_show(value)}")
    return arr / norm


def _points_arg(ctx: _Ctx, key: str, value: Any, count: int | None) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ctx.error(key, f"expected an array of points [x, y, z] [{ctx.unit}], got {_show(value)}") from None
    if arr.ndim != 2 or arr.shape[1] != 3 or not np.all(np.isfinite(arr)):
        raise ctx.error(key, f"expected an array of points [x, y, z] of finite numbers [{ctx.unit}], "
                             f"got shape {arr.shape}")
    if arr.size:
        worst = np.unravel_index(int(np.argmax(np.abs(arr))), arr.shape)
        _check_limit(ctx, f"{key}[{worst[0]}][{worst[1]}]", float(abs(arr[worst])), ctx.unit, f"{arr[worst]:g}")
    if count is not None and arr.shape[0] < count:
        raise ctx.error(key, f"expected at least {count} points, got {arr.shape[0]}")
    return arr


@dataclass(frozen=True)
class _Process:
    speed: float
    work_angle: float
    travel_angle: float
    weave: Weave | None
    approach: Move | None
    retract: Move | None


def _check_weave(w: Weave, ctx: _Ctx) -> None:
    _check_weave_values(ctx, w.pattern, w.amplitude, w.frequency, w.blend)


def _check_weave_values(ctx: _Ctx, pattern: Any, amplitude: Any, frequency: Any, blend: Any) -> None:
    if not isinstance(pattern, str) or pattern not in PATTERNS:
        raise ctx.error("pattern", f"expected one of {', '.join(map(repr, PATTERNS))}, got {_show(pattern)}")
    if not MIN_WEAVE_AMPLITUDE <= _positive(ctx, "amplitude", amplitude, ctx.unit) * ctx.scale <= MAX_WEAVE_AMPLITUDE:
        raise ctx.error("amplitude", f"expected a weave amplitude of {ctx.length(MIN_WEAVE_AMPLITUDE)} to "
                                     f"{ctx.length(MAX_WEAVE_AMPLITUDE)}, got {amplitude:g} [{ctx.unit}]")
    if _positive(ctx, "frequency", frequency, "Hz") < MIN_WEAVE_FREQUENCY:
        raise ctx.error("frequency", f"expected a weave frequency of at least {MIN_WEAVE_FREQUENCY:g} [Hz], "
                                     f"got {frequency:g}")
    value = _finite(ctx, "blend", blend, "fraction of a period")
    if not 0.0 < value <= 1.0:
        raise ctx.error("blend", f"expected a fraction of the period in (0, 1], got {value:g}")


def _check_move(m: Move, ctx: _Ctx) -> None:
    _check_move_values(ctx, m.distance, m.speed)


def _check_move_values(ctx: _Ctx, distance: Any, speed: Any) -> None:
    """A move's distance and speed in ``ctx``'s units."""
    if _positive(ctx, "distance", distance, ctx.unit) * ctx.scale < MIN_MOVE_DISTANCE:
        raise ctx.error("distance", f"expected a distance of at least {ctx.length(MIN_MOVE_DISTANCE)}, got "
                                    f"{distance:g} [{ctx.unit}]")
    _speed(ctx, "speed", speed)


def _speed(ctx: _Ctx, key: str, value: Any) -> float:
    """A speed in ``ctx``'s units, checked against [MIN_SPEED, MAX_SPEED]; returned in m/s."""
    unit = f"{ctx.unit}/s"
    v = _positive(ctx, key, value, unit) * ctx.scale
    if v < MIN_SPEED:
        raise ctx.error(key, f"expected a speed of at least {MIN_SPEED / ctx.scale:g} [{unit}], got {value:g}")
    return v


def _process(ctx: _Ctx, speed: Any = None, work_angle: Any = 0.0, travel_angle: Any = 0.0,
             weave: Weave | None = None, approach: Move | None = None, retract: Move | None = None) -> _Process:
    if speed is None:
        raise ctx.error("speed", f"missing; expected the travel speed [{ctx.unit}/s]")
    v = _speed(ctx, "speed", speed)
    angles = []
    for key, value in (("work_angle", work_angle), ("travel_angle", travel_angle)):
        a = _finite(ctx, key, value, ctx.angle_unit)
        a_rad = math.radians(a) if ctx.angle_unit == "deg" else a
        if not abs(a_rad) < MAX_TORCH_ANGLE:
            limit = math.degrees(MAX_TORCH_ANGLE) if ctx.angle_unit == "deg" else MAX_TORCH_ANGLE
            raise ctx.error(key, f"expected an angle within (-{limit:.6g}, {limit:.6g}) [{ctx.angle_unit}], got {a:g}")
        angles.append(a_rad)
    for key, value, kind in (("weave", weave, Weave), ("approach", approach, Move), ("retract", retract, Move)):
        if value is not None and not isinstance(value, kind):
            raise ctx.error(key, f"expected a {kind.__name__} or None, got {type(value).__name__}")
    return _Process(v, angles[0], angles[1], weave, approach, retract)


def _out_of_plane(direction: np.ndarray, normal: np.ndarray) -> float:
    """Angle [rad] between a direction and the plane perpendicular to ``normal``."""
    return math.asin(min(1.0, abs(float(np.dot(_unit(direction), normal)))))


def _half_cycles(length: float, proc: _Process) -> int:
    if proc.weave is None:
        return 0
    return max(1, round(2.0 * length * proc.weave.frequency / proc.speed))


def _finish(ctx: _Ctx, kind: str, name: str, points: np.ndarray, normal: np.ndarray, proc: _Process,
            pieces: list[Piece]) -> Seam:
    if not isinstance(name, str):
        raise ctx.error("name", f"expected a string, got {_show(name)}")
    return Seam(name=name, kind=kind, points=points, normal=normal, speed=proc.speed, work_angle=proc.work_angle,
                travel_angle=proc.travel_angle, weave=proc.weave, approach=proc.approach, retract=proc.retract,
                pieces=tuple(pieces))


def _build_polyline(ctx: _Ctx, kind: str, name: str, pts: np.ndarray, normal: np.ndarray, proc: _Process) -> Seam:
    def field_name(i: int) -> str:
        return ("start", "end")[i] if kind == "line" else f"points[{i}]"

    pieces, start = [], 0.0
    for i in range(len(pts) - 1):
        d = pts[i + 1] - pts[i]
        length = float(np.linalg.norm(d))
        if length < MIN_PIECE_LENGTH:
            raise ctx.error(field_name(i + 1), f"is {ctx.length(length)} from {field_name(i)}; expected "
                                               f"consecutive points at least {ctx.length(MIN_PIECE_LENGTH)} apart")
        tilt = _out_of_plane(d, normal)
        if tilt > PLANE_TOLERANCE:
            raise ctx.error(field_name(i + 1), f"the piece from {field_name(i)} runs {math.degrees(tilt):.3g}° "
                                               f"out of the surface plane (normal {_dir(normal)}); expected every "
                                               f"piece perpendicular to the normal within "
                                               f"{math.degrees(PLANE_TOLERANCE):g}°")
        pieces.append(Piece("line", start, length, pts[i].copy(), pts[i + 1].copy(),
                            half_cycles=_half_cycles(length, proc)))
        start += length
    return _finish(ctx, kind, name, pts, normal, proc, pieces)


def _dir(v: np.ndarray) -> str:
    return "[" + ", ".join(f"{x:.4g}" for x in (v + 0.0)) + "]"


def _arc_piece(centre: np.ndarray, radius: float, e1: np.ndarray, e2: np.ndarray, theta0: float, sweep: float,
               proc: _Process) -> Piece:
    length = radius * abs(sweep)
    p0 = centre + radius * (math.cos(theta0) * e1 + math.sin(theta0) * e2)
    p1 = centre + radius * (math.cos(theta0 + sweep) * e1 + math.sin(theta0 + sweep) * e2)
    if abs(abs(sweep) - 2.0 * math.pi) < 1e-12:
        p1 = p0.copy()
    return Piece("arc", 0.0, length, p0, p1, centre=centre, radius=radius, e1=e1, e2=e2, theta0=theta0,
                 sweep=sweep, half_cycles=_half_cycles(length, proc))


def _build_arc3(ctx: _Ctx, kind: str, name: str, pts: np.ndarray, normal: np.ndarray, proc: _Process) -> Seam:
    if len(pts) != 3:
        raise ctx.error("points", f"expected 3 points (start, a point on the {kind}, end), got {len(pts)}")
    a, b, c = pts
    for i, j in ((0, 1), (1, 2), (0, 2)):
        gap = float(np.linalg.norm(pts[j] - pts[i]))
        if gap < MIN_PIECE_LENGTH:
            raise ctx.error(f"points[{j}]", f"is {ctx.length(gap)} from points[{i}]; expected three distinct points")
    ab, ac = b - a, c - a
    cross = np.cross(ab, ac)  # along the normal about which a, b, c run counter-clockwise
    area = float(np.linalg.norm(cross))
    if area <= 1e-9 * float(np.linalg.norm(ab) * np.linalg.norm(ac)):
        raise ctx.error("points", f"the three points are collinear; expected three points on a {kind}")
    m = cross / area
    tilt = math.acos(min(1.0, abs(float(np.dot(m, normal)))))
    if tilt > PLANE_TOLERANCE:
        raise ctx.error("points", f"the {kind}'s plane is {math.degrees(tilt):.3g}° off the surface plane (normal "
                                  f"{_dir(normal)}); expected the {kind} perpendicular to the normal within "
                                  f"{math.degrees(PLANE_TOLERANCE):g}°")
    centre = a + (np.dot(ac, ac) * np.cross(cross, ab) + np.dot(ab, ab) * np.cross(ac, cross)) / (
        2.0 * np.dot(cross, cross))  # the circumcentre
    radius = float(np.linalg.norm(a - centre))
    if radius > MAX_COORDINATE:
        raise ctx.error("points", f"the three points are nearly collinear (the {kind}'s radius would be "
                                  f"{ctx.length(radius)}); expected a radius of at most {ctx.length(MAX_COORDINATE)}")
    turn = 1.0 if np.dot(m, normal) > 0 else -1.0  # +1: the points run counter-clockwise about the normal
    axis = turn * m  # the arc's plane normal, on the normal's side
    e1 = _unit(a - centre)
    e2 = np.cross(axis, e1)
    d = c - centre
    end = math.atan2(float(np.dot(d, e2)), float(np.dot(d, e1))) * turn % (2.0 * math.pi)  # travelled to c
    sweep = turn * (2.0 * math.pi if kind == "circle" else end)
    return _finish(ctx, kind, name, pts, normal, proc, [_arc_piece(centre, radius, e1, e2, 0.0, sweep, proc)])


def _build_about(ctx: _Ctx, kind: str, name: str, centre: np.ndarray, radius: float, theta0: float, sweep: float,
                 reference: np.ndarray | None, normal: np.ndarray, proc: _Process) -> Seam:
    if abs(sweep) < 1e-9 or abs(sweep) > 2.0 * math.pi + 1e-12:
        shown = math.degrees(sweep) if ctx.angle_unit == "deg" else sweep
        raise ctx.error("end_angle", f"expected end_angle - start_angle nonzero and at most one turn, got a "
                                     f"sweep of {shown:g} [{ctx.angle_unit}]")
    if radius * abs(sweep) < MIN_PIECE_LENGTH:
        raise ctx.error("radius", f"the {kind} is {ctx.length(radius * abs(sweep))} long; expected at least "
                                  f"{ctx.length(MIN_PIECE_LENGTH)}")
    candidates = [reference] if reference is not None else [np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])]
    e1 = None
    for ref in candidates:
        proj = ref - np.dot(ref, normal) * normal
        if np.linalg.norm(proj) > 1e-6 * max(1.0, float(np.linalg.norm(ref))):
            e1 = _unit(proj)
            break
    if e1 is None:
        raise ctx.error("reference", "is along the normal; expected a direction with a component in the "
                                     "surface plane")
    e2 = np.cross(normal, e1)
    piece = _arc_piece(centre, radius, e1, e2, theta0, sweep, proc)
    points = np.array([piece.p0] if kind == "circle" else [piece.p0, piece.p1])
    return _finish(ctx, kind, name, points, normal, proc, [piece])


# ---------------------------------------------------------------------------
# Files


_show = tomlfile.show


class _Reader(Table):
    """A seam file's table: lengths in mm, angles in deg (``ctx``), numbers declared by their unit (``_spec``)."""

    @property
    def ctx(self) -> _Ctx:
        return _Ctx(self.source, self.path, "mm", 1e-3, "deg")

    def value(self, key: str, unit: str, default: Any = tomlfile.REQUIRED) -> float:
        return self.number(key, _spec(unit), default)

    def vec3(self, key: str, unit: str, default: Any = tomlfile.REQUIRED) -> np.ndarray:
        return np.array(self.vector(key, 3, _spec(unit), default), dtype=float)

    def points(self, key: str, unit: str) -> np.ndarray:
        if key not in self.table:
            raise self.error(key, f"missing; expected an array of points [x, y, z] [{unit}]")
        value = self.table[key]
        if not isinstance(value, list):
            raise self.error(key, f"expected an array of points [x, y, z] [{unit}], got {_show(value)}")
        out = []
        for i, p in enumerate(value):
            if not isinstance(p, list) or len(p) != 3:
                raise self.error(f"{key}[{i}]", f"expected a point [x, y, z] of 3 numbers [{unit}], got {_show(p)}")
            out.append([self.check_number(f"{key}[{i}][{k}]", v, _spec(unit)) for k, v in enumerate(p)])
        return np.array(out, dtype=float).reshape(-1, 3)


SEAM_KEYS = {
    "line": ("start", "end"),
    "polyline": ("points",),
    "arc": ("points", "center", "radius", "start_angle", "end_angle", "reference"),
    "circle": ("points", "center", "radius", "start_angle", "direction", "reference"),
}
COMMON_KEYS = ("name", "kind", "normal", "speed", "work_angle", "travel_angle", "weave", "approach", "retract")


def _parse_seam(r: _Reader, index: int, base_T_frame: np.ndarray) -> Seam:
    ctx = r.ctx
    kind = r.string("kind", KINDS)
    r.check_keys(COMMON_KEYS + SEAM_KEYS[kind])
    name = r.string("name", default=f"seam{index}")
    rot, origin = base_T_frame[:3, :3], base_T_frame[:3, 3]
    mm = ctx.scale

    def to_base(p: np.ndarray) -> np.ndarray:
        return (p * mm) @ rot.T + origin

    normal = r.vec3("normal", "direction", default=(0.0, 0.0, 1.0))
    if float(np.linalg.norm(normal)) < 1e-9:
        raise r.error("normal", f"expected a nonzero direction, got {normal.tolist()}")
    normal = rot @ (normal / np.linalg.norm(normal))
    speed = r.value("speed", "mm/s")
    weave = None
    if (w := r.sub("weave")) is not None:
        w.check_keys(("pattern", "amplitude", "frequency", "blend"))
        pattern = w.string("pattern", PATTERNS)
        amplitude, frequency = w.value("amplitude", "mm"), w.value("frequency", "Hz")
        blend = w.value("blend", "fraction of a period", default=0.2)
        _check_weave_values(w.ctx, pattern, amplitude, frequency, blend)
        weave = Weave(pattern, amplitude * mm, frequency, blend)
    moves: dict[str, Move | None] = {}
    for key in ("approach", "retract"):
        moves[key] = None
        if (m := r.sub(key)) is not None:
            m.check_keys(("distance", "speed"))
            distance, move_speed = m.value("distance", "mm"), m.value("speed", "mm/s")
            _check_move_values(m.ctx, distance, move_speed)
            moves[key] = Move(distance * mm, move_speed * mm)
    # Speeds and angles in file units; the builders convert (speed by ctx.scale, angles by ctx.angle_unit).
    proc = _process(ctx, speed, r.value("work_angle", "deg", 0.0), r.value("travel_angle", "deg", 0.0), weave,
                    moves["approach"], moves["retract"])
    if kind in ("line", "polyline"):
        if kind == "line":
            pts = np.array([to_base(r.vec3("start", "mm")), to_base(r.vec3("end", "mm"))])
            return _build_polyline(ctx, kind, name, pts, normal, proc)
        raw = r.points("points", "mm")
        if len(raw) < 2:
            raise r.error("points", f"expected at least 2 points, got {len(raw)}")
        return _build_polyline(ctx, kind, name, to_base(raw), normal, proc)
    if r.has("points"):
        for other in ("center", "radius", "start_angle", "end_angle", "direction", "reference"):
            if r.has(other):
                raise r.error(other, f"given with points; expected either points (3 points on the {kind}) or "
                                     "center and radius")
        raw = r.points("points", "mm")
        if len(raw) != 3:
            raise r.error("points", f"expected 3 points (start, a point on the {kind}, end), got {len(raw)}")
        return _build_arc3(ctx, kind, name, to_base(raw), normal, proc)
    if not r.has("center"):
        raise r.error("center", f"missing; expected either points (3 points on the {kind}) or center [mm] and radius")
    centre = to_base(r.vec3("center", "mm"))
    radius = _positive(ctx, "radius", r.value("radius", "mm"), "mm") * mm
    start = math.radians(r.value("start_angle", "deg", 0.0))
    reference = rot @ r.vec3("reference", "direction") if r.has("reference") else None
    if reference is None and kind in ("arc", "circle"):
        reference = rot[:, 0] if abs(float(np.dot(rot[:, 0], normal))) < 1 - 1e-9 else rot[:, 1]
    if kind == "arc":
        end = math.radians(r.value("end_angle", "deg"))
        return _build_about(ctx, kind, name, centre, radius, start, end - start, reference, normal, proc)
    direction = r.string("direction", ("ccw", "cw"), default="ccw")
    sweep = 2.0 * math.pi * (1.0 if direction == "ccw" else -1.0)
    return _build_about(ctx, kind, name, centre, radius, start, sweep, reference, normal, proc)


def parse(data: Mapping[str, Any], source: str = "<seams>") -> list[Seam]:
    """Seams from already-parsed TOML data (see ``load`` for the format).

    Raises:
        SeamError: naming ``source``, the field path and what was expected.
    """
    top = _Reader(source, "", data, SeamError)
    top.check_keys(("frame", "seams"))
    base_T_frame = np.eye(4)
    if (f := top.sub("frame")) is not None:
        f.check_keys(("xyz", "rpy"))
        base_T_frame[:3, 3] = f.vec3("xyz", "mm", default=(0.0, 0.0, 0.0)) * 1e-3
        base_T_frame[:3, :3] = rotation_rpy(np.radians(f.vec3("rpy", "deg", default=(0.0, 0.0, 0.0))))
    tables = top.tables("seams", required=True)
    out = [_parse_seam(r, i, base_T_frame) for i, r in enumerate(tables)]
    names = [s.name for s in out]
    for i, name in enumerate(names):
        if name in names[:i]:
            raise top.error(f"seams[{i}].name", f"expected a unique name, got {name!r} again "
                                                f"(seams[{names.index(name)}])")
    return out


def loads(text: str, source: str = "<seams>") -> list[Seam]:
    """Seams from TOML text; errors name ``source`` (see ``load``)."""
    return parse(tomlfile.parse_text(text, source, SeamError), source)


def load(path: str | Path) -> list[Seam]:
    """Read and validate a seam file (TOML; format in the module docstring), in file order.

    Raises:
        SeamError: naming the file, the field path, what was expected and what was there.
    """
    data, source = tomlfile.read(path, "seam", SeamError)
    return parse(data, source)


def load_default() -> list[Seam]:
    """The shipped default seam for welding7 (``runtime/welding/seams/default.toml``)."""
    return load(DEFAULT_SEAM_FILE)
