"""simulate(): the reported fidelity, the honesty of its error bound, steady state, response."""

from __future__ import annotations

import copy
import tomllib
from importlib import resources

import numpy as np
import pytest

import plant
from plant import drive, modal_error
from plant.drive import simulation_segments


def scene_dict(name: str = "paper-printed-pulsed") -> dict:
    return tomllib.loads((resources.files("plant") / "scenes" / f"{name}.toml").read_text())


def test_info_reports_the_fidelity_used() -> None:
    res = plant.simulate("paper-printed-pulsed")
    info = res.info
    assert info["model"] == "modal"
    assert info["n_modes"] >= 1 and info["quadrature_points"] >= 1
    assert info["static_correction"] is True
    assert set(info["estimated_error"]) >= {"T_heater_K", "curvature_1_per_m", "radius_rel"}
    assert info["estimated_error"]["T_heater_K"] <= 0.5 * 0.01
    assert info["wall_time_s"] > 0
    assert set(info["fidelity"]) == {"n_modes", "static_correction", "quadrature_points"}
    forced = plant.simulate(
        "paper-printed-pulsed", n_modes=9, quadrature_points=5, static_correction=False
    )
    assert (forced.info["n_modes"], forced.info["quadrature_points"]) == (9, 5)
    assert forced.info["fidelity"]["n_modes"] == "forced"


def _many_mode_truth(scene, t):
    starts, levels = plant.schedule_segments(scene.heater.schedule, float(t[-1]))
    return plant.Plant.build(scene, n_modes=500).respond(starts, levels, t)["T_heater"]


CASES = [
    ("paper-printed-pulsed", None, None),
    ("paper-printed-pulsed", 1e-3, None),
    ("paper-printed-constant", 1e-3, None),
    ("paper-printed-pulsed", 0.05, {"kind": "duty", "period": 0.2, "duty": [0.5], "repeat": True}),
]


@pytest.mark.parametrize(("name", "dt", "schedule"), CASES)
def test_error_bound_is_honest_and_the_model_is_not_oversized(name, dt, schedule) -> None:
    data = copy.deepcopy(scene_dict(name))
    if dt is not None:
        data["simulation"]["dt"] = dt
        data["simulation"]["duration"] = 30.0
    if schedule is not None:
        data["heater"]["schedule"] = schedule
    scene = plant.load_scene(data)
    t = scene.simulation.times
    res = plant.simulate(scene)
    truth = _many_mode_truth(scene, t)
    err = np.max(np.abs(res.T_heater - truth))
    bound = res.info["estimated_error"]["T_heater_K"]
    assert err <= bound + 1e-9, "the reported error estimate must bound the actual error"
    assert err <= scene.simulation.tolerance.temperature
    n = res.info["n_modes"]
    if n > 1:  # one mode fewer must not meet the tolerance (so the choice is the smallest)
        smaller = plant.simulate(scene, n_modes=n - 1)
        assert np.max(np.abs(smaller.T_heater - truth)) > 0.1 * 0.5 * 0.01


def test_tighter_tolerance_and_finer_output_need_more_modes() -> None:
    data = scene_dict()
    coarse = plant.simulate(plant.load_scene(data)).info["n_modes"]
    data["simulation"]["dt"] = 1e-3
    fine = plant.simulate(plant.load_scene(data)).info["n_modes"]
    data["simulation"]["tolerance"]["temperature"] = 1e-5
    tight = plant.simulate(plant.load_scene(data)).info["n_modes"]
    assert coarse <= fine < tight


def test_steady_state_equals_closed_form() -> None:
    p = plant.Plant.build("paper-printed-constant", n_modes=3)
    steady = p.steady(1.0)
    assert steady["T_heater"] == pytest.approx(87.41, abs=0.01)
    assert steady["T_max"] == pytest.approx(steady["T_heater"], abs=1e-12)
    late = p.respond([0.0], [1.0], [300.0])
    assert late["curvature"][0] == pytest.approx(steady["curvature"], rel=1e-10)


def test_energy_balance_at_steady_state() -> None:
    scene = plant.load_scene("paper-printed-constant")
    stack = plant.ThermalStack.from_scene(scene)
    q = scene.heater.flux
    faces = plant.steady_profile(stack, 1, [0.0, stack.boundaries[-1]]) * q
    loss = scene.environment.h_bottom * faces[0] + scene.environment.h_top * faces[1]
    assert loss == pytest.approx(q, rel=1e-12)


def test_response_time_definition() -> None:
    p = plant.Plant.build("paper-printed-constant", n_modes=20)
    tr = plant.response_time(p)
    assert tr is not None
    kappa = p.respond([0.0], [1.0], [tr * (1 - 1e-6), tr, tr * (1 + 1e-6)])["curvature"]
    target = 0.8 * p.steady()["curvature"]
    assert kappa[0] < target <= kappa[2]
    assert kappa[1] == pytest.approx(target, rel=1e-8)


def test_no_active_layer_gives_zero_curvature_and_no_response_time() -> None:
    data = scene_dict("paper-printed-constant")
    del data["layers"][1]["shrink_strain"]
    scene = plant.load_scene(data)
    res = plant.simulate(scene)
    np.testing.assert_array_equal(res.curvature, 0.0)
    assert np.all(np.isinf(res.radius_mm))
    assert plant.response_time(plant.Plant.build(scene)) is None


def test_heater_on_a_face_and_one_insulated_face() -> None:
    data = scene_dict("paper-printed-constant")
    data["heater"]["interface"] = 0
    data["environment"]["h_bottom"] = 0.0
    scene = plant.load_scene(data)
    p = plant.Plant.build(scene, n_modes=50)
    # all heat leaves through the top: θ_h = q (Σ d/k + 1/h_top)
    q = scene.heater.flux
    expected = 25 + q * (0.05e-3 / 0.12 + 0.5e-3 / 0.4 + 1 / 12.0)
    assert p.steady()["T_heater"] == pytest.approx(expected, rel=1e-12)
    late = plant.simulate(scene, n_modes=50, times=[400.0])
    assert late.T_heater[0] == pytest.approx(expected, rel=1e-6)


@pytest.mark.parametrize("name", ["paper-printed-pulsed", "paper-calibrated-pulsed"])
def test_modal_agrees_with_the_reference_solver(name: str) -> None:
    scene = plant.load_scene(name)
    modal = plant.simulate(scene)
    ref = plant.reference_simulate(scene)
    np.testing.assert_array_equal(modal.t, ref.t)
    assert np.max(np.abs(modal.T_heater - ref.T_heater)) <= scene.simulation.tolerance.temperature
    assert np.max(np.abs(modal.T_max - ref.T_max)) <= 2 * scene.simulation.tolerance.temperature
    bent = np.abs(ref.curvature) >= 1.0  # R <= 1 m
    rel = np.abs(modal.curvature[bent] - ref.curvature[bent]) / np.abs(ref.curvature[bent])
    assert np.max(rel) < 1e-2


def test_modal_agrees_with_the_reference_at_1ms_output() -> None:
    scene = plant.load_scene("paper-printed-pulsed")
    t = np.linspace(0.0, 75.0, 75001)
    modal = plant.simulate(scene, times=t)
    ref = plant.reference_simulate(scene, times=t)
    assert np.max(np.abs(modal.T_heater - ref.T_heater)) <= 0.01


@pytest.mark.parametrize("name", sorted(plant.bundled_scenes()))
def test_segments_computed_once_serve_every_shorter_horizon(name: str) -> None:
    """The fidelity choice's segments are the leading ones of the plant run's (plant.drive)."""
    scene = plant.load_scene(name)
    t = np.linspace(0.0, 1.3 * scene.simulation.duration, 101)
    whole = simulation_segments(scene, t)
    for horizon in (1e-300, 0.37, 25.0, 45.0, 50.0, 0.5 * t[-1], float(t[-1])):
        want = plant.schedule_segments(scene.heater.schedule, horizon)
        got = whole.until(horizon)
        np.testing.assert_array_equal(got.starts, want[0])
        np.testing.assert_array_equal(got.levels, want[1])
    with pytest.raises(ValueError, match="segments cover"):
        whole.until(2.0 * t[-1])


def test_one_simulate_call_computes_the_segments_and_the_stack_once(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    calls = {"segments": 0, "stack": 0}
    real_segments, real_stack = plant.schedule_segments, plant.ThermalStack.from_layers

    def count_segments(*args: object) -> object:
        calls["segments"] += 1
        return real_segments(*args)

    def count_stack(*args: object) -> object:
        calls["stack"] += 1
        return real_stack(*args)

    for module in (drive, modal_error):
        monkeypatch.setattr(module, "schedule_segments", count_segments)
    monkeypatch.setattr(plant.ThermalStack, "from_layers", count_stack)
    result = plant.simulate("paper-calibrated-pulsed")
    assert calls == {"segments": 1, "stack": 1}
    assert result.info["segments"] == 6
