"""Typed readers of scene values, each raising :class:`SceneError` that names the key path.

:func:`plant.scene.load_scene` and :func:`plant.scene.override` validate every value through
these; the key names in the messages are the ones documented in docs/scenes.md.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["SceneError", "read_number", "read_numbers", "read_string", "read_table"]


class SceneError(ValueError):
    """A scene value is missing, unknown, of the wrong type or out of range.

    Parameters
    ----------
    key : str
        The offending entry as the messages of docs/scenes.md name it, e.g.
        ``"layers[1].thickness"``.
    message : str
        What is wrong with it.
    """

    def __init__(self, key: str, message: str) -> None:
        self.key = key
        super().__init__(f"{key}: {message}" if key else message)


def read_table(value: Any, key: str, allowed: set[str], required: set[str]) -> Mapping[str, Any]:
    """``value`` as a table whose keys are all in ``allowed`` and include ``required``.

    Parameters
    ----------
    value : Any
        The TOML value.
    key : str
        Its path (empty at the top level), for the errors.
    allowed, required : set of str
        The keys it may have, and those it must have.

    Returns
    -------
    mapping
        ``value`` itself.

    Raises
    ------
    SceneError
        Naming ``key`` (``"scene"`` at the top level): not a table, an unknown key (with the
        allowed ones) or a missing required key.
    """
    if not isinstance(value, Mapping):
        raise SceneError(key or "scene", f"expected a table, got {type(value).__name__} {value!r}")
    for k in value:
        if k not in allowed:
            where = f"{key}.{k}" if key else str(k)
            raise SceneError(
                where, f"unknown key (value {value[k]!r}; allowed: {', '.join(sorted(allowed))})"
            )
    for k in sorted(required):
        if k not in value:
            raise SceneError(f"{key}.{k}" if key else k, "missing required key")
    return value


def read_number(
    value: Any,
    key: str,
    *,
    positive: bool = False,
    nonnegative: bool = False,
    integer: bool = False,
) -> float:
    """``value`` as a finite float, optionally > 0, >= 0 or an integer.

    Parameters
    ----------
    value : Any
        The TOML value (in the unit the key's documentation gives).
    key : str
        Its path, for the errors.
    positive, nonnegative, integer : bool
        Require > 0, ≥ 0, or an integer.

    Returns
    -------
    float
        The value, in the key's unit.

    Raises
    ------
    SceneError
        Naming ``key`` and the value: not a number (booleans are not numbers), not an integer,
        not finite, or out of range.
    """
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise SceneError(key, f"expected a number, got {type(value).__name__} {value!r}")
    if integer and not isinstance(value, int):
        raise SceneError(key, f"expected an integer, got {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise SceneError(key, f"must be finite, got {value!r}")
    if positive and not x > 0:
        raise SceneError(key, f"must be > 0, got {value!r}")
    if nonnegative and x < 0:
        raise SceneError(key, f"must be >= 0, got {value!r}")
    return x


def read_numbers(value: Any, key: str, *, min_len: int = 1) -> tuple[float, ...]:
    """``value`` as a tuple of at least ``min_len`` finite floats (entries named ``key[i]``).

    Parameters
    ----------
    value : Any
        The TOML list (in the unit the key's documentation gives).
    key : str
        Its path, for the errors.
    min_len : int
        Fewest entries.

    Returns
    -------
    tuple of float
        The entries, in the key's unit.

    Raises
    ------
    SceneError
        Naming ``key`` (not a list, too short) or ``key[i]`` (an entry not a finite number).
    """
    if isinstance(value, str | bytes) or not isinstance(value, Sequence | np.ndarray):
        raise SceneError(key, f"expected a list of numbers, got {type(value).__name__} {value!r}")
    out = tuple(read_number(v, f"{key}[{i}]") for i, v in enumerate(value))
    if len(out) < min_len:
        raise SceneError(key, f"needs at least {min_len} value(s), got {len(out)}")
    return out


def read_string(value: Any, key: str) -> str:
    """``value`` as a non-empty string (:class:`SceneError` naming ``key`` otherwise).

    Parameters
    ----------
    value : Any
        The TOML value.
    key : str
        Its path, for the error.

    Returns
    -------
    str
        ``value`` itself.
    """
    if not isinstance(value, str) or not value:
        raise SceneError(key, f"expected a non-empty string, got {value!r}")
    return value
