"""Scene loading and validation: every bad input names its key path and value."""

from __future__ import annotations

import copy
import math
import tomllib
from importlib import resources
from typing import Any

import numpy as np
import pytest

import plant
from plant import SceneError, Schedule, bundled_scenes, load_scene, schedule_segments


def base() -> dict[str, Any]:
    text = (resources.files("plant") / "scenes" / "paper-printed-pulsed.toml").read_text()
    return tomllib.loads(text)


def test_bundled_scenes_load_and_carry_the_printed_values() -> None:
    assert {"paper-printed-constant", "paper-printed-pulsed"} <= set(bundled_scenes())
    scene = load_scene("paper-printed-pulsed")
    pi, lce = scene.layers
    assert (pi.thickness, pi.conductivity, pi.diffusivity, pi.modulus) == (
        0.05e-3,
        0.12,
        7.75e-8,
        2.5e9,
    )
    assert (lce.thickness, lce.conductivity, lce.diffusivity, lce.modulus) == (
        0.5e-3,
        0.4,
        1.27e-4,
        0.5e6,
    )
    assert scene.heater.power == 0.237 and scene.heater.interface == 1
    assert scene.heater.schedule == Schedule("pulsed", period=25.0, on_time=20.0)
    assert scene.simulation.duration == 75.0
    assert scene.heater_z == pytest.approx(0.05e-3)
    assert load_scene("paper-printed-constant").heater.schedule.kind == "constant"


def test_dict_and_file_sources_agree(tmp_path) -> None:
    path = tmp_path / "s.toml"
    path.write_text((resources.files("plant") / "scenes" / "paper-printed-pulsed.toml").read_text())
    assert load_scene(path) == load_scene(base()) == load_scene(str(path))
    scene = load_scene(base())
    assert load_scene(scene) is scene


def test_scene_is_frozen() -> None:
    scene = load_scene(base())
    with pytest.raises(AttributeError):
        scene.name = "x"  # type: ignore[misc]


@pytest.mark.parametrize("source", [None, 3.5, ["paper-printed-pulsed"]])
def test_a_source_of_the_wrong_type_is_named(source) -> None:
    with pytest.raises(TypeError, match=type(source).__name__):
        plant.load_scene(source)
    with pytest.raises(TypeError, match="scene: expected"):
        plant.simulate(source)


def test_unknown_source_lists_bundled_names() -> None:
    with pytest.raises(FileNotFoundError, match="paper-printed-pulsed"):
        load_scene("no-such-scene")


def test_invalid_toml_is_a_scene_error(tmp_path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text("name = \n")
    with pytest.raises(SceneError, match="not valid TOML"):
        load_scene(path)


def _set(data: dict[str, Any], path: tuple[Any, ...], value: Any) -> None:
    node = data
    for key in path[:-1]:
        node = node[key]
    if value is _DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value


_DELETE = object()

BAD = [
    # (path, value, key named in the message, fragment of the message)
    (("layers", 0, "colour"), "red", "layers[0].colour", "unknown key"),
    (("bogus",), 1, "bogus", "unknown key"),
    (("heater", "schedule", "extra"), 1, "heater.schedule.extra", "unknown key"),
    (("layers", 1, "thickness"), _DELETE, "layers[1].thickness", "missing"),
    (("environment",), _DELETE, "environment", "missing"),
    (("heater", "power"), "lots", "heater.power", "expected a number"),
    (("heater", "power"), True, "heater.power", "expected a number"),
    (("layers", 0, "conductivity"), math.nan, "layers[0].conductivity", "finite"),
    (("layers", 0, "diffusivity"), math.inf, "layers[0].diffusivity", "finite"),
    (("layers", 0, "thickness"), 0.0, "layers[0].thickness", "> 0"),
    (("layers", 1, "thickness"), -1e-3, "layers[1].thickness", "> 0"),
    (("layers", 1, "conductivity"), 0, "layers[1].conductivity", "> 0"),
    (("layers", 1, "diffusivity"), -1.0, "layers[1].diffusivity", "> 0"),
    (("layers", 0, "modulus"), 0.0, "layers[0].modulus", "> 0"),
    (("environment", "h_top"), -1.0, "environment.h_top", ">= 0"),
    (("heater", "interface"), 3, "heater.interface", "out of range"),
    (("heater", "interface"), -1, "heater.interface", "out of range"),
    (("heater", "interface"), 1.5, "heater.interface", "integer"),
    (("heater", "schedule", "on_time"), 30.0, "heater.schedule.on_time", "exceeds period"),
    (
        ("heater", "schedule"),
        {"kind": "duty", "period": 5.0, "duty": [0.5, 1.2]},
        "heater.schedule.duty[1]",
        "[0, 1]",
    ),
    (
        ("heater", "schedule"),
        {"kind": "duty", "period": 5.0, "duty": [-0.1]},
        "heater.schedule.duty[0]",
        "[0, 1]",
    ),
    (("heater", "schedule"), {"kind": "sine"}, "heater.schedule.kind", "unknown schedule kind"),
    (
        ("heater", "schedule"),
        {"kind": "piecewise", "times": [0.0, 2.0, 1.0], "levels": [1, 0, 1]},
        "heater.schedule.times",
        "strictly increasing",
    ),
    (
        ("heater", "schedule"),
        {"kind": "piecewise", "times": [0.0], "levels": [1.0, 0.0]},
        "heater.schedule",
        "unequal lengths",
    ),
    (
        ("layers", 1, "shrink_strain"),
        {"temperature": [25.0, 25.0], "strain": [0.0, 0.1]},
        "layers[1].shrink_strain.temperature",
        "strictly increasing",
    ),
    (
        ("layers", 1, "shrink_strain"),
        {"temperature": [25.0, 50.0], "strain": [0.0]},
        "layers[1].shrink_strain",
        "unequal lengths",
    ),
    (("simulation", "dt"), 0.0, "simulation.dt", "> 0"),
    (("simulation", "duration"), -5.0, "simulation.duration", "> 0"),
    (("simulation", "tolerance", "temperature"), 0.0, "simulation.tolerance.temperature", "> 0"),
    (("simulation", "tolerance", "radius"), -1e-3, "simulation.tolerance.radius", "> 0"),
    (("layers",), [], "layers", "at least one"),
    (("name",), "", "name", "non-empty"),
    (("control",), {"band_mm": [27.4, 4.2]}, "control.band_mm", "low < high"),
    (("control",), {"power_max": 0.1}, "control.power_max", "below the nominal"),
]


@pytest.mark.parametrize(("path", "value", "key", "fragment"), BAD, ids=[b[2] for b in BAD])
def test_bad_input_names_key_and_value(path, value, key, fragment) -> None:
    data = copy.deepcopy(base())
    _set(data, path, value)
    with pytest.raises(SceneError) as info:
        load_scene(data)
    assert info.value.key == key
    assert str(info.value).startswith(f"{key}:")
    assert fragment in str(info.value)
    if value is not _DELETE and not isinstance(value, dict | list):
        assert repr(value) in str(info.value) or str(value) in str(info.value)


def test_both_faces_insulated_is_refused_as_singular() -> None:
    data = base()
    data["environment"]["h_top"] = 0.0
    data["environment"]["h_bottom"] = 0.0
    with pytest.raises(SceneError, match="singular"):
        load_scene(data)
    data["environment"]["h_top"] = 5.0  # one insulated face is fine
    assert load_scene(data).environment.h_bottom == 0.0


def test_scene_error_is_a_value_error() -> None:
    assert issubclass(SceneError, ValueError)


# --- schedules ----------------------------------------------------------------------------------


def test_pulsed_segments() -> None:
    starts, levels = schedule_segments(Schedule("pulsed", period=25.0, on_time=20.0), 75.0)
    np.testing.assert_array_equal(starts, [0, 20, 25, 45, 50, 70])
    np.testing.assert_array_equal(levels, [1, 0, 1, 0, 1, 0])


def test_pulsed_full_on_time_is_constant_heating() -> None:
    starts, levels = schedule_segments(Schedule("pulsed", period=5.0, on_time=5.0), 20.0)
    np.testing.assert_array_equal(starts, [0.0])
    np.testing.assert_array_equal(levels, [1.0])


def test_duty_segments_end_off_unless_repeated() -> None:
    sched = Schedule("duty", period=10.0, duty=(0.8, 0.0, 1.0, 0.5))
    starts, levels = schedule_segments(sched, 100.0)
    np.testing.assert_allclose(starts, [0, 8, 20, 35])
    np.testing.assert_array_equal(levels, [1, 0, 1, 0])
    rep = Schedule("duty", period=10.0, duty=(0.5,), repeat=True)
    starts, levels = schedule_segments(rep, 30.0)
    np.testing.assert_allclose(starts, [0, 5, 10, 15, 20, 25])


def test_piecewise_segments_zero_before_first_time() -> None:
    sched = Schedule("piecewise", times=(2.0, 3.0, 9.0), levels=(0.5, 0.5, 0.25))
    starts, levels = schedule_segments(sched, 5.0)
    np.testing.assert_array_equal(starts, [0.0, 2.0])
    np.testing.assert_array_equal(levels, [0.0, 0.5])


def test_simulation_times_include_the_end() -> None:
    data = base()
    data["simulation"]["duration"] = 1.0
    data["simulation"]["dt"] = 0.3
    t = load_scene(data).simulation.times
    np.testing.assert_allclose(t, [0.0, 0.3, 0.6, 0.9, 1.0])
    data["simulation"]["dt"] = 0.25
    assert load_scene(data).simulation.times.size == 5


def test_one_key_path_syntax_for_override_and_calibration() -> None:
    from plant import Observation, calibrate, override
    from plant.key_paths import parse_key_path

    assert parse_key_path("layers.1.shrink_strain.strain.2") == (
        "layers",
        1,
        "shrink_strain",
        "strain",
        2,
    )
    scene = load_scene("paper-printed-pulsed")
    assert override(scene, {"layers.1.diffusivity": 1.5e-6}).layers[1].diffusivity == 1.5e-6
    with pytest.raises(ValueError, match=r"write 'layers\.1\.diffusivity'"):
        override(scene, {"layers[1].diffusivity": 1.5e-6})
    with pytest.raises(ValueError, match=r"write 'layers\.1\.diffusivity'"):
        calibrate(scene, [Observation("T_heater", "steady", 80.0)], ["layers[1].diffusivity"])
