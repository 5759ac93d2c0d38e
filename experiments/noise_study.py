"""How often the PI gait and the cycle regulator keep the band under thermometer noise.

``python -m experiments.noise_study`` designs the named controllers on ``gait-default`` and runs
each on the nominal strip with a noisy thermometer (0.3 K RMS by default) for 3 start-up and 10
evaluated cycles, once per noise seed; a run passes when :func:`controllers.band_check` holds
(every radius within the band ±2 %, every cycle within 5 % of both edges).  The held-out seeds
are 48–95: no design choice of the controllers was tuned on them.  It also runs the mismatch
cases of :data:`experiments.cases.CASES` (the noise case with its seed 0), which a change of
the noise handling must keep passing.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import plant
from controllers import Controller, GaitSpec, band_check

from .cases import CASES, DEFAULT_SCENE, design_controllers, run_case

__all__ = ["HELD_OUT_SEEDS", "NoiseStudy", "main", "mismatch_extremes", "noise_pass_count"]

#: Noise seeds never used to tune a controller (docs/controllers.md).
HELD_OUT_SEEDS = range(48, 96)


@dataclass(frozen=True)
class NoiseStudy:
    """Pass count of one controller over noise seeds.

    Attributes
    ----------
    passes : int
        Runs that keep the band.
    seeds : tuple of int
        The seeds run.
    failed : tuple of int
        The seeds whose run left the band (or missed an edge).
    worst_cold_mm : float
        Largest deviation of any cycle's largest radius from the middle of its ±2 %/5 % window
        [mm] over all runs.
    """

    passes: int
    seeds: tuple[int, ...]
    failed: tuple[int, ...]
    worst_cold_mm: float


def noise_pass_count(
    scene: plant.Scene,
    controller: Controller,
    seeds: Iterable[int] = HELD_OUT_SEEDS,
    noise: float = 0.3,
    cycles: int = 10,
) -> NoiseStudy:
    """Run ``controller`` on the nominal strip once per noise seed and count the passes.

    Parameters
    ----------
    scene : Scene
        The design scene (its band is the criterion's).
    controller : Controller
        Designed on ``scene``.
    seeds : iterable of int
        Thermometer noise seeds.
    noise : float
        Thermometer noise [K RMS].
    cycles : int
        Evaluated cycles after the 3 start-up cycles.

    Returns
    -------
    NoiseStudy
        Passes, the seeds, the failing seeds and the worst cold-edge deviation [mm].
    """
    band = GaitSpec.from_scene(scene).require_band()
    hi = band[1]
    middle = 0.5 * (hi * 0.95 + hi * 1.02)
    run, failed, worst = [], [], 0.0
    for seed in seeds:
        summary = run_case(scene, controller, {}, {"noise": noise, "seed": seed}, cycles).summary
        run.append(int(seed))
        if not band_check(summary, band):
            failed.append(int(seed))
        worst = max(worst, *(abs(r - middle) for r in summary["cycle_max_radius_mm"]))
    return NoiseStudy(len(run) - len(failed), tuple(run), tuple(failed), float(worst))


def mismatch_extremes(
    scene: plant.Scene, controller: Controller, cases: Sequence[str] | None = None
) -> dict[str, tuple[float, float, bool]]:
    """(smallest radius [mm], largest radius [mm], holds) of each mismatch case (10 cycles).

    Parameters
    ----------
    scene : Scene
        The design scene.
    controller : Controller
        Designed on ``scene``.
    cases : sequence of str, optional
        Names in :data:`~experiments.cases.CASES` (default: all).

    Returns
    -------
    dict
        case → (min radius [mm], max radius [mm], band kept).
    """
    band = GaitSpec.from_scene(scene).require_band()
    out = {}
    for case in cases or list(CASES):
        overrides, sensor = CASES[case]
        summary = run_case(scene, controller, overrides, sensor, cycles=10).summary
        out[case] = (
            float(summary["min_radius_mm"]),
            float(summary["max_radius_mm"]),
            bool(band_check(summary, band)),
        )
    return out


def _report(name: str, study: NoiseStudy, cases: Mapping[str, tuple[float, float, bool]]) -> None:
    seeds = f"{study.seeds[0]}–{study.seeds[-1]}" if study.seeds else "none"
    print(f"{name}: {study.passes}/{len(study.seeds)} pass on seeds {seeds}; failed {study.failed}")
    print(f"  worst cold-edge deviation from the window's middle {study.worst_cold_mm:.3f} mm")
    for case, (lo, hi, ok) in cases.items():
        print(f"  {case:14s} {lo:.3f}–{hi:.2f} mm {'holds' if ok else 'LEAVES'}")


def main(argv: Sequence[str] | None = None) -> int:
    """Print the pass counts and mismatch-case extremes of the PI gait and the cycle regulator.

    Parameters
    ----------
    argv : sequence of str, optional
        ``--seeds FIRST LAST`` (inclusive, default 48 95), ``--noise K``, ``--controller NAME``
        (repeatable; default ``pi`` and ``cycle``).

    Returns
    -------
    int
        0.
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", nargs=2, type=int, default=(48, 95))
    parser.add_argument("--noise", type=float, default=0.3)
    parser.add_argument("--controller", action="append")
    args = parser.parse_args(argv)
    scene = plant.load_scene(DEFAULT_SCENE)
    designed = design_controllers(scene)
    for name in args.controller or ["pi", "cycle"]:
        seeds = range(args.seeds[0], args.seeds[1] + 1)
        study = noise_pass_count(scene, designed[name], seeds, args.noise)
        _report(name, study, mismatch_extremes(scene, designed[name]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
