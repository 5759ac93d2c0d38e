"""Eigen-solution: closed forms, an independent finite-element eigenproblem, Sturm counting."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import eigh_tridiagonal
from scipy.optimize import brentq

from plant import SingularPlantError, ThermalStack, load_scene, modal_basis, modal_rates
from plant.modes import steady_profile


def slab(thickness, conductivity, diffusivity, h_bottom, h_top) -> ThermalStack:
    return ThermalStack(
        np.atleast_1d(thickness),
        np.atleast_1d(conductivity),
        np.atleast_1d(diffusivity),
        h_bottom,
        h_top,
    )


def roots_beta_tan_beta(biot: float, n: int) -> np.ndarray:
    """First n roots of β tan β = Bi (one in each ((j)π, (j+½)π)), by scalar brentq."""
    f = lambda b: b * np.sin(b) - biot * np.cos(b)  # noqa: E731 - avoids the poles of tan
    eps = 1e-14
    return np.array(
        [brentq(f, j * np.pi + eps, (j + 0.5) * np.pi, xtol=1e-300, rtol=1e-15) for j in range(n)]
    )


def roots_beta_cot_beta(biot: float, n: int) -> np.ndarray:
    """First n roots of −β cot β = Bi, one in each ((j+½)π, (j+1)π)."""
    f = lambda b: b * np.cos(b) + biot * np.sin(b)  # noqa: E731
    return np.array(
        [
            brentq(f, (j + 0.5) * np.pi, (j + 1) * np.pi - 1e-14, xtol=1e-300, rtol=1e-15)
            for j in range(n)
        ]
    )


# --- (a) closed forms ---------------------------------------------------------------------------


@pytest.mark.parametrize("biot", [1e-6, 0.01, 1.0, 37.0, 1e5])
def test_single_layer_insulated_bottom_matches_beta_tan_beta(biot: float) -> None:
    d, k, a = 2e-3, 0.3, 1e-7
    stack = slab(d, k, a, 0.0, biot * k / d)
    beta = np.sqrt(modal_rates(stack, 40) / a) * d
    np.testing.assert_allclose(beta, roots_beta_tan_beta(biot, 40), rtol=1e-12)


@pytest.mark.parametrize("biot", [0.05, 2.0, 300.0])
def test_symmetric_two_face_slab_interleaves_even_and_odd_roots(biot: float) -> None:
    # Slab of thickness 2L with equal h on both faces: even modes solve β tan β = Bi, odd modes
    # −β cot β = Bi, with β = λL and Bi = hL/k.
    half, k, a = 1e-3, 0.2, 5e-8
    stack = slab(2 * half, k, a, biot * k / half, biot * k / half)
    beta = np.sqrt(modal_rates(stack, 30) / a) * half
    expected = np.sort(
        np.concatenate([roots_beta_tan_beta(biot, 15), roots_beta_cot_beta(biot, 15)])
    )
    np.testing.assert_allclose(beta, expected, rtol=1e-12)


def test_layer_split_into_identical_sublayers_is_invisible() -> None:
    one = slab(1e-3, 0.5, 2e-7, 7.0, 40.0)
    four = slab([2e-4, 3e-4, 1e-4, 4e-4], [0.5] * 4, [2e-7] * 4, 7.0, 40.0)
    np.testing.assert_allclose(modal_rates(four, 60), modal_rates(one, 60), rtol=1e-12)


def test_paper_stack_published_rates_and_steady_temperature() -> None:
    scene = load_scene("paper-printed-constant")
    stack = ThermalStack.from_scene(scene)
    rates = modal_rates(stack, 3)
    # the acceptance numbers, 4 significant digits
    np.testing.assert_allclose(rates, [0.30142, 291.88, 1038.8], rtol=5e-5)
    # series resistances written out by hand: R_b = 1/h + d_PI/k_PI, R_t = 1/h + d_LCE/k_LCE
    r_b = 1 / 12.0 + 0.05e-3 / 0.12
    r_t = 1 / 12.0 + 0.5e-3 / 0.4
    q = 0.237 / 1.598e-4
    expected = 25.0 + q * r_b * r_t / (r_b + r_t)
    got = 25.0 + q * steady_profile(stack, 1, [scene.heater_z])[0]
    assert abs(got - 87.41) <= 0.01
    assert got == pytest.approx(expected, abs=1e-9)


def test_both_faces_insulated_is_reported_singular() -> None:
    with pytest.raises(SingularPlantError, match="singular"):
        slab([1e-3, 1e-3], [1.0, 2.0], [1e-7, 1e-6], 0.0, 0.0)


# --- (b) an independent discretisation ----------------------------------------------------------


def fe_rates(stack: ThermalStack, cells_per_layer: list[int], count: int) -> np.ndarray:
    """Lowest eigenvalues of linear finite elements with lumped capacity (symmetric form)."""
    edges = []
    owner = []
    for i, (d, n) in enumerate(zip(stack.thickness, cells_per_layer, strict=True)):
        edges.append(np.full(n, d / n))
        owner.append(np.full(n, i))
    h = np.concatenate(edges)
    lay = np.concatenate(owner)
    k = stack.conductivity[lay] / h  # conductance per cell
    c = stack.heat_capacity[lay] * h  # capacity per cell
    nodes = h.size + 1
    diag = np.zeros(nodes)
    diag[:-1] += k
    diag[1:] += k
    diag[0] += stack.h_bottom
    diag[-1] += stack.h_top
    mass = np.zeros(nodes)
    mass[:-1] += c / 2
    mass[1:] += c / 2
    s = 1 / np.sqrt(mass)
    off = -k * s[:-1] * s[1:]
    vals = eigh_tridiagonal(
        diag * s * s, off, select="i", select_range=(0, count - 1), eigvals_only=True
    )
    return vals


@pytest.mark.parametrize(
    "stack",
    [
        pytest.param(ThermalStack.from_scene(load_scene("paper-printed-constant")), id="paper"),
        pytest.param(
            slab([1e-4, 2e-3, 5e-5], [0.1, 2.0, 50.0], [1e-7, 1e-3, 1e-9], 10.0, 1e3),
            id="three-layer-contrast-1e6",
        ),
        pytest.param(
            slab([1e-6, 1e-2], [0.12, 0.4], [7.75e-8, 1.54e-6], 0.0, 12.0),
            id="thin-on-thick-insulated",
        ),
    ],
)
def test_rates_match_independent_finite_elements(stack: ThermalStack) -> None:
    count = 25
    rates = modal_rates(stack, count)
    # enough elements per half-wavelength of the highest compared mode in every layer
    lam_d = np.sqrt(rates[-1] / stack.diffusivity) * stack.thickness
    base = [int(max(8, 24 * ld / np.pi)) for ld in lam_d]
    coarse = fe_rates(stack, base, count)
    fine = fe_rates(stack, [2 * n for n in base], count)
    extrapolated = (4 * fine - coarse) / 3  # second-order Richardson
    np.testing.assert_allclose(rates, extrapolated, rtol=2e-5)


# --- (c) oscillation count, orthonormality, residuals at the extremes ---------------------------


def sign_changes_per_mode(basis, points_per_half_wave: int = 24) -> np.ndarray:
    stack = basis.stack
    edges = stack.boundaries
    z = []
    for i in range(stack.n_layers):
        n = int(points_per_half_wave * basis.wavenumbers[-1, i] * stack.thickness[i] / np.pi) + 8
        z.append(np.linspace(edges[i], edges[i + 1], n, endpoint=False)[1:])
    z = np.concatenate([*z, [edges[-1]]])
    values = basis.shapes(z)
    return np.sum(np.diff(np.sign(values), axis=0) != 0, axis=0)


def gauss_inner_products(basis, points: int = 64) -> np.ndarray:
    """Σ ∫ ρc Zm Zn dz by composite Gauss–Legendre quadrature (sub-intervals per half-wave)."""
    stack = basis.stack
    edges = stack.boundaries
    x, w = np.polynomial.legendre.leggauss(points)
    gram = np.zeros((basis.n_modes, basis.n_modes))
    for i in range(stack.n_layers):
        pieces = int(basis.wavenumbers[-1, i] * stack.thickness[i] / np.pi) + 1
        sub = np.linspace(edges[i], edges[i + 1], pieces + 1)
        half = np.diff(sub)[:, None] / 2
        zq = (sub[:-1, None] + half * (x[None, :] + 1)).ravel()
        wq = (half * w[None, :]).ravel() * stack.heat_capacity[i]
        # keep nodes strictly inside the layer so shapes() picks this layer's branch
        shapes = basis.shapes(zq)
        gram += (shapes * wq[:, None]).T @ shapes
    return gram


def transfer_residual(stack: ThermalStack, rates: np.ndarray) -> np.ndarray:
    """Top-face boundary residual from (θ, kθ') transfer matrices, scaled to O(1)."""
    res = []
    for mu in rates:
        theta, flux = 1.0, stack.h_bottom  # k θ' = h_b θ at z = 0
        for d, k, a in zip(stack.thickness, stack.conductivity, stack.diffusivity, strict=True):
            lam = np.sqrt(mu / a)
            c, s = np.cos(lam * d), np.sin(lam * d)
            theta, flux = theta * c + flux * s / (k * lam), -theta * k * lam * s + flux * c
            norm = np.hypot(theta * k * lam, flux)
            theta, flux = theta / norm, flux / norm  # rescale: only the direction matters
        k_top, lam_top = stack.conductivity[-1], np.sqrt(mu / stack.diffusivity[-1])
        res.append((flux + stack.h_top * theta) / np.hypot(k_top * lam_top, stack.h_top))
    return np.abs(np.array(res))


EXTREMES = [
    pytest.param(slab([1e-6, 1e-2], [500.0, 1e-3], [1e-3, 1e-9], 1e5, 0.0), id="contrast-1e6-h1e5"),
    pytest.param(slab([1e-2, 1e-6], [1e-3, 500.0], [1e-9, 1e-3], 0.0, 1e5), id="flipped"),
    pytest.param(slab([5e-5, 5e-4], [0.12, 0.4], [7.75e-8, 1.27e-4], 12.0, 12.0), id="paper"),
    pytest.param(
        slab(
            [1e-6, 3e-3, 2e-5, 1e-2, 4e-4, 1e-4],
            [0.1, 300.0, 1.0, 0.01, 20.0, 0.5],
            [1e-4, 1e-9, 1e-5, 1e-8, 1e-3, 1e-7],
            3.0,
            1e4,
        ),
        id="six-layers",
    ),
]


@pytest.mark.parametrize("stack", EXTREMES)
def test_extremes_500_modes_are_counted_orthonormal_and_solve_the_problem(stack) -> None:
    n = 500
    basis = modal_basis(stack, n)
    assert np.all(np.isfinite(basis.rates)) and np.all(np.isfinite(basis.coefficients))
    assert np.all(np.diff(basis.rates) > 0), "rates must be strictly increasing"
    # Sturm: each computed μ solves the problem and mode n has exactly n-1 sign changes, so the
    # list is exactly the first 500 eigenvalues, none missed or repeated
    assert np.max(transfer_residual(stack, basis.rates)) < 1e-9
    np.testing.assert_array_equal(sign_changes_per_mode(basis), np.arange(n))
    first = basis.truncate(60)
    gram = gauss_inner_products(first)
    np.testing.assert_allclose(gram, np.eye(60), atol=1e-9)


@pytest.mark.parametrize("n_layers", [2, 3, 4, 5, 6])
def test_random_stacks_every_layer_count(n_layers: int) -> None:
    rng = np.random.default_rng(n_layers)
    for _ in range(5):
        stack = slab(
            10 ** rng.uniform(-6, -2, n_layers),
            10 ** rng.uniform(-3, np.log10(500), n_layers),
            10 ** rng.uniform(-9, -3, n_layers),
            float(rng.choice([0.0, 10 ** rng.uniform(-1, 5)])),
            float(10 ** rng.uniform(-1, 5)),
        )
        basis = modal_basis(stack, 80)
        assert np.all(np.diff(basis.rates) > 0)
        assert np.max(transfer_residual(stack, basis.rates)) < 1e-9
        np.testing.assert_array_equal(sign_changes_per_mode(basis), np.arange(80))


def test_one_mode_and_truncate() -> None:
    stack = ThermalStack.from_scene(load_scene("paper-printed-constant"))
    one = modal_basis(stack, 1)
    many = modal_basis(stack, 10)
    assert one.rates[0] == pytest.approx(many.rates[0], rel=1e-14)
    np.testing.assert_allclose(many.truncate(1).shapes([1e-4]), one.shapes([1e-4]), rtol=1e-12)
    with pytest.raises(ValueError, match="n_modes"):
        modal_rates(stack, 0)


def test_modal_series_converges_to_exact_steady_profile() -> None:
    stack = ThermalStack.from_scene(load_scene("paper-printed-constant"))
    basis = modal_basis(stack, 400)
    z = np.linspace(0, stack.boundaries[-1], 37)
    zh = stack.boundaries[1]
    series = basis.shapes(z) @ (basis.shapes([zh])[0] / basis.rates)
    exact = steady_profile(stack, 1, z)
    # the series converges like 1/N at the source, faster elsewhere
    assert np.max(np.abs(series - exact)) < 2e-3 * np.max(exact)


@pytest.mark.parametrize("h", [1e-3, 1e-7, 1e-12])
def test_first_rate_keeps_relative_precision_at_tiny_biot(h: float) -> None:
    # one slab, insulated bottom: β tan β = Bi with Bi = h d / k tiny; the lumped limit
    # β² = Bi (1 − Bi/3 + ...) is the independent reference
    d, k, a = 2e-6, 500.0, 1e-3
    biot = h * d / k
    beta2 = biot * (1 - biot / 3 + 4 * biot**2 / 45)
    for n in (1, 16):
        mu1 = modal_rates(slab(d, k, a, 0.0, h), n)[0]
        assert mu1 == pytest.approx(beta2 * a / d**2, rel=1e-14)


def test_angle_from_kept_stack_constants_is_the_plain_expression() -> None:
    # modal_rates keeps the stack's constants of the Prüfer angle for its whole root search;
    # the angle must be the plain expression's, bit for bit (the roots then are too)
    from plant.modes import _angle_of, _AngleTerms, _co_remap, _contact_co_remap

    rng = np.random.default_rng(4)
    for n_layers in (1, 2, 3):
        for contact in (False, True):
            stack = ThermalStack(
                thickness=10 ** rng.uniform(-5, -3, n_layers),
                conductivity=10 ** rng.uniform(-1, 1, n_layers),
                diffusivity=10 ** rng.uniform(-7, -5, n_layers),
                h_bottom=float(10 ** rng.uniform(-1, 3)),
                h_top=float(10 ** rng.uniform(-1, 3)),
                contact_resistance=np.full(n_layers - 1, 1e-4 if contact else 0.0),
            )
            s = 10 ** rng.uniform(0, 4, 64)
            k, a, d = stack.conductivity, stack.diffusivity, stack.thickness
            eff = k / np.sqrt(a)
            chi = -np.arctan2(stack.h_bottom, k[0] * s / np.sqrt(a[0]))
            for i in range(n_layers):
                chi = chi + s * d[i] / np.sqrt(a[i])
                ratio = float(eff[i + 1] / eff[i]) if i < n_layers - 1 else 0.0
                if i < n_layers - 1 and contact:
                    chi = _contact_co_remap(chi, ratio, eff[i + 1] * s * 1e-4)
                elif i < n_layers - 1:
                    chi = _co_remap(chi, ratio)
            plain = chi - np.arctan2(stack.h_top, k[-1] * s / np.sqrt(a[-1]))
            assert np.array_equal(_angle_of(_AngleTerms.of(stack), s), plain)
