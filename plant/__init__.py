"""lcegait.plant — the Wiener plant of a thermally actuated LCE bimorph.

Scene in, temperatures and curvature out: the truncated modal series of layered heat conduction
(the linear thermal part) followed by a static multilayer-beam map from the temperature profile
to curvature, plus an independent method-of-lines reference solver to validate it.
"""

from . import fem2d, fem2d_elastic, fem2d_mesh, fem2d_thermal, truth  # noqa: F401  (api.md names)
from .calibration import calibrate
from .calibration_parameters import ScalarParameter, ShrinkCurveParameters
from .calibration_report import CalibrationReport
from .curvature import (
    CurvatureMap,
    SectionProperties,
    curvature_from_resultants,
    curvature_map,
    eigenstrain,
    radius_mm,
    section_properties,
)
from .design_sweeps import RESULT_COLUMNS, DesignSweep, design_sweep
from .drive import schedule_segments
from .executors import DaskExecutor, Executor, ProcessExecutor, SerialExecutor, make_executor
from .export import (
    initial_condition,
    nlsys_response,
    output_offsets,
    output_points,
    to_nlsys,
    to_statespace,
)
from .fidelity import FidelityChoice, choose_fidelity, modal_error_bound
from .fidelity_cache import clear_fidelity_cache, fidelity_cache_info
from .jsonable import finite_or_none, jsonable
from .layout import OutputGroups, OutputLayout
from .model import Plant, response_time
from .modes import (
    ModalBasis,
    SingularPlantError,
    ThermalStack,
    base_profile,
    modal_basis,
    modal_rates,
    steady_profile,
)
from .observations import Observation, read_observations_csv
from .reference import reference_simulate
from .response import lag_integral, modal_outputs, modal_states, segment_start_states
from .result import Result
from .scene import (
    Control,
    Environment,
    Heater,
    InitialState,
    Layer,
    Scene,
    SceneError,
    Schedule,
    ShrinkCurve,
    Simulation,
    Tolerance,
    bundled_scenes,
    load_scene,
    override,
    scene_to_dict,
)
from .scene_sensor import CurvatureSensorSettings, SensorSettings, ThermometerSettings
from .scene_toml import dump_scene_toml
from .simulation import simulate, simulate_choice
from .sweep import batched_outputs, simulate_sweep
from .uncertainty import UncertainRange, UncertaintySet

__all__ = [
    "RESULT_COLUMNS",
    "CalibrationReport",
    "Control",
    "CurvatureMap",
    "CurvatureSensorSettings",
    "DaskExecutor",
    "DesignSweep",
    "Environment",
    "Executor",
    "FidelityChoice",
    "Heater",
    "InitialState",
    "Layer",
    "ModalBasis",
    "Observation",
    "OutputGroups",
    "OutputLayout",
    "Plant",
    "ProcessExecutor",
    "Result",
    "ScalarParameter",
    "Scene",
    "SceneError",
    "Schedule",
    "SectionProperties",
    "SensorSettings",
    "SerialExecutor",
    "ShrinkCurve",
    "ShrinkCurveParameters",
    "Simulation",
    "SingularPlantError",
    "ThermalStack",
    "ThermometerSettings",
    "Tolerance",
    "UncertainRange",
    "UncertaintySet",
    "base_profile",
    "batched_outputs",
    "bundled_scenes",
    "calibrate",
    "choose_fidelity",
    "clear_fidelity_cache",
    "curvature_from_resultants",
    "curvature_map",
    "design_sweep",
    "dump_scene_toml",
    "eigenstrain",
    "fidelity_cache_info",
    "finite_or_none",
    "initial_condition",
    "jsonable",
    "lag_integral",
    "load_scene",
    "make_executor",
    "modal_basis",
    "modal_error_bound",
    "modal_outputs",
    "modal_rates",
    "modal_states",
    "nlsys_response",
    "output_offsets",
    "output_points",
    "override",
    "radius_mm",
    "read_observations_csv",
    "reference_simulate",
    "response_time",
    "scene_to_dict",
    "schedule_segments",
    "section_properties",
    "segment_start_states",
    "simulate",
    "simulate_choice",
    "simulate_sweep",
    "steady_profile",
    "to_nlsys",
    "to_statespace",
]
