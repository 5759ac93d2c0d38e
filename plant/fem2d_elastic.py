"""Thermo-elasticity of the 2-D strip section: biquadratic elements, eigenstrain loads.

Each layer is isotropic (the scene's modulus, a Poisson's ratio from the settings) and carries the
eigenstrain of the 1-D model along the strip, ε⁰_xx = −s(T) + α_th θ (s the layer's shrink curve),
and ``transverse_shrink · s + α_th θ`` across it (y and z).  Plane stress (σ_yy = 0, a narrow
strip) or plane strain (ε_yy = 0, a wide strip: the plate limit).  Small strains, small rotations,
as in the 1-D beam.  The free strip is held statically determinately (both displacements at the
bottom of the mid-length section, the axial one at its top), so no reaction forces arise.

Biquadratic Lagrange elements (``ElementQuad2``) represent the far-field solution, ε_xx linear in
z and the layers' transverse strain piecewise linear, exactly, so away from the ends the discrete
curvature is Eq. 21's up to round-off, and nothing locks in bending.  The curvature along the
strip is w'' of the bottom face's displacement on each element, the mean curvature its length
average, the end deflection the ends' rise over the mid-length tangent (κℓ²/8 for a uniform κ).
The mean curvature and end deflection are linear in the eigenstress, so their adjoint weights at
the quadrature points are computed once and a time series costs two dot products per output.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.sparse.linalg import splu

from .fem2d_mesh import Fem2dSettings, scikit_fem
from .fem2d_thermal import element_layers
from .scene import Scene

__all__ = ["ElasticSystem", "elastic_system", "layer_eigenstress"]


def layer_eigenstress(
    modulus: float, poisson: float, transverse: float, stress_state: str
) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]]:
    """In-plane Lamé constants and eigenstresses of one isotropic layer.

    Parameters
    ----------
    modulus : float
        Young's modulus E [Pa].
    poisson : float
        Poisson's ratio ν [-].
    transverse : float
        Transverse eigenstrain per unit shrink [-] (``Fem2dSettings.transverse_shrink``).
    stress_state : {"plane_stress", "plane_strain"}
        Which 2-D reduction.

    Returns
    -------
    lame : (float, float)
        (λ, μ) of the 2-D problem [Pa] (λ* = 2λμ/(λ + 2μ) in plane stress).
    per_shrink : (float, float)
        (σ⁰_xx, σ⁰_zz) per unit shrink strain [Pa], eigenstrain (−1, r, r).
    per_expansion : (float, float)
        (σ⁰_xx, σ⁰_zz) per unit α_th θ [Pa], eigenstrain (1, 1, 1).
    """
    lam = modulus * poisson / ((1 + poisson) * (1 - 2 * poisson))
    mu = modulus / (2 * (1 + poisson))

    def stress(ex: float, ey: float, ez: float) -> tuple[float, float]:
        if stress_state == "plane_strain":
            trace = lam * (ex + ey + ez)
        else:
            trace = 2 * lam * mu / (lam + 2 * mu) * (ex + ez)
        return trace + 2 * mu * ex, trace + 2 * mu * ez

    lam_2d = lam if stress_state == "plane_strain" else 2 * lam * mu / (lam + 2 * mu)
    return (lam_2d, mu), stress(-1.0, transverse, transverse), stress(1.0, 1.0, 1.0)


@dataclass
class ElasticSystem:
    """The factorised elastic problem of one section and its output functionals.

    Attributes
    ----------
    basis : skfem.Basis
        Vector biquadratic basis (quadrature order 4).
    interpolation : scipy.sparse matrix
        θ at the quadrature points (flattened element-major) from θ at the thermal (bilinear)
        nodes.
    shrink_layers : list of (ndarray, ShrinkCurve)
        Elements of each layer with a shrink curve, and the curve.
    expansion : ndarray
        α_th of every element [1/K].
    per_shrink, per_expansion : ndarray
        Eigenstress (σ⁰_xx, σ⁰_zz) per unit shrink / per unit α_th θ, shape (2, elements) [Pa].
    mean_weights, deflection_weights : ndarray
        Adjoint weights, shape (2, elements, points): Σ w·σ⁰ is the mean curvature [1/m] or the
        end deflection [m].
    profile : scipy.sparse matrix
        Curvature [1/m] of every bottom-face element from the displacement DOFs.
    profile_x : ndarray
        Element centres along the strip [m].
    """

    basis: Any
    interpolation: sp.csr_matrix
    shrink_layers: list[tuple[NDArray[np.int64], Any]]
    expansion: NDArray[np.float64]
    ambient: float
    per_shrink: NDArray[np.float64]
    per_expansion: NDArray[np.float64]
    free: NDArray[np.int64]
    factor: Any
    mean_weights: NDArray[np.float64]
    deflection_weights: NDArray[np.float64]
    profile: sp.csr_matrix
    profile_x: NDArray[np.float64]

    def eigenstress(self, theta_nodes: NDArray[np.float64]) -> NDArray[np.float64]:
        """(σ⁰_xx, σ⁰_zz) at the quadrature points, shape (2, elements, points) [Pa].

        ``theta_nodes`` is θ = T − T_air at the thermal nodes [K].

        Parameters
        ----------
        theta_nodes : ndarray
            θ = T − T_air at the thermal nodes [K].

        Returns
        -------
        ndarray, shape (2, elements, points)
            (σ⁰_xx, σ⁰_zz) [Pa].
        """
        n_el, n_q = self.basis.dx.shape
        theta = (self.interpolation @ theta_nodes).reshape(n_el, n_q)
        shrink = np.zeros((n_el, n_q))
        for elements, curve in self.shrink_layers:
            shrink[elements] = curve(theta[elements] + self.ambient)
        expansion = self.expansion[:, None] * theta
        out: NDArray[np.float64] = (
            self.per_shrink[:, :, None] * shrink + self.per_expansion[:, :, None] * expansion
        )
        return out

    def outputs(self, theta_nodes: NDArray[np.float64]) -> tuple[float, float]:
        """Mean curvature [1/m] and end deflection [m] for θ at the thermal nodes [K].

        Parameters
        ----------
        theta_nodes : ndarray
            θ at the thermal nodes [K].

        Returns
        -------
        curvature : float
            Mean curvature over the strip [1/m].
        deflection : float
            End deflection [m].
        """
        stress = self.eigenstress(theta_nodes)
        return float(np.sum(self.mean_weights * stress)), float(
            np.sum(self.deflection_weights * stress)
        )

    def displacement(self, theta_nodes: NDArray[np.float64]) -> NDArray[np.float64]:
        """Displacement DOFs [m] for θ at the thermal nodes [K] (a full solve).

        Parameters
        ----------
        theta_nodes : ndarray
            θ at the thermal nodes [K].

        Returns
        -------
        ndarray
            The displacement degrees of freedom [m] (clamped ones 0).
        """
        fem, _ = scikit_fem()

        stress = self.eigenstress(theta_nodes)

        def _load(v: Any, w: Any) -> Any:
            return w["sx"] * v.grad[0][0] + w["sz"] * v.grad[1][1]

        f = fem.asm(fem.LinearForm(_load), self.basis, sx=stress[0], sz=stress[1])
        u = np.zeros(self.basis.N)
        u[self.free] = self.factor.solve(f[self.free])
        return u

    def curvature_profile(
        self, theta_nodes: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Element centres along the strip [m] and the curvature there [1/m].

        Parameters
        ----------
        theta_nodes : ndarray
            θ at the thermal nodes [K].

        Returns
        -------
        x : ndarray
            Element centres along the strip [m].
        curvature : ndarray
            The curvature there [1/m].
        """
        return self.profile_x, np.asarray(self.profile @ self.displacement(theta_nodes))


def _interpolation(mesh: Any, n_points: int) -> sp.csr_matrix:
    """Values at the order-4 quadrature points from the bilinear nodal values."""
    fem, _ = scikit_fem()

    basis = fem.Basis(mesh, fem.ElementQuad1(), intorder=4)
    n_el, n_q = basis.dx.shape
    if n_q != n_points:
        raise RuntimeError(f"quadrature mismatch: {n_q} vs {n_points} points per element")
    rows = np.arange(n_el * n_q).reshape(n_el, n_q)
    r, c, v = [], [], []
    for i, phi in enumerate(basis.basis):
        r.append(rows.ravel())
        c.append(np.repeat(basis.element_dofs[i], n_q))
        v.append(np.asarray(phi[0]).ravel())
    shape = (n_el * n_q, mesh.p.shape[1])
    return sp.coo_matrix((np.concatenate(v), (np.concatenate(r), np.concatenate(c))), shape).tocsr()


def _bottom_functionals(
    basis: Any, length: float
) -> tuple[sp.csr_matrix, NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Curvature per bottom element, mean curvature and end deflection as rows on the DOFs."""
    dofs = basis.get_dofs(lambda p: np.isclose(p[1], 0.0, atol=1e-15)).all("u^2")
    order = np.argsort(basis.doflocs[0, dofs])
    dofs, x = dofs[order], basis.doflocs[0, dofs[order]]
    n_el = (dofs.size - 1) // 2
    first, mid, last = dofs[0:-1:2], dofs[1::2], dofs[2::2]
    h = x[2::2] - x[0:-1:2]
    rows = np.repeat(np.arange(n_el), 3)
    cols = np.column_stack([first, mid, last]).ravel()
    vals = (np.array([4.0, -8.0, 4.0])[None, :] / (h * h)[:, None]).ravel()
    profile = sp.coo_matrix((vals, (rows, cols)), shape=(n_el, basis.N)).tocsr()
    mean = np.asarray(h @ profile.toarray()).ravel() / length
    # the mid-length tangent: the mean of the two elements' slopes at their common vertex
    j = int(np.argmin(np.abs(x[0::2] - 0.5 * length)))
    slope = np.zeros(basis.N)
    left, right = j - 1, j
    np.add.at(slope, [first[left], mid[left], last[left]], np.array([0.5, -2.0, 1.5]) / h[left])
    np.add.at(
        slope, [first[right], mid[right], last[right]], np.array([-1.5, 2.0, -0.5]) / h[right]
    )
    deflection = np.zeros(basis.N)
    centre = dofs[2 * j]
    for end in (0, dofs.size - 1):
        deflection[dofs[end]] += 0.5
        deflection[centre] -= 0.5
        deflection -= 0.5 * (x[end] - x[2 * j]) * slope
    centres = 0.5 * (x[0:-1:2] + x[2::2])
    return profile, mean, deflection, centres


def elastic_system(scene: Scene, mesh: Any, settings: Fem2dSettings) -> ElasticSystem:
    """Assemble and factorise the section's elasticity, with its output functionals.

    Parameters
    ----------
    scene : Scene
        Layers (modulus, shrink curve, thermal expansion) and the ambient temperature.
    mesh : skfem.MeshQuad
        The section's mesh (with a vertex at the mid-length of the bottom and top faces).
    settings : Fem2dSettings
        ``stress_state``, ``poisson_ratio``, ``transverse_shrink``.

    Returns
    -------
    ElasticSystem
    """
    fem, helpers = scikit_fem()

    basis = fem.Basis(mesh, fem.ElementVector(fem.ElementQuad2()), intorder=4)
    n_q = basis.dx.shape[1]
    layer = element_layers(scene, mesh)
    nu = settings.poisson(len(scene.layers))
    consts = [
        layer_eigenstress(lay.modulus, nu[i], settings.transverse_shrink, settings.stress_state)
        for i, lay in enumerate(scene.layers)
    ]
    lam = np.repeat(np.array([c[0][0] for c in consts])[layer][:, None], n_q, axis=1)
    mu = np.repeat(np.array([c[0][1] for c in consts])[layer][:, None], n_q, axis=1)

    def _elasticity(u: Any, v: Any, w: Any) -> Any:
        eps_u, eps_v = helpers.sym_grad(u), helpers.sym_grad(v)
        return 2.0 * w["mu"] * helpers.ddot(eps_u, eps_v) + w["lam"] * helpers.trace(
            eps_u
        ) * helpers.trace(eps_v)

    stiffness = fem.asm(fem.BilinearForm(_elasticity), basis, lam=lam, mu=mu).tocsr()
    length = float(mesh.p[0].max())
    height = float(mesh.p[1].max())
    at_mid = np.isclose(basis.doflocs[0], 0.5 * length, rtol=1e-12)
    bottom = np.isclose(basis.doflocs[1], 0.0, atol=1e-15)
    top = np.isclose(basis.doflocs[1], height, rtol=1e-12)
    comp_u, comp_w = np.zeros(basis.N, bool), np.zeros(basis.N, bool)
    comp_u[basis.get_dofs().all("u^1")] = True
    comp_w[basis.get_dofs().all("u^2")] = True
    fixed = np.flatnonzero(at_mid & ((bottom & (comp_u | comp_w)) | (top & comp_u)))
    if fixed.size != 3:
        raise RuntimeError(f"expected 3 supporting DOFs at mid-length, found {fixed.size}")
    free = np.setdiff1d(np.arange(basis.N), fixed)
    factor = splu(stiffness[free][:, free].tocsc())

    profile, mean, deflection, centres = _bottom_functionals(basis, length)

    def adjoint(row: NDArray[np.float64]) -> NDArray[np.float64]:
        y = np.zeros(basis.N)
        y[free] = factor.solve(row[free])
        g = basis.interpolate(y).grad
        return np.stack([g[0, 0] * basis.dx, g[1, 1] * basis.dx])

    shrink_layers = [
        (np.flatnonzero(layer == i), lay.shrink_strain)
        for i, lay in enumerate(scene.layers)
        if lay.shrink_strain is not None
    ]
    return ElasticSystem(
        basis=basis,
        interpolation=_interpolation(mesh, n_q),
        shrink_layers=shrink_layers,
        expansion=np.array([lay.thermal_expansion for lay in scene.layers])[layer],
        ambient=scene.environment.ambient,
        per_shrink=np.array([c[1] for c in consts]).T[:, layer],
        per_expansion=np.array([c[2] for c in consts]).T[:, layer],
        free=free,
        factor=factor,
        mean_weights=adjoint(mean),
        deflection_weights=adjoint(deflection),
        profile=profile,
        profile_x=centres,
    )
