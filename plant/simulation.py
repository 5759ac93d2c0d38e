""":func:`simulate`: a scene through the smallest plant that meets its tolerance.

This module sits above :mod:`plant.model` (the plant) and :mod:`plant.fidelity` (the choice of
its fidelity): one call computes the output times and the heater's segments once and hands them
to both, and the chosen plant reuses the stack and modes the choice solved for.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .drive import HeaterSegments, simulation_segments
from .fidelity import FidelityChoice, choose_fidelity
from .ladder_run import simulate_ladder
from .result import Result
from .scene import Scene, load_scene

__all__ = ["simulate", "simulate_choice"]


def simulate(
    scene: Scene | str | dict[str, Any],
    *,
    n_modes: int | None = None,
    static_correction: bool | None = None,
    quadrature_points: int | None = None,
    times: ArrayLike | None = None,
) -> Result:
    """Simulate a scene with the modal Wiener model.

    Parameters
    ----------
    scene : Scene, str or dict
        Anything :func:`~plant.scene.load_scene` accepts.
    n_modes : int, optional
        Force the number of modes; by default the smallest that meets the scene's temperature
        tolerance is chosen (see :func:`plant.fidelity.choose_fidelity`).
    static_correction : bool, optional
        Force the static correction on or off (default on).
    quadrature_points : int, optional
        Force the Gauss points across active layers (default chosen from the radius tolerance).
    times : array_like, optional
        Output times [s] (default: ``scene.simulation.times``).

    Returns
    -------
    Result
        ``info`` reports the fidelity used, how it was chosen, the error estimates and the wall
        time.  A scene declaring a strip geometry beyond the 1-D model (``heater.coverage``, a
        serpentine, convective ``environment.edges``) goes through the fidelity ladder
        (:func:`plant.ladder_run.simulate_ladder`): 1-D or the 2-D model, ``info["ladder"]`` says
        which and why.
    """
    start = time.perf_counter()
    scene = load_scene(scene)
    if not scene.geometry.one_d:  # a declared strip geometry: the ladder picks 1-D or 2-D
        return simulate_ladder(
            scene, simulate, times=times, n_modes=n_modes,
            static_correction=static_correction, quadrature_points=quadrature_points,
        )  # fmt: skip
    t = _output_times(scene, times)
    segments = simulation_segments(scene, t)
    choice = choose_fidelity(
        scene,
        times=t,
        n_modes=n_modes,
        static_correction=static_correction,
        quadrature_points=quadrature_points,
        segments=segments,
    )
    result = _run_choice(choice, t, segments, time.perf_counter())
    result.info["wall_time_s"] = time.perf_counter() - start  # the choice included
    return result


def simulate_choice(choice: FidelityChoice, times: ArrayLike | None = None) -> Result:
    """Simulate with an already chosen fidelity (what :func:`simulate` does after choosing).

    Parameters
    ----------
    choice : FidelityChoice
        From :func:`plant.fidelity.choose_fidelity`.
    times : array_like, optional
        Output times [s] (default: the scene's grid).
    """
    start = time.perf_counter()
    t = _output_times(choice.plant.scene, times)
    return _run_choice(choice, t, simulation_segments(choice.plant.scene, t), start)


def _output_times(scene: Scene, times: ArrayLike | None) -> NDArray[np.float64]:
    """The output times [s]: ``times``, or the scene's grid."""
    return scene.simulation.times if times is None else np.asarray(times, dtype=float)


def _run_choice(
    choice: FidelityChoice, t: NDArray[np.float64], segments: HeaterSegments, start: float
) -> Result:
    """The chosen plant's run, its ``info`` merged with the choice's (timed from ``start``)."""
    result = choice.plant.run(segments, t)
    result.info.update(choice.info)
    result.info["wall_time_s"] = time.perf_counter() - start
    return result
