"""A recording survives kill -9 of the recorder: >= 95% of what was published is recovered."""
import signal

import numpy as np

from conftest import BBH1, DOMAIN_KILL, INSTALL
from hw_harness import Probe, wait_for_log

KILL_PERIOD = 1500     # kill at 1.5 s of sim time, whatever the machine's speed


def test_kill_recorder_mid_run_recovers_95_percent(tmp_path):
    from bbh_tools.bag import read_recording, recover
    from bbh_tools.graph import Graph, topics_parameter
    overlay = tmp_path / 'overlay.yaml'
    overlay.write_text('bbh_sim:\n  ros__parameters:\n    duration_s: 4.0\n')
    bag = tmp_path / 'bag'
    graph = Graph(INSTALL, [BBH1, overlay], tmp_path / 'logs', DOMAIN_KILL)
    probe = Probe(DOMAIN_KILL)
    probe.watch_valve_commands()
    try:
        with graph:
            graph.start('recorder', {'output_dir': str(bag), 'topics': topics_parameter()})
            graph.start('hw')
            graph.start('controller')
            graph.start('sim', {'wait_for_subscribers':
                                '["/bbh/daq/sample=2","/bbh/hw/state=2",'
                                '"/bbh/control/valve_command=2"]'})
            wait_for_log(graph, 'sim', 'graph connected')
            # kill the recorder well into the run, judged on sim time (the period index)
            seen = probe.wait_for_command(lambda m: m.period_index >= KILL_PERIOD, timeout_s=600)
            graph.kill('recorder', signal.SIGKILL)
            assert graph.wait('sim', 600) == 0           # the simulator keeps running
    finally:
        probe.close()
    sim_log = graph.log('sim')
    report = recover(bag)
    data = read_recording(bag, topics=['/bbh/daq/sample'])
    k = np.array([m.period_index for _, m in data['/bbh/daq/sample']])
    assert len(k) > 0.9 * KILL_PERIOD, sim_log[-2000:]
    # samples 0..seen.period_index were published before the kill (the command for a period
    # follows its sample), and so was everything up to the last recovered period
    published_before = max(int(k.max()) + 1, int(seen.period_index) + 1)
    assert len(np.unique(k)) >= 0.95 * published_before
    assert report is not None
