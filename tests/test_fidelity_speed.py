"""The fidelity choice's faster paths against the straightforward computations they replace.

Each fast path (the slope ranges of the radius bound, the switch memory with kept columns, the
curvature summed sample by sample, the heater data and ``T_max`` bound cached per thermal
problem, the partial ranking of the quadrature check's peaks) is compared with an independent
brute-force evaluation written here, on random or bundled inputs.
"""

from __future__ import annotations

import numpy as np
import pytest

import plant
from plant.curvature import curvature_map
from plant.fidelity_cache import clear_fidelity_cache, thermal_problem
from plant.modal_error import SwitchMemory, heater_data
from plant.model import tmax_search_bound
from plant.modes import steady_profile
from plant.quadrature_check import (
    QUADRATURE_CANDIDATES,
    QuadratureCheck,
    _largest_first,
    sum_by_sample,
)
from plant.radius_bound import _slope_ranges, _strain_tables, radius_error_bound

SCENE = "paper-calibrated-pulsed"


def _brute_slope_ranges(
    cmap: plant.CurvatureMap, low: np.ndarray, high: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Least and largest dε⁰/dT over the pieces each [low, high] meets, piece by piece."""
    s_lo = np.full(low.shape, np.inf)
    s_hi = np.full(low.shape, -np.inf)
    for i, layer in enumerate(cmap.layers):
        nodes = np.flatnonzero(cmap.layer_of_node == i)
        if nodes.size == 0:
            continue
        alpha = float(layer.thermal_expansion)
        knots = np.asarray(layer.shrink_strain.temperature, dtype=float)
        strain = np.asarray(layer.shrink_strain.strain, dtype=float)
        edges = np.concatenate([[-np.inf], knots, [np.inf]])
        slopes = np.concatenate([[alpha], alpha - np.diff(strain) / np.diff(knots), [alpha]])
        for j, slope in enumerate(slopes):
            meets = (edges[j] <= high[:, nodes]) & (edges[j + 1] >= low[:, nodes])
            s_lo[:, nodes] = np.where(meets, np.minimum(s_lo[:, nodes], slope), s_lo[:, nodes])
            s_hi[:, nodes] = np.where(meets, np.maximum(s_hi[:, nodes], slope), s_hi[:, nodes])
    return s_lo, s_hi


@pytest.mark.parametrize("points", [1, 3, 8])
def test_slope_ranges_match_the_piece_by_piece_search(points: int) -> None:
    scene = plant.load_scene(SCENE)
    cmap = curvature_map(scene.layers, scene.environment.ambient, points)
    knots = np.asarray(scene.layers[1].shrink_strain.temperature, dtype=float)
    rng = np.random.default_rng(points)
    # ranges starting and ending on knots exactly, inside pieces, empty and wide
    centre = rng.choice(np.concatenate([knots, rng.uniform(0.0, 130.0, 30)]), (400, cmap.z.size))
    width = rng.choice([0.0, 1e-9, 0.5, 30.0], centre.shape) * rng.uniform(0.0, 1.0, centre.shape)
    low = centre - width * rng.integers(0, 2, centre.shape)
    high = centre + width
    low[0, 0] = high[1, 0] = np.nan  # touches no piece
    got = _slope_ranges(_strain_tables(cmap), low, high)
    want = _brute_slope_ranges(cmap, low, high)
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])


def test_switch_memory_columns_match_the_direct_sum() -> None:
    starts = np.array([0.0, 1.0, 1.5, 4.0])
    levels = np.array([1.0, 0.2, 0.7, 0.0])
    rates = np.array([0.3, 2.0, 9.0, 40.0])
    t = np.array([0.0, 0.5, 1.0, 1.2, 1.5, 3.0, 4.0, 6.0])
    jumps = np.diff(np.concatenate([[0.0], levels]))
    for signed in (False, True):
        memory = SwitchMemory(starts, levels, rates, signed=signed)
        for cols in ([3, 1], [0], None, [3, 1]):  # the same columns twice: kept, same values
            picked = np.arange(rates.size) if cols is None else np.asarray(cols)
            want = np.zeros((t.size, picked.size))
            for k, s_k in enumerate(starts):
                weight = jumps[k] if signed else abs(jumps[k])
                late = t > s_k  # a switch at exactly t does not count yet
                want[late] += weight * np.exp(-np.outer(t[late] - s_k, rates[picked]))
            np.testing.assert_allclose(memory.at(t, cols), want, rtol=1e-13, atol=1e-15)


def test_sum_by_sample_matches_the_curvature_map() -> None:
    scene = plant.load_scene(SCENE)
    rng = np.random.default_rng(4)
    for points in (2, 16, 64):
        cmap = curvature_map(scene.layers, scene.environment.ambient, points)
        rows = rng.uniform(20.0, 110.0, (cmap.z.size, 300))
        want = plant.curvature_from_resultants(*cmap._strain_resultants(rows), cmap.section)
        got = sum_by_sample(cmap, rows)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(got, cmap(rows.T), rtol=1e-12, atol=1e-12)


def test_cached_heater_data_and_tmax_bound_equal_the_direct_ones() -> None:
    clear_fidelity_cache()
    scene = plant.load_scene(SCENE)
    problem = thermal_problem(scene)
    pool = problem.pool(32)
    for _ in range(2):  # computed, then taken from the cache
        shapes, rise = problem.heater_data(pool)
        np.testing.assert_array_equal(shapes, pool.shapes([scene.heater_z])[0])
        direct = steady_profile(pool.stack, scene.heater.interface, [scene.heater_z])[0]
        assert rise == pytest.approx(float(direct), rel=1e-15)
    assert heater_data(pool, scene)[1] == rise
    choice = plant.choose_fidelity(scene, np.linspace(0.0, 75.0, 76))
    again = plant.choose_fidelity(scene, np.linspace(0.0, 75.0, 301))  # the cached bound
    for c in (choice, again):
        want = tmax_search_bound(c.plant)
        assert c.info["estimated_error"]["T_max_search_K"] == pytest.approx(want, rel=1e-15)


def test_largest_first_is_the_stable_ranking() -> None:
    rng = np.random.default_rng(7)
    for _ in range(300):
        size = int(rng.integers(1, 120))
        values = rng.choice([0.0, 1.0, 2.0], size) if rng.random() < 0.5 else rng.random(size)
        count = int(rng.integers(1, 40))
        want = np.argsort(-values, kind="stable")[:count]
        np.testing.assert_array_equal(_largest_first(values, count), want)


def test_the_cheap_radius_bound_covers_the_per_sample_bound() -> None:
    scene = plant.load_scene(SCENE)
    t = np.linspace(0.0, 75.0, 751)
    starts, levels = plant.schedule_segments(scene.heater.schedule, 75.0)
    pool = thermal_problem(scene).pool(32)
    for n in (1, 2, 4):
        p = plant.Plant.build(scene, n, True, 6, basis=pool)
        tight = radius_error_bound(p, pool, starts, levels, t)
        cheap = radius_error_bound(p, pool, starts, levels, t, enough=1.0)
        assert tight["samples_evaluated"] > 0 and cheap["samples_evaluated"] == 0
        assert tight["radius_rel"] <= cheap["radius_rel"] <= 1.0
        assert cheap["curvature_1_per_m"] == tight["curvature_1_per_m"]
        # below the cheap value the per-sample bound is evaluated as before
        again = radius_error_bound(p, pool, starts, levels, t, enough=0.5 * cheap["radius_rel"])
        assert again == tight


def _check(scene: plant.Scene, t: np.ndarray, n_modes: int) -> QuadratureCheck:
    """A fresh quadrature check of the ``n_modes`` model on output times ``t``."""
    pool = thermal_problem(scene).pool(32)
    segments = plant.drive.simulation_segments(scene, t)
    return QuadratureCheck(scene, pool, True, t, n_modes, segments)


@pytest.mark.parametrize(("dt", "n_modes"), [(1e-3, 7), (0.1, 2)])
def test_the_quadrature_choice_equals_every_count_checked_in_full(dt: float, n_modes: int) -> None:
    """Counts rejected on the previous count's worst samples: the same choice as full checks."""
    scene = plant.load_scene(SCENE)
    t = np.linspace(0.0, 30.0, round(30.0 / dt) + 1)
    for budget in (5e-4, 1e-3, 2e-3, 1e-9):  # the last one: no count fits
        check = _check(scene, t, n_modes)
        got = check.smallest(budget)
        if budget == 5e-4:  # the fast path was taken (counts 3 and 4 at both spacings)
            assert check._partial
        # each count on its own check, refined in full whatever the budget (no early exit)
        full = {p: _check(scene, t, n_modes).deviation(p) for p in QUADRATURE_CANDIDATES}
        fits = [p for p in QUADRATURE_CANDIDATES if full[p] <= budget]
        want = (fits[0], full[fits[0]]) if fits else min(full.items(), key=lambda i: (i[1], i[0]))
        # the refined samples' references are shared between counts: equal up to rounding
        assert got[0] == want[0], budget
        assert got[1] == pytest.approx(want[1], rel=1e-12, abs=0.0), budget


def test_a_count_rejected_on_its_largest_peak_has_its_full_deviation_when_none_fits() -> None:
    """Rejected on the largest peak's neighbourhood alone, then asked for in full: all samples."""
    scene = plant.load_scene(SCENE)
    t = np.linspace(0.0, 75.0, 75001)  # the bench's 1 ms case
    check = _check(scene, t, 7)
    assert check.smallest(5e-4)[0] == 8
    assert check._partial_fine == {6}
    for points in sorted(check._partial_fine):
        fresh = _check(scene, t, 7)
        assert check.deviation(points) == pytest.approx(fresh.deviation(points), rel=1e-12)
