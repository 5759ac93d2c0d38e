"""The start-up turn estimate against synthetic cooling curves with a known onset (closed forms)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.curvature_turn import cooling_onset_error

# a smooth, strictly rising steady-state map, nearly linear like gait-default's near the turn:
# T(kappa) = 50 + 0.15 kappa - 0.0002 kappa^2 [°C], so 2 % of radius noise is 4x more kelvin at
# the hot end of the cooling than at the onset
KAPPA = np.linspace(10.0, 300.0, 6000)
FINE = (KAPPA, 50.0 + 0.15 * KAPPA - 0.0002 * KAPPA**2)
ONSET = 25.0


def _kappa(temp: float) -> float:
    """The closed-form inverse of the map [1/m]."""
    return (0.15 - math.sqrt(0.0225 - 0.0008 * (temp - 50.0))) / 0.0004


def _frames(
    ambient: float, amplitude: float, tau: float, heat_end: float
) -> list[tuple[float, float | None]]:
    """Frames every 0.1 s of a strip cooling as ambient + amplitude·exp(−(t − onset)/tau).

    Before ``heat_end`` (and for 0.2 s after it, the fast modes) the strip is 3 K hotter than
    that curve; after the onset it heats at 6 K/s; one lost frame.
    """
    frames: list[tuple[float, float | None]] = []
    for phase in np.round(np.arange(heat_end - 1.0, ONSET + 0.95, 0.1), 6):
        temp = ambient + amplitude * math.exp(-(min(phase, ONSET) - ONSET) / tau)
        if phase < heat_end + 0.2:
            temp += 3.0
        if phase > ONSET:
            temp += 6.0 * (phase - ONSET)
        frames.append((float(phase), 1e3 / _kappa(temp)))
    frames[-12] = (frames[-12][0], None)
    return frames


@pytest.mark.parametrize(("amplitude", "tau"), [(14.0, 8.7), (12.5, 6.2), (16.0, 11.5)])
def test_cooling_onset_error_is_the_exponentials_value_at_the_onset(amplitude, tau) -> None:
    """The fitted onset less the nominal onset: ambient + amplitude − the nominal's, to 2 mK.

    The frames before ``start`` (the heating, the fast modes) and after the onset (heating
    again, at any rate) do not count; nothing of the nominal orbit but its onset enters.
    """
    nominal_onset = 54.0
    frames = _frames(40.5, amplitude, tau, heat_end=20.3)
    got = cooling_onset_error(frames, ONSET, 20.8, tau, 1e3 / _kappa(nominal_onset), FINE)
    assert got == pytest.approx(40.5 + amplitude - nominal_onset, abs=2e-3)


def test_cooling_onset_error_with_a_wrong_time_constant_is_off() -> None:
    """The strip's own tau matters: 15 % off moves this estimate by 0.03 K."""
    frames = _frames(40.5, 14.0, 8.7, heat_end=20.3)
    right = cooling_onset_error(frames, ONSET, 20.8, 8.7, 1e3 / _kappa(54.0), FINE)
    wrong = cooling_onset_error(frames, ONSET, 20.8, 10.0, 1e3 / _kappa(54.0), FINE)
    assert right is not None and wrong is not None
    assert abs(wrong - right) > 0.02


def test_cooling_onset_error_needs_enough_usable_frames() -> None:
    """Lost, flat and past-the-map frames do not count; too few usable ones give None."""
    frames = _frames(40.5, 14.0, 8.7, heat_end=20.3)
    onset_mm = 1e3 / _kappa(54.0)
    # from 24.4 s: 24.4-25.0 is seven frames, one of them lost
    assert cooling_onset_error(frames, ONSET, 24.4, 8.7, onset_mm, FINE, min_frames=6) is not None
    assert cooling_onset_error(frames, ONSET, 24.4, 8.7, onset_mm, FINE, min_frames=7) is None
    flat = [(p, math.inf if p < 24.0 else r) for p, r in frames]
    assert cooling_onset_error(flat, ONSET, 20.8, 8.7, onset_mm, FINE, min_frames=12) is None
    assert cooling_onset_error(frames, ONSET, 20.8, 0.0, onset_mm, FINE) is None


def test_weighting_by_the_frames_noise_lowers_the_scatter() -> None:
    """Weighting each frame by its noise in kelvin scatters the estimate less (400 draws).

    With 2 % radius noise the hot early frames are noisier in kelvin than those near the onset;
    both fits stay unbiased, the weighted one scatters less than the plain one.
    """
    rng = np.random.default_rng(7)
    clean = _frames(40.5, 14.0, 8.7, heat_end=20.3)
    onset_mm, want = 1e3 / _kappa(54.0), 40.5 + 14.0 - 54.0
    errors: dict[bool, list[float]] = {True: [], False: []}
    for _ in range(400):
        noisy = [(p, r if r is None else r * (1 + 0.02 * rng.standard_normal())) for p, r in clean]
        for weighted in (True, False):
            got = cooling_onset_error(noisy, ONSET, 20.8, 8.7, onset_mm, FINE, weighted=weighted)
            assert got is not None
            errors[weighted].append(got - want)
    for weighted in (True, False):
        assert abs(np.mean(errors[weighted])) < 0.02
    assert np.std(errors[True]) < 0.95 * np.std(errors[False])
