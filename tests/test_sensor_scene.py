"""The [sensor] scene table, the curvature sensor keys of uncertainty sets, the sensor model."""

from __future__ import annotations

import numpy as np
import pytest

import plant
from controllers import (
    CurvatureSensor,
    ModalModel,
    OpenLoopGait,
    design_plant,
    design_pulsed_gait,
    sensor_models,
    simulate_closed_loop,
)
from plant import SceneError, scene_to_dict


@pytest.fixture(scope="module")
def scene() -> plant.Scene:
    return plant.load_scene("gait-default")


def _with(scene: plant.Scene, **sections: object) -> dict:
    data = scene_to_dict(scene)
    data.pop("uncertainty", None)
    data.update(sections)
    return data


def test_gait_default_has_a_camera(scene) -> None:
    assert scene.sensor is not None
    cam = scene.sensor.curvature
    assert cam is not None
    assert (cam.rate, cam.noise, cam.latency, cam.dropout) == (10.0, 0.02, 0.1, 0.0)
    assert (scene.sensor.thermometer.noise, scene.sensor.thermometer.bias) == (0.0, 0.0)


def test_sensor_table_round_trips_and_survives_override(scene, tmp_path) -> None:
    assert plant.load_scene(scene_to_dict(scene)) == scene
    path = plant.dump_scene_toml(scene, tmp_path / "s.toml")
    assert plant.load_scene(path) == scene
    assert plant.override(scene, {"ambient": 20.0}).sensor == scene.sensor


@pytest.mark.parametrize(
    ("sensor", "key"),
    [
        ({"noise": -0.1}, "sensor.noise"),
        ({"bias": float("nan")}, "sensor.bias"),
        ({"gain": 1.0}, "sensor.gain"),
        ({"curvature": {"noise": 0.01}}, "sensor.curvature.rate"),
        ({"curvature": {"rate": 0.0}}, "sensor.curvature.rate"),
        ({"curvature": {"rate": 1e6}}, "sensor.curvature.rate"),
        ({"curvature": {"rate": 10.0, "noise": 1.5}}, "sensor.curvature.noise"),
        ({"curvature": {"rate": 10.0, "latency": -1.0}}, "sensor.curvature.latency"),
        ({"curvature": {"rate": 10.0, "dropout": 1.0}}, "sensor.curvature.dropout"),
        ({"curvature": {"rate": 10.0, "blur": 1.0}}, "sensor.curvature.blur"),
    ],
)
def test_bad_sensor_values_name_the_key(scene, sensor, key) -> None:
    with pytest.raises(SceneError) as info:
        plant.load_scene(_with(scene, sensor=sensor))
    assert info.value.key == key


def test_uncertainty_varies_the_camera_and_split_routes_it(scene) -> None:
    data = _with(scene)
    data["uncertainty"] = {
        "sensor.noise": [0.0, 0.5],
        "sensor.curvature.noise": [0.0, 0.05],
        "sensor.curvature.latency": [0.0, 0.3],
    }
    uset = plant.load_scene(data).uncertainty
    assert uset is not None and len(uset.corners()) == 8
    overrides, sensor = uset.split(uset.corners()[-1])
    assert overrides == {}
    assert sensor == {"noise": 0.5, "curvature.noise": 0.05, "curvature.latency": 0.3}
    thermometer, camera = sensor_models(plant.load_scene(data), sensor, seed=3)
    assert thermometer.noise == 0.5
    assert camera is not None
    assert (camera.rate, camera.noise, camera.latency) == (10.0, 0.05, 0.3)
    for bad, key in [
        ({"sensor.curvature.dropout": [0.0, 1.0]}, "uncertainty.sensor.curvature.dropout"),
        ({"sensor.curvature.rate": [0.0, 10.0]}, "uncertainty.sensor.curvature.rate"),
        ({"sensor.curvature.noise": [-0.01, 0.0]}, "uncertainty.sensor.curvature.noise"),
        ({"sensor.camera": [0.0, 1.0]}, "uncertainty.sensor.camera"),
    ]:
        data["uncertainty"] = bad
        with pytest.raises(SceneError) as info:
            plant.load_scene(data)
        assert info.value.key == key
    with pytest.raises(ValueError, match="unknown sensor setting"):
        sensor_models(scene, {"curvature.blur": 1.0})


class _Watcher(OpenLoopGait):
    """The open-loop gait with a camera: keeps every frame and the slot it arrived at."""

    def reset(self) -> None:
        super().reset()
        self.steps = 0
        self.frames: list[tuple[float, float, float | None]] = []

    def step(self, t: float, measurement: float | None) -> float:
        self.steps += 1
        return super().step(t, measurement)

    def observe_curvature(self, t: float, radius_mm: float | None) -> None:
        # called before the step of the slot starting at steps × sample_time: its delivery
        self.frames.append((self.steps * self.sample_time, t, radius_mm))


@pytest.fixture(scope="module")
def gait(scene):
    return design_pulsed_gait(ModalModel(design_plant(scene)))


def test_camera_rate_latency_noise_and_dropout(scene, gait) -> None:
    watcher = _Watcher(gait, 0.4, 0.5)
    camera = CurvatureSensor(rate=10.0, noise=0.02, latency=0.1, dropout=0.1, seed=11)
    run = simulate_closed_loop(scene, watcher, cycles=8, curvature_sensor=camera)
    assert run.frames is not None
    taken = run.frames[:, 0]
    # one frame every 0.1 s from t = 0 (the last ones still in flight at the end)
    np.testing.assert_allclose(np.diff(taken), 0.1, atol=1e-9)
    assert taken[0] == 0.0 and 200.0 - 0.6 - 1e-9 <= taken[-1] < 200.0
    # delivered at the first slot start at least the latency after the frame was taken
    delays = np.array([due - t for due, t, _ in watcher.frames])
    assert delays.min() >= 0.1 - 1e-9 and delays.max() <= 0.1 + 0.5 + 1e-9
    measured, true = run.frames[:, 2], run.frames[:, 1]
    lost = np.isnan(measured)
    assert 0.07 < lost.mean() < 0.13  # dropout 0.1 over ~2000 frames
    ok = ~lost & np.isfinite(true)
    rel = measured[ok] / true[ok] - 1.0
    assert abs(np.std(rel) - 0.02) < 0.002 and abs(np.mean(rel)) < 0.002
    # the true radius of a frame is the harness's own radius where their times coincide
    at_slots = np.isin(np.round(run.t, 9), np.round(taken, 9))
    common = np.isin(np.round(taken, 9), np.round(run.t, 9))
    np.testing.assert_allclose(run.radius_mm[at_slots][1:50], true[common][1:50], rtol=1e-9)


def test_a_controller_without_observe_curvature_runs_bit_identically(scene, gait) -> None:
    plain = simulate_closed_loop(scene, OpenLoopGait(gait, 0.4, 0.5), cycles=4)
    camera = CurvatureSensor(rate=10.0, noise=0.02, latency=0.1, seed=1)
    again = simulate_closed_loop(
        scene, OpenLoopGait(gait, 0.4, 0.5), cycles=4, curvature_sensor=camera
    )
    assert again.frames is None
    for name in ("t", "T_heater", "curvature", "power", "duty"):
        np.testing.assert_array_equal(getattr(plain, name), getattr(again, name))


def test_camera_ranges_need_a_camera_and_a_sane_rate() -> None:
    data = plant.scene_to_dict(plant.load_scene("gait-default"))
    no_camera = dict(data)
    no_camera["sensor"] = {"noise": 0.0, "bias": 0.0}
    no_camera["uncertainty"] = {"sensor.curvature.noise": [0.0, 0.05]}
    with pytest.raises(plant.SceneError, match=r"uncertainty\.sensor\.curvature\.noise"):
        plant.load_scene(no_camera)
    no_camera["uncertainty"] = {
        "sensor.curvature.noise": [0.0, 0.05],
        "sensor.curvature.rate": [5.0, 10.0],  # a rate range adds the camera
    }
    assert plant.load_scene(no_camera).uncertainty is not None
    fast = dict(data)
    fast["uncertainty"] = {"sensor.curvature.rate": [1.0, 1e6]}
    with pytest.raises(plant.SceneError, match=r"uncertainty\.sensor\.curvature\.rate.*exceeds"):
        plant.load_scene(fast)
