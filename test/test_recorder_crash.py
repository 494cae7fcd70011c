"""A recording survives kill -9 of the recorder: >= 95% of what was published is recovered."""
import signal
import time

import numpy as np

from conftest import BBH1, DOMAIN_KILL, INSTALL


def test_kill_recorder_mid_run_recovers_95_percent(tmp_path):
    from bbh_tools.bag import read_recording, recover
    from bbh_tools.graph import Graph, topics_parameter
    overlay = tmp_path / 'overlay.yaml'
    overlay.write_text('bbh_sim:\n  ros__parameters:\n    duration_s: 4.0\n')
    bag = tmp_path / 'bag'
    graph = Graph(INSTALL, [BBH1, overlay], tmp_path / 'logs', DOMAIN_KILL)
    with graph:
        graph.start('recorder', {'output_dir': str(bag), 'topics': topics_parameter()})
        graph.start('hw')
        graph.start('controller')
        graph.start('sim', {'wait_for_subscribers': '["/bbh/daq/sample=2","/bbh/hw/state=2"]'})
        # kill the recorder once the simulator is well into the run
        deadline = time.monotonic() + 120
        while 'graph connected' not in graph.log('sim') and time.monotonic() < deadline:
            time.sleep(0.1)
        time.sleep(3.0)
        graph.kill('recorder', signal.SIGKILL)
        assert graph.wait('sim', 300) == 0           # the simulator keeps running
    sim_log = graph.log('sim')
    report = recover(bag)
    data = read_recording(bag, topics=['/bbh/daq/sample'])
    k = np.array([m.period_index for _, m in data['/bbh/daq/sample']])
    assert len(k) > 500, sim_log[-2000:]
    # everything the sim published up to the last recovered period was published before the kill
    published_before = k.max() + 1
    assert len(np.unique(k)) >= 0.95 * published_before
    assert report is not None
