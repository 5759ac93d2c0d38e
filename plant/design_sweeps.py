"""Design sweeps: steady state and response time of many scenes, vectorised across scenes.

``design_sweep(base, grid)`` gives, for every scene of a grid of overrides of ``base``, what the
per-scene path gives —

    plant = Plant.build(override(base, changes))           # 8 modes, static correction, 4 points
    steady = plant.steady()                                  # exact steady profile
    steady_T_heater_C = steady["T_heater"]
    steady_radius_mm = radius_mm(steady["curvature"])
    response_time_s = response_time(plant)                   # 80 % of the steady curvature

— without building a scene or a plant per grid point: the eigenvalues of all stacks are refined
together (:mod:`plant.batched_modes`), the steady profile is the series-resistance closed form,
the curvature map has per-scene nodes and shared strain tables (:mod:`plant.sweep_curvature`),
and the response time is the same scan-then-root search run for all scenes at once
(:mod:`plant.sweep_response`).  docs/sweeps.md describes it; tests/test_design_sweep.py checks
every column against the per-scene path to 1e-9 relative (for response times far below the
slowest time constant, to the per-scene root search's own tolerance, 1e-12 of its horizon).
"""

from __future__ import annotations

import csv
import io
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np
from numpy.typing import NDArray

from .batched_modes import StackBatch, batched_basis, batched_steady_profile, require_batchable
from .curvature import radius_mm
from .executors import Executor
from .jsonable import jsonable
from .scene import Scene, load_scene, scene_to_dict
from .sweep_curvature import node_curvature
from .sweep_grid import Grid, SceneTable, grid_columns, scene_table
from .sweep_response import HeatingResponse, response_times

__all__ = ["RESULT_COLUMNS", "DesignSweep", "design_sweep", "sweep_chunk", "sweep_table"]

#: The computed columns of a design sweep, after the grid keys.
RESULT_COLUMNS = ("steady_T_heater_C", "steady_radius_mm", "response_time_s")

# Scenes evaluated together (bounds the work arrays; larger chunks gain little)
_CHUNK = 2048


@dataclass(frozen=True)
class DesignSweep:
    """The columns of a design sweep: one row per scene.

    Attributes
    ----------
    keys : tuple of str
        The grid keys, in grid order.
    columns : dict of str to ndarray
        Every grid key's values, then ``steady_T_heater_C`` [°C], ``steady_radius_mm`` [mm]
        (``inf`` where the steady curvature is 0) and ``response_time_s`` [s] (NaN where nothing
        responds), each of shape (S,).
    n_modes : int
        Modes of the per-scene plant the response time matches (with static correction).
    """

    keys: tuple[str, ...]
    columns: dict[str, NDArray[np.float64]]
    n_modes: int

    def __len__(self) -> int:
        return int(self.columns[RESULT_COLUMNS[0]].size)

    def __getitem__(self, key: str) -> NDArray[np.float64]:
        return self.columns[key]

    def to_dict(self) -> dict[str, Any]:
        """The columns as JSON-ready lists (``inf`` and NaN become ``None``).

        Returns
        -------
        dict
            Column name -> list of values (units in the column names).
        """
        out: dict[str, Any] = jsonable(self.columns)
        return out

    def to_csv(self, target: str | Path | TextIO) -> None:
        """Write the columns as CSV (header row of column names; ``inf``/``nan`` as such).

        Parameters
        ----------
        target : str, Path or text stream
            A file path, or an open text stream to write to.
        """
        if isinstance(target, str | Path):
            with Path(target).open("w", encoding="utf-8", newline="") as stream:
                self._write_csv(stream)
        else:
            self._write_csv(target)

    def _write_csv(self, stream: TextIO) -> None:
        writer = csv.writer(stream, lineterminator="\n")
        writer.writerow(list(self.columns))
        for row in zip(*(col.tolist() for col in self.columns.values()), strict=True):
            writer.writerow([repr(float(v)) for v in row])

    def csv_text(self) -> str:
        """The CSV of :meth:`to_csv` as a string.

        Returns
        -------
        str
            A header row and one row per scene.
        """
        buffer = io.StringIO()
        self._write_csv(buffer)
        return buffer.getvalue()


def sweep_table(
    table: SceneTable, n_modes: int = 8, fraction: float = 0.8, quadrature_points: int = 4
) -> dict[str, NDArray[np.float64]]:
    """The computed columns (:data:`RESULT_COLUMNS`) of every scene of a table.

    Parameters
    ----------
    table : SceneTable
        Per-scene values (:func:`plant.sweep_grid.scene_table`).
    n_modes : int
        Modes of the per-scene plant the response time matches (``Plant.build`` default 8).
    fraction : float
        Fraction of the steady curvature that defines the response time.
    quadrature_points : int
        Gauss points across each active layer (``Plant.build`` default 4).

    Returns
    -------
    dict of str to ndarray
        ``steady_T_heater_C`` [°C], ``steady_radius_mm`` [mm], ``response_time_s`` [s].
    """
    base, fields = table.base, table.fields
    batch = StackBatch(
        fields.thickness, fields.conductivity, fields.diffusivity, table.h_bottom, table.h_top
    )
    basis = batched_basis(batch, n_modes)
    cmap = node_curvature(base.layers, fields, table.ambient, quadrature_points)
    # the heater plane belongs to the layer above it (the top face to the top layer)
    interface = base.heater.interface
    heater_layer = min(interface, batch.n_layers - 1)
    edges = batch.boundaries
    heater_local = (edges[:, interface] - edges[:, heater_layer])[:, None]
    heater_shape = basis.shapes([heater_layer], heater_local)[:, 0, :]  # (S, n)
    node_shapes = basis.shapes(cmap.node_layer, cmap.local)  # (S, J, n)
    theta_heater = batched_steady_profile(batch, interface, [heater_layer], heater_local)[:, 0]
    theta_nodes = batched_steady_profile(batch, interface, cmap.node_layer, cmap.local)
    area = base.heater.area
    flux = table.power / area
    steady_nodes = theta_nodes * flux[:, None] + table.ambient[:, None]
    steady_kappa = cmap(steady_nodes[:, None, :])[:, 0]
    per_watt = table.power[:, None, None] / area
    response = HeatingResponse(
        rates=basis.rates,
        transient=per_watt * node_shapes * (heater_shape / basis.rates)[:, None, :],
        steady=theta_nodes * per_watt[:, :, 0],
        ambient=table.ambient,
    )
    return {
        "steady_T_heater_C": theta_heater * flux + table.ambient,
        "steady_radius_mm": radius_mm(steady_kappa),
        "response_time_s": response_times(response, cmap, fraction * np.abs(steady_kappa)),
    }


def design_sweep(
    base: Scene | str | Mapping[str, Any],
    grid: Grid,
    executor: Executor | None = None,
    *,
    n_modes: int = 8,
    fraction: float = 0.8,
    progress: Callable[[int, int], None] | None = None,
) -> DesignSweep:
    """Steady heater temperature, steady radius and response time over a grid of scenes.

    Parameters
    ----------
    base : Scene, str or dict
        The scene every grid point overrides (anything :func:`plant.load_scene` accepts).
    grid : mapping of str to array_like, or sequence of mapping
        Override keys (``layers.N.KEY``, ``h_top``, ``h_bottom``, ``h`` for both faces,
        ``ambient``, ``power``, ``power_max``; see :func:`plant.override`) to value arrays, whose
        Cartesian product is swept (the first key varies slowest); or a list of override dicts,
        one scene each (a key a dict leaves out keeps the base value).
    executor : Executor, optional
        Where the chunks of scenes run (:mod:`plant.executors`: processes, a Dask cluster);
        default: serially in this process.  Every executor gives the same columns bit for bit
        (the chunks are the same, each evaluated by the same function).
    n_modes : int
        Modes of the per-scene plant whose response time is matched (``Plant.build`` default:
        8, with static correction).
    fraction : float
        Fraction of the steady curvature defining the response time (0.8: the seed paper's).
    progress : callable, optional
        ``progress(done, total)`` after every chunk of scenes (scenes done, scenes in all).

    Returns
    -------
    DesignSweep
        Every grid key's values and the :data:`RESULT_COLUMNS`, one row per scene; each equals
        the per-scene path (``Plant.build``, ``Plant.steady``, :func:`plant.response_time`) to
        1e-9 relative, or the response time to the per-scene root tolerance (1e-12 of 40 slowest
        time constants) where that is larger.

    Raises
    ------
    ValueError
        Naming the grid key: unknown key, bad value, conflicting keys (see
        :func:`plant.sweep_grid.grid_columns`); or a bad ``n_modes``/``fraction``.
    """
    if not 0.0 < fraction < 1.0:
        raise ValueError(f"fraction must lie in (0, 1), got {fraction!r}")
    if n_modes < 1:
        raise ValueError(f"n_modes must be >= 1, got {n_modes}")
    scene = load_scene(base)
    require_batchable(scene)
    columns = grid_columns(scene, grid)
    table = scene_table(scene, columns)
    total = len(table)
    parts: list[dict[str, NDArray[np.float64]]] = []
    if executor is None:
        for lo in range(0, total, _CHUNK):
            parts.append(sweep_table(table.take(slice(lo, lo + _CHUNK)), n_modes, fraction))
            if progress is not None:
                progress(min(lo + _CHUNK, total), total)
    else:
        parts = _sweep_through(executor, scene, columns, total, (n_modes, fraction), progress)
    out = dict(columns)
    for name in RESULT_COLUMNS:
        out[name] = np.concatenate([p[name] for p in parts])
    return DesignSweep(tuple(columns), out, n_modes)


# one chunk shipped to an executor: (scene dict, its grid columns, n_modes, fraction)
_SweepTask = tuple[dict[str, Any], dict[str, NDArray[np.float64]], int, float]


def sweep_chunk(task: _SweepTask) -> dict[str, NDArray[np.float64]]:
    """The :data:`RESULT_COLUMNS` of one chunk of scenes (what an executor's worker runs).

    Parameters
    ----------
    task : tuple
        ``(scene dict, grid columns of the chunk, n_modes, fraction)``; the scene dict is
        :func:`plant.scene_to_dict` of the base scene.

    Returns
    -------
    dict of str to ndarray
        As :func:`sweep_table`.
    """
    scene_dict, columns, n_modes, fraction = task
    scene = load_scene(scene_dict)
    return sweep_table(scene_table(scene, columns), n_modes, fraction)


def _sweep_through(
    executor: Executor,
    scene: Scene,
    columns: Mapping[str, NDArray[np.float64]],
    total: int,
    settings: tuple[int, float],
    progress: Callable[[int, int], None] | None,
) -> list[dict[str, NDArray[np.float64]]]:
    """The serial loop's chunks (same boundaries, so the same numbers) mapped by ``executor``."""
    data = scene_to_dict(scene)
    tasks: list[_SweepTask] = [
        (data, {k: v[lo : lo + _CHUNK] for k, v in columns.items()}, *settings)
        for lo in range(0, total, _CHUNK)
    ]

    def scenes_done(done: int, _: int) -> None:
        if progress is not None:  # every chunk but the last holds _CHUNK scenes
            progress(min(done * _CHUNK, total), total)

    return executor.map(sweep_chunk, tasks, progress=scenes_done if progress else None)
