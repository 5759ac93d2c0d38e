"""The curvature quadrature's error, measured on the N-mode model's profile.

The curvature with n Gauss points is compared with a reference on the N-mode model's profile
at the output samples (all of them up to 1024, else a uniform subset plus samples right after
switches, refined at full resolution around the largest deviations), scored like the radius
error (relative, where |κ| ≥ 1 1/m).  On 512 samples or more the reference is the profile's
16-point interpolant across each layer integrated exactly between the shrink curve's knots
(:mod:`plant.quadrature_reference`: within 1e-13 relative of brute force on the calibrated
scene), plus its own error estimate.  On fewer samples, where it is cheaper, it is 64-point Gauss
quadrature, whose error is larger (a kinked integrand converges only like n⁻²): |κ₃₂ − κ₆₄|,
about three times that error, is added to every deviation.  :func:`plant.choose_fidelity` keeps
the smallest n within half the radius tolerance.
This part is measured, not bounded: a kink crossing the layer between evaluated samples could be
missed (the refinement makes that unlikely).

Faster paths that do not change the choice: a count is first tried on the samples where the
previous count deviated most (and next to its largest local maxima), and a count likely to fail
is refined first around its largest peak; either rejects it only when beyond the budget there,
so when the full check would too (when no count fits, the rejected counts' full deviations are
computed for the best-tried comparison).  Each refined sample's 64-point reference is computed
once per check, and the node data of each (pool, N, correction) are kept by the thermal problem
(:class:`CheckNodes`).
"""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from .curvature import CURVATURE_FLOOR, CurvatureMap, curvature_map, eigenstrain
from .drive import HeaterSegments
from .initial_state import initial_rise
from .modal_error import _decay
from .modes import ModalBasis, base_profile, modal_rates, steady_profile
from .quadrature_reference import split_reference
from .response import segment_start_states
from .scene import Scene, ShrinkCurve

__all__ = [
    "QUADRATURE_CANDIDATES",
    "QUADRATURE_REFERENCE",
    "SPLIT_POINTS",
    "CheckNodes",
    "QuadratureCheck",
    "StartStates",
    "quadrature_nodes",
    "sum_by_sample",
]

#: Gauss counts the quadrature choice tries, in order.
QUADRATURE_CANDIDATES = (1, 2, 3, 4, 6, 8, 12, 16, 24, 32)
#: Gauss count of the reference the others are measured against.
QUADRATURE_REFERENCE = 64
_QUADRATURE_ALLOWANCE = 32  # |κ₃₂ − κ₆₄| is added for the fallback reference's own error
#: Gauss points of the split reference's interpolant across each layer (plant.quadrature_reference)
SPLIT_POINTS = 16
# the split reference's own error estimate (relative) above which the 64-point one is used
_SPLIT_ALLOWANCE = 1e-6
# fewer samples: the 64- and 32-point references cost less than the split one's fixed cost
# (measured on paper-calibrated-pulsed: 77 samples 0.05 against 0.16 ms; 364 and 411 samples
# next to the largest deviations, most of them crossing a knot, 0.18–0.21 against 0.36–0.39 ms;
# 752 samples 0.48 against 0.23 ms, 1100 samples 0.81 against 0.24 ms)
_SPLIT_SAMPLES = 512
_QUADRATURE_SAMPLES = 1024  # evaluated output samples (uniform part) before refinement
_QUADRATURE_PEAKS = 4  # refined neighbourhoods of the largest deviations
# a count is first tried on the samples where the previous one deviated most: rejected there when
# beyond the budget by more than the rounding of the two summations could explain
_HINT_SAMPLES = 8 * _QUADRATURE_PEAKS  # the peaks' ranking serves as the hint
_HINT_MARGIN = 1e-9
_HINT_MIN_SAMPLES = 256  # first sets of fewer samples are checked in full
_TWO_STAGE = 0.5  # above this share of the budget on its first samples, the largest peak first
# up to this many node values the curvature is summed sample by sample (measured on
# paper-calibrated-pulsed's own samples: 1 to 16 points on 752 and 1100 samples 9-19 against
# 18-97 us, the block-affine map faster from about 64 points on 750 samples)
_DIRECT_VALUES = 32768


class PoolNodes(NamedTuple):
    """The schedule-independent node data of one Gauss count for a pool of modes."""

    cmap: CurvatureMap  #: the curvature map
    shapes: NDArray[np.float64]  #: the pool's mode shapes at its nodes (nodes, pool modes)
    steady: NDArray[np.float64]  #: steady rise per unit u at its nodes [K]
    base: NDArray[np.float64]  #: the heater-off base state at its nodes [°C]
    rise: NDArray[np.float64] | None  #: a given initial rise θ₀ at its nodes [K] (else None)
    x0: NDArray[np.float64]  #: the pool's modal state at t = 0 (zeros without ``[initial]``)
    u_before: float  #: u(0⁻) (the orbit's last level, else 0)


# (pool nodes, the N-mode shapes, static correction per unit u or None, initial residual or None)
_Nodes = tuple[
    PoolNodes, NDArray[np.float64], NDArray[np.float64] | None, NDArray[np.float64] | None
]


def quadrature_nodes(scene: Scene, pool: ModalBasis, points: int) -> PoolNodes:
    """The schedule-independent node data of ``points`` Gauss points for a pool of modes.

    Parameters
    ----------
    scene : Scene
        Layers, ambients, heater and ``[initial]`` (its schedule is used only for an orbit).
    pool : ModalBasis
        The modes; a model of its first N modes uses the first N columns of the shapes.
    points : int
        Gauss points across each active layer.

    Returns
    -------
    PoolNodes
    """
    from .model import initial_modes

    cmap = curvature_map(scene.layers, scene.environment.ambient, points)
    shapes = pool.shapes(cmap.z)
    steady = steady_profile(pool.stack, scene.heater.interface, cmap.z) * scene.heater.flux
    base = base_profile(pool.stack, scene.environment.face_ambients, cmap.z)
    gains = pool.shapes([scene.heater_z])[0] * scene.heater.flux
    x0, u_before = initial_modes(scene, pool, gains)
    init = scene.initial
    rise = None
    if init is not None and init.kind != "orbit":
        rise = initial_rise(scene, pool.stack, cmap.z)
    return PoolNodes(cmap, shapes, steady, base, rise, x0, u_before)


def _quadrature_samples(
    t: NDArray[np.float64], starts: NDArray[np.float64], from_start: bool = False
) -> NDArray[np.int64]:
    """Indices (into the time-sorted samples) the quadrature is first checked on.

    All samples up to ``_QUADRATURE_SAMPLES``; otherwise a uniform subset of that size plus
    samples at geometrically growing offsets (0, 1, 3, 7, … samples) after each switch (and,
    with ``from_start``, after t = 0: an initial state relaxes there), at most as many again.
    """
    if t.size <= _QUADRATURE_SAMPLES:
        return np.arange(t.size, dtype=np.int64)
    uniform = np.linspace(0, t.size - 1, _QUADRATURE_SAMPLES).round().astype(np.int64)
    first = np.searchsorted(t, starts if from_start else starts[1:], side="right")
    offsets = 2 ** np.arange(int(np.log2(t.size)) + 1) - 1
    near = (first[:, None] + offsets[None, :]).ravel()
    near = _sorted_unique(near[near < t.size])
    if near.size > _QUADRATURE_SAMPLES:
        near = near[np.linspace(0, near.size - 1, _QUADRATURE_SAMPLES).round().astype(np.int64)]
    return _sorted_unique(np.concatenate([uniform, near]))


def _sorted_unique(values: NDArray[np.int64]) -> NDArray[np.int64]:
    """``np.unique(values)`` of an integer array, by one sort (several times faster here)."""
    ordered = np.sort(values)
    keep = np.ones(ordered.size, dtype=bool)
    np.not_equal(ordered[1:], ordered[:-1], out=keep[1:])
    return np.asarray(ordered[keep], dtype=np.int64)


def sum_by_sample(cmap: CurvatureMap, rows: NDArray[np.float64]) -> NDArray[np.float64]:
    """``cmap(rows.T)``: the curvature [1/m] of (nodes, samples) temperature rows [°C].

    The same sum as the map's block-affine evaluation, eigenstrain by eigenstrain: cheaper on a
    few hundred samples.

    Parameters
    ----------
    cmap : CurvatureMap
        The map.
    rows : ndarray, shape (n_nodes, n_samples)
        Temperatures at its nodes [°C].

    Returns
    -------
    ndarray, shape (samples,)
        Curvature [1/m].
    """
    strain = np.empty(rows.shape)
    for i, first, stop in cmap._ranges:
        layer = cmap.layers[i]
        if layer.shrink_strain is None:
            strain[first:stop] = eigenstrain(layer, rows[first:stop], cmap.ambient)
            continue
        # plant.curvature.eigenstrain's arithmetic, the shrink table's arrays made once
        knots, table = _shrink_table(layer.shrink_strain)
        block = strain[first:stop]
        np.negative(np.interp(rows[first:stop], knots, table), out=block)
        if layer.thermal_expansion != 0.0:
            block += layer.thermal_expansion * (rows[first:stop] - cmap.ambient)
    kappa: NDArray[np.float64] = (cmap._curvature_weights @ strain)[0]
    return kappa


@lru_cache(maxsize=64)
def _shrink_table(curve: ShrinkCurve) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The knots [°C] and strains [-] of a shrink curve as arrays (np.interp's inputs)."""
    knots = np.asarray(curve.temperature, dtype=float)
    table = np.asarray(curve.strain, dtype=float)
    knots.setflags(write=False)
    table.setflags(write=False)
    return knots, table


class StartStates:
    """:func:`plant.response.segment_start_states` of one input, kept per model.

    The quadrature check and the radius bound of one fidelity choice integrate the same N-mode
    model over the same segments: the states are computed once for both (keyed by the exact
    rates, gains and initial state).

    Parameters
    ----------
    starts, levels : ndarray
        Input segments [s], [-].
    """

    def __init__(self, starts: NDArray[np.float64], levels: NDArray[np.float64]) -> None:
        self.starts, self.levels = starts, levels
        self._kept: dict[tuple[bytes, bytes, bytes | None], NDArray[np.float64]] = {}

    def __call__(
        self,
        rates: NDArray[np.float64],
        gains: NDArray[np.float64],
        x0: NDArray[np.float64] | None,
    ) -> NDArray[np.float64]:
        """The modal states at the segment starts, (segments, modes) (as the function).

        Parameters
        ----------
        rates : ndarray
            Decay rates μ [1/s].
        gains : ndarray
            Input gains [K/s].
        x0 : ndarray or None
            The state at t = 0 (None: zero).

        Returns
        -------
        ndarray, shape (segments, modes)
            x(starts[k]).
        """
        key = (rates.tobytes(), gains.tobytes(), None if x0 is None else x0.tobytes())
        if key not in self._kept:
            states = segment_start_states(rates, gains, self.starts, self.levels, x0)
            states.setflags(write=False)  # shared by its callers: none may edit it in place
            self._kept[key] = states
        return self._kept[key]


class CheckNodes:
    """The node data of a quadrature check for one pool, N and correction, per Gauss count.

    Schedule-independent, so a thermal problem keeps one per (pool, N, correction) and every
    check of that model shares it (:meth:`plant.fidelity_cache.ThermalProblem.check_nodes`).

    Attributes
    ----------
    nodes : dict
        Gauss count -> (the pool's node data, the N-mode shapes at its nodes, static correction
        per unit u or None, initial residual or None) (:meth:`QuadratureCheck.nodes`).
    columns : dict
        Gauss count -> the design columns (:meth:`QuadratureCheck.columns`).
    """

    def __init__(self) -> None:
        self.nodes: dict[int, _Nodes] = {}
        self.columns: dict[int, NDArray[np.float64]] = {}


class _Samples:
    """Curvatures of the Gauss counts on one set of samples of the N-mode profile, on demand.

    The modal states and the input's left limit (the static correction uses u(t⁻), see
    :mod:`plant.response`) are shared; each count then costs one small product.
    """

    def __init__(
        self,
        owner: QuadratureCheck,
        times: NDArray[np.float64],
        steady: bool,
        known: _GaussReferences | None = None,
        picks: NDArray[np.int64] | None = None,
    ) -> None:
        self.owner = owner
        basis = owner.basis
        n, m = basis.n_modes, times.size
        # one column per sample (then the steady state), rows: the modal states, u(t⁻), the
        # initial residual's decay (it decays at μ_{N+1}, :class:`plant.Plant`), a steady flag
        # and 1; the temperatures at any count's nodes are then one product with its columns
        design = np.zeros((n + 4, m + int(steady)))
        design[:n, :m] = owner.states_at(times)
        left = np.searchsorted(owner.starts, times, side="left") - 1
        design[n, :m] = np.where(left >= 0, owner.levels[np.maximum(left, 0)], owner.u_zero)
        if owner.residual_rate != 0.0:  # else e^0 = 1
            design[n + 1, :m] = _decay(owner.residual_rate * np.maximum(times, 0.0))
        else:
            design[n + 1, :m] = 1.0
        if steady:
            design[n + 2, m] = 1.0
        design[n + 3] = 1.0
        self.design = design  # C order: a product with it is several times faster than with .T
        self.cache: dict[int, NDArray[np.float64]] = {}
        if known is not None and picks is not None and m < _SPLIT_SAMPLES:
            # the 64-point reference of samples an earlier set had is taken from it
            self.reference, self.allowance = known.at(self, picks)
        else:
            self.reference, self.allowance = self._reference()
        self.scored = np.abs(self.reference) >= CURVATURE_FLOOR
        self.scale = np.where(self.scored, np.abs(self.reference), 1.0)

    def _reference(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(Reference curvature [1/m], an estimate of its own error [1/m]) at the samples.

        On at least ``_SPLIT_SAMPLES`` samples: the curvature of the profile's
        ``SPLIT_POINTS``-point interpolant across each layer, integrated exactly between the
        shrink curve's knots (:func:`split_reference`).  On fewer samples, where that cannot be
        used (an unusual table, non-finite temperatures) or where its own error estimate exceeds
        ``_SPLIT_ALLOWANCE`` relative: the 64-point Gauss quadrature with |κ₃₂ − κ₆₄| added.
        """
        split = None
        if self.design.shape[1] >= _SPLIT_SAMPLES:
            cmap = self.owner.nodes(SPLIT_POINTS)[0].cmap
            split = split_reference(cmap, self.owner.columns(SPLIT_POINTS) @ self.design)
        if split is not None:
            kappa, allowance = split
            scale = np.maximum(np.abs(kappa), CURVATURE_FLOOR)
            if float(np.max(allowance / scale, initial=0.0)) <= _SPLIT_ALLOWANCE:
                return kappa, allowance
        ref = self.kappa(QUADRATURE_REFERENCE)
        return ref, np.abs(self.kappa(_QUADRATURE_ALLOWANCE) - ref)

    def kappa(self, points: int) -> NDArray[np.float64]:
        """Curvature [1/m] with ``points`` Gauss points at the samples (then the steady state)."""
        if points not in self.cache:
            self.cache[points] = self._kappa_of(points, self.design)
        return self.cache[points]

    def _kappa_of(self, points: int, design: NDArray[np.float64]) -> NDArray[np.float64]:
        """Curvature [1/m] with ``points`` Gauss points at the columns of ``design``."""
        pool_nodes = self.owner.nodes(points)[0]
        rows = self.owner.columns(points) @ design  # (nodes, samples): series contiguous
        if rows.size <= _DIRECT_VALUES:
            return sum_by_sample(pool_nodes.cmap, rows)
        return pool_nodes.cmap(rows.T)

    def gauss_reference(
        self, columns: NDArray[np.int64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(κ₆₄, |κ₃₂ − κ₆₄|) [1/m] at the samples ``columns`` (indices): the fallback reference."""
        design = np.take(self.design, columns, axis=1)
        ref = self._kappa_of(QUADRATURE_REFERENCE, design)
        return ref, np.abs(self._kappa_of(_QUADRATURE_ALLOWANCE, design) - ref)

    def deviation(self, points: int) -> NDArray[np.float64]:
        """Estimated relative curvature error of ``points`` at each scored sample (else 0)."""
        dev = (np.abs(self.kappa(points) - self.reference) + self.allowance) / self.scale
        return np.asarray(np.where(self.scored, dev, 0.0), dtype=float)

    def largest_at(self, points: int, picks: NDArray[np.int64]) -> float:
        """The largest of :meth:`deviation` at the samples ``picks`` (indices), computed there only.

        The same arithmetic as :meth:`deviation`, with the curvature summed sample by sample.
        """
        if points in self.cache:
            return float(self.deviation(points)[picks].max(initial=0.0))
        pool_nodes = self.owner.nodes(points)[0]
        rows = self.owner.columns(points) @ np.take(self.design, picks, axis=1)
        kappa = sum_by_sample(pool_nodes.cmap, rows)
        dev = (np.abs(kappa - self.reference[picks]) + self.allowance[picks]) / self.scale[picks]
        return float(np.where(self.scored[picks], dev, 0.0).max(initial=0.0))


class _GaussReferences:
    """The 64-point reference and its allowance at the sorted samples evaluated so far.

    The refined neighbourhoods of successive Gauss counts overlap (the largest deviations sit at
    the same knot crossings): each sample's reference is computed once per check.
    """

    def __init__(self) -> None:
        self.index = np.zeros(0, dtype=np.int64)  # sorted-sample indices, increasing
        self.reference = np.zeros(0)
        self.allowance = np.zeros(0)

    def at(
        self, samples: _Samples, picks: NDArray[np.int64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(Reference, allowance) [1/m] at ``picks`` (increasing), the columns of ``samples``."""
        if self.index.size == 0:  # the first set: all of it is new
            self.index = picks.copy()
            self.reference, self.allowance = samples.gauss_reference(np.arange(picks.size))
            return self.reference.copy(), self.allowance.copy()
        pos = np.searchsorted(self.index, picks)
        hit = np.zeros(picks.size, dtype=bool)
        inside = pos < self.index.size
        hit[inside] = self.index[pos[inside]] == picks[inside]
        reference = np.empty(picks.size)
        allowance = np.empty(picks.size)
        reference[hit] = self.reference[pos[hit]]
        allowance[hit] = self.allowance[pos[hit]]
        miss = np.flatnonzero(~hit)
        if miss.size:
            new_ref, new_allow = samples.gauss_reference(miss)
            reference[miss], allowance[miss] = new_ref, new_allow
            merged = np.concatenate([self.index, picks[miss]])
            order = np.argsort(merged, kind="stable")
            self.index = merged[order]
            self.reference = np.concatenate([self.reference, new_ref])[order]
            self.allowance = np.concatenate([self.allowance, new_allow])[order]
        return reference, allowance


class QuadratureCheck:
    """Measured quadrature error of each Gauss count on the N-mode model (module docstring).

    Parameters
    ----------
    scene : Scene
        The scene (layers, heater, ambient).
    pool : ModalBasis
        At least ``n_modes`` modes of the scene's stack.
    correction : bool
        Whether the model has the static correction.
    sorted_t : ndarray
        Output times [s], increasing.
    n_modes : int
        N, the modes of the model whose profile is integrated.
    segments : HeaterSegments
        The heater input over the output times.
    node_data : callable, optional
        ``points -> quadrature_nodes(scene, pool, points)`` from a cache (computed here when
        absent).
    heater_shapes : ndarray, optional
        The pool's mode shapes at the heater plane (computed here when absent).
    shared : CheckNodes, optional
        Where the node data of this pool, N and correction are kept between checks (a thermal
        problem's, :meth:`plant.fidelity_cache.ThermalProblem.check_nodes`); the check's own
        when absent.
    start_states : StartStates, optional
        The segment-start states of these segments, shared with the radius bound (computed here
        when absent).
    """

    def __init__(
        self,
        scene: Scene,
        pool: ModalBasis,
        correction: bool,
        sorted_t: NDArray[np.float64],
        n_modes: int,
        segments: HeaterSegments,
        node_data: Callable[[int], PoolNodes] | None = None,
        heater_shapes: NDArray[np.float64] | None = None,
        shared: CheckNodes | None = None,
        start_states: StartStates | None = None,
    ) -> None:
        basis = pool.truncate(n_modes)
        self._start_states = start_states
        self.scene = scene
        self.basis = basis
        self.correction = correction
        self.active = any(layer.is_active for layer in scene.layers)
        self.starts, self.levels = segments.starts, segments.levels
        at_heater = basis.shapes([scene.heater_z])[0] if heater_shapes is None else heater_shapes
        self.gains = at_heater[:n_modes] * scene.heater.flux
        self.dc_gain = self.gains / basis.rates
        self.sorted_t = sorted_t
        self.pool = pool
        self.node_data = node_data
        self.initial = scene.initial is not None
        self.x0: NDArray[np.float64] | None = None
        self.u_zero, self.residual_rate = 0.0, 0.0
        if self.initial:
            first = self.nodes_of(QUADRATURE_CANDIDATES[0])
            self.x0 = first.x0[:n_modes]
            self.u_zero = first.u_before
            self.residual_rate = (
                float(pool.rates[n_modes])
                if n_modes < pool.n_modes
                else float(modal_rates(pool.stack, n_modes + 1)[-1])
            )
        # the node data and design columns per Gauss count depend on the thermal problem, the
        # pool, N and the correction only
        kept = CheckNodes() if shared is None else shared
        self._nodes, self._columns = kept.nodes, kept.columns
        self._devs: dict[int, float] = {}
        self._coarse: _Samples | None = None
        self._hint = np.zeros(0, dtype=np.int64)  # the last full count's largest deviations
        self._hint_max = 0.0  # and its largest deviation on the first samples
        self._fine = _GaussReferences()  # the refined samples' references
        self._partial: set[int] = set()  # counts rejected on the hint samples alone
        self._partial_fine: set[int] = set()  # rejected on the largest peak's neighbourhood
        self._x_start: NDArray[np.float64] | None = None
        self._x_eq = np.zeros((0, 0))
        self._picked = np.zeros(0, dtype=np.int64)

    def nodes_of(self, points: int) -> PoolNodes:
        """The pool's node data of ``points`` Gauss points (from the cache when given)."""
        if self.node_data is None:
            return quadrature_nodes(self.scene, self.pool, points)
        return self.node_data(points)

    def nodes(self, points: int) -> _Nodes:
        """Node data of ``points`` Gauss points for the N-mode model (cached).

        Returns (the pool's node data, the N-mode shapes at its nodes, static correction per
        unit u or None, the initial residual or None, as in :func:`plant.model.initial_residual`).
        """
        if points not in self._nodes:
            pool_nodes = self.nodes_of(points)
            n = self.basis.n_modes
            shapes = pool_nodes.shapes[:, :n]  # the same values as basis.shapes
            feed = pool_nodes.steady - shapes @ self.dc_gain if self.correction else None
            residual = None
            if feed is not None and self.initial and self.x0 is not None:
                if pool_nodes.rise is not None:
                    residual = pool_nodes.rise - shapes @ self.x0
                else:  # an orbit: the dropped modes' departure from D·u(0⁻), from the pool
                    full = self.pool.shapes([self.scene.heater_z])[0] * self.scene.heater.flux
                    lag = pool_nodes.x0[n:] - full[n:] * pool_nodes.u_before / self.pool.rates[n:]
                    residual = pool_nodes.shapes[:, n:] @ lag
            self._nodes[points] = (pool_nodes, shapes, feed, residual)
        return self._nodes[points]

    def columns(self, points: int) -> NDArray[np.float64]:
        """(nodes, N + 4): the node temperatures of ``points`` per design row of :class:`_Samples`.

        Columns: the N mode shapes, the static correction per unit u, the initial residual, the
        steady rise and the base state (zeros where absent).
        """
        if points not in self._columns:
            pool_nodes, shapes, feed, residual = self.nodes(points)
            n = shapes.shape[1]
            columns = np.zeros((shapes.shape[0], n + 4))
            columns[:, :n] = shapes
            if feed is not None:
                columns[:, n] = feed
            if residual is not None:
                columns[:, n + 1] = residual
            columns[:, n + 2] = pool_nodes.steady
            columns[:, n + 3] = pool_nodes.base
            self._columns[points] = columns
        return self._columns[points]

    def states_at(self, times: NDArray[np.float64]) -> NDArray[np.float64]:
        """The N-mode model's states at ``times`` [s], (modes, samples), as :func:`modal_states`.

        The segment-start states are computed once per check.
        """
        if self._x_start is None:
            mu = self.basis.rates
            if self._start_states is None:
                self._x_start = segment_start_states(
                    mu, self.gains, self.starts, self.levels, self.x0
                )
            else:
                self._x_start = self._start_states(mu, self.gains, self.x0)
            self._x_eq = (self.gains / mu)[:, None] * self.levels[None, :]
        mu, s, x_eq = self.basis.rates, self.starts, self._x_eq
        # x = x_eq + (x_k − x_eq) e^{−μτ} in segment k, the arithmetic of plant.response
        seg = np.searchsorted(s, times, side="right") - 1
        # exponents clipped at 600 (e^{−600} stands for 0): np.exp is several times slower where
        # it underflows
        decay = _decay(mu[:, None] * (times - s[seg])[None, :])
        gap = self._x_start.T - x_eq
        # np.take: about twice as fast as indexing along the second axis, the same values
        return np.asarray(
            np.take(x_eq, seg, axis=1) + np.take(gap, seg, axis=1) * decay, dtype=float
        )

    def deviation(self, points: int, budget: float = np.inf) -> float:
        """Largest estimated relative curvature error of ``points`` Gauss points [-].

        The neighbourhoods of the largest deviations are refined only when the first samples
        stay within ``budget`` (otherwise the count is rejected anyway).
        """
        if not self.active:
            return 0.0
        if points in self._devs:
            return self._devs[points]
        ts = self.sorted_t
        if self._coarse is None:
            self._picked = _quadrature_samples(ts, self.starts, self.initial)
            self._coarse = _Samples(self, ts[self._picked], steady=True)
        # (after a count within the budget on its first samples, the next one rarely exceeds it)
        if self._hint.size and np.isfinite(budget) and self._hint_max > budget:
            # where the last count deviated most: beyond the budget there already, the count is
            # rejected without the other samples (the margin covers the summation's rounding)
            worst = self._coarse.largest_at(points, self._hint)
            if worst > budget * (1.0 + _HINT_MARGIN):
                self._partial.add(points)
                return worst
        devs = self._coarse.deviation(points)
        # the output samples' largest deviations (the steady state's column left out): the next
        # count's hint and this one's peaks
        dev = float(devs.max(initial=0.0))
        ranked = None
        if self._picked.size >= _HINT_MIN_SAMPLES:  # on fewer, the full set costs no more
            ranked = _largest_first(devs[: self._picked.size], _HINT_SAMPLES)
            self._hint, self._hint_max = ranked, dev
            if dev > budget:  # the next count is tried on the hint: add the samples by peaks
                self._hint = _with_peak_neighbours(devs[: self._picked.size], ranked)
        if dev > budget:
            return dev
        if self._picked.size < ts.size and dev > 0.0:
            windows, top = _peak_windows(devs[: self._picked.size], self._picked, ts.size, ranked)
            if windows.size:
                # the largest peak first where a failure is likely (refining raised the
                # deviation 1.2-2x on the bundled scenes at 1 ms output)
                first = top if dev > _TWO_STAGE * budget else None
                fine, partial = self._refined(points, windows, first, budget)
                dev = max(dev, fine)
                if partial:  # rejected on the largest peak's neighbourhood alone
                    self._partial_fine.add(points)
                    return dev
        self._devs[points] = dev
        return dev

    def _refined(
        self,
        points: int,
        windows: NDArray[np.int64],
        top: tuple[int, int] | None,
        budget: float,
    ) -> tuple[float, bool]:
        """(Largest deviation of ``points`` on the refined samples ``windows``, partial or not).

        Under 512 samples (the 64-point reference either way) the neighbourhood ``top`` of the
        largest coarse deviation, if given, goes first: beyond ``budget`` there, the others are
        not needed.
        """
        ts = self.sorted_t
        if top is not None and np.isfinite(budget) and windows.size < _SPLIT_SAMPLES:
            near = (windows >= top[0]) & (windows <= top[1])
            if not near.all():
                inner = windows[near]
                first = _Samples(self, ts[inner], steady=False, known=self._fine, picks=inner)
                worst = float(first.deviation(points).max(initial=0.0))
                if worst > budget * (1.0 + _HINT_MARGIN):
                    return worst, True
                rest = windows[~near]
                other = _Samples(self, ts[rest], steady=False, known=self._fine, picks=rest)
                return max(worst, float(other.deviation(points).max(initial=0.0))), False
        fine = _Samples(self, ts[windows], steady=False, known=self._fine, picks=windows)
        return float(fine.deviation(points).max(initial=0.0)), False

    def smallest(self, budget: float, most: int | None = None) -> tuple[int, float]:
        """(Smallest candidate count within ``budget``, its deviation); else the best tried.

        Parameters
        ----------
        budget : float
            Allowed relative curvature error [-].
        most : int, optional
            Largest count to try.
        """
        if not self.active:
            return 1, 0.0
        tried: list[int] = []
        for points in QUADRATURE_CANDIDATES:
            if most is not None and points > most:
                break
            dev = self.deviation(points, budget)
            if dev <= budget:
                return points, dev
            tried.append(points)
        # none fits: the best tried by its full deviation. A count rejected on part of the
        # samples (the hint, the largest peak's neighbourhood) or on its first samples (never
        # refined) has only a lower bound of it, which made the reported estimate optimistic
        # (2.2e-5 for 32 points where its refined deviation is 5.0e-5, at 1 ms output)
        full = [(self.deviation(p), p) for p in tried]  # no budget: refined, then kept
        dev, points = min(full)
        return points, dev


def _peak_windows(
    devs: NDArray[np.float64],
    picked: NDArray[np.int64],
    n_samples: int,
    ranked: NDArray[np.int64] | None = None,
) -> tuple[NDArray[np.int64], tuple[int, int]]:
    """Sorted-sample indices between the neighbours of the largest coarse deviations.

    ``ranked``: ``_largest_first(devs, 8 * _QUADRATURE_PEAKS)`` when the caller has it.  Also
    returns the first and last index of the largest deviation's own neighbourhood.
    """
    if ranked is None:
        ranked = _largest_first(devs, 8 * _QUADRATURE_PEAKS)
    chosen: list[int] = []
    for i, dev in zip(ranked.tolist(), devs[ranked].tolist(), strict=True):
        if dev <= 0.0 or len(chosen) == _QUADRATURE_PEAKS:
            break
        if all(abs(i - j) > 1 for j in chosen):
            chosen.append(i)
    if not chosen:
        return np.zeros(0, dtype=np.int64), (0, -1)
    around = [
        (
            int(picked[i - 1]) if i > 0 else 0,
            int(picked[i + 1]) if i + 1 < picked.size else n_samples - 1,
        )
        for i in chosen
    ]
    spans = sorted(around)
    merged = [list(spans[0])]
    for lo, hi in spans[1:]:  # overlapping neighbourhoods: their union once, in order
        if lo <= merged[-1][1] + 1:
            merged[-1][1] = max(merged[-1][1], hi)
        else:
            merged.append([lo, hi])
    windows = np.concatenate([np.arange(lo, hi + 1, dtype=np.int64) for lo, hi in merged])
    return windows, around[0]


def _with_peak_neighbours(
    devs: NDArray[np.float64], ranked: NDArray[np.int64]
) -> NDArray[np.int64]:
    """``ranked`` and the samples at and next to the largest local maxima of ``devs``.

    The next Gauss count's largest deviations sit at the knot crossings, which are local
    maxima of this count's but not always among its largest values (1 point deviates most
    where the profile is most curved).
    """
    if devs.size < 3:
        return ranked
    inner = devs[1:-1]
    peaks = np.flatnonzero((inner >= devs[:-2]) & (inner >= devs[2:])) + 1
    top = peaks[_largest_first(devs[peaks], _QUADRATURE_PEAKS * 2)]
    return np.concatenate([ranked, top - 1, top, top + 1])


def _largest_first(values: NDArray[np.float64], count: int) -> NDArray[np.int64]:
    """``np.argsort(-values, kind="stable")[:count]`` without sorting every value."""
    if values.size <= count:
        return np.asarray(np.argsort(-values, kind="stable"), dtype=np.int64)
    cut = np.partition(values, values.size - count)[values.size - count]  # count-th largest
    top = np.flatnonzero(values >= cut)  # ties at the cut included, in index order
    return np.asarray(top[np.argsort(-values[top], kind="stable")][:count], dtype=np.int64)
