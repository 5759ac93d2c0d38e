"""Run a scene on the rung the ladder chose: the 1-D model, or the 2-D section model as a Result.

:func:`simulate_ladder` is what :func:`plant.simulate` calls for a scene that declares a strip
geometry beyond the 1-D model (:class:`plant.scene_geometry.StripGeometry`).  It asks
:func:`plant.ladder.decide_model`, then either runs the 1-D model (given as ``one_d``, the plain
:func:`plant.simulate`, so that this module does not import it) on the scene without its geometry,
or runs :func:`plant.fem2d.fem2d_simulate` and reduces it (:func:`result_from_fem2d`).  Either
way ``Result.info["ladder"]`` records the model used and why.  A scene that needs the 2-D model
never falls back to 1-D: without scikit-fem it raises an error naming the ``lcegait[fem]`` extra.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, is_dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .fem2d import Fem2dResult, fem2d_simulate
from .fem2d_mesh import Fem2dSettings, scikit_fem
from .ladder import LadderDecision, decide_model
from .result import Result
from .scene import Scene
from .scene_geometry import StripGeometry

__all__ = [
    "fem2d_settings",
    "require_fem",
    "result_from_fem2d",
    "simulate_ladder",
    "unsupported_2d",
]


def require_fem(reason: str) -> None:
    """Raise :class:`ModuleNotFoundError` naming ``pip install lcegait[fem]`` without scikit-fem.

    Parameters
    ----------
    reason : str
        Why the scene needs the 2-D model, quoted in the message.

    Raises
    ------
    ModuleNotFoundError
        When scikit-fem (the ``lcegait[fem]`` extra) cannot be imported.
    """
    try:
        scikit_fem()
    except ImportError as exc:
        raise ModuleNotFoundError(
            f"this scene needs the 2-D model ({reason}), which needs scikit-fem: "
            "pip install lcegait[fem]"
        ) from exc


def unsupported_2d(scene: Scene) -> list[str]:
    """What in ``scene`` the 2-D section model does not represent (empty: it represents all).

    Parameters
    ----------
    scene : Scene
        The scene.

    Returns
    -------
    list of str
        One phrase per feature the 2-D model leaves out (an ``[initial]`` table, separate face
        ambients, a face with h = inf, contact resistances); empty when it represents the scene.
    """
    env = scene.environment
    out = []
    if scene.initial is not None:
        out.append("[initial] (the 2-D model starts at the ambient)")
    if not env.uniform_ambient:
        out.append("environment.ambient_bottom / ambient_top (one ambient only)")
    if any(math.isinf(h) for h in (env.h_bottom, env.h_top)):
        out.append("a face with h = inf")
    if any(layer.contact_resistance != 0.0 for layer in scene.layers):
        out.append("layers[].contact_resistance")
    return out


def fem2d_settings(scene: Scene) -> Fem2dSettings:
    """The 2-D settings of a scene: its length, end faces, and about 2 elements per thickness.

    At least the default 64 elements along the length (the study's mesh was ~2 per thickness,
    at least 32; its discretisation error on the paper's strip was below 0.001 K).

    Parameters
    ----------
    scene : Scene
        With ``control.strip_length`` [m] (the 2-D rungs are chosen only then).

    Returns
    -------
    Fem2dSettings
        The length [m], elements along it, the end faces' kind and ``h_edge`` [W/(m² K)].
    """
    assert scene.control is not None and scene.control.strip_length is not None
    length = float(scene.control.strip_length)
    ratio = length / float(scene.boundaries[-1])
    return Fem2dSettings(
        length=length,
        elements_along=max(Fem2dSettings.elements_along, round(2 * ratio)),
        edges=scene.geometry.edges,
        h_edge=scene.geometry.h_edge,
    )


def result_from_fem2d(run: Fem2dResult, decision: LadderDecision | None = None) -> Result:
    """A 2-D run as a :class:`plant.Result`.

    Parameters
    ----------
    run : Fem2dResult
        From :func:`plant.fem2d.fem2d_simulate`.
    decision : LadderDecision, optional
        The ladder's choice, recorded in ``info["ladder"]``.

    Returns
    -------
    Result
        ``T_heater`` the mean over the heater's footprint [°C], ``T_max`` the hottest point [°C],
        ``curvature`` the mean over the strip's length [1/m]; ``info`` has ``model = "fem2d"``,
        ``end_deflection_m`` [m], ``chord_curvature`` 8δ/ℓ² [1/m], the curvature profile at the
        last time, the mesh, the settings (as a dict) and wall time.
    """
    length = float(run.info["length_m"])
    info: dict[str, Any] = dict(run.info)
    if is_dataclass(info.get("settings")):
        info["settings"] = asdict(info["settings"])  # plain values: info goes to JSON reports
    info.update(
        end_deflection_m=run.end_deflection.copy(),
        chord_curvature=8.0 * run.end_deflection / length**2,
        profile_x_m=run.profile_x.copy(),
        profile_curvature=run.profile_curvature.copy(),
    )
    if decision is not None:
        info["ladder"] = decision.to_info()
    return Result(
        t=run.t.copy(),
        T_heater=run.T_heater.copy(),
        T_max=run.T_max.copy(),
        curvature=run.curvature.copy(),
        info=info,
    )


def simulate_ladder(
    scene: Scene,
    one_d: Callable[..., Result],
    *,
    times: ArrayLike | None = None,
    **one_d_options: Any,
) -> Result:
    """Simulate a scene on the rung :func:`plant.ladder.decide_model` picks.

    Parameters
    ----------
    scene : Scene
        With a declared geometry (``scene.geometry``).
    one_d : callable
        The 1-D simulation, ``one_d(scene, times=..., **one_d_options) -> Result``
        (:func:`plant.simulate`); it gets the scene without its geometry.
    times : array_like, optional
        Output times [s] (default the scene's grid).
    **one_d_options
        ``n_modes``, ``static_correction``, ``quadrature_points`` of the 1-D model; given with a
        scene that needs the 2-D model they raise :class:`ValueError` (they would be ignored).

    Returns
    -------
    Result
        ``info["ladder"]`` is the decision (:meth:`plant.ladder.LadderDecision.to_info`).

    Raises
    ------
    ValueError
        The scene needs the 2-D model but has something it does not represent, or 1-D options.
    ModuleNotFoundError
        The scene needs the 2-D model and scikit-fem is not installed (``lcegait[fem]``).
    """
    decision = decide_model(scene)
    if decision.model == "1d":
        result = one_d(replace(scene, geometry=StripGeometry()), times=times, **one_d_options)
        result.info["ladder"] = decision.to_info()
        return result
    forced = sorted(k for k, v in one_d_options.items() if v is not None)
    missing = unsupported_2d(scene)
    if forced or missing:
        what = ", ".join(forced + missing)
        raise ValueError(
            f"scene {scene.name!r} needs the 2-D model ({decision.reason}), which does not "
            f"take or represent: {what}"
        )
    require_fem(decision.reason)
    geometry = scene.geometry
    run = fem2d_simulate(
        scene,
        coverage=geometry.coverage,
        trace_width=geometry.trace_width,
        pitch=geometry.pitch,
        settings=fem2d_settings(scene),
        times=None if times is None else np.asarray(times, dtype=float),
    )
    return result_from_fem2d(run, decision)
