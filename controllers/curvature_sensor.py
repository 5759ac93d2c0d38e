"""A curvature sensor model (a camera watching the strip, or a flex sensor) and the scene's sensors.

Frame j is taken at j / ``rate`` [s] from the true radius, with Gaussian noise relative to the
radius, lost with probability ``dropout``, and delivered ``latency`` seconds later; the
closed-loop harness hands every frame delivered by a slot start to a controller that has an
``observe_curvature(t, radius_mm)`` method (docs/controllers.md, "The curvature sensor").
:func:`sensor_models` builds both sensors of a run from the scene's ``[sensor]`` table and the
sensor settings of an uncertainty point (:meth:`plant.UncertaintySet.split`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from plant import Scene, SceneError
from plant.scene_sensor import CurvatureSensorSettings, curvature_sensor_settings

from .actuators import HeaterSensor

__all__ = ["CurvatureSensor", "sensor_models"]

# a stream tag, so a camera and a thermometer with the same seed draw independent noise
_STREAM = 0x63616D


@dataclass
class CurvatureSensor:
    """Frames of the strip's radius: sampled, delayed, noisy and sometimes lost.

    Attributes
    ----------
    rate : float
        Frames per second [1/s]; frame j is taken at j / rate [s].
    noise : float
        Gaussian noise of a frame's radius, relative to the radius (RMS) [-].
    latency : float
        Delay from taking a frame to delivering it [s].
    dropout : float
        Probability that a frame is lost [-] (delivered as ``None``).
    seed : int
        Random seed (its own stream: independent of a :class:`HeaterSensor` with the same seed).

    Raises
    ------
    ValueError
        ``CurvatureSensor.FIELD must ..., got VALUE`` for exactly the values the scene table
        refuses (:func:`plant.scene_sensor.curvature_sensor_settings`, the one validator): a
        rate outside (0, :data:`plant.scene_sensor.MAX_FRAME_RATE`], a noise or dropout outside
        [0, 1), a latency outside [0, 3600] s, a value that is not a finite number.
    """

    rate: float
    noise: float = 0.0
    latency: float = 0.0
    dropout: float = 0.0
    seed: int = 0
    _rng: np.random.Generator = field(init=False, repr=False)

    def __post_init__(self) -> None:
        # the scene table's validator: both refuse the same values (plant.scene_sensor)
        rate, noise, latency, dropout = (
            v.item() if isinstance(v, np.generic) else v  # a NumPy scalar is a number here
            for v in (self.rate, self.noise, self.latency, self.dropout)
        )
        try:
            curvature_sensor_settings(rate, noise, latency, dropout, key="CurvatureSensor")
        except SceneError as exc:
            reason = str(exc).removeprefix(f"{exc.key}: ")
            raise ValueError(f"{exc.key} {reason}") from None  # "CurvatureSensor.rate must ..."
        self.reset()

    def reset(self) -> None:
        """Restart the noise sequence from the seed (the harness calls it before a run)."""
        self._rng = np.random.default_rng([int(self.seed), _STREAM])

    @classmethod
    def from_settings(cls, settings: CurvatureSensorSettings, seed: int = 0) -> CurvatureSensor:
        """The sensor of a scene's ``[sensor.curvature]`` table, seeded with ``seed``."""
        return cls(settings.rate, settings.noise, settings.latency, settings.dropout, seed)

    def frame_time(self, index: int) -> float:
        """Time frame ``index`` is taken [s]."""
        return index / self.rate

    def measure(self, radius: float) -> float | None:
        """One frame of the true radius ``radius`` [mm], or ``None`` if it is lost."""
        if self.dropout and self._rng.random() < self.dropout:
            return None
        return float(radius * (1.0 + self.noise * self._rng.standard_normal()))


def sensor_models(
    scene: Scene, settings: Mapping[str, float] | None = None, seed: int = 0
) -> tuple[HeaterSensor, CurvatureSensor | None]:
    """The thermometer and the curvature sensor of one run.

    Parameters
    ----------
    scene : Scene
        Its ``[sensor]`` table gives the defaults (an ideal thermometer and no curvature sensor
        without one).
    settings : mapping, optional
        Sensor settings that replace the scene's, as :meth:`plant.UncertaintySet.split` returns
        them: ``noise`` [K RMS], ``bias`` [K], ``dropout`` [-] of the thermometer and
        ``curvature.rate`` [frames/s], ``curvature.noise`` [-], ``curvature.latency`` [s],
        ``curvature.dropout`` [-].
    seed : int
        Seed of both (independent streams).

    Returns
    -------
    HeaterSensor
    CurvatureSensor or None
        None when neither the scene nor ``settings`` name a curvature sensor rate.

    Raises
    ------
    ValueError
        For an unknown key (named) or a value out of range.
    """
    values = dict(settings or {})
    known = {"noise", "bias", "dropout"} | {
        f"curvature.{k}" for k in ("rate", "noise", "latency", "dropout")
    }
    unknown = sorted(set(values) - known)
    if unknown:
        raise ValueError(f"unknown sensor setting(s) {unknown}; known: {sorted(known)}")
    sensor = scene.sensor
    thermo = sensor.thermometer if sensor is not None else None
    heater_sensor = HeaterSensor(
        noise=values.get("noise", thermo.noise if thermo else 0.0),
        bias=values.get("bias", thermo.bias if thermo else 0.0),
        dropout=values.get("dropout", 0.0),
        seed=seed,
    )
    base = sensor.curvature if sensor is not None else None
    rate = values.get("curvature.rate", base.rate if base else None)
    if rate is None:
        return heater_sensor, None
    camera = CurvatureSensor(
        rate=rate,
        noise=values.get("curvature.noise", base.noise if base else 0.0),
        latency=values.get("curvature.latency", base.latency if base else 0.0),
        dropout=values.get("curvature.dropout", base.dropout if base else 0.0),
        seed=seed,
    )
    return heater_sensor, camera
