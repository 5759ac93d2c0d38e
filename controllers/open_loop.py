"""Open-loop playback of a pulsed schedule through the PWM heater (the feedforward controller)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .feedforward import PulsedGait, pulse_duties

__all__ = ["OpenLoopGait"]


@dataclass
class OpenLoopGait:
    """Plays a :class:`~controllers.feedforward.PulsedGait` without feedback.

    The duty of a slot is the overlap of the slot with the on-phase, times power / P_max, so the
    average power of every slot equals the schedule's: the pattern of
    :func:`~controllers.feedforward.pulse_duties`, which the design solved for.

    Attributes
    ----------
    gait : PulsedGait
    power_max : float
        Nominal heater capability [W] the duty refers to.
    sample_time : float
        Control slot [s] (the PWM period).
    """

    gait: PulsedGait
    power_max: float
    sample_time: float = 0.5
    name: str = "feedforward"
    cycle_starts: list[float] = field(default_factory=list)
    _duties: np.ndarray | None = field(default=None, repr=False)

    def reset(self) -> None:
        """Forget the recorded cycle starts."""
        self.cycle_starts = []

    def step(self, t: float, measurement: float | None) -> float:
        """Duty for the slot [t, t + sample_time) (the measurement is ignored).

        Parameters
        ----------
        t : float
            Slot start [s].
        measurement : float or None
            Ignored.

        Returns
        -------
        float
            Duty for the slot [-].
        """
        period = self.gait.period
        k = int((t + 1e-9) // period)
        if not self.cycle_starts or self.cycle_starts[-1] < k * period - 1e-9:
            self.cycle_starts.append(k * period)
        if self._duties is None:
            self._duties = pulse_duties(
                self.gait.power, self.gait.on_time, period, self.power_max, self.sample_time
            )
        j = round((t - k * period) / self.sample_time) % self._duties.size
        return float(self._duties[j])
