"""Component models against hand-computed values (thesis §3.2.1, Table 3.11)."""
import math

import pytest

from bbh_core import hydraulics as hy

KV = 4.89e-8      # Table 3.11
PS = 160.0e5      # Table 3.11
AP, AA = 1.13e-4, 0.63e-4


def test_valve_flow_half_open_matches_orifice_equation():
    # eq 3-5: Q = K_v X sqrt(P_s - P_a) = 4.89e-8 * 0.5 * sqrt(64e5) = 6.185e-5 m^3/s
    q = hy.valve_flow_m3_s(0.5, 96.0e5, PS, 0.0, KV, 1.0e4)
    assert q == pytest.approx(4.89e-8 * 0.5 * math.sqrt(64.0e5), rel=1e-6)
    assert q == pytest.approx(6.185e-5, rel=1e-3)


def test_valve_flow_negative_spool_drains_to_tank():
    q = hy.valve_flow_m3_s(-0.25, 90.0e5, PS, 0.0, KV, 1.0e4)
    assert q == pytest.approx(-KV * 0.25 * math.sqrt(90.0e5), rel=1e-6)


def test_valve_rated_flow_matches_datasheet():
    # Table 3.2: 5 L/min rated at 70 bar valve drop, i.e. 35 bar per metering edge
    q_l_min = hy.valve_flow_m3_s(1.0, PS - 35.0e5, PS, 0.0, KV, 1.0e4) * 60e3
    assert q_l_min == pytest.approx(5.0, rel=0.12)


def test_regularised_root_is_smooth_odd_and_monotonic():
    f = hy.signed_sqrt_regularised
    assert f(0.0, 1e4) == 0.0
    assert f(-5e4, 1e4) == pytest.approx(-f(5e4, 1e4))
    xs = [i * 500.0 for i in range(-100, 101)]
    ys = [f(x, 1e4) for x in xs]
    assert all(b > a for a, b in zip(ys, ys[1:]))
    assert f(1e6, 1e4) == pytest.approx(1e3, rel=1e-4)


def test_accumulator_pressure_follows_adiabatic_law():
    # eqs 3-8, 3-9 with P_0 = 40 bar, V_0 = 0.075 L, P_m = 95.8 bar, n = 1.4
    vm = 7.5e-5 * 40e5 / 95.8e5
    assert hy.accumulator_pressure_pa(vm, 95.8e5, vm, 1.4) == pytest.approx(95.8e5)
    # compressing the gas by 10% raises the pressure by 1.1111^1.4
    p = hy.accumulator_pressure_pa(0.9 * vm, 95.8e5, vm, 1.4)
    assert p == pytest.approx(95.8e5 * (1 / 0.9) ** 1.4, rel=1e-9)
    assert hy.accumulator_gas_volume_m3(p, 95.8e5, vm, 1.4) == pytest.approx(0.9 * vm)


def test_compliant_elastance_matches_paper1_table3():
    # Paper 1 Table 3: E_c = n P_m / V_m = 4.24e11 N/m^5 (compliant) at the working point
    pm = (PS * AA + 7.0 * 9.81) / AP          # ~95 bar, the pressure holding a 7 kg load
    vm = 7.5e-5 * 40e5 / pm
    e = hy.elastance_n_per_m5(pm, 0.0, 1.4e9, True, pm, vm, 7.5e-5, 1.4)
    assert e == pytest.approx(4.24e11, rel=0.02)


def test_stiff_elastance_is_oil_only():
    # Paper 1 Table 3: stiff system B / V_t = 1.99e14 N/m^5
    e = hy.elastance_n_per_m5(90e5, 7.0e-6, 1.4e9, False, 1.0, 0.0, 0.0, 1.0)
    assert e == pytest.approx(1.99e14, rel=0.01)


def test_capacitance_is_derivative_of_gas_volume():
    vm, pm = 3.3e-5, 90e5
    p, dp = 100e5, 1.0
    num = -(hy.accumulator_gas_volume_m3(p + dp, pm, vm, 1.4)
            - hy.accumulator_gas_volume_m3(p - dp, pm, vm, 1.4)) / (2 * dp)
    c = hy.hydraulic_capacitance_m3_per_pa(p, 0.0, 1.4e9, True, pm, vm, 7.5e-5, 1.4)
    assert c == pytest.approx(num, rel=1e-5)


def test_empty_accumulator_leaves_only_oil_compliance():
    vm, pm = 3.3e-5, 90e5
    c = hy.hydraulic_capacitance_m3_per_pa(20e5, 7e-6, 1.4e9, True, pm, vm, 7.5e-5, 1.4)
    assert c == pytest.approx(7e-6 / 1.4e9)


def test_friction_saturates_at_coulomb_level():
    # eqs 3-3, 3-4 with F_c = 105 N (§3.3.1)
    assert hy.friction_force_n(1e-4, 105.0, 1.05e5, 0.0) == pytest.approx(10.5)
    assert hy.friction_force_n(0.5, 105.0, 1.05e5, 0.0) == 105.0
    assert hy.friction_force_n(-0.5, 105.0, 1.05e5, 0.0) == -105.0
    # the linear viscous term adds b*v on top of the saturated Coulomb part
    assert hy.friction_force_n(0.5, 105.0, 1.05e5, 300.0) == pytest.approx(105.0 + 150.0)
    assert hy.friction_force_n(1e-4, 105.0, 1.05e5, 300.0) == pytest.approx(10.5 + 0.03)


def test_force_balance_regenerative_circuit():
    # eq 3-1: F_h = P_c A_p - P_s A_a - F_f
    assert hy.hydraulic_force_n(100e5, PS, AP, AA, 5.0) == pytest.approx(
        100e5 * AP - PS * AA - 5.0)


def test_hose_drop_inverts_square_root_law():
    kh = 2.0e-7
    q = 5.0e-5
    dp = hy.hose_pressure_drop_pa(q, kh)
    assert kh * math.sqrt(dp) == pytest.approx(q)        # eq 3-10
    assert hy.hose_pressure_drop_pa(-q, kh) == pytest.approx(-dp)


def test_backlash_holds_inside_band_and_follows_outside():
    b = 0.0
    b = hy.backlash(b, 0.05, 0.2)
    assert b == 0.0                       # inside the +/-0.1 A play
    b = hy.backlash(b, 0.3, 0.2)
    assert b == pytest.approx(0.2)        # follows, lagging by half the width
    b = hy.backlash(b, 0.15, 0.2)
    assert b == pytest.approx(0.2)        # reversal inside the play: holds
    b = hy.backlash(b, -0.3, 0.2)
    assert b == pytest.approx(-0.2)


def test_end_stop_only_pushes_back():
    assert hy.end_stop_force_n(0.0395, 0.0, 0.039, 1e6, 2e3) == pytest.approx(-500.0)
    assert hy.end_stop_force_n(0.0395, -1.0, 0.039, 1e6, 2e3) == 0.0   # never pulls
    assert hy.end_stop_force_n(-0.0395, 0.0, 0.039, 1e6, 2e3) == pytest.approx(500.0)
    assert hy.end_stop_force_n(0.01, 3.0, 0.039, 1e6, 2e3) == 0.0
