"""bbh_core.analysis.tracking: tracking error and dither ripple of square-wave tracking."""
import math

import numpy as np
import pytest

from bbh_core.analysis.tracking import (TrackingAnalysisError, analyse_tracking,
                                        dither_pattern_periods)
from bbh_core.control.demand import Demand

DT = 1e-3
T = np.arange(0.0, 10.0, DT)
SQUARE = Demand('square', 0.0, 2e-3, 0.5, 0.5, 1.0, 2.0)


def _demand():
    return np.array([SQUARE(t) for t in T])


def test_dither_pattern_of_120_hz_at_1_khz_is_25_periods():
    assert dither_pattern_periods(120.0, DT) == 25         # 3 cycles of 8.33 samples
    assert dither_pattern_periods(100.0, DT) == 10
    assert dither_pattern_periods(0.0, DT) == 1
    with pytest.raises(TrackingAnalysisError, match='does not repeat'):
        dither_pattern_periods(math.pi * 100.0, DT)
    with pytest.raises(TrackingAnalysisError, match='dither_hz'):
        dither_pattern_periods(float('nan'), DT)


def test_offset_and_sampled_dither_ripple_are_separated():
    """A settled offset of 0.1 mm plus a 0.3 mm, 120 Hz ripple sampled at 1 kHz."""
    d = _demand()
    ripple = 0.3e-3 * np.sin(2.0 * np.pi * 120.0 * T + 0.4)
    y = d - 0.1e-3 + ripple
    m = analyse_tracking(T, d, y, start_s=2.0, averaging_samples=25)
    assert m.tracking_error_m == pytest.approx(0.1e-3, rel=1e-9)     # ripple averaged out exactly
    assert m.ripple_rms_m == pytest.approx(0.3e-3 / math.sqrt(2.0), rel=0.02)
    assert m.raw_error_m > 1.5 * m.tracking_error_m                  # the plain |e| mixes them
    assert len(m.level_errors_m) == 8                                # 1 s levels from 2 s on
    assert m.settled_samples == 8 * 600 - 12                         # the centred average ends 12 early


def test_only_the_settled_part_of_each_level_counts():
    """A first-order approach (tau = 50 ms) to each level: the last 60 % is settled."""
    d = _demand()
    y = np.zeros_like(d)
    for k in range(1, len(T)):
        y[k] = y[k - 1] + DT / 0.05 * (d[k - 1] - y[k - 1])
    m = analyse_tracking(T, d, y, start_s=2.0)
    # 0.4 s after a 4 mm step the exponential has decayed to 4 mm * e^-8 = 1.3 um
    assert m.tracking_error_m < 4e-3 * math.exp(-8.0) * 1.01
    assert m.ripple_rms_m == pytest.approx(0.0, abs=1e-15)
    early = analyse_tracking(T, d, y, start_s=2.0, settled_fraction=1.0)
    assert early.tracking_error_m > 10.0 * m.tracking_error_m


def test_bad_inputs_are_named():
    d = _demand()
    with pytest.raises(TrackingAnalysisError, match='position_m has 1 non-finite'):
        y = d.copy()
        y[7] = math.nan
        analyse_tracking(T, d, y)
    with pytest.raises(TrackingAnalysisError, match='one length'):
        analyse_tracking(T, d, d[:-1])
    with pytest.raises(TrackingAnalysisError, match='averaging_samples'):
        analyse_tracking(T, d, d, averaging_samples=0)
    with pytest.raises(TrackingAnalysisError, match='start_s = 20'):
        analyse_tracking(T, d, d, start_s=20.0)
