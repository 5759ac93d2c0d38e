"""The grid of a design sweep: override keys, their values per scene, and the scene table.

A grid is either a mapping from override keys to value arrays (their Cartesian product, the
first key varying slowest, as :func:`itertools.product`) or a list of override dicts (one scene
each; a key a dict leaves out keeps the base scene's value).  The keys are those of
:func:`plant.override` plus ``h``, which sets both face coefficients.  Every key, and the
smallest and largest value of each, is checked by :func:`plant.override` itself, so a bad key or
value raises the same :class:`~plant.SceneError` (a :class:`ValueError`) naming the key; the
constraints that couple two keys (both faces insulated, power above ``power_max``) are checked
per scene.  :func:`scene_table` then lays the per-scene values out as arrays.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .batched_modes import require_batchable
from .key_paths import parse_key_path
from .scene import Scene, SceneError, override
from .sweep_curvature import LayerFields

__all__ = ["SceneTable", "grid_columns", "scene_table"]

#: Grid keys that stand for several override keys.
ALIASES: dict[str, tuple[str, ...]] = {"h": ("h_bottom", "h_top")}

Grid = Mapping[str, ArrayLike] | Sequence[Mapping[str, float]]


def _overrides(key: str, value: float) -> dict[str, float]:
    """The :func:`plant.override` changes of one grid key at one value."""
    return {name: value for name in ALIASES.get(key, (key,))}


def _base_value(base: Scene, key: str) -> float:
    """The value ``key`` (a valid grid key) has in the base scene; NaN where it has none.

    ``h`` has one only when both faces share it; ``power_max`` only when the scene sets it.
    """
    env = base.environment
    if key == "h":
        return env.h_bottom if env.h_bottom == env.h_top else np.nan
    if key in ("h_bottom", "h_top", "ambient"):
        return float(getattr(env, key))
    if key == "power":
        return base.heater.power
    if key == "power_max":
        limit = None if base.control is None else base.control.power_max
        return np.nan if limit is None else limit
    _, index, attr = parse_key_path(key)
    if attr == "shrink_shift":
        return 0.0
    if attr == "shrink_scale":
        return 1.0
    return float(getattr(base.layers[int(index)], str(attr)))


# grid keys coupled by power <= power_max: with both in the grid, each is checked alone against
# a partner that cannot break the coupling, which _check_coupled then checks per scene
_COUPLED = {"power": "power_max", "power_max": "power"}


def _partner(base: Scene, key: str, value: float, keys: frozenset[str]) -> dict[str, float]:
    """The partner override that lets ``key`` = ``value`` be checked on its own."""
    other = _COUPLED.get(key)
    if other is None or other not in keys:
        return {}
    if key == "power":
        limit = None if base.control is None else base.control.power_max
        return {} if limit is None else {other: max(value, limit)}
    return {other: min(value, base.heater.power)}


def _check_key(
    base: Scene, key: str, values: NDArray[np.float64], keys: frozenset[str] = frozenset()
) -> None:
    """Raise a ValueError naming ``key`` if it is no override key or a value is out of range.

    ``keys`` are all the grid's keys (a coupled partner among them is checked per scene).
    """
    if not isinstance(key, str):
        raise ValueError(f"grid key {key!r}: expected a string such as 'layers.1.thickness'")
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        raise ValueError(
            f"grid key {key!r}: value {float(values[bad[0]])!r} (scene {int(bad[0])}) is not finite"
        )
    for value in sorted({float(values.min()), float(values.max())}):
        try:
            changed = override(base, _overrides(key, value) | _partner(base, key, value, keys))
        except SceneError as exc:
            also = "; a sweep also takes h (both faces)" if "unknown override" in str(exc) else ""
            raise ValueError(f"grid key {key!r} = {value!r}: {exc}{also}") from None
        try:
            require_batchable(changed)  # a contact resistance or a second ambient
        except ValueError as exc:
            raise ValueError(f"grid key {key!r} = {value!r}: {exc}") from None


def _product(grid: Mapping[str, ArrayLike]) -> dict[str, NDArray[np.float64]]:
    """Columns of the Cartesian product of the grid's value arrays (first key slowest)."""
    axes: dict[str, NDArray[np.float64]] = {}
    for key, raw in grid.items():
        try:
            given = np.asarray(raw)
            if given.dtype.kind not in "iuf":  # bool, str, object: not a value in the key's unit
                raise TypeError
            values = np.atleast_1d(given.astype(float))
        except (TypeError, ValueError):
            raise ValueError(f"grid key {key!r}: expected numbers, got {raw!r}") from None
        if values.ndim != 1 or values.size == 0:
            raise ValueError(f"grid key {key!r}: expected a non-empty 1-D array of values")
        axes[key] = values
    mesh = np.meshgrid(*axes.values(), indexing="ij") if axes else []
    return {key: m.ravel() for key, m in zip(axes, mesh, strict=True)}


def _rows(base: Scene, grid: Sequence[Mapping[str, float]]) -> dict[str, NDArray[np.float64]]:
    """Columns of a list of override dicts (a missing key keeps the base scene's value)."""
    if len(grid) == 0:
        raise ValueError("grid: the list of override dicts is empty")
    keys: dict[str, None] = {}
    for i, changes in enumerate(grid):
        if not isinstance(changes, Mapping):
            raise ValueError(f"grid[{i}]: expected a dict of overrides, got {changes!r}")
        keys.update(dict.fromkeys(changes))
    _refuse_mixed_aliases(grid, keys)
    columns: dict[str, NDArray[np.float64]] = {}
    for key in keys:
        missing = np.array([key not in row for row in grid])
        values = np.array([_row_value(row, key, i) for i, row in enumerate(grid)])
        # before the key is read from the base scene
        _check_key(base, key, values[~missing], frozenset(keys))
        if np.any(missing):
            values[missing] = _base_value(base, key)
            if np.isnan(values[missing][0]):
                raise ValueError(
                    f"grid[{int(np.flatnonzero(missing)[0])}]: no value for {key!r}, and the "
                    "base scene has none to keep"
                )
        columns[key] = values
    return columns


def _refuse_mixed_aliases(grid: Sequence[Mapping[str, float]], keys: Mapping[str, None]) -> None:
    """A list grid may not use ``h`` in one dict and ``h_top``/``h_bottom`` in another.

    Every key is a column, and a dict without it keeps the base value: ``h`` there and
    ``h_top`` elsewhere would give a scene two values of one face.
    """
    for alias, names in ALIASES.items():
        if alias not in keys:
            continue
        for name in names:
            if name not in keys:
                continue
            first = next(i for i, row in enumerate(grid) if alias in row)
            other = next(i for i, row in enumerate(grid) if name in row)
            where = f"grid[{first}]" if first == other else f"grid[{first}] and grid[{other}]"
            raise ValueError(
                f"grid keys {alias!r} and {name!r} both set {name!r} ({where}); in a list of "
                f"dicts use {alias!r} or {', '.join(map(repr, names))} throughout, a dict without "
                "a key keeps the base value"
            )


def _row_value(row: Mapping[str, float], key: str, index: int) -> float:
    """``row[key]`` as a float (NaN if absent); ValueError naming the row and key."""
    if key not in row:
        return np.nan
    value = row[key]
    if isinstance(value, bool | str | bytes):  # float() would read True or "10"
        raise ValueError(f"grid[{index}][{key!r}]: expected a number, got {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ValueError(f"grid[{index}][{key!r}]: expected a number, got {value!r}") from None


def grid_columns(base: Scene, grid: Grid) -> dict[str, NDArray[np.float64]]:
    """The per-scene values of every grid key, checked.

    Parameters
    ----------
    base : Scene
        The scene every grid point overrides.
    grid : mapping of str to array_like, or sequence of mapping
        Value arrays per key (Cartesian product) or one override dict per scene.

    Returns
    -------
    dict of str to ndarray
        One 1-D array per key, all of the same length (the number of scenes), in key order.

    Raises
    ------
    ValueError
        Naming the key: not an override key, a value :func:`plant.override` rejects, a key
        given twice (``h`` with ``h_top``), or a coupled constraint broken in some scene.
    """
    if isinstance(grid, Mapping):
        columns = _product(grid)
    elif isinstance(grid, Sequence) and not isinstance(grid, str | bytes):
        columns = _rows(base, grid)
    else:
        raise ValueError(f"grid: expected a dict of value arrays or a list of dicts, got {grid!r}")
    targets: dict[str, str] = {}
    for key, values in columns.items():
        _check_key(base, key, values, frozenset(columns))
        for name in ALIASES.get(key, (key,)):
            if name in targets:
                raise ValueError(f"grid keys {targets[name]!r} and {key!r} both set {name!r}")
            targets[name] = key
    _check_coupled(base, columns)
    return columns


def _column(base: Scene, columns: Mapping[str, NDArray[np.float64]], name: str) -> Any:
    """The per-scene values of override key ``name`` (from its key or alias, else the base)."""
    for key, values in columns.items():
        if name in ALIASES.get(key, (key,)):
            return values
    return _base_value(base, name)


def _check_coupled(base: Scene, columns: Mapping[str, NDArray[np.float64]]) -> None:
    """Constraints that couple two keys, per scene: one face must lose heat; power ≤ power_max."""
    insulated = np.flatnonzero(
        (np.asarray(_column(base, columns, "h_bottom")) == 0.0)
        & (np.asarray(_column(base, columns, "h_top")) == 0.0)
    )
    if insulated.size:
        raise ValueError(
            f"grid scene {int(insulated[0])}: h_bottom = h_top = 0 (keys "
            f"{', '.join(k for k in columns if k in ('h', 'h_top', 'h_bottom'))}): both faces "
            "insulated, the thermal plant is singular"
        )
    if base.control is None and "power_max" not in columns:
        return
    power, limit = np.broadcast_arrays(
        _column(base, columns, "power"), _column(base, columns, "power_max")
    )
    over = np.flatnonzero(np.atleast_1d(power > limit * (1 + 1e-12)))
    if over.size:
        raise ValueError(
            f"grid scene {int(over[0])}: power above power_max (keys power, power_max): "
            "control.power_max must be at least heater.power"
        )


@dataclass(frozen=True)
class SceneTable:
    """The per-scene values of a sweep as arrays (the base scene fills what the grid leaves).

    Attributes
    ----------
    base : Scene
    fields : LayerFields
        Layer values, shape (S, L) each.
    h_bottom, h_top, ambient, power : ndarray, shape (S,)
        [W/(m² K)], [W/(m² K)], [°C], [W].
    """

    base: Scene
    fields: LayerFields
    h_bottom: NDArray[np.float64]
    h_top: NDArray[np.float64]
    ambient: NDArray[np.float64]
    power: NDArray[np.float64]

    def __len__(self) -> int:
        return int(self.power.size)

    def take(self, rows: slice) -> SceneTable:
        """The table of scenes ``rows``.

        Parameters
        ----------
        rows : slice
            Which scenes.

        Returns
        -------
        SceneTable
            The same columns (their units) for those scenes.
        """
        return SceneTable(
            self.base,
            self.fields.take(rows),
            self.h_bottom[rows],
            self.h_top[rows],
            self.ambient[rows],
            self.power[rows],
        )


def scene_table(base: Scene, columns: Mapping[str, NDArray[np.float64]]) -> SceneTable:
    """Per-scene arrays of everything the sweep's physics reads.

    Parameters
    ----------
    base : Scene
    columns : mapping of str to ndarray
        From :func:`grid_columns`.

    Returns
    -------
    SceneTable
    """
    n = len(next(iter(columns.values()))) if columns else 1
    names = LayerFields.__dataclass_fields__
    layer = {
        attr: np.tile(
            [_base_value(base, f"layers.{i}.{attr}") for i in range(len(base.layers))], (n, 1)
        )
        for attr in names
    }
    for key, values in columns.items():
        parts = parse_key_path(key)
        if parts[0] == "layers":
            _, index, attr = parts
            layer[str(attr)][:, int(index)] = values

    def scalar(name: str) -> NDArray[np.float64]:
        return np.broadcast_to(np.asarray(_column(base, columns, name), dtype=float), (n,)).copy()

    return SceneTable(
        base,
        LayerFields(**layer),
        scalar("h_bottom"),
        scalar("h_top"),
        scalar("ambient"),
        scalar("power"),
    )
