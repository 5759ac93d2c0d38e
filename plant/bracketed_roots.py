"""Vectorised root refinement: many bracketed roots of many functions refined at once.

Each of m problems has a bracket [loᵢ, hiᵢ] with fᵢ(loᵢ) < 0 ≤ fᵢ(hiᵢ).  :func:`refine_roots`
runs the Illinois variant of false position on all of them together: a problem leaves the
working set as soon as its bracket has shrunk to rounding, so each iteration only evaluates the
problems still open, and a bracket never loses its root.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

__all__ = ["RootFunction", "refine_roots"]

#: f(x, rows): the functions of problems ``rows`` at their points ``x`` (both 1-D, same length).
RootFunction = Callable[[NDArray[np.float64], NDArray[np.intp]], NDArray[np.float64]]


def refine_roots(
    fun: RootFunction,
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
    f_lo: NDArray[np.float64],
    f_hi: NDArray[np.float64],
    rel_width: float = 4.0 * float(np.finfo(float).eps),
    max_iter: int = 200,
) -> NDArray[np.float64]:
    """Roots of m bracketed problems, refined together by Illinois (modified false position).

    Parameters
    ----------
    fun : RootFunction
        ``fun(x, rows)``: the values of the functions of problems ``rows`` at points ``x``.
    lo, hi : ndarray, shape (m,)
        Brackets, lo < hi (or lo == hi for a root already known).
    f_lo, f_hi : ndarray, shape (m,)
        Function values at the ends: f_lo < 0 ≤ f_hi.
    rel_width : float
        A problem is done when hi − lo ≤ rel_width · abs(hi) (or its function is exactly 0).
    max_iter : int
        Iteration cap (the bracket halves at least every other step, so 200 reaches rounding).

    Returns
    -------
    ndarray, shape (m,)
        The points where f hit 0 exactly, else the midpoints of the final brackets.
    """
    lo, hi = np.array(lo, dtype=float), np.array(hi, dtype=float)
    g_lo, g_hi = np.array(f_lo, dtype=float), np.array(f_hi, dtype=float)
    root = 0.5 * (lo + hi)
    side = np.zeros(lo.size, dtype=np.int8)
    rows = np.flatnonzero(hi - lo > rel_width * np.abs(hi))
    for _ in range(max_iter):
        if rows.size == 0:
            break
        a, b, ga, gb = lo[rows], hi[rows], g_lo[rows], g_hi[rows]
        with np.errstate(invalid="ignore", divide="ignore"):  # a flat bracket: bisect instead
            x = (a * gb - b * ga) / (gb - ga)
        x = np.where((x > a) & (x < b), x, 0.5 * (a + b))
        g = fun(x, rows)
        left = g < 0.0  # the root lies above x
        lo[rows] = np.where(left, x, a)
        hi[rows] = np.where(left, b, x)
        # Illinois: halve the value kept at the end that has not moved twice running
        stale = side[rows]
        g_lo[rows] = np.where(left, g, np.where(stale == -1, 0.5 * ga, ga))
        g_hi[rows] = np.where(left, np.where(stale == 1, 0.5 * gb, gb), g)
        side[rows] = np.where(left, 1, -1)
        exact = g == 0.0
        root[rows] = np.where(exact, x, 0.5 * (lo[rows] + hi[rows]))
        done = exact | (hi[rows] - lo[rows] <= rel_width * np.abs(hi[rows]))
        rows = rows[~done]
    return root
