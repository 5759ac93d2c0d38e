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
    "curvature_sensor_settings",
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


def curvature_sensor_settings(
    rate: Any,
    noise: Any = 0.0,
    latency: Any = 0.0,
    dropout: Any = 0.0,
    key: str = "sensor.curvature",
) -> CurvatureSensorSettings:
    """Validate a curvature sensor's values: the one check of the scene table and the model.

    :func:`parse_sensor` reads ``[sensor.curvature]`` with it, and
    :class:`controllers.CurvatureSensor` checks its fields with it (turning the error into
    its ``ValueError`` naming the field), so both refuse exactly the same values.

    Parameters
    ----------
    rate : float
        Frames per second [1/s], 0 < rate ≤ :data:`MAX_FRAME_RATE`.
    noise : float
        Relative noise of a frame's radius (RMS) [-], in [0, 1).
    latency : float
        Delay of a frame [s], in [0, 3600].
    dropout : float
        Probability that a frame is lost [-], in [0, 1).
    key : str
        The sensor's path, for the errors (each value is ``KEY.rate``, ``KEY.noise``, ...).

    Returns
    -------
    CurvatureSensorSettings
        The values as floats.

    Raises
    ------
    SceneError
        Naming ``KEY.FIELD`` and the value: not a number, not finite, or out of its range.
    """
    rate = read_number(rate, f"{key}.rate", positive=True)
    if rate > MAX_FRAME_RATE:
        raise SceneError(
            f"{key}.rate", f"must be <= {MAX_FRAME_RATE:g} frames/s, got {rate!r} frames/s"
        )
    noise = read_number(noise, f"{key}.noise", nonnegative=True)
    if noise >= 1.0:
        raise SceneError(
            f"{key}.noise",
            f"must lie in [0, 1) (relative to the radius: 0.02 = 2 %), got {noise!r}",
        )
    latency = read_number(latency, f"{key}.latency", nonnegative=True)
    if latency > _MAX_LATENCY:
        raise SceneError(
            f"{key}.latency", f"must be <= {_MAX_LATENCY:g} s (one hour), got {latency!r} s"
        )
    dropout = read_number(dropout, f"{key}.dropout", nonnegative=True)
    if not dropout < 1.0:
        raise SceneError(f"{key}.dropout", f"must be a probability in [0, 1), got {dropout!r}")
    return CurvatureSensorSettings(rate=rate, noise=noise, latency=latency, dropout=dropout)


def _curvature(value: Any, key: str) -> CurvatureSensorSettings:
    """The ``[sensor.curvature]`` sub-table at ``key``, validated."""
    tab = read_table(value, key, _CURVATURE_KEYS, {"rate"})
    return curvature_sensor_settings(
        tab["rate"],
        tab.get("noise", 0.0),
        tab.get("latency", 0.0),
        tab.get("dropout", 0.0),
        key=key,
    )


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
