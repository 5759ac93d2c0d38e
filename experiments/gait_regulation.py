"""The main job: design gait controllers on the nominal model and test them on mismatched strips.

``lcegait design [SCENE]`` (and ``make demo``) designs, on the bundled ``gait-default`` scene by
default, the open-loop pulsed feedforward, the PI gait and the cycle-to-cycle regulator, simulates
each for 12 cycles on the nominal strip and on the band-tracking mismatch cases, prints one table
per case and saves plots of radius versus time with the band shaded.  The cases, the design and
one run live in :mod:`experiments.cases` (importable from here too).
"""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import plant
from controllers import CONTROLLER_NAMES, GaitSpec, Infeasible
from controllers import design_controllers as named_designs
from controllers.registry import scene_controllers

from .cases import (
    CASES,
    DEFAULT_SCENE,
    METRIC_KEYS,
    Metrics,
    design_controllers,
    metrics,
    run_case,
    run_cases,
    true_overrides,
)

__all__ = [
    "CASES",
    "DEFAULT_SCENE",
    "METRIC_KEYS",
    "check_controller_name",
    "check_controller_names",
    "design_controllers",
    "design_report",
    "run_case",
    "run_main_job",
]


def check_controller_name(name: str) -> str:
    """``name`` if it is one of :data:`controllers.CONTROLLER_NAMES` (``--controller NAME``).

    The one wording of an unknown ``--controller`` for ``lcegait design`` and ``certify``.

    Parameters
    ----------
    name : str
        The value given to ``--controller``.

    Returns
    -------
    str
        ``name``, unchanged.

    Raises
    ------
    ValueError
        ``--controller 'NAME': unknown controller; choose from ...`` (lists the known ones).
    """
    if name not in CONTROLLER_NAMES:
        raise ValueError(
            f"--controller {name!r}: unknown controller; choose from {', '.join(CONTROLLER_NAMES)}"
        )
    return name


def check_controller_names(names: Sequence[str]) -> list[str]:
    """``names`` without repeats, each checked against :data:`controllers.CONTROLLER_NAMES`.

    Parameters
    ----------
    names : sequence of str
        The ``--controller`` values, in the order given.

    Returns
    -------
    list of str
        The names in first-seen order, repeats dropped.

    Raises
    ------
    ValueError
        ``--controller 'NAME': unknown ...`` for the first unknown name
        (:func:`check_controller_name`).
    """
    out: list[str] = []
    for name in names:
        check_controller_name(name)
        if name not in out:
            out.append(name)
    return out


def design_report(
    scene_source: str | Path | Mapping[str, Any] = DEFAULT_SCENE,
    plant_overrides: Mapping[str, float] | None = None,
    sensor: Mapping[str, float] | None = None,
    cycles: int = 12,
    include_mpc: bool = True,
    names: Sequence[str] | None = None,
) -> dict[str, Any]:
    """The JSON object of ``lcegait design --json``.

    ``include_mpc`` adds the CasADi MPC (designed on the nominal scene, about 15 s per run).
    ``names`` (``--controller``, repeatable) evaluates only those controllers of
    :data:`controllers.CONTROLLER_NAMES`, in that order (``mpc`` among them adds the MPC;
    ``include_mpc`` is then ignored).

    Returns
    -------
    dict
        ``{"feasible": True, "controllers": {name: metrics}}`` (names ``feedforward``, ``pi``,
        ``cycle``, ``curvature`` with a curvature sensor, and ``mpc``, or ``names``; each with
        its ``holds`` flag) or, when the band
        cannot be reached, ``{"feasible": False, "reason": ..., "reachable_band_mm": [lo, hi]}``.

    Raises
    ------
    ValueError
        Naming an unknown controller of ``names``.
    """
    scene = plant.load_scene(scene_source)
    if plant_overrides:  # a bad key is an error now, not after the designs
        plant.override(scene, true_overrides(scene, plant_overrides))
    if names is not None:
        chosen = check_controller_names(names)
        include_mpc = "mpc" in chosen
        others = [n for n in chosen if n != "mpc"]
    try:
        # by default every controller the scene can run (the curvature loop with a camera)
        default = list(scene_controllers(scene))
        controllers = named_designs(scene, default if names is None else others)
    except Infeasible as exc:
        lo, hi = exc.reachable_band_mm
        return {
            "feasible": False,
            "reason": exc.reason,
            "reachable_band_mm": [lo, plant.finite_or_none(hi)],
        }
    out: dict[str, Any] = {"feasible": True, "controllers": {}}
    for name, ctl in controllers.items():
        res = run_case(scene, ctl, dict(plant_overrides or {}), dict(sensor or {}), cycles)
        out["controllers"][name] = metrics(res)
    if include_mpc:
        from .optimize import mpc_metrics  # CasADi only when the MPC entry is asked for

        try:
            mpc = mpc_metrics(scene, plant_overrides, sensor, cycles)
        except Infeasible as exc:  # the registry's verdict, as for the other controllers
            lo, hi = exc.reachable_band_mm
            return {
                "feasible": False,
                "reason": exc.reason,
                "reachable_band_mm": [lo, plant.finite_or_none(hi)],
            }
        out["controllers"]["mpc"] = {key: mpc[key] for key in METRIC_KEYS}
    return out


def run_main_job(
    scene_source: str | Path = DEFAULT_SCENE,
    out: str | Path = "out/design",
    cycles: int = 12,
    names: Sequence[str] | None = None,
) -> dict[str, dict[str, Metrics]]:
    """Design the controllers, run every mismatch case, print tables and save plots.

    ``names`` (``--controller``) picks controllers of :data:`controllers.CONTROLLER_NAMES`
    (default: feedforward, PI, cycle regulator, and the curvature loop when the scene has a
    curvature sensor: :func:`controllers.registry.scene_controllers`).
    """
    scene = plant.load_scene(scene_source)
    chosen = None if names is None else check_controller_names(names)
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    controllers = named_designs(scene, scene_controllers(scene) if chosen is None else chosen)
    lo, hi = GaitSpec.from_scene(scene).require_band()

    def title(index: int, case: str) -> str:
        return (
            f"[{index + 1}/{len(CASES)}] {case}  (band {lo:g}-{hi:g} mm, "
            f"{cycles} cycles after 3 start-up cycles)"
        )

    return run_cases(scene, controllers, list(CASES), cycles, folder, title)


if __name__ == "__main__":  # pragma: no cover
    run_main_job(sys.argv[1] if len(sys.argv) > 1 else DEFAULT_SCENE)
