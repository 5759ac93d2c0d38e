"""Uncertainty sets: the ``[uncertainty]`` table, its validation and the set's points."""

from __future__ import annotations

import itertools
import math
import tomllib
import warnings
from typing import Any

import numpy as np
import pytest

import plant
from plant import SceneError, load_scene, override, scene_to_dict
from plant.scene_toml import dump_scene_toml, dumps_toml
from plant.uncertainty import MAX_CORNER_KEYS, UncertainRange, UncertaintySet

DEFAULT = load_scene("gait-default")


def _with_table(table: dict[str, Any], base: str = "gait-default") -> dict[str, Any]:
    data = scene_to_dict(load_scene(base))
    data["uncertainty"] = table
    return data


def test_default_set_is_the_documented_one() -> None:
    """Bounds recomputed from the nominal scene and the factors docs/scenes.md lists."""
    uset = DEFAULT.uncertainty
    assert uset is not None
    env, lce = DEFAULT.environment, DEFAULT.layers[1]
    assert DEFAULT.control is not None and DEFAULT.control.power_max is not None
    expected = {
        "h_top": (0.75 * env.h_top, 1.25 * env.h_top),
        "h_bottom": (0.75 * env.h_bottom, 1.25 * env.h_bottom),
        "ambient": (15.0, 35.0),
        "power_max": (0.9 * DEFAULT.control.power_max, DEFAULT.control.power_max),
        "layers.1.diffusivity": (0.8 * lce.diffusivity, 1.2 * lce.diffusivity),
        "layers.1.shrink_shift": (-2.0, 2.0),
        "sensor.noise": (0.0, 0.5),
        "sensor.bias": (-1.0, 1.0),
    }
    assert uset.keys == tuple(expected)
    for key, (lo, hi) in expected.items():
        assert uset.bounds[key] == pytest.approx((lo, hi), rel=1e-12), key
    nominal = uset.nominal()
    assert nominal["h_top"] == env.h_top and nominal["ambient"] == env.ambient
    assert nominal["layers.1.diffusivity"] == lce.diffusivity
    assert nominal["layers.1.shrink_shift"] == 0.0
    assert nominal["sensor.noise"] == 0.0 and nominal["sensor.bias"] == 0.0


def test_every_corner_of_the_default_set_builds_a_plant() -> None:
    uset = DEFAULT.uncertainty
    assert uset is not None
    corners = uset.corners()
    assert len(corners) == 2**8
    bounds = uset.bounds
    seen = {tuple(c.values()) for c in corners}
    assert seen == set(itertools.product(*(bounds[k] for k in uset.keys)))
    for corner in corners:
        plant_part, sensor = uset.split(corner)
        assert set(sensor) == {"noise", "bias"}
        assert not any(k.startswith("sensor.") for k in plant_part)
        scene = override(DEFAULT, plant_part)
        assert scene.uncertainty is None  # one strip of the set
        assert scene.environment.ambient == corner["ambient"]
        assert scene.layers[1].diffusivity == corner["layers.1.diffusivity"]
        built = plant.Plant.build(scene, n_modes=4, quadrature_points=2)
        assert np.all(np.isfinite(built.gain_per_watt))


def test_sample_is_reproducible_and_inside_the_box() -> None:
    uset = DEFAULT.uncertainty
    assert uset is not None
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no Sobol balance warning for n = 5
        a = uset.sample(5, seed=3)
    assert a == uset.sample(5, seed=3)
    assert a != uset.sample(5, seed=4)
    assert a == uset.sample(8, seed=3)[:5]
    big = uset.sample(256, seed=0)
    for key, (lo, hi) in uset.bounds.items():
        values = np.array([p[key] for p in big])
        assert np.all((values >= lo) & (values <= hi)), key
        # a scrambled Sobol sample of 256 points fills each of 4 quarters with 64 points
        quarters = np.floor((values - lo) / (hi - lo) * 4).clip(0, 3)
        assert np.bincount(quarters.astype(int), minlength=4).tolist() == [64] * 4, key
    for point in uset.sample(16, seed=1):
        override(DEFAULT, uset.split(point)[0])
    with pytest.raises(ValueError, match="n must be"):
        uset.sample(0)


def test_round_trips_and_writer_keep_the_table(tmp_path: Any) -> None:
    assert load_scene(scene_to_dict(DEFAULT)) == DEFAULT
    assert load_scene(scene_to_dict(DEFAULT, defaults=True)) == DEFAULT
    path = dump_scene_toml(DEFAULT, tmp_path / "g.toml")
    assert load_scene(path) == DEFAULT
    assert "[uncertainty]" in path.read_text(encoding="utf-8")
    # a scene without a set gets none written (the calibration presets)
    paper = load_scene("paper-calibrated-pulsed")
    assert paper.uncertainty is None and "uncertainty" not in scene_to_dict(paper)
    assert "[uncertainty]" not in dumps_toml(scene_to_dict(paper))


def test_unquoted_dotted_keys_read_as_the_quoted_ones() -> None:
    text = (
        "[uncertainty]\n"
        "layers.1.diffusivity = { factor = [0.8, 1.2] }\n"
        'sensor.noise = [0.0, 0.5]\n"layers.1.shrink_shift" = [-2.0, 2.0]\n'
    )
    data = scene_to_dict(DEFAULT)
    data["uncertainty"] = tomllib.loads(text)["uncertainty"]
    uset = load_scene(data).uncertainty
    assert uset is not None
    assert uset.keys == ("layers.1.diffusivity", "sensor.noise", "layers.1.shrink_shift")
    assert uset.ranges[0] == UncertainRange("layers.1.diffusivity", 0.8, 1.2, relative=True)


@pytest.mark.parametrize(
    ("key", "value", "words"),
    [
        ("ambient", [35.0, 15.0], "low <= high"),
        ("ambient", [15.0, math.inf], "finite"),
        ("ambient", [15.0, 25.0, 35.0], "[low, high]"),
        ("ambient", "15-35", "[low, high]"),
        ("h_top", {"factor": [0.0, 1.2]}, "> 0"),
        ("h_top", {"factor": [-0.5, 1.2]}, "> 0"),
        ("h_top", [-1.0, 12.0], "validity domain"),
        ("layers.1.diffusivity", [0.0, 1e-6], "validity domain"),
        ("power_max", [0.2, 0.4], "validity domain"),
        ("ambient", [15.0, 130.0], "validity domain"),
        ("layers.0.shrink_shift", [-1.0, 1.0], "cannot override"),
        ("layers.5.diffusivity", [1e-6, 2e-6], "layers.N.KEY"),
        ("layers.1.shrink_scale", [0.0, 1.1], "> 0"),
        ("layers.1.shrink_shift", {"factor": [0.9, 1.1]}, "no nominal value"),
        ("sensor.noise", {"factor": [0.9, 1.1]}, "no nominal value"),
        ("sensor.noise", [-0.1, 0.5], ">= 0"),
        ("sensor.latency", [0.0, 0.1], "unknown sensor key"),
        ("heater.area", [1e-4, 2e-4], "unknown override"),
    ],
)
def test_bad_ranges_name_the_key_and_quote_the_value(key: str, value: Any, words: str) -> None:
    with pytest.raises(SceneError) as info:
        load_scene(_with_table({key: value}))
    message = str(info.value)
    assert message.startswith(f"uncertainty.{key}"), message
    assert words in message, message
    assert repr(value) in message or str(value[1]) in message, message


def test_joint_corner_outside_the_domain_is_refused() -> None:
    # each face alone may lose its convection, both at once leave the plant singular
    table = {"h_top": [0.0, 12.0], "h_bottom": [0.0, 12.0]}
    with pytest.raises(SceneError, match=r"uncertainty: the corner .*h_top"):
        load_scene(_with_table(table))
    # heater.power above power_max only at the joint corner (0.3 W > 0.28 W)
    table = {"power": [0.2, 0.3], "power_max": [0.28, 0.4]}
    with pytest.raises(SceneError, match=r"uncertainty: the corner .*power"):
        load_scene(_with_table(table))


def test_factor_without_a_power_max_is_refused() -> None:
    data = _with_table({"power_max": {"factor": [0.9, 1.0]}}, base="paper-calibrated-pulsed")
    with pytest.raises(SceneError, match=r"uncertainty\.power_max: .*no nominal value"):
        load_scene(data)
    data["uncertainty"] = {"power_max": [0.3, 0.4]}  # absolute: fine
    assert load_scene(data).uncertainty is not None


def test_corner_cap_and_degenerate_ranges() -> None:
    ranges = tuple(UncertainRange(f"k{i}", 0.0, 1.0) for i in range(MAX_CORNER_KEYS + 1))
    wide = UncertaintySet(ranges, (None,) * len(ranges))
    with pytest.raises(ValueError, match="sample"):
        wide.corners()
    fixed = UncertaintySet(
        (UncertainRange("ambient", 20.0, 20.0), UncertainRange("sensor.bias", -1.0, 1.0)),
        (25.0, None),
    )
    assert fixed.corners() == [
        {"ambient": 20.0, "sensor.bias": -1.0},
        {"ambient": 20.0, "sensor.bias": 1.0},
    ]
    assert fixed.nominal() == {"ambient": 25.0, "sensor.bias": 0.0}
    assert fixed.split({"ambient": 20.0, "sensor.bias": 0.5}) == (
        {"ambient": 20.0},
        {"bias": 0.5},
    )
