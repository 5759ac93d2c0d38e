"""Steady-state Kalman filter on the modal model, from the heater-plane temperature.

The state is the modal amplitudes plus an *offset* b [K] (random walk) that absorbs what the model
cannot explain as a constant: an ambient temperature different from the design value, a sensor
bias, slow drift.  Between samples the filter predicts with the exact modal step for the power
actually commanded (PWM on/off segments included), so the known input never enters as noise.
The gain is the stationary one from ``control.dlqe`` (python-control) on the per-slot model.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .design_model import ModalModel

__all__ = ["CoolingLog", "EstimatorSettings", "ModalKalmanFilter", "fit_trough"]


@dataclass(frozen=True)
class EstimatorSettings:
    """Noise model of the Kalman filter.

    Attributes
    ----------
    measurement_noise : float
        Sensor noise RMS assumed by the filter [K] (floored at 0.02 K so the gain stays finite).
    model_error : float
        Process noise per slot as a fraction of each mode's steady amplitude at full power [-]:
        how much the true plant may drift from the model in one slot.
    offset_drift : float
        Random-walk step of the offset state per slot [K].
    """

    measurement_noise: float = 0.3
    model_error: float = 0.1
    offset_drift: float = 0.02


class ModalKalmanFilter:
    """Current-estimate Kalman filter x̂(k|k) of the modal state and the temperature offset.

    Parameters
    ----------
    model : ModalModel
        Design model.
    sample_time : float
        Slot length [s] (one measurement per slot, at its start).
    power_max : float
        Nominal power at full duty [W], to scale the process noise.
    settings : EstimatorSettings
    """

    def __init__(
        self,
        model: ModalModel,
        sample_time: float,
        power_max: float,
        settings: EstimatorSettings | None = None,
    ) -> None:
        import control

        self.model = model
        self.settings = settings or EstimatorSettings()
        n = model.n_states
        a = np.zeros((n + 1, n + 1))
        a[:n, :n] = np.diag(np.exp(-model.rates * sample_time))
        a[n, n] = 1.0
        c = np.zeros((1, n + 1))
        c[0, :n] = model.c[0]
        c[0, n] = 1.0
        scale = np.abs(model.steady_state(power_max))
        q = np.diag(
            np.append((self.settings.model_error * scale) ** 2, self.settings.offset_drift**2)
        )
        r = np.array([[max(self.settings.measurement_noise, 0.02) ** 2]])
        _, p_pred, _ = control.dlqe(a, np.eye(n + 1), c, q, r)
        p_pred = np.asarray(p_pred)
        # filtered (measurement-update) gain from the stationary predicted covariance
        self.gain: NDArray[np.float64] = (p_pred @ c.T / (c @ p_pred @ c.T + r)).ravel()
        self.c = c.ravel()
        self.n = n
        self.reset()

    def reset(self) -> None:
        """Start from ambient (zero state, zero offset)."""
        self.x = np.zeros(self.n + 1)
        self.last_power = 0.0

    @property
    def offset(self) -> float:
        """Estimated temperature offset [K]."""
        return float(self.x[-1])

    def correct(self, measurement: float | None) -> float | None:
        """Measurement update with a heater-plane reading [°C] (``None``: dropped, skip).

        Returns the innovation (reading minus prediction) [K], or ``None`` for a lost sample.
        """
        if measurement is None or not np.isfinite(measurement):
            return None
        innovation = float(measurement - self.T_heater)
        self.x = self.x + self.gain * innovation
        return innovation

    def predict(self, segments: Sequence[tuple[float, float]]) -> None:
        """Time update over the (duration [s], power [W]) segments applied during the slot."""
        self.x[: self.n] = self.model.run(self.x[: self.n], segments)
        if segments:
            self.last_power = float(segments[-1][1])

    @property
    def T_heater(self) -> float:
        """Estimated heater-plane temperature [°C] (offset included)."""
        m = self.model
        return float(
            self.c[: self.n] @ self.x[: self.n] + m.d[0] * self.last_power + m.ambient + self.x[-1]
        )

    def curvature(self) -> float:
        """Estimated curvature [1/m], treating the offset as an ambient shift of every layer."""
        m = self.model
        temps = m.temperatures(self.x[: self.n], self.last_power)[0] + self.x[-1]
        return float(m.cmap(temps[1 + m.n_profile :]))


def fit_trough(readings: list[tuple[float | None, float]]) -> float | None:
    """Temperature at the end of a cooling phase from its readings [°C].

    ``readings`` holds (sensor reading or ``None``, model temperature) pairs at the slot starts of
    the cooling phase, the model temperature being the design model's *open-loop* cooling curve
    from the state at which cooling began.  The readings are fitted as α + β·(m − m_end): the model
    supplies the shape, α and β absorb an offset and a cooling rate that differ from the design,
    and the fit averages the sensor noise over every sample.  Returns α (``None`` with fewer than
    three readings).
    """
    pairs = [(y, m) for y, m in readings if y is not None and np.isfinite(y)]
    if len(pairs) < 3:
        return None
    y = np.array([p[0] for p in pairs])
    m = np.array([p[1] for p in pairs]) - readings[-1][1]
    design = np.column_stack([np.ones_like(m), m])
    coef, *_ = np.linalg.lstsq(design, y, rcond=None)
    return float(coef[0])


@dataclass
class CoolingLog:
    """Sensor readings of a cooling phase beside the model's open-loop cooling curve.

    The curve starts from the filter's estimate at the first recorded slot and is then advanced
    with the heater off, so it carries the model's *shape* of the cooling without being pulled by
    the readings; :meth:`trough` fits the last ``samples`` readings to it (:func:`fit_trough`).

    Attributes
    ----------
    samples : int
        Readings used by :meth:`trough` (a short window keeps the fit unbiased when the strip
        cools at another rate than the design).
    """

    samples: int = 4
    readings: list[tuple[float | None, float]] = field(default_factory=list)
    _state: NDArray[np.float64] | None = field(default=None, repr=False)

    def clear(self) -> None:
        """Forget the phase (call when a new cooling phase begins or ends)."""
        self.readings = []
        self._state = None

    def record(self, estimator: ModalKalmanFilter, measurement: float | None, slot: float) -> None:
        """Add the reading at a slot start of the cooling phase [°C] (``None`` if lost)."""
        model = estimator.model
        if self._state is None:
            self._state = estimator.x[:-1].copy()
        else:
            self._state = model.advance(self._state, slot, 0.0)
        curve = float(model.temperatures(self._state, 0.0)[0, 0])
        self.readings.append((measurement, curve))

    def trough(self) -> float | None:
        """Fitted temperature at the last recorded reading [°C] (``None`` if too few)."""
        return fit_trough(self.readings[-self.samples :])
