"""One owner per fact: the plant's output layout and the resolved control goal."""

from __future__ import annotations

import math

import numpy as np
import pytest

import plant
from controllers import GaitSpec, ModalModel
from plant import OutputLayout, Plant, load_scene, steady_profile


def test_layout_groups_match_the_output_heights() -> None:
    p = Plant.build("paper-calibrated-pulsed", n_modes=6, quadrature_points=4)
    lay = p.layout
    assert lay.size == p.z_outputs.size == p.output_matrix.shape[0]
    groups = lay.split(p.z_outputs)
    assert groups.heater == pytest.approx(p.scene.heater_z, abs=0)
    np.testing.assert_array_equal(groups.nodes, p.curvature.z)
    # the profile points span the whole stack, bottom and top faces included
    assert groups.profile.min() == 0.0
    assert groups.profile.max() == pytest.approx(p.scene.boundaries[-1])
    heater, nodes = lay.split_dense(p.z_outputs[lay.dense])
    assert heater == groups.heater
    np.testing.assert_array_equal(nodes, groups.nodes)


def test_layout_rejects_a_wrong_row_count() -> None:
    with pytest.raises(ValueError, match="7 output rows"):
        OutputLayout(n_profile=3, n_nodes=3).split(np.zeros((2, 6)))


def test_feedthrough_per_watt_is_the_dropped_modes_steady_response() -> None:
    """Independent of the plant's own formula: the exact steady profile minus the kept DC."""
    scene = load_scene("paper-calibrated-pulsed")
    p = Plant.build(scene, n_modes=3)
    exact = steady_profile(p.basis.stack, scene.heater.interface, p.z_outputs) / scene.heater.area
    gains = p.basis.shapes([scene.heater_z])[0] / scene.heater.area
    kept = p.output_matrix @ (gains / p.basis.rates)
    np.testing.assert_allclose(p.feedthrough_per_watt, exact - kept, rtol=1e-12, atol=1e-18)
    model = ModalModel(p)
    x_ss = model.steady_state(0.3)
    np.testing.assert_allclose(
        model.temperatures(x_ss, 0.3)[0],
        exact * 0.3 + scene.environment.ambient,
        rtol=1e-12,
    )


def test_gait_spec_defaults_and_overrides() -> None:
    spec = GaitSpec.from_scene("gait-default")
    assert spec.band_mm == (4.2, 27.4)
    assert (spec.period, spec.power_max, spec.pwm_period) == (25.0, 0.4, 0.5)
    assert spec.slot == 0.5
    bare = GaitSpec.from_scene("paper-calibrated-pulsed")  # no [control] table
    assert bare.band_mm is None
    assert bare.period == 25.0  # the schedule's period
    assert bare.power_max == pytest.approx(0.237)
    assert math.isinf(bare.temperature_limit) and not bare.has_temperature_limit
    with pytest.raises(ValueError, match=r"control\.band_mm"):
        bare.require_band()
    cont = GaitSpec.from_scene("gait-default", pwm_period=0.0)
    assert cont.pwm_period == 0.0 and cont.slot == 0.5
    assert cont.heater().segments(0.5, cont.slot) == [(0.5, 0.2)]  # 0 = continuous power


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("power_max", 0.0, "power_max must be > 0 W"),
        ("band_mm", (5.0, 4.0), "band_mm needs 0 < low < high"),
        ("pwm_period", -1.0, "pwm_period must be >= 0 s"),
        ("bogus", 1.0, "unknown GaitSpec field"),
    ],
)
def test_gait_spec_names_the_bad_field(field: str, value: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        GaitSpec.from_scene("gait-default", **{field: value})


def test_jsonable_writes_non_finite_as_null() -> None:
    out = plant.jsonable({"a": np.float64(np.inf), 1: [np.nan, np.int64(3)], "b": np.ones(2)})
    assert out == {"a": None, "1": [None, 3], "b": [1.0, 1.0]}
    assert plant.finite_or_none(None) is None and plant.finite_or_none(2) == 2.0


def test_gait_spec_resolve_applies_overrides_to_a_given_spec() -> None:
    base = GaitSpec.from_scene("gait-default")
    assert GaitSpec.resolve("gait-default") == base
    assert GaitSpec.resolve("paper-calibrated-pulsed", base) is base  # a given spec wins
    moved = GaitSpec.resolve("gait-default", base, band_mm=[5, 20], period=None)
    assert moved.band_mm == (5.0, 20.0) and moved.period == base.period
    with pytest.raises(ValueError, match="power_max must be > 0 W"):
        base.replace(power_max=-1.0)
    with pytest.raises(ValueError, match="unknown GaitSpec field"):
        base.replace(slot=1.0)
