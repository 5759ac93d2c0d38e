"""Is the automatic fidelity's error estimate honest?  A family of scenes against the reference.

For every scene of the family (``python -m experiments.family`` prints the table):

* the automatic choice of :func:`plant.simulate` (modes, Gauss points, static correction) and its
  error estimates ``info["estimated_error"]``: ``T_heater_K`` and ``radius_rel``;
* the actual errors against a *truth* built from the reference solver
  (:func:`plant.reference_simulate`, method of lines): max |ΔT_heater| [K] over the output
  samples and max |ΔR| / R over the samples where the true radius is at most 1 m;
* the smallest mode count that meets the tolerance (scanned down from the choice, or up if the
  choice fails) at the chosen quadrature, and the smallest Gauss count (scanned up from 1) at the
  chosen mode count;
* wall times of the automatic run, the default reference run and the truth.

The truth is the reference solver on F and 2F times its default cells per layer (F = 4, or 2 for
schedules with more than 100 switches; rtol 1e-8, atol 1e-8 K: tighter tolerances stall its
Newton iteration on fine meshes, see plant.reference), Richardson-extrapolated (the scheme is
second order) by :func:`plant.truth.reference_truth`.  ``|y_2F − y_F| / 3``, the asymptotic error
of the finer run, is reported as the truth's uncertainty: an estimate is *honest* when
``actual ≤ estimate + uncertainty``.

The family varies, one at a time around each preset (``paper-printed-pulsed`` and
``paper-calibrated-pulsed``): the LCE thickness (×0.5, ×2), the convection coefficient on both
faces (×0.5, ×2), and the schedule (fast PWM: 0.1 s slots with varying duty at 0.3 W during the
20 s heating phase of each 25 s gait period), each at 1 ms and 1 s output spacing.  The 1 ms
scenes use a shorter horizon (default 30 s: a heating phase, the cooling and the start of the
second heating) because the fine reference costs seconds per scene there.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from typing import Any

import plant
from plant import schedule_segments
from plant.curvature import CURVATURE_FLOOR as _FLOOR
from plant.fidelity import QUADRATURE_CANDIDATES
from plant.scene import Scene, Schedule, load_scene, override, scene_to_dict
from plant.truth import ReferenceTruth, reference_truth

from .timing import best_time, progress
from .tradeoff import errors_against

__all__ = [
    "OUTPUT_SPACINGS",
    "PRESETS",
    "VARIANTS",
    "FamilyRow",
    "FamilyScene",
    "default_truth_factors",
    "errors_against",
    "evaluate_scene",
    "family_scenes",
    "family_study",
    "format_table",
    "main",
    "pwm_schedule",
    "truth_run",
]

#: The two presets the family is built around.
PRESETS: tuple[str, ...] = ("paper-printed-pulsed", "paper-calibrated-pulsed")
#: Variants, each a change of one physical aspect of the preset.
VARIANTS: tuple[str, ...] = ("base", "thin-LCE", "thick-LCE", "low-h", "high-h", "pwm")
#: Output spacings of the family [s].
OUTPUT_SPACINGS: tuple[float, ...] = (1e-3, 1.0)
#: Curvature floor [1/m]: radius errors are scored where R ≤ 1 m (as plant.fidelity does).
CURVATURE_FLOOR = _FLOOR
#: PWM variant: slot length [s], heater power [W], gait period and heating phase [s].
PWM_SLOT = 0.1
PWM_POWER = 0.3
_GAIT_PERIOD = 25.0
_HEATING = 20.0
_TRUTH_RTOL = 1e-8
_TRUTH_ATOL = 1e-8  # [K]
_MAX_SCAN_MODES = 256


@dataclass(frozen=True)
class FamilyScene:
    """One member of the family.

    Attributes
    ----------
    label : str
        ``"<preset>/<variant>/dt=<dt>"``.
    preset : str
        The bundled scene it derives from.
    variant : str
        One of :data:`VARIANTS`.
    scene : Scene
        The validated scene (its ``simulation.dt`` [s] and ``duration`` [s] are the study's).
    """

    label: str
    preset: str
    variant: str
    scene: Scene


def pwm_schedule(duration: float, slot: float = PWM_SLOT) -> Schedule:
    """Fast PWM: duty per ``slot`` [s] varying in 0.55…0.95 while heating, 0 while cooling.

    Parameters
    ----------
    duration : float
        Horizon [s] the duty list must cover.
    slot : float
        PWM period [s].

    Returns
    -------
    Schedule
        ``kind = "duty"`` with one duty per slot (the heater is off after the list).
    """
    if not (math.isfinite(duration) and duration > 0.0):
        raise ValueError(f"duration must be a positive number of seconds, got {duration!r}")
    if not (math.isfinite(slot) and slot > 0.0):
        raise ValueError(f"slot must be a positive number of seconds, got {slot!r}")
    n = math.ceil(duration / slot - 1e-9)
    duty = []
    for k in range(n):
        start = k * slot
        heating = (start % _GAIT_PERIOD) < _HEATING - 1e-9
        duty.append(round(0.75 + 0.2 * math.sin(2.0 * math.pi * k / 23.0), 4) if heating else 0.0)
    return Schedule(kind="duty", period=slot, duty=tuple(duty))


def _variant(scene: Scene, variant: str) -> Scene:
    """The preset with one aspect changed (see the module docstring)."""
    active = next((i for i, layer in enumerate(scene.layers) if layer.shrink_strain), None)
    if variant == "base":
        return scene
    if variant in ("thin-LCE", "thick-LCE"):
        if active is None:
            raise ValueError("the scene has no active (shrinking) layer to thin or thicken")
        factor = 0.5 if variant == "thin-LCE" else 2.0
        thickness = scene.layers[active].thickness * factor
        return override(scene, {f"layers.{active}.thickness": thickness})
    if variant in ("low-h", "high-h"):
        factor = 0.5 if variant == "low-h" else 2.0
        env = scene.environment
        return override(scene, {"h_bottom": env.h_bottom * factor, "h_top": env.h_top * factor})
    if variant == "pwm":
        powered = override(scene, {"power": PWM_POWER})
        return powered.with_schedule(pwm_schedule(scene.simulation.duration))
    raise ValueError(f"unknown variant {variant!r} (expected one of {', '.join(VARIANTS)})")


def family_scenes(
    presets: Sequence[str] = PRESETS,
    variants: Sequence[str] = VARIANTS,
    spacings: Sequence[float] = OUTPUT_SPACINGS,
    duration: float = 75.0,
    fine_duration: float = 30.0,
) -> list[FamilyScene]:
    """Build the family.

    Parameters
    ----------
    presets : sequence of str
        Bundled scene names.
    variants : sequence of str
        Members of :data:`VARIANTS`.
    spacings : sequence of float
        Output spacings [s].
    duration : float
        Horizon of scenes with output spacing ≥ 0.01 s [s].
    fine_duration : float
        Horizon of scenes with a finer output spacing [s] (the reference is costly there).

    Returns
    -------
    list of FamilyScene
        Presets × variants × spacings, in that order.
    """
    for name, value in (("duration", duration), ("fine_duration", fine_duration)):
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"{name} must be a positive number of seconds, got {value!r}")
    out: list[FamilyScene] = []
    for preset in presets:
        base = load_scene(preset)
        for variant in variants:
            for dt in spacings:
                if not (math.isfinite(dt) and dt > 0.0):
                    raise ValueError(f"output spacing must be a positive number, got {dt!r}")
                horizon = fine_duration if dt < 0.01 else duration
                sim = replace(base.simulation, dt=float(dt), duration=float(horizon))
                timed = replace(base, simulation=sim)
                scene = _variant(timed, variant)
                data = scene_to_dict(scene)
                data["name"] = f"{preset}/{variant}/dt={dt:g}"
                out.append(FamilyScene(data["name"], preset, variant, load_scene(data)))
    return out


def default_truth_factors(scene: Scene) -> tuple[int, int]:
    """Refinements (F, 2F) of the truth: (4, 8) × the default cells, or (2, 4).

    (2, 4) for schedules with more than 100 switches (fast PWM: the reference restarts at every
    switch, so it costs seconds per 100 switches on fine meshes).
    """
    horizon = float(scene.simulation.times[-1])
    starts, _ = schedule_segments(scene.heater.schedule, max(horizon, 1e-300))
    return (2, 4) if starts.size > 100 else (4, 8)


def truth_run(scene: Scene, factors: tuple[int, int] | None = None) -> ReferenceTruth:
    """Reference runs on ``factors`` × the default cells, Richardson-extrapolated.

    Parameters
    ----------
    scene : Scene
        The situation (its output times are used).
    factors : tuple of int, optional
        (F, 2F): refinements of the default cells per layer (default
        :func:`default_truth_factors`).  If the integrator fails on the finer mesh (Radau's step
        size can underflow on very short PWM segments at rtol 1e-8), both are halved once.

    Returns
    -------
    ReferenceTruth
    """
    f1, f2 = default_truth_factors(scene) if factors is None else (int(f) for f in factors)
    if not (1 <= f1 < f2):
        raise ValueError(f"factors must be increasing positive integers, got {factors!r}")
    start = time.perf_counter()
    try:
        truth = reference_truth(scene, refinements=(f1, f2), rtol=_TRUTH_RTOL, atol=_TRUTH_ATOL)
    except RuntimeError:
        if f1 < 2 or f1 % 2 or f2 % 2:
            raise
        progress(
            "family",
            f"{scene.name}: reference failed on {f2}x cells; using {f1 // 2}x and {f2 // 2}x",
        )
        truth = reference_truth(
            scene, refinements=(f1 // 2, f2 // 2), rtol=_TRUTH_RTOL, atol=_TRUTH_ATOL
        )
    # the wall time counts the failed attempt too, as it did before the shared builder
    return replace(truth, time_s=time.perf_counter() - start)


@dataclass(frozen=True)
class FamilyRow:
    """Result for one scene of the family (errors against the truth).

    Attributes
    ----------
    label, preset, variant : str
        Which scene.
    dt, duration : float
        Output spacing and horizon [s].
    samples : int
        Output samples.
    tol_T_K, tol_radius : float
        The scene's tolerance [K], [-].
    n_modes, quadrature_points : int
        The automatic choice.
    static_correction : bool
        The automatic choice.
    reason : str
        How the mode count was chosen (``info["fidelity"]["n_modes"]``).
    est_T_K, est_radius, est_radius_modal, est_quadrature : float
        ``info["estimated_error"]``: T_heater_K [K], radius_rel, radius_rel_modal, quadrature_rel.
    act_T_K, act_radius : float
        Actual max |ΔT_heater| [K] and max relative radius error (R ≤ 1 m) [-].
    unc_T_K, unc_radius : float
        The truth's uncertainty [K], [-].
    min_modes : int or None
        Smallest mode count meeting the tolerance at the chosen quadrature (None: none ≤ 256).
    min_quadrature : int or None
        Smallest Gauss count meeting it at the chosen modes (None: no candidate does).
    time_auto_s, time_reference_s, time_truth_s : float
        Wall times [s]: automatic modal run (best of 3), default reference run, truth.
    """

    label: str
    preset: str
    variant: str
    dt: float
    duration: float
    samples: int
    tol_T_K: float
    tol_radius: float
    n_modes: int
    quadrature_points: int
    static_correction: bool
    reason: str
    est_T_K: float
    est_radius: float
    est_radius_modal: float
    est_quadrature: float
    act_T_K: float
    act_radius: float
    unc_T_K: float
    unc_radius: float
    min_modes: int | None
    min_quadrature: int | None
    time_auto_s: float
    time_reference_s: float
    time_truth_s: float

    @property
    def meets_tolerance(self) -> bool:
        """Actual errors within the tolerance (T and radius)."""
        return self.act_T_K <= self.tol_T_K and self.act_radius <= self.tol_radius

    @property
    def honest(self) -> bool:
        """Both estimates bound the actual errors (up to the truth's uncertainty)."""
        return (
            self.act_T_K <= self.est_T_K + self.unc_T_K
            and self.act_radius <= self.est_radius + self.unc_radius
        )

    def as_dict(self) -> dict[str, Any]:
        """Plain-JSON form (infinities as ``None``), with ``meets_tolerance`` and ``honest``."""
        out = asdict(self)
        out["meets_tolerance"] = self.meets_tolerance
        out["honest"] = self.honest
        return dict(plant.jsonable(out))


def evaluate_scene(
    member: FamilyScene,
    *,
    truth: ReferenceTruth | None = None,
    truth_factors: tuple[int, int] | None = None,
    scan: bool = True,
    repeats: int = 3,
    time_reference: bool = True,
) -> FamilyRow:
    """Automatic choice, estimates, actual errors and the smallest passing model of one scene.

    Parameters
    ----------
    member : FamilyScene
        From :func:`family_scenes`.
    truth : ReferenceTruth, optional
        Precomputed :func:`truth_run` of the same scene.
    truth_factors : tuple of int, optional
        Refinements of the truth (when it is computed here; default
        :func:`default_truth_factors`).
    scan : bool
        Also scan for the smallest passing mode and Gauss counts (else those are ``None``).
    repeats : int
        Timing repeats of the automatic run.
    time_reference : bool
        Time one default reference run (else ``time_reference_s`` is NaN).

    Returns
    -------
    FamilyRow
    """
    scene = member.scene
    tol = scene.simulation.tolerance
    if truth is None:
        truth = truth_run(scene, truth_factors)
    seconds, auto = best_time(lambda: plant.simulate(scene), repeats)
    t_ref = math.nan
    if time_reference:
        start = time.perf_counter()
        plant.reference_simulate(scene)
        t_ref = time.perf_counter() - start
    info = auto.info
    est = info["estimated_error"]
    act_t, act_r = errors_against(truth.T_heater, truth.curvature, auto.T_heater, auto.curvature)
    n, q = int(info["n_modes"]), int(info["quadrature_points"])

    def passes(modes: int, points: int) -> bool:
        res = plant.simulate(scene, n_modes=modes, quadrature_points=points)
        e_t, e_r = errors_against(truth.T_heater, truth.curvature, res.T_heater, res.curvature)
        return e_t <= tol.temperature and e_r <= tol.radius

    min_modes: int | None = None
    min_quad: int | None = None
    if scan:
        ok_auto = act_t <= tol.temperature and act_r <= tol.radius
        if ok_auto:
            min_modes = n
            while min_modes > 1 and passes(min_modes - 1, q):
                min_modes -= 1
        else:
            k = n + 1
            while k <= _MAX_SCAN_MODES and not passes(k, q):
                k = k + 1 if k < 16 else 2 * k
            min_modes = k if k <= _MAX_SCAN_MODES else None
        min_quad = next((p for p in QUADRATURE_CANDIDATES if passes(n, p)), None)
    return FamilyRow(
        label=member.label,
        preset=member.preset,
        variant=member.variant,
        dt=scene.simulation.dt,
        duration=scene.simulation.duration,
        samples=int(auto.t.size),
        tol_T_K=tol.temperature,
        tol_radius=tol.radius,
        n_modes=n,
        quadrature_points=q,
        static_correction=bool(info["static_correction"]),
        reason=str(info["fidelity"]["n_modes"]),
        est_T_K=float(est["T_heater_K"]),
        est_radius=float(est["radius_rel"]),
        est_radius_modal=float(est["radius_rel_modal"]),
        est_quadrature=float(est["quadrature_rel"]),
        act_T_K=act_t,
        act_radius=act_r,
        unc_T_K=truth.uncertainty_T_heater_K,
        unc_radius=truth.uncertainty_radius_rel,
        min_modes=min_modes,
        min_quadrature=min_quad,
        time_auto_s=seconds,
        time_reference_s=t_ref,
        time_truth_s=truth.time_s,
    )


def family_study(
    members: Sequence[FamilyScene] | None = None,
    *,
    truth_factors: tuple[int, int] | None = None,
    scan: bool = True,
    repeats: int = 3,
) -> list[FamilyRow]:
    """Evaluate every member (default: the whole :func:`family_scenes`), printing progress.

    Parameters
    ----------
    members : sequence of FamilyScene, optional
        The scenes (default :func:`family_scenes` with its defaults).
    truth_factors : tuple of int, optional
        Refinements (F, 2F) of the truth (default :func:`default_truth_factors`).
    scan : bool
        Scan for the smallest passing counts.
    repeats : int
        Timing repeats of the automatic run.

    Returns
    -------
    list of FamilyRow
    """
    scenes = family_scenes() if members is None else list(members)
    rows: list[FamilyRow] = []
    start = time.perf_counter()
    for i, member in enumerate(scenes, start=1):
        progress(
            "family", f"{i}/{len(scenes)} {member.label} ({time.perf_counter() - start:.0f} s)"
        )
        rows.append(evaluate_scene(member, truth_factors=truth_factors, scan=scan, repeats=repeats))
    return rows


def _count(value: int | None) -> str:
    return "-" if value is None else str(value)


def format_table(rows: Sequence[FamilyRow], markdown: bool = False) -> str:
    """The family as a fixed-width (or Markdown) table.

    Columns: scene, samples, chosen N / q, smallest passing N / q, estimated and actual
    T_heater error [K], estimated (modal + quadrature) and actual relative radius error, the
    truth's uncertainty, honesty, wall times [ms] of the automatic run and the default
    reference.
    """
    head = [
        "scene",
        "samples",
        "N/q auto",
        "N/q min",
        "est ΔT [K]",
        "act ΔT [K]",
        "est ΔR/R",
        "act ΔR/R",
        "truth ±ΔT/±ΔR",
        "honest",
        "auto [ms]",
        "ref [ms]",
    ]
    body = []
    for r in rows:
        body.append(
            [
                r.label,
                str(r.samples),
                f"{r.n_modes}/{r.quadrature_points}",
                f"{_count(r.min_modes)}/{_count(r.min_quadrature)}",
                f"{r.est_T_K:.1e}",
                f"{r.act_T_K:.1e}",
                f"{r.est_radius:.1e}",
                f"{r.act_radius:.1e}",
                f"{r.unc_T_K:.0e}/{r.unc_radius:.0e}",
                ("yes" if r.honest else "NO") + ("" if r.meets_tolerance else " (tol!)"),
                f"{r.time_auto_s * 1e3:.1f}",
                "-" if math.isnan(r.time_reference_s) else f"{r.time_reference_s * 1e3:.0f}",
            ]
        )
    if markdown:
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        lines += ["| " + " | ".join(cells) + " |" for cells in body]
        return "\n".join(lines)
    widths = [max(len(h), *(len(b[i]) for b in body)) for i, h in enumerate(head)]
    fmt = "  ".join(f"{{:{'<' if i == 0 else '>'}{w}}}" for i, w in enumerate(widths))
    lines = [fmt.format(*head)] + [fmt.format(*cells) for cells in body]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m experiments.family [--quick] [--markdown] [--json PATH]``: print the table.

    ``--quick`` runs only the base and PWM variants; ``--no-scan`` skips the smallest-model
    scans.  Returns the exit code (1 if an estimate was not honest or a tolerance was missed).
    """
    parser = argparse.ArgumentParser(
        prog="python -m experiments.family", description=(__doc__ or "").splitlines()[0]
    )
    parser.add_argument("--quick", action="store_true", help="base and pwm variants only")
    parser.add_argument("--no-scan", action="store_true", help="skip the smallest-model scans")
    parser.add_argument("--markdown", action="store_true", help="print a Markdown table")
    parser.add_argument("--json", default=None, help="also write the rows to this JSON file")
    parser.add_argument(
        "--fine-duration", type=float, default=30.0, help="horizon of the 1 ms scenes [s]"
    )
    args = parser.parse_args(None if argv is None else list(argv))
    variants = ("base", "pwm") if args.quick else VARIANTS
    members = family_scenes(variants=variants, fine_duration=args.fine_duration)
    rows = family_study(members, scan=not args.no_scan)
    print(format_table(rows, markdown=args.markdown))
    bad = [r.label for r in rows if not (r.honest and r.meets_tolerance)]
    print(
        f"{len(rows)} scenes; estimate honest and tolerance met in {len(rows) - len(bad)}"
        + (f"; NOT in: {', '.join(bad)}" if bad else "")
    )
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump([r.as_dict() for r in rows], fh, indent=2)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
