"""The camera-run gait designs and holds on strips other than the bundled ones.

Found by a user-domain audit: the nominal plan's Newton (eight undamped steps from a fixed
guess) failed on a stiffer thin PI layer (residual rough at 5e-4), on a strip heated at its
bottom face (the first orbit cooled flat: an infinite radius) and on a band-only scene whose
heater needs full power (a singular Jacobian). The reference is the contract itself: the
band ±2 % on the strip the gait was designed for, and the temperature limit.
"""

from __future__ import annotations

from typing import Any

import pytest

import plant
from controllers import design_controller, simulate_closed_loop


def _gait_default() -> dict[str, Any]:
    return plant.scene_to_dict(plant.load_scene("gait-default"))


def _stiff_thin_pi() -> plant.Scene:
    return plant.override(
        plant.load_scene("gait-default"),
        {"layers.0.thickness": 2.544e-5, "layers.0.modulus": 2.382e9},
    )


def _heated_at_the_bottom() -> plant.Scene:
    data = _gait_default()
    data["name"] = "bottom-heater"
    data["layers"][0].update(thickness=3.3656659682895696e-5, modulus=4.509883234303964e9)
    data["layers"][1]["thickness"] = 3.310541536882143e-4
    data["heater"]["interface"] = 0
    data["environment"]["h_top"] = 18.67776137128814
    return plant.load_scene(data)


def _band_only() -> plant.Scene:
    # no period, power or limit in [control]: the heater's 0.237 W rating is the capability
    data = _gait_default()
    data["name"] = "band-only"
    data["control"] = {"band_mm": [4.2, 27.4]}
    data.pop("uncertainty", None)  # its power_max factor needs a [control] power_max
    return plant.load_scene(data)


@pytest.mark.parametrize("build", [_stiff_thin_pi, _heated_at_the_bottom, _band_only])
def test_the_camera_run_gait_holds_on_other_strips(build: Any) -> None:
    scene = build()
    lo, hi = scene.control.band_mm
    gait = design_controller(scene, "curvature")
    summary = simulate_closed_loop(scene, gait, cycles=10, startup_cycles=3).summary
    assert lo * 0.98 <= summary["min_radius_mm"] <= lo * 1.05
    assert hi * 0.95 <= summary["max_radius_mm"] <= hi * 1.02
    limit = scene.control.temperature_limit
    assert summary["peak_T_C"] < (limit if limit is not None else 150.0)
