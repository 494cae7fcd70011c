"""``./bbh demo`` and ``./bbh run SCENARIO``: run a scenario through the ROS graph, record, analyse.

A scenario is a params file: ``config/<robot>.yaml`` optionally followed by
an overlay ``config/scenarios/<name>.yaml``.  The run goes to
``runs/<name>-<UTC time>/``: the rosbag2 recording in ``bag/`` (with the
params used), node logs in ``logs/``, and the analysis plot next to the bag.
"""
from __future__ import annotations

import argparse
import datetime
import os
import pathlib
import sys

from . import analyse_cli
from .graph import GraphError, run_bench_graph

ROOT = pathlib.Path(os.environ.get('BBH_ROOT', pathlib.Path.cwd()))

#: scenario name -> (robot params file, overlay or None)
SCENARIOS = {
    'bbh1_bench': ('config/bbh1.yaml', None),
}
DEMO = 'bbh1_bench'


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='bbh run', description=__doc__)
    parser.add_argument('scenario', help=f'demo, or one of: {", ".join(SCENARIOS)}')
    parser.add_argument('--json', action='store_true', help='print the metrics as one JSON object')
    parser.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap')
    parser.add_argument('--out', type=pathlib.Path, help='run directory (default runs/...)')
    args = parser.parse_args(argv)
    name = DEMO if args.scenario == 'demo' else args.scenario
    if name not in SCENARIOS:
        print(f'[bbh] error: unknown scenario {args.scenario!r}; available: demo, '
              f'{", ".join(SCENARIOS)}', file=sys.stderr)
        return 2
    params, overlay = SCENARIOS[name]
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime('%Y%m%dT%H%M%SZ')
    run_dir = args.out or ROOT / 'runs' / f'{name}-{stamp}'
    overlay_text = (ROOT / overlay).read_text() if overlay else ''
    domain = int(os.environ.get('ROS_DOMAIN_ID', '42'))
    print(f'[bbh] running {name} through the ROS graph (domain {domain}) -> {run_dir}',
          file=sys.stderr, flush=True)
    try:
        bag = run_bench_graph(ROOT / 'install', ROOT / params, run_dir, domain,
                              overlay=overlay_text, storage_id=args.storage)
    except GraphError as exc:
        print(f'[bbh] error: {exc}', file=sys.stderr)
        return 1
    print(f'[bbh] recording: {bag}', file=sys.stderr, flush=True)
    cli = [str(bag), '--plot', str(run_dir / 'bench.png')]
    if args.json:
        cli.append('--json')
    return analyse_cli.main(cli)


if __name__ == '__main__':
    sys.exit(main())
