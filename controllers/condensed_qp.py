"""Gauss–Newton SQP on the condensed duty OCP: states eliminated, QPs solved by qpOASES.

The slot map of :mod:`controllers.ocp` is affine in the modal state with a constant factor:
for PWM x_k+1 = e^{−μT_s} x_k + x_eq (e^{−μ(1−d_k)T_s} − e^{−μT_s}), for continuous power
x_k+1 = e^{−μT_s} x_k + d_k x_eq (1 − e^{−μT_s}).  So the states are explicit functions of the
duties (and of x₀; a periodic problem's x₀ is the closed form x₀ = Σₖ e^{−μ(N−1−k)T_s} bₖ /
(1 − e^{−μNT_s})), and the OCP shrinks to N duties and 5 slacks.  Only the output map (the
rounded shrink curve) and the switch instant are nonlinear.

The cost is a sum of squares (tracking and duty moves) plus linear terms (energy, slacks), so
the Gauss–Newton Hessian 2 JᵣᵀJᵣ of the squares is a good, positive semidefinite model; every
constraint is linearised.  With :attr:`~controllers.ocp.SolverSettings.gn_curvature` (the
default) the curvature the Gauss–Newton model leaves out — of the rounded kinks and of the slot
map, weighted by the previous QP's multipliers and the tracking residuals — is added and the sum,
the Lagrangian's Hessian, clipped to positive semidefinite: superlinear instead of linear
convergence (an MPC step 3 QPs on average instead of 4; the periodic gait's hard placements 9–13
iterations instead of 35–50).  Each iteration solves
one small dense QP with qpOASES (through ``casadi.conic``; built once) and accepts the step when
it achieves a fraction of the decrease the QP model predicts for the exact L1 merit
f + ν Σ max(0, gᵢ) (ν above every multiplier seen); a rejected step is tried once more with a
second-order correction (the rows linearised at the trial point), then shortened by a
Levenberg–Marquardt term.  A fixed point is a KKT point of the OCP itself (the gradient is
exact; the Hessian model only changes the path).

Converged means a step below :attr:`~controllers.ocp.SolverSettings.gn_step_tol` in every duty
without the Levenberg–Marquardt term (or nothing left to gain at round-off) within
:attr:`~controllers.ocp.SolverSettings.gn_max_iter` iterations, every QP solved and every number
finite; anything else is a failure, and :class:`~controllers.ocp.DutyOCP` falls back to IPOPT.
BLAS runs single-threaded while the SQP iterates (:func:`_one_blas_thread`: its 55 × 55
matrices gain nothing from threads, and waking them costs milliseconds on a loaded machine).
CasADi is imported only inside the functions that build and solve.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import io
import math
import os
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from .ocp_model import OCPModel

#: Number of slack variables of the duty OCP (:data:`controllers.ocp.SLACK_NAMES`).
N_SLACKS = 5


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


__all__ = ["CondensedResult", "GaussNewtonSQP"]

Array = NDArray[np.float64]


@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Silence stdout (qpOASES prints its copyright banner when a QP is built).

    Both levels: CasADi hands its C++ output to Python's ``sys.stdout`` when run from Python,
    and file descriptor 1 catches anything printed below it.
    """
    sys.stdout.flush()
    with contextlib.redirect_stdout(io.StringIO()):
        try:
            saved = os.dup(1)
        except OSError:  # no real stdout (e.g. a captured stream): Python's level is enough
            yield
            return
        try:
            with open(os.devnull, "w") as null:
                os.dup2(null.fileno(), 1)
                yield
        finally:
            os.dup2(saved, 1)
            os.close(saved)


@functools.cache
def _blas_thread_controls() -> tuple[tuple[Any, Any], ...]:
    """(get, set) thread-count functions of every OpenBLAS loaded in this process (Linux).

    Found in ``/proc/self/maps``; empty where there is none or it cannot be read (then the
    solver runs with whatever threading BLAS has).
    """
    try:
        with open("/proc/self/maps", encoding="utf-8") as maps:
            paths = sorted({line.split()[-1] for line in maps if "openblas" in line.lower()})
    except OSError:
        return ()
    controls = []
    for path in paths:
        if not path.startswith("/") or ".so" not in path:
            continue
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for prefix, suffix in (("scipy_", "64_"), ("", "64_"), ("", "")):
            try:
                get = getattr(lib, f"{prefix}openblas_get_num_threads{suffix}")
                put = getattr(lib, f"{prefix}openblas_set_num_threads{suffix}")
            except AttributeError:
                continue
            get.restype, put.argtypes = ctypes.c_int, [ctypes.c_int]
            controls.append((get, put))
            break
    return tuple(controls)


@contextlib.contextmanager
def _one_blas_thread() -> Iterator[None]:
    """Run BLAS/LAPACK single-threaded inside the block, restoring the thread counts after.

    The SQP's matrices are about 55 × 55: threads cannot speed them up, but waking them costs
    milliseconds per ``eigh`` on a loaded machine (measured on the periodic gait: 2.4 s with
    OpenBLAS's 2 threads against 0.75 s with one, at load 3 on 2 cores).
    """
    controls = _blas_thread_controls()
    saved = [get() for get, _ in controls]
    for _, put in controls:
        put(1)
    try:
        yield
    finally:
        for (_, put), count in zip(controls, saved, strict=True):
            put(count)


@dataclass
class CondensedResult:
    """Outcome of one :meth:`GaussNewtonSQP.solve`.

    Attributes
    ----------
    z : ndarray (N + 5,)
        Duties [-] and normalised slacks [-] of the last iterate.
    success : bool
        Converged (step below tolerance), every QP solved, every number finite.
    status : str
        ``"converged"``, ``"max_iter"``, ``"qp_failed: …"``, ``"line_search"`` or
        ``"not_finite"``.
    iterations : int
        SQP iterations (QPs solved) [-].
    objective : float
        Cost at ``z`` [-].
    solve_time_s : float
        Wall time [s].
    kappa, T_max, x0, states : ndarray
        Curvature at the 2N samples [1/m], heater-plane temperature at the hot samples [°C],
        initial state, and the scaled states at the N + 1 slot boundaries (flat, as the
        multiple-shooting primal vector stores them).
    """

    z: Array
    success: bool
    status: str
    iterations: int
    objective: float
    solve_time_s: float
    kappa: Array
    T_max: Array
    x0: Array
    states: Array


@dataclass(frozen=True)
class _Kinks:
    """The rounded shrink curve per quadrature node, padded to the same number of knots."""

    s0: Array
    knots: Array
    deltas: Array
    alpha: Array
    weight: Array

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
        return cls(s0, knots, deltas, alpha, weight)

    def curvature(self, temps: Array, width: float, ambient: float) -> tuple[Array, Array, Array]:
        """κ [1/m] of node temperatures ``temps`` (M, q) [°C], dκ/dT [1/m/K], d²κ/dT² (M, q)."""
        z = temps[..., None] - self.knots
        root = np.sqrt(z * z + width * width)
        slope = np.divide(z, root, out=np.zeros_like(z), where=root > 0)
        shrink = self.s0 + np.sum(self.deltas * 0.5 * (z + root), axis=-1)
        dshrink = np.sum(self.deltas * 0.5 * (1.0 + slope), axis=-1)
        strain = -shrink + self.alpha * (temps - ambient)
        bend = np.divide(
            width * width, root**3, out=np.zeros_like(z), where=root > 0
        )  # d²/dz² of ½(z + √(z² + w²))
        d2shrink = np.sum(self.deltas * 0.5 * bend, axis=-1)
        return strain @ self.weight, self.weight * (self.alpha - dshrink), -self.weight * d2shrink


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

    def evaluate(self, d: Array, P: Array, jacobians: bool = True) -> dict[str, Array]:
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
        ocp, om, N = self.ocp, self.ocp.om, self.ocp.n_slots
        p_max = float(ocp.par(P, "p_max")[0])
        amb = om.ambient + float(ocp.par(P, "offset")[0])
        eq = om.gain / om.rates * p_max
        cont = ocp.continuous
        if cont:
            b = d[:, None] * eq * (1.0 - self.decay)
            db = np.broadcast_to(eq * (1.0 - self.decay), (N, om.n))
        else:
            e_off = np.exp(-np.outer(1.0 - d, self.mu_T))
            b = eq * (e_off - self.decay)
            db = eq * self.mu_T * e_off
        X = np.einsum("kjn,jn->kn", self.lags, b)
        sens = self.lags * db[None] if jacobians else None
        if ocp.periodic:
            scale = -np.expm1(-self.mu_T * N)
            X = X + self.powers * (X[N] / scale)
            if sens is not None:
                sens = sens + self.powers[:, None, :] * (sens[N] / scale)[None]
        else:
            X = X + self.powers * ocp.par(P, "x0")
        own = np.arange(N)
        if cont:
            half = np.exp(-0.5 * self.mu_T)
            x_hot = half * X[:N] + d[:, None] * eq * (1.0 - half)
            frac = np.repeat(d, 2)
        else:
            e_on = np.exp(-np.outer(d, self.mu_T))
            x_hot = eq + (X[:N] - eq) * e_on
            frac = self._pwm_frac
        xs = np.empty((2 * N, om.n))
        xs[0::2], xs[1::2] = x_hot, X[1:]
        temps = xs @ om.c_nodes.T + np.outer(frac * p_max, om.d_nodes) + amb + om.base_nodes
        kappa, dk_dT, d2k_dT2 = self.kinks.curvature(temps, ocp.settings.smoothing_K, om.ambient)
        hot = slice(1, None, 2) if cont else slice(0, None, 2)
        t_heat = xs[hot] @ om.c_heater + om.d_heater * p_max * frac[hot] + amb + om.base_heater
        out = {"kappa": kappa, "t_heat": t_heat, "states": X}
        if sens is None:
            return out
        if cont:
            s_hot = half * sens[:N]
            s_hot[own, own] += eq * (1.0 - half)
            dfrac = self._repeat_eye
        else:
            s_hot = e_on[:, None, :] * sens[:N]
            s_hot[own, own] += -(X[:N] - eq) * self.mu_T * e_on
            dfrac = np.zeros((2 * N, N))
        ss = np.empty((2 * N, N, om.n))
        ss[0::2], ss[1::2] = s_hot, sens[1:]
        dtemps = ss @ om.c_nodes.T
        if cont:
            dtemps += dfrac[..., None] * (p_max * om.d_nodes)
        out["dkappa"] = np.einsum("sjq,sq->sj", dtemps, dk_dT)
        out["dtemps"], out["d2kappa_dT2"], out["dkappa_dT"] = dtemps, d2k_dT2, dk_dT
        if not cont:
            # second derivatives of the states (PWM only: continuous power is linear in d)
            sens2 = self.lags * (eq * self.mu_T**2 * e_off)[None]
            if ocp.periodic:
                sens2 = sens2 + self.powers[:, None, :] * (sens2[N] / scale)[None]
            out.update(sens=sens, sens2=sens2, e_on=e_on, x_rel=X[:N] - eq)
        out["dt_heat"] = ss[hot] @ om.c_heater + om.d_heater * p_max * dfrac[hot]
        return out


class GaussNewtonSQP:
    """The condensed duty OCP of a :class:`~controllers.ocp.DutyOCP`, solved by Gauss–Newton SQP.

    Built once per OCP (the condensed model and one qpOASES QP); :meth:`solve` runs the
    iteration for one parameter vector.

    Parameters
    ----------
    ocp : DutyProblem
        The problem (model, horizon, slot, periodicity, heater kind, parameter layout, settings).
    """

    def __init__(self, ocp: DutyProblem) -> None:
        import casadi as ca

        self.ocp = ocp
        self.model = CondensedModel(ocp)
        N = self.n_slots = ocp.n_slots
        nz = N + N_SLACKS
        self.n_g = 2 * (2 * N) + ocp.n_small + ocp.n_large + N
        with _quiet_stdout():
            self._qp = ca.conic(
                "duty_gn_qp", "qpoases",
                {"h": ca.Sparsity.dense(nz, nz), "a": ca.Sparsity.dense(self.n_g, nz)},
                {"printLevel": "none", "error_on_fail": False},
            )  # fmt: skip
        self.lbz = np.zeros(nz)
        self.ubz = np.concatenate([np.ones(N), np.full(nz - N, np.inf)])
        self._moves = np.eye(N) - np.eye(N, k=-1)

    def _terms(self, z: Array, P: Array, jacobians: bool) -> dict[str, Any]:
        """Cost, constraint rows (≤ upper) and, if asked, the residual and row Jacobians."""
        ocp, N = self.ocp, self.n_slots
        S = 2 * N
        d, s = z[:N], z[N:]
        ev = self.model.evaluate(d, P, jacobians)
        kappa, t_heat = ev["kappa"], ev["t_heat"]

        def par(key: str) -> Array:
            return np.asarray(ocp.par(P, key), dtype=float)

        ks = float(par("kappa_scale")[0])
        w_t = math.sqrt(max(float(par("w_track")[0]), 0.0) / S) / ks
        w_m = math.sqrt(ocp.settings.move_weight)
        mask = par("mask")
        e_small = par("e_small").reshape(ocp.n_small, S)
        e_large = par("e_large").reshape(ocp.n_large, S)
        res = np.concatenate(
            [
                w_t * (kappa - par("kappa_ref")),
                w_m * (self._moves @ d - np.eye(N)[0] * par("d_prev")[0]),
            ]
        )
        w_e = float(par("w_energy")[0]) / N
        g = np.concatenate([
            mask * (kappa - par("kappa_hi")[0]) / ks - s[0],
            mask * (par("kappa_lo")[0] - kappa) / ks - s[1],
            (par("target_small") - e_small @ kappa) / ks - s[2],
            (e_large @ kappa - par("target_large")) / ks - s[3],
            (t_heat - par("t_limit")[0]) / 10.0 - s[4],
        ])  # fmt: skip
        out: dict[str, Any] = {
            "f": float(res @ res + w_e * np.sum(d) + ocp.settings.slack_weight * np.sum(s)),
            "g": g,
            "mask": mask,
            "scales": (ks, w_t, e_small, e_large),
        }
        if jacobians:
            dk = ev["dkappa"]
            jac_res = np.vstack([w_t * dk, w_m * self._moves])
            rows = np.vstack([
                mask[:, None] * dk / ks, -mask[:, None] * dk / ks, -e_small @ dk / ks,
                e_large @ dk / ks, ev["dt_heat"] / 10.0,
            ])  # fmt: skip
            slack_cols = np.zeros((self.n_g, z.size - N))
            start = 0
            for j, count in enumerate((S, S, ocp.n_small, ocp.n_large, N)):
                slack_cols[start : start + count, j] = -1.0
                start += count
            out.update(
                res=res,
                jac_res=jac_res,
                a=np.hstack([rows, slack_cols]),
                lin=np.concatenate(
                    [np.full(N, w_e), np.full(z.size - N, ocp.settings.slack_weight)]
                ),
            )
        out["ev"] = ev
        return out

    def _merit(self, terms: dict[str, Any], upper: Array, weight: float) -> float:
        """Exact L1 merit f + ν Σ max(0, gᵢ − upperᵢ)."""
        return float(terms["f"]) + weight * float(np.sum(np.maximum(terms["g"] - upper, 0.0)))

    def _kink_curvature(self, terms: dict[str, Any], lam: Array | None) -> Array:
        """The curvature the Gauss–Newton model leaves out (zero without multipliers).

        :meth:`curvature_weights` and :meth:`lagrangian_curvature`, with the multipliers
        ``lam`` of the previous QP; zero when there are none or ``gn_curvature`` is off.
        """
        N = self.n_slots
        if lam is None or lam.size != self.n_g or not self.ocp.settings.gn_curvature:
            return np.zeros((N, N))
        weight, lam_t = self.curvature_weights(terms, lam)
        return self.lagrangian_curvature(terms["ev"], weight, lam_t)

    def curvature_weights(self, terms: dict[str, Any], lam: Array) -> tuple[Array, Array]:
        """Per-sample weight cₛ of ∇²κₛ and per-slot weight of ∇²T_heat in the Lagrangian.

        cₛ collects the row multipliers ``lam`` (negative ones as zero) of the band and reach
        rows of sample s and the tracking residual's 2 rₛ ∂rₛ/∂κₛ; the heater rows' weight is
        λ_T / 10 K.

        Parameters
        ----------
        terms : dict
            The problem's scaled terms (``scales``: κ scale [1/m], tracking weight, reach rows).
        lam : ndarray
            Row multipliers of the last QP.

        Returns
        -------
        curvature_weight : ndarray, shape (2N,)
            cₛ per sample.
        heater_weight : ndarray, shape (N,)
            The weight of each slot's heater-temperature row [1/K].
        """
        S = 2 * self.n_slots
        ks, w_t, e_small, e_large = terms["scales"]
        lam = np.maximum(lam, 0.0)
        n_s, n_l = e_small.shape[0], e_large.shape[0]
        weight = (
            terms["mask"] * (lam[:S] - lam[S : 2 * S]) / ks
            - e_small.T @ lam[2 * S : 2 * S + n_s] / ks
            + e_large.T @ lam[2 * S + n_s : 2 * S + n_s + n_l] / ks
            + 2.0 * w_t * terms["res"][:S]
        )
        return weight, lam[2 * S + n_s + n_l :] / 10.0

    def lagrangian_curvature(self, ev: dict[str, Array], weight: Array, lam_t: Array) -> Array:
        """Σₛ cₛ ∇²κₛ + Σₖ λₖ ∇²T_heat,k by the duties (N, N), from :meth:`CondensedModel.evaluate`.

        The rounded kinks' second derivative (through ∇Tₛ ∇Tₛᵀ) and, for PWM, the slot map's
        (:meth:`_state_curvature`).

        Parameters
        ----------
        ev : dict of str to ndarray
            :meth:`CondensedModel.evaluate` at the current duties.
        weight : ndarray, shape (2N,)
            cₛ (:meth:`curvature_weights`).
        lam_t : ndarray, shape (N,)
            Heater-row weights.

        Returns
        -------
        ndarray, shape (N, N)
            The curvature term of the Lagrangian's Hessian by the duties.
        """
        dtemps = ev["dtemps"]
        scaled = dtemps * (weight[:, None] * ev["d2kappa_dT2"])[:, None, :]
        curv = np.einsum("sjq,skq->jk", scaled, dtemps)
        if "sens2" in ev:
            curv = curv + self._state_curvature(ev, weight, lam_t)
        return np.asarray(curv)

    def _state_curvature(self, ev: dict[str, Array], weight: Array, lam_t: Array) -> Array:
        """Σₛ cₛ ∂κₛ/∂x · ∇²xₛ + Σₖ λ_T,k c_heater · ∇²x_hot,k: the slot map's curvature (PWM).

        End samples: ∂²x_k/∂d_j² = L_kj b″_j (diagonal); hot samples x_on,k = x_eq +
        (x_k − x_eq)e^{−μd_kT} add the cross terms with d_k.
        """
        om, N = self.ocp.om, self.n_slots
        mu_t = self.model.mu_T
        u = (weight[:, None] * ev["dkappa_dT"]) @ om.c_nodes
        u_hot = u[0::2] + lam_t[:, None] * om.c_heater
        u_end = u[1::2]
        sens, sens2, e_on = ev["sens"], ev["sens2"], ev["e_on"]
        diag = np.einsum("kn,kjn->j", u_end, sens2[1:]) + np.einsum(
            "kn,kjn->j", u_hot * e_on, sens2[:N]
        )
        cross = np.einsum("kn,kjn->kj", u_hot * (-mu_t * e_on), sens[:N])
        own = np.einsum("kn,kn->k", u_hot, ev["x_rel"] * mu_t**2 * e_on)
        return np.asarray(np.diag(diag + own) + cross + cross.T)

    def _qp_step(
        self, z: Array, terms: dict[str, Any], upper: Array, prox: float,
        rows_at: tuple[Array, Array] | None = None, lam: Array | None = None,
    ) -> tuple[Array | None, Array, str]:  # fmt: skip
        """The QP at ``z`` with proximal weight ``prox``: (new z, row multipliers, status).

        ``rows_at = (g(z'), z')`` linearises the rows about z' instead (with the Jacobian at z):
        the second-order correction of a step to z' that the rows' curvature spoilt.
        """
        st = self.ocp.settings
        jr, res = terms["jac_res"], terms["res"]
        N = self.n_slots
        hess = np.zeros((z.size, z.size))
        block = 2.0 * jr.T @ jr
        if lam is not None and self.ocp.settings.gn_curvature:
            # the Lagrangian's Hessian, its negative part clipped (the QP must stay convex)
            vals, vecs = np.linalg.eigh(block + self._kink_curvature(terms, lam))
            block = (vecs * np.maximum(vals, 0.0)) @ vecs.T
        hess[:N, :N] = block
        grad = terms["lin"].copy()
        grad[:N] += 2.0 * jr.T @ res
        a = terms["a"]
        h_qp = hess.copy()
        h_qp[np.diag_indices_from(h_qp)] += st.gn_regularisation + prox
        g_at, z_at = rows_at if rows_at is not None else (terms["g"], z)
        sol = self._qp(
            h=h_qp, g=grad - h_qp @ z, a=a, lba=-np.inf, uba=upper - g_at + a @ z_at,
            lbx=self.lbz, ubx=self.ubz, x0=z,
        )  # fmt: skip
        stats = self._qp.stats()
        if not stats.get("success", False):
            return None, np.zeros(0), f"qp_failed: {stats.get('return_status', 'unknown')}"
        terms["grad"], terms["hess"] = grad, hess
        return np.asarray(sol["x"], dtype=float).ravel(), np.asarray(sol["lam_a"]).ravel(), "ok"

    def _accept(
        self, z: Array, z_new: Array, terms: dict[str, Any], params: Array, upper: Array,
        nu: float, prox: float, lam: Array | None,
    ) -> tuple[Array | None, float]:  # fmt: skip
        """The point to move to from ``z`` (``z_new`` or its second-order correction), or None.

        A point is accepted when it achieves at least 1e-4 of the decrease of the merit that the
        QP's model predicts; returns it with the ratio actual / predicted decrease.
        """
        merit = self._merit(terms, upper, nu)
        step = z_new - z
        viol = float(np.sum(np.maximum(terms["g"] - upper, 0.0)))
        grad, hess = terms["grad"], terms["hess"]
        # decrease of the merit's model (the linearised rows hold after the step)
        model = nu * viol - float(grad @ step + 0.5 * step @ hess @ step)
        if model <= 1e-13 * (1.0 + abs(merit)) and viol <= 1e-10:
            # nothing left to gain at round-off: a stationary point (flat directions only)
            return z_new, math.inf
        if model <= 0.0:
            return None, -1.0
        trial = self._terms(z_new, params, False)
        ratio = (merit - self._merit(trial, upper, nu)) / model
        if ratio >= 1e-4:
            return z_new, ratio
        z_soc, _lam, _status = self._qp_step(z, terms, upper, prox, (trial["g"], z_new), lam)
        if z_soc is None:
            return None, -1.0
        ratio = (merit - self._merit(self._terms(z_soc, params, False), upper, nu)) / model
        return (z_soc, ratio) if ratio >= 1e-4 else (None, ratio)

    def solve(self, params: Array, z0: Array, upper: Array) -> CondensedResult:
        """Iterate from ``z0`` (duties, slacks) for ``params``; rows gᵢ ≤ upperᵢ.

        ``upper`` is 0 on every constraint row but the temperature-limit rows without a limit
        (``inf``); band rows outside the mask get ``inf`` here (they are trivially met and would
        only duplicate the slacks' bounds).  BLAS runs single-threaded meanwhile
        (:func:`_one_blas_thread`).

        Parameters
        ----------
        params : ndarray
            The parameter vector.
        z0 : ndarray
            Start: duties [-] and slacks.
        upper : ndarray
            Upper bound of each constraint row (0 or ``inf``).

        Returns
        -------
        CondensedResult
            Duties, slacks, status and iteration counts.
        """
        with _one_blas_thread():
            return self._iterate(params, z0, upper)

    def _iterate(self, params: Array, z0: Array, upper: Array) -> CondensedResult:
        """The SQP iteration of :meth:`solve`."""
        st = self.ocp.settings
        t0 = time.perf_counter()
        N, S = self.n_slots, 2 * self.n_slots
        z = np.clip(np.asarray(z0, dtype=float), self.lbz, self.ubz)
        nu = 0.0  # the merit's penalty: above every multiplier seen (raised as they come)
        terms = self._terms(z, params, True)
        upper = upper.copy()
        off = terms["mask"] == 0.0
        upper[:S][off] = np.inf
        upper[S : 2 * S][off] = np.inf
        status, it, prox = "max_iter", 0, 0.0
        lam: Array | None = None
        while it < st.gn_max_iter:
            it += 1
            z_new, lam_new, qp_status = self._qp_step(z, terms, upper, prox, None, lam)
            if z_new is None:
                status = qp_status
                break
            nu = max(nu, 1.5 * float(np.max(np.abs(lam_new), initial=0.0)) + 1e-8)
            if float(np.max(np.abs(z_new[:N] - z[:N]))) <= st.gn_step_tol:
                if prox > 0.0:
                    # a short step may only be the proximal term's: test again without it
                    prox = 0.0
                    continue
                trial = self._terms(z_new, params, False)
                # a vanishing step only counts as converged on a (round-off) feasible point
                if float(np.sum(np.maximum(trial["g"] - upper, 0.0))) <= 1e-8:
                    z, status, terms = z_new, "converged", trial
                    break
                status = "infeasible_stationary"
                break
            accepted, ratio = self._accept(z, z_new, terms, params, upper, nu, prox, lam)
            lam = lam_new
            if ratio == math.inf:
                z, status = z, "converged"
                break
            if accepted is None:
                # a worse point even corrected: keep z, shorten the step (Levenberg–Marquardt)
                prox = max(10.0 * prox, 1e-4)
                continue
            prox = prox * 0.1 if ratio > 0.75 else prox * 4.0 if ratio < 0.25 else prox
            z = accepted
            terms = self._terms(z, params, True)
        ev = terms["ev"]
        states = (ev["states"] / self.ocp.x_scale).ravel()
        finite = bool(np.all(np.isfinite(z)) and np.all(np.isfinite(ev["kappa"])))
        if not finite:
            status = "not_finite"
        return CondensedResult(
            z=z,
            success=status == "converged" and finite,
            status=status,
            iterations=it,
            objective=float(terms["f"]),
            solve_time_s=time.perf_counter() - t0,
            kappa=ev["kappa"],
            T_max=ev["t_heat"],
            x0=ev["states"][0].copy(),
            states=states,
        )
