"""Scene sweeps: many scenes simulated together where their thermal problem is shared.

Scenes that differ only in what the modal basis does not depend on — heater power and schedule,
ambient temperature, the shrink curves and moduli (the static map), the tolerance — share the
eigenvalues and mode shapes.  Their responses are then columns of one linear recursion:
with the union of all scenes' switching instants as common segments, the states of K scenes are
an (n, K) array advanced by the same decay factors, and every output sample is one matrix
product for all scenes at once (:func:`batched_outputs`).  The static curvature map is applied
per scene afterwards.

Each scene keeps its own fidelity choice (:func:`~plant.fidelity.choose_fidelity`, started from
the group's shared basis); a batch is simulated with the largest mode count and quadrature any
member chose, which is at least as accurate for every member, and ``Result.info["sweep"]`` says
what was chosen and what was used.  Grids longer than 4096 samples run scene by scene (with the
shared basis): there the single-scene path's tiled decay tables win.  Measured
(``experiments/bench_sweep.py``, 42 scenes): 1.3–1.4× faster than a loop of
:func:`~plant.simulate` on the 50 ms grid; the per-scene fidelity choice, with its honest error
estimate, is most of what is left.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .curvature import curvature_map
from .drive import schedule_segments
from .fidelity import choose_fidelity
from .ladder import check_one_d
from .model import Plant
from .modes import ModalBasis, ThermalStack, modal_basis
from .response import checked_inputs, lag_integral
from .result import Result
from .scene import Scene, load_scene

__all__ = ["batched_outputs", "simulate_sweep"]

# Bound on the (samples × modes × scenes) work array, in elements (memory stays flat).
_CHUNK_ELEMENTS = 1 << 21
# Modes of the shared basis: the fidelity choice's first candidate pool
_SHARED_POOL = 32
# Longest grid simulated as one batch [samples]; longer grids run scene by scene
_BATCH_MAX_SAMPLES = 4096


def batched_outputs(
    rates: ArrayLike,
    gains: ArrayLike,
    output_matrix: ArrayLike,
    starts: ArrayLike,
    levels: ArrayLike,
    t: ArrayLike,
    feedthrough: ArrayLike | None = None,
    peak_matrix: ArrayLike | None = None,
    peak_feedthrough: ArrayLike | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    """Outputs y = C x + D u(t⁻) of one modal system driven by K inputs at once.

    Parameters
    ----------
    rates, gains : array_like, shape (n,)
        μ [1/s] (> 0) and input gains bₙ per unit input.
    output_matrix : array_like, shape (p, n)
        C: mode shapes at the output points.
    starts : array_like, shape (S,)
        Common segment starts [s]: ``starts[0] == 0``, strictly increasing.
    levels : array_like, shape (S, K)
        Input of each of the K columns on each segment.
    t : array_like, shape (m,)
        Output times [s], ≥ 0.
    feedthrough : array_like, shape (p,), optional
        D per unit input, applied with the input's left limit (as in
        :func:`plant.response.modal_outputs`).
    peak_matrix : array_like, shape (r, n), optional
        Rows of a second output group of which only the largest value per sample is wanted
        (the profile behind ``T_max``); it is never stored whole.
    peak_feedthrough : array_like, shape (r,), optional
        That group's D.

    Returns
    -------
    outputs : ndarray, shape (K, p, m)
        Each column's outputs, time series contiguous; zero initial state.
    peak : ndarray, shape (K, m) or None
        The largest row of the second group per column and sample.
    """
    mu, b, c, d, pk, e, s, u, tt = checked_inputs(
        (rates, gains, output_matrix, feedthrough),
        (peak_matrix, peak_feedthrough),
        (starts, levels),
        t,
        columns=True,
    )
    n, k = mu.size, u.shape[1]
    groups = [(c, d)] + ([] if pk is None else [(pk, e)])
    const, weights = _segment_coefficients(mu, b, s, u, [mat for mat, _ in groups])
    out = np.empty((k, c.shape[0], tt.size))
    peak = None if pk is None else np.empty((k, tt.size))
    ordered = bool(np.all(np.diff(tt) >= 0))
    order = np.arange(tt.size) if ordered else np.argsort(tt, kind="stable")
    ts = tt[order]
    seg = np.searchsorted(s, ts, side="right") - 1
    bounds = np.searchsorted(seg, np.arange(s.size + 1), side="left")
    rows = c.shape[0] + (0 if pk is None else pk.shape[0])
    chunk = max(1, _CHUNK_ELEMENTS // max(k * rows, n, 1))
    for j in range(s.size):
        for lo in range(int(bounds[j]), int(bounds[j + 1]), chunk):
            hi = min(lo + chunk, int(bounds[j + 1]))
            tau = ts[lo:hi] - s[j]
            decay_t = np.exp(-mu[:, None] * tau[None, :])
            # the input's left limit: the previous level exactly at the switch (0 at t = 0)
            before = u[j - 1] if j > 0 else np.zeros(k)
            u_left = np.where(tau[None, :] > 0, u[j][:, None], before[:, None])  # (K, m)
            blocks = []
            for g, (mat, feed) in enumerate(groups):
                block = (weights[g][j].T @ decay_t).reshape(k, mat.shape[0], -1)
                block += const[g][j][:, :, None]
                if feed is not None:
                    block += feed[None, :, None] * u_left[:, None, :]
                blocks.append(block)
            idx = slice(lo, hi) if ordered else order[lo:hi]
            out[:, :, idx] = blocks[0]
            if peak is not None:
                peak[:, idx] = blocks[1].max(axis=1)
    return out, peak


def _segment_coefficients(
    mu: NDArray[np.float64],
    b: NDArray[np.float64],
    s: NDArray[np.float64],
    u: NDArray[np.float64],
    matrices: list[NDArray[np.float64]],
) -> tuple[list[NDArray[np.float64]], list[NDArray[np.float64]]]:
    """Per output group and segment: the constant (S, K, p) and the decaying weights (S, n, K·p).

    Inside segment j, y = C x_eq + Σₙ Cₙ (x_start − x_eq)ₙ e^{−μₙ τ}: one constant and one
    (K·p × n) @ (n × samples) product for all K columns at once.
    """
    n, k = mu.size, u.shape[1]
    # states at the segment starts, (S, n, K): one recursion for every column
    x_start = np.zeros((s.size, n, k))
    if s.size > 1:
        lengths = np.diff(s)
        decay = np.exp(-mu[None, :] * lengths[:, None])
        lag = lag_integral(mu[None, :], lengths[:, None]) * b[None, :]
        for j in range(1, s.size):
            x_start[j] = x_start[j - 1] * decay[j - 1][:, None] + lag[j - 1][:, None] * u[j - 1]
    x_eq = (b / mu)[None, :, None] * u[:, None, :]  # (S, n, K)
    const = [np.einsum("pn,snk->skp", mat, x_eq) for mat in matrices]  # (S, K, p)
    # stored (S, n, K·p) so that weights[g][j].T is Fortran-ordered: BLAS is several times
    # faster on a tall (K·p × n) operand with small n in that layout
    weights = [
        np.einsum("pn,snk->snkp", mat, x_start - x_eq).reshape(s.size, n, k * mat.shape[0])
        for mat in matrices
    ]
    return const, weights


def _thermal_key(scene: Scene) -> tuple[Any, ...]:
    """What the modal basis and the heater's mode gains depend on."""
    env = scene.environment
    layers = tuple(
        (ly.thickness, ly.conductivity, ly.diffusivity, ly.contact_resistance)
        for ly in scene.layers
    )
    return (layers, env.h_bottom, env.h_top, scene.heater.interface)


def _batchable(scene: Scene) -> bool:
    """Whether the batch's shared offset (one ambient) and zero start state are this scene's.

    An ``[initial]`` state or two face ambients need the scene's own :class:`Plant` (its
    initial modal state and per-row heater-off profile); such scenes run alone.
    """
    return scene.initial is None and scene.environment.uniform_ambient


def _levels_on(scene: Scene, union: NDArray[np.float64], duration: float) -> NDArray[np.float64]:
    """The scene's heater flux u·q [W/m²] on each of the union segments."""
    starts, levels = schedule_segments(scene.heater.schedule, duration)
    return levels[np.searchsorted(starts, union, side="right") - 1] * scene.heater.flux


def simulate_sweep(
    scenes: Sequence[Scene | str | dict[str, Any]],
    *,
    times: ArrayLike | None = None,
    progress: Callable[[str], None] | None = None,
) -> list[Result]:
    """Simulate many scenes, batching those whose thermal problem is shared.

    Parameters
    ----------
    scenes : sequence of Scene, str or dict
        Anything :func:`~plant.scene.load_scene` accepts, per scene.
    times : array_like, optional
        Output times [s] for every scene (default: each scene's own grid; scenes are batched
        only with scenes on the same grid).
    progress : callable, optional
        Called with a one-line message per group (e.g. ``print``).

    Returns
    -------
    list of Result
        In the order of ``scenes``.  ``info`` holds the scene's own fidelity choice and
        ``info["sweep"]``: ``group`` (index), ``group_size``, ``chosen_n_modes`` and
        ``chosen_quadrature_points`` (the scene's own choice), ``batched`` (whether it ran in
        a batch or alone: on a grid of more than 4096 samples, or with an ``[initial]`` state or
        two face ambients); ``n_modes`` and
        ``quadrature_points`` are what was used (in a batch the group's largest, alone the
        scene's own choice), ``segments`` in a batch counts the union of the members'
        switching instants, ``wall_time_s`` is the group's time divided by its size.

    Raises
    ------
    ValueError
        If ``scenes`` is empty, or ``times`` is not a non-empty 1-D array.
    SceneError, FileNotFoundError, TypeError
        From :func:`~plant.scene.load_scene` for a member that is not a valid scene.
    """
    loaded = [load_scene(sc) for sc in scenes]
    for sc in loaded:
        check_one_d(sc, "plant.simulate_sweep")
    if not loaded:
        raise ValueError("simulate_sweep: scenes is empty")
    grids = [
        sc.simulation.times if times is None else np.asarray(times, dtype=float) for sc in loaded
    ]
    groups: dict[tuple[Any, ...], list[int]] = {}
    for i, (sc, t) in enumerate(zip(loaded, grids, strict=True)):
        key = (_thermal_key(sc), t.size, t.tobytes(), _batchable(sc))
        groups.setdefault(key, []).append(i)
    results: list[Result | None] = [None] * len(loaded)
    bases: dict[tuple[Any, ...], ModalBasis] = {}
    for g, members in enumerate(groups.values()):
        start = time.perf_counter()
        t = grids[members[0]]
        key = _thermal_key(loaded[members[0]])
        if key not in bases:  # the candidate pool every member's choice starts from
            bases[key] = modal_basis(ThermalStack.from_scene(loaded[members[0]]), _SHARED_POOL)
        choices = [choose_fidelity(loaded[i], t, basis=bases[key]) for i in members]
        info_of = {i: ch.info for i, ch in zip(members, choices, strict=True)}
        # scenes cannot switch the static correction off (only a forced choice does), so every
        # member has it on and the group is one batch
        correction = True
        assert all(bool(ch.info["static_correction"]) for ch in choices)
        idx = members
        n = max(int(info_of[i]["n_modes"]) for i in idx)
        q = max(int(info_of[i]["quadrature_points"]) for i in idx)
        if bases[key].n_modes < n:
            bases[key] = modal_basis(ThermalStack.from_scene(loaded[idx[0]]), n)
        if t.size > _BATCH_MAX_SAMPLES or not _batchable(loaded[idx[0]]):
            # long grids: the single-scene path's tiled decay tables and T_max bound beat
            # one dense batch (measured 0.8× on 42 scenes at 7501 samples), and scenes with their
            # own start state or two ambients need their own plant; keep the basis
            for i in idx:
                chosen = info_of[i]
                own = Plant.build(
                    loaded[i],
                    int(chosen["n_modes"]),
                    correction,
                    int(chosen["quadrature_points"]),
                    basis=bases[key],
                )
                res = own.simulate(times=t)
                res.info.update(chosen)
                res.info["sweep"] = _sweep_info(g, len(idx), chosen, batched=False)
                results[i] = res
        else:
            _simulate_group(
                [loaded[i] for i in idx], t, bases[key], n, correction, q, idx, info_of, g, results
            )
        elapsed = time.perf_counter() - start
        for i in members:
            done = results[i]
            assert done is not None
            done.info["wall_time_s"] = elapsed / len(members)
        if progress is not None:
            progress(f"group {g + 1}/{len(groups)}: {len(members)} scene(s), {elapsed:.3g} s")
    return [r for r in results if r is not None]


def _simulate_group(
    scenes: list[Scene],
    t: NDArray[np.float64],
    basis: ModalBasis,
    n_modes: int,
    correction: bool,
    points: int,
    index: list[int],
    info_of: dict[int, dict[str, Any]],
    group: int,
    results: list[Result | None],
) -> None:
    """Batched response of scenes sharing the basis, then each scene's own static map."""
    # one plant per scene would rebuild the same shapes: build one, and drive it per unit flux
    # (its per-watt matrices times its heater area), each scene's input being u·q [W/m²]
    unit = Plant.build(scenes[0], n_modes, correction, points, basis=basis)
    area = unit.scene.heater.area
    gains = unit.gain_per_watt * area
    feed = unit.feedthrough_per_watt * area if correction else None
    duration = max(float(t.max()) if t.size else 0.0, max(sc.simulation.duration for sc in scenes))
    union = np.unique(
        np.concatenate([schedule_segments(sc.heater.schedule, duration)[0] for sc in scenes])
    )
    levels = np.column_stack([_levels_on(sc, union, duration) for sc in scenes])
    profile, dense = unit.layout.profile, unit.layout.dense
    temps, peak = batched_outputs(
        basis.rates[:n_modes],
        gains,
        unit.output_matrix[dense],
        union,
        levels,
        t,
        feedthrough=None if feed is None else feed[dense],
        peak_matrix=unit.output_matrix[profile],
        peak_feedthrough=None if feed is None else feed[profile],
    )
    assert peak is not None
    for col, (i, sc) in enumerate(zip(index, scenes, strict=True)):
        ambient = sc.environment.ambient
        heater, nodes = unit.layout.split_dense((temps[col] + ambient).T)
        cmap = curvature_map(sc.layers, ambient, points)
        if not np.array_equal(cmap.z, unit.curvature.z):
            # a member with other active layers: its own plant (rare; the basis is still shared)
            own = Plant.build(sc, n_modes, correction, points, basis=basis)
            res = own.simulate(times=t)
        else:
            res = Result(
                t,
                heater.copy(),
                peak[col] + ambient,
                cmap(nodes),
                {"model": "modal", "profile_points": unit.n_profile, "segments": int(union.size)},
            )
        chosen = info_of[i]
        res.info.update(chosen)
        res.info["sweep"] = _sweep_info(group, len(scenes), chosen, batched=True)
        res.info["n_modes"] = n_modes
        res.info["quadrature_points"] = points
        res.info["slowest_time_constant_s"] = float(1.0 / basis.rates[0])
        results[i] = res


def _sweep_info(group: int, size: int, chosen: dict[str, Any], batched: bool) -> dict[str, Any]:
    """``Result.info["sweep"]`` (see :func:`simulate_sweep`)."""
    return {
        "group": group,
        "group_size": size,
        "chosen_n_modes": int(chosen["n_modes"]),
        "chosen_quadrature_points": int(chosen["quadrature_points"]),
        "batched": batched,
    }
