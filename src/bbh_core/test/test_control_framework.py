"""Controller framework: entry-point discovery, unknown names, one schema, bumpless switching."""
import importlib.metadata as md
import pathlib
import sys
import textwrap

import numpy as np
import pytest

from bbh_core.control import registry
from bbh_core.control.base import ControlInput, ControlInputBuilder
from bbh_core.control.pi import PiPositionController
from bbh_core.params import ParamsError, node_params

REPO = pathlib.Path(__file__).resolve().parents[3]

FAKE_MODULE = '''
import numpy as np
from bbh_core.params import ParamSpec


class OffsetHold:
    """u = -K y + offset: a P position hold whose offset makes it bumpless."""

    name = 'offset_hold'

    def __init__(self, n, kp):
        self.kp = kp
        self.offset = np.zeros(n)

    @classmethod
    def specs(cls, prefix='offset_hold'):
        return [ParamSpec(f'{prefix}.kp_per_m', 'float', 'gain [1/m]', default=50.0)]

    @classmethod
    def from_values(cls, values, robot):
        return cls(len(robot.actuators), values['offset_hold.kp_per_m'])

    def reset(self):
        self.offset[:] = 0.0

    def update(self, state, t_s):
        return -self.kp * state.piston_position_m + self.offset

    def initialise_from(self, last_drive, state, t_s):
        self.offset = np.asarray(last_drive) + self.kp * state.piston_position_m


class Misnamed(OffsetHold):
    name = 'something_else'
'''


def make_fake_distribution(root: pathlib.Path, dist: str, entries: dict[str, str],
                           module: str | None = None) -> None:
    """A minimal installed distribution (dist-info with entry points) under ``root``."""
    info = root / f'{dist}-1.0.dist-info'
    info.mkdir(parents=True)
    (info / 'METADATA').write_text(f'Metadata-Version: 2.1\nName: {dist}\nVersion: 1.0\n')
    lines = ['[bbh.controllers]'] + [f'{k} = {v}' for k, v in entries.items()]
    (info / 'entry_points.txt').write_text('\n'.join(lines) + '\n')
    if module is not None:
        (root / 'fake_bbh_controllers.py').write_text(textwrap.dedent(module))


@pytest.fixture
def fake_plugin(tmp_path, monkeypatch):
    make_fake_distribution(tmp_path, 'fake_bbh_plugin',
                           {'offset_hold': 'fake_bbh_controllers:OffsetHold',
                            'misnamed': 'fake_bbh_controllers:Misnamed'}, FAKE_MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))
    yield tmp_path
    sys.modules.pop('fake_bbh_controllers', None)


def test_third_party_distribution_is_discovered(fake_plugin):
    assert {'offset_hold', 'misnamed'} <= set(registry.available())
    cls = registry.load('offset_hold')
    assert cls.__name__ == 'OffsetHold' and isinstance(cls, type)
    assert cls.name == "offset_hold"


def test_unknown_name_lists_available(fake_plugin):
    with pytest.raises(ParamsError) as exc:
        registry.load('no_such_law')
    assert exc.value.key == 'controller'
    msg = str(exc.value)
    assert "unknown controller 'no_such_law'" in msg
    listed = msg.split('available controllers: ')[1].split(', ')
    assert listed == sorted(listed) and 'offset_hold' in listed and 'misnamed' in listed


def test_name_attribute_must_match_registration(fake_plugin):
    with pytest.raises(ParamsError, match="registered as 'misnamed'.*'something_else'"):
        registry.load('misnamed')


def test_conflicting_registrations_are_reported(fake_plugin, tmp_path_factory, monkeypatch):
    other = tmp_path_factory.mktemp('other')
    make_fake_distribution(other, 'other_plugin', {'offset_hold': 'elsewhere:Thing'})
    monkeypatch.syspath_prepend(str(other))
    with pytest.raises(registry.RegistryError, match='offset_hold.*twice'):
        registry.discover()


def test_pi_position_is_registered_in_setup_py():
    text = (REPO / 'src' / 'bbh_core' / 'setup.py').read_text()
    assert "'bbh.controllers'" in text
    assert "'pi_position = bbh_core.control.pi:PiPositionController'" in text
    try:
        md.distribution('bbh_core')
    except md.PackageNotFoundError:
        pytest.skip('bbh_core is not installed (run through ./bbh test to check the metadata)')
    assert registry.load('pi_position') is PiPositionController


def test_shared_keys_must_agree():
    from bbh_core.params import ParamSpec

    class A:
        @classmethod
        def specs(cls, prefix):
            return [ParamSpec('demand.kind', 'str', 'x', default='sine')]

    class B(A):
        @classmethod
        def specs(cls, prefix):
            return [ParamSpec('demand.kind', 'str', 'x', default='square')]

    with pytest.raises(ParamsError, match="demand.kind.*'a' and 'b'"):
        registry.combined_specs({'a': A, 'b': B})
    # identical declarations (pi's demand.* twice) merge into one schema
    specs = registry.combined_specs({'pi_position': PiPositionController,
                                     'again': PiPositionController})
    names = [s.name for s in specs]
    assert len(names) == len(set(names))
    n_demand = sum(n.startswith('demand.') for n in names)
    assert n_demand == 7 and len(names) == 2 * (len(PiPositionController.specs()) - 7) + 7


def _pi_values():
    return {k: v for k, v in node_params(REPO / 'config' / 'bbh1.yaml', 'bbh_controller').items()
            if k.split('.')[0] in ('pi_position', 'demand')}


def test_pi_from_values_both_signatures_agree(bbh1):
    a = PiPositionController.from_values(_pi_values(), bbh1)
    b = PiPositionController.from_values(_pi_values(), 1, bbh1.control_period_s)
    builder = ControlInputBuilder(bbh1, 50.0)
    for k in range(50):
        s = builder.build([0.001 * np.sin(k / 10)], [60e5])
        np.testing.assert_array_equal(a.update(s, k * 1e-3), b.update(s, k * 1e-3))


def test_control_input_builder_force_and_velocity(bbh1):
    b = ControlInputBuilder(bbh1, 1000.0)
    a = bbh1.actuators[0]
    s0 = b.build([0.0], [100e5])
    assert s0.actuator_force_n[0] == pytest.approx(100e5 * a.piston_area_m2
                                                   - bbh1.supply_pressure_pa * a.annulus_area_m2)
    v = [b.build([0.01 * k * 1e-3], [100e5]).piston_velocity_m_s[0] for k in range(1, 40)]
    assert v[-1] == pytest.approx(0.01, rel=1e-3)        # ramp at 10 mm/s
    with pytest.raises(ValueError, match='need 1 positions'):
        b.build([0.0, 0.0], [1.0])


def _run_switching(robot, classes, schedule, n=600):
    """PI loop on a first-order actuator (y' = 0.05 m/s per unit drive); switch at given periods."""
    values = {**_pi_values(), 'offset_hold.kp_per_m': 50.0}
    sw = registry.ControllerSwitcher(list(classes), 'pi_position', values, robot, classes)
    builder = ControlInputBuilder(robot, 50.0)
    y = np.zeros(1)
    drives, active = [], []
    for k in range(n):
        if k in schedule:
            sw.request_switch(schedule[k])
        st = builder.build(y, [60e5])
        u = sw.update(st, k * robot.control_period_s)
        drives.append(u[0])
        active.append(sw.active_name)
        y = y + 0.05 * u * robot.control_period_s
    return np.array(drives), active, sw


def test_bumpless_switch_there_and_back(bbh1, fake_plugin):
    classes = {'pi_position': PiPositionController, 'offset_hold': registry.load('offset_hold')}
    schedule = {700: 'offset_hold', 1100: 'pi_position'}
    drives, active, sw = _run_switching(bbh1, classes, schedule, n=1500)
    assert active[699] == 'pi_position' and active[700] == 'offset_hold'
    assert active[1100] == 'pi_position' and sw.switches == 2
    for k in schedule:
        # the first output of the new controller is the last drive: no jump in the valve command
        assert drives[k] == pytest.approx(drives[k - 1], abs=1e-12)
        assert abs(drives[k - 1]) > 0.1            # a switch under load, not at rest
        # and the next periods continue smoothly (steps no bigger than the loop's own)
        assert abs(drives[k + 1] - drives[k]) < 0.02
    # and the drive is genuinely different from what the old controller would do
    assert np.ptp(drives[1100:1500]) > 0.0


def test_initialise_from_is_exact_for_pi(bbh1):
    pi = PiPositionController.from_values(_pi_values(), bbh1)
    st = ControlInputBuilder(bbh1, 50.0).build([0.004], [60e5])
    pi.initialise_from(np.array([0.37]), st, 2.0)
    assert pi.update(st, 2.0)[0] == pytest.approx(0.37, abs=1e-12)


def test_switch_to_unknown_is_refused(bbh1):
    classes = {'pi_position': PiPositionController}
    sw = registry.ControllerSwitcher(['pi_position'], 'pi_position', _pi_values(), bbh1, classes)
    with pytest.raises(KeyError, match='not switchable.*pi_position'):
        sw.request_switch('offset_hold')


def test_switcher_rejects_bad_drive(bbh1):
    class Bad(PiPositionController):
        def update(self, state, t_s):
            return np.array([np.nan])

    sw = registry.ControllerSwitcher(['x'], 'x', _pi_values(), bbh1,
                                     {'x': type('X', (Bad,), {'name': 'x',
                                                              'specs': classmethod(
                                                                  lambda c, p='x':
                                                                  PiPositionController.specs())})})
    with pytest.raises(ValueError, match="controller 'x' returned"):
        sw.update(ControlInput(np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(1)), 0.0)
