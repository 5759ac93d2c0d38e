"""Gauss–Newton SQP on the condensed duty OCP: states eliminated, QPs solved by qpOASES.

The slot map of :mod:`controllers.ocp` is affine in the modal state, so the states are explicit
functions of the duties (:class:`~controllers.condensed_model.CondensedModel`, importable from
here too) and the OCP shrinks to N duties and 5 slacks.  Only the output map (the rounded shrink
curve) and the switch instant are nonlinear.

The cost is a sum of squares (tracking and duty moves) plus linear terms (energy, slacks), so
the Gauss–Newton Hessian 2 JᵣᵀJᵣ of the squares is a good, positive semidefinite model; every
constraint is linearised.  With :attr:`~controllers.ocp.SolverSettings.gn_curvature` (the
default) the curvature the Gauss–Newton model leaves out — of the rounded kinks and of the slot
map, weighted by the previous QP's multipliers and the tracking residuals — is added and the sum,
the Lagrangian's Hessian, clipped to positive semidefinite: superlinear instead of linear
convergence (an MPC step 3 QPs on average instead of 4; the periodic gait's hard placements 9–13
iterations instead of 35–50).  Each iteration solves one small dense QP with qpOASES
(:class:`~controllers.dense_qp.DenseQP`: ``casadi.conic`` built once, called through a zero-copy
buffer, hot-started from the last working set) and accepts the step when
it achieves a fraction of the decrease the QP model predicts for the exact L1 merit
f + ν Σ max(0, gᵢ) (ν above every multiplier seen); a rejected step is tried once more with a
second-order correction (the rows linearised at the trial point), then shortened by a
Levenberg–Marquardt term.  A fixed point is a KKT point of the OCP itself (the gradient is
exact; the Hessian model only changes the path).

Converged means a step below :attr:`~controllers.ocp.SolverSettings.gn_step_tol` in every duty
without the Levenberg–Marquardt term (or nothing left to gain at round-off) within
:attr:`~controllers.ocp.SolverSettings.gn_max_iter` iterations, every QP solved and every number
finite; anything else is a failure, and :class:`~controllers.ocp.DutyOCP` falls back to IPOPT.
With :attr:`~controllers.ocp.SolverSettings.gn_predicted_stop` (the MPC's default) a full step
that leaves a next step predicted below the tolerance also converges (the contraction of the
last two full steps on one active set): a warm-started MPC step then needs 2–3 QPs, not 3–4.
BLAS runs single-threaded while the SQP iterates (:func:`_one_blas_thread`: its 55 × 55
matrices gain nothing from threads, and waking them costs milliseconds on a loaded machine).
CasADi is imported only inside the functions that build and solve.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import math
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .condensed_model import CondensedInputs, CondensedModel, DutyProblem
from .dense_qp import DenseQP

#: Number of slack variables of the duty OCP (:data:`controllers.ocp.SLACK_NAMES`).
N_SLACKS = 5

#: Total row violation the SQP's merit counts as round-off (rows that hold) [-].
ROUND_OFF_VIOLATION = 1e-10

__all__ = ["CondensedModel", "CondensedResult", "DutyProblem", "GaussNewtonSQP"]

Array = NDArray[np.float64]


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
        ``"converged"``, ``"max_iter"``, ``"qp_failed: …"``, ``"infeasible_stationary"`` (the
        step vanished on an infeasible point) or ``"not_finite"``.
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
class _Setup:
    """The blocks of one parameter vector the SQP's terms read (computed once per solve)."""

    inp: CondensedInputs
    ks: float
    w_t: float
    w_m: float
    w_e: float
    mask: Array
    e_small: Array
    e_large: Array
    target_small: Array
    target_large: Array
    kappa_ref: Array
    d_prev: float
    lo: float
    hi: float
    t_limit: float
    lin: Array


class GaussNewtonSQP:
    """The condensed duty OCP of a :class:`~controllers.ocp.DutyOCP`, solved by Gauss–Newton SQP.

    Built once per OCP (the condensed model and one qpOASES QP, :class:`~controllers.dense_qp.
    DenseQP`); :meth:`solve` runs the iteration for one parameter vector.

    Parameters
    ----------
    ocp : DutyProblem
        The problem (model, horizon, slot, periodicity, heater kind, parameter layout, settings).
    """

    def __init__(self, ocp: DutyProblem) -> None:
        self.ocp = ocp
        self.model = CondensedModel(ocp)
        N = self.n_slots = ocp.n_slots
        nz = N + N_SLACKS
        self.n_g = 2 * (2 * N) + ocp.n_small + ocp.n_large + N
        self.lbz = np.zeros(nz)
        self.ubz = np.concatenate([np.ones(N), np.full(nz - N, np.inf)])
        self._moves = np.eye(N) - np.eye(N, k=-1)
        self._moves_gram = self._moves.T @ self._moves
        # the rows' slack columns: −1 for the slack of each row's constraint
        self._rows = np.zeros((self.n_g, nz))
        start = 0
        for j, count in enumerate((2 * N, 2 * N, ocp.n_small, ocp.n_large, N)):
            self._rows[start : start + count, N + j] = -1.0
            start += count
        self._qp = DenseQP(nz, self.n_g, "duty_gn_qp")
        self._qp.lba[:] = -np.inf
        self._qp.lbx[:], self._qp.ubx[:] = self.lbz, self.ubz

    def _setup(self, P: Array) -> _Setup:
        """The parameter vector's blocks, scales and weights."""
        ocp, N = self.ocp, self.n_slots
        S = 2 * N

        def par(key: str) -> Array:
            return np.asarray(ocp.par(P, key), dtype=float)

        ks = float(par("kappa_scale")[0])
        w_e = float(par("w_energy")[0]) / N
        return _Setup(
            inp=self.model.inputs(P),
            ks=ks,
            w_t=math.sqrt(max(float(par("w_track")[0]), 0.0) / S) / ks,
            w_m=math.sqrt(ocp.settings.move_weight),
            w_e=w_e,
            mask=par("mask"),
            e_small=par("e_small").reshape(ocp.n_small, S),
            e_large=par("e_large").reshape(ocp.n_large, S),
            target_small=par("target_small"),
            target_large=par("target_large"),
            kappa_ref=par("kappa_ref"),
            d_prev=float(par("d_prev")[0]),
            lo=float(par("kappa_lo")[0]),
            hi=float(par("kappa_hi")[0]),
            t_limit=float(par("t_limit")[0]),
            lin=np.concatenate([np.full(N, w_e), np.full(N_SLACKS, ocp.settings.slack_weight)]),
        )

    def _terms(self, z: Array, su: _Setup) -> dict[str, Any]:
        """Cost, residuals and constraint rows (≤ upper) at ``z`` (no derivatives)."""
        N = self.n_slots
        d, s = z[:N], z[N:]
        ev = self.model.values(d, su.inp)
        kappa = ev["kappa"]
        moves = d.copy()
        moves[1:] -= d[:-1]
        moves[0] -= su.d_prev
        res = np.concatenate([su.w_t * (kappa - su.kappa_ref), su.w_m * moves])
        g = np.concatenate([
            su.mask * (kappa - su.hi) / su.ks - s[0],
            su.mask * (su.lo - kappa) / su.ks - s[1],
            (su.target_small - su.e_small @ kappa) / su.ks - s[2],
            (su.e_large @ kappa - su.target_large) / su.ks - s[3],
            (ev["t_heat"] - su.t_limit) / 10.0 - s[4],
        ])  # fmt: skip
        return {
            "f": float(res @ res + su.lin @ z),
            "g": g,
            "res": res,
            "mask": su.mask,
            "scales": (su.ks, su.w_t, su.e_small, su.e_large),
            "ev": ev,
        }

    def _add_jacobians(self, terms: dict[str, Any], su: _Setup) -> dict[str, Any]:
        """Add the rows' Jacobian ``a``, JᵣᵀJᵣ and Jᵣᵀr to :meth:`_terms`' ``terms``."""
        ocp, N = self.ocp, self.n_slots
        S, n_s = 2 * N, ocp.n_small
        dk = self.model.add_derivatives(terms["ev"])["dkappa"]
        dks = dk / su.ks
        a = self._rows.copy()
        a[:S, :N] = su.mask[:, None] * dks
        a[S : 2 * S, :N] = -a[:S, :N]
        a[2 * S : 2 * S + n_s, :N] = -su.e_small @ dks
        a[2 * S + n_s : 2 * S + n_s + ocp.n_large, :N] = su.e_large @ dks
        a[2 * S + n_s + ocp.n_large :, :N] = terms["ev"]["dt_heat"] / 10.0
        res = terms["res"]
        terms["a"] = a
        terms["jtj"] = su.w_t**2 * (dk.T @ dk) + su.w_m**2 * self._moves_gram
        terms["jtr"] = su.w_t * (dk.T @ res[:S]) + su.w_m * (self._moves.T @ res[S:])
        return terms

    def _merit(self, terms: dict[str, Any], upper: Array, weight: float) -> float:
        """Exact L1 merit f + ν Σ max(0, gᵢ − upperᵢ), the sum taken as 0 at round-off.

        A total violation ≤ :data:`ROUND_OFF_VIOLATION` is round-off of rows that hold: times ν
        (about 1e3) its noise would outweigh the objective's last decreases and reject every
        step near the optimum (seen: 50 iterations, then the IPOPT fallback).
        """
        viol = float(np.sum(np.maximum(terms["g"] - upper, 0.0)))
        return float(terms["f"]) + (weight * viol if viol > ROUND_OFF_VIOLATION else 0.0)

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
        n_s, n_d, n_q = dtemps.shape
        flat = dtemps.transpose(1, 0, 2).reshape(n_d, n_s * n_q)  # Σ over samples and nodes
        curv = (flat * (weight[:, None] * ev["d2kappa_dT2"]).ravel()) @ flat.T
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
        both = ((0, 1), (0, 2))  # Σ over k and the modes
        diag = np.tensordot(u_end, sens2[1:], both) + np.tensordot(u_hot * e_on, sens2[:N], both)
        cross = (sens[:N] @ (u_hot * (-mu_t * e_on))[:, :, None])[..., 0]
        own = np.sum(u_hot * (ev["x_rel"] * mu_t**2 * e_on), axis=1)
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
        N = self.n_slots
        block = 2.0 * terms["jtj"]
        if lam is not None and st.gn_curvature:
            # the Lagrangian's Hessian, its negative part clipped (the QP must stay convex)
            block = _psd_part(block + self._kink_curvature(terms, lam))
        qp = self._qp
        qp.h[:N, :N] = block
        qp.h_diagonal[:N] += st.gn_regularisation + prox
        qp.h_diagonal[N:] = st.gn_regularisation + prox
        grad = self._gradient(terms)
        a = terms["a"]
        g_at, z_at = rows_at if rows_at is not None else (terms["g"], z)
        qp.g[:] = grad - qp.h @ z
        qp.a[...] = a
        qp.uba[:] = upper - g_at + a @ z_at
        qp.x0[:] = z
        ok, status = qp.solve()
        if not ok:
            return None, np.zeros(0), f"qp_failed: {status}"
        terms["grad"], terms["block"] = grad, block
        return qp.x.copy(), qp.lam_a.copy(), "ok"

    def _gradient(self, terms: dict[str, Any]) -> Array:
        """Gradient of the cost at the terms' point (linear terms and 2 Jᵣᵀr)."""
        grad = terms["setup"].lin.copy()
        grad[: self.n_slots] += 2.0 * terms["jtr"]
        return np.asarray(grad)

    def _accept(
        self, z: Array, z_new: Array, terms: dict[str, Any], su: _Setup, upper: Array,
        nu: float, prox: float, lam: Array | None,
    ) -> tuple[Array | None, float, dict[str, Any] | None]:  # fmt: skip
        """The point to move to from ``z`` (``z_new`` or its second-order correction), or None.

        A point is accepted when it achieves at least 1e-4 of the decrease of the merit that the
        QP's model predicts; returns it with the ratio actual / predicted decrease and its terms
        (None where they were not evaluated).
        """
        N = self.n_slots
        merit = self._merit(terms, upper, nu)
        step = z_new - z
        viol = float(np.sum(np.maximum(terms["g"] - upper, 0.0)))
        grad, block = terms["grad"], terms["block"]
        # decrease of the merit's model (the linearised rows hold after the step; a violation
        # at round-off is none to expect, as in the merit)
        gain = nu * viol if viol > ROUND_OFF_VIOLATION else 0.0
        model = gain - float(grad @ step + 0.5 * step[:N] @ block @ step[:N])
        if model <= 1e-13 * (1.0 + abs(merit)) and viol <= ROUND_OFF_VIOLATION:
            # nothing left to gain at round-off: a stationary point (flat directions only)
            return z_new, math.inf, None
        if model <= 0.0:
            return None, -1.0, None
        trial = self._terms(z_new, su)
        ratio = (merit - self._merit(trial, upper, nu)) / model
        if ratio >= 1e-4:
            return z_new, ratio, trial
        z_soc, _lam, _status = self._qp_step(z, terms, upper, prox, (trial["g"], z_new), lam)
        if z_soc is None:
            return None, -1.0, None
        trial = self._terms(z_soc, su)
        ratio = (merit - self._merit(trial, upper, nu)) / model
        return (z_soc, ratio, trial) if ratio >= 1e-4 else (None, ratio, None)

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

    def _jacobian_terms(self, z: Array, su: _Setup, terms: dict[str, Any] | None) -> dict[str, Any]:
        """Terms with derivatives at ``z`` (``terms``: its values, when already evaluated)."""
        terms = self._terms(z, su) if terms is None else terms
        terms["setup"] = su
        return self._add_jacobians(terms, su)

    def _iterate(self, params: Array, z0: Array, upper: Array) -> CondensedResult:
        """The SQP iteration of :meth:`solve`."""
        st = self.ocp.settings
        t0 = time.perf_counter()
        N, S = self.n_slots, 2 * self.n_slots
        su = self._setup(params)
        z = np.clip(np.asarray(z0, dtype=float), self.lbz, self.ubz)
        nu = 0.0  # the merit's penalty: above every multiplier seen (raised as they come)
        terms = self._jacobian_terms(z, su, None)
        upper = upper.copy()
        off = su.mask == 0.0
        upper[:S][off] = np.inf
        upper[S : 2 * S][off] = np.inf
        status, it, prox = "max_iter", 0, 0.0
        lam: Array | None = None
        last: tuple[float, bytes] | None = None  # the last full step and its active set
        while it < st.gn_max_iter:
            it += 1
            z_new, lam_new, qp_status = self._qp_step(z, terms, upper, prox, None, lam)
            if z_new is None:
                status = qp_status
                break
            active = self._active_set(lam_new)
            nu = max(nu, 1.5 * float(np.max(np.abs(lam_new), initial=0.0)) + 1e-8)
            step = float(np.max(np.abs(z_new[:N] - z[:N])))
            if step <= st.gn_step_tol:
                if prox > 0.0:
                    # a short step may only be the proximal term's: test again without it
                    prox = 0.0
                    continue
                trial = self._terms(z_new, su)
                # a vanishing step only counts as converged on a (round-off) feasible point
                if float(np.sum(np.maximum(trial["g"] - upper, 0.0))) <= 1e-8:
                    z, status, terms = z_new, "converged", trial
                    break
                status = "infeasible_stationary"
                break
            accepted, ratio, trial_terms = self._accept(z, z_new, terms, su, upper, nu, prox, lam)
            lam = lam_new
            if ratio == math.inf:
                status = "converged"
                break
            if accepted is None:
                # a worse point even corrected: keep z, shorten the step (Levenberg–Marquardt)
                prox = max(10.0 * prox, 1e-4)
                continue
            full = prox == 0.0 and accepted is z_new and trial_terms is not None
            done = full and self._contracted(step, last, active, ratio, trial_terms, upper)
            if done and trial_terms is not None:
                z, status, terms = z_new, "converged", trial_terms
                break
            last = (step, active) if full else None
            prox = prox * 0.1 if ratio > 0.75 else prox * 4.0 if ratio < 0.25 else prox
            z = accepted
            terms = self._jacobian_terms(z, su, trial_terms)
        return self._result(z, status, it, terms, t0)

    def _active_set(self, lam_rows: Array) -> bytes:
        """The last QP's active rows and bounds (nonzero multipliers), as a comparable key."""
        return np.concatenate([lam_rows != 0.0, self._qp.lam_x != 0.0]).tobytes()

    def _contracted(
        self, step: float, last: tuple[float, bytes] | None, active: bytes, ratio: float,
        trial: dict[str, Any] | None, upper: Array,
    ) -> bool:  # fmt: skip
        """Whether the full step just taken leaves a next step below ``gn_step_tol``.

        With :attr:`~controllers.ocp.SolverSettings.gn_predicted_stop`: the previous step was
        a full one too, on the same active set, this one at most half of it, the merit's
        decrease as its model predicted (ratio in [0.5, 2]), and the next step predicted from
        the contraction, s_k² / s_{k−1} (exact for linear convergence, an overestimate for
        superlinear), below the tolerance; the new point (round-off) feasible.  It saves the QP
        that would only confirm the step.
        """
        st = self.ocp.settings
        if not st.gn_predicted_stop or last is None or trial is None or active != last[1]:
            return False
        if not (step <= 0.5 * last[0] and step * step <= st.gn_step_tol * last[0]):
            return False
        feasible = float(np.sum(np.maximum(trial["g"] - upper, 0.0))) <= 1e-8
        return feasible and 0.5 <= ratio <= 2.0

    def _result(
        self, z: Array, status: str, it: int, terms: dict[str, Any], t0: float
    ) -> CondensedResult:
        """The :class:`CondensedResult` of the last iterate ``z`` (its ``terms``)."""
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


def _psd_part(m: Array) -> Array:
    """``m`` with its negative eigenvalues set to zero (``m`` itself when positive definite).

    A Cholesky factorisation (a few µs) decides; only an indefinite matrix is decomposed.
    """
    try:
        np.linalg.cholesky(m)
    except np.linalg.LinAlgError:
        vals, vecs = np.linalg.eigh(m)
        return np.asarray((vecs * np.maximum(vals, 0.0)) @ vecs.T)
    return m
