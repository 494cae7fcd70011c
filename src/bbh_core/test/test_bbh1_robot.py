"""BBH1 full robot (config/bbh1_robot.yaml) and the pinned_foot rig."""
import numpy as np
import pytest

from bbh_core import hydraulics as hy
from bbh_core import robot_runs as rr
from bbh_core.params import RobotParams
from bbh_core.plant import make_plant


def test_bbh1_standing_compresses_the_accumulators_by_the_gas_law(bbh1_robot_values):
    """Valves closed, friction a pure damper: each leg carries half the weight above it.

    Hand calculation: P = (P_s A_a + W/2) / A_p (eq 3-1 at rest); the piston retracts by the
    gas volume change of V^n P = V_m^n P_m (eq 3-8) plus oil compression, over A_p.
    """
    v = dict(bbh1_robot_values)
    # friction as a plain viscous damper (F_c never reached): settles, no stiction offset
    v.update({'robot.rig': 'vertical', 'cylinder.coulomb_friction_n': 1.0e5,
              'cylinder.viscous_friction_n_s_per_m': 300.0})
    robot = RobotParams.from_values(v)
    plant = make_plant(robot)
    for _ in range(3000):
        plant.step_period(np.zeros(3))
    snap = plant.snapshot()
    a = robot.actuators[0]
    acc = a.accumulator
    above = sum(b.mass_kg for b in robot.mechanism.bodies if not b.name.endswith('_rod'))
    p0 = robot.supply_pressure_pa * a.annulus_area_m2 / a.piston_area_m2        # start: force-free
    p_eq = (robot.supply_pressure_pa * a.annulus_area_m2 + above * 9.81 / 2) / a.piston_area_m2

    def gas(p):
        return hy.accumulator_gas_volume_m3(p, acc.mean_working_pressure_pa, acc.mean_gas_volume_m3,
                                            acc.adiabatic_index)
    dy = -(gas(p0) - gas(p_eq) + a.trapped_oil_volume_m3 / a.bulk_modulus_pa * (p_eq - p0)) \
        / a.piston_area_m2
    assert np.abs(snap.body_velocity).max() < 1e-4
    assert snap.piston_pressure_pa[:2] == pytest.approx([p_eq, p_eq], rel=2e-3)
    assert snap.piston_position_m[:2] == pytest.approx([dy, dy], rel=0.01)
    assert snap.contact_force_n[:, 1].sum() == pytest.approx(robot.mechanism.total_mass_kg * 9.81,
                                                             rel=1e-4)
    assert snap.spring_extension_m is None and snap.heel_angle_rad.shape == (1,)


def test_pinned_feet_stay_pinned_while_the_robot_topples(bbh2_values):
    """pinned_foot rig (§5.1 standing-balance model): the toes are bilateral pivots.

    With only a PI hold and the body 2 deg off balance the robot falls about its toes
    as the double inverted pendulum of §5.1; the toe pins move < 1 mm and may pull down.
    """
    v = dict(bbh2_values)
    v.update({'robot.rig': 'pinned_foot', 'rig.initial_clearance_m': 0.0,
              'rig.initial_pitch_rad': 0.035})
    robot = RobotParams.from_values(v)
    plant = make_plant(robot)
    start = plant.snapshot().foot_position_m.copy()
    rr.run_position_control(robot, [rr.constant(0.0)] * 3, 0.8, 320.0, 120.0, plant=plant)
    snap = plant.snapshot()
    assert abs(snap.body_pose[2]) > 0.1                     # it topples (unstable, §5.1)
    assert np.abs(snap.foot_position_m - start).max() < 1e-3
    assert snap.in_contact.all()
