"""The optimiser answers everywhere: a gait or an infeasibility with its reason, never a crash.

Property-based over the validity domain of gait-default's default uncertainty set (docs/scenes.md)
and beyond it in the heater capability (down to 0.05 W, where the strip stays flat).  A success is
re-checked independently on the harness's 24-mode truth plant.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

import plant
from controllers import (
    GaitSpec,
    Infeasible,
    ModalModel,
    OpenLoopGait,
    design_pulsed_gait,
    simulate_closed_loop,
)
from controllers.duty_cycle import DutyCycleResult, optimal_periodic_gait
from experiments.optimize import DutyPlayback

BASE = plant.load_scene("gait-default")
assert BASE.uncertainty is not None
BOUNDS = BASE.uncertainty.bounds
PLANT_KEYS = ("h_top", "h_bottom", "ambient", "layers.1.diffusivity", "layers.1.shrink_shift")
# the hardest corner the issue reports (it stopped with "Residuals are not finite")
HARD_CORNER = {
    "ambient": 15.0,
    "h_top": 15.6,
    "h_bottom": 15.6,
    "layers.1.shrink_shift": 2.0,
    "layers.1.diffusivity": 1.848e-6,
}


def _point() -> st.SearchStrategy[dict[str, float]]:
    return st.fixed_dictionaries(
        {k: st.floats(*BOUNDS[k], allow_nan=False, allow_infinity=False) for k in PLANT_KEYS}
    )


def _well_ordered(band: tuple[float, float] | None) -> None:
    assert band is not None
    low, high = band
    assert not (math.isnan(low) or math.isnan(high)), band
    assert 0.0 < low <= high, band


def _check_success_on_the_truth_plant(
    scene: plant.Scene, gait: DutyCycleResult, power_max: float
) -> None:
    band = BASE.control.band_mm if BASE.control else None
    assert band is not None and gait.check is not None
    chk = gait.check
    assert band[0] * (1 - 1e-9) <= chk.min_radius_mm <= band[0] * 1.02
    assert band[1] * 0.98 <= chk.max_radius_mm <= band[1] * (1 + 1e-9)
    assert chk.peak_T_C <= gait.temperature_limit
    spec = GaitSpec.from_scene(scene, power_max=power_max)
    res = simulate_closed_loop(
        scene, DutyPlayback(gait.duty, gait.slot_s), cycles=8, startup_cycles=4, spec=spec
    )
    s = res.summary
    assert s["min_radius_mm"] >= band[0] * (1 - 2e-3)
    assert s["max_radius_mm"] <= band[1] * (1 + 2e-3)
    assert all(r <= band[0] * 1.025 for r in s["cycle_min_radius_mm"])
    assert all(r >= band[1] * 0.975 for r in s["cycle_max_radius_mm"])


def _check_pulsed_schedule(scene: plant.Scene, power_max: float) -> None:
    """The paper-style pulsed schedule ``lcegait optimize`` reports beside the gait."""
    model = ModalModel(plant.Plant.build(scene, n_modes=12, quadrature_points=8))
    try:
        gait = design_pulsed_gait(model, spec=GaitSpec.from_scene(scene, power_max=power_max))
    except Infeasible as exc:
        assert exc.reason
        _well_ordered(exc.reachable_band_mm)
    else:
        assert math.isfinite(gait.min_radius_mm) and math.isfinite(gait.max_radius_mm)


@settings(
    max_examples=6,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(point=_point(), power_max=st.floats(0.05, BOUNDS["power_max"][1]))
@example(point=HARD_CORNER, power_max=0.36)
@example(point={k: BASE.uncertainty.nominal()[k] for k in PLANT_KEYS}, power_max=0.05)
@example(point={k: BASE.uncertainty.nominal()[k] for k in PLANT_KEYS}, power_max=0.1)
def test_optimal_gait_answers_on_the_domain(point: dict[str, float], power_max: float) -> None:
    scene = plant.override(BASE, point)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # no NaN/inf arithmetic on the way
        gait = optimal_periodic_gait(scene, power_max=power_max)
        _check_pulsed_schedule(scene, power_max)
    assert all(math.isfinite(d) and 0.0 <= d <= 1.0 for d in gait.duty)
    if gait.success:
        assert gait.binding is None
        _check_success_on_the_truth_plant(scene, gait, power_max)
    else:
        assert gait.binding and gait.reason
        _well_ordered(gait.reachable_band_mm)
    out: dict[str, Any] = plant.jsonable(gait.as_dict())
    assert out["success"] is gait.success


def test_the_hard_corner_reaches_the_band() -> None:
    """The issue's numbers: 4.217 mm at ambient 15 °C, h ×1.3, 0.36 W, shift +2 K, α ×1.2."""
    gait = optimal_periodic_gait(plant.override(BASE, HARD_CORNER), power_max=0.36)
    assert gait.success, gait.reason
    assert gait.check is not None
    assert gait.check.min_radius_mm == pytest.approx(4.217, abs=2e-3)


def test_a_flat_strip_is_an_infeasibility_not_a_crash() -> None:
    """At 0.05 W the steady LCE stays below the shrink onset: no curvature at all."""
    gait = optimal_periodic_gait(BASE, power_max=0.05)
    assert not gait.success and gait.binding == "reach_small"
    assert "stays flat" in gait.reason
    assert gait.reachable_band_mm == (math.inf, math.inf)
    model = ModalModel(plant.Plant.build(BASE, n_modes=12, quadrature_points=8))
    with pytest.raises(Infeasible, match="stays flat") as info:
        design_pulsed_gait(model, power_max=0.05)
    assert info.value.reachable_band_mm == (math.inf, math.inf)


@pytest.mark.parametrize("period", [40.0, 80.0, 200.0])
def test_pulsed_gait_at_long_periods_spans_the_band_on_the_truth_plant(period: float) -> None:
    """The pulsed schedule at 40-200 s periods, re-run on the 24-mode truth.

    The solver's usual start leaves the strip cooling flat at long periods (it raised "cooling
    is too slow" from 40 s on).
    """
    model = ModalModel(plant.Plant.build(BASE, n_modes=12, quadrature_points=8))
    gait = design_pulsed_gait(model, period=period)
    assert gait.period == period
    spec = GaitSpec.from_scene(BASE, period=period)
    res = simulate_closed_loop(
        BASE, OpenLoopGait(gait, spec.power_max), cycles=4, startup_cycles=2, spec=spec
    )
    band = spec.require_band()
    assert res.summary["min_radius_mm"] == pytest.approx(band[0], rel=2e-3)
    assert res.summary["max_radius_mm"] == pytest.approx(band[1], rel=2e-3)
