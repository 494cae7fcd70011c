"""BBH2 controllers (modal §4.3.1, sine_excitation §4.3.2, self_excited §5.2) without ROS.

Inputs are built with a local stand-in for ``bbh_core.control.base.ControlInput``
(types.SimpleNamespace with the documented attribute names), and the robot
with a stand-in carrying the two RobotParams attributes the controllers use.
"""
from __future__ import annotations

import math
import pathlib
from types import SimpleNamespace as NS

import numpy as np
import pytest
import yaml
from scipy.linalg import expm

from bbh_core.analysis import describing_function as dfa
from bbh_core.control.filters import CommandFilter
from bbh_core.control.modal import ModalController
from bbh_core.control.self_excited import SelfExcitedController
from bbh_core.control.sine_excitation import SineExcitationController
from bbh_core.params import ParamsError, validate

DT = 1e-3
ROBOT = NS(actuator_names=('left_leg', 'right_leg', 'hip'), control_period_s=DT)
FRAGMENT = pathlib.Path(__file__).resolve().parents[3] / 'config' / 'controllers_bbh2.yaml'
G = dfa.TABLE_5_2.velocity_gain_m_per_s       # piston speed per unit drive [m/s]


def config_values(**overrides):
    """Flat controller-node values of config/controllers_bbh2.yaml plus a demand section."""
    doc = yaml.safe_load(FRAGMENT.read_text())['bbh_controller']['ros__parameters']
    flat = {}

    def walk(prefix, tree):
        for k, v in tree.items():
            key = f'{prefix}.{k}' if prefix else k
            walk(key, v) if isinstance(v, dict) else flat.__setitem__(key, v)
    walk('', doc)
    flat.update({'demand.kind': 'constant', 'demand.offset_m': 0.0})
    flat.update(overrides)
    return flat


def state(pos, force=(0.0, 0.0, 0.0), vel=(0.0, 0.0, 0.0)):
    pos = np.asarray(pos, dtype=float)
    return NS(piston_position_m=pos, piston_velocity_m_s=np.asarray(vel, dtype=float),
              piston_pressure_pa=np.zeros(3), actuator_force_n=np.asarray(force, dtype=float),
              hopper=None)


def integrator_plant(ctrl, y0, duration_s, demand_hook=None):
    """Each actuator an ideal flow integrator ẏ = g u (eq 5-25), exact for the held drive."""
    y = np.array(y0, dtype=float)
    n = int(round(duration_s / DT))
    ys, us = np.zeros((n, 3)), np.zeros((n, 3))
    for k in range(n):
        u = ctrl.update(state(y), k * DT)
        ys[k], us[k] = y, u
        y = y + G * u * DT
    return ys, us


# --------------------------------------------------------------------------- filters

def test_command_filter_step_response_is_the_analytic_one():
    w = 1.885
    f = CommandFilter(w, DT)
    k = np.arange(2000)
    xd, uv = np.zeros(len(k)), np.zeros(len(k))
    for i in k:
        xd[i], uv[i] = f.step(1.0)
    np.testing.assert_allclose(uv, np.exp(-w * k * DT), rtol=1e-12)           # s/(s+w)
    np.testing.assert_allclose(xd, (1.0 - np.exp(-w * k * DT)) / w, atol=1e-14)  # 1/(s+w)


def test_command_filter_sine_matches_continuous_filter():
    # sampled a held for 1 ms: the steady response equals the continuous filter's response
    # to the staircase; compare with the continuous response to the smooth sine within
    # the half-sample delay of the hold
    w, om = 1.885, 2.0 * math.pi * 2.0
    f = CommandFilter(w, DT)
    t = np.arange(20000) * DT
    uv = np.array([f.step(math.sin(om * ti))[1] for ti in t])
    h = 1j * om / (1j * om + w)
    expect = np.abs(h) * np.sin(om * (t - 0.5 * DT) + np.angle(h))
    assert np.max(np.abs(uv[-2000:] - expect[-2000:])) < om * DT


# --------------------------------------------------------------------------- modal

def test_modal_spec_fragment_is_complete_and_sourced():
    ctrl = ModalController.from_values(config_values(), ROBOT)
    assert ctrl.loop.legs == (0, 1) and ctrl.loop.hip == 2
    for line in FRAGMENT.read_text().splitlines():
        if ':' in line and not line.strip().startswith('#') and \
                line.split(':', 1)[1].split('#')[0].strip():
            assert '#' in line, f'value without a source: {line}'


def test_modal_roll_and_average_are_decoupled():
    ctrl = ModalController.from_values(config_values(**{'modal.dither_amplitude': 0.0}), ROBOT)
    # legs at +1 mm / -1 mm: average 0 (on demand), roll 2 mm -> drives only the roll mode
    u = ctrl.update(state([1e-3, -1e-3, 0.0]), 0.0)
    kp = 320.0
    np.testing.assert_allclose(u, [-0.5 * kp * 2e-3, 0.5 * kp * 2e-3, 0.0], atol=1e-12)
    # both legs 1 mm high: roll 0, average error -1 mm -> equal drives
    ctrl.reset()
    u = ctrl.update(state([1e-3, 1e-3, 0.0]), 0.0)
    np.testing.assert_allclose(u, [-kp * 1e-3, -kp * 1e-3, 0.0], atol=1e-12)


def test_modal_closed_loop_synchronises_legs_and_tracks_average_step():
    v = config_values(**{'modal.dither_amplitude': 0.0, 'demand.offset_m': 5e-3})
    ctrl = ModalController.from_values(v, ROBOT)
    ys, _ = integrator_plant(ctrl, [2e-3, -1e-3, 1e-3], 4.0)
    ya, yr = ys[:, :2].mean(axis=1), ys[:, 0] - ys[:, 1]
    assert ya[-1] == pytest.approx(5e-3, abs=1e-6)
    assert abs(yr[-1]) < 1e-3 * abs(yr[0]) and abs(ys[-1, 2]) < 1e-3 * abs(ys[0, 2])
    # average mode: closed loop s^2 + g K_p s + g K_i; its slow pole sets the settling
    poles = np.roots([1.0, G * 320.0, G * 120.0])
    slow = max(poles.real)
    k = int(1.0 / DT)
    # error at 1 s is dominated by the slow pole; compare the decay over [1 s, 2 s]
    e = 5e-3 - ya
    assert e[2 * k] / e[k] == pytest.approx(math.exp(slow * 1.0), rel=0.02)
    assert yr[2 * k] / yr[k] == pytest.approx(math.exp(slow * 1.0), rel=0.02)   # same poles


def test_modal_saturation_and_anti_windup():
    v = config_values(**{'modal.dither_amplitude': 0.0, 'modal.output_limit': 0.5})
    ctrl = ModalController.from_values(v, ROBOT)
    st = state([-0.02, -0.02, 0.0])       # 20 mm below demand: K_p e = 6.4 >> 0.5
    for k in range(100):
        u = ctrl.update(st, k * DT)
        assert np.all(np.abs(u) <= 0.5)
    assert u[0] == 0.5 and u[1] == 0.5
    # while saturated the average integral decays instead of growing
    assert ctrl.loop.integral_m_s[0] == 0.0
    # unsaturated: it integrates the error
    ctrl.reset()
    ctrl.update(state([-1e-4, -1e-4, 0.0]), 0.0)
    assert ctrl.loop.integral_m_s[0] == pytest.approx(1e-4 * DT)


def test_modal_dither_is_10_percent_at_120_hz():
    ctrl = ModalController.from_values(config_values(), ROBOT)
    t = np.arange(1000) * DT
    u = np.array([ctrl.update(state([0.0, 0.0, 0.0]), ti) for ti in t])
    # no error: only the dither on the legs (integrals stay 0), hip untouched
    np.testing.assert_allclose(u[:, 0], 0.1 * np.sin(2 * np.pi * 120.0 * t), atol=1e-12)
    np.testing.assert_allclose(u[:, 1], u[:, 0])
    np.testing.assert_allclose(u[:, 2], 0.0)


@pytest.mark.parametrize('cls', [ModalController, SineExcitationController,
                                 SelfExcitedController])
def test_bumpless_initialise_from(cls):
    ctrl = cls.from_values(config_values(), ROBOT)
    st = state([3e-3, -2e-3, 1e-3], force=(400.0, 380.0, 50.0))
    last = np.array([0.31, -0.12, 0.07])
    ctrl.reset()
    ctrl.initialise_from(last, st, 12.345)
    np.testing.assert_allclose(ctrl.update(st, 12.345), last, atol=1e-12)
    # a drive beyond the limit comes back clipped, not wound up
    ctrl.reset()
    ctrl.initialise_from(np.array([1.7, 0.0, 0.0]), st, 1.0)
    assert ctrl.update(st, 1.0)[0] == pytest.approx(1.0)


def test_bad_leg_names_name_the_key():
    with pytest.raises(ParamsError) as e:
        ModalController.from_values(config_values(**{'modal.leg_actuators': ['left_leg',
                                                                             'tail']}), ROBOT)
    assert e.value.key == 'modal.leg_actuators'
    with pytest.raises(ParamsError) as e:
        ModalController.from_values(config_values(**{'modal.hip_actuator': 'left_leg'}), ROBOT)
    assert e.value.key == 'modal.hip_actuator'
    with pytest.raises(ParamsError) as e:
        SelfExcitedController.from_values(
            config_values(**{'self_excited.saturation_limit': -0.1}), ROBOT)
    assert e.value.key == 'self_excited.saturation_limit'


def test_shared_modal_specs_are_declared_identically():
    specs = {}
    for cls in (ModalController, SineExcitationController, SelfExcitedController):
        for s in cls.specs(cls.name):
            assert specs.setdefault(s.name, s) == s
    # and the fragment validates against the union (no unknown keys)
    keys = {k for k in config_values() if k.split('.')[0] in
            ('modal', 'sine_excitation', 'self_excited', 'demand')}
    validate({k: config_values()[k] for k in keys}, list(specs.values()))


# --------------------------------------------------------------------------- sine excitation

@pytest.mark.parametrize('freq', [1.0, 2.0, 3.0])
def test_sine_excitation_tracks_2mm_with_the_pi_loop_response(freq):
    v = config_values(**{'modal.dither_amplitude': 0.0, 'sine_excitation.frequency_hz': freq})
    ctrl = SineExcitationController.from_values(v, ROBOT)
    ys, _ = integrator_plant(ctrl, [0.0, 0.0, 0.0], 6.0)
    t = np.arange(len(ys)) * DT
    assert ctrl.t0_s == 0.0
    sel = t >= 3.0
    om = 2 * np.pi * freq
    basis = np.column_stack([np.cos(om * t[sel]), np.sin(om * t[sel]), np.ones(sel.sum())])
    c, *_ = np.linalg.lstsq(basis, ys[sel, :2].mean(axis=1), rcond=None)
    s = 1j * om
    # y_a/y_d = g(K_p s + K_i)/(s^2 + g K_p s + g K_i), plus the ZOH/sample delay e^{-s dt}
    t_cl = G * (320 * s + 120) / (s * s + G * 320 * s + G * 120)
    assert math.hypot(c[0], c[1]) == pytest.approx(2e-3 * abs(t_cl), rel=0.01)
    assert np.max(np.abs(ys[sel, 0] - ys[sel, 1])) < 1e-9     # legs synchronised


# --------------------------------------------------------------------------- self-excited

def test_self_excited_saturation_and_command_filter():
    ctrl = SelfExcitedController.from_values(config_values(**{'modal.dither_amplitude': 0.0}),
                                             ROBOT)
    rest = state([0.0, 0.0, 0.0], force=(73.6, 73.6, 0.0))
    u = ctrl.update(rest, 0.0)                 # engages: bias = 147.2 N, nothing to do
    np.testing.assert_allclose(u, 0.0, atol=1e-15)
    assert ctrl.force_bias_n == pytest.approx(147.2)
    # a 1000 N force step (K_u F = 5 >> S = 0.02): the saturation output is S, the command
    # velocity S e^{-w t} and the demand S (1 - e^{-w t})/w, whatever the step size
    w, s_lim = 1.885, 0.02
    pushed = state([0.0, 0.0, 0.0], force=(573.6, 573.6, 0.0))
    for k in range(1, 500):
        ctrl.update(pushed, k * DT)
        assert ctrl.last_saturation_input == pytest.approx(5e-3 * 1000.0)
        assert ctrl.last_command_velocity == pytest.approx(s_lim * math.exp(-w * (k - 1) * DT))
        assert ctrl.last_demand_m == pytest.approx(s_lim * (1 - math.exp(-w * (k - 1) * DT)) / w)


def test_self_excited_small_force_is_linear_and_positive_feedback():
    ctrl = SelfExcitedController.from_values(config_values(**{'modal.dither_amplitude': 0.0}),
                                             ROBOT)
    ctrl.update(state([0.0, 0.0, 0.0], force=(70.0, 70.0, 0.0)), 0.0)
    u = ctrl.update(state([0.0, 0.0, 0.0], force=(70.5, 70.5, 0.0)), DT)
    a = 5e-3 * 1.0                               # 1 N more on the body, below S
    # u_c = u_p + u_v with u_p = 0 (x_d = 0 still, y = 0) and u_v = a: extend (positive)
    np.testing.assert_allclose(u[:2], [a, a], rtol=1e-12)
    assert u[2] == 0.0


def _fixed_foot_limit_cycle(s_lim, duration_s=40.0):
    """The discrete controller at 1 kHz on the simple fixed-foot model (eqs 5-24, 5-25).

    Both legs drive one body (x = mean of the two actuators); each leg carries half of
    the resultant force M ÿ + M g.  The controller engages at rest, then the body is kicked.  The plant is linear with the drive held over each
    period, so it is stepped exactly with the matrix exponential.
    """
    m = dfa.TABLE_5_2
    M, K, C, grav = m.mass_kg, m.spring_stiffness_n_per_m, m.damping_n_s_per_m, m.gravity_m_s2
    # state: x1, x2, y (from static equilibrium), v ; input u1, u2
    A = np.zeros((4, 4))
    B = np.zeros((4, 2))
    B[0, 0] = B[1, 1] = G
    A[2, 3] = 1.0
    A[3, :] = [K / (2 * M), K / (2 * M), -K / M, -C / M]
    B[3, :] = C * G / (2 * M)
    big = np.zeros((6, 6))
    big[:4, :4], big[:4, 4:] = A * DT, B * DT
    E = expm(big)
    phi, gam = E[:4, :4], E[:4, 4:]
    v = config_values(**{'modal.dither_amplitude': 0.0, 'self_excited.saturation_limit': s_lim})
    ctrl = SelfExcitedController.from_values(v, ROBOT)
    xs = np.zeros(4)                  # engage at rest (F_0 = M g), then kick the body
    n = int(round(duration_s / DT))
    y = np.zeros(n)
    a = np.zeros(n)
    u = np.zeros(2)
    for k in range(n):
        x_a = 0.5 * (xs[0] + xs[1])
        # resultant force on the body, M ÿ + M g, with ÿ from the held drive of last period
        f_total = -C * (xs[3] - G * 0.5 * (u[0] + u[1])) - K * (xs[2] - x_a) + M * grav
        drive = ctrl.update(state([xs[0], xs[1], 0.0], force=(0.5 * f_total, 0.5 * f_total,
                                                                0.0)), k * DT)
        u = drive[:2]
        a[k], y[k] = ctrl.last_saturation_input, xs[2]
        xs = phi @ xs + gam @ u
        if k == 0:
            xs[3] += 2.0 * s_lim
    return np.arange(n) * DT, y, a, ctrl


def test_self_excited_limit_cycle_matches_describing_function():
    """Closed loop of the real controller class: amplitude within 2 % of the DF prediction
    (measured: +0.1 %; the 1 kHz sampling adds a delay the continuous analysis lacks)."""
    amps = []
    for s_lim in (0.01, 0.02):
        t, y, a, ctrl = _fixed_foot_limit_cycle(s_lim)
        run = dfa.FixedFootRun(t, np.zeros_like(t), y - y[t > 20].mean(), a, np.clip(a, -s_lim,
                                                                                  s_lim))
        got = dfa.measure_cycle(run)
        pred = dfa.limit_cycle(dfa.TABLE_5_2, s_lim)
        assert got.frequency_rad_s == pytest.approx(pred.frequency_rad_s, rel=0.01)
        assert got.amplitude == pytest.approx(pred.amplitude, rel=0.02)
        assert got.body_amplitude_m == pytest.approx(pred.body_amplitude_m, rel=0.02)
        amps.append(got.body_amplitude_m)
    assert amps[1] / amps[0] == pytest.approx(2.0, rel=0.02)     # Y proportional to S


# --------------------------------------------------------------------------- demand (chirp check)

def test_chirp_demand_frequency_sweeps_linearly_then_holds():
    from bbh_core.control.demand import make_demand
    d = make_demand({'demand.kind': 'chirp', 'demand.amplitude_m': 1e-3,
                     'demand.frequency_hz': 1.0, 'demand.chirp_end_frequency_hz': 5.0,
                     'demand.chirp_duration_s': 8.0, 'demand.start_s': 1.0})
    t = np.arange(0.0, 12.0, 1e-4)
    y = np.array([d(ti) for ti in t])
    assert np.all(y[t < 1.0] == 0.0)
    up = np.nonzero((y[:-1] <= 0.0) & (y[1:] > 0.0))[0]
    tc = t[up]
    tc = tc[tc > 1.05]
    f_inst = 1.0 / np.diff(tc)
    mid = 0.5 * (tc[1:] + tc[:-1]) - 1.0          # time since the sweep started
    expect = np.where(mid < 8.0, 1.0 + 4.0 * mid / 8.0, 5.0)
    sel = np.abs(mid - 8.0) > 0.3                 # away from the knee at the sweep end
    np.testing.assert_allclose(f_inst[sel], expect[sel], rtol=0.01)


def _free_foot_max_extension(s_lim, duration_s=25.0, substeps=5):
    """Max of (y - x) - Δl over the last 5 s: > 0 means the foot left the ground (eq 5-35).

    Simple model of Fig 5.12 with the controller class at 1 kHz: the spring and damper act
    only while y - x <= Δl (stance, natural length at y - x = Δl with y, x from the
    static equilibrium); in flight the body falls freely.  RK4 substeps with the drive held.
    """
    m = dfa.TABLE_5_2
    M, K, C, grav = m.mass_kg, m.spring_stiffness_n_per_m, m.damping_n_s_per_m, m.gravity_m_s2
    dl = M * grav / K
    v = config_values(**{'modal.dither_amplitude': 0.0, 'self_excited.saturation_limit': s_lim})
    ctrl = SelfExcitedController.from_values(v, ROBOT)
    x1 = x2 = 0.0
    y, vy = 0.0, 0.0                          # engage at rest (F_0 = M g), kick after 1 ms
    h = DT / substeps
    u1 = u2 = 0.0
    worst = -np.inf
    n = int(round(duration_s / DT))

    def acc(y, vy, xa, xad):
        if y - xa <= dl:                                  # stance: spring + damper
            return (K * (xa - y) + C * (xad - vy)) / M
        return -grav                                      # flight

    for k in range(n):
        xa, xad = 0.5 * (x1 + x2), G * 0.5 * (u1 + u2)
        f_total = (M * grav + K * (xa - y) + C * (xad - vy)) if y - xa <= dl else 0.0
        drive = ctrl.update(state([x1, x2, 0.0], force=(0.5 * f_total, 0.5 * f_total, 0.0)),
                            k * DT)
        u1, u2 = drive[0], drive[1]
        xad = G * 0.5 * (u1 + u2)
        if k == 1:
            vy += 0.2
        for _ in range(substeps):
            xa0 = 0.5 * (x1 + x2)
            k1y, k1v = vy, acc(y, vy, xa0, xad)
            k2y, k2v = vy + 0.5 * h * k1v, acc(y + 0.5 * h * k1y, vy + 0.5 * h * k1v,
                                               xa0 + 0.5 * h * xad, xad)
            k3y, k3v = vy + 0.5 * h * k2v, acc(y + 0.5 * h * k2y, vy + 0.5 * h * k2v,
                                               xa0 + 0.5 * h * xad, xad)
            k4y, k4v = vy + h * k3v, acc(y + h * k3y, vy + h * k3v, xa0 + h * xad, xad)
            y += h / 6 * (k1y + 2 * k2y + 2 * k3y + k4y)
            vy += h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
            x1 += h * G * u1
            x2 += h * G * u2
            if k * DT > duration_s - 5.0:
                worst = max(worst, y - 0.5 * (x1 + x2) - dl)
    return worst


def test_self_excited_hops_only_above_the_lift_off_threshold():
    """Figs 5.14/5.15: S = 0.01 < S_t keeps the foot on the ground, S = 0.02 hops, and at
    S_t the foot only just leaves the ground (measured +0.4 mm)."""
    s_t = dfa.lift_off_threshold().saturation_threshold
    assert s_t == pytest.approx(0.0133, rel=0.01)
    assert abs(_free_foot_max_extension(s_t)) < 1e-3
    assert _free_foot_max_extension(0.01) < -2e-3       # spring stays compressed by > 2 mm
    assert _free_foot_max_extension(0.02) > 2e-3        # flight: body 2 mm above touch-down


def test_the_engaged_sine_excitation_is_a_sine_demand():
    """demand_parameters(), which HopperLoop's compiled batches evaluate
    (control.demand.demand_value), gives the controller's own demand bit for bit."""
    from bbh_core.control.demand import demand_value
    ctrl = SineExcitationController.from_values(config_values(**{
        'sine_excitation.frequency_hz': 2.0}), ROBOT)
    with pytest.raises(RuntimeError, match='not engaged'):
        ctrl.demand_parameters()
    ctrl.demand_m(2.0)                                         # engages: t_0 = 2 s
    prm = ctrl.demand_parameters()
    times = np.arange(2000, 9000) * DT
    assert all(demand_value(prm, t) == ctrl.demand_m(t) for t in times)
    assert max(abs(demand_value(prm, t)) for t in times) == pytest.approx(2e-3, rel=1e-6)
