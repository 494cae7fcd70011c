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
    ('scenario:\n  description: x\n  params: [config/bbh2.yaml]\n  analysis: landing\n'
     '  runner: in_process\n  graph: estimator_chain\n', 'scenario.runner'),
    ('scenario:\n  description: x\n  params: [config/bbh2.yaml]\n  analysis: hopping\n'
     '  sweep: {parameter: bbh_controller.x, values: [1]}\n  trends: [amplitude_falls]\n',
     'scenario.trends'),
    ('scenario:\n  description: x\n  params: [config/bbh2.yaml]\n  analysis: hopping\n'
     '  trends: [amplitude_rises]\n', 'scenario.trends'),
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


def test_in_process_threshold_sweep_brackets_the_lever_scaled_describing_function(tmp_path):
    """``./bbh run bbh2_lift_off_threshold --in-process`` on two points, shortened: S = 0.003
    stands on the 3 Hz bounce mode, S = 0.0075 hops every cycle; the describing-function
    S_t (eq 5-38) over the leg lever 3.48 (README "Scenarios") lies between them."""
    from bbh_tools.scenario_runner import run_hopping, summary
    sc = scenarios.load(REPO, 'bbh2_lift_off_threshold')
    sc.sweep_values = [0.003, 0.0075]
    sc.overlay['bbh_sim']['ros__parameters']['duration_s'] = 10.0
    sc.analysis_start_s = 6.0
    out = run_hopping(sc, tmp_path, 0, 'mcap', in_process=True, workers=1)
    low, high = out['runs']
    assert out['runner'] == 'in_process' and 'bag' not in low
    assert low['lift_off_fraction'] == 0.0 and high['lift_off_fraction'] == 1.0
    assert low['hop_frequency_hz'] == pytest.approx(3.0, rel=0.05)
    assert out['describing_function_threshold'] == pytest.approx(0.0133, abs=2e-4)
    assert 0.003 < out['lift_off_threshold'] < 0.0075
    assert 0.003 < out['describing_function_threshold'] / 3.48 < 0.0075
    assert out['lift_off_threshold_truth'] == pytest.approx(out['lift_off_threshold'])
    assert (tmp_path / 'bbh2_lift_off_threshold.png').is_file()
    assert 'describing function S_t = 0.013' in summary(out)


def test_in_process_refuses_graph_only_scenarios(capsys, monkeypatch):
    from bbh_tools import scenario_runner
    monkeypatch.setattr(scenario_runner, 'ROOT', REPO)
    assert scenario_runner.main(['bbh1_bench', '--in-process']) == 2
    err = capsys.readouterr().err
    assert 'bbh1_bench' in err and 'runs only through the ROS graph' in err
    with pytest.raises(scenarios.ScenarioError, match='no in-process loop'):
        scenario_runner.in_process_loop(scenarios.load(REPO, 'bbh1_bench'))


def test_landing_summary_gives_lift_offs_against_the_flag_and_the_spring_return():
    from bbh_tools.scenario_runner import landing_summary
    run = {'label': 'v_0.24', 'landings': [{'leg': 0, 'touchdown_time_s': 0.032,
                                             'estimate_m_s': 0.249, 'truth_m_s': 0.24,
                                             'error_m_s': 0.009}],
           'touchdown_errors_s': [4.75e-3, -1e-3], 'lift_off_errors_s': [5.84e-3, 2e-3],
           'lift_off_return_errors_s': [-0.05e-3, -0.2e-3], 'false_events': 0,
           'missed_events': 0}
    text = landing_summary({'scenario': 'bbh2_planar_landing', 'description': 'd',
                            'runs': [run], 'max_velocity_error_m_s': 0.009})
    assert '0/0, 4.8 / 5.8 / 0.2' in text, text
    run['lift_off_return_errors_s'] = []
    assert '0/0, 4.8 / 5.8 / -' in landing_summary({'scenario': 's', 'description': 'd',
                                                    'runs': [run],
                                                    'max_velocity_error_m_s': 0.009})


def test_only_the_trends_the_thesis_reports_are_checked():
    """§5.2.3 reports both along S; Figs 4.13-4.15 only the growing swing along the frequency
    (a hop frequency that rises with the excitation frequency is not a failure)."""
    from bbh_tools.scenario_runner import summary
    assert scenarios.load(REPO, 'bbh2_self_excited').trends == ['amplitude_rises',
                                                                'frequency_falls']
    assert scenarios.load(REPO, 'bbh2_sine_excitation').trends == ['amplitude_rises']
    assert scenarios.load(REPO, 'bbh2_square_wave').trends == []
    run = {'label': 'f_1', 'hop_frequency_hz': 2.1, 'spring_displacement_amplitude_m': 3.8e-3,
           'lift_off_fraction': 0.0}
    out = {'scenario': 's', 'description': 'd', 'runs': [run], 'analysis_start_s': 4.0,
           'plot': 'p.png', 'trends': {'amplitude_rises': True}}
    text = summary(out)
    assert 'thesis trends: l_s amplitude rises with the swept value: met' in text
    assert 'frequency' not in text.split('thesis trends:')[1]
    out['trends'] = {'amplitude_rises': False, 'frequency_falls': None}
    assert 'rises with the swept value: not met; hop frequency falls with it: -' in summary(out)


def test_a_scenario_file_of_ones_own_runs_from_its_path(tmp_path, capsys, monkeypatch):
    """``./bbh run my_sweep.yaml --in-process``: a file outside config/scenarios (here the
    sine scenario of §4.3.2 at 1 and 3 Hz only) runs under its stem, with its params files
    still taken from the repository; 1 Hz stays on the ground (Fig 4.13), 3 Hz lifts off
    every cycle from 4 s (Fig 4.15)."""
    import json
    from bbh_tools import scenario_runner
    monkeypatch.setattr(scenario_runner, 'ROOT', REPO)
    text = (REPO / 'config' / 'scenarios' / 'bbh2_sine_excitation.yaml').read_text()
    mine = tmp_path / 'my_sine.yaml'
    mine.write_text(text.replace('values: [1.0, 2.0, 3.0]', 'values: [1.0, 3.0]'))
    monkeypatch.chdir(tmp_path)
    assert scenario_runner.main(['my_sine.yaml', '--in-process', '--json', '--workers', '1',
                                 '--out', str(tmp_path / 'out')]) == 0
    out = json.loads(capsys.readouterr().out)
    one, three = out['runs']
    assert (one['value'], three['value']) == (1.0, 3.0)
    assert one['lift_off_fraction'] in (0.0, None) and three['lift_off_fraction'] == 1.0
    assert (tmp_path / 'out' / 'my_sine.png').is_file()
    assert scenario_runner.main([str(tmp_path / 'nope.yaml'), '--in-process']) == 2
    assert "scenario file" in capsys.readouterr().err
