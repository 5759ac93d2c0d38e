"""Choosing the smallest plant that meets a scene's tolerance.

Modes.  With the static correction, mode n > N is represented by its steady value, which is wrong
only while that mode is still settling after a switch: its error decays like e^{−μₙ τ}.  At the
heater plane every dropped mode has the same sign (its gain is Zₙ(z_h)² q ≥ 0), so the total is
bounded by

    E_T(N) ≤ tail(N) · max|Δu| · e^{−μ_{N+1} τ_min} / (1 − e^{−μ_{N+1} g_min}),

where tail(N) = θ_steady(z_h) − Σ_{n≤N} Zₙ(z_h) bₙ / μₙ is the exact steady contribution of the
dropped modes, τ_min the shortest time from a switch to the next output sample and g_min the
shortest constant-input segment.  Without the correction the bound is tail(N) · max u.

Quadrature.  The curvature with n Gauss points is compared with 32 points on snapshots of the
simulated profile; the smallest n within half the radius tolerance is kept (the other half is
left to the temperature error's effect on the curvature).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .curvature import CURVATURE_FLOOR, curvature_map, curvature_sensitivity
from .model import Plant
from .modes import ModalBasis, ThermalStack, modal_basis, steady_profile
from .response import modal_states
from .scene import Scene, schedule_segments

__all__ = ["FidelityChoice", "choose_fidelity", "modal_error_bound"]

MAX_MODES = 256
QUADRATURE_CANDIDATES = (1, 2, 3, 4, 6, 8, 12, 16)
_QUADRATURE_REFERENCE = 32
_CURVATURE_FLOOR = CURVATURE_FLOOR  # [1/m]: relative radius errors are measured where R ≤ 1 m


@dataclass(frozen=True)
class FidelityChoice:
    """The plant chosen for a scene and the reasons (``info``, merged into ``Result.info``)."""

    plant: Plant
    info: dict[str, Any] = field(default_factory=dict)


def _switch_timing(
    starts: NDArray[np.float64], levels: NDArray[np.float64], t: NDArray[np.float64]
) -> tuple[float, float, float]:
    """(largest input jump, shortest switch→sample delay [s], shortest segment [s])."""
    jumps = np.abs(np.diff(np.concatenate([[0.0], levels])))
    delays = []
    for s_k, jump in zip(starts, jumps, strict=True):
        if jump == 0.0:
            continue
        idx = np.searchsorted(t, s_k, side="right")
        if idx < t.size:
            delays.append(float(t[idx] - s_k))
    tau_min = min(delays) if delays else np.inf
    gap = float(np.min(np.diff(starts))) if starts.size > 1 else np.inf
    return float(jumps.max(initial=0.0)), tau_min, gap


def modal_error_bound(
    basis: ModalBasis,
    scene: Scene,
    times: ArrayLike,
    static_correction: bool = True,
) -> NDArray[np.float64]:
    """Bound on the heater-temperature error [K] of the N-mode model, for N = 1 … basis.n_modes.

    Parameters
    ----------
    basis : ModalBasis
        A basis with more modes than any candidate (its last mode is the largest N considered).
    scene : Scene
        Supplies the heater, the schedule and the horizon.
    times : array_like
        Output times [s].
    static_correction : bool
        Bound for the model with or without the static correction.

    Returns
    -------
    ndarray, shape (basis.n_modes,)
        Entry N−1 bounds the largest absolute T_heater error over the output samples for N modes.
    """
    t = np.asarray(times, dtype=float)
    if t.size > 1 and np.any(np.diff(t) < 0):
        t = np.sort(t)
    starts, levels = schedule_segments(scene.heater.schedule, max(float(t[-1]), 1e-300))
    q = scene.heater.flux
    z_h = scene.heater_z
    z_heater = basis.shapes([z_h])[0]
    kept = np.cumsum(q * z_heater**2 / basis.rates)
    exact = float(steady_profile(basis.stack, scene.heater.interface, [z_h])[0]) * q
    tail = np.maximum(exact - kept, 0.0)
    if not static_correction:
        return tail * float(levels.max(initial=0.0))
    jump, tau_min, gap = _switch_timing(starts, levels, t)
    next_rate = np.append(basis.rates[1:], basis.rates[-1])  # last: conservative μ_{N+1} ≈ μ_N
    with np.errstate(over="ignore", under="ignore"):
        decay = np.exp(-next_rate * tau_min)
        pile_up = 1.0 / -np.expm1(-next_rate * gap) if np.isfinite(gap) else np.ones_like(decay)
    return tail * jump * decay * pile_up


def _strain_sensitivity(plant: Plant) -> float:
    """Bound on |dκ/dT| for a uniform temperature error [1/(m K)] (largest shrink slope)."""
    return curvature_sensitivity(plant.curvature)


def choose_fidelity(
    scene: Scene,
    times: ArrayLike | None = None,
    *,
    n_modes: int | None = None,
    static_correction: bool | None = None,
    quadrature_points: int | None = None,
) -> FidelityChoice:
    """The smallest plant meeting ``scene.simulation.tolerance`` on the given output times.

    Parameters
    ----------
    scene : Scene
    times : array_like, optional
        Output times [s] (default the scene's grid).
    n_modes, static_correction, quadrature_points : optional
        Forced values; the others are chosen.

    Returns
    -------
    FidelityChoice
        The plant and ``info`` with keys ``n_modes``, ``static_correction``,
        ``quadrature_points``, ``fidelity`` (how each was chosen) and ``estimated_error``
        (``T_heater_K``, ``curvature_1_per_m``, ``radius_rel``).
    """
    t = scene.simulation.times if times is None else np.asarray(times, dtype=float)
    tol = scene.simulation.tolerance
    stack = ThermalStack.from_scene(scene)
    how: dict[str, str] = {}
    correction = True if static_correction is None else bool(static_correction)
    # grow the candidate pool only as far as needed: most scenes settle within a few modes
    for pool in (32, max(MAX_MODES, n_modes or 0)):
        if n_modes is not None and n_modes > pool:
            continue
        big = modal_basis(stack, pool)
        bounds = modal_error_bound(big, scene, t, correction)
        # the last entry uses μ_N for μ_{N+1}; only trust it in the final pool
        usable = bounds[:-1] if pool < MAX_MODES else bounds
        if n_modes is not None or np.any(usable <= 0.5 * tol.temperature):
            break
    if n_modes is None:
        ok = np.nonzero(bounds <= 0.5 * tol.temperature)[0]
        n = int(ok[0]) + 1 if ok.size else pool
        how["n_modes"] = (
            f"smallest N with error bound <= tolerance/2 ({tol.temperature:g} K / 2)"
            if ok.size
            else f"tolerance not reached within {pool} modes; using {pool}"
        )
    else:
        n = int(n_modes)
        how["n_modes"] = "forced"
    how["static_correction"] = "forced" if static_correction is not None else "default (on)"
    err_t = float(bounds[n - 1])

    if quadrature_points is None:
        q_points, q_err = _choose_quadrature(scene, big.truncate(n), correction, t, tol.radius)
        how["quadrature_points"] = (
            f"smallest Gauss count within {tol.radius / 2:g} (relative) of "
            f"{_QUADRATURE_REFERENCE} points on profile snapshots"
        )
    else:
        q_points, q_err = int(quadrature_points), float("nan")
        how["quadrature_points"] = "forced"
    plant = Plant.build(scene, n, correction, q_points, basis=big)
    kappa_err = err_t * _strain_sensitivity(plant)
    radius_rel = kappa_err / _CURVATURE_FLOOR + (0.0 if np.isnan(q_err) else q_err)
    info = {
        "n_modes": n,
        "static_correction": correction,
        "quadrature_points": q_points,
        "fidelity": how,
        "estimated_error": {
            "T_heater_K": err_t,
            "curvature_1_per_m": kappa_err,
            "radius_rel": radius_rel,
            "quadrature_rel": q_err,
        },
    }
    return FidelityChoice(plant, info)


def _choose_quadrature(
    scene: Scene,
    basis: ModalBasis,
    correction: bool,
    t: NDArray[np.float64],
    radius_tol: float,
) -> tuple[int, float]:
    """(Gauss points, their measured relative curvature deviation from 32 points)."""
    layers, ambient = scene.layers, scene.environment.ambient
    if not any(layer.is_active for layer in layers):
        return 1, 0.0
    snapshots = np.linspace(float(t.min()), float(t.max()), 25)
    starts, levels = schedule_segments(scene.heater.schedule, max(float(t.max()), 1e-300))
    stack = basis.stack
    q = scene.heater.flux
    gains = basis.shapes([scene.heater_z])[0] * q
    # the modal state and the input's left limit at the snapshots (what the static correction
    # uses, see plant.response) are shared by every candidate: each then costs small products
    states = modal_states(basis.rates, gains, starts, levels, snapshots)  # (25, n)
    left = np.searchsorted(starts, snapshots, side="left") - 1
    u_left = np.where(left >= 0, levels[np.maximum(left, 0)], 0.0)
    dc_gain = gains / basis.rates

    # the nodes of every candidate (and of the reference) in one evaluation of shapes and
    # steady profile; each candidate's curvature then only needs its slice of the temperatures
    counts = (_QUADRATURE_REFERENCE, *QUADRATURE_CANDIDATES)
    maps = [curvature_map(layers, ambient, points) for points in counts]
    edges = np.cumsum([0] + [cmap.z.size for cmap in maps])
    z_all = np.concatenate([cmap.z for cmap in maps])
    shapes = basis.shapes(z_all)
    steady = steady_profile(stack, scene.heater.interface, z_all) * q
    theta = states @ shapes.T
    if correction:
        theta += u_left[:, None] * (steady - shapes @ dc_gain)[None, :]
    temps = np.vstack([theta, steady[None, :]]) + ambient  # snapshots, then the steady state

    def kappa(i: int) -> NDArray[np.float64]:
        return maps[i](temps[:, edges[i] : edges[i + 1]])

    ref = kappa(0)
    scale = np.maximum(np.abs(ref), _CURVATURE_FLOOR)
    dev = 0.0
    for i, points in enumerate(QUADRATURE_CANDIDATES, start=1):
        dev = float(np.max(np.abs(kappa(i) - ref) / scale))
        if dev <= radius_tol / 2:
            return points, dev
    return QUADRATURE_CANDIDATES[-1], dev
