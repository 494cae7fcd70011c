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
