"""What calibration fits: scalar key paths and monotone shrink curves, mapped to the optimiser.

:class:`ScalarParameter` names one scene number by its key path (the dotted syntax of
:mod:`plant.key_paths`, e.g. ``"layers.1.diffusivity"``); positive physical scalars are fitted in
log space.  :class:`ShrinkCurveParameters` is a shrink curve that is monotone by construction
("stick breaking").  With ``T_lo`` the lower limit, ``T_e`` and ``s_e`` the end knot, the curve is
``(T_lo, 0), (T_0, 0), (T_1, s_1) … (T_K, s_K), (T_e, s_e)`` with internal fractions
``f_i, g_i ∈ [0, 1]`` and shifted temperatures ``T'_i = T_i − (i+1) δ`` (δ: the smallest knot
spacing, ``H = T_e − (K+2) δ``)::

    T'_0 = T_lo + f_0 (H − T_lo),      T'_i = T'_{i−1} + f_i (H − T'_{i−1}),
    s_1 = g_1 s_e,                     s_i = s_{i−1} + g_i (s_e − s_{i−1}),

so every point of the box ``0 ≤ f, g ≤ 1`` is a valid, monotone curve (knots at least δ apart)
and the optimiser needs nothing but box bounds.  A *block* (:func:`make_block`) maps one
parameter to a slice of the internal vector and writes it into a scene dict.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, TypeAlias

import numpy as np
from numpy.typing import NDArray

from .key_paths import get_key_path, parse_key_path, set_key_path
from .scene import ShrinkCurve

__all__ = [
    "Parameter",
    "ParameterBlock",
    "ScalarParameter",
    "ShrinkCurveParameters",
    "central_jacobian",
    "internal_names",
    "make_block",
]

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


@dataclass(frozen=True)
class ScalarParameter:
    """One scene number to fit, named by its key path.

    Attributes
    ----------
    path : str
        Dotted key path into the scene dict (:mod:`plant.key_paths`), e.g.
        ``"layers.1.diffusivity"``, ``"layers.LCE-CB.modulus"``, ``"environment.h_top"``,
        ``"heater.power"``, ``"layers.1.shrink_strain.strain.2"``.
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
        key = next((t for t in reversed(parse_key_path(self.path)) if isinstance(t, str)), "")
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


def central_jacobian(
    fun: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    x: NDArray[np.float64],
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
    rel_step: float = 6e-6,
) -> NDArray[np.float64]:
    """D fun / d x by central differences, one-sided where a bound is closer than the step.

    Parameters
    ----------
    fun : callable
        Vector function of the internal parameters.
    x : ndarray, shape (n,)
        Where to differentiate.
    lower, upper : ndarray, shape (n,)
        Bounds the evaluation points are clipped to (may be ±inf).
    rel_step : float
        Step ``rel_step · max(1, |x_j|)`` [-].

    Returns
    -------
    ndarray, shape (len(fun(x)), n)
    """
    columns = []
    for j in range(x.size):
        h = rel_step * max(1.0, abs(float(x[j])))
        lo = max(float(x[j]) - h, float(lower[j]))
        hi = min(float(x[j]) + h, float(upper[j]))
        xa, xb = x.copy(), x.copy()
        xa[j], xb[j] = lo, hi
        columns.append((np.asarray(fun(xb)) - np.asarray(fun(xa))) / (hi - lo))
    return np.column_stack(columns)


class ParameterBlock:
    """One parameter mapped to a slice of the internal vector x (abstract base).

    Attributes
    ----------
    names, units : list of str
        Name and unit of every physical value the block holds.
    x0, lower, upper, scale : ndarray
        Start, bounds and typical scale of the block's internal coordinates.
    """

    names: list[str]
    units: list[str]
    x0: NDArray[np.float64]
    lower: NDArray[np.float64]
    upper: NDArray[np.float64]
    scale: NDArray[np.float64]

    def apply(self, data: dict[str, Any], x: NDArray[np.float64]) -> None:  # pragma: no cover
        """Write the block's internal values ``x`` into the scene dict ``data``.

        Parameters
        ----------
        data : dict
            The scene's TOML-structured data, changed in place.
        x : ndarray
            The block's internal values.
        """
        raise NotImplementedError

    def physical(self, x: NDArray[np.float64]) -> NDArray[np.float64]:  # pragma: no cover
        """The block's physical parameter values for internal values ``x``.

        Parameters
        ----------
        x : ndarray
            The block's internal values.

        Returns
        -------
        ndarray
            The physical values, in the parameter's unit (:attr:`units`).
        """
        raise NotImplementedError

    def physical_bounds(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Bounds [unit] of the physical values (may be ±inf).

        Returns
        -------
        lower, upper : ndarray
            Bounds of each physical value, in the parameter's unit (±inf: none).
        """
        raise NotImplementedError  # pragma: no cover

    def penalty(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Extra (prior / tie-break) residuals; none by default.

        Parameters
        ----------
        x : ndarray
            The block's internal values.

        Returns
        -------
        ndarray
            The extra weighted residuals [-] (empty by default).
        """
        return np.zeros(0)

    def jacobian(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """D physical / d x by central differences kept inside the bounds.

        Parameters
        ----------
        x : ndarray
            The block's internal values.

        Returns
        -------
        ndarray, shape (n_physical, n_internal)
            ∂(physical value)/∂x, in the physical unit per internal unit.
        """
        return central_jacobian(self.physical, x, self.lower, self.upper, rel_step=1e-7)

    @property
    def size(self) -> int:
        """Number of internal coordinates."""
        return int(self.x0.size)


class _ScalarBlock(ParameterBlock):
    """A :class:`ScalarParameter`: one internal coordinate, the value or its logarithm."""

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


class _ShrinkBlock(ParameterBlock):
    """A :class:`ShrinkCurveParameters`: onset and knee fractions (f, g), optionally ln s_end."""

    def __init__(self, spec: ShrinkCurveParameters, data: Mapping[str, Any]) -> None:
        layers = data["layers"]
        index = _shrink_layer_index(spec, layers)
        if spec.n_knees < 0:
            raise ValueError(f"ShrinkCurveParameters.n_knees must be >= 0, got {spec.n_knees}")
        if not (math.isfinite(spec.min_gap) and spec.min_gap > 0):
            raise ValueError(f"ShrinkCurveParameters.min_gap must be > 0, got {spec.min_gap!r}")
        current = layers[index].get("shrink_strain")
        cur_t = list(current["temperature"]) if current else []
        cur_s = list(current["strain"]) if current else []
        t_lo = float(
            spec.lower_temperature
            if spec.lower_temperature is not None
            else data["environment"]["ambient"]
        )
        t_end, s_end = _end_knot(spec, index, t_lo, cur_t, cur_s)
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
        onset, knees_t, knees_s = _start_knots(init, t_lo, t_end, s_end, k)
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
        base = self.base_name
        self.names = (
            [f"{base}.T_onset"]
            + [f"{base}.T_knee{i}" for i in range(1, k + 1)]
            + [f"{base}.strain_knee{i}" for i in range(1, k + 1)]
            + ([f"{base}.strain_end"] if self.fit_end else [])
        )
        self.units = ["°C"] * (k + 1) + ["-"] * k + (["-"] if self.fit_end else [])

    @property
    def base_name(self) -> str:
        """Key path of the fitted curve, ``layers.N.shrink_strain``."""
        return f"layers.{self.index}.shrink_strain"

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


def _shrink_layer_index(spec: ShrinkCurveParameters, layers: Sequence[Mapping[str, Any]]) -> int:
    """Index of the layer whose curve ``spec`` fits (by index, by name, or the only one)."""
    if spec.layer is None:
        idx = [i for i, layer in enumerate(layers) if "shrink_strain" in layer]
        if len(idx) != 1:
            raise ValueError(
                f"ShrinkCurveParameters: {len(idx)} layers have a shrink curve; name one"
            )
        return idx[0]
    if isinstance(spec.layer, int):
        if not 0 <= spec.layer < len(layers):
            raise ValueError(f"ShrinkCurveParameters.layer: no layer {spec.layer}")
        return spec.layer
    idx = [i for i, layer in enumerate(layers) if layer.get("name") == spec.layer]
    if len(idx) != 1:
        raise ValueError(f"ShrinkCurveParameters.layer: {len(idx)} layers named {spec.layer!r}")
    return idx[0]


def _last(values: Sequence[float]) -> float | None:
    """The last value, or None for an empty sequence."""
    return float(values[-1]) if values else None


def _end_knot(
    spec: ShrinkCurveParameters,
    index: int,
    t_lo: float,
    cur_t: Sequence[float],
    cur_s: Sequence[float],
) -> tuple[float, float]:
    """The end knot (T_end [°C], s_end [-]): given, or the current curve's last knot."""
    t_end = spec.end_temperature if spec.end_temperature is not None else _last(cur_t)
    s_end = spec.end_strain if spec.end_strain is not None else _last(cur_s)
    if t_end is None or s_end is None:
        raise ValueError(
            f"ShrinkCurveParameters: layers.{index} has no shrink curve; give "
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
    return t_end, s_end


def _start_knots(
    init: ShrinkCurve | None, t_lo: float, t_end: float, s_end: float, k: int
) -> tuple[float, NDArray[np.float64], NDArray[np.float64]]:
    """Start onset [°C], knee temperatures [°C] and knee strains [-] resampled from ``init``."""
    if init is None:
        onset = t_lo + 0.25 * (t_end - t_lo)
        knees_t = onset + (t_end - onset) * np.arange(1, k + 1) / (k + 1)
        return onset, knees_t, s_end * np.arange(1, k + 1) / (k + 1)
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
    return onset, knees_t, knees_s


def make_block(spec: Parameter | str, data: Mapping[str, Any]) -> ParameterBlock:
    """The block of one parameter specification (a bare string is a :class:`ScalarParameter`).

    Parameters
    ----------
    spec : ScalarParameter, ShrinkCurveParameters or str
        The parameter to fit (a string is a scene key path, fitted as a scalar).
    data : mapping
        The scene's TOML-structured data (the starting values and their units).

    Returns
    -------
    ParameterBlock
        The block mapping the parameter to its slice of the internal vector.

    Raises
    ------
    TypeError
        For any other kind of specification.
    """
    if isinstance(spec, ScalarParameter):
        return _ScalarBlock(spec, data)
    if isinstance(spec, ShrinkCurveParameters):
        return _ShrinkBlock(spec, data)
    if isinstance(spec, str):
        return _ScalarBlock(ScalarParameter(spec), data)
    raise TypeError(f"unknown parameter specification {spec!r}")


def internal_names(blocks: Sequence[ParameterBlock]) -> list[str]:
    """Names of the internal (optimiser) coordinates of every block, in vector order.

    Parameters
    ----------
    blocks : sequence of ParameterBlock
        The blocks, in vector order.

    Returns
    -------
    list of str
        One name per coordinate: a scalar's key (``ln(key)`` when fitted in logarithm), a shrink
        curve's ``f_onset``, ``f_knee*``, ``g_knee*`` and ``ln(strain_end)``.
    """
    out: list[str] = []
    for b in blocks:
        if isinstance(b, _ScalarBlock):
            out.append(f"ln({b.names[0]})" if b.log else b.names[0])
        elif isinstance(b, _ShrinkBlock):
            base = b.base_name
            k = b.n_knees
            out += [f"{base}.f_onset"] + [f"{base}.f_knee{i}" for i in range(1, k + 1)]
            out += [f"{base}.g_knee{i}" for i in range(1, k + 1)]
            out += [f"ln({base}.strain_end)"] if b.fit_end else []
    return out
