"""Local worst-case search inside an uncertainty set's box (for :func:`controllers.certify`).

From the worst runs of one edge (the smallest minimum radius, or the largest maximum), a
pattern search moves inside the bounds: each step probes every free key by ±h of its range
(clipped to the box), then tries the pattern point that takes every improving probe at once,
and moves to the best point found; a step that finds nothing better halves h.  All probes of
all starts of both edges go to the executor as one batch, so the search parallelises and stays
deterministic (every probe has its own seed, derived from the certificate's seed and the probe's
index).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

from .certify_runs import RunOutcome

__all__ = ["EDGES", "edge_score", "local_search"]

#: The two edges of the band: ``low`` (smallest radius, hottest) and ``high`` (largest).
EDGES = ("low", "high")


def edge_score(run: RunOutcome, edge: str) -> float:
    """How bad ``run`` is for ``edge`` (lower is worse): min radius, or −max radius [mm].

    Parameters
    ----------
    run : RunOutcome
        A finished run (its ``min_radius_mm``, ``max_radius_mm`` [mm]).
    edge : {"low", "high"}
        One of :data:`EDGES`.

    Returns
    -------
    float
        ``run.min_radius_mm`` for ``low``, ``-run.max_radius_mm`` for ``high`` [mm].
    """
    return run.min_radius_mm if edge == "low" else -run.max_radius_mm


@dataclass
class _Start:
    """One search path: the edge, the best run so far and the probe step (fraction of range)."""

    edge: str
    best: RunOutcome
    step: float


# evaluate points → their runs (in order); the certificate's executor behind it
Evaluate = Callable[[Sequence[dict[str, float]]], list[RunOutcome]]


def _probes(start: _Start, bounds: dict[str, tuple[float, float]]) -> list[dict[str, float]]:
    """Every free key moved by ±step of its range from the start's best point, inside the box."""
    out = []
    for key, (low, high) in bounds.items():
        if not low < high:
            continue
        for sign in (-1.0, 1.0):
            point = dict(start.best.point)
            point[key] = min(high, max(low, point[key] + sign * start.step * (high - low)))
            if point[key] != start.best.point[key]:
                out.append(point)
    return out


def _pattern(start: _Start, probes: Sequence[RunOutcome]) -> dict[str, float] | None:
    """The point taking every improving probe's move at once (None if fewer than two improve)."""
    base = edge_score(start.best, start.edge)
    moves: dict[str, tuple[float, float]] = {}  # key -> (score, value)
    for run in probes:
        score = edge_score(run, start.edge)
        if score >= base:
            continue
        (key,) = [k for k in run.point if run.point[k] != start.best.point[k]]
        if key not in moves or score < moves[key][0]:
            moves[key] = (score, run.point[key])
    if len(moves) < 2:
        return None
    point = dict(start.best.point)
    point.update({k: v for k, (_, v) in moves.items()})
    return point


def _pick_starts(runs: Sequence[RunOutcome], starts: int) -> list[_Start]:
    """The ``starts`` worst runs of each edge at distinct points."""
    out: list[_Start] = []
    for edge in EDGES:
        seen: list[dict[str, float]] = []
        for run in sorted(runs, key=lambda r: edge_score(r, edge)):
            if len(seen) == starts:
                break
            if run.point not in seen:
                seen.append(run.point)
                out.append(_Start(edge, run, 0.25))
    return out


def _improve(start: _Start, candidates: Sequence[RunOutcome]) -> bool:
    """Move ``start`` to its best candidate if that is worse for its edge (True if moved)."""
    best = min(candidates, key=lambda r: edge_score(r, start.edge), default=None)
    if best is not None and edge_score(best, start.edge) < edge_score(start.best, start.edge):
        start.best = best
        return True
    return False


def local_search(
    runs: Sequence[RunOutcome],
    bounds: dict[str, tuple[float, float]],
    evaluate: Evaluate,
    starts: int = 2,
    steps: int = 2,
) -> list[RunOutcome]:
    """Pattern search for worse points of both edges, from the worst of ``runs``.

    Parameters
    ----------
    runs : sequence of RunOutcome
        The runs so far (corners and samples).
    bounds : dict of str to (float, float)
        The box (:attr:`plant.UncertaintySet.bounds`, the keys' units).
    evaluate : callable
        Runs a batch of points and returns their outcomes in order.
    starts : int
        Starting runs per edge (the worst, at distinct points).
    steps : int
        Search steps per start (each: 2 probes per free key, then at most one pattern point).

    Returns
    -------
    list of RunOutcome
        Every run the search made, in the order made.
    """
    paths = _pick_starts(runs, starts) if steps > 0 else []
    made: list[RunOutcome] = []
    for _ in range(steps):
        batches = [_probes(p, bounds) for p in paths]
        flat = evaluate([pt for batch in batches for pt in batch])
        made.extend(flat)
        probed: list[list[RunOutcome]] = []
        for batch in batches:
            probed.append(flat[: len(batch)])
            flat = flat[len(batch) :]
        patterns = [_pattern(p, r) for p, r in zip(paths, probed, strict=True)]
        tried = evaluate([pt for pt in patterns if pt is not None])
        made.extend(tried)
        for path, runs_of_path, pattern in zip(paths, probed, patterns, strict=True):
            extra = [tried.pop(0)] if pattern is not None else []
            if not _improve(path, [*runs_of_path, *extra]):
                path.step /= 2.0
    return made
