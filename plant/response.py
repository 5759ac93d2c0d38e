"""Exact response of the diagonal modal system to piecewise-constant input.

Each mode obeys dxₙ/dt = −μₙ xₙ + bₙ u(t).  For u constant on a segment starting at t_k,

    xₙ(t) = xₙ(t_k) e^{−μₙ (t − t_k)} + bₙ u_k (1 − e^{−μₙ (t − t_k)}) / μₙ,

which is exact, so pulses, duty cycles and PWM need no ODE solver.  Outputs are y = C x + D u, where
the optional feedthrough D carries the steady contribution of the modes left out ("static
correction").  Temperature is continuous in time, so at an output instant that coincides with a
switch the feedthrough uses the input's *left* limit: the dropped fast modes have not moved yet.

:func:`modal_response` also returns the largest of a second group of outputs (the temperature
profile behind ``T_max``) without evaluating every one of them at every sample, using a rigorous
bound on each output's exponential series; the result is still the exact maximum.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "lag_integral",
    "modal_outputs",
    "modal_response",
    "modal_states",
    "segment_start_states",
]

# Bound on the (samples × modes) work arrays, in elements, so memory stays flat on long grids.
_CHUNK_ELEMENTS = 1 << 21
# Multiply-adds per tile product (bounds the tile length, see _uniform_outputs), and the range
# of tile lengths [samples]
_TILE_WORK = 1 << 17
_TILE_RANGE = (256, 4096)
# Up to this many samples the direct evaluation (one exponential per sample and mode, one product
# for all rows) beats the uniform-grid tiles, whose cost per segment and tile dominates on short
# grids (measured on paper-calibrated-pulsed: 76 samples 0.135 against 0.525 ms, 3001 samples
# 0.52 against 0.95 ms, 6001 samples 1.93 against 1.00 ms)
_DIRECT_MAX_SAMPLES = 2048
# Samples per block of the peak bound (see _run_peak)
_BLOCK = 64
# Magnitudes below _TINY (decay factors, coefficients) are flushed to exact 0: see _decay_table
_TINY = 1e-150
_TINY_EXPONENT = float(-np.log(_TINY))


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
    starts: ArrayLike, levels: ArrayLike, columns: bool = False
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Checked segments: ``levels`` of shape (S,), or (S, K) for K input columns."""
    s = np.asarray(starts, dtype=float)
    u = np.asarray(levels, dtype=float)
    if columns and (s.ndim != 1 or s.size == 0 or u.ndim != 2 or u.shape[0] != s.size):
        raise ValueError(f"levels must be a finite (S={s.size}, K) array, got shape {u.shape}")
    if not columns and (s.ndim != 1 or s.shape != u.shape or s.size == 0):
        raise ValueError("starts and levels must be equal-length 1-D arrays with >= 1 entry")
    if s[0] != 0.0 or np.any(np.diff(s) <= 0):
        raise ValueError("starts must begin at 0 and increase strictly")
    if not np.all(np.isfinite(u)):
        raise ValueError("levels must be finite")
    return s, u


class ResponseInputs(NamedTuple):
    """The checked arrays of a modal response (:func:`checked_inputs`)."""

    rates: NDArray[np.float64]
    gains: NDArray[np.float64]
    output_matrix: NDArray[np.float64]
    feedthrough: NDArray[np.float64] | None
    peak_matrix: NDArray[np.float64] | None
    peak_feedthrough: NDArray[np.float64] | None
    starts: NDArray[np.float64]
    levels: NDArray[np.float64]
    t: NDArray[np.float64]


def checked_inputs(
    system: tuple[ArrayLike, ArrayLike, ArrayLike, ArrayLike | None],
    peak: tuple[ArrayLike | None, ArrayLike | None],
    segments: tuple[ArrayLike, ArrayLike],
    t: ArrayLike,
    columns: bool = False,
) -> ResponseInputs:
    """The one set of input checks of :func:`modal_response` and :func:`plant.batched_outputs`.

    Parameters
    ----------
    system : tuple
        (rates μ [1/s] (> 0), gains bₙ, output matrix C (p, n), feedthrough D (p,) or None).
    peak : tuple
        (peak matrix P (r ≥ 1, n) or None, its feedthrough E (r,) or None).
    segments : tuple
        (starts [s], levels): ``starts[0] == 0``, strictly increasing; levels (S,), or (S, K)
        with ``columns``.
    t : array_like
        Output times [s], finite and ≥ 0.
    columns : bool
        Whether ``levels`` holds K input columns.

    Raises
    ------
    ValueError
        Naming the first argument that is out of shape or range.
    """
    rates, gains, output_matrix, feedthrough = system
    mu = np.asarray(rates, dtype=float)
    b = np.asarray(gains, dtype=float)
    if mu.ndim != 1 or np.any(mu <= 0):
        raise ValueError(
            "rates must be a 1-D array of values > 0 (a zero rate is a singular plant)"
        )
    if b.shape != mu.shape:
        raise ValueError(f"gains must have one entry per rate ({mu.size}), got shape {b.shape}")
    c = np.atleast_2d(np.asarray(output_matrix, dtype=float))
    if c.shape[1] != mu.size:
        raise ValueError(f"output_matrix has {c.shape[1]} columns for {mu.size} modes")
    d = None if feedthrough is None else np.asarray(feedthrough, dtype=float)
    if d is not None and d.shape != (c.shape[0],):
        raise ValueError(f"feedthrough must have shape ({c.shape[0]},), got {d.shape}")
    pk = None if peak[0] is None else np.atleast_2d(np.asarray(peak[0], dtype=float))
    e = None if peak[1] is None else np.asarray(peak[1], dtype=float)
    if pk is not None and (pk.shape[1] != mu.size or pk.shape[0] == 0):
        raise ValueError(f"peak_matrix must have shape (r >= 1, {mu.size}), got {pk.shape}")
    if e is not None and (pk is None or e.shape != (pk.shape[0],)):
        raise ValueError("peak_feedthrough needs a peak_matrix and one entry per row of it")
    s, u = _check_segments(*segments, columns=columns)
    tt = np.asarray(t, dtype=float)
    if tt.ndim != 1 or (tt.size and (not np.all(np.isfinite(tt)) or tt.min() < 0)):
        raise ValueError("t must be a 1-D array of finite output times >= 0 [s]")
    return ResponseInputs(mu, b, c, d, pk, e, s, u, tt)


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
    return modal_response(rates, gains, output_matrix, starts, levels, t, feedthrough, x0)[0]


def modal_response(
    rates: ArrayLike,
    gains: ArrayLike,
    output_matrix: ArrayLike,
    starts: ArrayLike,
    levels: ArrayLike,
    t: ArrayLike,
    feedthrough: ArrayLike | None = None,
    x0: ArrayLike | None = None,
    peak_matrix: ArrayLike | None = None,
    peak_feedthrough: ArrayLike | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    """Outputs y = C x + D u(t⁻) and, optionally, the largest of a second group of outputs.

    Parameters
    ----------
    rates, gains, output_matrix, starts, levels, t, feedthrough, x0
        As for :func:`modal_outputs`.
    peak_matrix : array_like, shape (r, n), optional
        Rows Pᵢ of a second output group w = P x + E u(t⁻) (e.g. a temperature profile) of which
        only the largest value per sample is wanted.
    peak_feedthrough : array_like, shape (r,), optional
        E, the group's static correction (applied like ``feedthrough``).

    Returns
    -------
    outputs : ndarray, shape (m, p)
        As :func:`modal_outputs` returns.
    peak : ndarray, shape (m,) or None
        maxᵢ wᵢ(t) at each sample (``None`` without ``peak_matrix``).

    Notes
    -----
    On a uniform grid of more than 2048 samples the peak is found without evaluating every row at
    every sample (on shorter grids every row is evaluated directly), but it is
    still the exact maximum over all rows (to rounding): inside a segment each difference
    wᵢ − w_r to a reference row r is a constant plus a sum of decaying exponentials
    Σₙ aₙ e^{−μₙ τ}, so over a block of samples τ ∈ [τa, τb] it is bounded above by the constant
    plus Σ_{aₙ>0} aₙ e^{−μₙ τa} + Σ_{aₙ<0} aₙ e^{−μₙ τb}.  Only rows whose bound is positive on a
    block are evaluated there; the reference row is evaluated everywhere.
    """
    mu, b, c, d, pk, e, s, u, tt = checked_inputs(
        (rates, gains, output_matrix, feedthrough),
        (peak_matrix, peak_feedthrough),
        (starts, levels),
        t,
    )
    x_start = segment_start_states(mu, b, s, u, x0)
    if tt.size > _DIRECT_MAX_SAMPLES:
        steps = np.diff(tt)
        spacing = float(steps[0])
        if spacing > 0 and np.all(np.abs(steps - spacing) <= 1e-9 * max(spacing, float(tt[-1]))):
            out, peak = _uniform_outputs(mu, b, c, s, u, tt, spacing, x_start, d, pk, e)
            return out.T, peak
    # (p, m) layout: samples contiguous, so per-sample reductions over outputs are fast
    rows = c if pk is None else np.vstack([c, pk])
    feed = d
    if pk is not None and (d is not None or e is not None):
        feed = np.concatenate(
            [np.zeros(c.shape[0]) if d is None else d, np.zeros(pk.shape[0]) if e is None else e]
        )
    out = np.empty((rows.shape[0], tt.size))
    chunk = max(1, _CHUNK_ELEMENTS // max(mu.size, rows.shape[0], 1))
    for lo in range(0, tt.size, chunk):
        tc = tt[lo : lo + chunk]
        block = rows @ _states_at(mu, b, s, u, tc, x_start)
        if feed is not None:
            left = np.searchsorted(s, tc, side="left") - 1
            u_left = np.where(left >= 0, u[np.maximum(left, 0)], 0.0)
            block += feed[:, None] * u_left[None, :]
        out[:, lo : lo + chunk] = block
    if pk is None:
        return out.T, None
    return out[: c.shape[0]].T, out[c.shape[0] :].max(axis=0)


def _decay_table(mu: NDArray[np.float64], spacing: float, length: int) -> NDArray[np.float64]:
    """e^{−μₙ j Δ} for j = 0 … length−1, shape (n, length), with underflow flushed to exact 0.

    Entries below ``_TINY`` (1e−150) are stored as exact zeros: most of the table of a fast mode
    would otherwise be subnormal numbers, on which arithmetic is 10–100× slower on common CPUs
    (measured 40× for the output product).  The dropped terms are below 1e−150 of a modal
    amplitude.
    """
    table = np.zeros((mu.size, length))
    if length == 0 or spacing <= 0:
        table[:, :1] = 1.0
        return table
    # samples up to which each mode's exponent stays above the cutoff (μ > 0)
    reach = np.floor(_TINY_EXPONENT / (mu * spacing)) + 1.0
    live = np.minimum(float(length), reach).astype(np.int64)
    steps = spacing * np.arange(int(live.max(initial=0)))
    for i, n_live in enumerate(live):
        np.exp(-mu[i] * steps[:n_live], out=table[i, :n_live])
    return table


def _flush_tiny(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """``a`` with entries of magnitude below ``_TINY`` set to 0 (in place; see _decay_table)."""
    a[np.abs(a) < _TINY] = 0.0
    return a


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
    pk: NDArray[np.float64] | None = None,
    e: NDArray[np.float64] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    """Outputs (p, m) on a uniform grid t₀ + j·Δ, and the peak of the rows ``pk``.

    See :func:`modal_response`.

    Inside segment k the samples sit at τ = τ₀ + j·Δ after its start, so
    y_j = (C x_eq + D u_k) + (C · diag((x_k − x_eq) e^{−μτ₀})) e^{−μ j Δ}.  The grid is cut into
    tiles, each inside one segment, of about ``_TILE_WORK`` / (p (n + 1)) samples; the table
    e^{−μ j Δ} of one tile (with an extra row of ones that carries the constant part) is computed
    once and shared by all tiles, which leaves one small matrix product per tile, written
    straight into the output — (n + 1)·p multiply-adds per sample and no exponential.  Tiles keep
    the product in cache; they are also small enough for OpenBLAS to run them on one thread,
    which avoids waiting for a second thread when the cores are busy (a multi-threaded product of
    the whole grid was measured 30× slower under CPU contention).

    For the peak, the reference row (the largest at a run's last sample) is evaluated with each
    tile like the outputs, and :func:`_run_peak` then adds the other rows where they can exceed
    it.
    """
    n, p = mu.size, c.shape[0]
    out = np.empty((p, t.size))
    peak = None if pk is None else np.empty(t.size)
    # samples [firsts[k], stops[k]) lie in segment k (t ascending: a search per segment suffices)
    firsts = np.searchsorted(t, s, side="left")
    stops = np.append(firsts[1:], t.size)
    runs = [
        (int(a), int(z), k) for k, (a, z) in enumerate(zip(firsts, stops, strict=True)) if z > a
    ]
    tile = int(np.clip(_TILE_WORK // (max(p, 1) * (n + 1)), *_TILE_RANGE))
    tile = min(max(z - a for a, z, _ in runs), tile)
    table = np.empty((n + 1, tile))
    table[:n] = _decay_table(mu, spacing, tile)
    table[n] = 1.0
    coef = np.empty((p, n + 1))
    x_eq = b / mu
    for first, stop, k in runs:
        eq = x_eq * u[k]
        # level of the static correction at every sample of the run but a first one sitting on
        # the switch (handled below)
        level = u[k]
        ref_row, pcoef = -1, np.empty(0)
        if pk is not None:
            pcoef = _run_coefficients(pk, mu, x_start[k] - eq, float(t[first] - s[k]))
            pcoef[:, n] = pk @ eq + (0.0 if e is None else e * level)
            # the reference row: the largest at the run's last sample
            last = np.exp(-np.minimum(mu * spacing * (stop - 1 - first), _TINY_EXPONENT))
            ref_row = int(np.argmax(pcoef[:, :n] @ last + pcoef[:, n]))
        for lo in range(first, stop, tile):
            hi = min(lo + tile, stop)
            amp = _decayed(mu, x_start[k] - eq, float(t[lo] - s[k]))
            np.multiply(c, amp, out=coef[:, :n])
            coef[:, n] = c @ eq + (0.0 if d is None else d * level)
            _flush_tiny(coef)
            np.matmul(coef, table[:, : hi - lo], out=out[:, lo:hi])
            if pk is not None and peak is not None:
                row = np.append(pk[ref_row] * amp, pcoef[ref_row, n])
                np.matmul(_flush_tiny(row), table[:, : hi - lo], out=peak[lo:hi])
        if pk is not None and peak is not None:
            _run_peak(pcoef, ref_row, mu, spacing, peak[first:stop])
        if t[first] == s[k]:
            # exactly at the switch the feedthrough takes the left limit of the input
            before = u[k - 1] if k > 0 else 0.0
            if d is not None:
                out[:, first] += d * (before - u[k])
            if pk is not None and peak is not None and e is not None:
                peak[first] = float(np.max(pk @ x_start[k] + e * before))
    return out, peak


def _decayed(
    mu: NDArray[np.float64], amplitude: NDArray[np.float64], tau: float
) -> NDArray[np.float64]:
    """Amplitude · e^{−μτ}, with factors below ``_TINY`` flushed to 0 (τ ≥ 0 [s])."""
    exponent = mu * tau
    live = exponent < _TINY_EXPONENT
    return np.where(live, amplitude, 0.0) * np.exp(-np.where(live, exponent, 0.0))


def _run_coefficients(
    rows: NDArray[np.float64], mu: NDArray[np.float64], amplitude: NDArray[np.float64], tau: float
) -> NDArray[np.float64]:
    """(r, n + 1) array: rows · diag(amplitude e^{−μτ}) in the first n columns (last: unset)."""
    out = np.empty((rows.shape[0], mu.size + 1))
    np.multiply(rows, _decayed(mu, amplitude, tau), out=out[:, : mu.size])
    return out


def _run_peak(
    coef: NDArray[np.float64],
    ref: int,
    mu: NDArray[np.float64],
    spacing: float,
    peak: NDArray[np.float64],
) -> None:
    """Raise ``peak`` (holding row ``ref`` on one run) to the maximum over all rows of ``coef``.

    ``coef`` is (r, n + 1): row i is wᵢ(jΔ) = coef[i, n] + Σ_{ν<n} coef[i, ν] e^{−μ_ν jΔ} for
    j = 0 … L − 1 (the run's samples; ``peak`` has length L).  Row i is evaluated on a block of
    ``_BLOCK`` samples only if the upper bound of its difference to the reference row there,
    constant + Σ_{a>0} a e^{−μ τa} + Σ_{a<0} a e^{−μ τb} (a = coefficient difference, τa and τb
    the block's first and last sample), is positive.  The result is the exact maximum over all
    rows (to rounding), at the cost of a few rows where the maximum moves between rows.
    """
    n = mu.size
    length = peak.size
    if coef.shape[0] == 1 or length == 0:
        return
    _flush_tiny(coef)
    diff = coef - coef[ref]  # the reference row's own bound is 0: it is never evaluated twice
    firsts = np.arange(0, length, _BLOCK)
    lasts = np.minimum(firsts + _BLOCK, length) - 1
    bound = (
        np.maximum(diff[:, :n], 0.0) @ _decay_at(mu, spacing, firsts)
        + np.minimum(diff[:, :n], 0.0) @ _decay_at(mu, spacing, lasts)
        + diff[:, n : n + 1]
    )
    need = bound > 0.0  # (rows, blocks)
    busy = np.flatnonzero(need.any(axis=0))
    if busy.size == 0:
        return
    # contiguous runs of blocks that need work, each evaluated with the rows it needs
    cuts = np.flatnonzero(np.diff(busy) > 1) + 1
    for group in np.split(busy, cuts) if cuts.size else (busy,):
        which = need[:, group[0] : group[-1] + 1].any(axis=1)
        first, stop = int(firsts[group[0]]), int(lasts[group[-1]]) + 1
        for lo in range(first, stop, _TILE_RANGE[1]):  # bounded work arrays
            hi = min(lo + _TILE_RANGE[1], stop)
            vals = coef[which, :n] @ _decay_at(mu, spacing, np.arange(lo, hi)) + coef[which, n:]
            np.maximum(peak[lo:hi], vals.max(axis=0), out=peak[lo:hi])


def _decay_at(
    mu: NDArray[np.float64], spacing: float, steps: NDArray[np.int64]
) -> NDArray[np.float64]:
    """e^{−μₙ jΔ} for the sample offsets j in ``steps``, shape (n, len(steps)), tiny → 0."""
    exponent = np.outer(mu, spacing * steps)
    return np.where(exponent < _TINY_EXPONENT, np.exp(-np.minimum(exponent, _TINY_EXPONENT)), 0.0)
