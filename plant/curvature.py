"""The static nonlinearity: temperature profile → curvature of a multilayer Euler–Bernoulli strip.

Each layer carries an eigenstrain ε⁰(z, T): minus the shrink strain of an active (LCE) layer, plus
optional linear thermal expansion relative to ambient.  With the modulus-weighted section integrals
A = Σ∫E dz, B = Σ∫E z dz, the neutral axis is z_b = B / A, and force and moment balance give the
exact small-strain curvature (the seed paper's Eq. (21))

    κ_std = (M − z_b N) / D_c,   N = Σ∫E ε⁰ dz,  M = Σ∫E ε⁰ z dz,  D_c = Σ∫E (z − z_b)² dz.

Sign convention of this package: ``curvature = −κ_std`` is positive when the strip curls toward
its top face (what a shrinking top layer does); radii are reported as magnitudes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .scene import Layer, ShrinkCurve

# Samples per tile of the resultant products (see _weighted_rows)
_TILE = 4096
# Samples per block of the piecewise-affine evaluation (see _blocked_resultants)
_BLOCK = 512
_MIN_BLOCKS = 16  # fewer samples than 16 blocks: every sample through np.interp
_EXTREMES_BYTES = 1 << 20  # node temperatures per chunk of the block extremes (in cache)

__all__ = [
    "CURVATURE_FLOOR",
    "CurvatureMap",
    "SectionProperties",
    "curvature_from_resultants",
    "curvature_map",
    "curvature_sensitivity",
    "eigenstrain",
    "radius_mm",
    "section_properties",
    "temperature_budget",
]


@dataclass(frozen=True)
class SectionProperties:
    """Modulus-weighted section integrals of a stack (per unit width).

    Attributes
    ----------
    axial : float
        A = Σ∫E dz [N/m].
    neutral_axis : float
        z_b = B / A [m], the modulus-weighted centroid.
    bending : float
        D_c = Σ∫E (z − z_b)² dz [N m], bending stiffness about z_b.
    """

    axial: float
    neutral_axis: float
    bending: float


def section_properties(layers: Sequence[Layer]) -> SectionProperties:
    """Axial stiffness, neutral axis and centroidal bending stiffness of a stack.

    Parameters
    ----------
    layers : sequence of Layer
        Bottom (z = 0) to top.

    Returns
    -------
    SectionProperties
        Computed in centroidal form, so no cancellation even at extreme modulus contrast.
    """
    z = np.concatenate([[0.0], np.cumsum([layer.thickness for layer in layers])])
    modulus = np.array([layer.modulus for layer in layers])
    axial = float(np.sum(modulus * np.diff(z)))
    first = float(np.sum(modulus * np.diff(z**2) / 2.0))
    z_b = first / axial
    zc = z - z_b
    bending = float(np.sum(modulus * np.diff(zc**3) / 3.0))
    return SectionProperties(axial, z_b, bending)


def eigenstrain(layer: Layer, temperature_c: ArrayLike, ambient: float) -> NDArray[np.float64]:
    """Stress-free strain of a layer at given temperatures.

    Parameters
    ----------
    layer : Layer
        The layer (its shrink curve and thermal expansion coefficient).
    temperature_c : array_like
        Temperatures [°C].
    ambient : float
        Reference (stress-free) temperature for thermal expansion [°C].

    Returns
    -------
    ndarray
        ε⁰ [-]: −shrink(T) + α_th (T − ambient); zero for a passive layer without expansion.
    """
    temperature = np.asarray(temperature_c, dtype=float)
    if layer.shrink_strain is not None:
        strain = np.asarray(layer.shrink_strain(temperature), dtype=float)
        np.negative(strain, out=strain)
    else:
        strain = np.zeros(temperature.shape)
    if layer.thermal_expansion != 0.0:
        strain += layer.thermal_expansion * (temperature - ambient)
    return strain


def curvature_from_resultants(
    axial_force: ArrayLike, moment: ArrayLike, section: SectionProperties
) -> NDArray[np.float64]:
    """Curvature [1/m] from the eigenstrain resultants N = Σ∫E ε⁰ dz and M = Σ∫E ε⁰ z dz.

    Parameters
    ----------
    axial_force : array_like
        N [N/m].
    moment : array_like
        M [N].
    section : SectionProperties
        From :func:`section_properties`.

    Returns
    -------
    ndarray
        Curvature [1/m], positive when the strip curls toward its top face.
    """
    n = np.asarray(axial_force, dtype=float)
    m = np.asarray(moment, dtype=float)
    kappa: NDArray[np.float64] = (section.neutral_axis * n - m) / section.bending
    return kappa


def radius_mm(curvature: ArrayLike) -> NDArray[np.float64]:
    """Radius magnitude [mm] from curvature [1/m]; ``inf`` where the curvature is exactly 0."""
    kappa = np.abs(np.asarray(curvature, dtype=float))
    with np.errstate(divide="ignore"):
        return np.where(kappa > 0.0, 1e3 / np.where(kappa > 0.0, kappa, 1.0), np.inf)


@dataclass(frozen=True)
class CurvatureMap:
    """Gauss–Legendre quadrature of the eigenstrain resultants over the active layers.

    Build it with :func:`curvature_map`; call it with temperatures at :attr:`z`.

    Attributes
    ----------
    layers : tuple of Layer
        The stack.
    ambient : float
        Stress-free temperature for thermal expansion [°C].
    z : ndarray
        Quadrature nodes [m] (all active layers, bottom to top).
    weights : ndarray
        E × Gauss weight × half-thickness at each node [N/m].
    layer_of_node : ndarray of int
        Index of the layer each node belongs to.
    points_per_layer : tuple of int
        Quadrature points used in each layer (0 for layers without eigenstrain).
    section : SectionProperties
        Stiffness data of the stack.
    """

    layers: tuple[Layer, ...]
    ambient: float
    z: NDArray[np.float64]
    weights: NDArray[np.float64]
    layer_of_node: NDArray[np.int64]
    points_per_layer: tuple[int, ...]
    section: SectionProperties

    def resultants(
        self, temperature_c: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Eigenstrain resultants (N [N/m], M [N]) for temperatures [°C] at the nodes.

        ``temperature_c`` has shape ``(..., len(z))``; the results have shape ``(...)``.
        """
        rows, lead = self._rows(temperature_c)
        out = _blocked_resultants(self, rows, self._basis)
        if out is None:  # non-finite temperatures or an unusual table: every sample
            axial, moment = self._strain_resultants(rows)
        else:
            axial, moment = out[0], out[1]
        return axial.reshape(lead), moment.reshape(lead)

    def _rows(self, temperature_c: ArrayLike) -> tuple[NDArray[np.float64], tuple[int, ...]]:
        """(nodes, samples) rows of temperatures [°C] shaped ``(..., len(z))``, and ``...``."""
        temperature = np.asarray(temperature_c, dtype=float)
        if temperature.shape[-1] != self.z.size:
            raise ValueError(
                f"temperature_c has {temperature.shape[-1]} values per sample, expected "
                f"{self.z.size} (one per quadrature node)"
            )
        # work on (nodes, samples) rows: contiguous when the caller's array is the transpose of a
        # (nodes, samples) one, as Plant.respond passes it
        rows = np.moveaxis(temperature, -1, 0).reshape(self.z.size, -1)
        return rows, temperature.shape[:-1]

    def _strain_resultants(
        self, rows: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(N, M) of (nodes, samples) rows through :func:`eigenstrain` at every sample."""
        ranges = self._ranges
        if len(ranges) == 1:  # one active layer (the usual bimorph): no copy
            strain = eigenstrain(self.layers[ranges[0][0]], rows, self.ambient)
        else:
            strain = np.empty(rows.shape)
            for i, first, stop in ranges:
                strain[first:stop] = eigenstrain(self.layers[i], rows[first:stop], self.ambient)
        out = _weighted_rows(self._basis, strain)
        return out[0], out[1]

    @cached_property
    def _ranges(self) -> list[tuple[int, int, int]]:
        """:meth:`_layer_ranges`, computed once (it costs more than a short input's map)."""
        return self._layer_ranges()

    @cached_property
    def _basis(self) -> NDArray[np.float64]:
        """(2, nodes) weights of N and M: E·w and E·w·z."""
        return np.vstack([self.weights, self.weights * self.z])

    @cached_property
    def _curvature_weights(self) -> NDArray[np.float64]:
        """(1, nodes) weights of the curvature itself.

        κ = (z_b N − M)/D_c = Σ E·w (z_b − z)/D_c ε⁰: one output row instead of two.
        """
        sec = self.section
        return (self.weights * (sec.neutral_axis - self.z) / sec.bending)[None, :]

    def _layer_ranges(self) -> list[tuple[int, int, int]]:
        """(layer, first node, end node) for every layer with nodes (nodes are grouped by layer)."""
        owner = self.layer_of_node
        if owner.size == 0:
            return []
        cuts = np.flatnonzero(np.diff(owner)) + 1
        firsts = np.concatenate([[0], cuts]).astype(int)
        stops = np.concatenate([cuts, [owner.size]]).astype(int)
        return [(int(owner[a]), int(a), int(b)) for a, b in zip(firsts, stops, strict=True)]

    def __call__(self, temperature_c: ArrayLike) -> NDArray[np.float64]:
        """Curvature [1/m] for temperatures [°C] at the nodes, shape ``(..., len(z))``."""
        if self.z.size == 0:
            return np.zeros(np.shape(temperature_c)[:-1])
        rows, lead = self._rows(temperature_c)
        out = _blocked_resultants(self, rows, self._curvature_weights)
        if out is None:
            n, m = self._strain_resultants(rows)
            return curvature_from_resultants(n, m, self.section).reshape(lead)
        kappa: NDArray[np.float64] = out[0].reshape(lead)
        return kappa


def _weighted_rows(weights: NDArray[np.float64], rows: NDArray[np.float64]) -> NDArray[np.float64]:
    """``weights @ rows`` for weights (k, p) and rows (p, m), in column tiles.

    The tiles keep each BLAS call small enough to run on one thread: a multi-threaded product
    can be slowed down badly on a busy machine while it waits for a second core.
    """
    out = np.empty((weights.shape[0], rows.shape[1]))
    for lo in range(0, rows.shape[1], _TILE):
        np.matmul(weights, rows[:, lo : lo + _TILE], out=out[:, lo : lo + _TILE])
    return out


@lru_cache(maxsize=256)
def _curve_pieces(
    curve: ShrinkCurve,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]] | None:
    """(knots [°C], strains [-], slopes [1/K]) of a shrink table; None when not usable.

    ``slopes[k + 1]`` is the slope of segment k (``k = -1`` below the first knot, ``k = K - 1``
    above the last: both 0, the table is clamped), computed as :func:`numpy.interp` does.
    """
    knots = np.asarray(curve.temperature, dtype=float)
    values = np.asarray(curve.strain, dtype=float)
    usable = knots.size >= 1 and knots.size == values.size
    if not usable or not (np.all(np.isfinite(knots)) and np.all(np.isfinite(values))):
        return None
    if np.any(np.diff(knots) <= 0.0):
        return None
    slopes = np.zeros(knots.size + 1)
    slopes[1:-1] = np.diff(values) / np.diff(knots)
    return knots, values, slopes


def _block_pieces(
    cmap: CurvatureMap, lo: NDArray[np.float64], hi: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]] | None:
    """Per (node, block): eigenstrain slope [1/K] and offset [-] where it is affine, else a flag.

    ``lo``/``hi`` are each node row's lowest/highest temperature [°C] in each block.  Where no
    knot of the row's shrink table lies strictly inside (lo, hi), ε⁰ = slope·T + offset over the
    whole block; elsewhere ``straddle`` is set (slope and offset 0).  None: a table not usable.
    """
    slope = np.empty(lo.shape)
    offset = np.empty(lo.shape)
    straddle = np.zeros(lo.shape, dtype=bool)
    for i, first, stop in cmap._ranges:
        layer, sel = cmap.layers[i], slice(first, stop)
        alpha = layer.thermal_expansion  # ε⁰ = −shrink(T) + α (T − ambient)
        slope[sel] = alpha
        offset[sel] = -alpha * cmap.ambient
        if layer.shrink_strain is None:
            continue
        pieces = _curve_pieces(layer.shrink_strain)
        if pieces is None:
            return None
        knots, values, slopes = pieces
        seg = np.searchsorted(knots, lo[sel], side="right") - 1  # the segment holding lo
        at = np.maximum(seg, 0)
        rate = slopes[seg + 1]
        slope[sel] -= rate
        offset[sel] -= values[at] - rate * knots[at]
        straddle[sel] = np.searchsorted(knots, hi[sel], side="left") > seg + 1
    slope[straddle] = 0.0
    offset[straddle] = 0.0
    return slope, offset, straddle


def _blocked_resultants(
    cmap: CurvatureMap, rows: NDArray[np.float64], basis: NDArray[np.float64]
) -> NDArray[np.float64] | None:
    """``basis @ eigenstrain`` of (nodes, samples) temperatures [°C], shape (len(basis), samples).

    With ``basis`` the (2, nodes) E·w and E·w·z these are (N [N/m], M [N]); with the curvature
    weights E·w (z_b − z)/D_c, the curvature [1/m].

    The samples are cut into blocks of ``_BLOCK``; a node row whose temperatures in a block stay
    within one segment of its shrink table has an affine eigenstrain there, so the block is one
    small product with slope-scaled weights.  Only the (block, node) pairs a knot falls inside
    are evaluated per sample (:func:`eigenstrain`) and summed per block.  None for non-finite
    temperatures, an unusual table, fewer than ``_MIN_BLOCKS`` blocks, or when most pairs hold
    a knot (the caller evaluates every sample then).
    """
    p, m = rows.shape
    size = _BLOCK
    if p == 0 or m < _MIN_BLOCKS * size:  # few samples: np.interp is as fast
        return None
    starts = np.arange(0, m, size)
    lo, hi = _block_extremes(rows, starts)
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        return None
    pieces = _block_pieces(cmap, lo, hi)
    if pieces is None:
        return None
    slope, offset, straddle = pieces
    if 2 * np.count_nonzero(straddle) > straddle.size:  # mostly kinked blocks: no gain
        return None
    weights = basis[None, :, :] * slope.T[:, None, :]  # (blocks, outputs, nodes)
    constant = offset.T @ basis.T  # (blocks, outputs)
    out = np.empty((basis.shape[0], m))
    full, cut = m // size, (m // size) * size
    blocks = rows[:, :cut].reshape(p, full, size).transpose(1, 0, 2)
    out_blocks = out[:, :cut].reshape(-1, full, size).transpose(1, 0, 2)
    np.matmul(weights[:full], blocks, out=out_blocks)
    out_blocks += constant[:full, :, None]
    block, node = np.nonzero(straddle[:, :full].T)  # sorted by block, then node
    if block.size:  # the kinked (block, node) pairs, per sample
        strain = _node_strain(cmap, node, blocks[block, node])
        parts = basis[:, node].T[:, :, None] * strain[:, None, :]  # (pairs, outputs, samples)
        first = np.flatnonzero(np.r_[True, block[1:] != block[:-1]])  # each block's first pair
        out_blocks[block[first]] += np.add.reduceat(parts, first, axis=0)
    if cut < m:  # the last, shorter block
        tail = slice(cut, m)
        np.matmul(weights[full], rows[:, tail], out=out[:, tail])
        out[:, tail] += constant[full][:, None]
        nodes = np.flatnonzero(straddle[:, full])
        if nodes.size:
            out[:, tail] += basis[:, nodes] @ _node_strain(cmap, nodes, rows[nodes, tail])
    return out


def _block_extremes(
    rows: NDArray[np.float64], starts: NDArray[np.int64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Each row's least and largest value in each block (blocks start at ``starts``).

    In chunks of about ``_EXTREMES_BYTES``: the maximum then reads the chunk the minimum has just
    brought into cache (a pass over a few MB from memory costs as much as the reduction itself).
    The chunks go from the last to the first, which leaves the first samples in cache for the
    caller's next pass over the rows.
    """
    p, m = rows.shape
    nb = starts.size
    lo, hi = np.empty((p, nb)), np.empty((p, nb))
    step = max(1, _EXTREMES_BYTES // (8 * max(p, 1) * max(int(starts[1] if nb > 1 else m), 1)))
    for c0 in reversed(range(0, nb, step)):
        c1 = min(c0 + step, nb)
        first, stop = int(starts[c0]), int(starts[c1]) if c1 < nb else m
        chunk, at = rows[:, first:stop], starts[c0:c1] - first
        np.minimum.reduceat(chunk, at, axis=1, out=lo[:, c0:c1])
        np.maximum.reduceat(chunk, at, axis=1, out=hi[:, c0:c1])
    return lo, hi


def _node_strain(
    cmap: CurvatureMap, nodes: NDArray[np.int64], temperature: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Eigenstrain [-] of rows ``temperature`` [°C], row k at node ``nodes[k]``."""
    owner = cmap.layer_of_node[nodes]
    first = int(owner[0])
    if np.all(owner == first):
        return eigenstrain(cmap.layers[first], temperature, cmap.ambient)
    strain = np.empty(temperature.shape)
    for i in np.unique(owner):
        sel = owner == i
        strain[sel] = eigenstrain(cmap.layers[int(i)], temperature[sel], cmap.ambient)
    return strain


@lru_cache(maxsize=64)
def _gauss_legendre(points: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    nodes, weights = np.polynomial.legendre.leggauss(points)
    nodes.setflags(write=False)
    weights.setflags(write=False)
    return nodes, weights


def curvature_map(
    layers: Sequence[Layer], ambient: float, n_points: int | Sequence[int] = 4
) -> CurvatureMap:
    """Build the quadrature of the curvature map.

    Parameters
    ----------
    layers : sequence of Layer
        Bottom to top.
    ambient : float
        Stress-free temperature for thermal expansion [°C].
    n_points : int or sequence of int
        Gauss–Legendre points across each layer that has an eigenstrain (one number for all, or
        one per layer; entries for passive layers are ignored).  One point is exact for an
        isothermal layer with a linear strain law.

    Returns
    -------
    CurvatureMap
    """
    layers = tuple(layers)
    if isinstance(n_points, int | np.integer):
        counts = [int(n_points)] * len(layers)
    else:
        counts = [int(c) for c in n_points]
        if len(counts) != len(layers):
            raise ValueError(f"n_points has {len(counts)} entries for {len(layers)} layers")
    z_edges = np.concatenate([[0.0], np.cumsum([layer.thickness for layer in layers])])
    nodes: list[NDArray[np.float64]] = []
    weights: list[NDArray[np.float64]] = []
    owner: list[NDArray[np.int64]] = []
    used: list[int] = []
    for i, layer in enumerate(layers):
        if not layer.is_active:
            used.append(0)
            continue
        if counts[i] < 1:
            raise ValueError(f"n_points for layer {i} ({layer.name}) must be >= 1, got {counts[i]}")
        x, w = _gauss_legendre(counts[i])
        half = 0.5 * layer.thickness
        nodes.append(z_edges[i] + half * (x + 1.0))
        weights.append(layer.modulus * half * w)
        owner.append(np.full(counts[i], i, dtype=np.int64))
        used.append(counts[i])
    empty = not nodes
    return CurvatureMap(
        layers=layers,
        ambient=float(ambient),
        z=np.zeros(0) if empty else np.concatenate(nodes),
        weights=np.zeros(0) if empty else np.concatenate(weights),
        layer_of_node=np.zeros(0, dtype=np.int64) if empty else np.concatenate(owner),
        points_per_layer=tuple(used),
        section=section_properties(layers),
    )


#: Curvature [1/m] below which relative radius errors are not scored (R > 1 m is "flat").
CURVATURE_FLOOR = 1.0


def curvature_sensitivity(cmap: CurvatureMap) -> float:
    """Bound on |dκ/dT| for a temperature error spread over the nodes [1/(m K)].

    Σ over the quadrature nodes of |weight| × the steepest eigenstrain slope of the node's layer
    (shrink table or thermal expansion) × the lever arm |z − z_b|, over the bending stiffness.
    The value barely depends on the number of Gauss points.
    """
    total = 0.0
    for i, layer in enumerate(cmap.layers):
        sel = cmap.layer_of_node == i
        if not np.any(sel):
            continue
        slope = abs(layer.thermal_expansion)
        if layer.shrink_strain is not None:
            temps = np.asarray(layer.shrink_strain.temperature)
            strains = np.asarray(layer.shrink_strain.strain)
            if temps.size > 1:
                slope += float(np.max(np.abs(np.diff(strains) / np.diff(temps))))
        arm = np.abs(cmap.z[sel] - cmap.section.neutral_axis)
        total += slope * float(np.sum(np.abs(cmap.weights[sel]) * arm))
    return total / cmap.section.bending


def temperature_budget(
    layers: Sequence[Layer], ambient: float, temperature_tol: float, radius_tol: float
) -> float:
    """Temperature error [K] that keeps both parts of a scene's tolerance.

    The smaller of ``temperature_tol`` and the temperature error whose effect on the curvature
    (:func:`curvature_sensitivity`) stays within ``radius_tol`` (relative) at
    :data:`CURVATURE_FLOOR`, where relative radius errors are largest.
    """
    sensitivity = curvature_sensitivity(curvature_map(layers, ambient, 4))
    if sensitivity <= 0:
        return float(temperature_tol)
    return float(min(temperature_tol, radius_tol * CURVATURE_FLOOR / sensitivity))
