"""Benchmark of the duty-cycle OCP, the periodic-gait design and the MPC step (side by side).

``python -m experiments.bench_control [--json] [--no-long] [--best-of K]`` measures, in one run, on
``gait-default``:

* the MPC in closed loop (nominal strip, 1 start-up + 4 cycles, 250 steps) with the default
  solver (condensed Gauss–Newton SQP on qpOASES, IPOPT as its fallback) and with IPOPT alone
  (``SolverSettings(method="ipopt")``, the solver before): step time median / 95th percentile
  (the whole controller step: filter, learning, solve), failed steps, IPOPT fallbacks, solver
  iterations per step (the SQP's QPs);
* the same recorded horizon problems (every one the SQP run solved) replayed side by side: the
  SQP, IPOPT with the MPC's options (tol 1e-6, warm-started from the recorded guess) and do-mpc
  (``lcegait[bench]``; ``null`` when it is not installed) on the same OCP built from
  :class:`~controllers.ocp.OCPModel` (same exact slot map, cost and soft constraints with one
  slack per constraint over the horizon; do-mpc keeps a slack per sample row, the optimum is
  the same while no constraint is violated) with the project's IPOPT options; each plan's
  largest duty difference to a tightly converged IPOPT solve (tol 1e-10) of the same problem;
* the optimal periodic gait (period search, small-edge placement and exact checks included);
* a 3-period OCP from ambient (150 slots) with both solvers;
* with the long runs (default): 100 MPC cycles of the closed loop (the acceptance asks < 15 s),
  with their step-time median / 95th percentile, failed steps and IPOPT fallbacks.

Without ``--json`` the same numbers are printed as indented JSON with the section names.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from typing import Any

import numpy as np

import plant
from controllers import GaitSpec
from controllers.duty_cycle import optimal_periodic_gait
from controllers.mpc import MPCController, MPCSettings, design_mpc
from controllers.ocp import DutyOCP, OCPModel, OCPSolution, SolverSettings
from experiments.gait_regulation import CASES, run_case

__all__ = ["bench_design", "bench_mpc", "bench_ocp", "main", "replay"]

Problem = tuple[np.ndarray, np.ndarray]


def bench_ocp(scene_name: str = "gait-default", periods: int = 3) -> dict[str, Any]:
    """Solve time [s] of the ``periods``-period OCP from ambient, SQP and IPOPT side by side."""
    scene = plant.load_scene(scene_name)
    spec = GaitSpec.from_scene(scene)
    slot, p_max = spec.slot, spec.power_max
    n_per = round(spec.period / slot)
    N = periods * n_per
    out: dict[str, Any] = {"horizon_slots": N}
    for method in ("gauss-newton", "ipopt"):
        settings = SolverSettings(method=method)
        om = OCPModel.from_plant(settings.reduced_plant(scene))
        ocp = DutyOCP(
            om, N, slot, periodic=False, n_small=periods, n_large=periods, settings=settings,
            power_scale=p_max, continuous=spec.pwm_period == 0.0,
        )  # fmt: skip
        lo, hi = spec.require_band()
        mask = (np.arange(2 * N) >= 2 * n_per).astype(float)
        # small edge about 40 % into each period, large edge at each period end
        small = [2 * (p * n_per + int(0.4 * n_per)) for p in range(periods)]
        large = [2 * (p + 1) * n_per - 1 for p in range(periods)]
        params = ocp.parameters(
            p_max=p_max, kappa_band=(1e3 / hi, 1e3 / lo), t_limit=spec.temperature_limit - 0.2,
            mask=mask, small_rows=small, small_targets=[1e3 / (lo * 1.004)] * periods,
            large_rows=large, large_targets=[1e3 / (hi * 0.996)] * periods,
        )  # fmt: skip
        guess = ocp.initial_guess(np.full(N, 0.4), np.zeros(ocp.om.n), p_max)
        t0 = time.perf_counter()
        cold = ocp.solve(params, guess)
        wall = time.perf_counter() - t0
        out[method] = {
            "cold_wall_s": wall,
            "cold_solve_s": cold.solve_time_s,
            "success": cold.success,
            "solver": cold.stats.get("solver"),
            "iterations": cold.iterations,
            "objective": cold.objective,
            "max_slack": max(cold.slacks.values()),
        }
    return out


def bench_design(scene_name: str = "gait-default", method: str | None = None) -> dict[str, Any]:
    """Wall time [s] of :func:`optimal_periodic_gait` (all solves and checks).

    ``method`` forces the OCP solver (``"ipopt"``: the gait's solver before the SQP);
    default: the gait's own default.
    """
    scene = plant.load_scene(scene_name)
    settings = SolverSettings(method=method) if method else None
    t0 = time.perf_counter()
    res = optimal_periodic_gait(scene, settings=settings)
    return {
        "wall_s": time.perf_counter() - t0,
        "solve_s": res.solve_time_s,
        "solves": res.solves,
        "success": res.success,
        "energy_per_cycle_J": res.check.energy_per_cycle_J if res.check else None,
    }


def _recording(ctl: MPCController) -> tuple[list[Problem], list[int]]:
    """Record every horizon problem (parameters, primal guess) the controller solves.

    Also the iterations of each solve (QPs for the SQP, including any IPOPT fallback's).
    """
    problems: list[Problem] = []
    iterations: list[int] = []
    ocp = ctl.ocp
    solve = ocp.solve

    def recorded(
        params: np.ndarray, guess: np.ndarray | None = None, warm: OCPSolution | None = None
    ) -> OCPSolution:
        start = guess if guess is not None else (warm.w if warm is not None else None)
        if start is not None:
            problems.append((params.copy(), np.asarray(start, dtype=float).copy()))
        sol = solve(params, guess, warm)
        iterations.append(sol.iterations)
        return sol

    ocp.solve = recorded  # type: ignore[method-assign]
    return problems, iterations


def _mpc_settings(method: str) -> MPCSettings:
    """The default MPC settings with the OCP solver ``method``."""
    base = MPCSettings()
    return dataclasses.replace(base, solver=dataclasses.replace(base.solver, method=method))


def bench_mpc(
    scene_name: str = "gait-default", cycles: int = 4
) -> tuple[dict[str, Any], MPCController, list[Problem]]:
    """Closed-loop MPC step time [s] with each solver, and the SQP run's recorded problems."""
    scene = plant.load_scene(scene_name)
    overrides, sensor = CASES["nominal"]
    out: dict[str, Any] = {}
    recorded: list[Problem] = []
    ctl_sqp: MPCController | None = None
    for method in ("gauss-newton", "ipopt"):
        ctl = design_mpc(scene, settings=_mpc_settings(method))
        problems, iterations = _recording(ctl)
        t0 = time.perf_counter()
        res = run_case(scene, ctl, overrides, sensor, cycles=cycles, startup_cycles=1)
        wall = time.perf_counter() - t0
        info = ctl.info
        out[method] = {
            "steps": info["steps"],
            "step_median_s": info["step_time_median_s"],
            "step_p95_s": info["step_time_p95_s"],
            "step_max_s": info["step_time_max_s"],
            "failed_steps": int(info["failures"]),
            "ipopt_fallbacks": int(info["ipopt_fallbacks"]),
            "iterations_mean": float(np.mean(iterations)) if iterations else None,
            "run_wall_s": wall,
            "min_radius_mm": res.summary["min_radius_mm"],
            "max_radius_mm": res.summary["max_radius_mm"],
            "energy_per_mm_J": res.summary["energy_per_mm_J"],
        }
        if method == "gauss-newton":
            recorded, ctl_sqp = problems, ctl
    assert ctl_sqp is not None
    return out, ctl_sqp, recorded


def _dompc_solver(ocp: DutyOCP, w_track: float, w_energy: float) -> Any:
    """A do-mpc MPC of the same horizon OCP, and a function that solves one recorded problem.

    Returns ``None`` when do-mpc is not installed.  The model is ``OCPModel``'s exact slot map
    (discrete, states scaled like the project's), the stage cost the project's tracking and
    energy terms, the input-move penalty its ``move_weight`` (do-mpc's ``rterm``, from the
    previous duty), and the band, peak-reach and temperature rows soft constraints with one
    slack over the horizon (do-mpc counts the slack cost once per stage: penalty / N).
    """
    try:
        import do_mpc
    except ImportError:
        return None
    import casadi as ca

    from controllers.ocp import slot_samples
    from controllers.ocp_model import curvature_expression

    om, H, st = ocp.om, ocp.n_slots, ocp.settings
    model = do_mpc.model.Model("discrete", "SX")
    x = model.set_variable("_x", "x", shape=(om.n, 1))
    d = model.set_variable("_u", "d")
    names = ("p_max", "offset", "ref_hot", "ref_end", "mask_hot", "mask_end", "kappa_lo",
             "kappa_hi", "reach_hot", "reach_end", "t_limit", "ks")  # fmt: skip
    tv = {k: model.set_variable("_tvp", k) for k in names}
    eq = ca.DM(om.gain / om.rates) * tv["p_max"]
    (x_hot, f_hot), (x_end, f_end), x_next = slot_samples(
        x, d, eq, ca.DM(om.rates), ocp.slot, ca.exp, continuous=ocp.continuous
    )
    amb = om.ambient + tv["offset"]

    def kappa(xx: Any, frac: Any) -> Any:
        temps = ca.DM(om.c_nodes) @ xx + ca.DM(om.d_nodes) * (frac * tv["p_max"]) + amb
        return curvature_expression(om, temps, st.smoothing_K, ca.sqrt)

    k_hot, k_end = kappa(x_hot, f_hot), kappa(x_end, f_end)
    xh, fh = (x_end, f_end) if ocp.continuous else (x_hot, f_hot)
    t_heat = ca.DM(om.c_heater).T @ xh + om.d_heater * (fh * tv["p_max"]) + amb
    model.set_rhs("x", x_next)
    ks = tv["ks"]
    track = ((k_hot - tv["ref_hot"]) ** 2 + (k_end - tv["ref_end"]) ** 2) / ks**2 / (2 * H)
    model.set_expression("stage", w_track * track + w_energy * d / H)
    m_hot, m_end, lo, hi = tv["mask_hot"], tv["mask_end"], tv["kappa_lo"], tv["kappa_hi"]
    rows = {
        "band_small": ca.vertcat(m_hot * (k_hot - hi), m_end * (k_end - hi)),
        "band_large": ca.vertcat(m_hot * (lo - k_hot), m_end * (lo - k_end)),
        "reach": ca.vertcat(tv["reach_hot"] - k_hot, tv["reach_end"] - k_end),
    }  # fmt: skip
    rows = {name: expr / ks for name, expr in rows.items()}
    rows["T_max"] = (t_heat - tv["t_limit"]) / 10.0
    for name, expr in rows.items():
        model.set_expression(name, expr)
    model.setup()
    mpc = do_mpc.controller.MPC(model)
    opts = st.ipopt_options(False)
    mpc.settings.n_horizon = H
    mpc.settings.t_step = ocp.slot
    mpc.settings.nl_cons_single_slack = True
    mpc.settings.store_full_solution = False
    mpc.settings.nlpsol_opts = dict(opts)
    mpc.scaling["_x", "x"] = ocp.x_scale
    mpc.set_objective(lterm=model.aux["stage"], mterm=ca.SX(0.0))
    mpc.set_rterm(d=st.move_weight)
    mpc.bounds["lower", "_u", "d"] = 0.0
    mpc.bounds["upper", "_u", "d"] = 1.0
    pen = st.slack_weight / H
    for name in rows:
        mpc.set_nl_cons(name, model.aux[name], ub=0.0, soft_constraint=True, penalty_term_cons=pen)
    template = mpc.get_tvp_template()
    current: dict[str, np.ndarray] = {}
    mpc.set_tvp_fun(lambda _t: _fill(template, current, H))
    mpc.setup()

    def solve(params: np.ndarray) -> tuple[float, float]:
        """(first duty, make_step wall time [s]) of one recorded problem."""
        current.update(_tvp_values(ocp, params))
        mpc.x0 = ocp.par(params, "x0")
        mpc.u0 = ocp.par(params, "d_prev")
        if not current.get("_started"):
            mpc.set_initial_guess()
            current["_started"] = np.ones(1)
        t0 = time.perf_counter()
        u = mpc.make_step(np.asarray(ocp.par(params, "x0"), dtype=float).reshape(-1, 1))
        return float(np.ravel(u)[0]), time.perf_counter() - t0

    return solve


def _tvp_values(ocp: DutyOCP, params: np.ndarray) -> dict[str, np.ndarray]:
    """The do-mpc time-varying parameters (per stage) of one recorded parameter vector."""
    H, S = ocp.n_slots, 2 * ocp.n_slots
    ref, mask = ocp.par(params, "kappa_ref"), ocp.par(params, "mask")
    reach = np.full(S, -1e3 * float(ocp.par(params, "kappa_scale")[0]))
    e_small = ocp.par(params, "e_small").reshape(ocp.n_small, S)
    for row, target in zip(e_small, ocp.par(params, "target_small"), strict=True):
        if row.any():
            reach[int(np.argmax(row))] = target
    t_lim = float(ocp.par(params, "t_limit")[0])
    const = {
        k: np.full(H, float(ocp.par(params, k)[0]))
        for k in ("p_max", "offset", "kappa_lo", "kappa_hi")
    }
    return {
        **const,
        "ref_hot": ref[0::2], "ref_end": ref[1::2], "mask_hot": mask[0::2], "mask_end": mask[1::2],
        "reach_hot": reach[0::2], "reach_end": reach[1::2],
        "t_limit": np.full(H, t_lim if np.isfinite(t_lim) else 1e4),
        "ks": np.full(H, float(ocp.par(params, "kappa_scale")[0])),
    }  # fmt: skip


def _fill(template: Any, values: dict[str, np.ndarray], H: int) -> Any:
    """do-mpc's tvp template for the current problem (the last stage repeated)."""
    for k in range(H + 1):
        for name, v in values.items():
            if not name.startswith("_"):
                template["_tvp", k, name] = v[min(k, H - 1)]
    return template


def replay(
    ctl: MPCController, problems: list[Problem], every: int = 1, best_of: int = 1
) -> dict[str, Any]:
    """Replay recorded MPC problems: SQP, IPOPT (MPC options), do-mpc, tight IPOPT reference.

    The SQP and IPOPT solve each problem ``best_of`` times (the fastest counts: the machine's
    other load); do-mpc once (a repeat would start from its own solution of the same problem).
    """
    ocp = ctl.ocp
    st = ocp.settings
    build = {
        "sqp": dataclasses.replace(st, method="gauss-newton"),
        "ipopt": dataclasses.replace(st, method="ipopt"),
        "tight": dataclasses.replace(
            st, method="ipopt", tol=1e-10, acceptable_tol=1e-10, max_iter=3000
        ),
    }  # fmt: skip
    ocps = {
        k: DutyOCP(ocp.om, ocp.n_slots, ocp.slot, periodic=False, settings=s,
                   continuous=ocp.continuous)
        for k, s in build.items()
    }  # fmt: skip
    for o in ocps.values():
        o.x_scale = ocp.x_scale  # the very same scaling as the controller's OCP
    dompc = _dompc_solver(ocps["ipopt"], ctl.settings.w_track, ctl.settings.w_energy)
    times: dict[str, list[float]] = {"sqp": [], "ipopt": [], "dompc": []}
    errors: dict[str, list[float]] = {"sqp": [], "ipopt": [], "dompc": []}
    failed = {"sqp": 0, "ipopt": 0}
    for params, guess in problems[::every]:
        ref = ocps["tight"].solve(params, guess)
        for key in ("sqp", "ipopt"):
            runs = [ocps[key].solve(params, guess) for _ in range(max(1, best_of))]
            sol = runs[0]
            times[key].append(min(r.solve_time_s for r in runs))
            failed[key] += int(not sol.success or sol.stats.get("fallback") is not None)
            errors[key].append(float(np.max(np.abs(sol.duty - ref.duty))))
        if dompc is not None:
            first, wall = dompc(params)
            times["dompc"].append(wall)
            errors["dompc"].append(abs(first - float(ref.duty[0])))
    stats: dict[str, Any] = {"problems": len(problems[::every]), "best_of": best_of}
    for key in times:
        arr = np.asarray(times[key])
        stats[f"{key}_solve_median_s"] = float(np.median(arr)) if arr.size else None
        err = np.asarray(errors[key])
        stats[f"{key}_error_vs_tight_max"] = float(err.max()) if err.size else None
        stats[f"{key}_error_vs_tight_median"] = float(np.median(err)) if err.size else None
    stats["dompc_error_is_first_duty_only"] = True
    stats["sqp_not_converged"] = failed["sqp"]
    stats["ipopt_failed"] = failed["ipopt"]
    return stats


def long_run(scene_name: str = "gait-default", cycles: int = 100) -> tuple[float, dict[str, Any]]:
    """Wall time [s] of ``cycles`` closed-loop MPC cycles (3 of them start-up), and the MPC's info.

    The info: step-time statistics [s] over every step, failures and IPOPT fallbacks.
    """
    scene = plant.load_scene(scene_name)
    ctl = design_mpc(scene)
    t0 = time.perf_counter()
    run_case(scene, ctl, {}, {}, cycles=cycles - 3, startup_cycles=3)
    return time.perf_counter() - t0, ctl.info


def main(argv: list[str] | None = None) -> None:
    """Run the benchmarks; ``--json`` prints one flat object, ``--no-long`` skips 100 cycles.

    ``--best-of K``: the replayed SQP and IPOPT solves are timed as the fastest of K.
    """
    args = sys.argv[1:] if argv is None else argv
    closed, ctl, problems = bench_mpc()
    best_of = int(args[args.index("--best-of") + 1]) if "--best-of" in args else 1
    rep = replay(ctl, problems, best_of=best_of)
    design = bench_design()
    design_ipopt = bench_design(method="ipopt")
    ocp = bench_ocp()
    long_s, long_info = (None, {}) if "--no-long" in args else long_run()
    sqp, ipopt = closed["gauss-newton"], closed["ipopt"]
    flat = {
        "mpc_step_median_s": sqp["step_median_s"],
        "mpc_step_p95_s": sqp["step_p95_s"],
        "mpc_failed_steps": sqp["failed_steps"],
        "mpc_ipopt_fallbacks": sqp["ipopt_fallbacks"],
        "mpc_sqp_iterations_mean": sqp["iterations_mean"],
        "ipopt_mpc_step_median_s": ipopt["step_median_s"],
        "ipopt_mpc_step_p95_s": ipopt["step_p95_s"],
        "ipopt_mpc_failed_steps": ipopt["failed_steps"],
        "sqp_solve_median_s": rep["sqp_solve_median_s"],
        "ipopt_solve_median_s": rep["ipopt_solve_median_s"],
        "dompc_step_median_s": rep["dompc_solve_median_s"],
        "sqp_error_vs_tight_max": rep["sqp_error_vs_tight_max"],
        "ipopt_error_vs_tight_max": rep["ipopt_error_vs_tight_max"],
        "dompc_first_duty_error_vs_tight_max": rep["dompc_error_vs_tight_max"],
        "replayed_problems": rep["problems"],
        "replay_best_of": best_of,
        "gait_design_s": design["wall_s"],
        "gait_design_solves": design["solves"],
        "gait_design_energy_J": design["energy_per_cycle_J"],
        "ipopt_gait_design_s": design_ipopt["wall_s"],
        "ipopt_gait_design_energy_J": design_ipopt["energy_per_cycle_J"],
        "mpc_100_cycles_s": long_s,
        "mpc_100_cycles_step_median_s": long_info.get("step_time_median_s"),
        "mpc_100_cycles_step_p95_s": long_info.get("step_time_p95_s"),
        "mpc_100_cycles_failed_steps": long_info.get("failures"),
        "mpc_100_cycles_ipopt_fallbacks": long_info.get("ipopt_fallbacks"),
    }
    if "--json" in args:
        print(json.dumps(flat))
        return
    out = {"summary": flat, "mpc_closed_loop": closed, "replay": rep, "periodic_design": design,
           "ocp_3_periods": ocp}  # fmt: skip
    print(json.dumps(out, indent=2))


if __name__ == "__main__":  # pragma: no cover
    main()
