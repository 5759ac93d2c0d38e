"""Benchmark: ``plant.simulate`` against a bare recursion floor and a method-of-lines BDF solve.

Run ``python -m experiments.bench_simulate [--json] [--scene NAME] [--repeats N]``.  On one
scene (default ``paper-calibrated-pulsed``, 75 s) at 1 ms, 0.1 s and 1 s output spacing it
times, side by side in one run (best of ``repeats``):

* ``plant.simulate`` (automatic fidelity, the choice included; the fidelity cache warm, as in
  any repeated use: the first, cold call is reported as ``simulate_cold_s``), and its two parts:
  the choice (:func:`plant.choose_fidelity`) and the chosen model's run (``simulate_choice``);
* the *floor*: a bare ``scipy.signal.lfilter`` recursion of the same retained modes that produces
  only T_heater, on the same grid;
* at the chosen plant's own node temperatures (the run's, captured once), its curvature map
  (``curvature_map_s``: block-affine for long inputs) beside the per-sample evaluation it
  replaced (``curvature_map_per_sample_s``: np.interp at every sample), and their largest
  difference relative to max(|κ|, 1 1/m);
* a method-of-lines BDF solve (:func:`plant.reference_simulate` with ``method="BDF"``, 50 cells
  per layer, its tolerance-driven integrator tolerances: ``scipy.integrate.solve_ivp``), giving
  the same outputs (T_heater, T_max, curvature); their largest differences from ``simulate``
  are reported beside the scene's tolerance.

``plant.simulate`` and the floor are timed interleaved: each of ``repeats`` rounds times the best
of ``INNER`` calls of each, the order alternating between rounds, so that a slow spell of the
machine hits both alike.  Each case reports the ratio of every round
(``simulate_over_floor_repeats``), their median (``simulate_over_floor_median``) and the ratio of
the best times over all rounds (``simulate_over_floor``, ``simulate_s`` / ``floor_s``).

``--json`` prints one object: ``scene``, ``tolerance``, ``cases`` (one per spacing) and
``acceptance`` (``bdf_over_simulate_1s`` — issue target ≥ 100 — and ``simulate_over_floor_1ms``,
the median of the rounds' ratios — target ≤ 2 —, beside ``simulate_over_floor_1ms_best``, the
ratio of the best times).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.signal import lfilter

import plant
from experiments.timing import best_time, progress
from plant.curvature import CURVATURE_FLOOR
from plant.drive import simulation_segments

SPACINGS = (1e-3, 0.1, 1.0)
BDF_CELLS = 50
INNER = 5  # calls of each per interleaved round (its best is the round's time)


def floor_function(
    sc: plant.Scene, t: NDArray[np.float64], n_modes: int
) -> Callable[[], NDArray[np.float64]]:
    """An lfilter recursion of ``n_modes`` modes giving T_heater on grid ``t`` [s] (the floor)."""
    p = plant.Plant.build(sc, n_modes=n_modes)
    mu, g, c = p.basis.rates, p.input_gains, p.output_matrix[0]
    dt = float(t[1] - t[0])
    starts, levels = plant.schedule_segments(sc.heater.schedule, float(t[-1]))
    u = levels[np.searchsorted(starts, t, side="right") - 1]

    def floor() -> NDArray[np.float64]:
        a = np.exp(-mu * dt)
        bb = g * (1 - a) / mu
        y = np.zeros(t.size)
        for i in range(n_modes):
            y += c[i] * lfilter([0.0, bb[i]], [1.0, -a[i]], u)
        return y

    return floor


def interleaved(
    first: Callable[[], Any], second: Callable[[], Any], repeats: int, inner: int = INNER
) -> tuple[list[float], list[float]]:
    """Per round, the best time [s] of ``inner`` calls of each function, alternating the order.

    Returns the rounds' times of ``first`` and of ``second`` (``repeats`` each).
    """
    times: dict[int, list[float]] = {0: [], 1: []}
    fns = (first, second)
    for round_ in range(max(1, repeats)):
        for which in (0, 1) if round_ % 2 == 0 else (1, 0):
            times[which].append(best_time(fns[which], inner)[0])
    return times[0], times[1]


class _Capture:
    """A curvature map that records its inputs (everything else is the wrapped map's)."""

    def __init__(self, cmap: plant.CurvatureMap) -> None:
        self.cmap = cmap
        self.inputs: list[NDArray[np.float64]] = []

    def __getattr__(self, name: str) -> Any:
        return getattr(self.cmap, name)

    def __call__(self, temps: NDArray[np.float64]) -> NDArray[np.float64]:
        self.inputs.append(temps)
        return self.cmap(temps)


def map_timing(
    choice: plant.FidelityChoice, t: NDArray[np.float64], repeats: int
) -> dict[str, float]:
    """The chosen plant's curvature map on the run's node temperatures, both evaluations."""
    cmap = choice.plant.curvature
    capture = _Capture(cmap)
    spy = dataclasses.replace(choice.plant, curvature=capture)  # type: ignore[arg-type]
    spy.run(simulation_segments(choice.plant.scene, t), t)
    temps = capture.inputs[0]  # (samples, nodes), the transpose of (nodes, samples) rows
    rows = np.moveaxis(temps, -1, 0)

    def per_sample() -> NDArray[np.float64]:
        return plant.curvature_from_resultants(*cmap._strain_resultants(rows), cmap.section)

    t_map, kappa = best_time(lambda: cmap(temps), repeats)
    t_ref, ref = best_time(per_sample, repeats)
    scale = np.maximum(np.abs(ref), CURVATURE_FLOOR)
    return {
        "curvature_map_s": t_map,
        "curvature_map_per_sample_s": t_ref,
        "curvature_map_max_rel_diff": float(np.max(np.abs(kappa - ref) / scale)),
    }


def _radius_diff(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    """Max |R_a − R_b| / R_b over samples with |κ_b| ≥ 1 1/m [-]."""
    sel = np.abs(b) >= CURVATURE_FLOOR
    if not np.any(sel):
        return 0.0
    return float(np.max(np.abs(np.abs(b[sel]) / np.abs(a[sel]) - 1.0)))


def case(sc: plant.Scene, dt: float, repeats: int) -> dict[str, Any]:
    """The timings and differences of one output spacing ``dt`` [s]."""
    duration = sc.simulation.duration
    t = np.linspace(0.0, duration, round(duration / dt) + 1)
    plant.clear_fidelity_cache()
    cold, r = best_time(lambda: plant.simulate(sc, times=t), 1)
    n = int(r.info["n_modes"])
    # simulate (warm) and the floor side by side: rounds alternate them (module docstring)
    sims, floors = interleaved(
        lambda: plant.simulate(sc, times=t), floor_function(sc, t, n), repeats
    )
    ratios = [a / b for a, b in zip(sims, floors, strict=True)]
    warm, floor = min(sims), min(floors)
    choice = plant.choose_fidelity(sc, t)
    t_choice = best_time(lambda: plant.choose_fidelity(sc, t), repeats)[0]
    t_run = best_time(lambda: plant.simulate_choice(choice, t), repeats)[0]
    maps = map_timing(choice, t, repeats)
    progress("bench_simulate", f"dt = {dt:g} s: BDF method of lines, {BDF_CELLS} cells per layer")
    t_bdf, bdf = best_time(
        lambda: plant.reference_simulate(sc, cells=BDF_CELLS, method="BDF", times=t),
        max(1, repeats // 3),
    )
    return {
        "dt_s": dt,
        "samples": int(t.size),
        "n_modes": n,
        "quadrature_points": int(r.info["quadrature_points"]),
        "simulate_s": warm,
        "simulate_cold_s": cold,
        "choice_s": t_choice,
        "run_s": t_run,
        "floor_s": floor,
        "bdf_s": t_bdf,
        "simulate_over_floor": warm / floor,
        "simulate_over_floor_median": float(np.median(ratios)),
        "simulate_over_floor_repeats": ratios,
        "floor_repeats_s": floors,
        "simulate_repeats_s": sims,
        "run_over_floor": t_run / floor,
        "bdf_over_simulate": t_bdf / warm,
        "bdf_nodes": int(bdf.info["nodes"]),
        "bdf_rtol": float(bdf.info["rtol"]),
        "bdf_atol_K": float(bdf.info["atol"]),
        "max_dT_heater_vs_bdf_K": float(np.max(np.abs(r.T_heater - bdf.T_heater))),
        "max_dT_max_vs_bdf_K": float(np.max(np.abs(r.T_max - bdf.T_max))),
        "max_dR_rel_vs_bdf": _radius_diff(r.curvature, bdf.curvature),
        **maps,
    }


def run(scene: str = "paper-calibrated-pulsed", repeats: int = 7) -> dict[str, Any]:
    """Every spacing; the dict ``--json`` prints."""
    sc = plant.load_scene(scene)
    cases = []
    for dt in SPACINGS:
        progress("bench_simulate", f"{scene}: dt = {dt:g} s")
        cases.append(case(sc, dt, repeats))
    by_dt = {c["dt_s"]: c for c in cases}
    tol = sc.simulation.tolerance
    return {
        "scene": scene,
        "tolerance": {"temperature_K": tol.temperature, "radius_rel": tol.radius},
        "cases": cases,
        "acceptance": {
            "bdf_over_simulate_1s": by_dt[1.0]["bdf_over_simulate"],
            "simulate_over_floor_1ms": by_dt[1e-3]["simulate_over_floor_median"],
            "simulate_over_floor_1ms_best": by_dt[1e-3]["simulate_over_floor"],
            "simulate_over_floor_1ms_repeats": by_dt[1e-3]["simulate_over_floor_repeats"],
        },
    }


def main(argv: list[str] | None = None) -> None:
    """Print the measurement (one JSON object with ``--json``)."""
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--scene", default="paper-calibrated-pulsed")
    parser.add_argument(
        "--repeats", type=int, default=7,
        help="timing repeats (best is kept; interleaved rounds of simulate and the floor)",
    )  # fmt: skip
    args = parser.parse_args(argv)
    out = run(args.scene, args.repeats)
    if args.json:
        print(json.dumps(plant.jsonable(out), allow_nan=False))
        return
    for c in out["cases"]:
        print(
            f"{out['scene']} dt={c['dt_s']:g}s samples={c['samples']:6d} modes={c['n_modes']} "
            f"gauss={c['quadrature_points']}: simulate {c['simulate_s'] * 1e3:7.2f} ms "
            f"(cold {c['simulate_cold_s'] * 1e3:6.2f}; choice {c['choice_s'] * 1e3:5.2f}, "
            f"run {c['run_s'] * 1e3:6.2f})  floor {c['floor_s'] * 1e3:6.2f} ms  "
            f"ratio {c['simulate_over_floor']:5.2f} (median of rounds "
            f"{c['simulate_over_floor_median']:5.2f})  BDF ({c['bdf_nodes']} nodes) "
            f"{c['bdf_s'] * 1e3:7.1f} ms = {c['bdf_over_simulate']:6.1f}x simulate; "
            f"vs BDF {c['max_dT_heater_vs_bdf_K']:.1e} K, {c['max_dR_rel_vs_bdf']:.1e} rel; "
            f"map {c['curvature_map_s'] * 1e3:.2f} ms (per sample "
            f"{c['curvature_map_per_sample_s'] * 1e3:.2f} ms, "
            f"diff {c['curvature_map_max_rel_diff']:.0e})"
        )
    acc = out["acceptance"]
    print(
        f"acceptance: 1 s output BDF / simulate = {acc['bdf_over_simulate_1s']:.0f} "
        f"(target >= 100); 1 ms output simulate / floor = {acc['simulate_over_floor_1ms']:.2f} "
        f"(median of rounds; best times {acc['simulate_over_floor_1ms_best']:.2f}; target <= 2)"
    )


if __name__ == "__main__":
    main()
