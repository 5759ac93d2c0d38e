"""``lcegait certify`` (its JSON contract, exit codes) and ``lcegait design --controller``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from experiments.cli import main

TINY = '[uncertainty]\nambient = [20.0, 30.0]\n"sensor.noise" = [0.0, 0.3]\n'


def _run(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(args)
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture
def tiny_set(tmp_path: Path) -> Path:
    path = tmp_path / "set.toml"
    path.write_text(TINY, encoding="utf-8")
    return path


def test_certify_json_contract(tiny_set: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = ["certify", "gait-default", "--controller", "cycle", "--uncertainty", str(tiny_set)]
    code, out, err = _run(
        [*args, "--samples", "2", "--cycles", "5", "--physics-checks", "1", "--json"], capsys
    )
    assert code == 0, err
    report: dict[str, Any] = json.loads(out)
    assert report["controller"] == "cycle"
    low, high = report["band_mm"]
    assert isinstance(low, float) and isinstance(high, float) and 0 < low < high
    assert report["target_band_mm"] == [4.2, 27.4]
    assert isinstance(report["holds"], bool)
    assert 0.0 <= report["pass_fraction"] <= 1.0
    for edge, radius in (("low", low), ("high", high)):
        worst = report["worst"][edge]
        assert set(worst["params"]) == {"ambient", "sensor.noise"}
        assert all(isinstance(v, float) for v in worst["params"].values())
        assert worst["radius_mm"] == radius
    assert 20.0 <= report["worst"]["low"]["params"]["ambient"] <= 30.0
    assert isinstance(report["peak_T_C"], float)
    assert report["samples"] == 2
    assert isinstance(report["runs"], int) and report["runs"] >= 4 + 2
    assert isinstance(report["seconds"], float) and report["seconds"] > 0
    assert "certify" in err  # progress on standard error, not in the JSON
    assert len(report["physics"]) == (0 if report["holds"] else 1)


def test_certify_text_summary(tiny_set: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = ["certify", "gait-default", "--controller", "feedforward", "--uncertainty"]
    options = ["--samples", "1", "--cycles", "4", "--search-steps", "1", "--physics-checks", "0"]
    plot = tiny_set.parent / "worst.png"
    code, out, _ = _run([*args, str(tiny_set), *options, "--plot", str(plot)], capsys)
    assert code == 0
    assert "holds" in out and "worst low" in out and "method" in out
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    ("extra", "named"),
    [
        (["--controller", "nope"], "'nope'"),
        (["--controller", "pi", "--samples", "0"], "samples"),
        (["--controller", "pi", "--cycles", "3"], "cycles"),
        (["--controller", "pi", "--workers", "0"], "--workers"),
        (["--controller", "pi", "--physics-checks", "-1"], "--physics-checks"),
        (["--controller", "pi", "--uncertainty", "missing.toml"], "--uncertainty"),
    ],
)
def test_certify_bad_input_exits_2_naming_it(
    extra: list[str], named: str, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out, err = _run(["certify", "gait-default", *extra], capsys)
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and named in lines[0], err


@pytest.mark.parametrize(
    ("table", "named"),
    [
        ("[uncertainty]\nambient = [15.0, 500.0]\n", "uncertainty.ambient"),
        ('[uncertainty]\n"layers.7.diffusivity" = { factor = [0.8, 1.2] }\n', "layers.7"),
        ("[other]\nx = 1\n", "[uncertainty]"),
        ("[uncertainty\n", "TOML"),
    ],
)
def test_certify_bad_set_exits_2(
    table: str, named: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(table, encoding="utf-8")
    code, _, err = _run(
        ["certify", "gait-default", "--controller", "pi", "--uncertainty", str(path)], capsys
    )
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and named in lines[0], err


def test_design_controller_evaluates_only_those(capsys: pytest.CaptureFixture[str]) -> None:
    args = ["design", "--controller", "pi", "--controller", "feedforward", "--controller", "pi"]
    code, out, err = _run([*args, "--cycles", "2", "--json"], capsys)
    assert code == 0, err
    report = json.loads(out)
    assert report["feasible"] is True
    assert list(report["controllers"]) == ["pi", "feedforward"]
    assert all(isinstance(m["holds"], bool) for m in report["controllers"].values())


def test_design_unknown_controller_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = _run(["design", "--controller", "pid", "--json"], capsys)
    lines = err.strip().splitlines()
    assert code == 2 and out == "" and len(lines) == 1 and "'pid'" in lines[0]


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--samples", "0"], "--samples: must be an integer >= 1, got 0"),
        (["--seed", "-1"], "--seed: must be an integer >= 0, got -1"),
        (["--cycles", "3"], "--cycles: must be an integer >= 4, got 3"),
        (["--search-steps", "-1"], "--search-steps: must be an integer >= 0, got -1"),
        (["--physics-checks", "-2"], "--physics-checks: must be an integer >= 0, got -2"),
    ],
)
def test_certify_count_errors_name_the_option(
    extra: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """docs/cli.md: errors name the option as typed, not the Python argument."""
    code, out, err = _run(["certify", "gait-default", "--controller", "pi", *extra], capsys)
    assert code == 2 and out == ""
    assert err.strip().splitlines() == [f"lcegait: error: {message}"], err


def test_unknown_controller_wording_is_the_same_in_certify_and_design(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from controllers import CONTROLLER_NAMES

    expected = f"--controller 'nope': unknown controller; choose from {', '.join(CONTROLLER_NAMES)}"
    code_c, _, err_c = _run(["certify", "gait-default", "--controller", "nope"], capsys)
    code_d, _, err_d = _run(["design", "--controller", "nope", "--json"], capsys)
    assert code_c == code_d == 2
    assert err_c.strip() == err_d.strip() == f"lcegait: error: {expected}"


def test_text_summary_of_a_flat_strip() -> None:
    """A strip that cools flat has an infinite radius: JSON null, printed as inf."""
    from experiments.certify import format_certificate

    worst = {"params": {"ambient": 15.0}, "radius_mm": None, "seed": 1}
    report: dict[str, Any] = {
        "controller": "cycle",
        "scene": "gait-default",
        "band_mm": [3.3, None],
        "target_band_mm": [4.2, 27.4],
        "holds": False,
        "pass_fraction": 0.0,
        "runs": 10,
        "samples": 4,
        "peak_T_C": 100.0,
        "worst": {"low": dict(worst, radius_mm=3.3), "high": worst},
        "physics": [],
        "method": "m",
        "seconds": 1.0,
    }
    text = format_certificate(report)
    assert "3.3-inf mm" in text and "worst high     inf mm" in text
