"""Scene sweeps: the batched recursion against the single-scene path, grouping, bad input."""

from __future__ import annotations

import numpy as np
import pytest

import plant
from plant.response import modal_outputs
from plant.sweep import batched_outputs, simulate_sweep


def test_batched_outputs_match_one_column_at_a_time() -> None:
    rng = np.random.default_rng(3)
    mu = np.sort(rng.uniform(0.05, 40.0, 6))
    b = rng.uniform(0.5, 2.0, 6)
    c = rng.normal(size=(4, 6))
    d = rng.normal(size=4)
    starts = np.array([0.0, 0.7, 2.0, 2.5, 6.0])
    levels = rng.uniform(0.0, 1.0, (starts.size, 3))
    # a non-uniform grid that hits switching instants exactly (left-limit feedthrough)
    t = np.unique(np.concatenate([np.linspace(0.0, 9.0, 37), starts, [0.05, 2.5000001]]))
    out, peak = batched_outputs(mu, b, c, starts, levels, t, feedthrough=d)
    assert peak is None
    assert out.shape == (3, 4, t.size)
    for k in range(3):
        one = modal_outputs(mu, b, c, starts, levels[:, k], t, feedthrough=d)
        np.testing.assert_allclose(out[k], one.T, rtol=1e-12, atol=1e-12)


def test_batched_outputs_reject_bad_shapes() -> None:
    with pytest.raises(ValueError, match=r"levels must be a finite \(S=2, K\) array"):
        batched_outputs([1.0], [1.0], [[1.0]], [0.0, 1.0], np.ones((3, 2)), [0.0, 1.0])
    with pytest.raises(ValueError, match="starts must"):
        batched_outputs([1.0], [1.0], [[1.0]], [0.5, 1.0], np.ones((2, 1)), [0.0])
    with pytest.raises(ValueError, match="rates"):
        batched_outputs([0.0], [1.0], [[1.0]], [0.0], np.ones((1, 1)), [0.0])


@pytest.fixture(scope="module")
def family() -> list[plant.Scene]:
    base = plant.load_scene("paper-calibrated-pulsed")
    scenes = [
        plant.override(base, {"power": p, "ambient": a})
        for p in (0.0, 0.2, 0.3)
        for a in (20.0, 30.0)
    ]
    scenes.append(plant.load_scene("paper-calibrated-constant"))  # same strip, other schedule
    scenes.append(plant.override(base, {"h_top": 20.0}))  # other modes: its own group
    return scenes


def test_sweep_groups_by_thermal_problem_and_matches_single_runs(family) -> None:
    messages: list[str] = []
    t = np.linspace(0.0, 75.0, 1501)  # one grid: the constant-power scene has its own default
    results = simulate_sweep(family, times=t, progress=messages.append)
    assert len(results) == len(family)
    sizes = [r.info["sweep"]["group_size"] for r in results]
    assert sizes[:7] == [7] * 7 and sizes[7] == 1
    assert len(messages) == 2 and messages[0].startswith("group 1/2: 7 scene(s)")
    for res, sc in zip(results, family, strict=True):
        sweep = res.info["sweep"]
        assert res.info["n_modes"] >= sweep["chosen_n_modes"]
        assert res.info["quadrature_points"] >= sweep["chosen_quadrature_points"]
        single = plant.simulate(
            sc,
            n_modes=res.info["n_modes"],
            quadrature_points=res.info["quadrature_points"],
            times=t,
        )
        np.testing.assert_allclose(res.T_heater, single.T_heater, rtol=0, atol=1e-10)
        np.testing.assert_allclose(res.T_max, single.T_max, rtol=0, atol=1e-10)
        np.testing.assert_allclose(res.curvature, single.curvature, rtol=1e-10, atol=1e-10)
    # the zero-power member sits at its ambient
    assert np.all(results[0].T_heater == 20.0) and np.all(results[0].curvature == 0.0)


def test_sweep_members_meet_their_tolerance_against_the_reference(family) -> None:
    results = simulate_sweep(family[3:5])  # 0.2 W at 30 C, 0.3 W at 20 C
    for res, sc in zip(results, family[3:5], strict=True):
        ref = plant.reference_simulate(sc)
        assert np.max(np.abs(res.T_heater - ref.T_heater)) <= sc.simulation.tolerance.temperature


def test_sweep_rejects_an_empty_list() -> None:
    with pytest.raises(ValueError, match="empty"):
        simulate_sweep([])


def test_a_shared_basis_gives_the_same_fidelity_choice() -> None:
    scene = plant.load_scene("paper-calibrated-pulsed")
    pool = plant.modal_basis(plant.ThermalStack.from_scene(scene), 32)
    own = plant.choose_fidelity(scene)
    shared = plant.choose_fidelity(scene, basis=pool)
    for key in ("n_modes", "quadrature_points", "static_correction"):
        assert shared.info[key] == own.info[key]
    for key, value in own.info["estimated_error"].items():
        assert shared.info["estimated_error"][key] == pytest.approx(value, rel=1e-9, nan_ok=True)
    other = plant.override(scene, {"h_top": 30.0})
    with pytest.raises(ValueError, match="another stack"):
        plant.choose_fidelity(other, basis=pool)


def test_long_grids_run_scene_by_scene_with_their_own_choice(family) -> None:
    t = np.linspace(0.0, 30.0, 6001)
    messages: list[str] = []
    results = simulate_sweep(family[2:4], times=t, progress=messages.append)
    assert messages and messages[0].startswith("group 1/1: 2 scene(s)")
    assert all(res.info["wall_time_s"] > 0 for res in results)
    for res, sc in zip(results, family[2:4], strict=True):
        assert res.info["sweep"]["batched"] is False
        assert res.info["n_modes"] == res.info["sweep"]["chosen_n_modes"]
        single = plant.simulate(sc, times=t)
        np.testing.assert_allclose(res.curvature, single.curvature, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(res.T_max, single.T_max, rtol=0, atol=1e-10)
