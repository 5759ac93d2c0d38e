"""The duty OCP with its states eliminated: outputs and exact derivatives by the duties (numpy).

The slot map of :mod:`controllers.ocp` is affine in the modal state with a constant factor:
for PWM x_k+1 = e^{−μT_s} x_k + x_eq (e^{−μ(1−d_k)T_s} − e^{−μT_s}), for continuous power
x_k+1 = e^{−μT_s} x_k + d_k x_eq (1 − e^{−μT_s}).  So the states are explicit functions of the
duties (and of x₀; a periodic problem's x₀ is the closed form x₀ = Σₖ e^{−μ(N−1−k)T_s} bₖ /
(1 − e^{−μNT_s})).  Everything that depends only on the design (the lag tensor, the decays, the
rounded shrink curve per node) is computed once per problem, what depends on the parameter
vector once per solve (:meth:`CondensedModel.inputs`), and an evaluation splits into the values
(:meth:`CondensedModel.values`, all a line search needs) and their derivatives
(:meth:`CondensedModel.add_derivatives`, from the values' intermediate terms), so a point the
line search accepted is not evaluated twice.  Used by :mod:`controllers.condensed_qp`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from .ocp_model import OCPModel

__all__ = ["CondensedInputs", "CondensedModel", "DutyProblem"]

Array = NDArray[np.float64]


class DutyProblem(Protocol):
    """What the condensed solver reads of a :class:`~controllers.ocp.DutyOCP`."""

    om: OCPModel
    n_slots: int
    slot: float
    periodic: bool
    continuous: bool
    n_small: int
    n_large: int
    x_scale: Array
    settings: Any

    def par(self, P: Any, key: str) -> Any:
        """The block ``key`` of the parameter vector ``P``.

        Parameters
        ----------
        P : array_like
            The parameter vector (:meth:`controllers.ocp.DutyOCP.parameters`).
        key : str
            The block's name.

        Returns
        -------
        ndarray
            That block of ``P`` (its unit).
        """


@dataclass(frozen=True)
class _Kinks:
    """The rounded shrink curve per quadrature node, padded to the same number of knots."""

    s0: Array
    knots: Array
    deltas: Array
    alpha: Array
    weight: Array
    blocks: Array  # (q · knots, q): Σ over a node's knots of Δⱼ · X as one product

    @classmethod
    def of(cls, om: OCPModel) -> _Kinks:
        """From the model's layer groups (nodes outside every group get weight 0)."""
        q = om.c_nodes.shape[0]
        width = max([k.size for _i, _s, k, _d, _a in om.groups] + [1])
        s0, alpha, weight = np.zeros(q), np.zeros(q), np.zeros(q)
        knots, deltas = np.zeros((q, width)), np.zeros((q, width))
        for idx, s_0, kn, dl, al in om.groups:
            s0[idx], alpha[idx], weight[idx] = s_0, al, om.kappa_weight[idx]
            knots[idx, : kn.size], deltas[idx, : dl.size] = kn, dl
        blocks = (deltas[:, :, None] * np.eye(q)[:, None, :]).reshape(q * width, q)
        return cls(s0, knots, deltas, alpha, weight, blocks)

    def _knot_sum(self, x: Array) -> Array:
        """Σⱼ Δⱼ xⱼ over each node's knots of ``x`` (..., q, knots) → (..., q)."""
        flat = x.reshape(-1, self.blocks.shape[0]) @ self.blocks
        return flat.reshape(x.shape[:-1])

    def kappa(self, temps: Array, width: float, ambient: float) -> tuple[Array, Array, Array]:
        """κ [1/m] of node temperatures ``temps`` (M, q) [°C], and z = T − Tⱼ, √(z² + w²)."""
        z = temps[..., None] - self.knots
        root = np.sqrt(z * z + width * width)
        shrink = self.s0 + self._knot_sum(0.5 * (z + root))
        strain = -shrink + self.alpha * (temps - ambient)
        return strain @ self.weight, z, root

    def slopes(self, z: Array, root: Array, width: float) -> tuple[Array, Array]:
        """dκ/dT [1/m/K] and d²κ/dT² per node (M, q), from :meth:`kappa`'s z and root."""
        if width > 0.0:
            slope = z / root
            bend = width * width / root**3  # d²/dz² of ½(z + √(z² + w²))
        else:  # sharp kinks: the one-sided slope, no curvature (root = |z| may be 0)
            slope = np.divide(z, root, out=np.zeros_like(z), where=root > 0)
            bend = np.zeros_like(z)
        dshrink = self._knot_sum(0.5 * (1.0 + slope))
        d2shrink = self._knot_sum(0.5 * bend)
        return self.weight * (self.alpha - dshrink), -self.weight * d2shrink

    def curvature(self, temps: Array, width: float, ambient: float) -> tuple[Array, Array, Array]:
        """κ [1/m] of node temperatures ``temps`` (M, q) [°C], dκ/dT [1/m/K], d²κ/dT² (M, q)."""
        kappa, z, root = self.kappa(temps, width, ambient)
        return (kappa, *self.slopes(z, root, width))


@dataclass(frozen=True)
class CondensedInputs:
    """What one parameter vector fixes for :class:`CondensedModel` (computed once per solve).

    Attributes
    ----------
    p_max : float
        Heater capability [W].
    ambient : float
        Ambient with the offset [°C].
    eq : ndarray (n,)
        Modal equilibrium at full power x_eq [state units].
    x0 : ndarray (n,) or None
        Initial state (None: periodic).
    node_offset : ndarray (2N, q) or None
        Node temperatures at zero state [°C] (PWM: the heater fraction of every sample is fixed).
    heat_offset : ndarray (N,) or None
        Heater temperature at zero state at the hot samples [°C] (PWM).
    """

    p_max: float
    ambient: float
    eq: Array
    x0: Array | None
    node_offset: Array | None
    heat_offset: Array | None


class CondensedModel:
    """The duty OCP's outputs as explicit functions of the duties, with exact Jacobians (numpy).

    Mirrors :meth:`controllers.ocp.DutyOCP._shooting` with the states eliminated (module
    docstring); the multiple-shooting CasADi problem that IPOPT solves is built separately, so
    each checks the other.

    Parameters
    ----------
    ocp : DutyProblem
        The problem whose model, slot, heater kind and periodicity are used.
    """

    def __init__(self, ocp: DutyProblem) -> None:
        self.ocp = ocp
        om, N = ocp.om, ocp.n_slots
        self.mu_T = om.rates * ocp.slot
        self.decay = np.exp(-self.mu_T)
        k = np.arange(N + 1)[:, None]
        lag = k - 1 - np.arange(N)[None, :]
        # L[k, j] = e^{−μ(k−1−j)T_s} for j < k: how b_j reaches x_k
        self.lags = np.where(
            lag[..., None] >= 0, np.exp(-np.maximum(lag, 0)[..., None] * self.mu_T), 0.0
        )
        self.powers = np.exp(-k * self.mu_T)
        self.kinks = _Kinks.of(om)
        self._pwm_frac = np.tile([1.0, 0.0], N)
        self._repeat_eye = np.repeat(np.eye(N), 2, axis=0)
        self._own = np.arange(N)
        self._hot = slice(1, None, 2) if ocp.continuous else slice(0, None, 2)
        self._periodic_scale = -np.expm1(-self.mu_T * N)
        self._half = np.exp(-0.5 * self.mu_T)

    def inputs(self, P: Array) -> CondensedInputs:
        """The per-solve constants of the parameter vector ``P``.

        Parameters
        ----------
        P : ndarray
            The parameter vector.

        Returns
        -------
        CondensedInputs
            Capability [W], ambient [°C], x_eq, x₀ and the PWM temperature offsets [°C].
        """
        ocp, om = self.ocp, self.ocp.om
        p_max = float(ocp.par(P, "p_max")[0])
        amb = om.ambient + float(ocp.par(P, "offset")[0])
        x0 = None if ocp.periodic else np.asarray(ocp.par(P, "x0"), dtype=float)
        node_offset = heat_offset = None
        if not ocp.continuous:
            frac = self._pwm_frac
            node_offset = np.outer(frac * p_max, om.d_nodes) + (amb + om.base_nodes)
            heat_offset = om.d_heater * p_max * frac[self._hot] + amb + om.base_heater
        return CondensedInputs(p_max, amb, om.gain / om.rates * p_max, x0, node_offset, heat_offset)

    def evaluate(self, d: Array, P: Array, jacobians: bool = True) -> dict[str, Any]:
        """Curvature at the 2N samples, heater T at the hot ones, the states, their Jacobians.

        Keys: ``kappa`` (2N,) [1/m], ``t_heat`` (N,) [°C], ``states`` (N + 1, n) and, with
        ``jacobians``, ``dkappa`` (2N, N) [1/m] and ``dt_heat`` (N, N) [K] by the duties.

        Parameters
        ----------
        d : ndarray
            Duties of the N slots [-].
        P : ndarray
            The parameter vector.
        jacobians : bool
            Also the derivatives by the duties.

        Returns
        -------
        dict of str to ndarray
            The keys above (and the intermediate terms the Lagrangian's curvature needs).
        """
        out = self.values(d, self.inputs(P))
        if jacobians:
            self.add_derivatives(out)
        return out

    def values(self, d: Array, inp: CondensedInputs) -> dict[str, Any]:
        """``kappa``, ``t_heat`` and ``states`` at the duties ``d`` (and intermediate terms).

        Parameters
        ----------
        d : ndarray
            Duties of the N slots [-].
        inp : CondensedInputs
            :meth:`inputs` of the parameter vector.

        Returns
        -------
        dict
            ``kappa`` (2N,) [1/m], ``t_heat`` (N,) [°C], ``states`` (N + 1, n), and what
            :meth:`add_derivatives` reuses.
        """
        ocp, om, N = self.ocp, self.ocp.om, self.ocp.n_slots
        eq = inp.eq
        cont = ocp.continuous
        e_off = None if cont else np.exp(-np.outer(1.0 - d, self.mu_T))
        b = d[:, None] * (eq * (1.0 - self.decay)) if e_off is None else eq * (e_off - self.decay)
        X = np.einsum("kjn,jn->kn", self.lags, b)
        if inp.x0 is None:
            X += self.powers * (X[N] / self._periodic_scale)
        else:
            X += self.powers * inp.x0
        xs = np.empty((2 * N, om.n))
        xs[1::2] = X[1:]
        e_on = None
        if cont:
            xs[0::2] = self._half * X[:N] + d[:, None] * (eq * (1.0 - self._half))
            frac = np.repeat(d, 2)
            temps = xs @ om.c_nodes.T + np.outer(frac * inp.p_max, om.d_nodes)
            temps += inp.ambient + om.base_nodes
            heat = om.d_heater * inp.p_max * frac[self._hot] + inp.ambient + om.base_heater
        else:
            e_on = np.exp(-np.outer(d, self.mu_T))
            assert inp.node_offset is not None and inp.heat_offset is not None  # PWM inputs
            xs[0::2] = eq + (X[:N] - eq) * e_on
            temps = xs @ om.c_nodes.T + inp.node_offset
            heat = inp.heat_offset
        kappa, z, root = self.kinks.kappa(temps, ocp.settings.smoothing_K, om.ambient)
        t_heat = xs[self._hot] @ om.c_heater + heat
        return {
            "kappa": kappa, "t_heat": t_heat, "states": X, "_d": d, "_inp": inp,
            "_z": z, "_root": root, "_e_off": e_off, "_e_on": e_on,
        }  # fmt: skip

    def add_derivatives(self, out: dict[str, Any]) -> dict[str, Any]:
        """Add ``dkappa``, ``dt_heat`` and the curvature terms to :meth:`values`' ``out``.

        Parameters
        ----------
        out : dict
            :meth:`values` at the duties (completed in place).

        Returns
        -------
        dict
            ``out``, with ``dkappa`` (2N, N) [1/m], ``dt_heat`` (N, N) [K], ``dtemps``,
            ``dkappa_dT``, ``d2kappa_dT2`` and, for PWM, the slot map's second derivatives.
        """
        ocp, om, N = self.ocp, self.ocp.om, self.ocp.n_slots
        cont, inp, X = ocp.continuous, out["_inp"], out["states"]
        eq, own = inp.eq, self._own
        dk_dT, d2k_dT2 = self.kinks.slopes(out["_z"], out["_root"], ocp.settings.smoothing_K)
        e_off, e_on = out["_e_off"], out["_e_on"]
        db = eq * (1.0 - self.decay) if cont else eq * self.mu_T * e_off
        sens = self.lags * db  # (N + 1, N, n)
        if inp.x0 is None:
            sens += self.powers[:, None, :] * (sens[N] / self._periodic_scale)
        ss = np.empty((2 * N, N, om.n))
        ss[1::2] = sens[1:]
        if cont:
            ss[0::2] = self._half * sens[:N]
            ss[2 * own, own] += eq * (1.0 - self._half)
        else:
            ss[0::2] = e_on[:, None, :] * sens[:N]
            ss[2 * own, own] -= (X[:N] - eq) * self.mu_T * e_on
        dtemps = (ss.reshape(-1, om.n) @ om.c_nodes.T).reshape(2 * N, N, -1)
        dt_heat = ss[self._hot] @ om.c_heater
        if cont:
            dtemps += self._repeat_eye[..., None] * (inp.p_max * om.d_nodes)
            dt_heat += om.d_heater * inp.p_max * self._repeat_eye[self._hot]
        out["dkappa"] = (dtemps @ dk_dT[:, :, None])[..., 0]
        out["dtemps"], out["d2kappa_dT2"], out["dkappa_dT"] = dtemps, d2k_dT2, dk_dT
        out["dt_heat"] = dt_heat
        if not cont:
            # second derivatives of the states (PWM only: continuous power is linear in d)
            sens2 = self.lags * (eq * self.mu_T**2 * e_off)
            if inp.x0 is None:
                sens2 += self.powers[:, None, :] * (sens2[N] / self._periodic_scale)
            out.update(sens=sens, sens2=sens2, e_on=e_on, x_rel=X[:N] - eq)
        return out
