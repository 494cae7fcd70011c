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
