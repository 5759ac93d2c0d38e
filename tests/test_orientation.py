"""Strips curling toward either face: gait-default built the other way up gets the same gait.

The mirror image of gait-default (its layers in reverse order, the heater between them, the face
coefficients and the uncertainty set swapped with them) is the same strip turned over: every
temperature is the same, every curvature negated (checked first, on the plants themselves).  Its
designs are compared against gait-default's, which are the independent reference: the same
powers, duties and radius extremes up to the solver's tolerance (measured agreement ~1e-13
relative for every design and closed-loop run; the tests ask for 1e-9, the OCP's duties for
1e-7 absolute, well inside IPOPT's 1e-8 tolerance on a scaled problem).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import plant
from controllers import (
    HeaterSensor,
    Infeasible,
    ModalModel,
    design_controller,
    design_pulsed_gait,
    simulate_closed_loop,
    static_inverse,
)
from controllers.orientation import bending_sign, shrink_curve_top
from controllers.registry import design_plant

SCENE_FILE = Path(plant.__file__).parent / "scenes" / "gait-default.toml"
RTOL = 1e-9


def mirrored(raw: dict[str, Any]) -> dict[str, Any]:
    """The scene turned over: layers reversed, faces and the uncertainty's layer keys swapped."""
    out = copy.deepcopy(raw)
    out["name"] = "gait-default-mirrored"
    n = len(raw["layers"])
    out["layers"] = raw["layers"][::-1]
    out["heater"]["interface"] = n - raw["heater"]["interface"]
    env = out["environment"]
    env["h_top"], env["h_bottom"] = raw["environment"]["h_bottom"], raw["environment"]["h_top"]
    unc: dict[str, Any] = {}
    for key, value in raw["uncertainty"].items():
        if key.startswith("layers."):
            _, index, field = key.split(".", 2)
            key = f"layers.{n - 1 - int(index)}.{field}"
        else:
            key = {"h_top": "h_bottom", "h_bottom": "h_top"}.get(key, key)
        unc[key] = value
    out["uncertainty"] = unc
    return out


@pytest.fixture(scope="module")
def raw() -> dict[str, Any]:
    return tomllib.loads(SCENE_FILE.read_text())


@pytest.fixture(scope="module")
def scenes(raw) -> tuple[plant.Scene, plant.Scene]:
    return plant.load_scene("gait-default"), plant.load_scene(mirrored(raw))


@pytest.fixture(scope="module")
def models(scenes) -> tuple[ModalModel, ModalModel]:
    up, down = scenes
    return ModalModel(design_plant(up)), ModalModel(design_plant(down))


def close(a: float, b: float, rtol: float = RTOL) -> bool:
    return math.isclose(a, b, rel_tol=rtol, abs_tol=0.0)


def test_the_mirror_is_the_strip_turned_over(models) -> None:
    up, down = models
    for power in (0.15, 0.3, 0.4):
        k_up = up.outputs(up.steady_state(power), power)
        k_down = down.outputs(down.steady_state(power), power)
        assert k_up.curvature[0] > 50.0
        assert close(float(k_down.curvature[0]), -float(k_up.curvature[0]))
        assert close(float(k_down.T_heater[0]), float(k_up.T_heater[0]))
    assert bending_sign(up) == 1.0 and bending_sign(down) == -1.0
    assert bending_sign(up, 0.2) == 1.0 and bending_sign(down, 0.2) == -1.0
    with pytest.raises(ValueError, match="power"):
        bending_sign(up, 0.0)


def test_a_flat_strip_is_infeasible_not_a_sign_error(scenes, models) -> None:
    # 5 mW keeps the LCE below the shrink curve's onset: no curvature at all, either way up; the
    # sign then comes from the static map at the top of the shrink curve
    for model, sign in zip(models, (1.0, -1.0), strict=True):
        assert model.outputs(model.steady_state(0.005), 0.005).curvature[0] == 0.0
        assert bending_sign(model, 0.005) == sign
        assert shrink_curve_top(model) == 100.0  # the last knot of the LCE's shrink curve
        with pytest.raises(Infeasible, match="stays flat"):
            design_pulsed_gait(model, power_max=0.005, temperature_limit=120.0)
    weak = [
        dataclasses.replace(
            scene,
            control=dataclasses.replace(scene.control, power_max=0.005),
            heater=dataclasses.replace(scene.heater, power=0.004),
        )
        for scene in scenes
    ]
    for name in ("feedforward", "pi", "cycle", "mpc"):
        reasons = []
        for scene in weak:
            with pytest.raises(Infeasible) as err:
                design_controller(scene, name)
            reasons.append((err.value.reason, err.value.reachable_band_mm))
        assert reasons[0] == reasons[1], name
        assert "0.005 W" in reasons[1][0], reasons[1]


def test_static_inverse_either_way_up(models) -> None:
    up, down = models
    a, b = static_inverse(up, 1e3 / 5.0), static_inverse(down, 1e3 / 5.0)
    assert close(a.power_W, b.power_W) and close(a.temperature_C, b.temperature_C)
    assert close(a.T_heater_C, b.T_heater_C)
    # the plant's own signed curvature at that power: toward the bottom face on the mirror
    steady = down.outputs(down.steady_state(b.power_W), b.power_W).curvature[0]
    assert close(float(steady), -1e3 / 5.0, 1e-8)
    with pytest.raises(Infeasible, match="shrink curve"):
        static_inverse(down, 1e3 / 0.5)


def test_feedforward_either_way_up(models) -> None:
    up, down = models
    a, b = design_pulsed_gait(up), design_pulsed_gait(down)
    assert close(a.power, b.power) and close(a.on_time, b.on_time)
    assert close(a.min_radius_mm, b.min_radius_mm) and close(a.max_radius_mm, b.max_radius_mm)
    assert close(b.max_radius_mm, 27.4, 1e-9) and 4.19 < b.min_radius_mm < 4.21


def test_optimal_duty_cycle_either_way_up(models) -> None:
    from controllers.duty_cycle import optimal_periodic_gait
    from controllers.ocp import OCPModel

    up, down = models
    assert OCPModel.from_modal(up).orientation == 1.0
    assert OCPModel.from_modal(down).orientation == -1.0
    a, b = optimal_periodic_gait(up), optimal_periodic_gait(down)
    assert a.success and b.success, (a.reason, b.reason)
    assert np.allclose(a.duty, b.duty, rtol=0.0, atol=1e-7)
    assert a.check is not None and b.check is not None
    assert close(a.check.min_radius_mm, b.check.min_radius_mm, 1e-7)
    assert close(a.check.max_radius_mm, b.check.max_radius_mm, 1e-7)
    assert 4.2 <= b.check.min_radius_mm and b.check.max_radius_mm <= 27.4
    assert close(a.check.energy_per_cycle_J, b.check.energy_per_cycle_J, 1e-7)
    # the OCP's curvature is the bending one: positive, the same on both
    assert np.allclose(a.kappa_ocp, b.kappa_ocp, rtol=1e-7) and min(b.kappa_ocp) > 0.0


def _runs(scenes, name: str) -> tuple[Any, Any]:
    runs = []
    for scene in scenes:
        ctl = design_controller(scene, name)
        runs.append(
            simulate_closed_loop(
                scene, ctl, {}, sensor=HeaterSensor(noise=0.0), cycles=6, startup_cycles=2
            )
        )
    return runs[0], runs[1]


def _same_run(a: Any, b: Any) -> None:
    """Same duties and powers, the curvature negated, the same band on the mirror."""
    assert a.duty.shape == b.duty.shape
    assert np.allclose(a.duty, b.duty, rtol=0.0, atol=1e-9)
    assert np.allclose(a.power, b.power, rtol=0.0, atol=1e-9)
    assert np.allclose(b.curvature, -a.curvature, rtol=0.0, atol=RTOL * np.max(a.curvature))
    sa, sb = a.summary, b.summary
    for key in ("min_radius_mm", "max_radius_mm", "peak_T_C", "energy_per_mm_J"):
        assert close(sa[key], sb[key]), key
    assert sb["temperature_ok"] and sb["band_violation_mm"] <= sa["band_violation_mm"] + 1e-9
    assert 4.2 * 0.98 <= sb["min_radius_mm"] <= 4.2 * 1.05


def test_feedforward_closed_loop_on_the_mirror(scenes) -> None:
    _same_run(*_runs(scenes, "feedforward"))


@pytest.mark.parametrize("name", ["pi", "cycle"])
def test_feedback_closed_loop_on_the_mirror(scenes, name) -> None:
    _same_run(*_runs(scenes, name))


@pytest.mark.slow
def test_mpc_closed_loop_on_the_mirror(scenes) -> None:
    a, b = _runs(scenes, "mpc")
    _same_run(a, b)


def test_curvature_loop_on_the_mirror(scenes) -> None:
    _same_run(*_runs(scenes, "curvature"))


def test_lcegait_optimize_either_way_up(raw) -> None:
    from experiments.optimize import optimize_report

    a, b = optimize_report("gait-default"), optimize_report(mirrored(raw))
    assert a["success"] and b["success"], (a["reason"], b["reason"])
    for key in ("min_radius_mm", "max_radius_mm", "energy_per_mm_J", "speed_mm_s"):
        assert close(a[key], b[key], 1e-7), key
    assert np.allclose(a["duty"], b["duty"], rtol=0.0, atol=1e-7)
    pa, pb = a["paper_schedule"], b["paper_schedule"]
    assert pa["success"] and pb["success"]
    for key in ("power_W", "on_time_s", "min_radius_mm", "max_radius_mm"):
        assert close(pa[key], pb[key]), key


def test_orbit_peak_and_hold_either_way_up(models) -> None:
    # the cold hold is where the strip is least bent: the smallest *bending* curvature, which on
    # the mirror is the largest signed one (the signed minimum there is the hot peak)
    from controllers import Heater
    from controllers.orbit import orbit_peak_and_hold

    duty = np.r_[np.ones(16), np.full(14, 0.3), np.zeros(20)]
    (y_up, hold_up), (y_down, hold_down) = (
        orbit_peak_and_hold(m, duty, Heater(0.4), 0.5) for m in models
    )
    assert hold_up[-5:].all() and not hold_up[8:30].any()  # the cooled end, not the heating
    assert np.array_equal(hold_up, hold_down)
    assert np.allclose(y_up, y_down, rtol=RTOL, atol=0.0) and y_up[1] < y_up[0]
