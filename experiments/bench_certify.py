"""Benchmark: certifying a controller serially and on a local Dask cluster, side by side.

Run ``python -m experiments.bench_certify [--json] [--controller pi] [--samples 256]
[--cycles 15] [--workers 2] [--physics-checks 4] [--repeats 1]``.  First the cost of one
closed-loop run (the median of a few, CPU and wall time; this also warms this process: its
imports and the controller design), then a local Dask cluster of ``workers`` single-threaded
worker processes (none with ``--workers 0``: the serial certificate only) is started and warmed
the same way (every worker imports the package and designs the controller,
:meth:`plant.DaskExecutor.warm`; reported as ``dask_warmup_s`` and not timed in the
certificate, ``speedup_counting_warmup`` counts it), then
:func:`controllers.certify` of the controller on gait-default's default uncertainty set serially
in this process (one core) and through the cluster, alternated ``repeats`` times.  It reports
the wall times (medians and every repeat), their ratio, the runs and the seconds spent in the
optimiser checks, the load average before each pair, the CPU seconds of the workers and of this
process in the Dask certificates (less sensitive to other jobs than wall times:
``dask_cpu_ratio``, ``dask_cpu_bound_speedup``), and whether the certificates are identical
(everything but the wall times).  Without ``dask.distributed`` the cluster part is null.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from typing import Any

import plant
from controllers import Certificate, HeaterSensor, certify, design_controller, simulate_closed_loop
from controllers.certify_runs import design_task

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
    repeats: int = 1,
) -> dict[str, Any]:
    """The measurements ``--json`` prints."""
    out: dict[str, Any] = {"controller": controller, "samples": samples, "cycles": cycles}
    out.update(run_cost(controller, cycles))  # also warms this process (imports, design)
    out.update(workers=workers, repeats=repeats, load_before=os.getloadavg()[0])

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

    executor: plant.DaskExecutor | None = None
    if workers > 0:  # 0: the serial certificate only
        try:
            executor = plant.DaskExecutor(workers=workers)
        except ImportError:
            executor = None
    serial: list[Certificate] = []
    cpus: list[float] = []
    distributed: list[Certificate] = []
    worker_cpus: list[list[float]] = []  # each worker's CPU seconds in each Dask certificate
    main_cpus: list[float] = []  # this process's (client and scheduler) in each
    loads: list[float] = []  # 1-minute load average before each pair
    try:
        if executor is not None:
            # the workers get what this process already has: imports and the design
            start = time.perf_counter()
            task = (plant.scene_to_dict(plant.load_scene(SCENE)), controller)
            executor.warm(design_task, task, wait=True)
            out["dask_warmup_s"] = time.perf_counter() - start
        for _ in range(repeats):
            loads.append(os.getloadavg()[0])
            cpu = time.process_time()
            serial.append(certificate(None))
            cpus.append(time.process_time() - cpu)
            if executor is not None:
                before, cpu = executor.worker_cpu_seconds(), time.process_time()
                distributed.append(certificate(executor))
                main_cpus.append(time.process_time() - cpu)
                after = executor.worker_cpu_seconds()
                worker_cpus.append([after[w] - before[w] for w in sorted(before)])
    finally:
        if executor is not None:
            executor.close()
    out.update(_summary(serial, distributed, cpus))
    if out["dask_s"] is not None:
        # as if the workers' imports and design counted (this process's, done before, do not)
        out["speedup_counting_warmup"] = out["serial_s"] / (out["dask_s"] + out["dask_warmup_s"])
    if worker_cpus:
        out.update(_cpu_summary(out["serial_cpu_s"], worker_cpus, main_cpus))
    out.update(load_each=loads, load_after=os.getloadavg()[0])
    return out


def _summary(
    serial: list[Certificate], distributed: list[Certificate], cpus: list[float]
) -> dict[str, Any]:
    """Medians, every repeat's wall time and ratio, and whether all certificates agree."""
    first = serial[0]
    out: dict[str, Any] = {
        "serial_s": statistics.median(c.seconds for c in serial),
        "serial_cpu_s": statistics.median(cpus),
        "serial_physics_s": statistics.median(c.physics_seconds for c in serial),
        "serial_each_s": [c.seconds for c in serial],
        "runs": first.runs,
        "band_mm": list(first.band_mm),
        "holds": first.holds,
        "pass_fraction": first.pass_fraction,
        "dask_s": None,
        "dask_physics_s": None,
        "dask_each_s": None,
        "speedup": None,
        "speedup_each": None,
        "identical": None,
    }
    if distributed:
        out.update(
            dask_s=statistics.median(c.seconds for c in distributed),
            dask_physics_s=statistics.median(c.physics_seconds for c in distributed),
            dask_each_s=[c.seconds for c in distributed],
            speedup_each=[s.seconds / d.seconds for s, d in zip(serial, distributed, strict=True)],
            identical=all(c.same_result(first) for c in [*serial, *distributed]),
        )
        out["speedup"] = out["serial_s"] / out["dask_s"]
    return out


def _cpu_summary(
    serial_cpu: float, worker_cpus: list[list[float]], main_cpus: list[float]
) -> dict[str, Any]:
    """CPU seconds of the Dask certificates: the workers' and this process's, medians.

    ``dask_cpu_ratio`` is the workers' total over the serial CPU time (1: no extra work), and
    ``dask_cpu_bound_speedup`` the serial CPU time over the busiest worker's: the speed-up if
    each worker had a core to itself and never waited, a projection, not a measurement.
    """
    busiest = statistics.median(max(w) for w in worker_cpus)
    return {
        "dask_worker_cpu_each_s": worker_cpus,
        "dask_main_cpu_s": statistics.median(main_cpus),
        "dask_cpu_ratio": statistics.median(sum(w) for w in worker_cpus) / serial_cpu,
        "dask_cpu_bound_speedup": serial_cpu / busiest,
    }


def main(argv: list[str] | None = None) -> None:
    """Print the measurement (one JSON object with ``--json``)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--controller", default="pi", help="controller name (default pi)")
    parser.add_argument("--samples", type=int, default=256, help="Sobol points (default 256)")
    parser.add_argument("--cycles", type=int, default=15, help="gait periods per run")
    parser.add_argument(
        "--workers", type=int, default=2, help="Dask workers (default 2; 0: serial only)"
    )
    parser.add_argument("--physics-checks", type=int, default=4, help="optimiser checks")
    parser.add_argument("--repeats", type=int, default=1, help="serial/Dask pairs (default 1)")
    args = parser.parse_args(argv)
    out = run(
        args.controller, args.samples, args.cycles, args.workers, args.physics_checks, args.repeats
    )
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
            f"Dask {out['workers']} workers (warmed in {out['dask_warmup_s']:.1f} s, not timed): "
            f"{out['dask_s']:.1f} s (optimiser checks {out['dask_physics_s']:.1f} s); speed-up "
            f"{out['speedup']:.2f}x (each repeat: "
            f"{', '.join(f'{r:.2f}x' for r in out['speedup_each'])}); "
            f"identical certificates: {out['identical']}; load {out['load_before']:.2f}"
        )
        print(
            f"CPU: workers {out['dask_cpu_ratio']:.2f}x the serial CPU time, this process "
            f"{out['dask_main_cpu_s']:.1f} s; busiest worker's CPU bound on the speed-up "
            f"{out['dask_cpu_bound_speedup']:.2f}x"
        )


if __name__ == "__main__":
    main()
