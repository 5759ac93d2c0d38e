"""Scene physics beyond the seed paper: face ambients, fixed-temperature faces, initial state.

Parsed here (and used by :func:`plant.scene.load_scene`):

- ``[environment]``: ``ambient`` [°C] (the shorthand for both faces), ``ambient_bottom`` /
  ``ambient_top`` [°C] (one face's own ambient), ``h_bottom`` / ``h_top`` [W/(m² K)], each a
  number ≥ 0 or ``"inf"`` (the face is held at its ambient: a Dirichlet face);
- ``[initial]``: the temperature at t = 0 — ``temperature = 40.0`` (uniform [°C]),
  ``layers = [...]`` (one value per layer [°C]), ``z = [...]`` with ``temperature = [...]`` (a
  piecewise-linear profile, heights [m] from the bottom face, held constant beyond its ends), or
  ``orbit = true`` (the start of the heater schedule's periodic orbit).  Absent: the steady
  state with the heater off.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

from .scene_values import SceneError, read_number, read_numbers, read_table

__all__ = [
    "Environment",
    "InitialState",
    "environment_to_dict",
    "parse_environment",
    "parse_initial",
    "read_face_h",
]

InitialKind = Literal["uniform", "layers", "profile", "orbit"]

_ENV_KEYS = {"ambient", "ambient_bottom", "ambient_top", "h_bottom", "h_top"}


@dataclass(frozen=True)
class Environment:
    """Ambient temperatures [°C] and convection coefficients of the two faces [W/(m² K)].

    Attributes
    ----------
    ambient : float
        The reference temperature [°C]: the ambient of both faces unless one has its own, the
        stress-free temperature of the thermal-expansion strain and the ``[control]`` defaults'
        ambient.  With both face ambients given and no ``ambient`` it is their mean.
    h_bottom, h_top : float
        Convection coefficients [W/(m² K)]; 0 = insulated, ``math.inf`` = the face is held at
        its ambient (Dirichlet).
    ambient_bottom, ambient_top : float or None
        A face's own ambient [°C] (None: ``ambient``).
    """

    ambient: float
    h_bottom: float
    h_top: float
    ambient_bottom: float | None = None
    ambient_top: float | None = None

    @property
    def face_ambients(self) -> tuple[float, float]:
        """(bottom, top) ambient temperatures [°C]."""
        bottom = self.ambient if self.ambient_bottom is None else self.ambient_bottom
        top = self.ambient if self.ambient_top is None else self.ambient_top
        return bottom, top

    @property
    def uniform_ambient(self) -> bool:
        """True when both faces see ``ambient`` (the seed paper's case)."""
        bottom, top = self.face_ambients
        return bottom == self.ambient and top == self.ambient


def read_face_h(value: Any, key: str) -> float:
    """A face coefficient [W/(m² K)]: a number ≥ 0, or ``"inf"`` / ``inf`` (Dirichlet face).

    Parameters
    ----------
    value : Any
        The TOML value.
    key : str
        Its path in the scene (``"environment.h_top"``), for the error.

    Returns
    -------
    float
        The coefficient [W/(m² K)]; ``math.inf`` for a Dirichlet face.

    Raises
    ------
    SceneError
        Naming ``key``: not a number ≥ 0 nor ``"inf"``.
    """
    if isinstance(value, str):
        if value.strip().lower() in ("inf", "+inf", "infinity"):
            return math.inf
        raise SceneError(key, f'expected a number >= 0 or "inf", got {value!r}')
    if isinstance(value, float) and value == math.inf:
        return math.inf
    return read_number(value, key, nonnegative=True)


def parse_environment(value: Any) -> Environment:
    """The ``[environment]`` table (module docstring), validated.

    Parameters
    ----------
    value : Any
        The table: ``ambient`` [°C] and/or ``ambient_bottom``, ``ambient_top`` [°C], ``h_bottom``,
        ``h_top`` [W/(m² K)].

    Returns
    -------
    Environment
        With ``ambient`` the mean of the face ambients [°C] when only those are given.

    Raises
    ------
    SceneError
        Naming the key: ``ambient`` together with both face ambients (a conflict), a face
        without any ambient, a bad coefficient, or both faces insulated.
    """
    tab = read_table(value, "environment", _ENV_KEYS, {"h_bottom", "h_top"})
    faces = {k: read_number(tab[k], f"environment.{k}") for k in ("ambient_bottom", "ambient_top")
             if k in tab}  # fmt: skip
    if "ambient" in tab and len(faces) == 2:
        raise SceneError(
            "environment.ambient",
            "conflicts with ambient_bottom and ambient_top (both given): ambient is the "
            "shorthand for a face without its own; drop it or one of the face ambients",
        )
    if "ambient" in tab:
        ambient = read_number(tab["ambient"], "environment.ambient")
    elif len(faces) == 2:
        ambient = 0.5 * (faces["ambient_bottom"] + faces["ambient_top"])
    else:
        missing = "ambient_top" if "ambient_bottom" in faces else "ambient_bottom"
        raise SceneError(
            "environment.ambient" if not faces else f"environment.{missing}",
            "missing required key (give ambient, or ambient_bottom and ambient_top)",
        )
    env = Environment(
        ambient=ambient,
        h_bottom=read_face_h(tab["h_bottom"], "environment.h_bottom"),
        h_top=read_face_h(tab["h_top"], "environment.h_top"),
        ambient_bottom=faces.get("ambient_bottom"),
        ambient_top=faces.get("ambient_top"),
    )
    if env.h_bottom == 0.0 and env.h_top == 0.0:
        raise SceneError(
            "environment",
            "h_bottom = h_top = 0: both faces insulated, so no heat leaves the strip; the "
            "thermal plant is singular (an integrator, no steady state). Give one face h > 0.",
        )
    return env


def environment_to_dict(env: Environment) -> dict[str, Any]:
    """The ``[environment]`` table of ``env`` (only the keys a scene file would give).

    Parameters
    ----------
    env : Environment
        The environment.

    Returns
    -------
    dict
        ``ambient`` [°C] unless both faces have their own, the face ambients given [°C], and
        ``h_bottom``, ``h_top`` [W/(m² K)] (``"inf"`` for a Dirichlet face);
        :func:`parse_environment` reads it back.
    """
    out: dict[str, Any] = {}
    if env.ambient_bottom is None or env.ambient_top is None:
        out["ambient"] = env.ambient
    for key in ("ambient_bottom", "ambient_top"):
        if getattr(env, key) is not None:
            out[key] = getattr(env, key)
    for key in ("h_bottom", "h_top"):
        h = float(getattr(env, key))
        out[key] = "inf" if math.isinf(h) else h
    return out


@dataclass(frozen=True)
class InitialState:
    """The ``[initial]`` table: the temperature at t = 0.

    Attributes
    ----------
    kind : {"uniform", "layers", "profile", "orbit"}
        ``uniform``: ``temperature[0]`` everywhere; ``layers``: ``temperature[i]`` in layer i;
        ``profile``: linear between (``z[j]``, ``temperature[j]``), constant beyond the ends;
        ``orbit``: the start of the heater schedule's periodic orbit.
    temperature : tuple of float
        [°C].
    z : tuple of float
        Profile heights [m] from the bottom face (``profile`` only).
    """

    kind: InitialKind
    temperature: tuple[float, ...] = ()
    z: tuple[float, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """The ``[initial]`` table of this state.

        Returns
        -------
        dict
            ``{"orbit": True}``, ``{"temperature": T}``, ``{"layers": [...]}`` or ``{"z": [...],
            "temperature": [...]}`` (temperatures [°C], heights [m]).
        """
        if self.kind == "orbit":
            return {"orbit": True}
        if self.kind == "uniform":
            return {"temperature": self.temperature[0]}
        if self.kind == "layers":
            return {"layers": list(self.temperature)}
        return {"z": list(self.z), "temperature": list(self.temperature)}


def parse_initial(
    value: Any, n_layers: int, total_thickness: float, periodic: bool
) -> InitialState:
    """The ``[initial]`` table (module docstring), validated.

    Parameters
    ----------
    value : Any
        The table.
    n_layers : int
        Layers of the stack (``layers`` needs one value each).
    total_thickness : float
        Stack thickness [m] (profile heights must lie in [0, it]).
    periodic : bool
        Whether the heater schedule repeats (``orbit = true`` needs it).

    Returns
    -------
    InitialState
        The form given (``uniform``, ``layers``, ``profile`` or ``orbit``), temperatures [°C]
        and profile heights [m].

    Raises
    ------
    SceneError
        Naming the key: none or more than one form given, a wrong length, heights outside the
        stack or not increasing, ``orbit`` on a schedule that does not repeat.
    """
    tab = read_table(value, "initial", {"temperature", "layers", "z", "orbit"}, set())
    forms = [k for k in ("temperature", "layers", "z", "orbit") if k in tab]
    if forms == ["temperature", "z"]:
        return _profile(tab, total_thickness)
    if len(forms) != 1 or forms == ["z"]:
        raise SceneError(
            "initial",
            "give exactly one of temperature = T, layers = [...], z = [...] with "
            f"temperature = [...], orbit = true (got {sorted(tab)})",
        )
    if "orbit" in tab:
        if tab["orbit"] is not True:
            raise SceneError("initial.orbit", f"expected true, got {tab['orbit']!r}")
        if not periodic:
            raise SceneError(
                "initial.orbit",
                "the heater schedule does not repeat (pulsed, constant or duty with "
                "repeat = true have a periodic orbit)",
            )
        return InitialState("orbit")
    if "layers" in tab:
        temps = read_numbers(tab["layers"], "initial.layers")
        if len(temps) != n_layers:
            raise SceneError(
                "initial.layers", f"needs one temperature per layer ({n_layers}), got {len(temps)}"
            )
        return InitialState("layers", temps)
    return InitialState("uniform", (read_number(tab["temperature"], "initial.temperature"),))


def _profile(tab: Mapping[str, Any], total: float) -> InitialState:
    z = read_numbers(tab["z"], "initial.z")
    temps = read_numbers(tab["temperature"], "initial.temperature")
    if len(z) != len(temps):
        raise SceneError(
            "initial", f"z and temperature have unequal lengths ({len(z)} vs {len(temps)})"
        )
    for i, zi in enumerate(z):
        if not -1e-12 * total <= zi <= total * (1 + 1e-12):
            raise SceneError(f"initial.z[{i}]", f"{zi!r} m lies outside the stack [0, {total!r}]")
        if i and not zi > z[i - 1]:
            raise SceneError(
                "initial.z", f"must be strictly increasing, got {z[i - 1]!r} then {zi!r}"
            )
    return InitialState("profile", temps, z)
