import numpy as np
import pytest

from bbh_core.analysis.hopping import analyse_hopping

T = np.arange(0.0, 8.0, 1e-3)


def test_sinusoid_without_lift_off():
    ls = 3e-3 + 1e-3 * np.sin(2 * np.pi * 3.0 * T)
    m = analyse_hopping(T, ls)
    assert m.frequency_hz == pytest.approx(3.0, rel=0.01)
    assert m.amplitude_m == pytest.approx(1e-3, rel=0.01)
    assert m.lift_off_fraction == 0.0
    assert m.legs[0].flight_fraction == 0.0


def test_clipped_spring_lifts_off_every_cycle():
    """A spring that cannot compress below natural length: l_s = max(0, ...)."""
    ls = np.maximum(0.0, 1e-3 + 2e-3 * np.sin(2 * np.pi * 2.25 * T))
    m = analyse_hopping(T, np.column_stack([ls, ls]))
    assert m.frequency_hz == pytest.approx(2.25, rel=0.01)
    assert m.amplitude_m == pytest.approx(1.5e-3, rel=0.01)
    assert m.lift_off_fraction == 1.0
    # in flight while 1 + 2 sin <= 0.2 (mm, the threshold), i.e. sin <= -0.4
    expected = (np.pi - 2.0 * np.arcsin(0.4)) / (2.0 * np.pi)
    assert m.legs[0].flight_fraction == pytest.approx(expected, abs=0.01)  # 15.75 cycles in the window


def test_beat_lifts_off_intermittently():
    """2 Hz drive beating with the 3 Hz resonance (Fig 4.14): some cycles lift off, not all."""
    raw = 2.0e-3 + 1.2e-3 * np.sin(2 * np.pi * 2.0 * T) + 1.2e-3 * np.sin(2 * np.pi * 3.0 * T)
    m = analyse_hopping(T, np.maximum(raw, 0.0))
    assert 0.0 < m.lift_off_fraction < 1.0


def test_bad_input_is_named():
    with pytest.raises(ValueError, match='shape'):
        analyse_hopping(T, np.zeros(10))
    with pytest.raises(ValueError, match='finite'):
        analyse_hopping(T, np.full_like(T, np.nan))
    with pytest.raises(ValueError, match='settle_s'):
        analyse_hopping(T[:100], np.zeros(100))


def test_40_hz_ripple_does_not_split_cycles():
    """Full-model l_s: a 3 Hz bounce with the 40 Hz dither/backlash ripple on top (~3 mm ptp
    measured on BBH2 with 10 % dither and the hip loop at K_p = 320 1/m).  Counting the raw signal's mean
    crossings reads each ripple wiggle as a cycle (6.4 Hz was reported for this); the
    low-passed cycle detection finds the bounce.  Lift-off is still judged on the raw l_s."""
    bounce = 12.9e-3 + 3e-3 * np.sin(2 * np.pi * 3.0 * T)
    ripple = 1.5e-3 * np.sin(2 * np.pi * 40.0 * T)
    raw = analyse_hopping(T, bounce + ripple, min_amplitude_m=1.5e-3, smoothing_cutoff_hz=None)
    m = analyse_hopping(T, bounce + ripple, min_amplitude_m=1.5e-3)
    assert raw.frequency_hz > 3.3                           # the old reading is off
    assert m.frequency_hz == pytest.approx(3.0, rel=0.01)
    assert m.amplitude_m == pytest.approx(3e-3, rel=0.02)
    assert m.lift_off_fraction == 0.0
    hop = np.maximum(0.0, 5e-3 + 25e-3 * np.sin(2 * np.pi * 2.0 * T)) + np.where(
        T % 0.5 < 0.2, ripple, 0.0)
    h = analyse_hopping(T, hop, min_amplitude_m=1.5e-3)
    assert h.frequency_hz == pytest.approx(2.0, rel=0.01) and h.lift_off_fraction == 1.0
