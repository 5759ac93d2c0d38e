"""The automatic fidelity choice on the new physics: base state, initial state, T_max.

The choice (:func:`plant.choose_fidelity`) must meet the scene's tolerance against the
independent reference solver on every scene of tests/test_physics_features.py (two face ambients,
a held face, contact resistances, every kind of ``[initial]``) and on steep initial profiles; its
modal error bounds must cover the initial state's part of the error (measured against a much
larger modal model at the same quadrature); and at sparse output ``T_max`` must meet the
temperature tolerance.  Scenes without the new keys keep the choices and outputs of the previous
implementation (a regression table, not a reference).
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import pytest
from test_physics_features import FEATURES, _variant

import plant
from plant.curvature import CURVATURE_FLOOR
from plant.reference import reference_simulate

STEEP = {
    # 90 °C in the PI and the bottom of the LCE, falling to ambient across the LCE
    "steep_hot_bottom": _variant(
        initial={"z": [0.0, 0.05e-3, 0.3e-3, 0.55e-3], "temperature": [90.0, 90.0, 30.0, 25.0]}
    ),
    # a hot band at the top of the LCE: the shrink curve's knees inside a steep gradient
    "steep_hot_top": _variant(
        initial={"z": [0.0, 0.3e-3, 0.35e-3, 0.55e-3], "temperature": [25.0, 25.0, 95.0, 95.0]}
    ),
}
SCENES = {**FEATURES, **STEEP}


def _errors(res: plant.Result, ref: plant.Result, first: int) -> tuple[float, float, float]:
    """(max |ΔT_heater| [K] from sample ``first``, max |ΔT_max| [K], max relative radius error)."""
    d_heater = float(np.max(np.abs(res.T_heater - ref.T_heater)[first:]))
    d_max = float(np.max(np.abs(res.T_max - ref.T_max)))
    curved = np.abs(ref.curvature) >= CURVATURE_FLOOR
    rel = np.abs(res.curvature - ref.curvature)[curved] / np.abs(ref.curvature[curved])
    return d_heater, d_max, float(rel.max(initial=0.0))


@pytest.mark.parametrize("name", list(SCENES))
def test_automatic_choice_meets_the_tolerance_against_the_reference(name: str) -> None:
    scene = plant.load_scene(SCENES[name])
    tol = scene.simulation.tolerance
    res = plant.simulate(scene)
    ref = reference_simulate(scene)
    # a per-layer initial state jumps at the heater plane: t = 0 there is a matter of convention
    first = 1 if name == "initial_layers" else 0
    d_heater, d_max, rel = _errors(res, ref, first)
    assert d_heater < tol.temperature
    assert d_max < tol.temperature
    assert rel < tol.radius
    # the estimate meets the tolerance, or the choice says it cannot (a kinked initial profile
    # inside the LCE: Gauss quadrature over the layer converges slowly, its 64-point reference too)
    if res.info["estimated_error"]["radius_rel"] > tol.radius:
        assert "exceeds the radius tolerance" in res.info["fidelity"]["n_modes"]


def test_steep_initial_profile_gets_a_finer_quadrature_at_t0() -> None:
    """Before, the heater-driven profiles alone chose 2 Gauss points: 54 % off at t = 0."""
    scene = plant.load_scene(FEATURES["initial_profile"])
    times = [0.0, 0.5, 1.0]
    res = plant.simulate(scene, times=times)
    ref = reference_simulate(scene, times=times)
    error = abs(res.curvature[0] - ref.curvature[0])
    assert error < scene.simulation.tolerance.radius * abs(ref.curvature[0])
    assert res.info["quadrature_points"] > 2


@pytest.mark.parametrize("name", ["initial_profile", "steep_hot_top", "initial_orbit"])
@pytest.mark.parametrize("n_modes", [1, 2, 4])
def test_modal_bounds_cover_the_initial_state(name: str, n_modes: int) -> None:
    """Forced N: the reported bounds ≥ the error against a 96-mode model at the same quadrature."""
    scene = plant.load_scene(SCENES[name])
    t = np.concatenate([[0.0], np.geomspace(1e-3, 12.0, 60)])
    res = plant.simulate(scene, n_modes=n_modes, quadrature_points=16, times=t)
    big = plant.Plant.build(scene, n_modes=96, quadrature_points=16).simulate(times=t)
    est = res.info["estimated_error"]
    assert np.max(np.abs(res.T_heater - big.T_heater)) <= est["T_heater_K"] + 1e-9
    curved = np.abs(big.curvature) >= CURVATURE_FLOOR
    rel = np.abs(res.curvature - big.curvature)[curved] / np.abs(res.curvature[curved])
    assert rel.max(initial=0.0) <= est["radius_rel_modal"] + 1e-9


@pytest.mark.parametrize("dt", [1.0, 0.1])
def test_t_max_meets_the_temperature_tolerance_at_sparse_output(dt: float) -> None:
    """The 1–2-mode plant used to miss the maximum inside the LCE while cooling (0.015–0.02 K)."""
    scene = plant.load_scene("paper-calibrated-pulsed")
    t = np.linspace(0.0, scene.simulation.duration, round(scene.simulation.duration / dt) + 1)
    res = plant.simulate(scene, times=t)
    ref = reference_simulate(scene, times=t)
    assert res.info["n_modes"] <= 2  # the sparse-output case the issue is about
    assert np.max(np.abs(res.T_max - ref.T_max)) < scene.simulation.tolerance.temperature


def test_orbit_scenes_with_other_schedules_do_not_share_a_plant() -> None:
    """The start of the orbit depends on the schedule: the cache must not reuse another's."""
    plant.clear_fidelity_cache()
    a = _variant(initial={"orbit": True})
    b = copy.deepcopy(a)
    b["heater"]["schedule"] = {"kind": "pulsed", "period": 6.0, "on_time": 2.0}
    plant.simulate(a)
    warm = plant.simulate(b)
    plant.clear_fidelity_cache()
    cold = plant.simulate(b)
    np.testing.assert_array_equal(warm.T_heater, cold.T_heater)
    np.testing.assert_array_equal(warm.curvature, cold.curvature)


# Recorded from the previous implementation (main at 1c1b594, before the base state, the initial
# state and the T_max spacing entered the fidelity choice) with plant.simulate(scene,
# times=grid): (scene, output spacing [s] or None for the scene's grid, n_modes,
# quadrature_points, estimated T_heater_K, estimated radius_rel, sum of T_heater, sum of
# curvature).  A regression table, not a reference: scenes without the new keys keep their
# choices and outputs (T_max is not in it: its search grid is finer now, by design).  Two
# radius_rel values at 0.1 s output were updated when the quadrature check's reference became
# the knot-split one (plant.quadrature_reference, more accurate than 64-point Gauss; measured
# against scipy quad in tests/test_quadrature_reference.py): 1.2403e-4 -> 1.1993e-4 and
# 1.3726e-4 -> 1.3673e-4.
# fmt: off
PREVIOUS: list[tuple[str, float | None, int, int, float, float, float, float]] = [
    ("gait-default", None, 2, 6, 3.071697120889282e-05, 0.00014058384514134052,
     443853.8692935461, 950406.2184695334),
    ("gait-default", 1.0, 1, 3, 2.996714778092104e-13, 0.00045332820359932573,
     22231.933851691687, 47543.39061346441),
    ("gait-default", 0.1, 2, 6, 7.583936499374811e-08, 0.00013726678413563634,
     221947.73150304036, 475211.8604419911),
    ("paper-calibrated-constant", None, 2, 6, 3.071697120888229e-05, 0.00020738367624990192,
     94193.34240407174, 237924.8960611021),
    ("paper-calibrated-constant", 1.0, 1, 2, 2.996714778092104e-13, 0.00015562756085560315,
     4762.312823615848, 12017.522266776881),
    ("paper-calibrated-constant", 0.1, 2, 6, 7.583936499369624e-08, 0.00011992984623214322,
     47124.66176596401, 119026.07195694401),
    ("paper-calibrated-pulsed", None, 2, 6, 3.071697120889282e-05, 0.0002107062491557517,
     106670.1387093142, 212669.1608727096),
    ("paper-calibrated-pulsed", 1.0, 1, 3, 2.996714778092104e-13, 0.00045332820359932573,
     5372.744627139779, 10656.820918665264),
    ("paper-calibrated-pulsed", 0.1, 2, 6, 7.583936499369624e-08, 0.00013673101850347785,
     53355.86476726447, 106343.62608269433),
    ("paper-printed-constant", None, 1, 2, 5.771966695353105e-08, 1.2927235508685088e-06,
     100822.86688155483, 286049.88519034913),
    ("paper-printed-constant", 1.0, 1, 2, 2.1837489682376286e-128, 5.504135549124166e-07,
     5092.88881044, 14421.037359019865),
    ("paper-printed-constant", 0.1, 1, 2, 2.6504367375084245e-14, 5.504135549124166e-07,
     50439.36988813449, 143088.78354185904),
    ("paper-printed-pulsed", None, 1, 2, 5.7719666953579034e-08, 3.0115833553051427e-06,
     111513.91654109152, 278807.88550771197),
    ("paper-printed-pulsed", 1.0, 1, 2, 2.1837489682376286e-128, 5.504135549124166e-07,
     5605.636564511387, 13958.72489163318),
    ("paper-printed-pulsed", 0.1, 1, 2, 2.6504367375084245e-14, 3.0099496192903026e-06,
     55772.871787277974, 139405.93002120577),
]
# fmt: on


@pytest.mark.parametrize("row", PREVIOUS, ids=[f"{r[0]}@{r[1]}" for r in PREVIOUS])
def test_scenes_without_new_keys_keep_their_choice(row: tuple[Any, ...]) -> None:
    name, dt, n_modes, points, est_t, est_r, heater_sum, curvature_sum = row
    scene = plant.load_scene(name)
    duration = scene.simulation.duration
    t = None if dt is None else np.linspace(0.0, duration, round(duration / dt) + 1)
    res = plant.simulate(scene, times=t)
    assert (res.info["n_modes"], res.info["quadrature_points"]) == (n_modes, points)
    est = res.info["estimated_error"]
    assert est["T_heater_K"] == pytest.approx(est_t, rel=1e-9, abs=1e-300)
    if est["radius_samples_evaluated"] == 0:
        # the radius bound's cheap form, reported when below 1e-6 of the tolerance: it bounds
        # the per-sample form recorded here, so the estimate can only grow, and only that much
        slack = 1e-6 * scene.simulation.tolerance.radius
        assert est_r * (1.0 - 1e-9) <= est["radius_rel"] <= est_r + slack
    else:
        assert est["radius_rel"] == pytest.approx(est_r, rel=1e-9)
    assert float(np.sum(res.T_heater)) == pytest.approx(heater_sum, rel=1e-13)
    assert float(np.sum(res.curvature)) == pytest.approx(curvature_sum, rel=1e-13)


@pytest.mark.parametrize("name", ["paper-calibrated-pulsed", "paper-printed-pulsed"])
def test_t_max_search_bound_holds_against_a_dense_profile(name: str) -> None:
    """The reported T_max_search_K bounds the miss against the same model on 4000 heights."""
    from plant.modes import steady_profile

    scene = plant.load_scene(name)
    t = np.linspace(0.0, scene.simulation.duration, 76)
    res = plant.simulate(scene, times=t)
    p = plant.Plant.build(
        scene, res.info["n_modes"], quadrature_points=res.info["quadrature_points"]
    )
    z = np.linspace(0.0, p.basis.stack.boundaries[-1], 4000)
    shapes = p.basis.shapes(z)
    gains = p.input_gains
    feed = steady_profile(p.basis.stack, scene.heater.interface, z) * scene.heater.flux
    feed = feed - shapes @ (gains / p.basis.rates)
    starts, levels = plant.schedule_segments(scene.heater.schedule, float(t[-1]))
    dense = plant.modal_outputs(p.basis.rates, gains, shapes, starts, levels, t, feed)
    dense_max = dense.max(axis=1) + scene.environment.ambient
    miss = dense_max - res.T_max
    bound = res.info["estimated_error"]["T_max_search_K"]
    assert np.all(miss <= bound + 1e-9)
    assert bound <= 0.5 * scene.simulation.tolerance.temperature


def test_green_diagonal_includes_contact_resistance() -> None:
    """G(z, z) = Σ Zₙ(z)²/μₙ in closed form, against 2000 modes, with a contact resistance."""
    from plant.modal_error import _green_diagonal
    from plant.modes import ThermalStack, modal_basis

    stack = ThermalStack(
        [5e-5, 5e-4], [0.2, 0.3], [1e-7, 2e-7], 12.0, 30.0, contact_resistance=[5e-3]
    )
    z = np.array([1e-5, 4.9e-5, 6e-5, 3e-4, 5.5e-4])
    basis = modal_basis(stack, 2000)
    series = (basis.shapes(z) ** 2) @ (1.0 / basis.rates)
    closed = _green_diagonal(stack, z)
    assert np.all(closed >= series)  # the series converges from below
    np.testing.assert_allclose(closed, series, rtol=2e-5)


@pytest.mark.parametrize("name", ["initial_profile", "steep_hot_top", "initial_orbit"])
def test_heater_bound_without_static_correction_covers_the_initial_state(name: str) -> None:
    """No correction, no residual term: the dropped modes' initial content is missing at t = 0."""
    scene = plant.load_scene(SCENES[name])
    t = np.concatenate([[0.0], np.geomspace(1e-3, 12.0, 60)])
    big = plant.Plant.build(scene, n_modes=96, quadrature_points=16).simulate(times=t)
    for n_modes in (1, 2, 4):
        res = plant.simulate(
            scene, n_modes=n_modes, static_correction=False, quadrature_points=16, times=t
        )
        error = np.max(np.abs(res.T_heater - big.T_heater))
        assert error <= res.info["estimated_error"]["T_heater_K"]
