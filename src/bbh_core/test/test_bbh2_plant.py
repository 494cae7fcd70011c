"""BBH2 full-robot plant against physics and the thesis experiments (§4.3, §5.2.3, Paper 3).

Numbers measured with these tests are quoted in the docstrings; the
assertions encode the thesis behaviour or a physical law, not the numbers.
"""
import copy
import math

import numpy as np
import pytest

from bbh_core import robot_runs as rr
from bbh_core.params import RobotParams
from bbh_core.plant import PlantDivergedError, make_plant

KP, KI = 320.0, 120.0          # Table 5.2


def _robot(values, **changes):
    v = dict(values)
    v.update({k: x for k, x in changes.items()})
    return RobotParams.from_values(v)


@pytest.mark.parametrize('scheme, steps', [(None, None), ('rk4', 8)], ids=['shipped', 'rk4x8'])
def test_energy_is_conserved_without_dissipation(bbh2_values, scheme, steps):
    """Dropped onto the ground, valves closed, every damper and friction off: drift < 0.5%.

    Measured: the shipped step of config/bbh2.yaml (low_dissipation_rk4, 3 steps of 333 us,
    15 derivatives per period), 1.2 mJ worst drift against 2.17 J of peak kinetic energy
    over 5 s (0.053%; 0.03-0.14% for k_y = 5e4-9e4 N/m instead of 1e5); classical RK4 at
    125 us, 0.7 mJ (0.031%).  Classical RK4 at 4 steps of 250 us (16 derivatives, the
    default until 2026-12-20) loses 20 mJ (0.92%), steadily: its (w h)^6 / 72 damping per
    step of the undamped 281 Hz toe-on-ground chatter, which the low-dissipation scheme
    cancels (README "Integration scheme").
    """
    scheme = scheme or bbh2_values['timing.integration_scheme']
    steps = steps or bbh2_values['timing.integration_substeps']
    values = dict(bbh2_values)
    for s in ('left_spring', 'right_spring'):
        values[f'springs.{s}.damping_n_s_per_m'] = 0.0
        values[f'springs.{s}.compression_stop_damping_n_s_per_m'] = 0.0
    values.update({'ground.normal_damping_n_s_per_m': 0.0,
                   'ground.tangential_damping_n_s_per_m': 0.0,
                   'cylinder.coulomb_friction_n': 0.0, 'cylinder.end_stop_damping_n_s_per_m': 0.0,
                   'cylinder.viscous_damping_n_s_per_m': 0.0,
                   'timing.integration_scheme': scheme, 'timing.integration_substeps': steps})
    plant = make_plant(RobotParams.from_values(values))
    e0 = plant.snapshot().energy_j
    totals, kinetic, spring, oil, ground = [], [], [], [], []
    for _ in range(5000):
        plant.step_period(np.zeros(3))            # valve at null: no valve flow
        e = plant.snapshot().energy_j
        totals.append(e['total'])
        kinetic.append(e['kinetic'])
        spring.append(e['leg_spring'])
        oil.append(e['oil'] - e0['oil'])
        ground.append(e['ground'])
    exchanged = max(kinetic)
    assert exchanged > 1.0                         # it really fell and bounced
    assert max(spring) > 0.5 and max(ground) > 0.01 and max(np.abs(oil)) > 1e-3
    drift = np.abs(np.array(totals) - e0['total']).max()
    assert drift < 0.005 * exchanged


def test_ground_energy_is_that_of_the_forces_it_applies(bbh2_values):
    """The reported ground energy is the potential of the contact forces actually applied.

    On the frictionless vertical rig the toes slide, so the tangential spring of eq 4-10
    carries no force and stores nothing: the ground term is the normal springs' alone,
    sum of k_y y^2 / 2 over the feet below ground.  (It used to add k_z (x - anchor)^2 / 2
    of a spring whose force the Coulomb limit held at 0: excursions of +-10 mJ around every
    lift-off of the undamped drop.)
    """
    values = dict(bbh2_values)
    values['ground.normal_damping_n_s_per_m'] = 0.0
    robot = RobotParams.from_values(values)
    assert robot.mechanism.ground.friction_coefficient == 0.0
    plant = make_plant(robot)
    k_y = robot.mechanism.ground.normal_stiffness_n_per_m
    checked = 0
    for _ in range(600):
        plant.step_period(np.zeros(3))
        snap = plant.snapshot()
        y = snap.foot_position_m[:, 1]
        expected = 0.5 * k_y * float(np.sum(np.minimum(y, 0.0) ** 2))
        assert snap.energy_j['ground'] == pytest.approx(expected, rel=1e-12, abs=1e-15)
        np.testing.assert_allclose(snap.contact_force_n[:, 0], 0.0, atol=0.0)
        checked += expected > 1e-3
    assert checked > 100                           # the toes were loaded for most of it


def _hand_calculation(bbh2, eps_m, hip_angle_rad):
    """Standing on frictionless ground at leg extension eps: (spring extension, P_c of the leg).

    Statics of one leg with plain trigonometry (no multibody code): toe force N = m g / 2
    (the vertical rig carries no weight); the foot's moment balance about the ankle E
    fixes the foot rotation alpha and so the spring extension; the moment balance of
    shank + foot about the knee B gives the actuator force, and eq 4-5 the pressure.
    """
    from scipy.optimize import brentq
    mech = bbh2.mechanism
    g = bbh2.rig.gravity_m_s2
    m_shank, m_foot = mech.bodies[2].mass_kg, mech.bodies[3].mass_kg
    l_ab, l_be, l_bg, l_ef, l_bc, l_ad = 0.240, 0.150, 0.075, 0.075, 0.030, 0.030  # §4.1
    toe, foot_com, shank_com = mech.feet[0].point_m[0], mech.bodies[3].com_m[0], \
        mech.bodies[2].com_m[0]
    k, l0 = mech.springs[0].stiffness_n_per_m, mech.springs[0].natural_length_m
    diag = math.hypot(l_ad, l_ab)
    theta = math.atan(l_ad / l_ab) + math.acos(
        (l_ad ** 2 + diag ** 2 - (l_ab + eps_m) ** 2) / (2 * l_ad * diag))       # eq 4-1

    def unit(a):
        return np.array([math.cos(a), math.sin(a)])

    def cross(r, f):
        return r[0] * f[1] - r[1] * f[0]
    phi_t = -math.pi / 4 + hip_angle_rad            # thigh direction (45 deg hip, §4.1)
    a_pt = np.zeros(2)
    b = a_pt + l_ab * unit(phi_t)
    phi_s = phi_t + math.pi + theta                 # shank direction: angle ABE = theta (eq 4-1)
    e = b + l_be * unit(phi_s)
    gpt = b - l_bg * unit(phi_t)
    c = b + l_bc * unit(phi_s)
    d = a_pt + l_ad * unit(phi_t - math.pi / 2)
    n_toe = bbh2.mechanism.total_mass_kg * g / 2.0
    up = np.array([0.0, 1.0])

    def foot(alpha):
        phi_f = phi_s + math.pi / 2 + alpha         # foot parallel to thigh at eps = 0, alpha = 0
        t = e + toe * unit(phi_f)
        f = e - l_ef * unit(phi_f)
        cf = e + foot_com * unit(phi_f)
        length = np.linalg.norm(gpt - f)
        tension = k * (length - l0) * (gpt - f) / length
        return t, f, cf, tension

    def moment_about_ankle(alpha):
        t, f, cf, tension = foot(alpha)
        return cross(t - e, n_toe * up) + cross(cf - e, -m_foot * g * up) + cross(f - e, tension)
    alpha = brentq(moment_about_ankle, -0.3, 0.8)
    t, f, cf, tension = foot(alpha)
    cs = b + shank_com * unit(phi_s)
    u_dc = (c - d) / np.linalg.norm(c - d)
    rest = (cross(t - b, n_toe * up) + cross(cf - b, -m_foot * g * up)
            + cross(cs - b, -m_shank * g * up) + cross(f - b, tension))
    force = -rest / cross(c - b, u_dc)
    act = bbh2.actuators[0]
    pressure = (force + bbh2.supply_pressure_pa * act.annulus_area_m2) \
        / act.piston_area_m2                                                       # eq 4-5
    return np.linalg.norm(gpt - f) - l0, pressure


def test_static_equilibrium_matches_hand_calculation(bbh2, bbh2_standing):
    """Measured: spring 12.876 mm, P_c 111.56 bar; the hand calculation agrees to 1e-6."""
    snap = bbh2_standing.snapshot()
    assert np.all(np.abs(snap.body_velocity) < 1e-3)            # at rest
    assert snap.contact_force_n[:, 1] == pytest.approx(
        [bbh2.mechanism.total_mass_kg * 9.81 / 2] * 2, rel=1e-3)
    hip = snap.joint_position[list(snap.joint_names).index('hip')]
    spring, pressure = _hand_calculation(bbh2, snap.piston_position_m[0], hip)
    assert snap.spring_extension_m[0] == pytest.approx(spring, rel=0.02)
    assert snap.piston_pressure_pa[0] == pytest.approx(pressure, rel=0.02)
    assert snap.piston_pressure_pa[0] == pytest.approx(snap.piston_pressure_pa[1])


def test_vertical_resonance_is_near_3_hz(bbh2, bbh2_standing):
    """§4.3.2: resonance about 3 Hz.  Measured: 3.02 Hz (small kick under PI hold)."""
    plant = copy.deepcopy(bbh2_standing)
    plant.y[plant.n] -= 0.02                        # 20 mm/s downward kick of the body
    trace = rr.run_position_control(bbh2, [rr.constant(0.0)] * 3, 3.0, KP, KI, plant=plant)
    f = rr.crossing_frequency_hz(trace.body_height_m, bbh2.control_period_s)
    print(f'vertical resonance {f:.3f} Hz')
    assert 2.7 < f < 3.3
    assert np.all(trace.normal_force_n > 0.0)     # small oscillation: feet stay down


def _lift_off_per_cycle(bbh2, standing, frequency_hz, cycles):
    plant = copy.deepcopy(standing)
    trace = rr.run_position_control(bbh2, rr.leg_sine_demands(bbh2, 0.002, frequency_hz, 0.0),
                                    cycles / frequency_hz, KP, KI, plant=plant)
    airborne = (trace.normal_force_n <= 0.0).any(axis=1)
    per = int(round(1000 / frequency_hz))
    return np.array([airborne[i * per:(i + 1) * per].sum() for i in range(cycles)]), trace


def test_sinusoid_excitation_lifts_off_at_resonance_only(bbh2, bbh2_standing):
    """§4.3.2, Figs 4.13-4.15: 2 mm sinusoid on the average leg position.

    Measured (2026-12-20, shipped step): 1 Hz never lifts off; 2 Hz shows the 1 Hz beat of
    the 2 Hz drive with the 3 Hz natural mode (spring minimum per 0.25 s 5.0-13.2 mm against
    9.6 mm at 1 Hz; static 12.9 mm) but no lift-off, unlike Fig 4.14; 3 Hz lifts off in 7
    of its 9 cycles.
    """
    off1, tr1 = _lift_off_per_cycle(bbh2, bbh2_standing, 1.0, 3)
    assert off1.sum() == 0 and tr1.spring_extension_m.min() > 0.0
    off3, _ = _lift_off_per_cycle(bbh2, bbh2_standing, 3.0, 9)
    assert np.count_nonzero(off3[1:]) >= 7              # hops nearly every cycle once built up
    off2, tr2 = _lift_off_per_cycle(bbh2, bbh2_standing, 2.0, 6)
    s = tr2.spring_extension_m[:, 0]
    mins = np.array([s[i:i + 250].min() for i in range(0, len(s), 250)])
    print(f'lift-off cycles: 1 Hz {np.count_nonzero(off1)}/3, 2 Hz {np.count_nonzero(off2)}/6, '
          f'3 Hz {np.count_nonzero(off3)}/9; spring minimum [mm]: 1 Hz '
          f'{1e3 * tr1.spring_extension_m.min():.2f}, 2 Hz per 0.25 s {np.round(1e3 * mins, 2)}')
    assert mins.min() < 0.6 * tr1.spring_extension_m.min()     # larger swing than at 1 Hz
    assert mins.max() > 1.8 * mins.min()                        # beat: envelope modulated
    assert off2.sum() < off3.sum()


def test_dither_reduces_the_valve_hysteresis_tracking_error(bbh2, bbh2_standing):
    """§4.3.1, Figs 4.9/4.10: 2 mm square-wave tracking, standing, PI gains of §3.3.1.

    Without dither the 0.2 A backlash (Fig 3.16) and the integral action give the
    stick-and-jump hunting of Fig 4.9.  bbh_core.analysis.tracking separates the
    tracking error (the error averaged over the 25-period repetition of the 120 Hz
    dither sampled at 1 kHz) from the dither's ripple, over the settled 60 % of each
    level, both legs, 2.5-12.5 s.  Measured (2026-12-17): without dither 0.295 mm,
    ripple 0.12 mm RMS; 10 % at 120 Hz 0.043-0.048 mm over 8 dither phases (-84 %),
    ripple 0.30-0.36 mm; 15 % 0.028 mm, ripple 0.12 mm.  The plain mean |error| mixes the two and moves
    with the dither phase (0.214-0.299 mm against 0.288 mm): 10 % is exactly the
    backlash half-width u_w / 2, where the spool is shaken through the band by the
    sampled dither's uneven peaks (README "Integration scheme").
    """
    from bbh_core.analysis.tracking import analyse_tracking, dither_pattern_periods
    demands = [rr.square(0.0, 0.002, 0.5, 0.5)] * 2 + [rr.constant(0.0)]
    n_avg = dither_pattern_periods(120.0, bbh2.control_period_s)

    def metrics(dither, phase_rad=0.0):
        plant = copy.deepcopy(bbh2_standing)
        tr = rr.run_position_control(bbh2, demands, 12.5, 200.0, 200.0, dither_fraction=dither,
                                     plant=plant, dither_phase_rad=phase_rad)
        t = tr.time_s - tr.time_s[0]
        legs = [analyse_tracking(t, tr.demand_m[:, i], tr.piston_position_m[:, i], 2.5, n_avg)
                for i in range(2)]
        return (np.mean([m.tracking_error_m for m in legs]),
                np.mean([m.ripple_rms_m for m in legs]))

    plain, plain_ripple = metrics(0.0)
    ten = np.array([metrics(0.10, k * math.pi / 4.0) for k in range(8)])
    fifteen, fifteen_ripple = metrics(0.15)
    print(f'tracking error / ripple [mm]: no dither {1e3 * plain:.3f} / {1e3 * plain_ripple:.3f}; '
          f'10 % over 8 phases {np.round(1e3 * ten[:, 0], 3)} / {np.round(1e3 * ten[:, 1], 3)}; '
          f'15 % {1e3 * fifteen:.3f} / {1e3 * fifteen_ripple:.3f}')
    band_m = 0.5 * bbh2.actuators[0].valve.backlash_width_a \
        / bbh2.actuators[0].valve.rated_current_a / 200.0   # u_w/2 as a position error at K_p
    assert band_m > plain > 0.5 * band_m                  # Fig 4.9: stick-and-jump inside the band
    assert np.all(ten[:, 0] < 0.5 * plain)                # Fig 4.10: the 10 % dither, at any phase
    assert np.all(ten[:, 1] > plain_ripple)               # ... visibly shakes the spool
    assert fifteen < 0.5 * plain


def test_halving_the_step_changes_a_hopping_trajectory_less_than_half_a_percent(bbh2,
                                                                                bbh2_standing):
    """2 s of 3 Hz hopping (§4.3.2 excitation, feet off the ground ~30% of the time).

    The valve voltages of a closed-loop run are recorded and replayed open loop at the
    configured step and at half of it, from the same state: the comparison then sees
    the integrator only.  (Re-closing the loop at each step size compares two different
    runs: the backlash and stick-slip make the closed loop sensitive to round-off; the
    left and right legs of one run already drift apart at the 1e-16 level that way.)
    Measured at the shipped 3 x 333 us against 6 x 167 us: 0.004% RMS change of the body
    height, <= 0.07% of the pistons (RK4 x 4 against x 8: 0.005%, <= 0.05%).
    """
    demands = rr.leg_sine_demands(bbh2, 0.002, 3.0, 0.0)
    plant = copy.deepcopy(bbh2_standing)
    rr.run_position_control(bbh2, demands, 2.0, KP, KI, plant=plant)     # hopping builds up
    start = copy.deepcopy(plant)
    drives = rr.run_position_control(bbh2, demands, 2.0, KP, KI, plant=plant).drive_v

    def replay(substeps):
        p = copy.deepcopy(start)
        p.n_substeps = substeps
        out, air = [], 0
        for u in drives:
            p.step_period(u)
            snap = p.snapshot()
            out.append([snap.body_pose[1], *snap.piston_position_m])
            air += bool((snap.contact_force_n[:, 1] <= 0.0).any())
        return np.array(out), air
    coarse, air = replay(bbh2.integration_substeps)
    fine, _ = replay(2 * bbh2.integration_substeps)
    assert air > 400                                      # it hops
    rel = np.sqrt(np.mean((coarse - fine) ** 2, axis=0)) / np.std(fine, axis=0)
    print(f'relative RMS change on halving the step (body, pistons): {rel}')
    assert np.all(rel < 0.005)


def test_blow_up_raises_clear_error_and_keeps_state(bbh2):
    plant = make_plant(bbh2)
    plant.step_period(np.zeros(3))
    plant.y[plant.n] = 500.0                             # runaway body speed
    before = plant.y.copy()
    with pytest.raises(PlantDivergedError, match='period 1'):
        plant.step_period(np.zeros(3))
    np.testing.assert_array_equal(plant.y, before)
    with pytest.raises(ValueError, match='left_leg, right_leg, hip'):
        plant.step_period(np.zeros(2))


def test_falling_over_on_the_planar_rig_stops_with_a_clear_error(bbh2_values):
    """No balance controller (§5.3): the robot topples; the plant stops when the hip hits the ground."""
    robot = _robot(bbh2_values, **{'robot.rig': 'planar', 'ground.friction_coefficient': 0.8,
                                   'rig.initial_pitch_rad': 0.1})
    plant = make_plant(robot)
    with pytest.raises(PlantDivergedError, match='fell'):
        rr.run_position_control(robot, [rr.constant(0.0)] * 3, 5.0, KP, KI, plant=plant)
    assert plant.snapshot().body_pose[1] >= 0.0


def test_oil_compressibility_keeps_an_oscillation_going(bbh2_values):
    """§5.2.3 / Paper 3 §17: PI hold (Table 5.2) after a 2 mm drop, nominal oil vs near-rigid oil.

    Measured (body peak-to-peak per second, 9-12 s): nominal oil 10.6, 11.3, 7.7, 5.4 mm with
    the piston hunting 0.70 mm; 30x bulk modulus 2.9, 2.0, 1.4, 1.0 mm, decaying by 30%
    per second, piston still.  In this model the sustained motion comes from the
    backlash/PI hunting of the piston, which only exists when load changes can push the
    piston back through the compliant oil; it stays a few mm and does not grow into the
    momentary lift-off of Fig 5.17 (the 0.1 A backlash half-width hides the ~0.2 mm
    touch-down retraction from a K_p = 320 loop: 0.06 < 0.1).
    """
    result = {}
    for scale, substeps in ((1.0, bbh2_values['timing.integration_substeps']), (30.0, 12)):
        robot = _robot(bbh2_values, **{'hydraulics.bulk_modulus_pa': 1.4e9 * scale,
                                       'timing.integration_substeps': substeps,
                                       'rig.initial_clearance_m': 0.002})
        tr = rr.run_position_control(robot, [rr.constant(0.0)] * 3, 12.0, KP, KI)
        body = [np.ptp(tr.body_height_m[s * 1000:(s + 1) * 1000]) for s in range(12)]
        piston = [np.ptp(tr.piston_position_m[s * 1000:(s + 1) * 1000, 0]) for s in range(12)]
        result[scale] = np.array(body), np.array(piston)
    body, piston = result[1.0]
    rigid_body, rigid_piston = result[30.0]
    print('body ptp per s [mm]: nominal', np.round(1e3 * body, 2),
          'rigid', np.round(1e3 * rigid_body, 2))
    assert np.all(piston[8:] > 0.3e-3) and np.all(body[8:] > 2.0e-3)   # kept going
    assert np.all(np.diff(rigid_body) < 0.0)                           # dies away
    assert rigid_body[-1] < 0.03 * rigid_body[0] and np.all(rigid_piston[8:] < 0.01e-3)
    assert body[8:].mean() > 4.0 * rigid_body[8:].mean()
