"""Steady-state Kalman filter on the modal model, from the heater-plane temperature.

The state is the modal amplitudes plus an *offset* b [K] (random walk) that absorbs what the model
cannot explain as a constant: an ambient temperature different from the design value, a sensor
bias, slow drift.  Between samples the filter predicts with the exact modal step for the power
actually commanded (PWM on/off segments included), so the known input never enters as noise.
The gain is the stationary one from ``control.dlqe`` (python-control) on the per-slot model.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .design_model import ModalModel

__all__ = ["EstimatorSettings", "ModalKalmanFilter"]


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
