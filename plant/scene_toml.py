"""Scene → TOML: the writer beside :func:`plant.scene.scene_to_dict`.

:func:`dumps_toml` serialises a scene dict in the layout of the bundled files (top-level scalars,
one ``[table]`` per mapping, one ``[[array]]`` entry per layer, deeper values inline);
:func:`dump_scene_toml` validates a scene and writes it with a provenance comment.  The format and
its keys are described in docs/scenes.md.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .scene import Scene, load_scene, scene_to_dict

__all__ = ["dump_scene_toml", "dumps_toml"]


_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+$")


def _toml_key(key: str) -> str:
    """A bare TOML key when allowed, else a quoted one."""
    return key if _BARE_KEY.match(key) else json.dumps(key, ensure_ascii=False)


def _toml_value(value: Any, where: str) -> str:
    """One TOML value (inline tables and arrays for nested data); ``where`` names it in errors."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        x = float(value)
        if math.isnan(x):
            return "nan"
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return _toml_float(x)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, Mapping):
        inner = ", ".join(
            f"{_toml_key(str(k))} = {_toml_value(v, f'{where}.{k}')}" for k, v in value.items()
        )
        return "{ " + inner + " }" if inner else "{}"
    if isinstance(value, list | tuple | np.ndarray):
        return "[" + ", ".join(_toml_value(v, f"{where}[]") for v in value) + "]"
    raise TypeError(f"{where}: cannot write {type(value).__name__} {value!r} as TOML")


def _toml_float(x: float) -> str:
    """Shortest round-tripping TOML float: ``0.237``, ``25.0``, ``5e-5``, ``2.5e9``."""
    if x != 0.0 and (abs(x) >= 1e6 or abs(x) < 1e-3):
        text = np.format_float_scientific(x, unique=True, trim="-")
        mantissa, exponent = text.split("e")
        return f"{mantissa}e{int(exponent)}"
    return repr(x)


def _is_table_array(value: Any) -> bool:
    """A non-empty list of mappings (written as ``[[array]]`` entries)."""
    return (
        isinstance(value, list | tuple)
        and len(value) > 0
        and all(isinstance(v, Mapping) for v in value)
    )


def dumps_toml(data: Mapping[str, Any], header_comment: str = "") -> str:
    """Serialise a dict as TOML (tomllib reads it back to an equal dict).

    Top-level scalars and arrays first, then one ``[table]`` per top-level mapping and one
    ``[[array]]`` entry per mapping in a top-level list of mappings; anything nested deeper is
    written inline (``{ ... }``), as in the bundled scenes.

    Parameters
    ----------
    data : mapping
        Keys str; values bool, int, float, str, lists and mappings of those.  ``None`` is not
        representable in TOML and raises :class:`TypeError`.
    header_comment : str
        Written first, every line prefixed by ``#`` and a space.

    Returns
    -------
    str
        The TOML text, ending in a newline.
    """
    lines: list[str] = []
    for text in header_comment.splitlines():
        lines.append(f"# {text}".rstrip())
    plain = [
        (k, v) for k, v in data.items() if not isinstance(v, Mapping) and not _is_table_array(v)
    ]
    for k, v in plain:
        lines.append(f"{_toml_key(str(k))} = {_toml_value(v, str(k))}")
    for k, v in data.items():
        if isinstance(v, Mapping):
            lines += ["", f"[{_toml_key(str(k))}]"]
            lines += [
                f"{_toml_key(str(kk))} = {_toml_value(vv, f'{k}.{kk}')}" for kk, vv in v.items()
            ]
        elif _is_table_array(v):
            for i, item in enumerate(v):
                lines += ["", f"[[{_toml_key(str(k))}]]"]
                lines += [
                    f"{_toml_key(str(kk))} = {_toml_value(vv, f'{k}[{i}].{kk}')}"
                    for kk, vv in item.items()
                ]
    return "\n".join(lines) + "\n"


def dump_scene_toml(
    scene: Scene | Mapping[str, Any], path: str | Path, header_comment: str = ""
) -> Path:
    """Write a scene (or scene dict) as a TOML file, validating it first.

    Parameters
    ----------
    scene : Scene or dict
    path : str or Path
        Output file (parent folders are created).
    header_comment : str
        Comment block at the top (provenance of the numbers).

    Returns
    -------
    Path
        The file written.  Reading it with :func:`~plant.scene.load_scene` gives a scene equal to
        ``load_scene(scene)``.
    """
    data = scene_to_dict(scene) if isinstance(scene, Scene) else dict(scene)
    load_scene(data)  # validate before writing
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(dumps_toml(data, header_comment), encoding="utf-8")
    return out
