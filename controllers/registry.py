"""Controllers by name: the one place that designs a named controller for a scene.

``lcegait design --controller NAME``, :func:`controllers.certify` and every executor worker
design the controller they evaluate from its name here, so a run shipped to another process
carries only the scene and the name, and every process designs the same controller.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from plant import Plant, Scene

from .closed_loop import Controller
from .cycle import design_cycle_regulator
from .design_model import ModalModel
from .feedforward import Infeasible, design_pulsed_gait
from .goal import GaitSpec
from .open_loop import OpenLoopGait
from .pi import design_pi_gait

__all__ = [
    "CONTROLLER_NAMES",
    "DEFAULT_CONTROLLERS",
    "design_controller",
    "design_controllers",
    "design_plant",
    "scene_controllers",
]


def design_plant(scene: Scene) -> Plant:
    """The nominal design plant of every named controller.

    Parameters
    ----------
    scene : Scene
        The design scene.

    Returns
    -------
    Plant
        12 modes with the static correction and 8 Gauss points: well inside the PWM-slot
        dynamics (docs/controllers.md).
    """
    return Plant.build(scene, n_modes=12, quadrature_points=8)


def _feedforward(scene: Scene, spec: GaitSpec, design: Plant) -> Controller:
    gait = design_pulsed_gait(ModalModel(design), spec=spec)
    return OpenLoopGait(gait, spec.power_max, spec.slot)


def _pi(scene: Scene, spec: GaitSpec, design: Plant) -> Controller:
    return design_pi_gait(design, spec=spec)


def _cycle(scene: Scene, spec: GaitSpec, design: Plant) -> Controller:
    return design_cycle_regulator(design, spec=spec)


def _curvature(scene: Scene, spec: GaitSpec, design: Plant) -> Controller:
    from .curvature_gait import design_curvature_gait

    return design_curvature_gait(design, spec=spec)


def _require_camera(scene: Scene) -> None:
    """The curvature loop reads the camera of the nominal scene's ``[sensor.curvature]``."""
    if scene.sensor is None or scene.sensor.curvature is None:
        raise ValueError(
            "controller 'curvature' needs a curvature sensor: the scene has no [sensor.curvature] "
            "table (an [uncertainty] range of sensor.curvature.rate varies a camera, it does not "
            "add one to the nominal design)"
        )


# the optimiser's binding constraints that say the band is out of reach (docs/cli.md, optimize);
# "exact_model_check" (the solution failed its check) gives no such verdict
_UNREACHABLE = frozenset({"band_small_radius", "band_large_radius", "reach_small", "reach_large",
                          "T_max"})  # fmt: skip


def _mpc(scene: Scene, spec: GaitSpec, design: Plant) -> Controller:
    from .duty_cycle import optimal_periodic_gait  # CasADi only when an MPC is asked for
    from .mpc import design_mpc

    # the reference gait design_mpc would compute itself; an unreachable band is Infeasible
    gait = optimal_periodic_gait(ModalModel(design), spec=spec)
    if not gait.success and gait.binding in _UNREACHABLE and gait.reachable_band_mm is not None:
        raise Infeasible(gait.reason, gait.reachable_band_mm)
    return design_mpc(design, gait=gait, spec=spec)


_DESIGNERS: dict[str, Callable[[Scene, GaitSpec, Plant], Controller]] = {
    "feedforward": _feedforward,
    "pi": _pi,
    "cycle": _cycle,
    "mpc": _mpc,
    "curvature": _curvature,
}

#: Every controller name :func:`design_controller` knows, in the order tables list them.
CONTROLLER_NAMES: tuple[str, ...] = tuple(_DESIGNERS)
#: The controllers ``lcegait design`` evaluates when no ``--controller`` is given (plus
#: ``curvature`` when the scene has a curvature sensor: :func:`scene_controllers`).
DEFAULT_CONTROLLERS: tuple[str, ...] = ("feedforward", "pi", "cycle")


def scene_controllers(scene: Scene) -> tuple[str, ...]:
    """The controllers to evaluate on ``scene`` by default.

    Parameters
    ----------
    scene : Scene
        The design scene.

    Returns
    -------
    tuple of str
        :data:`DEFAULT_CONTROLLERS`, and ``"curvature"`` when the scene's ``[sensor]`` table has
        a curvature sensor (the curvature loop needs its frames).
    """
    has_camera = scene.sensor is not None and scene.sensor.curvature is not None
    return DEFAULT_CONTROLLERS + (("curvature",) if has_camera else ())


def design_controller(scene: Scene, name: str, design: Plant | None = None) -> Controller:
    """Design the controller called ``name`` on the nominal ``scene``.

    Parameters
    ----------
    scene : Scene
        The design scene; its ``[control]`` table states the goal (:class:`GaitSpec`).
    name : str
        One of :data:`CONTROLLER_NAMES`.
    design : Plant, optional
        The nominal design plant (default: :func:`design_plant` of ``scene``); pass one to
        share it between several designs.

    Returns
    -------
    Controller
        Ready for :func:`controllers.simulate_closed_loop`.

    Raises
    ------
    ValueError
        If ``name`` is unknown (the message lists the known names), the scene states no band, or
        ``name`` is ``"curvature"`` and the scene has no ``[sensor.curvature]``.
    Infeasible
        If the band cannot be reached with the scene's heater, temperature limit and period.
        A designer that fails otherwise (a PI loop whose margins cannot be met on a very slow
        strip, say) is checked against the pulsed feedforward's reachability first, so an
        unreachable band is reported as such and not as the designer's failure.
    ValueError
        Naming the controller and the scene, with the designer's reason, when the band is
        reachable but this controller cannot be designed for it.
    """
    if name not in _DESIGNERS:
        raise ValueError(f"controller {name!r} is unknown; choose one of {', '.join(_DESIGNERS)}")
    spec = GaitSpec.from_scene(scene)
    spec.require_band()
    if name == "curvature":
        _require_camera(scene)
    design = design or design_plant(scene)
    try:
        return _DESIGNERS[name](scene, spec, design)
    except Infeasible:
        raise
    except ValueError as exc:  # numpy's LinAlgError is one too
        if name != "feedforward":
            _raise_if_unreachable(scene, spec, design, exc)
        raise ValueError(
            f"controller {name!r} cannot be designed for scene {scene.name!r}: {exc}"
        ) from exc


def _raise_if_unreachable(scene: Scene, spec: GaitSpec, design: Plant, cause: Exception) -> None:
    """Raise the pulsed feedforward's :class:`Infeasible` if the band cannot be reached at all.

    Only called after another designer failed: the feedforward's reachability test (the band
    against the usable power, the temperature limit and the period) then says whether the
    goal, not that designer, is the limit.
    """
    try:
        _feedforward(scene, spec, design)
    except Infeasible as infeasible:
        raise infeasible from cause
    # the test itself fails (a warning too, where warnings are errors): keep the designer's reason
    except (ValueError, ArithmeticError, RuntimeWarning):
        return


def design_controllers(
    scene: Scene, names: Sequence[str] = DEFAULT_CONTROLLERS
) -> dict[str, Controller]:
    """:func:`design_controller` for each of ``names``, sharing one design plant.

    Parameters
    ----------
    scene : Scene
        The design scene.
    names : sequence of str
        Controller names (default :data:`DEFAULT_CONTROLLERS`).

    Returns
    -------
    dict
        Name → controller, in the order of ``names``.
    """
    if isinstance(names, str):  # a string is a sequence too: "pi" would be 'p' and 'i'
        raise ValueError(f"names: expected a sequence of controller names, got {names!r}; "
                         f"write [{names!r}]")  # fmt: skip
    design = design_plant(scene)
    return {name: design_controller(scene, name, design) for name in names}
