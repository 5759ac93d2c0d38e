"""The condensed Gauss–Newton SQP against the multiple-shooting IPOPT problem (independent path)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import plant
from controllers import GaitSpec
from controllers.condensed_qp import N_SLACKS, CondensedModel, GaussNewtonSQP
from controllers.ocp import SLACK_NAMES, DutyOCP, OCPModel, SolverSettings

TIGHT = {"method": "ipopt", "tol": 1e-10, "acceptable_tol": 1e-10, "max_iter": 3000}


@pytest.fixture(scope="module")
def scene() -> plant.Scene:
    return plant.load_scene("gait-default")


@pytest.fixture(scope="module")
def om(scene) -> OCPModel:
    return OCPModel.from_plant(SolverSettings().reduced_plant(scene))


def _pair(om, n, *, periodic, continuous=False, settings=None):
    """The same OCP twice: the SQP (default) and a tightly converged IPOPT."""
    base = settings or SolverSettings()
    kw = {"periodic": periodic, "power_scale": 0.4, "continuous": continuous}
    sqp = DutyOCP(om, n, 0.5, settings=base, **kw)
    tight = DutyOCP(om, n, 0.5, settings=dataclasses.replace(base, **TIGHT), **kw)
    return sqp, tight


def _shooting_outputs(ocp, duty, x0, p_max):
    """Curvature and heater T of ``duty`` through the IPOPT problem's own CasADi evaluation."""
    ocp._build_nlp()
    params = ocp.parameters(p_max=p_max, kappa_band=(30.0, 240.0), t_limit=120.0, x0=x0)
    w = ocp.initial_guess(duty, None if ocp.periodic else x0, p_max)
    kappa, t_heat, x_start = ocp._eval(w, params)
    return params, kappa.full().ravel(), t_heat.full().ravel(), x_start.full().ravel()


@pytest.mark.parametrize(("periodic", "continuous"), [(False, False), (True, False), (False, True)])
def test_condensed_outputs_match_the_multiple_shooting_model(om, periodic, continuous) -> None:
    # states from the numpy slot recursion (initial_guess), outputs from the CasADi expressions
    ocp = DutyOCP(om, 10, 0.5, periodic=periodic, power_scale=0.4, continuous=continuous)
    rng = np.random.default_rng(3)
    duty = rng.uniform(0.0, 1.0, 10)
    x0 = rng.uniform(0.0, 1.0, om.n) * om.gain / om.rates * 0.3
    params, kappa, t_heat, x_start = _shooting_outputs(ocp, duty, x0, 0.37)
    ev = CondensedModel(ocp).evaluate(duty, params)
    np.testing.assert_allclose(ev["kappa"], kappa, rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(ev["t_heat"], t_heat, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(ev["states"][0], x_start, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize(("periodic", "continuous"), [(False, False), (True, False), (False, True)])
def test_condensed_jacobians_match_central_differences(om, periodic, continuous) -> None:
    ocp = DutyOCP(om, 8, 0.5, periodic=periodic, power_scale=0.4, continuous=continuous)
    model = CondensedModel(ocp)
    rng = np.random.default_rng(5)
    duty = rng.uniform(0.1, 0.9, 8)
    params = ocp.parameters(p_max=0.4, kappa_band=(30.0, 240.0), t_limit=120.0, x0=np.zeros(om.n))
    ev = model.evaluate(duty, params)
    h = 1e-6
    for j in range(8):
        step = np.eye(8)[j] * h
        up, down = (
            model.evaluate(duty + step, params, False),
            model.evaluate(duty - step, params, False),
        )
        fd_k = (up["kappa"] - down["kappa"]) / (2 * h)
        fd_t = (up["t_heat"] - down["t_heat"]) / (2 * h)
        np.testing.assert_allclose(
            ev["dkappa"][:, j], fd_k, rtol=1e-5, atol=1e-5 * np.abs(fd_k).max()
        )
        np.testing.assert_allclose(ev["dt_heat"][:, j], fd_t, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("periodic", [False, True])
def test_lagrangian_curvature_matches_differences_of_the_jacobians(om, periodic) -> None:
    # Σ c_s ∇²κ_s + Σ λ_k ∇²T_k against central differences of Σ c_s ∇κ_s + Σ λ_k ∇T_k
    ocp = DutyOCP(om, 8, 0.5, periodic=periodic, power_scale=0.4)
    gn = GaussNewtonSQP(ocp)
    rng = np.random.default_rng(7)
    duty = rng.uniform(0.1, 0.9, 8)
    weight, lam_t = rng.normal(size=16), rng.uniform(0.0, 1.0, 8)
    params = ocp.parameters(p_max=0.4, kappa_band=(30.0, 240.0), t_limit=120.0, x0=np.zeros(om.n))

    def gradient(d):
        ev = gn.model.evaluate(d, params)
        return weight @ ev["dkappa"] + lam_t @ ev["dt_heat"]

    curv = gn.lagrangian_curvature(gn.model.evaluate(duty, params), weight, lam_t)
    h = 1e-5
    fd = np.array([(gradient(duty + h * e) - gradient(duty - h * e)) / (2 * h) for e in np.eye(8)])
    np.testing.assert_allclose(curv, fd, rtol=1e-4, atol=1e-6 * np.abs(fd).max())


def _without_slacks(sol) -> float:
    return sol.objective - SolverSettings().slack_weight * sum(sol.slacks.values())


def _mpc_problems(ocp, om, spec):
    """Horizon problems like the MPC's: from a warm orbit state, tracking, band, reach, mask."""
    n = ocp.n_slots
    lo, hi = spec.require_band()
    ref_duty = np.r_[np.full(4, 1.0), np.zeros(4), np.full(n - 8, 0.32)]
    eq = om.gain / om.rates * spec.power_max
    rng = np.random.default_rng(11)
    problems = []
    for case in range(4):
        x0 = eq * (0.25 + 0.1 * case) * rng.uniform(0.9, 1.1, om.n)
        _, kappa_ref, _, _ = _shooting_outputs(ocp, np.roll(ref_duty, case), x0, spec.power_max)
        mask = (np.arange(2 * n) >= 4 * (case % 2)).astype(float)
        reach = {"small_rows": [6], "small_targets": [float(kappa_ref[6])]} if case >= 2 else {}
        params = ocp.parameters(
            **reach, p_max=spec.power_max, kappa_band=(1e3 / hi, 1e3 / lo),
            t_limit=math.inf if case == 3 else spec.temperature_limit - 0.2, x0=x0, mask=mask,
            kappa_ref=kappa_ref, w_track=1.0, w_energy=0.02, d_prev=0.3,
        )  # fmt: skip
        problems.append((params, ocp.initial_guess(np.roll(ref_duty, case + 1), x0, 0.4)))
    return problems


def test_sqp_plans_match_a_tight_ipopt_solve(scene, om) -> None:
    # the MPC's horizon problems: the SQP lands on the tight optimum, closer than IPOPT at the
    # MPC's own tolerance (1e-6)
    spec = GaitSpec.from_scene(scene)
    mpc_solver = SolverSettings(max_iter=60, tol=1e-6, acceptable_tol=1e-4)
    sqp, tight = _pair(om, 12, periodic=False, settings=mpc_solver)
    loose = DutyOCP(om, 12, 0.5, periodic=False, power_scale=0.4,
                    settings=dataclasses.replace(mpc_solver, method="ipopt"))  # fmt: skip
    err_sqp, err_loose = [], []
    for params, guess in _mpc_problems(sqp, om, spec):
        ref = tight.solve(params, guess)
        sol = sqp.solve(params, guess)
        assert ref.success and sol.success
        assert sol.stats["solver"] == "gauss-newton" and "fallback" not in sol.stats
        err_sqp.append(np.max(np.abs(sol.duty - ref.duty)))
        err_loose.append(np.max(np.abs(loose.solve(params, guess).duty - ref.duty)))
        # IPOPT relaxes the slacks' bounds by about 1e-8 (x 1e3 weight): compare without them
        assert _without_slacks(sol) == pytest.approx(_without_slacks(ref), rel=1e-6, abs=1e-8)
        np.testing.assert_allclose(sol.kappa, ref.kappa, rtol=1e-4)
    assert max(err_sqp) <= 1e-4
    assert max(err_sqp) <= max(err_loose)


@pytest.mark.parametrize("continuous", [False, True])
def test_periodic_sqp_matches_tight_ipopt(scene, om, continuous) -> None:
    # the periodic gait problem (free x0, x_N = x0): energy objective, edge reach constraints
    spec = GaitSpec.from_scene(scene)
    lo, hi = spec.require_band()
    n = 30
    sqp, tight = _pair(om, n, periodic=True, continuous=continuous)
    params = sqp.parameters(
        p_max=0.4, kappa_band=(1e3 / (hi * 0.999), 1e3 / (lo * 1.001)), t_limit=119.9,
        small_rows=[16], small_targets=[1e3 / (lo * 1.004)], large_rows=[2 * n - 1],
        large_targets=[1e3 / (hi * 0.996)],
    )  # fmt: skip
    guess = sqp.initial_guess(np.where(np.arange(n) < 0.7 * n, 0.6, 0.0), None, 0.4)
    ref, sol = tight.solve(params, guess), sqp.solve(params, guess)
    assert ref.success and sol.success, (ref.status, sol.status)
    assert sol.stats["solver"] == "gauss-newton"
    np.testing.assert_allclose(sol.duty, ref.duty, atol=1e-4)
    np.testing.assert_allclose(sol.x0, ref.x0, rtol=1e-4, atol=1e-6)


def test_unknown_method_is_rejected(om) -> None:
    assert N_SLACKS == len(SLACK_NAMES)
    with pytest.raises(ValueError, match=r"method.*'osqp'"):
        SolverSettings(method="osqp")


def test_blas_runs_single_threaded_inside_the_sqp_and_is_restored() -> None:
    from controllers.condensed_qp import _blas_thread_controls, _one_blas_thread

    controls = _blas_thread_controls()
    before = [get() for get, _ in controls]
    with _one_blas_thread():
        assert all(get() == 1 for get, _ in controls)
    assert [get() for get, _ in controls] == before
