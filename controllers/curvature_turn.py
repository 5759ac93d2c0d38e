"""The camera-run gait's start-up turn: the onset's temperature from the strip's whole cooling.

The large-radius edge of a cycle is its radius at the next onset; the start-up's updates are
taken nearly deadbeat, so the camera noise of the frames around that one onset reaches the
first evaluated cycle whole.  Once the fast thermal modes have died out (every one but the
slowest is below 40 ms on gait-default) a strip cools along its slow mode alone: its
equivalent temperature, in the units of a *fine* table of the nominal steady states, is
c + A·exp(−t/τ), with τ the time constant the gait fitted to the strip's thermometer readings
(:func:`~controllers.curvature_model.fit_slow_mode`; within 1–2.5 % of the camera's on the
default set).  :func:`cooling_onset_error` fits c and A to the frames of the whole cooling and
takes the value at the onset: about 40 frames instead of six, and no assumption that the strip
cools or turns like the nominal one.  (The design's coarse table, linear in curvature between
knots, bends that curve: its chord lies up to 0.22 K below the map next to the nominal onset.)
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

__all__ = ["cooling_onset_error"]

Array = NDArray[np.float64]


def cooling_onset_error(
    frames: Sequence[tuple[float, float | None]],
    onset: float,
    start: float,
    tau: float,
    nominal_onset_mm: float,
    fine_map: tuple[Array, Array],
    min_frames: int = 8,
    weighted: bool = True,
) -> float | None:
    """The strip's error at the onset [K] from its whole cooling, one exponential of ``tau``.

    The strip's equivalent temperature (the heater temperature at which the nominal strip's
    steady state has the frame's curvature, in ``fine_map``'s units) over the frames in
    [``start``, ``onset``] is fitted by c + A·exp(−(phase − onset)/``tau``), c and A by linear
    least squares; the strip's onset value c + A less the nominal orbit's.

    Parameters
    ----------
    frames : sequence of (float, float or None)
        (phase [s], radius [mm]; None for a lost frame).
    onset, start : float
        Phase of the onset and of the first frame fitted [s] (after the heating end, once the
        fast modes have died out).
    tau : float
        The strip's slow time constant [s].
    nominal_onset_mm : float
        The nominal orbit's radius at the onset [mm].
    fine_map : (ndarray, ndarray)
        Curvature [1/m] (increasing) and heater temperature [°C] of the nominal steady states.
    min_frames : int
        Fewer usable frames (flat ones and those beyond the map's ends left out) give None.
    weighted : bool
        Weight each frame by the inverse of its noise in kelvin, dT/d(ln κ) of the map at its
        value (the camera's noise is relative to the radius); False: a plain fit.

    Returns
    -------
    float or None
        [K], in the fine map's units.
    """
    kappa, temps = fine_map
    phases, values = [], []
    for phase, radius in frames:
        if radius is None or not start - 1e-9 <= phase <= onset + 1e-9:
            continue
        k = 1e3 / radius if radius > 0 else 0.0
        if kappa[0] < k < kappa[-1]:  # a flat frame or one past the hottest state has no slope
            phases.append(phase)
            values.append(float(np.interp(k, kappa, temps)))
    if len(values) < min_frames or not tau > 0.0:
        return None
    decay = np.exp(-(np.asarray(phases) - onset) / tau)
    design = np.column_stack([np.ones_like(decay), decay])
    y = np.asarray(values)
    if weighted:
        # a frame's relative radius noise is kelvin-sized by dT/d(ln kappa) at its curvature:
        # 0.1 K per 2 % at the onset, 0.2-0.3 K early in the cooling; weight by its inverse
        curved = kappa > 0.0  # the map starts at the flat strip's curvature, 0
        per_log = np.gradient(temps[curved], np.log(kappa[curved]))
        spread = np.interp(y, temps[curved], per_log)
        design, y = design / spread[:, None], y / spread
    coef = np.linalg.lstsq(design, y, rcond=None)[0]
    return float(coef[0] + coef[1] - np.interp(1e3 / nominal_onset_mm, kappa, temps))
