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

import itertools

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .drive import HeaterSegments, output_horizon, schedule_segments
from .initial_state import initial_rise, schedule_period
from .modes import ModalBasis, ThermalStack, modal_rates, steady_profile
from .scene import Scene

__all__ = [
    "InitialError",
    "SwitchMemory",
    "heater_data",
    "initial_heater_bound",
    "modal_error_bound",
    "node_error_terms",
    "sorted_modal_error_bound",
    "sorted_times",
    "switch_memory",
]

_EXPONENT_CAP = 600.0


def sorted_times(t: NDArray[np.float64]) -> NDArray[np.float64]:
    """``t`` in increasing order (output grids usually are: no copy then).

    Parameters
    ----------
    t : ndarray
        Times [s].

    Returns
    -------
    ndarray
        ``t`` itself when already non-decreasing, else a sorted copy [s].
    """
    return t if t.size < 2 or bool(np.all(t[1:] >= t[:-1])) else np.sort(t)


def _switch_timing(
    starts: NDArray[np.float64],
    levels: NDArray[np.float64],
    t: NDArray[np.float64],
    before: float = 0.0,
) -> tuple[float, float, float]:
    """(largest input jump, shortest switch→sample delay [s], shortest segment [s]).

    ``before`` is u(0⁻) (the orbit's last level on an orbit, else 0).
    """
    jumps = np.abs(np.diff(np.concatenate([[before], levels])))
    switches = starts[jumps != 0.0]
    idx = np.searchsorted(t, switches, side="right")  # the first sample after each switch
    after = idx < t.size
    delays = t[idx[after]] - switches[after]
    tau_min = float(delays.min()) if delays.size else np.inf
    gap = float(np.min(np.diff(starts))) if starts.size > 1 else np.inf
    return float(jumps.max(initial=0.0)), tau_min, gap


def modal_error_bound(
    basis: ModalBasis,
    scene: Scene,
    times: ArrayLike,
    static_correction: bool = True,
    *,
    segments: HeaterSegments | None = None,
    input_before: float = 0.0,
    heater: tuple[NDArray[np.float64], float] | None = None,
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
    input_before : float
        u(0⁻): the input before t = 0 (the schedule's last level when the scene starts on its
        orbit; the initial state's own error is :func:`initial_heater_bound`).
    heater : tuple, optional
        (Zₙ(z_h) of the basis's modes, the exact steady rise at z_h per unit flux [K m²/W]) when
        the caller has them (:meth:`plant.fidelity_cache.ThermalProblem.heater_data`).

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
    t = sorted_times(t)
    horizon = output_horizon(t)
    if segments is None:
        starts, levels = schedule_segments(scene.heater.schedule, horizon)
    else:
        own = segments.until(horizon)
        starts, levels = own.starts, own.levels
    return sorted_modal_error_bound(
        basis, scene, t, static_correction, starts, levels, input_before, heater
    )


def sorted_modal_error_bound(
    basis: ModalBasis,
    scene: Scene,
    sorted_t: NDArray[np.float64],
    static_correction: bool,
    starts: NDArray[np.float64],
    levels: NDArray[np.float64],
    input_before: float = 0.0,
    heater: tuple[NDArray[np.float64], float] | None = None,
) -> NDArray[np.float64]:
    """:func:`modal_error_bound` on checked inputs (for the fidelity choice, which has them).

    Parameters
    ----------
    basis : ModalBasis
        The candidate pool.
    scene : Scene
        Supplies the heater.
    sorted_t : ndarray
        Output times [s], non-empty and non-decreasing.
    static_correction : bool
        Bound for the model with or without the static correction.
    starts, levels : ndarray
        The heater segments up to the last output time ([s], [-]).
    input_before : float
        u(0⁻).
    heater : tuple, optional
        As in :func:`modal_error_bound`.

    Returns
    -------
    ndarray, shape (basis.n_modes,)
        As :func:`modal_error_bound`.
    """
    t = sorted_t
    q = scene.heater.flux
    if heater is None:
        heater = heater_data(basis, scene)
    z_heater, rise = heater
    beta = q * z_heater**2 / basis.rates
    exact = rise * q
    tail = np.maximum(exact - np.cumsum(beta), 0.0)
    if not static_correction:
        return tail * float(levels.max(initial=0.0))
    jump, tau_min, gap = _switch_timing(starts, levels, t, input_before)
    with np.errstate(over="ignore", under="ignore"):
        decay = np.exp(-basis.rates * tau_min)
        pile_up = 1.0 / -np.expm1(-basis.rates * gap) if np.isfinite(gap) else np.ones_like(decay)
    factor = jump * decay * pile_up  # Fₙ ≥ Sₙ(t) at every sample
    after = np.cumsum((beta * factor)[::-1])[::-1]  # Σ over modes n ≥ index
    dropped = np.append(after[1:], 0.0)  # entry N−1: modes N+1 … P
    return np.asarray(dropped + tail[-1] * factor[-1], dtype=float)


def heater_data(basis: ModalBasis, scene: Scene) -> tuple[NDArray[np.float64], float]:
    """The modes and the exact steady rise at the heater plane, for :func:`modal_error_bound`.

    Parameters
    ----------
    basis : ModalBasis
        The modes.
    scene : Scene
        The heater (its plane and interface).

    Returns
    -------
    shapes : ndarray, shape (basis.n_modes,)
        Zₙ(z_h).
    rise : float
        The exact steady rise at z_h per unit heater flux [K m²/W].
    """
    z_h = scene.heater_z
    rise = float(steady_profile(basis.stack, scene.heater.interface, [z_h])[0])
    return np.asarray(basis.shapes([z_h])[0], dtype=float), rise


def _green_diagonal(stack: ThermalStack, z: NDArray[np.float64]) -> NDArray[np.float64]:
    """G(z, z) = Σₙ Zₙ(z)² / μₙ [K m²/W]: steady rise at z per unit flux injected at z.

    The heat leaves through the two resistances 1/h + ∫dz/k (+ the contact resistances) below
    and above z, in parallel; a contact at a layer's bottom boundary lies below it.
    """
    edges = stack.boundaries
    cum = np.concatenate([[0.0], np.cumsum(stack.thickness / stack.conductivity)])
    cum[1:-1] += np.cumsum(stack.contact)  # the resistance up to each layer's bottom
    cum[-1] += float(np.sum(stack.contact))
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
    before : float
        u(0⁻), the level before the first segment (default 0; the orbit's last level when a
        scene starts on its orbit).
    """

    def __init__(
        self,
        starts: ArrayLike,
        levels: ArrayLike,
        rates: ArrayLike,
        signed: bool = False,
        before: float = 0.0,
    ) -> None:
        u_before = float(before)
        s = np.asarray(starts, dtype=float)
        u = np.asarray(levels, dtype=float)
        mu = np.atleast_1d(np.asarray(rates, dtype=float))
        if s.ndim != 1 or s.shape != u.shape or s.size == 0:
            raise ValueError("starts and levels must be equal-length 1-D arrays with >= 1 entry")
        if mu.ndim != 1 or not np.all(np.isfinite(mu)) or np.any(mu < 0.0):
            raise ValueError("rates must be a 1-D array of finite decay rates >= 0 [1/s]")
        self.starts, self.rates, self.u_before = s, mu, u_before
        self._twins: dict[bool, SwitchMemory] = {}
        self._signed_jumps = np.diff(np.concatenate([[u_before], u]))
        self._carry = _decay(np.diff(s)[:, None] * mu[None, :])
        self._fill(signed)

    def _fill(self, signed: bool) -> None:
        """The tables from the jumps and the decay factors between the switches."""
        self.signed = signed
        self.jumps = self._signed_jumps if signed else np.abs(self._signed_jumps)
        carry = self._carry
        memo = np.zeros((self.starts.size, self.rates.size))  # memory just before each switch
        for k in range(1, self.starts.size):
            memo[k] = (memo[k - 1] + self.jumps[k - 1]) * carry[k - 1]
        self.before = memo
        self.table = memo + self.jumps[:, None]  # just after, that switch included
        self._picked: dict[
            bytes, tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]
        ] = {}

    def twin(self, signed: bool) -> SwitchMemory:
        """The memory of the same segments and rates with or without the jumps' signs.

        It shares this one's decay factors (the same values as a new :class:`SwitchMemory`,
        without checking and computing them again).

        Parameters
        ----------
        signed : bool
            Keep the sign of the jumps (Mₙ) instead of their magnitude (Sₙ).

        Returns
        -------
        SwitchMemory
        """
        if signed == self.signed:
            return self
        if signed not in self._twins:  # kept: the radius search asks for it once per plant
            other = object.__new__(SwitchMemory)
            other.starts, other.rates, other.u_before = self.starts, self.rates, self.u_before
            other._signed_jumps, other._carry = self._signed_jumps, self._carry
            other._twins = {self.signed: self}
            other._fill(signed)
            self._twins[signed] = other
        return self._twins[signed]

    def at(self, t: ArrayLike, columns: ArrayLike | None = None) -> NDArray[np.float64]:
        """The memory [-] at times ``t``, shape (len(t), len(columns)) (default: every rate).

        Parameters
        ----------
        t : array_like
            Times [s].
        columns : array_like of int, optional
            Which rates.

        Returns
        -------
        ndarray, shape (len(t), len(columns))
            The memory [-].
        """
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        table, before, rates = self._columns(columns)
        s = self.starts
        seg = np.searchsorted(s, tt, side="right") - 1
        np.maximum(seg, 0, out=seg)  # ≤ s.size − 1 already
        elapsed = np.maximum(tt - s[seg], 0.0)
        out = np.take(table, seg, axis=0) * _decay(elapsed[:, None] * rates[None, :])
        at_switch = elapsed <= 0.0  # a switch at exactly t does not count yet
        if at_switch.any():
            out[at_switch] = before[seg[at_switch]]
        return out

    def _columns(
        self, columns: ArrayLike | None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """(table just after, table just before, rates) of the chosen rates (kept per choice)."""
        if columns is None:
            return self.table, self.before, self.rates
        cols = np.asarray(columns, dtype=int)
        key = cols.tobytes()
        if key not in self._picked:
            self._picked[key] = (self.table[:, cols], self.before[:, cols], self.rates[cols])
        return self._picked[key]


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


def _norm_squared(scene: Scene, stack: ThermalStack) -> float:
    """Σᵢ ∫ ρcᵢ θ₀² dz [K² J/m²] of a given initial rise (θ₀ linear between layer edges and knots).

    Two Gauss points per piece integrate the quadratic θ₀² exactly.
    """
    init = scene.initial
    knots = np.asarray(init.z if init is not None and init.kind == "profile" else (), dtype=float)
    nodes, weights = np.polynomial.legendre.leggauss(2)
    edges = stack.boundaries
    total = 0.0
    for i in range(stack.n_layers):
        inside = knots[(knots > edges[i]) & (knots < edges[i + 1])]
        cuts = np.concatenate([[edges[i]], inside, [edges[i + 1]]])
        for lo, hi in itertools.pairwise(cuts):
            zq = lo + 0.5 * (hi - lo) * (nodes + 1.0)
            theta = initial_rise(scene, stack, zq, np.full(zq.size, i))
            total += stack.heat_capacity[i] * 0.5 * (hi - lo) * float(weights @ theta**2)
    return total


def _orbit_memory(scene: Scene, rate: float) -> float:
    """Switch memory [-] at rate ``rate`` [1/s] just before t = 0 on the schedule's orbit."""
    period = schedule_period(scene)
    if period is None:
        return 0.0
    starts, levels = schedule_segments(scene.heater.schedule, period)
    jumps = np.abs(np.diff(np.concatenate([[levels[-1]], levels])))
    with np.errstate(over="ignore", under="ignore"):
        ages = np.exp(-rate * (period - starts))
        return float(jumps @ ages / -np.expm1(-rate * period))


def _orbit_level(scene: Scene) -> float:
    """The largest |u| over one period of the schedule's orbit [-]."""
    period = schedule_period(scene) or 1.0
    return float(np.max(np.abs(schedule_segments(scene.heater.schedule, period)[1])))


class InitialError:
    """The part of the N-mode model's error that comes from the initial state (``[initial]``).

    Dropped mode n > N starts with cₙ = xₙ(0) − bₙ u(0⁻)/μₙ (its departure from the static
    correction's value; xₙ(0) for a given profile).  The plant keeps Σ_{n>N} Zₙ cₙ as one term
    decaying at μ_{N+1} (the initial residual; on an orbit only the modes of its larger basis,
    ``max(4N, N + 32)``), so the error at height z is exactly

        e₀(z, t) = Σ_{n>N} Zₙ(z) cₙ (e^{−μₙ t} − mₙ e^{−μ_{N+1} t}),                        (3)

    mₙ = 1 for the modes the residual holds (0 without the static correction: no residual).
    The pool's modes N+1 … P are evaluated exactly; the rest is bounded.  For a given profile
    ρ_P(z) = θ₀(z) − Σ_{n≤P} Zₙ(z) xₙ(0) is known, and by Cauchy–Schwarz
    ∣Σ_{n>P} Zₙ(z) xₙ e^{−μₙ t}∣ ≤ √(R_P(z) C_P g(t)) with R_P(z) = Σ_{n>P} Zₙ(z)²/μₙ (as in (2)),
    C_P = ‖θ₀‖²_ρc − Σ_{n≤P} xₙ² and g(t) = max_{μ≥μ_{P+1}} μ e^{−2μt}; so the rest is at most
    ∣ρ_P(z)∣ e^{−μ_{N+1} t} + √(R_P C_P g(t)) for t > 0.  On an orbit
    ∣cₙ∣ ≤ q ∣Zₙ(z_h)∣ S̃ₙ / μₙ with S̃ₙ the orbit's switch memory at 0⁻, and the rest is at most
    2 r_P(z) S̃_P e^{−μ_{N+1} t} (r_P of (2)).  Without the correction there is no residual
    (mₙ = 0), cₙ = xₙ(0), and on an orbit S̃ is replaced by max u.  At t = 0 the model with
    the correction is exact.
    Each part decays, so it bounds the error at any later time too.

    Parameters
    ----------
    scene : Scene
        With an ``[initial]`` table.
    pool : ModalBasis
        P modes of the scene's stack.
    n_modes : int
        N (< P for a pool part; = P leaves only the bounded rest).
    correction : bool
        Whether the model has the static correction (and hence the residual term).
    """

    def __init__(self, scene: Scene, pool: ModalBasis, n_modes: int, correction: bool) -> None:
        from .model import initial_modes

        if scene.initial is None:
            raise ValueError("InitialError: the scene has no [initial] table")
        self.scene, self.pool, self.n, self.correction = scene, pool, int(n_modes), correction
        self.orbit = scene.initial.kind == "orbit"
        stack, q = pool.stack, scene.heater.flux
        gains = pool.shapes([scene.heater_z])[0] * q
        x0, u0 = initial_modes(scene, pool, gains)
        self.x0 = x0
        # without the correction a dropped mode is missing altogether: its content is xₙ(0)
        lag = x0 - gains * u0 / pool.rates if correction else x0
        self.c = lag[self.n :]
        big = max(4 * self.n, self.n + 32) if self.orbit else pool.n_modes
        kept = np.arange(self.n, pool.n_modes) < big
        self.held = kept.astype(float) if correction else np.zeros(self.c.size)
        self.beyond_rate = float(modal_rates(stack, pool.n_modes + 1)[-1])  # μ_{P+1}
        rates = np.append(pool.rates, self.beyond_rate)
        self.next_rate = float(rates[self.n])  # μ_{N+1}
        self.rates = pool.rates[self.n :]
        self._terms: dict[
            bytes, tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]
        ] = {}
        if self.orbit:
            # |cₙ| ≤ q |Zₙ(z_h)| S̃ₙ / μₙ; without the correction |xₙ(0)| ≤ q |Zₙ(z_h)| max u / μₙ
            self.memory = (
                _orbit_memory(scene, float(pool.rates[-1])) if correction else _orbit_level(scene)
            )
            self.spread = 0.0
        else:
            self.memory = 0.0
            self.spread = max(_norm_squared(scene, stack) - float(x0 @ x0), 0.0)
            self.spread += 8.0 * pool.n_modes * np.finfo(float).eps * float(x0 @ x0)

    def node_terms(self, z: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                                 NDArray[np.float64]]:  # fmt: skip
        """The terms of (3) at heights ``z`` [m].

        Returns (Zₙ(zᵢ) cₙ of the pool's dropped modes (r, p) [K]; the rest's factor of
        e^{−μ_{N+1} t} (p,) [K]; the rest's factor of √g(t) (p,) [K s^½]).

        Parameters
        ----------
        z : array_like
            Heights [m].

        Returns
        -------
        explicit : ndarray, shape (r, p)
            Zₙ(zᵢ) cₙ of the pool's dropped modes [K].
        rest_exp : ndarray, shape (p,)
            The rest's factor of e^{−μ_{N+1} t} [K].
        rest_sqrt : ndarray, shape (p,)
            The rest's factor of √g(t) [K s^-½].
        """
        zz = np.atleast_1d(np.asarray(z, dtype=float))
        key = zz.tobytes()
        if key not in self._terms:
            self._terms[key] = self._node_terms(zz)
        return self._terms[key]

    def _node_terms(self, zz: NDArray[np.float64]) -> tuple[
        NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]
    ]:  # fmt: skip
        """:meth:`node_terms`, computed."""
        pool, stack = self.pool, self.pool.stack
        shapes = pool.shapes(zz)
        explicit = (shapes[:, self.n :] * self.c).T
        green = _green_diagonal(stack, zz)
        rounding = 8.0 * pool.n_modes * np.finfo(float).eps * green
        remainder = np.maximum(green - (shapes**2) @ (1.0 / pool.rates), 0.0) + rounding
        if self.orbit:
            z_h = np.array([self.scene.heater_z])
            g_h = _green_diagonal(stack, z_h)
            s_h = pool.shapes(z_h)
            r_h = max(float(g_h[0] - ((s_h**2) @ (1.0 / pool.rates))[0]), 0.0)
            r_h += float(rounding.max())
            r_p = self.scene.heater.flux * np.sqrt(remainder * r_h)
            return explicit, 2.0 * r_p * self.memory, np.zeros(zz.size)
        rho = np.abs(initial_rise(self.scene, stack, zz) - shapes @ self.x0)
        return explicit, rho, np.sqrt(remainder * self.spread)

    def decay(self, t: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                           NDArray[np.float64]]:  # fmt: skip
        """(e^{−μₙ t} − mₙ e^{−μ_{N+1} t} (m, r); e^{−μ_{N+1} t} (m,); √g(t) (m,)) at ``t`` [s].

        At t ≤ 0 all three are 0 with the correction (the model is exact there); without it the
        first is 1 and the second 1 (ρ_P, exact), the third 0.

        Parameters
        ----------
        t : array_like
            Times [s].

        Returns
        -------
        signed : ndarray, shape (m, r)
            e^{−μₙ t} − mₙ e^{−μ_{N+1} t} [-].
        slow : ndarray, shape (m,)
            e^{−μ_{N+1} t} [-].
        root_g : ndarray, shape (m,)
            √g(t) [s^½].
        """
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        pos = np.maximum(tt, 0.0)
        fast = _decay(pos[:, None] * self.rates[None, :])
        slow = _decay(pos * self.next_rate)
        signed = fast - self.held[None, :] * slow[:, None]
        with np.errstate(divide="ignore", over="ignore"):
            peak = 1.0 / (2.0 * np.where(tt > 0.0, tt, np.inf))
            mu = np.maximum(peak, self.beyond_rate)
            root_g = np.sqrt(mu * _decay(2.0 * mu * pos))
        root_g = np.where(tt > 0.0, root_g, 0.0)
        if self.correction:
            zero = tt <= 0.0
            signed[zero], slow = 0.0, np.where(zero, 0.0, slow)
        return signed, slow, root_g


def initial_heater_bound(
    pool: ModalBasis,
    scene: Scene,
    times: ArrayLike,
    static_correction: bool = True,
    initial: InitialError | None = None,
) -> NDArray[np.float64]:
    """Bound on the heater-temperature error [K] from the initial state, for N = 1 … P.

    From (3) of :class:`InitialError` at z_h: ∣e₀(z_h, t)∣ ≤ e^{−μ_{N+1} t₁}
    (Σ_{N<n≤P} ∣Zₙ(z_h) cₙ∣ + rest) + √(R_P C_P g(t₁)) with t₁ the first output time > 0
    (the model with the correction is exact at 0; without it t₁ = 0 when 0 is an output):
    every part decays with t.  Zeros without ``[initial]``.

    Parameters
    ----------
    pool : ModalBasis
        The candidate pool (P modes).
    scene : Scene
        Its ``[initial]`` and heater height z_h [m].
    times : array_like
        Output times [s].
    static_correction : bool
        Whether the model has the static correction.
    initial : InitialError, optional
        ``InitialError(scene, pool, 0, static_correction)`` from a cache (built when absent).

    Returns
    -------
    ndarray
        Entry N − 1: the bound [K] for a model of the first N modes, shape ``(P,)``.
    """
    t = np.asarray(times, dtype=float)
    if scene.initial is None:
        return np.zeros(pool.n_modes)
    positive = t[t > 0.0]
    at_zero = (not static_correction) and bool(np.any(t <= 0.0))
    if not at_zero and positive.size == 0:
        return np.zeros(pool.n_modes)
    t1 = 0.0 if at_zero else float(positive.min())
    whole = InitialError(scene, pool, 0, static_correction) if initial is None else initial
    explicit, rest_e, rest_g = whole.node_terms([scene.heater_z])
    _, _, root_g = whole.decay([t1])
    a = np.abs(explicit[:, 0])
    after = np.append(np.cumsum(a[::-1])[::-1][1:], 0.0)  # entry N−1: modes N+1 … P
    next_rates = np.append(pool.rates[1:], whole.beyond_rate)  # μ_{N+1} for N = 1 … P
    decay = _decay(next_rates * t1)
    return np.asarray(decay * (after + rest_e[0]) + rest_g[0] * root_g[0], dtype=float)
