"""The seed paper's trend claims (Figs. 3–4), checked on the calibrated preset."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import plant
from experiments.paper import ANCHORS, anchor_values, response_time_sweep, run, with_layer

FID = {"n_modes": 40, "quadrature_points": 16}


@pytest.fixture(scope="module")
def base() -> plant.Scene:
    return plant.load_scene("paper-calibrated-pulsed").with_schedule(plant.Schedule("constant"))


def radius_at(scene: plant.Scene, times: list[float]) -> np.ndarray:
    return plant.simulate(scene, times=times, **FID).radius_mm


def test_calibrated_anchors_within_one_percent() -> None:
    values = anchor_values(plant.load_scene("paper-calibrated-pulsed"))
    for key, paper in ANCHORS.items():
        if "T_heater" in key:
            # fixed by the printed data: 87.41 °C vs the paper's 86.8 °C (docs/paper.md)
            assert abs(values[key] - paper) <= 0.7
        else:
            assert values[key] == pytest.approx(paper, rel=0.01), key


def test_thicker_lce_gives_larger_radius_during_the_transient(base) -> None:
    thick = [0.5e-3, 0.75e-3, 1.0e-3, 1.25e-3, 1.5e-3]
    radii = np.array([radius_at(with_layer(base, 1, thickness=d), [10.0, 30.0]) for d in thick])
    assert np.all(np.diff(radii, axis=0) > 0)


def test_thickness_trend_reverses_near_steady_state(base) -> None:
    # the steady bimorph curvature peaks at an intermediate thickness ratio, so near steady
    # state 0.75 mm of LCE bends *more* than 0.5 mm: the paper's claim is a transient one
    r = [radius_at(with_layer(base, 1, thickness=d), [60.0])[0] for d in (0.5e-3, 0.75e-3)]
    assert r[1] < r[0]


def test_larger_modulus_ratio_gives_larger_radius(base) -> None:
    e_lce = base.layers[1].modulus
    ratios = [1e3, 2e3, 5e3, 1e4, 2e4]
    radii = np.array(
        [radius_at(with_layer(base, 0, modulus=r * e_lce), [10.0, 30.0, 60.0]) for r in ratios]
    )
    assert np.all(np.diff(radii, axis=0) > 0)


def test_response_time_grows_with_lce_and_pi_thickness(base) -> None:
    lce = response_time_sweep(
        base, np.linspace(0.3e-3, 1.5e-3, 7), lambda s, v: with_layer(s, 1, thickness=v), "lce"
    )
    pi = response_time_sweep(
        base, np.linspace(0.02e-3, 0.2e-3, 7), lambda s, v: with_layer(s, 0, thickness=v), "pi"
    )
    assert np.all(np.diff(np.asarray(lce, dtype=float)) > 0)
    assert np.all(np.diff(np.asarray(pi, dtype=float)) > 0)


def test_response_time_versus_power_depends_on_the_knees(base) -> None:
    powers = np.linspace(0.1, 0.6, 26)
    tr = np.asarray(
        response_time_sweep(
            base, powers, lambda s, v: replace(s, heater=replace(s.heater, power=v)), "power"
        ),
        dtype=float,
    )
    high = powers >= 0.16
    assert np.all(np.diff(tr[high]) < 0), "falls steadily once the steady state is past the knees"
    low = np.diff(tr[~high])
    assert np.any(low > 0) and np.any(low < 0), "not monotone while the knees are crossed"


def test_reproduce_all_writes_every_figure(tmp_path) -> None:
    results = run("all", tmp_path)
    assert set(results) == {"fig2", "fig3", "fig4"}
    for name in results:
        assert (tmp_path / f"{name}.png").stat().st_size > 10_000
        lines = (tmp_path / f"{name}.csv").read_text().splitlines()
        assert len(lines) > 5
    with pytest.raises(ValueError, match="unknown figure"):
        run("fig9", tmp_path)
