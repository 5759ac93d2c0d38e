"""The model side of calibration: observed quantities of a scene, with a cached thermal part.

The thermal solution depends only on the stack, the convection, the heater and the curvature
nodes' heights, not on the moduli or the shrink curve; :class:`ObservationModel` keeps the last
few thermal solutions (and their responses per schedule) so a fit that moves only the mechanics
builds the modal basis once.  :func:`weighted_residuals` turns model values into the residuals of
:func:`plant.calibrate`; :func:`shrink_curve_starts` derives start curves for a shrink-curve fit
from radius or curvature data.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from itertools import combinations
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .curvature import CurvatureMap, curvature_map
from .drive import schedule_segments
from .model import Plant
from .modes import steady_profile
from .observations import Observation
from .response import modal_outputs
from .scene import Scene, Schedule, ShrinkCurve

__all__ = [
    "KAPPA_FLOOR",
    "ObservationModel",
    "ThermalSolution",
    "shrink_curve_starts",
    "weighted_residuals",
]

KAPPA_FLOOR = 1e-12  # [1/m]: a zero curvature counts as a radius of 1e15 mm (finite residual)


@dataclass
class ThermalSolution:
    """Temperature rises [K] at a plant's output heights, per schedule, for one thermal setup.

    Attributes
    ----------
    plant : Plant
        The modal plant (with static correction) of the setup.
    steady : ndarray, shape (p,)
        Steady rise at every output row under constant heating at ``heater.power`` [K].
    by_schedule : dict
        Per schedule, a table whose first column is the time [s] and the rest the rises [K].
    """

    plant: Plant
    steady: NDArray[np.float64]
    by_schedule: dict[Schedule, NDArray[np.float64]] = field(default_factory=dict)


def _thermal_key(scene: Scene, node_z: NDArray[np.float64]) -> tuple[Any, ...]:
    """Everything the thermal solution depends on (hashable)."""
    layers = tuple(
        (la.thickness, la.conductivity, la.diffusivity, la.contact_resistance)
        for la in scene.layers
    )
    env = scene.environment
    heater = scene.heater
    return (
        layers,
        env.h_bottom,
        env.h_top,
        env.face_ambients,  # the heater-off base state of the plant
        heater.interface,
        heater.power,
        heater.area,
        tuple(node_z.tolist()),
    )


class ObservationModel:
    """Evaluates the observed quantities of a scene; caches the thermal solution.

    Parameters
    ----------
    observations : sequence of Observation
        What :meth:`values` evaluates, in this order.
    n_modes : int
        Modes of the thermal model (with static correction) [-].
    quadrature_points : int
        Gauss points across each active layer [-].
    cache_size : int
        Thermal solutions kept (least recently used dropped first).
    """

    def __init__(
        self,
        observations: Sequence[Observation],
        n_modes: int,
        quadrature_points: int,
        cache_size: int = 16,
    ) -> None:
        self.observations = list(observations)
        self.n_modes = n_modes
        self.quadrature_points = quadrature_points
        self.cache: OrderedDict[tuple[Any, ...], ThermalSolution] = OrderedDict()
        self.cache_size = cache_size
        self.thermal_builds = 0
        self.maps: dict[tuple[Any, ...], CurvatureMap] = {}

    def curvature(self, scene: Scene) -> CurvatureMap:
        """Curvature map of the scene; the quadrature geometry is reused when it is unchanged.

        Parameters
        ----------
        scene : Scene
            The scene at the current parameter values.

        Returns
        -------
        CurvatureMap
            κ [1/m] as a function of the node temperatures [°C].
        """
        layers = scene.layers
        ambient = scene.environment.ambient
        key = (
            tuple((la.thickness, la.modulus, la.is_active) for la in layers),
            ambient,
            self.quadrature_points,
        )
        cmap = self.maps.get(key)
        if cmap is None:
            if len(self.maps) > 64:
                self.maps.clear()
            cmap = curvature_map(layers, ambient, self.quadrature_points)
            self.maps[key] = cmap
        return replace(cmap, layers=tuple(layers))

    def thermal(self, scene: Scene, node_z: NDArray[np.float64]) -> ThermalSolution:
        """The (cached) thermal solution of ``scene`` with curvature nodes at ``node_z`` [m].

        Parameters
        ----------
        scene : Scene
            The scene at the current parameter values (without ``[initial]``).
        node_z : ndarray
            Curvature quadrature node heights [m].

        Returns
        -------
        ThermalSolution
            Its plant, the steady rises [K] and the transients already computed.

        Raises
        ------
        ValueError
            Naming ``initial`` when the scene has an ``[initial]`` table.
        """
        key = _thermal_key(scene, node_z)
        if scene.initial is not None:
            # the observations' transients are rises from the heater-off state
            raise ValueError(
                "initial: calibration observations start from the heater-off steady state; "
                "remove the scene's [initial] table to calibrate it"
            )
        hit = self.cache.get(key)
        if hit is not None:
            self.cache.move_to_end(key)
            return hit
        plant = Plant.build(
            scene,
            n_modes=self.n_modes,
            static_correction=True,
            quadrature_points=self.quadrature_points,
        )
        steady = steady_profile(plant.basis.stack, scene.heater.interface, plant.z_outputs)
        entry = ThermalSolution(plant, steady * scene.heater.flux)
        self.thermal_builds += 1
        self.cache[key] = entry
        if len(self.cache) > self.cache_size:
            self.cache.popitem(last=False)
        return entry

    def values(self, scene: Scene) -> NDArray[np.float64]:
        """Model value of every observation (radius [mm], temperatures [°C], curvature [1/m]).

        Parameters
        ----------
        scene : Scene
            The scene at the current parameter values.

        Returns
        -------
        ndarray
            One value per observation, in the observations' order and units.
        """
        cmap = self.curvature(scene)
        thermal = self.thermal(scene, cmap.z)
        layout = thermal.plant.layout
        out = np.empty(len(self.observations))
        groups: dict[Schedule | None, list[int]] = {}
        for i, obs in enumerate(self.observations):
            key = None if obs.time == "steady" else (obs.schedule or scene.heater.schedule)
            groups.setdefault(key, []).append(i)
        for sched, idx in groups.items():
            if sched is None:
                theta = np.broadcast_to(thermal.steady, (len(idx), thermal.steady.size))
            else:
                times = np.array([float(self.observations[i].time) for i in idx])
                theta = self.transient(thermal, sched, times)
            rows = layout.split(theta + thermal.plant.base_temperature)
            kappa = cmap(rows.nodes) if cmap.z.size else np.zeros(len(idx))
            for row, i in enumerate(idx):
                q = self.observations[i].quantity
                if q == "radius_mm":
                    out[i] = 1e3 / max(abs(float(kappa[row])), KAPPA_FLOOR)
                elif q == "curvature":
                    out[i] = float(kappa[row])
                elif q == "T_heater":
                    out[i] = float(rows.heater[row])
                else:
                    out[i] = float(rows.profile[row].max())
        return out

    @staticmethod
    def transient(
        thermal: ThermalSolution, schedule: Schedule, times: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Rises [K] at every output row at ``times`` [s] under ``schedule`` (cached).

        Parameters
        ----------
        thermal : ThermalSolution
            The scene's thermal solution (its cache of transients is extended).
        schedule : Schedule
            The heater schedule.
        times : ndarray
            Output times [s].

        Returns
        -------
        ndarray
            Rises above the heater-off state [K], shape (len(times), output rows).
        """
        table = thermal.by_schedule.get(schedule)
        if table is None or not np.all(np.isin(times, table[:, 0])):
            plant = thermal.plant
            horizon = max(float(times.max(initial=0.0)), plant.scene.simulation.duration, 1e-9)
            starts, levels = schedule_segments(schedule, horizon * (1 + 1e-9) + 1e-9)
            theta = modal_outputs(
                plant.basis.rates,
                plant.input_gains,
                plant.output_matrix,
                starts,
                levels,
                times,
                feedthrough=plant.feedthrough,
            )
            table = np.column_stack([times, theta])
            thermal.by_schedule[schedule] = table
        rows = [int(np.nonzero(table[:, 0] == t)[0][0]) for t in times]
        return np.asarray(table[rows, 1:])


def weighted_residuals(
    observations: Sequence[Observation], model: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Residual of every observation divided by its sigma [-].

    ``ln(R_model / R_measured) / sigma`` for a radius, ``(model − measured) / sigma`` otherwise.

    Parameters
    ----------
    observations : sequence of Observation
        The data (``value`` in its quantity's unit: [mm], [°C] or [1/m]; ``uncertainty`` the
        resolved 1-σ: relative [-] for a radius, [K] or [1/m] otherwise).
    model : ndarray
        The model's value of each observation, same order and units.

    Returns
    -------
    ndarray
        One weighted residual per observation [-].
    """
    r = np.empty(len(observations))
    for i, obs in enumerate(observations):
        if obs.quantity == "radius_mm":
            r[i] = math.log(model[i] / obs.value) / obs.uncertainty
        else:
            r[i] = (model[i] - obs.value) / obs.uncertainty
    return r


def _strain_points(
    scene: Scene,
    used: Sequence[Observation],
    layer: int,
    end_strain: float,
    n_modes: int,
    quadrature_points: int,
) -> list[tuple[float, float]]:
    """(T_eff [°C], s_req [-]) of every radius/curvature datum (see :func:`shrink_curve_starts`)."""
    cmap = curvature_map(scene.layers, scene.environment.ambient, quadrature_points)
    model = ObservationModel(used, n_modes, quadrature_points)
    thermal = model.thermal(scene, cmap.z)
    layout = thermal.plant.layout
    sel = cmap.layer_of_node == layer
    arm = np.abs(cmap.weights[sel] * (cmap.z[sel] - cmap.section.neutral_axis))
    unit_layers = tuple(
        replace(
            la,
            shrink_strain=ShrinkCurve((0.0, 1.0), (1.0, 1.0)) if i == layer else None,
            thermal_expansion=0.0,
        )
        for i, la in enumerate(scene.layers)
    )
    unit_map = curvature_map(unit_layers, 0.0, quadrature_points)
    kappa_unit = abs(float(unit_map(np.zeros((1, unit_map.z.size)))[0]))
    points: list[tuple[float, float]] = []
    for o in used:
        if o.time == "steady":
            theta = thermal.steady
        else:
            sched = o.schedule or scene.heater.schedule
            theta = model.transient(thermal, sched, np.array([float(o.time)]))[0]
        nodes = layout.split(theta + thermal.plant.base_temperature).nodes[sel]
        t_eff = float(np.sum(nodes * arm) / np.sum(arm))
        kappa = 1e3 / o.value if o.quantity == "radius_mm" else abs(o.value)
        points.append((t_eff, min(kappa / kappa_unit, end_strain)))
    return points


def _start_curve(
    points: Sequence[tuple[float, float]],
    chosen: tuple[int, ...],
    t_lo: float,
    end_temperature: float,
    end_strain: float,
) -> ShrinkCurve | None:
    """The start curve with its knees on ``points[chosen]`` (None if two knees coincide)."""
    temps = [float(points[i][0]) for i in chosen]
    strains = [float(v) for v in np.maximum.accumulate([points[i][1] for i in chosen])]
    if len(set(temps)) < len(temps):
        return None
    if not chosen:
        onset = t_lo + 0.25 * (end_temperature - t_lo)
    else:
        lo_t, lo_s = points[0] if chosen[0] > 0 else (t_lo, 0.0)
        hi_t, hi_s = temps[0], strains[0]
        slope = (hi_s - lo_s) / (hi_t - lo_t) if hi_t > lo_t and hi_s > lo_s else 0.0
        onset = lo_t - lo_s / slope if slope > 0 else 0.5 * (t_lo + hi_t)
        onset = float(min(max(onset, t_lo + 0.01 * (hi_t - t_lo)), hi_t - 0.01 * (hi_t - t_lo)))
    return ShrinkCurve((t_lo, onset, *temps, end_temperature), (0.0, 0.0, *strains, end_strain))


def shrink_curve_starts(
    scene: Scene,
    observations: Sequence[Observation],
    n_knees: int = 2,
    *,
    layer: int | None = None,
    lower_temperature: float | None = None,
    end_temperature: float = 100.0,
    end_strain: float = 0.24,
    n_modes: int = 30,
    quadrature_points: int = 16,
    limit: int = 30,
) -> list[ShrinkCurve]:
    """Data-driven start curves for a shrink-curve fit to radius or curvature data.

    The thermal solution does not depend on the shrink curve, so every radius/curvature datum
    gives a point (T_eff, s_req): the moment-weighted mean temperature of the shrinking layer
    [°C] and the uniform strain that would produce the measured curvature [-].  Each start puts
    the ``n_knees`` knees on a different choice of these points (at most ``limit`` choices, in
    lexicographic order) and extrapolates the onset from the lowest points.

    Parameters
    ----------
    scene : Scene
        The scene whose thermal solution is used.
    observations : sequence of Observation
        Only ``radius_mm`` and ``curvature`` data are used.
    n_knees : int
        Interior knees of every start curve.
    layer : int, optional
        Index of the shrinking layer (default: the only layer with a shrink curve).
    lower_temperature, end_temperature, end_strain : float
        As in :class:`plant.ShrinkCurveParameters` [°C], [°C], [-].
    n_modes, quadrature_points : int
        Thermal fidelity [-].
    limit : int
        Largest number of starts returned.

    Returns
    -------
    list of ShrinkCurve
        Monotone curves ``(T_lo, 0), (T_onset, 0), knees…, (end_temperature, end_strain)``.
    """
    if layer is None:
        idx = [i for i, la in enumerate(scene.layers) if la.shrink_strain is not None]
        if len(idx) != 1:
            raise ValueError(f"shrink_curve_starts: {len(idx)} layers have a shrink curve")
        layer = idx[0]
    t_lo = scene.environment.ambient if lower_temperature is None else float(lower_temperature)
    used = [o for o in observations if o.quantity in ("radius_mm", "curvature")]
    if not used:
        return []
    points = _strain_points(scene, used, layer, end_strain, n_modes, quadrature_points)
    points = sorted(p for p in points if t_lo < p[0] < end_temperature)
    out: list[ShrinkCurve] = []
    for chosen in combinations(range(len(points)), n_knees):
        if len(out) >= limit:
            break
        curve = _start_curve(points, chosen, t_lo, end_temperature, end_strain)
        if curve is not None:
            out.append(curve)
    return out
