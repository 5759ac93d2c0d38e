"""The closed loop's cheaper steps give the plain steps' numbers bit for bit (issue 11, speed).

Each faster path of a certification run (the true plant's basis kept per thermal stack, the
filter and the cold-hold regression advanced stacked, a PWM slot's rises computed once, the
exponent of a power-of-two slot in one product) is checked here against the plain computation
it replaces, written out independently, with exact equality.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import plant
from controllers import design_controller, design_plant
from controllers.closed_loop import true_plant
from controllers.cold_hold import _forced_rise, _hold_terms, _slot_end, _slot_ends
from controllers.design_model import ModalModel
from plant import Plant
from plant.scene import override


@pytest.fixture(scope="module")
def scene() -> plant.Scene:
    return plant.load_scene("gait-default")


def test_true_plant_of_a_kept_basis_is_the_plain_build(scene) -> None:
    # the corners of a set share a stack: the second run's plant reuses the first one's basis
    for ambient in (15.0, 35.0):
        changes = {"h_top": 9.0, "ambient": ambient, "layers.1.shrink_shift": 2.0}
        kept, _ = true_plant(scene, changes)
        plain = Plant.build(override(scene, changes), n_modes=24, quadrature_points=8)
        for name in ("gain_per_watt", "feedthrough_per_watt", "output_matrix", "z_outputs"):
            assert np.array_equal(getattr(kept, name), getattr(plain, name)), name
        assert np.array_equal(kept.base_temperature, plain.base_temperature)
        assert np.array_equal(kept.basis.rates, plain.basis.rates)
        assert np.array_equal(kept.basis.coefficients, plain.basis.coefficients)
        assert not kept.basis.rates.flags.writeable  # shared between plants: read-only


@pytest.mark.parametrize(
    "changes",
    [
        {"h_top": 12.5},
        {"h_bottom": 12.5},
        {"layers.1.diffusivity": 1.6e-6},
        {"layers.1.conductivity": 0.41},
        {"layers.0.thickness": 5.1e-5},
    ],
)
def test_a_kept_basis_is_never_another_stacks(scene, changes) -> None:
    # with the nominal stack's basis kept, a stack differing in one thermal datum gets its own
    true_plant(scene, {})
    kept, _ = true_plant(scene, changes)
    plain = Plant.build(override(scene, changes), n_modes=24, quadrature_points=8)
    assert np.array_equal(kept.basis.rates, plain.basis.rates)
    assert np.array_equal(kept.basis.coefficients, plain.basis.coefficients)
    assert np.array_equal(kept.gain_per_watt, plain.gain_per_watt)


def test_stacked_predict_is_both_predicts(scene) -> None:
    pi = design_controller(scene, "pi")
    cold, kf = pi.cold, pi.estimator
    assert cold is not None and cold.model is kf.model
    rng = np.random.default_rng(7)
    pi.reset()
    kf.x = rng.standard_normal(kf.n + 1) * 10.0
    cold.state = rng.standard_normal(kf.n) * 10.0
    cold.sensitivity = 3.0
    start = (kf.x.copy(), cold.state.copy())
    slots = [pi.heater.segments(float(d), 0.5) for d in (0.0, 1.0, 0.37, rng.uniform())]
    for segments in slots:
        # the plain steps, written out: each state advanced segment by segment on its own
        x_kf, x_cold, s = start[0][: kf.n].copy(), start[1].copy(), cold.sensitivity
        for duration, power in segments:
            rate, gain = float(kf.model.rates[0]), float(kf.model.gain_per_watt[0])
            decay = np.exp(-kf.model.rates * duration)
            steady = gain * power / rate
            s = (
                np.exp(-rate * duration) * s
                - steady * (1.0 - np.exp(-rate * duration)) / rate
                - (float(x_cold[0]) - steady) * duration * np.exp(-rate * duration)
            )
            eq = kf.model.gain_per_watt * power / kf.model.rates
            x_kf = x_kf * decay if power == 0.0 else eq + (x_kf - eq) * decay
            x_cold = x_cold * decay if power == 0.0 else eq + (x_cold - eq) * decay
        kf.x, cold.state = start[0].copy(), start[1].copy()
        before = cold.sensitivity
        cold.predict_with(kf, segments)
        assert np.array_equal(kf.x[: kf.n], x_kf)
        assert kf.x[-1] == start[0][-1]  # the offset is not advanced
        assert np.array_equal(cold.state, x_cold)
        assert cold.sensitivity == pytest.approx(float(s), rel=1e-12)
        assert kf.last_power == cold.last_power == segments[-1][1]
        cold.sensitivity = before


def test_slot_rises_and_the_power_of_two_exponent_are_the_plain_expression(scene) -> None:
    model = ModalModel(design_plant(scene))
    pi = design_controller(scene, "pi")
    heater = pi.heater
    rng = np.random.default_rng(11)
    for slot in (0.5, 0.3):  # a power of two (the one-product exponent) and not
        terms = _hold_terms(model, heater, slot)
        assert (terms.neg_rates_slot is not None) == (slot == 0.5)

        def plain(duty: float, slot: float = slot, forced: np.ndarray = terms.forced) -> float:
            # the slot end's forced part as one expression: e^{−μ(1−d)s} − e^{−μ s}
            on = np.exp(-model.rates * (1.0 - duty) * slot) - np.exp(-model.rates * slot)
            return float(forced @ on)

        assert terms.rise_off == plain(0.0) and terms.rise_full == plain(1.0)
        for duty in rng.uniform(0.0, 1.0, 200):
            assert _forced_rise(terms, float(duty), slot) == plain(float(duty))
        x = rng.standard_normal(model.n_states) * 10.0
        free, off, full = _slot_ends(terms, x, slot)
        assert off == _slot_end(dataclasses.replace(terms, slot=-1.0), free, 0.0, slot)
        assert (off, full) == (free + plain(0.0), free + plain(1.0))
