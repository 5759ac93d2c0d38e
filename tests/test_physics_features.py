"""Face ambients, fixed-temperature faces, contact resistances and the initial state.

Each feature is checked in the modal plant against the independent reference solver, and the
reference solver (and the eigen-solution) against closed forms: a single layer with a held face
(eigenvalues and the series solution), the Bi → ∞ limit of β tan β = Bi, a slab relaxing from a
uniform temperature (the classical series), two ambients at steady state (linear through the
series resistances, a contact resistance among them) and the jump R·q at a contact resistance.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np
import pytest
from scipy.optimize import brentq

import plant
from plant.batched_modes import StackBatch, batched_rates, require_batchable
from plant.export import initial_condition, output_offsets, to_statespace
from plant.modes import ThermalStack, modal_basis, modal_rates, steady_profile
from plant.reference import reference_simulate

# ---------------------------------------------------------------------------------------------
# Scenes
# ---------------------------------------------------------------------------------------------

_BASE = plant.scene_to_dict(plant.load_scene("paper-printed-pulsed"))
_BASE["simulation"] = {
    "duration": 12.0,
    "dt": 0.05,
    "tolerance": {"temperature": 0.01, "radius": 5e-3},
}
_BASE["heater"]["schedule"] = {"kind": "pulsed", "period": 6.0, "on_time": 4.0}


def _variant(
    env: dict[str, Any] | None = None,
    layer0: dict[str, Any] | None = None,
    initial: dict[str, Any] | None = None,
    heater: dict[str, Any] | None = None,
) -> dict[str, Any]:
    data = copy.deepcopy(_BASE)
    data["environment"].update(env or {})
    data["layers"][0].update(layer0 or {})
    data["heater"].update(heater or {})
    if initial is not None:
        data["initial"] = initial
    return data


def _single_layer(
    h_bottom: Any, h_top: Any, power: float, interface: int, **extra: Any
) -> dict[str, Any]:
    """A 1 mm slab, k = 0.5 W/(m K), α = 1e-7 m²/s (d²/α = 10 s)."""
    data: dict[str, Any] = {
        "name": "slab",
        "layers": [
            {
                "name": "slab",
                "thickness": 1e-3,
                "conductivity": 0.5,
                "diffusivity": 1e-7,
                "modulus": 1e9,
            }
        ],
        "heater": {
            "interface": interface,
            "power": power,
            "area": 1e-4,
            "schedule": {"kind": "constant"},
        },
        "environment": {"ambient": 25.0, "h_bottom": h_bottom, "h_top": h_top},
        "simulation": {"duration": 5.0, "dt": 0.25, "tolerance": {"temperature": 1e-3}},
    }
    data.update(extra)
    return data


FEATURES = {
    "two_ambients": _variant(env={"ambient_bottom": 45.0}),
    "held_top_face": _variant(env={"h_top": "inf", "ambient_top": 30.0}),
    "contact": _variant(layer0={"contact_resistance": 2e-3}),
    "contact_heater_top": _variant(layer0={"contact_resistance": 2e-3}, heater={"interface": 2}),
    "initial_uniform": _variant(initial={"temperature": 40.0}),
    "initial_layers": _variant(initial={"layers": [60.0, 30.0]}),
    "initial_profile": _variant(initial={"z": [0.0, 0.55e-3], "temperature": [50.0, 30.0]}),
    "initial_orbit": _variant(initial={"orbit": True}),
    "all_at_once": _variant(
        env={"ambient_bottom": 35.0, "h_bottom": "inf"},
        layer0={"contact_resistance": 1e-3},
        initial={"temperature": 50.0},
    ),
}


# ---------------------------------------------------------------------------------------------
# Modal plant against the reference solver
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", list(FEATURES))
def test_feature_matches_reference(name: str) -> None:
    scene = plant.load_scene(FEATURES[name])
    tol = scene.simulation.tolerance
    # 32 Gauss points: the shrink curve's kinks inside a steep LCE gradient need them
    model = plant.Plant.build(scene, n_modes=8, quadrature_points=32).simulate()
    ref = reference_simulate(scene)
    # at t = 0 a per-layer initial state is discontinuous at the heater plane: the plant takes
    # the layer above, the reference's shared node the capacity-weighted mean
    first = 1 if name == "initial_layers" else 0
    assert np.max(np.abs(model.T_heater - ref.T_heater)[first:]) < tol.temperature
    assert np.max(np.abs(model.T_max - ref.T_max)) < tol.temperature
    curved = np.abs(ref.curvature) >= 1.0  # radius ≤ 1 m, where the radius tolerance applies
    rel = np.abs(model.curvature - ref.curvature)[curved] / np.abs(ref.curvature[curved])
    assert rel.size == 0 or rel.max() < tol.radius


def test_initial_state_is_exact_at_t0() -> None:
    """The plant starts at the scene's initial profile (the residual term makes t = 0 exact)."""
    scene = plant.load_scene(FEATURES["initial_profile"])
    p = plant.Plant.build(scene, n_modes=4)
    out = p.respond([0.0], [0.0], [0.0])
    z_h = scene.heater_z
    expected = float(np.interp(z_h, [0.0, 0.55e-3], [50.0, 30.0]))
    assert out["T_heater"][0] == pytest.approx(expected, abs=1e-9)
    assert out["T_max"][0] == pytest.approx(50.0, abs=1e-9)


def test_orbit_is_periodic() -> None:
    """Starting on the orbit, one period later the state is back (reference and plant)."""
    scene = plant.load_scene(FEATURES["initial_orbit"])
    times = np.array([0.0, 6.0, 12.0])
    ref = reference_simulate(scene, times=times)
    model = plant.Plant.build(scene, n_modes=8).simulate(times=times)
    for res in (ref, model):
        assert np.ptp(res.T_heater) < 1e-4
    assert abs(ref.T_heater[0] - model.T_heater[0]) < 0.1 * scene.simulation.tolerance.temperature


def test_response_time_ignores_initial_state() -> None:
    warm = plant.Plant.build(FEATURES["initial_uniform"])
    cold = plant.Plant.build(_variant())
    assert plant.response_time(warm) == plant.response_time(cold)


# ---------------------------------------------------------------------------------------------
# Closed forms
# ---------------------------------------------------------------------------------------------


def test_held_faces_eigenvalues() -> None:
    """Single layer, both faces held: β_n = nπ; one held and one insulated: (n − ½)π."""
    d, alpha = 1e-3, 1e-7
    n = np.arange(1, 11)
    both = ThermalStack([d], [0.5], [alpha], math.inf, math.inf)
    beta = np.sqrt(modal_rates(both, 10)) * d / math.sqrt(alpha)
    np.testing.assert_allclose(beta, n * np.pi, rtol=1e-13)
    one = ThermalStack([d], [0.5], [alpha], math.inf, 0.0)
    beta = np.sqrt(modal_rates(one, 10)) * d / math.sqrt(alpha)
    np.testing.assert_allclose(beta, (n - 0.5) * np.pi, rtol=1e-13)


@pytest.mark.parametrize("biot", [1.0, 1e3, 1e6, 1e9])
def test_biot_limit(biot: float) -> None:
    """Robin face with Biot number Bi (other face insulated): β tan β = Bi, → (n − ½)π."""
    d, k, alpha = 1e-3, 0.5, 1e-7
    stack = ThermalStack([d], [k], [alpha], biot * k / d, 0.0)
    beta = np.sqrt(modal_rates(stack, 6)) * d / math.sqrt(alpha)
    for i, b in enumerate(beta):
        lo, hi = i * np.pi + 1e-15, (i + 0.5) * np.pi - 1e-15
        root = brentq(lambda x: x * math.sin(x) - biot * math.cos(x), lo, hi, xtol=1e-15)
        assert b == pytest.approx(root, rel=1e-12)
    held = np.sqrt(modal_rates(ThermalStack([d], [k], [alpha], math.inf, 0.0), 6))
    np.testing.assert_allclose(beta, held * d / math.sqrt(alpha), rtol=2.0 / biot)


def test_held_face_series_solution() -> None:
    """Heater at the insulated top face, bottom held at ambient: θ(d, t) by its series."""
    scene = plant.load_scene(_single_layer("inf", 0.0, power=0.01, interface=1))
    d, k, alpha = 1e-3, 0.5, 1e-7
    q = 0.01 / 1e-4
    t = scene.simulation.times
    beta = (np.arange(1, 400) - 0.5) * np.pi
    # θ = q z/k − Σ 2 q d (−1)^{n+1} / (k β²) sin(β z/d) e^{−β² α t / d²}, at z = d
    decay = np.exp(-np.outer(t, beta**2) * alpha / d**2)
    series = q * d / k * (1.0 - (2.0 / beta**2) @ decay.T)
    ref = reference_simulate(scene)
    assert np.max(np.abs(ref.T_heater - 25.0 - series)) < 1e-3
    model = plant.Plant.build(scene, n_modes=12).simulate()
    assert np.max(np.abs(model.T_heater - 25.0 - series)) < 1e-3


def test_slab_relaxing_from_uniform_temperature() -> None:
    """Symmetric slab (Bi = h L / k, L = d/2) from 40 °C in 25 °C air: the classical series."""
    h = 2000.0
    data = _single_layer(h, h, power=0.0, interface=0, initial={"temperature": 40.0})
    data["simulation"] = {"duration": 4.0, "dt": 0.2, "tolerance": {"temperature": 1e-3}}
    scene = plant.load_scene(data)
    d, k, alpha = 1e-3, 0.5, 1e-7
    half = d / 2
    biot = h * half / k
    beta = np.array(
        [brentq(lambda x: x * math.tan(x) - biot, i * np.pi + 1e-12, (i + 0.5) * np.pi - 1e-12)
         for i in range(200)]
    )  # fmt: skip
    coeff = 4.0 * np.sin(beta) / (2.0 * beta + np.sin(2.0 * beta))
    t = scene.simulation.times
    decay = np.exp(-np.outer(t, beta**2) * alpha / half**2)
    centre = 25.0 + 15.0 * decay @ coeff
    face = 25.0 + 15.0 * decay @ (coeff * np.cos(beta))
    ref = reference_simulate(scene)
    later = t > 0  # the face series converges slowly at t = 0 (the step at the face)
    assert np.max(np.abs(ref.T_max - centre)) < 1e-3
    assert np.max(np.abs(ref.T_heater - face)[later]) < 1e-3
    p = plant.Plant.build(scene, n_modes=10)
    model = p.simulate()
    assert np.max(np.abs(model.T_heater - face)[later]) < 1e-3
    # the centre by the plant's own modes (the projection of the initial state)
    at_centre = p.basis.shapes([half])[0] * p.initial_state
    modal_centre = 25.0 + np.exp(-np.outer(t, p.basis.rates)) @ at_centre
    assert np.max(np.abs(modal_centre - centre)[later]) < 1e-3  # t = 0: 10 modes truncate
    # T_max is the largest profile point: an interior maximum between two points is missed
    # by about T'' Δz² / 8 (here 5e-3 K at 10 modes)
    assert np.max(np.abs(model.T_max - centre)) < 1e-2


def _stack_dict(contact: float, ambients: tuple[float, float], power: float) -> dict[str, Any]:
    data = copy.deepcopy(_BASE)
    data["layers"][0]["contact_resistance"] = contact
    data["environment"] = {
        "ambient_bottom": ambients[0],
        "ambient_top": ambients[1],
        "h_bottom": 12.0,
        "h_top": 30.0,
    }
    data["heater"]["power"] = power
    data["heater"]["schedule"] = {"kind": "constant"}
    data["simulation"] = {"duration": 1.0, "dt": 1.0}
    return data


def _resistances(scene: plant.Scene) -> tuple[float, float, float, float, float]:
    """1/h_b, d₀/k₀, R, d₁/k₁, 1/h_t [m² K/W] of the two-layer test stack."""
    lo, hi = scene.layers
    env = scene.environment
    return (
        1.0 / env.h_bottom,
        lo.thickness / lo.conductivity,
        lo.contact_resistance,
        hi.thickness / hi.conductivity,
        1.0 / env.h_top,
    )


def test_two_ambients_steady_state_linear_through_resistances() -> None:
    """Heater off, 60 °C below and 20 °C above: T linear in R(z), a jump R·q at the contact."""
    scene = plant.load_scene(_stack_dict(5e-3, (60.0, 20.0), 0.0))
    r_b, r_0, r_c, r_1, r_t = _resistances(scene)
    flux = (60.0 - 20.0) / (r_b + r_0 + r_c + r_1 + r_t)  # upward [W/m²]
    ref = reference_simulate(scene)  # starts (and stays) at its own sparse steady solve
    z = np.asarray(ref.info["z_nodes"])
    temps = np.asarray(ref.info["T_final"])
    d0 = scene.layers[0].thickness
    lower = np.flatnonzero(z <= d0)[:-1]  # up to the lower side of the contact
    upper = np.flatnonzero(z >= d0)[1:]
    conductivity = [scene.layers[0].conductivity, scene.layers[1].conductivity]
    expect_lower = 60.0 - flux * (r_b + z[lower] / conductivity[0])
    expect_upper = 60.0 - flux * (r_b + r_0 + r_c + (z[upper] - d0) / conductivity[1])
    np.testing.assert_allclose(temps[lower], expect_lower, atol=1e-9)
    np.testing.assert_allclose(temps[upper], expect_upper, atol=1e-9)
    jump = temps[lower[-1]] - temps[upper[0]]
    assert jump == pytest.approx(r_c * flux, rel=1e-9)
    # the plant's base state at its outputs
    p = plant.Plant.build(scene)
    assert p.steady(0.0)["T_max"] == pytest.approx(60.0 - flux * r_b, abs=1e-9)
    z_out = p.z_outputs
    inside = np.where(
        z_out < d0,
        60.0 - flux * (r_b + z_out / conductivity[0]),
        60.0 - flux * (r_b + r_0 + r_c + (z_out - d0) / conductivity[1]),
    )
    np.testing.assert_allclose(p.base_temperature, inside, atol=1e-9)


def test_contact_resistance_jump_with_heater() -> None:
    """Heater on at the interface above the contact: jump R·q_down, q_down from the paths."""
    scene = plant.load_scene(_stack_dict(5e-3, (25.0, 25.0), 0.2))
    r_b, r_0, r_c, r_1, r_t = _resistances(scene)
    q = scene.heater.flux
    g_down = 1.0 / (r_b + r_0 + r_c)
    g_up = 1.0 / (r_1 + r_t)
    rise = q / (g_down + g_up)
    flux_down = g_down * rise
    stack = ThermalStack.from_scene(scene)
    d0 = scene.layers[0].thickness
    below = steady_profile(stack, 1, [d0 * (1 - 1e-12)])[0] * q
    above = steady_profile(stack, 1, [d0])[0] * q
    assert above == pytest.approx(rise, rel=1e-12)
    assert above - below == pytest.approx(r_c * flux_down, rel=1e-9)
    ref = reference_simulate(scene, times=[0.0, 2000.0])  # ≫ the slowest time constant
    temps = np.asarray(ref.info["T_final"])
    node = int(np.flatnonzero(np.asarray(ref.info["z_nodes"]) == d0)[0])
    assert temps[node] - temps[node + 1] == pytest.approx(-r_c * flux_down, rel=1e-4)
    assert ref.T_heater[-1] - 25.0 == pytest.approx(rise, rel=1e-4)


def test_contact_modes_orthonormal() -> None:
    """With a contact resistance the shapes stay ρc-orthonormal (jump, no capacity)."""
    stack = ThermalStack(
        [5e-5, 5e-4], [0.2, 0.3], [1e-7, 2e-7], 12.0, 30.0, contact_resistance=[5e-3]
    )
    basis = modal_basis(stack, 6)
    gram = np.zeros((6, 6))
    for i, (lo, hi) in enumerate(zip(stack.boundaries[:-1], stack.boundaries[1:], strict=True)):
        nodes, weights = np.polynomial.legendre.leggauss(200)
        z = lo + 0.5 * (hi - lo) * (nodes + 1) * (1 - 1e-13)
        shapes = basis.shapes(z)
        gram += stack.heat_capacity[i] * 0.5 * (hi - lo) * (shapes.T * weights) @ shapes
    np.testing.assert_allclose(gram, np.eye(6), atol=1e-9)


# ---------------------------------------------------------------------------------------------
# python-control export, batched sweep, controllers' entry points
# ---------------------------------------------------------------------------------------------


def test_statespace_from_initial_state_matches_plant() -> None:
    control = pytest.importorskip("control")
    scene = plant.load_scene(FEATURES["all_at_once"])
    p = plant.Plant.build(scene, n_modes=8, static_correction=False)
    sys = to_statespace(p, outputs=["T_heater"])
    t = np.linspace(0.0, 4.0, 81)
    power = np.full(t.size, scene.heater.power)
    resp = control.forced_response(sys, t, power, X0=initial_condition(p))
    offset = output_offsets(p, ["T_heater"])["T_heater"]
    model = p.respond([0.0], [1.0], t)["T_heater"]
    np.testing.assert_allclose(np.asarray(resp.outputs) + offset, model, atol=1e-6)
    lo, hi = scene.layers
    below = lo.thickness / lo.conductivity + lo.contact_resistance  # held face: no 1/h
    above = hi.thickness / hi.conductivity + 1.0 / scene.environment.h_top
    assert offset == pytest.approx(35.0 - 10.0 * below / (below + above), rel=1e-12)
    assert initial_condition(p, strictly_proper=True).size == 9


def test_batched_sweep_refuses_what_it_cannot_represent() -> None:
    with pytest.raises(ValueError, match=r"layers\[0\]\.contact_resistance"):
        require_batchable(plant.load_scene(FEATURES["contact"]))
    with pytest.raises(ValueError, match=r"environment\.ambient_bottom"):
        require_batchable(plant.load_scene(FEATURES["two_ambients"]))
    stack = ThermalStack.from_scene(plant.load_scene(FEATURES["contact"]))
    with pytest.raises(ValueError, match="contact_resistance"):
        StackBatch.from_stacks([stack])
    held_scene = plant.load_scene(_variant(env={"h_top": "inf"}))
    require_batchable(held_scene)  # a held face is supported
    held = ThermalStack.from_scene(held_scene)
    np.testing.assert_allclose(
        batched_rates(StackBatch.from_stacks([held]), 8)[0], modal_rates(held, 8), rtol=1e-13
    )


def test_scenes_without_new_keys_unchanged() -> None:
    scene = plant.load_scene("paper-printed-pulsed")
    p = plant.Plant.build(scene)
    assert scene.initial is None and scene.environment.face_ambients == (25.0, 25.0)
    assert np.all(p.base_temperature == 25.0) and not np.any(p.initial_state)
    assert "initial" not in plant.scene_to_dict(scene)
    assert set(plant.scene_to_dict(scene)["environment"]) == {"ambient", "h_bottom", "h_top"}


@pytest.mark.parametrize("name", ["all_at_once", "initial_profile", "initial_orbit"])
def test_round_trip(name: str) -> None:
    scene = plant.load_scene(FEATURES[name])
    assert plant.load_scene(plant.scene_to_dict(scene)) == scene


# ---------------------------------------------------------------------------------------------
# Scene validation: one SceneError naming the key
# ---------------------------------------------------------------------------------------------

_BAD: list[tuple[dict[str, Any], str]] = [
    (_variant(env={"ambient_bottom": 30.0, "ambient_top": 20.0}), r"^environment\.ambient: conf"),
    (_variant(env={"h_top": "infinite"}), r"^environment\.h_top: expected a number >= 0 or"),
    (_variant(env={"h_bottom": -1.0}), r"^environment\.h_bottom: must be >= 0"),
    (_variant(layer0={"contact_resistance": -1e-3}), r"^layers\[0\]\.contact_resistance: must"),
    (_variant(heater={"interface": 0}, env={"h_bottom": "inf"}), r"^heater\.interface: 0: the"),
    (_variant(initial={"layers": [30.0]}), r"^initial\.layers: needs one temperature per layer"),
    (_variant(initial={"z": [0.0, 1.0], "temperature": [30.0, 40.0]}), r"^initial\.z\[1\]: 1\.0"),
    (_variant(initial={"z": [0.0, 1e-4]}), r"^initial: give exactly one of"),
    (_variant(initial={"temperature": 30.0, "orbit": True}), r"^initial: give exactly one of"),
    (_variant(initial={"orbit": False}), r"^initial\.orbit: expected true"),
    (_variant(initial={"colour": 1}), r"^initial\.colour: unknown key"),
    (_variant(initial={"z": [1e-4, 0.0], "temperature": [1.0, 2.0]}), r"^initial\.z: must be st"),
]


@pytest.mark.parametrize(("data", "pattern"), _BAD)
def test_scene_errors_name_the_key(data: dict[str, Any], pattern: str) -> None:
    with pytest.raises(plant.SceneError, match=pattern):
        plant.load_scene(data)


def test_contact_resistance_on_top_layer_refused() -> None:
    data = copy.deepcopy(_BASE)
    data["layers"][1]["contact_resistance"] = 1e-3
    with pytest.raises(
        plant.SceneError, match=r"^layers\[1\]\.contact_resistance: 0\.001: the top"
    ):
        plant.load_scene(data)


def test_orbit_needs_a_repeating_schedule() -> None:
    data = _variant(initial={"orbit": True})
    data["heater"]["schedule"] = {"kind": "piecewise", "times": [0.0, 1.0], "levels": [1.0, 0.0]}
    with pytest.raises(plant.SceneError, match=r"^initial\.orbit: the heater schedule does not"):
        plant.load_scene(data)


def test_face_ambient_without_ambient_needs_both() -> None:
    data = copy.deepcopy(_BASE)
    data["environment"] = {"ambient_top": 30.0, "h_bottom": 12.0, "h_top": 12.0}
    with pytest.raises(plant.SceneError, match=r"^environment\.ambient_bottom: missing"):
        plant.load_scene(data)
    data["environment"]["ambient_bottom"] = 40.0
    env = plant.load_scene(data).environment
    assert env.face_ambients == (40.0, 30.0) and env.ambient == 35.0


def test_override_ambient_with_two_face_ambients_refused() -> None:
    scene = plant.load_scene(_stack_dict(0.0, (60.0, 20.0), 0.1))
    with pytest.raises(plant.SceneError, match=r"^ambient: the scene gives ambient_bottom"):
        plant.override(scene, {"ambient": 30.0})


@pytest.mark.parametrize("contact", [1e-3, 1.0, 100.0])
def test_contact_eigenvalues_match_finite_volume_eigenproblem(contact: float) -> None:
    """Rates with a contact resistance (top face held) against K v = μ C v of the reference mesh.

    R = 100 m² K/W nearly decouples the layers, so rates crowd into near-pairs (1224 / 1253 1/s):
    none may be missed or found twice.  The FV error is second order: halving the cells cuts it
    about fourfold.
    """
    import scipy.linalg as la

    from plant.reference import reference_mesh

    data = _variant(layer0={"contact_resistance": contact}, env={"h_top": "inf"})
    scene = plant.load_scene(data)
    rates = modal_rates(ThermalStack.from_scene(scene), 8)
    errors = []
    for cells in ([50, 300], [100, 600]):
        mesh = reference_mesh(scene, cells=cells)
        k = mesh.stiffness(scene.environment.h_bottom, scene.environment.h_top).toarray()
        keep = np.arange(mesh.nodes - 1)  # the held top node is no unknown
        fv = la.eigh(k[np.ix_(keep, keep)], np.diag(mesh.capacity[keep]), eigvals_only=True)
        errors.append(np.abs(fv[:8] / rates - 1.0))
    assert np.max(errors[1]) < 5e-3
    assert np.all(errors[1] < errors[0] / 3.0)


def test_toml_round_trip(tmp_path: Any) -> None:
    scene = plant.load_scene(FEATURES["all_at_once"])
    path = plant.dump_scene_toml(scene, tmp_path / "s.toml")
    text = path.read_text(encoding="utf-8")
    assert 'h_bottom = "inf"' in text and "contact_resistance = 0.001" in text
    assert plant.load_scene(path) == scene


def test_strictly_proper_export_starts_on_a_heated_orbit() -> None:
    """An always-on orbit is the heated steady state: the exported system must stay there."""
    control = pytest.importorskip("control")
    data = _variant(
        initial={"orbit": True},
        heater={"schedule": {"kind": "pulsed", "period": 6.0, "on_time": 6.0}},
    )
    p = plant.Plant.build(data, n_modes=6)
    sys = to_statespace(p, outputs=["T_heater"], strictly_proper=True)
    x0 = initial_condition(p, strictly_proper=True)
    assert x0[-1] == pytest.approx(p.scene.heater.power)
    t = np.linspace(0.0, 2.0, 21)
    resp = control.forced_response(sys, t, np.full(t.size, p.scene.heater.power), X0=x0)
    heated = p.steady(1.0)["T_heater"] - output_offsets(p, ["T_heater"])["T_heater"]
    np.testing.assert_allclose(np.asarray(resp.outputs), heated, atol=1e-9)


def test_nlsys_adds_the_base_state() -> None:
    pytest.importorskip("control")
    from plant.export import to_nlsys

    p = plant.Plant.build(FEATURES["two_ambients"], n_modes=4)
    sys = to_nlsys(p)
    y = sys.output(0.0, np.zeros(sys.nstates), np.array([0.0]))
    assert y[0] == pytest.approx(float(p.base_temperature[p.layout.heater]), abs=1e-12)
    assert 25.0 < y[0] < 45.0  # between the two face ambients


def test_basis_of_another_contact_resistance_refused() -> None:
    """A shared basis (e.g. a sweep's group) must not hide a contact resistance."""
    basis = modal_basis(ThermalStack.from_scene(plant.load_scene(_variant())), 8)
    with pytest.raises(ValueError, match=r"layers\[i\]\.contact_resistance"):
        plant.Plant.build(FEATURES["contact"], basis=basis)


def test_simulate_sweep_runs_new_physics_scenes_on_their_own_plant() -> None:
    # the batch shares one zero start state and one ambient: scenes with an [initial] state,
    # two face ambients or another contact resistance must give what their own simulate gives
    variants = [
        _variant(),
        _variant(initial={"temperature": 40.0}),
        _variant(env={"ambient": None, "ambient_top": 30.0, "ambient_bottom": 20.0}),
        _variant(layer0={"contact_resistance": 1e-3}),
    ]
    for data in variants:
        if data["environment"].get("ambient", 0.0) is None:
            del data["environment"]["ambient"]
    swept = plant.simulate_sweep(variants)
    for data, res in zip(variants, swept, strict=True):
        own = plant.simulate(data)
        np.testing.assert_allclose(res.T_heater, own.T_heater, rtol=0, atol=1e-9)
        np.testing.assert_allclose(res.curvature, own.curvature, rtol=1e-9, atol=0)


def test_calibration_model_sees_two_face_ambients() -> None:
    # the calibration's fast path adds the heater-off base state per row, like the plant does
    from plant.calibration_model import ObservationModel
    from plant.observations import Observation

    data = _variant(env={"ambient_top": 31.0, "ambient_bottom": 19.0})
    del data["environment"]["ambient"]
    scene = plant.load_scene(data)
    obs = [Observation("T_heater", 3.0, 0.0), Observation("T_heater", "steady", 0.0)]
    got = ObservationModel(obs, 12, 8).values(scene)
    own = plant.Plant.build(scene, n_modes=12, quadrature_points=8)
    expected_transient = own.simulate(times=np.array([3.0])).T_heater[0]
    assert got[0] == pytest.approx(expected_transient, abs=1e-6)
    assert got[1] == pytest.approx(own.steady(1.0)["T_heater"], abs=1e-9)
    with pytest.raises(ValueError, match="initial"):
        warm = plant.load_scene(_variant(initial={"temperature": 40.0}))
        ObservationModel(obs, 12, 8).values(warm)


def test_power_limit_with_two_face_ambients_meets_the_limit_exactly() -> None:
    from controllers import ModalModel, power_limit

    data = _variant(env={"ambient_top": 45.0, "ambient_bottom": 20.0})
    del data["environment"]["ambient"]
    own = plant.Plant.build(data, n_modes=12, quadrature_points=8)
    limit = 90.0
    allowed = power_limit(ModalModel(own), 10.0, limit)
    # independent check: the plant's exact steady state at that power touches the limit
    steady = own.steady(allowed / own.scene.heater.power)
    assert steady["T_max"] == pytest.approx(limit, abs=1e-6)


def test_design_sweep_refuses_contact_resistance_in_base_and_grid() -> None:
    with pytest.raises(ValueError, match="contact_resistance"):
        plant.design_sweep(_variant(layer0={"contact_resistance": 1e-3}), {"h": [10.0, 12.0]})
    with pytest.raises(ValueError, match=r"grid key 'layers\.0\.contact_resistance'"):
        plant.design_sweep(_variant(), {"layers.0.contact_resistance": [0.0, 1e-3]})


def test_ocp_model_carries_the_two_ambient_base_state() -> None:
    # the CasADi OCP and the condensed SQP form node/heater temperatures from OCPModel: with a
    # held top face at 40 °C over a 20 °C room they must equal ModalModel's per-row temperatures
    from controllers import ModalModel, OCPModel

    data = _variant(env={"h_top": "inf", "ambient_top": 40.0, "ambient_bottom": 20.0})
    del data["environment"]["ambient"]
    own = plant.Plant.build(data, n_modes=12, quadrature_points=8)
    model, om = ModalModel(own), OCPModel.from_plant(own)
    x = np.random.default_rng(3).normal(size=model.n_states)
    power = 0.2
    rows = own.layout.split(model.temperatures(x, power))
    nodes = om.c_nodes @ x + om.d_nodes * power + om.ambient + om.base_nodes
    heater = om.c_heater @ x + om.d_heater * power + om.ambient + om.base_heater
    np.testing.assert_allclose(nodes, rows.nodes[0], rtol=0, atol=1e-9)
    assert heater == pytest.approx(float(rows.heater[0]), abs=1e-9)
    assert float(np.min(om.base_nodes)) > 5.0  # the nodes sit well above the scalar ambient


def test_closed_loop_starts_from_the_scenes_initial_state() -> None:
    # a strip resumed warm: the harness's true plant starts at [initial], not at the ambient
    import controllers

    scene = plant.load_scene("gait-default")
    ctl = controllers.design_controller(scene, "feedforward")
    data = plant.scene_to_dict(scene)
    data["initial"] = {"temperature": 40.0}
    warm = controllers.simulate_closed_loop(data, ctl, cycles=1, startup_cycles=0)
    cold = controllers.simulate_closed_loop(scene, ctl, cycles=1, startup_cycles=0)
    assert warm.T_heater[0] == pytest.approx(40.0, abs=1e-3)  # 24 modes of a uniform start
    assert cold.T_heater[0] == pytest.approx(scene.environment.ambient, abs=1e-12)


def test_reference_reports_the_stated_initial_profile_at_t0_with_a_held_face() -> None:
    # a uniform 60 °C strip whose top face is held at 40 °C: at t = 0 (the left limit) every
    # node is at 60 °C, so the curvature is the uniform-temperature one, exact in any quadrature
    data = _variant(env={"h_top": "inf", "ambient_top": 40.0, "ambient_bottom": 25.0},
                    initial={"temperature": 60.0})  # fmt: skip
    del data["environment"]["ambient"]
    ref = reference_simulate(data)
    own = plant.simulate(data)
    assert ref.t[0] == 0.0 and ref.T_heater[0] == pytest.approx(60.0, abs=1e-12)
    assert ref.curvature[0] == pytest.approx(own.curvature[0], rel=1e-9)
