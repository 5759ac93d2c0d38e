"""Receding-horizon (MPC) gait control on the modal model, from the noisy heater temperature.

Every slot the controller

1. corrects its Kalman filter (:class:`~controllers.estimator.ModalKalmanFilter`, stationary gain
   from python-control on the 12-mode design model, with an offset state for ambient/bias) with
   the heater-plane reading;
2. re-solves the duty OCP of :mod:`controllers.ocp` over ``horizon`` slots from the
   estimated state (the slow modes of the design model; the reduced OCP model has the same modal
   basis), with per-step parameters: the estimated ambient offset less the learned bias of the
   current phase, the measured heater capability and the phase-locked reference — the curvature
   of the optimal periodic gait — with the learned offsets; the model's curvature at the
   reference's peak must reach it (a soft reach constraint), so the plan heats as long as a
   weaker or leakier strip needs instead of trading the peak against the tracking;
3. applies the first duty and predicts the filter over the PWM segments actually commanded.

The filter's gain is low (``model_error`` 1e-4: about 0.07 of each innovation reaches the
heater-temperature estimate).  The heater plane follows the duty within a slot, so the OCP corrects
any deviation of the estimate within a slot or two; with the default (high-gain) filter the
estimate is the last noisy reading and the 0.3 K sensor noise was passed to the strip's cold hold,
where 0.1 K is 0.4 mm of radius.  The low-gain estimate is smooth but lags a strip that differs
from the design; what that lag does to each phase of the gait repeats from cycle to cycle, and is
learned from the readings (the integral action on what is measured):

* **peak** (end of every period): the reading at the start of the hottest slot (chosen by the
  filter) plus the model's rise over its on-part, against its value on the nominal optimal orbit
  (:func:`~controllers.orbit.orbit_profile`) — the hot offset of the reference and band;
* **hold level** (end of every hold, just before the heating): the mean reading over the core of
  the cold hold (:func:`~controllers.orbit.hold_core`: without its first slots, where a strip
  that cools slower than the design is still cooling, and its last ones) — the cold offset;
* **hold shape** (same instant, iterative learning control): the reading at each slot of the
  hold and of the end of the cooling that leads into it, against the nominal orbit, smoothed over
  neighbouring slots and less the level error, is integrated (with a small leakage) into a
  per-slot *estimate bias* b_j ≥ 0 [K]: the OCP sees the state b_j colder than the filter says
  and the reference ahead shifted by the bias still to come.  The bias is one-sided: a slot that
  is too cold (a large radius: the band) is corrected, one that is too warm only unwinds it.

The temperature errors become (bending) curvature through the orbit's local d(curvature)/d(T)
(:func:`~controllers.orbit.kappa_per_kelvin`). The first updates use gain 1 (the first period and
the first hold, which follow the heating from ambient, are skipped), ``learning_gain`` /
``ilc_gain`` after.

The OCP tracks the reference curvature, with a small energy weight and the band (and the
temperature limit) as soft constraints after start-up. It is solved, warm-started from the previous
solution shifted one slot, by the condensed Gauss–Newton SQP on qpOASES
(:mod:`controllers.condensed_qp`: the dynamics are linear in the state, so the states are
eliminated); when that does not converge IPOPT solves the step (counted as ``ipopt_fallbacks``),
and when IPOPT fails as well (``stats()['success']`` False) the previous plan, shifted, is applied
instead and the failure is counted in ``info``. The design (:class:`MPCDesign`, fixed) and what is
learned while running (:class:`MPCState`) are kept apart.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from plant import Plant, Scene

from .actuators import Heater
from .design_model import ModalModel
from .duty_cycle import DutyCycleResult, optimal_periodic_gait
from .estimator import EstimatorSettings, ModalKalmanFilter
from .goal import GaitSpec
from .ocp import DutyOCP, OCPModel, OCPSolution, SolverSettings
from .orbit import hold_core, kappa_per_kelvin, orbit_hold, orbit_profile
from .orientation import bending_sign

__all__ = ["MPCController", "MPCDesign", "MPCSettings", "MPCState", "design_mpc"]

Array = NDArray[np.float64]
Mask = NDArray[np.bool_]


@dataclass(frozen=True)
class MPCSettings:
    """Settings of the receding-horizon controller.

    Attributes
    ----------
    horizon : int
        Prediction horizon in slots [-].
    w_track : float
        Weight of the mean squared normalised curvature tracking error [-].
    w_energy : float
        Weight of the normalised energy over the horizon [-].
    startup_s : float or None
        Time before which the band constraints are not imposed [s] (default: one gait period;
        the strip starts at ambient, outside the band).
    solver : SolverSettings
        OCP solver settings: by default the condensed Gauss–Newton SQP on qpOASES
        (``method="gauss-newton"``, IPOPT as its fallback); ``method="ipopt"`` for IPOPT only
        (iteration limit kept low: a warm-started step needs a few iterations); the SQP stops
        when its next step is predicted below tolerance (``gn_predicted_stop``).
    estimator : EstimatorSettings
        Noise model of the Kalman filter (default: a low gain, see the module docstring).
    learning_gain : float
        g of the integral laws on the measured peak and hold level once the start-up is over,
        in (0, 1] (pole 1 − g).
    learning_startup : int
        Number of deadbeat (g = 1) updates of each law before ``learning_gain`` is used; the
        first period and the first hold (heating from ambient) are not learned from.
    hold_fraction : float
        Slots whose nominal curvature lies within this fraction of the span above the minimum
        form the cold hold [-].
    max_offset : float
        Bound on each learned curvature offset as a fraction of the reference's span [-].
    cold_aim : float
        The hold target is moved so that the cold extreme aims this fraction inside the band's
        large-radius edge (the reference gait sits at the edge; sensor noise and mismatch
        transients move the hold's coldest slot above its mean) [-].
    hold_trim : (int, int)
        Slots at the start (right after the cooling) and at the end (right before the heating)
        of the nominal hold left out of the measured hold level [slots].
    ilc_gain : float
        Gain of the per-slot learning of the hold's shape once the start-up is over, in (0, 1].
    ilc_startup_gain : float
        Its gain for the first ``learning_startup`` holds learned from.
    ilc_width : int
        Width of the moving average over neighbouring learned slots applied to the per-slot
        errors (the Q-filter: sensor noise; odd) [slots].
    ilc_leak : float
        Fraction of the learned bias forgotten at each update (keeps the learning bounded where
        the duty cannot remove an error) [-].
    ilc_max_K : float
        Bound on the learned bias of a slot [K].
    ilc_lead : int
        Slots at the end of the cooling, before the nominal hold, that are learned as well (a
        strip that cools faster than the design undershoots there) [slots].
    cold_first : int
        Number of the first hold learned from (1: the one after the first heating) [-].
    reach_peak : bool
        Impose the reach constraint at the reference's peak sample.
    """

    horizon: int = 24
    w_track: float = 1.0
    w_energy: float = 0.02
    startup_s: float | None = None
    solver: SolverSettings = field(
        default_factory=lambda: SolverSettings(
            max_iter=60, tol=1e-6, acceptable_tol=1e-4, gn_predicted_stop=True
        )
    )
    estimator: EstimatorSettings = field(
        default_factory=lambda: EstimatorSettings(model_error=1e-4)
    )
    learning_gain: float = 0.3
    learning_startup: int = 2
    hold_fraction: float = 0.05
    max_offset: float = 0.25
    cold_aim: float = 0.03
    hold_trim: tuple[int, int] = (8, 2)
    ilc_gain: float = 0.3
    ilc_startup_gain: float = 1.0
    ilc_width: int = 3
    ilc_leak: float = 0.05
    ilc_max_K: float = 2.0
    ilc_lead: int = 3
    cold_first: int = 2
    reach_peak: bool = True


@dataclass(frozen=True)
class MPCDesign:
    """Everything the MPC decides before it runs (built by :func:`design_mpc`, never changed).

    Attributes
    ----------
    settings : MPCSettings
        The controller's settings.
    gait : DutyCycleResult
        The reference (optimal periodic gait, designed on the nominal model).
    ocp : DutyOCP
        The horizon problem (built once).
    heater : controllers.actuators.Heater
        The controller's view of the heater at the nominal capability (PWM or continuous).
    kappa_band : (float, float)
        Band in the OCP model's bending curvature [1/m] (model bias included).
    t_limit : float
        Temperature limit of the OCP [°C] (margin and model bias included; ``inf``: none).
    sample_time : float
        Decision slot [s].
    y_ref : ndarray (2,)
        (peak, hold level) heater temperature on the nominal optimal orbit, the hold target
        moved by the cold aim [°C].
    kappa_per_K : ndarray (2,)
        d(bending curvature)/d(heater T) at the (hot, cold) extreme [1/m/K], to turn the temperature
        errors into curvature offsets.
    hold_slots, core_slots, ilc_slots : ndarray of bool (slots per period,)
        Phases of the nominal cold hold, of its core (the hold level) and of the per-slot
        learning (the hold but its last slot, and the ``ilc_lead`` cooling slots before it).
    hold_T : ndarray (slots per period,)
        Nominal-orbit heater temperature at the start of each learned slot, moved by the cold
        aim (NaN elsewhere) [°C].
    learn_phase : int
        Phase (slot within the period) at which a hold is complete and learned from.
    """

    settings: MPCSettings
    gait: DutyCycleResult
    ocp: DutyOCP
    heater: Heater
    kappa_band: tuple[float, float]
    t_limit: float
    sample_time: float
    y_ref: Array
    kappa_per_K: Array
    hold_slots: Mask
    core_slots: Mask
    ilc_slots: Mask
    hold_T: Array
    learn_phase: int

    def __post_init__(self) -> None:
        for name in ("y_ref", "kappa_per_K", "hold_slots", "core_slots", "ilc_slots", "hold_T"):
            getattr(self, name).setflags(write=False)

    @property
    def period(self) -> float:
        """Gait period of the reference [s]."""
        return self.gait.period_s

    @property
    def offset_bound(self) -> float:
        """Bound on each learned curvature offset [1/m]."""
        ref = np.asarray(self.gait.kappa_ocp, dtype=float)
        return self.settings.max_offset * float(ref.max() - ref.min())


@dataclass
class MPCState:
    """What the MPC learns and remembers while it runs (:meth:`MPCController.reset` renews it).

    Attributes
    ----------
    power_max : float
        Measured heater capability [W] (:meth:`MPCController.set_power_max`).
    offsets : ndarray (2,)
        Learned (cold, hot) curvature offsets [1/m] added to the reference and the band.
    ilc : ndarray (slots per period,)
        Learned estimate bias of each phase (≥ 0: the strip is that much colder than the
        filter says) [K].
    readings, duties : ndarray (slots per period,)
        This period's reading [°C] and applied duty [-] at each phase (NaN: none yet).
    history : list of dict
        Per completed cycle: measured peak and last hold level, their targets, the offsets.
    cycle_starts : list of float
        Times at which gait cycles began [s].
    peak, peak_pred : float
        Measured and predicted heater temperature at this period's hottest switch-off [°C].
    last_hold : float
        Last measured hold level [°C].
    warm : OCPSolution or None
        The last solution shifted one slot (the next warm start).
    plan : ndarray or None
        The last plan's duties (the fallback when a solve fails).
    last_duty : float
        Duty applied in the previous slot [-].
    info : dict
        ``solves``, ``failures`` (no solver succeeded: previous plan used), ``fallbacks``
        (of those, the shifted previous plan applied), ``ipopt_fallbacks`` (the Gauss–Newton
        SQP did not converge and IPOPT solved the step), ``step_times_s`` (wall time of each
        step), ``max_slack``.
    """

    power_max: float
    offsets: Array
    ilc: Array
    readings: Array
    duties: Array
    history: list[dict[str, float]] = field(default_factory=list)
    cycle_starts: list[float] = field(default_factory=list)
    peak: float = -math.inf
    peak_pred: float = -math.inf
    last_hold: float = math.nan
    warm: OCPSolution | None = field(default=None, repr=False)
    plan: Array | None = field(default=None, repr=False)
    last_duty: float = 0.0
    info: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def start(cls, design: MPCDesign) -> MPCState:
        """The state at the start of a run: ambient, nothing learned, no warm start.

        Parameters
        ----------
        design : MPCDesign
            The fixed design.

        Returns
        -------
        MPCState
            Capability [W] from the design, zero offsets [K] and learning, no readings.
        """
        n = design.hold_slots.size
        return cls(
            power_max=design.heater.power_max,
            offsets=np.zeros(2),
            ilc=np.zeros(n),
            readings=np.full(n, np.nan),
            duties=np.full(n, np.nan),
            info={
                "solves": 0,
                "failures": 0,
                "fallbacks": 0,
                "ipopt_fallbacks": 0,
                "step_times_s": [],
                "max_slack": 0.0,
            },
        )


class MPCController:
    """MPC that keeps the strip on an optimal periodic gait (the Controller protocol).

    Build it with :func:`design_mpc`.  The design (:class:`MPCDesign`) is fixed; the filter's
    state and everything learned (:class:`MPCState`) start afresh at :meth:`reset`.

    Parameters
    ----------
    design : MPCDesign
        The fixed part.
    estimator : ModalKalmanFilter
        The state estimator (its gain is designed; its estimate is run-time state).
    name : str
        Label in reports.
    """

    def __init__(self, design: MPCDesign, estimator: ModalKalmanFilter, name: str = "mpc") -> None:
        self.design = design
        self.estimator = estimator
        self.name = name
        self.sample_time = design.sample_time
        self.state = MPCState.start(design)

    @property
    def gait(self) -> DutyCycleResult:
        """The reference gait (``design.gait``)."""
        return self.design.gait

    @property
    def settings(self) -> MPCSettings:
        """The controller's settings (``design.settings``)."""
        return self.design.settings

    @property
    def ocp(self) -> DutyOCP:
        """The horizon problem (``design.ocp``)."""
        return self.design.ocp

    @property
    def heater(self) -> Heater:
        """The heater at the nominal capability (``design.heater``)."""
        return self.design.heater

    @property
    def info(self) -> dict[str, Any]:
        """Solver counters and step-time statistics of the run (JSON-sized).

        ``solves``, ``failures``, ``fallbacks``, ``max_slack`` (from ``state.info``) and
        ``steps``, ``step_time_median_s``, ``step_time_p95_s``, ``step_time_max_s`` [s] (None
        before the first step); the raw per-step list is :attr:`step_times_s`.
        """
        times = np.asarray(self.step_times_s, dtype=float)
        out = {key: value for key, value in self.state.info.items() if key != "step_times_s"}
        stats = (np.median(times), np.percentile(times, 95), times.max()) if times.size else ()
        out["steps"] = int(times.size)
        for key, value in zip(("median", "p95", "max"), stats or (None,) * 3, strict=True):
            out[f"step_time_{key}_s"] = None if value is None else float(value)
        return out

    @property
    def step_times_s(self) -> list[float]:
        """Wall time of each step of the run [s] (``state.info["step_times_s"]``)."""
        times: list[float] = self.state.info["step_times_s"]
        return times

    @property
    def cycle_starts(self) -> list[float]:
        """Times at which gait cycles began [s] (the Controller protocol)."""
        return self.state.cycle_starts

    @cycle_starts.setter
    def cycle_starts(self, value: list[float]) -> None:
        self.state.cycle_starts = value

    @property
    def period(self) -> float:
        """Gait period of the reference [s]."""
        return self.design.period

    def reset(self) -> None:
        """Start from ambient, forget warm starts, learned offsets and counters."""
        self.estimator.reset()
        self.state = MPCState.start(self.design)

    def set_power_max(self, power_max: float) -> None:
        """Update the measured heater capability [W] used from the next step on.

        Parameters
        ----------
        power_max : float
            The heater capability [W] (> 0).

        Raises
        ------
        ValueError
            Naming ``power_max`` when not finite and > 0.
        """
        if not (math.isfinite(power_max) and power_max > 0):
            raise ValueError(f"power_max must be > 0 W, got {power_max!r}")
        self.state.power_max = float(power_max)

    def _reference(self, k0: int) -> tuple[Array, Array]:
        """Curvature reference [1/m] at the horizon's 2H samples and the gait's duties from k0."""
        d, s = self.design, self.state
        ref = np.asarray(d.gait.kappa_ocp, dtype=float)
        duty = np.asarray(d.gait.duty, dtype=float)
        H = d.ocp.n_slots
        samples = (2 * k0 + np.arange(2 * H)) % ref.size
        slots = (k0 + np.arange(H)) % duty.size
        # learned offsets: cold at the reference's minimum, hot at its maximum, linear between
        span = max(float(ref.max() - ref.min()), 1e-9)
        u = (ref[samples] - ref.min()) / span
        shifted = ref[samples] + s.offsets[0] * (1.0 - u) + s.offsets[1] * u
        if s.ilc.size == duty.size:
            # learned hold bias ahead, relative to the current one (which enters as an offset):
            # the reading at slot j is the end of slot j - 1 (sample 2j - 1); the bias also
            # applies to the switch-off of slot j (sample 2j)
            phase = ((samples + 1) // 2) % duty.size
            ahead = np.where(d.ilc_slots[phase], s.ilc[phase] - self._ilc_at(k0), 0.0)
            shifted = shifted + d.kappa_per_K[1] * ahead
        return shifted, duty[slots]

    def _ilc_at(self, k0: int) -> float:
        """Learned estimate bias at the phase of slot ``k0`` [K] (0 outside the hold)."""
        ilc = self.state.ilc
        return float(ilc[k0 % ilc.size]) if ilc.size else 0.0

    def _observe(self, k0: int, measurement: float | None) -> None:
        """Keep the reading of this slot (its phase within the period)."""
        readings = self.state.readings
        if readings.size and measurement is not None and math.isfinite(measurement):
            readings[k0 % readings.size] = float(measurement)

    def _smooth(self, err: Array) -> Array:
        """Moving average of ``err`` over ``ilc_width`` neighbouring learned slots [K].

        NaN-aware and cyclic (the hold wraps the period end); the window stops at the edges of
        the learned slots.
        """
        learned = self.design.ilc_slots
        n, r = err.size, self.design.settings.ilc_width // 2
        out = np.full(n, np.nan)
        for j in np.flatnonzero(learned):
            vals = [err[j]]
            for sign in (-1, 1):
                for i in range(1, r + 1):
                    m = (j + sign * i) % n
                    if not learned[m]:
                        break
                    vals.append(err[m])
            finite = [v for v in vals if math.isfinite(v)]
            if finite:
                out[j] = float(np.mean(finite))
        return out

    def _learn_shape(self, g: float) -> None:
        """Per-slot learning of the hold's shape (iterative learning control, gain ``g``).

        The reading at each learned slot (``design.ilc_slots``) is compared with the nominal
        orbit's heater temperature there (``design.hold_T``); the errors, smoothed over
        neighbouring slots and less their mean over the hold's core (the level is the cold
        offset's job), are integrated into the estimate bias ``state.ilc`` of the slots that
        are too cold.  The bias is one-sided (never below zero): a slot that is too warm only
        unwinds an earlier correction — a warm hold costs energy, not the band, and a strip that
        cools slower than the design cannot be cooled faster than with the heater off.  Readings
        right after a heated slot (the heating began earlier than on the nominal orbit) are not
        hold readings and are left out.
        """
        d, s = self.design, self.state
        prev = np.roll(s.duties, 1)
        held = prev[d.ilc_slots & np.isfinite(prev)]
        if held.size == 0:
            return
        heated = prev > 1.2 * float(np.median(held))
        err = self._smooth(np.where(d.ilc_slots & ~heated, s.readings - d.hold_T, np.nan))
        core = d.core_slots & np.isfinite(err)
        if core.sum() < 3:
            return
        shape = err - float(np.mean(err[core]))
        use = d.ilc_slots & np.isfinite(shape)
        step = np.where(use, g * np.nan_to_num(shape), 0.0)
        keep = 1.0 - d.settings.ilc_leak
        s.ilc = np.clip(keep * s.ilc - step, 0.0, d.settings.ilc_max_K)

    def _learn_cold(self, holds: int) -> None:
        """End of a hold: integral law on its level, per-slot learning of its shape.

        ``holds`` counts the holds completed (the first follows the first heating from
        ambient).  The level is the mean reading over the hold's core.
        """
        d, s = self.design, self.state
        cfg = d.settings
        core = s.readings[d.core_slots]
        core = core[np.isfinite(core)]
        s.last_hold = float(np.mean(core)) if core.size >= 3 else math.nan
        if holds >= cfg.cold_first and math.isfinite(s.last_hold):
            deadbeat = holds < cfg.cold_first + cfg.learning_startup
            g = 1.0 if deadbeat else cfg.learning_gain
            bound = d.offset_bound
            step = g * d.kappa_per_K[1] * (s.last_hold - d.y_ref[1])
            s.offsets[0] = float(np.clip(s.offsets[0] - step, -bound, bound))
            self._learn_shape(cfg.ilc_startup_gain if deadbeat else cfg.ilc_gain)
        s.readings[:] = np.nan

    def _learn_hot(self, cycles: int) -> None:
        """End of a gait period: integral law on the measured peak (``cycles`` completed)."""
        d, s = self.design, self.state
        if cycles >= 2 and math.isfinite(s.peak):
            startup = cycles < 2 + d.settings.learning_startup
            g = 1.0 if startup else d.settings.learning_gain
            bound = d.offset_bound
            step = g * d.kappa_per_K[0] * (s.peak - d.y_ref[0])
            s.offsets[1] = float(np.clip(s.offsets[1] - step, -bound, bound))
        s.history.append(
            {
                "cycle": float(cycles),
                "peak": float(s.peak),
                "hold": float(s.last_hold),
                "peak_ref": float(d.y_ref[0]),
                "hold_ref": float(d.y_ref[1]),
                "offset_cold": float(s.offsets[0]),
                "offset_hot": float(s.offsets[1]),
            }
        )
        s.peak = -math.inf
        s.peak_pred = -math.inf

    def _learn(self, t: float, k0: int, measurement: float | None) -> None:
        """Cycle bookkeeping and the learning laws due at the slot starting at ``t`` [s]."""
        s = self.state
        if not s.cycle_starts or t >= s.cycle_starts[-1] + self.period - 1e-9:
            if s.cycle_starts:
                self._learn_hot(len(s.cycle_starts))
            s.cycle_starts.append(t)
        if s.readings.size and k0 % s.readings.size == self.design.learn_phase and k0 > 0:
            self._learn_cold(len(s.cycle_starts) - 1)
        self._observe(k0, measurement)

    def _parameters(self, t: float, k0: int, kappa_ref: Array) -> Array:
        """The OCP's parameter vector for the horizon from slot ``k0`` (starting at ``t`` [s])."""
        d, s = self.design, self.state
        cfg = d.settings
        H, slot = d.ocp.n_slots, d.sample_time
        startup = cfg.startup_s if cfg.startup_s is not None else self.period
        sample_t = t + slot * (np.arange(2 * H) // 2 + 1.0)
        mask = (sample_t >= startup).astype(float)
        band = (d.kappa_band[0] + s.offsets[0], d.kappa_band[1] + s.offsets[1])
        reach: dict[str, list[Any]] = {}
        if cfg.reach_peak:
            ref_all = np.asarray(d.gait.kappa_ocp)
            row = (int(np.argmax(ref_all)) - 2 * k0) % ref_all.size
            if row < 2 * H:
                # the model's curvature at the reference's peak must reach it (learned offset
                # included): the plan heats as long as needed instead of trading the peak off
                reach = {"small_rows": [row], "small_targets": [float(kappa_ref[row])]}
        return d.ocp.parameters(
            **reach,
            p_max=s.power_max,
            kappa_band=band,
            t_limit=d.t_limit,
            x0=self.estimator.x[: d.ocp.om.n],
            offset=self.estimator.offset - self._ilc_at(k0),
            mask=mask,
            kappa_ref=kappa_ref,
            w_track=cfg.w_track,
            w_energy=cfg.w_energy,
            d_prev=s.last_duty,
        )

    def _plan_duty(self, params: Array, duty_ref: Array) -> float:
        """Solve the horizon OCP (warm-started) and return the first duty [-].

        A failed solve applies the previous plan shifted one slot (the reference gait's duties
        when there is none) and is counted in ``info``.
        """
        ocp, s = self.design.ocp, self.state
        if s.warm is None:
            guess = ocp.initial_guess(duty_ref, self.estimator.x[: ocp.om.n], s.power_max)
            sol = ocp.solve(params, guess)
        else:
            sol = ocp.solve(params, None, s.warm)
        s.info["solves"] += 1
        if sol.stats.get("fallback") is not None:
            s.info["ipopt_fallbacks"] += 1
        if sol.success and np.all(np.isfinite(sol.duty)):
            s.warm = ocp.shifted(sol)
            s.plan = sol.duty.copy()
            s.info["max_slack"] = max(s.info["max_slack"], max(sol.slacks.values()))
            return float(sol.duty[0])
        s.info["failures"] += 1
        if s.plan is not None and s.plan.size > 1:
            # the previous plan, shifted: its second duty is this slot's
            s.plan = np.append(s.plan[1:], s.plan[-1])
            s.info["fallbacks"] += 1
        else:
            s.plan = duty_ref.copy()
        s.warm = None
        return float(s.plan[0])

    def _track_peak(self, duty: float, segments: list[tuple[float, float]], reading: Any) -> None:
        """Heater temperature at this slot's switch-off [°C], if it is the period's hottest.

        The filter picks the hottest slot; the reading at its start plus the model's rise over
        the on-part measures it.
        """
        s = self.state
        if not (duty > 0.0 and segments):
            return
        model = self.estimator.model
        x_on = model.run(self.estimator.x[: self.estimator.n], segments[:1])
        heater_T = model.layout.split(model.temperatures(x_on, segments[0][1])).heater[0]
        t_on = float(heater_T) + self.estimator.offset
        if t_on > s.peak_pred:
            s.peak_pred = t_on
            rise = t_on - self.estimator.T_heater
            if reading is not None and math.isfinite(reading):
                s.peak = float(reading) + rise
            else:
                s.peak = t_on

    def step(self, t: float, measurement: float | None) -> float:
        """Duty for the slot starting at ``t`` [s] from the heater reading [°C] (None: lost).

        Parameters
        ----------
        t : float
            Slot start [s].
        measurement : float or None
            Heater reading [°C] at ``t``.

        Returns
        -------
        float
            Duty for the slot [-].
        """
        t_wall = time.perf_counter()
        s = self.state
        self.estimator.correct(measurement)
        slot = self.design.sample_time
        k0 = round(t / slot)
        self._learn(t, k0, measurement)
        kappa_ref, duty_ref = self._reference(k0)
        duty = self._plan_duty(self._parameters(t, k0, kappa_ref), duty_ref)
        duty = self.design.heater.quantise(duty)
        s.last_duty = duty
        if s.duties.size:
            s.duties[k0 % s.duties.size] = duty
        heater = dataclasses.replace(self.design.heater, power_max=s.power_max)
        segments = heater.segments(duty, slot)
        self._track_peak(duty, segments, measurement)
        self.estimator.predict(segments)
        s.info["step_times_s"].append(time.perf_counter() - t_wall)
        return duty


def design_mpc(
    plant_or_scene: Plant | Scene | str,
    gait: DutyCycleResult | None = None,
    *,
    settings: MPCSettings | None = None,
    band_mm: tuple[float, float] | None = None,
    power_max: float | None = None,
    temperature_limit: float | None = None,
    pwm_period: float | None = None,
    spec: GaitSpec | None = None,
) -> MPCController:
    """Design the MPC on the nominal plant (12 modes for the filter, reduced model for the OCP).

    Parameters
    ----------
    plant_or_scene : Plant, Scene or str
        Nominal design plant or scene (then 12 modes, 8 Gauss points).
    gait : DutyCycleResult, optional
        Reference gait (default: :func:`optimal_periodic_gait` with the energy objective, for
        the same goal); its slot and PWM period must be the goal's.
    settings : MPCSettings, optional
        Horizon, weights, learning laws and solver settings.
    band_mm, power_max, temperature_limit, pwm_period : optional
        Override the goal's values ([mm], [W], [°C], [s]; ``pwm_period = 0``: continuous power).
    spec : GaitSpec, optional
        The control goal (default: ``GaitSpec.from_scene`` of the plant's scene).

    Returns
    -------
    MPCController
        The controller: its fixed :class:`MPCDesign` (reference gait, horizon, weights), with
        a fresh :class:`MPCState`.

    Raises
    ------
    ValueError
        If the reference gait could not be designed (its report is in the message), its slot or
        PWM period is not the goal's, or a goal field is out of range.
    """
    settings = settings or MPCSettings()
    if isinstance(plant_or_scene, Plant):
        design = plant_or_scene
    else:
        from plant import load_scene

        design = Plant.build(load_scene(plant_or_scene), n_modes=12, quadrature_points=8)
    spec = GaitSpec.resolve(
        design.scene, spec, band_mm=band_mm, power_max=power_max,
        temperature_limit=temperature_limit, pwm_period=pwm_period,
    )  # fmt: skip
    band, slot, p_max = spec.require_band(), spec.slot, spec.power_max
    model = ModalModel(design)
    if gait is None:
        gait = optimal_periodic_gait(model, spec=spec)
    if not gait.success:
        raise ValueError(f"no reference gait for the MPC: {gait.reason}")
    heater = spec.heater()
    if not math.isclose(gait.slot_s, slot) or gait.pwm_period != heater.pwm_period:
        raise ValueError(
            f"the gait's slot {gait.slot_s:g} s / pwm_period {gait.pwm_period:g} s differ from "
            f"the goal's {slot:g} s / {heater.pwm_period:g} s"
        )
    sset = settings.solver
    om = OCPModel.from_plant(sset.reduced_plant(design.scene))
    ocp = DutyOCP(
        om, settings.horizon, slot, periodic=False, settings=sset, power_scale=p_max,
        continuous=heater.pwm_period == 0.0,
    )  # fmt: skip
    bias = gait.model_bias
    targets = _orbit_targets(model, gait, heater, slot, band, settings)
    mpc_design = MPCDesign(
        settings=settings,
        gait=gait,
        ocp=ocp,
        heater=heater,
        kappa_band=(1e3 / band[1] + bias.get("cold", 0.0), 1e3 / band[0] + bias.get("hot", 0.0)),
        t_limit=spec.temperature_limit - 0.2 - bias.get("T", 0.0),
        sample_time=slot,
        **targets,
    )
    return MPCController(mpc_design, ModalKalmanFilter(model, slot, p_max, settings.estimator))


def _orbit_targets(
    model: ModalModel,
    gait: DutyCycleResult,
    heater: Heater,
    slot: float,
    band: tuple[float, float],
    settings: MPCSettings,
) -> dict[str, Any]:
    """The learning targets of :class:`MPCDesign`, from the gait's nominal orbit.

    The hold target (and the hold temperatures) move so that the cold extreme aims
    ``settings.cold_aim`` inside the band's large-radius edge ``band[1]`` [mm].  Learned slots:
    the hold but its last slot (the heating may start early), and the end of the cooling that
    leads into it (a strip that cools faster than the design undershoots there).
    """
    duty = np.asarray(gait.duty, dtype=float)
    t_start, k_start, peak = orbit_profile(model, duty, heater, slot)
    sign = bending_sign(model, heater.power_max)  # the MPC works in bending curvature
    hold = orbit_hold(sign * k_start, settings.hold_fraction)
    core = hold_core(hold, settings.hold_trim)
    y_ref = np.array([peak, float(np.mean(t_start[core]))])
    per_k = kappa_per_kelvin(model, duty, heater, slot)
    if gait.check is not None and settings.cold_aim > 0:
        aim = band[1] * (1.0 - settings.cold_aim)
        if aim < gait.check.max_radius_mm:
            shift = (1e3 / aim - 1e3 / gait.check.max_radius_mm) / per_k[1]
            y_ref[1] += shift
            t_start = t_start + shift
    ilc = hold_core(hold, (0, 1))
    for j in np.flatnonzero(hold & ~np.roll(hold, 1)):
        for i in range(1, settings.ilc_lead + 1):
            ilc[(j - i) % hold.size] = True
    after = np.flatnonzero(np.roll(ilc, 1) & ~ilc)
    return {
        "y_ref": y_ref,
        "kappa_per_K": per_k,
        "hold_slots": hold,
        "core_slots": core,
        "ilc_slots": ilc,
        "hold_T": np.where(ilc, t_start, np.nan),
        "learn_phase": int(after[0]) if after.size else 0,
    }
