"""Hardware I/O node: DAQ volts/counts -> SI state, valve commands -> analog outputs.

Backend ``sim`` talks to the simulator's DAQ-level topics, so the same
calibration, clamping and command rejection run on the simulator as on the
robot.  Each DAQ sample is answered with exactly one DAQ command for the same
period: the latest valid valve command, or null outputs when a command was
rejected.
"""
from __future__ import annotations

import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from sensor_msgs.msg import FluidPressure

from bbh_core.daq import Calibration, CommandRejected
from bbh_core.params import ParamSpec, ParamsError, validate
from bbh_msgs.msg import DaqCommand, DaqSample, HwState, ValveCommand
from bbh_tools import node_support as ns

NODE_SPECS = [
    ParamSpec('backend', 'str', 'DAQ backend: sim = bbh_sim DAQ-level topics', default='sim',
              choices=('sim',)),
]


class HwNode(Node):
    """Calibration and command path between the DAQ and the controller."""

    def __init__(self):
        super().__init__('bbh_hw')
        self.robot, robot_keys = ns.declare_robot(self)
        self.values = validate(ns.declare_schema(self, NODE_SPECS), NODE_SPECS)
        ns.reject_unknown_overrides(self, robot_keys | {s.name for s in NODE_SPECS})
        self.calibration = Calibration(self.robot)
        self.names = list(self.robot.actuator_names)
        self.outputs_v = self.calibration.null_outputs_v()
        self.rejected_commands = 0
        self.period_index = 0
        self.sample_stamp = None
        qos = ns.lockstep_qos()
        self.state_pub = self.create_publisher(HwState, ns.TOPIC_HW_STATE, qos)
        self.command_pub = self.create_publisher(DaqCommand, ns.TOPIC_DAQ_COMMAND, qos)
        self.sample_sub = self.create_subscription(DaqSample, ns.TOPIC_DAQ_SAMPLE,
                                                   self._on_sample, qos)
        self.valve_sub = self.create_subscription(ValveCommand, ns.TOPIC_VALVE_COMMAND,
                                                  self._on_valve_command, qos)
        self.get_logger().info(f'backend {self.values["backend"]}, actuators {self.names}')

    def _on_sample(self, msg: DaqSample) -> None:
        measured = self.calibration.to_si(msg.analog_in_v)
        self.period_index = msg.period_index
        self.sample_stamp = msg.header.stamp
        out = HwState()
        out.header.stamp = msg.header.stamp
        out.period_index = msg.period_index
        out.joints.header.stamp = msg.header.stamp
        out.joints.name = self.names
        out.joints.position = measured.piston_position_m.tolist()
        for name, p in zip(self.names, measured.piston_pressure_pa.tolist()):
            fp = FluidPressure(fluid_pressure=p)
            fp.header.stamp = msg.header.stamp
            fp.header.frame_id = name
            out.pressures.append(fp)
        self.state_pub.publish(out)

    def _on_valve_command(self, msg: ValveCommand) -> None:
        try:
            if list(msg.names) != self.names:
                raise CommandRejected(f'valve command names {list(msg.names)} do not match '
                                      f'the actuators {self.names}; valves set to null')
            self.outputs_v = self.calibration.drive_to_outputs_v(msg.drive)
        except CommandRejected as exc:
            self.rejected_commands += 1
            self.outputs_v = self.calibration.null_outputs_v()
            self.get_logger().error(f'period {msg.period_index}: {exc} '
                                    f'({self.rejected_commands} rejected)')
        cmd = DaqCommand()
        cmd.header.stamp = msg.header.stamp
        cmd.period_index = msg.period_index
        cmd.analog_out_v = self.outputs_v.tolist()
        self.command_pub.publish(cmd)


def main(args=None) -> None:
    try:
        ns.require_localhost_discovery()
    except ns.LoopbackRequiredError as exc:
        ns.fatal(str(exc))
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = HwNode()
        ns.spin_node(node)
    except ParamsError as exc:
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
