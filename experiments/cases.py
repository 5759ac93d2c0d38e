"""What the gait experiments share: the mismatch cases, the design, one run, its metrics, the table.

:mod:`experiments.gait_regulation` (``lcegait design`` / ``demo``) and :mod:`experiments.optimize`
(``lcegait optimize --compare``) both build on this module, which imports neither.  The control
goal of a scene (band, period, heater, PWM, temperature limit) is resolved once, by
:class:`controllers.GaitSpec`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import plant
from controllers import (
    ClosedLoopResult,
    Controller,
    GaitSpec,
    ModalModel,
    band_check,
    design_plant,
    sensor_models,
    simulate_closed_loop,
)
from controllers import design_controllers as named_designs
from controllers.registry import DEFAULT_CONTROLLERS

from .plots import plot_band_tracking

__all__ = [
    "CASES",
    "DEFAULT_SCENE",
    "METRIC_KEYS",
    "Metrics",
    "design_controllers",
    "design_model",
    "design_plant",
    "metrics",
    "print_table",
    "run_case",
    "run_cases",
    "true_overrides",
]

DEFAULT_SCENE = "gait-default"
#: The metrics of one run in the JSON of ``lcegait design`` (docs/cli.md), in table order.
METRIC_KEYS = (
    "holds",
    "band_violation_mm",
    "min_radius_mm",
    "max_radius_mm",
    "period_s",
    "stroke_mm",
    "speed_mm_s",
    "energy_per_mm_J",
    "peak_T_C",
)

# the band-tracking mismatch cases: (plant overrides as factors or values, sensor settings)
CASES: dict[str, tuple[dict[str, Any], dict[str, float]]] = {
    "nominal": ({}, {}),
    "h x0.75": ({"h_scale": 0.75}, {}),
    "h x1.25": ({"h_scale": 1.25}, {}),
    "ambient 20 C": ({"ambient": 20.0}, {}),
    "ambient 30 C": ({"ambient": 30.0}, {}),
    "P_max x0.9": ({"power_max_scale": 0.9}, {}),
    "noise 0.3 K": ({}, {"noise": 0.3}),
}

#: One run's :data:`METRIC_KEYS`, ``None`` where not finite (JSON null); ``holds`` is a bool.
Metrics = dict[str, float | bool | None]


def design_model(scene: plant.Scene) -> ModalModel:
    """:func:`design_plant` as a :class:`controllers.ModalModel` (power in watts)."""
    return ModalModel(design_plant(scene))


def design_controllers(scene: plant.Scene) -> dict[str, Controller]:
    """Feedforward, PI and cycle-to-cycle controllers designed on the nominal scene.

    The named designs of :func:`controllers.design_controllers` (one design plant shared).

    Raises
    ------
    Infeasible
        If the band cannot be reached with the scene's heater, temperature limit and period.
    ValueError
        If the scene's ``[control]`` table states no band.
    """
    return named_designs(scene, DEFAULT_CONTROLLERS)


def true_overrides(scene: plant.Scene, overrides: Mapping[str, Any]) -> dict[str, float]:
    """Turn the case shorthands (h_scale, power_max_scale) into override keys.

    Parameters
    ----------
    scene : Scene
        The design scene (its h and ``power_max`` scale the shorthands).
    overrides : mapping
        :func:`plant.scene.override` keys and the shorthands ``h_scale``, ``power_max_scale``
        [-].

    Returns
    -------
    dict of str to float
        Override keys only (``h_top``/``h_bottom`` [W/(m² K)], ``power_max`` [W], ...).
    """
    out: dict[str, float] = {}
    env = scene.environment
    for key, value in overrides.items():
        if key == "h_scale":
            out["h_top"] = env.h_top * value
            out["h_bottom"] = env.h_bottom * value
        elif key == "power_max_scale":
            out["power_max"] = GaitSpec.from_scene(scene).power_max * value
        else:
            out[key] = float(value)
    return out


def run_case(
    scene: plant.Scene,
    controller: Controller,
    overrides: Mapping[str, Any],
    sensor: Mapping[str, float],
    cycles: int = 12,
    startup_cycles: int = 3,
) -> ClosedLoopResult:
    """Simulate one controller on one (possibly mismatched) strip for start-up + ``cycles``.

    Parameters
    ----------
    scene : Scene
        The design scene.
    controller : Controller
        Designed on ``scene``.
    overrides : mapping
        True-plant changes (:func:`plant.scene.override` keys, or the shorthands ``h_scale``,
        ``power_max_scale`` [-] of :data:`CASES`).
    sensor : mapping
        Sensor settings in place of the scene's ``[sensor]`` table: the thermometer's ``noise``
        [K], ``bias`` [K], ``dropout`` [-], the camera's ``curvature.rate`` [frames/s],
        ``curvature.noise`` [-], ``curvature.latency`` [s], ``curvature.dropout`` [-], and the
        ``seed`` of both (:func:`controllers.sensor_models`).
    cycles, startup_cycles : int
        Evaluated cycles and the start-up cycles before them.

    Returns
    -------
    ClosedLoopResult
        Its ``summary`` also records the scene's band as ``band_mm`` [mm] (``None`` without
        one), which :func:`metrics` judges ``holds`` against.
    """
    settings = {k: float(v) for k, v in sensor.items() if k != "seed"}
    seed = int(sensor.get("seed", 0))
    # the scene's [sensor] table, with these settings in place of its own
    thermometer, camera = sensor_models(scene, settings, seed)
    result = simulate_closed_loop(
        scene,
        controller,
        plant_overrides=true_overrides(scene, overrides),
        sensor=thermometer,
        curvature_sensor=camera,
        cycles=cycles + startup_cycles,
        startup_cycles=startup_cycles,
    )
    result.summary["band_mm"] = GaitSpec.from_scene(scene).band_mm
    return result


def metrics(result: ClosedLoopResult) -> Metrics:
    """The :data:`METRIC_KEYS` of a run's summary (``None`` where missing or not finite).

    ``holds`` is :func:`controllers.band_check`'s verdict with its defaults on the band the run
    recorded (``summary["band_mm"]``, set by :func:`run_case`): every radius after start-up
    within the band widened by 2 % on both sides, and every scored cycle within 5 % of both
    edges.  It is ``None`` when the run recorded no band.
    """
    summary = result.summary
    out: Metrics = {
        key: plant.finite_or_none(summary.get(key, math.nan))
        for key in METRIC_KEYS
        if key != "holds"
    }
    band = summary.get("band_mm")
    out["holds"] = None if band is None else bool(band_check(summary, band))
    return {key: out[key] for key in METRIC_KEYS}


# column title, width and decimals of each metric in the printed tables
_COLUMNS = {
    "holds": ("holds", 7, 0),
    "band_violation_mm": ("violation", 10, 3),
    "min_radius_mm": ("R min", 8, 3),
    "max_radius_mm": ("R max", 8, 2),
    "period_s": ("period", 8, 2),
    "stroke_mm": ("stroke", 8, 2),
    "speed_mm_s": ("speed", 9, 4),
    "energy_per_mm_J": ("E/mm", 8, 3),
    "peak_T_C": ("peak T", 8, 1),
}


def print_table(title: str, rows: Mapping[str, Metrics], keys: Sequence[str] = METRIC_KEYS) -> None:
    """Print one case's table: a title line, a header, one row per controller (NaN for None).

    ``holds`` prints as ``yes`` or ``NO``.
    """
    print(f"\n{title}")
    print(f"{'controller':12s}" + "".join(f"{_COLUMNS[k][0]:>{_COLUMNS[k][1]}s}" for k in keys))
    for name, row in rows.items():
        cells = []
        for key in keys:
            _, width, decimals = _COLUMNS[key]
            value = row[key]
            if isinstance(value, bool):
                cells.append(f"{'yes' if value else 'NO':>{width}s}")
            else:
                cells.append(f"{value if value is not None else math.nan:{width}.{decimals}f}")
        print(f"{name:12s}" + "".join(cells))


def run_cases(
    scene: plant.Scene,
    controllers: Mapping[str, Controller],
    cases: Sequence[str],
    cycles: int,
    folder: Path,
    title: Callable[[int, str], str],
    keys: Sequence[str] = METRIC_KEYS,
) -> dict[str, dict[str, Metrics]]:
    """Run every controller on every case; print a table and save a radius plot per case.

    Parameters
    ----------
    scene : Scene
        The design scene (its band is shaded in the plots).
    controllers : mapping of str to Controller
        Designed on ``scene``.
    cases : sequence of str
        Names in :data:`CASES`.
    cycles : int
        Evaluated cycles after the 3 start-up cycles.
    folder : Path
        Where ``radius_<case>.png`` go.
    title : callable
        (case index, case name) → the table's title line.
    keys : sequence of str
        Table columns (a subset of :data:`METRIC_KEYS`).

    Returns
    -------
    dict
        case → controller → :data:`METRIC_KEYS`.
    """
    band = GaitSpec.from_scene(scene).require_band()
    table: dict[str, dict[str, Metrics]] = {}
    for i, case in enumerate(cases):
        overrides, sensor = CASES[case]
        results = {
            name: run_case(scene, ctl, overrides, sensor, cycles)
            for name, ctl in controllers.items()
        }
        table[case] = {name: metrics(res) for name, res in results.items()}
        print_table(title(i, case), table[case], keys)
        slug = case.replace(" ", "_").replace(".", "")
        plot_band_tracking(folder / f"radius_{slug}.png", f"{scene.name}: {case}", results, band)
    print(f"\nunits: mm, s, mm/s, J/mm, °C; plots in {folder}")
    return table
