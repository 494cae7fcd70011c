"""Sensor emulation, calibration and the PI controller."""
import math

import numpy as np
import pytest

from bbh_core.control.demand import make_demand
from bbh_core.control.pi import PiPositionController
from bbh_core.daq import Calibration, CommandRejected, MeasuredState, SensorEmulator, quantise


def test_potentiometer_zero_at_mid_stroke_and_5v_per_100mm(bbh1):
    s = SensorEmulator(bbh1)
    v = s.analog_inputs_v(np.array([0.0]), np.array([0.0]))
    assert v[0] == 0.0
    v = s.analog_inputs_v(np.array([0.02]), np.array([0.0]))
    assert v[0] == pytest.approx(1.0, abs=2 * 20 / 65536)      # Table 3.6: 0.05 V/mm


def test_pressure_transducer_32_bar_per_volt_and_range(bbh1):
    s = SensorEmulator(bbh1)
    v = s.analog_inputs_v(np.array([0.0]), np.array([96.0e5]))
    assert v[1] == pytest.approx(3.0, abs=1e-3)                  # §3.1.3.3
    v = s.analog_inputs_v(np.array([0.0]), np.array([200.0e5]))
    assert v[1] == pytest.approx(5.0, abs=1e-3)                  # clipped at full scale


def test_calibration_round_trip_within_one_lsb(bbh1):
    s, c = SensorEmulator(bbh1), Calibration(bbh1)
    y, p = np.array([-0.0123]), np.array([87.6e5])
    m = c.to_si(s.analog_inputs_v(y, p))
    lsb = 20.0 / 65536
    assert abs(m.piston_position_m[0] - y[0]) <= lsb / 50.0
    assert abs(m.piston_pressure_pa[0] - p[0]) <= lsb * 32e5


def test_drive_to_volts_clamps_to_10v(bbh1):
    c = Calibration(bbh1)
    assert c.drive_to_outputs_v(np.array([0.5]))[0] == pytest.approx(5.0, abs=1e-3)
    assert c.drive_to_outputs_v(np.array([3.0]))[0] == pytest.approx(10.0, abs=1e-3)
    assert c.drive_to_outputs_v(np.array([-3.0]))[0] == pytest.approx(-10.0, abs=1e-3)


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_non_finite_command_rejected(bbh1, bad):
    with pytest.raises(CommandRejected, match='leg'):
        Calibration(bbh1).drive_to_outputs_v(np.array([bad]))


def test_quantise_lsb():
    assert quantise(np.array([1e-5]), 16, 10.0)[0] == 0.0
    assert quantise(np.array([20.0]), 16, 10.0)[0] < 10.0


def _pi(kind='constant', **kw):
    values = {'pi_position.kp_per_m': 200.0, 'pi_position.ki_per_s_m': 200.0,
              'demand.kind': kind, **kw}
    return PiPositionController.from_values(values, 1, 0.001)


def test_pi_proportional_and_integral_action():
    c = _pi(**{'demand.offset_m': 0.001})
    u0 = c.update(MeasuredState(np.array([0.0]), np.array([0.0])), 0.0)
    assert u0[0] == pytest.approx(0.2)                 # K_p e = 200 * 1 mm
    for k in range(1, 1001):
        u = c.update(MeasuredState(np.array([0.0]), np.array([0.0])), k * 0.001)
    assert u[0] == pytest.approx(0.2 + 200 * 0.001 * 1.0, rel=1e-2)  # + K_i * e * 1 s


def test_pi_saturates_and_unwinds_integral():
    c = _pi(**{'demand.offset_m': 0.02})
    for k in range(500):
        u = c.update(MeasuredState(np.array([0.0]), np.array([0.0])), k * 0.001)
    assert u[0] == 1.0
    assert abs(c.integral_m_s[0]) < 1e-6       # driven to zero while saturated (§3.3.1)


def test_square_and_sine_demands():
    sq = make_demand({'demand.kind': 'square', 'demand.amplitude_m': 0.01,
                      'demand.frequency_hz': 0.5, 'demand.start_s': 1.0})
    assert sq(0.5) == 0.0 and sq(1.2) == 0.01 and sq(2.2) == -0.01
    sn = make_demand({'demand.kind': 'sine', 'demand.amplitude_m': 0.002,
                      'demand.frequency_hz': 1.0})
    assert sn(0.25) == pytest.approx(0.002)
