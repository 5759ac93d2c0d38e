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
        μ [1/s] and input gains bₙ.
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
    return _states_at(
        np.asarray(rates, dtype=float),
        np.asarray(gains, dtype=float),
        *_check_segments(starts, levels),
        np.asarray(t, dtype=float),
        segment_start_states(rates, gains, starts, levels, x0),
    )


def _states_at(
    mu: NDArray[np.float64],
    b: NDArray[np.float64],
    s: NDArray[np.float64],
    u: NDArray[np.float64],
    t: NDArray[np.float64],
    x_start: NDArray[np.float64],
) -> NDArray[np.float64]:
    seg = np.searchsorted(s, t, side="right") - 1
    tau = (t - s[seg])[:, None]
    forced = b[None, :] * u[seg, None] * lag_integral(mu[None, :], tau)
    return x_start[seg] * np.exp(-mu[None, :] * tau) + forced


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
    x_start = segment_start_states(mu, b, s, u, x0)
    out = np.empty((tt.size, c.shape[0]))
    chunk = max(1, _CHUNK_ELEMENTS // max(mu.size, c.shape[0], 1))
    d = None if feedthrough is None else np.asarray(feedthrough, dtype=float)
    for lo in range(0, tt.size, chunk):
        tc = tt[lo : lo + chunk]
        out[lo : lo + chunk] = _states_at(mu, b, s, u, tc, x_start) @ c.T
        if d is not None:
            left = np.searchsorted(s, tc, side="left") - 1
            u_left = np.where(left >= 0, u[np.maximum(left, 0)], 0.0)
            out[lo : lo + chunk] += u_left[:, None] * d[None, :]
    return out
