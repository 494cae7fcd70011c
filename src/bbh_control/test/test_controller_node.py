"""Controller node in-process: lock-step answers, unknown names, bumpless switching by service."""
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import FluidPressure

from bbh_core.params import ParamsError
from bbh_msgs.msg import HwState, ValveCommand
from bbh_msgs.srv import SwitchController
from bbh_tools import node_support as ns

from conftest import BBH1, DOMAINS_CONTROLLER, DOMAIN_UNKNOWN, write_params


class FakeHw(Node):
    """Publishes HwState k and waits for the command of period k (the sim's lock-step)."""

    def __init__(self, context):
        super().__init__('fake_hw', context=context)
        qos = ns.lockstep_qos()
        self.commands = []
        self.pub = self.create_publisher(HwState, ns.TOPIC_HW_STATE, qos)
        self.sub = self.create_subscription(ValveCommand, ns.TOPIC_VALVE_COMMAND, self._on_cmd,
                                            qos)
        self.client = self.create_client(SwitchController, ns.SERVICE_SWITCH_CONTROLLER)

    def _on_cmd(self, msg):
        self.commands.append(msg)

    def publish_state(self, k, y, p, names=('leg',), extra=()):
        m = HwState()
        m.period_index = k
        m.header.stamp = ns.stamp_from_ns(k * 1_000_000)
        m.joints.name = list(names)
        m.joints.position = [float(v) for v in extra] + [float(y)]
        m.pressures = [FluidPressure(fluid_pressure=float(p))]
        self.pub.publish(m)


def _spin_until(executor, cond, timeout_s=10.0):
    import time
    end = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > end:
            raise AssertionError('timed out waiting for the graph')
        executor.spin_once(timeout_sec=0.05)


_controller_domains = iter(DOMAINS_CONTROLLER)


@pytest.fixture
def controller_graph(tmp_path, fake_plugin):
    from bbh_control.controller_node import ControllerNode
    domain = next(_controller_domains, None)
    if domain is None:
        raise RuntimeError('DOMAINS_CONTROLLER (conftest.py) is used up: add a free domain '
                           'of 130-139')
    overlay = write_params(tmp_path / 'overlay.yaml', {'bbh_controller': {'ros__parameters': {
        'switchable_controllers': ['offset_hold'], 'offset_hold': {'kp_per_m': 50.0}}}})
    ctx = rclpy.Context()
    rclpy.init(args=['--ros-args', '--params-file', str(BBH1), '--params-file', str(overlay)],
               context=ctx, domain_id=domain)
    node = ControllerNode(context=ctx)
    hw = FakeHw(ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    ex.add_node(hw)
    _spin_until(ex, lambda: hw.pub.get_subscription_count() >= 1
                and node.command_pub.get_subscription_count() >= 1)
    yield node, hw, ex
    ex.shutdown()
    node.destroy_node()
    hw.destroy_node()
    rclpy.try_shutdown(context=ctx)


def test_lockstep_answers_and_bumpless_switch(controller_graph):
    node, hw, ex = controller_graph
    assert node.switcher.names == ['pi_position', 'offset_hold']
    y, n = 0.0, 1400
    switch_at = {700: 'offset_hold', 1100: 'pi_position'}
    replies = []
    for k in range(n):
        if k in switch_at:
            fut = hw.client.call_async(SwitchController.Request(name=switch_at[k]))
            _spin_until(ex, fut.done)
            replies.append(fut.result())
        hw.publish_state(k, y, 60e5)
        _spin_until(ex, lambda: len(hw.commands) == k + 1)
        u = hw.commands[-1].drive[0]
        y += 0.05 * u * 1e-3                     # first-order actuator, 50 mm/s at full drive
    # exactly one command per state, in period order, named after the actuators
    assert [c.period_index for c in hw.commands] == list(range(n))
    assert all(list(c.names) == ['leg'] for c in hw.commands)
    assert [r.success for r in replies] == [True, True]
    assert [r.previous for r in replies] == ['pi_position', 'offset_hold']
    assert node.switcher.switches == 2 and node.switcher.active_name == 'pi_position'
    u = np.array([c.drive[0] for c in hw.commands])
    for k in switch_at:
        assert abs(u[k - 1]) > 0.1                               # switched under load
        assert u[k] == pytest.approx(u[k - 1], abs=1e-12)        # no jump in the valve command


def test_switch_to_undeclared_controller_is_refused(controller_graph):
    node, hw, ex = controller_graph
    fut = hw.client.call_async(SwitchController.Request(name='pi_positon'))
    _spin_until(ex, fut.done)
    r = fut.result()
    assert not r.success and r.previous == 'pi_position'
    assert 'pi_position' in r.message and 'offset_hold' in r.message
    assert node.switcher.active_name == 'pi_position'


def test_unknown_controller_name_is_a_startup_error(tmp_path, fake_plugin):
    from bbh_control.controller_node import ControllerNode
    overlay = write_params(tmp_path / 'bad.yaml', {'bbh_controller': {'ros__parameters': {
        'controller': 'no_such_law'}}})
    ctx = rclpy.Context()
    rclpy.init(args=['--ros-args', '--params-file', str(BBH1), '--params-file', str(overlay)],
               context=ctx, domain_id=DOMAIN_UNKNOWN)
    try:
        with pytest.raises(ParamsError) as exc:
            ControllerNode(context=ctx)
    finally:
        rclpy.try_shutdown(context=ctx)
    assert exc.value.key == "controller", str(exc.value)
    listed = str(exc.value).split('available controllers: ')[1].split(', ')
    assert 'offset_hold' in listed and 'pi_position' in listed


def test_joints_found_by_name_and_bad_state_gets_null_drive(controller_graph):
    node, hw, ex = controller_graph
    # an encoder joint listed before the actuator: the position is taken by name
    hw.publish_state(0, -0.004, 60e5, names=('left_heel', 'leg'), extra=(0.3,))
    _spin_until(ex, lambda: len(hw.commands) == 1)
    # 200 1/m * (0 - (-0.004)) = 0.8 (demand 0 before demand.start_s; first integral is 0)
    assert hw.commands[0].drive[0] == pytest.approx(0.8, abs=1e-12)
    # a state without the actuator is still answered, once, with null drive
    hw.publish_state(1, 0.0, 60e5, names=('left_heel',), extra=())
    _spin_until(ex, lambda: len(hw.commands) == 2)
    assert hw.commands[1].period_index == 1 and list(hw.commands[1].drive) == [0.0]
    assert node.faults == 1


def test_malformed_raw_state_is_counted_and_the_next_one_answered(controller_graph):
    """A HwState payload that cannot be decoded gets no command (bbh_hw's watchdog nulls
    the valves); the controller stays up and answers the next good state."""
    from rclpy.serialization import serialize_message
    node, hw, ex = controller_graph
    good = HwState(period_index=5)
    good.joints.name, good.joints.position = ['leg'], [0.0]
    good.pressures = [FluidPressure(fluid_pressure=60e5)]
    raw = serialize_message(good)
    hw.pub.publish(raw[:len(raw) // 2])                    # truncated in the joint names
    _spin_until(ex, lambda: node.faults == 1)
    assert hw.commands == []
    hw.publish_state(6, -0.004, 60e5)
    _spin_until(ex, lambda: len(hw.commands) == 1)
    assert hw.commands[0].period_index == 6
    assert hw.commands[0].drive[0] == pytest.approx(0.8, abs=1e-12)
