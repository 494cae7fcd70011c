"""Estimator: BBH2 leg kinematics (eqs 4-1..4-4), contact phases, hop events on synthetic hops."""
import math
from dataclasses import replace

import numpy as np
import pytest

from bbh_core.estimation import (ArticulatedLegGeometry, ArticulatedLegKinematics,
                                 HopperEstimator, LegPhaseDetector, actuator_force_n,
                                 heel_reference_angle_rad, knee_angle_rad, pitch_from_quaternion)
from bbh_core.params import ParamsError

KIN = ArticulatedLegKinematics()
G = 9.81
DT = 1e-3
ENCODER_RAD = 2 * math.pi / 8000          # §3.1.3.2: 8000 counts/rev
POT_M = 20.0 / 65536 / 50.0               # Table 3.10 16-bit ±10 V, Table 3.6 50 V/m


# ----------------------------------------------------------------------------- kinematics

def test_reference_pose_thesis_geometry():
    g = ArticulatedLegGeometry()
    assert (g.crank_m, g.thigh_m, g.spring_arm_m, g.shank_m) == (0.030, 0.240, 0.075, 0.150)
    # ABCD is a rectangle at mid-stroke: the knee angle of eq 4-1 is 90 deg
    assert float(knee_angle_rad(g, 0.0)) == pytest.approx(math.pi / 2, abs=1e-12)
    # the derived encoder reference angle angle BE'H: foot ⟂ shank in the reference pose
    assert heel_reference_angle_rad(g) == pytest.approx(math.pi / 2, abs=1e-12)
    assert float(KIN.spring_displacement_m(0.0, 0.0)) == pytest.approx(0.0, abs=1e-12)


def test_small_signal_slopes():
    h = 1e-7
    d_eps = (KIN.spring_displacement_m(h, 0.0) - KIN.spring_displacement_m(-h, 0.0)) / (2 * h)
    d_alpha = (KIN.spring_displacement_m(0.0, h) - KIN.spring_displacement_m(0.0, -h)) / (2 * h)
    assert d_eps == pytest.approx(0.075 / 0.030, rel=1e-6)      # l_BG / l_BC = 2.5 mm/mm
    assert d_alpha == pytest.approx(0.075, rel=1e-6)            # l_EF = 75 mm/rad


@pytest.mark.parametrize('bend', [1.0, -1.0])
@pytest.mark.parametrize('thigh_angle', [0.0, -0.8, 2.0])
def test_equations_match_cartesian_construction(bend, thigh_angle):
    """Eqs 4-1..4-4 against |F'G| from independently constructed points, over the reach."""
    lo, hi = KIN.g.actuator_reach_m()
    for eps in np.linspace(0.9 * lo, 0.9 * hi, 9):
        for alpha in np.linspace(-0.5, 0.5, 9):
            pts = KIN.points_m(eps, alpha, thigh_angle, bend)
            assert np.linalg.norm(pts['D'] - pts['C']) == pytest.approx(0.240 + eps, abs=1e-12)
            assert np.linalg.norm(pts['B'] - pts['C']) == pytest.approx(0.030, abs=1e-12)
            assert np.linalg.norm(pts['E'] - pts['F']) == pytest.approx(0.075, abs=1e-12)
            cart = np.linalg.norm(pts['F'] - pts['G']) - 0.150
            assert float(KIN.spring_displacement_m(eps, alpha)) == pytest.approx(cart, abs=1e-12)
            tip = KIN.foot_tip_in_hip_m(eps, alpha, thigh_angle, bend, 0.075, 0.0)[0]
            np.testing.assert_allclose(tip, pts['F'], atol=1e-12)
            # the scalar 1 kHz path gives the same spring displacement and foot point
            ls_fast, fx, fy = KIN.leg_state(eps, alpha, thigh_angle, bend, 0.075, 0.0)
            assert ls_fast == pytest.approx(cart, abs=1e-12)
            np.testing.assert_allclose([fx, fy], pts['F'], atol=1e-12)


def test_round_trip_heel_angle():
    eps = np.linspace(-0.02, 0.02, 21)
    alpha = np.linspace(-0.3, 0.6, 21)
    ls = KIN.spring_displacement_m(eps, alpha)
    back = KIN.heel_angle_for_displacement_rad(eps, ls)
    np.testing.assert_allclose(back, alpha, atol=1e-9)
    np.testing.assert_allclose(KIN.spring_displacement_m(eps, back), ls, atol=1e-12)


def test_geometry_rejects_bad_lengths():
    with pytest.raises(ValueError, match='crank_m'):
        ArticulatedLegGeometry(crank_m=0.0)


def test_actuator_force_paper3_eq17(bbh1):
    a = bbh1.actuators[0]
    # zero force at P_p = P_s A_a / A_p, the regenerative circuit's balance
    p_u = bbh1.supply_pressure_pa * a.annulus_area_m2 / a.piston_area_m2
    assert float(actuator_force_n(p_u, a.piston_area_m2, bbh1.supply_pressure_pa,
                                  a.annulus_area_m2)) == pytest.approx(0.0, abs=1e-9)
    # 100 bar: 1e7 * 1.13e-4 - 1.6e7 * 0.63e-4 = 1130 - 1008 = 122 N
    assert float(actuator_force_n(100e5, a.piston_area_m2, bbh1.supply_pressure_pa,
                                  a.annulus_area_m2)) == pytest.approx(122.0, rel=1e-9)


def test_bbh1_gas_spring_stiffness_matches_accumulator_elastance(bbh1):
    """dF/dl_s at P_m equals A_p^2 E_c with E_c = n P_m / V_m (eq 3-9, Paper 1 Table 3)."""
    est = HopperEstimator(bbh1, {'estimator.leg_kind': 'telescopic',
                                 'estimator.leg_actuators': ['leg']})
    a = bbh1.actuators[0]
    acc = a.accumulator
    pm = acc.mean_working_pressure_pa
    p_u = bbh1.supply_pressure_pa * a.annulus_area_m2 / a.piston_area_m2
    y = np.zeros(1)
    assert est.spring_displacement_m(y, np.array([p_u]), None)[0] == pytest.approx(0.0,
                                                                                     abs=1e-15)
    dp = 1e3
    dl = (est.spring_displacement_m(y, np.array([pm + dp]), None)
          - est.spring_displacement_m(y, np.array([pm - dp]), None))[0]
    stiffness = a.piston_area_m2 * 2 * dp / dl
    e_c = acc.adiabatic_index * pm / acc.mean_gas_volume_m3
    assert stiffness == pytest.approx(a.piston_area_m2 ** 2 * e_c, rel=1e-4)


def test_hip_crank_round_trip_and_lever():
    from bbh_core.estimation.kinematics import HipCrank
    phi0 = -math.pi / 4
    base = [0.24 * math.cos(phi0) - 0.06 * math.sin(phi0),
            0.24 * math.sin(phi0) + 0.06 * math.cos(phi0)]
    crank = HipCrank(base, [0.0, 0.06], 0.24, phi0)
    assert abs(crank.mid_error_m) < 1e-5
    # cylinder perpendicular to the 60 mm crank at mid-stroke: 1/0.06 rad per m
    h = 1e-6
    assert (crank.thigh_angle_rad(h) - crank.thigh_angle_rad(-h)) / (2 * h) == \
        pytest.approx(1 / 0.06, rel=1e-3)
    for y in np.linspace(-0.035, 0.035, 15):
        phi = crank.thigh_angle_rad(y)
        assert crank.length_m(phi) - 0.24 == pytest.approx(y, abs=1e-10)
    # 35 mm of stroke turns the thigh by about asin(35/60) (crank perpendicular at mid)
    assert crank.thigh_angle_rad(0.035) - phi0 == pytest.approx(math.asin(0.035 / 0.06),
                                                                 rel=0.1)


def test_pitch_from_quaternion():
    # rotation about +y (REP-103: y left) by +0.2 rad pitches the nose down
    q = (0.0, math.sin(0.1), 0.0, math.cos(0.1))
    assert pitch_from_quaternion(*q) == pytest.approx(-0.2, abs=1e-12)
    assert pitch_from_quaternion(0.0, 0.0, math.sin(0.4), math.cos(0.4)) == \
        pytest.approx(0.0, abs=1e-12)     # yaw only


# ----------------------------------------------------------------------------- synthetic hops

def bouncing_mass(duration_s, omega_rad_s=2 * math.pi * 4.0, v_td=0.35, ratio=0.6,
                  first_td_s=0.15):
    """Mass on a massless spring leg, no losses: exact stance sinusoid + ballistic flight.

    Returns time [s], foot-spring compression mapped to l_s = ratio * c [m]
    and the true touchdown / lift-off times.  Stance: c'' = g - w^2 c, c(0) = 0,
    c'(0) = v_td.  Flight time 2 v_td / g, apex v_td^2 / (2 g).
    """
    cs = G / omega_rad_s ** 2
    amp = math.hypot(cs, v_td / omega_rad_s)
    phi0 = math.asin(cs / amp)
    t_stance = (math.pi + 2 * phi0) / omega_rad_s
    t_flight = 2 * v_td / G
    t = np.arange(int(round(duration_s / DT))) * DT
    ls = np.zeros_like(t)
    tds, los = [], []
    td = first_td_s
    while td < duration_s:
        tds.append(td)
        los.append(td + t_stance)
        m = (t >= td) & (t < td + t_stance)
        ls[m] = ratio * (cs + amp * np.sin(omega_rad_s * (t[m] - td) - phi0))
        td += t_stance + t_flight
    ls = np.maximum(ls, 0.0)
    return t, ls, np.array(tds), np.array(los), t_stance, t_flight


def bbh2_values(**over):
    v = {'estimator.leg_kind': 'articulated',
         'estimator.leg_actuators': ['left_leg', 'right_leg'],
         'estimator.hip_actuator': 'hip',
         'estimator.heel_joints': ['left_heel', 'right_heel'],
         'estimator.hip_position_in_body_m': [0.0, 0.0],
         'estimator.thigh_angle_at_mid_rad': -math.pi / 4,
         # hip crank: 60 mm pin on the thigh, cylinder along the thigh at mid-stroke
         'estimator.hip_base_point_m': [0.21213, -0.12728],    # config/bbh2.yaml (mech)
         'estimator.hip_rod_point_m': [0.0, 0.06],
         'estimator.foot_tip_along_foot_m': -0.2135,                 # config/bbh2.yaml toe
         'estimator.hip_mid_stroke_length_m': 0.24}
    v.update(over)
    return v


@pytest.fixture
def bbh2_robot(bbh1):
    """The bbh1 robot record with the three BBH2 actuator names (hydraulics are irrelevant here)."""
    a = bbh1.actuators[0]
    acts = tuple(replace(a, name=n, accumulator=None)
                 for n in ('left_leg', 'right_leg', 'hip'))
    return replace(bbh1, actuators=acts)


def run_estimator(est, t, eps, alpha, hip=None, pressure=60e5, pitch=None):
    out = []
    n = len(t)
    hip = np.zeros(n) if hip is None else hip
    for k in range(n):
        y = np.array([eps[k, 0], eps[k, 1], hip[k]])
        out.append(est.update(t[k], y, np.full(3, pressure), alpha[k],
                              0.0 if pitch is None else pitch[k]))
    return out


def synth_bbh2(t, ls, seed=0):
    """Quantised pot and encoder readings that reproduce l_s with the actuators moving."""
    rng = np.random.default_rng(seed)
    eps = np.stack([2e-3 * np.sin(2 * math.pi * 3.0 * t),
                    2e-3 * np.sin(2 * math.pi * 3.0 * t + 0.3)], axis=1)
    ls2 = np.stack([ls, ls], axis=1)
    alpha = KIN.heel_angle_for_displacement_rad(eps, ls2)
    eps_q = np.round((eps + rng.normal(0, 2 * POT_M, eps.shape)) / POT_M) * POT_M
    alpha_q = np.round(alpha / ENCODER_RAD) * ENCODER_RAD
    return eps_q, alpha_q


def test_spring_displacement_accuracy_under_sensor_quantisation(bbh2_robot):
    t, ls, *_ = bouncing_mass(3.0)
    eps, alpha = synth_bbh2(t, ls)
    est = HopperEstimator(bbh2_robot, bbh2_values())
    out = run_estimator(est, t, eps, alpha)
    ls_hat = np.array([e.spring_displacement_m for e in out])
    rms = float(np.sqrt(np.mean((ls_hat - ls[:, None]) ** 2)))
    assert rms < 0.3e-3                 # validation target l_s RMS < 0.3 mm
    assert rms < 0.1e-3                 # quantisation alone: ~0.06 mm per count
    assert out[0].average_position_m == pytest.approx(np.mean(eps[0, :2]))


def test_touchdown_and_lift_off_within_5ms_no_false_events(bbh2_robot):
    t, ls, tds, los, t_stance, t_flight = bouncing_mass(4.0)
    eps, alpha = synth_bbh2(t, ls, seed=1)
    est = HopperEstimator(bbh2_robot, bbh2_values())
    out = run_estimator(est, t, eps, alpha)
    for leg in range(2):
        evs = [e for o in out for e in o.events if e.leg == leg]
        td = np.array([e.time_s for e in evs if e.kind == 'touchdown'])
        lo = np.array([e.time_s for e in evs if e.kind == 'lift_off'])
        n_lo = np.count_nonzero(los < t[-1] - 0.01)
        assert len(td) == len(tds) and len(lo) == n_lo       # no false or missed events
        assert np.max(np.abs(td - tds)) < 5e-3
        assert np.max(np.abs(lo - los[:n_lo])) < 5e-3
        # hop figures: stance duration, flight time and ballistic apex height
        stance = [e.stance_duration_s for e in evs if e.kind == 'lift_off']
        np.testing.assert_allclose(stance, t_stance, atol=5e-3)
        apex = [e.apex_height_m for e in evs if e.kind == 'touchdown'][1:]
        np.testing.assert_allclose(apex, 0.35 ** 2 / (2 * G), rtol=0.10)
        ft = [e.flight_time_s for e in evs if e.kind == 'touchdown'][1:]
        np.testing.assert_allclose(ft, t_flight, atol=5e-3)
    # stance flags agree with the truth except within 5 ms of an event
    stance_true = ls > 0
    flags = np.array([o.stance[0] for o in out])
    edges = np.concatenate([tds, los])
    near = np.min(np.abs(t[:, None] - edges[None, :]), axis=1) < 5e-3
    assert np.all(flags[~near] == stance_true[~near])
    assert out[-1].hop_count == len([x for x in los if x < t[-1] - 0.01])


def test_no_events_from_flight_noise_and_impact_chatter():
    det = LegPhaseDetector(0, on_threshold_m=1e-3, off_threshold_m=0.3e-3, min_phase_s=0.02,
                           velocity_window_s=0.02, gravity_m_s2=G)
    rng = np.random.default_rng(3)
    events = []
    # 1 s of flight with +-2 encoder counts of noise (0.12 mm), then a chattering touchdown
    for k in range(1000):
        ev = det.update(k * DT, abs(rng.normal(0.0, 0.06e-3)))
        events += [ev] if ev else []
    assert events == []
    chatter = [1.5e-3, 0.1e-3, 1.2e-3, 0.2e-3, 2e-3, 3e-3, 4e-3]
    for i, x in enumerate(chatter):
        ev = det.update(1.0 + i * DT, x)
        events += [ev] if ev else []
    assert [e.kind for e in events] == ['touchdown']
    assert events[0].time_s == pytest.approx(1.0, abs=2e-3)


def test_event_times_interpolated_when_the_band_is_skipped():
    """A jump through [off, on] within one period: the off-level crossing is interpolated."""
    det = LegPhaseDetector(0, on_threshold_m=1e-3, off_threshold_m=0.3e-3, min_phase_s=0.0,
                           velocity_window_s=0.02, gravity_m_s2=G)
    det.update(0.000, 0.0)
    ev = det.update(0.001, 2.0e-3)              # 0 -> 2 mm: crosses 0.3 mm at 0.15 ms
    assert ev.kind == 'touchdown' and ev.time_s == pytest.approx(0.00015, abs=1e-9)
    det.update(0.002, 2.0e-3)
    ev = det.update(0.003, 0.0)                 # 2 -> 0 mm: crosses 0.3 mm at 2.85 ms
    assert ev.kind == 'lift_off' and ev.time_s == pytest.approx(0.00285, abs=1e-9)
    assert ev.stance_duration_s == pytest.approx(0.0027, abs=1e-9)


def test_detector_refuses_more_samples_than_its_buffers_hold():
    """Every sample within history_s is kept: a full buffer is an error, never a dropped sample."""
    det = LegPhaseDetector(0, on_threshold_m=1e-3, off_threshold_m=0.3e-3, min_phase_s=0.0,
                           velocity_window_s=0.02, gravity_m_s2=G, history_s=0.1, capacity=50)
    for k in range(50):                          # 50 samples 1 ms apart: all within 0.1 s
        det.update(k * DT, 0.0)
    with pytest.raises(ValueError, match='more than 50 samples within history_s = 0.1 s'):
        det.update(50 * DT, 0.0)
    det = LegPhaseDetector(0, on_threshold_m=1e-3, off_threshold_m=0.3e-3, min_phase_s=0.0,
                           velocity_window_s=0.02, gravity_m_s2=G, history_s=0.1, capacity=50)
    for k in range(500):                         # at 2.5 ms only 41 are ever within 0.1 s
        det.update(k * 2.5e-3, 0.0)


def test_estimator_legs_are_the_leg_phase_detectors(bbh2_robot):
    """The estimator's compiled period steps each leg exactly as a LegPhaseDetector does."""
    t, ls, *_ = bouncing_mass(2.0)
    eps, alpha = synth_bbh2(t, ls, seed=2)
    est = HopperEstimator(bbh2_robot, bbh2_values())
    out = run_estimator(est, t, eps, alpha)
    dets = [LegPhaseDetector(i, 1.0e-3, 0.3e-3, 0.02, 0.02, bbh2_robot.rig.gravity_m_s2)
            for i in range(2)]
    n_events = 0
    for o in out:
        for i, d in enumerate(dets):
            ev = d.update(o.time_s, float(o.spring_displacement_m[i]),
                          float(o.foot_position_m[i, 0]))
            mine = [e for e in o.events if e.leg == i]
            assert repr(mine) == repr([ev] if ev else [])     # repr: exact floats, NaN == NaN
            n_events += ev is not None
            assert o.stance[i] == d.stance
        assert o.hop_count == min(d.hops for d in dets)
    assert n_events > 20


def test_estimator_reset_repeats_the_run_exactly(bbh2_robot):
    """All of the estimator's state is explicit: after reset() the same input gives the same
    estimates, bit for bit (filters, phases, event history)."""
    t, ls, *_ = bouncing_mass(1.0)
    eps, alpha = synth_bbh2(t, ls, seed=4)
    est = HopperEstimator(bbh2_robot, bbh2_values())
    first = run_estimator(est, t, eps, alpha)
    est.reset()
    again = run_estimator(est, t, eps, alpha)
    assert sum(len(o.events) for o in first) > 5
    for a, b in zip(first, again):
        assert repr(a.events) == repr(b.events) and a.hop_count == b.hop_count
        for f in ('piston_velocity_m_s', 'spring_velocity_m_s', 'foot_position_m', 'stance'):
            assert np.array_equal(getattr(a, f), getattr(b, f))
        assert repr(a.last_touchdown_velocity_m_s) == repr(b.last_touchdown_velocity_m_s)


def test_forward_velocity_at_touchdown(bbh2_robot):
    """Planar hop: the body moves at v while the foot stays planted; the hip swings the leg."""
    v_fwd = 0.24                                   # §5.3.2, Fig 5.19: 0.24 m/s forward
    t, ls, tds, los, *_ = bouncing_mass(2.0)
    eps = np.zeros((len(t), 2))
    ls2 = np.stack([ls, ls], axis=1)
    alpha = KIN.heel_angle_for_displacement_rad(eps, ls2)
    values = bbh2_values()
    est = HopperEstimator(bbh2_robot, values)
    hip = np.zeros(len(t))
    for td, lo in zip(tds, los):
        m = (t >= td) & (t < lo)
        for k in np.flatnonzero(m):
            # hip rotation psi keeps the tip's x at x0 - v (t - t_mid)
            f0 = est.kin.foot_tip_in_hip_m(0.0, alpha[k, 0], -math.pi / 4, 1.0, -0.2135, 0.0)[0]
            r, a0 = math.hypot(*f0), math.atan2(f0[1], f0[0])
            x = -v_fwd * (t[k] - 0.5 * (td + lo))
            psi = -math.acos(x / r) - a0
            hip[k] = est.hip_crank.length_m(-math.pi / 4 + psi) - 0.24
    # sensors: 16-bit pot on the hip actuator, 8000-count heel encoders
    rng = np.random.default_rng(5)
    hip = np.round((hip + rng.normal(0, 2 * POT_M, hip.shape)) / POT_M) * POT_M
    alpha = np.round(alpha / ENCODER_RAD) * ENCODER_RAD
    out = run_estimator(est, t, eps, alpha, hip=hip)
    lifts = [e for o in out for e in o.events if e.kind == 'lift_off' and e.leg == 0]
    assert len(lifts) >= 2
    for e in lifts:
        assert e.touchdown_velocity_m_s == pytest.approx(v_fwd, abs=0.03)
    # the virtual leg: CoG (here at the hip) to the toe, angle from the downward vertical
    mid = out[int(0.5 * (tds[0] + los[0]) / DT)]
    assert mid.virtual_leg_angle_rad == pytest.approx(0.0, abs=0.01)   # toe below the CoG
    early = out[int(tds[0] / DT) + 3]
    assert early.virtual_leg_angle_rad > 0.02          # foot ahead of the CoG at touchdown
    toe = mid.foot_position_m[0]
    assert mid.virtual_leg_length_m == pytest.approx(math.hypot(*toe), rel=1e-12)


def test_estimator_rejects_bad_configuration(bbh2_robot):
    with pytest.raises(ParamsError, match='leg_actuators.*nope.*left_leg, right_leg, hip'):
        HopperEstimator(bbh2_robot, bbh2_values(**{'estimator.leg_actuators': ['nope']}))
    with pytest.raises(ParamsError, match='heel_joints'):
        HopperEstimator(bbh2_robot, bbh2_values(**{'estimator.heel_joints': ['x']}))
    with pytest.raises(ParamsError, match='off_threshold_m'):
        HopperEstimator(bbh2_robot, bbh2_values(**{'estimator.off_threshold_m': 2e-3}))
    with pytest.raises(ParamsError, match='telescopic legs need an accumulator'):
        HopperEstimator(bbh2_robot, bbh2_values(**{'estimator.leg_kind': 'telescopic'}))
    with pytest.raises(ParamsError, match=r'hip_mid_stroke_length_m.*0\.2400 m apart'):
        HopperEstimator(bbh2_robot, bbh2_values(**{'estimator.hip_mid_stroke_length_m': 0.25}))
    est = HopperEstimator(bbh2_robot, bbh2_values())
    with pytest.raises(ValueError, match='non-finite'):
        est.update(0.0, np.array([0.0, math.nan, 0.0]), np.zeros(3), np.zeros(2))
    with pytest.raises(ValueError, match='heel'):
        est.update(0.0, np.zeros(3), np.zeros(3), None)


def test_bbh2_estimator_config_fragment(bbh2_robot):
    """config/estimator_bbh2.yaml: every value sourced, accepted, and the toe below the CoG."""
    import pathlib
    import re
    from bbh_core.params import load_params_file
    path = pathlib.Path(__file__).resolve().parents[3] / 'config' / 'estimator_bbh2.yaml'
    section = path.read_text().split('\nbbh_controller:')[0].split('estimator:\n', 1)[1]
    for line in section.splitlines():
        m = re.match(r'^\s+([a-z_0-9]+):\s+(\S.*)$', line)
        if m:
            assert re.search(r'Table|eq |§|Paper|Fig|estimate', m.group(2).split('#', 1)[1]), line
    values = load_params_file(path)['bbh_estimator']
    est = HopperEstimator(bbh2_robot, {k: v for k, v in values.items()
                                       if k.startswith('estimator.')})
    assert est.heel_joints == ('left_ankle', 'right_ankle')
    # §4.1: 45 deg hip, mid-stroke, spring unloaded: the toe relative to the body CoG is where
    # the simulator's multibody model puts it (same config/bbh2.yaml geometry)
    from bbh_core.params import load_robot
    from bbh_core.plant import make_plant
    robot = load_robot(path.parent / 'bbh2.yaml')
    truth = make_plant(robot).snapshot()
    body = next(b for b in robot.mechanism.bodies if b.name == 'body')
    cog = truth.body_pose[:2] + np.asarray(body.com_m)      # body upright at the start
    e = est.update(0.0, np.zeros(3), np.full(3, 60e5), np.zeros(2))
    assert e.foot_position_m[0] == pytest.approx(truth.foot_position_m[0] - cog, abs=1e-3)
    # §5.3.2 gives a nominal 0.4 m virtual leg; this geometry stands at 0.43 m
    assert e.virtual_leg_length_m == pytest.approx(
        float(np.hypot(*(truth.foot_position_m[0] - cog))), abs=1e-3)
    assert e.spring_displacement_m == pytest.approx([0.0, 0.0], abs=1e-12)


def _lift_off(trace_m, knee_window_s, dt=DT):
    """The lift-off event of a stance sampled every dt from t = 0 (trace (n,) [m])."""
    det = LegPhaseDetector(0, on_threshold_m=3e-3, off_threshold_m=0.5e-3, min_phase_s=0.02,
                           velocity_window_s=0.02, gravity_m_s2=G, knee_window_s=knee_window_s)
    events = [ev for k, x in enumerate(trace_m) if (ev := det.update(k * dt, float(x)))]
    assert [e.kind for e in events] == ['touchdown', 'lift_off']
    return events[1]


def test_lift_off_of_a_springing_back_foot_is_dated_at_its_knee():
    """The toe leaves the ground loaded (7.3 mm); the free foot springs back in a quarter
    period of 6 ms (w = 262 rad/s), the fall of the full BBH2 model at 0.24 m/s.  The zero
    crossing dates the lift-off that late.  The knee is where the band's line (the
    cosine's tangent at l_s = 0, slope -L w) reaches the plateau L: 1/w before the zero,
    so (pi/2 - 1)/w = 2.2 ms after the true lift-off for a cosine.  (The model's fall is
    steeper than a cosine, as it overshoots l_s = 0: 0.6 ms there.)"""
    t = np.arange(0.0, 0.12, DT)
    t_lo, w = 0.0605, math.pi / 2 / 0.006
    stance = np.clip(1.5 * t / 0.01, 0.0, 1.0) * 8e-3 - 0.07 * np.clip(t - 0.01, 0.0, None)
    level = 8e-3 - 0.07 * (t_lo - 0.01)
    free = level * np.cos(np.clip(w * (t - t_lo), 0.0, math.pi / 2))
    ls = np.where(t < t_lo, stance, free)
    late = _lift_off(ls, 0.0)
    knee = _lift_off(ls, 0.012)
    assert late.time_s - t_lo == pytest.approx(0.006, abs=1e-3)   # at l_s = 0
    assert 0.0 <= knee.time_s - t_lo <= (math.pi / 2 - 1.0) / w + 0.5e-3
    assert knee.detected_time_s == late.detected_time_s           # the decision is not moved
    assert knee.stance_duration_s == pytest.approx(late.stance_duration_s - (late.time_s
                                                                              - knee.time_s))
    # the knee must lie within the window before l_s = 0: 3 ms finds none
    assert _lift_off(ls, 0.003).time_s == late.time_s


@pytest.mark.parametrize('shape', ['linear', 'decelerating'])
def test_quasi_static_unloading_keeps_the_zero_crossing(shape):
    """A foot loaded until l_s = 0 (a steady or slowing fall) has no knee: the same time."""
    t = np.arange(0.0, 0.12, DT)
    tau = np.clip((t - 0.03) / 0.03, 0.0, 1.0)
    fall = 1.0 - tau if shape == 'linear' else (1.0 - tau) ** 2
    ls = np.where(t < 0.005, 0.0, 8e-3 * fall)
    late, knee = _lift_off(ls, 0.0), _lift_off(ls, 0.012)
    assert knee.time_s == late.time_s
    if shape == 'linear':
        assert knee.time_s == pytest.approx(0.06, abs=1e-6)


def test_knee_window_must_fit_the_history():
    with pytest.raises(ValueError, match=r'knee_window_s \(0\.2\) < history_s \(0\.1\)'):
        LegPhaseDetector(0, on_threshold_m=3e-3, off_threshold_m=0.5e-3, min_phase_s=0.02,
                         velocity_window_s=0.02, gravity_m_s2=G, knee_window_s=0.2)
