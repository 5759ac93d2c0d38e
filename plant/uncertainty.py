"""Uncertainty sets: the ranges of the values a real strip may take (a scene's ``[uncertainty]``).

Each key is an :func:`plant.override` key (``h_top``, ``h_bottom``, ``ambient`` [°C], ``power``
[W], ``power_max`` [W], ``layers.N.KEY``, ``layers.N.shrink_shift`` [K],
``layers.N.shrink_scale`` [-]) or a sensor key (:data:`SENSOR_KEYS`: ``sensor.noise`` [K RMS],
``sensor.bias`` [K] of the thermometer; ``sensor.curvature.rate`` [frames/s],
``sensor.curvature.noise`` [-, relative to the radius], ``sensor.curvature.latency`` [s],
``sensor.curvature.dropout`` [-] of the curvature sensor).  Its value is an absolute range
``[low, high]`` or a relative one ``{ factor = [low, high] }`` (times the scene's nominal value).
:func:`parse_uncertainty` reads and validates the table; the frozen :class:`UncertaintySet`
gives the resolved bounds, the corners, a scrambled Sobol sample and the nominal point, all as
override dicts.  The format is described in docs/scenes.md.

This module does not import the scene module: the scene passes in its nominal values and a
check that a point lies in the validity domain (:func:`plant.override`).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .scene_values import SceneError, read_numbers

__all__ = [
    "MAX_CORNER_KEYS",
    "SENSOR_KEYS",
    "UncertainRange",
    "UncertaintySet",
    "check_sensor_targets",
    "parse_uncertainty",
]

#: Sensor keys and the smallest value each may take (None: any finite value).
SENSOR_KEYS: dict[str, float | None] = {
    "sensor.noise": 0.0,
    "sensor.bias": None,
    "sensor.curvature.rate": 0.0,
    "sensor.curvature.noise": 0.0,
    "sensor.curvature.latency": 0.0,
    "sensor.curvature.dropout": 0.0,
}

# sensor keys whose range must stay strictly inside (floor, ceiling): a rate > 0, a relative noise
# and a dropout probability < 1
_SENSOR_OPEN: dict[str, tuple[float | None, float | None]] = {
    "sensor.curvature.rate": (0.0, None),
    "sensor.curvature.noise": (None, 1.0),
    "sensor.curvature.dropout": (None, 1.0),
}

#: Most keys with a non-degenerate range for which :meth:`UncertaintySet.corners` lists all
#: 2^d corners (4096).
MAX_CORNER_KEYS = 12

# the joint corner that can leave the domain although each end alone does not: both faces at
# their least convection (h = 0 on both is singular), the most power against the least capability
_JOINT_LOW = ("h_top", "h_bottom", "power_max")
_JOINT_HIGH = ("power",)


@dataclass(frozen=True)
class UncertainRange:
    """One entry of an ``[uncertainty]`` table, as written.

    Attributes
    ----------
    key : str
        The override or sensor key (dotted, ``layers.1.diffusivity``).
    low, high : float
        The range as written: absolute values in the key's unit, or factors [-].
    relative : bool
        True for ``{ factor = [low, high] }`` (times the scene's nominal value).
    """

    key: str
    low: float
    high: float
    relative: bool = False

    def as_toml(self) -> list[float] | dict[str, list[float]]:
        """The TOML value of this entry (``[low, high]`` or ``{ factor = [low, high] }``).

        Returns
        -------
        list of float or dict
            ``[low, high]`` in the key's unit, or ``{"factor": [low, high]}`` [-].
        """
        pair = [self.low, self.high]
        return {"factor": pair} if self.relative else pair


@dataclass(frozen=True)
class UncertaintySet:
    """What is not known about a strip: one range per key, resolved against a nominal scene.

    Attributes
    ----------
    ranges : tuple of UncertainRange
        The entries as written (the ``[uncertainty]`` table).
    nominal_values : tuple of float or None
        The scene's nominal value of each key (None for sensor keys), in the keys' units.
    """

    ranges: tuple[UncertainRange, ...]
    nominal_values: tuple[float | None, ...]

    @property
    def keys(self) -> tuple[str, ...]:
        """The uncertain keys, in table order."""
        return tuple(r.key for r in self.ranges)

    @property
    def bounds(self) -> dict[str, tuple[float, float]]:
        """Absolute ``(low, high)`` per key, factors resolved (units of each key: [K], [W], ...)."""
        return {
            r.key: _resolve(r, nom) for r, nom in zip(self.ranges, self.nominal_values, strict=True)
        }

    def nominal(self) -> dict[str, float]:
        """The nominal point: the scene's values; keys without one (shifts, sensors) nearest 0.

        Returns
        -------
        dict of str to float
            One value per key (the ideal sensor, clipped into its range: noise 0 K, bias 0 K).
        """
        out: dict[str, float] = {}
        bounds = self.bounds
        for key, nom in zip(self.keys, self.nominal_values, strict=True):
            low, high = bounds[key]
            out[key] = float(nom) if nom is not None else float(min(max(0.0, low), high))
        return out

    def corners(self) -> list[dict[str, float]]:
        """Every corner of the box: 2^d override dicts over the d keys with ``low < high``.

        Keys whose range is a single value keep it in every corner.

        Returns
        -------
        list of dict
            Lexicographic order, the first key varying slowest, ``low`` before ``high``.

        Raises
        ------
        ValueError
            If more than :data:`MAX_CORNER_KEYS` keys have a non-degenerate range (name them).
        """
        bounds = self.bounds
        free = [k for k, (lo, hi) in bounds.items() if lo < hi]
        if len(free) > MAX_CORNER_KEYS:
            raise ValueError(
                f"uncertainty: {len(free)} keys vary ({', '.join(free)}); corners() lists at most "
                f"2^{MAX_CORNER_KEYS} corners — sample() the set instead"
            )
        fixed = {k: lo for k, (lo, hi) in bounds.items() if lo == hi}
        out = []
        for ends in itertools.product((0, 1), repeat=len(free)):
            point = dict(fixed)
            point.update({k: bounds[k][e] for k, e in zip(free, ends, strict=True)})
            out.append({k: point[k] for k in self.keys})
        return out

    def sample(self, n: int, seed: int | None = None) -> list[dict[str, float]]:
        """``n`` points of a scrambled Sobol sequence over the box (reproducible by ``seed``).

        Parameters
        ----------
        n : int
            Number of points (≥ 1); the first ``n`` of a 2^m sequence, m = ceil(log2 n).
        seed : int, optional
            Seed of the scrambling (the same seed gives the same points).

        Returns
        -------
        list of dict
            Override dicts (plant and sensor keys, the keys' units).
        """
        from scipy.stats import qmc

        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ValueError(f"uncertainty.sample: n must be an integer >= 1, got {n!r}")
        if not self.ranges:
            return [{} for _ in range(n)]
        bounds = self.bounds
        lows = np.array([bounds[k][0] for k in self.keys])
        highs = np.array([bounds[k][1] for k in self.keys])
        unit = qmc.Sobol(len(self.keys), scramble=True, seed=seed).random_base2(
            max(0, math.ceil(math.log2(n)))
        )[:n]
        points = lows + unit * (highs - lows)
        return [dict(zip(self.keys, map(float, row), strict=True)) for row in points]

    def split(self, point: Mapping[str, float]) -> tuple[dict[str, float], dict[str, float]]:
        """Split one point into plant overrides and sensor settings.

        Parameters
        ----------
        point : mapping of str to float
            A point of the set (:meth:`corners`, :meth:`sample`, :meth:`nominal`).

        Returns
        -------
        plant_overrides : dict
            The keys :func:`plant.override` accepts.
        sensor : dict
            The sensor keys without their ``sensor.`` prefix: the thermometer's ``noise`` [K
            RMS] and ``bias`` [K], and the curvature sensor's ``curvature.rate`` [frames/s],
            ``curvature.noise`` [-], ``curvature.latency`` [s], ``curvature.dropout`` [-]
            (:func:`controllers.sensor_models` builds both sensors from this dict).
        """
        plant_part = {k: float(v) for k, v in point.items() if k not in SENSOR_KEYS}
        sensor = {k.split(".", 1)[1]: float(v) for k, v in point.items() if k in SENSOR_KEYS}
        return plant_part, sensor


def _resolve(entry: UncertainRange, nominal: float | None) -> tuple[float, float]:
    """Absolute bounds of one entry (factors times the nominal value, in increasing order)."""
    if not entry.relative:
        return entry.low, entry.high
    assert nominal is not None  # parse_uncertainty refuses factors without a nominal value
    a, b = entry.low * nominal, entry.high * nominal
    return (min(a, b), max(a, b))


def _is_group(key: str) -> bool:
    """Whether ``key`` only groups keys: ``layers``, ``layers.N``, ``sensor``, ``sensor.curvature``.

    Any other key names one range, so a table under it is a range's form, not a key group.
    """
    parts = key.split(".")
    if parts[0] == "layers":
        return len(parts) == 1 or (len(parts) == 2 and parts[1].isdigit())
    return key in ("sensor", "sensor.curvature")


def _flatten(value: Mapping[str, Any], prefix: str) -> Iterator[tuple[str, Any]]:
    """(dotted key, value) pairs; a table under a key group is joined to it with dots.

    TOML reads an unquoted dotted key ``layers.1.diffusivity = ...`` as nested tables.  A table
    under a key that names one range (``ambient = { scale = [...] }``, or ``factor`` with other
    keys beside it) is yielded as it is, so :func:`_read_entry` refuses its form by that key.
    """
    for k, v in value.items():
        key = f"{prefix}.{k}" if prefix else str(k)
        if isinstance(v, Mapping) and "factor" not in v and _is_group(key):
            yield from _flatten(v, key)
        else:
            yield key, v


def _read_entry(key: str, value: Any, nominal: float | None) -> UncertainRange:
    """One entry, checked for shape, finiteness and order (``uncertainty.KEY`` in errors).

    ``nominal`` is the scene's value that a factor scales (None: the key has none).
    """
    where = f"uncertainty.{key}"
    relative = isinstance(value, Mapping)
    if relative and set(value) != {"factor"}:
        raise SceneError(
            where, f"expected [low, high] or {{ factor = [low, high] }} alone, got {value!r}"
        )
    raw = value["factor"] if relative else value
    if isinstance(raw, str | bytes) or not hasattr(raw, "__len__") or len(raw) != 2:
        raise SceneError(
            where, f"expected [low, high] or {{ factor = [low, high] }}, got {value!r}"
        )
    low, high = read_numbers(raw, f"{where}.factor" if relative else where, min_len=2)
    if not low <= high:
        raise SceneError(where, f"needs low <= high, got {value!r}")
    if relative and nominal is None:
        raise SceneError(
            where, f"{key} has no nominal value to scale; give an absolute range, got {value!r}"
        )
    # a face held at its ambient (h = "inf") has no finite value to scale
    if relative and nominal is not None and not math.isfinite(nominal):
        raise SceneError(
            where, f"the scene's {key} is {nominal!r}, which no factor scales to a finite value; "
            f"give an absolute range, got {value!r}",
        )
    if relative and not low > 0:
        raise SceneError(where, f"factors must be > 0, got {value!r}")
    return UncertainRange(key, low, high, relative)


def parse_uncertainty(
    value: Any,
    nominal_of: Callable[[str], float | None],
    check: Callable[[Mapping[str, float]], object],
) -> UncertaintySet:
    """Read and validate an ``[uncertainty]`` table.

    Parameters
    ----------
    value : mapping
        The table (keys as in the module docstring; nested tables are joined with dots).
    nominal_of : callable
        The nominal scene's value of a plant key (None if it has none, e.g. ``shrink_shift``);
        raises :class:`SceneError` for a key :func:`plant.override` does not know.
    check : callable
        Applies a plant override dict to the nominal scene (:func:`plant.override`); raises
        :class:`SceneError` if the point leaves the validity domain.

    Returns
    -------
    UncertaintySet

    Raises
    ------
    SceneError
        Naming ``uncertainty.KEY`` and quoting the value: a bad shape, a non-finite number,
        low > high, a factor ≤ 0 or without a nominal value, an unknown key, or a range whose
        ends (alone, or the joint corner of both h and the powers) leave the validity domain.
    """
    if not isinstance(value, Mapping):
        raise SceneError("uncertainty", f"expected a table, got {type(value).__name__} {value!r}")
    ranges: list[UncertainRange] = []
    nominals: list[float | None] = []
    for key, raw in _flatten(value, ""):
        if key in (r.key for r in ranges):  # quoted "layers.1.KEY" and a [layers.1] table
            raise SceneError(f"uncertainty.{key}", f"given twice (the second is {raw!r})")
        if key in SENSOR_KEYS:
            nominal = None
        elif key.startswith("sensor."):
            raise SceneError(
                f"uncertainty.{key}",
                f"unknown sensor key (allowed: {', '.join(SENSOR_KEYS)}), got {raw!r}",
            )
        else:
            nominal = _plant_nominal(key, raw, nominal_of)
        entry = _read_entry(key, raw, nominal)
        ranges.append(entry)
        nominals.append(nominal)
    out = UncertaintySet(tuple(ranges), tuple(nominals))
    _check_domain(out, check)
    return out


def check_sensor_targets(uset: UncertaintySet, has_camera: bool, max_rate: float) -> None:
    """Refuse camera ranges that no run would use, and rates the harness cannot sample.

    Parameters
    ----------
    uset : UncertaintySet
        The parsed set.
    has_camera : bool
        Whether the scene's ``[sensor]`` table has a curvature sensor.
    max_rate : float
        Highest frame rate a scene may state [frames/s].

    Raises
    ------
    SceneError
        Naming ``uncertainty.sensor.curvature.KEY``: a camera key on a scene without a camera
        (unless the set also gives ``sensor.curvature.rate``, which adds one), or a rate range
        above ``max_rate``.
    """
    keys = set(uset.keys)
    camera_keys = sorted(k for k in keys if k.startswith("sensor.curvature."))
    if camera_keys and not has_camera and "sensor.curvature.rate" not in keys:
        raise SceneError(
            f"uncertainty.{camera_keys[0]}",
            "the scene has no curvature sensor ([sensor.curvature]), so no run would use this "
            "range; add a [sensor.curvature] table to the scene (the curvature controller "
            "needs one)",
        )
    if "sensor.curvature.rate" in keys:
        high = uset.bounds["sensor.curvature.rate"][1]
        if high > max_rate:
            raise SceneError(
                "uncertainty.sensor.curvature.rate",
                f"{high!r} frames/s exceeds {max_rate:g} frames/s",
            )


def _plant_nominal(key: str, raw: Any, nominal_of: Callable[[str], float | None]) -> float | None:
    """The nominal value of a plant key; an unknown key becomes ``uncertainty.KEY``."""
    try:
        return nominal_of(key)
    except SceneError as exc:
        raise SceneError(f"uncertainty.{key}", f"{exc} (value {raw!r})") from None


def _check_domain(uset: UncertaintySet, check: Callable[[Mapping[str, float]], object]) -> None:
    """Every end of every range, and the joint corner, lies in the validity domain."""
    bounds = uset.bounds
    entries = {r.key: r for r in uset.ranges}
    for key, (low, high) in bounds.items():
        written = entries[key].as_toml()
        floor = SENSOR_KEYS.get(key)
        if key in SENSOR_KEYS:
            if floor is not None and low < floor:
                raise SceneError(f"uncertainty.{key}", f"must be >= {floor:g}, got {written!r}")
            above, below = _SENSOR_OPEN.get(key, (None, None))
            if above is not None and not low > above:
                raise SceneError(f"uncertainty.{key}", f"must be > {above:g}, got {written!r}")
            if below is not None and not high < below:
                raise SceneError(f"uncertainty.{key}", f"must be < {below:g}, got {written!r}")
            continue
        if key.endswith(".shrink_scale") and not low > 0:
            raise SceneError(f"uncertainty.{key}", f"the scale must stay > 0, got {written!r}")
        for end in (low, high):
            try:
                check({key: end})
            except SceneError as exc:
                raise SceneError(
                    f"uncertainty.{key}",
                    f"{written!r} leaves the validity domain at {end!r}: {exc}",
                ) from None
    joint = {k: bounds[k][0] for k in _JOINT_LOW if k in bounds}
    joint.update({k: bounds[k][1] for k in _JOINT_HIGH if k in bounds})
    if len(joint) > 1:
        try:
            check(joint)
        except SceneError as exc:
            raise SceneError(
                "uncertainty", f"the corner {joint!r} leaves the validity domain: {exc}"
            ) from None
