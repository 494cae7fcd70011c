"""The recorder's sim time from recorded /clock bytes equals the message's own time."""
import pytest


@pytest.mark.parametrize('sec, nanosec', [(0, 0), (0, 1_000_000), (12, 999_999_999),
                                          (2_000_000, 5)])
def test_clock_ns_from_cdr_matches_the_serialised_clock(sec, nanosec):
    from builtin_interfaces.msg import Time
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock

    from bbh_tools.recorder_node import clock_ns_from_cdr
    raw = serialize_message(Clock(clock=Time(sec=sec, nanosec=nanosec)))
    assert clock_ns_from_cdr(raw) == sec * 1_000_000_000 + nanosec


def test_clock_ns_from_cdr_reads_big_endian():
    import struct

    from bbh_tools.recorder_node import clock_ns_from_cdr
    raw = b'\x00\x00\x00\x00' + struct.pack('>iI', 3, 250_000_000)   # CDR_BE header
    assert clock_ns_from_cdr(raw) == 3_250_000_000
