"""Scenes: the validated description of one simulation situation.

A scene is a TOML file (or the equivalent ``dict``) describing the layer stack, the heater and its
schedule, the environment, the simulation horizon and tolerance, and optionally what a controller
must achieve.  :func:`load_scene` turns it into a frozen, typed :class:`Scene`.  Every problem with
the input raises :class:`SceneError` (a :class:`ValueError`) whose message names the key path and
the offending value.

Units are SI except temperatures (°C) and the radius band (mm).
"""

from __future__ import annotations

import math
import os
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from .key_paths import parse_key_path
from .scene_control import Control, parse_control
from .scene_geometry import StripGeometry, geometry_to_dict, parse_geometry, split_geometry
from .scene_physics import (
    Environment,
    InitialState,
    environment_to_dict,
    parse_environment,
    parse_initial,
)
from .scene_sensor import MAX_FRAME_RATE, SensorSettings, parse_sensor, sensor_to_dict
from .scene_values import SceneError, read_number, read_numbers, read_string, read_table
from .uncertainty import UncertaintySet, check_sensor_targets, parse_uncertainty

__all__ = [
    "Control",
    "Environment",
    "Heater",
    "InitialState",
    "Layer",
    "Scene",
    "SceneError",
    "Schedule",
    "ShrinkCurve",
    "Simulation",
    "Tolerance",
    "bundled_scenes",
    "load_scene",
    "override",
    "scene_to_dict",
]

ScheduleKind = Literal["constant", "pulsed", "duty", "piecewise"]


# ---------------------------------------------------------------------------------------------
# Typed scene pieces
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ShrinkCurve:
    """Piecewise-linear shrink strain of an active layer versus temperature.

    Clamped outside its range: below the first temperature the strain is ``strain[0]``, above
    the last it is ``strain[-1]``.

    Attributes
    ----------
    temperature : tuple of float
        Strictly increasing knot temperatures [°C].
    strain : tuple of float
        Shrink (contraction) strain at the knots [-]; positive means the layer shortens.
    """

    temperature: tuple[float, ...]
    strain: tuple[float, ...]

    def __post_init__(self) -> None:
        # lists or arrays evaluate the same but do not hash (curves are cache keys): tuples
        object.__setattr__(self, "temperature", tuple(float(v) for v in self.temperature))
        object.__setattr__(self, "strain", tuple(float(v) for v in self.strain))

    def __call__(self, temperature_c: NDArray[np.float64] | float) -> NDArray[np.float64]:
        """Shrink strain [-] at temperatures ``temperature_c`` [°C] (clamped at the ends)."""
        return np.asarray(np.interp(temperature_c, self.temperature, self.strain), dtype=float)


@dataclass(frozen=True)
class Layer:
    """One layer of the stack (bottom to top in :attr:`Scene.layers`).

    Attributes
    ----------
    name : str
        Label used in reports.
    thickness : float
        [m]
    conductivity : float
        Thermal conductivity k [W/(m K)].
    diffusivity : float
        Thermal diffusivity α [m²/s]; the volumetric heat capacity is k / α [J/(m³ K)].
    modulus : float
        Young's modulus E [Pa].
    shrink_strain : ShrinkCurve or None
        Temperature-driven shrink strain; ``None`` for a passive layer.
    thermal_expansion : float
        Linear thermal expansion coefficient [1/K] relative to the ambient temperature
        (0 neglects it, as the seed paper does for PI).
    contact_resistance : float
        Thermal contact resistance between this layer and the next one up [m² K/W] (0: perfect
        contact; the top layer has none).
    """

    name: str
    thickness: float
    conductivity: float
    diffusivity: float
    modulus: float
    shrink_strain: ShrinkCurve | None = None
    thermal_expansion: float = 0.0
    contact_resistance: float = 0.0

    @property
    def heat_capacity(self) -> float:
        """Volumetric heat capacity ρc = k / α [J/(m³ K)]."""
        return self.conductivity / self.diffusivity

    @property
    def is_active(self) -> bool:
        """True if the layer has a temperature-dependent eigenstrain (shrink or expansion)."""
        return self.shrink_strain is not None or self.thermal_expansion != 0.0


@dataclass(frozen=True)
class Schedule:
    """Normalised heater input u(t) ∈ [0, 1] (fraction of :attr:`Heater.power`).

    Kinds
    -----
    ``constant``
        u = 1 from t = 0.
    ``pulsed``
        On for ``on_time`` at the start of every ``period``, off for the rest.
    ``duty``
        Period k is on for ``duty[k] * period``, then off; after the list the heater is off unless
        ``repeat`` is true (then the list cycles).
    ``piecewise``
        ``levels[i]`` holds from ``times[i]`` until the next time; the last level holds; u = 0
        before ``times[0]``.
    """

    kind: ScheduleKind
    period: float | None = None
    on_time: float | None = None
    duty: tuple[float, ...] = ()
    repeat: bool = False
    times: tuple[float, ...] = ()
    levels: tuple[float, ...] = ()


@dataclass(frozen=True)
class Heater:
    """The planar heater.

    Attributes
    ----------
    interface : int
        Boundary index where the heater sits: 0 is the bottom face, ``i`` the top of
        ``layers[i-1]``, ``len(layers)`` the top face.
    power : float
        Nominal heater power at u = 1 [W].
    area : float
        Area over which the power spreads [m²]; the flux density is ``power / area``.
    schedule : Schedule
        Normalised input u(t).
    """

    interface: int
    power: float
    area: float
    schedule: Schedule

    @property
    def flux(self) -> float:
        """Heat flux density at u = 1 [W/m²]."""
        return self.power / self.area


@dataclass(frozen=True)
class Tolerance:
    """Accuracy the scene asks for: temperature [K, absolute], radius [-, relative]."""

    temperature: float = 0.01
    radius: float = 1e-3


@dataclass(frozen=True)
class Simulation:
    """Horizon ``duration`` [s], output spacing ``dt`` [s] and the :class:`Tolerance`."""

    duration: float
    dt: float
    tolerance: Tolerance = field(default_factory=Tolerance)

    @property
    def times(self) -> NDArray[np.float64]:
        """Uniform output times 0, dt, 2 dt, ... ≤ duration [s] (the end is included)."""
        n = math.floor(self.duration / self.dt + 1e-9)
        t = np.arange(n + 1, dtype=float) * self.dt
        if self.duration - t[-1] > 1e-9 * self.duration:
            t = np.append(t, self.duration)
        return t


@dataclass(frozen=True)
class Scene:
    """One validated situation: stack, heater, environment, horizon, tolerance, control goal.

    ``uncertainty`` is the ``[uncertainty]`` table (:class:`plant.uncertainty.UncertaintySet`):
    the ranges a real strip's values may take, or None.  ``initial`` is the ``[initial]``
    table (:class:`plant.scene_physics.InitialState`), or None: the steady state with the heater
    off.  ``geometry`` (:class:`plant.scene_geometry.StripGeometry`) is what the strip declares
    beyond the 1-D model (heater coverage, serpentine, end faces); its defaults are the 1-D model.
    ``sensor`` is the ``[sensor]`` table (:class:`plant.scene_sensor.SensorSettings`:
    thermometer, curvature sensor), or None.
    """

    name: str
    layers: tuple[Layer, ...]
    heater: Heater
    environment: Environment
    simulation: Simulation
    control: Control | None = None
    uncertainty: UncertaintySet | None = None
    initial: InitialState | None = None
    geometry: StripGeometry = field(default_factory=StripGeometry)  # coverage, serpentine, ends
    sensor: SensorSettings | None = None

    @property
    def boundaries(self) -> NDArray[np.float64]:
        """Z of the layer boundaries, bottom face first (length ``len(layers) + 1``) [m]."""
        return np.concatenate([[0.0], np.cumsum([layer.thickness for layer in self.layers])])

    @property
    def heater_z(self) -> float:
        """Height of the heater plane [m]."""
        return float(self.boundaries[self.heater.interface])

    def with_schedule(self, schedule: Schedule) -> Scene:
        """A copy of the scene with another heater schedule.

        Parameters
        ----------
        schedule : Schedule
            The new heater schedule.

        Returns
        -------
        Scene
            The copy.
        """
        return replace(self, heater=replace(self.heater, schedule=schedule))


# ---------------------------------------------------------------------------------------------
# Loading and validation
# ---------------------------------------------------------------------------------------------

_SCENE_KEYS = {
    "name", "layers", "heater", "environment", "simulation", "control", "uncertainty", "initial",
    "sensor",
}  # fmt: skip
_LAYER_KEYS = {
    "name",
    "thickness",
    "conductivity",
    "diffusivity",
    "modulus",
    "shrink_strain",
    "thermal_expansion",
    "contact_resistance",
}
_HEATER_KEYS = {"interface", "power", "area", "schedule"}
_SIM_KEYS = {"duration", "dt", "tolerance"}
_TOL_KEYS = {"temperature", "radius"}
_SCHEDULE_KEYS: dict[str, set[str]] = {
    "constant": {"kind"},
    "pulsed": {"kind", "period", "on_time"},
    "duty": {"kind", "period", "duty", "repeat"},
    "piecewise": {"kind", "times", "levels"},
}


def _shrink(value: Any, key: str) -> ShrinkCurve:
    tab = read_table(value, key, {"temperature", "strain"}, {"temperature", "strain"})
    temps = read_numbers(tab["temperature"], f"{key}.temperature")
    strains = read_numbers(tab["strain"], f"{key}.strain")
    if len(temps) != len(strains):
        raise SceneError(
            key,
            f"temperature and strain have unequal lengths ({len(temps)} vs {len(strains)})",
        )
    for i in range(1, len(temps)):
        if not temps[i] > temps[i - 1]:
            raise SceneError(
                f"{key}.temperature",
                f"must be strictly increasing, got {temps[i - 1]!r} then {temps[i]!r} at index {i}",
            )
    return ShrinkCurve(temps, strains)


def _layer(value: Any, key: str) -> Layer:
    tab = read_table(
        value,
        key,
        _LAYER_KEYS,
        {"name", "thickness", "conductivity", "diffusivity", "modulus"},
    )
    shrink = (
        _shrink(tab["shrink_strain"], f"{key}.shrink_strain") if "shrink_strain" in tab else None
    )
    return Layer(
        name=read_string(tab["name"], f"{key}.name"),
        thickness=read_number(tab["thickness"], f"{key}.thickness", positive=True),
        conductivity=read_number(tab["conductivity"], f"{key}.conductivity", positive=True),
        diffusivity=read_number(tab["diffusivity"], f"{key}.diffusivity", positive=True),
        modulus=read_number(tab["modulus"], f"{key}.modulus", positive=True),
        shrink_strain=shrink,
        thermal_expansion=read_number(
            tab.get("thermal_expansion", 0.0), f"{key}.thermal_expansion"
        ),
        contact_resistance=read_number(
            tab.get("contact_resistance", 0.0), f"{key}.contact_resistance", nonnegative=True
        ),
    )


def _schedule(value: Any, key: str) -> Schedule:
    if not isinstance(value, Mapping):
        raise SceneError(key, f"expected a table, got {type(value).__name__} {value!r}")
    if "kind" not in value:
        raise SceneError(f"{key}.kind", "missing required key")
    kind = value["kind"]
    if kind not in _SCHEDULE_KEYS:
        raise SceneError(
            f"{key}.kind", f"unknown schedule kind {kind!r} (allowed: {', '.join(_SCHEDULE_KEYS)})"
        )
    allowed = _SCHEDULE_KEYS[kind]
    tab = read_table(value, key, allowed, allowed - {"repeat"})
    if kind == "constant":
        return Schedule("constant")
    if kind == "pulsed":
        return _pulsed(tab, key)
    if kind == "duty":
        return _duty(tab, key)
    return _piecewise(tab, key)


def _pulsed(tab: Mapping[str, Any], key: str) -> Schedule:
    period = read_number(tab["period"], f"{key}.period", positive=True)
    on_time = read_number(tab["on_time"], f"{key}.on_time", nonnegative=True)
    if on_time > period:
        raise SceneError(f"{key}.on_time", f"{on_time!r} exceeds period {period!r}")
    return Schedule("pulsed", period=period, on_time=on_time)


def _duty(tab: Mapping[str, Any], key: str) -> Schedule:
    period = read_number(tab["period"], f"{key}.period", positive=True)
    duty = read_numbers(tab["duty"], f"{key}.duty")
    for i, d in enumerate(duty):
        if not 0.0 <= d <= 1.0:
            raise SceneError(f"{key}.duty[{i}]", f"must lie in [0, 1], got {d!r}")
    repeat = tab.get("repeat", False)
    if not isinstance(repeat, bool):
        raise SceneError(f"{key}.repeat", f"expected true or false, got {repeat!r}")
    return Schedule("duty", period=period, duty=duty, repeat=repeat)


def _piecewise(tab: Mapping[str, Any], key: str) -> Schedule:
    times = read_numbers(tab["times"], f"{key}.times")
    levels = read_numbers(tab["levels"], f"{key}.levels")
    if len(times) != len(levels):
        raise SceneError(
            key, f"times and levels have unequal lengths ({len(times)} vs {len(levels)})"
        )
    if times[0] < 0:
        raise SceneError(f"{key}.times[0]", f"must be >= 0, got {times[0]!r}")
    for i in range(1, len(times)):
        if not times[i] > times[i - 1]:
            raise SceneError(
                f"{key}.times",
                f"must be strictly increasing, got {times[i - 1]!r} then {times[i]!r} at index {i}",
            )
    for i, u in enumerate(levels):
        if not 0.0 <= u <= 1.0:
            raise SceneError(f"{key}.levels[{i}]", f"must lie in [0, 1], got {u!r}")
    return Schedule("piecewise", times=times, levels=levels)


def _scene_from_dict(data: Mapping[str, Any]) -> Scene:
    data, raw_geometry = split_geometry(data) if isinstance(data, Mapping) else (data, {})
    top = read_table(
        data, "", _SCENE_KEYS, {"name", "layers", "heater", "environment", "simulation"}
    )
    name = read_string(top["name"], "name")

    raw_layers = top["layers"]
    if isinstance(raw_layers, str | bytes | Mapping) or not isinstance(raw_layers, Sequence):
        raise SceneError("layers", f"expected an array of tables, got {raw_layers!r}")
    if len(raw_layers) < 1:
        raise SceneError("layers", "needs at least one layer")
    layers = tuple(_layer(v, f"layers[{i}]") for i, v in enumerate(raw_layers))

    if layers[-1].contact_resistance != 0.0:
        raise SceneError(
            f"layers[{len(layers) - 1}].contact_resistance",
            f"{layers[-1].contact_resistance!r}: the top layer has no layer above it (the "
            "resistance is between a layer and the next one up)",
        )
    env = parse_environment(top["environment"])

    h_tab = read_table(top["heater"], "heater", _HEATER_KEYS, _HEATER_KEYS)
    interface = int(read_number(h_tab["interface"], "heater.interface", integer=True))
    if not 0 <= interface <= len(layers):
        raise SceneError(
            "heater.interface",
            f"{interface} is out of range 0..{len(layers)} (0 = bottom face, "
            f"{len(layers)} = top face)",
        )
    heater = Heater(
        interface=interface,
        power=read_number(h_tab["power"], "heater.power", nonnegative=True),
        area=read_number(h_tab["area"], "heater.area", positive=True),
        schedule=_schedule(h_tab["schedule"], "heater.schedule"),
    )
    _check_heater_face(heater, env, len(layers))

    s_tab = read_table(top["simulation"], "simulation", _SIM_KEYS, {"duration", "dt"})
    tol = Tolerance()
    if "tolerance" in s_tab:
        t_tab = read_table(s_tab["tolerance"], "simulation.tolerance", _TOL_KEYS, set())
        tol = Tolerance(
            temperature=read_number(
                t_tab.get("temperature", tol.temperature),
                "simulation.tolerance.temperature",
                positive=True,
            ),
            radius=read_number(
                t_tab.get("radius", tol.radius), "simulation.tolerance.radius", positive=True
            ),
        )
    sim = Simulation(
        duration=read_number(s_tab["duration"], "simulation.duration", positive=True),
        dt=read_number(s_tab["dt"], "simulation.dt", positive=True),
        tolerance=tol,
    )
    if sim.dt > sim.duration:
        raise SceneError("simulation.dt", f"{sim.dt!r} s exceeds duration {sim.duration!r} s")

    control = None
    if "control" in top:
        control = parse_control(top["control"], "control", heater.power, env.ambient)
    initial = None
    if "initial" in top:
        schedule = heater.schedule
        periodic = schedule.kind in ("constant", "pulsed") or (
            schedule.kind == "duty" and schedule.repeat
        )
        total = float(sum(layer.thickness for layer in layers))
        initial = parse_initial(top["initial"], len(layers), total, periodic)
    strip_length = None if control is None else control.strip_length
    geometry = parse_geometry(raw_geometry, strip_length, (env.h_bottom, env.h_top))
    scene = Scene(name, layers, heater, env, sim, control, initial=initial, geometry=geometry)
    if "sensor" in top:
        scene = replace(scene, sensor=parse_sensor(top["sensor"], "sensor"))
    if "uncertainty" not in top:
        return scene
    uncertainty = parse_uncertainty(
        top["uncertainty"], lambda key: _nominal_value(scene, key), lambda c: override(scene, c)
    )
    has_camera = scene.sensor is not None and scene.sensor.curvature is not None
    check_sensor_targets(uncertainty, has_camera, MAX_FRAME_RATE)
    return replace(scene, uncertainty=uncertainty)


def _check_heater_face(heater: Heater, env: Environment, n_layers: int) -> None:
    """A heater on a face held at its ambient (h = inf) heats nothing: refuse it."""
    faces = {0: ("h_bottom", env.h_bottom), n_layers: ("h_top", env.h_top)}
    if heater.interface in faces and math.isinf(faces[heater.interface][1]):
        key = faces[heater.interface][0]
        raise SceneError(
            "heater.interface",
            f"{heater.interface}: the heater sits on the face with environment.{key} = inf, "
            "which is held at its ambient, so it would heat nothing",
        )


def bundled_scenes() -> list[str]:
    """Names of the scenes shipped with the package (usable in :func:`load_scene`).

    Returns
    -------
    list of str
        The names, sorted (``gait-default``, ...), without ``.toml``.
    """
    folder = resources.files("plant") / "scenes"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def load_scene(source: str | Path | Mapping[str, Any] | Scene) -> Scene:
    """Load and validate a scene.

    Parameters
    ----------
    source : str, Path, dict or Scene
        A path to a TOML file, the name of a bundled scene (see :func:`bundled_scenes`), a dict
        with the TOML structure, or an already validated :class:`Scene` (returned unchanged).

    Returns
    -------
    Scene
        The frozen, validated scene.

    Raises
    ------
    SceneError
        If a key is unknown or missing, a value has the wrong type, is not finite or is out of
        range; the message names the key path and the value.
    FileNotFoundError
        If ``source`` is neither an existing file nor a bundled scene name.
    TypeError
        If ``source`` is none of the accepted types (e.g. ``None``).

    Examples
    --------
    >>> scene = load_scene("paper-printed-pulsed")
    >>> scene.heater.schedule.kind
    'pulsed'
    """
    if isinstance(source, Scene):
        return source
    if isinstance(source, Mapping):
        return _scene_from_dict(source)
    if not isinstance(source, str | os.PathLike):
        raise TypeError(
            f"scene: expected a Scene, a mapping, a file path or a bundled scene name, "
            f"got {type(source).__name__} {source!r}"
        )
    path = Path(source)
    if path.is_file():
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError as exc:  # a binary file, or another encoding
            raise SceneError("", f"{path} is not UTF-8 text (TOML is): {exc.reason}") from None
        origin = str(path)
    else:
        name = str(source)
        if name not in bundled_scenes():
            raise FileNotFoundError(
                f"scene {name!r} is neither a file nor a bundled scene "
                f"(bundled: {', '.join(bundled_scenes())})"
            )
        text = (resources.files("plant") / "scenes" / f"{name}.toml").read_text(encoding="utf-8")
        origin = f"bundled scene {name!r}"
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError("", f"{origin} is not valid TOML: {exc}") from None
    return _scene_from_dict(data)


_LAYER_OVERRIDES = {"thickness", "conductivity", "diffusivity", "modulus", "thermal_expansion"}
_UNKNOWN_OVERRIDE = (
    "unknown override (allowed: h_top, h_bottom, ambient, power, power_max, layers.N.KEY)"
)


def override(scene: Scene, changes: Mapping[str, float]) -> Scene:
    """A copy of ``scene`` with some physical values replaced (for mismatch studies).

    Parameters
    ----------
    scene : Scene
    changes : mapping of str to float
        Keys: ``h_top``, ``h_bottom``, ``ambient`` [°C], ``power`` [W] (heater.power),
        ``power_max`` [W] (control.power_max), ``layers.N.KEY`` with KEY one of thickness,
        conductivity, diffusivity, modulus, thermal_expansion, and ``layers.N.shrink_shift``
        [K] (moves the shrink curve along T) or ``layers.N.shrink_scale`` [-] (scales its strain).

    Returns
    -------
    Scene
        Validated again, so bad values raise :class:`SceneError` naming the key.  The copy has
        no ``uncertainty``: it is one strip of the set (and factors would be re-read against a
        changed nominal value).
    """
    env = scene.environment
    heater = scene.heater
    control = scene.control
    layers = list(scene.layers)
    for key, raw in changes.items():
        value = read_number(raw, key)
        if key == "ambient" and None not in (env.ambient_bottom, env.ambient_top):
            raise SceneError(
                key,
                "the scene gives ambient_bottom and ambient_top (no shared ambient to change)",
            )
        if key in ("h_top", "h_bottom", "ambient"):
            env = replace(env, **{key: value})
        elif key == "power":
            heater = replace(heater, power=value)
        elif key == "power_max":
            control = replace(control or Control(), power_max=value)
        elif key.startswith(("layers.", "layers[")):
            i, attr = _layer_override_key(key, len(layers))
            layers[i] = _override_layer(layers[i], i, attr, value, key)
        else:
            raise SceneError(key, _UNKNOWN_OVERRIDE)
    new = replace(
        scene, layers=tuple(layers), environment=env, heater=heater, control=control,
        uncertainty=None,
    )  # fmt: skip
    return _scene_from_dict(scene_to_dict(new))


def _nominal_value(scene: Scene, key: str) -> float | None:
    """The value an :func:`override` key replaces (None: ``shrink_shift``, or no power_max)."""
    if key in ("h_top", "h_bottom", "ambient"):
        return float(getattr(scene.environment, key))
    if key == "power":
        return scene.heater.power
    if key == "power_max":
        return scene.control.power_max if scene.control is not None else None
    if not key.startswith(("layers.", "layers[")):  # the forms override() accepts
        raise SceneError(key, _UNKNOWN_OVERRIDE)
    i, attr = _layer_override_key(key, len(scene.layers))
    layer = scene.layers[i]
    if attr in _LAYER_OVERRIDES:
        return float(getattr(layer, attr))
    if attr in ("shrink_shift", "shrink_scale") and layer.shrink_strain is not None:
        return None if attr == "shrink_shift" else 1.0  # a shift [K] has no nominal to scale
    raise SceneError(key, f"cannot override {attr!r} of layer {i} ({layer.name})")


def _layer_override_key(key: str, n_layers: int) -> tuple[int, str]:
    """Layer index and attribute of an override key ``layers.N.KEY`` (the key-path syntax)."""
    try:
        parts = parse_key_path(key)
    except ValueError as exc:
        raise SceneError(key, str(exc)) from None
    if (
        len(parts) != 3
        or parts[0] != "layers"
        or not isinstance(parts[1], int)
        or not 0 <= parts[1] < n_layers
        or not isinstance(parts[2], str)
    ):
        raise SceneError(key, f"expected layers.N.KEY with N in 0..{n_layers - 1}")
    return parts[1], parts[2]


def _override_layer(layer: Layer, index: int, attr: str, value: float, key: str) -> Layer:
    """``layer`` with one override applied (see :func:`override`)."""
    if attr in _LAYER_OVERRIDES:
        changed: dict[str, Any] = {attr: value}
        return replace(layer, **changed)
    curve = layer.shrink_strain
    if attr == "shrink_shift" and curve is not None:
        return replace(
            layer,
            shrink_strain=ShrinkCurve(tuple(t + value for t in curve.temperature), curve.strain),
        )
    if attr == "shrink_scale" and curve is not None:
        return replace(
            layer,
            shrink_strain=ShrinkCurve(curve.temperature, tuple(e * value for e in curve.strain)),
        )
    raise SceneError(key, f"cannot override {attr!r} of layer {index} ({layer.name})")


def _schedule_to_dict(schedule: Schedule) -> dict[str, Any]:
    kind = schedule.kind
    if kind == "constant":
        return {"kind": "constant"}
    if kind == "pulsed":
        return {"kind": "pulsed", "period": schedule.period, "on_time": schedule.on_time}
    if kind == "duty":
        out: dict[str, Any] = {
            "kind": "duty",
            "period": schedule.period,
            "duty": list(schedule.duty),
        }
        if schedule.repeat:
            out["repeat"] = True
        return out
    if kind == "piecewise":
        return {"kind": "piecewise", "times": list(schedule.times), "levels": list(schedule.levels)}
    raise ValueError(f"unknown schedule kind {kind!r}")


def scene_to_dict(scene: Scene, *, defaults: bool = False) -> dict[str, Any]:
    """The TOML-structured dict of a scene: ``load_scene(scene_to_dict(s)) == s``.

    Parameters
    ----------
    scene : Scene
    defaults : bool
        Also write keys that hold their default value (``thermal_expansion = 0``); by default
        they are left out, as in the bundled files.

    Returns
    -------
    dict
        Plain ``dict`` / ``list`` / ``float`` / ``int`` / ``str`` / ``bool`` values only.
    """
    layers: list[dict[str, Any]] = []
    for layer in scene.layers:
        entry: dict[str, Any] = {
            "name": layer.name,
            "thickness": layer.thickness,
            "conductivity": layer.conductivity,
            "diffusivity": layer.diffusivity,
            "modulus": layer.modulus,
        }
        if layer.shrink_strain is not None:
            entry["shrink_strain"] = {
                "temperature": list(layer.shrink_strain.temperature),
                "strain": list(layer.shrink_strain.strain),
            }
        if defaults or layer.thermal_expansion != 0.0:
            entry["thermal_expansion"] = layer.thermal_expansion
        if layer.contact_resistance != 0.0:
            entry["contact_resistance"] = layer.contact_resistance
        layers.append(entry)
    tol = scene.simulation.tolerance
    out: dict[str, Any] = {
        "name": scene.name,
        "layers": layers,
        "heater": {
            "interface": int(scene.heater.interface),
            "power": scene.heater.power,
            "area": scene.heater.area,
            "schedule": _schedule_to_dict(scene.heater.schedule),
        },
        "environment": environment_to_dict(scene.environment),
        "simulation": {
            "duration": scene.simulation.duration,
            "dt": scene.simulation.dt,
            "tolerance": {"temperature": tol.temperature, "radius": tol.radius},
        },
    }
    if scene.control is not None:
        control: dict[str, Any] = {}
        c = scene.control
        if c.band_mm is not None:
            control["band_mm"] = list(c.band_mm)
        for key in ("period", "power_max", "temperature_limit", "pwm_period", "strip_length"):
            value = getattr(c, key)
            if value is not None:
                control[key] = value
        out["control"] = control
    geometry_to_dict(scene.geometry, out)
    if scene.initial is not None:
        out["initial"] = scene.initial.to_dict()
    if scene.sensor is not None:
        out["sensor"] = sensor_to_dict(scene.sensor)
    if scene.uncertainty is not None:
        out["uncertainty"] = {r.key: r.as_toml() for r in scene.uncertainty.ranges}
    return out
