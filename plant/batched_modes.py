"""Decay rates, mode shapes and steady profiles of many layer stacks at once.

The same mathematics as :mod:`plant.modes` (the scaled Prüfer angle, its Sturm bracket per root,
closed-form norms, the series-resistance steady state), evaluated on arrays whose leading axis
is the stack: S stacks with the same number of layers L but their own thicknesses,
conductivities, diffusivities and face coefficients.  All S × n roots are refined together by
:func:`plant.bracketed_roots.refine_roots`, so the cost per stack is a few array operations, not
a Python loop.  ``batched_rates(StackBatch.from_stacks([s]), n)[0]`` equals
``modal_rates(s, n)`` to rounding (tests/test_design_sweep.py).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .bracketed_roots import refine_roots
from .ladder import check_one_d
from .modes import SingularPlantError, ThermalStack, _sin2_integral
from .scene import Scene

__all__ = [
    "BatchedBasis",
    "StackBatch",
    "batched_basis",
    "batched_rates",
    "batched_steady_profile",
    "require_batchable",
]

_PI = np.pi


def require_batchable(scene: Scene) -> None:
    """Raise a ValueError naming the key if the batched sweep cannot represent ``scene``.

    The batched code carries thicknesses, conductivities, diffusivities, face coefficients
    (including ``inf``, a face held at its ambient) and one ambient per scene; it has no contact
    resistances and no second face ambient, so a scene with either would be computed wrong.
    (``[initial]`` does not enter the sweep's columns: steady values and the response time from
    the heater-off state.)

    Parameters
    ----------
    scene : Scene
        The scene to sweep (1-D: no 2-D geometry keys).

    Raises
    ------
    ValueError
        Naming ``layers[i].contact_resistance`` or ``environment.ambient_bottom`` /
        ``environment.ambient_top``.
    """
    check_one_d(scene, "the batched design sweep")
    for i, layer in enumerate(scene.layers):
        if layer.contact_resistance != 0.0:
            raise ValueError(
                f"layers[{i}].contact_resistance = {layer.contact_resistance!r}: the batched "
                "design sweep has no contact resistances; use the per-scene path (Plant.build)"
            )
    env = scene.environment
    for key in ("ambient_bottom", "ambient_top"):
        value = getattr(env, key)
        if value is not None and value != env.ambient:
            raise ValueError(
                f"environment.{key} = {value!r} differs from ambient = {env.ambient!r}: the "
                "batched design sweep has one ambient per scene; use the per-scene path"
            )


@dataclass(frozen=True)
class StackBatch:
    """S layer stacks of L layers each (bottom to top along the last axis).

    Attributes
    ----------
    thickness, conductivity, diffusivity : ndarray, shape (S, L)
        dᵢ [m], kᵢ [W/(m K)], αᵢ [m²/s] of every stack, all positive.
    h_bottom, h_top : ndarray, shape (S,)
        Face convection coefficients [W/(m² K)], ≥ 0 and not both 0 in any stack.
    """

    thickness: NDArray[np.float64]
    conductivity: NDArray[np.float64]
    diffusivity: NDArray[np.float64]
    h_bottom: NDArray[np.float64]
    h_top: NDArray[np.float64]

    def __post_init__(self) -> None:
        shape = np.shape(self.thickness)
        for name in ("thickness", "conductivity", "diffusivity"):
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.ndim != 2 or arr.shape != shape or not np.all(arr > 0):
                raise ValueError(f"StackBatch.{name} must be a positive (S, L) array")
            object.__setattr__(self, name, arr)
        for name in ("h_bottom", "h_top"):
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.shape != shape[:1] or not np.all(arr >= 0):
                raise ValueError(f"StackBatch.{name} must be a (S,) array of values >= 0")
            object.__setattr__(self, name, arr)
        both = np.flatnonzero((self.h_bottom == 0) & (self.h_top == 0))
        if both.size:
            raise SingularPlantError(
                f"stack {int(both[0])}: h_bottom = h_top = 0, both faces insulated (singular)"
            )

    @classmethod
    def from_stacks(cls, stacks: Sequence[ThermalStack]) -> StackBatch:
        """The batch of some :class:`~plant.modes.ThermalStack` (all with the same layer count).

        Parameters
        ----------
        stacks : sequence of ThermalStack
            The stacks, S of them, each with the same number of layers.

        Returns
        -------
        StackBatch
            Thicknesses [m], conductivities [W/(m K)], diffusivities [m²/s] as (S, L) arrays and the
            face coefficients [W/(m² K)] as (S,) arrays.

        Raises
        ------
        ValueError
            If a stack has a contact resistance (``contact_resistance``: not batched).
        """
        for j, stack in enumerate(stacks):
            if np.any(stack.contact > 0.0):
                raise ValueError(
                    f"stack {j}: contact_resistance {stack.contact.tolist()} is not supported by "
                    "the batched eigen code (use plant.modes.modal_basis per stack)"
                )
        return cls(
            np.array([s.thickness for s in stacks]),
            np.array([s.conductivity for s in stacks]),
            np.array([s.diffusivity for s in stacks]),
            np.array([s.h_bottom for s in stacks]),
            np.array([s.h_top for s in stacks]),
        )

    def __len__(self) -> int:
        return int(self.thickness.shape[0])

    @property
    def n_layers(self) -> int:
        """L, the layers of every stack."""
        return int(self.thickness.shape[1])

    @property
    def boundaries(self) -> NDArray[np.float64]:
        """Z of the layer boundaries, shape (S, L + 1), bottom face first [m]."""
        return np.concatenate([np.zeros((len(self), 1)), np.cumsum(self.thickness, axis=1)], 1)

    @property
    def effusivity(self) -> NDArray[np.float64]:
        """Effusivity-like ratio k / √α per layer, shape (S, L) [W s^½/(m² K)]."""
        return self.conductivity / np.sqrt(self.diffusivity)

    @property
    def diffusion_time(self) -> NDArray[np.float64]:
        """τ = Σ dᵢ / √αᵢ per stack, shape (S,) [s^½]."""
        tau: NDArray[np.float64] = np.sum(self.thickness / np.sqrt(self.diffusivity), axis=1)
        return tau


def _jump(angle: NDArray[np.float64], ratio: NDArray[np.float64], co: bool) -> NDArray[np.float64]:
    """Interface map of the Prüfer angle (co=False: tan ψ ← r tan ψ) or co-angle (tan χ ← tan χ/r).

    The angle stays in its π-interval, so the count of half-turns is kept exactly.
    """
    turns = np.floor(angle / _PI + (0.5 if co else 0.0))
    frac = angle - turns * _PI
    if co:
        return turns * _PI + np.arctan2(np.sin(frac), ratio * np.cos(frac))
    return turns * _PI + np.arctan2(ratio * np.sin(frac), np.cos(frac))


def _angle_gap(
    batch: StackBatch, root_rate: NDArray[np.float64], stack: NDArray[np.intp]
) -> NDArray[np.float64]:
    """G(s) − π of stacks ``stack`` at s = √μ ``root_rate`` (1-D, same length): increasing in s.

    The co-angle form of :func:`plant.modes._oscillation_angle` (small-Biot roots keep their
    relative precision).
    """
    k = batch.conductivity[stack]
    sqrt_a = np.sqrt(batch.diffusivity[stack])
    d = batch.thickness[stack]
    e = k / sqrt_a
    chi = -np.arctan2(batch.h_bottom[stack], k[:, 0] * root_rate / sqrt_a[:, 0])
    for i in range(batch.n_layers):
        chi = chi + root_rate * d[:, i] / sqrt_a[:, i]
        if i < batch.n_layers - 1:
            chi = _jump(chi, e[:, i + 1] / e[:, i], co=True)
    gap: NDArray[np.float64] = chi - np.arctan2(
        batch.h_top[stack], k[:, -1] * root_rate / sqrt_a[:, -1]
    )
    return gap


def batched_rates(batch: StackBatch, n_modes: int) -> NDArray[np.float64]:
    """The first ``n_modes`` decay rates μₙ of every stack [1/s], shape (S, n_modes).

    Parameters
    ----------
    batch : StackBatch
        The stacks.
    n_modes : int
        Rates per stack (≥ 1).

    Returns
    -------
    ndarray, shape (S, n_modes)
        Root n of stack s is the unique root of G(√μ) = nπ in its Sturm bracket
        [(n − L)π/τ, (n + L)π/τ] (as :func:`plant.modal_rates`), refined to full precision.
    """
    if n_modes < 1:
        raise ValueError(f"n_modes must be >= 1, got {n_modes}")
    n_stacks, layers = len(batch), batch.n_layers
    tau = np.repeat(batch.diffusion_time, n_modes)
    order = np.tile(np.arange(1, n_modes + 1, dtype=float), n_stacks)
    stack = np.repeat(np.arange(n_stacks), n_modes)
    target = (order - 1.0) * _PI
    lo = np.maximum(0.0, (order - layers) * _PI / tau)
    hi = (order + layers) * _PI / tau

    def gap(x: NDArray[np.float64], rows: NDArray[np.intp]) -> NDArray[np.float64]:
        return _angle_gap(batch, x, stack[rows]) - target[rows]

    everything = np.arange(lo.size)
    root = refine_roots(gap, lo, hi, gap(lo, everything), gap(hi, everything))
    return (root * root).reshape(n_stacks, n_modes)


@dataclass(frozen=True)
class BatchedBasis:
    """Rates and orthonormal shapes of the first n modes of S stacks (see :class:`ModalBasis`).

    Shape n of stack s in layer i is Zₙ(z) = cₛₙᵢ sin(ψₛₙᵢ + λₛₙᵢ (z − zₛᵢ)), with unit
    ρc-weighted norm [J/(m² K)].

    Attributes
    ----------
    batch : StackBatch
    rates : ndarray, shape (S, n)
        μ [1/s].
    wavenumbers, phases, coefficients : ndarray, shape (S, n, L)
        λ [1/m], ψ at the bottom of each layer (mod 2π) [rad], c [m K / J^½].
    """

    batch: StackBatch
    rates: NDArray[np.float64]
    wavenumbers: NDArray[np.float64]
    phases: NDArray[np.float64]
    coefficients: NDArray[np.float64]

    def shapes(self, layer: Sequence[int], local: NDArray[np.float64]) -> NDArray[np.float64]:
        """Zₙ at J points of each stack, shape (S, J, n).

        Parameters
        ----------
        layer : sequence of int, length J
            The layer of each point (the same in every stack).
        local : ndarray, shape (S, J)
            Height of each point above the bottom of its layer [m].

        Returns
        -------
        ndarray, shape (S, J, n)
            The mode shapes at each point (unit ρc-weighted norm, as :mod:`plant.modes`).
        """
        idx = np.asarray(layer, dtype=np.intp)
        arg = self.phases[:, :, idx] + self.wavenumbers[:, :, idx] * local[:, None, :]
        return np.transpose(self.coefficients[:, :, idx] * np.sin(arg), (0, 2, 1))


def batched_basis(batch: StackBatch, n_modes: int) -> BatchedBasis:
    """Rates, shapes and closed-form norms of the first ``n_modes`` modes of every stack.

    Parameters
    ----------
    batch : StackBatch
    n_modes : int

    Returns
    -------
    BatchedBasis
        Per stack the basis :func:`plant.modal_basis` gives, to rounding.
    """
    rates = batched_rates(batch, n_modes)
    k, d = batch.conductivity[:, None, :], batch.thickness[:, None, :]
    lam = np.sqrt(rates)[:, :, None] / np.sqrt(batch.diffusivity)[:, None, :]  # (S, n, L)
    ratios = (batch.effusivity[:, 1:] / batch.effusivity[:, :-1])[:, None, :]
    phase = np.empty_like(lam)
    amp = np.empty_like(lam)
    # amplitude and unreduced angle at the bottom of each layer, carried up through the stack
    psi = np.arctan2(k[:, :, 0] * lam[:, :, 0], batch.h_bottom[:, None])
    rho = np.ones_like(psi)
    for i in range(batch.n_layers):
        phase[:, :, i], amp[:, :, i] = psi, rho
        psi = psi + lam[:, :, i] * d[:, :, i]
        if i < batch.n_layers - 1:
            r = ratios[:, :, i]
            rho = rho * np.hypot(r * np.sin(psi), np.cos(psi))
            psi = _jump(psi, r, co=False)
    norm2 = np.zeros_like(rates)
    for i in range(batch.n_layers):
        width: Any = d[:, :, i]  # the integral broadcasts over stacks
        integral = _sin2_integral(phase[:, :, i], lam[:, :, i], width)
        norm2 += amp[:, :, i] ** 2 * integral / k[:, :, i]
    norm2 /= rates
    coeff = amp / (k * lam) / np.sqrt(norm2)[:, :, None]
    return BatchedBasis(batch, rates, lam, np.mod(phase, 2 * _PI), coeff)


def batched_steady_profile(
    batch: StackBatch, heater_interface: int, layer: Sequence[int], local: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Steady temperature rise per unit heater flux [K m²/W] at J points of every stack.

    Parameters
    ----------
    batch : StackBatch
    heater_interface : int
        Boundary index of the planar source (0 = bottom face … L = top face), in every stack.
    layer : sequence of int, length J
        The layer of each point.
    local : ndarray, shape (S, J)
        Height of each point above the bottom of its layer [m].

    Returns
    -------
    ndarray, shape (S, J)
        As :func:`plant.steady_profile`: the heat splits between the faces in inverse proportion
        to the series resistances 1/h + Σ d/k of the two paths (an insulated face takes none).
    """
    if not 0 <= heater_interface <= batch.n_layers:
        raise ValueError(
            f"heater_interface must lie in 0..{batch.n_layers}, got {heater_interface}"
        )
    idx = np.asarray(layer, dtype=np.intp)
    cum = np.concatenate(
        [np.zeros((len(batch), 1)), np.cumsum(batch.thickness / batch.conductivity, axis=1)], 1
    )
    r_of_z = cum[:, idx] + local / batch.conductivity[:, idx]
    r_heater = cum[:, heater_interface]

    def conductance(h: NDArray[np.float64], path: NDArray[np.float64]) -> NDArray[np.float64]:
        # 1 / (1/h + R) without dividing by an insulated face's h = 0 (it takes no heat)
        safe = np.where(h > 0, h, 1.0)
        return np.where(h > 0, 1.0 / (1.0 / safe + path), 0.0)

    g_bottom = conductance(batch.h_bottom, r_heater)
    g_top = conductance(batch.h_top, cum[:, -1] - r_heater)
    theta_heater = 1.0 / (g_bottom + g_top)
    below = r_of_z <= r_heater[:, None]
    drop = np.where(
        below,
        (g_bottom * theta_heater)[:, None] * (r_heater[:, None] - r_of_z),
        (g_top * theta_heater)[:, None] * (r_of_z - r_heater[:, None]),
    )
    return theta_heater[:, None] - drop
