"""The quadrature check's split reference (plant.quadrature_reference) against brute force.

Brute force here: the curvature integral over each active layer by ``scipy.integrate.quad``
with the knot crossings (found by bisection on a dense grid) as breakpoints, of the exact
profile — a given polynomial, or the N-mode model's own profile evaluated at any height from
its mode shapes, steady and base profiles.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq

import plant
from plant import quadrature_check
from plant.curvature import curvature_map, eigenstrain
from plant.drive import HeaterSegments
from plant.modes import base_profile, steady_profile
from plant.quadrature_check import SPLIT_POINTS, PoolNodes, QuadratureCheck
from plant.quadrature_reference import split_reference
from plant.scene import Layer, ShrinkCurve

SCENE = "paper-calibrated-pulsed"


def _brute(layers: tuple[Layer, ...], ambient: float, profile: Any, knots_of: Any) -> float:
    """κ [1/m] of ``profile(i, z)`` (layer i, heights z [m] → [°C]) by quad between crossings."""
    cmap = curvature_map(layers, ambient, 4)
    sec = cmap.section
    edges = np.concatenate([[0.0], np.cumsum([layer.thickness for layer in layers])])
    total = 0.0
    for i, layer in enumerate(layers):
        if not layer.is_active:
            continue
        a, b = float(edges[i]), float(edges[i + 1])
        breaks: list[float] = []
        z = np.linspace(a, b, 4001)
        temps = profile(i, z)
        for knot in knots_of(layer):
            g = temps - knot
            for j in np.flatnonzero(np.signbit(g[:-1]) != np.signbit(g[1:])):

                def gap(x: float, i: int = i, knot: float = knot) -> float:
                    return float(profile(i, np.array([x]))[0]) - knot

                breaks.append(brentq(gap, z[j], z[j + 1], xtol=1e-22, rtol=1e-15))

        def integrand(x: float, i: int = i, layer: Layer = layer) -> float:
            strain = eigenstrain(layer, profile(i, np.array([x])), ambient)[0]
            return float(layer.modulus * strain * (sec.neutral_axis - x) / sec.bending)

        pts = sorted(breaks)
        for lo, hi in zip([a, *pts], [*pts, b], strict=True):
            if hi > lo:
                total += quad(integrand, lo, hi, epsabs=0.0, epsrel=1e-13, limit=200)[0]
    return total


def _double_crossing(layers: tuple[Layer, ...], profile: Any, q: int, edges: Any) -> bool:
    """Whether a profile crosses one knot twice between neighbouring Gauss points (or ends)."""
    x = np.polynomial.legendre.leggauss(q)[0]
    grid = np.concatenate([[-1.0], x, [1.0]])
    fine = np.linspace(-1.0, 1.0, 20001)
    for i, layer in enumerate(layers):
        if not layer.is_active:
            continue
        temps = profile(i, edges[i] + 0.5 * (fine + 1.0) * layer.thickness)
        for knot in _knots(layer):
            g = temps - knot
            change = np.flatnonzero(np.signbit(g[:-1]) != np.signbit(g[1:]))
            cells = np.searchsorted(grid, fine[change])
            if np.unique(cells).size < cells.size:
                return True
    return False


def _knots(layer: Layer) -> list[float]:
    return [] if layer.shrink_strain is None else list(layer.shrink_strain.temperature)


def test_exact_for_polynomial_profiles_crossing_knots_several_times() -> None:
    """A profile of degree < q is its own interpolant: the split integral is exact."""
    curve = ShrinkCurve((30.0, 40.0, 45.0, 60.0), (0.0, 0.02, 0.05, 0.06))
    layers = (
        Layer("a", 3e-4, 0.3, 1e-7, 2e6, curve, thermal_expansion=2e-4),
        Layer("p", 1e-4, 0.2, 1e-7, 3e9),
        Layer("b", 2e-4, 0.3, 1e-7, 1e6, ShrinkCurve((35.0, 50.0), (0.0, 0.1))),
    )
    ambient = 25.0
    rng = np.random.default_rng(3)
    q = 12
    cmap = curvature_map(layers, ambient, q)
    edges = np.concatenate([[0.0], np.cumsum([layer.thickness for layer in layers])])
    checked = 0
    for trial in range(10):
        # up to degree q − 1 in the layer coordinate, wiggling across several knots
        coeffs = {i: rng.normal(0.0, 8.0, q) / (1.0 + np.arange(q)) ** 0.5 for i in (0, 2)}
        centre = {0: 42.0 + trial, 2: 40.0 + 2 * trial}

        def profile(i: int, z: np.ndarray, coeffs: Any = coeffs, centre: Any = centre) -> Any:
            x = 2.0 * (z - edges[i]) / layers[i].thickness - 1.0
            return centre[i] + np.polynomial.legendre.legval(x, coeffs[i])

        if _double_crossing(layers, profile, q, edges):
            continue  # two roots of T − T_k between neighbouring Gauss points are not seen
        checked += 1
        rows = np.concatenate([profile(i, cmap.z[cmap.layer_of_node == i]) for i in (0, 2)])
        out = split_reference(cmap, rows[:, None])
        assert out is not None
        kappa, allowance = out
        expected = _brute(layers, ambient, profile, _knots)
        assert abs(kappa[0] - expected) <= 1e-11 * max(abs(expected), 1.0)
        # a degree-(q − 1) profile has no T − T_q, but its last coefficients are not 0
        assert allowance[0] > 0.0
    assert checked >= 8


def test_plain_gauss_is_what_it_replaces_without_knots() -> None:
    """No knot inside the layer: the split reference is the q-point Gauss sum itself."""
    layer = Layer("lce", 5e-4, 0.4, 1e-6, 5e5, ShrinkCurve((20.0, 200.0), (0.0, 0.3)))
    layers = (Layer("pi", 5e-5, 0.1, 1e-7, 2.5e9), layer)
    cmap = curvature_map(layers, 25.0, 16)
    z = cmap.z
    rows = np.stack([40.0 + 1e3 * z + 4e5 * z**2, 60.0 - 3e3 * z], axis=1)
    out = split_reference(cmap, rows)
    assert out is not None
    np.testing.assert_allclose(out[0], cmap(rows.T), rtol=1e-13)


def test_non_finite_temperatures_are_left_to_plain_gauss() -> None:
    sc = plant.load_scene(SCENE)
    cmap = curvature_map(sc.layers, sc.environment.ambient, 16)
    rows = np.full((cmap.z.size, 3), 50.0)
    rows[2, 1] = np.nan
    assert split_reference(cmap, rows) is None


@pytest.fixture(scope="module")
def recorded() -> list[tuple[QuadratureCheck, Any]]:
    """The quadrature check's sample sets of the calibrated scene at 1 ms output."""
    got: list[tuple[QuadratureCheck, Any]] = []
    original = quadrature_check._Samples.__init__

    def record(
        self: Any, owner: QuadratureCheck, times: np.ndarray, steady: bool, **known: Any
    ) -> None:
        original(self, owner, times, steady, **known)
        got.append((owner, self))

    quadrature_check._Samples.__init__ = record  # type: ignore[method-assign]
    try:
        plant.clear_fidelity_cache()
        sc = plant.load_scene(SCENE)
        plant.simulate(sc, times=np.linspace(0.0, 75.0, 75_001))
    finally:
        quadrature_check._Samples.__init__ = original  # type: ignore[method-assign]
    return got


def _profile_of(owner: QuadratureCheck, column: np.ndarray) -> Any:
    """The N-mode model's temperature [°C] at any heights of one sample (design column)."""
    sc, pool = owner.scene, owner.pool
    gauss = owner.nodes_of(SPLIT_POINTS)

    def profile(i: int, z: np.ndarray) -> np.ndarray:
        nodes = PoolNodes(
            gauss.cmap,
            pool.shapes(z),
            steady_profile(pool.stack, sc.heater.interface, z) * sc.heater.flux,
            base_profile(pool.stack, sc.environment.face_ambients, z),
            None,
            gauss.x0,
            gauss.u_before,
        )
        check = QuadratureCheck(
            sc,
            pool,
            owner.correction,
            owner.sorted_t,
            owner.basis.n_modes,
            HeaterSegments(owner.starts, owner.levels, float(owner.sorted_t[-1])),
            node_data=lambda points: nodes,
        )
        return np.asarray(check.columns(-1) @ column)

    return profile


def test_reference_on_the_scene_against_quad(recorded: list[tuple[QuadratureCheck, Any]]) -> None:
    """On the check's own samples (knot crossings included) the split reference is ~exact.

    The 64-point Gauss reference it replaces is off by up to 4e-5 relative there.
    """
    sc = plant.load_scene(SCENE)
    assert sc.initial is None  # _profile_of builds the profile without an initial state
    owner, samples = recorded[0]
    cmap = owner.nodes_of(SPLIT_POINTS).cmap
    rows = owner.columns(SPLIT_POINTS) @ samples.design
    lce = cmap.layer_of_node == 1
    knots = np.asarray(sc.layers[1].shrink_strain.temperature)
    lo, hi = rows[lce].min(axis=0), rows[lce].max(axis=0)
    crossing = np.flatnonzero(np.any((lo[:, None] < knots) & (knots < hi[:, None]), axis=1))
    plain = np.setdiff1d(np.arange(rows.shape[1]), crossing)
    assert crossing.size >= 10
    picked = np.concatenate([crossing[:: max(crossing.size // 12, 1)], plain[:: plain.size // 4]])
    worst_new = worst_old = 0.0
    for j in picked:
        exact = _brute(
            sc.layers, sc.environment.ambient, _profile_of(owner, samples.design[:, j]), _knots
        )
        scale = max(abs(exact), 1.0)
        err = abs(samples.reference[j] - exact)
        # its own error estimate covers it, up to rounding (the brute force is good to 1e-13)
        assert err <= samples.allowance[j] + 1e-12 * scale
        worst_new = max(worst_new, err / scale)
        worst_old = max(worst_old, abs(samples.kappa(64)[j] - exact) / scale)
    assert worst_new <= 1e-9
    assert worst_old > 1e3 * worst_new  # the 64-point reference it replaces was much further off


def test_a_kinked_profile_gets_a_large_error_estimate() -> None:
    """A profile that is not smooth inside the layer: the estimate sends the check back to Gauss.

    Its interpolant's last Legendre coefficients stay large, so the estimate exceeds the 1e-6
    relative above which :class:`plant.quadrature_check.QuadratureCheck` uses 64 points, while a
    smooth profile of the same range stays far below it.
    """
    sc = plant.load_scene(SCENE)
    cmap = curvature_map(sc.layers, sc.environment.ambient, SPLIT_POINTS)
    lce = cmap.layer_of_node == 1
    x = 2.0 * (cmap.z[lce] - sc.layers[0].thickness) / sc.layers[1].thickness - 1.0
    kinked = 60.0 + 3.0 * np.abs(x - 0.1)
    smooth = 60.0 + 3.0 * np.cos(1.5 * (x - 0.1))
    out = split_reference(cmap, np.stack([kinked, smooth], axis=1))
    assert out is not None
    kappa, allowance = out
    rel = allowance / np.maximum(np.abs(kappa), 1.0)
    assert rel[0] > 1e-6
    assert rel[1] < 1e-10
