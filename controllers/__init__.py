"""lcegait.controllers — feedforward, feedback and cycle-to-cycle heating for the LCE plant.

Everything is designed on the nominal :class:`plant.Plant` and evaluated with
:func:`simulate_closed_loop` against a true plant that may differ from it.  python-control is
imported where a design uses it; the CasADi-based optimal duty cycles and MPC
(:mod:`controllers.duty_cycle`, :mod:`controllers.mpc`) load on first use, so
``import controllers`` does not import CasADi.
"""

from typing import Any

from .actuators import Heater, HeaterSensor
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
from .goal import GaitSpec
from .open_loop import OpenLoopGait
from .pi import PIController, PIGains, PIGait, PISpec, design_pi, design_pi_gait

_LAZY = {
    "DutyCycleResult": "duty_cycle",
    "DutyOCP": "duty_cycle",
    "GaitCheck": "duty_cycle",
    "OCPModel": "duty_cycle",
    "SolverSettings": "duty_cycle",
    "optimal_periodic_gait": "duty_cycle",
    "verify_periodic_duties": "duty_cycle",
    "MPCController": "mpc",
    "MPCSettings": "mpc",
    "design_mpc": "mpc",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        module = importlib.import_module(f".{_LAZY[name]}", __name__)
        return getattr(module, name)
    raise AttributeError(f"module 'controllers' has no attribute {name!r}")


__all__ = [
    "BandCheck",
    "ClosedLoopResult",
    "Controller",
    "CoolingLog",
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
    "MPCSettings",
    "ModalKalmanFilter",
    "ModalModel",
    "OCPModel",
    "OpenLoopGait",
    "PIController",
    "PIGains",
    "PIGait",
    "PISpec",
    "PulsedGait",
    "SolverSettings",
    "StaticPoint",
    "band_check",
    "chord_mm",
    "cycle_outputs",
    "cycle_sensitivity",
    "design_cycle_regulator",
    "design_mpc",
    "design_pi",
    "design_pi_gait",
    "design_pulsed_gait",
    "fit_trough",
    "optimal_periodic_gait",
    "orbit_extremes",
    "power_limit",
    "pulse_duties",
    "pulse_segments",
    "simulate_closed_loop",
    "static_inverse",
    "true_plant",
    "verify_periodic_duties",
]
