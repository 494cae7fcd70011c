"""Self-excited hopping of the full BBH2 model on the vertical rig against §5.2.3 / Paper 3 §17.

The runs are the in-process loop of ``bbh2_self_excited`` (sensor emulation, calibration,
the self_excited controller with the shipped gains): 5 mm drop, 2 s on the modal hold,
then the controller engages with F_0 the mean leg force of the last 0.5 s.  Numbers
measured with these tests are quoted in the docstrings; the assertions encode the thesis
figures (with the ±15 % acceptance band) or a physical argument.
"""
import math

import numpy as np
import pytest

from bbh_core.analysis import describing_function as dfa
from bbh_core.analysis.hopping import analyse_hopping
from bbh_core.experiments import run_switched

from test_controllers_bbh2 import config_values

ENGAGE_S = 2.0                  # config/scenarios/bbh2_self_excited.yaml
STEADY_S = 8.0                  # 6 s after engaging the hopping limit cycle is steady
MIN_CYCLE_M = 1.5e-3            # bbh_tools.scenario_analysis.MIN_CYCLE_AMPLITUDE_M
THESIS_HZ = {0.01: 2.25, 0.02: 2.15}   # §5.2.3: measured hop frequencies


def _run(robot, saturation, duration_s):
    v = config_values(**{'controller': 'self_excited',
                         'self_excited.saturation_limit': saturation,
                         'self_excited.engage_s': ENGAGE_S,
                         'self_excited.bias_window_s': 0.5})
    return run_switched(robot, v, 'self_excited', [], duration_s)


def _metrics(trace, start_s):
    keep = trace.time_s >= start_s
    return analyse_hopping(trace.time_s[keep], trace.spring_extension_m[keep], settle_s=0.0,
                           min_amplitude_m=MIN_CYCLE_M)


def _touchdown_frequency_hz(trace, start_s):
    """1 / median time between touchdowns of the first foot (sim truth) after ``start_s``."""
    c = trace.in_contact[:, 0] & (trace.time_s >= start_s)
    td = trace.time_s[1:][c[1:] & ~c[:-1]]
    return 1.0 / float(np.median(np.diff(td))) if len(td) > 2 else float('nan')


@pytest.fixture(scope='module')
def steady(bbh2):
    out = {}
    for s in THESIS_HZ:
        tr = _run(bbh2, s, 14.0)
        out[s] = _metrics(tr, STEADY_S), _touchdown_frequency_hz(tr, STEADY_S)
    return out


def test_hop_frequency_is_the_measured_one_within_15_percent(steady):
    """§5.2.3: 2.25 Hz at S = 0.01, 2.15 Hz at S = 0.02, the frequency falling a little with S.

    Measured (8-14 s): S = 0.01: 2.00 Hz, S = 0.02: 1.90 Hz (-11 %, -12 %; the same from
    touchdown to touchdown as from the l_s cycles), l_s 25.5 mm
    amplitude (51 mm peak, static 12.9 mm) for both, lift-off in every cycle.  The model's
    hops are higher than the robot's: each stance ends with the leg valves fully open and
    the pistons pushed back, i.e. the hop is limited by the actuator's force capacity
    P_s (A_p - A_a) = 800 N, so the flight is longer and the frequency lower.
    """
    for s, f_thesis in THESIS_HZ.items():
        m, f_td = steady[s]
        print(f'S = {s}: {m.frequency_hz:.3f} Hz (touchdowns {f_td:.3f} Hz), '
              f'{1e3 * m.amplitude_m:.1f} mm, lift-off {m.lift_off_fraction:.2f}')
        assert m.lift_off_fraction >= 0.9
        assert m.frequency_hz == pytest.approx(f_thesis, rel=0.15)
        assert f_td == pytest.approx(m.frequency_hz, rel=0.02)   # l_s cycles are the hops
    m1, m2 = steady[0.01][0], steady[0.02][0]
    assert m2.frequency_hz < m1.frequency_hz
    # "doubling the saturation limit is not doubling the spring displacement"
    assert m2.amplitude_m < 1.5 * m1.amplitude_m


def test_lift_off_threshold_is_the_describing_function_one_over_the_leg_lever(bbh2,
                                                                             bbh2_standing):
    """Eqs 5-36..5-38 are for the simple model, whose actuator x moves the body directly.
    On the robot the controller moves the leg-actuator piston, and the leg lever moves the
    toe r = (sum of leg actuator forces) / (weight) times as far (virtual work, standing
    statics: r = 3.48).  Above the saturation the loop acts as a relay whose output is set
    by S alone, so the body-referred drive is r times the simple model's and the full
    model should lift off from S_t / r = 0.0038.

    Measured after 12 s: S = 0.002, 0.003: no lift-off (l_s 2.4-5.6 mm); S = 0.004: 95 %
    of cycles, 0.005: every cycle (small hops, 2.95 Hz, 14.7 mm); 0.0075 and up: the
    large hops at ~2 Hz.
    """
    snap = bbh2_standing.snapshot()
    act = bbh2.actuators[0]
    legs = [bbh2.actuator_names.index(n) for n in ('left_leg', 'right_leg')]
    force = sum(snap.piston_pressure_pa[i] * act.piston_area_m2
                - bbh2.supply_pressure_pa * act.annulus_area_m2 for i in legs)   # Paper 3 eq 17
    lever = force / (bbh2.mechanism.total_mass_kg * bbh2.rig.gravity_m_s2)
    s_full = dfa.lift_off_threshold().saturation_threshold / lever
    print(f'lever {lever:.2f}, expected threshold {s_full:.4f}')
    assert 3.0 < lever < 4.0
    below = _metrics(_run(bbh2, 0.6 * s_full, 20.0), 12.0)
    above = _metrics(_run(bbh2, 1.4 * s_full, 20.0), 12.0)
    print('below', below.lift_off_fraction, below.amplitude_m, 'above', above.lift_off_fraction,
          above.amplitude_m)
    assert below.lift_off_fraction == 0.0 or math.isnan(below.lift_off_fraction)
    assert above.lift_off_fraction >= 0.9


def _low_passed_ptp_per_2_s(trace):
    from scipy.signal import butter, sosfiltfilt
    ls = sosfiltfilt(butter(2, 10.0, fs=1.0 / (trace.time_s[1] - trace.time_s[0]),
                            output='sos'), trace.spring_extension_m[:, 0])
    n = int(round(2.0 / (trace.time_s[1] - trace.time_s[0])))
    return np.array([np.ptp(ls[i:i + n]) for i in range(n, len(ls) - n + 1, n)])


def test_s0_oscillation_is_sustained_with_compressible_oil_and_dies_with_rigid_oil(
        bbh2_values):
    """§5.2.3 / Fig 5.17: at S = 0 (the modal hold with its dither, no force feedback) the
    robot keeps oscillating; Paper 3 §17: because of the oil compressibility.

    Measured, l_s peak-to-peak (10 Hz low-pass) per 2 s from 2 s to 24 s: nominal oil
    14.8, 7.1, 3.6, 5.3, 9.7, 12.3, 5.6, 6.6, 5.5, 3.8, 3.5 mm (irregular bursts of the
    3 Hz bounce, never lifting off); 30x bulk modulus 14.6, 7.2, 3.6, 1.8, 0.9, 0.5, 0.2,
    0.1 mm, halving every 2 s.  Without the dither the nominal oil still keeps about 1.9 mm
    ptp going (rigid oil: decays to 0 the same way); the dither's hunting makes it burstier.
    """
    from bbh_core.params import RobotParams
    out = {}
    for scale, substeps in ((1.0, 4), (30.0, 12)):
        v = dict(bbh2_values)
        v.update({'hydraulics.bulk_modulus_pa': 1.4e9 * scale,
                  'timing.integration_substeps': substeps})
        out[scale] = _low_passed_ptp_per_2_s(_run(RobotParams.from_values(v), 0.0, 24.0))
    print('l_s ptp per 2 s [mm]: nominal', np.round(1e3 * out[1.0], 1),
          'rigid', np.round(1e3 * out[30.0], 1))
    nominal, rigid = out[1.0], out[30.0]
    assert np.all(nominal[-5:] > 2e-3)                     # still going after 14-24 s
    assert np.all(np.diff(rigid[:-3]) < 0.0)               # dies away
    assert rigid[-1] < 0.02 * rigid[0] and rigid[-1] < 0.2e-3
    assert nominal[-5:].min() > 5.0 * rigid[-5:].max()


def test_hip_hold_stays_quiet_under_the_leg_dither(bbh2):
    """config/controllers_bbh2.yaml hip_kp_per_m: the §4.3.1 dither (10 %, 120 Hz sampled at
    1 kHz, a 25-sample pattern) reaches the hip through the valve backlash as 40 Hz.  At the
    leg gain 320 1/m the hip locks onto it: measured 1.0-1.2 mm rms above 15 Hz (±2 mm),
    against 0.06 mm at the shipped 150 1/m (the floor set by the legs' own dither motion).

    S = 0, 3-7 s (standing on the hold after the drop).
    """
    from scipy.signal import butter, sosfiltfilt
    sos = butter(4, 15.0, 'high', fs=1000.0, output='sos')
    hip = bbh2.actuator_names.index('hip')
    rms = {}
    for kp in (150.0, 320.0):
        v = config_values(**{'controller': 'self_excited', 'self_excited.saturation_limit': 0.0,
                             'self_excited.engage_s': ENGAGE_S,
                             'self_excited.bias_window_s': 0.5, 'modal.hip_kp_per_m': kp})
        tr = run_switched(bbh2, v, 'self_excited', [], 7.0)
        hf = sosfiltfilt(sos, tr.piston_position_m[:, hip])
        rms[kp] = float(np.std(hf[tr.time_s >= 3.0]))
    print('hip rms above 15 Hz [mm]:', {k: round(1e3 * x, 3) for k, x in rms.items()})
    assert config_values()['modal.hip_kp_per_m'] == 150.0
    assert rms[150.0] < 0.15e-3
    assert rms[320.0] > 5.0 * rms[150.0]


def test_softer_effective_oil_turns_the_pi_hold_oscillation_into_momentary_hops(bbh2_values):
    """§5.2.3 / Paper 3 §17 (Fig 5.17): "at each touch-down ... the actuator piston retracting
    slightly due to the compressibility of the oil ... As these oscillations build in
    amplitude, the foot may leave the ground momentarily."  PI hold (Table 5.2, no dither),
    2 mm drop, 12 s, as test_bbh2_plant.test_oil_compressibility_keeps_an_oscillation_going.

    The shipped B = 1.4 GPa (B/V_t = the stiff-system elastance of Paper 1 Table 3, which is
    the oil alone) keeps 5-11 mm of body motion going without lift-off.  §4.2.1 says BBH2's
    B includes the hose expansion, so the effective value is lower; the thesis gives no
    number.  Measured with 0.5 GPa: airborne 124-234 ms in every second (the momentary
    lift-off of Fig 5.17; 54-222 ms on the RK4 x 4 step before 2026-12-20, body 35-57 mm ptp
    per second); 0.7 GPa (RK4 x 4): airborne only in the first 3 s, then decaying to 3.8 mm;
    1.4 GPa: airborne only in the first second (21 ms).
    """
    from bbh_core import robot_runs as rr
    from bbh_core.params import RobotParams
    airborne = {}
    for bulk in (1.4e9, 0.5e9):
        v = dict(bbh2_values)
        v.update({'hydraulics.bulk_modulus_pa': bulk, 'rig.initial_clearance_m': 0.002})
        tr = rr.run_position_control(RobotParams.from_values(v), [rr.constant(0.0)] * 3, 12.0,
                                     320.0, 120.0)
        air = (tr.normal_force_n <= 0.0).any(axis=1)
        airborne[bulk] = np.array([air[s * 1000:(s + 1) * 1000].sum() for s in range(12)])
    print('airborne ms per s: 1.4 GPa', airborne[1.4e9], '0.5 GPa', airborne[0.5e9])
    assert np.all(airborne[1.4e9][2:] == 0)
    assert np.all(airborne[0.5e9][2:] > 20)
