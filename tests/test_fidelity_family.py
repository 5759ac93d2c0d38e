"""Honesty of the automatic fidelity's error estimate (plant.fidelity) on a scene family.

The family is that of experiments/family.py, checked against the reference solver, plus the
pieces of the radius bound.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import plant
from experiments import family
from plant import fidelity
from plant.modes import ThermalStack, modal_basis
from plant.response import modal_outputs
from plant.scene import Scene

# ---------------------------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------------------------


def _scene(name: str, dt: float, duration: float, **tolerance: float) -> Scene:
    base = plant.load_scene(name)
    tol = replace(base.simulation.tolerance, **tolerance)
    sim = replace(base.simulation, dt=dt, duration=duration, tolerance=tol)
    return plant.load_scene(plant.scene_to_dict(replace(base, simulation=sim)))


def _node_temperatures(p: plant.Plant, t: np.ndarray) -> np.ndarray:
    """Temperatures [°C] at the plant's curvature nodes, shape (samples, nodes)."""
    sc = p.scene
    starts, levels = plant.schedule_segments(sc.heater.schedule, float(t[-1]))
    nodes = p.layout.nodes
    feed = p.feedthrough[nodes] if p.static_correction else None
    rows = p.output_matrix[nodes]
    temps = modal_outputs(p.basis.rates, p.input_gains, rows, starts, levels, t, feed)
    return np.asarray(temps + sc.environment.ambient)


def _max_rel(k_true: np.ndarray, k_model: np.ndarray) -> float:
    _, err = family.errors_against(np.zeros_like(k_true), k_true, np.zeros_like(k_true), k_model)
    return err


# ---------------------------------------------------------------------------------------------
# pieces of the bound
# ---------------------------------------------------------------------------------------------


def test_switch_memory_matches_the_direct_sum() -> None:
    starts = np.array([0.0, 0.3, 0.31, 1.0, 2.5])
    levels = np.array([1.0, 0.2, 0.9, 0.0, 0.6])
    rates = np.array([0.0, 0.5, 30.0, 4e3])
    t = np.array([0.0, 0.1, 0.3, 0.3005, 0.31, 0.8, 1.0, 2.0, 2.5, 3.0, 40.0])
    got = fidelity.switch_memory(starts, levels, t, rates)
    jumps = np.abs(np.diff(np.concatenate([[0.0], levels])))
    want = np.zeros((t.size, rates.size))
    for s_k, j_k in zip(starts, jumps, strict=True):
        after = t > s_k  # a switch at exactly t does not count yet
        want[after] += j_k * np.exp(-np.outer(t[after] - s_k, rates))
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-250)  # e^{-600} stands for 0
    with pytest.raises(ValueError, match="rates"):
        fidelity.switch_memory(starts, levels, t, [-1.0])
    with pytest.raises(ValueError, match="equal-length"):
        fidelity.switch_memory(starts, levels[:-1], t, rates)


def test_node_error_terms_bound_the_node_errors() -> None:
    """|T_N − T_256| at every curvature node and sample ≤ Σ |terms| · S (printed, 1 ms)."""
    sc = _scene("paper-printed-pulsed", 1e-3, 26.0)
    t = sc.simulation.times
    pool = modal_basis(ThermalStack.from_scene(sc), 256)
    starts, levels = plant.schedule_segments(sc.heater.schedule, float(t[-1]))
    truth = _node_temperatures(plant.Plant.build(sc, 256, True, 4, basis=pool), t)
    small_pool = pool.truncate(32)
    for n in (1, 3, 6):
        small = plant.Plant.build(sc, n, True, 4, basis=pool)
        z = small.curvature.z
        modes, terms = fidelity.node_error_terms(small_pool, n, z, sc.heater_z, sc.heater.flux)
        memory = fidelity.switch_memory(starts, levels, t, small_pool.rates[modes])
        bound = memory @ np.abs(terms)
        err = np.abs(_node_temperatures(small, t) - truth)
        assert np.all(err <= bound + 1e-9), n
        assert terms[-1].min() >= 0.0  # the Cauchy–Schwarz remainder
    with pytest.raises(ValueError, match="n_modes"):
        fidelity.node_error_terms(pool, 0, [0.0], sc.heater_z, sc.heater.flux)
    with pytest.raises(ValueError, match="flux"):
        fidelity.node_error_terms(pool, 1, [0.0], sc.heater_z, -1.0)


@pytest.mark.parametrize("name", ["paper-printed-pulsed", "paper-calibrated-pulsed"])
def test_radius_bound_holds_against_500_modes_and_is_tight(name: str) -> None:
    sc = _scene(name, 1e-3, 26.0)
    t = sc.simulation.times
    pool = modal_basis(ThermalStack.from_scene(sc), 500)
    starts, levels = plant.schedule_segments(sc.heater.schedule, float(t[-1]))
    k_true = plant.Plant.build(sc, 500, True, 8, basis=pool).respond(starts, levels, t)
    for n in (2, 4, 8):
        p = plant.Plant.build(sc, n, True, 8, basis=pool)
        bound = fidelity.radius_error_bound(p, pool.truncate(32), starts, levels, t)
        actual = _max_rel(k_true["curvature"], p.respond(starts, levels, t)["curvature"])
        assert actual <= bound["radius_rel"] + 1e-12, (n, actual, bound)
        assert bound["radius_rel"] <= 3.0 * actual + 1e-6, (n, actual, bound)  # tight
        assert bound["samples_evaluated"] < t.size / 10  # only where it matters


def test_known_problem_printed_1ms_radius_estimate_is_no_longer_pessimistic() -> None:
    """The old estimate was 0.015 (15× the tolerance) where the actual error was 3.2e-5."""
    sc = _scene("paper-printed-pulsed", 1e-3, 75.0)
    est = plant.simulate(sc).info["estimated_error"]
    assert est["radius_rel"] <= sc.simulation.tolerance.radius
    assert est["radius_rel"] == pytest.approx(est["radius_rel_modal"] + est["quadrature_rel"])
    assert est["T_heater_K"] <= 0.5 * sc.simulation.tolerance.temperature


def test_a_tight_radius_tolerance_drives_the_mode_count_honestly() -> None:
    sc = _scene("paper-printed-pulsed", 1e-3, 26.0, temperature=1.0, radius=1e-4)
    res = plant.simulate(sc)
    n = res.info["n_modes"]
    assert "radius" in res.info["fidelity"]["n_modes"]
    truth = plant.simulate(sc, n_modes=256, quadrature_points=32)
    actual = _max_rel(truth.curvature, res.curvature)
    assert actual <= res.info["estimated_error"]["radius_rel"] <= sc.simulation.tolerance.radius
    fewer = plant.simulate(sc, n_modes=n - 1, quadrature_points=res.info["quadrature_points"])
    assert _max_rel(truth.curvature, fewer.curvature) > 0.5 * sc.simulation.tolerance.radius


def test_bad_input_raises() -> None:
    sc = plant.load_scene("paper-printed-pulsed")
    with pytest.raises(ValueError, match="n_modes"):
        plant.choose_fidelity(sc, n_modes=0)
    with pytest.raises(ValueError, match="quadrature_points"):
        plant.choose_fidelity(sc, quadrature_points=0)
    with pytest.raises(ValueError, match="times"):
        plant.choose_fidelity(sc, times=np.zeros(0))
    p = plant.Plant.build(sc, 4)
    with pytest.raises(ValueError, match="pool"):
        fidelity.radius_error_bound(p, p.basis.truncate(2), [0.0], [1.0], [1.0])
    with pytest.raises(ValueError, match="duration"):
        family.family_scenes(duration=-1.0)
    with pytest.raises(ValueError, match="spacing"):
        family.family_scenes(spacings=(0.0,))
    with pytest.raises(ValueError, match="slot"):
        family.pwm_schedule(10.0, slot=0.0)
    with pytest.raises(ValueError, match="variant"):
        family.family_scenes(variants=("no-such",))
    with pytest.raises(ValueError, match="factors"):
        family.truth_run(sc, (4, 4))
    with pytest.raises(ValueError, match="shape"):
        family.errors_against(np.zeros(2), np.zeros(2), np.zeros(3), np.zeros(3))


# ---------------------------------------------------------------------------------------------
# the family against the reference solver
# ---------------------------------------------------------------------------------------------


def test_family_members() -> None:
    members = family.family_scenes()
    assert len(members) == len(family.PRESETS) * len(family.VARIANTS) * 2
    by = {m.label: m.scene for m in members}
    for preset in family.PRESETS:
        base = plant.load_scene(preset)
        d_lce = base.layers[1].thickness
        thin = by[f"{preset}/thin-LCE/dt=1"]
        thick = by[f"{preset}/thick-LCE/dt=1"]
        assert thin.layers[1].thickness == pytest.approx(0.5 * d_lce)
        assert thick.layers[1].thickness == pytest.approx(2.0 * d_lce)
        assert by[f"{preset}/low-h/dt=1"].environment.h_top == pytest.approx(6.0)
        assert by[f"{preset}/high-h/dt=1"].environment.h_bottom == pytest.approx(24.0)
        pwm = by[f"{preset}/pwm/dt=0.001"]
        assert pwm.heater.schedule.period == pytest.approx(family.PWM_SLOT)
        assert pwm.heater.power == pytest.approx(family.PWM_POWER)
        assert (pwm.simulation.dt, pwm.simulation.duration) == (1e-3, 30.0)
        assert by[f"{preset}/base/dt=1"].simulation.duration == 75.0
        starts, _ = plant.schedule_segments(pwm.heater.schedule, 30.0)
        assert 400 < starts.size < 600  # on/off in every 0.1 s slot of the heating phases


def _check(row: family.FamilyRow) -> None:
    assert row.meets_tolerance, row
    assert row.act_T_K <= row.est_T_K + row.unc_T_K, row  # honest
    assert row.act_radius <= row.est_radius + row.unc_radius, row
    assert row.est_T_K <= 0.5 * row.tol_T_K and row.est_radius <= row.tol_radius
    assert row.min_modes is not None and row.min_quadrature is not None
    assert row.n_modes <= 2 * row.min_modes, row  # not much bigger than the smallest
    assert row.quadrature_points <= 2 * row.min_quadrature, row


_COARSE = family.family_scenes(variants=family.VARIANTS[:-1], spacings=(1.0,))


@pytest.mark.parametrize("member", _COARSE, ids=[m.label for m in _COARSE])
def test_family_at_1s_output_is_honest_and_not_oversized(member: family.FamilyScene) -> None:
    _check(family.evaluate_scene(member, repeats=1, time_reference=False))


def _fine_members() -> list[tuple[family.FamilyScene, tuple[int, int]]]:
    """Scenes at 1 ms output with the truth's refinements.

    Base and high-h scenes (12 s horizon: the first heating, whose onset sets
    the radius error) and fast PWM (3 s, 30 slots of 0.1 s), with the truth's refinements (the
    reference restarts at every PWM switch: its default mesh and 2x for those).
    """
    fine = (1e-3,)
    out = [
        (m, (2, 4))
        for m in family.family_scenes(
            variants=("base", "high-h"), spacings=fine, fine_duration=12.0
        )
    ]
    pwm = family.family_scenes(variants=("pwm",), spacings=fine, fine_duration=3.0)
    return out + [(m, (1, 2)) for m in pwm]


@pytest.mark.slow
def test_family_at_1ms_output_is_honest_and_not_oversized() -> None:
    rows = [
        family.evaluate_scene(m, truth_factors=factors, repeats=1, time_reference=False)
        for m, factors in _fine_members()
    ]
    text = family.format_table(rows)
    assert all(r.label in text for r in rows)
    for row in rows:
        _check(row)
