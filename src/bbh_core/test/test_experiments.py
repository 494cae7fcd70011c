"""Scenario support in the core: switch schedules, lift-off threshold, self_excited engagement."""
from __future__ import annotations

import math

import numpy as np
import pytest

from bbh_core.control.self_excited import SelfExcitedController
from bbh_core.experiments import lift_off_threshold, parse_schedule

from test_controllers_bbh2 import ROBOT, config_values, state


def test_schedule_is_sorted_and_bad_entries_are_named():
    assert parse_schedule(['3.5=modal', '2=self_excited']) == [(2.0, 'self_excited'),
                                                              (3.5, 'modal')]
    for bad in ('self_excited', '=modal', 'x=modal', '-1=modal', '2.0='):
        with pytest.raises(ValueError, match=repr(bad).replace('.', r'\.')):
            parse_schedule([bad])


def test_lift_off_threshold_interpolates_the_last_crossing():
    s = [0.01, 0.012, 0.014, 0.016, 0.018]
    # a non-monotonic start (0.012 lifts off once, 0.014 does not) is skipped:
    # the threshold is where lift-off holds from then on
    frac = [0.0, 0.6, 0.2, 0.8, 1.0]
    assert lift_off_threshold(s, frac) == pytest.approx(0.014 + 0.3 / 0.6 * 0.002)
    assert lift_off_threshold(s[::-1], frac[::-1]) == pytest.approx(0.015)
    assert math.isnan(lift_off_threshold(s, [0.0, 0.0, 0.0, 0.0, 0.2]))
    assert lift_off_threshold(s, [float('nan'), 1.0, 1.0, 1.0, 1.0]) == pytest.approx(0.011)
    assert lift_off_threshold(s, [1.0] * 5) == 0.01


def test_self_excited_holds_until_engage_then_biases_on_the_window_mean():
    """Before engage_s: the modal hold at the offset (x_d = 0, u_v = 0).  At engage_s the
    bias is the mean leg force of the last bias_window_s, not the force of that period."""
    v = config_values(**{'modal.dither_amplitude': 0.0, 'self_excited.engage_s': 0.1,
                         'self_excited.bias_window_s': 0.02,
                         'self_excited.saturation_limit': 10.0})
    ctrl = SelfExcitedController.from_values(v, ROBOT)
    ref = SelfExcitedController.from_values(v, ROBOT)
    pos = (0.001, 0.001, 0.0)
    forces = []
    for k in range(100):                       # 0 .. 99 ms: holding
        f = 150.0 + 400.0 * (-1) ** k           # a standing force swinging by +-400 N
        forces.append(f)
        u = ctrl.update(state(pos, force=(f / 2, f / 2, 0.0)), k * 1e-3)
        assert ctrl.force_bias_n is None and ctrl.last_demand_m == 0.0
        assert ctrl.last_command_velocity == 0.0
        np.testing.assert_allclose(u, ref.loop.update(0.0, 0.0, np.array(pos), k * 1e-3))
    f_now = 900.0
    ctrl.update(state(pos, force=(f_now / 2, f_now / 2, 0.0)), 0.1)
    assert ctrl.force_bias_n == pytest.approx(np.mean(forces[-20:]))
    assert ctrl.last_saturation_input == pytest.approx(5e-3 * (f_now - 150.0))


def test_self_excited_default_engages_at_once_on_the_present_force():
    v = config_values(**{'modal.dither_amplitude': 0.0})
    ctrl = SelfExcitedController.from_values(v, ROBOT)
    ctrl.update(state((0.0, 0.0, 0.0), force=(60.0, 90.0, 0.0)), 0.0)
    assert ctrl.force_bias_n == 150.0
    assert ctrl.last_saturation_input == 0.0
