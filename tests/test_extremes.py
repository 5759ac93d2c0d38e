"""Extreme-parameter suite: hypothesis properties over the documented validity domain.

Validity domain (docs/extremes.md): 2…6 layers, thickness 1 µm…10 mm, diffusivity 1e-9…1e-3 m²/s,
conductivity 1e-3…500 W/(m K), h ∈ {0} ∪ [1e-3, 1e5] W/(m² K) on each face (not both 0), output
times 1e-9…1e6 s, heater power 0…10 W (area 1.598e-4 m²), heater at any interface.

Every property uses a bounded, derandomised example count so the file runs in well under a minute
on two cores.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import plant
from plant.modes import SingularPlantError, ThermalStack, modal_rates, steady_profile
from plant.reference import reference_mesh
from plant.scene import SceneError

AREA = 1.598e-4  # m²
SHRINK = {"temperature": [25.0, 40.0, 100.0], "strain": [0.0, 0.0, 0.24]}
#: Log-spaced output grid over the whole time domain, with t = 0 first [s].
TIMES = np.concatenate([[0.0], np.geomspace(1e-9, 1e6, 61)])
ULPS = 8.0 * np.finfo(float).eps

FAST = settings(
    max_examples=100, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)
SLOW = settings(
    max_examples=30, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)


def _log_uniform(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(math.log10(lo), math.log10(hi)).map(lambda x: float(10.0**x))


thickness = _log_uniform(1e-6, 1e-2)
diffusivity = _log_uniform(1e-9, 1e-3)
conductivity = _log_uniform(1e-3, 500.0)
h_value = st.one_of(st.just(0.0), _log_uniform(1e-3, 1e5), st.just(1e5))
power = st.one_of(st.just(10.0), st.floats(0.0, 10.0))


@st.composite
def faces(draw: st.DrawFn) -> tuple[float, float]:
    """(h_bottom, h_top), not both zero [W/(m² K)]."""
    hb, ht = draw(h_value), draw(h_value)
    if hb == 0.0 and ht == 0.0:
        ht = draw(_log_uniform(1e-3, 1e5))
    return hb, ht


@st.composite
def layer_lists(draw: st.DrawFn, min_layers: int = 2, max_layers: int = 6) -> list[dict[str, Any]]:
    """Scene layer tables; one random layer carries the shrink curve."""
    n = draw(st.integers(min_layers, max_layers))
    active = draw(st.integers(0, n - 1))
    layers = []
    for i in range(n):
        layer: dict[str, Any] = {
            "name": f"L{i}",
            "thickness": draw(thickness),
            "conductivity": draw(conductivity),
            "diffusivity": draw(diffusivity),
            "modulus": draw(_log_uniform(1e5, 1e11)),
        }
        if i == active:
            layer["shrink_strain"] = copy.deepcopy(SHRINK)
        layers.append(layer)
    return layers


@st.composite
def stacks(draw: st.DrawFn) -> ThermalStack:
    layers = draw(layer_lists())
    hb, ht = draw(faces())
    return ThermalStack(
        np.array([x["thickness"] for x in layers]),
        np.array([x["conductivity"] for x in layers]),
        np.array([x["diffusivity"] for x in layers]),
        hb,
        ht,
    )


def scene_dict(
    layers: list[dict[str, Any]],
    *,
    interface: int,
    h: tuple[float, float],
    power_w: float,
    schedule: dict[str, Any] | None = None,
    duration: float = 1e6,
    dt: float = 1e5,
    tolerance: float = 0.01,
) -> dict[str, Any]:
    return {
        "name": "extreme",
        "layers": layers,
        "heater": {
            "interface": interface,
            "power": power_w,
            "area": AREA,
            "schedule": schedule or {"kind": "constant"},
        },
        "environment": {"ambient": 25.0, "h_bottom": h[0], "h_top": h[1]},
        "simulation": {
            "duration": duration,
            "dt": dt,
            "tolerance": {"temperature": tolerance, "radius": 1e-3},
        },
    }


@st.composite
def scenes(draw: st.DrawFn, max_layers: int = 6) -> dict[str, Any]:
    layers = draw(layer_lists(max_layers=max_layers))
    return scene_dict(
        layers,
        interface=draw(st.integers(0, len(layers))),
        h=draw(faces()),
        power_w=draw(power),
    )


# ---------------------------------------------------------------------------------------------
# (a) decay rates
# ---------------------------------------------------------------------------------------------


@FAST
@given(stacks())
def test_rates_finite_increasing_positive(stack: ThermalStack) -> None:
    rates = modal_rates(stack, 64)
    assert np.all(np.isfinite(rates))
    assert np.all(np.diff(rates) > 0)
    assert rates[0] > 0  # at least one face has h > 0


# ---------------------------------------------------------------------------------------------
# (b) energy balance at steady state
# ---------------------------------------------------------------------------------------------


@FAST
@given(stacks(), st.data())
def test_steady_energy_balance(stack: ThermalStack, data: st.DataObject) -> None:
    interface = data.draw(st.integers(0, stack.n_layers))
    top = float(stack.boundaries[-1])
    theta = steady_profile(stack, interface, [0.0, top])  # per unit flux [K m²/W]
    loss = stack.h_bottom * theta[0] + stack.h_top * theta[1]
    # θ at a face is a difference of O(R) terms: conditioning ~ h · R_total
    resistance = float(np.sum(stack.thickness / stack.conductivity))
    cond = 1.0 + max(stack.h_bottom, stack.h_top) * resistance
    assert loss == pytest.approx(1.0, rel=64 * np.finfo(float).eps * cond)
    assert np.all(theta >= 0)


@SLOW
@given(scenes(max_layers=4))
def test_modal_series_reaches_steady_state(data: dict[str, Any]) -> None:
    scene = plant.load_scene(data)
    model = plant.Plant.build(scene, n_modes=64, static_correction=True, quadrature_points=2)
    late = 60.0 / float(model.basis.rates[0])  # e^-60 of the slowest mode left
    out = model.respond([0.0], [1.0], [late])
    steady = model.steady()
    rise = steady["T_heater"] - 25.0
    assert out["T_heater"][0] - 25.0 == pytest.approx(rise, rel=1e-9, abs=1e-12)
    # the heater power leaves through the faces (energy balance of the simulated state)
    stack = model.basis.stack
    theta = steady_profile(stack, scene.heater.interface, [0.0, float(stack.boundaries[-1])])
    q = scene.heater.flux
    cond = 1.0 + max(stack.h_bottom, stack.h_top) * float(
        np.sum(stack.thickness / stack.conductivity)
    )
    assert (stack.h_bottom * theta[0] + stack.h_top * theta[1]) * q == pytest.approx(
        q, rel=64 * np.finfo(float).eps * cond, abs=1e-300
    )


# ---------------------------------------------------------------------------------------------
# (c) linearity in power
# ---------------------------------------------------------------------------------------------


@FAST
@given(scenes(max_layers=4), st.floats(0.01, 10.0))
def test_linear_in_power(data: dict[str, Any], factor: float) -> None:
    data["heater"]["power"] = min(data["heater"]["power"], 10.0 / factor)
    scaled = copy.deepcopy(data)
    scaled["heater"]["power"] = data["heater"]["power"] * factor
    one = plant.Plant.build(plant.load_scene(data), n_modes=16)
    two = plant.Plant.build(plant.load_scene(scaled), n_modes=16)
    starts, levels = np.array([0.0, 1e-3, 5.0]), np.array([1.0, 0.3, 1.0])
    a = one.respond(starts, levels, TIMES)["T_heater"] - 25.0
    b = two.respond(starts, levels, TIMES)["T_heater"] - 25.0
    scale = max(float(np.max(np.abs(b))), 1e-300)
    # outputs are in °C: subtracting the 25 °C ambient costs a few ulps of 25 K
    assert np.max(np.abs(b - factor * a)) <= 1e-12 * scale + 8 * np.finfo(float).eps * 25.0


@FAST
@given(scenes())
def test_zero_power_is_ambient_exactly(data: dict[str, Any]) -> None:
    data["heater"]["power"] = 0.0
    result = plant.simulate(plant.load_scene(data), times=TIMES)
    assert np.all(result.T_heater == 25.0)
    assert np.all(result.T_max == 25.0)
    assert np.all(result.curvature == 0.0)
    assert np.all(np.isinf(result.radius_mm))


# ---------------------------------------------------------------------------------------------
# (d) monotone approach to steady state under constant power
# ---------------------------------------------------------------------------------------------


@FAST
@given(scenes())
def test_monotone_under_constant_power(data: dict[str, Any]) -> None:
    scene = plant.load_scene(data)
    result = plant.simulate(scene, times=TIMES)
    theta = result.T_heater - 25.0
    scale = max(float(np.max(np.abs(theta))), 1e-300)
    # for t > 0 every retained mode is a first-order lag with a nonnegative heater gain
    assert np.min(np.diff(theta[1:])) >= -ULPS * scale
    # at switch-on the static-correction feedthrough enters; it is >= 0 (see the tiny-Biot test)
    assert theta[1] - theta[0] >= -ULPS * scale
    steady = plant.Plant.build(scene, n_modes=1).steady()["T_heater"] - 25.0
    assert np.max(theta) <= steady * (1 + 1e-9) + 1e-300


def test_switch_on_never_cools_tiny_biot() -> None:
    # regression: the first rate used to lose relative accuracy at tiny Biot numbers (angles
    # next to π/2 cancelled), the static correction came out negative and T_heater dipped below
    # ambient at switch-on; the co-angle form of the oscillation function keeps it exact
    layers = [
        {
            "name": "a",
            "thickness": 1e-6,
            "conductivity": 500.0,
            "diffusivity": 1e-3,
            "modulus": 1e9,
            "shrink_strain": SHRINK,
        },
        {
            "name": "b",
            "thickness": 1e-6,
            "conductivity": 500.0,
            "diffusivity": 1e-3,
            "modulus": 1e9,
        },
    ]
    scene = plant.load_scene(scene_dict(layers, interface=1, h=(0.0, 1e-3), power_w=10.0))
    result = plant.simulate(scene, times=TIMES)
    theta = result.T_heater - 25.0
    tol = scene.simulation.tolerance.temperature
    assert result.info["estimated_error"]["T_heater_K"] <= tol
    assert np.min(theta) >= -tol  # was -0.0142 K at t = 1e-9 s (theta_ss = 6.3e7 K)


# ---------------------------------------------------------------------------------------------
# (e) finite outputs over the whole domain
# ---------------------------------------------------------------------------------------------


@FAST
@given(scenes(), st.sampled_from(["bottom0", "top0", "both1e5", "random"]))
def test_finite_outputs(data: dict[str, Any], corner: str) -> None:
    env = data["environment"]
    if corner == "bottom0":
        env["h_bottom"], env["h_top"] = 0.0, 1e5
    elif corner == "top0":
        env["h_bottom"], env["h_top"] = 1e5, 0.0
    elif corner == "both1e5":
        env["h_bottom"] = env["h_top"] = 1e5
    data["heater"]["schedule"] = {"kind": "pulsed", "period": 2e5, "on_time": 1e5}
    result = plant.simulate(plant.load_scene(data), times=TIMES)
    for name in ("T_heater", "T_max", "curvature"):
        values = getattr(result, name)
        assert np.all(np.isfinite(values)), name
    assert np.all(result.T_max >= result.T_heater - 1e-9 * np.abs(result.T_heater))
    radius = result.radius_mm
    assert np.all(np.isfinite(radius) | (result.curvature == 0.0))
    assert np.isfinite(result.info["estimated_error"]["T_heater_K"])


# ---------------------------------------------------------------------------------------------
# (f) agreement with the reference solver where affordable
# ---------------------------------------------------------------------------------------------


@settings(
    max_examples=10,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
@given(
    st.lists(
        st.tuples(_log_uniform(2e-5, 1e-3), _log_uniform(0.05, 50.0), _log_uniform(1e-8, 1e-4)),
        min_size=2,
        max_size=3,
    ),
    st.tuples(_log_uniform(1.0, 1e3), _log_uniform(1.0, 1e3)),
    st.floats(0.01, 1.0),
    st.data(),
)
def test_agrees_with_reference(
    layers: list[tuple[float, float, float]],
    h: tuple[float, float],
    power_w: float,
    data: st.DataObject,
) -> None:
    tables = [
        {"name": f"L{i}", "thickness": d, "conductivity": k, "diffusivity": a, "modulus": 1e9}
        for i, (d, k, a) in enumerate(layers)
    ]
    tables[-1]["shrink_strain"] = copy.deepcopy(SHRINK)
    interface = data.draw(st.integers(0, len(tables)))
    scene = plant.load_scene(
        scene_dict(
            tables,
            interface=interface,
            h=h,
            power_w=power_w,
            duration=4.0,
            dt=0.1,
            schedule={"kind": "pulsed", "period": 2.0, "on_time": 1.0},
        )
    )
    assume(reference_mesh(scene).nodes <= 400)
    modal = plant.simulate(scene)
    ref = plant.reference_simulate(scene)
    tol = scene.simulation.tolerance.temperature
    assert np.max(np.abs(modal.T_heater - ref.T_heater)) <= tol
    assert np.max(np.abs(modal.T_max - ref.T_max)) <= 2 * tol


# ---------------------------------------------------------------------------------------------
# (g) outside the domain
# ---------------------------------------------------------------------------------------------


def _paper() -> dict[str, Any]:
    data = plant.scene_to_dict(plant.load_scene("paper-printed-pulsed"))
    data["heater"]["schedule"] = {"kind": "constant"}
    return data


def test_both_faces_insulated_is_singular() -> None:
    data = _paper()
    data["environment"]["h_bottom"] = data["environment"]["h_top"] = 0.0
    with pytest.raises(SceneError, match="singular"):
        plant.load_scene(data)
    with pytest.raises(SingularPlantError, match="singular"):
        ThermalStack(np.array([1e-3]), np.array([1.0]), np.array([1e-6]), 0.0, 0.0)


@pytest.mark.parametrize(
    ("path", "value"),
    [
        (("layers", 0, "thickness"), math.nan),
        (("layers", 0, "thickness"), -1e-3),
        (("layers", 1, "thickness"), math.inf),
        (("layers", 1, "conductivity"), -0.4),
        (("layers", 0, "conductivity"), math.nan),
        (("layers", 1, "diffusivity"), 0.0),
        (("layers", 1, "diffusivity"), math.inf),
        (("environment", "h_top"), -12.0),
        (("environment", "h_bottom"), math.nan),
        (("heater", "power"), -0.1),
        (("heater", "power"), math.inf),
        (("simulation", "duration"), math.nan),
    ],
)
def test_bad_values_name_the_key(path: tuple[Any, ...], value: float) -> None:
    data = _paper()
    target: Any = data
    for part in path[:-1]:
        target = target[part]
    target[path[-1]] = value
    key = ".".join(f"[{p}]" if isinstance(p, int) else p for p in path).replace(".[", "[")
    with pytest.raises(SceneError, match=key.replace("[", r"\[").replace("]", r"\]")) as err:
        plant.load_scene(data)
    assert err.value.key == key


@pytest.mark.parametrize(
    ("path", "value"),
    [
        (("layers", 0, "thickness"), 1e-9),  # 1 nm: below the domain
        (("layers", 0, "thickness"), 1e-12),
        (("layers", 1, "thickness"), 1.0),  # 1 m: above the domain (tolerance not reached)
        (("layers", 1, "thickness"), 100.0),
        (("layers", 0, "diffusivity"), 1e-12),
        (("layers", 1, "diffusivity"), 1.0),
        (("layers", 0, "conductivity"), 1e-6),
        (("layers", 1, "conductivity"), 1e4),
        (("environment", "h_top"), 1e8),
        (("heater", "power"), 1e4),
    ],
)
def test_outside_domain_but_physical_stays_finite(path: tuple[Any, ...], value: float) -> None:
    """Measured behaviour outside the domain: finite results, never a silent NaN/inf.

    The fidelity info says when the tolerance was not reached within 256 modes.
    """
    data = _paper()
    target: Any = data
    for part in path[:-1]:
        target = target[part]
    target[path[-1]] = value
    result = plant.simulate(plant.load_scene(data), times=TIMES)
    for name in ("T_heater", "T_max", "curvature"):
        assert np.all(np.isfinite(getattr(result, name))), name
    est = result.info["estimated_error"]["T_heater_K"]
    assert np.isfinite(est)
    if est > 0.5 * 0.01:
        assert "not reached" in result.info["fidelity"]["n_modes"]


def test_times_outside_domain() -> None:
    scene = plant.load_scene(_paper())
    result = plant.simulate(scene, times=np.array([0.0, 1e-15, 1.0, 1e9, 1e12]))
    assert np.all(np.isfinite(result.T_heater))
    assert result.T_heater[-1] == pytest.approx(plant.Plant.build(scene).steady()["T_heater"])
    with pytest.raises(ValueError, match="finite"):
        plant.simulate(scene, times=np.array([0.0, math.inf]))
    with pytest.raises(ValueError, match=">= 0"):
        plant.simulate(scene, times=np.array([-1.0, 0.0]))
