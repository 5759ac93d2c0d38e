"""The curvature integral split at the shrink curve's knots: the quadrature check's reference.

Across an active layer the curvature integrand E·ε⁰(T(z))·(z_b − z)/D_c is smooth where the
profile T(z) stays inside one piece of the piecewise-linear shrink table and has a kink where it
crosses a knot, so plain Gauss quadrature converges only like n⁻² there.  Here the profile
across each layer is replaced by T_q, the polynomial interpolating it at the q Gauss points of
a :class:`plant.CurvatureMap` (degree q − 1; the profile is a smooth sum of mode shapes inside
a layer), and the integral of ε⁰(T_q) is computed exactly:

    ε⁰(T) = f_r(T) + Σ_k Δs_k (±(T − T_k))₊,

f_r the affine piece of the table at the layer's bottom temperature T_r and Δs_k the slope jump
at knot T_k (the sign + for knots above T_r).  The affine part is the q-point Gauss sum (exact
for a polynomial of degree q); each hinge a knot crosses inside the layer is integrated piece by
piece between the roots of T_q − T_k (found from the sign changes at the Gauss points and the
layer's ends, refined by safeguarded Newton steps) with ⌈(q + 1)/2⌉ Gauss points per piece,
exact for T_q.  What is left is T − T_q, estimated by the last two Legendre coefficients of T_q
(:func:`split_reference` returns it as a curvature allowance) and two roots between neighbouring
Gauss points, which are not seen (their piece is second order small).
"""

from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from .curvature import CurvatureMap, SectionProperties, _curve_pieces
from .scene import Layer

__all__ = ["split_reference"]

_NEWTON_STEPS = 40  # at most, per root (bisection where Newton fails: 2⁻⁴⁰ of a cell); the
# integral's error is O(δ²) in a root's error δ


@lru_cache(maxsize=64)
def _interpolation_data(q: int) -> tuple[NDArray[np.float64], ...]:
    """Gauss nodes and weights, the monomial and Legendre transforms, the end rows.

    ``to_monomial`` maps values at the Gauss points to the monomial coefficients (in x ∈ [−1, 1])
    of their interpolant; ``integrals[j]`` maps them to those of ∫ T_q(x) xʲ dx (j = 0, 1).
    """
    x, lam = np.polynomial.legendre.leggauss(q)
    legendre = np.polynomial.legendre.legvander(x, q - 1)  # (q, q): P_k(x_j)
    to_coeffs = (legendre * lam[:, None]).T * ((2 * np.arange(q) + 1) / 2.0)[:, None]
    ends = np.vstack([(-1.0) ** np.arange(q), np.ones(q)])  # P_k(−1), P_k(1)
    edge_rows = ends @ to_coeffs  # (2, q): T_q at x = −1 and 1
    # the interpolant's monomial coefficients; the profile across a layer is nearly linear, so
    # after subtracting the knot temperature they are small and Horner's rule loses little
    to_monomial = np.linalg.solve(np.vander(x, q, increasing=True), np.eye(q))
    k = np.arange(q)
    integrals = np.zeros((2, q + 2, q))
    integrals[0, k + 1, k] = 1.0 / (k + 1)  # ∫ xᵏ dx = xᵏ⁺¹/(k + 1)
    integrals[1, k + 2, k] = 1.0 / (k + 2)  # ∫ xᵏ⁺¹ dx
    out: tuple[NDArray[np.float64], ...] = tuple(
        np.asarray(item, dtype=float)
        for item in (
            x,
            lam,
            to_coeffs[-2:],
            edge_rows,
            to_monomial,
            integrals[0] @ to_monomial,
            integrals[1] @ to_monomial,
        )
    )
    for item in out:
        item.setflags(write=False)
    return out


def _powers(at: NDArray[np.float64], count: int) -> NDArray[np.float64]:
    """(count, points): at⁰ … at^(count−1), from one cumulative product over the rows."""
    powers = np.empty((count, at.size))
    powers[0] = 1.0
    powers[1:] = at
    np.cumprod(powers, axis=0, out=powers)
    return powers


def _poly(coeffs: NDArray[np.float64], at: NDArray[np.float64]) -> NDArray[np.float64]:
    """Σₖ coeffs[k, p] at[p]ᵏ for each column p: ``coeffs`` (degree + 1, points).

    A few array operations instead of a loop over the degree (the arrays are small, so the
    operations' count is the cost).
    """
    powers = _powers(at, coeffs.shape[0])
    powers *= coeffs
    return np.asarray(powers.sum(axis=0), dtype=float)


def _newton(
    coeffs: NDArray[np.float64],
    slope_coeffs: NDArray[np.float64],
    x: NDArray[np.float64],
    a: NDArray[np.float64],
    b: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """One Newton step on each polynomial, kept inside [a, b]; (new x, g at the old x)."""
    powers = _powers(x, coeffs.shape[0])
    g = np.einsum("kp,kp->p", powers, coeffs)
    slope = np.einsum("kp,kp->p", powers[:-1], slope_coeffs)
    with np.errstate(divide="ignore", invalid="ignore"):
        step = np.where(slope != 0.0, g / slope, 0.0)
    return np.clip(x - step, a, b), g


def _roots(
    coeffs: NDArray[np.float64],
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    ga: NDArray[np.float64],
    gb: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Roots in [a, b] of the polynomials ``coeffs`` (degree + 1, roots), g(a)·g(b) ≤ 0.

    Two Newton steps from the secant through the bracket's ends (the profile is nearly linear
    across a cell between two Gauss points: on the bundled scenes that is converged); the roots
    where |g| is still above 1e-10 K then go through a bracketed search (:func:`_bracketed`).
    """
    q = coeffs.shape[0]
    slope_coeffs = coeffs[1:] * np.arange(1, q)[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        x = np.clip(a - ga * (b - a) / (gb - ga), a, b)
    x = np.where(np.isfinite(x), x, 0.5 * (a + b))
    x = _newton(coeffs, slope_coeffs, x, a, b)[0]
    x = _newton(coeffs, slope_coeffs, x, a, b)[0]
    g = _poly(coeffs, x)
    loose = np.flatnonzero(~(np.abs(g) <= 1e-10))
    if loose.size:
        x[loose] = _bracketed(coeffs[:, loose], a[loose], b[loose], ga[loose])
    return x


def _bracketed(
    coeffs: NDArray[np.float64],
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    ga: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Roots in [a, b] by Newton steps, the bracket kept and halved where a step leaves it."""
    q = coeffs.shape[0]
    slope_coeffs = coeffs[1:] * np.arange(1, q)[:, None]
    x = 0.5 * (a + b)
    for _ in range(_NEWTON_STEPS):
        powers = _powers(x, q)
        g = np.einsum("kp,kp->p", powers, coeffs)
        slope = np.einsum("kp,kp->p", powers[:-1], slope_coeffs)
        left = np.signbit(g) == np.signbit(ga)  # the root lies right of x
        a, ga = np.where(left, x, a), np.where(left, g, ga)
        b = np.where(left, b, x)
        with np.errstate(divide="ignore", invalid="ignore"):
            step = x - g / slope
        inside = (step > a) & (step < b)  # False for NaN
        # |g| ≤ 1e-10 K: within the evaluation's rounding (the root then matters to O(g²))
        settled = np.abs(g) <= 1e-10
        new = np.where(settled, x, np.where(inside, step, 0.5 * (a + b)))
        done = bool(np.all(settled | (np.abs(new - x) <= 1e-10)))
        x = new
        if done:
            break
    return np.asarray(x, dtype=float)


@lru_cache(maxsize=256)
def _hinge_data(q: int, arm: tuple[float, float]) -> tuple[NDArray[np.float64], ...]:
    """What :func:`_hinges` needs of the Gauss count q and the arm (c₀, c₁), computed once.

    The monomial transform, the cells' edges −1, x₁ … x_q, 1, the map to the antiderivative of
    (T_q − level)(c₀ + c₁x) and the rows evaluating it at −1 and 1.
    """
    x, _, _, _, to_monomial, int0, int1 = _interpolation_data(q)
    out: tuple[NDArray[np.float64], ...] = (
        to_monomial,
        np.concatenate([[-1.0], x, [1.0]]),
        arm[0] * int0 + arm[1] * int1,
        np.vstack([(-1.0) ** np.arange(q + 2), np.ones(q + 2)]),
    )
    for item in out:
        item.setflags(write=False)
    return out


def _hinges(
    values: NDArray[np.float64],
    edges: NDArray[np.float64],
    level: NDArray[np.float64],
    sign: NDArray[np.float64],
    arm: tuple[float, float],
) -> NDArray[np.float64]:
    """∫₋₁¹ (sign·(T_q − level))₊ · (c₀ + c₁ x) dx per column, T_q given at the Gauss points.

    ``values`` (q, columns) are T_q at the Gauss points, ``edges`` (2, columns) at −1 and 1;
    ``level`` [°C] and ``sign`` (±1) one per column; ``arm`` = (c₀, c₁).
    """
    q, n = values.shape
    to_monomial, grid, antiderivative, end_rows = _hinge_data(q, arm)
    g = np.vstack([edges[:1], values, edges[1:]]) - level  # (q + 2, columns)
    shifted = values - level
    coeffs = to_monomial @ shifted  # (q, columns): T_q − level, monomial
    cross = np.signbit(g[:-1]) != np.signbit(g[1:])
    col, cell = np.nonzero(cross.T)  # by column, then cell: each column's roots in order
    roots = _roots(coeffs[:, col], grid[cell], grid[cell + 1], g[cell, col], g[cell + 1, col])
    # Σ over the pieces on the positive side of F(end) − F(start), F the antiderivative of
    # (T_q − level)(c₀ + c₁x): the pieces alternate in sign, so each root ends a positive piece
    # (+F) or starts one (−F), as the cell left of it says; the layer's ends likewise
    anti = antiderivative @ shifted  # (q + 2, columns)
    positive = ~np.signbit(sign[None, :] * g)  # (q + 2, columns)
    at_roots = _poly(anti[:, col], roots) * np.where(positive[cell, col], 1.0, -1.0)
    ends = end_rows @ anti  # F(−1), F(1)
    share = np.where(positive[-1], ends[1], 0.0) - np.where(positive[0], ends[0], 0.0)
    share += np.bincount(col, weights=at_roots, minlength=n)
    return np.asarray(sign * share, dtype=float)


class _LayerConstants(NamedTuple):
    """What :func:`_layer_reference` needs of one layer and Gauss count but the temperatures."""

    weights: NDArray[np.float64]  #: Gauss weight × E(z_b − z)/D_c · dz/dx at each point
    total: float  #: their sum
    abs_total: float  #: the sum of their magnitudes
    arm: tuple[float, float]  #: (c₀, c₁) of E(z_b − z)/D_c · dz/dx = c₀ + c₁ x
    s_max: float  #: the steepest eigenstrain slope [1/K]
    #: (knots, strains, slopes) of the shrink table, or None without one
    pieces: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]] | None
    live_knots: NDArray[np.float64]  #: the knots where the slope jumps [°C]
    live_jumps: NDArray[np.float64]  #: the jumps there [1/K]


@lru_cache(maxsize=256)
def _layer_constants(
    layers: tuple[Layer, ...], layer_index: int, section: SectionProperties, q: int
) -> _LayerConstants | None:
    """The temperature-independent part of one layer's reference; None for an unusual table."""
    layer = layers[layer_index]
    x, lam = _interpolation_data(q)[:2]
    z0 = float(np.sum([lay.thickness for lay in layers[:layer_index]]))
    half = 0.5 * layer.thickness
    scale = layer.modulus * half / section.bending
    arm = (scale * (section.neutral_axis - z0 - half), -scale * half)  # E(z_b − z)/D_c · dz/dx
    weights = lam * (arm[0] + arm[1] * x)
    weights.setflags(write=False)
    s_max = abs(layer.thermal_expansion)
    pieces = None
    live_knots = live_jumps = np.zeros(0)
    if layer.shrink_strain is not None:
        pieces = _curve_pieces(layer.shrink_strain)
        if pieces is None:
            return None
        knots, _, slopes = pieces
        s_max += float(np.max(np.abs(slopes)))
        jumps = np.diff(slopes)  # Δs_k at knot k
        live = np.flatnonzero(jumps != 0.0)
        live_knots, live_jumps = knots[live], jumps[live]
    total, abs_total = float(np.sum(weights)), float(np.sum(np.abs(weights)))
    return _LayerConstants(weights, total, abs_total, arm, s_max, pieces, live_knots, live_jumps)


def _layer_reference(
    cmap: CurvatureMap, layer_index: int, rows: NDArray[np.float64], q: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """(κ share [1/m], allowance [1/m]) of one active layer; None for an unusual table."""
    const = _layer_constants(cmap.layers, layer_index, cmap.section, q)
    if const is None:
        return None
    tail, edge_rows = _interpolation_data(q)[2:4]
    alpha = cmap.layers[layer_index].thermal_expansion
    total = const.total
    weighted = const.weights @ rows  # Σ w T: the affine part's integral per unit slope
    kappa = alpha * (weighted - total * cmap.ambient)
    if const.pieces is not None:
        knots, table, slopes = const.pieces
        edges = edge_rows @ rows  # (2, samples): T_q at x = −1 and 1
        t_r = edges[0]
        seg = np.searchsorted(knots, t_r, side="right") - 1
        at = np.maximum(seg, 0)
        rate = slopes[seg + 1]
        kappa -= rate * weighted + total * (table[at] - rate * knots[at])
        lo = np.minimum(rows.min(axis=0), edges.min(axis=0))
        hi = np.maximum(rows.max(axis=0), edges.max(axis=0))
        live_knots = const.live_knots[:, None]
        inside = (lo[None, :] < live_knots) & (live_knots < hi[None, :])
        k_idx, sample = np.nonzero(inside)
        if sample.size:
            level = const.live_knots[k_idx]
            sign = np.where(level > t_r[sample], 1.0, -1.0)
            share = _hinges(rows[:, sample], edges[:, sample], level, sign, const.arm)
            # the shrink strain enters ε⁰ with a minus
            kappa -= np.bincount(
                sample, weights=const.live_jumps[k_idx] * share, minlength=kappa.size
            )
    spread = np.abs(tail @ rows).sum(axis=0)  # |c_{q−2}| + |c_{q−1}|: the size of T − T_q [K]
    allowance = const.s_max * const.abs_total * spread
    return kappa, allowance


def split_reference(
    cmap: CurvatureMap, rows: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """Curvature [1/m] of profiles at a map's nodes, integrated exactly between knot crossings.

    Parameters
    ----------
    cmap : CurvatureMap
        A Gauss map (the same count q in every active layer; q ≥ 4).
    rows : ndarray, shape (n_nodes, n_samples)
        Temperatures at its nodes [°C], finite.

    Returns
    -------
    (ndarray, ndarray) or None
        The curvature of the degree-(q − 1) interpolant of each layer's profile [1/m] and an
        estimate of its distance from the profile's own curvature [1/m] (the steepest eigenstrain
        slope × Σ|weights| × the last two Legendre coefficients); None for a table
        :func:`plant.curvature` cannot split (the caller keeps plain Gauss quadrature).
    """
    kappa = np.zeros(rows.shape[1])
    allowance = np.zeros(rows.shape[1])
    if not np.all(np.isfinite(rows)):
        return None
    for i, first, stop in cmap._ranges:
        q = stop - first
        if q < 4:
            return None
        out = _layer_reference(cmap, i, rows[first:stop], q)
        if out is None:
            return None
        kappa += out[0]
        allowance += out[1]
    return kappa, allowance
