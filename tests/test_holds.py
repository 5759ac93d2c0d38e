"""``holds`` in the experiments' metrics: the band-keeping verdict per controller (issue 13)."""

from __future__ import annotations

import json

import numpy as np
import pytest

import plant
from controllers import band_check
from experiments.cases import CASES, METRIC_KEYS, design_controllers, metrics, print_table, run_case
from experiments.gait_regulation import design_report

BAND = (4.2, 27.4)  # gait-default's [control] band_mm, restated
STARTUP = 3


@pytest.fixture(scope="module")
def scene() -> plant.Scene:
    return plant.load_scene("gait-default")


@pytest.fixture(scope="module")
def controllers(scene: plant.Scene) -> dict:
    return design_controllers(scene)


def _by_hand(result) -> bool:
    """The ±2 % / 5 % criterion recomputed from the radius trace, not from the summary."""
    steady = result.cycles[STARTUP:]
    after = result.t >= steady[0].start - 1e-9
    r = result.radius_mm[after]
    within = r.min() >= BAND[0] * 0.98 and r.max() <= BAND[1] * 1.02
    reaches = all(c.min_radius_mm <= BAND[0] * 1.05 for c in steady) and all(
        c.max_radius_mm >= BAND[1] * 0.95 for c in steady
    )
    return bool(within and reaches)


def test_holds_is_the_band_check_verdict(scene, controllers, capsys) -> None:
    verdicts = {}
    for case in ("nominal", "h x0.75"):
        overrides, sensor = CASES[case]
        rows = {}
        for name, ctl in controllers.items():
            res = run_case(scene, ctl, overrides, sensor, cycles=2, startup_cycles=STARTUP)
            row = metrics(res)
            assert list(row) == list(METRIC_KEYS)
            assert isinstance(row["holds"], bool)
            assert row["holds"] == bool(band_check(res.summary, BAND)), (case, name)
            assert row["holds"] == _by_hand(res), (case, name)
            verdicts[case, name] = row["holds"]
            rows[name] = row
        print_table(case, rows)
        out = capsys.readouterr().out.splitlines()
        assert out[2].split()[:2] == ["controller", "holds"]
        for line, name in zip(out[3:], rows, strict=True):
            assert line.split()[:2] == [name, "yes" if rows[name]["holds"] else "NO"]
    # both verdicts occur, so the comparison above can fail either way
    assert verdicts["nominal", "feedforward"] is True
    assert verdicts["h x0.75", "feedforward"] is False
    assert verdicts["h x0.75", "cycle"] is True


def test_design_json_carries_holds() -> None:
    report = design_report(cycles=2, include_mpc=False)
    data = json.loads(json.dumps(plant.jsonable(report), allow_nan=False))
    # gait-default has a curvature sensor: design reports the curvature loop too
    assert set(data["controllers"]) == {"feedforward", "pi", "cycle", "curvature"}
    for name, row in data["controllers"].items():
        assert isinstance(row["holds"], bool), name
        # the JSON verdict matches the criterion applied to the JSON's own radii (nominal strip)
        within = row["min_radius_mm"] >= BAND[0] * 0.98 and row["max_radius_mm"] <= BAND[1] * 1.02
        assert within or not row["holds"], name
    assert np.isfinite(data["controllers"]["feedforward"]["band_violation_mm"])
