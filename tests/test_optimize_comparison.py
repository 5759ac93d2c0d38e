"""The comparison experiment of :mod:`experiments.optimize` (reduced: nominal case, 2 cycles)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from experiments.gait_regulation import METRIC_KEYS
from experiments.optimize import run_comparison

BAND = (4.2, 27.4)
CONTROLLERS = {"feedforward", "pi", "cycle", "optimal", "mpc"}


@pytest.mark.slow
def test_run_comparison_structure_and_energy(tmp_path: Path, capsys) -> None:
    table = run_comparison(out=tmp_path, cycles=2, cases=["nominal"])
    assert set(table) == {"nominal"}
    rows = table["nominal"]
    assert set(rows) == CONTROLLERS
    for name, metrics in rows.items():
        assert set(metrics) == set(METRIC_KEYS), name
        assert all(v is not None and math.isfinite(v) for v in metrics.values()), name
        assert metrics["period_s"] == pytest.approx(25.0)
    assert (tmp_path / "duty.png").is_file() and (tmp_path / "radius_nominal.png").is_file()
    assert "optimal periodic gait: success=True" in capsys.readouterr().out

    # the optimal gait (open loop and under the MPC) keeps the same band at about the same speed
    # as the paper's pulsed schedule (feedforward) for clearly less heater energy per mm
    paper = rows["feedforward"]
    for name in ("optimal", "mpc"):
        m = rows[name]
        assert m["band_violation_mm"] <= 0.02 * BAND[1], name
        assert m["min_radius_mm"] <= BAND[0] * 1.05 and m["max_radius_mm"] >= BAND[1] * 0.95
        assert m["speed_mm_s"] == pytest.approx(paper["speed_mm_s"], rel=0.03), name
        assert m["energy_per_mm_J"] < 0.85 * paper["energy_per_mm_J"], name
