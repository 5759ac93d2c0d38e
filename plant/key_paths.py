"""Key paths into a scene dict: the one dotted syntax of ``override`` and of calibration.

A key path is dot-separated: ``"environment.h_top"``, ``"heater.schedule.on_time"``,
``"layers.1.diffusivity"``, ``"layers.1.shrink_strain.strain.2"``.  A segment of digits (with an
optional minus sign) indexes an array; any other segment applied to an array selects the one
table of the array whose ``name`` equals it (``"layers.LCE-CB.modulus"``).  The bracket form
``layers[1].diffusivity`` of earlier versions is rejected with a :class:`ValueError` that shows
the dotted spelling.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

__all__ = ["get_key_path", "parse_key_path", "set_key_path"]

_INDEX = re.compile(r"-?\d+")
_BRACKET = re.compile(r"\[\s*([^\[\]]*?)\s*\]")


def parse_key_path(path: str) -> tuple[str | int, ...]:
    """Split a dotted key path into keys (str) and array indices (int).

    Parameters
    ----------
    path : str
        E.g. ``"layers.1.shrink_strain.strain.2"``.

    Returns
    -------
    tuple of str or int
        ``("layers", 1, "shrink_strain", "strain", 2)``.

    Raises
    ------
    ValueError
        Naming the path: not a non-empty string, an empty segment (``"layers..thickness"``),
        surrounding blanks, an index with leading zeros (``"layers.01.thickness"``), or the
        bracket syntax (the message shows the dotted form).
    """
    if not isinstance(path, str) or not path:
        raise ValueError(f"key path must be a non-empty string, got {path!r}")
    if "[" in path or "]" in path:
        dotted = _BRACKET.sub(r".\1", path)
        raise ValueError(
            f"key path {path!r}: brackets are not key-path syntax; write {dotted!r} "
            "(dot-separated, array indices as numbers, as in layers.N.KEY)"
        )
    tokens: list[str | int] = []
    for part in path.split("."):
        if not part or part != part.strip():
            raise ValueError(
                f"key path {path!r}: bad segment {part!r} (expected e.g. layers.1.diffusivity)"
            )
        if _INDEX.fullmatch(part) and part.lstrip("-") != str(int(part.lstrip("-"))):
            # one spelling per key: layers.01.KEY and layers.1.KEY would be two keys of a table
            raise ValueError(
                f"key path {path!r}: index {part!r} has leading zeros; write {int(part)}"
            )
        tokens.append(int(part) if _INDEX.fullmatch(part) else part)
    return tuple(tokens)


def _step(node: Any, token: str | int, path: str) -> Any:
    """The child of ``node`` selected by one token (KeyError naming the path if none)."""
    if isinstance(token, int):
        if not isinstance(node, list):
            raise KeyError(f"key path {path!r}: index {token} applied to a non-array")
        if not -len(node) <= token < len(node):
            raise KeyError(f"key path {path!r}: index {token} out of range (length {len(node)})")
        return node[token]
    if isinstance(node, list):
        # a name under an array selects the table carrying that name
        hits = [item for item in node if isinstance(item, Mapping) and item.get("name") == token]
        if len(hits) != 1:
            raise KeyError(f"key path {path!r}: {len(hits)} tables named {token!r}")
        return hits[0]
    if not isinstance(node, Mapping) or token not in node:
        raise KeyError(f"key path {path!r}: no key {token!r}")
    return node[token]


def get_key_path(data: Mapping[str, Any], path: str) -> Any:
    """Value at a dotted key path such as ``"layers.1.diffusivity"`` in a scene dict.

    Parameters
    ----------
    data : mapping
        A scene dict (:func:`plant.scene_to_dict`).
    path : str
        See :func:`parse_key_path`.

    Returns
    -------
    Any
        The value stored there.

    Raises
    ------
    KeyError
        Naming the path and the missing key or index.
    ValueError
        If the path itself is malformed (:func:`parse_key_path`).
    """
    node: Any = data
    for token in parse_key_path(path):
        node = _step(node, token, path)
    return node


def set_key_path(data: dict[str, Any], path: str, value: Any) -> None:
    """Set the value at a dotted key path (the parent must exist; the last key may be new).

    Parameters
    ----------
    data : dict
        A scene dict, changed in place.
    path : str
        See :func:`parse_key_path`; it must not end in a name selector.
    value : Any
        The new value.

    Raises
    ------
    KeyError
        Naming the path: a missing parent, an index out of range, a parent that is not a table.
    ValueError
        If the path itself is malformed.
    """
    tokens = parse_key_path(path)
    node: Any = data
    for token in tokens[:-1]:
        node = _step(node, token, path)
    last = tokens[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or not -len(node) <= last < len(node):
            raise KeyError(f"key path {path!r}: cannot set index {last}")
        node[last] = value
    elif isinstance(node, list):
        raise KeyError(f"key path {path!r}: cannot end in a name selector")
    elif isinstance(node, dict):
        node[last] = value
    else:
        raise KeyError(f"key path {path!r}: parent is not a table")
