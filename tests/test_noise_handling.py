"""Noise handling of the PI gait: the power it applied in reaction to a reading is known."""

from __future__ import annotations

import copy

import numpy as np
import pytest

import plant
from controllers import HeaterSensor, design_controller, simulate_closed_loop


class _KickedSensor(HeaterSensor):
    """A noise-free thermometer that reads ``kick`` [K] off in the slots ``slots``."""

    def __init__(self, kick: float, slots: range) -> None:
        super().__init__()
        self.kick, self.slots, self.count = kick, slots, 0

    def read(self, true_temperature: float) -> float | None:
        value = super().read(true_temperature)
        off = self.kick if self.count in self.slots else 0.0
        self.count += 1
        return None if value is None else value + off


@pytest.fixture(scope="module")
def scene() -> plant.Scene:
    return plant.load_scene("gait-default")


def _trough_shift(scene: plant.Scene, pi, weight: float) -> float:
    """True heater-temperature change [K] at the end of cycle 6 from a 2 K low reading.

    The reading is low during the cycle's hold (slots 320-325, 10-13 s into the cycle).
    """
    troughs = []
    for kick in (0.0, -2.0):
        controller = copy.deepcopy(pi)
        controller.excursion_weight = weight
        sensor = _KickedSensor(kick, range(320, 326))
        run = simulate_closed_loop(scene, controller, sensor=sensor, cycles=8)
        troughs.append(float(run.T_heater[np.argmin(np.abs(run.t - 175.0))]))
    return troughs[1] - troughs[0]


def test_heating_end_cancels_the_holds_reaction_to_a_bad_reading(scene) -> None:
    # The PI answers the low readings with more power, which warms the true strip and its trough.
    # Ending the heating by the model-predicted effect of that power cancels the weight's share:
    # measured +0.10 K without the compensation, +0.02 K at 0.7, -0.01 K at 1 (the design model
    # has 12 modes, the true strip 24).
    pi = design_controller(scene, "pi")
    plain = _trough_shift(scene, pi, 0.0)
    assert plain > 0.05
    assert abs(_trough_shift(scene, pi, 0.7)) < 0.4 * plain
    assert abs(_trough_shift(scene, pi, 1.0)) < 0.25 * plain
