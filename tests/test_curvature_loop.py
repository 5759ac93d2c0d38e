"""The curvature loop: window statistics, registry entry, correcting what a thermometer misses."""

from __future__ import annotations

import math

import numpy as np
import pytest

import plant
from controllers import (
    CurvatureLoop,
    HeaterSensor,
    band_check,
    design_controller,
    design_plant,
    simulate_closed_loop,
)
from controllers.curvature_loop import design_curvature_loop, hot_level, window_offset
from controllers.registry import scene_controllers

BAND = (4.2, 27.4)


@pytest.fixture(scope="module")
def scene() -> plant.Scene:
    return plant.load_scene("gait-default")


@pytest.fixture(scope="module")
def controllers(scene):
    """The PI gait and the once-per-cycle outer loop around it (``outer_only``)."""
    design = design_plant(scene)
    return {
        "pi": design_controller(scene, "pi", design),
        "curvature": design_curvature_loop(design, "pi", outer_only=True),
    }


def test_hot_level_is_the_best_sliding_window_mean() -> None:
    rng = np.random.default_rng(0)
    times = np.round(np.arange(0.0, 10.0, 0.1), 10)
    values = np.sin(times) + 0.1 * rng.standard_normal(times.size)
    samples = [(float(t), float(v)) for t, v in zip(times, values, strict=True)]
    samples[7] = (samples[7][0], None)  # a lost frame is left out
    centre, level = hot_level(samples, 1.0, 9.0, 0.5)
    best = -math.inf
    for c in times[(times >= 1.0) & (times <= 9.0)]:  # brute force over every centre
        near = [v for t, v in samples if abs(t - c) <= 0.5 + 1e-9 and v is not None]
        if len(near) >= 3 and np.mean(near) > best:
            best, where = float(np.mean(near)), float(c)
    assert level == pytest.approx(best, rel=1e-12) and centre == pytest.approx(where)
    assert hot_level([(0.0, None)], 0.0, 1.0, 0.5) is None


def test_window_offset_compares_frame_by_frame() -> None:
    def nominal(phase: np.ndarray) -> np.ndarray:
        return 2.0 * phase

    samples = [(10.0, 1.0), (10.5, 3.0), (11.0, None), (12.0, 100.0)]
    # window [0, 1] s after an anchor at 10 s, nominal phase origin 0.5 s: phases 0.5, 1.0
    got = window_offset(samples, (0.0, 1.0), nominal, 10.0, 0.5, min_samples=2)
    assert got == pytest.approx(((1.0 - 1.0) + (3.0 - 2.0)) / 2)
    assert window_offset(samples, (0.0, 1.0), nominal, 10.0, 0.5, min_samples=3) is None


def test_registry_offers_curvature_only_with_a_camera(scene) -> None:
    assert scene_controllers(scene)[-1] == "curvature"
    bare = plant.load_scene("paper-calibrated-pulsed")
    assert "curvature" not in scene_controllers(bare)
    data = plant.scene_to_dict(scene)
    data["sensor"] = {"noise": 0.0}
    data.pop("uncertainty")
    with pytest.raises(ValueError, match=r"\[sensor.curvature\]"):
        design_controller(plant.load_scene(data), "curvature")


@pytest.mark.parametrize(
    ("overrides", "bias"),
    [({"layers.1.shrink_shift": 2.0}, -1.0), ({"layers.1.shrink_shift": -2.0}, 1.0)],
)
def test_curvature_loop_corrects_what_the_thermometer_misses(
    scene, controllers, overrides, bias
) -> None:
    """A shrink-curve shift and a thermometer bias: the PI holds the wrong temperatures."""
    runs = {
        name: simulate_closed_loop(
            scene,
            c,
            overrides,
            sensor=HeaterSensor(bias=bias, seed=3),
            cycles=14,
            startup_cycles=6,
        )
        for name, c in controllers.items()
    }
    assert not band_check(runs["pi"].summary, BAND)  # the temperature loop alone misses it
    summary = runs["curvature"].summary
    assert band_check(summary, BAND), (summary["min_radius_mm"], summary["max_radius_mm"])
    assert summary["temperature_ok"]
    loop = controllers["curvature"]
    assert isinstance(loop, CurvatureLoop)
    # both aims moved by about the bias plus the shift (a reading 1 K low needs an aim 1 K
    # lower, a shrink curve 2 K later a strip 2 K warmer): what the thermometer cannot see
    expected = bias + overrides["layers.1.shrink_shift"]
    assert [loop.hot_correction, loop.shifts[1]] == pytest.approx([expected, expected], abs=0.5)


def test_curvature_loop_without_frames_is_its_inner_loop(scene, controllers) -> None:
    """No camera frames: no update, so the run is the inner PI's (trough law off)."""
    loop = controllers["curvature"]
    from controllers.curvature_sensor import CurvatureSensor

    blind = CurvatureSensor(rate=10.0, dropout=0.999999, seed=0)
    run = simulate_closed_loop(scene, loop, cycles=5, curvature_sensor=blind)
    assert not loop.history or all(math.isnan(h["cold"]) for h in loop.history)
    assert np.all(np.isnan(run.frames[:, 2]))
    # and the trace is the inner loop's own, run alone on the same strip (to round-off: the loop
    # adds its zero corrections to the inner loop's aims)
    alone = simulate_closed_loop(
        scene, loop.inner, cycles=5, curvature_sensor=CurvatureSensor(10.0, dropout=0.999999)
    )
    np.testing.assert_allclose(run.radius_mm, alone.radius_mm, rtol=1e-12)


def test_a_flat_strip_frame_is_curvature_zero_not_a_lost_frame(controllers) -> None:
    loop = controllers["curvature"]
    loop.reset()
    loop.observe_curvature(1.0, math.inf)
    loop.observe_curvature(1.1, None)
    assert loop._frames[-2:] == [(1.0, 0.0), (1.1, None)]
