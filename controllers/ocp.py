"""The duty-cycle optimal control problem (CasADi), shared by the gait design and the MPC.

Decision: one duty d_k ∈ [0, 1] per control slot of length T_s.  A PWM heater is fully on for
d_k·T_s at the start of the slot, then off (see :class:`~controllers.actuators.Heater`).  For the
diagonal modal model every mode is a first-order lag, so one slot is *exactly*

    x_on  = x_eq + (x_k − x_eq)·e^{−μ d_k T_s},      x_eq = b·P_max / μ
    x_k+1 = x_on·e^{−μ (1 − d_k) T_s}

written as CasADi expressions (no Euler step).  The outputs are sampled twice per slot: at the
switch-off instant (the hottest moment of the slot) and at the slot end (the coldest).  A
continuous heater (``pwm_period = 0``) delivers d_k·P_max for the whole slot,
x_k+1 = d_k x_eq + (x_k − d_k x_eq)·e^{−μ T_s}; its samples are the slot's middle and its end.

The shrink curve is piecewise linear; with its kinks left sharp IPOPT stalls whenever the
optimum sits on a kink (measured, docs/optimal.md).  Inside the OCP every kink is rounded: with
the curve written as s(T) = s₀ + Σⱼ Δⱼ·max(0, T − Tⱼ) (Δⱼ the slope change at knot Tⱼ), each
max(0, z) becomes ½(z + √(z² + w²)), w = :attr:`SolverSettings.smoothing_K`.  The rounded term
exceeds the exact one by at most w/2, so the strain error is at most (w/2)·Σⱼ|Δⱼ| and the
curvature error at most Σᵢ|aᵢ|·(w/2)·Σⱼ|Δⱼ| (aᵢ the curvature weight of quadrature node i):
:meth:`OCPModel.smoothing_error_bound`.

All constraints are soft with non-negative slacks (an exact L1 penalty), so an unreachable band
still gives a solution; the slacks say which constraint cannot be met.  Two solvers
(:attr:`SolverSettings.method`): the condensed Gauss–Newton SQP on qpOASES
(:mod:`controllers.condensed_qp`, states eliminated; IPOPT its fallback) and IPOPT on the
multiple-shooting NLP built here.  CasADi is imported only inside the functions that build and
solve the problem.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .ocp_model import OCPModel, curvature_expression, slot_samples, smooth_curvature
from .ocp_settings import SOLVER_METHODS, SolverSettings

__all__ = [
    "SLACK_NAMES",
    "SOLVER_METHODS",
    "DutyOCP",
    "OCPModel",
    "OCPSolution",
    "SolverSettings",
    "slot_samples",
    "smooth_curvature",
]

#: Order of the slack variables of :class:`DutyOCP` (all ≥ 0).
SLACK_NAMES = ("band_small_radius", "band_large_radius", "reach_small", "reach_large", "T_max")

Array = NDArray[np.float64]


# ----------------------------------------------------------------------------------------------
# the OCP


@dataclass
class OCPSolution:
    """Raw result of one :meth:`DutyOCP.solve`.

    Attributes
    ----------
    duty : ndarray (N,)
        Optimal duties [-].
    slacks : dict
        Normalised slack of each soft constraint (see :data:`SLACK_NAMES`) [-].
    objective : float
        Optimal cost [-].
    success : bool
        The solver's success: the SQP converged, or ``stats()['success']`` of IPOPT.
    status : str
        Return status (the SQP's ``"converged"`` or IPOPT's).
    iterations : int
        SQP iterations or IPOPT iterations [-].
    solve_time_s : float
        Wall time of the solve [s] (a fallback's includes the SQP's attempt).
    kappa : ndarray (2N,)
        Predicted (smoothed-model) bending curvature at the samples [1/m] (positive whichever
        face the strip curls toward: :attr:`OCPModel.orientation`).
    T_max : ndarray (N,)
        Predicted heater-plane temperature at the hot sample of each slot [°C].
    x0 : ndarray (n,)
        Initial state used (the periodic one for a periodic problem).
    stats : dict
        ``success``, ``return_status``, ``iter_count``, ``t_wall_total`` [s], ``solver``
        (``"gauss-newton"`` or ``"ipopt"``) and, after a fallback, ``fallback`` (why the SQP
        failed).
    lam_x, lam_g, w : ndarray, optional
        IPOPT's multipliers (None from the SQP) and the primal vector (for a warm start).
    """

    duty: Array
    slacks: dict[str, float]
    objective: float
    success: bool
    status: str
    iterations: int
    solve_time_s: float
    kappa: Array
    T_max: Array
    x0: Array
    stats: dict[str, Any] = field(default_factory=dict)
    lam_x: Array | None = None
    lam_g: Array | None = None
    w: Array | None = None


def _parameter_slices(sizes: dict[str, int]) -> tuple[dict[str, slice], int]:
    """Consecutive slices of the parameter vector for the named blocks, and its length."""
    slices: dict[str, slice] = {}
    start = 0
    for key, size in sizes.items():
        slices[key] = slice(start, start + size)
        start += size
    return slices, start


class DutyOCP:
    """The duty-cycle optimal control problem over ``n_slots`` slots, built once with CasADi.

    Multiple shooting: the modal state at every slot boundary is a (scaled) decision variable
    tied to the exact slot map by equality constraints, so the Jacobian and Hessian are sparse.
    Everything that changes between solves is a parameter (see :meth:`parameters`): initial
    state, heater capability, ambient offset, curvature band, sample mask of the band
    constraints, the samples that must reach each edge, temperature limit, tracking reference and
    weights.  The MPC builds one instance and re-solves it every slot with a shifted warm start.

    Samples are interleaved: index 2k is the hot sample of slot k (PWM: the switch-off instant,
    heater power at ``p_max`` as the feedthrough's left limit; continuous: the slot's middle),
    2k + 1 the end of slot k.  The temperature limit is imposed on the heater plane (the hottest
    point while heating) at the slot's hottest sample; the exact check covers the whole profile.

    Parameters
    ----------
    om : OCPModel
        The reduced model.
    n_slots : int
        Horizon in slots N [-].
    slot : float
        Slot length T_s [s].
    periodic : bool
        If True the initial state is free and x_N = x₀ (a limit cycle); otherwise x₀ is the
        parameter ``x0``.
    n_small, n_large : int
        Number of "reach the small-radius / large-radius edge" constraints (one per period).
    settings : SolverSettings
        Solver choice and settings, and the kink width.
    power_scale : float
        Power [W] that sets the state scaling (the nominal capability).
    continuous : bool
        The heater delivers d·P_max over the whole slot (``pwm_period = 0``) instead of PWM.
    """

    def __init__(
        self,
        om: OCPModel,
        n_slots: int,
        slot: float,
        *,
        periodic: bool,
        n_small: int = 1,
        n_large: int = 1,
        settings: SolverSettings | None = None,
        power_scale: float = 0.4,
        continuous: bool = False,
    ) -> None:
        self.om = om
        self.n_slots = int(n_slots)
        self.slot = float(slot)
        self.periodic = periodic
        self.n_small = int(n_small)
        self.n_large = int(n_large)
        self.continuous = bool(continuous)
        self.settings = settings or SolverSettings()
        self.x_scale = np.maximum(np.abs(om.gain / om.rates) * power_scale, 1e-3)
        S = 2 * self.n_slots
        self._slices, self.n_params = _parameter_slices(
            {
                "x0": om.n,
                "p_max": 1,
                "offset": 1,
                "kappa_lo": 1,
                "kappa_hi": 1,
                "t_limit": 1,
                "mask": S,
                "e_small": self.n_small * S,
                "target_small": self.n_small,
                "e_large": self.n_large * S,
                "target_large": self.n_large,
                "kappa_ref": S,
                "w_track": 1,
                "w_energy": 1,
                "d_prev": 1,
                "kappa_scale": 1,
            }
        )
        self._build()

    def _build(self) -> None:
        """Bounds of the multiple-shooting NLP; the NLP itself and the solvers are built lazily."""
        om, N = self.om, self.n_slots
        n = om.n
        nsl = len(SLACK_NAMES)
        self.n_w = N + nsl + n * (N + 1)
        self.n_eq = n * (N + 1)
        self.n_g = self.n_eq + 2 * (2 * N) + self.n_small + self.n_large + N
        self._nlp: dict[str, Any] | None = None
        self._eval: Any = None
        self._solvers: dict[bool, Any] = {}
        self._gn: Any = None
        self.lbw = np.concatenate([np.zeros(N), np.zeros(nsl), np.full(n * (N + 1), -np.inf)])
        self.ubw = np.concatenate([np.ones(N), np.full(nsl, np.inf), np.full(n * (N + 1), np.inf)])
        self.lbg = np.concatenate([np.zeros(self.n_eq), np.full(self.n_g - self.n_eq, -np.inf)])
        self.ubg = np.zeros(self.n_g)
        # no temperature limit: the limit rows get an infinite upper bound (see solve)
        self._ubg_unlimited = self.ubg.copy()
        self._ubg_unlimited[self.n_g - N :] = np.inf

    def par(self, P: Any, key: str) -> Any:
        """The block ``key`` of the (symbolic or numeric) parameter vector ``P``.

        Parameters
        ----------
        P : array_like or casadi.MX
            The parameter vector.
        key : str
            The block's name.

        Returns
        -------
        array_like or casadi.MX
            That block (its unit).
        """
        return P[self._slices[key]]

    def soft_rows(self, P: Any, kappa: Any, t_heat: Any, s: Any) -> Any:
        """The soft constraint rows (all ≤ 0): band, reach, temperature limit, less the slacks.

        Parameters
        ----------
        P, s : casadi.MX
            The parameter vector and the slacks.
        kappa, t_heat : casadi.MX
            Curvature at the 2N samples [1/m], heater temperature at the hot samples [°C].

        Returns
        -------
        casadi.MX
            The soft rows (scaled, [-]).
        """
        import casadi as ca

        S = 2 * self.n_slots
        ks = self.par(P, "kappa_scale")
        mask = self.par(P, "mask")
        e_small = ca.reshape(self.par(P, "e_small"), S, self.n_small).T
        e_large = ca.reshape(self.par(P, "e_large"), S, self.n_large).T
        return ca.vertcat(
            mask * (kappa - self.par(P, "kappa_hi")) / ks - s[0],
            mask * (self.par(P, "kappa_lo") - kappa) / ks - s[1],
            (self.par(P, "target_small") - e_small @ kappa) / ks - s[2],
            (e_large @ kappa - self.par(P, "target_large")) / ks - s[3],
            (t_heat - self.par(P, "t_limit")) / 10.0 - s[4],
        )

    def _build_nlp(self) -> dict[str, Any]:
        """The multiple-shooting NLP (decision vector, cost, constraints), built on first use."""
        if self._nlp is not None:
            return self._nlp
        import casadi as ca

        om, N = self.om, self.n_slots
        n, S = om.n, 2 * N
        P = ca.SX.sym("p", self.n_params)

        def par(key: str) -> Any:
            return P[self._slices[key]]

        d = ca.SX.sym("d", N)
        s = ca.SX.sym("s", len(SLACK_NAMES))
        Xs = ca.SX.sym("X", n, N + 1)
        dyn, kappa, t_heat = self._shooting(Xs, d, par("p_max"), par("offset"))
        if self.periodic:
            first = Xs[:, N] - Xs[:, 0]
        else:
            first = Xs[:, 0] - par("x0") / ca.DM(self.x_scale)
        ks = par("kappa_scale")
        g_eq = ca.vertcat(*dyn, first)
        g_in = self.soft_rows(P, kappa, t_heat, s)
        energy = ca.sum1(d) / N
        track = ca.sumsqr((kappa - par("kappa_ref")) / ks) / S
        moves = ca.sumsqr(ca.diff(ca.vertcat(par("d_prev"), d)))
        cost = (
            par("w_energy") * energy
            + par("w_track") * track
            + self.settings.move_weight * moves
            + self.settings.slack_weight * ca.sum1(s)
        )
        w = ca.vertcat(d, s, ca.vec(Xs))
        g = ca.vertcat(g_eq, g_in)
        assert int(w.shape[0]) == self.n_w and int(g.shape[0]) == self.n_g
        self._nlp = {"x": w, "p": P, "f": cost, "g": g}
        x_start = Xs[:, 0] * ca.DM(self.x_scale)
        self._eval = ca.Function("duty_eval", [w, P], [kappa, t_heat, x_start])
        return self._nlp

    def _shooting(self, Xs: Any, d: Any, p_max: Any, offset: Any) -> tuple[Any, Any, Any]:
        """Slot-map defects, curvature at the 2N samples and heater-plane T at the hot ones."""
        import casadi as ca

        xsc = ca.DM(self.x_scale)
        starts = [Xs[:, k] * xsc for k in range(self.n_slots)]
        ends, kappa, t_heat = self._outputs(starts, d, p_max, offset)
        dyn = [x_end / xsc - Xs[:, k + 1] for k, x_end in enumerate(ends)]
        return dyn, kappa, t_heat

    def _outputs(
        self, starts: list[Any], d: Any, p_max: Any, offset: Any
    ) -> tuple[list[Any], Any, Any]:
        """Per slot from its start state: the end state, the two curvature samples, heater T."""
        import casadi as ca

        om = self.om
        rates = ca.DM(om.rates)
        eq = ca.DM(om.gain / om.rates) * p_max
        c_nodes, d_nodes = ca.DM(om.c_nodes), ca.DM(om.d_nodes)
        c_heat, d_heat = ca.DM(om.c_heater).T, om.d_heater
        amb = om.ambient + offset
        base_nodes = ca.DM(om.base_nodes)  # heater-off state minus the ambient (two ambients)
        kappa_of = self._kappa_function()
        ends, kappas, theat = [], [], []
        for k, x in enumerate(starts):
            first, last, x_end = slot_samples(
                x, d[k], eq, rates, self.slot, ca.exp, continuous=self.continuous
            )
            ends.append(x_end)
            for xx, fraction in (first, last):
                kappas.append(
                    kappa_of(c_nodes @ xx + d_nodes * (fraction * p_max) + amb + base_nodes)
                )
            xh, fh = last if self.continuous else first
            theat.append(c_heat @ xh + d_heat * (fh * p_max) + amb + om.base_heater)
        return ends, ca.vertcat(*kappas), ca.vertcat(*theat)

    def _kappa_function(self) -> Any:
        """The smoothed curvature [1/m] of the node temperatures [°C] as a CasADi function."""
        import casadi as ca

        temps = ca.SX.sym("T", self.om.c_nodes.shape[0])
        kappa = curvature_expression(self.om, temps, self.settings.smoothing_K, ca.sqrt)
        return ca.Function("duty_kappa", [temps], [kappa])

    def _solver(self, warm: bool) -> Any:
        """The IPOPT solver (cold or warm-start options), built on first use."""
        if warm not in self._solvers:
            import casadi as ca

            self._solvers[warm] = ca.nlpsol(
                f"duty_ocp_{'warm' if warm else 'cold'}",
                "ipopt",
                self._build_nlp(),
                self.settings.ipopt_options(warm),
            )
        return self._solvers[warm]

    def initial_guess(self, duty: Array, x0: Array | None, p_max: float) -> Array:
        """Primal guess: ``duty`` and the states it gives from ``x0`` (periodic if None).

        Parameters
        ----------
        duty : ndarray
            Duties of the N slots [-].
        x0 : ndarray or None
            Modal state at the start (None: the periodic orbit).
        p_max : float
            Heater capability [W].

        Returns
        -------
        ndarray
            The primal vector (duties [-], slacks, scaled states).
        """
        om, N = self.om, self.n_slots
        duty = np.clip(np.asarray(duty, dtype=float), 0.0, 1.0)
        eq = om.gain / om.rates * p_max

        def run(x: Array) -> list[Array]:
            xs = [x]
            for dk in duty:
                x = slot_samples(
                    x, dk, eq, om.rates, self.slot, np.exp, continuous=self.continuous
                )[2]
                xs.append(x)
            return xs

        if x0 is None:
            forced = run(np.zeros(om.n))[-1]
            x0 = forced / -np.expm1(-om.rates * self.slot * N)
        states = np.array(run(np.asarray(x0, dtype=float))) / self.x_scale
        return np.concatenate([duty, np.zeros(len(SLACK_NAMES)), states.ravel()])

    def parameters(
        self,
        *,
        p_max: float,
        kappa_band: tuple[float, float],
        t_limit: float,
        x0: Array | None = None,
        offset: float = 0.0,
        mask: Array | None = None,
        small_rows: list[int] | None = None,
        small_targets: list[float] | None = None,
        large_rows: list[int] | None = None,
        large_targets: list[float] | None = None,
        kappa_ref: Array | None = None,
        w_track: float = 0.0,
        w_energy: float = 1.0,
        d_prev: float = 0.0,
    ) -> Array:
        """Assemble the parameter vector of one solve.

        Every argument is a number that may change from solve to solve (the MPC's state estimate,
        learned offsets and measured capability); the problem itself stays built.

        Parameters
        ----------
        p_max : float
            Heater capability [W].
        kappa_band : (float, float)
            Bending-curvature band (low, high) [1/m] that every masked sample must respect
            (1e3 / radius for radii in mm, whichever face the strip curls toward).
        t_limit : float
            Never-exceed heater-plane temperature [°C]; ``inf`` for none (:meth:`solve` then
            drops the limit rows' upper bound).
        x0 : ndarray, optional
            Initial modal state (ignored for a periodic problem).
        offset : float
            Ambient offset from the design ambient [K].
        mask : ndarray (2N,), optional
            1 where the band constraint applies (default everywhere).
        small_rows, small_targets : list, optional
            Sample index and curvature [1/m] each small-radius reach must *exceed*.
        large_rows, large_targets : list, optional
            Sample index and curvature [1/m] each large-radius reach must stay *below*.
        kappa_ref : ndarray (2N,), optional
            Tracking reference [1/m].
        w_track, w_energy : float
            Weights of tracking and normalised energy [-].
        d_prev : float
            Duty applied before the horizon (for the move regulariser).

        Returns
        -------
        ndarray
            The parameter vector, in the order the built problem reads it.
        """
        n, S = self.om.n, 2 * self.n_slots
        p = np.zeros(self.n_params)

        def put(key: str, value: Any) -> None:
            p[self._slices[key]] = value

        put("x0", np.zeros(n) if x0 is None else np.asarray(x0, dtype=float))
        put("p_max", p_max)
        put("offset", offset)
        put("kappa_lo", kappa_band[0])
        put("kappa_hi", kappa_band[1])
        put("t_limit", t_limit)
        put("mask", np.ones(S) if mask is None else mask)
        kscale = kappa_band[1]
        for key, rows, targets, count, default in (
            ("small", small_rows, small_targets, self.n_small, -1e3 * kscale),
            ("large", large_rows, large_targets, self.n_large, 1e3 * kscale),
        ):
            e = np.zeros((count, S))
            tgt = np.full(count, default)
            for j, (row, value) in enumerate(zip(rows or [], targets or [], strict=True)):
                e[j, row] = 1.0
                tgt[j] = value
            put(f"e_{key}", e.ravel())  # row-major (count, S) = CasADi column-major (S, count)
            put(f"target_{key}", tgt)
        put("kappa_ref", np.zeros(S) if kappa_ref is None else kappa_ref)
        put("w_track", w_track)
        put("w_energy", w_energy)
        put("d_prev", d_prev)
        put("kappa_scale", kscale)
        return p

    def solve(
        self,
        params: Array,
        guess: Array | None = None,
        warm: OCPSolution | None = None,
    ) -> OCPSolution:
        """Solve for the parameter vector ``params`` (from :meth:`parameters`).

        The caller shifts ``guess`` and ``warm`` when the horizon moves.  An infinite
        ``t_limit`` parameter means no temperature limit: the solvers get a finite placeholder
        and an infinite upper bound on those rows.

        With ``settings.method == "gauss-newton"`` the condensed Gauss–Newton SQP
        (:mod:`controllers.condensed_qp`) solves first; if it does not converge, IPOPT solves the
        same problem from the same guess and ``stats["fallback"]`` names why the SQP failed.
        ``stats["solver"]`` says which solver gave the result.

        Parameters
        ----------
        params : ndarray
            The parameter vector.
        guess : ndarray, optional
            Primal guess (:meth:`initial_guess`; default: a periodic 0.5-duty orbit).
        warm : OCPSolution, optional
            A previous solution (primal values when ``guess`` is None; multipliers seed IPOPT).

        Returns
        -------
        OCPSolution
            Duties [-], slacks, objective, ``success``, solve time [s], κ samples [1/m], stats.
        """
        N = self.n_slots
        p_max = float(params[self._slices["p_max"]][0])
        unlimited = not math.isfinite(float(params[self._slices["t_limit"]][0]))
        if unlimited:
            params = params.copy()
            params[self._slices["t_limit"]] = 0.0
        if guess is None:
            x0 = None if self.periodic else params[self._slices["x0"]]
            guess = (
                warm.w
                if warm is not None and warm.w is not None
                else self.initial_guess(np.full(N, 0.5), x0, p_max)
            )
        if self.settings.method == "ipopt":
            return self._solve_ipopt(params, guess, warm, unlimited)
        sol = self._solve_gauss_newton(params, guess, unlimited)
        if sol.success:
            return sol
        fallback = self._solve_ipopt(params, guess, warm, unlimited)
        fallback.solve_time_s += sol.solve_time_s
        fallback.stats["fallback"] = sol.status
        return fallback

    def _solve_gauss_newton(self, params: Array, guess: Array, unlimited: bool) -> OCPSolution:
        """The condensed Gauss–Newton SQP from the duties and slacks of ``guess``."""
        from .condensed_qp import GaussNewtonSQP

        if self._gn is None:
            self._gn = GaussNewtonSQP(self)
        N, nsl = self.n_slots, len(SLACK_NAMES)
        upper = np.zeros(self._gn.n_g)
        if unlimited:
            upper[-N:] = np.inf
        res = self._gn.solve(params, np.asarray(guess, dtype=float)[: N + nsl], upper)
        return OCPSolution(
            duty=np.clip(res.z[:N], 0.0, 1.0),
            slacks={name: float(v) for name, v in zip(SLACK_NAMES, res.z[N:], strict=True)},
            objective=res.objective,
            success=res.success,
            status=res.status,
            iterations=res.iterations,
            solve_time_s=res.solve_time_s,
            kappa=res.kappa,
            T_max=res.T_max,
            x0=res.x0,
            stats={
                "success": res.success,
                "return_status": res.status,
                "iter_count": res.iterations,
                "t_wall_total": res.solve_time_s,
                "solver": "gauss-newton",
            },
            w=np.concatenate([res.z, res.states]),
        )

    def _solve_ipopt(
        self, params: Array, guess: Array, warm: OCPSolution | None, unlimited: bool
    ) -> OCPSolution:
        """The multiple-shooting NLP by IPOPT (warm multipliers from ``warm`` when it has them)."""
        N = self.n_slots
        use_warm = bool(warm is not None and self.settings.warm_start and warm.lam_g is not None)
        args: dict[str, Any] = {
            "x0": guess,
            "p": params,
            "lbx": self.lbw,
            "ubx": self.ubw,
            "lbg": self.lbg,
            "ubg": self._ubg_unlimited if unlimited else self.ubg,
        }
        if use_warm and warm is not None:
            args["lam_x0"] = warm.lam_x
            args["lam_g0"] = warm.lam_g
        solver = self._solver(use_warm)
        t0 = time.perf_counter()
        sol = solver(**args)
        elapsed = time.perf_counter() - t0
        stats = solver.stats()
        w = np.asarray(sol["x"], dtype=float).ravel()
        kappa, t_heat, x_start = self._eval(w, params)
        nsl = len(SLACK_NAMES)
        slack = w[N : N + nsl]
        success = bool(stats.get("success", False))
        status = str(stats.get("return_status", "unknown"))
        return OCPSolution(
            duty=np.clip(w[:N], 0.0, 1.0),
            slacks={name: float(v) for name, v in zip(SLACK_NAMES, slack, strict=True)},
            objective=float(sol["f"]),
            success=success,
            status=status,
            iterations=int(stats.get("iter_count", -1)),
            solve_time_s=elapsed,
            kappa=np.asarray(kappa, dtype=float).ravel(),
            T_max=np.asarray(t_heat, dtype=float).ravel(),
            x0=np.asarray(x_start, dtype=float).ravel(),
            stats={
                "success": success,
                "return_status": status,
                "iter_count": int(stats.get("iter_count", -1)),
                "t_wall_total": float(stats.get("t_wall_total", elapsed)),
                "solver": "ipopt",
            },
            lam_x=np.asarray(sol["lam_x"], dtype=float).ravel(),
            lam_g=np.asarray(sol["lam_g"], dtype=float).ravel(),
            w=w,
        )

    def shifted(self, sol: OCPSolution, steps: int = 1) -> OCPSolution:
        """``sol`` moved ``steps`` slots forward (last duty/state repeated): an MPC warm start.

        Parameters
        ----------
        sol : OCPSolution
            A solution.
        steps : int
            Slots to shift.

        Returns
        -------
        OCPSolution
            The shifted copy (primal values and multipliers).
        """
        N, n = self.n_slots, self.om.n
        nsl = len(SLACK_NAMES)
        assert sol.w is not None

        def shift_blocks(v: Array, head: int, width: int, count: int) -> Array:
            out = v.copy()
            block = v[head : head + width * count].reshape(count, width)
            moved = np.concatenate([block[steps:], np.repeat(block[-1:], steps, axis=0)])
            out[head : head + width * count] = moved.ravel()
            return out

        w = shift_blocks(shift_blocks(sol.w, 0, 1, N), N + nsl, n, N + 1)
        lam_x = lam_g = None
        if sol.lam_x is not None and sol.lam_g is not None:  # IPOPT's multipliers
            lam_x = shift_blocks(shift_blocks(sol.lam_x, 0, 1, N), N + nsl, n, N + 1)
            lam_g = shift_blocks(sol.lam_g, 0, n, N)
        return OCPSolution(
            duty=w[:N].copy(),
            slacks=dict(sol.slacks),
            objective=sol.objective,
            success=sol.success,
            status=sol.status,
            iterations=sol.iterations,
            solve_time_s=0.0,
            kappa=np.concatenate([sol.kappa[2 * steps :], np.repeat(sol.kappa[-2:], steps)]),
            T_max=np.concatenate([sol.T_max[steps:], np.repeat(sol.T_max[-1:], steps)]),
            x0=sol.x0,
            stats=dict(sol.stats),
            lam_x=lam_x,
            lam_g=lam_g,
            w=w,
        )
