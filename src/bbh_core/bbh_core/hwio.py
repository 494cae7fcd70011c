"""One control period of the hardware I/O path, without ROS: sample in, drive out.

:class:`HwIo` joins :class:`bbh_core.daq.Calibration` (conversions, ±10 V
clamp), :class:`bbh_core.safety.SafetySupervisor` (watchdog, latch, soft
limits, sensor faults), the dither of §4.3.1 and the encoder decoder.  The
``bbh_hw`` node calls :meth:`HwIo.on_sample` for every DAQ sample,
:meth:`HwIo.on_command` for every valve command and :meth:`HwIo.answer` once
per period to get the DAC voltages, so every rule here is unit-testable and
identical on the simulator and on the robot.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .daq import Calibration, MeasuredState
from .encoders import EncoderDecoder
from .params import RobotParams
from .safety import SafetyLimits, SafetySupervisor, dither_volts


@dataclass(frozen=True)
class HwIoConfig:
    """Node-level settings of the I/O path.

    :param watchdog_periods: command age that trips the watchdog [periods].
    :param soft_limit_margin_m: soft-limit band inside each end of the stroke [m].
    :param sensor_tolerance_v: allowance beyond a sensor's physical output range [V].
    :param dither_amplitude_fraction: dither amplitude as a fraction of the
        full ±10 V drive (§4.3.1: 0.1); 0 disables dither.
    :param dither_frequency_hz: dither frequency (§4.3.1: 120 Hz).
    :param encoder_channels: counter channel of each encoder joint.
    """

    watchdog_periods: int = 3
    soft_limit_margin_m: float = 0.002
    sensor_tolerance_v: float = 0.1
    dither_amplitude_fraction: float = 0.0
    dither_frequency_hz: float = 120.0
    encoder_channels: tuple = ()


class HwIo:
    """Calibration + safety + dither for one robot; see the module docstring."""

    def __init__(self, robot: RobotParams, config: HwIoConfig):
        self.robot = robot
        self.config = config
        self.calibration = Calibration(robot)
        s, d = robot.sensors, robot.daq
        self.names = list(robot.actuator_names)
        self._pot_ch = np.array(d.position_channels, dtype=int)
        self._p_ch = np.array(d.pressure_channels, dtype=int)
        half_stroke = 0.5 * min(a.stroke_m for a in robot.actuators)
        self.safety = SafetySupervisor(self.names, SafetyLimits(
            watchdog_periods=config.watchdog_periods,
            half_stroke_m=half_stroke,
            soft_limit_margin_m=config.soft_limit_margin_m,
            pot_limit_v=0.5 * s.pot_range_m * s.pot_volts_per_m,   # Table 3.6: ±2.5 V
            pressure_max_v=s.pressure_max_v,                        # Table 3.8: 0-5 V
            sensor_tolerance_v=config.sensor_tolerance_v))
        self.dither_amplitude_v = (config.dither_amplitude_fraction
                                   * self.calibration.output_limit_v)
        self.encoders = EncoderDecoder(config.encoder_channels, s.encoder_counts_per_rev,
                                       d.encoder_bits)
        self.control_period_s = robot.control_period_s
        self.measured: MeasuredState | None = None
        self.joint_angles_rad = np.zeros(len(config.encoder_channels))
        self.last_drive = np.zeros(len(self.names))
        # Load the compiled DAC kernel now: its first call in a process costs about 1 s
        # (numba's cache and CPU target), which would otherwise stall the first 1 kHz period.
        self.calibration.drive_to_outputs_v(np.zeros(len(self.names)), 0.0)

    def on_sample(self, period_index: int, analog_in_v, encoder_counts) -> MeasuredState:
        """Convert one DAQ sample to SI and check the sensors (may latch a fault)."""
        self.measured, pot_v, p_v = self.calibration.to_si_and_volts(analog_in_v)
        self.safety.check_sensors(period_index, pot_v, p_v)
        if len(self.config.encoder_channels):
            self.joint_angles_rad = self.encoders.update(encoder_counts)
        return self.measured

    def on_command(self, period_index: int, drive) -> str | None:
        """Record a valve command; returns why it was refused, or None."""
        return self.safety.record_command(period_index, drive)

    def answer(self, period_index: int) -> np.ndarray:
        """DAC voltages for period k, shape (analog_out_channels,) [V].

        Null (exactly 0 V, no dither) while faulted or before the first
        command; otherwise the safe drive plus dither, clamped to ±10 V.
        """
        y = (self.measured.piston_position_m if self.measured is not None
             else np.zeros(len(self.names)))
        drive = self.safety.drive_for_period(period_index, y)
        self.last_drive = drive
        if self.safety.fault is not None or self.safety.command_age(period_index) is None:
            return self.calibration.null_outputs_v()
        dither = dither_volts(period_index, self.control_period_s, self.dither_amplitude_v,
                              self.config.dither_frequency_hz)
        return self.calibration.drive_to_outputs_v(drive, dither)

    def null_outputs_v(self) -> np.ndarray:
        return self.calibration.null_outputs_v()
