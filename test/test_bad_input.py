"""Bad input gets a clear error naming the offending value, never a traceback."""
import subprocess

import pytest

from conftest import BBH1, DOMAIN_BAD, INSTALL


def _run(role, args, env_extra=None, timeout=60):
    from bbh_tools.graph import executable_path, node_environment
    env = node_environment(DOMAIN_BAD)
    env.update(env_extra or {})
    return subprocess.run([str(executable_path(INSTALL, role)), '--ros-args', *args],
                          capture_output=True, text=True, env=env, timeout=timeout)


def _variant(tmp_path, old, new):
    text = BBH1.read_text()
    assert old in text
    f = tmp_path / 'variant.yaml'
    f.write_text(text.replace(old, new, 1))
    return f


@pytest.mark.parametrize('role', ['sim', 'hw', 'controller'])
def test_unknown_key_exits_naming_it(tmp_path, role):
    f = _variant(tmp_path, '    rig:\n', '    rig:\n      load_mas_kg: 1.0\n')
    r = _run(role, ['--params-file', str(f)])
    assert r.returncode != 0
    assert 'rig.load_mas_kg' in r.stderr
    assert 'Traceback' not in r.stderr


def test_negative_mass_exits_naming_it(tmp_path):
    f = _variant(tmp_path, 'load_mass_kg: 0.5', 'load_mass_kg: -0.5')
    r = _run('sim', ['--params-file', str(f)])
    assert r.returncode != 0 and 'rig.load_mass_kg' in r.stderr


def test_unknown_controller_lists_the_available_ones(tmp_path):
    f = _variant(tmp_path, 'controller: pi_position', 'controller: pid_magic')
    r = _run('controller', ['--params-file', str(f)])
    assert r.returncode != 0
    assert 'pid_magic' in r.stderr and 'pi_position' in r.stderr


def test_missing_params_file_exits_non_zero(tmp_path):
    r = _run('hw', ['--params-file', str(tmp_path / 'nope.yaml')])
    assert r.returncode != 0


def test_node_refuses_to_start_without_loopback_discovery():
    r = _run('hw', ['--params-file', str(BBH1)],
             env_extra={'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'})
    assert r.returncode != 0
    assert 'ROS_AUTOMATIC_DISCOVERY_RANGE' in r.stderr


def test_corrupt_bag_gives_an_error_not_a_traceback(tmp_path, capsys):
    from bbh_tools import analyse_cli
    bag = tmp_path / 'bag' / 'seg_00000'
    bag.mkdir(parents=True)
    (bag / 'metadata.yaml').write_text('rosbag2_bagfile_information: [not, valid')
    (bag / 'seg_00000_0.mcap').write_bytes(b'\x89MCAP0\r\n' + b'garbage' * 100)
    code = analyse_cli.main([str(tmp_path / 'bag'), '--json'])
    err = capsys.readouterr().err
    assert code == 2
    assert 'Traceback' not in err and str(tmp_path) in err
