"""Human-facing output of the BBH1 bench analysis: a Fig 3.19/3.20-style plot and a text summary.

No ROS here: inputs are numpy arrays and :class:`bbh_core.analysis.BenchMetrics`.
The plot uses matplotlib's Agg canvas directly (no pyplot, no global backend).
"""
from __future__ import annotations

import math
import pathlib
from typing import Any, Iterable, Mapping

import numpy as np

from bbh_core.analysis.bench import (
    THESIS_COULOMB_FRICTION_N,
    THESIS_ERROR_TIME_INTEGRAL_MEASURED_M_S,
    THESIS_ERROR_TIME_INTEGRAL_THEORY_M_S,
    BenchMetrics,
    Stall,
)

_MM_PER_M = 1e3
_BAR_PER_PA = 1e-5
_MM_S_PER_M_S = 1e3


def _series(name: str, value: Any, n: int | None) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 1:
        raise ValueError(f'{name} must have shape (N,), got shape {arr.shape}')
    if n is not None and arr.shape[0] != n:
        raise ValueError(f'{name} has {arr.shape[0]} samples but t_s has {n}')
    return arr


def plot_bench(path_png: str | pathlib.Path, t_s: Any, demand_m: Any, position_m: Any,
               pressure_pa: Any, stalls: Iterable[Stall] = (), title: str = '') -> pathlib.Path:
    """Write a two-panel PNG like thesis Figs 3.19/3.20 and return its path.

    Top: demand and measured position [mm]; bottom: piston-side pressure
    [bar]; both share the time axis [s] and the stall intervals are shaded.

    :param t_s: sample times [s], shape (N,).
    :param demand_m: position demand [m], shape (N,).
    :param position_m: piston position [m], shape (N,).
    :param pressure_pa: piston-side pressure [Pa], shape (N,).
    :param stalls: stalls to shade (their ``start_s``/``end_s`` on the ``t_s`` axis).
    :raises ValueError: if the arrays do not share one shape (N,).
    :raises OSError: if the file cannot be written.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    t = _series('t_s', t_s, None)
    demand = _series('demand_m', demand_m, t.shape[0])
    position = _series('position_m', position_m, t.shape[0])
    pressure = _series('pressure_pa', pressure_pa, t.shape[0])
    path = pathlib.Path(path_png)

    fig = Figure(figsize=(9.0, 6.0), layout='constrained')
    FigureCanvasAgg(fig)
    ax_pos, ax_p = fig.subplots(2, 1, sharex=True)
    ax_pos.plot(t, demand * _MM_PER_M, '--', color='tab:red', lw=1.2, label='demand')
    ax_pos.plot(t, position * _MM_PER_M, color='tab:blue', lw=1.2, label='piston position')
    ax_p.plot(t, pressure * _BAR_PER_PA, color='tab:green', lw=1.2, label='piston-side pressure')
    stalls = tuple(stalls)
    for i, stall in enumerate(stalls):
        for ax in (ax_pos, ax_p):
            ax.axvspan(stall.start_s, stall.end_s, color='0.6', alpha=0.3, lw=0,
                       label='stall' if (i == 0 and ax is ax_pos) else None)
    ax_pos.set_ylabel('position [mm]')
    ax_p.set_ylabel('pressure [bar]')
    ax_p.set_xlabel('time [s]')
    for ax in (ax_pos, ax_p):
        ax.grid(True, alpha=0.4)
        ax.legend(loc='best', fontsize='small')
    if title:
        ax_pos.set_title(title)
    fig.savefig(path, dpi=120)
    return path


def _fmt(value: float, digits: int = 3) -> str:
    if value is None or not math.isfinite(value):
        return 'n/a'
    return f'{value:.{digits}g}'


def _median(values: list[float]) -> float:
    return float(np.median(values)) if values else float('nan')


def format_summary(metrics: BenchMetrics, extra: Mapping[str, Any] | None = None) -> str:
    """Readable multi-line report of ``metrics`` in mm, bar, N and mm*s.

    Compares with the thesis: F_c = 105 N (§3.3.1), error-time integral
    8.4e-2 mm*s theoretical (Paper 1 Table 3) and 0.09 mm*s measured (Fig 3.24).
    ``extra`` items (e.g. recording path, source, configured friction) are
    listed first as ``key: value`` lines.
    """
    lines = ['BBH1 bench analysis (thesis sec 3.3)']
    for key, value in (extra or {}).items():
        if isinstance(value, float):
            value = _fmt(value, 4)
        lines.append(f'  {key}: {value}')
    lines.append(f'  tracking error: RMS {_fmt(metrics.tracking_rms_error_m * _MM_PER_M)} mm, '
                 f'max {_fmt(metrics.tracking_max_error_m * _MM_PER_M)} mm')
    lines.append(f'  stalls: {metrics.stall_count} '
                 f'(total {metrics.total_stall_time_s:.3f} s stationary away from the demand)')
    if metrics.stalls:
        lines.append('     #  start[s]   end[s]  dur[s]  dir  rev  mean e[mm]  int e dt[mm*s]'
                     '  dP[bar]   F[N]')
        for i, s in enumerate(metrics.stalls, 1):
            lines.append(
                f'  {i:4d}  {s.start_s:8.3f} {s.end_s:8.3f}  {s.duration_s:6.3f}  '
                f'{s.direction:+d}  {"yes" if s.reversal else " no"}  '
                f'{s.mean_error_m * _MM_PER_M:10.3f}  '
                f'{s.error_time_integral_m_s * _MM_S_PER_M_S:14.4f}  '
                f'{s.pressure_rise_pa * _BAR_PER_PA:7.2f}  {s.friction_estimate_n:6.1f}')
    restart = [s.friction_estimate_n for s in metrics.stalls if not s.reversal]
    reverse = [s.friction_estimate_n for s in metrics.stalls if s.reversal]
    lines.append(f'  median friction estimate |dP|*A_p: '
                 f'{_fmt(metrics.median_friction_estimate_n, 4)} N '
                 f'(thesis sec 3.3.1: F_c = {THESIS_COULOMB_FRICTION_N:g} N)')
    if restart and reverse:
        lines.append(f'    restarts in the same direction: {_fmt(_median(restart), 4)} N; '
                     f'at reversals (friction swings by 2 F_c): {_fmt(_median(reverse), 4)} N '
                     f'-> F_c ~ {_fmt(0.5 * _median(reverse), 4)} N')
    elif reverse:
        lines.append(f'    all stalls are reversals (friction swings by 2 F_c): '
                     f'F_c ~ {_fmt(0.5 * _median(reverse), 4)} N')
    lines.append(f'  Coulomb friction F_c (|dP|*A_p per friction swing, median): '
                 f'{_fmt(metrics.median_coulomb_friction_estimate_n, 4)} N')
    lines.append(f'  median |error-time integral|: '
                 f'{_fmt(metrics.median_error_time_integral_m_s * _MM_S_PER_M_S, 3)} mm*s; '
                 f'per F_c: {_fmt(metrics.median_coulomb_error_time_integral_m_s * _MM_S_PER_M_S, 3)}'
                 f' mm*s')
    med_i = metrics.median_coulomb_error_time_integral_m_s
    lines.append(f'    (thesis: {THESIS_ERROR_TIME_INTEGRAL_THEORY_M_S * _MM_S_PER_M_S:.2g} mm*s '
                 f'theoretical, Paper 1 Table 3; '
                 f'{THESIS_ERROR_TIME_INTEGRAL_MEASURED_M_S * _MM_S_PER_M_S:.2g} mm*s measured, '
                 'Fig 3.24)')
    if math.isfinite(med_i):
        to_theory = med_i / THESIS_ERROR_TIME_INTEGRAL_THEORY_M_S
        to_measured = med_i / THESIS_ERROR_TIME_INTEGRAL_MEASURED_M_S
        lines.append(f'    per-F_c ratio to thesis theory {to_theory:.2f}, '
                     f'to thesis measurement {to_measured:.2f}')
    return '\n'.join(lines)
