"""The fidelity ladder's top rung: keep the 1-D model, or use the 2-D section model, and why.

:func:`decide_model` is a pure function of a scene's declared strip geometry
(:class:`plant.scene_geometry.StripGeometry`: heater coverage, serpentine, end faces), its stack and
its tolerance.  It estimates the 1-D model's heater-temperature error from the validity map that
the 2-D model measured (:data:`VALIDITY_MAP`, the numbers of docs/validity.md, study
:mod:`experiments.validity` on the paper's stack) and keeps 1-D only when the declared geometry is
inside that map and the estimate is within ``simulation.tolerance.temperature``.  Everywhere else it
picks the 2-D model (:func:`plant.fem2d.fem2d_simulate`).  The curvature's end effect is reported,
never decisive: it is there for every finite strip, also the 1-D model's own scenes, whose
curvature is by definition the far-field one of Eq. 21.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from .scene import Scene

__all__ = ["VALIDITY_MAP", "LadderDecision", "check_one_d", "decide_model", "steady_rise"]

ModelKind = Literal["1d", "fem2d"]

#: The validity map's measured numbers (docs/validity.md; ``python -m experiments.validity``,
#: ``paper-calibrated-pulsed``, plane stress, mesh ~2 elements per thickness along and 16
#: through, dt = 0.05 s).  Errors are the larger of the steady and the 75 s pulsed run's largest
#: heater-temperature error magnitude [K] at insulated ends; ``rise_K`` is the 1-D steady heater
#: rise they refer to.
VALIDITY_MAP: dict[str, Any] = {
    "source": "docs/validity.md (experiments.validity, paper-calibrated-pulsed, 599 s study)",
    "rise_K": 87.4124 - 25.0,
    "coverage": (0.4, 0.55, 0.7, 0.85, 1.0),
    "length_over_thickness": (5.0, 10.0, 20.0, 31.0, 50.0, 100.0),
    "patch_error_K": (  # rows: length/thickness; columns: coverage
        (2.2840, 1.2758, 0.5899, 0.1660, 0.0066),
        (6.7419, 3.7790, 1.7149, 0.4580, 0.0066),
        (20.1435, 11.2846, 5.1226, 1.3548, 0.0066),
        (35.1892, 19.6534, 9.0567, 2.4680, 0.0066),
        (53.4355, 29.6654, 14.0907, 4.1121, 0.0066),
        (72.9830, 40.1465, 20.0304, 6.7162, 0.0066),
    ),
    # full coverage, trace width = pitch / 2, length/thickness 31
    "serpentine_pitch_over_thickness": (0.5, 1.0, 2.0, 4.0, 8.0),
    "serpentine_error_K": (0.0945, 0.2005, 0.5502, 1.1106, 2.9301),
    "serpentine_fill": (0.25, 0.75),  # trace width / pitch accepted around the map's 0.5
    # convective ends, full coverage, h_edge 12 W/(m² K): measured / energy-balance estimate
    "edge_estimate_ratio": (0.82, 0.91),
    # (1 - mean curvature / Eq. 21) * length, in thicknesses: the two end zones' deficit
    "end_zone_thicknesses": 0.96e-3 / 0.55e-3,
}


@dataclass(frozen=True)
class LadderDecision:
    """The ladder's choice for one scene.

    Attributes
    ----------
    model : {"1d", "fem2d"}
        The model the scene needs.
    reason : str
        Why, in one sentence (what the map or the estimate says).
    temperature_error_K : float
        Estimated 1-D error of the heater temperature for the declared geometry [K] (``inf``
        where the map does not reach and nothing is estimated).
    curvature_end_effect : float or None
        Estimated relative deficit of the mean curvature over the length against the 1-D (Eq. 21)
        curvature, from the end zones [-]; None without a strip length.
    inside_map : bool
        Whether the declared geometry lies inside the validated map.
    checks : tuple of dict
        One entry per assumption of the 1-D model: ``assumption``, ``holds``, ``estimate``
        (error [K] or [-]), ``source``.
    """

    model: ModelKind
    reason: str
    temperature_error_K: float
    curvature_end_effect: float | None
    inside_map: bool
    checks: tuple[dict[str, Any], ...] = field(default_factory=tuple)

    def to_info(self) -> dict[str, Any]:
        """The record that goes into ``Result.info["ladder"]`` (plain values).

        Returns
        -------
        dict
            ``model``, ``reason``, ``temperature_error_K`` [K], ``curvature_end_effect`` [-],
            ``inside_map``, ``checks`` and ``map_source``.
        """
        return {
            "model": self.model,
            "reason": self.reason,
            "temperature_error_K": self.temperature_error_K,
            "curvature_end_effect": self.curvature_end_effect,
            "inside_map": self.inside_map,
            "checks": [dict(c) for c in self.checks],
            "map_source": VALIDITY_MAP["source"],
        }


def steady_rise(scene: Scene) -> float:
    """The 1-D steady heater-plane rise over the ambient at u = 1 [K] (series resistances).

    The heat q = P/A leaves through the layers below the heater and the bottom face, and through
    the layers above and the top face, in parallel (contact resistances included; a face with
    h = inf adds no resistance).  Used to scale the map's errors to another stack.

    Parameters
    ----------
    scene : Scene
        Its layers (thickness [m], conductivity [W/(m K)], contact resistance [m² K/W]), heater
        flux [W/m²] and face coefficients [W/(m² K)].

    Returns
    -------
    float
        The steady rise of the heater plane at full power [K].
    """
    below = scene.layers[: scene.heater.interface]
    above = scene.layers[scene.heater.interface :]
    env = scene.environment

    def resistance(layers: Any, h: float, contact: float) -> float:
        face = 0.0 if math.isinf(h) else (math.inf if h == 0.0 else 1.0 / h)
        return float(sum(lay.thickness / lay.conductivity for lay in layers)) + contact + face

    k = scene.heater.interface
    contacts = [lay.contact_resistance for lay in scene.layers]
    # contacts inside each side (one at the heater's own interface is left out: a scale only)
    r_down = resistance(below, env.h_bottom, sum(contacts[: max(k - 1, 0)]))
    r_up = resistance(above, env.h_top, sum(contacts[k:]))
    conductance = sum(1.0 / r for r in (r_down, r_up) if not math.isinf(r))
    return scene.heater.flux / conductance


def _interp(points: tuple[float, ...], values: Any, x: float) -> Any:
    """Linear interpolation of ``values`` (first axis over ``points``) at ``x`` inside them."""
    return np.asarray([np.interp(x, points, column) for column in np.asarray(values).T])


def _patch_error(coverage: float, ratio: float, rise: float) -> tuple[float, bool]:
    """Patch heater: the map's error (bilinear in coverage × log L/H), scaled to ``rise`` [K]."""
    cov, rat = VALIDITY_MAP["coverage"], VALIDITY_MAP["length_over_thickness"]
    inside = cov[0] <= coverage <= cov[-1] and rat[0] <= ratio <= rat[-1]
    if not inside:
        return math.inf, False
    by_coverage = _interp(tuple(np.log(rat)), VALIDITY_MAP["patch_error_K"], math.log(ratio))
    error = float(np.interp(coverage, cov, by_coverage)) if coverage < 1.0 else 0.0
    return error * rise / VALIDITY_MAP["rise_K"], True


def _serpentine_error(pitch: float, width: float, height: float, rise: float) -> tuple[float, bool]:
    """Serpentine: the map's error over pitch/H (∝ pitch below the map: the ripple is q·p/k)."""
    ratios, errors = (
        VALIDITY_MAP["serpentine_pitch_over_thickness"],
        VALIDITY_MAP["serpentine_error_K"],
    )
    fill_low, fill_high = VALIDITY_MAP["serpentine_fill"]
    x = pitch / height
    if x > ratios[-1] or not fill_low <= width / pitch <= fill_high:
        return math.inf, False
    error = errors[0] * x / ratios[0] if x < ratios[0] else float(np.interp(x, ratios, errors))
    return error * rise / VALIDITY_MAP["rise_K"], True


def _edge_error(scene: Scene, length: float, rise: float) -> float:
    """Convective ends: the end faces' share of the loss times the rise [K] (bounds the map).

    2 h_edge H / ((h_bottom + h_top) ℓ) of the heat leaves through the ends; the map measured
    0.82–0.91 of this estimate at h_edge = 12 W/(m² K).
    """
    env, geometry = scene.environment, scene.geometry
    h_faces = env.h_bottom + env.h_top
    h_edge = 0.5 * h_faces if geometry.h_edge is None else geometry.h_edge
    height = float(scene.boundaries[-1])
    return rise * 2.0 * h_edge * height / (h_faces * length) if math.isfinite(h_faces) else 0.0


def _check(assumption: str, holds: bool, estimate: float, source: str) -> dict[str, Any]:
    return {"assumption": assumption, "holds": holds, "estimate": estimate, "source": source}


def decide_model(scene: Scene) -> LadderDecision:
    """Keep the 1-D model or use the 2-D one, for a scene's declared strip geometry.

    Parameters
    ----------
    scene : Scene
        Its ``geometry`` (coverage, serpentine, end faces), stack, heater, environment,
        ``control.strip_length`` [m] and ``simulation.tolerance.temperature`` [K].

    Returns
    -------
    LadderDecision
        ``"1d"`` when the declared geometry is the 1-D model's (full uniform heater, insulated
        ends), or inside the map with an estimated heater-temperature error within the
        tolerance; ``"fem2d"`` otherwise.  The estimate is the sum of the magnitudes of the
        per-feature estimates (conservative: in the map they partly cancel).
    """
    geometry = scene.geometry
    tol = scene.simulation.tolerance.temperature
    height = float(scene.boundaries[-1])
    length = None if scene.control is None else scene.control.strip_length
    rise = steady_rise(scene)
    ratio = None if length is None else length / height
    end_effect = None if ratio is None else VALIDITY_MAP["end_zone_thicknesses"] / ratio
    checks = [
        _check(
            "mean curvature = Eq. 21 (no end zones)",
            end_effect is not None and end_effect <= scene.simulation.tolerance.radius,
            math.nan if end_effect is None else end_effect,
            "end zones of 1.75 H (docs/validity.md; reported, not decisive)",
        )
    ]
    if geometry.one_d:
        return LadderDecision(
            "1d",
            "coverage 1, insulated edges: the 1-D model's own geometry (map: steady error 0, "
            f"pulsed <= 0.0066 K at L/H 5-100); estimated error 0 K <= tolerance {tol:g} K",
            0.0,
            end_effect,
            True,
            tuple(checks),
        )
    assert length is not None and ratio is not None  # parse_geometry requires it
    error, inside = 0.0, True
    if geometry.coverage < 1.0:
        e, ok = _patch_error(geometry.coverage, ratio, rise)
        checks.append(_check("heater covers the length", False, e, "map: coverage x L/H"))
        error, inside = error + e, inside and ok
    if geometry.pitch is not None and geometry.trace_width is not None:
        e, ok = _serpentine_error(geometry.pitch, geometry.trace_width, height, rise)
        source = "map: serpentine pitch/H" + (
            " (extrapolated ∝ pitch)" if ok and geometry.pitch < 0.5 * height else ""
        )
        checks.append(_check("heater is uniform", False, e, source))
        error, inside = error + e, inside and ok
    if geometry.edges == "convective":
        e = _edge_error(scene, length, rise)
        ratios = VALIDITY_MAP["length_over_thickness"]
        env = scene.environment
        ok = ratios[0] <= ratio <= ratios[-1] and math.isfinite(env.h_bottom + env.h_top)
        checks.append(_check("ends lose nothing", e == 0.0, e, "energy balance, bounds the map"))
        error, inside = error + e, inside and ok
    features = ", ".join(c["assumption"] for c in checks[1:])
    if not inside:
        return LadderDecision(
            "fem2d",
            f"declared geometry breaks: {features}; outside the validated map (coverage "
            "0.4-1, L/H 5-100, serpentine pitch/H <= 8 with width/pitch 0.25-0.75, finite face h)"
            ": the 2-D model",
            error,
            end_effect,
            False,
            tuple(checks),
        )
    keep = error <= tol
    return LadderDecision(
        "1d" if keep else "fem2d",
        f"declared geometry breaks: {features}; inside the validated map, estimated heater "
        f"error {error:.3g} K {'<=' if keep else '>'} tolerance {tol:g} K: "
        + ("the 1-D model is within it" if keep else "the 2-D model"),
        error,
        end_effect,
        True,
        tuple(checks),
    )


def check_one_d(scene: Scene, where: str) -> None:
    """Refuse a scene the ladder sends to the 2-D model, in a path that only has the 1-D model.

    For the 1-D entry points other than :func:`plant.simulate` (a fidelity choice, a batched
    sweep, the reference solver, a controller's plant): one call at their top keeps them from
    silently running the 1-D model on a strip the validity map says it is wrong for.

    Parameters
    ----------
    scene : Scene
        Any scene; one without a declared geometry returns at once.
    where : str
        The caller, named in the message (``"plant.choose_fidelity"``).

    Raises
    ------
    ValueError
        Naming ``where``, the decision's reason and :func:`plant.simulate` (which runs the 2-D
        model).
    """
    if scene.geometry.one_d:
        return
    decision = decide_model(scene)
    if decision.model == "fem2d":
        raise ValueError(
            f"{where}: scene {scene.name!r} needs the 2-D model ({decision.reason}); "
            "this path has only the 1-D model: use plant.simulate"
        )
