"""The per-period fast paths equal the array forms they replace, bit for bit.

The 1 kHz loop (sensor emulation, DAC conversion, modal PI loop, filtered
derivative, encoder decoding, soft limits, plant snapshot) runs element by
element in plain floats or numba kernels; each test feeds the fast path and
the plain numpy form of the same equations with the same inputs, including
saturated and clipped cases, and asserts identical results.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from bbh_core.control.modal import ModalGains, ModalLoop
from bbh_core.daq import Calibration, SensorEmulator, quantise
from bbh_core.encoders import EncoderDecoder, wrap_delta
from bbh_core.estimation.signals import FilteredDerivative
from bbh_core.plant import make_plant
from bbh_core.safety import SafetyLimits, SafetySupervisor

RNG = np.random.default_rng(20261213)


def test_adc_sample_equals_the_array_form(bbh2):
    """Pots saturate at ±2.5 V (Table 3.6), pressures at 0-5 V (Table 3.8), 16-bit ADC."""
    sens = SensorEmulator(bbh2)
    s, d = bbh2.sensors, bbh2.daq
    lim = 0.5 * s.pot_range_m * s.pot_volts_per_m
    for _ in range(200):
        y = RNG.uniform(-0.08, 0.08, 3)               # beyond the ±50 mm pot range too
        p = RNG.uniform(-10e5, 200e5, 3)               # below 0 and above 160 bar too
        a = np.zeros(d.analog_in_channels)
        a[list(d.position_channels)] = np.clip(y * s.pot_volts_per_m, -lim, lim)
        a[list(d.pressure_channels)] = np.clip(p / s.pressure_pa_per_v, 0.0, s.pressure_max_v)
        ref = quantise(a, d.converter_bits, d.converter_range_v)
        assert np.array_equal(sens.analog_inputs_v(y, p), ref)
    assert np.abs(sens.analog_inputs_v(np.full(3, 0.08), np.zeros(3))).max() <= lim


def test_dac_output_equals_the_array_form(bbh2):
    """Drive -> ±10 V clamp (Table 3.5) -> 16-bit DAC; scalar dither (fast) = array dither."""
    cal = Calibration(bbh2)
    for _ in range(200):
        drive = RNG.uniform(-1.5, 1.5, 3)              # clamped beyond ±1 (10 V)
        dither = float(RNG.uniform(-1.0, 1.0))
        fast = cal.drive_to_outputs_v(drive, dither)
        ref = cal.drive_to_outputs_v(drive, np.full(3, dither))   # numpy path
        assert np.array_equal(fast, ref)
    assert np.abs(cal.drive_to_outputs_v(np.full(3, 2.0))).max() <= 10.0


def _modal_reference(loop, integral, average_demand_m, feedforward, y, dither):
    """The array form of the modal PI step (Fig 4.11, §3.3.1 anti-windup)."""
    i1, i2 = loop.legs
    ym = np.array([0.5 * (y[i1] + y[i2]), y[i1] - y[i2], y[loop.hip] if loop.hip is not None
                   else 0.0])
    e = np.array([average_demand_m, loop.roll_demand_m, loop.hip_demand_m]) - ym
    if loop.hip is None:
        e[2] = 0.0
    um = loop.kp * e + loop.ki * integral
    um[0] += feedforward
    raw = np.zeros(loop.n)
    raw[i1] = um[0] + 0.5 * um[1] + dither
    raw[i2] = um[0] - 0.5 * um[1] + dither
    if loop.hip is not None:
        raw[loop.hip] = um[2]
    lim = loop.output_limit
    leg_sat = abs(raw[i1]) > lim or abs(raw[i2]) > lim
    sat = np.array([leg_sat, leg_sat, loop.hip is not None and abs(raw[loop.hip]) > lim])
    new_integral = np.where(sat, integral * loop._decay, integral + e * loop.dt_s)
    return np.clip(raw, -lim, lim), new_integral


@pytest.mark.parametrize('hip', [2, None])
def test_modal_loop_update_equals_the_array_form(hip):
    gains = ModalGains(320.0, 120.0, 250.0, 90.0, 300.0, 110.0)      # Table 5.2 and others
    loop = ModalLoop(3, (0, 1), hip, gains, 0.001, 0.002, 1.0, 0.02, 0.1, 120.0, 1e-3)
    saturated = 0
    for k in range(400):
        y = RNG.uniform(-0.01, 0.01, 3)
        demand, ff = float(RNG.uniform(-0.005, 0.005)), float(RNG.uniform(-0.5, 0.5))
        integral = RNG.uniform(-2e-3, 2e-3, 3) * (k % 3)              # reaches saturation too
        loop.integral_m_s = integral.copy()
        t_s = k * 1e-3
        dither = 0.1 * math.sin(2.0 * math.pi * 120.0 * (t_s - 0.0))   # origin: first update
        ref_u, ref_i = _modal_reference(loop, integral, demand, ff, y, dither)
        u = loop.update(demand, ff, y, t_s)
        assert np.array_equal(u, ref_u) and np.array_equal(loop.integral_m_s, ref_i)
        saturated += int(np.abs(ref_u).max() >= 1.0)
    assert saturated > 20                                  # the anti-windup branch was taken
    with pytest.raises(ValueError, match='need 3 piston positions'):
        loop.update(0.0, 0.0, np.zeros(2), 0.0)


def test_filtered_derivative_vector_path_equals_the_array_path():
    """v_k = a v_{k-1} + (1 - a)(x_k - x_{k-1})/dt, fed as (3,) (fast) and as (3, 1)."""
    fast, ref = FilteredDerivative(1e-3, 50.0), FilteredDerivative(1e-3, 50.0)
    x = np.cumsum(RNG.normal(0.0, 1e-4, (500, 3)), axis=0)
    for row in x:
        assert np.array_equal(fast.update(row), ref.update(row[:, None])[:, 0])
    ramp = FilteredDerivative(1e-3, 50.0)
    for k in range(400):
        v = ramp.update([2e-3 * k, -1e-3 * k, 0.0])           # 2 mm/s and -1 mm/s ramps
    assert v == pytest.approx([2.0, -1.0, 0.0], abs=1e-9)


def test_filtered_derivative_of_one_buffer_rewritten_in_place():
    """The derivative keeps its own copy of the last sample: a caller that rewrites one
    input buffer every period gets what fresh arrays give."""
    rng = np.random.default_rng(7)       # own generator: RNG's sequence stays the other tests'
    fresh, reused = FilteredDerivative(1e-3, 50.0), FilteredDerivative(1e-3, 50.0)
    buf = np.zeros(3)
    for row in np.cumsum(rng.normal(0.0, 1e-4, (200, 3)), axis=0):
        buf[:] = row
        assert np.array_equal(reused.update(buf), fresh.update(row.copy()))


def test_mass_matrix_over_ancestor_columns_equals_the_dense_sums(bbh2_values):
    """M and h summed over each body's ancestor columns only = the sums over all n columns
    (the skipped terms are exact zeros), bit for bit, at random states of the planar BBH2."""
    from bbh_core.mechanics import mass_matrix_and_bias
    from bbh_core.params import RobotParams
    plant = make_plant(RobotParams.from_values(dict(bbh2_values, **{'robot.rig': 'planar'})))
    t, n = plant.tree, plant.n
    dense = np.zeros_like(t.columns)
    dense[:, 0] = n
    dense[:, 1:] = np.arange(n)
    assert (t.columns[:, 0] < n).any()                   # the legs do not move each other
    rng = np.random.default_rng(8)
    for _ in range(50):
        t.update(plant.y[:n] + rng.normal(0.0, 0.2, n), rng.normal(0.0, 2.0, n))
        m, h = t.mass_matrix(9.81)
        m_dense, h_dense = np.zeros((n, n)), np.zeros(n)
        mass_matrix_and_bias(t.mass, t.com, t.inertia, 9.81, t.phi, t.org, t.omega, t.vorg,
                             t.aorg, t.jo, t.jw, dense, m_dense, h_dense, np.zeros(2),
                             np.zeros(2), np.zeros(2), np.zeros((2, n)))
        assert np.array_equal(m, m_dense) and np.array_equal(h, h_dense)


def test_encoder_decoder_equals_the_wrap_delta_form():
    """24-bit counters (Table 3.10) unwrapped across the wrap, 8000 counts/rev (§3.1.3.2)."""
    dec = EncoderDecoder([0, 1], 8000, 24)
    raw = np.array([(1 << 24) - 30, 5], dtype=np.int64)
    count = raw.copy()
    last = raw.copy()
    dec.update(np.concatenate([raw, [0, 0]]).astype(np.uint32))
    for _ in range(300):
        raw = (raw + RNG.integers(-40, 40, 2)) % (1 << 24)
        count = count + wrap_delta(raw, last, 24)
        last = raw
        angles = dec.update(np.concatenate([raw, [7, 9]]).astype(np.uint32))
        assert np.array_equal(angles, count * dec.rad_per_count + dec.offset_rad)
    assert dec.rad_per_count == pytest.approx(2.0 * math.pi / 8000, rel=1e-15)
    assert count.max() >= 1 << 24 or count.min() < 0          # it crossed the wrap


def test_soft_limits_loop_equals_the_array_form():
    sup = SafetySupervisor(['a', 'b', 'c'], SafetyLimits(3, 0.04, 0.002, 2.5, 5.0, 0.1))
    edge = 0.04 - 0.002
    refused = 0
    for _ in range(300):
        y = RNG.uniform(-0.041, 0.041, 3)
        d = RNG.uniform(-1.0, 1.0, 3)
        into = ((y >= edge) & (d > 0.0)) | ((y <= -edge) & (d < 0.0))
        ref = np.where(into, 0.0, d)
        assert np.array_equal(sup.apply_soft_limits(d, y), ref)
        refused += int(into.sum())
    assert refused > 0 and sup.counters.soft_limit_refusals == refused


def test_snapshot_fields_are_copies_of_the_plant_outputs(bbh2):
    """The snapshot keeps the values of its instant after the plant moves on."""
    plant = make_plant(bbh2)
    for _ in range(50):
        plant.step_period(np.zeros(3))
    snap = plant.snapshot()
    kept = {k: np.copy(v) for k, v in vars(snap).items() if isinstance(v, np.ndarray)}
    n = plant.n
    js = slice(plant._joint_slice.start, n)
    assert np.array_equal(snap.joint_position, plant.y[:n][js])
    assert np.array_equal(snap.joint_velocity, plant.y[n:2 * n][js])
    assert np.array_equal(snap.piston_position_m, plant._act_out[:, 0])
    for _ in range(50):
        plant.step_period(np.full(3, 2.0))
    for k, v in kept.items():
        assert np.array_equal(getattr(snap, k), v), k
    assert not np.array_equal(plant.snapshot().piston_position_m, snap.piston_position_m)


def test_plant_drive_non_finite_entries_are_null(bbh2):
    """A NaN valve voltage is integrated as 0 V, as before the finiteness shortcut."""
    a, b = make_plant(bbh2), make_plant(bbh2)
    a.step_period(np.array([1.0, np.nan, -1.0]))
    b.step_period(np.array([1.0, 0.0, -1.0]))
    assert np.array_equal(a.y, b.y)



@pytest.mark.parametrize('rig', ['vertical', 'planar', 'pinned_foot'])
def test_sensed_truth_equals_the_snapshot_fields(bbh2_values, rig):
    """The in-process loop's ground truth is the snapshot's, field for field."""
    from bbh_core.params import RobotParams
    values = dict(bbh2_values, **{'robot.rig': rig})
    plant = make_plant(RobotParams.from_values(values))
    for k in range(120):
        plant.step_period(np.array([2.0, 2.0, 0.0]) if k > 60 else np.zeros(3))
        truth, snap = plant.sensed_truth(), plant.snapshot()
        for name in truth._fields:
            assert np.array_equal(getattr(truth, name), getattr(snap, name)), (rig, name)
    assert truth.in_contact.any()                       # standing on the ground


def test_legs_state_kernel_equals_leg_state():
    """Eqs 4-1..4-4 for both legs in one kernel call = the scalar leg_state, bit for bit."""
    from bbh_core.estimation.kinematics import ArticulatedLegKinematics, legs_state
    kin = ArticulatedLegKinematics()
    ls, feet = np.empty(2), np.empty((2, 2))
    for _ in range(500):
        y = RNG.uniform(-0.03, 0.03, 3)
        alpha = RNG.uniform(-0.3, 0.3, 2)
        phi, pitch = float(RNG.uniform(-1.2, -0.4)), float(RNG.uniform(-0.5, 0.5))
        bend = float(RNG.choice([-1.0, 1.0]))
        hx, hy = -0.1917, -0.0444
        cp, sp = math.cos(pitch), math.sin(pitch)
        legs_state(y, np.array([0, 1]), alpha, phi, bend, -0.155, 0.01, kin.legs_state_consts,
                   hx, hy, cp, sp, ls, feet)
        for i in range(2):
            l_s, fx, fy = kin.leg_state(float(y[i]), float(alpha[i]), phi, bend, -0.155, 0.01)
            bx, by = fx + hx, fy + hy
            assert ls[i] == l_s
            assert (feet[i, 0], feet[i, 1]) == (cp * bx - sp * by, sp * bx + cp * by)
    assert float(kin.spring_displacement_m(0.0, 0.0)) == pytest.approx(0.0, abs=1e-15)
