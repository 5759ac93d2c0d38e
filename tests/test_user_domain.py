"""Cases a user tries that the other tests never saw: edges of the domain, odd input, odd scenes.

Each expectation is the documented contract (docs/cli.md, docs/scenes.md, docs/sweeps.md) or an
independent computation (the per-scene path, the steady state), not the output of the code under
test.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import plant
from controllers import Infeasible, design_controller
from experiments.cli import main


def _run(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(args)
    out, err = capsys.readouterr()
    return code, out, err


def _one_error_line(err: str) -> str:
    """The single ``lcegait: error:`` line the contract promises for bad input."""
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("lcegait: error: "), err
    return lines[0]


def _scene_dict(**changes: Any) -> dict[str, Any]:
    data = plant.scene_to_dict(plant.load_scene("gait-default"))
    data.update(changes)
    return data


def _write(tmp_path: Path, data: dict[str, Any], name: str = "scene.toml") -> Path:
    path = tmp_path / name
    plant.dump_scene_toml(plant.load_scene(data), path)
    return path


def _thick_pi_scene() -> plant.Scene:
    """gait-default with a 10 mm PI layer (the domain's thickest): the band is out of reach."""
    data = _scene_dict(name="thick-pi")
    data["layers"][0]["thickness"] = 1e-2
    return plant.load_scene(data)


def test_thick_layer_band_is_out_of_reach_by_the_steady_state() -> None:
    # the independent reason: heating at the full capability forever bends the strip no more
    # than to its steady radius, far above the band's 4.2 mm small edge
    scene = _thick_pi_scene()
    full = scene.control.power_max / scene.heater.power
    steady = plant.Plant.build(scene).steady(full)["curvature"]
    assert plant.radius_mm(np.array([steady]))[0] > 100 * scene.control.band_mm[0]


@pytest.mark.parametrize("name", ["pi", "cycle"])
def test_unreachable_band_is_infeasible_not_a_design_error(name: str) -> None:
    # the PI loop's margins cannot be met on this slow strip either, but the band is the limit:
    # the contract's Infeasible (exit 3), not the designer's ValueError (exit 2, "bad input")
    with pytest.raises(Infeasible):
        design_controller(_thick_pi_scene(), name)


def test_design_cli_unreachable_band_exits_3(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "thick.toml"
    plant.dump_scene_toml(_thick_pi_scene(), path)
    code, out, err = _run(["design", str(path), "--controller", "pi", "--json"], capsys)
    assert code == 3, err
    report = json.loads(out)
    assert report["feasible"] is False
    assert report["reason"]
    assert report["reachable_band_mm"][0] > 4.2


def test_design_main_job_unreachable_band_exits_3(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # without --json and overrides, design runs the main job; an unreachable band is still the
    # documented exit 3 with one "infeasible" line, not exit 2 ("bad input")
    path = tmp_path / "thick.toml"
    plant.dump_scene_toml(_thick_pi_scene(), path)
    args = ["design", str(path), "--controller", "pi", "--out", str(tmp_path / "out")]
    code, _out, err = _run(args, capsys)
    assert code == 3, err
    lines = [line for line in err.splitlines() if line.startswith("lcegait:")]
    assert len(lines) == 1 and lines[0].startswith("lcegait: infeasible: "), err


def test_design_cli_mpc_unreachable_band_exits_3(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # the MPC entry is designed through the registry too: the same exit 3 and JSON verdict
    path = tmp_path / "thick.toml"
    plant.dump_scene_toml(_thick_pi_scene(), path)
    code, out, err = _run(["design", str(path), "--controller", "mpc", "--json"], capsys)
    assert code == 3, err
    report = json.loads(out)
    assert report["feasible"] is False
    assert report["reachable_band_mm"][0] > 4.2


def test_certify_cli_unreachable_band_exits_3(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "thick.toml"
    plant.dump_scene_toml(_thick_pi_scene(), path)
    args = ["certify", str(path), "--controller", "pi", "--samples", "1", "--cycles", "4"]
    code, out, err = _run([*args, "--json"], capsys)
    assert code == 3
    assert out == ""
    assert err.strip().startswith("lcegait: infeasible: ")
    assert len(err.strip().splitlines()) == 1


def _no_camera(tmp_path: Path, uncertainty: dict[str, Any] | None = None) -> Path:
    data = _scene_dict(name="no-camera", sensor={"noise": 0.0, "bias": 0.0})
    data["uncertainty"] = uncertainty or {"ambient": [20.0, 30.0]}
    return _write(tmp_path, data)


def test_curvature_controller_without_camera_says_why(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _no_camera(tmp_path)
    args = ["certify", str(path), "--controller", "curvature", "--samples", "1", "--cycles", "4"]
    code, out, err = _run([*args, "--json"], capsys)
    assert code == 2 and out == ""
    line = _one_error_line(err)
    assert "curvature sensor" in line and "[sensor.curvature]" in line


def test_a_camera_rate_range_does_not_stand_in_for_the_camera(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # a rate range is accepted (it gives every run a camera), but the curvature controller is
    # designed on the nominal scene, which must have one: the message says so
    path = _no_camera(tmp_path, {"sensor.curvature.rate": [5.0, 10.0]})
    args = ["certify", str(path), "--controller", "curvature", "--samples", "1", "--cycles", "4"]
    code, _, err = _run(args, capsys)
    assert code == 2
    assert "sensor.curvature.rate" in _one_error_line(err)


def test_camera_range_without_camera_points_at_the_table() -> None:
    data = _scene_dict(sensor={"noise": 0.0})
    data["uncertainty"] = {"sensor.curvature.noise": [0.0, 0.05]}
    with pytest.raises(plant.SceneError, match=r"uncertainty\.sensor\.curvature\.noise") as info:
        plant.load_scene(data)
    assert "[sensor.curvature]" in str(info.value)


@pytest.mark.parametrize(
    "entry",
    [
        {"factor": [0.9, 1.1], "extra": 1.0},  # a relative range is the factor pair alone
        {"scale": [0.9, 1.1]},  # not a form of range at all
        {},
    ],
)
def test_malformed_range_table_names_its_key(entry: dict[str, Any]) -> None:
    data = _scene_dict()
    data["uncertainty"] = {"ambient": entry}
    with pytest.raises(plant.SceneError) as info:
        plant.load_scene(data)
    message = str(info.value)
    assert message.startswith("uncertainty.ambient: "), message
    assert "unknown override" not in message  # ambient is a known key: the form is the error


def test_nested_key_groups_still_read_as_dotted_keys() -> None:
    data = _scene_dict()
    data["uncertainty"] = {
        "layers": {"1": {"diffusivity": {"factor": [0.8, 1.2]}}},
        "sensor": {"noise": [0.0, 0.5]},
    }
    bounds = plant.load_scene(data).uncertainty.bounds
    assert bounds["layers.1.diffusivity"] == pytest.approx((0.8 * 1.54e-6, 1.2 * 1.54e-6))
    assert bounds["sensor.noise"] == (0.0, 0.5)


def test_degenerate_range_is_one_corner_and_a_constant_sample() -> None:
    data = _scene_dict()
    data["uncertainty"] = {"ambient": [25.0, 25.0], "h_top": {"factor": [1.0, 1.0]}}
    uset = plant.load_scene(data).uncertainty
    assert uset.corners() == [{"ambient": 25.0, "h_top": 12.0}]
    assert all(p == {"ambient": 25.0, "h_top": 12.0} for p in uset.sample(3, seed=1))


def _per_scene(base: str, changes: dict[str, float]) -> tuple[float, float]:
    scene = plant.override(plant.load_scene(base), changes)
    steady = plant.Plant.build(scene).steady()
    return steady["T_heater"], float(plant.radius_mm(np.array([steady["curvature"]]))[0])


def test_sweep_power_above_the_base_capability_with_a_larger_capability() -> None:
    # power 0.45 W exceeds gait-default's power_max 0.4 W, but each scene raises power_max too:
    # valid per scene (docs/sweeps.md: coupled constraints are checked per scene)
    grid = {"power_max": [0.5, 0.6], "power": [0.3, 0.45]}
    result = plant.design_sweep("gait-default", grid)
    assert list(result["power"]) == [0.3, 0.45, 0.3, 0.45]
    for i, (limit, power) in enumerate(zip(result["power_max"], result["power"], strict=True)):
        expected_T, expected_r = _per_scene("gait-default", {"power_max": limit, "power": power})
        assert result["steady_T_heater_C"][i] == pytest.approx(expected_T, rel=1e-9)
        assert result["steady_radius_mm"][i] == pytest.approx(expected_r, rel=1e-9)


def test_sweep_still_refuses_a_scene_with_power_above_its_capability() -> None:
    with pytest.raises(ValueError, match=r"grid scene 1: power above power_max"):
        plant.design_sweep("gait-default", {"power_max": [0.35], "power": [0.3, 0.38]})
    with pytest.raises(ValueError, match=r"grid key 'power' = 0.5"):
        plant.design_sweep("gait-default", {"power": [0.1, 0.5]})  # the base's 0.4 W


def test_sweep_list_grid_mixing_h_and_one_face_names_both_dicts() -> None:
    with pytest.raises(ValueError, match=r"grid\[0\] and grid\[1\]"):
        plant.design_sweep("gait-default", [{"h": 10.0}, {"h_top": 20.0}])


@pytest.mark.parametrize(
    "grid", [{"h": [True]}, {"h": ["10"]}, [{"h": "10"}], [{"power": True}]]
)
def test_sweep_values_must_be_numbers(grid: Any) -> None:
    # float() would read True as 1 W/(m² K) and "10" as 10: a typo, not a value in the key's unit
    with pytest.raises(ValueError, match=r"'(h|power)'.*: expected (a number|numbers)"):
        plant.design_sweep("gait-default", grid)


@pytest.mark.parametrize(
    ("args", "option"),
    [
        (["design", "--controller", "pi", "--cycles", "0", "--json"], "--cycles"),
        (["design", "--controller", "pi", "--cycles", "-3", "--json"], "--cycles"),
        (["design", "--controller", "pi", "--sensor", "seed=1.5", "--json"], "--sensor seed"),
        (["simulate", "gait-default", "--n-modes", "0", "--json"], "--n-modes"),
        (["simulate", "gait-default", "--quadrature", "-1"], "--quadrature"),
        (["demo", "--cycles", "0"], "--cycles"),
    ],
)
def test_bad_counts_exit_2_naming_the_option(
    args: list[str], option: str, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out, err = _run(args, capsys)
    assert code == 2 and out == ""
    assert _one_error_line(err).startswith(f"lcegait: error: {option}: ")


def test_unreachable_scheduler_is_one_line_naming_the_option(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # what dask.distributed raises after its connect timeout (30 s by default), without waiting
    def refuse(workers: int | None = None, scheduler: str | None = None) -> plant.Executor:
        raise OSError(f"Timed out trying to connect to {scheduler} after 30 s")

    monkeypatch.setattr(plant, "make_executor", refuse)
    sweep = ["sweep", "gait-default", "--grid", "h=6:12:2", "--scheduler", "tcp://127.0.0.1:1"]
    code, out, err = _run([*sweep, "--json"], capsys)
    assert code == 2 and out == ""
    assert _one_error_line(err).startswith("lcegait: error: --scheduler 'tcp://127.0.0.1:1': ")
    certify = ["certify", "gait-default", "--controller", "pi", "--scheduler", "tcp://127.0.0.1:1"]
    code, out, err = _run([*certify, "--json"], capsys)
    assert code == 2 and out == ""
    assert "--scheduler" in _one_error_line(err)


@pytest.mark.parametrize(
    ("args", "start"),
    [
        # a repeated key would silently keep only its last value
        (["sweep", "gait-default", "--grid", "h=10:12:2", "--grid", "h=5:6:2"], "--grid h: "),
        (["design", "--plant", "h_top=10", "--plant", "h_top=14", "--json"], "--plant h_top: "),
        (["optimize", "--plant", "ambient=20", "--plant", "ambient=30"], "--plant ambient: "),
        (["design", "--sensor", "noise=0.1", "--sensor", "noise=0.2"], "--sensor noise: "),
        # refused before the work, not after it
        (["sweep", "gait-default", "--grid", "h=10:12:2", "--csv", "/no/such/dir/a.csv"], "--csv "),
        (["simulate", "gait-default", "--plot", "trace.txt"], "--plot "),
        (["certify", "gait-default", "--controller", "pi", "--plot", "worst.doc"], "--plot "),
    ],
)
def test_ambiguous_or_unwritable_options_exit_2(
    args: list[str], start: str, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out, err = _run(args, capsys)
    assert code == 2 and out == ""
    assert _one_error_line(err).startswith(f"lcegait: error: {start}")


def test_a_key_given_quoted_and_as_a_table_is_refused() -> None:
    # TOML allows both spellings side by side; one key may have one range
    data = _scene_dict()
    data["uncertainty"] = {
        "layers.1.diffusivity": [1.0e-6, 2.0e-6],
        "layers": {"1": {"diffusivity": [1.0e-6, 3.0e-6]}},
    }
    with pytest.raises(plant.SceneError, match=r"^uncertainty\.layers\.1\.diffusivity: given"):
        plant.load_scene(data)


def test_a_factor_of_a_held_face_asks_for_an_absolute_range() -> None:
    data = _scene_dict()
    data["environment"]["h_bottom"] = "inf"
    data["uncertainty"] = {"h_bottom": {"factor": [0.75, 1.25]}}
    with pytest.raises(plant.SceneError, match=r"^uncertainty\.h_bottom: .*absolute range"):
        plant.load_scene(data)
    data["uncertainty"] = {"h_bottom": [10.0, 20.0]}  # an absolute range of a held face is fine
    assert plant.load_scene(data).uncertainty.bounds == {"h_bottom": (10.0, 20.0)}


def test_a_binary_file_is_named_as_not_text(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    binary = tmp_path / "photo.toml"
    binary.write_bytes(b"\xff\xfe\x00\x01")
    with pytest.raises(plant.SceneError, match=r"photo\.toml is not UTF-8 text"):
        plant.load_scene(binary)
    code, _, err = _run(["certify", "gait-default", "--controller", "pi", "--uncertainty",
                         str(binary)], capsys)  # fmt: skip
    assert code == 2
    assert _one_error_line(err).startswith(f"lcegait: error: --uncertainty {str(binary)!r}: ")


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"band_mm": (4.2, 27.4, 50.0)}, "band_mm"),  # a third value was silently dropped
        ({"band_mm": "4.2-27.4"}, "band_mm"),
        ({"band_mm": 4.2}, "band_mm"),
        ({"period": "25"}, "period"),  # a string was read as 25 s
        ({"period": True}, "period"),  # a bool was read as 1 s
        ({"power_max": "0.4"}, "power_max"),
        ({"temperature_limit": -math.inf}, "temperature_limit"),  # was read as "no limit"
    ],
)
def test_gait_spec_refuses_values_that_are_not_numbers(
    overrides: dict[str, Any], field: str
) -> None:
    from controllers import GaitSpec

    with pytest.raises(ValueError, match=rf"^{field} must be"):
        GaitSpec.from_scene("gait-default", **overrides)
    with pytest.raises(ValueError, match=rf"^{field} must be"):
        GaitSpec.from_scene("gait-default").replace(**overrides)


@pytest.mark.slow  # the optimiser twice, about 5 s
def test_mpc_on_a_band_the_optimiser_cannot_reach_is_infeasible() -> None:
    # a [control] table with the band only: the capability defaults to heater.power (0.237 W),
    # where the optimiser (lcegait optimize: success false, exit 3) finds the small edge out of
    # reach; the MPC, whose reference gait that optimiser designs, must say the same (exit 3
    # of certify), not "no reference gait" as a ValueError (exit 2, bad input)
    from controllers import optimal_periodic_gait

    data = _scene_dict(name="band-only", control={"band_mm": [4.2, 27.4]})
    data.pop("uncertainty")
    scene = plant.load_scene(data)
    gait = optimal_periodic_gait(scene)
    assert not gait.success and gait.binding == "reach_small"
    with pytest.raises(Infeasible) as info:
        design_controller(scene, "mpc")
    assert info.value.reason == gait.reason


def test_a_reader_that_stops_early_gets_no_traceback() -> None:
    # lcegait simulate --json | head -c 10: the JSON (about 0.5 MB) no longer fits the pipe
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    command = [sys.executable, "-m", "experiments.cli", "simulate", "gait-default", "--json"]
    with subprocess.Popen(
        command, cwd=root, stdout=subprocess.PIPE, stderr=subprocess.PIPE
    ) as proc:
        assert proc.stdout is not None and proc.stderr is not None
        assert proc.stdout.read(10) == b'{"t": [0.0'
        proc.stdout.close()
        err = proc.stderr.read().decode()
        code = proc.wait(timeout=120)
    assert "Traceback" not in err, err
    assert code == 141


def test_ctrl_c_during_a_certification_is_one_line_and_code_130() -> None:
    import os
    import signal
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    command = [sys.executable, "-m", "experiments.cli", "certify", "gait-default",
               "--controller", "pi", "--samples", "64", "--cycles", "30", "--json"]  # fmt: skip
    env = dict(os.environ, OMP_NUM_THREADS="1")
    with subprocess.Popen(
        command, cwd=root, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE
    ) as proc:
        assert proc.stdout is not None and proc.stderr is not None
        seen = b""
        while b"[certify" not in seen:  # the runs have started
            chunk = proc.stderr.read(1)
            assert chunk, seen
            seen += chunk
        proc.send_signal(signal.SIGINT)
        err = (seen + proc.stderr.read()).decode()
        out = proc.stdout.read()
        code = proc.wait(timeout=60)
    assert code == 130
    assert out == b""
    assert "Traceback" not in err
    assert err.replace("\r", "\n").splitlines()[-1] == "lcegait: interrupted"


def test_an_index_with_leading_zeros_is_not_a_second_spelling() -> None:
    # "layers.01.thickness" read as layer 1 would let one set or grid hold the key twice
    data = _scene_dict()
    data["uncertainty"] = {"layers.01.thickness": {"factor": [0.9, 1.1]}}
    with pytest.raises(plant.SceneError, match=r"leading zeros; write 1"):
        plant.load_scene(data)
    with pytest.raises(ValueError, match=r"leading zeros"):
        plant.override(plant.load_scene("gait-default"), {"layers.01.thickness": 1e-4})


def test_design_controllers_refuses_a_bare_string() -> None:
    from controllers import design_controllers

    with pytest.raises(ValueError, match=r"write \['pi'\]"):
        design_controllers(plant.load_scene("gait-default"), "pi")


def _symmetric_three_layers(tmp_path: Path) -> Path:
    # PI / LCE / PI heated at the top face: the chosen one-point quadrature of the LCE sees its
    # mean temperature only, and a symmetric stack then stays flat to rounding (~1e-16 1/m)
    data = _scene_dict(name="three-top")
    data["layers"].append({**data["layers"][0], "name": "PI-cap"})
    data["heater"]["interface"] = 3
    return _write(tmp_path, data)


def test_a_strip_flat_to_rounding_has_no_response_time(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _symmetric_three_layers(tmp_path)
    one_point = plant.Plant.build(plant.load_scene(path), quadrature_points=1)
    assert abs(one_point.steady(1.0)["curvature"]) < 1e-12  # the premise: rounding only
    assert plant.response_time(one_point) is None  # was brentq's "different signs"
    code, out, err = _run(["simulate", str(path), "--json"], capsys)
    assert code == 0, err
    assert json.loads(out)["response_time"] is None



def test_a_shrink_curve_built_from_lists_simulates_like_tuples() -> None:
    # ShrinkCurve's fields are typed as tuples but lists evaluate the same; a cache keyed on
    # the curve object raised "unhashable type: 'list'" inside simulate
    scene = plant.load_scene("gait-default")
    lce = scene.layers[1]
    assert lce.shrink_strain is not None
    listed = plant.ShrinkCurve(
        list(lce.shrink_strain.temperature), list(lce.shrink_strain.strain)  # type: ignore[arg-type]
    )
    layers = (scene.layers[0], dataclasses.replace(lce, shrink_strain=listed))
    b = plant.simulate(dataclasses.replace(scene, layers=layers))  # first: no cached choice
    a = plant.simulate(scene)
    assert np.array_equal(a.curvature, b.curvature)


@pytest.mark.parametrize(
    ("kwargs", "named"),
    [
        ({"seed": -1}, "seed"),
        ({"seed": None}, "seed"),
        ({"seed": 1.5}, "seed"),
        ({"uncertainty": [1, 2]}, "uncertainty"),
    ],
)
def test_certify_refuses_bad_arguments_naming_them(kwargs: dict[str, Any], named: str) -> None:
    # before any run: numpy's "expected non-negative integer" / a bare TypeError from dict()
    from controllers import certify

    with pytest.raises(ValueError, match=rf"^{named} must be"):
        certify("gait-default", "pi", samples=1, cycles=4, **kwargs)


@pytest.mark.parametrize("name", ["pi", "cycle"])
def test_a_strip_that_starts_warm_keeps_the_band(name: str) -> None:
    # an [initial] table (the strip at 40 °C) is part of the design scene: the filter and the
    # cold-hold model start there (they started at rest, read the warm strip as an offset and
    # ended the first evaluated cycle at 28.12 mm, past the band's +2 %, for ten cycles)
    scene = plant.load_scene(_scene_dict(name="warm-start", initial={"temperature": 40.0}))
    summary = simulate_closed_loop_summary(scene, name)
    lo, hi = scene.control.band_mm
    assert all(hi * 0.95 <= r <= hi * 1.02 for r in summary["cycle_max_radius_mm"])
    assert all(lo * 0.98 <= r <= lo * 1.05 for r in summary["cycle_min_radius_mm"])


def simulate_closed_loop_summary(scene: plant.Scene, name: str) -> dict[str, Any]:
    from controllers import simulate_closed_loop

    gait = design_controller(scene, name)
    return simulate_closed_loop(scene, gait, cycles=8, startup_cycles=3).summary
