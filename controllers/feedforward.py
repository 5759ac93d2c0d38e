"""Feedforward design: the static inverse and the band-spanning pulsed schedule.

The pulsed schedule (power P for t_on at the start of every period T, then off) is solved on the
*exact periodic steady state* of the modal model: for a diagonal system the state at the start of
the orbit is x₀ = x_forced(T) / (1 − e^{−μT}), with no simulation of transients.  The orbit's
smallest radius sits at the end of heating and its largest at the end of cooling; the two
conditions R(t_on) = R_lo and R(T) = R_hi fix two of (P, t_on, T).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq, least_squares

from plant import radius_mm

from .actuators import Heater
from .design_model import ModalModel
from .goal import GaitSpec
from .orientation import bending_sign, shrink_curve_top

__all__ = [
    "Infeasible",
    "PulsedGait",
    "StaticPoint",
    "design_pulsed_gait",
    "orbit_extremes",
    "power_limit",
    "pulse_duties",
    "pulse_segments",
    "static_inverse",
    "steady_radius_text",
]


class Infeasible(ValueError):  # noqa: N818 - the name the contract uses
    """The requested band cannot be reached.

    Attributes
    ----------
    reason : str
        Which limit binds (heater capability, temperature limit, cooling within the period).
    reachable_band_mm : tuple of float
        The closest band that can be reached under the same limits [mm].
    """

    def __init__(self, reason: str, reachable_band_mm: tuple[float, float]) -> None:
        self.reason = reason
        self.reachable_band_mm = (float(reachable_band_mm[0]), float(reachable_band_mm[1]))
        lo, hi = self.reachable_band_mm
        super().__init__(f"{reason}; reachable band {lo:.4g}–{hi:.4g} mm")


@dataclass(frozen=True)
class StaticPoint:
    """A steady operating point, as :func:`static_inverse` returns it.

    Attributes
    ----------
    curvature : float
        The bending curvature of the point [1/m] (> 0: the magnitude, whichever face the strip
        curls toward; :func:`~controllers.orientation.bending_sign`).
    temperature_C : float
        Uniform LCE temperature with that curvature (the static map's inverse) [°C].
    power_W : float
        Constant heater power whose steady profile gives that curvature [W].
    T_heater_C : float
        Steady heater-plane temperature at that power [°C] (a setpoint for a temperature loop).
    """

    curvature: float
    temperature_C: float
    power_W: float
    T_heater_C: float


@dataclass(frozen=True)
class PulsedGait:
    """A pulsed schedule and its predicted periodic steady state.

    Attributes
    ----------
    power, on_time, period : float
        [W], [s], [s].
    min_radius_mm, max_radius_mm : float
        Orbit extremes [mm] (end of heating, end of cooling).
    T_heater_peak, T_heater_trough : float
        Heater-plane temperature at the end of heating / cooling [°C].
    peak_T_C : float
        Highest temperature anywhere over the orbit [°C].
    """

    power: float
    on_time: float
    period: float
    min_radius_mm: float
    max_radius_mm: float
    T_heater_peak: float
    T_heater_trough: float
    peak_T_C: float

    @property
    def segments(self) -> list[tuple[float, float]]:
        """(duration [s], power [W]) of one period."""
        return [(self.on_time, self.power), (self.period - self.on_time, 0.0)]

    @property
    def energy_per_cycle_J(self) -> float:
        """Heater energy per period [J]."""
        return self.power * self.on_time


def pulse_duties(
    power: float, on_time: float, period: float, power_max: float, slot: float
) -> np.ndarray:
    """Duty of each control slot of one period for a pulsed schedule (average power per slot)."""
    n = round(period / slot)
    if n < 1 or abs(n * slot - period) > 1e-9 * period:
        raise ValueError(f"period {period:g} s must be a whole number of {slot:g} s slots")
    starts = np.arange(n) * slot
    overlap = np.clip(np.minimum(starts + slot, on_time) - starts, 0.0, slot)
    return np.asarray(overlap / slot * power / power_max, dtype=float)


def pulse_segments(
    power: float, on_time: float, period: float, heater: Heater | None = None
) -> list[tuple[float, float]]:
    """(duration [s], power [W]) segments of one period, as the heater realises them.

    With ``heater=None`` (or a continuous heater) the power is P for ``on_time`` then 0; with a
    PWM heater each slot is on at P_max for duty × slot, with the duty of :func:`pulse_duties`.
    """
    if heater is None or heater.pwm_period == 0.0:
        return [seg for seg in [(on_time, power), (period - on_time, 0.0)] if seg[0] > 0.0]
    slot = heater.pwm_period
    segs: list[tuple[float, float]] = []
    for duty in pulse_duties(power, on_time, period, heater.power_max, slot):
        segs.extend(heater.segments(float(duty), slot))
    return segs


def orbit_extremes(
    model: ModalModel,
    power: float,
    on_time: float,
    period: float,
    heater: Heater | None = None,
    samples: int = 8,
) -> PulsedGait:
    """Extremes of the periodic steady state of a pulsed schedule.

    Parameters
    ----------
    model : ModalModel
    power : float
        Average power during the on-time [W].
    on_time, period : float
        [s], 0 < on_time ≤ period.
    heater : Heater, optional
        PWM heater realising the schedule (None: continuous power).
    samples : int
        Samples per segment (segment ends included) over which the extremes are taken.
    """
    segments = pulse_segments(power, on_time, period, heater)
    x0 = model.periodic_start(segments)
    _, xs, ps = model.trajectory(x0, segments, samples, power_before=segments[-1][1])
    out = model.outputs(xs, ps)
    radii = radius_mm(out.curvature)
    i_min = int(np.argmin(radii))
    return PulsedGait(
        power=float(power),
        on_time=float(on_time),
        period=float(period),
        min_radius_mm=float(radii[i_min]),
        max_radius_mm=float(np.max(radii)),
        T_heater_peak=float(out.T_heater[i_min]),
        T_heater_trough=float(out.T_heater[0]),
        peak_T_C=float(np.max(out.T_max)),
    )


def power_limit(model: ModalModel, power_max: float, temperature_limit: float | None) -> float:
    """Largest constant power within ``power_max`` whose steady ``T_max`` stays at the limit.

    Parameters
    ----------
    model : ModalModel
        The design model (power in watts).
    power_max : float
        Heater capability [W].
    temperature_limit : float or None
        Never-exceed temperature anywhere in the stack [°C]; ``None`` for no limit.

    Returns
    -------
    float
        ``min(power_max, P)`` [W], P the constant power whose steady maximum temperature equals
        ``temperature_limit`` (the steady rise is linear in power); ``power_max`` without a limit.
    """
    if temperature_limit is None:
        return float(power_max)
    if np.all(model.base_temperature == model.ambient):
        steady_rise = float(model.outputs(model.steady_state(1.0), 1.0).T_max[0]) - model.ambient
        allowed = (temperature_limit - model.ambient) / steady_rise
        return float(min(power_max, allowed))
    # two face ambients: each profile point starts from its own heater-off temperature, so the
    # limit binds at the point with the least headroom per watt, not at the hottest one
    layout = model.layout
    base = layout.split(model.base_temperature[None, :]).profile[0]
    rise = layout.split(model.temperatures(model.steady_state(1.0), 1.0)).profile[0] - base
    heated = rise > 0
    if not heated.any():  # nothing the heater warms can reach the limit
        return float(power_max)
    allowed = float(np.min((temperature_limit - base[heated]) / rise[heated]))
    return float(min(power_max, max(allowed, 0.0)))


def static_inverse(model: ModalModel, curvature: float) -> StaticPoint:
    """Steady operating point that produces ``curvature`` [1/m].

    Returns the uniform LCE temperature with that curvature (the static map's inverse) and the
    constant power whose steady profile gives it.

    Parameters
    ----------
    model : ModalModel
        The design model (power in watts).
    curvature : float
        Target bending curvature [1/m] (> 0; a radius R [mm] is ``1 / (R * 1e-3)``): the
        curvature's magnitude in the direction heating curls the strip
        (:func:`~controllers.orientation.bending_sign`; the plant's signed curvature is
        ``bending_sign(model) * curvature``), so a strip built either way up has the same
        operating points.

    Returns
    -------
    StaticPoint
        The uniform temperature [°C], the steady power [W] and heater temperature [°C].

    Raises
    ------
    Infeasible
        If no temperature on the shrink curve gives that much curvature.
    """
    cmap = model.cmap
    ambient = model.ambient
    nodes = cmap.z.size
    temps = [
        t for layer in cmap.layers if layer.shrink_strain for t in layer.shrink_strain.temperature
    ]
    t_top = shrink_curve_top(model)
    sign = bending_sign(model)

    def uniform(temp: float) -> float:
        return sign * float(cmap(np.full(nodes, temp))) - curvature

    if nodes == 0 or uniform(t_top) < 0 or curvature <= 0:
        reach = sign * float(cmap(np.full(nodes, t_top))) if nodes else 0.0
        raise Infeasible(
            f"curvature {curvature:.4g} 1/m is outside what the shrink curve can give "
            f"(at most {reach:.4g} 1/m)",
            (float(radius_mm(np.array([reach]))[0]), math.inf),
        )
    t_low = ambient if uniform(ambient) < 0 else min(temps)
    temp = brentq(uniform, t_low, t_top, xtol=1e-10)
    unit = model.steady_state(1.0)

    def steady_gap(power: float) -> float:
        return sign * float(model.outputs(unit * power, power).curvature[0]) - curvature

    p_hi = 1.0
    while steady_gap(p_hi) < 0:
        p_hi *= 2.0
        if p_hi > 1e6:  # pragma: no cover - guarded by the check above
            raise Infeasible("no steady power reaches the curvature", (math.inf, math.inf))
    power = brentq(steady_gap, 0.0, p_hi, xtol=1e-12)
    t_heater = float(model.outputs(unit * power, power).T_heater[0])
    return StaticPoint(float(curvature), float(temp), float(power), t_heater)


def _reachable_band(
    model: ModalModel,
    p_lim: float,
    band_mm: tuple[float, float],
    period: float | None,
    heater: Heater | None = None,
) -> tuple[float, float]:
    """Closest reachable band [mm] under the power limit (and the period, if fixed).

    Always ``low <= high``; ``(inf, inf)`` when even the steady state at the limit stays below
    the shrink curve's onset (a flat strip), ``high = inf`` when the strip cools flat.  The
    search runs on curvature [1/m], which stays finite where the radius does not.
    """
    # a radius is a magnitude: the strip may curl toward either face
    steady_k = abs(float(model.outputs(model.steady_state(p_lim), p_lim).curvature[0]))
    if not steady_k > 0.0:
        return math.inf, math.inf
    steady_r = 1e3 / steady_k
    # the small edge can only be approached; 5 % above the limit leaves time to cool
    r_lo = max(band_mm[0], 1.05 * steady_r)
    if period is None:
        return steady_r, math.inf
    k_lo = 1e3 / r_lo

    # heat at the limit just long enough to reach r_lo; what remains of the period cools
    def gap(on: float) -> float:
        return 1e3 / orbit_extremes(model, p_lim, on, period, heater).min_radius_mm - k_lo

    shortest, longest = 1e-6 * period, period * (1 - 1e-9)
    if gap(longest) < 0:
        return steady_r, steady_r
    on = shortest if gap(shortest) >= 0 else brentq(gap, shortest, longest, xtol=1e-9 * period)
    return steady_r, max(steady_r, orbit_extremes(model, p_lim, on, period, heater).max_radius_mm)


def design_pulsed_gait(
    model: ModalModel,
    band_mm: tuple[float, float] | None = None,
    *,
    spec: GaitSpec | None = None,
    power_max: float | None = None,
    period: float | None = None,
    power: float | None = None,
    temperature_limit: float | None = None,
    pwm_period: float | None = None,
) -> PulsedGait:
    """The pulsed schedule whose periodic steady state spans the band exactly.

    With ``power`` given, the on-time and the period are solved; otherwise the period is the
    goal's and the power and the on-time are solved.

    Parameters
    ----------
    model : ModalModel
        Nominal design model.
    band_mm : (float, float), optional
        Target radius band (low, high) [mm].
    spec : GaitSpec, optional
        The control goal (default: the model's scene, :meth:`GaitSpec.resolve`); ``band_mm``,
        ``power_max``, ``period``, ``temperature_limit`` and ``pwm_period`` override its fields.
    power_max : float, optional
        Heater capability [W].
    period : float, optional
        Fixed gait period [s] (not with ``power``).
    power : float, optional
        Fixed power during the on-time [W].
    temperature_limit : float, optional
        Never-exceed temperature anywhere [°C].
    pwm_period : float, optional
        PWM period of the heater [s] (0: continuous power); the orbit is solved as the PWM
        heater realises it, ripple included.

    Returns
    -------
    PulsedGait

    Raises
    ------
    Infeasible
        With the reachable band when the heater, the temperature limit or the period cannot
        produce the band.
    ValueError
        If both ``period`` and ``power`` are given, or the goal has no band.
    """
    if period is not None and power is not None:
        raise ValueError("give exactly one of period or power")
    goal = GaitSpec.resolve(
        model.plant.scene,
        spec,
        band_mm=band_mm,
        power_max=power_max,
        period=period,
        temperature_limit=temperature_limit,
        pwm_period=pwm_period,
    )
    return _solve_pulsed_gait(model, goal, None if power is not None else goal.period, power)


def _solve_pulsed_gait(
    model: ModalModel, goal: GaitSpec, period: float | None, power: float | None
) -> PulsedGait:
    """:func:`design_pulsed_gait` for a resolved goal and one fixed quantity."""
    band_mm = goal.require_band()
    r_lo, r_hi = band_mm
    power_max = goal.power_max
    temperature_limit = goal.temperature_limit if goal.has_temperature_limit else None
    heater = goal.heater() if goal.pwm_period > 0 else None
    p_lim = power_limit(model, power_max, temperature_limit)
    if power is not None and power > p_lim * (1 + 1e-12):
        raise Infeasible(
            f"power {power:g} W exceeds the usable limit {p_lim:.4g} W",
            _reachable_band(model, p_lim, band_mm, period, heater),
        )
    steady_r = float(radius_mm(model.outputs(model.steady_state(p_lim), p_lim).curvature)[0])
    if steady_r >= r_lo:
        binding = "heater capability" if p_lim >= power_max else "temperature limit"
        raise Infeasible(
            f"the small-radius edge {r_lo:g} mm needs more curvature than {p_lim:.4g} W can give "
            f"({binding} binds; {steady_radius_text(steady_r)})",
            _reachable_band(model, p_lim, band_mm, period, heater),
        )

    def residual(theta: np.ndarray) -> np.ndarray:
        if period is not None:
            p, on, per = theta[0], theta[1] * period, period
        else:
            p, on, per = float(power or 0.0), theta[0], theta[0] + theta[1]
        g = orbit_extremes(model, p, on, per, heater, samples=2)
        # relative curvature errors: finite where the strip is flat (radius inf, curvature 0)
        return np.array([r_lo / g.min_radius_mm - 1.0, r_hi / g.max_radius_mm - 1.0])

    if period is not None:
        x0 = np.array([0.5 * (p_lim + _static_power(model, r_lo)), 0.8])
        bounds = ([1e-9, 1e-6], [p_lim, 1 - 1e-6])
    else:
        tau = 1.0 / float(model.rates[0])
        x0 = np.array([2.0 * tau, 0.5 * tau])
        bounds = ([1e-6, 1e-6], [np.inf, np.inf])
    sol = least_squares(residual, x0, bounds=bounds, xtol=1e-12, ftol=1e-12, gtol=1e-12)
    if period is not None and (not sol.success or np.max(np.abs(sol.fun)) > 1e-6):
        # At long periods an 80 % on-time leaves the strip cooling flat (radius inf) and the
        # mid power drives the shrink curve into saturation: both residuals lose their slope.
        # Start again where a long pulse nearly settles: the static power of the hot edge, off
        # for the time the strip needs to relax from the hot edge to the cold edge.
        static = _static_power(model, r_lo)
        off = _cooling_time(model, static, r_hi, period)
        if off is not None:
            x0 = np.array([min(static, p_lim), min(max(1.0 - off / period, 0.05), 0.99)])
            sol = least_squares(residual, x0, bounds=bounds, xtol=1e-12, ftol=1e-12, gtol=1e-12)
    if not sol.success or np.max(np.abs(sol.fun)) > 1e-6:
        reach = _reachable_band(model, p_lim, band_mm, period, heater)
        raise Infeasible(
            f"no pulsed schedule spans {r_lo:g}–{r_hi:g} mm"
            + (f" within a {period:g} s period (cooling is too slow)" if period else ""),
            reach,
        )
    if period is not None:
        p, on, per = float(sol.x[0]), float(sol.x[1] * period), float(period)
    else:
        p, on, per = float(power or 0.0), float(sol.x[0]), float(sol.x[0] + sol.x[1])
    gait = orbit_extremes(model, p, on, per, heater)
    if temperature_limit is not None and gait.peak_T_C > temperature_limit:
        raise Infeasible(
            f"the orbit peaks at {gait.peak_T_C:.1f} °C, above the {temperature_limit:g} °C limit",
            _reachable_band(model, p_lim, band_mm, period, heater),
        )
    return gait


def steady_radius_text(steady_r: float) -> str:
    """Words for the steady radius at the power limit [mm] (infinite: a flat strip)."""
    if math.isfinite(steady_r):
        return f"steady radius at the limit {steady_r:.4g} mm"
    return "the strip stays flat: at the limit the LCE stays below the shrink curve's onset"


def _static_power(model: ModalModel, radius: float) -> float:
    return static_inverse(model, 1e3 / radius).power_W


def _cooling_time(
    model: ModalModel, power: float, radius_cold: float, horizon: float
) -> float | None:
    """Relaxation time [s] of an unheated strip from its steady state at ``power`` [W].

    The first of 400 samples over ``horizon`` [s] where the radius reaches ``radius_cold`` [mm];
    ``None`` if it does not within the horizon.
    """
    t, xs, _ = model.trajectory(model.steady_state(power), [(horizon, 0.0)], 400, power)
    radii = radius_mm(model.outputs(xs, 0.0).curvature)
    reached = np.flatnonzero(radii[1:] >= radius_cold)
    return float(t[1 + reached[0]]) if reached.size else None
