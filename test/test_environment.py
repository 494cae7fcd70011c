"""DDS must never leave loopback: every test process and node environment pins it."""
import os

import pytest


def test_test_process_is_pinned_to_loopback():
    assert os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE') == 'LOCALHOST'


def test_graph_environment_is_pinned_to_loopback(monkeypatch):
    from bbh_tools.graph import node_environment
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SUBNET')
    assert node_environment(5)['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert node_environment(5)['ROS_DOMAIN_ID'] == '5'


def test_bbh_node_runs_an_installed_executable_like_ros2_run():
    """``./bbh node PKG EXE`` (the ``ros2 run`` stand-in) runs install/PKG/lib/PKG/EXE and names
    what is wrong with a bad package or executable."""
    import json
    import subprocess
    from conftest import REPO
    ok = subprocess.run([str(REPO / 'bbh'), 'node', 'bbh_tools', 'describing_function', '--json',
                         '--no-plot', '--no-self-check'], capture_output=True, text=True,
                        timeout=300)
    assert ok.returncode == 0, ok.stderr[-2000:]
    # eq 5-38: S_t = 0.0133 in the thesis (our Table 5.2 model gives 0.01320)
    assert json.loads(ok.stdout)['lift_off_saturation_threshold'] == pytest.approx(0.0133, rel=0.02)
    bad = subprocess.run([str(REPO / 'bbh'), 'node', 'bbh_tools', 'no_such_tool'],
                         capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2
    assert "no executable 'no_such_tool'" in bad.stderr and 'describing_function' in bad.stderr
    bad = subprocess.run([str(REPO / 'bbh'), 'node', 'no_such_pkg', 'x'],
                         capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and "'no_such_pkg' is not in the install" in bad.stderr


def test_bbh_play_names_a_missing_recording():
    import subprocess
    from conftest import REPO
    bad = subprocess.run([str(REPO / 'bbh'), 'play', '/no/such/recording'], capture_output=True,
                         text=True, timeout=300)
    assert bad.returncode == 2 and "'/no/such/recording' does not exist" in bad.stderr
