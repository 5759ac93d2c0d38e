"""Tests of the shared truth builder (plant/truth.py)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import plant
from plant.scene import Scene
from plant.truth import ReferenceTruth, reference_truth, richardson


@pytest.fixture(scope="module")
def short_constant() -> Scene:
    """Calibrated constant heating, 10 s at 1 s output spacing (cheap on fine meshes)."""
    data: dict[str, Any] = plant.scene_to_dict(plant.load_scene("paper-calibrated-constant"))
    data["simulation"]["duration"] = 10.0
    data["simulation"]["dt"] = 1.0
    return plant.load_scene(data)


def test_richardson_is_exact_for_a_pure_power_law_error() -> None:
    exact = np.array([1.0, -2.0, 3.5])
    c = np.array([0.3, 0.1, -0.7])
    h = 0.1
    coarse, fine = exact + c * h**2, exact + c * (h / 3.0) ** 2
    value, error = richardson(coarse, fine, 3.0)
    np.testing.assert_allclose(value, exact, rtol=0, atol=1e-14)
    np.testing.assert_allclose(error, np.abs(c) * (h / 3.0) ** 2, rtol=1e-10)
    # first order: the same identity with order = 1
    value1, _ = richardson(exact + c * h, exact + c * h / 2.0, 2.0, order=1.0)
    np.testing.assert_allclose(value1, exact, rtol=0, atol=1e-14)


def test_extrapolation_beats_both_runs_and_its_uncertainty_is_the_fine_error(
    short_constant: Scene,
) -> None:
    """The reference is second order in the mesh: 1x and 2x extrapolated ≈ a 16x run."""
    truth = reference_truth(short_constant, refinements=(1, 2))
    much_finer = reference_truth(short_constant, refinements=(8, 16))
    assert isinstance(truth, ReferenceTruth)
    assert truth.refinements == (1, 2)
    assert all(2 * a == b for a, b in zip(*truth.cells, strict=True))
    runs = [
        plant.reference_simulate(short_constant, cells=list(c), rtol=1e-8, atol=1e-8)
        for c in truth.cells
    ]
    for name in ("T_heater", "curvature"):
        best = getattr(much_finer, name)
        err_coarse, err_fine = (float(np.max(np.abs(getattr(r, name) - best))) for r in runs)
        err_truth = float(np.max(np.abs(getattr(truth, name) - best)))
        assert 3.0 < err_coarse / err_fine < 5.0, name  # second order: halving h quarters it
        assert err_truth < 0.05 * err_fine, name
    # the uncertainty estimates the finer run's error (what is left is far smaller)
    err_fine_T = float(np.max(np.abs(runs[1].T_heater - much_finer.T_heater)))
    assert 0.5 * err_fine_T < truth.uncertainty_T_heater_K < 2.0 * err_fine_T
    assert 0.0 < truth.uncertainty_radius_rel < 1e-3
    assert truth.t.shape == truth.T_heater.shape == truth.curvature.shape
    assert truth.time_s > 0.0


def test_explicit_times_are_used(short_constant: Scene) -> None:
    times = np.array([0.0, 2.5, 7.0])
    truth = reference_truth(short_constant, times, refinements=(1, 2))
    np.testing.assert_array_equal(truth.t, times)
    assert truth.T_heater.shape == (3,)


def test_bad_input_raises(short_constant: Scene) -> None:
    for bad in ((2, 2), (3, 1), (0, 2), (1, 2, 4), (1.5, 3)):
        with pytest.raises(ValueError, match="refinements"):
            reference_truth(short_constant, refinements=bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="ratio"):
        richardson(np.zeros(2), np.zeros(2), 1.0)
    with pytest.raises(ValueError, match="order"):
        richardson(np.zeros(2), np.zeros(2), 2.0, order=0.0)
    with pytest.raises(ValueError, match="shape"):
        richardson(np.zeros(2), np.zeros(3), 2.0)
