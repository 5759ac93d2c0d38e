"""A gait run on the camera: a heating plan learned cycle to cycle from the measured radius.

A loop on the heater temperature passes the thermometer's noise to the strip within every
cycle and cannot see its bias or a shift of the shrink curve.  :class:`CurvatureGait` does not
shape the cycle with the thermometer: each cycle runs a fixed-period *plan*
(:mod:`controllers.curvature_plan`: full power until ``boost_end``, ``hold_duty`` until
``heat_end``, heater off to the period's end), and once per cycle the camera's frames
(:class:`~controllers.curvature_sensor.CurvatureSensor`) of that cycle move the plan:

* *hold* error: the last 2 s of the heating (the small-radius edge) against the nominal orbit;
* *turn* error: the three frames around the next onset (the large-radius edge, where the radius
  changes by about 20 % per kelvin); in the start-up's updates the onset of the strip's whole
  cooling along its fitted slow mode (:mod:`controllers.curvature_turn`);
* both as equivalent temperatures [K]; the plan moves to the one whose cycle lands them on zero
  on the strip's *slow mode* (:mod:`controllers.curvature_model`: one first-order lag fitted to
  the thermometer's readings of the first three cycles, so the strip's own heating gain,
  cooling time and the level each cycle starts from are in the step); without a fit, by
  −J⁻¹ · error (:func:`plan_step`), J the response of one cycle's errors to its plan measured
  on the nominal model, its duty column scaled by the heating gain the thermometer saw and its
  heating-end column by the cooling rate the camera saw, less what a turn error carries into
  the next cycle;
* the boost ends where the slow mode has covered a fixed share of its way to the hold's value
  (:meth:`CurvatureGaitDesign.boost_end`), shortened (never lengthened) by an offset learned
  from the boost's level against the hold's, so a strip that heats faster does not overshoot;
* gain schedule max(``gain``, 1/n) over the updates n since the last error beyond
  ``restart`` (deadbeat while the error is large, then a running mean of the camera noise);
  the first three updates are deadbeat, the first two aim the turn ``early_turn_K`` warmer (a
  warm first evaluated onset is covered by the next one, a cold one is not), and the third
  takes the warm aim back whole but the rest of its turn error at ``settle_turn_gain``.

The first cycle starts from the heater-off strip with a longer boost; its hold duty for the
second cycle comes from the slow mode (or the thermometer's rise against the room), its heating
end from the turn (carried on by the nominal cooling where the strip cooled past the shrink
onset).  The thermometer's noise and bias never reach the cycle itself; the camera regulates
what it sees: ambient, convection, heater capability, shrink-curve shift.  Everything is
designed on the nominal model (:func:`design_curvature_gait`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from plant import Plant

from .actuators import HeaterSensor
from .closed_loop import simulate_closed_loop
from .curvature_design import (
    _FLAT_MM,
    _boost_rule,
    _cycle_frames,
    _static_map,
    _statistics,
    damped_newton,
)
from .curvature_model import (
    SlowMode,
    boost_response,
    fit_slow_mode,
    mode_response,
    model_plan,
    slow_mode_run,
)
from .curvature_plan import (
    Array,
    CurvatureGaitDesign,
    _flat_turn,
    cooling_rate,
    cycle_errors,
    equivalent_temperature,
    plan_duty,
    plan_step,
)
from .curvature_sensor import CurvatureSensor
from .curvature_turn import cooling_onset_error
from .design_model import ModalModel
from .feedforward import Infeasible, static_inverse
from .goal import GaitSpec

__all__ = ["CurvatureGait", "design_curvature_gait"]


@dataclass
class CurvatureGait:
    """A fixed-period gait whose schedule the camera's frames correct once per cycle.

    The :class:`~controllers.Controller` protocol plus ``observe_curvature`` (the harness feeds
    it the curvature sensor's frames).  Build it with :func:`design_curvature_gait`.

    Attributes
    ----------
    design : CurvatureGaitDesign
    name : str
        Label in reports.
    learning : bool
        False: run the nominal plan every cycle (the design's own recordings).
    plan : ndarray (3,)
        The plan the next cycles run [s, -, s].
    history : list of dict
        Per evaluated cycle: ``t`` [s], ``cycle``, the errors ``boost``, ``hold``, ``turn`` [-]
        (NaN: not measured) and the plan after the update.
    mode : (float, float) or None
        The strip's slow mode as fitted to its readings (time constant [s], rise per unit duty
        [K]; :func:`~controllers.curvature_model.fit_slow_mode`), None before the first fit.
    """

    design: CurvatureGaitDesign
    name: str = "curvature"
    learning: bool = True
    sample_time: float = 0.5
    cycle_starts: list[float] = field(default_factory=list)
    plan: Array = field(default_factory=lambda: np.zeros(3))
    history: list[dict[str, float]] = field(default_factory=list)
    _plans: list[Array] = field(default_factory=list, repr=False)
    _frames: list[tuple[float, float | None]] = field(default_factory=list, repr=False)
    _next: int = 0
    _updates: int = 0
    gain_ratio: float = 1.0
    boost_offset: float = 0.0
    _boost_updates: int = 0
    _last_turn: float = 0.0
    _big_before: bool = False
    #: with ``learning`` off, cycle k runs ``scripted[k]`` where given (the design's probes)
    scripted: dict[int, Array] = field(default_factory=dict, repr=False)
    _first_readings: list[tuple[float, float]] = field(default_factory=list, repr=False)
    _duties: list[tuple[float, float]] = field(default_factory=list, repr=False)
    mode: SlowMode | None = None
    _fitted: int = -1

    def __post_init__(self) -> None:
        self.sample_time = self.design.slot
        self.reset()

    @property
    def period_s(self) -> float:
        """Gait period [s]."""
        return self.design.period

    @property
    def heating_time(self) -> float:
        """Heating length of the current plan [s]."""
        return float(self.plan[2])

    def reset(self) -> None:
        """Start a new run: the nominal plan, nothing learned, no frames."""
        self.plan = self.design.plan.copy()
        self.cycle_starts, self.history, self._plans, self._frames = [], [], [], []
        self._next = 0
        self._updates = 0
        self.gain_ratio = 1.0
        self.boost_offset = 0.0
        self._boost_updates = 0
        self._last_turn = 0.0
        self._big_before = False
        self._first_readings = []
        self._duties = []
        self.mode = None
        self._fitted = -1

    def observe_curvature(self, t: float, radius_mm: float | None) -> None:
        """Keep one camera frame for the update of the cycle it belongs to.

        Parameters
        ----------
        t : float
            Time the frame was taken [s] (the harness hands it over once it is delivered).
        radius_mm : float or None
            The frame's radius [mm]: inf for a flat strip; None or NaN for a lost frame.
        """
        r = None if radius_mm is None or math.isnan(radius_mm) else float(radius_mm)
        self._frames.append((float(t), r))

    def step(self, t: float, measurement: float | None) -> float:
        """The duty of the slot starting at ``t``: the current cycle's plan, after any update.

        Parameters
        ----------
        t : float
            Slot start [s]; a new cycle starts every ``period_s`` from the first call.
        measurement : float or None
            The heater reading [°C] (None or not finite: lost).  It steers only the first
            cycle, is fitted with the duties by the strip's slow mode over the first
            ``design.fit_cycles`` cycles, and guards: above ``design.guard_C`` the heater is
            off for the slot.

        Returns
        -------
        float
            Duty [-] in [0, 1]: :func:`~controllers.curvature_plan.plan_duty` of the plan.
        """
        d = self.design
        if measurement is not None and not math.isfinite(measurement):
            measurement = None  # a NaN reading is a lost one, as for the estimator
        if not self.cycle_starts or t >= self.cycle_starts[-1] + d.period - 1e-9:
            self.cycle_starts.append(float(t))
            plan = self.plan.copy()
            if len(self.cycle_starts) == 1:
                plan[0] = d.first_boost_end
            k = len(self.cycle_starts) - 1
            if not self.learning and k in self.scripted:
                plan = self.scripted[k].copy()
            self._plans.append(plan)
        if len(self.cycle_starts) <= max(2, d.fit_cycles) and measurement is not None:
            self._first_readings.append((float(t), float(measurement)))
        if self.learning:
            self._learn(t)
            if len(self.cycle_starts) == 1:
                self._steer_first(t)
        # the plan of this cycle as it stands after the update (its boost is not over yet)
        plan = self._plans[-1]
        duty = plan_duty(t - self.cycle_starts[-1], d.slot, plan)
        if measurement is not None and measurement > d.guard_C:
            duty = 0.0
        self._duties.append((float(t), duty))
        return duty

    def _steer_first(self, t: float) -> None:
        """Steer the first cycle's hold and heating end on the thermometer, at slot ``t`` [s].

        The first cycle starts from the heater-off strip and runs the nominal plan, which on a
        strip far from nominal ends far from the orbit (a warmer room, less convection: many
        kelvin too hot) and leaves the second cycle that much off.  From 8 s (after its boost)
        its hold duty is the nominal one times this room's hold rise over the nominal's and
        over the heating gain seen so far (the mean reading of the last 2 s above the first
        reading, against the nominal first cycle's), and it stops heating when the strip
        would cool from the present reading to the nominal turn reading by the period's end,
        at a time constant scaled by the same gain (both are the thermal resistance to the
        room).  Its bias cancels in every difference; its noise is averaged over four readings.
        """
        d = self.design
        phase = t - self.cycle_starts[0]
        plan = self._plans[0]
        if phase < max(8.0, plan[0] + 2.0) or phase >= plan[2] or d.first_curve.size == 0:
            return
        recent = [v for tr, v in self._first_readings if t - 2.0 - 1e-9 <= tr < t]
        nominal = np.interp(np.arange(t - 2.0, t - 1e-9, d.slot), d.first_curve_t, d.first_curve)
        room = self._room()
        if room is None or len(recent) < 2:
            return
        rise = float(np.mean(recent)) - room
        nominal_rise = float(np.mean(nominal)) - float(d.first_curve[0])
        if not (rise > 1.0 and nominal_rise > 1.0):
            return
        gain = float(np.clip(rise / nominal_rise, 0.5, 2.0))
        share = (d.hold_reading - room) / (d.hold_reading - d.ambient)
        plan[1] = float(np.clip(d.plan[1] * share / gain, d.lower[1], d.upper[1]))
        now = float(np.mean(recent[-2:]))
        if not (now > d.turn_reading and d.turn_reading > room + 1.0):
            return
        span = math.log((d.hold_reading - d.ambient) / (d.turn_reading - d.ambient))
        tau = (d.period - d.plan[2]) / span
        cooling = tau * gain * math.log((now - room) / (d.turn_reading - room))
        plan[2] = float(np.clip(d.period - cooling, phase, d.upper[2]))

    def _learn(self, t: float) -> None:
        """Evaluate every cycle whose next onset's frame has arrived by ``t`` [s]."""
        d = self.design
        starts = self.cycle_starts
        while self._next + 1 < len(starts) and t >= starts[self._next + 1] + d.wait:
            i = self._next
            self._next += 1
            if i >= d.learn_from:
                self._update(i)
            keep_from = starts[self._next]
            self._frames = [f for f in self._frames if f[0] >= keep_from - 1e-9]

    def errors(self, i: int) -> Array:
        """Cycle ``i``'s (boost, hold, turn) errors [-] (NaN: too few frames).

        The cooling frames before the turn (``turn_lead``) count only in the updates of the
        cycles before ``turn_lead_cycles`` (the start-up's, taken nearly deadbeat; there, with
        ``startup_cooling``, the turn is the onset of the whole cooling fitted on the strip's
        slow mode); the running means after them average the three turn frames, which carry
        no bias.
        """
        start = self.cycle_starts[i]
        frames = [(ft - start, r) for ft, r in self._frames if start - 1e-9 <= ft]
        d = self.design
        if i >= d.turn_lead_cycles and d.turn_lead > 0.0:
            d = dataclasses.replace(d, turn_lead=0.0)
        out = cycle_errors(frames, self._plans[i], d)
        start_up = d.startup_cooling and i < d.turn_lead_cycles and d.orbit_radius.size > 0
        mode = self._slow_mode(i) if start_up else None
        if mode is not None and math.isfinite(out[2]) and not _flat_turn(frames, d):
            # the start-up's turn from the strip's whole cooling along its own slow mode
            onset_mm = float(np.interp(d.period, d.phase, d.orbit_radius))
            fit_from = float(self._plans[i][2]) + d.cooling_after
            turn = cooling_onset_error(frames, d.period, fit_from, mode[0], onset_mm, d.fine_map)
            out[2] = out[2] if turn is None else turn
        return out

    def _jacobian(self, i: int) -> Array:
        """The design's response, scaled to this strip.

        The duty column by the heating gain the thermometer saw in the first cycle
        (:meth:`_first_gain`), the turn row by the cooling rate the camera saw before the turn.
        """
        d = self.design
        jacobian = d.jacobian.copy()
        jacobian[:, 1] *= self.gain_ratio
        jacobian[2, 1] *= d.turn_duty_scale
        start = self.cycle_starts[i]
        frames = [(ft - start, r) for ft, r in self._frames if start - 1e-9 <= ft]
        rate = cooling_rate(frames, (float(d.windows[3][0]), float(d.windows[3][1])), d.static_map)
        if rate is not None and d.cooling_rate < 0:
            # the turn follows the heating end (and the boost's end) as fast as this strip
            # cools there; the hold's share in the turn is the hold's own response
            jacobian[2, [0, 2]] *= float(np.clip(rate / d.cooling_rate, 0.5, 2.5))
        return jacobian

    def _room(self) -> float | None:
        """The heater-off strip's reading [°C] (the room plus the bias) from the first cycle.

        The reading at the first slot, taken before any heat reached the heater; if that one
        was lost, the first reading that came, less the nominal first cycle's rise by then
        (the rise's scale on this strip is not known yet, so the earliest reading is the
        least wrong).  None without any reading in the first cycle.
        """
        if not self._first_readings or not self.cycle_starts:
            return None
        t, value = self._first_readings[0]
        phase = t - self.cycle_starts[0]
        if phase < 1e-9 or self.design.first_curve.size == 0:
            return value
        d = self.design
        rise = float(np.interp(phase, d.first_curve_t, d.first_curve)) - float(d.first_curve[0])
        return value - rise

    def _first_gain(self) -> float | None:
        """The first cycle's heating rise over the nominal strip's, from the thermometer.

        The rise of the mean reading over the last 2 s of the first heating above the first
        reading (the heater-off strip: ambient plus the bias, which cancels), against the same
        on the nominal strip: the strip's K per W relative to the design (convection, heater
        capability, ambient do not change the hold's temperature, only the power it needs).
        """
        d = self.design
        if not self._first_readings or not math.isfinite(d.first_rise):
            return None
        heat_end = float(self._plans[0][2])
        hold = [v for t, v in self._first_readings if heat_end - 2.0 - 1e-9 <= t < heat_end]
        if not hold:
            return None
        room = self._room()
        if room is None:
            return None
        rise = float(np.mean(hold)) - room
        return float(np.clip(rise / d.first_rise, 0.5, 2.0))

    def _second_gain(self) -> float | None:
        """The strip's heater-plane kelvin per duty over the nominal's, from the second hold.

        The second cycle's hold is close to its steady state (the first started cold, with a
        slower strip further from it): the mean reading over its last 2 s above the first
        reading, per unit of its hold duty, against the nominal orbit's.
        """
        d = self.design
        if len(self.cycle_starts) < 2 or not self._first_readings:
            return None
        start, plan = self.cycle_starts[1], self._plans[1]
        end = start + float(plan[2])
        hold = [v for t, v in self._first_readings if end - 2.0 - 1e-9 <= t < end]
        room = self._room()
        if not hold or room is None or plan[1] <= 0 or not d.hold_reading > d.ambient:
            return None
        per_duty = (float(np.mean(hold)) - room) / float(plan[1])
        nominal = (d.hold_reading - d.ambient) / float(d.plan[1])
        return float(np.clip(per_duty / nominal, 0.5, 2.0))

    def _asked(self, i: int, error: Array) -> Array:
        """The plan cycle ``i``'s errors ask for (before the gain schedule)."""
        d = self.design
        base = self._plans[i]
        room = self._room()
        if i == 0 and (ratio := self._first_gain()) is not None and room is not None:
            # the first cycle started cold: its hold duty from the thermometer's gain, its
            # heating end from the turn with the duty's effect on it
            self.gain_ratio = ratio
            jacobian = self._jacobian(i)
            asked = base.copy()
            # the hold's rise above this room (the first reading) over the nominal one
            share = (d.hold_reading - room) / (d.hold_reading - d.ambient)
            asked[1] = float(np.clip(d.plan[1] * share / ratio, d.lower[1], d.upper[1]))
            if math.isfinite(error[2]):
                turn = error[2] + jacobian[2, 1] * (asked[1] - base[1])
                step = float(np.clip(-turn / jacobian[2, 2], -d.max_step[2], d.max_step[2]))
                asked[2] = float(np.clip(base[2] + step, d.lower[2], d.upper[2]))
            return asked
        if i == 1 and (ratio := self._second_gain()) is not None:
            self.gain_ratio = ratio
        delta = plan_step(self._jacobian(i), error, base, d.lower, d.upper, d.max_step)
        return base + delta

    def _slow_mode(self, i: int) -> SlowMode | None:
        """The strip's slow mode, fitted to the readings up to cycle ``i``'s end (kept after).

        Fitted at the updates of the first ``design.fit_cycles`` cycles (the readings of those
        cycles are kept), then kept.
        """
        d = self.design
        if i < d.fit_cycles and i != self._fitted:
            self._fitted = i
            room = self._room()
            if room is not None:
                end = self.cycle_starts[i + 1] + 1e-9
                pts = [(t, v - room) for t, v in self._first_readings if t <= end]
                duties = np.array([u for t, u in self._duties if t < end - 1e-6])
                fitted = fit_slow_mode(
                    [t for t, _ in pts], [v for _, v in pts], duties, d.slot, d.slow_mode
                )
                if fitted is not None:
                    self.mode = fitted
        return self.mode

    def _model_asked(self, i: int, error: Array) -> Array | None:
        """The plan that lands cycle ``i``'s (hold, turn) ``error`` [K] on zero on the model.

        The next cycle's errors are this cycle's plus what the strip's slow mode
        (:meth:`_slow_mode`) changes between the two cycles: the plan and the start level
        (run on the duties applied since the start); None without a fitted mode or when the
        model finds no such plan (:func:`~controllers.curvature_model.model_plan`).
        """
        d = self.design
        mode = self._slow_mode(i)
        if mode is None or i + 1 >= len(self.cycle_starts):
            return None
        duties = np.array([u for _, u in self._duties])
        rise = slow_mode_run(mode, duties, d.slot)
        index = [round((self.cycle_starts[k] - self.cycle_starts[0]) / d.slot) for k in (i, i + 1)]
        if index[1] >= len(rise):
            return None
        offset = self.boost_offset
        return model_plan(
            mode, error, (self._plans[i], float(rise[index[0]])), float(rise[index[1]]),
            lambda duty: d.boost_end(duty) + offset, (d.lower, d.upper), d.period, d.slot,
            d.model_scale,
        )  # fmt: skip

    def _boost_step(self, i: int, error: Array) -> float:
        """Move the boost offset from cycle ``i``'s boost error [K]; the change [s].

        The boost end follows the hold duty (:meth:`CurvatureGaitDesign.boost_end`) plus an
        offset learned from the boost's level against the hold's (a strip that overshoots
        gets a shorter boost; never a longer one), once the hold is near its aim (before, the
        boost's level says more about the hold than about the boost) and only beyond
        ``boost_deadband``.
        """
        d = self.design
        e = float(error[0])
        if i < 1 or not math.isfinite(e) or abs(e) < d.boost_deadband or abs(error[1]) > 1.0:
            return 0.0
        self._boost_updates += 1
        g = max(d.gain, 1.0 / self._boost_updates)
        slope = d.jacobian[0, 0]
        if d.model_step and self.mode is not None and math.isfinite(d.model_boost):
            # the boost's effect on its window scales with the strip's slow mode
            response = boost_response(self.mode, self._plans[i], d.period, d.slot)
            slope *= float(np.clip(response / d.model_boost, 0.3, 3.0))
        step = g * float(np.clip(-e / slope, -d.max_step[0], d.max_step[0]))
        # only ever shorter than the rule's: a boost that falls short costs the hold a little
        # time, one that overshoots puts the small-radius edge at its end
        new = min(0.0, self.boost_offset + step)
        step, self.boost_offset = new - self.boost_offset, new
        return step

    def _update(self, i: int) -> None:
        """Move the plan from cycle ``i``'s errors (see the module docstring)."""
        d = self.design
        error = self.errors(i)
        boost_step = self._boost_step(i, error)
        error[0] = math.nan
        big = np.isfinite(error) & (np.abs(error) > d.restart)
        # in the start-up, a cycle after a large step is deadbeat too: its error is mostly the
        # linear step's miss on a strip far from nominal, not camera noise, and a running mean
        # would keep only half of its correction
        after_big = i < d.deadbeat_cycles and self._big_before
        self._updates = 1 if np.any(big) or i == 0 or after_big else self._updates + 1
        self._big_before = bool(np.any(big))
        g = max(d.gain, 1.0 / self._updates)
        if i < d.settle_cycles:
            # the start-up's corrections take the whole step (the turn was aimed warm on
            # purpose, and the plan is still far from the orbit)
            self._updates, g = 1, 1.0
        # the next cycle starts where this one turned: its share of this turn error is on top
        # of what the plan gives, and the share of the previous turn's is not the plan's doing
        # (the carry is linear near the orbit: a far turn, e.g. a first cycle that cooled flat,
        # carries at most ``carry_K`` of it)
        turn = float(np.clip(error[2], -d.carry_K, d.carry_K)) if math.isfinite(error[2]) else 0.0
        target = error.copy()
        target[1:] += d.carry[1:] * (turn - self._last_turn)
        target[1:] += d.jacobian[1:, 0] * boost_step  # what the boost's change will do
        if i < d.early_cycles:
            # the first corrections aim the turn ``early_turn_K`` warmer (negative: colder),
            # measured on the default set: after the first cycle's steering they overshoot to
            # the warm side a little more often than to the cold
            target[2] -= d.early_turn_K
        self._last_turn = turn
        asked = self._asked(i, target)
        if d.model_step and i < d.model_cycles:
            aimed = error[1:].copy()
            if i == d.early_cycles and math.isfinite(aimed[1]):
                # the first update after the warm aims: their share of the error is sure, the
                # rest is partly camera noise
                aimed[1] = d.early_turn_K + d.settle_turn_gain * (aimed[1] - d.early_turn_K)
            if i < d.early_cycles:
                aimed[1] -= d.early_turn_K
            modelled = self._model_asked(i, aimed)
            if modelled is not None:
                asked = modelled
        # a running mean of the plans each cycle asks for (deadbeat while the error is large)
        new = np.clip(self.plan + g * (asked - self.plan), d.lower, d.upper)
        new[0] = float(np.clip(d.boost_end(float(new[1])) + self.boost_offset, d.lower[0], new[2]))
        self.plan = new
        if i + 1 < len(self._plans):  # the cycle in progress runs the new plan from here on
            self._plans[i + 1] = new.copy()
        self.history.append(
            {
                "t": self.cycle_starts[i + 1], "cycle": float(i),
                "hold": float(error[1]), "turn": float(error[2]), "gain_ratio": self.gain_ratio,
                "boost_end": float(new[0]), "hold_duty": float(new[1]), "heat_end": float(new[2]),
            }
        )  # fmt: skip


def _probe(
    plant: Plant, design: CurvatureGaitDesign, plan: Array, spec: GaitSpec, cycles: int
) -> tuple[Array, Array]:
    """The errors of a cycle run on ``plan`` after an orbit of the nominal one, and the next's.

    Cycle ``cycles − 2`` runs ``plan``, the others the nominal plan; returns the
    :func:`cycle_errors` of that cycle and of the following (nominal) one.
    """
    k = cycles - 2
    fixed = CurvatureGait(design, learning=False, scripted={k: plan})
    run = simulate_closed_loop(
        plant.scene, fixed, duration=cycles * design.period + 2 * design.slot, spec=spec,
        curvature_sensor=CurvatureSensor(50.0),
    )  # fmt: skip
    starts = fixed.cycle_starts
    now = cycle_errors(_cycle_frames(run, starts[k], design), plan, design)
    after = cycle_errors(_cycle_frames(run, starts[k + 1], design), design.plan, design)
    return now, after


def _orbit(
    plant: Plant, design: CurvatureGaitDesign, plan: Array, spec: GaitSpec, cycles: int
) -> tuple[list[tuple[float, float | None]], Array]:
    """The last cycle of ``plan`` run every cycle on the nominal strip.

    Returns (frames as (phase [s], radius [mm]), the cycle's (min, max) radius [mm]); the
    nominal strip is the harness's true plant of the design scene, watched by an ideal camera
    at 50 frames/s, the run two slots longer than ``cycles`` periods so that the next onset's
    frame closes the last cycle.
    """
    fixed = CurvatureGait(dataclasses.replace(design, plan=plan), learning=False)
    run = simulate_closed_loop(
        plant.scene,
        fixed,
        duration=cycles * design.period + 2 * design.slot,
        spec=spec,
        curvature_sensor=CurvatureSensor(50.0),
    )
    assert run.frames is not None
    last = run.cycles[-1]
    extremes = np.array([last.min_radius_mm, last.max_radius_mm])
    return _cycle_frames(run, last.start, design), extremes


def _solve_plan(
    plant: Plant, design: CurvatureGaitDesign, spec: GaitSpec, aims: Array, cycles: int
) -> Array:
    """Newton on the nominal orbit: min radius, max radius and boost level on their aims.

    ``aims`` = (log min radius, log max radius, boost − hold window level) [log mm, -]; from a
    generic guess, else from the steady hold duty of the small edge's aim, heating to the end.
    """

    def residual(plan: Array) -> Array:
        frames, extremes = _orbit(plant, design, plan, spec, cycles)
        stats = _statistics(frames, plan, design.windows)
        return np.array([math.log(extremes[0]), math.log(extremes[1]), stats[0] - stats[1]]) - aims

    bounds = (np.array([0.1, 0.01, 0.1]), design.lower, design.upper)
    plan, res, last = damped_newton(residual, design.plan, *bounds)
    if plan is None:
        try:
            hold = static_inverse(ModalModel(plant), math.exp(-aims[0]) * 1e3).power_W
        except Infeasible:
            hold = spec.power_max
        guess = design.plan.copy()
        guess[1] = min(max(hold / spec.power_max, 0.05), 0.95)
        guess[2] = design.upper[2]  # heating to the latest end: the orbit's large radius finite
        plan, res, last = damped_newton(residual, guess, *bounds)
    if plan is None:
        why = "; its hold at full power: too short a period for the heater" if last[1] >= 1 else ""
        raise ValueError(f"the curvature gait's nominal plan did not converge ({res}{why})")
    return plan


def design_curvature_gait(
    plant: Plant,
    *,
    spec: GaitSpec | None = None,
    margin: tuple[float, float] = (0.02, 0.015),
    boost_level: float = 0.02,
    gain: float = 0.3,
    cycles: int = 5,
) -> CurvatureGait:
    """Design the camera-run gait on the nominal model.

    Parameters
    ----------
    plant : Plant
        Nominal design plant; its scene is the nominal strip the orbit is recorded on.
    spec : GaitSpec, optional
        The control goal (default: the plant's scene).
    margin : (float, float)
        The nominal orbit's extremes sit this fraction inside the small and the large edge.
    boost_level : float
        The nominal boost ends when the radius is this fraction above the hold's end level
        (measured 0.5–2.5 s after it), so a strip that heats faster does not overshoot [-].
    gain : float
        Floor of the gain schedule, in (0, 1].
    cycles : int
        Cycles of each nominal recording (the last one is the orbit).

    Returns
    -------
    CurvatureGait

    Raises
    ------
    ValueError
        For a gain outside (0, 1], a goal without a band, or a nominal plan that does not
        converge.
    """
    if not 0.0 < gain <= 1.0:
        raise ValueError(f"gain must lie in (0, 1], got {gain!r}")
    resolved = GaitSpec.resolve(plant.scene, spec)
    lo_mm, hi_mm = resolved.require_band()
    period, slot = resolved.period, resolved.slot
    windows = np.array(
        [[0.5, 2.5], [-2.0, 0.0], [period - 0.15, period + 0.15], [period - 1.05, period - 0.05]]
    )
    limit = resolved.temperature_limit - 5.0 if resolved.has_temperature_limit else math.inf
    upper = np.array([period - 2 * slot, 1.0, period - 2 * slot])
    lower = np.array([slot, 0.0, 2 * slot])
    guess = np.array([3.0, 0.55, 0.8 * period])
    design = CurvatureGaitDesign(
        period=period, slot=slot, plan=guess, first_boost_end=guess[0] + 2.0,
        phase=np.array([0.0, period]), temperature=np.zeros(2), static_map=_static_map(plant),
        jacobian=np.eye(3),
        windows=windows, gain=gain, lower=lower, upper=upper, guard_C=limit,
    )  # fmt: skip
    aims = np.array(
        [math.log(lo_mm * (1 + margin[0])), math.log(hi_mm * (1 - margin[1])), boost_level]
    )
    plan = _solve_plan(plant, design, resolved, aims, cycles)
    frames, _ = _orbit(plant, design, plan, resolved, cycles)
    phase = np.array([p for p, _ in frames])
    design = dataclasses.replace(
        design,
        plan=plan,
        phase=phase,
        temperature=np.array(
            [equivalent_temperature(r or _FLAT_MM, *design.static_map) for _, r in frames]
        ),
        orbit_radius=np.array([r or _FLAT_MM for _, r in frames]),
        fine_map=_static_map(plant, 2000),
        cooling_rate=cooling_rate(
            frames, (float(windows[3][0]), float(windows[3][1])), design.static_map
        )
        or math.nan,
    )
    design = _boost_rule(plant, design)
    design = dataclasses.replace(design, first_boost_end=_first_boost(plant, design, resolved))
    design = _first_rise(plant, design, resolved, cycles)
    design = dataclasses.replace(design, ambient=float(plant.scene.environment.ambient))
    jacobian, carry = _jacobian(plant, design, resolved, cycles)
    design = dataclasses.replace(design, jacobian=jacobian, carry=carry)
    design = _model_calibration(plant, design, resolved)
    return CurvatureGait(design)


def _model_calibration(
    plant: Plant, design: CurvatureGaitDesign, spec: GaitSpec
) -> CurvatureGaitDesign:
    """The design with the nominal strip's slow mode and the camera's kelvin per mode kelvin.

    The mode is fitted (:func:`~controllers.curvature_model.fit_slow_mode`) to the first
    cycle's readings of the nominal plan on the nominal strip, as the gait fits a strip's;
    ``model_scale`` is the design's Jacobian over the mode's at the nominal orbit: hold error per
    hold duty, turn error per heating end.
    """
    model = ModalModel(plant)
    power = spec.power_max
    rise = float(model.outputs(model.steady_state(power), power).T_heater[0]) - model.ambient
    guess = (1.0 / float(model.rates[0]), rise)
    fixed = CurvatureGait(design, learning=False)
    # an ideal thermometer: the design must not depend on the scene's noise draw or bias
    span = design.period + design.slot
    run = simulate_closed_loop(plant.scene, fixed, duration=span, spec=spec, sensor=HeaterSensor())
    t, reading = run.t_measured, run.measured
    keep = t <= design.period + 1e-9
    duties = np.array([u for _, u in fixed._duties])
    mode = fit_slow_mode(t[keep], reading[keep] - reading[0], duties, design.slot, guess)
    if mode is None:
        return design
    jac, _ = mode_response(mode, design.plan, design.period, design.slot, design.boost_end)
    scale = np.array([design.jacobian[1, 1] / jac[0, 1], design.jacobian[2, 2] / jac[1, 2]])
    return dataclasses.replace(
        design, slow_mode=mode, model_scale=scale,
        model_boost=boost_response(mode, design.plan, design.period, design.slot),
    )  # fmt: skip


def _jacobian(
    plant: Plant, design: CurvatureGaitDesign, spec: GaitSpec, cycles: int
) -> tuple[Array, Array]:
    """One cycle's response to its plan, and what a turn error carries into the next cycle.

    Central differences of :func:`_probe`: the errors of the perturbed cycle give
    d(errors)/d(plan) (the start state nominal), those of the following nominal cycle per kelvin
    of the perturbed cycle's turn error (the heating end's probe) the carry-over [-].
    """
    steps = np.array([0.2, 0.02, 0.2])
    jac = np.empty((3, 3))
    carry = np.zeros(3)
    for j in range(3):
        outs = []
        for sign in (1.0, -1.0):
            plan = design.plan.copy()
            plan[j] += sign * steps[j]
            plan[0] = design.boost_end(float(plan[1])) if j == 1 else plan[0]
            outs.append(_probe(plant, design, plan, spec, cycles))
        jac[:, j] = (outs[0][0] - outs[1][0]) / (2 * steps[j])
        if j == 2:
            carry = (outs[0][1] - outs[1][1]) / (outs[0][0][2] - outs[1][0][2])
    return jac, carry


def _first_rise(
    plant: Plant, design: CurvatureGaitDesign, spec: GaitSpec, cycles: int
) -> CurvatureGaitDesign:
    """The design with the nominal strip's readings (the thermometer's references).

    ``first_rise``: the mean reading over the first cycle's last 2 s of heating less the
    reading at t = 0; ``hold_reading``: the orbit's mean over the same window; ``turn_reading``:
    its reading at the onset; ``first_curve``: the first cycle's readings at its slot starts.
    """
    fixed = CurvatureGait(design, learning=False)
    run = simulate_closed_loop(plant.scene, fixed, duration=cycles * design.period, spec=spec)
    t, reading = run.t_measured, run.measured
    end = float(design.plan[2])
    first = (t >= end - 2.0 - 1e-9) & (t < end)
    last = (t >= end - 2.0 - 1e-9 + fixed.cycle_starts[-1]) & (t < end + fixed.cycle_starts[-1])
    onset = int(np.argmin(np.abs(t - fixed.cycle_starts[-1])))
    cycle0 = t < design.period - 1e-9
    return dataclasses.replace(
        design,
        first_rise=float(np.mean(reading[first]) - reading[0]),
        hold_reading=float(np.mean(reading[last])),
        turn_reading=float(reading[onset]),
        first_curve_t=t[cycle0].copy(),
        first_curve=reading[cycle0].copy(),
    )


def _first_boost(plant: Plant, design: CurvatureGaitDesign, spec: GaitSpec) -> float:
    """The first cycle's boost end [s]: its boost error on the nominal strip is zero.

    The first cycle starts from the heater-off state, so it needs a longer boost to reach the
    orbit; a secant search on the first cycle's boost error.
    """

    def boost_error(first: float) -> float:
        trial = dataclasses.replace(design, first_boost_end=first)
        fixed = CurvatureGait(trial, learning=False)
        run = simulate_closed_loop(
            plant.scene, fixed, duration=design.period, spec=spec,
            curvature_sensor=CurvatureSensor(50.0),
        )  # fmt: skip
        assert run.frames is not None
        frames = [(float(t), float(r)) for t, _, r in run.frames]
        plan = design.plan.copy()
        plan[0] = first
        return float(cycle_errors(frames, plan, design)[0])

    a, b = design.plan[0], design.plan[0] + 3.0
    fa, fb = boost_error(a), boost_error(b)
    for _ in range(12):
        if abs(fb) < 1e-4 or fb == fa:
            break
        a, b, fa = b, b - fb * (b - a) / (fb - fa), fb
        b = float(min(design.upper[2] - 1.0, max(design.plan[0], b)))
        fb = boost_error(b)
    return float(b)
