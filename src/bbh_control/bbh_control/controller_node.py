"""Controller node: runs a bbh_core controller on hardware state, one command per period."""
from __future__ import annotations

import sys

import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from sensor_msgs.msg import JointState

from bbh_core.control.pi import PiPositionController, pi_specs
from bbh_core.daq import MeasuredState
from bbh_core.params import ParamSpec, ParamsError, validate
from bbh_msgs.msg import HwState, ValveCommand
from bbh_tools import node_support as ns

CONTROLLERS = {'pi_position': (PiPositionController, pi_specs)}

NODE_SPECS = [
    ParamSpec('controller', 'str', 'controller to run', default='pi_position'),
]


class ControllerNode(Node):
    """Turns each HwState into one ValveCommand for the same period."""

    def __init__(self):
        super().__init__('bbh_controller')
        self.robot, robot_keys = ns.declare_robot(self)
        values = validate(ns.declare_schema(self, NODE_SPECS), NODE_SPECS)
        name = values['controller']
        if name not in CONTROLLERS:
            raise ParamsError('controller', f'unknown controller {name!r}; available: '
                                            f'{", ".join(sorted(CONTROLLERS))}')
        cls, specs_fn = CONTROLLERS[name]
        specs = specs_fn()
        ctrl_values = validate(ns.declare_schema(self, specs), specs)
        ns.reject_unknown_overrides(self, robot_keys | {s.name for s in NODE_SPECS + specs})
        self.controller = cls.from_values(ctrl_values, len(self.robot.actuators),
                                          self.robot.control_period_s)
        self.names = list(self.robot.actuator_names)
        qos = ns.lockstep_qos()
        self.command_pub = self.create_publisher(ValveCommand, ns.TOPIC_VALVE_COMMAND, qos)
        self.reference_pub = self.create_publisher(JointState, ns.TOPIC_REFERENCE, qos)
        self.state_sub = self.create_subscription(HwState, ns.TOPIC_HW_STATE, self._on_state,
                                                  qos)
        self.get_logger().info(f'controller {name} on {self.names}')

    def _on_state(self, msg: HwState) -> None:
        measured = MeasuredState(np.asarray(msg.joints.position, dtype=float),
                                 np.array([p.fluid_pressure for p in msg.pressures]))
        t_s = msg.period_index * self.robot.control_period_s
        drive = self.controller.update(measured, t_s)
        cmd = ValveCommand()
        cmd.header.stamp = msg.header.stamp
        cmd.period_index = msg.period_index
        cmd.names = self.names
        cmd.drive = drive.tolist()
        self.command_pub.publish(cmd)
        ref = JointState()
        ref.header.stamp = msg.header.stamp
        ref.name = self.names
        ref.position = np.asarray(self.controller.last_demand_m, dtype=float).tolist()
        self.reference_pub.publish(ref)


def main(args=None) -> None:
    try:
        ns.require_localhost_discovery()
    except ns.LoopbackRequiredError as exc:
        ns.fatal(str(exc))
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = ControllerNode()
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
