"""Planar multibody kernel against analytical mechanics and the leg kinematics of eqs 4-1..4-4."""
import math

import numpy as np
import pytest

from bbh_core.daq import Calibration, SensorEmulator
from bbh_core.params import ParamsError, RobotParams
from bbh_core.plant import make_plant
from bbh_core.robots import RobotPlant, build_tree


def _planar(values):
    values = dict(values)
    values['robot.rig'] = 'planar'
    return RobotParams.from_values(values)


def _lagrangian_terms(tree, q, qd, g, eps=1e-6):
    """Coriolis + gravity vector from finite differences of T and V (Lagrange's equations)."""
    n = len(q)
    tree.update(q, qd)
    m0, _ = tree.mass_matrix(g)
    # d/dt (M qd) at qdd = 0 is (dM/dq . qd) qd
    tree.update(q + eps * qd, qd)
    m1, _ = tree.mass_matrix(g)
    tree.update(q - eps * qd, qd)
    m2, _ = tree.mass_matrix(g)
    mdot_qd = (m1 - m2) / (2 * eps) @ qd
    dt_dq = np.zeros(n)
    dv_dq = np.zeros(n)
    for i in range(n):
        dq = np.zeros(n)
        dq[i] = eps
        dt_dq[i] = (tree.kinetic_energy_j(q + dq, qd)
                    - tree.kinetic_energy_j(q - dq, qd)) / (2 * eps)
        dv_dq[i] = (tree.potential_energy_j(q + dq, g)
                    - tree.potential_energy_j(q - dq, g)) / (2 * eps)
    return m0, mdot_qd - dt_dq + dv_dq


@pytest.mark.parametrize('config', ['bbh2', 'bbh1_robot'])
def test_mass_matrix_and_bias_satisfy_lagranges_equations(config, bbh2_values, bbh1_robot_values):
    values = bbh2_values if config == 'bbh2' else bbh1_robot_values
    robot = _planar(values)
    tree = build_tree(robot)
    rng = np.random.default_rng(3)
    q = rng.uniform(-0.3, 0.3, tree.n_dof)
    qd = rng.uniform(-2.0, 2.0, tree.n_dof)
    m_fd, h_fd = _lagrangian_terms(tree, q, qd, 9.81)
    tree.update(q, qd)
    m, h = tree.mass_matrix(9.81)
    np.testing.assert_allclose(m, m.T, atol=1e-14)
    assert np.all(np.linalg.eigvalsh(m) > 0.0)
    np.testing.assert_allclose(h, h_fd, rtol=1e-5, atol=1e-6 * np.abs(h_fd).max())
    # kinetic energy from body velocities equals qd^T M qd / 2
    ke = 0.0
    for i in range(len(tree.names)):
        if tree.mass[i] > 0:
            _, v, _ = tree.point(i, tree.com[i])
            ke += 0.5 * tree.mass[i] * v @ v + 0.5 * tree.inertia[i] * tree.omega[i] ** 2
    assert ke == pytest.approx(0.5 * qd @ m @ qd, rel=1e-12)


def _thesis_spring_displacement(eps_m, alpha_rad):
    """Spring displacement l_s from the pot reading and the heel encoder, eqs 4-1..4-4 (§4.1)."""
    l_ad, l_ab, l_bg, l_be, l_gf = 0.030, 0.240, 0.075, 0.150, 0.150
    diag = math.sqrt(l_ad ** 2 + l_ab ** 2)
    theta = math.atan(l_ad / l_ab) + math.acos(
        (l_ad ** 2 + diag ** 2 - (l_ab + eps_m) ** 2) / (2 * l_ad * diag))     # eq 4-1
    l_ge = math.sqrt(l_bg ** 2 + l_be ** 2 - 2 * l_bg * l_be * math.cos(theta))  # eq 4-2
    beta = math.acos((l_be ** 2 + l_ge ** 2 - l_bg ** 2) / (2 * l_be * l_ge))    # eq 4-3
    angle_beh = math.pi / 2                      # E'H: the foot direction at epsilon = 0, unloaded
    l_gf_def = math.sqrt(l_ge ** 2 + l_bg ** 2
                         - 2 * l_ge * l_bg * math.cos(angle_beh - beta + alpha_rad))  # eq 4-4
    return l_gf_def - l_gf


@pytest.mark.parametrize('eps_m, alpha_rad', [(0.0, 0.0), (0.0, 0.2), (0.012, 0.1),
                                               (-0.02, 0.35), (0.025, 0.05)])
def test_spring_extension_matches_the_thesis_kinematic_transformation(bbh2, eps_m, alpha_rad):
    plant = RobotPlant(bbh2)
    i_knee = plant.joint_names.index('left_knee')
    i_ankle = plant.joint_names.index('left_ankle')
    # find the knee angle that gives this leg actuator extension
    from scipy.optimize import brentq

    def ext(qk):
        plant.y[plant._joint_slice.start + i_knee] = qk
        return plant.snapshot().piston_position_m[0] - eps_m
    qk = brentq(ext, -1.2, 1.2)
    plant.y[plant._joint_slice.start + i_knee] = qk
    plant.y[plant._joint_slice.start + i_ankle] = alpha_rad
    snap = plant.snapshot()
    assert snap.piston_position_m[0] == pytest.approx(eps_m, abs=1e-12)
    assert snap.heel_angle_rad[0] == alpha_rad
    expected = _thesis_spring_displacement(eps_m, alpha_rad)
    assert snap.spring_extension_m[0] == pytest.approx(expected, abs=1e-9)


def test_bbh2_geometry_and_mass_match_the_thesis(bbh2):
    plant = RobotPlant(bbh2)
    snap = plant.snapshot()
    assert bbh2.mechanism.total_mass_kg == pytest.approx(14.78)          # Paper 3 Table 2
    assert snap.piston_position_m == pytest.approx([0.0, 0.0, 0.0], abs=1e-6)  # mid-stroke start
    segs = {name: (a, b) for name, a, b in plant.link_segments()}
    thigh = np.subtract(segs['thigh'][1], segs['thigh'][0])
    assert np.hypot(*thigh) == pytest.approx(0.240)                      # l_AB
    assert math.degrees(math.atan2(-thigh[1], thigh[0])) == pytest.approx(45.0)   # 45 deg hip
    assert np.hypot(*np.subtract(*segs['left_spring'])) == pytest.approx(0.150)  # l_GF
    assert np.hypot(*np.subtract(*segs['left_leg'])) == pytest.approx(0.240)     # l_DC
    # whole-robot CoM above the toes at the start posture (§4.1)
    tree = plant.tree
    tree.update(plant.y[:plant.n], np.zeros(plant.n))
    com_x = sum(tree.mass[i] * tree.point(i, tree.com[i])[0][0] for i in range(len(tree.names)))
    assert com_x / tree.mass.sum() == pytest.approx(snap.foot_position_m[0, 0], abs=2e-4)


def test_unknown_mechanism_key_and_bad_body_are_rejected_by_name(bbh2_values):
    bad = dict(bbh2_values)
    bad['mechanism.thigh.mass_kgs'] = 1.0
    with pytest.raises(ParamsError, match='mechanism.thigh.mass_kgs'):
        RobotParams.from_values(bad)
    bad = dict(bbh2_values)
    bad['actuators.hip.rod_body'] = 'tail'
    with pytest.raises(ParamsError, match='actuators.hip.rod_body'):
        RobotParams.from_values(bad)
    bad = dict(bbh2_values)
    bad['mechanism.left_foot.parent'] = 'right_foot'
    with pytest.raises(ParamsError, match='mechanism.left_foot.parent'):
        RobotParams.from_values(bad)
    bad = dict(bbh2_values)
    bad['rig.load_mass_kg'] = 1.0                 # a bench-only key on a robot rig
    with pytest.raises(ParamsError, match='rig.load_mass_kg'):
        RobotParams.from_values(bad)


def test_make_plant_picks_the_rig(bbh1, bbh2, bbh2_values):
    from bbh_core.plant import BenchLegPlant
    assert isinstance(make_plant(bbh1), BenchLegPlant)
    assert isinstance(make_plant(bbh2), RobotPlant)
    n_free = {}
    for rig in ('fixed_body', 'vertical', 'planar', 'pinned_foot'):
        v = dict(bbh2_values)
        v['robot.rig'] = rig
        if rig == 'pinned_foot':
            v['rig.initial_clearance_m'] = 0.0
        n_free[rig] = make_plant(RobotParams.from_values(v)).n
    assert n_free == {'fixed_body': 5, 'vertical': 6, 'planar': 8, 'pinned_foot': 8}


def test_heel_encoder_counts_round_trip(bbh2):
    plant = RobotPlant(bbh2)
    i_ankle = plant._joint_slice.start + plant.joint_names.index('right_ankle')
    plant.y[i_ankle] = -0.25
    snap = plant.snapshot()
    counts = SensorEmulator(bbh2).encoder_counts(snapshot=snap)
    assert counts.dtype == np.uint32 and counts.shape == (4,)
    assert counts[1] == (1 << 24) - round(0.25 * 8000 / (2 * math.pi))     # 8000 counts/rev, wraps
    angles = Calibration(bbh2).encoder_angles_rad(counts)
    np.testing.assert_allclose(angles, [0.0, -0.25], atol=2 * math.pi / 8000)
    analog = SensorEmulator(bbh2).analog_inputs_v(snap)
    np.testing.assert_allclose(Calibration(bbh2).to_si(analog).piston_pressure_pa,
                               snap.piston_pressure_pa, atol=32e5 * 20 / 65536)


@pytest.mark.parametrize('name', ['bbh2.yaml', 'bbh1_robot.yaml'])
def test_every_robot_value_names_its_source(bbh2_path, name):
    """As for config/bbh1.yaml: each leaf value under /** carries a '# source' comment."""
    import re
    path = bbh2_path.parent / name
    section = path.read_text().split('\nbbh_sim:')[0]
    missing = []
    for line in section.splitlines():
        m = re.match(r'^\s+([a-z_0-9]+):\s+(\S.*)$', line)
        if not m:
            continue
        numeric = re.match(r'\[?-?[0-9.]', m.group(2)) is not None
        if not numeric and m.group(1) in ('use_sim_time', 'name', 'parent', 'joint', 'joint_name',
                                          'body', 'body_a', 'body_b', 'base_body', 'rod_body'):
            continue
        value = m.group(2).split('#')[0].strip()
        if not value:
            continue
        comment = m.group(2).split('#', 1)[1] if '#' in m.group(2) else ''
        if not re.search(r'Table|eq |§|Paper|Fig|estimate|standard', comment):
            missing.append(line.strip())
    assert not missing, f'values without a thesis source or estimate note: {missing}'


@pytest.mark.parametrize('fixture', ['bbh2_values', 'bbh1_robot_values', 'bbh1_values'])
def test_schema_resolves_in_declaration_rounds_like_a_ros_node(fixture, request):
    """A node only sees values it declared: the schema must close in rounds."""
    from bbh_core.params import resolve_robot_specs
    values = request.getfixturevalue(fixture)
    rounds = []

    def declare(specs):
        rounds.append(len(specs))
        return {s.name: values[s.name] if s.name in values else s.default for s in specs}
    resolved = resolve_robot_specs(declare)
    assert set(values) <= set(resolved)
    RobotParams.from_values(resolved)
    assert len(rounds) <= 5


def test_bench_schema_resolves_in_two_rounds(bbh1_values):
    """bbh_tools.node_support.declare_robot declares robot_specs({}) then robot_specs(values)."""
    from bbh_core.params import robot_specs
    first = {s.name: bbh1_values[s.name] for s in robot_specs({}) if s.name in bbh1_values}
    second = {s.name: bbh1_values[s.name] for s in robot_specs(first) if s.name in bbh1_values}
    RobotParams.from_values({**first, **second})
