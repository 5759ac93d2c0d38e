"""The modal plant in the form controllers use: power in watts, exact segment stepping.

:class:`ModalModel` is a thin wrapper around a :class:`plant.Plant`: the modal rates, the input
gain per watt, the output rows (in the groups of ``plant.layout``) and the static-correction
feedthrough per watt, all taken from the plant, which computes them once.  Everything is exact
for piecewise-constant power.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from plant import Plant

__all__ = ["ModalModel", "Outputs"]

# durations whose transitions a ModalModel keeps (more distinct ones: the cache starts over)
_DECAY_CACHE = 512


def _row_block(c: NDArray[np.float64], row: int) -> tuple[NDArray[np.float64], int]:
    """The rows of ``c`` a BLAS matrix-vector product sums together with ``row``, and its index.

    OpenBLAS's gemv sums a row's products in one order inside its blocks of four rows and in
    another for the remainder: one row taken alone (a dot product) would differ in the last bit
    from the same row of the full product ``c @ x``; its block gives it bit for bit.
    """
    blocks = c.shape[0] - c.shape[0] % 4
    first = row - row % 4 if row < blocks else blocks
    return np.ascontiguousarray(c[first : min(first + 4, c.shape[0])]), row - first


@dataclass(frozen=True)
class Outputs:
    """Heater-plane temperature [°C], maximum temperature [°C] and curvature [1/m]."""

    T_heater: NDArray[np.float64]
    T_max: NDArray[np.float64]
    curvature: NDArray[np.float64]


class ModalModel:
    """Exact stepping of the modal plant with heater power [W] as input.

    Parameters
    ----------
    plant : Plant
        The Wiener plant (its modes, static correction and curvature quadrature are used).
    """

    def __init__(self, plant: Plant) -> None:
        self.plant = plant
        self.rates: NDArray[np.float64] = plant.basis.rates
        self.gain_per_watt: NDArray[np.float64] = plant.gain_per_watt
        self.c: NDArray[np.float64] = plant.output_matrix
        self.d: NDArray[np.float64] = plant.feedthrough_per_watt
        self.ambient = float(plant.scene.environment.ambient)
        base = plant.base_temperature
        # the heater-off state per output row (two face ambients make it linear in z)
        self.base_temperature: NDArray[np.float64] = (
            base if base.size == self.c.shape[0] else np.full(self.c.shape[0], self.ambient)
        )
        self.layout = plant.layout
        self.cmap = plant.curvature
        # e^(−μ·duration) by duration: a gait repeats a few slot and PWM lengths thousands of times
        self._decays: dict[float, NDArray[np.float64]] = {}
        self._neg_rates: NDArray[np.float64] = -self.rates
        # the equilibrium state by power (off, full power and the hold duties recur)
        self._equilibria: dict[float, NDArray[np.float64]] = {}
        # the heater row's BLAS block (heater_at), its feedthrough [K/W] and rest [°C]
        heater = self.layout.heater
        self._heater_block, self._heater_index = _row_block(self.c, heater)
        self._heater_d = float(self.d[heater])
        self._heater_base = float(self.base_temperature[heater])

    @property
    def n_profile(self) -> int:
        """Profile points searched for ``T_max`` (besides the heater plane)."""
        return self.layout.n_profile

    @property
    def n_states(self) -> int:
        """Number of modal states."""
        return int(self.rates.size)

    def decay(self, duration: float) -> NDArray[np.float64]:
        """Diagonal of the state transition over ``duration`` [s]: e^(−μ·duration) per mode.

        Parameters
        ----------
        duration : float
            Time [s].

        Returns
        -------
        ndarray
            e^(−μₙ·duration) per mode [-] (read-only: it is shared between calls).
        """
        decay = self._decays.get(duration)
        if decay is None:
            decay = self._new_decay(duration)
        decay.setflags(write=False)  # handed out: read-only (advance's own use never writes)
        return decay

    def _new_decay(self, duration: float) -> NDArray[np.float64]:
        """e^(−μ·duration), computed and kept (the cache starts over when full)."""
        if len(self._decays) >= _DECAY_CACHE:
            self._decays.clear()
        decay = self._neg_rates * duration
        np.exp(decay, out=decay)  # in place: one array, the same values
        self._decays[duration] = decay
        return decay

    @property
    def initial_state(self) -> NDArray[np.float64]:
        """Modal state at t = 0 of the design scene (its ``[initial]`` table; zeros without).

        The estimators start here: a strip known to start warm (e.g. at 40 °C) is otherwise
        read as a sensor offset, which a low offset gain unlearns only over many cycles.
        """
        start = np.asarray(self.plant.initial_state, dtype=float)
        return start.copy() if start.size == self.n_states else np.zeros(self.n_states)

    @property
    def heater_output(self) -> tuple[NDArray[np.float64], float]:
        """The heater plane's row of the output matrix [K per state] and feedthrough [K/W]."""
        row = self.layout.heater
        return self.c[row], float(self.d[row])

    def advance(self, x: NDArray[np.float64], duration: float, power: float) -> NDArray[np.float64]:
        """State after ``duration`` [s] at constant ``power`` [W] (exact).

        Parameters
        ----------
        x : ndarray
            Modal state.
        duration : float
            Time [s].
        power : float
            Heater power [W].

        Returns
        -------
        ndarray
            The modal state after ``duration``.
        """
        decays = self._decays
        decay = decays.get(duration)
        if decay is None:  # _new_decay, inlined: a PWM slot's two lengths are new every slot
            if len(decays) >= _DECAY_CACHE:
                decays.clear()
            decay = self._neg_rates * duration
            np.exp(decay, out=decay)
            decays[duration] = decay
        if power == 0.0:
            # the equilibrium is zero: (x − 0)·decay + 0 is x·decay (but for the sign of a zero)
            return x * decay
        equilibrium = self._equilibria.get(power)
        if equilibrium is None:
            if len(self._equilibria) >= _DECAY_CACHE:
                self._equilibria.clear()
            equilibrium = self.gain_per_watt * power / self.rates
            equilibrium.setflags(write=False)
            self._equilibria[power] = equilibrium
        # equilibrium + (x − equilibrium)·decay in one new array (the same values)
        out = x - equilibrium
        out *= decay
        out += equilibrium
        return out

    def advance_mode(self, value: float, mode: int, duration: float, power: float) -> float:
        """One mode of :meth:`advance`: ``advance(x, duration, power)[mode]`` for x[mode] = value.

        Bit for bit that element, without advancing the other modes.

        Parameters
        ----------
        value : float
            The mode's amplitude at the start.
        mode : int
            Its index [-].
        duration : float
            Time [s].
        power : float
            Heater power [W].

        Returns
        -------
        float
            The mode's amplitude after ``duration``.
        """
        decay = self._decays.get(duration)
        rate = float(np.exp(self._neg_rates[mode] * duration)) if decay is None else decay[mode]
        if power == 0.0:
            return float(value * rate)
        equilibrium = self._equilibria.get(power)
        if equilibrium is None:
            steady = float(self.gain_per_watt[mode]) * power / float(self.rates[mode])
        else:
            steady = float(equilibrium[mode])
        return float(steady + (value - steady) * rate)

    def run(
        self, x: NDArray[np.float64], segments: Sequence[tuple[float, float]]
    ) -> NDArray[np.float64]:
        """State after a sequence of (duration [s], power [W]) segments.

        Parameters
        ----------
        x : ndarray
            Modal state at the start.
        segments : sequence of (float, float)
            (duration [s], power [W]) pieces.

        Returns
        -------
        ndarray
            The modal state at the end.
        """
        for duration, power in segments:
            x = self.advance(x, duration, power)
        return x

    def temperatures(
        self, x: NDArray[np.float64], power: float | NDArray[np.float64] = 0.0
    ) -> NDArray[np.float64]:
        """Temperatures [°C] at the plant's output heights for state(s) ``x`` (..., n).

        ``power`` is the input's left limit (feedthrough of the static correction).

        Parameters
        ----------
        x : ndarray
            Modal state(s), shape (n,) or (m, n).
        power : float or ndarray
            Heater power just before [W], per state.

        Returns
        -------
        ndarray, shape (m, rows)
            Temperatures [°C] at the output rows.
        """
        xs = np.atleast_2d(x)
        p = np.broadcast_to(np.asarray(power, dtype=float), xs.shape[:1])
        return xs @ self.c.T + p[:, None] * self.d[None, :] + self.base_temperature

    def heater_at(self, x: NDArray[np.float64], power: float = 0.0) -> float:
        """Heater-plane temperature [°C] of one state: ``heater_temperature(x, power)[0]``.

        Bit for bit that value, without evaluating the other output rows.

        Parameters
        ----------
        x : ndarray, shape (n,)
            Modal state.
        power : float
            Heater power just before [W] (the feedthrough's left limit).

        Returns
        -------
        float
            Heater-plane temperature [°C].
        """
        # ndarray.dot: the same BLAS call as @, without the gufunc's dispatch
        row = float(self._heater_block.dot(x)[self._heater_index])
        return row + power * self._heater_d + self._heater_base

    def temperatures_each(
        self, states: Sequence[NDArray[np.float64]], powers: Sequence[float]
    ) -> NDArray[np.float64]:
        """:meth:`temperatures` of each state with its power, stacked, bit for bit.

        A run records many states; evaluating them together after the run gives what one call
        per state gives: the stacked product is one matrix-vector product per state (a
        matrix-matrix product would sum in another order).

        Parameters
        ----------
        states : sequence of ndarray
            Modal states, each shape (n,).
        powers : sequence of float
            Heater power just before each [W].

        Returns
        -------
        ndarray, shape (len(states), rows)
            Temperatures [°C] at the output rows.
        """
        stacked = np.asarray(states, dtype=float).reshape(len(states), self.n_states, 1)
        products = np.matmul(self.c, stacked)[:, :, 0]
        feedthrough = np.asarray(powers, dtype=float)[:, None] * self.d
        temps: NDArray[np.float64] = products + feedthrough
        temps += self.base_temperature  # in place: a new array's sum is slower
        return temps

    def heater_temperature(
        self, x: NDArray[np.float64], power: float | NDArray[np.float64] = 0.0
    ) -> NDArray[np.float64]:
        """Heater-plane temperature [°C] for state(s) ``x`` (..., n), shape (m,).

        ``power`` [W] is the input's left limit, as in :meth:`temperatures`.

        Parameters
        ----------
        x : ndarray
            Modal state(s), shape (n,) or (m, n).
        power : float or ndarray
            Heater power just before [W].

        Returns
        -------
        ndarray, shape (m,)
            Heater-plane temperature [°C].
        """
        return self.layout.split(self.temperatures(x, power)).heater

    def outputs(self, x: NDArray[np.float64], power: float | NDArray[np.float64] = 0.0) -> Outputs:
        """Heater temperature, maximum temperature and curvature for state(s) ``x``.

        Parameters
        ----------
        x : ndarray
            Modal state(s), shape (n,) or (m, n).
        power : float or ndarray
            Heater power just before [W].

        Returns
        -------
        Outputs
            ``T_heater``, ``T_max`` [°C] and ``curvature`` [1/m], each shape (m,).
        """
        out = self.plant.outputs(self.temperatures(x, power))
        return Outputs(T_heater=out["T_heater"], T_max=out["T_max"], curvature=out["curvature"])

    def steady_state(self, power: float) -> NDArray[np.float64]:
        """Modal state at steady state under constant ``power`` [W].

        Parameters
        ----------
        power : float
            Heater power [W].

        Returns
        -------
        ndarray
            The steady modal state bₙ P / μₙ.
        """
        return self.gain_per_watt * power / self.rates

    def periodic_start(self, segments: Sequence[tuple[float, float]]) -> NDArray[np.float64]:
        """State at the start of the periodic steady state of a repeated segment sequence.

        Parameters
        ----------
        segments : sequence of (float, float)
            (duration [s], power [W]) pieces of one period.

        Returns
        -------
        ndarray
            The modal state at the start of each period on the periodic orbit.
        """
        period = sum(length for length, _ in segments)
        forced = self.run(np.zeros(self.n_states), segments)
        return forced / -np.expm1(-self.rates * period)

    def trajectory(
        self,
        x0: NDArray[np.float64],
        segments: Sequence[tuple[float, float]],
        samples_per_segment: int = 20,
        power_before: float = 0.0,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Sampled states over a segment sequence.

        ``power_before`` is the power just before t = 0 (the left limit there).

        Parameters
        ----------
        x0 : ndarray
            Modal state at t = 0.
        segments : sequence of (float, float)
            (duration [s], power [W]) pieces.
        samples_per_segment : int
            Samples inside each piece (its end included).
        power_before : float
            Heater power just before t = 0 [W].

        Returns
        -------
        t : ndarray
            Sample times [s] from 0 (segment ends included).
        x : ndarray, shape (len(t), n)
            States.
        power_left : ndarray
            Input left limit at each sample [W] (for the feedthrough).
        """
        ts = [0.0]
        xs = [np.asarray(x0, dtype=float)]
        ps = [float(power_before)]
        t0 = 0.0
        x = np.asarray(x0, dtype=float)
        for length, power in segments:
            tau = np.linspace(0.0, length, samples_per_segment + 1)[1:]
            decay = np.exp(-np.outer(tau, self.rates))
            eq = self.gain_per_watt * power / self.rates
            block = eq + (x - eq) * decay
            ts.extend(t0 + tau)
            xs.extend(block)
            ps.extend([power] * tau.size)
            x = block[-1]
            t0 += length
        return np.asarray(ts), np.asarray(xs), np.asarray(ps)
