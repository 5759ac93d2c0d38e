"""The strip as the camera-run gait identifies it: one slow thermal mode, fitted to its readings.

The strip's slowest thermal mode is seconds long (8.7 s on gait-default's nominal strip, 6.9 s
with 25 % more convection, 11.5 s with 25 % less), every other one below 40 ms, so over whole
heater slots the heater reading rises above the room's as one first-order lag,
x(n+1) = a·x(n) + (1 − a)·G·u(n), a = exp(−slot/τ), with the slot's duty u.
:func:`fit_slow_mode` fits (τ, G) to the readings of the first cycles (their rise above the
first reading, so the thermometer's bias cancels); :func:`cycle_levels` runs a cycle's plan on
that model; :func:`model_plan` finds the plan whose cycle lands a measured error on its aim.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import lfilter

from .curvature_plan import Array, plan_duties

__all__ = [
    "SlowMode",
    "boost_response",
    "cycle_levels",
    "fit_slow_mode",
    "levels_at",
    "mode_response",
    "model_plan",
    "slow_mode_run",
]

#: (time constant [s], reading rise per unit duty at steady state [K])
SlowMode = tuple[float, float]


def slow_mode_run(mode: SlowMode, duties: Array, slot: float, x0: float = 0.0) -> Array:
    """The slow mode's rise [K] at every slot start of a run of ``duties`` (and after the last).

    Parameters
    ----------
    mode : (float, float)
        Time constant τ [s] and steady rise per unit duty G [K].
    duties : ndarray (n,)
        Duty of each slot [-].
    slot : float
        Slot length [s].
    x0 : float
        Rise at the first slot start [K].

    Returns
    -------
    ndarray (n + 1,)
        x(0) = ``x0``, x(k + 1) = a·x(k) + (1 − a)·G·u(k), a = exp(−slot/τ) [K].
    """
    tau, gain = mode
    a = math.exp(-slot / tau)
    u = np.concatenate([np.asarray(duties, dtype=float), [0.0]])
    # x(k+1) - a x(k) = (1-a) G u(k): a first-order IIR filter started at x0
    out, _ = lfilter([0.0, (1.0 - a) * gain], [1.0, -a], u, zi=[x0])
    return np.asarray(out, dtype=float)


def fit_slow_mode(
    times: Sequence[float] | Array,
    readings: Sequence[float] | Array,
    duties: Array,
    slot: float,
    guess: SlowMode,
) -> SlowMode | None:
    """Least-squares (τ, G) of the readings' rise above the first one, from a cold start.

    Parameters
    ----------
    times : sequence of float
        Reading times from the run's start [s] (slot starts; lost readings left out).
    readings : sequence of float
        Their rise above the heater-off strip's reading [K].
    duties : ndarray
        The duty of every slot from the start [-].
    slot : float
        Slot length [s].
    guess : (float, float)
        Start of the search (the nominal strip's mode).

    Returns
    -------
    (float, float) or None
        τ [s] and G [K] within 1/3–3 times the guess; None for fewer than 8 readings or a fit
        on a bound.
    """
    index = np.rint(np.asarray(times) / slot).astype(int)
    y = np.asarray(readings, dtype=float)
    keep = (index <= len(duties)) & np.isfinite(y)
    index, y = index[keep], y[keep]
    if y.size < 8:
        return None

    def residual(q: Array) -> Array:
        run = slow_mode_run((math.exp(q[0]), math.exp(q[1])), duties, slot)
        return np.asarray(run[index] - y, dtype=float)

    start = np.log(np.asarray(guess, dtype=float))
    box = (start - math.log(3.0), start + math.log(3.0))
    fit = least_squares(residual, start, bounds=box, x_scale=1.0)
    if np.any(np.isclose(fit.x, box[0])) or np.any(np.isclose(fit.x, box[1])):
        return None
    return float(math.exp(fit.x[0])), float(math.exp(fit.x[1]))


def cycle_levels(
    mode: SlowMode, plan: Array, x0: float, period: float, slot: float, hold_lag: float = 1.0
) -> Array:
    """The slow mode's (hold, turn) levels [K] of one cycle run on ``plan`` from rise ``x0``.

    Parameters
    ----------
    mode : (float, float)
        τ [s] and G [K].
    plan : ndarray (3,)
        ``boost_end`` [s], ``hold_duty`` [-], ``heat_end`` [s] (:func:`plan_duty`).
    x0 : float
        Rise at the cycle start [K].
    period, slot : float
        Cycle and slot length [s].
    hold_lag : float
        The hold level is the rise this long before the heating end [s] (the middle of the
        camera's hold window).

    Returns
    -------
    ndarray (2,)
        Rise at ``heat_end − hold_lag`` and at the period's end [K]; each slot's duty is spread
        over the slot, so both are continuous in the plan.
    """
    at = float(plan[2]) - hold_lag
    return levels_at(mode, plan, x0, period, slot, (at, period))


def levels_at(
    mode: SlowMode, plan: Array, x0: float, period: float, slot: float, times: Sequence[float]
) -> Array:
    """The slow mode's rise [K] at ``times`` [s] of one cycle run on ``plan`` from ``x0``.

    Parameters
    ----------
    mode : (float, float)
        τ [s] and G [K].
    plan : ndarray (3,)
        The cycle's plan (:func:`plan_duty`).
    x0 : float
        Rise at the cycle start [K].
    period, slot : float
        [s].
    times : sequence of float
        Phases [s]; before the start: ``x0``, from the period's end on: the rise there.

    Returns
    -------
    ndarray
        The rise at each phase [K] (each slot's duty spread over the slot).
    """
    tau, gain = mode
    n = round(period / slot)
    duties = plan_duties(np.linspace(0.0, (n - 1) * slot, n), slot, plan)
    starts = slow_mode_run(mode, duties, slot, x0)  # at every slot start and the period's end
    at = np.asarray(times, dtype=float)
    k = np.clip(np.floor((at + 1e-12) / slot).astype(int), 0, n - 1)
    target = gain * duties[k]
    out = target + (starts[k] - target) * np.exp(-(at - k * slot) / tau)
    out[at >= period - 1e-12] = starts[n]
    out[at < 0] = x0
    return np.asarray(out, dtype=float)


def boost_response(mode: SlowMode, plan: Array, period: float, slot: float) -> float:
    """d(rise 1.5 s after the boost end − rise 1 s before the heating end)/d(boost end) [K/s].

    On the plan's periodic orbit (the boost window's level against the hold window's, as the
    gait's boost error), by a central difference of ±0.2 s in the boost end.

    Parameters
    ----------
    mode : SlowMode
        The strip's slow thermal mode (τ [s], G [K]).
    plan : ndarray (3,)
        ``boost_end`` [s], ``hold_duty`` [-], ``heat_end`` [s].
    period : float
        Gait period [s].
    slot : float
        Control slot [s].

    Returns
    -------
    float
        The boost error's sensitivity to the boost end [K/s].
    """
    start_levels = (cycle_levels(mode, plan, x, period, slot)[1] for x in (0.0, 1.0))
    turn0, turn1 = start_levels
    start = float(turn0 / (1.0 - (turn1 - turn0)))
    pair = []
    for sign in (1.0, -1.0):
        moved = np.array(plan, dtype=float)
        moved[0] += sign * 0.2
        at = (float(moved[0]) + 1.5, float(moved[2]) - 1.0)
        level = levels_at(mode, moved, start, period, slot, at)
        pair.append(float(level[0] - level[1]))
    return (pair[0] - pair[1]) / 0.4


def model_plan(
    mode: SlowMode,
    error: Array,
    ran: tuple[Array, float],
    start: float,
    boost_end: Callable[[float], float],
    bounds: tuple[Array, Array],
    period: float,
    slot: float,
    scale: Array,
    iterations: int = 8,
) -> Array | None:
    """The plan whose cycle, started from ``start``, lands the measured error on zero.

    Parameters
    ----------
    mode : (float, float)
        The strip's τ [s] and G [K].
    error : ndarray (2,)
        The (hold, turn) errors [K] the camera measured on the cycle that ran ``ran``.
    ran : (ndarray (3,), float)
        That cycle's plan and its start rise [K].
    start : float
        The next cycle's start rise [K].
    boost_end : callable
        ``boost_end(hold_duty) -> float`` [s], the boost rule of the plan.
    bounds : (ndarray (3,), ndarray (3,))
        Lower and upper bounds of the plan.
    period, slot : float
        [s].
    scale : ndarray (2,)
        The camera's kelvin per kelvin of the slow mode for the hold and the turn [-].
    iterations : int
        Newton steps.

    Returns
    -------
    ndarray (3,) or None
        The plan (``boost_end`` from the rule); None when the measured errors are not both
        finite or the Newton steps do not reach 0.02 K.
    """
    if not np.all(np.isfinite(error)):
        return None
    plan0, x_ran = ran
    base = cycle_levels(mode, plan0, x_ran, period, slot)
    lower, upper = bounds
    rule = boost_end

    def plan_of(q: Array) -> Array:
        duty = float(np.clip(q[0], lower[1], upper[1]))
        heat_end = float(np.clip(q[1], lower[2], upper[2]))
        boost = float(np.clip(rule(duty), lower[0], heat_end))
        return np.array([boost, duty, heat_end])

    def residual(q: Array) -> Array:
        levels = cycle_levels(mode, plan_of(q), start, period, slot)
        return np.asarray(error + scale * (levels - base), dtype=float)

    q = np.array([float(plan0[1]), float(plan0[2])])
    steps = np.array([1e-3, 1e-2])
    for _ in range(iterations):
        res = residual(q)
        if np.all(np.abs(res) < 0.02):
            return plan_of(q)
        jac = np.empty((2, 2))
        for j in range(2):
            dq = np.zeros(2)
            dq[j] = steps[j]
            jac[:, j] = (residual(q + dq) - res) / steps[j]
        try:
            move = -np.linalg.solve(jac, res)
        except np.linalg.LinAlgError:
            return None
        q = np.clip(q + move, [lower[1], lower[2]], [upper[1], upper[2]])
    res = residual(q)
    return plan_of(q) if np.all(np.abs(res) < 0.02) else None


def mode_response(
    mode: SlowMode,
    plan: Array,
    period: float,
    slot: float,
    boost_end: Callable[[float], float],
    steps: tuple[float, float, float] = (0.2, 0.02, 0.2),
) -> tuple[Array, Array]:
    """The slow mode's response to the plan on the plan's own periodic orbit.

    Parameters
    ----------
    mode : (float, float)
        τ [s] and G [K].
    plan : ndarray (3,)
        ``boost_end`` [s], ``hold_duty`` [-], ``heat_end`` [s].
    period, slot : float
        [s].
    boost_end : callable
        ``boost_end(hold_duty) -> float`` [s]: the boost follows the hold duty (its offset
        from the rule at ``plan`` kept) when the duty moves.
    steps : (float, float, float)
        Central-difference steps [s, -, s].

    Returns
    -------
    ndarray (2, 3)
        d(hold, turn level)/d(plan) [K/s, K, K/s] of one cycle started on the orbit.
    ndarray (2,)
        d(hold, turn level)/d(start level) [-]: what one kelvin more at the cycle start adds.
    """
    # the start level of the periodic orbit: the turn is affine in the start level
    levels0 = cycle_levels(mode, plan, 0.0, period, slot)
    levels1 = cycle_levels(mode, plan, 1.0, period, slot)
    carry = levels1 - levels0
    start = float(levels0[1] / (1.0 - carry[1]))
    offset = float(plan[0]) - boost_end(float(plan[1]))
    jac = np.empty((2, 3))
    for j in range(3):
        pair = []
        for sign in (1.0, -1.0):
            moved = np.array(plan, dtype=float)
            moved[j] += sign * steps[j]
            if j == 1:
                moved[0] = boost_end(float(moved[1])) + offset
            pair.append(cycle_levels(mode, moved, start, period, slot))
        jac[:, j] = (pair[0] - pair[1]) / (2 * steps[j])
    return jac, carry
