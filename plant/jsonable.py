"""JSON-ready values: the one place that turns numpy values and non-finite numbers into JSON.

JSON has no ``inf`` or ``nan``; every JSON report of the package (the command line's, the
controllers' ``as_dict``/``to_dict``) writes them as ``null`` through :func:`jsonable`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["finite_or_none", "jsonable"]


def finite_or_none(value: float | None) -> float | None:
    """``float(value)``, or ``None`` for ``None``, ``inf`` and ``nan``.

    Parameters
    ----------
    value : float or None
        Any number (its unit is kept).

    Returns
    -------
    float or None
        The finite value as a Python float, else ``None`` (JSON ``null``).
    """
    if value is None:
        return None
    v = float(value)
    return v if math.isfinite(v) else None


def jsonable(obj: Any) -> Any:
    """A copy of ``obj`` that :func:`json.dumps` accepts with ``allow_nan=False``.

    Mappings become dicts with string keys, sequences and arrays lists, numpy scalars Python
    scalars, and non-finite floats ``None``.

    Parameters
    ----------
    obj : Any
        Dicts, lists, tuples, numpy arrays and scalars, and JSON scalars, nested.

    Returns
    -------
    Any
        The converted copy (values keep their units).
    """
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return jsonable(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj
