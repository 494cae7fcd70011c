"""Play a recording back (``bbh_tools player_node``, the ``ros2 bag play`` stand-in).

A 1.5 s BBH1 estimator chain (sim, hw, estimator, controller, recorder) is
recorded once.  Then:

* the recorded ``/clock`` and ``/bbh/hw/state`` are played, as fast as DDS
  takes them and in lock-step playback (each hw state once the estimator
  answered the one before), into a fresh estimator node whose output is recorded again: the
  replayed HopperState stream equals the original one byte for byte (the
  estimator is deterministic and the player republishes the recorded CDR);
* ``/bbh/daq/sample`` is played at rate 2 into a subscriber of this process:
  every message arrives, in order, byte for byte, and the playback takes at
  least the recorded span over the rate (pacing by recorded time);
* a corrupt recording, a missing one and an unknown topic stop the player
  with an error naming them; so does a lock-step consumer that never answers.

ROS_DOMAIN_ID 168.
"""
import shutil
import time

import pytest

from conftest import BBH1, INSTALL, bbh1_estimator_overlay
from hw_harness import Probe

DOMAIN = 168
DURATION_S = 1.5
OVERLAY = bbh1_estimator_overlay(DURATION_S, controller_on_estimate=True)
ESTIMATOR_ONLY = bbh1_estimator_overlay()
HOPPER = '/bbh/estimation/hopper_state'
TOPICS = (('/clock', 'rosgraph_msgs/msg/Clock'),
          ('/bbh/daq/sample', 'bbh_msgs/msg/DaqSample'),
          ('/bbh/hw/state', 'bbh_msgs/msg/HwState'),
          (HOPPER, 'bbh_msgs/msg/HopperState'))


def _raw(bag, topic):
    from bbh_tools.bag import open_raw_messages
    _, messages = open_raw_messages(bag, [topic])
    return [raw for _, _, raw in messages]


@pytest.fixture(scope='module')
def recording(tmp_path_factory):
    from bbh_tools.graph import run_graph
    run_dir = tmp_path_factory.mktemp('player_source')
    wait_for = ('/bbh/daq/sample=2', '/bbh/hw/state=2', '/clock=1', f'{HOPPER}=2',
                '/bbh/control/valve_command=1', '/bbh/daq/command=1')
    return run_graph(INSTALL, [BBH1], run_dir, DOMAIN,
                     ('recorder', 'hw', 'estimator', 'controller', 'sim'), TOPICS, wait_for,
                     overlay=OVERLAY)


def _wait_for_recorder_match(probe, topic, timeout_s=30.0):
    """Until the recorder reports a DDS-matched publisher of ``topic`` (its latched status)."""
    from diagnostic_msgs.msg import DiagnosticStatus
    from bbh_tools import node_support as ns
    seen = {}
    probe.node.create_subscription(
        DiagnosticStatus, ns.TOPIC_RECORDER_STATUS,
        lambda m: seen.update({kv.key: int(kv.value) for kv in m.values}), ns.latched_qos())
    deadline = time.monotonic() + timeout_s
    while seen.get(topic, 0) < 1:
        assert time.monotonic() < deadline, f'recorder never matched {topic}: {seen}'
        time.sleep(0.05)


@pytest.mark.parametrize('mode', ['rate0', 'lockstep'])
def test_replaying_hw_state_into_a_fresh_estimator_reproduces_its_output(recording, tmp_path,
                                                                         mode):
    from bbh_tools.graph import Graph, topics_parameter
    original = _raw(recording, HOPPER)
    assert len(original) >= DURATION_S / 1e-3
    overlay = tmp_path / 'overlay.yaml'
    overlay.write_text(ESTIMATOR_ONLY)
    bag = tmp_path / 'bag'
    graph = Graph(INSTALL, [BBH1, overlay], tmp_path / 'logs', DOMAIN)
    probe = Probe(DOMAIN)
    try:
        with graph:
            graph.start('recorder', {'output_dir': str(bag), 'topics': topics_parameter(
                [('/clock', 'rosgraph_msgs/msg/Clock'), (HOPPER, 'bbh_msgs/msg/HopperState')])})
            graph.start('estimator')
            _wait_for_recorder_match(probe, HOPPER)
            params = {'input': str(recording), 'rate': '0.0',
                      'topics': '["/clock","/bbh/hw/state"]',
                      'wait_for_subscribers': '["/bbh/hw/state=1","/clock=2"]'}
            if mode == 'lockstep':
                params.update({'lockstep_topic': '/bbh/hw/state', 'await_topic': HOPPER,
                               'await_type': 'bbh_msgs/msg/HopperState'})
            graph.start('player', params)
            assert graph.wait('player', 120) == 0, graph.log('player')[-2000:]
            time.sleep(1.0)                 # the recorder takes what is still in flight
    finally:
        probe.close()
    assert 'played' in graph.log('player')
    replayed = _raw(bag, HOPPER)
    assert len(replayed) == len(original)
    mismatched = [i for i, (a, b) in enumerate(zip(original, replayed)) if a != b]
    assert not mismatched, f'{len(mismatched)} HopperState messages differ, first {mismatched[:5]}'


def test_playback_is_complete_in_order_and_paced_by_recorded_time(recording, tmp_path):
    from bbh_msgs.msg import DaqSample
    from bbh_tools import node_support as ns
    from bbh_tools.bag import open_raw_messages
    from bbh_tools.graph import Graph
    _, messages = open_raw_messages(recording, ['/bbh/daq/sample'])
    stamped = list(messages)
    expected = [raw for _, _, raw in stamped]
    span_s = (stamped[-1][0] - stamped[0][0]) * 1e-9
    got = []
    probe = Probe(DOMAIN, name='bbh_test_player_sink')
    probe.node.create_subscription(DaqSample, '/bbh/daq/sample', got.append,
                                   ns.lockstep_qos(), raw=True)
    graph = Graph(INSTALL, [BBH1], tmp_path / 'logs', DOMAIN)
    try:
        with graph:
            t0 = time.monotonic()
            graph.start('player', {'input': str(recording), 'rate': '2.0',
                                   'topics': '["/bbh/daq/sample"]',
                                   'wait_for_subscribers': '["/bbh/daq/sample=1"]'})
            assert graph.wait('player', 120) == 0, graph.log('player')[-2000:]
            wall_s = time.monotonic() - t0
            deadline = time.monotonic() + 10.0
            while len(got) < len(expected) and time.monotonic() < deadline:
                time.sleep(0.05)
    finally:
        probe.close()
    assert [bytes(g) for g in got] == expected
    assert wall_s >= 0.9 * span_s / 2.0           # paced: never faster than rate x recorded


def test_bad_recordings_and_topics_are_named(recording, tmp_path):
    import subprocess
    from bbh_tools.graph import executable_path, node_environment
    exe = str(executable_path(INSTALL, 'player'))
    env = node_environment(DOMAIN)

    def run(*params):
        args = [exe, '--ros-args'] + [a for p in params for a in ('-p', p)]
        return subprocess.run(args, env=env, capture_output=True, text=True, timeout=120)

    missing = run(f'input:={tmp_path / "nothing"}')
    assert missing.returncode == 2 and 'does not exist' in missing.stderr
    unknown = run(f'input:={recording}', 'topics:=["/no/such/topic"]')
    assert unknown.returncode == 2 and '/no/such/topic' in unknown.stderr
    corrupt = tmp_path / 'corrupt'
    shutil.copytree(recording, corrupt)
    for f in corrupt.glob('seg_*/*.mcap'):
        data = bytearray(f.read_bytes())
        data[len(data) // 4: len(data) // 2] = b'\xa5' * (len(data) // 2 - len(data) // 4)
        f.write_bytes(bytes(data))
    bad = run(f'input:={corrupt}', 'rate:=0.0')
    assert bad.returncode == 2, bad.stderr[-2000:]
    assert 'corrupt' in bad.stderr and str(corrupt) in bad.stderr
    half = run(f'input:={recording}', 'lockstep_topic:=/bbh/hw/state')
    assert half.returncode == 2 and 'await_topic' in half.stderr
    silent = run(f'input:={recording}', 'lockstep_topic:=/bbh/hw/state', 'startup_timeout_s:=2.0',
                 'await_topic:=/nobody/answers', 'await_type:=bbh_msgs/msg/HopperState')
    assert silent.returncode == 2 and 'a publisher of /nobody/answers' in silent.stderr
