"""What :func:`plant.calibrate` returns: the fitted scene, every datum's fit, the diagnostics.

:class:`CalibrationReport` holds the fitted scene (and its TOML-ready dict), one
:class:`ParameterEstimate` per fitted physical value, one :class:`DatumFit` per observation, the
covariance and correlation, the condition number and the warnings;
:meth:`~CalibrationReport.to_text` prints it as tables and :meth:`~CalibrationReport.to_dict` as
JSON.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .jsonable import finite_or_none, jsonable
from .observations import Observation
from .scene import Scene

__all__ = ["CalibrationReport", "DatumFit", "ParameterEstimate"]


@dataclass(frozen=True)
class DatumFit:
    """Fit of one observation.

    Attributes
    ----------
    observation : Observation
    model : float
        Model value at the fitted parameters (unit of the quantity).
    residual : float
        Weighted residual (:func:`plant.calibration_model.weighted_residuals`) [-].
    relative_error : float
        ``model / measured − 1`` [-] (nan when the measured value is 0).
    flagged : bool
        The magnitude of ``residual`` exceeds the report's ``flag_residual``.
    """

    observation: Observation
    model: float
    residual: float
    relative_error: float
    flagged: bool

    @property
    def error(self) -> float:
        """``model − measured`` in the unit of the quantity."""
        return self.model - self.observation.value


@dataclass(frozen=True)
class ParameterEstimate:
    """A fitted physical value.

    Attributes
    ----------
    name : str
        Key path (shrink curves: ``layers.N.shrink_strain.T_onset`` etc.).
    value : float
        Fitted value in the scene's unit.
    start : float
        Start value.
    std_error : float
        Standard error (delta method through the parameterisation); inf if not identifiable,
        nan if there are no degrees of freedom to estimate the noise.
    lower, upper : float
        Bounds of the physical value (±inf if none).
    at_bound : bool
        The internal parameter ended on a bound (the standard error is then not meaningful).
    """

    name: str
    value: float
    start: float
    std_error: float
    lower: float
    upper: float
    at_bound: bool


@dataclass
class CalibrationReport:
    """What :func:`calibrate` found.

    Attributes
    ----------
    scene : Scene
        The fitted scene (validated).
    scene_dict : dict
        The same as a TOML-serialisable dict (:func:`scene_to_dict`).
    parameters : tuple of ParameterEstimate
    covariance, correlation : ndarray
        Of the physical values, in the order of ``parameters``.
    condition_number : float
        Of the Jacobian with unit-norm columns (inf if a parameter has no effect).
    data : tuple of DatumFit
        Residual of every datum.
    success : bool
        ``least_squares`` converged (status > 0).
    status : int
    message : str
        From ``least_squares``.
    cost : float
        ½ Σ r² at the solution (data and penalty residuals; ``info`` splits them).
    nfev : int
        Residual evaluations (Jacobian columns included).
    wall_time : float
        [s].
    warnings : list of str
    info : dict
        Fidelity used, thermal rebuilds, internal solution.
    """

    scene: Scene
    scene_dict: dict[str, Any]
    parameters: tuple[ParameterEstimate, ...]
    covariance: NDArray[np.float64]
    correlation: NDArray[np.float64]
    condition_number: float
    data: tuple[DatumFit, ...]
    success: bool
    status: int
    message: str
    cost: float
    nfev: int
    wall_time: float
    warnings: list[str] = field(default_factory=list)
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def values(self) -> dict[str, float]:
        """Fitted values by name."""
        return {p.name: p.value for p in self.parameters}

    @property
    def std_errors(self) -> dict[str, float]:
        """Standard errors by name."""
        return {p.name: p.std_error for p in self.parameters}

    @property
    def max_relative_error(self) -> float:
        """Largest |model / measured − 1| over the data [-]."""
        return max((abs(d.relative_error) for d in self.data), default=0.0)

    @property
    def fits_data(self) -> bool:
        """Converged and no datum flagged."""
        return self.success and not any(d.flagged for d in self.data)

    def to_text(self) -> str:
        """Human-readable tables: parameters, data, diagnostics, warnings.

        Returns
        -------
        str
            The report, lines joined by newlines.
        """
        lines = [
            f"calibration of scene {self.scene.name!r}: "
            f"{'converged' if self.success else 'FAILED'} (status {self.status}: {self.message})",
            f"cost {self.cost:.6g}, {self.nfev} evaluations, {self.wall_time:.2f} s, "
            f"condition number {self.condition_number:.3g}",
            "",
            f"{'parameter':44s} {'start':>12s} {'fitted':>12s} {'std.err':>10s}  bounds",
        ]
        for p in self.parameters:
            flag = "  AT BOUND" if p.at_bound else ""
            lines.append(
                f"{p.name:44s} {p.start:12.6g} {p.value:12.6g} {p.std_error:10.3g}  "
                f"[{p.lower:.4g}, {p.upper:.4g}]{flag}"
            )
        lines += [
            "",
            f"{'datum':24s} {'quantity':10s} {'time':>7s} {'measured':>11s} {'model':>11s} "
            f"{'rel.err':>9s} {'resid/σ':>8s}",
        ]
        for d in self.data:
            o = d.observation
            when = "steady" if o.time == "steady" else f"{o.time:g}"
            lines.append(
                f"{o.name:24s} {o.quantity:10s} {when:>7s} {o.value:11.5g} {d.model:11.5g} "
                f"{100 * d.relative_error:8.3f}% {d.residual:8.3f}{'  FLAG' if d.flagged else ''}"
            )
        if self.parameters and self.correlation.size > 1:
            lines += ["", "correlation:"]
            for i, p in enumerate(self.parameters):
                row = " ".join(f"{c:6.2f}" for c in self.correlation[i])
                lines.append(f"  {p.name.split('.')[-1]:14s} {row}")
        if self.warnings:
            lines += ["", "warnings:"] + [f"  - {w}" for w in self.warnings]
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable summary (non-finite numbers become ``None``).

        Returns
        -------
        dict
            ``success``, ``status``, ``message``, ``cost`` [-], ``nfev``, ``wall_time_s`` [s],
            ``condition_number``, ``parameters`` and ``data`` (values in their units), and
            further keys.
        """
        num = finite_or_none
        return {
            "success": self.success,
            "status": self.status,
            "message": self.message,
            "cost": num(self.cost),
            "nfev": self.nfev,
            "wall_time_s": self.wall_time,
            "condition_number": num(self.condition_number),
            "parameters": [
                {
                    "name": p.name,
                    "value": num(p.value),
                    "start": num(p.start),
                    "std_error": num(p.std_error),
                    "at_bound": p.at_bound,
                }
                for p in self.parameters
            ],
            "data": [
                {
                    "label": d.observation.name,
                    "quantity": d.observation.quantity,
                    "time": d.observation.time,
                    "measured": d.observation.value,
                    "model": num(d.model),
                    "relative_error": num(d.relative_error),
                    "residual": num(d.residual),
                    "flagged": d.flagged,
                }
                for d in self.data
            ],
            "warnings": list(self.warnings),
            "scene": jsonable(self.scene_dict),
        }
