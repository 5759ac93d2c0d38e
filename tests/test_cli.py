"""The ``lcegait`` command line: JSON contract and one-line errors."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from experiments.cli import main

KEYS = {"t", "T_heater", "T_max", "curvature", "radius_mm", "steady", "response_time", "info"}


def run_json(capsys, *args: str) -> dict:
    assert main(["simulate", *args, "--json"]) == 0
    out = capsys.readouterr().out
    assert out.count("\n") == 1, "exactly one JSON object on one line"
    return json.loads(out)


def test_simulate_json_contract(capsys) -> None:
    data = run_json(capsys, "paper-printed-pulsed")
    assert set(data) == KEYS
    n = len(data["t"])
    assert n == 1501  # 75 s at 0.05 s, both ends
    for key in ("T_heater", "T_max", "curvature", "radius_mm"):
        assert len(data[key]) == n
    assert data["radius_mm"][0] is None  # zero curvature at t = 0 -> infinite radius -> null
    assert set(data["steady"]) == {"T_heater", "radius_mm"}
    # steady heater temperature of the printed data (closed form 87.41 °C)
    assert data["steady"]["T_heater"] == pytest.approx(87.41, abs=0.01)
    assert data["response_time"] > 0
    info = data["info"]
    for key in (
        "n_modes",
        "quadrature_points",
        "static_correction",
        "estimated_error",
        "wall_time_s",
    ):
        assert key in info
    assert np.all(np.asarray(data["T_max"]) >= np.asarray(data["T_heater"]) - 1e-12)


def test_simulate_forced_fidelity_is_reported(capsys) -> None:
    data = run_json(
        capsys,
        "paper-printed-constant",
        "--n-modes",
        "7",
        "--no-static-correction",
        "--quadrature",
        "3",
    )
    assert data["info"]["n_modes"] == 7
    assert data["info"]["static_correction"] is False
    assert data["info"]["quadrature_points"] == 3


def test_response_time_is_null_without_steady_curvature(tmp_path, capsys) -> None:
    text = tmp_path / "s.toml"
    from importlib import resources

    src = (resources.files("plant") / "scenes" / "paper-printed-constant.toml").read_text()
    text.write_text(src.replace("power = 0.237", "power = 0.0"))
    data = run_json(capsys, str(text))
    assert data["response_time"] is None
    assert data["steady"]["radius_mm"] is None


def test_bad_scene_gives_one_line_and_exit_2(tmp_path, capsys) -> None:
    from importlib import resources

    src = (resources.files("plant") / "scenes" / "paper-printed-pulsed.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(src.replace("thickness = 0.5e-3", "thickness = -0.5e-3"))
    assert main(["simulate", str(bad), "--json"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "layers[1].thickness" in err and "-0.0005" in err
    assert "Traceback" not in err


def test_console_script_reports_missing_scene_without_traceback() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "experiments.cli", "simulate", "no-such-scene", "--json"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert proc.stderr.startswith("lcegait: error:") and "Traceback" not in proc.stderr


def test_plot_is_written(tmp_path, capsys) -> None:
    png = tmp_path / "fig.png"
    assert main(["simulate", "paper-printed-pulsed", "--plot", str(png)]) == 0
    assert png.stat().st_size > 10_000
    assert "radius" in capsys.readouterr().out


def test_design_json_contract(capsys) -> None:
    assert (
        main(
            ["design", "--json", "--cycles", "10", "--plant", "h_top=10.0", "--sensor", "noise=0.1"]
        )
        == 0
    )
    data = json.loads(capsys.readouterr().out)
    assert data["feasible"] is True
    # gait-default has a curvature sensor, so design also reports the curvature loop
    assert set(data["controllers"]) == {"feedforward", "pi", "cycle", "curvature", "mpc"}
    # the documented contract (docs/cli.md), restated here rather than taken from the code
    keys = set(
        "holds band_violation_mm min_radius_mm max_radius_mm period_s stroke_mm speed_mm_s"
        " energy_per_mm_J peak_T_C".split()
    )
    for metrics in data["controllers"].values():
        assert set(metrics) == keys
        assert 0 < metrics["min_radius_mm"] < metrics["max_radius_mm"]


def test_design_bad_override_is_one_line(capsys) -> None:
    assert main(["design", "--json", "--plant", "h_sideways=3"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "h_sideways" in err
    assert main(["design", "--json", "--sensor", "noise=abc"]) == 2
    assert "noise" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("setting", "message"),
    [
        ("noise=-1", "--sensor noise: must be >= 0 K, got -1.0"),
        ("dropout=1", "--sensor dropout: must lie in [0, 1), got 1.0"),
    ],
)
def test_design_bad_sensor_value_names_the_option(
    setting: str, message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """A sensor value HeaterSensor refuses is reported as the ``--sensor KEY`` option."""
    assert main(["design", "--json", "--sensor", setting]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.strip().splitlines() == [f"lcegait: error: {message}"]


def test_design_sensor_reaches_the_camera(capsys) -> None:
    # --sensor curvature.* sets the camera of the curvature loop's runs, named in its errors
    assert main(["design", "--json", "--cycles", "2", "--sensor", "curvature.noise=1.5"]) == 2
    assert "--sensor curvature.noise: must lie in [0, 1)" in capsys.readouterr().err
    import controllers
    import plant
    from experiments.cases import run_case

    scene = plant.load_scene("gait-default")
    loop = controllers.design_controller(scene, "curvature")
    quiet = run_case(scene, loop, {}, {"curvature.noise": 0.0}, cycles=2)
    noisy = run_case(scene, loop, {}, {"curvature.noise": 0.2}, cycles=2)
    assert not np.allclose(quiet.frames[:, 2], noisy.frames[:, 2], equal_nan=True)


NATIVE_NOISE = """
import ctypes, os, sys
import casadi as ca
import experiments.cli as cli

def noisy(args):
    # what compiled solvers do: CasADi prints through Python's sys.stdout (here IPOPT's timing
    # table), C code writes to descriptor 1 directly or through printf
    x = ca.SX.sym("x")
    solver = ca.nlpsol("s", "ipopt", {"x": x, "f": (x - 1) ** 2},
                       {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": True})
    solver(x0=0)
    os.write(1, b"solver says hello\\n")
    ctypes.CDLL(None).printf(b"printf from C\\n")
    cli.emit_json({"ok": True})
    return 0

cli._cmd_simulate = noisy  # build_parser binds the subcommand's function when main() runs
sys.exit(cli.main(sys.argv[1:]))
"""


@pytest.mark.skipif(sys.platform == "win32", reason="C library handle by name: POSIX")
def test_json_output_is_not_corrupted_by_native_prints() -> None:
    """Solver output during a ``--json`` command goes to stderr, the JSON alone to stdout."""
    proc = subprocess.run(
        [sys.executable, "-c", NATIVE_NOISE, "simulate", "gait-default", "--json"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout) == {"ok": True}
    assert "solver says hello" in proc.stderr and "printf from C" in proc.stderr
    assert "t_proc" in proc.stderr  # CasADi's timing table, printed through sys.stdout


STRINGIO_STDERR = """
import contextlib, io, json, os, sys
import experiments.cli as cli

def fds():
    return sorted(os.listdir("/proc/self/fd"))

cli._cmd_simulate = lambda args: cli.emit_json({"ok": True}) or 0
before = fds()
err = io.StringIO()
with contextlib.redirect_stderr(err):
    rc = cli.main(["simulate", "gait-default", "--json"])
print(json.dumps({"rc": rc, "err": err.getvalue(), "leaked": fds() != before}), file=sys.__stderr__)
"""


@pytest.mark.skipif(not os.path.isdir("/proc/self/fd"), reason="descriptor listing: Linux")
def test_json_output_with_a_stderr_without_descriptor() -> None:
    """A descriptor-less stderr (redirected in Python) does not fail a ``--json`` command.

    No descriptor leaks, and the JSON still reaches standard output.
    """
    proc = subprocess.run(
        [sys.executable, "-c", STRINGIO_STDERR], capture_output=True, text=True, check=False
    )
    assert json.loads(proc.stdout) == {"ok": True}, proc.stderr
    status = json.loads(proc.stderr.strip().splitlines()[-1])
    assert status == {"rc": 0, "err": "", "leaked": False}
