"""Robust design: move a controller's aim inward until its certificate holds, or say what would.

:func:`design_robust` certifies the named controller designed for the scene's band, and while the
certificate does not hold, designs it again for a band moved inward by the excursions the
certificate found (the lowest minimum below the low edge raises the aimed low edge by as much,
the highest maximum above the high edge lowers the aimed high edge), each time certifying it
against the *target* band.  It stops when a certificate holds, when the aim would close (or the
design becomes infeasible), or after ``iterations`` moves.  When none holds it certifies the best
aim on what-if sets — no thermometer bias and no shrink-curve shift (what a loop on the measured
curvature corrects), half the thermometer noise, every range halved about its middle — and
states the band the best design does guarantee.  It is never silent: :attr:`RobustDesign.advice`
says in words what holds, or what would make it hold.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from plant import Scene, UncertaintySet, load_scene, scene_to_dict
from plant.executors import Executor
from plant.uncertainty import UncertainRange

from .certify import Certificate, certify, certify_uncertainty
from .feedforward import Infeasible
from .goal import GaitSpec

__all__ = ["RobustDesign", "design_robust", "what_if_sets"]


@dataclass(frozen=True)
class RobustDesign:
    """The outcome of :func:`design_robust`.

    Attributes
    ----------
    controller : str
        The controller's name.
    holds : bool
        Some aim's certificate holds inside the target band.
    aim_band_mm : (float, float)
        The band the best design aims at [mm] (the target when nothing better was found).
    certificate : Certificate
        The best aim's certificate, judged against the target band.
    tried : tuple of ((float, float), Certificate)
        Every aim tried, in order, with its certificate.
    what_if : dict of str to Certificate
        When nothing holds: the best aim certified on each what-if set (:func:`what_if_sets`).
    advice : str
        What holds, or what would make it hold, in words.
    """

    controller: str
    holds: bool
    aim_band_mm: tuple[float, float]
    certificate: Certificate
    tried: tuple[tuple[tuple[float, float], Certificate], ...]
    what_if: dict[str, Certificate]
    advice: str

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields (certificates as :meth:`Certificate.to_dict`).

        Returns
        -------
        dict
            ``controller``, ``holds``, ``aim_band_mm`` [mm], ``certificate``, ``tried``,
            ``what_if``, ``advice``.
        """
        return {
            "controller": self.controller,
            "holds": self.holds,
            "aim_band_mm": list(self.aim_band_mm),
            "certificate": self.certificate.to_dict(),
            "tried": [
                {"aim_band_mm": list(a), "band_mm": c.to_dict()["band_mm"]} for a, c in self.tried
            ],
            "what_if": {k: c.to_dict() for k, c in self.what_if.items()},
            "advice": self.advice,
        }


def _excursion(cert: Certificate) -> float:
    """How far the certified band leaves the target, relative (0 inside; inf for a flat strip)."""
    (low, high), (t_low, t_high) = cert.band_mm, cert.target_band_mm
    return max(0.0, 1.0 - low / t_low) + max(0.0, high / t_high - 1.0)


def _next_aim(aim: tuple[float, float], cert: Certificate) -> tuple[float, float] | None:
    """The aim moved inward by the certificate's excursions (None if it would close)."""
    (low, high), (t_low, t_high) = cert.band_mm, cert.target_band_mm
    a_low, a_high = aim
    if low < t_low:
        a_low += t_low - low
    if high > t_high:
        # a strip that cools flat (inf) cannot be fixed by a finite move: take a quarter
        a_high -= (high - t_high) if math.isfinite(high) else 0.25 * (a_high - a_low)
    if not a_low < a_high or (a_low, a_high) == aim:
        return None
    return (a_low, a_high)


def _aimed(scene: Scene, aim: tuple[float, float]) -> dict[str, Any]:
    """The scene's dict with its ``[control]`` band replaced by ``aim`` [mm]."""
    data = scene_to_dict(scene)
    data["control"] = dict(data["control"], band_mm=list(aim))
    return data


def what_if_sets(uset: UncertaintySet) -> dict[str, UncertaintySet]:
    """The what-if sets of :func:`design_robust`, each a narrower copy of ``uset``.

    Parameters
    ----------
    uset : UncertaintySet

    Returns
    -------
    dict of str to UncertaintySet
        ``"no bias or shrink shift"`` (``sensor.bias`` and every ``shrink_shift`` at 0, clipped
        into their ranges), ``"half the noise"`` (``sensor.noise`` up to half its high end) and
        ``"half the ranges"`` (every range halved about its middle); a what-if that changes
        nothing is left out.
    """
    bounds = uset.bounds

    def build(change: Callable[[str, float, float], tuple[float, float]]) -> UncertaintySet:
        ranges = [UncertainRange(k, *change(k, *bounds[k])) for k in uset.keys]
        return UncertaintySet(tuple(ranges), uset.nominal_values)

    def zero(key: str, low: float, high: float) -> tuple[float, float]:
        if key == "sensor.bias" or key.endswith(".shrink_shift"):
            v = min(max(0.0, low), high)
            return v, v
        return low, high

    def quiet(key: str, low: float, high: float) -> tuple[float, float]:
        return (low, max(low, high / 2)) if key == "sensor.noise" else (low, high)

    def halve(key: str, low: float, high: float) -> tuple[float, float]:
        mid, half = (low + high) / 2, (high - low) / 4
        return mid - half, mid + half

    out = {
        "no bias or shrink shift": build(zero),
        "half the noise": build(quiet),
        "half the ranges": build(halve),
    }
    return {name: s for name, s in out.items() if s.bounds != bounds}


def _advice(best: Certificate, aim: tuple[float, float], what_if: Mapping[str, Certificate]) -> str:
    """The verdict in words."""
    low, high = best.band_mm
    t_low, t_high = best.target_band_mm
    if best.holds:
        return (
            f"holds: designed for {aim[0]:.4g}-{aim[1]:.4g} mm, {best.controller} keeps "
            f"{low:.4g}-{high:.4g} mm inside the target {t_low:g}-{t_high:g} mm (±2 %) "
            f"on every run of the set"
        )
    text = [
        f"does not hold: the best aim {aim[0]:.4g}-{aim[1]:.4g} mm guarantees only "
        f"{low:.4g}-{high:.4g} mm against the target {t_low:g}-{t_high:g} mm "
        f"(the band it keeps on every run; {best.pass_fraction:.0%} of the sampled strips hold)"
    ]
    fixes = [name for name, cert in what_if.items() if cert.holds]
    if fixes:
        text.append("it would hold with " + " or ".join(fixes))
    elif what_if:
        text.append("none of the what-if sets (" + ", ".join(what_if) + ") makes it hold")
    else:
        text.append("no what-if set was certified")
    unreachable = best.unreachable
    if unreachable:
        text.append(f"no schedule spans the band at {len(unreachable)} checked strips (physics)")
    if best.optimiser_errors:
        text.append(
            f"the optimiser failed at {len(best.optimiser_errors)} checked strips (no verdict)"
        )
    return "; ".join(text)


def design_robust(
    scene: Scene | str | Mapping[str, Any],
    controller: str,
    uncertainty: UncertaintySet | Mapping[str, Any] | None = None,
    *,
    samples: int = 32,
    seed: int = 0,
    executor: Executor | None = None,
    cycles: int = 15,
    iterations: int = 3,
    what_if: bool = True,
    physics_checks: int = 2,
    progress: Callable[[str, int, int], None] | None = None,
) -> RobustDesign:
    """Tune the controller's aim until its certificate holds inside the target band.

    Parameters
    ----------
    scene : Scene, str or dict
        The nominal scene; its ``[control]`` band is the target.
    controller : str
        A name of :data:`controllers.CONTROLLER_NAMES`.
    uncertainty : UncertaintySet or mapping, optional
        The set (default the scene's).
    samples, seed, executor, cycles : optional
        As :func:`controllers.certify` (every certificate uses the same seed).
    iterations : int
        Most moves of the aim after the first certificate.
    what_if : bool
        When nothing holds, certify the best aim on :func:`what_if_sets`.
    physics_checks : int
        Optimiser checks per certificate at its worst failing strips (a few seconds each).
    progress : callable, optional
        As :func:`controllers.certify`.

    Returns
    -------
    RobustDesign

    Raises
    ------
    ValueError
        As :func:`controllers.certify`.
    Infeasible
        If the controller cannot be designed for the target band itself.
    """
    nominal = load_scene(scene)
    target = GaitSpec.from_scene(nominal).require_band()
    uset = certify_uncertainty(nominal, uncertainty)
    settings: dict[str, Any] = {
        "samples": samples, "seed": seed, "executor": executor, "cycles": cycles,
        "target_band_mm": target, "progress": progress, "physics_checks": physics_checks,
    }  # fmt: skip
    aim: tuple[float, float] | None = target
    tried: list[tuple[tuple[float, float], Certificate]] = []
    for _ in range(iterations + 1):
        assert aim is not None
        try:
            cert = certify(_aimed(nominal, aim), controller, uset, **settings)
        except Infeasible:
            if not tried:
                raise
            break
        tried.append((aim, cert))
        if cert.holds:
            break
        aim = _next_aim(aim, cert)
        if aim is None:
            break
    best_aim, best = min(tried, key=lambda t: (not t[1].holds, _excursion(t[1])))
    checked: dict[str, Certificate] = {}
    if not best.holds and what_if:
        for name, narrower in what_if_sets(uset).items():
            checked[name] = certify(_aimed(nominal, best_aim), controller, narrower, **settings)
    return RobustDesign(
        controller=controller,
        holds=best.holds,
        aim_band_mm=best_aim,
        certificate=best,
        tried=tuple(tried),
        what_if=checked,
        advice=_advice(best, best_aim, checked),
    )
