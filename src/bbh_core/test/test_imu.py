"""Yost 3-Space ASCII protocol, emulator and the real driver against it on a pseudo-terminal."""
import math
import time

import numpy as np
import pytest

from bbh_core.imu import (BodyState, ImuNoise, ProtocolError, PtyYostServer, StaticBodySource,
                          YostDriver, YostEmulator, encode_command, parse_reply,
                          quat_angle_between, quat_from_rotation_vector, quat_multiply)


def test_packet_format():
    assert encode_command(0) == b':0\n'
    assert encode_command(38) == b':38\n'
    assert parse_reply(b'0.1,0.2,0.3,0.9\r\n', 4) == pytest.approx([0.1, 0.2, 0.3, 0.9])
    for bad in (b'0.1,0.2\r\n', b'0.1,x,0.3,0.9\r\n', b'\xff\xfe\r\n', b'nan,0,0,1\r\n'):
        with pytest.raises(ProtocolError):
            parse_reply(bad, 4)


class TiltedBody:
    """A body rolled by 20 deg, turning at 0.5 rad/s about x, accelerating 1 m/s^2 up."""

    def body_state(self):
        return BodyState(quat_from_rotation_vector([math.radians(20.0), 0.0, 0.0]),
                         np.array([0.5, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]))


def test_emulator_noise_matches_table_3_9_accuracy():
    """Table 3.9: ±2 deg orientation accuracy, read as 2 sigma per axis: ~95% within 2 deg."""
    src = TiltedBody()
    emu = YostEmulator(src, ImuNoise(), seed=1)
    x, y, z, w = src.body_state().orientation_xyzw
    conj = np.array([-x, -y, -z, w])
    errors = []
    for _ in range(4000):
        q = parse_reply(emu.feed(b':0\n'), 4)
        e = quat_multiply(conj, q)
        errors.append(np.degrees(2.0 * e[:3] * np.sign(e[3])))     # small-angle rotation vector
    errors = np.array(errors)
    assert errors.std(axis=0) == pytest.approx([1.0, 1.0, 1.0], rel=0.05)
    assert np.mean(np.abs(errors) < 2.0) == pytest.approx(0.954, abs=0.01)
    gyro = np.array([parse_reply(emu.feed(b':38\n'), 3) for _ in range(500)])
    assert gyro.mean(axis=0) == pytest.approx([0.5, 0.0, 0.0], abs=3e-3)
    acc = np.array([parse_reply(emu.feed(b':39\n'), 3) for _ in range(500)]).mean(axis=0)
    # specific force (g + a = 10.81 m/s^2 up) seen from a body rolled by 20 deg
    g = 9.80665
    assert acc * g == pytest.approx([0.0, (g + 1.0) * math.sin(math.radians(20.0)),
                                     (g + 1.0) * math.cos(math.radians(20.0))], abs=0.02)


def test_emulator_buffers_partial_packets_and_ignores_junk():
    emu = YostEmulator(StaticBodySource())
    assert emu.feed(b':3') == b''
    assert emu.feed(b'8\n').count(b',') == 2
    assert emu.feed(b'garbage\n:abc\n') == b''


@pytest.fixture
def pty_imu(tmp_path):
    server = PtyYostServer(YostEmulator(StaticBodySource(), seed=2), tmp_path / 'imu')
    driver = YostDriver(str(tmp_path / 'imu'), timeout_s=0.05, reopen_interval_s=0.05)
    yield server, driver
    driver.close()
    server.close()


def _poll_until_good(driver, tries=50):
    for _ in range(tries):
        r = driver.poll()
        if r is not None:
            return r
        time.sleep(0.01)
    raise AssertionError(f'no good reading; errors {driver.errors}')


def test_driver_reads_orientation_rates_and_gravity(pty_imu):
    server, driver = pty_imu
    r = _poll_until_good(driver)
    assert math.degrees(quat_angle_between(r.orientation_xyzw, [0, 0, 0, 1])) < 6.0
    assert r.linear_acceleration_m_s2[2] == pytest.approx(9.80665, abs=0.3)
    assert driver.errors.good_samples == 1


def test_driver_survives_and_counts_every_link_failure(pty_imu):
    server, driver = pty_imu
    _poll_until_good(driver)
    server.inject(b'\x00\xff#junk')                     # garbage between polls
    _poll_until_good(driver)
    assert driver.errors.garbage >= 1
    server.garble_next = True                           # a reply that does not parse
    assert driver.poll() is None
    g = driver.errors.garbage
    _poll_until_good(driver)
    assert g >= 2
    server.truncate_next = True                         # reply cut before its CR LF
    assert driver.poll() is None and driver.errors.partial_lines == 1
    _poll_until_good(driver)
    server.silent = True                                # a silent device
    assert driver.poll() is None and driver.errors.timeouts == 1
    server.silent = False
    _poll_until_good(driver)
    server.unplug()                                     # pty closed
    for _ in range(5):
        assert driver.poll() is None
        time.sleep(0.02)
    assert driver.errors.disconnects == 1 and not driver.connected
    assert driver.errors.open_failures >= 1
    server.replug()                                     # a new pty behind the same link
    _poll_until_good(driver, tries=200)
    assert driver.errors.reconnects == 1 and driver.connected
