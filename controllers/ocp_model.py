"""The modal model in the form the duty OCP needs: rows, rates, shrink-curve kinks, slot map.

:class:`OCPModel` holds the numbers of a plant's modal model per watt (from its output layout);
:func:`slot_samples` is one slot of the exact modal map (numpy or CasADi); the curvature of the
node temperatures with rounded kinks is :func:`smooth_curvature` (the rounding and its error
bound: :mod:`controllers.ocp`).  No CasADi at import.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from plant import Plant

from .design_model import ModalModel
from .orientation import bending_sign

__all__ = ["OCPModel", "ShrinkGroup", "curvature_expression", "slot_samples", "smooth_curvature"]

Array = NDArray[np.float64]


# ----------------------------------------------------------------------------------------------
# the model in OCP form


#: Per layer with nodes: (node indices, s₀, knots Tⱼ [°C], slope changes Δⱼ [1/K], α [1/K]).
ShrinkGroup = tuple[NDArray[np.int64], float, Array, Array, float]


@dataclass(frozen=True)
class OCPModel:
    """The numbers of a plant's modal model in watts that the OCP needs.

    All rows come from the plant's :class:`~plant.layout.OutputLayout` and its matrices per watt
    (``Plant.output_matrix``, ``Plant.gain_per_watt``, ``Plant.feedthrough_per_watt``).

    Attributes
    ----------
    rates : ndarray (n,)
        Modal decay rates μ [1/s].
    gain : ndarray (n,)
        Input gain per watt [state units/(s W)].
    c_heater, d_heater : ndarray (n,), float
        Heater-plane row: temperature rise per state [K] and static-correction feedthrough [K/W].
    c_profile, d_profile : ndarray (m, n), (m,)
        The same for the heater plane and the profile points (the layout's ``profile`` group).
    c_nodes, d_nodes : ndarray (q, n), (q,)
        The same for the curvature quadrature nodes (the layout's ``nodes`` group).
    ambient : float
        Design ambient [°C].
    kappa_weight : ndarray (q,)
        s·aᵢ, aᵢ = Eᵢ wᵢ (z_b − zᵢ) / D [1/m per unit eigenstrain]: the bending curvature
        s·κ = Σ s·aᵢ ε⁰ᵢ, positive whichever face heating curls the strip toward.
    groups : tuple
        Per layer with nodes: (node indices, s₀, knots Tⱼ [°C], slope changes Δⱼ [1/K],
        thermal expansion [1/K]); ε⁰ = −s(T) + α (T − ambient).
    base_heater : float
        Heater-off temperature of the heater plane minus ``ambient`` [K] (0 with one ambient;
        two face ambients make the heater-off state linear in z).
    base_nodes : ndarray (q,)
        The same at the curvature nodes [K] (empty: zeros).
    orientation : float
        s = :func:`~controllers.orientation.bending_sign` (+1: heating curls the strip toward
        its top face, −1: toward its bottom face); the OCP's κ is the plant's times s, so a
        radius R [mm] is always κ = 1e3 / R and the small-radius edge its largest value.
    """

    rates: Array
    gain: Array
    c_heater: Array
    d_heater: float
    c_profile: Array
    d_profile: Array
    c_nodes: Array
    d_nodes: Array
    ambient: float
    kappa_weight: Array
    groups: tuple[ShrinkGroup, ...]
    base_heater: float = 0.0
    base_nodes: Array = field(default_factory=lambda: np.zeros(0))
    orientation: float = 1.0

    def __post_init__(self) -> None:
        if self.base_nodes.size == 0:
            object.__setattr__(self, "base_nodes", np.zeros(self.c_nodes.shape[0]))

    @classmethod
    def from_plant(cls, plant: Plant) -> OCPModel:
        """Extract the OCP data from a plant (its layout and matrices per watt).

        Parameters
        ----------
        plant : Plant
            The reduced plant.

        Returns
        -------
        OCPModel
            Rates [1/s], gains [K/(s W)], output rows [K], curvature weights [1/m] (times the
            strip's orientation) and groups.
        """
        sign = bending_sign(ModalModel(plant))
        layout = plant.layout
        c = np.asarray(plant.output_matrix, dtype=float)
        d = np.asarray(plant.feedthrough_per_watt, dtype=float)
        cmap = plant.curvature
        sec = cmap.section
        ambient = float(plant.scene.environment.ambient)
        base = np.asarray(plant.base_temperature, dtype=float)
        base = base - ambient if base.size == c.shape[0] else np.zeros(c.shape[0])
        return cls(
            rates=np.asarray(plant.basis.rates, dtype=float),
            gain=np.asarray(plant.gain_per_watt, dtype=float),
            c_heater=c[layout.heater],
            d_heater=float(d[layout.heater]),
            c_profile=c[layout.profile],
            d_profile=d[layout.profile],
            c_nodes=c[layout.nodes],
            d_nodes=d[layout.nodes],
            ambient=ambient,
            kappa_weight=np.asarray(
                sign * cmap.weights * (sec.neutral_axis - cmap.z) / sec.bending, dtype=float
            ),
            groups=_shrink_groups(cmap),
            base_heater=float(base[layout.heater]),
            base_nodes=base[layout.nodes],
            orientation=sign,
        )

    @classmethod
    def from_modal(cls, model: ModalModel) -> OCPModel:
        """Extract the OCP data from a modal model (that is, from its plant).

        Parameters
        ----------
        model : ModalModel
            The design model.

        Returns
        -------
        OCPModel
            :meth:`from_plant` of its plant.
        """
        return cls.from_plant(model.plant)

    @property
    def n(self) -> int:
        """Number of modal states."""
        return int(self.rates.size)

    def smoothing_error_bound(self, width: float) -> float:
        """Upper bound of abs(κ_smooth − κ_exact) [1/m] for kink width ``width`` [K].

        Parameters
        ----------
        width : float
            Kink width w [K].

        Returns
        -------
        float
            The bound [1/m].
        """
        bound = 0.0
        for idx, _s0, _knots, deltas, _alpha in self.groups:
            bound += (
                float(np.sum(np.abs(self.kappa_weight[idx])))
                * 0.5
                * width
                * float(np.sum(np.abs(deltas)))
            )
        return bound


def _shrink_groups(cmap: Any) -> tuple[ShrinkGroup, ...]:
    """Each layer's shrink curve as s₀ + Σⱼ Δⱼ·max(0, T − Tⱼ) (see :class:`OCPModel`)."""
    groups = []
    for i, layer in enumerate(cmap.layers):
        idx = np.flatnonzero(cmap.layer_of_node == i)
        if idx.size == 0:
            continue
        if layer.shrink_strain is not None:
            temps = np.asarray(layer.shrink_strain.temperature, dtype=float)
            strain = np.asarray(layer.shrink_strain.strain, dtype=float)
            slopes = np.diff(strain) / np.diff(temps)
            padded = np.concatenate([[0.0], slopes, [0.0]])
            deltas = np.diff(padded)
            s0 = float(strain[0])
        else:
            temps, deltas, s0 = np.zeros(0), np.zeros(0), 0.0
        groups.append((idx, s0, temps, deltas, float(layer.thermal_expansion)))
    return tuple(groups)


def curvature_expression(om: OCPModel, temps: Any, width: float, sqrt: Callable[[Any], Any]) -> Any:
    """Bending curvature s·κ [1/m] of node temperatures [°C], kinks of width ``width`` [K] rounded.

    s is ``om.orientation`` (:attr:`OCPModel.kappa_weight` carries it).

    ``temps`` is indexed by node (numpy arrays or CasADi expressions, ``sqrt`` the matching
    square root).

    Parameters
    ----------
    om : OCPModel
        The curvature map's groups (shrink knots [°C], slope changes [1/K], expansion α [1/K]) and
        per-node weights [1/m].
    temps : array_like or casadi.SX or casadi.MX
        Node temperatures [°C], node first.
    width : float
        The kink width w [K]: each kink max(0, z) becomes (z + √(z² + w²)) / 2 (0: exact).
    sqrt : callable
        The square root of ``temps``' kind (``numpy.sqrt`` or ``casadi.sqrt``).

    Returns
    -------
    float, ndarray or CasADi expression
        κ [1/m], of the kind and trailing shape of ``temps[0]``.
    """
    kappa: Any = 0.0
    for idx, s0, knots, deltas, alpha in om.groups:
        for i in idx:
            t = temps[int(i)]
            shrink: Any = s0
            for tj, dj in zip(knots, deltas, strict=True):
                if dj == 0.0:
                    continue
                z = t - float(tj)
                shrink = shrink + float(dj) * 0.5 * (z + sqrt(z * z + width * width))
            strain = -shrink
            if alpha != 0.0:
                strain = strain + alpha * (t - om.ambient)
            kappa = kappa + float(om.kappa_weight[int(i)]) * strain
    return kappa


def smooth_curvature(model: ModalModel, temperatures: Array, width: float) -> Array:
    """The OCP's smoothed curvature [1/m] for node temperatures [°C], shape (..., q).

    The plant's signed curvature (the OCP's bending curvature times the orientation), to compare
    with ``model.cmap``.

    Used to measure the smoothing error against ``model.cmap`` on a trajectory; ``width`` is the
    kink width w [K] (0: the exact piecewise-linear curve).

    Parameters
    ----------
    model : ModalModel
        The design model (its curvature map).
    temperatures : array_like
        Node temperatures [°C], shape (..., q) with the q quadrature nodes last.
    width : float
        The kink width w [K].

    Returns
    -------
    ndarray
        κ [1/m], shape (...).
    """
    om = OCPModel.from_modal(model)
    temps = np.moveaxis(np.asarray(temperatures, dtype=float), -1, 0)
    return np.asarray(om.orientation * curvature_expression(om, temps, width, np.sqrt), dtype=float)


def slot_samples(
    x: Any, duty: Any, eq: Any, rates: Any, slot: float, exp: Callable[[Any], Any], *,
    continuous: bool,
) -> tuple[tuple[Any, Any], tuple[Any, Any], Any]:  # fmt: skip
    """One slot of the exact modal map (numpy arrays or CasADi expressions, via ``exp``).

    Parameters
    ----------
    x, eq : array or expression (n,)
        Modal state at the slot start, and the equilibrium state x_eq at full power.
    duty : float or expression
        Duty d_k [-].
    rates : array (n,)
        Decay rates μ [1/s].
    slot : float
        Slot length T_s [s].
    exp : callable
        ``numpy.exp`` or ``casadi.exp``.
    continuous : bool
        A continuous heater (d_k·P_max over the slot) instead of PWM.

    Returns
    -------
    hot, end : (state, power factor)
        The slot's two output samples with the power's left limit as a fraction of P_max: the
        switch-off instant and the slot end (PWM), or the slot's middle and its end
        (continuous).  The heater plane is hottest at the first for PWM, at the second for
        continuous power.
    x_end : array or expression (n,)
        State at the slot end.
    """
    if continuous:
        eq_d = eq * duty
        x_mid = eq_d + (x - eq_d) * exp(-rates * 0.5 * slot)
        x_end = eq_d + (x - eq_d) * exp(-rates * slot)
        return (x_mid, duty), (x_end, duty), x_end
    x_on = eq + (x - eq) * exp(-rates * duty * slot)
    x_end = x_on * exp(-rates * (1 - duty) * slot)
    return (x_on, 1.0), (x_end, 0.0), x_end
