"""A gait run on the camera: a heating schedule learned cycle to cycle from the measured radius.

A loop on the heater temperature passes the thermometer's noise to the strip within every
cycle and cannot see its bias or a shift of the shrink curve.  :class:`CurvatureGait` does not
read the thermometer to shape the cycle at all (only as a never-exceed guard): each cycle is a
fixed-period schedule of three numbers, the *plan*,

* ``boost_end`` [s]: full power from the cycle start until then,
* ``hold_duty`` [-]: the duty from there until
* ``heat_end`` [s]; heater off until the period ends,

and the camera's frames (:class:`~controllers.curvature_sensor.CurvatureSensor`) of each cycle
measure three errors against the nominal orbit (the same plan run on the nominal strip),
each the mean over a window of frames of the measured less the nominal *equivalent
temperature* (the heater temperature at which the nominal strip's steady state has the frame's
radius: in these units the strip's response to the plan is nearly linear, far from the orbit
too)
(:func:`window_error`):

* *boost*: 0.5–2.5 s after the boost ends (does the boost overshoot or fall short?),
* *hold*: the last 2 s of the heating (the hot edge),
* *turn*: the last 0.5 s of the cooling and the frame at the next cycle's onset (the cold edge,
  where the radius changes by about 20 % per kelvin, so one 2 % frame reads the strip's state to
  0.1 K).

The plan moves by −g · J⁻¹ · error (:func:`plan_step`), J the errors' response to the plan,
measured on the nominal model at design time, with a gain schedule max(``gain``, 1/n) over the
updates n (deadbeat first, then a running mean that averages the camera noise), restarted at 1
after an error beyond ``restart``.  A plan entry at its bound (full power, the period's end) is
held there and its error row left out, so the others still converge (a weak strip heats at full
power and the heating end alone keeps the cold edge).  Nothing the thermometer reads enters the
cycle, so its noise and bias do not reach the strip; what the camera sees is what is
regulated, bias, ambient, convection and shrink-curve shift alike.  Everything is designed on
the nominal model.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from plant import Plant

from .closed_loop import simulate_closed_loop
from .curvature_sensor import CurvatureSensor
from .design_model import ModalModel
from .goal import GaitSpec

__all__ = [
    "CurvatureGait",
    "CurvatureGaitDesign",
    "design_curvature_gait",
    "equivalent_temperature",
    "window_error",
    "plan_duty",
    "plan_step",
]

Array = NDArray[np.float64]
_FLAT_MM = 400.0  # a flat (or unreadable) frame counts as this radius [mm] in the log errors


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
    hold_duty, heat_end = float(plan[1]), float(plan[2])
    boost_end = min(float(plan[0]), heat_end)
    lo, hi = phase, phase + slot
    boost = max(0.0, min(hi, boost_end) - lo)
    hold = max(0.0, min(hi, heat_end) - max(lo, boost_end))
    return float(min(1.0, max(0.0, (boost + hold_duty * hold) / slot)))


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
    frames: list[tuple[float, float | None]],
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
        Δplan: −J⁻¹·error over the free entries; an entry that would cross its bound is held
        at the bound and its row dropped, and the rest re-solved.
    """
    free = np.isfinite(error)
    delta = np.zeros(3)
    for _ in range(3):
        if not np.any(free):
            return np.zeros(3)
        idx = np.flatnonzero(free)
        sub = jacobian[np.ix_(idx, idx)]
        step = np.zeros(3)
        step[idx] = -np.linalg.solve(sub, error[idx])
        step = np.clip(step, -max_step, max_step)
        target = plan + step
        stuck = free & ((target < lower - 1e-12) | (target > upper + 1e-12))
        delta = np.clip(target, lower, upper) - plan
        if not np.any(stuck):
            return delta
        free &= ~stuck
    return delta


def cycle_errors(
    frames: list[tuple[float, float | None]], plan: Array, design: CurvatureGaitDesign
) -> Array:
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
        and the turn window (the same phases).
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
    out[0] -= out[1]  # the boost's level against the hold's: does it overshoot or fall short?
    if _flat_turn(frames, design):
        # the strip cooled past the shrink onset, where the radius says nothing about how far:
        # carry its cooling on from where it still reads
        turn = extrapolated_turn(frames, plan, design)
        if turn is not None:
            out[2] = min(turn, float(out[2])) if math.isfinite(out[2]) else turn
    return out


def _flat_turn(frames: list[tuple[float, float | None]], design: CurvatureGaitDesign) -> bool:
    """Does a frame of the turn window read at (or beyond) the shrink onset?"""
    lo, hi = design.windows[2]
    bottom = float(design.static_map[1][0]) + 0.5
    return any(
        r is not None
        and lo - 1e-9 <= p <= hi + 1e-9
        and equivalent_temperature(r, *design.static_map) <= bottom
        for p, r in frames
    )


def extrapolated_turn(
    frames: list[tuple[float, float | None]],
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
    frames: list[tuple[float, float | None]],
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
        Largest plan change per update [s, -, s].
    lower, upper : ndarray (3,)
        Bounds of the plan.
    learn_from : int
        First cycle learned from (0: the first).
    wait : float
        How long after a cycle ends it is evaluated [s] (the camera's latency and a slot).
    guard_C : float
        Heater reading [°C] above which the heater is switched off (the never-exceed limit less
        a margin; inf for none).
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
    max_step: Array = field(default_factory=lambda: np.array([1.5, 0.4, 3.0]))
    lower: Array = field(default_factory=lambda: np.zeros(3))
    upper: Array = field(default_factory=lambda: np.ones(3))
    learn_from: int = 0
    wait: float = 0.45
    guard_C: float = math.inf
    boost_deadband: float = 0.3
    early_cycles: int = 3
    early_warm_K: float = 0.1
    slow_tau: float = math.nan
    first_rise: float = math.nan
    hold_reading: float = math.nan
    ambient: float = math.nan
    start_ratio: float = math.nan
    boost_fraction: float = math.nan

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


@dataclass
class CurvatureGait:
    """A fixed-period gait whose schedule the camera's frames correct once per cycle.

    The :class:`~controllers.Controller` protocol plus ``observe_curvature`` (the harness feeds
    it the curvature sensor's frames).  Build it with :func:`design_curvature_gait`.

    Attributes
    ----------
    design : CurvatureGaitDesign
    name : str
        Label in reports.
    learning : bool
        False: run the nominal plan every cycle (the design's own recordings).
    plan : ndarray (3,)
        The plan the next cycles run [s, -, s].
    history : list of dict
        Per evaluated cycle: ``t`` [s], ``cycle``, the errors ``boost``, ``hold``, ``turn`` [-]
        (NaN: not measured) and the plan after the update.
    """

    design: CurvatureGaitDesign
    name: str = "curvature"
    learning: bool = True
    sample_time: float = 0.5
    cycle_starts: list[float] = field(default_factory=list)
    plan: Array = field(default_factory=lambda: np.zeros(3))
    history: list[dict[str, float]] = field(default_factory=list)
    _plans: list[Array] = field(default_factory=list, repr=False)
    _frames: list[tuple[float, float | None]] = field(default_factory=list, repr=False)
    _next: int = 0
    _updates: int = 0
    gain_ratio: float = 1.0
    boost_offset: float = 0.0
    _boost_updates: int = 0
    _last_turn: float = 0.0
    #: with ``learning`` off, cycle k runs ``scripted[k]`` where given (the design's probes)
    scripted: dict[int, Array] = field(default_factory=dict, repr=False)
    _first_readings: list[tuple[float, float]] = field(default_factory=list, repr=False)

    def __post_init__(self) -> None:
        self.sample_time = self.design.slot
        self.reset()

    @property
    def period_s(self) -> float:
        """Gait period [s]."""
        return self.design.period

    @property
    def heating_time(self) -> float:
        """Heating length of the current plan [s]."""
        return float(self.plan[2])

    def reset(self) -> None:
        """Start a new run: the nominal plan, nothing learned, no frames."""
        self.plan = self.design.plan.copy()
        self.cycle_starts, self.history, self._plans, self._frames = [], [], [], []
        self._next = 0
        self._updates = 0
        self.gain_ratio = 1.0
        self.boost_offset = 0.0
        self._boost_updates = 0
        self._last_turn = 0.0
        self._first_readings = []

    def observe_curvature(self, t: float, radius_mm: float | None) -> None:
        """Keep a frame: taken at ``t`` [s], radius [mm] (inf: flat; None: lost)."""
        r = None if radius_mm is None or math.isnan(radius_mm) else float(radius_mm)
        self._frames.append((float(t), r))

    def step(self, t: float, measurement: float | None) -> float:
        """Duty [-] for the slot starting at ``t`` [s]; ``measurement`` [°C] only guards."""
        d = self.design
        if not self.cycle_starts or t >= self.cycle_starts[-1] + d.period - 1e-9:
            self.cycle_starts.append(float(t))
            plan = self.plan.copy()
            if len(self.cycle_starts) == 1:
                plan[0] = d.first_boost_end
            k = len(self.cycle_starts) - 1
            if not self.learning and k in self.scripted:
                plan = self.scripted[k].copy()
            self._plans.append(plan)
        if len(self.cycle_starts) <= 2 and measurement is not None:
            self._first_readings.append((float(t), float(measurement)))
        if self.learning:
            self._learn(t)
        # the plan of this cycle as it stands after the update (its boost is not over yet)
        plan = self._plans[-1]
        duty = plan_duty(t - self.cycle_starts[-1], d.slot, plan)
        if measurement is not None and measurement > d.guard_C:
            duty = 0.0
        return duty

    def _learn(self, t: float) -> None:
        """Evaluate every cycle whose next onset's frame has arrived by ``t`` [s]."""
        d = self.design
        starts = self.cycle_starts
        while self._next + 1 < len(starts) and t >= starts[self._next + 1] + d.wait:
            i = self._next
            self._next += 1
            if i >= d.learn_from:
                self._update(i)
            keep_from = starts[self._next]
            self._frames = [f for f in self._frames if f[0] >= keep_from - 1e-9]

    def errors(self, i: int) -> Array:
        """Cycle ``i``'s (boost, hold, turn) errors [-] (NaN: too few frames)."""
        start = self.cycle_starts[i]
        frames = [(ft - start, r) for ft, r in self._frames if start - 1e-9 <= ft]
        return cycle_errors(frames, self._plans[i], self.design)

    def _jacobian(self, i: int) -> Array:
        """The design's response, scaled to this strip.

        The duty column by the heating gain the thermometer saw in the first cycle
        (:meth:`_first_gain`), the turn row by the cooling rate the camera saw before the turn.
        """
        d = self.design
        jacobian = d.jacobian.copy()
        jacobian[:, 1] *= self.gain_ratio
        start = self.cycle_starts[i]
        frames = [(ft - start, r) for ft, r in self._frames if start - 1e-9 <= ft]
        rate = cooling_rate(frames, (float(d.windows[3][0]), float(d.windows[3][1])), d.static_map)
        if rate is not None and d.cooling_rate < 0:
            # the turn follows the heating end (and the boost's end) as fast as this strip
            # cools there; the hold's share in the turn is the hold's own response
            jacobian[2, [0, 2]] *= float(np.clip(rate / d.cooling_rate, 0.5, 2.5))
        return jacobian

    def _first_gain(self) -> float | None:
        """The first cycle's heating rise over the nominal strip's, from the thermometer.

        The rise of the mean reading over the last 2 s of the first heating above the first
        reading (the heater-off strip: ambient plus the bias, which cancels), against the same
        on the nominal strip: the strip's K per W relative to the design (convection, heater
        capability, ambient do not change the hold's temperature, only the power it needs).
        """
        d = self.design
        if not self._first_readings or not math.isfinite(d.first_rise):
            return None
        heat_end = float(self._plans[0][2])
        hold = [v for t, v in self._first_readings if heat_end - 2.0 - 1e-9 <= t < heat_end]
        if not hold:
            return None
        rise = float(np.mean(hold)) - self._first_readings[0][1]
        return float(np.clip(rise / d.first_rise, 0.5, 2.0))

    def _second_gain(self) -> float | None:
        """The strip's heater-plane kelvin per duty over the nominal's, from the second hold.

        The second cycle's hold is close to its steady state (the first started cold, with a
        slower strip further from it): the mean reading over its last 2 s above the first
        reading, per unit of its hold duty, against the nominal orbit's.
        """
        d = self.design
        if len(self.cycle_starts) < 2 or not self._first_readings:
            return None
        start, plan = self.cycle_starts[1], self._plans[1]
        end = start + float(plan[2])
        hold = [v for t, v in self._first_readings if end - 2.0 - 1e-9 <= t < end]
        if not hold or plan[1] <= 0 or not d.hold_reading > d.ambient:
            return None
        per_duty = (float(np.mean(hold)) - self._first_readings[0][1]) / float(plan[1])
        nominal = (d.hold_reading - d.ambient) / float(d.plan[1])
        return float(np.clip(per_duty / nominal, 0.5, 2.0))

    def _asked(self, i: int, error: Array) -> Array:
        """The plan cycle ``i``'s errors ask for (before the gain schedule)."""
        d = self.design
        base = self._plans[i]
        if i == 0 and (ratio := self._first_gain()) is not None:
            # the first cycle started cold: its hold duty from the thermometer's gain, its
            # heating end from the turn with the duty's effect on it
            self.gain_ratio = ratio
            jacobian = self._jacobian(i)
            asked = base.copy()
            # the hold's rise above this room (the first reading) over the nominal one
            room = (d.hold_reading - self._first_readings[0][1]) / (d.hold_reading - d.ambient)
            asked[1] = float(np.clip(d.plan[1] * room / ratio, d.lower[1], d.upper[1]))
            if math.isfinite(error[2]):
                turn = error[2] + jacobian[2, 1] * (asked[1] - base[1])
                step = float(np.clip(-turn / jacobian[2, 2], -d.max_step[2], d.max_step[2]))
                asked[2] = float(np.clip(base[2] + step, d.lower[2], d.upper[2]))
            return asked
        if i == 1 and (ratio := self._second_gain()) is not None:
            self.gain_ratio = ratio
        step = plan_step(self._jacobian(i), error, base, d.lower, d.upper, d.max_step)
        return base + step

    def _boost_step(self, i: int, error: Array) -> float:
        """Move the boost offset from cycle ``i``'s boost error [K]; the change [s].

        The boost end follows the hold duty (:meth:`CurvatureGaitDesign.boost_end`) plus an
        offset learned from the boost's level against the hold's (a strip that overshoots
        gets a shorter boost; never a longer one), once the hold is near its aim (before, the boost's level says
        more about the hold than about the boost) and only beyond ``boost_deadband``.
        """
        d = self.design
        e = float(error[0])
        if i < 1 or not math.isfinite(e) or abs(e) < d.boost_deadband or abs(error[1]) > 1.0:
            return 0.0
        self._boost_updates += 1
        g = max(d.gain, 1.0 / self._boost_updates)
        step = g * float(np.clip(-e / d.jacobian[0, 0], -d.max_step[0], d.max_step[0]))
        # only ever shorter than the rule's: a boost that falls short costs the hold a little
        # time, one that overshoots puts the small-radius edge at its end
        new = min(0.0, self.boost_offset + step)
        step, self.boost_offset = new - self.boost_offset, new
        return step

    def _update(self, i: int) -> None:
        """Move the plan from cycle ``i``'s errors (see the module docstring)."""
        d = self.design
        error = self.errors(i)
        boost_step = self._boost_step(i, error)
        error[0] = math.nan
        big = np.isfinite(error) & (np.abs(error) > d.restart)
        self._updates = 1 if np.any(big) or i == 0 else self._updates + 1
        g = max(d.gain, 1.0 / self._updates)
        # the next cycle starts where this one turned: its share of this turn error is on top
        # of what the plan gives, and the share of the previous turn's is not the plan's doing
        turn = float(error[2]) if math.isfinite(error[2]) else 0.0
        target = error.copy()
        target[1:] += d.carry[1:] * (turn - self._last_turn)
        target[1:] += d.jacobian[1:, 0] * boost_step  # what the boost's change will do
        if i < d.early_cycles:
            # the first corrections overshoot more often to the cold side than to the warm:
            # aim their turns a little warmer
            target[2] -= d.early_warm_K
        self._last_turn = turn
        asked = self._asked(i, target)
        # a running mean of the plans each cycle asks for (deadbeat while the error is large)
        new = np.clip(self.plan + g * (asked - self.plan), d.lower, d.upper)
        new[0] = float(np.clip(d.boost_end(float(new[1])) + self.boost_offset, d.lower[0], new[2]))
        self.plan = new
        if i + 1 < len(self._plans):  # the cycle in progress runs the new plan from here on
            self._plans[i + 1] = new.copy()
        self.history.append(
            {
                "t": self.cycle_starts[i + 1], "cycle": float(i),
                "hold": float(error[1]), "turn": float(error[2]), "gain_ratio": self.gain_ratio,
                "boost_end": float(new[0]), "hold_duty": float(new[1]), "heat_end": float(new[2]),
            }
        )  # fmt: skip


def _cycle_frames(
    run: Any, start: float, design: CurvatureGaitDesign
) -> list[tuple[float, float | None]]:
    """A run's frames from ``start`` [s] to two slots past the period, as phases [s]."""
    t, r = run.frames[:, 0], run.frames[:, 1]
    sel = (t >= start - 1e-9) & (t <= start + design.period + 2 * design.slot - 0.1)
    return [(float(a - start), float(b)) for a, b in zip(t[sel], r[sel], strict=True)]


def _probe(
    plant: Plant, design: CurvatureGaitDesign, plan: Array, spec: GaitSpec, cycles: int
) -> tuple[Array, Array]:
    """The errors of a cycle run on ``plan`` after an orbit of the nominal one, and the next's.

    Cycle ``cycles − 2`` runs ``plan``, the others the nominal plan; returns the
    :func:`cycle_errors` of that cycle and of the following (nominal) one.
    """
    k = cycles - 2
    fixed = CurvatureGait(design, learning=False, scripted={k: plan})
    run = simulate_closed_loop(
        plant.scene, fixed, duration=cycles * design.period + 2 * design.slot, spec=spec,
        curvature_sensor=CurvatureSensor(50.0),
    )  # fmt: skip
    starts = fixed.cycle_starts
    now = cycle_errors(_cycle_frames(run, starts[k], design), plan, design)
    after = cycle_errors(_cycle_frames(run, starts[k + 1], design), design.plan, design)
    return now, after


def _orbit(
    plant: Plant, design: CurvatureGaitDesign, plan: Array, spec: GaitSpec, cycles: int
) -> tuple[list[tuple[float, float | None]], Array]:
    """The last cycle of ``plan`` run every cycle on the nominal strip.

    Returns (frames as (phase [s], radius [mm]), the cycle's (min, max) radius [mm]); the
    nominal strip is the harness's true plant of the design scene, watched by an ideal camera
    at 50 frames/s, the run two slots longer than ``cycles`` periods so that the next onset's
    frame closes the last cycle.
    """
    fixed = CurvatureGait(dataclasses.replace(design, plan=plan), learning=False)
    run = simulate_closed_loop(
        plant.scene,
        fixed,
        duration=cycles * design.period + 2 * design.slot,
        spec=spec,
        curvature_sensor=CurvatureSensor(50.0),
    )
    assert run.frames is not None
    last = run.cycles[-1]
    extremes = np.array([last.min_radius_mm, last.max_radius_mm])
    return _cycle_frames(run, last.start, design), extremes


def _statistics(frames: list[tuple[float, float | None]], plan: Array, windows: Array) -> Array:
    """Mean log radius [log mm] over the boost, hold and turn windows of one cycle."""
    out = np.empty(3)
    anchors = (plan[0], plan[2], 0.0)
    for k in range(3):
        lo, hi = anchors[k] + windows[k][0], anchors[k] + windows[k][1]
        vals = [math.log(min(r, _FLAT_MM)) for p, r in frames if r and lo - 1e-9 <= p <= hi + 1e-9]
        out[k] = float(np.mean(vals))
    return out


def _solve_plan(
    plant: Plant, design: CurvatureGaitDesign, spec: GaitSpec, aims: Array, cycles: int
) -> Array:
    """Newton on the nominal orbit: min radius, max radius and boost level on their aims.

    ``aims`` = (log min radius, log max radius, boost − hold window level) [log mm, -].
    """
    steps = np.array([0.1, 0.01, 0.1])

    def residual(plan: Array) -> Array:
        frames, extremes = _orbit(plant, design, plan, spec, cycles)
        stats = _statistics(frames, plan, design.windows)
        return np.array([math.log(extremes[0]), math.log(extremes[1]), stats[0] - stats[1]]) - aims

    plan = design.plan.copy()
    for _ in range(8):
        res = residual(plan)
        if np.all(np.abs(res) < 1e-4):
            return plan
        jac = np.empty((3, 3))
        for j in range(3):
            dp = np.zeros(3)
            dp[j] = steps[j]
            jac[:, j] = (residual(plan + dp) - res) / steps[j]
        plan = plan - np.linalg.solve(jac, res)
    raise ValueError(f"the curvature gait's nominal plan did not converge (residual {res})")


def design_curvature_gait(
    plant: Plant,
    *,
    spec: GaitSpec | None = None,
    margin: tuple[float, float] = (0.02, 0.015),
    boost_level: float = 0.02,
    gain: float = 0.3,
    cycles: int = 5,
) -> CurvatureGait:
    """Design the camera-run gait on the nominal model.

    Parameters
    ----------
    plant : Plant
        Nominal design plant; its scene is the nominal strip the orbit is recorded on.
    spec : GaitSpec, optional
        The control goal (default: the plant's scene).
    margin : (float, float)
        The nominal orbit's extremes sit this fraction inside the small and the large edge.
    boost_level : float
        The nominal boost ends when the radius is this fraction above the hold's end level
        (measured 0.5–2.5 s after it), so a strip that heats faster does not overshoot [-].
    gain : float
        Floor of the gain schedule, in (0, 1].
    cycles : int
        Cycles of each nominal recording (the last one is the orbit).

    Returns
    -------
    CurvatureGait

    Raises
    ------
    ValueError
        For a gain outside (0, 1], a goal without a band, or a nominal plan that does not
        converge.
    """
    if not 0.0 < gain <= 1.0:
        raise ValueError(f"gain must lie in (0, 1], got {gain!r}")
    resolved = GaitSpec.resolve(plant.scene, spec)
    lo_mm, hi_mm = resolved.require_band()
    period, slot = resolved.period, resolved.slot
    windows = np.array(
        [[0.5, 2.5], [-2.0, 0.0], [period - 0.15, period + 0.15], [period - 1.05, period - 0.05]]
    )
    limit = resolved.temperature_limit - 5.0 if resolved.has_temperature_limit else math.inf
    upper = np.array([period - 2 * slot, 1.0, period - 2 * slot])
    lower = np.array([slot, 0.0, 2 * slot])
    guess = np.array([3.0, 0.55, 0.8 * period])
    design = CurvatureGaitDesign(
        period=period, slot=slot, plan=guess, first_boost_end=guess[0] + 2.0,
        phase=np.array([0.0, period]), temperature=np.zeros(2), static_map=_static_map(plant),
        jacobian=np.eye(3),
        windows=windows, gain=gain, lower=lower, upper=upper, guard_C=limit,
    )  # fmt: skip
    aims = np.array(
        [math.log(lo_mm * (1 + margin[0])), math.log(hi_mm * (1 - margin[1])), boost_level]
    )
    plan = _solve_plan(plant, design, resolved, aims, cycles)
    frames, _ = _orbit(plant, design, plan, resolved, cycles)
    phase = np.array([p for p, _ in frames])
    design = dataclasses.replace(
        design,
        plan=plan,
        phase=phase,
        temperature=np.array([equivalent_temperature(r, *design.static_map) for _, r in frames]),
        cooling_rate=cooling_rate(frames, tuple(windows[3]), design.static_map) or math.nan,
    )
    design = _boost_rule(plant, design)
    design = dataclasses.replace(design, first_boost_end=_first_boost(plant, design, resolved))
    rise, hold_reading = _first_rise(plant, design, resolved, cycles)
    design = dataclasses.replace(
        design,
        first_rise=rise,
        hold_reading=hold_reading,
        ambient=float(plant.scene.environment.ambient),
    )
    jacobian, carry = _jacobian(plant, design, resolved, cycles)
    design = dataclasses.replace(design, jacobian=jacobian, carry=carry)
    return CurvatureGait(design)


def _static_map(plant: Plant, points: int = 200) -> tuple[Array, Array]:
    """The nominal steady states' (curvature [1/m], heater temperature [°C]), curvature rising.

    Powers from 0 to twice the one that holds the design's temperature limit (or 150 °C); the
    part below the shrink onset (no curvature change) is dropped, so the map is invertible.
    """
    model = ModalModel(plant)
    unit = float(model.outputs(model.steady_state(1.0), 1.0).T_heater[0]) - model.ambient
    powers = np.linspace(0.0, 2.0 * (150.0 - model.ambient) / unit, points)
    states = np.array([model.steady_state(p) for p in powers])
    out = model.outputs(states, powers)
    kappa, temps = np.asarray(out.curvature), np.asarray(out.T_heater)
    # from the last state still at the flat strip's curvature on, strictly rising
    start = int(np.flatnonzero(kappa <= kappa[0] + 1e-9)[-1])
    kappa, temps = kappa[start:], temps[start:]
    rising = np.concatenate([[True], np.diff(kappa) > 0])
    return kappa[rising], temps[rising]


def _boost_rule(
    plant: Plant, design: CurvatureGaitDesign, tau_factor: float = 3.0
) -> CurvatureGaitDesign:
    """Fit :meth:`CurvatureGaitDesign.boost_end` to the nominal plan's boost.

    The start ratio is the nominal orbit's equivalent temperature rise above ambient at the
    onset over that at the heating end; the fraction makes the rule return the nominal boost
    end at the nominal hold duty.
    """
    model = ModalModel(plant)
    # a longer time constant than the slow mode's shortens the boosts of the strips that need
    # a high hold duty (more convection, a colder room): they overshot with the mode's own
    tau = tau_factor / float(model.rates[0])
    ambient = model.ambient
    onset = float(np.interp(0.0, design.phase, design.temperature))
    hot = float(np.interp(design.plan[2], design.phase, design.temperature))
    r0 = (onset - ambient) / (hot - ambient)
    room = 1.0 / float(design.plan[1]) - r0
    fraction = room * (1.0 - math.exp(-float(design.plan[0]) / tau)) / (1.0 - r0)
    return dataclasses.replace(design, slow_tau=tau, start_ratio=r0, boost_fraction=fraction)


def _jacobian(
    plant: Plant, design: CurvatureGaitDesign, spec: GaitSpec, cycles: int
) -> tuple[Array, Array]:
    """One cycle's response to its plan, and what a turn error carries into the next cycle.

    Central differences of :func:`_probe`: the errors of the perturbed cycle give
    d(errors)/d(plan) (the start state nominal), those of the following nominal cycle per kelvin
    of the perturbed cycle's turn error (the heating end's probe) the carry-over [-].
    """
    steps = np.array([0.2, 0.02, 0.2])
    jac = np.empty((3, 3))
    carry = np.zeros(3)
    for j in range(3):
        outs = []
        for sign in (1.0, -1.0):
            plan = design.plan.copy()
            plan[j] += sign * steps[j]
            plan[0] = design.boost_end(float(plan[1])) if j == 1 else plan[0]
            outs.append(_probe(plant, design, plan, spec, cycles))
        jac[:, j] = (outs[0][0] - outs[1][0]) / (2 * steps[j])
        if j == 2:
            carry = (outs[0][1] - outs[1][1]) / (outs[0][0][2] - outs[1][0][2])
    return jac, carry


def _first_rise(
    plant: Plant, design: CurvatureGaitDesign, spec: GaitSpec, cycles: int
) -> tuple[float, float]:
    """The nominal readings: the first cycle's rise [K] (the mean over its last 2 s of heating
    less the reading at t = 0) and the orbit's mean over the same window [°C]."""
    fixed = CurvatureGait(design, learning=False)
    run = simulate_closed_loop(plant.scene, fixed, duration=cycles * design.period, spec=spec)
    t, reading = run.t_measured, run.measured
    end = float(design.plan[2])
    first = (t >= end - 2.0 - 1e-9) & (t < end)
    last = (t >= end - 2.0 - 1e-9 + fixed.cycle_starts[-1]) & (t < end + fixed.cycle_starts[-1])
    return float(np.mean(reading[first]) - reading[0]), float(np.mean(reading[last]))


def _first_boost(plant: Plant, design: CurvatureGaitDesign, spec: GaitSpec) -> float:
    """The first cycle's boost end [s]: its boost error on the nominal strip is zero.

    The first cycle starts from the heater-off state, so it needs a longer boost to reach the
    orbit; a secant search on the first cycle's boost error.
    """

    def boost_error(first: float) -> float:
        trial = dataclasses.replace(design, first_boost_end=first)
        fixed = CurvatureGait(trial, learning=False)
        run = simulate_closed_loop(
            plant.scene, fixed, duration=design.period, spec=spec,
            curvature_sensor=CurvatureSensor(50.0),
        )  # fmt: skip
        assert run.frames is not None
        frames = [(float(t), float(r)) for t, _, r in run.frames]
        plan = design.plan.copy()
        plan[0] = first
        return float(cycle_errors(frames, plan, design)[0])

    a, b = design.plan[0], design.plan[0] + 3.0
    fa, fb = boost_error(a), boost_error(b)
    for _ in range(12):
        if abs(fb) < 1e-4 or fb == fa:
            break
        a, b, fa = b, b - fb * (b - a) / (fb - fa), fb
        b = float(min(design.upper[2] - 1.0, max(design.plan[0], b)))
        fb = boost_error(b)
    return float(b)
