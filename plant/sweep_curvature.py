"""The curvature map of many stacks at once: per-stack quadrature nodes, shared strain laws.

S stacks share their layers' shrink curves (each may be shifted along T and scaled per stack, as
``layers.N.shrink_shift`` / ``shrink_scale`` overrides do) but have their own thicknesses, moduli,
expansion coefficients and ambient temperatures.  A thickness moves the Gauss–Legendre nodes, so
node heights and weights are computed per stack; a shrink curve is one table for all stacks, so
the strain of every node of every stack at every sample is one :func:`numpy.interp` call per
layer.  Per stack this is :func:`plant.curvature_map` (tests/test_design_sweep.py).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .scene import Layer

__all__ = ["LayerFields", "NodeCurvature", "node_curvature"]


@dataclass(frozen=True)
class LayerFields:
    """Per-stack values of the layer properties a sweep may change, each shape (S, L).

    Attributes
    ----------
    thickness : ndarray
        [m].
    conductivity : ndarray
        [W/(m K)].
    diffusivity : ndarray
        [m²/s].
    modulus : ndarray
        [Pa].
    thermal_expansion : ndarray
        [1/K].
    shrink_shift : ndarray
        Shift of the layer's shrink curve along T [K] (0: as in the base scene).
    shrink_scale : ndarray
        Factor on the layer's shrink strain [-] (1: as in the base scene).
    """

    thickness: NDArray[np.float64]
    conductivity: NDArray[np.float64]
    diffusivity: NDArray[np.float64]
    modulus: NDArray[np.float64]
    thermal_expansion: NDArray[np.float64]
    shrink_shift: NDArray[np.float64]
    shrink_scale: NDArray[np.float64]

    def take(self, rows: NDArray[np.intp] | slice) -> LayerFields:
        """The fields of stacks ``rows``.

        Parameters
        ----------
        rows : ndarray of int or slice
            Which stacks.

        Returns
        -------
        LayerFields
            The same fields (their units) for those stacks.
        """
        return LayerFields(*(np.asarray(getattr(self, f))[rows] for f in self.__dataclass_fields__))


@dataclass(frozen=True)
class NodeCurvature:
    """Gauss–Legendre quadrature of the eigenstrain resultants of S stacks.

    Attributes
    ----------
    layers : tuple of Layer
        The base stack (its shrink curves are the tables every stack uses).
    node_layer : tuple of int
        The layer of each of the J nodes (the same in every stack).
    z : ndarray, shape (S, J)
        Node heights [m].
    local : ndarray, shape (S, J)
        Node heights above the bottom of their layer [m].
    weights : ndarray, shape (S, J)
        E × Gauss weight × half-thickness [N/m].
    neutral_axis, bending : ndarray, shape (S,)
        z_b [m] and D_c [N m] of each stack (:func:`plant.section_properties`).
    ambient : ndarray, shape (S,)
        Stress-free temperature of thermal expansion [°C].
    fields : LayerFields
        The per-stack layer values (expansion, shrink shift and scale are read here).
    """

    layers: tuple[Layer, ...]
    node_layer: tuple[int, ...]
    z: NDArray[np.float64]
    local: NDArray[np.float64]
    weights: NDArray[np.float64]
    neutral_axis: NDArray[np.float64]
    bending: NDArray[np.float64]
    ambient: NDArray[np.float64]
    fields: LayerFields

    def __call__(
        self, temperature_c: NDArray[np.float64], rows: NDArray[np.intp] | slice = slice(None)
    ) -> NDArray[np.float64]:
        """Curvature [1/m] of stacks ``rows`` from temperatures [°C] at their nodes.

        ``temperature_c`` has shape (len(rows), ..., J); the result has shape (len(rows), ...).
        """
        temps = np.asarray(temperature_c, dtype=float)
        kappa = np.zeros(temps.shape[:-1])
        lead = (-1,) + (1,) * (temps.ndim - 1)  # per-stack values against (rows, ..., J)
        # κ = (z_b N − M)/D = Σⱼ wⱼ (z_b − zⱼ) εⱼ / D: one weighted sum per layer's node block
        lever = (self.weights * (self.neutral_axis[:, None] - self.z))[rows]
        lever /= self.bending[rows, None]
        lever = lever.reshape(temps.shape[:1] + (1,) * (temps.ndim - 2) + (-1,))
        for i, first, stop in self._blocks():
            t_layer = temps[..., first:stop]
            strain = np.zeros(t_layer.shape)
            curve = self.layers[i].shrink_strain
            if curve is not None:
                shift = self.fields.shrink_shift[rows, i]
                shifted = t_layer - shift.reshape(lead) if np.any(shift != 0.0) else t_layer
                strain = np.interp(shifted, curve.temperature, curve.strain)
                scale = self.fields.shrink_scale[rows, i]
                strain *= -scale.reshape(lead) if np.any(scale != 1.0) else -1.0
            expansion = self.fields.thermal_expansion[rows, i]
            if np.any(expansion != 0.0):
                amb = self.ambient[rows].reshape(lead)
                strain += expansion.reshape(lead) * (t_layer - amb)
            kappa += np.einsum("...j,...j->...", strain, lever[..., first:stop])
        return kappa

    def _blocks(self) -> list[tuple[int, int, int]]:
        """(layer, first node, end node) of every layer with nodes (nodes are grouped by layer)."""
        out: list[tuple[int, int, int]] = []
        for j, i in enumerate(self.node_layer):
            if out and out[-1][0] == i:
                out[-1] = (i, out[-1][1], j + 1)
            else:
                out.append((i, j, j + 1))
        return out


def node_curvature(
    layers: Sequence[Layer],
    fields: LayerFields,
    ambient: NDArray[np.float64],
    n_points: int = 4,
) -> NodeCurvature:
    """The quadrature of the curvature map of every stack.

    Parameters
    ----------
    layers : sequence of Layer
        The base stack: which layers carry a shrink curve, and its tables.
    fields : LayerFields
        Per-stack layer values, shape (S, L) each.
    ambient : ndarray, shape (S,)
        Stress-free temperatures [°C].
    n_points : int
        Gauss points across each layer with an eigenstrain in any stack (as
        :func:`plant.curvature_map`, whose default ``Plant.build`` uses: 4).

    Returns
    -------
    NodeCurvature
    """
    layers = tuple(layers)
    if n_points < 1:
        raise ValueError(f"n_points must be >= 1, got {n_points}")
    # a layer active in some stacks only gets nodes everywhere: where its eigenstrain is 0 they
    # add exactly 0 to the resultants
    active = [
        i
        for i, layer in enumerate(layers)
        if layer.shrink_strain is not None or np.any(fields.thermal_expansion[:, i] != 0.0)
    ]
    x, w = np.polynomial.legendre.leggauss(n_points)
    d = fields.thickness
    edges = np.concatenate([np.zeros((d.shape[0], 1)), np.cumsum(d, axis=1)], axis=1)
    half = 0.5 * d[:, active]  # (S, A)
    z = (edges[:, active][:, :, None] + half[:, :, None] * (x + 1.0)).reshape(d.shape[0], -1)
    weights = ((fields.modulus[:, active] * half)[:, :, None] * w).reshape(d.shape[0], -1)
    node_layer = tuple(i for i in active for _ in range(n_points))
    local = z - edges[:, list(node_layer)]
    modulus = fields.modulus
    axial = np.sum(modulus * d, axis=1)
    z_b = np.sum(modulus * np.diff(edges**2, axis=1) / 2.0, axis=1) / axial
    centred = edges - z_b[:, None]
    bending = np.sum(modulus * np.diff(centred**3, axis=1) / 3.0, axis=1)
    return NodeCurvature(
        layers, node_layer, z, local, weights, z_b, bending, np.asarray(ambient, float), fields
    )
