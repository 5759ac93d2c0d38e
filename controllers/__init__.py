"""lcegait.controllers — feedforward, feedback and cycle-to-cycle heating for the LCE plant.

Everything is designed on the nominal :class:`plant.Plant` and evaluated with
:func:`simulate_closed_loop` against a true plant that may differ from it.  python-control is
imported where a design uses it; CasADi is not imported here.
"""

from .actuators import Heater, HeaterSensor
from .closed_loop import (
    ClosedLoopResult,
    Controller,
    CycleMetrics,
    chord_mm,
    simulate_closed_loop,
    true_plant,
)
from .cycle import CycleRegulator, cycle_outputs, cycle_sensitivity, design_cycle_regulator
from .design_model import ModalModel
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
from .open_loop import OpenLoopGait
from .pi import PIController, PIGains, PIGait, PISpec, design_pi, design_pi_gait

__all__ = [
    "ClosedLoopResult",
    "Controller",
    "CoolingLog",
    "CycleMetrics",
    "CycleRegulator",
    "EstimatorSettings",
    "Heater",
    "HeaterSensor",
    "Infeasible",
    "ModalKalmanFilter",
    "ModalModel",
    "OpenLoopGait",
    "PIController",
    "PIGains",
    "PIGait",
    "PISpec",
    "PulsedGait",
    "StaticPoint",
    "chord_mm",
    "cycle_outputs",
    "cycle_sensitivity",
    "design_cycle_regulator",
    "design_pi",
    "design_pi_gait",
    "design_pulsed_gait",
    "fit_trough",
    "orbit_extremes",
    "power_limit",
    "pulse_duties",
    "pulse_segments",
    "simulate_closed_loop",
    "static_inverse",
    "true_plant",
]
