"""Export the plant to python-control: an LTI ``StateSpace`` and a Wiener ``nlsys``.

The state is the vector of modal amplitudes xₙ [K·J^½/m]; the input is heater power [W]
(not the normalised u), so the systems compose with actuator models in watts.  Temperatures from the
``StateSpace`` are *rises above the heater-off steady state* [K] (an LTI system carries no offset;
:func:`output_offsets` gives that state's temperature at each output [°C]: the ambient, or a
linear profile between two face ambients); the ``nlsys`` reports absolute temperatures [°C] and
the curvature [1/m].  A scene's ``[initial]`` state is the vector :func:`initial_condition`
(pass it as ``X0``).

Both accept a built :class:`~plant.model.Plant` or anything :func:`~plant.scene.load_scene`
accepts (a ``Scene``, a bundled name, a TOML path, a dict), built with
:meth:`Plant.build`'s defaults.  python-control is imported inside the functions, so
``import plant`` stays light.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .model import Plant
from .modes import modal_rates
from .scene import Scene

if TYPE_CHECKING:  # pragma: no cover
    import control

__all__ = [
    "STIFF_METHOD",
    "initial_condition",
    "nlsys_response",
    "output_offsets",
    "output_points",
    "to_nlsys",
    "to_statespace",
]

PlantSource = Plant | Scene | str | dict[str, Any]

# The modal rates span decades (the 8th mode decays ~100x faster than the 1st), so an explicit
# RK45 crawls: 37.7 s against 1.9 s with LSODA on a 75 s pulsed gait (measured).
STIFF_METHOD = "LSODA"


def _as_plant(source: PlantSource, n_modes: int | None) -> Plant:
    """A Plant as given, or built from a scene source (``n_modes`` or 8 modes)."""
    if isinstance(source, Plant):
        return _reduced(source, n_modes)
    return Plant.build(source, n_modes=8 if n_modes is None else n_modes)


def _reduced(plant: Plant, n_modes: int | None) -> Plant:
    if n_modes is None or n_modes == plant.n_modes:
        return plant
    if not 1 <= n_modes <= plant.n_modes:
        raise ValueError(f"n_modes must lie in 1..{plant.n_modes}, got {n_modes}")
    return Plant.build(
        plant.scene,
        n_modes=n_modes,
        static_correction=plant.static_correction,
        quadrature_points=plant.quadrature_points,
        basis=plant.basis,
    )


def _output_rows(plant: Plant) -> dict[str, int]:
    """Row of ``plant.z_outputs`` behind each named output (from the plant's layout)."""
    rows = {"T_heater": plant.layout.heater}
    node_rows = range(plant.layout.size)[plant.layout.nodes]
    for i, row in enumerate(node_rows):
        rows[f"T_q{i}"] = row
    return rows


def output_points(plant: Plant) -> dict[str, float]:
    """Heights [m] of the named temperature outputs: ``T_heater`` and ``T_q0``, ``T_q1``, ….

    The ``T_q*`` outputs are the curvature quadrature nodes, bottom to top.

    Parameters
    ----------
    plant : Plant
        The Wiener plant.

    Returns
    -------
    dict of str to float
        Output name -> height above the bottom face [m], in output order.
    """
    return {name: float(plant.z_outputs[row]) for name, row in _output_rows(plant).items()}


def output_offsets(plant: PlantSource, outputs: Sequence[str] | None = None) -> dict[str, float]:
    """Temperature [°C] of the heater-off steady state at each named output.

    The :func:`to_statespace` outputs are rises above these: absolute temperature = offset +
    output.  Equal to the ambient everywhere unless the faces have their own ambients.

    Parameters
    ----------
    plant : Plant, Scene, str or dict
        As in :func:`to_statespace`.
    outputs : sequence of str, optional
        Output names from :func:`output_points` (default: all of them).

    Returns
    -------
    dict of str to float
        Output name -> heater-off temperature [°C].

    Raises
    ------
    ValueError
        Naming an unknown output (and listing the available ones).
    """
    built = _as_plant(plant, None)
    rows_of = _output_rows(built)
    names = list(rows_of) if outputs is None else list(outputs)
    unknown = [n for n in names if n not in rows_of]
    if unknown:
        raise ValueError(f"unknown output(s) {unknown}; available: {list(rows_of)}")
    return {n: float(built.base_temperature[rows_of[n]]) for n in names}


def initial_condition(
    plant: PlantSource,
    n_modes: int | None = None,
    *,
    strictly_proper: bool = False,
    dc_match: bool = True,
) -> NDArray[np.float64]:
    """The scene's initial state as the ``X0`` of :func:`to_statespace` / :func:`to_nlsys`.

    Parameters
    ----------
    plant : Plant, Scene, str or dict
        As in :func:`to_statespace`.
    n_modes, strictly_proper, dc_match
        As given to :func:`to_statespace` (they fix the states).

    Returns
    -------
    ndarray
        The modal amplitudes at t = 0 (:attr:`plant.Plant.initial_state`: the projection of the
        scene's ``[initial]`` on the kept modes, zeros without one) and, strictly proper and
        DC-matched, ``x_residual`` = the power just before t = 0 [W] (the lagged power state
        of :func:`to_statespace`; nonzero only on an orbit that ends heated).  What the kept
        modes miss of the initial profile decays at the first dropped rate μ_{N+1}; the
        ``Plant`` keeps it, the exported systems do not.
    """
    reduced = _as_plant(plant, n_modes)
    x0 = np.array(reduced.initial_state, dtype=float)
    if strictly_proper and dc_match:
        x0 = np.append(x0, reduced.input_before * reduced.scene.heater.power)
    return x0


def _matrices(
    plant: Plant, names: Sequence[str]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    rows_of = _output_rows(plant)
    unknown = [n for n in names if n not in rows_of]
    if unknown:
        raise ValueError(f"unknown output(s) {unknown}; available: {list(rows_of)}")
    rows = [rows_of[n] for n in names]
    a = -np.diag(plant.basis.rates)
    b = plant.gain_per_watt[:, None]  # per watt
    c = plant.output_matrix[rows]
    d = plant.feedthrough_per_watt[rows][:, None]
    return a, b, c, d


def _residual_lag(plant: Plant, a: Any, b: Any, c: Any, d: Any) -> tuple[Any, Any, Any, Any]:
    """Move the feedthrough ``d`` into one extra state at the first dropped mode's rate.

    The static correction stands for the dropped modes' steady response; a first-order lag at
    the slowest dropped rate μ_{n+1} keeps that steady response (the DC gain is unchanged) and
    makes the system strictly proper.
    """
    rate = float(modal_rates(plant.basis.stack, plant.n_modes + 1)[-1])
    n = a.shape[0]
    a2 = np.zeros((n + 1, n + 1))
    a2[:n, :n] = a
    a2[n, n] = -rate
    b2 = np.vstack([b, [[rate]]])
    c2 = np.hstack([c, d])
    return a2, b2, c2, np.zeros_like(d)


def to_statespace(
    plant: PlantSource,
    n_modes: int | None = None,
    outputs: Sequence[str] | None = None,
    name: str = "thermal",
    *,
    strictly_proper: bool = False,
    dc_match: bool = True,
) -> control.StateSpace:
    """The linear thermal plant as a ``control.StateSpace``.

    Parameters
    ----------
    plant : Plant, Scene, str or dict
        The Wiener plant (its modes, static correction and quadrature nodes are used), or a
        scene source, built with ``n_modes`` (default 8) modes and the static correction.
    n_modes : int, optional
        Keep only the first modes; with the plant's static correction on, the dropped modes'
        steady response stays as a feedthrough, so the DC gain is unchanged (DC-matched reduction).
    outputs : sequence of str, optional
        Output names from :func:`output_points` (default: all of them).
    name : str
        System name for ``control.interconnect``.
    strictly_proper : bool
        No feedthrough (D = 0), so a controller with its own feedthrough (a PI) closes around
        it in ``control.interconnect`` without an algebraic loop.  With ``dc_match`` (default)
        the static correction becomes one extra state ``x_residual``, a first-order lag at the
        first dropped mode's rate μ_{n+1} [1/s]: the DC gain is unchanged and the response
        differs from the exact one only over ~1/μ_{n+1} after each power step.
    dc_match : bool
        Only with ``strictly_proper``: False drops the static correction instead (n states, the
        modal truncation itself), so every steady temperature rise falls short by
        ``plant.feedthrough_per_watt`` [K/W] times the power [W]; at 8 modes on gait-default
        that is 0.12 of 263 K/W at the heater, 0.05 % (:func:`output_points` names the rows).

    Returns
    -------
    control.StateSpace
        Input ``power`` [W]; outputs ``T_heater``, ``T_q0``, … as temperature rises [K] above
        the heater-off steady state (:func:`output_offsets`; the ambient unless the faces have
        their own ambients); start it from :func:`initial_condition`; states ``x0``, ``x1``, …
        (modal amplitudes) and, strictly proper and DC-matched, ``x_residual`` [W]: the power
        lagged at μ_{n+1} (``dx/dt = μ_{n+1} (power − x)``), which enters each output through
        ``plant.feedthrough_per_watt`` [K/W]; :func:`initial_condition` starts it at the power
        just before t = 0.
    """
    import control

    reduced = _as_plant(plant, n_modes)
    names = list(output_points(reduced)) if outputs is None else list(outputs)
    a, b, c, d = _matrices(reduced, names)
    states = [f"x{i}" for i in range(reduced.n_modes)]
    if strictly_proper and dc_match:
        a, b, c, d = _residual_lag(reduced, a, b, c, d)
        states.append("x_residual")
    elif strictly_proper:
        d = np.zeros_like(d)
    return control.ss(a, b, c, d, inputs=["power"], outputs=names, states=states, name=name)


def to_nlsys(
    plant: PlantSource, n_modes: int | None = None, name: str = "lce"
) -> control.NonlinearIOSystem:
    """The Wiener plant (modal dynamics, then the curvature map) as a ``control.nlsys``.

    Parameters
    ----------
    plant : Plant, Scene, str or dict
        As in :func:`to_statespace`.
    n_modes : int, optional
        As in :func:`to_statespace`.
    name : str
        System name.

    Returns
    -------
    control.NonlinearIOSystem
        Input ``power`` [W]; outputs ``T_heater`` [°C] and ``curvature`` [1/m] (absolute: the
        heater-off steady state, :func:`output_offsets`, is added); works in
        ``control.interconnect`` and ``control.input_output_response`` (``X0`` from
        :func:`initial_condition` starts it from the scene's ``[initial]``).

    Notes
    -----
    The system is stiff (its modal rates span decades): simulate it with a stiff integrator,
    ``control.input_output_response(sys, t, u, solve_ivp_method="LSODA")`` (or ``"BDF"``,
    ``"Radau"``), or with :func:`nlsys_response`, which does that by default.  python-control's
    default RK45 took 37.7 s where LSODA took 1.9 s on a 75 s pulsed gait.
    """
    import control

    reduced = _as_plant(plant, n_modes)
    names = list(output_points(reduced))
    a, b, c, d = _matrices(reduced, names)
    rates = -np.diag(a)
    gain = b[:, 0]
    rows_of = _output_rows(reduced)
    offsets = reduced.base_temperature[[rows_of[n] for n in names]]
    cmap = reduced.curvature

    def update(t: float, x: NDArray[np.float64], u: NDArray[np.float64], params: Any) -> Any:
        return -rates * x + gain * float(u[0])

    def output(t: float, x: NDArray[np.float64], u: NDArray[np.float64], params: Any) -> Any:
        temps = c @ x + d[:, 0] * float(u[0]) + offsets
        kappa = float(cmap(temps[1:])) if temps.size > 1 else 0.0
        return np.array([temps[0], kappa])

    return control.nlsys(
        update,
        output,
        inputs=["power"],
        outputs=["T_heater", "curvature"],
        states=[f"x{i}" for i in range(reduced.n_modes)],
        name=name,
    )


def nlsys_response(
    sys: control.InputOutputSystem,
    t: Any,
    u: Any,
    *,
    solve_ivp_method: str = STIFF_METHOD,
    **kwargs: Any,
) -> control.TimeResponseData:
    """``control.input_output_response`` with a stiff integrator by default.

    Parameters
    ----------
    sys : control.InputOutputSystem
        E.g. :func:`to_nlsys`, alone or interconnected.
    t : array_like
        Output times [s].
    u : array_like
        Input (power [W] for :func:`to_nlsys`), one value per time or per input and time.
    solve_ivp_method : str
        :func:`scipy.integrate.solve_ivp` method; :data:`STIFF_METHOD` (``"LSODA"``) by default.
    **kwargs
        Passed on (``X0``, ``params``, ``solve_ivp_kwargs``, …).

    Returns
    -------
    control.TimeResponseData
    """
    import control

    run: Callable[..., control.TimeResponseData] = control.input_output_response
    return run(sys, t, u, solve_ivp_method=solve_ivp_method, **kwargs)
