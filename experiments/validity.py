"""When is 1-D enough? The 1-D Wiener model's error against the 2-D section model.

``python -m experiments.validity [SCENE] [--out DIR] [--quick]`` runs, for one scene's stack
(default ``paper-calibrated-pulsed``; ``gait-default`` has the same stack, heater and environment):

* a map over heater coverage (40–100 %) × length/thickness (5–100), for insulated and convective
  ends and for plane stress and plane strain: the 1-D model's error in the steady heater
  temperature, the pulsed run's heater temperature and mean curvature, and the pulsed band's edges
  (the radii at the extremes of the last period), each against :func:`plant.fem2d.fem2d_simulate`
  / :func:`plant.fem2d.fem2d_steady`;
* a serpentine sweep (trace width = pitch / 2) over pitch/thickness on the scene's strip;
* the paper's strip itself (17 mm), with the discretisation error of the 2-D numbers (the same
  run on a mesh refined twice over), and the steady heater temperature against the end faces'
  convection coefficient (the paper's 86.8 °C vs the 1-D model's 87.41 °C);

and writes ``validity.json``, ``ladder_tables.json`` (:func:`ladder_tables`, the tables of
:data:`plant.ladder.VALIDITY_MAP`) and the figures ``validity_map.png``,
``validity_thermal.png`` into ``--out`` (default ``out/validity/<scene>``).  The 1-D model does
not depend on the strip's length (the flux P/A is kept), so every 2-D point is compared with one
1-D run.

The mean curvature is the length average of the 2-D curvature along the strip; the chord
curvature 8δ/ℓ² from the end deflection δ is what a circle through the
strip's ends and middle would give, as a photograph is measured.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

import plant
from plant.curvature import CURVATURE_FLOOR
from plant.fem2d import fem2d_simulate, fem2d_steady
from plant.fem2d_mesh import Fem2dSettings, StressState
from plant.ladder import decide_model
from plant.ladder_run import require_fem
from plant.scene_geometry import StripGeometry

from .timing import progress

__all__ = [
    "COVERAGES",
    "RATIOS",
    "band_edges",
    "ladder_tables",
    "main",
    "one_d_reference",
    "paper_strip",
    "plot_maps",
    "serpentine_sweep",
    "validity_map",
]

#: Heater coverages of the map: fraction of the length under the centred heater patch [-]
#: (``--quick``: 0.4, 0.7, 1.0).
COVERAGES = (0.4, 0.55, 0.7, 0.85, 1.0)
#: Length/thickness ratios of the map [-] (``--quick``: 5, 31, 100).
RATIOS = (5.0, 10.0, 20.0, 31.0, 50.0, 100.0)
PAPER_LENGTH = 17.0e-3  # [m] the seed paper's strip (docs/scenes.md)
HORIZON = 75.0  # [s] three pulsed periods, as the paper's Fig. 2(e)
STATES: tuple[StressState, ...] = ("plane_stress", "plane_strain")


def _scene(name: str) -> plant.Scene:
    """The scene's stack with the paper's pulsed horizon, its declared geometry set aside.

    The study sweeps the geometry itself, and its 1-D reference must be the 1-D model.
    """
    scene = plant.load_scene(name)
    simulation = replace(scene.simulation, duration=HORIZON)
    return replace(scene, simulation=simulation, geometry=StripGeometry())


def band_edges(
    t: NDArray[np.float64], curvature: NDArray[np.float64], period: float
) -> tuple[float, float]:
    """Radii [mm] at the largest and smallest curvature of the last period (the band's edges)."""
    last = t > t[-1] - period + 1e-9  # (t_end - period, t_end]: the paper anchors 70 s and 75 s
    kappa = curvature[last]
    return 1e3 / float(np.max(kappa)), 1e3 / float(np.min(kappa))


def one_d_reference(scene: plant.Scene) -> dict[str, Any]:
    """The 1-D model's pulsed run and steady state (its length-independent answer)."""
    result = plant.simulate(scene)
    steady = plant.Plant.build(scene, n_modes=30).steady()
    period = float(scene.heater.schedule.period or HORIZON)
    return {
        "t": result.t,
        "T_heater": result.T_heater,
        "curvature": result.curvature,
        "steady_T_heater": steady["T_heater"],
        "steady_curvature": steady["curvature"],
        "band_mm": band_edges(result.t, result.curvature, period),
    }


def _errors(
    ref: dict[str, Any], run: plant.fem2d.Fem2dResult, steady: dict[str, Any], period: float
) -> dict[str, float]:
    """The 1-D model's errors against one 2-D point."""
    length = float(run.info["length_m"])
    chord = 8.0 * run.end_deflection / length**2
    scored = np.abs(ref["curvature"]) > CURVATURE_FLOOR
    kappa_rel = np.abs(ref["curvature"][scored] / run.curvature[scored] - 1.0)
    band = np.array(band_edges(run.t, run.curvature, period))
    band_chord = np.array(band_edges(run.t, chord, period))
    ref_band = np.array(ref["band_mm"])
    return {
        "steady_T_heater_err_K": ref["steady_T_heater"] - steady["T_heater"],
        "steady_T_max_2d": steady["T_max"],
        "steady_T_heater_2d": steady["T_heater"],
        "pulsed_T_heater_err_K": float(np.max(np.abs(ref["T_heater"] - run.T_heater))),
        "pulsed_curvature_err_rel": float(np.max(kappa_rel)) if kappa_rel.size else 0.0,
        "band_err_rel": float(np.max(np.abs(ref_band / band - 1.0))),
        "band_chord_err_rel": float(np.max(np.abs(ref_band / band_chord - 1.0))),
        "band_mm_2d": band.tolist(),
        "band_chord_mm_2d": band_chord.tolist(),
    }


def _point(
    scene: plant.Scene, ref: dict[str, Any], settings: Fem2dSettings, **heater: float | None
) -> dict[str, Any]:
    """One 2-D pulsed run and steady solve, scored against the 1-D reference."""
    period = float(scene.heater.schedule.period or HORIZON)
    run = fem2d_simulate(scene, settings=settings, **heater)  # type: ignore[arg-type]
    steady = fem2d_steady(scene, settings=settings, **heater)  # type: ignore[arg-type]
    row = _errors(ref, run, steady, period)
    row["wall_time_s"] = float(run.info["wall_time_s"])
    return row


def _settings(ratio: float, height: float, **kwargs: Any) -> Fem2dSettings:
    """Study settings: about two elements per thickness along the strip (at least 32)."""
    return Fem2dSettings(length=ratio * height, elements_along=max(32, round(2 * ratio)), **kwargs)


def validity_map(
    scene: plant.Scene,
    ref: dict[str, Any],
    coverages: Sequence[float] = COVERAGES,
    ratios: Sequence[float] = RATIOS,
) -> list[dict[str, Any]]:
    """The 1-D model's errors over coverage × length/thickness × ends × stress state."""
    height = float(scene.boundaries[-1])
    rows = []
    total = len(coverages) * len(ratios) * 2 * len(STATES)
    for edges in ("insulated", "convective"):
        for state in STATES:
            for ratio in ratios:
                for coverage in coverages:
                    settings = _settings(ratio, height, edges=edges, stress_state=state)
                    row = _point(scene, ref, settings, coverage=coverage)
                    row.update(edges=edges, stress_state=state, ratio=ratio, coverage=coverage)
                    rows.append(row)
                    progress(
                        "validity",
                        f"{len(rows)}/{total} {edges} {state} "
                        f"L/H={ratio:g} c={coverage:g} ({row['wall_time_s']:.1f} s)",
                    )
    return rows


def serpentine_sweep(
    scene: plant.Scene, ref: dict[str, Any], pitches: Sequence[float] = (0.5, 1.0, 2.0, 4.0, 8.0)
) -> list[dict[str, Any]]:
    """Serpentine traces (width = pitch / 2) over the paper strip, pitch / thickness ``pitches``."""
    height = float(scene.boundaries[-1])
    rows = []
    for ratio in pitches:
        pitch = ratio * height
        settings = _settings(PAPER_LENGTH / height, height)
        row = _point(scene, ref, settings, trace_width=0.5 * pitch, pitch=pitch)
        row.update(pitch_over_thickness=ratio)
        rows.append(row)
        progress("validity", f"serpentine pitch/H={ratio:g} ({row['wall_time_s']:.1f} s)")
    return rows


def paper_strip(scene: plant.Scene, ref: dict[str, Any]) -> dict[str, Any]:
    """The paper's 17 mm strip at full coverage: errors, their discretisation error, h_edge."""
    height = float(scene.boundaries[-1])
    out: dict[str, Any] = {}
    for edges in ("insulated", "convective"):
        for state in STATES:
            runs = [
                _point(
                    scene,
                    ref,
                    _settings(
                        PAPER_LENGTH / height,
                        height,
                        edges=edges,
                        stress_state=state,
                        refine=refine,
                    ),
                )
                for refine in (1, 2)
            ]
            key = f"{edges}/{state}"
            out[key] = runs[0]
            out[key + "/discretisation"] = {
                k: abs(runs[0][k] - runs[1][k]) for k in runs[0] if isinstance(runs[0][k], float)
            }
    sweep = []
    for h_edge in (0.0, 6.0, 12.0, 24.0, 48.0):
        settings = _settings(PAPER_LENGTH / height, height, edges="convective", h_edge=h_edge)
        steady = fem2d_steady(scene, settings=settings)
        sweep.append({"h_edge": h_edge, "T_heater": steady["T_heater"], "T_max": steady["T_max"]})
    out["h_edge_sweep"] = sweep
    out["one_d_steady_T_heater"] = ref["steady_T_heater"]
    out["one_d_band_mm"] = list(ref["band_mm"])
    return out


def ladder_tables(report: dict[str, Any]) -> dict[str, Any]:
    """The tables of :data:`plant.ladder.VALIDITY_MAP` from a study's report (to refresh it).

    Parameters
    ----------
    report : dict
        As written to ``validity.json`` (``map`` rows; ``serpentine`` rows;
        ``paper_strip.one_d_steady_T_heater`` [°C]).

    Returns
    -------
    dict
        ``coverage``, ``length_over_thickness``, ``patch_error_K`` (rows: L/H; the larger of the
        steady and pulsed heater-temperature error magnitudes [K] at insulated ends, plane stress),
        ``serpentine_pitch_over_thickness``, ``serpentine_error_K`` [K] and ``rise_K`` (the 1-D
        steady rise over the ambient [K]).
    """
    rows = [
        r for r in report["map"] if r["edges"] == "insulated" and r["stress_state"] == STATES[0]
    ]
    cov = sorted({float(r["coverage"]) for r in rows})
    rat = sorted({float(r["ratio"]) for r in rows})
    table = np.full((len(rat), len(cov)), np.nan)
    for r in rows:
        error = max(abs(r["steady_T_heater_err_K"]), abs(r["pulsed_T_heater_err_K"]))
        table[rat.index(float(r["ratio"])), cov.index(float(r["coverage"]))] = error
    serp = sorted(report.get("serpentine", []), key=lambda r: r["pitch_over_thickness"])
    scene = plant.load_scene(report["scene"])
    return {
        "coverage": tuple(cov),
        "length_over_thickness": tuple(rat),
        "patch_error_K": tuple(tuple(float(v) for v in row) for row in table),
        "serpentine_pitch_over_thickness": tuple(float(r["pitch_over_thickness"]) for r in serp),
        "serpentine_error_K": tuple(
            max(abs(r["steady_T_heater_err_K"]), abs(r["pulsed_T_heater_err_K"])) for r in serp
        ),
        "rise_K": report["paper_strip"]["one_d_steady_T_heater"] - scene.environment.ambient,
    }


def plot_maps(rows: list[dict[str, Any]], tolerance: plant.Tolerance, out: Path) -> list[Path]:
    """Contour maps of the 1-D errors over coverage × L/H; the scene's tolerance drawn bold."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def grid(key: str, edges: str, state: str) -> tuple[Any, Any, Any]:
        sel = [r for r in rows if r["edges"] == edges and r["stress_state"] == state]
        cov = sorted({r["coverage"] for r in sel})
        rat = sorted({r["ratio"] for r in sel})
        z = np.full((len(rat), len(cov)), np.nan)
        for r in sel:
            z[rat.index(r["ratio"]), cov.index(r["coverage"])] = abs(r[key])
        return np.array(cov) * 100, np.array(rat), z

    def panel(ax: Any, key: str, edges: str, state: str, tol: float, unit: str) -> None:
        cov, rat, z = grid(key, edges, state)
        levels = tol * np.array([1, 10, 100, 1000, 10000])
        floor = np.maximum(z, tol * 1e-2)
        cs = ax.contourf(cov, rat, np.log10(floor), levels=20, cmap="viridis")
        lines = ax.contour(cov, rat, floor, levels=levels, colors="w", linewidths=0.8)
        scale = 100.0 if unit == "%" else 1.0
        ax.clabel(lines, fmt=lambda v: f"{v * scale:g} {unit}", fontsize=6)
        ax.contour(cov, rat, floor, levels=[tol], colors="r", linewidths=2.0)
        ax.set_yscale("log")
        ax.set_title(f"{edges} ends, {state.replace('_', ' ')}", fontsize=8)
        ax.set_xlabel("heater coverage [%]", fontsize=7)
        ax.set_ylabel("length / thickness", fontsize=7)
        ax.tick_params(labelsize=6)
        bar = ax.figure.colorbar(cs, ax=ax)
        bar.ax.tick_params(labelsize=6)
        bar.set_label(f"log10 |error{' [K]' if unit == 'K' else ''}|", fontsize=6)

    paths = []
    fig, axes = plt.subplots(1, 2, figsize=(8, 3.2))
    for ax, edges in zip(axes, ("insulated", "convective"), strict=True):
        panel(ax, "steady_T_heater_err_K", edges, "plane_stress", tolerance.temperature, "K")
    fig.suptitle(
        "1-D error in the steady heater temperature (red: the scene tolerance)", fontsize=9
    )
    fig.tight_layout()
    paths.append(out / "validity_thermal.png")
    fig.savefig(paths[-1], dpi=90)
    plt.close(fig)
    fig, axes = plt.subplots(2, 2, figsize=(8, 6))
    for i, edges in enumerate(("insulated", "convective")):
        for j, state in enumerate(STATES):
            panel(axes[i, j], "band_err_rel", edges, state, tolerance.radius, "%")
    fig.suptitle(
        "1-D relative error of the pulsed band's edges (mean curvature; red: the scene tolerance)",
        fontsize=9,
    )
    fig.tight_layout()
    paths.append(out / "validity_map.png")
    fig.savefig(paths[-1], dpi=90)
    plt.close(fig)
    return paths


def _summary(report: dict[str, Any]) -> None:
    """Print the paper strip's numbers and the map's extremes."""
    paper = report["paper_strip"]
    print(
        f"1-D steady T_heater {paper['one_d_steady_T_heater']:.3f} degC, "
        f"band {paper['one_d_band_mm'][0]:.3f}-{paper['one_d_band_mm'][1]:.3f} mm"
    )
    for key, row in paper.items():
        if key.count("/") == 1:
            print(
                f"{key:28s} dT_steady {row['steady_T_heater_err_K']:+.3f} K  "
                f"T_max_2d {row['steady_T_max_2d']:.3f}  dT_pulsed "
                f"{row['pulsed_T_heater_err_K']:.3f} K  kappa {row['pulsed_curvature_err_rel']:.2%}"
                f"  band {row['band_err_rel']:.2%}  band(chord) {row['band_chord_err_rel']:.2%}"
            )
    within = [
        r
        for r in report["map"]
        if abs(r["steady_T_heater_err_K"]) <= report["tol_T"]
        and r["band_err_rel"] <= report["tol_R"]
    ]
    print(f"map points within the scene tolerance: {len(within)} of {len(report['map'])}")
    print(f"study wall time {report['wall_time_s']:.0f} s")
    ladder = report["ladder"]
    print(f"the ladder for {report['scene']}: {ladder['model']} ({ladder['reason']})")


def main(argv: Sequence[str] | None = None, prog: str = "python -m experiments.validity") -> int:
    """Command line: run the study, write ``validity.json`` and the figures, print a summary.

    ``prog`` names the command in the help (``lcegait validity`` from the CLI).  Without
    scikit-fem it raises :class:`ModuleNotFoundError` naming ``pip install lcegait[fem]``.
    """
    parser = argparse.ArgumentParser(prog=prog, description=__doc__)
    parser.add_argument("scene", nargs="?", default="paper-calibrated-pulsed")
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--quick", action="store_true", help="a 3 x 3 map (a smoke run)")
    args = parser.parse_args(argv)
    require_fem("the validity study")
    start = time.perf_counter()
    original = plant.load_scene(args.scene)
    scene = _scene(args.scene)
    out = args.out or Path("out/validity") / scene.name
    out.mkdir(parents=True, exist_ok=True)
    ref = one_d_reference(scene)
    coverages = (0.4, 0.7, 1.0) if args.quick else COVERAGES
    ratios = (5.0, 31.0, 100.0) if args.quick else RATIOS
    report: dict[str, Any] = {
        "scene": scene.name,
        "ladder": decide_model(original).to_info(),
        "tol_T": scene.simulation.tolerance.temperature,
        "tol_R": scene.simulation.tolerance.radius,
        "paper_strip": paper_strip(scene, ref),
        "serpentine": serpentine_sweep(scene, ref),
        "map": validity_map(scene, ref, coverages, ratios),
    }
    report["wall_time_s"] = time.perf_counter() - start
    (out / "validity.json").write_text(json.dumps(plant.jsonable(report), indent=1))
    (out / "ladder_tables.json").write_text(json.dumps(ladder_tables(report), indent=1))
    for path in plot_maps(report["map"], scene.simulation.tolerance, out):
        progress("validity", f"wrote {path}")
    _summary(report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
