"""The discrete PI loop of the PI gait: loop-shape design with python-control and anti-windup.

:func:`design_pi` places the crossover and phase margin of a discrete PI on the sampled thermal
plant (power → heater-plane temperature, ZOH at the control slot) and verifies both with
``control.stability_margins`` (the gain margin from the phase crossovers at ω > 0,
:func:`discrete_gain_margin`).  :class:`PIController` adds back-calculation anti-windup against
0 … P_max and setpoint weighting.  Re-exported by :mod:`controllers.pi`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq

from plant import Plant
from plant.export import to_statespace

__all__ = ["PIController", "PIGains", "PISpec", "design_pi", "discrete_gain_margin"]


@dataclass(frozen=True)
class PISpec:
    """Loop-shape targets for :func:`design_pi`.

    Attributes
    ----------
    crossover : float
        Gain-crossover frequency [rad/s].
    phase_margin : float
        [deg].
    sample_time : float
        Control slot [s].
    """

    crossover: float = 1.0
    phase_margin: float = 60.0
    sample_time: float = 0.5


@dataclass(frozen=True)
class PIGains:
    """A discrete PI u = kp·e + Σ ki·Ts·e and its verified margins.

    Attributes
    ----------
    kp : float
        [W/K].
    ki : float
        [W/(K s)].
    sample_time : float
        [s].
    gain_margin : float
        [-] (inf if the phase never crosses −180° at 0 < ω ≤ π/Ts); see
        :func:`discrete_gain_margin`.
    phase_margin : float
        [deg].
    crossover : float
        Measured gain-crossover frequency [rad/s].
    """

    kp: float
    ki: float
    sample_time: float
    gain_margin: float
    phase_margin: float
    crossover: float


def discrete_gain_margin(
    response: Callable[[NDArray[np.complex128]], Any], sample_time: float, points: int = 4000
) -> float:
    """Gain margin [-] of a discrete loop from its phase crossovers at 0 < ω ≤ π/Ts.

    ``control.stability_margins`` counts a phase crossing at ω = 0 for a type-1 discrete loop
    (a PI on a sampled plant) and reports a near-zero margin; this looks only at ω > 0: the
    loop's response L(e^{jωTs}) on a log-spaced grid of ``points`` frequencies from
    1e-6·π/Ts to the Nyquist frequency π/Ts, each sign change of Im L with Re L < 0 refined by
    a root search, plus the Nyquist frequency itself (where L is real).

    Parameters
    ----------
    response : callable
        L(z) for an array of complex z (a python-control discrete system is such a callable).
    sample_time : float
        Ts [s].
    points : int
        Frequency grid size [-].

    Returns
    -------
    float
        min over the crossovers of 1/abs(L) [-]; inf if the phase never reaches −180°.
    """
    nyquist = math.pi / sample_time

    def loop(w: NDArray[np.float64]) -> NDArray[np.complex128]:
        out = np.asarray(response(np.exp(1j * w * sample_time)), dtype=complex)
        return out.reshape(w.shape)

    def imag(w: float) -> float:
        return float(loop(np.array([w]))[0].imag)

    w = np.logspace(math.log10(nyquist) - 6.0, math.log10(nyquist), points)
    val = loop(w)
    gains = []
    # the grid without its Nyquist end, where Im L = 0 up to rounding
    im, re = val.imag[:-1], val.real[:-1]
    for i in np.nonzero((np.sign(im[:-1]) != np.sign(im[1:])) & (re[:-1] + re[1:] < 0))[0]:
        root = brentq(imag, w[i], w[i + 1], xtol=1e-12 * w[i + 1])
        gains.append(abs(complex(loop(np.array([root]))[0])))
    if val[-1].real < 0:
        gains.append(abs(val[-1].real))
    return 1.0 / max(gains) if gains else math.inf


def design_pi(plant: Plant, spec: PISpec | None = None) -> PIGains:
    """PI gains meeting a crossover and phase margin on the sampled thermal plant.

    Parameters
    ----------
    plant : Plant
        Nominal plant; the loop is power [W] → heater-plane temperature [K].
    spec : PISpec

    Returns
    -------
    PIGains

    Raises
    ------
    ValueError
        If the specification needs a negative gain (crossover beyond what a PI can reach with
        that margin) or the verified margins miss the targets by more than 2°/5 %.
    """
    import control

    spec = spec or PISpec()
    ts = spec.sample_time
    g = control.c2d(to_statespace(plant, outputs=["T_heater"]), ts, "zoh")
    w = spec.crossover
    z = np.exp(1j * w * ts)
    g_w = complex(np.squeeze(g(z)))
    # C(z) = kp + ki·Ts·z/(z − 1) must equal e^{j(φm − π)} / G at the crossover
    target = np.exp(1j * (math.radians(spec.phase_margin) - math.pi)) / g_w
    integ = ts * z / (z - 1)
    # target = kp + ki·integ, with kp, ki real: two real equations
    m = np.array([[1.0, integ.real], [0.0, integ.imag]])
    kp, ki = np.linalg.solve(m, np.array([target.real, target.imag]))
    if not (kp > 0 and ki > 0):
        raise ValueError(
            f"crossover {w:g} rad/s with {spec.phase_margin:g}° margin needs kp={kp:.3g}, "
            f"ki={ki:.3g}; choose a lower crossover or margin"
        )
    c = control.tf([kp + ki * ts, -kp], [1.0, -1.0], ts)
    _, pm, _, _, wgc, _ = control.stability_margins(c * g)
    # python-control's gain margin sees the integrator's phase at ω = 0; ours does not
    gm = discrete_gain_margin(c * g, ts)
    if abs(float(pm) - spec.phase_margin) > 2.0 or abs(float(wgc) / w - 1.0) > 0.05:
        raise ValueError(
            f"verified margins (pm {float(pm):.1f}°, crossover {float(wgc):.3g} rad/s) miss the "
            f"specification ({spec.phase_margin:g}°, {w:g} rad/s)"
        )
    return PIGains(float(kp), float(ki), ts, gm, float(pm), float(wgc))


@dataclass
class PIController:
    """Discrete PI with back-calculation anti-windup and setpoint weighting.

    u = u_ff + kp·(β·r − y) + I,  clipped to [u_min, u_max];
    I ← I + ki·Ts·(r − y) + (Ts / T_t)·(u − v), where v is the unclipped output.

    Attributes
    ----------
    gains : PIGains
    u_min, u_max : float
        Actuator limits [W].
    setpoint_weight : float
        β ∈ [0, 1]: 1 is a plain PI, smaller values cut the overshoot after set-point steps.
    tracking_time : float or None
        T_t [s]; default kp/ki (the integral time).
    """

    gains: PIGains
    u_min: float
    u_max: float
    setpoint_weight: float = 0.5
    tracking_time: float | None = None
    integral: float = 0.0

    def reset(self, integral: float = 0.0) -> None:
        """Set the integrator state [W].

        Parameters
        ----------
        integral : float
            Integrator state [W].
        """
        self.integral = integral

    def update(self, reference: float, measurement: float, feedforward: float = 0.0) -> float:
        """One sample: the saturated actuator command [W].

        Parameters
        ----------
        reference : float
            Setpoint [°C].
        measurement : float
            Reading [°C].
        feedforward : float
            Feedforward power [W].

        Returns
        -------
        float
            The command [W], clipped to [u_min, u_max].
        """
        g = self.gains
        error = reference - measurement
        v = feedforward + g.kp * (self.setpoint_weight * reference - measurement) + self.integral
        u = min(self.u_max, max(self.u_min, v))
        t_t = self.tracking_time or g.kp / g.ki
        self.integral += g.ki * g.sample_time * error + g.sample_time / t_t * (u - v)
        return u
