"""Receding-horizon (MPC) gait control on the modal model, from the noisy heater temperature.

Every slot the controller

1. corrects its Kalman filter (:class:`~controllers.estimator.ModalKalmanFilter`, stationary gain
   from python-control on the 12-mode design model, with an offset state for ambient/bias) with
   the heater-plane reading;
2. re-solves the duty OCP of :mod:`controllers.duty_cycle` over ``horizon`` slots from the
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
  (:func:`orbit_profile`) — the hot offset of the reference and band;
* **hold level** (end of every hold, just before the heating): the mean reading over the core of
  the cold hold (:func:`hold_core`: without its first slots, where a strip that cools slower than
  the design is still cooling, and its last ones) — the cold offset;
* **hold shape** (same instant, iterative learning control): the reading at each slot of the
  hold and of the end of the cooling that leads into it, against the nominal orbit, smoothed over
  neighbouring slots and less the level error, is integrated (with a small leakage) into a
  per-slot *estimate bias* b_j ≥ 0 [K]: the OCP sees the state b_j colder than the filter says
  and the reference ahead shifted by the bias still to come.  The bias is one-sided: a slot that
  is too cold (a large radius: the band) is corrected, one that is too warm only unwinds it.

The temperature errors become curvature through the orbit's local d(curvature)/d(T)
(:func:`kappa_per_kelvin`).  The first updates use gain 1 (the first period and the first hold,
which follow the heating from ambient, are skipped), ``learning_gain``/``ilc_gain`` after.

The OCP tracks the reference curvature, with a small energy weight and the band (and the
temperature limit) as soft constraints after start-up.  IPOPT is warm-started from the previous
solution shifted one slot (primal and dual).  When a solve fails (``stats()['success']`` False)
the previous plan, shifted, is applied instead and the failure is counted in :attr:`info`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from plant import Plant, Scene

from .actuators import Heater
from .design_model import ModalModel
from .duty_cycle import (
    DutyCycleResult,
    DutyOCP,
    OCPModel,
    OCPSolution,
    SolverSettings,
    optimal_periodic_gait,
)
from .estimator import EstimatorSettings, ModalKalmanFilter

__all__ = [
    "MPCController",
    "MPCSettings",
    "design_mpc",
    "hold_core",
    "kappa_per_kelvin",
    "orbit_extremes",
    "orbit_hold",
    "orbit_profile",
]

Array = NDArray[np.float64]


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
        IPOPT settings (iteration limit kept low: a warm-started step needs a few iterations).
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
        default_factory=lambda: SolverSettings(max_iter=60, tol=1e-6, acceptable_tol=1e-4)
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


def hold_core(hold: NDArray[np.bool_], trim: tuple[int, int]) -> NDArray[np.bool_]:
    """The hold slots at least ``trim[0]`` slots after and ``trim[1]`` before its edges.

    ``hold`` is cyclic (phase within the period).  A hold that would vanish is returned whole.
    """
    n = hold.size
    core = hold.copy()
    for i in np.flatnonzero(hold):
        before = [hold[(i - j) % n] for j in range(1, trim[0] + 1)]
        after = [hold[(i + j) % n] for j in range(1, trim[1] + 1)]
        core[i] = all(before) and all(after)
    return core if core.sum() >= 3 else hold.copy()


def orbit_profile(
    model: ModalModel, duty: Array, heater: Heater, slot: float
) -> tuple[Array, Array, float]:
    """Heater temperature [°C] and curvature [1/m] at the slot starts of the periodic orbit.

    Also returns the peak: the highest heater temperature at a switch-off instant (end of the
    on-part of a slot with duty > 0) [°C].  The orbit is the one of ``duty`` (quantised by
    ``heater``) on ``model``.
    """
    duty = np.asarray([heater.quantise(float(d)) for d in duty])
    segments = [seg for d in duty for seg in heater.segments(float(d), slot)]
    x = model.periodic_start(segments)
    peak = -math.inf
    t_start, k_start = [], []
    for d in duty:
        out = model.outputs(x, 0.0)
        t_start.append(float(out.T_heater[0]))
        k_start.append(float(out.curvature[0]))
        segs = heater.segments(float(d), slot)
        if d > 0.0 and segs:
            x_on = model.run(x, segs[:1])
            peak = max(peak, float(model.temperatures(x_on, segs[0][1])[0, 0]))
        x = model.run(x, segs)
    return np.array(t_start), np.array(k_start), peak


def orbit_hold(kappa: Array, hold_fraction: float = 0.05) -> NDArray[np.bool_]:
    """Slots whose curvature lies within ``hold_fraction`` of the span above the minimum."""
    return np.asarray(kappa <= kappa.min() + hold_fraction * (kappa.max() - kappa.min()))


def orbit_extremes(
    model: ModalModel,
    duty: Array,
    heater: Heater,
    slot: float,
    hold_fraction: float = 0.05,
    trim: tuple[int, int] = (0, 0),
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """What the MPC measures each period, on the periodic orbit of ``duty`` (nominal model).

    Returns ``(y, hold)``: ``y`` = (peak, hold) heater temperature [°C] and ``hold`` the slots
    (phase within the period) of the cold hold.  Peak: the highest heater temperature at a
    switch-off instant (end of the on-part of a slot with duty > 0).  Hold: the mean heater
    temperature at the starts of the slots whose curvature lies within ``hold_fraction`` of the
    orbit's span above its minimum — on the optimal gait the cold edge is *held* at a constant
    heater temperature for most of the period, so this mean is the measurable proxy of the
    large-radius extreme (and averages the sensor noise over many readings) — without the
    ``trim`` slots at the hold's edges (:func:`hold_core`).
    """
    t_start, k_start, peak = orbit_profile(model, duty, heater, slot)
    hold = hold_core(orbit_hold(k_start, hold_fraction), trim)
    return np.array([peak, float(np.mean(t_start[hold]))]), hold


def kappa_per_kelvin(model: ModalModel, duty: Array, heater: Heater, slot: float) -> Array:
    """Secant d(curvature)/d(heater T) [1/m/K] near the hot and the cold extreme of the orbit.

    The profile above ambient is scaled by ±2 % at the orbit's states of largest and smallest
    curvature; returns (hot, cold).
    """
    duty = np.asarray([heater.quantise(float(d)) for d in duty])
    segments = [seg for d in duty for seg in heater.segments(float(d), slot)]
    x = model.periodic_start(segments)
    temps = []
    for d in duty:
        segs = heater.segments(float(d), slot)
        for length, power in segs:
            x = model.advance(x, length, power)
            temps.append(model.temperatures(x, power)[0])
    arr = np.array(temps)
    kap = np.asarray(model.cmap(arr[:, 1 + model.n_profile :]), dtype=float)
    out = []
    for i in (int(np.argmax(kap)), int(np.argmin(kap))):
        rise = arr[i] - model.ambient
        hi = model.ambient + rise * 1.02
        lo = model.ambient + rise * 0.98
        dk = float(model.cmap(hi[None, 1 + model.n_profile :])[0]) - float(
            model.cmap(lo[None, 1 + model.n_profile :])[0]
        )
        out.append(dk / (0.04 * rise[0]))
    return np.array(out)


@dataclass
class MPCController:
    """MPC that keeps the strip on an optimal periodic gait (the Controller protocol).

    Build it with :func:`design_mpc`.

    Attributes
    ----------
    gait : DutyCycleResult
        The reference (optimal periodic gait, designed on the nominal model).
    ocp : DutyOCP
        The horizon problem (built once).
    estimator : ModalKalmanFilter
    heater : controllers.actuators.Heater
        The controller's view of the heater (``power_max`` updated by :meth:`set_power_max`).
    kappa_band : (float, float)
        Band in the OCP model's curvature [1/m] (model bias included).
    t_limit : float
        [°C].
    settings : MPCSettings
    info : dict
        ``solves``, ``failures`` (IPOPT not successful: previous plan used), ``fallbacks``,
        ``step_times_s`` (wall time of each step), ``max_slack``.
    y_ref : ndarray (2,)
        (peak, hold level) heater temperature on the nominal optimal orbit, the hold target
        moved by the cold aim [°C].
    kappa_per_K : ndarray (2,)
        d(curvature)/d(heater T) at the (hot, cold) extreme [1/m/K], to turn the temperature
        errors into curvature offsets.
    offsets : ndarray (2,)
        Learned (cold, hot) curvature offsets [1/m] added to the reference and the band.
    hold_slots, core_slots, ilc_slots : ndarray of bool (slots per period,)
        Phases of the nominal cold hold, of its core (the hold level) and of the per-slot
        learning (the hold but its last slot, and the ``ilc_lead`` cooling slots before it).
    hold_T : ndarray (slots per period,)
        Nominal-orbit heater temperature at the start of each learned slot, moved by the cold
        aim (NaN elsewhere) [°C].
    ilc : ndarray (slots per period,)
        Learned estimate bias of each phase (≥ 0: the strip is that much colder than the
        filter says) [K].
    learn_phase : int
        Phase (slot within the period) at which a hold is complete and learned from.
    history : list of dict
        Per completed cycle: measured peak and last hold level, their targets, the offsets.
    """

    gait: DutyCycleResult
    ocp: DutyOCP
    estimator: ModalKalmanFilter
    heater: Heater
    kappa_band: tuple[float, float]
    t_limit: float
    settings: MPCSettings
    sample_time: float = 0.5
    name: str = "mpc"
    cycle_starts: list[float] = field(default_factory=list)
    info: dict[str, Any] = field(default_factory=dict)
    _power_max: float = 0.0
    _warm: OCPSolution | None = field(default=None, repr=False)
    _plan: Array | None = field(default=None, repr=False)
    _last_duty: float = 0.0
    y_ref: Array = field(default_factory=lambda: np.full(2, np.nan))
    kappa_per_K: Array = field(default_factory=lambda: np.ones(2))
    offsets: Array = field(default_factory=lambda: np.zeros(2))
    history: list[dict[str, float]] = field(default_factory=list)
    hold_slots: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=bool))
    core_slots: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=bool))
    ilc_slots: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=bool))
    hold_T: Array = field(default_factory=lambda: np.zeros(0))
    ilc: Array = field(default_factory=lambda: np.zeros(0))
    _readings: Array = field(default_factory=lambda: np.zeros(0), repr=False)
    _duties: Array = field(default_factory=lambda: np.zeros(0), repr=False)
    learn_phase: int = 0
    _peak: float = -math.inf
    _peak_pred: float = -math.inf
    _last_hold: float = math.nan

    def reset(self) -> None:
        """Start from ambient, forget warm starts, learned offsets and counters."""
        self.estimator.reset()
        self.offsets = np.zeros(2)
        self.ilc = np.zeros(self.hold_slots.size)
        self._readings = np.full(self.hold_slots.size, np.nan)
        self._duties = np.full(self.hold_slots.size, np.nan)
        self.history = []
        self._peak = -math.inf
        self._peak_pred = -math.inf
        self._last_hold = math.nan
        self.cycle_starts = []
        self._power_max = self.heater.power_max
        self._warm = None
        self._plan = None
        self._last_duty = 0.0
        self.info = {
            "solves": 0,
            "failures": 0,
            "fallbacks": 0,
            "step_times_s": [],
            "max_slack": 0.0,
        }

    def set_power_max(self, power_max: float) -> None:
        """Update the measured heater capability [W] used from the next step on."""
        if not (math.isfinite(power_max) and power_max > 0):
            raise ValueError(f"power_max must be > 0 W, got {power_max!r}")
        self._power_max = float(power_max)

    @property
    def period(self) -> float:
        """Gait period of the reference [s]."""
        return self.gait.period_s

    def _reference(self, k0: int) -> tuple[Array, Array]:
        ref = np.asarray(self.gait.kappa_ocp, dtype=float)
        duty = np.asarray(self.gait.duty, dtype=float)
        H = self.ocp.n_slots
        samples = (2 * k0 + np.arange(2 * H)) % ref.size
        slots = (k0 + np.arange(H)) % duty.size
        # learned offsets: cold at the reference's minimum, hot at its maximum, linear between
        span = max(float(ref.max() - ref.min()), 1e-9)
        u = (ref[samples] - ref.min()) / span
        shifted = ref[samples] + self.offsets[0] * (1.0 - u) + self.offsets[1] * u
        if self.ilc.size == duty.size:
            # learned hold bias ahead, relative to the current one (which enters as an offset):
            # the reading at slot j is the end of slot j - 1 (sample 2j - 1); the bias also
            # applies to the switch-off of slot j (sample 2j)
            phase = ((samples + 1) // 2) % duty.size
            ahead = np.where(self.ilc_slots[phase], self.ilc[phase] - self._ilc_at(k0), 0.0)
            shifted = shifted + self.kappa_per_K[1] * ahead
        return shifted, duty[slots]

    def _ilc_at(self, k0: int) -> float:
        """Learned estimate bias at the phase of slot ``k0`` [K] (0 outside the hold)."""
        return float(self.ilc[k0 % self.ilc.size]) if self.ilc.size else 0.0

    def _observe(self, k0: int, measurement: float | None) -> None:
        """Keep the reading of this slot (its phase within the period)."""
        n = self._readings.size
        if n and measurement is not None and math.isfinite(measurement):
            self._readings[k0 % n] = float(measurement)

    def _smooth(self, err: Array) -> Array:
        """Moving average of ``err`` over ``ilc_width`` neighbouring learned slots [K].

        NaN-aware and cyclic (the hold wraps the period end); the window stops at the edges of
        the learned slots.
        """
        n, r = err.size, self.settings.ilc_width // 2
        out = np.full(n, np.nan)
        for j in np.flatnonzero(self.ilc_slots):
            vals = [err[j]]
            for sign in (-1, 1):
                for i in range(1, r + 1):
                    m = (j + sign * i) % n
                    if not self.ilc_slots[m]:
                        break
                    vals.append(err[m])
            finite = [v for v in vals if math.isfinite(v)]
            if finite:
                out[j] = float(np.mean(finite))
        return out

    def _learn_shape(self, g: float) -> None:
        """Per-slot learning of the hold's shape (iterative learning control, gain ``g``).

        The reading at each learned slot (:attr:`ilc_slots`) is compared with the nominal
        orbit's heater temperature there (:attr:`hold_T`); the errors, smoothed over
        neighbouring slots and less their mean over the hold's core (the level is the cold
        offset's job), are integrated into the estimate bias :attr:`ilc` of the slots that are
        too cold.  The bias is one-sided (never below zero): a slot that is too warm only unwinds
        an earlier correction — a warm hold costs energy, not the band, and a strip that cools
        slower than the design cannot be cooled faster than with the heater off.  Readings right
        after a heated slot (the heating began earlier than on the nominal orbit) are not hold
        readings and are left out.
        """
        prev = np.roll(self._duties, 1)
        held = prev[self.ilc_slots & np.isfinite(prev)]
        if held.size == 0:
            return
        heated = prev > 1.2 * float(np.median(held))
        err = self._smooth(np.where(self.ilc_slots & ~heated, self._readings - self.hold_T, np.nan))
        core = self.core_slots & np.isfinite(err)
        if core.sum() < 3:
            return
        shape = err - float(np.mean(err[core]))
        use = self.ilc_slots & np.isfinite(shape)
        step = np.where(use, g * np.nan_to_num(shape), 0.0)
        keep = 1.0 - self.settings.ilc_leak
        self.ilc = np.clip(keep * self.ilc - step, 0.0, self.settings.ilc_max_K)

    def _learn_cold(self, holds: int) -> None:
        """End of a hold: integral law on its level, per-slot learning of its shape.

        ``holds`` counts the holds completed (the first follows the first heating from
        ambient).  The level is the mean reading over the hold's core.
        """
        core = self._readings[self.core_slots]
        core = core[np.isfinite(core)]
        self._last_hold = float(np.mean(core)) if core.size >= 3 else math.nan
        first = self.settings.cold_first
        if holds >= first and math.isfinite(self._last_hold):
            deadbeat = holds < first + self.settings.learning_startup
            g = 1.0 if deadbeat else self.settings.learning_gain
            bound = self._offset_bound()
            step = g * self.kappa_per_K[1] * (self._last_hold - self.y_ref[1])
            self.offsets[0] = float(np.clip(self.offsets[0] - step, -bound, bound))
            self._learn_shape(
                self.settings.ilc_startup_gain if deadbeat else self.settings.ilc_gain
            )
        self._readings[:] = np.nan

    def _learn_hot(self, cycles: int) -> None:
        """End of a gait period: integral law on the measured peak (``cycles`` completed)."""
        if cycles >= 2 and math.isfinite(self._peak):
            g = 1.0 if cycles < 2 + self.settings.learning_startup else self.settings.learning_gain
            bound = self._offset_bound()
            step = g * self.kappa_per_K[0] * (self._peak - self.y_ref[0])
            self.offsets[1] = float(np.clip(self.offsets[1] - step, -bound, bound))
        self.history.append(
            {
                "cycle": float(cycles),
                "peak": float(self._peak),
                "hold": float(self._last_hold),
                "peak_ref": float(self.y_ref[0]),
                "hold_ref": float(self.y_ref[1]),
                "offset_cold": float(self.offsets[0]),
                "offset_hot": float(self.offsets[1]),
            }
        )
        self._peak = -math.inf
        self._peak_pred = -math.inf

    def _offset_bound(self) -> float:
        """Bound on each learned curvature offset [1/m]."""
        ref = np.asarray(self.gait.kappa_ocp, dtype=float)
        return self.settings.max_offset * float(ref.max() - ref.min())

    def step(self, t: float, measurement: float | None) -> float:
        """Duty for the slot starting at ``t`` [s]."""
        t_wall = time.perf_counter()
        self.estimator.correct(measurement)
        slot = self.sample_time
        k0 = round(t / slot)
        if not self.cycle_starts or t >= self.cycle_starts[-1] + self.period - 1e-9:
            if self.cycle_starts:
                self._learn_hot(len(self.cycle_starts))
            self.cycle_starts.append(t)
        if self._readings.size and k0 % self._readings.size == self.learn_phase and k0 > 0:
            self._learn_cold(len(self.cycle_starts) - 1)
        self._observe(k0, measurement)
        kappa_ref, duty_ref = self._reference(k0)
        H = self.ocp.n_slots
        startup = self.settings.startup_s if self.settings.startup_s is not None else self.period
        sample_t = t + slot * (np.arange(2 * H) // 2 + 1.0)
        mask = (sample_t >= startup).astype(float)
        n = self.ocp.om.n
        band = (self.kappa_band[0] + self.offsets[0], self.kappa_band[1] + self.offsets[1])
        reach: dict[str, list[Any]] = {}
        if self.settings.reach_peak:
            ref_all = np.asarray(self.gait.kappa_ocp)
            row = (int(np.argmax(ref_all)) - 2 * k0) % ref_all.size
            if row < 2 * H:
                # the model's curvature at the reference's peak must reach it (learned offset
                # included): the plan heats as long as needed instead of trading the peak off
                reach = {"small_rows": [row], "small_targets": [float(kappa_ref[row])]}
        params = self.ocp.parameters(
            **reach,
            p_max=self._power_max,
            kappa_band=band,
            t_limit=self.t_limit,
            x0=self.estimator.x[:n],
            offset=self.estimator.offset - self._ilc_at(k0),
            mask=mask,
            kappa_ref=kappa_ref,
            w_track=self.settings.w_track,
            w_energy=self.settings.w_energy,
            d_prev=self._last_duty,
        )
        if self._warm is None:
            guess = self.ocp.initial_guess(duty_ref, self.estimator.x[:n], self._power_max)
            sol = self.ocp.solve(params, guess)
        else:
            sol = self.ocp.solve(params, None, self._warm)
        self.info["solves"] += 1
        ok = sol.success and np.all(np.isfinite(sol.duty))
        if ok:
            self._warm = self.ocp.shifted(sol)
            self._plan = sol.duty.copy()
            self.info["max_slack"] = max(self.info["max_slack"], max(sol.slacks.values()))
            duty = float(sol.duty[0])
        else:
            self.info["failures"] += 1
            if self._plan is not None and self._plan.size > 1:
                # the previous plan, shifted: its second duty is this slot's
                self._plan = np.append(self._plan[1:], self._plan[-1])
                self.info["fallbacks"] += 1
            else:
                self._plan = duty_ref.copy()
            duty = float(self._plan[0])
            self._warm = None
        duty = self.heater.quantise(duty)
        self._last_duty = duty
        if self._duties.size:
            self._duties[k0 % self._duties.size] = duty
        segments = Heater(self._power_max, slot).segments(duty, slot)
        if duty > 0.0 and segments:
            # heater temperature at this slot's switch-off: the filter picks the hottest slot,
            # the reading at its start plus the model's rise over the on-part measures it
            model = self.estimator.model
            x_now = self.estimator.x[: self.estimator.n]
            x_on = model.run(x_now, segments[:1])
            t_on = float(model.temperatures(x_on, segments[0][1])[0, 0]) + self.estimator.offset
            if t_on > self._peak_pred:
                self._peak_pred = t_on
                rise = t_on - self.estimator.T_heater
                if measurement is not None and math.isfinite(measurement):
                    self._peak = float(measurement) + rise
                else:
                    self._peak = t_on
        self.estimator.predict(segments)
        self.info["step_times_s"].append(time.perf_counter() - t_wall)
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
) -> MPCController:
    """Design the MPC on the nominal plant (12 modes for the filter, reduced model for the OCP).

    Parameters
    ----------
    plant_or_scene : Plant, Scene or str
        Nominal design plant or scene (then 12 modes, 8 Gauss points).
    gait : DutyCycleResult, optional
        Reference gait (default: :func:`optimal_periodic_gait` with the energy objective).
    settings : MPCSettings, optional
    band_mm, power_max, temperature_limit, pwm_period : optional
        Override the scene's ``[control]`` values ([mm], [W], [°C], [s]).

    Raises
    ------
    Infeasible-like ValueError
        If the reference gait could not be designed (its report is in the message).
    """
    settings = settings or MPCSettings()
    if isinstance(plant_or_scene, Plant):
        design = plant_or_scene
    else:
        from plant import load_scene

        design = Plant.build(load_scene(plant_or_scene), n_modes=12, quadrature_points=8)
    scene = design.scene
    ctrl = scene.control
    model = ModalModel(design)
    band = band_mm or (ctrl.band_mm if ctrl else None)
    p_max = power_max or (ctrl.power_max if ctrl and ctrl.power_max else scene.heater.power)
    t_lim = temperature_limit
    if t_lim is None:
        t_lim = ctrl.temperature_limit if ctrl and ctrl.temperature_limit is not None else 1e4
    slot = pwm_period or (ctrl.pwm_period if ctrl and ctrl.pwm_period else 0.5)
    if gait is None:
        gait = optimal_periodic_gait(
            model, band, power_max=p_max, temperature_limit=t_lim, slot=slot
        )
    if not gait.success:
        raise ValueError(f"no reference gait for the MPC: {gait.reason}")
    assert band is not None
    sset = settings.solver
    reduced = ModalModel(
        Plant.build(scene, n_modes=sset.n_modes, quadrature_points=sset.quadrature_points)
    )
    om = OCPModel.from_modal(reduced)
    ocp = DutyOCP(om, settings.horizon, slot, periodic=False, settings=sset, power_scale=p_max)
    bias = gait.model_bias
    kappa_band = (1e3 / band[1] + bias.get("cold", 0.0), 1e3 / band[0] + bias.get("hot", 0.0))
    kf = ModalKalmanFilter(model, slot, p_max, settings.estimator)
    heater = Heater(p_max, slot)
    duty = np.asarray(gait.duty, dtype=float)
    t_start, k_start, peak = orbit_profile(model, duty, heater, slot)
    hold = orbit_hold(k_start, settings.hold_fraction)
    core = hold_core(hold, settings.hold_trim)
    y_ref = np.array([peak, float(np.mean(t_start[core]))])
    per_k = kappa_per_kelvin(model, duty, heater, slot)
    if gait.check is not None and settings.cold_aim > 0:
        aim = band[1] * (1.0 - settings.cold_aim)
        if aim < gait.check.max_radius_mm:
            shift = (1e3 / aim - 1e3 / gait.check.max_radius_mm) / per_k[1]
            y_ref[1] += shift
            t_start = t_start + shift
    # learned slots: the hold but its last slot (the heating may start early), and the end of the
    # cooling that leads into it (a strip that cools faster than the design undershoots there)
    ilc = hold_core(hold, (0, 1))
    starts = np.flatnonzero(hold & ~np.roll(hold, 1))
    for j in starts:
        for i in range(1, settings.ilc_lead + 1):
            ilc[(j - i) % hold.size] = True
    after = np.flatnonzero(np.roll(ilc, 1) & ~ilc)
    ctl = MPCController(
        gait=gait,
        ocp=ocp,
        estimator=kf,
        heater=heater,
        kappa_band=kappa_band,
        t_limit=float(t_lim) - 0.2 - bias.get("T", 0.0),
        settings=settings,
        sample_time=slot,
        y_ref=y_ref,
        hold_slots=hold,
        core_slots=core,
        ilc_slots=ilc,
        learn_phase=int(after[0]) if after.size else 0,
        hold_T=np.where(ilc, t_start, np.nan),
        kappa_per_K=per_k,
    )
    ctl.reset()
    return ctl
