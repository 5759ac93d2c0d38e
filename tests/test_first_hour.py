"""A user's first hour (issue 13): python-control path, gain margin, scene and CLI messages."""

from __future__ import annotations

import importlib.metadata
import json
import math
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import control
import numpy as np
import pytest

import controllers
import plant
from controllers.duty_cycle import optimal_periodic_gait
from controllers.mpc import MPCController
from experiments import calibration as calibration_cli
from experiments import cli

SCENE = "gait-default"


@pytest.fixture(scope="module")
def nominal() -> plant.Plant:
    return plant.Plant.build(SCENE)


def _pi(gains: controllers.PIGains) -> control.StateSpace:
    """Continuous PI kp + ki/s from power error to power, for an all-LTI interconnect."""
    return control.ss(
        control.tf([gains.kp, gains.ki], [1.0, 0.0]), inputs=["e"], outputs=["power"], name="pi"
    )


# --- item 1: the python-control path -------------------------------------------------------


def test_export_at_package_level_accepts_a_scene_name(nominal) -> None:
    from_name = plant.to_statespace(SCENE)
    from_plant = plant.to_statespace(nominal)
    for m in ("A", "B", "C", "D"):
        assert np.array_equal(getattr(from_name, m), getattr(from_plant, m))
    as_dict = plant.to_statespace(plant.scene_to_dict(plant.load_scene(SCENE)), n_modes=3)
    assert as_dict.nstates == 3
    assert plant.to_nlsys(SCENE).ninputs == 1
    assert plant.output_points(nominal)["T_heater"] == pytest.approx(
        plant.load_scene(SCENE).heater_z
    )


def test_strictly_proper_export_keeps_the_dc_gain_or_drops_the_feedthrough(nominal) -> None:
    proper = plant.to_statespace(nominal, outputs=["T_heater"])
    assert abs(proper.D[0, 0]) > 0, "the static correction is a feedthrough"
    matched = plant.to_statespace(nominal, outputs=["T_heater"], strictly_proper=True)
    dropped = plant.to_statespace(
        nominal, outputs=["T_heater"], strictly_proper=True, dc_match=False
    )
    assert matched.D[0, 0] == 0 and dropped.D[0, 0] == 0
    assert matched.nstates == nominal.n_modes + 1 and dropped.nstates == nominal.n_modes
    dc = float(control.dcgain(proper))
    assert float(control.dcgain(matched)) == pytest.approx(dc, rel=1e-12)
    # dropping D loses exactly the static correction at DC (the documented error)
    d_heater = float(nominal.feedthrough_per_watt[nominal.layout.heater])
    assert float(control.dcgain(dropped)) == pytest.approx(dc - d_heater, rel=1e-12)
    # the residual lag sits at the first dropped mode's rate
    rate = plant.modal_rates(nominal.basis.stack, nominal.n_modes + 1)[-1]
    assert -matched.A[-1, -1] == pytest.approx(rate, rel=1e-12)


def test_a_pi_with_feedthrough_closes_around_the_strictly_proper_export(nominal) -> None:
    gains = controllers.design_pi(nominal)
    err = control.summing_junction(inputs=["r", "-T_heater"], output="e", name="err")
    proper = plant.to_statespace(nominal, outputs=["T_heater"])
    with pytest.raises(RuntimeError, match="algebraic loop"):
        control.interconnect([proper, _pi(gains), err], inputs=["r"], outputs=["T_heater"])
    sp = plant.to_statespace(nominal, outputs=["T_heater"], strictly_proper=True)
    loop = control.interconnect([sp, _pi(gains), err], inputs=["r"], outputs=["T_heater"])
    assert np.max(np.real(loop.poles())) < 0, "closed loop stable"
    # integral action: the heater rise tracks a constant reference exactly
    assert float(control.dcgain(loop)) == pytest.approx(1.0, rel=1e-9)


@pytest.mark.parametrize("method", [None, "BDF"])
def test_nlsys_runs_with_a_stiff_integrator(nominal, method) -> None:
    """nlsys_response (LSODA by default, or BDF) against the exact LTI response + ambient."""
    assert plant.export.STIFF_METHOD == "LSODA"
    sys = plant.to_nlsys(nominal)
    t = np.linspace(0.0, 20.0, 401)
    u = np.full(t.size, 0.2)  # [W]
    kw: dict[str, Any] = {} if method is None else {"solve_ivp_method": method}
    kw["solve_ivp_kwargs"] = {"rtol": 1e-9, "atol": 1e-9}
    resp = plant.nlsys_response(sys, t, u, **kw)
    lti = control.forced_response(plant.to_statespace(nominal, outputs=["T_heater"]), t, u)
    ambient = plant.load_scene(SCENE).environment.ambient
    assert np.max(np.abs(resp.outputs[0] - (np.squeeze(lti.outputs) + ambient))) < 1e-4


# --- item 2: design_pi's gain margin -------------------------------------------------------


def _grid_gain_margin(loop: control.TransferFunction, ts: float) -> float:
    """Independent check: a dense *linear* grid, crossings of −180° by linear interpolation."""
    w = np.linspace(1e-4, math.pi / ts, 400_001)
    r = np.squeeze(loop(np.exp(1j * w * ts)))
    phase = np.unwrap(np.angle(r))
    k = np.floor((phase + math.pi) / (2 * math.pi))  # branch: −180° ± 360°·n crossings
    idx = np.nonzero(np.diff(k) != 0)[0]
    mags = [abs(r[i]) for i in idx]
    # the Nyquist end, where the loop is real
    if r[-1].real < 0:
        mags.append(abs(r[-1]))
    return 1.0 / max(mags) if mags else math.inf


def test_gain_margin_matches_a_frequency_grid_and_the_closed_loop_poles(nominal) -> None:
    spec = controllers.PISpec(crossover=0.3, phase_margin=60.0, sample_time=0.5)  # design_pi_gait
    gains = controllers.design_pi(nominal, spec)
    ts = gains.sample_time
    g = control.c2d(plant.to_statespace(nominal, outputs=["T_heater"]), ts, "zoh")
    c = control.tf([gains.kp + gains.ki * ts, -gains.kp], [1.0, -1.0], ts)
    loop = c * g
    assert gains.gain_margin == pytest.approx(_grid_gain_margin(loop, ts), rel=1e-3)
    assert 20 <= 20 * math.log10(gains.gain_margin) <= 28, "about 24 dB (issue 13)"
    # the margin is where the closed loop loses stability
    for scale, stable in ((0.98, True), (1.02, False)):
        poles = control.feedback(scale * gains.gain_margin * loop).poles()
        assert bool(np.max(np.abs(poles)) < 1.0) is stable


def test_discrete_gain_margin_of_a_closed_form_loop() -> None:
    """L(z) = k/(z(z − 1)): −180° at ωTs = π/3 where |L| = k, so the margin is 1/k.

    (The closed loop z² − z + g·k has complex poles of modulus √(g·k): on the circle at g = 1/k.)
    """
    ts, k = 0.1, 0.3
    loop = control.tf([k], [1.0, -1.0, 0.0], ts)
    # closed loop z² − z + k·g: poles on the unit circle when g·k = 1 (|z|² = g·k)
    assert controllers.pi.discrete_gain_margin(loop, ts) == pytest.approx(1.0 / k, rel=1e-9)


# --- item 4: scenes ------------------------------------------------------------------------


def _scene_with(**control_keys: Any) -> dict[str, Any]:
    data = plant.scene_to_dict(plant.load_scene(SCENE))
    data["control"].update(control_keys)
    return data


@pytest.mark.parametrize(
    ("key", "value", "unit"),
    [
        ("strip_length", 17, "m"),
        ("band_mm", [4.2, 20_000.0], "mm"),
        ("period", 7200.0, "s"),
        ("pwm_period", 30.0, "s"),  # above the 25 s period
        ("temperature_limit", 1500.0, "°C"),
    ],
)
def test_control_keys_out_of_their_range_name_the_key_and_unit(key, value, unit) -> None:
    with pytest.raises(plant.SceneError, match=f"control.{key}: .*{unit}") as info:
        plant.load_scene(_scene_with(**{key: value}))
    assert info.value.key == f"control.{key}"


def test_control_keys_inside_their_range_load() -> None:
    sc = plant.load_scene(
        _scene_with(strip_length=1.0, band_mm=[1.0, 10_000.0], period=3600.0, pwm_period=25.0)
    )
    assert sc.control is not None and sc.control.strip_length == 1.0


def test_strip_length_in_mm_says_metres() -> None:
    with pytest.raises(plant.SceneError, match="metres"):
        plant.load_scene(_scene_with(strip_length=17))


def test_scene_docs_state_the_control_ranges() -> None:
    text = (Path(__file__).resolve().parents[1] / "docs" / "scenes.md").read_text()
    for rule in ("≤ 10 000 mm", "≤ 3600 s", "≤ 1000 °C", "0 < L ≤ 1 m", "≤ `period`"):
        assert rule in text
    assert "`layers[i].name`" in text


def test_optimize_without_control_says_how_to_give_a_band(capsys) -> None:
    assert cli.main(["optimize", "paper-printed-pulsed"]) == 2
    err = capsys.readouterr().err
    assert "control.band_mm" in err and "[control]" in err and "None" not in err


def test_reversed_band_is_a_value_error_naming_band_mm() -> None:
    with pytest.raises(ValueError, match="band_mm needs 0 < low < high"):
        optimal_periodic_gait(SCENE, band_mm=(20.0, 5.0))


def test_unreachable_band_reports_low_below_high() -> None:
    """A band [1, 2] mm: the small edge is beyond the strip's reach (was (3.04, 2.0))."""
    res = optimal_periodic_gait(SCENE, band_mm=(1.0, 2.0))
    assert res.success is False and res.binding == "reach_small"
    assert res.reachable_band_mm is not None
    lo, hi = res.reachable_band_mm
    assert lo > 2.0 and hi >= lo
    assert res.as_dict()["reachable_band_mm"][1] is None  # unbounded, JSON null


def test_reference_simulate_accepts_a_bundled_name() -> None:
    name = "paper-calibrated-pulsed"
    times = np.linspace(0.0, 5.0, 11)
    by_name = plant.reference_simulate(name, times=times)
    by_scene = plant.reference_simulate(plant.load_scene(name), times=times)
    assert np.array_equal(by_name.T_heater, by_scene.T_heater)


# --- item 5: the command line --------------------------------------------------------------


def _subparsers() -> dict[str, Any]:
    import argparse

    parser = cli.build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    found = {"lcegait": parser, **sub.choices}
    cal = calibration_cli._parser()
    cal_sub = next(a for a in cal._actions if isinstance(a, argparse._SubParsersAction))
    found.update({f"calibrate {k}": v for k, v in cal_sub.choices.items()})
    found["calibrate"] = cal
    return found


def test_help_has_no_rst_markup() -> None:
    for name, parser in _subparsers().items():
        if name == "tradeoff":  # keeps its own parser (experiments.tradeoff)
            continue
        text = parser.format_help()
        assert "`" not in text and ":func:" not in text, name


@pytest.mark.parametrize("name", ["design", "optimize", "demo", "calibrate fit", "simulate"])
def test_every_option_has_help_text(name) -> None:
    parser = _subparsers()[name]
    for action in parser._actions:
        assert action.help, f"{name} {action.option_strings or action.dest}: no help"


def test_plain_help_strips_roles_and_backticks() -> None:
    assert cli.plain_help("The ``lcegait`` CLI, see :func:`plant.simulate`.") == (
        "The lcegait CLI, see plant.simulate."
    )


def test_version(capsys) -> None:
    with pytest.raises(SystemExit) as info:
        cli.main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == f"lcegait {importlib.metadata.version('lcegait')}"


def test_simulate_plot_is_titled_by_scene_name_and_overlays_the_modal_model(
    tmp_path, monkeypatch
) -> None:
    data = plant.scene_to_dict(plant.load_scene("paper-printed-pulsed"))
    data["name"] = "my-strip"
    data["simulation"]["duration"] = 5.0
    path = tmp_path / "strip.toml"
    plant.dump_scene_toml(data, path)
    seen: dict[str, Any] = {}

    def fake_plot(results, labels, out, title="", band_mm=None, power=None):
        seen.update(results=results, labels=labels, title=title)
        return Path(out)

    monkeypatch.setattr("experiments.plots.plot_results", fake_plot)
    args = ["simulate", str(path), "--plot", str(tmp_path / "p.png")]
    assert cli.main(args) == 0
    assert seen["title"] == "my-strip" and len(seen["results"]) == 1
    assert cli.main([*args, "--reference"]) == 0
    assert seen["title"] == "my-strip"
    models = [r.info["model"] for r in seen["results"]]
    assert models[0] == "reference" and models[1] != "reference" and len(models) == 2
    assert any(label.startswith("modal") for label in seen["labels"])


def test_design_json_prints_progress_on_stderr(monkeypatch, capsys) -> None:
    def slow_report(*args: Any, **kwargs: Any) -> dict[str, Any]:
        time.sleep(0.2)
        return {"feasible": True, "controllers": {}}

    monkeypatch.setattr("experiments.gait_regulation.design_report", slow_report)
    monkeypatch.setattr(cli, "PROGRESS_EVERY", 0.03)
    assert cli.main(["design", "--json"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out) == {"feasible": True, "controllers": {}}, "stdout stays one object"
    lines = err.splitlines()
    assert lines[0].startswith("[design] designing") and lines[-1].startswith("[design] done in")


def test_heartbeat_is_silent_for_a_short_or_failing_step(capsys) -> None:
    with cli._heartbeat("job", "working", every=10.0):
        pass
    with pytest.raises(ValueError), cli._heartbeat("job", "working", every=0.01):
        time.sleep(0.05)
        raise ValueError("bad input")
    err = capsys.readouterr().err
    assert "done" not in err


def test_mpc_info_carries_step_time_statistics_not_the_list() -> None:
    ctl = object.__new__(MPCController)
    steps = [0.01 * (i % 7 + 1) for i in range(750)]
    counters = {"solves": 750, "failures": 0, "fallbacks": 0, "max_slack": 0.0}
    ctl.state = SimpleNamespace(info={**counters, "step_times_s": steps})  # type: ignore[assignment]
    info = ctl.info
    assert "step_times_s" not in info and ctl.step_times_s is steps
    assert info["steps"] == 750
    assert info["step_time_median_s"] == pytest.approx(0.04)
    assert info["step_time_max_s"] == pytest.approx(0.07)
    assert 0.06 <= info["step_time_p95_s"] <= 0.07
    assert len(json.dumps(info)) < 300
    ctl.state = SimpleNamespace(info={**counters, "step_times_s": []})  # type: ignore[assignment]
    assert ctl.info["steps"] == 0 and ctl.info["step_time_median_s"] is None
