"""The numbers of docs/controllers.md for the curvature controller and the noise seeds.

``python -m experiments.curvature_set [corners|N] [NAME ...]`` runs each named controller
(default ``pi curvature``) on gait-default's default uncertainty set — every corner, or ``N``
scrambled Sobol points (seed 2024) — for 20 cycles, each run with its own noise seed, and prints
how many keep the band (±2 %, every cycle within 5 % of both edges) on cycles 3–14 and 8–19;
``python -m experiments.curvature_set noise [NAME ...]`` runs the 0.3 K noise case on the
held-out seeds 48–95 (10 cycles after 3 and after 8 start-up cycles).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

import plant
from controllers import (
    CycleMetrics,
    band_check,
    design_controllers,
    sensor_models,
    simulate_closed_loop,
)

from .cases import run_case

__all__ = ["holds", "main", "noise_seeds", "set_pass_counts"]

BAND = (4.2, 27.4)


def holds(cycles: Sequence[CycleMetrics], band: tuple[float, float] = BAND) -> bool:
    """Every cycle within the band ±2 % and within 5 % of both edges ([mm])."""
    lo, hi = band
    return (
        min(c.min_radius_mm for c in cycles) >= lo * 0.98
        and max(c.max_radius_mm for c in cycles) <= hi * 1.02
        and all(c.min_radius_mm <= lo * 1.05 and c.max_radius_mm >= hi * 0.95 for c in cycles)
    )


def set_pass_counts(which: str, names: Sequence[str]) -> dict[str, tuple[int, int, int]]:
    """Per controller: (points holding on cycles 3–14, on cycles 8–19, points run)."""
    scene = plant.load_scene("gait-default")
    uset = scene.uncertainty
    assert uset is not None
    points = uset.corners() if which == "corners" else uset.sample(int(which), seed=2024)
    out = {}
    for name, controller in design_controllers(scene, names).items():
        early = late = 0
        for i, point in enumerate(points):
            overrides, settings = uset.split(point)
            thermometer, camera = sensor_models(scene, settings, seed=5000 + i)
            run = simulate_closed_loop(
                scene, controller, overrides, sensor=thermometer, curvature_sensor=camera,
                cycles=20,
            )  # fmt: skip
            early += holds(run.cycles[3:15])
            late += holds(run.cycles[8:20])
        out[name] = (early, late, len(points))
    return out


def noise_seeds(names: Sequence[str]) -> dict[str, tuple[int, int]]:
    """Per controller: seeds of 48–95 holding the 0.3 K case after 3 and after 8 start-up cycles."""
    scene = plant.load_scene("gait-default")
    out = {}
    for name, controller in design_controllers(scene, names).items():
        counts = []
        for startup in (3, 8):
            ok = 0
            for seed in range(48, 96):
                run = run_case(scene, controller, {}, {"noise": 0.3, "seed": seed}, 10, startup)
                ok += bool(band_check(run.summary, BAND)) and bool(run.summary["temperature_ok"])
            counts.append(ok)
        out[name] = (counts[0], counts[1])
    return out


def main(argv: Sequence[str] | None = None) -> None:
    """Print the counts (see the module docstring for the arguments)."""
    args = list(sys.argv[1:] if argv is None else argv)
    which = args[0] if args else "corners"
    names = args[1:] or ["pi", "curvature"]
    if which == "noise":
        for name, (three, eight) in noise_seeds(names).items():
            print(f"{name}: 0.3 K noise, seeds 48-95: {three}/48 (3 start-up), {eight}/48 (8)")
        return
    for name, (early, late, n) in set_pass_counts(which, names).items():
        print(f"{name}: {which}: {early}/{n} hold on cycles 3-14, {late}/{n} on cycles 8-19")


if __name__ == "__main__":
    main()
