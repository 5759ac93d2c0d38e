"""Geometry of the 2-D strip section: settings, the heater's footprint and the graded node lines.

Pure NumPy (no scikit-fem here): the length × thickness section ``x ∈ [0, ℓ]``, ``z ∈ [0, H]`` of a
scene's layered strip, per unit width.  The heater lies on the plane ``z = scene.heater_z`` over
its footprint, a union of intervals in ``x``: a centred patch of a given coverage, or the traces of
a serpentine (stripes across the width, so that in this section they appear as intervals of the
trace width repeating at the pitch).  The mesh is a tensor product of two node lines graded toward
the heater: in ``x`` toward the footprint's edges (where the flux jumps) and the strip's ends, in
``z`` toward the heater plane, with a node on every layer boundary and on every footprint edge.
The grading is a fixed smooth map of a uniform parameter, so refining the element counts keeps the
mesh's shape and the convergence orders are those of the elements.
"""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from .scene import Scene

__all__ = [
    "Fem2dSettings",
    "HeaterPattern",
    "heater_footprint",
    "node_lines",
    "scikit_fem",
    "strip_length",
]


def scikit_fem() -> tuple[Any, Any]:
    """The scikit-fem package and its ``helpers`` (the ``lcegait[fem]`` extra), loaded on call.

    The one place the extra is imported: ``import plant`` never loads it, and the package
    (which ships no type information) is typed ``Any`` here once.

    Returns
    -------
    skfem : module
        ``skfem``.
    helpers : module
        ``skfem.helpers``.

    Raises
    ------
    ImportError
        Without the extra (:func:`plant.ladder_run.require_fem` words it).
    """
    return importlib.import_module("skfem"), importlib.import_module("skfem.helpers")


StressState = Literal["plane_stress", "plane_strain"]
TimeScheme = Literal["bdf2", "euler"]
EdgeKind = Literal["insulated", "convective"]


@dataclass(frozen=True)
class HeaterPattern:
    """Where the heater covers the interface, along the strip's length.

    Attributes
    ----------
    coverage : float
        Fraction (0, 1] of the length covered by the centred heater patch [-]; 1 is the uniform
        heater of the 1-D model.
    trace_width : float or None
        Serpentine trace width [m]; with ``pitch``, the patch is filled with traces of this width
        repeating at the pitch (centred), instead of being covered uniformly.
    pitch : float or None
        Serpentine pitch (trace centre to centre) [m].
    """

    coverage: float = 1.0
    trace_width: float | None = None
    pitch: float | None = None

    def __post_init__(self) -> None:
        """Check the values (``ValueError`` naming the field)."""
        if not 0.0 < self.coverage <= 1.0:
            raise ValueError(f"coverage must lie in (0, 1], got {self.coverage!r}")
        if (self.trace_width is None) != (self.pitch is None):
            raise ValueError("a serpentine needs both trace_width and pitch (or neither)")
        if self.trace_width is not None and self.pitch is not None:
            if not 0.0 < self.trace_width < self.pitch:
                raise ValueError(
                    f"trace_width must lie in (0, pitch), got {self.trace_width!r} with "
                    f"pitch {self.pitch!r}"
                )


@dataclass(frozen=True)
class Fem2dSettings:
    """Discretisation and modelling choices of the 2-D strip model.

    Attributes
    ----------
    length : float or None
        Strip length ℓ [m]; default the scene's ``control.strip_length`` (an error if it has none).
    elements_along : int
        Elements along the length (distributed over the footprint's intervals by length, at least
        2 per interval).
    elements_through : int
        Elements through the thickness (distributed over the layers by thickness, at least 3 per
        layer).
    refine : int
        Multiplies every interval's element count after the minimums, so that ``refine`` 1, 2, 4
        nest exactly (mesh-convergence studies).
    grading : float
        Strength β ∈ [0, 1) of the mesh grading toward the heater (0: uniform).
    dt : float
        Largest time step [s]; the steps also land on every output time and heater switch.
    start_levels : int
        After t = 0 and every heater switch the first step is split into steps growing by 2
        (h/2^L, h/2^L, …, h/2; see :func:`plant.fem2d_thermal.step_times`); 0 turns it off.
    scheme : {"bdf2", "euler"}
        Implicit time scheme: variable-step BDF2 (second order, started by one backward-Euler
        step) or backward Euler (first order).
    stress_state : {"plane_stress", "plane_strain"}
        Plane stress (a narrow strip, free across its width) or plane strain (a wide strip whose
        width cannot contract: the plate limit).
    poisson_ratio : float or tuple of float
        Poisson's ratio of every layer, or one per layer [-] (the scenes carry none).
    transverse_shrink : float
        Transverse eigenstrain of the shrink per unit shrink [-]: an LCE shortening by s along its
        director (the strip's length) lengthens by ``transverse_shrink · s`` across it (0.5 keeps
        the volume).  Thermal expansion is isotropic.
    edges : {"insulated", "convective"}
        Boundary condition on the two end faces x = 0 and x = ℓ.
    h_edge : float or None
        Convection coefficient of the end faces [W/(m² K)] when ``edges = "convective"``;
        default the mean of the scene's ``h_bottom`` and ``h_top``.
    """

    length: float | None = None
    elements_along: int = 64
    elements_through: int = 16
    refine: int = 1
    grading: float = 0.6
    dt: float = 0.05
    start_levels: int = 4
    scheme: TimeScheme = "bdf2"
    stress_state: StressState = "plane_stress"
    poisson_ratio: float | tuple[float, ...] = 0.35
    transverse_shrink: float = 0.5
    edges: EdgeKind = "insulated"
    h_edge: float | None = None

    def __post_init__(self) -> None:
        """Check the values (``ValueError`` naming the field)."""
        if self.elements_along < 2 or self.elements_through < 1:
            raise ValueError(
                f"elements_along must be >= 2 and elements_through >= 1, got "
                f"{self.elements_along!r} and {self.elements_through!r}"
            )
        if self.refine < 1:
            raise ValueError(f"refine must be >= 1, got {self.refine!r}")
        if not 0.0 <= self.grading < 1.0:
            raise ValueError(f"grading must lie in [0, 1), got {self.grading!r}")
        if not (self.dt > 0 and math.isfinite(self.dt)):
            raise ValueError(f"dt must be a positive number of seconds, got {self.dt!r}")
        if self.start_levels < 0:
            raise ValueError(f"start_levels must be >= 0, got {self.start_levels!r}")
        if self.scheme not in ("bdf2", "euler"):
            raise ValueError(f"scheme must be 'bdf2' or 'euler', got {self.scheme!r}")
        if self.stress_state not in ("plane_stress", "plane_strain"):
            raise ValueError(
                f"stress_state must be 'plane_stress' or 'plane_strain', got {self.stress_state!r}"
            )
        if self.edges not in ("insulated", "convective"):
            raise ValueError(f"edges must be 'insulated' or 'convective', got {self.edges!r}")
        if self.length is not None and not self.length > 0:
            raise ValueError(f"length must be positive [m], got {self.length!r}")

    def poisson(self, n_layers: int) -> NDArray[np.float64]:
        """Poisson's ratio of each of ``n_layers`` layers [-].

        Parameters
        ----------
        n_layers : int
            Layers of the stack.

        Returns
        -------
        ndarray
            ν of each layer [-].

        Raises
        ------
        ValueError
            Naming ``poisson_ratio`` outside (−1, 0.5).
        """
        nu = np.broadcast_to(np.asarray(self.poisson_ratio, dtype=float), (n_layers,)).copy()
        if np.any(nu <= -1.0) or np.any(nu >= 0.5):
            raise ValueError(f"poisson_ratio must lie in (-1, 0.5), got {self.poisson_ratio!r}")
        return nu


def strip_length(scene: Scene, settings: Fem2dSettings) -> float:
    """The strip length ℓ [m]: ``settings.length``, else the scene's ``control.strip_length``.

    Parameters
    ----------
    scene : Scene
        Its ``control.strip_length`` [m] is the fallback.
    settings : Fem2dSettings
        Its ``length`` [m], when given, wins.

    Returns
    -------
    float
        ℓ [m].

    Raises
    ------
    ValueError
        Naming ``control.strip_length`` when neither gives a length.
    """
    if settings.length is not None:
        return float(settings.length)
    if scene.control is not None and scene.control.strip_length is not None:
        return float(scene.control.strip_length)
    raise ValueError(
        f"scene {scene.name!r} has no control.strip_length: give Fem2dSettings(length=...) [m]"
    )


def heater_footprint(length: float, pattern: HeaterPattern) -> NDArray[np.float64]:
    """Intervals of ``x`` the heater covers, shape (n, 2) [m], sorted and disjoint.

    Parameters
    ----------
    length : float
        Strip length ℓ [m].
    pattern : HeaterPattern
        Coverage and, for a serpentine, trace width and pitch.

    Returns
    -------
    ndarray
        Rows ``(start, end)``.  A patch is ``ℓ/2 ± coverage·ℓ/2``; a serpentine puts as many
        traces as fit into that patch, centred on ℓ/2.
    """
    half = 0.5 * pattern.coverage * length
    centre = 0.5 * length
    if pattern.trace_width is None or pattern.pitch is None:
        return np.array([[centre - half, centre + half]])
    width, pitch = pattern.trace_width, pattern.pitch
    n_traces = math.floor((2.0 * half - width) / pitch + 1e-9) + 1
    if n_traces < 1:
        raise ValueError(
            f"trace_width {width!r} m does not fit into the heater patch of {2 * half!r} m"
        )
    centres = centre + (np.arange(n_traces) - 0.5 * (n_traces - 1)) * pitch
    return np.column_stack([centres - 0.5 * width, centres + 0.5 * width])


def _graded(n: int, beta: float, left: bool, right: bool) -> NDArray[np.float64]:
    """``n + 1`` points on [0, 1], clustered smoothly toward the flagged ends (β ∈ [0, 1))."""
    xi = np.linspace(0.0, 1.0, n + 1)
    if left and right:
        g = 0.5 * (1.0 - np.cos(np.pi * xi))
    elif left:
        g = 1.0 - np.cos(0.5 * np.pi * xi)
    elif right:
        g = np.sin(0.5 * np.pi * xi)
    else:
        g = xi
    out: NDArray[np.float64] = (1.0 - beta) * xi + beta * g
    return out


def _line(
    breaks: NDArray[np.float64],
    features: NDArray[np.bool_],
    total: int,
    minimum: int,
    beta: float,
    refine: int,
) -> NDArray[np.float64]:
    """Nodes on the intervals between ``breaks``, graded toward the breaks flagged ``features``."""
    span = breaks[-1] - breaks[0]
    pieces = [breaks[:1]]
    for i in range(breaks.size - 1):
        a, b = breaks[i], breaks[i + 1]
        n = refine * max(minimum, round(total * (b - a) / span))
        pieces.append(a + (b - a) * _graded(n, beta, bool(features[i]), bool(features[i + 1]))[1:])
    return np.concatenate(pieces)


def node_lines(
    scene: Scene, settings: Fem2dSettings, pattern: HeaterPattern
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The tensor mesh's node lines ``x`` (along) and ``z`` (through the thickness) [m].

    ``x`` has nodes at 0, ℓ/2, ℓ and every footprint edge, graded toward the edges and the ends;
    ``z`` has nodes on every layer boundary, graded toward the heater plane in the layers next to
    it.

    Parameters
    ----------
    scene : Scene
        The layer boundaries [m] and the heater's interface.
    settings : Fem2dSettings
        Length [m], elements along and through, grading and refinement.
    pattern : HeaterPattern
        The heater's footprint along the length (coverage [-], trace width and pitch [m]).

    Returns
    -------
    x : ndarray
        Increasing node positions along the strip, 0 … ℓ [m].
    z : ndarray
        Increasing node heights, bottom face … top face [m].
    """
    length = strip_length(scene, settings)
    foot = heater_footprint(length, pattern)
    edges = np.unique(np.round(foot.ravel() / length, 12)) * length
    breaks = np.unique(np.concatenate([[0.0, 0.5 * length, length], edges]))
    breaks = breaks[np.concatenate([[True], np.diff(breaks) > 1e-9 * length])]
    features = np.array(
        [b <= 0.0 or b >= length or np.any(np.isclose(b, edges, atol=1e-12)) for b in breaks]
    )
    x = _line(breaks, features, settings.elements_along, 2, settings.grading, settings.refine)
    z_b = scene.boundaries
    heater = scene.heater.interface
    z_features = np.arange(z_b.size) == heater
    z = _line(z_b, z_features, settings.elements_through, 3, settings.grading, settings.refine)
    return x, z
