"""Exact piecewise-constant response vs an independent ODE integration; static correction."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from plant import (
    Plant,
    ThermalStack,
    lag_integral,
    load_scene,
    modal_basis,
    modal_outputs,
    modal_states,
    schedule_segments,
    steady_profile,
)


def test_lag_integral_limits() -> None:
    assert lag_integral(0.0, 2.5) == 2.5
    assert lag_integral(1e-20, 3.0) == pytest.approx(3.0, rel=1e-15)
    assert lag_integral(2.0, 1e-12) == pytest.approx(1e-12, rel=1e-11)
    assert lag_integral(4.0, 1e6) == pytest.approx(0.25, rel=1e-15)


def test_modal_states_match_stiff_ode_integration() -> None:
    rng = np.random.default_rng(0)
    rates = np.array([0.3, 5.0, 290.0, 1e4])
    gains = rng.normal(size=4)
    starts = np.array([0.0, 0.7, 1.3, 2.0, 2.05, 4.0])
    levels = np.array([1.0, 0.2, 0.0, 0.9, 0.5, 0.0])
    t = np.sort(rng.uniform(0, 6, 200))

    def u_of(tt: float) -> float:
        return float(levels[np.searchsorted(starts, tt, side="right") - 1])

    # integrate segment by segment (the input is discontinuous) with tight tolerances
    x = np.zeros(4)
    expected = np.empty((t.size, 4))
    edges = [*starts, 6.0]
    for k in range(starts.size):
        lo, hi = edges[k], edges[k + 1]
        sel = (t >= lo) & (t < hi)
        sol = solve_ivp(
            lambda _t, y, k=k: -rates * y + gains * levels[k],
            (lo, hi),
            x,
            method="Radau",
            t_eval=t[sel],
            rtol=1e-12,
            atol=1e-14,
        )
        expected[sel] = sol.y.T
        x = solve_ivp(
            lambda _t, y, k=k: -rates * y + gains * levels[k],
            (lo, hi),
            x,
            method="Radau",
            rtol=1e-12,
            atol=1e-14,
        ).y[:, -1]
    got = modal_states(rates, gains, starts, levels, t)
    np.testing.assert_allclose(got, expected, rtol=1e-7, atol=1e-10)
    assert u_of(0.7) == 0.2


def test_outputs_are_linear_in_the_input_and_time_invariant() -> None:
    scene = load_scene("paper-printed-constant")
    basis = modal_basis(ThermalStack.from_scene(scene), 12)
    gains = basis.shapes([scene.heater_z])[0] * scene.heater.flux
    c = basis.shapes([scene.heater_z, 3e-4])
    t = np.linspace(0, 30, 301)
    one = modal_outputs(basis.rates, gains, c, [0.0], [1.0], t)
    # a pulse 2 s .. 7 s equals the difference of two shifted steps
    pulse = modal_outputs(basis.rates, gains, c, [0.0, 2.0, 7.0], [0.0, 1.0, 0.0], t)
    def shift(d):
        return (
            np.array(
                [np.interp(tt - d, t, one[:, j], left=0.0) for j in range(2) for tt in t]
            )
            .reshape(2, -1)
            .T
        )
    np.testing.assert_allclose(pulse, shift(2.0) - shift(7.0), atol=1e-9)
    half = modal_outputs(basis.rates, gains, c, [0.0], [0.5], t)
    np.testing.assert_allclose(half, 0.5 * one, rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("n_modes", [1, 3, 10])
def test_static_correction_makes_steady_state_exact_for_any_truncation(n_modes: int) -> None:
    scene = load_scene("paper-printed-constant")
    plant = Plant.build(scene, n_modes=n_modes, static_correction=True)
    late = plant.respond([0.0], [1.0], [200.0])
    steady = steady_profile(plant.basis.stack, 1, [scene.heater_z])[0] * scene.heater.flux
    assert late["T_heater"][0] - 25.0 == pytest.approx(steady, rel=1e-12)
    without = Plant.build(scene, n_modes=n_modes, static_correction=False)
    gap = steady - (without.respond([0.0], [1.0], [200.0])["T_heater"][0] - 25.0)
    assert gap > 0  # truncation without correction underestimates the heater temperature


def test_feedthrough_uses_left_limit_so_temperature_is_continuous() -> None:
    scene = load_scene("paper-printed-pulsed")
    plant = Plant.build(scene, n_modes=2, static_correction=True)
    starts, levels = schedule_segments(scene.heater.schedule, 75.0)
    at = plant.respond(starts, levels, [0.0, 20.0])["T_heater"]
    before = plant.respond(starts, levels, [20.0 - 1e-12])["T_heater"]
    assert at[0] == 25.0  # zero initial temperature rise
    assert at[1] == pytest.approx(before[0], abs=1e-6)


def test_truncated_modal_model_converges_to_many_modes() -> None:
    scene = load_scene("paper-printed-pulsed")
    t = np.linspace(0, 75, 1501)
    starts, levels = schedule_segments(scene.heater.schedule, 75.0)
    ref = Plant.build(scene, n_modes=400).respond(starts, levels, t)["T_heater"]
    errors = [
        np.max(np.abs(Plant.build(scene, n_modes=n).respond(starts, levels, t)["T_heater"] - ref))
        for n in (1, 2, 4, 8)
    ]
    assert errors[-1] < 1e-6
    assert all(b <= a + 1e-12 for a, b in itertools.pairwise(errors))  # down to rounding


def test_bad_segments_are_refused() -> None:
    with pytest.raises(ValueError, match="starts must begin at 0"):
        modal_outputs([1.0], [1.0], [[1.0]], [1.0], [1.0], [0.0])
    with pytest.raises(ValueError, match=">= 0"):
        modal_outputs([1.0], [1.0], [[1.0]], [0.0], [1.0], [-1.0])
