"""Exact response of the diagonal modal system to piecewise-constant input.

Each mode obeys dxₙ/dt = −μₙ xₙ + bₙ u(t).  For u constant on a segment starting at t_k,

    xₙ(t) = xₙ(t_k) e^{−μₙ (t − t_k)} + bₙ u_k (1 − e^{−μₙ (t − t_k)}) / μₙ,

which is exact, so pulses, duty cycles and PWM need no ODE solver.  Outputs are y = C x + D u, where
the optional feedthrough D carries the steady contribution of the modes left out ("static
correction").  Temperature is continuous in time, so at an output instant that coincides with a
switch the feedthrough uses the input's *left* limit: the dropped fast modes have not moved yet.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["lag_integral", "modal_outputs", "modal_states", "segment_start_states"]

# Bound on the (samples × modes) work arrays, in elements, so memory stays flat on long grids.
_CHUNK_ELEMENTS = 1 << 21


def lag_integral(rates: ArrayLike, elapsed: ArrayLike) -> NDArray[np.float64]:
    """(1 − e^{−μτ}) / μ, accurate for small μτ (→ τ as μ → 0) [s].

    Parameters
    ----------
    rates : array_like
        μ [1/s], ≥ 0.
    elapsed : array_like
        τ [s], ≥ 0 (broadcast against ``rates``).
    """
    mu = np.asarray(rates, dtype=float)
    tau = np.asarray(elapsed, dtype=float)
    prod = mu * tau
    safe_mu = np.where(mu > 0, mu, 1.0)
    return np.where(mu > 0, -np.expm1(-prod) / safe_mu, tau)


def _check_segments(
    starts: ArrayLike, levels: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    s = np.asarray(starts, dtype=float)
    u = np.asarray(levels, dtype=float)
    if s.ndim != 1 or s.shape != u.shape or s.size == 0:
        raise ValueError("starts and levels must be equal-length 1-D arrays with >= 1 entry")
    if s[0] != 0.0 or np.any(np.diff(s) <= 0):
        raise ValueError("starts must begin at 0 and increase strictly")
    if not np.all(np.isfinite(u)):
        raise ValueError("levels must be finite")
    return s, u


def segment_start_states(
    rates: ArrayLike,
    gains: ArrayLike,
    starts: ArrayLike,
    levels: ArrayLike,
    x0: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """Modal states at every segment start.

    Parameters
    ----------
    rates : array_like, shape (n,)
        μ [1/s].
    gains : array_like, shape (n,)
        bₙ per unit input.
    starts, levels : array_like, shape (K,)
        Piecewise-constant input: ``levels[k]`` from ``starts[k]`` [s].
    x0 : array_like, shape (n,), optional
        State at t = 0 (default zero).

    Returns
    -------
    ndarray, shape (K, n)
        x(starts[k]).
    """
    mu = np.asarray(rates, dtype=float)
    b = np.asarray(gains, dtype=float)
    s, u = _check_segments(starts, levels)
    x = np.zeros((s.size, mu.size))
    x[0] = 0.0 if x0 is None else np.asarray(x0, dtype=float)
    if s.size > 1:
        lengths = np.diff(s)
        decay = np.exp(-mu[None, :] * lengths[:, None])
        forced = b[None, :] * u[:-1, None] * lag_integral(mu[None, :], lengths[:, None])
        # a linear recursion over segments; K is small (switches), the work is vectorised over n
        for k in range(1, s.size):
            x[k] = x[k - 1] * decay[k - 1] + forced[k - 1]
    return x


def modal_states(
    rates: ArrayLike,
    gains: ArrayLike,
    starts: ArrayLike,
    levels: ArrayLike,
    t: ArrayLike,
    x0: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """Exact modal states x(t) for piecewise-constant input.

    Parameters
    ----------
    rates, gains : array_like, shape (n,)
        μ [1/s] (> 0) and input gains bₙ.
    starts, levels : array_like, shape (K,)
        Input segments.
    t : array_like, shape (m,)
        Output times [s], ≥ 0, any order.
    x0 : array_like, optional
        Initial state.

    Returns
    -------
    ndarray, shape (m, n)
    """
    mu = np.asarray(rates, dtype=float)
    b = np.asarray(gains, dtype=float)
    s, u = _check_segments(starts, levels)
    x_start = segment_start_states(mu, b, s, u, x0)
    return _states_at(mu, b, s, u, np.asarray(t, dtype=float), x_start).T


def _states_at(
    mu: NDArray[np.float64],
    b: NDArray[np.float64],
    s: NDArray[np.float64],
    u: NDArray[np.float64],
    t: NDArray[np.float64],
    x_start: NDArray[np.float64],
) -> NDArray[np.float64]:
    """States at times ``t`` as a (n, m) array (modes × samples, samples contiguous)."""
    seg = np.searchsorted(s, t, side="right") - 1
    # x = x_eq + (x_k − x_eq) e^{−μτ}: one exponential per sample and mode; the absolute error is
    # eps·|x_eq|, far below any temperature tolerance
    x_eq = (b[:, None] / mu[:, None]) * u[None, :]  # (n, K)
    decay = np.exp(-mu[:, None] * (t - s[seg])[None, :])
    return x_eq[:, seg] + (x_start.T - x_eq)[:, seg] * decay


def modal_outputs(
    rates: ArrayLike,
    gains: ArrayLike,
    output_matrix: ArrayLike,
    starts: ArrayLike,
    levels: ArrayLike,
    t: ArrayLike,
    feedthrough: ArrayLike | None = None,
    x0: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """Outputs y(t) = C x(t) + D u(t⁻) of the modal system.

    Parameters
    ----------
    rates, gains : array_like, shape (n,)
        μ [1/s] and input gains bₙ.
    output_matrix : array_like, shape (p, n)
        C: mode shapes at the output points.
    starts, levels : array_like, shape (K,)
        Input segments (``starts[0] == 0``).
    t : array_like, shape (m,)
        Output times [s], ≥ 0.
    feedthrough : array_like, shape (p,), optional
        D per unit input (the static correction); applied with the input's left limit, so that
        y is continuous at switching instants and y(0) = C x0.
    x0 : array_like, optional
        Initial modal state (default zero).

    Returns
    -------
    ndarray, shape (m, p)
        A transposed view of a (p, m) array, so that each output's time series is contiguous.

    Notes
    -----
    Work is O(m · n · p); the output grid is processed in chunks so memory stays bounded.
    """
    mu = np.asarray(rates, dtype=float)
    b = np.asarray(gains, dtype=float)
    c = np.atleast_2d(np.asarray(output_matrix, dtype=float))
    s, u = _check_segments(starts, levels)
    tt = np.asarray(t, dtype=float)
    if tt.ndim != 1:
        raise ValueError("t must be 1-D")
    if tt.size and (not np.all(np.isfinite(tt)) or tt.min() < 0):
        raise ValueError("output times must be finite and >= 0")
    if c.shape[1] != mu.size:
        raise ValueError(f"output_matrix has {c.shape[1]} columns for {mu.size} modes")
    if np.any(mu <= 0):
        raise ValueError("rates must be > 0 (a zero rate is a singular plant)")
    x_start = segment_start_states(mu, b, s, u, x0)
    d = None if feedthrough is None else np.asarray(feedthrough, dtype=float)
    if tt.size > 2:
        steps = np.diff(tt)
        spacing = float(steps[0])
        if spacing > 0 and np.all(np.abs(steps - spacing) <= 1e-9 * max(spacing, float(tt[-1]))):
            return _uniform_outputs(mu, b, c, s, u, tt, spacing, x_start, d).T
    # (p, m) layout: samples contiguous, so per-sample reductions over outputs are fast
    out = np.empty((c.shape[0], tt.size))
    chunk = max(1, _CHUNK_ELEMENTS // max(mu.size, c.shape[0], 1))
    for lo in range(0, tt.size, chunk):
        tc = tt[lo : lo + chunk]
        block = c @ _states_at(mu, b, s, u, tc, x_start)
        if d is not None:
            left = np.searchsorted(s, tc, side="left") - 1
            u_left = np.where(left >= 0, u[np.maximum(left, 0)], 0.0)
            block += d[:, None] * u_left[None, :]
        out[:, lo : lo + chunk] = block
    return out.T


def _uniform_outputs(
    mu: NDArray[np.float64],
    b: NDArray[np.float64],
    c: NDArray[np.float64],
    s: NDArray[np.float64],
    u: NDArray[np.float64],
    t: NDArray[np.float64],
    spacing: float,
    x_start: NDArray[np.float64],
    d: NDArray[np.float64] | None,
) -> NDArray[np.float64]:
    """Outputs (p, m) on a uniform grid t₀ + j·Δ.

    Inside segment k the samples sit at τ = τ₀ + j·Δ after its start, so
    y_j = (C x_eq + D u_k) + (C · diag((x_k − x_eq) e^{−μτ₀})) e^{−μ j Δ}: the table e^{−μ j Δ} is
    computed once for the longest run and shared by every segment, which leaves one small matrix
    product per segment — about n·p multiply-adds per sample and no exponential.
    """
    out = np.empty((c.shape[0], t.size))
    seg = np.searchsorted(s, t, side="right") - 1
    bounds = np.flatnonzero(np.diff(seg)) + 1
    runs = np.split(np.arange(t.size), bounds)
    longest = max(r.size for r in runs)
    chunk = max(1, _CHUNK_ELEMENTS // max(mu.size, c.shape[0], 1))
    table = np.exp(-np.outer(mu, spacing * np.arange(min(longest, chunk))))
    x_eq = b / mu
    for run in runs:
        k = int(seg[run[0]])
        eq = x_eq * u[k]
        level = 0.0 if d is None else u[k]
        constant = c @ eq + (0.0 if d is None else d * level)
        for lo in range(0, run.size, chunk):
            idx = run[lo : lo + chunk]
            tau0 = float(t[idx[0]] - s[k])
            amp = (x_start[k] - eq) * np.exp(-mu * tau0)
            block = (c * amp) @ table[:, : idx.size]
            out[:, idx[0] : idx[-1] + 1] = block + constant[:, None]
        if d is not None and t[run[0]] == s[k]:
            # exactly at the switch the feedthrough takes the left limit of the input
            before = u[k - 1] if k > 0 else 0.0
            out[:, run[0]] += d * (before - u[k])
    return out
