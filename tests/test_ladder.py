"""The fidelity ladder: strip-geometry scene keys, the 1-D / 2-D decision, plant.simulate's rung.

References: the validity map's measured numbers (docs/validity.md), the 1-D modal plant's steady
state, direct calls of the 2-D model (:func:`plant.fem2d.fem2d_simulate` / ``fem2d_steady``) and
the plain 1-D path of a scene without the keys.
"""

from __future__ import annotations

import json
import sys
import tomllib
from typing import Any

import numpy as np
import pytest

import plant
from plant.fem2d import fem2d_simulate, fem2d_steady
from plant.fem2d_mesh import Fem2dSettings
from plant.ladder import decide_model, steady_rise
from plant.scene import SceneError, scene_to_dict
from plant.scene_toml import dumps_toml

PAPER_LENGTH = 17.0e-3  # [m]


def _data(duration: float = 5.0, dt: float = 0.5, **geometry: Any) -> dict[str, Any]:
    """gait-default (17 mm strip) as a dict, shortened, with geometry keys in their tables."""
    data = scene_to_dict(plant.load_scene("gait-default"))
    data["simulation"].update(duration=duration, dt=dt)
    del data["uncertainty"]  # its power_max factor needs [control] power_max
    for key, value in geometry.items():
        table, name = key.split("__")
        data[table][name] = value
    return data


def _scene(**geometry: Any) -> plant.Scene:
    return plant.load_scene(_data(**geometry))


# ----------------------------------------------------------------------------- scene keys


def test_defaults_are_the_one_d_geometry() -> None:
    scene = plant.load_scene("gait-default")
    assert scene.geometry.one_d
    assert _scene(heater__coverage=1.0, environment__edges="insulated") == _scene()
    assert "coverage" not in scene_to_dict(_scene(heater__coverage=1.0))["heater"]


@pytest.mark.parametrize(
    "geometry",
    [
        {"heater__coverage": 0.6},
        {"heater__trace_width": 0.2e-3, "heater__pitch": 0.5e-3, "heater__coverage": 0.8},
        {"environment__edges": "convective"},
        {"environment__edges": "convective", "environment__h_edge": 30.0},
    ],
)
def test_geometry_round_trips_through_dict_and_toml(geometry: dict[str, Any]) -> None:
    scene = _scene(**geometry)
    assert not scene.geometry.one_d
    assert plant.load_scene(scene_to_dict(scene)) == scene
    assert plant.load_scene(tomllib.loads(dumps_toml(scene_to_dict(scene)))) == scene


@pytest.mark.parametrize(
    ("geometry", "key", "words"),
    [
        ({"heater__coverage": 0.0}, "heater.coverage", "(0, 1]"),
        ({"heater__coverage": 1.5}, "heater.coverage", "(0, 1]"),
        ({"heater__coverage": "most"}, "heater.coverage", "expected a number"),
        ({"heater__pitch": 1e-3}, "heater.trace_width", "missing"),
        ({"heater__trace_width": 1e-3}, "heater.pitch", "missing"),
        ({"heater__trace_width": 1e-3, "heater__pitch": 1e-3}, "heater.trace_width", "below"),
        ({"heater__trace_width": -1e-3, "heater__pitch": 1e-3}, "heater.trace_width", "> 0"),
        (
            {"heater__trace_width": 9e-3, "heater__pitch": 10e-3, "heater__coverage": 0.5},
            "heater.trace_width",
            "does not fit",
        ),
        ({"environment__edges": "open"}, "environment.edges", "convective"),
        ({"environment__h_edge": 5.0}, "environment.h_edge", "only with"),
        (
            {"environment__edges": "convective", "environment__h_edge": -1.0},
            "environment.h_edge",
            ">= 0",
        ),
    ],
)
def test_bad_geometry_values_name_the_key(geometry: dict[str, Any], key: str, words: str) -> None:
    with pytest.raises(SceneError) as err:
        _scene(**geometry)
    assert err.value.key == key
    assert words in str(err.value)


def test_declared_geometry_needs_the_strip_length() -> None:
    data = _data(heater__coverage=0.6)
    del data["control"]
    with pytest.raises(SceneError, match=r"control\.strip_length") as err:
        plant.load_scene(data)
    assert err.value.key == "heater.coverage"
    data["control"] = {"strip_length": PAPER_LENGTH}  # a [control] table with only the length
    assert plant.load_scene(data).geometry.coverage == 0.6
    plain = _data(heater__coverage=1.0)
    del plain["control"]
    assert plant.load_scene(plain).geometry.one_d  # coverage 1 needs no length


def test_convective_ends_next_to_a_held_face_need_h_edge() -> None:
    data = _data(environment__edges="convective")
    data["environment"]["h_top"] = "inf"
    data["heater"]["interface"] = 1
    with pytest.raises(SceneError) as err:
        plant.load_scene(data)
    assert err.value.key == "environment.h_edge"


# ----------------------------------------------------------------------------- the decision


@pytest.mark.parametrize("name", ["paper-calibrated-pulsed", "gait-default"])
def test_steady_rise_matches_the_modal_plant(name: str) -> None:
    scene = plant.load_scene(name)
    steady = plant.Plant.build(scene, n_modes=30).steady()
    assert steady_rise(scene) == pytest.approx(steady["T_heater"] - 25.0, abs=1e-6)


def test_steady_rise_with_a_contact_resistance_and_a_face_heater() -> None:
    data = _data()
    data["layers"][0]["contact_resistance"] = 2e-4
    data["heater"]["interface"] = 0
    scene = plant.load_scene(data)
    steady = plant.Plant.build(scene, n_modes=30).steady()
    assert steady_rise(scene) == pytest.approx(steady["T_heater"] - 25.0, rel=1e-6)


def test_one_d_geometry_stays_one_d_with_the_end_effect_reported() -> None:
    decision = decide_model(plant.load_scene("gait-default"))
    assert decision.model == "1d" and decision.inside_map
    assert decision.temperature_error_K == 0.0
    assert "coverage 1, insulated edges" in decision.reason
    # docs/validity.md: 5.6 % mean-curvature deficit at L/H = 31 (17 mm strip)
    assert decision.curvature_end_effect == pytest.approx(0.056, rel=0.02)


def test_partial_coverage_goes_two_d_with_the_maps_error() -> None:
    at_map_point = decide_model(_scene(heater__coverage=0.85))
    assert at_map_point.model == "fem2d"
    # docs/validity.md: -2.5 K at 85 % coverage, L/H = 31 (the 17 mm strip is L/H = 30.9)
    assert at_map_point.temperature_error_K == pytest.approx(2.47, rel=0.02)
    decision = decide_model(_scene(heater__coverage=0.6))
    assert decision.model == "fem2d" and decision.inside_map
    assert 9.06 < decision.temperature_error_K < 19.65  # between the map's 70 % and 55 %
    assert "2-D model" in decision.reason and "heater covers the length" in decision.reason


def test_a_nearly_full_heater_within_tolerance_keeps_one_d() -> None:
    assert decide_model(_scene(heater__coverage=0.9999)).model == "1d"
    loose = _data(heater__coverage=0.9)
    loose["simulation"]["tolerance"]["temperature"] = 2.0
    assert decide_model(plant.load_scene(loose)).model == "1d"
    loose["simulation"]["tolerance"]["temperature"] = 1.0
    assert decide_model(plant.load_scene(loose)).model == "fem2d"


def test_outside_the_map_goes_two_d() -> None:
    low = decide_model(_scene(heater__coverage=0.3))
    assert low.model == "fem2d" and not low.inside_map and "outside" in low.reason
    long = _data(heater__coverage=0.95)
    long["control"]["strip_length"] = 0.2  # L/H = 364
    assert not decide_model(plant.load_scene(long)).inside_map
    coarse = decide_model(_scene(heater__trace_width=2e-3, heater__pitch=5e-3))  # pitch/H = 9
    assert coarse.model == "fem2d" and not coarse.inside_map


def test_serpentine_decisions() -> None:
    fine = decide_model(_scene(heater__trace_width=0.01e-3, heater__pitch=0.02e-3))
    assert fine.model == "1d"  # pitch/H = 0.036: about 0.007 K
    one = decide_model(_scene(heater__trace_width=0.275e-3, heater__pitch=0.55e-3))
    assert one.model == "fem2d"
    assert one.temperature_error_K == pytest.approx(0.20, rel=0.05)  # map: 0.19-0.20 K at 1


def test_convective_ends_estimate() -> None:
    decision = decide_model(_scene(environment__edges="convective"))
    assert decision.model == "fem2d"
    # docs/validity.md measured +1.84 K steady at L/H = 31; the estimate bounds it within 20 %
    assert 1.84 < decision.temperature_error_K < 1.84 / 0.82
    tiny = decide_model(_scene(environment__edges="convective", environment__h_edge=1e-3))
    assert tiny.model == "1d"


@pytest.mark.fem
def test_convective_estimate_bounds_the_two_d_model() -> None:
    for h_edge in (6.0, 24.0):
        scene = _scene(environment__edges="convective", environment__h_edge=h_edge)
        settings = Fem2dSettings(
            length=PAPER_LENGTH, edges="convective", h_edge=h_edge, elements_along=32
        )
        steady = fem2d_steady(scene, settings=settings)
        error = steady_rise(scene) + 25.0 - steady["T_heater"]
        estimate = decide_model(scene).temperature_error_K
        assert error < estimate < 1.3 * error


# ----------------------------------------------------------------------------- plant.simulate


def test_coverage_one_is_bit_identical() -> None:
    plain = plant.simulate(_data())
    keyed = plant.simulate(_data(heater__coverage=1.0, environment__edges="insulated"))
    for name in ("t", "T_heater", "T_max", "curvature"):
        np.testing.assert_array_equal(getattr(keyed, name), getattr(plain, name))
    assert "ladder" not in keyed.info


def test_kept_one_d_is_the_plain_run_with_the_decision_recorded() -> None:
    plain = plant.simulate(_data())
    kept = plant.simulate(_data(heater__coverage=0.9999))
    for name in ("T_heater", "T_max", "curvature"):
        np.testing.assert_array_equal(getattr(kept, name), getattr(plain, name))
    assert kept.info["ladder"]["model"] == "1d"
    assert "within" in kept.info["ladder"]["reason"]
    assert kept.info["n_modes"] == plain.info["n_modes"]


@pytest.mark.fem
def test_coverage_six_tenths_runs_two_d_and_says_why() -> None:
    data = _data(heater__coverage=0.6)
    result = plant.simulate(data)
    ladder = result.info["ladder"]
    assert ladder["model"] == "fem2d" == result.info["model"]
    assert "heater covers the length" in ladder["reason"] and "K >" in ladder["reason"]
    assert ladder["temperature_error_K"] > 0.01
    direct = fem2d_simulate(
        plant.load_scene(data), coverage=0.6, settings=Fem2dSettings(length=PAPER_LENGTH)
    )
    for name in ("t", "T_heater", "T_max", "curvature"):
        np.testing.assert_array_equal(getattr(result, name), getattr(direct, name))
    np.testing.assert_array_equal(result.info["end_deflection_m"], direct.end_deflection)
    assert result.info["settings"]["length"] == PAPER_LENGTH
    json.dumps(plant.jsonable(result.info), allow_nan=False)  # info goes to JSON reports
    assert np.all(result.T_max >= result.T_heater - 1e-12)
    # the partial heater runs hotter than the 1-D model's, as the map says
    one_d = plant.simulate(_data())
    assert result.T_heater[-1] > one_d.T_heater[-1] + 1.0


@pytest.mark.fem
def test_two_d_path_with_times_and_convective_ends() -> None:
    data = _data(environment__edges="convective", environment__h_edge=12.0)
    times = np.array([0.0, 1.0, 2.5])
    result = plant.simulate(data, times=times)
    settings = Fem2dSettings(length=PAPER_LENGTH, edges="convective", h_edge=12.0)
    direct = fem2d_simulate(plant.load_scene(data), settings=settings, times=times)
    np.testing.assert_array_equal(result.t, times)
    np.testing.assert_array_equal(result.T_heater, direct.T_heater)
    np.testing.assert_array_equal(result.curvature, direct.curvature)


def test_two_d_refuses_one_d_options_and_what_it_cannot_represent() -> None:
    with pytest.raises(ValueError, match="n_modes"):
        plant.simulate(_data(heater__coverage=0.6), n_modes=5)
    data = _data(heater__coverage=0.6)
    data["initial"] = {"temperature": 30.0}
    with pytest.raises(ValueError, match=r"\[initial\]"):
        plant.simulate(data)


def test_without_scikit_fem_a_two_d_scene_names_the_extra(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setitem(sys.modules, "skfem", None)  # import skfem now raises ImportError
    with pytest.raises(ModuleNotFoundError, match=r"pip install lcegait\[fem\]"):
        plant.simulate(_data(heater__coverage=0.6))
    kept = plant.simulate(_data(heater__coverage=0.9999))  # 1-D needs no extra
    assert kept.info["ladder"]["model"] == "1d"


def test_ladder_tables_from_a_study_report() -> None:
    from experiments.validity import ladder_tables

    def row(ratio: float, coverage: float, steady: float, pulsed: float) -> dict[str, Any]:
        return {
            "edges": "insulated",
            "stress_state": "plane_stress",
            "ratio": ratio,
            "coverage": coverage,
            "steady_T_heater_err_K": steady,
            "pulsed_T_heater_err_K": pulsed,
        }

    def serpentine(ratio: float, steady: float, pulsed: float) -> dict[str, Any]:
        return {
            "pitch_over_thickness": ratio,
            "steady_T_heater_err_K": steady,
            "pulsed_T_heater_err_K": pulsed,
        }

    other = {**row(5.0, 1.0, 9.0, 9.0), "edges": "convective"}
    report = {
        "scene": "paper-calibrated-pulsed",
        "map": [
            row(5.0, 0.5, -2.0, 1.5),
            row(5.0, 1.0, 0.0, 0.01),
            row(20.0, 0.5, -3.0, 4.0),
            row(20.0, 1.0, 0.0, 0.02),
            other,
        ],
        "serpentine": [serpentine(2.0, -0.5, 0.6), serpentine(1.0, -0.2, 0.1)],
        "paper_strip": {"one_d_steady_T_heater": 87.5},
    }
    tables = ladder_tables(report)
    assert tables["coverage"] == (0.5, 1.0) and tables["length_over_thickness"] == (5.0, 20.0)
    assert tables["patch_error_K"] == ((2.0, 0.01), (4.0, 0.02))
    assert tables["serpentine_pitch_over_thickness"] == (1.0, 2.0)
    assert tables["serpentine_error_K"] == (0.2, 0.6)
    assert tables["rise_K"] == 62.5


def test_check_one_d_refuses_only_scenes_that_need_two_d() -> None:
    from plant.ladder import check_one_d

    check_one_d(plant.load_scene("gait-default"), "here")
    check_one_d(_scene(heater__coverage=0.9999), "here")  # the map keeps 1-D
    with pytest.raises(ValueError, match=r"plant\.choose_fidelity: .*2-D model.*plant\.simulate"):
        check_one_d(_scene(heater__coverage=0.6), "plant.choose_fidelity")


def test_one_d_only_paths_refuse_a_scene_that_needs_2d() -> None:
    # the reference solver, the scene sweep and the design sweep have only the 1-D model
    data = _data(heater__coverage=0.6)
    with pytest.raises(ValueError, match=r"plant\.reference_simulate: .* needs the 2-D model"):
        plant.reference_simulate(data)
    with pytest.raises(ValueError, match=r"plant\.simulate_sweep: .* needs the 2-D model"):
        plant.simulate_sweep([data])
    with pytest.raises(ValueError, match=r"batched design sweep: .* needs the 2-D model"):
        plant.design_sweep(data, {"h": [10.0, 12.0]})


@pytest.mark.fem
def test_cli_simulate_runs_a_partial_heater_on_the_2d_model_and_says_why(
    tmp_path: Any, capsys: pytest.CaptureFixture[str]
) -> None:
    from experiments import cli

    data = _data(heater__coverage=0.6)
    data["simulation"]["duration"] = 2.0
    path = tmp_path / "partial.toml"
    plant.dump_scene_toml(data, path)
    assert cli.main(["simulate", str(path)]) == 0
    out = capsys.readouterr().out
    assert "model            fem2d" in out and "why this model" in out
    assert cli.main(["simulate", str(path), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["info"]["ladder"]["model"] == "fem2d" and report["response_time"] is None
    with pytest.raises(SystemExit) as help_exit:  # argparse's --help, as for calibrate
        cli.main(["validity", "--help"])
    assert help_exit.value.code == 0
    assert "lcegait validity" in capsys.readouterr().out


def test_fidelity_cache_does_not_skip_the_2d_refusal() -> None:
    # the cache key leaves out the tolerance the ladder decides on: a loose scene of the same
    # thermal problem must not let a tight one through on a cached plant
    plant.clear_fidelity_cache()
    loose = _data(heater__coverage=0.97)
    loose["simulation"]["tolerance"] = {"temperature": 5.0, "radius": 0.5}
    tight = _data(heater__coverage=0.97)
    assert decide_model(plant.load_scene(loose)).model == "1d"
    assert decide_model(plant.load_scene(tight)).model == "fem2d"
    plant.choose_fidelity(plant.load_scene(loose))
    with pytest.raises(ValueError, match=r"plant\.choose_fidelity: .* needs the 2-D model"):
        plant.choose_fidelity(plant.load_scene(tight))


def test_cli_refuses_1d_options_and_the_reference_for_a_2d_scene(
    tmp_path: Any, capsys: pytest.CaptureFixture[str]
) -> None:
    from experiments import cli

    path = tmp_path / "partial.toml"
    plant.dump_scene_toml(_data(heater__coverage=0.6), path)
    assert cli.main(["simulate", str(path), "--reference"]) == 2
    assert "--reference: the reference solver is 1-D" in capsys.readouterr().err
    assert cli.main(["simulate", str(path), "--n-modes", "3"]) == 2
    assert "n_modes" in capsys.readouterr().err
    assert cli.main(["validity", "no-such-scene"]) == 2
    assert "no-such-scene" in capsys.readouterr().err
