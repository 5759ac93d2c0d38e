"""Steady-state Kalman filter on the modal model, from the heater-plane temperature.

The state is the modal amplitudes plus an *offset* b [K] (random walk) that absorbs what the model
cannot explain as a constant: an ambient temperature different from the design value, a sensor
bias, slow drift.  Between samples the filter predicts with the exact modal step for the power
actually commanded (PWM on/off segments included), so the known input never enters as noise.
The gain is the stationary one from ``control.dlqe`` (python-control) on the per-slot model.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .design_model import ModalModel

__all__ = [
    "CoolingLog",
    "EstimatorSettings",
    "ModalKalmanFilter",
    "fit_cooling",
    "fit_trough",
    "offset_augmented",
]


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


def offset_augmented(
    model: ModalModel, sample_time: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per-slot (A, C) of the modal state augmented with a constant temperature offset.

    A = diag(e^(−μ·Ts), 1) advances the modes over one slot of ``sample_time`` [s] with the heater
    off (the input enters the filter as the exact step of the power actually applied, not
    through A); C [K per state] reads the heater plane: its row of the output matrix, plus the
    offset.

    Parameters
    ----------
    model : ModalModel
        The design model (n modes).
    sample_time : float
        The slot Ts [s].

    Returns
    -------
    a : ndarray, shape (n + 1, n + 1)
        The per-slot transition [-].
    c : ndarray, shape (1, n + 1)
        The heater-plane output row [K per state].
    """
    row, _ = model.heater_output
    a = np.diag(np.append(model.decay(sample_time), 1.0))
    c = np.append(row, 1.0)[None, :]
    return a, c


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
        a, c = offset_augmented(model, sample_time)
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
        # the heater plane's constant part: feedthrough [K/W] and rest temperature [°C]
        self._modes_row = self.c[:n]
        self._feedthrough = model.heater_output[1]
        self._base = float(model.base_temperature[model.layout.heater])
        self.reset()

    def reset(self) -> None:
        """Start from the design scene's initial state (default: at rest), zero offset."""
        self.x = np.append(self.model.initial_state, 0.0)
        self.last_power = 0.0

    @property
    def offset(self) -> float:
        """Estimated temperature offset [K]."""
        return float(self.x[-1])

    def correct(self, measurement: float | None) -> float | None:
        """Measurement update with a heater-plane reading [°C] (``None``: dropped, skip).

        Returns the innovation (reading minus prediction) [K], or ``None`` for a lost sample.

        Parameters
        ----------
        measurement : float or None
            Heater-plane reading [°C].

        Returns
        -------
        float or None
            The innovation [K], ``None`` for a lost sample.
        """
        if measurement is None or not math.isfinite(measurement):
            return None
        innovation = float(measurement - self.T_heater)
        x = self.gain * innovation
        x += self.x  # x + gain·innovation, in one new array
        self.x = x
        return innovation

    def predict(self, segments: Sequence[tuple[float, float]]) -> None:
        """Time update over the (duration [s], power [W]) segments applied during the slot.

        Parameters
        ----------
        segments : sequence of (float, float)
            (duration [s], power [W]) pieces of the slot.
        """
        self.x[: self.n] = self.model.run(self.x[: self.n], segments)
        if segments:
            self.last_power = float(segments[-1][1])

    @property
    def T_heater(self) -> float:
        """Estimated heater-plane temperature [°C] (offset included)."""
        x = self.x
        modes = float(self._modes_row.dot(x[: self.n]))  # floats, dot: the same sums, faster
        return modes + self._feedthrough * self.last_power + self._base + float(x[-1])

    def curvature(self) -> float:
        """Estimated curvature [1/m], treating the offset as an ambient shift of every layer.

        Returns
        -------
        float
            κ [1/m].
        """
        m = self.model
        temps = m.temperatures(self.x[: self.n], self.last_power)[0] + self.x[-1]
        return float(m.cmap(m.layout.split(temps).nodes))


def fit_trough(
    readings: list[tuple[float | None, float]], slope: float | None = None
) -> float | None:
    """Temperature at the end of a cooling phase from its readings [°C] (see :func:`fit_cooling`).

    Parameters
    ----------
    readings : list of (float or None, float)
        (sensor reading [°C] or ``None`` when dropped, model temperature [°C]) per slot start.
    slope : float, optional
        β fixed [-] (only the offset is fitted).

    Returns
    -------
    float or None
        α [°C], ``None`` with fewer than three readings.
    """
    fit = fit_cooling(readings, slope)
    return None if fit is None else fit[0]


def fit_cooling(
    readings: list[tuple[float | None, float]], slope: float | None = None
) -> tuple[float, float] | None:
    """Temperature at the end of a cooling phase from its readings, and the fitted slope.

    ``readings`` holds (sensor reading or ``None``, model temperature) pairs at the slot starts of
    the cooling phase, the model temperature being the design model's *open-loop* cooling curve
    from the state at which cooling began.  The readings are fitted as α + β·(m − m_end): the model
    supplies the shape, α and β absorb an offset and a cooling rate that differ from the design,
    and the fit averages the sensor noise over every sample.  With ``slope`` given, β is fixed to
    it and only α is fitted (half the noise of the two-parameter fit on a short phase).

    Parameters
    ----------
    readings : list of (float or None, float)
        (sensor reading [°C] or ``None`` when dropped, model temperature [°C]) per slot start.
    slope : float, optional
        β fixed [-] (only α is fitted).

    Returns
    -------
    (float, float) or None
        (α [°C], β [-]), or ``None`` with fewer than three readings.
    """
    arrays = _cooling_arrays(readings)
    if arrays is None:
        return None
    y, m = arrays
    design = np.column_stack([np.ones_like(m), m])
    coef, *_ = np.linalg.lstsq(design, y, rcond=None)
    beta = float(coef[1])
    if slope is None:
        return float(coef[0]), beta
    return _fixed_slope_offset(y, m, slope), beta


def _cooling_arrays(
    readings: list[tuple[float | None, float]],
) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """(readings [°C], model temperatures less the last one [K]) of the readings kept, or None.

    A reading is kept when present and finite; fewer than three kept: None.
    """
    pairs = [(y, m) for y, m in readings if y is not None and math.isfinite(y)]
    if len(pairs) < 3:
        return None
    y = np.array([p[0] for p in pairs])
    m = np.array([p[1] for p in pairs]) - readings[-1][1]
    return y, m


def _fixed_slope_offset(y: NDArray[np.float64], m: NDArray[np.float64], slope: float) -> float:
    """α [°C] of the fit α + β·m with β fixed to ``slope`` (the mean residual)."""
    return float(np.mean(y - slope * m))


@dataclass
class CoolingLog:
    """Sensor readings of a cooling phase beside the model's open-loop cooling curve.

    The curve starts from the filter's estimate at the first recorded slot and is then advanced
    with the heater off, so it carries the model's *shape* of the cooling without being pulled by
    the readings.  :meth:`trough` fits the readings to it (:func:`fit_trough`): the slope β (the
    strip's cooling rate relative to the design) is a property of the strip, so it is averaged
    over the cooling phases seen so far (weight 1/n, floored at ``slope_weight``) and held fixed
    in the fit of the phase's end temperature, which then averages the noise of all ``samples``
    readings with one free parameter.

    Attributes
    ----------
    samples : int
        Readings used by :meth:`trough` (the last ones of the phase).
    slope_weight : float
        Floor of the weight of a new phase in the running slope average (1: no averaging, the
        two-parameter fit of each phase alone).
    """

    samples: int = 4
    slope_weight: float = 0.2
    readings: list[tuple[float | None, float]] = field(default_factory=list)
    slope: float | None = None
    phases: int = 0
    _state: NDArray[np.float64] | None = field(default=None, repr=False)

    def clear(self) -> None:
        """Forget the phase (call when a new cooling phase begins or ends)."""
        self.readings = []
        self._state = None

    def reset(self) -> None:
        """Forget the phase and the learned slope (a new run)."""
        self.clear()
        self.slope = None
        self.phases = 0

    def record(self, estimator: ModalKalmanFilter, measurement: float | None, slot: float) -> None:
        """Add the reading at a slot start of the cooling phase [°C] (``None`` if lost).

        Parameters
        ----------
        estimator : ModalKalmanFilter
            The filter (its state when cooling began, its model).
        measurement : float or None
            The reading [°C].
        slot : float
            Slot length [s].
        """
        model = estimator.model
        if self._state is None:
            self._state = estimator.x[:-1].copy()
        else:
            self._state = model.advance(self._state, slot, 0.0)
        curve = model.heater_at(self._state, 0.0)
        self.readings.append((measurement, curve))

    def trough(self) -> float | None:
        """Fitted temperature at the last recorded reading [°C] (``None`` if too few).

        Call once per cooling phase: each call adds the phase's slope to the running average.

        Returns
        -------
        float or None
            The trough temperature [°C], ``None`` with fewer than three readings.
        """
        window = self.readings[-self.samples :]
        free = fit_cooling(window)
        if free is None:
            return None
        self.phases += 1
        w = max(self.slope_weight, 1.0 / self.phases)
        self.slope = free[1] if self.slope is None else self.slope + w * (free[1] - self.slope)
        if w >= 1.0:
            return free[0]
        arrays = _cooling_arrays(window)  # fit_cooling(window, slope)'s α, without its β
        return None if arrays is None else _fixed_slope_offset(*arrays, self.slope)
