"""Export the plant to python-control: an LTI ``StateSpace`` and a Wiener ``nlsys``.

The state is the vector of modal amplitudes xₙ [K·J^½/m]; the input is heater power [W]
(not the normalised u), so the systems compose with actuator models in watts.  Temperatures from the
``StateSpace`` are *rises above ambient* [K] (an LTI system carries no offset); the ``nlsys``
reports absolute temperatures [°C] and the curvature [1/m].

python-control is imported inside the functions, so ``import plant`` stays light.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .model import Plant

if TYPE_CHECKING:  # pragma: no cover
    import control

__all__ = ["output_points", "to_nlsys", "to_statespace"]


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
    """
    return {name: float(plant.z_outputs[row]) for name, row in _output_rows(plant).items()}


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


def to_statespace(
    plant: Plant,
    n_modes: int | None = None,
    outputs: Sequence[str] | None = None,
    name: str = "thermal",
) -> control.StateSpace:
    """The linear thermal plant as a ``control.StateSpace``.

    Parameters
    ----------
    plant : Plant
        The Wiener plant (its modes, static correction and quadrature nodes are used).
    n_modes : int, optional
        Keep only the first modes; with the plant's static correction on, the dropped modes'
        steady response stays as a feedthrough, so the DC gain is unchanged (DC-matched reduction).
    outputs : sequence of str, optional
        Output names from :func:`output_points` (default: all of them).
    name : str
        System name for ``control.interconnect``.

    Returns
    -------
    control.StateSpace
        Input ``power`` [W]; outputs ``T_heater``, ``T_q0``, … as temperature rises above ambient
        [K]; states ``x0``, ``x1``, … (modal amplitudes).
    """
    import control

    reduced = _reduced(plant, n_modes)
    names = list(output_points(reduced)) if outputs is None else list(outputs)
    a, b, c, d = _matrices(reduced, names)
    return control.ss(
        a,
        b,
        c,
        d,
        inputs=["power"],
        outputs=names,
        states=[f"x{i}" for i in range(reduced.n_modes)],
        name=name,
    )


def to_nlsys(
    plant: Plant, n_modes: int | None = None, name: str = "lce"
) -> control.NonlinearIOSystem:
    """The Wiener plant (modal dynamics, then the curvature map) as a ``control.nlsys``.

    Parameters
    ----------
    plant : Plant
    n_modes : int, optional
        As in :func:`to_statespace`.
    name : str
        System name.

    Returns
    -------
    control.NonlinearIOSystem
        Input ``power`` [W]; outputs ``T_heater`` [°C] and ``curvature`` [1/m]; works in
        ``control.interconnect`` and ``control.input_output_response``.
    """
    import control

    reduced = _reduced(plant, n_modes)
    names = list(output_points(reduced))
    a, b, c, d = _matrices(reduced, names)
    rates = -np.diag(a)
    gain = b[:, 0]
    ambient = reduced.scene.environment.ambient
    cmap = reduced.curvature

    def update(t: float, x: NDArray[np.float64], u: NDArray[np.float64], params: Any) -> Any:
        return -rates * x + gain * float(u[0])

    def output(t: float, x: NDArray[np.float64], u: NDArray[np.float64], params: Any) -> Any:
        temps = c @ x + d[:, 0] * float(u[0]) + ambient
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
