"""Tests of calibration: identification, the paper presets, CSV input, TOML round trip."""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import replace
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from experiments.calibration import (
    PAPER_ANCHORS,
    paper_calibration,
    paper_observations,
    paper_start_scene,
)
from plant import (
    CalibrationReport,
    Observation,
    Plant,
    ScalarParameter,
    ShrinkCurveParameters,
    calibrate,
    dump_scene_toml,
    read_observations_csv,
    scene_to_dict,
    schedule_segments,
    simulate,
)
from plant.calibration_parameters import make_block as _make_block
from plant.key_paths import get_key_path, set_key_path
from plant.modes import steady_profile
from plant.response import modal_outputs
from plant.scene import Control, Scene, Schedule, ShrinkCurve, load_scene
from plant.scene_toml import dumps_toml

# Paper numbers (Cui et al. 2019; docs/paper.md), typed in here, not taken from the code under test.
PAPER_RADIUS_MM = {
    "steady": 3.921,
    "constant 4 s": 102.8,
    "constant 20 s": 4.7,
    "pulsed min 70 s": 4.2,
    "pulsed max 75 s": 27.4,
}
PRINTED_STEADY_HEATER_C = 87.41  # docs/paper.md: what the printed data give
PULSED = Schedule("pulsed", period=25.0, on_time=20.0)
CONSTANT = Schedule("constant")
HIGH_FIDELITY = {"n_modes": 200, "quadrature_points": 32}  # the fit uses 30 modes, 16 points


@pytest.fixture(scope="module")
def paper_report() -> CalibrationReport:
    return paper_calibration()


@pytest.fixture(scope="module")
def printed_alpha_report() -> CalibrationReport:
    # the best monotone curve for the printed α (no tie-break needed: we only look at residuals)
    return paper_calibration(1.27e-4, smoothing=0.0)


def _high_fidelity_anchors(constant_name: str, pulsed_name: str) -> dict[str, float]:
    constant = load_scene(constant_name)
    pulsed = load_scene(pulsed_name)
    r_c = simulate(constant, times=[4.0, 20.0], **HIGH_FIDELITY)
    r_p = simulate(pulsed, times=[70.0, 75.0], **HIGH_FIDELITY)
    steady = Plant.build(constant, **HIGH_FIDELITY).steady()
    return {
        "steady": 1e3 / abs(steady["curvature"]),
        "constant 4 s": float(r_c.radius_mm[0]),
        "constant 20 s": float(r_c.radius_mm[1]),
        "pulsed min 70 s": float(r_p.radius_mm[0]),
        "pulsed max 75 s": float(r_p.radius_mm[1]),
    }


# ---------------------------------------------------------------------------------------------
# (a) synthetic recovery
# ---------------------------------------------------------------------------------------------

TRUE_CURVE = ShrinkCurve((25.0, 45.0, 60.0, 78.0, 100.0), (0.0, 0.0, 0.03, 0.17, 0.24))
TRUE_H_TOP = 10.0
TRUE_ALPHA = 1.8e-6


def _true_scene() -> Scene:
    base = paper_start_scene()
    lce = replace(base.layers[1], shrink_strain=TRUE_CURVE, diffusivity=TRUE_ALPHA)
    env = replace(base.environment, h_top=TRUE_H_TOP)
    return replace(base, layers=(base.layers[0], lce), environment=env)


def _synthetic_data(
    rng: np.random.Generator | None, rel_sigma: float, t_sigma: float
) -> list[Observation]:
    truth = _true_scene()
    t_c = np.arange(1.0, 41.0, 1.0)
    t_p = np.arange(20.5, 75.0, 1.0)
    # data from an independent, higher-fidelity model than the fit uses
    r_c = simulate(truth.with_schedule(CONSTANT), times=t_c, **HIGH_FIDELITY)
    r_p = simulate(truth.with_schedule(PULSED), times=t_p, **HIGH_FIDELITY)
    obs: list[Observation] = []
    for sched, t, res in ((CONSTANT, t_c, r_c), (PULSED, t_p, r_p)):
        for i, ti in enumerate(t):
            radius = float(res.radius_mm[i])
            temp = float(res.T_heater[i])
            if rng is not None:
                radius *= math.exp(rel_sigma * rng.standard_normal())
                temp += t_sigma * rng.standard_normal()
            if math.isfinite(radius):
                obs.append(Observation("radius_mm", float(ti), radius, rel_sigma, sched))
            obs.append(Observation("T_heater", float(ti), temp, t_sigma, sched))
    return obs


def _fit_synthetic(obs: list[Observation]) -> CalibrationReport:
    start = replace(
        _true_scene(),
        environment=replace(_true_scene().environment, h_top=14.0),
    )
    start_curve = ShrinkCurve((25.0, 38.0, 55.0, 75.0, 100.0), (0.0, 0.0, 0.05, 0.14, 0.24))
    params = [
        ShrinkCurveParameters(layer="LCE-CB", lower_temperature=25.0, initial=start_curve),
        ScalarParameter("environment.h_top", lower=1.0, upper=100.0),
        ScalarParameter("layers.LCE-CB.diffusivity", initial=1.0e-6),
    ]
    return calibrate(start, obs, params, absolute_sigma=True)


TRUE_VALUES = {
    "T_onset": 45.0,
    "T_knee1": 60.0,
    "T_knee2": 78.0,
    "strain_knee1": 0.03,
    "strain_knee2": 0.17,
    "environment.h_top": TRUE_H_TOP,
    "layers.LCE-CB.diffusivity": TRUE_ALPHA,
}


def _by_short_name(report: CalibrationReport) -> dict[str, tuple[float, float]]:
    out = {}
    for p in report.parameters:
        key = p.name.split(".")[-1] if "shrink_strain" in p.name else p.name
        out[key] = (p.value, p.std_error)
    return out


def test_synthetic_recovery_without_noise() -> None:
    report = _fit_synthetic(_synthetic_data(None, rel_sigma=0.005, t_sigma=0.05))
    assert report.success, report.to_text()
    assert report.fits_data
    fitted = _by_short_name(report)
    for key in ("T_onset", "T_knee1", "T_knee2"):
        assert fitted[key][0] == pytest.approx(TRUE_VALUES[key], abs=0.1), key
    for key in ("strain_knee1", "strain_knee2"):
        assert fitted[key][0] == pytest.approx(TRUE_VALUES[key], abs=5e-4), key
    for key in ("environment.h_top", "layers.LCE-CB.diffusivity"):
        assert fitted[key][0] == pytest.approx(TRUE_VALUES[key], rel=2e-3), key
    assert report.max_relative_error < 1e-3
    # the fitted scene is a valid Scene and its dict round-trips
    assert load_scene(report.scene_dict) == report.scene


def test_synthetic_recovery_with_noise_within_three_standard_errors() -> None:
    rng = np.random.default_rng(20190707)
    report = _fit_synthetic(_synthetic_data(rng, rel_sigma=0.005, t_sigma=0.05))
    assert report.success, report.to_text()
    for key, (value, se) in _by_short_name(report).items():
        assert math.isfinite(se) and se > 0, key
        assert abs(value - TRUE_VALUES[key]) < 3 * se, (key, value, se)
    # with correct sigmas the weighted residuals are O(1): reduced chi-square near 1
    r = np.array([d.residual for d in report.data])
    chi2 = float(r @ r) / (r.size - len(report.parameters))
    assert 0.6 < chi2 < 1.5
    assert report.correlation.shape == (7, 7)
    assert np.allclose(np.diag(report.correlation), 1.0)


# ---------------------------------------------------------------------------------------------
# (b), (c) the calibrated presets
# ---------------------------------------------------------------------------------------------


def _lce_curve(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    curve = next(la.shrink_strain for la in scene.layers if la.shrink_strain is not None)
    assert curve is not None
    return np.asarray(curve.temperature), np.asarray(curve.strain)


def test_stored_presets_equal_a_fresh_calibration(paper_report: CalibrationReport) -> None:
    assert paper_report.success and paper_report.fits_data, paper_report.to_text()
    fresh_t, fresh_s = _lce_curve(paper_report.scene)
    for name in ("paper-calibrated-constant", "paper-calibrated-pulsed"):
        stored_t, stored_s = _lce_curve(load_scene(name))
        assert stored_t.shape == fresh_t.shape == (5,)
        assert np.max(np.abs(stored_t - fresh_t)) < 0.05
        assert np.max(np.abs(stored_s - fresh_s)) < 1e-4


def test_stored_presets_match_the_structure_asked_for() -> None:
    constant = load_scene("paper-calibrated-constant")
    pulsed = load_scene("paper-calibrated-pulsed")
    printed = load_scene("paper-printed-pulsed")
    assert constant.heater.schedule == CONSTANT and constant.simulation.duration == 60.0
    assert pulsed.heater.schedule == PULSED and pulsed.simulation.duration == 75.0
    temps, strains = _lce_curve(pulsed)
    assert temps[0] == 25.0 and strains[0] == 0.0 and strains[1] == 0.0  # zero up to the onset
    assert temps[-1] == 100.0 and strains[-1] == 0.24
    assert np.all(np.diff(temps) > 0) and np.all(np.diff(strains) >= 0)
    # everything but α_LCE and the shrink curve is as printed
    for scene in (constant, pulsed):
        assert scene.layers[0] == printed.layers[0]
        assert scene.layers[1].diffusivity == 1.54e-6
        assert replace(scene.layers[1], diffusivity=1.27e-4, shrink_strain=None) == replace(
            printed.layers[1], shrink_strain=None
        )
        assert scene.environment == printed.environment
        assert replace(scene.heater, schedule=PULSED) == printed.heater
    header = (resources.files("plant") / "scenes" / "paper-calibrated-pulsed.toml").read_text(
        encoding="utf-8"
    )
    for phrase in ("1.54e-6", "gold", "0.24 at 100 degC", "pulsed max 75 s", "reproduce"):
        assert phrase in header


def test_every_anchor_within_one_percent_at_high_fidelity() -> None:
    anchors = _high_fidelity_anchors("paper-calibrated-constant", "paper-calibrated-pulsed")
    for label, paper in PAPER_RADIUS_MM.items():
        assert anchors[label] == pytest.approx(paper, rel=0.01), label
    steady = Plant.build(load_scene("paper-calibrated-constant"), **HIGH_FIDELITY).steady()
    assert steady["T_heater"] == pytest.approx(PRINTED_STEADY_HEATER_C, abs=0.01)
    # the anchors are the extremes of the third period: the minimum at the end of heating
    # (70 s), the maximum of the cooling phase at its end (75 s)
    t = np.round(np.arange(50.05, 75.001, 0.05), 10)
    r = simulate(load_scene("paper-calibrated-pulsed"), times=t)
    assert t[int(np.argmin(r.radius_mm))] == pytest.approx(70.0)
    cooling = t >= 70.0
    assert t[cooling][int(np.argmax(r.radius_mm[cooling]))] == pytest.approx(75.0)


def test_paper_anchor_table_matches_the_paper() -> None:
    assert {label: value for label, _, _, value in PAPER_ANCHORS} == PAPER_RADIUS_MM
    times = {label: t for label, _, t, _ in PAPER_ANCHORS}
    assert times == {
        "steady": "steady",
        "constant 4 s": 4.0,
        "constant 20 s": 20.0,
        "pulsed min 70 s": 70.0,
        "pulsed max 75 s": 75.0,
    }


# ---------------------------------------------------------------------------------------------
# (d) the printed preset cannot meet the transient anchors
# ---------------------------------------------------------------------------------------------


def test_printed_placeholder_curve_misses_the_transient_anchors() -> None:
    scene = load_scene("paper-printed-constant")
    r = simulate(scene, times=[4.0, 20.0], **HIGH_FIDELITY)
    miss_4 = float(r.radius_mm[0]) / PAPER_RADIUS_MM["constant 4 s"] - 1
    miss_20 = float(r.radius_mm[1]) / PAPER_RADIUS_MM["constant 20 s"] - 1
    # measured: R(4 s) = 6.44 mm (-94 %), R(20 s) = 3.91 mm (-17 %)
    assert abs(miss_4) > 0.5
    assert abs(miss_20) > 0.1


def test_best_monotone_curve_with_printed_alpha_misses_4s_and_20s(
    printed_alpha_report: CalibrationReport,
) -> None:
    rep = printed_alpha_report
    assert not rep.fits_data
    errors = {d.observation.name: d.relative_error for d in rep.data}
    # measured: 4 s -50 %, 20 s +8 %, worst (75 s) +88 %
    assert abs(errors["constant 4 s"]) > 0.01
    assert abs(errors["constant 20 s"]) > 0.01
    assert rep.max_relative_error > 0.4  # the preset header says "more than 40 %"
    assert any("not fitted" in w for w in rep.warnings)
    assert "FLAG" in rep.to_text()
    # ... while the swapped α meets them all (test above), from the same starts
    start = load_scene("paper-printed-pulsed")
    assert rep.scene.layers[1].diffusivity == start.layers[1].diffusivity == 1.27e-4


def _lce_node_temperatures(alpha: float) -> dict[str, np.ndarray]:
    scene = paper_start_scene(alpha)
    plant = Plant.build(scene, **HIGH_FIDELITY)
    nodes = plant.layout.nodes

    def at(schedule: Schedule, t: float) -> np.ndarray:
        starts, levels = schedule_segments(schedule, 80.0)
        theta = modal_outputs(
            plant.basis.rates,
            plant.input_gains,
            plant.output_matrix,
            starts,
            levels,
            [t],
            plant.feedthrough,
        )
        return theta[0, nodes] + scene.environment.ambient

    steady = steady_profile(plant.basis.stack, scene.heater.interface, plant.z_outputs)
    return {
        "4": at(CONSTANT, 4.0),
        "20": at(CONSTANT, 20.0),
        "70": at(PULSED, 70.0),
        "75": at(PULSED, 75.0),
        "steady": steady[nodes] * scene.heater.flux + scene.environment.ambient,
        "arm": plant.curvature.z - plant.curvature.section.neutral_axis,
        "gain": np.array(
            [
                np.sum(
                    plant.curvature.weights
                    * (plant.curvature.z - plant.curvature.section.neutral_axis)
                )
                / plant.curvature.section.bending
            ]
        ),
    }


def test_no_monotone_curve_fits_printed_alpha_whatever_its_knots() -> None:
    """Curve-independent argument: curvature is a positive-weight sum of the nodal strains."""
    temps = _lce_node_temperatures(1.27e-4)
    assert np.all(temps["arm"] > 0)  # every LCE node bends the strip the same way
    # At 75 s (end of cooling) the LCE is colder everywhere than at 4 s of heating, so any
    # non-decreasing ε(T) gives κ(75 s) <= κ(4 s), i.e. R(75 s) >= R(4 s); the paper has
    # 27.4 mm < 102.8 mm.
    assert temps["75"].max() < temps["4"].min()
    assert PAPER_RADIUS_MM["pulsed max 75 s"] < PAPER_RADIUS_MM["constant 4 s"]
    # Meeting 20 s and steady needs a slope >= Δκ / (max ΔT · dκ/dε) somewhere: far beyond the
    # mean slope 0.24 / 75 K of any curve reaching 0.24 at 100 °C.
    d_kappa = 1e3 / PAPER_RADIUS_MM["steady"] - 1e3 / PAPER_RADIUS_MM["constant 20 s"]
    slope = d_kappa / (float(np.max(temps["steady"] - temps["20"])) * float(temps["gain"][0]))
    assert slope > 0.1  # measured 0.21 /K, 65 × the mean slope
    # and 70 s (pulsed) is within 0.05 K of 20 s (constant) while the radii differ by 11 %
    assert np.max(np.abs(temps["70"] - temps["20"])) < 0.05
    # With the swapped α none of these obstructions is there.
    swapped = _lce_node_temperatures(1.54e-6)
    assert swapped["75"].min() > swapped["4"].max()
    slope_ok = d_kappa / (
        float(np.max(swapped["steady"] - swapped["20"])) * float(swapped["gain"][0])
    )
    assert slope_ok < 0.24 / 75.0 * 2


# ---------------------------------------------------------------------------------------------
# (e) CSV input
# ---------------------------------------------------------------------------------------------


def test_read_csv_radius_and_temperature(tmp_path: Path) -> None:
    f = tmp_path / "radius.csv"
    f.write_text("# measured radius\ntime,radius_mm\n4,102.8\n20.0, 4.7\nsteady,3.921\n\n")
    obs = read_observations_csv(f, schedule=PULSED, sigma=0.02)
    assert [o.time for o in obs] == [4.0, 20.0, "steady"]
    assert [o.value for o in obs] == [102.8, 4.7, 3.921]
    assert all(o.quantity == "radius_mm" and o.sigma == 0.02 and o.schedule == PULSED for o in obs)
    assert obs[0].label == "radius.csv:3"
    g = tmp_path / "temp.csv"
    g.write_text("time,T_heater,sigma\n0.5,30.1,0.2\n1.5,35.2,0.3\n")
    obs_t = read_observations_csv(g)
    assert [(o.quantity, o.time, o.value, o.sigma) for o in obs_t] == [
        ("T_heater", 0.5, 30.1, 0.2),
        ("T_heater", 1.5, 35.2, 0.3),
    ]
    both = tmp_path / "both.csv"
    both.write_text("time,radius_mm,T_heater\n1,50,40\n")
    assert [o.quantity for o in read_observations_csv(both)] == ["radius_mm", "T_heater"]
    assert [o.quantity for o in read_observations_csv(both, quantity="T_heater")] == ["T_heater"]


@pytest.mark.parametrize(
    ("text", "pattern"),
    [
        ("time,radius_mm\n1,abc\n", r":2: column 'radius_mm': not a number: 'abc'"),
        ("time,radius_mm\n1,nan\n", r":2: column 'radius_mm': must be finite"),
        ("time,radius_mm\n-1,5\n", r":2: column 'time': negative time"),
        ("time,radius_mm\n1,5\n2,5,7\n", r":3: 3 cells for 2 columns"),
        ("time,radius_mm\n1,-5\n", r":2: column 'radius_mm': a radius must be > 0"),
        ("time,radius_mm\n1,\n", r":2: column 'radius_mm' is empty"),
        ("time,diameter\n1,5\n", r":1: unknown column 'diameter'"),
        ("t,radius_mm\n1,5\n", r"unknown column 't'"),
        ("radius_mm\n5\n", r":1: missing column 'time'"),
        ("time\n5\n", r"no quantity column"),
        ("time,radius_mm\n", r"no data rows"),
        ("time,radius_mm,sigma\n1,5,0\n", r"column 'sigma': must be > 0"),
        ("time,radius_mm,T_heater,sigma\n1,5,30,0.1\n", r"'sigma' column needs exactly one"),
    ],
)
def test_read_csv_bad_rows(tmp_path: Path, text: str, pattern: str) -> None:
    f = tmp_path / "bad.csv"
    f.write_text(text)
    with pytest.raises(ValueError, match=pattern):
        read_observations_csv(f)


def test_read_csv_quantity_must_be_present(tmp_path: Path) -> None:
    f = tmp_path / "r.csv"
    f.write_text("time,radius_mm\n1,5\n")
    with pytest.raises(ValueError, match="no column 'T_heater'"):
        read_observations_csv(f, quantity="T_heater")


def test_observation_validation() -> None:
    with pytest.raises(ValueError, match="quantity"):
        Observation("diameter", 1.0, 5.0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="time"):
        Observation("radius_mm", -1.0, 5.0)
    with pytest.raises(ValueError, match="radius must be > 0"):
        Observation("radius_mm", 1.0, 0.0)
    with pytest.raises(ValueError, match="sigma"):
        Observation("T_heater", 1.0, 30.0, sigma=0.0)
    assert Observation("T_max", "steady", 80.0).name == "T_max@steady"


# ---------------------------------------------------------------------------------------------
# (f) scene → dict → TOML round trip
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "name",
    [
        "paper-printed-constant",
        "paper-printed-pulsed",
        "paper-calibrated-constant",
        "paper-calibrated-pulsed",
    ],
)
def test_scene_dict_toml_round_trip(name: str, tmp_path: Path) -> None:
    scene = load_scene(name)
    data = scene_to_dict(scene)
    assert load_scene(data) == scene
    assert tomllib.loads(dumps_toml(data)) == data
    path = dump_scene_toml(scene, tmp_path / f"{name}.toml", "line one\nline 'two' \"quoted\"")
    text = path.read_text(encoding="utf-8")
    assert text.startswith("# line one\n# line 'two' \"quoted\"\n")
    assert load_scene(path) == scene


def test_round_trip_of_every_optional_part(tmp_path: Path) -> None:
    base = load_scene("paper-printed-pulsed")
    layers = (replace(base.layers[0], thermal_expansion=17e-6, name='P"I\\ü'), base.layers[1])
    control = Control(
        band_mm=(4.2, 27.4),
        period=25.0,
        power_max=0.4,
        temperature_limit=120.0,
        pwm_period=0.0,
        strip_length=17e-3,
    )
    for schedule in (
        Schedule("duty", period=25.0, duty=(0.8, 0.7), repeat=True),
        Schedule("duty", period=25.0, duty=(0.8,)),
        Schedule("piecewise", times=(0.0, 3.0), levels=(1.0, 0.0)),
        CONSTANT,
        PULSED,
    ):
        scene = replace(base.with_schedule(schedule), layers=layers, control=control)
        assert load_scene(scene_to_dict(scene)) == scene
        assert load_scene(scene_to_dict(scene, defaults=True)) == scene
        path = dump_scene_toml(scene_to_dict(scene), tmp_path / "s.toml")
        assert load_scene(path) == scene
    with pytest.raises(TypeError):
        dumps_toml({"x": None})


def test_key_paths() -> None:
    data = scene_to_dict(load_scene("paper-printed-pulsed"))
    assert get_key_path(data, "layers.1.diffusivity") == 1.27e-4
    assert get_key_path(data, "layers.LCE-CB.modulus") == 0.5e6
    assert get_key_path(data, "layers.1.shrink_strain.strain.2") == 0.24
    set_key_path(data, "heater.schedule.on_time", 15.0)
    assert load_scene(data).heater.schedule.on_time == 15.0
    with pytest.raises(KeyError, match="no key 'h_side'"):
        get_key_path(data, "environment.h_side")
    with pytest.raises(KeyError, match="out of range"):
        get_key_path(data, "layers.5.thickness")
    with pytest.raises(ValueError, match="bad segment"):
        get_key_path(data, "layers..thickness")


# ---------------------------------------------------------------------------------------------
# (g) monotone by construction; failures are reported, not raised
# ---------------------------------------------------------------------------------------------


def test_shrink_parameterisation_is_monotone_for_every_point_in_the_box() -> None:
    data = scene_to_dict(load_scene("paper-printed-pulsed"))
    rng = np.random.default_rng(1)
    for spec in (
        ShrinkCurveParameters(n_knees=2),
        ShrinkCurveParameters(n_knees=4, fit_end_strain=True),
        ShrinkCurveParameters(n_knees=0),
    ):
        block = _make_block(spec, data)
        lo = np.where(np.isfinite(block.lower), block.lower, -3.0)
        hi = np.where(np.isfinite(block.upper), block.upper, 3.0)
        samples = [lo, hi, *(rng.uniform(lo, hi) for _ in range(300))]
        for x in samples:
            trial = scene_to_dict(load_scene(data), defaults=True)
            block.apply(trial, x)
            scene = load_scene(trial)  # the loader itself demands strictly increasing knots
            curve = scene.layers[1].shrink_strain
            assert curve is not None
            assert np.all(np.diff(curve.temperature) > 0)
            assert np.all(np.diff(curve.strain) >= 0)
            assert curve.strain[0] == curve.strain[1] == 0.0
            if not spec.fit_end_strain:
                assert curve.temperature[-1] == 100.0 and curve.strain[-1] == 0.24


def test_impossible_target_is_reported_not_raised() -> None:
    scene = paper_start_scene()
    # a 1 mm steady radius needs 0.73 strain, beyond the fixed 0.24 at 100 °C
    obs = [Observation("radius_mm", "steady", 1.0, 0.01, CONSTANT, "too tight")]
    rep = calibrate(scene, obs, [ShrinkCurveParameters(layer=1)], absolute_sigma=True)
    assert not rep.fits_data
    assert rep.data[0].flagged and rep.data[0].relative_error > 1.0
    assert any("too tight" in w for w in rep.warnings)
    assert "FLAG" in rep.to_text()


def test_solver_failure_is_reported() -> None:
    rep = calibrate(
        paper_start_scene(), paper_observations(), [ShrinkCurveParameters(layer=1)], max_nfev=2
    )
    assert not rep.success and rep.status == 0
    assert any("did not succeed" in w for w in rep.warnings)
    assert "FAILED" in rep.to_text()
    summary = json.loads(json.dumps(rep.to_dict()))  # JSON-serialisable as it stands
    assert summary["success"] is False and len(summary["data"]) == 5


def test_zero_curvature_start_is_flagged() -> None:
    # onset above every LCE temperature of the data: zero curvature, no gradient
    late = ShrinkCurve((25.0, 95.0, 97.0, 98.0, 100.0), (0.0, 0.0, 0.1, 0.2, 0.24))
    obs = [o for o in paper_observations() if o.time != "steady"]
    rep = calibrate(
        paper_start_scene(), obs, [ShrinkCurveParameters(layer=1, initial=late)], max_nfev=20
    )
    assert not rep.fits_data
    assert any("zero model curvature" in w for w in rep.warnings)


def test_setup_errors_name_the_problem() -> None:
    scene = paper_start_scene()
    obs = paper_observations()
    with pytest.raises(ValueError, match="no key 'h_side'"):
        calibrate(scene, obs, ["environment.h_side"])
    with pytest.raises(ValueError, match="outside"):
        calibrate(scene, obs, [ScalarParameter("heater.power", lower=0.3, upper=0.5)])
    with pytest.raises(ValueError, match="no observations"):
        calibrate(scene, [], ["heater.power"])
    with pytest.raises(ValueError, match="no parameters"):
        calibrate(scene, obs, [])


def test_degenerate_fit_warns_and_reports_undetermined_parameter() -> None:
    # heater power and area enter only through their ratio: the Jacobian is rank deficient
    obs = [o for o in paper_observations() if o.label in ("steady", "constant 20 s")]
    rep = calibrate(paper_start_scene(), obs, ["heater.power", "heater.area"], absolute_sigma=True)
    assert any("ill-conditioned" in w or "not determined" in w for w in rep.warnings)
    assert rep.condition_number > 1e8
    # ... and a single well-posed scalar fit recovers the printed power from its own data
    truth = paper_start_scene()
    steady = Plant.build(truth, n_modes=60, quadrature_points=16).steady()
    data = [Observation("T_heater", "steady", steady["T_heater"], 0.01)]
    start = replace(truth, heater=replace(truth.heater, power=0.2))
    fit = calibrate(start, data, ["heater.power"], absolute_sigma=True)
    assert fit.success
    assert fit.values["heater.power"] == pytest.approx(0.237, rel=1e-6)
