"""Describing-function analysis of the self-excited hopping controller against thesis §5.2.2."""
from __future__ import annotations

import math

import numpy as np
import pytest

from bbh_core.analysis import describing_function as dfa

M = dfa.TABLE_5_2


@pytest.fixture(scope='module')
def cycle():
    return dfa.limit_cycle(M, 0.01)


def test_valve_gain_from_table_5_2_orifice_coefficient():
    # P_p0 = P_s A_a/A_p = 89.2 bar; C_x sqrt(P_s - P_p0) = 3.56e-8 * sqrt(70.8e5)
    assert M.operating_pressure_pa == pytest.approx(160e5 * 0.63 / 1.13)
    assert M.valve_flow_gain_m3_per_s == pytest.approx(9.472e-5, rel=1e-3)
    assert M.velocity_gain_m_per_s == pytest.approx(0.8383, rel=1e-3)


def test_thesis_form_reproduces_eq_5_34_coefficients():
    h = dfa.thesis_form_tf(M)
    num, den = np.asarray(h.num[0][0]), np.asarray(h.den[0][0])
    assert den[0] == pytest.approx(15.0)          # leading coefficient M, as printed
    np.testing.assert_allclose(num[:5], dfa.EQ_5_34_NUMERATOR[:5], rtol=2e-3)
    np.testing.assert_allclose(num[5:], 0.0, atol=1e-9)   # the s^2 factor of F = M s^2 y
    np.testing.assert_allclose(den, dfa.EQ_5_34_DENOMINATOR, rtol=1e-2)


def test_minimal_form_is_the_thesis_form_with_the_common_factor_cancelled():
    w = np.geomspace(0.1, 1000.0, 50)
    h_min = dfa.open_loop_tf(M)
    h_th = dfa.thesis_form_tf(M)
    np.testing.assert_allclose(h_min(1j * w), h_th(1j * w), rtol=1e-9)
    # and the minimal-form H(jw) of the closed-form expression used everywhere else
    np.testing.assert_allclose(dfa.frequency_response(M, w), h_min(1j * w), rtol=1e-9)
    # positive force feedback: H = -L, so H(0+) -> 0 and Re H < 0 at resonance
    assert np.real(dfa.frequency_response(M, M.natural_frequency_rad_s)) < 0.0


def test_saturation_df_matches_eq_5_33():
    s = 0.01
    for a in (0.005, 0.01, 0.02, 0.5, 3.0):
        r = min(1.0, s / a)
        expect = 1.0 if a <= s else 2 / math.pi * (math.asin(r) + r * math.sqrt(1 - r * r))
        assert dfa.saturation_df(a, s) == pytest.approx(expect, rel=1e-9)
    assert dfa.amplitude_ratio_for_gain(dfa.saturation_df(0.7, s)) == pytest.approx(s / 0.7)


def test_limit_cycle_frequency_and_df_gain_match_thesis(cycle):
    # thesis: omega_s = 17.844 rad/s against sqrt(K/M) = 17.795 rad/s; N(A) at H = 0.02282
    assert M.natural_frequency_rad_s == pytest.approx(17.795, abs=5e-4)
    assert cycle.frequency_rad_s == pytest.approx(17.844, rel=1e-3)
    assert 0.0 < cycle.frequency_rad_s - M.natural_frequency_rad_s < 0.06
    assert cycle.df_gain == pytest.approx(0.02282, rel=5e-3)
    assert round(cycle.df_gain, 4) == 0.0228
    # python-control's intersection agrees with the refined one
    assert cycle.python_control_frequency_rad_s == pytest.approx(cycle.frequency_rad_s, rel=1e-6)
    assert cycle.python_control_amplitude == pytest.approx(cycle.amplitude, rel=1e-6)
    # -1/N(A) = H(j omega_s) on the real axis
    h = dfa.frequency_response(M, cycle.frequency_rad_s)
    assert abs(h.imag) < 1e-9 * abs(h.real)
    assert dfa.saturation_df(cycle.amplitude, 0.01) * h.real == pytest.approx(-1.0, rel=1e-9)


def test_predicted_amplitude_is_proportional_to_saturation(cycle):
    c2 = dfa.limit_cycle(M, 0.02)
    assert c2.amplitude == pytest.approx(2.0 * cycle.amplitude, rel=1e-9)
    assert c2.frequency_rad_s == pytest.approx(cycle.frequency_rad_s, rel=1e-12)
    # eq 5-37: A = M K_u omega^2 Y
    assert cycle.amplitude == pytest.approx(15.0 * 5e-3 * cycle.frequency_rad_s ** 2
                                            * cycle.body_amplitude_m)


def test_lift_off_threshold_matches_thesis(cycle):
    lift = dfa.lift_off_threshold(M, cycle)
    assert lift.static_deflection_m == pytest.approx(0.031, abs=5e-4)     # eq 5-36
    assert lift.saturation_threshold == pytest.approx(0.0133, rel=1e-2)   # eq 5-38
    # at S_t the predicted body amplitude equals the static deflection
    at_threshold = dfa.limit_cycle(M, lift.saturation_threshold)
    assert at_threshold.body_amplitude_m == pytest.approx(lift.static_deflection_m, rel=1e-9)


def test_dfa_prediction_within_2_percent_of_fixed_foot_simulation():
    rows = dfa.self_check(M, saturations=(0.005, 0.01, 0.02))
    for row in rows:
        assert abs(row.amplitude_error) < 0.02, row
        assert abs(row.body_amplitude_error) < 0.02, row
        assert abs(row.frequency_error) < 0.01, row
    per_s = [r.measured.amplitude / r.saturation for r in rows]
    assert max(per_s) / min(per_s) - 1.0 < 0.02     # amplitude proportional to S


def test_simulation_without_saturation_effect_grows():
    # with S huge the saturation never bites: the loop is linear and unstable (N = 1 lies
    # inside region 1 of Fig 5.9), so the oscillation grows without bound
    run = dfa.simulate_fixed_foot(M, 1e9, duration_s=6.0, initial_body_position_m=1e-6)
    early = np.abs(run.body_position_m[run.time_s < 1.0]).max()
    late = np.abs(run.body_position_m[run.time_s > 5.0]).max()
    assert late > 20.0 * early


def test_bad_inputs_name_the_value():
    with pytest.raises(ValueError, match='saturation'):
        dfa.limit_cycle(M, 0.0)
    with pytest.raises(ValueError, match='annulus_area_m2'):
        dfa.with_overrides(M, annulus_area_m2=2e-4)
    with pytest.raises(ValueError, match='mass_kg'):
        dfa.with_overrides(M, mass_kg=-1.0)
    with pytest.raises(ValueError, match='dt_s'):
        dfa.simulate_fixed_foot(M, 0.01, dt_s=0.01)


def test_fixed_foot_spring_returns_to_natural_length_at_the_threshold():
    """Figs 5.14/5.15: with the foot fixed, the spring extension y - x reaches the static
    deflection Δl (foot would lift off) at S_t; S = 0.01 stays below, S = 0.02 exceeds it."""
    lift = dfa.lift_off_threshold(M)
    peaks = {}
    for s_lim in (0.01, lift.saturation_threshold, 0.02):
        run = dfa.simulate_fixed_foot(M, s_lim, duration_s=40.0)
        late = run.time_s > 30.0
        peaks[s_lim] = np.max(run.body_position_m[late] - run.actuator_position_m[late])
    assert peaks[0.01] < 0.9 * lift.static_deflection_m
    assert peaks[lift.saturation_threshold] == pytest.approx(lift.static_deflection_m,
                                                             rel=0.01)
    assert peaks[0.02] > 1.3 * lift.static_deflection_m
