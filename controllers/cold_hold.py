"""The cold hold of the PI gait: the trough regulated within the cycle instead of predicted.

With a cold hold of ``aim`` seconds the gait cools with the heater off until the heater-plane
temperature reaches the cold aim, then holds it until the period ends.  On ``gait-default`` the
cold edge's radius is set by the heater-plane temperature at the hold (the LCE follows the heater
plane within a slot: from any cooling state above the aim, a model hold that brings the
heater-plane temperature to the aim at every slot end peaks at the same radius to 0.02 mm), so a
strip that cools faster than the design just holds longer and one that cools slower holds
shorter.

The hold is a one-slot deadbeat on the design model: the model state is the open-loop curve of
the phase (from the filter's state when cooling began, advanced with the power applied), and the
readings of the phase — cooling and hold alike — give the strip's temperature as that curve
shifted by a fitted offset (the fixed-slope fit of :func:`~controllers.estimator.fit_cooling`,
slope from :class:`~controllers.estimator.CoolingLog`), so every hold slot uses every reading of
the phase so far.  :func:`cold_hold_point` designs the aim, :func:`hold_duty` is the per-slot
law, :class:`ColdHoldPhase` keeps one cycle's readings.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq

from plant import radius_mm

from .actuators import Heater
from .design_model import ModalModel
from .estimator import ModalKalmanFilter

__all__ = ["ColdHoldFilter", "ColdHoldModel", "ColdHoldPhase", "ColdHoldRegression", "slow_sensitivity", "soft_threshold", "ColdHoldPoint", "cold_hold_point", "hold_duty"]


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
    heater : Heater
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
    """

    def orbit(power: float) -> tuple[float, float]:
        segs = heater.segments(power / heater.power_max, slot)
        x0 = model.periodic_start(segs)
        _, xs, ps = model.trajectory(x0, segs, 16, power_before=segs[-1][1])
        out = model.outputs(xs, ps)
        return float(np.max(radius_mm(out.curvature))), float(out.T_heater[0])

    lo, hi = 1e-3 * heater.power_max, heater.power_max
    # the radius falls as the power rises; a hold colder than ambient is no hold
    power = brentq(lambda p: orbit(p)[0] - r_target, lo, hi, xtol=1e-9)
    t_cold = orbit(power)[1]

    def above(t: float) -> float:
        return float(model.heater_temperature(model.advance(x_hot, t, 0.0), 0.0)[0]) - t_cold

    hi_t = 1.0
    while above(hi_t) > 0.0:
        hi_t *= 2.0
    return ColdHoldPoint(t_cold, float(power), float(brentq(above, 0.0, hi_t, xtol=1e-9)))


def hold_duty(
    model: ModalModel, heater: Heater, x: NDArray[np.float64], slot: float, target: float
) -> float:
    """Duty [-] that brings the model's heater plane from ``x`` to ``target`` [°C] at the slot end.

    Parameters
    ----------
    model : ModalModel
        The design model.
    heater : Heater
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
    """

    def end(d: float) -> float:
        x_end = model.run(x, heater.segments(d, slot))
        return float(model.heater_temperature(x_end, 0.0)[0]) - target

    if end(0.0) >= 0.0:
        return 0.0
    if end(1.0) <= 0.0:
        return 1.0
    return float(brentq(end, 0.0, 1.0, xtol=1e-6))


@dataclass
class ColdHoldPhase:
    """One cycle's cooling and cold hold: the model curve and the readings beside it.

    Attributes
    ----------
    state : ndarray or None
        Model state at the current slot start (``None`` before cooling began).
    readings : list of (float, float)
        (reading [°C], model heater-plane temperature [°C]) of the phase's slots.
    start : float or None
        Time at which the hold began [s] (the crossing of the aim, interpolated in its slot).
    trough : float or None
        The strip's heater-plane temperature at the end of the phase [°C] (set by
        :meth:`finish`).
    """

    state: NDArray[np.float64] | None = None
    readings: list[tuple[float, float]] = field(default_factory=list)
    slots: list[int] = field(default_factory=list)
    start: float | None = None
    trough: float | None = None
    used: int | None = None

    def record(
        self, model: ModalModel, x_filter: NDArray[np.float64], reading: float | None, slot: int
    ) -> None:
        """Add the reading at a slot start (``None``: lost); the first call starts the curve.

        Parameters
        ----------
        model : ModalModel
            The design model.
        x_filter : ndarray
            The filter's modal state (taken when the curve starts).
        reading : float or None
            Heater-plane reading [°C].
        slot : int
            Index of the slot in its cycle [-].
        """
        if self.state is None:
            self.state = np.array(x_filter, dtype=float)
        if reading is not None and math.isfinite(reading):
            curve = float(model.heater_temperature(self.state, 0.0)[0])
            self.readings.append((float(reading), curve))
            self.slots.append(slot)

    def level(self, slope: float, profile: dict[int, float]) -> tuple[float, float] | None:
        """(A [°C], β [-]) of the strip's temperature A + β·m on the model curve m, or ``None``.

        β is the strip's cooling rate relative to the design (held fixed); A is the mean of
        the phase's readings less β times their model temperature.

        Parameters
        ----------
        slope : float
            β [-].
        profile : dict of int to float
            The readings' mean residual per slot of the cycle over the past cycles [K]
            (the model's shape error on this strip), taken off each reading.

        Returns
        -------
        (float, float) or None
            ``None`` with fewer than three readings.
        """
        n = len(self.readings) if self.used is None else self.used
        if n < 3:
            return None
        pairs = zip(self.readings[:n], self.slots[:n], strict=True)
        y = np.array([r[0] - profile.get(j, 0.0) for r, j in pairs])
        m = np.array([r[1] for r in self.readings[:n]])
        return float(np.mean(y - slope * m)), slope

    def residuals(self, level: tuple[float, float]) -> dict[int, float]:
        """Each reading less the fitted level A + β·m, by slot of the cycle [K].

        Parameters
        ----------
        level : (float, float)
            (A [°C], β [-]) of :meth:`level`.

        Returns
        -------
        dict of int to float
        """
        a, beta = level
        return {j: y - a - beta * m for (y, m), j in zip(self.readings, self.slots, strict=True)}

    def advance(self, model: ModalModel, segments: list[tuple[float, float]]) -> None:
        """Advance the model curve over the slot's applied (duration [s], power [W]) segments.

        Parameters
        ----------
        model : ModalModel
            The design model.
        segments : list of (float, float)
            The slot's power pieces.
        """
        if self.state is not None:
            self.state = model.run(self.state, segments)


@dataclass
class ColdHoldFilter:
    """The cold hold on a low-gain filter: the strip's state from the power applied.

    The filter (small ``model_error``) is driven by the power actually applied, so a hold slot's
    prediction carries the state that the hot hold's reaction to noise left, without taking that
    noise from the readings; what it does not know — the strip's shape error at the cold level —
    is the mean innovation of the hold readings, a running mean over the cycles (weight
    max(``bias_gain``, 1/n)).

    Attributes
    ----------
    filter : ModalKalmanFilter
        The low-gain filter.
    bias_gain : float
        Floor of a cycle's weight in the running mean [-].
    bias : float
        Mean innovation of the hold readings over the past cycles [K].
    cycles : int
        Cycles in that mean.
    start : float or None
        When this cycle's hold began [s].
    innovations : list of float
        This cycle's hold innovations [K].
    """

    filter: ModalKalmanFilter
    bias_gain: float = 0.2
    bias: float = 0.0
    cycles: int = 0
    start: float | None = None
    innovations: list[float] = field(default_factory=list)

    def reset(self) -> None:
        """A new run from ambient."""
        self.filter.reset()
        self.bias, self.cycles, self.start, self.innovations = 0.0, 0, None, []

    def duty(self, heater: Heater, t: float, slot: float, aim: float) -> float:
        """Duty [-] of a slot after heating: off until the aim [°C] is crossed, then the hold.

        Parameters
        ----------
        heater : Heater
            The PWM heater.
        t : float
            Slot start [s].
        slot : float
            Slot length [s].
        aim : float
            Heater-plane temperature to hold [°C].

        Returns
        -------
        float
            The duty [-].
        """
        f = self.filter
        model = f.model
        target = aim - f.offset - self.bias  # on the model's scale
        x = f.x[:-1]
        if self.start is None:
            now = float(model.heater_temperature(x, 0.0)[0])
            off = float(model.heater_temperature(model.advance(x, slot, 0.0), 0.0)[0])
            if off > target:
                return 0.0
            self.start = t + slot * min(1.0, max(0.0, (now - target) / max(now - off, 1e-9)))
        return hold_duty(model, heater, x, slot, target)

    def end_cycle(self, learn: bool) -> float | None:
        """Fold the cycle's hold innovations into the bias; return when the hold began [s].

        Parameters
        ----------
        learn : bool
            Whether the cycle counts (the first, from ambient, does not).

        Returns
        -------
        float or None
            The hold's start [s] (``None``: the aim was not reached).
        """
        if learn and self.innovations:
            self.cycles += 1
            w = max(self.bias_gain, 1.0 / self.cycles)
            self.bias += w * (float(np.mean(self.innovations)) - self.bias)
        start, self.start, self.innovations = self.start, None, []
        return start


def soft_threshold(value: float, width: float) -> float:
    """``value`` moved towards 0 by ``width`` (0 inside ±width) [same unit as ``value``].

    Parameters
    ----------
    value : float
    width : float

    Returns
    -------
    float
    """
    return math.copysign(max(abs(value) - width, 0.0), value)


@dataclass
class ColdHoldModel:
    """The cold hold on the design model run open loop, plus a significant learnt residual.

    The model, driven by exactly the power applied, knows the state the hot hold's reaction to
    noise left; on the design strip it is exact and nothing need be learnt.  What a mismatched
    strip does differently at the cold level is the residual of the hold readings (reading less
    the open-loop prediction), fitted over the cycles as a line in the slot index counted from the
    period end (weighted least squares, each cycle's weight scaled by 1 − ``forget``); each
    coefficient is applied only by how far it exceeds ``z`` standard errors of the sensor noise.

    Attributes
    ----------
    filter : ModalKalmanFilter
        Used open loop (only its prediction): the model state and the heater-plane temperature.
    noise : float
        Sensor noise assumed [K RMS].
    z : float
        Significance threshold [standard errors].
    forget : float
        Per-cycle forgetting of the past cycles' readings [-].
    start : float or None
        When this cycle's hold began [s].
    residuals : list of (float, float)
        This cycle's (slot index from the period end [-], residual [K]).
    """

    filter: ModalKalmanFilter
    noise: float = 0.3
    z: float = 2.0
    forget: float = 0.1
    start: float | None = None
    residuals: list[tuple[float, float]] = field(default_factory=list)
    _gram: NDArray[np.float64] = field(default_factory=lambda: np.zeros((2, 2)), repr=False)
    _moment: NDArray[np.float64] = field(default_factory=lambda: np.zeros(2), repr=False)
    line: tuple[float, float] = (0.0, 0.0)

    def reset(self) -> None:
        """A new run from ambient."""
        self.filter.reset()
        self.start, self.residuals, self.line = None, [], (0.0, 0.0)
        self._gram, self._moment = np.zeros((2, 2)), np.zeros(2)

    def observe(self, reading: float | None, index: float) -> None:
        """Keep a hold reading's residual [K] at slot ``index`` from the period end [-].

        Parameters
        ----------
        reading : float or None
            Heater-plane reading [°C].
        index : float
            Slot index counted from the period end (0 at the end, negative before) [-].
        """
        if reading is not None and math.isfinite(reading) and self.start is not None:
            self.residuals.append((index, float(reading) - self.filter.T_heater))

    def correction(self, index: float) -> float:
        """The learnt residual at slot ``index`` from the period end [K]."""
        return self.line[0] + self.line[1] * index

    def duty(self, heater: Heater, t: float, slot: float, aim: float, index: float) -> float:
        """Duty [-] of a slot after heating: off until the aim [°C] is crossed, then the hold.

        Parameters
        ----------
        heater : Heater
            The PWM heater.
        t : float
            Slot start [s].
        slot : float
            Slot length [s].
        aim : float
            Heater-plane temperature to hold [°C].
        index : float
            The slot end's index from the period end [-].

        Returns
        -------
        float
            The duty [-].
        """
        f = self.filter
        model = f.model
        target = aim - f.offset - self.correction(index)
        x = f.x[:-1]
        if self.start is None:
            now = float(model.heater_temperature(x, 0.0)[0])
            off = float(model.heater_temperature(model.advance(x, slot, 0.0), 0.0)[0])
            if off > target:
                return 0.0
            self.start = t + slot * min(1.0, max(0.0, (now - target) / max(now - off, 1e-9)))
        return hold_duty(model, heater, x, slot, target)

    def end_cycle(self, learn: bool) -> float | None:
        """Fold the cycle's hold residuals into the fit; return when the hold began [s].

        Parameters
        ----------
        learn : bool
            Whether the cycle counts (the first, from ambient, does not).

        Returns
        -------
        float or None
            The hold's start [s] (``None``: the aim was not reached).
        """
        if learn and self.residuals:
            i = np.array([r[0] for r in self.residuals])
            e = np.array([r[1] for r in self.residuals])
            design = np.column_stack([np.ones_like(i), i])
            self._gram = (1.0 - self.forget) * self._gram + design.T @ design
            self._moment = (1.0 - self.forget) * self._moment + design.T @ e
            self.line = self._fitted()
        start, self.start, self.residuals = self.start, None, []
        return start

    def _fitted(self) -> tuple[float, float]:
        """The thresholded (level [K], slope [K per slot]) of the weighted fit."""
        if np.linalg.matrix_rank(self._gram) < 2:
            level = self._moment[0] / max(self._gram[0, 0], 1e-12)
            se = self.noise / math.sqrt(max(self._gram[0, 0], 1e-12))
            return soft_threshold(float(level), self.z * se), 0.0
        cov = np.linalg.inv(self._gram)
        coef = cov @ self._moment
        se = self.noise * np.sqrt(np.diag(cov))
        return (
            soft_threshold(float(coef[0]), self.z * float(se[0])),
            soft_threshold(float(coef[1]), self.z * float(se[1])),
        )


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
    """The cold hold on the design model run open loop, its error regressed on every reading.

    The open-loop model, driven by exactly the power applied, carries the state the hot hold's
    reaction to noise left.  A mismatched strip (another h, ambient or heater power) differs
    from it by an output error that is, to first order, an offset, the slow mode scaled (its
    input gain) and the slow mode's sensitivity to its rate; every reading of every cycle but
    the first is regressed on those three (least squares, each past cycle's weight scaled by
    1 − ``forget``), so about fifty readings a cycle, not the few of one cooling phase, set the
    correction at the cold level.

    Attributes
    ----------
    filter : ModalKalmanFilter
        Used open loop (only its prediction): the model state and the heater-plane temperature.
    forget : float
        Per-cycle forgetting of the past cycles' readings [-].
    start : float or None
        When this cycle's hold began [s].
    """

    filter: ModalKalmanFilter
    forget: float = 0.3
    terms: tuple[str, ...] = ("offset", "slow", "rate")
    start: float | None = None
    sensitivity: float = 0.0
    second: float = 0.0
    mean_power: float = 0.0
    aim: float = math.nan
    width: float = math.inf
    fits: int = 0
    coef: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3), repr=False)
    _rows: list[tuple[NDArray[np.float64], float, float]] = field(
        default_factory=list, repr=False
    )
    _gram: NDArray[np.float64] = field(default_factory=lambda: np.zeros((3, 3)), repr=False)
    _moment: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3), repr=False)

    def reset(self) -> None:
        """A new run from ambient."""
        self.filter.reset()
        self.start, self.sensitivity, self.second, self._rows = None, 0.0, 0.0, []
        self.fits = 0
        n = len(self.terms)
        self.coef, self._gram, self._moment = np.zeros(n), np.zeros((n, n)), np.zeros(n)

    def regressors(self) -> NDArray[np.float64]:
        """[1, slow mode, its rate sensitivity] at the current state [-]."""
        f = self.filter
        values = {
            "offset": 1.0,
            "slow": float(f.x[0]),
            "rate": self.sensitivity,
            "rate2": self.second,
            "model": f.T_heater - f.model.ambient,
            "power": self.mean_power,
        }
        return np.array([values[t] for t in self.terms])

    def correction(self) -> float:
        """The regressed output error at the current state [K]."""
        return float(self.coef @ self.regressors())

    def observe(self, reading: float | None) -> None:
        """Keep a reading's output error [K] and regressors.

        Parameters
        ----------
        reading : float or None
            Heater-plane reading [°C].
        """
        if reading is not None and math.isfinite(reading):
            weight = 1.0
            if math.isfinite(self.width) and math.isfinite(self.aim):
                weight = 1.0 / (1.0 + ((float(reading) - self.aim) / self.width) ** 2)
            error = float(reading) - self.filter.T_heater
            self._rows.append((self.regressors(), error, weight))

    def predict(self, segments: list[tuple[float, float]]) -> None:
        """Advance the model and the sensitivity over the slot's (duration [s], power [W]).

        Parameters
        ----------
        segments : list of (float, float)
            The slot's power pieces.
        """
        self.sensitivity, self.second = self._propagate(segments)
        total = sum(d for d, _ in segments)
        self.mean_power = sum(d * p for d, p in segments) / total if total > 0 else 0.0
        self.filter.predict(segments)

    def _propagate(self, segments: list[tuple[float, float]]) -> tuple[float, float]:
        """The rate sensitivities (first, second) after the slot's segments."""
        from scipy.linalg import expm

        m = self.filter.model
        rate, gain = float(m.rates[0]), float(m.gain_per_watt[0])
        z = np.array([float(self.filter.x[0]), self.sensitivity, self.second, 1.0])
        for duration, power in segments:
            a = np.array(
                [
                    [-rate, 0.0, 0.0, gain * power],
                    [-1.0, -rate, 0.0, 0.0],
                    [0.0, -2.0, -rate, 0.0],
                    [0.0, 0.0, 0.0, 0.0],
                ]
            )
            z = expm(a * duration) @ z
        return float(z[1]), float(z[2])

    def correction_after(self, segments: list[tuple[float, float]]) -> float:
        """The regressed output error [K] at the end of a slot of ``segments`` [(s, W)]."""
        f = self.filter
        m = f.model
        saved = (f.x.copy(), f.last_power, self.sensitivity, self.second, self.mean_power)
        try:
            self.predict(segments)
            return self.correction()
        finally:
            f.x, f.last_power, self.sensitivity, self.second, self.mean_power = saved
            del m

    def duty(self, heater: Heater, t: float, slot: float, aim: float) -> float:
        """Duty [-] of a slot after heating: off until the aim [°C] is crossed, then the hold.

        Parameters
        ----------
        heater : Heater
            The PWM heater.
        t : float
            Slot start [s].
        slot : float
            Slot length [s].
        aim : float
            Heater-plane temperature to hold [°C].

        Returns
        -------
        float
            The duty [-].
        """
        f = self.filter
        model = f.model
        target = aim - f.offset - self.correction_after(heater.segments(0.0, slot))
        x = f.x[:-1].copy()
        if self.start is None:
            now = float(model.heater_temperature(x, 0.0)[0])
            off = float(model.heater_temperature(model.advance(x, slot, 0.0), 0.0)[0])
            if off > target:
                return 0.0
            self.start = t + slot * min(1.0, max(0.0, (now - target) / max(now - off, 1e-9)))
        duty = hold_duty(model, heater, x, slot, target)
        # the error at the slot end under that duty, then the duty again
        target = aim - f.offset - self.correction_after(heater.segments(duty, slot))
        return hold_duty(model, heater, x, slot, target)

    def end_cycle(self, learn: bool) -> float | None:
        """Fold the cycle's readings into the regression; return when the hold began [s].

        Parameters
        ----------
        learn : bool
            Whether the cycle counts (the first, from ambient, does not).

        Returns
        -------
        float or None
            The hold's start [s] (``None``: the aim was not reached).
        """
        if learn and self._rows:
            phi = np.array([r[0] for r in self._rows])
            e = np.array([r[1] for r in self._rows])
            w = np.array([r[2] for r in self._rows])
            self._gram = (1.0 - self.forget) * self._gram + phi.T @ (w[:, None] * phi)
            self._moment = (1.0 - self.forget) * self._moment + phi.T @ (w * e)
            scale = np.sqrt(np.maximum(np.diag(self._gram), 1e-12))
            g = self._gram / np.outer(scale, scale)
            self.coef = np.linalg.lstsq(g, self._moment / scale, rcond=1e-9)[0] / scale
            self.fits += 1
        start, self.start, self._rows = self.start, None, []
        return start
