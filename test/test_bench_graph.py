"""BBH1 bench (thesis §3.3) through the four-process ROS graph, checked from the rosbag2."""
import numpy as np
import pytest

from conftest import BBH1, BENCH_DURATION_S


def _one_per_period(messages, key):
    out = {}
    for t, m in messages:
        k = key(m)
        k = (k.sec, k.nanosec) if hasattr(k, 'sec') else k
        out[k] = (t, m)
    return [out[k] for k in sorted(out)]


def _series(recording):
    from bbh_tools.bag import read_recording
    data = read_recording(recording, topics=['/bbh/hw/state', '/bbh/control/reference',
                                             '/bbh/sim/plant_state'])
    # the start-up handshake may repeat period 0; keep one message per period
    state = _one_per_period(data['/bbh/hw/state'], lambda m: m.period_index)
    ref = _one_per_period(data['/bbh/control/reference'], lambda m: m.header.stamp)
    truth = _one_per_period(data['/bbh/sim/plant_state'], lambda m: m.period_index)
    k = np.array([m.period_index for _, m in state])
    y = np.array([m.joints.position[0] for _, m in state])
    p = np.array([m.pressures[0].fluid_pressure for _, m in state])
    d = np.array([m.position[0] for _, m in ref])
    y_true = np.full(len(k), np.nan)
    for _, m in truth:
        if m.period_index < len(k):
            y_true[m.period_index] = m.piston_position_m[0]
    return k, y, p, d, y_true


def test_every_period_recorded_in_order(bench_run):
    k, y, p, d, y_true = _series(bench_run)
    n = int(round(BENCH_DURATION_S / 1e-3))
    assert k[0] == 0 and k[-1] == n - 1
    assert len(k) == n and np.all(np.diff(k) == 1)
    assert len(d) == n
    # ground truth: once seen to lose 4% under heavy CPU contention (see closing note)
    assert np.count_nonzero(np.isfinite(y_true)) >= 0.95 * n


def test_piston_stalls_while_pressure_rises_and_friction_is_recovered(bench_run):
    """Fig 3.19/3.20: stalls under the square wave with the pressure building up.

    The pressure change from stall to breakaway times A_p, per friction swing
    (F_c for a restart, 2 F_c at a reversal), recovers the thesis's 105 N
    within 15% (§3.3.1); the error-time integral per F_c is within a factor
    of 2 of the theoretical 8.4e-2 mm s (Paper 1 Table 3, eq 16).
    """
    from bbh_core.analysis.bench import (THESIS_COULOMB_FRICTION_N,
                                         THESIS_ERROR_TIME_INTEGRAL_THEORY_M_S, analyse_bench)
    from bbh_core.params import load_robot
    robot = load_robot(BBH1)
    area = robot.actuators[0].piston_area_m2
    k, y, p, d, _ = _series(bench_run)
    m = analyse_bench(k * 1e-3, d, y, p, area)
    assert m.stall_count >= 1
    for s in m.stalls:
        assert s.duration_s >= 0.01
        assert s.pressure_rise_pa * s.direction > 0      # pressure builds towards breakaway
    assert m.median_coulomb_friction_estimate_n == pytest.approx(THESIS_COULOMB_FRICTION_N,
                                                                 rel=0.15)
    ratio = m.median_coulomb_error_time_integral_m_s / THESIS_ERROR_TIME_INTEGRAL_THEORY_M_S
    assert 0.5 <= ratio <= 2.0


def test_ros_graph_matches_in_process_run(bench_run):
    """The nodes add no distortion: same piston trajectory as the in-process loop (< 1% RMS)."""
    from bbh_core.closed_loop import run_closed_loop
    from bbh_core.control import PiPositionController
    from bbh_core.params import load_robot, node_params
    robot = load_robot(BBH1)
    ctrl = PiPositionController.from_values(node_params(BBH1, 'bbh_controller'), 1,
                                            robot.control_period_s)
    trace = run_closed_loop(robot, ctrl, BENCH_DURATION_S)
    _, _, _, _, y_graph = _series(bench_run)
    y_proc = trace.piston_position_m[:, 0]
    ok = np.isfinite(y_graph)
    assert ok.sum() >= 0.95 * len(y_proc)
    rms = np.sqrt(np.mean((y_graph[ok] - y_proc[ok]) ** 2)) / np.sqrt(np.mean(y_proc[ok] ** 2))
    assert rms < 0.01


def test_analysis_cli_json_and_plot(bench_run, capsys):
    import json
    from bbh_tools import analyse_cli
    png = bench_run.parent / 'bench.png'
    assert analyse_cli.main([str(bench_run), '--json', '--plot', str(png)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out['stall_count'] >= 1
    assert png.stat().st_size > 10_000
