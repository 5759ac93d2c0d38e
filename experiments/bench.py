"""Speed benchmarks, measured side by side in one run (``make bench``).

1. Modal :func:`plant.simulate` (automatic fidelity) versus :func:`plant.reference_simulate`
   (default, tolerance-driven settings) on ``paper-printed-pulsed`` with 1 ms output spacing.
   Both are scored against a much finer reference run (4× the cells, tight integrator
   tolerances), so the ratio is taken at a stated accuracy.
2. The first 50 eigenvalues of the paper stack.

Times are the best of several repeats (the minimum is the least noisy estimator on a shared
machine); the ratio, not the absolute time, is the result.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

import plant
from experiments.timing import best_time


def bench_plant(
    scene_name: str = "paper-printed-pulsed", spacing: float = 1e-3, repeats: int = 5
) -> dict[str, Any]:
    """Run the plant benchmarks; returns the measurements (also printed)."""
    scene = plant.load_scene(scene_name)
    duration = scene.simulation.duration
    t = np.linspace(0.0, duration, round(duration / spacing) + 1)
    tol = scene.simulation.tolerance.temperature

    print(f"[bench] truth: fine reference run on {t.size} samples ...", flush=True)
    default_ref = plant.reference_simulate(scene, times=t[:2])
    cells = [4 * c for c in default_ref.info["cells_per_layer"]]
    truth = plant.reference_simulate(scene, cells=cells, rtol=1e-10, atol=1e-8, times=t)

    print("[bench] modal simulate ...", flush=True)
    t_modal, modal = best_time(lambda: plant.simulate(scene, times=t), repeats)
    print("[bench] reference_simulate ...", flush=True)
    t_ref, ref = best_time(lambda: plant.reference_simulate(scene, times=t), max(1, repeats // 2))

    err_modal = float(np.max(np.abs(modal.T_heater - truth.T_heater)))
    err_ref = float(np.max(np.abs(ref.T_heater - truth.T_heater)))

    stack = plant.ThermalStack.from_scene(scene)
    t_eig, _ = best_time(lambda: plant.modal_rates(stack, 50), 50)

    out = {
        "scene": scene_name,
        "samples": int(t.size),
        "tolerance_K": tol,
        "modal": {
            "time_s": t_modal,
            "max_err_T_heater_K": err_modal,
            "n_modes": modal.info["n_modes"],
            "quadrature_points": modal.info["quadrature_points"],
            "estimated_error_K": modal.info["estimated_error"]["T_heater_K"],
        },
        "reference": {
            "time_s": t_ref,
            "max_err_T_heater_K": err_ref,
            "cells_per_layer": ref.info["cells_per_layer"],
            "rtol": ref.info["rtol"],
            "atol": ref.info["atol"],
        },
        "truth": {"cells_per_layer": cells, "rtol": 1e-10, "atol": 1e-8},
        "speedup_modal_vs_reference": t_ref / t_modal,
        "eigenvalues_50_time_s": t_eig,
    }
    both_ok = err_modal <= tol and err_ref <= tol
    print()
    print(f"paper stack, {scene_name}, {t.size} output samples (1 ms), tolerance {tol:g} K")
    print(f"{'':24s}{'time [ms]':>12s}{'max|ΔT_heater| [K]':>22s}  fidelity")
    print(
        f"{'modal simulate':24s}{t_modal * 1e3:12.2f}{err_modal:22.2e}  "
        f"{modal.info['n_modes']} modes, {modal.info['quadrature_points']} Gauss points"
    )
    print(
        f"{'reference_simulate':24s}{t_ref * 1e3:12.1f}{err_ref:22.2e}  "
        f"cells/layer {ref.info['cells_per_layer']}, rtol {ref.info['rtol']:g}"
    )
    print(
        f"speed-up modal / reference: {t_ref / t_modal:.0f}x "
        f"({'both within' if both_ok else 'NOT both within'} {tol:g} K of the fine reference)"
    )
    print(f"first 50 eigenvalues of the paper stack: {t_eig * 1e3:.2f} ms")
    return out


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m experiments.bench``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/bench", help="folder for bench.json")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    result = bench_plant(repeats=args.repeats)
    folder = Path(args.out)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "plant.json").write_text(json.dumps(result, indent=2))
    print(f"wrote {folder / 'plant.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
