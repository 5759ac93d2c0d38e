"""docs/python-control.md runs: every ```python block, in order, in one namespace (issue 13).

The assertions check what the page prints against independent computations (the plant's own
steady gain, the poles of the loop, the radius trace of each run) and the loose ranges measured
when the page was written (docs/python-control.md quotes the exact numbers).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

PAGE = Path(__file__).resolve().parents[1] / "docs" / "python-control.md"
BLOCK = re.compile(r"^```python\n(.*?)^```$", re.S | re.M)


@pytest.fixture(scope="module")
def page() -> tuple[dict[str, Any], str]:
    import contextlib
    import io

    namespace: dict[str, Any] = {"__name__": "python_control_page"}
    blocks = BLOCK.findall(PAGE.read_text(encoding="utf-8"))
    assert len(blocks) >= 6
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        for i, block in enumerate(blocks):
            exec(compile(block, f"{PAGE.name}[block {i}]", "exec"), namespace)
    return namespace, out.getvalue()


def test_export_is_strictly_proper_with_the_plant_gain(page) -> None:
    ns, out = page
    G, nominal = ns["G"], ns["nominal"]
    assert np.all(G.D == 0) and G.nstates == nominal.n_modes + 1
    # DC gain [K/W] = steady heater rise per watt from the plant's own steady state
    model = ns["model"]
    steady = float(model.outputs(model.steady_state(1.0), 1.0).T_heater[0]) - model.ambient
    assert float(G.dcgain()) == pytest.approx(steady, rel=1e-9)
    assert f"DC gain {steady:.1f} K/W, D = 0" in out


def test_loop_margins_and_closed_loop(page) -> None:
    ns, out = page
    assert ns["kp"] > 0 and ns["ki"] > 0
    assert abs(ns["wgc"] / ns["wc"] - 1) < 0.02  # the crossover the loop was shaped for
    assert 60.0 < ns["pm"] < 95.0
    # the page's grid and the package's refined search agree; both well above 6 dB
    assert ns["gm_db"] == pytest.approx(ns["gm_refined_db"], abs=0.2)
    assert 15.0 < ns["gm_db"] < 30.0
    # stable: every pole of the interconnected loop inside the unit circle
    poles = ns["loop"].poles()
    assert ns["loop"].nstates == ns["Gd"].nstates + 1
    assert np.max(np.abs(poles)) < 0.99
    assert f"largest |pole| {np.max(np.abs(poles)):.4f}" in out
    # integral action: the 1 K step settles at 1 K
    assert ns["T_step"][-1] == pytest.approx(1.0, abs=1e-3)
    assert ns["P_step"][0] == pytest.approx(ns["kp"] + ns["ki"] * ns["Ts"], rel=1e-9)


def _radius_range(run) -> tuple[float, float]:
    steady = run.cycles[3:]
    r = run.radius_mm[run.t >= steady[0].start - 1e-9]
    return float(r.min()), float(r.max())


def test_own_controller_runs_through_the_harness(page) -> None:
    ns, out = page
    band = ns["spec"].band_mm
    nominal_run, still_run = ns["nominal_run"], ns["still_run"]
    for run in (nominal_run, still_run):
        assert run.summary["controller"] == "heat-hold-cool"
        assert run.summary["cycles_evaluated"] == 4
        assert run.summary["period_s"] == pytest.approx(25.0)
        lo, hi = _radius_range(run)
        assert np.isfinite(hi)
        assert (lo, hi) == pytest.approx(
            (run.summary["min_radius_mm"], run.summary["max_radius_mm"])
        )
        assert run.summary["peak_T_C"] < ns["spec"].temperature_limit
    # nominal: inside the band ±2 % and reaching both edges within 5 % (measured 4.303-26.87 mm)
    lo, hi = _radius_range(nominal_run)
    assert band[0] * 0.98 <= lo <= band[0] * 1.05 and band[1] * 0.95 <= hi <= band[1] * 1.02
    # still air: the hot edge holds (4.228 mm), the cold one falls short (13.48 mm)
    lo, hi = _radius_range(still_run)
    assert band[0] * 0.98 <= lo <= band[0] * 1.05 and 8.0 < hi < band[1] * 0.95
    verdicts = re.findall(r"holds: (True|False)", out)
    assert verdicts == ["True", "False"]
