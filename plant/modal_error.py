"""The modal truncation error: the heater-temperature bound, its per-node terms, switch memory.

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
θ_steady(z_h) − Σ_{n≤P} Zₙ(z_h) bₙ / μₙ.  :func:`plant.choose_fidelity` takes the smallest N with
E_T(N) ≤ tolerance / 2 (``info["estimated_error"]["T_heater_K"]``).  Summing each mode with its
own decay (rather than charging the whole tail at the slowest dropped rate) matters when outputs
follow switches closely (fast PWM, 1 ms output).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .drive import HeaterSegments, output_horizon, schedule_segments
from .modes import ModalBasis, ThermalStack, steady_profile
from .scene import Scene

__all__ = [
    "SwitchMemory",
    "modal_error_bound",
    "node_error_terms",
    "sorted_times",
    "switch_memory",
]

_EXPONENT_CAP = 600.0


def sorted_times(t: NDArray[np.float64]) -> NDArray[np.float64]:
    """``t`` in increasing order (output grids usually are: no copy then)."""
    return t if t.size < 2 or bool(np.all(t[1:] >= t[:-1])) else np.sort(t)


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
    *,
    segments: HeaterSegments | None = None,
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
    segments : HeaterSegments, optional
        The scene's heater segments over at least the last output time (computed when absent).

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
    horizon = output_horizon(t)
    if segments is None:
        starts, levels = schedule_segments(scene.heater.schedule, horizon)
    else:
        own = segments.until(horizon)
        starts, levels = own.starts, own.levels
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
    """Exponential e^{−x} with x clipped at 600 (e^{−600} ≈ 3e-261 stands for 0).

    Subnormal results, which are slow to compute, cannot occur.
    """
    return np.asarray(np.exp(-np.minimum(exponent, _EXPONENT_CAP)), dtype=float)


class SwitchMemory:
    """Switch memory just after each switch for a set of rates, for evaluation at any time.

    With ``signed`` the jumps keep their sign: Mₙ(t) = Σ_{sₖ<t} Δuₖ e^{−μₙ (t − sₖ)}, the exact
    factor of mode n in (1); otherwise Sₙ(t) = Σ |Δuₖ| e^{−μₙ (t − sₖ)} ≥ |Mₙ(t)|.

    Parameters
    ----------
    starts, levels : array_like, shape (S,)
        Piecewise-constant input: ``levels[k]`` from ``starts[k]`` [s] (u = 0 before 0).
    rates : array_like, shape (r,)
        Decay rates μ [1/s], ≥ 0.
    signed : bool
        Keep the sign of the jumps (Mₙ) instead of their magnitude (Sₙ).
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
    return SwitchMemory(starts, levels, rates).at(t)
