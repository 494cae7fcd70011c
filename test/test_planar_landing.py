"""Issue 4: forward velocity at touchdown from a bag, BBH2 on the planar rig (scenario
bbh2_planar_landing), through the graph as separate processes.

sim -> hw -> estimator -> controller -> hw -> sim in lock-step; the body pitch
reaches the estimator only through the simulated IMU: the 3-Space stream in
each DaqSample (``sensors.imu_rate_hz`` = 250 Hz), decoded by bbh_hw into
HwState.imu, filtered by the estimator node's PitchFilter.  The robot is
dropped from 5 mm moving forward at the §5.3.3 / Fig 5.19 speeds and hops on
self_excited (S = 0.03); the first landing of each run is scored against the
simulator's CoG velocity (BodyTruth) at the true touchdown.  The in-process
estimator chain (bbh_core.hopper_loop) on the same files must give the same
estimate.
"""
import math

import numpy as np
import pytest

from conftest import INSTALL, REPO

DOMAIN_LANDING = 164
SPEEDS_M_S = (-0.15, -0.08, 0.0, 0.08, 0.24)       # §5.3.3: -0.15, -0.08, 0.24 m/s; plus 0, 0.08
SCENARIO = 'bbh2_planar_landing'


@pytest.fixture(scope='module')
def landing(tmp_path_factory):
    from bbh_tools import scenarios
    from bbh_tools.scenario_analysis import landing_metrics
    from bbh_tools.scenario_runner import _body_com_m, run_graph_point
    sc = scenarios.load(REPO, SCENARIO)
    assert list(sc.points()) == list(SPEEDS_M_S)
    out = {}
    for v in SPEEDS_M_S:
        run_dir = tmp_path_factory.mktemp(f'landing_{v:g}')
        bag = run_graph_point(sc, v, run_dir, DOMAIN_LANDING, install=INSTALL)
        out[v] = {'bag': bag, 'log': (run_dir / 'logs' / 'sim.log').read_text(),
                  'metrics': landing_metrics(bag, _body_com_m(sc, v))}
    return sc, out


@pytest.mark.parametrize('vx0', SPEEDS_M_S)
def test_forward_velocity_at_first_touchdown_within_0_03_m_s(landing, vx0):
    m = landing[1][vx0]['metrics']
    assert sorted(x['leg'] for x in m['landings']) == [0, 1], m['landings']
    for x in m['landings']:
        assert x['touchdown_time_s'] < 0.05                     # the first landing of the drop
        assert x['truth_m_s'] == pytest.approx(vx0, abs=2e-3)   # the drop keeps its speed
        assert abs(x['error_m_s']) <= 0.03, x                   # issue 4 target
    assert m['false_events'] == 0 and m['missed_events'] == 0
    assert max(abs(e) for e in m['touchdown_errors_s']) <= 5e-3
    # Lift-off: the estimator sees l_s only, so it dates the spring's return to natural length
    # (within 0.2 ms at every speed, 1.5 ms at -0.08 m/s where the toe taps the ground again).
    # Where the foot leaves with its spring loaded above the stance threshold it springs back
    # freely first (0.24 m/s: 7.0 mm, 5.9 ms), and the contact flags come that much earlier.
    on_m = landing[0].node_values('bbh_estimator', vx0)['estimator.on_threshold_m']
    lift_offs = list(zip(m['lift_off_errors_s'], m['lift_off_return_errors_s'],
                         m['lift_off_spring_m']))
    assert len(lift_offs) == 2
    for flag_error_s, return_error_s, spring_m in lift_offs:
        assert abs(return_error_s) <= 5e-3, lift_offs
        assert flag_error_s >= -5e-3, lift_offs
        if spring_m < on_m:
            assert flag_error_s <= 5e-3, lift_offs             # issue 4 target
    # the IMU pitch the estimator used: within Table 3.9's 2° (the body turns by up to 0.2 rad)
    assert m['pitch_rms_error_rad'] < math.radians(0.5)


def test_imu_reaches_the_estimator_in_lock_step(landing):
    """HwState k carries the IMU sample of period k - k mod 4; every period is in the bag."""
    from bbh_tools.bag import read_recording
    run = landing[1][0.24]
    assert 'missed commands 0' in run['log'], run['log'][-1500:]
    data = read_recording(run['bag'], topics=['/bbh/hw/state', '/bbh/estimation/hopper_state'])
    states = {int(m.period_index): m for _, m in data['/bbh/hw/state']}
    n = int(round(landing[0].duration_s / 1e-3))
    assert sorted(states) == list(range(n))
    every = 4                                                   # 250 Hz at 1 kHz
    for k, st in states.items():
        assert len(st.imu) == 1
        s = st.imu[0].header.stamp
        assert s.sec * 1000 + s.nanosec // 1_000_000 == k - k % every, k
    est = {int(m.period_index) for _, m in data['/bbh/estimation/hopper_state']}
    assert est == set(range(n))


def test_graph_and_in_process_chain_agree(landing):
    """bbh_core.hopper_loop.HopperLoop on the scenario's files: the same touchdown estimate."""
    from bbh_tools.scenario_runner import in_process_loop
    sc, runs = landing
    vx0 = 0.24
    loop = in_process_loop(sc, vx0)
    assert loop.use_imu
    velocity = {}
    for _ in range(int(round(sc.duration_s / loop.dt_s))):
        loop.step()
        for e in loop.last_estimate.events:
            if e.kind == 'lift_off':
                velocity[e.leg] = e.touchdown_velocity_m_s
    graph = {x['leg']: x['estimate_m_s'] for x in runs[vx0]['metrics']['landings']}
    assert sorted(velocity) == sorted(graph) == [0, 1]
    for leg in graph:
        assert velocity[leg] == pytest.approx(graph[leg], abs=1e-9)


def test_analyse_scores_the_recorded_rig_and_both_lift_off_truths(landing, capsys):
    """`./bbh analyse BAG` builds the robot from every recorded params file in order (the
    scenario overlay makes the rig planar), so it scores the forward velocity as the test
    above does, and reports lift-offs against the flags and against the spring's return."""
    import json
    from bbh_tools import analyse_cli
    m = landing[1][0.24]['metrics']
    assert analyse_cli.main([str(landing[1][0.24]['bag']), '--json', '--no-plot']) == 0
    out = json.loads(capsys.readouterr().out)
    score = out['estimator_score']
    assert out['rig'] == 'planar' and 'velocity_not_scored' not in score
    assert score['worst_touchdown_velocity_error_m_s'] == pytest.approx(
        max(abs(x['error_m_s']) for x in m['landings']), abs=1e-12)
    assert score['worst_lift_off_error_s'] == pytest.approx(
        max(abs(e) for e in m['lift_off_errors_s']), abs=1e-12)
    assert score['worst_lift_off_spring_return_error_s'] == pytest.approx(
        max(abs(e) for e in m['lift_off_return_errors_s']), abs=1e-12)
    assert out['runs'] == 1 and out['run'] == 1
    assert analyse_cli.main([str(landing[1][0.24]['bag']), '--no-plot', '--run', '2']) == 2
    assert 'run 2: the recording holds 1 run(s)' in capsys.readouterr().err
