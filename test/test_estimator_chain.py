"""sim -> hw -> estimator -> controller -> hw -> sim in lock-step, as five processes (BBH1 bench).

The controller runs on the estimator's HopperState (input hopper_state).  The
bag must show one HopperState and one valve command per period, the command
of period k computed from the state of period k, and the BBH1 spring
displacement from the accumulator law on the recorded pressures.
"""
import numpy as np

from conftest import BBH1, INSTALL, bbh1_estimator_overlay

DOMAIN_CHAIN = 138          # est helper's domains: 130-139
DURATION_S = 2.0

OVERLAY = bbh1_estimator_overlay(DURATION_S, controller_on_estimate=True)

TOPICS = (('/bbh/hw/state', 'bbh_msgs/msg/HwState'),
          ('/bbh/estimation/hopper_state', 'bbh_msgs/msg/HopperState'),
          ('/bbh/control/valve_command', 'bbh_msgs/msg/ValveCommand'),
          ('/bbh/sim/plant_state', 'bbh_msgs/msg/PlantState'))


def _one_per_period(messages):
    out = {}
    for _, m in messages:
        out.setdefault(m.period_index, []).append(m)
    return out


def test_estimator_controller_chain_lockstep(tmp_path):
    from bbh_core.control.pi import PiPositionController
    from bbh_core.control.base import ControlInputBuilder
    from bbh_core.estimation import HopperEstimator
    from bbh_core.params import load_robot, node_params
    from bbh_tools.bag import read_recording
    from bbh_tools.graph import Graph, topics_parameter

    overlay = tmp_path / 'overlay.yaml'
    overlay.write_text(OVERLAY)
    bag = tmp_path / 'bag'
    graph = Graph(INSTALL, [BBH1, overlay], tmp_path / 'logs', DOMAIN_CHAIN)
    with graph:
        graph.start('recorder', {'output_dir': str(bag), 'topics': topics_parameter(TOPICS)})
        graph.start('hw')
        graph.start('estimator')
        graph.start('controller')
        graph.start('sim', {'wait_for_subscribers':
                            '["/bbh/daq/sample=1","/bbh/hw/state=2",'
                            '"/bbh/estimation/hopper_state=2","/bbh/control/valve_command=2"]'})
        assert graph.wait('sim', 600) == 0, graph.log('sim')[-2000:]
    assert 'missed commands 0' in graph.log('sim')
    data = read_recording(bag, topics=[t for t, _ in TOPICS])
    n = int(round(DURATION_S / 1e-3))
    hw = _one_per_period(data['/bbh/hw/state'])
    est = _one_per_period(data['/bbh/estimation/hopper_state'])
    cmd = _one_per_period(data['/bbh/control/valve_command'])
    # 'missed commands 0' above: the simulator got the command of every period.  It starts
    # only once the recorder has matched every publisher (/bbh/recorder/status), so every
    # period is recorded and answered exactly once (the start-up handshake may repeat period 0)
    for rec in (hw, est, cmd):
        assert sorted(rec) == list(range(n))
    first = 1
    assert all(len(est[k]) == 1 and len(cmd[k]) == 1 for k in range(first, n))
    # replay the recorded hardware state through the core estimator and PI law
    robot = load_robot(BBH1)
    values = node_params(overlay, 'bbh_estimator')
    core = HopperEstimator(robot, {k: v for k, v in values.items() if k.startswith('estimator.')})
    ctrl_values = node_params(BBH1, 'bbh_controller')
    pi = PiPositionController.from_values(
        {k: v for k, v in ctrl_values.items() if k.split('.')[0] in ('pi_position', 'demand')},
        robot)
    ls, ls_rec, u, u_rec, st, st_rec = [], [], [], [], [], []
    builder = ControlInputBuilder(robot, 50.0)
    for k in range(first, n):
        h = hw[k][-1]
        e = core.update(k * 1e-3, h.joints.position, [p.fluid_pressure for p in h.pressures])
        ls.append(e.spring_displacement_m[0])
        ls_rec.append(est[k][0].spring_displacement_m[0])
        st.append(bool(e.stance[0]))
        st_rec.append(bool(est[k][0].stance[0]))
        state = builder.build(h.joints.position, [0.0])
        if k == first:
            # pick up the node's PI integral from its command of this period (bumpless start)
            pi.initialise_from(np.array(cmd[k][0].drive), state, k * 1e-3)
        u.append(pi.update(state, k * 1e-3)[0])
        u_rec.append(cmd[k][0].drive[0])
    np.testing.assert_allclose(ls_rec, ls, atol=1e-12)
    # the command of period k is the PI law on the state of period k
    np.testing.assert_allclose(u_rec, u, atol=1e-9)
    # the bench leg hangs free: the gas spring carries the rod's weight, l_s = M g / k with the
    # accumulator stiffness k = A_p^2 n P / V at the unloaded pressure (eqs 3-8, 3-9)
    a = robot.actuators[0]
    p_u = robot.supply_pressure_pa * a.annulus_area_m2 / a.piston_area_m2
    v_u = float(core.gas_spring.gas_volume_m3(p_u)[0])
    k_gas = a.piston_area_m2 ** 2 * a.accumulator.adiabatic_index * p_u / v_u
    expected = robot.rig.load_mass_kg * robot.rig.gravity_m_s2 / k_gas
    assert 0.8 < np.median(ls) / expected < 1.25
    # the node's phase decisions are the core's (on the bench, seal friction of +-105 N moves
    # l_s by ~20 mm, so pressure-based stance flags here reflect friction, not contact)
    assert st_rec[200:] == st[200:]           # after the first phase decisions
