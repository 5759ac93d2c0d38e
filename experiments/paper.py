"""Reproductions of the seed paper's Figures 2–4 (``lcegait reproduce figN --out DIR``).

Each figure writes a PNG and its data as CSV and prints a table.  The printed and the calibrated
presets are both shown where the paper's anchors apply (Fig. 2); the parameter trends (Figs. 3–4)
are computed on the calibrated preset, the only one that reproduces the transient.
"""

from __future__ import annotations

import csv
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

import plant
from plant import Plant, Scene, load_scene, radius_mm, response_time

from .timing import progress_count

__all__ = [
    "ANCHORS",
    "FIGURES",
    "anchor_table",
    "fig2",
    "fig3",
    "fig4",
    "response_time_sweep",
    "run",
    "with_layer",
]

# the paper's numbers (constant 237 mW unless noted); "pulsed" = t0 = 25 s, tp = 20 s
ANCHORS: dict[str, float] = {
    "steady T_heater [°C]": 86.8,
    "steady radius [mm]": 3.921,
    "radius at 4 s [mm]": 102.8,
    "radius at 20 s [mm]": 4.7,
    "pulsed min radius, 3rd period [mm]": 4.2,
    "pulsed max radius at 75 s [mm]": 27.4,
}

_FIDELITY: dict[str, Any] = {"n_modes": 40, "quadrature_points": 16}


def with_layer(scene: Scene, index: int, **changes: Any) -> Scene:
    """A copy of ``scene`` with layer ``index`` changed (e.g. ``thickness=1e-3``)."""
    layers = list(scene.layers)
    layers[index] = replace(layers[index], **changes)
    return replace(scene, layers=tuple(layers))


def _write_csv(path: Path, header: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
    with path.open("w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f)
        writer.writerow(header)
        writer.writerows(rows)


def _constant(scene: Scene) -> Scene:
    return scene.with_schedule(plant.Schedule("constant"))


def _pulsed(scene: Scene) -> Scene:
    return scene.with_schedule(plant.Schedule("pulsed", period=25.0, on_time=20.0))


def anchor_values(scene: Scene) -> dict[str, float]:
    """The model's value of every paper anchor for a preset (high fidelity)."""
    p = Plant.build(_constant(scene), **_FIDELITY)
    steady = p.steady()
    const = p.respond([0.0], [1.0], [4.0, 20.0])
    starts, levels = plant.schedule_segments(_pulsed(scene).heater.schedule, 75.0)
    t3 = np.linspace(50.0, 75.0, 2501)
    pulsed = p.respond(starts, levels, t3)
    r3 = radius_mm(pulsed["curvature"])
    return {
        "steady T_heater [°C]": steady["T_heater"],
        "steady radius [mm]": float(radius_mm(np.array([steady["curvature"]]))[0]),
        "radius at 4 s [mm]": float(radius_mm(const["curvature"][:1])[0]),
        "radius at 20 s [mm]": float(radius_mm(const["curvature"][1:])[0]),
        "pulsed min radius, 3rd period [mm]": float(np.min(r3)),
        "pulsed max radius at 75 s [mm]": float(r3[-1]),
    }


def anchor_table(
    presets: Sequence[str] = ("paper-printed-pulsed", "paper-calibrated-pulsed"),
) -> list[dict[str, Any]]:
    """Rows: anchor, paper value, and each preset's value with its relative error."""
    values = {name: anchor_values(load_scene(name)) for name in presets}
    rows = []
    for key, paper in ANCHORS.items():
        row: dict[str, Any] = {"anchor": key, "paper": paper}
        for name in presets:
            v = values[name][key]
            row[name] = v
            row[f"{name} error"] = v / paper - 1.0
        rows.append(row)
    return rows


def _plot(path: Path, draw: Callable[[Any], None], nrows: int = 1, ncols: int = 1) -> None:
    from .plots import new_figure, save_figure

    fig, axes = new_figure(nrows, ncols, (5.0 * ncols, 3.6 * nrows))
    draw(axes)
    save_figure(fig, path, dpi=110)


def fig2(out: Path) -> list[dict[str, Any]]:
    """Interface temperature and radius vs time, constant and pulsed, both presets."""
    t = np.linspace(0.0, 75.0, 1501)
    series: dict[str, dict[str, NDArray[np.float64]]] = {}
    presets = ("paper-printed-pulsed", "paper-calibrated-pulsed")
    for i, name in enumerate(presets):
        base = load_scene(name)
        for kind, scene in (("constant", _constant(base)), ("pulsed", _pulsed(base))):
            res = plant.simulate(scene, times=t, **_FIDELITY)
            series[f"{name}/{kind}"] = {"T": res.T_heater, "R": res.radius_mm}
        progress_count("fig2", i + 1, len(presets))
    rows = [
        [float(ti), *[float(series[k][q][j]) for k in series for q in ("T", "R")]]
        for j, ti in enumerate(t)
    ]
    header = ["t_s", *[f"{k}/{q}" for k in series for q in ("T_heater_C", "radius_mm")]]
    _write_csv(out / "fig2.csv", header, rows)

    def draw(axes: Any) -> None:
        from .plots import draw_band, fit_radius_axes

        for col, kind in enumerate(("constant", "pulsed")):
            ax_t, ax_r = axes[0, col], axes[1, col]
            for name in presets:
                s = series[f"{name}/{kind}"]
                label = name.replace("paper-", "").replace("-pulsed", "")
                ax_t.plot(t, s["T"], label=label)
                ax_r.plot(t, s["R"], label=label)
            ax_t.set_title(f"{kind} heating, 237 mW")
            ax_t.set_ylabel("interface temperature [°C]")
            ax_r.set_ylabel("radius [mm]")
            ax_r.set_xlabel("time [s]")
        axes[0, 0].axhline(86.8, color="k", ls=":", lw=0.8, label="paper steady 86.8 °C")
        axes[1, 0].axhline(3.921, color="k", ls=":", lw=0.8, label="paper steady 3.921 mm")
        axes[1, 0].plot([4.0, 20.0], [102.8, 4.7], "k*", ms=9, label="paper 4 s / 20 s")
        draw_band(axes[1, 1], (4.2, 27.4), tolerance=0.0, name="paper band")
        for ax in axes[1]:
            fit_radius_axes([ax])
        for ax in axes.ravel():
            ax.legend(fontsize=7)

    _plot(out / "fig2.png", draw, 2, 2)
    table = anchor_table(presets)
    print(f"{'anchor':40s}{'paper':>9s}{'printed':>11s}{'err':>9s}{'calibrated':>12s}{'err':>9s}")
    for row in table:
        print(
            f"{row['anchor']:40s}{row['paper']:9.4g}{row[presets[0]]:11.4g}"
            f"{row[presets[0] + ' error']:+9.1%}{row[presets[1]]:12.4g}"
            f"{row[presets[1] + ' error']:+9.2%}"
        )
    return table


def fig3(out: Path) -> list[dict[str, Any]]:
    """Radius vs time for LCE thickness 0.5–1.5 mm and for modulus ratios E_PI/E_LCE."""
    base = _constant(load_scene("paper-calibrated-pulsed"))
    t = np.linspace(0.0, 60.0, 601)
    thicknesses = [0.5e-3, 0.75e-3, 1.0e-3, 1.25e-3, 1.5e-3]
    ratios = [1e3, 2e3, 5e3, 1e4, 2e4]
    cases: list[tuple[str, Scene]] = []
    cases += [(f"LCE {d * 1e3:.2f} mm", with_layer(base, 1, thickness=d)) for d in thicknesses]
    e_lce = base.layers[1].modulus
    cases += [(f"E_PI/E_LCE {r:g}", with_layer(base, 0, modulus=r * e_lce)) for r in ratios]
    radii: dict[str, NDArray[np.float64]] = {}
    for i, (label, scene) in enumerate(cases):
        radii[label] = plant.simulate(scene, times=t, **_FIDELITY).radius_mm
        progress_count("fig3", i + 1, len(cases))
    _write_csv(
        out / "fig3.csv",
        ["t_s", *radii],
        [[float(ti), *[float(radii[k][j]) for k in radii]] for j, ti in enumerate(t)],
    )

    def draw(axes: Any) -> None:
        from .plots import fit_radius_axes

        for ax, prefix, title in (
            (axes[0, 0], "LCE", "LCE thickness"),
            (axes[0, 1], "E_PI", "modulus ratio"),
        ):
            for label, r in radii.items():
                if label.startswith(prefix):
                    ax.plot(t, r, label=label)
            fit_radius_axes([ax], decades=3.0)  # the transient's trend spans more than a band
            ax.set_xlabel("heating time [s]")
            ax.set_ylabel("radius [mm]")
            ax.set_title(f"{title}\n(calibrated preset, 237 mW)", loc="left", fontsize=10)
            ax.legend(fontsize=7)

    _plot(out / "fig3.png", draw, 1, 2)
    rows = []
    print(f"{'case':22s}{'R(10 s) [mm]':>14s}{'R(30 s) [mm]':>14s}{'R(60 s) [mm]':>14s}")
    for label, r in radii.items():
        at = [float(np.interp(x, t, r)) for x in (10.0, 30.0, 60.0)]
        rows.append({"case": label, "R10": at[0], "R30": at[1], "R60": at[2]})
        print(f"{label:22s}{at[0]:14.4g}{at[1]:14.4g}{at[2]:14.4g}")
    return rows


def response_time_sweep(
    base: Scene,
    values: Sequence[float] | NDArray[np.float64],
    make: Callable[[Scene, float], Scene],
    label: str,
) -> list[float | None]:
    """Response time [s] (80 % of steady curvature) of ``make(base, v)`` for each value."""
    out: list[float | None] = []
    for i, v in enumerate(values):
        out.append(response_time(Plant.build(make(base, v), **_FIDELITY)))
        progress_count(label, i + 1, len(values))
    return out


def fig4(out: Path) -> list[dict[str, Any]]:
    """Response time vs LCE thickness, PI thickness and input power (calibrated preset)."""
    base = _constant(load_scene("paper-calibrated-pulsed"))
    sweeps: dict[str, tuple[NDArray[np.float64], list[float | None], str]] = {}
    lce = np.linspace(0.3e-3, 1.5e-3, 13)
    sweeps["LCE thickness [mm]"] = (
        lce * 1e3,
        response_time_sweep(base, lce, lambda s, v: with_layer(s, 1, thickness=v), "fig4 LCE"),
        "a",
    )
    pi_d = np.linspace(0.02e-3, 0.2e-3, 10)
    sweeps["PI thickness [mm]"] = (
        pi_d * 1e3,
        response_time_sweep(base, pi_d, lambda s, v: with_layer(s, 0, thickness=v), "fig4 PI"),
        "b",
    )
    power = np.linspace(0.1, 0.6, 26)
    sweeps["power [W]"] = (
        power,
        response_time_sweep(
            base, power, lambda s, v: replace(s, heater=replace(s.heater, power=v)), "fig4 power"
        ),
        "c",
    )
    rows: list[dict[str, Any]] = []
    for key, (x, tr, _) in sweeps.items():
        for xi, tri in zip(x, tr, strict=True):
            rows.append({"sweep": key, "value": float(xi), "response_time_s": tri})
    _write_csv(
        out / "fig4.csv",
        ["sweep", "value", "response_time_s"],
        [
            [r["sweep"], r["value"], "" if r["response_time_s"] is None else r["response_time_s"]]
            for r in rows
        ],
    )

    def draw(axes: Any) -> None:
        for ax, (key, (x, tr, tag)) in zip(axes[0], sweeps.items(), strict=True):
            y = np.array([np.nan if v is None else v for v in tr])
            ax.plot(x, y, "o-")
            ax.set_xlabel(key)
            ax.set_ylabel("response time [s]")
            ax.set_title(f"({tag}) calibrated preset")

    _plot(out / "fig4.png", draw, 1, 3)
    print(f"{'sweep':22s}{'value':>10s}{'response time [s]':>20s}")
    for r in rows:
        ti = r["response_time_s"]
        print(f"{r['sweep']:22s}{r['value']:10.4g}{'none' if ti is None else f'{ti:.4g}':>20s}")
    return rows


FIGURES: dict[str, Callable[[Path], list[dict[str, Any]]]] = {
    "fig2": fig2,
    "fig3": fig3,
    "fig4": fig4,
}


def run(name: str, out: str | Path) -> dict[str, list[dict[str, Any]]]:
    """Run one figure (``fig2``, ``fig3``, ``fig4``) or ``all`` into folder ``out``."""
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    names = list(FIGURES) if name == "all" else [name]
    unknown = [n for n in names if n not in FIGURES]
    if unknown:
        raise ValueError(f"unknown figure {unknown[0]!r} (choose from {', '.join(FIGURES)}, all)")
    results = {}
    for n in names:
        print(f"== {n} ==")
        results[n] = FIGURES[n](folder)
        print(f"wrote {folder / (n + '.png')} and {folder / (n + '.csv')}")
    return results
