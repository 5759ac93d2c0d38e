"""What the fidelity choice reuses between calls: the schedule-independent data of a problem.

A *thermal problem* is everything about a scene except its schedule, its horizon, output spacing
and tolerance, its name and its control and uncertainty tables: the layers, the environment, the
heater's geometry and power, and any other scene data (:func:`thermal_key` walks the scene's
dataclasses generically, so a field added to the scene later is part of the key without a change
here).  For one thermal problem :func:`thermal_problem` keeps, computed on first use:

- the candidate pools of modes (:func:`plant.modes.modal_basis`, shared by all problems on the
  same :class:`~plant.modes.ThermalStack`),
- the plants of up to 32 modes the choice builds (modes, static correction, Gauss points; the
  last 8 used) and the schedule-independent terms of their radius bounds
  (:class:`plant.radius_bound.NodeTerms`),
- the node data of the quadrature check (:func:`plant.quadrature_check.quadrature_nodes`: the
  curvature map, the pool's mode shapes, the steady rise, the base state and the initial rise at
  the Gauss nodes of each count, and the pool's initial modal state) and, per checked model
  (modes, static correction), its design columns (:class:`plant.quadrature_check.CheckNodes`),
- the initial state's error terms (:class:`plant.modal_error.InitialError`), the modes and
  exact steady rise at the heater plane (:func:`plant.modal_error.heater_data`) and the
  ``T_max`` search bound of each cached plant (:func:`plant.model.tmax_search_bound`).

A scene that starts on its schedule's orbit (``[initial] orbit = true``) has the schedule in its
key: the start of the orbit depends on it.

The cache holds at most :data:`CACHE_SIZE` problems (least recently used dropped first) and is
keyed by the exact values (no hash of them), so a result is never taken from another problem.
"""

from __future__ import annotations

import dataclasses
import threading
import weakref
from collections import OrderedDict
from collections.abc import Callable, Hashable
from typing import Any, Generic, TypeVar

import numpy as np
from numpy.typing import NDArray

from .modal_error import InitialError, heater_data
from .model import Plant, tmax_search_bound
from .modes import ModalBasis, ThermalStack, modal_basis
from .quadrature_check import CheckNodes, PoolNodes, quadrature_nodes
from .radius_bound import NodeTerms
from .scene import Scene

__all__ = [
    "CACHE_SIZE",
    "ThermalProblem",
    "clear_fidelity_cache",
    "fidelity_cache_info",
    "thermal_key",
    "thermal_problem",
]

#: Thermal problems kept (least recently used dropped first).
CACHE_SIZE = 64
# memory: a plant of N ≤ 32 modes holds at most about 400 × 32 output-matrix entries (100 kB)
_PLANTS_PER_PROBLEM = 8
_PLANT_MODES_KEPT = 32  # larger plants (the radius search's) are built again when needed
_NODES_PER_PROBLEM = 16
_POOLS_KEPT = 64

# Scene data that is not part of the thermal problem (paths of dataclass field names).
_NOT_THERMAL: frozenset[tuple[str, ...]] = frozenset(
    {
        ("name",),
        ("control",),
        ("uncertainty",),
        ("heater", "schedule"),
        ("simulation", "duration"),
        ("simulation", "dt"),
        ("simulation", "tolerance"),
    }
)

K = TypeVar("K", bound=Hashable)
V = TypeVar("V")


class _Lru(Generic[K, V]):
    """A bounded least-recently-used map with hit and miss counts (thread-safe)."""

    def __init__(self, size: int) -> None:
        self.size = size
        self.items: OrderedDict[K, V] = OrderedDict()
        self.hits = 0
        self.misses = 0
        self.lock = threading.Lock()

    def get(self, key: K, make: Callable[[], V]) -> V:
        """The value of ``key``, made (and stored) on a miss."""
        with self.lock:
            if key in self.items:
                self.items.move_to_end(key)
                self.hits += 1
                return self.items[key]
            self.misses += 1
        value = make()  # outside the lock: making may take milliseconds
        with self.lock:
            self.items[key] = value
            self.items.move_to_end(key)
            while len(self.items) > self.size:
                self.items.popitem(last=False)
        return value

    def clear(self) -> None:
        """Drop every entry and reset the counts."""
        with self.lock:
            self.items.clear()
            self.hits = self.misses = 0


def _canonical(value: Any, path: tuple[str, ...]) -> Hashable:
    """A hashable, exact image of ``value`` with the non-thermal fields left out."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return (
            type(value).__qualname__,
            tuple(
                (f.name, _canonical(getattr(value, f.name), (*path, f.name)))
                for f in dataclasses.fields(value)
                if (*path, f.name) not in _NOT_THERMAL
            ),
        )
    if isinstance(value, np.ndarray):
        return ("ndarray", value.dtype.str, value.shape, value.tobytes())
    if isinstance(value, tuple | list):
        return tuple(_canonical(v, path) for v in value)
    if isinstance(value, dict):
        return tuple(sorted((str(k), _canonical(v, path)) for k, v in value.items()))
    if isinstance(value, float | np.floating):
        return ("float", float(value).hex())  # -0.0 and 0.0 differ; NaN equals NaN
    if value is None or isinstance(value, str | int | bool | np.integer | np.bool_):
        return value if not isinstance(value, np.generic) else value.item()
    return ("repr", repr(value))


# the key of recently seen scene objects (scenes are frozen: a scene's key never changes)
_KEYS: weakref.WeakKeyDictionary[Scene, Hashable] = weakref.WeakKeyDictionary()
_KEYS_LOCK = threading.Lock()


def _key_of(scene: Scene) -> Hashable:
    """:func:`thermal_key`, remembered per scene object."""
    with _KEYS_LOCK:
        try:
            return _KEYS[scene]
        except (KeyError, TypeError):
            pass
    key = thermal_key(scene)
    with _KEYS_LOCK:
        try:
            _KEYS[scene] = key
        except TypeError:  # not weakly referenceable
            pass
    return key


def thermal_key(scene: Scene) -> Hashable:
    """The key of a scene's thermal problem (module docstring): equal iff the data are equal.

    Parameters
    ----------
    scene : Scene

    Returns
    -------
    Hashable
        An exact image of every scene field except the name, the schedule (unless the scene
        starts on the schedule's orbit, ``[initial] orbit = true``), the horizon, the output
        spacing, the tolerance and the control and uncertainty tables.
    """
    key = _canonical(scene, ())
    if scene.initial is not None and scene.initial.kind == "orbit":
        # the start of the orbit depends on the schedule: part of the problem then
        return (key, _canonical(scene.heater.schedule, ("orbit schedule",)))
    return key


def _stack_key(stack: ThermalStack) -> Hashable:
    """Exact image of a stack (every dataclass field)."""
    return _canonical(stack, ("stack",))


_POOLS: _Lru[Hashable, ModalBasis] = _Lru(_POOLS_KEPT)


def _pool_key(pool: ModalBasis) -> bytes:
    """The rates of a pool of one stack: the shapes follow from them mode by mode."""
    return pool.rates.tobytes()


class ThermalProblem:
    """The schedule-independent data of one thermal problem, computed on first use.

    Parameters
    ----------
    scene : Scene
        Any scene of the problem (its schedule, horizon and tolerance are not used).
    stack : ThermalStack, optional
        The scene's stack (built when absent).
    """

    def __init__(self, scene: Scene, stack: ThermalStack | None = None) -> None:
        self.scene = scene
        self.stack = ThermalStack.from_scene(scene) if stack is None else stack
        self._stack_key = _stack_key(self.stack)
        self._plants: _Lru[tuple[int, bool, int, bytes], tuple[Plant, NodeTerms]] = _Lru(
            _PLANTS_PER_PROBLEM
        )
        self._nodes: _Lru[tuple[int, bytes], PoolNodes] = _Lru(_NODES_PER_PROBLEM)
        self._initial: _Lru[tuple[int, bool, bytes], InitialError] = _Lru(_NODES_PER_PROBLEM)
        self._heater: _Lru[bytes, tuple[NDArray[np.float64], float]] = _Lru(_NODES_PER_PROBLEM)
        self._tmax: _Lru[tuple[int, bool, int, bytes], float] = _Lru(_NODES_PER_PROBLEM)
        self._checks: _Lru[tuple[int, bool, bytes], CheckNodes] = _Lru(_NODES_PER_PROBLEM)

    def pool(self, size: int) -> ModalBasis:
        """The first ``size`` modes of the stack (:func:`plant.modes.modal_basis`).

        Parameters
        ----------
        size : int
            Modes in the pool.

        Returns
        -------
        ModalBasis
            The pool (shared between problems of the same stack).
        """
        return _POOLS.get((self._stack_key, int(size)), lambda: modal_basis(self.stack, size))

    def plant(
        self, scene: Scene, n_modes: int, correction: bool, points: int, pool: ModalBasis
    ) -> tuple[Plant, NodeTerms]:
        """``Plant.build(scene, n_modes, correction, points, basis=pool)`` and its radius terms.

        Reused for the same pool values (a pool of this problem's stack, e.g. :meth:`pool` or a
        shared basis of a scene sweep).  The plant carries ``scene`` (the caller's schedule and
        tolerance).

        Parameters
        ----------
        scene : Scene
            The caller's scene (of this problem).
        n_modes : int
            Modes kept.
        correction : bool
            The static correction.
        points : int
            Gauss points per active layer.
        pool : ModalBasis
            A pool of this problem's stack with at least ``n_modes`` modes.

        Returns
        -------
        plant : Plant
            The Wiener plant.
        terms : NodeTerms
            Its radius-bound terms at the curvature nodes.
        """

        def make(owner: Scene) -> tuple[Plant, NodeTerms]:
            built = Plant.build(owner, n_modes, correction, points, basis=pool)
            return built, NodeTerms(built, pool)

        if n_modes > _PLANT_MODES_KEPT:
            return make(scene)
        key = (int(n_modes), bool(correction), int(points), _pool_key(pool))
        built, terms = self._plants.get(key, lambda: make(self.scene))
        if built.scene is not scene:
            built = dataclasses.replace(built, scene=scene)
        return built, terms

    def quadrature_nodes(self, points: int, pool: ModalBasis) -> PoolNodes:
        """:func:`plant.quadrature_check.quadrature_nodes` of ``points`` on ``pool``, reused.

        ``pool``: a pool of this problem's stack (keyed by its values).

        Parameters
        ----------
        points : int
            Gauss points per active layer.
        pool : ModalBasis
            The pool.

        Returns
        -------
        PoolNodes
            The nodes [m] and the pool's shapes there.
        """
        key = (int(points), _pool_key(pool))
        return self._nodes.get(key, lambda: quadrature_nodes(self.scene, pool, points))

    def check_nodes(self, pool: ModalBasis, n_modes: int, correction: bool) -> CheckNodes:
        """The node data shared by the quadrature checks of one model, kept between them.

        Parameters
        ----------
        pool : ModalBasis
            A pool of this problem's stack (keyed by its values).
        n_modes : int
            N, the modes of the checked model.
        correction : bool
            Its static correction.

        Returns
        -------
        CheckNodes
            Filled by the checks on first use of each Gauss count.
        """
        key = (int(n_modes), bool(correction), _pool_key(pool))
        return self._checks.get(key, CheckNodes)

    def heater_data(self, pool: ModalBasis) -> tuple[NDArray[np.float64], float]:
        """:func:`plant.modal_error.heater_data` of ``pool``, reused.

        Parameters
        ----------
        pool : ModalBasis
            A pool of this problem's stack.

        Returns
        -------
        tuple
            Zₙ(z_h) of the pool's modes and the exact steady rise at z_h per unit flux
            [K m²/W].
        """
        return self._heater.get(_pool_key(pool), lambda: heater_data(pool, self.scene))

    def tmax_bound(self, plant: Plant, pool: ModalBasis) -> float:
        """:func:`plant.model.tmax_search_bound` of a plant from :meth:`plant`, reused [K].

        Parameters
        ----------
        plant : Plant
            A plant of this problem built on ``pool`` (its modes, correction and Gauss points
            are the key).
        pool : ModalBasis
            The pool it was built on.

        Returns
        -------
        float
            The largest possible miss of ``T_max`` [K].
        """
        if plant.n_modes > _PLANT_MODES_KEPT:
            return tmax_search_bound(plant)
        key = (plant.n_modes, plant.static_correction, plant.curvature.z.size, _pool_key(pool))
        return self._tmax.get(key, lambda: tmax_search_bound(plant))

    def initial_error(self, pool: ModalBasis, n_modes: int, correction: bool) -> InitialError:
        """:class:`plant.modal_error.InitialError` of ``n_modes`` on ``pool``, reused.

        Schedule-independent except on an orbit, whose schedule is part of the problem's key.

        Parameters
        ----------
        pool : ModalBasis
            The pool.
        n_modes : int
            Modes kept.
        correction : bool
            The static correction.

        Returns
        -------
        InitialError
            The initial-state error terms.
        """
        key = (int(n_modes), bool(correction), _pool_key(pool))
        return self._initial.get(key, lambda: InitialError(self.scene, pool, n_modes, correction))


_PROBLEMS: _Lru[Hashable, ThermalProblem] = _Lru(CACHE_SIZE)


def thermal_problem(scene: Scene, stack: ThermalStack | None = None) -> ThermalProblem:
    """The cached :class:`ThermalProblem` of ``scene`` (made on a miss).

    Parameters
    ----------
    scene : Scene
        The scene; its thermal content (stack, heater, environment) is the cache key.
    stack : ThermalStack, optional
        The scene's stack, if the caller has it (used on a miss).

    Returns
    -------
    ThermalProblem
        The same object for every scene with the same thermal content (least recently used
        dropped beyond :data:`CACHE_SIZE`).
    """
    return _PROBLEMS.get(_key_of(scene), lambda: ThermalProblem(scene, stack))


def fidelity_cache_info() -> dict[str, int]:
    """Counts of the thermal-problem cache: ``hits``, ``misses``, ``size``, ``max_size``.

    Returns
    -------
    dict of str to int
        ``hits`` and ``misses`` of :func:`thermal_problem` since the last
        :func:`plant.clear_fidelity_cache`, ``size`` problems held now, ``max_size`` the most kept
        (:data:`CACHE_SIZE`).
    """
    with _PROBLEMS.lock:
        return {
            "hits": _PROBLEMS.hits,
            "misses": _PROBLEMS.misses,
            "size": len(_PROBLEMS.items),
            "max_size": _PROBLEMS.size,
        }


def clear_fidelity_cache() -> None:
    """Empty the thermal-problem cache and the shared pools of modes."""
    _PROBLEMS.clear()
    _POOLS.clear()
