"""Curvature feedback: an outer cycle-to-cycle loop on the measured extremes of each cycle.

A loop that reads only the heater temperature cannot see a thermometer bias or a shift of the
shrink curve: it holds the *measured* temperatures that give the band on the nominal strip.  A
curvature sensor (:class:`~controllers.curvature_sensor.CurvatureSensor`, a camera) sees the
result.  :class:`CurvatureLoop` wraps an inner temperature loop (the PI gait or the cycle
regulator) and, once per cycle, compares the camera frames at each extreme of the cycle with the
nominal closed-loop orbit (the inner loop on the nominal strip, recorded at design time by an
ideal camera), and moves the inner loop's (hot, cold) temperature aims:

* *hot level*: the largest mean curvature over a sliding window of ``2 hot_halfwidth`` seconds
  (a whole number of PWM periods, so the hold's ripple and the camera noise average out) during
  the heating (:func:`hot_level`), against the same statistic of the nominal orbit; the window
  follows the extreme wherever it lies (the end of the boost on a strip that overshoots, the
  hold, the peak of the cycle regulator's heating);
* *cold window*: the frame(s) within half a frame interval of the heating onset (the cycle
  start), where the radius peaks: the turn is sharp (the radius falls by about 10 % in 0.1 s), so
  a wider window would measure the turn's shape rather than its top; its error is the mean of
  (measured − nominal) curvature frame by frame (:func:`window_offset`);
* each error [1/m] is turned into kelvin of heater temperature by a sensitivity *measured* at
  design time the way the loop moves that aim (the inner loop on the nominal strip with a
  thermometer reading 1 K high for the hot aim, with the trough target moved 1 K for the cold
  one), refined on the strip by secants through the direct updates (×0.5…2.5).

Each edge is corrected in one of two ways.  *Direct*: the aim moves by −g × the camera's error
(an integral law; the inner loop does not learn that edge itself — the PI gait's hold is exact
within a cycle, and its trough law is switched off after its start-up).  *Unseen offset*: the
camera's error less the thermometer's view of the same error (the hold readings against the
nominal orbit's, or the inner loop's trough error) is what the thermometer cannot see (bias,
shrink-curve shift, part of the ambient); its running mean, negated, is the aim shift, and the
inner loop keeps learning that edge from its readings, so the loops do not count one error
twice.  The PI inner loop uses the unseen offset for the cold edge during its start-up steps and
direct laws otherwise; the cycle regulator (which learns both edges itself) the unseen offsets
throughout.  With ``blend_tau`` > 0 (an option for the PI) the hold itself follows the camera
at low frequencies: the inner loop reads the thermometer plus b, b the low-pass over the hold's
frames of (camera-implied heater temperature − reading) — a complementary filter, so neither the
thermometer's low-frequency noise nor its bias sets the hold — and the hot aim's cycle law is
off.  With no cold turn measured yet the cold aim takes the hot one's shift (or −b) (a bias or a
shrink-curve shift is common to both).  The n-th update of an edge has gain max(``gain``, 1/n),
restarted at 1 after an error beyond ``restart_K``: deadbeat first, then a running mean that
averages the camera noise.  The inner loop applies an aim change at once and
steps its knobs by it (``retarget``).  Everything is designed on the nominal model.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from plant import Plant

from .actuators import HeaterSensor
from .closed_loop import simulate_closed_loop
from .curvature_gait import CurvatureGait, design_curvature_gait
from .curvature_sensor import CurvatureSensor
from .cycle import design_cycle_regulator
from .goal import GaitSpec
from .pi import design_pi_gait

__all__ = [
    "CurvatureLoop",
    "CurvatureLoopDesign",
    "RetargetableController",
    "design_curvature_loop",
    "hot_level",
    "window_offset",
]

Array = NDArray[np.float64]
_NEVER = 1 << 30  # a cycle no run reaches


class RetargetableController(Protocol):
    """An inner temperature loop whose aims an outer loop can move (PI gait, cycle regulator)."""

    name: str
    sample_time: float
    cycle_starts: list[float]

    def reset(self) -> None:
        """Forget all state (a new run)."""

    def step(self, t: float, measurement: float | None) -> float:
        """Duty [-] for the slot starting at ``t`` [s] from the heater reading [°C]."""

    @property
    def heating_time(self) -> float:
        """Heating length of the current cycle [s]."""

    @property
    def trough_error(self) -> tuple[float, float] | None:
        """The last cycle's (time [s], measured trough − nominal trough target [K])."""

    def retarget(self, hot: float, cold: float) -> None:
        """Move the hot and the cold aim by ``hot``, ``cold`` [K], at once."""


@dataclass(frozen=True)
class CurvatureLoopDesign:
    """The fixed part of a :class:`CurvatureLoop` (built by :func:`design_curvature_loop`).

    Attributes
    ----------
    period : float
        Gait period [s].
    phase, kappa : ndarray
        The nominal orbit's curvature [1/m] at phases [s] from its cycle start, increasing, in
        [0, period).
    hot_halfwidth : float
        Half-width of the hot window [s].
    hot_level, hot_reading : float
        The nominal orbit's hot level [1/m] (:func:`hot_level`) and its mean heater reading over
        the same window [°C].
    cold_window : (float, float)
        Phase interval [s] of the cold window, relative to the cycle start.
    kappa_per_K : (float, float)
        d(curvature)/d(heater T) near the hot and the cold extreme [1/m/K].
    gain : float
        Floor of the gains [-], in (0, 1]: the n-th update of an edge has gain max(gain, 1/n).
    direct_from : (int, int)
        First cycle from which the camera drives the hot and the cold aim directly; before it
        the edge is corrected by the unseen offset.
    skip_cycles : int
        Cycles at the start of a run not learned from (heating from ambient).
    max_shift_K : float
        Bound on each aim's total shift [K].
    wait : float
        How long after the cold window ends a cycle is evaluated [s] (latency headroom).
    linear_K : float
        Far from the orbit, where its curvature per kelvin does not hold (the first cycles from
        ambient), errors beyond this [K] are not learned from by the unseen-offset law and
        give steps of at most this by the direct law.
    blend_tau : float
        Time constant [s] of the hold's camera blend (0: off): during the hold the inner loop
        reads the thermometer plus b, b the low-pass over the frames of (camera-implied heater
        temperature − the reading), so below 1/``blend_tau`` the hold follows the camera.
    blend_from : float
        Phase [s] from which the frames of a hold update b (after the boost's transient).
    hot_target : float
        The inner loop's nominal hold reading [°C] (the camera-implied temperature is it plus
        the frame's curvature error over ``kappa_per_K[0]``).
    restart_K : (float, float)
        An error beyond this [K] restarts the hot or the cold edge's gain schedule at 1 (a change
        of the strip or the start-up, not noise to average; the hot level jitters more, by the
        thermometer noise at the end of the boost, than the cold turn, by the camera's).
    """

    period: float
    phase: Array
    kappa: Array
    hot_halfwidth: float
    hot_level: float
    hot_reading: float
    cold_window: tuple[float, float]
    kappa_per_K: tuple[float, float]
    gain: float = 0.3
    direct_from: tuple[int, int] = (1, 3)
    skip_cycles: int = 1
    max_shift_K: float = 10.0
    wait: float = 1.0
    blend_tau: float = 0.0
    blend_from: float = 6.0
    hot_target: float = math.nan
    linear_K: float = 3.0
    restart_K: tuple[float, float] = (2.0, 0.4)

    frame_rate: float = 10.0

    def nominal(self, phase: Array) -> Array:
        """Nominal curvature [1/m] at ``phase`` [s] (periodic linear interpolation)."""
        return np.asarray(np.interp(phase, self.phase, self.kappa, period=self.period))


def hot_level(
    samples: list[tuple[float, float | None]],
    t0: float,
    t1: float,
    halfwidth: float,
    min_samples: int = 3,
) -> tuple[float, float] | None:
    """Where and how high the samples peak: the largest mean over a sliding window.

    Parameters
    ----------
    samples : list of (float, float or None)
        (time [s], value or None for a lost sample), in time order.
    t0, t1 : float
        Centres are the sample times in [t0, t1] [s].
    halfwidth : float
        The window around a centre [s] (all samples within it, also outside [t0, t1]).
    min_samples : int
        Windows with fewer usable samples are not candidates.

    Returns
    -------
    (float, float) or None
        (centre [s], mean over its window) of the window with the largest mean; None without a
        candidate.  Over a window of a few PWM periods the ripple and the sensor noise average
        out, while the window still follows the extreme wherever in the heating it lies.
    """
    times = np.array([t for t, v in samples if v is not None and math.isfinite(v)])
    values = np.array([v for _, v in samples if v is not None and math.isfinite(v)])
    if times.size == 0:
        return None
    lo = np.searchsorted(times, times - halfwidth - 1e-9, side="left")
    hi = np.searchsorted(times, times + halfwidth + 1e-9, side="right")
    sums = np.concatenate([[0.0], np.cumsum(values)])
    counts = hi - lo
    means = (sums[hi] - sums[lo]) / np.maximum(counts, 1)
    ok = (times >= t0 - 1e-9) & (times <= t1 + 1e-9) & (counts >= min_samples)
    if not np.any(ok):
        return None
    j = int(np.flatnonzero(ok)[np.argmax(means[ok])])
    return float(times[j]), float(means[j])


def _window_mean(samples: list[tuple[float, float | None]], lo: float, hi: float) -> float | None:
    """Mean of the usable samples taken in [lo, hi] [s] (None without one)."""
    vals = [v for t, v in samples if lo - 1e-9 <= t <= hi + 1e-9 and v is not None]
    vals = [v for v in vals if math.isfinite(v)]
    return float(np.mean(vals)) if vals else None


def window_offset(
    samples: list[tuple[float, float | None]],
    window: tuple[float, float],
    nominal: Callable[[Array], Array],
    anchor: float,
    nominal_anchor: float,
    min_samples: int = 3,
) -> float | None:
    """Mean of (sample − nominal) over the samples taken in one window.

    Parameters
    ----------
    samples : list of (float, float or None)
        (time taken [s], value or None for a lost sample): camera frames as curvature [1/m], or
        heater readings [°C].
    window : (float, float)
        Interval [s] relative to ``anchor``.
    nominal : callable
        The nominal value at a nominal phase [s].
    anchor, nominal_anchor : float
        The instant the window is relative to in this run [s] and on the nominal orbit [s
        from its cycle start].
    min_samples : int
        Fewer usable samples give ``None``.

    Returns
    -------
    float or None
        In the samples' unit.
    """
    lo, hi = anchor + window[0], anchor + window[1]
    times, values = [], []
    for t, v in samples:
        if lo - 1e-9 <= t <= hi + 1e-9 and v is not None and math.isfinite(v):
            times.append(t - anchor + nominal_anchor)
            values.append(v)
    if len(values) < min_samples:
        return None
    return float(np.mean(np.asarray(values) - nominal(np.asarray(times))))


class _InnerLoop:
    """The slot and the cycle starts of a wrapper are its inner loop's (read and written)."""

    inner: Any

    @property
    def sample_time(self) -> float:
        """The inner loop's slot [s]."""
        return float(self.inner.sample_time)

    @sample_time.setter
    def sample_time(self, value: float) -> None:
        self.inner.sample_time = value

    @property
    def cycle_starts(self) -> list[float]:
        """The inner loop's cycle starts [s]."""
        return list(self.inner.cycle_starts)

    @cycle_starts.setter
    def cycle_starts(self, value: list[float]) -> None:
        self.inner.cycle_starts = value


@dataclass
class CurvatureLoop(_InnerLoop):
    """An inner temperature loop with an outer loop on the measured curvature extremes.

    The :class:`~controllers.Controller` protocol plus ``observe_curvature`` (the harness feeds
    it the curvature sensor's frames).  Build it with :func:`design_curvature_loop`.

    Attributes
    ----------
    inner : RetargetableController
        The temperature loop (its ``cycle_starts`` are this controller's).
    design : CurvatureLoopDesign
        Windows, nominal orbit, sensitivities and gains.
    name : str
        Label in reports.
    shifts : ndarray (2,)
        The (hot, cold) aim shifts given to the inner loop so far [K].
    history : list of dict
        Per evaluated cycle: ``t`` [s], ``cycle``, ``hot``, ``cold`` (the camera's errors [K of
        heater temperature], NaN if not measured), ``shift_hot``, ``shift_cold`` [K].
    """

    inner: Any
    design: CurvatureLoopDesign
    name: str = "curvature"
    shifts: Array = field(default_factory=lambda: np.zeros(2))
    history: list[dict[str, float]] = field(default_factory=list)
    _frames: list[tuple[float, float | None]] = field(default_factory=list, repr=False)
    _readings: list[tuple[float, float | None]] = field(default_factory=list, repr=False)
    _heat_end: list[float] = field(default_factory=list, repr=False)
    _next: int = 0
    _updates: list[int] = field(default_factory=lambda: [0, 0], repr=False)

    @property
    def period_s(self) -> float:
        """Gait period [s]."""
        return self.design.period

    @property
    def hot_correction(self) -> float:
        """What the loop adds to the inner hold's aim [K]: the hot shift less the blend."""
        return float(self.shifts[0]) - self.blend

    _last: list[tuple[float, float] | None] = field(default_factory=lambda: [None, None])
    _ratio: list[float] = field(default_factory=lambda: [1.0, 1.0], repr=False)
    blend: float = 0.0
    _last_reading: float | None = None

    def reset(self) -> None:
        """Start a new run: the inner loop from ambient, nothing learned, no frames."""
        self.inner.reset()
        self.shifts = np.zeros(2)
        self.history = []
        self._frames, self._readings, self._heat_end = [], [], []
        self._next = 0
        self._updates = [0, 0]
        self._last = [None, None]
        self._ratio = [1.0, 1.0]
        self.blend = 0.0
        self._last_reading = None

    def observe_curvature(self, t: float, radius_mm: float | None) -> None:
        """Keep one frame: taken at ``t`` [s], radius ``radius_mm`` [mm] (None: lost).

        An infinite radius is a flat strip (curvature 0), a real frame: the cold edge fails
        exactly that way, so it must reach the loop, not count as lost.
        """
        kappa = None
        if radius_mm is not None and math.isinf(radius_mm):
            kappa = 0.0
        elif radius_mm is not None and math.isfinite(radius_mm) and radius_mm > 0:
            kappa = 1e3 / float(radius_mm)
        self._frames.append((float(t), kappa))
        d = self.design
        starts = self.inner.cycle_starts
        if d.blend_tau > 0 and kappa is not None and starts and self._last_reading is not None:
            phase = t - starts[-1]
            if d.blend_from <= phase <= float(self.inner.heating_time):
                error = (kappa - float(d.nominal(np.array([phase]))[0])) / d.kappa_per_K[0]
                implied = d.hot_target + error
                rate = 1.0 / (d.blend_tau * d.frame_rate)
                self.blend += rate * (implied - self._last_reading - self.blend)

    def _errors(self, i: int) -> tuple[Array, Array]:
        """Cycle ``i``'s (hot, cold) errors [K]: the camera's, and the thermometer's view of them.

        NaN where not measured (too few frames or readings, no trough of the inner loop).
        """
        d = self.design
        starts = self.inner.cycle_starts
        camera = np.full(2, np.nan)
        thermo = np.full(2, np.nan)
        peak = hot_level(self._frames, starts[i], self._heat_end[i], d.hot_halfwidth)
        if peak is not None:
            camera[0] = (peak[1] - d.hot_level) / d.kappa_per_K[0]
            seen = _window_mean(
                self._readings, peak[0] - d.hot_halfwidth, peak[0] + d.hot_halfwidth
            )
            if seen is not None:
                thermo[0] = seen - d.hot_reading
        cold = window_offset(self._frames, d.cold_window, d.nominal, starts[i + 1], 0.0, 1)
        if cold is not None:
            camera[1] = cold / d.kappa_per_K[1]
        trough = self.inner.trough_error
        if trough is not None and abs(trough[0] - starts[i + 1]) < 1e-6:
            thermo[1] = trough[1]
        return camera, thermo

    def _update(self, i: int) -> None:
        """Move the aims from cycle ``i``'s errors (direct or unseen-offset law, per edge)."""
        d = self.design
        camera, thermo = self._errors(i)
        new = self.shifts.copy()
        for edge in (0, 1):
            if edge == 0 and d.blend_tau > 0:
                continue  # the hold follows the camera itself
            direct = i >= d.direct_from[edge]
            if not math.isfinite(camera[edge]) or not (direct or math.isfinite(thermo[edge])):
                continue
            far = abs(camera[edge]) > d.linear_K or abs(thermo[edge]) > d.linear_K
            if far and not direct:
                continue  # far from the orbit (start-up): the sensitivities do not hold
            # a large error is a change, not noise: start the running mean afresh (deadbeat)
            big = abs(camera[edge] if direct else thermo[edge] - camera[edge]) > d.restart_K[edge]
            self._updates[edge] = 1 if big else self._updates[edge] + 1
            g = max(d.gain, 1.0 / self._updates[edge])
            if direct:  # far from the orbit a step of at most linear_K
                error = float(np.clip(camera[edge], -d.linear_K, d.linear_K))
                new[edge] -= g * error / self._response(edge, error)
            else:  # running mean of the unseen offset camera − thermometer, negated
                new[edge] += g * (thermo[edge] - camera[edge] - new[edge])
        if self._updates[1] == 0 and (self._updates[0] > 0 or d.blend_tau > 0):
            # no cold turn measured yet: what the thermometer misses at the hot edge (a bias, a
            # shift of the shrink curve) is the best guess of what it misses at the cold one
            new[1] = -self.blend if d.blend_tau > 0 else new[0]
        new = np.clip(new, -d.max_shift_K, d.max_shift_K)
        delta = new - self.shifts
        self.shifts = new
        if np.any(delta != 0.0):
            self.inner.retarget(float(delta[0]), float(delta[1]))
        self.history.append(
            {
                "t": self.inner.cycle_starts[i + 1], "cycle": float(i),
                "hot": float(camera[0]), "cold": float(camera[1]),
                "shift_hot": float(new[0]), "shift_cold": float(new[1]),
            }
        )  # fmt: skip

    def _response(self, edge: int, error: float) -> float:
        """The strip's error change per kelvin of aim [-] (1 on the design), refined by secants.

        A secant through the last two direct updates of ``edge`` (when the aim moved by more
        than 0.3 K between them) refines it, kept within ×0.5…2.5 and averaged (weight 1/2), so
        a strip whose extreme follows the aim more strongly than the design's is not overshot.
        """
        last = self._last[edge]
        if last is not None and abs(self.shifts[edge] - last[0]) > 0.3:
            secant = (error - last[1]) / (self.shifts[edge] - last[0])
            ratio = float(np.clip(secant, 0.5, 2.5))
            self._ratio[edge] = 0.5 * (self._ratio[edge] + ratio)
        self._last[edge] = (float(self.shifts[edge]), error)
        return self._ratio[edge]

    def _learn(self, t: float) -> None:
        """Evaluate every cycle whose cold turn ended ``design.wait`` before ``t`` [s]."""
        d = self.design
        starts = self.inner.cycle_starts
        while self._next + 1 < len(starts):
            if t < starts[self._next + 1] + d.cold_window[1] + d.wait:
                break
            i = self._next
            self._next += 1
            if i >= d.skip_cycles:
                self._update(i)
        # samples older than the next cycle to evaluate are no longer needed
        if self._next < len(starts):
            keep_from = starts[self._next] - d.period
            self._frames = [f for f in self._frames if f[0] >= keep_from]
            self._readings = [r for r in self._readings if r[0] >= keep_from]

    def step(self, t: float, measurement: float | None) -> float:
        """Duty [-] for the slot starting at ``t`` [s]: the inner loop's, then the learning."""
        self._readings.append((float(t), measurement))
        self._last_reading = measurement
        reading = measurement
        starts = self.inner.cycle_starts
        if self.design.blend_tau > 0 and measurement is not None and starts:
            if t - starts[-1] < float(self.inner.heating_time) and t < starts[-1] + self.period_s:
                reading = measurement + self.blend  # the hold follows the camera below 1/tau
        duty = float(self.inner.step(t, reading))
        starts = self.inner.cycle_starts
        while len(self._heat_end) < len(starts):
            self._heat_end.append(math.nan)
        self._learn(t)
        # the heating end of the current cycle, after any retarget of this slot
        self._heat_end[-1] = starts[-1] + float(self.inner.heating_time)
        return duty


class _Recorder(_InnerLoop):
    """The inner loop with a do-nothing ``observe_curvature``: the harness records its frames."""

    def __init__(self, inner: Any, cold_shift: float = 0.0) -> None:
        self.inner = inner
        self.name = str(inner.name)
        self.cold_shift = cold_shift

    def reset(self) -> None:
        self.inner.reset()
        if self.cold_shift:
            self.inner.retarget(0.0, self.cold_shift)

    def step(self, t: float, measurement: float | None) -> float:
        return float(self.inner.step(t, measurement))

    def observe_curvature(self, t: float, radius_mm: float | None) -> None:
        """Frames are kept by the harness (``ClosedLoopResult.frames``)."""


def _nominal_profile(
    plant: Plant, inner: Any, spec: GaitSpec, rate: float, cycles: int
) -> dict[str, Any]:
    """The inner loop's nominal orbit: curvature, readings, duties and heating time of a cycle.

    The inner loop runs on the nominal strip (the design scene, the harness's 24-mode plant)
    watched by an ideal camera at ``rate`` [frames/s]; the last complete cycle is the orbit.
    """
    camera = CurvatureSensor(rate=rate)
    run = simulate_closed_loop(
        plant.scene, _Recorder(inner), cycles=cycles, spec=spec, curvature_sensor=camera
    )
    last = run.cycles[-1]
    assert run.frames is not None
    t, r = run.frames[:, 0], run.frames[:, 1]
    sel = (t >= last.start - 1e-9) & (t < last.start + last.period - 1e-9)
    slots = (run.t_measured >= last.start - 1e-9) & (run.t_measured < last.start + last.period)
    return {
        "phase": t[sel] - last.start,
        "kappa": 1e3 / r[sel],
        "reading_phase": run.t_measured[slots] - last.start,
        "reading": run.measured[slots],
        "duty": run.duty[slots],
        "heating_time": float(inner.heating_time),
    }


def design_curvature_loop(
    plant: Plant,
    inner: str = "pi",
    *,
    spec: GaitSpec | None = None,
    hot_halfwidth: float = 1.0,
    gain: float = 0.25,
    profile_rate: float | None = None,
    profile_cycles: int = 6,
    max_shift_K: float = 10.0,
    blend_tau: float = 0.0,
    outer_only: bool = False,
) -> CurvatureGait | CurvatureLoop:
    """Design the curvature controller, on the nominal model.

    By default (``inner="pi"``, ``outer_only`` False) this is the camera-run gait
    (:func:`controllers.curvature_gait.design_curvature_gait`: the registry's ``curvature``),
    whose schedule the camera corrects and which the thermometer's noise and bias do not reach;
    with ``outer_only`` (or ``inner="cycle"``) the once-per-cycle outer loop
    :class:`CurvatureLoop` around the inner temperature loop.

    Parameters
    ----------
    plant : Plant
        Nominal design plant (12 modes are plenty); its scene is the nominal strip on which the
        orbit is recorded.
    inner : str
        ``"pi"`` (:func:`design_pi_gait`) or ``"cycle"`` (:func:`design_cycle_regulator`).
    spec : GaitSpec, optional
        The control goal (default: the plant's scene, :meth:`GaitSpec.from_scene`).
    hot_halfwidth : float
        Half-width of the hot window [s] (a whole number of PWM periods, so the hold's ripple
        averages out).
    gain : float
        Floor of the gains of the outer laws, in (0, 1] (the n-th update of an edge has gain
        max(gain, 1/n)).
    profile_rate : float, optional
        Frame rate of the ideal camera that records the nominal orbit [frames/s] (default: the
        scene's curvature sensor's, so the nominal windows hold the same frames; 10 without
        one).
    profile_cycles : int
        Cycles of the nominal recording (the last one is the orbit).
    max_shift_K : float
        Bound on each aim's total shift [K].
    blend_tau : float
        Time constant [s] of the PI hold's camera blend (:class:`CurvatureLoopDesign`; 0, the
        default: the hold reads the thermometer alone and the hot aim follows the camera once
        per cycle; 6 s measured no better on the default set, docs/controllers.md).
    outer_only : bool
        The outer loop around the inner one (the design before the camera-run gait).

    Returns
    -------
    CurvatureGait or CurvatureLoop

    Raises
    ------
    ValueError
        For an unknown ``inner``, a gain outside (0, 1] or a ``hot_halfwidth`` ≤ 0.
    Infeasible
        From the inner loop's design.
    """
    if inner == "pi" and not outer_only:
        return design_curvature_gait(plant, spec=spec)
    if not 0.0 < gain <= 1.0:
        raise ValueError(f"gain must lie in (0, 1], got {gain!r}")
    if not hot_halfwidth > 0.0:
        raise ValueError(f"hot_halfwidth must be > 0 s, got {hot_halfwidth!r}")
    resolved = GaitSpec.resolve(plant.scene, spec)
    camera = plant.scene.sensor.curvature if plant.scene.sensor is not None else None
    # the cold extreme is the radius at the heating onset (the cycle start): the frames within
    # half a frame interval of it
    rate = camera.rate if camera is not None else 10.0
    cold_halfwidth = 0.499 / rate
    if profile_rate is not None:
        rate = profile_rate
    if inner not in ("pi", "cycle"):
        raise ValueError(f"inner must be 'pi' or 'cycle', got {inner!r}")
    designer = design_pi_gait if inner == "pi" else design_cycle_regulator
    loop: Any = designer(plant, spec=resolved)
    orbit = _nominal_profile(plant, loop, resolved, rate, profile_cycles)
    design = _orbit_design(orbit, resolved.period, hot_halfwidth, cold_halfwidth)
    design = dataclasses.replace(design, gain=gain, max_shift_K=max_shift_K)
    per_k = _calibrate(plant, loop, resolved, design, rate, profile_cycles)
    direct_from = (_NEVER, _NEVER)
    if inner == "pi":
        # the camera drives both aims once the inner start-up steps are over: the thermometer's
        # trough (0.3 K noise over six readings) would only add its noise to the heating time
        loop.trough_gain = 0.0
        direct_from = (1, 3)
    pi_inner = inner == "pi"
    design = dataclasses.replace(
        design,
        kappa_per_K=per_k,
        direct_from=direct_from,
        blend_tau=blend_tau if pi_inner else 0.0,
        hot_target=float(loop.targets.T_hot) if pi_inner else math.nan,
        frame_rate=rate,
    )
    return CurvatureLoop(loop, design)


def _orbit_design(
    orbit: dict[str, Any], period: float, hot_halfwidth: float, cold_halfwidth: float
) -> CurvatureLoopDesign:
    """The design's nominal statistics from the recorded orbit (sensitivities still 1)."""
    frames = list(zip(orbit["phase"], orbit["kappa"], strict=True))
    readings = list(zip(orbit["reading_phase"], orbit["reading"], strict=True))
    peak = hot_level(frames, 0.0, orbit["heating_time"], hot_halfwidth)
    if peak is None:  # pragma: no cover - the nominal orbit always heats
        raise ValueError("the nominal orbit has no heating phase to measure")
    hot_reading = _window_mean(readings, peak[0] - hot_halfwidth, peak[0] + hot_halfwidth)
    design = CurvatureLoopDesign(
        period=period,
        phase=orbit["phase"],
        kappa=orbit["kappa"],
        hot_halfwidth=hot_halfwidth,
        hot_level=peak[1],
        hot_reading=float("nan") if hot_reading is None else hot_reading,
        cold_window=(-cold_halfwidth, cold_halfwidth),
        kappa_per_K=(1.0, 1.0),
    )
    return design


def _calibrate(
    plant: Plant,
    inner: Any,
    spec: GaitSpec,
    design: CurvatureLoopDesign,
    rate: float,
    cycles: int,
    step: float = 1.0,
) -> tuple[float, float]:
    """d(window curvature)/d(heater T) [1/m/K] of the hot and the cold window.

    Measured the way the loop moves each aim, with the inner loop on the nominal strip: hot —
    with a thermometer reading ``step`` [K] high the loop holds the *reading* on its aim, so the
    hold runs ``step`` colder; cold — with the trough target moved ``step`` up, the inner trough
    law moves the measured trough there.  Each window's curvature change against the nominal
    orbit, over the heater-temperature change the thermometer (less the bias) saw, is the
    sensitivity.
    """

    def run(sensor: HeaterSensor, cold_shift: float) -> tuple[list[Any], list[Any]]:
        result = simulate_closed_loop(
            plant.scene,
            _Recorder(inner, cold_shift),
            sensor=sensor,
            cycles=cycles,
            spec=spec,
            curvature_sensor=CurvatureSensor(rate=rate),
        )
        assert result.frames is not None
        frames = [(float(t), 1e3 / r) for t, _, r in result.frames if math.isfinite(r) and r > 0]
        readings = list(
            zip(map(float, result.t_measured), map(float, result.measured), strict=True)
        )
        return frames, readings

    frames, readings = run(HeaterSensor(bias=step), 0.0)
    start = inner.cycle_starts[-1]
    hw = design.hot_halfwidth
    peak = hot_level(frames, start, start + float(inner.heating_time), hw)
    seen = None if peak is None else _window_mean(readings, peak[0] - hw, peak[0] + hw)
    frames, _ = run(HeaterSensor(), step)
    start = inner.cycle_starts[-1]
    cold_k = window_offset(frames, design.cold_window, design.nominal, start, 0.0, 1)
    trough = inner.trough_error
    if peak is None or seen is None or cold_k is None or trough is None:
        raise ValueError("the curvature loop's windows hold too few frames to calibrate")
    hot_k, hot_t = peak[1] - design.hot_level, seen - design.hot_reading
    sensitivities = {"hot": (hot_k, hot_t - step), "cold": (cold_k, trough[1])}
    out = []
    for window, (dk, dT) in sensitivities.items():
        per_K = dk / dT if dT != 0.0 else math.nan
        # a step that moves the curvature the wrong way (or not at all) cannot be inverted
        if not (math.isfinite(per_K) and per_K > 0.0):
            raise ValueError(
                f"the curvature loop's {window} window: a {step:g} K step gave {dk:.3g} 1/m "
                f"for {dT:.3g} K, no usable sensitivity (positive, finite) to correct with"
            )
        out.append(per_K)
    return out[0], out[1]
