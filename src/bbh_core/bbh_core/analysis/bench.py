"""BBH1 bench-test analysis: tracking error, friction stalls and the error-time integral.

Thesis §3.3 / Paper 1 §4-5: under closed-loop PI position control the compliant
(accumulator) actuator "is stationary at some certain points of the movement,
whilst the piston side pressure is increased until the combined force on the
piston is large enough to move the piston".  The pressure rise during such a
stall, times the piston area, estimates the Coulomb friction (F_c = 105 N in
the thesis), and the integral of the position error over the stall is the
*error-time integral* of eq 3-15 / Paper 1 eq 16 (theory 8.4e-2 mm s, measured
0.09 mm s).

Everything here is plain numpy/scipy on arrays of shape ``(N,)`` in SI units.

Stall detector (:func:`analyse_bench`)
--------------------------------------
1. The piston velocity is a Savitzky-Golay derivative (quadratic fit over
   ``smoothing_window_s``) of the measured position, resampled onto a uniform
   grid at the median sample period.  The position ADC is 16 bit over +/-10 V
   with 50 V/m (Table 3.6), i.e. one step is ~6.1 um; a single step inside a
   20 ms quadratic window reads as at most ~0.45 mm/s and random toggling
   between two steps as ~0.1 mm/s rms, both well below the default
   ``stall_velocity_m_s`` of 2 mm/s.
2. *Stationary* runs are where that speed is at most ``stall_velocity_m_s``.
   Because the smoothing window looks ahead/behind, each run is then extended
   sample by sample while the raw position stays within two
   ``position_resolution_m`` (2 ADC steps, 12 um, by default) of the position
   at the run's edge: this puts the stop and the breakaway on the sample
   where the position actually leaves the stall, so the end pressure is the
   breakaway pressure rather than one already relieved by the motion.
3. A run that reaches the last sample has no observed breakaway and is
   ignored.  The stall is the trailing part of the run in which the error
   ``e = demand - position`` keeps the sign it has at breakaway with
   ``|e| >= min_error_m`` (the piston is stuck *away* from the demand).  A stall
   that begins before the analysis window (``settle_s``) or on the first sample
   is ignored, as its start is not observed.
4. It must last at least ``min_stall_duration_s`` and the piston-side pressure
   must move monotonically towards breakaway: the net change (from quadratic
   fits to the in-stall samples at each end) has the sign of ``e`` (a positive
   error needs more piston-side force, eq 1 / eq 3-1), is at least
   ``min_pressure_rise_pa``, and is at least ``min_monotonicity`` of the
   pressure's total variation over the stall.
5. A stall entered while moving against the breakaway direction is flagged
   ``reversal``: there the friction swings between its two Coulomb limits, so
   |dP| A_p is ~2 F_c, against ~F_c (§3.3.1) for a restart in the same direction.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from scipy.signal import savgol_filter

# ----------------------------------------------------------------- thesis reference numbers

THESIS_COULOMB_FRICTION_N = 105.0
"""Coulomb friction estimated from the stall pressure rise (§3.3.1)."""
THESIS_ERROR_TIME_INTEGRAL_THEORY_M_S = 8.4e-5
"""Theoretical error-time integral, compliant system (Paper 1 Table 3: 8.4e-2 mm s)."""
THESIS_ERROR_TIME_INTEGRAL_MEASURED_M_S = 9.0e-5
"""Measured error-time integral with sinusoidal demand (Fig 3.24: 0.09 mm s)."""
THESIS_ELASTANCE_COMPLIANT_N_PER_M5 = 4.24e11
"""Hydraulic elastance of the compliant system (Paper 1 Table 3)."""
THESIS_KP_PER_M = 200.0
"""PI proportional gain of the bench tests (§3.3.1)."""

# ----------------------------------------------------------------- detector defaults

DEFAULT_SMOOTHING_WINDOW_S = 0.02
"""Savitzky-Golay window for the velocity: 21 samples at 1 kHz (quadratic fit)."""
DEFAULT_STALL_VELOCITY_M_S = 2e-3
"""Stationary below 2 mm/s: >4x the worst single-ADC-step artefact, far below tracking speeds."""
DEFAULT_MIN_STALL_DURATION_S = 0.03
"""30 ms: 1.5 smoothing windows, ~7x shorter than the thesis 0.21 s stall at e = 0.4 mm."""
DEFAULT_MIN_ERROR_M = 5e-5
"""0.05 mm: ~8 ADC steps of 6.1 um, 1/8 of the thesis 0.4 mm stall error (Fig 3.19)."""
DEFAULT_SETTLE_S = 0.5
"""Start-up transient (initial condition, integrator, accumulator) excluded from analysis."""
DEFAULT_MIN_PRESSURE_RISE_PA = 0.5e5
"""0.5 bar = 5.7 N on A_p = 1.13e-4 m^2: ~5 % of the thesis F_c."""
DEFAULT_MIN_MONOTONICITY = 0.75
"""|net pressure change| / total variation over the stall."""
DEFAULT_POSITION_RESOLUTION_M = 20.0 / 2 ** 16 / 50.0
"""One step of the 16-bit +/-10 V ADC on the 50 V/m potentiometer (Tables 3.6, 3.10): 6.1 um."""

_MAX_RESAMPLE_FACTOR = 50


@dataclass(frozen=True)
class Stall:
    """One friction stall: piston stationary away from the demand while pressure builds.

    Times are on the ``t_s`` axis given to :func:`analyse_bench` [s].
    ``mean_error_m`` and ``error_time_integral_m_s`` are signed (e = demand -
    position); ``pressure_rise_pa`` is end - start (signed).
    ``friction_estimate_n`` = |pressure_rise_pa| * A_p [N] (§3.3.1).
    ``direction`` is +1 when the piston breaks away in the + (extension)
    direction, -1 otherwise.  ``reversal`` is True when the piston came into
    the stall moving against ``direction``: the friction force then swings
    from one Coulomb limit to the other, so ``friction_estimate_n`` is ~2 F_c
    (eq 3, Paper 1) instead of ~F_c for a restart in the same direction.
    ``coulomb_friction_estimate_n`` and ``coulomb_error_time_integral_m_s``
    divide by that swing (2 for a reversal, 1 otherwise): the Coulomb friction
    and the error-time integral per F_c of eq 3-15, comparable with §3.3.
    """

    start_s: float
    end_s: float
    duration_s: float
    mean_error_m: float
    error_time_integral_m_s: float
    pressure_start_pa: float
    pressure_end_pa: float
    pressure_rise_pa: float
    friction_estimate_n: float
    direction: int
    reversal: bool = False
    coulomb_friction_estimate_n: float = float('nan')
    coulomb_error_time_integral_m_s: float = float('nan')

    def to_dict(self) -> dict[str, Any]:
        """Plain-float dict with the field names (SI units in the key names)."""
        d = asdict(self)
        out: dict[str, Any] = {k: float(v) for k, v in d.items()}
        out['direction'] = int(self.direction)
        out['reversal'] = bool(self.reversal)
        return out


def _json_float(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


@dataclass(frozen=True)
class BenchMetrics:
    """Result of :func:`analyse_bench`.

    ``tracking_*`` are over the analysis window (after ``settle_s``) [m].
    ``median_error_time_integral_m_s`` is the median of |error-time integral|
    over the stalls [m s]; the ``median_coulomb_*`` figures are the medians of
    the per-stall values normalised by the friction swing (see :class:`Stall`).
    The medians are NaN when there is no stall.
    """

    tracking_rms_error_m: float
    tracking_max_error_m: float
    stalls: tuple[Stall, ...]
    stall_count: int
    median_friction_estimate_n: float
    median_error_time_integral_m_s: float
    total_stall_time_s: float
    median_coulomb_friction_estimate_n: float = float('nan')
    median_coulomb_error_time_integral_m_s: float = float('nan')

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly dict: floats in SI units (NaN becomes ``None``), stalls as dicts."""
        return {
            'tracking_rms_error_m': float(self.tracking_rms_error_m),
            'tracking_max_error_m': float(self.tracking_max_error_m),
            'stall_count': int(self.stall_count),
            'median_friction_estimate_n': _json_float(self.median_friction_estimate_n),
            'median_error_time_integral_m_s': _json_float(self.median_error_time_integral_m_s),
            'median_coulomb_friction_estimate_n':
                _json_float(self.median_coulomb_friction_estimate_n),
            'median_coulomb_error_time_integral_m_s':
                _json_float(self.median_coulomb_error_time_integral_m_s),
            'total_stall_time_s': float(self.total_stall_time_s),
            'stalls': [s.to_dict() for s in self.stalls],
        }


# ----------------------------------------------------------------- linear theory (Paper 1 §5)

def _positive(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value) or value <= 0.0:
        raise ValueError(f'{name} must be finite and > 0, got {value!r}')
    return value


def holding_pressure_pa(supply_pa: float, annulus_area_m2: float, piston_area_m2: float,
                        load_mass_kg: float, gravity_m_s2: float) -> float:
    """Piston-side pressure that holds a load at rest with no friction [Pa].

    From the force balance P_c A_p - P_s A_a - F_f = F_h with F_h = M g and
    F_f = 0 (eq 3-1 / Paper 1 eq 1): P_c = (P_s A_a + M g) / A_p.
    """
    a_p = _positive('piston_area_m2', piston_area_m2)
    return (float(supply_pa) * float(annulus_area_m2)
            + float(load_mass_kg) * float(gravity_m_s2)) / a_p


def elastance_compliant_n_per_m5(adiabatic_index: float, mean_pressure_pa: float,
                                 mean_gas_volume_m3: float) -> float:
    """Hydraulic elastance of the accumulator (compliant) system E_c = n P_m / V_m [N/m^5].

    Paper 1 eq 14 (thesis eq 3-13).
    """
    n = _positive('adiabatic_index', adiabatic_index)
    p_m = _positive('mean_pressure_pa', mean_pressure_pa)
    v_m = _positive('mean_gas_volume_m3', mean_gas_volume_m3)
    return n * p_m / v_m  # eq 14


def valve_cx_m3_per_s(kv: float, supply_pa: float, mean_pa: float) -> float:
    """Linearised valve flow gain C_x = K_v sqrt(P_s - P_m) [m^3/s per unit spool].

    Slope of the orifice law Q_v = K_v X sqrt(P_s - P_a) (Paper 1 eq 5) with
    respect to the normalised spool displacement X, at P_a = P_m (eq 12).
    """
    kv = _positive('kv', kv)
    drop = float(supply_pa) - float(mean_pa)
    if not math.isfinite(drop) or drop <= 0.0:
        raise ValueError(f'supply_pa ({supply_pa!r}) must exceed mean_pa ({mean_pa!r})')
    return kv * math.sqrt(drop)  # eq 12


def error_time_integral_theory_m_s(coulomb_friction_n: float, elastance_n_per_m5: float,
                                   kp_per_m: float, cx_m3_per_s: float,
                                   piston_area_m2: float) -> float:
    """Error-time integral needed to overcome Coulomb friction, F_c / (E_h K_p C_x A_p) [m s].

    Paper 1 eq 16 (thesis eq 3-15).  ``kp_per_m`` is the proportional gain
    from position error [m] to normalised spool displacement [-].
    """
    f_c = float(coulomb_friction_n)
    if not math.isfinite(f_c) or f_c < 0.0:
        raise ValueError(f'coulomb_friction_n must be finite and >= 0, got {f_c!r}')
    e_h = _positive('elastance_n_per_m5', elastance_n_per_m5)
    k_p = _positive('kp_per_m', kp_per_m)
    c_x = _positive('cx_m3_per_s', cx_m3_per_s)
    a_p = _positive('piston_area_m2', piston_area_m2)
    return f_c / (e_h * k_p * c_x * a_p)  # eq 16


# ----------------------------------------------------------------- input checks

def _as_series(name: str, value: Any, n: int | None) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f'{name} must be a numeric array of shape (N,): {exc}') from None
    if arr.ndim != 1:
        raise ValueError(f'{name} must have shape (N,), got shape {arr.shape}')
    if n is not None and arr.shape[0] != n:
        raise ValueError(f'{name} has {arr.shape[0]} samples but t_s has {n}')
    if not np.all(np.isfinite(arr)):
        bad = int(np.flatnonzero(~np.isfinite(arr))[0])
        raise ValueError(f'{name} is not finite at index {bad} ({arr[bad]!r})')
    return arr


def _check_threshold(name: str, value: float, *, allow_zero: bool) -> float:
    value = float(value)
    if not math.isfinite(value) or value < 0.0 or (value == 0.0 and not allow_zero):
        op = '>= 0' if allow_zero else '> 0'
        raise ValueError(f'{name} must be finite and {op}, got {value!r}')
    return value


# ----------------------------------------------------------------- signal helpers

def _odd_window(samples: float, available: int) -> int:
    w = max(5, 2 * int(round(samples / 2.0)) + 1)
    if w > available:
        w = available if available % 2 == 1 else available - 1
    return w


def _smoothed(t_s: np.ndarray, x: np.ndarray, window_s: float, deriv: int) -> np.ndarray:
    """Savitzky-Golay value (deriv=0) or slope (deriv=1) of x(t) at the samples t_s, shape (N,).

    The series is resampled linearly onto a uniform grid at the median
    period, filtered there (quadratic, ``window_s`` wide) and interpolated
    back, so gaps and jitter in ``t_s`` do not bias the derivative.
    """
    n = t_s.shape[0]
    dt = float(np.median(np.diff(t_s)))
    n_grid = int(round((t_s[-1] - t_s[0]) / dt)) + 1
    if n_grid > _MAX_RESAMPLE_FACTOR * n + 1000:
        raise ValueError(f't_s is too irregular: median period {dt!r} s but span '
                         f'{t_s[-1] - t_s[0]!r} s over {n} samples')
    grid = t_s[0] + dt * np.arange(n_grid)
    xu = np.interp(grid, t_s, x)
    w = _odd_window(window_s / dt, n_grid)
    if w < 3:
        yu = np.gradient(xu, dt) if deriv == 1 else xu
    else:
        yu = savgol_filter(xu, w, min(2, w - 1), deriv=deriv, delta=dt, mode='interp')
    return np.interp(t_s, grid, yu)


def _segment_fit(values: np.ndarray, window: int) -> np.ndarray:
    """Savitzky-Golay smoothing of one segment using only its own samples, shape (L,)."""
    length = values.shape[0]
    if length < 3:
        return values.copy()
    w = _odd_window(window, length)
    return savgol_filter(values, w, min(2, w - 1), mode='interp')


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Inclusive (first, last) index pairs of the True runs of a boolean (N,) mask."""
    padded = np.concatenate(([False], mask, [False])).astype(np.int8)
    edges = np.diff(padded)
    starts = np.flatnonzero(edges == 1)
    stops = np.flatnonzero(edges == -1) - 1
    return list(zip(starts.tolist(), stops.tolist()))


def _stationary_runs(position_m: np.ndarray, speed_m_s: np.ndarray, threshold_m_s: float,
                     tolerance_m: float, half_window: int) -> list[tuple[int, int]]:
    """Runs where the piston is still, with edges refined on the raw position."""
    n = position_m.shape[0]
    merged: list[tuple[int, int]] = []
    for a, b in _runs(speed_m_s <= threshold_m_s):
        ref_start = float(np.median(position_m[a:min(b, a + half_window) + 1]))
        ref_end = float(np.median(position_m[max(a, b - half_window):b + 1]))
        while a > 0 and abs(position_m[a - 1] - ref_start) <= tolerance_m:
            a -= 1
        while b < n - 1 and abs(position_m[b + 1] - ref_end) <= tolerance_m:
            b += 1
        if merged and a <= merged[-1][1] + 1:
            merged[-1] = (merged[-1][0], max(merged[-1][1], b))
        else:
            merged.append((a, b))
    return merged


# ----------------------------------------------------------------- main entry point

def analyse_bench(t_s: Any, demand_m: Any, position_m: Any, pressure_pa: Any,
                  piston_area_m2: float, *,
                  stall_velocity_m_s: float = DEFAULT_STALL_VELOCITY_M_S,
                  min_stall_duration_s: float = DEFAULT_MIN_STALL_DURATION_S,
                  min_error_m: float = DEFAULT_MIN_ERROR_M,
                  settle_s: float = DEFAULT_SETTLE_S,
                  smoothing_window_s: float = DEFAULT_SMOOTHING_WINDOW_S,
                  min_pressure_rise_pa: float = DEFAULT_MIN_PRESSURE_RISE_PA,
                  min_monotonicity: float = DEFAULT_MIN_MONOTONICITY,
                  position_resolution_m: float = DEFAULT_POSITION_RESOLUTION_M
                  ) -> BenchMetrics:
    """Tracking error and friction stalls of one bench run (thesis §3.3, Figs 3.19-3.24).

    :param t_s: sample times [s], shape (N,), strictly increasing, ~1 kHz.
    :param demand_m: position demand [m], shape (N,).
    :param position_m: measured piston position [m], shape (N,) (may be ADC-quantised).
    :param pressure_pa: piston-side pressure P_c [Pa], shape (N,).
    :param piston_area_m2: full piston area A_p [m^2].
    :param stall_velocity_m_s: piston speed at or below which it counts as stationary [m/s].
    :param min_stall_duration_s: shortest stall reported [s].
    :param min_error_m: smallest |demand - position| during a stall [m].
    :param settle_s: initial span excluded from the metrics and from stall detection [s].
    :param smoothing_window_s: Savitzky-Golay window for velocity and pressure fits [s].
    :param min_pressure_rise_pa: smallest pressure change towards breakaway [Pa].
    :param min_monotonicity: smallest |net pressure change| / total variation [-], in (0, 1].
    :param position_resolution_m: position quantisation step [m]; stall edges are
        refined to where the position leaves the stall by more than two steps.
    :raises ValueError: naming the offending argument.

    The detector is described in the module docstring.
    """
    t = _as_series('t_s', t_s, None)
    n = t.shape[0]
    if n < 2:
        raise ValueError(f't_s needs at least 2 samples, got {n}')
    demand = _as_series('demand_m', demand_m, n)
    position = _as_series('position_m', position_m, n)
    pressure = _as_series('pressure_pa', pressure_pa, n)
    steps = np.diff(t)
    if np.any(steps <= 0.0):
        bad = int(np.flatnonzero(steps <= 0.0)[0])
        raise ValueError(f't_s must be strictly increasing: t_s[{bad + 1}] = {t[bad + 1]!r} '
                         f'<= t_s[{bad}] = {t[bad]!r}')
    area = float(piston_area_m2)
    if not math.isfinite(area) or area <= 0.0:
        raise ValueError(f'piston_area_m2 must be finite and > 0, got {piston_area_m2!r}')
    v_th = _check_threshold('stall_velocity_m_s', stall_velocity_m_s, allow_zero=False)
    min_dur = _check_threshold('min_stall_duration_s', min_stall_duration_s, allow_zero=False)
    min_err = _check_threshold('min_error_m', min_error_m, allow_zero=False)
    settle = _check_threshold('settle_s', settle_s, allow_zero=True)
    window_s = _check_threshold('smoothing_window_s', smoothing_window_s, allow_zero=False)
    min_rise = _check_threshold('min_pressure_rise_pa', min_pressure_rise_pa, allow_zero=True)
    resolution = _check_threshold('position_resolution_m', position_resolution_m,
                                  allow_zero=False)
    mono = float(min_monotonicity)
    if not (0.0 < mono <= 1.0):
        raise ValueError(f'min_monotonicity must be in (0, 1], got {min_monotonicity!r}')

    i_settle = int(np.searchsorted(t, t[0] + settle, side='left'))
    if n - i_settle < 2:
        raise ValueError(f'settle_s = {settle!r} s leaves fewer than 2 samples of the '
                         f'{t[-1] - t[0]!r} s record')

    error = demand - position
    window_err = error[i_settle:]
    rms = float(np.sqrt(np.mean(window_err ** 2)))
    max_abs = float(np.max(np.abs(window_err)))

    dt = float(np.median(steps))
    half_window = max(1, int(round(0.5 * window_s / dt)))
    speed = np.abs(_smoothed(t, position, window_s, deriv=1))
    tolerance_m = 2.0 * resolution

    stalls: list[Stall] = []
    for a, b in _stationary_runs(position, speed, v_th, tolerance_m, half_window):
        if b >= n - 1:
            continue                              # no breakaway observed
        sign = 1.0 if error[b] > 0.0 else -1.0
        if sign * error[b] < min_err:
            continue                              # not stuck away from the demand
        k = b
        while k > a and sign * error[k - 1] >= min_err:
            k -= 1
        if k < i_settle or k == 0:
            continue                              # start not observed
        seg = slice(k, b + 1)
        duration = float(t[b] - t[k])
        if duration < min_dur:
            continue
        fitted = _segment_fit(pressure[seg], 2 * half_window + 1)
        rise = float(fitted[-1] - fitted[0])
        variation = float(np.sum(np.abs(np.diff(fitted))))
        if sign * rise <= 0.0 or sign * rise < min_rise:
            continue                              # pressure not pushing towards the demand
        if abs(rise) < mono * variation:
            continue                              # not monotonic
        ref_end = float(np.median(position[max(k, b - half_window):b + 1]))
        after = position[min(n - 1, b + 2 * half_window)] - ref_end
        direction = 1 if after > 0.0 else -1 if after < 0.0 else int(sign)
        reversal = False
        if a > 0:                                 # how the piston came into the stall
            ref_start = float(np.median(position[a:min(b, a + half_window) + 1]))
            before = position[max(0, a - 2 * half_window)] - ref_start
            reversal = abs(before) > tolerance_m and (before > 0.0) == (direction > 0)
        integral = float(np.trapezoid(error[seg], t[seg]))
        swing = 2.0 if reversal else 1.0          # friction goes from -F_c to +F_c at a reversal
        stalls.append(Stall(
            start_s=float(t[k]), end_s=float(t[b]), duration_s=duration,
            mean_error_m=integral / duration, error_time_integral_m_s=integral,
            pressure_start_pa=float(fitted[0]), pressure_end_pa=float(fitted[-1]),
            pressure_rise_pa=rise, friction_estimate_n=abs(rise) * area,  # §3.3.1
            direction=direction, reversal=reversal,
            coulomb_friction_estimate_n=abs(rise) * area / swing,
            coulomb_error_time_integral_m_s=abs(integral) / swing))

    if stalls:
        med_f = float(np.median([s.friction_estimate_n for s in stalls]))
        med_i = float(np.median([abs(s.error_time_integral_m_s) for s in stalls]))
        med_cf = float(np.median([s.coulomb_friction_estimate_n for s in stalls]))
        med_ci = float(np.median([s.coulomb_error_time_integral_m_s for s in stalls]))
    else:
        med_f = med_i = med_cf = med_ci = float('nan')
    return BenchMetrics(
        tracking_rms_error_m=rms, tracking_max_error_m=max_abs, stalls=tuple(stalls),
        stall_count=len(stalls), median_friction_estimate_n=med_f,
        median_error_time_integral_m_s=med_i,
        total_stall_time_s=float(sum(s.duration_s for s in stalls)),
        median_coulomb_friction_estimate_n=med_cf, median_coulomb_error_time_integral_m_s=med_ci)
