"""The in-process BBH1 bench run against the thesis's bench figures (§3.3, Paper 1 Table 3)."""
import dataclasses

import numpy as np
import pytest

from bbh_core.analysis.bench import (THESIS_COULOMB_FRICTION_N,
                                     THESIS_ERROR_TIME_INTEGRAL_THEORY_M_S, analyse_bench)
from bbh_core.closed_loop import run_closed_loop
from bbh_core.control import PiPositionController
from bbh_core.params import node_params

DURATION_S = 6.0


def _run(robot, bbh1_path, kind='square'):
    values = dict(node_params(bbh1_path, 'bbh_controller'))
    values['demand.kind'] = kind
    ctrl = PiPositionController.from_values(values, 1, robot.control_period_s)
    trace = run_closed_loop(robot, ctrl, DURATION_S)
    m = analyse_bench(trace.time_s, trace.demand_m[:, 0], trace.measured_position_m[:, 0],
                      trace.measured_pressure_pa[:, 0], robot.actuators[0].piston_area_m2)
    return trace, m


@pytest.mark.parametrize('kind', ['square', 'sine'])
def test_stalls_recover_the_thesis_friction_and_error_time_integral(bbh1, bbh1_path, kind):
    """Figs 3.19-3.24: stalls with rising pressure; |dP| A_p per swing = 105 N +-15%,
    error-time integral per F_c within 2x of 8.4e-2 mm s."""
    _, m = _run(bbh1, bbh1_path, kind)
    assert m.stall_count >= 3
    assert m.median_coulomb_friction_estimate_n == pytest.approx(THESIS_COULOMB_FRICTION_N,
                                                                 rel=0.15)
    ratio = m.median_coulomb_error_time_integral_m_s / THESIS_ERROR_TIME_INTEGRAL_THEORY_M_S
    assert 0.5 <= ratio <= 2.0


def test_without_viscous_damping_the_stalls_end_before_the_friction_swing(bbh1, bbh1_path):
    """With b = 0 (eq 3-4 alone) the load rebounds: the pressure swing at a reversal falls
    short of 2 F_c and the loop hunts wider, which is why b is in config (README)."""
    act = dataclasses.replace(bbh1.actuators[0], viscous_damping_n_s_per_m=0.0)
    undamped = dataclasses.replace(bbh1, actuators=(act,))
    trace_b0, m_b0 = _run(undamped, bbh1_path)
    trace, m = _run(bbh1, bbh1_path)
    assert m_b0.median_coulomb_friction_estimate_n < 0.85 * THESIS_COULOMB_FRICTION_N
    err_b0 = np.sqrt(np.mean((trace_b0.demand_m - trace_b0.piston_position_m)[1000:] ** 2))
    err = np.sqrt(np.mean((trace.demand_m - trace.piston_position_m)[1000:] ** 2))
    assert err_b0 > 1.3 * err
