"""The row layout of a :class:`plant.Plant`'s temperature outputs, owned in one place.

A plant evaluates its modal series at one vector of heights, ``Plant.z_outputs``, in three named
groups, always in this order:

``heater``
    Row 0: the heater plane (the measured temperature ``T_heater``).
``profile``
    The heater plane followed by the profile points at which ``T_max`` is searched; ``T_max`` is
    the maximum over these rows.
``nodes``
    The curvature quadrature nodes, the input of the static curvature map.

Code outside this module never slices output rows by index; it asks the layout for a group
(:meth:`OutputLayout.split`) or for the rows evaluated at every output sample
(:attr:`OutputLayout.dense`: the heater plane, then the nodes).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["OutputGroups", "OutputLayout"]


class OutputGroups(NamedTuple):
    """Output temperatures split into the layout's groups (last axis = output rows).

    Attributes
    ----------
    heater : ndarray, shape (...)
        Heater-plane temperature.
    profile : ndarray, shape (..., 1 + n_profile)
        The heater plane and the profile points (``T_max`` is their maximum).
    nodes : ndarray, shape (..., n_nodes)
        Temperatures at the curvature quadrature nodes.
    """

    heater: NDArray[np.float64]
    profile: NDArray[np.float64]
    nodes: NDArray[np.float64]


@dataclass(frozen=True)
class OutputLayout:
    """Sizes of the output groups; every row index of a plant's outputs comes from here.

    Parameters
    ----------
    n_profile : int
        Profile points searched for ``T_max`` (besides the heater plane).
    n_nodes : int
        Curvature quadrature nodes.
    """

    n_profile: int
    n_nodes: int

    #: Row of the heater plane.
    heater: int = 0

    def __post_init__(self) -> None:
        if self.n_profile < 0 or self.n_nodes < 0:
            raise ValueError(
                f"OutputLayout needs n_profile, n_nodes >= 0, got {self.n_profile}, {self.n_nodes}"
            )

    @property
    def size(self) -> int:
        """Total number of output rows."""
        return 1 + self.n_profile + self.n_nodes

    @property
    def profile(self) -> slice:
        """Rows searched for ``T_max``: the heater plane, then the profile points."""
        return slice(0, 1 + self.n_profile)

    @property
    def nodes(self) -> slice:
        """Rows of the curvature quadrature nodes."""
        return slice(1 + self.n_profile, self.size)

    @property
    def dense(self) -> NDArray[np.intp]:
        """Rows evaluated at every sample: the heater plane, then the nodes."""
        rows: NDArray[np.intp] = np.r_[self.heater, np.arange(1 + self.n_profile, self.size)]
        return rows

    def split(self, temps: ArrayLike) -> OutputGroups:
        """Split temperatures over all rows (last axis of length :attr:`size`) into groups.

        Parameters
        ----------
        temps : array_like
            Temperatures [°C] (or rises [K]), last axis of length :attr:`size`.

        Returns
        -------
        OutputGroups
            ``heater`` (...), ``profile`` (..., m) and ``nodes`` (..., q), in the unit of ``temps``.

        Raises
        ------
        ValueError
            If the last axis is not :attr:`size` long.
        """
        arr = np.asarray(temps, dtype=float)
        if arr.shape[-1] != self.size:
            raise ValueError(f"expected {self.size} output rows on the last axis, got {arr.shape}")
        return OutputGroups(arr[..., self.heater], arr[..., self.profile], arr[..., self.nodes])

    def split_dense(self, temps: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Split temperatures over the :attr:`dense` rows (last axis) into (heater, nodes).

        Parameters
        ----------
        temps : array_like
            Temperatures [°C] (or rises [K]), last axis of length 1 + :attr:`n_nodes`.

        Returns
        -------
        heater : ndarray
            Shape (...), in the unit of ``temps``.
        nodes : ndarray
            Shape (..., q).

        Raises
        ------
        ValueError
            If the last axis is not 1 + :attr:`n_nodes` long.
        """
        arr = np.asarray(temps, dtype=float)
        if arr.shape[-1] != 1 + self.n_nodes:
            raise ValueError(
                f"expected {1 + self.n_nodes} dense rows on the last axis, got {arr.shape}"
            )
        return arr[..., 0], arr[..., 1:]
