"""lcegait.plant — the Wiener plant of a thermally actuated LCE bimorph.

Scene in, temperatures and curvature out: the truncated modal series of layered heat conduction
(the linear thermal part) followed by a static multilayer-beam map from the temperature profile
to curvature, plus an independent method-of-lines reference solver to validate it.
"""

from . import truth  # noqa: F401  (docs/api.md names plant.truth.*: resolves after import plant)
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
from .export import nlsys_response, output_points, to_nlsys, to_statespace
from .fidelity import FidelityChoice, choose_fidelity, modal_error_bound
from .jsonable import finite_or_none, jsonable
from .layout import OutputGroups, OutputLayout
from .model import Plant, response_time
from .modes import (
    ModalBasis,
    SingularPlantError,
    ThermalStack,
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
    "DesignSweep",
    "Environment",
    "FidelityChoice",
    "Heater",
    "Layer",
    "ModalBasis",
    "Observation",
    "OutputGroups",
    "OutputLayout",
    "Plant",
    "Result",
    "ScalarParameter",
    "Scene",
    "SceneError",
    "Schedule",
    "SectionProperties",
    "SensorSettings",
    "ShrinkCurve",
    "ShrinkCurveParameters",
    "Simulation",
    "SingularPlantError",
    "ThermalStack",
    "ThermometerSettings",
    "Tolerance",
    "UncertainRange",
    "UncertaintySet",
    "batched_outputs",
    "bundled_scenes",
    "calibrate",
    "choose_fidelity",
    "curvature_from_resultants",
    "curvature_map",
    "design_sweep",
    "dump_scene_toml",
    "eigenstrain",
    "finite_or_none",
    "jsonable",
    "lag_integral",
    "load_scene",
    "modal_basis",
    "modal_error_bound",
    "modal_outputs",
    "modal_rates",
    "modal_states",
    "nlsys_response",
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
