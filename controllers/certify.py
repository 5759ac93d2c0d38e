"""Certification: the band a controller keeps on every strip of an uncertainty set.

:func:`certify` runs a named controller (designed on the nominal scene) on the corners of the
set's box, a scrambled Sobol sample of it and a local worst-case search from the worst runs of
each edge (:mod:`controllers.certify_search`); each run is one closed-loop simulation with its
own sensor-noise seed (:mod:`controllers.certify_runs`).  The :class:`Certificate` states the
guaranteed band estimate (the lowest minimum and the highest maximum radius seen), the worst
strip of each edge, the fraction of the Sobol sample that keeps the scene's band, the highest
peak temperature and — where runs fail — whether any schedule could hold there
(:mod:`controllers.certify_physics`).  Every run goes through one executor
(:mod:`plant.executors`); the same seed gives the same certificate on every executor.
docs/robustness.md describes the method and its limits.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from plant import Scene, UncertaintySet, jsonable, load_scene, scene_to_dict
from plant.executors import Executor, SerialExecutor
from plant.uncertainty import MAX_CORNER_KEYS

from .certify_physics import PhysicsCheck, physics_task
from .certify_runs import RunOutcome, RunTask, design_task, designed, run_task
from .certify_search import local_search
from .goal import GaitSpec
from .registry import CONTROLLER_NAMES

__all__ = ["Certificate", "WorstCase", "certify", "certify_uncertainty"]

# the band_check tolerance the certificate's band is judged with (±2 %)
_SLACK = 0.02
# seed streams: the corners and samples batch, the local search
_STAGE_FIRST, _STAGE_SEARCH = 0, 1


@dataclass(frozen=True)
class WorstCase:
    """The worst strip found for one edge of the band.

    Attributes
    ----------
    params : dict of str to float
        The point of the set (override and ``sensor.*`` keys, the keys' units).
    radius_mm : float
        Its smallest (low edge) or largest (high edge) radius after start-up [mm].
    seed : int
        The sensor-noise seed of that run.
    """

    params: dict[str, float]
    radius_mm: float
    seed: int

    def to_dict(self) -> dict[str, Any]:
        """``params`` and ``radius_mm`` (the JSON contract), and ``seed``."""
        return {"params": dict(self.params), "radius_mm": self.radius_mm, "seed": self.seed}


@dataclass(frozen=True)
class Certificate:
    """What a controller guarantees on an uncertainty set (see :func:`certify`).

    Attributes
    ----------
    controller, scene : str
        Controller name and scene name.
    band_mm : (float, float)
        Guaranteed band estimate: the lowest minimum and the highest maximum radius of all
        runs after start-up [mm].
    target_band_mm : (float, float)
        The scene's band [mm].
    holds : bool
        Every run keeps the target band (:func:`controllers.band_check`: ±2 %, every cycle
        within 5 % of both edges) and no peak exceeds the temperature limit.
    pass_fraction : float
        Fraction of the Sobol sample's runs that keep the band (an estimate of the set's
        volume fraction) [-].
    worst_low, worst_high : WorstCase
        The strips giving the lowest minimum and the highest maximum radius.
    peak_T_C : float
        Highest temperature of any run [°C]; ``temperature_limit_C`` the scene's limit (None:
        none).
    physics : tuple of PhysicsCheck
        The optimiser's answer at the worst failing points (empty when the certificate holds):
        ``reachable`` False means no schedule spans the band there — the physics is the limit.
    method : str
        How the set was covered, in words.
    samples, corners, search_runs, runs : int
        Sobol points, corners, local-search runs and all runs.
    seed, cycles : int
        The certificate's seed and the gait periods per run (3 of them start-up).
    seconds : float
        Wall time [s] (runs and optimiser checks).
    physics_seconds : float
        The part of ``seconds`` spent in the optimiser checks [s].
    """

    controller: str
    scene: str
    band_mm: tuple[float, float]
    target_band_mm: tuple[float, float]
    holds: bool
    pass_fraction: float
    worst_low: WorstCase
    worst_high: WorstCase
    peak_T_C: float
    temperature_limit_C: float | None
    physics: tuple[PhysicsCheck, ...]
    method: str
    samples: int
    corners: int
    search_runs: int
    runs: int
    seed: int
    cycles: int
    seconds: float
    physics_seconds: float = 0.0

    @property
    def unreachable(self) -> tuple[PhysicsCheck, ...]:
        """The checked points where no schedule spans the band (the optimiser says so)."""
        return tuple(c for c in self.physics if not c.reachable and c.binding != "error")

    @property
    def optimiser_errors(self) -> tuple[PhysicsCheck, ...]:
        """The checked points where the optimiser stopped with an error: no verdict there."""
        return tuple(c for c in self.physics if c.binding == "error")

    def same_result(self, other: Certificate) -> bool:
        """Equal in everything but the wall times (what every executor must give)."""

        def timeless(cert: Certificate) -> Certificate:
            return dataclasses.replace(cert, seconds=0.0, physics_seconds=0.0)

        return timeless(self) == timeless(other)

    def to_dict(self) -> dict[str, Any]:
        """The JSON object of ``lcegait certify --json`` (docs/cli.md; ``inf``/NaN as null)."""
        out: dict[str, Any] = jsonable(
            {
                "controller": self.controller,
                "scene": self.scene,
                "band_mm": list(self.band_mm),
                "target_band_mm": list(self.target_band_mm),
                "holds": self.holds,
                "pass_fraction": self.pass_fraction,
                "worst": {"low": self.worst_low.to_dict(), "high": self.worst_high.to_dict()},
                "peak_T_C": self.peak_T_C,
                "temperature_limit_C": self.temperature_limit_C,
                "unreachable": [c.to_dict() for c in self.unreachable],
                "optimiser_errors": [c.to_dict() for c in self.optimiser_errors],
                "physics": [c.to_dict() for c in self.physics],
                "method": self.method,
                "samples": self.samples,
                "corners": self.corners,
                "search_runs": self.search_runs,
                "runs": self.runs,
                "seed": self.seed,
                "cycles": self.cycles,
                "seconds": self.seconds,
                "physics_seconds": self.physics_seconds,
            }
        )
        return out


def certify_uncertainty(
    scene: Scene, uncertainty: UncertaintySet | Mapping[str, Any] | None
) -> UncertaintySet:
    """The set to certify: ``uncertainty`` (a set or an ``[uncertainty]`` table), else the scene's.

    Parameters
    ----------
    scene : Scene
        The nominal scene (a table is read against it, so factors scale its values).
    uncertainty : UncertaintySet, mapping or None

    Returns
    -------
    UncertaintySet

    Raises
    ------
    SceneError
        Naming ``uncertainty.KEY`` for a bad table (a range leaving the validity domain, ...).
    ValueError
        If neither is given, or the set has no key.
    """
    if isinstance(uncertainty, UncertaintySet):
        uset = uncertainty
    elif uncertainty is not None:
        if not isinstance(uncertainty, Mapping):
            raise ValueError(
                "uncertainty must be an UncertaintySet or an [uncertainty] table (a mapping of "
                f"keys to ranges), got {type(uncertainty).__name__} {uncertainty!r}"
            )
        data = scene_to_dict(scene)
        data["uncertainty"] = dict(uncertainty)
        parsed = load_scene(data).uncertainty
        assert parsed is not None
        uset = parsed
    elif scene.uncertainty is not None:
        uset = scene.uncertainty
    else:
        raise ValueError(f"uncertainty: scene {scene.name!r} has no [uncertainty] table; give one")
    if not uset.ranges:
        raise ValueError("uncertainty: the set has no key; nothing to certify")
    return uset


def _check_args(
    controller: str, samples: int, seed: int, cycles: int, startup_cycles: int
) -> None:
    """Refuse bad arguments, naming them."""
    if controller not in CONTROLLER_NAMES:
        raise ValueError(
            f"controller {controller!r} is unknown; choose one of {', '.join(CONTROLLER_NAMES)}"
        )
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise ValueError(f"samples must be an integer >= 1, got {samples!r}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    if isinstance(cycles, bool) or not isinstance(cycles, int) or cycles <= startup_cycles:
        raise ValueError(
            f"cycles must be an integer > the {startup_cycles} start-up cycles, got {cycles!r}"
        )


def _band(value: Sequence[float]) -> tuple[float, float]:
    """A radius band [mm]: two finite numbers 0 < low < high, else a ValueError naming it."""
    low, high = (float(v) for v in value)
    if not 0.0 < low < high < float("inf"):
        raise ValueError(f"target_band_mm must be 0 < low < high [mm], got {value!r}")
    return low, high


def _check_counts(**counts: int) -> None:
    """Each count ≥ 0, else a ValueError naming it."""
    for name, value in counts.items():
        if value < 0:
            raise ValueError(f"{name} must be >= 0, got {value!r}")


def _run_seed(seed: int, stage: int, index: int) -> int:
    """A run's own noise seed, from the certificate's seed, the stage and the run's index."""
    return int(np.random.SeedSequence([seed, stage, index]).generate_state(1)[0])


def _corners(uset: UncertaintySet) -> tuple[list[dict[str, float]], str]:
    """The corners of the box (none beyond MAX_CORNER_KEYS free keys), and the words for it."""
    free = [k for k, (lo, hi) in uset.bounds.items() if lo < hi]
    if len(free) > MAX_CORNER_KEYS:
        return [], f"no corners ({len(free)} keys vary, more than {MAX_CORNER_KEYS})"
    corners = uset.corners()
    keys = "key" if len(free) == 1 else "keys"
    return corners, f"all {len(corners)} corners of the {len(free)} varying {keys}"


def _violation(run: RunOutcome, band: tuple[float, float]) -> float:
    """Relative excursion of a run beyond the band (≤ 0 inside) [-]."""
    return max(1.0 - run.min_radius_mm / band[0], run.max_radius_mm / band[1] - 1.0)


def _physics_points(
    runs: Sequence[RunOutcome], band: tuple[float, float], limit: int
) -> list[dict[str, float]]:
    """Plant parts of the failing runs, worst excursion first, distinct, at most ``limit``."""
    out: list[dict[str, float]] = []
    for run in sorted((r for r in runs if not r.holds), key=lambda r: -_violation(r, band)):
        plant_part = {k: v for k, v in run.point.items() if not k.startswith("sensor.")}
        if plant_part not in out:
            out.append(plant_part)
        if len(out) == limit:
            break
    return out


def _physics(
    executor: Executor,
    scene_dict: dict[str, Any],
    runs: Sequence[RunOutcome],
    band: tuple[float, float],
    limit: int,
    progress: Callable[[str, int, int], None] | None,
) -> tuple[PhysicsCheck, ...]:
    """The optimiser's answer at the worst failing points (none when every run holds)."""
    if limit == 0 or all(r.holds for r in runs):
        return ()
    targets = _physics_points(runs, band, limit)
    tick = None if progress is None else (lambda d, t: progress("physics", d, t))
    tasks = [(scene_dict, p, band) for p in targets]
    return tuple(executor.map(physics_task, tasks, progress=tick))


def _design_everywhere(executor: Executor, scene_dict: dict[str, Any], controller: str) -> None:
    """Design the controller here and, meanwhile, in the workers of an executor that can warm.

    Its errors surface here, before any run is shipped; ``warm`` is an optional executor method.
    """
    warm = getattr(executor, "warm", None)
    if warm is not None and not isinstance(executor, SerialExecutor):
        # the workers import and design meanwhile: a cold worker takes about a second, which
        # otherwise delays the first runs after this process's own design
        warm(design_task, (scene_dict, controller))
    designed(scene_dict, controller)


@dataclass
class _Runner:
    """Ships batches of points to the executor as tasks with their own seeds."""

    executor: Executor
    scene_dict: dict[str, Any]
    controller: str
    seed: int
    cycles: int
    startup_cycles: int
    progress: Callable[[str, int, int], None] | None
    target_band_mm: tuple[float, float]
    made: int = 0

    def __call__(self, points: Sequence[dict[str, float]], stage: int, label: str) -> list[Any]:
        tasks = [
            RunTask(
                self.scene_dict,
                self.controller,
                point,
                _run_seed(self.seed, stage, self.made + i if stage == _STAGE_SEARCH else i),
                self.cycles,
                self.startup_cycles,
                self.target_band_mm,
            )
            for i, point in enumerate(points)
        ]
        if stage == _STAGE_SEARCH:
            self.made += len(tasks)
        report = self.progress
        tick = None if report is None else (lambda d, t: report(label, d, t))
        return self.executor.map(run_task, tasks, progress=tick)


def certify(
    scene: Scene | str | Mapping[str, Any],
    controller: str,
    uncertainty: UncertaintySet | Mapping[str, Any] | None = None,
    samples: int = 64,
    seed: int = 0,
    executor: Executor | None = None,
    cycles: int = 15,
    *,
    startup_cycles: int = 3,
    search_starts: int = 2,
    search_steps: int = 2,
    physics_checks: int = 4,
    target_band_mm: tuple[float, float] | None = None,
    progress: Callable[[str, int, int], None] | None = None,
) -> Certificate:
    """Certify the named controller on every strip of an uncertainty set.

    Parameters
    ----------
    scene : Scene, str or dict
        The nominal scene (its ``[control]`` band is the target), anything
        :func:`plant.load_scene` accepts.
    controller : str
        A name of :data:`controllers.CONTROLLER_NAMES`; designed on the nominal scene by
        :func:`controllers.design_controller` (once per worker process).
    uncertainty : UncertaintySet or mapping, optional
        The set (or an ``[uncertainty]`` table read against ``scene``); default the scene's.
    samples : int
        Scrambled Sobol points (:meth:`plant.UncertaintySet.sample`).
    seed : int
        Seed of the Sobol scrambling and of every run's noise seed.
    executor : Executor, optional
        Where the runs go (:mod:`plant.executors`); default serial in this process.
    cycles : int
        Gait periods per run; the first ``startup_cycles`` are left out of the extremes.
    startup_cycles : int
        Start-up periods [-].
    search_starts, search_steps : int
        Local search: worst runs started from per edge, and pattern-search steps from each
        (0 steps: no search).
    physics_checks : int
        Most optimiser checks at failing points (each a few seconds).
    target_band_mm : (float, float), optional
        The band the runs are judged against [mm]; default the scene's, which the controller is
        designed for (:func:`controllers.design_robust` designs for a band moved inward).
    progress : callable, optional
        ``progress(stage, done, total)`` as runs finish (``stage``: ``"corners+samples"``,
        ``"search"``, ``"physics"``).

    Returns
    -------
    Certificate

    Raises
    ------
    ValueError
        Naming the argument or key: an unknown controller, bad ``samples``/``cycles``, no set,
        a scene without a band; :class:`plant.SceneError` (a ``ValueError``) naming
        ``uncertainty.KEY`` for a range outside the validity domain.
    Infeasible
        If the controller cannot be designed for the nominal band.
    """
    start = time.perf_counter()
    _check_args(controller, samples, seed, cycles, startup_cycles)
    _check_counts(search_steps=search_steps, physics_checks=physics_checks)
    nominal = load_scene(scene)
    spec = GaitSpec.from_scene(nominal)
    band = spec.require_band() if target_band_mm is None else _band(target_band_mm)
    uset = certify_uncertainty(nominal, uncertainty)
    scene_dict = scene_to_dict(dataclasses.replace(nominal, uncertainty=uset))
    executor = executor if executor is not None else SerialExecutor()
    _design_everywhere(executor, scene_dict, controller)
    runner = _Runner(executor, scene_dict, controller, seed, cycles, startup_cycles, progress, band)
    corners, corner_words = _corners(uset)
    points = uset.sample(samples, seed)
    first = runner([*corners, *points], _STAGE_FIRST, "corners+samples")
    sampled = first[len(corners) :]
    searched = local_search(
        first,
        uset.bounds,
        lambda pts: runner(pts, _STAGE_SEARCH, "search"),
        starts=search_starts,
        steps=search_steps,
    )
    runs = [*first, *searched]
    physics_start = time.perf_counter()
    checks = _physics(executor, scene_dict, runs, band, physics_checks, progress)
    return _certificate(
        controller, nominal, spec, band, runs, sampled, checks,
        f"{corner_words}, {samples} scrambled Sobol points (seed {seed}) and a pattern search "
        f"({len(searched)} runs) from the {search_starts} worst runs of each edge; "
        f"{cycles} gait periods per run ({startup_cycles} start-up), each with its own noise "
        f"seed; optimiser checks at {len(checks)} failing point{'' if len(checks) == 1 else 's'}",
        (samples, len(corners), len(searched), seed, cycles),
        (time.perf_counter() - start, time.perf_counter() - physics_start),
    )  # fmt: skip


def _certificate(
    controller: str,
    scene: Scene,
    spec: GaitSpec,
    band: tuple[float, float],
    runs: Sequence[RunOutcome],
    sampled: Sequence[RunOutcome],
    checks: tuple[PhysicsCheck, ...],
    method: str,
    counts: tuple[int, int, int, int, int],
    seconds: tuple[float, float],
) -> Certificate:
    """Assemble the certificate from the runs."""
    low = min(runs, key=lambda r: r.min_radius_mm)
    high = max(runs, key=lambda r: r.max_radius_mm)
    peak = max(r.peak_T_C for r in runs)
    limit = spec.temperature_limit if spec.has_temperature_limit else None
    samples, corners, search_runs, seed, cycles = counts
    return Certificate(
        controller=controller,
        scene=scene.name,
        band_mm=(low.min_radius_mm, high.max_radius_mm),
        target_band_mm=(float(band[0]), float(band[1])),
        holds=all(r.holds for r in runs) and (limit is None or peak <= limit),
        pass_fraction=sum(r.holds for r in sampled) / len(sampled),
        worst_low=WorstCase(dict(low.point), low.min_radius_mm, low.seed),
        worst_high=WorstCase(dict(high.point), high.max_radius_mm, high.seed),
        peak_T_C=peak,
        temperature_limit_C=limit,
        physics=checks,
        method=method,
        samples=samples,
        corners=corners,
        search_runs=search_runs,
        runs=len(runs),
        seed=seed,
        cycles=cycles,
        seconds=seconds[0],
        physics_seconds=seconds[1],
    )
