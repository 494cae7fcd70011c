"""Simulator-side Yost 3-Space IMU: the protocol emulator served on a pseudo-terminal.

Runs :class:`bbh_core.imu.PtyYostServer` so that ``bbh_hw`` with
``imu_backend: yost`` and ``imu_port: <link>`` talks to it exactly as to the
RS-232 sensor of §3.1.3.4.  Ground truth comes from a
:class:`bbh_core.imu.BodySource`; the BBH1 bench rig has no free body, so
the source is the clamped, upright body (:class:`bbh_core.imu.StaticBodySource`).
The full plant's body pose plugs in as another ``BodySource`` (any object with
``body_state()``).  Noise is at the Table 3.9 accuracy (``bbh_core.imu.ImuNoise``).

Usage::

    yost_emulator --link /tmp/bbh_imu [--seed 0]

It prints the link path and serves until SIGINT/SIGTERM.  No rclpy.
"""
from __future__ import annotations

import argparse
import pathlib
import signal
import sys
import threading

from bbh_core.imu import ImuNoise, PtyYostServer, StaticBodySource, YostEmulator


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--link', type=pathlib.Path, required=True,
                        help='symlink to create for the pty slave (give it to bbh_hw imu_port)')
    parser.add_argument('--seed', type=int, default=0, help='noise seed')
    args = parser.parse_args(argv)
    if not args.link.parent.is_dir():
        print(f'[bbh] error: directory {args.link.parent} of --link does not exist',
              file=sys.stderr)
        return 2
    server = PtyYostServer(YostEmulator(StaticBodySource(), ImuNoise(), seed=args.seed),
                           args.link)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    print(f'yost emulator serving on {args.link} -> {args.link.resolve()}', flush=True)
    try:
        stop.wait()
    finally:
        server.close()
    return 0


if __name__ == '__main__':
    sys.exit(main())
