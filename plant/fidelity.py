"""Choosing the smallest plant that meets a scene's tolerance, and the reasons.

The choice rests on three error estimates, each in its own module:

- :mod:`plant.modal_error`: the heater-temperature error of the N-mode model, bounded for every
  N at once (:func:`modal_error_bound`); N is the smallest count with a bound ≤ tolerance / 2
  (``info["estimated_error"]["T_heater_K"]``).  Its per-node terms and the switch memory feed
  the radius bound.
- :mod:`plant.radius_bound`: the relative radius error of the modal truncation, bounded at
  every output sample that can be scored (:func:`radius_error_bound`,
  ``radius_rel_modal``); where its cheap form is already below 1e-6 of the radius tolerance at
  every sample, that form is reported (``radius_samples_evaluated`` 0).
- :mod:`plant.quadrature_check`: the curvature quadrature's error, measured against a reference
  on the N-mode model's profile (``quadrature_rel``): the knot-split integral of
  :mod:`plant.quadrature_reference` on sets of 512 samples or more, 64 Gauss points with
  |κ₃₂ − κ₆₄| added on smaller ones; the smallest Gauss count within half the radius tolerance
  is kept.

The mode count must meet the radius tolerance too: if the modal radius bound plus the quadrature
estimate exceeds it, a larger Gauss count (at most twice the first choice) is tried first, then
N grows until the sum fits (``info["fidelity"]["n_modes"]`` says which tolerance decided).

``info["estimated_error"]["radius_rel"]`` is the sum of the modal radius bound
(``radius_rel_modal``) and the quadrature estimate (``quadrature_rel``).

The new physics enters every estimate: the quadrature check and the radius bound evaluate the
plant's own node temperatures (the base state ``Plant.base_temperature`` per node, the initial
modal state and the initial residual), the check's samples include t = 0 and samples right after
it, and an ``[initial]`` state adds its part of the error to both bounds
(:class:`plant.modal_error.InitialError`, :func:`plant.modal_error.initial_heater_bound`).  On
an orbit the switch memory starts from u(0⁻).  ``T_max_search_K`` bounds how far the search for
``T_max`` over the profile points can miss a maximum inside a layer
(:func:`plant.model.tmax_search_bound`).

What does not depend on the schedule or the output times (the candidate pools, the quadrature
check's node data, the candidate plants and their radius-bound terms) is computed once per
thermal problem and reused (:mod:`plant.fidelity_cache`); the choice is the same either way.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .drive import HeaterSegments, output_horizon
from .fidelity_cache import ThermalProblem, thermal_problem
from .ladder import check_one_d
from .modal_error import (
    SwitchMemory,
    initial_heater_bound,
    modal_error_bound,
    node_error_terms,
    sorted_modal_error_bound,
    sorted_times,
    switch_memory,
)
from .model import Plant, initial_modes
from .modes import ModalBasis, ThermalStack
from .quadrature_check import (
    QUADRATURE_CANDIDATES,
    QUADRATURE_REFERENCE,
    QuadratureCheck,
    StartStates,
)
from .radius_bound import radius_error_bound, sorted_radius_bound
from .scene import Scene

__all__ = [
    "MAX_MODES",
    "QUADRATURE_CANDIDATES",
    "FidelityChoice",
    "choose_fidelity",
    "modal_error_bound",
    "node_error_terms",
    "radius_error_bound",
    "switch_memory",
]

#: Largest candidate pool of modes.
MAX_MODES = 256
#: Modes of the first candidate pool: most scenes settle within a few modes.
_FIRST_POOL = 32
# below this fraction of the radius tolerance the radius bound's cheap form is reported as it is
# (the per-sample bound would only make a negligible number smaller)
_CHEAP_ENOUGH = 1e-6


@dataclass(frozen=True)
class FidelityChoice:
    """The plant chosen for a scene and the reasons (``info``, merged into ``Result.info``)."""

    plant: Plant
    info: dict[str, Any] = field(default_factory=dict)


def choose_fidelity(
    scene: Scene,
    times: ArrayLike | None = None,
    *,
    n_modes: int | None = None,
    static_correction: bool | None = None,
    quadrature_points: int | None = None,
    basis: ModalBasis | None = None,
    segments: HeaterSegments | None = None,
) -> FidelityChoice:
    """The smallest plant meeting ``scene.simulation.tolerance`` on the given output times.

    Parameters
    ----------
    scene : Scene
    times : array_like, optional
        Output times [s] (default the scene's grid).
    n_modes, static_correction, quadrature_points : optional
        Forced values; the others are chosen.
    basis : ModalBasis, optional
        A precomputed basis of this scene's stack (scene sweeps share one): its leading modes
        are used for every candidate pool it covers instead of solving the eigenproblem again.
    segments : HeaterSegments, optional
        The scene's heater segments over at least the last output time
        (:func:`plant.drive.simulation_segments`; computed when absent).

    Returns
    -------
    FidelityChoice
        The plant and ``info`` with keys ``n_modes``, ``static_correction``,
        ``quadrature_points``, ``fidelity`` (how each was chosen) and ``estimated_error``:
        ``T_heater_K`` [K], ``curvature_1_per_m`` [1/m], ``radius_rel`` [-] and its parts
        ``radius_rel_modal`` and ``quadrature_rel`` (NaN when the quadrature is forced),
        ``radius_samples_evaluated`` and ``T_max_search_K`` [K] (how far the search for
        ``T_max`` over the profile points can miss a maximum inside a layer,
        :func:`plant.model.tmax_search_bound`).

    Raises
    ------
    ValueError
        If ``n_modes`` or ``quadrature_points`` is forced below 1, the times are empty, or
        ``basis`` belongs to another stack.
    """
    t = scene.simulation.times if times is None else np.asarray(times, dtype=float)
    if t.ndim != 1 or t.size == 0:
        raise ValueError("times must be a non-empty 1-D array of output times [s]")
    if n_modes is not None and int(n_modes) < 1:
        raise ValueError(f"n_modes must be >= 1, got {n_modes!r}")
    if quadrature_points is not None and int(quadrature_points) < 1:
        raise ValueError(f"quadrature_points must be >= 1, got {quadrature_points!r}")
    correction = True if static_correction is None else bool(static_correction)
    chooser = _Chooser(scene, t, correction, basis, segments)
    chooser.modes_for_temperature(n_modes)
    forced = static_correction is not None
    chooser.how["static_correction"] = "forced" if forced else "default (on)"
    chooser.first_quadrature(quadrature_points)
    chooser.meet_radius(modes_forced=n_modes is not None)
    return chooser.choice()


class _Chooser:
    """One fidelity choice in progress: the scene's times, segments and candidate pool.

    Parameters
    ----------
    scene : Scene
    t : ndarray
        Output times [s] (non-empty).
    correction : bool
        Whether the plant has the static correction.
    basis : ModalBasis or None
        A precomputed basis of the scene's stack.
    segments : HeaterSegments or None
        The heater segments over at least the last output time.
    """

    def __init__(
        self,
        scene: Scene,
        t: NDArray[np.float64],
        correction: bool,
        basis: ModalBasis | None,
        segments: HeaterSegments | None,
    ) -> None:
        # before the cache: a cached plant of the same thermal problem skips Plant.build's check
        check_one_d(scene, "plant.choose_fidelity")
        self.scene, self.correction = scene, correction
        self.tol = scene.simulation.tolerance
        self.stack = ThermalStack.from_scene(scene)
        self.problem: ThermalProblem = thermal_problem(scene, self.stack)
        if basis is not None and not _same_stack(basis.stack, self.stack):
            raise ValueError("basis: it was computed for another stack than the scene's")
        self.basis = basis
        self.sorted_t = sorted_times(t)
        horizon = output_horizon(self.sorted_t[-1:])  # max(t): the last of the sorted times
        self.segments = (
            HeaterSegments.of(scene.heater.schedule, horizon)
            if segments is None
            else segments.until(horizon)
        )
        self.how: dict[str, str] = {}
        # u(0⁻): the schedule's last level when the scene starts on its orbit
        self.input_before = 0.0
        if scene.initial is not None and scene.initial.kind == "orbit":
            self.input_before = initial_modes(scene, self.problem.pool(1), np.ones(1))[1]
        self.memory: dict[int, SwitchMemory] = {}  # switch memory of each pool's rates
        # the segment-start states of each model, shared by the quadrature check and radius bound
        self.start_states = StartStates(self.segments.starts, self.segments.levels)
        self.big: ModalBasis  # the candidate pool (set by modes_for_temperature)
        self.bounds = np.zeros(0)
        self.n = 0
        self.check: QuadratureCheck | None = None
        self.q_points, self.q_err = 0, float("nan")

    def pool(self, size: int) -> ModalBasis:
        """The candidate pool of ``size`` modes (from the given basis where it covers them)."""
        if self.basis is not None and self.basis.n_modes >= size:
            return self.basis.truncate(size)
        return self.problem.pool(size)

    def temperature_bounds(self) -> NDArray[np.float64]:
        """:func:`modal_error_bound` [K] on the current pool."""
        # the chooser's segments end at the last output time already
        bounds = sorted_modal_error_bound(
            self.big,
            self.scene,
            self.sorted_t,
            self.correction,
            self.segments.starts,
            self.segments.levels,
            self.input_before,
            self.problem.heater_data(self.big),
        )
        if self.scene.initial is None:
            return bounds
        # the initial state's part, (3) of plant.modal_error.InitialError
        initial = self.problem.initial_error(self.big, 0, self.correction)
        return bounds + initial_heater_bound(
            self.big, self.scene, self.sorted_t, self.correction, initial
        )

    def modes_for_temperature(self, n_modes: int | None) -> None:
        """N: the smallest count whose heater-temperature bound is ≤ tolerance / 2 (or forced)."""
        limit = 0.5 * self.tol.temperature
        # grow the candidate pool only as far as needed: most scenes settle within a few modes
        for size in (_FIRST_POOL, max(MAX_MODES, n_modes or 0)):
            if n_modes is not None and n_modes > size:
                continue
            self.big = self.pool(size)
            self.bounds = self.temperature_bounds()
            # the bound is loose near the pool's end (the rest is charged at μ_P): use the
            # larger pool unless the first half of this one suffices
            usable = self.bounds[: size // 2] if size < MAX_MODES else self.bounds
            if n_modes is not None or np.any(usable <= limit):
                break
        if n_modes is not None:
            self.n = int(n_modes)
            self.how["n_modes"] = "forced"
            return
        ok = np.nonzero(self.bounds <= limit)[0]
        self.n = int(ok[0]) + 1 if ok.size else size
        self.how["n_modes"] = (
            f"smallest N with error bound <= tolerance/2 ({self.tol.temperature:g} K / 2)"
            if ok.size
            else f"tolerance not reached within {size} modes; using {size}"
        )

    def quadrature_check(self, n: int) -> QuadratureCheck:
        """The measured quadrature error on the ``n``-mode model of the current pool.

        The schedule-independent node data (curvature maps, mode shapes and steady profile at
        the Gauss nodes) come from the thermal problem's cache.
        """
        big = self.big
        return QuadratureCheck(
            self.scene,
            big,
            self.correction,
            self.sorted_t,
            n,
            self.segments,
            node_data=lambda points: self.problem.quadrature_nodes(points, big),
            heater_shapes=self.problem.heater_data(big)[0],
            shared=self.problem.check_nodes(big, n, self.correction),
            start_states=self.start_states,
        )

    def first_quadrature(self, quadrature_points: int | None) -> None:
        """The smallest Gauss count within half the radius tolerance (or the forced one)."""
        if quadrature_points is not None:
            self.q_points, self.q_err = int(quadrature_points), float("nan")
            self.how["quadrature_points"] = "forced"
            return
        self.check = self.quadrature_check(self.n)
        self.q_points, self.q_err = self.check.smallest(self.tol.radius / 2)
        self.how["quadrature_points"] = (
            f"smallest Gauss count within {self.tol.radius / 2:g} (relative, where R <= 1 m) of "
            f"{QUADRATURE_REFERENCE} points on the output samples"
        )

    def q_share(self) -> float:
        """The quadrature's share of the radius error [-] (0 when forced)."""
        return 0.0 if np.isnan(self.q_err) else self.q_err

    def radius_of(self, modes: int, points: int) -> tuple[Plant, dict[str, float]]:
        """The plant of ``modes`` modes and ``points`` Gauss points, and its radius bound."""
        big = self.big
        built, terms = self.problem.plant(self.scene, modes, self.correction, points, big)
        starts, levels = self.segments.starts, self.segments.levels
        if big.n_modes not in self.memory:
            self.memory[big.n_modes] = SwitchMemory(
                starts, levels, big.rates, before=self.input_before
            )
        enough = _CHEAP_ENOUGH * self.tol.radius
        memory = self.memory[big.n_modes]
        t = self.sorted_t
        bound = sorted_radius_bound(
            built, big, starts, levels, t, memory, terms, enough, self.start_states
        )
        return built, bound

    def meet_radius(self, modes_forced: bool) -> None:
        """Raise the Gauss count, then N, until the radius bound and estimate fit (docstring)."""
        tol = self.tol.radius
        self.plant, self.radius = self.radius_of(self.n, self.q_points)
        if self.radius["radius_rel"] + self.q_share() > tol and self.check is not None:
            # a finer quadrature (at most twice the points) may leave the modes enough room
            room = tol - self.radius["radius_rel"]
            better = self.check.smallest(room, most=2 * self.q_points)
            if better[0] != self.q_points and better[1] <= room:
                self.q_points, self.q_err = better
                self.how["quadrature_points"] += (
                    f"; raised to {self.q_points} for the radius tolerance"
                )
                self.plant, self.radius = self.radius_of(self.n, self.q_points)
        short = self.radius["radius_rel"] + self.q_share() > tol and not modes_forced
        if short and self.q_share() >= tol:  # more modes cannot help
            self.how["n_modes"] += "; the quadrature estimate alone exceeds the radius tolerance"
        elif short:
            self._more_modes()

    def _more_modes(self) -> None:
        """The smallest N (from the whole pool) whose radius bound fits beside the quadrature."""
        n_temperature = self.n
        if self.big.n_modes < MAX_MODES:
            self.big = self.pool(MAX_MODES)
        budget = self.tol.radius - self.q_share()
        self.n, self.plant, self.radius = _smallest_modes(
            self.n, self.big.n_modes, budget, self.radius_of, self.q_points
        )
        self.how["n_modes"] = (
            f"{n_temperature} modes meet the temperature tolerance; smallest N with the radius "
            f"bound <= {self.tol.radius:g} minus the quadrature estimate"
            if self.radius["radius_rel"] <= budget
            else f"radius tolerance not reached within {self.big.n_modes} modes; using {self.n}"
        )
        if self.check is not None:  # measured again on the final model's profile
            self.q_err = self.quadrature_check(self.n).deviation(self.q_points)

    def choice(self) -> FidelityChoice:
        """The chosen plant and its ``info``."""
        if self.big.n_modes != self.bounds.size:
            self.bounds = self.temperature_bounds()
        radius = self.radius
        info = {
            "n_modes": self.n,
            "static_correction": self.correction,
            "quadrature_points": self.q_points,
            "fidelity": self.how,
            "estimated_error": {
                "T_heater_K": float(self.bounds[self.n - 1]),
                "curvature_1_per_m": radius["curvature_1_per_m"],
                "radius_rel": radius["radius_rel"] + self.q_share(),
                "radius_rel_modal": radius["radius_rel"],
                "quadrature_rel": self.q_err,
                "radius_samples_evaluated": int(radius["samples_evaluated"]),
                "T_max_search_K": self.problem.tmax_bound(self.plant, self.big),
            },
        }
        return FidelityChoice(self.plant, info)


def _same_stack(a: ThermalStack, b: ThermalStack) -> bool:
    """Whether two stacks pose the same eigenproblem."""
    return (
        a.h_bottom == b.h_bottom
        and a.h_top == b.h_top
        and all(
            np.array_equal(getattr(a, name), getattr(b, name))
            for name in ("thickness", "conductivity", "diffusivity")
        )
    )


def _smallest_modes(
    low: int,
    high: int,
    budget: float,
    radius_of: Callable[[int, int], tuple[Plant, dict[str, float]]],
    points: int,
) -> tuple[int, Plant, dict[str, float]]:
    """Smallest N in (low, high] whose modal radius bound is within ``budget`` (else ``high``).

    Exponential search from ``low``, then bisection (the bound decreases with N).
    """
    step, lo = 1, low
    while True:
        hi = min(high, lo + step)
        plant, radius = radius_of(hi, points)
        if radius["radius_rel"] <= budget or hi == high:
            break
        lo, step = hi, 2 * step
    best = (hi, plant, radius)
    if radius["radius_rel"] > budget:  # not even the whole pool meets it
        return best
    while hi - lo > 1:
        mid = (lo + hi) // 2
        plant, radius = radius_of(mid, points)
        if radius["radius_rel"] <= budget:
            hi, best = mid, (mid, plant, radius)
        else:
            lo = mid
    return best
