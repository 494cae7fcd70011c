"""Real-time mode benchmark: the bench graph paced to wall clock, jitter from bbh_hw diagnostics.

The simulator runs with ``lock_step: false`` (paced at the control period
against the wall clock); bbh_hw measures the arrival period of every DAQ
sample and counts overruns (a sample arriving before the previous one was
answered).  The figures come from the last /diagnostics message in the
recording.  ``./bbh bench`` can call :func:`run_rt_jitter`; the CLI::

    python -m bbh_tools.rt_jitter [--duration 60] [--domain 115] [--json]

No rclpy import here (the graph runs as separate processes).
"""
from __future__ import annotations

import argparse
import json
import pathlib
import sys
import tempfile

KEYS = ('samples', 'period_mean_s', 'jitter_p50_s', 'jitter_p99_s', 'jitter_max_s', 'overruns',
        'missed_samples')


def jitter_from_recording(bag_dir: pathlib.Path) -> dict:
    """The loop figures of the last bbh_hw diagnostics in a recording.

    :raises ValueError: the recording holds no bbh_hw loop diagnostics.
    """
    from bbh_tools.bag import read_recording
    data = read_recording(bag_dir, topics=['/diagnostics'])
    last = None
    for _, msg in data['/diagnostics']:
        for st in msg.status:
            if st.name == 'bbh_hw: io':
                values = {kv.key: kv.value for kv in st.values}
                if 'loop.samples' in values:
                    last = values
    if last is None:
        raise ValueError(f'{bag_dir}: no bbh_hw loop diagnostics recorded')
    out = {}
    for key in KEYS:
        raw = last[f'loop.{key}']
        out[key] = float(raw) if key.endswith('_s') else int(raw)
    out['watchdog_trips'] = int(last['watchdog_trips'])
    return out


def run_rt_jitter(install_dir: pathlib.Path, params_file: pathlib.Path, run_dir: pathlib.Path,
                  domain_id: int, duration_s: float = 60.0) -> dict:
    """Run the bench graph in real-time mode for ``duration_s``; return the jitter figures [s]."""
    from bbh_tools.graph import run_bench_graph
    # On this VM single stalls of 14-30 ms (../shared/ENVIRONMENT.md) exceed the default
    # 3-period watchdog, which would latch and null the valves within seconds; the
    # benchmark measures the loop, so its watchdog is widened to 1 s (trips still reported).
    overlay = ('bbh_sim:\n  ros__parameters:\n    lock_step: false\n'
               f'    duration_s: {float(duration_s)}\n'
               'bbh_hw:\n  ros__parameters:\n    watchdog_periods: 1000\n')
    bag = run_bench_graph(install_dir, params_file, run_dir, domain_id, overlay=overlay,
                          sim_timeout_s=duration_s * 5 + 120)
    result = jitter_from_recording(bag)
    result['duration_s'] = float(duration_s)
    return result


def format_report(r: dict) -> str:
    return (f'real-time mode, {r["duration_s"]:g} s at 1 kHz: {r["samples"]} periods, mean '
            f'{r["period_mean_s"] * 1e3:.3f} ms; jitter p50 {r["jitter_p50_s"] * 1e6:.0f} us, '
            f'p99 {r["jitter_p99_s"] * 1e6:.0f} us, max {r["jitter_max_s"] * 1e3:.2f} ms; '
            f'overruns {r["overruns"]}, missed samples {r["missed_samples"]}, '
            f'watchdog trips {r["watchdog_trips"]}')


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--duration', type=float, default=60.0, help='sim = wall seconds')
    parser.add_argument('--domain', type=int, default=115, help='ROS_DOMAIN_ID of the run')
    parser.add_argument('--install', type=pathlib.Path, default=pathlib.Path('install'))
    parser.add_argument('--params', type=pathlib.Path, default=pathlib.Path('config/bbh1.yaml'))
    parser.add_argument('--run-dir', type=pathlib.Path, default=None)
    parser.add_argument('--json', action='store_true')
    args = parser.parse_args(argv)
    run_dir = args.run_dir or pathlib.Path(tempfile.mkdtemp(prefix='bbh-rt-'))
    try:
        r = run_rt_jitter(args.install, args.params, run_dir, args.domain, args.duration)
    except Exception as exc:  # noqa: BLE001 - CLI: one clear line, no traceback
        print(f'[bbh] error: real-time run failed: {exc}', file=sys.stderr)
        return 2
    print(json.dumps(r, indent=2) if args.json else format_report(r))
    return 0


if __name__ == '__main__':
    sys.exit(main())
