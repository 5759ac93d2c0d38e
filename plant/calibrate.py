"""Calibration: least-squares identification of scene parameters from measured data.

Measured data are :class:`Observation` s (radius, heater temperature, profile maximum or curvature
at a given time, or at steady state, under any heater schedule).  What is fitted is named by key
paths into the scene dict (:class:`ScalarParameter`, e.g. ``"layers[1].diffusivity"``,
``"environment.h_top"``, ``"heater.power"``) and by a monotone shrink-curve parameterisation
(:class:`ShrinkCurveParameters`).  :func:`calibrate` runs :func:`scipy.optimize.least_squares`
(trust-region reflective, box bounds) on the exact modal Wiener model and returns a
:class:`CalibrationReport`: the fitted scene, the residual of every datum, standard errors and
correlations from the Jacobian, the condition number, and warnings (ill conditioning, parameters
on a bound, data that are not fitted, solver failure).

Residuals are weighted:

- radius: ``ln(R_model / R_measured) / sigma`` (``sigma`` relative, default 1 %),
- temperature: ``(T_model − T_measured) / sigma`` (``sigma`` in K, default 0.5 K),
- curvature: ``(κ_model − κ_measured) / sigma`` (``sigma`` in 1/m, default 1 1/m).

Monotone shrink curve by construction ("stick breaking").  With ``T_lo`` the lower limit, ``T_e``
and ``s_e`` the end knot, the curve is ``(T_lo, 0), (T_0, 0), (T_1, s_1) … (T_K, s_K), (T_e, s_e)``
with internal fractions ``f_i, g_i ∈ [0, 1]`` and shifted temperatures ``T'_i = T_i − (i+1) δ``
(δ: the smallest knot spacing, ``H = T_e − (K+2) δ``)::

    T'_0 = T_lo + f_0 (H − T_lo),      T'_i = T'_{i−1} + f_i (H − T'_{i−1}),
    s_1 = g_1 s_e,                     s_i = s_{i−1} + g_i (s_e − s_{i−1}),

so every point of the box ``0 ≤ f, g ≤ 1`` is a valid, monotone curve (knots at least δ apart)
and the optimiser needs nothing but box bounds.  Positive physical scalars are fitted in log space.

The module also holds the scene → dict → TOML writer (:func:`scene_to_dict`,
:func:`dump_scene_toml`) and the calibration of the seed paper's preset
(:func:`paper_calibration`, :func:`write_paper_presets`; reproduce with
``python -m plant.calibrate paper --write plant/scenes``).
"""

from __future__ import annotations

import argparse
import copy
import csv
import json
import math
import re
import sys
import time
from collections import OrderedDict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal, TypeAlias

import numpy as np
from numpy.typing import NDArray

from .curvature import CurvatureMap, curvature_map
from .model import Plant
from .modes import steady_profile
from .response import modal_outputs
from .scene import (
    Scene,
    SceneError,
    Schedule,
    ShrinkCurve,
    load_scene,
    scene_to_dict,
    schedule_segments,
)

__all__ = [
    "DEFAULT_SIGMA",
    "PAPER_ANCHORS",
    "QUANTITIES",
    "CalibrationReport",
    "Datum",
    "DatumFit",
    "Observation",
    "ParameterEstimate",
    "ScalarParameter",
    "ShrinkCurveParameters",
    "calibrate",
    "dump_scene_toml",
    "dumps_toml",
    "get_key_path",
    "main",
    "paper_calibration",
    "paper_observations",
    "paper_start_scene",
    "read_observations_csv",
    "scene_to_dict",
    "set_key_path",
    "shrink_curve_starts",
    "write_paper_presets",
]

Quantity = Literal["radius_mm", "T_heater", "T_max", "curvature"]
QUANTITIES: tuple[str, ...] = ("radius_mm", "T_heater", "T_max", "curvature")
DEFAULT_SIGMA: dict[str, float] = {
    "radius_mm": 0.01,  # relative [-]
    "T_heater": 0.5,  # [K]
    "T_max": 0.5,  # [K]
    "curvature": 1.0,  # [1/m]
}
_UNITS = {"radius_mm": "mm", "T_heater": "°C", "T_max": "°C", "curvature": "1/m"}
_KAPPA_FLOOR = 1e-12  # [1/m]: a zero curvature counts as a radius of 1e15 mm (finite residual)
_PENALTY = 1e6  # weighted residual returned for parameter values the scene rejects

# =============================================================================================
# Observations
# =============================================================================================


@dataclass(frozen=True)
class Observation:
    """One measured value.

    Attributes
    ----------
    quantity : {"radius_mm", "T_heater", "T_max", "curvature"}
        What was measured: radius magnitude [mm], heater-plane temperature [°C], maximum
        temperature over the thickness [°C] or curvature [1/m].
    time : float or "steady"
        Time since heating started [s] (≥ 0), or ``"steady"`` for the steady state of constant
        heating at ``heater.power`` (the schedule is then ignored, as for ``steady`` in the SPEC).
    value : float
        Measured value in the unit of ``quantity``.
    sigma : float or None
        1-σ uncertainty: relative [-] for the radius, [K] for temperatures, [1/m] for curvature;
        ``None`` uses :data:`DEFAULT_SIGMA`.  The weight of the datum is ``1 / sigma``.
    schedule : Schedule or None
        Heater schedule under which the datum was taken; ``None`` means the scene's schedule.
    label : str
        Name used in reports.
    """

    quantity: Quantity
    time: float | Literal["steady"]
    value: float
    sigma: float | None = None
    schedule: Schedule | None = None
    label: str = ""

    def __post_init__(self) -> None:
        if self.quantity not in QUANTITIES:
            raise ValueError(
                f"Observation.quantity: unknown {self.quantity!r} "
                f"(allowed: {', '.join(QUANTITIES)})"
            )
        if self.time != "steady":
            if isinstance(self.time, bool) or not isinstance(self.time, int | float):
                raise ValueError(
                    f"Observation.time: expected seconds or 'steady', got {self.time!r}"
                )
            if not (math.isfinite(self.time) and self.time >= 0):
                raise ValueError(f"Observation.time: must be finite and >= 0, got {self.time!r}")
            object.__setattr__(self, "time", float(self.time))
        if not math.isfinite(self.value):
            raise ValueError(f"Observation.value: must be finite, got {self.value!r}")
        if self.quantity == "radius_mm" and not self.value > 0:
            raise ValueError(f"Observation.value: a radius must be > 0 mm, got {self.value!r}")
        if self.sigma is not None and not (math.isfinite(self.sigma) and self.sigma > 0):
            raise ValueError(f"Observation.sigma: must be finite and > 0, got {self.sigma!r}")
        if self.schedule is not None and not isinstance(self.schedule, Schedule):
            raise ValueError(
                f"Observation.schedule: expected a plant.scene.Schedule, got {self.schedule!r}"
            )

    @property
    def weight(self) -> float:
        """1 / sigma (see :attr:`sigma` for the units)."""
        return 1.0 / self.uncertainty

    @property
    def uncertainty(self) -> float:
        """The effective sigma (given or default)."""
        return DEFAULT_SIGMA[self.quantity] if self.sigma is None else float(self.sigma)

    @property
    def name(self) -> str:
        """``label`` or a generated ``quantity@time`` name."""
        if self.label:
            return self.label
        when = "steady" if self.time == "steady" else f"{self.time:g}s"
        return f"{self.quantity}@{when}"


Datum: TypeAlias = Observation


def _csv_number(text: str, where: str, column: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{where}: column {column!r}: not a number: {text!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"{where}: column {column!r}: must be finite, got {text!r}")
    return value


def read_observations_csv(
    path: str | Path,
    quantity: Quantity | None = None,
    schedule: Schedule | None = None,
    sigma: float | None = None,
) -> list[Observation]:
    """Read samples ``time, radius_mm`` (or ``T_heater``, ``T_max``, ``curvature``) from a CSV file.

    The first non-comment line is the header; lines starting with ``#`` and blank lines are
    skipped.  Columns: ``time`` [s] (a number ≥ 0 or the word ``steady``), one or more quantity
    columns named as in :data:`QUANTITIES` (the header selects the quantity), and optionally
    ``sigma`` (only with a single quantity column).  Every cell must be filled.

    Parameters
    ----------
    path : str or Path
        The CSV file.
    quantity : str, optional
        Read only this quantity column (it must be present); default all quantity columns.
    schedule : Schedule, optional
        Heater schedule of the experiment (default: the scene's, at calibration time).
    sigma : float, optional
        Uncertainty for every sample (relative for radius, K for temperatures); a ``sigma`` column
        takes precedence.  Default :data:`DEFAULT_SIGMA`.

    Returns
    -------
    list of Observation
        In file order, labelled ``"<file>:<line>"``.

    Raises
    ------
    ValueError
        Naming the file, line and column: unknown or missing columns, a wrong number of cells,
        non-numeric, NaN or infinite values, negative times, non-positive radii or sigmas, or no
        data rows.
    """
    file = Path(path)
    with file.open(newline="", encoding="utf-8") as handle:
        rows = [
            (number, row)
            for number, row in enumerate(csv.reader(handle), start=1)
            if row and any(cell.strip() for cell in row) and not row[0].lstrip().startswith("#")
        ]
    if not rows:
        raise ValueError(f"{file}: no header line")
    header_line, header_raw = rows[0]
    header = [cell.strip() for cell in header_raw]
    allowed = {"time", "sigma", *QUANTITIES}
    for column in header:
        if column not in allowed:
            raise ValueError(
                f"{file}:{header_line}: unknown column {column!r} "
                f"(allowed: time, {', '.join(QUANTITIES)}, sigma)"
            )
    if len(set(header)) != len(header):
        raise ValueError(f"{file}:{header_line}: duplicate column names in {header!r}")
    if "time" not in header:
        raise ValueError(f"{file}:{header_line}: missing column 'time'")
    present = [q for q in QUANTITIES if q in header]
    if quantity is not None:
        if quantity not in QUANTITIES:
            raise ValueError(f"quantity: unknown {quantity!r} (allowed: {', '.join(QUANTITIES)})")
        if quantity not in header:
            raise ValueError(f"{file}:{header_line}: no column {quantity!r} (header {header!r})")
        present = [quantity]
    if not present:
        raise ValueError(
            f"{file}:{header_line}: no quantity column (one of {', '.join(QUANTITIES)})"
        )
    if "sigma" in header and len(present) > 1:
        raise ValueError(
            f"{file}:{header_line}: a 'sigma' column needs exactly one quantity column, "
            f"got {present!r}"
        )
    out: list[Observation] = []
    for number, raw in rows[1:]:
        where = f"{file}:{number}"
        cells = [cell.strip() for cell in raw]
        if len(cells) != len(header):
            raise ValueError(f"{where}: {len(cells)} cells for {len(header)} columns {header!r}")
        record = dict(zip(header, cells, strict=True))
        for column, text in record.items():
            if text == "":
                raise ValueError(f"{where}: column {column!r} is empty")
        t_text = record["time"]
        t: float | Literal["steady"]
        if t_text.lower() == "steady":
            t = "steady"
        else:
            t = _csv_number(t_text, where, "time")
            if t < 0:
                raise ValueError(f"{where}: column 'time': negative time {t_text!r} s")
        row_sigma = sigma
        if "sigma" in record:
            row_sigma = _csv_number(record["sigma"], where, "sigma")
            if not row_sigma > 0:
                raise ValueError(f"{where}: column 'sigma': must be > 0, got {record['sigma']!r}")
        for q in present:
            value = _csv_number(record[q], where, q)
            if q == "radius_mm" and not value > 0:
                raise ValueError(f"{where}: column {q!r}: a radius must be > 0, got {record[q]!r}")
            out.append(Observation(q, t, value, row_sigma, schedule, f"{file.name}:{number}"))  # type: ignore[arg-type]
    if not out:
        raise ValueError(f"{file}: no data rows after the header")
    return out


# =============================================================================================
# Key paths into the scene dict
# =============================================================================================

_SEGMENT = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[[^\[\]]+\])*)$")
_POSITIVE_KEYS = {
    "thickness",
    "conductivity",
    "diffusivity",
    "modulus",
    "power",
    "area",
    "h_bottom",
    "h_top",
    "period",
    "on_time",
}


def _parse_key_path(path: str) -> list[str | int]:
    """``"layers[1].shrink_strain.strain[2]"`` → ``["layers", 1, "shrink_strain", "strain", 2]``.

    A bracket holding a non-integer selects the table of an array whose ``name`` equals it
    (``"layers[LCE-CB].diffusivity"``); it is kept as ``"[LCE-CB]"``.
    """
    if not isinstance(path, str) or not path:
        raise ValueError(f"key path must be a non-empty string, got {path!r}")
    tokens: list[str | int] = []
    for part in path.split("."):
        match = _SEGMENT.match(part)
        if match is None:
            raise ValueError(f"key path {path!r}: bad segment {part!r}")
        tokens.append(match.group(1))
        for index in re.findall(r"\[([^\[\]]+)\]", match.group(2)):
            index = index.strip()
            tokens.append(int(index) if re.fullmatch(r"-?\d+", index) else f"[{index}]")
    return tokens


def _step(node: Any, token: str | int, path: str) -> Any:
    if isinstance(token, int):
        if not isinstance(node, list):
            raise KeyError(f"key path {path!r}: [{token}] applied to a non-array")
        if not -len(node) <= token < len(node):
            raise KeyError(f"key path {path!r}: index {token} out of range (length {len(node)})")
        return node[token]
    if token.startswith("["):
        wanted = token[1:-1]
        if not isinstance(node, list):
            raise KeyError(f"key path {path!r}: {token} applied to a non-array")
        hits = [item for item in node if isinstance(item, Mapping) and item.get("name") == wanted]
        if len(hits) != 1:
            raise KeyError(f"key path {path!r}: {len(hits)} tables named {wanted!r}")
        return hits[0]
    if not isinstance(node, Mapping) or token not in node:
        raise KeyError(f"key path {path!r}: no key {token!r}")
    return node[token]


def get_key_path(data: Mapping[str, Any], path: str) -> Any:
    """Value at a key path such as ``"layers[1].diffusivity"`` in a scene dict.

    Raises
    ------
    KeyError
        Naming the path and the missing key or index.
    """
    node: Any = data
    for token in _parse_key_path(path):
        node = _step(node, token, path)
    return node


def set_key_path(data: dict[str, Any], path: str, value: Any) -> None:
    """Set the value at a key path (the parent must exist; the last key may be new)."""
    tokens = _parse_key_path(path)
    node: Any = data
    for token in tokens[:-1]:
        node = _step(node, token, path)
    last = tokens[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or not -len(node) <= last < len(node):
            raise KeyError(f"key path {path!r}: cannot set index {last}")
        node[last] = value
    elif last.startswith("["):
        raise KeyError(f"key path {path!r}: cannot end in a name selector")
    elif isinstance(node, dict):
        node[last] = value
    else:
        raise KeyError(f"key path {path!r}: parent is not a table")


# =============================================================================================
# Parameters
# =============================================================================================


@dataclass(frozen=True)
class ScalarParameter:
    """One scene number to fit, named by its key path.

    Attributes
    ----------
    path : str
        Key path into the scene dict, e.g. ``"layers[1].diffusivity"``,
        ``"layers[LCE-CB].modulus"``, ``"environment.h_top"``, ``"heater.power"``,
        ``"layers[1].shrink_strain.strain[2]"``.
    lower, upper : float or None
        Bounds in the parameter's own unit (``None``: unbounded; log-scaled parameters are
        positive anyway).
    log : bool or None
        Fit ln(value).  ``None``: log for the positive physical keys (thickness, conductivity,
        diffusivity, modulus, power, area, h_bottom, h_top, period, on_time) when the start is > 0.
    initial : float or None
        Start value (default: the scene's current value).
    """

    path: str
    lower: float | None = None
    upper: float | None = None
    log: bool | None = None
    initial: float | None = None

    def _use_log(self, start: float) -> bool:
        if self.log is not None:
            return self.log
        last = _parse_key_path(self.path)
        key = next((t for t in reversed(last) if isinstance(t, str) and not t.startswith("[")), "")
        return key in _POSITIVE_KEYS and start > 0 and (self.lower is None or self.lower > 0)


@dataclass(frozen=True)
class ShrinkCurveParameters:
    """A monotone piecewise-linear shrink curve of one layer, parameterised by construction.

    The fitted curve is ``(T_lo, 0), (T_onset, 0), (T_1, s_1) … (T_K, s_K), (T_end, s_end)``:
    zero strain up to the onset, ``n_knees`` interior knees, a fixed (or fitted) end point;
    ``T_lo < T_onset < T_1 < … < T_K < T_end`` and ``0 ≤ s_1 ≤ … ≤ s_K ≤ s_end`` hold for every
    value the optimiser can try (see the module docstring).

    Attributes
    ----------
    layer : int, str or None
        Layer index or name; ``None``: the only layer that has a shrink curve.
    n_knees : int
        Interior knees K (≥ 0).
    lower_temperature : float or None
        T_lo [°C], the lowest onset allowed and the first knot (default: the ambient).
    end_temperature, end_strain : float or None
        The end knot [°C], [-] (default: the last knot of the scene's current curve).
    fit_end_strain : bool
        Fit s_end too (log scale) instead of keeping it fixed.
    initial : ShrinkCurve or None
        Start curve (it is resampled onto the parameterisation); default the scene's current curve.
    min_gap : float
        Smallest spacing of adjacent knots [K], so the knots stay strictly increasing even when
        a fraction sits on its bound.
    smoothing : float
        Weight [-] of a tie-break penalty on the slope jumps at the interior knees: one extra
        residual ``smoothing · Δslope / (s_end / (T_end − T_lo))`` per knee.  0 (default) fits the
        data only; a small value (≈0.01) selects, among curves that fit equally well, the one with
        the smallest slope changes, when the data leave a direction free.
    """

    layer: int | str | None = None
    n_knees: int = 2
    lower_temperature: float | None = None
    end_temperature: float | None = None
    end_strain: float | None = None
    fit_end_strain: bool = False
    initial: ShrinkCurve | None = None
    min_gap: float = 1e-3
    smoothing: float = 0.0


Parameter: TypeAlias = ScalarParameter | ShrinkCurveParameters


def _stick_forward(fractions: NDArray[np.float64], low: float, high: float) -> NDArray[np.float64]:
    """Values v_i = v_{i−1} + f_i (high − v_{i−1}), v_{−1} = low (monotone for f ∈ [0, 1])."""
    out = np.empty(fractions.size)
    prev = low
    for i, f in enumerate(fractions):
        prev = prev + float(f) * (high - prev)
        out[i] = prev
    return out


def _stick_inverse(values: Sequence[float], low: float, high: float) -> NDArray[np.float64]:
    """Fractions of :func:`_stick_forward` (0 where the remaining gap is already 0)."""
    out = np.empty(len(values))
    prev = low
    for i, v in enumerate(values):
        gap = high - prev
        out[i] = 0.0 if gap <= 0 else (float(v) - prev) / gap
        prev = float(v)
    return out


class _Block:
    """One parameter mapped to a slice of the internal vector x (abstract)."""

    names: list[str]
    units: list[str]
    x0: NDArray[np.float64]
    lower: NDArray[np.float64]
    upper: NDArray[np.float64]
    scale: NDArray[np.float64]

    @property
    def size(self) -> int:
        return int(self.x0.size)

    def apply(self, data: dict[str, Any], x: NDArray[np.float64]) -> None:  # pragma: no cover
        raise NotImplementedError

    def physical(self, x: NDArray[np.float64]) -> NDArray[np.float64]:  # pragma: no cover
        raise NotImplementedError

    def physical_bounds(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Bounds [unit] of the physical values (may be ±inf)."""
        raise NotImplementedError  # pragma: no cover

    def penalty(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Extra (prior / tie-break) residuals; none by default."""
        return np.zeros(0)

    def jacobian(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """d physical / d x by central differences kept inside the bounds."""
        n = self.size
        jac = np.empty((len(self.names), n))
        for j in range(n):
            h = 1e-7 * max(1.0, abs(float(x[j])))
            lo = max(float(x[j]) - h, float(self.lower[j]))
            hi = min(float(x[j]) + h, float(self.upper[j]))
            xa, xb = x.copy(), x.copy()
            xa[j], xb[j] = lo, hi
            jac[:, j] = (self.physical(xb) - self.physical(xa)) / (hi - lo)
        return jac


class _ScalarBlock(_Block):
    def __init__(self, spec: ScalarParameter, data: Mapping[str, Any]) -> None:
        try:
            current = get_key_path(data, spec.path)
        except KeyError as exc:
            raise ValueError(f"parameter {spec.path!r}: {exc.args[0]}") from None
        if isinstance(current, bool) or not isinstance(current, int | float):
            raise ValueError(f"parameter {spec.path!r}: scene value {current!r} is not a number")
        start = float(spec.initial if spec.initial is not None else current)
        lo = -math.inf if spec.lower is None else float(spec.lower)
        hi = math.inf if spec.upper is None else float(spec.upper)
        if not lo < hi:
            raise ValueError(f"parameter {spec.path!r}: lower {lo!r} must be < upper {hi!r}")
        if not lo <= start <= hi:
            raise ValueError(f"parameter {spec.path!r}: start {start!r} outside [{lo!r}, {hi!r}]")
        self.spec = spec
        self.log = spec._use_log(start)
        self.is_int = isinstance(current, int) and not isinstance(current, bool)
        if self.log:
            if not start > 0:
                raise ValueError(f"parameter {spec.path!r}: log scale needs a start > 0")
            self.x0 = np.array([math.log(start)])
            self.lower = np.array([math.log(lo) if lo > 0 else -math.inf])
            self.upper = np.array([math.log(hi) if math.isfinite(hi) else math.inf])
            self.scale = np.array([1.0])
        else:
            self.x0 = np.array([start])
            self.lower, self.upper = np.array([lo]), np.array([hi])
            width = hi - lo
            self.scale = np.array(
                [abs(start) if start != 0 else (width / 10 if math.isfinite(width) else 1.0)]
            )
        self.names = [spec.path]
        self.units = ["log" if self.log else "lin"]

    def physical(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.exp(x) if self.log else np.asarray(x, dtype=float).copy()

    def physical_bounds(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        return self.physical(self.lower), self.physical(self.upper)

    def apply(self, data: dict[str, Any], x: NDArray[np.float64]) -> None:
        set_key_path(data, self.spec.path, float(self.physical(x)[0]))


class _ShrinkBlock(_Block):
    def __init__(self, spec: ShrinkCurveParameters, data: Mapping[str, Any]) -> None:
        layers = data["layers"]
        if spec.layer is None:
            idx = [i for i, layer in enumerate(layers) if "shrink_strain" in layer]
            if len(idx) != 1:
                raise ValueError(
                    f"ShrinkCurveParameters: {len(idx)} layers have a shrink curve; name one"
                )
            index = idx[0]
        elif isinstance(spec.layer, int):
            if not 0 <= spec.layer < len(layers):
                raise ValueError(f"ShrinkCurveParameters.layer: no layer {spec.layer}")
            index = spec.layer
        else:
            idx = [i for i, layer in enumerate(layers) if layer.get("name") == spec.layer]
            if len(idx) != 1:
                raise ValueError(
                    f"ShrinkCurveParameters.layer: {len(idx)} layers named {spec.layer!r}"
                )
            index = idx[0]
        if spec.n_knees < 0:
            raise ValueError(f"ShrinkCurveParameters.n_knees must be >= 0, got {spec.n_knees}")
        if not (math.isfinite(spec.min_gap) and spec.min_gap > 0):
            raise ValueError(f"ShrinkCurveParameters.min_gap must be > 0, got {spec.min_gap!r}")
        layer = layers[index]
        current = layer.get("shrink_strain")
        cur_t = list(current["temperature"]) if current else []
        cur_s = list(current["strain"]) if current else []
        t_lo = float(
            spec.lower_temperature
            if spec.lower_temperature is not None
            else data["environment"]["ambient"]
        )
        t_end = spec.end_temperature if spec.end_temperature is not None else (cur_t or [None])[-1]
        s_end = spec.end_strain if spec.end_strain is not None else (cur_s or [None])[-1]
        if t_end is None or s_end is None:
            raise ValueError(
                f"ShrinkCurveParameters: layers[{index}] has no shrink curve; give "
                "end_temperature and end_strain"
            )
        t_end, s_end = float(t_end), float(s_end)
        if not t_end > t_lo:
            raise ValueError(
                f"ShrinkCurveParameters: end temperature {t_end!r} must exceed the lower "
                f"limit {t_lo!r} °C"
            )
        if not s_end > 0:
            raise ValueError(f"ShrinkCurveParameters: end strain must be > 0, got {s_end!r}")
        if not (spec.n_knees + 2) * spec.min_gap < t_end - t_lo:
            raise ValueError(
                f"ShrinkCurveParameters: {spec.n_knees + 2} gaps of min_gap {spec.min_gap!r} K "
                f"do not fit between {t_lo!r} and {t_end!r} °C"
            )
        self.index, self.t_lo, self.t_end, self.s_end = index, t_lo, t_end, s_end
        self.gap = float(spec.min_gap)
        self.n_knees, self.fit_end = spec.n_knees, spec.fit_end_strain
        if not (math.isfinite(spec.smoothing) and spec.smoothing >= 0):
            raise ValueError(
                f"ShrinkCurveParameters.smoothing must be >= 0, got {spec.smoothing!r}"
            )
        self.smoothing = float(spec.smoothing)
        k = spec.n_knees

        init = spec.initial
        if init is None and current:
            init = ShrinkCurve(tuple(cur_t), tuple(cur_s))
        if init is not None:
            temps = np.asarray(init.temperature, dtype=float)
            strains = np.maximum.accumulate(np.asarray(init.strain, dtype=float))
            zero = temps[strains <= 0.0]
            onset = float(zero.max()) if zero.size else t_lo + 0.25 * (t_end - t_lo)
            onset = min(max(onset, t_lo + 0.02 * (t_end - t_lo)), t_lo + 0.9 * (t_end - t_lo))
            inner = np.asarray(init.temperature[1:-1], dtype=float)
            inner = inner[(inner > onset) & (inner < t_end)]
            if inner.size == k:
                knees_t = inner
            else:
                knees_t = onset + (t_end - onset) * np.arange(1, k + 1) / (k + 1)
            knees_s = np.clip(np.interp(knees_t, temps, strains), 0.0, s_end)
        else:
            onset = t_lo + 0.25 * (t_end - t_lo)
            knees_t = onset + (t_end - onset) * np.arange(1, k + 1) / (k + 1)
            knees_s = s_end * np.arange(1, k + 1) / (k + 1)
        # shifted temperatures T'_i = T_i − (i+1)·gap are non-decreasing in [T_lo, H]
        shift = self.gap * np.arange(1, k + 2)
        shifted = np.asarray([onset, *knees_t], dtype=float) - shift
        high = self._t_high
        shifted = np.minimum(np.maximum.accumulate(np.clip(shifted, t_lo, high)), high)
        f = np.clip(_stick_inverse(list(shifted), t_lo, high), 0.0, 1.0)
        g = np.clip(_stick_inverse(list(np.maximum.accumulate(knees_s)), 0.0, s_end), 0.0, 1.0)
        parts = [f, g]
        lows = [np.zeros(k + 1), np.zeros(k)]
        highs = [np.ones(k + 1), np.ones(k)]
        scales = [np.full(k + 1, 0.1), np.full(k, 0.1)]
        if self.fit_end:
            parts.append(np.array([math.log(s_end)]))
            lows.append(np.array([-math.inf]))
            highs.append(np.array([math.inf]))
            scales.append(np.array([1.0]))
        self.x0 = np.concatenate(parts)
        self.lower, self.upper = np.concatenate(lows), np.concatenate(highs)
        self.scale = np.concatenate(scales)
        base = f"layers[{index}].shrink_strain"
        self.names = (
            [f"{base}.T_onset"]
            + [f"{base}.T_knee{i}" for i in range(1, k + 1)]
            + [f"{base}.strain_knee{i}" for i in range(1, k + 1)]
            + ([f"{base}.strain_end"] if self.fit_end else [])
        )
        self.units = ["°C"] * (k + 1) + ["-"] * k + (["-"] if self.fit_end else [])

    @property
    def _t_high(self) -> float:
        """Upper end H = T_end − (K+2)·gap of the shifted temperatures [°C]."""
        return self.t_end - (self.n_knees + 2) * self.gap

    def curve(self, x: NDArray[np.float64]) -> tuple[list[float], list[float]]:
        """Knot temperatures [°C] and strains [-] for internal values ``x``."""
        k = self.n_knees
        s_end = math.exp(float(x[-1])) if self.fit_end else self.s_end
        shifted = _stick_forward(np.asarray(x[: k + 1]), self.t_lo, self._t_high)
        temps = shifted + self.gap * np.arange(1, k + 2)
        strains = _stick_forward(np.asarray(x[k + 1 : 2 * k + 1]), 0.0, s_end)
        t_out = [self.t_lo, *map(float, temps), self.t_end]
        s_out = [0.0, 0.0, *map(float, strains), s_end]
        return t_out, s_out

    def physical(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        temps, strains = self.curve(x)
        vals = temps[1:-1] + strains[2:-1] + ([strains[-1]] if self.fit_end else [])
        return np.asarray(vals, dtype=float)

    def physical_bounds(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        k = self.n_knees
        s_hi = math.inf if self.fit_end else self.s_end
        lo = [self.t_lo] * (k + 1) + [0.0] * k + ([0.0] if self.fit_end else [])
        hi = [self.t_end] * (k + 1) + [s_hi] * k + ([math.inf] if self.fit_end else [])
        return np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)

    def penalty(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        if self.smoothing == 0.0 or self.n_knees == 0:
            return np.zeros(0)
        temps, strains = self.curve(x)
        slopes = np.diff(strains[1:]) / np.diff(temps[1:])  # segments from the onset upward
        reference = strains[-1] / (self.t_end - self.t_lo)
        return self.smoothing * np.diff(slopes) / reference

    def apply(self, data: dict[str, Any], x: NDArray[np.float64]) -> None:
        temps, strains = self.curve(x)
        data["layers"][self.index]["shrink_strain"] = {"temperature": temps, "strain": strains}


def _make_block(spec: Parameter | str, data: Mapping[str, Any]) -> _Block:
    if isinstance(spec, ScalarParameter):
        return _ScalarBlock(spec, data)
    if isinstance(spec, ShrinkCurveParameters):
        return _ShrinkBlock(spec, data)
    if isinstance(spec, str):
        return _ScalarBlock(ScalarParameter(spec), data)
    raise TypeError(f"unknown parameter specification {spec!r}")


# =============================================================================================
# Model evaluation with a cached thermal part
# =============================================================================================


@dataclass
class _Thermal:
    """Temperature rises [K] at a plant's output heights, per schedule, for one thermal setup."""

    plant: Plant
    steady: NDArray[np.float64]  # (p,) at u = 1
    by_schedule: dict[Schedule, NDArray[np.float64]] = field(default_factory=dict)


def _thermal_key(scene: Scene, node_z: NDArray[np.float64]) -> tuple[Any, ...]:
    layers = tuple((la.thickness, la.conductivity, la.diffusivity) for la in scene.layers)
    env = scene.environment
    heater = scene.heater
    return (
        layers,
        env.h_bottom,
        env.h_top,
        heater.interface,
        heater.power,
        heater.area,
        tuple(node_z.tolist()),
    )


class _Model:
    """Evaluates the observed quantities of a scene; caches the thermal solution."""

    def __init__(
        self,
        observations: Sequence[Observation],
        n_modes: int,
        quadrature_points: int,
        cache_size: int = 16,
    ) -> None:
        self.observations = list(observations)
        self.n_modes = n_modes
        self.quadrature_points = quadrature_points
        self.cache: OrderedDict[tuple[Any, ...], _Thermal] = OrderedDict()
        self.cache_size = cache_size
        self.thermal_builds = 0
        self.maps: dict[tuple[Any, ...], CurvatureMap] = {}

    def curvature(self, scene: Scene) -> CurvatureMap:
        """Curvature map of the scene; the quadrature geometry is reused when it is unchanged."""
        layers = scene.layers
        ambient = scene.environment.ambient
        key = (
            tuple((la.thickness, la.modulus, la.is_active) for la in layers),
            ambient,
            self.quadrature_points,
        )
        cmap = self.maps.get(key)
        if cmap is None:
            if len(self.maps) > 64:
                self.maps.clear()
            cmap = curvature_map(layers, ambient, self.quadrature_points)
            self.maps[key] = cmap
        return replace(cmap, layers=tuple(layers))

    def _thermal(self, scene: Scene, node_z: NDArray[np.float64]) -> _Thermal:
        key = _thermal_key(scene, node_z)
        hit = self.cache.get(key)
        if hit is not None:
            self.cache.move_to_end(key)
            return hit
        plant = Plant.build(
            scene,
            n_modes=self.n_modes,
            static_correction=True,
            quadrature_points=self.quadrature_points,
        )
        steady = steady_profile(plant.basis.stack, scene.heater.interface, plant.z_outputs)
        entry = _Thermal(plant, steady * scene.heater.flux)
        self.thermal_builds += 1
        self.cache[key] = entry
        if len(self.cache) > self.cache_size:
            self.cache.popitem(last=False)
        return entry

    def values(self, scene: Scene) -> NDArray[np.float64]:
        """Model value of every observation (radius [mm], temperatures [°C], curvature [1/m])."""
        ambient = scene.environment.ambient
        cmap = self.curvature(scene)
        thermal = self._thermal(scene, cmap.z)
        plant = thermal.plant
        n_prof = plant.n_profile
        out = np.empty(len(self.observations))
        groups: dict[Schedule | None, list[int]] = {}
        for i, obs in enumerate(self.observations):
            key = None if obs.time == "steady" else (obs.schedule or scene.heater.schedule)
            groups.setdefault(key, []).append(i)
        for sched, idx in groups.items():
            if sched is None:
                theta = np.broadcast_to(thermal.steady, (len(idx), thermal.steady.size))
            else:
                times = np.array([float(self.observations[i].time) for i in idx])
                theta = self._transient(thermal, sched, times)
            temps = theta + ambient
            kappa = cmap(temps[:, 1 + n_prof :]) if cmap.z.size else np.zeros(len(idx))
            for row, i in enumerate(idx):
                q = self.observations[i].quantity
                if q == "radius_mm":
                    out[i] = 1e3 / max(abs(float(kappa[row])), _KAPPA_FLOOR)
                elif q == "curvature":
                    out[i] = float(kappa[row])
                elif q == "T_heater":
                    out[i] = float(temps[row, 0])
                else:
                    out[i] = float(temps[row, : 1 + n_prof].max())
        return out

    @staticmethod
    def _transient(
        thermal: _Thermal, schedule: Schedule, times: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        table = thermal.by_schedule.get(schedule)
        if table is None or not np.all(np.isin(times, table[:, 0])):
            plant = thermal.plant
            horizon = max(float(times.max(initial=0.0)), plant.scene.simulation.duration, 1e-9)
            starts, levels = schedule_segments(schedule, horizon * (1 + 1e-9) + 1e-9)
            theta = modal_outputs(
                plant.basis.rates,
                plant.input_gains,
                plant.output_matrix,
                starts,
                levels,
                times,
                feedthrough=plant.feedthrough,
            )
            table = np.column_stack([times, theta])
            thermal.by_schedule[schedule] = table
        rows = [int(np.nonzero(table[:, 0] == t)[0][0]) for t in times]
        return np.asarray(table[rows, 1:])


def _weighted_residuals(
    observations: Sequence[Observation], model: NDArray[np.float64]
) -> NDArray[np.float64]:
    r = np.empty(len(observations))
    for i, obs in enumerate(observations):
        if obs.quantity == "radius_mm":
            r[i] = math.log(model[i] / obs.value) / obs.uncertainty
        else:
            r[i] = (model[i] - obs.value) / obs.uncertainty
    return r


# =============================================================================================
# Report
# =============================================================================================


@dataclass(frozen=True)
class DatumFit:
    """Fit of one observation.

    Attributes
    ----------
    observation : Observation
    model : float
        Model value at the fitted parameters (unit of the quantity).
    residual : float
        Weighted residual (see the module docstring) [-].
    relative_error : float
        ``model / measured − 1`` [-] (nan when the measured value is 0).
    flagged : bool
        |residual| exceeds the report's ``flag_residual``.
    """

    observation: Observation
    model: float
    residual: float
    relative_error: float
    flagged: bool

    @property
    def error(self) -> float:
        """``model − measured`` in the unit of the quantity."""
        return self.model - self.observation.value


@dataclass(frozen=True)
class ParameterEstimate:
    """A fitted physical value.

    Attributes
    ----------
    name : str
        Key path (shrink curves: ``layers[i].shrink_strain.T_onset`` etc.).
    value : float
        Fitted value in the scene's unit.
    start : float
        Start value.
    std_error : float
        Standard error (delta method through the parameterisation); inf if not identifiable,
        nan if there are no degrees of freedom to estimate the noise.
    lower, upper : float
        Bounds of the physical value (±inf if none).
    at_bound : bool
        The internal parameter ended on a bound (the standard error is then not meaningful).
    """

    name: str
    value: float
    start: float
    std_error: float
    lower: float
    upper: float
    at_bound: bool


@dataclass
class CalibrationReport:
    """What :func:`calibrate` found.

    Attributes
    ----------
    scene : Scene
        The fitted scene (validated).
    scene_dict : dict
        The same as a TOML-serialisable dict (:func:`scene_to_dict`).
    parameters : tuple of ParameterEstimate
    covariance, correlation : ndarray
        Of the physical values, in the order of ``parameters``.
    condition_number : float
        Of the Jacobian with unit-norm columns (inf if a parameter has no effect).
    data : tuple of DatumFit
        Residual of every datum.
    success : bool
        ``least_squares`` converged (status > 0).
    status : int
    message : str
        From ``least_squares``.
    cost : float
        ½ Σ r² at the solution (data and penalty residuals; ``info`` splits them).
    nfev : int
        Residual evaluations (Jacobian columns included).
    wall_time : float
        [s].
    warnings : list of str
    info : dict
        Fidelity used, thermal rebuilds, internal solution.
    """

    scene: Scene
    scene_dict: dict[str, Any]
    parameters: tuple[ParameterEstimate, ...]
    covariance: NDArray[np.float64]
    correlation: NDArray[np.float64]
    condition_number: float
    data: tuple[DatumFit, ...]
    success: bool
    status: int
    message: str
    cost: float
    nfev: int
    wall_time: float
    warnings: list[str] = field(default_factory=list)
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def values(self) -> dict[str, float]:
        """Fitted values by name."""
        return {p.name: p.value for p in self.parameters}

    @property
    def std_errors(self) -> dict[str, float]:
        """Standard errors by name."""
        return {p.name: p.std_error for p in self.parameters}

    @property
    def max_relative_error(self) -> float:
        """Largest |model / measured − 1| over the data [-]."""
        return max((abs(d.relative_error) for d in self.data), default=0.0)

    @property
    def fits_data(self) -> bool:
        """Converged and no datum flagged."""
        return self.success and not any(d.flagged for d in self.data)

    def to_text(self) -> str:
        """Human-readable tables: parameters, data, diagnostics, warnings."""
        lines = [
            f"calibration of scene {self.scene.name!r}: "
            f"{'converged' if self.success else 'FAILED'} (status {self.status}: {self.message})",
            f"cost {self.cost:.6g}, {self.nfev} evaluations, {self.wall_time:.2f} s, "
            f"condition number {self.condition_number:.3g}",
            "",
            f"{'parameter':44s} {'start':>12s} {'fitted':>12s} {'std.err':>10s}  bounds",
        ]
        for p in self.parameters:
            flag = "  AT BOUND" if p.at_bound else ""
            lines.append(
                f"{p.name:44s} {p.start:12.6g} {p.value:12.6g} {p.std_error:10.3g}  "
                f"[{p.lower:.4g}, {p.upper:.4g}]{flag}"
            )
        lines += [
            "",
            f"{'datum':24s} {'quantity':10s} {'time':>7s} {'measured':>11s} {'model':>11s} "
            f"{'rel.err':>9s} {'resid/σ':>8s}",
        ]
        for d in self.data:
            o = d.observation
            when = "steady" if o.time == "steady" else f"{o.time:g}"
            lines.append(
                f"{o.name:24s} {o.quantity:10s} {when:>7s} {o.value:11.5g} {d.model:11.5g} "
                f"{100 * d.relative_error:8.3f}% {d.residual:8.3f}{'  FLAG' if d.flagged else ''}"
            )
        if self.parameters and self.correlation.size > 1:
            lines += ["", "correlation:"]
            for i, p in enumerate(self.parameters):
                row = " ".join(f"{c:6.2f}" for c in self.correlation[i])
                lines.append(f"  {p.name.split('.')[-1]:14s} {row}")
        if self.warnings:
            lines += ["", "warnings:"] + [f"  - {w}" for w in self.warnings]
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable summary (non-finite numbers become ``None``)."""

        def num(v: float) -> float | None:
            return float(v) if math.isfinite(v) else None

        return {
            "success": self.success,
            "status": self.status,
            "message": self.message,
            "cost": num(self.cost),
            "nfev": self.nfev,
            "wall_time_s": self.wall_time,
            "condition_number": num(self.condition_number),
            "parameters": [
                {
                    "name": p.name,
                    "value": num(p.value),
                    "start": num(p.start),
                    "std_error": num(p.std_error),
                    "at_bound": p.at_bound,
                }
                for p in self.parameters
            ],
            "data": [
                {
                    "label": d.observation.name,
                    "quantity": d.observation.quantity,
                    "time": d.observation.time,
                    "measured": d.observation.value,
                    "model": num(d.model),
                    "relative_error": num(d.relative_error),
                    "residual": num(d.residual),
                    "flagged": d.flagged,
                }
                for d in self.data
            ],
            "warnings": list(self.warnings),
            "scene": self.scene_dict,
        }


# =============================================================================================
# calibrate
# =============================================================================================


def calibrate(
    scene: Scene | str | Path | Mapping[str, Any],
    observations: Iterable[Observation],
    parameters: Sequence[Parameter | str],
    *,
    n_modes: int = 30,
    quadrature_points: int = 16,
    absolute_sigma: bool = False,
    flag_residual: float = 3.0,
    condition_limit: float = 1e8,
    max_nfev: int | None = None,
    ftol: float = 1e-12,
    xtol: float = 1e-12,
    gtol: float = 1e-12,
    diff_step: float = 1e-7,
    loss: str = "linear",
) -> CalibrationReport:
    """Fit scene parameters to measured data with :func:`scipy.optimize.least_squares`.

    Parameters
    ----------
    scene : Scene, str, Path or dict
        Start scene (anything :func:`~plant.scene.load_scene` accepts).
    observations : iterable of Observation
        The data (see :class:`Observation`, :func:`read_observations_csv`).
    parameters : sequence of ScalarParameter, ShrinkCurveParameters or str
        What to fit; a bare string is a :class:`ScalarParameter` key path.
    n_modes : int
        Modes of the thermal model (with static correction) [-].
    quadrature_points : int
        Gauss points across each active layer [-].
    absolute_sigma : bool
        Treat the sigmas as absolute 1-σ uncertainties (covariance (JᵀJ)⁻¹); otherwise scale by
        the residual variance s² = Σr² / (m − n) like :func:`scipy.optimize.curve_fit`.
    flag_residual : float
        Flag (and warn about) data whose weighted residual exceeds, in magnitude, this [-].
    condition_limit : float
        Warn when the condition number of the column-scaled Jacobian exceeds this [-].
    max_nfev, ftol, xtol, gtol, diff_step, loss
        Passed to ``least_squares`` (``method="trf"``); ``diff_step`` is relative.

    Returns
    -------
    CalibrationReport
        Always returned for a well-posed call; solver failure (``success`` false), data that
        cannot be fitted (flagged residuals), ill conditioning and parameters on bounds are
        reported in it rather than raised.

    Raises
    ------
    ValueError
        Invalid set-up: no data or parameters, an unknown key path, a start outside the bounds,
        a start scene that fails validation.
    """
    from scipy.optimize import least_squares

    start_clock = time.perf_counter()
    base = load_scene(scene)
    obs = list(observations)
    if not obs:
        raise ValueError("calibrate: no observations")
    if not parameters:
        raise ValueError("calibrate: no parameters to fit")
    for o in obs:
        if not isinstance(o, Observation):
            raise ValueError(f"calibrate: expected Observation objects, got {o!r}")
    if n_modes < 1 or quadrature_points < 1:
        raise ValueError("calibrate: n_modes and quadrature_points must be >= 1")
    base_dict = scene_to_dict(base, defaults=True)
    blocks = [_make_block(p, base_dict) for p in parameters]
    names = [n for b in blocks for n in b.names]
    if len(set(names)) != len(names):
        raise ValueError(f"calibrate: a parameter is named twice in {names!r}")
    slices: list[slice] = []
    pos = 0
    for b in blocks:
        slices.append(slice(pos, pos + b.size))
        pos += b.size
    x0 = np.concatenate([b.x0 for b in blocks])
    lower = np.concatenate([b.lower for b in blocks])
    upper = np.concatenate([b.upper for b in blocks])
    x_scale = np.concatenate([b.scale for b in blocks])
    model = _Model(obs, n_modes, quadrature_points)
    rejected: list[str] = []

    def scene_at(x: NDArray[np.float64]) -> Scene:
        data = copy.deepcopy(base_dict)
        for b, sl in zip(blocks, slices, strict=True):
            b.apply(data, x[sl])
        return load_scene(data)

    try:
        start_scene = scene_at(x0)
    except SceneError as exc:
        raise ValueError(f"calibrate: the start parameters give an invalid scene: {exc}") from None
    start_values = model.values(start_scene)
    if not np.all(np.isfinite(start_values)):
        raise ValueError("calibrate: the model is not finite at the start parameters")

    def penalties(x: NDArray[np.float64]) -> NDArray[np.float64]:
        parts = [b.penalty(x[sl]) for b, sl in zip(blocks, slices, strict=True)]
        return np.concatenate(parts) if parts else np.zeros(0)

    n_pen = penalties(x0).size

    def residuals(x: NDArray[np.float64]) -> NDArray[np.float64]:
        try:
            sc = scene_at(x)
        except SceneError as exc:
            rejected.append(str(exc))
            return np.full(len(obs) + n_pen, _PENALTY)
        vals = model.values(sc)
        r = np.concatenate([_weighted_residuals(obs, vals), penalties(x)])
        return np.where(np.isfinite(r), r, _PENALTY)

    warn: list[str] = []
    x_start = np.clip(x0, lower, upper)
    try:
        sol = least_squares(
            residuals,
            x_start,
            jac="2-point",
            bounds=(lower, upper),
            method="trf",
            x_scale=x_scale,
            loss=loss,
            ftol=ftol,
            xtol=xtol,
            gtol=gtol,
            diff_step=diff_step,
            max_nfev=max_nfev,
        )
        x_fit = np.asarray(sol.x, dtype=float)
        # diagnostics from a central-difference Jacobian (O(h²)): the solver's forward
        # differences blur exact degeneracies into a merely large condition number
        jac = _central_jacobian(residuals, x_fit, lower, upper)
        success, status, message = bool(sol.success), int(sol.status), str(sol.message)
        nfev = int(sol.nfev) + int(sol.njev or 0) * x0.size
        active = np.asarray(sol.active_mask, dtype=int)
    except (ValueError, np.linalg.LinAlgError, FloatingPointError) as exc:
        x_fit, jac = x_start, np.full((len(obs) + n_pen, x0.size), np.nan)
        success, status, message = False, -1, f"least_squares raised {type(exc).__name__}: {exc}"
        nfev, active = 0, np.zeros(x0.size, dtype=int)
    if not success:
        warn.append(f"least_squares did not succeed (status {status}): {message}")
    if rejected:
        warn.append(
            f"{len(rejected)} trial point(s) gave an invalid scene (penalised), e.g. {rejected[0]}"
        )

    fitted = scene_at(x_fit)
    values = model.values(fitted)
    r = _weighted_residuals(obs, values)
    pen = penalties(x_fit)
    m, n = len(obs), x0.size
    zero_kappa = [
        o.name
        for o, v in zip(obs, values, strict=True)
        if o.quantity == "radius_mm" and v >= 1e3 / _KAPPA_FLOOR * 0.999
    ]
    if zero_kappa:
        warn.append(
            f"zero model curvature (infinite radius, no gradient) at {', '.join(zero_kappa)}: "
            "the eigenstrain vanishes at those temperatures; start from a lower onset"
        )

    # covariance of the internal parameters from the SVD of the weighted Jacobian (data rows and
    # penalty rows: a penalty acts as prior information); conditioning from the data rows alone
    s2 = math.nan
    cond = math.inf
    if np.all(np.isfinite(jac)):
        data_jac = jac[:m]
        col = np.linalg.norm(data_jac, axis=0)
        if np.all(col > 0):
            sv_scaled = np.linalg.svd(data_jac / col, compute_uv=False)
            full_rank = sv_scaled.size == n and sv_scaled[-1] > 0
            cond = float(sv_scaled[0] / sv_scaled[-1]) if full_rank else math.inf
        else:
            dead = [nm for nm, c in zip(_internal_names(blocks), col, strict=True) if c == 0]
            warn.append(f"the data do not depend on {', '.join(dead)} (zero Jacobian column)")
        if absolute_sigma:
            s2 = 1.0
        elif m > n:
            s2 = float(r @ r) / (m - n)
        else:
            s2 = math.nan
            warn.append(
                f"{m} data for {n} parameters: no degrees of freedom to estimate the noise; "
                "standard errors need absolute_sigma=True (sigmas as 1-σ uncertainties)"
            )
    if cond > condition_limit:
        warn.append(
            f"ill-conditioned: condition number {cond:.3g} > {condition_limit:.3g}; some "
            "combinations of parameters are not determined by the data (see the correlations)"
        )

    g = np.zeros((len(names), n))
    row = 0
    phys_fit: list[float] = []
    phys_start: list[float] = []
    phys_lo: list[float] = []
    phys_hi: list[float] = []
    for b, sl in zip(blocks, slices, strict=True):
        k = len(b.names)
        g[row : row + k, sl] = b.jacobian(x_fit[sl])
        phys_fit += list(b.physical(x_fit[sl]))
        phys_start += list(b.physical(x_start[sl]))
        lo_b, hi_b = b.physical_bounds()
        phys_lo += list(lo_b)
        phys_hi += list(hi_b)
        row += k
    cov_p, std, corr = _covariances(jac, g, s2)
    if np.any(np.isinf(std)):
        undetermined = [nm for nm, e in zip(names, std, strict=True) if np.isinf(e)]
        warn.append(f"not determined by the data (singular Jacobian): {', '.join(undetermined)}")

    span = np.where(np.isfinite(upper - lower), upper - lower, np.maximum(np.abs(x_fit), 1.0))
    near = (np.abs(x_fit - lower) <= 1e-8 * span) | (np.abs(upper - x_fit) <= 1e-8 * span)
    internal_at_bound = near | (active != 0)
    estimates: list[ParameterEstimate] = []
    for i, name in enumerate(names):
        on_bound = bool(np.any(internal_at_bound[np.abs(g[i]) > 0]))
        estimates.append(
            ParameterEstimate(
                name,
                float(phys_fit[i]),
                float(phys_start[i]),
                float(std[i]),
                float(phys_lo[i]),
                float(phys_hi[i]),
                on_bound,
            )
        )
    bound_names = [
        nm for nm, hit in zip(_internal_names(blocks), internal_at_bound, strict=True) if hit
    ]
    if bound_names:
        warn.append("on a bound (standard errors not meaningful there): " + ", ".join(bound_names))
    if np.isfinite(corr).all() and n > 1:
        off = np.abs(corr - np.eye(len(names)))
        flat = int(np.argmax(off))
        i, j = divmod(flat, off.shape[1])
        if off[i, j] > 0.99:
            warn.append(
                f"strongly correlated: {names[i]} and {names[j]} (correlation {corr[i, j]:.4f})"
            )

    fits: list[DatumFit] = []
    for o, v, ri in zip(obs, values, r, strict=True):
        rel = v / o.value - 1.0 if o.value != 0 else math.nan
        fits.append(DatumFit(o, float(v), float(ri), float(rel), bool(abs(ri) > flag_residual)))
    flagged = [d.observation.name for d in fits if d.flagged]
    if flagged:
        worst = max(fits, key=lambda d: abs(d.residual))
        warn.append(
            f"{len(flagged)} datum/data not fitted within {flag_residual:g} σ: "
            f"{', '.join(flagged)} (worst {worst.observation.name}: "
            f"{100 * worst.relative_error:+.3g} %, {worst.residual:+.3g} σ)"
        )
    return CalibrationReport(
        scene=fitted,
        scene_dict=scene_to_dict(fitted),
        parameters=tuple(estimates),
        covariance=cov_p,
        correlation=corr,
        condition_number=cond,
        data=tuple(fits),
        success=success,
        status=status,
        message=message,
        cost=0.5 * float(r @ r) + 0.5 * float(pen @ pen),
        nfev=nfev,
        wall_time=time.perf_counter() - start_clock,
        warnings=warn,
        info={
            "n_modes": n_modes,
            "static_correction": True,
            "quadrature_points": quadrature_points,
            "absolute_sigma": absolute_sigma,
            "thermal_builds": model.thermal_builds,
            "data_cost": 0.5 * float(r @ r),
            "penalty_cost": 0.5 * float(pen @ pen),
            "internal_names": _internal_names(blocks),
            "internal_x": x_fit.tolist(),
            "internal_start": x_start.tolist(),
        },
    )


def _central_jacobian(
    fun: Any,
    x: NDArray[np.float64],
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
    rel_step: float = 6e-6,
) -> NDArray[np.float64]:
    """d fun / d x by central differences, one-sided where a bound is closer than the step."""
    columns = []
    for j in range(x.size):
        h = rel_step * max(1.0, abs(float(x[j])))
        lo = max(float(x[j]) - h, float(lower[j]))
        hi = min(float(x[j]) + h, float(upper[j]))
        xa, xb = x.copy(), x.copy()
        xa[j], xb[j] = lo, hi
        columns.append((np.asarray(fun(xb)) - np.asarray(fun(xa))) / (hi - lo))
    return np.column_stack(columns)


def _covariances(
    jac: NDArray[np.float64], g: NDArray[np.float64], s2: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Covariance, standard errors and correlation of the physical values.

    cov_x = s² (JᵀJ)⁻¹ from the SVD of the weighted Jacobian J (m × n); an internal parameter
    touched by a (numerically) null right singular vector has infinite variance, and so has every
    physical value that depends on it (G = d physical / d internal, k × n).  All nan if J is not
    finite or s² is nan.
    """
    k, n = g.shape
    nan = np.full((k, k), math.nan)
    if not (np.all(np.isfinite(jac)) and math.isfinite(s2)):
        return nan, np.full(k, math.nan), nan.copy()
    _, sv, vt = np.linalg.svd(jac, full_matrices=True)
    sv_all = np.zeros(n)
    sv_all[: sv.size] = sv
    tiny = sv_all <= np.finfo(float).eps * max(jac.shape) * (sv_all[0] if n else 0.0)
    keep = ~tiny
    cov_x = (vt[keep].T / sv_all[keep] ** 2) @ vt[keep] * s2
    undetermined = np.any(np.abs(vt[tiny]) > 1e-8, axis=0) if np.any(tiny) else np.zeros(n, bool)
    cov_x[undetermined, :] = 0.0
    cov_x[:, undetermined] = 0.0
    cov_p = g @ cov_x @ g.T
    bad = np.any(np.abs(g[:, undetermined]) > 0, axis=1)
    cov_p[bad, :] = math.inf
    cov_p[:, bad] = math.inf
    std = np.sqrt(np.abs(np.diag(cov_p)))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov_p / np.outer(std, std)
    corr[~np.isfinite(corr)] = math.nan
    np.fill_diagonal(corr, 1.0)
    return cov_p, std, corr


def _internal_names(blocks: Sequence[_Block]) -> list[str]:
    out: list[str] = []
    for b in blocks:
        if isinstance(b, _ScalarBlock):
            out.append(f"ln({b.names[0]})" if b.log else b.names[0])
        elif isinstance(b, _ShrinkBlock):
            base = f"layers[{b.index}].shrink_strain"
            k = b.n_knees
            out += [f"{base}.f_onset"] + [f"{base}.f_knee{i}" for i in range(1, k + 1)]
            out += [f"{base}.g_knee{i}" for i in range(1, k + 1)]
            out += [f"ln({base}.strain_end)"] if b.fit_end else []
    return out


# =============================================================================================
# Scene → dict → TOML
# =============================================================================================


_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+$")


def _toml_key(key: str) -> str:
    return key if _BARE_KEY.match(key) else json.dumps(key, ensure_ascii=False)


def _toml_value(value: Any, where: str) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        x = float(value)
        if math.isnan(x):
            return "nan"
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return _toml_float(x)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, Mapping):
        inner = ", ".join(
            f"{_toml_key(str(k))} = {_toml_value(v, f'{where}.{k}')}" for k, v in value.items()
        )
        return "{ " + inner + " }" if inner else "{}"
    if isinstance(value, list | tuple | np.ndarray):
        return "[" + ", ".join(_toml_value(v, f"{where}[]") for v in value) + "]"
    raise TypeError(f"{where}: cannot write {type(value).__name__} {value!r} as TOML")


def _toml_float(x: float) -> str:
    """Shortest round-tripping TOML float: ``0.237``, ``25.0``, ``5e-5``, ``2.5e9``."""
    if x != 0.0 and (abs(x) >= 1e6 or abs(x) < 1e-3):
        text = np.format_float_scientific(x, unique=True, trim="-")
        mantissa, exponent = text.split("e")
        return f"{mantissa}e{int(exponent)}"
    return repr(x)


def _is_table_array(value: Any) -> bool:
    return (
        isinstance(value, list | tuple)
        and len(value) > 0
        and all(isinstance(v, Mapping) for v in value)
    )


def dumps_toml(data: Mapping[str, Any], header_comment: str = "") -> str:
    """Serialise a dict as TOML (tomllib reads it back to an equal dict).

    Top-level scalars and arrays first, then one ``[table]`` per top-level mapping and one
    ``[[array]]`` entry per mapping in a top-level list of mappings; anything nested deeper is
    written inline (``{ ... }``), as in the bundled scenes.

    Parameters
    ----------
    data : mapping
        Keys str; values bool, int, float, str, lists and mappings of those.  ``None`` is not
        representable in TOML and raises :class:`TypeError`.
    header_comment : str
        Written first, every line prefixed by ``# ``.

    Returns
    -------
    str
    """
    lines: list[str] = []
    for text in header_comment.splitlines():
        lines.append(f"# {text}".rstrip())
    plain = [
        (k, v) for k, v in data.items() if not isinstance(v, Mapping) and not _is_table_array(v)
    ]
    for k, v in plain:
        lines.append(f"{_toml_key(str(k))} = {_toml_value(v, str(k))}")
    for k, v in data.items():
        if isinstance(v, Mapping):
            lines += ["", f"[{_toml_key(str(k))}]"]
            lines += [
                f"{_toml_key(str(kk))} = {_toml_value(vv, f'{k}.{kk}')}" for kk, vv in v.items()
            ]
        elif _is_table_array(v):
            for i, item in enumerate(v):
                lines += ["", f"[[{_toml_key(str(k))}]]"]
                lines += [
                    f"{_toml_key(str(kk))} = {_toml_value(vv, f'{k}[{i}].{kk}')}"
                    for kk, vv in item.items()
                ]
    return "\n".join(lines) + "\n"


def dump_scene_toml(
    scene: Scene | Mapping[str, Any], path: str | Path, header_comment: str = ""
) -> Path:
    """Write a scene (or scene dict) as a TOML file, validating it first.

    Parameters
    ----------
    scene : Scene or dict
    path : str or Path
        Output file (parent folders are created).
    header_comment : str
        Comment block at the top (provenance of the numbers).

    Returns
    -------
    Path
        The file written.  Reading it with :func:`~plant.scene.load_scene` gives a scene equal to
        ``load_scene(scene)``.
    """
    data = scene_to_dict(scene) if isinstance(scene, Scene) else dict(scene)
    load_scene(data)  # validate before writing
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(dumps_toml(data, header_comment), encoding="utf-8")
    return out


# =============================================================================================
# The seed paper's calibrated preset
# =============================================================================================

#: (label, schedule kind, time [s] or "steady", radius [mm]) — Cui et al. 2019, Sec. 3 / Fig. 2.
PAPER_ANCHORS: tuple[tuple[str, str, float | str, float], ...] = (
    ("steady", "constant", "steady", 3.921),
    ("constant 4 s", "constant", 4.0, 102.8),
    ("constant 20 s", "constant", 20.0, 4.7),
    ("pulsed min 70 s", "pulsed", 70.0, 4.2),
    ("pulsed max 75 s", "pulsed", 75.0, 27.4),
)
PAPER_LCE_DIFFUSIVITY = 1.54e-6  # [m²/s], the value printed for gold (SPEC §6)
PAPER_PULSED = Schedule("pulsed", period=25.0, on_time=20.0)
PAPER_CONSTANT = Schedule("constant")
_PAPER_SIGMA = 0.01  # relative: the 1 % acceptance band, used as a 1-σ reading uncertainty
_PAPER_START = ShrinkCurve((25.0, 40.0, 60.0, 80.0, 100.0), (0.0, 0.0, 0.08, 0.16, 0.24))
PAPER_SMOOTHING = 0.01  # tie-break weight (ShrinkCurveParameters.smoothing) of the paper fit


def paper_observations(sigma: float = _PAPER_SIGMA) -> list[Observation]:
    """The five radius anchors of the seed paper as observations (relative ``sigma`` [-])."""
    schedules = {"constant": PAPER_CONSTANT, "pulsed": PAPER_PULSED}
    return [
        Observation("radius_mm", t, value, sigma, schedules[kind], label)  # type: ignore[arg-type]
        for label, kind, t, value in PAPER_ANCHORS
    ]


def paper_start_scene(diffusivity: float = PAPER_LCE_DIFFUSIVITY) -> Scene:
    """The printed pulsed scene with the LCE diffusivity replaced [m²/s] (default 1.54e-6)."""
    printed = load_scene("paper-printed-pulsed")
    layers = tuple(
        replace(layer, diffusivity=diffusivity) if layer.shrink_strain is not None else layer
        for layer in printed.layers
    )
    return replace(printed, name="paper-calibrated-pulsed", layers=layers)


def shrink_curve_starts(
    scene: Scene,
    observations: Sequence[Observation],
    n_knees: int = 2,
    *,
    layer: int | None = None,
    lower_temperature: float | None = None,
    end_temperature: float = 100.0,
    end_strain: float = 0.24,
    n_modes: int = 30,
    quadrature_points: int = 16,
    limit: int = 30,
) -> list[ShrinkCurve]:
    """Data-driven start curves for a shrink-curve fit to radius or curvature data.

    The thermal solution does not depend on the shrink curve, so every radius/curvature datum
    gives a point (T_eff, s_req): the moment-weighted mean temperature of the shrinking layer
    [°C] and the uniform strain that would produce the measured curvature [-].  Each start puts
    the ``n_knees`` knees on a different choice of these points (at most ``limit`` choices, in
    lexicographic order) and extrapolates the onset from the lowest points.

    Parameters
    ----------
    scene : Scene
    observations : sequence of Observation
        Only ``radius_mm`` and ``curvature`` data are used.
    n_knees : int
    layer : int, optional
        Index of the shrinking layer (default: the only layer with a shrink curve).
    lower_temperature, end_temperature, end_strain : float
        As in :class:`ShrinkCurveParameters` [°C], [°C], [-].
    n_modes, quadrature_points : int
        Thermal fidelity [-].
    limit : int
        Largest number of starts returned.

    Returns
    -------
    list of ShrinkCurve
        Monotone curves ``(T_lo, 0), (T_onset, 0), knees…, (end_temperature, end_strain)``.
    """
    from itertools import combinations

    if layer is None:
        idx = [i for i, la in enumerate(scene.layers) if la.shrink_strain is not None]
        if len(idx) != 1:
            raise ValueError(f"shrink_curve_starts: {len(idx)} layers have a shrink curve")
        layer = idx[0]
    t_lo = scene.environment.ambient if lower_temperature is None else float(lower_temperature)
    used = [o for o in observations if o.quantity in ("radius_mm", "curvature")]
    if not used:
        return []
    cmap = curvature_map(scene.layers, scene.environment.ambient, quadrature_points)
    model = _Model(used, n_modes, quadrature_points)
    thermal = model._thermal(scene, cmap.z)
    n_prof = thermal.plant.n_profile
    sel = cmap.layer_of_node == layer
    arm = np.abs(cmap.weights[sel] * (cmap.z[sel] - cmap.section.neutral_axis))
    unit_layers = tuple(
        replace(
            la,
            shrink_strain=ShrinkCurve((0.0, 1.0), (1.0, 1.0)) if i == layer else None,
            thermal_expansion=0.0,
        )
        for i, la in enumerate(scene.layers)
    )
    unit_map = curvature_map(unit_layers, 0.0, quadrature_points)
    kappa_unit = abs(float(unit_map(np.zeros((1, unit_map.z.size)))[0]))
    points: list[tuple[float, float]] = []
    for o in used:
        if o.time == "steady":
            theta = thermal.steady
        else:
            sched = o.schedule or scene.heater.schedule
            theta = model._transient(thermal, sched, np.array([float(o.time)]))[0]
        nodes = theta[1 + n_prof :][sel] + scene.environment.ambient
        t_eff = float(np.sum(nodes * arm) / np.sum(arm))
        kappa = 1e3 / o.value if o.quantity == "radius_mm" else abs(o.value)
        points.append((t_eff, min(kappa / kappa_unit, end_strain)))
    points = sorted(p for p in points if t_lo < p[0] < end_temperature)
    out: list[ShrinkCurve] = []
    for chosen in combinations(range(len(points)), n_knees):
        if len(out) >= limit:
            break
        temps = [float(points[i][0]) for i in chosen]
        strains = [float(v) for v in np.maximum.accumulate([points[i][1] for i in chosen])]
        if len(set(temps)) < len(temps):
            continue
        first = chosen[0] if chosen else None
        if first is None:
            onset = t_lo + 0.25 * (end_temperature - t_lo)
        else:
            lo_t, lo_s = points[0] if first > 0 else (t_lo, 0.0)
            hi_t, hi_s = temps[0], strains[0]
            slope = (hi_s - lo_s) / (hi_t - lo_t) if hi_t > lo_t and hi_s > lo_s else 0.0
            onset = lo_t - lo_s / slope if slope > 0 else 0.5 * (t_lo + hi_t)
            onset = float(min(max(onset, t_lo + 0.01 * (hi_t - t_lo)), hi_t - 0.01 * (hi_t - t_lo)))
        out.append(
            ShrinkCurve(
                (t_lo, onset, *temps, end_temperature),
                (0.0, 0.0, *strains, end_strain),
            )
        )
    return out


def paper_calibration(
    diffusivity: float = PAPER_LCE_DIFFUSIVITY,
    *,
    n_modes: int = 30,
    quadrature_points: int = 16,
    smoothing: float = PAPER_SMOOTHING,
    starts: Sequence[ShrinkCurve] | None = None,
) -> CalibrationReport:
    """Fit the LCE shrink curve to the paper's five radius anchors.

    Start: the printed pulsed scene with α_LCE = ``diffusivity``.  Fitted: onset, two knees
    (temperature and strain), with 0.24 at 100 °C fixed (:class:`ShrinkCurveParameters`).  Data:
    :data:`PAPER_ANCHORS` with a 1 % relative sigma each (treated as absolute, so the standard
    errors say how far each number moves for 1 % anchor uncertainty); data more than 1 σ
    (= 1 %) off are flagged.

    The anchors leave one direction free (the onset and the first knee trade off along the line
    through the 75 s and 20 s points), and the problem has several local minima.  So the fit is
    run from the printed placeholder curve and from every data-driven start of
    :func:`shrink_curve_starts`; the lowest cost wins (the first on a tie).  A small
    ``smoothing`` penalty on the slope jumps picks one curve out of the free direction.

    Parameters
    ----------
    diffusivity : float
        LCE diffusivity [m²/s]; the printed 1.27e-4 shows that no monotone curve fits.
    n_modes, quadrature_points : int
        Model fidelity [-].
    smoothing : float
        Tie-break weight, see :class:`ShrinkCurveParameters` [-].
    starts : sequence of ShrinkCurve, optional
        Start curves (default: the printed placeholder resampled, then the data-driven ones).

    Returns
    -------
    CalibrationReport
        The best fit; ``info["starts"]`` lists the cost reached from every start and
        ``info["best_start"]`` the winner's index.  ``wall_time`` covers all starts.
    """
    clock = time.perf_counter()
    scene = paper_start_scene(diffusivity)
    obs = paper_observations()
    if starts is None:
        starts = [
            _PAPER_START,
            *shrink_curve_starts(
                scene,
                obs,
                2,
                lower_temperature=25.0,
                n_modes=n_modes,
                quadrature_points=quadrature_points,
            ),
        ]
    if not starts:
        raise ValueError("paper_calibration: no start curves")

    def fit(curve: ShrinkCurve, weight: float) -> CalibrationReport:
        spec = ShrinkCurveParameters(
            layer="LCE-CB",
            n_knees=2,
            lower_temperature=25.0,
            end_temperature=100.0,
            end_strain=0.24,
            initial=curve,
            smoothing=weight,
        )
        return calibrate(
            scene,
            obs,
            [spec],
            n_modes=n_modes,
            quadrature_points=quadrature_points,
            absolute_sigma=True,
            flag_residual=1.0,
        )

    def better(new: CalibrationReport, old: CalibrationReport | None) -> bool:
        if old is None or (new.success and not old.success):
            return True
        return new.success == old.success and new.cost < old.cost * (1 - 1e-9)

    # phase 1: data only, from every start
    phase1 = [fit(curve, 0.0) for curve in starts]
    costs = [r.cost for r in phase1]
    best: CalibrationReport | None = None
    best_index = 0
    for i, rep in enumerate(phase1):
        if better(rep, best):
            best, best_index = rep, i
    assert best is not None
    # phase 2: the tie-break by continuation (strong → final weight), from every phase-1 result
    # within 5 % of the best cost; the lowest total cost wins (the first on a tie)
    if smoothing > 0 and best.success:
        floor = best.cost
        final: CalibrationReport | None = None
        for i, rep in enumerate(phase1):
            if not (rep.success and rep.cost <= 1.05 * floor):
                continue
            for weight in [w for w in (1.0, 0.1) if w > smoothing] + [smoothing]:
                lce = rep.scene.layers[_lce_index(rep.scene)]
                assert lce.shrink_strain is not None
                rep = fit(lce.shrink_strain, weight)
            if better(rep, final):
                final, best_index = rep, i
        if final is not None:
            final.info["phase1_cost"] = floor
            best = final
    best.info["starts"] = [
        {"temperature": list(c.temperature), "strain": list(c.strain), "cost": cost}
        for c, cost in zip(starts, costs, strict=True)
    ]
    best.info["best_start"] = best_index
    best.info["smoothing"] = smoothing
    best.wall_time = time.perf_counter() - clock
    return best


def _lce_index(scene: Scene) -> int:
    return next(i for i, la in enumerate(scene.layers) if la.shrink_strain is not None)


def _rounded_curve(curve: ShrinkCurve) -> ShrinkCurve:
    return ShrinkCurve(
        tuple(round(t, 4) for t in curve.temperature), tuple(round(s, 7) for s in curve.strain)
    )


def _paper_header(
    title: str, report: CalibrationReport, anchors: list[tuple[str, float, float]], t_steady: float
) -> str:
    """Provenance comment of the calibrated presets (``{duration}`` is filled in per file)."""
    import textwrap

    lce = report.scene.layers[_lce_index(report.scene)]
    assert lce.shrink_strain is not None
    curve = lce.shrink_strain
    se = {p.name.split(".")[-1]: p.std_error for p in report.parameters}
    info = report.info
    n_starts = len(info.get("starts", [])) or 1

    def para(text: str) -> str:
        return textwrap.fill(
            " ".join(text.split()),
            96,
            initial_indent="  ",
            subsequent_indent="  ",
            break_on_hyphens=False,
        )

    knots = "\n".join(
        f"      {t:8.4f} degC  {e:.7f}"
        for t, e in zip(curve.temperature, curve.strain, strict=True)
    )
    rows = "\n".join(
        f"      {label:16s} paper {paper:6.4g} mm   model {model:8.5g} mm   "
        f"{100 * (model / paper - 1):+.3f} %"
        for label, paper, model in anchors
    )
    parts = [
        title,
        "Generated by plant.calibrate.write_paper_presets; reproduce with",
        "    python -m plant.calibrate paper --write plant/scenes",
        "Where every number comes from:",
        para(
            "Thicknesses, conductivities, PI diffusivity, moduli, h = 12 W/(m^2 K), T_air = 25 degC"
            " and power 0.237 W: as printed in the seed paper (Cui et al. 2019, Sec. 3; SPEC"
            " section 1). Heater area = strip area 17.0 mm x 9.4 mm (SPEC section 1)."
        ),
        para(
            "LCE-CB diffusivity 1.54e-6 m^2/s: the value printed for gold. The printed LCE value"
            " 1.27e-4 is exactly gold's diffusivity, 317 / (19300 * 129), and with it no monotone"
            " shrink curve meets all five anchors (the best one misses by more than 40 %), so the"
            " two look swapped (SPEC section 6)."
        ),
        para(
            "Shrink curve (the fit of the paper's ref. 26 is not given): 0 up to a fitted onset,"
            " two fitted knees, 0.24 at 100 degC (the one published point); the 25 degC knot only"
            " marks zero strain:"
        ),
        knots,
        para(
            "Fitted with plant.calibrate.paper_calibration: scipy least_squares (trf) on a curve"
            " that is monotone by construction, residual ln(R_model / R_paper) / 1 %,"
            f" {info['n_modes']} modes with static correction, {info['quadrature_points']} Gauss"
            f" points across the LCE, from {n_starts} starts (the placeholder curve and"
            " data-driven ones). The five radius anchors (constant 0.237 W; pulsed t0 = 25 s,"
            " tp = 20 s, the caption of Fig. 2(e)):"
        ),
        rows,
        para(
            f"The anchors fix the upper knee (std. error {se.get('T_knee2', math.nan):.2g} K per"
            " 1 % anchor error) but not the onset and the first knee separately: they trade off"
            " along the line through the 75 s and 20 s points (std. errors"
            f" {se.get('T_onset', math.nan):.2g} K and {se.get('T_knee1', math.nan):.2g} K). A"
            f" tie-break penalty (weight {info.get('smoothing', 0.0):g} on the slope jumps at the"
            f" knees, {100 * info['penalty_cost'] / max(report.cost, 1e-300):.1f} % of the cost)"
            " picks the smoothest member; its first knee sits at the LCE temperature of the 75 s"
            " anchor (about 58 degC)."
        ),
        para(
            f"Steady heater temperature {t_steady:.2f} degC (paper 86.8 degC; SPEC section 6: the"
            " printed data fix it, no diffusivity or shrink curve changes it)."
        ),
        para("Simulation horizon {duration} s; dt and tolerance as in the printed presets."),
    ]
    return "\n".join(parts)


def write_paper_presets(
    folder: str | Path, report: CalibrationReport | None = None
) -> tuple[Path, Path]:
    """Write ``paper-calibrated-constant.toml`` (60 s) and ``paper-calibrated-pulsed.toml`` (75 s).

    Parameters
    ----------
    folder : str or Path
        Output folder (e.g. ``plant/scenes``).
    report : CalibrationReport, optional
        A :func:`paper_calibration` result (computed if omitted).

    Returns
    -------
    (Path, Path)
        The constant and pulsed files.  The fitted knots are rounded to 1e-4 K and 1e-7 strain;
        the anchors in the header comment are recomputed with the rounded curve.

    Raises
    ------
    RuntimeError
        If the calibration failed or an anchor is off by more than 1 %.
    """
    rep = report if report is not None else paper_calibration()
    if not rep.fits_data:
        raise RuntimeError(
            "paper calibration did not fit every anchor within 1 %:\n" + rep.to_text()
        )
    layers = tuple(
        replace(layer, shrink_strain=_rounded_curve(layer.shrink_strain))
        if layer.shrink_strain is not None
        else layer
        for layer in rep.scene.layers
    )
    fitted = replace(rep.scene, layers=layers)
    model = _Model(paper_observations(), rep.info["n_modes"], rep.info["quadrature_points"])
    values = model.values(fitted)
    anchors = [
        (lab, val, float(v)) for (lab, _, _, val), v in zip(PAPER_ANCHORS, values, strict=True)
    ]
    worst = max(abs(v / p - 1) for _, p, v in anchors)
    if worst > 0.01:
        raise RuntimeError(f"rounded preset misses an anchor by {100 * worst:.3f} %")
    t_steady = Plant.build(fitted, n_modes=rep.info["n_modes"]).steady()["T_heater"]
    folder = Path(folder)
    constant = replace(
        fitted.with_schedule(PAPER_CONSTANT),
        name="paper-calibrated-constant",
        simulation=replace(fitted.simulation, duration=60.0),
    )
    pulsed = replace(
        fitted.with_schedule(PAPER_PULSED),
        name="paper-calibrated-pulsed",
        simulation=replace(fitted.simulation, duration=75.0),
    )
    title_c = "Seed paper (Cui et al. 2019), calibrated per SPEC section 6, constant heating."
    title_p = (
        "Seed paper (Cui et al. 2019), calibrated per SPEC section 6, pulsed heating "
        "t0 = 25 s, tp = 20 s."
    )
    header = _paper_header("{title}", rep, anchors, t_steady)
    path_c = dump_scene_toml(
        constant,
        folder / "paper-calibrated-constant.toml",
        header.replace("{title}", title_c).replace("{duration}", "60"),
    )
    path_p = dump_scene_toml(
        pulsed,
        folder / "paper-calibrated-pulsed.toml",
        header.replace("{title}", title_p).replace("{duration}", "75"),
    )
    return path_c, path_p


# =============================================================================================
# Command line
# =============================================================================================


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m plant.calibrate`` (a ``lcegait calibrate`` hook).

    ``paper [--alpha A] [--write DIR] [--json]``
        The five-anchor fit of the seed paper; ``--write`` writes the two presets.
    ``fit SCENE --data CSV [--data CSV ...] --param PATH [...] [--shrink LAYER] [--knees K]
    [--schedule-from SCENE] [--out TOML] [--json]``
        Fit key-path parameters (and optionally a monotone shrink curve) to CSV data.

    Returns the exit status: 0 on success, 1 if the fit failed or left data flagged, 2 on bad
    input.
    """
    parser = argparse.ArgumentParser(prog="lcegait calibrate", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    paper = sub.add_parser("paper", help="fit the seed paper's shrink curve to its five anchors")
    paper.add_argument("--alpha", type=float, default=PAPER_LCE_DIFFUSIVITY, help="LCE α [m²/s]")
    paper.add_argument("--write", metavar="DIR", help="write the two calibrated presets here")
    paper.add_argument("--json", action="store_true")
    fit = sub.add_parser("fit", help="fit scene parameters to CSV data")
    fit.add_argument("scene")
    fit.add_argument("--data", action="append", required=True, metavar="CSV")
    fit.add_argument("--param", action="append", default=[], metavar="KEY_PATH")
    fit.add_argument("--shrink", metavar="LAYER", help="also fit this layer's shrink curve")
    fit.add_argument("--knees", type=int, default=2)
    fit.add_argument("--out", metavar="TOML", help="write the fitted scene here")
    fit.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    try:
        if args.command == "paper":
            report = paper_calibration(args.alpha)
            if args.write:
                if args.alpha != PAPER_LCE_DIFFUSIVITY:
                    raise ValueError("--write is only for the calibrated α = 1.54e-6 m²/s")
                for p in write_paper_presets(args.write, report):
                    print(f"wrote {p}", file=sys.stderr)
        else:
            obs = [o for path in args.data for o in read_observations_csv(path)]
            params: list[Parameter | str] = list(args.param)
            if args.shrink is not None:
                layer: int | str = int(args.shrink) if args.shrink.isdigit() else args.shrink
                params.append(ShrinkCurveParameters(layer=layer, n_knees=args.knees))
            report = calibrate(args.scene, obs, params)
            if args.out:
                dump_scene_toml(
                    report.scene, args.out, "Fitted by plant.calibrate\n" + report.to_text()
                )
    except (ValueError, KeyError, FileNotFoundError, RuntimeError) as exc:
        print(f"lcegait calibrate: error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(report.to_dict(), indent=1) if args.json else report.to_text())
    return 0 if report.fits_data else 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
