"""In-process experiments on the full-robot plant (no ROS): position hold and sinusoid excitation.

The loop per control period k is the one of :mod:`bbh_core.closed_loop`:
ground truth -> PI position controller per actuator (eq 3-11) -> motor
controller volts (+ optional dither, §4.3.1) -> plant integrates period k.
Sensor quantisation is left out here: these runs examine the plant.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .control.demand import Demand
from .control.pi import PiPositionController
from .params import RobotParams
from .plant import make_plant


@dataclass
class RobotTrace:
    """Per-period log: ``time_s`` (n,), others (n, n_actuators) / (n, n_legs) / (n, n_feet)."""

    time_s: np.ndarray
    demand_m: np.ndarray
    piston_position_m: np.ndarray
    piston_pressure_pa: np.ndarray
    drive_v: np.ndarray
    body_height_m: np.ndarray
    spring_extension_m: np.ndarray
    normal_force_n: np.ndarray
    energy_total_j: np.ndarray


def constant(value_m: float) -> Demand:
    return Demand('constant', value_m, 0.0, 1.0, 1.0, 1.0, 0.0)


def sine(offset_m: float, amplitude_m: float, frequency_hz: float, start_s: float) -> Demand:
    return Demand('sine', offset_m, amplitude_m, frequency_hz, frequency_hz, 1.0, start_s)


def square(offset_m: float, amplitude_m: float, frequency_hz: float, start_s: float) -> Demand:
    return Demand('square', offset_m, amplitude_m, frequency_hz, frequency_hz, 1.0, start_s)


def run_position_control(robot: RobotParams, demands, duration_s: float, kp_per_m: float,
                         ki_per_s_m: float, dither_fraction: float = 0.0,
                         dither_hz: float = 120.0, plant=None,
                         dither_phase_rad: float = 0.0) -> RobotTrace:
    """PI position loop on every actuator tracking ``demands`` (one per actuator) [m].

    ``dither_fraction`` adds a sinusoid of that fraction of the full valve
    drive (10 V) at ``dither_hz`` to the motor-controller input (§4.3.1:
    10% at 120 Hz), starting at phase ``dither_phase_rad`` [rad] at the start
    of the run.  ``plant`` may be passed to continue a run.
    """
    plant = plant if plant is not None else make_plant(robot)
    dt = robot.control_period_s
    valve = robot.actuators[0].valve
    volts_per_drive = valve.rated_current_a / valve.motor_controller_gain_a_per_v
    ctrl = PiPositionController(len(robot.actuators), kp_per_m, ki_per_s_m, 1.0, 0.02, demands, dt)
    n = int(round(duration_s / dt))
    na = len(robot.actuators)
    nl = len(robot.mechanism.feet)
    log = {k: np.zeros((n, na)) for k in ('d', 'y', 'p', 'u')}
    body = np.zeros(n)
    spring = np.zeros((n, nl))
    fn = np.zeros((n, nl))
    energy = np.zeros(n)
    t = np.zeros(n)
    t0 = plant.time_s
    for k in range(n):
        snap = plant.snapshot()
        drive = ctrl.update(snap, plant.time_s - t0)
        volts = drive * volts_per_drive
        if dither_fraction:
            volts = volts + dither_fraction * volts_per_drive * math.sin(
                2.0 * math.pi * dither_hz * (plant.time_s - t0) + dither_phase_rad)
        t[k] = plant.time_s
        log['d'][k] = ctrl.last_demand_m
        log['y'][k] = snap.piston_position_m
        log['p'][k] = snap.piston_pressure_pa
        log['u'][k] = volts
        body[k] = snap.body_pose[1]
        if snap.spring_extension_m is not None:
            spring[k] = snap.spring_extension_m
        fn[k] = snap.contact_force_n[:, 1]
        energy[k] = snap.energy_j['total']
        plant.step_period(volts)
    return RobotTrace(t, log['d'], log['y'], log['p'], log['u'], body, spring, fn, energy)


def leg_sine_demands(robot: RobotParams, amplitude_m: float, frequency_hz: float,
                     start_s: float, offset_m: float = 0.0) -> list:
    """Sinusoid on every actuator whose name contains 'leg', constant 0 elsewhere (§4.3.2)."""
    return [sine(offset_m, amplitude_m, frequency_hz, start_s) if 'leg' in name else constant(0.0)
            for name in robot.actuator_names]


def dominant_frequency_hz(signal: np.ndarray, dt_s: float) -> float:
    """Peak of the windowed amplitude spectrum of ``signal`` (mean removed), interpolated [Hz]."""
    x = np.asarray(signal, float) - np.mean(signal)
    n = len(x)
    spec = np.abs(np.fft.rfft(x * np.hanning(n), 16 * n))
    freqs = np.fft.rfftfreq(16 * n, dt_s)
    k = int(np.argmax(spec[1:]) + 1)
    return float(freqs[k])


def settle_standing(robot: RobotParams, duration_s: float = 3.0, kp_per_m: float = 320.0,
                    ki_per_s_m: float = 120.0, spring_damping_n_s_per_m: float = 300.0,
                    ground_damping_n_s_per_m: float = 100.0):
    """A plant standing at rest: drop from the configured start, PI hold at mid-stroke.

    The leg springs and the ground get extra damping while settling (the
    thesis spring is almost undamped, Table 5.2: C = 8 N s/m, so a drop
    rings for many seconds); the configured values are restored before the
    plant is returned.  The posture and the PI hold do not depend on them.
    """
    from .robots import G_BY, G_BZ, SP_C
    plant = make_plant(robot)
    saved = plant.springs[:, SP_C].copy(), plant.ground[G_BY], plant.ground[G_BZ]
    plant.springs[:, SP_C] = spring_damping_n_s_per_m
    plant.ground[G_BY] = plant.ground[G_BZ] = ground_damping_n_s_per_m
    run_position_control(robot, [constant(0.0)] * len(robot.actuators), duration_s, kp_per_m,
                         ki_per_s_m, plant=plant)
    plant.springs[:, SP_C] = saved[0]
    plant.ground[G_BY], plant.ground[G_BZ] = saved[1], saved[2]
    return plant


def crossing_frequency_hz(signal: np.ndarray, dt_s: float) -> float:
    """Mean frequency from the upward crossings of the signal's mean (interpolated) [Hz]."""
    x = np.asarray(signal, float) - np.mean(signal)
    idx = np.nonzero((x[:-1] < 0.0) & (x[1:] >= 0.0))[0]
    if len(idx) < 2:
        return 0.0
    t = (idx + (-x[idx]) / (x[idx + 1] - x[idx])) * dt_s
    return float((len(t) - 1) / (t[-1] - t[0]))
