"""The thermal-problem cache of the fidelity choice (plant/fidelity_cache.py)."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

import plant
from plant import fidelity_cache
from plant.scene import Scene, Schedule


@pytest.fixture(autouse=True)
def _empty_cache() -> Iterator[None]:
    fidelity_cache.clear_fidelity_cache()
    yield
    fidelity_cache.clear_fidelity_cache()


def _short(name: str = "paper-calibrated-pulsed", dt: float = 0.5) -> Scene:
    data: dict[str, Any] = plant.scene_to_dict(plant.load_scene(name))
    data["simulation"]["duration"] = 30.0
    data["simulation"]["dt"] = dt
    return plant.load_scene(data)


def _fresh(scene: Scene) -> plant.Result:
    """``simulate`` with an empty cache: computed from scratch."""
    fidelity_cache.clear_fidelity_cache()
    return plant.simulate(scene)


def _same(a: plant.Result, b: plant.Result) -> None:
    for name in ("T_heater", "T_max", "curvature"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    strip = {"wall_time_s"}
    assert {k: v for k, v in a.info.items() if k not in strip} == {
        k: v for k, v in b.info.items() if k not in strip
    }


def _perturbed(scene: Scene, change: str) -> Scene:
    layers = list(scene.layers)
    if change == "thickness":
        layers[1] = dataclasses.replace(layers[1], thickness=layers[1].thickness * 1.1)
        return dataclasses.replace(scene, layers=tuple(layers))
    if change == "shrink":
        curve = layers[1].shrink_strain
        assert curve is not None
        knots = list(curve.temperature)
        knots[2] += 1.0  # the first knee (about 58 °C): crossed while heating
        layers[1] = dataclasses.replace(
            layers[1], shrink_strain=dataclasses.replace(curve, temperature=tuple(knots))
        )
        return dataclasses.replace(scene, layers=tuple(layers))
    if change in ("ambient", "h_top"):
        env = scene.environment
        value = getattr(env, change) + 1.0
        return dataclasses.replace(scene, environment=dataclasses.replace(env, **{change: value}))
    assert change == "power"
    heater = dataclasses.replace(scene.heater, power=scene.heater.power * 1.2)
    return dataclasses.replace(scene, heater=heater)


def test_a_warm_cache_gives_the_same_result_as_a_cold_one() -> None:
    sc = _short(dt=1e-2)
    cold = plant.simulate(sc)
    info = fidelity_cache.fidelity_cache_info()
    assert (info["misses"], info["size"]) == (1, 1)
    warm = plant.simulate(sc)
    assert fidelity_cache.fidelity_cache_info()["hits"] >= 1
    _same(warm, cold)


@pytest.mark.parametrize("change", ["thickness", "shrink", "ambient", "h_top", "power"])
def test_a_changed_thermal_parameter_misses(change: str) -> None:
    sc = _short()
    base = plant.simulate(sc)
    other = _perturbed(sc, change)
    misses = fidelity_cache.fidelity_cache_info()["misses"]
    got = plant.simulate(other)
    assert fidelity_cache.fidelity_cache_info()["misses"] == misses + 1
    assert not np.array_equal(got.curvature, base.curvature)  # the change matters
    _same(got, _fresh(other))  # and nothing of the first problem was reused


def test_a_changed_schedule_tolerance_or_grid_hits_and_is_not_stale() -> None:
    sc = _short()
    plant.simulate(sc)
    variants = [
        sc.with_schedule(Schedule("pulsed", period=10.0, on_time=4.0)),
        sc.with_schedule(Schedule("duty", period=5.0, duty=(0.9, 0.3, 0.6))),
        dataclasses.replace(sc, name="renamed"),
        dataclasses.replace(
            sc,
            simulation=dataclasses.replace(
                sc.simulation,
                dt=0.01,
                tolerance=dataclasses.replace(sc.simulation.tolerance, radius=1e-4),
            ),
        ),
    ]
    for other in variants:
        info = fidelity_cache.fidelity_cache_info()
        got = plant.simulate(other)
        after = fidelity_cache.fidelity_cache_info()
        assert after["misses"] == info["misses"] and after["hits"] > info["hits"], other
        assert got.info["n_modes"] >= 1
        expected = _fresh(other)
        _same(got, expected)
        plant.simulate(sc)  # the first problem back in the cache for the next variant


def test_every_thermal_field_is_in_the_key() -> None:
    """Any numeric field of the layers, environment or heater (not its schedule) is in the key.

    Generic: whatever fields these dataclasses have.
    """
    sc = _short()
    key = fidelity_cache.thermal_key(sc)
    parts: list[tuple[str, Any]] = [("environment", sc.environment), ("heater", sc.heater)]
    parts += [(f"layers.{i}", layer) for i, layer in enumerate(sc.layers)]
    checked = 0
    for where, part in parts:
        for f in dataclasses.fields(part):
            value = getattr(part, f.name)
            numeric = isinstance(value, int | float) and not isinstance(value, bool)
            if f.name == "schedule" or not numeric:
                continue
            changed = dataclasses.replace(part, **{f.name: value + 1})
            if where.startswith("layers."):
                layers = list(sc.layers)
                layers[int(where.split(".")[1])] = changed
                other = dataclasses.replace(sc, layers=tuple(layers))
            else:
                other = dataclasses.replace(sc, **{where: changed})
            assert fidelity_cache.thermal_key(other) != key, (where, f.name)
            checked += 1
    assert checked >= 12
    schedule = Schedule("constant")
    assert fidelity_cache.thermal_key(sc.with_schedule(schedule)) == key


def test_the_cache_is_bounded() -> None:
    sc = _short(dt=5.0)
    for i in range(fidelity_cache.CACHE_SIZE + 5):
        env = dataclasses.replace(sc.environment, ambient=20.0 + 0.1 * i)
        plant.choose_fidelity(dataclasses.replace(sc, environment=env))
    info = fidelity_cache.fidelity_cache_info()
    assert info["size"] == info["max_size"] == fidelity_cache.CACHE_SIZE
    assert info["misses"] == fidelity_cache.CACHE_SIZE + 5


def test_the_radius_driven_mode_search_is_the_same_warm() -> None:
    """A tight radius tolerance makes the choice search more modes (plants beyond the cache's)."""
    data: dict[str, Any] = plant.scene_to_dict(plant.load_scene("paper-printed-pulsed"))
    data["simulation"].update(duration=26.0, dt=1e-3)
    data["simulation"]["tolerance"] = {"temperature": 1.0, "radius": 1e-4}
    sc = plant.load_scene(data)
    cold = plant.simulate(sc)
    assert "radius" in cold.info["fidelity"]["n_modes"]
    _same(plant.simulate(sc), cold)


@pytest.mark.parametrize(
    "initial",
    [
        {"z": [0.0, 0.55e-3], "temperature": [50.0, 30.0]},
        {"orbit": True},
    ],
)
def test_new_physics_scenes_warm_equal_cold(initial: dict[str, Any]) -> None:
    """Another tolerance or schedule of the same problem must not leak through the cache."""
    data: dict[str, Any] = plant.scene_to_dict(plant.load_scene("paper-printed-pulsed"))
    data["simulation"] = {"duration": 12.0, "dt": 0.05, "tolerance": {"temperature": 0.01}}
    data["heater"]["schedule"] = {"kind": "pulsed", "period": 6.0, "on_time": 4.0}
    data["environment"]["ambient_bottom"] = 35.0
    data["initial"] = initial
    first = plant.load_scene(data)
    data["simulation"]["tolerance"] = {"temperature": 1e-3, "radius": 1e-4}
    data["heater"]["schedule"] = {"kind": "pulsed", "period": 5.0, "on_time": 1.0}
    second = plant.load_scene(data)
    plant.simulate(first)
    warm = plant.simulate(second)
    _same(warm, _fresh(second))
