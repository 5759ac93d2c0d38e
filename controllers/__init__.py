"""lcegait.controllers — feedforward, feedback and cycle-to-cycle heating for the LCE plant.

Everything is designed on the nominal :class:`plant.Plant` and evaluated with
:func:`simulate_closed_loop` against a true plant that may differ from it.  python-control is
imported where a design uses it, and CasADi only inside the functions that build and solve the
optimal duty cycles and the MPC (:mod:`controllers.ocp`, :mod:`controllers.duty_cycle`,
:mod:`controllers.mpc`), so ``import controllers`` does not import CasADi.
"""

from . import condensed_qp as condensed_qp  # named in docs/api.md; no CasADi at import
from .actuators import Heater, HeaterSensor
from .certify import Certificate, WorstCase, certify, certify_uncertainty
from .certify_robust import RobustDesign, design_robust
from .closed_loop import (
    BandCheck,
    ClosedLoopResult,
    Controller,
    CycleMetrics,
    band_check,
    chord_mm,
    simulate_closed_loop,
    true_plant,
)
from .curvature_gait import CurvatureGait, design_curvature_gait
from .curvature_loop import CurvatureLoop, design_curvature_loop
from .curvature_sensor import CurvatureSensor, sensor_models
from .cycle import (
    CycleRegulator,
    UnreachableStartup,
    cycle_outputs,
    cycle_sensitivity,
    design_cycle_regulator,
)
from .design_model import ModalModel
from .duty_cycle import DutyCycleResult, optimal_periodic_gait
from .estimator import CoolingLog, EstimatorSettings, ModalKalmanFilter, fit_trough
from .feedforward import (
    Infeasible,
    PulsedGait,
    StaticPoint,
    design_pulsed_gait,
    orbit_extremes,
    power_limit,
    pulse_duties,
    pulse_segments,
    static_inverse,
)
from .goal import GaitSpec
from .mpc import MPCController, MPCDesign, MPCSettings, MPCState, design_mpc
from .ocp import DutyOCP, OCPModel, SolverSettings
from .open_loop import OpenLoopGait
from .orbit import GaitCheck, verify_periodic_duties
from .orientation import bending_sign
from .pi import PIController, PIGains, PIGait, PISpec, design_pi, design_pi_gait
from .registry import CONTROLLER_NAMES, design_controller, design_controllers, design_plant

__all__ = [
    "CONTROLLER_NAMES",
    "BandCheck",
    "Certificate",
    "ClosedLoopResult",
    "Controller",
    "CoolingLog",
    "CurvatureGait",
    "CurvatureLoop",
    "CurvatureSensor",
    "CycleMetrics",
    "CycleRegulator",
    "DutyCycleResult",
    "DutyOCP",
    "EstimatorSettings",
    "GaitCheck",
    "GaitSpec",
    "Heater",
    "HeaterSensor",
    "Infeasible",
    "MPCController",
    "MPCDesign",
    "MPCSettings",
    "MPCState",
    "ModalKalmanFilter",
    "ModalModel",
    "OCPModel",
    "OpenLoopGait",
    "PIController",
    "PIGains",
    "PIGait",
    "PISpec",
    "PulsedGait",
    "RobustDesign",
    "SolverSettings",
    "StaticPoint",
    "UnreachableStartup",
    "WorstCase",
    "band_check",
    "bending_sign",
    "certify",
    "certify_uncertainty",
    "chord_mm",
    "cycle_outputs",
    "cycle_sensitivity",
    "design_controller",
    "design_controllers",
    "design_curvature_gait",
    "design_curvature_loop",
    "design_cycle_regulator",
    "design_mpc",
    "design_pi",
    "design_pi_gait",
    "design_plant",
    "design_pulsed_gait",
    "design_robust",
    "fit_trough",
    "optimal_periodic_gait",
    "orbit_extremes",
    "power_limit",
    "pulse_duties",
    "pulse_segments",
    "sensor_models",
    "simulate_closed_loop",
    "static_inverse",
    "true_plant",
    "verify_periodic_duties",
]
