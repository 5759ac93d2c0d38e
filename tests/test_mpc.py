"""MPC on the duty-cycle OCP: protocol, warm starts, fallback, band tracking on the CASES."""

from __future__ import annotations

import numpy as np
import pytest

import plant
from controllers import band_check
from controllers.actuators import Heater
from controllers.mpc import MPCController, MPCSettings, design_mpc, orbit_extremes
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


def test_learning_targets_come_from_the_nominal_orbit(mpc) -> None:
    # the hold (cold-edge proxy) covers most of the period; peak above hold; slopes positive
    model = mpc.estimator.model
    y, hold = orbit_extremes(model, np.asarray(mpc.gait.duty), Heater(mpc.heater.power_max), 0.5)
    assert hold.size == len(mpc.gait.duty) and 0.3 < hold.mean() < 0.9
    assert y[0] > y[1] and mpc.y_ref[0] == pytest.approx(y[0])
    assert abs(mpc.y_ref[1] - y[1]) < 0.5  # cold aim moves the hold target by a fraction of 1 K
    assert np.all(mpc.kappa_per_K > 0)


def test_nominal_learning_stays_small(scene, mpc) -> None:
    # on the design strip the learned offsets stay a small fraction of the curvature span
    run_case(scene, mpc, {}, {}, cycles=2, startup_cycles=2)
    assert len(mpc.history) == len(mpc.cycle_starts) - 1 >= 3
    span = np.ptp(mpc.gait.kappa_ocp)
    assert np.all(np.abs(mpc.offsets) < 0.05 * span)
    last = mpc.history[-1]
    assert abs(last["peak"] - last["peak_ref"]) < 0.5
    assert abs(last["hold"] - last["hold_ref"]) < 0.2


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
    # ±2 % band, each cycle within 5 % of both edges: the acceptance criterion
    check = band_check(summary, BAND, slack=0.02, reach=0.05)
    return check.within, check.reaches


# Measured (10 cycles after 3 start-up, seed 0 for noise), with the cycle-to-cycle learning on the
# measured peak and cold-hold heater temperatures: ambient 20/30 C and P_max x0.9 now pass
# (4.24-27.11, 4.19-27.49, 4.30-27.42 mm).  Still failing: under h mismatch the heater temperature
# is a biased proxy of the cold-edge curvature (same hold temperature, other radius), and with
# 0.3 K noise the MPC's intra-cycle reaction jitters the cold hold (0 of seeds 0-5 pass).
KNOWN_GAPS = {
    "h x0.75": "max radius 28.61 mm > 27.95 mm (cold hold on target, radius too large)",
    "h x1.25": "a cycle's min radius 4.425 mm > 4.41 mm (range 4.343-27.36 mm)",
    "noise 0.3 K": "cold extreme 28.38-29.06 mm > 27.95 mm (intra-cycle jitter)",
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
