"""In-process closed loop: the same core objects the ROS graph uses, stepped without ROS.

Per control period k (t_k = k·dt) the order is exactly that of the graph:
plant ground truth -> sensor emulation (volts) -> calibration (SI) ->
controller -> calibration (DAC volts) -> plant integrates period k.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .daq import Calibration, SensorEmulator
from .params import RobotParams
from .plant import make_plant


@dataclass
class Trace:
    """Per-period log; every array has shape (n_periods, n_actuators) except ``time_s``."""

    time_s: np.ndarray
    demand_m: np.ndarray
    measured_position_m: np.ndarray
    measured_pressure_pa: np.ndarray
    drive: np.ndarray
    piston_position_m: np.ndarray
    piston_pressure_pa: np.ndarray
    valve_outlet_pressure_pa: np.ndarray
    extra: dict = field(default_factory=dict)


def run_closed_loop(robot: RobotParams, controller, duration_s: float) -> Trace:
    """Run ``controller`` on the plant for ``duration_s`` [s] and log every period."""
    plant = make_plant(robot)
    sensors = SensorEmulator(robot)
    cal = Calibration(robot)
    n = int(round(duration_s / robot.control_period_s))
    m = len(robot.actuators)
    log = {k: np.zeros((n, m)) for k in ('demand', 'ypos', 'pres', 'drive', 'y', 'pc', 'pa')}
    t = np.zeros(n)
    for k in range(n):
        truth = plant.snapshot()
        analog = sensors.analog_inputs_v(truth.piston_position_m, truth.piston_pressure_pa)
        measured = cal.to_si(analog)
        drive = controller.update(measured, plant.time_s)
        volts = cal.outputs_to_valve_volts(cal.drive_to_outputs_v(drive))
        t[k] = plant.time_s
        log['demand'][k] = controller.last_demand_m
        log['ypos'][k] = measured.piston_position_m
        log['pres'][k] = measured.piston_pressure_pa
        log['drive'][k] = drive
        log['y'][k] = truth.piston_position_m
        log['pc'][k] = truth.piston_pressure_pa
        log['pa'][k] = truth.valve_outlet_pressure_pa
        plant.step_period(volts)
    return Trace(t, log['demand'], log['ypos'], log['pres'], log['drive'], log['y'], log['pc'],
                 log['pa'])
