"""Plant simulator node: stands in for the DAQ and the sensors at the signal level.

Per control period k it publishes ``/clock`` = k·dt, the raw DAQ sample
(volts, counts) and the ground truth, then waits for the DAQ command of
period k before integrating the plant over [k·dt, (k+1)·dt) (lock-step).  A
command that does not arrive within ``command_timeout_s`` of wall time is
counted as a miss and the last command is held.
"""
from __future__ import annotations

import sys
import time

import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from bbh_core.daq import Calibration, SensorEmulator
from bbh_core.params import ParamSpec, ParamsError, validate
from bbh_core.plant import BenchLegPlant, PlantDivergedError
from bbh_msgs.msg import DaqCommand, DaqSample, PlantState
from bbh_tools import node_support as ns

NODE_SPECS = [
    ParamSpec('lock_step', 'bool', 'integrate period k only after its command arrived',
              default=True),
    ParamSpec('duration_s', 'float', 'sim time to run before exiting [s]', minimum=0.0,
              exclusive_minimum=True),
    ParamSpec('command_timeout_s', 'float', 'wall-clock wait for a command before a miss [s]',
              default=0.5, minimum=0.0, exclusive_minimum=True),
    ParamSpec('startup_timeout_s', 'float', 'wall-clock wait for the graph to connect [s]',
              default=60.0, minimum=0.0, exclusive_minimum=True),
    ParamSpec('wait_for_subscribers', 'str[]',
              'start only once each "topic=count" has that many subscribers',
              default=[f'{ns.TOPIC_DAQ_SAMPLE}=1']),
    ParamSpec('startup_settle_s', 'float', 'wall-clock pause after the graph connected [s]',
              default=0.5, minimum=0.0),
    ParamSpec('publish_ground_truth', 'bool', 'publish bbh_msgs/PlantState every period',
              default=True),
]


class GraphNotReadyError(RuntimeError):
    """The nodes the simulator waits for did not appear within startup_timeout_s."""


class SimNode(Node):
    """Lock-step simulator of one robot on one rig, chosen by the params file."""

    def __init__(self):
        super().__init__('bbh_sim')
        self.robot, robot_keys = ns.declare_robot(self)
        values = validate(ns.declare_schema(self, NODE_SPECS), NODE_SPECS)
        ns.reject_unknown_overrides(self, robot_keys | {s.name for s in NODE_SPECS})
        self.lock_step = values['lock_step']
        self.duration_s = values['duration_s']
        self.command_timeout_s = values['command_timeout_s']
        self.startup_timeout_s = values['startup_timeout_s']
        self.publish_truth = values['publish_ground_truth']
        self.startup_settle_s = values['startup_settle_s']
        self.wait_for = []
        for entry in values['wait_for_subscribers']:
            topic, _, count = entry.partition('=')
            if not topic.startswith('/') or not count.isdigit():
                raise ParamsError('wait_for_subscribers', f'{entry!r} is not "/topic=count"')
            self.wait_for.append((topic, int(count)))

        self.plant = BenchLegPlant(self.robot)
        self.sensors = SensorEmulator(self.robot)
        self.calibration = Calibration(self.robot)
        self.dt_ns = int(round(self.robot.control_period_s * 1e9))
        self.n_periods = int(round(self.duration_s / self.robot.control_period_s))
        self.held_valve_volts = np.zeros(len(self.robot.actuators))
        self.pending: dict[int, DaqCommand] = {}
        self.missed_commands = 0
        self.started = False

        qos = ns.lockstep_qos()
        self.clock_pub = self.create_publisher(Clock, '/clock', qos)
        self.sample_pub = self.create_publisher(DaqSample, ns.TOPIC_DAQ_SAMPLE, qos)
        self.truth_pub = self.create_publisher(PlantState, ns.TOPIC_PLANT_STATE, qos)
        self.command_sub = self.create_subscription(DaqCommand, ns.TOPIC_DAQ_COMMAND,
                                                    self._on_command, qos)
        self.executor_ = SingleThreadedExecutor()
        self.executor_.add_node(self)
        self.get_logger().info(
            f'{self.robot.name} on rig {self.robot.rig.kind}: {self.n_periods} periods of '
            f'{self.robot.control_period_s * 1e3:g} ms, lock_step={self.lock_step}')

    # ------------------------------------------------------------------ callbacks
    def _on_command(self, msg: DaqCommand) -> None:
        self.pending[msg.period_index] = msg

    # ------------------------------------------------------------------ main loop
    def _graph_ready(self) -> bool:
        if self.count_publishers(ns.TOPIC_DAQ_COMMAND) < 1:
            return False
        return all(self.count_subscribers(t) >= c for t, c in self.wait_for)

    def wait_for_graph(self) -> None:
        """Block until the hardware node and every awaited subscriber are connected."""
        deadline = time.monotonic() + self.startup_timeout_s
        while not self._graph_ready():
            if time.monotonic() > deadline:
                missing = [f'{t} ({self.count_subscribers(t)}/{c} subscribers)'
                           for t, c in self.wait_for if self.count_subscribers(t) < c]
                raise GraphNotReadyError(
                    f'graph not ready after {self.startup_timeout_s} s: command publishers '
                    f'{self.count_publishers(ns.TOPIC_DAQ_COMMAND)}/1, waiting for '
                    f'{", ".join(missing) or "nothing else"}')
            self.executor_.spin_once(timeout_sec=0.05)
        # Graph discovery runs slightly ahead of DDS endpoint matching: let it settle.
        settle_end = time.monotonic() + self.startup_settle_s
        while time.monotonic() < settle_end:
            self.executor_.spin_once(timeout_sec=0.05)

    def _publish_period(self, k: int) -> None:
        stamp = ns.stamp_from_ns(k * self.dt_ns)
        self.clock_pub.publish(Clock(clock=stamp))
        truth = self.plant.snapshot()
        sample = DaqSample()
        sample.header.stamp = stamp
        sample.period_index = k
        sample.analog_in_v = self.sensors.analog_inputs_v(truth.piston_position_m,
                                                          truth.piston_pressure_pa).tolist()
        sample.encoder_counts = self.sensors.encoder_counts().tolist()
        self.sample_pub.publish(sample)
        if self.publish_truth:
            gt = PlantState()
            gt.header.stamp = stamp
            gt.period_index = k
            gt.actuator_names = list(self.robot.actuator_names)
            gt.piston_position_m = truth.piston_position_m.tolist()
            gt.piston_velocity_m_s = truth.piston_velocity_m_s.tolist()
            gt.piston_pressure_pa = truth.piston_pressure_pa.tolist()
            gt.valve_outlet_pressure_pa = truth.valve_outlet_pressure_pa.tolist()
            gt.spool_position = truth.spool_position.tolist()
            gt.valve_flow_m3_s = truth.valve_flow_m3_s.tolist()
            gt.friction_force_n = truth.friction_force_n.tolist()
            gt.hydraulic_force_n = truth.hydraulic_force_n.tolist()
            gt.valve_drive_a = truth.valve_drive_a.tolist()
            self.truth_pub.publish(gt)

    def _await_command(self, k: int, timeout_s: float) -> DaqCommand | None:
        deadline = time.monotonic() + timeout_s
        while k not in self.pending:
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                return None
            self.executor_.spin_once(timeout_sec=min(remaining, 0.05))
        cmd = self.pending.pop(k)
        for stale in [i for i in self.pending if i < k]:
            del self.pending[stale]
        return cmd

    def run(self) -> int:
        """Run the scenario; returns the process exit code."""
        self.wait_for_graph()
        # Handshake: repeat period 0 until the chain answers once (DDS matching settles).
        while True:
            self._publish_period(0)
            first = self._await_command(0, 0.25)
            if first is not None:
                break
            if not rclpy.ok():
                return 1
        self.get_logger().info('graph connected, running')
        wall_start = time.monotonic()
        cmd = first
        for k in range(self.n_periods):
            if k > 0:
                self._publish_period(k)
                if self.lock_step:
                    cmd = self._await_command(k, self.command_timeout_s)
                else:
                    cmd = self._latest_command()
                    self._pace(wall_start, k)
                if cmd is None and self.lock_step:
                    self.missed_commands += 1
                    self.get_logger().warning(
                        f'period {k}: no command within {self.command_timeout_s} s, holding '
                        f'the last one ({self.missed_commands} missed)')
            if cmd is not None:
                self.held_valve_volts = self.calibration.outputs_to_valve_volts(
                    np.asarray(cmd.analog_out_v))
            try:
                self.plant.step_period(self.held_valve_volts)
            except PlantDivergedError as exc:
                self.get_logger().error(f'simulation stopped: {exc}')
                return 3
        wall = time.monotonic() - wall_start
        sim = self.n_periods * self.robot.control_period_s
        self.get_logger().info(
            f'done: {self.n_periods} periods, {sim:.3f} s sim in {wall:.3f} s wall '
            f'(real-time factor {sim / wall:.2f}), missed commands {self.missed_commands}')
        return 0

    def _latest_command(self) -> DaqCommand | None:
        self.executor_.spin_once(timeout_sec=0.0)
        if not self.pending:
            return None
        k = max(self.pending)
        cmd = self.pending[k]
        self.pending.clear()
        return cmd

    def _pace(self, wall_start: float, k: int) -> None:
        target = wall_start + k * self.robot.control_period_s
        while time.monotonic() < target:
            self.executor_.spin_once(timeout_sec=max(0.0, target - time.monotonic()))


def main(args=None) -> None:
    try:
        ns.require_localhost_discovery()
    except ns.LoopbackRequiredError as exc:
        ns.fatal(str(exc))
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = SimNode()
        code = node.run()
    except (ParamsError, GraphNotReadyError) as exc:
        print(f'[bbh] error: {exc}', file=sys.stderr, flush=True)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    sys.exit(code)


if __name__ == '__main__':
    main()
