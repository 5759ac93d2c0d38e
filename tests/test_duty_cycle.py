"""Optimal periodic duty cycles: verified independently on the truth plant of the harness."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

import plant
from controllers import (
    GaitSpec,
    Heater,
    ModalModel,
    chord_mm,
    design_pulsed_gait,
    simulate_closed_loop,
)
from controllers.duty_cycle import DutyCycleResult, optimal_periodic_gait
from controllers.ocp import DutyOCP, OCPModel, smooth_curvature
from controllers.orbit import verify_periodic_duties
from experiments.optimize import DutyPlayback

BAND = (4.2, 27.4)


@pytest.fixture(scope="module")
def scene() -> plant.Scene:
    return plant.load_scene("gait-default")


@pytest.fixture(scope="module")
def model(scene) -> ModalModel:
    return ModalModel(plant.Plant.build(scene, n_modes=12, quadrature_points=8))


@pytest.fixture(scope="module")
def gait(model) -> DutyCycleResult:
    return optimal_periodic_gait(model, BAND, objective="energy")


def test_optimal_gait_succeeds_and_reports(gait) -> None:
    assert gait.success, gait.reason
    assert gait.binding is None
    assert gait.ipopt["success"] is True
    assert gait.period_s == pytest.approx(25.0)
    assert len(gait.duty) == 50 and all(0.0 <= d <= 1.0 for d in gait.duty)
    assert max(gait.slacks.values()) <= 1e-5
    assert gait.check is not None
    # the measured smoothing error respects the documented bound
    assert 0.0 < gait.check.smoothing_error <= gait.smoothing_error_bound


def test_optimal_gait_holds_on_the_truth_plant(scene, gait) -> None:
    # independent check: the harness's 24-mode truth plant, PWM through Heater.segments
    res = simulate_closed_loop(
        scene, DutyPlayback(gait.duty, gait.slot_s), cycles=8, startup_cycles=4
    )
    s = res.summary
    assert s["cycles_evaluated"] >= 3
    assert s["min_radius_mm"] >= BAND[0] * (1 - 1e-3)
    assert s["max_radius_mm"] <= BAND[1] * (1 + 1e-3)
    assert all(r <= BAND[0] * 1.02 for r in s["cycle_min_radius_mm"])
    assert all(r >= BAND[1] * 0.98 for r in s["cycle_max_radius_mm"])
    assert s["temperature_ok"]
    assert s["energy_per_mm_J"] == pytest.approx(gait.check.energy_per_mm_J, rel=2e-2)


def test_optimal_gait_uses_less_energy_per_mm_than_the_pulsed_schedule(model, gait) -> None:
    ff = design_pulsed_gait(
        model, BAND, power_max=0.4, period=25.0, temperature_limit=120.0, pwm_period=0.5
    )
    stride = float(chord_mm(ff.max_radius_mm, 17e-3) - chord_mm(ff.min_radius_mm, 17e-3))
    ff_per_mm = ff.energy_per_cycle_J / stride
    assert gait.check is not None
    assert gait.check.energy_per_mm_J < 0.9 * ff_per_mm


def test_smoothing_error_bound_holds_on_random_profiles(model) -> None:
    rng = np.random.default_rng(1)
    temps = rng.uniform(20.0, 110.0, size=(400, model.cmap.z.size))
    err = np.abs(smooth_curvature(model, temps, 1.0) - model.cmap(temps))
    assert np.max(err) <= OCPModel.from_modal(model).smoothing_error_bound(1.0) * (1 + 1e-12)
    # w = 0 is the exact piecewise-linear curve
    assert np.allclose(smooth_curvature(model, temps, 0.0), model.cmap(temps), atol=1e-9)


@pytest.mark.parametrize(
    ("kwargs", "limiter"),
    [
        ({"band_mm": (2.0, 27.4)}, "temperature limit"),
        ({"band_mm": BAND, "power_max": 0.2}, "heater capability"),
    ],
)
def test_unreachable_band_is_reported(model, kwargs, limiter) -> None:
    res = optimal_periodic_gait(model, **kwargs)
    assert res.success is False
    assert res.binding == "reach_small"
    assert "small-radius edge" in res.reason and limiter in res.reason
    assert res.slacks["reach_small"] > 1e-3, "the slack shows the violated constraint"
    lo, _hi = res.reachable_band_mm
    assert lo > kwargs["band_mm"][0] and math.isfinite(lo)
    d = res.as_dict()
    assert d["success"] is False and d["binding"] == "reach_small"


@pytest.mark.slow
def test_rate_objective_gives_a_shorter_feasible_period(model, gait) -> None:
    fast = optimal_periodic_gait(model, BAND, objective="rate")
    assert fast.success, fast.reason
    assert fast.period_s < gait.period_s
    assert fast.check is not None and gait.check is not None
    assert fast.check.speed_mm_s > gait.check.speed_mm_s
    assert fast.check.min_radius_mm >= BAND[0] and fast.check.max_radius_mm <= BAND[1]


def test_import_controllers_does_not_import_casadi() -> None:
    code = "import controllers, sys; assert 'casadi' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_ocp_model_rows_come_from_the_plant_layout(model) -> None:
    om = OCPModel.from_modal(model)
    groups = model.layout.split(model.c.T)  # columns = output rows
    np.testing.assert_array_equal(om.c_heater, groups.heater)
    np.testing.assert_array_equal(om.c_profile, groups.profile.T)
    np.testing.assert_array_equal(om.c_nodes, groups.nodes.T)
    assert om.d_heater == model.layout.split(model.d).heater


def test_continuous_heater_is_continuous_in_the_optimiser(model) -> None:
    # pwm_period = 0: the exact check realises every duty as one constant-power segment
    spec = GaitSpec.from_scene(model.plant.scene, pwm_period=0.0)
    res = optimal_periodic_gait(model, spec=spec)
    assert res.slot_s == spec.slot == 0.5
    continuous = verify_periodic_duties(model, np.asarray(res.duty), 0.5, Heater(0.4, 0.0), 17e-3)
    pwm = verify_periodic_duties(model, np.asarray(res.duty), 0.5, Heater(0.4, 0.5), 17e-3)
    assert res.check == continuous
    assert res.check.peak_T_C < pwm.peak_T_C  # PWM at full power heats the plane hotter
    assert res.success, res.reason


def test_no_temperature_limit_is_an_infinite_bound(model, monkeypatch) -> None:
    seen: list[float] = []
    original = DutyOCP.parameters

    def spy(self, **kwargs):
        seen.append(kwargs["t_limit"])
        return original(self, **kwargs)

    monkeypatch.setattr(DutyOCP, "parameters", spy)
    res = optimal_periodic_gait(model, BAND, temperature_limit=math.inf)
    assert seen and all(math.isinf(t) for t in seen)  # no stand-in such as 1e4
    assert res.success, res.reason
    assert math.isinf(res.temperature_limit) and res.slacks["T_max"] <= 1e-5


def test_unreachable_without_temperature_limit_says_so(model) -> None:
    # 2 mm is beyond the 3.04 mm steady radius at 0.4 W: the heater binds, and there is no limit
    res = optimal_periodic_gait(model, (2.0, 27.4), temperature_limit=math.inf)
    assert res.success is False and res.binding == "reach_small"
    assert "with no temperature limit" in res.reason and "inf" not in res.reason, res.reason
    assert "heater capability" in res.reason


def test_zero_power_max_is_rejected(model) -> None:
    with pytest.raises(ValueError, match="power_max"):
        optimal_periodic_gait(model, BAND, power_max=0.0)


def test_exact_check_does_not_depend_on_the_gait_phase(model, gait) -> None:
    # the tie-break rests on this: a periodic gait rotated by whole slots is the same orbit
    heater = Heater(gait.power_max, gait.pwm_period)
    base = verify_periodic_duties(model, gait.duty, gait.slot_s, heater, 0.02)
    for shift in (1, 7, 23):
        rolled = verify_periodic_duties(model, np.roll(gait.duty, shift), gait.slot_s, heater, 0.02)
        for field_name in ("min_radius_mm", "max_radius_mm", "peak_T_C", "energy_per_cycle_J"):
            assert getattr(rolled, field_name) == pytest.approx(
                getattr(base, field_name), rel=1e-9
            ), field_name


def _fake(objective: float):
    return type("Fake", (), {"objective": objective})()


def test_tied_placements_go_to_the_stated_phase() -> None:
    from controllers.duty_cycle import PLACEMENT_TIE, _tie_broken_best

    flat = {j: _fake(0.362 * (1 + 0.3 * PLACEMENT_TIE * (-1) ** j)) for j in (10, 14, 16, 25, 32)}
    assert _tie_broken_best(flat, 50) == 14  # 14 and 16 are 1 slot from 15: the earlier
    assert _tie_broken_best(flat, 60) == 16  # 18 is the stated phase of 60 slots
    flat[32] = _fake(0.362 * (1 - 10 * PLACEMENT_TIE))  # a real improvement beats the phase
    assert _tie_broken_best(flat, 50) == 32


def test_gait_heats_where_the_tie_break_says(gait) -> None:
    # gait-default: every placement ties, slot 15 is nearest 0.3 * 50; the pulse ends there
    hot = [k for k, d in enumerate(gait.duty) if d > 0.99]
    assert hot == list(range(hot[0], hot[0] + len(hot))) and hot[-1] == 14
    assert int(np.argmax(gait.kappa_ocp)) == 30  # the reach sample: the switch-off of slot 15
