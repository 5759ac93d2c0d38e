"""Whether any schedule reaches the band on one strip: the optimiser asked at a point of a set.

A certificate that fails must say whether the controller or the physics is the limit.  At a
point of the set :func:`physics_check` asks :func:`controllers.optimal_periodic_gait` (on the
exact model of the strip that point describes, with its heater capability) for a periodic gait
that spans the scene's band: success means some schedule holds there, so a failing controller
is the limit; an infeasibility names the binding constraint (heater, temperature limit, cooling
within the period).  Sensor keys do not change the physics and are left out.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from plant import load_scene
from plant.scene import override
from plant.uncertainty import SENSOR_KEYS

from .design_model import ModalModel
from .duty_cycle import optimal_periodic_gait
from .registry import design_plant

__all__ = ["PhysicsCheck", "physics_check", "physics_task"]


@dataclass(frozen=True)
class PhysicsCheck:
    """The optimiser's answer at one point of a set.

    Attributes
    ----------
    params : dict of str to float
        The plant part of the point (override keys, their units).
    reachable : bool
        Some periodic schedule spans the band there (checked on the exact model).
    binding : str or None
        The constraint that cannot be met (None when reachable).
    reason : str
        The optimiser's summary.
    reachable_band_mm : (float, float) or None
        The band that can be reached there [mm] when not reachable (high may be inf).
    """

    params: dict[str, float]
    reachable: bool
    binding: str | None
    reason: str
    reachable_band_mm: tuple[float, float] | None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields (``inf`` as ``None``).

        Returns
        -------
        dict
            ``params``, ``reachable``, ``binding``, ``reason``, ``reachable_band_mm`` [mm].
        """
        from plant import jsonable

        out: dict[str, Any] = jsonable(
            {
                "params": self.params,
                "reachable": self.reachable,
                "binding": self.binding,
                "reason": self.reason,
                "reachable_band_mm": self.reachable_band_mm,
            }
        )
        return out


def physics_check(
    scene_dict: Mapping[str, Any],
    point: Mapping[str, float],
    band_mm: tuple[float, float] | None = None,
) -> PhysicsCheck:
    """Whether any periodic schedule spans the scene's band on the strip ``point``.

    Parameters
    ----------
    scene_dict : mapping
        :func:`plant.scene_to_dict` of the nominal scene.
    point : mapping of str to float
        A point of the set; ``sensor.*`` keys are ignored, ``power_max`` [W] is the heater
        capability, the other keys override the scene (:func:`plant.override`).
    band_mm : (float, float), optional
        The band to span [mm] (default: the scene's).

    Returns
    -------
    PhysicsCheck
        An optimiser that stops with an error is reported with ``binding = "error"`` and the
        error as the reason (never silent); :attr:`Certificate.unreachable` leaves such points
        out (no verdict), :attr:`Certificate.optimiser_errors` lists them.
    """
    changes = {k: float(v) for k, v in point.items() if k not in SENSOR_KEYS}
    params = dict(changes)
    power_max = changes.pop("power_max", None)
    try:
        scene = override(load_scene(scene_dict), changes)
        result = optimal_periodic_gait(
            ModalModel(design_plant(scene)), band_mm=band_mm, power_max=power_max
        )
    except (ValueError, RuntimeError, ArithmeticError) as exc:
        return PhysicsCheck(params, False, "error", f"{type(exc).__name__}: {exc}", None)
    band = result.reachable_band_mm
    return PhysicsCheck(
        params,
        bool(result.success),
        result.binding,
        result.reason,
        None if band is None else (float(band[0]), float(band[1])),
    )


def physics_task(
    task: tuple[dict[str, Any], dict[str, float], tuple[float, float] | None],
) -> PhysicsCheck:
    """:func:`physics_check` of a shipped ``(scene dict, point, band)`` (what executors map).

    Parameters
    ----------
    task : (dict, dict of str to float, (float, float) or None)
        ``scene_dict``, ``point`` and ``band_mm`` [mm] of :func:`physics_check`.

    Returns
    -------
    PhysicsCheck
        As :func:`physics_check`.
    """
    return physics_check(*task)
