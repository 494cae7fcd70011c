"""``./bbh bench``: real-time factors and per-stage costs, in-process and through the ROS graph.

One run measures, side by side on the same machine load:

1. the **in-process loop** (``bbh_core.closed_loop.run_closed_loop``: plant,
   sensor emulation, calibration, controller, no ROS), as sim seconds per wall
   second, after a warm-up that pays the numba compile;
2. the cost per control period of each stage of that loop (plant
   integration, ground-truth snapshot, sensor emulation, calibration,
   controller), from a second, instrumented pass over the same stages;
3. the **ROS graph in lock-step** (sim, hw, controller and recorder, each in
   its own process, started by :mod:`bbh_tools.graph`), once per executor
   (``BBH_EXECUTOR``, see :func:`bbh_tools.node_support.make_executor`):
   its real-time factor, the simulator's own breakdown (integration, the
   critical-path publish, ground truth, waiting for the command), the CPU each
   process used per period, and the round trip sample -> command split into
   node CPU and what is left for the four cross-process hops.

The robot, rig and controller come from the params file (``--params``), so
any robot whose plant ``bbh_core.plant.make_plant`` knows can be benchmarked.
This is a benchmark, not a test: nothing here asserts a speed.

``--json`` prints the same figures as one JSON object on stdout.
"""
from __future__ import annotations

import argparse
import importlib.metadata
import json
import os
import pathlib
import re
import sys
import tempfile
import time
from typing import Any

import numpy as np

ROOT = pathlib.Path(os.environ.get('BBH_ROOT', pathlib.Path.cwd()))
DEFAULT_PARAMS = 'config/bbh1.yaml'
DEFAULT_DOMAIN = 120          # the simnode helper's bench domain (120-129)
WARMUP_PERIODS = 300
N_HOPS = 4                    # sim -> hw -> controller -> hw -> sim
_CLK_TCK = os.sysconf('SC_CLK_TCK')
_TIMING_RE = re.compile(r'timing (\{.*\})')
_RUNNING_MARK = 'graph connected, running'


# --------------------------------------------------------------------------- in-process

def make_controller(params_file: pathlib.Path, robot):
    """The controller named by ``bbh_controller: controller`` in the params file.

    Looked up in the ``bbh.controllers`` entry-point group
    (``from_values(values, robot)``); the PI position controller of the
    current tree (``from_values(values, n_actuators, dt)``) is the fallback.

    :raises ValueError: naming an unknown controller.
    """
    from bbh_core.params import node_params
    values = node_params(params_file, 'bbh_controller')
    name = values.get('controller', 'pi_position')
    for ep in importlib.metadata.entry_points(group='bbh.controllers'):
        if ep.name == name:
            return ep.load().from_values(values, robot)
    from bbh_core.control import PiPositionController
    if name == PiPositionController.name:
        return PiPositionController.from_values(values, len(robot.actuators),
                                                robot.control_period_s)
    raise ValueError(f'controller {name!r} (bbh_controller.controller) is not registered in '
                     'the bbh.controllers entry points')


def bench_in_process(params_file: pathlib.Path, duration_s: float) -> dict[str, Any]:
    """Real-time factor of the in-process loop and the cost of each of its stages.

    :returns: ``real_time_factor``, ``wall_s``, ``sim_s`` and ``stage_us``
        (mean wall time per control period of each stage [us]).
    """
    from bbh_core.closed_loop import run_closed_loop
    from bbh_core.daq import Calibration, SensorEmulator
    from bbh_core.params import load_robot
    from bbh_core.plant import make_plant

    robot = load_robot(params_file)
    dt = robot.control_period_s
    t0 = time.perf_counter()
    run_closed_loop(robot, make_controller(params_file, robot), WARMUP_PERIODS * dt)
    warmup_s = time.perf_counter() - t0

    controller = make_controller(params_file, robot)
    t0 = time.perf_counter()
    run_closed_loop(robot, controller, duration_s)
    wall = time.perf_counter() - t0

    # Instrumented pass: the same stages in the same order, each timed.
    plant = make_plant(robot)
    sensors = SensorEmulator(robot)
    cal = Calibration(robot)
    controller = make_controller(params_file, robot)
    n = int(round(duration_s / dt))
    stages = dict.fromkeys(('plant_integration', 'ground_truth_snapshot', 'sensor_emulation',
                            'calibration', 'controller'), 0)
    clock = time.perf_counter_ns
    for _ in range(n):
        a = clock()
        truth = plant.snapshot()
        b = clock()
        analog = sensors.analog_inputs_v(truth.piston_position_m, truth.piston_pressure_pa)
        sensors.encoder_counts()
        c = clock()
        measured = cal.to_si(analog)
        d = clock()
        drive = controller.update(measured, plant.time_s)
        e = clock()
        volts = cal.outputs_to_valve_volts(cal.drive_to_outputs_v(drive))
        f = clock()
        plant.step_period(volts)
        g = clock()
        stages['ground_truth_snapshot'] += b - a
        stages['sensor_emulation'] += c - b
        stages['calibration'] += (d - c) + (f - e)
        stages['controller'] += e - d
        stages['plant_integration'] += g - f
    sim = n * dt
    return {'robot': robot.name, 'rig': robot.rig.kind, 'sim_s': sim, 'wall_s': wall,
            'real_time_factor': sim / wall, 'warmup_s': warmup_s,
            'stage_us': {k: v / n / 1e3 for k, v in stages.items()}}


# --------------------------------------------------------------------------- ROS graph

def _cpu_s(pid: int) -> float:
    """User + system CPU time of a live process [s] (from /proc)."""
    with open(f'/proc/{pid}/stat') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / _CLK_TCK


class _CpuProbe:
    """Reads every node's CPU time when the sim starts its run and when it exits."""

    def __init__(self) -> None:
        self.start: dict[str, float] = {}
        self.end: dict[str, float] = {}

    def __call__(self, graph, phase: str) -> None:
        if phase == 'started':
            deadline = time.monotonic() + 120.0
            while _RUNNING_MARK not in graph.log('sim'):
                if graph.procs['sim'].poll() is not None or time.monotonic() > deadline:
                    return
                time.sleep(0.005)
            self.start = self._read(graph)
        elif phase == 'sim_exiting':
            self.end = self._read(graph)

    @staticmethod
    def _read(graph) -> dict[str, float]:
        out = {}
        for role, proc in graph.procs.items():
            try:
                out[role] = _cpu_s(proc.pid)
            except (OSError, IndexError, ValueError):
                pass
        return out


def bench_graph(install_dir: pathlib.Path, params_file: pathlib.Path, duration_s: float,
                domain_id: int, executor: str, work_dir: pathlib.Path,
                overlay: str = '') -> dict[str, Any]:
    """Run the four-process lock-step graph once with ``BBH_EXECUTOR=executor``.

    :returns: the real-time factor, the simulator's per-period breakdown [us],
        each process's CPU per period [us] and the hop estimate.
    :raises bbh_tools.graph.GraphError: if a node fails.
    """
    from bbh_tools.graph import run_bench_graph
    from bbh_tools.node_support import EXECUTOR_ENV

    probe = _CpuProbe()
    run_dir = work_dir / f'graph-{executor}'
    overlay = f'bbh_sim:\n  ros__parameters:\n    duration_s: {duration_s}\n' + overlay
    run_bench_graph(install_dir, params_file, run_dir, domain_id, overlay=overlay,
                    env_extra={EXECUTOR_ENV: executor}, probe=probe)
    log = (run_dir / 'logs' / 'sim.log').read_text()
    match = _TIMING_RE.search(log)
    if not match:
        raise RuntimeError(f'no timing line in the simulator log {run_dir}/logs/sim.log')
    t = json.loads(match.group(1))
    n = t['periods']
    per = lambda s: s / n * 1e6                                    # noqa: E731  [s] -> [us/period]
    cpu = {'sim': per(t['cpu_s'])}
    cpu.update({r: per(probe.end[r] - probe.start[r]) for r in probe.end
                if r in probe.start and r != 'sim'})
    round_trip = per(t['truth_s'] + t['wait_s'])
    chain_cpu = cpu.get('hw', float('nan')) + cpu.get('controller', float('nan'))
    return {
        'executor': executor, 'periods': n, 'sim_s': t['sim_s'], 'wall_s': t['wall_s'],
        'real_time_factor': t['sim_s'] / t['wall_s'], 'missed_commands': t['missed_commands'],
        'sim_us': {'plant_integration': per(t['integrate_s']),
                   'snapshot_and_publish_sample': per(t['publish_s']),
                   'publish_clock_truth_markers': per(t['truth_s']),
                   'wait_for_command': per(t['wait_s']),
                   'period_total': per(t['wall_s'])},
        'process_cpu_us': cpu,
        'total_cpu_us': sum(cpu.values()),
        'round_trip_us': round_trip,
        'hop_us_beyond_node_cpu': (round_trip - chain_cpu) / N_HOPS,
    }


# --------------------------------------------------------------------------- output

def _fmt(v: float, digits: int = 1) -> str:
    return 'n/a' if v is None or not np.isfinite(v) else f'{v:.{digits}f}'


def format_report(report: dict[str, Any]) -> str:
    """Human-readable table of a :func:`run` report."""
    ip = report['in_process']
    lines = [f'bbh bench: {ip["robot"]} on rig {ip["rig"]} ({report["params"]}), '
             f'{report["cores"]} cores, load average {report["load_average"]}',
             '',
             f'in-process loop: {_fmt(ip["real_time_factor"])}x real time '
             f'({ip["sim_s"]:g} s sim in {ip["wall_s"]:.3f} s; warm-up {ip["warmup_s"]:.2f} s)',
             '  cost per control period [us]:']
    for k, v in ip['stage_us'].items():
        lines.append(f'    {k:28s} {_fmt(v, 2):>9s}')
    for g in report['graph']:
        if 'error' in g:
            lines += ['', f'ROS graph ({g["executor"]}): FAILED: {g["error"]}']
            continue
        lines += ['', f'ROS graph, lock-step, 4 processes, executor {g["executor"]}: '
                      f'{_fmt(g["real_time_factor"], 2)}x real time '
                      f'({g["sim_s"]:g} s sim in {g["wall_s"]:.2f} s, '
                      f'{g["missed_commands"]} missed commands)',
                  '  simulator, per period [us]:']
        for k, v in g['sim_us'].items():
            lines.append(f'    {k:28s} {_fmt(v):>9s}')
        lines.append('  CPU per period of each process [us]:')
        for k, v in g['process_cpu_us'].items():
            lines.append(f'    {k:28s} {_fmt(v):>9s}')
        lines.append(f'    {"all four":28s} {_fmt(g["total_cpu_us"]):>9s}')
        lines.append(f'  round trip sample -> command: {_fmt(g["round_trip_us"])} us; '
                     f'per hop beyond hw + controller CPU: {_fmt(g["hop_us_beyond_node_cpu"])} us '
                     f'({N_HOPS} hops)')
    rt = report.get('realtime')
    if rt is not None:
        from bbh_tools.rt_jitter import format_report as format_realtime
        lines += ['', f'real-time mode: FAILED: {rt["error"]}' if 'error' in rt
                  else format_realtime(rt)]
    return '\n'.join(lines)


def run(params_file: pathlib.Path, duration_s: float, graph_duration_s: float,
        executors: list[str], domain_id: int, install_dir: pathlib.Path,
        realtime_s: float = 0.0) -> dict[str, Any]:
    """Every measurement of one bench run, as a JSON-able dict.

    ``realtime_s`` > 0 adds a real-time-paced run (wall clock = sim time) of that
    length with its loop jitter and overruns (:mod:`bbh_tools.rt_jitter`).
    """
    from bbh_tools.graph import GraphError
    report: dict[str, Any] = {'params': str(params_file), 'cores': os.cpu_count(),
                              'load_average': [round(x, 2) for x in os.getloadavg()]}
    report['in_process'] = bench_in_process(params_file, duration_s)
    report['graph'] = []
    with tempfile.TemporaryDirectory(prefix='bbh-bench-') as tmp:
        for ex in executors:
            try:
                report['graph'].append(bench_graph(install_dir, params_file, graph_duration_s,
                                                   domain_id, ex, pathlib.Path(tmp)))
            except (GraphError, RuntimeError) as exc:
                report['graph'].append({'executor': ex, 'error': str(exc)[-2000:]})
        if realtime_s > 0.0:
            from bbh_tools.rt_jitter import run_rt_jitter
            try:
                report['realtime'] = run_rt_jitter(install_dir, params_file,
                                                   pathlib.Path(tmp) / 'realtime', domain_id,
                                                   realtime_s)
            except (GraphError, RuntimeError, ValueError) as exc:
                report['realtime'] = {'error': str(exc)[-2000:]}
    report['load_average_end'] = [round(x, 2) for x in os.getloadavg()]
    return report


def main(argv: list[str] | None = None) -> int:
    from bbh_tools.node_support import EXECUTORS
    parser = argparse.ArgumentParser(prog='bbh bench', description=__doc__.split('\n')[0])
    parser.add_argument('--params', type=pathlib.Path, default=ROOT / DEFAULT_PARAMS,
                        help='robot params file (default %(default)s)')
    parser.add_argument('--duration-s', type=float, default=10.0,
                        help='sim time of the in-process runs [s]')
    parser.add_argument('--graph-duration-s', type=float, default=5.0,
                        help='sim time of each ROS graph run [s]')
    parser.add_argument('--executors', default=','.join(EXECUTORS),
                        help='comma-separated BBH_EXECUTOR values to run the graph with '
                             '(empty: no graph); default %(default)s')
    parser.add_argument('--domain', type=int, default=DEFAULT_DOMAIN, help='ROS_DOMAIN_ID')
    parser.add_argument('--install', type=pathlib.Path, default=ROOT / 'install')
    parser.add_argument('--realtime-s', type=float, default=60.0,
                        help='length of the real-time-paced jitter run [s]; 0 skips it '
                             '(default %(default)s)')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    args = parser.parse_args(argv)
    if not args.realtime_s >= 0.0:
        parser.error(f'--realtime-s: must be >= 0, got {args.realtime_s}')
    executors = [e for e in args.executors.split(',') if e]
    for e in executors:
        if e not in EXECUTORS:
            parser.error(f'--executors: unknown executor {e!r} (choose from {EXECUTORS})')
    if not args.params.is_file():
        parser.error(f'--params: {args.params} does not exist')
    try:
        report = run(args.params, args.duration_s, args.graph_duration_s, executors,
                     args.domain, args.install, args.realtime_s)
    except ValueError as exc:          # ParamsError, an unknown rig or controller
        print(f'[bbh] error: {exc}', file=sys.stderr)
        return 2
    print(json.dumps(report, indent=2) if args.json else format_report(report))
    failed = any('error' in g for g in report['graph']) or 'error' in report.get('realtime', {})
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
