"""A "truth" for scoring models: two reference runs, Richardson-extrapolated.

The method-of-lines reference solver (:func:`plant.reference_simulate`) is second order in the
mesh: on ``F`` and ``r·F`` times its default cells per layer the errors shrink by ``r**2``, so

    y_true ≈ y_fine + (y_fine − y_coarse) / (r**p − 1)          (p = 2)

removes the leading error term, and ``|y_fine − y_coarse| / (r**p − 1)``, the asymptotic error of
the finer run, is a conservative estimate of what is left.  The studies (trade-off, scene family)
score every model against this truth.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .curvature import CURVATURE_FLOOR
from .reference import reference_simulate
from .scene import Scene

__all__ = ["ReferenceTruth", "reference_truth", "richardson"]


@dataclass(frozen=True)
class ReferenceTruth:
    """Richardson-extrapolated reference run and its uncertainty.

    Attributes
    ----------
    t : ndarray
        Output times [s].
    T_heater : ndarray
        Extrapolated heater temperature [°C].
    curvature : ndarray
        Extrapolated curvature [1/m].
    refinements : tuple of int
        The two multiples (coarse, fine) of the reference solver's default cells per layer.
    cells : tuple of tuple of int
        Cells per layer of the coarse and of the fine run.
    uncertainty_T_heater_K : float
        max abs(T_fine − T_coarse) / (r**p − 1) [K].
    uncertainty_radius_rel : float
        max over samples with abs(κ) ≥ ``CURVATURE_FLOOR`` (R ≤ 1 m) of
        abs(κ_fine − κ_coarse) / ((r**p − 1) abs(κ)) [-]; 0 if the strip never bends that far.
    time_s : float
        Wall time of building the truth (default-mesh probe and both runs) [s].
    """

    t: NDArray[np.float64]
    T_heater: NDArray[np.float64]
    curvature: NDArray[np.float64]
    refinements: tuple[int, int]
    cells: tuple[tuple[int, ...], tuple[int, ...]]
    uncertainty_T_heater_K: float
    uncertainty_radius_rel: float
    time_s: float


def richardson(
    coarse: NDArray[np.float64], fine: NDArray[np.float64], ratio: float, order: float = 2.0
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Richardson extrapolation of two runs whose meshes differ by ``ratio``.

    Parameters
    ----------
    coarse, fine : ndarray
        The same quantity (any unit) from the coarse and the fine run.
    ratio : float
        Refinement of the fine run over the coarse one (> 1) [-].
    order : float
        Convergence order of the scheme (> 0) [-].

    Returns
    -------
    extrapolated : ndarray
        ``fine + (fine − coarse) / (ratio**order − 1)``.
    error_estimate : ndarray
        ``|fine − coarse| / (ratio**order − 1)``, the asymptotic error of the fine run.
    """
    if not (math.isfinite(ratio) and ratio > 1.0):
        raise ValueError(f"ratio must be a finite number > 1, got {ratio!r}")
    if not (math.isfinite(order) and order > 0.0):
        raise ValueError(f"order must be a finite number > 0, got {order!r}")
    coarse, fine = np.asarray(coarse, dtype=float), np.asarray(fine, dtype=float)
    if coarse.shape != fine.shape:
        raise ValueError(
            f"coarse and fine must have the same shape, got {coarse.shape} and {fine.shape}"
        )
    denom = ratio**order - 1.0
    diff = fine - coarse
    return fine + diff / denom, np.abs(diff) / denom


def reference_truth(
    scene: Scene,
    times: ArrayLike | None = None,
    refinements: Sequence[int] = (4, 8),
    *,
    rtol: float = 1e-8,
    atol: float = 1e-8,
    order: float = 2.0,
) -> ReferenceTruth:
    """Reference runs on two refinements of the default mesh, Richardson-extrapolated.

    Parameters
    ----------
    scene : Scene
        The situation.
    times : array_like, optional
        Output times [s] (default ``scene.simulation.times``).
    refinements : sequence of two int
        (F_coarse, F_fine), increasing positive integers: multiples of the reference solver's
        default cells per layer (its tolerance-driven mesh).
    rtol : float
        Relative tolerance of the reference integrator [-] (tight, so the time error stays far
        below the spatial one).  Tighter than 1e-8 can stall its Newton iteration on fine meshes
        of fast schedules.
    atol : float
        Absolute tolerance of the reference integrator [K].
    order : float
        Spatial convergence order of the reference scheme [-] (2: vertex-centred finite volumes).

    Returns
    -------
    ReferenceTruth
        Extrapolated ``T_heater`` [°C] and ``curvature`` [1/m] with their uncertainty.

    Raises
    ------
    ValueError
        If ``refinements`` is not two increasing positive integers.
    RuntimeError
        If the reference integrator fails on a mesh (the caller may retry coarser).
    """
    factors = tuple(int(f) for f in refinements)
    if (
        len(factors) != 2
        or not (1 <= factors[0] < factors[1])
        or any(f != r for f, r in zip(factors, refinements, strict=True))
    ):
        raise ValueError(
            f"refinements (factors) must be two increasing positive integers, got {refinements!r}"
        )
    f_coarse, f_fine = factors
    start = time.perf_counter()
    t = scene.simulation.times if times is None else np.asarray(times, dtype=float)
    # the default mesh depends on the scene only: a two-sample probe reports it cheaply
    base = [int(c) for c in reference_simulate(scene, times=t[:2]).info["cells_per_layer"]]
    cells = (tuple(f_coarse * c for c in base), tuple(f_fine * c for c in base))
    coarse, fine = (
        reference_simulate(scene, cells=list(c), rtol=rtol, atol=atol, times=t) for c in cells
    )
    ratio = f_fine / f_coarse
    T_true, T_err = richardson(coarse.T_heater, fine.T_heater, ratio, order)
    k_true, k_err = richardson(coarse.curvature, fine.curvature, ratio, order)
    sel = np.abs(k_true) >= CURVATURE_FLOOR
    unc_r = float(np.max(k_err[sel] / np.abs(k_true[sel]))) if np.any(sel) else 0.0
    return ReferenceTruth(
        t=t,
        T_heater=T_true,
        curvature=k_true,
        refinements=(f_coarse, f_fine),
        cells=cells,
        uncertainty_T_heater_K=float(np.max(T_err, initial=0.0)),
        uncertainty_radius_rel=unc_r,
        time_s=time.perf_counter() - start,
    )
