"""Transient heat conduction in the 2-D strip section: bilinear finite elements, implicit steps.

With θ = T − T_air the section obeys ρc ∂_tθ = ∇·(k∇θ) in every layer, Robin faces
k∂_nθ = −hθ on the bottom and top (the scene's ``h_bottom``, ``h_top``) and on the two ends when
they are convective, and a flux jump q_loc·u(t) across the heater plane over the heater's
footprint.  The power is conserved: the 1-D model spreads P over the strip's area (flux
q = P/A), so the footprint of total length L_fp carries q_loc = q·ℓ/L_fp.

Galerkin with bilinear quadrilaterals (scikit-fem's ``ElementQuad1``, consistent mass) gives
M θ' = −A θ + b u(t); it is stepped by backward Euler or variable-step BDF2 (both L-stable, so the
heater's switches cause no ringing) on steps that land on every output time and switch.  The
output functionals (mean over the footprint, the eigenstrain at the elastic quadrature points)
are linear maps of θ, built once.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.sparse.linalg import splu

from .fem2d_mesh import Fem2dSettings, HeaterPattern, heater_footprint, scikit_fem, strip_length
from .scene import Scene

__all__ = ["ThermalSystem", "element_layers", "step_times", "thermal_system", "time_steps"]


@dataclass(frozen=True)
class ThermalSystem:
    """The assembled semi-discrete heat equation M θ' = −A θ + b u of one section.

    Attributes
    ----------
    mass : scipy.sparse matrix
        M = ∫ρc φ_i φ_j [J/(K m)] (per unit width).
    stiffness : scipy.sparse matrix
        A = ∫k∇φ_i·∇φ_j + Σ_faces ∫h φ_i φ_j [W/(K m)].
    load : ndarray
        b = q_loc ∫_footprint φ_i [W/m] at u = 1.
    heater_mean : ndarray
        Row w with w·θ the mean of θ over the heater's footprint [-].
    nodes : ndarray
        Node coordinates, shape (2, n) [m].
    """

    mass: sp.csr_matrix
    stiffness: sp.csr_matrix
    load: NDArray[np.float64]
    heater_mean: NDArray[np.float64]
    nodes: NDArray[np.float64]


def _layer_of(scene: Scene, z: NDArray[np.float64]) -> NDArray[np.int64]:
    """Layer index at heights ``z`` [m] (element centres)."""
    inner = scene.boundaries[1:-1]
    return np.searchsorted(inner, z).astype(np.int64)


def element_layers(scene: Scene, mesh: Any) -> NDArray[np.int64]:
    """Layer index of every element of a scikit-fem mesh of the section.

    Parameters
    ----------
    scene : Scene
        The layer boundaries [m].
    mesh : skfem.Mesh
        A mesh of the section (node coordinates ``mesh.p`` [m], x along, z through).

    Returns
    -------
    ndarray of int
        The layer (0 = bottom) holding each element's centre, shape ``(n_elements,)``.
    """
    centres = mesh.p[:, mesh.t].mean(axis=1)
    return _layer_of(scene, centres[1])


def thermal_system(
    scene: Scene, mesh: Any, settings: Fem2dSettings, pattern: HeaterPattern
) -> ThermalSystem:
    """Assemble the heat equation of the section on a scikit-fem quadrilateral mesh.

    Parameters
    ----------
    scene : Scene
        Layers, heater (interface, power, area) and environment.
    mesh : skfem.MeshQuad
        The tensor mesh of :func:`plant.fem2d_mesh.node_lines`.
    settings : Fem2dSettings
        ``edges`` and ``h_edge`` (the other fields are not used here).
    pattern : HeaterPattern
        The heater's footprint.

    Returns
    -------
    ThermalSystem
    """
    fem, helpers = scikit_fem()

    basis = fem.Basis(mesh, fem.ElementQuad1(), intorder=2)
    layer = element_layers(scene, mesh)
    k = np.array([lay.conductivity for lay in scene.layers])[layer]
    rc = np.array([lay.heat_capacity for lay in scene.layers])[layer]
    kq = np.repeat(k[:, None], basis.dx.shape[1], axis=1)
    cq = np.repeat(rc[:, None], basis.dx.shape[1], axis=1)

    def _conduction(u: Any, v: Any, w: Any) -> Any:
        return w["k"] * helpers.dot(helpers.grad(u), helpers.grad(v))

    def _capacity(u: Any, v: Any, w: Any) -> Any:
        return w["c"] * u * v

    def _robin(u: Any, v: Any, _: Any) -> Any:
        return u * v

    def _unit(v: Any, _: Any) -> Any:
        return v

    stiffness = fem.asm(fem.BilinearForm(_conduction), basis, k=kq)
    mass = fem.asm(fem.BilinearForm(_capacity), basis, c=cq)
    length = strip_length(scene, settings)
    height = float(scene.boundaries[-1])
    env = scene.environment
    h_edge = 0.5 * (env.h_bottom + env.h_top) if settings.h_edge is None else settings.h_edge
    faces: list[tuple[float, Callable[[NDArray[np.float64]], NDArray[np.bool_]]]] = [
        (env.h_bottom, lambda p: np.isclose(p[1], 0.0, atol=1e-12 * height)),
        (env.h_top, lambda p: np.isclose(p[1], height, rtol=1e-12)),
    ]
    if settings.edges == "convective":
        faces.append(
            (
                h_edge,
                lambda p: np.isclose(p[0], 0.0, atol=1e-12 * length) | np.isclose(p[0], length),
            )
        )
    for h, where in faces:
        if h > 0.0:
            face_basis = fem.FacetBasis(
                mesh, fem.ElementQuad1(), facets=mesh.facets_satisfying(where)
            )
            stiffness = stiffness + h * fem.asm(fem.BilinearForm(_robin), face_basis)

    foot = heater_footprint(length, pattern)
    z_h = scene.heater_z

    def on_heater(p: NDArray[np.float64]) -> NDArray[np.bool_]:
        inside = np.zeros(p.shape[1], dtype=bool)
        for a, b in foot:
            inside |= (p[0] > a) & (p[0] < b)
        on_plane: NDArray[np.bool_] = np.isclose(p[1], z_h, atol=1e-9 * height)
        return on_plane & inside

    heater_facets = mesh.facets_satisfying(on_heater, boundaries_only=False)
    integral = fem.asm(
        fem.LinearForm(_unit), fem.FacetBasis(mesh, fem.ElementQuad1(), facets=heater_facets)
    )
    covered = float(np.sum(foot[:, 1] - foot[:, 0]))
    q_loc = scene.heater.flux * length / covered
    return ThermalSystem(
        mass=mass.tocsr(),
        stiffness=stiffness.tocsr(),
        load=q_loc * integral,
        heater_mean=integral / covered,
        nodes=np.asarray(mesh.p, dtype=float),
    )


def step_times(
    output_times: NDArray[np.float64],
    switch_times: NDArray[np.float64],
    dt: float,
    start_levels: int = 4,
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Time steps landing on every output time and switch, none longer than ``dt``.

    After t = 0 and after every switch the first step is split into steps growing by 2
    (h/2^L, h/2^L, h/2^(L-1), …, h/2): the fast through-thickness modes a switch excites decay
    within a few milliseconds, and the one backward-Euler step that restarts BDF2 there would
    otherwise leave an error of a few 0.01 K at the next output.  The pattern scales with ``dt``,
    so the observed orders are kept.

    Parameters
    ----------
    output_times : ndarray
        Output times [s], increasing, the first ≥ 0.
    switch_times : ndarray
        Times where the heater input jumps [s].
    dt : float
        Largest step [s].
    start_levels : int
        L, the number of halvings of the first step after a switch (0: none).

    Returns
    -------
    grid : ndarray
        Step end points from 0 [s].
    output_index : ndarray of int
        Position of every output time in ``grid``.
    """
    end = float(output_times[-1])
    switches = switch_times[switch_times < end]
    marks = np.unique(np.concatenate([[0.0], output_times, switches]))
    starts = np.concatenate([[0.0], switches])
    fractions = np.concatenate([[0.0], 2.0 ** -np.arange(start_levels, 0, -1)])
    pieces = [marks[:1]]
    for a, b in itertools.pairwise(marks):
        n = max(1, int(np.ceil((b - a) / dt - 1e-9)))
        steps = a + (b - a) * np.arange(1, n + 1) / n
        if start_levels > 0 and np.any(np.isclose(a, starts, rtol=0.0, atol=1e-12 * end)):
            h = (b - a) / n
            steps = np.concatenate([a + h * fractions[1:], steps])
        pieces.append(steps)
    grid = np.concatenate(pieces)
    index = np.searchsorted(grid, output_times - 1e-12 * max(end, 1.0))
    return grid, index.astype(np.int64)


def time_steps(
    system: ThermalSystem,
    grid: NDArray[np.float64],
    drive: Callable[[float, float], float],
    scheme: str,
    restarts: NDArray[np.float64] | None = None,
) -> Iterator[NDArray[np.float64]]:
    """θ at every point of ``grid`` (θ = 0 at ``grid[0]``), by backward Euler or BDF2.

    Parameters
    ----------
    system : ThermalSystem
        The semi-discrete equation.
    grid : ndarray
        Step end points [s] (from :func:`step_times`).
    drive : callable
        ``drive(t0, t1)`` → u on the step (t0, t1) [-] (steps never straddle a switch).
    scheme : {"bdf2", "euler"}
        The variable-step BDF2 ``(1+2ω)/(1+ω) θ₊ − (1+ω) θ + ω²/(1+ω) θ₋ = h (−Aθ₊ + bu)`` with
        ω = h/h_prev, started by one backward-Euler step; or backward Euler throughout.
    restarts : ndarray, optional
        Times [s] (the heater's switches) after which BDF2 starts again with one backward-Euler
        step: across a kink of θ(t) BDF2's local error is O(h), not O(h³), and would make the
        scheme first order.

    Yields
    ------
    ndarray
        θ [K] at ``grid[0]``, ``grid[1]``, ...
    """
    mass, stiff = system.mass, system.stiffness
    factors: dict[tuple[float, float], Any] = {}

    def solver(a0: float, h: float) -> Any:
        key = (a0, h)
        if key not in factors:
            factors[key] = splu((a0 * mass + h * stiff).tocsc())
        return factors[key]

    theta = np.zeros(mass.shape[0])
    previous: NDArray[np.float64] | None = None
    h_prev = 0.0
    kinks = np.zeros(grid.size, dtype=bool)
    if restarts is not None and restarts.size:
        where = np.searchsorted(grid, restarts)
        where = where[where < grid.size]
        kinks[where[np.isclose(grid[where], restarts[: where.size], rtol=1e-12)]] = True
    yield theta
    for i, (t0, t1) in enumerate(itertools.pairwise(grid)):
        if kinks[i]:
            previous = None
        # 10 significant digits: steps equal up to round-off share one factorisation
        h = float(f"{t1 - t0:.10g}")
        source = h * drive(float(t0), float(t1)) * system.load
        if scheme == "euler" or previous is None:
            new = solver(1.0, h).solve(mass @ theta + source)
        else:
            w = float(f"{h / h_prev:.10g}")
            a0, a1, a2 = (1 + 2 * w) / (1 + w), -(1 + w), w * w / (1 + w)
            new = solver(a0, h).solve(mass @ (-a1 * theta - a2 * previous) + source)
        previous, theta, h_prev = theta, new, h
        yield theta
