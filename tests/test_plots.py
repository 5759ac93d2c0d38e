"""The package's figures: legend, band with tolerance, start-up, power/temperature, no clipping."""

from __future__ import annotations

import inspect
import itertools
from typing import Any

import numpy as np
import pytest

import plant
from controllers import band_check, design_controllers
from experiments import cli, paper, plots
from experiments.cases import run_case

# gait-default's [control] table, written out so the expectations do not come from the code
BAND = (4.2, 27.4)
PERIOD_S = 25.0
POWER_MAX_W = 0.4
STARTUP_CYCLES = 3


@pytest.fixture(scope="module")
def runs() -> dict[str, Any]:
    scene = plant.load_scene("gait-default")
    controllers = design_controllers(scene, ("feedforward", "pi"))
    return {name: run_case(scene, ctl, {}, {}, cycles=2) for name, ctl in controllers.items()}


@pytest.fixture(scope="module")
def tracking(runs):
    return plots.band_tracking_figure("gait-default: nominal", runs, BAND)


def _legend_labels(fig) -> list[str]:
    assert len(fig.legends) == 1, "one legend for the figure"
    return [text.get_text() for text in fig.legends[0].get_texts()]


def _assert_nothing_clipped(ax) -> None:
    """Every finite point of every line lies inside the axes' limits."""
    (y0, y1), (x0, x1) = ax.get_ylim(), ax.get_xlim()
    for line in ax.get_lines():
        y = np.asarray(line.get_ydata(), dtype=float)
        x = np.asarray(line.get_xdata(), dtype=float)
        assert not np.any(np.isinf(y)), line.get_label()
        shown = np.isfinite(y)
        assert np.all((y[shown] >= y0) & (y[shown] <= y1)), line.get_label()
        if line.get_transform().contains_branch(ax.transData):  # not an axhline
            assert np.all((x[shown] >= x0 - 1e-9) & (x[shown] <= x1 + 1e-9)), line.get_label()


def test_tolerance_is_the_band_checks_slack() -> None:
    assert plots.BAND_TOLERANCE == inspect.signature(band_check).parameters["slack"].default


def test_band_tracking_has_a_legend_with_every_element(tracking) -> None:
    labels = _legend_labels(tracking)
    for expected in (
        "radius",
        "band 4.2–27.4 mm",
        "band ±2%",
        "start-up (3 cycles)",
        "heater power (slot mean)",
        "heater plane",
        "max over thickness",
        "limit 120 °C",
    ):
        assert expected in labels
    assert len(labels) == len(set(labels)), "each label once"


def test_band_tracking_draws_the_band_and_its_tolerance(tracking) -> None:
    grid = np.array(tracking.axes).reshape(3, 2)
    for ax in grid[0]:
        edges = sorted(
            line.get_ydata()[0] for line in ax.get_lines() if line.get_label() == "band ±2%"
        )
        assert edges == pytest.approx([4.2 * 0.98, 27.4 * 1.02], rel=1e-12)
        (band,) = [p for p in ax.patches if p.get_label() == "band 4.2–27.4 mm"]
        assert (band.get_y(), band.get_y() + band.get_height()) == pytest.approx(BAND)
        low, high = ax.get_ylim()
        assert low < 4.2 * 0.98 and high > 27.4 * 1.02, "the band is in view"
        assert ax.get_yscale() == "log"


def test_band_tracking_shades_the_start_up_cycles_in_every_panel(tracking) -> None:
    for ax in tracking.axes:
        (span,) = [p for p in ax.patches if p.get_label().startswith("start-up")]
        assert span.get_x() == pytest.approx(0.0, abs=1e-9)
        assert span.get_x() + span.get_width() == pytest.approx(STARTUP_CYCLES * PERIOD_S)


def test_band_tracking_has_power_and_temperature_panels_with_units(tracking, runs) -> None:
    grid = np.array(tracking.axes).reshape(3, 2)
    assert [ax.get_ylabel() for ax in grid[:, 0]] == [
        "radius [mm]",
        "power [W]",
        "temperature [°C]",
    ]
    assert all(ax.get_xlabel() == "time [s]" for ax in grid[2])
    for ax, res in zip(grid[1], runs.values(), strict=True):
        (power,) = [line for line in ax.get_lines() if line.get_label().startswith("heater power")]
        # a PWM slot delivers duty × capability on average (nominal plant: the full 0.4 W)
        np.testing.assert_allclose(power.get_ydata()[:-1], res.duty * POWER_MAX_W, atol=1e-12)
        assert ax.get_ylim()[0] == 0.0 and ax.get_ylim()[1] > np.max(res.power)


def test_band_tracking_clips_nothing_and_names_what_it_leaves_out(tracking, runs) -> None:
    for ax in tracking.axes:
        _assert_nothing_clipped(ax)
    grid = np.array(tracking.axes).reshape(3, 2)
    top = grid[0, 0].get_ylim()[1]
    for ax, res in zip(grid[0], runs.values(), strict=True):
        (line,) = [ln for ln in ax.get_lines() if ln.get_label() == "radius"]
        y = np.asarray(line.get_ydata(), dtype=float)
        r = res.radius_mm
        left_out = ~(r <= top)  # above the top, or infinite (the flat strip at t = 0)
        assert left_out[0] and np.isinf(r[0]), "the run starts flat"
        np.testing.assert_array_equal(np.isnan(y), left_out)
        np.testing.assert_array_equal(y[~left_out], r[~left_out])
        note = ax.get_title(loc="right")
        assert "not drawn" in note and "radius: 0–" in note


def test_band_tracking_png_is_written(tmp_path, runs) -> None:
    out = plots.plot_band_tracking(tmp_path / "sub" / "r.png", "t", runs, BAND)
    assert out == tmp_path / "sub" / "r.png" and out.stat().st_size > 10_000


def test_fit_radius_axes_limits_from_the_data_and_a_note() -> None:
    _, grid = plots.new_figure(1, 2, (6.0, 3.0))
    t = np.arange(6.0)
    grid[0, 0].plot(t, [np.inf, 1e5, 500.0, 50.0, 5.0, 4.0], label="run")
    grid[0, 1].plot(t, [5.0, 8.0, 12.0, 20.0, 12.0, 8.0], label="calm")
    bottom, top = plots.fit_radius_axes([grid[0, 0]])
    assert (bottom, top) == pytest.approx((4.0 / 1.15, 4.0 / 1.15 * 100.0))
    y = grid[0, 0].get_lines()[0].get_ydata()
    np.testing.assert_array_equal(np.isnan(y), [True, True, True, False, False, False])
    assert grid[0, 0].get_title(loc="right").endswith("run: 0–2 s")
    assert plots.fit_radius_axes([grid[0, 1]]) == pytest.approx((5.0 / 1.15, 20.0 * 1.15))
    assert grid[0, 1].get_title(loc="right") == ""
    for ax in grid[0]:
        _assert_nothing_clipped(ax)


def test_slot_mean_power_against_a_brute_force_average() -> None:
    t = np.array([0.0, 0.2, 0.5, 0.7, 1.0, 1.5])
    power = np.array([0.4, 0.0, 0.4, 0.0, 0.3, 0.0])
    fine = np.linspace(0.0, 1.5, 150_001)[:-1] + 0.5e-5  # midpoints of 10 µs steps
    level = power[np.searchsorted(t, fine, side="right") - 1]
    edges = [0.0, 0.5, 1.0, 1.5]
    brute = [level[(fine >= a) & (fine < b)].mean() for a, b in itertools.pairwise(edges)]
    np.testing.assert_allclose(plots.slot_mean_power(t, power, edges), brute, atol=1e-9)


@pytest.fixture(scope="module")
def simulate_figure(tmp_path_factory) -> Any:
    data = plant.scene_to_dict(plant.load_scene("gait-default"))
    data["name"] = "short-gait"
    data["simulation"]["duration"] = 30.0
    folder = tmp_path_factory.mktemp("sim")
    plant.dump_scene_toml(data, folder / "s.toml")
    seen: list[Any] = []
    save = plots.save_figure

    def keep(fig: Any, path: Any, dpi: int = 120) -> Any:
        seen.append(fig)
        return save(fig, path, dpi)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(plots, "save_figure", keep)
        args = ["simulate", str(folder / "s.toml"), "--reference", "--plot", str(folder / "p.png")]
        assert cli.main(args) == 0
    assert (folder / "p.png").stat().st_size > 10_000
    (fig,) = seen
    return fig


def test_simulate_reference_plot_overlays_the_modal_model(simulate_figure, capsys) -> None:
    capsys.readouterr()
    ax_r, ax_p, ax_t = simulate_figure.axes
    assert simulate_figure.get_suptitle() == "short-gait"
    lines = {line.get_label(): line for line in ax_r.get_lines()}
    modal = [name for name in lines if name.startswith("modal model (N=")]
    assert "reference solver" in lines and len(modal) == 1
    ref_y = np.asarray(lines["reference solver"].get_ydata(), dtype=float)
    mod_y = np.asarray(lines[modal[0]].get_ydata(), dtype=float)
    # the two are different runs of the same scene: close, but not the same array
    both = np.isfinite(ref_y) & np.isfinite(mod_y)
    assert both.sum() > 100 and not np.array_equal(ref_y, mod_y)
    assert np.max(np.abs(mod_y[both] / ref_y[both] - 1.0)) < 0.02
    labels = _legend_labels(simulate_figure)
    for expected in ("reference solver", modal[0], "band 4.2–27.4 mm", "band ±2%", "heater power"):
        assert expected in labels
    assert "reference solver: heater plane" in labels and f"{modal[0]}: max over z" in labels
    assert [ax.get_ylabel() for ax in (ax_r, ax_p, ax_t)] == [
        "radius [mm]",
        "power [W]",
        "temperature [°C]",
    ]
    for ax in (ax_r, ax_p, ax_t):
        _assert_nothing_clipped(ax)


def test_simulate_plot_power_is_the_scene_schedule(simulate_figure) -> None:
    ax_p = simulate_figure.axes[1]
    (power,) = ax_p.get_lines()
    x, y = np.asarray(power.get_xdata()), np.asarray(power.get_ydata())
    # pulsed 25 s / 20 s on at 0.237 W over 30 s: on from 0, off at 20, on at 25, end at 30
    np.testing.assert_allclose(x, [0.0, 20.0, 25.0, 30.0])
    np.testing.assert_allclose(y[:3], [0.237, 0.0, 0.237])


def test_paper_fig2_radius_panels_clip_nothing(tmp_path, monkeypatch) -> None:
    seen: list[Any] = []
    save = plots.save_figure

    def keep(fig: Any, path: Any, dpi: int = 120) -> Any:
        seen.append(fig)
        return save(fig, path, dpi)

    monkeypatch.setattr(plots, "save_figure", keep)
    paper.fig2(tmp_path)
    (fig,) = seen
    for ax in fig.axes:
        _assert_nothing_clipped(ax)
        assert ax.get_legend() is not None
    radius = fig.axes[2:]
    assert all(ax.get_yscale() == "log" for ax in radius)
    (band,) = [p for p in radius[1].patches if p.get_label().startswith("paper band")]
    assert (band.get_y(), band.get_y() + band.get_height()) == pytest.approx((4.2, 27.4))
    # the paper's 4 s / 20 s anchors are in view
    low, high = radius[0].get_ylim()
    assert low < 4.7 and high > 102.8
