"""The radius bound's search over the output samples (plant.radius_bound._largest_bound).

The search evaluates the per-sample bound only at the first 1, 2, 4, … samples of each input
segment while the cheap bound of the next sample exceeds the largest value found.  Its result
must be the maximum of the per-sample bound over every sample (brute force: the bound evaluated
at every sample), a bound that cannot be evaluated (NaN) must count as unbounded, and the
fidelity choice must then not report the radius tolerance as met.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import plant
from plant import radius_bound
from plant.fidelity_cache import clear_fidelity_cache, thermal_problem
from plant.modal_error import SwitchMemory
from plant.radius_bound import _largest_bound, _NodeBound, radius_error_bound

NONE = {"radius_rel": 0.0, "curvature_1_per_m": 0.0, "samples_evaluated": 0.0}


class _FakeBound:
    """A per-sample bound ``values(t)`` under a cheap bound ``cheap(t)`` (both [-])."""

    def __init__(self, values, cheap) -> None:  # type: ignore[no-untyped-def]
        self.values, self.cheap = values, cheap
        self.evaluated = 0

    def cheap_kappa(self, t: np.ndarray) -> np.ndarray:
        return np.asarray(self.cheap(t), dtype=float)

    @staticmethod
    def cheap_rel(bound: np.ndarray) -> np.ndarray:
        return bound  # the fake's cheap bound is already relative

    def local_values(self, t: np.ndarray) -> np.ndarray:
        self.evaluated += t.size
        return np.asarray(self.values(t), dtype=float)


def _segment_decay(starts: np.ndarray, t: np.ndarray, scale: float) -> np.ndarray:
    """The decay ``scale`` · e^{−(t − s_k)} in segment k: decreasing along each segment."""
    seg = np.searchsorted(starts, t, side="right") - 1
    return scale * np.exp(-(t - starts[np.maximum(seg, 0)]))


def _brute_force(bound: _FakeBound, ts: np.ndarray, starts: np.ndarray) -> float:
    """Max of the per-sample bound over the samples after the first segment start."""
    inside = ts > starts[0]
    return float(np.max(bound.values(ts[inside]), initial=0.0))


def test_the_search_finds_the_largest_per_sample_bound() -> None:
    rng = np.random.default_rng(3)
    for _ in range(40):
        starts = np.concatenate([[0.0], np.sort(rng.uniform(0.0, 10.0, rng.integers(0, 12)))])
        ts = np.sort(rng.uniform(0.0, 10.0, rng.integers(1, 3000)))
        peak = rng.uniform(0.1, 2.0)
        # the per-sample bound lies under the cheap one, with bumps inside segments
        bound = _FakeBound(
            lambda t, s=starts, p=peak: _segment_decay(s, t, p) * (0.5 + 0.5 * np.sin(7 * t) ** 2),
            lambda t, s=starts, p=peak: _segment_decay(s, t, p),
        )
        got = _largest_bound(bound, ts, starts, NONE)  # type: ignore[arg-type]
        want = _brute_force(bound, ts, starts)
        assert got["radius_rel"] == want
        assert got["samples_evaluated"] <= ts.size


@pytest.mark.parametrize("where", ["first", "later", "last"])
def test_a_nan_per_sample_bound_counts_as_unbounded(where: str) -> None:
    starts = np.array([0.0, 2.0, 5.0])
    ts = np.linspace(0.0, 8.0, 801)
    # NaN at a segment's first sample, at a sample of a later round, at the very last sample
    bad = {"first": ts[201], "later": ts[510], "last": ts[-1]}[where]

    def values(t: np.ndarray) -> np.ndarray:
        out = 0.5 * _segment_decay(starts, t, 1.0)
        return np.where(t == bad, np.nan, out)

    # a cheap bound that keeps the search going to the NaN sample (flat, above every value)
    bound = _FakeBound(values, lambda t: np.full(t.shape, 1.0))
    got = _largest_bound(bound, ts, starts, NONE)  # type: ignore[arg-type]
    assert got["radius_rel"] == np.inf
    assert bound.evaluated > 0


def test_a_nan_cheap_bound_counts_as_unbounded(monkeypatch: pytest.MonkeyPatch) -> None:
    starts = np.array([0.0, 2.0])
    ts = np.linspace(0.0, 4.0, 41)
    cheap = lambda t: np.where(t > 2.0, np.nan, 0.1)  # noqa: E731
    for enough in (0.0, 1.0):  # the cheap-only answer must not pass either
        bound = _FakeBound(lambda t: np.zeros(t.shape), cheap)
        got = _largest_bound(bound, ts, starts, NONE, enough)  # type: ignore[arg-type]
        # no sample after the NaN may be skipped: all were evaluated, and they are 0
        assert got["radius_rel"] == 0.0 and got["samples_evaluated"] == ts.size - 1
        assert got["curvature_1_per_m"] == np.inf
    monkeypatch.setattr(radius_bound, "_RADIUS_MAX_SAMPLES", 4)  # stopped before the end
    bound = _FakeBound(lambda t: np.zeros(t.shape), cheap)
    assert _largest_bound(bound, ts, starts, NONE)["radius_rel"] == np.inf  # type: ignore[arg-type]


def test_a_nan_curvature_makes_the_per_sample_bound_unbounded() -> None:
    """On a real plant: a node temperature that is not a number gives +inf, not 0."""
    scene = plant.load_scene("paper-calibrated-pulsed")
    starts, levels = plant.schedule_segments(scene.heater.schedule, 75.0)
    pool = thermal_problem(scene).pool(32)
    p = plant.Plant.build(scene, 4, True, 6, basis=pool)
    fixed = radius_bound.NodeTerms(p, pool)
    bound = _NodeBound(p, fixed, starts, levels, SwitchMemory(starts, levels, pool.rates))
    t_b = np.array([0.5, 21.0, 30.0])
    finite = bound.local_values(t_b)
    assert np.all(np.isfinite(finite))
    spoiled = bound._temperatures

    def temps(t: np.ndarray) -> np.ndarray:
        out = spoiled(t)
        out[1, 0] = np.nan
        return out

    bound._temperatures = temps  # type: ignore[method-assign]
    got = bound.local_values(t_b)
    assert got[1] == np.inf
    np.testing.assert_array_equal(got[[0, 2]], finite[[0, 2]])


def test_the_search_matches_brute_force_on_a_plant() -> None:
    """The bundled calibrated scene at 10 ms output: max of the bound at every sample."""
    scene = plant.load_scene("paper-calibrated-pulsed")
    t = np.linspace(0.0, 30.0, 3001)
    starts, levels = plant.schedule_segments(scene.heater.schedule, 30.0)
    pool = thermal_problem(scene).pool(32)
    for n in (2, 5):
        p = plant.Plant.build(scene, n, True, 6, basis=pool)
        got = radius_error_bound(p, pool, starts, levels, t)
        bound = _NodeBound(p, radius_bound.NodeTerms(p, pool), starts, levels, None)
        inside = t > starts[0]
        want = float(np.max(bound.local_values(t[inside])))
        assert got["radius_rel"] == pytest.approx(want, rel=1e-12)
        assert 0 < got["samples_evaluated"] < t.size / 10


def test_the_sample_cap_keeps_the_bound_an_upper_bound(monkeypatch: pytest.MonkeyPatch) -> None:
    starts = np.array([0.0, 3.0])
    ts = np.linspace(0.0, 6.0, 6001)
    bound = _FakeBound(
        lambda t: 0.5 * _segment_decay(starts, t, 1.0) * np.cos(t) ** 2,
        lambda t: _segment_decay(starts, t, 1.0),
    )
    full = _largest_bound(bound, ts, starts, NONE)  # type: ignore[arg-type]
    monkeypatch.setattr(radius_bound, "_RADIUS_MAX_SAMPLES", 5)
    capped = _largest_bound(bound, ts, starts, NONE)  # type: ignore[arg-type]
    assert capped["radius_rel"] >= full["radius_rel"] == _brute_force(bound, ts, starts)
    assert capped["samples_evaluated"] >= 5


def test_a_nan_radius_bound_escalates_the_fidelity(monkeypatch: pytest.MonkeyPatch) -> None:
    """The choice must not report a NaN bound as within the radius tolerance."""
    clear_fidelity_cache()
    base = plant.load_scene("paper-printed-pulsed")
    scene = replace(base, simulation=replace(base.simulation, duration=26.0))
    t = np.linspace(0.0, 26.0, 26001)  # 1 ms: the per-sample bound is evaluated
    honest = plant.choose_fidelity(scene, t)
    assert honest.info["estimated_error"]["radius_rel"] <= scene.simulation.tolerance.radius
    assert honest.info["estimated_error"]["radius_samples_evaluated"] > 0
    real = _NodeBound.local_values

    def spoiled(self: _NodeBound, t_b: np.ndarray) -> np.ndarray:
        out = real(self, t_b).copy()
        out[0] = np.nan  # a segment's first sample: always among the samples scored
        return out

    monkeypatch.setattr(_NodeBound, "local_values", spoiled)
    choice = plant.choose_fidelity(scene, t)
    est = choice.info["estimated_error"]
    # the NaN bound sent the choice to more modes, up to where the cheap bound alone (which
    # never evaluates the spoiled per-sample bound) meets the tolerance
    assert choice.info["n_modes"] > honest.info["n_modes"]
    assert "radius bound" in choice.info["fidelity"]["n_modes"]
    assert est["radius_samples_evaluated"] == 0
    assert est["radius_rel"] <= scene.simulation.tolerance.radius
    # a radius bound made of NaN everywhere is never met: the whole pool, and the choice says so
    monkeypatch.setattr(_NodeBound, "cheap_kappa", lambda self, t_b: np.full(t_b.shape, np.nan))
    choice = plant.choose_fidelity(scene, t)
    est = choice.info["estimated_error"]
    assert not est["radius_rel"] <= scene.simulation.tolerance.radius
    assert est["radius_rel_modal"] == np.inf
    assert "not reached" in choice.info["fidelity"]["n_modes"]
    clear_fidelity_cache()


def test_the_few_segment_search_matches_the_array_search(monkeypatch: pytest.MonkeyPatch) -> None:
    """The two bookkeepings of the search (Python lists, arrays) give the same result."""
    rng = np.random.default_rng(11)
    for _ in range(30):
        starts = np.concatenate([[0.0], np.sort(rng.uniform(0.0, 10.0, rng.integers(0, 50)))])
        ts = np.sort(rng.uniform(0.0, 10.0, rng.integers(1, 4000)))
        peak = rng.uniform(0.1, 2.0)
        results = []
        for few in (0, 10**6):  # every search on arrays, then every one on lists
            monkeypatch.setattr(radius_bound, "_FEW_SEGMENTS", few)
            bound = _FakeBound(
                lambda t, s=starts, p=peak: _segment_decay(s, t, p) * np.cos(3 * t) ** 2,
                lambda t, s=starts, p=peak: _segment_decay(s, t, p),
            )
            results.append((_largest_bound(bound, ts, starts, NONE), bound.evaluated))  # type: ignore[arg-type]
        assert results[0] == results[1]
        assert results[0][0]["radius_rel"] == _brute_force(bound, ts, starts)


@pytest.mark.parametrize("few", [0, 10**6])
def test_a_segment_at_the_cheap_bounds_floor_stops_the_search(
    monkeypatch: pytest.MonkeyPatch, few: int
) -> None:
    """A constant input at 1 ms output: the search ends where the cheap bound stops decaying.

    Its result still bounds the per-sample bound at every sample (brute force), and it is
    within the ``enough`` it was given; far fewer samples are evaluated than there are.
    """
    monkeypatch.setattr(radius_bound, "_FEW_SEGMENTS", few)
    scene = plant.load_scene("paper-calibrated-constant")
    t = np.linspace(0.0, 8.0, 8001)
    starts, levels = plant.schedule_segments(scene.heater.schedule, 8.0)
    pool = thermal_problem(scene).pool(32)
    p = plant.Plant.build(scene, 7, True, 8, basis=pool)
    enough = 1e-8
    got = radius_error_bound(p, pool, starts, levels, t, enough=enough)
    bound = _NodeBound(p, radius_bound.NodeTerms(p, pool), starts, levels, None)
    assert np.isfinite(bound.floor_elapsed())
    want = float(np.max(bound.local_values(t[t > starts[0]])))
    assert want <= got["radius_rel"] <= enough
    assert 0 < got["samples_evaluated"] < t.size / 4
    # without ``enough`` every sample is evaluated and the maximum is exact
    exact = radius_error_bound(p, pool, starts, levels, t)
    assert exact["radius_rel"] == want
    assert exact["samples_evaluated"] == t.size - 1
