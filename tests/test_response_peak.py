"""modal_response: the pruned profile peak equals the dense maximum; flushing of tiny terms."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from plant import load_scene, modal_outputs, modal_states, schedule_segments, simulate
from plant.model import Plant
from plant.response import modal_response


def _system(seed: int, n: int = 6, r: int = 15) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    rates = np.sort(rng.uniform(0.05, 3e3, n))
    gains = rng.normal(size=n)
    rows = rng.normal(size=(r, n))
    feed = rng.normal(size=r)
    return rates, gains, rows, feed


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("grid", ["uniform", "on-switch", "scattered"])
def test_peak_equals_dense_maximum(seed: int, grid: str) -> None:
    rates, gains, rows, feed = _system(seed)
    starts = np.array([0.0, 2.0, 2.5, 7.0, 7.001, 9.0])
    levels = np.array([1.0, 0.0, 0.7, 0.2, 1.0, 0.0])
    if grid == "uniform":
        t = np.linspace(0.0, 12.0, 12_345)
    elif grid == "on-switch":
        t = np.linspace(0.0, 12.0, 12_001)  # every switch is a sample
    else:
        t = np.sort(np.random.default_rng(seed).uniform(0.0, 12.0, 2000))
    for d in (None, feed):
        dense = modal_outputs(rates, gains, rows, starts, levels, t, d)
        out, peak = modal_response(
            rates, gains, rows[:2], starts, levels, t, None if d is None else d[:2], None, rows, d
        )
        assert peak is not None
        np.testing.assert_allclose(out, dense[:, :2], rtol=0, atol=1e-12)
        np.testing.assert_allclose(peak, dense.max(axis=1), rtol=0, atol=1e-12)


def test_fast_modes_over_long_segments_stay_exact() -> None:
    """Decay factors that underflow are flushed to 0: still exact against modal_states."""
    rates = np.array([0.1, 50.0, 3e3, 4e4])
    gains = np.array([1.0, -2.0, 3.0, 0.5])
    c = np.eye(4)
    t = np.linspace(0.0, 40.0, 40_001)
    starts, levels = np.array([0.0, 20.0]), np.array([1.0, 0.0])
    got = modal_outputs(rates, gains, c, starts, levels, t)
    want = modal_states(rates, gains, starts, levels, t)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("name", ["paper-printed-pulsed", "paper-calibrated-pulsed"])
def test_plant_outputs_match_dense_evaluation(name: str) -> None:
    scene = load_scene(name)
    t = np.linspace(0.0, scene.simulation.duration, 20_001)
    result = simulate(scene, times=t)
    plant = Plant.build(
        scene, n_modes=result.info["n_modes"], quadrature_points=result.info["quadrature_points"]
    )
    starts, levels = schedule_segments(scene.heater.schedule, scene.simulation.duration)
    temps = modal_outputs(
        plant.basis.rates,
        plant.input_gains,
        plant.output_matrix,
        starts,
        levels,
        t,
        plant.feedthrough,
    )
    dense = plant.outputs(temps + scene.environment.ambient)
    np.testing.assert_allclose(result.T_heater, dense["T_heater"], rtol=0, atol=1e-10)
    np.testing.assert_allclose(result.T_max, dense["T_max"], rtol=0, atol=1e-10)
    np.testing.assert_allclose(result.curvature, dense["curvature"], rtol=1e-12, atol=1e-9)


def test_peak_when_the_maximum_changes_row_late_in_a_long_run() -> None:
    """Row 1 leads for ~10⁴ samples, row 0 at the end (the reference): long evaluated groups."""
    rates = np.array([0.05, 0.02])
    gains = np.array([0.05, 0.01])  # equilibria 1.0 and 0.5
    x0 = np.array([0.0, 2.0])
    rows = np.eye(2)
    t = np.linspace(0.0, 100.0, 100_001)
    dense = modal_outputs(rates, gains, rows, [0.0], [1.0], t, x0=x0)
    _, peak = modal_response(rates, gains, rows[:1], [0.0], [1.0], t, None, x0, rows)
    assert peak is not None
    assert np.any(dense[:, 1] > dense[:, 0]) and dense[-1, 0] > dense[-1, 1]
    np.testing.assert_allclose(peak, dense.max(axis=1), rtol=0, atol=1e-12)


def _direct_outputs(*args: Any) -> np.ndarray:
    """modal_outputs by its direct path (no uniform-grid tiles): the independent reference."""
    from plant import response

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(response, "_DIRECT_MAX_SAMPLES", 10**9)
        return np.asarray(modal_outputs(*args))


@pytest.mark.parametrize("span, chunk", [(1, 1), (3, 7), (64, 256)])
def test_peak_search_in_spans_and_chunks(
    monkeypatch: pytest.MonkeyPatch, span: int, chunk: int
) -> None:
    """The two-pass bound (spans, then blocks) and the chunked evaluation keep the exact maximum.

    The calibrated strip's profile under switches 1 ms to 20 s apart (runs of 1 to 20 000
    samples, bounded in several groups): after each switch the hottest row moves.
    """
    from plant import response

    monkeypatch.setattr(response, "_SPAN", span)
    monkeypatch.setattr(response, "_PEAK_BLOCKS", chunk)
    p = Plant.build(load_scene("paper-calibrated-pulsed"), n_modes=7)
    rows = p.output_matrix[p.layout.profile]
    feed = p.feedthrough[p.layout.profile]
    starts = np.array([0.0, 0.001, 0.3, 0.31, 4.0, 4.0005, 24.0, 25.0])
    levels = np.array([1.0, 0.2, 0.9, 0.0, 1.0, 0.4, 0.0, 1.0])
    t = np.linspace(0.0, 30.0, 30_001)
    args = (p.basis.rates, p.input_gains)
    dense = _direct_outputs(*args, rows, starts, levels, t, feed)
    _, peak = modal_response(*args, rows[:1], starts, levels, t, feed[:1], None, rows, feed)
    assert peak is not None
    assert np.count_nonzero(dense.max(axis=1) > dense[:, 0] + 1e-9) > 1000  # the search matters
    np.testing.assert_allclose(peak, dense.max(axis=1), rtol=0, atol=1e-10)


@pytest.mark.parametrize("limits", [(None, None), (64, 64)])
def test_peak_and_outputs_of_a_fast_pwm_in_batches(
    monkeypatch: pytest.MonkeyPatch, limits: tuple[int | None, int | None]
) -> None:
    """Runs of 3-4 samples (no bound: every row evaluated) and runs in small batches.

    The outputs are bitwise those of one batch; the peak is the dense maximum.
    """
    from plant import response

    p = Plant.build(load_scene("paper-calibrated-pulsed"), n_modes=7)
    rows = p.output_matrix[p.layout.profile]
    feed = p.feedthrough[p.layout.profile]
    t = np.linspace(0.0, 3.0, 3001)
    starts = np.concatenate([np.arange(0.0, 1.5, 0.0035), [1.5, 2.2]])  # 3-4 samples, then long
    levels = np.resize([1.0, 0.0, 0.6], starts.size)
    args = (p.basis.rates, p.input_gains)
    dense = _direct_outputs(*args, rows, starts, levels, t, feed)
    whole, _ = modal_response(*args, rows[:3], starts, levels, t, feed[:3], None, rows, feed)
    if limits[0] is not None:
        monkeypatch.setattr(response, "_CHUNK_ELEMENTS", limits[0])
        monkeypatch.setattr(response, "_PEAK_ELEMENTS", limits[1])
    out, peak = modal_response(*args, rows[:3], starts, levels, t, feed[:3], None, rows, feed)
    assert peak is not None
    np.testing.assert_array_equal(out, whole)
    np.testing.assert_allclose(out, dense[:, :3], rtol=0, atol=1e-10)
    assert np.count_nonzero(dense.max(axis=1) > dense[:, 0] + 1e-9) > 100  # the search matters
    np.testing.assert_allclose(peak, dense.max(axis=1), rtol=0, atol=1e-10)
