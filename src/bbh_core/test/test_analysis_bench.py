"""Tests of the BBH1 bench analysis (thesis §3.3, Paper 1 §4-5) on synthetic traces."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from bbh_core.analysis import (
    BenchMetrics,
    analyse_bench,
    elastance_compliant_n_per_m5,
    error_time_integral_theory_m_s,
    holding_pressure_pa,
    valve_cx_m3_per_s,
)

DT_S = 1e-3
A_P_M2 = 1.13e-4                       # Table 3.11
A_A_M2 = 0.63e-4
P_S_PA = 160e5
LOAD_KG = 7.6
G_M_S2 = 9.81
ADC_STEP_M = 20.0 / 2 ** 16 / 50.0     # 16 bit over +/-10 V, 50 V/m pot: ~6.1 um
P_HOLD_PA = (P_S_PA * A_A_M2 + LOAD_KG * G_M_S2) / A_P_M2

# Square-wave bench run (Fig 3.19/3.20) with two stalls:
#   (stall start [s], stall length [s], error held [m], pressure rise [Pa])
STALL_UP = (0.984, 0.25, 0.4e-3, 105.0 / A_P_M2)     # F_c = 105 N (§3.3.1)
STALL_DOWN = (1.988, 0.20, -0.3e-3, -70.0 / A_P_M2)


def square_wave_trace(duration_s: float = 3.0, speed_m_s: float = 25e-3,
                      tau_s: float = 0.02) -> tuple[np.ndarray, ...]:
    """Demand steps 0 -> 5 mm at 0.8 s and back at 1.8 s.

    The piston moves at ``speed_m_s``, sticks short of the demand by the
    stall error while the pressure ramps linearly by the stall's rise, then
    breaks away (exponential approach, time constant ``tau_s``) while the
    pressure relaxes back to the holding pressure.  Returns
    (t_s, demand_m, position_m, pressure_pa), each shape (N,).
    """
    t = np.arange(0.0, duration_s, DT_S)
    demand = np.where((t >= 0.8) & (t < 1.8), 5e-3, 0.0)
    position = np.zeros_like(t)
    pressure = np.full_like(t, P_HOLD_PA)
    legs = [(0.8, 0.0, 5e-3, STALL_UP), (1.8, 5e-3, 0.0, STALL_DOWN)]
    for k, (t_step, x_from, x_to, (t_stall, t_len, e_hold, rise)) in enumerate(legs):
        t_next = legs[k + 1][0] if k + 1 < len(legs) else duration_s
        x_stall = x_to - e_hold
        sgn = math.copysign(1.0, x_to - x_from)
        assert abs(t_step + abs(x_stall - x_from) / speed_m_s - t_stall) < 1e-9
        t_break = t_stall + t_len
        move = (t >= t_step) & (t < t_stall)
        position[move] = x_from + sgn * speed_m_s * (t[move] - t_step)
        stuck = (t >= t_stall) & (t < t_break)
        position[stuck] = x_stall
        pressure[stuck] = P_HOLD_PA + rise * (t[stuck] - t_stall) / t_len
        after = (t >= t_break) & (t < t_next)
        decay = np.exp(-(t[after] - t_break) / tau_s)
        position[after] = x_to - e_hold * decay
        pressure[after] = P_HOLD_PA + rise * decay
    return t, demand, position, pressure


def quantise(position_m: np.ndarray, seed: int = 1) -> np.ndarray:
    """16-bit ADC reading of the position with half-a-step rms noise before conversion."""
    rng = np.random.default_rng(seed)
    noisy = position_m + rng.normal(0.0, 0.5 * ADC_STEP_M, position_m.shape)
    return np.round(noisy / ADC_STEP_M) * ADC_STEP_M


def sine_trace(duration_s: float = 4.0, lag_s: float = 0.1) -> tuple[np.ndarray, ...]:
    """Frictionless smooth tracking of a 5 mm, 0.5 Hz sinusoid (lag + 5 % amplitude loss)."""
    t = np.arange(0.0, duration_s, DT_S)
    w = 2.0 * math.pi * 0.5
    demand = 5e-3 * np.sin(w * t)
    position = 0.95 * 5e-3 * np.sin(w * (t - lag_s))
    accel = -w ** 2 * position
    pressure = P_HOLD_PA + LOAD_KG * accel / A_P_M2     # eq 1 with F_f = 0
    return t, demand, position, pressure


def check_square_wave_stalls(metrics: BenchMetrics, rel: float = 0.02) -> None:
    assert metrics.stall_count == 2 == len(metrics.stalls)
    for stall, (t_stall, t_len, e_hold, rise) in zip(metrics.stalls, (STALL_UP, STALL_DOWN)):
        assert stall.start_s == pytest.approx(t_stall, abs=3e-3)
        assert stall.end_s == pytest.approx(t_stall + t_len, abs=3e-3)
        assert stall.duration_s == pytest.approx(t_len, abs=5e-3)
        assert stall.friction_estimate_n == pytest.approx(abs(rise) * A_P_M2, rel=rel)
        assert stall.pressure_rise_pa == pytest.approx(rise, rel=rel)
        assert stall.error_time_integral_m_s == pytest.approx(e_hold * t_len, rel=rel)
        assert stall.mean_error_m == pytest.approx(e_hold, rel=rel)
        assert stall.direction == (1 if e_hold > 0 else -1)
    assert metrics.median_friction_estimate_n == pytest.approx(
        np.median([abs(STALL_UP[3]), abs(STALL_DOWN[3])]) * A_P_M2, rel=rel)
    assert metrics.total_stall_time_s == pytest.approx(STALL_UP[1] + STALL_DOWN[1], abs=1e-2)


# ----------------------------------------------------------------- detection

def test_square_wave_stalls_are_found_with_friction_and_error_time_integral():
    t, demand, position, pressure = square_wave_trace()
    metrics = analyse_bench(t, demand, position, pressure, A_P_M2)
    check_square_wave_stalls(metrics)
    assert metrics.stalls[0].friction_estimate_n == pytest.approx(105.0, rel=0.02)
    assert metrics.tracking_max_error_m == pytest.approx(5e-3, rel=1e-6)


def test_stall_at_a_reversal_is_flagged():
    """Moving up, stuck while the demand comes back down; pressure falls by 2 F_c / A_p."""
    t = np.arange(0.0, 2.0, DT_S)
    t_stop, t_break, x_stop = 0.8, 1.1, 5e-3
    position = np.where(t < t_stop, x_stop - 25e-3 * (t_stop - t), x_stop)
    after = t >= t_break
    position[after] = x_stop - 25e-3 * (t[after] - t_break)
    demand = position + 0.5e-3                                  # lead while moving up
    stuck = (t >= t_stop) & (t < t_break)
    demand[stuck] = x_stop - 2e-3 * (t[stuck] - t_stop) / (t_break - t_stop)
    demand[after] = position[after] - 0.5e-3
    rise = -2.0 * 105.0 / A_P_M2
    pressure = np.full_like(t, P_HOLD_PA + 105.0 / A_P_M2)
    pressure[stuck] += rise * (t[stuck] - t_stop) / (t_break - t_stop)
    pressure[after] += rise
    metrics = analyse_bench(t, demand, quantise(position), pressure, A_P_M2)
    assert metrics.stall_count == 1
    stall = metrics.stalls[0]
    assert stall.direction == -1 and stall.reversal
    # the stall counts from when the demand is min_error_m (0.05 mm) below the piston
    slope_m_s = 2e-3 / (t_break - t_stop)
    t_start = t_stop + 0.05e-3 / slope_m_s
    ramp_part = (t_break - t_start) / (t_break - t_stop)
    assert stall.friction_estimate_n == pytest.approx(2.0 * 105.0 * ramp_part, rel=0.02)
    # per friction swing: a reversal swings the friction from -F_c to +F_c
    assert stall.coulomb_friction_estimate_n == pytest.approx(0.5 * stall.friction_estimate_n)
    assert stall.coulomb_error_time_integral_m_s == pytest.approx(
        0.5 * abs(stall.error_time_integral_m_s))
    assert stall.start_s == pytest.approx(t_start, abs=3e-3)
    assert stall.end_s == pytest.approx(t_break, abs=3e-3)
    expected = -0.5 * slope_m_s * ((t_break - t_stop) ** 2 - (t_start - t_stop) ** 2)
    assert stall.error_time_integral_m_s == pytest.approx(expected, rel=0.02)
    assert not any(s.reversal for s in analyse_bench(*square_wave_trace(), A_P_M2).stalls)


def test_adc_quantisation_and_pressure_noise_do_not_break_detection():
    t, demand, position, pressure = square_wave_trace()
    rng = np.random.default_rng(7)
    noisy_pressure = pressure + rng.normal(0.0, 2e3, pressure.shape)     # 0.02 bar rms
    metrics = analyse_bench(t, demand, quantise(position), noisy_pressure, A_P_M2)
    check_square_wave_stalls(metrics)


def test_smooth_tracking_has_no_stalls():
    t, demand, position, pressure = sine_trace()
    metrics = analyse_bench(t, demand, position, pressure, A_P_M2)
    assert metrics.stall_count == 0 and metrics.stalls == ()
    assert math.isnan(metrics.median_friction_estimate_n)
    assert metrics.total_stall_time_s == 0.0
    window = t >= 0.5
    err = demand[window] - position[window]
    assert metrics.tracking_rms_error_m == pytest.approx(float(np.sqrt(np.mean(err ** 2))))


def test_quantised_smooth_tracking_and_quantised_rest_have_no_stalls():
    t, demand, position, pressure = sine_trace()
    assert analyse_bench(t, demand, quantise(position), pressure, A_P_M2).stall_count == 0
    # at rest on the demand, ADC toggling is neither motion nor a stall
    rest = np.full_like(t, 1.234e-3)
    assert analyse_bench(t, rest, quantise(rest), np.full_like(t, P_HOLD_PA),
                         A_P_M2).stall_count == 0


def test_stuck_piston_without_pressure_build_up_is_not_a_friction_stall():
    t, demand, position, pressure = square_wave_trace()
    flat = np.full_like(t, P_HOLD_PA)
    assert analyse_bench(t, demand, position, flat, A_P_M2).stall_count == 0
    # pressure falling while the error asks for more force: not pushing towards the demand
    wrong = 2.0 * P_HOLD_PA - pressure
    assert analyse_bench(t, demand, position, wrong, A_P_M2).stall_count == 0


def test_non_monotonic_pressure_is_rejected():
    t, demand, position, pressure = square_wave_trace()
    t0, t_len, _, rise = STALL_UP
    stuck = (t >= t0) & (t < t0 + t_len)
    wobble = pressure.copy()
    wobble[stuck] += 2.0 * abs(rise) * np.sin(2 * math.pi * 12.0 * (t[stuck] - t0))
    metrics = analyse_bench(t, demand, position, wobble, A_P_M2)
    assert [round(s.start_s, 2) for s in metrics.stalls] == [round(STALL_DOWN[0], 2)]


def test_stall_reaching_end_of_record_or_starting_before_settle_is_ignored():
    t, demand, position, pressure = square_wave_trace()
    end = t < STALL_DOWN[0] + 0.1                       # record stops mid-stall
    metrics = analyse_bench(t[end], demand[end], position[end], pressure[end], A_P_M2)
    assert metrics.stall_count == 1 and metrics.stalls[0].direction == 1
    metrics = analyse_bench(t, demand, position, pressure, A_P_M2, settle_s=1.0)
    assert metrics.stall_count == 1 and metrics.stalls[0].direction == -1


def test_thresholds_control_detection():
    t, demand, position, pressure = square_wave_trace()
    assert analyse_bench(t, demand, position, pressure, A_P_M2,
                         min_stall_duration_s=0.22).stall_count == 1
    assert analyse_bench(t, demand, position, pressure, A_P_M2,
                         min_error_m=0.35e-3).stall_count == 1
    assert analyse_bench(t, demand, position, pressure, A_P_M2,
                         min_pressure_rise_pa=8e5).stall_count == 1


def test_dropped_samples_and_jitter_are_tolerated():
    t, demand, position, pressure = square_wave_trace()
    rng = np.random.default_rng(3)
    keep = rng.random(t.shape) > 0.05                   # 5 % of samples lost
    jitter = rng.uniform(-1e-4, 1e-4, t.shape)
    metrics = analyse_bench(t[keep] + jitter[keep], demand[keep], position[keep],
                            pressure[keep], A_P_M2)
    check_square_wave_stalls(metrics)


def test_to_dict_is_json_friendly():
    t, demand, position, pressure = square_wave_trace()
    d = analyse_bench(t, demand, position, pressure, A_P_M2).to_dict()
    text = json.dumps(d, allow_nan=False)
    back = json.loads(text)
    assert back['stall_count'] == 2 and len(back['stalls']) == 2
    assert {'tracking_rms_error_m', 'tracking_max_error_m', 'median_friction_estimate_n',
            'median_error_time_integral_m_s', 'total_stall_time_s'} <= set(back)
    assert back['stalls'][0]['direction'] == 1
    assert back['stalls'][0]['friction_estimate_n'] == pytest.approx(105.0, rel=0.02)
    t, demand, position, pressure = sine_trace()
    none = analyse_bench(t, demand, position, pressure, A_P_M2).to_dict()
    assert none['median_friction_estimate_n'] is None and none['stalls'] == []
    json.dumps(none, allow_nan=False)


# ----------------------------------------------------------------- input validation

def _good():
    t = np.arange(0.0, 1.0, DT_S)
    return {'t_s': t, 'demand_m': np.zeros_like(t), 'position_m': np.zeros_like(t),
            'pressure_pa': np.full_like(t, P_HOLD_PA), 'piston_area_m2': A_P_M2}


@pytest.mark.parametrize('name, value', [
    ('t_s', np.array([0.0])),
    ('t_s', np.r_[np.arange(0.0, 0.5, DT_S), np.arange(0.4, 0.9, DT_S)]),
    ('t_s', np.zeros((2, 500))),
    ('demand_m', np.zeros(10)),
    ('position_m', np.r_[np.zeros(999), np.nan]),
    ('pressure_pa', np.r_[np.inf, np.zeros(999)]),
    ('pressure_pa', ['a'] * 1000),
    ('piston_area_m2', 0.0),
    ('piston_area_m2', float('nan')),
])
def test_bad_arrays_raise_value_error_naming_the_argument(name, value):
    kwargs = _good()
    kwargs[name] = value
    with pytest.raises(ValueError, match=name):
        analyse_bench(**kwargs)


@pytest.mark.parametrize('name, value', [
    ('stall_velocity_m_s', 0.0), ('min_stall_duration_s', -1.0), ('min_error_m', float('nan')),
    ('settle_s', -0.1), ('settle_s', 5.0), ('smoothing_window_s', 0.0),
    ('min_pressure_rise_pa', -1.0), ('min_monotonicity', 1.5),
])
def test_bad_thresholds_raise_value_error_naming_the_argument(name, value):
    with pytest.raises(ValueError, match=name):
        analyse_bench(**_good(), **{name: value})


def test_two_samples_are_enough():
    m = analyse_bench([0.0, 1e-3], [0.0, 0.0], [0.0, 0.0], [1e5, 1e5], A_P_M2, settle_s=0.0)
    assert m.stall_count == 0 and m.tracking_rms_error_m == 0.0


# ----------------------------------------------------------------- linear theory, eqs 12-16

def test_holding_pressure_for_the_bench_load():
    assert holding_pressure_pa(P_S_PA, A_A_M2, A_P_M2, LOAD_KG, G_M_S2) == \
        pytest.approx(95.8e5, rel=1e-3)


def test_elastance_and_error_time_integral_match_paper_1_table_3():
    p_m = holding_pressure_pa(P_S_PA, A_A_M2, A_P_M2, LOAD_KG, G_M_S2)
    v_m = 7.5e-5 * 40e5 / p_m                                   # eq 9
    e_c = elastance_compliant_n_per_m5(1.4, p_m, v_m)
    assert e_c == pytest.approx(4.24e11, rel=0.02)              # Table 3
    c_x = valve_cx_m3_per_s(4.89e-8, P_S_PA, p_m)
    assert c_x == pytest.approx(4.89e-8 * math.sqrt(P_S_PA - p_m))
    integral = error_time_integral_theory_m_s(105.0, e_c, 200.0, c_x, A_P_M2)
    assert 8.4e-5 <= integral <= 8.9e-5                         # Table 3: 8.4e-2 mm s
    assert integral == pytest.approx(0.09e-3, rel=0.05)         # Fig 13: 0.09 mm s measured
    assert integral / 0.4e-3 == pytest.approx(0.21, abs=0.015)  # §5.2: 0.21 s at e_p = 0.4 mm


@pytest.mark.parametrize('call, name', [
    (lambda: elastance_compliant_n_per_m5(0.0, 1e6, 1e-5), 'adiabatic_index'),
    (lambda: elastance_compliant_n_per_m5(1.4, 1e6, -1e-5), 'mean_gas_volume_m3'),
    (lambda: valve_cx_m3_per_s(4.89e-8, 50e5, 95e5), 'supply_pa'),
    (lambda: error_time_integral_theory_m_s(105.0, 4e11, 0.0, 1e-4, A_P_M2), 'kp_per_m'),
    (lambda: error_time_integral_theory_m_s(-1.0, 4e11, 200.0, 1e-4, A_P_M2),
     'coulomb_friction_n'),
])
def test_theory_rejects_bad_arguments(call, name):
    with pytest.raises(ValueError, match=name):
        call()
