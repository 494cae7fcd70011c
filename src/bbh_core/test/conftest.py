import pathlib

import pytest

REPO = pathlib.Path(__file__).resolve().parents[3]
BBH1 = REPO / 'config' / 'bbh1.yaml'


@pytest.fixture(scope='session')
def bbh1_path():
    return BBH1


@pytest.fixture(scope='session')
def bbh1():
    from bbh_core.params import load_robot
    return load_robot(BBH1)


@pytest.fixture
def bbh1_values():
    """Flat robot keys of config/bbh1.yaml (without node-only keys)."""
    from bbh_core.params import is_robot_key, load_params_file
    flat = load_params_file(BBH1)['/**']
    return {k: v for k, v in flat.items() if is_robot_key(k)}


BBH2 = REPO / 'config' / 'bbh2.yaml'


@pytest.fixture(scope='session')
def bbh2_path():
    return BBH2


@pytest.fixture(scope='session')
def bbh2():
    from bbh_core.params import load_robot
    return load_robot(BBH2)


@pytest.fixture
def bbh2_values():
    """Flat robot keys of config/bbh2.yaml (without node-only keys)."""
    from bbh_core.params import is_robot_key, load_params_file
    flat = load_params_file(BBH2)['/**']
    return {k: v for k, v in flat.items() if is_robot_key(k)}


@pytest.fixture(scope='session')
def bbh2_standing(bbh2):
    """BBH2 on the vertical rig, settled at rest under PI hold (Table 5.2 gains)."""
    from bbh_core.robot_runs import settle_standing
    return settle_standing(bbh2, 2.5)


BBH1_ROBOT = REPO / 'config' / 'bbh1_robot.yaml'


@pytest.fixture
def bbh1_robot_values():
    """Flat robot keys of config/bbh1_robot.yaml (BBH1 full robot)."""
    from bbh_core.params import is_robot_key, load_params_file
    flat = load_params_file(BBH1_ROBOT)['/**']
    return {k: v for k, v in flat.items() if is_robot_key(k)}
