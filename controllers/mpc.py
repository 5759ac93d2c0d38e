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
    """

    horizon: int = 24
    w_track: float = 1.0
    w_energy: float = 0.02
    startup_s: float | None = None
    solver: SolverSettings = field(
        default_factory=lambda: SolverSettings(max_iter=60, tol=1e-6, acceptable_tol=1e-4)
    )
    estimator: EstimatorSettings = field(default_factory=EstimatorSettings)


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

    def reset(self) -> None:
        """Start from ambient, forget warm starts and counters."""
        self.estimator.reset()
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
        return ref[samples], duty[slots]

    def step(self, t: float, measurement: float | None) -> float:
        """Duty for the slot starting at ``t`` [s]."""
        t_wall = time.perf_counter()
        self.estimator.correct(measurement)
        slot = self.sample_time
        if not self.cycle_starts or t >= self.cycle_starts[-1] + self.period - 1e-9:
            self.cycle_starts.append(t)
        k0 = round(t / slot)
        kappa_ref, duty_ref = self._reference(k0)
        H = self.ocp.n_slots
        startup = self.settings.startup_s if self.settings.startup_s is not None else self.period
        sample_t = t + slot * (np.arange(2 * H) // 2 + 1.0)
        mask = (sample_t >= startup).astype(float)
        n = self.ocp.om.n
        params = self.ocp.parameters(
            p_max=self._power_max,
            kappa_band=self.kappa_band,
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
        self.estimator.predict(Heater(self._power_max, slot).segments(duty, slot))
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
    ctl = MPCController(
        gait=gait,
        ocp=ocp,
        estimator=kf,
        heater=Heater(p_max, slot),
        kappa_band=kappa_band,
        t_limit=float(t_lim) - 0.2 - bias.get("T", 0.0),
        settings=settings,
        sample_time=slot,
    )
    ctl.reset()
    return ctl
