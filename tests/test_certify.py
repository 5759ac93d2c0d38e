"""controllers.certify: honest bands, reproducible worst cases, one answer on every executor."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

import plant
from controllers import GaitSpec, band_check, certify
from controllers.certify_runs import designed
from experiments.cases import run_case

# a small set of gait-default: 3 keys (8 corners), noise included so seeds matter
SMALL_SET: dict[str, Any] = {
    "ambient": [20.0, 30.0],
    "layers.1.shrink_shift": [-1.0, 1.0],
    "sensor.noise": [0.0, 0.3],
}
TINY_SET: dict[str, Any] = {"ambient": [20.0, 30.0], "sensor.noise": [0.0, 0.3]}


def _independent_run(scene: plant.Scene, name: str, point: dict[str, float], seed: int) -> Any:
    """The run of ``lcegait design`` (experiments.cases.run_case), not the certifier's path."""
    _, controller = designed(plant.scene_to_dict(scene), name)
    overrides = {k: v for k, v in point.items() if not k.startswith("sensor.")}
    sensor = {k.split(".", 1)[1]: v for k, v in point.items() if k.startswith("sensor.")}
    return run_case(scene, controller, overrides, dict(sensor, seed=seed), cycles=12)


@pytest.mark.slow
def test_certified_band_holds_at_fresh_points() -> None:
    """Points the certification never ran, with other seeds, stay inside its band (1 %)."""
    scene = plant.load_scene("gait-default")
    cert = certify(scene, "pi", SMALL_SET, samples=8, seed=3, physics_checks=0)
    assert cert.corners == 8 and cert.samples == 8
    assert cert.runs == 16 + cert.search_runs
    lo, hi = cert.band_mm
    rng = np.random.default_rng(2026)
    for i in range(6):
        point = {k: float(rng.uniform(a, b)) for k, (a, b) in SMALL_SET.items()}
        summary = _independent_run(scene, "pi", point, seed=900 + i).summary
        assert summary["min_radius_mm"] >= lo * 0.99, (point, summary["min_radius_mm"], lo)
        assert summary["max_radius_mm"] <= hi * 1.01, (point, summary["max_radius_mm"], hi)


@pytest.mark.slow
def test_worst_cases_reproduce_through_the_design_path() -> None:
    """The certificate's worst strips, rerun by run_case with their seeds, give its band."""
    scene = plant.load_scene("gait-default")
    cert = certify(
        scene, "cycle", TINY_SET, samples=4, seed=5, search_steps=1, cycles=8, physics_checks=0
    )
    low = _rerun(scene, "cycle", cert.worst_low.params, cert.worst_low.seed, cycles=8)
    high = _rerun(scene, "cycle", cert.worst_high.params, cert.worst_high.seed, cycles=8)
    assert low["min_radius_mm"] == pytest.approx(cert.band_mm[0], rel=1e-12)
    assert high["max_radius_mm"] == pytest.approx(cert.band_mm[1], rel=1e-12)
    band = GaitSpec.from_scene(scene).require_band()
    assert cert.target_band_mm == band
    # the certificate holds only if its worst runs do
    assert not cert.holds or (bool(band_check(low, band)) and bool(band_check(high, band)))
    assert cert.peak_T_C >= max(low["peak_T_C"], high["peak_T_C"])
    assert "corners" in cert.method and "Sobol" in cert.method


def _rerun(
    scene: plant.Scene, name: str, point: dict[str, float], seed: int, cycles: int
) -> dict[str, Any]:
    """One run by simulate_closed_loop directly (cycles in all, 3 of them start-up)."""
    from controllers import HeaterSensor, simulate_closed_loop

    _, controller = designed(plant.scene_to_dict(scene), name)
    overrides = {k: v for k, v in point.items() if not k.startswith("sensor.")}
    sensor = {k.split(".", 1)[1]: v for k, v in point.items() if k.startswith("sensor.")}
    result = simulate_closed_loop(
        scene,
        controller,
        plant_overrides=overrides,
        sensor=HeaterSensor(**sensor, seed=seed),
        cycles=cycles,
        startup_cycles=3,
    )
    return result.summary


def _tiny(executor: plant.Executor | None) -> Any:
    return certify(
        "gait-default",
        "pi",
        TINY_SET,
        samples=4,
        seed=11,
        executor=executor,
        cycles=6,
        search_steps=1,
        physics_checks=0,
    )


@pytest.mark.slow
def test_same_certificate_on_processes_as_serial() -> None:
    serial = _tiny(None)
    with plant.ProcessExecutor(2) as executor:
        parallel = _tiny(executor)
    assert parallel.same_result(serial)
    assert serial.runs > 8


@pytest.mark.dask
@pytest.mark.slow
def test_same_certificate_on_dask_as_serial() -> None:
    serial = _tiny(None)
    with plant.DaskExecutor(workers=2, processes=False) as executor:
        distributed = _tiny(executor)
    assert distributed.same_result(serial)


def test_chunking_and_earlier_runs_do_not_change_the_certificate() -> None:
    """The worker's controller is reused across runs: a run must not depend on the ones before."""
    a = _tiny(None)
    b = _tiny(plant.SerialExecutor(chunk_size=1))
    assert a.same_result(b)
    assert dataclasses.replace(b, seconds=a.seconds, physics_seconds=a.physics_seconds) == a


@pytest.mark.slow
def test_physics_check_at_failing_points() -> None:
    """A set where 0.24 W cannot bend the strip to 4.2 mm: the optimiser says so, naming why."""
    cert = certify(
        "gait-default",
        "feedforward",
        {"power_max": {"factor": [0.6, 0.6]}, "ambient": [15.0, 15.0], "sensor.noise": [0, 0.2]},
        samples=2,
        cycles=6,
        search_steps=0,
        physics_checks=1,
    )
    assert not cert.holds
    assert len(cert.physics) == 1
    check = cert.physics[0]
    assert "sensor.noise" not in check.params and check.params["power_max"] == pytest.approx(0.24)
    assert not check.reachable and check.binding == "reach_small"
    # the steady radius at full power is the independent bound: it stays above the 4.2 mm edge
    assert check.reachable_band_mm is not None and check.reachable_band_mm[0] > 4.2
    assert cert.unreachable == cert.physics


@pytest.mark.parametrize(
    ("kwargs", "named"),
    [
        ({"controller": "nope"}, "nope"),
        ({"samples": 0}, "samples"),
        ({"cycles": 3}, "cycles"),
        ({"uncertainty": {"ambient": [15.0, 500.0]}}, "uncertainty.ambient"),
        ({"uncertainty": {"h_top": {"factor": [0.0, 1.0]}}}, "uncertainty.h_top"),
        ({"uncertainty": {"sensor.gain": [0.0, 1.0]}}, "uncertainty.sensor.gain"),
        ({"uncertainty": {}}, "uncertainty"),
    ],
)
def test_bad_input_names_the_key(kwargs: dict[str, Any], named: str) -> None:
    args: dict[str, Any] = {"controller": "pi", "samples": 2, "cycles": 5}
    args.update(kwargs)
    with pytest.raises(ValueError, match=named.replace(".", r"\.")):
        certify("gait-default", **args)


def test_a_scene_without_a_set_or_band_is_refused() -> None:
    data = plant.scene_to_dict(plant.load_scene("gait-default"))
    del data["uncertainty"]
    with pytest.raises(ValueError, match=r"uncertainty: scene 'gait-default' has no"):
        certify(data, "pi", samples=2)
    with pytest.raises(ValueError, match="band_mm"):
        certify("paper-calibrated-pulsed", "pi", TINY_SET, samples=2)


def test_an_optimiser_error_is_no_verdict_not_the_physics() -> None:
    # a check that raised says binding "error": it must not be reported as "no schedule exists"
    import dataclasses

    from controllers.certify_physics import PhysicsCheck, physics_task

    failed = physics_task(
        (plant.scene_to_dict(plant.load_scene("gait-default")), {"h_top": -1.0}, None)
    )
    assert failed.binding == "error" and not failed.reachable and "h_top" in failed.reason
    physics = PhysicsCheck({"ambient": 15.0}, False, "reach_small", "too weak", (4.3, 30.0))
    cert = dataclasses.replace(_tiny(None), physics=(failed, physics))
    assert cert.unreachable == (physics,)
    assert cert.optimiser_errors == (failed,)
    assert cert.to_dict()["optimiser_errors"][0]["binding"] == "error"
