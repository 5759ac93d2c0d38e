"""Face conditions and the initial state of the reference solver (:mod:`plant.reference`).

The reference solver works with θ = T − ``environment.ambient`` on its finite-volume nodes.
Here, independently of the modal plant:

- a face with a finite h exchanges heat with its *own* ambient: the node balance gets the
  constant load h (T_face − T_ambient);
- a face with h = inf is held at its ambient: its node is no state, and its known θ enters the
  neighbour's balance as the load g θ_face (g the edge conductance);
- the initial nodal state is the scene's ``[initial]``: absent, the heater-off steady state
  (K θ = load, solved sparse); a uniform temperature; per-layer temperatures (a node shared by
  two layers takes the heat-capacity-weighted mean of the two, which conserves the energy of the
  lumped cells); a profile (interpolated at the nodes); or ``orbit = true``, the periodic orbit
  of the nodal system over one schedule period, from matrix exponentials of the augmented
  system [[A, g], [0, 0]] (no modes anywhere).
"""

from __future__ import annotations

import math
from typing import Any, Protocol

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from .drive import schedule_segments
from .scene import Scene

__all__ = ["FaceConditions", "initial_nodes", "initial_profile"]


class _System(Protocol):
    """What :func:`initial_nodes` reads of the reference ODE system."""

    jac_csr: sp.csr_matrix
    forcing: NDArray[np.float64]
    held: NDArray[np.float64]
    boundary: FaceConditions


class FaceConditions:
    """Loads of the face ambients and the held (h = inf) faces on the nodes of a mesh.

    Parameters
    ----------
    scene : Scene
    mesh : ReferenceMesh
    stiffness : scipy.sparse matrix
        K of all nodes (finite face coefficients on the diagonal, held faces without).

    Attributes
    ----------
    free : ndarray of int
        Nodes that are states (all but the held faces).
    held_values : dict of int to float
        θ [K] of each held face node.
    load : ndarray
        Constant heat load on every node [W/m²] (zero on the held nodes).
    """

    def __init__(self, scene: Scene, mesh: Any, stiffness: sp.spmatrix) -> None:
        env = scene.environment
        bottom, top = env.face_ambients
        last = mesh.nodes - 1
        faces = ((0, env.h_bottom, bottom - env.ambient), (last, env.h_top, top - env.ambient))
        self.held_values: dict[int, float] = {}
        self.load = np.zeros(mesh.nodes)
        for node, h, theta in faces:
            if math.isinf(h):
                self.held_values[node] = theta
            elif h > 0.0 and theta != 0.0:
                self.load[node] += h * theta
        held = sorted(self.held_values)
        self.free = np.setdiff1d(np.arange(mesh.nodes), held)
        k = sp.csr_matrix(stiffness)
        for node in held:  # the held node's known θ, seen by its neighbours
            column = k[:, [node]].toarray()[:, 0]
            self.load -= column * self.held_values[node]
        self.load[held] = 0.0


def _layer_values(scene: Scene, mesh: Any) -> NDArray[np.float64]:
    """Nodal θ [K] of per-layer initial temperatures (capacity-weighted at shared nodes)."""
    assert scene.initial is not None
    temps = np.asarray(scene.initial.temperature, dtype=float) - scene.environment.ambient
    heat = np.zeros(mesh.nodes)
    cap = np.zeros(mesh.nodes)
    dz = np.diff(mesh.z)
    for e, j in enumerate(mesh.cell_layer):
        if j < 0:
            continue
        c = 0.5 * scene.layers[j].heat_capacity * dz[e]
        for node in (e, e + 1):
            heat[node] += c * temps[j]
            cap[node] += c
    values: NDArray[np.float64] = heat / cap
    return values


def _orbit(scene: Scene, system: _System) -> NDArray[np.float64]:
    """Free-node θ [K] at the start of the schedule's periodic orbit (matrix exponentials)."""
    a = system.jac_csr.toarray()
    n = a.shape[0]
    schedule = scene.heater.schedule
    if schedule.kind == "constant":
        solved: NDArray[np.float64] = np.linalg.solve(a, -(system.held + system.forcing))
        return solved
    if schedule.kind == "pulsed" and schedule.period is not None:
        period = float(schedule.period)
    else:
        assert schedule.period is not None
        period = float(schedule.period) * len(schedule.duty)
    starts, levels = schedule_segments(schedule, period)
    ends = np.append(starts[1:], period)
    phi: NDArray[np.float64] = np.eye(n)
    offset: NDArray[np.float64] = np.zeros(n)
    for t0, t1, u in zip(starts, ends, levels, strict=True):
        block = np.zeros((n + 1, n + 1))
        block[:n, :n] = a
        block[:n, n] = system.held + system.forcing * u
        step = np.asarray(la.expm(block * (t1 - t0)), dtype=np.float64)
        phi = step[:n, :n] @ phi
        offset = step[:n, :n] @ offset + step[:n, n]
    orbit = np.asarray(np.linalg.solve(np.eye(n) - phi, offset), dtype=np.float64)
    return orbit


def initial_nodes(scene: Scene, mesh: Any, system: _System) -> NDArray[np.float64]:
    """θ [K] of the free nodes at t = 0 (module docstring).

    Parameters
    ----------
    scene : Scene
        Its ``[initial]`` (None: the heater-off steady state; ``orbit``: the periodic orbit's
        start).
    mesh : ReferenceMesh
        The reference mesh (node heights [m]).
    system : _MethodOfLines
        The reference ODE system (its Jacobian, heater forcing, held loads and free nodes).

    Returns
    -------
    ndarray
        The rise over the ambient at each free node [K], shape ``(len(system.boundary.free),)``.
    """
    init = scene.initial
    free = system.boundary.free
    if init is None:
        return np.asarray(spla.spsolve(sp.csc_matrix(system.jac_csr), -system.held), dtype=float)
    if init.kind == "orbit":
        return _orbit(scene, system)
    values = initial_profile(scene, mesh)
    assert values is not None
    state: NDArray[np.float64] = values[free]
    return state


def initial_profile(scene: Scene, mesh: Any) -> NDArray[np.float64] | None:
    """θ [K] of every node at t = 0 as the scene's ``[initial]`` states it.

    Parameters
    ----------
    scene : Scene
        With a uniform, per-layer or profile ``[initial]`` table.
    mesh : ReferenceMesh
        The reference mesh (node heights ``z`` [m]).

    Returns
    -------
    ndarray or None
        One value per node, held-face nodes included (a held face jumps to its ambient at
        t = 0⁺, so the t = 0 output is the stated profile); None without ``[initial]`` or for
        ``orbit = true`` (the orbit's own state is already consistent with the faces).
    """
    init = scene.initial
    if init is None or init.kind == "orbit":
        return None
    if init.kind == "uniform":
        return np.full(mesh.nodes, init.temperature[0] - scene.environment.ambient)
    if init.kind == "layers":
        return _layer_values(scene, mesh)
    values = np.asarray(np.interp(mesh.z, init.z, init.temperature), dtype=float)
    return values - scene.environment.ambient
