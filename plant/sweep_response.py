"""Steady state and response time of many scenes at once, under constant heating from ambient.

For u = 1 from t = 0 the modal plant with static correction (:meth:`plant.Plant.build`) gives,
at a node z and any t > 0,

    T(z, t) = T_amb + P · [θ(z)/A − Σₙ Zₙ(z) Zₙ(z_h) e^{−μₙ t} / (A μₙ)],

θ the exact steady rise per unit flux; at t = 0 the feedthrough takes the input's left limit, so
T = T_amb there.  :func:`response_times` finds when the curvature of this profile first reaches
a fraction of its steady value the way :func:`plant.response_time` does — the first sample of
the same uniform scan (4001 samples up to 40 slowest time constants) at or above the target,
then the root between it and the sample before — but for all scenes together: the scan runs in
growing blocks and each scene leaves it at its first hit, so a scene costs about as many samples
as its crossing needs, and the roots are refined by one vectorised Illinois iteration
(:func:`plant.bracketed_roots.refine_roots`) to full precision.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .bracketed_roots import refine_roots
from .sweep_curvature import NodeCurvature

__all__ = ["HeatingResponse", "response_times"]

# The scan of plant.response_time: 4000 intervals up to 40 slowest time constants
SCAN_INTERVALS = 4000
SCAN_DECAYS = 40.0
# Samples per scene in the first scan block, and the largest block
_FIRST_BLOCK = 32
_MAX_BLOCK = 1024
_BLOCK_ELEMENTS = 1 << 20
# e^{-x} for x beyond this is taken as 0 (below 1e-150 of a modal amplitude, as in
# plant.response, and it keeps subnormal numbers out of the arithmetic)
_DECAY_CUTOFF = float(np.log(1e150))
# e^{-40} < 1e-17: a mode decayed this far changes no temperature by more than its rounding
_NEGLIGIBLE = 40.0


@dataclass(frozen=True)
class HeatingResponse:
    """Node temperatures of S scenes heated at constant power from ambient.

    Attributes
    ----------
    rates : ndarray, shape (S, n)
        Decay rates μₙ [1/s], ascending.
    transient : ndarray, shape (S, J, n)
        P Zₙ(z_j) Zₙ(z_h) / (A μₙ): what mode n still lacks at node j at t = 0⁺ [K].
    steady : ndarray, shape (S, J)
        P θ(z_j) / A: the exact steady rise at node j [K].
    ambient : ndarray, shape (S,)
        [°C].
    """

    rates: NDArray[np.float64]
    transient: NDArray[np.float64]
    steady: NDArray[np.float64]
    ambient: NDArray[np.float64]

    def temperatures(self, t: NDArray[np.float64], rows: NDArray[np.intp]) -> NDArray[np.float64]:
        """T [°C] at the nodes of scenes ``rows`` at times ``t`` (shape (len(rows), m)) [s].

        Returns shape (len(rows), m, J).

        Parameters
        ----------
        t : ndarray, shape (len(rows), m)
            Times of each scene [s].
        rows : ndarray of int
            Which scenes.

        Returns
        -------
        ndarray, shape (len(rows), m, J)
            T [°C] at the J nodes.
        """
        rates = self.rates[rows]
        # a mode whose e^{-μ t} is below e^{-40} at every requested time adds less than 1e-17
        # of its amplitude: the modes still alive at the earliest time are summed, the rest not
        earliest = np.min(t, axis=1, initial=np.inf)
        live = int(np.max(np.sum(rates * earliest[:, None] < _NEGLIGIBLE, axis=1), initial=1))
        live = max(live, 1)
        exponent = rates[:, None, :live] * t[:, :, None]  # (r, m, live)
        # beyond the cutoff e^{-x} is below 1e-150 of an amplitude: clipped, no subnormals
        np.minimum(exponent, _DECAY_CUTOFF, out=exponent)
        decay = np.exp(np.negative(exponent, out=exponent), out=exponent)
        transient = self.transient[rows, :, :live]  # (r, J, live)
        if live == 1:
            lacking = decay * transient[:, None, :, 0]
        else:
            lacking = np.einsum("rml,rjl->rmj", decay, transient)
        level = self.steady[rows] + self.ambient[rows, None]
        temps = np.subtract(level[:, None, :], lacking, out=lacking)
        # at t = 0 the static correction is not applied yet (input's left limit): T = ambient
        start = t <= 0.0
        if np.any(start):
            temps[start] = np.broadcast_to(self.ambient[rows, None], t.shape)[start][:, None]
        return temps


def _scan(
    response: HeatingResponse,
    curvature: NodeCurvature,
    target: NDArray[np.float64],
    step: NDArray[np.float64],
    horizon: NDArray[np.float64],
) -> NDArray[np.int64]:
    """First scan sample k at which abs(curvature) ≥ target, per scene (−1: none, or no target)."""
    first_hit = np.full(target.size, -1, dtype=np.int64)
    pending = np.flatnonzero(target > 0.0)
    k0, width = 0, _FIRST_BLOCK
    while pending.size and k0 <= SCAN_INTERVALS:
        ks = np.arange(k0, min(k0 + width, SCAN_INTERVALS + 1))
        t = ks[None, :] * step[pending, None]
        if ks[-1] == SCAN_INTERVALS:  # np.linspace puts the end point exactly at the horizon
            t[:, -1] = horizon[pending]
        kappa = np.abs(curvature(response.temperatures(t, pending), pending))
        hit = kappa >= target[pending, None]
        found = hit.any(axis=1)
        first_hit[pending[found]] = ks[np.argmax(hit[found], axis=1)]
        pending = pending[~found]
        k0 += ks.size
        # grow the block, but keep a block's (scenes × samples) work array bounded
        width = min(
            2 * width, _MAX_BLOCK, max(_FIRST_BLOCK, _BLOCK_ELEMENTS // max(pending.size, 1))
        )
    return first_hit


def response_times(
    response: HeatingResponse, curvature: NodeCurvature, target: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Time [s] at which abs(curvature) first reaches ``target`` [1/m], per scene.

    Parameters
    ----------
    response : HeatingResponse
        The node temperatures.
    curvature : NodeCurvature
        The curvature map of the same scenes.
    target : ndarray, shape (S,)
        Curvature to reach [1/m]; 0 means there is nothing to respond (result NaN).

    Returns
    -------
    ndarray, shape (S,)
        The first crossing as :func:`plant.response_time` defines it; 0 where the first scan
        sample already reaches it, NaN where no sample of the scan does or the target is 0.
    """
    horizon = SCAN_DECAYS / response.rates[:, 0]
    step = horizon / SCAN_INTERVALS
    first_hit = _scan(response, curvature, target, step, horizon)
    out = np.full(target.size, np.nan)
    out[first_hit == 0] = 0.0
    scenes = np.flatnonzero(first_hit > 0)
    if scenes.size == 0:
        return out
    k = first_hit[scenes]
    lo = (k - 1) * step[scenes]
    hi = np.where(k == SCAN_INTERVALS, horizon[scenes], k * step[scenes])

    def gap(t: NDArray[np.float64], rows: NDArray[np.intp]) -> NDArray[np.float64]:
        which = scenes[rows]
        temps = response.temperatures(t[:, None], which)
        kappa = np.abs(curvature(temps, which))[:, 0]
        return np.asarray(kappa - target[which], dtype=float)

    everything = np.arange(scenes.size)
    out[scenes] = refine_roots(gap, lo, hi, gap(lo, everything), gap(hi, everything))
    return out
