"""Noise handling of the PI gait: the power it applied in reaction to a reading is known."""

from __future__ import annotations

import copy

import numpy as np
import pytest

import plant
from controllers import HeaterSensor, simulate_closed_loop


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
    from controllers.pi import design_pi_gait
    from experiments.cases import design_plant

    pi = design_pi_gait(design_plant(scene), cold_hold=0.0)  # the compensation is for cooling
    plain = _trough_shift(scene, pi, 0.0)
    assert plain > 0.05
    assert abs(_trough_shift(scene, pi, 0.7)) < 0.4 * plain
    assert abs(_trough_shift(scene, pi, 1.0)) < 0.25 * plain


# --- the cold hold (controllers/cold_hold.py) ---------------------------------------------------


@pytest.fixture(scope="module")
def design(scene):
    from experiments.cases import design_plant

    return design_plant(scene)


def test_cold_hold_peaks_at_the_target_from_any_cooling_state(design) -> None:
    # The premise of the cold hold: once the heater plane is held at the aim, the cold-edge
    # radius no longer depends on the state cooling left.  Aim: the band's large edge 1.5 %
    # inside (the design margin), 27.4 * 0.985 = 26.989 mm.
    from controllers import ModalModel
    from controllers.cold_hold import cold_hold_point, hold_duty
    from controllers.pi import design_pi_gait
    from plant import radius_mm

    gait = design_pi_gait(design, cold_hold=0.0)
    model, heater, slot = ModalModel(design), gait.heater, gait.sample_time
    x_hot = model.steady_state(gait.targets.power_hot)
    point = cold_hold_point(model, heater, slot, 27.4 * 0.985, x_hot)
    assert point.T_cold == pytest.approx(gait.targets.T_trough, abs=0.1)  # cooling's own trough
    peaks = []
    for cooling in (4.0, 4.3, 4.6):  # 0.9-3.4 K above the aim when the hold starts
        x = model.advance(x_hot, cooling, 0.0)
        assert float(model.heater_temperature(x, 0.0)[0]) > point.T_cold + 0.9
        for _ in range(4):
            segments = heater.segments(hold_duty(model, heater, x, slot, point.T_cold), slot)
            _, xs, ps = model.trajectory(x, segments, 16, power_before=0.0)
            x = model.run(x, segments)
        assert float(model.heater_temperature(x, 0.0)[0]) == pytest.approx(point.T_cold, abs=1e-4)
        peaks.append(float(np.max(radius_mm(model.outputs(xs, ps).curvature))))
    assert peaks == pytest.approx([27.4 * 0.985] * 3, abs=0.05)


def test_slow_sensitivity_is_the_derivative_by_the_rate() -> None:
    from controllers.cold_hold import slow_sensitivity

    def x_end(rate: float) -> float:  # x' = -rate x + b p over 1.5 s at 0.3 W, then 0.7 s off
        b, x = 2.0, 5.0
        for duration, power in ((1.5, 0.3), (0.7, 0.0)):
            steady = b * power / rate
            x = steady + (x - steady) * np.exp(-rate * duration)
        return float(x)

    x, s = 5.0, 0.0
    for duration, power in ((1.5, 0.3), (0.7, 0.0)):
        x, s = slow_sensitivity(x, s, 0.4, 2.0, duration, power)
    assert x == pytest.approx(x_end(0.4), rel=1e-12)
    assert s == pytest.approx((x_end(0.4 + 1e-6) - x_end(0.4 - 1e-6)) / 2e-6, rel=1e-6)


def test_cold_hold_regression_recovers_an_output_error(design) -> None:
    # readings = model + 0.4 K + 0.01 K per unit of the slow mode, noise-free: one cycle's fit
    from controllers import ModalModel
    from controllers.cold_hold import ColdHoldRegression

    reg = ColdHoldRegression(ModalModel(design))
    reg.reset()
    for k in range(40):
        reading = reg.heater_temperature() + 0.4 + 0.01 * float(reg.state[0])
        reg.observe(reading)
        reg.predict([(0.5, 0.3 if k % 10 < 6 else 0.0)])
    reg.end_cycle(learn=True)
    assert reg.coef == pytest.approx([0.4, 0.01, 0.0], abs=1e-6)
    assert reg.level() - reg.heater_temperature() == pytest.approx(
        0.4 + 0.01 * float(reg.state[0]), abs=1e-6
    )


@pytest.mark.parametrize("case", ["nominal", "h x0.75", "h x1.25", "P_max x0.9"])
def test_cold_hold_keeps_the_band_on_mismatched_strips(scene, design, case) -> None:
    from controllers import band_check
    from controllers.pi import design_pi_gait
    from experiments.cases import CASES, run_case

    gait = design_pi_gait(design, cold_hold=2.0)
    overrides, sensor = CASES[case]
    summary = run_case(scene, gait, overrides, sensor, cycles=10).summary
    assert band_check(summary, (4.2, 27.4))
    if case == "nominal":  # the hold is at the aim from the first evaluated cycle
        assert summary["cycle_max_radius_mm"] == pytest.approx([27.4 * 0.985] * 10, abs=0.05)


def test_a_period_too_short_for_the_cold_hold_gives_the_gait_without_it(design) -> None:
    from controllers import Infeasible
    from controllers.pi import design_pi_gait, pi_gait_targets

    plain = design_pi_gait(design, cold_hold=0.0, period=6.5)  # 1.66 s of heating
    assert plain.targets.heat_time < 2.0  # so a 2 s hold leaves no time to heat
    with pytest.raises(Infeasible, match="cold hold"):
        pi_gait_targets(plain.model, plain_goal(design, 6.5), radii(), 0.95, 2.0)
    gait = design_pi_gait(design, period=6.5)
    assert gait.cold_hold == 0.0 and gait.cold is None and gait.targets.cold is None
    assert gait.targets == plain.targets


def test_cycle_regulator_drops_a_cold_hold_its_start_up_cannot_reach(design) -> None:
    """At a 12 s period the first cycle's knobs cannot reach the hold's trough: no hold then.

    The reference is the model's own prediction of the first cycle from ambient, against the
    regulator's (peak, trough) targets. With the hold at 12 s the knob solve once ended on the
    bound corner (0.4 W, 1 s), 47 K and 29 K short, silently; since the solve differences
    downwards at a bound it misses by about 3.5 K / 2.6 K, still too far, so the hold is dropped.
    """
    from controllers.cycle import design_cycle_regulator

    for period, hold in ((25.0, 2.0), (14.0, 2.0), (12.0, 0.0)):
        regulator = design_cycle_regulator(design, period=period)
        assert regulator.cold_hold == hold
        x0 = np.zeros(regulator.estimator.model.n_states)
        first = regulator.predict(x0, regulator.startup_knobs(), offset=0.0)
        assert np.all(np.abs(first - regulator.target) < 0.05), (period, first - regulator.target)
    with pytest.raises(ValueError, match="cold_hold"):
        design_cycle_regulator(design, cold_hold=float("nan"))


@pytest.mark.parametrize(
    ("key", "value"),
    [("cold_hold", float("nan")), ("cold_hold", -1.0), ("cold_forget", 1.0), ("cold_prior", 0.0)],
)
def test_pi_gait_refuses_cold_hold_settings_out_of_range(design, key, value) -> None:
    from controllers.pi import design_pi_gait

    with pytest.raises(ValueError, match=key):
        design_pi_gait(design, **{key: value})


def plain_goal(design, period: float):
    from controllers import GaitSpec

    return GaitSpec.resolve(design.scene, None, period=period)


def radii() -> tuple[float, float]:
    return (4.2 * 1.01, 27.4 * 0.985)


@pytest.mark.parametrize("case", ["nominal", "h x0.75", "h x1.25", "ambient 20 C"])
def test_cycle_regulator_cold_hold_keeps_the_band(scene, design, case) -> None:
    from controllers import band_check
    from controllers.cycle import design_cycle_regulator
    from experiments.cases import CASES, run_case

    regulator = design_cycle_regulator(design)  # the 2 s cold hold is the default
    assert regulator.cold_hold == 2.0 and regulator.cold is not None
    overrides, sensor = CASES[case]
    summary = run_case(scene, regulator, overrides, sensor, cycles=10).summary
    assert band_check(summary, (4.2, 27.4))
    if case == "nominal":
        assert summary["cycle_max_radius_mm"] == pytest.approx([27.4 * 0.985] * 10, abs=0.05)
    plain = design_cycle_regulator(design, cold_hold=0.0)
    assert plain.cold is None and plain.y_ref[1] != regulator.y_ref[1]


def test_hold_duty_reaches_the_reading_with_a_continuous_heater(design) -> None:
    # The slot end as the thermometer reads it: with a continuous heater the reading carries the
    # feedthrough of the slot's own power (0.086 K/W on gait-default, about 0.01 K at this duty).
    # Reference: the model stepped over the chosen duty's segment.
    from controllers import ModalModel
    from controllers.actuators import Heater
    from controllers.cold_hold import hold_duty

    model, slot = ModalModel(design), 0.5
    heater = Heater(power_max=0.4, pwm_period=0.0)
    for power, shift in ((0.1, -0.3), (0.15, 0.0), (0.2, 0.4)):
        x = model.steady_state(power)
        target = model.heater_at(x, power) + shift
        duty = hold_duty(model, heater, x, slot, target)
        assert 0.0 < duty < 1.0
        ((length, applied),) = heater.segments(duty, slot)
        reading = model.heater_at(model.advance(x, length, applied), applied)
        assert reading == pytest.approx(target, abs=1e-4)
