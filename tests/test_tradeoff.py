"""Tests of the trade-off study (experiments/tradeoff.py) on a short scene."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import plant
from experiments import tradeoff
from plant.scene import Scene


@pytest.fixture(scope="module")
def short_scene() -> Scene:
    """The printed pulsed scene cut to 1.5 periods at 0.1 s output spacing."""
    data: dict[str, Any] = plant.scene_to_dict(plant.load_scene("paper-printed-pulsed"))
    data["name"] = "short-pulsed"
    data["simulation"]["duration"] = 37.5
    data["simulation"]["dt"] = 0.1
    return plant.load_scene(data)


@pytest.fixture(scope="module")
def study(short_scene: Scene) -> tuple[list[tradeoff.TradeoffRow], tradeoff.Truth]:
    return tradeoff.tradeoff_study(
        short_scene,
        mode_counts=(1, 2, 4, 16, 64),
        quadrature_counts=(1, 2, 4),
        reference_factors=(0.5, 1.0),
        repeats=5,
    )


def test_rows_have_expected_fields(study: tuple[list[tradeoff.TradeoffRow], Any]) -> None:
    rows, _ = study
    sweeps = [r.sweep for r in rows]
    assert sweeps[0] == "auto"
    assert sweeps.count("modes") == 2 * 5
    assert sweeps.count("quadrature") == 3
    assert sweeps.count("reference") == 2
    for r in rows:
        d = r.as_dict()
        for key in (
            "label",
            "method",
            "time_s",
            "err_T_heater_K",
            "err_radius_rel",
            "score",
            "meets_tolerance",
            "n_modes",
            "static_correction",
            "quadrature_points",
            "cells",
        ):
            assert key in d
        assert r.time_s > 0 and math.isfinite(r.time_s)
        assert r.err_T_heater_K >= 0 and r.err_radius_rel >= 0
        if r.method == "modal":
            assert r.n_modes is not None and r.quadrature_points is not None
            assert r.cells is None
        else:
            assert r.cells is not None and r.n_modes is None
    json.dumps([r.as_dict() for r in rows])  # plain JSON


def test_truth_is_consistent(study: tuple[Any, tradeoff.Truth], short_scene: Scene) -> None:
    _, truth = study
    tol = short_scene.simulation.tolerance
    # the truth and the independent 400-mode modal run agree far below the tolerance
    assert truth.crosscheck_T_heater_K < 1e-3 * tol.temperature
    assert truth.crosscheck_radius_rel < 1e-2 * tol.radius
    assert truth.t.size == short_scene.simulation.times.size


def test_automatic_choice_meets_tolerance_and_is_not_oversized(
    study: tuple[list[tradeoff.TradeoffRow], Any],
) -> None:
    rows, _ = study
    auto = rows[0]
    assert auto.meets_tolerance, auto
    # "not much bigger than the smallest model that meets the tolerance", judged on the model's
    # size, not on wall time (timings belong in benchmarks, not unit tests): no more than
    # twice the modes, nor twice the Gauss points, of the smallest passing forced run
    passing_modes = [
        int(r.n_modes or 0)
        for r in rows
        if r.sweep == "modes" and r.static_correction and r.meets_tolerance
    ]
    passing_points = [
        int(r.quadrature_points or 0)
        for r in rows
        if r.sweep == "quadrature" and r.meets_tolerance
    ]
    assert passing_modes and passing_points
    assert int(auto.n_modes or 0) <= 2 * min(passing_modes)
    assert int(auto.quadrature_points or 0) <= 2 * min(passing_points)


def test_knobs_behave_as_documented(study: tuple[list[tradeoff.TradeoffRow], Any]) -> None:
    rows, _ = study
    corr = {int(r.n_modes or 0): r for r in rows if r.sweep == "modes" and r.static_correction}
    plain = {int(r.n_modes or 0): r for r in rows if r.sweep == "modes" and not r.static_correction}
    # without the static correction the error falls slowly with N; with it, one mode suffices
    errs = [plain[n].err_T_heater_K for n in sorted(plain)]
    assert all(b < a for a, b in itertools.pairwise(errs))
    for n in corr:
        assert corr[n].err_T_heater_K < plain[n].err_T_heater_K
    ref = [r for r in rows if r.sweep == "reference"]
    assert ref[1].err_T_heater_K < ref[0].err_T_heater_K  # finer mesh, smaller error


def test_pareto_front_is_non_dominated() -> None:
    def row(t: float, e: float) -> tradeoff.TradeoffRow:
        return tradeoff.TradeoffRow(f"{t},{e}", "modes", "modal", 1, True, 1, None, t, e, e, e)

    rows = [row(1.0, 1.0), row(2.0, 0.5), row(3.0, 0.7), row(0.5, 2.0), row(4.0, 0.1)]
    front = tradeoff.pareto_front(rows)
    assert [(r.time_s, r.score) for r in front] == [(0.5, 2.0), (1.0, 1.0), (2.0, 0.5), (4.0, 0.1)]
    assert tradeoff.runtime_ratio_to_front(rows, rows[2]) == pytest.approx(1.5)
    assert tradeoff.runtime_ratio_to_front(rows, rows[1]) == 1.0


def test_table_and_plot(
    study: tuple[list[tradeoff.TradeoffRow], tradeoff.Truth],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    rows, truth = study
    tradeoff.print_table(rows, truth)
    text = capsys.readouterr().out
    assert "automatic choice" in text and "truth" in text
    out = tradeoff.plot_tradeoff(rows, tmp_path / "t.png", tolerance=(0.01, 1e-3), title="x")
    assert out.is_file() and out.stat().st_size > 1000


def test_main_writes_outputs(tmp_path: Path, short_scene: Scene) -> None:
    data = plant.scene_to_dict(short_scene)
    data["simulation"]["duration"] = 12.5
    path = tmp_path / "tiny.toml"
    plant.dump_scene_toml(data, path)
    code = tradeoff.main(
        [str(path), "--out", str(tmp_path / "out"), "--dt", "0.25", "--repeats", "1"]
    )
    assert code == 0
    payload = json.loads((tmp_path / "out" / "tradeoff.json").read_text())
    assert payload["dt"] == 0.25
    assert payload["rows"][0]["sweep"] == "auto"
    assert (tmp_path / "out" / "tradeoff.png").is_file()
    assert np.isfinite(payload["truth"]["crosscheck_T_heater_K"])


def test_main_bad_scene_exits_2(tmp_path: Path) -> None:
    assert tradeoff.main(["no-such-scene", "--out", str(tmp_path)]) == 2
