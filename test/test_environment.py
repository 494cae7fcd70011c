"""DDS must never leave loopback: every test process and node environment pins it."""
import os


def test_test_process_is_pinned_to_loopback():
    assert os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE') == 'LOCALHOST'


def test_graph_environment_is_pinned_to_loopback(monkeypatch):
    from bbh_tools.graph import node_environment
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SUBNET')
    assert node_environment(5)['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert node_environment(5)['ROS_DOMAIN_ID'] == '5'
