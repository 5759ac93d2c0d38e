"""Benchmark: :func:`plant.design_sweep` against a loop of the per-scene path, side by side.

Run ``python -m experiments.bench_design_sweep [--json] [--side N] [--loop N] [--million]
[--workers N]``.  The sweep is
the calibrated strip (2 layers) over LCE thickness × h (both faces) × heater power, ``side``³
scenes (default 10³ = 1000), each its own stack.  The loop is the per-scene path
(``Plant.build(override(base, changes))``, ``Plant.steady``, :func:`plant.response_time`) over
an evenly spaced subset of ``loop`` scenes (default 100), timed in the same run and scaled per
scene; it also gives the reference for the largest relative difference of the three columns.
The sweep itself uses no BLAS; run with ``OPENBLAS_NUM_THREADS=1`` for a strictly one-core loop.

``--million`` adds a 100³ = 1 000 000-scene sweep through a local Dask cluster of ``workers``
(default 2) single-threaded worker processes (:class:`plant.DaskExecutor`, cluster start-up not
timed): its scenes/s, and the largest relative difference of 50 evenly spaced scenes from the
per-scene path.
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numpy as np

import plant
from experiments.timing import best_time


def grid(side: int) -> dict[str, Any]:
    """The swept values: LCE thickness [m], h [W/(m² K)], heater power [W]."""
    return {
        "layers.1.thickness": np.linspace(2e-4, 8e-4, side),
        "h": np.linspace(6.0, 40.0, side),
        "power": np.linspace(0.1, 0.4, side),
    }


def per_scene(base: plant.Scene, changes: dict[str, float]) -> tuple[float, float, float]:
    """The per-scene path: steady T_heater [°C], steady radius [mm], response time [s]."""
    h = changes.get("h")
    over = {k: v for k, v in changes.items() if k != "h"}
    if h is not None:
        over.update(h_top=h, h_bottom=h)
    p = plant.Plant.build(plant.override(base, over))
    steady = p.steady()
    rt = plant.response_time(p)
    radius = float(plant.radius_mm(np.array([steady["curvature"]]))[0])
    return steady["T_heater"], radius, np.nan if rt is None else rt


def _max_rel_diff(
    result: plant.DesignSweep, picks: np.ndarray[Any, Any], refs: np.ndarray[Any, Any]
) -> float:
    """Largest relative difference of the result columns at ``picks`` from ``refs``."""
    worst = 0.0
    for j, name in enumerate(plant.RESULT_COLUMNS):
        got, ref = result[name][picks], refs[:, j]
        same = (got == ref) | (np.isnan(got) & np.isnan(ref))
        with np.errstate(invalid="ignore", divide="ignore"):
            rel = np.where(same, 0.0, np.abs(got - ref) / np.abs(ref))
        worst = max(worst, float(np.max(rel)))
    return worst


def run_million(workers: int = 2, side: int = 100, checks: int = 50) -> dict[str, Any]:
    """``side ** 3`` scenes through a local Dask cluster; scenes/s and the per-scene check."""
    base = plant.load_scene("paper-calibrated-pulsed")
    values = grid(side)
    with plant.DaskExecutor(workers=workers) as executor:
        start = time.perf_counter()
        result = plant.design_sweep(base, values, executor=executor)
        elapsed = time.perf_counter() - start
    n = len(result)
    picks = np.unique(np.linspace(0, n - 1, checks).round().astype(int))
    refs = np.array([per_scene(base, {k: float(result[k][i]) for k in result.keys}) for i in picks])
    return {
        "million_scenes": n,
        "million_workers": workers,
        "million_s": elapsed,
        "million_scenes_per_s": n / elapsed,
        "million_max_rel_diff": _max_rel_diff(result, picks, refs),
    }


def run(side: int = 10, loop: int = 100, repeats: int = 3) -> dict[str, Any]:
    """Time both ways and compare them; the dict ``--json`` prints."""
    base = plant.load_scene("paper-calibrated-pulsed")
    values = grid(side)
    sweep_s, result = best_time(lambda: plant.design_sweep(base, values), repeats)
    n = len(result)
    picks = np.unique(np.linspace(0, n - 1, min(loop, n)).round().astype(int))
    rows = [{k: float(result[k][i]) for k in result.keys} for i in picks]
    start = time.perf_counter()
    refs = np.array([per_scene(base, r) for r in rows])
    loop_s = time.perf_counter() - start
    worst = _max_rel_diff(result, picks, refs)
    scenes_per_s = n / sweep_s
    loop_per_s = picks.size / loop_s
    return {
        "scenes_per_s": scenes_per_s,
        "loop_scenes_per_s": loop_per_s,
        "ratio": scenes_per_s / loop_per_s,
        "max_rel_diff": worst,
        "scenes": n,
        "loop_scenes": int(picks.size),
    }


def main(argv: list[str] | None = None) -> None:
    """Print the measurement (one JSON object with ``--json``)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--side", type=int, default=10, help="values per grid axis")
    parser.add_argument("--loop", type=int, default=100, help="scenes in the per-scene loop")
    parser.add_argument(
        "--million", action="store_true", help="also 1 000 000 scenes on a local Dask cluster"
    )
    parser.add_argument("--workers", type=int, default=2, help="Dask workers for --million")
    args = parser.parse_args(argv)
    out = run(args.side, args.loop)
    if args.million:
        out.update(run_million(args.workers))
    if args.json:
        print(json.dumps(plant.jsonable(out), allow_nan=False))
    else:
        print(
            f"design_sweep {out['scenes']} scenes: {out['scenes_per_s']:.0f} scenes/s; "
            f"per-scene loop ({out['loop_scenes']} scenes) {out['loop_scenes_per_s']:.0f} "
            f"scenes/s; ratio {out['ratio']:.1f}; max rel diff {out['max_rel_diff']:.1e}"
        )
        if args.million:
            print(
                f"{out['million_scenes']} scenes on {out['million_workers']} Dask workers: "
                f"{out['million_s']:.1f} s, {out['million_scenes_per_s']:.0f} scenes/s; "
                f"max rel diff (50 scenes) {out['million_max_rel_diff']:.1e}"
            )


if __name__ == "__main__":
    main()
