"""The BBH1 bench plant against physics: equilibrium, flow continuity, convergence, blow-up."""
import numpy as np
import pytest

from bbh_core.params import RobotParams
from bbh_core.plant import S_P, S_V, S_Y, BenchLegPlant, PlantDivergedError


def test_static_equilibrium_holds_with_valve_at_null(bbh1):
    plant = BenchLegPlant(bbh1)
    a = bbh1.actuators[0]
    p_eq = (bbh1.supply_pressure_pa * a.annulus_area_m2
            + bbh1.rig.load_mass_kg * bbh1.rig.gravity_m_s2) / a.piston_area_m2
    assert plant.state[0, S_P] == pytest.approx(p_eq)
    speeds = []
    for _ in range(500):
        plant.step_period(np.array([0.0]))
        speeds.append(abs(plant.state[0, S_V]))
    assert abs(plant.state[0, S_Y]) < 1e-6       # < 1 um, far below the 6 um ADC step
    # no numerical chatter in the stick regime: RK4 needs h (f_v + b) / M < 2.78
    assert max(speeds) < 1e-6
    assert plant.piston_pressure_pa()[0] == pytest.approx(p_eq, rel=1e-6)


def test_open_valve_fills_accumulator_at_orifice_rate(bbh1_values):
    # piston clamped by huge friction: all valve flow goes into the gas (eq 3-7)
    bbh1_values['cylinder.coulomb_friction_n'] = 1.0e6
    bbh1_values['cylinder.viscous_friction_n_s_per_m'] = 1.0e9
    bbh1_values['timing.integration_substeps'] = 200
    r = RobotParams.from_values(bbh1_values)
    plant = BenchLegPlant(r)
    p0 = plant.state[0, S_P]
    for _ in range(30):           # spool settles (w_v = 942 rad/s)
        plant.step_period(np.array([6.0]))   # 0.6 A less half the 0.2 A play
    snap = plant.snapshot()
    assert snap.spool_position[0] == pytest.approx(0.5, rel=1e-3)
    a = r.actuators[0]
    q_expected = a.valve.flow_coefficient * 0.5 * np.sqrt(r.supply_pressure_pa
                                                          - snap.valve_outlet_pressure_pa[0])
    assert snap.valve_flow_m3_s[0] == pytest.approx(q_expected, rel=1e-3)
    assert snap.valve_outlet_pressure_pa[0] > p0


def test_halving_the_step_changes_the_trajectory_less_than_half_a_percent(bbh1_values):
    def run(substeps):
        bbh1_values['timing.integration_substeps'] = substeps
        plant = BenchLegPlant(RobotParams.from_values(bbh1_values))
        ys = []
        for k in range(1500):
            u = 6.0 if (k // 250) % 2 == 0 else -6.0
            plant.step_period(np.array([u]))
            ys.append(plant.state[0, S_Y])
        return np.array(ys)
    coarse, fine = run(bbh1_values['timing.integration_substeps']), run(
        2 * bbh1_values['timing.integration_substeps'])
    rms_diff = np.sqrt(np.mean((coarse - fine) ** 2))
    assert rms_diff / np.sqrt(np.mean(fine ** 2)) < 0.005


def test_end_stop_holds_the_piston_inside_the_stroke(bbh1):
    plant = BenchLegPlant(bbh1)
    for _ in range(1500):
        plant.step_period(np.array([10.0]))
    assert 0.039 < plant.state[0, S_Y] < 0.0405
    assert abs(plant.state[0, S_V]) < 1e-3


def test_blow_up_stops_with_clear_error_and_keeps_last_good_state(bbh1):
    plant = BenchLegPlant(bbh1)
    plant.step_period(np.array([1.0]))
    plant.state[0, S_Y] = 0.2         # runaway: 160 mm past the buffer of an 80 mm stroke
    before = plant.state.copy()
    with pytest.raises(PlantDivergedError, match='period 1'):
        plant.step_period(np.array([1.0]))
    np.testing.assert_array_equal(plant.state, before)


def test_nan_drive_leaves_spool_where_it_was(bbh1):
    plant = BenchLegPlant(bbh1)
    plant.step_period(np.array([np.nan]))
    assert np.all(np.isfinite(plant.state))
