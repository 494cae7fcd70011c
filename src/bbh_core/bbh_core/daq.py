"""Signal-level DAQ model: sensor emulation (simulator side) and calibration (bbh_hw side).

The simulator turns ground truth into what the Sensoray 526 would read
(volts, raw counter values, Table 3.10); ``bbh_hw`` turns those back into SI
with :class:`Calibration`.  Because both sides are here, the in-process run
and the ROS graph apply exactly the same conversions.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._jit import njit
from .params import RobotParams


class CommandRejected(ValueError):
    """A valve command was NaN, infinite or of the wrong length; the valve goes to null."""


def quantise(volts: np.ndarray, bits: int, range_v: float) -> np.ndarray:
    """Clip to ±range_v and round to the converter's LSB (2·range / 2^bits) [V]."""
    lsb = 2.0 * range_v / (1 << bits)
    clipped = np.clip(volts, -range_v, range_v - lsb)
    return np.round(clipped / lsb) * lsb


@njit
def _clip_quantise(values, lsb, low_v, high_v, out) -> None:
    """``out[i]`` = :func:`quantise` of ``values[i]`` with the clip range [low_v, high_v]."""
    for i in range(values.shape[0]):
        v = values[i]
        if v < low_v:
            v = low_v
        elif v > high_v:
            v = high_v
        out[i] = np.rint(v / lsb) * lsb


@njit
def _analog_inputs(y, p, pot_ch, p_ch, pot_volts_per_m, pot_limit_v, pa_per_v, p_max_v,
                   lsb, low_v, high_v, out) -> None:
    """ADC sample into ``out`` (zeros on entry): the array operations of
    :meth:`SensorEmulator.analog_inputs_v`, element by element."""
    for i in range(pot_ch.shape[0]):
        v = y[i] * pot_volts_per_m
        if v < -pot_limit_v:
            v = -pot_limit_v
        elif v > pot_limit_v:
            v = pot_limit_v
        out[pot_ch[i]] = v
    for i in range(p_ch.shape[0]):
        v = p[i] / pa_per_v
        if v < 0.0:
            v = 0.0
        elif v > p_max_v:
            v = p_max_v
        out[p_ch[i]] = v
    _clip_quantise(out, lsb, low_v, high_v, out)


@njit
def _dac_outputs(drive, volts_per_drive, dither_v, limit_v, valve_ch, lsb, low_v, high_v,
                 out) -> None:
    """DAC voltages into ``out`` (zeros on entry): the array operations of
    :meth:`Calibration.drive_to_outputs_v` for a scalar dither."""
    for i in range(valve_ch.shape[0]):
        v = drive[i] * volts_per_drive + dither_v
        if v < -limit_v:
            v = -limit_v
        elif v > limit_v:
            v = limit_v
        out[valve_ch[i]] = v
    _clip_quantise(out, lsb, low_v, high_v, out)


@njit
def _encoder_counts(angles_rad, channels, counts_per_rev, wrap, out) -> None:
    """Raw counter values into ``out`` (uint32, zeros on entry): ``round(a · cpr / 2π) mod
    wrap`` per encoder joint, rounding half to even as Python's round."""
    two_pi = 2.0 * math.pi
    for i in range(channels.shape[0]):
        out[channels[i]] = np.int64(np.rint(angles_rad[i] * counts_per_rev / two_pi)) % wrap


def _converter(daq) -> tuple[float, float, float]:
    """(LSB, low clip, high clip) [V] of the converter, as :func:`quantise` computes them."""
    lsb = 2.0 * daq.converter_range_v / (1 << daq.converter_bits)
    return lsb, -daq.converter_range_v, daq.converter_range_v - lsb


@dataclass(frozen=True)
class MeasuredState:
    """SI readings of one period; arrays have shape (n_actuators,)."""

    piston_position_m: np.ndarray
    piston_pressure_pa: np.ndarray


class SensorEmulator:
    """Ground truth -> ADC volts and encoder counts, as the real sensors would report them.

    Potentiometer: ``pot_volts_per_m`` with 0 V at mid-stroke, saturating at
    the ends of its range (Table 3.6).  Pressure transducer: 0-5 V for
    0-160 bar (§3.1.3.3), clipped to its output range.  All channels are
    quantised by the 16-bit ±10 V converter (Table 3.10).
    """

    def __init__(self, robot: RobotParams):
        self.robot = robot
        s, d = robot.sensors, robot.daq
        self._pot_ch = np.array(d.position_channels, dtype=int)
        self._p_ch = np.array(d.pressure_channels, dtype=int)
        self._pot_limit_v = 0.5 * s.pot_range_m * s.pot_volts_per_m
        self._analog = np.zeros(d.analog_in_channels)
        self._counts = np.zeros(d.encoder_channels, dtype=np.uint32)
        self._adc = _converter(d)
        mech = robot.mechanism
        self._enc_ch = list(mech.encoder_joint_channels) if mech is not None else []
        self._enc_ch_arr = np.array(self._enc_ch, dtype=np.int64)
        self._counts_per_rad = (s.encoder_counts_per_rev, 2.0 * math.pi)
        self._wrap = 1 << d.encoder_bits
        self._n_analog_in = d.analog_in_channels
        # the scalar arguments of _analog_inputs (the params are frozen dataclasses)
        self._adc_args = (s.pot_volts_per_m, self._pot_limit_v, s.pressure_pa_per_v,
                          s.pressure_max_v, *self._adc)

    def analog_inputs_v(self, piston_position_m, piston_pressure_pa: np.ndarray | None = None
                        ) -> np.ndarray:
        """ADC voltages, shape (analog_in_channels,) [V].

        Takes either a :class:`bbh_core.plant.PlantSnapshot` or the two arrays
        ``piston_position_m``, ``piston_pressure_pa`` (n_actuators,).
        """
        if piston_pressure_pa is None:
            snap = piston_position_m
            piston_position_m, piston_pressure_pa = snap.piston_position_m, snap.piston_pressure_pa
        y = np.asarray(piston_position_m, dtype=float)
        p = np.asarray(piston_pressure_pa, dtype=float)
        a = np.zeros(self._n_analog_in)
        if y.shape == self._pot_ch.shape and p.shape == self._p_ch.shape:
            _analog_inputs(y, p, self._pot_ch, self._p_ch, *self._adc_args, a)
            return a
        s, d = self.robot.sensors, self.robot.daq
        a[self._pot_ch] = np.clip(y * s.pot_volts_per_m, -self._pot_limit_v,
                                  self._pot_limit_v)
        a[self._p_ch] = np.clip(p / s.pressure_pa_per_v, 0.0, s.pressure_max_v)
        return quantise(a, d.converter_bits, d.converter_range_v)

    def encoder_counts(self, snapshot=None) -> np.ndarray:
        """Raw counter values, shape (encoder_channels,) (uint32).

        Each encoder joint (``sensors.encoder_joints``, BBH2 heel encoders of
        §4.1) counts ``encoder_counts_per_rev`` per joint revolution from 0 at
        the initial posture, wrapping at 2^encoder_bits like the Sensoray
        526 counters (Table 3.10).  Rigs without encoder joints (the bench)
        read zeros.
        """
        mech = self.robot.mechanism
        if snapshot is None or mech is None or not mech.encoder_joints \
                or snapshot.heel_angle_rad is None:
            return self._counts.copy()
        counts = self._counts.copy()
        angles = np.asarray(snapshot.heel_angle_rad, dtype=float)
        if angles.shape != self._enc_ch_arr.shape:
            raise ValueError(f'{angles.size} encoder angles for channels {self._enc_ch}')
        _encoder_counts(angles, self._enc_ch_arr, self._counts_per_rad[0], self._wrap, counts)
        return counts


class Calibration:
    """bbh_hw's conversions: ADC volts -> SI, valve drive -> DAC volts.

    ``drive`` is the normalised valve command: 1.0 is the rated spool current
    (1 A, Table 3.2), i.e. rated_current / K_mc = 10 V into the Escon
    motor controller (K_mc = 0.1 A/V, §3.2.1.2), clamped to its ±10 V input
    range (Table 3.5) and quantised by the 16-bit DAC.
    """

    def __init__(self, robot: RobotParams):
        self.robot = robot
        d = robot.daq
        self._pot_ch = np.array(d.position_channels, dtype=int)
        self._p_ch = np.array(d.pressure_channels, dtype=int)
        self._valve_ch = np.array(d.valve_channels, dtype=int)
        valve = robot.actuators[0].valve
        self.volts_per_unit_drive = valve.rated_current_a / valve.motor_controller_gain_a_per_v
        self.output_limit_v = valve.input_limit_v
        self.n_actuators = len(robot.actuators)
        self._dac = _converter(d)
        # per-period constants (the params are frozen dataclasses)
        self._actuator_names = robot.actuator_names
        self._n_analog_in = d.analog_in_channels
        self._n_analog_out = d.analog_out_channels
        self._pot_volts_per_m = robot.sensors.pot_volts_per_m
        self._pa_per_v = robot.sensors.pressure_pa_per_v

    def to_si(self, analog_in_v: np.ndarray) -> MeasuredState:
        """Convert one ADC sample, shape (analog_in_channels,), to SI."""
        return self.to_si_and_volts(analog_in_v)[0]

    def to_si_and_volts(self, analog_in_v: np.ndarray
                        ) -> tuple[MeasuredState, np.ndarray, np.ndarray]:
        """:meth:`to_si` plus the potentiometer and pressure channel voltages it read [V]."""
        a = np.asarray(analog_in_v, dtype=float)
        if a.shape != (self._n_analog_in,):
            raise ValueError(f'analog_in_v has shape {a.shape}, expected '
                             f'({self._n_analog_in},)')
        pot_v, p_v = a[self._pot_ch], a[self._p_ch]
        return (MeasuredState(pot_v / self._pot_volts_per_m, p_v * self._pa_per_v),
                pot_v, p_v)

    def encoder_angles_rad(self, counts: np.ndarray) -> np.ndarray:
        """Encoder joint angles [rad], shape (n_encoder_joints,), from raw counter values.

        Counts above half the counter range are negative angles (two's
        complement of the ``daq.encoder_bits`` wide counter).
        """
        mech = self.robot.mechanism
        if mech is None or not mech.encoder_joints:
            return np.zeros(0)
        wrap = 1 << self.robot.daq.encoder_bits
        c = np.asarray(counts, dtype=np.int64)[list(mech.encoder_joint_channels)] % wrap
        c = np.where(c >= wrap // 2, c - wrap, c)
        return c * (2.0 * math.pi / self.robot.sensors.encoder_counts_per_rev)

    def null_outputs_v(self) -> np.ndarray:
        """DAC voltages with every valve at null, shape (analog_out_channels,)."""
        return np.zeros(self._n_analog_out)

    def drive_to_outputs_v(self, drive: np.ndarray, dither_v: float | np.ndarray = 0.0
                           ) -> np.ndarray:
        """Valve drives, shape (n_actuators,), -> DAC voltages (analog_out_channels,) [V].

        :raises CommandRejected: for a wrong length or any non-finite drive,
            naming the offending value.  The caller must then output
            :meth:`null_outputs_v`.
        """
        d = np.asarray(drive, dtype=float)
        if d.shape != (self.n_actuators,):
            raise CommandRejected(f'valve command has {d.size} values, expected '
                                  f'{self.n_actuators} ({", ".join(self._actuator_names)})')
        values = d.tolist()
        if not math.isfinite(sum(values)):      # else every value is finite
            for name, value in zip(self._actuator_names, values):
                if not math.isfinite(value):
                    raise CommandRejected(f'valve command for {name!r} is {value!r}; valve set '
                                          'to null')
        out = self.null_outputs_v()
        if isinstance(dither_v, float) and len(self._valve_ch) == len(d):
            _dac_outputs(d, self.volts_per_unit_drive, dither_v, self.output_limit_v,
                         self._valve_ch, *self._dac, out)
            return out
        volts = d * self.volts_per_unit_drive + dither_v
        volts = np.clip(volts, -self.output_limit_v, self.output_limit_v)
        out[self._valve_ch] = volts
        dq = self.robot.daq
        return quantise(out, dq.converter_bits, dq.converter_range_v)

    def outputs_to_valve_volts(self, analog_out_v: np.ndarray) -> np.ndarray:
        """Simulator side: pick each valve's motor-controller voltage, shape (n_actuators,)."""
        return np.asarray(analog_out_v, dtype=float)[self._valve_ch]
