"""Design-time pieces of the camera-run gait that need only the nominal model.

:func:`_static_map` is the nominal steady states' curvature-to-temperature map (the
equivalent temperature's table); :func:`_boost_rule` fits
:meth:`~controllers.curvature_plan.CurvatureGaitDesign.boost_end` to the nominal boost;
:func:`_cycle_frames` and :func:`_statistics` cut and summarise a design recording's frames.
All are used by :func:`controllers.curvature_gait.design_curvature_gait` only.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from plant import Plant

from .curvature_plan import Array, CurvatureGaitDesign, Frames
from .design_model import ModalModel
from .orientation import bending_sign

__all__ = ["damped_newton"]

_FLAT_MM = 400.0  # a flat frame counts as this radius [mm] in the design's log statistics


def _static_map(plant: Plant, points: int = 200) -> tuple[Array, Array]:
    """The nominal steady states' (curvature [1/m], heater temperature [°C]), curvature rising.

    Powers from 0 to twice the one that holds the design's temperature limit (or 150 °C); the
    part below the shrink onset (no curvature change) is dropped, so the map is invertible.
    """
    model = ModalModel(plant)
    unit = float(model.outputs(model.steady_state(1.0), 1.0).T_heater[0]) - model.ambient
    powers = np.linspace(0.0, 2.0 * (150.0 - model.ambient) / unit, points)
    states = np.array([model.steady_state(p) for p in powers])
    out = model.outputs(states, powers)
    # bending curvature (controllers.orientation): radius 1e3 / kappa whichever face it curls to
    kappa = bending_sign(model) * np.asarray(out.curvature)
    temps = np.asarray(out.T_heater)
    # from the last state still at the flat strip's curvature on, strictly rising
    # (and up to the most curved one: beyond the shrink curve's end the map would fold back)
    start = int(np.flatnonzero(kappa <= kappa[0] + 1e-9)[-1])
    stop = int(np.argmax(kappa)) + 1
    kappa, temps = kappa[start:stop], temps[start:stop]
    rising = np.concatenate([[True], np.diff(kappa) > 0])
    return kappa[rising], temps[rising]


def _boost_rule(
    plant: Plant, design: CurvatureGaitDesign, tau_factor: float = 3.0
) -> CurvatureGaitDesign:
    """Fit :meth:`CurvatureGaitDesign.boost_end` to the nominal plan's boost.

    The start ratio is the nominal orbit's equivalent temperature rise above ambient at the
    onset over that at the heating end; the fraction makes the rule return the nominal boost
    end at the nominal hold duty.
    """
    model = ModalModel(plant)
    # a longer time constant than the slow mode's shortens the boosts of the strips that need
    # a high hold duty (more convection, a colder room): they overshot with the mode's own
    tau = tau_factor / float(model.rates[0])
    ambient = model.ambient
    onset = float(np.interp(0.0, design.phase, design.temperature))
    hot = float(np.interp(design.plan[2], design.phase, design.temperature))
    r0 = (onset - ambient) / (hot - ambient)
    room = 1.0 / float(design.plan[1]) - r0
    fraction = room * (1.0 - math.exp(-float(design.plan[0]) / tau)) / (1.0 - r0)
    return dataclasses.replace(design, slow_tau=tau, start_ratio=r0, boost_fraction=fraction)


def _cycle_frames(
    run: Any, start: float, design: CurvatureGaitDesign
) -> list[tuple[float, float | None]]:
    """A run's frames from ``start`` [s] to two slots past the period, as phases [s]."""
    t, r = run.frames[:, 0], run.frames[:, 1]
    sel = (t >= start - 1e-9) & (t <= start + design.period + 2 * design.slot - 0.1)
    return [(float(a - start), float(b)) for a, b in zip(t[sel], r[sel], strict=True)]


def _statistics(frames: Frames, plan: Array, windows: Array) -> Array:
    """Mean log radius [log mm] over the boost, hold and turn windows of one cycle."""
    out = np.empty(3)
    anchors = (plan[0], plan[2], 0.0)
    for k in range(3):
        lo, hi = anchors[k] + windows[k][0], anchors[k] + windows[k][1]
        vals = [math.log(min(r, _FLAT_MM)) for p, r in frames if r and lo - 1e-9 <= p <= hi + 1e-9]
        out[k] = float(np.mean(vals)) if vals else math.nan  # no frame read: no level
    return out


def damped_newton(
    residual: Callable[[Array], Array], start: Array, steps: Array, lower: Array, upper: Array
) -> tuple[Array | None, Array, Array]:
    """Newton with forward-difference Jacobians and step halving on a rough residual.

    Stops at a largest residual below 1e-4; the iterates stay in [``lower``, ``upper``] (an
    entry at its upper bound is differenced backwards); a step is halved (up to 6 times)
    while the residual it leads to is not finite (a flat strip's infinite radius) or not
    smaller. When the iteration stops short, a largest residual below 5e-3 is accepted: the
    radii are read from sampled frames, so near the solution the residual is rough at ~5e-4
    in log radius, and 0.5 % is inside the aims' 1.5–2 % margins within the band.

    Parameters
    ----------
    residual : callable
        Maps a plan (n,) to its residual (m,) [log mm, -]; not finite where it cannot be read.
    start : ndarray
        The first plan (n,).
    steps : ndarray
        Forward-difference step of each plan entry (n,) [s, -, s].
    lower, upper : ndarray
        Bounds of the plan's entries (n,).

    Returns
    -------
    solution : ndarray or None
        The accepted plan, or None (a non-finite start, or a residual above 5e-3 when the
        iteration stopped: no descent, a non-finite or singular Jacobian, 12 iterations).
    residual : ndarray
        The last residual.
    last : ndarray
        The last iterate (what the failure message reports on).
    """

    def size(res: Array) -> float:
        return float(np.max(np.abs(res))) if np.all(np.isfinite(res)) else math.inf

    plan = np.array(start, dtype=float)
    res = residual(plan)
    for _ in range(12):
        if size(res) < 1e-4:
            return plan, res, plan
        if size(res) == math.inf:
            return None, res, plan
        jac = np.empty((res.size, plan.size))
        for j in range(plan.size):
            dp = np.zeros(plan.size)
            # a backward difference at the upper bound (a duty of 1.01 is clipped: no slope)
            dp[j] = steps[j] if plan[j] + steps[j] <= upper[j] else -steps[j]
            jac[:, j] = (residual(plan + dp) - res) / dp[j]
        if not np.all(np.isfinite(jac)):
            break  # a flat (infinite-radius) neighbour: no usable slope here
        try:
            step = np.linalg.solve(jac, res)
        except np.linalg.LinAlgError:  # e.g. the hold duty at full power: a column of zeros
            break
        for _ in range(6):
            moved = np.clip(plan - step, lower, upper)
            trial = residual(moved)
            if size(trial) < size(res):
                break
            step = step / 2.0
        else:
            break
        plan, res = moved, trial
    return (plan if size(res) < 5e-3 else None), res, plan
