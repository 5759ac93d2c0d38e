"""Simulation results shared by the modal model and the reference solver."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .curvature import radius_mm as _radius_mm

__all__ = ["Result"]


@dataclass
class Result:
    """Time series of one simulation.

    Attributes
    ----------
    t : ndarray
        Output times [s].
    T_heater : ndarray
        Temperature at the heater plane [°C].
    T_max : ndarray
        Maximum temperature over the thickness [°C].
    curvature : ndarray
        Curvature [1/m], positive when the strip curls toward its top face.
    info : dict
        What produced the result: model kind, number of modes, quadrature points, static
        correction, error estimates, wall time [s].
    """

    t: NDArray[np.float64]
    T_heater: NDArray[np.float64]
    T_max: NDArray[np.float64]
    curvature: NDArray[np.float64]
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def radius_mm(self) -> NDArray[np.float64]:
        """Radius of curvature magnitude [mm]; ``inf`` where the curvature is 0."""
        return _radius_mm(self.curvature)
