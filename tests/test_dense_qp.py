"""The zero-copy qpOASES QP and the SQP's predicted stop (issue 12, item 4: a millisecond MPC)."""

from __future__ import annotations

import dataclasses
import pickle

import numpy as np
import pytest

import plant
from controllers import GaitSpec
from controllers.dense_qp import DenseQP
from controllers.mpc import MPCSettings
from controllers.ocp import DutyOCP, OCPModel, SolverSettings

TIGHT = {"method": "ipopt", "tol": 1e-10, "acceptable_tol": 1e-10, "max_iter": 3000}


def _random_qp(rng: np.random.Generator, n: int = 7, m: int = 5) -> dict[str, np.ndarray]:
    root = rng.normal(size=(n, n))
    return {
        "h": root @ root.T + 0.1 * np.eye(n),
        "g": rng.normal(size=n),
        "a": rng.normal(size=(m, n)),
        "lba": np.full(m, -np.inf),
        "uba": rng.uniform(-0.5, 0.5, m),
        "lbx": np.full(n, -1.0),
        "ubx": np.full(n, 1.0),
    }


def _fill(qp: DenseQP, data: dict[str, np.ndarray]) -> None:
    for key, value in data.items():
        getattr(qp, key)[...] = value


def test_dense_qp_meets_the_kkt_conditions_and_matches_the_plain_call() -> None:
    import casadi as ca

    rng = np.random.default_rng(1)
    data = _random_qp(rng)
    n, m = data["a"].shape[1], data["a"].shape[0]
    qp = DenseQP(n, m)
    plain = ca.conic(
        "plain", "qpoases", {"h": ca.Sparsity.dense(n, n), "a": ca.Sparsity.dense(m, n)},
        {"printLevel": "none", "error_on_fail": False},
    )  # fmt: skip
    for _ in range(3):  # repeated solves: hot starts from the previous working set
        data = _random_qp(rng)
        _fill(qp, data)
        ok, status = qp.solve()
        assert ok, status
        x, lam_a, lam_x = qp.x.copy(), qp.lam_a.copy(), qp.lam_x.copy()
        # KKT, computed here: stationarity, feasibility, complementarity (CasADi's signs)
        stat = data["h"] @ x + data["g"] + data["a"].T @ lam_a + lam_x
        assert np.max(np.abs(stat)) < 1e-9
        rows = data["a"] @ x
        assert np.all(rows <= data["uba"] + 1e-9) and np.all(np.abs(x) <= 1.0 + 1e-12)
        assert np.all(lam_a >= -1e-12)
        assert np.max(np.abs(lam_a * (rows - data["uba"]))) < 1e-9
        # the ordinary call (numpy -> DM conversion) gives the same solution
        sol = plain(**data)
        np.testing.assert_allclose(np.asarray(sol["x"]).ravel(), x, atol=1e-10)


def test_dense_qp_reports_an_infeasible_problem() -> None:
    qp = DenseQP(2, 1)
    _fill(qp, {"h": np.eye(2), "g": np.zeros(2), "a": np.ones((1, 2)), "lba": [3.0],
               "uba": [3.0], "lbx": np.zeros(2), "ubx": np.ones(2)})  # fmt: skip
    ok, status = qp.solve()
    assert not ok and "infeasib" in status.lower()


def test_dense_qp_survives_pickling() -> None:
    rng = np.random.default_rng(4)
    data = _random_qp(rng)
    qp = DenseQP(7, 5)
    _fill(qp, data)
    assert qp.solve()[0]
    x = qp.x.copy()
    again = pickle.loads(pickle.dumps(qp))
    np.testing.assert_array_equal(again.h, data["h"])
    assert again.solve()[0]
    np.testing.assert_allclose(again.x, x, atol=1e-12)


@pytest.fixture(scope="module")
def scene() -> plant.Scene:
    return plant.load_scene("gait-default")


def _problems(ocp: DutyOCP, spec: GaitSpec) -> list[tuple[np.ndarray, np.ndarray]]:
    """MPC-like horizon problems: warm state, band (masked for a start-up), reach, tracking."""
    om, n = ocp.om, ocp.n_slots
    lo, hi = spec.require_band()
    eq = om.gain / om.rates * spec.power_max
    ref_duty = np.r_[np.full(3, 1.0), np.zeros(3), np.full(n - 6, 0.3)]
    rng = np.random.default_rng(2)
    out = []
    for case in range(4):
        x0 = eq * (0.3 + 0.05 * case) * rng.uniform(0.9, 1.1, om.n)
        ref = ocp.solve(
            ocp.parameters(p_max=spec.power_max, kappa_band=(1e3 / hi, 1e3 / lo), t_limit=1e3,
                           x0=x0, mask=np.zeros(2 * n), w_track=0.0, w_energy=1.0),
            ocp.initial_guess(np.roll(ref_duty, case), x0, spec.power_max),
        ).kappa  # fmt: skip
        params = ocp.parameters(
            p_max=spec.power_max, kappa_band=(1e3 / hi, 1e3 / lo), x0=x0,
            t_limit=spec.temperature_limit - 0.2, mask=(np.arange(2 * n) >= 2 * case) * 1.0,
            small_rows=[4], small_targets=[float(ref[4]) * 1.01], kappa_ref=ref * 1.02,
            w_track=1.0, w_energy=0.02, d_prev=0.3,
        )  # fmt: skip
        out.append((params, ocp.initial_guess(np.roll(ref_duty, case + 1), x0, spec.power_max)))
    return out


def test_predicted_stop_lands_where_the_strict_stop_does(scene) -> None:
    # the MPC's solver (predicted stop on) against the strict stop and a tight IPOPT solve
    spec = GaitSpec.from_scene(scene)
    mpc_solver = MPCSettings().solver
    assert mpc_solver.gn_predicted_stop and not SolverSettings().gn_predicted_stop
    om = OCPModel.from_plant(mpc_solver.reduced_plant(scene))

    def ocp(settings: SolverSettings) -> DutyOCP:
        return DutyOCP(om, 12, spec.slot, periodic=False, settings=settings, power_scale=0.4)

    fast = ocp(mpc_solver)
    strict = ocp(dataclasses.replace(mpc_solver, gn_predicted_stop=False))
    tight = ocp(dataclasses.replace(mpc_solver, **TIGHT))
    saved = 0
    for params, guess in _problems(strict, spec):
        a, b = fast.solve(params, guess), strict.solve(params, guess)
        ref = tight.solve(params, guess)
        assert a.success and b.success and ref.success
        assert a.stats["solver"] == "gauss-newton" and "fallback" not in a.stats
        assert np.max(np.abs(a.duty - b.duty)) <= 1e-6
        assert np.max(np.abs(a.duty - ref.duty)) <= 1e-4
        assert a.iterations <= b.iterations
        saved += b.iterations - a.iterations
    assert saved >= 1  # the confirming QP is skipped at least once


def test_the_sqp_pickles_with_its_qp_and_solves_the_same_after(scene) -> None:
    spec = GaitSpec.from_scene(scene)
    settings = MPCSettings().solver
    om = OCPModel.from_plant(settings.reduced_plant(scene))
    ocp = DutyOCP(om, 12, spec.slot, periodic=False, settings=settings, power_scale=0.4)
    params, guess = _problems(ocp, spec)[1]
    first = ocp.solve(params, guess)
    again = pickle.loads(pickle.dumps(ocp))
    second = again.solve(params, guess)
    assert first.success and second.success and second.stats["solver"] == "gauss-newton"
    np.testing.assert_allclose(second.duty, first.duty, atol=1e-9)


@pytest.mark.slow
def test_no_ipopt_fallback_on_the_leaky_strip(scene) -> None:
    # h x1.25, 3 + 12 cycles: main's SQP fell back to IPOPT 3 times here, rejecting every step
    # near the optimum on round-off of rows that hold (times the merit's penalty, about 1e3)
    from controllers.mpc import design_mpc
    from experiments.gait_regulation import CASES, run_case

    ctl = design_mpc(scene)
    overrides, sensor = CASES["h x1.25"]
    run_case(scene, ctl, overrides, sensor, cycles=12)
    assert ctl.info["failures"] == 0
    assert ctl.info["ipopt_fallbacks"] == 0
