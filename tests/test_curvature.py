"""Curvature map vs Timoshenko's bimetal formula and the seed paper's Eq. (21) written out."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad

from plant import Layer, ShrinkCurve, curvature_map, eigenstrain, radius_mm, section_properties


def timoshenko(t1: float, t2: float, e1: float, e2: float, mismatch: float) -> float:
    """Timoshenko (1925) bimetal curvature for free-strain mismatch ε₂ − ε₁ (concave to layer 1)."""
    m, n, h = t1 / t2, e1 / e2, t1 + t2
    return (
        6 * mismatch * (1 + m) ** 2 / (h * (3 * (1 + m) ** 2 + (1 + m * n) * (m**2 + 1 / (m * n))))
    )


SHRINK = ShrinkCurve((25.0, 40.0, 70.0, 100.0), (0.0, 0.0, 0.09, 0.24))


def bilayer(t1=0.05e-3, t2=0.5e-3, e1=2.5e9, e2=0.5e6, shrink=SHRINK, expansion=0.0):
    return (
        Layer("PI", t1, 0.12, 7.75e-8, e1, thermal_expansion=expansion),
        Layer("LCE", t2, 0.4, 1.54e-6, e2, shrink_strain=shrink),
    )


@pytest.mark.parametrize("temperature", [50.0, 80.0, 100.0, 130.0])
@pytest.mark.parametrize(
    ("t1", "t2", "e1", "e2"),
    [
        (0.05e-3, 0.5e-3, 2.5e9, 0.5e6),
        (1e-3, 1e-3, 1e9, 1e9),
        (2e-6, 5e-3, 70e9, 3e6),
    ],
)
def test_uniform_temperature_matches_timoshenko(temperature, t1, t2, e1, e2) -> None:
    layers = bilayer(t1, t2, e1, e2)
    cmap = curvature_map(layers, 25.0, n_points=1)
    kappa = cmap(np.full(cmap.z.size, temperature))
    mismatch = -float(SHRINK(temperature))  # LCE free strain minus PI free strain
    # the package's sign: positive when curling toward the top (LCE) face
    assert kappa == pytest.approx(-timoshenko(t1, t2, e1, e2, mismatch), rel=1e-12)


def test_thermal_expansion_of_passive_layer_matches_timoshenko() -> None:
    alpha = 17e-6
    layers = (
        Layer("PI", 0.05e-3, 0.12, 7.75e-8, 2.5e9, thermal_expansion=alpha),
        Layer("LCE", 0.5e-3, 0.4, 1.54e-6, 0.5e6),
    )
    cmap = curvature_map(layers, 25.0, n_points=1)
    kappa = cmap(np.full(cmap.z.size, 85.0))
    assert kappa == pytest.approx(
        -timoshenko(0.05e-3, 0.5e-3, 2.5e9, 0.5e6, 0.0 - alpha * 60.0), rel=1e-12
    )
    assert kappa > 0  # an expanding bottom layer, like a shrinking top one, curls toward the top


def paper_eq21_radius(layers, temperature_of_z) -> float:
    """R of the seed paper's Eq. (21), integrals by adaptive quadrature (kinks as breakpoints)."""
    e1, e2 = layers[0].modulus, layers[1].modulus
    z1 = layers[0].thickness
    z2 = z1 + layers[1].thickness
    zb = (e1 * z1**2 + e2 * (z2**2 - z1**2)) / (2 * (e1 * z1 + e2 * (z2 - z1)))
    num = (
        quad(lambda z: e1 * (z - zb) ** 2, 0, z1)[0] + quad(lambda z: e2 * (z - zb) ** 2, z1, z2)[0]
    )

    def strain(z: float) -> float:  # the paper's ε₂⁰ enters σ = E(ε − ε⁰): a shrink is negative
        return -float(layers[1].shrink_strain(temperature_of_z(z)))

    den = quad(lambda z: e2 * (z - zb) * strain(z), z1, z2, limit=400, epsabs=0, epsrel=1e-13)[0]
    return num / den


def test_equals_eq21_for_a_linear_profile_within_one_segment() -> None:
    layers = bilayer()
    z1, z2 = 0.05e-3, 0.55e-3

    def temp(z):
        return 85.0 - 10.0 * (np.asarray(z) - z1) / (z2 - z1)  # 85 → 75 °C, one linear piece

    cmap = curvature_map(layers, 25.0, n_points=2)  # exact for a quadratic integrand
    kappa = float(cmap(temp(cmap.z)))
    assert 1.0 / kappa == pytest.approx(-paper_eq21_radius(layers, temp), rel=1e-11)


def test_converges_to_eq21_across_kinks() -> None:
    layers = bilayer()
    z1, z2 = 0.05e-3, 0.55e-3

    def temp(z):
        return 90.0 - 50.0 * ((np.asarray(z) - z1) / (z2 - z1)) ** 2  # crosses both kinks

    expected = -1.0 / paper_eq21_radius(layers, temp)
    errors = []
    for n in (2, 4, 8, 16, 32):
        cmap = curvature_map(layers, 25.0, n_points=n)
        errors.append(abs(float(cmap(temp(cmap.z))) / expected - 1))
    assert errors[-1] < 1e-4
    assert errors[-1] < errors[0] / 50


def test_zero_strain_gives_zero_curvature_and_infinite_radius() -> None:
    cmap = curvature_map(bilayer(), 25.0, n_points=3)
    kappa = cmap(np.full((4, cmap.z.size), 30.0))  # below the onset: no shrink
    np.testing.assert_array_equal(kappa, 0.0)
    assert np.all(np.isinf(radius_mm(kappa)))
    assert radius_mm(np.array([-250.0]))[0] == pytest.approx(4.0)


def test_shrink_table_is_clamped_at_its_ends() -> None:
    layer = bilayer()[1]
    np.testing.assert_allclose(
        eigenstrain(layer, [0.0, 25.0, 100.0, 400.0], 25.0), [0.0, 0.0, -0.24, -0.24]
    )


def test_section_properties_in_centroidal_form() -> None:
    sec = section_properties(bilayer())
    e1, e2, z1, z2 = 2.5e9, 0.5e6, 0.05e-3, 0.55e-3
    a = e1 * z1 + e2 * (z2 - z1)
    b = e1 * z1**2 / 2 + e2 * (z2**2 - z1**2) / 2
    d = e1 * z1**3 / 3 + e2 * (z2**3 - z1**3) / 3
    assert sec.axial == pytest.approx(a, rel=1e-14)
    assert sec.neutral_axis == pytest.approx(b / a, rel=1e-14)
    assert sec.bending == pytest.approx(d - b**2 / a, rel=1e-10)


def test_wrong_number_of_temperatures_is_refused() -> None:
    cmap = curvature_map(bilayer(), 25.0, n_points=3)
    with pytest.raises(ValueError, match="expected 3"):
        cmap(np.zeros(5))
