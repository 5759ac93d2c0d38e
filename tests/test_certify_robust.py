"""controllers.design_robust: the aim moves inward by the certified excursions; never silent."""

from __future__ import annotations

import pytest

import plant
from controllers import design_robust
from controllers.certify_robust import what_if_sets

SET = {"ambient": [20.0, 30.0], "sensor.bias": [-0.5, 0.5]}


def test_what_if_sets_narrow_the_ranges() -> None:
    scene = plant.load_scene("gait-default")
    assert scene.uncertainty is not None
    sets = what_if_sets(scene.uncertainty)
    bounds = scene.uncertainty.bounds
    zero = sets["no bias or shrink shift"].bounds
    assert zero["sensor.bias"] == (0.0, 0.0) and zero["layers.1.shrink_shift"] == (0.0, 0.0)
    assert zero["ambient"] == bounds["ambient"]
    assert sets["half the noise"].bounds["sensor.noise"] == (0.0, 0.25)
    half = sets["half the ranges"].bounds
    assert half["ambient"] == (20.0, 30.0) and half["h_top"] == pytest.approx((10.5, 13.5))


@pytest.mark.slow
def test_aim_moves_inward_and_the_advice_says_why() -> None:
    robust = design_robust(
        "gait-default", "pi", SET, samples=2, cycles=5, iterations=1, what_if=False,
        physics_checks=0,
    )  # fmt: skip
    first_aim, first = robust.tried[0]
    assert first_aim == (4.2, 27.4) and first.target_band_mm == (4.2, 27.4)
    if len(robust.tried) > 1:
        (low, high), (aim_low, aim_high) = first.band_mm, robust.tried[1][0]
        # the aimed edges moved inward by exactly the certified excursions
        assert aim_low == pytest.approx(4.2 + max(0.0, 4.2 - low))
        assert aim_high == pytest.approx(27.4 - max(0.0, high - 27.4))
        assert robust.tried[1][1].target_band_mm == (4.2, 27.4)
    assert robust.advice.startswith("holds" if robust.holds else "does not hold")
    assert robust.certificate in [c for _, c in robust.tried]
    assert robust.to_dict()["holds"] is robust.holds
