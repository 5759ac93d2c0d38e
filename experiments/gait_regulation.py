"""The main job: design gait controllers on the nominal model and test them on mismatched strips.

``lcegait design [SCENE]`` (and ``make demo``) designs, on the bundled ``gait-default`` scene by
default, the open-loop pulsed feedforward, the PI gait and the cycle-to-cycle regulator, simulates
each for 12 cycles on the nominal strip and on the band-tracking mismatch cases, prints one table
per case and saves plots of radius versus time with the band shaded.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import plant
from controllers import (
    ClosedLoopResult,
    Controller,
    HeaterSensor,
    Infeasible,
    ModalModel,
    OpenLoopGait,
    design_cycle_regulator,
    design_pi_gait,
    design_pulsed_gait,
    simulate_closed_loop,
)

from .plots import plot_band_tracking

__all__ = [
    "CASES",
    "METRIC_KEYS",
    "design_controllers",
    "design_report",
    "run_case",
    "run_main_job",
]

DEFAULT_SCENE = "gait-default"
METRIC_KEYS = (
    "band_violation_mm",
    "min_radius_mm",
    "max_radius_mm",
    "period_s",
    "stroke_mm",
    "speed_mm_s",
    "energy_per_mm_J",
    "peak_T_C",
)

# the band-tracking mismatch cases: (plant overrides as factors or values, sensor settings)
CASES: dict[str, tuple[dict[str, Any], dict[str, float]]] = {
    "nominal": ({}, {}),
    "h x0.75": ({"h_scale": 0.75}, {}),
    "h x1.25": ({"h_scale": 1.25}, {}),
    "ambient 20 C": ({"ambient": 20.0}, {}),
    "ambient 30 C": ({"ambient": 30.0}, {}),
    "P_max x0.9": ({"power_max_scale": 0.9}, {}),
    "noise 0.3 K": ({}, {"noise": 0.3}),
}


def _design_plant(scene: plant.Scene) -> plant.Plant:
    # 12 modes with static correction and 8 Gauss points: well inside the PWM-slot dynamics
    return plant.Plant.build(scene, n_modes=12, quadrature_points=8)


def design_controllers(scene: plant.Scene) -> dict[str, Controller]:
    """Feedforward, PI and cycle-to-cycle controllers designed on the nominal scene.

    Raises
    ------
    Infeasible
        If the band cannot be reached with the scene's heater, temperature limit and period.
    ValueError
        If the scene has no usable ``[control]`` table.
    """
    ctrl = scene.control
    if ctrl is None or ctrl.band_mm is None or ctrl.period is None or ctrl.power_max is None:
        raise ValueError("control: the scene needs band_mm, period and power_max to design a gait")
    p = _design_plant(scene)
    pwm = ctrl.pwm_period if ctrl.pwm_period is not None else 0.5
    common: dict[str, Any] = {
        "period": ctrl.period,
        "power_max": ctrl.power_max,
        "pwm_period": pwm,
        "temperature_limit": ctrl.temperature_limit,
    }
    gait = design_pulsed_gait(
        ModalModel(p),
        ctrl.band_mm,
        power_max=ctrl.power_max,
        period=ctrl.period,
        temperature_limit=ctrl.temperature_limit,
        pwm_period=pwm,
    )
    slot = pwm if pwm > 0 else 0.5
    return {
        "feedforward": OpenLoopGait(gait, ctrl.power_max, slot),
        "pi": design_pi_gait(p, ctrl.band_mm, **common),
        "cycle": design_cycle_regulator(p, ctrl.band_mm, **common),
    }


def _resolve(scene: plant.Scene, overrides: Mapping[str, Any]) -> dict[str, float]:
    """Turn the case shorthands (h_scale, power_max_scale) into override keys."""
    out: dict[str, float] = {}
    env = scene.environment
    for key, value in overrides.items():
        if key == "h_scale":
            out["h_top"] = env.h_top * value
            out["h_bottom"] = env.h_bottom * value
        elif key == "power_max_scale":
            assert scene.control is not None and scene.control.power_max is not None
            out["power_max"] = scene.control.power_max * value
        else:
            out[key] = float(value)
    return out


def run_case(
    scene: plant.Scene,
    controller: Controller,
    overrides: Mapping[str, Any],
    sensor: Mapping[str, float],
    cycles: int = 12,
    startup_cycles: int = 3,
) -> ClosedLoopResult:
    """Simulate one controller on one (possibly mismatched) strip for start-up + ``cycles``."""
    true = _resolve(scene, overrides)
    settings = {k: float(v) for k, v in sensor.items() if k != "seed"}
    seed = int(sensor.get("seed", 0))
    return simulate_closed_loop(
        scene,
        controller,
        plant_overrides=true,
        sensor=HeaterSensor(**settings, seed=seed),
        cycles=cycles + startup_cycles,
        startup_cycles=startup_cycles,
    )


def _metrics(result: ClosedLoopResult) -> dict[str, float | None]:
    return {
        key: (None if not math.isfinite(v) else float(v))
        for key in METRIC_KEYS
        for v in [float(result.summary.get(key, math.nan))]
    }


def design_report(
    scene_source: str | Path | Mapping[str, Any] = DEFAULT_SCENE,
    plant_overrides: Mapping[str, float] | None = None,
    sensor: Mapping[str, float] | None = None,
    cycles: int = 12,
    include_mpc: bool = True,
) -> dict[str, Any]:
    """The JSON object of ``lcegait design --json``.

    ``include_mpc`` adds the CasADi MPC (designed on the nominal scene, about 15 s per run).

    Returns
    -------
    dict
        ``{"feasible": True, "controllers": {name: metrics}}`` (names ``feedforward``, ``pi``,
        ``cycle`` and ``mpc``) or, when the band cannot be
        reached, ``{"feasible": False, "reason": ..., "reachable_band_mm": [lo, hi]}``.
    """
    scene = plant.load_scene(scene_source)
    try:
        controllers = design_controllers(scene)
    except Infeasible as exc:
        lo, hi = exc.reachable_band_mm
        return {
            "feasible": False,
            "reason": exc.reason,
            "reachable_band_mm": [lo, hi if math.isfinite(hi) else None],
        }
    out: dict[str, Any] = {"feasible": True, "controllers": {}}
    for name, ctl in controllers.items():
        res = run_case(scene, ctl, dict(plant_overrides or {}), dict(sensor or {}), cycles)
        out["controllers"][name] = _metrics(res)
    if include_mpc:
        from .optimize import mpc_metrics  # CasADi only when the MPC entry is asked for

        mpc = mpc_metrics(scene, plant_overrides, sensor, cycles)
        out["controllers"]["mpc"] = {key: mpc[key] for key in METRIC_KEYS}
    return out


def run_main_job(
    scene_source: str | Path = DEFAULT_SCENE, out: str | Path = "out/design", cycles: int = 12
) -> dict[str, dict[str, dict[str, float | None]]]:
    """Design all controllers, run every mismatch case, print tables and save plots."""
    scene = plant.load_scene(scene_source)
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    controllers = design_controllers(scene)
    assert scene.control is not None and scene.control.band_mm is not None
    band = scene.control.band_mm
    table: dict[str, dict[str, dict[str, float | None]]] = {}
    for i, (case, (overrides, sensor)) in enumerate(CASES.items()):
        results = {}
        for name, ctl in controllers.items():
            results[name] = run_case(scene, ctl, overrides, sensor, cycles)
        table[case] = {name: _metrics(res) for name, res in results.items()}
        print(
            f"\n[{i + 1}/{len(CASES)}] {case}  (band {band[0]:g}-{band[1]:g} mm, "
            f"{cycles} cycles after 3 start-up cycles)"
        )
        print(
            f"{'controller':12s}{'violation':>10s}{'R min':>8s}{'R max':>8s}{'period':>8s}"
            f"{'stroke':>8s}{'speed':>9s}{'E/mm':>8s}{'peak T':>8s}"
        )
        for name, m in table[case].items():
            cells = [m[k] if m[k] is not None else math.nan for k in METRIC_KEYS]
            print(
                f"{name:12s}{cells[0]:10.3f}{cells[1]:8.3f}{cells[2]:8.2f}{cells[3]:8.2f}"
                f"{cells[4]:8.2f}{cells[5]:9.4f}{cells[6]:8.3f}{cells[7]:8.1f}"
            )
        slug = case.replace(" ", "_").replace(".", "")
        plot_band_tracking(folder / f"radius_{slug}.png", f"{scene.name}: {case}", results, band)
    print(f"\nunits: mm, s, mm/s, J/mm, °C; plots in {folder}")
    return table


if __name__ == "__main__":  # pragma: no cover
    run_main_job(sys.argv[1] if len(sys.argv) > 1 else DEFAULT_SCENE)
