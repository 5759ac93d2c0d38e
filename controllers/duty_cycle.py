"""CasADi optimal duty cycles for band-keeping gaits (and the OCP that the MPC re-solves).

Decision: one duty d_k ∈ [0, 1] per control slot of length T_s.  A PWM heater is fully on for
d_k·T_s at the start of the slot, then off (see :class:`~controllers.actuators.Heater`).  For the
diagonal modal model every mode is a first-order lag, so one slot is *exactly*

    x_on  = x_eq + (x_k − x_eq)·e^{−μ d_k T_s},      x_eq = b·P_max / μ
    x_k+1 = x_on·e^{−μ (1 − d_k) T_s}

written as CasADi expressions (no Euler step).  The outputs are sampled twice per slot: at the
switch-off instant (the hottest moment of the slot) and at the slot end (the coldest).

The shrink curve is piecewise linear; its kinks make IPOPT stall whenever the optimum sits on a
kink (SPEC §4).  Inside the OCP every kink is rounded: with the curve written as
s(T) = s₀ + Σⱼ Δⱼ·max(0, T − Tⱼ) (Δⱼ the slope change at knot Tⱼ), each max(0, z) becomes
½(z + √(z² + w²)), w = :attr:`SolverSettings.smoothing_K`.  The rounded term exceeds the exact
one by at most w/2, so the strain error is at most (w/2)·Σⱼ|Δⱼ| and the curvature error at most
Σᵢ|aᵢ|·(w/2)·Σⱼ|Δⱼ| (aᵢ the curvature weight of quadrature node i) — reported as
:attr:`DutyCycleResult.smoothing_error_bound`.  Every result is then re-checked on the *exact*
piecewise-linear 12-mode model, with the duties realised by :meth:`Heater.segments`, and the band
margins are tightened by the measured error and the problem re-solved when the check fails.

All constraints are soft with non-negative slacks (an exact L1 penalty), so an unreachable band
still gives a solution; the slacks say which constraint cannot be met, and the result names it.
CasADi is imported only inside this module (and :mod:`controllers.mpc`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from plant import Plant, Scene, load_scene, radius_mm

from .actuators import Heater
from .closed_loop import chord_mm
from .design_model import ModalModel
from .feedforward import power_limit

__all__ = [
    "SLACK_NAMES",
    "DutyCycleResult",
    "DutyOCP",
    "GaitCheck",
    "OCPModel",
    "OCPSolution",
    "SolverSettings",
    "optimal_periodic_gait",
    "smooth_curvature",
    "verify_periodic_duties",
]

#: Order of the slack variables of :class:`DutyOCP` (all ≥ 0).
SLACK_NAMES = ("band_small_radius", "band_large_radius", "reach_small", "reach_large", "T_max")

Array = NDArray[np.float64]


@dataclass(frozen=True)
class SolverSettings:
    """Settings of the CasADi/IPOPT duty-cycle problem.

    Attributes
    ----------
    smoothing_K : float
        Width w of the kink rounding ½(z + √(z² + w²)) of the shrink curve [K]; 0 keeps the kinks
        sharp (not recommended: IPOPT stalls on them).
    n_modes : int
        Modes of the reduced OCP model (static correction always on) [-].
    quadrature_points : int
        Gauss points across the LCE in the OCP model [-].
    max_iter : int
        IPOPT iteration limit [-].
    tol : float
        IPOPT convergence tolerance (on the scaled problem) [-].
    acceptable_tol : float
        IPOPT "acceptable" tolerance [-].
    slack_weight : float
        L1 penalty per unit of normalised slack (curvature / κ_scale, temperature / 10 K) [-];
        large enough to be an exact penalty.
    move_weight : float
        Weight of the duty-move regulariser Σ(d_k − d_{k−1})² [-] (small; picks one optimum out of
        a flat family).
    warm_start : bool
        Start IPOPT from the previous primal/dual solution (when given one).
    slack_tolerance : float
        A normalised slack above this counts as a violated constraint [-].
    print_level : int
        IPOPT verbosity (0 silent).
    linear_solver : str
        IPOPT linear solver.
    """

    smoothing_K: float = 1.0
    n_modes: int = 4
    quadrature_points: int = 4
    max_iter: int = 500
    tol: float = 1e-8
    acceptable_tol: float = 1e-6
    slack_weight: float = 1e3
    move_weight: float = 1e-4
    warm_start: bool = True
    slack_tolerance: float = 1e-5
    print_level: int = 0
    linear_solver: str = "mumps"

    def ipopt_options(self, warm: bool) -> dict[str, Any]:
        """Options for ``casadi.nlpsol(..., "ipopt", options)``."""
        opts: dict[str, Any] = {
            "ipopt.print_level": self.print_level,
            "ipopt.max_iter": self.max_iter,
            "ipopt.tol": self.tol,
            "ipopt.acceptable_tol": self.acceptable_tol,
            "ipopt.linear_solver": self.linear_solver,
            "ipopt.sb": "yes",
            "print_time": False,
        }
        if warm:
            opts.update(
                {
                    "ipopt.warm_start_init_point": "yes",
                    "ipopt.warm_start_bound_push": 1e-6,
                    "ipopt.warm_start_mult_bound_push": 1e-6,
                    "ipopt.mu_init": 1e-4,
                }
            )
        return opts


# ----------------------------------------------------------------------------------------------
# the model in OCP form


@dataclass(frozen=True)
class OCPModel:
    """The numbers of a :class:`ModalModel` that the OCP needs.

    Attributes
    ----------
    rates : ndarray (n,)
        Modal decay rates μ [1/s].
    gain : ndarray (n,)
        Input gain per watt [K/(J)·…] (state units per W·s).
    c_profile, d_profile : ndarray (m, n), (m,)
        Rows of the heater plane and the profile points (temperature rise [K] per state, and the
        static-correction feedthrough [K/W]).
    c_nodes, d_nodes : ndarray (q, n), (q,)
        The same for the curvature quadrature nodes.
    ambient : float
        Design ambient [°C].
    kappa_weight : ndarray (q,)
        aᵢ = Eᵢ wᵢ (z_b − zᵢ) / D [1/m per unit eigenstrain]: κ = Σ aᵢ ε⁰ᵢ.
    groups : tuple
        Per layer with nodes: (node indices, s₀, knots Tⱼ [°C], slope changes Δⱼ [1/K],
        thermal expansion [1/K]); ε⁰ = −s(T) + α (T − ambient).
    """

    rates: Array
    gain: Array
    c_profile: Array
    d_profile: Array
    c_nodes: Array
    d_nodes: Array
    ambient: float
    kappa_weight: Array
    groups: tuple[tuple[NDArray[np.int64], float, Array, Array, float], ...]

    @classmethod
    def from_modal(cls, model: ModalModel) -> OCPModel:
        """Extract the OCP data from a modal model."""
        cmap = model.cmap
        sec = cmap.section
        kappa_weight = cmap.weights * (sec.neutral_axis - cmap.z) / sec.bending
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
        m = 1 + model.n_profile
        return cls(
            rates=np.asarray(model.rates, dtype=float),
            gain=np.asarray(model.gain_per_watt, dtype=float),
            c_profile=np.asarray(model.c[:m], dtype=float),
            d_profile=np.asarray(model.d[:m], dtype=float),
            c_nodes=np.asarray(model.c[m:], dtype=float),
            d_nodes=np.asarray(model.d[m:], dtype=float),
            ambient=float(model.ambient),
            kappa_weight=np.asarray(kappa_weight, dtype=float),
            groups=tuple(groups),
        )

    @property
    def n(self) -> int:
        """Number of modal states."""
        return int(self.rates.size)

    def smoothing_error_bound(self, width: float) -> float:
        """Upper bound of |κ_smooth − κ_exact| [1/m] for kink width ``width`` [K]."""
        bound = 0.0
        for idx, _s0, _knots, deltas, _alpha in self.groups:
            bound += (
                float(np.sum(np.abs(self.kappa_weight[idx])))
                * 0.5
                * width
                * float(np.sum(np.abs(deltas)))
            )
        return bound


def _curvature(
    om: OCPModel, temps: Any, width: float, sqrt: Callable[[Any], Any], dot: Callable[..., Any]
) -> Any:
    """κ [1/m] from node temperatures [°C] (numpy or CasADi, via ``sqrt`` and ``dot``)."""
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
    del dot
    return kappa


def smooth_curvature(model: ModalModel, temperatures: Array, width: float) -> Array:
    """The OCP's smoothed curvature [1/m] for node temperatures [°C], shape (..., q).

    Used to measure the smoothing error against ``model.cmap`` on a trajectory.
    """
    om = OCPModel.from_modal(model)
    temps = np.moveaxis(np.asarray(temperatures, dtype=float), -1, 0)
    return np.asarray(_curvature(om, temps, width, np.sqrt, np.dot), dtype=float)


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
        ``stats()['success']`` of IPOPT.
    status : str
        IPOPT return status.
    iterations : int
    solve_time_s : float
        Wall time of the solve [s].
    kappa : ndarray (2N,)
        Predicted (smoothed-model) curvature at the samples [1/m].
    T_max : ndarray (N,)
        Predicted maximum temperature at the switch-off instants [°C].
    x0 : ndarray (n,)
        Initial state used (the periodic one for a periodic problem).
    stats : dict
        Selected IPOPT statistics.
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


class DutyOCP:
    """The duty-cycle optimal control problem over ``n_slots`` slots, built once with CasADi.

    Multiple shooting: the modal state at every slot boundary is a (scaled) decision variable
    tied to the exact slot map by equality constraints, so the Jacobian and Hessian are sparse.
    Everything that changes between solves is a parameter (see :meth:`parameters`): initial
    state, heater capability, ambient offset, curvature band, sample mask of the band
    constraints, the samples that must reach each edge, temperature limit, tracking reference and
    weights.  The MPC builds one instance and re-solves it every slot with a shifted warm start.

    Samples are interleaved: index 2k is the switch-off instant of slot k (heater power at
    ``p_max`` as the feedthrough's left limit), 2k + 1 the end of slot k.  The temperature limit
    is imposed on the heater plane (the hottest point while heating) at the switch-off instants;
    the exact check covers the whole profile.

    Parameters
    ----------
    om : OCPModel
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
    power_scale : float
        Power [W] that sets the state scaling (the nominal capability).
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
    ) -> None:
        import casadi as ca

        self.om = om
        self.n_slots = int(n_slots)
        self.slot = float(slot)
        self.periodic = periodic
        self.n_small = int(n_small)
        self.n_large = int(n_large)
        self.settings = settings or SolverSettings()
        n, N = om.n, self.n_slots
        S = 2 * N
        sizes = {
            "x0": n,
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
        self._slices: dict[str, slice] = {}
        start = 0
        for key, size in sizes.items():
            self._slices[key] = slice(start, start + size)
            start += size
        self.n_params = start
        P = ca.SX.sym("p", self.n_params)

        def par(key: str) -> Any:
            return P[self._slices[key]]

        self.x_scale = np.maximum(np.abs(om.gain / om.rates) * power_scale, 1e-3)
        d = ca.SX.sym("d", N)
        s = ca.SX.sym("s", len(SLACK_NAMES))
        Xs = ca.SX.sym("X", n, N + 1)
        xsc = ca.DM(self.x_scale)
        rates = ca.DM(om.rates)
        p_max = par("p_max")
        offset = par("offset")
        eq = ca.DM(om.gain / om.rates) * p_max
        c_nodes, d_nodes = ca.DM(om.c_nodes), ca.DM(om.d_nodes)
        c_heat, d_heat = ca.DM(om.c_profile[0]).T, float(om.d_profile[0])
        amb = om.ambient + offset
        width = self.settings.smoothing_K
        dyn, kappas, theat = [], [], []
        for k in range(N):
            x = Xs[:, k] * xsc
            x_on = eq + (x - eq) * ca.exp(-rates * d[k] * self.slot)
            x_end = x_on * ca.exp(-rates * (1 - d[k]) * self.slot)
            dyn.append(x_end / xsc - Xs[:, k + 1])
            for xx, power in ((x_on, p_max), (x_end, 0.0)):
                temps = c_nodes @ xx + d_nodes * power + amb
                kappas.append(_curvature(om, temps, width, ca.sqrt, ca.dot))
            theat.append(c_heat @ x_on + d_heat * p_max + amb)
        if periodic:
            first = Xs[:, N] - Xs[:, 0]
        else:
            first = Xs[:, 0] - par("x0") / xsc
        kappa = ca.vertcat(*kappas)
        t_heat = ca.vertcat(*theat)
        ks = par("kappa_scale")
        mask = par("mask")
        e_small = ca.reshape(par("e_small"), S, self.n_small).T
        e_large = ca.reshape(par("e_large"), S, self.n_large).T
        g_eq = ca.vertcat(*dyn, first)
        g_in = ca.vertcat(
            mask * (kappa - par("kappa_hi")) / ks - s[0],
            mask * (par("kappa_lo") - kappa) / ks - s[1],
            (par("target_small") - e_small @ kappa) / ks - s[2],
            (e_large @ kappa - par("target_large")) / ks - s[3],
            (t_heat - par("t_limit")) / 10.0 - s[4],
        )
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
        self.n_w = int(w.shape[0])
        self.n_eq = int(g_eq.shape[0])
        self.n_g = int(g.shape[0])
        self._nlp = {"x": w, "p": P, "f": cost, "g": g}
        self._solvers: dict[bool, Any] = {}
        self._eval = ca.Function("duty_eval", [w, P], [kappa, t_heat, Xs[:, 0] * xsc])
        nsl = len(SLACK_NAMES)
        self.lbw = np.concatenate([np.zeros(N), np.zeros(nsl), np.full(n * (N + 1), -np.inf)])
        self.ubw = np.concatenate([np.ones(N), np.full(nsl, np.inf), np.full(n * (N + 1), np.inf)])
        self.lbg = np.concatenate([np.zeros(self.n_eq), np.full(self.n_g - self.n_eq, -np.inf)])
        self.ubg = np.zeros(self.n_g)

    def _solver(self, warm: bool) -> Any:
        """The IPOPT solver (cold or warm-start options), built on first use."""
        if warm not in self._solvers:
            import casadi as ca

            self._solvers[warm] = ca.nlpsol(
                f"duty_ocp_{'warm' if warm else 'cold'}",
                "ipopt",
                self._nlp,
                self.settings.ipopt_options(warm),
            )
        return self._solvers[warm]

    def initial_guess(self, duty: Array, x0: Array | None, p_max: float) -> Array:
        """Primal guess: ``duty`` and the states it gives from ``x0`` (periodic if None)."""
        om, N = self.om, self.n_slots
        duty = np.clip(np.asarray(duty, dtype=float), 0.0, 1.0)
        eq = om.gain / om.rates * p_max

        def run(x: Array) -> list[Array]:
            xs = [x]
            for dk in duty:
                x_on = eq + (x - eq) * np.exp(-om.rates * dk * self.slot)
                x = x_on * np.exp(-om.rates * (1 - dk) * self.slot)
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
        """Assemble the parameter vector.

        Parameters
        ----------
        p_max : float
            Heater capability [W].
        kappa_band : (float, float)
            Curvature band (low, high) [1/m] that every masked sample must respect.
        t_limit : float
            Never-exceed temperature [°C].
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

        ``guess`` is a primal guess (from :meth:`initial_guess`; default: a periodic 0.5-duty
        orbit); ``warm`` a previous solution whose multipliers seed IPOPT (its primal values are
        used when ``guess`` is None).  The caller shifts both when the horizon moves.
        """
        N = self.n_slots
        p_max = float(params[self._slices["p_max"]][0])
        x0 = None if self.periodic else params[self._slices["x0"]]
        use_warm = bool(warm is not None and self.settings.warm_start and warm.lam_g is not None)
        if guess is None:
            guess = (
                warm.w
                if warm is not None and warm.w is not None
                else self.initial_guess(np.full(N, 0.5), x0, p_max)
            )
        args: dict[str, Any] = {
            "x0": guess,
            "p": params,
            "lbx": self.lbw,
            "ubx": self.ubw,
            "lbg": self.lbg,
            "ubg": self.ubg,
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
            },
            lam_x=np.asarray(sol["lam_x"], dtype=float).ravel(),
            lam_g=np.asarray(sol["lam_g"], dtype=float).ravel(),
            w=w,
        )

    def shifted(self, sol: OCPSolution, steps: int = 1) -> OCPSolution:
        """``sol`` moved ``steps`` slots forward (last duty/state repeated): an MPC warm start."""
        N, n = self.n_slots, self.om.n
        nsl = len(SLACK_NAMES)
        assert sol.w is not None and sol.lam_x is not None and sol.lam_g is not None

        def shift_blocks(v: Array, head: int, width: int, count: int) -> Array:
            out = v.copy()
            block = v[head : head + width * count].reshape(count, width)
            moved = np.concatenate([block[steps:], np.repeat(block[-1:], steps, axis=0)])
            out[head : head + width * count] = moved.ravel()
            return out

        w = shift_blocks(shift_blocks(sol.w, 0, 1, N), N + nsl, n, N + 1)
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
            lam_x=lam_x,
            lam_g=lam_g,
            w=w,
        )


# ----------------------------------------------------------------------------------------------
# verification on the exact model


@dataclass(frozen=True)
class GaitCheck:
    """A duty sequence's periodic orbit on the exact (piecewise-linear, full-order) model.

    Attributes
    ----------
    min_radius_mm, max_radius_mm : float
        Orbit extremes [mm] over densely sampled PWM segments.
    peak_T_C : float
        Highest temperature anywhere [°C].
    energy_per_cycle_J : float
        [J].
    stride_mm : float
        Chord difference between the extremes [mm].
    speed_mm_s : float
        [mm/s].
    energy_per_mm_J : float
        [J/mm].
    period_s : float
        [s].
    smoothing_error : float
        Largest |κ_smooth − κ_exact| along the orbit [1/m].
    """

    min_radius_mm: float
    max_radius_mm: float
    peak_T_C: float
    energy_per_cycle_J: float
    stride_mm: float
    speed_mm_s: float
    energy_per_mm_J: float
    period_s: float
    smoothing_error: float


def verify_periodic_duties(
    model: ModalModel,
    duty: Array,
    slot: float,
    heater: Heater,
    strip_length: float,
    samples: int = 16,
    smoothing_K: float = 1.0,
) -> GaitCheck:
    """Periodic orbit of ``duty`` repeated, realised by ``heater.segments`` on ``model``.

    Parameters
    ----------
    model : ModalModel
        The exact verification model (e.g. 12 modes, 8 Gauss points).
    duty : ndarray
        Duties of one period [-].
    slot : float
        Slot length [s].
    heater : controllers.actuators.Heater
        Realises each duty as PWM segments.
    strip_length : float
        [m], for the stride.
    samples : int
        Samples per segment.
    smoothing_K : float
        Kink width used by the OCP [K], to measure the smoothing error on this orbit.
    """
    segments: list[tuple[float, float]] = []
    for dk in duty:
        segments.extend(heater.segments(float(dk), slot))
    x0 = model.periodic_start(segments)
    _, xs, ps = model.trajectory(x0, segments, samples, power_before=segments[-1][1])
    out = model.outputs(xs, ps)
    radii = radius_mm(out.curvature)
    lo, hi = float(np.min(radii)), float(np.max(radii))
    energy = float(sum(length * power for length, power in segments))
    stride = float(abs(chord_mm(hi, strip_length) - chord_mm(lo, strip_length)))
    period = float(len(duty) * slot)
    temps = model.temperatures(xs, ps)[:, 1 + model.n_profile :]
    smooth = smooth_curvature(model, temps, smoothing_K) if smoothing_K > 0 else out.curvature
    return GaitCheck(
        min_radius_mm=lo,
        max_radius_mm=hi,
        peak_T_C=float(np.max(out.T_max)),
        energy_per_cycle_J=energy,
        stride_mm=stride,
        speed_mm_s=stride / period,
        energy_per_mm_J=energy / stride if stride > 0 else math.inf,
        period_s=period,
        smoothing_error=float(np.max(np.abs(smooth - out.curvature))),
    )


# ----------------------------------------------------------------------------------------------
# the periodic optimal gait


@dataclass
class DutyCycleResult:
    """An optimal periodic gait and how it was checked.

    Attributes
    ----------
    success : bool
        IPOPT succeeded, every slack is below tolerance and the exact-model check passed.
    objective : str
        ``"energy"``, ``"rate"`` or ``"mix"``.
    duty : list of float
        Duty of each slot of one period [-].
    slot_s, period_s : float
        [s].
    band_mm : (float, float)
        Requested band [mm].
    check : GaitCheck or None
        The orbit on the exact model.
    binding : str or None
        The constraint that cannot be met (None on success).
    reason : str
        Human-readable summary.
    reachable_band_mm : (float, float) or None
        Reachable band under the same limits [mm] (from the static analysis) when infeasible.
    slacks : dict
        Normalised slacks of the final solve [-].
    smoothing_error_bound : float
        Bound of the OCP's curvature smoothing error [1/m].
    solve_time_s : float
        Wall time of all OCP solves [s].
    solves : int
        Number of OCP solves (hot-edge placement search, back-off re-solves, period search).
    ipopt : dict
        IPOPT statistics of the final solve.
    power_max, temperature_limit : float
        Limits used [W], [°C].
    kappa_ocp : list of float
        The OCP model's curvature at the 2N samples of the period [1/m] (a reference for MPC).
    model_bias : dict
        OCP-model minus exact curvature at the hot and cold extremes [1/m] and exact minus OCP
        peak temperature [K], as used in the final solve.
    """

    success: bool
    objective: str
    duty: list[float]
    slot_s: float
    period_s: float
    band_mm: tuple[float, float]
    check: GaitCheck | None
    binding: str | None
    reason: str
    reachable_band_mm: tuple[float, float] | None
    slacks: dict[str, float]
    smoothing_error_bound: float
    solve_time_s: float
    solves: int
    ipopt: dict[str, Any]
    power_max: float = 0.0
    temperature_limit: float = math.inf
    kappa_ocp: list[float] = field(default_factory=list)
    model_bias: dict[str, float] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready summary (inf/nan as None)."""

        def fin(v: float | None) -> float | None:
            return None if v is None or not math.isfinite(v) else float(v)

        c = self.check
        return {
            "success": self.success,
            "objective": self.objective,
            "period_s": self.period_s,
            "slot_s": self.slot_s,
            "duty": list(self.duty),
            "min_radius_mm": fin(c.min_radius_mm) if c else None,
            "max_radius_mm": fin(c.max_radius_mm) if c else None,
            "peak_T_C": fin(c.peak_T_C) if c else None,
            "energy_per_cycle_J": fin(c.energy_per_cycle_J) if c else None,
            "energy_per_mm_J": fin(c.energy_per_mm_J) if c else None,
            "speed_mm_s": fin(c.speed_mm_s) if c else None,
            "solve_time_s": self.solve_time_s,
            "binding": self.binding,
            "reason": self.reason,
            "reachable_band_mm": (
                [fin(v) for v in self.reachable_band_mm] if self.reachable_band_mm else None
            ),
            "slacks": dict(self.slacks),
            "smoothing_error_bound_per_m": self.smoothing_error_bound,
            "smoothing_error_per_m": fin(c.smoothing_error) if c else None,
            "ipopt": dict(self.ipopt),
        }


def _scene_and_model(
    model_or_scene: ModalModel | Plant | Scene | str | Mapping[str, Any],
) -> tuple[Scene, ModalModel]:
    if isinstance(model_or_scene, ModalModel):
        return model_or_scene.plant.scene, model_or_scene
    if isinstance(model_or_scene, Plant):
        return model_or_scene.scene, ModalModel(model_or_scene)
    scene = load_scene(model_or_scene)
    return scene, ModalModel(Plant.build(scene, n_modes=12, quadrature_points=8))


_BINDING_TEXT = {
    "band_small_radius": "the band's small-radius edge (too much curvature somewhere)",
    "band_large_radius": "the band's large-radius edge (the strip relaxes too far)",
    "reach_small": "reaching the small-radius edge",
    "reach_large": "reaching the large-radius edge (cooling within the period)",
    "T_max": "the temperature limit",
}


def _classify(
    slacks: dict[str, float],
    tol: float,
    duty: Array,
    t_peak: float,
    t_limit: float,
    band: tuple[float, float],
    p_max: float,
    period: float,
) -> tuple[str | None, str]:
    """The binding constraint and a sentence saying why."""
    worst = max(slacks, key=lambda k: slacks[k])
    if slacks[worst] <= tol:
        return None, "all constraints met"
    if worst == "reach_small" or (worst == "band_large_radius" and slacks["reach_small"] > tol):
        limiter = (
            "the temperature limit"
            if t_peak >= t_limit - 0.5
            else "the heater capability P_max"
            if float(np.max(duty)) > 0.98
            else "the gait period"
        )
        return "reach_small", (
            f"the band's small-radius edge {band[0]:g} mm needs more curvature than "
            f"{p_max:.4g} W can give within {t_limit:g} °C ({limiter} binds)"
        )
    if worst == "reach_large":
        return "reach_large", (
            f"the strip cannot cool from {band[0]:g} mm to {band[1]:g} mm within {period:g} s"
        )
    return worst, f"{_BINDING_TEXT[worst]} cannot be met (slack {slacks[worst]:.3g})"


def _static_reach(model: ModalModel, p_max: float, t_limit: float) -> tuple[float, str | None]:
    """Steady radius [mm] at the usable power limit and which limit sets it."""
    p_lim = power_limit(model, p_max, t_limit if math.isfinite(t_limit) else None)
    steady = float(radius_mm(model.outputs(model.steady_state(p_lim), p_lim).curvature)[0])
    return steady, ("heater capability P_max" if p_lim >= p_max else "temperature limit")


def optimal_periodic_gait(
    model_or_scene: ModalModel | Plant | Scene | str | Mapping[str, Any],
    band_mm: tuple[float, float] | None = None,
    *,
    objective: str = "energy",
    slot: float | None = None,
    period: float | None = None,
    power_max: float | None = None,
    temperature_limit: float | None = None,
    strip_length: float | None = None,
    edge_tolerance: float = 0.02,
    edge_target: float = 0.004,
    inner_margin: float = 0.001,
    rate_weight: float = 0.5,
    settings: SolverSettings | None = None,
    max_backoff: int = 4,
) -> DutyCycleResult:
    """Optimal periodic duty sequence (a limit-cycle gait) that spans ``band_mm``.

    The OCP is solved on a reduced model (``settings.n_modes`` modes + static correction,
    ``settings.quadrature_points`` Gauss points, smoothed kinks); the phase is fixed by putting
    the large-radius edge at t = 0 (= the period end); the instant of the small-radius edge is
    searched over the switch-off samples.  The result is re-checked on the exact model of
    ``model_or_scene`` (PWM segments from :meth:`Heater.segments`), and the band is tightened by
    the measured error and the OCP re-solved until the check passes.

    Parameters
    ----------
    model_or_scene : ModalModel, Plant, Scene, str or dict
        The exact verification model, or a scene (then 12 modes, 8 Gauss points).
    band_mm : (float, float), optional
        Radius band [mm] (default: the scene's ``control.band_mm``).
    objective : {"energy", "rate", "mix"}
        Minimum energy per cycle at the given period; the shortest whole number of slots that
        still spans the band (ties broken by energy); or the minimum of
        (1 − rate_weight)·E/E_ref + rate_weight·T/T_ref over the feasible periods.
    slot : float, optional
        Slot length [s] (default: the scene's PWM period, else 0.5 s).
    period : float, optional
        Gait period [s] for ``"energy"`` (default: the scene's), a whole number of slots; the
        upper end of the search for ``"rate"``/``"mix"``.
    power_max : float, optional
        Heater capability [W] (default: the scene's).
    temperature_limit : float, optional
        [°C] (default: the scene's, else none).
    strip_length : float, optional
        [m] (default: the scene's, else 17 mm).
    edge_tolerance : float
        Each period must reach within this fraction of both edges [-].
    edge_target : float
        The OCP asks each edge to be reached within this fraction [-] (< ``edge_tolerance``).
    inner_margin : float
        Back-off of the band constraints inside the OCP [-] (relative, in radius).
    rate_weight : float
        Weight of the period in ``"mix"`` [-].
    settings : SolverSettings, optional
    max_backoff : int
        Re-solves with tightened margins if the exact check fails.

    Returns
    -------
    DutyCycleResult
        Never raises for an unreachable band: ``success`` is False and ``binding``/``reason``
        name the constraint that cannot be met.
    """
    if objective not in ("energy", "rate", "mix"):
        raise ValueError(f"objective must be 'energy', 'rate' or 'mix', got {objective!r}")
    settings = settings or SolverSettings()
    scene, model = _scene_and_model(model_or_scene)
    ctrl = scene.control
    band = band_mm if band_mm is not None else (ctrl.band_mm if ctrl else None)
    if band is None or not 0 < band[0] < band[1]:
        raise ValueError(f"band_mm needs 0 < low < high, got {band!r}")
    band = (float(band[0]), float(band[1]))
    if slot is None:
        slot = ctrl.pwm_period if ctrl and ctrl.pwm_period else 0.5
    if period is None:
        period = ctrl.period if ctrl and ctrl.period else 25.0
    if power_max is None:
        power_max = ctrl.power_max if ctrl and ctrl.power_max else scene.heater.power
    if temperature_limit is None:
        temperature_limit = (
            ctrl.temperature_limit if ctrl and ctrl.temperature_limit is not None else math.inf
        )
    if strip_length is None:
        strip_length = ctrl.strip_length if ctrl and ctrl.strip_length else 17e-3
    n_slots = round(period / slot)
    if n_slots < 4 or abs(n_slots * slot - period) > 1e-9 * period:
        raise ValueError(f"period {period:g} s must be a whole number (>= 4) of {slot:g} s slots")
    heater = Heater(power_max, slot)
    reduced = ModalModel(
        Plant.build(scene, n_modes=settings.n_modes, quadrature_points=settings.quadrature_points)
    )
    om = OCPModel.from_modal(reduced)
    bound = om.smoothing_error_bound(settings.smoothing_K)
    t_limit = float(temperature_limit) if math.isfinite(temperature_limit) else 1e4
    steady_r, limiter = _static_reach(model, power_max, temperature_limit)
    totals = {"time": 0.0, "solves": 0}

    def attempt(n: int) -> tuple[OCPSolution, GaitCheck, dict[str, float]]:
        return _solve_periodic(
            om, model, n, slot, heater, band, power_max, t_limit, strip_length,
            edge_target, inner_margin, settings, max_backoff, totals,
        )  # fmt: skip

    def feasible(sol: OCPSolution, chk: GaitCheck) -> bool:
        return (
            sol.success
            and max(sol.slacks.values()) <= settings.slack_tolerance
            and _check_ok(chk, band, edge_tolerance, temperature_limit)
        )

    best: tuple[OCPSolution, GaitCheck, int] | None = None
    biases: dict[int, dict[str, float]] = {}
    if objective == "energy":
        sol, chk, biases[n_slots] = attempt(n_slots)
        best = (sol, chk, n_slots)
    else:
        # shortest feasible period by bisection on the number of slots
        sol, chk, biases[n_slots] = attempt(n_slots)
        candidates: dict[int, tuple[OCPSolution, GaitCheck]] = {n_slots: (sol, chk)}
        if feasible(sol, chk):
            lo, hi = 3, n_slots  # lo infeasible (assumed), hi feasible
            while hi - lo > 1:
                mid = (lo + hi) // 2
                s_mid, c_mid, biases[mid] = attempt(mid)
                candidates[mid] = (s_mid, c_mid)
                if feasible(s_mid, c_mid):
                    hi = mid
                else:
                    lo = mid
            if objective == "rate":
                best = (*candidates[hi], hi)
            else:
                e_ref = max(c.energy_per_cycle_J for _, c in candidates.values())
                scored = [
                    (
                        (1 - rate_weight) * c.energy_per_cycle_J / e_ref
                        + rate_weight * k / n_slots,
                        k,
                    )
                    for k, (s, c) in candidates.items()
                    if feasible(s, c)
                ]
                k_best = min(scored)[1]
                best = (*candidates[k_best], k_best)
        else:
            best = (sol, chk, n_slots)
    sol, chk, n_best = best
    ok = feasible(sol, chk)
    binding, reason = _classify(
        sol.slacks,
        settings.slack_tolerance,
        sol.duty,
        chk.peak_T_C,
        temperature_limit,
        band,
        power_max,
        n_best * slot,
    )
    reachable: tuple[float, float] | None = None
    if steady_r >= band[0]:
        binding = "reach_small"
        reason = (
            f"the band's small-radius edge {band[0]:g} mm needs more curvature than "
            f"{power_max:.4g} W can give within {temperature_limit:g} °C ({limiter} binds; "
            f"steady radius at the limit {steady_r:.4g} mm)"
        )
        reachable = (steady_r, band[1])
        ok = False
    elif not ok and binding is None:
        binding = "exact_model_check"
        reason = (
            "the OCP solution fails the exact-model check "
            f"(radius {chk.min_radius_mm:.4g}–{chk.max_radius_mm:.4g} mm, "
            f"peak {chk.peak_T_C:.1f} °C; IPOPT: {sol.status})"
        )
    elif not sol.success and binding is None:
        binding = "solver"
        reason = f"IPOPT did not converge: {sol.status}"
    if not ok and reachable is None:
        reachable = (max(steady_r, chk.min_radius_mm), chk.max_radius_mm)
    return DutyCycleResult(
        success=ok,
        objective=objective,
        duty=[float(v) for v in sol.duty],
        slot_s=float(slot),
        period_s=float(n_best * slot),
        band_mm=band,
        check=chk,
        binding=None if ok else binding,
        reason="all constraints met on the exact model" if ok else reason,
        reachable_band_mm=None if ok else reachable,
        slacks=dict(sol.slacks),
        smoothing_error_bound=bound,
        solve_time_s=float(totals["time"]),
        solves=int(totals["solves"]),
        ipopt=dict(sol.stats),
        power_max=float(power_max),
        temperature_limit=float(temperature_limit),
        kappa_ocp=[float(v) for v in sol.kappa],
        model_bias=dict(biases.get(n_best, {})),
    )


def _check_ok(chk: GaitCheck, band: tuple[float, float], tol: float, t_limit: float) -> bool:
    return (
        chk.min_radius_mm >= band[0] * (1 - 1e-9)
        and chk.max_radius_mm <= band[1] * (1 + 1e-9)
        and chk.min_radius_mm <= band[0] * (1 + tol)
        and chk.max_radius_mm >= band[1] * (1 - tol)
        and chk.peak_T_C <= t_limit
    )


def _solve_periodic(
    om: OCPModel,
    model: ModalModel,
    n: int,
    slot: float,
    heater: Heater,
    band: tuple[float, float],
    p_max: float,
    t_limit: float,
    strip_length: float,
    edge_target: float,
    inner_margin: float,
    settings: SolverSettings,
    max_backoff: int,
    totals: dict[str, float],
) -> tuple[OCPSolution, GaitCheck, dict[str, float]]:
    """Periodic OCP at ``n`` slots: small-edge placement search, then exact-model correction.

    The correction ("modifier") step measures, at the current solution, how far the OCP model's
    extremes (smoothed kinks, reduced order, two samples per slot) are from the exact model's,
    and shifts the OCP's bounds by that bias; repeated until the exact orbit is in the band.
    """
    ocp = DutyOCP(om, n, slot, periodic=True, settings=settings, power_scale=p_max)
    aim = (band[0] * (1 + inner_margin), band[1] * (1 - inner_margin))
    reach = (band[0] * (1 + edge_target), band[1] * (1 - edge_target))
    # OCP minus exact curvature at the hot / cold extreme [1/m]; exact minus OCP peak T [K]
    bias = {"hot": 0.0, "cold": 0.0, "T": 0.0}

    def solve(row: int, guess_duty: Array) -> OCPSolution:
        params = ocp.parameters(
            p_max=p_max,
            kappa_band=(1e3 / aim[1] + bias["cold"], 1e3 / aim[0] + bias["hot"]),
            t_limit=t_limit - 0.1 - bias["T"],
            small_rows=[row],
            small_targets=[1e3 / reach[0] + bias["hot"]],
            large_rows=[2 * n - 1],
            large_targets=[1e3 / reach[1] + bias["cold"]],
        )
        sol = ocp.solve(params, ocp.initial_guess(guess_duty, None, p_max))
        totals["time"] += sol.solve_time_s
        totals["solves"] += 1
        return sol

    # the small edge at the switch-off of slot j (sample 2j): coarse scan, then refine
    first_guess = np.where(np.arange(n) < 0.7 * n, 0.6, 0.0)
    coarse = sorted({max(1, min(n - 2, round(f * n))) for f in np.linspace(0.2, 0.95, 6)})
    results: dict[int, OCPSolution] = {j: solve(2 * j, first_guess) for j in coarse}
    j_best = min(results, key=lambda j: results[j].objective)
    step = max(1, (coarse[1] - coarse[0]) // 2) if len(coarse) > 1 else 1
    while step >= 1:
        for j in (j_best - step, j_best + step):
            if 1 <= j <= n - 2 and j not in results:
                results[j] = solve(2 * j, results[j_best].duty)
        j_new = min(results, key=lambda j: results[j].objective)
        if j_new == j_best:
            step //= 2
        j_best = j_new
    sol = results[j_best]
    chk = verify_periodic_duties(
        model, sol.duty, slot, heater, strip_length, smoothing_K=settings.smoothing_K
    )
    for _ in range(max_backoff):
        inside = (
            band[0] <= chk.min_radius_mm <= band[0] * (1 + 2 * edge_target)
            and band[1] * (1 - 2 * edge_target) <= chk.max_radius_mm <= band[1]
            and chk.peak_T_C <= t_limit
        )
        if inside or max(sol.slacks.values()) > settings.slack_tolerance:
            break
        bias["hot"] = float(np.max(sol.kappa)) - 1e3 / chk.min_radius_mm
        bias["cold"] = float(np.min(sol.kappa)) - 1e3 / chk.max_radius_mm
        bias["T"] = max(0.0, chk.peak_T_C - float(np.max(sol.T_max)))
        sol = solve(2 * j_best, sol.duty)
        chk = verify_periodic_duties(
            model, sol.duty, slot, heater, strip_length, smoothing_K=settings.smoothing_K
        )
    return sol, chk, bias
