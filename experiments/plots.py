"""Figures for results (matplotlib is imported only here)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from plant import Result

if TYPE_CHECKING:  # pragma: no cover
    from controllers import ClosedLoopResult

__all__ = ["plot_band_tracking", "plot_results"]


def plot_results(
    results: Sequence[Result],
    labels: Sequence[str],
    path: str | Path,
    title: str = "",
    band_mm: tuple[float, float] | None = None,
) -> Path:
    """Plot heater/max temperature [°C] and radius [mm] versus time [s] and save a PNG.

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
        Radius band to shade [mm].

    Returns
    -------
    Path
        The written file.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig, (ax_t, ax_r) = plt.subplots(2, 1, figsize=(7.0, 6.0), sharex=True)
    for res, label in zip(results, labels, strict=True):
        (line,) = ax_t.plot(res.t, res.T_heater, label=f"{label}: heater plane")
        ax_t.plot(res.t, res.T_max, ls=":", color=line.get_color(), label=f"{label}: max over z")
        radius = np.where(np.isfinite(res.radius_mm), res.radius_mm, np.nan)
        ax_r.plot(res.t, radius, color=line.get_color(), label=label)
    if band_mm is not None:
        ax_r.axhspan(band_mm[0], band_mm[1], color="tab:green", alpha=0.15, label="target band")
    ax_t.set_ylabel("temperature [°C]")
    ax_t.legend(fontsize=8)
    ax_r.set_yscale("log")
    ax_r.set_ylabel("radius of curvature [mm]")
    ax_r.set_xlabel("time [s]")
    ax_r.legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def plot_band_tracking(
    path: Path, title: str, results: dict[str, ClosedLoopResult], band: tuple[float, float]
) -> Path:
    """Radius [mm] versus time [s] of several closed-loop runs, one panel each, band shaded.

    Parameters
    ----------
    path : Path
        Output PNG (parent folders are created).
    title : str
        Figure title.
    results : dict of str to ClosedLoopResult
        Panel label → run.
    band : (float, float)
        Radius band [mm].

    Returns
    -------
    Path
        The written file.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    fig, axes = plt.subplots(len(results), 1, figsize=(8.0, 2.2 * len(results)), sharex=True)
    for ax, (name, res) in zip(np.atleast_1d(axes), results.items(), strict=True):
        r = np.where(np.isfinite(res.radius_mm), res.radius_mm, np.nan)
        ax.axhspan(band[0], band[1], color="tab:green", alpha=0.15)
        ax.plot(res.t, r, lw=0.8)
        ax.set_yscale("log")
        ax.set_ylim(band[0] * 0.6, band[1] * 2.5)
        ax.set_yticks([band[0], 10.0, band[1]])
        ax.yaxis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
        ax.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_ylabel("radius [mm]")
        ax.set_title(f"{name}", fontsize=9)
    np.atleast_1d(axes)[-1].set_xlabel("time [s]")
    fig.suptitle(title)
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out
