"""Hopping analysis: hop frequency, spring-displacement amplitude and lift-off (§4.3.2, §5.2.3).

The thesis judges hopping from the spring displacement l_s of each leg: "l_s
is larger than zero, i.e. there is no foot lift-off" (§4.3.2, Fig 4.13).  The
spring of BBH2 can extend but not compress below its natural length, so a foot
in flight leaves its spring at l_s = 0.  The analysis therefore needs no
contact sensor: a cycle of the l_s oscillation *lifts off* when l_s falls to
within ``lift_off_threshold_m`` of zero.

Cycles are found on a low-passed copy of l_s (``smoothing_cutoff_hz``, zero
phase): on the full model l_s carries a 40 Hz ripple of up to ~1 mm ptp (the
120 Hz dither of §4.3.1 sampled at 1 kHz repeats every 25 samples, and the
valve backlash turns that pattern into a 40 Hz component), and each ripple
wiggle through the mean would otherwise start a new "cycle": a 3 Hz bounce
then reads as 6.4 Hz.  Amplitudes are taken from the smoothed signal too
(the hop, not the ripple); lift-off is judged on the raw l_s.

Everything is plain numpy on arrays in SI units; ``t_s`` has shape (N,) and
per-leg signals have shape (N, n_legs).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

DEFAULT_LIFT_OFF_THRESHOLD_M = 2e-4
"""0.2 mm: below it the spring counts as at its natural length (foot in flight)."""
DEFAULT_SETTLE_S = 1.0
"""Start-up transient excluded from the metrics [s]."""
DEFAULT_MIN_AMPLITUDE_M = 1e-4
"""Cycles smaller than 0.1 mm (half peak-to-peak) are noise, not hops."""
DEFAULT_SMOOTHING_CUTOFF_HZ = 10.0
"""Low-pass cut-off for cycle detection [Hz]: above the 5th harmonic of a 2 Hz hop, below the
40 Hz ripple."""


def _low_pass(t: np.ndarray, x: np.ndarray, cutoff_hz: float | None) -> np.ndarray:
    """Zero-phase 2nd-order Butterworth low-pass of ``x`` sampled at ``t`` [s].

    Samples need not be uniform: ``x`` is interpolated onto a uniform grid at the
    median step, filtered forwards and backwards, and interpolated back.  Returns
    ``x`` unchanged when ``cutoff_hz`` is None or at/above the Nyquist rate, or
    when the window is too short to filter.
    """
    if cutoff_hz is None or len(t) < 16:
        return x
    dt = float(np.median(np.diff(t)))
    if not cutoff_hz < 0.5 / dt:
        return x
    from scipy.signal import butter, sosfiltfilt
    grid = np.arange(t[0], t[-1] + 0.5 * dt, dt)
    sos = butter(2, cutoff_hz, fs=1.0 / dt, output='sos')
    if len(grid) <= 3 * (2 * len(sos) + 1):
        return x
    y = sosfiltfilt(sos, np.interp(grid, t, x))
    return np.interp(t, grid, y)


@dataclass(frozen=True)
class LegHopping:
    """Metrics of one leg over the analysis window.

    ``cycles`` counts full l_s oscillations, ``lift_off_cycles`` those in which
    the spring returned to its natural length.  ``frequency_hz`` is NaN when
    there are fewer than two cycles.
    """

    cycles: int
    lift_off_cycles: int
    frequency_hz: float
    amplitude_m: float
    mean_spring_displacement_m: float
    flight_fraction: float

    @property
    def lift_off_fraction(self) -> float:
        """Share of cycles with a lift-off [-], NaN without cycles."""
        return self.lift_off_cycles / self.cycles if self.cycles else float('nan')


@dataclass(frozen=True)
class HoppingMetrics:
    """Per-leg metrics and their mean over legs (see :func:`analyse_hopping`)."""

    legs: tuple[LegHopping, ...]
    frequency_hz: float
    amplitude_m: float
    lift_off_fraction: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly dict in SI units (NaN becomes None)."""
        def f(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None
        return {
            'hop_frequency_hz': f(self.frequency_hz),
            'spring_displacement_amplitude_m': f(self.amplitude_m),
            'lift_off_fraction': f(self.lift_off_fraction),
            'legs': [{'cycles': leg.cycles, 'lift_off_cycles': leg.lift_off_cycles,
                      'frequency_hz': f(leg.frequency_hz), 'amplitude_m': f(leg.amplitude_m),
                      'mean_spring_displacement_m': f(leg.mean_spring_displacement_m),
                      'lift_off_fraction': f(leg.lift_off_fraction),
                      'flight_fraction': f(leg.flight_fraction)} for leg in self.legs],
        }


def _cycle_bounds(x: np.ndarray, min_amplitude: float) -> list[tuple[int, int]]:
    """Index pairs (start, end) of full oscillation cycles of ``x`` about its mean.

    A cycle runs from one upward crossing of the mean to the next; crossings are
    debounced with a hysteresis band of ``min_amplitude``.
    """
    centred = x - np.mean(x)
    ups: list[int] = []
    armed = False
    for i, v in enumerate(centred):
        if v < -min_amplitude:
            armed = True
        elif armed and v > 0.0:
            ups.append(i)
            armed = False
    return list(zip(ups[:-1], ups[1:]))


def _leg(t: np.ndarray, ls: np.ndarray, threshold: float, min_amplitude: float,
         cutoff_hz: float | None) -> LegHopping:
    smooth = _low_pass(t, ls, cutoff_hz)
    bounds = _cycle_bounds(smooth, min_amplitude)
    amps, lift, periods = [], 0, []
    for a, b in bounds:
        seg = smooth[a:b + 1]
        amp = 0.5 * float(seg.max() - seg.min())
        if amp < min_amplitude:
            continue
        amps.append(amp)
        periods.append(float(t[b] - t[a]))
        if ls[a:b + 1].min() <= threshold:
            lift += 1
    n = len(amps)
    freq = 1.0 / float(np.median(periods)) if n >= 2 else float('nan')
    return LegHopping(cycles=n, lift_off_cycles=lift, frequency_hz=freq,
                      amplitude_m=float(np.median(amps)) if n else 0.0,
                      mean_spring_displacement_m=float(np.mean(ls)),
                      flight_fraction=float(np.mean(ls <= threshold)))


def analyse_hopping(t_s: Any, spring_displacement_m: Any, *,
                    settle_s: float = DEFAULT_SETTLE_S,
                    lift_off_threshold_m: float = DEFAULT_LIFT_OFF_THRESHOLD_M,
                    min_amplitude_m: float = DEFAULT_MIN_AMPLITUDE_M,
                   smoothing_cutoff_hz: float | None = DEFAULT_SMOOTHING_CUTOFF_HZ
                   ) -> HoppingMetrics:
    """Hop frequency, l_s amplitude and lift-off fraction of a run.

    :param t_s: sample times [s], shape (N,), increasing.
    :param spring_displacement_m: l_s per leg [m], shape (N,) or (N, n_legs).
    :param settle_s: initial span excluded [s].
    :param lift_off_threshold_m: l_s at or below which the foot is in flight [m].
    :param min_amplitude_m: smallest half peak-to-peak counted as a cycle [m].
    :param smoothing_cutoff_hz: low-pass cut-off for cycle detection and amplitude [Hz]
        (None: raw l_s); lift-off is always judged on the raw l_s.
    :raises ValueError: on mismatched shapes, non-finite samples or too short a window.
    """
    t = np.asarray(t_s, dtype=float)
    ls = np.asarray(spring_displacement_m, dtype=float)
    if ls.ndim == 1:
        ls = ls[:, None]
    if t.ndim != 1 or ls.ndim != 2 or ls.shape[0] != t.shape[0]:
        raise ValueError(f'spring_displacement_m shape {ls.shape} does not match t_s {t.shape}')
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(ls))):
        raise ValueError('t_s and spring_displacement_m must be finite')
    if np.any(np.diff(t) <= 0.0):
        raise ValueError('t_s must be strictly increasing')
    keep = t >= t[0] + settle_s
    if np.count_nonzero(keep) < 10:
        raise ValueError(f'fewer than 10 samples after settle_s = {settle_s} s')
    legs = tuple(_leg(t[keep], ls[keep, j], lift_off_threshold_m, min_amplitude_m,
                      smoothing_cutoff_hz)
                 for j in range(ls.shape[1]))
    freqs = [leg.frequency_hz for leg in legs if math.isfinite(leg.frequency_hz)]
    fracs = [leg.lift_off_fraction for leg in legs if leg.cycles]
    return HoppingMetrics(
        legs=legs, frequency_hz=float(np.mean(freqs)) if freqs else float('nan'),
        amplitude_m=float(np.mean([leg.amplitude_m for leg in legs])),
        lift_off_fraction=float(np.mean(fracs)) if fracs else float('nan'))
