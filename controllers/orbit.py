"""Periodic orbits of a duty sequence on the exact modal model (no CasADi).

A gait designed by the OCP (:mod:`controllers.ocp`) on a reduced, kink-smoothed model is checked
here on the exact piecewise-linear model, with each duty realised by the heater's own segments
(:meth:`~controllers.actuators.Heater.segments`: PWM, or continuous power when
``pwm_period = 0``): :func:`verify_periodic_duties`.  The MPC's learning targets come from the
same orbit: :func:`orbit_profile` (heater temperature and curvature at the slot starts),
:func:`orbit_hold` and :func:`hold_core` (the cold hold), :func:`orbit_peak_and_hold` (what the
MPC measures each period) and :func:`kappa_per_kelvin` (how curvature follows the heater
temperature there).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from plant import radius_mm

from .actuators import Heater
from .closed_loop import chord_mm
from .design_model import ModalModel
from .ocp import smooth_curvature
from .orientation import bending_sign

__all__ = [
    "GaitCheck",
    "duty_segments",
    "hold_core",
    "kappa_per_kelvin",
    "orbit_hold",
    "orbit_peak_and_hold",
    "orbit_profile",
    "verify_periodic_duties",
]

Array = NDArray[np.float64]
Segments = list[tuple[float, float]]


def duty_segments(duty: Sequence[float] | Array, heater: Heater, slot: float) -> list[Segments]:
    """The (duration [s], power [W]) segments of each slot's duty [-], as ``heater`` realises it.

    Parameters
    ----------
    duty : sequence of float or ndarray
        Duty per slot [-].
    heater : controllers.Heater
        Capability [W] and PWM period [s].
    slot : float
        Slot length [s].

    Returns
    -------
    list of Segments
        One list of (duration [s], power [W]) per slot.
    """
    return [heater.segments(float(d), slot) for d in duty]


def _periodic_start(model: ModalModel, per_slot: list[Segments]) -> Array:
    """State at the start of the periodic orbit of the repeated slot segments."""
    return model.periodic_start([seg for segs in per_slot for seg in segs])


def _heater_temperature(model: ModalModel, x: Array, power: float) -> float:
    """Heater-plane temperature [°C] of state ``x`` with input left limit ``power`` [W]."""
    return float(model.layout.split(model.temperatures(x, power)).heater[0])


@dataclass(frozen=True)
class GaitCheck:
    """A duty sequence's periodic orbit on the exact (piecewise-linear, full-order) model.

    Attributes
    ----------
    min_radius_mm, max_radius_mm : float
        Orbit extremes [mm] over densely sampled heater segments.
    peak_T_C : float
        Highest temperature anywhere [°C].
    energy_per_cycle_J : float
        Heater energy per period [J].
    stride_mm : float
        Chord difference between the extremes [mm].
    speed_mm_s : float
        Stride per period [mm/s].
    energy_per_mm_J : float
        Energy per mm of stride [J/mm].
    period_s : float
        Period [s].
    smoothing_error : float
        Largest abs(κ_smooth − κ_exact) along the orbit [1/m].
    """

    min_radius_mm: float
    max_radius_mm: float
    peak_T_C: float
    energy_per_cycle_J: float
    stride_mm: float
    speed_mm_s: float
    energy_per_mm_J: float
    period_s: float
    smoothing_error: float


def verify_periodic_duties(
    model: ModalModel,
    duty: Sequence[float] | Array,
    slot: float,
    heater: Heater,
    strip_length: float,
    samples: int = 16,
    smoothing_K: float = 1.0,
) -> GaitCheck:
    """Periodic orbit of ``duty`` repeated, realised by ``heater.segments`` on ``model``.

    The orbit starts at its periodic state (:meth:`ModalModel.periodic_start`) and is sampled
    ``samples`` times per heater segment; the extremes, the peak over the whole profile and the
    smoothing error are taken over these samples.

    Parameters
    ----------
    model : ModalModel
        The exact verification model (e.g. 12 modes, 8 Gauss points).
    duty : sequence of float or ndarray
        One period's duties [-], one per slot of ``slot`` [s].
    slot : float
        Slot length [s].
    heater : controllers.actuators.Heater
        Realises each duty as segments (PWM or continuous).
    strip_length : float
        Strip length for the stride [m].
    samples : int
        Samples per segment [-].
    smoothing_K : float
        Kink width used by the OCP [K], to measure the smoothing error on this orbit.

    Returns
    -------
    GaitCheck
        Extremes, peak temperature, energy, stride and the measured smoothing error.
    """
    segments = [seg for segs in duty_segments(duty, heater, slot) for seg in segs]
    x0 = model.periodic_start(segments)
    _, xs, ps = model.trajectory(x0, segments, samples, power_before=segments[-1][1])
    temps = model.temperatures(xs, ps)
    out = model.outputs(xs, ps)
    radii = radius_mm(out.curvature)
    lo, hi = float(np.min(radii)), float(np.max(radii))
    energy = float(sum(length * power for length, power in segments))
    stride = float(abs(chord_mm(hi, strip_length) - chord_mm(lo, strip_length)))
    period = float(len(duty) * slot)
    nodes = model.layout.split(temps).nodes
    smooth = smooth_curvature(model, nodes, smoothing_K) if smoothing_K > 0 else out.curvature
    return GaitCheck(
        min_radius_mm=lo,
        max_radius_mm=hi,
        peak_T_C=float(np.max(out.T_max)),
        energy_per_cycle_J=energy,
        stride_mm=stride,
        speed_mm_s=stride / period,
        energy_per_mm_J=energy / stride if stride > 0 else math.inf,
        period_s=period,
        smoothing_error=float(np.max(np.abs(smooth - out.curvature))),
    )


# ----------------------------------------------------------------------------------------------
# what the MPC measures on the nominal orbit


def hold_core(hold: NDArray[np.bool_], trim: tuple[int, int]) -> NDArray[np.bool_]:
    """The hold slots at least ``trim[0]`` slots after and ``trim[1]`` before its edges.

    ``hold`` is cyclic (phase within the period).  A hold that would vanish is returned whole.

    Parameters
    ----------
    hold : ndarray of bool
        The hold slots of one period (:func:`orbit_hold`).
    trim : (int, int)
        Slots left out after the hold's start and before its end.

    Returns
    -------
    ndarray of bool
        The trimmed hold (``hold`` itself, copied, when fewer than 3 slots would remain).
    """
    n = hold.size
    core = hold.copy()
    for i in np.flatnonzero(hold):
        before = [hold[(i - j) % n] for j in range(1, trim[0] + 1)]
        after = [hold[(i + j) % n] for j in range(1, trim[1] + 1)]
        core[i] = all(before) and all(after)
    return core if core.sum() >= 3 else hold.copy()


def orbit_profile(
    model: ModalModel, duty: Array, heater: Heater, slot: float
) -> tuple[Array, Array, float]:
    """Heater temperature [°C] and curvature [1/m] at the slot starts of the periodic orbit.

    Also returns the peak: the highest heater temperature at the end of the first segment of a
    slot with duty > 0 (PWM: the switch-off instant) [°C].  The orbit is the one of ``duty``
    (quantised by ``heater``) [-] in slots of ``slot`` [s] on ``model``.

    Parameters
    ----------
    model : ModalModel
        The design model.
    duty : ndarray
        Duty per slot [-].
    heater : controllers.Heater
        Capability [W] and PWM period [s].
    slot : float
        Slot length [s].

    Returns
    -------
    temperature : ndarray
        Heater temperature at each slot start [°C].
    curvature : ndarray
        Curvature at each slot start [1/m].
    peak : float
        The peak heater temperature [°C] (``-inf`` when no slot heats).
    """
    duty = np.asarray([heater.quantise(float(d)) for d in duty])
    per_slot = duty_segments(duty, heater, slot)
    x = _periodic_start(model, per_slot)
    peak = -math.inf
    t_start, k_start = [], []
    for d, segs in zip(duty, per_slot, strict=True):
        out = model.outputs(x, 0.0)
        t_start.append(float(out.T_heater[0]))
        k_start.append(float(out.curvature[0]))
        if d > 0.0 and segs:
            x_on = model.run(x, segs[:1])
            peak = max(peak, _heater_temperature(model, x_on, segs[0][1]))
        x = model.run(x, segs)
    return np.array(t_start), np.array(k_start), peak


def orbit_hold(kappa: Array, hold_fraction: float = 0.05) -> NDArray[np.bool_]:
    """Slots whose curvature [1/m] lies within ``hold_fraction`` [-] of the span above the min.

    Parameters
    ----------
    kappa : ndarray
        Bending curvature at each slot start [1/m] (:func:`orbit_profile`'s times
        :func:`controllers.bending_sign`: the cold hold is its minimum on either face).
    hold_fraction : float
        Fraction of the curvature span above its minimum [-].

    Returns
    -------
    ndarray of bool
        True for the slots of the cold hold.
    """
    return np.asarray(kappa <= kappa.min() + hold_fraction * (kappa.max() - kappa.min()))


def orbit_peak_and_hold(
    model: ModalModel,
    duty: Array,
    heater: Heater,
    slot: float,
    hold_fraction: float = 0.05,
    trim: tuple[int, int] = (0, 0),
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """The MPC's measured targets on the periodic orbit of ``duty`` (nominal model).

    Returns ``(y, hold)``: ``y`` = (peak, hold level) heater temperature [°C] and ``hold`` the
    slots (phase within the period) of the cold hold.  Peak: the highest heater temperature at a
    switch-off instant (end of the on-part of a slot with duty > 0).  Hold level: the mean heater
    temperature at the starts of the slots whose curvature lies within ``hold_fraction`` [-] of
    the orbit's span above its minimum — on the optimal gait the cold edge is *held* at a
    constant heater temperature for most of the period, so this mean is the measurable proxy of
    the large-radius extreme (and averages the sensor noise over many readings) — without the
    ``trim`` slots at the hold's edges (:func:`hold_core`).  (Not to be confused with
    :func:`controllers.feedforward.orbit_extremes`, the radius extremes of a pulsed gait.)

    Parameters
    ----------
    model : ModalModel
        The nominal design model.
    duty : ndarray
        Duty per slot [-].
    heater : controllers.Heater
        Capability [W] and PWM period [s].
    slot : float
        Slot length [s].
    hold_fraction : float
        As :func:`orbit_hold` [-].
    trim : (int, int)
        As :func:`hold_core` [slots].

    Returns
    -------
    y : ndarray, shape (2,)
        (peak, hold level) heater temperature [°C].
    hold : ndarray of bool
        The slots of the (trimmed) cold hold.
    """
    t_start, k_start, peak = orbit_profile(model, duty, heater, slot)
    # the cold hold is the smallest *bending* curvature (controllers.orientation)
    sign = bending_sign(model, heater.power_max)
    hold = hold_core(orbit_hold(sign * k_start, hold_fraction), trim)
    return np.array([peak, float(np.mean(t_start[hold]))]), hold


def kappa_per_kelvin(model: ModalModel, duty: Array, heater: Heater, slot: float) -> Array:
    """Secant d(curvature)/d(heater T) [1/m/K] near the hot and the cold extreme of the orbit.

    The profile above ambient is scaled by ±2 % at the orbit's states of largest and smallest
    curvature; returns (hot, cold).  ``duty`` [-] in slots of ``slot`` [s], realised by
    ``heater``.

    Parameters
    ----------
    model : ModalModel
        The design model.
    duty : ndarray
        Duty per slot [-].
    heater : controllers.Heater
        Capability [W] and PWM period [s].
    slot : float
        Slot length [s].

    Returns
    -------
    ndarray, shape (2,)
        (hot, cold) secants [1/(m K)].
    """
    duty = np.asarray([heater.quantise(float(d)) for d in duty])
    per_slot = duty_segments(duty, heater, slot)
    x = _periodic_start(model, per_slot)
    temps = []
    for segs in per_slot:
        for length, power in segs:
            x = model.advance(x, length, power)
            temps.append(model.temperatures(x, power)[0])
    layout = model.layout
    arr = np.array(temps)
    # bending curvature (controllers.orientation): the hot extreme is its largest value
    sign = bending_sign(model, heater.power_max)
    kap = sign * np.asarray(model.cmap(layout.split(arr).nodes), dtype=float)
    out = []
    for i in (int(np.argmax(kap)), int(np.argmin(kap))):
        base = layout.split(model.base_temperature[None, :])
        rise = layout.split(arr[i] - model.base_temperature)
        hi = base.nodes[0] + rise.nodes * 1.02
        lo = base.nodes[0] + rise.nodes * 0.98
        dk = sign * (float(model.cmap(hi[None, :])[0]) - float(model.cmap(lo[None, :])[0]))
        out.append(dk / (0.04 * float(rise.heater)))
    return np.array(out)
