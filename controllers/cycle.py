"""Cycle-to-cycle gait regulation: a discrete integral law on the cycle map.

Each cycle of fixed period T heats with PWM pulses of average power P for t_on, then cools.  The
*cycle map* takes the knobs θ = (P, t_on) and the state at the cycle start to two measured
quantities y = (heater temperature at the end of heating, heater temperature at the end of the
period) — the proxies of the small- and large-radius extremes.

The first cycle starts from ambient and needs more energy than a periodic one; its knobs are
solved on the exact modal model so that the nominal strip enters its periodic orbit after one
cycle.  For the next few (start-up) cycles the regulator re-plans each cycle on the model from the
Kalman filter's state, corrected by the expected prediction error (a Newton solve on the cycle
map): the last cycle's error, and, while the strip is still warming up, its change with the cycle's
start temperature (a strip that loses more heat than the design falls further behind the model
the warmer it is, so the error of a start-up cycle grows).  After that it keeps re-planning every
cycle on the model, with the prediction's *bias* averaged over the cycles: the bias of a cycle is
its measured (peak, trough) less the model's prediction from the filter's modes alone (without the
filter's offset state, which keeps converging for many cycles on a mismatched strip and would make
the error drift), and the plan uses the running mean of the biases from the second cycle on,
weight max(``bias_gain``, 1/n).  The model knows the knobs it applied, so only the strip's mismatch
is averaged, and the noise of one trough estimate no longer passes whole to the next cycle
(measured on noise seeds 0–47 at 0.3 K with six cooling readings: 40 of 48 runs keep the band, 37
with the integral law).

With ``replan_every_cycle`` off it applies, after start-up, the integral law

    θ_{k+1} = θ_k − g S⁻¹ (y_k − y_ref),

with S = ∂y/∂θ the sensitivity of the exact periodic solution at the nominal orbit (with a cold
hold: of the held orbit, :mod:`controllers.cycle_map`) and g < 1, whose pole 1 − g averages
sensor noise over cycles (:func:`learning_noise_gain`).  Either way a strip
that differs from the design (h, ambient, heater capability) ends with its extremes on the
targets.  Without a cold hold (``cold_hold=0``) no intra-cycle feedback is used: each cycle itself
is open loop.  With it (the default, 2 s) the trough is planned ``cold_hold`` before the period
end at the cold aim, and :class:`~controllers.cold_hold.ColdHoldRegression` holds the heater
plane there from the crossing to the period end; the trough learnt is the temperature at the
planned start of the hold, from when the hold began.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from plant import Plant

from .actuators import Heater
from .cold_hold import ColdHoldPoint, ColdHoldRegression, cold_hold_point
from .cycle_map import (
    HeldTrough,
    cycle_outputs,
    cycle_prediction,
    cycle_sensitivity,
    segments_until,
    solve_in_box,
)
from .design_model import ModalModel
from .estimator import CoolingLog, EstimatorSettings, ModalKalmanFilter
from .feedforward import (
    Infeasible,
    PulsedGait,
    design_pulsed_gait,
    pulse_duties,
    pulse_segments,
)
from .goal import GaitSpec

__all__ = [
    "STARTUP_TOLERANCE",
    "CycleRegulator",
    "UnreachableStartup",
    "cycle_outputs",
    "cycle_sensitivity",
    "design_cycle_regulator",
    "learning_noise_gain",
]


#: How far [K] the first cycle's model (peak, trough) may miss the targets and count as reached.
STARTUP_TOLERANCE = 0.05


class UnreachableStartup(UserWarning):
    """The first cycle from ambient cannot reach the cycle regulator's targets at this period.

    :func:`design_cycle_regulator` warns with the period, the closest knobs, the bound they sit
    on and how far they miss; the regulator starts with those knobs and re-plans from the
    second cycle (on ``gait-default`` below 12 s: heating from ambient to the peak takes so
    long that the cycle cannot cool to the trough).
    """


@dataclass
class CycleRegulator:
    """Pulsed gait whose (power, on-time) are re-planned once per cycle.

    Use :func:`design_cycle_regulator` to build it.

    Attributes
    ----------
    gait : PulsedGait
        Nominal schedule (the first knobs).
    y_ref : ndarray
        Target (peak, trough) heater temperatures [°C].
    estimator : ModalKalmanFilter
    heater : controllers.Heater
        Nominal heater (the design's view of the actuator).
    power_bounds, on_time_bounds : (float, float)
        Limits of the knobs [W], [s].
    learning_gain : float
        g of the integral law once the ``startup_cycles`` model-based re-plans are over (with
        ``replan_every_cycle`` off).
    replan_every_cycle : bool
        Re-plan on the model every cycle with the averaged bias (default) instead of the
        integral law after start-up.
    bias_gain : float
        Floor of the running mean's weight of a new cycle's bias [-].
    bias_from_cycle : int
        The first cycle (counted from 1, the cycle from ambient) whose bias enters the mean.
    inverse_sensitivity : ndarray, shape (2, 2)
        S⁻¹ at the nominal orbit [(W, s) per K] (with a cold hold: the held orbit's, at the
        knobs that put it on the targets).
    shift : ndarray, shape (2,)
        What an outer loop (:meth:`retarget`) added to ``y_ref`` [K]; the targets in use are
        :attr:`target`.
    trough_error : (float, float) or None
        The last cycle's (time [s], measured trough − ``y_ref[1]`` [K], without the shift).
    startup_miss : ndarray, shape (2,)
        The model's (peak, trough) of the first cycle's knobs from ambient less the targets [K]
        (:meth:`solve_startup`): about zero unless the targets are out of the first cycle's
        reach (:class:`UnreachableStartup`).
    cold_hold : float
        Length of the cold hold [s] (0: none); ``y_ref[1]`` is then the cold aim, planned that
        long before the period end.
    cold : ColdHoldRegression or None
        The cold hold (:mod:`controllers.cold_hold`).
    cold_rate : float
        The model's cooling rate at the cold aim [K/s]: the hold's start, early or late, is
        turned into the trough at its planned start.
    """

    gait: PulsedGait
    y_ref: NDArray[np.float64]
    estimator: ModalKalmanFilter
    heater: Heater
    power_bounds: tuple[float, float]
    on_time_bounds: tuple[float, float]
    sample_time: float = 0.5
    learning_gain: float = 0.3
    startup_cycles: int = 3
    replan_every_cycle: bool = True
    bias_gain: float = 0.2
    bias_from_cycle: int = 2
    name: str = "cycle"
    cycle_starts: list[float] = field(default_factory=list)
    theta: NDArray[np.float64] = field(default_factory=lambda: np.zeros(2))
    duties: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    peak: float = float("nan")
    inverse_sensitivity: NDArray[np.float64] = field(default_factory=lambda: np.eye(2))
    history: list[dict[str, float]] = field(default_factory=list)
    # seven readings: the trough's noise, not its lag, limits the cold edge under 0.3 K noise
    # (noise seeds 0-47: 44/48 keep the band, 40/48 with six; with eight the fit's shape error on
    # h x 0.75, whose cooling is slower than the model's, takes the cold extreme out of the band)
    cooling: CoolingLog = field(default_factory=lambda: CoolingLog(samples=7))
    predicted: NDArray[np.float64] = field(default_factory=lambda: np.zeros(2))
    shift: NDArray[np.float64] = field(default_factory=lambda: np.zeros(2))
    trough_error: tuple[float, float] | None = None
    startup_miss: NDArray[np.float64] = field(default_factory=lambda: np.zeros(2))
    _startup: NDArray[np.float64] | None = field(default=None, repr=False)
    _errors: list[tuple[float, NDArray[np.float64]]] = field(default_factory=list, repr=False)
    _start_T: list[float] = field(default_factory=list, repr=False)
    _bias: NDArray[np.float64] | None = field(default=None, repr=False)
    _offset_used: float = field(default=0.0, repr=False)
    # the cold hold (design_cycle_regulator's cold_hold [s]): its regression and the cooling
    # rate at the aim [K/s] that turns the hold's start into the trough at its planned start
    cold_hold: float = 0.0
    cold: ColdHoldRegression | None = None
    cold_rate: float = 0.0

    @property
    def target(self) -> NDArray[np.float64]:
        """The (peak, trough) targets in use [°C]: ``y_ref`` plus the outer loop's ``shift``."""
        return self.y_ref + self.shift

    @property
    def startup_reached(self) -> bool:
        """Whether the first cycle's knobs reach the targets on the model.

        Within :data:`STARTUP_TOLERANCE` [K] (:meth:`solve_startup` solves them if not yet).
        """
        self.solve_startup()
        return bool(np.all(np.abs(self.startup_miss) <= STARTUP_TOLERANCE))

    @property
    def heating_time(self) -> float:
        """Heating length (on-time) of the current cycle [s]."""
        return float(self.theta[1])

    def retarget(self, hot: float, cold: float) -> None:
        """Move the peak target by ``hot`` [K] and the trough target by ``cold`` [K], at once.

        During start-up the next re-plan aims at the new targets; afterwards the knobs step by
        S⁻¹·(hot, cold) at once (from the current slot on), so the integral law does not have to
        learn the new targets.

        Parameters
        ----------
        hot, cold : float
            Added to the peak and the trough target [K].
        """
        delta = np.array([hot, cold])
        self.shift = self.shift + delta
        if len(self.cycle_starts) > self.startup_cycles:
            lo, hi = self._knob_bounds()
            self.theta = np.clip(self.theta + self.inverse_sensitivity @ delta, lo, hi)
            self._load()

    def reset(self) -> None:
        """Start from ambient with the nominal knobs."""
        self.shift = np.zeros(2)
        self.trough_error = None
        self.estimator.reset()
        self.cycle_starts = []
        self.theta = self.solve_startup().copy()
        self.peak = float("nan")
        self.history = []
        self.cooling.reset()
        self._errors, self._start_T = [], []
        self._bias, self._offset_used = None, 0.0
        if self.cold is not None:
            self.cold.reset()
        self._load()

    def _load(self) -> None:
        self.duties = pulse_duties(
            float(self.theta[0]),
            float(self.theta[1]),
            self.gait.period,
            self.heater.power_max,
            self.sample_time,
        )

    def predict(
        self,
        x0: NDArray[np.float64],
        theta: NDArray[np.float64],
        offset: float | None = None,
    ) -> NDArray[np.float64]:
        """Model prediction of (peak, trough) [°C] for one cycle from modal state ``x0``.

        ``offset`` [K] is added to both (default: the filter's current offset estimate).

        Parameters
        ----------
        x0 : ndarray
            Modal state at the cycle's start.
        theta : ndarray, shape (2,)
            Knobs (power [W], on-time [s]).
        offset : float, optional
            Temperature offset [K].

        Returns
        -------
        ndarray, shape (2,)
            (peak, trough) heater temperature [°C].
        """
        offset = self.estimator.offset if offset is None else offset
        model = self.estimator.model
        # with a cold hold the trough is where the hold should begin, cold_hold before the end
        return (
            cycle_prediction(model, x0, theta, self.gait.period, self.heater, self.cold_hold)
            + offset
        )

    def startup_knobs(self) -> NDArray[np.float64]:
        """Knobs of the first cycle: from ambient, the model's (peak, trough) hit the targets.

        Heating from ambient needs more energy than a periodic cycle; this cycle is solved by
        Gauss-Newton steps on the exact model so that the gait enters its periodic orbit after
        one cycle, and later errors are model errors only.  Where no knobs within the bounds
        reach the targets (a short period) the solve ends at the closest ones, in the least
        squares sense; :attr:`startup_miss` is then not zero.

        Returns
        -------
        ndarray, shape (2,)
            (power [W], on-time [s]) of the first cycle.
        """
        x0 = np.zeros(self.estimator.model.n_states)
        theta = np.array([self.gait.power, self.gait.on_time])
        return self._solve_knobs(x0, theta, np.zeros(2), offset=0.0, iterations=8)

    def solve_startup(self) -> NDArray[np.float64]:
        """The first cycle's knobs (:meth:`startup_knobs`), solved once; sets :attr:`startup_miss`.

        Returns
        -------
        ndarray, shape (2,)
            (power [W], on-time [s]) of the first cycle.
        """
        if self._startup is None:
            self._startup = self.startup_knobs()
            x0 = np.zeros(self.estimator.model.n_states)
            self.startup_miss = self.predict(x0, self._startup, offset=0.0) - self.target
        return self._startup

    def _plan(self, x0: NDArray[np.float64], model_error: NDArray[np.float64]) -> None:
        """Knobs whose model prediction from ``x0``, plus ``model_error``, hits the targets."""
        self.theta = self._solve_knobs(x0, self.theta.copy(), model_error, None, iterations=6)

    def _knob_bounds(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Lower and upper limits of (power [W], on-time [s])."""
        lo = np.array([self.power_bounds[0], self.on_time_bounds[0]])
        hi = np.array([self.power_bounds[1], self.on_time_bounds[1]])
        return lo, hi

    def _solve_knobs(
        self,
        x0: NDArray[np.float64],
        theta: NDArray[np.float64],
        model_error: NDArray[np.float64],
        offset: float | None,
        iterations: int,
    ) -> NDArray[np.float64]:
        """Newton steps on the knobs, within their bounds, until the prediction hits the targets.

        The prediction is :meth:`predict` from ``x0`` with ``offset`` [K], plus ``model_error``
        [K]; the Jacobian is a forward difference of it (backward at an upper bound), and a
        step that would leave the knobs' box is the least squares within it
        (:func:`~controllers.cycle_map.solve_in_box`).
        """
        steps = np.array([1e-3 * self.heater.power_max, 1e-2])
        return solve_in_box(
            lambda knobs: self.predict(x0, knobs, offset),
            theta,
            self.target,
            self._knob_bounds(),
            steps,
            iterations,
            model_error,
        )

    def _startup_error(self, error: NDArray[np.float64]) -> NDArray[np.float64]:
        """Expected prediction error of the coming start-up cycle [K].

        The model error of a cycle depends on where it starts: a strip that loses more heat than
        the design falls further behind the prediction the warmer it already is.  The error is
        therefore modelled as linear in the heater temperature at the cycle start, its slope the
        secant through the last two cycles (clipped to ±0.2 K/K); the first re-plan, with one
        cycle seen, uses the last error alone.  ``error`` belongs to the cycle just ended.
        """
        self._errors.append((self._start_T[-1], error.copy()))
        now = self.estimator.T_heater  # start of the coming cycle
        if len(self._errors) < 2:
            return error
        (s0, e0), (s1, e1) = self._errors[-2:]
        if not s0 + 0.5 < s1 < now:
            return error  # not warming steadily: the secant would mix in the knobs' changes
        slope = np.clip((e1 - e0) / (s1 - s0), -0.2, 0.2)
        return error + slope * (now - s1)

    def _measured_trough(self, t: float) -> float | None:
        """The ended cycle's measured trough [°C] (with a cold hold: where the hold should begin).

        With a cold hold the trough is the heater-plane temperature at the planned start of the
        hold, ``cold_hold`` before the period end, from when the hold did begin, at the cooling
        rate ``cold_rate``.  The hold's own crossing counts once the hold is planned on a fitted
        output error; before that (and when the aim was not reached) the cooling fit of the
        readings before the hold.
        """
        fitted = self.cooling.trough()
        if self.cold is None:
            return fitted
        blind = self.cold.fits == 0
        start = self.cold.end_cycle(len(self.cycle_starts) >= 2)
        planned = self.cycle_starts[-1] + self.gait.period - self.cold_hold
        if start is None:
            return None if fitted is None else fitted + self.cold_rate * self.cold_hold
        if blind:
            # the cooling fit ends at the slot whose start the hold began in
            crossing = self.cycle_starts[-1] + self.sample_time * math.floor(
                (start - self.cycle_starts[-1]) / self.sample_time
            )
            if fitted is None:
                return None
            return fitted + self.cold_rate * (crossing - planned)
        return float(self.target[1]) + self.cold_rate * (start - planned)

    def _learn(self, trough: float | None, x_now: NDArray[np.float64], t: float) -> None:
        y = np.array([self.peak, np.nan if trough is None else trough])
        k = len(self.cycle_starts)
        if np.isfinite(y[1]):
            self.trough_error = (t, float(y[1] - self.y_ref[1]))
        if np.all(np.isfinite(y)):
            if self.replan_every_cycle:
                self._replan_on_bias(y, x_now, k)
            elif k <= self.startup_cycles:
                # start-up: the strip is not on its orbit yet, so re-plan the coming cycle on the
                # model from the estimated state, corrected by the expected prediction error
                self._plan(x_now, self._startup_error(y - self.predicted))
            else:
                # periodic regime: integral law on the cycle errors, pole 1 − g
                lo, hi = self._knob_bounds()
                step = self.learning_gain * self.inverse_sensitivity @ (y - self.target)
                self.theta = np.clip(self.theta - step, lo, hi)
            self.history.append(
                {
                    "cycle": k,
                    "peak": float(y[0]),
                    "trough": float(y[1]),
                    "predicted_peak": float(self.predicted[0]),
                    "predicted_trough": float(self.predicted[1]),
                    "power": float(self.theta[0]),
                    "on_time": float(self.theta[1]),
                }
            )
            self._load()
        self._offset_used = self.estimator.offset
        self.predicted = self.predict(x_now, self.theta)

    def _replan_on_bias(self, y: NDArray[np.float64], x_now: NDArray[np.float64], k: int) -> None:
        """Re-plan the coming cycle on the model with the running mean of the cycles' biases.

        The bias is the measured ``y`` [°C] less the prediction without the filter's offset, so it
        does not drift while the offset state converges; during start-up it is extrapolated to
        the coming cycle's start temperature (:meth:`_startup_error`).  ``k`` is the number of
        cycles ended.
        """
        self.predicted = self.predicted - self._offset_used
        bias = y - self.predicted
        if k <= self.startup_cycles:
            bias = self._startup_error(bias)
        n = k - self.bias_from_cycle + 1
        if n <= 1 or self._bias is None:
            self._bias = bias
        else:
            self._bias = self._bias + max(self.bias_gain, 1.0 / n) * (bias - self._bias)
        self.theta = self._solve_knobs(x_now, self.theta.copy(), self._bias, 0.0, iterations=6)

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
        period, slot = self.gait.period, self.sample_time
        holding = self.cold is not None and self.cold.start is not None
        if self.cold is not None:
            self.cold.observe(measurement)
        if self.cycle_starts and t >= self.cycle_starts[-1] + float(self.theta[1]) + slot:
            if not holding:
                self.cooling.record(self.estimator, measurement, slot)
        if not self.cycle_starts or t >= self.cycle_starts[-1] + period - 1e-9:
            if self.cycle_starts:
                self._learn(self._measured_trough(t), self.estimator.x[:-1], t)
            else:
                # the start-up knobs were solved for the targets; where they cannot reach them
                # the model's miss is known and is no model error
                reached = self.startup_reached
                self.predicted = self.y_ref + (0.0 if reached else self.startup_miss)
            self.cycle_starts.append(t)
            self._start_T.append(self.estimator.T_heater)
            self.peak = float("nan")
            self.cooling.clear()
        phase = t - self.cycle_starts[-1]
        j = min(round(phase / slot), self.duties.size - 1)
        duty = self.heater.quantise(float(self.duties[j]))
        on_time = float(self.theta[1])
        if self.cold is not None and phase >= on_time:
            duty = self.heater.quantise(self.cold.duty(self.heater, t, slot, float(self.target[1])))
        segments = self.heater.segments(duty, slot)
        if phase <= on_time < phase + slot:
            # the heating ends in this slot: predict the heater temperature at that instant
            x = self.estimator.x[:-1]
            part = segments_until(segments, on_time - phase)
            x_end = self.estimator.model.run(x, part)
            p_left = part[-1][1] if part else self.estimator.last_power
            self.peak = float(
                self.estimator.model.heater_temperature(x_end, p_left)[0] + self.estimator.offset
            )
        if self.cold is not None:
            self.cold.predict_with(self.estimator, segments)  # both models' steps at once
        else:
            self.estimator.predict(segments)
        return duty


def learning_noise_gain(gain: float) -> float:
    """RMS knob error per unit RMS of white measurement noise for an integral law of gain g.

    For x ← x + g(e − x) (the integral law seen through S⁻¹).

    Computed as the stationary variance of the first-order discrete system with
    ``control.dlyap`` (python-control), so the noise cost of a learning gain is explicit:
    √(g / (2 − g)).

    Parameters
    ----------
    gain : float
        The learning gain g in (0, 1] [-].

    Returns
    -------
    float
        The RMS gain from measurement noise to the learned correction [-].
    """
    import control

    a = np.array([[1.0 - gain]])
    b = np.array([[gain]])
    return float(np.sqrt(np.asarray(control.dlyap(a, b @ b.T))[0, 0]))


def _cold_aim(
    model: ModalModel, gait: PulsedGait, heater: Heater, slot: float, r_target: float
) -> tuple[ColdHoldPoint, float]:
    """(cold-hold aim, cooling rate there [K/s]) after the nominal pulse's peak."""
    segments = pulse_segments(gait.power, gait.on_time, gait.period, heater)
    x_peak = model.run(model.periodic_start(segments), segments_until(segments, gait.on_time))
    point = cold_hold_point(model, heater, slot, r_target, x_peak)
    x_cold = model.advance(x_peak, point.cool_time, 0.0)
    later = float(model.heater_temperature(model.advance(x_cold, 1e-3, 0.0), 0.0)[0])
    return point, (point.T_cold - later) / 1e-3


def design_cycle_regulator(
    plant: Plant,
    band_mm: tuple[float, float] | None = None,
    *,
    spec: GaitSpec | None = None,
    margin: tuple[float, float] = (0.01, 0.015),
    learning_gain: float = 0.3,
    estimator: EstimatorSettings | None = None,
    cold_hold: float = 2.0,
    **goal: Any,
) -> CycleRegulator:
    """Design the cycle-to-cycle regulator on the nominal plant.

    The pulsed gait aimed ``margin`` inside the band (:func:`design_pulsed_gait`) gives the
    first knobs and the target (peak, trough); the sensitivity of the exact periodic orbit at
    it (with the cold hold: of the held orbit) gives the integral law's S⁻¹.  The first cycle's
    knobs are solved here; if no knobs within their bounds reach the targets from ambient (on
    ``gait-default`` below 12 s) the design warns with :class:`UnreachableStartup` and the
    regulator starts with the closest knobs.

    Parameters
    ----------
    plant : Plant
        Nominal plant: the exact cycle map, its sensitivity and the Kalman filter use it.
    band_mm : (float, float), optional
        Radius band [mm] whose edges the cycle's peak and trough aim at (default: the goal's).
    spec : GaitSpec, optional
        The control goal: band, gait period [s] (a whole number of PWM slots), heater
        capability [W], PWM period and control slot [s], temperature limit [°C] (default: the
        plant's scene, :meth:`GaitSpec.from_scene`).
    margin : (float, float)
        Aim the orbit's extremes this fraction inside the small and the large edge.
    learning_gain : float
        g of the integral law after start-up, in (0, 1]: the loop pole is 1 − g and white noise
        on the measured extremes is passed to d̂ with RMS gain :func:`learning_noise_gain`.
    estimator : EstimatorSettings, optional
        Noise model of the Kalman filter whose state the start-up re-plans start from.
    cold_hold : float
        Length of the cold hold at the end of each cycle [s] (0: none, the pulse's cooling runs
        to the period end).  With a hold the trough target is the cold aim
        (:func:`~controllers.cold_hold.cold_hold_point`), planned ``cold_hold`` before the period
        end, and :class:`~controllers.cold_hold.ColdHoldRegression` holds it from the crossing
        to the end.  Default 2 s: at 0.3 K thermometer noise the band held on 48 of 48
        held-out noise seeds (35 of 48 without the hold), every mismatch case kept.  If no hold
        power peaks at the cold target, the regulator is designed without it (``cold_hold``
        0).
    **goal
        Fields of the goal to override (``period``, ``power_max``, ``pwm_period``,
        ``temperature_limit``; see :meth:`~controllers.GaitSpec.resolve`).

    Returns
    -------
    CycleRegulator
        The nominal pulsed gait as first knobs (power [W], on-time [s]), the target (peak,
        trough) [°C] and S⁻¹ [(W, s) per K].

    Raises
    ------
    Infeasible
        From the feedforward design if the band cannot be spanned.
    ValueError
        If the cycle map's sensitivity is singular at the nominal orbit, or the goal has no band.

    Warns
    -----
    UnreachableStartup
        If the first cycle from ambient cannot reach the targets at this period.
    """
    if not 0.0 < learning_gain <= 1.0:
        raise ValueError(f"learning_gain must lie in (0, 1], got {learning_gain!r}")
    if not (math.isfinite(cold_hold) and cold_hold >= 0.0):
        raise ValueError(f"cold_hold must be a finite length >= 0 [s], got {cold_hold!r}")
    resolved = GaitSpec.resolve(plant.scene, spec, band_mm=band_mm, **goal)
    band = resolved.require_band()
    model = ModalModel(plant)
    target = (band[0] * (1 + margin[0]), band[1] * (1 - margin[1]))
    gait = design_pulsed_gait(model, target, spec=resolved)
    kf = ModalKalmanFilter(
        model, resolved.slot, resolved.power_max, estimator or EstimatorSettings()
    )
    plain = _plain_regulator(gait, kf, resolved, learning_gain)
    regulator = _with_cold_hold(plain, target[1], cold_hold) if cold_hold > 0 else plain
    _report_startup(regulator)
    return regulator


def _inverse(sens: NDArray[np.float64], orbit: str) -> NDArray[np.float64]:
    """S⁻¹ [(W, s) per K] of the cycle map's sensitivity ``sens`` on the named orbit."""
    if abs(np.linalg.det(sens)) < 1e-12 * np.linalg.norm(sens) ** 2:
        raise ValueError(f"cycle map sensitivity is singular at the {orbit}: {sens}")
    return np.asarray(np.linalg.inv(sens), dtype=float)


def _plain_regulator(
    gait: PulsedGait, kf: ModalKalmanFilter, goal: GaitSpec, learning_gain: float
) -> CycleRegulator:
    """The regulator without a cold hold: targets and S on the pulse's periodic orbit."""
    model, heater = kf.model, goal.heater()
    period, power_max, slot = goal.period, goal.power_max, goal.slot
    sens = cycle_sensitivity(model, gait.power, gait.on_time, period, heater)
    return CycleRegulator(
        gait=gait,
        y_ref=cycle_outputs(model, gait.power, gait.on_time, period, heater),
        inverse_sensitivity=_inverse(sens, "nominal orbit"),
        estimator=kf,
        heater=heater,
        power_bounds=(0.02 * power_max, power_max),
        on_time_bounds=(2 * slot, period - 2 * slot),
        sample_time=slot,
        learning_gain=learning_gain,
    )


def _with_cold_hold(plain: CycleRegulator, r_target: float, hold: float) -> CycleRegulator:
    """``plain`` with a cold hold of ``hold`` [s] aimed at ``r_target`` [mm], if it fits.

    The trough target becomes the cold aim, planned ``hold`` before the period end, the pulse
    must end a slot before it, and S is the held orbit's (:func:`_held_inverse_sensitivity`);
    without a cold aim (no hold power peaks at the target) or when the first cycle's knobs
    cannot reach the targets (the hold does not fit the period) the regulator stays ``plain``.
    """
    model, slot, period = plain.estimator.model, plain.sample_time, plain.gait.period
    try:
        point, rate = _cold_aim(model, plain.gait, plain.heater, slot, r_target)
    except Infeasible:
        return plain
    held = replace(
        plain,
        y_ref=np.array([plain.y_ref[0], point.T_cold]),
        on_time_bounds=(2 * slot, period - max(hold + slot, 2 * slot)),
        cold_hold=hold,
        cold=ColdHoldRegression(model),
        cold_rate=rate,
    )
    if not _startup_reaches(held):
        return plain
    try:
        held.inverse_sensitivity = _held_inverse_sensitivity(held)
    except ValueError as exc:
        # a coarsely quantised heater can keep the held orbit from settling or make its S
        # singular; the pulse's S then serves (the integral law's pole moves, it still converges)
        warnings.warn(
            f"cycle regulator: the held orbit's sensitivity is unusable ({exc}); the integral "
            "law uses the pulse's orbit's",
            RuntimeWarning,
            stacklevel=3,
        )
    return held


def _held_inverse_sensitivity(held: CycleRegulator) -> NDArray[np.float64]:
    """S⁻¹ [(W, s) per K] on the held orbit whose (peak, trough) are the targets.

    The integral law's cycle map, with the hold: the trough at the hold's planned start and the
    orbit that the hold's heating at each cycle's end leaves (:func:`cycle_outputs` with a
    :class:`HeldTrough`), at the knobs that put that orbit on the targets (the pulse's knobs
    with the on-time shortened by the hold as the first guess).
    """
    model, period, heater = held.estimator.model, held.gait.period, held.heater
    hold = HeldTrough(held.cold_hold, float(held.y_ref[1]), held.sample_time)
    lo, hi = held._knob_bounds()
    guess = np.clip([held.gait.power, held.gait.on_time - held.cold_hold], lo, hi)
    knobs = solve_in_box(
        lambda theta: cycle_outputs(model, theta[0], theta[1], period, heater, hold),
        guess,
        held.y_ref,
        (lo, hi),
        np.array([1e-3 * heater.power_max, 1e-2]),
        iterations=8,
    )
    sens = cycle_sensitivity(model, float(knobs[0]), float(knobs[1]), period, heater, hold)
    return _inverse(sens, "held orbit")


def _startup_reaches(regulator: CycleRegulator) -> bool:
    """Whether the first cycle's knobs hit (peak, trough) on the model within the tolerance.

    The tolerance is :data:`STARTUP_TOLERANCE` [K].
    """
    if regulator.gait.period <= regulator.cold_hold + 2 * regulator.sample_time:
        return False
    return regulator.startup_reached


def _report_startup(regulator: CycleRegulator) -> None:
    """Warn (:class:`UnreachableStartup`) if the first cycle's knobs cannot reach the targets."""
    if _startup_reaches(regulator):
        return
    (power, on_time), (peak, trough) = regulator.solve_startup(), regulator.startup_miss
    lo, hi = regulator._knob_bounds()
    at_bound = [
        name
        for name, value, low, high in (
            ("the power limit", power, lo[0], hi[0]),
            ("the on-time limit", on_time, lo[1], hi[1]),
        )
        if np.isclose(value, low) or np.isclose(value, high)
    ]
    why = (
        "heating a strip from ambient to the peak takes so long that too little of the period "
        "is left to cool it to the trough"
        if peak < 0.0 < trough
        else "the knobs' bounds bind"
    )
    warnings.warn(
        UnreachableStartup(
            f"cycle regulator at a {regulator.gait.period:g} s period: the first cycle from "
            f"ambient cannot reach its targets (peak {regulator.target[0]:.2f} °C, trough "
            f"{regulator.target[1]:.2f} °C): {why}.  The closest knobs, {power:.4g} W for "
            f"{on_time:.4g} s"
            + (f" (at {' and '.join(at_bound)})" if at_bound else "")
            + f", miss them by {peak:+.2f} K and {trough:+.2f} K on the model; the regulator "
            "starts with them and re-plans from the second cycle on"
        ),
        stacklevel=3,
    )
