"""The ``lcegait`` command line.

Subcommands
-----------
``simulate SCENE [--json] [--reference] [--plot FILE] [--n-modes N] [--no-static-correction]
[--quadrature N]``
    Simulate a scene (a TOML path or a bundled name) and print a summary or one JSON object;
    ``--plot`` titles the figure with the scene's name, and with ``--reference`` overlays the
    modal model on the reference solver.
``scenes``
    List the bundled scenes.
``design [SCENE] [--controller NAME ...] [--plant KEY=VALUE ...] [--sensor KEY=VALUE ...]
[--cycles N] [--json]``
    Design feedforward, PI and cycle-to-cycle gait controllers (or only the ``--controller``
    names) on the nominal scene (default ``gait-default``) and evaluate them on the true strip;
    an infeasible band exits 3.
``optimize [SCENE] [--objective energy|rate] [--plant KEY=VALUE ...] [--json] [--compare]``
    The CasADi optimal periodic gait (checked on the exact model) and the paper-style schedule;
    ``--compare`` also runs the comparison with the PI, cycle and MPC controllers (plots).
``demo [--out DIR]``
    The main job: ``design`` on ``gait-default`` for every band-tracking mismatch case, with
    tables and plots.
``reproduce {fig2,fig3,fig4,all} [--out DIR]``
    The seed paper's figures: PNG + CSV + a printed table each.
``calibrate paper [--write DIR] [--json]`` / ``calibrate fit SCENE --data CSV --param PATH ...``
    Least-squares calibration (see :mod:`experiments.calibration`); ``paper`` regenerates the
    presets; ``PATH`` is a dotted key path such as ``layers.1.diffusivity``.
``tradeoff SCENE [--out DIR] [--dt DT]``
    Runtime versus error of every fidelity knob, with the automatic choice marked.
``sweep SCENE --grid KEY=START:STOP:N ... [--csv FILE] [--json] [--workers N | --scheduler
ADDRESS]``
    Steady heater temperature, steady radius and response time over a grid of overrides
    (:func:`plant.design_sweep`); CSV on standard output unless ``--csv`` or ``--json``;
    chunks of scenes go to local workers or a Dask cluster with ``--workers``/``--scheduler``.
``certify SCENE --controller NAME [--uncertainty FILE] [--samples N] [--seed S] [--cycles C]
[--workers N | --scheduler ADDRESS] [--json]``
    The band a controller keeps on every strip of the scene's uncertainty set
    (:func:`controllers.certify`); an infeasible nominal design exits 3.

``--version`` prints the installed version.  Bad input (a scene error, a missing file) prints
one line ``lcegait: error: ...`` and exits 2.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from plant import finite_or_none, jsonable

from .timing import progress

# where emit_json writes: the real standard output while native_output_to_stderr is active
_json_stream: list[TextIO] = []


@contextmanager
def native_output_to_stderr() -> Iterator[None]:
    """Send everything but the JSON object to standard error while the block runs.

    Compiled solvers print outside the package's control: CasADi's Python build through
    ``sys.stdout`` (qpOASES banners and errors, IPOPT, timing tables), and C code straight to
    file descriptor 1. Either would corrupt the one JSON object ``--json`` promises on standard
    output. Inside the block ``sys.stdout`` is ``sys.stderr`` and descriptor 1 points at
    standard error; :func:`emit_json` writes to the real standard output. Only the descriptor
    switch is skipped when the streams have no descriptors (captured by a test runner, or an
    embedding host).
    """
    stream: TextIO = sys.stdout
    saved: int | None = None
    try:
        out_fd, err_fd = stream.fileno(), sys.stderr.fileno()
    except (OSError, ValueError):  # no descriptors behind the streams
        out_fd = err_fd = -1
    stream.flush()
    if out_fd >= 0 and stream is sys.__stdout__:
        saved = os.dup(out_fd)
        os.dup2(err_fd, out_fd)
    real = stream if saved is None else open(saved, "w", encoding=stream.encoding, closefd=True)
    _json_stream.append(real)
    sys.stdout = sys.stderr
    try:
        yield
    finally:
        sys.stdout = stream
        _json_stream.pop()
        if saved is not None:
            _flush_c_stdio()  # printf output still buffered in C goes to standard error too
            real.flush()
            os.dup2(real.fileno(), out_fd)
            real.close()


def emit_json(obj: Any, indent: int | None = None) -> None:
    """Write one JSON object and a newline to the real standard output.

    Parameters
    ----------
    obj : object
        JSON-serialisable (no NaN or infinity: ``allow_nan=False``).
    indent : int, optional
        Indentation of :func:`json.dumps` (default one line).
    """
    out = _json_stream[-1] if _json_stream else sys.stdout
    out.write(json.dumps(obj, indent=indent, allow_nan=False) + "\n")
    out.flush()


def _flush_c_stdio() -> None:
    try:
        import ctypes

        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError, TypeError):  # no C library handle on this platform
        pass


def plain_help(text: str) -> str:
    """``text`` without reStructuredText markup, for argparse help.

    ``:role:`target``` becomes ``target`` and double or single backticks are dropped, so a
    docstring line reads cleanly in a terminal.
    """
    text = re.sub(r":[\w:.-]+:`~?([^`]*)`", r"\1", text)
    return text.replace("``", "").replace("`", "")


def package_version() -> str:
    """The installed ``lcegait`` version, else the one in the source tree's pyproject.toml."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("lcegait")
    except PackageNotFoundError:
        import tomllib

        pyproject = Path(__file__).resolve().parents[1] / "pyproject.toml"
        try:
            return str(tomllib.loads(pyproject.read_text())["project"]["version"])
        except (OSError, KeyError, tomllib.TOMLDecodeError):
            return "unknown"


# seconds between progress lines; a run that ends (or fails) sooner prints none, so bad input
# stays one line on stderr
PROGRESS_EVERY = 5.0


@contextmanager
def _heartbeat(label: str, message: str, every: float | None = None) -> Iterator[None]:
    """Progress lines on stderr while a long step runs: elapsed time every ``every`` s, then done.

    Nothing is printed if the step ends within ``every`` seconds; no "done" line after an error.
    """
    every = PROGRESS_EVERY if every is None else every
    start = time.perf_counter()
    stop = threading.Event()
    beats = 0

    def beat() -> None:
        nonlocal beats
        while not stop.wait(every):
            beats += 1
            progress(label, f"{message}: {time.perf_counter() - start:.0f} s")

    thread = threading.Thread(target=beat, daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()
    if beats:
        progress(label, f"done in {time.perf_counter() - start:.1f} s")


def simulation_report(
    scene_source: str,
    *,
    reference: bool = False,
    n_modes: int | None = None,
    static_correction: bool | None = None,
    quadrature_points: int | None = None,
) -> tuple[dict[str, Any], Any]:
    """Run one simulation and build the JSON report of ``lcegait simulate``.

    Parameters
    ----------
    scene_source : str
        Path of a scene TOML file or a bundled scene name.
    reference : bool
        Use the method-of-lines reference solver instead of the modal model.
    n_modes, static_correction, quadrature_points : optional
        Force the modal model's fidelity.

    Returns
    -------
    report : dict
        Keys ``t``, ``T_heater``, ``T_max``, ``curvature``, ``radius_mm`` (``None`` for an
        infinite radius), ``steady`` {``T_heater`` [°C], ``radius_mm``}, ``response_time`` [s]
        (``None`` if the steady curvature is 0) and ``info``.  ``steady`` and ``response_time``
        refer to constant heating at ``heater.power`` whatever the schedule.
    result : plant.Result
        The simulation itself.
    """
    import plant
    from plant.ladder import decide_model

    scene = plant.load_scene(scene_source)
    if not scene.geometry.one_d and decide_model(scene).model == "fem2d":
        if reference:
            raise ValueError(
                f"--reference: the reference solver is 1-D and scene {scene.name!r} needs the "
                "2-D strip model (run it without --reference)"
            )
        # plant.simulate refuses 1-D fidelity options on the 2-D model, naming them
        result = plant.simulate(
            scene,
            n_modes=n_modes,
            static_correction=static_correction,
            quadrature_points=quadrature_points,
        )
        return _two_d_report(result)
    choice = plant.choose_fidelity(
        scene,
        n_modes=n_modes,
        static_correction=static_correction,
        quadrature_points=quadrature_points,
    )
    if reference:
        result = plant.reference_simulate(scene)
    else:
        from plant import simulate_choice

        result = simulate_choice(choice)
    steady = choice.plant.steady(1.0)
    report = {
        "t": result.t.tolist(),
        "T_heater": result.T_heater.tolist(),
        "T_max": result.T_max.tolist(),
        "curvature": result.curvature.tolist(),
        "radius_mm": jsonable(np.asarray(result.radius_mm, dtype=float)),
        "steady": {
            "T_heater": steady["T_heater"],
            "radius_mm": finite_or_none(plant.radius_mm(np.array([steady["curvature"]]))[0]),
        },
        "response_time": plant.response_time(choice.plant),
        "info": jsonable(result.info),
    }
    return report, result


def _two_d_report(result: Any) -> tuple[dict[str, Any], Any]:
    """:func:`simulation_report` of a scene the fidelity ladder runs on the 2-D strip model.

    ``steady`` and ``response_time`` are the 1-D model's quantities, which the ladder says are
    wrong for this strip: they are ``null`` (``info["ladder"]`` says why).
    """
    import plant

    report = {
        "t": result.t.tolist(),
        "T_heater": result.T_heater.tolist(),
        "T_max": result.T_max.tolist(),
        "curvature": result.curvature.tolist(),
        "radius_mm": jsonable(np.asarray(plant.radius_mm(result.curvature), dtype=float)),
        "steady": {"T_heater": None, "radius_mm": None},
        "response_time": None,
        "info": jsonable(result.info),
    }
    return report, result


def _fmt(value: float | None) -> str:
    return "none" if value is None else f"{value:.4g}"


def _summary(scene_name: str, report: dict[str, Any]) -> str:
    t = np.asarray(report["t"])
    radius = np.array([np.inf if r is None else r for r in report["radius_mm"]])
    info = report["info"]
    lines = [
        f"scene            {scene_name}",
        f"model            {info.get('model')}  modes={info.get('n_modes', '-')}  "
        f"static_correction={info.get('static_correction', '-')}  "
        f"quadrature={info.get('quadrature_points', '-')}",
        f"samples          {t.size} over {t[-1]:g} s",
        f"T_heater  final  {report['T_heater'][-1]:.3f} °C   max {max(report['T_heater']):.3f} °C",
        f"T_max     max    {max(report['T_max']):.3f} °C",
        f"radius    min    {radius.min():.4g} mm   final {radius[-1]:.4g} mm",
        _steady_line(report),
        f"wall time        {info.get('wall_time_s', float('nan')) * 1e3:.1f} ms",
    ]
    ladder = info.get("ladder")
    if isinstance(ladder, dict):
        lines.insert(2, f"why this model   {ladder.get('reason')}")
    return "\n".join(lines)


def _steady_line(report: dict[str, Any]) -> str:
    steady = report["steady"]
    if steady["T_heater"] is None:  # a 2-D run: these are the 1-D model's quantities
        return "steady (constant heating): n/a (1-D quantities; this scene ran on the 2-D model)"
    time = report["response_time"]
    response = "none (the strip stays flat)" if time is None else f"{time:.4g} s"
    return (
        f"steady (constant heating): T_heater {steady['T_heater']:.3f} °C, "
        f"radius {_fmt(steady['radius_mm'])} mm, response time {response}"
    )


def _plot_simulation(args: argparse.Namespace, result: Any, report: dict[str, Any]) -> None:
    """The ``--plot`` figure: radius, heater power and temperatures, titled by scene name.

    With ``--reference`` the modal model (at the same fidelity options) is overlaid on the
    reference solver, both labelled; the scene's ``[control]`` band is drawn when it has one.
    """
    import plant

    from .plots import plot_results

    scene = plant.load_scene(args.scene)

    def modal_label(res: Any) -> str:
        return f"modal model (N={res.info.get('n_modes')})"

    results = [result]
    labels = ["reference solver" if args.reference else modal_label(result)]
    if args.reference:
        modal = plant.simulate(
            scene,
            n_modes=args.n_modes,
            static_correction=False if args.no_static_correction else None,
            quadrature_points=args.quadrature,
        )
        results.append(modal)
        labels.append(modal_label(modal))
    t_end = max(float(res.t[-1]) for res in results)
    starts, levels = plant.schedule_segments(scene.heater.schedule, max(t_end, 1e-9))
    band = scene.control.band_mm if scene.control is not None else None
    plot_results(
        results,
        labels,
        args.plot,
        title=scene.name,
        band_mm=band,
        power=(starts, levels * scene.heater.power),
    )


def _require_count(option: str, value: int | None, least: int) -> None:
    """Refuse an integer option below ``least``, naming the option (``--cycles: ...``)."""
    if value is not None and value < least:
        raise ValueError(f"{option}: must be an integer >= {least}, got {value!r}")


def _check_plot_path(path: str | None) -> None:
    """Refuse a ``--plot`` file type matplotlib cannot write, before any run (not after it)."""
    if path is None:
        return
    from matplotlib.backend_bases import FigureCanvasBase

    kind = Path(path).suffix.lower().lstrip(".")
    supported = FigureCanvasBase.get_supported_filetypes()
    if kind and kind not in supported:  # no suffix: matplotlib writes PNG
        kinds = ", ".join(sorted(supported))
        raise ValueError(f"--plot {path!r}: cannot write a .{kind} file (use one of {kinds})")


def _cmd_simulate(args: argparse.Namespace) -> int:
    _require_count("--n-modes", args.n_modes, 1)
    _require_count("--quadrature", args.quadrature, 1)
    _check_plot_path(args.plot)
    report, result = simulation_report(
        args.scene,
        reference=args.reference,
        n_modes=args.n_modes,
        static_correction=False if args.no_static_correction else None,
        quadrature_points=args.quadrature,
    )
    if args.plot:
        _plot_simulation(args, result, report)
    if args.json:
        emit_json(report)
    else:
        print(_summary(args.scene, report))
    return 0


def _cmd_scenes(args: argparse.Namespace) -> int:
    import plant

    for name in plant.bundled_scenes():
        print(name)
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    from .gait_regulation import run_main_job

    _require_count("--cycles", args.cycles, 1)

    run_main_job(args.scene, args.out, args.cycles)
    return 0


def _key_values(items: Sequence[str] | None, option: str) -> dict[str, float]:
    out: dict[str, float] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"{option} {item!r}: expected KEY=VALUE")
        if key in out:  # the later value would silently replace the earlier one
            raise ValueError(f"{option} {key}: given twice")
        try:
            out[key] = float(value)
        except ValueError:
            raise ValueError(f"{option} {key}: expected a number, got {value!r}") from None
        if not math.isfinite(out[key]):
            raise ValueError(f"{option} {key}: must be finite, got {value!r}")
    return out


_SENSOR_KEYS = {"noise", "bias", "dropout", "seed"} | {
    f"curvature.{key}" for key in ("rate", "noise", "latency", "dropout")
}


def _check_sensor(sensor: dict[str, float]) -> None:
    """Refuse bad ``--sensor`` values by the option's name (``--sensor noise: ...``)."""
    import re

    from controllers import CurvatureSensor, HeaterSensor

    seed = sensor.get("seed", 0.0)
    if not (seed >= 0 and float(seed).is_integer()):
        raise ValueError(f"--sensor seed: must be an integer >= 0, got {seed!r}")
    settings = {k: v for k, v in sensor.items() if k != "seed" and not k.startswith("curvature.")}
    camera = {k[len("curvature.") :]: v for k, v in sensor.items() if k.startswith("curvature.")}
    try:
        HeaterSensor(**settings, seed=int(sensor.get("seed", 0)))
        if camera:
            CurvatureSensor(  # the rate is only checked if given
                rate=camera.get("rate", 10.0),
                noise=camera.get("noise", 0.0),
                latency=camera.get("latency", 0.0),
                dropout=camera.get("dropout", 0.0),
            )
    except ValueError as exc:
        # the classes name their field ("HeaterSensor.noise must be ..."); the CLI the option
        text = re.sub(r"^HeaterSensor\.(\w+) ", r"--sensor \1: ", str(exc))
        text = re.sub(r"^CurvatureSensor\.(\w+) ", r"--sensor curvature.\1: ", text)
        raise ValueError(text) from None


def _cmd_design(args: argparse.Namespace) -> int:
    from .gait_regulation import check_controller_names, design_report, run_main_job

    _require_count("--cycles", args.cycles, 1)
    names = None if args.controller is None else check_controller_names(args.controller)
    overrides = _key_values(args.plant, "--plant")
    sensor = _key_values(args.sensor, "--sensor")
    unknown = sorted(set(sensor) - _SENSOR_KEYS)
    if unknown:
        raise ValueError(
            f"--sensor {unknown[0]}: unknown key (allowed: {', '.join(sorted(_SENSOR_KEYS))})"
        )
    _check_sensor(sensor)
    if args.json or overrides or sensor:
        if names is None:  # the scene's defaults (the curvature loop with a camera) and the MPC
            import plant
            from controllers.registry import scene_controllers

            count = len(scene_controllers(plant.load_scene(args.scene))) + 1
        else:
            count = len(names)
        with _heartbeat("design", f"designing and running {count} controllers on {args.scene}"):
            report = design_report(args.scene, overrides, sensor, args.cycles, names=names)
        if args.json:
            emit_json(jsonable(report))
        else:
            print(json.dumps(jsonable(report), indent=2, allow_nan=False))
        return 0 if report["feasible"] else 3
    from controllers import Infeasible

    try:
        run_main_job(args.scene, args.out, args.cycles, names)
    except Infeasible as exc:  # as with --json: an unreachable band is exit 3, not bad input
        print(f"lcegait: infeasible: {exc.reason}", file=sys.stderr)
        return 3
    return 0


def _cmd_optimize(args: argparse.Namespace) -> int:
    from .optimize import optimize_report, run_comparison

    overrides = _key_values(args.plant, "--plant")
    report = optimize_report(args.scene, args.objective, overrides)
    if args.json:
        emit_json(jsonable(report))
    else:
        keys = (
            "success",
            "objective",
            "period_s",
            "min_radius_mm",
            "max_radius_mm",
            "energy_per_mm_J",
            "speed_mm_s",
            "solve_time_s",
            "paper_schedule",
        )
        for key in keys:
            print(f"{key:18s} {jsonable(report.get(key))}")
        if not report["success"]:
            print(f"{'reason':18s} {report.get('reason')}")
    if args.compare:
        run_comparison(args.scene, args.out)
    return 0 if report["success"] else 3


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from .paper import run

    run(args.figure, args.out)
    return 0


def _grid_axis(item: str) -> tuple[str, Any]:
    """``KEY=START:STOP:N`` of ``lcegait sweep --grid`` as (key, N linspace values)."""
    key, sep, spec = item.partition("=")
    parts = spec.split(":")
    if not sep or not key or len(parts) != 3:
        raise ValueError(f"--grid {item!r}: expected KEY=START:STOP:N")
    try:
        start, stop, count = float(parts[0]), float(parts[1]), int(parts[2])
    except ValueError:
        raise ValueError(f"--grid {key}: expected numbers START:STOP and an integer N") from None
    if count < 1 or not (math.isfinite(start) and math.isfinite(stop)):
        raise ValueError(f"--grid {key}: needs finite START, STOP and N >= 1, got {spec!r}")
    return key, np.linspace(start, stop, count)


def _cmd_sweep(args: argparse.Namespace) -> int:
    import plant

    from .certify import open_executor
    from .timing import progress_count

    grid: dict[str, Any] = {}
    for item in args.grid or []:
        key, values = _grid_axis(item)
        if key in grid:  # a second --grid of one key would silently replace the first
            raise ValueError(f"--grid {key}: given twice")
        grid[key] = values
    folder = Path(args.csv or ".").resolve().parent
    if args.csv and not folder.is_dir():  # refused before the sweep, not after it
        raise ValueError(f"--csv {args.csv!r}: the folder {str(folder)!r} does not exist")
    executor = open_executor(args.workers, args.scheduler)
    try:
        result = plant.design_sweep(
            args.scene,
            grid,
            executor=None if isinstance(executor, plant.SerialExecutor) else executor,
            progress=lambda done, total: progress_count("sweep", done, total),
        )
    finally:
        executor.close()
    if args.csv:
        result.to_csv(args.csv)
    if args.json:
        emit_json(result.to_dict())
    elif not args.csv:
        sys.stdout.write(result.csv_text())
    return 0


def _cmd_certify(args: argparse.Namespace) -> int:
    from controllers import Infeasible

    from .certify import certify_report, format_certificate

    _check_plot_path(args.plot)
    try:
        report = certify_report(
            args.scene,
            args.controller,
            uncertainty_file=args.uncertainty,
            samples=args.samples,
            seed=args.seed,
            cycles=args.cycles,
            workers=args.workers,
            scheduler=args.scheduler,
            search_steps=args.search_steps,
            physics_checks=args.physics_checks,
            plot=args.plot,
        )
    except Infeasible as exc:
        print(f"lcegait: infeasible: {exc.reason}", file=sys.stderr)
        return 3
    if args.json:
        emit_json(report)
    else:
        print(format_certificate(report))
    return 0


def _add_certify(sub: Any) -> None:
    """The ``certify`` subcommand's arguments."""
    cert = sub.add_parser("certify", help="certify a controller on the scene's uncertainty set")
    cert.add_argument("scene", help="nominal scene, TOML file or bundled name with a band")
    cert.add_argument(
        "--controller", required=True, metavar="NAME", help="feedforward, pi, cycle, mpc, curvature"
    )
    cert.add_argument(
        "--uncertainty", metavar="FILE", help="TOML file whose [uncertainty] replaces the scene's"
    )
    cert.add_argument("--samples", type=int, default=64, help="Sobol points (default 64)")
    cert.add_argument("--seed", type=int, default=0, help="seed of the sample and the noise")
    cert.add_argument(
        "--cycles", type=int, default=15, help="gait periods per run, 3 of them start-up"
    )
    cert.add_argument(
        "--search-steps", type=int, default=2, help="local worst-case search steps (default 2)"
    )
    cert.add_argument(
        "--physics-checks",
        type=int,
        default=4,
        help="optimiser checks at the worst failing points, a few s each (default 4)",
    )
    where = cert.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, help="local workers (a Dask cluster if installed)")
    where.add_argument("--scheduler", metavar="ADDRESS", help="join a running Dask scheduler")
    cert.add_argument(
        "--plot", metavar="FILE", help="save the radius traces of the two worst strips (PNG)"
    )
    cert.add_argument("--json", action="store_true", help="one JSON object (docs/cli.md)")
    cert.set_defaults(func=_cmd_certify)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``lcegait``."""
    parser = argparse.ArgumentParser(
        prog="lcegait", description=plain_help(__doc__.splitlines()[0])
    )
    parser.add_argument("--version", action="version", version=f"lcegait {package_version()}")
    sub = parser.add_subparsers(dest="command", required=True)

    sim = sub.add_parser("simulate", help="simulate a scene")
    sim.add_argument("scene", help="scene TOML file or bundled scene name")
    sim.add_argument("--json", action="store_true", help="print one JSON object")
    sim.add_argument("--reference", action="store_true", help="use the reference solver")
    sim.add_argument("--plot", metavar="FILE", help="save a PNG plot")
    sim.add_argument("--n-modes", type=int, help="force the number of modes")
    sim.add_argument(
        "--no-static-correction", action="store_true", help="drop the static correction"
    )
    sim.add_argument("--quadrature", type=int, help="force Gauss points across active layers")
    sim.set_defaults(func=_cmd_simulate)

    scenes = sub.add_parser("scenes", help="list bundled scenes")
    scenes.set_defaults(func=_cmd_scenes)

    rep = sub.add_parser("reproduce", help="reproduce the seed paper's figures")
    rep.add_argument(
        "figure", choices=["fig2", "fig3", "fig4", "all"], help="which figure (all: every one)"
    )
    rep.add_argument("--out", default="out/paper", help="output folder")
    rep.set_defaults(func=_cmd_reproduce)

    # these commands keep their own parsers (experiments.calibration.main, .tradeoff.main)
    sub.add_parser("calibrate", help="fit scene parameters to data", add_help=False)
    sub.add_parser("tradeoff", help="runtime vs error of every fidelity knob", add_help=False)
    sub.add_parser(
        "validity", help="when is 1-D enough: 1-D vs the 2-D strip (lcegait[fem])", add_help=False
    )

    design = sub.add_parser("design", help="design and evaluate gait controllers")
    design.add_argument(
        "scene",
        nargs="?",
        default="gait-default",
        help="nominal scene, a TOML file or bundled name with a [control] band (default: "
        "gait-default)",
    )
    design.add_argument(
        "--plant",
        action="append",
        metavar="KEY=VALUE",
        help="true-plant override (h_top, h_bottom, ambient, power_max, layers.N.KEY)",
    )
    design.add_argument(
        "--sensor",
        action="append",
        metavar="KEY=VALUE",
        help="sensor model: noise [K RMS], bias [K], dropout [-], seed",
    )
    design.add_argument(
        "--controller",
        action="append",
        metavar="NAME",
        help="evaluate only this controller (repeatable): feedforward, pi, cycle, mpc, curvature "
        "(controllers.CONTROLLER_NAMES)",
    )
    design.add_argument("--cycles", type=int, default=12, help="cycles after start-up")
    design.add_argument(
        "--json",
        action="store_true",
        help="one JSON object: feasible and each controller's metrics (exit 3 if infeasible)",
    )
    design.add_argument("--out", default="out/design", help="folder for the plots")
    design.set_defaults(func=_cmd_design)

    opt = sub.add_parser("optimize", help="CasADi optimal periodic gait")
    opt.add_argument(
        "scene",
        nargs="?",
        default="gait-default",
        help="scene with a [control] band, TOML file or bundled name (default: gait-default)",
    )
    opt.add_argument(
        "--objective",
        choices=["energy", "rate"],
        default="energy",
        help="least energy per cycle at the scene's period, or the shortest period",
    )
    opt.add_argument(
        "--plant",
        action="append",
        metavar="KEY=VALUE",
        help="change the scene before the design (e.g. power_max=0.2)",
    )
    opt.add_argument(
        "--json", action="store_true", help="one JSON object (exit 3 if the design fails)"
    )
    opt.add_argument(
        "--compare",
        action="store_true",
        help="also compare with the PI, cycle and MPC controllers (slow)",
    )
    opt.add_argument("--out", default="out/optimize", help="folder for the comparison plots")
    opt.set_defaults(func=_cmd_optimize)

    demo = sub.add_parser("demo", help="the main job: gait design on gait-default, all cases")
    demo.add_argument(
        "--scene",
        default="gait-default",
        help="nominal scene with a [control] band (default: gait-default)",
    )
    demo.add_argument("--out", default="out/demo", help="folder for the plots (default: out/demo)")
    demo.add_argument(
        "--cycles", type=int, default=12, help="cycles evaluated after start-up (default: 12)"
    )
    demo.set_defaults(func=_cmd_demo)

    sweep = sub.add_parser("sweep", help="steady state and response time over a grid of scenes")
    sweep.add_argument("scene", help="scene TOML file or bundled scene name")
    sweep.add_argument(
        "--grid",
        action="append",
        metavar="KEY=START:STOP:N",
        help="N values (linspace) of an override key (h, h_top, h_bottom, ambient, power, "
        "power_max, layers.N.KEY); several --grid give their Cartesian product",
    )
    sweep.add_argument("--csv", metavar="FILE", help="write the columns as CSV")
    sweep.add_argument("--json", action="store_true", help="print one JSON object of columns")
    sweep_where = sweep.add_mutually_exclusive_group()
    sweep_where.add_argument(
        "--workers", type=int, help="local workers (a Dask cluster if installed)"
    )
    sweep_where.add_argument("--scheduler", metavar="ADDRESS", help="join a running Dask scheduler")
    sweep.set_defaults(func=_cmd_sweep)
    _add_certify(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``lcegait`` console script; returns the exit code."""
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "calibrate":
        from .calibration import main as calibrate_main

        return int(calibrate_main(argv[1:]))
    if argv and argv[0] == "tradeoff":
        from .tradeoff import main as tradeoff_main

        return int(tradeoff_main(argv[1:]))
    try:
        if argv and argv[0] == "validity":
            from .validity import main as validity_main

            return int(validity_main(argv[1:], prog="lcegait validity"))
        args = parser.parse_args(argv)
        if getattr(args, "json", False):
            with native_output_to_stderr():
                return int(args.func(args))
        return int(args.func(args))
    except BrokenPipeError:
        return _stdout_closed()
    except KeyboardInterrupt:  # Ctrl-C during a long run: one line, not a traceback
        # on a line of its own: an in-place run counter may have left its line open
        print("\nlcegait: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except (ValueError, FileNotFoundError, IsADirectoryError, ModuleNotFoundError) as exc:
        # a missing extra (ModuleNotFoundError) names the pip install that provides it
        # scene errors are ValueErrors naming the key; one line, no traceback
        print(f"lcegait: error: {exc}", file=sys.stderr)
        return 2


#: Exit code when standard output is closed early (128 + SIGPIPE, as a shell reports it).
EXIT_STDOUT_CLOSED = 141
#: Exit code after Ctrl-C (128 + SIGINT).
EXIT_INTERRUPTED = 130


def _stdout_closed() -> int:
    """Stop quietly when the reader of standard output went away (``lcegait ... | head``).

    Standard output is pointed at the null device, so the interpreter's final flush at exit
    cannot raise the same error again (and print a traceback).
    """
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):  # no descriptor behind sys.stdout
        pass
    return EXIT_STDOUT_CLOSED


if __name__ == "__main__":
    sys.exit(main())
