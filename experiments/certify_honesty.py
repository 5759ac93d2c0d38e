"""Are the certificates honest? Fresh points of the set against each certified band.

``python -m experiments.certify_honesty [NAME ...] [--samples 64] [--points 50] [--json]``
certifies each named controller (default: feedforward, pi, cycle, curvature) on gait-default's
default uncertainty set (seed 0, 15 gait periods, 3 of them start-up, as ``lcegait certify``),
then runs it at ``points`` uniformly random points of the set that the certification never ran
(numpy seed 2026), each with a fresh noise seed 10 000 + i, through the design path's own run
(:func:`experiments.cases.run_case`, 12 evaluated cycles after 3 start-up cycles), and counts
the runs whose extremes leave the certified band by more than 1 %.  The numbers in
docs/robustness.md ("Honesty") come from this script.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

import plant
from controllers import CONTROLLER_NAMES, certify, design_controller
from controllers.registry import DEFAULT_CONTROLLERS

from .cases import run_case

__all__ = ["fresh_points", "honesty", "main"]

SCENE = "gait-default"
# how far a fresh extreme may lie outside the certified band (relative) before it counts
TOLERANCE = 0.01


def fresh_points(
    uset: plant.UncertaintySet, points: int, seed: int = 2026
) -> list[dict[str, float]]:
    """``points`` uniformly random points of the set (every varying key drawn independently).

    Parameters
    ----------
    uset : UncertaintySet
        The set.
    points : int
        How many points.
    seed : int
        numpy seed of the draw.

    Returns
    -------
    list of dict
        Each point maps every key of the set to a value inside its bounds.
    """
    rng = np.random.default_rng(seed)
    bounds = uset.bounds
    return [
        {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in bounds.items()} for _ in range(points)
    ]


def honesty(name: str, samples: int = 64, points: int = 50) -> dict[str, Any]:
    """Certify ``name`` and check its band at fresh points.

    Parameters
    ----------
    name : str
        Controller name (:data:`controllers.CONTROLLER_NAMES`).
    samples : int
        Sobol samples of the certificate.
    points : int
        Fresh random points.

    Returns
    -------
    dict
        ``band_mm`` (the certificate's), ``fresh_band_mm`` (lowest minimum and highest maximum
        of the fresh runs) [mm], ``outside`` (fresh runs beyond the band by more than 1 %),
        ``points``.
    """
    scene = plant.load_scene(SCENE)
    uset = scene.uncertainty
    if uset is None:
        raise ValueError(f"scene {SCENE!r} has no [uncertainty] table")
    cert = certify(scene, name, samples=samples, seed=0)
    lo, hi = cert.band_mm
    controller = design_controller(scene, name)
    lows, highs, outside = [], [], 0
    for i, point in enumerate(fresh_points(uset, points)):
        overrides, sensor = uset.split(point)
        sensor_settings = {**sensor, "seed": 10_000 + i}
        summary = run_case(scene, controller, overrides, sensor_settings, cycles=12).summary
        low, high = summary["min_radius_mm"], summary["max_radius_mm"]
        lows.append(low if low is not None else math.nan)
        highs.append(high if high is not None else math.nan)
        # a run without extremes (None/NaN) counts as outside: it cannot be inside the band
        inside = (
            low is not None
            and high is not None
            and (low >= lo * (1 - TOLERANCE) and high <= hi * (1 + TOLERANCE))
        )
        outside += not inside
    return {
        "controller": name,
        "band_mm": [lo, hi],
        "fresh_band_mm": [float(np.nanmin(lows)), float(np.nanmax(highs))],
        "outside": outside,
        "points": points,
    }


def _mm(value: float) -> str:
    return "inf" if math.isinf(value) else f"{value:.4g}"


def main(argv: Sequence[str] | None = None) -> int:
    """Command line entry (see the module docstring)."""
    parser = argparse.ArgumentParser(prog="python -m experiments.certify_honesty")
    parser.add_argument("names", nargs="*", default=[*DEFAULT_CONTROLLERS, "curvature"])
    parser.add_argument("--samples", type=int, default=64)
    parser.add_argument("--points", type=int, default=50)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    unknown = [n for n in args.names if n not in CONTROLLER_NAMES]
    if unknown:
        print(
            f"unknown controller {unknown[0]!r}; one of {', '.join(CONTROLLER_NAMES)}",
            file=sys.stderr,
        )
        return 2
    rows = [honesty(n, args.samples, args.points) for n in args.names]
    if args.json:
        print(json.dumps(plant.jsonable(rows)))
        return 0
    for r in rows:
        (lo, hi), (flo, fhi) = r["band_mm"], r["fresh_band_mm"]
        print(
            f"{r['controller']:12s} certified {_mm(lo)}–{_mm(hi)} mm, "
            f"fresh {_mm(flo)}–{_mm(fhi)} mm, {r['outside']}/{r['points']} outside (1 %)"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
