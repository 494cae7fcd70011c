"""Conversions of the hardware I/O path, each against its thesis source."""
import math

import numpy as np
import pytest

from bbh_core.comedi import DaqUnavailableError, open_comedi, raw_to_volts, volts_to_raw
from bbh_core.daq import Calibration, SensorEmulator
from bbh_core.encoders import EncoderDecoder, counts_per_rad, wrap_delta


def test_encoder_resolution_is_0_045_deg_per_count():
    """§3.1.3.2: 1000 ppr through the 1:2 bevel gear = 8000 counts/rev = 0.045 deg/count."""
    assert math.degrees(1.0 / counts_per_rad(8000)) == pytest.approx(0.045)


@pytest.mark.parametrize('before, now, expected', [
    (10, 25, 15),
    ((1 << 24) - 5, 3, 8),            # forward through the 24-bit wrap
    (3, (1 << 24) - 5, -8),           # backward through it
    (0, (1 << 23) - 1, (1 << 23) - 1),
])
def test_wrap_delta_24_bit(before, now, expected):
    assert wrap_delta(np.array([now]), np.array([before]), 24)[0] == expected


def test_decoder_unwraps_many_revolutions_across_the_counter_wrap():
    """A joint turning 3000 revolutions forward (24e6 counts > 2^24) and back reads continuously."""
    dec = EncoderDecoder([1], counts_per_rev=8000, bits=24)
    step = 7919                        # counts per sample, < 2^23
    true = 0
    raw = np.zeros(4, dtype=np.int64)
    dec.update(raw)
    for _ in range(3000):
        true += step
        raw[1] = true % (1 << 24)
        angle = dec.update(raw)[0]
    assert true > 1 << 24
    assert angle == pytest.approx(true * 2 * math.pi / 8000)
    for _ in range(3000):
        true -= step
        raw[1] = true % (1 << 24)
        angle = dec.update(raw)[0]
    assert angle == pytest.approx(0.0, abs=1e-12)


def test_zeroing_at_a_known_pose():
    dec = EncoderDecoder([0, 2], counts_per_rev=8000, bits=24)
    dec.update([2000, 0, (1 << 24) - 4000, 0])
    dec.zero_at([0.0, math.pi / 2])
    assert dec.angles_rad() == pytest.approx([0.0, math.pi / 2])
    dec.update([4000, 0, (1 << 24) - 2000, 0])     # +2000 counts each = +90 deg
    assert dec.angles_rad() == pytest.approx([math.pi / 2, math.pi])
    with pytest.raises(ValueError, match='expected 2'):
        dec.zero_at([0.0])


def test_pot_and_pressure_calibration(bbh1):
    """Table 3.6: 5 V over 100 mm, 0 V at mid-stroke; §3.1.3.3: 32 bar/V."""
    cal = Calibration(bbh1)
    emu = SensorEmulator(bbh1)
    a = emu.analog_inputs_v(np.array([0.020]), np.array([96.0e5]))
    assert a[bbh1.daq.position_channels[0]] == pytest.approx(1.0, abs=1e-3)   # 20 mm * 50 V/m
    assert a[bbh1.daq.pressure_channels[0]] == pytest.approx(3.0, abs=1e-3)   # 96 bar / 32
    m = cal.to_si(a)
    assert m.piston_position_m[0] == pytest.approx(0.020, abs=1e-5)
    assert m.piston_pressure_pa[0] == pytest.approx(96.0e5, rel=1e-4)


def test_valve_drive_clamped_to_10_v_and_dither_added_before_the_clamp(bbh1):
    """Table 3.5: ±10 V Escon input; 1.0 drive = 1 A = 10 V at K_mc = 0.1 A/V (§3.2.1.2)."""
    cal = Calibration(bbh1)
    ch = bbh1.daq.valve_channels[0]
    assert cal.drive_to_outputs_v(np.array([0.5]))[ch] == pytest.approx(5.0, abs=1e-3)
    assert cal.drive_to_outputs_v(np.array([3.0]))[ch] == pytest.approx(10.0, abs=1e-3)
    assert cal.drive_to_outputs_v(np.array([-3.0]))[ch] == pytest.approx(-10.0, abs=1e-3)
    assert cal.drive_to_outputs_v(np.array([0.5]), 1.0)[ch] == pytest.approx(6.0, abs=1e-3)


def test_comedi_range_conversion_16_bit_plus_minus_10_v():
    """Table 3.10: 16-bit ±10 V converters: code 0 = -10 V, 65535 = +10 V."""
    assert raw_to_volts(0, 65535, -10.0, 10.0) == -10.0
    assert raw_to_volts(65535, 65535, -10.0, 10.0) == 10.0
    assert raw_to_volts(32768, 65535, -10.0, 10.0) == pytest.approx(20.0 / 65535 / 2, abs=1e-9)
    v = np.linspace(-10.0, 10.0, 101)
    back = raw_to_volts(volts_to_raw(v, 65535, -10.0, 10.0), 65535, -10.0, 10.0)
    assert np.max(np.abs(back - v)) <= 0.5 * 20.0 / 65535 + 1e-12
    assert volts_to_raw(12.0, 65535, -10.0, 10.0) == 65535      # clamped


def test_comedi_missing_device_and_library_are_named(tmp_path):
    dev = str(tmp_path / 'comedi0')
    with pytest.raises(DaqUnavailableError) as err:
        open_comedi(dev, 8, 4, 4, find_library=lambda name: None)
    msg = str(err.value)
    assert dev in msg and 'libcomedi' in msg
    (tmp_path / 'comedi0').touch()
    with pytest.raises(DaqUnavailableError, match='libcomedi not found'):
        open_comedi(dev, 8, 4, 4, find_library=lambda name: None)
    with pytest.raises(DaqUnavailableError, match='cannot load libcomedi'):
        open_comedi(dev, 8, 4, 4, find_library=lambda name: str(tmp_path / 'nope.so'))
