"""Settings of the duty-cycle OCP and its solvers (:mod:`controllers.ocp`).

:class:`SolverSettings` chooses the solver (the condensed Gauss–Newton SQP of
:mod:`controllers.condensed_qp`, IPOPT as its fallback, or IPOPT alone), its tolerances and the
reduced model's size; importable from :mod:`controllers.ocp` as well.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from plant import Plant

__all__ = ["SOLVER_METHODS", "SolverSettings"]

#: The solvers of :class:`~controllers.ocp.DutyOCP` (:attr:`SolverSettings.method`).
SOLVER_METHODS = ("gauss-newton", "ipopt")


@dataclass(frozen=True)
class SolverSettings:
    """Settings of the duty-cycle problem and its solvers (SQP and IPOPT).

    Attributes
    ----------
    smoothing_K : float
        Width w of the kink rounding ½(z + √(z² + w²)) of the shrink curve [K]; 0 keeps the kinks
        sharp (not recommended: IPOPT stalls on them).
    n_modes, quadrature_points : int
        Modes (static correction always on) and Gauss points across the LCE of the OCP model [-].
    max_iter : int
        IPOPT iteration limit [-].
    tol, acceptable_tol : float
        IPOPT convergence and "acceptable" tolerances (on the scaled problem) [-].
    slack_weight : float
        L1 penalty per unit of normalised slack (curvature / κ_scale, temperature / 10 K) [-];
        large enough to be an exact penalty.
    move_weight : float
        Weight of the duty-move regulariser Σ(d_k − d_{k−1})² [-] (small; picks one optimum out of
        a flat family).
    warm_start : bool
        Start IPOPT from the previous primal/dual solution (when given one).
    slack_tolerance : float
        A normalised slack above this counts as a violated constraint [-].
    print_level : int
        IPOPT verbosity (0 silent).
    linear_solver : str
        IPOPT linear solver.
    method : {"gauss-newton", "ipopt"}
        ``"gauss-newton"`` (default): the states eliminated and a Gauss–Newton SQP on
        qpOASES QPs (:mod:`controllers.condensed_qp`), with IPOPT on the multiple-shooting NLP as
        the fallback whenever it does not converge; ``"ipopt"``: IPOPT only.
    gn_max_iter : int
        Iteration limit of the Gauss–Newton SQP [-].
    gn_step_tol : float
        The SQP has converged when its step is below this in every duty [-].
    gn_regularisation : float
        Added to the diagonal of the Gauss–Newton Hessian (the slacks have no curvature of
        their own) [-]; a proximal term, so the converged point does not depend on it.
    gn_curvature : bool
        Add the constraints' and the tracking residual's curvature (rounded kinks and slot map,
        weighted by the previous QP's multipliers) to the Gauss–Newton Hessian, the sum clipped
        to positive semidefinite: fewer iterations, far fewer where many curved constraints
        are active (the periodic gait).
    gn_predicted_stop : bool
        Also count the SQP as converged when the next step, predicted from the contraction of
        the last two full steps on an unchanged active set, is below ``gn_step_tol``
        (:meth:`controllers.condensed_qp.GaussNewtonSQP.solve`): it saves the QP that would
        only confirm a step of about 1e-10 (the MPC's default); off, the computed step must
        be below the tolerance.
    """

    smoothing_K: float = 1.0
    n_modes: int = 4
    quadrature_points: int = 4
    max_iter: int = 500
    tol: float = 1e-8
    acceptable_tol: float = 1e-6
    slack_weight: float = 1e3
    move_weight: float = 1e-4
    warm_start: bool = True
    slack_tolerance: float = 1e-5
    print_level: int = 0
    linear_solver: str = "mumps"
    method: str = "gauss-newton"
    gn_max_iter: int = 50
    gn_step_tol: float = 1e-7
    gn_regularisation: float = 1e-8
    gn_curvature: bool = True
    gn_predicted_stop: bool = False

    def __post_init__(self) -> None:
        if self.method not in SOLVER_METHODS:
            raise ValueError(f"method must be one of {SOLVER_METHODS}, got {self.method!r}")

    def ipopt_options(self, warm: bool) -> dict[str, Any]:
        """Options for ``casadi.nlpsol(..., "ipopt", options)`` (``warm``: warm-start options).

        Parameters
        ----------
        warm : bool
            Add IPOPT's warm-start options.

        Returns
        -------
        dict
            The options.
        """
        opts: dict[str, Any] = {
            "ipopt.print_level": self.print_level,
            "ipopt.max_iter": self.max_iter,
            "ipopt.tol": self.tol,
            "ipopt.acceptable_tol": self.acceptable_tol,
            "ipopt.linear_solver": self.linear_solver,
            "ipopt.sb": "yes",
            "print_time": False,
        }
        if warm:
            opts.update(
                {
                    "ipopt.warm_start_init_point": "yes",
                    "ipopt.warm_start_bound_push": 1e-6,
                    "ipopt.warm_start_mult_bound_push": 1e-6,
                    "ipopt.mu_init": 1e-4,
                }
            )
        return opts

    def reduced_plant(self, scene: Any) -> Plant:
        """The reduced plant of the OCP model (:attr:`n_modes`, :attr:`quadrature_points`).

        Parameters
        ----------
        scene : Scene, str or dict
            The scene.

        Returns
        -------
        Plant
            The reduced plant.
        """
        return Plant.build(scene, n_modes=self.n_modes, quadrature_points=self.quadrature_points)
