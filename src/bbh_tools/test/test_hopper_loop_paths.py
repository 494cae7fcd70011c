"""The in-process loop's compiled fast path against its object-by-object path, bit for bit.

``HopperLoop.fast`` runs the sensors + hw input and the hw output as compiled calls on the
objects' own explicit state; the slow path calls the objects' methods (what the nodes
call).  Both must give the same log, estimates, plant state and safety state, and since
the state is explicit either path can take over at any period.
"""
import pathlib

import numpy as np
import pytest

from bbh_tools import scenarios
from bbh_tools.bench import hopping_loop
from bbh_tools.scenario_runner import in_process_loop

ROOT = pathlib.Path(__file__).resolve().parents[3]


def _planar():
    return hopping_loop(ROOT)                       # ./bbh bench: planar rig, self_excited


def _vertical():
    return in_process_loop(scenarios.load(ROOT, 'bbh2_self_excited'), 0.02)   # ./bbh run


def _run(loop, n, fast_from=0):
    """n periods; the fast path from period ``fast_from`` on (None: never)."""
    loop.start_log(n)
    estimates = []
    for k in range(n):
        loop.fast = fast_from is not None and k >= fast_from
        loop.step()
        e = loop.last_estimate
        estimates.append((e.spring_displacement_m.copy(), e.piston_velocity_m_s.copy(),
                          e.foot_position_m.copy(), e.stance.copy(), e.hop_count,
                          repr(e.events)))
    return loop, estimates


def _assert_same(a, b):
    (la, ea), (lb, eb) = a, b
    for name in ('time_s', 'drive', 'piston_position_m', 'spring_extension_m',
                 'estimated_spring_m', 'in_contact', 'stance', 'body_pose', 'hop_count'):
        x, y = getattr(la.log, name), getattr(lb.log, name)
        assert x.dtype == y.dtype and np.array_equal(x, y), name
    for k, (u, v) in enumerate(zip(ea, eb)):
        for x, y in zip(u, v):
            assert np.array_equal(x, y), k
    assert np.array_equal(la.plant.y, lb.plant.y)
    assert np.array_equal(la.plant.anchors, lb.plant.anchors)
    assert np.array_equal(la.hw.safety.state, lb.hw.safety.state)
    assert np.array_equal(la.hw.last_drive, lb.hw.last_drive)
    assert la.hw.safety.counters == lb.hw.safety.counters
    assert np.array_equal(la.hw.measured.piston_pressure_pa, lb.hw.measured.piston_pressure_pa)
    assert np.array_equal(la.hw.encoders._state, lb.hw.encoders._state)


@pytest.mark.parametrize('make, n', [(_planar, 600), (_vertical, 2500)])
def test_fast_path_equals_the_object_path(make, n):
    """Planar hopping (the bench: drop, 2 lift-offs) and the vertical demo scenario
    (stand 2 s, engage, hop)."""
    slow = _run(make(), n, fast_from=None)
    fast = _run(make(), n, fast_from=0)
    assert fast[0].fast and fast[0].log.hop_count[-1] >= 1     # it hopped
    _assert_same(slow, fast)


def test_paths_can_take_over_from_each_other():
    """Explicit state: 300 periods object by object, then the compiled path, = all objects."""
    _assert_same(_run(_planar(), 600, fast_from=None), _run(_planar(), 600, fast_from=300))


def test_fast_path_needs_a_robot_plant_without_the_imu():
    loop = in_process_loop(scenarios.load(ROOT, 'bbh2_planar_landing'))
    assert loop.use_imu and not loop.fast
    assert _planar().fast
