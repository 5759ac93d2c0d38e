"""Benchmark of the CasADi duty-cycle OCP and the MPC step (not a timed unit test).

``python -m experiments.bench_control`` reports

* the solve time of a 3-period-horizon OCP (150 slots of 0.5 s, from ambient, band constraints
  after the first period, each period reaching both edges, T ≤ limit; energy objective; cold
  and warm start), with IPOPT's ``success`` flag;
* the full periodic-gait design time (edge-placement search and exact-model checks included);
* the MPC step time (warm-started, shifted) median and 95th percentile over a closed-loop run.
"""

from __future__ import annotations

import json
import time
from typing import Any

import numpy as np

import plant
from controllers import GaitSpec
from controllers.duty_cycle import optimal_periodic_gait
from controllers.mpc import design_mpc
from controllers.ocp import DutyOCP, OCPModel, SolverSettings
from experiments.gait_regulation import CASES, run_case

__all__ = ["bench_mpc", "bench_ocp", "main"]


def bench_ocp(scene_name: str = "gait-default", periods: int = 3) -> dict[str, Any]:
    """Solve time [s] of the ``periods``-period OCP from ambient (cold and warm start)."""
    scene = plant.load_scene(scene_name)
    spec = GaitSpec.from_scene(scene)
    settings = SolverSettings()
    slot, p_max = spec.slot, spec.power_max
    n_per = round(spec.period / slot)
    N = periods * n_per
    om = OCPModel.from_plant(settings.reduced_plant(scene))
    t0 = time.perf_counter()
    ocp = DutyOCP(
        om, N, slot, periodic=False, n_small=periods, n_large=periods, settings=settings,
        power_scale=p_max, continuous=spec.pwm_period == 0.0,
    )  # fmt: skip
    build = time.perf_counter() - t0
    lo, hi = spec.require_band()
    mask = (np.arange(2 * N) >= 2 * n_per).astype(float)
    # small edge about 40 % into each period, large edge at each period end
    small = [2 * (p * n_per + int(0.4 * n_per)) for p in range(periods)]
    large = [2 * (p + 1) * n_per - 1 for p in range(periods)]
    params = ocp.parameters(
        p_max=p_max,
        kappa_band=(1e3 / hi, 1e3 / lo),
        t_limit=spec.temperature_limit - 0.2,
        mask=mask,
        small_rows=small,
        small_targets=[1e3 / (lo * 1.004)] * periods,
        large_rows=large,
        large_targets=[1e3 / (hi * 0.996)] * periods,
    )
    guess = ocp.initial_guess(np.full(N, 0.4), np.zeros(ocp.om.n), p_max)
    cold = ocp.solve(params, guess)
    warm = ocp.solve(params, None, cold)
    return {
        "horizon_slots": N,
        "build_s": build,
        "cold_solve_s": cold.solve_time_s,
        "cold_success": cold.success,
        "cold_iterations": cold.iterations,
        "warm_solve_s": warm.solve_time_s,
        "warm_success": warm.success,
        "max_slack": max(cold.slacks.values()),
    }


def bench_design(scene_name: str = "gait-default") -> dict[str, Any]:
    """Wall time [s] of :func:`optimal_periodic_gait` (all solves and checks)."""
    t0 = time.perf_counter()
    res = optimal_periodic_gait(scene_name)
    return {
        "wall_s": time.perf_counter() - t0,
        "ipopt_total_s": res.solve_time_s,
        "solves": res.solves,
        "success": res.success,
    }


def bench_mpc(scene_name: str = "gait-default", cycles: int = 4) -> dict[str, Any]:
    """MPC step time [s] (median, 95th percentile) over a nominal closed-loop run."""
    scene = plant.load_scene(scene_name)
    ctl = design_mpc(scene)
    overrides, sensor = CASES["nominal"]
    run_case(scene, ctl, overrides, sensor, cycles=cycles, startup_cycles=1)
    times = np.asarray(ctl.step_times_s)
    return {
        "steps": int(times.size),
        "median_s": float(np.median(times)),
        "p95_s": float(np.percentile(times, 95)),
        "max_s": float(np.max(times)),
        "failures": int(ctl.info["failures"]),
    }


def main() -> None:
    """Run all benchmarks and print one JSON object."""
    out = {"ocp_3_periods": bench_ocp(), "periodic_design": bench_design(), "mpc": bench_mpc()}
    print(json.dumps(out, indent=2))


if __name__ == "__main__":  # pragma: no cover
    main()
