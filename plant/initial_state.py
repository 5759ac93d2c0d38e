"""The scene's initial temperature as a modal state (the ``[initial]`` table).

With θ = T − T_base(z) (T_base the steady state with the heater off,
:func:`plant.modes.base_profile`) the modal amplitudes at t = 0 are the ρc-weighted projections

    xₙ(0) = Σᵢ ∫ ρcᵢ Zₙ(z) θ₀(z) dz,        θ₀ = T_initial − T_base,

computed by Gauss–Legendre quadrature on every piece between layer boundaries and profile knots
(θ₀ is linear there, Zₙ a sinusoid, so the rule is exact to rounding with enough points).
``orbit = true`` gives instead the exact start of the schedule's periodic orbit,
x* = x_forced(T) / (1 − e^{−μT}) for one period T (for a constant schedule the heater-on steady
state).

What the N kept modes miss at t = 0 (the *initial residual*, θ₀ minus the kept modes' part and
the static correction's D·u(0⁻)) decays at least as fast as the first dropped mode,
e^{−μ_{N+1} t}.  The plant keeps it, when the static correction is on, as one extra decaying
term at that rate (:class:`plant.Plant`): the model is then exact at t = 0 and its initial error
fades like the dropped modes themselves.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .drive import schedule_segments
from .modes import ModalBasis, ThermalStack, base_profile
from .response import modal_states
from .scene import Scene

__all__ = ["initial_modal_state", "initial_rise", "orbit_modal_state", "schedule_period"]


def schedule_period(scene: Scene) -> float | None:
    """Period [s] of the heater schedule's orbit (None for a constant schedule).

    Parameters
    ----------
    scene : Scene
        Its ``heater.schedule`` is read.

    Returns
    -------
    float or None
        The pulsed period [s], or a repeating duty schedule's period times its number of duty
        values [s]; None for a constant schedule.

    Raises
    ------
    ValueError
        ``initial.orbit: ...`` for a schedule that does not repeat.
    """
    schedule = scene.heater.schedule
    if schedule.kind == "constant":
        return None
    if schedule.kind == "pulsed" and schedule.period is not None:
        return float(schedule.period)
    if schedule.kind == "duty" and schedule.repeat and schedule.period is not None:
        return float(schedule.period) * len(schedule.duty)
    raise ValueError(f"initial.orbit: schedule kind {schedule.kind!r} does not repeat")


def initial_rise(
    scene: Scene, stack: ThermalStack, z: ArrayLike, layer: ArrayLike | None = None
) -> NDArray[np.float64]:
    """θ₀(z) = T_initial(z) − T_base(z) [K] of a scene's ``[initial]`` (not ``orbit``).

    Parameters
    ----------
    scene : Scene
        With ``scene.initial`` of kind uniform, layers or profile (None: zeros).
    stack : ThermalStack
        The scene's stack.
    z : array_like
        Heights [m].
    layer : array_like of int, optional
        The layer of each height (default: a boundary belongs to the layer above it).

    Returns
    -------
    ndarray
        The initial rise above the heater-off base profile at each height [K], shaped as ``z``.

    Raises
    ------
    ValueError
        For ``orbit = true`` (no given profile; :func:`plant.initial_state.orbit_modal_state`).
    """
    zz = np.asarray(z, dtype=float)
    init = scene.initial
    if init is None:
        return np.zeros(zz.shape)
    base = base_profile(stack, scene.environment.face_ambients, zz)
    if init.kind == "uniform":
        return init.temperature[0] - base
    if init.kind == "layers":
        owner = stack.layer_of(zz) if layer is None else np.asarray(layer)
        return np.asarray(init.temperature, dtype=float)[owner] - base
    if init.kind == "profile":
        return np.asarray(np.interp(zz, init.z, init.temperature), dtype=float) - base
    raise ValueError("initial_rise: orbit = true has no given profile (orbit_modal_state)")


def _pieces(scene: Scene, stack: ThermalStack) -> list[tuple[int, float, float]]:
    """(layer, z_low, z_high) pieces: layers split at the profile knots inside them."""
    knots = np.asarray(scene.initial.z if scene.initial is not None else (), dtype=float)
    edges = stack.boundaries
    out: list[tuple[int, float, float]] = []
    for i in range(stack.n_layers):
        inside = knots[(knots > edges[i]) & (knots < edges[i + 1])]
        cuts = np.concatenate([[edges[i]], inside, [edges[i + 1]]])
        out.extend((i, float(a), float(b)) for a, b in itertools.pairwise(cuts))
    return out


def initial_modal_state(scene: Scene, basis: ModalBasis) -> NDArray[np.float64]:
    """xₙ(0) [K·J^½/m]: the projection of θ₀ on the modes (module docstring).

    Parameters
    ----------
    scene : Scene
        With an ``[initial]`` of kind uniform, layers or profile (None: zeros).
    basis : ModalBasis
        The modes (of the scene's stack).

    Returns
    -------
    ndarray
        One amplitude per mode [K·J^½/m], shape ``(basis.n_modes,)``.
    """
    if scene.initial is None:
        return np.zeros(basis.n_modes)
    stack = basis.stack
    rho_c = stack.heat_capacity
    x0 = np.zeros(basis.n_modes)
    for i, lo, hi in _pieces(scene, stack):
        # θ₀ is linear on a piece: Gauss–Legendre with a point per quarter wave is exact
        waves = float(basis.wavenumbers[-1, i]) * (hi - lo) / math.pi
        nodes, weights = np.polynomial.legendre.leggauss(int(2 * math.ceil(waves)) + 8)
        zq = lo + 0.5 * (hi - lo) * (nodes + 1.0)
        owner = np.full(zq.size, i)
        local = zq - stack.boundaries[i]
        arg = basis.phases[:, [i]] + basis.wavenumbers[:, [i]] * local[None, :]
        shapes = basis.coefficients[:, [i]] * np.sin(arg)  # (n, q)
        theta = initial_rise(scene, stack, zq, owner)
        x0 += rho_c[i] * 0.5 * (hi - lo) * (shapes @ (weights * theta))
    return x0


def orbit_modal_state(
    scene: Scene, rates: NDArray[np.float64], gains: NDArray[np.float64]
) -> tuple[NDArray[np.float64], float]:
    """Start of the schedule's periodic orbit and the input just before it.

    Parameters
    ----------
    scene : Scene
        A scene with a periodic schedule (constant, pulsed, duty with ``repeat``).
    rates, gains : ndarray
        μₙ [1/s] and the input gains bₙ per unit u [K/s] of the modes.

    Returns
    -------
    x : ndarray
        The modal state at the start of a period (for a constant schedule the heater-on
        steady state bₙ/μₙ).
    u_before : float
        u at the end of the period (the left limit at t = 0 on the orbit).
    """
    period = schedule_period(scene)
    if period is None:
        return gains / rates, 1.0
    starts, levels = schedule_segments(scene.heater.schedule, period)
    forced = modal_states(rates, gains, starts, levels, [period])[0]
    return forced / -np.expm1(-rates * period), float(levels[-1])
