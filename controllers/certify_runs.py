"""One certification run, and what an executor's worker ships and keeps.

A run is one strip of an uncertainty set driven by one named controller: the point is split
into plant overrides and sensor settings (:meth:`plant.UncertaintySet.split`), the controller
(designed on the nominal scene) runs for ``cycles`` gait periods against the true plant with its
own sensor seed, and the run's extremes after the start-up cycles are kept.
:func:`simulate_point` is the only place that turns a point into a closed-loop run, so a new
sensor (a curvature sensor's keys in the point) is wired in there.

A task crosses process boundaries as a :class:`RunTask`: the scene as its TOML dict, the
controller's *name*, the point and the seed.  Each worker thread designs the controller once per
scene and name (:func:`designed`; :func:`design_task` does it ahead, as a warm-up) and reuses
it; :func:`controllers.simulate_closed_loop` resets it before every run, so a run does not
depend on which runs the worker did before.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from plant import Scene, load_scene

from .closed_loop import ClosedLoopResult, Controller, band_check, simulate_closed_loop
from .curvature_sensor import sensor_models
from .goal import GaitSpec
from .registry import design_controller

__all__ = [
    "RunOutcome",
    "RunTask",
    "design_task",
    "designed",
    "run_point",
    "run_task",
    "simulate_point",
]

# scenes and controllers a worker keeps designed: (scene dict repr, name) -> (scene, controller),
# one cache per thread — a controller has state, and a threaded worker (Dask with threads) runs
# several tasks at once
_CACHE = threading.local()
_KEEP = 4


@dataclass(frozen=True)
class RunTask:
    """Everything one run needs, picklable (what an executor ships).

    Attributes
    ----------
    scene : dict
        The nominal scene as :func:`plant.scene_to_dict` gives it, with the ``[uncertainty]``
        table being certified.
    controller : str
        A name of :data:`controllers.CONTROLLER_NAMES`.
    point : dict of str to float
        The point of the set (plant override keys and ``sensor.*`` keys, the keys' units).
    seed : int
        The run's own sensor-noise seed.
    cycles, startup_cycles : int
        Gait periods simulated, and the first of them left out of the extremes.
    target_band_mm : (float, float) or None
        The band a run is judged against [mm] (default: the scene's, the one it is designed
        for).
    """

    scene: dict[str, Any]
    controller: str
    point: dict[str, float]
    seed: int
    cycles: int
    startup_cycles: int = 3
    target_band_mm: tuple[float, float] | None = None


@dataclass(frozen=True)
class RunOutcome:
    """The extremes of one run.

    Attributes
    ----------
    point : dict of str to float
        The point of the set.
    seed : int
        Its sensor seed.
    min_radius_mm, max_radius_mm : float
        Smallest and largest radius after the start-up cycles [mm].
    peak_T_C : float
        Highest temperature anywhere in the stack over the whole run [°C].
    holds : bool
        :func:`controllers.band_check`'s verdict on the scene's band (±2 %, every cycle within
        5 % of both edges).
    """

    point: dict[str, float]
    seed: int
    min_radius_mm: float
    max_radius_mm: float
    peak_T_C: float
    holds: bool


def designed(scene_dict: Mapping[str, Any], name: str) -> tuple[Scene, Controller]:
    """The scene and its controller ``name``, designed once per worker thread and kept.

    Parameters
    ----------
    scene_dict : mapping
        :func:`plant.scene_to_dict` of the scene.
    name : str
        Controller name (:data:`controllers.CONTROLLER_NAMES`).

    Returns
    -------
    (Scene, Controller)
    """
    if not hasattr(_CACHE, "designed"):
        _CACHE.designed = {}
    cache: dict[tuple[str, str], tuple[Scene, Controller]] = _CACHE.designed
    key = (repr(scene_dict), name)
    if key not in cache:
        if len(cache) >= _KEEP:
            cache.pop(next(iter(cache)))
        scene = load_scene(scene_dict)
        cache[key] = (scene, design_controller(scene, name))
    return cache[key]


def design_task(task: tuple[dict[str, Any], str]) -> None:
    """:func:`designed` of a shipped ``(scene dict, controller name)``: a worker's warm-up.

    :func:`controllers.certify` sends it to every worker of an executor that can warm its
    workers (:meth:`plant.DaskExecutor.warm`) while it designs the controller itself, so the
    workers' imports and designs overlap with the caller's instead of delaying the first runs.

    Parameters
    ----------
    task : (dict, str)
        :func:`plant.scene_to_dict` of the scene and the controller name.
    """
    designed(*task)


def simulate_point(
    scene: Scene,
    controller: Controller,
    point: Mapping[str, float],
    seed: int,
    cycles: int,
    startup_cycles: int = 3,
) -> ClosedLoopResult:
    """The closed-loop run of ``controller`` on the strip ``point`` of ``scene.uncertainty``.

    The one place a point of a set becomes a run: the point is split into plant overrides and
    sensor settings (:meth:`plant.UncertaintySet.split`) and the sensor is built from them.

    Parameters
    ----------
    scene : Scene
        The nominal scene, with the uncertainty set the point belongs to.
    controller : Controller
        Designed on the nominal scene (reset before the run).
    point : mapping of str to float
        Plant override keys and sensor keys (``sensor.noise`` [K RMS], ``sensor.bias`` [K],
        ``sensor.curvature.*``); sensor keys the point leaves out keep the scene's ``[sensor]``.
    seed : int
        Seed of the sensor noise (thermometer and camera, independent streams).
    cycles, startup_cycles : int
        Gait periods in all, and the start-up periods left out of the summary.

    Returns
    -------
    ClosedLoopResult
    """
    assert scene.uncertainty is not None  # certify attaches the set before shipping
    overrides, sensor = scene.uncertainty.split(point)
    # the scene's [sensor] table with the point's sensor values: thermometer and camera
    thermometer, camera = sensor_models(scene, sensor, seed)
    return simulate_closed_loop(
        scene,
        controller,
        plant_overrides=overrides,
        sensor=thermometer,
        curvature_sensor=camera,
        cycles=cycles,
        startup_cycles=startup_cycles,
        spec=GaitSpec.from_scene(scene),
    )


def run_point(
    scene: Scene,
    controller: Controller,
    point: Mapping[str, float],
    seed: int,
    cycles: int,
    startup_cycles: int = 3,
    target_band_mm: tuple[float, float] | None = None,
) -> RunOutcome:
    """The extremes of :func:`simulate_point`'s run.

    Parameters
    ----------
    scene, controller, point, seed, cycles, startup_cycles
        As :func:`simulate_point`.
    target_band_mm : (float, float), optional
        The band ``holds`` judges [mm] (default: the scene's).

    Returns
    -------
    RunOutcome
    """
    result = simulate_point(scene, controller, point, seed, cycles, startup_cycles)
    spec = GaitSpec.from_scene(scene)
    summary = result.summary
    low, high = summary["min_radius_mm"], summary["max_radius_mm"]
    if not (math.isfinite(low) and math.isfinite(high)):
        # no complete cycle after start-up: the extremes of every sample after it
        after = result.t >= startup_cycles * spec.period - 1e-9
        radius = result.radius_mm[after] if np.any(after) else result.radius_mm
        low, high = float(np.min(radius)), float(np.max(radius))
    band = spec.require_band() if target_band_mm is None else target_band_mm
    return RunOutcome(
        point=dict(point),
        seed=seed,
        min_radius_mm=float(low),
        max_radius_mm=float(high),
        peak_T_C=float(summary["peak_T_C"]),
        holds=bool(band_check(summary, band)),
    )


def run_task(task: RunTask) -> RunOutcome:
    """:func:`run_point` of a shipped task (the function executors map).

    Parameters
    ----------
    task : RunTask
        The nominal scene dict, controller name, point, noise seed, cycles and band [mm]; the
        controller is designed once per worker process (:func:`designed`).

    Returns
    -------
    RunOutcome
        The run's radius extremes [mm], peak temperature [°C] and whether it holds the band.
    """
    scene, controller = designed(task.scene, task.controller)
    return run_point(
        scene,
        controller,
        task.point,
        task.seed,
        task.cycles,
        task.startup_cycles,
        task.target_band_mm,
    )
