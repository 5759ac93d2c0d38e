"""plant.design_sweep against the per-scene path, and its batched pieces against plant.modes."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest

import plant
from experiments.cli import main
from plant.batched_modes import StackBatch, batched_basis, batched_rates
from plant.modes import ThermalStack


def _per_scene(base: plant.Scene, changes: dict[str, float]) -> dict[str, float]:
    """The documented per-scene path: Plant.build defaults, steady, response_time."""
    over = dict(changes)
    if "h" in over:
        h = over.pop("h")
        over.update(h_top=h, h_bottom=h)
    p = plant.Plant.build(plant.override(base, over))
    steady = p.steady()
    rt = plant.response_time(p)
    return {
        "steady_T_heater_C": steady["T_heater"],
        "steady_radius_mm": float(plant.radius_mm(np.array([steady["curvature"]]))[0]),
        "response_time_s": np.nan if rt is None else rt,
        "horizon_s": 40.0 / float(p.basis.rates[0]),
    }


def _assert_matches(base: plant.Scene, result: plant.DesignSweep) -> None:
    for i in range(len(result)):
        ref = _per_scene(base, {k: float(result[k][i]) for k in result.keys})
        for name in plant.RESULT_COLUMNS:
            got, want = float(result[name][i]), ref[name]
            if np.isnan(want) or np.isinf(want):
                assert got == want or (np.isnan(got) and np.isnan(want)), (i, name, got, want)
                continue
            # the per-scene root search stops at xtol = 1e-12 of its scan horizon (brentq): for
            # response times far below the horizon that, not 1e-9, bounds the agreement
            slack = 2e-12 * ref["horizon_s"] if name == "response_time_s" else 0.0
            assert abs(got - want) <= 1e-9 * abs(want) + slack, (i, name, got, want)


def _scene(interface: int, three_layers: bool = False) -> plant.Scene:
    data: dict[str, Any] = plant.scene_to_dict(plant.load_scene("paper-calibrated-pulsed"))
    if three_layers:
        data["layers"].append(dict(data["layers"][0], name="cap", thickness=2e-5))
        data["layers"][0]["thermal_expansion"] = 2e-5
    data["heater"]["interface"] = interface
    return plant.load_scene(data)


def test_columns_equal_the_per_scene_path() -> None:
    base = plant.load_scene("paper-calibrated-pulsed")
    grid = {"layers.1.thickness": [2e-4, 6e-4], "h": [6.0, 30.0], "power": [0.1, 0.3]}
    result = plant.design_sweep(base, grid)
    assert len(result) == 8
    assert list(result.columns) == [*grid, *plant.RESULT_COLUMNS]
    # first key slowest, as itertools.product
    np.testing.assert_array_equal(result["layers.1.thickness"], [2e-4] * 4 + [6e-4] * 4)
    np.testing.assert_array_equal(result["power"], [0.1, 0.3] * 4)
    _assert_matches(base, result)


@pytest.mark.parametrize("interface", [0, 2])
def test_heater_on_another_interface(interface: int) -> None:
    base = _scene(interface)
    grid = {
        "layers.1.thickness": [1e-4, 7e-4],
        "h_top": [0.0, 40.0],
        "layers.0.thermal_expansion": [3e-5],
        "layers.1.shrink_shift": [-5.0, 5.0],
    }
    _assert_matches(base, plant.design_sweep(base, grid))


def test_three_layers_with_expansion_scale_and_ambient() -> None:
    base = _scene(3, three_layers=True)
    grid = {
        "layers.2.thickness": [1e-5, 1e-4],
        "layers.1.shrink_scale": [0.5, 1.5],
        "layers.1.modulus": [2e5, 2e6],
        "ambient": [20.0, 40.0],
    }
    _assert_matches(base, plant.design_sweep(base, grid))


def test_zero_power_has_no_response_and_an_infinite_radius() -> None:
    base = plant.load_scene("paper-calibrated-pulsed")
    result = plant.design_sweep(base, {"power": [0.0, 0.2]})
    assert np.isnan(result["response_time_s"][0]) and np.isfinite(result["response_time_s"][1])
    assert result["steady_radius_mm"][0] == np.inf
    assert result["steady_T_heater_C"][0] == base.environment.ambient
    _assert_matches(base, result)


def test_list_of_dicts_grid() -> None:
    base = plant.load_scene("gait-default")
    rows = [{"power": 0.2}, {"h_top": 20.0, "layers.1.thickness": 3e-4}, {}]
    result = plant.design_sweep(base, rows)
    np.testing.assert_array_equal(result["power"], [0.2, base.heater.power, base.heater.power])
    np.testing.assert_array_equal(result["h_top"], [12.0, 20.0, 12.0])
    _assert_matches(base, result)


@pytest.mark.parametrize(
    ("grid", "named"),
    [
        ({"layers.5.thickness": [1e-4]}, "layers.5.thickness"),
        ({"heater.power": [0.1]}, "heater.power"),
        ({"layers.1.thickness": [1e-4, -1e-4]}, "layers.1.thickness"),
        ({"power": [0.1, np.nan]}, "power"),
        ({"layers.0.shrink_shift": [1.0]}, "layers.0.shrink_shift"),  # PI has no shrink curve
        ({"h": [10.0], "h_top": [5.0]}, "h_top"),
        ({"h_top": [0.0, 1.0], "h_bottom": [0.0]}, "h_bottom"),
        ({"power": []}, "power"),
        ([{"power": 0.1}, {"h_top": "warm"}], "h_top"),
    ],
)
def test_bad_grid_raises_naming_the_key(grid: Any, named: str) -> None:
    base = plant.load_scene("paper-calibrated-pulsed")
    with pytest.raises(ValueError, match=named.replace(".", r"\.")):
        plant.design_sweep(base, grid)


# 2 500 scenes: two chunks of the sweep, so the executor really ships several tasks
_EXECUTOR_GRID = {
    "layers.1.thickness": np.linspace(2e-4, 8e-4, 10),
    "h": np.linspace(6.0, 40.0, 10),
    "power": np.linspace(0.1, 0.4, 25),
}


def _assert_same_sweep(got: plant.DesignSweep, want: plant.DesignSweep) -> None:
    assert got.keys == want.keys
    for name in (*want.keys, *plant.RESULT_COLUMNS):
        a, b = got[name], want[name]
        same = np.isclose(a, b, rtol=1e-12, atol=0.0) | (np.isnan(a) & np.isnan(b)) | (a == b)
        assert same.all(), name


def test_executor_sweep_equals_serial() -> None:
    base = plant.load_scene("paper-calibrated-pulsed")
    serial = plant.design_sweep(base, _EXECUTOR_GRID)
    calls: list[tuple[int, int]] = []
    chunked = plant.design_sweep(
        base,
        _EXECUTOR_GRID,
        executor=plant.SerialExecutor(chunk_size=1),
        progress=lambda done, total: calls.append((done, total)),
    )
    _assert_same_sweep(chunked, serial)
    assert calls[-1] == (2500, 2500) and len(calls) == 2


@pytest.mark.dask
@pytest.mark.slow
def test_dask_sweep_equals_serial() -> None:
    base = plant.load_scene("paper-calibrated-pulsed")
    serial = plant.design_sweep(base, _EXECUTOR_GRID)
    with plant.DaskExecutor(workers=2, processes=False, chunk_size=1) as executor:
        distributed = plant.design_sweep(base, _EXECUTOR_GRID, executor=executor)
    _assert_same_sweep(distributed, serial)


def _stacks() -> list[ThermalStack]:
    rng = np.random.default_rng(7)
    base = plant.load_scene("paper-calibrated-pulsed")
    return [
        ThermalStack.from_scene(
            plant.override(
                base,
                {
                    "layers.1.thickness": rng.uniform(1e-4, 1e-3),
                    "layers.0.diffusivity": rng.uniform(1e-8, 1e-6),
                    "h_top": rng.uniform(0.0, 50.0),
                    "h_bottom": rng.uniform(0.5, 50.0),
                },
            )
        )
        for _ in range(12)
    ]


def test_batched_rates_equal_modal_rates() -> None:
    stacks = _stacks()
    rates = batched_rates(StackBatch.from_stacks(stacks), 10)
    for got, stack in zip(rates, stacks, strict=True):
        np.testing.assert_allclose(got, plant.modal_rates(stack, 10), rtol=1e-12, atol=0)


def test_batched_basis_equals_modal_basis() -> None:
    stacks = _stacks()
    basis = batched_basis(StackBatch.from_stacks(stacks), 6)
    for s, stack in enumerate(stacks):
        ref = plant.modal_basis(stack, 6)
        z = np.linspace(0.0, stack.boundaries[-1], 9)[:-1]
        layer = stack.layer_of(z)
        local = (z - stack.boundaries[layer])[None, :].repeat(len(stacks), 0)
        got = basis.shapes(layer.tolist(), local)[s]
        np.testing.assert_allclose(got, ref.shapes(z), rtol=0, atol=1e-12 * np.abs(got).max())


@pytest.mark.parametrize("biot", [0.01, 1.0, 30.0])
def test_single_layer_rates_solve_beta_tan_beta_equals_biot(biot: float) -> None:
    # one layer, insulated bottom, h on top: β tan β = Bi with β = √(μ/α) d, Bi = h d / k
    d, k, alpha = 1e-3, 0.2, 1e-7
    batch = StackBatch(
        np.array([[d]]), np.array([[k]]), np.array([[alpha]]), np.zeros(1), np.array([biot * k / d])
    )
    beta = np.sqrt(batched_rates(batch, 5)[0] / alpha) * d
    np.testing.assert_allclose(beta * np.tan(beta), biot, rtol=1e-10)
    assert np.all(np.diff(beta) > 0) and beta[0] < np.pi / 2


def test_csv_and_json_forms(tmp_path: Any) -> None:
    result = plant.design_sweep("paper-calibrated-pulsed", {"power": [0.0, 0.2]})
    path = tmp_path / "sweep.csv"
    result.to_csv(path)
    lines = path.read_text(encoding="utf-8").splitlines()
    assert lines[0] == "power,steady_T_heater_C,steady_radius_mm,response_time_s"
    assert lines[1].endswith(",inf,nan")
    assert result.to_dict()["response_time_s"][0] is None


def test_cli_sweep_json_round_trip(capsys: pytest.CaptureFixture[str], tmp_path: Any) -> None:
    csv_path = tmp_path / "out.csv"
    code = main(
        [
            "sweep",
            "paper-calibrated-pulsed",
            "--grid",
            "power=0:0.3:3",
            "--grid",
            "layers.1.thickness=2e-4:6e-4:2",
            "--json",
            "--csv",
            str(csv_path),
        ]
    )
    assert code == 0
    report = json.loads(capsys.readouterr().out)
    direct = plant.design_sweep(
        "paper-calibrated-pulsed",
        {"power": np.linspace(0, 0.3, 3), "layers.1.thickness": np.linspace(2e-4, 6e-4, 2)},
    )
    assert report == plant.jsonable(direct.columns)
    assert report["response_time_s"][0] is None and report["steady_radius_mm"][0] is None
    assert csv_path.read_text(encoding="utf-8") == direct.csv_text()


@pytest.mark.parametrize(
    "spec", ["layers.9.thickness=1e-4:2e-4:2", "power=0:1", "power=0:0.3:x", "power"]
)
def test_cli_sweep_bad_grid_exits_2(spec: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sweep", "paper-calibrated-pulsed", "--grid", spec, "--json"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("lcegait: error: ")


@pytest.mark.dask
@pytest.mark.slow
def test_cli_sweep_on_workers_equals_serial(capsys: pytest.CaptureFixture[str]) -> None:
    args = ["sweep", "paper-calibrated-pulsed", "--grid", "power=0.1:0.3:3", "--json"]
    assert main(args) == 0
    serial = json.loads(capsys.readouterr().out)
    assert main([*args, "--workers", "2"]) == 0
    assert json.loads(capsys.readouterr().out) == serial


def test_cli_sweep_workers_and_scheduler_exclude_each_other() -> None:
    with pytest.raises(SystemExit):
        main(["sweep", "gait-default", "--grid", "power=0.1:0.2:2", "--workers", "2",
              "--scheduler", "tcp://x:1"])  # fmt: skip
