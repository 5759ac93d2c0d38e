"""Benchmark: a scene sweep batched by :func:`plant.simulate_sweep` against a loop of ``simulate``.

Run ``python -m experiments.bench_sweep [--json]``.  The sweep is the calibrated pulsed strip at
``SIDE``² combinations of heater power and ambient temperature, plus a duty-cycle schedule per
power (one thermal problem, so one batch), on the scene's grid and at 10 ms output spacing.
Both are timed side by side in one run (best of 3); the script also checks that both give the
same heater temperatures at the fidelity the sweep used.

``--json`` prints one object with the keys of ``experiments.bench_design_sweep``:
``scenes_per_s`` (``simulate_sweep``), ``loop_scenes_per_s`` (the loop), ``ratio``, ``scenes``,
``loop_scenes``, for the scene grid, plus ``max_abs_diff_T_heater_K`` and ``cases`` (the same
keys and ``dt_s`` for each grid).
"""

from __future__ import annotations

import argparse
import json
from typing import Any

import numpy as np
from numpy.typing import NDArray

import plant
from experiments.timing import best_time

SIDE = 6


def family() -> list[plant.Scene]:
    """The swept scenes."""
    base = plant.load_scene("paper-calibrated-pulsed")
    scenes = [
        plant.override(base, {"power": p, "ambient": a})
        for p in np.linspace(0.15, 0.35, SIDE)
        for a in np.linspace(18.0, 32.0, SIDE)
    ]
    data = plant.scene_to_dict(base)
    for p in np.linspace(0.15, 0.35, SIDE):
        data["heater"]["power"] = float(p)
        data["heater"]["schedule"] = {"kind": "duty", "period": 25.0, "duty": [0.9, 0.7, 0.8]}
        scenes.append(plant.load_scene(data))
    return scenes


def _worst_difference(
    scenes: list[plant.Scene], res: list[plant.Result], times: NDArray[np.float64] | None
) -> float:
    """Max |ΔT_heater| [K] of the sweep against single runs at the fidelity it used."""
    return max(
        float(
            np.max(
                np.abs(
                    r.T_heater
                    - plant.simulate(
                        s,
                        n_modes=r.info["n_modes"],
                        quadrature_points=r.info["quadrature_points"],
                        times=times,
                    ).T_heater
                )
            )
        )
        for r, s in zip(res, scenes, strict=True)
    )


def case(scenes: list[plant.Scene], dt: float | None, repeats: int = 3) -> dict[str, Any]:
    """Both ways on one grid (``dt`` [s]; None: the scenes' own grid)."""
    times = None if dt is None else np.linspace(0.0, 75.0, round(75.0 / dt) + 1)

    def loop_run() -> object:
        return [plant.simulate(s, times=times) for s in scenes]

    def sweep_run() -> object:
        return plant.simulate_sweep(scenes, times=times)

    loop, sweep = best_time(loop_run, repeats)[0], best_time(sweep_run, repeats)[0]
    worst = _worst_difference(scenes, plant.simulate_sweep(scenes, times=times), times)
    n = len(scenes)
    return {
        "dt_s": scenes[0].simulation.dt if dt is None else dt,
        "scenes_per_s": n / sweep,
        "loop_scenes_per_s": n / loop,
        "ratio": loop / sweep,
        "scenes": n,
        "loop_scenes": n,
        "max_abs_diff_T_heater_K": worst,
    }


def main(argv: list[str] | None = None) -> None:
    """Time both ways on two grids and print the ratios (one JSON object with ``--json``)."""
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    scenes = family()
    cases = [case(scenes, dt) for dt in (None, 0.01)]
    if args.json:
        out = {k: v for k, v in cases[0].items() if k != "dt_s"}
        out["cases"] = cases
        print(json.dumps(plant.jsonable(out), allow_nan=False))
        return
    for c in cases:
        print(
            f"{c['scenes']} scenes, {c['dt_s'] * 1e3:g} ms grid: loop of simulate "
            f"{c['loop_scenes_per_s']:7.1f} scenes/s, simulate_sweep {c['scenes_per_s']:7.1f} "
            f"scenes/s, ratio {c['ratio']:5.2f}; max |dT_heater| vs single runs at the used "
            f"fidelity {c['max_abs_diff_T_heater_K']:.1e} K"
        )


if __name__ == "__main__":
    main()
