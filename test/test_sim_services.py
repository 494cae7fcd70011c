"""Pause and reset of the simulator through its services, with the four-process graph running.

The graph keeps working across a pause and a reset: no period runs while
paused, and after the reset the run restarts at period 0 from the initial
plant state and completes ``duration_s``.
ROS_DOMAIN_ID 129.
"""
import json
import re
import time

import numpy as np

from conftest import BBH1, INSTALL

DOMAIN_SERVICES = 129
DURATION_S = 3.0
_PERIODS_RE = re.compile(r'periods integrated: (\d+)')


def _call(node, client, request, with_message=False):
    """Call a simulator service; returns the periods integrated that it reports (and the
    answer's message if ``with_message``)."""
    import rclpy
    assert client.wait_for_service(timeout_sec=30.0)
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=30.0)
    assert future.done(), 'service call not answered'
    assert future.result().success
    periods = int(_PERIODS_RE.search(future.result().message).group(1))
    return (periods, future.result().message) if with_message else periods


def test_pause_then_reset_restarts_the_run_at_period_zero(tmp_path):
    import rclpy
    from std_srvs.srv import SetBool, Trigger

    from bbh_tools.bag import read_recording
    from bbh_tools.graph import RECORDER_DRAIN_S, Graph, topics_parameter

    overlay = tmp_path / 'overlay.yaml'
    overlay.write_text(f'bbh_sim:\n  ros__parameters:\n    duration_s: {DURATION_S}\n')
    bag = tmp_path / 'bag'
    graph = Graph(INSTALL, [BBH1, overlay], tmp_path / 'logs', DOMAIN_SERVICES)
    rclpy.init(domain_id=DOMAIN_SERVICES)
    node = rclpy.create_node('sim_services_test')
    pause = node.create_client(SetBool, '/bbh_sim/pause')
    reset = node.create_client(Trigger, '/bbh_sim/reset')
    try:
        with graph:
            graph.start('recorder', {'output_dir': str(bag), 'topics': topics_parameter()})
            graph.start('hw')
            graph.start('controller')
            deadline = time.monotonic() + 120
            while 'recording' not in graph.log('recorder') and time.monotonic() < deadline:
                time.sleep(0.05)                # the recorder's set-up is done before the sim
            graph.start('sim', {'wait_for_subscribers':
                                '["/bbh/daq/sample=2","/bbh/hw/state=2","/clock=1",'
                                '"/bbh/control/valve_command=2","/bbh/daq/command=2"]'})
            while 'graph connected' not in graph.log('sim') and time.monotonic() < deadline:
                time.sleep(0.05)
            time.sleep(0.3)
            _call(node, pause, SetBool.Request(data=True))
            # the pause takes effect after the period in flight, which waits for its command
            # (once, under CI load, for more than 0.3 s): ask until the answer says paused
            deadline = time.monotonic() + 60
            while True:
                paused_at, message = _call(node, pause, SetBool.Request(data=True),
                                           with_message=True)
                if message.startswith('paused;') or time.monotonic() > deadline:
                    break
                assert message.startswith('pausing after the period in flight;'), message
                time.sleep(0.05)
            assert message.startswith('paused;'), message
            time.sleep(0.5)
            assert _call(node, pause, SetBool.Request(data=True)) == paused_at, \
                'periods kept running while paused'
            assert _call(node, reset, Trigger.Request()) == paused_at
            assert _call(node, pause, SetBool.Request(data=False)) == 0   # reset applied
            assert graph.wait('sim', 300) == 0
            time.sleep(RECORDER_DRAIN_S)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    n = int(round(DURATION_S / 1e-3))
    assert 0 < paused_at < n, graph.log('sim')[-2000:]
    log = graph.log('sim')
    assert 'reset 1' in log
    timing = json.loads(re.search(r'timing (\{.*\})', log).group(1))
    assert timing['periods'] == paused_at + n and timing['missed_commands'] == 0
    data = read_recording(bag, topics=['/bbh/daq/sample', '/bbh/sim/plant_state'])
    k = np.array([m.period_index for _, m in data['/bbh/daq/sample']])
    # after the reset the run went on to period n-1 (the recorder can lose its oldest
    # messages if it stalls for more than its 1000-message history under load)
    assert k.max() == n - 1 and len(np.unique(k)) >= 0.95 * n
    # the recording keeps the run before the reset apart from the run after it (the reset
    # came inside the first 1 s segment, whose window used to merge the two by time), and
    # the analysis takes the last run
    from bbh_tools.scenario_analysis import last_run
    assert np.count_nonzero(np.diff(k) < 0) == 1, k[np.flatnonzero(np.diff(k) < 0)]
    run, runs = last_run(data['/bbh/daq/sample'])
    ks = [m.period_index for _, m in run]
    assert runs == 2 and ks[0] == 0 and ks[-1] == n - 1 and ks == sorted(ks)
    # every recorded period 0 (start, handshake repeats, after the reset) is the initial state
    truth0 = [m for _, m in data['/bbh/sim/plant_state'] if m.period_index == 0]
    from bbh_core.params import load_robot
    from bbh_core.plant import make_plant
    initial = make_plant(load_robot(BBH1)).snapshot()
    assert len(truth0) >= 1
    for m in truth0:
        np.testing.assert_array_equal(m.piston_position_m, initial.piston_position_m)
        np.testing.assert_array_equal(m.piston_pressure_pa, initial.piston_pressure_pa)
