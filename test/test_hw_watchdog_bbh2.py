"""kill -9 of the controller while BBH2 hops in lock-step (issue 5 acceptance).

The demo graph (sim -> hw -> estimator -> controller -> hw -> sim, recorder)
runs self-excited hopping at S = 0.02 (§5.2.3, lift-off every cycle).  Once
the robot has hopped, the controller process is killed.  The bag must show:
the valves at null within 3 control periods of the last command, the
watchdog fault latched in /diagnostics, the simulator running to the end,
and every period recorded.

The kill is placed in sim time: the simulator stops at its ``pause_at_s``
breakpoint (KILL_PERIOD), the controller is killed while the graph stands
still, and the run resumes.  (Killing once the test process had *seen* a
command of period 4600 raced a loaded host: the observer lagged so far that
the run had ended before the kill.)
"""
import signal

import numpy as np

from conftest import INSTALL, REPO
from hw_harness import Probe, diag_values, wait_for_log

DOMAIN = 162
KILL_PERIOD = 4600             # 2.6 s after engagement at 2.0 s: well into hopping
# After the watchdog's null the 0.2 A backlash holds each spool where it was (up to +/-0.1
# open); a leg valve left open to tank retracts the legs (regenerative circuit) and the robot
# lands folded, which ends the run ("robot fell").  How soon depends on the hop phase of the
# null: in-process (RK4 x 4), nulled every 10 ms from 4.3 to 4.8 s, the fall came 0.282 s
# after the null at the earliest (1.6 s after it at 4.6 s; 0.286 s with the low-dissipation
# scheme).  So the run ends 0.15 s after the kill, whatever the phase.
DURATION_S = round(KILL_PERIOD / 1000 + 0.15, 3)
SATURATION = 0.02              # §5.2.3: hops every cycle on the full model (README "Scenarios")
DIAGNOSTICS_PERIOD_S = 0.02    # hw's periodic /diagnostics, so "latched to the end" is seen
WATCHDOG_PERIODS = 3           # config/bbh2.yaml bbh_hw watchdog default (issue 5)
# hw's wall-clock answer window, widened so that a loaded host cannot make the live
# controller look dead before the kill (the watchdog counts periods, not seconds)
HW_ANSWER_TIMEOUT_S = 1.0
TAIL = 20                      # periods the recorder may still have in flight at the end


def test_kill_controller_while_bbh2_hops(tmp_path):
    from bbh_tools import scenarios
    from bbh_tools.bag import read_recording
    from bbh_tools.graph import run_graph
    sc = scenarios.load(REPO, 'bbh2_self_excited')
    from std_srvs.srv import SetBool
    sim = sc.overlay['bbh_sim']['ros__parameters']
    sim.update(duration_s=DURATION_S, pause_at_s=KILL_PERIOD / 1000,
               command_timeout_s=4 * HW_ANSWER_TIMEOUT_S)
    sc.overlay.setdefault('bbh_hw', {}).setdefault('ros__parameters', {}).update(
        answer_timeout_s=HW_ANSWER_TIMEOUT_S, diagnostics_period_s=DIAGNOSTICS_PERIOD_S)
    nodes, topics, wait_for = scenarios.GRAPHS[sc.graph]
    topics = tuple(topics) + (('/bbh/daq/sample', 'bbh_msgs/msg/DaqSample'),
                              ('/bbh/daq/command', 'bbh_msgs/msg/DaqCommand'))
    probe = Probe(DOMAIN)
    killed = {}

    def kill_when_hopping(graph, stage):
        if stage == 'started':
            wait_for_log(graph, 'sim', f'paused at period {KILL_PERIOD}', timeout_s=900)
            graph.kill('controller', signal.SIGKILL)
            graph.procs['controller'].wait(timeout=30)
            killed['seen'] = KILL_PERIOD - 1       # its last state was the breakpoint's previous
            assert probe.call(SetBool, '/bbh_sim/pause', SetBool.Request(data=False)).success
    try:
        bag = run_graph(INSTALL, sc.params, tmp_path, DOMAIN, nodes, topics, wait_for,
                        overlay=sc.overlay_text(SATURATION), probe=kill_when_hopping)
    finally:
        probe.close()
    data = read_recording(bag, topics=['/bbh/daq/sample', '/bbh/daq/command', '/diagnostics',
                                       '/bbh/sim/body_truth'])
    n = int(round(DURATION_S / 1e-3))
    # the simulator ran to the end and every period was recorded
    samples = sorted({m.period_index for _, m in data['/bbh/daq/sample']})
    assert samples[0] <= 1 and samples == list(range(samples[0], len(samples) + samples[0]))
    assert samples[-1] >= n - TAIL
    # it was hopping when the controller died: a foot left the ground before the kill
    airborne = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
                for _, m in data['/bbh/sim/body_truth'] if not all(m.in_contact)]
    assert any(2.0 < t < killed['seen'] * 1e-3 for t in airborne)
    # the watchdog names the last command it received; valves null from 3 periods after it
    diags = [diag_values(m)['bbh_hw: io'] for _, m in data['/diagnostics']]
    faulted = [d for d in diags if d['fault']]
    assert faulted and 'watchdog' in faulted[0]['fault']
    j = int(faulted[0]['fault_period']) - WATCHDOG_PERIODS - 1
    # its last command: for the period before the breakpoint (or a few earlier, if a
    # loaded host made hw answer those with the held command)
    assert killed['seen'] - 50 <= j <= killed['seen']
    volts = {m.period_index: np.asarray(m.analog_out_v) for _, m in data['/bbh/daq/command']}
    assert np.any(volts[j] != 0.0)
    for k in range(j + 1, j + WATCHDOG_PERIODS + 1):
        assert np.array_equal(volts[k], volts[j])            # held, not yet tripped
    after = [k for k in volts if k > j + WATCHDOG_PERIODS]
    assert len(after) >= n - TAIL - j - WATCHDOG_PERIODS - 1
    assert all(np.all(volts[k] == 0.0) for k in after)
    # latched to the end of the run: every periodic report after the fault carries it
    later = [d for d in diags if int(d['period_index']) > int(faulted[0]['fault_period'])]
    assert len(later) >= 4 and all(d['fault'] == faulted[0]['fault'] for d in later)
    assert int(diags[-1]['period_index']) >= n - TAIL - DIAGNOSTICS_PERIOD_S * 1000
