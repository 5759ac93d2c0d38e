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
        """The fields of stacks ``rows``."""
        return LayerFields(
            *(np.asarray(getattr(self, f))[rows] for f in self.__dataclass_fields__)
        )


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
        if self.z.shape[1] == 0:
            return np.zeros(temps.shape[:-1])
        lead = (-1,) + (1,) * (temps.ndim - 1)  # per-stack values against (rows, ..., J)
        strain = np.zeros(temps.shape)
        columns = np.asarray(self.node_layer)
        for i, layer in enumerate(self.layers):
            sel = np.flatnonzero(columns == i)
            if sel.size == 0:
                continue
            t_layer = temps[..., sel]
            curve = layer.shrink_strain
            if curve is not None:
                shift = self.fields.shrink_shift[rows, i].reshape(lead)
                scale = self.fields.shrink_scale[rows, i].reshape(lead)
                shrink = np.interp(t_layer - shift, curve.temperature, curve.strain)
                strain[..., sel] = -shrink * scale
            expansion = self.fields.thermal_expansion[rows, i]
            if np.any(expansion != 0.0):
                amb = self.ambient[rows].reshape(lead)
                strain[..., sel] += expansion.reshape(lead) * (t_layer - amb)
        w = self.weights[rows].reshape(temps.shape[:1] + (1,) * (temps.ndim - 2) + (-1,))
        z = self.z[rows].reshape(w.shape)
        axial = np.sum(w * strain, axis=-1)
        moment = np.sum(w * z * strain, axis=-1)
        z_b = self.neutral_axis[rows].reshape(lead[:-1])
        kappa: NDArray[np.float64] = (z_b * axial - moment) / self.bending[rows].reshape(
            lead[:-1]
        )
        return kappa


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
