"""Choosing the smallest plant that meets a scene's tolerance, and bounding its error.

The error of the N-mode model.  With the static correction, mode n > N is represented by its
steady value, which is wrong only while that mode is still settling after a switch.  After the
switches sₖ < t with input jumps Δuₖ the error at height z is exactly

    e(z, t) = q Σ_{n>N} Zₙ(z) Zₙ(z_h) / μₙ · Σₖ Δuₖ e^{−μₙ (t − sₖ)},                    (1)

so with the *switch memory* Sₙ(t) = Σ_{sₖ<t} |Δuₖ| e^{−μₙ (t − sₖ)} of each dropped mode

    |e(z, t)| ≤ Σ_{N<n≤P} aₙ(z) Sₙ(t) + r_P(z) S_P(t),   aₙ(z) = q |Zₙ(z) Zₙ(z_h)| / μₙ,    (2)

where the P modes of the candidate pool are summed one by one and the rest are bounded by
Cauchy–Schwarz, r_P(z) = q √(R_P(z) R_P(z_h)) with R_P(z) = G(z, z) − Σ_{n≤P} Zₙ(z)² / μₙ ≥ 0:
G(z, z) = Σₙ Zₙ(z)² / μₙ is the steady rise at z per unit flux injected at z, in closed form the
two thermal resistances from z to the air (1/h + Σ d/k on each side) in parallel.  Each
Sₘ(t) ≤ S_P(t) for m > P since the rates increase.  Without the correction the dropped modes are
missing altogether and Sₙ(t) is replaced by max u.

Heater temperature.  At z = z_h, (2) with the samples' worst case
Sₙ ≤ max|Δu| e^{−μₙ τ_min} / (1 − e^{−μₙ g_min}) (τ_min the shortest time from a switch to the
next output sample, g_min the shortest constant-input segment) gives the bound E_T(N) for every
N at once (:func:`modal_error_bound`); there the remainder is the exact steady tail
θ_steady(z_h) − Σ_{n≤P} Zₙ(z_h) bₙ / μₙ.  N is the smallest count with E_T(N) ≤ tolerance / 2
(``info["estimated_error"]["T_heater_K"]``).  Summing each mode with its own decay (rather than
charging the whole tail at the slowest dropped rate) matters when outputs follow switches closely
(fast PWM, 1 ms output).

Radius.  The curvature depends on the temperatures at the Gauss nodes zᵢ inside the active
layers, not at the heater plane, and a node's error can exceed the heater's (the terms of (1)
change sign away from z_h).  At each output sample the node error is split as eᵢ = eᵢᴾ + ρᵢ:
eᵢᴾ, the pool's dropped modes N+1 … P, is evaluated exactly from (1) with the signed switch
memory Mₙ(t) = Σ_{sₖ<t} Δuₖ e^{−μₙ (t − sₖ)}, and |ρᵢ| ≤ r_P(zᵢ) S_P(t) as in (2); so
|eᵢ| ≤ Eᵢ(t) = |eᵢᴾ| + r_P(zᵢ) S_P(t).  The curvature is linear in the eigenstrain,
κ = Σᵢ c′ᵢ ε⁰(Tᵢ) with c′ᵢ = wᵢ (z_b − zᵢ) / D_c, and ε⁰ is piecewise linear, so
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
only the first few samples after each switch are evaluated (``radius_samples_evaluated``).  The
estimate this replaces, max E_T · max slope / (1 1/m), gave 0.015 on the printed pulsed scene at
1 ms output where its 4-mode model erred by 3.2e-5: it charged the largest heater error, right
after a switch, to the steepest part of the shrink curve at the smallest scored curvature, which
never happen together.

The mode count must meet the radius tolerance too: if the modal radius bound plus the quadrature
estimate exceeds it, a larger Gauss count (at most twice the first choice) is tried first, then
N grows until the sum fits (``info["fidelity"]["n_modes"]`` says which tolerance decided).

Quadrature.  The curvature with n Gauss points is compared with 64 points on the N-mode model's
profile at the output samples (all of them up to 1024, else a uniform subset plus samples right
after switches, refined at full resolution around the largest deviations), scored like the radius
error (relative, where |κ| ≥ 1 1/m).  The 64-point reference has an error of its own (Gauss
quadrature of a kinked integrand converges only like n⁻²); |κ₃₂ − κ₆₄|, about three times that
error, is added to every deviation.  The smallest n within half the radius tolerance is kept.
This part is measured, not bounded: a kink crossing the layer between evaluated samples could be
missed (the refinement makes that unlikely).

``info["estimated_error"]["radius_rel"]`` is the sum of the modal radius bound
(``radius_rel_modal``) and the quadrature estimate (``quadrature_rel``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .curvature import CURVATURE_FLOOR, CurvatureMap, curvature_map
from .model import Plant
from .modes import ModalBasis, ThermalStack, modal_basis, steady_profile
from .response import modal_outputs, modal_states
from .scene import Scene, schedule_segments

__all__ = [
    "FidelityChoice",
    "choose_fidelity",
    "modal_error_bound",
    "node_error_terms",
    "radius_error_bound",
    "switch_memory",
]

MAX_MODES = 256
#: Gauss counts the quadrature choice tries, in order.
QUADRATURE_CANDIDATES = (1, 2, 3, 4, 6, 8, 12, 16, 24, 32)
_QUADRATURE_REFERENCE = 64
_QUADRATURE_ALLOWANCE = 32  # |κ₃₂ − κ₆₄| is added for the reference's own error
_QUADRATURE_SAMPLES = 1024  # evaluated output samples (uniform part) before refinement
_QUADRATURE_PEAKS = 4  # refined neighbourhoods of the largest deviations
_CURVATURE_FLOOR = CURVATURE_FLOOR  # [1/m]: relative radius errors are measured where R ≤ 1 m
_RADIUS_MAX_SAMPLES = 1 << 16  # at most this many samples are evaluated exactly
_EXPONENT_CAP = 600.0

_Tables = list[tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64], float]]
# (curvature map, mode shapes at its nodes, static correction per unit u or None, steady rise)
_Nodes = tuple[CurvatureMap, NDArray[np.float64], NDArray[np.float64] | None, NDArray[np.float64]]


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
        The candidate pool (P modes); modes beyond it enter through the exact steady tail.
    scene : Scene
        Supplies the heater, the schedule and the horizon.
    times : array_like
        Output times [s].
    static_correction : bool
        Bound for the model with or without the static correction.

    Returns
    -------
    ndarray, shape (basis.n_modes,)
        Entry N−1 bounds the largest absolute T_heater error over the output samples for N modes:
        Σ_{N<n≤P} βₙ Fₙ + tail(P) F_P with βₙ = q Zₙ(z_h)² / μₙ and
        Fₙ = max|Δu| e^{−μₙ τ_min} / (1 − e^{−μₙ g_min}) (module docstring); without the
        correction tail(N) · max u.
    """
    t = np.asarray(times, dtype=float)
    if t.ndim != 1 or t.size == 0:
        raise ValueError("times must be a non-empty 1-D array of output times [s]")
    if t.size > 1 and np.any(np.diff(t) < 0):
        t = np.sort(t)
    starts, levels = schedule_segments(scene.heater.schedule, max(float(t[-1]), 1e-300))
    q = scene.heater.flux
    z_h = scene.heater_z
    z_heater = basis.shapes([z_h])[0]
    beta = q * z_heater**2 / basis.rates
    exact = float(steady_profile(basis.stack, scene.heater.interface, [z_h])[0]) * q
    tail = np.maximum(exact - np.cumsum(beta), 0.0)
    if not static_correction:
        return tail * float(levels.max(initial=0.0))
    jump, tau_min, gap = _switch_timing(starts, levels, t)
    with np.errstate(over="ignore", under="ignore"):
        decay = np.exp(-basis.rates * tau_min)
        pile_up = 1.0 / -np.expm1(-basis.rates * gap) if np.isfinite(gap) else np.ones_like(decay)
    factor = jump * decay * pile_up  # Fₙ ≥ Sₙ(t) at every sample
    after = np.cumsum((beta * factor)[::-1])[::-1]  # Σ over modes n ≥ index
    dropped = np.append(after[1:], 0.0)  # entry N−1: modes N+1 … P
    return np.asarray(dropped + tail[-1] * factor[-1], dtype=float)


# ---------------------------------------------------------------------------------------------
# Per-sample radius bound
# ---------------------------------------------------------------------------------------------


def _green_diagonal(stack: ThermalStack, z: NDArray[np.float64]) -> NDArray[np.float64]:
    """G(z, z) = Σₙ Zₙ(z)² / μₙ [K m²/W]: steady rise at z per unit flux injected at z.

    The heat leaves through the two resistances 1/h + ∫dz/k below and above z, in parallel.
    """
    edges = stack.boundaries
    cum = np.concatenate([[0.0], np.cumsum(stack.thickness / stack.conductivity)])
    layer = stack.layer_of(z)
    r_z = cum[layer] + (z - edges[layer]) / stack.conductivity[layer]
    g = np.zeros(z.shape)
    if stack.h_bottom > 0:
        g += 1.0 / (1.0 / stack.h_bottom + r_z)
    if stack.h_top > 0:
        g += 1.0 / (1.0 / stack.h_top + cum[-1] - r_z)
    return np.asarray(1.0 / g, dtype=float)


def node_error_terms(
    pool: ModalBasis, n_modes: int, z: ArrayLike, z_heater: float, flux: float
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Terms of the per-node error bound (2) of the N-mode model.

    Parameters
    ----------
    pool : ModalBasis
        P ≥ ``n_modes`` modes; modes N+1 … P are taken one by one, the rest bounded by
        Cauchy–Schwarz with the closed-form diagonal of the steady Green's function.
    n_modes : int
        N, the modes kept.
    z : array_like
        Heights [m] (e.g. the curvature quadrature nodes).
    z_heater : float
        Height of the heater plane [m].
    flux : float
        Heater flux at u = 1 [W/m²].

    Returns
    -------
    modes : ndarray of int, shape (r,)
        Pool index of each term's decay rate: N … P−1 (modes N+1 … P), then P−1 for the rest.
    terms : ndarray, shape (r, len(z))
        Signed q Zₙ(zᵢ) Zₙ(z_h) / μₙ for the pool's dropped modes, then r_P(zᵢ) =
        q √(R_P(zᵢ) R_P(z_h)) ≥ 0 [K per unit input jump]: the error at zᵢ is
        Σₙ termₙᵢ Mₙ(t) + (a part bounded by r_P(zᵢ) S_P(t)), Mₙ the signed switch memory.
    """
    if not 1 <= n_modes <= pool.n_modes:
        raise ValueError(f"n_modes must lie in 1..{pool.n_modes}, got {n_modes}")
    if not (np.isfinite(flux) and flux >= 0.0):
        raise ValueError(f"flux must be finite and >= 0 [W/m^2], got {flux!r}")
    zz = np.atleast_1d(np.asarray(z, dtype=float))
    pts = np.concatenate([[float(z_heater)], zz])
    shapes = pool.shapes(pts)  # (1 + p, P)
    inv_rate = 1.0 / pool.rates
    explicit = (shapes[1:, n_modes:] * shapes[0, n_modes:]).T * inv_rate[n_modes:, None]
    green = _green_diagonal(pool.stack, pts)
    kept = (shapes**2) @ inv_rate
    # the remainder is a difference of positive sums: allow for their rounding
    rounding = 8.0 * pool.n_modes * np.finfo(float).eps * green
    remainder = np.maximum(green - kept, 0.0) + rounding
    rest = np.sqrt(remainder[1:] * remainder[0])
    modes = np.append(np.arange(n_modes, pool.n_modes), pool.n_modes - 1)
    return modes.astype(np.int64), np.asarray(flux * np.vstack([explicit, rest]), dtype=float)


def _decay(exponent: NDArray[np.float64]) -> NDArray[np.float64]:
    """e^{−x} with x clipped at 600 (e^{−600} ≈ 3e-261 stands for 0): subnormal results, which
    are slow to compute, cannot occur."""
    return np.asarray(np.exp(-np.minimum(exponent, _EXPONENT_CAP)), dtype=float)


class _MemoryTable:
    """Switch memory just after each switch for a set of rates, for evaluation at any time.

    With ``signed`` the jumps keep their sign: Mₙ(t) = Σ_{sₖ<t} Δuₖ e^{−μₙ (t − sₖ)}, the exact
    factor of mode n in (1); otherwise Sₙ(t) = Σ |Δuₖ| e^{−μₙ (t − sₖ)} ≥ |Mₙ(t)|.
    """

    def __init__(
        self, starts: ArrayLike, levels: ArrayLike, rates: ArrayLike, signed: bool = False
    ) -> None:
        s = np.asarray(starts, dtype=float)
        u = np.asarray(levels, dtype=float)
        mu = np.atleast_1d(np.asarray(rates, dtype=float))
        if s.ndim != 1 or s.shape != u.shape or s.size == 0:
            raise ValueError("starts and levels must be equal-length 1-D arrays with >= 1 entry")
        if mu.ndim != 1 or not np.all(np.isfinite(mu)) or np.any(mu < 0.0):
            raise ValueError("rates must be a 1-D array of finite decay rates >= 0 [1/s]")
        self.starts, self.rates, self.signed = s, mu, signed
        jumps = np.diff(np.concatenate([[0.0], u]))
        self.jumps = jumps if signed else np.abs(jumps)
        before = np.zeros((s.size, mu.size))  # memory just before each switch
        carry = _decay(np.diff(s)[:, None] * mu[None, :])
        for k in range(1, s.size):
            before[k] = (before[k - 1] + self.jumps[k - 1]) * carry[k - 1]
        self.before = before
        self.table = before + self.jumps[:, None]  # just after, that switch included

    def at(self, t: ArrayLike, columns: ArrayLike | None = None) -> NDArray[np.float64]:
        """The memory [-] at times ``t``, shape (len(t), len(columns)) (default: every rate)."""
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        cols = np.arange(self.rates.size) if columns is None else np.asarray(columns, dtype=int)
        s = self.starts
        seg = np.clip(np.searchsorted(s, tt, side="right") - 1, 0, s.size - 1)
        elapsed = np.maximum(tt - s[seg], 0.0)
        out = self.table[:, cols][seg] * _decay(elapsed[:, None] * self.rates[cols][None, :])
        at_switch = elapsed <= 0.0  # a switch at exactly t does not count yet
        if np.any(at_switch):
            out[at_switch] = self.before[:, cols][seg[at_switch]]
        return np.asarray(out, dtype=float)


def switch_memory(
    starts: ArrayLike, levels: ArrayLike, t: ArrayLike, rates: ArrayLike
) -> NDArray[np.float64]:
    """S(t; μ) = Σ_{sₖ < t} |Δuₖ| e^{−μ (t − sₖ)} at each output time and rate [-].

    Parameters
    ----------
    starts, levels : array_like
        Piecewise-constant input: ``levels[k]`` from ``starts[k]`` [s] (u = 0 before 0).
    t : array_like, shape (m,)
        Output times [s], ≥ 0, any order.
    rates : array_like, shape (r,)
        Decay rates μ [1/s], ≥ 0.

    Returns
    -------
    ndarray, shape (m, r)
        A switch at exactly t does not count: the static correction uses the input's left
        limit there, so the model is not yet wrong.
    """
    return _MemoryTable(starts, levels, rates).at(t)


def _strain_tables(cmap: CurvatureMap) -> _Tables:
    """Per active layer: (its node indices, piece bounds [°C], signed slope of each piece of
    ε⁰(T) [1/K], thermal expansion [1/K]); the pieces include the clamped ends."""
    out = []
    for i, layer in enumerate(cmap.layers):
        nodes = np.flatnonzero(cmap.layer_of_node == i)
        if nodes.size == 0:
            continue
        alpha = float(layer.thermal_expansion)
        if layer.shrink_strain is not None and len(layer.shrink_strain.temperature) > 1:
            knots = np.asarray(layer.shrink_strain.temperature, dtype=float)
            shrink = np.diff(np.asarray(layer.shrink_strain.strain)) / np.diff(knots)
            bounds = np.concatenate([[-np.inf], knots, [np.inf]])
            slopes = np.concatenate([[alpha], alpha - shrink, [alpha]])  # ε⁰ = −shrink + α ΔT
        else:
            bounds, slopes = np.array([-np.inf, np.inf]), np.array([alpha])
        out.append((nodes, bounds, slopes, alpha))
    return out


def _slope_ranges(
    tables: _Tables, low: NDArray[np.float64], high: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(min, max) signed dε⁰/dT [1/K] over the pieces that [low, high] touches, per (sample,
    node): the secant slope of ε⁰ over any sub-interval lies between them."""
    s_lo = np.zeros(low.shape)
    s_hi = np.zeros(low.shape)
    for nodes, bounds, slopes, _ in tables:
        lo, hi = low[:, nodes], high[:, nodes]
        part_lo = np.full(lo.shape, np.inf)
        part_hi = np.full(lo.shape, -np.inf)
        for j, s_j in enumerate(slopes):
            touch = (bounds[j] <= hi) & (bounds[j + 1] >= lo)
            part_lo = np.where(touch, np.minimum(part_lo, s_j), part_lo)
            part_hi = np.where(touch, np.maximum(part_hi, s_j), part_hi)
        s_lo[:, nodes], s_hi[:, nodes] = part_lo, part_hi
    return s_lo, s_hi


def _steepest_slopes(tables: _Tables, n_nodes: int) -> NDArray[np.float64]:
    """Steepest |dε⁰/dT| of each node's layer over the whole curve [1/K]."""
    out = np.zeros(n_nodes)
    for nodes, _, slopes, _ in tables:
        out[nodes] = float(np.max(np.abs(slopes)))
    return out


def _groups(count: int) -> list[tuple[int, int]]:
    """Consecutive index ranges [1, 2, 4, 8, … long] covering ``range(count)``."""
    out, lo, size = [], 0, 1
    while lo < count:
        out.append((lo, min(count, lo + size)))
        lo, size = lo + size, 2 * size
    return out


def radius_error_bound(
    plant: Plant,
    pool: ModalBasis,
    starts: ArrayLike,
    levels: ArrayLike,
    times: ArrayLike,
    memory: _MemoryTable | None = None,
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
    memory : optional
        Switch memory table of ``pool.rates`` on these segments (built when absent).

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
    n = plant.n_modes
    if pool.n_modes < n:
        raise ValueError(f"pool has {pool.n_modes} modes, fewer than the plant's {n}")
    s = np.asarray(starts, dtype=float)
    u = np.asarray(levels, dtype=float)
    cmap = plant.curvature
    none = {"radius_rel": 0.0, "curvature_1_per_m": 0.0, "samples_evaluated": 0.0}
    if cmap.z.size == 0:
        return none
    scene = plant.scene
    modes, terms = node_error_terms(pool, n, cmap.z, scene.heater_z, scene.heater.flux)
    amp = np.abs(terms)  # (r, p): |e(zᵢ)| ≤ Σ_terms amp · S
    lever = cmap.weights * (cmap.section.neutral_axis - cmap.z) / cmap.section.bending  # c′ᵢ
    tables = _strain_tables(cmap)
    weight = amp @ (np.abs(lever) * _steepest_slopes(tables, cmap.z.size))  # per term [1/m]

    if plant.static_correction:
        table = memory if memory is not None else _MemoryTable(s, u, pool.rates)
        signed = _MemoryTable(s, u, pool.rates[modes[:-1]], signed=True)

        def mem(times_: NDArray[np.float64], cols: NDArray[np.int64]) -> NDArray[np.float64]:
            return table.at(times_, cols)

    else:
        # without the correction the dropped modes' states are only bounded: |xₙ| ≤ bₙ max u / μₙ
        u_max = float(np.max(np.abs(u), initial=0.0))

        def mem(times_: NDArray[np.float64], cols: NDArray[np.int64]) -> NDArray[np.float64]:
            return np.full((times_.size, cols.size), u_max)

    # cheap bound: each group of terms at its slowest rate, the steepest slope, R = 1 m
    groups = _groups(modes.size)
    group_modes = np.array([modes[a] for a, _ in groups], dtype=np.int64)
    group_weight = np.array([weight[a:b].sum() for a, b in groups])

    def cheap_kappa(times_: NDArray[np.float64]) -> NDArray[np.float64]:
        return mem(times_, group_modes) @ group_weight  # ≥ |Δκ|

    def cheap_rel(bound: NDArray[np.float64]) -> NDArray[np.float64]:
        with np.errstate(divide="ignore"):
            room = np.maximum(_CURVATURE_FLOOR - bound, 1e-300)
            return np.where(bound < _CURVATURE_FLOOR, bound / room, np.inf)

    first = 1 + plant.n_profile
    rows = plant.output_matrix[first:]
    feed = plant.feedthrough[first:] if plant.static_correction else None
    ambient = scene.environment.ambient
    c_abs = np.abs(lever)

    def local(t_b: NDArray[np.float64]) -> float:
        """Largest per-sample bound on Δκ / |κ| over the scored samples among ``t_b``."""
        temps = modal_outputs(plant.basis.rates, plant.input_gains, rows, s, u, t_b, feed)
        temps = temps + ambient
        kappa = np.abs(cmap(temps))
        tail = mem(t_b, modes[-1:]) * terms[-1][None, :]  # beyond the pool, bounded
        if plant.static_correction:
            e_pool = signed.at(t_b) @ terms[:-1]  # exact error of the pool's dropped modes [K]
            spread = np.abs(e_pool) + tail  # Eᵢ(t) [K]
        else:
            e_pool = np.zeros(temps.shape)
            spread = mem(t_b, modes) @ amp
        s_lo, s_hi = _slope_ranges(tables, temps - spread, temps + spread)
        # every node at its steepest admissible slope
        plain = np.sum(np.maximum(np.abs(s_lo), np.abs(s_hi)) * c_abs * spread, axis=1)
        # each node's mid slope times the exact pool error, the tail, and the slope deviations
        mid = 0.5 * (s_lo + s_hi)
        split = (
            np.abs(np.sum(lever * mid * e_pool, axis=1))
            + np.sum(np.abs(lever * mid) * tail, axis=1)
            + np.sum(c_abs * 0.5 * (s_hi - s_lo) * spread, axis=1)
        )
        d_kappa = np.minimum(plain, split) if plant.static_correction else plain
        scored = kappa + d_kappa >= _CURVATURE_FLOOR
        if not np.any(scored):
            return 0.0
        with np.errstate(divide="ignore", invalid="ignore"):
            rel = np.where(kappa[scored] > 0.0, d_kappa[scored] / kappa[scored], np.inf)
        return float(np.max(rel))

    # Along a constant-input segment (s_k, s_{k+1}] the cheap bound only decreases (a sum of
    # decaying exponentials), so a segment's unevaluated samples are bounded by its next one:
    # evaluate 1, 2, 4, … samples from the start of each segment whose bound still exceeds
    # the largest value found.
    ts = _sorted(t)
    lo = np.searchsorted(ts, s, side="right")
    hi = np.append(lo[1:], ts.size)
    live = lo < hi
    if not np.any(live):
        return none
    peak = float(cheap_kappa(ts[lo[live]]).max())
    if peak <= 0.0:
        return none
    count = np.zeros(s.size, dtype=np.int64)
    best, done, rest = 0.0, 0, 0.0
    while True:
        grow = np.flatnonzero(live)
        new = np.maximum(1, 2 * count[grow])
        stop = np.minimum(lo[grow] + new, hi[grow])
        picks = np.concatenate(
            [np.arange(a, b) for a, b in zip(lo[grow] + count[grow], stop, strict=True)]
        )
        count[grow] = stop - lo[grow]
        done += picks.size
        best = max(best, local(ts[picks]))
        nxt = lo + count
        live = nxt < hi
        if not np.any(live):
            rest = 0.0
            break
        bound = cheap_rel(cheap_kappa(ts[nxt[live]]))
        live[live] = bound > best
        rest = float(bound.max())
        if not np.any(live) or done >= _RADIUS_MAX_SAMPLES:
            break
    return {
        "radius_rel": max(best, rest),
        "curvature_1_per_m": peak,
        "samples_evaluated": float(done),
    }


# ---------------------------------------------------------------------------------------------
# The choice
# ---------------------------------------------------------------------------------------------


def choose_fidelity(
    scene: Scene,
    times: ArrayLike | None = None,
    *,
    n_modes: int | None = None,
    static_correction: bool | None = None,
    quadrature_points: int | None = None,
    basis: ModalBasis | None = None,
) -> FidelityChoice:
    """The smallest plant meeting ``scene.simulation.tolerance`` on the given output times.

    Parameters
    ----------
    scene : Scene
    times : array_like, optional
        Output times [s] (default the scene's grid).
    n_modes, static_correction, quadrature_points : optional
        Forced values; the others are chosen.
    basis : ModalBasis, optional
        A precomputed basis of this scene's stack (scene sweeps share one): its leading modes
        are used for every candidate pool it covers instead of solving the eigenproblem again.

    Returns
    -------
    FidelityChoice
        The plant and ``info`` with keys ``n_modes``, ``static_correction``,
        ``quadrature_points``, ``fidelity`` (how each was chosen) and ``estimated_error``:
        ``T_heater_K`` [K], ``curvature_1_per_m`` [1/m], ``radius_rel`` [-] and its parts
        ``radius_rel_modal`` and ``quadrature_rel`` (NaN when the quadrature is forced), and
        ``radius_samples_evaluated``.

    Raises
    ------
    ValueError
        If ``n_modes`` or ``quadrature_points`` is forced below 1, the times are empty, or
        ``basis`` belongs to another stack.
    """
    t = scene.simulation.times if times is None else np.asarray(times, dtype=float)
    if t.ndim != 1 or t.size == 0:
        raise ValueError("times must be a non-empty 1-D array of output times [s]")
    if n_modes is not None and int(n_modes) < 1:
        raise ValueError(f"n_modes must be >= 1, got {n_modes!r}")
    if quadrature_points is not None and int(quadrature_points) < 1:
        raise ValueError(f"quadrature_points must be >= 1, got {quadrature_points!r}")
    tol = scene.simulation.tolerance
    stack = ThermalStack.from_scene(scene)
    if basis is not None and not _same_stack(basis.stack, stack):
        raise ValueError("basis: it was computed for another stack than the scene's")

    def pool_basis(size: int) -> ModalBasis:
        if basis is not None and basis.n_modes >= size:
            return basis.truncate(size)
        return modal_basis(stack, size)

    how: dict[str, str] = {}
    correction = True if static_correction is None else bool(static_correction)
    # grow the candidate pool only as far as needed: most scenes settle within a few modes
    for pool in (32, max(MAX_MODES, n_modes or 0)):
        if n_modes is not None and n_modes > pool:
            continue
        big = pool_basis(pool)
        bounds = modal_error_bound(big, scene, t, correction)
        # the bound is loose near the pool's end (the rest is charged at μ_P): use the larger
        # pool unless the first half of this one suffices
        usable = bounds[: pool // 2] if pool < MAX_MODES else bounds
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
    starts, levels = schedule_segments(scene.heater.schedule, max(float(t.max()), 1e-300))

    check: _QuadratureCheck | None = None
    if quadrature_points is None:
        check = _QuadratureCheck(scene, big, correction, t, n)
        q_points, q_err = check.smallest(tol.radius / 2)
        how["quadrature_points"] = (
            f"smallest Gauss count within {tol.radius / 2:g} (relative, where R <= 1 m) of "
            f"{_QUADRATURE_REFERENCE} points on the output samples"
        )
    else:
        q_points, q_err = int(quadrature_points), float("nan")
        how["quadrature_points"] = "forced"

    tables: dict[int, _MemoryTable] = {}

    def radius_of(modes: int, points: int) -> tuple[Plant, dict[str, float]]:
        built = Plant.build(scene, modes, correction, points, basis=big)
        if big.n_modes not in tables:
            tables[big.n_modes] = _MemoryTable(starts, levels, big.rates)
        memory = tables[big.n_modes]
        return built, radius_error_bound(built, big, starts, levels, t, memory)

    def q_share() -> float:
        return 0.0 if np.isnan(q_err) else q_err

    plant, radius = radius_of(n, q_points)
    if radius["radius_rel"] + q_share() > tol.radius and check is not None:
        # a finer quadrature (at most twice the points) may leave the modes enough room
        better = check.smallest(tol.radius - radius["radius_rel"], most=2 * q_points)
        if better[0] != q_points and better[1] <= tol.radius - radius["radius_rel"]:
            q_points, q_err = better
            how["quadrature_points"] += f"; raised to {q_points} for the radius tolerance"
            plant, radius = radius_of(n, q_points)
    short = radius["radius_rel"] + q_share() > tol.radius and n_modes is None
    if short and q_share() >= tol.radius:  # more modes cannot help
        how["n_modes"] += "; the quadrature estimate alone exceeds the radius tolerance"
    elif short:
        n_temperature = n
        if big.n_modes < MAX_MODES:
            big = pool_basis(MAX_MODES)
        budget = tol.radius - q_share()
        n, plant, radius = _smallest_modes(n, big.n_modes, budget, radius_of, q_points)
        met = radius["radius_rel"] <= budget
        how["n_modes"] = (
            f"{n_temperature} modes meet the temperature tolerance; smallest N with the radius "
            f"bound <= {tol.radius:g} minus the quadrature estimate"
            if met
            else f"radius tolerance not reached within {big.n_modes} modes; using {n}"
        )
        if check is not None:  # measured again on the final model's profile
            q_err = _QuadratureCheck(scene, big, correction, t, n).deviation(q_points)
    if big.n_modes != bounds.size:
        bounds = modal_error_bound(big, scene, t, correction)
    err_t = float(bounds[n - 1])
    info = {
        "n_modes": n,
        "static_correction": correction,
        "quadrature_points": q_points,
        "fidelity": how,
        "estimated_error": {
            "T_heater_K": err_t,
            "curvature_1_per_m": radius["curvature_1_per_m"],
            "radius_rel": radius["radius_rel"] + q_share(),
            "radius_rel_modal": radius["radius_rel"],
            "quadrature_rel": q_err,
            "radius_samples_evaluated": int(radius["samples_evaluated"]),
        },
    }
    return FidelityChoice(plant, info)


def _sorted(t: NDArray[np.float64]) -> NDArray[np.float64]:
    """``t`` in increasing order (output grids usually are: no copy then)."""
    return t if t.size < 2 or bool(np.all(t[1:] >= t[:-1])) else np.sort(t)


def _same_stack(a: ThermalStack, b: ThermalStack) -> bool:
    """Whether two stacks pose the same eigenproblem."""
    return (
        a.h_bottom == b.h_bottom
        and a.h_top == b.h_top
        and all(
            np.array_equal(getattr(a, name), getattr(b, name))
            for name in ("thickness", "conductivity", "diffusivity")
        )
    )


def _smallest_modes(
    low: int,
    high: int,
    budget: float,
    radius_of: Callable[[int, int], tuple[Plant, dict[str, float]]],
    points: int,
) -> tuple[int, Plant, dict[str, float]]:
    """Smallest N in (low, high] whose modal radius bound is within ``budget`` (else ``high``).

    Exponential search from ``low``, then bisection (the bound decreases with N).
    """
    step, lo = 1, low
    while True:
        hi = min(high, lo + step)
        plant, radius = radius_of(hi, points)
        if radius["radius_rel"] <= budget or hi == high:
            break
        lo, step = hi, 2 * step
    best = (hi, plant, radius)
    if radius["radius_rel"] > budget:  # not even the whole pool meets it
        return best
    while hi - lo > 1:
        mid = (lo + hi) // 2
        plant, radius = radius_of(mid, points)
        if radius["radius_rel"] <= budget:
            hi, best = mid, (mid, plant, radius)
        else:
            lo = mid
    return best


# ---------------------------------------------------------------------------------------------
# Quadrature
# ---------------------------------------------------------------------------------------------


def _quadrature_samples(t: NDArray[np.float64], starts: NDArray[np.float64]) -> NDArray[np.int64]:
    """Indices (into the time-sorted samples) the quadrature is first checked on.

    All samples up to ``_QUADRATURE_SAMPLES``; otherwise a uniform subset of that size plus
    samples at geometrically growing offsets (0, 1, 3, 7, … samples) after each switch, at most
    as many again.
    """
    if t.size <= _QUADRATURE_SAMPLES:
        return np.arange(t.size, dtype=np.int64)
    uniform = np.linspace(0, t.size - 1, _QUADRATURE_SAMPLES).round().astype(np.int64)
    first = np.searchsorted(t, starts[1:], side="right")
    offsets = 2 ** np.arange(int(np.log2(t.size)) + 1) - 1
    near = (first[:, None] + offsets[None, :]).ravel()
    near = np.unique(near[near < t.size])
    if near.size > _QUADRATURE_SAMPLES:
        near = near[np.linspace(0, near.size - 1, _QUADRATURE_SAMPLES).round().astype(np.int64)]
    return np.asarray(np.union1d(uniform, near), dtype=np.int64)


class _Samples:
    """Curvatures of the Gauss counts on one set of samples of the N-mode profile, on demand.

    The modal states and the input's left limit (the static correction uses u(t⁻), see
    :mod:`plant.response`) are shared; each count then costs one small product.
    """

    def __init__(self, owner: _QuadratureCheck, times: NDArray[np.float64], steady: bool) -> None:
        self.owner = owner
        basis = owner.basis
        self.states = modal_states(basis.rates, owner.gains, owner.starts, owner.levels, times)
        left = np.searchsorted(owner.starts, times, side="left") - 1
        self.u_left = np.where(left >= 0, owner.levels[np.maximum(left, 0)], 0.0)
        self.steady = steady
        self.cache: dict[int, NDArray[np.float64]] = {}
        ref = self.kappa(_QUADRATURE_REFERENCE)
        self.scored = np.abs(ref) >= _CURVATURE_FLOOR
        self.scale = np.where(self.scored, np.abs(ref), 1.0)
        self.allowance = np.abs(self.kappa(_QUADRATURE_ALLOWANCE) - ref)

    def kappa(self, points: int) -> NDArray[np.float64]:
        """Curvature [1/m] with ``points`` Gauss points at the samples (then the steady state)."""
        if points not in self.cache:
            cmap, shapes, feed, steady = self.owner.nodes(points)
            theta = self.states @ shapes.T
            if feed is not None:
                theta += self.u_left[:, None] * feed[None, :]
            if self.steady:
                theta = np.vstack([theta, steady[None, :]])
            self.cache[points] = cmap(theta + self.owner.scene.environment.ambient)
        return self.cache[points]

    def deviation(self, points: int) -> NDArray[np.float64]:
        """Estimated relative curvature error of ``points`` at each scored sample (else 0)."""
        ref = self.kappa(_QUADRATURE_REFERENCE)
        dev = (np.abs(self.kappa(points) - ref) + self.allowance) / self.scale
        return np.asarray(np.where(self.scored, dev, 0.0), dtype=float)


class _QuadratureCheck:
    """Measured quadrature error of each Gauss count on the N-mode model (module docstring)."""

    def __init__(
        self,
        scene: Scene,
        pool: ModalBasis,
        correction: bool,
        t: NDArray[np.float64],
        n_modes: int,
    ) -> None:
        basis = pool.truncate(n_modes)
        self.scene = scene
        self.basis = basis
        self.correction = correction
        self.active = any(layer.is_active for layer in scene.layers)
        self.starts, self.levels = schedule_segments(
            scene.heater.schedule, max(float(t.max()), 1e-300)
        )
        self.gains = basis.shapes([scene.heater_z])[0] * scene.heater.flux
        self.dc_gain = self.gains / basis.rates
        self.sorted_t = _sorted(t)
        self._nodes: dict[int, _Nodes] = {}
        self._devs: dict[int, float] = {}
        self._coarse: _Samples | None = None
        self._picked = np.zeros(0, dtype=np.int64)

    def nodes(self, points: int) -> _Nodes:
        """(curvature map, mode shapes at its nodes, static correction per unit u or None,
        steady rise per unit u [K]) for ``points`` Gauss points (cached)."""
        if points not in self._nodes:
            scene = self.scene
            cmap = curvature_map(scene.layers, scene.environment.ambient, points)
            shapes = self.basis.shapes(cmap.z)
            steady = steady_profile(self.basis.stack, scene.heater.interface, cmap.z)
            steady *= scene.heater.flux
            feed = steady - shapes @ self.dc_gain if self.correction else None
            self._nodes[points] = (cmap, shapes, feed, steady)
        return self._nodes[points]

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
            self._picked = _quadrature_samples(ts, self.starts)
            self._coarse = _Samples(self, ts[self._picked], steady=True)
        devs = self._coarse.deviation(points)
        dev = float(devs.max(initial=0.0))
        if dev > budget:
            return dev
        if self._picked.size < ts.size and dev > 0.0:
            windows = _peak_windows(devs[: self._picked.size], self._picked, ts.size)
            if windows.size:
                fine = _Samples(self, ts[windows], steady=False)
                dev = max(dev, float(fine.deviation(points).max(initial=0.0)))
        self._devs[points] = dev
        return dev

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
        tried: list[tuple[float, int]] = []
        for points in QUADRATURE_CANDIDATES:
            if most is not None and points > most:
                break
            dev = self.deviation(points, budget)
            if dev <= budget:
                return points, dev
            tried.append((dev, points))
        dev, points = min(tried, key=lambda item: (item[0], item[1]))
        return points, dev


def _peak_windows(
    devs: NDArray[np.float64], picked: NDArray[np.int64], n_samples: int
) -> NDArray[np.int64]:
    """Sorted-sample indices between the neighbours of the largest coarse deviations."""
    ranked = np.argsort(-devs, kind="stable")
    chosen: list[int] = []
    for i in ranked[: 8 * _QUADRATURE_PEAKS]:
        if devs[i] <= 0.0 or len(chosen) == _QUADRATURE_PEAKS:
            break
        if all(abs(int(i) - j) > 1 for j in chosen):
            chosen.append(int(i))
    parts = []
    for i in chosen:
        lo = int(picked[i - 1]) if i > 0 else 0
        hi = int(picked[i + 1]) if i + 1 < picked.size else n_samples - 1
        parts.append(np.arange(lo, hi + 1))
    if not parts:
        return np.zeros(0, dtype=np.int64)
    return np.unique(np.concatenate(parts)).astype(np.int64)
