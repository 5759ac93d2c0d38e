"""Closed-loop harness and gait metrics.

:func:`simulate_closed_loop` runs a controller against a *true* plant that may differ from the
design model (convection, ambient, heater capability, layer properties, shrink curve).  Time
advances in control slots; within a slot the heater's power is piecewise constant (PWM on/off or
a continuous level), so the plant is stepped exactly with the modal solution — no ODE solver, no
time-step error.

Gait metrics (docs/theory.md, "Gait metrics"): for a strip of length L bent to radius R the
end-to-end chord is 2R·sin(L/2R); the stride per cycle is the chord difference between the
cycle's extremes; speed is stride per period; energy per unit distance is the cycle's heater
energy over its stride.  The control goal (band, strip length, heater, temperature limit) comes
from one :class:`~controllers.goal.GaitSpec`.
"""

from __future__ import annotations

import itertools
import math
import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from plant import ModalBasis, Plant, Scene, ThermalStack, load_scene, modal_basis, radius_mm
from plant.scene import override

from .actuators import Heater, HeaterSensor
from .curvature_sensor import CurvatureSensor
from .design_model import ModalModel
from .goal import GaitSpec

__all__ = [
    "BandCheck",
    "ClosedLoopResult",
    "Controller",
    "CycleMetrics",
    "band_check",
    "chord_mm",
    "simulate_closed_loop",
    "true_plant",
]


class Controller(Protocol):
    """What :func:`simulate_closed_loop` needs from a controller (a structural protocol).

    Any object with these members is a controller; no base class is needed.  The harness calls
    :meth:`reset` once before a run, then :meth:`step` at the start of every slot of length
    ``sample_time``, and reads ``cycle_starts`` after the run to split it into gait cycles.
    docs/python-control.md builds one from a python-control design.

    A controller that also has a method ``observe_curvature(t, radius_mm)`` is fed the frames of a
    curvature sensor (:class:`~controllers.curvature_sensor.CurvatureSensor`: the harness's
    ``curvature_sensor``, by default the scene's ``[sensor.curvature]``): at each slot start,
    before :meth:`step`, it is called once per frame delivered since the last slot start, in the
    order taken, with ``t`` the time the frame was *taken* [s] and ``radius_mm`` the measured
    radius [mm] (``None``: a lost frame).  A frame is delivered its latency after it was taken,
    so the controller sees it at the first slot start at or after that.  Controllers without
    the method run exactly as without a curvature sensor.

    Attributes
    ----------
    name : str
        Label of the controller; the harness copies it into ``summary["controller"]``.
    sample_time : float
        Slot length [s]: the controller decides once per slot (the PWM period for a PWM
        heater).
    cycle_starts : list of float
        Times [s] at which gait cycles began (heating onsets), in increasing order; the gait
        metrics are computed per cycle between consecutive starts (the last cycle is closed by
        the run's end once it has lasted a typical period).
    """

    name: str
    sample_time: float
    cycle_starts: list[float]

    def reset(self) -> None:
        """Forget all state and empty ``cycle_starts`` (called once before a run)."""

    def step(self, t: float, measurement: float | None) -> float:
        """Heater duty for the slot starting at ``t``.

        Parameters
        ----------
        t : float
            Start of the slot [s] (a multiple of ``sample_time``, from 0).
        measurement : float or None
            The heater-plane sensor reading at ``t`` [°C], ``None`` when the sample was lost
            (see :class:`~controllers.actuators.HeaterSensor`).

        Returns
        -------
        float
            Duty [-] in [0, 1]: the heater delivers duty × its capability over the slot (as PWM,
            or continuously for a continuous heater).
        """


def chord_mm(radius: NDArray[np.float64] | float, length_m: float) -> NDArray[np.float64]:
    """End-to-end chord [mm] of a strip of length ``length_m`` [m] bent to ``radius`` [mm]."""
    r = np.asarray(radius, dtype=float) * 1e-3
    with np.errstate(invalid="ignore", divide="ignore"):
        chord = np.where(np.isinf(r), length_m, 2.0 * r * np.sin(length_m / (2.0 * r)))
    return np.asarray(chord * 1e3, dtype=float)


@dataclass(frozen=True)
class CycleMetrics:
    """One gait cycle (from one heating onset to the next).

    Attributes
    ----------
    start, period : float
        [s].
    min_radius_mm, max_radius_mm : float
        Extremes of the radius over the cycle [mm].
    band_violation_mm : float
        Largest excursion outside the band [mm] (0 if none).
    stroke_mm : float
        max − min radius [mm].
    stride_mm : float
        Chord difference between the extremes [mm].
    energy_J : float
        Heater energy [J].
    peak_T_C : float
        Highest temperature anywhere in the stack [°C].
    """

    start: float
    period: float
    min_radius_mm: float
    max_radius_mm: float
    band_violation_mm: float
    stroke_mm: float
    stride_mm: float
    energy_J: float
    peak_T_C: float

    @property
    def speed_mm_s(self) -> float:
        """Stride per period [mm/s]."""
        return self.stride_mm / self.period

    @property
    def energy_per_mm_J(self) -> float:
        """Energy per unit distance [J/mm] (inf for a zero stride)."""
        return self.energy_J / self.stride_mm if self.stride_mm > 0 else math.inf


@dataclass
class ClosedLoopResult:
    """Time series and gait metrics of one closed-loop run.

    Attributes
    ----------
    t : ndarray
        Sample times [s]: every slot start and every switching instant inside a slot.
    T_heater, T_max : ndarray
        True heater-plane and maximum temperatures [°C].
    curvature : ndarray
        True curvature [1/m].
    power : ndarray
        Heater power on [t[i], t[i+1]) [W].
    measured : ndarray
        Sensor readings at slot starts [°C] (NaN where dropped); ``t_measured`` their times.
    duty : ndarray
        Commanded duty per slot.
    cycles : list of CycleMetrics
    summary : dict
        Metrics over the cycles after start-up (see :func:`summarise`).
    frames : ndarray, shape (n, 3), or None
        Every frame a curvature sensor took during the run: time [s], true radius [mm],
        measured radius [mm] (NaN: lost); None when no curvature sensor was in use.
    """

    t: NDArray[np.float64]
    T_heater: NDArray[np.float64]
    T_max: NDArray[np.float64]
    curvature: NDArray[np.float64]
    power: NDArray[np.float64]
    t_measured: NDArray[np.float64]
    measured: NDArray[np.float64]
    duty: NDArray[np.float64]
    cycles: list[CycleMetrics]
    summary: dict[str, Any] = field(default_factory=dict)
    frames: NDArray[np.float64] | None = None

    @property
    def radius_mm(self) -> NDArray[np.float64]:
        """Radius magnitude [mm]."""
        return radius_mm(self.curvature)


# the true plants' modal bases by thermal stack and mode count: the corners of an uncertainty set
# share a few stacks (only h and the layers' thermal keys change the modes), and the root search
# of the eigenvalues is most of a plant's build
_BASES: dict[tuple[Any, ...], ModalBasis] = {}
_KEEP_BASES = 64
_BASES_LOCK = threading.Lock()


def _stack_key(stack: ThermalStack, n_modes: int) -> tuple[Any, ...]:
    """Everything the modal basis of ``stack`` depends on, hashable."""
    return (
        stack.thickness.tobytes(),
        stack.conductivity.tobytes(),
        stack.diffusivity.tobytes(),
        stack.contact.tobytes(),
        stack.h_bottom,
        stack.h_top,
        n_modes,
    )


def _true_basis(scene: Scene, n_modes: int) -> ModalBasis:
    """The modal basis of ``scene``'s stack, computed once per stack (bit for bit the same)."""
    stack = ThermalStack.from_scene(scene)
    key = _stack_key(stack, n_modes)
    basis = _BASES.get(key)
    if basis is None:
        basis = modal_basis(stack, n_modes)
        for values in (basis.rates, basis.wavenumbers, basis.phases, basis.coefficients):
            values.setflags(write=False)  # shared by every plant of this stack
        with _BASES_LOCK:  # a threaded worker runs several tasks at once
            if len(_BASES) >= _KEEP_BASES:
                _BASES.pop(next(iter(_BASES)))
            _BASES[key] = basis
    return basis


def true_plant(
    scene: Scene,
    overrides: Mapping[str, float] | None = None,
    n_modes: int = 24,
    *,
    spec: GaitSpec | None = None,
) -> tuple[Plant, float]:
    """The simulated "real" plant and its heater capability [W] after ``overrides``.

    ``n_modes`` modes with the static correction: at 24 the heater-temperature error of the
    paper stack is below 1e-3 K for delays of 10 ms after a switch.

    Parameters
    ----------
    scene : Scene
        The design scene.
    overrides : mapping, optional
        Changes that make the true plant differ (:func:`plant.scene.override` keys, e.g.
        ``h_top`` [W/(m² K)], ``ambient`` [°C], ``power_max`` [W], ``layers.N.KEY``).
    n_modes : int
        Modes of the true plant [-].
    spec : GaitSpec, optional
        The control goal; its ``power_max`` [W] is the capability unless ``overrides`` names
        ``power_max``.

    Returns
    -------
    Plant
        The true plant (8 Gauss points per layer for the curvature).
    float
        Heater capability [W]: ``overrides["power_max"]`` if given, else ``spec.power_max``;
        without a ``spec`` the overridden scene's (:meth:`GaitSpec.from_scene`).
    """
    changes = dict(overrides or {})
    true_scene = override(scene, changes)
    basis = _true_basis(true_scene, n_modes)
    plant = Plant.build(true_scene, n_modes=n_modes, quadrature_points=8, basis=basis)
    if spec is None:
        return plant, GaitSpec.from_scene(true_scene).power_max
    return plant, float(changes.get("power_max", spec.power_max))


class _ExactStepper:
    """The true plant's state, advanced exactly over constant-power segments.

    The state advances by :meth:`ModalModel.advance`, which keeps the decay and equilibrium of
    each (duration, power): a run repeats a few slot lengths and power levels thousands of
    times.  In the slot loop only the heater plane is evaluated (the sensor reads it); the
    other outputs come from the recorded states after the run (:meth:`output_rows`), bit for
    bit :meth:`ModalModel.temperatures` of each, with the power's left limit (temperature is
    continuous across a switch).
    """

    def __init__(self, model: ModalModel) -> None:
        self.model = model
        plant = model.plant
        start = np.asarray(plant.initial_state, dtype=float)
        # the scene's [initial] state (zeros: the heater-off steady state); an orbit start also
        # carries the schedule's power just before t = 0
        if start.size not in (0, model.n_states):
            raise ValueError(
                f"initial state has {start.size} modes, the true plant {model.n_states}"
            )
        # the plant's initial residual (what the kept modes miss at t = 0) is left out: with the
        # true plant's 24 modes a uniform 40 °C start reads 39.99997 °C at the heater
        self.x = start.copy() if start.size else np.zeros(model.n_states)
        self.last_power = float(plant.input_before * plant.scene.heater.power)

    def heater_temperature(self) -> float:
        """The heater plane's temperature [°C] now."""
        return self.model.heater_at(self.x, self.last_power)

    def advance(self, duration: float, power: float) -> None:
        # exact; ModalModel keeps each duration's decay and each power's equilibrium
        self.x = self.model.advance(self.x, duration, power)
        self.last_power = power

    def output_rows(
        self, states: list[NDArray[np.float64]], powers_before: list[float]
    ) -> NDArray[np.float64]:
        """Temperatures [°C] at every output row of recorded states, shape (states, rows)."""
        return self.model.temperatures_each(states, powers_before)


@dataclass
class _Trace:
    """What a run records: the true state at slot starts and switches; readings, duties per slot.

    The outputs (true heater-plane and maximum temperatures, curvature nodes) are computed from
    the states after the run (:meth:`outputs`).
    """

    n_slots: int
    times: list[float] = field(default_factory=list)
    states: list[NDArray[np.float64]] = field(default_factory=list)
    powers_before: list[float] = field(default_factory=list)  # the feedthrough's left limit
    power: list[float] = field(default_factory=list)
    t_measured: NDArray[np.float64] = field(init=False)
    measured: NDArray[np.float64] = field(init=False)
    duty: NDArray[np.float64] = field(init=False)

    def __post_init__(self) -> None:
        self.t_measured = np.empty(self.n_slots)
        self.measured = np.empty(self.n_slots)
        self.duty = np.empty(self.n_slots)

    def sample(self, t: float, stepper: _ExactStepper, power: float) -> None:
        """Record the true state at ``t`` [s] and the power [W] after it."""
        self.times.append(t)
        self.states.append(stepper.x)  # advancing makes a new array: the recorded one stays
        self.powers_before.append(stepper.last_power)
        self.power.append(power)

    def outputs(
        self, stepper: _ExactStepper
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """(T_heater [°C], T_max [°C], curvature nodes [°C]) at every recorded sample."""
        temps = stepper.output_rows(self.states, self.powers_before)
        groups = stepper.model.layout.split(temps)
        heater, nodes = np.ascontiguousarray(groups.heater), np.ascontiguousarray(groups.nodes)
        return heater, groups.profile.max(axis=1), nodes


class _Frames:
    """A curvature sensor's frames during a run: taken from the true plant, delivered late."""

    def __init__(self, sensor: CurvatureSensor, model: ModalModel, controller: Any) -> None:
        self.sensor = sensor
        self.model = model  # the true plant's
        self.plant = model.plant
        self.observe = controller.observe_curvature
        self.next_index = 0
        # frames taken, not yet delivered: (delivery time [s], time taken [s], true state, power
        # just before [W]); their curvature nodes are evaluated together at delivery
        self.pending: list[tuple[float, float, NDArray[np.float64], float]] = []
        #: every frame delivered: (time taken [s], true radius [mm], measured radius [mm] or NaN)
        self.log: list[tuple[float, float, float]] = []

    def advance(self, stepper: _ExactStepper, t0: float, length: float, power: float) -> None:
        """Advance ``stepper`` over [t0, t0 + length) at ``power``, taking the frames inside."""
        t_end = t0 + length
        now = t0
        while (t_f := self.sensor.frame_time(self.next_index)) < t_end - 1e-12:
            if t_f > now:
                stepper.advance(t_f - now, power)
                now = t_f
            self.pending.append((t_f + self.sensor.latency, t_f, stepper.x, stepper.last_power))
            self.next_index += 1
        if t_end > now:
            stepper.advance(t_end - now, power)

    def deliver(self, t: float) -> None:
        """Hand the controller every frame delivered by ``t`` [s], in the order taken."""
        n_ready = 0
        while n_ready < len(self.pending) and self.pending[n_ready][0] <= t + 1e-9:
            n_ready += 1
        if not n_ready:
            return
        ready, self.pending = self.pending[:n_ready], self.pending[n_ready:]
        # one vectorised evaluation for the frames of the slot (bit for bit the per-frame one)
        temps = self.model.temperatures_each([f[2] for f in ready], [f[3] for f in ready])
        nodes = np.ascontiguousarray(self.model.layout.split(temps).nodes)
        true = radius_mm(self.plant.curvature(nodes))
        for (_, taken, _, _), radius in zip(ready, np.asarray(true, dtype=float), strict=True):
            measured = self.sensor.measure(float(radius))
            self.log.append((taken, float(radius), math.nan if measured is None else measured))
            self.observe(taken, measured)


def _run_slots(
    stepper: _ExactStepper,
    controller: Controller,
    heater: Heater,
    sensor: HeaterSensor,
    n_slots: int,
    frames: _Frames | None = None,
) -> _Trace:
    """Step the controller and the true plant slot by slot (exact within each slot)."""
    slot = float(controller.sample_time)
    trace = _Trace(n_slots)
    if frames is None:
        _run_plain_slots(stepper, controller, heater, sensor, trace, slot)
        trace.sample(n_slots * slot, stepper, stepper.last_power)
        return trace
    for k in range(n_slots):
        t = k * slot
        reading = sensor.read(stepper.heater_temperature())
        trace.t_measured[k] = t
        trace.measured[k] = np.nan if reading is None else reading
        frames.deliver(t)
        duty = float(controller.step(t, reading))
        trace.duty[k] = duty
        elapsed = 0.0
        for length, power in heater.segments(duty, slot):
            trace.sample(t + elapsed, stepper, power)
            frames.advance(stepper, t + elapsed, length, power)
            elapsed += length
    trace.sample(n_slots * slot, stepper, stepper.last_power)
    return trace


def _run_plain_slots(
    stepper: _ExactStepper,
    controller: Controller,
    heater: Heater,
    sensor: HeaterSensor,
    trace: _Trace,
    slot: float,
) -> None:
    """:func:`_run_slots` without curvature frames: the same steps, the calls inlined.

    The slot loop is most of a run's cost; its readings and duties are kept in lists and
    written to the trace's arrays at the end (the same values).
    """
    model = stepper.model
    advance, heater_at = model.advance, model.heater_at
    read, step, segments = sensor.read, controller.step, heater.segments
    times, states = trace.times, trace.states
    powers_before, powers = trace.powers_before, trace.power
    measured: list[float] = []
    duties: list[float] = []
    x, last = stepper.x, stepper.last_power
    nan = math.nan
    for k in range(trace.n_slots):
        t = k * slot
        reading = read(heater_at(x, last))
        measured.append(nan if reading is None else reading)
        duty = float(step(t, reading))
        duties.append(duty)
        elapsed = 0.0
        for length, power in segments(duty, slot):
            times.append(t + elapsed)
            states.append(x)  # advancing makes a new array: the recorded one stays
            powers_before.append(last)
            powers.append(power)
            x = advance(x, length, power)
            last = power
            elapsed += length
    stepper.x, stepper.last_power = x, last
    trace.t_measured[:] = np.arange(trace.n_slots) * slot
    trace.measured[:] = measured
    trace.duty[:] = duties


def _complete_cycle_starts(starts: Sequence[float], t_end: float) -> list[float]:
    """``starts``, closed by the run's end ``t_end`` [s] after a full last cycle.

    The last cycle is complete when it has lasted a typical period (the median of the others).
    """
    out = list(starts)
    if len(out) >= 2:
        typical = float(np.median(np.diff(out)))
        if t_end - out[-1] >= typical * (1 - 1e-6):
            out.append(float(t_end))
    return out


def _duration(spec: GaitSpec, scene: Scene, duration: float | None, cycles: int | None) -> float:
    """Simulated time [s]: ``duration``, else ``cycles`` gait periods, else the scene's."""
    if duration is None:
        duration = float(cycles * spec.period) if cycles is not None else scene.simulation.duration
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be > 0 s, got {duration!r}")
    return duration


def simulate_closed_loop(
    scene: Scene | str | Mapping[str, Any],
    controller: Controller,
    plant_overrides: Mapping[str, float] | None = None,
    sensor: HeaterSensor | None = None,
    duration: float | None = None,
    *,
    cycles: int | None = None,
    startup_cycles: int = 3,
    n_modes: int = 24,
    spec: GaitSpec | None = None,
    curvature_sensor: CurvatureSensor | None = None,
) -> ClosedLoopResult:
    """Run ``controller`` against the (possibly mismatched) true plant.

    Parameters
    ----------
    scene : Scene, str or dict
        The design scene; the true plant is this scene after ``plant_overrides``, started
        from the scene's ``[initial]`` state (default: the heater-off steady state).
    controller : Controller
        Designed on the nominal model.
    plant_overrides : mapping, optional
        Changes that make the true plant differ (see :func:`plant.scene.override`), e.g.
        ``{"h_top": 9.0, "h_bottom": 9.0, "power_max": 0.36}``.
    sensor : HeaterSensor, optional
        Measurement model of the heater-plane thermometer (default: the scene's ``[sensor]``
        noise and bias, ideal without that table).
    duration : float, optional
        Simulated time [s]; default ``cycles`` × the gait period, or the scene duration.
    cycles : int, optional
        Number of gait periods to simulate (used when ``duration`` is not given).
    startup_cycles : int
        Cycles excluded from the summary metrics.
    n_modes : int
        Modes of the true plant.
    spec : GaitSpec, optional
        The control goal: gait period, heater capability and PWM period, band, strip length and
        temperature limit (default: the scene's, :meth:`GaitSpec.from_scene`; then the scene
        needs a ``[control]`` table).
    curvature_sensor : CurvatureSensor, optional
        Frames of the strip's radius for a controller with an ``observe_curvature`` method
        (:class:`Controller`); default: the scene's ``[sensor.curvature]``, seeded with
        ``sensor.seed`` (0 without a ``sensor``).  Ignored for a controller without that method.

    Returns
    -------
    ClosedLoopResult
        With a curvature sensor in use, ``frames`` holds every frame it took.
    """
    scene = load_scene(scene)
    if spec is None:
        if scene.control is None:
            raise ValueError("scene has no [control] table: band_mm, power_max, ... are needed")
        spec = GaitSpec.from_scene(scene)
    duration = _duration(spec, scene, duration, cycles)
    plant, power_max = true_plant(scene, plant_overrides, n_modes, spec=spec)
    if sensor is None:
        thermo = scene.sensor.thermometer if scene.sensor is not None else None
        sensor = HeaterSensor(thermo.noise, thermo.bias) if thermo is not None else HeaterSensor()
    stepper = _ExactStepper(ModalModel(plant))
    frames = _frames(scene, controller, stepper.model, curvature_sensor, sensor.seed)
    controller.reset()
    slot = float(controller.sample_time)
    trace = _run_slots(
        stepper,
        controller,
        spec.heater(power_max),
        sensor,
        math.ceil(duration / slot - 1e-9),
        frames,
    )
    t_arr = np.asarray(trace.times)
    T_heater, T_max, nodes = trace.outputs(stepper)
    result = ClosedLoopResult(
        t=t_arr,
        T_heater=T_heater,
        T_max=T_max,
        curvature=np.asarray(plant.curvature(nodes), dtype=float),
        power=np.asarray(trace.power),
        t_measured=trace.t_measured,
        measured=trace.measured,
        duty=trace.duty,
        cycles=[],
    )
    starts = _complete_cycle_starts(controller.cycle_starts, float(t_arr[-1]))
    result.cycles = cycle_metrics(result, starts, spec.band_mm, spec.strip_length)
    limit = spec.temperature_limit if spec.has_temperature_limit else None
    result.summary = summarise(result, spec.band_mm, startup_cycles, limit)
    result.summary["controller"] = controller.name
    result.summary["overrides"] = dict(plant_overrides or {})
    if frames is not None:
        result.frames = np.asarray(frames.log, dtype=float).reshape(-1, 3)
    return result


def _frames(
    scene: Scene,
    controller: Controller,
    model: ModalModel,
    camera: CurvatureSensor | None,
    seed: int,
) -> _Frames | None:
    """The frame feed of a run, or None (no ``observe_curvature`` method, or no sensor)."""
    if not callable(getattr(controller, "observe_curvature", None)):
        return None
    if camera is None:
        settings = scene.sensor.curvature if scene.sensor is not None else None
        if settings is None:
            return None
        camera = CurvatureSensor.from_settings(settings, seed)
    camera.reset()
    return _Frames(camera, model, controller)


def cycle_metrics(
    result: ClosedLoopResult,
    cycle_starts: Sequence[float],
    band_mm: tuple[float, float] | None,
    strip_length: float,
) -> list[CycleMetrics]:
    """Per-cycle metrics for the complete cycles between consecutive ``cycle_starts``."""
    out: list[CycleMetrics] = []
    radius = result.radius_mm
    t = result.t
    seg_len = np.diff(t)
    energy_per_seg = result.power[:-1] * seg_len
    # the samples t in [start, end] and the segments starting in [start, end), within 1e-9 s:
    # index ranges, the times being increasing
    ordered = bool(np.all(seg_len >= 0.0))
    for start, end in itertools.pairwise(cycle_starts):
        if ordered:
            first = int(np.searchsorted(t, start - 1e-9, side="left"))
            stop = int(np.searchsorted(t, end + 1e-9, side="right"))
            sel: slice | NDArray[np.bool_] = slice(first, stop)
            seg_stop = int(np.searchsorted(t[:-1], end - 1e-9, side="left"))
            seg: slice | NDArray[np.bool_] = slice(first, seg_stop)
        else:
            sel = (t >= start - 1e-9) & (t <= end + 1e-9)
            seg = (t[:-1] >= start - 1e-9) & (t[:-1] < end - 1e-9)
        r = radius[sel]
        if not r.size:
            continue
        lo, hi = float(np.min(r)), float(np.max(r))
        violation = 0.0
        if band_mm is not None:
            violation = float(max(0.0, band_mm[0] - lo, hi - band_mm[1]))
        stride = float(abs(chord_mm(hi, strip_length) - chord_mm(lo, strip_length)))
        out.append(
            CycleMetrics(
                start=float(start),
                period=float(end - start),
                min_radius_mm=lo,
                max_radius_mm=hi,
                band_violation_mm=violation,
                stroke_mm=hi - lo,
                stride_mm=stride,
                energy_J=float(np.sum(energy_per_seg[seg])),
                peak_T_C=float(np.max(result.T_max[sel])),
            )
        )
    return out


def summarise(
    result: ClosedLoopResult,
    band_mm: tuple[float, float] | None,
    startup_cycles: int,
    temperature_limit: float | None,
) -> dict[str, Any]:
    """Metrics over the cycles after start-up (the keys of ``lcegait design --json``).

    ``band_violation_mm`` is the largest excursion outside the band over *all samples* from the
    end of the start-up cycles on; the other entries average (or take extremes over) the cycles
    after start-up.
    """
    steady = result.cycles[startup_cycles:]
    summary: dict[str, Any] = {
        "cycles_total": len(result.cycles),
        "cycles_evaluated": len(steady),
        "peak_T_C": float(np.max(result.T_max)),
    }
    if temperature_limit is not None:
        summary["temperature_limit_C"] = temperature_limit
        summary["temperature_ok"] = bool(np.max(result.T_max) <= temperature_limit)
    if not steady:
        summary.update(
            band_violation_mm=math.nan,
            min_radius_mm=math.nan,
            max_radius_mm=math.nan,
            period_s=math.nan,
            stroke_mm=math.nan,
            speed_mm_s=math.nan,
            energy_per_mm_J=math.nan,
        )
        return summary
    t0 = steady[0].start
    sel = result.t >= t0 - 1e-9
    r = result.radius_mm[sel]
    violation = 0.0
    if band_mm is not None:
        violation = float(max(0.0, band_mm[0] - np.min(r), np.max(r) - band_mm[1]))
    total_time = sum(c.period for c in steady)
    total_stride = sum(c.stride_mm for c in steady)
    total_energy = sum(c.energy_J for c in steady)
    summary.update(
        band_violation_mm=violation,
        min_radius_mm=float(min(c.min_radius_mm for c in steady)),
        max_radius_mm=float(max(c.max_radius_mm for c in steady)),
        period_s=total_time / len(steady),
        stroke_mm=float(np.mean([c.stroke_mm for c in steady])),
        speed_mm_s=total_stride / total_time,
        energy_per_mm_J=total_energy / total_stride if total_stride > 0 else math.inf,
        cycle_min_radius_mm=[c.min_radius_mm for c in steady],
        cycle_max_radius_mm=[c.max_radius_mm for c in steady],
    )
    return summary


@dataclass(frozen=True)
class BandCheck:
    """Outcome of :func:`band_check`.

    Attributes
    ----------
    within : bool
        Every radius after start-up lies in the band widened by ``slack`` on both sides.
    reaches : bool
        Every evaluated cycle comes within ``reach`` of both band edges.
    """

    within: bool
    reaches: bool

    def __bool__(self) -> bool:
        return self.within and self.reaches


def band_check(
    summary: Mapping[str, Any],
    band_mm: tuple[float, float],
    slack: float = 0.02,
    reach: float = 0.05,
) -> BandCheck:
    """Does a gait keep its band? (the band-tracking criterion).

    Parameters
    ----------
    summary : mapping
        :attr:`ClosedLoopResult.summary` (uses ``min_radius_mm``, ``max_radius_mm``,
        ``cycle_min_radius_mm``, ``cycle_max_radius_mm``).
    band_mm : (float, float)
        Radius band [mm].
    slack : float
        Allowed excursion outside the band, relative (0.02 = ±2 %).
    reach : float
        How close each cycle must come to both edges, relative (0.05 = 5 %).

    Returns
    -------
    BandCheck
        Truthy when both conditions hold.
    """
    lo, hi = band_mm
    if "cycle_min_radius_mm" not in summary:
        return BandCheck(False, False)
    within = summary["min_radius_mm"] >= lo * (1 - slack) and summary["max_radius_mm"] <= hi * (
        1 + slack
    )
    reaches = all(r <= lo * (1 + reach) for r in summary["cycle_min_radius_mm"]) and all(
        r >= hi * (1 - reach) for r in summary["cycle_max_radius_mm"]
    )
    return BandCheck(bool(within), bool(reaches))
