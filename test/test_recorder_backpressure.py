"""A recorder that cannot keep up slows the lock-step run down instead of losing periods.

The BBH1 bench graph (sim, hw, controller, recorder) with a deliberately slow
recorder: it sleeps 0.1 s between batches and its reader queues are only
``QOS_DEPTH`` messages deep, while the chain publishes about 100 periods per
0.1 s.  Without back-pressure (``recorder_max_lag_s: 0``, and queues only 5
deep so that a chain slowed by a loaded host still outruns the recorder) the
queues overflow and the bag has holes, which the recorder reports; with it
(``recorder_max_lag_s`` = 20 periods, well under the queue depth) the
simulator waits for the recorder and every period of every lock-step topic is
in the bag.  ROS_DOMAIN_ID 167.
"""
import json
import re

from conftest import BBH1, INSTALL

DOMAIN = 167
DURATION_S = 0.6
QOS_DEPTH = 40
MAX_LAG_S = 0.02
PERIOD_TOPICS = ('/bbh/daq/sample', '/bbh/hw/state', '/bbh/control/valve_command',
                 '/bbh/daq/command', '/bbh/sim/plant_state')


def _run(tmp_path, max_lag_s, qos_depth=QOS_DEPTH):
    from bbh_tools.bag import read_recording
    from bbh_tools.graph import run_bench_graph
    overlay = (f'bbh_sim:\n  ros__parameters:\n    duration_s: {DURATION_S}\n'
               f'    recorder_max_lag_s: {max_lag_s}\n'
               f'bbh_recorder:\n  ros__parameters:\n    batch_interval_s: 0.1\n'
               f'    qos_depth: {qos_depth}\n')
    bag = run_bench_graph(INSTALL, BBH1, tmp_path, DOMAIN, overlay=overlay)
    data = read_recording(bag, topics=list(PERIOD_TOPICS))
    periods = {t: {m.period_index for _, m in data[t]} for t in PERIOD_TOPICS}
    logs = tmp_path / 'logs'
    sim_log = (logs / 'sim.log').read_text()
    recorder_log = (logs / 'recorder.log').read_text()
    timing = json.loads(re.search(r'timing (\{.*\})', sim_log).group(1))
    return periods, timing, recorder_log


def test_slow_recorder_loses_periods_without_back_pressure(tmp_path):
    n = int(round(DURATION_S / 1e-3))
    # 5-deep queues: even a chain slowed to 0.1x by a loaded host publishes 10 periods per
    # 0.1 s batch, more than they hold (40 deep, a loaded chain could fall under the recorder)
    depth = 5
    periods, timing, recorder_log = _run(tmp_path, 0.0, qos_depth=depth)
    lost = {t: n - len(p & set(range(n))) for t, p in periods.items()}
    assert timing['recorder_waits'] == 0
    assert max(lost.values()) > depth, lost         # the queues overflowed: holes in the bag
    assert 'periods missing from the recording' in recorder_log


def test_back_pressure_keeps_every_period(tmp_path):
    n = int(round(DURATION_S / 1e-3))
    periods, timing, recorder_log = _run(tmp_path, MAX_LAG_S)
    for topic, p in periods.items():
        missing = sorted(set(range(n)) - p)
        assert not missing, f'{topic}: {len(missing)} periods missing, first {missing[:5]}'
    # it had to wait: at least once per 0.1 s recorder batch, after the first
    assert timing['recorder_waits'] >= DURATION_S / (MAX_LAG_S + 0.1) - 1, timing
    assert timing['recorder_wait_s'] > 0.0
    assert 'periods missing' not in recorder_log
    assert timing['missed_commands'] == 0

