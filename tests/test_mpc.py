"""MPC on the duty-cycle OCP: protocol, warm starts, fallback, band tracking on the CASES."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import plant
from controllers import band_check
from controllers.actuators import Heater
from controllers.mpc import MPCController, MPCSettings, design_mpc
from controllers.ocp import SolverSettings
from controllers.orbit import hold_core, orbit_peak_and_hold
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
    model, design = mpc.estimator.model, mpc.design
    y, hold = orbit_peak_and_hold(
        model, np.asarray(mpc.gait.duty), Heater(mpc.heater.power_max), 0.5
    )
    assert hold.size == len(mpc.gait.duty) and 0.3 < hold.mean() < 0.9
    assert y[0] > y[1] and design.y_ref[0] == pytest.approx(y[0])
    assert abs(design.y_ref[1] - y[1]) < 0.5  # cold aim moves the hold target by a fraction of 1 K
    assert np.all(design.kappa_per_K > 0)
    # the level is measured on the hold's core, the shape learned on the hold and the cooling's end
    assert np.array_equal(design.hold_slots, hold)
    assert np.all(hold[design.core_slots]) and 10 < design.core_slots.sum() < hold.sum()
    lead = design.ilc_slots & ~hold
    assert lead.sum() == mpc.settings.ilc_lead
    assert not design.ilc_slots[design.learn_phase] and design.ilc_slots[design.learn_phase - 1]
    assert np.all(np.isfinite(design.hold_T[design.ilc_slots]))
    assert np.all(np.isnan(design.hold_T[~design.ilc_slots]))


def test_nominal_learning_stays_small(scene, mpc) -> None:
    # on the design strip the learned offsets and hold bias stay small
    run_case(scene, mpc, {}, {}, cycles=2, startup_cycles=2)
    assert len(mpc.state.history) == len(mpc.cycle_starts) - 1 >= 3
    span = np.ptp(mpc.gait.kappa_ocp)
    assert np.all(np.abs(mpc.state.offsets) < 0.05 * span)
    # [K]; measured 0.154 K with the exact horizon optimum (Gauss-Newton SQP, the default),
    # 0.056 K when IPOPT stopped at tol 1e-6 up to 0.024 in duty away from it
    assert np.all(mpc.state.ilc < 0.2)
    last = mpc.state.history[-1]
    assert abs(last["peak"] - last["peak_ref"]) < 0.5
    assert abs(last["hold"] - last["hold_ref"]) < 0.2


def test_mpc_goal_bugs_fixed(scene) -> None:
    # power_max 0 is an error naming it, not "missing"
    with pytest.raises(ValueError, match="power_max"):
        design_mpc(scene, power_max=0.0)
    # pwm_period = 0: continuous power in the OCP and in the segments the filter predicts
    ctl = design_mpc(scene, pwm_period=0.0, settings=MPCSettings(horizon=12))
    assert ctl.heater.pwm_period == 0.0 and ctl.ocp.continuous and ctl.sample_time == 0.5
    assert ctl.heater.segments(0.5, ctl.sample_time) == [(0.5, 0.2)]
    assert 0.0 <= ctl.step(0.0, 25.0) <= 1.0
    assert ctl.info["failures"] == 0
    # a continuous-power gait cannot be the reference of a PWM MPC
    assert ctl.gait.pwm_period == 0.0
    with pytest.raises(ValueError, match="pwm_period"):
        design_mpc(scene, ctl.gait)


def test_design_json_mpc_entry_is_infeasible_like_certify(scene) -> None:
    # lcegait design --controller mpc --json designs through mpc_metrics: an unreachable band
    # must be the registry's Infeasible (certify's exit 3), not design_mpc's ValueError
    from controllers import Infeasible, design_controller
    from experiments.optimize import mpc_metrics

    far = dataclasses.replace(
        scene, control=dataclasses.replace(scene.control, band_mm=(2.0, 27.4))
    )
    with pytest.raises(Infeasible, match="small-radius edge 2 mm") as via_registry:
        design_controller(far, "mpc")
    with pytest.raises(Infeasible, match="small-radius edge 2 mm") as via_design:
        mpc_metrics(far, cycles=1)
    assert via_design.value.reachable_band_mm == via_registry.value.reachable_band_mm


def test_hold_core_trims_the_cyclic_hold() -> None:
    hold = np.array([1, 1, 1, 0, 0, 0, 1, 1, 1, 1], dtype=bool)  # 6..9 and 0..2: one block
    core = hold_core(hold, (2, 1))
    assert np.flatnonzero(core).tolist() == [0, 1, 8, 9]
    # a trim that would leave fewer than three slots returns the hold whole
    assert np.array_equal(hold_core(hold, (6, 2)), hold)


def test_shape_learning_is_one_sided(mpc) -> None:
    # synthetic hold: level on target, one slot 0.5 K too cold and one 0.5 K too warm
    mpc.reset()
    slots = np.flatnonzero(mpc.design.core_slots)
    cold, warm = int(slots[3]), int(slots[-4])
    readings = np.where(mpc.design.ilc_slots, mpc.design.hold_T, np.nan)
    readings[cold] -= 0.5
    readings[warm] += 0.5
    mpc.state.readings = readings.copy()
    mpc.state.duties = np.full(readings.size, 0.3)
    mpc._learn_shape(1.0)
    assert mpc.state.ilc[cold] > 0.1  # the cold slot (and its neighbours, smoothed) is learned
    assert np.all(mpc.state.ilc >= 0.0) and mpc.state.ilc[warm] == 0.0
    assert np.all(mpc.state.ilc[~mpc.design.ilc_slots] == 0.0)
    # a reading after a heated slot (heating begun early) is not a hold reading
    mpc.reset()
    mpc.state.readings = np.where(mpc.design.ilc_slots, mpc.design.hold_T, np.nan)
    last = mpc.design.learn_phase - 1
    mpc.state.readings[last] -= 2.0
    mpc.state.duties = np.full(readings.size, 0.3)
    mpc.state.duties[last - 1] = 1.0
    mpc._learn_shape(1.0)
    assert np.all(mpc.state.ilc == 0.0)
    mpc.reset()


def test_peak_reach_row_is_imposed_inside_the_horizon(scene) -> None:
    # while the reference's peak lies within the horizon, its sample is a reach constraint
    ctl = design_mpc(scene, settings=MPCSettings(horizon=12))
    seen: list[dict] = []
    original = ctl.ocp.parameters

    def spy(**kwargs):
        seen.append(kwargs)
        return original(**kwargs)

    ctl.ocp.parameters = spy
    peak_slot = int(np.argmax(ctl.gait.kappa_ocp)) // 2
    assert peak_slot >= 14
    for k in range(peak_slot - 14, peak_slot - 8):
        ctl.step(0.5 * k, 25.0)
    rows = [kw.get("small_rows") for kw in seen]
    assert rows[:3] == [None, None, None]  # peak beyond the 12-slot (24-sample) horizon
    assert rows[3:] == [[22], [20], [18]]  # 2 * (peak_slot - k): its switch-off sample
    assert seen[-1]["small_targets"][0] == pytest.approx(seen[-1]["kappa_ref"][18])


def test_failed_solve_falls_back_to_the_shifted_plan(scene) -> None:
    # a solver that reports failure: the step must apply the previous plan shifted, and count it
    # (IPOPT alone, as before the Gauss-Newton SQP became the default)
    ipopt = SolverSettings(max_iter=60, tol=1e-6, acceptable_tol=1e-4, method="ipopt")
    ctl = design_mpc(scene, settings=MPCSettings(horizon=12, solver=ipopt))
    ctl.step(0.0, 25.0)
    plan = ctl.state.plan.copy()
    ctl.ocp._solvers = {flag: _failing(ctl.ocp._solver(flag)) for flag in (False, True)}
    duty = ctl.step(0.5, 25.0)
    assert ctl.info["failures"] == 1 and ctl.info["fallbacks"] == 1
    assert duty == pytest.approx(plan[1])


def _failing_sqp(gn):
    # the condensed SQP of the OCP, reporting failure after doing its work
    original = gn.solve

    def solve(params, z0, upper):
        res = original(params, z0, upper)
        res.success, res.status = False, "max_iter"
        return res

    gn.solve = solve


def test_failed_sqp_falls_back_to_ipopt_and_is_reported(scene) -> None:
    # the default solver is the Gauss-Newton SQP; when it fails, IPOPT solves the same step
    ctl = design_mpc(scene, settings=MPCSettings(horizon=12))
    assert ctl.ocp.settings.method == "gauss-newton"
    ctl.step(0.0, 25.0)
    assert ctl.info["ipopt_fallbacks"] == 0 and ctl.info["failures"] == 0
    _failing_sqp(ctl.ocp._gn)
    duty = ctl.step(0.5, 25.0)
    assert ctl.info["ipopt_fallbacks"] == 1 and ctl.info["failures"] == 0
    assert ctl.state.warm is not None and ctl.state.warm.stats["solver"] == "ipopt"
    assert ctl.state.warm.stats["fallback"] == "max_iter"
    assert duty == pytest.approx(ctl.state.plan[0])
    # both failing: the previous plan, shifted, is applied and counted as a failure
    plan = ctl.state.plan.copy()
    ctl.ocp._solvers = {flag: _failing(ctl.ocp._solver(flag)) for flag in (False, True)}
    duty = ctl.step(1.0, 25.0)
    assert ctl.info["ipopt_fallbacks"] == 2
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


# Measured (10 cycles after 3 start-up) with the low-gain filter, the learned hold level, the
# per-slot learned hold bias and the peak reach constraint, min-max radius [mm]: nominal
# 4.220-26.48, h x0.75 4.210-26.60, h x1.25 4.228-27.21, ambient 20 C 4.219-26.49, ambient 30 C
# 4.219-26.52, P_max x0.9 4.236-26.66; 0.3 K noise seeds 0-5 4.222-27.59, 4.191-27.21,
# 4.213-27.50, 4.186-27.59, 4.191-27.39, 4.196-27.60 (held-out seeds 6-15 pass as well, max
# 27.79 mm).  Band with slack: 4.116-27.95 mm; reach: every cycle <= 4.41 and >= 26.03 mm.
KNOWN_GAPS: dict[str, str] = {}

NOISE_SEEDS = {"noise 0.3 K seed 1": 1, "noise 0.3 K seed 2": 2}


def _case(case: str) -> tuple[dict, dict]:
    if case in NOISE_SEEDS:
        return {}, {"noise": 0.3, "seed": NOISE_SEEDS[case]}
    return CASES[case]


@pytest.mark.slow
@pytest.mark.parametrize("case", [*CASES, *NOISE_SEEDS])
def test_mpc_keeps_the_band(scene, mpc, case, request) -> None:
    if case in KNOWN_GAPS:
        request.applymarker(pytest.mark.xfail(strict=True, reason=KNOWN_GAPS[case]))
    overrides, sensor = _case(case)
    res = run_case(scene, mpc, overrides, sensor, cycles=10)
    within, reaches = _band_ok(res.summary)
    assert res.summary["cycles_evaluated"] >= 10
    assert res.summary["temperature_ok"]
    assert within, f"{res.summary['min_radius_mm']:.3f}-{res.summary['max_radius_mm']:.3f} mm"
    assert reaches
    assert np.isfinite(res.summary["energy_per_mm_J"])
    assert mpc.info["failures"] <= 2  # IPOPT failures fall back to the shifted plan
