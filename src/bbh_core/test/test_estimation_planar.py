"""Issue 4: the estimator's forward velocity at touchdown on the full BBH2 model, planar rig.

BBH2 is dropped from 5 mm with the whole robot moving forward at the speeds of
§5.3.3 / Fig 5.19 (-0.15, -0.08, 0, 0.24 m/s) and the self-excited controller
(Table 5.2, S = 0.03) making it hop.  Sensors are quantised as the DAQ delivers
them (16-bit pot, 8000-count heel encoder).  The estimate (eqs 4-1..4-4 and the
foot kinematics, fitted over the first ``velocity_window_s`` of stance, planted
toe assumed) is compared with the body CoG's true forward velocity at the true
touchdown.  The ground has "sufficient friction at the ground to avoid the robot
foot slipping" (§5.3.2.3): mu = 10.

Only the first landing of each drop is scored.  There is no balance controller
(the §5.3 three-part controller is not on main), so the robot topples within
about 1 s; on its later, pitching landings the toe slips by millimetres in the
fit window and the planted-toe estimate no longer applies.  Measured first
landings: errors -0.029, -0.019, -0.018, -0.005, 0.000 m/s for -0.15, -0.08, 0,
0.08, 0.24 m/s, toe slip < 1 mm in the window.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from bbh_core.control.base import control_input_from_estimate
from bbh_core.control.self_excited import SelfExcitedController
from bbh_core.estimation import HopperEstimator
from bbh_core.params import ParamsError, RobotParams, node_params
from bbh_core.plant import PlantDivergedError, make_plant

from conftest import REPO
from test_controllers_bbh2 import config_values

ESTIMATOR = REPO / 'config' / 'estimator_bbh2.yaml'
SPEEDS_M_S = (-0.15, -0.08, 0.0, 0.08, 0.24)       # §5.3.3: -0.15, -0.08, 0.24 m/s; plus 0, 0.08
NO_SLIP_MU = 10.0                                   # §5.3.2.3: no foot slip assumed


def _planar(bbh2_values, vx0):
    v = dict(bbh2_values)
    v.update({'robot.rig': 'planar', 'ground.friction_coefficient': NO_SLIP_MU,
              'rig.initial_forward_velocity_m_s': vx0})
    return RobotParams.from_values(v)


def _first_landing(robot):
    """(estimated touchdown velocity, true CoG velocity at touchdown, |t_td est - true| [s],
    toe slip in the fit window [m]) of the first scored landing."""
    plant = make_plant(robot)
    values = {k: x for k, x in node_params(ESTIMATOR, 'bbh_estimator').items()
              if k.startswith('estimator.')}
    est = HopperEstimator(robot, values)
    ctrl = SelfExcitedController.from_values(config_values(**{
        'self_excited.saturation_limit': 0.03, 'self_excited.engage_s': 0.0,
        'self_excited.bias_window_s': 0.0}), robot)
    s, d = robot.sensors, robot.daq
    pot_lsb_m = 2.0 * d.converter_range_v / (1 << d.converter_bits) / s.pot_volts_per_m
    enc_rad = 2.0 * math.pi / s.encoder_counts_per_rev
    valve = robot.actuators[0].valve
    volts_per_drive = valve.rated_current_a / valve.motor_controller_gain_a_per_v
    cx, cy = robot.mechanism.bodies[0].com_m
    t_log, v_cog, contact, toe_x = [], [], [], []
    for _ in range(600):                            # 0.6 s: first landing and lift-off
        snap = plant.snapshot()
        t = plant.time_s
        y = np.round(snap.piston_position_m / pot_lsb_m) * pot_lsb_m
        heel = np.round(snap.heel_angle_rad / enc_rad) * enc_rad
        e = est.update(t, y, snap.piston_pressure_pa, heel, float(snap.body_pose[2]))
        u = ctrl.update(control_input_from_estimate(e), t)
        th, w = float(snap.body_pose[2]), float(snap.body_velocity[2])
        # body CoG velocity: the body frame origin's plus omega x (origin -> CoG)
        t_log.append(t)
        v_cog.append(float(snap.body_velocity[0]) - w * (math.sin(th) * cx + math.cos(th) * cy))
        contact.append(bool(snap.in_contact[0]))
        toe_x.append(float(snap.foot_position_m[0, 0]))
        for ev in e.events:
            if ev.leg == 0 and ev.kind == 'lift_off' and math.isfinite(ev.touchdown_velocity_m_s):
                t_arr = np.array(t_log)
                true_td = t_arr[1:][np.diff(np.array(contact, dtype=int)) == 1]
                i = int(np.searchsorted(t_arr, true_td[0]))
                window = (t_arr >= true_td[0]) & (t_arr <= true_td[0] + values[
                    'estimator.velocity_window_s'])
                return (ev.touchdown_velocity_m_s, v_cog[i], abs(ev.touchdown_time_s - true_td[0]),
                        float(np.ptp(np.array(toe_x)[window])))
        try:
            plant.step_period(np.clip(u, -1.0, 1.0) * volts_per_drive)
        except PlantDivergedError:
            break
    raise AssertionError('no lift-off with a touchdown velocity in 0.6 s')


@pytest.mark.parametrize('vx0', SPEEDS_M_S)
def test_forward_velocity_at_touchdown_within_0_03_m_s(bbh2_values, vx0):
    estimate, truth, td_error_s, slip_m = _first_landing(_planar(bbh2_values, vx0))
    assert truth == pytest.approx(vx0, abs=1e-3)            # the drop keeps its forward speed
    assert td_error_s <= 0.005                              # touchdown within 5 ms
    assert slip_m < 1.5e-3                                  # the toe is planted
    assert estimate == pytest.approx(truth, abs=0.03)      # issue 4 target


def test_initial_forward_velocity_only_on_the_planar_rig(bbh2_values):
    v = dict(bbh2_values)
    v.update({'robot.rig': 'vertical', 'rig.initial_forward_velocity_m_s': 0.24})
    with pytest.raises(ParamsError, match=r"rig.initial_forward_velocity_m_s.*0\.24.*'vertical'"):
        RobotParams.from_values(v)
    plant = make_plant(_planar(bbh2_values, 0.24))
    assert plant.snapshot().body_velocity[0] == pytest.approx(0.24)
