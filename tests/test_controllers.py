"""Controllers: feedforward, infeasibility, PI design, harness metrics, band tracking."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import control
import numpy as np
import pytest

import plant
from controllers import (
    HeaterSensor,
    Infeasible,
    ModalModel,
    OpenLoopGait,
    PISpec,
    band_check,
    chord_mm,
    design_pi,
    design_pulsed_gait,
    simulate_closed_loop,
    static_inverse,
)
from experiments.cases import design_plant
from experiments.gait_regulation import CASES, design_controllers, run_case
from plant.export import to_nlsys, to_statespace

BAND = (4.2, 27.4)


@pytest.fixture(scope="module")
def scene() -> plant.Scene:
    return plant.load_scene("gait-default")


@pytest.fixture(scope="module")
def nominal(scene) -> plant.Plant:
    return design_plant(scene)  # the experiments' design plant: 12 modes, 8 Gauss points


@pytest.fixture(scope="module")
def controllers(scene):
    return design_controllers(scene)


def test_gait_default_carries_the_calibrated_strip(scene) -> None:
    calibrated = plant.load_scene("paper-calibrated-pulsed")
    assert scene.layers == calibrated.layers
    assert scene.heater.power == calibrated.heater.power
    assert scene.environment == calibrated.environment
    assert scene.control is not None and scene.control.band_mm == BAND


# --- plant export ---------------------------------------------------------------------------


def test_statespace_dc_gain_is_the_exact_steady_state(nominal) -> None:
    full = to_statespace(nominal, outputs=["T_heater"])
    reduced = to_statespace(nominal, n_modes=2, outputs=["T_heater"])
    steady = nominal.steady(1.0)["T_heater"] - 25.0  # per u = 1, i.e. 0.237 W
    for sys_ in (full, reduced):  # DC matching keeps the gain when modes are dropped
        assert float(control.dcgain(sys_)) * 0.237 == pytest.approx(steady, rel=1e-10)
    assert full.input_labels == ["power"]


def test_nlsys_matches_the_exact_modal_response(nominal) -> None:
    wiener = to_nlsys(nominal, n_modes=4)
    t = np.linspace(0.0, 30.0, 301)
    resp = control.input_output_response(
        wiener,
        t,
        np.full(t.size, 0.237),
        solve_ivp_kwargs={"rtol": 1e-9, "atol": 1e-9},
        solve_ivp_method="Radau",
    )
    exact = plant.Plant.build(nominal.scene, n_modes=4, quadrature_points=8).respond(
        [0.0], [1.0], t
    )
    # from t > 0: at t = 0 the nlsys feedthrough sees u(0) while the exact response takes the
    # left limit u(0⁻) = 0 (temperature is continuous)
    np.testing.assert_allclose(resp.outputs[0][1:], exact["T_heater"][1:], atol=2e-3)
    # curvature ~250 1/m; the kink at the shrink onset limits the integrator a little
    np.testing.assert_allclose(resp.outputs[1][1:], exact["curvature"][1:], rtol=1e-4, atol=0.1)


# --- feedforward --------------------------------------------------------------------------


def test_static_inverse_round_trip(nominal) -> None:
    model = ModalModel(nominal)
    point = static_inverse(model, 1e3 / 5.0)
    steady = model.outputs(model.steady_state(point.power_W), point.power_W)
    assert 1e3 / steady.curvature[0] == pytest.approx(5.0, rel=1e-8)
    with pytest.raises(Infeasible):
        static_inverse(model, 1e3 / 0.5)  # more curvature than the shrink curve can give


def test_pulsed_gait_spans_the_band_on_an_independent_simulation(scene, nominal) -> None:
    gait = design_pulsed_gait(
        ModalModel(nominal),
        BAND,
        power_max=0.4,
        period=25.0,
        temperature_limit=120.0,
        pwm_period=0.5,
    )
    # the design solves the exact periodic orbit; the harness steps a 24-mode truth slot by slot
    res = simulate_closed_loop(scene, OpenLoopGait(gait, 0.4), cycles=10)
    assert res.summary["min_radius_mm"] == pytest.approx(BAND[0], rel=2e-3)
    assert res.summary["max_radius_mm"] == pytest.approx(BAND[1], rel=2e-3)


def test_infeasible_band_reports_the_reachable_band(nominal) -> None:
    model = ModalModel(nominal)
    with pytest.raises(Infeasible) as info:
        design_pulsed_gait(model, (2.0, 27.4), power_max=0.4, period=25.0, temperature_limit=120.0)
    lo, _ = info.value.reachable_band_mm
    steady = model.outputs(model.steady_state(0.4), 0.4)
    assert lo == pytest.approx(1e3 / steady.curvature[0], rel=1e-9) or lo > 2.0
    assert "small-radius edge" in info.value.reason
    with pytest.raises(Infeasible, match="heater capability"):
        design_pulsed_gait(model, BAND, power_max=0.2, period=25.0)


def test_cli_design_infeasible_exits_3(tmp_path) -> None:
    src = (plant.scene.resources.files("plant") / "scenes" / "gait-default.toml").read_text()
    path = tmp_path / "narrow.toml"
    path.write_text(src.replace("band_mm = [4.2, 27.4]", "band_mm = [2.0, 27.4]"))
    proc = subprocess.run(
        [sys.executable, "-m", "experiments.cli", "design", str(path), "--json"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 3
    data = json.loads(proc.stdout)
    assert data["feasible"] is False and len(data["reachable_band_mm"]) == 2
    assert "reason" in data


# --- PI design ----------------------------------------------------------------------------


def test_pi_design_meets_its_margins_and_the_loop_is_stable(nominal) -> None:
    gains = design_pi(nominal, PISpec(crossover=1.0, phase_margin=60.0, sample_time=0.5))
    assert gains.phase_margin == pytest.approx(60.0, abs=2.0)
    assert gains.crossover == pytest.approx(1.0, rel=0.05)
    g = control.c2d(to_statespace(nominal, outputs=["T_heater"]), 0.5, "zoh")
    c = control.tf([gains.kp + gains.ki * 0.5, -gains.kp], [1.0, -1.0], 0.5)
    poles = control.feedback(c * g).poles()
    assert np.max(np.abs(poles)) < 1.0


def test_pi_design_refuses_an_impossible_crossover(nominal) -> None:
    with pytest.raises(ValueError, match="lower crossover"):
        design_pi(nominal, PISpec(crossover=3.0, phase_margin=60.0, sample_time=0.5))


# --- harness --------------------------------------------------------------------------------


def test_chord_formula() -> None:
    assert float(chord_mm(np.inf, 17e-3)) == pytest.approx(17.0)
    r = 10.0
    assert float(chord_mm(r, 17e-3)) == pytest.approx(2 * r * math.sin(17.0 / (2 * r)))


def test_energy_and_speed_bookkeeping(scene, controllers) -> None:
    res = run_case(scene, controllers["feedforward"], {}, {}, cycles=4)
    gait = controllers["feedforward"].gait
    for cyc in res.cycles[3:]:
        assert cyc.energy_J == pytest.approx(gait.power * gait.on_time, rel=1e-9)
        stride = abs(float(chord_mm(cyc.max_radius_mm, 17e-3) - chord_mm(cyc.min_radius_mm, 17e-3)))
        assert cyc.stride_mm == pytest.approx(stride)
        assert cyc.speed_mm_s == pytest.approx(stride / 25.0)


# --- band tracking ----------------------------------------------------------------------------


def _band_ok(summary: dict) -> tuple[bool, bool]:
    # ±2 % band, each cycle within 5 % of both edges: the acceptance criterion
    check = band_check(summary, BAND, slack=0.02, reach=0.05)
    return check.within, check.reaches


def test_feedforward_alone_leaves_the_band_under_mismatch(scene, controllers) -> None:
    failures = []
    for case, (overrides, sensor) in CASES.items():
        summary = run_case(scene, controllers["feedforward"], overrides, sensor).summary
        if not all(_band_ok(summary)):
            failures.append(case)
    assert "nominal" not in failures
    assert len(failures) >= 1, "open loop should not survive the mismatches"
    assert {"h x0.75", "h x1.25", "ambient 20 C", "P_max x0.9"} <= set(failures)


# The 0.3 K noise case is marginal for every controller: the cold-edge radius moves by about
# 5.5 mm per kelvin of trough, so the ±2 % criterion asks for the trough within ±0.17 K in each of
# the 10 cycles.  Held-out seeds 48-95 (never used for tuning; experiments/noise_study.py): PI gait
# 47/48 with its 2 s cold hold (33/48 without it), cycle regulator 48/48 with its cold hold
# (35/48 without it; 24/48 and 28/48 before the noise handling of issue 11 item 8).  The seeded
# case below is the acceptance run; the rate is tested on a held-out subset below.
KNOWN_GAPS: set[tuple[str, str]] = set()


@pytest.mark.slow
@pytest.mark.parametrize("name", ["pi", "cycle"])
@pytest.mark.parametrize("case", list(CASES))
def test_feedback_keeps_the_band(scene, controllers, name, case, request) -> None:
    if (name, case) in KNOWN_GAPS:
        request.applymarker(pytest.mark.xfail(strict=True, reason="known gap, see notes"))
    overrides, sensor = CASES[case]
    res = run_case(scene, controllers[name], overrides, sensor, cycles=10)
    within, reaches = _band_ok(res.summary)
    assert res.summary["cycles_evaluated"] >= 10
    assert res.summary["temperature_ok"], "the temperature limit is never exceeded"
    assert within, (
        f"radius left the band ±2 %: {res.summary['min_radius_mm']:.3f}–"
        f"{res.summary['max_radius_mm']:.3f} mm"
    )
    assert reaches, "every cycle reaches within 5 % of both edges"


def test_cooling_fit_with_a_learned_slope_averages_the_noise() -> None:
    from controllers.estimator import CoolingLog, fit_cooling

    m = np.linspace(70.0, 58.0, 8)
    truth = 1.0 + 1.2 * (m - m[-1]) + m[-1]  # offset 1 K, 20 % faster cooling than the model
    exact = fit_cooling([(float(y), float(v)) for y, v in zip(truth, m, strict=True)])
    assert exact is not None
    assert exact[0] == pytest.approx(truth[-1]) and exact[1] == pytest.approx(1.2)
    fixed = fit_cooling([(float(y), float(v)) for y, v in zip(truth, m, strict=True)], slope=1.2)
    assert fixed is not None and fixed[0] == pytest.approx(truth[-1])
    rng = np.random.default_rng(0)
    log, free, held = CoolingLog(samples=4), [], []
    for _ in range(60):
        log.clear()
        noisy = truth + 0.3 * rng.standard_normal(truth.size)
        log.readings = [(float(y), float(v)) for y, v in zip(noisy, m, strict=True)]
        free.append(fit_cooling(log.readings[-4:])[0] - truth[-1])  # type: ignore[index]
        held.append(log.trough() - truth[-1])  # type: ignore[operator]
    assert log.slope == pytest.approx(1.2, abs=0.05)
    assert np.std(held[10:]) < 0.7 * np.std(free[10:])
    log.reset()
    assert log.slope is None and log.phases == 0


def test_noise_sensor_model_is_reproducible_and_drops_samples() -> None:
    a = HeaterSensor(noise=0.3, seed=4)
    b = HeaterSensor(noise=0.3, seed=4)
    assert [a.read(50.0) for _ in range(5)] == [b.read(50.0) for _ in range(5)]
    lossy = HeaterSensor(dropout=0.5, seed=1)
    readings = [lossy.read(50.0) for _ in range(400)]
    assert 150 < sum(r is None for r in readings) < 250
    with pytest.raises(ValueError, match="dropout"):
        HeaterSensor(dropout=1.5)


@pytest.mark.slow
@pytest.mark.parametrize(("name", "passes"), [("pi", 8), ("cycle", 8)])
def test_noise_pass_count_on_held_out_seeds(scene, controllers, name, passes) -> None:
    # held-out noise seeds 56-63 at 0.3 K, 10 cycles after 3 start-up cycles: measured 8/8 (PI,
    # with the cold hold; 6/8 without it) and 8/8 (cycle regulator, with and without its cold
    # hold), 4/8 and 5/8 without any noise handling
    from experiments.noise_study import noise_pass_count

    study = noise_pass_count(scene, controllers[name], range(56, 64), noise=0.3, cycles=10)
    assert study.seeds == tuple(range(56, 64))
    assert study.passes >= passes, f"failed seeds {study.failed}"


# --- the closed loop's fast paths against the general evaluations they stand for -------------


def test_model_fast_paths_match_the_general_evaluations(scene) -> None:
    # heater_at, temperatures_each and advance_mode evaluate part of what temperatures and
    # advance give (one row, many states at once, one mode): the same numbers
    from controllers.closed_loop import true_plant

    rng = np.random.default_rng(3)
    true, _ = true_plant(scene)
    for model in (ModalModel(true), ModalModel(design_plant(scene))):
        states = [rng.standard_normal(model.n_states) * 20.0 for _ in range(7)]
        powers = [0.0, 0.1, 0.4, 0.0, 0.25, 0.4, 0.05]
        each = model.temperatures_each(states, powers)
        for x, p, row in zip(states, powers, each, strict=True):
            assert row == pytest.approx(model.temperatures(x, p)[0], rel=0, abs=1e-12)
            assert model.heater_at(x, p) == pytest.approx(
                float(model.heater_temperature(x, p)[0]), rel=0, abs=1e-12
            )
            for duration in (0.5, float(rng.uniform(0.0, 0.5))):  # kept and new decays
                for power in (0.0, p, 0.4):
                    full = model.advance(x, duration, power)
                    for mode in (0, model.n_states - 1):
                        value = model.advance_mode(float(x[mode]), mode, duration, power)
                        assert value == pytest.approx(float(full[mode]), rel=1e-15, abs=0)
        assert model.temperatures_each([], []).shape == (0, model.layout.size)


def test_recorded_trace_reads_what_the_sensor_read(scene) -> None:
    # The sensor reads the heater plane in the slot loop; the trace evaluates it after the run
    # from the recorded states: a noise-free sensor's readings are the trace at the slot starts.
    from controllers.pi import design_pi_gait

    pi = design_pi_gait(design_plant(scene))
    run = simulate_closed_loop(scene, pi, {"h_top": 11.0}, sensor=HeaterSensor(), cycles=4)
    at_slot_starts = np.searchsorted(run.t, run.t_measured)
    assert np.array_equal(run.t[at_slot_starts], run.t_measured)
    assert run.measured == pytest.approx(run.T_heater[at_slot_starts], rel=0, abs=1e-12)
