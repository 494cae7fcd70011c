"""Shared helpers of the in-process node tests: params files, a fake controller distribution."""
import pathlib
import sys
import textwrap

import pytest
import yaml

REPO = pathlib.Path(__file__).resolve().parents[3]
BBH1 = REPO / 'config' / 'bbh1.yaml'
# ROS_DOMAIN_IDs of the est helper: 130-139
DOMAIN_ESTIMATOR, DOMAIN_UNKNOWN = 132, 133
# One domain per controller-graph context: on one domain in one process Fast DDS (Jazzy) can
# keep a destroyed context's endpoints matched in the next one (see bbh_sim's test_sim_node).
DOMAINS_CONTROLLER = (131, 130, 134, 135, 136, 137)

FAKE_MODULE = '''
import numpy as np
from bbh_core.params import ParamSpec


class OffsetHold:
    """u = -K y + offset: a P position hold whose offset makes it bumpless."""

    name = 'offset_hold'

    def __init__(self, n, kp):
        self.kp = kp
        self.offset = np.zeros(n)

    @classmethod
    def specs(cls, prefix='offset_hold'):
        return [ParamSpec(f'{prefix}.kp_per_m', 'float', 'gain [1/m]', default=50.0)]

    @classmethod
    def from_values(cls, values, robot):
        return cls(len(robot.actuators), values['offset_hold.kp_per_m'])

    def reset(self):
        self.offset[:] = 0.0

    def update(self, state, t_s):
        return -self.kp * state.piston_position_m + self.offset

    def initialise_from(self, last_drive, state, t_s):
        self.offset = np.asarray(last_drive) + self.kp * state.piston_position_m
'''


@pytest.fixture
def fake_plugin(tmp_path, monkeypatch):
    """A third-party distribution registering ``offset_hold`` in bbh.controllers."""
    root = tmp_path / 'site'
    info = root / 'fake_bbh_plugin-1.0.dist-info'
    info.mkdir(parents=True)
    (info / 'METADATA').write_text('Metadata-Version: 2.1\nName: fake_bbh_plugin\nVersion: 1.0\n')
    (info / 'entry_points.txt').write_text(
        '[bbh.controllers]\noffset_hold = fake_bbh_node_controllers:OffsetHold\n')
    (root / 'fake_bbh_node_controllers.py').write_text(textwrap.dedent(FAKE_MODULE))
    monkeypatch.syspath_prepend(str(root))
    yield root
    sys.modules.pop('fake_bbh_node_controllers', None)


def write_params(path: pathlib.Path, doc: dict) -> pathlib.Path:
    path.write_text(yaml.safe_dump(doc))
    return path
