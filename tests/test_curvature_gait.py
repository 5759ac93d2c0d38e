"""The camera-run curvature gait: its plan, its error statistics, and strips it holds."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import plant
from controllers import (
    CurvatureGait,
    HeaterSensor,
    ModalModel,
    band_check,
    design_controller,
    design_plant,
    sensor_models,
    simulate_closed_loop,
)
from controllers.curvature_loop import design_curvature_loop
from controllers.curvature_plan import (
    equivalent_temperature,
    extrapolated_turn,
    plan_duty,
    plan_step,
    slope_turn_error,
    window_error,
)
from controllers.curvature_sensor import CurvatureSensor

BAND = (4.2, 27.4)


@pytest.fixture(scope="module")
def scene() -> plant.Scene:
    return plant.load_scene("gait-default")


@pytest.fixture(scope="module")
def design(scene) -> plant.Plant:
    return design_plant(scene)


@pytest.fixture(scope="module")
def gait(design) -> CurvatureGait:
    loop = design_curvature_loop(design, "pi")
    assert isinstance(loop, CurvatureGait)
    return loop


@pytest.mark.parametrize("phase", [0.0, 2.5, 3.0, 3.25, 9.0, 19.75, 20.0, 24.5])
def test_plan_duty_is_the_slots_energy(phase: float) -> None:
    plan = np.array([3.3, 0.55, 20.1])
    grid = phase + (np.arange(100_000) + 0.5) * 0.5 / 100_000  # midpoints over the slot
    power = np.where(grid < plan[0], 1.0, np.where(grid < plan[2], plan[1], 0.0))
    assert plan_duty(phase, 0.5, plan) == pytest.approx(float(np.mean(power)), abs=1e-5)
    # a boost that ends after the heating end heats only until the heating end
    assert plan_duty(19.75, 0.5, np.array([30.0, 0.2, 20.0])) == pytest.approx(0.5)


def test_equivalent_temperature_reads_the_steady_heater_temperature(gait, design) -> None:
    model = ModalModel(design)
    kappa, temps = gait.design.static_map
    for power in (0.123, 0.17, 0.231, 0.262):  # between the map's grid points, 48-97 °C
        x = model.steady_state(power)
        out = model.outputs(x, power)
        radius = 1e3 / float(out.curvature[0])
        got = equivalent_temperature(radius, kappa, temps)
        assert got == pytest.approx(float(out.T_heater[0]), abs=0.05)
    # a flat strip reads the shrink onset, where the map starts
    assert equivalent_temperature(math.inf, kappa, temps) == pytest.approx(float(temps[0]))


def test_plan_step_cancels_the_error_within_the_bounds() -> None:
    rng = np.random.default_rng(4)
    jac = np.diag([4.0, 100.0, 4.5]) + 0.3 * rng.standard_normal((3, 3))
    plan = np.array([3.0, 0.5, 20.0])
    lower, upper = np.array([0.5, 0.0, 1.0]), np.array([24.0, 1.0, 24.0])
    big = np.array([10.0, 1.0, 10.0])
    error = np.array([0.4, -3.0, 1.2])
    step = plan_step(jac, error, plan, lower, upper, big)
    np.testing.assert_allclose(jac @ step, -error, atol=1e-12)
    # an entry that would cross its bound stops there, and the other rows still cancel
    error = np.array([0.4, -80.0, 1.2])
    step = plan_step(jac, error, plan, lower, upper, big)
    assert plan[1] + step[1] == pytest.approx(1.0)
    np.testing.assert_allclose((jac @ step)[[0, 2]], -error[[0, 2]], atol=1e-12)
    # an unmeasured error leaves its entry where it is
    step = plan_step(jac, np.array([math.nan, -3.0, 1.2]), plan, lower, upper, big)
    assert step[0] == 0.0
    np.testing.assert_allclose((jac @ step)[1:], [3.0, -1.2], atol=1e-12)


def test_window_error_compares_equivalent_temperatures() -> None:
    static_map = (np.array([0.0, 1000.0]), np.array([40.0, 140.0]))  # 0.1 K per 1/m
    nominal_phase, nominal_temp = np.array([0.0, 10.0]), np.array([50.0, 60.0])
    # radii 10 and 5 mm: 100 and 200 1/m, i.e. 50 and 60 °C; nominal at phases 1.5, 2.5
    frames = [(2.0, 10.0), (3.0, 5.0), (3.5, None), (9.0, 1.0)]
    got = window_error(frames, (2.0, 3.2), nominal_phase, nominal_temp, 0.5, static_map)
    assert got == pytest.approx(((50.0 - 51.5) + (60.0 - 52.5)) / 2)
    assert window_error(frames, (2.0, 3.2), nominal_phase, nominal_temp, 0.5, static_map, 3) is None


def test_slope_turn_error_removes_a_cooling_rate_mismatch(gait) -> None:
    """A strip c warmer at the onset, cooling s K/s faster: the estimate is c, window means not.

    Frames built from the nominal orbit's own equivalent temperatures (inverted through the
    static map) with the offset c and, before the period's end, the extra slope s.
    """
    d = gait.design
    c, s = 0.2, -1.5
    kappa, temps = d.static_map
    frames = []
    for p, temp in zip(d.phase, d.temperature, strict=True):
        strip = temp + c + (s * (p - d.period) if p <= d.period else 0.0)
        frames.append((float(p), 1e3 / float(np.interp(strip, temps, kappa))))
    assert slope_turn_error(frames, d) == pytest.approx(c, abs=0.02)
    lead = (d.windows[2][0] - d.turn_lead, d.windows[2][1])
    plain = window_error(frames, lead, d.phase, d.temperature, 0.0, d.static_map)
    assert plain is not None and abs(plain - c) > 0.1  # the uncorrected mean is biased


def test_extrapolated_turn_follows_the_strips_own_cooling(scene, gait) -> None:
    """A cycle that ends its heating 6 s early cools flat; its turn error against the model run.

    The reference is the run itself: the ideal thermometer's heater temperature at that cycle's
    end less at the end of the nominal cycle before it (measured: -17.29 K; the extrapolation
    along the nominal cooling gives -17.53 K).
    """
    d = gait.design
    plan = d.plan.copy()
    plan[2] = 14.0
    fixed = CurvatureGait(d, learning=False, scripted={2: plan})
    run = simulate_closed_loop(
        scene, fixed, duration=3 * d.period + 2 * d.slot, curvature_sensor=CurvatureSensor(50.0)
    )
    start = fixed.cycle_starts[2]
    t, radius = run.frames[:, 0], run.frames[:, 1]
    sel = (t >= start - 1e-9) & (t <= start + d.period + 0.9)
    frames = [(float(a - start), float(b)) for a, b in zip(t[sel], radius[sel], strict=True)]
    assert math.isinf(max(r for _, r in frames))  # it did cool past the shrink onset
    reading = run.measured
    at = [int(np.argmin(np.abs(run.t_measured - s))) for s in (start, start + d.period)]
    true_error = float(reading[at[1]] - reading[at[0]])
    assert true_error < -15.0
    got = extrapolated_turn(frames, plan, d)
    assert got == pytest.approx(true_error, abs=0.6)


def test_room_reading_survives_a_lost_first_reading(scene, gait) -> None:
    """Without the t = 0 reading the room is the first reading less the nominal rise by then.

    Reference: the strip's ambient plus the thermometer's bias; the first reading that came
    (0.5 s of full power later) is 6.3 K above it.
    """
    for overrides in ({"ambient": 30.0}, {"ambient": 15.0, "h_top": 15.0, "h_bottom": 15.0}):
        fixed = CurvatureGait(gait.design, learning=False)
        run = simulate_closed_loop(
            scene, fixed, overrides, sensor=HeaterSensor(bias=0.7), duration=gait.design.period
        )
        probe = CurvatureGait(gait.design)
        probe.cycle_starts = [0.0]
        readings = list(zip(run.t_measured.tolist(), run.measured.tolist(), strict=True))
        room = overrides["ambient"] + 0.7
        probe._first_readings = readings
        assert probe._room() == pytest.approx(room, abs=1e-9)
        probe._first_readings = readings[1:]  # the t = 0 reading lost
        assert readings[1][1] - room > 5.0
        assert probe._room() == pytest.approx(room, abs=0.1)


def test_registry_designs_the_camera_gait(scene) -> None:
    assert isinstance(design_controller(scene, "curvature"), CurvatureGait)


def test_without_frames_the_plan_stays_after_the_start(scene, gait) -> None:
    """No camera frame: after the first cycle's thermometer start no update moves the plan."""
    blind = CurvatureSensor(rate=10.0, dropout=0.999999, seed=0)
    simulate_closed_loop(scene, gait, cycles=5, curvature_sensor=blind)
    assert all(math.isnan(h["turn"]) and math.isnan(h["hold"]) for h in gait.history)
    for plan in gait._plans[2:]:
        np.testing.assert_array_equal(plan, gait._plans[1])


# Measured on the commit that added this test, 15 periods with 3 start-up cycles, seed 0
# (band 4.2-27.4 mm, +-2 %, every cycle within 5 % of both edges):
#   strip                                           old outer loop      camera-run gait
#   shift +2 K, bias -1 K, noise 0.5 K              fails 4.201-30.09   holds 4.283-27.14
#   ambient 15, h x1.25, 0.36 W, shift +2, bias +1  fails 4.211-40.61   holds 4.347-26.80
#   ambient 15 degC, h x1.25, noise 0.5 K           fails 4.219-37.07   holds 4.189-27.26
# (peaks 85-86 degC; the old loop's cold edge has not converged in the first evaluated cycles).
# Since the PI gait's cold hold, the old loop around it gives 4.202-27.40 mm (holds),
# 4.164-28.11 mm and 4.189-27.99 mm (both fail) on these strips; the last column is unchanged.
# With the slow-mode steps (controllers/curvature_model.py) the gait gives 4.284-27.18,
# 4.326-27.25 and 4.296-27.38 mm (peaks 84-86 degC).
STRIPS = [
    ({"layers.1.shrink_shift": 2.0}, {"bias": -1.0, "noise": 0.5}, False),
    (
        {"ambient": 15.0, "h_top": 15.0, "h_bottom": 15.0, "power_max": 0.36,
         "layers.1.shrink_shift": 2.0},
        {"noise": 0.5, "bias": 1.0},
        True,
    ),
    ({"ambient": 15.0, "h_top": 15.0, "h_bottom": 15.0}, {"noise": 0.5}, True),
]  # fmt: skip


@pytest.mark.parametrize(("overrides", "settings", "outer_fails"), STRIPS)
def test_camera_gait_holds_where_the_outer_loop_did_not(
    scene, design, gait, overrides, settings, outer_fails
) -> None:
    outer = design_curvature_loop(design, "pi", outer_only=True)
    runs = {}
    for name, controller in (("outer", outer), ("gait", gait)):
        thermometer, camera = sensor_models(scene, settings, seed=0)
        runs[name] = simulate_closed_loop(
            scene, controller, overrides, sensor=thermometer, curvature_sensor=camera, cycles=15
        )
    if outer_fails:  # the comparison the strip was chosen for
        assert not band_check(runs["outer"].summary, BAND)
    summary = runs["gait"].summary
    assert band_check(summary, BAND), (summary["min_radius_mm"], summary["max_radius_mm"])
    assert summary["temperature_ok"] and summary["peak_T_C"] < 120.0


def test_turn_duty_scale_multiplies_the_turns_duty_entry(gait) -> None:
    """Against the same gait without the options: only the duty column and its turn entry move.

    The heating gain scales the whole duty column, ``turn_duty_scale`` the turn's entry on top;
    no other entry changes.
    """

    def jacobian(turn_duty_scale: float, gain_ratio: float) -> np.ndarray:
        g = CurvatureGait(dataclasses.replace(gait.design, turn_duty_scale=turn_duty_scale))
        g.cycle_starts, g._frames, g.gain_ratio = [0.0], [], gain_ratio
        return g._jacobian(0)

    plain, scaled = jacobian(1.0, 1.0), jacobian(1.2, 1.3)
    np.testing.assert_array_equal(plain, gait.design.jacobian)  # no frames: no cooling scale
    ratio = scaled / plain
    np.testing.assert_allclose(ratio[:, [0, 2]], 1.0, rtol=1e-15)
    np.testing.assert_allclose(ratio[:2, 1], 1.3, rtol=1e-15)
    assert ratio[2, 1] == pytest.approx(1.3 * 1.2, rel=1e-15)


@pytest.mark.parametrize(("deadbeat_cycles", "share"), [(0, 0.5), (3, 1.0)])
def test_start_up_update_after_a_large_error_is_deadbeat(
    gait, deadbeat_cycles, share, monkeypatch
) -> None:
    """After a restart, the next update moves the whole way only with ``deadbeat_cycles``."""
    # without the start-up's own deadbeat updates (settle_cycles) and the model's step
    d = dataclasses.replace(
        gait.design, deadbeat_cycles=deadbeat_cycles, settle_cycles=0, model_step=False
    )
    g = CurvatureGait(d)
    g.cycle_starts = [0.0, d.period, 2 * d.period, 3 * d.period]
    g._plans = [d.plan.copy() for _ in range(4)]
    asked = d.plan + np.array([0.0, 0.05, 1.0])
    errors = iter([np.array([np.nan, 2.0, 0.0]), np.array([np.nan, 0.1, 0.0])])
    monkeypatch.setattr(g, "errors", lambda i: next(errors))
    monkeypatch.setattr(g, "_asked", lambda i, target: asked.copy())
    g._update(1)  # large hold error: a restart, the whole way
    np.testing.assert_allclose(g.plan[1:], asked[1:], rtol=1e-12)
    g.plan = d.plan.copy()
    g._update(2)  # small error: deadbeat only in the start-up after a restart
    np.testing.assert_allclose(g.plan[1:], (d.plan + share * (asked - d.plan))[1:], rtol=1e-12)


# Two corners of the default set that the Jacobian steps (the design before the slow mode's)
# failed in the first evaluated cycle, measured on the commit that added this test (15 periods,
# 3 start-up, the certificate's noise seeds): h 9/9 at 15 °C, 0.36 W, diffusivity x0.8, shift
# -2 K, bias -1 K: 4.278-28.73 mm before, 4.283-27.01 mm now; h 15/15 at 15 °C, 0.36 W,
# diffusivity x1.2, shift -2 K, bias -1 K: 4.242-28.15 mm before, 4.273-27.58 mm now.  The
# Jacobian steps run with the three-frame turn they had (turn_lead 0, no start-up cooling fit;
# with the six-frame turn or the cooling fit they hold the second corner too).
CORNERS = [
    ({"h_top": 9.0, "h_bottom": 9.0, "ambient": 15.0, "power_max": 0.36,
      "layers.1.diffusivity": 1.232e-6, "layers.1.shrink_shift": -2.0}, 2968811710),
    ({"h_top": 15.0, "h_bottom": 15.0, "ambient": 15.0, "power_max": 0.36,
      "layers.1.diffusivity": 1.848e-6, "layers.1.shrink_shift": -2.0}, 3664691304),
]  # fmt: skip


@pytest.mark.parametrize(("overrides", "seed"), CORNERS)
def test_slow_mode_steps_hold_corners_the_jacobian_steps_did_not(
    scene, gait, overrides, seed
) -> None:
    jacobian_steps = CurvatureGait(
        dataclasses.replace(
            gait.design, model_step=False, early_cycles=3, early_turn_K=-0.05, settle_cycles=0,
            model_boost=math.nan, turn_lead=0.0, startup_cooling=False,
        )
    )  # fmt: skip
    runs = {}
    for name, controller in (("jacobian", jacobian_steps), ("model", gait)):
        thermometer, camera = sensor_models(scene, {"bias": -1.0}, seed=seed)
        runs[name] = simulate_closed_loop(
            scene, controller, overrides, sensor=thermometer, curvature_sensor=camera, cycles=15
        )
    assert not band_check(runs["jacobian"].summary, BAND)
    summary = runs["model"].summary
    assert band_check(summary, BAND), (summary["min_radius_mm"], summary["max_radius_mm"])
    assert summary["peak_T_C"] < 120.0
    assert gait.mode is not None and gait.mode[0] != gait.design.slow_mode[0]  # fitted


def test_first_update_after_the_warm_aims_takes_them_back_whole(gait, monkeypatch) -> None:
    """Update of cycle ``early_cycles``: the warm aim's 0.45 K whole, the rest at 0.75."""
    d = gait.design
    assert (d.early_cycles, d.early_turn_K, d.settle_turn_gain) == (2, 0.45, 0.75)
    g = CurvatureGait(d)
    g.cycle_starts = [k * d.period for k in range(4)]
    g._plans = [d.plan.copy() for _ in range(4)]
    seen = []
    monkeypatch.setattr(g, "errors", lambda i: np.array([np.nan, 0.1, 0.65]))
    monkeypatch.setattr(g, "_model_asked", lambda i, error: seen.append(error.copy()))
    g._update(2)
    np.testing.assert_allclose(seen[0], [0.1, 0.6], rtol=1e-12)  # 0.45 + 0.75 * 0.2
    g._update(1)  # before it: aimed 0.45 K warmer, the whole error
    np.testing.assert_allclose(seen[1], [0.1, 0.2], rtol=1e-12)


class _NanOnce(HeaterSensor):
    """An ideal thermometer whose seventh reading comes back NaN (a glitch, not a dropout)."""

    def read(self, true_temperature: float) -> float | None:
        self.calls = getattr(self, "calls", 0) + 1
        return float("nan") if self.calls == 7 else float(true_temperature)


def test_a_nan_reading_counts_as_lost(scene, gait) -> None:
    """A NaN reading crashed the slow-mode fit mid-run; it is a lost reading now.

    The reference: the same run with that reading lost (None), as a dropout gives it.
    """

    class _LostOnce(HeaterSensor):
        def read(self, true_temperature: float) -> float | None:
            self.calls = getattr(self, "calls", 0) + 1
            return None if self.calls == 7 else float(true_temperature)

    nan_run = simulate_closed_loop(scene, gait, sensor=_NanOnce(), cycles=5)
    lost_run = simulate_closed_loop(scene, gait, sensor=_LostOnce(), cycles=5)
    assert np.array_equal(nan_run.power, lost_run.power)
    assert math.isfinite(nan_run.summary["min_radius_mm"])


def test_plan_duties_of_a_nan_plan_heat_nothing() -> None:
    assert plan_duty(0.0, 0.5, np.array([np.nan, 0.5, 20.0])) == 0.0


# Two corners whose first evaluated cycle ended warm of the 5 % window at the certificate's seed 1
# with the six-frame start-up turn (measured on the commit that added this test: largest radius
# of cycle 3 26.03 and 25.71 mm, the window's edge 26.03): h 9/15 at 15 °C, 0.4 W, shift -2 K,
# bias +1 K, diffusivity x0.8 and x1.2; the certificate's own noise seeds.
WARM_CORNERS = [
    ({"h_top": 9.0, "h_bottom": 15.0, "ambient": 15.0, "power_max": 0.4,
      "layers.1.diffusivity": 1.232e-6, "layers.1.shrink_shift": -2.0}, 3011238929),
    ({"h_top": 9.0, "h_bottom": 15.0, "ambient": 15.0, "power_max": 0.4,
      "layers.1.diffusivity": 1.848e-6, "layers.1.shrink_shift": -2.0}, 1356025330),
]  # fmt: skip


@pytest.mark.parametrize(("overrides", "seed"), WARM_CORNERS)
def test_startup_cooling_fit_brings_the_first_evaluated_onset_into_the_window(
    scene, gait, overrides, seed
) -> None:
    """The start-up turn from the whole cooling: the first evaluated cycle reaches 26.03 mm."""
    six_frames = CurvatureGait(dataclasses.replace(gait.design, startup_cooling=False))
    reached = {}
    for name, controller in (("six", six_frames), ("cooling", gait)):
        thermometer, camera = sensor_models(scene, {"bias": 1.0}, seed=seed)
        run = simulate_closed_loop(
            scene, controller, overrides, sensor=thermometer, curvature_sensor=camera, cycles=15
        )
        reached[name] = run.summary["cycle_max_radius_mm"][0]
        if name == "cooling":
            assert band_check(run.summary, BAND), reached
    assert reached["six"] < BAND[1] * 0.95 <= reached["cooling"]
