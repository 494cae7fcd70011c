"""Scenario files: every file in config/scenarios loads; sweeps set one parameter;
errors name the key."""
import pathlib

import pytest

from bbh_tools import scenarios

REPO = pathlib.Path(__file__).resolve().parents[3]


def test_every_scenario_loads_with_its_params_files():
    names = scenarios.available(REPO)
    assert {'bbh1_bench', 'bbh2_self_excited', 'bbh2_sine_excitation',
            'bbh2_lift_off_threshold'} <= set(names)
    for name in names:
        sc = scenarios.load(REPO, name)
        assert sc.duration_s > 0.0 and all(p.is_file() for p in sc.params)


def test_sweep_value_reaches_the_node_and_nothing_else_changes():
    sc = scenarios.load(REPO, 'bbh2_self_excited')
    assert sc.points() == [0.0, 0.01, 0.02, 0.03]
    base = sc.node_values('bbh_controller')
    swept = sc.node_values('bbh_controller', 0.03)
    assert base['self_excited.saturation_limit'] == 0.02     # config/controllers_bbh2.yaml
    assert swept['self_excited.saturation_limit'] == 0.03
    assert {k for k in base if base[k] != swept[k]} == {'self_excited.saturation_limit'}
    # overlay keys win over the params files; robot keys come through /**
    assert swept['controller'] == 'self_excited' and swept['self_excited.engage_s'] == 2.0
    assert swept['robot.name'] == 'bbh2'
    assert 'saturation_limit: 0.03' in sc.overlay_text(0.03)


@pytest.mark.parametrize('body, key', [
    ('scenario:\n  params: [config/bbh2.yaml]\n  analysis: hopping\n', 'description'),
    ('scenario:\n  description: x\n  params: [config/nope.yaml]\n  analysis: hopping\n',
     'config/nope.yaml'),
    ('scenario:\n  description: x\n  params: [config/bbh2.yaml]\n  analysis: fft\n',
     'scenario.analysis'),
    ('scenario:\n  description: x\n  params: [config/bbh2.yaml]\n  analysis: hopping\n'
     '  sweep: {parameter: bbh_controller.x, values: []}\n', 'scenario.sweep'),
    ('scenario:\n  description: x\n  params: [config/bbh2.yaml]\n  analysis: hopping\n'
     '  colour: red\n', 'colour'),
])
def test_bad_scenario_files_name_the_key(tmp_path, body, key):
    (tmp_path / 'config' / 'scenarios').mkdir(parents=True)
    (tmp_path / 'config' / 'bbh2.yaml').write_text(
        (REPO / 'config' / 'bbh2.yaml').read_text())
    (tmp_path / 'config' / 'scenarios' / 'bad.yaml').write_text(body)
    with pytest.raises(scenarios.ScenarioError, match=key.replace('.', r'\.')):
        scenarios.load(tmp_path, 'bad')
    with pytest.raises(scenarios.ScenarioError, match='unknown scenario'):
        scenarios.load(tmp_path, 'missing')
