"""The heater input of one simulation: its segments, computed once per call and passed on.

:func:`plant.simulate` needs the heater's piecewise-constant input twice, for the fidelity choice
(up to the last output time) and for the chosen plant's run (up to the later of the last output
time and the scene's duration).  :func:`simulation_segments` computes it once over the longer
horizon and :meth:`HeaterSegments.until` gives the shorter one: the segments of a schedule over a
horizon are exactly the leading segments over any longer horizon (those starting before it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .scene import Scene, Schedule

__all__ = ["HeaterSegments", "output_horizon", "schedule_segments", "simulation_segments"]


def schedule_segments(
    schedule: Schedule, duration: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Piecewise-constant form of a schedule on [0, duration].

    Parameters
    ----------
    schedule : Schedule
        The heater schedule.
    duration : float
        Horizon [s].

    Returns
    -------
    starts : ndarray
        Segment start times [s], strictly increasing, ``starts[0] == 0`` and all ``< duration``.
    levels : ndarray
        u on each segment [-]; u(t) = ``levels[k]`` for ``starts[k] <= t < starts[k+1]`` and the
        last level holds to the end.  Adjacent equal levels are merged.
    """
    if not (duration > 0 and math.isfinite(duration)):
        raise ValueError(f"duration must be a positive finite number of seconds, got {duration!r}")
    times: list[float] = []
    values: list[float] = []
    if schedule.kind == "constant":
        times, values = [0.0], [1.0]
    elif schedule.kind == "pulsed":
        period, on_time = float(schedule.period or 0.0), float(schedule.on_time or 0.0)
        n_periods = math.ceil(duration / period)
        for k in range(n_periods):
            times += [k * period, k * period + on_time]
            values += [1.0, 0.0]
    elif schedule.kind == "duty":
        period = float(schedule.period or 0.0)
        n_list = len(schedule.duty)
        n_periods = math.ceil(duration / period) if schedule.repeat else n_list
        for k in range(n_periods):
            d = schedule.duty[k % n_list]
            times += [k * period, (k + d) * period]
            values += [1.0, 0.0]
        if not times:
            times, values = [0.0], [0.0]
    elif schedule.kind == "piecewise":
        times, values = list(schedule.times), list(schedule.levels)
        if times[0] > 0.0:
            times, values = [0.0, *times], [0.0, *values]
    else:  # pragma: no cover - validated at load time
        raise ValueError(f"unknown schedule kind {schedule.kind!r}")

    starts_out: list[float] = []
    levels_out: list[float] = []
    for t, v in zip(times, values, strict=True):
        if t >= duration:
            break
        if starts_out and t <= starts_out[-1]:
            # zero-length segment (e.g. duty 0 or 1): the later value wins at that instant
            levels_out[-1] = v
        else:
            starts_out.append(t)
            levels_out.append(v)
        if len(levels_out) >= 2 and levels_out[-1] == levels_out[-2]:
            starts_out.pop()
            levels_out.pop()
    return np.asarray(starts_out, dtype=float), np.asarray(levels_out, dtype=float)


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
        """The segments of ``schedule`` over [0, ``horizon``] [s].

        Parameters
        ----------
        schedule : Schedule
            The heater schedule.
        horizon : float
            End of the window [s].

        Returns
        -------
        HeaterSegments
            Starts [s] and levels u [-] of the piecewise-constant drive, and ``horizon`` [s].
        """
        return cls(*schedule_segments(schedule, horizon), horizon)

    def until(self, horizon: float) -> HeaterSegments:
        """The segments that start before ``horizon`` [s] (at least the first).

        Equal to ``schedule_segments(schedule, horizon)`` for any positive horizon up to
        :attr:`horizon`.

        Parameters
        ----------
        horizon : float
            End of the window [s] (≤ :attr:`horizon`).

        Returns
        -------
        HeaterSegments
            The leading segments, with ``horizon`` as their horizon [s].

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
    """Horizon [s] of the fidelity choice: the last output time (a tiny positive one at t = 0).

    Parameters
    ----------
    t : ndarray
        Output times [s], not empty.

    Returns
    -------
    float
        ``max(t)`` [s], at least 1e-300 s.
    """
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
