"""The 2-D section model (plant.fem2d*): convergence orders and its two reductions to the 1-D model.

References are independent of the code under test: the modal plant (plant.simulate, a different
method: separation of variables), the closed-form beam curvature (plant.curvature, Eq. 21, and a
plane-strain closed form written out here), and observed convergence orders measured on nested
meshes and step sequences.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import plant
from plant.curvature import curvature_map, section_properties
from plant.fem2d_mesh import Fem2dSettings, HeaterPattern, heater_footprint, node_lines

pytestmark = pytest.mark.fem

T_AIR = 25.0


def _scene(period: float = 12.0, on_time: float = 8.0) -> plant.Scene:
    scene = plant.load_scene("gait-default").with_schedule(
        plant.Schedule("pulsed", period=period, on_time=on_time)
    )
    # the modal reference far tighter than the 1e-3 K asked of the 2-D model
    sim = replace(scene.simulation, tolerance=plant.Tolerance(1e-5, 1e-5))
    return replace(scene, simulation=sim)


def _orders(values: list[list[float]]) -> np.ndarray:
    """Observed orders log2(|v1 − v2| / |v2 − v3|) of three nested runs (columns: outputs)."""
    v = np.asarray(values)
    return np.log2(np.abs(v[0] - v[1]) / np.abs(v[1] - v[2]))


def test_mesh_convergence_is_second_order() -> None:
    """Bilinear heat conduction and the curvature from it converge at order 2 (band 1.7–2.3).

    A partial heater (coverage 0.6) with convective ends, the heater's switch on the way: the
    footprint's edges are mesh nodes and the mesh is graded toward them, so the flux jump does
    not spoil the order.  Same step sequence on every mesh.
    """
    from plant.fem2d import fem2d_simulate

    values = []
    for refine in (1, 2, 4):
        settings = Fem2dSettings(
            elements_along=16, elements_through=6, refine=refine, edges="convective"
        )
        r = fem2d_simulate(_scene(), coverage=0.6, times=[0.0, 10.0], settings=settings)
        values.append([r.T_heater[-1], r.curvature[-1]])
    orders = _orders(values)
    assert np.all((orders > 1.7) & (orders < 2.3)), orders


@pytest.mark.parametrize(("scheme", "order"), [("euler", 1.0), ("bdf2", 2.0)])
def test_time_convergence_order(scheme: str, order: float) -> None:
    """Backward Euler is first order, BDF2 (restarted at each switch) second (band ±0.15).

    Measured on uniform steps (``start_levels=0``): the default's split first steps after a
    switch lower the error (next test) but mix two error terms, so its observed orders wander.
    """
    from plant.fem2d import fem2d_simulate

    values = []
    for dt in (0.2, 0.1, 0.05):
        settings = Fem2dSettings(
            elements_along=16,
            elements_through=6,
            dt=dt,
            scheme=scheme,
            start_levels=0,  # type: ignore[arg-type]
        )
        r = fem2d_simulate(_scene(), coverage=0.6, times=[0.0, 10.0], settings=settings)
        values.append([r.T_heater[-1], r.T_max[-1], r.curvature[-1]])
    orders = _orders(values)
    assert np.all(np.abs(orders - order) < 0.15), orders


def test_split_first_steps_lower_the_error_after_a_switch() -> None:
    """Against a BDF2 run at dt/16, the default (start_levels=4) beats uniform steps fivefold.

    The output 0.05 s after switching off, where uniform steps leave the largest error (measured:
    0.053 K uniform, 0.0062 K split, at dt = 0.05 s).
    """
    from plant.fem2d import fem2d_simulate

    times = [0.0, 8.05, 10.0]

    def heater(dt: float, levels: int) -> np.ndarray:
        settings = Fem2dSettings(elements_along=16, elements_through=6, dt=dt, start_levels=levels)
        return fem2d_simulate(_scene(), coverage=0.6, times=times, settings=settings).T_heater

    fine = heater(0.05 / 16, 4)
    uniform, split = (np.abs(heater(0.05, levels) - fine).max() for levels in (0, 4))
    assert split < 0.2 * uniform, (split, uniform)


def test_full_coverage_insulated_ends_reproduce_the_modal_plant() -> None:
    """Coverage 1, insulated ends: T_heater and T_max match plant.simulate to 1e-3 K.

    T_max to 0.02 K (see below).  Heating, the switch off at 8 s, cooling and the second pulse;
    the 2-D error also falls fourfold twice over as mesh and step are refined together (it is
    discretisation error, not a model difference).
    """
    from plant.fem2d import fem2d_simulate

    scene = _scene()
    t = np.array([0.0, 2.0, 8.0, 10.0, 16.0, 20.0, 24.0])
    modal = plant.simulate(scene, times=t)
    errors = []
    for refine, dt in ((1, 0.05), (2, 0.025), (4, 0.0125)):
        settings = Fem2dSettings(elements_along=2, elements_through=16, refine=refine, dt=dt)
        r = fem2d_simulate(scene, times=t, settings=settings)
        errors.append(np.abs(r.T_heater - modal.T_heater).max())
    assert errors[-1] < 1e-3
    # T_max is a maximum over finite point sets in both (the 2-D nodes, the 1-D profile points):
    # while cooling the peak lies inside the LCE, between points, so only to 0.02 K
    assert np.abs(r.T_max - modal.T_max).max() < 0.02
    assert errors[0] > 3.0 * errors[1] > 9.0 * errors[2]


def _uniform_curvature(
    settings: Fem2dSettings, temperature: float
) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Curvature along the strip, mean curvature and end deflection at a uniform temperature."""
    from skfem import MeshQuad

    from plant.fem2d_elastic import elastic_system

    scene = _scene()
    x, z = node_lines(scene, settings, HeaterPattern())
    mesh = MeshQuad.init_tensor(x, z)
    system = elastic_system(scene, mesh, settings)
    theta = np.full(mesh.p.shape[1], temperature - T_AIR)
    px, pk = system.curvature_profile(theta)
    mean, deflection = system.outputs(theta)
    return px, pk, mean, deflection


def _plane_strain_closed_form(
    temperature: float, poisson: tuple[float, float], transverse: float
) -> float:
    """Far-field plane-strain curvature: Eq. 21 with E/(1 − ν²) and eigenstrain e_x + ν e_y."""
    scene = _scene()
    layers = [
        replace(layer, modulus=layer.modulus / (1 - nu**2))
        for layer, nu in zip(scene.layers, poisson, strict=True)
    ]
    section = section_properties(layers)
    shrink = float(scene.layers[1].shrink_strain(temperature))  # type: ignore[misc]
    strain = -shrink * (1 - poisson[1] * transverse)
    z = scene.boundaries
    axial = layers[1].modulus * strain * (z[2] - z[1])
    moment = layers[1].modulus * strain * (z[2] ** 2 - z[1] ** 2) / 2
    return (section.neutral_axis * axial - moment) / section.bending


@pytest.mark.parametrize(
    ("state", "poisson", "transverse"),
    [
        ("plane_stress", (0.35, 0.35), 0.5),
        ("plane_strain", (0.35, 0.35), 0.0),
        ("plane_strain", (0.3, 0.45), 0.5),
    ],
)
def test_uniform_temperature_curvature_is_eq21_away_from_the_ends(
    state: str, poisson: tuple[float, float], transverse: float
) -> None:
    """At a uniform 70 °C the mid-length curvature is the beam's to 1e-3 relative.

    Plane stress: Eq. 21 (plant.curvature) whatever ν and the transverse shrink.  Plane strain
    with equal ν and no transverse shrink: Eq. 21 too (E/(1 − ν²) cancels); otherwise the closed
    form with E/(1 − ν²) and the eigenstrain e_x + ν e_y.
    """
    temperature = 70.0
    eq21 = float(curvature_map(_scene().layers, T_AIR, 1)(np.array([[temperature]]))[0])
    expected = (
        eq21
        if state == "plane_stress" or transverse == 0.0
        else _plane_strain_closed_form(temperature, poisson, transverse)
    )
    length = 30 * 0.55e-3
    settings = Fem2dSettings(
        length=length,
        elements_along=40,
        elements_through=8,
        stress_state=state,  # type: ignore[arg-type]
        poisson_ratio=poisson,
        transverse_shrink=transverse,
    )
    px, pk, _, _ = _uniform_curvature(settings, temperature)
    middle = np.abs(px - 0.5 * length) < 0.1 * length
    assert np.all(np.abs(pk[middle] / expected - 1) < 1e-3), pk[middle] / expected - 1


def test_the_mean_curvature_deficit_is_an_end_effect() -> None:
    """The mean curvature falls short of Eq. 21 by a fixed end-zone length, not a fraction.

    (1 − κ_mean/κ_21)·ℓ is the same at ℓ/H = 30 and 60 (within 3 %), and the end deflection
    tends to κ_21 ℓ²/8.
    """
    temperature = 70.0
    eq21 = float(curvature_map(_scene().layers, T_AIR, 1)(np.array([[temperature]]))[0])
    deficits, deflection_errors = [], []
    for ratio in (30, 60):
        length = ratio * 0.55e-3
        settings = Fem2dSettings(length=length, elements_along=2 * ratio, elements_through=8)
        _, _, mean, deflection = _uniform_curvature(settings, temperature)
        deficits.append((1 - mean / eq21) * length)
        deflection_errors.append(abs(deflection / (eq21 * length**2 / 8) - 1))
    assert deficits[0] > 0
    assert abs(deficits[1] / deficits[0] - 1) < 0.03, deficits
    assert deflection_errors[1] < deflection_errors[0] < 0.01


@pytest.mark.parametrize(
    "pattern",
    [HeaterPattern(0.6), HeaterPattern(1.0), HeaterPattern(0.8, trace_width=0.4e-3, pitch=1.2e-3)],
)
def test_the_heater_load_carries_the_scene_power(pattern: HeaterPattern) -> None:
    """∫ load = q ℓ per unit width: the 1-D model's power, whatever the footprint."""
    from skfem import MeshQuad

    from plant.fem2d_thermal import thermal_system

    scene = _scene()
    settings = Fem2dSettings(elements_along=32, elements_through=6)
    x, z = node_lines(scene, settings, pattern)
    system = thermal_system(scene, MeshQuad.init_tensor(x, z), settings, pattern)
    length = 17e-3
    assert np.sum(system.load) == pytest.approx(scene.heater.flux * length, rel=1e-9)
    assert np.sum(system.heater_mean) == pytest.approx(1.0, rel=1e-9)


def test_serpentine_footprint() -> None:
    foot = heater_footprint(10e-3, HeaterPattern(0.5, trace_width=0.5e-3, pitch=2e-3))
    # a 5 mm patch holds floor((5 - 0.5)/2) + 1 = 3 traces, centred on 5 mm
    assert foot.shape == (3, 2)
    np.testing.assert_allclose(foot.mean(axis=1), [3e-3, 5e-3, 7e-3], rtol=1e-12)
    np.testing.assert_allclose(foot[:, 1] - foot[:, 0], 0.5e-3, rtol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "word"),
    [
        ({"grading": 1.0}, "grading"),
        ({"dt": 0.0}, "dt"),
        ({"stress_state": "shell"}, "stress_state"),
        ({"edges": "open"}, "edges"),
        ({"refine": 0}, "refine"),
        ({"start_levels": -1}, "start_levels"),
    ],
)
def test_settings_name_the_bad_field(kwargs: dict[str, object], word: str) -> None:
    with pytest.raises(ValueError, match=word):
        Fem2dSettings(**kwargs)  # type: ignore[arg-type]


def test_heater_pattern_and_length_errors() -> None:
    with pytest.raises(ValueError, match="coverage"):
        HeaterPattern(0.0)
    with pytest.raises(ValueError, match="both trace_width and pitch"):
        HeaterPattern(1.0, trace_width=1e-3)
    scene = plant.load_scene("paper-calibrated-pulsed")  # no control.strip_length
    with pytest.raises(ValueError, match="strip_length"):
        node_lines(scene, Fem2dSettings(), HeaterPattern())


def test_band_edges_are_the_last_periods_extremes() -> None:
    from experiments.validity import band_edges

    t = np.linspace(0.0, 75.0, 1501)
    curvature = 200.0 + 100.0 * np.sin(2 * np.pi * t / 25.0) - t  # drifting: the last period wins
    lo, hi = band_edges(t, curvature, 25.0)
    last = t > 50.0
    assert lo == pytest.approx(1e3 / curvature[last].max())
    assert hi == pytest.approx(1e3 / curvature[last].min())


def test_validity_point_at_full_coverage_matches_the_1d_steady_state() -> None:
    """The study's scoring: insulated ends, full coverage, the paper's strip -> steady error 0."""
    from experiments.validity import PAPER_LENGTH, _point, _scene, _settings, one_d_reference

    scene = _scene("paper-calibrated-pulsed")
    height = float(scene.boundaries[-1])
    ref = one_d_reference(scene)
    row = _point(scene, ref, _settings(PAPER_LENGTH / height, height, elements_through=8))
    assert abs(row["steady_T_heater_err_K"]) < 1e-6
    assert row["pulsed_T_heater_err_K"] < 0.05  # a coarse through-thickness mesh
    assert 0.0 < row["band_err_rel"] < 0.1  # the end effect (5.6 % on the study's mesh)
