"""Figures for results (matplotlib is imported only here).

One styling for every plot the package makes (the CLI's ``simulate --plot``, the design
experiments' band-tracking figures, ``lcegait reproduce``): the radius on a log axis whose limits
come from the data (at most :data:`RADIUS_DECADES` decades, so a band stays readable; what lies
above is masked and named in the panel, never silently clipped), the target band with its
:data:`BAND_TOLERANCE`, the start-up cycles shaded, heater power [W] and temperature [°C] panels
under the radius, and one legend for the figure.  Figures are built on
:class:`matplotlib.figure.Figure` directly (no pyplot state, no backend switch), returned by the
``*_figure`` functions and saved by the ``plot_*`` ones.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from plant import Result

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from controllers import ClosedLoopResult

__all__ = [
    "BAND_TOLERANCE",
    "RADIUS_DECADES",
    "band_tracking_figure",
    "draw_band",
    "figure_legend",
    "fit_radius_axes",
    "new_figure",
    "plot_band_tracking",
    "plot_results",
    "results_figure",
    "save_figure",
    "slot_mean_power",
    "startup_span",
]

#: Relative tolerance drawn around the target band [-]: the ``slack`` of
#: :func:`controllers.band_check`, which judges a run as holding the band.
BAND_TOLERANCE = 0.02

#: Largest span of a radius axis [decades]: a flat strip's radius tends to infinity, and a log
#: axis down to the band and up to every start-up value would squash the band to a sliver.
RADIUS_DECADES = 2.0

_BAND_COLOR = "tab:green"
_STARTUP_COLOR = "0.6"


def new_figure(
    nrows: int, ncols: int, figsize: tuple[float, float], **subplots: Any
) -> tuple[Figure, NDArray[Any]]:
    """A constrained-layout figure and its axes as a 2-D array (no pyplot state).

    Parameters
    ----------
    nrows, ncols : int
        Grid of axes.
    figsize : (float, float)
        Size [inch].
    **subplots
        Passed to :meth:`matplotlib.figure.Figure.subplots` (``sharex``, ``sharey``, ...).

    Returns
    -------
    (Figure, ndarray of Axes)
        The figure and its axes, shape (nrows, ncols).
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False, **subplots)
    return fig, axes


def save_figure(fig: Figure, path: str | Path, dpi: int = 120) -> Path:
    """Write ``fig`` as an image (format from the suffix; parent folders are created).

    Parameters
    ----------
    fig : Figure
        The figure.
    path : str or Path
        Output file.
    dpi : int
        Resolution [dots per inch].

    Returns
    -------
    Path
        The written file.
    """
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi, bbox_inches="tight")  # nothing cut at the edges (legends)
    return out


def draw_band(
    ax: Axes, band: tuple[float, float], tolerance: float = BAND_TOLERANCE, name: str = "band"
) -> None:
    """Shade a radius band [mm] and draw its tolerance edges as dashed lines.

    Parameters
    ----------
    ax : Axes
        A radius axes.
    band : (float, float)
        Band (low, high) [mm].
    tolerance : float
        Relative tolerance [-]: the lines are at ``low·(1 − tolerance)`` and
        ``high·(1 + tolerance)`` (at the band's edges, unlabelled, for 0).
    name : str
        Legend label's start (``"<name> low–high mm"``, ``"<name> ±2 %"``).
    """
    low, high = band
    ax.axhspan(low, high, color=_BAND_COLOR, alpha=0.15, lw=0, label=f"{name} {low:g}–{high:g} mm")
    label = f"{name} ±{tolerance:.0%}" if tolerance > 0 else "_band edge"
    for edge in (low * (1.0 - tolerance), high * (1.0 + tolerance)):
        ax.axhline(edge, color=_BAND_COLOR, ls="--", lw=0.8, label=label)


def startup_span(result: ClosedLoopResult) -> tuple[float, float, int]:
    """Time span [s] of a closed-loop run's start-up cycles and their number.

    The start-up cycles are those the run's summary leaves out (``cycles_total`` −
    ``cycles_evaluated``); the span runs from the first cycle's start to the first evaluated
    cycle's start (the run's end when no cycle is evaluated).

    Parameters
    ----------
    result : ClosedLoopResult
        A run of :func:`controllers.simulate_closed_loop`.

    Returns
    -------
    (float, float, int)
        Start [s], end [s] and the number of start-up cycles (0 gives an empty span).
    """
    cycles = result.cycles
    n = int(result.summary.get("cycles_total", len(cycles))) - int(
        result.summary.get("cycles_evaluated", len(cycles))
    )
    if n <= 0 or not cycles:
        return float(result.t[0]), float(result.t[0]), 0
    end = cycles[n].start if n < len(cycles) else float(result.t[-1])
    return float(cycles[0].start), float(end), n


def slot_mean_power(
    t: NDArray[np.float64], power: NDArray[np.float64], edges: ArrayLike
) -> NDArray[np.float64]:
    """Mean heater power [W] over each window between consecutive ``edges`` [s].

    ``power[i]`` holds on [t[i], t[i+1]), so the energy is piecewise linear in time and the
    means are exact (a PWM heater's on/off power averaged over its slots: duty × capability).

    Parameters
    ----------
    t : ndarray
        Sample times [s].
    power : ndarray
        Power on [t[i], t[i+1]) [W].
    edges : array_like
        Window edges [s], increasing, inside [t[0], t[-1]].

    Returns
    -------
    ndarray
        One mean per window [W] (``len(edges) − 1`` values).
    """
    edges = np.asarray(edges, dtype=float)
    energy = np.concatenate([[0.0], np.cumsum(power[:-1] * np.diff(t))])
    return np.asarray(np.diff(np.interp(edges, t, energy)) / np.diff(edges), dtype=float)


def _runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """(first, last) index of every run of True in ``mask``."""
    padded = np.concatenate([[False], mask, [False]]).astype(int)
    change = np.flatnonzero(np.diff(padded))
    return [(int(a), int(b) - 1) for a, b in zip(change[::2], change[1::2], strict=True)]


def _off_scale_notes(lines: Sequence[tuple[str, NDArray[np.float64], NDArray[np.bool_]]]) -> str:
    """Which line left the axes when: (label, x, mask) per line, condensed past three lines."""
    if len(lines) > 3:
        first = min(float(x[m][0]) for _, x, m in lines)
        last = max(float(x[m][-1]) for _, x, m in lines)
        return f"{len(lines)} lines, within {first:.3g}–{last:.3g} s"
    notes = []
    for label, x, mask in lines:
        spans = [f"{x[a]:.3g}–{x[b]:.3g} s" for a, b in _runs(mask)]
        more = f" +{len(spans) - 2} more" if len(spans) > 2 else ""
        notes.append(f"{label}: {', '.join(spans[:2])}{more}")
    return "\n".join(notes)


def _radius_ticks(ax: Axes, low: float, high: float, band: tuple[float, float] | None) -> None:
    import matplotlib.ticker

    decades = range(int(np.floor(np.log10(low))), int(np.ceil(np.log10(high))) + 1)
    ticks = [10.0**k for k in decades] + [1.0 * v for v in band or ()]
    if sum(low <= v <= high for v in ticks) < 3:  # a narrow axis: 2 and 5 per decade too
        ticks += [m * 10.0**k for k in decades for m in (2.0, 5.0)]
    keep = sorted({v for v in ticks if low <= v <= high})
    if band is not None:  # a decade tick crowding a band edge goes
        keep = [v for v in keep if v in band or all(abs(np.log10(v / b)) > 0.15 for b in band)]
    ax.set_yticks(keep)
    ax.yaxis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
    ax.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())


def fit_radius_axes(
    axes: Sequence[Axes],
    band: tuple[float, float] | None = None,
    decades: float = RADIUS_DECADES,
) -> tuple[float, float]:
    """Log radius axes [mm] with common limits from every line drawn on them, nothing clipped.

    The limits span the finite radii of all lines on ``axes`` (band and tolerance lines
    included, so the band is always in view) with a 15 % margin, but at most ``decades`` above
    the lowest.  Points above the top (a nearly flat strip; ``inf`` = flat) are masked, not
    drawn past the frame, and each axes says which line left it and when (in its right-hand
    title, ``ax.get_title(loc="right")``).

    Parameters
    ----------
    axes : sequence of Axes
        Radius axes that share limits (call after drawing every line on them).
    band : (float, float), optional
        Target band [mm]: its edges become tick labels.
    decades : float
        Largest span of the axis [decades].

    Returns
    -------
    (float, float)
        The limits (bottom, top) [mm].
    """
    values = [np.asarray(line.get_ydata(), dtype=float) for ax in axes for line in ax.get_lines()]
    finite = np.concatenate([v[np.isfinite(v) & (v > 0)] for v in values] or [np.ones(0)])
    if finite.size == 0:
        finite = np.array([1.0, 10.0**decades])
    bottom = float(finite.min()) / 1.15
    top = min(float(finite.max()) * 1.15, bottom * 10.0**decades)
    for ax in axes:
        off: list[tuple[str, NDArray[np.float64], NDArray[np.bool_]]] = []
        for line in ax.get_lines():
            y = np.array(line.get_ydata(), dtype=float)
            above = (y > top) | np.isposinf(y)  # NaN stays NaN: a gap, not an excursion
            if np.any(above):
                off.append((str(line.get_label()), np.asarray(line.get_xdata(), float), above))
                y[above] = np.nan
                line.set_ydata(y)
        ax.set_yscale("log")
        ax.set_ylim(bottom, top)
        _radius_ticks(ax, bottom, top, band)
        if off:  # above the frame, where it covers no trace
            shown = f"{top:.0f}" if top >= 100 else f"{top:.3g}"
            note = f"above {shown} mm (∞ = flat), not drawn:\n" + _off_scale_notes(off)
            ax.set_title(note, loc="right", fontsize=6.5, color="0.25")
    return bottom, top


def figure_legend(fig: Figure, ncols: int = 4) -> None:
    """One legend for the whole figure below its axes, each label once.

    Parameters
    ----------
    fig : Figure
        The figure; labels starting with ``_`` (matplotlib's unlabelled artists) are skipped.
    ncols : int
        Legend columns.
    """
    entries: dict[str, Any] = {}
    for ax in fig.axes:
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            entries.setdefault(label, handle)
    fig.legend(
        list(entries.values()),
        list(entries),
        loc="outside lower center",
        ncols=min(ncols, max(1, len(entries))),
        fontsize=8,
        frameon=False,
    )


def _power_panel(ax: Axes, t: NDArray[np.float64], power: NDArray[np.float64]) -> None:
    ax.fill_between(t, power, step="post", color="tab:orange", alpha=0.25, lw=0)
    ax.step(t, power, where="post", color="tab:orange", lw=0.6, label="heater power")
    ax.set_ylim(0.0, max(float(np.max(power)), 1e-12) * 1.15)
    ax.set_ylabel("power [W]")


def _run_styles(n: int) -> list[dict[str, Any]]:
    """Line styles of ``n`` overlaid runs.

    The first is wide and pale under the others, which are dashed, so a model that matches its
    reference does not hide it.
    """
    if n == 1:
        return [{"color": "tab:blue", "lw": 1.1, "ls": "-"}]
    colors = ["tab:blue", "tab:red", "tab:purple", "tab:brown", "tab:cyan"]
    first = {"color": "0.2", "lw": 3.0, "ls": "-", "alpha": 0.35}
    rest = [{"color": colors[i % len(colors)], "lw": 1.1, "ls": "--"} for i in range(n - 1)]
    return [first, *rest]


def results_figure(
    results: Sequence[Result],
    labels: Sequence[str],
    title: str = "",
    band_mm: tuple[float, float] | None = None,
    power: tuple[ArrayLike, ArrayLike] | None = None,
) -> Figure:
    """Radius [mm], heater power [W] and temperatures [°C] versus time [s] of several runs.

    Parameters
    ----------
    results : sequence of Result
        Runs to overlay (e.g. the reference solver and the modal model).
    labels : sequence of str
        Legend label per run.
    title : str
        Figure title.
    band_mm : (float, float), optional
        Target band to draw with its :data:`BAND_TOLERANCE` [mm].
    power : (array_like, array_like), optional
        The heater input as segment starts [s] and power on each [W] (the last holds to the
        end); drawn in a power panel under the radius.

    Returns
    -------
    Figure
        Axes: radius, [power,] temperature; one legend below them.
    """
    rows = 3 if power is not None else 2
    fig, grid = new_figure(rows, 1, (7.0, 2.0 + 1.8 * rows), sharex=True)
    ax_r, ax_t = grid[0, 0], grid[-1, 0]
    t_end = max(float(res.t[-1]) for res in results)
    for res, label, style in zip(results, labels, _run_styles(len(results)), strict=True):
        ax_r.plot(res.t, res.radius_mm, label=label, **style)
        ax_t.plot(res.t, res.T_heater, label=f"{label}: heater plane", **style)
        dotted = {**style, "ls": ":", "lw": min(style["lw"], 1.2)}
        ax_t.plot(res.t, res.T_max, label=f"{label}: max over z", **dotted)
    if band_mm is not None:
        draw_band(ax_r, band_mm)
    fit_radius_axes([ax_r], band_mm)
    ax_r.set_ylabel("radius [mm]")
    if power is not None:
        starts, watts = (np.asarray(v, dtype=float) for v in power)
        keep = starts < t_end
        _power_panel(grid[1, 0], np.append(starts[keep], t_end), np.append(watts[keep], 0.0))
    ax_t.set_ylabel("temperature [°C]")
    ax_t.set_xlabel("time [s]")
    ax_t.set_xlim(min(float(res.t[0]) for res in results), t_end)
    if title:
        fig.suptitle(title)
    figure_legend(fig, ncols=3)
    return fig


def plot_results(
    results: Sequence[Result],
    labels: Sequence[str],
    path: str | Path,
    title: str = "",
    band_mm: tuple[float, float] | None = None,
    power: tuple[ArrayLike, ArrayLike] | None = None,
) -> Path:
    """Save :func:`results_figure` as a PNG.

    Parameters
    ----------
    results : sequence of Result
        One or more runs to overlay.
    labels : sequence of str
        Legend label per run.
    path : str or Path
        Output file (parent folders are created).
    title : str
        Figure title.
    band_mm : (float, float), optional
        Target band [mm].
    power : (array_like, array_like), optional
        Heater segment starts [s] and power [W] (see :func:`results_figure`).

    Returns
    -------
    Path
        The written file.
    """
    return save_figure(results_figure(results, labels, title, band_mm, power), path)


def _tracking_column(
    column: NDArray[Any], res: ClosedLoopResult, band: tuple[float, float], tolerance: float
) -> None:
    ax_r, ax_p, ax_t = column
    start, end, n = startup_span(res)
    for ax in column:
        if n:
            label = f"start-up ({n} cycle{'s' if n > 1 else ''})"
            ax.axvspan(start, end, color=_STARTUP_COLOR, alpha=0.15, lw=0, label=label)
    draw_band(ax_r, band, tolerance)
    ax_r.plot(res.t, res.radius_mm, color="tab:blue", lw=0.8, label="radius")
    if res.t_measured.size > 1:
        edges = np.append(res.t_measured, res.t[-1])
        mean = slot_mean_power(res.t, res.power, edges)
        ax_p.fill_between(edges, np.append(mean, 0.0), step="post", color="tab:orange", alpha=0.3)
        ax_p.step(
            edges,
            np.append(mean, mean[-1]),
            where="post",
            color="tab:orange",
            lw=0.6,
            label="heater power (slot mean)",
        )
    ax_t.plot(res.t, res.T_heater, color="tab:red", lw=0.8, label="heater plane")
    ax_t.plot(res.t, res.T_max, color="0.25", ls=":", lw=0.8, label="max over thickness")
    limit = res.summary.get("temperature_limit_C")
    if limit is not None:
        ax_t.axhline(float(limit), color="k", ls="--", lw=0.8, label=f"limit {limit:g} °C")


def band_tracking_figure(
    title: str,
    results: Mapping[str, ClosedLoopResult],
    band: tuple[float, float],
    tolerance: float = BAND_TOLERANCE,
) -> Figure:
    """Closed-loop runs side by side: radius [mm], heater power [W], temperatures [°C].

    One column per run; rows share their axis.  The radius panel draws the band with its
    tolerance and masks (and names) what lies above its top (see :func:`fit_radius_axes`);
    the start-up cycles (:func:`startup_span`) are shaded in every panel; the power panel shows
    the mean power of each control slot (duty × capability); the temperature panel the heater
    plane, the maximum over the thickness and the run's temperature limit, if any.

    Parameters
    ----------
    title : str
        Figure title.
    results : mapping of str to ClosedLoopResult
        Column title → run.
    band : (float, float)
        Target band [mm].
    tolerance : float
        Relative band tolerance [-] (default :data:`BAND_TOLERANCE`).

    Returns
    -------
    Figure
        Axes in a 3 × len(results) grid; one legend below them.
    """
    n = len(results)
    fig, grid = new_figure(3, n, (0.6 + 3.2 * n, 6.6), sharex=True, sharey="row")
    for col, (name, res) in enumerate(results.items()):
        _tracking_column(grid[:, col], res, band, tolerance)
        grid[0, col].set_title(name, loc="left", fontsize=10, fontweight="bold")
        grid[2, col].set_xlabel("time [s]")
    fit_radius_axes(list(grid[0]), band)
    peak = max(float(np.max(res.power, initial=0.0)) for res in results.values())
    grid[1, 0].set_ylim(0.0, max(peak, 1e-12) * 1.12)
    grid[0, 0].set_ylabel("radius [mm]")
    grid[1, 0].set_ylabel("power [W]")
    grid[2, 0].set_ylabel("temperature [°C]")
    t_end = max(float(res.t[-1]) for res in results.values())
    grid[0, 0].set_xlim(min(float(res.t[0]) for res in results.values()), t_end)
    fig.suptitle(title)
    figure_legend(fig, ncols=5)
    return fig


def plot_band_tracking(
    path: Path, title: str, results: dict[str, ClosedLoopResult], band: tuple[float, float]
) -> Path:
    """Save :func:`band_tracking_figure` of several closed-loop runs as a PNG.

    Parameters
    ----------
    path : Path
        Output PNG (parent folders are created).
    title : str
        Figure title.
    results : dict of str to ClosedLoopResult
        Column title → run.
    band : (float, float)
        Radius band [mm].

    Returns
    -------
    Path
        The written file.
    """
    return save_figure(band_tracking_figure(title, results, band), path, dpi=110)
