"""A ``RobotModel`` written as armgen's model file (TOML), the inverse of ``model.parse_model``.

``dumps(model)`` writes every field the reader knows, in radians (``angle_unit = "rad"`` at the top) and with
each number as Python's shortest round-trip spelling (``repr``), so ``parse_model(tomllib.loads(dumps(m)))``
gives back ``m`` exactly. Defaults (zero offsets, unset limits, a default drive, identity base/tool poses) are
left out, inertia is given by name, and a comment header says where the model came from.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

from .model import Drive, Inertial, Joint, Limits, ModelError, Pose, RobotModel

__all__ = ["dumps"]


def _num(value: float) -> str:
    """A finite number as TOML: the shortest text that reads back as the same double."""
    value = float(value)
    if not math.isfinite(value):  # the model never holds one where a number is written (validate)
        raise ValueError(f"not a finite number: {value!r}")
    return repr(value)


def _vec(values: Iterable[float]) -> str:
    return "[" + ", ".join(_num(v) for v in values) + "]"


def _string(text: str) -> str:
    """A TOML basic string: quotes, backslashes and control characters escaped (TOML has no raw DEL)."""
    out = []
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ch == "\n":
            out.append("\\n")
        elif ch == "\t":
            out.append("\\t")
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _comment(text: str) -> str:
    """One comment line: line breaks and control characters become spaces (a comment ends at a newline)."""
    return "# " + "".join(" " if ord(ch) < 0x20 or ord(ch) == 0x7F else ch for ch in text).rstrip() if text \
        else "#"


def _table(items: Sequence[tuple[str, str]]) -> str:
    return "{ " + ", ".join(f"{k} = {v}" for k, v in items) + " }"


def _pose(pose: Pose) -> str:
    return _table([("xyz", _vec(pose.xyz)), ("rpy", _vec(pose.rpy))])


def _limits(limits: Limits, where: tuple[str, str]) -> str | None:
    items = []
    if limits.position != (-math.inf, math.inf):
        if not all(math.isfinite(v) for v in limits.position):  # the reader takes both bounds or none
            lo, hi = limits.position
            raise ModelError(where[0], f"{where[1]}.limits.position",
                             detail=f"a model file gives both position limits or neither, got [{lo}, {hi}]")
        items.append(("position", _vec(limits.position)))
    if math.isfinite(limits.velocity):
        items.append(("velocity", _num(limits.velocity)))
    if math.isfinite(limits.effort):
        items.append(("effort", _num(limits.effort)))
    return _table(items) if items else None


def _drive(drive: Drive) -> str | None:
    default = Drive()
    items = []
    for key in ("rotor_inertia", "gear_ratio", "viscous"):
        if getattr(drive, key) != getattr(default, key):
            items.append((key, _num(getattr(drive, key))))
    negative = getattr(drive, "coulomb_negative", None)
    if negative is not None:
        items.append(("coulomb", _table([("positive", _num(drive.coulomb)), ("negative", _num(negative))])))
    elif drive.coulomb != 0.0:
        items.append(("coulomb", _num(drive.coulomb)))
    return _table(items) if items else None


def _link(link: Inertial) -> str | None:
    if link.box is not None:
        box = link.box
        return _table([("box", _table([("size", _vec(box.size)), ("center", _vec(box.center)),
                                       ("density", _num(box.density))]))])
    if link == Inertial():
        return None
    i = link.inertia
    named = [("ixx", i[0][0]), ("iyy", i[1][1]), ("izz", i[2][2]), ("ixy", i[0][1]), ("ixz", i[0][2]),
             ("iyz", i[1][2])]
    return _table([("mass", _num(link.mass)), ("com", _vec(link.com)),
                   ("inertia", _table([(k, _num(v)) for k, v in named]))])


def _joint(joint: Joint, where: tuple[str, str]) -> list[str]:
    lines = ["[[joints]]", f"name = {_string(joint.name)}", f"type = {_string(joint.type)}"]
    if joint.placed:
        assert joint.origin is not None
        lines += [f"origin = {_pose(joint.origin)}", f"axis = {_vec(joint.axis)}"]
    else:
        lines += [f"a = {_num(joint.a)}", f"alpha = {_num(joint.alpha)}", f"d = {_num(joint.d)}"]
        if joint.type == "prismatic" and joint.theta != 0.0:
            lines.append(f"theta = {_num(joint.theta)}")
    if joint.offset != 0.0:
        lines.append(f"offset = {_num(joint.offset)}")
    if joint.flip:
        lines.append("flip = true")
    parts = (("limits", _limits(joint.limits, where)), ("drive", _drive(joint.drive)), ("link", _link(joint.link)))
    for key, text in parts:
        if text is not None:
            lines.append(f"{key} = {text}")
    return lines


def dumps(model: RobotModel, *, source: str | None = None, notes: Sequence[str] = ()) -> str:
    """``model`` as model-file TOML (radians, SI units), with a comment header naming ``source`` (the file it
    was made from, if any) followed by ``notes`` (one comment line each)."""
    origin = f"imported from {source}" if source else "written by armgen"
    lines = [_comment(f"{model.name}: armgen model file, {origin}."), *(_comment(n) for n in notes),
             "# Units: lengths m, angles rad (angle_unit), masses kg, inertia kg·m² about the COM in link-frame axes."]
    if any(j.placed for j in model.joints):
        lines.append("# Placed joints: link_{i-1}_T_link_i = origin · M(q), M turning about / sliding along axis by "
                     "q + offset.")
    lines += ["",
              'angle_unit = "rad"',
              f"name = {_string(model.name)}"]
    if model.description:
        lines.append(f"description = {_string(model.description)}")
    if model.notes:  # what the import did to the source's numbers; kept in the manifest when derived
        lines += ["notes = [", *(f"  {_string(n)}," for n in model.notes), "]"]
    lines.append(f"gravity = {_vec(model.gravity)}")
    if model.convention != "standard":
        lines.append(f"dh_convention = {_string(model.convention)}")
    for key, pose in (("base", model.base), ("tool", model.tool)):
        if pose != Pose():
            lines.append(f"{key} = {_pose(pose)}")
    if model.elementary:
        steps = [_table([("op", _string(s.op)), ("joint", str(s.joint))]) if s.joint is not None
                 else _table([("op", _string(s.op)), ("value", _num(s.value))]) for s in model.elementary]
        lines += ["elementary = [", *(f"  {s}," for s in steps), "]"]
    for i, joint in enumerate(model.joints):
        lines += ["", *_joint(joint, (model.name, f"joints[{i}]"))]
    if model.configurations:
        lines += ["", "[configurations]", *(f"{name} = {_vec(q)}" for name, q in model.configurations)]
    return "\n".join(lines) + "\n"
