"""The heater input of one simulation: its segments, computed once per call and passed on.

:func:`plant.simulate` needs the heater's piecewise-constant input twice, for the fidelity choice
(up to the last output time) and for the chosen plant's run (up to the later of the last output
time and the scene's duration).  :func:`simulation_segments` computes it once over the longer
horizon and :meth:`HeaterSegments.until` gives the shorter one: the segments of a schedule over a
horizon are exactly the leading segments over any longer horizon (those starting before it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .scene import Scene, Schedule, schedule_segments

__all__ = ["HeaterSegments", "output_horizon", "simulation_segments"]


@dataclass(frozen=True)
class HeaterSegments:
    """Piecewise-constant heater input: u = ``levels[k]`` from ``starts[k]`` [s].

    Attributes
    ----------
    starts : ndarray, shape (S,)
        Segment starts [s], ``starts[0] == 0``, strictly increasing, all before ``horizon``.
    levels : ndarray, shape (S,)
        u on each segment (fraction of the heater power) [-].
    horizon : float
        The horizon [s] they were computed for (``schedule_segments(schedule, horizon)``).
    """

    starts: NDArray[np.float64]
    levels: NDArray[np.float64]
    horizon: float

    @classmethod
    def of(cls, schedule: Schedule, horizon: float) -> HeaterSegments:
        """The segments of ``schedule`` over [0, ``horizon``] [s]."""
        return cls(*schedule_segments(schedule, horizon), horizon)

    def until(self, horizon: float) -> HeaterSegments:
        """The segments that start before ``horizon`` [s] (at least the first).

        Equal to ``schedule_segments(schedule, horizon)`` for any positive horizon up to
        :attr:`horizon`.

        Raises
        ------
        ValueError
            If ``horizon`` exceeds the one these segments were computed for.
        """
        if horizon > self.horizon:
            raise ValueError(
                f"segments cover {self.horizon!r} s, not the requested horizon {horizon!r} s"
            )
        keep = max(1, int(np.searchsorted(self.starts, horizon, side="left")))
        return HeaterSegments(self.starts[:keep], self.levels[:keep], horizon)


def output_horizon(t: NDArray[np.float64]) -> float:
    """Horizon [s] of the fidelity choice: the last output time (a tiny positive one at t = 0)."""
    return max(float(t.max()), 1e-300)


def simulation_segments(
    scene: Scene, t: NDArray[np.float64], schedule: Schedule | None = None
) -> HeaterSegments:
    """Segments of ``schedule`` (default the scene's) over a plant's run at output times ``t``.

    Parameters
    ----------
    scene : Scene
        Supplies the default schedule and the duration.
    t : ndarray
        Output times [s].
    schedule : Schedule, optional
        Another schedule to run.

    Returns
    -------
    HeaterSegments
        Over [0, max(last output time, ``scene.simulation.duration``)].
    """
    sched = scene.heater.schedule if schedule is None else schedule
    horizon = max(float(t.max()) if t.size else 0.0, scene.simulation.duration)
    return HeaterSegments.of(sched, horizon)
