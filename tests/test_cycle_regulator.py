"""The cycle regulator's start-up solve and its integral law's sensitivity, against brute force.

References independent of the code's formulas: the design plant's own response
(:meth:`plant.Plant.respond`) to the chosen knobs' heater schedule, a grid search for the
knobs that reach the targets, ``scipy.optimize.lsq_linear`` for the box least squares, and a
finite-difference sensitivity of the regulator run in closed loop on the design model.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import plant
from controllers import UnreachableStartup, design_cycle_regulator
from controllers.cycle_map import cycle_sensitivity, solve_in_box
from controllers.design_model import ModalModel
from controllers.feedforward import pulse_segments


@pytest.fixture(scope="module")
def design() -> plant.Plant:
    from experiments.cases import design_plant

    return design_plant(plant.load_scene("gait-default"))


def _design(design: plant.Plant, period: float, cold_hold: float):
    """The regulator and the UnreachableStartup warnings its design raised."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        regulator = design_cycle_regulator(design, period=period, cold_hold=cold_hold)
    return regulator, [w for w in caught if issubclass(w.category, UnreachableStartup)]


def _first_cycle(design: plant.Plant, knobs, period: float, heater, trough_at: float):
    """(peak, trough) [°C] of one cycle from ambient: the plant's response, not the regulator's.

    The heater schedule is the knobs' PWM layout (the pulse, then off); the peak is read just
    before the heating ends, the trough at ``trough_at`` [s].
    """
    segments = pulse_segments(float(knobs[0]), float(knobs[1]), period, heater)
    lengths = np.array([length for length, _ in segments])
    starts = np.concatenate([[0.0], np.cumsum(lengths)[:-1]])
    levels = np.array([power for _, power in segments]) / design.scene.heater.power
    times = np.array([float(knobs[1]) - 1e-9, trough_at - 1e-9])
    return design.respond(starts, levels, times)["T_heater"]


def _closest_on_grid(design, regulator, trough_at: float, powers, times):
    """The smallest squared miss [K²] of any grid knobs, and the peak-matching curve's troughs.

    For each power the on-time whose peak hits the target is found by bisection (the peak
    rises with the on-time); the troughs there say whether any knobs reach both targets.
    """
    period, heater, target = regulator.gait.period, regulator.heater, regulator.target
    best = min(
        float(np.sum((_first_cycle(design, (p, t), period, heater, trough_at) - target) ** 2))
        for p in powers
        for t in times
    )
    lo_t, hi_t = regulator.on_time_bounds
    troughs = []
    for p in powers:
        if _first_cycle(design, (p, hi_t), period, heater, trough_at)[0] < target[0]:
            continue  # this power cannot heat to the peak within the on-time bound
        a, b = lo_t, hi_t
        for _ in range(40):
            mid = 0.5 * (a + b)
            a, b = (
                (mid, b)
                if _first_cycle(design, (p, mid), period, heater, trough_at)[0] < target[0]
                else (a, mid)
            )
        troughs.append(_first_cycle(design, (p, b), period, heater, trough_at)[1] - target[1])
    return best, np.array(troughs)


@pytest.mark.parametrize(
    ("period", "cold_hold"),
    [(10.0, 0.0), (11.0, 0.0), (12.0, 0.0), (14.0, 0.0), (20.0, 0.0), (30.0, 0.0), (35.0, 0.0),
     (14.0, 2.0), (25.0, 2.0), (35.0, 2.0)],
)  # fmt: skip
def test_first_cycle_reaches_its_targets_or_says_it_cannot(design, period, cold_hold) -> None:
    regulator, warned = _design(design, period, cold_hold)
    knobs = regulator.solve_startup()
    trough_at = period - regulator.cold_hold
    reached = _first_cycle(design, knobs, period, regulator.heater, trough_at) - regulator.target
    if not warned:
        assert regulator.startup_reached
        assert np.all(np.abs(reached) < 0.05), (period, reached)
        return
    # unreachable: the message names the period, and no knobs in the box reach both targets
    assert len(warned) == 1 and f"at a {period:g} s period" in str(warned[0].message)
    assert not regulator.startup_reached
    lo, hi = regulator.power_bounds
    powers = np.linspace(lo, hi, 21)
    times = np.linspace(*regulator.on_time_bounds, 41)
    best, troughs = _closest_on_grid(design, regulator, trough_at, powers, times)
    assert troughs.size > 0 and np.all(troughs > 0.05), troughs
    # and the knobs chosen are the closest: no grid point misses less (squared K)
    assert float(np.sum(reached**2)) <= best + 1e-6
    assert reached == pytest.approx(regulator.startup_miss, abs=1e-3)


def test_the_start_up_periods_measured(design) -> None:
    """Which periods warn: 10 and 11 s without the hold, the held start-up from 14 s on.

    Measured on the plant's own response with the brute-force search above: at 10 s the
    closest first cycle is 0.4 W for 6.40 s, 3.85 K short of the peak and 2.79 K above the
    trough; at 12 s the knobs reach both (0.395 W, 7.16 s).
    """
    for period in (10.0, 11.0):
        regulator, warned = _design(design, period, 0.0)
        assert warned and regulator.startup_miss[0] < -1.0 < 1.0 < regulator.startup_miss[1]
        assert regulator.solve_startup()[0] == pytest.approx(regulator.power_bounds[1])
        assert "(at the power limit)" in str(warned[0].message)
    for period in (12.0, 13.0):
        regulator, warned = _design(design, period, 2.0)
        assert regulator.cold_hold == 0.0 and not warned
    assert _design(design, 14.0, 2.0)[0].cold_hold == 2.0


def test_an_unreachable_start_up_still_holds_the_band_from_the_second_cycle(design) -> None:
    from controllers import GaitSpec, band_check, simulate_closed_loop

    scene = design.scene
    regulator, warned = _design(design, 10.0, 0.0)
    assert warned
    spec = GaitSpec.resolve(scene, None, period=10.0)
    run = simulate_closed_loop(scene, regulator, cycles=12, startup_cycles=3, spec=spec)
    assert band_check(run.summary, (4.2, 27.4)).within
    # the second cycle aims from the first one's known miss, not as if the model were wrong
    second = regulator.history[1]
    assert second["peak"] == pytest.approx(regulator.target[0], abs=0.1)
    assert second["trough"] == pytest.approx(regulator.target[1], abs=0.1)


def test_solve_in_box_is_the_box_least_squares_of_a_linear_map() -> None:
    from scipy.optimize import lsq_linear

    rng = np.random.default_rng(3)
    lo, hi = np.array([0.0, 1.0]), np.array([0.4, 9.0])
    for _ in range(20):
        jac = rng.normal(size=(2, 2)) * [[100.0, 5.0], [60.0, 6.0]]
        offset = rng.normal(size=2) * 20.0
        target = rng.normal(size=2) * 40.0
        found = solve_in_box(
            lambda theta, jac=jac, offset=offset: jac @ theta + offset,
            np.array([0.2, 5.0]),
            target,
            (lo, hi),
            np.array([1e-4, 1e-3]),
            iterations=10,
        )
        ref = lsq_linear(jac, target - offset, bounds=(lo, hi), tol=1e-14).x
        cost = np.sum((jac @ found + offset - target) ** 2)
        ref_cost = np.sum((jac @ ref + offset - target) ** 2)
        assert cost <= ref_cost * (1 + 1e-9) + 1e-12


def _frozen_extremes(regulator, model: ModalModel, knobs, cycles: int = 10) -> np.ndarray:
    """The regulator's measured (peak, trough) after ``cycles`` with its knobs held at ``knobs``.

    Brute force: the regulator itself (filter, cold hold and its trough measurement) steps
    against the design model as the strip, noise-free, with its learning switched off.
    """
    regulator.replan_every_cycle, regulator.startup_cycles, regulator.learning_gain = False, 0, 0.0
    regulator.reset()
    regulator.theta = np.array(knobs, dtype=float)
    regulator._load()  # the duties of the knobs set here
    x, power, slot = np.zeros(model.n_states), 0.0, regulator.sample_time
    for k in range(round(cycles * regulator.gait.period / slot)):
        duty = regulator.step(k * slot, float(model.heater_temperature(x, power)[0]))
        for length, power in regulator.heater.segments(duty, slot):
            x = model.advance(x, length, power)
    last = regulator.history[-1]
    return np.array([last["peak"], last["trough"]])


def _brute_force_sensitivity(regulator, model, knobs) -> np.ndarray:
    cols = []
    for j, h in enumerate((2e-3, 0.02)):
        e = np.eye(2)[j] * h
        up = _frozen_extremes(regulator, model, np.asarray(knobs) + e)
        down = _frozen_extremes(regulator, model, np.asarray(knobs) - e)
        cols.append((up - down) / (2 * h))
    return np.column_stack(cols)


@pytest.mark.parametrize("period", [14.0, 25.0])
def test_held_sensitivity_matches_the_closed_loop_finite_difference(design, period) -> None:
    """S⁻¹ of the integral law with the cold hold against the regulator's own closed loop.

    The knobs are first put on the targets by Newton steps on the closed loop itself; there its
    finite-difference sensitivity is the reference.  Measured at 14-30 s: within 2.8e-4 of each
    column's size, the per-cycle error map I − S_true·S⁻¹ at unit gain has spectral radius
    ≤ 3e-4.  The no-hold S at the pulse's knobs, which the law used before, was 38 % (14 s) and
    8 % (25 s) of a column off, and left 31 % and 8 % of the error uncorrected.
    """
    regulator, _ = _design(design, period, 2.0)
    assert regulator.cold_hold == 2.0
    probe = design_cycle_regulator(design, period=period)  # stepped: keep the one checked intact
    model = ModalModel(design)
    knobs = np.array([regulator.gait.power, regulator.gait.on_time - 2.0])
    for _ in range(4):
        sens = _brute_force_sensitivity(probe, model, knobs)
        knobs = knobs - np.linalg.solve(sens, _frozen_extremes(probe, model, knobs) - probe.target)
    assert _frozen_extremes(probe, model, knobs) == pytest.approx(probe.target, abs=1e-4)
    reference = _brute_force_sensitivity(probe, model, knobs)
    used = np.linalg.inv(regulator.inverse_sensitivity)
    scale = np.linalg.norm(reference, axis=0)
    assert np.all(np.abs(used - reference) <= 1e-3 * scale), (used, reference)
    # the loop's per-cycle error map at unit gain, I − S_true·S⁻¹, nearly vanishes
    assert (
        np.max(np.abs(np.linalg.eigvals(np.eye(2) - reference @ regulator.inverse_sensitivity)))
        < 2e-3
    )
    if period == 14.0:  # the no-hold S, which the law used before, is far off here
        old = cycle_sensitivity(
            model, regulator.gait.power, regulator.gait.on_time, period, regulator.heater
        )
        assert np.max(np.abs(np.linalg.eigvals(np.eye(2) - reference @ np.linalg.inv(old)))) > 0.2


def test_integral_law_with_the_hold_contracts_at_its_designed_pole(design) -> None:
    """With ``replan_every_cycle`` off the law's pole is 1 − g = 0.7 on a mismatched strip.

    The strip's room is 30 °C (the design's 25 °C); the errors are the regulator's measured
    (peak, trough) less the targets, cycle after cycle, on the 24-mode true plant.  Measured:
    each cycle keeps 0.70-0.71 of the last one's error (0.79 with the no-hold S).
    """
    from controllers import GaitSpec, simulate_closed_loop
    from experiments.cases import true_overrides

    scene = design.scene
    regulator, _ = _design(design, 14.0, 2.0)
    regulator.replan_every_cycle = False
    spec = GaitSpec.resolve(scene, None, period=14.0)
    overrides = true_overrides(scene, {"ambient": 30.0})
    simulate_closed_loop(scene, regulator, overrides, cycles=14, startup_cycles=3, spec=spec)
    errors = np.array([[h["peak"], h["trough"]] for h in regulator.history]) - regulator.target
    sizes = np.linalg.norm(errors[4:11], axis=1)
    assert sizes[0] > 0.1  # the mismatch is there to be learnt
    assert sizes[1:] / sizes[:-1] == pytest.approx(
        np.full(6, 1 - regulator.learning_gain), abs=0.03
    )


def test_solve_in_box_returns_knobs_in_the_box_from_a_start_outside_it() -> None:
    """Review case: identity map, start and target (5, 5) outside the unit box."""
    lo, hi = np.zeros(2), np.ones(2)
    knobs = solve_in_box(
        lambda theta: np.asarray(theta, dtype=float),
        np.array([5.0, 5.0]),
        np.array([5.0, 5.0]),
        (lo, hi),
        np.array([1e-3, 1e-3]),
        iterations=6,
    )
    assert np.all((lo <= knobs) & (knobs <= hi)), knobs
    # the closest point of the box to the target, as a brute-force search of the box sees it
    assert np.allclose(knobs, hi)


@pytest.mark.parametrize("resolution", [64, 256])
def test_a_quantised_heater_keeps_the_hold_with_the_pulse_sensitivity(design, resolution) -> None:
    """A coarse duty grid keeps the held orbit from settling: a warning, not a failed design."""
    from dataclasses import replace

    from controllers.cycle import _with_cold_hold

    plain = design_cycle_regulator(design, period=14.0, cold_hold=0.0)
    coarse = replace(plain, heater=replace(plain.heater, resolution=resolution))
    with pytest.warns(RuntimeWarning, match="held orbit's sensitivity is unusable"):
        held = _with_cold_hold(coarse, 27.4 * (1 - 0.015), 2.0)
    assert held.cold_hold == 2.0
    assert np.all(np.isfinite(held.inverse_sensitivity))
    assert np.array_equal(held.inverse_sensitivity, plain.inverse_sensitivity)
