"""Cycle-to-cycle gait regulation: a discrete integral law on the cycle map.

Each cycle of fixed period T heats with pulses of average power P for t_on, then cools.  The
*cycle map* takes the knobs θ = (P, t_on) to two measured quantities y = (heater temperature at
the end of heating, heater temperature at the end of the period) — the proxies of the small- and
large-radius extremes.  Its sensitivity S = ∂y/∂θ at the nominal orbit comes from the exact
periodic solution of the modal model.  The regulator is an integrator on the cycle errors,

    θ_{k+1} = θ_k − K (y_k − y_ref),

with K from a discrete LQR (``control.dlqr``) on the error model e_{k+1} = e_k + S Δθ_k, so its
closed-loop poles on the nominal plant are eig(I − S K); :func:`design_cycle_regulator` also
checks them for a plant whose sensitivity is off by ±30 %.  No intra-cycle feedback is used.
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

__all__ = ["CycleRegulator", "cycle_outputs", "cycle_sensitivity", "design_cycle_regulator"]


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
    """Pulsed gait whose (power, on-time) are corrected once per cycle.

    Use :func:`design_cycle_regulator` to build it.

    Attributes
    ----------
    gait : PulsedGait
        Nominal schedule (the starting knobs).
    y_ref : ndarray
        Target (peak, trough) heater temperatures [°C].
    gain : ndarray, shape (2, 2)
        K of the integral law [(W, s) per K].
    startup_gain : ndarray, shape (2, 2)
        S⁻¹, used (scaled) for the first updates while the start-up transient dominates.
    estimator : ModalKalmanFilter
    power_bounds, on_time_bounds : (float, float)
        Limits of the knobs [W], [s].
    """

    gait: PulsedGait
    y_ref: NDArray[np.float64]
    gain: NDArray[np.float64]
    startup_gain: NDArray[np.float64]
    estimator: ModalKalmanFilter
    heater: Heater
    power_bounds: tuple[float, float]
    on_time_bounds: tuple[float, float]
    sample_time: float = 0.5
    name: str = "cycle"
    cycle_starts: list[float] = field(default_factory=list)
    theta: NDArray[np.float64] = field(default_factory=lambda: np.zeros(2))
    duties: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    peak: float = float("nan")
    trough_samples: int = 4
    history: list[dict[str, float]] = field(default_factory=list)
    cooling: list[tuple[float | None, float]] = field(default_factory=list)
    _open_loop: NDArray[np.float64] | None = field(default=None, repr=False)

    def reset(self) -> None:
        """Start from ambient with the nominal knobs."""
        self.estimator.reset()
        self.cycle_starts = []
        self.theta = np.array([self.gait.power, self.gait.on_time])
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

    def _update(self, trough: float | None) -> None:
        k = len(self.cycle_starts)  # the first cycle starts from ambient: no lesson in it
        if k < 2 or trough is None:
            return
        y = np.array([self.peak, trough])
        if not np.all(np.isfinite(y)):
            return
        error = y - self.y_ref
        # full (deadbeat) steps on the nominal sensitivity while the start-up error dominates,
        # then the LQR gain, whose slower poles average the sensor noise over cycles
        gain = self.startup_gain if k <= 3 else self.gain
        self.theta = self.theta - gain @ error
        self.theta[0] = np.clip(self.theta[0], *self.power_bounds)
        self.theta[1] = np.clip(self.theta[1], *self.on_time_bounds)
        self.history.append(
            {
                "cycle": k,
                "peak": y[0],
                "trough": y[1],
                "power": self.theta[0],
                "on_time": self.theta[1],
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
                self._update(fit_trough(self.cooling[-self.trough_samples :]))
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


def design_cycle_regulator(
    plant: Plant,
    band_mm: tuple[float, float],
    *,
    period: float,
    power_max: float,
    pwm_period: float = 0.5,
    temperature_limit: float | None = None,
    margin: tuple[float, float] = (0.01, 0.015),
    weights: tuple[float, float] = (1.0, 1.0),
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
    weights : (float, float)
        LQR control weights on ΔP [per 0.01 W] and Δt_on [per 0.1 s]; larger is gentler.
    estimator : EstimatorSettings, optional

    Raises
    ------
    Infeasible
        From the feedforward design if the band cannot be spanned.
    ValueError
        If the designed loop is not robustly stable to a ±30 % sensitivity error.
    """
    import control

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
    # LQR on e_{k+1} = e_k + S Δθ: errors in K, knobs scaled to 0.01 W and 0.1 s
    scale = np.diag([0.01, 0.1])
    b = sens @ scale
    r = np.diag(weights)
    k_scaled, _, _ = control.dlqr(np.eye(2), b, np.eye(2), r)
    gain = scale @ np.asarray(k_scaled)
    for factor in (0.7, 1.0, 1.3):
        for skew in (np.diag([factor, 1.0]), np.diag([1.0, factor]), factor * np.eye(2)):
            poles = np.linalg.eigvals(np.eye(2) - skew @ sens @ gain)
            if np.max(np.abs(poles)) >= 1.0:
                raise ValueError(
                    f"cycle regulator not robust: poles {poles} for sensitivity × {np.diag(skew)}"
                )
    kf = ModalKalmanFilter(model, slot, power_max, estimator or EstimatorSettings())
    return CycleRegulator(
        gait=gait,
        y_ref=y_ref,
        gain=gain,
        startup_gain=np.asarray(np.linalg.inv(sens), dtype=float),
        estimator=kf,
        heater=heater,
        power_bounds=(0.02 * power_max, power_max),
        on_time_bounds=(2 * slot, period - 2 * slot),
        sample_time=slot,
    )
