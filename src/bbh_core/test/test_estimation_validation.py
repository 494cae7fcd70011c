"""Estimator validation harness (bbh_core.analysis.estimation) on an analytic PLANT_API plant."""
import math
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from bbh_core.analysis.estimation import run_and_score
from bbh_core.estimation import HopperEstimator

G = 9.81


class AnalyticHopper:
    """Lossless bouncing hopper following PLANT_API: exact stance sinusoid and ballistic flight.

    The body moves forward at ``vx`` while the toes are planted: the hip
    actuator swings the legs so that the toe stays put (solved through the
    estimator's own leg geometry, which is the truth here).  Drives are
    ignored (the test checks the estimator, not a controller).
    """

    def __init__(self, est, omega=2 * math.pi * 4.0, v_td=0.35, ratio=0.6, vx=0.2,
                 first_td_s=0.1, dt=1e-3):
        self.est, self.w, self.v_td, self.ratio, self.vx, self.dt = est, omega, v_td, ratio, \
            vx, dt
        self.cs = G / omega ** 2
        self.amp = math.hypot(self.cs, v_td / omega)
        self.phi0 = math.asin(self.cs / self.amp)
        self.t_st = (math.pi + 2 * self.phi0) / omega
        self.t_fl = 2 * v_td / G
        self.first = first_td_s
        self.time_s = 0.0
        self.h0 = 0.3                 # body height at touchdown [m]
        self.y_hip = 0.0

    def _phase(self, t):
        if t < self.first:            # falling onto the first touchdown
            tau = t - self.first
            return False, -self.v_td * tau - 0.5 * G * tau * tau, tau
        period = self.t_st + self.t_fl
        tau = (t - self.first) % period
        if tau < self.t_st:
            return True, tau, tau
        tf = tau - self.t_st
        return False, self.v_td * tf - 0.5 * G * tf * tf, tf - self.t_fl

    def snapshot(self):
        t = self.time_s
        stance, a, b = self._phase(t)
        if stance:
            c = self.cs + self.amp * math.sin(self.w * a - self.phi0)
            ls = max(self.ratio * c, 0.0)
            height = self.h0 - c
            # swing the leg so that the toe's x stays at +vx*T_s/2 ... -vx*T_s/2
            alpha = float(self.est.kin.heel_angle_for_displacement_rad(0.0, ls))
            tip = self.est.kin.foot_tip_in_hip_m(0.0, alpha, -math.pi / 4, 1.0, -0.2135, 0.0)[0]
            r, a0 = math.hypot(*tip), math.atan2(tip[1], tip[0])
            x = -self.vx * (a - 0.5 * self.t_st)
            psi = -math.acos(x / r) - a0
            self.y_hip = self.est.hip_crank.length_m(-math.pi / 4 + psi) - 0.24
        else:
            ls, alpha, height = 0.0, 0.0, self.h0 + a
        heel = np.array([alpha, alpha])
        return SimpleNamespace(
            piston_position_m=np.array([0.0, 0.0, self.y_hip]),
            piston_pressure_pa=np.full(3, 60e5), spring_extension_m=np.array([ls, ls]),
            heel_angle_rad=heel, in_contact=np.array([ls > 0.0, ls > 0.0]),
            body_pose=np.array([self.vx * t, height, 0.0]),
            body_velocity=np.array([self.vx, 0.0, 0.0]))

    def step_period(self, volts):
        assert np.all(np.isfinite(volts))
        self.time_s += self.dt


class Hold:
    name = 'hold'

    def update(self, state, t_s):
        return np.zeros(3)


@pytest.fixture
def bbh2_robot(bbh1):
    a = bbh1.actuators[0]
    return replace(bbh1, actuators=tuple(replace(a, name=n, accumulator=None)
                                         for n in ('left_leg', 'right_leg', 'hip')))


def _estimator(robot):
    from test_estimation import bbh2_values
    return HopperEstimator(robot, bbh2_values())


def test_harness_scores_an_analytic_hopper(bbh2_robot):
    est = _estimator(bbh2_robot)
    plant = AnalyticHopper(est)
    score, log = run_and_score(plant, bbh2_robot, est, Hold(), 3.0, settle_s=0.05)
    assert score.meets_targets() == {k: True for k in score.meets_targets()}
    # touchdowns before the last 50 ms (MATCH_WINDOW_S) of the run
    n_hops = int((3.0 - 0.05 - 0.1) // (plant.t_st + plant.t_fl)) + 1
    assert len(score.touchdown_errors_s) == 2 * n_hops          # both legs, every hop
    assert score.missed_events == score.false_events == 0
    assert len(score.apex_relative_errors) == 2 * (n_hops - 1)
    assert len(score.touchdown_velocity_errors_m_s) >= 2 * (n_hops - 1)
    assert score.spring_rms_error_m < 0.1e-3


def test_harness_detects_a_bad_estimator(bbh2_robot):
    """Thresholds far too high: late events and missed hops must show up in the score."""
    from test_estimation import bbh2_values
    est = HopperEstimator(bbh2_robot, bbh2_values(**{'estimator.on_threshold_m': 0.05,
                                                      'estimator.off_threshold_m': 0.02}))
    score, _ = run_and_score(AnalyticHopper(est), bbh2_robot, est, Hold(), 2.0)
    ok = score.meets_targets()
    assert not ok['no_false_or_missed_events']


def test_contact_chatter_is_not_a_phase():
    from bbh_core.analysis.estimation import debounce_contact
    c = np.array([1, 1, 1, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 1, 1, 0, 1, 1, 1, 1, 1, 1, 0],
                 dtype=bool)
    # 1-period contact in flight removed; 1-period gap in the stance filled
    expect = np.array([1, 1, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 1, 1, 1, 1, 1,
                       0], dtype=bool)
    np.testing.assert_array_equal(debounce_contact(c, 2), expect)
    np.testing.assert_array_equal(debounce_contact(c, 1), c)


def test_a_loaded_lift_off_is_scored_against_the_flags_and_the_spring_return():
    """A foot leaving the ground with its spring loaded at L springs back as L cos(w t).

    Against the contact flag, a lift-off dated at the spring's return is late by the
    quarter period pi / (2 w); against the true spring's return it is on time, and the
    score carries L, the true l_s at the flagged lift-off.
    """
    from bbh_core.analysis.estimation import score_log, spring_return_time
    dt, w, loaded_m, t_lo = 1e-3, 2 * math.pi * 40.0, 7e-3, 0.2605
    t = np.arange(0.0, 0.4, dt)
    td = 0.0305
    back = np.cos(np.minimum(w * (t - t_lo), math.pi))
    back = np.where(back > 0.0, back, 0.05 * back)     # the compression stop: 20x stiffer
    spring = np.where(t < t_lo, loaded_m * np.clip((t - td) / 0.01, 0.0, 1.0), loaded_m * back)
    contact = (t >= td) & (t < t_lo)
    t_back = t_lo + math.pi / (2 * w)
    # linear interpolation across the kink at the stop: within half a sample
    assert spring_return_time(t, spring, t_lo) == pytest.approx(t_back, abs=0.5 * dt)
    events = [SimpleNamespace(kind='touchdown', leg=0, time_s=td, apex_height_m=math.nan),
              SimpleNamespace(kind='lift_off', leg=0, time_s=t_back, touchdown_time_s=td,
                              touchdown_velocity_m_s=math.nan)]
    arr = {'time_s': t, 'spring_est_m': spring[:, None], 'spring_true_m': spring[:, None],
           'in_contact': contact[:, None], 'body_height_m': np.zeros_like(t),
           'body_vx_m_s': np.zeros_like(t)}
    score = score_log(arr, events, 0.0)
    # the flag falls at the first sample out of contact (t_lo rounded up to the grid)
    assert score.lift_off_errors_s[0] == pytest.approx(math.pi / (2 * w) - 0.5e-3, abs=1e-9)
    assert abs(score.lift_off_return_errors_s[0]) <= 0.5 * dt
    assert score.lift_off_spring_m[0] == pytest.approx(loaded_m * math.cos(w * 0.5e-3),
                                                       rel=1e-6)
    ok = score.meets_targets()
    assert not ok['events_within_5ms'] and ok['lift_offs_within_5ms_of_spring_return']
    # a spring that never returns has no return time
    assert math.isnan(spring_return_time(t, np.full_like(t, 1e-3), 0.1))
