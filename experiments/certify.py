"""The body of ``lcegait certify``: read the inputs, run :func:`controllers.certify`, report.

``lcegait certify SCENE --controller NAME [--uncertainty FILE] [--samples N] [--seed S]
[--cycles C] [--workers N | --scheduler ADDRESS] [--json]``.  ``FILE`` is a TOML file whose
``[uncertainty]`` table replaces the scene's.  The JSON object is a contract (docs/cli.md):
``controller``, ``band_mm``, ``target_band_mm``, ``holds``, ``pass_fraction``, ``worst``
{``low``, ``high``: {``params``, ``radius_mm``}}, ``peak_T_C``, ``samples``, ``runs``,
``seconds``, and further keys.  Progress goes to standard error.
"""

from __future__ import annotations

import inspect
import tomllib
from pathlib import Path
from typing import Any

import plant

from .timing import progress, progress_count

__all__ = [
    "certify_report",
    "format_certificate",
    "open_executor",
    "plot_worst_cases",
    "read_uncertainty_file",
]


def read_uncertainty_file(path: str | Path) -> dict[str, Any]:
    """The ``[uncertainty]`` table of a TOML file.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    dict
        The table as written (read against the scene by :func:`controllers.certify`).

    Raises
    ------
    ValueError
        Naming ``--uncertainty`` and the file: unreadable, not TOML, or no ``[uncertainty]``
        table.
    """
    file = Path(path)
    try:
        data = tomllib.loads(file.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ValueError(f"--uncertainty {str(file)!r}: cannot read it ({exc.strerror})") from None
    except UnicodeDecodeError as exc:  # a binary file, or another encoding
        raise ValueError(f"--uncertainty {str(file)!r}: not UTF-8 text ({exc.reason})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"--uncertainty {str(file)!r}: not valid TOML ({exc})") from None
    table = data.get("uncertainty")
    if not isinstance(table, dict):
        raise ValueError(f"--uncertainty {str(file)!r}: needs an [uncertainty] table")
    return table


def open_executor(workers: int | None, scheduler: str | None) -> plant.Executor:
    """:func:`plant.make_executor` of ``--workers`` / ``--scheduler``, failures as one line.

    Parameters
    ----------
    workers : int, optional
        ``--workers N``.
    scheduler : str, optional
        ``--scheduler ADDRESS``.

    Returns
    -------
    Executor
        Close it when done.

    Raises
    ------
    ValueError
        Naming the option: a bad value, or a scheduler that cannot be reached (Dask's
        connection error, raised after its connect timeout, is an ``OSError``).
    """
    try:
        return plant.make_executor(workers, scheduler)
    except OSError as exc:
        if scheduler is None:
            raise
        raise ValueError(f"--scheduler {scheduler!r}: cannot connect ({exc})") from None


class _Progress:
    """In-place run counters on standard error, one line per stage."""

    def __init__(self) -> None:
        self.stage = ""

    def __call__(self, stage: str, done: int, total: int) -> None:
        if stage != self.stage:
            self.stage = stage
            plural = "" if total == 1 else "s"
            progress("certify", f"{stage}: {total} runs" if stage != "physics" else
                     f"optimiser checks at {total} failing point{plural}")  # fmt: skip
        progress_count(f"certify {stage}", done, total)


def _check_options(controller: str, counts: dict[str, tuple[int, int]]) -> None:
    """Refuse bad ``lcegait certify`` options, naming the option (``--samples``, not ``samples``).

    ``counts`` maps an option to ``(value, smallest allowed)``.
    """
    from .gait_regulation import check_controller_name

    check_controller_name(controller)
    for option, (value, least) in counts.items():
        if isinstance(value, bool) or not isinstance(value, int) or value < least:
            raise ValueError(f"{option}: must be an integer >= {least}, got {value!r}")


def certify_report(
    scene_source: str,
    controller: str,
    *,
    uncertainty_file: str | None = None,
    samples: int = 64,
    seed: int = 0,
    cycles: int = 15,
    workers: int | None = None,
    scheduler: str | None = None,
    search_steps: int = 2,
    physics_checks: int = 4,
    show_progress: bool = True,
    plot: str | Path | None = None,
) -> dict[str, Any]:
    """Certify ``controller`` on the scene's (or the file's) uncertainty set; the JSON object.

    Parameters
    ----------
    scene_source : str
        Scene TOML file or bundled name.
    controller : str
        A name of :data:`controllers.CONTROLLER_NAMES`.
    uncertainty_file : str, optional
        TOML file whose ``[uncertainty]`` table replaces the scene's.
    samples, seed, cycles, search_steps, physics_checks : int
        As :func:`controllers.certify`.
    workers, scheduler : optional
        ``--workers N`` / ``--scheduler ADDRESS`` (:func:`plant.make_executor`).
    show_progress : bool
        Counters on standard error.
    plot : str or Path, optional
        Also save the radius traces of the two worst strips, target band shaded
        (:func:`plot_worst_cases`).

    Returns
    -------
    dict
        :meth:`controllers.Certificate.to_dict`.

    Raises
    ------
    ValueError
        Naming the bad option (``--controller``, ``--samples``, ``--seed``, ``--cycles``,
        ``--search-steps``, ``--physics-checks``) or key (a ``SceneError`` names
        ``uncertainty.KEY``).
    Infeasible
        If the controller cannot be designed for the nominal band.
    """
    from controllers import certify

    # the run's start-up periods are certify's default, so --cycles must exceed them
    startup = int(inspect.signature(certify).parameters["startup_cycles"].default)
    _check_options(
        controller,
        {
            "--samples": (samples, 1),
            "--seed": (seed, 0),
            "--cycles": (cycles, startup + 1),
            "--search-steps": (search_steps, 0),
            "--physics-checks": (physics_checks, 0),
        },
    )
    scene = plant.load_scene(scene_source)
    table = None if uncertainty_file is None else read_uncertainty_file(uncertainty_file)
    executor = open_executor(workers, scheduler)
    try:
        cert = certify(
            scene,
            controller,
            table,
            samples=samples,
            seed=seed,
            executor=executor,
            cycles=cycles,
            search_steps=search_steps,
            physics_checks=physics_checks,
            progress=_Progress() if show_progress else None,
        )
    finally:
        executor.close()
    if plot is not None:
        plot_worst_cases(scene, cert, plot, table)
    return cert.to_dict()


def plot_worst_cases(
    scene: plant.Scene,
    cert: Any,
    path: str | Path,
    uncertainty: dict[str, Any] | None = None,
) -> Path:
    """Radius [mm] versus time [s] of a certificate's two worst strips, the target band shaded.

    Parameters
    ----------
    scene : Scene
        The nominal scene the certificate was made for.
    cert : Certificate
        From :func:`controllers.certify` (its worst strips are rerun with their noise seeds).
    path : str or Path
        Output PNG.
    uncertainty : dict, optional
        The ``[uncertainty]`` table the certificate used, if not the scene's.

    Returns
    -------
    Path
    """
    import dataclasses

    from controllers import certify_uncertainty
    from controllers.certify_runs import designed, simulate_point

    from .plots import plot_band_tracking

    uset = certify_uncertainty(scene, uncertainty)
    with_set = dataclasses.replace(scene, uncertainty=uset)
    nominal, controller = designed(plant.scene_to_dict(with_set), cert.controller)
    runs = {}
    for edge, worst in (("low", cert.worst_low), ("high", cert.worst_high)):
        result = simulate_point(nominal, controller, worst.params, worst.seed, cert.cycles)
        runs[f"worst {edge}: {_mm(worst.radius_mm)} mm"] = result
    title = f"{cert.controller} on {scene.name}: the worst strips of the set"
    return plot_band_tracking(Path(path), title, runs, cert.target_band_mm)


def _mm(value: float | None) -> str:
    """A radius [mm] (None or inf: infinite, the strip flat)."""
    return "inf" if value is None or value == float("inf") else f"{value:.4g}"


def format_certificate(report: dict[str, Any]) -> str:
    """The human-readable summary ``lcegait certify`` prints without ``--json``."""
    lo, hi = report["band_mm"]
    t_lo, t_hi = report["target_band_mm"]
    lines = [
        f"controller     {report['controller']} on {report['scene']}",
        f"holds          {'yes' if report['holds'] else 'NO'} (target {t_lo:g}-{t_hi:g} mm ±2 %)",
        f"band           {_mm(lo)}-{_mm(hi)} mm (lowest min, highest max of {report['runs']} runs)",
        f"pass fraction  {report['pass_fraction']:.3f} of {report['samples']} Sobol samples",
        f"peak T         {report['peak_T_C']:.1f} °C",
    ]
    for edge in ("low", "high"):
        worst = report["worst"][edge]
        params = ", ".join(f"{k}={v:.4g}" for k, v in worst["params"].items())
        lines.append(f"worst {edge:4s}     {_mm(worst['radius_mm'])} mm at {params}")
    for check in report["physics"]:
        params = ", ".join(f"{k}={v:.4g}" for k, v in check["params"].items())
        verdict = "reachable" if check["reachable"] else f"UNREACHABLE ({check['binding']})"
        lines.append(f"physics        {verdict} at {params}")
    lines.append(f"method         {report['method']}")
    lines.append(f"time           {report['seconds']:.1f} s")
    return "\n".join(lines)
