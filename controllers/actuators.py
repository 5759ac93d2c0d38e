"""Heater (saturation, PWM) and heater-resistance thermometer models.

Controllers command a *duty* d ∈ [0, 1] per control slot: the fraction of the heater's capability
``power_max``.  A PWM heater switches fully on for d·T_pwm at the start of the slot and off for the
rest; a continuous heater delivers d·P_max for the whole slot.  A duty is what a real driver
controls, so a heater weaker than designed (``power_max`` mismatch) gives less power for the same
command and the feedback has to notice.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["Heater", "HeaterSensor"]


@dataclass(frozen=True)
class Heater:
    """A heater with 0 ≤ P ≤ ``power_max``, continuous or PWM.

    Attributes
    ----------
    power_max : float
        Power when fully on [W].
    pwm_period : float
        PWM period [s]; 0 means continuous (linear) power.
    resolution : int
        Duty steps per period (e.g. 256 for an 8-bit timer); 0 means unquantised.
    """

    power_max: float
    pwm_period: float = 0.5
    resolution: int = 0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.power_max) and self.power_max > 0):
            raise ValueError(f"Heater.power_max must be > 0 W, got {self.power_max!r}")
        if not (math.isfinite(self.pwm_period) and self.pwm_period >= 0):
            raise ValueError(f"Heater.pwm_period must be >= 0 s, got {self.pwm_period!r}")
        if self.resolution < 0:
            raise ValueError(f"Heater.resolution must be >= 0, got {self.resolution!r}")

    def quantise(self, duty: float) -> float:
        """Clip a duty to [0, 1] and round it to the PWM resolution.

        Parameters
        ----------
        duty : float
            The asked duty [-] (non-finite: 0).

        Returns
        -------
        float
            The duty in [0, 1] on the PWM grid [-].
        """
        d = min(1.0, max(0.0, float(duty))) if math.isfinite(duty) else 0.0
        if self.resolution:
            d = round(d * self.resolution) / self.resolution
        return d

    def segments(self, duty: float, slot: float) -> list[tuple[float, float]]:
        """Power segments (duration [s], power [W]) that realise ``duty`` over one slot.

        Parameters
        ----------
        duty : float
            Duty of the slot [-] (quantised first).
        slot : float
            Slot length [s].

        Returns
        -------
        list of (float, float)
            (duration [s], power [W]) pieces, zero-length ones left out.
        """
        # a duty already on the grid (a controller's quantised one) is kept as it is
        d = float(duty) if not self.resolution and 0.0 < duty <= 1.0 else self.quantise(duty)
        if self.pwm_period == 0.0:
            return [(slot, d * self.power_max)]
        on = d * slot
        off = slot - on
        if on > 0.0:
            return [(on, self.power_max), (off, 0.0)] if off > 0.0 else [(on, self.power_max)]
        return [(off, 0.0)] if off > 0.0 else []


@dataclass
class HeaterSensor:
    """The heater's own resistance used as a thermometer of the heater plane.

    Attributes
    ----------
    noise : float
        Gaussian noise, RMS [K].
    bias : float
        Constant offset [K].
    dropout : float
        Probability that a sample is lost (returned as ``None``).
    seed : int
        Random seed, so runs are reproducible.
    """

    noise: float = 0.0
    bias: float = 0.0
    dropout: float = 0.0
    seed: int = 0
    _rng: np.random.Generator = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.noise) and self.noise >= 0):
            raise ValueError(f"HeaterSensor.noise must be >= 0 K, got {self.noise!r}")
        if not math.isfinite(self.bias):
            raise ValueError(f"HeaterSensor.bias must be finite, got {self.bias!r}")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"HeaterSensor.dropout must lie in [0, 1), got {self.dropout!r}")
        self._rng = np.random.default_rng(self.seed)

    def read(self, true_temperature: float) -> float | None:
        """One sample [°C] of the true heater-plane temperature, or ``None`` if dropped.

        Parameters
        ----------
        true_temperature : float
            The heater-plane temperature [°C].

        Returns
        -------
        float or None
            The reading [°C] (bias and noise added), ``None`` when the sample is lost.
        """
        if self.dropout and self._rng.random() < self.dropout:
            return None
        return float(true_temperature + self.bias + self.noise * self._rng.standard_normal())
