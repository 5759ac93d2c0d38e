"""Benchmark: automatic modal ``plant.simulate`` against a bare lfilter floor and the reference.

Run ``PYTHONPATH=. python experiments/bench_simulate.py [--no-ref]``.  For each bundled pulsed
scene and output spacing (1 ms and the scene's default grid) it prints the best of 7 wall times
of ``simulate`` (and of its two parts: the fidelity choice, and the chosen model's run,
``simulate_choice``), of a bare ``scipy.signal.lfilter`` recursion of the same retained modes that
produces only T_heater (the "floor"), and of ``reference_simulate`` (best of 3), measured side
by side in one run.
"""

from __future__ import annotations

import sys

import numpy as np
from numpy.typing import NDArray
from scipy.signal import lfilter

import plant
from experiments.timing import best_time


def bare_floor(sc: plant.Scene, t: NDArray[np.float64], n_modes: int, points: int) -> float:
    """Best time of an lfilter recursion of ``n_modes`` modes giving T_heater on grid ``t`` [s]."""
    p = plant.Plant.build(sc, n_modes=n_modes, quadrature_points=points)
    mu, g, c = p.basis.rates, p.input_gains, p.output_matrix[0]
    dt = float(t[1] - t[0])
    starts, levels = plant.schedule_segments(sc.heater.schedule, sc.simulation.duration)
    u = levels[np.searchsorted(starts, t, side="right") - 1]

    def floor() -> NDArray[np.float64]:
        a = np.exp(-mu * dt)
        bb = g * (1 - a) / mu
        y = np.zeros(t.size)
        for i in range(n_modes):
            y += c[i] * lfilter([0.0, bb[i]], [1.0, -a[i]], u)
        return y

    return best_time(floor, 7)[0]


def case(name: str, dt: float, with_ref: bool) -> None:
    """Print the timings of one scene at output spacing ``dt`` [s]."""
    sc = plant.load_scene(name)
    t = np.linspace(0.0, sc.simulation.duration, round(sc.simulation.duration / dt) + 1)
    r = plant.simulate(sc, times=t)
    n, q = r.info["n_modes"], r.info["quadrature_points"]
    tm = best_time(lambda: plant.simulate(sc, times=t), 7)[0]
    choice = plant.choose_fidelity(sc, t)
    tc = best_time(lambda: plant.choose_fidelity(sc, t), 7)[0]
    tp = best_time(lambda: plant.simulate_choice(choice, t), 7)[0]
    tf = bare_floor(sc, t, n, q)
    tr = best_time(lambda: plant.reference_simulate(sc, times=t), 3)[0] if with_ref else np.nan
    print(
        f"{name:24s} dt={dt:g}s samples={t.size:6d} modes={n} gauss={q} "
        f"profile={r.info['profile_points']}: simulate {tm * 1e3:7.2f} ms "
        f"(choice {tc * 1e3:5.2f}, model {tp * 1e3:6.2f})  floor {tf * 1e3:6.2f} ms  "
        f"ratio {tm / tf:6.2f} (model {tp / tf:5.2f})  reference {tr * 1e3:7.1f} ms  "
        f"ref/modal {tr / tm:6.1f} (model {tr / tp:6.1f})"
    )


def main() -> None:
    """Run every case."""
    with_ref = "--no-ref" not in sys.argv
    for name in ("paper-printed-pulsed", "paper-calibrated-pulsed"):
        for dt in (1e-3, plant.load_scene(name).simulation.dt):
            case(name, dt, with_ref)


if __name__ == "__main__":
    main()
