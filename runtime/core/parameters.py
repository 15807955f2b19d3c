"""The dynamic (standard) and base parameter sets a manifest carries, for identification.

``armgen derive`` writes them beside ``regressor`` and ``base_regressor``
(``armgen.derive.identification``): the standard vector π, per link
``m, mx, my, mz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz`` (first moments m·c [kg·m] and the
inertia about the link frame origin [kg·m²], link-frame axes, Pinocchio's order),
then per joint ``armature``, ``viscous``, ``coulomb`` (and ``coulomb_negative``
where the model's Coulomb friction is asymmetric); and the b base parameters,
π_base = K π (``standard_to_base``, b × p), with ``regressor(q, qd, qdd) @ π ==
base_regressor(q, qd, qdd) @ (K π) == inverse_dynamics(q, qd, qdd)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .manifest import ManifestError


@dataclass(frozen=True)
class ParameterSets:
    """Names, units and nominal values of the standard and base parameters (arrays read-only).

    ``base_expressions[k]``: base parameter k as a combination of standard ones
    (``"Izz2 + 0.16*m3 + ..."``); ``unidentifiable``: standard parameters that
    never act on τ; ``base_columns[k]``: the standard parameter whose column of
    the regressor is base column k.
    """

    names: tuple[str, ...]
    units: tuple[str, ...]
    nominal: np.ndarray
    base_names: tuple[str, ...]
    base_units: tuple[str, ...]
    base_expressions: tuple[str, ...]
    base_nominal: np.ndarray
    base_columns: tuple[int, ...]
    standard_to_base: np.ndarray
    unidentifiable: tuple[str, ...]

    def to_base(self, dynamic_parameters: Any) -> np.ndarray:
        """π_base = K π for π of shape (p,) or a batch (N, p)."""
        pi = np.asarray(dynamic_parameters, dtype=float)
        p = len(self.names)
        if pi.shape[-1:] != (p,) or pi.ndim > 2:
            raise ValueError(f"to_base_parameters: dynamic_parameters: expected shape ({p},) or (N, {p}) (the "
                             f"manifest's dynamic_parameters: {', '.join(self.names[:3])}, ...), got {pi.shape}")
        return pi @ self.standard_to_base.T


def _read_only(values: Any, shape: tuple[int, ...] | None = None) -> np.ndarray:
    a = np.array(values, dtype=float)
    if shape is not None:
        a = a.reshape(shape)
    a.flags.writeable = False
    return a


def read(manifest: dict[str, Any], where: str) -> ParameterSets | None:
    """The parameter sets of a manifest, or None for a build without them (kinematics only, parametric).

    Raises:
        ManifestError: the entries are present but inconsistent (counts, matrix shape).
    """
    standard = manifest.get("dynamic_parameters")
    base = manifest.get("base_parameters")
    if standard is None or base is None:
        return None
    try:
        names = tuple(str(p["name"]) for p in standard)
        p = len(names)
        rows = base["parameters"]
        b = int(base["count"])
        matrix = _read_only(base["standard_to_base"])
        if len(rows) != b or matrix.shape != (b, p):
            raise ValueError(f"count {b}, {len(rows)} base parameters, standard_to_base {matrix.shape} for {p} "
                             f"standard parameters")
        return ParameterSets(
            names=names, units=tuple(str(q["unit"]) for q in standard),
            nominal=_read_only([q["value"] for q in standard]),
            base_names=tuple(str(r["name"]) for r in rows), base_units=tuple(str(r["unit"]) for r in rows),
            base_expressions=tuple(str(r["expression"]) for r in rows),
            base_nominal=_read_only([r["value"] for r in rows]),
            base_columns=tuple(int(r["column"]) for r in rows),
            standard_to_base=matrix, unidentifiable=tuple(str(u) for u in base["unidentifiable"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise ManifestError(f"{where}/manifest.json: dynamic_parameters/base_parameters: {exc}: regenerate the "
                            f"folder with `armgen derive`") from None
