"""Benchmark: certifying a controller serially and on a local Dask cluster, side by side.

Run ``python -m experiments.bench_certify [--json] [--controller pi] [--samples 256]
[--cycles 15] [--workers 2] [--physics-checks 4]``.  First the cost of one closed-loop run
(the median of a few, CPU and wall time), then :func:`controllers.certify` of the controller on
gait-default's default uncertainty set serially in this process (one core), then the same
certificate through a local Dask cluster of ``workers`` single-threaded worker processes
(cluster start-up not timed, the controller designs in the workers are).  It reports both wall
times, their ratio, the runs and the seconds spent in the optimiser checks, and whether the two
certificates are identical (everything but the wall times).  Without ``dask.distributed`` the
cluster part is null.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from typing import Any

import plant
from controllers import Certificate, HeaterSensor, certify, design_controller, simulate_closed_loop

SCENE = "gait-default"


def run_cost(controller: str, cycles: int, repeats: int = 5) -> dict[str, float]:
    """Median wall and CPU time [s] of one closed-loop run at a Sobol point of the set."""
    scene = plant.load_scene(SCENE)
    assert scene.uncertainty is not None
    ctl = design_controller(scene, controller)
    overrides, sensor = scene.uncertainty.split(scene.uncertainty.sample(1, 0)[0])
    walls, cpus = [], []
    for seed in range(repeats):
        wall, cpu = time.perf_counter(), time.process_time()
        simulate_closed_loop(
            scene,
            ctl,
            plant_overrides=overrides,
            sensor=HeaterSensor(**sensor, seed=seed),
            cycles=cycles,
            startup_cycles=3,
        )
        walls.append(time.perf_counter() - wall)
        cpus.append(time.process_time() - cpu)
    return {"run_wall_s": statistics.median(walls), "run_cpu_s": statistics.median(cpus)}


def run(
    controller: str = "pi",
    samples: int = 256,
    cycles: int = 15,
    workers: int = 2,
    physics_checks: int = 4,
) -> dict[str, Any]:
    """The measurements ``--json`` prints."""
    out: dict[str, Any] = {"controller": controller, "samples": samples, "cycles": cycles}
    out.update(run_cost(controller, cycles))

    def certificate(executor: plant.Executor | None) -> Certificate:
        return certify(
            SCENE,
            controller,
            samples=samples,
            seed=0,
            cycles=cycles,
            executor=executor,
            physics_checks=physics_checks,
        )

    cpu = time.process_time()
    serial = certificate(None)
    out.update(
        serial_s=serial.seconds,
        serial_cpu_s=time.process_time() - cpu,
        serial_physics_s=serial.physics_seconds,
        runs=serial.runs,
        band_mm=list(serial.band_mm),
        holds=serial.holds,
        pass_fraction=serial.pass_fraction,
        dask_s=None,
        dask_physics_s=None,
        speedup=None,
        identical=None,
        workers=workers,
    )
    try:
        executor = plant.DaskExecutor(workers=workers)
    except ImportError:
        return out
    try:
        distributed = certificate(executor)
    finally:
        executor.close()
    out.update(
        dask_s=distributed.seconds,
        dask_physics_s=distributed.physics_seconds,
        speedup=serial.seconds / distributed.seconds,
        identical=distributed.same_result(serial),
    )
    return out


def main(argv: list[str] | None = None) -> None:
    """Print the measurement (one JSON object with ``--json``)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--controller", default="pi", help="controller name (default pi)")
    parser.add_argument("--samples", type=int, default=256, help="Sobol points (default 256)")
    parser.add_argument("--cycles", type=int, default=15, help="gait periods per run")
    parser.add_argument("--workers", type=int, default=2, help="Dask workers (default 2)")
    parser.add_argument("--physics-checks", type=int, default=4, help="optimiser checks")
    args = parser.parse_args(argv)
    out = run(args.controller, args.samples, args.cycles, args.workers, args.physics_checks)
    if args.json:
        print(json.dumps(plant.jsonable(out), allow_nan=False))
        return
    print(
        f"one run: {out['run_wall_s'] * 1e3:.1f} ms wall, {out['run_cpu_s'] * 1e3:.1f} ms CPU; "
        f"serial certificate ({out['runs']} runs): {out['serial_s']:.1f} s "
        f"(optimiser checks {out['serial_physics_s']:.1f} s)"
    )
    if out["dask_s"] is not None:
        print(
            f"Dask {out['workers']} workers: {out['dask_s']:.1f} s; speed-up "
            f"{out['speedup']:.2f}x; identical certificates: {out['identical']}"
        )


if __name__ == "__main__":
    main()
