"""The recorder counts periods missing between consecutive period-indexed messages.

In-process: a publisher sends DaqCommand periods 0-3, 7-9 (three lost), then 0-1 again
(a simulator reset); the recorder reports 3 missing periods on that topic and none on
the /diagnostics topic it also records, and the bag holds every message it was sent.
ROS_DOMAIN_ID 166.
"""
import time

import pytest

DOMAIN = 166


def test_period_gaps_counting():
    from bbh_tools.recorder_node import PeriodGaps
    g = PeriodGaps()
    assert [g.add('a', k) for k in (0, 0, 1, 2, 5, 6, 10)] == [0, 0, 0, 0, 2, 0, 3]
    assert [g.add('a', k) for k in (0, 1, 3)] == [0, 0, 1]       # reset: counting restarts
    assert g.add('b', 100) == 0                                     # first message of a topic
    assert g.missing == {'a': 6}


@pytest.mark.parametrize('frame_id', ['', 'x', 'abcd', 'abcdefg'])
def test_period_index_of_every_indexed_type(frame_id):
    from rclpy.serialization import serialize_message

    from bbh_msgs import msg
    from bbh_tools import wire
    from bbh_tools.recorder_node import PERIOD_INDEXED_TYPES
    for name in sorted(PERIOD_INDEXED_TYPES):
        m = getattr(msg, name.rsplit('/', 1)[1])()
        m.header.frame_id = frame_id
        m.period_index = 2 ** 33 + 7
        assert wire.period_index(serialize_message(m)) == 2 ** 33 + 7, name
    with pytest.raises(wire.WireError, match='no header'):
        wire.period_index(b'\x00\x01\x00\x00' + bytes(8))


def test_recorder_reports_missing_periods(tmp_path):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from bbh_msgs.msg import DaqCommand
    from bbh_tools import node_support as ns
    from bbh_tools.bag import read_recording
    from bbh_tools.recorder_node import RecorderNode
    out = tmp_path / 'bag'
    rclpy.init(args=['--ros-args', '-p',
                     'topics:=["/bbh/daq/command:bbh_msgs/msg/DaqCommand",'
                     '"/diagnostics:diagnostic_msgs/msg/DiagnosticArray"]',
                     '-p', f'output_dir:={out}', '-p', 'batch_interval_s:=0.0'],
               domain_id=DOMAIN)
    rec = None
    try:
        rec = RecorderNode()
        src = Node('gap_source')
        pub = src.create_publisher(DaqCommand, ns.TOPIC_DAQ_COMMAND, ns.lockstep_qos())
        diag = src.create_publisher(DiagnosticArray, '/diagnostics', 10)
        ex = SingleThreadedExecutor()
        ex.add_node(rec)
        ex.add_node(src)
        end = time.monotonic() + 10.0
        while pub.get_subscription_count() < 1 or diag.get_subscription_count() < 1:
            assert time.monotonic() < end, 'recorder did not match'
            ex.spin_once(timeout_sec=0.05)
        sent = [0, 1, 2, 3, 7, 8, 9, 0, 1]
        for k in sent:
            m = DaqCommand(period_index=k, analog_out_v=[0.0])
            m.header.stamp.nanosec = k * 1_000_000
            pub.publish(m)
            diag.publish(DiagnosticArray())
        end = time.monotonic() + 10.0
        while rec.message_count < 2 * len(sent):
            assert time.monotonic() < end, f'recorded {rec.message_count} of {2 * len(sent)}'
            ex.spin_once(timeout_sec=0.05)
        assert rec.gaps.missing == {'/bbh/daq/command': 3}
        ex.shutdown()
        src.destroy_node()
    finally:
        if rec is not None:
            rec.destroy_node()
        rclpy.try_shutdown()
    data = read_recording(out, topics=['/bbh/daq/command'])
    assert [m.period_index for _, m in data['/bbh/daq/command']] == sent


def test_back_pressure_waits_for_the_slowest_recorder_with_hysteresis():
    from bbh_tools.node_support import RecorderBackPressure
    ms = 1_000_000
    bp = RecorderBackPressure(max_lag_ns=100 * ms, stall_timeout_s=5.0)
    assert not bp.must_wait(10_000 * ms)             # no recorder reported: never waits
    bp.report('/a', 50 * ms, now_s=0.0)
    bp.report('/b', 20 * ms, now_s=0.0)
    assert not bp.must_wait(120 * ms)                # 100 ms ahead of /b: still allowed
    assert bp.must_wait(121 * ms)
    assert bp.lag_s(121 * ms) == pytest.approx(0.101)
    bp.report('/b', 60 * ms, now_s=0.1)              # /b moved on, /a is now the slowest
    assert not bp.caught_up(121 * ms)                # 71 ms ahead of /a > half the lag
    bp.report('/a', 80 * ms, now_s=0.1)
    assert not bp.caught_up(121 * ms)                # 61 ms ahead of /b
    bp.report('/b', 71 * ms, now_s=0.2)
    assert bp.caught_up(121 * ms)                    # 50 ms: resumes
    with pytest.raises(ValueError, match='max_lag_ns=-1'):
        RecorderBackPressure(-1, 1.0)


def test_back_pressure_holds_the_run_for_a_recorder_that_has_not_reported_yet():
    """A recorder seen at start-up counts as having recorded nothing past t = 0: without
    that the first periods ran free until its first (late) batch and overflowed its queues
    (test_recorder_backpressure lost periods 1-42 once in CI)."""
    from bbh_tools.node_support import RecorderBackPressure
    ms = 1_000_000
    bp = RecorderBackPressure(max_lag_ns=20 * ms, stall_timeout_s=3.0)
    bp.expect('/rec', now_s=0.0)
    assert not bp.must_wait(20 * ms) and bp.must_wait(21 * ms)
    bp.report('/rec', 15 * ms, now_s=0.1)
    assert bp.caught_up(21 * ms)
    bp.expect('/rec', now_s=0.2)                     # a later expect() does not rewind it
    assert bp.lag_s(21 * ms) == pytest.approx(0.006)
    assert bp.give_up_stalled(40 * ms, now_s=5.0) == ['/rec']   # silent: given up as before
    bp.expect('/rec', now_s=6.0)
    assert not bp.must_wait(10 ** 12)                # and not expected again


def test_back_pressure_counts_a_recorders_silence_from_the_start_of_the_run():
    """A recorder reports only when its recorded time moves: one that reported t = 0 while
    the handshake took 4 s was given up at the first wait, 10 ms into the run, and the
    recording lost 305 periods (CI, and here under 4 busy loops)."""
    from bbh_tools.node_support import RecorderBackPressure
    ms = 1_000_000
    bp = RecorderBackPressure(max_lag_ns=20 * ms, stall_timeout_s=3.0)
    bp.report('/rec', 0, now_s=0.0)                  # during the handshake
    bp.expect('/rec', now_s=4.0)                     # the run starts
    assert bp.must_wait(21 * ms)
    assert bp.give_up_stalled(21 * ms, now_s=4.01) == []
    assert bp.give_up_stalled(21 * ms, now_s=6.9) == []
    assert bp.give_up_stalled(21 * ms, now_s=7.1) == ['/rec']


def test_back_pressure_gives_up_a_silent_lagging_recorder_only():
    from bbh_tools.node_support import RecorderBackPressure
    ms = 1_000_000
    bp = RecorderBackPressure(max_lag_ns=100 * ms, stall_timeout_s=5.0)
    bp.report('/slow', 0, now_s=0.0)
    bp.report('/idle', 500 * ms, now_s=0.0)          # up to date, silent because nothing new
    assert bp.must_wait(500 * ms)
    assert bp.give_up_stalled(500 * ms, now_s=4.0) == []
    assert bp.give_up_stalled(500 * ms, now_s=6.0) == ['/slow']
    assert bp.caught_up(500 * ms) and not bp.must_wait(500 * ms)
    bp.report('/slow', 10 * ms, now_s=7.0)           # a given-up recorder is not waited for again
    assert not bp.must_wait(500 * ms)
    assert bp.give_up_stalled(500 * ms, now_s=60.0) == []   # /idle has caught up: kept


def test_back_pressure_off_never_waits():
    from bbh_tools.node_support import RecorderBackPressure
    bp = RecorderBackPressure(0, 1.0)
    bp.report('/a', 0, now_s=0.0)
    assert not bp.must_wait(10 ** 12)
