"""Optimal duty cycles versus the paper's pulsed schedule and the feedback regulators.

``lcegait optimize [SCENE] [--objective energy|rate] [--plant KEY=VALUE ...] --json`` prints
:func:`optimize_report`; :func:`run_comparison` is the comparison experiment (optimal periodic
gait played open loop, MPC, the paper's tp/t0 pulsed schedule (feedforward), PI and cycle-to-cycle
regulators, nominal and under the band-tracking mismatch cases) with a printed table and plots of
the duty sequences and of the radius with the band shaded.  :func:`mpc_metrics` is the ``"mpc"``
entry of ``lcegait design``.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import plant
from controllers import (
    Controller,
    GaitSpec,
    Infeasible,
    ModalModel,
    chord_mm,
    design_pulsed_gait,
    pulse_duties,
)
from controllers.duty_cycle import DutyCycleResult, optimal_periodic_gait
from controllers.mpc import MPCController, design_mpc
from controllers.registry import design_controller
from plant.scene import override

from .cases import (
    CASES,
    DEFAULT_SCENE,
    METRIC_KEYS,
    Metrics,
    design_controllers,
    design_model,
    metrics,
    run_case,
    run_cases,
)

__all__ = [
    "DutyPlayback",
    "mpc_metrics",
    "optimize_report",
    "paper_schedule_report",
    "run_comparison",
]


def paper_schedule_report(
    scene: plant.Scene, model: ModalModel | None = None, power_max: float | None = None
) -> dict[str, Any]:
    """The paper-style pulsed schedule (fixed period, PWM heater) at the scene's band.

    Energy per mm is the energy per cycle over the chord stride (chord = 2R sin(L/2R),
    docs/theory.md); the radii are the periodic orbit's extremes on the exact 12-mode model with
    the PWM ripple.  ``power_max`` [W] replaces the scene's heater capability.
    """
    spec = GaitSpec.from_scene(scene, power_max=power_max)
    spec.require_band()
    model = model or design_model(scene)
    try:
        gait = design_pulsed_gait(model, spec=spec)
    except Infeasible as exc:
        return {
            "success": False,
            "reason": exc.reason,
            "energy_per_mm_J": None,
            "min_radius_mm": None,
            "max_radius_mm": None,
        }
    length = spec.strip_length
    stride = float(abs(chord_mm(gait.max_radius_mm, length) - chord_mm(gait.min_radius_mm, length)))
    return {
        "success": True,
        "power_W": gait.power,
        "on_time_s": gait.on_time,
        "period_s": gait.period,
        "energy_per_cycle_J": gait.energy_per_cycle_J,
        "energy_per_mm_J": gait.energy_per_cycle_J / stride if stride > 0 else None,
        "speed_mm_s": stride / gait.period,
        "min_radius_mm": gait.min_radius_mm,
        "max_radius_mm": gait.max_radius_mm,
        "peak_T_C": gait.peak_T_C,
    }


def optimize_report(
    scene: str | Path | Mapping[str, Any] | plant.Scene = DEFAULT_SCENE,
    objective: str = "energy",
    plant_overrides: Mapping[str, float] | None = None,
) -> dict[str, Any]:
    """The JSON object of ``lcegait optimize --json``.

    Parameters
    ----------
    scene : str, path, dict or Scene
        Scene (default ``gait-default``); its ``[control]`` table gives band, period, P_max,
        temperature limit, PWM period and strip length.
    objective : {"energy", "rate"}
        Minimum energy per cycle at the scene's period, or the shortest period.
    plant_overrides : mapping, optional
        Changes to the scene before the design (e.g. ``{"power_max": 0.2}``).

    Returns
    -------
    dict
        ``success``, ``objective``, ``period_s``, ``duty``, ``min_radius_mm``, ``max_radius_mm``
        (on the exact model), ``energy_per_mm_J``, ``speed_mm_s``, ``solve_time_s``,
        ``paper_schedule`` {``energy_per_mm_J``, ``min_radius_mm``, ``max_radius_mm``}, and the
        diagnostics ``binding``, ``reason``, ``reachable_band_mm``, ``slacks``, ``peak_T_C``,
        smoothing error and IPOPT statistics.
    """
    sc = plant.load_scene(scene)
    changes = dict(plant_overrides or {})
    # the heater capability is a design input here (it may be below the nominal heater.power,
    # which the scene validation refuses), so it is passed on rather than written to the scene
    p_max = changes.pop("power_max", None)
    if changes:
        sc = override(sc, changes)
    model = design_model(sc)
    result = optimal_periodic_gait(model, objective=objective, power_max=p_max)
    out = result.as_dict()
    paper = paper_schedule_report(sc, model, p_max)
    out["paper_schedule"] = plant.jsonable(paper)
    if result.success and paper.get("energy_per_mm_J"):
        out["energy_saving_vs_paper"] = 1.0 - out["energy_per_mm_J"] / paper["energy_per_mm_J"]
    return out


@dataclass
class DutyPlayback:
    """Plays a periodic duty sequence open loop (the Controller protocol).

    Attributes
    ----------
    duty : list of float
        Duties of one period [-].
    sample_time : float
        Slot length [s].
    """

    duty: list[float]
    sample_time: float = 0.5
    name: str = "optimal"
    cycle_starts: list[float] = field(default_factory=list)

    def reset(self) -> None:
        """Forget the recorded cycle starts."""
        self.cycle_starts = []

    def step(self, t: float, measurement: float | None) -> float:
        """Duty for the slot starting at ``t`` [s] (the measurement is ignored)."""
        period = len(self.duty) * self.sample_time
        if not self.cycle_starts or t >= self.cycle_starts[-1] + period - 1e-9:
            self.cycle_starts.append(t)
        k = round(t / self.sample_time) % len(self.duty)
        return float(self.duty[k])


def mpc_metrics(
    scene: str | Path | Mapping[str, Any] | plant.Scene = DEFAULT_SCENE,
    plant_overrides: Mapping[str, Any] | None = None,
    sensor: Mapping[str, float] | None = None,
    cycles: int = 12,
) -> dict[str, Any]:
    """The ``"mpc"`` entry of ``lcegait design``: :data:`METRIC_KEYS` of the MPC.

    The MPC is designed on the nominal scene by :func:`controllers.registry.design_controller`
    and run with :func:`run_case` (same start-up and cycle count as the other controllers);
    ``info`` adds solver failures and step times.

    Raises
    ------
    Infeasible
        If the band cannot be reached (as ``lcegait certify --controller mpc`` reports it).
    ValueError
        If the band is reachable but no MPC can be designed for it.
    """
    sc = plant.load_scene(scene)
    ctl = design_controller(sc, "mpc")
    if not isinstance(ctl, MPCController):  # pragma: no cover - the registry's "mpc" is one
        raise TypeError(f"the registry's 'mpc' designed a {type(ctl).__name__}")
    res = run_case(sc, ctl, dict(plant_overrides or {}), dict(sensor or {}), cycles)
    out: dict[str, Any] = dict(metrics(res))
    times = np.asarray(ctl.step_times_s)
    out["info"] = {
        "solver_failures": int(ctl.info["failures"]),
        "fallbacks": int(ctl.info["fallbacks"]),
        "step_time_median_s": float(np.median(times)),
        "step_time_p95_s": float(np.percentile(times, 95)),
    }
    return out


def _plot_duties(path: Path, gait: DutyCycleResult, paper: dict[str, Any], slot: float) -> None:
    from .plots import new_figure, save_figure

    fig, grid = new_figure(1, 1, figsize=(8.0, 3.0))
    ax = grid[0, 0]
    t = np.arange(len(gait.duty)) * slot
    ax.step(t, gait.duty, where="post", label=f"optimal ({gait.objective})")
    if paper.get("success"):
        pmax = gait.power_max
        d = pulse_duties(paper["power_W"], paper["on_time_s"], paper["period_s"], pmax, slot)
        ax.step(np.arange(d.size) * slot, d, where="post", label="paper schedule", alpha=0.7)
    ax.set_xlabel("time in period [s]")
    ax.set_ylabel("duty [-]")
    ax.legend(fontsize=8)
    save_figure(fig, path, dpi=100)


def run_comparison(
    scene_source: str | Path = DEFAULT_SCENE,
    out: str | Path = "out/optimize",
    cycles: int = 10,
    cases: list[str] | None = None,
) -> dict[str, dict[str, Metrics]]:
    """Optimal gait (open loop) and MPC vs feedforward (paper schedule), PI and cycle regulators.

    Prints one table per case (band violation, radii, period, speed, energy per mm) and saves
    ``duty.png`` and ``radius_<case>.png`` in ``out``.
    """
    sc = plant.load_scene(scene_source)
    lo, hi = GaitSpec.from_scene(sc).require_band()
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    model = design_model(sc)
    gait = optimal_periodic_gait(model)
    paper = paper_schedule_report(sc, model)
    _plot_duties(folder / "duty.png", gait, paper, gait.slot_s)
    print(
        f"optimal periodic gait: success={gait.success}, period {gait.period_s:g} s, "
        f"E/mm {gait.check.energy_per_mm_J if gait.check else math.nan:.4f} J/mm vs paper "
        f"{paper.get('energy_per_mm_J') or math.nan:.4f} J/mm"
    )
    controllers: dict[str, Controller] = dict(design_controllers(sc))
    controllers["optimal"] = DutyPlayback(gait.duty, gait.slot_s)
    controllers["mpc"] = design_mpc(sc, gait)
    columns = [key for key in METRIC_KEYS if key != "stroke_mm"]
    return run_cases(
        sc,
        controllers,
        cases or list(CASES),
        cycles,
        folder,
        lambda _, case: f"{case}  (band {lo:g}-{hi:g} mm)",
        columns,
    )


if __name__ == "__main__":  # pragma: no cover
    run_comparison(sys.argv[1] if len(sys.argv) > 1 else DEFAULT_SCENE)
