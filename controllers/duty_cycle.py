"""The optimal periodic gait: the period search over the duty-cycle OCP, checked on the exact model.

:func:`optimal_periodic_gait` solves the periodic duty OCP of :mod:`controllers.ocp` on a reduced,
kink-smoothed model (the smoothing and its error bound: :class:`~controllers.ocp.OCPModel`,
docs/optimal.md), searches the instant of the small-radius edge and, for the ``"rate"`` and
``"mix"`` objectives, the period; then every result is re-checked on the *exact*
piecewise-linear 12-mode model, with the duties realised by :meth:`Heater.segments`
(:func:`~controllers.orbit.verify_periodic_duties`), and the band margins are tightened by the
measured error and the problem re-solved when the check fails.

The control goal (band, period, heater capability and PWM period, temperature limit, strip
length) is one :class:`~controllers.goal.GaitSpec`; ``pwm_period = 0`` is a continuous heater
here as everywhere.  An unreachable band still gives a result: the OCP's soft constraints say
which constraint cannot be met, and the result names it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from plant import Plant, Scene, finite_or_none, load_scene, radius_mm

from .actuators import Heater
from .design_model import ModalModel
from .feedforward import power_limit, steady_radius_text
from .goal import DEFAULT_PWM_PERIOD, GaitSpec
from .ocp import DutyOCP, OCPModel, OCPSolution, SolverSettings
from .orbit import GaitCheck, verify_periodic_duties

__all__ = ["DutyCycleResult", "optimal_periodic_gait"]

Array = NDArray[np.float64]


# ----------------------------------------------------------------------------------------------
# the periodic optimal gait


@dataclass
class DutyCycleResult:
    """An optimal periodic gait and how it was checked.

    Attributes
    ----------
    success : bool
        The OCP solver succeeded, every slack is below tolerance and the exact-model check
        passed.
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
        Reachable band under the same limits [mm] (from the static analysis) when infeasible;
        always low ≤ high, high = inf (JSON null) when only the small-radius edge is bounded.
    slacks : dict
        Normalised slacks of the final solve [-].
    smoothing_error_bound : float
        Bound of the OCP's curvature smoothing error [1/m].
    solve_time_s : float
        Wall time of all OCP solves [s].
    solves : int
        Number of OCP solves (hot-edge placement search, back-off re-solves, period search).
    ipopt : dict
        Solver statistics of the final solve (the name is historical: ``stats["solver"]`` says
        whether the SQP or IPOPT gave it).
    power_max, temperature_limit : float
        Limits used [W], [°C].
    pwm_period : float
        PWM period of the heater the duties are for [s] (0: continuous power).
    kappa_ocp : list of float
        The OCP model's bending curvature at the 2N samples of the period [1/m] (a reference
        for MPC; the plant's curvature times :attr:`~controllers.ocp.OCPModel.orientation`).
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
    pwm_period: float = DEFAULT_PWM_PERIOD
    kappa_ocp: list[float] = field(default_factory=list)
    model_bias: dict[str, float] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready summary (inf/nan as None, :func:`plant.finite_or_none`).

        Returns
        -------
        dict
            ``success``, ``objective``, ``period_s`` [s], ``slot_s`` [s], ``duty`` [-], radii
            [mm], ``peak_T_C`` [°C], energies [J], ``speed_mm_s`` [mm/s], ``solve_time_s`` [s],
            and further keys.
        """
        fin = finite_or_none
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
    """The scene and the exact verification model (a scene: 12 modes, 8 Gauss points)."""
    if isinstance(model_or_scene, ModalModel):
        return model_or_scene.plant.scene, model_or_scene
    if isinstance(model_or_scene, Plant):
        return model_or_scene.scene, ModalModel(model_or_scene)
    scene = load_scene(model_or_scene)
    return scene, ModalModel(Plant.build(scene, n_modes=12, quadrature_points=8))


@dataclass
class _GaitSearch:
    """One periodic-gait design problem: the OCP at a given period and its exact-model check.

    ``t_limit`` is the never-exceed temperature [°C] (``inf``: none); ``solve_time_s`` and
    ``solves`` add up every OCP solve.
    """

    om: OCPModel
    model: ModalModel
    spec: GaitSpec
    heater: Heater
    band: tuple[float, float]
    edge_tolerance: float
    edge_target: float
    inner_margin: float
    settings: SolverSettings
    max_backoff: int
    solve_time_s: float = 0.0
    solves: int = 0
    biases: dict[int, dict[str, float]] = field(default_factory=dict)

    @property
    def slot(self) -> float:
        """Decision slot [s]."""
        return self.spec.slot

    def feasible(self, sol: OCPSolution, chk: GaitCheck) -> bool:
        """The solver succeeded, no slack above tolerance and the exact orbit spans the band."""
        return (
            sol.success
            and max(sol.slacks.values()) <= self.settings.slack_tolerance
            and _check_ok(chk, self.band, self.edge_tolerance, self.spec.temperature_limit)
        )

    def check(self, duty: Array) -> GaitCheck:
        """The periodic orbit of ``duty`` [-] on the exact model."""
        return verify_periodic_duties(
            self.model, duty, self.slot, self.heater, self.spec.strip_length,
            smoothing_K=self.settings.smoothing_K,
        )  # fmt: skip

    def attempt(self, n: int) -> tuple[OCPSolution, GaitCheck]:
        """Periodic OCP at ``n`` slots: small-edge placement search, then exact-model correction.

        The correction ("modifier") step measures, at the current solution, how far the OCP
        model's extremes (smoothed kinks, reduced order, two samples per slot) are from the
        exact model's, and shifts the OCP's bounds by that bias; repeated until the exact orbit
        is in the band.  The final bias is kept in :attr:`biases`.
        """
        ocp = DutyOCP(
            self.om, n, self.slot, periodic=True, settings=self.settings,
            power_scale=self.spec.power_max, continuous=self.heater.pwm_period == 0.0,
        )  # fmt: skip
        # OCP minus exact curvature at the hot / cold extreme [1/m]; exact minus OCP peak T [K]
        bias = {"hot": 0.0, "cold": 0.0, "T": 0.0}
        row, sol = self._place_small_edge(ocp, bias)
        chk = self.check(sol.duty)
        band, t_limit, target = self.band, self.spec.temperature_limit, self.edge_target
        for _ in range(self.max_backoff):
            inside = (
                band[0] <= chk.min_radius_mm <= band[0] * (1 + 2 * target)
                and band[1] * (1 - 2 * target) <= chk.max_radius_mm <= band[1]
                and chk.peak_T_C <= t_limit
            )
            if inside or max(sol.slacks.values()) > self.settings.slack_tolerance:
                break
            bias["hot"] = float(np.max(sol.kappa)) - 1e3 / chk.min_radius_mm
            bias["cold"] = float(np.min(sol.kappa)) - 1e3 / chk.max_radius_mm
            bias["T"] = max(0.0, chk.peak_T_C - float(np.max(sol.T_max)))
            sol = self._solve(ocp, bias, row, _first_guess(n))
            chk = self.check(sol.duty)
        self.biases[n] = bias
        return sol, chk

    def _solve(self, ocp: DutyOCP, bias: dict[str, float], row: int, guess: Array) -> OCPSolution:
        """One periodic solve with the small edge at sample ``row`` and the model ``bias``."""
        band, n = self.band, ocp.n_slots
        aim = (band[0] * (1 + self.inner_margin), band[1] * (1 - self.inner_margin))
        reach = (band[0] * (1 + self.edge_target), band[1] * (1 - self.edge_target))
        p_max = self.spec.power_max
        params = ocp.parameters(
            p_max=p_max,
            kappa_band=(1e3 / aim[1] + bias["cold"], 1e3 / aim[0] + bias["hot"]),
            t_limit=self.spec.temperature_limit - 0.1 - bias["T"],
            small_rows=[row],
            small_targets=[1e3 / reach[0] + bias["hot"]],
            large_rows=[2 * n - 1],
            large_targets=[1e3 / reach[1] + bias["cold"]],
        )
        sol = ocp.solve(params, ocp.initial_guess(guess, None, p_max))
        self.solve_time_s += sol.solve_time_s
        self.solves += 1
        return sol

    def _place_small_edge(self, ocp: DutyOCP, bias: dict[str, float]) -> tuple[int, OCPSolution]:
        """Best small-edge sample 2j (the hot sample of slot j): coarse scan, then refine."""
        n = ocp.n_slots
        first_guess = _first_guess(n)
        coarse = sorted({max(1, min(n - 2, round(f * n))) for f in np.linspace(0.2, 0.95, 6)})
        results = {j: self._solve(ocp, bias, 2 * j, first_guess) for j in coarse}
        j_best = _tie_broken_best(results, n)
        step = max(1, (coarse[1] - coarse[0]) // 2) if len(coarse) > 1 else 1
        while step >= 1:
            for j in (j_best - step, j_best + step):
                if 1 <= j <= n - 2 and j not in results:
                    results[j] = self._solve(ocp, bias, 2 * j, first_guess)
            j_new = _tie_broken_best(results, n)
            if j_new == j_best:
                step //= 2
            j_best = j_new
        return 2 * j_best, results[j_best]

    def best_period(
        self, objective: str, n_slots: int, rate_weight: float
    ) -> tuple[OCPSolution, GaitCheck, int]:
        """The design at ``n_slots`` (``"energy"``) or the period search (``"rate"``, ``"mix"``).

        ``"rate"``: the shortest feasible whole number of slots, by bisection below ``n_slots``;
        ``"mix"``: the minimum of (1 − w)·E/E_ref + w·n/n_slots over the periods tried.
        """
        sol, chk = self.attempt(n_slots)
        if objective == "energy" or not self.feasible(sol, chk):
            return sol, chk, n_slots
        candidates: dict[int, tuple[OCPSolution, GaitCheck]] = {n_slots: (sol, chk)}
        lo, hi = 3, n_slots  # lo infeasible (assumed), hi feasible
        while hi - lo > 1:
            mid = (lo + hi) // 2
            candidates[mid] = self.attempt(mid)
            if self.feasible(*candidates[mid]):
                hi = mid
            else:
                lo = mid
        if objective == "rate":
            return (*candidates[hi], hi)
        e_ref = max(c.energy_per_cycle_J for _, c in candidates.values())
        scored = [
            ((1 - rate_weight) * c.energy_per_cycle_J / e_ref + rate_weight * k / n_slots, k)
            for k, (s, c) in candidates.items()
            if self.feasible(s, c)
        ]
        k_best = min(scored)[1]
        return (*candidates[k_best], k_best)


def _first_guess(n_slots: int) -> Array:
    """The duties [-] every periodic solve starts from: 0.6 over the first 70 % of the period.

    Every placement and back-off solve starts here rather than from a neighbour's solution:
    warm-started from one, the Gauss–Newton SQP stops on nearby stationary points up to 1.3e-4
    worse in objective (heating a slot too early), and the result would depend on the search's
    path.  From this guess each solve takes 6 SQP iterations on ``gait-default``.
    """
    return np.where(np.arange(n_slots) < 0.7 * n_slots, 0.6, 0.0)


#: Placements whose objective is within this of the best (relative) tie [-].
PLACEMENT_TIE = 1e-6

#: Tied placements are broken toward this fraction of the period [-] (the small-radius edge's
#: instant after the large-radius edge at the period's end).
PLACEMENT_PHASE = 0.3


def _tie_broken_best(results: Mapping[int, OCPSolution], n_slots: int) -> int:
    """The best slot of ``results``; ties (:data:`PLACEMENT_TIE`) go to :data:`PLACEMENT_PHASE`.

    The energy optimum is flat in the small edge's placement over most of the period (the
    strip holds near the large-radius edge, and where the heating pulse sits in that hold is a
    phase shift of the same orbit): left to ``min``, the solver's last digits would pick the
    gait's phase.  Among the tied slots the one nearest PLACEMENT_PHASE · ``n_slots`` (the
    earlier on equal distance) is a deterministic choice, near where the IPOPT-designed gait
    had its small edge (slot 14 of 50 on ``gait-default``).
    """
    best = min(r.objective for r in results.values())
    tied = [j for j, r in results.items() if r.objective <= best + PLACEMENT_TIE * abs(best)]
    return min(tied, key=lambda j: (abs(j - PLACEMENT_PHASE * n_slots), j))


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
            f"{p_max:.4g} W can give {_limit_words(t_limit)} ({limiter} binds)"
        )
    if worst == "reach_large":
        return "reach_large", (
            f"the strip cannot cool from {band[0]:g} mm to {band[1]:g} mm within {period:g} s"
        )
    return worst, f"{_BINDING_TEXT[worst]} cannot be met (slack {slacks[worst]:.3g})"


def _limit_words(t_limit: float) -> str:
    """'within 120 °C', or 'with no temperature limit' for a scene without one (inf) [°C]."""
    return f"within {t_limit:g} °C" if math.isfinite(t_limit) else "with no temperature limit"


def _static_reach(model: ModalModel, p_max: float, t_limit: float) -> tuple[float, str | None]:
    """Steady radius [mm] at the usable power limit and which limit sets it."""
    p_lim = power_limit(model, p_max, t_limit if math.isfinite(t_limit) else None)
    steady = float(radius_mm(model.outputs(model.steady_state(p_lim), p_lim).curvature)[0])
    return steady, ("heater capability P_max" if p_lim >= p_max else "temperature limit")


def _check_ok(chk: GaitCheck, band: tuple[float, float], tol: float, t_limit: float) -> bool:
    """The exact orbit stays in ``band`` [mm], reaches both edges within ``tol`` [-], ≤ t_limit."""
    return (
        chk.min_radius_mm >= band[0] * (1 - 1e-9)
        and chk.max_radius_mm <= band[1] * (1 + 1e-9)
        and chk.min_radius_mm <= band[0] * (1 + tol)
        and chk.max_radius_mm >= band[1] * (1 - tol)
        and chk.peak_T_C <= t_limit
    )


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
    spec: GaitSpec | None = None,
) -> DutyCycleResult:
    """Optimal periodic duty sequence (a limit-cycle gait) that spans the goal's band.

    The OCP is solved on a reduced model (``settings.n_modes`` modes + static correction,
    ``settings.quadrature_points`` Gauss points, smoothed kinks); the phase is fixed by putting
    the large-radius edge at t = 0 (= the period end); the instant of the small-radius edge is
    searched over the hot samples.  The result is re-checked on the exact model of
    ``model_or_scene`` (heater segments from :meth:`Heater.segments`), and the band is tightened
    by the measured error and the OCP re-solved until the check passes.

    Parameters
    ----------
    model_or_scene : ModalModel, Plant, Scene, str or dict
        The exact verification model, or a scene (then 12 modes, 8 Gauss points).
    band_mm, period, power_max, temperature_limit, strip_length : optional
        Override the goal's band [mm], period [s] (for ``"energy"``, a whole number of slots;
        the upper end of the search for ``"rate"``/``"mix"``), heater capability [W],
        temperature limit [°C] (``inf``: none) and strip length [m].
    objective : {"energy", "rate", "mix"}
        Minimum energy per cycle at the given period; the shortest whole number of slots that
        still spans the band (ties broken by energy); or the minimum of
        (1 − rate_weight)·E/E_ref + rate_weight·T/T_ref over the feasible periods.
    slot : float, optional
        A PWM heater with this period [s], which is also the decision slot (sets the goal's
        ``pwm_period``; default: the goal's slot, :attr:`GaitSpec.slot`).
    edge_tolerance, edge_target : float
        Each period must reach within ``edge_tolerance`` of both edges [-]; the OCP asks for
        ``edge_target`` (smaller) [-].
    inner_margin : float
        Back-off of the band constraints inside the OCP [-] (relative, in radius).
    rate_weight : float
        Weight of the period in ``"mix"`` [-].
    settings : SolverSettings, optional
        OCP model and solver settings (default: ``SolverSettings()``, the condensed
        Gauss–Newton SQP with IPOPT as its fallback; ``method="ipopt"`` for IPOPT only).  Tied
        small-edge placements go to a stated phase (:func:`_tie_broken_best`).
    max_backoff : int
        Re-solves with tightened margins if the exact check fails.
    spec : GaitSpec, optional
        The control goal (default: ``GaitSpec.from_scene`` of the model's scene); the explicit
        keywords above override its fields.

    Returns
    -------
    DutyCycleResult
        Never raises for an unreachable band: ``success`` is False and ``binding``/``reason``
        name the constraint that cannot be met.  A reversed or non-positive ``band_mm`` is
        bad input, not an unreachable band: it raises the ``ValueError`` below.

    Raises
    ------
    ValueError
        An unknown ``objective``, a goal field out of range (``band_mm`` needs
        0 < low < high [mm], the message names it), no band, or a period that is not a whole
        number (≥ 4) of slots.
    """
    if objective not in ("energy", "rate", "mix"):
        raise ValueError(f"objective must be 'energy', 'rate' or 'mix', got {objective!r}")
    settings = settings or SolverSettings()
    scene, model = _scene_and_model(model_or_scene)
    spec = GaitSpec.resolve(
        scene, spec, band_mm=band_mm, period=period, power_max=power_max,
        temperature_limit=temperature_limit, strip_length=strip_length, pwm_period=slot,
    )  # fmt: skip
    band = spec.require_band()
    n_slots = round(spec.period / spec.slot)
    if n_slots < 4 or abs(n_slots * spec.slot - spec.period) > 1e-9 * spec.period:
        raise ValueError(
            f"period {spec.period:g} s must be a whole number (>= 4) of {spec.slot:g} s slots"
        )
    om = OCPModel.from_plant(settings.reduced_plant(scene))
    search = _GaitSearch(
        om, model, spec, spec.heater(), band, edge_tolerance, edge_target, inner_margin,
        settings, max_backoff,
    )  # fmt: skip
    return _design(search, objective, n_slots, rate_weight)


def _design(
    search: _GaitSearch, objective: str, n_slots: int, rate_weight: float
) -> DutyCycleResult:
    """Run the search (``n_slots`` per period at most) and report the best design."""
    spec, settings = search.spec, search.settings
    sol, chk, n_best = search.best_period(objective, n_slots, rate_weight)
    ok, binding, reason, reachable = _diagnose(
        search.model, spec, sol, chk, n_best, search.feasible(sol, chk), settings
    )
    return DutyCycleResult(
        success=ok,
        objective=objective,
        duty=[float(v) for v in sol.duty],
        slot_s=float(spec.slot),
        period_s=float(n_best * spec.slot),
        band_mm=search.band,
        check=chk,
        binding=binding,
        reason=reason,
        reachable_band_mm=reachable,
        slacks=dict(sol.slacks),
        smoothing_error_bound=search.om.smoothing_error_bound(settings.smoothing_K),
        solve_time_s=float(search.solve_time_s),
        solves=int(search.solves),
        ipopt=dict(sol.stats),
        power_max=float(spec.power_max),
        temperature_limit=float(spec.temperature_limit),
        pwm_period=float(spec.pwm_period),
        kappa_ocp=[float(v) for v in sol.kappa],
        model_bias=dict(search.biases.get(n_best, {})),
    )


def _diagnose(
    model: ModalModel,
    spec: GaitSpec,
    sol: OCPSolution,
    chk: GaitCheck,
    n_slots: int,
    feasible: bool,
    settings: SolverSettings,
) -> tuple[bool, str | None, str, tuple[float, float] | None]:
    """(success, binding constraint, reason, reachable band [mm]) of a design.

    A band whose small-radius edge lies beyond the steady radius at the usable power limit is
    unreachable whatever the OCP says; otherwise the largest slack names the binding constraint,
    or the exact-model check when no slack does.
    """
    band, p_max, t_limit = spec.require_band(), spec.power_max, spec.temperature_limit
    steady_r, limiter = _static_reach(model, p_max, t_limit)
    if steady_r >= band[0]:
        reason = (
            f"the band's small-radius edge {band[0]:g} mm needs more curvature than "
            f"{p_max:.4g} W can give {_limit_words(t_limit)} ({limiter} binds; "
            f"{steady_radius_text(steady_r)})"
        )
        # every radius above the steady one can be reached; the static analysis does not bound
        # the large-radius edge (inf, JSON null), and band[1] may lie below steady_r
        return False, "reach_small", reason, (steady_r, math.inf)
    if feasible:
        return True, None, "all constraints met on the exact model", None
    binding, reason = _classify(
        sol.slacks, settings.slack_tolerance, sol.duty, chk.peak_T_C, t_limit, band, p_max,
        n_slots * spec.slot,
    )  # fmt: skip
    if binding is None:
        binding = "exact_model_check"
        reason = (
            "the OCP solution fails the exact-model check "
            f"(radius {chk.min_radius_mm:.4g}–{chk.max_radius_mm:.4g} mm, "
            f"peak {chk.peak_T_C:.1f} °C; {sol.stats.get('solver', 'solver')}: {sol.status})"
        )
    low = max(steady_r, chk.min_radius_mm)
    return False, binding, reason, (low, max(low, chk.max_radius_mm))
