"""Strip geometry a scene declares beyond the 1-D model: heater coverage, serpentine, end faces.

The 1-D model assumes a heater covering the whole strip uniformly and end faces that lose nothing.
A scene says where this is not so with these keys (docs/scenes.md, "Strip geometry"), read here and
used by the fidelity ladder (:mod:`plant.ladder`):

- ``[heater]`` ``coverage`` (0 < c ≤ 1, default 1): the fraction of the strip's length covered by
  a centred heater patch; ``trace_width`` and ``pitch`` [m] (both or neither): a serpentine whose
  traces of that width repeat at that pitch inside the patch;
- ``[environment]`` ``edges = "insulated" | "convective"`` (default insulated): the two end
  faces; ``h_edge`` [W/(m² K)]: their convection coefficient (only with ``convective``; default
  the mean of ``h_bottom`` and ``h_top``).

The strip's length is ``control.strip_length`` (one length per strip, also used for stride): a
scene that declares any of the above away from its default needs it, in a ``[control]`` table that
may hold only that key.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

from .scene_values import SceneError, read_number

__all__ = [
    "GEOMETRY_KEYS",
    "StripGeometry",
    "geometry_to_dict",
    "parse_geometry",
    "split_geometry",
]

EdgeKind = Literal["insulated", "convective"]

#: table -> the geometry keys it may hold (removed before the table's own validation)
GEOMETRY_KEYS: dict[str, tuple[str, ...]] = {
    "heater": ("coverage", "trace_width", "pitch"),
    "environment": ("edges", "h_edge"),
}


@dataclass(frozen=True)
class StripGeometry:
    """What a scene declares about its strip beyond the 1-D model (the defaults are the 1-D model).

    The strip's length is not stored here: it is ``control.strip_length`` (checked at loading).

    Attributes
    ----------
    coverage : float
        Fraction (0, 1] of the strip's length covered by the centred heater patch [-].
    trace_width, pitch : float or None
        Serpentine trace width and pitch [m] (both or neither; ``trace_width < pitch``).
    edges : {"insulated", "convective"}
        The two end faces.
    h_edge : float or None
        End faces' convection coefficient [W/(m² K)] (``convective`` only; None: the mean of the
        two faces').
    """

    coverage: float = 1.0
    trace_width: float | None = None
    pitch: float | None = None
    edges: EdgeKind = "insulated"
    h_edge: float | None = None

    @property
    def one_d(self) -> bool:
        """True when the declared strip is the 1-D model's: full uniform heater, insulated ends."""
        return self.coverage == 1.0 and self.pitch is None and self.edges == "insulated"

    @property
    def serpentine(self) -> bool:
        """True when the heater is a serpentine of traces."""
        return self.pitch is not None


def split_geometry(data: Mapping[str, Any]) -> tuple[Mapping[str, Any], dict[str, Any]]:
    """The scene data without the geometry keys, and those keys by path (``"heater.coverage"``).

    Tables that are not mappings are left alone, so that their own validation reports them.

    Parameters
    ----------
    data : mapping
        The scene's TOML-structured data.

    Returns
    -------
    rest : mapping
        ``data`` with the keys of :data:`GEOMETRY_KEYS` removed from their tables.
    found : dict
        Key path -> raw value of each geometry key given (read by :func:`parse_geometry`).
    """
    found: dict[str, Any] = {}
    top = dict(data)
    for table, keys in GEOMETRY_KEYS.items():
        tab = top.get(table)
        if isinstance(tab, Mapping) and any(k in tab for k in keys):
            top[table] = {k: v for k, v in tab.items() if k not in keys}
            found.update({f"{table}.{k}": tab[k] for k in keys if k in tab})
    return top, found


def _edges(raw: dict[str, Any], h_faces: tuple[float, float]) -> tuple[EdgeKind, float | None]:
    """``environment.edges`` and ``environment.h_edge``, validated."""
    edges = raw.get("environment.edges", "insulated")
    if edges not in ("insulated", "convective"):
        raise SceneError(
            "environment.edges", f'expected "insulated" or "convective", got {edges!r}'
        )
    if "environment.h_edge" not in raw:
        if edges == "convective" and any(math.isinf(h) for h in h_faces):
            raise SceneError(
                "environment.h_edge",
                "missing: a face has h = inf, so the faces' mean is no end-face coefficient; "
                "give h_edge [W/(m² K)]",
            )
        return edges, None
    if edges != "convective":
        raise SceneError(
            "environment.h_edge",
            f'{raw["environment.h_edge"]!r}: only with environment.edges = "convective"',
        )
    return edges, read_number(raw["environment.h_edge"], "environment.h_edge", nonnegative=True)


def _serpentine(raw: dict[str, Any]) -> tuple[float | None, float | None]:
    """``heater.trace_width`` and ``heater.pitch``, validated (both or neither)."""
    given = [k for k in ("heater.trace_width", "heater.pitch") if k in raw]
    if not given:
        return None, None
    if len(given) == 1:
        other = "heater.pitch" if given[0] == "heater.trace_width" else "heater.trace_width"
        raise SceneError(other, f"missing: a serpentine needs it with {given[0]}")
    width = read_number(raw["heater.trace_width"], "heater.trace_width", positive=True)
    pitch = read_number(raw["heater.pitch"], "heater.pitch", positive=True)
    if not width < pitch:
        raise SceneError(
            "heater.trace_width", f"{width!r} m must be below heater.pitch {pitch!r} m"
        )
    return width, pitch


def parse_geometry(
    raw: dict[str, Any], strip_length: float | None, h_faces: tuple[float, float]
) -> StripGeometry:
    """The geometry keys (from :func:`split_geometry`), validated into a :class:`StripGeometry`.

    Parameters
    ----------
    raw : dict
        Key path -> value.
    strip_length : float or None
        The scene's ``control.strip_length`` [m].
    h_faces : tuple of float
        ``h_bottom``, ``h_top`` [W/(m² K)].

    Returns
    -------
    StripGeometry
        Heater coverage [-], serpentine trace width and pitch [m] (or None), edge kind and edge
        coefficient [W/(m² K)] (or None); the 1-D defaults for keys not given.

    Raises
    ------
    SceneError
        Naming the key: a coverage outside (0, 1], half a serpentine, a trace not narrower than
        its pitch or wider than the patch, an unknown ``edges``, ``h_edge`` without convective
        edges, or a declared geometry without ``control.strip_length``.
    """
    coverage = 1.0
    if "heater.coverage" in raw:
        coverage = read_number(raw["heater.coverage"], "heater.coverage")
        if not 0.0 < coverage <= 1.0:
            raise SceneError("heater.coverage", f"must lie in (0, 1], got {coverage!r}")
    width, pitch = _serpentine(raw)
    edges, h_edge = _edges(raw, h_faces)
    geometry = StripGeometry(coverage, width, pitch, edges, h_edge)
    if geometry.one_d:
        return geometry
    first = (
        "heater.coverage"
        if coverage < 1.0
        else "heater.pitch"
        if pitch is not None
        else "environment.edges"
    )
    if strip_length is None:
        raise SceneError(
            first,
            f"{raw[first]!r} needs the strip's length for the 2-D section: give "
            "control.strip_length [m] (a [control] table may hold only that key)",
        )
    if width is not None and width > coverage * strip_length:
        raise SceneError(
            "heater.trace_width",
            f"{width!r} m does not fit into the heater patch of {coverage * strip_length!r} m "
            "(heater.coverage × control.strip_length)",
        )
    return geometry


def geometry_to_dict(geometry: StripGeometry, out: dict[str, Any]) -> None:
    """Write the non-default geometry keys into ``out["heater"]`` / ``out["environment"]``.

    Parameters
    ----------
    geometry : StripGeometry
        The geometry: coverage [-], trace width and pitch [m], edges, ``h_edge`` [W/(m² K)].
    out : dict
        A scene's TOML-structured dict with ``heater`` and ``environment`` tables; changed in
        place (keys at their 1-D defaults are not written).
    """
    heater, env = out["heater"], out["environment"]
    if geometry.coverage != 1.0:
        heater["coverage"] = geometry.coverage
    if geometry.trace_width is not None:
        heater["trace_width"] = geometry.trace_width
        heater["pitch"] = geometry.pitch
    if geometry.edges != "insulated":
        env["edges"] = geometry.edges
    if geometry.h_edge is not None:
        env["h_edge"] = geometry.h_edge
