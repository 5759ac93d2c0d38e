"""One curvature-sensor validator: the scene table and the sensor model refuse the same values.

The reference is the rule table of docs/scenes.md ("[sensor]"), written out here independently
of plant.scene_sensor: 0 < rate <= 10 000 frames/s, 0 <= noise < 1, 0 <= latency <= 3600 s,
0 <= dropout < 1, every value a finite number.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import plant
from controllers import CurvatureSensor
from plant import SceneError, scene_to_dict
from plant.scene_sensor import MAX_FRAME_RATE

NAN, INF = float("nan"), float("inf")
_DEFAULTS = {"rate": 10.0, "noise": 0.0, "latency": 0.0, "dropout": 0.0}


def documented_rule(field: str, value: float) -> bool:
    """docs/scenes.md's rule for one field (True: allowed)."""
    if not math.isfinite(value):
        return False
    return {
        "rate": 0.0 < value <= 10_000.0,
        "noise": 0.0 <= value < 1.0,
        "latency": 0.0 <= value <= 3600.0,
        "dropout": 0.0 <= value < 1.0,
    }[field]


@pytest.fixture(scope="module")
def base() -> dict:
    data = scene_to_dict(plant.load_scene("gait-default"))
    data.pop("uncertainty", None)  # its camera ranges are not what is tested here
    return data


def scene_error(base: dict, field: str, value: float) -> SceneError | None:
    """The scene path: load gait-default with ``[sensor.curvature]`` FIELD = value."""
    data = {**base, "sensor": {"noise": 0.1, "curvature": {**_DEFAULTS, field: value}}}
    try:
        plant.load_scene(data)
    except SceneError as exc:
        return exc
    return None


def model_error(field: str, value: float) -> ValueError | None:
    """The model path: CurvatureSensor with FIELD = value."""
    try:
        CurvatureSensor(**{**_DEFAULTS, field: value})
    except ValueError as exc:
        return exc
    return None


_BAD = [
    ("noise", -0.01),
    ("noise", 1.0),
    ("noise", NAN),
    ("rate", 0.0),
    ("rate", -5.0),
    ("rate", MAX_FRAME_RATE * 1.001),
    ("rate", NAN),
    ("rate", INF),
    ("dropout", -0.1),
    ("dropout", 1.0),
    ("dropout", 1.5),
    ("dropout", NAN),
    ("latency", -0.1),
    ("latency", 3601.0),
    ("latency", NAN),
]


@pytest.mark.parametrize(("field", "value"), _BAD)
def test_both_paths_refuse_naming_the_key_and_value(base, field: str, value: float) -> None:
    assert not documented_rule(field, value)
    scene_exc = scene_error(base, field, value)
    assert scene_exc is not None
    assert scene_exc.key == f"sensor.curvature.{field}"
    assert str(scene_exc).startswith(f"sensor.curvature.{field}: ")
    assert repr(value) in str(scene_exc)
    model_exc = model_error(field, value)
    assert model_exc is not None
    assert type(model_exc) is ValueError  # the model's own error, not a scene's
    assert str(model_exc).startswith(f"CurvatureSensor.{field} ")
    assert repr(value) in str(model_exc)
    # the same reason in both (one validator), under each path's name
    assert str(scene_exc).removeprefix(f"sensor.curvature.{field}: ") == str(
        model_exc
    ).removeprefix(f"CurvatureSensor.{field} ")


@pytest.mark.parametrize("field", list(_DEFAULTS))
def test_both_paths_agree_with_the_documented_rule_on_a_grid(base, field: str) -> None:
    edges = [0.0, 1.0, 3600.0, MAX_FRAME_RATE]
    grid = sorted({*edges, *(np.nextafter(e, s) for e in edges for s in (-INF, INF))})
    grid += [-1e-300, 0.5, 0.999, 1e6, NAN, INF, -INF]
    for value in grid:
        allowed = documented_rule(field, float(value))
        assert (scene_error(base, field, float(value)) is None) == allowed, (field, value)
        assert (model_error(field, float(value)) is None) == allowed, (field, value)


def test_the_model_takes_numpy_scalars_and_refuses_non_numbers() -> None:
    camera = CurvatureSensor(np.float32(10.0), np.float64(0.02), np.int64(0), np.float32(0.1))
    assert camera.frame_time(5) == pytest.approx(0.5)
    with pytest.raises(ValueError, match=r"^CurvatureSensor\.rate expected a number"):
        CurvatureSensor("10")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"^CurvatureSensor\.dropout expected a number"):
        CurvatureSensor(10.0, dropout=True)


def test_the_settings_of_a_valid_table_build_the_same_model(base) -> None:
    table = {"rate": 25, "noise": 0.03, "latency": 0.2, "dropout": 0.05}
    settings = plant.load_scene({**base, "sensor": {"curvature": table}}).sensor
    assert settings is not None and settings.curvature is not None
    camera = CurvatureSensor.from_settings(settings.curvature, seed=4)
    assert (camera.rate, camera.noise, camera.latency, camera.dropout) == (25.0, 0.03, 0.2, 0.05)
