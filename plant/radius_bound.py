"""The radius error of the modal truncation, bounded at every output sample that can be scored.

The curvature depends on the temperatures at the Gauss nodes zᵢ inside the active layers, not at
the heater plane, and a node's error can exceed the heater's (the terms of the exact error (1) of
:mod:`plant.modal_error` change sign away from z_h).  At each output sample the node error is
split as eᵢ = eᵢᴾ + ρᵢ: eᵢᴾ, the pool's dropped modes N+1 … P, is evaluated exactly from (1)
with the signed switch memory Mₙ(t) = Σ_{sₖ<t} Δuₖ e^{−μₙ (t − sₖ)}, and |ρᵢ| ≤ r_P(zᵢ) S_P(t)
as in the bound (2); so |eᵢ| ≤ Eᵢ(t) = |eᵢᴾ| + r_P(zᵢ) S_P(t).  The curvature is linear in the
eigenstrain, κ = Σᵢ c′ᵢ ε⁰(Tᵢ) with c′ᵢ = wᵢ (z_b − zᵢ) / D_c, and ε⁰ is piecewise linear, so
Δε⁰ᵢ = sᵢ eᵢ with the secant slope sᵢ between the slopes lᵢ ≤ hᵢ of the pieces that
[Tᵢ − Eᵢ, Tᵢ + Eᵢ] touches (both 0 on a flat part of the shrink curve, e.g. below its onset).
With σᵢ = (lᵢ + hᵢ)/2 and δᵢ = (hᵢ − lᵢ)/2,

    |Δκ(t)| ≤ min( Σᵢ |c′ᵢ| max(|lᵢ|, |hᵢ|) Eᵢ,
                   |Σᵢ c′ᵢ σᵢ eᵢᴾ| + Σᵢ |c′ᵢ σᵢ| r_P(zᵢ) S_P + Σᵢ |c′ᵢ| δᵢ Eᵢ ).

The second form keeps the cancellation between the nodes (the dropped modes oscillate across the
layer: on the calibrated scene with fast PWM at 1 ms output the first form alone is 10× the
actual error) and is exact, up to the tail beyond the pool, wherever all the intervals lie on one
piece of the curve.  The relative radius error |R − R_true| / R_true equals |κ_true − κ| / |κ|
with κ the model's curvature, so it is at most Δκ(t) / |κ(t)| at every sample that can be scored
(|κ| + Δκ ≥ 1 1/m: R may be ≤ 1 m).

This needs the model's node temperatures, so it is evaluated where it matters.  A cheap bound
D(t) / (1 − D(t)), with D(t) = Σᵢ |c′ᵢ| max|slope| Σₙ aₙ(zᵢ) Sₙ(t) and the dropped modes grouped
(each group at its slowest rate), is above the per-sample value everywhere and only decreases
along a constant-input segment.  So 1, 2, 4, … samples are evaluated from the start of every
segment until the cheap bound of each segment's next sample is below the largest value found:
the result is the maximum of the per-sample bound over *all* output samples, although usually
only the first few samples after each switch are evaluated (``radius_samples_evaluated``; the
first 8 of every segment, at most 256 in all, in one evaluation that serves the first rounds).
A segment whose next sample has every exponential of the cheap bound at its floor (e^{−600})
keeps that cheap bound to its end; when it is within the caller's ``enough`` the segment is not
grown further and its cheap bound bounds the rest (on a constant input at 1 ms output 512 of
60 000 samples are evaluated instead of all).
A per-sample or cheap bound that is not a number counts as unbounded (+inf): the fidelity choice
then takes more modes, or says the tolerance is not reached.  The
estimate this replaces, max E_T · max slope / (1 1/m), gave 0.015 on the printed pulsed scene at
1 ms output where its 4-mode model erred by 3.2e-5: it charged the largest heater error, right
after a switch, to the steepest part of the shrink curve at the smallest scored curvature, which
never happen together.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .curvature import CURVATURE_FLOOR, CurvatureMap
from .modal_error import (
    _EXPONENT_CAP,
    InitialError,
    SwitchMemory,
    _decay,
    node_error_terms,
    sorted_times,
)
from .model import Plant
from .modes import ModalBasis
from .quadrature_check import StartStates, sum_by_sample
from .response import segment_start_states

__all__ = ["NodeTerms", "radius_error_bound", "sorted_radius_bound"]

_RADIUS_MAX_SAMPLES = 1 << 16  # at most this many samples are evaluated exactly
# up to this many values np.searchsorted beats a comparison per knot (5 knots: 2.6 against 7.5 us
# on 384 values, 28 against 15 us on 3200)
_SEARCH_VALUES = 1024


class _LayerTable(NamedTuple):
    """The eigenstrain curve of one active layer in pieces (see :func:`_strain_tables`)."""

    nodes: NDArray[np.int64]  #: the layer's node indices
    knots: NDArray[np.float64]  #: the knots between the pieces [°C] (increasing)
    slopes: NDArray[np.float64]  #: signed slope of each piece of ε⁰(T) [1/K] (one more)
    low: NDArray[np.float64]  #: least slope of pieces a … b, (pieces, pieces) [1/K]
    high: NDArray[np.float64]  #: largest slope of pieces a … b [1/K]


_Tables = list[_LayerTable]


def _strain_tables(cmap: CurvatureMap) -> _Tables:
    """Pieces of the eigenstrain curve of every active layer.

    Per active layer: its node indices, the knots, the signed slope of each piece of ε⁰(T)
    [1/K] (the pieces include the clamped ends) and the least and largest slope over every
    run of consecutive pieces.
    """
    out = []
    for i, layer in enumerate(cmap.layers):
        nodes = np.flatnonzero(cmap.layer_of_node == i)
        if nodes.size == 0:
            continue
        alpha = float(layer.thermal_expansion)
        if layer.shrink_strain is not None and len(layer.shrink_strain.temperature) > 1:
            knots = np.asarray(layer.shrink_strain.temperature, dtype=float)
            shrink = np.diff(np.asarray(layer.shrink_strain.strain)) / np.diff(knots)
            slopes = np.concatenate([[alpha], alpha - shrink, [alpha]])  # ε⁰ = −shrink + α ΔT
        else:
            knots, slopes = np.zeros(0), np.array([alpha])
        runs = np.full((slopes.size, slopes.size), np.inf)
        tops = np.full((slopes.size, slopes.size), -np.inf)
        for a in range(slopes.size):
            runs[a, a:] = np.minimum.accumulate(slopes[a:])
            tops[a, a:] = np.maximum.accumulate(slopes[a:])
        out.append(_LayerTable(nodes, knots, slopes, runs, tops))
    return out


def _knots_below(
    knots: NDArray[np.float64], values: NDArray[np.float64], strict: bool
) -> NDArray[np.intp]:
    """How many knots lie below (``strict``) or at most at each value: ``np.searchsorted``.

    On many values one comparison per knot: several times faster than a binary search for a few
    knots (a NaN value counts no knot, where the search counts them all; callers mask NaN).
    """
    if values.size <= _SEARCH_VALUES:  # a few values: the search's one call costs less
        return np.searchsorted(knots, values, side="left" if strict else "right")
    count = np.zeros(values.shape, dtype=np.intp)
    for knot in knots:
        count += (values > knot) if strict else (values >= knot)
    return count


def _slope_ranges(
    tables: _Tables, low: NDArray[np.float64], high: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Bounds (min, max) on the signed dε⁰/dT [1/K] over the pieces that [low, high] touches.

    Per (sample, node): the secant slope of ε⁰ over any sub-interval lies between them.  Piece
    j spans [knot j−1, knot j] (unbounded at the ends) and is touched when it meets [low, high],
    a shared knot included.
    """
    if len(tables) == 1 and tables[0].nodes.size == low.shape[1]:  # one active layer: no gather
        return _table_ranges(tables[0], low, high)
    s_lo = np.zeros(low.shape)
    s_hi = np.zeros(low.shape)
    for table in tables:
        nodes = table.nodes
        s_lo[:, nodes], s_hi[:, nodes] = _table_ranges(table, low[:, nodes], high[:, nodes])
    return s_lo, s_hi


def _table_ranges(
    table: _LayerTable, low: NDArray[np.float64], high: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """:func:`_slope_ranges` on the nodes of one layer."""
    first = _knots_below(table.knots, low, strict=True)  # the first piece touched
    last = np.maximum(_knots_below(table.knots, high, strict=False), first)
    flat = first * table.slopes.size + last
    s_lo, s_hi = table.low.ravel()[flat], table.high.ravel()[flat]
    unknown = np.isnan(low) | np.isnan(high)
    if unknown.any():  # a NaN range touches no piece: the bound it enters is not finite
        s_lo[unknown], s_hi[unknown] = np.inf, -np.inf
    return s_lo, s_hi


def _steepest_slopes(tables: _Tables, n_nodes: int) -> NDArray[np.float64]:
    """Steepest |dε⁰/dT| of each node's layer over the whole curve [1/K]."""
    out = np.zeros(n_nodes)
    for table in tables:
        out[table.nodes] = float(np.max(np.abs(table.slopes)))
    return out


def _groups(count: int) -> list[tuple[int, int]]:
    """Consecutive index ranges [1, 2, 4, 8, … long] covering ``range(count)``."""
    out, lo, size = [], 0, 1
    while lo < count:
        out.append((lo, min(count, lo + size)))
        lo, size = lo + size, 2 * size
    return out


class NodeTerms:
    """The schedule-independent part of the radius bound of one plant against a pool.

    Parameters
    ----------
    plant : Plant
        The N-mode plant (it has curvature nodes).
    pool : ModalBasis
        At least N modes of the same stack.
    """

    def __init__(self, plant: Plant, pool: ModalBasis) -> None:
        cmap = plant.curvature
        scene = plant.scene
        self.correction = plant.static_correction
        modes, terms = node_error_terms(
            pool, plant.n_modes, cmap.z, scene.heater_z, scene.heater.flux
        )
        self.modes, self.terms, self.pool_rates = modes, terms, pool.rates
        self.amp = np.abs(terms)  # (r, p): |e(zᵢ)| ≤ Σ_terms amp · S
        self.lever = cmap.weights * (cmap.section.neutral_axis - cmap.z) / cmap.section.bending
        self.c_abs = np.abs(self.lever)  # |c′ᵢ|
        self.tables = _strain_tables(cmap)
        weight = self.amp @ (self.c_abs * _steepest_slopes(self.tables, cmap.z.size))  # [1/m]
        # cheap bound: each group of terms at its slowest rate, the steepest slope, R = 1 m
        groups = _groups(modes.size)
        self.group_modes = np.array([modes[a] for a, _ in groups], dtype=np.int64)
        self.group_weight: NDArray[np.float64] = np.array([weight[a:b].sum() for a, b in groups])
        nodes = plant.layout.nodes
        self.rows = plant.output_matrix[nodes]
        self.feed = plant.feedthrough[nodes] if self.correction else None
        self.base = plant.base_temperature[nodes]
        residual = plant.initial_residual
        self.residual = None if residual is None else residual[nodes]
        self.initial: InitialError | None = None
        self.init_terms = (np.zeros((0, cmap.z.size)), np.zeros(cmap.z.size), np.zeros(cmap.z.size))
        self.init_weight = (0.0, 0.0)
        if scene.initial is not None:  # the initial state's part (3) of the error
            self.initial = InitialError(scene, pool, plant.n_modes, self.correction)
            self.init_terms = self.initial.node_terms(cmap.z)
            steep = self.c_abs * _steepest_slopes(self.tables, cmap.z.size)
            explicit, rest_e, rest_g = self.init_terms
            self.init_weight = (
                float((np.abs(explicit).sum(axis=0) + rest_e) @ steep),
                float(rest_g @ steep),
            )


class _NodeBound:
    """The per-sample bound on Δκ / |κ| of one plant against a pool, and its cheap upper bound.

    Parameters
    ----------
    plant : Plant
        The N-mode plant (it has curvature nodes).
    fixed : NodeTerms
        Its schedule-independent terms against the pool.
    starts, levels : ndarray
        Input segments.
    memory : SwitchMemory, optional
        Switch memory of the pool's rates on these segments (built when absent).
    start_states : StartStates, optional
        The segment-start states of these segments, kept per model (computed when absent).
    """

    def __init__(
        self,
        plant: Plant,
        fixed: NodeTerms,
        starts: NDArray[np.float64],
        levels: NDArray[np.float64],
        memory: SwitchMemory | None,
        start_states: StartStates | None = None,
    ) -> None:
        self.plant, self.starts, self.levels = plant, starts, levels
        self.correction = fixed.correction
        self.modes, self.terms, self.amp = fixed.modes, fixed.terms, fixed.amp
        self.lever, self.c_abs, self.tables = fixed.lever, fixed.c_abs, fixed.tables
        self.group_modes, self.group_weight = fixed.group_modes, fixed.group_weight
        self.rows, self.feed = fixed.rows, fixed.feed
        self.fixed = fixed
        rates = fixed.pool_rates
        if self.correction:
            before = plant.input_before  # u(0⁻) on an orbit, else 0
            self.table = (
                memory if memory is not None else SwitchMemory(starts, levels, rates, before=before)
            )
            # the signed memory of the dropped modes: columns of the pool memory's signed twin
            # when that one is of this input (the same values, computed once per choice)
            self.signed_cols: NDArray[np.int64] | None = None
            if memory is not None and memory.u_before == float(before):
                self.signed = memory.twin(signed=True)
                self.signed_cols = self.modes[:-1]
            else:
                self.signed = SwitchMemory(
                    starts, levels, rates[self.modes[:-1]], signed=True, before=before
                )
        # without the correction the dropped modes' states are only bounded: |xₙ| ≤ bₙ max u / μₙ
        self.u_max = float(np.max(np.abs(levels), initial=0.0))
        # the plant's modal states at the segment starts, for its node temperatures anywhere
        x0 = plant.initial_state if plant.scene.initial is not None else None
        mu, gains = plant.basis.rates, plant.input_gains
        if start_states is None:
            self.x_start = segment_start_states(mu, gains, starts, levels, x0)
        else:  # shared with the quadrature check (the same values where the model is the same)
            self.x_start = start_states(mu, gains, x0)
        self.x_eq = (gains / mu)[:, None] * levels[None, :]  # (n, segments)

    def memory(self, t: NDArray[np.float64], cols: NDArray[np.int64]) -> NDArray[np.float64]:
        """Switch memory [-] at ``t`` of pool modes ``cols`` (without the correction: max u)."""
        if self.correction:
            return self.table.at(t, cols)
        return np.full((t.size, cols.size), self.u_max)

    def cheap_kappa(self, t: NDArray[np.float64]) -> NDArray[np.float64]:
        """Cheap upper bound on |Δκ| [1/m] at ``t``."""
        out = self.memory(t, self.group_modes) @ self.group_weight
        initial = self.fixed.initial
        if initial is not None:  # e^{−μ_{N+1}t} and √g(t) decay: still decreasing
            _, _, root_g = initial.decay(t)
            slow = _decay(np.maximum(t, 0.0) * initial.next_rate)
            out = out + slow * self.fixed.init_weight[0] + root_g * self.fixed.init_weight[1]
        return np.asarray(out, dtype=float)

    def floor_elapsed(self) -> float:
        """Time [s] after a switch from which :meth:`cheap_kappa` is constant (its floor).

        Every exponential e^{−μ (t − sₖ)} of the switch memory is clipped at e^{−600} there.
        +inf where the cheap bound has other terms (no static correction: a constant; an
        initial state's decay).
        """
        rates = self.fixed.pool_rates[self.group_modes]
        if not self.correction or self.fixed.initial is not None or rates.size == 0:
            return float("inf")
        slowest = float(rates.min())
        return _EXPONENT_CAP / slowest if slowest > 0.0 else float("inf")

    @staticmethod
    def cheap_rel(bound: NDArray[np.float64]) -> NDArray[np.float64]:
        """The cheap bound D / (1 − D) on the relative radius error from |Δκ| ≤ D [-]."""
        with np.errstate(divide="ignore"):
            room = np.maximum(CURVATURE_FLOOR - bound, 1e-300)
            return np.where(bound < CURVATURE_FLOOR, bound / room, np.inf)

    def local(self, t_b: NDArray[np.float64]) -> float:
        """Largest per-sample bound on Δκ / |κ| over the scored samples among ``t_b``."""
        return float(self.local_values(t_b).max(initial=0.0))

    def local_values(self, t_b: NDArray[np.float64]) -> NDArray[np.float64]:
        """The per-sample bound on Δκ / |κ| at each of ``t_b`` (0 where it cannot be scored).

        +inf where the curvature or its bound is not a number: such a sample bounds nothing.
        """
        cmap, lever, terms = self.plant.curvature, self.lever, self.terms
        temps = self._temperatures(t_b)
        kappa = np.abs(sum_by_sample(cmap, temps.T) if t_b.size <= 400 else cmap(temps))
        tail = self.memory(t_b, self.modes[-1:]) * terms[-1][None, :]  # beyond the pool
        # the initial state's part (3), without [initial] nothing (its zeros are not added)
        e_init, rest = self._initial_error(t_b) if self.fixed.initial is not None else (None, None)
        if rest is not None:
            tail = tail + rest
        if self.correction:
            e_pool = self.signed.at(t_b, self.signed_cols) @ terms[:-1]  # exact for the pool's
            if e_init is not None:
                e_pool = e_pool + e_init
            spread = np.abs(e_pool) + tail  # Eᵢ(t) [K]
        else:
            e_pool = np.zeros(temps.shape)
            spread = self.memory(t_b, self.modes) @ self.amp
            if e_init is not None and rest is not None:
                spread = spread + np.abs(e_init) + rest
        s_lo, s_hi = _slope_ranges(self.tables, temps - spread, temps + spread)
        # a temperature that is not a number has the empty slope range (inf, −inf): NaN below
        with np.errstate(divide="ignore", invalid="ignore"):
            # every node at its steepest admissible slope
            plain = np.sum(np.maximum(np.abs(s_lo), np.abs(s_hi)) * self.c_abs * spread, axis=1)
            # each node's mid slope times the exact pool error, the tail, the slope deviations
            mid = 0.5 * (s_lo + s_hi)
            split = (
                np.abs(np.sum(lever * mid * e_pool, axis=1))
                + np.sum(np.abs(lever * mid) * tail, axis=1)
                + np.sum(self.c_abs * 0.5 * (s_hi - s_lo) * spread, axis=1)
            )
            d_kappa = np.minimum(plain, split) if self.correction else plain
            scored = kappa + d_kappa >= CURVATURE_FLOOR
            rel = np.where(kappa > 0.0, d_kappa / np.where(kappa > 0.0, kappa, 1.0), np.inf)
        rel = np.where(scored, rel, 0.0)
        # a sample whose curvature or bound could not be evaluated may be scored: unbounded there
        unknown = np.isnan(kappa) | np.isnan(d_kappa)
        return np.asarray(np.where(unknown, np.inf, rel), dtype=float)

    def _temperatures(self, t_b: NDArray[np.float64]) -> NDArray[np.float64]:
        """The plant's node temperatures [°C] at ``t_b``: initial state, residual, base state."""
        plant, fixed, s = self.plant, self.fixed, self.starts
        # x = x_eq + (x_k − x_eq) e^{−μτ} in segment k, y = C x + D u(t⁻) (plant.response)
        seg = np.searchsorted(s, t_b, side="right") - 1
        decay = _decay(plant.basis.rates[:, None] * (t_b - s[seg])[None, :])  # clipped at 600
        gap = self.x_start.T - self.x_eq
        states = np.take(self.x_eq, seg, axis=1) + np.take(gap, seg, axis=1) * decay
        temps = (self.rows @ states).T
        if self.feed is not None:
            left = np.searchsorted(s, t_b, side="left") - 1
            u_left = np.where(left >= 0, self.levels[np.maximum(left, 0)], 0.0)
            temps = temps + u_left[:, None] * self.feed[None, :]
        if fixed.residual is not None:
            decay = _decay(plant.residual_rate * np.maximum(t_b, 0.0))
            temps = temps + decay[:, None] * fixed.residual[None, :]
        if self.feed is not None and plant.input_before != 0.0 and plant.scene.initial is not None:
            temps = temps + np.where(t_b <= 0.0, plant.input_before, 0.0)[:, None] * self.feed
        return np.asarray(temps + fixed.base[None, :], dtype=float)

    def _initial_error(
        self, t_b: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(Exact pool part, bound on the rest) of the initial state's error (3) [K] at ``t_b``."""
        initial = self.fixed.initial
        if initial is None:
            zero = np.zeros((t_b.size, self.fixed.lever.size))
            return zero, zero
        explicit, rest_e, rest_g = self.fixed.init_terms
        signed, slow, root_g = initial.decay(t_b)
        rest = slow[:, None] * rest_e[None, :] + root_g[:, None] * rest_g[None, :]
        return signed @ explicit, rest


def radius_error_bound(
    plant: Plant,
    pool: ModalBasis,
    starts: ArrayLike,
    levels: ArrayLike,
    times: ArrayLike,
    memory: SwitchMemory | None = None,
    terms: NodeTerms | None = None,
    enough: float = 0.0,
) -> dict[str, float]:
    """Bound on the largest relative radius error of the modal truncation (module docstring).

    Parameters
    ----------
    plant : Plant
        The N-mode plant (its quadrature nodes and static correction are used).
    pool : ModalBasis
        At least N modes of the same stack (more give a tighter bound).
    starts, levels : array_like
        Input segments (``levels[k]`` from ``starts[k]`` [s]).
    times : array_like
        Output times [s].
    memory : SwitchMemory, optional
        Switch memory table of ``pool.rates`` on these segments (built when absent).
    terms : NodeTerms, optional
        ``NodeTerms(plant, pool)`` from a cache (built when absent).
    enough : float
        When the cheap bound (each group of dropped modes at its slowest rate, every node at the
        steepest slope of its layer) is at most ``enough`` [-] at every sample, that bound is
        returned without evaluating the per-sample bound (``samples_evaluated`` 0); a segment
        whose cheap bound is at most ``enough`` and stopped decreasing (every exponential at its
        floor) is not evaluated further (its cheap bound is reported where it is the largest).
        Default 0: always the per-sample bound.

    Returns
    -------
    dict
        ``radius_rel``: max over the samples that may have R ≤ 1 m of the bound on
        |R − R_true| / R_true [-] from the modal truncation alone (same quadrature);
        ``curvature_1_per_m``: bound on max |Δκ| over all samples [1/m] (steepest slope);
        ``samples_evaluated``: samples at which the local bound was evaluated.
    """
    t = np.asarray(times, dtype=float)
    if t.ndim != 1 or t.size == 0:
        raise ValueError("times must be a non-empty 1-D array of output times [s]")
    if pool.n_modes < plant.n_modes:
        raise ValueError(f"pool has {pool.n_modes} modes, fewer than the plant's {plant.n_modes}")
    s = np.asarray(starts, dtype=float)
    u = np.asarray(levels, dtype=float)
    return sorted_radius_bound(plant, pool, s, u, sorted_times(t), memory, terms, enough)


def sorted_radius_bound(
    plant: Plant,
    pool: ModalBasis,
    starts: NDArray[np.float64],
    levels: NDArray[np.float64],
    sorted_t: NDArray[np.float64],
    memory: SwitchMemory | None = None,
    terms: NodeTerms | None = None,
    enough: float = 0.0,
    start_states: StartStates | None = None,
) -> dict[str, float]:
    """:func:`radius_error_bound` on checked inputs: float arrays, non-empty increasing times.

    For the fidelity choice, which has them (the check of the times costs a pass over them).

    Parameters
    ----------
    plant : Plant
        The N-mode plant.
    pool : ModalBasis
        At least N modes of the same stack.
    starts, levels : ndarray
        Input segments [s], [-].
    sorted_t : ndarray
        Output times [s], non-empty and non-decreasing.
    memory, terms, enough
        As in :func:`radius_error_bound`.
    start_states : StartStates, optional
        The segment-start states of these segments, kept per model (the fidelity choice shares
        them with its quadrature check; computed when absent).

    Returns
    -------
    dict
        As :func:`radius_error_bound`.
    """
    none = {"radius_rel": 0.0, "curvature_1_per_m": 0.0, "samples_evaluated": 0.0}
    if plant.curvature.z.size == 0:
        return none
    fixed = NodeTerms(plant, pool) if terms is None else terms
    bound = _NodeBound(plant, fixed, starts, levels, memory, start_states)
    return _largest_bound(bound, sorted_t, starts, none, float(enough))


# the first evaluation covers this many samples in all (at most _FIRST_AHEAD per segment): one
# call of the per-sample bound costs about as much as 400 more samples in it
_FIRST_SAMPLES = 256
_FIRST_AHEAD = 8
_FEW_SEGMENTS = 32  # up to this many segments the search's bookkeeping is on Python lists
_AHEAD = 4  # a later evaluation covers this round's samples and those of the next two


def _ranges(starts: NDArray[np.int64], stops: NDArray[np.int64]) -> NDArray[np.int64]:
    """The indices of every range [start, stop), in order (``stops ≥ starts``)."""
    sizes = stops - starts
    ends = np.cumsum(sizes)
    # index j of the concatenation lies in range r = (ends > j).argmax(): starts[r] + j − ends[r−1]
    return np.asarray(
        np.arange(int(ends[-1]) if ends.size else 0) + np.repeat(starts - ends + sizes, sizes),
        dtype=np.int64,
    )


def _unbounded_if_nan(values: NDArray[np.float64]) -> NDArray[np.float64]:
    """``values`` with NaN replaced by +inf: a bound that could not be evaluated bounds nothing."""
    return np.asarray(np.where(np.isnan(values), np.inf, values), dtype=float)


class _SegmentSamples:
    """The per-sample and the cheap bound at the first samples of each segment, on demand.

    Segment k's samples are the sorted samples ``lo[k] … lo[k] + length[k] − 1``.  The per-sample
    bound is known at the first ``known[k]`` of them (``values``, one entry per sample, read only
    there); :meth:`cheap_at` gives the cheap bound (relative) at offset p,
    the next sample of a segment after its first p.
    """

    def __init__(
        self,
        bound: _NodeBound,
        ts: NDArray[np.float64],
        lo: NDArray[np.int64],
        length: NDArray[np.int64],
    ) -> None:
        self.bound, self.ts, self.lo, self.length = bound, ts, lo, length
        self.values = np.empty(ts.size)  # read only where known
        self.known = np.zeros(lo.size, dtype=np.int64)
        self.cheap: dict[int, NDArray[np.float64]] = {}  # offset -> per segment (NaN: not yet)

    def evaluate(self, segs: NDArray[np.int64], upto: int, most: int | None = None) -> None:
        """Know the per-sample bound at offsets [known, ``upto``) of segments ``segs``.

        With ``most``, at most that many samples (at least one) are evaluated, the first ones in
        sample order; each segment then knows the leading part of its range they cover.  The
        cheap bound at the offsets 1, 2, 4, … the new samples reach is computed alongside.
        """
        start = self.lo[segs] + self.known[segs]
        stop = np.maximum(self.lo[segs] + np.minimum(upto, self.length[segs]), start)
        todo = _ranges(start, stop)
        if most is not None and todo.size > max(most, 1):
            todo = todo[: max(most, 1)]
            last = int(todo[-1])
            stop = np.where(start > last, start, np.minimum(stop, last + 1))
        if todo.size:
            self.values[todo] = _unbounded_if_nan(self.bound.local_values(self.ts[todo]))
        self.known[segs] = stop - self.lo[segs]
        wanted = []
        power = 1
        top = int(self.known[segs].max(initial=0))
        while power <= top:
            need = segs[(power <= self.known[segs]) & (power < self.length[segs])]
            if power in self.cheap:
                need = need[np.isnan(self.cheap[power][need])]
            if need.size:
                wanted.append((power, need))
            power *= 2
        self._fill_cheap(wanted)

    def _fill_cheap(self, wanted: list[tuple[int, NDArray[np.int64]]]) -> None:
        """The cheap bound at offset p of segments ``need``, for each (p, need), in one call."""
        if not wanted:
            return
        at = np.concatenate([self.lo[need] + power for power, need in wanted])
        cheap = _unbounded_if_nan(self.bound.cheap_rel(self.bound.cheap_kappa(self.ts[at])))
        done = 0
        for power, need in wanted:
            if power not in self.cheap:
                self.cheap[power] = np.full(self.lo.size, np.nan)
            self.cheap[power][need] = cheap[done : done + need.size]
            done += need.size

    def cheap_at(self, power: int, segs: NDArray[np.int64]) -> NDArray[np.float64]:
        """The cheap bound [-] at offset ``power`` of segments ``segs`` (each longer than it)."""
        values = self.cheap.get(power)
        if values is None or np.isnan(values[segs]).any():
            need = segs if values is None else segs[np.isnan(values[segs])]
            self._fill_cheap([(power, need)])
            values = self.cheap[power]
        return values[segs]

    def largest(self, segs: NDArray[np.int64], first: int, count: int) -> NDArray[np.float64]:
        """The largest per-sample bound among samples ``first`` … ``count`` − 1 of each of ``segs``.

        Every segment of ``segs`` has more than ``first`` samples; only those picks are read.
        """
        lo = self.lo[segs]
        stop = np.minimum(count, self.length[segs])
        picks = _ranges(lo + first, lo + stop)
        starts = np.cumsum(stop - first) - (stop - first)
        return np.asarray(np.maximum.reduceat(self.values[picks], starts), dtype=float)


def _largest_bound(
    bound: _NodeBound,
    ts: NDArray[np.float64],
    s: NDArray[np.float64],
    none: dict[str, float],
    enough: float = 0.0,
) -> dict[str, float]:
    """The maximum of the per-sample bound over the sorted samples ``ts`` (module docstring).

    Along a constant-input segment (s_k, s_{k+1}] the cheap bound only decreases (a sum of
    decaying exponentials), so a segment's unevaluated samples are bounded by its next one:
    evaluate 1, 2, 4, … samples from the start of each segment whose bound still exceeds the
    largest value found (every segment still growing has evaluated the same number).  A bound
    that cannot be evaluated (NaN) counts as unbounded (+inf).
    """
    lo_all = np.searchsorted(ts, s, side="right")
    hi_all = np.append(lo_all[1:], ts.size)
    live = np.flatnonzero(lo_all < hi_all)
    if live.size == 0:
        return none
    lo, length = lo_all[live], hi_all[live] - lo_all[live]
    first = _unbounded_if_nan(bound.cheap_kappa(ts[lo]))  # the cheap bound's largest per segment
    peak = float(first.max())
    if peak <= 0.0:
        return none
    cheap_first = float(bound.cheap_rel(first).max())
    if cheap_first <= enough:  # the cheap bound alone is small enough
        return {"radius_rel": cheap_first, "curvature_1_per_m": peak, "samples_evaluated": 0.0}
    samples = _SegmentSamples(bound, ts, lo, length)
    # time after a switch from which the cheap bound stays at its floor (e^{-600} per term):
    # a segment's samples beyond it are not evaluated (below); never for a bound without it
    floor = float(getattr(bound, "floor_elapsed", lambda: np.inf)())
    search = _search_few if lo.size <= _FEW_SEGMENTS else _search_many
    best, rest, done = search(samples, s[live], floor, enough)
    return {
        "radius_rel": max(best, rest),
        "curvature_1_per_m": peak,
        "samples_evaluated": float(done),
    }


def _search_many(
    samples: _SegmentSamples, switch_at: NDArray[np.float64], floor: float, enough: float
) -> tuple[float, float, int]:
    """The rounds of :func:`_largest_bound`: (largest value, cheap bound of the rest, samples).

    ``switch_at``: each segment's start [s]; ``floor``: the time after a switch from which the
    cheap bound is constant; ``enough``: as in :func:`radius_error_bound`.
    """
    ts, lo, length = samples.ts, samples.lo, samples.length
    top = np.zeros(lo.size)  # the largest per-sample bound among each segment's picks
    nxt = np.full(lo.size, -np.inf)  # the cheap bound at each open segment's next sample
    stalled = np.zeros(lo.size, dtype=bool)  # segments no longer grown
    grow = np.arange(lo.size)
    best, done, rest, count = 0.0, 0, 0.0, 1
    # the first evaluation covers several rounds of every segment (a sample costs little
    # beside a call's fixed cost); a later one this round's samples and those of the next two
    ahead = max(_AHEAD, min(_FIRST_AHEAD, _FIRST_SAMPLES // lo.size))
    while True:
        picked = np.minimum(count, length[grow])  # each growing segment's picks after this round
        if (samples.known[grow] < picked).any():
            samples.evaluate(grow, ahead * count, _RADIUS_MAX_SAMPLES - done)
            ahead = _AHEAD
            if (samples.known[grow] < picked).any():  # beyond the cap: the picks themselves
                samples.evaluate(grow, count)
        done += int(picked.sum()) - (count // 2) * grow.size  # a growing one had count // 2
        top[grow] = np.maximum(top[grow], samples.largest(grow, count // 2, count))
        best = float(top.max())
        nxt[grow] = -np.inf
        alive = grow[length[grow] > count]  # not exhausted
        nxt[alive] = samples.cheap_at(count, alive)
        rest = float(nxt.max())
        if rest == -np.inf:  # every segment exhausted
            return best, 0.0, done
        # a segment whose next sample has every exponential of the cheap bound at its floor
        # (e^{-600}, plant.modal_error._decay) keeps that cheap bound to its end: when it is
        # within ``enough``, evaluating the rest could only show a still smaller maximum, so its
        # cheap bound (in ``rest``) bounds its remaining samples (paper-calibrated-constant at
        # 1 ms output: 512 of the 60 000 samples evaluated, 135 -> 5 ms; 5e-263 -> 7e-262)
        if np.isfinite(floor):
            settled = ts[lo[alive] + count] - switch_at[alive] >= floor
            stalled[alive] = settled & (nxt[alive] <= enough)
        grow = np.flatnonzero((nxt > best) & ~stalled)
        if grow.size == 0 or done >= _RADIUS_MAX_SAMPLES:
            return best, rest, done
        count *= 2


def _search_few(
    samples: _SegmentSamples, switch_at: NDArray[np.float64], floor: float, enough: float
) -> tuple[float, float, int]:
    """:func:`_search_many` for a few segments, its bookkeeping on Python lists.

    The same rounds, evaluations and comparisons (so the same result); on a few segments the
    arrays' per-call cost was most of the search (6 segments: 0.5 -> 0.25 ms).
    """
    count_all = samples.lo.size
    lo, length = samples.lo.tolist(), samples.length.tolist()
    starts = switch_at.tolist()
    top = [0.0] * count_all
    nxt = [-np.inf] * count_all
    stalled = [False] * count_all
    prefix: list[list[float]] = [[] for _ in range(count_all)]  # each segment's known values
    grow = list(range(count_all))
    best, done, rest, count = 0.0, 0, 0.0, 1
    ahead = max(_AHEAD, min(_FIRST_AHEAD, _FIRST_SAMPLES // count_all))
    settles = np.isfinite(floor)
    while True:
        picked = [min(count, length[k]) for k in grow]
        if any(len(prefix[k]) < p for k, p in zip(grow, picked, strict=True)):
            segs = np.asarray(grow, dtype=np.int64)
            samples.evaluate(segs, ahead * count, _RADIUS_MAX_SAMPLES - done)
            ahead = _AHEAD
            known = samples.known.tolist()
            if any(known[k] < p for k, p in zip(grow, picked, strict=True)):
                samples.evaluate(segs, count)  # beyond the cap: the picks themselves
                known = samples.known.tolist()
            for k in grow:
                prefix[k] = samples.values[lo[k] : lo[k] + known[k]].tolist()
        done += sum(picked) - (count // 2) * len(grow)
        for k, p in zip(grow, picked, strict=True):
            top[k] = max(top[k], max(prefix[k][count // 2 : p]))
        best = max(top)
        for k in grow:
            nxt[k] = -np.inf
        alive = [k for k in grow if length[k] > count]
        if alive:
            cheap = samples.cheap_at(count, np.asarray(alive, dtype=np.int64)).tolist()
            for k, value in zip(alive, cheap, strict=True):
                nxt[k] = value
                # at the cheap bound's floor and within ``enough``: see _search_many
                if settles and value <= enough:
                    stalled[k] = float(samples.ts[lo[k] + count]) - starts[k] >= floor
        rest = max(nxt)
        if rest == -np.inf:  # every segment exhausted
            return best, 0.0, done
        grow = [k for k in range(count_all) if nxt[k] > best and not stalled[k]]
        if not grow or done >= _RADIUS_MAX_SAMPLES:
            return best, rest, done
        count *= 2
