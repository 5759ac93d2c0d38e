"""The two evaluation paths of plant.response.modal_response agree (direct and tiles)."""

from __future__ import annotations

import numpy as np
import pytest

import plant
from plant import response


@pytest.mark.parametrize("samples", [76, 1501])
def test_short_grids_direct_equal_the_tiles(monkeypatch: pytest.MonkeyPatch, samples: int) -> None:
    sc = plant.load_scene("paper-calibrated-pulsed")
    p = plant.Plant.build(sc, n_modes=6, quadrature_points=6)
    t = np.linspace(0.0, 75.0, samples)  # the pulsed switches at 20, 25, ... s hit samples at 76
    starts, levels = plant.schedule_segments(sc.heater.schedule, 75.0)
    direct = p.respond(starts, levels, t)
    monkeypatch.setattr(response, "_DIRECT_MAX_SAMPLES", 2)  # force the uniform-grid tiles
    tiles = p.respond(starts, levels, t)
    for name in ("T_heater", "T_max", "curvature"):
        np.testing.assert_allclose(direct[name], tiles[name], rtol=1e-12, atol=1e-10, err_msg=name)
