"""The Wiener plant of a scene at a chosen fidelity.

:class:`Plant` bundles the truncated modal series (the linear thermal part) with the curvature map
(the static nonlinearity).  The fidelity is three numbers: modes kept, whether the dropped modes'
steady contribution is kept as a feedthrough (static correction), and Gauss points across each
active layer.  :func:`plant.simulate` (:mod:`plant.simulation`) chooses it for a scene.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .curvature import CurvatureMap, curvature_map
from .drive import HeaterSegments, simulation_segments
from .initial_state import initial_modal_state, initial_rise, orbit_modal_state
from .ladder import check_one_d
from .layout import OutputLayout
from .modes import ModalBasis, ThermalStack, base_profile, modal_basis, modal_rates, steady_profile
from .response import modal_response
from .result import Result
from .scene import Scene, Schedule, load_scene

__all__ = [
    "TMAX_SEARCH_FRACTION",
    "Plant",
    "initial_modes",
    "initial_residual",
    "profile_points",
    "response_time",
    "tmax_search_bound",
    "tmax_spacing",
]


def profile_points(
    basis: ModalBasis,
    per_half_wave: int = 4,
    cap: int = 200,
    max_spacing: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """Heights [m] at which the profile maximum ``T_max`` is searched.

    Every layer boundary plus a uniform grid per layer that puts ``per_half_wave`` points on each
    half-wavelength of the fastest retained mode (at least 3, at most ``cap`` per layer), and,
    with ``max_spacing``, no two points of layer i further apart than ``max_spacing[i]`` [m]
    (:func:`tmax_spacing`).  Below an interface with a contact resistance (where θ jumps) the
    lower side is searched too, at 1e-9 of the layer's thickness under the boundary (which
    belongs to the layer above).

    Parameters
    ----------
    basis : ModalBasis
        The retained modes (their fastest wavenumber per layer [1/m]) and stack.
    per_half_wave : int
        Points per half-wavelength of the fastest mode.
    cap : int
        Most points per layer.
    max_spacing : array_like, optional
        Largest spacing per layer [m] (non-finite or ≤ 0: no limit).

    Returns
    -------
    ndarray
        Increasing heights from the bottom to the top face [m].
    """
    stack = basis.stack
    edges = stack.boundaries
    fastest = basis.wavenumbers[-1]  # λ of the fastest mode in each layer [1/m]
    spacing = (
        np.full(stack.n_layers, np.inf)
        if max_spacing is None
        else np.asarray(max_spacing, dtype=float)
    )
    pts: list[NDArray[np.float64]] = []
    for i in range(stack.n_layers):
        half_waves = fastest[i] * stack.thickness[i] / np.pi
        n = np.ceil(per_half_wave * half_waves) + 1
        if spacing[i] > 0.0 and np.isfinite(spacing[i]):
            n = max(n, np.ceil(stack.thickness[i] / spacing[i]) + 1)
        pts.append(np.linspace(edges[i], edges[i + 1], int(np.clip(n, 3, cap)))[:-1])
        if i < stack.n_layers - 1 and stack.contact[i] > 0.0:
            pts.append(np.array([edges[i + 1] - 1e-9 * stack.thickness[i]]))
    pts.append(edges[-1:])
    return np.concatenate(pts)


#: The search for ``T_max`` misses a maximum inside a layer by at most this fraction of the
#: steady heater-plane rise at full power (:func:`tmax_spacing`).
TMAX_SEARCH_FRACTION = 2.5e-5


def _profile_curvature(basis: ModalBasis, rate: NDArray[np.float64]) -> NDArray[np.float64]:
    """Σₙ cₙᵢ rateₙ / αᵢ: a bound on |θ''| in each layer [K/m²] given |ẋₙ| ≤ rateₙ."""
    coefficients = np.abs(basis.coefficients) * rate[:, None]
    return np.asarray(coefficients.sum(axis=0) / basis.stack.diffusivity, dtype=float)


def tmax_spacing(
    basis: ModalBasis,
    heater_shapes: ArrayLike,
    rise_per_flux: float,
    x0: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """Largest profile-point spacing per layer [m] for the ``T_max`` search.

    Inside layer i the model's profile obeys θ'' = θ̇ / αᵢ (each mode: Zₙ'' = −(μₙ/αᵢ) Zₙ, and
    the static correction's D'' = Σₙ Zₙ bₙ / αᵢ), and ∣ẋₙ∣ ≤ ∣bₙ∣ for 0 ≤ u ≤ 1 (the forced
    state lies between 0 and bₙ/μₙ), so ∣θ''∣ ≤ q Σₙ cₙᵢ ∣Zₙ(z_h)∣ / αᵢ with cₙᵢ = max ∣Zₙ∣ in
    layer i.  A maximum inside the layer lies within h/2 of a point, where the profile is at
    most ∣θ''∣ h² / 8 lower.  The spacing keeps that miss ≤ :data:`TMAX_SEARCH_FRACTION` of
    the steady heater rise q·``rise_per_flux``: both scale with q, so the points depend only on
    the stack and the heater plane (a scene sweep's members share them).  An initial state adds
    μₙ ∣xₙ(0)∣ to ∣ẋₙ∣; its part keeps the miss within the same fraction of Σₙ maxᵢ cₙᵢ ∣xₙ(0)∣
    (a bound on the initial rise the modes carry).  The base state is linear (θ'' = 0); the
    initial residual term is not covered.

    Parameters
    ----------
    basis : ModalBasis
        The retained modes.
    heater_shapes : array_like, shape (n,)
        Zₙ(z_h), the shapes at the heater plane (in the basis' normalisation, :mod:`plant.modes`).
    rise_per_flux : float
        Steady heater-plane rise per unit flux [K m²/W] (> 0).
    x0 : array_like, shape (n,), optional
        Modal state at t = 0.

    Returns
    -------
    ndarray
        One spacing per layer [m] (``inf`` where the profile cannot curve).
    """
    forced = _profile_curvature(basis, np.abs(np.asarray(heater_shapes, dtype=float)))
    with np.errstate(divide="ignore", invalid="ignore"):
        spacing = np.sqrt(8.0 * TMAX_SEARCH_FRACTION * rise_per_flux / forced)
        if x0 is not None and np.any(x0):
            state = np.abs(np.asarray(x0, dtype=float))
            scale = float(np.abs(basis.coefficients).max(axis=1) @ state)  # ≥ |Σ Zₙ xₙ(0)| [K]
            relax = _profile_curvature(basis, basis.rates * state)
            spacing = np.minimum(spacing, np.sqrt(8.0 * TMAX_SEARCH_FRACTION * scale / relax))
    return np.asarray(spacing, dtype=float)


def tmax_search_bound(plant: Plant) -> float:
    """Bound on how far the ``T_max`` search can miss a maximum inside a layer [K].

    max over layers of ∣θ''∣ᵢ hᵢ² / 8 with the plant's profile spacing hᵢ and the bound on
    ∣θ''∣ of :func:`tmax_spacing` (heater-driven, plus the initial state's relaxation).  With
    an initial state this is the bound at the start; it decays as the state relaxes.

    Parameters
    ----------
    plant : Plant
        The Wiener plant (its profile points, input gains and initial state).

    Returns
    -------
    float
        The largest possible miss of ``T_max`` [K].
    """
    basis, stack = plant.basis, plant.basis.stack
    rate = np.abs(plant.input_gains) + basis.rates * np.abs(plant.initial_state)
    curvature = _profile_curvature(basis, rate)
    z = plant.z_outputs[plant.layout.profile]
    edges = stack.boundaries
    worst = 0.0
    for i in range(stack.n_layers):
        inside = np.sort(z[(z >= edges[i]) & (z <= edges[i + 1])])
        inside = np.unique(np.concatenate([[edges[i]], inside, [edges[i + 1]]]))
        h = float(np.max(np.diff(inside)))
        worst = max(worst, float(curvature[i]) * h * h / 8.0)
    return worst


@dataclass(frozen=True)
class Plant:
    """Wiener model of a scene: modal thermal dynamics → curvature map.

    Use :meth:`build` to construct it.  The input u is the fraction of ``scene.heater.power``.

    Attributes
    ----------
    scene : Scene
    basis : ModalBasis
        The retained modes.
    static_correction : bool
        Whether the dropped modes' steady response is added as a feedthrough.
    curvature : CurvatureMap
        Quadrature of the static map.
    gain_per_watt : ndarray, shape (n,)
        Zₙ(z_h) / A: the modal input gain per watt of heater power [K/(s W)].
    feedthrough_per_watt : ndarray, shape (p,)
        Static correction per watt [K/W]: the exact steady profile minus the kept modes' steady
        response (zeros if disabled).  Computed here once; every watt-based model uses it.
    z_outputs : ndarray
        Output heights [m], in the groups of ``layout`` (:mod:`plant.layout`): the heater plane,
        then the profile points for ``T_max``, then the curvature quadrature nodes.
    output_matrix : ndarray, shape (p, n)
        Zₙ at ``z_outputs``.
    layout : OutputLayout
        Which output rows are the heater plane, the profile points and the curvature nodes.
    base_temperature : ndarray, shape (p,)
        The steady state with the heater off at ``z_outputs`` [°C] (the ambient, or linear
        through the series resistances between two face ambients); temperatures are this plus
        the modal rise.
    initial_state : ndarray, shape (n,)
        Modal state at t = 0 (:mod:`plant.initial_state`; zeros without ``[initial]``).
    initial_residual : ndarray, shape (p,) or None
        What the kept modes and the static correction miss of the initial rise at each output
        [K], kept as a term decaying as e^{−μ_{N+1} t} (None: nothing to keep).
    residual_rate : float
        μ_{N+1} [1/s], the decay rate of ``initial_residual`` (0 when there is none).
    input_before : float
        u at t = 0⁻ (the schedule's last level for ``orbit = true``, else 0).
    """

    scene: Scene
    basis: ModalBasis
    static_correction: bool
    curvature: CurvatureMap
    gain_per_watt: NDArray[np.float64]
    feedthrough_per_watt: NDArray[np.float64]
    z_outputs: NDArray[np.float64]
    output_matrix: NDArray[np.float64]
    layout: OutputLayout
    base_temperature: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    initial_state: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    initial_residual: NDArray[np.float64] | None = None
    residual_rate: float = 0.0
    input_before: float = 0.0

    @classmethod
    def build(
        cls,
        scene: Scene | str | dict[str, Any],
        n_modes: int = 8,
        static_correction: bool = True,
        quadrature_points: int = 4,
        basis: ModalBasis | None = None,
    ) -> Plant:
        """Construct the plant.

        Parameters
        ----------
        scene : Scene, str or dict
            Anything :func:`~plant.scene.load_scene` accepts.
        n_modes : int
            Modes kept (≥ 1).
        static_correction : bool
            Keep the dropped modes' steady contribution as a direct feedthrough (DC matching).
        quadrature_points : int
            Gauss points across each active layer.
        basis : ModalBasis, optional
            A precomputed basis of the scene's stack with at least ``n_modes`` modes (it is
            truncated; its stack is used, so the stack is not built again).

        Returns
        -------
        Plant
            The modal Wiener plant of ``scene``.
        """
        scene = load_scene(scene)
        check_one_d(scene, "plant.Plant.build")  # a strip the 1-D model is wrong for
        if basis is None:
            stack = ThermalStack.from_scene(scene)
            basis = modal_basis(stack, n_modes)
        else:
            stack = basis.stack
            contact = [layer.contact_resistance for layer in scene.layers[:-1]]
            if not np.array_equal(stack.contact, contact):
                raise ValueError(
                    f"basis: built for contact resistances {stack.contact.tolist()} m²K/W, the "
                    f"scene has {contact} (layers[i].contact_resistance): not the scene's stack"
                )
            basis = basis.truncate(n_modes)
        cmap = curvature_map(scene.layers, scene.environment.ambient, quadrature_points)
        z_h = scene.heater_z
        area = scene.heater.area
        gains = basis.shapes([z_h])[0] / area
        x0, u_before = initial_modes(scene, basis, gains * scene.heater.power)
        rise = float(steady_profile(stack, scene.heater.interface, [z_h])[0])
        spacing = tmax_spacing(basis, gains * area, rise, x0)
        z_prof = profile_points(basis, max_spacing=spacing)
        z_out = np.concatenate([[z_h], z_prof, cmap.z])
        shapes = basis.shapes(z_out)  # (p, n)
        if static_correction:
            exact = steady_profile(stack, scene.heater.interface, z_out) / area
            feed = exact - shapes @ (gains / basis.rates)
        else:
            feed = np.zeros(z_out.size)
        layout = OutputLayout(n_profile=z_prof.size, n_nodes=cmap.z.size)
        base = base_profile(stack, scene.environment.face_ambients, z_out)
        residual, rate = initial_residual(
            scene, basis, x0, u_before, z_out,
            feed if static_correction else None,
        )  # fmt: skip
        return cls(
            scene, basis, static_correction, cmap, gains, feed, z_out, shapes, layout,
            base, x0, residual, rate, u_before,
        )  # fmt: skip

    @property
    def input_gains(self) -> NDArray[np.float64]:
        """bₙ = Zₙ(z_h) q: the modal input gains per unit u (fraction of heater power) [K/s]."""
        return self.gain_per_watt * self.scene.heater.power

    @property
    def feedthrough(self) -> NDArray[np.float64]:
        """Static correction per unit u [K] at every output row (zeros if disabled)."""
        return self.feedthrough_per_watt * self.scene.heater.power

    @property
    def n_profile(self) -> int:
        """Number of profile points searched for ``T_max`` (besides the heater plane)."""
        return self.layout.n_profile

    @property
    def n_modes(self) -> int:
        """Number of retained modes."""
        return self.basis.n_modes

    @property
    def quadrature_points(self) -> int:
        """Largest number of Gauss points used in an active layer."""
        return max(self.curvature.points_per_layer, default=0)

    def outputs(self, temps: ArrayLike) -> dict[str, NDArray[np.float64]]:
        """``T_heater`` [°C], ``T_max`` [°C] and ``curvature`` [1/m] from output temperatures.

        Parameters
        ----------
        temps : array_like, shape (m, p)
            Absolute temperatures [°C] at all ``z_outputs`` rows for m samples.

        Returns
        -------
        dict of str to ndarray
            ``T_heater`` [°C], ``T_max`` [°C] and ``curvature`` [1/m], each shape (m,).
        """
        groups = self.layout.split(np.atleast_2d(np.asarray(temps, dtype=float)))
        return {
            "T_heater": groups.heater,
            "T_max": groups.profile.max(axis=-1),
            "curvature": np.asarray(self.curvature(groups.nodes), dtype=float),
        }

    def respond(
        self, starts: ArrayLike, levels: ArrayLike, t: ArrayLike, from_initial: bool = True
    ) -> dict[str, NDArray[np.float64]]:
        """Heater temperature [°C], profile maximum [°C] and curvature [1/m] at times ``t`` [s].

        ``T_max`` is the exact maximum over the heater plane and the profile points; on uniform
        grids a profile point is only evaluated where a bound on its modal series says it may
        exceed the hottest point (:func:`plant.response.modal_response`), so its cost hardly
        grows with the profile resolution.

        Parameters
        ----------
        starts, levels : array_like
            Piecewise-constant u (fraction of heater power): ``levels[k]`` from ``starts[k]``.
        t : array_like
            Output times [s].
        from_initial : bool
            Start from the scene's ``[initial]`` state (default); False starts from the
            heater-off steady state (what :func:`response_time` measures from).

        Returns
        -------
        dict of str to ndarray
            ``T_heater`` [°C], ``T_max`` [°C] and ``curvature`` [1/m] at each time of ``t``.
        """
        feed = self.feedthrough if self.static_correction else None
        profile = self.layout.profile
        dense = self.layout.dense
        rates, gains, matrix, x0 = self._augmented(from_initial)
        base = self.base_temperature
        uniform = bool(np.all(base == base[0]))
        # a non-uniform base (two face ambients) shifts each profile row by its own offset, so
        # the profile maximum is taken over evaluated rows instead of the bound-guided search
        rows_out = dense if uniform else np.r_[np.arange(matrix.shape[0])[dense],
                                               np.arange(matrix.shape[0])[profile]]  # fmt: skip
        temps, peak = modal_response(
            rates,
            gains,
            matrix[rows_out],
            starts,
            levels,
            t,
            feedthrough=None if feed is None else feed[rows_out],
            x0=x0,
            peak_matrix=matrix[profile] if uniform else None,
            peak_feedthrough=None if feed is None or not uniform else feed[profile],
        )
        rows = temps.T  # (rows, m), each time series contiguous
        if uniform:
            rows += base[0]
            assert peak is not None
            peak += base[0]
        else:
            rows += base[rows_out][:, None]
            n_dense = int(np.arange(matrix.shape[0])[dense].size)
            peak = rows[n_dense:].max(axis=0)
            rows = rows[:n_dense]
        if feed is not None and self.input_before != 0.0 and from_initial:
            peak = self._orbit_start_fix(rows, peak, np.asarray(t, dtype=float), feed)
        heater, nodes = self.layout.split_dense(rows.T)
        return {
            "T_heater": heater,
            "T_max": peak,
            "curvature": self.curvature(nodes),
        }

    def _augmented(
        self, from_initial: bool = True
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], Any]:
        """Rates, gains, output matrix and x(0), with the initial residual as one extra term."""
        rates, gains, matrix = self.basis.rates, self.input_gains, self.output_matrix
        if self.scene.initial is None or not from_initial:
            return rates, gains, matrix, None
        if self.initial_residual is None:
            return rates, gains, matrix, self.initial_state
        return (
            np.append(rates, self.residual_rate),
            np.append(gains, 0.0),
            np.hstack([matrix, self.initial_residual[:, None]]),
            np.append(self.initial_state, 1.0),
        )

    def _orbit_start_fix(
        self,
        rows: NDArray[np.float64],
        peak: NDArray[np.float64],
        t: NDArray[np.float64],
        feed: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        """At t = 0 on an orbit that ends heated, the feedthrough uses u(0⁻), not 0."""
        zero = np.flatnonzero(t == 0.0)
        if zero.size == 0:
            return peak
        u0 = self.input_before
        rows[:, zero] += (feed[self.layout.dense] * u0)[:, None]
        prof = self.layout.profile
        start = self.output_matrix[prof] @ self.initial_state + feed[prof] * u0
        if self.initial_residual is not None:
            start = start + self.initial_residual[prof]
        peak = np.array(peak, dtype=float)
        peak[zero] = float(np.max(start + self.base_temperature[prof]))
        return peak

    def steady(self, u: float = 1.0) -> dict[str, float]:
        """Steady heater temperature [°C], ``T_max`` [°C] and curvature [1/m] at constant u.

        Uses the exact steady profile (independent of the truncation).

        Parameters
        ----------
        u : float
            Heater level, fraction of ``heater.power`` [-].

        Returns
        -------
        dict of str to float
            ``T_heater`` [°C], ``T_max`` [°C], ``curvature`` [1/m].
        """
        stack = self.basis.stack
        theta = steady_profile(stack, self.scene.heater.interface, self.z_outputs)
        temps = theta * self.scene.heater.flux * u + self.base_temperature
        out = self.outputs(temps[None, :])
        return {key: float(val[0]) for key, val in out.items()}

    def simulate(self, schedule: Schedule | None = None, times: ArrayLike | None = None) -> Result:
        """Simulate a schedule (default: the scene's) at ``times`` (default: the scene's grid).

        Parameters
        ----------
        schedule : Schedule, optional
            The heater schedule (default: the scene's).
        times : array_like, optional
            Output times [s] (default: ``scene.simulation.times``).

        Returns
        -------
        Result
            ``T_heater``, ``T_max`` [°C] and ``curvature`` [1/m] at the times, and ``info``.
        """
        start = time.perf_counter()
        t = self.scene.simulation.times if times is None else np.asarray(times, dtype=float)
        return self.run(simulation_segments(self.scene, t, schedule), t, start)

    def run(
        self, segments: HeaterSegments, t: NDArray[np.float64], start: float | None = None
    ) -> Result:
        """Simulate the input ``segments`` at output times ``t`` [s] (what :meth:`simulate` runs).

        Parameters
        ----------
        segments : HeaterSegments
            The input (:func:`plant.drive.simulation_segments`: up to the later of the last
            output time and the scene's duration).
        t : ndarray
            Output times [s].
        start : float, optional
            ``time.perf_counter()`` at which the call began (``info["wall_time_s"]`` counts
            from there; default now).

        Returns
        -------
        Result
            The outputs at ``t`` (``T_heater``, ``T_max`` [°C], ``curvature`` [1/m]) and ``info``.
        """
        begun = time.perf_counter() if start is None else start
        out = self.respond(segments.starts, segments.levels, t)
        info: dict[str, Any] = {
            "model": "modal",
            "n_modes": self.n_modes,
            "static_correction": self.static_correction,
            "quadrature_points": self.quadrature_points,
            "profile_points": self.n_profile,
            "segments": int(segments.starts.size),
            "slowest_time_constant_s": float(1.0 / self.basis.rates[0]),
        }
        info["wall_time_s"] = time.perf_counter() - begun
        return Result(t, out["T_heater"], out["T_max"], out["curvature"], info)


def initial_modes(
    scene: Scene, basis: ModalBasis, gains: NDArray[np.float64]
) -> tuple[NDArray[np.float64], float]:
    """x(0) of the kept modes and u(0⁻) for the scene's ``[initial]`` (zeros and 0 without).

    Parameters
    ----------
    scene : Scene
        Its ``[initial]`` (``orbit``: the start of the heater schedule's periodic orbit).
    basis : ModalBasis
        The kept modes.
    gains : ndarray
        Their input gains per unit u [K/s].

    Returns
    -------
    x0 : ndarray
        Modal amplitudes at t = 0, shape ``(basis.n_modes,)``.
    u_before : float
        The drive just before t = 0 [-] (nonzero only on an orbit that ends heated).
    """
    if scene.initial is None:
        return np.zeros(basis.n_modes), 0.0
    if scene.initial.kind == "orbit":
        return orbit_modal_state(scene, basis.rates, gains)
    return initial_modal_state(scene, basis), 0.0


def initial_residual(
    scene: Scene,
    basis: ModalBasis,
    x0: NDArray[np.float64],
    u_before: float,
    z_out: ArrayLike,
    feed: NDArray[np.float64] | None,
) -> tuple[NDArray[np.float64] | None, float]:
    """The initial residual at heights ``z_out`` [K] and its rate μ_{N+1} [1/s].

    What the kept modes (state ``x0``) and the static correction ``feed`` (per unit u at
    ``z_out``; None: off, then there is no residual) miss of the initial rise, see
    :mod:`plant.initial_state`; ``u_before`` is u(0⁻).

    Parameters
    ----------
    scene : Scene
        Its ``[initial]`` and heater.
    basis : ModalBasis
        The kept modes (N of them).
    x0 : ndarray
        Their state at t = 0 (:func:`initial_modes`).
    u_before : float
        The drive just before t = 0 [-].
    z_out : array_like
        Output heights [m].
    feed : ndarray or None
        The static correction per unit u at ``z_out`` [K]; None when it is off.

    Returns
    -------
    residual : ndarray or None
        The missed rise at t = 0 at each height [K]; None without ``[initial]`` or correction.
    rate : float
        μ_{N+1}, the rate it decays at [1/s] (0 with no residual).
    """
    n, stack = basis.n_modes, basis.stack
    if scene.initial is None or feed is None:
        return None, 0.0
    z = np.asarray(z_out, dtype=float)
    if scene.initial.kind == "orbit":
        # the dropped modes' departure from their quasi-static value D·u(0⁻), from a
        # larger basis (the modes beyond it have settled to e^{-μ Δ} of their values)
        big = modal_basis(stack, max(4 * n, n + 32))
        big_gains = big.shapes([scene.heater_z])[0] * scene.heater.flux
        x_big, _ = orbit_modal_state(scene, big.rates, big_gains)
        lag = x_big[n:] - big_gains[n:] * u_before / big.rates[n:]
        residual = big.shapes(z)[:, n:] @ lag
    else:
        residual = initial_rise(scene, stack, z) - basis.shapes(z) @ x0
    return residual, float(modal_rates(stack, n + 1)[-1])


def response_time(plant: Plant, fraction: float = 0.8, u: float = 1.0) -> float | None:
    """Heating time [s] at which the curvature first reaches ``fraction`` of its steady value.

    Heating starts from the steady state with the heater off (the scene's ``[initial]`` is not
    used: the response time is a property of the strip, as in the seed paper).

    Parameters
    ----------
    plant : Plant
    fraction : float
        Fraction of the steady curvature (0.8 is the seed paper's definition).
    u : float
        Constant input (fraction of heater power) applied from t = 0.

    Returns
    -------
    float or None
        The time [s], or ``None`` when the steady curvature is 0 to rounding (below 1e-12 of
        the curvature a unit strain across the stack's thickness would give: nothing to
        respond; e.g. a one-point quadrature of a layer whose shrink is symmetric about the
        strip's mid-plane gives ~1e-16 1/m, whose crossings are rounding noise).
    """
    if not 0.0 < fraction < 1.0:
        raise ValueError(f"fraction must lie in (0, 1), got {fraction!r}")
    from scipy.optimize import brentq

    steady = plant.steady(u)["curvature"]
    thickness = sum(layer.thickness for layer in plant.scene.layers)
    if abs(steady) <= 1e-12 / thickness:
        return None
    target = fraction * abs(steady)
    starts, levels = np.array([0.0]), np.array([float(u)])

    def gap(t: float) -> float:
        out = plant.respond(starts, levels, [t], from_initial=False)
        return float(np.abs(out["curvature"][0]) - target)

    # e^{-40} of the slowest mode is left at the end of the scan: the crossing lies inside
    horizon = 40.0 / float(plant.basis.rates[0])
    grid = np.linspace(0.0, horizon, 4001)
    kappa = np.abs(plant.respond(starts, levels, grid, from_initial=False)["curvature"])
    above = np.nonzero(kappa >= target)[0]
    if above.size == 0:
        return None
    i = int(above[0])
    if i == 0:
        return 0.0
    return float(brentq(gap, grid[i - 1], grid[i], xtol=1e-12 * horizon, rtol=1e-12))
