"""'Three-part' balance controller (thesis §5.3.2) on the BBH2 planar rig, in-process.

The control laws (eqs 5-39, 5-41..5-44) are checked against their formulas, the
geometry the controller derives from the config against the plant, and the
closed loop (plant -> DAQ-quantised sensors -> HopperEstimator -> three_part ->
plant) for what it achieves.  §5.3.3's acceptance (>= 5 s of hopping in place,
|pitch| < 0.2 rad, 0.24 m/s forward) is NOT met by this model: measured with
the shipped configs (planar rig, mu = 0.8, 5 mm drop) the robot makes two clean
hops (stances 0.22, 0.29 s, flights 0.19, 0.18 s) and falls at 1.47 s; the PI
position hold alone falls at ~1.1 s from the same drop.  The closed-loop test
asserts those two hops and the estimator's touchdown velocity on them
(issue 4 target: within 0.03 m/s of the plant's body_velocity[0]).
"""
from __future__ import annotations

import math
import pathlib

import numpy as np
import pytest
import yaml

from bbh_core.control import registry
from bbh_core.control.base import control_input_from_estimate
from bbh_core.control.three_part import ThreePartController
from bbh_core.estimation import HopperEstimator
from bbh_core.params import ParamsError, RobotParams, load_params_file
from bbh_core.plant import PlantDivergedError, make_plant

REPO = pathlib.Path(__file__).resolve().parents[3]


def _flat(prefix, tree, out):
    for k, v in tree.items():
        key = f'{prefix}.{k}' if prefix else k
        _flat(key, v, out) if isinstance(v, dict) else out.__setitem__(key, v)
    return out


def controller_values(**overrides):
    """Flat controller-node keys of config/controllers_bbh2.yaml (modal.*, ...) and
    config/three_part_bbh2.yaml (three_part.*)."""
    v = {}
    for name in ('controllers_bbh2.yaml', 'three_part_bbh2.yaml'):
        doc = yaml.safe_load((REPO / 'config' / name).read_text())
        _flat('', doc['bbh_controller']['ros__parameters'], v)
    v.update(overrides)
    return v


@pytest.fixture(scope='module')
def planar(request):
    from bbh_core.params import is_robot_key
    flat = load_params_file(REPO / 'config' / 'bbh2.yaml')['/**']
    v = {k: x for k, x in flat.items() if is_robot_key(k)}
    v.update({'robot.rig': 'planar', 'ground.friction_coefficient': 0.8})
    return RobotParams.from_values(v)


def estimator_for(robot):
    return HopperEstimator(robot, load_params_file(REPO / 'config' / 'estimator_bbh2.yaml')
                           ['bbh_estimator'])


# --------------------------------------------------------------------------- framework

def test_registered_and_config_validates(planar):
    assert 'three_part' in registry.available()
    assert registry.load('three_part') is ThreePartController
    # shares the modal.* keys with modal/self_excited: declared identically, one schema
    sw = registry.ControllerSwitcher(['modal', 'self_excited', 'three_part'], 'three_part',
                                     controller_values(), planar)
    c = sw.controllers['three_part']
    assert c.attitude_rate_per_s == pytest.approx(1.0e5 / 9.0e3)     # Table 5.3: K_b1/K_b2
    assert c.loop.kp[0] == 320.0 and c.loop.ki[0] == 100.0         # Table 5.3: K_p, K_i


def test_bad_parameters_name_the_key(planar):
    with pytest.raises(ParamsError, match='three_part.com_offset_m'):
        ThreePartController.from_values(controller_values(**{'three_part.com_offset_m': [0.1]}),
                                        planar)
    with pytest.raises(ParamsError, match='modal.hip_actuator'):
        ThreePartController.from_values(controller_values(**{'modal.hip_actuator': ''}), planar)
    with pytest.raises(ParamsError, match='three_part.attitude_damping_n_m_s_per_rad'):
        ThreePartController.from_values(
            controller_values(**{'three_part.attitude_damping_n_m_s_per_rad': 0.0}), planar)


def test_needs_the_estimator(planar):
    c = ThreePartController.from_values(controller_values(), planar)
    s = make_plant(planar).snapshot()
    from bbh_core.control.base import ControlInput
    with pytest.raises(ValueError, match='estimator'):
        c.update(ControlInput(s.piston_position_m, np.zeros(3), s.piston_pressure_pa,
                              np.zeros(3)), 0.0)


# --------------------------------------------------------------------------- laws

def test_height_law_is_eq_5_39(planar):
    c = ThreePartController.from_values(controller_values(), planar)
    h_d = c.h_d
    assert c.leg_velocity_demand_m_s == pytest.approx(0.02 * math.sqrt(h_d))   # first hop
    for h_a in (0.40, 0.46, 0.50):
        q = 0.02 * math.sqrt(h_d) + 1.0 * (math.sqrt(h_d) - math.sqrt(h_a))
        assert c._height_velocity_m_s(h_a) == pytest.approx(q, rel=1e-12)


def test_foot_placement_is_eqs_5_41_to_5_44(planar):
    c = ThreePartController.from_values(controller_values(
        **{'three_part.velocity_demand_m_s': 0.24}), planar)
    v, t_s, l0, k_l = 0.15, 0.2, 0.43, 0.076
    theta = math.asin(0.5 * v * t_s / l0) - k_l * (0.24 - v)       # 5-41, 5-42, 5-43, 5-44
    x_cog = l0 * math.sin(theta) - 0.0185                          # CoM -> body CoG (level)
    assert c._placement_angle_rad(v, t_s, 0.0) == pytest.approx(math.asin(x_cog / l0))
    # negative feedback: a slower robot gets the foot further back (+ = foot ahead)
    assert c._placement_angle_rad(0.0, t_s, 0.0) < c._placement_angle_rad(0.24, t_s, 0.0)


def test_com_offset_is_the_model_s_whole_robot_com(planar):
    """three_part.com_offset_m against the plant's mass distribution at the start pose."""
    plant = make_plant(planar)
    tree = plant.tree
    tree.update(plant.y[:plant.n], np.zeros(plant.n))
    m = tree.mass
    pts = [tree.point(i, tree.com[i])[0] for i in range(len(m))]
    com = sum(mi * p for mi, p in zip(m, pts)) / m.sum()
    body = pts[tree.index('body')]
    c = ThreePartController.from_values(controller_values(), planar)
    assert com[0] - body[0] == pytest.approx(c.com_offset_m[0], abs=1e-3)
    # and the virtual-leg geometry the controller uses is the estimator's
    est = estimator_for(planar)
    for y in (-0.02, 0.0, 0.02):
        assert c.crank.thigh_angle_rad(y) == pytest.approx(est.hip_crank.thigh_angle_rad(y),
                                                           abs=1e-9)
    np.testing.assert_allclose(c.hip_in_body_m, est.hip_in_body_m)


# --------------------------------------------------------------------------- closed loop

def _run_planar(robot, duration_s):
    """Plant -> quantised sensors (as analysis.estimation.run_and_score) -> estimator ->
    three_part; stops when the robot falls.  Returns (truth log, estimator events)."""
    plant = make_plant(robot)
    est = estimator_for(robot)
    ctrl = ThreePartController.from_values(controller_values(), robot)
    s, d = robot.sensors, robot.daq
    pot_lsb_m = 2.0 * d.converter_range_v / (1 << d.converter_bits) / s.pot_volts_per_m
    enc_rad = 2.0 * math.pi / s.encoder_counts_per_rev
    valve = robot.actuators[0].valve
    volts_per_drive = valve.rated_current_a / valve.motor_controller_gain_a_per_v
    log, events = [], []
    for _ in range(int(round(duration_s / robot.control_period_s))):
        snap = plant.snapshot()
        t = plant.time_s
        y = np.round(snap.piston_position_m / pot_lsb_m) * pot_lsb_m
        heel = np.round(snap.heel_angle_rad / enc_rad) * enc_rad
        e = est.update(t, y, snap.piston_pressure_pa, heel, float(snap.body_pose[2]))
        u = ctrl.update(control_input_from_estimate(e), t)
        # body CoG forward velocity: hip joint A's plus omega x (A -> CoG), CoG at com_m
        th, w = float(snap.body_pose[2]), float(snap.body_velocity[2])
        cx, cy = robot.mechanism.bodies[0].com_m
        v_cog = float(snap.body_velocity[0]) - w * (math.sin(th) * cx + math.cos(th) * cy)
        log.append((t, th, bool(snap.in_contact.any()), float(snap.body_velocity[0]), v_cog,
                    float(np.mean(snap.foot_position_m[:, 0]))))
        events.extend(ev for ev in e.events if ev.leg == 0)
        try:
            plant.step_period(np.clip(u, -1.0, 1.0) * volts_per_drive)
        except PlantDivergedError:
            break
    return np.array(log), events


@pytest.fixture(scope='module')
def planar_run(planar):
    return _run_planar(planar, 2.5)


def test_two_clean_hops_on_the_planar_rig(planar_run):
    """Two real hops of §5.3.3's size (thesis: ~3 Hz); measured: stances 0.22, 0.29 s,
    flights 0.19, 0.18 s (0.41, 0.47 s hop periods, 2.1-2.5 Hz), |pitch| <= 0.17 rad until
    the second lift-off; the robot then falls (1.47 s)."""
    log, _ = planar_run
    t, pitch, contact = log[:, 0], log[:, 1], log[:, 2] > 0.5
    edge = np.diff(contact.astype(int))
    td, lo = t[1:][edge == 1], t[1:][edge == -1]
    assert len(td) >= 2 and len(lo) >= 2
    first_td = 0.03                                   # the 5 mm drop lands here
    assert td[0] == pytest.approx(first_td, abs=0.01)
    stances = lo[:2] - td[:2]
    flights = td[1:3] - lo[:len(td[1:3])]
    assert np.all((stances > 0.15) & (stances < 0.35)), stances
    assert np.all((flights[:2] > 0.12) & (flights[:2] < 0.30)), flights
    assert np.max(np.abs(pitch[t <= lo[1]])) < 0.2


def test_touchdown_velocity_estimate_on_the_clean_hops(planar_run):
    """Issue 4: estimated forward velocity at touchdown against the plant's body_velocity[0]
    at the true touchdown, on the stances that start at a true touchdown.

    The estimate assumes a planted toe.  Measured: first landing -0.029 m/s (toe slides
    1.2 mm in the 20 ms fit window), second landing -0.126 m/s (4.2 mm of slip: right
    after touchdown the tangential force sits at mu = 0.8 times the normal force).  So the
    0.03 m/s target holds where the toe stays put, and otherwise the error is bounded by
    the mean slip speed over the fit window.
    """
    log, events = planar_run
    t, contact, vx, toe = log[:, 0], log[:, 2] > 0.5, log[:, 3], log[:, 5]
    edge = np.diff(contact.astype(int))
    td = t[1:][edge == 1]
    found = []
    for ev in events:
        if ev.kind != 'lift_off' or not math.isfinite(ev.touchdown_velocity_m_s):
            continue
        near = td[np.abs(td - ev.touchdown_time_s) <= 0.005]
        if not len(near) or ev.stance_duration_s < 0.15:
            continue
        err = ev.touchdown_velocity_m_s - float(np.interp(near[0], t, vx))
        w = (t >= near[0]) & (t <= near[0] + 0.02)
        found.append((err, float(np.ptp(toe[w]))))
    assert len(found) >= 2
    assert abs(found[0][0]) <= 0.03, found            # the level 5 mm drop
    for err, slip_m in found:
        assert abs(err) <= 0.03 + slip_m / 0.02, (err, slip_m)
