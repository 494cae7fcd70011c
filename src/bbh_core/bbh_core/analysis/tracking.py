"""Square-wave position tracking with valve hysteresis and dither (§4.3.1, Figs 4.9-4.10).

Fig 4.9 shows the piston tracking a square-wave demand poorly: the valve's
backlash (Fig 3.16) and the integral action give a stick-and-jump error.
Fig 4.10 adds a dither (10 % of the valve drive at 120 Hz) and the piston
tracks better, while "the dither signal can be clearly seen" and the spool
oscillation it causes costs heat.  The two effects live at different time
scales, and this analysis keeps them apart:

- the *tracking error* is the demand minus the position averaged over one
  repetition of the sampled dither.  A dither of f_d sampled every dt
  repeats after the fewest whole periods n with n f_d dt an integer (120 Hz
  at 1 kHz: 25 periods, three dither cycles), and a moving average over
  exactly that many samples removes the dither and every alias of it that
  the valve backlash makes (the 40 Hz pattern of 120 Hz at 1 kHz).
- the *ripple* is what the average removed: the RMS of the error minus its
  average, the dither's motion of the piston.

Both are taken over the settled part of each constant level of the demand
(the last ``settled_fraction`` of the level), from ``start_s`` on.

Plain numpy on arrays in SI units: ``t_s``, ``demand_m`` and ``position_m``
have shape (N,), one sample per control period.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

DEFAULT_SETTLED_FRACTION = 0.6
"""Last 60 % of each demand level: the jump after the step is over."""
MAX_PATTERN_PERIODS = 1000
"""Longest dither repetition looked for [control periods] (1 s at 1 kHz)."""


class TrackingAnalysisError(ValueError):
    """The signals cannot be analysed; the message names the offending value."""


@dataclass(frozen=True)
class TrackingMetrics:
    """Result of :func:`analyse_tracking`; lengths [m], counts of samples and levels.

    ``tracking_error_m``: mean |demand - averaged position| over the settled
    samples; ``ripple_rms_m``: RMS of (error - averaged error) over them;
    ``raw_error_m``: mean |demand - position|, ripple included;
    ``level_errors_m``: tracking_error_m of each settled level, in time order.
    """

    tracking_error_m: float
    ripple_rms_m: float
    raw_error_m: float
    level_errors_m: tuple[float, ...]
    averaging_samples: int
    settled_samples: int

    def to_dict(self) -> dict[str, Any]:
        return {'tracking_error_m': self.tracking_error_m, 'ripple_rms_m': self.ripple_rms_m,
                'raw_error_m': self.raw_error_m, 'level_errors_m': list(self.level_errors_m),
                'levels': len(self.level_errors_m), 'averaging_samples': self.averaging_samples,
                'settled_samples': self.settled_samples}


def dither_pattern_periods(dither_hz: float, period_s: float,
                           max_periods: int = MAX_PATTERN_PERIODS) -> int:
    """Fewest control periods n over which a dither of ``dither_hz`` sampled every
    ``period_s`` repeats (n f_d dt within 1e-9 of an integer); 1 without dither.

    :raises TrackingAnalysisError: if it does not repeat within ``max_periods``.
    """
    if not (math.isfinite(dither_hz) and dither_hz >= 0.0):
        raise TrackingAnalysisError(f'dither_hz = {dither_hz!r} must be finite and >= 0')
    if not (math.isfinite(period_s) and period_s > 0.0):
        raise TrackingAnalysisError(f'period_s = {period_s!r} must be finite and > 0')
    if dither_hz == 0.0:
        return 1
    cycles_per_period = dither_hz * period_s
    for n in range(1, max_periods + 1):
        x = n * cycles_per_period
        if abs(x - round(x)) < 1e-9:
            return n
    raise TrackingAnalysisError(f'a {dither_hz:g} Hz dither sampled every {period_s:g} s does '
                                f'not repeat within {max_periods} periods')


def _levels(demand_m: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index ranges of the constant stretches of the demand."""
    tol = 1e-9 + 1e-6 * float(np.max(np.abs(demand_m)))
    steps = np.nonzero(np.abs(np.diff(demand_m)) > tol)[0] + 1
    edges = np.concatenate(([0], steps, [demand_m.shape[0]]))
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:]) if b > a]


def analyse_tracking(t_s: Any, demand_m: Any, position_m: Any, start_s: float = 0.0,
                     averaging_samples: int = 1,
                     settled_fraction: float = DEFAULT_SETTLED_FRACTION) -> TrackingMetrics:
    """Tracking error and dither ripple of ``position_m`` against a piecewise constant demand.

    Only levels that start at or after ``start_s`` and are at least
    ``averaging_samples`` long count; the moving average is centred, so each
    settled sample's average lies inside the record (levels are cut at the ends).

    :raises TrackingAnalysisError: naming the offending input (shape, NaN, no level).
    """
    t = np.asarray(t_s, dtype=float)
    d = np.asarray(demand_m, dtype=float)
    y = np.asarray(position_m, dtype=float)
    if t.ndim != 1 or d.shape != t.shape or y.shape != t.shape:
        raise TrackingAnalysisError(f't_s, demand_m and position_m must be (N,) arrays of one '
                                    f'length, got {t.shape}, {d.shape}, {y.shape}')
    for name, a in (('t_s', t), ('demand_m', d), ('position_m', y)):
        if not np.all(np.isfinite(a)):
            raise TrackingAnalysisError(f'{name} has {int(np.sum(~np.isfinite(a)))} non-finite '
                                        f'samples, first at index {int(np.argmax(~np.isfinite(a)))}')
    n_avg = int(averaging_samples)
    if n_avg < 1 or n_avg != averaging_samples:
        raise TrackingAnalysisError(f'averaging_samples = {averaging_samples!r} must be a '
                                    'positive integer')
    if not 0.0 < settled_fraction <= 1.0:
        raise TrackingAnalysisError(f'settled_fraction = {settled_fraction!r} must be in (0, 1]')
    e = d - y
    # centred moving average over n_avg samples (defined where the window fits)
    half = n_avg // 2
    csum = np.concatenate(([0.0], np.cumsum(e)))
    avg = np.full(e.shape, np.nan)
    if e.shape[0] >= n_avg:
        avg[half:half + e.shape[0] - n_avg + 1] = (csum[n_avg:] - csum[:-n_avg]) / n_avg
    mask = np.zeros(e.shape, dtype=bool)
    level_errors = []
    for a, b in _levels(d):
        if t[a] < start_s - 1e-12 or b - a < n_avg:
            continue
        first = b - int(math.floor(settled_fraction * (b - a)))
        sel = np.arange(first, b)
        sel = sel[np.isfinite(avg[sel])]
        if sel.size == 0:
            continue
        mask[sel] = True
        level_errors.append(float(np.mean(np.abs(avg[sel]))))
    if not level_errors:
        raise TrackingAnalysisError(f'no settled demand level of at least {n_avg} samples '
                                    f'starts at or after start_s = {start_s:g} s')
    ripple = e[mask] - avg[mask]
    return TrackingMetrics(float(np.mean(np.abs(avg[mask]))), float(np.sqrt(np.mean(ripple ** 2))),
                           float(np.mean(np.abs(e[mask]))), tuple(level_errors), n_avg,
                           int(mask.sum()))
