"""Incremental encoder counts -> joint angles, with 24-bit counter wrap-around.

Hengstler RI32, 1000 pulses/rev, x4 quadrature decoding, driven through a
1:2 bevel gear: 8000 counts per joint revolution, 0.045 deg/count
(§3.1.3.2).  The Sensoray 526 counters are 24 bits wide (Table 3.10) and
wrap modulo 2^24; :class:`EncoderDecoder` unwraps them into a continuous
count, assuming less than half a counter range (2^23 counts, ~1000 joint
revolutions) between two samples.
"""
from __future__ import annotations

import math

import numpy as np


def counts_per_rad(counts_per_rev: int) -> float:
    """Counts per radian of joint rotation (8000 counts/rev, §3.1.3.2)."""
    return counts_per_rev / (2.0 * math.pi)


def wrap_delta(raw_now: np.ndarray, raw_before: np.ndarray, bits: int) -> np.ndarray:
    """Signed count change between two raw counter readings, modulo 2^bits.

    :param raw_now: raw counter values, shape (n,), each in [0, 2^bits).
    :param raw_before: previous raw values, same shape.
    :returns: int64 deltas in [-2^(bits-1), 2^(bits-1)).
    """
    modulus = 1 << bits
    half = modulus >> 1
    d = (np.asarray(raw_now, dtype=np.int64) - np.asarray(raw_before, dtype=np.int64)) % modulus
    return np.where(d >= half, d - modulus, d)


class EncoderDecoder:
    """Raw counter readings -> unwrapped counts -> joint angles [rad].

    :param channels: counter channel of each joint, shape (n_joints,).
    :param counts_per_rev: counts per joint revolution (8000, §3.1.3.2).
    :param bits: counter width (24, Table 3.10).
    """

    def __init__(self, channels, counts_per_rev: int, bits: int):
        self.channels = np.asarray(channels, dtype=int)
        self.bits = int(bits)
        self.rad_per_count = 1.0 / counts_per_rad(counts_per_rev)
        self._channel_list = self.channels.tolist()
        self._raw_last: list[int] | None = None
        self._count_list = [0] * self.channels.size
        self.offset_rad = np.zeros(self.channels.size)

    def update(self, raw_counts) -> np.ndarray:
        """Take one sample of every counter, shape (encoder_channels,); return angles [rad]."""
        modulus = 1 << self.bits
        half = modulus >> 1
        if type(raw_counts) is np.ndarray:
            raw_counts = raw_counts.tolist()        # Python ints, as int() of each element
        raw = [int(raw_counts[c]) % modulus for c in self._channel_list]
        if self._raw_last is None:
            count = raw
        else:                                   # wrap_delta, per channel in Python ints
            count = []
            for now, before, total in zip(raw, self._raw_last, self._count_list):
                d = (now - before) % modulus
                count.append(total + (d - modulus if d >= half else d))
        self._raw_last = raw
        self._count_list = count
        rpc = self.rad_per_count                # angles_rad() in plain floats
        return np.array([c * rpc + o for c, o in zip(count, self.offset_rad.tolist())])

    @property
    def _count(self) -> np.ndarray:
        """Unwrapped counts, shape (n_joints,) (int64)."""
        return np.array(self._count_list, dtype=np.int64)

    def angles_rad(self) -> np.ndarray:
        """Current joint angles [rad], shape (n_joints,)."""
        return self._count * self.rad_per_count + self.offset_rad

    def zero_at(self, known_pose_rad) -> None:
        """Set the offsets so that the current reading equals ``known_pose_rad`` (shape (n_joints,))."""
        pose = np.asarray(known_pose_rad, dtype=float)
        if pose.shape != self.channels.shape:
            raise ValueError(f'known pose has {pose.size} angles, expected {self.channels.size}')
        self.offset_rad = pose - self._count * self.rad_per_count
