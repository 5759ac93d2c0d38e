"""A 2-D finite-element model of the strip's length × thickness section (``lcegait[fem]``).

What the 1-D Wiener model assumes away: a heater of finite extent (a centred patch or a
serpentine), heat lost through the ends, and a strip that bends with end effects, in plane stress
or in plane strain.  :func:`fem2d_simulate` runs a scene through

- transient heat conduction in the section (:mod:`plant.fem2d_thermal`: bilinear elements on a
  mesh graded toward the heater, :mod:`plant.fem2d_mesh`; backward Euler or BDF2), and
- 2-D thermo-elasticity with the layers' eigenstrain (:mod:`plant.fem2d_elastic`: biquadratic
  elements) at every output time,

and returns the heater temperature (mean over the footprint), the hottest temperature, the mean
curvature over the length, the end deflection, and the curvature along the strip at the last
output.  scikit-fem is imported only inside the functions that assemble; ``import plant`` does not
load it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .drive import schedule_segments
from .fem2d_mesh import (
    Fem2dSettings,
    HeaterPattern,
    heater_footprint,
    node_lines,
    scikit_fem,
    strip_length,
)
from .scene import Scene, load_scene

__all__ = ["Fem2dResult", "fem2d_simulate", "fem2d_steady"]


@dataclass
class Fem2dResult:
    """Time series of one 2-D run.

    Attributes
    ----------
    t : ndarray
        Output times [s].
    T_heater : ndarray
        Mean temperature over the heater's footprint [°C].
    T_max : ndarray
        Hottest temperature in the section [°C] (at a node).
    curvature : ndarray
        Mean curvature over the strip's length [1/m], positive toward the top face.
    end_deflection : ndarray
        Rise of the ends over the mid-length tangent (small-rotation theory) [m].
    profile_x : ndarray
        Element centres along the strip [m].
    profile_curvature : ndarray
        Curvature along the strip at the last output time [1/m].
    info : dict
        Mesh and step counts, settings, heater footprint, wall time [s].
    """

    t: NDArray[np.float64]
    T_heater: NDArray[np.float64]
    T_max: NDArray[np.float64]
    curvature: NDArray[np.float64]
    end_deflection: NDArray[np.float64]
    profile_x: NDArray[np.float64]
    profile_curvature: NDArray[np.float64]
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def radius_mm(self) -> NDArray[np.float64]:
        """Radius of the mean curvature [mm]; ``inf`` where it is 0."""
        from .curvature import radius_mm

        return radius_mm(self.curvature)


def _drive(scene: Scene, horizon: float) -> tuple[Any, NDArray[np.float64]]:
    """The input u on a step (t0, t1) that does not straddle a switch, and the switch times [s]."""
    starts, levels = schedule_segments(scene.heater.schedule, horizon)

    def drive(t0: float, t1: float) -> float:
        k = int(np.searchsorted(starts, 0.5 * (t0 + t1), side="right")) - 1
        return float(levels[max(k, 0)])

    return drive, starts[1:]


def _systems(scene: Scene, settings: Fem2dSettings, pattern: HeaterPattern) -> tuple[Any, Any, Any]:
    """The section's mesh, thermal system and elastic system."""
    from .fem2d_elastic import elastic_system
    from .fem2d_thermal import thermal_system

    fem, _ = scikit_fem()
    x, z = node_lines(scene, settings, pattern)
    mesh = fem.MeshQuad.init_tensor(x, z)
    return (
        mesh,
        thermal_system(scene, mesh, settings, pattern),
        elastic_system(scene, mesh, settings),
    )


def fem2d_steady(
    scene: Scene | str | dict[str, Any],
    *,
    coverage: float = 1.0,
    trace_width: float | None = None,
    pitch: float | None = None,
    settings: Fem2dSettings | None = None,
    u: float = 1.0,
) -> dict[str, Any]:
    """Steady state of the 2-D section under constant drive ``u`` (one sparse solve).

    Parameters
    ----------
    scene : Scene, str or dict
        As for :func:`fem2d_simulate`.
    coverage, trace_width, pitch : float
        The heater's footprint, as for :func:`fem2d_simulate` ([-], [m], [m]).
    settings : Fem2dSettings, optional
        Mesh and mechanics settings (the time step is not used).
    u : float
        Constant drive as a fraction of the heater power [-].

    Returns
    -------
    dict
        ``T_heater`` [°C] (mean over the footprint), ``T_max`` [°C], ``curvature`` [1/m] (mean
        over the length), ``end_deflection`` [m], ``profile_x`` [m] and ``profile_curvature``
        [1/m].
    """
    from scipy.sparse.linalg import spsolve

    scene = load_scene(scene)
    settings = Fem2dSettings() if settings is None else settings
    _, thermal, elastic = _systems(scene, settings, HeaterPattern(coverage, trace_width, pitch))
    theta = np.asarray(spsolve(thermal.stiffness.tocsc(), u * thermal.load))
    ambient = scene.environment.ambient
    kappa, deflection = elastic.outputs(theta)
    profile_x, profile = elastic.curvature_profile(theta)
    return {
        "T_heater": ambient + float(thermal.heater_mean @ theta),
        "T_max": ambient + float(theta.max()),
        "curvature": kappa,
        "end_deflection": deflection,
        "profile_x": profile_x,
        "profile_curvature": profile,
    }


def fem2d_simulate(
    scene: Scene | str | dict[str, Any],
    *,
    coverage: float = 1.0,
    trace_width: float | None = None,
    pitch: float | None = None,
    settings: Fem2dSettings | None = None,
    times: ArrayLike | None = None,
) -> Fem2dResult:
    """Simulate a scene's strip with the 2-D section model.

    Parameters
    ----------
    scene : Scene, str or dict
        Anything :func:`plant.load_scene` accepts: layers, heater (interface, power, area,
        schedule), environment; the strip length from ``control.strip_length`` unless
        ``settings.length`` gives it.
    coverage : float
        Fraction of the length covered by the centred heater patch (0, 1] [-].
    trace_width, pitch : float, optional
        A serpentine inside the patch: trace width and pitch [m] (both or neither).
    settings : Fem2dSettings, optional
        Mesh, grading, time step and scheme, stress state, Poisson's ratios, end faces.
    times : array_like, optional
        Output times [s], increasing (default the scene's grid).

    Returns
    -------
    Fem2dResult
        The same total heater power as the 1-D model (P at u = 1), concentrated on the
        footprint.
    """
    from .fem2d_thermal import step_times, time_steps

    start = time.perf_counter()
    scene = load_scene(scene)
    settings = Fem2dSettings() if settings is None else settings
    pattern = HeaterPattern(coverage, trace_width, pitch)
    t = scene.simulation.times if times is None else np.asarray(times, dtype=float)
    if t.ndim != 1 or t.size < 1 or t[0] < 0 or np.any(np.diff(t) <= 0):
        raise ValueError("times must be a non-empty increasing array of times >= 0 [s]")
    mesh, thermal, elastic = _systems(scene, settings, pattern)
    drive, switches = _drive(scene, max(float(t[-1]), 1e-9))
    grid, out_index = step_times(t, switches, settings.dt, settings.start_levels)
    ambient = scene.environment.ambient
    n = t.size
    t_heater, t_max, kappa, deflection = (np.empty(n) for _ in range(4))
    wanted = {int(i): j for j, i in enumerate(out_index)}
    theta = np.zeros(mesh.p.shape[1])
    for step, theta in enumerate(time_steps(thermal, grid, drive, settings.scheme, switches)):
        j = wanted.get(step)
        if j is None:
            continue
        t_heater[j] = ambient + float(thermal.heater_mean @ theta)
        t_max[j] = ambient + float(theta.max())
        kappa[j], deflection[j] = elastic.outputs(theta)
    profile_x, profile = elastic.curvature_profile(theta)
    length = strip_length(scene, settings)
    return Fem2dResult(
        t=t,
        T_heater=t_heater,
        T_max=t_max,
        curvature=kappa,
        end_deflection=deflection,
        profile_x=profile_x,
        profile_curvature=profile,
        info={
            "model": "fem2d",
            "length_m": length,
            "footprint_m": heater_footprint(length, pattern).tolist(),
            "elements": [int(np.unique(mesh.p[i]).size - 1) for i in (0, 1)],
            "steps": int(grid.size - 1),
            "settings": settings,
            "wall_time_s": time.perf_counter() - start,
        },
    )
