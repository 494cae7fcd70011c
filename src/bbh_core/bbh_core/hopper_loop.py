"""In-process estimator chain of the BBH2 demo: the graph's five nodes' per-period work, no ROS.

Per control period k (t_k = k·dt) the order is that of the ``estimator_chain``
graph ``./bbh demo`` runs (sim -> hw -> estimator -> controller -> hw -> sim):

1. plant ground truth (the fields of :meth:`RobotPlant.snapshot` the loop reads,
   :meth:`RobotPlant.sensed_truth`);
2. sensor emulation: ADC volts and heel-encoder counts (:class:`~bbh_core.daq.SensorEmulator`);
3. ``bbh_hw`` input: calibration to SI, sensor checks, encoder decoding
   (:meth:`~bbh_core.hwio.HwIo.on_sample`);
4. ``bbh_estimator``: :meth:`~bbh_core.estimation.HopperEstimator.update`
   (body pitch 0 unless ``use_imu``: then the simulator's IMU stream
   (:class:`~bbh_core.imu.ImuStreamEmulator`) is decoded as ``bbh_hw`` decodes
   it (:class:`~bbh_core.imu.ImuStreamDecoder`) and filtered as the estimator
   node filters it (:class:`~bbh_core.estimation.PitchFilter`));
5. ``bbh_controller``: :class:`~bbh_core.control.registry.ControllerSwitcher` on
   the estimate (``input: hopper_state``);
6. ``bbh_hw`` output: watchdog, soft limits, DAC volts (:meth:`~bbh_core.hwio.HwIo.answer`);
7. the plant integrates period k with the valve volts held.

The objects are the ones the nodes build, from the same flat parameters, so
the loop is the demo without the message passing.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from .control.base import control_input_from_estimate
from .control.registry import ControllerSwitcher
from .daq import SensorEmulator
from .estimation import HopperEstimator, PitchFilter, estimator_specs
from .experiments import SettleDamping
from .hwio import HwIo, HwIoConfig
from .imu import ImuStreamDecoder, ImuStreamEmulator
from .params import RobotParams, validate
from .plant import make_plant

#: Stages of one period, in order, as :meth:`HopperLoop.step` times them.
STAGES = ('ground_truth_snapshot', 'sensor_emulation', 'hw_calibration_in', 'estimator',
          'controller', 'hw_safety_dac_out', 'plant_integration', 'logging')


def hw_config(hw_values: Mapping[str, Any]) -> HwIoConfig:
    """:class:`HwIoConfig` from the ``bbh_hw`` node's flat values (node defaults elsewhere)."""
    d = HwIoConfig()
    return HwIoConfig(
        watchdog_periods=int(hw_values.get('watchdog_periods', d.watchdog_periods)),
        soft_limit_margin_m=float(hw_values.get('soft_limit_margin_m', d.soft_limit_margin_m)),
        sensor_tolerance_v=float(hw_values.get('sensor_tolerance_v', d.sensor_tolerance_v)),
        dither_amplitude_fraction=float(hw_values.get('dither_amplitude_fraction',
                                                      d.dither_amplitude_fraction)),
        dither_frequency_hz=float(hw_values.get('dither_frequency_hz', d.dither_frequency_hz)),
        encoder_channels=tuple(hw_values.get('encoder_channels', ())))


@dataclass
class HopperTrace:
    """Per-period log, n periods: ``time_s`` (n,); ``drive`` / ``piston_position_m``
    (n, n_actuators); ``spring_extension_m`` (truth) / ``estimated_spring_m`` /
    ``in_contact`` (truth) / ``stance`` (estimate) (n, n_legs); ``body_pose`` (n, 3)
    [x_m, y_m, pitch_rad]; ``hop_count`` (n,) lift-offs the estimator counted."""

    time_s: np.ndarray
    drive: np.ndarray
    piston_position_m: np.ndarray
    spring_extension_m: np.ndarray
    estimated_spring_m: np.ndarray
    in_contact: np.ndarray
    stance: np.ndarray
    body_pose: np.ndarray
    hop_count: np.ndarray


class HopperLoop:
    """The estimator chain of one robot, stepped one period at a time (see module docstring).

    ``controller_values`` / ``estimator_values`` / ``hw_values``: the flat
    parameters the controller, estimator and hw nodes receive;
    ``initial`` + ``schedule`` as :func:`bbh_core.experiments.run_switched`.
    """

    def __init__(self, robot: RobotParams, controller_values: Mapping[str, Any],
                 estimator_values: Mapping[str, Any], hw_values: Mapping[str, Any],
                 initial: str, schedule: Sequence[tuple[float, str]] = (),
                 settle_s: float = 0.0, use_imu: bool = False):
        self.robot = robot
        self.dt_s = robot.control_period_s
        self.plant = make_plant(robot)
        self.settle = SettleDamping(self.plant, settle_s, self.dt_s)
        self.sensors = SensorEmulator(robot)
        self.hw = HwIo(robot, hw_config(hw_values))
        self.estimator = HopperEstimator(robot, estimator_values)
        names = [initial] + [n for _, n in schedule]
        self.switcher = ControllerSwitcher(names, initial, controller_values, robot)
        self.use_imu = use_imu
        if use_imu:
            self.imu = ImuStreamEmulator(robot.sensors.imu_rate_hz, self.dt_s)
            self.imu_decoder = ImuStreamDecoder()
            est_v = validate({k: x for k, x in estimator_values.items()
                              if k.startswith('estimator.')}, estimator_specs())
            self.attitude = PitchFilter(est_v['estimator.attitude_time_constant_s'])
        # only the fields the loop reads (bbh_core.robots.RobotPlant.sensed_truth)
        self._truth = getattr(self.plant, 'sensed_truth', self.plant.snapshot)
        self.pending = sorted(schedule)
        self.k = 0
        self.last_estimate = None
        self.log: HopperTrace | None = None

    def start_log(self, n_periods: int) -> None:
        """Preallocate the log for the next ``n_periods`` periods."""
        na = len(self.robot.actuators)
        nl = self.estimator.n_legs
        z = np.zeros
        self.log = HopperTrace(z(n_periods), z((n_periods, na)), z((n_periods, na)),
                                z((n_periods, nl)), z((n_periods, nl)),
                                z((n_periods, nl), dtype=bool), z((n_periods, nl), dtype=bool),
                                z((n_periods, 3)), z(n_periods, dtype=np.int64))
        self._row = 0

    def step(self, stage_ns: np.ndarray | None = None, clock=None) -> None:
        """Run period k and advance to k + 1.

        ``stage_ns`` (len(:data:`STAGES`),) accumulates the wall time of each
        stage [ns] read from ``clock`` (e.g. ``time.perf_counter_ns``).

        :raises bbh_core.plant.PlantDivergedError: when the robot fell or the
            integration diverged (the plant is left at the start of the period).
        """
        k = self.k
        t_s = k * self.dt_s
        timed = stage_ns is not None
        if timed:
            c0 = clock()
        while self.pending and t_s >= self.pending[0][0] - 1e-12:
            self.switcher.request_switch(self.pending.pop(0)[1])
        truth = self._truth()
        if timed:
            c1 = clock()
        analog = self.sensors.analog_inputs_v(truth.piston_position_m, truth.piston_pressure_pa)
        counts = self.sensors.encoder_counts(truth)
        if timed:
            c2 = clock()
        measured = self.hw.on_sample(k, analog, counts)
        if timed:
            c3 = clock()
        pitch = 0.0
        if self.use_imu:
            reading = self.imu_decoder.feed(self.imu.serial_bytes(k, truth.body_pose,
                                                                   truth.body_velocity))
            if reading is not None:
                self.attitude.add_reading(t_s, reading.orientation_xyzw,
                                          reading.angular_velocity_rad_s)
            pitch = self.attitude.pitch_at(t_s)
        est = self.estimator.update(t_s, measured.piston_position_m,
                                    measured.piston_pressure_pa,
                                    self.hw.joint_angles_rad if self.estimator.needs_heel_angles
                                    else None, pitch)
        if timed:
            c4 = clock()
        drive = self.switcher.update(control_input_from_estimate(est), t_s)
        if timed:
            c5 = clock()
        self.hw.on_command(k, drive)
        volts = self.hw.calibration.outputs_to_valve_volts(self.hw.answer(k))
        if timed:
            c6 = clock()
        self.settle.before_period(k)
        self.plant.step_period(volts)
        if timed:
            c7 = clock()
        log = self.log
        if log is not None and self._row < len(log.time_s):
            r = self._row
            log.time_s[r] = t_s
            log.drive[r] = drive
            log.piston_position_m[r] = truth.piston_position_m
            if truth.spring_extension_m is not None:
                log.spring_extension_m[r] = truth.spring_extension_m
            log.estimated_spring_m[r] = est.spring_displacement_m
            log.in_contact[r] = truth.in_contact
            log.stance[r] = est.stance
            log.body_pose[r] = truth.body_pose
            log.hop_count[r] = est.hop_count
            self._row = r + 1
        self.last_estimate = est
        self.k = k + 1
        if timed:
            c8 = clock()
            stage_ns[0] += c1 - c0
            stage_ns[1] += c2 - c1
            stage_ns[2] += c3 - c2
            stage_ns[3] += c4 - c3
            stage_ns[4] += c5 - c4
            stage_ns[5] += c6 - c5
            stage_ns[6] += c7 - c6
            stage_ns[7] += c8 - c7

    def run(self, duration_s: float) -> HopperTrace:
        """Step ``duration_s`` [s] of periods with logging; returns the log of them."""
        n = int(round(duration_s / self.dt_s))
        self.start_log(n)
        for _ in range(n):
            self.step()
        return self.log
