"""player_node in-process: lock-step playback waits for each answer and names a silent consumer.

A small recording of 5 DaqCommand periods is played with ``lockstep_topic`` set.
An answering node in this process replies to each command; the player must
not publish command n before n answers came back, and with nobody answering
it stops with AnswerTimeoutError naming the topic.  ROS_DOMAIN_ID 169.
"""
import threading

import pytest

DOMAIN = 169


def _recording(path, n=5):
    from rclpy.serialization import serialize_message
    from bbh_msgs.msg import DaqCommand
    from bbh_tools.bag import SegmentedBagWriter
    with SegmentedBagWriter(path) as w:
        w.add_topic('/bbh/daq/command', 'bbh_msgs/msg/DaqCommand')
        for k in range(n):
            w.write('/bbh/daq/command', k * 1_000_000,
                    serialize_message(DaqCommand(period_index=k, analog_out_v=[0.1 * k])))


def _player(tmp_path, *params):
    import rclpy
    from bbh_tools.player_node import PlayerNode
    args = ['--ros-args', '-p', f'input:={tmp_path / "rec"}', '-p', 'rate:=0.0',
            '-p', 'lockstep_topic:=/bbh/daq/command', '-p', 'await_topic:=/answer',
            '-p', 'await_type:=bbh_msgs/msg/DaqCommand']
    for p in params:
        args += ['-p', p]
    rclpy.init(args=args, domain_id=DOMAIN)
    return PlayerNode()


def test_lockstep_playback_waits_for_every_answer(tmp_path):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from bbh_msgs.msg import DaqCommand
    from bbh_tools import node_support as ns
    _recording(tmp_path / 'rec')
    player = _player(tmp_path)
    seen, outstanding = [], []
    try:
        echo = rclpy.create_node('bbh_test_echo')
        pub = echo.create_publisher(DaqCommand, '/answer', ns.lockstep_qos())

        def on_command(msg):
            # the player may only send command n once the n commands before it were answered
            outstanding.append(len(seen) - player.answers)
            seen.append(msg.period_index)
            pub.publish(msg)
        echo.create_subscription(DaqCommand, '/bbh/daq/command', on_command, ns.lockstep_qos())
        ex = SingleThreadedExecutor()
        ex.add_node(echo)
        stop = threading.Event()
        spinner = threading.Thread(target=lambda: [ex.spin_once(timeout_sec=0.02)
                                                   for _ in iter(stop.is_set, True)], daemon=True)
        spinner.start()
        player.wait_for_subscribers()
        assert player.publishers_by_topic['/bbh/daq/command'].get_subscription_count() == 1
        assert player.play() == 5
        stop.set()
        spinner.join(timeout=5)
        assert seen == [0, 1, 2, 3, 4] and player.answers == 5
        assert max(outstanding) == 0
        ex.shutdown()
        echo.destroy_node()
    finally:
        player.destroy_node()
        rclpy.try_shutdown()


def test_lockstep_playback_names_a_consumer_that_does_not_answer(tmp_path):
    import rclpy
    from bbh_tools.player_node import AnswerTimeoutError
    _recording(tmp_path / 'rec')
    player = _player(tmp_path, 'await_timeout_s:=0.3')
    try:
        with pytest.raises(AnswerTimeoutError, match=r'/answer answered 0 of the 1 '
                                                     r'/bbh/daq/command messages'):
            player.play()
        assert player.played['/bbh/daq/command'] == 1      # the first goes out unanswered
    finally:
        player.destroy_node()
        rclpy.try_shutdown()
