"""Eigen-solution of layered 1-D heat conduction with Robin faces.

In layer i the temperature rise obeys ∂θ/∂t = αᵢ ∂²θ/∂z²; θ and the flux k ∂θ/∂z are continuous at
interfaces, and k ∂θ/∂z = h_b θ at z = 0, −k ∂θ/∂z = h_t θ at the top.  Separation of variables
gives decay rates μₙ (common to all layers, λᵢₙ = √(μₙ/αᵢ)) and piecewise-sinusoidal shapes Zₙ(z),
orthogonal with weight ρc = k/α.

Root finding uses the *scaled Prüfer angle*.  In layer i write kλθ = ρ sin ψ and k θ' = ρ cos ψ:
inside the layer ρ is constant and ψ grows by exactly λᵢ dᵢ; at an interface θ and kθ' are
continuous, so tan ψ is multiplied by the effusivity ratio rᵢ = eᵢ₊₁ / eᵢ (e = k / √α,
independent of μ) without leaving its π-interval.  The angle at the top face, minus the top
boundary angle, is a strictly increasing function G(√μ) with G = nπ exactly at the n-th
eigenvalue (Sturm oscillation theorem), so every root has its own bracket and none can be missed
or found twice, whatever the diffusivity contrast.  No exponentials or determinants appear, so
nothing overflows for large λd.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .scene import Environment, Layer, Scene

__all__ = [
    "ModalBasis",
    "SingularPlantError",
    "ThermalStack",
    "base_profile",
    "modal_basis",
    "modal_rates",
    "steady_profile",
]

_PI = np.pi


class SingularPlantError(ValueError):
    """Both faces are insulated: μ₁ = 0, the plant is an integrator with no steady state."""


@dataclass(frozen=True)
class ThermalStack:
    """Thermal description of a layer stack (bottom to top).

    Attributes
    ----------
    thickness : ndarray
        Layer thicknesses [m].
    conductivity : ndarray
        k [W/(m K)].
    diffusivity : ndarray
        α [m²/s].
    h_bottom, h_top : float
        Convection coefficients of the bottom (z = 0) and top faces [W/(m² K)]; 0 = insulated,
        ``inf`` = the face held at its ambient (Dirichlet, the limit of an infinite Biot number).
    contact_resistance : ndarray, optional
        Thermal contact resistance Rᵢ [m² K/W] at each interior interface, bottom first (L − 1
        values; default none): θ jumps by θ⁺ − θ⁻ = −Rᵢ F there, F the upward heat flux.
    """

    thickness: NDArray[np.float64]
    conductivity: NDArray[np.float64]
    diffusivity: NDArray[np.float64]
    h_bottom: float
    h_top: float
    contact_resistance: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        for name in ("thickness", "conductivity", "diffusivity"):
            arr = np.atleast_1d(np.asarray(getattr(self, name), dtype=float))
            if arr.ndim != 1 or not np.all(np.isfinite(arr)) or not np.all(arr > 0):
                raise ValueError(f"ThermalStack.{name} must be positive and finite, got {arr}")
            object.__setattr__(self, name, arr)
        if not (self.thickness.size == self.conductivity.size == self.diffusivity.size):
            raise ValueError("ThermalStack: thickness, conductivity, diffusivity differ in length")
        for name in ("h_bottom", "h_top"):
            h = float(getattr(self, name))
            if not h >= 0:  # inf is a Dirichlet face
                raise ValueError(f"ThermalStack.{name} must be >= 0 (or inf), got {h!r}")
            object.__setattr__(self, name, h)
        contact = (
            np.zeros(self.thickness.size - 1)
            if self.contact_resistance is None
            else np.atleast_1d(np.asarray(self.contact_resistance, dtype=float))
        )
        if contact.shape != (self.thickness.size - 1,) or not np.all(
            np.isfinite(contact) & (contact >= 0)
        ):
            raise ValueError(
                f"ThermalStack.contact_resistance needs {self.thickness.size - 1} finite values "
                f">= 0 (one per interior interface), got {contact}"
            )
        object.__setattr__(self, "contact_resistance", contact)
        if self.h_bottom == 0.0 and self.h_top == 0.0:
            raise SingularPlantError(
                "h_bottom = h_top = 0: both faces insulated, the first decay rate is 0 and the "
                "thermal plant has no steady state (singular); give one face h > 0"
            )

    @classmethod
    def from_layers(cls, layers: Sequence[Layer], environment: Environment) -> ThermalStack:
        """Stack from scene layers and environment.

        Parameters
        ----------
        layers : sequence of Layer
            Bottom to top: thickness [m], conductivity [W/(m K)], diffusivity [m²/s], contact
            resistance [m² K/W].
        environment : Environment
            Face coefficients [W/(m² K)].

        Returns
        -------
        ThermalStack
            The stack.
        """
        return cls(
            thickness=np.array([layer.thickness for layer in layers]),
            conductivity=np.array([layer.conductivity for layer in layers]),
            diffusivity=np.array([layer.diffusivity for layer in layers]),
            h_bottom=environment.h_bottom,
            h_top=environment.h_top,
            contact_resistance=np.array([layer.contact_resistance for layer in layers[:-1]]),
        )

    @classmethod
    def from_scene(cls, scene: Scene) -> ThermalStack:
        """Stack of a :class:`~plant.scene.Scene`.

        Parameters
        ----------
        scene : Scene
            The scene.

        Returns
        -------
        ThermalStack
            :meth:`from_layers` of its layers and environment.
        """
        return cls.from_layers(scene.layers, scene.environment)

    @property
    def contact(self) -> NDArray[np.float64]:
        """Contact resistance at each interior interface [m² K/W] (L − 1 values, ≥ 0)."""
        assert self.contact_resistance is not None  # set in __post_init__
        return self.contact_resistance

    @property
    def n_layers(self) -> int:
        """Number of layers."""
        return int(self.thickness.size)

    @property
    def boundaries(self) -> NDArray[np.float64]:
        """Z of the layer boundaries, bottom face first [m]."""
        return np.concatenate([[0.0], np.cumsum(self.thickness)])

    @property
    def heat_capacity(self) -> NDArray[np.float64]:
        """Volumetric heat capacity ρc = k / α per layer [J/(m³ K)]."""
        return self.conductivity / self.diffusivity

    @property
    def effusivity(self) -> NDArray[np.float64]:
        """Thermal effusivity-like ratio k / √α per layer [W s^½/(m² K)]."""
        return self.conductivity / np.sqrt(self.diffusivity)

    @property
    def diffusion_time(self) -> float:
        """τ = Σ dᵢ / √αᵢ [s^½]: √μₙ ≈ nπ / τ for large n."""
        return float(np.sum(self.thickness / np.sqrt(self.diffusivity)))

    def layer_of(self, z: ArrayLike) -> NDArray[np.int64]:
        """Index of the layer containing each z (a boundary belongs to the layer above it).

        Parameters
        ----------
        z : array_like
            Heights [m] in [0, total thickness].

        Returns
        -------
        ndarray of int
            The layer of each height (0 = bottom), shaped as ``z``.

        Raises
        ------
        ValueError
            If a height lies outside the stack.
        """
        zz = np.asarray(z, dtype=float)
        edges = self.boundaries
        if np.any(zz < -1e-12 * edges[-1]) or np.any(zz > edges[-1] * (1 + 1e-12)):
            raise ValueError(f"z outside the stack [0, {edges[-1]!r}] m")
        return np.clip(np.searchsorted(edges, zz, side="right") - 1, 0, self.n_layers - 1)


# ---------------------------------------------------------------------------------------------
# Prüfer angle and root bracketing
# ---------------------------------------------------------------------------------------------


def _remap(angle: NDArray[np.float64], ratio: float) -> NDArray[np.float64]:
    """Interface jump of the scaled Prüfer angle: tan ψ ← ratio · tan ψ, same π-interval."""
    turns = np.floor(angle / _PI)
    frac = angle - turns * _PI
    return turns * _PI + np.arctan2(ratio * np.sin(frac), np.cos(frac))


def _co_remap(angle: NDArray[np.float64], ratio: float) -> NDArray[np.float64]:
    """The interface jump in the co-angle χ = ψ − π/2: tan χ ← tan χ / ratio, same π-interval."""
    turns = np.floor(angle / _PI + 0.5)
    frac = angle - turns * _PI  # in [−π/2, π/2)
    return turns * _PI + np.arctan2(np.sin(frac), ratio * np.cos(frac))


def _contact_co_remap(
    angle: NDArray[np.float64], ratio: float, shift: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Interface jump of the co-angle χ = ψ − π/2 across a contact resistance.

    tan ψ ← ratio · tan ψ + shift, with shift = e⁺ √μ R ≥ 0 (θ⁺ = θ⁻ + R k θ', e⁺ the upper
    layer's effusivity).  Only the zeros of the flux (cos ψ = 0, i.e. sin χ = 0) are fixed, so the
    angle keeps its interval χ ∈ (−π, 0] + mπ; the image grows with ``shift``.
    """
    turns = np.ceil(angle / _PI)
    frac = angle - turns * _PI  # in (−π, 0]: sin χ ≤ 0, the flux kθ' = −ρ sin χ ≥ 0
    sin_f, cos_f = np.sin(frac), np.cos(frac)
    return turns * _PI + np.arctan2(sin_f, ratio * cos_f - shift * sin_f)


def _oscillation_angle(stack: ThermalStack, root_rate: NDArray[np.float64]) -> NDArray[np.float64]:
    """G(s) − π, s = √μ: strictly increasing, equal to (n − 1)π at the n-th eigenvalue.

    Evaluated in the co-angle χ = ψ − π/2, which starts at −atan(h_b / kλ) and ends against
    atan(h_t / kλ): near the first root of a nearly insulated stack (small Biot number) both are
    small and carry their full relative precision, where ψ itself would sit next to π/2 and lose
    it to cancellation.
    """
    return _angle_of(_AngleTerms.of(stack), root_rate)


@dataclass(frozen=True)
class _AngleTerms:
    """The stack's constants :func:`_oscillation_angle` needs, computed once per root search."""

    k: NDArray[np.float64]  # conductivity per layer [W/(m K)]
    d: NDArray[np.float64]  # thickness per layer [m]
    root_a: NDArray[np.float64]  # √α per layer [m/s^½]
    effusivity: NDArray[np.float64]  # k/√α per layer
    ratios: tuple[float, ...]  # effusivity ratios across the interfaces [-]
    contact: NDArray[np.float64]  # [m² K/W]
    h_bottom: float
    h_top: float

    @classmethod
    def of(cls, stack: ThermalStack) -> _AngleTerms:
        effusivity = stack.effusivity
        ratios = effusivity[1:] / effusivity[:-1]
        return cls(
            stack.conductivity, stack.thickness, np.sqrt(stack.diffusivity), effusivity,
            tuple(float(r) for r in ratios), stack.contact, stack.h_bottom, stack.h_top,
        )  # fmt: skip


def _angle_of(terms: _AngleTerms, root_rate: NDArray[np.float64]) -> NDArray[np.float64]:
    """:func:`_oscillation_angle` from the stack's :class:`_AngleTerms` (the same expressions)."""
    s = np.asarray(root_rate, dtype=float)
    k, d, root_a, contact = terms.k, terms.d, terms.root_a, terms.contact
    layers = d.size
    chi = -np.arctan2(terms.h_bottom, k[0] * s / root_a[0])
    for i in range(layers):
        chi = chi + s * d[i] / root_a[i]
        if i < layers - 1 and contact[i] > 0.0:
            chi = _contact_co_remap(chi, terms.ratios[i], terms.effusivity[i + 1] * s * contact[i])
        elif i < layers - 1:
            chi = _co_remap(chi, terms.ratios[i])
    angle: NDArray[np.float64] = chi - np.arctan2(terms.h_top, k[-1] * s / root_a[-1])
    return angle


def modal_rates(stack: ThermalStack, n_modes: int) -> NDArray[np.float64]:
    """The first ``n_modes`` decay rates μₙ [1/s], ascending.

    Parameters
    ----------
    stack : ThermalStack
        The layers and face conditions.
    n_modes : int
        How many eigenvalues (≥ 1).

    Returns
    -------
    ndarray
        μ₁ < μ₂ < … [1/s].  Each is the unique root of G(√μ) = nπ in a bracket derived from
        abs(G(s) − sτ) < Lπ (L layers), refined by vectorised Illinois iteration to full double
        precision, so the n-th value is the n-th eigenvalue by construction.
    """
    if n_modes < 1:
        raise ValueError(f"n_modes must be >= 1, got {n_modes}")
    tau = stack.diffusion_time
    n = np.arange(1, n_modes + 1, dtype=float)
    layers = stack.n_layers
    target = (n - 1.0) * _PI
    lo = np.maximum(0.0, (n - layers) * _PI / tau)
    hi = (n + layers) * _PI / tau
    # Illinois (modified false position) on each bracket, vectorised over all modes: G is smooth
    # and monotone there, so it converges superlinearly, and the bracket never loses its root.
    terms = _AngleTerms.of(stack)
    g_lo = _angle_of(terms, lo) - target
    g_hi = _angle_of(terms, hi) - target
    side = np.zeros(n_modes, dtype=int)
    eps = 4.0 * np.finfo(float).eps
    # one error-state context for the whole search (entering one per iteration is not free):
    # a flat bracket gives 0/0 here, and the bisection below replaces it
    with np.errstate(invalid="ignore", divide="ignore"):
        for _ in range(200):
            x = (lo * g_hi - hi * g_lo) / (g_hi - g_lo)
            x = np.where((x > lo) & (x < hi), x, 0.5 * (lo + hi))
            g = _angle_of(terms, x) - target
            left = g < 0  # root above x
            lo = np.where(left, x, lo)
            hi = np.where(left, hi, x)
            g_lo_new = np.where(left, g, g_lo)
            g_hi_new = np.where(left, g_hi, g)
            # Illinois step: halve the stale end's value when the same end moves twice running
            g_hi_new = np.where(left & (side == 1), 0.5 * g_hi_new, g_hi_new)
            g_lo_new = np.where(~left & (side == -1), 0.5 * g_lo_new, g_lo_new)
            side = np.where(left, 1, -1)
            g_lo, g_hi = g_lo_new, g_hi_new
            done = (hi - lo <= eps * hi) | (g == 0)
            if done.all():
                break
    s = np.where(g == 0, x, 0.5 * (lo + hi))
    return s * s


# ---------------------------------------------------------------------------------------------
# Shapes and norms
# ---------------------------------------------------------------------------------------------


def _sin2_integral(
    phase: NDArray[np.float64], wavenumber: NDArray[np.float64], d: float
) -> NDArray[np.float64]:
    """∫₀^d sin²(phase + λ s) ds without cancellation for small or large λd."""
    x = wavenumber * d
    y = 2.0 * x
    # (y − sin y)/y by series for small y, where the direct form cancels
    small = y < 0.3
    ys = np.where(small, y, 0.0)
    series = ys**2 * (
        1 / 6
        - ys**2
        * (
            1 / 120
            - ys**2
            * (1 / 5040 - ys**2 * (1 / 362880 - ys**2 * (1 / 39916800 - ys**2 / 6227020800)))
        )
    )
    yl = np.where(small, 1.0, y)
    direct = (yl - np.sin(yl)) / yl
    one_minus_sinc = np.where(small, series, direct)  # (y − sin y)/y
    cos_part = d * (1.0 - 0.5 * one_minus_sinc)  # ∫cos²(λs) ds = d/2 + sin(2x)/(4λ)
    sin_part = d * 0.5 * one_minus_sinc  # ∫sin²(λs) ds = (2x − sin 2x)/(4λ)
    cross = d * 0.5 * np.sin(x) * np.where(x > 0, np.sin(x) / np.where(x > 0, x, 1.0), 1.0)
    sp, cp = np.sin(phase), np.cos(phase)
    return sp * sp * cos_part + 2.0 * sp * cp * cross + cp * cp * sin_part


@dataclass(frozen=True)
class ModalBasis:
    """Decay rates and orthonormal shapes of the first modes of a :class:`ThermalStack`.

    Shape n in layer i is  Zₙ(z) = cₙᵢ sin(ψₙᵢ + λₙᵢ (z − zᵢ)),  normalised so that
    Σᵢ ∫ ρcᵢ Zₙ² dz = 1 [J/(m² K)], hence for a unit planar source at z_h the modal input gain is
    Zₙ(z_h).

    Attributes
    ----------
    stack : ThermalStack
    rates : ndarray, shape (n,)
        μₙ [1/s].
    wavenumbers : ndarray, shape (n, L)
        λₙᵢ = √(μₙ / αᵢ) [1/m].
    phases : ndarray, shape (n, L)
        ψₙᵢ at the bottom of each layer (reduced mod 2π) [rad].
    coefficients : ndarray, shape (n, L)
        cₙᵢ [m K / J^½].
    """

    stack: ThermalStack
    rates: NDArray[np.float64]
    wavenumbers: NDArray[np.float64]
    phases: NDArray[np.float64]
    coefficients: NDArray[np.float64]

    @property
    def n_modes(self) -> int:
        """Number of modes."""
        return int(self.rates.size)

    def shapes(self, z: ArrayLike) -> NDArray[np.float64]:
        """Zₙ(z) at heights ``z`` [m]; shape ``(len(z), n_modes)``.

        Parameters
        ----------
        z : array_like
            Heights [m].

        Returns
        -------
        ndarray, shape (len(z), n_modes)
            The shapes (unit ρc-weighted norm).
        """
        zz = np.atleast_1d(np.asarray(z, dtype=float))
        layer = self.stack.layer_of(zz)
        local = zz - self.stack.boundaries[layer]
        arg = self.phases[:, layer] + self.wavenumbers[:, layer] * local[None, :]
        return (self.coefficients[:, layer] * np.sin(arg)).T

    def truncate(self, n_modes: int) -> ModalBasis:
        """The first ``n_modes`` modes of this basis.

        Parameters
        ----------
        n_modes : int
            Modes kept, 1 … :attr:`n_modes`.

        Returns
        -------
        ModalBasis
            The truncated basis (same stack).

        Raises
        ------
        ValueError
            If ``n_modes`` is out of range.
        """
        if not 1 <= n_modes <= self.n_modes:
            raise ValueError(f"n_modes must lie in 1..{self.n_modes}, got {n_modes}")
        return ModalBasis(
            self.stack,
            self.rates[:n_modes],
            self.wavenumbers[:n_modes],
            self.phases[:n_modes],
            self.coefficients[:n_modes],
        )


def modal_basis(stack: ThermalStack, n_modes: int) -> ModalBasis:
    """Rates, shapes and closed-form norms of the first ``n_modes`` modes.

    Parameters
    ----------
    stack : ThermalStack
    n_modes : int

    Returns
    -------
    ModalBasis
        With shapes normalised to unit ρc-weighted norm (computed in closed form per layer).
    """
    rates = modal_rates(stack, n_modes)
    k, a, d = stack.conductivity, stack.diffusivity, stack.thickness
    root = np.sqrt(rates)[:, None]
    lam = root / np.sqrt(a)[None, :]  # (n, L)
    ratios = stack.effusivity[1:] / stack.effusivity[:-1]
    layers = stack.n_layers
    phase = np.empty_like(lam)
    amp = np.empty_like(lam)
    # Prüfer amplitude/angle at the bottom of each layer; the absolute angle is propagated
    # unreduced so that the π-interval bookkeeping of the interface map stays exact.
    psi = np.arctan2(k[0] * lam[:, 0], stack.h_bottom)
    rho = np.ones_like(psi)
    contact = stack.contact
    for i in range(layers):
        phase[:, i] = psi
        amp[:, i] = rho
        psi = psi + lam[:, i] * d[i]
        if i < layers - 1 and contact[i] > 0.0:
            # θ⁺ = θ⁻ + R kθ': ρ⁺ sin ψ⁺ = ρ (r sin ψ + c cos ψ), ρ⁺ cos ψ⁺ = ρ cos ψ
            r, c = float(ratios[i]), stack.effusivity[i + 1] * root[:, 0] * contact[i]
            sin_new = r * np.sin(psi) + c * np.cos(psi)
            rho = rho * np.hypot(sin_new, np.cos(psi))
            psi = np.arctan2(sin_new, np.cos(psi))
        elif i < layers - 1:
            r = float(ratios[i])
            rho = rho * np.hypot(r * np.sin(psi), np.cos(psi))
            psi = _remap(psi, r)
    # θ = ρ/(kλ) sin(…) in layer i; weighted norm Σ ρc ∫θ² = Σ ρ² ∫sin² / (k μ)
    norm2 = np.zeros(n_modes)
    for i in range(layers):
        norm2 += amp[:, i] ** 2 * _sin2_integral(phase[:, i], lam[:, i], float(d[i])) / k[i]
    norm2 /= rates
    coeff = amp / (k[None, :] * lam) / np.sqrt(norm2)[:, None]
    return ModalBasis(stack, rates, lam, np.mod(phase, 2 * _PI), coeff)


# ---------------------------------------------------------------------------------------------
# Steady state (the exact DC solution, used for the static correction)
# ---------------------------------------------------------------------------------------------


def _cumulative_resistance(stack: ThermalStack) -> NDArray[np.float64]:
    """Resistance [m² K/W] from the bottom face to each layer's bottom, then to the top face.

    L + 1 values; a layer's bottom is the upper side of the contact resistance below it.
    """
    per_layer = stack.thickness / stack.conductivity + np.append(stack.contact, 0.0)
    return np.concatenate([[0.0], np.cumsum(per_layer)])


def _resistance_from_bottom(stack: ThermalStack, z: ArrayLike) -> NDArray[np.float64]:
    """R(z) = ∫₀^z dz'/k plus the contact resistances below z [m² K/W].

    A boundary belongs to the layer above it, so its contact resistance is included.
    """
    cum = _cumulative_resistance(stack)
    zz = np.asarray(z, dtype=float)
    layer = stack.layer_of(zz)
    resistance: NDArray[np.float64] = (
        cum[layer] + (zz - stack.boundaries[layer]) / stack.conductivity[layer]
    )
    return resistance


def steady_profile(stack: ThermalStack, heater_interface: int, z: ArrayLike) -> NDArray[np.float64]:
    """Steady temperature rise per unit heater flux [K m²/W] at heights ``z``.

    Parameters
    ----------
    stack : ThermalStack
    heater_interface : int
        Boundary index of the planar source (0 = bottom face … L = top face).  The heater plane
        belongs to the layer above it, so a contact resistance at its interface lies between
        the heater and the layer below.
    z : array_like
        Heights [m] (a layer boundary is evaluated in the layer above it).

    Returns
    -------
    ndarray
        θ(z) / q: piecewise linear, with a jump R·F at each contact resistance (F the flux
        through it); the heat splits between the faces in inverse proportion to the thermal
        resistances 1/h + Σ d/k + Σ R_contact of the two paths (an insulated face takes none, a
        face with h = inf adds no 1/h).
    """
    if not 0 <= heater_interface <= stack.n_layers:
        raise ValueError(
            f"heater_interface must lie in 0..{stack.n_layers}, got {heater_interface}"
        )
    cum = _cumulative_resistance(stack)
    r_of_z = _resistance_from_bottom(stack, z)
    r_heater = float(cum[heater_interface])
    r_total = float(cum[-1])
    path_bottom = 1.0 / stack.h_bottom + r_heater if stack.h_bottom > 0 else np.inf
    path_top = 1.0 / stack.h_top + r_total - r_heater if stack.h_top > 0 else np.inf
    if path_bottom == 0.0 or path_top == 0.0:
        raise ValueError(
            f"heater_interface {heater_interface} lies on a face with h = inf (held at its "
            "ambient): the heater would heat nothing"
        )
    g_bottom = 1.0 / path_bottom
    g_top = 1.0 / path_top
    theta_heater = 1.0 / (g_bottom + g_top)
    flux_down = g_bottom * theta_heater
    flux_up = g_top * theta_heater
    below = r_of_z <= r_heater
    profile: NDArray[np.float64] = np.where(
        below,
        theta_heater - flux_down * (r_heater - r_of_z),
        theta_heater - flux_up * (r_of_z - r_heater),
    )
    return profile


def base_profile(
    stack: ThermalStack, ambients: tuple[float, float], z: ArrayLike
) -> NDArray[np.float64]:
    """Steady temperature [°C] with the heater off, faces at their own ambients.

    Parameters
    ----------
    stack : ThermalStack
    ambients : (float, float)
        Ambient temperatures of the bottom and top faces [°C].
    z : array_like
        Heights [m] (a boundary is evaluated in the layer above it).

    Returns
    -------
    ndarray
        T(z) = T_b + (T_t − T_b) (1/h_b + R(z)) / (1/h_b + Σ d/k + Σ R_contact + 1/h_t), linear
        through the series resistances (an insulated face: the other face's ambient everywhere;
        equal ambients: exactly that ambient).
    """
    t_bottom, t_top = float(ambients[0]), float(ambients[1])
    zz = np.asarray(z, dtype=float)
    if stack.h_bottom == 0.0 or stack.h_top == 0.0 or t_bottom == t_top:
        level = t_top if stack.h_bottom == 0.0 else t_bottom
        return np.full(zz.shape, level)
    r_bottom = 1.0 / stack.h_bottom
    total = r_bottom + float(_cumulative_resistance(stack)[-1]) + 1.0 / stack.h_top
    profile: NDArray[np.float64] = (
        t_bottom + (t_top - t_bottom) * (r_bottom + _resistance_from_bottom(stack, zz)) / total
    )
    return profile
