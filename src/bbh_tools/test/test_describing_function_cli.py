"""The ``describing_function`` CLI: JSON figures, self-check and argument errors."""
from __future__ import annotations

import json

import pytest

from bbh_tools.describing_function_cli import main


def test_json_figures_and_self_check(tmp_path, capsys):
    png = tmp_path / 'n.png'
    rc = main(['--json', '--plot', str(png), '--check-saturations', '0.01,0.02'])
    out = capsys.readouterr().out
    assert rc == 0
    res = json.loads(out)          # exactly one JSON object
    assert res['limit_cycle_frequency_rad_s'] == pytest.approx(17.844, rel=1e-3)
    assert res['natural_frequency_rad_s'] == pytest.approx(17.795, abs=5e-4)
    assert res['df_gain_at_intersection'] == pytest.approx(0.02282, rel=5e-3)
    assert res['lift_off_saturation_threshold'] == pytest.approx(0.0133, rel=1e-2)
    assert res['self_check']['passed'] is True
    for run in res['self_check']['runs']:
        assert abs(run['amplitude_error']) < 0.02
    assert len(res['open_loop_tf_thesis_form']['denominator']) == 7
    assert png.read_bytes()[:4] == b'\x89PNG'


def test_override_changes_amplitude_not_frequency(capsys):
    assert main(['--json', '--no-plot', '--no-self-check']) == 0
    base = json.loads(capsys.readouterr().out)
    assert main(['--json', '--no-plot', '--no-self-check', '--set',
                 'force_gain_m_per_n=0.01']) == 0
    doubled = json.loads(capsys.readouterr().out)
    # N_H halves when K_u doubles (H scales with K_u), the crossing frequency does not move
    assert doubled['limit_cycle_frequency_rad_s'] == pytest.approx(
        base['limit_cycle_frequency_rad_s'], rel=1e-9)
    assert doubled['df_gain_at_intersection'] == pytest.approx(
        base['df_gain_at_intersection'] / 2.0, rel=1e-9)


@pytest.mark.parametrize('argv, word', [
    (['--set', 'mass=3'], 'mass'),
    (['--set', 'mass_kg=abc'], 'mass_kg'),
    (['--set', 'mass_kg=-1'], 'mass_kg'),
    (['--saturation', '-0.1'], 'saturation'),
    (['--check-saturations', '0.01,x'], 'check-saturations'),
])
def test_bad_arguments_exit_2_naming_the_value(argv, word, capsys):
    assert main(argv + ['--no-plot']) == 2
    err = capsys.readouterr().err
    assert err.startswith('describing_function: error:') and word in err
