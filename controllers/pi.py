"""PI feedback on the heater temperature, designed with python-control, and a PI-driven gait.

:func:`design_pi` places the crossover and phase margin of a discrete PI on the sampled thermal
plant (power → heater-plane temperature, ZOH at the control slot) and verifies both with
``control.stability_margins`` (the gain margin from the phase crossovers at ω > 0,
:func:`discrete_gain_margin`).  :class:`PIController` adds back-calculation anti-windup against
0 … P_max and setpoint weighting (less overshoot on set-point steps).

:class:`PIGait` turns it into a gait: each cycle boosts, then *holds* the heater temperature at
the value whose profile gives the small-radius band edge (the reference comes from the curvature
target through the inverse static map, the hold power is its feedforward, and integral action
makes the hold exact whatever h, ambient or P_max are), then cools with the heater off.  By
default the cooling ends at the cold aim, which a *cold hold* keeps until the period ends
(:mod:`controllers.cold_hold`): the large-radius edge is then regulated within the cycle, and the
heat time is corrected once per cycle by the hold's length.  Without the hold (``cold_hold=0``)
the cooling runs to the period end and its length, which sets the large-radius edge, is corrected
once per cycle from the measured cooling curve.  The loop design itself is in
:mod:`controllers.pi_loop` (re-exported here).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq

from plant import Plant, radius_mm

from .actuators import Heater
from .cold_hold import ColdHoldPoint, ColdHoldRegression, cold_hold_point
from .design_model import ModalModel
from .estimator import CoolingLog, EstimatorSettings, ModalKalmanFilter, fit_trough
from .feedforward import Infeasible, power_limit, static_inverse
from .goal import GaitSpec
from .pi_loop import PIController, PIGains, PISpec, design_pi, discrete_gain_margin

__all__ = [
    "PIController",
    "PIGains",
    "PIGait",
    "PIGaitTargets",
    "PISpec",
    "design_pi",
    "design_pi_gait",
    "discrete_gain_margin",
    "fit_trough",
    "pi_gait_targets",
]


@dataclass(frozen=True)
class PIGaitTargets:
    """The nominal orbit a :class:`PIGait` is designed on (fixed at design time).

    Attributes
    ----------
    T_hot : float
        Hold setpoint: the sampled heater temperature whose PWM ripple dips to the small-radius
        target [°C].
    power_hot : float
        Hold power, the PI's feedforward [W].
    T_boost : float
        Heater temperature at which the full-power boost ends [°C].
    T_trough : float
        Nominal heater temperature at the end of cooling [°C].
    trough_sensitivity : float
        d(trough temperature)/d(heat time) on the nominal orbit [K/s].
    heat_time : float
        Nominal heating time per cycle [s].
    cold : ColdHoldPoint or None
        The cold hold's aim (``T_trough`` is then its temperature), ``None`` without a cold hold.
    """

    T_hot: float
    power_hot: float
    T_boost: float
    T_trough: float
    trough_sensitivity: float
    heat_time: float
    cold: ColdHoldPoint | None = None


@dataclass
class PIGait:
    """Gait controller: boost, PI hold at the hot edge, heater off to the period end.

    Every cycle of fixed ``period`` has three phases:

    1. *boost*: full power until the heater temperature reaches ``targets.T_boost``, the value at
       which, on the nominal orbit, the slowest mode is 95 % of the way to its hold value (the
       fast, local part of the heater temperature hardly depends on h or ambient, so the
       threshold carries over to a mismatched strip; the model predicts the rise within a slot,
       so the boost can end inside one);
    2. *hold*: the PI, with the hold power as feedforward, keeps the measured heater temperature
       at ``targets.T_hot`` until ``heat_time``;
    3. *cool*: heater off until the period ends.

    Once per cycle the trough (fitted by :class:`~controllers.estimator.CoolingLog` to the last
    ``cooling.samples`` cooling readings, default 6) is compared with its nominal value and
    ``heat_time`` is corrected by an integral law whose sensitivity is the design value refined
    by a secant estimate (kept within ×0.5…2), so slower or faster cooling of the real strip
    moves the on/off split instead of the band edge.  The secant is taken only through a heat-time
    step larger than :attr:`secant_step` (0.25 s): through the small steps of a noisy strip it
    measured mostly noise (on the nominal strip at 0.3 K the learnt sensitivity ended at 1.4× the
    design value, median over 48 seeds, which biased the first evaluated cycles).  The gain is 1
    for the first :attr:`deadbeat_troughs` corrections and after such a large step, then
    max(:attr:`trough_gain`, 1/n): a running mean of the heat time the strip needs.

    Within a cycle the heating ends early or late by what the hold's own power excursions will
    do to the trough (from cycle :attr:`excursion_from` on, counted from 0): the model, driven by
    the difference between the power the PI applied in each hold slot and that slot's running
    mean over the past cycles (weight max(:attr:`profile_gain`, 1/n), deadbeat for the first),
    predicts the trough's deviation, and :attr:`excursion_weight` of it, over the trough
    sensitivity, moves the end of heating (by at most two slots past ``heat_time``), decided
    once, one slot before the planned end.  The PI reacts to the sensor's noise; the power it
    applied is known exactly, so that part of the noise no longer reaches the cold edge.
    (Measured on noise seeds 0–47 at 0.3 K: 40 of 48 runs keep the band, 32 with neither
    change; weight 1 lets h × 0.75 miss its cold edge.)

    An outer loop (:class:`~controllers.curvature_loop.CurvatureLoop`) moves the aims with
    :meth:`retarget`: ``shift_hot`` [K] is added to the hold setpoint and the boost threshold,
    ``shift_cold`` [K] to the trough target; ``trough_error`` is the last cycle's (time [s],
    measured trough − nominal target ``targets.T_trough`` [K], without the shift).

    With a *cold hold* (``cold_hold`` > 0 [s], :mod:`controllers.cold_hold`) the cooling ends
    when the heater plane reaches the cold aim (``targets.T_trough``) and :attr:`cold` holds it
    there until the period ends; ``heat_time`` is then corrected once per cycle by the hold's
    length against ``cold_hold`` (same gains as the trough law), or from the trough if the aim
    was not reached, and the excursion compensation is off (the hold regulates the trough).

    Use :func:`design_pi_gait` to build it.
    """

    pi: PIController
    estimator: ModalKalmanFilter
    model: ModalModel
    targets: PIGaitTargets
    period: float
    power_max: float
    heater: Heater
    sample_time: float = 0.5
    trough_gain: float = 0.2
    deadbeat_troughs: int = 2
    name: str = "pi"
    cycle_starts: list[float] = field(default_factory=list)
    heat_time: float = 0.0
    sensitivity: float = 1.0
    boosting: bool = False
    history: list[dict[str, float]] = field(default_factory=list)
    cooling: CoolingLog = field(default_factory=lambda: CoolingLog(samples=6))
    shift_hot: float = 0.0
    shift_cold: float = 0.0
    trough_error: tuple[float, float] | None = None  # (t [s], trough − targets.T_trough [K])
    excursion_weight: float = 0.7
    profile_gain: float = 0.2
    secant_step: float = 0.25
    excursion_from: int = 2
    cold_hold: float = 0.0
    cold: ColdHoldRegression | None = None
    _end: float | None = field(default=None, repr=False)
    _averaged: int = field(default=0, repr=False)
    _retargeted: bool = False
    _excursion: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0), repr=False)
    _profile: dict[int, float] | None = field(default=None, repr=False)
    _profile_cycles: int = field(default=0, repr=False)
    _hold_powers: list[tuple[int, float]] = field(default_factory=list, repr=False)
    _heating_done: bool = field(default=False, repr=False)

    @property
    def heating_time(self) -> float:
        """Heating length of the current cycle [s] (boost and hold)."""
        return self.heat_time

    def retarget(self, hot: float, cold: float) -> None:
        """Move the hot aim by ``hot`` [K] and the trough target by ``cold`` [K], at once.

        The hold setpoint and the boost threshold move by ``hot``; the heating time steps by
        the change of the trough it needs — ``cold`` less the trough's nominal share of the hold
        change, (T_trough − ambient) / (T_hot − ambient) of ``hot`` (the thermal part is linear in
        the rise above ambient) — over the trough sensitivity, so the inner integral law does
        not have to learn the new targets.

        Parameters
        ----------
        hot, cold : float
            Added to the hot aim and the trough target [K].
        """
        t = self.targets
        share = (t.T_trough - self.model.ambient) / (t.T_hot - self.model.ambient)
        if self._profile is not None:
            # the hold power is linear in the hold's rise above ambient: the learned per-slot
            # powers move with the aim, so the new hold power is not taken for an excursion
            rise = t.T_hot + self.shift_hot - self.model.ambient
            scale = (rise + hot) / rise
            self._profile = {j: p * scale for j, p in self._profile.items()}
        self.shift_hot += hot
        self.shift_cold += cold
        self._retargeted = True
        limit = self.period - 2 * self.sample_time
        heat = self.heat_time + (cold - share * hot) / self.sensitivity
        self.heat_time = float(min(limit, max(2 * self.sample_time, heat)))

    def reset(self) -> None:
        """Start a new run from ambient."""
        self.shift_hot = self.shift_cold = 0.0
        self.trough_error = None
        self._retargeted = False
        self.estimator.reset()
        self.pi.reset()
        self.cycle_starts = []
        self.heat_time = self.targets.heat_time
        self.sensitivity = self.targets.trough_sensitivity
        self.boosting = False
        self.history = []
        self.cooling.reset()
        self._excursion = np.zeros(self.model.n_states)
        self._profile, self._profile_cycles = None, 0
        self._hold_powers, self._heating_done = [], False
        self._averaged = 0
        if self.cold is not None:
            self.cold.reset()

    def _update_profile(self) -> None:
        """Fold the ended cycle's hold powers into the per-slot running mean [W]."""
        k = len(self.cycle_starts)
        if self._hold_powers and k >= 2:  # the first cycle, from ambient, is left out
            self._profile_cycles = 1 if self._profile is None else self._profile_cycles + 1
            w = max(self.profile_gain, 1.0 / self._profile_cycles)
            old = self._profile or {}
            self._profile = {
                j: old.get(j, p) + w * (p - old.get(j, p)) for j, p in self._hold_powers
            }
        self._hold_powers, self._heating_done = [], False
        self._excursion = np.zeros(self.model.n_states)
        self._end = None

    def _trough_step_gain(self, k: int, big: bool) -> float:
        """Gain [-] of the heat-time correction after the ``k``-th trough.

        Full steps while the start-up error dominates (the first :attr:`deadbeat_troughs`
        corrections) and after a real change of the heat time (a step larger than
        :attr:`secant_step`: the start-up of a mismatched strip); otherwise max(``trough_gain``,
        1/n) over the n troughs since the last full step, a running mean of the heat time the
        strip needs, so one trough's noise is not passed whole to the next cycle.
        """
        if k <= self.deadbeat_troughs + 1 or big:
            self._averaged = 1
            return 1.0
        self._averaged += 1
        return max(self.trough_gain, 1.0 / self._averaged)

    def _new_cycle(self, t: float) -> None:
        self._update_profile()
        k = len(self.cycle_starts)  # troughs seen so far; the first follows a start from ambient
        trough = self.cooling.trough()
        if self.cold is not None:
            self._cold_cycle_end(t, k, trough)
        elif k >= 2 and trough is not None:
            self.trough_error = (t, trough - self.targets.T_trough)
            error = trough - (self.targets.T_trough + self.shift_cold)
            last = self.history[-1] if self.history else None
            if self._retargeted:
                last = None  # the trough also moved with the aims: no secant through it
                self._retargeted = False
            step_made = 0.0 if last is None else self.heat_time - last["heat_time_before"]
            big = last is not None and abs(step_made) > self.secant_step
            if big and last is not None:
                secant = (trough - last["trough"]) / step_made
                nominal = self.targets.trough_sensitivity
                self.sensitivity = float(np.clip(secant, 0.5 * nominal, 2.0 * nominal))
            gain = self._trough_step_gain(k, big)
            before = self.heat_time
            limit = self.period - 2 * self.sample_time
            step = gain * error / self.sensitivity
            self.heat_time = float(min(limit, max(2 * self.sample_time, before - step)))
            self.history.append(
                {"t": t, "trough": trough, "heat_time_before": before, "heat_time": self.heat_time}
            )
        self.cycle_starts.append(t)
        self.boosting = True
        self.cooling.clear()

    def step(self, t: float, measurement: float | None) -> float:
        """Duty for the slot starting at ``t`` [s].

        Parameters
        ----------
        t : float
            Slot start [s].
        measurement : float or None
            Heater reading [°C] at ``t`` (``None``: lost).

        Returns
        -------
        float
            Duty for the slot [-].
        """
        self.estimator.correct(measurement)
        slot = self.sample_time
        if self.cold is not None:
            self.cold.observe(measurement)
        if self.cycle_starts:
            # the heating may have ended later than planned (the excursion compensation)
            heat_end = max(self.cycle_starts[-1] + self.heat_time, self._end or -math.inf)
            if t >= heat_end + slot and not self._holding_cold():
                self.cooling.record(self.estimator, measurement, slot)
        if not self.cycle_starts or t >= self.cycle_starts[-1] + self.period - 1e-9:
            self._new_cycle(t)
        start = self.cycle_starts[-1]
        heat_end = start + self.heat_time
        reading = measurement if measurement is not None else self.estimator.T_heater
        if self.boosting and t >= heat_end:
            self.boosting = False  # never boost past the heating phase, whatever the estimate
        reference: float | None = None
        if self.boosting:
            duty = self._boost_duty(reading)
        elif not self._heating_done and t < heat_end + 2 * slot:
            duty, reference = self._hold_duty(t, reading)
        else:
            duty = self._cold_duty(t)
            self._heating_done = True
        duty = self.heater.quantise(duty)
        segments = self.heater.segments(duty, slot)
        m = self.model
        if reference is not None:
            zero = np.zeros_like(self._excursion)
            self._excursion = m.run(self._excursion, segments) - m.run(zero, [(slot, reference)])
        elif self._heating_done and self.cold is None:  # with a cold hold it is never read
            self._excursion = m.advance(self._excursion, slot, 0.0)
        if self.cold is not None:
            self.cold.predict_with(self.estimator, segments)  # both models' steps at once
        else:
            self.estimator.predict(segments)
        return duty

    def _holding_cold(self) -> bool:
        """Whether this cycle's cold hold has begun."""
        return self.cold is not None and self.cold.start is not None

    def _cold_duty(self, t: float) -> float:
        """Duty [-] after heating: off, or the cold hold's once the aim is crossed."""
        if self.cold is None:
            return 0.0
        aim = self.targets.T_trough + self.shift_cold
        return self.cold.duty(self.heater, t, self.sample_time, aim)

    def _cold_cycle_end(self, t: float, k: int, trough: float | None) -> None:
        """Correct the heat time by the ended cycle's cold-hold length against its aim.

        Not after the first cycle (from ambient) nor after one whose hold was planned on the
        bare model (nothing fitted yet: its hold length says nothing about the strip).  If the
        aim was not reached, a full step from the fitted trough plus the hold's length.
        """
        if self.cold is None:
            return
        blind = self.cold.fits == 0
        start = self.cold.end_cycle(k >= 2)
        if k < 2 or blind:
            return
        target = self.targets.T_trough + self.shift_cold
        if start is not None:
            end = self.cold.level()
            step = self._trough_step_gain(k, False) * (t - start - self.cold_hold)
        elif trough is not None:
            end = trough
            step = -(trough - target) / self.sensitivity - self.cold_hold
            self._averaged = 0
        else:
            return
        self.trough_error = (t, end - self.targets.T_trough)
        before = self.heat_time
        limit = self.period - 2 * self.sample_time
        self.heat_time = float(min(limit, max(2 * self.sample_time, before + step)))
        self.history.append(
            {"t": t, "trough": end, "heat_time_before": before, "heat_time": self.heat_time}
        )

    def _boost_duty(self, reading: float) -> float:
        """Full power until the model says the boost threshold is crossed within the slot [-]."""
        m, slot, hold = self.model, self.sample_time, self.targets
        x_full = m.advance(self.estimator.x[:-1], slot, self.power_max)
        rise = m.heater_at(x_full, self.power_max) - self.estimator.T_heater
        t_boost = hold.T_boost + self.shift_hot
        if rise > 0 and reading + rise > t_boost:
            frac = min(1.0, max(0.0, (t_boost - reading) / rise))
            self.boosting = False
            return frac + (1.0 - frac) * hold.power_hot / self.power_max
        return 1.0

    def _trough_deviation(self, excursion: NDArray[np.float64], cooling: float) -> float:
        """Heater-plane deviation [K] at the period end of ``excursion`` cooled for ``cooling``."""
        row, _ = self.model.heater_output
        return float(row @ self.model.advance(excursion, cooling, 0.0))

    def _hold_duty(self, t: float, reading: float) -> tuple[float, float | None]:
        """(duty [-], reference power [W] of the slot or ``None``) of a hold slot.

        The hold regulates the sensor itself (integral action averages its noise; the estimate
        only stands in for a lost sample).  From the third cycle on the heating ends when the
        planned end, moved by the predicted trough deviation of the power excursions, is reached.
        """
        slot, hold = self.sample_time, self.targets
        start = self.cycle_starts[-1]
        heat_end, end = start + self.heat_time, start + self.period
        power = self.pi.update(hold.T_hot + self.shift_hot, reading, hold.power_hot)
        j = round((t - start) / slot)
        self._hold_powers.append((j, power))
        duty = self.heater.quantise(power / self.power_max)
        early = len(self.cycle_starts) <= self.excursion_from
        if self._profile is None or early or self.cold is not None:
            duty *= min(1.0, max(0.0, (heat_end - t) / slot))
            self._heating_done = t + slot >= heat_end
            return duty, None
        reference = self._profile.get(j, power)
        if self._end is None and t + slot >= heat_end - 1e-9:
            # decided once per cycle, one slot ahead: a threshold checked every slot on a noisy
            # prediction would be crossed early on average
            moved = self.excursion_weight / self.sensitivity
            moved *= self._trough_deviation(self._excursion, end - t)
            self._end = min(heat_end - moved, heat_end + 2 * slot)
        if self._end is not None:
            duty *= min(1.0, max(0.0, (self._end - t) / slot))
            self._heating_done = t + slot >= self._end - 1e-9
        return duty, reference


def _hold_point(
    model: ModalModel, heater: Heater, slot: float, r_target: float, power_guess: float
) -> tuple[float, float]:
    """(hold power [W], sampled heater temperature [°C]) whose PWM ripple dips to ``r_target``.

    The PWM heater is fully on for part of each slot, so during a hold the radius ripples below
    its average; the hold is placed so that the ripple's minimum sits on the target, and the
    temperature setpoint is what the sensor reads at the slot starts.
    """

    def orbit(power: float) -> tuple[float, float]:
        if heater.pwm_period:
            segs = heater.segments(power / heater.power_max, slot)
        else:
            segs = [(slot, power)]
        x0 = model.periodic_start(segs)
        _, xs, ps = model.trajectory(x0, segs, 16, power_before=segs[-1][1])
        out = model.outputs(xs, ps)
        return float(np.min(radius_mm(out.curvature))), float(out.T_heater[0])

    if heater.pwm_period == 0.0:
        return power_guess, orbit(power_guess)[1]
    lo, hi = 0.7 * power_guess, min(heater.power_max, power_guess)
    power = brentq(lambda p: orbit(p)[0] - r_target, lo, hi, xtol=1e-9)
    return float(power), orbit(power)[1]


def _cooling_to_radius(
    model: ModalModel, x_hot: np.ndarray, power_max: float, r_target: float
) -> tuple[float, float]:
    """(heater temperature at the trough [°C], cooling time [s]) that peak the radius at target.

    After the heater comes back on the LCE top keeps cooling for a moment, so the radius peaks
    slightly after the trough; the cooling length is chosen so that this peak equals the target.
    """
    tau = 1.0 / float(model.rates[0])

    def peak_radius(t_cool: float) -> float:
        x_sw = model.advance(x_hot, t_cool, 0.0)
        _, xs, ps = model.trajectory(x_sw, [(2.0, power_max)], 40, power_before=0.0)
        return float(np.max(radius_mm(model.outputs(xs, ps).curvature)))

    hi = tau
    while peak_radius(hi) < r_target:
        hi *= 2.0
        if hi > 200 * tau:
            raise Infeasible(f"cooling never reaches {r_target:g} mm", (0.0, peak_radius(hi)))
    t_cool = brentq(lambda tc: peak_radius(tc) - r_target, 1e-6, hi, xtol=1e-6)
    x_sw = model.advance(x_hot, t_cool, 0.0)
    return float(model.outputs(x_sw, 0.0).T_heater[0]), float(t_cool)


def _boost_threshold(
    model: ModalModel, x_trough: np.ndarray, power_hot: float, power_max: float, fraction: float
) -> float:
    """Heater temperature [°C] at which the full-power boost from ``x_trough`` ends.

    That is when the slowest mode, rising at ``power_max`` [W], has covered ``fraction`` of its
    way to its value at the hold power ``power_hot`` [W].
    """
    mu, b = float(model.rates[0]), float(model.gain_per_watt[0])
    full = b * power_max / mu
    target = float(x_trough[0]) + fraction * (b * power_hot / mu - float(x_trough[0]))
    t_boost = math.log((full - float(x_trough[0])) / (full - target)) / mu
    x_boost = model.advance(x_trough, t_boost, power_max)
    return float(model.heater_temperature(x_boost, power_max)[0])


def pi_gait_targets(
    model: ModalModel,
    goal: GaitSpec,
    radii: tuple[float, float],
    boost_fraction: float = 0.95,
    cold_hold: float = 0.0,
) -> PIGaitTargets:
    """The nominal orbit of the PI gait whose extremes sit on ``radii`` (small, large) [mm].

    Parameters
    ----------
    model : ModalModel
        The nominal design model.
    goal : GaitSpec
        Gait period and slot [s], heater capability [W], PWM period [s], temperature limit [°C].
    radii : (float, float)
        The small (hot) and large (cold) radius the orbit's extremes sit on [mm].
    boost_fraction : float
        The boost ends when the slowest mode has covered this fraction of its way to its value
        at the hold power [-].
    cold_hold : float
        Length of the cold hold on the nominal orbit [s] (0: none, cooling to the period end).
        With a hold, ``T_trough`` is the heater-plane temperature whose PWM hold peaks at the
        large radius (:func:`~controllers.cold_hold.cold_hold_point`) and the heat time leaves
        the cooling to it and the hold.

    Returns
    -------
    PIGaitTargets
        Hold temperature [°C] and power [W], boost threshold and trough temperature [°C], the
        trough temperature's sensitivity to the heat time [K/s] and the heat time per period [s].

    Raises
    ------
    Infeasible
        If the hold needs more than the usable power, or cooling cannot fit the period.
    """
    r_lo, r_hi = radii
    slot, power_max, period = goal.slot, goal.power_max, goal.period
    limit = goal.temperature_limit if goal.has_temperature_limit else None
    p_lim = power_limit(model, power_max, limit)
    hot = static_inverse(model, 1e3 / r_lo)
    if hot.power_W > p_lim:
        steady = float(radius_mm(model.outputs(model.steady_state(p_lim), p_lim).curvature)[0])
        raise Infeasible(
            f"holding {r_lo:.4g} mm needs {hot.power_W:.4g} W, above the usable {p_lim:.4g} W",
            (steady, math.inf),
        )
    power_hot, t_hot = _hold_point(model, goal.heater(), slot, r_lo, hot.power_W)
    x_hot = model.steady_state(power_hot)
    t_trough, t_cool = _cooling_to_radius(model, x_hot, power_max, r_hi)
    if period - t_cool <= 2 * slot:
        raise Infeasible(
            f"cooling from {r_lo:.4g} to {r_hi:.4g} mm takes {t_cool:.3g} s, leaving no time to "
            f"heat within the {period:g} s period",
            (r_lo, r_hi),
        )
    # d(trough temperature)/d(heat time) = − cooling rate at the trough [K/s]
    delta = 1e-3
    earlier = float(model.outputs(model.advance(x_hot, t_cool - delta, 0.0), 0.0).T_heater[0])
    x_trough = model.advance(x_hot, t_cool, 0.0)
    sensitivity = (earlier - t_trough) / delta
    cold = None
    if cold_hold > 0:
        cold = cold_hold_point(model, goal.heater(), slot, r_hi, x_hot)
        t_trough, t_cool = cold.T_cold, cold.cool_time + cold_hold
        if period - t_cool <= 2 * slot:
            raise Infeasible(
                f"cooling to the cold hold and holding it {cold_hold:g} s take {t_cool:.3g} s, "
                f"leaving no time to heat within the {period:g} s period",
                (r_lo, r_hi),
            )
    return PIGaitTargets(
        T_hot=t_hot,
        power_hot=power_hot,
        T_boost=_boost_threshold(model, x_trough, power_hot, power_max, boost_fraction),
        T_trough=t_trough,
        trough_sensitivity=sensitivity,
        heat_time=period - t_cool,
        cold=cold,
    )


def _targets_with_hold(
    model: ModalModel,
    goal: GaitSpec,
    radii: tuple[float, float],
    boost_fraction: float,
    cold_hold: float,
) -> PIGaitTargets:
    """:func:`pi_gait_targets` with the cold hold, or without it if it does not fit."""
    try:
        return pi_gait_targets(model, goal, radii, boost_fraction, cold_hold)
    except Infeasible:
        if cold_hold <= 0:
            raise
        # a period too short for the hold (or no hold power that peaks at the cold target):
        # the gait without it, which says so by its zero cold_hold and targets.cold None
        return pi_gait_targets(model, goal, radii, boost_fraction, 0.0)


def design_pi_gait(
    plant: Plant,
    band_mm: tuple[float, float] | None = None,
    *,
    spec: GaitSpec | PISpec | None = None,
    loop: PISpec | None = None,
    margin: tuple[float, float] = (0.01, 0.015),
    boost_fraction: float = 0.95,
    estimator: EstimatorSettings | None = None,
    cold_hold: float = 2.0,
    cold_forget: float = 0.3,
    cold_prior: float = math.inf,
    **goal: Any,
) -> PIGait:
    """Design the PI gait on the nominal plant.

    The loop is designed for the slot (:func:`design_pi`), the nominal orbit aimed ``margin``
    inside the band (:func:`pi_gait_targets`), and the Kalman filter on the same model.

    Parameters
    ----------
    plant : Plant
        Nominal design plant: the loop, the hold point and the cooling length are designed on it.
    band_mm : (float, float), optional
        Radius band [mm] whose small edge the hold and whose large edge the cooling aim at
        (default: the goal's).
    spec : GaitSpec, optional
        The control goal: band, gait period [s], heater capability [W], PWM period and control
        slot [s], temperature limit [°C] that the hold must stay below (default: the plant's
        scene, :meth:`GaitSpec.from_scene`).  A :class:`PISpec` here is taken as ``loop`` (this
        keyword's former meaning).
    loop : PISpec, optional
        Loop specification (its sample time is replaced by the slot).  Default: 0.3 rad/s
        crossover, 60° phase margin — a slower hold than :class:`PISpec`'s default, because
        the hold's reaction to sensor noise sets the state at which cooling starts, and the
        cold-edge radius moves by about 5.5 mm per kelvin of trough on ``gait-default``
        (measured by moving the trough target by ±0.2 K: the cycles' largest radius went from
        28.03 to 25.90 mm).
    margin : (float, float)
        Aim this fraction inside the small and the large edge (noise and ripple headroom).
    boost_fraction : float
        How far the full-power boost takes the slowest mode towards its hold value (below 1,
        so a strip that heats faster than designed does not overshoot the small-radius edge).
    estimator : EstimatorSettings, optional
        Noise model of the Kalman filter (it predicts the boost's end and stands in for lost
        samples).
    cold_hold : float
        Length of the cold hold at the end of each cycle [s] (0: none, cooling to the period
        end; see :class:`PIGait`).  Default 2 s: at 0.3 K thermometer noise the band held on
        47 of 48 held-out noise seeds (33 of 48 without the hold), every mismatch case of
        ``experiments.cases.CASES`` kept.  If the hold does not fit the period (or no hold
        power peaks at the cold target) the gait is designed without it: its ``cold_hold`` is
        then 0 and ``targets.cold`` ``None``.
    cold_forget : float
        Per-cycle forgetting of the cold hold's output-error fit [-]
        (:class:`~controllers.cold_hold.ColdHoldRegression`).
    cold_prior : float
        Prior RMS effect of each term of that fit on a reading [K] (inf: plain least squares).
    **goal
        ``period``, ``power_max``, ``pwm_period`` or ``temperature_limit`` in place of the
        goal's (:meth:`~controllers.GaitSpec.resolve`).

    Returns
    -------
    PIGait
        The controller: the nominal orbit's targets (:func:`pi_gait_targets`: [°C], [W], [s]),
        the hold's PI controller and the Kalman filter on the design model.

    Raises
    ------
    Infeasible
        If the hold needs more than the usable power, or cooling cannot fit the period.
    ValueError
        If the goal has no band, or a cold-hold setting is out of range.
    """
    _check_cold_settings(cold_hold, cold_forget, cold_prior)
    if isinstance(spec, PISpec):
        loop, spec = spec, None
    resolved = GaitSpec.resolve(plant.scene, spec, band_mm=band_mm, **goal)
    band = resolved.require_band()
    model = ModalModel(plant)
    slot, power_max = resolved.slot, resolved.power_max
    base = loop or PISpec(crossover=0.3)  # the loop is designed for the slot
    gains = design_pi(plant, PISpec(base.crossover, base.phase_margin, slot))
    radii = (band[0] * (1 + margin[0]), band[1] * (1 - margin[1]))
    targets = _targets_with_hold(model, resolved, radii, boost_fraction, cold_hold)
    cold_hold = cold_hold if targets.cold is not None else 0.0
    return PIGait(
        pi=PIController(gains, 0.0, power_max, setpoint_weight=1.0),
        estimator=ModalKalmanFilter(model, slot, power_max, estimator or EstimatorSettings()),
        model=model,
        targets=targets,
        period=resolved.period,
        power_max=power_max,
        heater=resolved.heater(),
        sample_time=slot,
        cold_hold=cold_hold,
        cold=ColdHoldRegression(model, cold_forget, cold_prior) if cold_hold > 0 else None,
    )


def _check_cold_settings(hold: float, forget: float, prior: float) -> None:
    """ValueError naming the cold-hold setting out of range (a NaN is out of every range)."""
    if not (math.isfinite(hold) and hold >= 0.0):
        raise ValueError(f"cold_hold must be a finite length >= 0 [s], got {hold!r}")
    if not 0.0 <= forget < 1.0:
        raise ValueError(f"cold_forget must lie in [0, 1), got {forget!r}")
    if not prior > 0.0:
        raise ValueError(f"cold_prior must be > 0 [K] (inf: no prior), got {prior!r}")
