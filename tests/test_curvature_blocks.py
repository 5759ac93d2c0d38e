"""The block-affine curvature map against the per-sample map it replaced and a brute force.

:meth:`plant.CurvatureMap.resultants` evaluates long (nodes, samples) inputs block by block:
where a node's temperatures in a block stay within one segment of its shrink table the
eigenstrain is affine there, and only blocks a knot falls inside are evaluated per sample.  The
references here are the previous implementation (np.interp at every sample, then the weighted
sums), kept below, and a scalar brute force (bisection in the table, plain Python sums).
"""

from __future__ import annotations

import bisect

import numpy as np
import pytest

from plant import Layer, ShrinkCurve, curvature_map
from plant.curvature import (
    CURVATURE_FLOOR,
    CurvatureMap,
    _blocked_resultants,
    curvature_from_resultants,
)

SHRINK = ShrinkCurve((25.0, 43.8315, 58.095, 84.1714, 100.0), (0.0, 0.0, 0.026, 0.1755, 0.24))
SAMPLES = 9001  # > 16 blocks of 512: the block path, with a shorter last block


def per_sample_resultants(cmap: CurvatureMap, temps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The previous resultants: eigenstrain by np.interp at every sample, Σ w ε and Σ w z ε."""
    rows = np.moveaxis(np.asarray(temps, dtype=float), -1, 0).reshape(cmap.z.size, -1)
    strain = np.empty(rows.shape)
    for k in range(cmap.z.size):
        layer = cmap.layers[int(cmap.layer_of_node[k])]
        s = np.zeros(rows.shape[1])
        if layer.shrink_strain is not None:
            c = layer.shrink_strain
            s = -np.interp(rows[k], c.temperature, c.strain)
        strain[k] = s + layer.thermal_expansion * (rows[k] - cmap.ambient)
    return cmap.weights @ strain, (cmap.weights * cmap.z) @ strain


def per_sample_reference(cmap: CurvatureMap, temps: np.ndarray) -> np.ndarray:
    """The previous map: the per-sample resultants, then (z_b N − M)/D_c."""
    n, m = per_sample_resultants(cmap, temps)
    return curvature_from_resultants(n, m, cmap.section).reshape(np.shape(temps)[:-1])


def brute_force(cmap: CurvatureMap, temps: np.ndarray) -> np.ndarray:
    """Scalar evaluation: bisection in each shrink table, Python sums over the nodes."""
    flat = np.asarray(temps, dtype=float).reshape(-1, cmap.z.size)
    out = np.empty(flat.shape[0])
    zb, d = cmap.section.neutral_axis, cmap.section.bending
    for j, sample in enumerate(flat.tolist()):
        n = m = 0.0
        for k, temp in enumerate(sample):
            layer = cmap.layers[int(cmap.layer_of_node[k])]
            eps = layer.thermal_expansion * (temp - cmap.ambient)
            if layer.shrink_strain is not None:
                xs, ys = layer.shrink_strain.temperature, layer.shrink_strain.strain
                if temp <= xs[0]:
                    shrink = ys[0]
                elif temp >= xs[-1]:
                    shrink = ys[-1]
                else:
                    i = bisect.bisect_right(xs, temp) - 1
                    shrink = ys[i] + (ys[i + 1] - ys[i]) * (temp - xs[i]) / (xs[i + 1] - xs[i])
                eps -= shrink
            w = float(cmap.weights[k])
            n += w * eps
            m += w * float(cmap.z[k]) * eps
        out[j] = (zb * n - m) / d
    return out.reshape(np.shape(temps)[:-1])


def assert_close(kappa: np.ndarray, expected: np.ndarray) -> None:
    """|Δκ| ≤ 1e-12 × max(|κ|, 1 1/m): relative where radii are scored."""
    scale = np.maximum(np.abs(expected), CURVATURE_FLOOR)
    np.testing.assert_array_less(np.abs(kappa - expected), 1e-12 * scale)


def bimorph(expansion: float = 0.0) -> tuple[Layer, Layer]:
    return (
        Layer("PI", 0.05e-3, 0.12, 7.75e-8, 2.5e9, thermal_expansion=expansion),
        Layer("LCE", 0.5e-3, 0.4, 1.54e-6, 0.5e6, shrink_strain=SHRINK),
    )


def pulsed_histories(z: np.ndarray, samples: int = SAMPLES) -> np.ndarray:
    """(nodes, samples) smooth heating and cooling across three knots of SHRINK [°C]."""
    t = np.linspace(0.0, 75.0, samples)
    depth = (z - z.min()) / max(float(np.ptp(z)), 1e-30)
    rise = 60.0 * (1.0 - 0.05 * depth[:, None]) * np.sin(np.pi * t / 75.0) ** 2
    return 25.5 + rise + 0.3 * np.sin(7.0 * t)[None, :]


@pytest.mark.parametrize("points", [1, 3, 8])
def test_pulsed_histories_match_per_sample_map_and_brute_force(points: int) -> None:
    cmap = curvature_map(bimorph(), 25.0, points)
    rows = pulsed_histories(cmap.z)
    assert (
        _blocked_resultants(cmap, rows, cmap._basis) is not None
    )  # the block path is the one tested
    kappa = cmap(rows.T)  # the (samples, nodes) transpose, as Plant.respond passes it
    assert_close(kappa, per_sample_reference(cmap, rows.T))
    assert_close(kappa, brute_force(cmap, rows.T))
    assert np.max(np.abs(kappa)) > 100.0  # the histories do bend the strip
    n, m = cmap.resultants(rows.T)  # the resultants themselves, same path
    n_ref, m_ref = per_sample_resultants(cmap, rows.T)
    np.testing.assert_allclose(n, n_ref, rtol=0, atol=1e-12 * np.max(np.abs(n_ref)))
    np.testing.assert_allclose(m, m_ref, rtol=0, atol=1e-12 * np.max(np.abs(m_ref)))


def test_two_active_layers_with_expansion_and_a_c_ordered_input() -> None:
    other = ShrinkCurve((30.0, 50.0, 70.0), (0.0, 0.05, 0.06))
    layers = (
        Layer("A", 0.2e-3, 0.4, 1.5e-6, 1e6, shrink_strain=other, thermal_expansion=2e-4),
        Layer("PI", 0.05e-3, 0.12, 7.75e-8, 2.5e9, thermal_expansion=1.7e-5),
        Layer("LCE", 0.5e-3, 0.4, 1.54e-6, 0.5e6, shrink_strain=SHRINK),
    )
    cmap = curvature_map(layers, 25.0, (3, 2, 4))
    temps = np.ascontiguousarray(pulsed_histories(cmap.z).T)  # (samples, nodes), C order
    rows = np.moveaxis(temps, -1, 0)
    assert _blocked_resultants(cmap, rows, cmap._basis) is not None
    kappa = cmap(temps)
    assert_close(kappa, per_sample_reference(cmap, temps))
    assert_close(kappa, brute_force(cmap, temps))


def test_knots_hit_exactly_clamped_ends_and_a_leading_shape() -> None:
    cmap = curvature_map(bimorph(1.7e-5), 25.0, 4)
    rows = pulsed_histories(cmap.z, 9000)
    rows[:, 100:700] = 43.8315  # sits on a knot for more than a block
    rows[:, 2000:2600] = 140.0  # above the table: clamped
    rows[:, 3000:3600] = -5.0  # below it
    rows[1, 5000:5600] = 84.1714
    assert _blocked_resultants(cmap, rows, cmap._basis) is not None
    temps = rows.T.reshape(3, 3000, cmap.z.size)
    kappa = cmap(temps)
    assert kappa.shape == (3, 3000)
    assert_close(kappa, per_sample_reference(cmap, temps))
    assert_close(kappa, brute_force(cmap, temps))


def test_non_finite_and_rough_inputs_take_the_per_sample_path() -> None:
    cmap = curvature_map(bimorph(), 25.0, 3)
    rows = pulsed_histories(cmap.z)
    rows[1, 4321] = np.nan
    assert _blocked_resultants(cmap, rows, cmap._basis) is None
    kappa = cmap(rows.T)
    assert np.isnan(kappa[4321]) and np.isfinite(np.delete(kappa, 4321)).all()
    assert_close(np.delete(kappa, 4321), np.delete(per_sample_reference(cmap, rows.T), 4321))
    rough = np.random.default_rng(3).uniform(0.0, 120.0, rows.shape)  # every block kinked
    assert _blocked_resultants(cmap, rough, cmap._basis) is None
    assert_close(cmap(rough.T), per_sample_reference(cmap, rough.T))


def test_below_the_onset_the_curvature_is_exactly_zero_on_long_inputs() -> None:
    cmap = curvature_map(bimorph(), 25.0, 3)
    rows = np.full((cmap.z.size, SAMPLES), 30.0)
    assert _blocked_resultants(cmap, rows, cmap._basis) is not None
    np.testing.assert_array_equal(cmap(rows.T), 0.0)


@pytest.mark.parametrize("chunk_bytes", [1, 3 * 8 * 8 * 512, 5 * 8 * 8 * 512 + 7])
def test_block_extremes_in_chunks(monkeypatch: pytest.MonkeyPatch, chunk_bytes: int) -> None:
    """Chunked block minima and maxima equal one reduction over all samples; the map follows."""
    from plant import curvature

    monkeypatch.setattr(curvature, "_EXTREMES_BYTES", chunk_bytes)
    cmap = curvature_map(bimorph(), 25.0, 8)
    rows = pulsed_histories(cmap.z)
    starts = np.arange(0, rows.shape[1], curvature._BLOCK)
    lo, hi = curvature._block_extremes(rows, starts)
    np.testing.assert_array_equal(lo, np.minimum.reduceat(rows, starts, axis=1))
    np.testing.assert_array_equal(hi, np.maximum.reduceat(rows, starts, axis=1))
    assert_close(cmap(rows.T), per_sample_reference(cmap, rows.T))
