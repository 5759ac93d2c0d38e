"""The camera-run gait's slow-mode model: its run, its fit, its levels and its plan solve."""

from __future__ import annotations

import math

import numpy as np
import pytest

import plant
from controllers import (
    CurvatureGait,
    HeaterSensor,
    ModalModel,
    design_controller,
    simulate_closed_loop,
)
from controllers.curvature_model import (
    boost_response,
    cycle_levels,
    fit_slow_mode,
    levels_at,
    mode_response,
    model_plan,
    slow_mode_run,
)
from controllers.curvature_plan import plan_duty

PLAN = np.array([3.4, 0.55, 20.3])
MODE = (8.5, 104.0)


def _brute_force(mode: tuple[float, float], plan: np.ndarray, x0: float, at: float) -> float:
    """Heun steps of dx/dt = (G·u − x)/τ (5 ms, 100 per slot), each slot's duty spread over it."""
    tau, gain = mode
    x = x0
    full = int(at / 5e-3 + 1e-9)
    steps = [5e-3] * full + ([at - full * 5e-3] if at - full * 5e-3 > 1e-12 else [])
    for k, dt in enumerate(steps):
        u = plan_duty((k // 100) * 0.5, 0.5, plan)  # the step lies inside slot k // 100
        k1 = (gain * u - x) / tau
        k2 = (gain * u - (x + dt * k1)) / tau
        x += 0.5 * dt * (k1 + k2)
    return x


def test_slow_mode_run_is_the_exact_first_order_lag() -> None:
    duties = np.array([1.0, 1.0, 0.3, 0.0, 0.7])
    got = slow_mode_run(MODE, duties, 0.5, x0=2.0)
    # closed form per slot: x -> G u + (x - G u) exp(-slot / tau)
    x, expected = 2.0, [2.0]
    for u in duties:
        x = MODE[1] * u + (x - MODE[1] * u) * math.exp(-0.5 / MODE[0])
        expected.append(x)
    np.testing.assert_allclose(got, expected, rtol=1e-12)


def test_levels_follow_the_brute_force_integration() -> None:
    for at in (16.7, 19.3, 24.999):
        got = levels_at(MODE, PLAN, 12.0, 25.0, 0.5, (at,))[0]
        assert got == pytest.approx(_brute_force(MODE, PLAN, 12.0, at), abs=2e-3)
    hold, turn = cycle_levels(MODE, PLAN, 12.0, 25.0, 0.5)
    assert hold == pytest.approx(_brute_force(MODE, PLAN, 12.0, PLAN[2] - 1.0), abs=2e-3)
    assert turn == pytest.approx(_brute_force(MODE, PLAN, 12.0, 25.0), abs=2e-3)


def test_fit_recovers_a_known_mode_from_noisy_readings() -> None:
    rng = np.random.default_rng(7)
    duties = np.array([plan_duty(k * 0.5, 0.5, PLAN) for k in range(50)])
    truth = (11.3, 138.0)
    times = np.arange(51) * 0.5
    readings = slow_mode_run(truth, duties, 0.5) + 0.5 * rng.standard_normal(51)
    keep = rng.random(51) > 0.1  # some readings lost
    got = fit_slow_mode(times[keep], readings[keep], duties, 0.5, MODE)
    assert got is not None
    assert got[0] == pytest.approx(truth[0], rel=0.05)
    assert got[1] == pytest.approx(truth[1], rel=0.02)
    assert fit_slow_mode(times[:5], readings[:5], duties, 0.5, MODE) is None


def test_the_nominal_strips_fitted_mode_is_its_slowest_mode() -> None:
    """Reference: the design model's slowest eigenvalue and steady rise at full power."""
    scene = plant.load_scene("gait-default")
    gait = design_controller(scene, "curvature")
    assert isinstance(gait, CurvatureGait)
    model = ModalModel(plant.Plant.build(scene))
    tau, gain = gait.design.slow_mode
    assert tau == pytest.approx(1.0 / float(model.rates[0]), rel=0.05)
    steady = float(model.outputs(model.steady_state(0.4), 0.4).T_heater[0]) - model.ambient
    assert gain == pytest.approx(steady, rel=0.02)
    # a strip with less convection: the fit from its own first cycle sees a slower mode
    slow = plant.scene.override(scene, {"h_top": 9.0, "h_bottom": 9.0})
    fixed = CurvatureGait(gait.design, learning=False)
    run = simulate_closed_loop(
        scene, fixed, {"h_top": 9.0, "h_bottom": 9.0}, sensor=HeaterSensor(bias=0.8),
        duration=gait.design.period + 0.5,
    )  # fmt: skip
    keep = run.t_measured <= gait.design.period + 1e-9
    duties = np.array([u for _, u in fixed._duties])
    fitted = fit_slow_mode(
        run.t_measured[keep], run.measured[keep] - run.measured[0], duties, 0.5, (tau, gain)
    )
    assert fitted is not None
    slow_model = ModalModel(plant.Plant.build(slow))
    assert fitted[0] == pytest.approx(1.0 / float(slow_model.rates[0]), rel=0.05)


def test_mode_response_matches_finite_differences_of_the_brute_force() -> None:
    jac, carry = mode_response(MODE, PLAN, 25.0, 0.5, lambda duty: 3.4 + 0.0 * duty)
    # the periodic start: the turn of a cycle started there is that start (brute force)
    start = 0.0
    for _ in range(8):
        start = _brute_force(MODE, PLAN, start, 25.0)
    moved = PLAN.copy()
    moved[2] += 0.2
    low = PLAN.copy()
    low[2] -= 0.2
    high_turn, low_turn = (_brute_force(MODE, p, start, 25.0) for p in (moved, low))
    turn_per_s = (high_turn - low_turn) / 0.4
    assert jac[1, 2] == pytest.approx(turn_per_s, rel=1e-2)
    # one kelvin more at the start decays by exp(-t / tau) by the turn
    assert carry[1] == pytest.approx(math.exp(-25.0 / MODE[0]), rel=1e-9)
    assert carry[0] == pytest.approx(math.exp(-(PLAN[2] - 1.0) / MODE[0]), rel=1e-9)
    assert boost_response(MODE, PLAN, 25.0, 0.5) > 0.0  # a longer boost: a warmer boost window


def test_model_plan_lands_the_error_on_zero_on_the_model() -> None:
    """A strip whose errors are exactly the model's: the plan makes the next cycle's zero."""
    lower, upper = np.array([0.5, 0.0, 1.0]), np.array([24.0, 1.0, 24.0])
    truth = (9.0, 100.0)
    aim_plan = np.array([3.4, 0.6, 20.0])
    aims = cycle_levels(truth, aim_plan, 30.0, 25.0, 0.5)
    ran = np.array([3.4, 0.5, 21.0])
    error = cycle_levels(truth, ran, 25.0, 25.0, 0.5) - aims
    got = model_plan(
        truth, error, (ran, 25.0), 30.0, lambda duty: 3.4, (lower, upper), 25.0, 0.5,
        np.ones(2),
    )  # fmt: skip
    assert got is not None
    np.testing.assert_allclose(got, aim_plan, atol=2e-3)
    assert model_plan(
        truth, np.array([math.nan, 0.0]), (ran, 25.0), 30.0, lambda duty: 3.4, (lower, upper),
        25.0, 0.5, np.ones(2),
    ) is None  # fmt: skip
