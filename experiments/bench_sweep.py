"""Benchmark: a scene sweep batched by :func:`plant.simulate_sweep` against a loop of ``simulate``.

Run ``python -m experiments.bench_sweep``.  The sweep is the calibrated pulsed strip at
``SIDE``² combinations of heater power and ambient temperature, plus a duty-cycle schedule per
power (one thermal problem, so one batch), on the scene's grid and at 10 ms output spacing.
Both are timed side by side in one run (best of 3); the script also checks that both give the
same heater temperatures at the fidelity the sweep used.
"""

from __future__ import annotations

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


def main() -> None:
    """Time both ways on two grids and print the ratio."""
    scenes = family()
    for dt in (None, 0.01):
        times = None if dt is None else np.linspace(0.0, 75.0, round(75.0 / dt) + 1)

        def loop_run(times: NDArray[np.float64] | None = times) -> object:
            return [plant.simulate(s, times=times) for s in scenes]

        def sweep_run(times: NDArray[np.float64] | None = times) -> object:
            return plant.simulate_sweep(scenes, times=times)

        loop, sweep = best_time(loop_run, 3)[0], best_time(sweep_run, 3)[0]
        res = plant.simulate_sweep(scenes, times=times)
        worst = max(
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
        grid = "scene grid (50 ms)" if dt is None else f"{dt * 1e3:g} ms grid"
        print(
            f"{len(scenes)} scenes, {grid}: loop of simulate {loop * 1e3:7.1f} ms, "
            f"simulate_sweep {sweep * 1e3:7.1f} ms, ratio {loop / sweep:5.2f}; "
            f"max |dT_heater| vs single runs at the used fidelity {worst:.1e} K"
        )


if __name__ == "__main__":
    main()
