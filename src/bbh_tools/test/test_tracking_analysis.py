"""Square-wave tracking scenarios: the series read from a recording, and the run setup.

The recording is faked at the level of ``bbh_tools.bag.read_recording`` (messages as
namespaces), so no bag files and no ROS are needed."""
from __future__ import annotations

import pathlib
from types import SimpleNamespace as NS

import numpy as np
import pytest

from bbh_tools import bag as bag_module
from bbh_tools import scenario_analysis as sa
from bbh_tools import scenarios
from bbh_tools.scenario_runner import tracking_setup

REPO = pathlib.Path(__file__).resolve().parents[3]
NAMES = ['left_leg', 'right_leg', 'hip', 'left_ankle', 'right_ankle']


def _stamp(k: int) -> NS:
    return NS(stamp=NS(sec=k // 1000, nanosec=(k % 1000) * 1_000_000))


def _state(k: int, left: float, right: float) -> NS:
    return NS(header=_stamp(k), period_index=k,
              joints=NS(name=list(NAMES), position=[left, right, 0.0, 0.1, 0.1]))


def _reference(k: int, demand: float, names=('average_position',)) -> NS:
    return NS(header=_stamp(k), name=list(names), position=[demand] * len(names))


def _fake(monkeypatch, states, refs):
    def read_recording(path, topics=None, **_):
        return {sa.TOPIC_HW_STATE: [(0, m) for m in states],
                sa.TOPIC_REFERENCE: [(0, m) for m in refs]}
    monkeypatch.setattr(bag_module, 'read_recording', read_recording)


def test_series_joins_on_the_period_and_averages_the_legs(monkeypatch):
    old = [_state(k, 9.0, 9.0) for k in range(5)]          # a run before a sim reset
    states = [_state(k, 1e-3 * k, 3e-3 * k) for k in range(10)]
    refs = [_reference(k, 2e-3 * k) for k in range(1, 10)]  # no reference for period 0
    _fake(monkeypatch, old + states, [_reference(k, 9.0) for k in range(5)] + refs)
    s = sa.tracking_series(pathlib.Path('x'), ['left_leg', 'right_leg'])
    assert s.runs == 2
    np.testing.assert_allclose(s.time_s, 1e-3 * np.arange(1, 10))
    np.testing.assert_allclose(s.position_m, 2e-3 * np.arange(1, 10))   # mean of 1k and 3k
    np.testing.assert_allclose(s.demand_m, 2e-3 * np.arange(1, 10))


def test_per_actuator_reference_uses_the_first_output_joint(monkeypatch):
    _fake(monkeypatch, [_state(k, 1e-3, 0.0) for k in range(3)],
          [_reference(k, 5e-3, names=NAMES[:3]) for k in range(3)])
    s = sa.tracking_series(pathlib.Path('x'), ['left_leg'])
    np.testing.assert_allclose(s.demand_m, 5e-3)
    np.testing.assert_allclose(s.position_m, 1e-3)


@pytest.mark.parametrize('joints, refs, match', [
    (['left_knee'], None, "output joints \\['left_knee'\\]"),
    (['left_leg'], 'other', "reference names \\['other'\\]"),
    (['left_leg'], 'none', 'needs /bbh/control/reference'),
])
def test_bad_recordings_are_named(monkeypatch, joints, refs, match):
    states = [_state(k, 0.0, 0.0) for k in range(3)]
    ref_msgs = {None: [_reference(k, 0.0) for k in range(3)],
                'other': [_reference(k, 0.0, names=('other',)) for k in range(3)],
                'none': []}[refs]
    _fake(monkeypatch, states, ref_msgs)
    with pytest.raises(ValueError, match=match):
        sa.tracking_series(pathlib.Path('x'), joints)


def test_setup_of_the_square_wave_scenario():
    sc = scenarios.load(REPO, 'bbh2_square_wave')
    assert sc.points() == [0.0, 0.1, 0.15]
    assert tracking_setup(sc, 0.0) == (('left_leg', 'right_leg'), 25)   # 120 Hz at 1 kHz
    assert sc.node_values('bbh_controller', 0.1)['modal.dither_amplitude'] == 0.1


def test_tracking_needs_the_modal_controller(tmp_path):
    (tmp_path / 'config' / 'scenarios').mkdir(parents=True)
    for f in ('bbh2.yaml', 'controllers_bbh2.yaml', 'estimator_bbh2.yaml'):
        (tmp_path / 'config' / f).write_text((REPO / 'config' / f).read_text())
    body = (REPO / 'config' / 'scenarios' / 'bbh2_square_wave.yaml').read_text()
    (tmp_path / 'config' / 'scenarios' / 'sq.yaml').write_text(
        body.replace('controller: modal ', 'controller: self_excited '))
    sc = scenarios.load(tmp_path, 'sq')
    with pytest.raises(scenarios.ScenarioError, match="controller modal.*'self_excited'"):
        tracking_setup(sc)


def _recording_dir(tmp_path, controller='modal', order=None, demand='square'):
    """A recording directory as bbh_tools.graph writes it: the params files and their order."""
    d = tmp_path / 'bag'
    d.mkdir()
    (d / 'params.yaml').write_text((REPO / 'config' / 'bbh2.yaml').read_text())
    (d / 'controllers_bbh2.yaml').write_text(
        (REPO / 'config' / 'controllers_bbh2.yaml').read_text())
    (d / 'overlay.yaml').write_text(
        f'bbh_controller:\n  ros__parameters:\n    controller: {controller}\n'
        f'    demand: {{kind: {demand}}}\n'
        '    switchable_controllers: [pi_position, self_excited]\n')
    (d / 'params_files.txt').write_text(
        order or 'params.yaml\ncontrollers_bbh2.yaml\noverlay.yaml\n')
    return d


def test_analyse_kind_tracking_reads_legs_and_dither_from_the_recorded_params(
        monkeypatch, tmp_path, capsys):
    """``./bbh analyse BAG --kind tracking``: a 0.1 mm offset under a 120 Hz ripple."""
    import json
    import math
    from bbh_tools.analyse_cli import main
    from bbh_core.control.demand import Demand
    square = Demand('square', 0.0, 2e-3, 0.5, 0.5, 1.0, 2.0)
    n = 8000
    demand = [square(1e-3 * k) for k in range(n)]
    ripple = [0.3e-3 * math.sin(2.0 * math.pi * 120.0 * 1e-3 * k) for k in range(n)]
    states = [_state(k, demand[k] - 0.1e-3 + ripple[k], demand[k] - 0.1e-3 - ripple[k] * 0.5)
              for k in range(n)]
    _fake(monkeypatch, states, [_reference(k, demand[k]) for k in range(n)])
    d = _recording_dir(tmp_path)
    assert main([str(d), '--start-s', '2', '--json', '--no-plot']) == 0     # --kind auto
    out = json.loads(capsys.readouterr().out)
    assert out['kind'] == 'tracking'
    assert out['output_joints'] == ['left_leg', 'right_leg']     # config/controllers_bbh2.yaml
    assert out['averaging_samples'] == 25 and out['levels'] == 6
    assert out['tracking_error_m'] == pytest.approx(0.1e-3, rel=1e-9)
    assert out['ripple_rms_m'] == pytest.approx(0.25 * 0.3e-3 / math.sqrt(2.0), rel=0.03)
    assert out['dither_amplitude'] == 0.1


@pytest.mark.parametrize('controller, order, match', [
    ('self_excited', None, "controller was 'self_excited'"),
    ('modal', 'params.yaml\nmissing.yaml\n', "lists 'missing.yaml'"),
])
def test_analyse_kind_tracking_names_what_is_wrong(monkeypatch, tmp_path, capsys, controller,
                                                   order, match):
    from bbh_tools.analyse_cli import main
    _fake(monkeypatch, [_state(k, 0.0, 0.0) for k in range(3)],
          [_reference(k, 0.0) for k in range(3)])
    d = _recording_dir(tmp_path, controller, order)
    assert main([str(d), '--kind', 'tracking', '--no-plot']) == 2
    assert match in capsys.readouterr().err


@pytest.mark.parametrize('controller, demand, expected', [
    ('modal', 'square', True), ('modal', 'constant', False),       # bbh2_sine_excitation holds
    ('self_excited', 'square', False)])
def test_auto_kind_is_tracking_for_modal_on_a_square_wave(tmp_path, controller, demand, expected):
    from bbh_tools.analyse_cli import _is_square_wave_run
    d = _recording_dir(tmp_path, controller, demand=demand)
    assert _is_square_wave_run(d) is expected
