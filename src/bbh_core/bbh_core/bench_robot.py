"""Real-time factor of the in-process full-robot plant (benchmark, not a test).

Usage: ``python -m bbh_core.bench_robot [params.yaml] [rig] [seconds]``.
Reports the real-time factor (wall clock and process CPU time: the machine is
shared, so wall time includes waiting for a core) of (a) the plant alone under a 3 Hz open-loop
valve drive on the legs and (b) the in-process loop with ground-truth
snapshot and PI position control of every actuator (2 mm, 3 Hz sinusoid on
the legs, §4.3.2) - the hopping run of the tests.
"""
from __future__ import annotations

import math
import pathlib
import sys
import time

import numpy as np

from .params import RobotParams, is_robot_key, load_params_file
from .plant import PlantDivergedError, make_plant
from . import robot_runs as rr


def _best_of(repeats, run, dt_s):
    """Best (wall, CPU) real-time factors of ``repeats`` calls of ``run() -> periods done``."""
    wall, cpu = 0.0, 0.0
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        periods = run()
        simulated = periods * dt_s
        wall = max(wall, simulated / (time.perf_counter() - t0))
        cpu = max(cpu, simulated / max(time.process_time() - c0, 1e-9))
    return wall, cpu


def main(argv=None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    path = argv[0] if argv else str(pathlib.Path(__file__).resolve().parents[3] / 'config' /
                                   'bbh2.yaml')
    values = {k: v for k, v in load_params_file(path)['/**'].items() if is_robot_key(k)}
    if len(argv) > 1:
        values['robot.rig'] = argv[1]
        if argv[1] == 'planar':
            values['ground.friction_coefficient'] = 0.8
    seconds = float(argv[2]) if len(argv) > 2 else 1.0
    robot = RobotParams.from_values(values)
    plant = make_plant(robot)
    plant.step_period(np.zeros(len(robot.actuators)))        # compile / load the cache
    n = int(seconds / robot.control_period_s)
    drives = [np.array([2.0 * math.sin(2 * math.pi * 3.0 * k * 1e-3) if 'leg' in a else 0.0
                        for a in robot.actuator_names]) for k in range(n)]

    def open_loop():
        # without a balance controller the planar robot topples within about a second;
        # the periods integrated before the fall still count
        plant.reset()
        done = 0
        try:
            for u in drives:
                plant.step_period(u)
                done += 1
        except PlantDivergedError:
            pass
        return done

    def closed_loop():
        p = make_plant(robot)
        try:
            rr.run_position_control(robot, rr.leg_sine_demands(robot, 0.002, 3.0, 0.0), seconds,
                                    320.0, 120.0, plant=p)
        except PlantDivergedError:
            pass
        return p.period_index
    plant_only = _best_of(5, open_loop, robot.control_period_s)
    closed_loop()
    loop = _best_of(5, closed_loop, robot.control_period_s)
    print(f'{robot.name} rig={robot.rig.kind} dof={plant.n} substeps={robot.integration_substeps}: '
          f'real-time factor wall/CPU: plant alone {plant_only[0]:.1f}/{plant_only[1]:.1f}, '
          f'in-process PI loop with snapshots {loop[0]:.1f}/{loop[1]:.1f}')


if __name__ == '__main__':
    main()
