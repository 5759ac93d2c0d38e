"""Independent high-fidelity reference solver: method of lines on a graded finite-volume mesh.

The layered heat-conduction problem (docs/theory.md, "Thermal plant") is discretised in z by
vertex-centred finite volumes with a node on every layer boundary (so the heater plane is a
node), lumped heat capacity per node and a conductance k/Δz per edge.  Robin faces and the planar
heater enter the node balances exactly.  The resulting linear ODE system

    C dθ/dt = −K θ + f u(t),        θ = T − T_ambient,  θ(0) = 0,

(C diagonal, K symmetric tridiagonal) is integrated with an error-controlled implicit Runge–Kutta
method (Radau IIA, order 5) using the constant sparse analytic Jacobian −C⁻¹K, restarted at every
switching instant of the piecewise-constant heater input.  No eigen-decomposition is used anywhere,
so this is a genuinely different method from the modal model and can validate it.

Mesh rule (see :func:`reference_mesh`)
--------------------------------------
Right after a heater switch the stack near the heater responds like a semi-infinite solid: the
heater temperature steps by θ₁(t) = a √t with a = 2 q / (√π (e_below + e_above)), where e = k / √α
is the effusivity of the layer holding the diffusion front on each side at the earliest output
time t₁ after a switch, and the disturbance has penetrated ℓ(t) = √(α t).  A second-order scheme
then errs by about c θ₁(t) (Δz / ℓ(t))² at the heater, with Δz the cells within ℓ(t) of it;
c ≈ 0.1 was measured (uniform meshes, paper stack).  Requiring this to stay below ``tol / 10``
for every output at or after t₁ gives the local cell size Δz(x) ≤ B √(x + ℓ₁) at distance x from
the heater, with B² = (tol / 10) √α / (c a) and ℓ₁ = √(α t₁).  The quadratic mapping
x(ξ) = d (w ξ + (1 − w) ξ²), ξ ∈ [0, 1] uniform, produces exactly Δz ∝ √(x + ℓ₁) with
w = 2 r (√(1 + 1/r) − 1), r = ℓ₁ / d, and then needs N ≥ 2 √(d (1 − w)) / B cells.  Layers that
the front does not reach by t₁ (measured in diffusion time-roots Σ d / √α from the heater) are
uniform with Δz ≤ B √d.  Every layer has at least 4 cells, except quasi-static ones
(d² / α ≤ t₁ / 100, e.g. a metal film), which get at least 1.  The mapping is smooth and does
not change with N, so the scheme stays second-order accurate under refinement.

The ``tol`` of the rule is the scene's temperature tolerance, or the smaller temperature error
that keeps the curvature within the scene's *radius* tolerance at a curvature of 1 1/m (through
the steepest shrink slope, :func:`plant.curvature.temperature_budget`): near the shrink onset,
where the curvature is small, relative radius errors are far more sensitive to temperature than
the temperature tolerance alone suggests.  It is reported as ``info["temperature_budget_K"]``.

Measured on the paper's pulsed scene with the temperature tolerance alone (0.01 K): 7 + 4 cells
(50 ms output) or 11 + 4 cells (1 ms output), heater error 1.1e-3 K against an 8× finer mesh,
falling 4.0× per halving; the relative radius error was then 1.8e-3, above the 1e-3 radius
tolerance, which is why the radius part now enters the rule.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import solve_ivp

from .curvature import (
    curvature_from_resultants,
    eigenstrain,
    section_properties,
    temperature_budget,
)
from .drive import schedule_segments
from .ladder import check_one_d
from .reference_boundary import FaceConditions, initial_nodes, initial_profile
from .result import Result
from .scene import Layer, Scene, load_scene

__all__ = ["ReferenceMesh", "reference_mesh", "reference_simulate"]

#: Measured error constant of the semi-infinite error model (module docstring).
_ERROR_CONSTANT = 0.1
#: Fraction of the scene's temperature tolerance allotted to the spatial error.
_SPATIAL_SHARE = 0.1
#: Fraction of the scene's temperature tolerance used as the integrator's atol.
_TIME_SHARE = 0.01
#: Fewest cells in any layer.
_MIN_CELLS = 4
#: Most cells per layer that the initial-state rule asks for.
_MAX_INITIAL_CELLS = 1000
#: Largest system handed to the integrator as a dense Jacobian (sparse above).
_DENSE_MAX_NODES = 64
#: Output samples evaluated at once (bounds memory to about n_nodes × this × 8 bytes).
_CHUNK = 4096


@dataclass(frozen=True)
class ReferenceMesh:
    """Vertex-centred finite-volume mesh of the stack and its lumped matrices (per unit area).

    Attributes
    ----------
    z : ndarray
        Node heights, bottom face first [m]; every layer boundary is a node, and an interface
        with a contact resistance is two nodes at the same height (one per side).
    cell_layer : ndarray of int
        Layer index of each edge between consecutive nodes (``len(z) - 1`` edges); -1 for the
        zero-length link across a contact resistance.
    boundary_nodes : ndarray of int
        Node index of each layer boundary (``len(layers) + 1`` entries; at a contact resistance
        the node on the upper side, where the heater plane sits).
    heater_node : int
        Node at the heater plane.
    capacity : ndarray
        Lumped heat capacity of each node, C [J/(m² K)].
    conductance : ndarray
        Edge conductance [W/(m² K)]: k / Δz of each cell, 1 / R of a contact link.
    cells_per_layer : tuple of int
        Number of cells in each layer.
    grading : tuple of float
        Mapping parameter w of each layer (1 = uniform, smaller = finer at the heater side).
    t_first : float
        Earliest output time after a heater switch that the default cell counts were chosen for
        [s].
    """

    z: NDArray[np.float64]
    cell_layer: NDArray[np.int64]
    boundary_nodes: NDArray[np.int64]
    heater_node: int
    capacity: NDArray[np.float64]
    conductance: NDArray[np.float64]
    cells_per_layer: tuple[int, ...]
    grading: tuple[float, ...]
    t_first: float
    top_nodes: tuple[int, ...] = ()

    @property
    def layer_nodes(self) -> list[tuple[int, int]]:
        """(first, last) node index of each layer (the last on the lower side of a contact)."""
        tops = self.top_nodes or tuple(int(b) for b in self.boundary_nodes[1:])
        return [(int(self.boundary_nodes[j]), tops[j]) for j in range(len(tops))]

    @property
    def nodes(self) -> int:
        """Number of nodes."""
        return int(self.z.size)

    def stiffness(self, h_bottom: float, h_top: float) -> sp.csr_matrix:
        """Conductance matrix K [W/(m² K)] including the Robin faces (sparse, tridiagonal).

        Parameters
        ----------
        h_bottom, h_top : float
            Convection coefficients of the bottom and top faces [W/(m² K)].

        Returns
        -------
        scipy.sparse.csr_matrix
            K [W/(m² K)], one row per node.
        """
        g = self.conductance
        diag = np.zeros(self.nodes)
        diag[:-1] += g
        diag[1:] += g
        diag[0] += h_bottom if math.isfinite(h_bottom) else 0.0  # a held face is not a state
        diag[-1] += h_top if math.isfinite(h_top) else 0.0
        return sp.diags([-g, diag, -g], [-1, 0, 1], format="csr")


# ---------------------------------------------------------------------------------------------
# Mesh
# ---------------------------------------------------------------------------------------------


def _sides(scene: Scene) -> tuple[list[int], list[int]]:
    """Layer indices below and above the heater, each ordered outward from the heater."""
    i = scene.heater.interface
    return list(range(i - 1, -1, -1)), list(range(i, len(scene.layers)))


def _heater_step_coefficient(scene: Scene, t1: float) -> float:
    """A in θ₁(t) = a √t, the heater response at t ≈ t1 to a unit step of u [K/√s].

    On each side, the effusivity e = k / √α is that of the layer holding the diffusion front
    √(α t1) (found by accumulating the diffusion time-roots d / √α outward from the heater), so a
    thin layer next to the heater (e.g. a metal film) does not hide the layer that takes the heat.
    """
    effusivity = 0.0
    for side in _sides(scene):
        reach = 0.0
        for j in side:
            layer = scene.layers[j]
            reach += layer.thickness / math.sqrt(layer.diffusivity)
            if reach >= math.sqrt(t1) or j == side[-1]:
                effusivity += layer.conductivity / math.sqrt(layer.diffusivity)
                break
    return 2.0 * scene.heater.flux / (math.sqrt(math.pi) * effusivity)


def _first_output_gap(times: NDArray[np.float64], starts: NDArray[np.float64]) -> float:
    """Smallest positive delay between a switching instant and a later output time [s]."""
    horizon = float(times[-1]) if times.size else 0.0
    if horizon <= 0.0:
        return math.inf
    k = np.searchsorted(starts, times, side="right") - 1
    gaps = times - starts[np.maximum(k, 0)]
    gaps = gaps[gaps > 1e-9 * horizon]  # an output at a switch itself is not a transient
    return float(gaps.min()) if gaps.size else math.inf


def _budget(scene: Scene) -> float:
    """Temperature accuracy [K] the solver aims at.

    The scene's temperature tolerance, or less where the radius tolerance needs it
    (:func:`plant.curvature.temperature_budget`).
    """
    tol = scene.simulation.tolerance
    ambient = scene.environment.ambient
    return temperature_budget(scene.layers, ambient, tol.temperature, tol.radius)


def _layer_counts(scene: Scene, t_first: float, tolerance: float) -> tuple[list[int], list[float]]:
    """Default cells per layer and grading parameters w (module docstring).

    Parameters
    ----------
    scene : Scene
        The situation.
    t_first : float
        Earliest output delay after a heater switch [s] (``inf`` if none).
    tolerance : float
        Temperature tolerance [K].

    Returns
    -------
    counts : list of int
        Cells per layer.
    grading : list of float
        Mapping parameter w per layer (1 = uniform); independent of ``tolerance``.
    """
    target = _SPATIAL_SHARE * tolerance
    a = _heater_step_coefficient(scene, t_first)
    # below this delay the heater has moved by less than the target: nothing to resolve there
    t1 = max(t_first, (target / a) ** 2) if a > 0.0 else t_first
    # diffusion time-root distance from the heater to the near end of each layer [√s]
    near = [0.0] * len(scene.layers)
    for side in _sides(scene):
        reach = 0.0
        for j in side:
            near[j] = reach
            reach += scene.layers[j].thickness / math.sqrt(scene.layers[j].diffusivity)
    counts: list[int] = []
    grading: list[float] = []
    for j, layer in enumerate(scene.layers):
        d, sqrt_alpha = layer.thickness, math.sqrt(layer.diffusivity)
        w = 1.0
        if math.isfinite(t1) and near[j] < math.sqrt(t1):  # front at t1 lies beyond its near end
            r = sqrt_alpha * (math.sqrt(t1) - near[j]) / d
            w = min(1.0, 2.0 * r * (math.sqrt(1.0 + 1.0 / r) - 1.0))
        grading.append(w)
        # a layer that equilibrates internally far faster than any output resolves is quasi-static
        # (linear profile, represented exactly by one cell); extra cells there only add stiffness
        quasi_static = math.isfinite(t1) and (d / sqrt_alpha) ** 2 <= 0.01 * t1
        n_min = 1 if quasi_static else _MIN_CELLS
        if a <= 0.0:
            counts.append(n_min)
            continue
        b = math.sqrt(target * sqrt_alpha / (_ERROR_CONSTANT * a))
        # graded: Δz(x) = (d/N) sqrt(w² + 4 (1 − w) x / d) ≤ B sqrt(x + ℓ₁); uniform: d/N ≤ B √d
        need = 2.0 * math.sqrt(d * (1.0 - w)) / b if w < 1.0 else math.sqrt(d) / b
        counts.append(max(n_min, math.ceil(need - 1e-9)))
    return counts, grading


def _initial_step_counts(
    scene: Scene, t_first: float, tolerance: float, counts: list[int]
) -> list[int]:
    """Cells per layer that also resolve the relaxation of a given initial temperature.

    The initial state departs from the heater-off steady state by up to ΔT; like a heater
    switch it relaxes through a boundary layer of width ℓ₁ = √(α t₁) at the first output t₁,
    and the same error model c ΔT (Δz/ℓ₁)² ≤ tolerance/10 bounds the (uniform) cell size
    (at most :data:`_MAX_INITIAL_CELLS` per layer).
    """
    assert scene.initial is not None
    step = max(
        abs(t - face) for t in scene.initial.temperature for face in scene.environment.face_ambients
    )
    if step == 0.0:
        return counts
    ratio = math.sqrt(_SPATIAL_SHARE * tolerance / (_ERROR_CONSTANT * step))
    out = []
    for j, layer in enumerate(scene.layers):
        cell = math.sqrt(layer.diffusivity * t_first) * ratio
        need = min(_MAX_INITIAL_CELLS, math.ceil(layer.thickness / cell - 1e-9))
        out.append(max(counts[j], need))
    return out


def reference_mesh(
    scene: Scene,
    cells: int | Sequence[int] | None = None,
    times: ArrayLike | None = None,
) -> ReferenceMesh:
    """Build the graded finite-volume mesh of the reference solver.

    Parameters
    ----------
    scene : Scene
        The situation (stack, heater, tolerance, schedule).
    cells : int or sequence of int, optional
        Cells in every layer (int) or per layer (sequence).  Default: chosen from
        ``scene.simulation.tolerance.temperature`` [K] by the rule in the module docstring.  The
        grading shape does not depend on ``cells``, so refining keeps the mapping fixed.
    times : array_like, optional
        Output times [s] the mesh must serve (default ``scene.simulation.times``); the earliest
        output after a heater switch sets how fine the cells next to the heater must be.

    Returns
    -------
    ReferenceMesh
    """
    t_out = scene.simulation.times if times is None else np.asarray(times, dtype=float)
    horizon = float(t_out[-1]) if t_out.size and t_out[-1] > 0 else scene.simulation.duration
    starts, _ = schedule_segments(scene.heater.schedule, horizon)
    t_first = _first_output_gap(t_out, starts)
    auto_counts, grading = _layer_counts(scene, t_first, _budget(scene))
    positive = t_out[t_out > 0.0]
    if positive.size and scene.initial is not None and scene.initial.kind != "orbit":
        auto_counts = _initial_step_counts(
            scene, float(positive.min()), _budget(scene), auto_counts
        )
    n_layers = len(scene.layers)
    if cells is None:
        counts = auto_counts
    elif isinstance(cells, int | np.integer):
        counts = [int(cells)] * n_layers
    else:
        counts = [int(c) for c in cells]
        if len(counts) != n_layers:
            raise ValueError(f"cells has {len(counts)} entries for {n_layers} layers")
    for j, c in enumerate(counts):
        if c < 1:
            raise ValueError(f"cells for layer {j} ({scene.layers[j].name}) must be >= 1, got {c}")

    return _assemble(scene, counts, grading, t_first)


def _assemble(
    scene: Scene, counts: list[int], grading: list[float], t_first: float
) -> ReferenceMesh:
    """Nodes, lumped capacities and edge conductances of the mesh (contact links included)."""
    bounds = scene.boundaries
    i_heat = scene.heater.interface
    pieces: list[NDArray[np.float64]] = [np.zeros(1)]
    owner: list[NDArray[np.int64]] = []
    links: list[float] = []  # conductance of each edge; nan: a cell (k / dz below)
    firsts: list[int] = [0]
    tops: list[int] = []
    n_nodes = 1
    for j, layer in enumerate(scene.layers):
        xi = np.linspace(0.0, 1.0, counts[j] + 1)
        w = grading[j]
        frac = w * xi + (1.0 - w) * xi**2  # fine end at xi = 0
        if j < i_heat:  # layer below the heater: fine end at its top
            frac = 1.0 - frac[::-1]
        x = bounds[j] + layer.thickness * frac
        x[0], x[-1] = bounds[j], bounds[j + 1]
        below = scene.layers[j - 1].contact_resistance if j > 0 else 0.0
        if below > 0.0:  # the interface is two nodes: its own bottom node and a link
            pieces.append(x[:1])
            owner.append(np.full(1, -1, dtype=np.int64))
            links.append(1.0 / below)
            firsts[-1] = n_nodes
            n_nodes += 1
        pieces.append(x[1:])
        owner.append(np.full(counts[j], j, dtype=np.int64))
        links.extend([math.nan] * counts[j])
        n_nodes += counts[j]
        tops.append(n_nodes - 1)
        firsts.append(n_nodes - 1)
    z = np.concatenate(pieces)
    cell_layer = np.concatenate(owner)
    dz = np.diff(z)
    cells = cell_layer >= 0
    if np.any(dz[cells] <= 0.0):
        raise ValueError("mesh has non-positive cells (layer too thin for the cell count?)")
    safe = np.maximum(cell_layer, 0)
    k = np.array([scene.layers[j].conductivity for j in safe])
    rho_c = np.array([scene.layers[j].heat_capacity for j in safe])
    rho_c[~cells] = 0.0  # a contact resistance stores no heat
    capacity = np.zeros(z.size)
    capacity[:-1] += 0.5 * rho_c * dz
    capacity[1:] += 0.5 * rho_c * dz
    conductance = np.where(cells, k / np.where(cells, dz, 1.0), np.asarray(links))
    boundary_nodes = np.asarray(firsts, dtype=np.int64)
    contact = any(layer.contact_resistance > 0.0 for layer in scene.layers)
    return ReferenceMesh(
        z=z,
        cell_layer=cell_layer,
        boundary_nodes=boundary_nodes,
        heater_node=int(boundary_nodes[i_heat]),
        capacity=capacity,
        conductance=conductance,
        cells_per_layer=tuple(counts),
        grading=tuple(grading),
        t_first=t_first,
        top_nodes=tuple(tops) if contact else (),
    )


# ---------------------------------------------------------------------------------------------
# Curvature: exact integration of the piecewise-linear FV field through the eigenstrain law
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _LayerQuadrature:
    """Per active layer: nodal weights of the chord integrals and the eigenstrain kinks."""

    layer: Layer
    nodes: slice
    weight_n: NDArray[np.float64]  # E ∫ φ_j dz          [Pa m]
    weight_m: NDArray[np.float64]  # E ∫ φ_j z dz        [Pa m²]
    z_low: NDArray[np.float64]  # lower node of each cell [m]
    dz: NDArray[np.float64]  # cell sizes [m]
    kink_t: NDArray[np.float64]  # knot temperatures [°C]
    kink_c: NDArray[np.float64]  # E × slope change of ε⁰ at each knot [Pa/K]


def _quadrature(scene: Scene, mesh: ReferenceMesh) -> list[_LayerQuadrature]:
    out: list[_LayerQuadrature] = []
    for j, layer in enumerate(scene.layers):
        if not layer.is_active:
            continue
        lo, hi = mesh.layer_nodes[j]
        zn = mesh.z[lo : hi + 1]
        dz = np.diff(zn)
        za = zn[:-1]
        e = layer.modulus
        wn = np.zeros(zn.size)
        wn[:-1] += 0.5 * dz
        wn[1:] += 0.5 * dz
        wm = np.zeros(zn.size)
        wm[:-1] += dz * (0.5 * za + dz / 6.0)
        wm[1:] += dz * (0.5 * za + dz / 3.0)
        if layer.shrink_strain is not None and len(layer.shrink_strain.temperature) > 1:
            tk = np.asarray(layer.shrink_strain.temperature, dtype=float)
            sk = np.diff(np.asarray(layer.shrink_strain.strain, dtype=float)) / np.diff(tk)
            slope_change = np.diff(np.concatenate([[0.0], sk, [0.0]]))
            keep = slope_change != 0.0
            kink_t, kink_c = tk[keep], -e * slope_change[keep]  # ε⁰ = −shrink
        else:
            kink_t, kink_c = np.zeros(0), np.zeros(0)
        out.append(
            _LayerQuadrature(layer, slice(lo, hi + 1), e * wn, e * wm, za, dz, kink_t, kink_c)
        )
    return out


def _curvature(
    temperature_c: NDArray[np.float64],
    quad: list[_LayerQuadrature],
    ambient: float,
    section: Any,
) -> NDArray[np.float64]:
    """Curvature [1/m] from nodal temperatures [°C], shape (n_samples, n_nodes).

    T is linear on each cell and ε⁰(T) piecewise linear, so E ε⁰(T(z)) is piecewise linear in z.
    The chord of the nodal values is integrated exactly (weights ``weight_n``/``weight_m``); where
    a cell straddles a knot of the shrink curve, the exact triangle between chord and kinked
    integrand is added (area u_a u_b / (2 |u_a − u_b|), centroid at (1 + x₀)/3 of the cell).
    """
    n_samples = temperature_c.shape[0]
    n_force = np.zeros(n_samples)
    moment = np.zeros(n_samples)
    for q in quad:
        t_layer = temperature_c[:, q.nodes]
        strain = eigenstrain(q.layer, t_layer, ambient)
        n_force += strain @ q.weight_n
        moment += strain @ q.weight_m
        for tk, ck in zip(q.kink_t, q.kink_c, strict=True):
            u = t_layer - tk
            ua, ub = u[:, :-1], u[:, 1:]
            rows, cols = np.nonzero(ua * ub < 0.0)
            if rows.size == 0:
                continue
            a, b = ua[rows, cols], ub[rows, cols]
            area = a * b / (2.0 * np.abs(a - b))  # ≤ 0: convex kink lies below its chord
            x0 = a / (a - b)
            dz = q.dz[cols]
            dn = ck * dz * area
            dm = dn * (q.z_low[cols] + dz * (1.0 + x0) / 3.0)
            n_force += np.bincount(rows, weights=dn, minlength=n_samples)
            moment += np.bincount(rows, weights=dm, minlength=n_samples)
    if not quad:
        return np.zeros(n_samples)
    return curvature_from_resultants(n_force, moment, section)


# ---------------------------------------------------------------------------------------------
# Solver
# ---------------------------------------------------------------------------------------------


def _steady_rise(scene: Scene) -> float:
    """Steady heater temperature rise at u = 1 from series resistances [K] (scale for rtol).

    A held face (h = inf) adds no 1/h.
    """
    i = scene.heater.interface
    env = scene.environment
    # a layer's contact resistance (to the layer above) is on that layer's side of the heater,
    # since the heater plane belongs to the layer above its interface
    r_b = sum(ly.thickness / ly.conductivity + ly.contact_resistance for ly in scene.layers[:i])
    r_t = sum(ly.thickness / ly.conductivity + ly.contact_resistance for ly in scene.layers[i:])
    g_b = 1.0 / (r_b + 1.0 / env.h_bottom) if env.h_bottom > 0 else 0.0
    g_t = 1.0 / (r_t + 1.0 / env.h_top) if env.h_top > 0 else 0.0
    return scene.heater.flux / (g_b + g_t)


def reference_simulate(
    scene: Scene | str | dict[str, Any],
    *,
    cells: int | Sequence[int] | None = None,
    rtol: float | None = None,
    atol: float | None = None,
    times: ArrayLike | None = None,
    method: str = "Radau",
) -> Result:
    """Simulate a scene with the independent method-of-lines reference solver.

    Parameters
    ----------
    scene : Scene, str or dict
        The situation to simulate: anything :func:`~plant.scene.load_scene` accepts (a
        ``Scene``, a bundled scene name, a TOML path or a dict), as :func:`plant.simulate` does.
    cells : int or sequence of int, optional
        Cells per layer (one number for all layers, or one per layer).  Default: chosen from the
        scene's temperature tolerance [K] so the spatial error at the heater is about a tenth of
        it (see :func:`reference_mesh`).
    rtol : float, optional
        Relative tolerance of the time integrator [-].  Default: ``atol / θ_ss`` with θ_ss the
        steady heater rise at full power [K] (at least 1 K), capped to [1e-10, 1e-4].  A looser
        rtol lets the continuous extension err by up to tol/10 in the first step after a switch.
    atol : float, optional
        Absolute tolerance of the time integrator [K].  Default: tolerance / 100.
    times : array_like, optional
        Non-decreasing output times ≥ 0 [s].  Default: ``scene.simulation.times``.
    method : {"Radau", "BDF"}
        Implicit integrator of :func:`scipy.integrate.solve_ivp`.  Radau (order 5, stiffly
        accurate) is the default because it is faster at equal accuracy: on the paper's pulsed
        scenes with 1 ms output it reached a 2e-5 K maximum time error in 0.074 s (α_LCE as
        printed) and 0.093 s (α_LCE = 1.54e-6), where BDF needed rtol = 1e-7 and 0.104 s /
        0.128 s; at equal rtol BDF errs 10-20 times more.

    Returns
    -------
    Result
        ``t`` [s], ``T_heater`` [°C] (heater node), ``T_max`` [°C] (max over the nodes),
        ``curvature`` [1/m] and ``info`` with keys ``model``, ``method``, ``cells_per_layer``,
        ``grading``, ``nodes``, ``smallest_cell_m``, ``t_first``, ``rtol``, ``atol``,
        ``segments``, ``nfev``, ``njev``, ``nlu``, ``wall_time_s``, plus the nodal profile at
        the last output time: ``z_nodes`` [m] and ``T_final`` [°C] (lists, JSON-ready).

    Notes
    -----
    The input u(t) is piecewise constant (:func:`plant.schedule_segments`); the integrator
    is restarted at every switching instant with the previous segment's final state, so no step
    straddles a discontinuity.  Output values come from the integrator's continuous extension,
    evaluated in chunks to bound memory.
    """
    wall0 = _time.perf_counter()
    scene = load_scene(scene)
    check_one_d(scene, "plant.reference_simulate")
    if method not in ("Radau", "BDF"):
        raise ValueError(f"method must be 'Radau' or 'BDF', got {method!r}")
    t_out = scene.simulation.times if times is None else np.asarray(times, dtype=float)
    if t_out.ndim != 1 or t_out.size == 0:
        raise ValueError("times must be a non-empty 1-D array of output times [s]")
    if not np.all(np.isfinite(t_out)) or t_out[0] < 0.0 or np.any(np.diff(t_out) < 0.0):
        raise ValueError("times must be finite, >= 0 and non-decreasing")
    tol = _budget(scene)
    atol_v = float(_TIME_SHARE * tol if atol is None else atol)
    rtol_v = _default_rtol(scene, atol_v) if rtol is None else float(rtol)
    mesh = reference_mesh(scene, cells=cells, times=t_out)
    horizon = float(t_out[-1])
    if horizon > 0.0:
        starts, levels = schedule_segments(scene.heater.schedule, horizon)
    else:
        starts, levels = np.zeros(1), np.zeros(1)
    run = _MethodOfLines(scene, mesh, t_out)
    counts = run.integrate(starts, levels, horizon, method, rtol_v, atol_v)
    info: dict[str, Any] = {
        "model": "reference",
        "method": f"method of lines, vertex-centred FV, scipy solve_ivp {method}",
        "cells_per_layer": list(mesh.cells_per_layer),
        "grading": list(mesh.grading),
        "nodes": mesh.nodes,
        "smallest_cell_m": float(np.diff(mesh.z).min()),
        "t_first": mesh.t_first,
        "temperature_budget_K": tol,
        "rtol": rtol_v,
        "atol": atol_v,
        "segments": int(starts.size),
        **counts,
        "z_nodes": mesh.z.tolist(),
        "T_final": (run.full(run.y) + scene.environment.ambient).tolist(),
        "wall_time_s": _time.perf_counter() - wall0,
    }
    return Result(
        t=t_out.copy(), T_heater=run.t_heater, T_max=run.t_max, curvature=run.kappa, info=info
    )


def _default_rtol(scene: Scene, atol: float) -> float:
    """The integrator's default rtol [-]: atol over the steady rise, within [1e-7, 1e-4]."""
    scale = max(_steady_rise(scene), 1.0)
    # floored at 1e-7: tighter relative tolerances stall Radau's Newton iteration on meshes
    # with very small cells, for a time error of at most 1e-7 of the rise anyway
    return float(min(max(atol / scale, 1e-7), 1e-4))


class _MethodOfLines:
    """The reference ODE system of one scene on one mesh, integrated segment by segment.

    Parameters
    ----------
    scene : Scene
    mesh : ReferenceMesh
    t_out : ndarray
        Non-decreasing output times [s]; the outputs are stored in ``t_heater`` [°C],
        ``t_max`` [°C] and ``kappa`` [1/m], the final state θ [K] in ``y``.
    """

    def __init__(self, scene: Scene, mesh: ReferenceMesh, t_out: NDArray[np.float64]) -> None:
        env = scene.environment
        stiffness = mesh.stiffness(env.h_bottom, env.h_top)
        inv_c = 1.0 / mesh.capacity
        # θ = T − ambient.  A face with h = inf is held at its ambient: its node leaves the
        # state and enters the others' balances as a known temperature.
        self.boundary = FaceConditions(scene, mesh, stiffness)
        free = self.boundary.free
        if free.size < mesh.nodes:
            stiffness = stiffness[free][:, free]
            inv_c = inv_c[free]
        self.jac_csr = (-(sp.diags(inv_c) @ stiffness)).tocsr()
        # The Jacobian is built sparse and analytically.  The integrator gets the storage that
        # is faster for it: LAPACK dense LU beats SuperLU's per-call overhead up to about 64
        # nodes (paper pulsed scene, 1 ms output: 0.068 s against 0.074 s at 16 nodes), sparse
        # LU wins above (0.22 s against 0.35 s at 151 nodes).
        self.jac: Any = (
            self.jac_csr.toarray() if free.size <= _DENSE_MAX_NODES else self.jac_csr.tocsc()
        )
        heater = np.zeros(mesh.nodes)
        heater[mesh.heater_node] = scene.heater.flux
        self.forcing = heater[free] * inv_c
        self.held = self.boundary.load[free] * inv_c  # ambients and held faces, u-independent
        self.mesh, self.t_out = mesh, t_out
        self.quad = _quadrature(scene, mesh)
        self.section = section_properties(scene.layers)
        self.ambient = env.ambient
        n_out = t_out.size
        self.t_heater = np.empty(n_out)
        self.t_max = np.empty(n_out)
        self.kappa = np.empty(n_out)
        self.y = np.zeros(free.size)
        if np.any(self.held) or scene.initial is not None:
            self.y = initial_nodes(scene, mesh, self)
        # with a held face the t = 0 output is the stated profile, not the state whose face node
        # already sits at its ambient (the left limit the modal plant reports too)
        self.start_profile = initial_profile(scene, mesh) if free.size < mesh.nodes else None

    def full(self, state: NDArray[np.float64]) -> NDArray[np.float64]:
        """Every node's θ [K] from the free nodes' ``state`` (n_free, ...)."""
        if self.boundary.free.size == self.mesh.nodes:
            return state
        out = np.empty((self.mesh.nodes, *state.shape[1:]))
        out[self.boundary.free] = state
        for node, value in self.boundary.held_values.items():
            out[node] = value
        return out

    def emit(self, idx: NDArray[np.int64], theta: NDArray[np.float64]) -> None:
        """Store outputs for samples ``idx`` from θ [K] of shape (n_nodes, len(idx))."""
        ambient = self.ambient
        theta = self.full(theta)
        if self.start_profile is not None:
            at_start = self.t_out[idx] == 0.0
            if at_start.any():
                theta = theta.copy()
                theta[:, at_start] = self.start_profile[:, None]
        self.t_heater[idx] = theta[self.mesh.heater_node] + ambient
        self.t_max[idx] = theta.max(axis=0) + ambient
        self.kappa[idx] = _curvature(theta.T + ambient, self.quad, ambient, self.section)

    def integrate(
        self,
        starts: NDArray[np.float64],
        levels: NDArray[np.float64],
        horizon: float,
        method: str,
        rtol: float,
        atol: float,
    ) -> dict[str, int]:
        """Integrate every segment and store the outputs; returns ``nfev``, ``njev``, ``nlu``."""
        t_out = self.t_out
        n_state = self.y.size
        ends = np.append(starts[1:], horizon)
        # samples belong to the segment that contains them (the last one also owns its end)
        seg_of = np.clip(np.searchsorted(starts, t_out, side="right") - 1, 0, starts.size - 1)
        counts = {"nfev": 0, "njev": 0, "nlu": 0}
        for k, (t0, t1, u) in enumerate(zip(starts, ends, levels, strict=True)):
            idx_all = np.nonzero(seg_of == k)[0]
            drive = self.forcing * u + self.held
            if t1 <= t0 or not (np.any(drive) or np.any(self.y)):  # nothing happens here
                for lo in range(0, idx_all.size, _CHUNK):
                    idx = idx_all[lo : lo + _CHUNK]
                    self.emit(idx, np.repeat(self.y[:, None], idx.size, axis=1))
                continue

            def rhs(
                _t: float,
                state: NDArray[np.float64],
                drive: NDArray[np.float64] = drive,
                jac_csr: sp.csr_matrix = self.jac_csr,
            ) -> Any:
                return jac_csr @ state + drive

            sol = solve_ivp(
                rhs,
                (float(t0), float(t1)),
                self.y,
                method=method,
                jac=self.jac,
                rtol=rtol,
                atol=atol,
                dense_output=True,
            )
            if not sol.success:
                raise RuntimeError(f"reference integrator failed on [{t0}, {t1}] s: {sol.message}")
            for key in counts:
                counts[key] += int(getattr(sol, key))
            for lo in range(0, idx_all.size, _CHUNK):
                idx = idx_all[lo : lo + _CHUNK]
                self.emit(idx, np.atleast_2d(sol.sol(t_out[idx])).reshape(n_state, idx.size))
            self.y = sol.y[:, -1].copy()
        return counts
