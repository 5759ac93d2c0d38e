"""The ``[control]`` table of a scene: what a controller must achieve, and its sanity ranges.

Parsed by :func:`plant.load_scene` (the rules and units are on docs/scenes.md); the defaults of
absent keys are resolved in one place, :class:`controllers.GaitSpec`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from .scene_values import SceneError, read_number, read_numbers, read_table

__all__ = ["Control", "parse_control"]


@dataclass(frozen=True)
class Control:
    """What a controller must achieve (all optional).

    Attributes
    ----------
    band_mm : tuple of float or None
        Radius band (low, high) [mm].
    period : float or None
        Gait period [s].
    power_max : float or None
        Heater capability [W].
    temperature_limit : float or None
        Never-exceed temperature anywhere in the stack [°C].
    pwm_period : float or None
        Heater PWM period [s]; 0 means continuous power.
    strip_length : float or None
        Strip length for stride and speed [m].
    """

    band_mm: tuple[float, float] | None = None
    period: float | None = None
    power_max: float | None = None
    temperature_limit: float | None = None
    pwm_period: float | None = None
    strip_length: float | None = None


_CONTROL_KEYS = {
    "band_mm",
    "period",
    "power_max",
    "temperature_limit",
    "pwm_period",
    "strip_length",
}


# Sanity ranges of the [control] keys (docs/scenes.md): wide enough for any bench strip, narrow
# enough to catch a value typed in the wrong unit (strip_length = 17 meant as mm, a period in ms).
_CONTROL_LIMITS = {
    "band_mm": 10_000.0,  # [mm] a radius above 10 m is a flat strip
    "period": 3600.0,  # [s] one gait cycle within an hour
    "strip_length": 1.0,  # [m]
    "temperature_limit": 1000.0,  # [°C] above any polymer's decomposition
}


def _control_band(raw: Any, key: str) -> tuple[float, float]:
    vals = read_numbers(raw, key, min_len=2)
    if len(vals) != 2:
        raise SceneError(key, f"expected [low, high] in mm, got {list(vals)!r}")
    if not 0 < vals[0] < vals[1]:
        raise SceneError(key, f"needs 0 < low < high [mm], got {list(vals)!r}")
    if vals[1] > _CONTROL_LIMITS["band_mm"]:
        raise SceneError(
            key, f"high = {vals[1]!r} mm exceeds {_CONTROL_LIMITS['band_mm']:g} mm (a 10 m radius)"
        )
    return vals[0], vals[1]


def _at_most(value: float | None, key: str, limit: float, unit: str, hint: str = "") -> None:
    if value is not None and value > limit:
        raise SceneError(key, f"{value!r} {unit} exceeds {limit:g} {unit}{hint}")


def parse_control(value: Any, key: str, heater_power: float, ambient: float) -> Control:
    """Validate a scene's ``[control]`` table (``key`` is its path) into a :class:`Control`.

    ``heater_power`` [W] and ``ambient`` [°C] are the scene's: ``power_max`` must not be below
    the nominal power and ``temperature_limit`` must exceed the ambient temperature.

    Parameters
    ----------
    value : Any
        The table: ``band_mm`` [mm], ``period`` [s], ``power_max`` [W], ``temperature_limit``
        [°C], ``pwm_period`` [s], ``strip_length`` [m], all optional.
    key : str
        Its path in the scene, for the errors.
    heater_power : float
        The scene's nominal heater power [W].
    ambient : float
        The scene's ambient [°C].

    Returns
    -------
    Control
        The validated settings (None for each key not given).

    Raises
    ------
    SceneError
        Naming the key: a bad band, a non-positive value, a ``power_max`` below the nominal
        power, a limit not above the ambient, or a value beyond its plausible maximum.
    """
    tab = read_table(value, key, _CONTROL_KEYS, set())
    band = _control_band(tab["band_mm"], f"{key}.band_mm") if "band_mm" in tab else None

    def opt(name: str, **kw: bool) -> float | None:
        return read_number(tab[name], f"{key}.{name}", **kw) if name in tab else None

    power_max = opt("power_max", positive=True)
    if power_max is not None and heater_power > power_max * (1 + 1e-12):
        raise SceneError(
            f"{key}.power_max",
            f"{power_max!r} W is below the nominal heater.power {heater_power!r} W",
        )
    limit = opt("temperature_limit")
    if limit is not None and not limit > ambient:
        raise SceneError(
            f"{key}.temperature_limit",
            f"{limit!r} °C must exceed the ambient temperature {ambient!r} °C",
        )
    _at_most(limit, f"{key}.temperature_limit", _CONTROL_LIMITS["temperature_limit"], "°C")
    period = opt("period", positive=True)
    _at_most(period, f"{key}.period", _CONTROL_LIMITS["period"], "s", " (one hour)")
    pwm_period = opt("pwm_period", nonnegative=True)
    _at_most(pwm_period, f"{key}.pwm_period", _CONTROL_LIMITS["period"], "s", " (one hour)")
    if period is not None:
        _at_most(pwm_period, f"{key}.pwm_period", period, "s", f" (the gait {key}.period)")
    strip_length = opt("strip_length", positive=True)
    _at_most(
        strip_length,
        f"{key}.strip_length",
        _CONTROL_LIMITS["strip_length"],
        "m",
        " (the length is in metres: 17 mm is 0.017)",
    )
    return Control(
        band_mm=band,
        period=period,
        power_max=power_max,
        temperature_limit=limit,
        pwm_period=pwm_period,
        strip_length=strip_length,
    )
