"""MPC on the duty-cycle OCP: protocol, warm starts, fallback, band tracking on the CASES."""

from __future__ import annotations

import numpy as np
import pytest

import plant
from controllers.mpc import MPCController, MPCSettings, design_mpc
from experiments.gait_regulation import CASES, run_case

BAND = (4.2, 27.4)


@pytest.fixture(scope="module")
def scene() -> plant.Scene:
    return plant.load_scene("gait-default")


@pytest.fixture(scope="module")
def mpc(scene) -> MPCController:
    return design_mpc(scene)


def test_mpc_nominal_short_run(scene, mpc) -> None:
    res = run_case(scene, mpc, {}, {}, cycles=2, startup_cycles=2)
    s = res.summary
    assert mpc.info["failures"] == 0
    assert mpc.info["solves"] == res.duty.size
    assert s["temperature_ok"]
    assert s["min_radius_mm"] >= BAND[0] * 0.98 and s["max_radius_mm"] <= BAND[1] * 1.02
    assert all(r <= BAND[0] * 1.05 for r in s["cycle_min_radius_mm"])
    assert all(r >= BAND[1] * 0.95 for r in s["cycle_max_radius_mm"])


def test_failed_solve_falls_back_to_the_shifted_plan(scene) -> None:
    # a solver that reports failure: the step must apply the previous plan shifted, and count it
    ctl = design_mpc(scene, settings=MPCSettings(horizon=12))
    ctl.step(0.0, 25.0)
    plan = ctl._plan.copy()
    ctl.ocp._solvers = {flag: _failing(ctl.ocp._solver(flag)) for flag in (False, True)}
    duty = ctl.step(0.5, 25.0)
    assert ctl.info["failures"] == 1 and ctl.info["fallbacks"] == 1
    assert duty == pytest.approx(plan[1])


def _failing(solver):
    class Failing:
        def __call__(self, **kwargs):
            return solver(**kwargs)

        def stats(self):
            return {"success": False, "return_status": "Maximum_Iterations_Exceeded"}

    return Failing()


def _band_ok(summary: dict) -> tuple[bool, bool]:
    lo, hi = BAND
    within = summary["min_radius_mm"] >= lo * 0.98 and summary["max_radius_mm"] <= hi * 1.02
    reaches = all(r <= lo * 1.05 for r in summary["cycle_min_radius_mm"]) and all(
        r >= hi * 0.95 for r in summary["cycle_max_radius_mm"]
    )
    return within, reaches


# Measured (10 cycles after 3 start-up, see the closing note): the tracking MPC follows the
# nominal optimal gait's curvature through a Kalman filter whose offset state absorbs ambient;
# it has no integral action on the measured extremes, so under model mismatch the estimated
# curvature is biased and the cold edge drifts: h x0.75 max 24.6 mm (< 26.0), h x1.25 4.64-28.7 mm,
# ambient 20 C max 28.3 mm (> 27.95), ambient 30 C max 25.6 mm, P_max x0.9 4.58-28.1 mm.
KNOWN_GAPS = {
    "h x0.75": "cold edge not reached: max radius 24.6 mm < 26.03 mm",
    "h x1.25": "radius 4.64-28.69 mm: leaves the band +2 % and misses the small edge",
    "ambient 20 C": "max radius 28.3 mm > 27.95 mm",
    "ambient 30 C": "cold edge not reached: max radius 25.6 mm < 26.03 mm",
    "P_max x0.9": "radius 4.58-28.07 mm: misses the small edge, leaves the band",
    "noise 0.3 K": "cold extreme jitters 28.4-29.0 mm > 27.95 mm",
}


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES))
def test_mpc_keeps_the_band(scene, mpc, case, request) -> None:
    if case in KNOWN_GAPS:
        request.applymarker(pytest.mark.xfail(strict=True, reason=KNOWN_GAPS[case]))
    overrides, sensor = CASES[case]
    res = run_case(scene, mpc, overrides, sensor, cycles=10)
    within, reaches = _band_ok(res.summary)
    assert res.summary["cycles_evaluated"] >= 10
    assert res.summary["temperature_ok"]
    assert within, f"{res.summary['min_radius_mm']:.3f}-{res.summary['max_radius_mm']:.3f} mm"
    assert reaches
    assert np.isfinite(res.summary["energy_per_mm_J"])
