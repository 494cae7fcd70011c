"""Estimator node in-process: one HopperState per HwState, l_s and hop events on a synthetic hop."""
import math
import time

import numpy as np
import pytest
import rclpy
import yaml
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import FluidPressure, Imu

from bbh_core.estimation import ArticulatedLegKinematics
from bbh_core.params import ParamsError
from bbh_msgs.msg import HopperState, HwState
from bbh_tools import node_support as ns

from conftest import BBH1, DOMAIN_ESTIMATOR, write_params

G = 9.81
ENCODER_RAD = 2 * math.pi / 8000            # §3.1.3.2


def bbh2_like_params(tmp_path, **estimator):
    """bbh1.yaml with the three BBH2 valve-actuator pairs and an estimator section."""
    doc = yaml.safe_load(BBH1.read_text())
    robot = doc['/**']['ros__parameters']
    names = ['left_leg', 'right_leg', 'hip']
    leg = robot['actuators']['leg']
    robot['actuators'] = {'names': names, **{n: {**leg, 'has_accumulator': False}
                                             for n in names}}
    robot['daq'].update(position_channels=[0, 1, 2], pressure_channels=[3, 4, 5],
                        valve_channels=[0, 1, 2])
    est = {'leg_kind': 'articulated', 'leg_actuators': ['left_leg', 'right_leg'],
           'hip_actuator': 'hip', 'heel_joints': ['left_heel', 'right_heel'],
           'thigh_angle_at_mid_rad': -math.pi / 4,
           'hip_base_point_m': [0.21213, -0.12728], 'hip_rod_point_m': [0.0, 0.06],
           'hip_mid_stroke_length_m': 0.24}
    est.update(estimator)
    doc = {'/**': doc['/**'], 'bbh_estimator': {'ros__parameters': {'use_imu': True,
                                                                       'estimator': est}}}
    return write_params(tmp_path / 'bbh2_like.yaml', doc)


class FakeHw(Node):
    def __init__(self, context):
        super().__init__('fake_hw', context=context)
        qos = ns.lockstep_qos()
        self.states = []
        self.pub = self.create_publisher(HwState, ns.TOPIC_HW_STATE, qos)
        # body pitched nose-up by 0.1 rad (REP-103: rotation about +y by -0.1), still,
        # sampled at period 0 and carried in every HwState as bbh_hw does
        self.imu = Imu()
        self.imu.header.stamp = ns.stamp_from_ns(0)
        self.imu.orientation.y, self.imu.orientation.w = math.sin(-0.05), math.cos(-0.05)
        self.sub = self.create_subscription(HopperState, ns.TOPIC_HOPPER_STATE,
                                            self.states.append, qos)

    def publish(self, k, eps, alpha):
        m = HwState()
        m.period_index = k
        m.header.stamp = ns.stamp_from_ns(k * 1_000_000)
        m.joints.name = ['left_leg', 'right_leg', 'hip', 'left_heel', 'right_heel']
        m.joints.position = [float(eps[0]), float(eps[1]), 0.0, float(alpha[0]),
                             float(alpha[1])]
        for n in ('left_leg', 'right_leg', 'hip'):
            m.pressures.append(FluidPressure(fluid_pressure=60e5))
            m.pressures[-1].header.frame_id = n
        m.imu = [self.imu]
        self.pub.publish(m)


def _spin_until(ex, cond, timeout_s=10.0):
    end = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > end:
            raise AssertionError('timed out waiting for the graph')
        ex.spin_once(timeout_sec=0.05)


def _start(params, domain):
    from bbh_control.estimator_node import EstimatorNode
    ctx = rclpy.Context()
    rclpy.init(args=['--ros-args', '--params-file', str(params)], context=ctx, domain_id=domain)
    try:
        node = EstimatorNode(context=ctx)
    except Exception:
        rclpy.try_shutdown(context=ctx)
        raise
    return ctx, node


def test_estimator_node_answers_each_period_with_hop_events(tmp_path):
    ctx, node = _start(bbh2_like_params(tmp_path), DOMAIN_ESTIMATOR)
    hw = FakeHw(ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    ex.add_node(hw)
    try:
        _spin_until(ex, lambda: hw.pub.get_subscription_count() >= 1
                    and node.state_pub.get_subscription_count() >= 1)
        # lossless bounce: 0.25 m/s at touchdown, stance a half-wave of 5 Hz
        kin = ArticulatedLegKinematics()
        w, v_td = 2 * math.pi * 5.0, 0.25
        cs = G / w ** 2
        amp = math.hypot(cs, v_td / w)
        phi0 = math.asin(cs / amp)
        t_st, t_fl = (math.pi + 2 * phi0) / w, 2 * v_td / G
        tds = [0.1 + i * (t_st + t_fl) for i in range(4)]
        n = int((tds[-1] + t_st + 0.03) / 1e-3)
        ls_true = np.zeros(n)
        for k in range(n):
            t = k * 1e-3
            for td in tds:
                if td <= t < td + t_st:
                    ls_true[k] = 0.5 * (cs + amp * math.sin(w * (t - td) - phi0))
        for k in range(n):
            eps = np.array([1e-3, 1e-3]) * math.sin(2 * math.pi * 2 * k * 1e-3)
            alpha = kin.heel_angle_for_displacement_rad(eps, np.full(2, max(ls_true[k], 0.0)))
            alpha = np.round(alpha / ENCODER_RAD) * ENCODER_RAD
            hw.publish(k, eps, alpha)
            _spin_until(ex, lambda: len(hw.states) == k + 1)
    finally:
        ex.shutdown()
        hw.destroy_node()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    states = hw.states
    assert [s.period_index for s in states] == list(range(n))
    assert list(states[0].leg_names) == ['left_leg', 'right_leg']
    ls = np.array([s.spring_displacement_m[0] for s in states])
    assert np.sqrt(np.mean((ls - ls_true) ** 2)) < 0.3e-3
    assert all(s.body_pitch_rad == pytest.approx(0.1, abs=1e-9) for s in states)
    events = [e for s in states for e in s.events if e.leg == 0]
    td = [e.time_s for e in events if e.kind == 'touchdown']
    lo = [e.time_s for e in events if e.kind == 'lift_off']
    np.testing.assert_allclose(td, tds, atol=5e-3)
    np.testing.assert_allclose(lo, np.array(tds) + t_st, atol=5e-3)
    apex = [e.apex_height_m for e in events if e.kind == 'touchdown'][1:]
    np.testing.assert_allclose(apex, v_td ** 2 / (2 * G), rtol=0.1)
    assert states[-1].hop_count == 4
    assert math.isnan(states[0].last_touchdown_s)
    assert states[-1].last_stance_duration_s == pytest.approx(t_st, abs=5e-3)


def test_estimator_node_rejects_bad_leg_names(tmp_path):
    params = bbh2_like_params(tmp_path, leg_actuators=['left_leg', 'rigth_leg'])
    with pytest.raises(ParamsError, match="estimator.leg_actuators.*'rigth_leg'"):
        _start(params, DOMAIN_ESTIMATOR)
