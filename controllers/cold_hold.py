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

__all__ = ["ColdHoldPhase", "ColdHoldPoint", "cold_hold_point", "hold_duty"]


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
        if len(self.readings) < 3:
            return None
        pairs = zip(self.readings, self.slots, strict=True)
        y = np.array([r[0] - profile.get(j, 0.0) for r, j in pairs])
        m = np.array([r[1] for r in self.readings])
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
