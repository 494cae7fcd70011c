"""The in-process loop's compiled paths against its object-by-object path, bit for bit.

``HopperLoop.fast`` runs each stage as compiled calls on the objects' own explicit state;
``HopperLoop.advance`` runs whole periods in compiled batches while the self-excited
controller is engaged or the modal loop runs (modal on any demand, the engaged sine); with ``fast`` off the loop calls the objects' methods (what the
nodes call).  All must give the same log, estimates, plant state and safety state, also
through a fall and a latched sensor fault, and since the state is explicit either path
can take over at any period.
"""
import pathlib

import numpy as np
import pytest

from bbh_core.plant import PlantDivergedError
from bbh_tools import scenarios
from bbh_tools.bench import hopping_loop
from bbh_tools.scenario_runner import in_process_loop

ROOT = pathlib.Path(__file__).resolve().parents[3]


def _planar():
    return hopping_loop(ROOT)                       # ./bbh bench: planar rig, self_excited


def _vertical():
    return in_process_loop(scenarios.load(ROOT, 'bbh2_self_excited'), 0.02)   # ./bbh run


def _sine():
    """Modal hold (settling for 1.5 s), then the 3 Hz sine from 2 s: it lifts off."""
    return in_process_loop(scenarios.load(ROOT, 'bbh2_sine_excitation'), 3.0)


def _square():
    """Modal on a 0.5 Hz square demand with the 10 % dither (bbh2_square_wave)."""
    return in_process_loop(scenarios.load(ROOT, 'bbh2_square_wave'), 0.1)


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


def _advance(loop, n):
    loop.start_log(n)
    loop.advance(n)
    e = loop.last_estimate
    return loop, [(e.spring_displacement_m.copy(), e.piston_velocity_m_s.copy(),
                   e.foot_position_m.copy(), e.stance.copy(), e.hop_count, repr(e.events))]


@pytest.mark.parametrize('make, n', [(_planar, 600), (_vertical, 2500)])
def test_compiled_batches_equal_the_object_path(make, n):
    """advance(): the vertical run stands (held, period by period) for 2 s, then hops in
    batches; the last estimate is built from the batch's final state."""
    slow, estimates = _run(make(), n, fast_from=None)
    batched = _advance(make(), n)
    assert batched[0].log.hop_count[-1] >= 1
    _assert_same((slow, estimates[-1:]), batched)


@pytest.mark.parametrize('make, n', [(_sine, 3500), (_square, 4200)])
def test_modal_loop_batches_equal_the_object_path(make, n):
    """advance() with the modal loop: the sine scenario batches its modal hold after the
    settling, switches to the sine at 2 s period by period and batches it from the next
    period (3 Hz: the feet leave the ground); the square wave batches from the end of the
    settling, through its level changes at 2 s and 3 s.  Same bits as the objects' path,
    the controller's last demand included."""
    slow, estimates = _run(make(), n, fast_from=None)
    loop = make()
    batches = []
    real = loop._run_batch

    def counting(k0, m, *args):
        batches.append((k0, m))
        return real(k0, m, *args)
    loop._run_batch = counting
    batched = _advance(loop, n)
    assert sum(m for _, m in batches) > 0.5 * n                 # most periods ran batched
    assert batched[0].switcher.active_name == slow.switcher.active_name
    assert batched[0].switcher.active.last_demand_m == slow.switcher.active.last_demand_m
    if make is _sine:
        assert batched[0].switcher.active_name == 'sine_excitation'
        assert not slow.log.in_contact[-1000:].all()             # lifted off at 3 Hz
    else:
        demand = np.array([slow.switcher.active.demand(t) for t in slow.log.time_s])
        assert {-0.002, 0.002} <= set(np.round(demand, 6))      # both levels were run
    _assert_same((slow, estimates[-1:]), batched)


def test_a_fall_in_a_batch_is_the_fall_of_the_object_path():
    """The planar robot (no balance control) falls at about 0.96 s: the same error, at the
    same period, with the plant restored to before it, and the same last estimate (that of
    the failing period, which the controller was given), on every path."""
    errors, loops = [], []
    for path in ('objects', 'compiled stages', 'batches'):
        loop = _planar()
        loop.start_log(1500)
        with pytest.raises(PlantDivergedError, match='robot fell in period') as exc:
            if path == 'batches':
                loop.advance(1500)
            else:
                loop.fast = path == 'compiled stages'
                for _ in range(1500):
                    loop.step()
        errors.append(str(exc.value))
        loops.append(loop)
    assert errors[0] == errors[1] == errors[2]
    k = loops[0].k                               # the failing period; rows of the periods done
    assert 900 < k < 1100 and all(x.k == k for x in loops)
    assert f'period {k}' in errors[0]
    estimates = [x.last_estimate for x in loops]
    assert all(e is not None and e.time_s == pytest.approx(k * loops[0].dt_s) for e in estimates)
    for x in loops[1:]:
        assert np.array_equal(loops[0].plant.y, x.plant.y)
        assert np.array_equal(loops[0].log.body_pose[:k], x.log.body_pose[:k])
        assert np.array_equal(loops[0].log.drive[:k], x.log.drive[:k])
    for e in estimates[1:]:
        for name in ('spring_displacement_m', 'piston_velocity_m_s', 'foot_position_m', 'stance'):
            assert np.array_equal(getattr(e, name), getattr(estimates[0], name)), name
        assert e.hop_count == estimates[0].hop_count


def test_a_sensor_fault_latches_the_same_way_in_a_batch():
    """A sensor tolerance of -1 V narrows the pressure range to 1-4 V: the first touchdown
    peak (period 96) latches a fault inside a batch; the valves go to null at the same
    period with the same cause and counts (one per period out of range) either way."""
    def faulty():
        return in_process_loop(scenarios.load(ROOT, 'bbh2_self_excited'), 0.02,
                               controller_changes={'self_excited.engage_s': 0.0,
                                                   'self_excited.bias_window_s': 0.0},
                               hw_changes={'sensor_tolerance_v': -1.0})
    slow, est = _run(faulty(), 800, fast_from=None)
    batched = _advance(faulty(), 800)
    s, b = slow.hw.safety, batched[0].hw.safety
    assert s.fault is not None and 'pressure reads' in s.fault and 50 < s.fault_period < 200
    assert (s.fault, s.fault_period, s.counters) == (b.fault, b.fault_period, b.counters)
    assert s.counters.sensor_faults > 1
    assert np.all(slow.hw.last_drive == 0.0) and np.all(batched[0]._valve_volts == 0.0)  # null
    _assert_same((slow, est[-1:]), batched)
