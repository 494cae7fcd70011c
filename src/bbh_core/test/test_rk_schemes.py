"""The plant's Runge-Kutta schemes (bbh_core.rk_schemes): order, stability, dissipation."""
import math

import numpy as np
import pytest

from bbh_core import rk_schemes as rks


@pytest.mark.parametrize('name', sorted(rks.SCHEMES))
def test_every_scheme_meets_the_eight_conditions_of_order_4(name):
    packed = rks.tableau(name)
    np.testing.assert_allclose(rks.order_conditions(packed), 0.0, atol=1e-15)
    a, b, c = rks.butcher(packed)
    assert np.all(np.triu(a) == 0.0)                       # explicit
    assert b.size <= rks.MAX_STAGES and np.all((c >= 0.0) & (c <= 1.0))


def test_classical_rk4_is_the_textbook_tableau():
    a, b, c = rks.butcher(rks.tableau('rk4'))
    np.testing.assert_array_equal(b * 6.0, [1.0, 2.0, 2.0, 1.0])
    np.testing.assert_array_equal(c, [0.0, 0.5, 0.5, 1.0])


def test_low_dissipation_scheme_trades_the_fifth_order_for_the_oscillation_energy():
    """|R(iy)|^2 - 1: -y^6/72 for RK4, -y^8/1728 for the 5-stage scheme (z^5 coefficient 1/144)."""
    rk4, ld = rks.tableau('rk4'), rks.tableau('low_dissipation_rk4')
    a, b, c = rks.butcher(ld)
    assert b @ a @ a @ a @ c == pytest.approx(1 / 144, abs=1e-15)
    for y in (0.1, 0.3, 0.6):
        loss4 = 1.0 - abs(rks.stability_function(rk4, 1j * y)) ** 2
        loss_ld = 1.0 - abs(rks.stability_function(ld, 1j * y)) ** 2
        assert loss4 == pytest.approx(y ** 6 / 72, rel=0.05)
        assert loss_ld == pytest.approx(y ** 8 / 1728, rel=0.05)
    # BBH2's toe chatter, 1800 rad/s: energy lost per second of undamped oscillation
    w = 1800.0
    per_s_rk4 = 4000 * (1.0 - abs(rks.stability_function(rk4, 1j * w * 250e-6)) ** 2)
    per_s_ld = 3000 * (1.0 - abs(rks.stability_function(ld, 1j * w * 1e-3 / 3)) ** 2)
    assert per_s_ld < per_s_rk4 / 10


def test_low_dissipation_scheme_is_stable_where_rk4_is():
    ld = rks.tableau('low_dissipation_rk4')
    for y in np.linspace(0.0, 2.8, 57):                    # RK4's imaginary-axis limit is 2.83
        assert abs(rks.stability_function(ld, 1j * y)) <= 1.0 + 1e-12
    for x in np.linspace(-3.5, 0.0, 71):                   # RK4's real-axis limit is -2.79
        assert abs(rks.stability_function(ld, x)) <= 1.0 + 1e-12
    assert abs(rks.stability_function(ld, -3.6)) > 1.0


@pytest.mark.parametrize('name', sorted(rks.SCHEMES))
def test_global_error_is_of_order_4_on_a_nonlinear_pendulum(name):
    """theta'' = -sin(theta) from 2.5 rad for 5 s: the error falls 2^4 per halving of h
    (measured over three halvings, 100 to 800 steps, against 20000 steps)."""
    a, b, _ = rks.butcher(rks.tableau(name))

    def f(y):
        return np.array([y[1], -math.sin(y[0])])

    def run(n_steps):
        y, h = np.array([2.5, 0.0]), 5.0 / n_steps
        for _ in range(n_steps):
            k = np.zeros((b.size, 2))
            for i in range(b.size):
                k[i] = f(y + h * (a[i, :i] @ k[:i]))
            y = y + h * (b @ k)
        return y
    reference = run(20000)
    errors = [np.abs(run(n) - reference).max() for n in (100, 800)]
    order = math.log2(errors[0] / errors[1]) / 3.0
    assert 3.7 < order < 4.3, (errors, order)


def test_unknown_scheme_is_refused_by_name():
    with pytest.raises(ValueError, match="'rk5'.*known: rk4, low_dissipation_rk4"):
        rks.tableau('rk5')
