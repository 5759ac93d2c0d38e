"""The control goal of a scene, resolved once: :class:`GaitSpec`.

A scene's optional ``[control]`` table says what a gait controller must achieve.  Every designer
(feedforward, PI, cycle regulator, optimal duty cycles, MPC) and the closed-loop harness take the
same frozen :class:`GaitSpec`, built by :meth:`GaitSpec.from_scene` from the scene plus explicit
overrides, so a default is decided in exactly one place:

=====================  ===========================================  ==========================
field                  meaning                                      default when absent
=====================  ===========================================  ==========================
``band_mm``            radius band (low, high) [mm]                 none (designers that need
                                                                    it raise a ``ValueError``)
``period``             gait period [s]                              ``[control].period``, else
                                                                    the schedule's period, else
                                                                    25 s
``power_max``          heater capability [W]                        ``heater.power``
``temperature_limit``  never-exceed temperature in the stack [°C]   none (``inf``)
``pwm_period``         heater PWM period [s]; **0 = continuous**    0.5 s
``strip_length``       strip length for stride and speed [m]        17 mm
=====================  ===========================================  ==========================

Controllers decide once per *slot*: the PWM period, or :data:`CONTINUOUS_SLOT` for a continuous
heater (``pwm_period = 0`` then means continuous power everywhere: in the harness, the optimiser
and the MPC alike).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from plant import Scene, load_scene

from .actuators import Heater

__all__ = [
    "CONTINUOUS_SLOT",
    "DEFAULT_PERIOD",
    "DEFAULT_PWM_PERIOD",
    "DEFAULT_STRIP_LENGTH",
    "GaitSpec",
]

#: Gait period [s] when neither ``[control].period`` nor the schedule gives one.
DEFAULT_PERIOD = 25.0
#: PWM period [s] when ``[control].pwm_period`` is absent.
DEFAULT_PWM_PERIOD = 0.5
#: Decision interval [s] of a controller driving a continuous heater (``pwm_period = 0``).
CONTINUOUS_SLOT = 0.5
#: Strip length [m] when ``[control].strip_length`` is absent (the seed paper's 17 mm).
DEFAULT_STRIP_LENGTH = 17e-3


@dataclass(frozen=True)
class GaitSpec:
    """What a gait controller must achieve, validated once.

    Build it with :meth:`from_scene`; the constructor validates every field and raises a
    ``ValueError`` naming the offending one.

    Attributes
    ----------
    band_mm : (float, float) or None
        Radius band (low, high) [mm]; ``None`` if the scene states none.
    period : float
        Gait period [s].
    power_max : float
        Heater capability [W].
    temperature_limit : float
        Never-exceed temperature anywhere in the stack [°C]; ``inf`` for none.
    pwm_period : float
        Heater PWM period [s]; 0 means continuous power.
    strip_length : float
        Strip length for stride and speed [m].
    """

    band_mm: tuple[float, float] | None
    period: float
    power_max: float
    temperature_limit: float
    pwm_period: float
    strip_length: float

    def __post_init__(self) -> None:
        if self.band_mm is not None:
            lo, hi = self.band_mm
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
                raise ValueError(f"band_mm needs 0 < low < high [mm], got {list(self.band_mm)!r}")
        _positive("period", self.period, "s")
        _positive("power_max", self.power_max, "W")
        _positive("strip_length", self.strip_length, "m")
        if not (math.isfinite(self.pwm_period) and self.pwm_period >= 0):
            raise ValueError(f"pwm_period must be >= 0 s (0 = continuous), got {self.pwm_period!r}")
        if math.isnan(self.temperature_limit) or self.temperature_limit == -math.inf:
            # -inf is no limit to has_temperature_limit (not finite): refuse it, as nan
            raise ValueError(
                f"temperature_limit must be a number [°C] or inf, got {self.temperature_limit!r}"
            )

    @classmethod
    def from_scene(cls, scene: Scene | str | Mapping[str, Any], **overrides: Any) -> GaitSpec:
        """Resolve the scene's ``[control]`` table, then apply ``overrides``.

        Parameters
        ----------
        scene : Scene, str or dict
            Anything :func:`plant.load_scene` accepts.
        **overrides
            Field values that replace the scene's (``band_mm``, ``period``, ``power_max``,
            ``temperature_limit``, ``pwm_period``, ``strip_length``); ``None`` keeps the scene's.

        Returns
        -------
        GaitSpec
            The resolved goal.

        Raises
        ------
        ValueError
            An unknown override name, or a value out of range (the message names the field).
        """
        scene = load_scene(scene)
        unknown = sorted(set(overrides) - _FIELDS)
        if unknown:
            raise ValueError(f"unknown GaitSpec field(s) {unknown}; known: {sorted(_FIELDS)}")
        ctrl = scene.control
        schedule_period = scene.heater.schedule.period

        def pick(name: str, default: Any) -> Any:
            if overrides.get(name) is not None:
                return overrides[name]
            value = getattr(ctrl, name) if ctrl is not None else None
            return default if value is None else value

        band = pick("band_mm", None)
        return cls(
            band_mm=None if band is None else _band(band),
            period=_number("period", pick("period", schedule_period or DEFAULT_PERIOD)),
            power_max=_number("power_max", pick("power_max", scene.heater.power)),
            temperature_limit=_number("temperature_limit", pick("temperature_limit", math.inf)),
            pwm_period=_number("pwm_period", pick("pwm_period", DEFAULT_PWM_PERIOD)),
            strip_length=_number("strip_length", pick("strip_length", DEFAULT_STRIP_LENGTH)),
        )

    @classmethod
    def resolve(
        cls,
        scene: Scene | str | Mapping[str, Any],
        spec: GaitSpec | None = None,
        **overrides: Any,
    ) -> GaitSpec:
        """The goal a designer works to: ``spec`` (default: the scene's) after ``overrides``.

        Every designer, the optimiser, the MPC and the harness call this with their
        ``spec=`` argument and their explicit keyword arguments.

        Parameters
        ----------
        scene : Scene, str or dict
            Gives the goal when ``spec`` is None (:meth:`from_scene`).
        spec : GaitSpec, optional
            An already resolved goal; ``overrides`` then replace its fields.
        **overrides
            ``band_mm`` [mm], ``period`` [s], ``power_max`` [W], ``temperature_limit`` [°C]
            (``inf``: none), ``pwm_period`` [s] (0: continuous), ``strip_length`` [m];
            ``None`` keeps the value.

        Returns
        -------
        GaitSpec
            The resolved goal.

        Raises
        ------
        ValueError
            An unknown field name or a value out of range (the message names it).
        """
        if spec is None:
            return cls.from_scene(scene, **overrides)
        return spec.replace(**overrides)

    def replace(self, **changes: Any) -> GaitSpec:
        """A copy with the non-None ``changes`` applied (validated like the constructor).

        Parameters
        ----------
        **changes
            Field values (``None``: keep).

        Returns
        -------
        GaitSpec
            The copy (``self`` when nothing changes).

        Raises
        ------
        ValueError
            An unknown field, or a value out of range (naming the field).
        """
        given = {name: value for name, value in changes.items() if value is not None}
        unknown = sorted(set(given) - _FIELDS)
        if unknown:
            raise ValueError(f"unknown GaitSpec field(s) {unknown}; known: {sorted(_FIELDS)}")
        for name, value in given.items():
            given[name] = _band(value) if name == "band_mm" else _number(name, value)
        return dataclasses.replace(self, **given) if given else self

    @property
    def slot(self) -> float:
        """A controller's decision interval [s]: the PWM period, or :data:`CONTINUOUS_SLOT`."""
        return self.pwm_period if self.pwm_period > 0 else CONTINUOUS_SLOT

    @property
    def has_temperature_limit(self) -> bool:
        """Whether a finite temperature limit applies."""
        return math.isfinite(self.temperature_limit)

    def require_band(self) -> tuple[float, float]:
        """The band [mm], or a ``ValueError`` saying the scene must state one.

        Returns
        -------
        (float, float)
            (low, high) radius [mm].

        Raises
        ------
        ValueError
            Naming ``control.band_mm`` when the goal has no band.
        """
        if self.band_mm is None:
            raise ValueError(
                "control.band_mm: this design needs a radius band [mm]; add band_mm = [low, high]"
                " to the scene's [control] table (or pass band_mm=(low, high) in Python)"
            )
        return self.band_mm

    def heater(self, power_max: float | None = None) -> Heater:
        """The heater this goal drives (``power_max`` [W] overrides the capability).

        Parameters
        ----------
        power_max : float, optional
            Heater capability [W] (default: the goal's).

        Returns
        -------
        controllers.Heater
            Capability [W] and PWM period [s].
        """
        return Heater(self.power_max if power_max is None else power_max, self.pwm_period)


_FIELDS = frozenset(GaitSpec.__dataclass_fields__)


def _number(name: str, value: Any) -> float:
    """``value`` as a float, or a ValueError naming the field (a bool or a string is no value)."""
    if isinstance(value, bool | str | bytes):  # float() would read True as 1 and "25" as 25
        raise ValueError(f"{name} must be a number, got {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None


def _band(value: Any) -> tuple[float, float]:
    """``band_mm`` as (low, high) [mm]: exactly two numbers (a third would be dropped)."""
    if isinstance(value, str | bytes) or not hasattr(value, "__len__") or len(value) != 2:
        raise ValueError(f"band_mm must be [low, high] [mm], got {value!r}")
    return (_number("band_mm", value[0]), _number("band_mm", value[1]))


def _positive(name: str, value: float, unit: str) -> None:
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be > 0 {unit}, got {value!r}")
