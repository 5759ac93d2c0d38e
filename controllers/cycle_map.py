"""The cycle map of the cycle regulator: (power, on-time) → (peak, trough), and its solve.

The knobs θ = (P, t_on) of a pulsed cycle map to the heater-plane temperature at the end of
heating (the peak, the small-radius extreme) and at the trough: the period end without a cold
hold, the planned start of the hold (``cold_hold`` before the period end) with one.  Here are the
map's prediction from a given start state (:func:`cycle_prediction`), on the periodic orbit with
or without the hold (:func:`cycle_outputs`, :func:`held_periodic_start`), its sensitivity
(:func:`cycle_sensitivity`) and the knob solve inside the knobs' box (:func:`solve_in_box`).

With a hold the orbit is not the pulse's: the hold heats the strip at the cycle's end, so the
next cycle starts from another state, and one knob step moves the extremes differently from the
pulse's orbit (on ``gait-default`` at 14 s the no-hold sensitivity is up to 38 % of a column
off the closed-loop one).  The held orbit runs the regulator's own hold law
(:class:`ColdHoldRegression` with nothing learnt) on the model, slot by slot.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .actuators import Heater
from .cold_hold import ColdHoldRegression
from .design_model import ModalModel
from .feedforward import pulse_duties, pulse_segments

__all__ = [
    "HeldTrough",
    "cycle_outputs",
    "cycle_prediction",
    "cycle_sensitivity",
    "held_periodic_start",
    "segments_until",
    "solve_in_box",
]


@dataclass(frozen=True)
class HeldTrough:
    """The cold hold that ends each cycle: its length, its aim and the control slot.

    Attributes
    ----------
    length : float
        Hold length [s]: the trough is planned this long before the period end.
    aim : float
        Heater-plane temperature held at the slot ends [°C].
    slot : float
        Control slot [s] (the hold decides once per slot).
    """

    length: float
    aim: float
    slot: float


def segments_until(segments: list[tuple[float, float]], t_end: float) -> list[tuple[float, float]]:
    """The (duration [s], power [W]) ``segments`` cut at ``t_end`` [s].

    Parameters
    ----------
    segments : list of (float, float)
        (duration [s], power [W]) pieces from t = 0.
    t_end : float
        Where to cut [s].

    Returns
    -------
    list of (float, float)
        The pieces up to ``t_end``, the last one shortened.
    """
    out: list[tuple[float, float]] = []
    elapsed = 0.0
    for length, power in segments:
        if elapsed >= t_end:
            break
        take = min(length, t_end - elapsed)
        out.append((take, power))
        elapsed += take
    return out


def cycle_prediction(
    model: ModalModel,
    x0: NDArray[np.float64],
    theta: NDArray[np.float64],
    period: float,
    heater: Heater,
    cold_hold: float = 0.0,
) -> NDArray[np.float64]:
    """(peak, trough) [°C] of one pulsed cycle from modal state ``x0`` on the model.

    Parameters
    ----------
    model : ModalModel
        The design model.
    x0 : ndarray
        Modal state at the cycle's start.
    theta : ndarray, shape (2,)
        Knobs (power [W], on-time [s]).
    period : float
        Gait period [s].
    heater : controllers.Heater
        Heater capability and PWM period [s].
    cold_hold : float
        Hold length [s]: the trough is the heater plane ``cold_hold`` before the period end,
        cooling freely after the pulse (0: at the period end).

    Returns
    -------
    ndarray, shape (2,)
        Heater-plane temperature [°C] at the end of heating and at the trough.
    """
    power, on_time = float(theta[0]), float(theta[1])
    segments = pulse_segments(power, on_time, period, heater)
    heat = segments_until(segments, on_time)
    x_peak = model.run(x0, heat)
    p_left = heat[-1][1] if heat else 0.0
    cooled = segments_until(segments, period - cold_hold)
    x_end = model.run(x0, cooled)
    return np.array(
        [
            float(model.heater_temperature(x_peak, p_left)[0]),
            float(model.heater_temperature(x_end, cooled[-1][1])[0]),
        ]
    )


def held_periodic_start(
    model: ModalModel,
    theta: NDArray[np.float64],
    period: float,
    heater: Heater,
    hold: HeldTrough,
    tolerance: float = 1e-11,
    max_cycles: int = 500,
) -> NDArray[np.float64]:
    """Modal state at the start of the periodic orbit of the pulse followed by the cold hold.

    The pulse's slot duties, then, from the first slot starting at or after the on-time, the
    hold law of :class:`~controllers.cold_hold.ColdHoldRegression` (off until the slot would end
    below the aim, then each slot ending at it), iterated cycle after cycle from the pulse's own
    orbit until the start state moves less than ``tolerance``.

    Parameters
    ----------
    model : ModalModel
        The design model.
    theta : ndarray, shape (2,)
        Knobs (power [W], on-time [s]).
    period : float
        Gait period [s], a whole number of slots.
    heater : controllers.Heater
        Heater capability and PWM period [s].
    hold : HeldTrough
        The hold's aim [°C] and slot [s].
    tolerance : float
        Largest change of a modal state over the last cycle [state units].
    max_cycles : int
        Cycles iterated at most.

    Returns
    -------
    ndarray
        The start state.

    Raises
    ------
    ValueError
        If the orbit has not settled after ``max_cycles`` cycles.
    """
    power, on_time = float(theta[0]), float(theta[1])
    duties = pulse_duties(power, on_time, period, heater.power_max, hold.slot)
    law = ColdHoldRegression(model)
    law.reset()
    x = model.periodic_start(pulse_segments(power, on_time, period, heater))
    for _ in range(max_cycles):
        law.state, law.start = x, None
        for j, pulse in enumerate(duties):
            phase = j * hold.slot
            duty = pulse if phase < on_time else law.duty(heater, phase, hold.slot, hold.aim)
            law.predict(heater.segments(heater.quantise(float(duty)), hold.slot))
        moved = float(np.max(np.abs(law.state - x)))
        x = law.state
        if moved < tolerance:
            return x
    raise ValueError(
        f"the held orbit of (power {power:.4g} W, on-time {on_time:.4g} s) did not settle in "
        f"{max_cycles} cycles of {period:g} s"
    )


def cycle_outputs(
    model: ModalModel,
    power: float,
    on_time: float,
    period: float,
    heater: Heater,
    hold: HeldTrough | None = None,
) -> NDArray[np.float64]:
    """(heater T at the end of heating, heater T at the trough) on the periodic orbit [°C].

    Parameters
    ----------
    model : ModalModel
        The design model.
    power : float
        Heater power while on [W].
    on_time : float
        Heating time per period [s].
    period : float
        Gait period [s].
    heater : controllers.Heater
        Heater capability and PWM period [s] (how the pulse is laid out in slots).
    hold : HeldTrough, optional
        A cold hold ending each cycle: the orbit is the held one (:func:`held_periodic_start`)
        and the trough is its free cooling at the hold's planned start (default: no hold, the
        trough at the period end).

    Returns
    -------
    ndarray
        ``[peak, trough]`` heater-plane temperatures [°C].
    """
    theta = np.array([power, on_time])
    if hold is not None:
        x0 = held_periodic_start(model, theta, period, heater, hold)
        return cycle_prediction(model, x0, theta, period, heater, hold.length)
    segments = pulse_segments(power, on_time, period, heater)
    x0 = model.periodic_start(segments)
    heat = segments_until(segments, on_time)
    x_peak = model.run(x0, heat)
    p_left = heat[-1][1] if heat else 0.0
    t_peak = float(model.heater_temperature(x_peak, p_left)[0])
    # the period end is the orbit's start
    t_trough = float(model.heater_temperature(x0, segments[-1][1])[0])
    return np.array([t_peak, t_trough])


def cycle_sensitivity(
    model: ModalModel,
    power: float,
    on_time: float,
    period: float,
    heater: Heater,
    hold: HeldTrough | None = None,
) -> NDArray[np.float64]:
    """∂(peak, trough)/∂(P, t_on) [K/W, K/s] by central differences on the periodic orbit.

    Parameters
    ----------
    model : ModalModel
        The design model.
    power : float
        Heater power while on [W].
    on_time : float
        Heating time per period [s].
    period : float
        Gait period [s].
    heater : controllers.Heater
        Heater capability and PWM period [s].
    hold : HeldTrough, optional
        The cold hold ending each cycle (:func:`cycle_outputs`; default none).

    Returns
    -------
    ndarray, shape (2, 2)
        Rows peak, trough; columns ∂/∂P [K/W] and ∂/∂t_on [K/s] of :func:`cycle_outputs`.
    """
    steps = (1e-3 * power, 1e-3 * heater.pwm_period if heater.pwm_period else 1e-3)
    cols = []
    for j, h in enumerate(steps):
        plus = [power, on_time]
        minus = [power, on_time]
        plus[j] += h
        minus[j] -= h
        up = cycle_outputs(model, plus[0], plus[1], period, heater, hold)
        down = cycle_outputs(model, minus[0], minus[1], period, heater, hold)
        cols.append((up - down) / (2 * h))
    return np.column_stack(cols)


def _box_least_squares(
    jac: NDArray[np.float64],
    residual: NDArray[np.float64],
    theta: NDArray[np.float64],
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
) -> NDArray[np.float64]:
    """The θ' in [lo, hi] minimising |residual + jac·(θ' − θ)| (2 knobs), by the box's edges.

    The unconstrained minimum (the Newton step) when it lies inside the box; otherwise the
    convex quadratic's minimum lies on an edge, each edge's a clipped 1-D least squares.
    """
    rhs = jac @ theta - residual
    best, best_cost = None, np.inf
    for fixed in (0, 1):
        free = 1 - fixed
        column = jac[:, free]
        for value in (lo[fixed], hi[fixed]):
            trial = np.empty(2)
            trial[fixed] = value
            trial[free] = np.clip(
                column @ (rhs - jac[:, fixed] * value) / (column @ column), lo[free], hi[free]
            )
            cost = float(np.sum((jac @ trial - rhs) ** 2))
            if cost < best_cost:
                best, best_cost = trial, cost
    assert best is not None
    return best


def solve_in_box(
    predict: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    theta: NDArray[np.float64],
    target: NDArray[np.float64],
    bounds: tuple[NDArray[np.float64], NDArray[np.float64]],
    steps: NDArray[np.float64],
    iterations: int,
    error: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """Knobs in their box whose prediction hits ``target``, or comes closest (least squares).

    Gauss-Newton steps with a forward-difference Jacobian: the Newton step while it stays in the
    box; a step that would leave it is replaced by the linearised least squares within the box
    (clipping the Newton step instead walked unreachable targets into the box's far corner).
    When such a step was taken, the best point evaluated is returned.

    Parameters
    ----------
    predict : callable
        θ ↦ predicted (peak, trough) [°C].
    theta : ndarray, shape (2,)
        Initial knobs (power [W], on-time [s]).
    target : ndarray, shape (2,)
        Wanted (peak, trough) [°C].
    bounds : (ndarray, ndarray)
        Lower and upper knob limits.
    steps : ndarray, shape (2,)
        Forward-difference steps of the Jacobian [W], [s] (backward at the upper limit).
    iterations : int
        Newton steps at most.
    error : ndarray, shape (2,), optional
        Added to every prediction [K] (the expected model error; default none).

    Returns
    -------
    ndarray, shape (2,)
        The knobs.
    """
    lo, hi = bounds
    error = np.zeros(2) if error is None else error
    theta = np.clip(theta, lo, hi)  # a start outside the box could otherwise be returned
    best, best_miss, boxed = theta, np.inf, False
    for _ in range(iterations):
        base = predict(theta)
        residual = base + error - target
        if boxed and float(np.sum(residual**2)) < best_miss:
            best, best_miss = theta, float(np.sum(residual**2))
        # a knob at its upper limit is differenced downwards: above it the heater saturates
        # (a duty over 1 is clipped), and the peak's column vanished
        signed = np.where(theta + steps > hi, -steps, steps)
        jac = np.column_stack(
            [(predict(theta + np.eye(2)[j] * signed[j]) - base) / signed[j] for j in (0, 1)]
        )
        try:
            delta = np.linalg.solve(jac, residual)
        except np.linalg.LinAlgError:  # pragma: no cover - the map is regular in practice
            break
        newton = theta - delta
        if np.all((lo <= newton) & (newton <= hi)):
            theta = newton
        else:
            if not boxed:
                best, best_miss, boxed = theta, float(np.sum(residual**2)), True
            step = _box_least_squares(jac, residual, theta, lo, hi)
            delta, theta = theta - step, step
        if np.all(np.abs(delta) < 1e-7 * np.maximum(np.abs(theta), 1.0)):
            break
    if not boxed:
        return theta
    if float(np.sum((predict(theta) + error - target) ** 2)) < best_miss:
        return theta
    return best
