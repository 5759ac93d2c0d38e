"""Calibration: least-squares identification of scene parameters from measured data.

Measured data are :class:`~plant.observations.Observation` s (radius, heater temperature,
profile maximum or curvature at a given time, or at steady state, under any heater schedule).
What is fitted is named by dotted key paths into the scene dict
(:class:`~plant.calibration_parameters.ScalarParameter`, e.g. ``"layers.1.diffusivity"``,
``"environment.h_top"``, ``"heater.power"``; the syntax of :func:`plant.scene.override`) and by a
monotone shrink-curve parameterisation
(:class:`~plant.calibration_parameters.ShrinkCurveParameters`).  :func:`calibrate` runs
:func:`scipy.optimize.least_squares` (trust-region reflective, box bounds) on the exact modal
Wiener model and returns a :class:`~plant.calibration_report.CalibrationReport`: the fitted
scene, the residual of every datum, standard errors and correlations from the Jacobian, the
condition number, and warnings (ill conditioning, parameters on a bound, data that are not
fitted, solver failure).

Residuals are weighted:

- radius: ``ln(R_model / R_measured) / sigma`` (``sigma`` relative, default 1 %),
- temperature: ``(T_model − T_measured) / sigma`` (``sigma`` in K, default 0.5 K),
- curvature: ``(κ_model − κ_measured) / sigma`` (``sigma`` in 1/m, default 1 1/m).

The calibration of the seed paper's preset is :func:`experiments.calibration.paper_calibration`
(docs/paper.md).
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .calibration_model import KAPPA_FLOOR, ObservationModel, weighted_residuals
from .calibration_parameters import (
    Parameter,
    ParameterBlock,
    central_jacobian,
    internal_names,
    make_block,
)
from .calibration_report import CalibrationReport, DatumFit, ParameterEstimate
from .observations import Observation
from .scene import Scene, SceneError, load_scene, scene_to_dict

__all__ = ["calibrate"]

_PENALTY = 1e6  # weighted residual returned for parameter values the scene rejects


@dataclass
class _Problem:
    """The assembled least-squares problem: blocks laid out on one internal vector x."""

    observations: list[Observation]
    base_dict: dict[str, Any]
    blocks: list[ParameterBlock]
    model: ObservationModel
    slices: list[slice] = field(default_factory=list)
    rejected: list[str] = field(default_factory=list)
    n_penalty: int = 0

    def __post_init__(self) -> None:
        pos = 0
        for b in self.blocks:
            self.slices.append(slice(pos, pos + b.size))
            pos += b.size

    @property
    def names(self) -> list[str]:
        """Names of the fitted physical values."""
        return [n for b in self.blocks for n in b.names]

    def stacked(self, attribute: str) -> NDArray[np.float64]:
        """One per-block vector (``x0``, ``lower``, ``upper``, ``scale``) over all blocks."""
        return np.concatenate([getattr(b, attribute) for b in self.blocks])

    def scene_at(self, x: NDArray[np.float64]) -> Scene:
        """The scene at internal values ``x`` (raises :class:`SceneError` if invalid)."""
        data = copy.deepcopy(self.base_dict)
        for b, sl in zip(self.blocks, self.slices, strict=True):
            b.apply(data, x[sl])
        return load_scene(data)

    def penalties(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Prior / tie-break residuals of every block."""
        parts = [b.penalty(x[sl]) for b, sl in zip(self.blocks, self.slices, strict=True)]
        return np.concatenate(parts) if parts else np.zeros(0)

    def residuals(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Weighted data residuals, then the penalties; a rejected scene gives ``_PENALTY``."""
        try:
            scene = self.scene_at(x)
        except SceneError as exc:
            self.rejected.append(str(exc))
            return np.full(len(self.observations) + self.n_penalty, _PENALTY)
        values = self.model.values(scene)
        r = np.concatenate([weighted_residuals(self.observations, values), self.penalties(x)])
        return np.where(np.isfinite(r), r, _PENALTY)


@dataclass
class _Solution:
    """What the solver (or its failure) left: internal solution and Jacobian."""

    x: NDArray[np.float64]
    jac: NDArray[np.float64]
    success: bool
    status: int
    message: str
    nfev: int
    active: NDArray[np.int_]


def _problem(
    scene: Scene | str | Path | Mapping[str, Any],
    observations: Iterable[Observation],
    parameters: Sequence[Parameter | str],
    n_modes: int,
    quadrature_points: int,
) -> _Problem:
    """Check the set-up and assemble the problem (ValueError naming what is wrong)."""
    base = load_scene(scene)
    obs = list(observations)
    if not obs:
        raise ValueError("calibrate: no observations")
    if not parameters:
        raise ValueError("calibrate: no parameters to fit")
    for o in obs:
        if not isinstance(o, Observation):
            raise ValueError(f"calibrate: expected Observation objects, got {o!r}")
    if n_modes < 1 or quadrature_points < 1:
        raise ValueError("calibrate: n_modes and quadrature_points must be >= 1")
    base_dict = scene_to_dict(base, defaults=True)
    blocks = [make_block(p, base_dict) for p in parameters]
    problem = _Problem(obs, base_dict, blocks, ObservationModel(obs, n_modes, quadrature_points))
    names = problem.names
    if len(set(names)) != len(names):
        raise ValueError(f"calibrate: a parameter is named twice in {names!r}")
    x0 = problem.stacked("x0")
    try:
        start_scene = problem.scene_at(x0)
    except SceneError as exc:
        raise ValueError(f"calibrate: the start parameters give an invalid scene: {exc}") from None
    if not np.all(np.isfinite(problem.model.values(start_scene))):
        raise ValueError("calibrate: the model is not finite at the start parameters")
    problem.n_penalty = problem.penalties(x0).size
    return problem


def _solve(problem: _Problem, x_start: NDArray[np.float64], options: dict[str, Any]) -> _Solution:
    """Run ``least_squares``; a raised numerical error becomes a failed :class:`_Solution`."""
    from scipy.optimize import least_squares

    lower, upper = problem.stacked("lower"), problem.stacked("upper")
    n = x_start.size
    try:
        sol = least_squares(
            problem.residuals,
            x_start,
            jac="2-point",
            bounds=(lower, upper),
            method="trf",
            x_scale=problem.stacked("scale"),
            **options,
        )
        x_fit = np.asarray(sol.x, dtype=float)
        # diagnostics from a central-difference Jacobian (O(h²)): the solver's forward
        # differences blur exact degeneracies into a merely large condition number
        jac = central_jacobian(problem.residuals, x_fit, lower, upper)
        return _Solution(
            x_fit,
            jac,
            bool(sol.success),
            int(sol.status),
            str(sol.message),
            int(sol.nfev) + int(sol.njev or 0) * n,
            np.asarray(sol.active_mask, dtype=int),
        )
    except (ValueError, np.linalg.LinAlgError, FloatingPointError) as exc:
        return _Solution(
            x_start,
            np.full((len(problem.observations) + problem.n_penalty, n), np.nan),
            False,
            -1,
            f"least_squares raised {type(exc).__name__}: {exc}",
            0,
            np.zeros(n, dtype=int),
        )


def _conditioning(
    jac: NDArray[np.float64],
    r: NDArray[np.float64],
    blocks: Sequence[ParameterBlock],
    absolute_sigma: bool,
    warn: list[str],
) -> tuple[float, float]:
    """Noise variance s² and the condition number of the column-scaled data Jacobian.

    The conditioning comes from the data rows alone (``r`` holds the data residuals).
    """
    m, n = r.size, jac.shape[1]
    s2 = math.nan
    cond = math.inf
    if not np.all(np.isfinite(jac)):
        return s2, cond
    data_jac = jac[:m]
    col = np.linalg.norm(data_jac, axis=0)
    if np.all(col > 0):
        sv_scaled = np.linalg.svd(data_jac / col, compute_uv=False)
        full_rank = sv_scaled.size == n and sv_scaled[-1] > 0
        cond = float(sv_scaled[0] / sv_scaled[-1]) if full_rank else math.inf
    else:
        dead = [nm for nm, c in zip(internal_names(blocks), col, strict=True) if c == 0]
        warn.append(f"the data do not depend on {', '.join(dead)} (zero Jacobian column)")
    if absolute_sigma:
        s2 = 1.0
    elif m > n:
        s2 = float(r @ r) / (m - n)
    else:
        warn.append(
            f"{m} data for {n} parameters: no degrees of freedom to estimate the noise; "
            "standard errors need absolute_sigma=True (sigmas as 1-σ uncertainties)"
        )
    return s2, cond


def _covariances(
    jac: NDArray[np.float64], g: NDArray[np.float64], s2: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Covariance, standard errors and correlation of the physical values.

    cov_x = s² (JᵀJ)⁻¹ from the SVD of the weighted Jacobian J (m × n); an internal parameter
    touched by a (numerically) null right singular vector has infinite variance, and so has every
    physical value that depends on it (G = d physical / d internal, k × n).  All nan if J is not
    finite or s² is nan.  The penalty rows of J act as prior information.
    """
    k, n = g.shape
    nan = np.full((k, k), math.nan)
    if not (np.all(np.isfinite(jac)) and math.isfinite(s2)):
        return nan, np.full(k, math.nan), nan.copy()
    _, sv, vt = np.linalg.svd(jac, full_matrices=True)
    sv_all = np.zeros(n)
    sv_all[: sv.size] = sv
    tiny = sv_all <= np.finfo(float).eps * max(jac.shape) * (sv_all[0] if n else 0.0)
    keep = ~tiny
    cov_x = (vt[keep].T / sv_all[keep] ** 2) @ vt[keep] * s2
    undetermined = np.any(np.abs(vt[tiny]) > 1e-8, axis=0) if np.any(tiny) else np.zeros(n, bool)
    cov_x[undetermined, :] = 0.0
    cov_x[:, undetermined] = 0.0
    cov_p = g @ cov_x @ g.T
    bad = np.any(np.abs(g[:, undetermined]) > 0, axis=1)
    cov_p[bad, :] = math.inf
    cov_p[:, bad] = math.inf
    std = np.sqrt(np.abs(np.diag(cov_p)))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov_p / np.outer(std, std)
    corr[~np.isfinite(corr)] = math.nan
    np.fill_diagonal(corr, 1.0)
    return cov_p, std, corr


def _estimates(
    problem: _Problem,
    sol: _Solution,
    x_start: NDArray[np.float64],
    s2: float,
    warn: list[str],
) -> tuple[list[ParameterEstimate], NDArray[np.float64], NDArray[np.float64]]:
    """Fitted physical values with standard errors, their covariance and correlation."""
    names = problem.names
    x_fit = sol.x
    g = np.zeros((len(names), x_fit.size))
    row = 0
    phys_fit: list[float] = []
    phys_start: list[float] = []
    phys_lo: list[float] = []
    phys_hi: list[float] = []
    for b, sl in zip(problem.blocks, problem.slices, strict=True):
        k = len(b.names)
        g[row : row + k, sl] = b.jacobian(x_fit[sl])
        phys_fit += list(b.physical(x_fit[sl]))
        phys_start += list(b.physical(x_start[sl]))
        lo_b, hi_b = b.physical_bounds()
        phys_lo += list(lo_b)
        phys_hi += list(hi_b)
        row += k
    cov_p, std, corr = _covariances(sol.jac, g, s2)
    if np.any(np.isinf(std)):
        undetermined = [nm for nm, e in zip(names, std, strict=True) if np.isinf(e)]
        warn.append(f"not determined by the data (singular Jacobian): {', '.join(undetermined)}")
    lower, upper = problem.stacked("lower"), problem.stacked("upper")
    span = np.where(np.isfinite(upper - lower), upper - lower, np.maximum(np.abs(x_fit), 1.0))
    near = (np.abs(x_fit - lower) <= 1e-8 * span) | (np.abs(upper - x_fit) <= 1e-8 * span)
    internal_at_bound = near | (sol.active != 0)
    estimates = [
        ParameterEstimate(
            name,
            float(phys_fit[i]),
            float(phys_start[i]),
            float(std[i]),
            float(phys_lo[i]),
            float(phys_hi[i]),
            bool(np.any(internal_at_bound[np.abs(g[i]) > 0])),
        )
        for i, name in enumerate(names)
    ]
    internal = internal_names(problem.blocks)
    bound_names = [nm for nm, hit in zip(internal, internal_at_bound, strict=True) if hit]
    if bound_names:
        warn.append("on a bound (standard errors not meaningful there): " + ", ".join(bound_names))
    if np.isfinite(corr).all() and x_fit.size > 1:
        off = np.abs(corr - np.eye(len(names)))
        i, j = divmod(int(np.argmax(off)), off.shape[1])
        if off[i, j] > 0.99:
            warn.append(
                f"strongly correlated: {names[i]} and {names[j]} (correlation {corr[i, j]:.4f})"
            )
    return estimates, cov_p, corr


def _datum_fits(
    observations: Sequence[Observation],
    values: NDArray[np.float64],
    r: NDArray[np.float64],
    flag_residual: float,
    warn: list[str],
) -> list[DatumFit]:
    """The fit of every datum; data beyond ``flag_residual`` σ are flagged and warned about."""
    fits: list[DatumFit] = []
    for o, v, ri in zip(observations, values, r, strict=True):
        rel = v / o.value - 1.0 if o.value != 0 else math.nan
        fits.append(DatumFit(o, float(v), float(ri), float(rel), bool(abs(ri) > flag_residual)))
    flagged = [d.observation.name for d in fits if d.flagged]
    if flagged:
        worst = max(fits, key=lambda d: abs(d.residual))
        warn.append(
            f"{len(flagged)} datum/data not fitted within {flag_residual:g} σ: "
            f"{', '.join(flagged)} (worst {worst.observation.name}: "
            f"{100 * worst.relative_error:+.3g} %, {worst.residual:+.3g} σ)"
        )
    return fits


def _zero_curvature_warning(
    observations: Sequence[Observation], values: NDArray[np.float64], warn: list[str]
) -> None:
    """Warn about radius data where the model curvature is 0 (infinite radius, no gradient)."""
    zero_kappa = [
        o.name
        for o, v in zip(observations, values, strict=True)
        if o.quantity == "radius_mm" and v >= 1e3 / KAPPA_FLOOR * 0.999
    ]
    if zero_kappa:
        warn.append(
            f"zero model curvature (infinite radius, no gradient) at {', '.join(zero_kappa)}: "
            "the eigenstrain vanishes at those temperatures; start from a lower onset"
        )


def _report(
    problem: _Problem,
    sol: _Solution,
    x_start: NDArray[np.float64],
    absolute_sigma: bool,
    flag_residual: float,
    condition_limit: float,
    warn: list[str],
) -> CalibrationReport:
    """The report at the solution (``wall_time`` left 0 for the caller); adds to ``warn``."""
    obs = problem.observations
    fitted = problem.scene_at(sol.x)
    values = problem.model.values(fitted)
    r = weighted_residuals(obs, values)
    pen = problem.penalties(sol.x)
    _zero_curvature_warning(obs, values, warn)
    s2, cond = _conditioning(sol.jac, r, problem.blocks, absolute_sigma, warn)
    if cond > condition_limit:
        warn.append(
            f"ill-conditioned: condition number {cond:.3g} > {condition_limit:.3g}; some "
            "combinations of parameters are not determined by the data (see the correlations)"
        )
    estimates, cov_p, corr = _estimates(problem, sol, x_start, s2, warn)
    fits = _datum_fits(obs, values, r, flag_residual, warn)
    return CalibrationReport(
        scene=fitted,
        scene_dict=scene_to_dict(fitted),
        parameters=tuple(estimates),
        covariance=cov_p,
        correlation=corr,
        condition_number=cond,
        data=tuple(fits),
        success=sol.success,
        status=sol.status,
        message=sol.message,
        cost=0.5 * float(r @ r) + 0.5 * float(pen @ pen),
        nfev=sol.nfev,
        wall_time=0.0,
        warnings=warn,
        info={
            "n_modes": problem.model.n_modes,
            "static_correction": True,
            "quadrature_points": problem.model.quadrature_points,
            "absolute_sigma": absolute_sigma,
            "thermal_builds": problem.model.thermal_builds,
            "data_cost": 0.5 * float(r @ r),
            "penalty_cost": 0.5 * float(pen @ pen),
            "internal_names": internal_names(problem.blocks),
            "internal_x": sol.x.tolist(),
            "internal_start": x_start.tolist(),
        },
    )


def calibrate(
    scene: Scene | str | Path | Mapping[str, Any],
    observations: Iterable[Observation],
    parameters: Sequence[Parameter | str],
    *,
    n_modes: int = 30,
    quadrature_points: int = 16,
    absolute_sigma: bool = False,
    flag_residual: float = 3.0,
    condition_limit: float = 1e8,
    max_nfev: int | None = None,
    ftol: float = 1e-12,
    xtol: float = 1e-12,
    gtol: float = 1e-12,
    diff_step: float = 1e-7,
    loss: str = "linear",
) -> CalibrationReport:
    """Fit scene parameters to measured data with :func:`scipy.optimize.least_squares`.

    Parameters
    ----------
    scene : Scene, str, Path or dict
        Start scene (anything :func:`~plant.scene.load_scene` accepts).
    observations : iterable of Observation
        The data (see :class:`~plant.observations.Observation`,
        :func:`~plant.observations.read_observations_csv`).
    parameters : sequence of ScalarParameter, ShrinkCurveParameters or str
        What to fit; a bare string is a :class:`~plant.calibration_parameters.ScalarParameter`
        key path in the dotted syntax of :func:`~plant.scene.override` (``"layers.1.diffusivity"``).
    n_modes : int
        Modes of the thermal model (with static correction) [-].
    quadrature_points : int
        Gauss points across each active layer [-].
    absolute_sigma : bool
        Treat the sigmas as absolute 1-σ uncertainties (covariance (JᵀJ)⁻¹); otherwise scale by
        the residual variance s² = Σr² / (m − n) like :func:`scipy.optimize.curve_fit`.
    flag_residual : float
        Flag (and warn about) data whose weighted residual exceeds, in magnitude, this [-].
    condition_limit : float
        Warn when the condition number of the column-scaled Jacobian exceeds this [-].
    max_nfev, ftol, xtol, gtol, diff_step, loss
        Passed to ``least_squares`` (``method="trf"``); ``diff_step`` is relative.

    Returns
    -------
    CalibrationReport
        Always returned for a well-posed call; solver failure (``success`` false), data that
        cannot be fitted (flagged residuals), ill conditioning and parameters on bounds are
        reported in it rather than raised.

    Raises
    ------
    ValueError
        Invalid set-up: no data or parameters, an unknown or malformed key path (the bracket
        form ``layers[1].diffusivity`` included), a start outside the bounds, a start scene that
        fails validation.
    """
    start_clock = time.perf_counter()
    problem = _problem(scene, observations, parameters, n_modes, quadrature_points)
    x_start = np.clip(problem.stacked("x0"), problem.stacked("lower"), problem.stacked("upper"))
    options = {"loss": loss, "ftol": ftol, "xtol": xtol, "gtol": gtol}
    sol = _solve(problem, x_start, {**options, "diff_step": diff_step, "max_nfev": max_nfev})
    warn: list[str] = []
    if not sol.success:
        warn.append(f"least_squares did not succeed (status {sol.status}): {sol.message}")
    if problem.rejected:
        warn.append(
            f"{len(problem.rejected)} trial point(s) gave an invalid scene (penalised), "
            f"e.g. {problem.rejected[0]}"
        )
    report = _report(problem, sol, x_start, absolute_sigma, flag_residual, condition_limit, warn)
    report.wall_time = time.perf_counter() - start_clock
    return report
