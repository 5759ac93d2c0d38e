"""Tests of the method-of-lines reference solver against independent closed forms."""

from __future__ import annotations

import math
import tomllib
from importlib import resources
from typing import Any

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.special import erfc

from plant import schedule_segments
from plant.curvature import section_properties
from plant.reference import reference_mesh, reference_simulate
from plant.scene import Scene, Schedule, load_scene

TIGHT_RTOL = TIGHT_ATOL = 1e-10  # time error far below the spatial differences measured


def _scene(
    layers: list[dict[str, Any]],
    *,
    interface: int,
    h_bottom: float = 12.0,
    h_top: float = 12.0,
    schedule: dict[str, Any] | None = None,
    power: float = 0.237,
    area: float = 1.598e-4,
    ambient: float = 25.0,
    duration: float = 10.0,
    dt: float = 0.05,
    tolerance: float = 0.01,
) -> Scene:
    return load_scene(
        {
            "name": "test",
            "layers": layers,
            "heater": {
                "interface": interface,
                "power": power,
                "area": area,
                "schedule": schedule or {"kind": "constant"},
            },
            "environment": {"ambient": ambient, "h_bottom": h_bottom, "h_top": h_top},
            "simulation": {
                "duration": duration,
                "dt": dt,
                "tolerance": {"temperature": tolerance, "radius": 1e-3},
            },
        }
    )


def _layer(name: str, d: float, k: float, a: float, e: float = 1e9, **kw: Any) -> dict[str, Any]:
    return {"name": name, "thickness": d, "conductivity": k, "diffusivity": a, "modulus": e, **kw}


def _steady_heater_rise(scene: Scene) -> float:
    """Series thermal resistances: q R_b R_t / (R_b + R_t) [K]."""
    i = scene.heater.interface
    r_b = 1.0 / scene.environment.h_bottom + sum(
        lay.thickness / lay.conductivity for lay in scene.layers[:i]
    )
    r_t = 1.0 / scene.environment.h_top + sum(
        lay.thickness / lay.conductivity for lay in scene.layers[i:]
    )
    return scene.heater.flux * r_b * r_t / (r_b + r_t)


# ---------------------------------------------------------------------------------------------
# Mesh and API
# ---------------------------------------------------------------------------------------------


def test_mesh_has_nodes_on_every_boundary_and_the_heater() -> None:
    layers = [
        _layer("a", 1e-4, 0.2, 1e-7),
        _layer("b", 2e-4, 0.5, 1e-6),
        _layer("c", 5e-5, 1, 1e-5),
    ]
    for interface in range(4):
        scene = _scene(layers, interface=interface)
        mesh = reference_mesh(scene)
        np.testing.assert_allclose(mesh.z[mesh.boundary_nodes], scene.boundaries, rtol=0, atol=0)
        assert mesh.z[mesh.heater_node] == scene.heater_z
        assert np.all(np.diff(mesh.z) > 0)
        assert mesh.capacity.sum() == pytest.approx(
            sum(lay.heat_capacity * lay.thickness for lay in scene.layers), rel=1e-12
        )
        # cells shrink toward the heater inside the layers that touch it
        dz = np.diff(mesh.z)
        for j in (interface - 1, interface):
            if 0 <= j < 3 and mesh.grading[j] < 1.0:
                cells = dz[mesh.boundary_nodes[j] : mesh.boundary_nodes[j + 1]]
                near_heater = cells[-1] if j == interface - 1 else cells[0]
                assert near_heater == cells.min()


def test_api_outputs_and_validation() -> None:
    scene = load_scene("paper-printed-pulsed")
    res = reference_simulate(scene)
    np.testing.assert_array_equal(res.t, scene.simulation.times)
    assert res.T_heater.shape == res.T_max.shape == res.curvature.shape == res.t.shape
    assert np.all(res.T_max >= res.T_heater - 1e-12)
    assert res.T_heater[0] == scene.environment.ambient and res.curvature[0] == 0.0
    info = res.info
    assert info["model"] == "reference"
    assert info["segments"] == schedule_segments(scene.heater.schedule, 75.0)[0].size
    assert info["nodes"] == sum(info["cells_per_layer"]) + 1
    for key in ("method", "rtol", "atol", "wall_time_s", "nfev", "njev", "nlu"):
        assert key in info
    # the temperature budget is the scene's temperature tolerance or, here, the tighter value
    # the radius tolerance needs near the shrink onset (see the mesh rule)
    assert info["temperature_budget_K"] <= scene.simulation.tolerance.temperature
    assert info["atol"] == pytest.approx(info["temperature_budget_K"] / 100)
    with pytest.raises(ValueError, match="non-decreasing"):
        reference_simulate(scene, times=[0.0, 2.0, 1.0])
    with pytest.raises(ValueError, match="cells"):
        reference_simulate(scene, cells=[4, 4, 4])
    with pytest.raises(ValueError, match="method"):
        reference_simulate(scene, method="RK45")


def _with_tolerance(temperature: float, radius: float) -> Scene:
    return load_scene(
        {
            **_scene_dict("paper-printed-pulsed"),
            "simulation": {
                "duration": 75.0,
                "dt": 0.05,
                "tolerance": {"temperature": temperature, "radius": radius},
            },
        }
    )


def test_cells_follow_the_tolerance() -> None:
    # a loose radius tolerance leaves the temperature tolerance in charge
    loose = reference_mesh(_with_tolerance(1e-2, 1.0)).cells_per_layer
    tight = reference_mesh(_with_tolerance(1e-4, 1.0)).cells_per_layer
    # second order: 100x tighter tolerance -> about 10x the cells where the rule is active
    assert 8 <= tight[0] / loose[0] <= 12


def test_radius_tolerance_tightens_the_mesh_near_the_shrink_onset() -> None:
    temperature_only = reference_mesh(_with_tolerance(1e-2, 1.0)).cells_per_layer
    with_radius = reference_mesh(_with_tolerance(1e-2, 1e-3)).cells_per_layer
    assert with_radius[0] > 3 * temperature_only[0]
    # and it pays: against a much finer run the default mesh now meets the radius tolerance
    scene = _with_tolerance(1e-2, 1e-3)
    t = scene.simulation.times
    ref = reference_simulate(scene)
    fine = reference_simulate(
        scene, cells=[4 * c for c in ref.info["cells_per_layer"]], rtol=1e-9, atol=1e-8, times=t
    )
    bent = np.abs(fine.curvature) >= 1.0
    rel = np.abs(ref.curvature[bent] - fine.curvature[bent]) / np.abs(fine.curvature[bent])
    assert np.max(rel) <= 1e-3


def _scene_dict(name: str) -> dict[str, Any]:
    text = (resources.files("plant") / "scenes" / f"{name}.toml").read_text(encoding="utf-8")
    return tomllib.loads(text)


def test_thin_metal_film_stack() -> None:
    """PI / PI / Au / PI / LCE with the heater on the gold film.

    The seed paper's heater build-up: a thin metal film between polyimide layers
    (docs/paper.md).
    """
    shrink = {"temperature": [25.0, 40.0, 100.0], "strain": [0.0, 0.0, 0.24]}
    layers = [
        _layer("PI", 5e-5, 0.12, 7.75e-8, 2.5e9),
        _layer("PI-a", 1.3e-6, 0.12, 7.75e-8, 2.5e9),
        _layer("Au", 2e-7, 317.0, 1.27e-4, 79e9),
        _layer("PI-b", 1.3e-6, 0.12, 7.75e-8, 2.5e9),
        _layer("LCE", 5e-4, 0.4, 1.54e-6, 0.5e6, shrink_strain=shrink),
    ]
    scene = _scene(
        layers,
        interface=3,
        schedule={"kind": "pulsed", "period": 25.0, "on_time": 20.0},
        duration=75.0,
    )
    default = reference_simulate(scene)
    counts = default.info["cells_per_layer"]
    assert counts[2] == 1  # quasi-static film: one cell, no needless stiffness
    # the layers behind the film are graded toward the heater, the rule sees through the film
    assert default.info["grading"][0] < 0.9 and default.info["grading"][4] < 0.9
    fine_cells = [c if c == 1 else 8 * c for c in counts]
    fine = reference_simulate(scene, cells=fine_cells, rtol=1e-7, atol=1e-6)
    tol = scene.simulation.tolerance.temperature
    assert np.max(np.abs(default.T_heater - fine.T_heater)) < tol / 5
    steady = _steady_heater_rise(scene.with_schedule(Schedule(kind="constant")))
    assert 0 < default.T_heater.max() - 25.0 < steady


# ---------------------------------------------------------------------------------------------
# 1. Steady state
# ---------------------------------------------------------------------------------------------


def test_steady_state_matches_series_resistances_and_balances_energy() -> None:
    scene = load_scene("paper-printed-constant")
    res = reference_simulate(scene, times=np.array([0.0, 30.0, 120.0]))
    exact = scene.environment.ambient + _steady_heater_rise(scene)
    assert round(exact, 2) == 87.41
    assert res.T_heater[-1] == pytest.approx(exact, abs=1e-4)
    assert res.T_max[-1] == pytest.approx(exact, abs=1e-4)
    # the whole steady profile is piecewise linear, which the FV scheme represents exactly
    z = np.asarray(res.info["z_nodes"])
    temp = np.asarray(res.info["T_final"]) - scene.environment.ambient
    env, q = scene.environment, scene.heater.flux
    theta_h = exact - env.ambient
    r_b = 1.0 / env.h_bottom + sum(lay.thickness / lay.conductivity for lay in scene.layers[:1])
    flux_down = theta_h / r_b
    theta_0 = flux_down / env.h_bottom
    lay0 = scene.layers[0]
    below = z <= scene.heater_z
    np.testing.assert_allclose(
        temp[below], theta_0 + flux_down * z[below] / lay0.conductivity, rtol=0, atol=1e-4
    )
    # energy balance: heater power = convective loss of both faces
    loss = env.h_bottom * temp[0] + env.h_top * temp[-1]
    assert loss == pytest.approx(q, rel=1e-5)


def test_steady_state_with_heater_on_insulated_face() -> None:
    layers = [_layer("a", 2e-4, 0.3, 2e-7), _layer("b", 3e-4, 0.6, 1e-6)]
    scene = _scene(layers, interface=0, h_bottom=0.0, h_top=25.0, duration=200.0)
    res = reference_simulate(scene, times=np.array([0.0, 400.0]))
    q = scene.heater.flux
    rise = q * (1.0 / 25.0 + 2e-4 / 0.3 + 3e-4 / 0.6)  # all heat leaves through the top
    assert res.T_heater[-1] - 25.0 == pytest.approx(rise, abs=1e-4)
    assert 25.0 * (res.info["T_final"][-1] - 25.0) == pytest.approx(q, rel=1e-5)


# ---------------------------------------------------------------------------------------------
# 2. Second-order mesh convergence
# ---------------------------------------------------------------------------------------------


def _observed_orders(scene: Scene, times: np.ndarray, base: list[int]) -> np.ndarray:
    """Richardson orders log2(|T_N − T_2N| / |T_2N − T_4N|) of the heater temperature."""
    vals = []
    for f in (1, 2, 4, 8):
        res = reference_simulate(
            scene, times=times, cells=[f * c for c in base], rtol=TIGHT_RTOL, atol=TIGHT_ATOL
        )
        vals.append(res.T_heater[1:])
    d = np.diff(np.array(vals), axis=0)
    return np.log2(np.abs(d[:-1] / d[1:]))


def test_second_order_convergence_constant_heating() -> None:
    scene = load_scene("paper-printed-constant")
    orders = _observed_orders(scene, np.array([0.0, 0.5, 5.0]), [3, 3])
    assert np.all((orders > 1.8) & (orders < 2.2)), orders


def test_second_order_convergence_pulsed_and_graded() -> None:
    scene = load_scene("paper-printed-constant").with_schedule(
        Schedule(kind="pulsed", period=1.0, on_time=0.3)
    )
    # the 1 ms output right after the start grades the mesh strongly toward the heater
    times = np.array([0.0, 0.001, 0.02, 0.35, 1.02, 2.5])
    assert reference_mesh(scene, times=times).grading[0] < 0.6
    orders = _observed_orders(scene, times, [3, 3])
    assert np.all((orders > 1.8) & (orders < 2.2)), orders


def test_default_mesh_meets_the_tolerance_with_margin() -> None:
    """The mesh rule's purpose: spatial error at the heater ≈ tol/10 (paper pulsed, 50 ms)."""
    scene = load_scene("paper-printed-pulsed")
    tol = scene.simulation.tolerance.temperature
    default = reference_simulate(scene)
    fine = reference_simulate(
        scene, cells=[8 * c for c in default.info["cells_per_layer"]], rtol=1e-8, atol=1e-7
    )
    err = np.max(np.abs(default.T_heater - fine.T_heater))
    assert err < tol / 5
    assert np.max(np.abs(default.T_max - fine.T_max)) < tol / 5


def test_default_mesh_meets_the_tolerance_at_1ms_output() -> None:
    scene = load_scene("paper-printed-pulsed")
    tol = scene.simulation.tolerance.temperature
    times = np.arange(0.0, 75.0005, 1e-3)
    default = reference_simulate(scene, times=times)
    fine = reference_simulate(
        scene,
        times=times,
        cells=[8 * c for c in default.info["cells_per_layer"]],
        rtol=1e-8,
        atol=1e-7,
    )
    assert np.max(np.abs(default.T_heater - fine.T_heater)) < tol / 5


# ---------------------------------------------------------------------------------------------
# 3. Closed-form transients
# ---------------------------------------------------------------------------------------------


def test_semi_infinite_surface_temperature() -> None:
    """Thick slab, flux q into an insulated face: θ = 2 q √(α t / π) / k at early times."""
    k, alpha, d = 0.12, 7.75e-8, 5e-3
    scene = _scene([_layer("PI", d, k, alpha)], interface=0, h_bottom=0.0, h_top=12.0)
    times = np.concatenate([[0.0], np.geomspace(1e-3, 2.0, 25)])
    res = reference_simulate(scene, times=times)
    q = scene.heater.flux
    t = times[1:]
    exact = 2.0 * q * np.sqrt(alpha * t / math.pi) / k
    # the far face is > 12 diffusion lengths away: its influence is below erfc(12)
    assert erfc(d / math.sqrt(4 * alpha * t[-1])) < 1e-15
    err = np.abs(res.T_heater[1:] - 25.0 - exact)
    assert np.max(err) < scene.simulation.tolerance.temperature / 3


def _slab_fourier_heater_rise(
    t: np.ndarray, *, d: float, k: float, alpha: float, h: float, q: float, terms: int = 400
) -> np.ndarray:
    """Flux q into the insulated face z = 0 of a slab cooled at z = d: θ(0, t) by eigen-series.

    θ = θ_s + Σ c_n cos(β_n z / d) exp(−α β_n² t / d²), β tan β = Bi = h d / k, θ_s(z) = q/h +
    q (d − z)/k, c_n = −∫θ_s cos / ∫cos².
    """
    bi = h * d / k
    f = lambda b: b * math.sin(b) - bi * math.cos(b)  # noqa: E731
    beta = np.array(
        [brentq(f, n * math.pi + 1e-14, n * math.pi + math.pi / 2 - 1e-14) for n in range(terms)]
    )
    num = q / h * d * np.sin(beta) / beta + q / k * d**2 * (1.0 - np.cos(beta)) / beta**2
    den = 0.5 * d * (1.0 + np.sin(2 * beta) / (2 * beta))
    c = -num / den
    decay = np.exp(-alpha * np.outer(t, beta**2) / d**2)
    return q / h + q * d / k + decay @ c


def test_single_layer_matches_fourier_series() -> None:
    d, k, alpha, h = 1e-3, 0.4, 1.54e-6, 200.0  # Bi = 0.5
    scene = _scene([_layer("LCE", d, k, alpha)], interface=0, h_bottom=0.0, h_top=h)
    times = np.array([0.0, 0.02, 0.05, 0.1, 0.3, 1.0, 3.0, 10.0])
    res = reference_simulate(scene, times=times)
    exact = _slab_fourier_heater_rise(times[1:], d=d, k=k, alpha=alpha, h=h, q=scene.heater.flux)
    err = np.abs(res.T_heater[1:] - 25.0 - exact)
    assert np.max(err) < scene.simulation.tolerance.temperature / 3, err
    # second order against the exact series itself (not against finer runs of the solver)
    n = res.info["cells_per_layer"][0]
    errs = []
    for f in (1, 2, 4):
        fine = reference_simulate(scene, times=times, cells=f * n, rtol=TIGHT_RTOL, atol=TIGHT_ATOL)
        errs.append(np.max(np.abs(fine.T_heater[1:] - 25.0 - exact)))
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((orders > 1.8) & (orders < 2.2)), orders


# ---------------------------------------------------------------------------------------------
# 4. Restarts at switching instants: linearity
# ---------------------------------------------------------------------------------------------


def test_pulsed_equals_superposition_of_shifted_steps() -> None:
    scene = load_scene("paper-printed-pulsed")
    times = scene.simulation.times
    cells = [12, 6]
    pulsed = reference_simulate(scene, cells=cells)
    const = scene.with_schedule(Schedule(kind="constant"))
    starts, levels = schedule_segments(scene.heater.schedule, scene.simulation.duration)
    jumps = np.diff(np.concatenate([[0.0], levels]))
    total = np.zeros_like(times)
    for s, du in zip(starts, jumps, strict=True):
        later = times >= s - 1e-12
        shifted = np.round(times[later] - s, 9)
        total[later] += du * (reference_simulate(const, cells=cells, times=shifted).T_heater - 25)
    tol = scene.simulation.tolerance.temperature
    assert np.max(np.abs(pulsed.T_heater - 25.0 - total)) < tol / 10


def test_fractional_levels_scale_linearly() -> None:
    scene = load_scene("paper-printed-constant")
    times = np.linspace(0.0, 12.0, 241)
    piece = scene.with_schedule(Schedule(kind="piecewise", times=(0.0, 4.0), levels=(0.3, 0.7)))
    full = reference_simulate(scene, times=times, cells=[10, 5])
    a = reference_simulate(piece, times=times, cells=[10, 5])
    late = times >= 4.0
    shifted = reference_simulate(scene, times=times[late] - 4.0, cells=[10, 5])
    expect = 0.3 * (full.T_heater - 25.0)
    expect[late] += 0.4 * (shifted.T_heater - 25.0)
    assert np.max(np.abs(a.T_heater - 25.0 - expect)) < 1e-3


# ---------------------------------------------------------------------------------------------
# 5. Curvature
# ---------------------------------------------------------------------------------------------


def test_curvature_uniform_temperature_limit() -> None:
    shrink = {"temperature": [20.0, 40.0, 100.0], "strain": [0.01, 0.02, 0.24]}
    layers = [
        _layer("PI", 5e-5, 0.12, 7.75e-8, 2.5e9),
        _layer("LCE", 5e-4, 0.4, 1.54e-6, 0.5e6, shrink_strain=shrink),
    ]
    scene = _scene(layers, interface=1, power=0.0)
    res = reference_simulate(scene)
    s = 0.01 + 0.01 * (25.0 - 20.0) / 20.0  # shrink at the uniform 25 °C
    sec = section_properties(scene.layers)
    z1, z2, e = 5e-5, 5.5e-4, 0.5e6
    n_force, moment = -e * s * (z2 - z1), -e * s * (z2**2 - z1**2) / 2.0
    expect = (sec.neutral_axis * n_force - moment) / sec.bending
    assert expect > 0  # a shrinking top layer curls the strip toward the top
    np.testing.assert_allclose(res.curvature, expect, rtol=1e-10)


def test_curvature_zero_at_ambient() -> None:
    scene = load_scene("paper-printed-pulsed")
    off = scene.with_schedule(Schedule(kind="piecewise", times=(0.0,), levels=(0.0,)))
    res = reference_simulate(off)
    assert np.all(res.curvature == 0.0)
    assert np.all(res.T_heater == 25.0) and np.all(res.T_max == 25.0)


def test_curvature_linear_strain_on_steady_profile_is_exact() -> None:
    """Linear eigenstrain laws on the (exactly represented) piecewise-linear steady profile."""
    layers = [
        _layer("PI", 5e-5, 0.12, 7.75e-8, 2.5e9, thermal_expansion=17e-6),
        _layer(
            "LCE",
            5e-4,
            0.4,
            1.27e-4,
            0.5e6,
            shrink_strain={"temperature": [0.0, 200.0], "strain": [-0.1, 0.7]},
        ),
    ]
    scene = _scene(layers, interface=1, duration=200.0)
    res = reference_simulate(scene, times=np.array([0.0, 200.0]))
    env, q = scene.environment, scene.heater.flux
    theta_h = _steady_heater_rise(scene)
    r_b = 1.0 / env.h_bottom + 5e-5 / 0.12
    r_t = 1.0 / env.h_top + 5e-4 / 0.4
    th0, th2 = theta_h / r_b / env.h_bottom, theta_h / r_t / env.h_top
    assert q == pytest.approx(theta_h / r_b + theta_h / r_t)
    z0, z1, z2 = 0.0, 5e-5, 5.5e-4

    def lin_integrals(za: float, zb: float, fa: float, fb: float) -> tuple[float, float]:
        # ∫f dz and ∫f z dz for f linear from fa at za to fb at zb
        dz = zb - za
        return dz * (fa + fb) / 2, dz * (fa * (za / 2 + dz / 6) + fb * (za / 2 + dz / 3))

    eps_pi = lambda th: 17e-6 * th  # noqa: E731
    eps_lce = lambda th: -(-0.1 + 0.8 * (25.0 + th) / 200.0)  # noqa: E731
    n1, m1 = lin_integrals(z0, z1, eps_pi(th0), eps_pi(theta_h))
    n2, m2 = lin_integrals(z1, z2, eps_lce(theta_h), eps_lce(th2))
    n_force, moment = 2.5e9 * n1 + 0.5e6 * n2, 2.5e9 * m1 + 0.5e6 * m2
    sec = section_properties(scene.layers)
    expect = (sec.neutral_axis * n_force - moment) / sec.bending
    assert res.curvature[-1] == pytest.approx(expect, rel=1e-6)


def test_curvature_kinked_strain_matches_brute_force_quadrature() -> None:
    """Cells straddling shrink-curve knots: exact integration vs a 400k-point trapezoid."""
    knots = [25.0, 86.8, 87.0, 87.3]  # three kinks (the last one is the clamp) inside the LCE
    shrink = {"temperature": knots, "strain": [0.0, 0.1, 0.13, 0.2]}
    layers = [
        _layer("PI", 5e-5, 0.12, 7.75e-8, 2.5e9),
        _layer("LCE", 5e-4, 0.4, 1.27e-4, 0.5e6, shrink_strain=shrink),
    ]
    scene = _scene(layers, interface=1, duration=120.0)
    res = reference_simulate(scene, times=np.array([0.0, 120.0]), cells=[6, 5])
    z, temp = np.asarray(res.info["z_nodes"]), np.asarray(res.info["T_final"])
    lce = scene.layers[1]
    assert lce.shrink_strain is not None
    t_lce = temp[6:]
    for knot in knots[1:]:  # every kink lies strictly inside some cell
        assert np.any((t_lce[:-1] - knot) * (t_lce[1:] - knot) < 0)
    zf = np.linspace(scene.boundaries[1], scene.boundaries[2], 400_001)
    eps = -lce.shrink_strain(np.interp(zf, z, temp))
    n_force = lce.modulus * np.trapezoid(eps, zf)
    moment = lce.modulus * np.trapezoid(eps * zf, zf)
    sec = section_properties(scene.layers)
    expect = (sec.neutral_axis * n_force - moment) / sec.bending
    assert res.curvature[-1] == pytest.approx(expect, rel=1e-8)
    # without the kink corrections (nodal chord only) the error would be much larger
    chord = np.interp(zf, z[6:], -lce.shrink_strain(t_lce))
    n_chord = lce.modulus * np.trapezoid(chord, zf)
    m_chord = lce.modulus * np.trapezoid(chord * zf, zf)
    kappa_chord = (sec.neutral_axis * n_chord - m_chord) / sec.bending
    assert abs(kappa_chord - expect) > 100 * abs(res.curvature[-1] - expect)
