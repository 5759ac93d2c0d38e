"""The seed paper's calibrated preset and the ``lcegait calibrate`` command.

:func:`paper_calibration` fits the LCE shrink curve of the seed paper (Cui et al. 2019) to its five
radius anchors with :func:`plant.calibrate`; :func:`write_paper_presets` writes the two bundled
presets ``paper-calibrated-constant`` and ``paper-calibrated-pulsed`` with a provenance header.
Why the LCE diffusivity is replaced and what the anchors fix is in docs/paper.md; reproduce with
``lcegait calibrate paper --write plant/scenes``.  :func:`main` is the ``lcegait calibrate``
command (docs/cli.md).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import textwrap
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

from plant import (
    CalibrationReport,
    Observation,
    Plant,
    ShrinkCurveParameters,
    calibrate,
    dump_scene_toml,
    read_observations_csv,
)
from plant.calibration_model import ObservationModel, shrink_curve_starts
from plant.calibration_parameters import Parameter
from plant.scene import Scene, Schedule, ShrinkCurve, load_scene

__all__ = [
    "PAPER_ANCHORS",
    "PAPER_CONSTANT",
    "PAPER_LCE_DIFFUSIVITY",
    "PAPER_PULSED",
    "PAPER_SMOOTHING",
    "main",
    "paper_calibration",
    "paper_observations",
    "paper_start_scene",
    "write_paper_presets",
]


#: (label, schedule kind, time [s] or "steady", radius [mm]) — Cui et al. 2019, Sec. 3 / Fig. 2.
PAPER_ANCHORS: tuple[tuple[str, str, float | str, float], ...] = (
    ("steady", "constant", "steady", 3.921),
    ("constant 4 s", "constant", 4.0, 102.8),
    ("constant 20 s", "constant", 20.0, 4.7),
    ("pulsed min 70 s", "pulsed", 70.0, 4.2),
    ("pulsed max 75 s", "pulsed", 75.0, 27.4),
)
PAPER_LCE_DIFFUSIVITY = 1.54e-6  # [m²/s], the value printed for gold (docs/paper.md)
PAPER_PULSED = Schedule("pulsed", period=25.0, on_time=20.0)
PAPER_CONSTANT = Schedule("constant")
_PAPER_SIGMA = 0.01  # relative: the 1 % acceptance band, used as a 1-σ reading uncertainty
_PAPER_START = ShrinkCurve((25.0, 40.0, 60.0, 80.0, 100.0), (0.0, 0.0, 0.08, 0.16, 0.24))
PAPER_SMOOTHING = 0.01  # tie-break weight (ShrinkCurveParameters.smoothing) of the paper fit


def paper_observations(sigma: float = _PAPER_SIGMA) -> list[Observation]:
    """The five radius anchors of the seed paper as observations (relative ``sigma`` [-])."""
    schedules = {"constant": PAPER_CONSTANT, "pulsed": PAPER_PULSED}
    return [
        Observation("radius_mm", t, value, sigma, schedules[kind], label)  # type: ignore[arg-type]
        for label, kind, t, value in PAPER_ANCHORS
    ]


def paper_start_scene(diffusivity: float = PAPER_LCE_DIFFUSIVITY) -> Scene:
    """The printed pulsed scene with the LCE diffusivity replaced [m²/s] (default 1.54e-6)."""
    printed = load_scene("paper-printed-pulsed")
    layers = tuple(
        replace(layer, diffusivity=diffusivity) if layer.shrink_strain is not None else layer
        for layer in printed.layers
    )
    return replace(printed, name="paper-calibrated-pulsed", layers=layers)


def _paper_fit(
    scene: Scene,
    obs: Sequence[Observation],
    curve: ShrinkCurve,
    weight: float,
    n_modes: int,
    quadrature_points: int,
) -> CalibrationReport:
    """One fit of the paper's shrink curve from ``curve`` with tie-break ``weight``."""
    spec = ShrinkCurveParameters(
        layer="LCE-CB",
        n_knees=2,
        lower_temperature=25.0,
        end_temperature=100.0,
        end_strain=0.24,
        initial=curve,
        smoothing=weight,
    )
    return calibrate(
        scene,
        obs,
        [spec],
        n_modes=n_modes,
        quadrature_points=quadrature_points,
        absolute_sigma=True,
        flag_residual=1.0,
    )


def _better(new: CalibrationReport, old: CalibrationReport | None) -> bool:
    """``new`` wins over ``old``: it converged where ``old`` did not, or has a lower cost."""
    if old is None or (new.success and not old.success):
        return True
    return new.success == old.success and new.cost < old.cost * (1 - 1e-9)


def paper_calibration(
    diffusivity: float = PAPER_LCE_DIFFUSIVITY,
    *,
    n_modes: int = 30,
    quadrature_points: int = 16,
    smoothing: float = PAPER_SMOOTHING,
    starts: Sequence[ShrinkCurve] | None = None,
) -> CalibrationReport:
    """Fit the LCE shrink curve to the paper's five radius anchors.

    Start: the printed pulsed scene with α_LCE = ``diffusivity``.  Fitted: onset, two knees
    (temperature and strain), with 0.24 at 100 °C fixed (:class:`plant.ShrinkCurveParameters`).
    Data: :data:`PAPER_ANCHORS` with a 1 % relative sigma each (treated as absolute, so the
    standard errors say how far each number moves for 1 % anchor uncertainty); data more than
    1 σ (= 1 %) off are flagged.

    The anchors leave one direction free (the onset and the first knee trade off along the line
    through the 75 s and 20 s points), and the problem has several local minima.  So the fit is
    run from the printed placeholder curve and from every data-driven start of
    :func:`plant.calibration_model.shrink_curve_starts`; the lowest cost wins (the first on a
    tie).  A small ``smoothing`` penalty on the slope jumps picks one curve out of the free
    direction.

    Parameters
    ----------
    diffusivity : float
        LCE diffusivity [m²/s]; the printed 1.27e-4 shows that no monotone curve fits.
    n_modes, quadrature_points : int
        Model fidelity [-].
    smoothing : float
        Tie-break weight, see :class:`plant.ShrinkCurveParameters` [-].
    starts : sequence of ShrinkCurve, optional
        Start curves (default: the printed placeholder resampled, then the data-driven ones).

    Returns
    -------
    CalibrationReport
        The best fit; ``info["starts"]`` lists the cost reached from every start and
        ``info["best_start"]`` the winner's index.  ``wall_time`` covers all starts.
    """
    clock = time.perf_counter()
    scene = paper_start_scene(diffusivity)
    obs = paper_observations()
    if starts is None:
        starts = [
            _PAPER_START,
            *shrink_curve_starts(
                scene,
                obs,
                2,
                lower_temperature=25.0,
                n_modes=n_modes,
                quadrature_points=quadrature_points,
            ),
        ]
    if not starts:
        raise ValueError("paper_calibration: no start curves")

    def fit(curve: ShrinkCurve, weight: float) -> CalibrationReport:
        return _paper_fit(scene, obs, curve, weight, n_modes, quadrature_points)

    # phase 1: data only, from every start
    phase1 = [fit(curve, 0.0) for curve in starts]
    costs = [rep.cost for rep in phase1]
    best: CalibrationReport | None = None
    best_index = 0
    for i, rep in enumerate(phase1):
        if _better(rep, best):
            best, best_index = rep, i
    assert best is not None
    if smoothing > 0 and best.success:
        best, best_index = _tie_break(phase1, best, best_index, smoothing, fit)
    best.info["starts"] = [
        {"temperature": list(c.temperature), "strain": list(c.strain), "cost": cost}
        for c, cost in zip(starts, costs, strict=True)
    ]
    best.info["best_start"] = best_index
    best.info["smoothing"] = smoothing
    best.wall_time = time.perf_counter() - clock
    return best


def _tie_break(
    phase1: Sequence[CalibrationReport],
    best: CalibrationReport,
    best_index: int,
    smoothing: float,
    fit: Callable[[ShrinkCurve, float], CalibrationReport],
) -> tuple[CalibrationReport, int]:
    """Phase 2: the tie-break by continuation (strong → final weight).

    Run from every phase-1 result within 5 % of the best cost; the lowest total cost wins (the
    first on a tie).  Returns the winner and the index of its start.
    """
    floor = best.cost
    final: CalibrationReport | None = None
    for i, rep in enumerate(phase1):
        if not (rep.success and rep.cost <= 1.05 * floor):
            continue
        for weight in [w for w in (1.0, 0.1) if w > smoothing] + [smoothing]:
            lce = rep.scene.layers[_lce_index(rep.scene)]
            assert lce.shrink_strain is not None
            rep = fit(lce.shrink_strain, weight)
        if _better(rep, final):
            final, best_index = rep, i
    if final is None:
        return best, best_index
    final.info["phase1_cost"] = floor
    return final, best_index


def _lce_index(scene: Scene) -> int:
    """Index of the layer with a shrink curve (the LCE)."""
    return next(i for i, la in enumerate(scene.layers) if la.shrink_strain is not None)


def _rounded_curve(curve: ShrinkCurve) -> ShrinkCurve:
    """The curve with knots rounded to 1e-4 K and 1e-7 strain (as stored in the presets)."""
    return ShrinkCurve(
        tuple(round(t, 4) for t in curve.temperature), tuple(round(s, 7) for s in curve.strain)
    )


def _paper_header(
    title: str, report: CalibrationReport, anchors: list[tuple[str, float, float]], t_steady: float
) -> str:
    """Provenance comment of the calibrated presets (``{duration}`` is filled in per file)."""
    lce = report.scene.layers[_lce_index(report.scene)]
    assert lce.shrink_strain is not None
    curve = lce.shrink_strain
    se = {p.name.split(".")[-1]: p.std_error for p in report.parameters}
    info = report.info
    n_starts = len(info.get("starts", [])) or 1

    def para(text: str) -> str:
        return textwrap.fill(
            " ".join(text.split()),
            96,
            initial_indent="  ",
            subsequent_indent="  ",
            break_on_hyphens=False,
        )

    knots = "\n".join(
        f"      {t:8.4f} degC  {e:.7f}"
        for t, e in zip(curve.temperature, curve.strain, strict=True)
    )
    rows = "\n".join(
        f"      {label:16s} paper {paper:6.4g} mm   model {model:8.5g} mm   "
        f"{100 * (model / paper - 1):+.3f} %"
        for label, paper, model in anchors
    )
    parts = [
        title,
        "Generated by experiments.calibration.write_paper_presets; reproduce with",
        "    lcegait calibrate paper --write plant/scenes",
        "Where every number comes from:",
        para(
            "Thicknesses, conductivities, PI diffusivity, moduli, h = 12 W/(m^2 K), T_air = 25 degC"
            " and power 0.237 W: as printed in the seed paper (Cui et al. 2019, Sec. 3). Heater"
            " area = strip area 17.0 mm x 9.4 mm (docs/scenes.md, docs/paper.md)."
        ),
        para(
            "LCE-CB diffusivity 1.54e-6 m^2/s: the value printed for gold. The printed LCE value"
            " 1.27e-4 is exactly gold's diffusivity, 317 / (19300 * 129), and with it no monotone"
            " shrink curve meets all five anchors (the best one misses by more than 40 %), so the"
            " two look swapped (docs/paper.md)."
        ),
        para(
            "Shrink curve (the fit of the paper's ref. 26 is not given): 0 up to a fitted onset,"
            " two fitted knees, 0.24 at 100 degC (the one published point); the 25 degC knot only"
            " marks zero strain:"
        ),
        knots,
        para(
            "Fitted with experiments.calibration.paper_calibration: scipy least_squares (trf) on a"
            " curve"
            " that is monotone by construction, residual ln(R_model / R_paper) / 1 %,"
            f" {info['n_modes']} modes with static correction, {info['quadrature_points']} Gauss"
            f" points across the LCE, from {n_starts} starts (the placeholder curve and"
            " data-driven ones). The five radius anchors (constant 0.237 W; pulsed t0 = 25 s,"
            " tp = 20 s, the caption of Fig. 2(e)):"
        ),
        rows,
        para(
            f"The anchors fix the upper knee (std. error {se.get('T_knee2', math.nan):.2g} K per"
            " 1 % anchor error) but not the onset and the first knee separately: they trade off"
            " along the line through the 75 s and 20 s points (std. errors"
            f" {se.get('T_onset', math.nan):.2g} K and {se.get('T_knee1', math.nan):.2g} K). A"
            f" tie-break penalty (weight {info.get('smoothing', 0.0):g} on the slope jumps at the"
            f" knees, {100 * info['penalty_cost'] / max(report.cost, 1e-300):.1f} % of the cost)"
            " picks the smoothest member; its first knee sits at the LCE temperature of the 75 s"
            " anchor (about 58 degC)."
        ),
        para(
            f"Steady heater temperature {t_steady:.2f} degC (paper 86.8 degC; docs/paper.md: the"
            " printed data fix it, no diffusivity or shrink curve changes it)."
        ),
        para("Simulation horizon {duration} s; dt and tolerance as in the printed presets."),
    ]
    return "\n".join(parts)


def write_paper_presets(
    folder: str | Path, report: CalibrationReport | None = None
) -> tuple[Path, Path]:
    """Write ``paper-calibrated-constant.toml`` (60 s) and ``paper-calibrated-pulsed.toml`` (75 s).

    Parameters
    ----------
    folder : str or Path
        Output folder (e.g. ``plant/scenes``).
    report : CalibrationReport, optional
        A :func:`paper_calibration` result (computed if omitted).

    Returns
    -------
    (Path, Path)
        The constant and pulsed files.  The fitted knots are rounded to 1e-4 K and 1e-7 strain;
        the anchors in the header comment are recomputed with the rounded curve.

    Raises
    ------
    RuntimeError
        If the calibration failed or an anchor is off by more than 1 %.
    """
    rep = report if report is not None else paper_calibration()
    if not rep.fits_data:
        raise RuntimeError(
            "paper calibration did not fit every anchor within 1 %:\n" + rep.to_text()
        )
    layers = tuple(
        replace(layer, shrink_strain=_rounded_curve(layer.shrink_strain))
        if layer.shrink_strain is not None
        else layer
        for layer in rep.scene.layers
    )
    fitted = replace(rep.scene, layers=layers)
    model = ObservationModel(
        paper_observations(), rep.info["n_modes"], rep.info["quadrature_points"]
    )
    values = model.values(fitted)
    anchors = [
        (lab, val, float(v)) for (lab, _, _, val), v in zip(PAPER_ANCHORS, values, strict=True)
    ]
    worst = max(abs(v / p - 1) for _, p, v in anchors)
    if worst > 0.01:
        raise RuntimeError(f"rounded preset misses an anchor by {100 * worst:.3f} %")
    t_steady = Plant.build(fitted, n_modes=rep.info["n_modes"]).steady()["T_heater"]
    folder = Path(folder)
    constant = replace(
        fitted.with_schedule(PAPER_CONSTANT),
        name="paper-calibrated-constant",
        simulation=replace(fitted.simulation, duration=60.0),
    )
    pulsed = replace(
        fitted.with_schedule(PAPER_PULSED),
        name="paper-calibrated-pulsed",
        simulation=replace(fitted.simulation, duration=75.0),
    )
    title_c = "Seed paper (Cui et al. 2019), calibrated as in docs/paper.md, constant heating."
    title_p = (
        "Seed paper (Cui et al. 2019), calibrated as in docs/paper.md, pulsed heating "
        "t0 = 25 s, tp = 20 s."
    )
    header = _paper_header("{title}", rep, anchors, t_steady)
    path_c = dump_scene_toml(
        constant,
        folder / "paper-calibrated-constant.toml",
        header.replace("{title}", title_c).replace("{duration}", "60"),
    )
    path_p = dump_scene_toml(
        pulsed,
        folder / "paper-calibrated-pulsed.toml",
        header.replace("{title}", title_p).replace("{duration}", "75"),
    )
    return path_c, path_p


def _parser() -> argparse.ArgumentParser:
    """The parser of ``lcegait calibrate``."""
    parser = argparse.ArgumentParser(
        prog="lcegait calibrate",
        description="Least-squares calibration of scene parameters from measured data.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    paper = sub.add_parser("paper", help="fit the seed paper's shrink curve to its five anchors")
    paper.add_argument("--alpha", type=float, default=PAPER_LCE_DIFFUSIVITY, help="LCE α [m²/s]")
    paper.add_argument("--write", metavar="DIR", help="write the two calibrated presets here")
    paper.add_argument("--json", action="store_true", help="print the report as JSON")
    fit = sub.add_parser("fit", help="fit scene parameters to CSV data")
    fit.add_argument("scene", help="starting scene, a TOML file or bundled name")
    fit.add_argument(
        "--data",
        action="append",
        required=True,
        metavar="CSV",
        help="observations CSV (plant.read_observations_csv); repeat for several files",
    )
    fit.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="KEY_PATH",
        help="dotted key path to fit, e.g. layers.1.diffusivity or environment.h_top",
    )
    fit.add_argument("--shrink", metavar="LAYER", help="also fit this layer's shrink curve")
    fit.add_argument(
        "--knees", type=int, default=2, help="interior knees of the fitted shrink curve (default 2)"
    )
    fit.add_argument("--out", metavar="TOML", help="write the fitted scene here")
    fit.add_argument("--json", action="store_true", help="print the report as JSON")
    return parser


def _run(args: argparse.Namespace) -> CalibrationReport:
    """Run the parsed command and return its report (errors propagate)."""
    if args.command == "paper":
        report = paper_calibration(args.alpha)
        if args.write:
            if args.alpha != PAPER_LCE_DIFFUSIVITY:
                raise ValueError("--write is only for the calibrated α = 1.54e-6 m²/s")
            for p in write_paper_presets(args.write, report):
                print(f"wrote {p}", file=sys.stderr)
        return report
    obs = [o for path in args.data for o in read_observations_csv(path)]
    params: list[Parameter | str] = list(args.param)
    if args.shrink is not None:
        layer: int | str = int(args.shrink) if args.shrink.isdigit() else args.shrink
        params.append(ShrinkCurveParameters(layer=layer, n_knees=args.knees))
    report = calibrate(args.scene, obs, params)
    if args.out:
        dump_scene_toml(
            report.scene, args.out, "Fitted by lcegait calibrate fit\n" + report.to_text()
        )
    return report


def main(argv: Sequence[str] | None = None) -> int:
    """``lcegait calibrate``: the paper's preset or a fit to CSV data.

    ``paper [--alpha A] [--write DIR] [--json]``
        The five-anchor fit of the seed paper; ``--write`` writes the two presets.
    ``fit SCENE --data CSV [--data CSV ...] --param KEY_PATH [...] [--shrink LAYER] [--knees K]
    [--out TOML] [--json]``
        Fit dotted key paths (``--param layers.1.diffusivity``; the syntax of
        :func:`plant.override`) and optionally a monotone shrink curve to CSV data.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments after ``calibrate`` (default ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit status: 0 on success, 1 if the fit failed or left data flagged, 2 on bad input.
    """
    args = _parser().parse_args(argv)
    try:
        report = _run(args)
    except (ValueError, KeyError, FileNotFoundError, RuntimeError) as exc:
        print(f"lcegait calibrate: error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(report.to_dict(), indent=1) if args.json else report.to_text())
    return 0 if report.fits_data else 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
