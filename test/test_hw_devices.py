"""bbh_hw device back-ends and sensor faults through separate processes.

* comedi back-end on a machine without a DAQ: configure fails with a clear error;
* a broken potentiometer wire (the test plays the DAQ and the controller):
  sensor fault latched, valves at null, cause on /bbh/hw/state and /diagnostics;
* the Yost IMU driver against the 3-Space emulator on a pseudo-terminal, with
  every link failure injected; counts appear in /diagnostics and the node survives.
"""
import math
import time

import numpy as np
import pytest

from conftest import BBH1
from hw_harness import Probe, diag_values, start_graph, wait_for_log

DOMAIN_COMEDI, DOMAIN_SENSOR, DOMAIN_IMU = 114, 112, 113


def test_comedi_backend_without_a_daq_fails_configure_naming_what_is_missing(tmp_path):
    import subprocess
    from bbh_tools.graph import executable_path, node_environment
    from conftest import INSTALL
    overlay = tmp_path / 'comedi.yaml'
    overlay.write_text('bbh_hw:\n  ros__parameters:\n    backend: comedi\n'
                       '    comedi_device: /dev/comedi0\n')
    r = subprocess.run([str(executable_path(INSTALL, 'hw')), '--ros-args', '--params-file',
                        str(BBH1), '--params-file', str(overlay)],
                       capture_output=True, text=True, env=node_environment(DOMAIN_COMEDI),
                       timeout=60)
    assert r.returncode == 3
    err = r.stderr
    assert 'configure failed' in err and '/dev/comedi0' in err
    assert 'Traceback' not in err


def _call(probe, srv_type, name, request, timeout_s=30.0):
    client = probe.node.create_client(srv_type, name)
    assert client.wait_for_service(timeout_sec=timeout_s), name
    future = client.call_async(request)
    deadline = time.monotonic() + timeout_s
    while not future.done():
        assert time.monotonic() < deadline, f'{name} did not answer'
        time.sleep(0.005)
    return future.result()


def _transition(probe, transition_id):
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState
    req = ChangeState.Request()
    req.transition = Transition(id=transition_id)
    return _call(probe, ChangeState, '/bbh_hw/change_state', req).success


def test_hw_alone_lifecycle_zeroing_read_only_calibration_and_broken_pot_wire(tmp_path):
    """The test plays the DAQ and the controller (drive 0.3 = 3 V) around one bbh_hw process.

    k 0-19 active; 20-29 deactivated (valves at null); 30-59 active again, encoder
    zeroed at k = 40 with its 24-bit counter wrapping at k = 45; k >= 60 the pot
    wire breaks (input at the 10 V rail): sensor fault, valves at null.
    """
    from lifecycle_msgs.msg import Transition
    from rcl_interfaces.msg import Parameter as ParamMsg, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    from sensor_msgs.msg import JointState
    from std_srvs.srv import Trigger
    from bbh_msgs.msg import DaqCommand, DaqSample, HwState
    from bbh_tools import node_support as ns
    from bbh_core.params import load_robot
    robot = load_robot(BBH1)
    pot_ch, p_ch = robot.daq.position_channels[0], robot.daq.pressure_channels[0]
    graph, _ = start_graph(tmp_path, DOMAIN_SENSOR, '', roles=('hw',), hw_params={
        'encoder_joint_names': '["hip"]', 'encoder_channels': '[2]',
        'encoder_zero_pose_rad': '[0.5]'})
    probe = Probe(DOMAIN_SENSOR)
    probe.act_as_controller(['leg'], lambda k: [0.3])
    answers, states, joints = {}, {}, []
    qos = ns.lockstep_qos()
    probe.node.create_subscription(DaqCommand, ns.TOPIC_DAQ_COMMAND,
                                   lambda m: answers.setdefault(m.period_index, m), qos)
    probe.node.create_subscription(HwState, ns.TOPIC_HW_STATE,
                                   lambda m: states.setdefault(m.period_index, m), qos)
    probe.node.create_subscription(JointState, '/bbh/hw/joint_encoders', joints.append, qos)
    pub = probe.node.create_publisher(DaqSample, ns.TOPIC_DAQ_SAMPLE, qos)
    wrap = 1 << robot.daq.encoder_bits
    try:
        with graph:
            wait_for_log(graph, 'hw', 'active')
            deadline = time.monotonic() + 60
            while pub.get_subscription_count() < 1 or \
                    probe.node.count_subscribers(ns.TOPIC_VALVE_COMMAND) < 1:
                assert time.monotonic() < deadline
                time.sleep(0.05)
            time.sleep(1.0)
            # calibration is read-only once configured
            bad = ParamMsg(name='sensors.pot_volts_per_m', value=ParameterValue(
                type=ParameterType.PARAMETER_DOUBLE, double_value=40.0))
            res = _call(probe, SetParameters, '/bbh_hw/set_parameters',
                        SetParameters.Request(parameters=[bad]))
            assert not res.results[0].successful and 'read-only' in res.results[0].reason
            zero = None
            for k in range(120):
                if k == 20:
                    assert _transition(probe, Transition.TRANSITION_DEACTIVATE)
                if k == 30:
                    assert _transition(probe, Transition.TRANSITION_ACTIVATE)
                if k == 40:
                    zero = _call(probe, Trigger, '/bbh_hw/zero_encoders', Trigger.Request())
                msg = DaqSample()
                msg.header.stamp = ns.stamp_from_ns(k * 1_000_000)
                msg.period_index = k
                a = [0.0] * robot.daq.analog_in_channels
                a[pot_ch] = 9.98 if k >= 60 else 0.5          # wire breaks: input to the rail
                a[p_ch] = 2.8
                msg.analog_in_v = a
                counts = [0] * robot.daq.encoder_channels
                counts[2] = (wrap - 45 + 10 * k) % wrap       # +10 counts per period
                msg.encoder_counts = counts
                deadline = time.monotonic() + 10
                pub.publish(msg)
                resend = time.monotonic() + 0.5
                while k not in answers:
                    assert time.monotonic() < deadline, f'no answer for period {k}'
                    if k == 0 and time.monotonic() > resend:
                        pub.publish(msg)                    # start-up: until the chain answers
                        resend = time.monotonic() + 0.5
                    time.sleep(0.001)
            time.sleep(0.5)
            assert graph.procs['hw'].poll() is None
    finally:
        probe.close()
    volts = {k: m.analog_out_v[robot.daq.valve_channels[0]] for k, m in answers.items()}
    assert sum(volts[k] > 2.9 for k in range(1, 20)) >= 17           # 0.3 drive = 3 V
    assert all(volts[k] == 0.0 for k in range(20, 30))               # inactive: null
    assert sum(volts[k] > 2.9 for k in range(31, 60)) >= 27
    assert all(volts[k] == 0.0 for k in range(60, 120))              # sensor fault: null
    assert 'potentiometer' in states[60].fault and 'broken wire' in states[60].fault
    assert states[59].fault == ''
    # encoder: zeroed to 0.5 rad at k = 40, then +10 counts (0.45 deg) per period
    # straight through the 24-bit wrap at k = 45 (§3.1.3.2, Table 3.10)
    assert zero.success
    per_count = 2 * math.pi / robot.sensors.encoder_counts_per_rev
    angles = np.array([j.position[0] for j in joints[-60:]])         # periods 60..119
    assert np.allclose(np.diff(angles), 10 * per_count)
    assert angles[-1] == pytest.approx(0.5 + (119 - 40) * 10 * per_count, abs=11 * per_count)


def test_yost_imu_link_failures_survived_and_counted_in_diagnostics(tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import Imu
    from bbh_core.imu import PtyYostServer, StaticBodySource, YostEmulator
    server = PtyYostServer(YostEmulator(StaticBodySource(), seed=3), tmp_path / 'imu')
    overlay = 'bbh_sim:\n  ros__parameters:\n    duration_s: 600.0\n'
    graph, _ = start_graph(tmp_path, DOMAIN_IMU, overlay, roles=('hw', 'sim'),
                           hw_params={'imu_backend': 'yost', 'imu_port': str(tmp_path / 'imu'),
                                      'imu_rate_hz': 50.0},
                           extra_waits=['/bbh/hw/state=1', '/bbh/control/valve_command=1'])
    probe = Probe(DOMAIN_IMU)
    probe.act_as_controller(['leg'], lambda k: [0.0])
    seen = {'imu': [], 'diag': None}
    probe.node.create_subscription(Imu, '/bbh/hw/imu', seen['imu'].append, 10)

    def on_diag(msg):
        seen['diag'] = diag_values(msg).get('bbh_hw: imu')
    probe.node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 10)

    def wait_diag(predicate, what):
        deadline = time.monotonic() + 90
        while not (seen['diag'] and predicate(seen['diag'])):
            assert time.monotonic() < deadline, f'{what}: diagnostics {seen["diag"]}'
            assert graph.procs['hw'].poll() is None, graph.log('hw')[-2000:]
            time.sleep(0.02)
        return seen['diag']

    try:
        with graph:
            wait_for_log(graph, 'sim', 'graph connected')
            wait_diag(lambda d: int(d['good_samples']) > 5, 'good samples')
            imu = seen['imu'][-1]
            sigma = math.radians(1.0)                     # Table 3.9: ±2 deg as 2 sigma
            assert imu.orientation_covariance[0] == sigma ** 2
            assert abs(imu.linear_acceleration.z - 9.80665) < 0.5
            server.inject(b'\x00\xff\xfe#garbage')
            wait_diag(lambda d: int(d['garbage']) >= 1, 'garbage')
            server.truncate_next = True
            wait_diag(lambda d: int(d['partial_lines']) >= 1, 'partial line')
            server.silent = True
            wait_diag(lambda d: int(d['timeouts']) >= 1, 'silent device')
            server.silent = False
            server.unplug()
            d = wait_diag(lambda d: int(d['disconnects']) >= 1, 'unplug')
            wait_diag(lambda d: d['_message'].startswith('disconnected'), 'disconnected')
            n_before = len(seen['imu'])
            server.replug()
            d = wait_diag(lambda d: int(d['reconnects']) >= 1 and d['_message'] == 'connected'
                          or d['_message'].startswith('connected;'), 'replug')
            deadline = time.monotonic() + 30
            while len(seen['imu']) <= n_before + 5:
                assert time.monotonic() < deadline, 'no IMU messages after replug'
                time.sleep(0.02)
            assert graph.procs['hw'].poll() is None and graph.procs['sim'].poll() is None
    finally:
        probe.close()
        server.close()
    assert int(d['reconnects']) >= 1 and int(d['good_samples']) > 10


def test_sim_imu_stream_decoded_lock_step_into_hw_state(tmp_path):
    """imu_backend sim: the IMU bytes in each DaqSample become HwState.imu of the same period.

    The test plays the DAQ: a 3-Space stream packet (pitch 0.2 rad) every 4th
    period, one of them garbage (k = 8) and one split over two samples (k =
    12, 13).  Each HwState must carry the newest good reading, stamped with
    the period whose sample completed it; /bbh/hw/imu gets each one with the
    Table 3.9 covariance.
    """
    from sensor_msgs.msg import Imu
    from bbh_core.estimation import pitch_from_quaternion
    from bbh_core.imu import ImuStreamEmulator
    from bbh_msgs.msg import DaqCommand, DaqSample, HwState
    from bbh_tools import node_support as ns
    from bbh_core.params import load_robot
    robot = load_robot(BBH1)
    graph, _ = start_graph(tmp_path, DOMAIN_IMU + 4, '', roles=('hw',),
                           hw_params={'imu_backend': 'sim'})
    probe = Probe(DOMAIN_IMU + 4)
    probe.act_as_controller(['leg'], lambda k: [0.0])
    qos = ns.lockstep_qos()
    imu_msgs, states, answers = [], {}, set()
    probe.node.create_subscription(Imu, '/bbh/hw/imu', imu_msgs.append, 10)
    probe.node.create_subscription(HwState, ns.TOPIC_HW_STATE,
                                   lambda m: states.setdefault(m.period_index, m), qos)
    probe.node.create_subscription(DaqCommand, ns.TOPIC_DAQ_COMMAND,
                                   lambda m: answers.add(m.period_index), qos)
    pub = probe.node.create_publisher(DaqSample, ns.TOPIC_DAQ_SAMPLE, qos)
    emu = ImuStreamEmulator(250.0, robot.control_period_s, seed=5)
    pose, vel = np.array([0.0, 0.4, 0.2]), np.zeros(3)
    split = b''
    try:
        with graph:
            wait_for_log(graph, 'hw', 'active')
            deadline = time.monotonic() + 60
            while pub.get_subscription_count() < 1 or \
                    probe.node.count_subscribers(ns.TOPIC_VALVE_COMMAND) < 1:
                assert time.monotonic() < deadline
                time.sleep(0.05)
            time.sleep(1.0)
            for k in range(20):
                data = emu.serial_bytes(k, pose, vel)
                if k == 8:
                    data = b'1.0,2.0,nonsense\r\n'
                if k == 12:
                    data, split = data[:20], data[20:]
                if k == 13:
                    data = split
                msg = DaqSample()
                msg.header.stamp = ns.stamp_from_ns(k * 1_000_000)
                msg.period_index = k
                msg.analog_in_v = [0.0] * robot.daq.analog_in_channels
                msg.encoder_counts = [0] * robot.daq.encoder_channels
                msg.imu_serial = data
                pub.publish(msg)
                deadline = time.monotonic() + 10
                resend = time.monotonic() + 0.5
                while k not in answers:
                    assert time.monotonic() < deadline, f'no answer for period {k}'
                    if k == 0 and time.monotonic() > resend:
                        pub.publish(msg)
                        resend = time.monotonic() + 0.5
                    time.sleep(0.001)
            time.sleep(0.3)
    finally:
        probe.close()
    sampled_at = {k: k - k % 4 for k in range(20)}
    sampled_at.update({8: 4, 9: 4, 10: 4, 11: 4, 12: 4,           # garbage at 8; split 12..13:
                       13: 13, 14: 13, 15: 13})                   # stamped when it completed
    for k in range(20):
        st = states[k]
        assert len(st.imu) == 1, k
        imu = st.imu[0]
        stamp_ms = imu.header.stamp.sec * 1000 + imu.header.stamp.nanosec // 1_000_000
        assert stamp_ms == sampled_at[k], k
        q = imu.orientation
        assert pitch_from_quaternion(q.x, q.y, q.z, q.w) == pytest.approx(0.2, abs=0.07)
    assert len(imu_msgs) == 4                                     # k = 0, 4, 13, 16
    assert imu_msgs[0].orientation_covariance[0] == math.radians(1.0) ** 2
    assert imu_msgs[0].orientation_covariance[4] == math.radians(1.0) ** 2
    assert imu_msgs[0].linear_acceleration.z == pytest.approx(9.81 * math.cos(0.2), abs=0.3)
