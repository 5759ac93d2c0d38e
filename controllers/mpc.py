"""Receding-horizon (MPC) gait control on the modal model, from the noisy heater temperature.

Every slot the controller

1. corrects its Kalman filter (:class:`~controllers.estimator.ModalKalmanFilter`, stationary gain
   from python-control on the 12-mode design model, with an offset state for ambient/bias) with
   the heater-plane reading;
2. re-solves the duty OCP of :mod:`controllers.duty_cycle` over ``horizon`` slots from the
   estimated state (the slow modes of the design model; the reduced OCP model has the same modal
   basis), with per-step parameters: the estimated ambient offset, the measured heater capability
   and the phase-locked reference — the curvature of the optimal periodic gait;
3. applies the first duty and predicts the filter over the PWM segments actually commanded.

Cycle-to-cycle learning (the integral action on what is measured): at the end of every gait
period the measured heater-temperature extremes — the peak (filter estimate at the hottest
switch-off) and the *cold hold* (mean sensor reading over the slots where the nominal gait holds
the large-radius edge) — are compared with their values on the nominal optimal orbit
(:func:`orbit_extremes`), and the errors, turned into curvature through the orbit's local
d(curvature)/d(T) (:func:`kappa_per_kelvin`), are integrated into offsets of the reference's cold
and hot ends and of the band: gain 1 at the start-up cycle ends, ``learning_gain`` after.  The
state estimate may be biased under mismatch (h, ambient, heater capability); the measured extremes
are not.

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

__all__ = ["MPCController", "MPCSettings", "design_mpc"]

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
        Noise model of the Kalman filter.
    learning_gain : float
        g of the cycle-to-cycle integral law on the measured heater-temperature extremes once
        the start-up is over, in (0, 1] (pole 1 − g; the start-up updates use 1).
    learning_startup : int
        Cycle ends at which the deadbeat (g = 1) update is used; the end of the first cycle
        (heating from ambient, band not imposed) is skipped.
    hold_fraction : float
        Slots whose nominal curvature lies within this fraction of the span above the minimum
        form the cold hold whose mean reading is the large-radius proxy [-].
    max_offset : float
        Bound on each learned curvature offset as a fraction of the reference's span [-].
    cold_aim : float
        The hold target is moved so that the cold extreme aims this fraction inside the band's
        large-radius edge (the reference gait sits at the edge; sensor noise jitters it) [-].
    """

    horizon: int = 24
    w_track: float = 1.0
    w_energy: float = 0.02
    startup_s: float | None = None
    solver: SolverSettings = field(
        default_factory=lambda: SolverSettings(max_iter=60, tol=1e-6, acceptable_tol=1e-4)
    )
    estimator: EstimatorSettings = field(default_factory=EstimatorSettings)
    learning_gain: float = 0.3
    learning_startup: int = 3
    hold_fraction: float = 0.05
    max_offset: float = 0.25
    cold_aim: float = 0.02


def orbit_extremes(
    model: ModalModel, duty: Array, heater: Heater, slot: float, hold_fraction: float = 0.05
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """What the MPC measures each period, on the periodic orbit of ``duty`` (nominal model).

    Returns ``(y, hold)``: ``y`` = (peak, hold) heater temperature [°C] and ``hold`` the slots
    (phase within the period) of the cold hold.  Peak: the highest heater temperature at a
    switch-off instant (end of the on-part of a slot with duty > 0).  Hold: the mean heater
    temperature at the starts of the slots whose curvature lies within ``hold_fraction`` of the
    orbit's span above its minimum — on the optimal gait the cold edge is *held* at a constant
    heater temperature for most of the period, so this mean is the measurable proxy of the
    large-radius extreme (and averages the sensor noise over many readings).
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
    kap = np.array(k_start)
    hold = kap <= kap.min() + hold_fraction * (kap.max() - kap.min())
    return np.array([peak, float(np.mean(np.array(t_start)[hold]))]), hold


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
        (peak, cold-hold) heater temperature on the nominal optimal orbit [°C]
        (:func:`orbit_extremes`).
    kappa_per_K : ndarray (2,)
        d(curvature)/d(heater T) at the (hot, cold) extreme [1/m/K], to turn the temperature
        errors into curvature offsets.
    offsets : ndarray (2,)
        Learned (cold, hot) curvature offsets [1/m] added to the reference and the band.
    history : list of dict
        Per completed cycle: measured and reference extremes, offsets after the update.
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
    _peak: float = -math.inf
    _hold: list[float] = field(default_factory=list)

    def reset(self) -> None:
        """Start from ambient, forget warm starts, learned offsets and counters."""
        self.estimator.reset()
        self.offsets = np.zeros(2)
        self.history = []
        self._peak = -math.inf
        self._hold = []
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
        return shifted, duty[slots]

    def _observe(self, k0: int, measurement: float | None) -> None:
        """Keep the reading if this slot belongs to the nominal cold hold."""
        n = self.hold_slots.size
        if n and self.hold_slots[k0 % n] and measurement is not None and math.isfinite(measurement):
            self._hold.append(float(measurement))

    def _learn(self) -> None:
        """End of a gait period: integral law on the measured (peak, hold) errors."""
        hold = float(np.mean(self._hold)) if len(self._hold) >= 3 else math.nan
        y = np.array([self._peak, hold])
        k = len(self.cycle_starts)  # periods completed
        err = y - self.y_ref
        if k >= 2 and np.all(np.isfinite(y)):
            g = 1.0 if k <= self.settings.learning_startup else self.settings.learning_gain
            ref = np.asarray(self.gait.kappa_ocp, dtype=float)
            bound = self.settings.max_offset * float(ref.max() - ref.min())
            # (cold, hot) offsets from (hold, peak) errors
            step = g * np.array([self.kappa_per_K[1] * err[1], self.kappa_per_K[0] * err[0]])
            self.offsets = np.clip(self.offsets - step, -bound, bound)
        self.history.append(
            {
                "cycle": float(k),
                "peak": float(y[0]),
                "hold": float(y[1]),
                "peak_ref": float(self.y_ref[0]),
                "hold_ref": float(self.y_ref[1]),
                "offset_cold": float(self.offsets[0]),
                "offset_hot": float(self.offsets[1]),
            }
        )
        self._peak = -math.inf
        self._hold = []

    def step(self, t: float, measurement: float | None) -> float:
        """Duty for the slot starting at ``t`` [s]."""
        t_wall = time.perf_counter()
        self.estimator.correct(measurement)
        slot = self.sample_time
        k0 = round(t / slot)
        if not self.cycle_starts or t >= self.cycle_starts[-1] + self.period - 1e-9:
            if self.cycle_starts:
                self._learn()
            self.cycle_starts.append(t)
        self._observe(k0, measurement)
        kappa_ref, duty_ref = self._reference(k0)
        H = self.ocp.n_slots
        startup = self.settings.startup_s if self.settings.startup_s is not None else self.period
        sample_t = t + slot * (np.arange(2 * H) // 2 + 1.0)
        mask = (sample_t >= startup).astype(float)
        n = self.ocp.om.n
        band = (self.kappa_band[0] + self.offsets[0], self.kappa_band[1] + self.offsets[1])
        params = self.ocp.parameters(
            p_max=self._power_max,
            kappa_band=band,
            t_limit=self.t_limit,
            x0=self.estimator.x[:n],
            offset=self.estimator.offset,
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
        segments = Heater(self._power_max, slot).segments(duty, slot)
        if duty > 0.0 and segments:
            # heater temperature at this slot's switch-off, from the filter (offset included)
            model = self.estimator.model
            x_on = model.run(self.estimator.x[: self.estimator.n], segments[:1])
            t_on = float(model.temperatures(x_on, segments[0][1])[0, 0]) + self.estimator.offset
            self._peak = max(self._peak, t_on)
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
    y_ref, hold = orbit_extremes(model, duty, heater, slot, settings.hold_fraction)
    per_k = kappa_per_kelvin(model, duty, heater, slot)
    if gait.check is not None and settings.cold_aim > 0:
        aim = band[1] * (1.0 - settings.cold_aim)
        if aim < gait.check.max_radius_mm:
            y_ref[1] += (1e3 / aim - 1e3 / gait.check.max_radius_mm) / per_k[1]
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
        kappa_per_K=per_k,
    )
    ctl.reset()
    return ctl
