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

from functools import lru_cache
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
# Samples per block of the peak bound, and blocks evaluated per product (see _PeakRuns)
_BLOCK = 64
_PEAK_BLOCKS = 256
_SPAN = 16  # blocks per span of the peak bound's first pass
_PEAK_ELEMENTS = 1 << 17  # the peak rows' coefficients of a batch of runs (1 MB)
_SHORT_RUN = 4  # runs of at most this many samples: every row evaluated, no bound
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
        # every |step − spacing| within the tolerance, from the extreme steps alone (a rounded
        # difference is monotone in the step)
        tol = 1e-9 * max(spacing, float(tt[-1]))
        if spacing > 0 and steps.max() - spacing <= tol and spacing - steps.min() <= tol:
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
    width = int(live.max(initial=0))
    exponent = np.outer(-mu, spacing * np.arange(width))
    dead = np.arange(width)[None, :] >= live[:, None]
    exponent[dead] = 0.0  # e^0 is cheap; these entries are zeroed below
    table[:, :width] = np.exp(exponent)
    table[:, :width][dead] = 0.0
    return table


@lru_cache(maxsize=8)  # at most (n + 1)·4096 or 131 072 entries each
def _tile_table(rates: bytes, spacing: float, length: int) -> NDArray[np.float64]:
    """The tiles' table (read-only): :func:`_decay_table` of the rates, then a row of ones.

    It depends on the modes, the spacing and the tile length only, so repeated runs of one
    plant on one grid share it (``rates``: the rates' bytes, a hashable key).
    """
    mu = np.frombuffer(rates, dtype=np.float64)
    table = np.empty((mu.size + 1, length))
    table[:-1] = _decay_table(mu, spacing, length)
    table[-1] = 1.0
    table.setflags(write=False)
    return table


def _flush_tiny(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """``a`` with entries of magnitude below ``_TINY`` set to 0 (in place; see _decay_table)."""
    a[np.abs(a) < _TINY] = 0.0
    return a


class _Runs(NamedTuple):
    """The samples of each segment that holds any: samples [first, stop) lie in segment ``seg``."""

    first: NDArray[np.int64]
    stop: NDArray[np.int64]
    seg: NDArray[np.int64]


def _sample_runs(t: NDArray[np.float64], s: NDArray[np.float64]) -> _Runs:
    """The runs of ascending samples ``t`` [s] in the segments starting at ``s`` [s]."""
    firsts = np.searchsorted(t, s, side="left")  # t ascending: a search per segment suffices
    stops = np.append(firsts[1:], t.size)
    keep = np.flatnonzero(stops > firsts)
    return _Runs(firsts[keep], stops[keep], keep)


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
    straight into the output — (n + 1)·p multiply-adds per sample and no exponential.  The
    coefficients of every tile are computed at once, and each segment's tiles go to BLAS in one
    stacked product (one small product per tile inside it).  Tiles keep the product in cache;
    they are also small enough for OpenBLAS to run them on one thread, which avoids waiting for
    a second thread when the cores are busy (a multi-threaded product of the whole grid was
    measured 30× slower under CPU contention).

    For the peak, the reference row (the largest at a run's last sample) is evaluated with each
    tile like the outputs, and :class:`_PeakRuns` then adds the other rows where they can exceed
    it.
    """
    n, p = mu.size, c.shape[0]
    rows = p if pk is None else p + 1  # the peak's reference row is evaluated as row p
    out = np.empty((rows, t.size))
    runs = _sample_runs(t, s)
    lengths = runs.stop - runs.first
    tile = int(np.clip(_TILE_WORK // (max(p, 1) * (n + 1)), *_TILE_RANGE))
    tile = min(int(lengths.max()), tile)
    table = _tile_table(mu.tobytes(), spacing, tile)
    counts = -(-lengths // tile)  # tiles per run
    # runs in batches whose work arrays stay small: the tiles' coefficients within
    # _CHUNK_ELEMENTS, the peak rows' coefficients on each run (and their bounds) within
    # _PEAK_ELEMENTS, so that they stay in cache (a fast PWM has a run per sample or two)
    tiles = (n + 1) * rows * counts
    per_run = (n + 1) * (0 if pk is None else pk.shape[0])
    batch = np.maximum(
        (np.cumsum(tiles) - tiles) // _CHUNK_ELEMENTS,
        (per_run * np.arange(counts.size)) // _PEAK_ELEMENTS,
    )
    cuts = np.concatenate([[0], np.flatnonzero(np.diff(batch)) + 1, [batch.size]])
    peak = None if pk is None else out[p]
    for lo, hi in zip(cuts[:-1].tolist(), cuts[1:].tolist(), strict=True):
        part = _Runs(runs.first[lo:hi], runs.stop[lo:hi], runs.seg[lo:hi])
        grid = (t, spacing)
        _uniform_runs((mu, b, c, d), (pk, e), (s, u, x_start), grid, part, table, out, peak)
    return out[:p], peak


def _uniform_runs(
    system: tuple[
        NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64] | None
    ],
    peak_rows: tuple[NDArray[np.float64] | None, NDArray[np.float64] | None],
    segments: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]],
    grid: tuple[NDArray[np.float64], float],
    runs: _Runs,
    table: NDArray[np.float64],
    out: NDArray[np.float64],
    peak: NDArray[np.float64] | None,
) -> None:
    """The outputs (and the peak) of the samples of ``runs`` into ``out`` (and ``peak``).

    ``system``: rates, gains, output matrix C (p, n), feedthrough D or None; ``peak_rows``: P and
    E (or None); ``segments``: starts, levels and the segment-start states; ``grid``: the output
    times [s] and their spacing [s]; ``table``: the tiles' table (its length is the tile length).
    See :func:`_uniform_outputs`.
    """
    mu, b, c, d = system
    t, spacing = grid
    pk, e = peak_rows
    s, u, x_start = segments
    n, p, tile = mu.size, c.shape[0], table.shape[1]
    # every tile: its run, its first sample and the amplitudes (x_k − x_eq) e^{−μτ} there
    counts = -(-(runs.stop - runs.first) // tile)
    ends = np.cumsum(counts)  # run i's tiles are [ends[i] − counts[i], ends[i])
    tile_run = np.repeat(np.arange(counts.size), counts)
    offsets = np.arange(int(ends[-1])) - (ends - counts)[tile_run]
    tile_first = runs.first[tile_run] + offsets * tile
    level = u[runs.seg]  # the static correction's level (a first sample on a switch: below)
    eqs = (b / mu)[None, :] * level[:, None]
    gaps = x_start[runs.seg] - eqs
    amps = _decayed_rows(mu, gaps[tile_run], t[tile_first] - s[runs.seg[tile_run]])
    coefs = np.empty((amps.shape[0], out.shape[0], n + 1))
    np.multiply(c[None, :, :], amps[:, None, :], out=coefs[:, :p, :n])
    constant = _stacked_gemv(c, eqs)  # (runs, p): C x_eq + D u_k on each run
    if d is not None:
        constant += d[None, :] * level[:, None]
    coefs[:, :p, n] = constant[tile_run]
    peaks = None
    if pk is not None:
        peaks = _PeakRuns(pk, e, mu, spacing, runs, amps[ends - counts], eqs, level)
        peaks.tile_rows(amps, tile_run, out=coefs[:, p, :])
    _flush_tiny(coefs)
    for i, (first, stop) in enumerate(zip(runs.first.tolist(), runs.stop.tolist(), strict=True)):
        _tiled_product(coefs[int(ends[i] - counts[i]) : int(ends[i])], table, out, first, stop)
    if peaks is not None and peak is not None:
        peaks.raise_peak(peak)
    _switch_samples(t, s, u, runs, x_start, out[:p], d, (pk, e, peak))


def _stacked_gemv(matrix: NDArray[np.float64], vectors: NDArray[np.float64]) -> NDArray[np.float64]:
    """``matrix @ vectors[i]`` for every row i of ``vectors``, shape (len(vectors), len(matrix)).

    A stacked matrix–vector product: the arithmetic of ``matrix @ vector``, once per row.
    """
    return np.asarray(np.matmul(matrix[None, :, :], vectors[:, :, None])[:, :, 0], dtype=float)


def _switch_samples(
    t: NDArray[np.float64],
    s: NDArray[np.float64],
    u: NDArray[np.float64],
    runs: _Runs,
    x_start: NDArray[np.float64],
    out: NDArray[np.float64],
    d: NDArray[np.float64] | None,
    peak_rows: tuple[
        NDArray[np.float64] | None, NDArray[np.float64] | None, NDArray[np.float64] | None
    ],
) -> None:
    """Exactly at a switch the feedthrough takes the input's left limit (``out``, peak in place).

    ``peak_rows``: the peak rows P, their feedthrough E and the peak (each may be None).
    """
    pk, e, peak = peak_rows
    on = np.flatnonzero(t[runs.first] == s[runs.seg])
    if on.size == 0:
        return
    first, seg = runs.first[on], runs.seg[on]
    before = np.where(seg > 0, u[np.maximum(seg - 1, 0)], 0.0)
    if d is not None:
        out[:, first] += d[:, None] * (before - u[seg])[None, :]
    if pk is not None and peak is not None and e is not None:
        at = _stacked_gemv(pk, x_start[seg]) + e[None, :] * before[:, None]
        peak[first] = at.max(axis=1)


def _tiled_product(
    coefs: NDArray[np.float64],
    table: NDArray[np.float64],
    out: NDArray[np.float64],
    first: int,
    stop: int,
) -> None:
    """``out[:, lo:hi] = coefs[i] @ table[:, :hi − lo]`` for the tiles of samples [first, stop).

    Tile i starts at ``first + i·L`` (L = the table's length); the full tiles go to BLAS in one
    stacked product, the same small product per tile as one call each.
    """
    length = table.shape[1]
    full = (stop - first) // length
    cut = first + full * length
    if full:
        view = out[:, first:cut].reshape(out.shape[0], full, length).transpose(1, 0, 2)
        np.matmul(coefs[:full], table, out=view)
    if cut < stop:
        np.matmul(coefs[full], table[:, : stop - cut], out=out[:, cut:stop])


def _decayed_rows(
    mu: NDArray[np.float64], amplitudes: NDArray[np.float64], taus: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Amplitudes[i] · e^{−μ τᵢ} for each τᵢ of ``taus`` [s] (≥ 0), factors below ``_TINY`` → 0.

    ``amplitudes`` has one row per τ; the result has its shape (len(taus), n).
    """
    exponent = mu[None, :] * taus[:, None]
    live = exponent < _TINY_EXPONENT
    return np.where(live, amplitudes, 0.0) * np.exp(-np.where(live, exponent, 0.0))


class _PeakRuns:
    """The peak rows on every run: their coefficients, reference rows and peak search.

    Row i on run k is wᵢ(jΔ) = ``coef[k, i, n]`` + Σ_{ν<n} ``coef[k, i, ν]`` e^{−μ_ν jΔ} for the
    run's samples j = 0 … L − 1; its reference row is the largest at its last sample.

    Parameters
    ----------
    pk, e : ndarray
        The peak rows P (r, n) and their feedthrough E (r,) (or None).
    mu : ndarray
        Rates [1/s].
    spacing : float
        Sample spacing Δ [s].
    runs : _Runs
        The runs of samples.
    amps, eqs : ndarray, shape (runs, n)
        (x_k − x_eq) e^{−μτ} at each run's first sample, and x_eq of its segment.
    level : ndarray, shape (runs,)
        u_k of each run's segment.
    """

    def __init__(
        self,
        pk: NDArray[np.float64],
        e: NDArray[np.float64] | None,
        mu: NDArray[np.float64],
        spacing: float,
        runs: _Runs,
        amps: NDArray[np.float64],
        eqs: NDArray[np.float64],
        level: NDArray[np.float64],
    ) -> None:
        n = mu.size
        self.mu, self.spacing, self.pk, self.runs = mu, spacing, pk, runs
        self.lengths = runs.stop - runs.first
        coef = np.empty((amps.shape[0], pk.shape[0], n + 1))
        np.multiply(pk[None, :, :], amps[:, None, :], out=coef[:, :, :n])
        coef[:, :, n] = _stacked_gemv(pk, eqs)
        if e is not None:
            coef[:, :, n] += e[None, :] * level[:, None]
        steps = (self.lengths - 1).astype(float)
        last = np.exp(-np.minimum((mu * spacing)[None, :] * steps[:, None], _TINY_EXPONENT))
        at_last = np.matmul(coef[:, :, :n], last[:, :, None])[:, :, 0] + coef[:, :, n]
        self.ref = np.argmax(at_last, axis=1)
        self.coef = _flush_tiny(coef)

    def tile_rows(
        self, amps: NDArray[np.float64], tile_run: NDArray[np.int64], out: NDArray[np.float64]
    ) -> None:
        """The reference row's coefficients on each tile (its amplitudes), into ``out``.

        ``out`` has shape (tiles, n + 1), like one row of the tiles' coefficients.
        """
        n = self.mu.size
        ref = self.ref[tile_run]
        np.multiply(self.pk[ref], amps, out=out[:, :n])
        out[:, n] = self.coef[tile_run, ref, n]

    def raise_peak(self, peak: NDArray[np.float64]) -> None:
        """Raise ``peak`` (every run holding its reference row) to the maximum over all rows.

        On a block of ``_BLOCK`` samples of a run every row is evaluated where the upper bound
        of some row's difference to the reference row there, constant + Σ_{a>0} a e^{−μ τa} +
        Σ_{a<0} a e^{−μ τb} (a = coefficient difference, τa and τb the block's first and last
        sample), is positive; elsewhere no row can exceed the reference row.  The result is the
        exact maximum over all rows (to rounding), at the cost of the blocks where the maximum
        moves between rows.  The blocks of all runs are bounded and evaluated together.
        """
        if self.coef.shape[1] == 1:  # the one row is the reference row
            return
        run, block = self._busy_blocks()
        n = self.mu.size
        # the samples of each busy block (a run's last block may be shorter): blocks of equal
        # counts together, so a product spans only the samples its blocks have
        count = np.minimum(_BLOCK, self.lengths[run] - block * _BLOCK)
        order = np.argsort(-count, kind="stable")
        run, block, count = run[order], block[order], count[order]
        for lo in range(0, run.size, _PEAK_BLOCKS):  # bounded work arrays
            k, j = run[lo : lo + _PEAK_BLOCKS], block[lo : lo + _PEAK_BLOCKS]
            lane = np.arange(int(count[lo]))  # the chunk's largest count
            steps = j[:, None] * _BLOCK + lane[None, :]  # offsets into the run, (blocks, lane)
            coef = self.coef[k]
            vals = np.matmul(coef[:, :, :n], self._decay(steps)) + coef[:, :, n:]
            inside = steps < self.lengths[k][:, None]
            where = (self.runs.first[k][:, None] + steps)[inside]
            peak[where] = np.maximum(peak[where], vals.max(axis=1)[inside])

    def _busy_blocks(self) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """(Run, block) of every block where some row's bound is positive.

        The longest runs are bounded together over their common blocks, with as many shorter
        runs as keep the padded blocks within twice the blocks they have.  The bound is first
        taken over spans of ``_SPAN`` blocks (it is larger there: the span's first sample for
        the positive terms, its last for the negative ones), then over the blocks of the spans
        where it is positive.
        """
        n = self.mu.size
        blocks = -(-self.lengths // _BLOCK)
        # runs of a few samples are evaluated without a bound (it would cost as much)
        short = self.lengths <= _SHORT_RUN
        order = np.argsort(-blocks, kind="stable")
        order = order[~short[order]]
        found = [(np.flatnonzero(short), np.zeros(int(np.count_nonzero(short)), dtype=np.int64))]
        start = 0
        while start < order.size:
            size = int(blocks[order[start]])
            held = np.cumsum(blocks[order[start:]])
            fits = np.arange(1, held.size + 1) * size <= 2 * held
            stop = order.size if fits[-1] else start + int(np.argmin(fits))
            members = order[start:stop]
            start = stop
            contiguous = members.size == int(members[-1]) - int(members[0]) + 1 and bool(
                np.all(np.diff(members) == 1)
            )
            coef = (
                self.coef[int(members[0]) : int(members[-1]) + 1]
                if contiguous
                else self.coef[members]
            )
            # the reference row's own bound is 0: it is never counted
            diff = coef - coef[np.arange(members.size), self.ref[members]][:, None, :]
            # Σ_{a>0} a e^{−μτa} + Σ_{a<0} a e^{−μτb}
            #   = Σ a e^{−μτb} + Σ_{a>0} a (e^{−μτa} − e^{−μτb})
            rise, level = np.maximum(diff[:, :, :n], 0.0), diff[:, :, n:]
            length = self.lengths[members, None]
            spans = np.arange(-(-size // _SPAN))[None, :] * (_SPAN * _BLOCK)  # first samples
            last = np.minimum(spans + _SPAN * _BLOCK, length) - 1  # (members, spans)
            at_last = self._decay(last)
            bound = np.matmul(diff[:, :, :n], at_last) + np.matmul(
                rise, self._decay(spans)[0] - at_last
            )
            which, span = np.nonzero(((bound + level) > 0.0).any(axis=1) & (spans < length))
            if size == 1:  # one block per run: the span is the block, its bound the block's
                found.append((members[which], span))
                continue
            # the blocks of the spans where the bound is positive
            width = int(np.minimum(_SPAN, blocks[members[which]] - span * _SPAN).max(initial=0))
            block = span[:, None] * _SPAN + np.arange(width)[None, :]  # (spans, blocks)
            first = block * _BLOCK
            at_last = self._decay(np.minimum(first + _BLOCK, length[which]) - 1)
            bound = np.matmul(diff[which, :, :n], at_last) + np.matmul(
                rise[which], self._decay(first) - at_last
            )
            pair, sub = np.nonzero(
                ((bound + level[which]) > 0.0).any(axis=1) & (first < length[which])
            )
            found.append((members[which[pair]], block[pair, sub]))
        return np.concatenate([f[0] for f in found]), np.concatenate([f[1] for f in found])

    def _decay(self, steps: NDArray[np.int64]) -> NDArray[np.float64]:
        """e^{−μₙ jΔ} at the sample offsets ``steps`` (rows, L): shape (rows, n, L), tiny → 0."""
        exponent = self.mu[None, :, None] * (self.spacing * steps)[:, None, :]
        live = exponent < _TINY_EXPONENT
        return np.where(live, np.exp(-np.where(live, exponent, 0.0)), 0.0)
