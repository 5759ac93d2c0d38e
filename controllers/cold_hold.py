"""The cold hold of the PI gait: the trough regulated within the cycle instead of predicted.

With a cold hold of ``cold_hold`` seconds the gait cools with the heater off until the
heater-plane temperature reaches the cold aim, then holds it there until the period ends.  The
cold edge's radius is set by the heater-plane temperature at the hold (on ``gait-default`` the
LCE follows the heater plane within a slot: from any cooling state above the aim, a model hold
that brings the heater plane to the aim at every slot end peaks at the same radius, to
0.02 mm), so a strip that cools faster than the design holds longer and one that cools slower
holds shorter, and the start-up needs no full-gain correction from one noisy trough.

The hold temperature must still be known to about ±0.1 K from readings with 0.3 K noise.
:class:`ColdHoldRegression` runs the design model open loop on exactly the power applied (so it
carries the state that the hot hold's reaction to noise left, without taking noise from the
readings) and regresses the readings' output error on three terms — an offset, the slow mode
(an input-gain error) and the slow mode's sensitivity to its rate (a cooling-rate error) — over
every reading of every cycle after the first, so about fifty readings a cycle set the
correction at the cold level.  :func:`cold_hold_point` designs the aim, :func:`hold_duty` is the
one-slot deadbeat on the model, :func:`slow_sensitivity` the sensitivity's exact step.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq

from .actuators import Heater
from .design_model import ModalModel
from .estimator import ModalKalmanFilter
from .feedforward import Infeasible
from .orientation import bending_sign

__all__ = [
    "ColdHoldPoint",
    "ColdHoldRegression",
    "cold_hold_point",
    "hold_duty",
    "slow_sensitivity",
]


@dataclass(frozen=True)
class ColdHoldPoint:
    """The cold aim of a gait with a cold hold.

    Attributes
    ----------
    T_cold : float
        Heater-plane temperature held at the slot ends [°C]: its PWM orbit peaks at the
        large-radius target.
    power_cold : float
        The hold's mean power on that orbit [W].
    cool_time : float
        Nominal cooling time from the hot hold's steady state down to ``T_cold`` [s].
    """

    T_cold: float
    power_cold: float
    cool_time: float


def cold_hold_point(
    model: ModalModel, heater: Heater, slot: float, r_target: float, x_hot: NDArray[np.float64]
) -> ColdHoldPoint:
    """The heater-plane temperature whose PWM hold peaks at ``r_target`` [mm], and cooling to it.

    Parameters
    ----------
    model : ModalModel
        The design model.
    heater : controllers.actuators.Heater
        The PWM heater.
    slot : float
        Control slot [s].
    r_target : float
        Large-radius target [mm].
    x_hot : ndarray
        Modal state at the end of heating (the hot hold's steady state).

    Returns
    -------
    ColdHoldPoint
        The hold temperature [°C], its power [W] and the nominal cooling time [s].

    Raises
    ------
    Infeasible
        If no hold power peaks at ``r_target`` or the end of heating is not above that hold.
    """
    # bending curvature (controllers.orientation): the cold edge is its smallest value
    sign = bending_sign(model, heater.power_max)

    def orbit(power: float) -> tuple[float, float]:
        # (smallest curvature [1/m], sampled heater-plane temperature [°C]) of the PWM hold
        segs = heater.segments(power / heater.power_max, slot)
        x0 = model.periodic_start(segs)
        _, xs, ps = model.trajectory(x0, segs, 16, power_before=segs[-1][1])
        out = model.outputs(xs, ps)
        return float(np.min(sign * out.curvature)), float(out.T_heater[0])

    lo, hi = 1e-3 * heater.power_max, heater.power_max
    wanted = 1e3 / r_target
    if not orbit(lo)[0] < wanted < orbit(hi)[0]:
        raise Infeasible(f"no cold hold peaks at {r_target:.4g} mm", (0.0, r_target))
    power = brentq(lambda p: orbit(p)[0] - wanted, lo, hi, xtol=1e-9)
    t_cold = orbit(power)[1]

    def above(t: float) -> float:
        return float(model.heater_temperature(model.advance(x_hot, t, 0.0), 0.0)[0]) - t_cold

    if above(0.0) <= 0.0:
        raise Infeasible(
            f"the hot hold is not above the cold hold at {t_cold:.4g} °C", (0.0, r_target)
        )
    hi_t = 1.0
    while above(hi_t) > 0.0:
        hi_t *= 2.0
    return ColdHoldPoint(t_cold, float(power), float(brentq(above, 0.0, hi_t, xtol=1e-9)))


@dataclass(frozen=True)
class _HoldTerms:
    """What :func:`hold_duty` needs of a model, heater and slot, computed once for many slots."""

    neg_rates: NDArray[np.float64]  # −μ [1/s]
    decay: NDArray[np.float64]  # e^{−μ s}
    row: NDArray[np.float64]  # heater-plane output row [K per state]
    forced: NDArray[np.float64]  # row·b·P/μ [K]
    # a continuous heater at full power for the slot: forced·(1 − e^{−μ s}) and the feedthrough of
    # its power, read at the slot end [K]
    forced_constant: float
    base: float  # heater plane at rest [°C]
    power_max: float  # [W]
    pwm: bool
    resolution: int
    slot: float = 0.0  # [s] the terms are for
    # a PWM slot's forced rise at the slot end [K], heater off and fully on (every slot's ends)
    rise_off: float = 0.0
    rise_full: float = 0.0
    # −μ·slot when the slot is a power of two [-]: scaling by it is exact, so
    # (−μ·slot)·(1 − d) is bit for bit (−μ·(1 − d))·slot with one product fewer
    neg_rates_slot: NDArray[np.float64] | None = None


def _hold_terms(model: ModalModel, heater: Heater, slot: float) -> _HoldTerms:
    rates = model.rates
    row, feedthrough = model.heater_output
    decay = np.exp(-rates * slot)
    forced = row * model.gain_per_watt * heater.power_max / rates
    terms = _HoldTerms(
        neg_rates=-rates,
        decay=decay,
        row=row,
        forced=forced,
        forced_constant=float(forced @ (1.0 - decay)) + feedthrough * heater.power_max,
        base=_heater_base(model),
        power_max=heater.power_max,
        pwm=heater.pwm_period != 0.0,
        resolution=heater.resolution,
        slot=slot,
    )
    if not terms.pwm:
        return terms
    off, full = _forced_rise(terms, 0.0, slot), _forced_rise(terms, 1.0, slot)
    scaled = terms.neg_rates * slot if slot > 0.0 and math.frexp(slot)[0] == 0.5 else None
    return dataclasses.replace(terms, rise_off=off, rise_full=full, neg_rates_slot=scaled)


def hold_duty(
    model: ModalModel, heater: Heater, x: NDArray[np.float64], slot: float, target: float
) -> float:
    """Duty [-] that brings the model's heater plane from ``x`` to ``target`` [°C] at the slot end.

    Parameters
    ----------
    model : ModalModel
        The design model.
    heater : controllers.actuators.Heater
        The PWM heater (the duty is its on fraction of the slot).
    x : ndarray
        Model state at the slot start.
    slot : float
        Slot length [s].
    target : float
        Heater-plane temperature wanted at the slot end [°C] (model scale).

    Returns
    -------
    float
        The duty in [0, 1] (0 if even the heater off ends above the target, 1 if full power
        ends below it).

    Notes
    -----
    The slot end's temperature is the one read there: with a continuous heater it includes
    the feedthrough of the slot's power (a PWM slot ends off).
    """
    return _hold_duty(_hold_terms(model, heater, slot), heater, x, slot, target)


def _hold_duty(
    terms: _HoldTerms, heater: Heater, x: NDArray[np.float64], slot: float, target: float
) -> float:
    """:func:`hold_duty` with the model's terms for this heater and slot computed before."""
    return _solve_hold(terms, heater, _slot_ends(terms, x, slot), slot, target)


def _slot_end(terms: _HoldTerms, free: float, duty: float, slot: float) -> float:
    """The model's heater plane [°C] at the slot end under ``duty``, from its free part [°C]."""
    # exact modal steps, on for d·slot then off (Heater.segments' layout), one mode at a time:
    # x_end = e^{-μ s} x + (e^{-μ (1 - d) s} - e^{-μ s}) b P / μ
    if not terms.pwm:  # the whole slot at d·P
        return free + terms.forced_constant * duty
    return free + _forced_rise(terms, duty, slot)


def _forced_rise(terms: _HoldTerms, duty: float, slot: float) -> float:
    """A PWM slot's forced part of the heater plane at the slot end [K] under ``duty``."""
    if terms.neg_rates_slot is not None and slot == terms.slot:
        on = terms.neg_rates_slot * (1.0 - duty)
    else:
        on = terms.neg_rates * (1.0 - duty)
        on *= slot  # in place: the same values as one expression, fewer arrays
    np.exp(on, out=on)
    on -= terms.decay
    return float(terms.forced.dot(on))  # dot: the same BLAS call as @, less dispatch


def _slot_ends(
    terms: _HoldTerms, x: NDArray[np.float64], slot: float
) -> tuple[float, float, float]:
    """(free part, slot end off, slot end at full power) [°C] of a slot from state ``x``."""
    free = float(terms.row.dot(terms.decay * x)) + terms.base
    if terms.pwm and slot == terms.slot:  # both ends' rises are the terms' own
        return free, free + terms.rise_off, free + terms.rise_full
    return free, _slot_end(terms, free, 0.0, slot), _slot_end(terms, free, 1.0, slot)


def _solve_hold(
    terms: _HoldTerms,
    heater: Heater,
    ends: tuple[float, float, float],
    slot: float,
    target: float,
) -> float:
    """The duty [-] whose slot end is ``target`` [°C], from the slot's :func:`_slot_ends`.

    The two bounds' ends are known (brentq asks for them again, and a slot solves twice).
    """
    free, off, full = ends
    scaled = terms.neg_rates_slot if terms.pwm and slot == terms.slot else None
    if scaled is not None and not terms.resolution:
        # the common case, _slot_end's expression inlined (brentq calls it ~7 times a solve)
        decay, forced = terms.decay, terms.forced

        def end(d: float) -> float:
            if d == 0.0:
                return off - target
            if d == 1.0:
                return full - target
            on = scaled * (1.0 - d)
            np.exp(on, out=on)
            on -= decay
            return free + float(forced.dot(on)) - target

    else:

        def end(d: float) -> float:
            d = heater.quantise(d) if terms.resolution else d
            if d == 0.0:
                return off - target
            if d == 1.0:
                return full - target
            return _slot_end(terms, free, d, slot) - target

    if off - target >= 0.0:
        return 0.0
    if full - target <= 0.0:
        return 1.0
    return float(brentq(end, 0.0, 1.0, xtol=1e-6))


def _heater_base(model: ModalModel) -> float:
    """The heater plane's temperature at rest [°C] (the output's constant part)."""
    return float(model.base_temperature[model.layout.heater])


def slow_sensitivity(
    x0: float, s0: float, rate: float, gain: float, duration: float, power: float
) -> tuple[float, float]:
    """Slow mode and its derivative by the rate after ``duration`` [s] at ``power`` [W] (exact).

    x' = −μ·x + b·p and s = ∂x/∂μ, s' = −μ·s − x, integrated in closed form.

    Parameters
    ----------
    x0, s0 : float
        Slow mode [K-like state] and its sensitivity [state·s] at the start.
    rate : float
        μ [1/s].
    gain : float
        b [state/(s W)].
    duration : float
        [s].
    power : float
        [W].

    Returns
    -------
    (float, float)
        (x, s) at the end.
    """
    decay = math.exp(-rate * duration)
    steady = gain * power / rate
    x = steady + (x0 - steady) * decay
    s = decay * s0 - steady * (1.0 - decay) / rate - (x0 - steady) * duration * decay
    return x, s


@dataclass
class ColdHoldRegression:
    """The cold hold on the design model run open loop, its output error regressed.

    The model state advances on exactly the power applied; each reading's output error (reading
    less the model's heater-plane temperature) is kept with its regressors [1, slow mode, the
    slow mode's derivative by its rate] and, at each cycle's end (all but the first, from
    ambient), added to a least-squares fit in which every past cycle's weight is scaled by
    1 − ``forget``.  The hold slots aim the model at the cold aim less the fitted error at the
    slot's end (:func:`hold_duty`, the error evaluated under the chosen duty and the duty solved
    again).  Off until the model, so corrected, would end a slot below the aim.

    Attributes
    ----------
    model : ModalModel
        The design model.
    forget : float
        Per-cycle forgetting of the past cycles' readings in the fit [-].
    prior : float
        Prior RMS effect of each term on a reading [K] (inf: plain least squares).
    noise : float
        Sensor noise the prior is weighed against [K RMS].
    state : ndarray
        Model state (rise above ambient) at the current slot start.
    last_power : float
        Power of the last segment applied [W] (the sensor's feedthrough).
    sensitivity : float
        The slow mode's derivative by its rate at the current slot start [state·s].
    start : float or None
        When this cycle's hold began [s] (the crossing, interpolated within its slot).
    fits : int
        Cycles folded into the fit.
    coef : ndarray
        Fitted [offset [K], slow-mode gain [K/state], rate term [K/(state·s)]].
    """

    model: ModalModel
    forget: float = 0.3
    prior: float = math.inf
    noise: float = 0.3
    state: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    last_power: float = 0.0
    sensitivity: float = 0.0
    start: float | None = None
    fits: int = 0
    coef: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    # each reading's (regressors, output error [K]) of the cycle
    _rows: list[tuple[tuple[float, float, float], float]] = field(default_factory=list, repr=False)
    _gram: NDArray[np.float64] = field(default_factory=lambda: np.zeros((3, 3)), repr=False)
    _moment: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3), repr=False)
    # hold_duty's terms for the last (heater, slot) asked, and the model's constants
    _hold: tuple[Heater, float, _HoldTerms] | None = field(
        default=None, init=False, repr=False, compare=False
    )
    _heater: tuple[NDArray[np.float64], float, float] = field(init=False, repr=False, compare=False)
    _slow: tuple[float, float] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        self._constants()

    def _constants(self) -> None:
        """The model's heater row, feedthrough and rest, and its slow mode's rate and gain."""
        m = self.model
        row, feedthrough = m.heater_output
        self._heater = (row, feedthrough, _heater_base(m))
        self._slow = (float(m.rates[0]), float(m.gain_per_watt[0]))
        self._hold = None

    def reset(self) -> None:
        """A new run: the model at the design scene's initial state (at rest), nothing learnt."""
        self._constants()
        self.state = self.model.initial_state
        self.last_power = self.sensitivity = 0.0
        self.start, self.fits, self._rows = None, 0, []
        self.coef, self._gram, self._moment = np.zeros(3), np.zeros((3, 3)), np.zeros(3)

    def _regressors(self, state: NDArray[np.float64], sensitivity: float) -> NDArray[np.float64]:
        return np.array([1.0, float(state[0]), sensitivity])

    def heater_temperature(self) -> float:
        """The model's heater-plane temperature at the current slot start [°C]."""
        row, feedthrough, base = self._heater
        return float(row.dot(self.state)) + feedthrough * self.last_power + base

    def level(self) -> float:
        """The strip's heater-plane temperature at the current slot start: model + error [°C]."""
        error = float(self.coef.dot(self._regressors(self.state, self.sensitivity)))
        return self.heater_temperature() + error

    def observe(self, reading: float | None) -> None:
        """Keep a reading's output error [K] with its regressors (``None``: lost, skipped).

        Parameters
        ----------
        reading : float or None
            Heater-plane reading [°C] at the current slot start.
        """
        if reading is not None and math.isfinite(reading):
            error = float(reading) - self.heater_temperature()
            self._rows.append(((1.0, float(self.state[0]), self.sensitivity), error))

    def _advanced(
        self, segments: list[tuple[float, float]]
    ) -> tuple[NDArray[np.float64], float, float]:
        """(state, sensitivity, last power [W]) after the slot's segments."""
        advance = self.model.advance
        rate, gain = self._slow
        x, s = self.state, self.sensitivity
        for duration, power in segments:
            _, s = slow_sensitivity(float(x[0]), s, rate, gain, duration, power)
            x = advance(x, duration, power)
        return x, s, float(segments[-1][1]) if segments else self.last_power

    def _slow_after(self, segments: list[tuple[float, float]]) -> tuple[float, float]:
        """(slow mode, its sensitivity) after the slot's segments: ``_advanced``'s, bit for bit.

        The fitted error needs only these two: a trial duty need not advance every mode.
        """
        advance_mode = self.model.advance_mode
        rate, gain = self._slow
        x, s = float(self.state[0]), self.sensitivity
        for duration, power in segments:
            _, s = slow_sensitivity(x, s, rate, gain, duration, power)
            x = advance_mode(x, 0, duration, power)
        return x, s

    def predict(self, segments: list[tuple[float, float]]) -> None:
        """Advance over the slot's applied (duration [s], power [W]) segments.

        Parameters
        ----------
        segments : list of (float, float)
            The slot's power pieces.
        """
        self.state, self.sensitivity, self.last_power = self._advanced(segments)

    def predict_with(
        self, estimator: ModalKalmanFilter, segments: list[tuple[float, float]]
    ) -> None:
        """:meth:`predict` and ``estimator.predict(segments)`` together, bit for bit both.

        A filter on this regression's model advances over the same segments: the two states,
        stacked, take one elementwise step per segment instead of two.

        Parameters
        ----------
        estimator : ModalKalmanFilter
            The loop's filter (its model must be this regression's).
        segments : list of (float, float)
            The slot's (duration [s], power [W]) pieces.
        """
        if estimator.model is not self.model:
            self.predict(segments)
            estimator.predict(segments)
            return
        n = estimator.n
        both = np.array((estimator.x[:n], self.state))
        advance = self.model.advance
        rate, gain = self._slow
        s = self.sensitivity
        for duration, power in segments:
            _, s = slow_sensitivity(float(both[1, 0]), s, rate, gain, duration, power)
            both = advance(both, duration, power)
        estimator.x[:n] = both[0]
        self.state, self.sensitivity = both[1], s
        if segments:
            self.last_power = estimator.last_power = float(segments[-1][1])

    def duty(self, heater: Heater, t: float, slot: float, aim: float) -> float:
        """Duty [-] of a slot after heating: off until the aim [°C] is crossed, then the hold.

        Parameters
        ----------
        heater : controllers.actuators.Heater
            The PWM heater.
        t : float
            Slot start [s].
        slot : float
            Slot length [s].
        aim : float
            Heater-plane temperature to hold at the slot ends [°C].

        Returns
        -------
        float
            The duty [-].
        """
        m = self.model

        def target(duty: float) -> float:
            # the aim on the model's scale: less the fitted error at the slot's end
            x0, s = self._slow_after(heater.segments(duty, slot))
            return aim - float(self.coef.dot(np.array([1.0, x0, s])))

        if self.start is None:
            now = self.level()
            row, _, base = self._heater
            off = float(row.dot(m.advance(self.state, slot, 0.0))) + base
            lowest = off - target(0.0) + aim  # the strip's temperature at the slot end, off
            if lowest > aim:
                return 0.0
            self.start = t + slot * min(1.0, max(0.0, (now - aim) / max(now - lowest, 1e-9)))
        if self._hold is None or self._hold[0] is not heater or self._hold[1] != slot:
            self._hold = (heater, slot, _hold_terms(m, heater, slot))
        terms = self._hold[2]
        ends = _slot_ends(terms, self.state, slot)  # the same for both solves
        first = _solve_hold(terms, heater, ends, slot, target(0.0))
        return _solve_hold(terms, heater, ends, slot, target(first))

    def end_cycle(self, learn: bool) -> float | None:
        """Fold the cycle's readings into the fit; return when the cycle's hold began [s].

        Parameters
        ----------
        learn : bool
            Whether the cycle's readings count (not those of the first, from ambient).

        Returns
        -------
        float or None
            The hold's start [s]; ``None`` if the aim was not reached.
        """
        if learn and self._rows:
            phi = np.array([r[0] for r in self._rows])
            e = np.array([r[1] for r in self._rows])
            self._gram = (1.0 - self.forget) * self._gram + phi.T @ phi
            self._moment = (1.0 - self.forget) * self._moment + phi.T @ e
            # scaled normal equations: the three regressors differ by orders of magnitude
            scale = np.sqrt(np.maximum(np.diag(self._gram), 1e-12))
            g = self._gram / np.outer(scale, scale)
            # each term's prior: about ``prior`` [K] of effect on a reading (ridge)
            g = g + (self.noise / self.prior) ** 2 / self._gram[0, 0] * np.eye(3)
            self.coef = np.linalg.lstsq(g, self._moment / scale, rcond=1e-9)[0] / scale
            self.fits += 1
        start, self.start, self._rows = self.start, None, []
        return start
