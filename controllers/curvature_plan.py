"""The pure part of the camera-run gait: its plan, its error statistics, its design record.

A cycle of :class:`~controllers.curvature_gait.CurvatureGait` runs a *plan* of three numbers —
``boost_end`` [s] (full power from the cycle start), ``hold_duty`` [-] (until) ``heat_end``
[s], heater off to the period's end — realised per slot by :func:`plan_duty`.  The camera's
frames are compared with the nominal orbit as *equivalent temperatures*
(:func:`equivalent_temperature`: the heater temperature at which the nominal strip's steady
state has the frame's radius; in these units the strip's response to the plan is nearly
linear, far from the orbit too), averaged over windows (:func:`window_error`,
:func:`cycle_errors`); :func:`plan_step` solves for the plan change, within the plan's bounds.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "CurvatureGaitDesign",
    "cooling_rate",
    "cycle_errors",
    "equivalent_temperature",
    "extrapolated_turn",
    "plan_duties",
    "plan_duty",
    "plan_step",
    "slope_turn_error",
    "window_error",
]

Array = NDArray[np.float64]
#: (phase or time [s], radius [mm] or None for a lost frame)
Frames = Sequence[tuple[float, float | None]]


def plan_duty(phase: float, slot: float, plan: Array) -> float:
    """Duty [-] of the slot starting at ``phase`` [s] of a cycle run on ``plan``.

    Parameters
    ----------
    phase : float
        Slot start from the cycle start [s].
    slot : float
        Slot length [s].
    plan : ndarray (3,)
        ``boost_end`` [s], ``hold_duty`` [-], ``heat_end`` [s].

    Returns
    -------
    float
        The slot's energy over full power × slot: full power on [0, boost_end), the hold duty
        on [boost_end, heat_end), nothing after [-].
    """
    return float(plan_duties(np.array([phase]), slot, plan)[0])


def plan_duties(phases: Array, slot: float, plan: Array) -> Array:
    """:func:`plan_duty` of the slots starting at ``phases`` [s], at once.

    Parameters
    ----------
    phases : ndarray
        Slot starts from the cycle start [s].
    slot : float
        Slot length [s].
    plan : ndarray (3,)
        ``boost_end`` [s], ``hold_duty`` [-], ``heat_end`` [s].

    Returns
    -------
    ndarray
        Each slot's energy over full power × slot [-].
    """
    hold_duty, heat_end = float(plan[1]), float(plan[2])
    boost_end = min(float(plan[0]), heat_end)
    lo = np.asarray(phases, dtype=float)
    hi = lo + slot
    boost = np.maximum(0.0, np.minimum(hi, boost_end) - lo)
    hold = np.maximum(0.0, np.minimum(hi, heat_end) - np.maximum(lo, boost_end))
    duty = np.minimum(1.0, np.maximum(0.0, (boost + hold_duty * hold) / slot))
    return np.asarray(np.where(np.isnan(duty), 0.0, duty))  # a NaN plan heats nothing


def equivalent_temperature(radius_mm: float, kappa: Array, temperature: Array) -> float:
    """The heater temperature [°C] at which the nominal strip's steady state has this radius.

    Parameters
    ----------
    radius_mm : float
        A frame's radius [mm] (inf: flat).
    kappa, temperature : ndarray
        The nominal steady states: curvature [1/m], strictly increasing, and heater
        temperature [°C].

    Returns
    -------
    float
        [°C], by linear interpolation in curvature, clamped to the map's ends: a flat frame
        reads the shrink onset, where the map starts.  In these units the strip's response to
        the heater is nearly linear, far from the orbit too, where the radius is not.
    """
    k = 1e3 / radius_mm if radius_mm > 0 else 0.0
    return float(np.interp(k, kappa, temperature))


def window_error(
    frames: Frames,
    window: tuple[float, float],
    nominal_phase: Array,
    nominal_temperature: Array,
    shift: float,
    static_map: tuple[Array, Array],
    min_frames: int = 2,
) -> float | None:
    """Mean equivalent-temperature error [K] of the frames taken in ``window``.

    Parameters
    ----------
    frames : list of (float, float or None)
        (phase [s], radius [mm], None for a lost frame).
    window : (float, float)
        Phase interval [s] of the frames used.
    nominal_phase, nominal_temperature : ndarray
        The nominal orbit's equivalent temperature [°C] at increasing phases [s].
    shift : float
        The frame at phase φ is compared with the nominal orbit at φ − ``shift`` [s].
    static_map : (ndarray, ndarray)
        Curvature [1/m] and heater temperature [°C] of :func:`equivalent_temperature`.
    min_frames : int
        Fewer usable frames give ``None``.

    Returns
    -------
    float or None
        Mean of (equivalent temperature of the frame − the nominal orbit's) [K].
    """
    phases, temps = [], []
    for phase, radius in frames:
        if radius is None or not window[0] - 1e-9 <= phase <= window[1] + 1e-9:
            continue
        phases.append(phase - shift)
        temps.append(equivalent_temperature(radius, *static_map))
    if len(temps) < min_frames:
        return None
    nominal = np.interp(np.asarray(phases), nominal_phase, nominal_temperature)
    return float(np.mean(np.asarray(temps) - nominal))


def plan_step(
    jacobian: Array,
    error: Array,
    plan: Array,
    lower: Array,
    upper: Array,
    max_step: Array,
) -> Array:
    """The plan change that cancels ``error`` to first order, within the plan's bounds.

    Parameters
    ----------
    jacobian : ndarray (3, 3)
        d(error)/d(plan) on the nominal orbit; row i is the error paired with plan entry i.
    error : ndarray (3,)
        Measured errors (NaN: not measured, its row and plan entry are left out).
    plan, lower, upper : ndarray (3,)
        Current plan and its bounds.
    max_step : ndarray (3,)
        Largest change per update of each entry (the response is linear only near the orbit).

    Returns
    -------
    ndarray (3,)
        Δplan: −J⁻¹·error over the measured entries (an unmeasured error, NaN, leaves its
        entry where it is); an entry that would cross its bound stops at the bound, its row is
        dropped, and the others are re-solved with its move included.
    """
    n = len(plan)
    free = np.isfinite(error)
    fixed = np.zeros(n)  # the moves of the entries held at a bound
    delta = np.zeros(n)
    for _ in range(n):
        if not np.any(free):
            return fixed
        idx = np.flatnonzero(free)
        # what the held entries already do to the free rows is part of their error
        rest = error[idx] + jacobian[np.ix_(idx, np.flatnonzero(~free))] @ fixed[~free]
        step = fixed.copy()
        step[idx] = np.clip(-np.linalg.solve(jacobian[np.ix_(idx, idx)], rest), -max_step[idx],
                            max_step[idx])  # fmt: skip
        target = plan + step
        stuck = free & ((target < lower - 1e-12) | (target > upper + 1e-12))
        delta = np.clip(target, lower, upper) - plan
        if not np.any(stuck):
            return delta
        fixed[stuck] = delta[stuck]
        free &= ~stuck
    return delta


def cycle_errors(frames: Frames, plan: Array, design: CurvatureGaitDesign) -> Array:
    """One cycle's (boost, hold, turn) errors [-] against the nominal orbit (NaN: unmeasured).

    Parameters
    ----------
    frames : list of (float, float or None)
        (phase from the cycle start [s], radius [mm] or None), the next onset's frame included.
    plan : ndarray (3,)
        The plan the cycle ran.
    design : CurvatureGaitDesign
        Windows and the nominal orbit.

    Returns
    -------
    ndarray (3,)
        :func:`window_error` over the boost window (after ``plan[0]``, compared with the
        nominal orbit after its own boost end), the hold window (before ``plan[2]``, likewise)
        and the turn window (the same phases; with ``design.turn_lead`` > 0 the cooling frames
        before it too, :func:`slope_turn_error`).
    """
    shifts = (plan[0] - design.plan[0], plan[2] - design.plan[2], 0.0)
    anchors = (plan[0], plan[2], 0.0)
    out = np.full(3, np.nan)
    for k in range(3):
        lo, hi = design.windows[k]
        window = (anchors[k] + lo, anchors[k] + hi)
        err = window_error(
            frames, window, design.phase, design.temperature, shifts[k], design.static_map
        )
        if err is not None:
            out[k] = err
    if math.isfinite(out[2]) and design.turn_lead > 0.0:
        turn = slope_turn_error(frames, design)
        if turn is not None:
            out[2] = turn
    out[0] -= out[1]  # the boost's level against the hold's: does it overshoot or fall short?
    if _flat_turn(frames, design):
        # the strip cooled past the shrink onset, where the radius says nothing about how far:
        # carry its cooling on from where it still reads
        turn = extrapolated_turn(frames, plan, design)
        if turn is not None:
            out[2] = min(turn, float(out[2])) if math.isfinite(out[2]) else turn
    return out


def slope_turn_error(frames: Frames, design: CurvatureGaitDesign) -> float | None:
    """The turn error [K] from the frames of the last ``turn_lead`` [s] of cooling and the turn.

    Each cooling frame's error against the nominal orbit at its phase is carried to the
    period's end by the strip's cooling rate less the nominal one (both over the cooling-rate
    window, :func:`cooling_rate`), so the cooling frames before the turn window average the
    camera noise without the bias of a strip that cools faster or slower than the design;
    the turn window's frames count as they are.  None without the strip's cooling rate.
    """
    lo, hi = float(design.windows[2][0]), float(design.windows[2][1])
    window = (float(design.windows[3][0]), float(design.windows[3][1]))
    rate = cooling_rate(frames, window, design.static_map)
    if rate is None or not math.isfinite(design.cooling_rate):
        return None
    diff = rate - design.cooling_rate
    errors = []
    for phase, radius in frames:
        if radius is None or not lo - design.turn_lead - 1e-9 <= phase <= hi + 1e-9:
            continue
        err = equivalent_temperature(radius, *design.static_map) - float(
            np.interp(phase, design.phase, design.temperature)
        )
        errors.append(err + diff * max(0.0, design.period - phase))
    return float(np.mean(errors)) if len(errors) >= 2 else None


def _flat_turn(frames: Frames, design: CurvatureGaitDesign) -> bool:
    """Whether a frame of the turn window reads at (or beyond) the shrink onset."""
    lo, hi = design.windows[2]
    bottom = float(design.static_map[1][0]) + 0.5
    return any(
        r is not None
        and lo - 1e-9 <= p <= hi + 1e-9
        and equivalent_temperature(r, *design.static_map) <= bottom
        for p, r in frames
    )


def extrapolated_turn(
    frames: Frames,
    plan: Array,
    design: CurvatureGaitDesign,
    last: int = 3,
) -> float | None:
    """The turn error [K] of a strip that cooled past the shrink onset, from its cooling curve.

    The last ``last`` cooling frames (from 0.3 s after the heating end) that still read above
    the onset, carried on to the period's end by the nominal decay towards the nominal
    ambient (time constant: the nominal orbit's rise above ambient at the turn over its
    cooling rate there), less the nominal orbit's turn.  None without such a frame.
    """
    bottom = float(design.static_map[1][0]) + 0.5
    pts = []
    for phase, radius in frames:
        if radius is None or not float(plan[2]) + 0.3 <= phase <= design.period + 1e-9:
            continue
        temp = equivalent_temperature(radius, *design.static_map)
        if temp > bottom:
            pts.append((phase, temp))
    turn = float(np.interp(design.period, design.phase, design.temperature))
    if not pts or not design.cooling_rate < 0 or not turn > design.ambient:
        return None
    phase, temp = np.mean(np.array(pts[-last:]), axis=0)
    tau = (turn - design.ambient) / -design.cooling_rate
    carried = design.ambient + (temp - design.ambient) * math.exp(-(design.period - phase) / tau)
    return float(carried - turn)


def cooling_rate(
    frames: Frames,
    window: tuple[float, float],
    static_map: tuple[Array, Array],
    min_frames: int = 4,
) -> float | None:
    """Least-squares slope [K/s] of the frames' equivalent temperature over ``window`` [s].

    Frames at either end of the map (a flat strip, one beyond the hottest steady state) carry
    no slope and are left out; fewer than ``min_frames`` usable frames give ``None``.
    """
    kappa, temps = static_map
    pts = []
    for phase, radius in frames:
        if radius is None or not window[0] - 1e-9 <= phase <= window[1] + 1e-9:
            continue
        temp = equivalent_temperature(radius, kappa, temps)
        if temps[0] < temp < temps[-1]:
            pts.append((phase, temp))
    if len(pts) < min_frames:
        return None
    x, y = np.array(pts).T
    return float(np.polyfit(x, y, 1)[0])


@dataclass(frozen=True)
class CurvatureGaitDesign:
    """The fixed part of a :class:`CurvatureGait` (built by :func:`design_curvature_gait`).

    Attributes
    ----------
    period, slot : float
        Gait period and control slot [s].
    plan : ndarray (3,)
        The nominal plan: ``boost_end`` [s], ``hold_duty`` [-], ``heat_end`` [s].
    first_boost_end : float
        ``boost_end`` of the first cycle [s] (from the heater-off state: longer).
    phase, temperature : ndarray
        The nominal orbit's equivalent temperature [°C] (:func:`equivalent_temperature`) at
        phases [s] from its cycle start, over [0, period] (the last sample is the next onset).
    static_map : (ndarray, ndarray)
        The nominal steady states' curvature [1/m] and heater temperature [°C].
    jacobian : ndarray (3, 3)
        d(boost, hold, turn error)/d(plan) of one cycle started on the nominal orbit
        [K/s, K, K/s columns].
    carry : ndarray (3,)
        What one kelvin of a cycle's turn error adds to the next cycle's errors [-] (the
        strip starts that cycle warmer).
    windows : ndarray (4, 2)
        The error windows [s]: boost (after ``boost_end``), hold (before ``heat_end``), turn
        (phases of the cycle), and the cooling-rate window (phases before the turn).
    cooling_rate : float
        The nominal orbit's :func:`cooling_rate` over the last window [K/s] (negative).
    gain : float
        Floor of the gain schedule max(gain, 1/n) [-].
    restart : ndarray (3,)
        An error beyond this [-] restarts the schedule at gain 1.
    max_step : ndarray (3,)
        Largest plan change per update [s, -, s] (the heating end's 5 s: a first cycle that
        cooled far too cold, e.g. 36.8 mm, needs more than 3 s of it).
    lower, upper : ndarray (3,)
        Bounds of the plan.
    learn_from : int
        First cycle learned from (0: the first).
    wait : float
        How long after a cycle ends it is evaluated [s] (the camera's latency and a slot).
    guard_C : float
        Heater reading [°C] above which the heater is switched off (the never-exceed limit less
        a margin; inf for none).
    deadbeat_cycles : int
        Updates of cycles before this one that follow an update beyond ``restart`` take the
        whole step too (default 0: off; measured, not better on every set).
    turn_duty_scale : float
        Extra factor on the hold duty's entry of the turn row of the Jacobian [-] (default 1).
    early_cycles, early_turn_K : int, float
        Updates of cycles before ``early_cycles`` aim the turn ``early_turn_K`` warmer [K]
        (default 2 and 0.45 K: the first evaluated cycle's large-radius extreme is the larger
        of its two onsets, so a warm first onset is covered by the next one).
    settle_cycles, settle_turn_gain : int, float
        Updates of cycles before ``settle_cycles`` take the whole step (default 3); the update
        of cycle ``early_cycles`` takes the warm aim back whole and the rest of its turn error
        at ``settle_turn_gain`` (default 0.75: that rest is partly one cycle's camera noise).
    model_step : bool
        Solve the updates on the strip's fitted slow mode
        (:func:`~controllers.curvature_model.model_plan`; default True).
    fit_cycles, model_cycles : int
        The slow mode is fitted at the updates of the first ``fit_cycles`` cycles (default 3);
        updates of cycles from ``model_cycles`` on take the Jacobian step instead (default:
        none).
    slow_mode : (float, float)
        The nominal strip's fitted slow mode: time constant [s] and rise per unit duty [K].
    model_scale : ndarray (2,)
        The camera's hold and turn error per kelvin of the slow mode [-] (the Jacobian's hold
        duty and heating-end entries over the mode's).
    model_boost : float
        The nominal mode's :func:`~controllers.curvature_model.boost_response` [K/s]; the
        boost offset's step is scaled by the strip's over it.
    turn_lead : float
        The turn error also averages the cooling frames this long before the turn window [s],
        each carried to the onset by the strip's cooling rate less the nominal one
        (:func:`slope_turn_error`; default 0.3 s: 6 frames at 10 frames/s instead of 3; 0: the
        turn window alone).
    turn_lead_cycles : int
        Only the updates of cycles before this one use ``turn_lead`` (default 3: the start-up's,
        taken nearly deadbeat, where one cycle's camera noise reaches the first evaluated
        cycle; the running means after them average the three turn frames, which carry no bias
        on strips that cool unlike the design).
    startup_cooling, cooling_after : bool, float
        In those updates the turn error is the onset of one exponential of the strip's fitted
        slow mode through every frame from ``cooling_after`` [s] after the heating end
        (:func:`~controllers.curvature_turn.cooling_onset_error`; default True, 0.5 s).
    orbit_radius : ndarray
        The nominal orbit's radius [mm] at ``phase``.
    fine_map : (ndarray, ndarray)
        The nominal steady states' curvature [1/m] and heater temperature [°C] at 2000
        powers: the units of the start-up's cooling fit (``static_map``'s 200 powers bend it).
    """

    period: float
    slot: float
    plan: Array
    first_boost_end: float
    phase: Array
    temperature: Array
    static_map: tuple[Array, Array]
    jacobian: Array
    windows: Array
    cooling_rate: float = math.nan
    carry: Array = field(default_factory=lambda: np.zeros(3))
    gain: float = 0.3
    restart: Array = field(default_factory=lambda: np.array([0.6, 0.6, 0.4]))
    max_step: Array = field(default_factory=lambda: np.array([1.5, 0.4, 5.0]))
    lower: Array = field(default_factory=lambda: np.zeros(3))
    upper: Array = field(default_factory=lambda: np.ones(3))
    learn_from: int = 0
    wait: float = 0.45
    guard_C: float = math.inf
    boost_deadband: float = 0.3
    early_cycles: int = 2
    deadbeat_cycles: int = 0
    turn_duty_scale: float = 1.0
    carry_K: float = 6.0
    early_turn_K: float = 0.45
    slow_tau: float = math.nan
    first_rise: float = math.nan
    hold_reading: float = math.nan
    turn_reading: float = math.nan
    first_curve_t: Array = field(default_factory=lambda: np.zeros(0))
    first_curve: Array = field(default_factory=lambda: np.zeros(0))
    ambient: float = math.nan
    start_ratio: float = math.nan
    boost_fraction: float = math.nan
    model_step: bool = True
    fit_cycles: int = 3
    model_cycles: int = 1000
    settle_cycles: int = 3
    settle_turn_gain: float = 0.75
    slow_mode: tuple[float, float] = (math.nan, math.nan)
    model_scale: Array = field(default_factory=lambda: np.ones(2))
    model_boost: float = math.nan
    turn_lead: float = 0.3
    turn_lead_cycles: int = 3
    startup_cooling: bool = True
    cooling_after: float = 0.5
    orbit_radius: Array = field(default_factory=lambda: np.zeros(0))
    fine_map: tuple[Array, Array] = (np.zeros(0), np.zeros(0))

    def boost_end(self, hold_duty: float) -> float:
        """The boost end [s] for ``hold_duty`` [-]: the slow mode's way to its hold value.

        Full power brings the slowest mode (time constant ``slow_tau``) from the cycle's start,
        ``start_ratio`` of its hold value, to ``boost_fraction`` of the way to that value:
        τ·ln((1/d − r₀) / (1/d − r₀ − f·(1 − r₀))) for hold duty d (the hold value is d times
        the full-power one); none of it is reachable at full power, so the boost then lasts
        the whole heating.
        """
        if not math.isfinite(self.boost_fraction):
            return float(self.plan[0])
        d = max(hold_duty, 1e-3)
        r0, f = self.start_ratio, self.boost_fraction
        room = 1.0 / d - r0
        rest = room - f * (1.0 - r0)
        if rest <= 0.02 * room:
            return float(self.upper[0])
        return float(np.clip(self.slow_tau * math.log(room / rest), self.lower[0], self.upper[0]))
