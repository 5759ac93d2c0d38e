"""The ``[sensor]`` table of a scene: the thermometer and an optional curvature sensor.

Parsed by :func:`plant.load_scene` (the rules and units are on docs/scenes.md, "[sensor]").  The
thermometer is the heater's own resistance read as the heater-plane temperature (``noise`` [K
RMS], ``bias`` [K]); the curvature sensor (``[sensor.curvature]``: a camera or a flex sensor)
delivers the strip's radius ``rate`` times per second, ``latency`` seconds after it was taken,
with a relative noise and a dropout probability.  The closed-loop harness builds its sensor
models from these (:class:`controllers.HeaterSensor`, :class:`controllers.CurvatureSensor`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from .scene_values import SceneError, read_number, read_table

__all__ = [
    "MAX_FRAME_RATE",
    "CurvatureSensorSettings",
    "SensorSettings",
    "ThermometerSettings",
    "parse_sensor",
    "sensor_to_dict",
]


@dataclass(frozen=True)
class ThermometerSettings:
    """The heater-plane thermometer of a scene.

    Attributes
    ----------
    noise : float
        Gaussian noise of a reading, RMS [K].
    bias : float
        Constant offset of every reading [K].
    """

    noise: float = 0.0
    bias: float = 0.0


@dataclass(frozen=True)
class CurvatureSensorSettings:
    """A sensor of the strip's curvature (a camera watching its profile, or a flex sensor).

    Attributes
    ----------
    rate : float
        Frames per second [1/s]; frame j is taken at j / rate [s].
    noise : float
        Gaussian noise of a frame's radius, relative to the radius (RMS) [-].
    latency : float
        Time from taking a frame to its delivery to the controller [s].
    dropout : float
        Probability that a frame is lost [-], in [0, 1).
    """

    rate: float
    noise: float = 0.0
    latency: float = 0.0
    dropout: float = 0.0


@dataclass(frozen=True)
class SensorSettings:
    """The scene's ``[sensor]`` table.

    Attributes
    ----------
    thermometer : ThermometerSettings
        The table's own ``noise`` and ``bias`` (an ideal thermometer when absent).
    curvature : CurvatureSensorSettings or None
        ``[sensor.curvature]``; None: the strip's curvature is not measured.
    """

    thermometer: ThermometerSettings = ThermometerSettings()
    curvature: CurvatureSensorSettings | None = None


_SENSOR_KEYS = {"noise", "bias", "curvature"}
_CURVATURE_KEYS = {"rate", "noise", "latency", "dropout"}
# sanity limits: a camera faster than 10 kHz or a frame delivered an hour late is a unit typo
#: Highest frame rate a curvature sensor may state [frames/s] (the harness samples each frame).
MAX_FRAME_RATE = 10_000.0
_MAX_LATENCY = 3600.0  # [s]


def _curvature(value: Any, key: str) -> CurvatureSensorSettings:
    tab = read_table(value, key, _CURVATURE_KEYS, {"rate"})
    rate = read_number(tab["rate"], f"{key}.rate", positive=True)
    if rate > MAX_FRAME_RATE:
        raise SceneError(f"{key}.rate", f"{rate!r} frames/s exceeds {MAX_FRAME_RATE:g} frames/s")
    noise = read_number(tab.get("noise", 0.0), f"{key}.noise", nonnegative=True)
    if noise >= 1.0:
        raise SceneError(
            f"{key}.noise", f"{noise!r} is relative to the radius (0.02 = 2 %) and must be < 1"
        )
    latency = read_number(tab.get("latency", 0.0), f"{key}.latency", nonnegative=True)
    if latency > _MAX_LATENCY:
        raise SceneError(f"{key}.latency", f"{latency!r} s exceeds {_MAX_LATENCY:g} s (one hour)")
    dropout = read_number(tab.get("dropout", 0.0), f"{key}.dropout", nonnegative=True)
    if not dropout < 1.0:
        raise SceneError(f"{key}.dropout", f"a probability in [0, 1) is needed, got {dropout!r}")
    return CurvatureSensorSettings(rate=rate, noise=noise, latency=latency, dropout=dropout)


def parse_sensor(value: Any, key: str = "sensor") -> SensorSettings:
    """Validate a scene's ``[sensor]`` table (``key`` is its path) into :class:`SensorSettings`.

    Parameters
    ----------
    value : Any
        The table: ``noise`` [K RMS], ``bias`` [K] of the heater thermometer and an optional
        ``curvature`` sub-table (``rate`` [1/s], relative ``noise`` [-], ``latency`` [s],
        ``dropout`` [-]).
    key : str
        The table's path in the scene, for the errors.

    Returns
    -------
    SensorSettings
        The thermometer settings and the curvature sensor (None without a ``curvature`` table).

    Raises
    ------
    SceneError
        Naming the key: an unknown key, a non-finite value, a negative noise, latency or dropout,
        a rate ≤ 0, a relative noise ≥ 1 or a dropout ≥ 1.
    """
    tab = read_table(value, key, _SENSOR_KEYS, set())
    thermometer = ThermometerSettings(
        noise=read_number(tab.get("noise", 0.0), f"{key}.noise", nonnegative=True),
        bias=read_number(tab.get("bias", 0.0), f"{key}.bias"),
    )
    curvature = _curvature(tab["curvature"], f"{key}.curvature") if "curvature" in tab else None
    return SensorSettings(thermometer, curvature)


def sensor_to_dict(settings: SensorSettings) -> dict[str, Any]:
    """The TOML-structured dict of a ``[sensor]`` table (``parse_sensor`` reads it back).

    Parameters
    ----------
    settings : SensorSettings
        The sensor settings.

    Returns
    -------
    dict
        ``noise`` [K RMS], ``bias`` [K] and, with a curvature sensor, ``curvature`` =
        {``rate`` [1/s], ``noise`` [-], ``latency`` [s], ``dropout`` [-]}.
    """
    out: dict[str, Any] = {"noise": settings.thermometer.noise, "bias": settings.thermometer.bias}
    c = settings.curvature
    if c is not None:
        out["curvature"] = {
            "rate": c.rate, "noise": c.noise, "latency": c.latency, "dropout": c.dropout,
        }  # fmt: skip
    return out
