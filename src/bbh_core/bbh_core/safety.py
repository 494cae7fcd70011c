"""Safety layer of the hardware I/O path: watchdog, latch, e-stop, soft limits, sensor faults.

Pure logic, no ROS: ``bbh_hw`` feeds it one DAQ sample and at most one valve
command per control period and writes whatever :meth:`SafetySupervisor.drive_for_period`
returns.  Time is counted in DAQ sample periods (period index ``k``), never
in wall-clock time, so a lock-step run is deterministic and a run on the
robot trips after the same number of periods.

Conventions: ``drive`` is the normalised valve command of shape
(n_actuators,), 1.0 = rated spool current (see :class:`bbh_core.daq.Calibration`);
a drive > 0 extends the piston (position + = extension, 0 at mid-stroke).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ._jit import njit


@njit
def sensor_fault_index(pot_v, pressure_v, pot_max_v, pressure_low_v, pressure_high_v) -> int:
    """The first out-of-range reading: i for potentiometer i, n + i for pressure i
    (n = len(pot_v)), -1 when all are in range.  NaN is out of range.

    :param pot_v: potentiometer voltages (n,) [V], in range when |v| <= ``pot_max_v``.
    :param pressure_v: transducer voltages (n,) [V], in range within [low, high].
    """
    n = pot_v.shape[0]
    for i in range(n):
        if not abs(pot_v[i]) <= pot_max_v:
            return i
    for i in range(pressure_v.shape[0]):
        v = pressure_v[i]
        if not (pressure_low_v <= v and v <= pressure_high_v):
            return n + i
    return -1


# SafetySupervisor.state: latched fault flag, period of the last command (-1: none yet)
(SS_FAULTED, SS_LAST_COMMAND, SS_RESET_PERIOD) = range(3)
# safe_drive() results other than a count of soft-limit refusals
NULL_FAULT, NULL_NO_COMMAND, NULL_WATCHDOG = -1, -2, -3


@njit
def accept_command(drive, stored) -> int:
    """Store a valve command (n,) in ``stored``, or null it: -1, or the index of the
    first non-finite value (``stored`` then all 0)."""
    for i in range(drive.shape[0]):
        if not math.isfinite(drive[i]):
            for j in range(stored.shape[0]):
                stored[j] = 0.0
            return i
    for i in range(drive.shape[0]):
        stored[i] = drive[i]
    return -1


@njit
def soft_limits(drive, position_m, edge_m, out) -> int:
    """``out`` = ``drive`` with each drive further into an end stop beyond ±``edge_m``
    zeroed; returns how many were zeroed.  Arrays (n,)."""
    refused = 0
    for i in range(drive.shape[0]):
        d = drive[i]
        y = position_m[i]
        if (y >= edge_m and d > 0.0) or (y <= -edge_m and d < 0.0):
            out[i] = 0.0
            refused += 1
        else:
            out[i] = d
    return refused


@njit
def safe_drive(period_index, state, stored, position_m, watchdog_periods, edge_m, out) -> int:
    """:meth:`SafetySupervisor.drive_for_period` into ``out`` (n,): the number of soft-limit
    refusals, or NULL_FAULT / NULL_NO_COMMAND / NULL_WATCHDOG with ``out`` all 0 (the
    watchdog trip itself is latched by the caller, which words the cause)."""
    null = NULL_FAULT if state[SS_FAULTED] != 0 else \
        NULL_NO_COMMAND if state[SS_LAST_COMMAND] < 0 else \
        NULL_WATCHDOG if period_index - state[SS_LAST_COMMAND] > watchdog_periods else 0
    if null != 0:
        for i in range(out.shape[0]):
            out[i] = 0.0
        return null
    return soft_limits(stored, position_m, edge_m, out)


@dataclass(frozen=True)
class SafetyLimits:
    """Limits of the safety layer.

    :param watchdog_periods: a command older than this many control periods
        trips the watchdog (default 3).
    :param half_stroke_m: half the cylinder stroke [m] (Table 3.3: 80 mm stroke).
    :param soft_limit_margin_m: within this distance of either end, a drive
        further into that end is refused [m].
    :param pot_limit_v: largest physically possible potentiometer voltage
        magnitude [V]: 5 V across the pot, 0 V at mid-stroke (Table 3.6,
        §3.1.3.1), so ±2.5 V.
    :param pressure_max_v: top of the pressure transducer output [V] (Table 3.8: 0-5 V).
    :param sensor_tolerance_v: allowance beyond the physical range before a
        reading is called a sensor fault (noise, converter LSB) [V].
    """

    watchdog_periods: int
    half_stroke_m: float
    soft_limit_margin_m: float
    pot_limit_v: float
    pressure_max_v: float
    sensor_tolerance_v: float

    def __post_init__(self):
        if self.watchdog_periods < 1:
            raise ValueError(f'watchdog_periods must be >= 1, got {self.watchdog_periods}')
        if not 0.0 <= self.soft_limit_margin_m < self.half_stroke_m:
            raise ValueError(f'soft_limit_margin_m {self.soft_limit_margin_m} must lie in '
                             f'[0, half stroke {self.half_stroke_m})')


@dataclass
class SafetyCounters:
    """Error counts reported in diagnostics."""

    nan_commands: int = 0
    soft_limit_refusals: int = 0
    sensor_faults: int = 0
    watchdog_trips: int = 0
    writer_faults: int = 0
    stale_commands: int = 0          # commands for a period before the last reset (ignored)
    late_commands: int = 0
    malformed_commands: int = 0      # valve commands that could not be decoded (never applied)
    per_sensor: dict = field(default_factory=dict)


class SafetySupervisor:
    """Decides the valve drive of every control period.

    Rules, each applied by :meth:`drive_for_period`:

    * before the first command, and while a fault is latched: every valve at null;
    * watchdog: a last command more than ``watchdog_periods`` periods old
      latches ``watchdog`` and nulls every valve until :meth:`reset`;
    * a NaN/inf command is refused (counted) and that period's drive is null;
    * soft limits: a drive further into an end stop within the margin is set
      to 0 for that actuator (counted);
    * :meth:`check_sensors` latches a sensor fault for a pot or pressure
      voltage outside its physical range (broken wire, over-range);
    * :meth:`estop` and :meth:`latch` latch a named cause;
    * :meth:`reset` clears it; a command for a period before the reset is
      stale (a controller still working through the periods it answered while
      latched) and is ignored, so it can neither drive the valves nor age the
      watchdog.
    """

    def __init__(self, names: list[str], limits: SafetyLimits):
        self.names = list(names)
        self.n = len(self.names)
        self.limits = limits
        self.counters = SafetyCounters()
        #: explicit state of the 1 kHz path (SS_*): latched flag, last command period, period
        #: of the last reset (-1: none); it and the stored drive are only ever written in place
        self.state = np.array([0, -1, -1], dtype=np.int64)
        self._fault: str | None = None
        self.fault_period: int | None = None
        self._drive = np.zeros(self.n)
        self._null = np.zeros(self.n)
        self._out = np.zeros(self.n)
        self.edge_m = limits.half_stroke_m - limits.soft_limit_margin_m

    @property
    def fault(self) -> str | None:
        """The latched cause, None when not latched."""
        return self._fault

    @fault.setter
    def fault(self, cause: str | None) -> None:
        self._fault = cause
        self.state[SS_FAULTED] = 0 if cause is None else 1

    @property
    def last_command_period(self) -> int | None:
        k = int(self.state[SS_LAST_COMMAND])
        return None if k < 0 else k

    @last_command_period.setter
    def last_command_period(self, period_index: int | None) -> None:
        self.state[SS_LAST_COMMAND] = -1 if period_index is None else int(period_index)

    # ------------------------------------------------------------------ inputs
    def is_stale(self, period_index: int) -> bool:
        """True for a command of a period before the last :meth:`reset`."""
        return period_index < self.state[SS_RESET_PERIOD]

    def record_command(self, period_index: int, drive) -> str | None:
        """Take one valve command; returns the reason it was refused, or None.

        A refused (non-finite or wrong-length) command still proves the
        controller alive, so it refreshes the watchdog, but its drive is null.
        A stale command (for a period before the last :meth:`reset`) is ignored
        and counted: it changes neither the drive nor the watchdog.
        """
        if self.is_stale(period_index):
            self.counters.stale_commands += 1
            return (f'command for period {period_index} precedes the reset at period '
                    f'{int(self.state[SS_RESET_PERIOD])}; ignored')
        d = np.asarray(drive, dtype=float)
        self.state[SS_LAST_COMMAND] = int(period_index)
        if d.shape != (self.n,):
            self.counters.nan_commands += 1
            self._drive[:] = 0.0
            return f'command has {d.size} values, expected {self.n} ({", ".join(self.names)})'
        if accept_command(d, self._drive) >= 0:
            self.counters.nan_commands += 1
            bad = [f'{name}={value!r}' for name, value in zip(self.names, d.tolist())
                   if not math.isfinite(value)]
            return f'non-finite command {", ".join(bad)}; valves set to null'
        return None

    def check_sensors(self, period_index: int, pot_v: np.ndarray,
                      pressure_v: np.ndarray) -> str | None:
        """Latch a sensor fault for out-of-range readings; returns the cause or None.

        :param pot_v: potentiometer voltages, shape (n_actuators,) [V].
        :param pressure_v: pressure transducer voltages, shape (n_actuators,) [V].
        """
        pot = np.asarray(pot_v, dtype=float)
        pv = np.asarray(pressure_v, dtype=float)
        lim, tol = self.limits, self.limits.sensor_tolerance_v
        i = sensor_fault_index(pot, pv, lim.pot_limit_v + tol, -tol, lim.pressure_max_v + tol)
        return None if i < 0 else self.sensor_fault(period_index, i, pot, pv)

    def sensor_fault(self, period_index: int, index: int, pot_v: np.ndarray,
                     pressure_v: np.ndarray) -> str:
        """Count and latch the fault :func:`sensor_fault_index` found; returns its cause."""
        lim, n = self.limits, len(pot_v)
        if index < n:
            name = self.names[index]
            cause = (f'sensor fault: {name} potentiometer reads {pot_v[index]:.3f} V, outside '
                     f'its physical range ±{lim.pot_limit_v:g} V (broken wire?)')
            self._count_sensor(f'{name}.position')
        else:
            name = self.names[index - n]
            cause = (f'sensor fault: {name} pressure reads {pressure_v[index - n]:.3f} V, '
                     f'outside the transducer range 0-{lim.pressure_max_v:g} V')
            self._count_sensor(f'{name}.pressure')
        self.counters.sensor_faults += 1
        self.latch(period_index, cause)
        return cause

    def _count_sensor(self, key: str) -> None:
        self.counters.per_sensor[key] = self.counters.per_sensor.get(key, 0) + 1

    def latch(self, period_index: int, cause: str) -> None:
        """Latch a fault (the first cause is kept until :meth:`reset`)."""
        if self.fault is None:
            self.fault = cause
            self.fault_period = int(period_index)

    def estop(self, period_index: int) -> None:
        """Emergency stop: valves to null, latched."""
        self.latch(period_index, 'e-stop requested')

    def reset(self, period_index: int) -> str | None:
        """Clear the latched fault at period ``period_index``; returns the cleared cause.

        The watchdog restarts: the valves stay at null until a command for
        ``period_index`` or later arrives, and commands for earlier periods that
        arrive after the reset are ignored (:meth:`record_command`).
        """
        cause = self.fault
        self.fault = None
        self.fault_period = None
        self.last_command_period = None
        self.state[SS_RESET_PERIOD] = int(period_index)
        self._drive[:] = 0.0
        return cause

    # ------------------------------------------------------------------ output
    def command_age(self, period_index: int) -> int | None:
        """Periods since the last command (0 = a command for this period), None if none yet."""
        if self.last_command_period is None:
            return None
        return int(period_index) - self.last_command_period

    def drive_for_period(self, period_index: int, piston_position_m: np.ndarray) -> np.ndarray:
        """The drive to apply over period ``period_index``, shape (n_actuators,).

        :param piston_position_m: measured positions of this period [m], 0 = mid-stroke.
        """
        y = np.asarray(piston_position_m, dtype=float)
        if y.shape != self._drive.shape:             # broadcasting: the array form
            if self.fault is not None or self.last_command_period is None:
                return self._null.copy()
            if not self._watchdog_trips(period_index):
                return self.apply_soft_limits(self._drive, y)
            return self._null.copy()
        out = self._out
        r = safe_drive(int(period_index), self.state, self._drive, y,
                       self.limits.watchdog_periods, self.edge_m, out)
        if r == NULL_WATCHDOG:
            self._watchdog_trips(period_index)
        elif r > 0:
            self.counters.soft_limit_refusals += r
        return out.copy()

    def _watchdog_trips(self, period_index: int) -> bool:
        """Latch the watchdog if the last command is too old; True if it tripped."""
        age = self.command_age(period_index)
        if age is None or age <= self.limits.watchdog_periods:
            return False
        self.counters.watchdog_trips += 1
        self.latch(period_index, f'watchdog: no valve command since period '
                                 f'{self.last_command_period} ({age} periods, limit '
                                 f'{self.limits.watchdog_periods})')
        return True

    def apply_soft_limits(self, drive: np.ndarray, piston_position_m: np.ndarray) -> np.ndarray:
        """Zero each drive that pushes further into an end stop within the margin."""
        edge = self.limits.half_stroke_m - self.limits.soft_limit_margin_m
        y = np.asarray(piston_position_m, dtype=float)
        d = drive.copy() if type(drive) is np.ndarray and drive.dtype == np.float64 else \
            np.array(drive, dtype=float)
        if y.shape != d.shape:                       # broadcasting, as the array form
            into_end = ((y >= edge) & (d > 0.0)) | ((y <= -edge) & (d < 0.0))
            if into_end.any():
                self.counters.soft_limit_refusals += int(into_end.sum())
                d[into_end] = 0.0
            return d
        refused = soft_limits(d, y, edge, d)
        if refused:
            self.counters.soft_limit_refusals += refused
        return d


def dither_volts(period_index: int, control_period_s: float, amplitude_v: float,
                 frequency_hz: float) -> float:
    """Sinusoidal valve dither for period k [V]: A·sin(2π f k dt).

    Thesis §4.3.1: 10% of the maximum drive amplitude at 120 Hz.  The phase
    comes from the period index only, so lock-step runs stay deterministic.
    """
    if amplitude_v == 0.0:
        return 0.0
    return amplitude_v * math.sin(2.0 * math.pi * frequency_hz * period_index * control_period_s)


def check_single_writer(publishers: list[str], allowed: int = 1) -> str | None:
    """Cause string if more than ``allowed`` publishers write the command topic, else None.

    :param publishers: fully qualified node names of the publishers.
    """
    if len(publishers) > allowed:
        return (f'single writer violated: {len(publishers)} publishers on the valve command '
                f'topic ({", ".join(sorted(publishers))}); commands refused')
    return None


class JitterStats:
    """Loop period statistics from wall-clock sample arrival times.

    Keeps a bounded window of periods [s]; percentiles use numpy's default
    (linear) interpolation.
    """

    def __init__(self, nominal_period_s: float, window: int = 100_000):
        self.nominal_period_s = nominal_period_s
        self._buf = np.zeros(window)
        self._n = 0
        self._last: float | None = None
        self.overruns = 0
        self.missed_samples = 0

    def add_arrival(self, t_s: float) -> None:
        """Record one sample arrival at monotonic time ``t_s`` [s]."""
        if self._last is not None:
            self._buf[self._n % self._buf.size] = t_s - self._last
            self._n += 1
        self._last = t_s

    def add_overrun(self) -> None:
        """A sample arrived before the previous one was answered."""
        self.overruns += 1

    def add_missed(self, n: int) -> None:
        """``n`` sample periods never arrived (gap in the period index)."""
        self.missed_samples += n

    def periods_s(self) -> np.ndarray:
        return self._buf[:min(self._n, self._buf.size)].copy()

    def summary(self) -> dict[str, float]:
        """mean period and jitter |period - nominal| percentiles [s]; empty before 2 arrivals."""
        p = self.periods_s()
        if p.size == 0:
            return {}
        jitter = np.abs(p - self.nominal_period_s)
        return {
            'samples': int(p.size),
            'period_mean_s': float(p.mean()),
            'jitter_p50_s': float(np.percentile(jitter, 50)),
            'jitter_p99_s': float(np.percentile(jitter, 99)),
            'jitter_max_s': float(jitter.max()),
            'overruns': int(self.overruns),
            'missed_samples': int(self.missed_samples),
        }
