"""Trade-off study: runtime versus error of every fidelity knob (``lcegait tradeoff SCENE``).

For one scene the study times and scores

* the modal model with N = 1 … 256 modes, with and without the static correction (at the
  automatic choice's quadrature),
* the curvature quadrature with 1 … 16 Gauss points (at the automatic choice's mode count, static
  correction on),
* the method-of-lines reference solver at several meshes (multiples of its tolerance-driven
  default cell counts, default integrator tolerances),
* the automatic choice :func:`plant.simulate` (its ``info`` gives the fidelity it picked).

Errors are measured against a *truth*: the reference solver on 4× and 8× its default cell counts
(the default mesh is chosen from the scene's tolerance, so the truth's mesh scales with it; rtol
1e-8, as in the scene-family study), Richardson-extrapolated (the scheme is second order) by
:func:`plant.truth.reference_truth`, and
cross-checked against a 400-mode modal run with 64 Gauss points; the two must agree far below the
scene's tolerance for the table to mean anything, and their discrepancy is reported.

Wall times are the best of a few repeats (the minimum is the least noisy estimator on a shared
machine).  Error metrics: ``err_T_heater_K`` = max |ΔT_heater| [K] over the output samples;
``err_radius_rel`` = max |ΔR| / R over the samples where the true radius is at most 1 m (the
same floor the fidelity chooser uses); ``score`` = the larger of the two in units of the scene's
tolerance (≤ 1 meets the tolerance).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

import plant
from plant.curvature import CURVATURE_FLOOR  # [1/m]: radius errors are scored where R ≤ 1 m
from plant.fidelity import QUADRATURE_CANDIDATES
from plant.scene import Scene, SceneError, load_scene, scene_to_dict
from plant.truth import ReferenceTruth, reference_truth

from .timing import best_time, progress

__all__ = [
    "MODE_COUNTS",
    "REFERENCE_FACTORS",
    "TradeoffRow",
    "Truth",
    "errors_against",
    "main",
    "pareto_front",
    "plot_tradeoff",
    "print_table",
    "runtime_ratio_to_front",
    "tradeoff_study",
    "truth_run",
]

#: Mode counts of the modes sweep.
MODE_COUNTS: tuple[int, ...] = (1, 2, 4, 8, 16, 32, 64, 128, 256)
#: Multiples of the reference solver's default cell counts.
REFERENCE_FACTORS: tuple[float, ...] = (0.25, 0.5, 1.0, 2.0, 4.0)
#: Refinements (× default cells) of the two reference runs extrapolated into the truth.
_TRUTH_FACTORS = (4, 8)
_TRUTH_RTOL = 1e-8
_TRUTH_ATOL = 1e-8  # [K]


@dataclass(frozen=True)
class TradeoffRow:
    """One point of the study.

    Attributes
    ----------
    label : str
        Short description, e.g. ``"modal N=8 +sc q=2"``.
    sweep : str
        ``"modes"``, ``"quadrature"``, ``"reference"`` or ``"auto"``.
    method : str
        ``"modal"`` or ``"reference"``.
    n_modes : int or None
        Modes kept (modal rows).
    static_correction : bool or None
        Static correction on/off (modal rows).
    quadrature_points : int or None
        Gauss points across active layers (modal rows).
    cells : tuple of int or None
        Cells per layer (reference rows).
    time_s : float
        Wall time, best of the repeats [s].
    err_T_heater_K : float
        max |ΔT_heater| against the truth [K].
    err_radius_rel : float
        max |ΔR| / R against the truth over samples with R ≤ 1 m [-] (``inf`` if the model
        gives zero curvature where the truth does not).
    score : float
        max(err_T_heater_K / tol_T, err_radius_rel / tol_R) [-]; ≤ 1 meets the tolerance.
    """

    label: str
    sweep: str
    method: str
    n_modes: int | None
    static_correction: bool | None
    quadrature_points: int | None
    cells: tuple[int, ...] | None
    time_s: float
    err_T_heater_K: float
    err_radius_rel: float
    score: float

    @property
    def meets_tolerance(self) -> bool:
        """True if both errors are within the scene's tolerance."""
        return self.score <= 1.0

    def as_dict(self) -> dict[str, Any]:
        """Plain-JSON form (``cells`` as a list, infinities as ``None``)."""
        out = asdict(self)
        out["meets_tolerance"] = self.meets_tolerance
        return dict(plant.jsonable(out))


@dataclass(frozen=True)
class Truth:
    """The truth the rows are scored against: a reference truth plus a modal cross-check.

    Attributes
    ----------
    reference : ReferenceTruth
        The Richardson-extrapolated reference runs (:func:`plant.truth.reference_truth`).
    crosscheck_T_heater_K : float
        max |ΔT_heater| between the truth and the 400-mode, 64-point modal run [K].
    crosscheck_radius_rel : float
        The same for the relative radius (R ≤ 1 m) [-].
    """

    reference: ReferenceTruth
    crosscheck_T_heater_K: float
    crosscheck_radius_rel: float

    @property
    def t(self) -> NDArray[np.float64]:
        """Output times [s]."""
        return self.reference.t

    @property
    def T_heater(self) -> NDArray[np.float64]:
        """Heater temperature [°C]."""
        return self.reference.T_heater

    @property
    def curvature(self) -> NDArray[np.float64]:
        """Curvature [1/m]."""
        return self.reference.curvature

    @property
    def cells(self) -> tuple[tuple[int, ...], ...]:
        """Cells per layer of the two extrapolated reference runs."""
        return self.reference.cells

    @property
    def time_s(self) -> float:
        """Wall time of building the reference truth [s] (the cross-check not included)."""
        return self.reference.time_s


def errors_against(
    truth_T: NDArray[np.float64],
    truth_kappa: NDArray[np.float64],
    T_heater: NDArray[np.float64],
    kappa: NDArray[np.float64],
) -> tuple[float, float]:
    """(max |ΔT_heater| [K], max |R − R_true| / R_true over samples with R_true ≤ 1 m [-]).

    Parameters
    ----------
    truth_T, T_heater : ndarray
        True and model heater temperatures [°C].
    truth_kappa, kappa : ndarray
        True and model curvatures [1/m].

    Returns
    -------
    tuple of float
        The radius error is ``inf`` where the model is flat but the truth is not, 0 if the truth
        never bends to R ≤ 1 m.
    """
    if not (truth_T.shape == T_heater.shape == truth_kappa.shape == kappa.shape):
        raise ValueError("truth and model arrays must have the same shape")
    err_t = float(np.max(np.abs(T_heater - truth_T), initial=0.0))
    sel = np.abs(truth_kappa) >= CURVATURE_FLOOR
    if not np.any(sel):
        return err_t, 0.0
    k_true, k_model = np.abs(truth_kappa[sel]), np.abs(kappa[sel])
    # |R − R_true| / R_true = |κ_true / κ − 1|
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = k_true / np.where(k_model > 0, k_model, 1.0)
        rel = np.where(k_model > 0, np.abs(ratio - 1.0), np.inf)
    return err_t, float(np.max(rel))


def _with_dt(scene: Scene, dt: float | None) -> Scene:
    if dt is None:
        return scene
    data = scene_to_dict(scene)
    data["simulation"]["dt"] = float(dt)
    return load_scene(data)


def truth_run(scene: Scene, times: NDArray[np.float64] | None = None) -> Truth:
    """Richardson-extrapolated fine reference run, cross-checked against a 400-mode modal run.

    Parameters
    ----------
    scene : Scene
        The situation.
    times : ndarray, optional
        Output times [s] (default ``scene.simulation.times``).

    Returns
    -------
    Truth
        T_heater [°C] and curvature [1/m] as (4 y₈ − y₄) / 3 of the reference runs on 4× and
        8× the default cells (rtol 1e-8, atol 1e-8 K; tighter tolerances stall the integrator's
        Newton iteration on these meshes: 8× at rtol 1e-10 took 24.5 s on
        ``paper-calibrated-pulsed``, at 1e-8 about 2.5 s).
    """
    t = scene.simulation.times if times is None else np.asarray(times, dtype=float)
    reference = reference_truth(scene, t, _TRUTH_FACTORS, rtol=_TRUTH_RTOL, atol=_TRUTH_ATOL)
    check = plant.simulate(
        scene, n_modes=400, static_correction=True, quadrature_points=64, times=t
    )
    err_t, err_r = errors_against(
        reference.T_heater, reference.curvature, check.T_heater, check.curvature
    )
    return Truth(reference=reference, crosscheck_T_heater_K=err_t, crosscheck_radius_rel=err_r)


def tradeoff_study(
    scene: Scene | str | dict[str, Any],
    *,
    dt: float | None = None,
    mode_counts: Sequence[int] = MODE_COUNTS,
    quadrature_counts: Sequence[int] = QUADRATURE_CANDIDATES,
    reference_factors: Sequence[float] = REFERENCE_FACTORS,
    repeats: int = 5,
    truth: Truth | None = None,
) -> tuple[list[TradeoffRow], Truth]:
    """Run the trade-off study on one scene.

    Parameters
    ----------
    scene : Scene, str or dict
        Anything :func:`plant.load_scene` accepts.
    dt : float, optional
        Override the scene's output spacing [s] (the mode count needed depends on it).
    mode_counts : sequence of int
        N of the modes sweep (each with and without the static correction).
    quadrature_counts : sequence of int
        Gauss points of the quadrature sweep.
    reference_factors : sequence of float
        Multiples of the reference solver's default cells per layer.
    repeats : int
        Timing repeats of the modal runs (the reference runs use ``max(2, repeats // 2)``).
    truth : Truth, optional
        A precomputed :func:`truth_run` on the same scene and times.

    Returns
    -------
    rows : list of TradeoffRow
        The automatic choice first, then the modes, quadrature and reference sweeps.
    truth : Truth
        What the rows were scored against.
    """
    sc = _with_dt(load_scene(scene), dt)
    t = sc.simulation.times
    tol = sc.simulation.tolerance
    if truth is None:
        progress(
            "tradeoff",
            f"{sc.name}: truth (Richardson-extrapolated fine reference) on {t.size} samples",
        )
        truth = truth_run(sc, t)
    rows: list[TradeoffRow] = []

    def add(
        label: str, sweep: str, method: str, seconds: float, result: plant.Result, **knobs: Any
    ) -> TradeoffRow:
        err_t, err_r = errors_against(
            truth.T_heater, truth.curvature, result.T_heater, result.curvature
        )
        row = TradeoffRow(
            label=label,
            sweep=sweep,
            method=method,
            n_modes=knobs.get("n_modes"),
            static_correction=knobs.get("static_correction"),
            quadrature_points=knobs.get("quadrature_points"),
            cells=knobs.get("cells"),
            time_s=seconds,
            err_T_heater_K=err_t,
            err_radius_rel=err_r,
            score=max(err_t / tol.temperature, err_r / tol.radius),
        )
        rows.append(row)
        return row

    def modal(sweep: str, n: int, corr: bool, q: int) -> None:
        seconds, res = best_time(
            partial(plant.simulate, sc, n_modes=n, static_correction=corr, quadrature_points=q),
            repeats,
        )
        label = f"modal N={n}{' +sc' if corr else ''} q={q}"
        add(
            label,
            sweep,
            "modal",
            seconds,
            res,
            n_modes=n,
            static_correction=corr,
            quadrature_points=q,
        )

    progress("tradeoff", f"{sc.name}: automatic choice")
    seconds, auto = best_time(lambda: plant.simulate(sc), repeats)
    n_auto = int(auto.info["n_modes"])
    q_auto = int(auto.info["quadrature_points"])
    sc_auto = bool(auto.info["static_correction"])
    add(
        f"auto (N={n_auto}{' +sc' if sc_auto else ''} q={q_auto})",
        "auto",
        "modal",
        seconds,
        auto,
        n_modes=n_auto,
        static_correction=sc_auto,
        quadrature_points=q_auto,
    )

    for i, n in enumerate(mode_counts):
        progress("tradeoff", f"{sc.name}: modes {n} ({i + 1}/{len(mode_counts)})")
        for corr in (True, False):
            modal("modes", n, corr, q_auto)

    progress("tradeoff", f"{sc.name}: quadrature {list(quadrature_counts)}")
    for q in quadrature_counts:
        modal("quadrature", n_auto, sc_auto, q)

    base = [int(c) for c in plant.reference_simulate(sc, times=t[:2]).info["cells_per_layer"]]
    for i, factor in enumerate(reference_factors):
        cells = tuple(max(1, round(factor * c)) for c in base)
        progress(
            "tradeoff",
            f"{sc.name}: reference cells {list(cells)} ({i + 1}/{len(reference_factors)})",
        )
        seconds, res = best_time(
            partial(plant.reference_simulate, sc, cells=list(cells)),
            max(2, repeats // 2),
        )
        add(
            f"reference {factor:g}x cells={list(cells)}",
            "reference",
            "reference",
            seconds,
            res,
            cells=cells,
        )
    return rows, truth


def pareto_front(rows: Sequence[TradeoffRow], metric: str = "score") -> list[TradeoffRow]:
    """Rows not dominated in (runtime, error): nothing is both faster and at least as accurate.

    Parameters
    ----------
    rows : sequence of TradeoffRow
    metric : {"score", "err_T_heater_K", "err_radius_rel"}
        The error measure.

    Returns
    -------
    list of TradeoffRow
        Sorted by runtime, errors strictly decreasing.
    """
    ordered = sorted(rows, key=lambda r: (r.time_s, getattr(r, metric)))
    front: list[TradeoffRow] = []
    best = math.inf
    for row in ordered:
        err = float(getattr(row, metric))
        if err < best:
            front.append(row)
            best = err
    return front


def runtime_ratio_to_front(
    rows: Sequence[TradeoffRow], row: TradeoffRow, metric: str = "score"
) -> float:
    """Runtime of ``row`` over that of the fastest row at least as accurate [-].

    1 means ``row`` is on the front (nothing at least as accurate is faster); the study calls a
    row *near* the front when this is at most 3.
    """
    err = float(getattr(row, metric))
    rivals = [r.time_s for r in rows if float(getattr(r, metric)) <= err]
    return row.time_s / min(rivals, default=row.time_s)


def print_table(rows: Sequence[TradeoffRow], truth: Truth | None = None, file: Any = None) -> None:
    """Print the study as a fixed-width table (``*`` = on the Pareto front of ``score``)."""
    out = file if file is not None else sys.stdout
    front = {id(r) for r in pareto_front(rows)}
    header = f"{'':2s}{'row':34s}{'time [ms]':>11s}{'max|ΔT_h| [K]':>15s}{'max ΔR/R':>11s}"
    print(header + f"{'score':>10s}  ok", file=out)
    for r in rows:
        mark = "*" if id(r) in front else " "
        print(
            f"{mark} {r.label:34s}{r.time_s * 1e3:11.2f}{r.err_T_heater_K:15.2e}"
            f"{r.err_radius_rel:11.2e}{r.score:10.2e}  {'yes' if r.meets_tolerance else 'no'}",
            file=out,
        )
    auto = next((r for r in rows if r.sweep == "auto"), None)
    if auto is not None:
        ratio = runtime_ratio_to_front(rows, auto)
        print(
            f"automatic choice: {auto.label}; runtime {ratio:.2f}x the fastest row at least as "
            f"accurate ({'on' if ratio <= 1.0 else 'near' if ratio <= 3.0 else 'off'} the front)",
            file=out,
        )
    if truth is not None:
        print(
            f"truth: reference cells {[list(c) for c in truth.cells]} Richardson-extrapolated "
            f"({truth.time_s:.2f} s); vs 400-mode modal: {truth.crosscheck_T_heater_K:.1e} K, "
            f"{truth.crosscheck_radius_rel:.1e} relative radius",
            file=out,
        )


def plot_tradeoff(
    rows: Sequence[TradeoffRow],
    path: str | Path,
    *,
    tolerance: tuple[float, float] | None = None,
    title: str = "",
) -> Path:
    """Log-log runtime versus error, Pareto front drawn, automatic choice marked.

    Parameters
    ----------
    rows : sequence of TradeoffRow
    path : str or Path
        Output image file.
    tolerance : (float, float), optional
        The scene's (temperature [K], radius [-]) tolerance, drawn as horizontal lines.
    title : str
        Figure title.

    Returns
    -------
    Path
        The written file.
    """
    from matplotlib.ticker import NullFormatter

    from .plots import new_figure, save_figure

    floor, ceiling = 1e-12, 1e3  # errors outside are drawn on the edge and named in the title
    styles = {
        ("modes", True): ("o", "C0", "modes, static correction"),
        ("modes", False): ("s", "C1", "modes, no correction"),
        ("quadrature", True): ("^", "C2", "quadrature points"),
        ("quadrature", False): ("^", "C2", "quadrature points"),
        ("reference", None): ("D", "C3", "reference meshes"),
        ("auto", True): ("*", "k", "automatic choice"),
        ("auto", False): ("*", "k", "automatic choice"),
    }
    fig, grid = new_figure(1, 2, figsize=(11, 4.4))
    axes = grid[0]
    panels = (("err_T_heater_K", "max |ΔT_heater| [K]"), ("err_radius_rel", "max |ΔR| / R [-]"))
    for idx, (ax, (metric, ylabel)) in enumerate(zip(axes, panels, strict=True)):
        seen: set[str] = set()
        off_scale = []
        for r in rows:
            marker, color, name = styles[(r.sweep, r.static_correction)]
            err = float(getattr(r, metric))
            y = min(max(err, floor), ceiling) if math.isfinite(err) else ceiling
            if not floor <= err <= ceiling:
                off_scale.append(r.label)
            size = 160 if r.sweep == "auto" else 36
            ax.scatter(
                r.time_s,
                y,
                marker=marker,
                color=color,
                s=size,
                zorder=3 if r.sweep == "auto" else 2,
                label=None if name in seen else name,
            )
            seen.add(name)
        front = pareto_front(rows, metric)
        ax.step(
            [r.time_s for r in front],
            [min(max(float(getattr(r, metric)), floor), ceiling) for r in front],
            where="post",
            color="0.4",
            lw=1.0,
            label="Pareto front",
        )
        if tolerance is not None:
            ax.axhline(tolerance[idx], color="0.6", ls="--", lw=0.8, label="tolerance")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel("wall time [s]")
        ax.set_ylabel(ylabel)
        ax.grid(True, which="both", alpha=0.3)
        if off_scale:
            shown = ", ".join(off_scale[:3]) + (" …" if len(off_scale) > 3 else "")
            ax.set_title(
                f"{len(off_scale)} off scale (drawn at {floor:g} or {ceiling:g}): {shown}",
                fontsize=7,
            )
    axes[0].legend(fontsize=8, loc="best")
    if title:
        fig.suptitle(title)
    out = save_figure(fig, path)
    return out


def _write(rows: Sequence[TradeoffRow], truth: Truth, scene: Scene, folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    dicts = [r.as_dict() for r in rows]
    with (folder / "tradeoff.csv").open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(dicts[0]))
        writer.writeheader()
        writer.writerows(dicts)
    tol = scene.simulation.tolerance
    payload = {
        "scene": scene.name,
        "dt": scene.simulation.dt,
        "samples": int(truth.t.size),
        "tolerance": {"temperature": tol.temperature, "radius": tol.radius},
        "truth": {
            "cells": [list(c) for c in truth.cells],
            "time_s": truth.time_s,
            "crosscheck_T_heater_K": truth.crosscheck_T_heater_K,
            "crosscheck_radius_rel": truth.crosscheck_radius_rel,
        },
        "rows": dicts,
        "pareto_front": [r.label for r in pareto_front(rows)],
    }
    (folder / "tradeoff.json").write_text(json.dumps(payload, indent=2), encoding="utf-8")


def main(argv: Sequence[str] | None = None) -> int:
    """``lcegait tradeoff SCENE [--out DIR] [--dt DT] [--repeats N]``; returns the exit code.

    Writes ``tradeoff.csv``, ``tradeoff.json`` and ``tradeoff.png`` to ``DIR`` (default
    ``out/tradeoff/<scene name>``) and prints the table.  Bad input exits 2.
    """
    parser = argparse.ArgumentParser(
        prog="lcegait tradeoff",
        description="Trade-off study: runtime versus error of every fidelity knob on one scene.",
    )
    parser.add_argument("scene", help="scene TOML file or bundled scene name")
    parser.add_argument("--out", default=None, help="output folder (default out/tradeoff/NAME)")
    parser.add_argument("--dt", type=float, default=None, help="override the output spacing [s]")
    parser.add_argument("--repeats", type=int, default=5, help="timing repeats (best is kept)")
    args = parser.parse_args(None if argv is None else list(argv))
    try:
        scene = _with_dt(load_scene(args.scene), args.dt)
    except (SceneError, FileNotFoundError) as exc:
        print(f"lcegait: error: {exc}", file=sys.stderr)
        return 2
    rows, truth = tradeoff_study(scene, repeats=args.repeats)
    folder = Path(args.out) if args.out else Path("out") / "tradeoff" / scene.name
    _write(rows, truth, scene, folder)
    tol = scene.simulation.tolerance
    plot_tradeoff(
        rows,
        folder / "tradeoff.png",
        tolerance=(tol.temperature, tol.radius),
        title=f"{scene.name}: runtime vs error (dt = {scene.simulation.dt:g} s)",
    )
    print(
        f"{scene.name}: {truth.t.size} samples, dt = {scene.simulation.dt:g} s, tolerance "
        f"{tol.temperature:g} K / {tol.radius:g} relative"
    )
    print_table(rows, truth)
    print(f"wrote {folder / 'tradeoff.csv'}, {folder / 'tradeoff.json'}, {folder / 'tradeoff.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
