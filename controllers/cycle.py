"""Cycle-to-cycle gait regulation: a discrete integral law on the cycle map.

Each cycle of fixed period T heats with PWM pulses of average power P for t_on, then cools.  The
*cycle map* takes the knobs θ = (P, t_on) and the state at the cycle start to two measured
quantities y = (heater temperature at the end of heating, heater temperature at the end of the
period) — the proxies of the small- and large-radius extremes.

The sensitivity S = ∂y/∂θ at the nominal periodic orbit comes from the exact periodic solution of
the modal model.  After each cycle the regulator measures y (the peak from the Kalman filter at the
end of heating, the trough from a fit of the last cooling readings) and applies the integral law

    θ_{k+1} = θ_k − g_k S⁻¹ (y_k − τ_k − y_ref),

where τ_k is the model's estimate of how far cycle k still was from a periodic orbit (the start-up
from ambient), so the law corrects model errors, not transients.  g_k = 1 (deadbeat on the design
sensitivity) for the first updates, then g < 1, whose pole 1 − g averages sensor noise over cycles
(:func:`learning_noise_gain`).  A strip that differs from the design (h, ambient, heater
capability) therefore ends with its extremes on the targets.  No intra-cycle feedback is used.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from plant import Plant

from .actuators import Heater
from .design_model import ModalModel
from .estimator import EstimatorSettings, ModalKalmanFilter
from .feedforward import PulsedGait, design_pulsed_gait, pulse_duties, pulse_segments
from .pi import fit_trough

__all__ = [
    "CycleRegulator",
    "cycle_outputs",
    "cycle_sensitivity",
    "design_cycle_regulator",
    "learning_noise_gain",
]


def _segments_until(segments: list[tuple[float, float]], t_end: float) -> list[tuple[float, float]]:
    out: list[tuple[float, float]] = []
    elapsed = 0.0
    for length, power in segments:
        if elapsed >= t_end:
            break
        take = min(length, t_end - elapsed)
        out.append((take, power))
        elapsed += take
    return out


def cycle_outputs(
    model: ModalModel, power: float, on_time: float, period: float, heater: Heater
) -> NDArray[np.float64]:
    """(heater T at the end of heating, heater T at the period end) on the periodic orbit [°C]."""
    segments = pulse_segments(power, on_time, period, heater)
    x0 = model.periodic_start(segments)
    heat = _segments_until(segments, on_time)
    x_peak = model.run(x0, heat)
    p_left = heat[-1][1] if heat else 0.0
    t_peak = float(model.temperatures(x_peak, p_left)[0, 0])
    t_trough = float(model.temperatures(x0, segments[-1][1])[0, 0])
    return np.array([t_peak, t_trough])


def cycle_sensitivity(
    model: ModalModel, power: float, on_time: float, period: float, heater: Heater
) -> NDArray[np.float64]:
    """∂(peak, trough)/∂(P, t_on) [K/W, K/s] by central differences on the periodic orbit."""
    steps = (1e-3 * power, 1e-3 * heater.pwm_period if heater.pwm_period else 1e-3)
    cols = []
    for j, h in enumerate(steps):
        plus = [power, on_time]
        minus = [power, on_time]
        plus[j] += h
        minus[j] -= h
        up = cycle_outputs(model, plus[0], plus[1], period, heater)
        down = cycle_outputs(model, minus[0], minus[1], period, heater)
        cols.append((up - down) / (2 * h))
    return np.column_stack(cols)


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
    heater : Heater
        Nominal heater (the design's view of the actuator).
    power_bounds, on_time_bounds : (float, float)
        Limits of the knobs [W], [s].
    learning_gain : float
        g of the integral law once the start-up is over (the first two updates use 1).
    inverse_sensitivity : ndarray, shape (2, 2)
        S⁻¹ at the nominal orbit [(W, s) per K].
    """

    gait: PulsedGait
    y_ref: NDArray[np.float64]
    estimator: ModalKalmanFilter
    heater: Heater
    power_bounds: tuple[float, float]
    on_time_bounds: tuple[float, float]
    sample_time: float = 0.5
    learning_gain: float = 0.3
    trough_samples: int = 4
    name: str = "cycle"
    cycle_starts: list[float] = field(default_factory=list)
    theta: NDArray[np.float64] = field(default_factory=lambda: np.zeros(2))
    duties: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    peak: float = float("nan")
    inverse_sensitivity: NDArray[np.float64] = field(default_factory=lambda: np.eye(2))
    history: list[dict[str, float]] = field(default_factory=list)
    cooling: list[tuple[float | None, float]] = field(default_factory=list)
    _open_loop: NDArray[np.float64] | None = field(default=None, repr=False)
    _last: tuple[NDArray[np.float64], NDArray[np.float64]] | None = field(default=None, repr=False)
    _design_inverse: NDArray[np.float64] | None = field(default=None, repr=False)
    _startup: NDArray[np.float64] | None = field(default=None, repr=False)

    def reset(self) -> None:
        """Start from ambient with the nominal knobs."""
        if self._design_inverse is None:
            self._design_inverse = self.inverse_sensitivity.copy()
        self.inverse_sensitivity = self._design_inverse.copy()
        self._last = None
        self.estimator.reset()
        self.cycle_starts = []
        if self._startup is None:
            self._startup = self.startup_knobs()
        self.theta = self._startup.copy()
        self.peak = float("nan")
        self.history = []
        self.cooling = []
        self._open_loop = None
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
        """
        model = self.estimator.model
        power, on_time = float(theta[0]), float(theta[1])
        segments = pulse_segments(power, on_time, self.gait.period, self.heater)
        heat = _segments_until(segments, on_time)
        x_peak = model.run(x0, heat)
        p_left = heat[-1][1] if heat else 0.0
        x_end = model.run(x0, segments)
        offset = self.estimator.offset if offset is None else offset
        return np.array(
            [
                float(model.temperatures(x_peak, p_left)[0, 0]) + offset,
                float(model.temperatures(x_end, segments[-1][1])[0, 0]) + offset,
            ]
        )

    def startup_knobs(self) -> NDArray[np.float64]:
        """Knobs of the first cycle: from ambient, the model's (peak, trough) hit the targets.

        Heating from ambient needs more energy than a periodic cycle; this cycle is solved by
        Newton steps on the exact model so that the gait enters its periodic orbit after one
        cycle, and later errors are model errors only.
        """
        x0 = np.zeros(self.estimator.model.n_states)
        theta = np.array([self.gait.power, self.gait.on_time])
        lo = np.array([self.power_bounds[0], self.on_time_bounds[0]])
        hi = np.array([self.power_bounds[1], self.on_time_bounds[1]])
        steps = np.array([1e-3 * self.heater.power_max, 1e-2])
        for _ in range(8):
            base = self.predict(x0, theta, offset=0.0)
            residual = base - self.y_ref
            jac = np.column_stack(
                [
                    (self.predict(x0, theta + np.eye(2)[j] * steps[j], offset=0.0) - base)
                    / steps[j]
                    for j in (0, 1)
                ]
            )
            delta = np.linalg.solve(jac, residual)
            theta = np.clip(theta - delta, lo, hi)
            if np.all(np.abs(delta) < 1e-7 * np.maximum(np.abs(theta), 1.0)):
                break
        return theta

    def _learn(self, trough: float | None) -> None:
        y = np.array([self.peak, np.nan if trough is None else trough])
        if not np.all(np.isfinite(y)):
            return
        k = len(self.cycle_starts)
        error = y - self.y_ref
        # deadbeat steps on the design sensitivity (refined by Broyden) while the start-up error
        # dominates, then the gain g, whose pole 1 − g averages sensor noise over cycles
        gain = 1.0 if k <= 3 else self.learning_gain
        if k == 1:
            # the first cycle was the start-up one: its error is the model error of the strip,
            # to be removed from the periodic knobs
            base = np.array([self.gait.power, self.gait.on_time])
        else:
            base = self.theta
            if self._last is not None and k <= 3:
                d_theta = self.theta - self._last[0]
                d_y = y - self._last[1]
                h_dy = self.inverse_sensitivity @ d_y
                denom = float(d_theta @ h_dy)
                if np.linalg.norm(d_y) > 0.3 and abs(denom) > 1e-12:
                    update = np.outer(d_theta - h_dy, d_theta @ self.inverse_sensitivity) / denom
                    candidate = self.inverse_sensitivity + update
                    ratio = np.linalg.norm(candidate) / np.linalg.norm(self.inverse_sensitivity)
                    if 0.5 < ratio < 2.0:
                        self.inverse_sensitivity = candidate
        lo = np.array([self.power_bounds[0], self.on_time_bounds[0]])
        hi = np.array([self.power_bounds[1], self.on_time_bounds[1]])
        new = np.clip(base - gain * self.inverse_sensitivity @ error, lo, hi)
        if k >= 2:
            self._last = (self.theta.copy(), y.copy())
        else:
            self._last = None
        self.theta = new
        self.history.append(
            {
                "cycle": k,
                "peak": float(y[0]),
                "trough": float(y[1]),
                "power": float(self.theta[0]),
                "on_time": float(self.theta[1]),
            }
        )
        self._load()

    def step(self, t: float, measurement: float | None) -> float:
        """Duty for the slot starting at ``t`` [s]."""
        self.estimator.correct(measurement)
        period, slot = self.gait.period, self.sample_time
        if self.cycle_starts and t >= self.cycle_starts[-1] + float(self.theta[1]) + slot:
            # cooling: keep each reading with the model's open-loop curve at that instant
            if self._open_loop is None:
                self._open_loop = self.estimator.x[:-1].copy()
            else:
                self._open_loop = self.estimator.model.advance(self._open_loop, slot, 0.0)
            curve = float(self.estimator.model.temperatures(self._open_loop, 0.0)[0, 0])
            self.cooling.append((measurement, curve))
        if not self.cycle_starts or t >= self.cycle_starts[-1] + period - 1e-9:
            if self.cycle_starts:
                self._learn(fit_trough(self.cooling[-self.trough_samples :]))
            self.cycle_starts.append(t)
            self.peak = float("nan")
            self.cooling = []
            self._open_loop = None
        phase = t - self.cycle_starts[-1]
        j = min(round(phase / slot), self.duties.size - 1)
        duty = self.heater.quantise(float(self.duties[j]))
        segments = self.heater.segments(duty, slot)
        on_time = float(self.theta[1])
        if phase <= on_time < phase + slot:
            # the heating ends in this slot: predict the heater temperature at that instant
            x = self.estimator.x[:-1]
            part = _segments_until(segments, on_time - phase)
            x_end = self.estimator.model.run(x, part)
            p_left = part[-1][1] if part else self.estimator.last_power
            self.peak = float(
                self.estimator.model.temperatures(x_end, p_left)[0, 0] + self.estimator.offset
            )
        self.estimator.predict(segments)
        return duty


def learning_noise_gain(gain: float) -> float:
    """RMS knob error per unit RMS of white measurement noise for an integral law of gain g.

    For x ← x + g(e − x) (the integral law seen through S⁻¹).

    Computed as the stationary variance of the first-order discrete system with
    ``control.dlyap`` (python-control), so the noise cost of a learning gain is explicit:
    √(g / (2 − g)).
    """
    import control

    a = np.array([[1.0 - gain]])
    b = np.array([[gain]])
    return float(np.sqrt(np.asarray(control.dlyap(a, b @ b.T))[0, 0]))


def design_cycle_regulator(
    plant: Plant,
    band_mm: tuple[float, float],
    *,
    period: float,
    power_max: float,
    pwm_period: float = 0.5,
    temperature_limit: float | None = None,
    margin: tuple[float, float] = (0.01, 0.015),
    learning_gain: float = 0.3,
    estimator: EstimatorSettings | None = None,
) -> CycleRegulator:
    """Design the cycle-to-cycle regulator on the nominal plant.

    Parameters
    ----------
    plant : Plant
        Nominal plant.
    band_mm : (float, float)
        Radius band [mm].
    period : float
        Gait period [s] (a whole number of PWM slots).
    power_max : float
        Nominal heater capability [W].
    pwm_period : float
        PWM period and control slot [s].
    temperature_limit : float, optional
        [°C].
    margin : (float, float)
        Aim this fraction inside the small and the large edge.
    learning_gain : float
        g of the integral law after start-up, in (0, 1]: the loop pole is 1 − g and white noise
        on the measured extremes is passed to d̂ with RMS gain :func:`learning_noise_gain`.
    estimator : EstimatorSettings, optional

    Raises
    ------
    Infeasible
        From the feedforward design if the band cannot be spanned.
    ValueError
        If the cycle map's sensitivity is singular at the nominal orbit.
    """
    if not 0.0 < learning_gain <= 1.0:
        raise ValueError(f"learning_gain must lie in (0, 1], got {learning_gain!r}")
    model = ModalModel(plant)
    slot = pwm_period if pwm_period > 0 else 0.5
    heater = Heater(power_max, pwm_period)
    target = (band_mm[0] * (1 + margin[0]), band_mm[1] * (1 - margin[1]))
    gait = design_pulsed_gait(
        model,
        target,
        power_max=power_max,
        period=period,
        temperature_limit=temperature_limit,
        pwm_period=pwm_period,
    )
    y_ref = cycle_outputs(model, gait.power, gait.on_time, period, heater)
    sens = cycle_sensitivity(model, gait.power, gait.on_time, period, heater)
    if abs(np.linalg.det(sens)) < 1e-12 * np.linalg.norm(sens) ** 2:
        raise ValueError(f"cycle map sensitivity is singular at the nominal orbit: {sens}")
    kf = ModalKalmanFilter(model, slot, power_max, estimator or EstimatorSettings())
    return CycleRegulator(
        gait=gait,
        y_ref=y_ref,
        inverse_sensitivity=np.asarray(np.linalg.inv(sens), dtype=float),
        estimator=kf,
        heater=heater,
        power_bounds=(0.02 * power_max, power_max),
        on_time_bounds=(2 * slot, period - 2 * slot),
        sample_time=slot,
        learning_gain=learning_gain,
    )
