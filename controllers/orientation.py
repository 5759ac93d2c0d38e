"""Which face a heated strip curls toward: the one sign the controllers' curvature targets carry.

The plant's curvature is signed (positive when the strip curls toward its top face,
``plant.curvature.curvature_from_resultants``) while a radius is a magnitude
(:func:`plant.radius_mm`).  A strip built the other way up (its active layer on top) curls toward
its bottom face: the same gait in mirror image, with every curvature negated.  The controllers
work in the *bending* curvature s·κ, with s = :func:`bending_sign` the sign of the steady
curvature at full power, so that a target radius R [mm] is always the bending curvature
1e3 / R > 0 and the small-radius edge is the largest one.  The sign enters once per model:
:func:`controllers.static_inverse` (its target is a bending curvature),
:class:`controllers.ocp.OCPModel` (its curvature weights carry it, so the duty-cycle OCP, the
condensed SQP and the MPC see bending curvature) and the MPC's orbit targets.
"""

from __future__ import annotations

import numpy as np

from .design_model import ModalModel

__all__ = ["bending_sign", "shrink_curve_top"]

# below this steady curvature magnitude [1/m] (a radius above 1 km) the strip counts as flat
FLAT_CURVATURE = 1e-6


def bending_sign(model: ModalModel, power: float | None = None) -> float:
    """+1.0 when heating curls the strip toward its top face, −1.0 toward its bottom face.

    The sign of the model's steady curvature at ``power``.  Where the strip stays (nearly) flat
    at that power, abs(κ) < 1e-6 1/m, the sign is the static map's at a uniform temperature at
    the top of the shrink curves (the way the strip would curl if heated enough), so a heater too
    weak for the band is reported the same either way up; a strip flat there too (no shrink
    curve, no expansion) gets +1.0.  Either flat case cannot reach any band, which the designers
    report as :class:`~controllers.feedforward.Infeasible` in their own words (the small-radius
    edge needs more curvature than the heater can give), not as a sign error.

    Parameters
    ----------
    model : ModalModel
        The design model (power in watts).
    power : float, optional
        Constant heater power [W] (> 0); default the control goal's capability, the scene's
        ``control.power_max`` or else the heater's rated power (as :class:`~controllers.GaitSpec`
        takes it), so every designer of one scene takes the sign at the same power.

    Returns
    -------
    float
        +1.0 or −1.0.

    Raises
    ------
    ValueError
        Naming ``power`` when it is not finite and > 0.
    """
    if power is None:
        control = model.plant.scene.control
        rated = model.plant.scene.heater.power
        power = control.power_max if control is not None and control.power_max else rated
    if not (power > 0 and power < float("inf")):
        raise ValueError(f"power must be a finite power > 0 W, got {power!r}")
    kappa = float(model.outputs(model.steady_state(power), power).curvature[0])
    if abs(kappa) < FLAT_CURVATURE:
        cmap = model.cmap
        top = shrink_curve_top(model)
        kappa = float(cmap(np.full(cmap.z.size, top))) if cmap.z.size else 0.0
    return -1.0 if kappa < -FLAT_CURVATURE else 1.0


def shrink_curve_top(model: ModalModel) -> float:
    """The highest knot of the model's shrink curves [°C] (at least 1 K above ambient).

    Parameters
    ----------
    model : ModalModel
        The design model (its curvature map's layers).

    Returns
    -------
    float
        max(every shrink-curve temperature knot, ambient + 1) [°C]: beyond it the shrink strain
        stays at its last value, so no uniform temperature gives more curvature.
    """
    cmap = model.cmap
    knots = [
        t for layer in cmap.layers if layer.shrink_strain for t in layer.shrink_strain.temperature
    ]
    return float(max([*knots, model.ambient + 1.0]))
