"""Describing-function analysis of the self-excited hopping controller (§5.2.2, Paper 3 §14).

The simple model (Fig 5.7 / Fig 5.8): a body of mass M on a spring K with
damping C, driven at its lower end by a hydraulic actuator whose position x
is the integral of the valve flow (eq 5-25).  The resultant force F = M ÿ
(eq 5-26) is fed back positively through the gain K_u and the saturation S
(eq 5-32); the saturated signal a_s is the command velocity u_v = s/(s+ω_u) a_s
(eq 5-27) and, integrated, the position demand x_d = a_s/(s+ω_u) (eq 5-28) of
a PI position loop (eq 5-29).  The valve drive is u_c = u_p + u_v (eq 5-30).

Sign convention: with the saturation cut out, the linear part from a_s to
the saturation input a = K_u F is L(s).  The loop is closed positively,
a = L(s) sat(a), which is the standard negative-feedback loop of
python-control's describing-function tools with H(s) = -L(s).  H(s) is the
thesis's OLTF (eq 5-34, whose numerator is negative).  A limit cycle needs
H(jω) = -1/N(A) (Fig 5.9).

Two misprints in the thesis, and what is meant (both checked numerically by
``test_describing_function.py``):

* Table 5.2 gives the valve coefficient C_x = 3.56e-8 "L/min".  That is the
  orifice coefficient of Q = C_x X sqrt(ΔP) in m^3 s^-1 Pa^-1/2 (the same unit
  as K_v in Paper 3 Table 3).  The linear flow gain of eq 5-25 is its slope
  at the operating point, C_x sqrt(P_s - P_p0) (Paper 1 eq 12), where
  P_p0 = P_s A_a / A_p is the piston pressure that balances the annulus
  force of the regenerative circuit at zero external load (Paper 3 eq 17,
  A_a from Paper 3 Table 3).  That gives 9.47e-5 m^3/s per unit drive, i.e.
  C_x,lin/A_p = 0.838 m/s per unit drive, which is the only value that
  reproduces all coefficients of eq 5-34 (to 0.1-0.8 %).
* Eq 5-34's denominator is printed "15 s^6 + 4092 s^5 + (2.368 s^4 + 133.2 s^3
  + 531.9 s^2 + 633.7 s + 169.9) x 10^2"; the factor is 10^4, not 10^2 (with
  10^2 the low-frequency coefficients are 100x too small to contain K = 4750
  N/m and the polynomial has right-half-plane roots).  Eq 5-34 is also not in
  minimal form: numerator and denominator share the factor (s + ω_u), which
  comes from adding the x_d and u_v paths over their common denominator.
  :func:`open_loop_tf` returns the minimal 5th-order form;
  :func:`thesis_form_tf` the 6th-order form of eq 5-34.

Numbers (Table 5.2): the crossing of the negative real axis is at
ω_s = 17.829 rad/s (thesis 17.844; sqrt(K/M) = 17.795), N(A) = 0.02276 at H
(thesis 0.02282) and the lift-off threshold S_t = 0.01320 (thesis 0.0133, eqs
5-36 to 5-38).  The small differences come from the thesis's rounded
intermediate values; eq 5-34 as printed (rounded to four figures) gives
ω_s = 17.90 rad/s, so the thesis's figures were not taken from it either.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from typing import Sequence

import numpy as np
from scipy.optimize import brentq

from .._jit import njit


# --------------------------------------------------------------------------- model

@dataclass(frozen=True)
class SelfExcitedModel:
    """Parameters of the simple linear model of eqs 5-24 to 5-30 (SI units)."""

    mass_kg: float                          # M
    spring_stiffness_n_per_m: float         # K
    damping_n_s_per_m: float                # C
    piston_area_m2: float                   # A_p
    annulus_area_m2: float                  # A_a (only for the valve operating point)
    valve_coefficient_m3_per_s_sqrt_pa: float   # C_x of Q = C_x X sqrt(dP)
    supply_pressure_pa: float               # P_s
    return_pressure_pa: float               # P_r
    force_gain_m_per_n: float               # K_u
    high_pass_cutoff_rad_s: float           # ω_u
    kp_per_m: float                         # K_p
    ki_per_s_m: float                       # K_i
    gravity_m_s2: float                     # g

    def __post_init__(self):
        for name, value in asdict(self).items():
            if not math.isfinite(value):
                raise ValueError(f'{name} must be finite, got {value!r}')
            if name == 'return_pressure_pa':
                if value < 0.0:
                    raise ValueError(f'{name} must be >= 0, got {value!r}')
            elif value <= 0.0:
                raise ValueError(f'{name} must be > 0, got {value!r}')
        if self.annulus_area_m2 >= self.piston_area_m2:
            raise ValueError(f'annulus_area_m2 ({self.annulus_area_m2!r}) must be smaller than '
                             f'piston_area_m2 ({self.piston_area_m2!r})')
        if self.return_pressure_pa >= self.operating_pressure_pa:
            raise ValueError(f'return_pressure_pa ({self.return_pressure_pa!r}) must be below the '
                             f'operating piston pressure ({self.operating_pressure_pa!r})')

    @property
    def operating_pressure_pa(self) -> float:
        """Piston pressure P_p0 = P_s A_a / A_p balancing the annulus force (Paper 3 eq 17) [Pa]."""
        return self.supply_pressure_pa * self.annulus_area_m2 / self.piston_area_m2

    @property
    def valve_flow_gain_m3_per_s(self) -> float:
        """Linear valve gain C_x,lin = C_x sqrt(P_s - P_p0) [m^3/s per unit drive] (eq 5-25).

        Meter-in and meter-out slopes are equal when P_s - P_p0 = P_p0 - P_r;
        for the extending (meter-in) land, which eq 5-34 matches, it is
        P_s - P_p0.
        """
        return self.valve_coefficient_m3_per_s_sqrt_pa * math.sqrt(
            self.supply_pressure_pa - self.operating_pressure_pa)

    @property
    def velocity_gain_m_per_s(self) -> float:
        """Piston speed per unit drive C_x,lin / A_p [m/s] (eq 5-25)."""
        return self.valve_flow_gain_m3_per_s / self.piston_area_m2

    @property
    def natural_frequency_rad_s(self) -> float:
        """sqrt(K/M) [rad/s]."""
        return math.sqrt(self.spring_stiffness_n_per_m / self.mass_kg)

    @property
    def static_spring_deflection_m(self) -> float:
        """Δl = M g / K [m] (eq 5-36)."""
        return self.mass_kg * self.gravity_m_s2 / self.spring_stiffness_n_per_m


TABLE_5_2 = SelfExcitedModel(
    mass_kg=15.0,                               # Table 5.2
    spring_stiffness_n_per_m=4750.0,            # Table 5.2
    damping_n_s_per_m=8.0,                      # Table 5.2
    piston_area_m2=1.13e-4,                     # Table 5.2
    annulus_area_m2=0.63e-4,                    # Paper 3 Table 3
    valve_coefficient_m3_per_s_sqrt_pa=3.56e-8,  # Table 5.2 (printed "L/min"; see module doc)
    supply_pressure_pa=160e5,                   # Table 5.2
    return_pressure_pa=0.0,                     # Table 5.2
    force_gain_m_per_n=5e-3,                    # Table 5.2
    high_pass_cutoff_rad_s=1.885,               # Table 5.2
    kp_per_m=320.0,                             # Table 5.2
    ki_per_s_m=120.0,                           # Table 5.2
    gravity_m_s2=9.81,                          # eq 5-36 (0.031 m with 9.81)
)
"""The parameter set of Table 5.2 (plus A_a and g, cited inline)."""

#: Eq 5-34 as printed, with the denominator factor corrected from 10^2 to 10^4.
EQ_5_34_NUMERATOR = (-0.503, -461.0, -9.658e4, -2.163e5, -6.761e4, 0.0, 0.0)
EQ_5_34_DENOMINATOR = (15.0, 4092.0, 2.368e4, 133.2e4, 531.9e4, 633.7e4, 169.9e4)


# --------------------------------------------------------------------------- linear part

def _polynomials(m: SelfExcitedModel, thesis_form: bool) -> tuple[np.ndarray, np.ndarray]:
    """Numerator and denominator (descending powers of s) of H(s) = -L(s)."""
    mass, k, c = m.mass_kg, m.spring_stiffness_n_per_m, m.damping_n_s_per_m
    g, w = m.velocity_gain_m_per_s, m.high_pass_cutoff_rad_s
    kp, ki, ku = m.kp_per_m, m.ki_per_s_m, m.force_gain_m_per_n
    # x / a_s = g (s^2 + K_p s + K_i) / ((s + ω_u)(s^2 + g K_p s + g K_i))  (eqs 5-25, 5-27..5-30)
    # F / x = M s^2 (C s + K) / (M s^2 + C s + K)                              (eqs 5-24, 5-26)
    num = -ku * mass * g * np.polymul(np.polymul([1.0, 0.0, 0.0], [c, k]), [1.0, kp, ki])
    den = np.polymul(np.polymul([mass, c, k], [1.0, w]), [1.0, g * kp, g * ki])
    if thesis_form:
        num = np.polymul(num, [1.0, w])
        den = np.polymul(den, [1.0, w])
    return num, den


def open_loop_tf(m: SelfExcitedModel = TABLE_5_2):
    """H(s) = -K_u F(s)/a_s(s), minimal 5th-order form, as a ``control.TransferFunction``."""
    import control
    return control.tf(*_polynomials(m, thesis_form=False))


def thesis_form_tf(m: SelfExcitedModel = TABLE_5_2):
    """H(s) in the 6th-order, non-minimal form of eq 5-34 (extra common factor s + ω_u)."""
    import control
    return control.tf(*_polynomials(m, thesis_form=True))


def frequency_response(m: SelfExcitedModel, omega_rad_s) -> np.ndarray:
    """H(jω) for an array of ω [rad/s]; complex, same shape as ``omega_rad_s``."""
    num, den = _polynomials(m, thesis_form=False)
    s = 1j * np.asarray(omega_rad_s, dtype=float)
    return np.polyval(num, s) / np.polyval(den, s)


# --------------------------------------------------------------------------- describing function

def saturation_df(amplitude, saturation: float):
    """N(A) of a unit-slope saturation at ±S (eq 5-33), via python-control.

    ``amplitude`` may be a scalar or an array; returns real values of the same shape.
    """
    import control
    _check_saturation(saturation)
    nl = control.saturation_nonlinearity(saturation)
    a = np.asarray(amplitude, dtype=float)
    out = np.array([np.real(nl.describing_function(float(x))) for x in a.ravel()])
    return out.reshape(a.shape) if a.shape else float(out[0])


def _df_ratio(r: float) -> float:
    """N as a function of r = S/A <= 1 (eq 5-33)."""
    return 2.0 / math.pi * (math.asin(r) + r * math.sqrt(1.0 - r * r))


def amplitude_ratio_for_gain(df_gain: float) -> float:
    """r = S/A at which the saturation's describing function equals ``df_gain`` (0 < N < 1)."""
    if not 0.0 < df_gain < 1.0:
        raise ValueError(f'df_gain must lie in (0, 1) for a saturation, got {df_gain!r}')
    return brentq(lambda r: _df_ratio(r) - df_gain, 0.0, 1.0, xtol=1e-15, rtol=1e-14)


def _check_saturation(saturation: float) -> float:
    s = float(saturation)
    if not math.isfinite(s) or s <= 0.0:
        raise ValueError(f'saturation limit S must be finite and > 0, got {saturation!r}')
    return s


@dataclass(frozen=True)
class LimitCycle:
    """The intersection H of the Nyquist plot with -1/N(A) (Fig 5.9) for one S."""

    saturation: float               # S, in units of a (K_u F)
    frequency_rad_s: float          # ω_s
    df_gain: float                  # N(A) at H = -1/H(jω_s)
    nyquist_real: float             # H(jω_s) (real, negative)
    amplitude: float                # A, first-harmonic amplitude of the saturation input a
    body_amplitude_m: float         # Y = A / (M K_u ω_s^2) (eq 5-37)
    python_control_amplitude: float      # A from control.describing_function_response
    python_control_frequency_rad_s: float


def limit_cycle(m: SelfExcitedModel = TABLE_5_2, saturation: float = 0.01) -> LimitCycle:
    """Predict the limit cycle for saturation limit S.

    python-control's :func:`control.describing_function_response` locates the
    intersection; it is then refined to machine precision by solving
    Im H(jω) = 0 near the resonance and N(A) = -1/H(jω_s) for A.

    :raises ValueError: if S is not positive or there is no intersection.
    """
    import control
    s_lim = _check_saturation(saturation)
    h = open_loop_tf(m)
    wn = m.natural_frequency_rad_s
    # python-control tests every Nyquist segment against every -1/N(A) segment: keep both
    # grids small (the crossing is refined afterwards); the resonance is narrow (ζ = 0.015)
    omega = np.linspace(0.9 * wn, 1.1 * wn, 801)
    amps = s_lim * np.geomspace(1.0 + 1e-9, 1e4, 121)
    resp = control.describing_function_response(h, control.saturation_nonlinearity(s_lim),
                                                amps, omega=omega, refine=True,
                                                warn_nyquist=False)
    if not resp.intersections:
        raise ValueError('the Nyquist plot does not meet -1/N(A): no limit cycle predicted')
    a_pc, w_pc = min(resp.intersections, key=lambda p: abs(p[1] - wn))
    # refine: the crossing of the negative real axis closest to python-control's frequency
    f = lambda w: float(np.imag(frequency_response(m, w)))  # noqa: E731
    lo, hi = 0.97 * w_pc, 1.03 * w_pc
    if f(lo) * f(hi) > 0.0:
        raise ValueError(f'no sign change of Im H(jw) around {w_pc:.4f} rad/s')
    w_s = brentq(f, lo, hi, xtol=1e-13, rtol=1e-14)
    h_re = float(np.real(frequency_response(m, w_s)))
    if h_re >= 0.0:
        raise ValueError(f'H(jw) crosses the positive real axis at {w_s} rad/s: no limit cycle')
    n_h = -1.0 / h_re
    amp = s_lim / amplitude_ratio_for_gain(n_h)
    y_amp = amp / (m.mass_kg * m.force_gain_m_per_n * w_s ** 2)  # eq 5-37
    return LimitCycle(s_lim, w_s, n_h, h_re, amp, y_amp, float(a_pc), float(w_pc))


@dataclass(frozen=True)
class LiftOff:
    """Lift-off threshold of eqs 5-36 to 5-38."""

    static_deflection_m: float      # Δl = M g / K (eq 5-36)
    amplitude_threshold: float      # A_t = M K_u ω_s^2 Δl (eq 5-37)
    saturation_threshold: float     # S_t: N(A_t) = N_H (eqs 5-33, 5-38)


def lift_off_threshold(m: SelfExcitedModel = TABLE_5_2,
                       cycle: LimitCycle | None = None) -> LiftOff:
    """S_t above which the foot leaves the ground (eqs 5-36 to 5-38).

    The foot lifts off when the body amplitude Y reaches the static spring
    deflection Δl (damping neglected, Fig 5.13); A_t follows from eq 5-37 and
    S_t from N(A_t) = N_H, since N depends on S/A only.
    """
    cycle = cycle or limit_cycle(m)
    dl = m.static_spring_deflection_m
    a_t = m.mass_kg * m.force_gain_m_per_n * cycle.frequency_rad_s ** 2 * dl
    return LiftOff(dl, a_t, a_t * cycle.saturation / cycle.amplitude)


# --------------------------------------------------------------------------- time domain

@njit
def _simulate_kernel(mass, k, c, g, w, kp, ki, ku, sat, y0, dt, n, out):
    """RK4 of the fixed-foot nonlinear model; out[i] = (t, x, y, a, a_s, x_d)."""
    d = ku * c * g  # feed-through of a_s into a = K_u F (eq 5-26 with eq 5-30)
    st = np.zeros(5)   # x, y, v, integral of e, z (x_d = z)
    st[1] = y0
    k1 = np.zeros(5)
    k2 = np.zeros(5)
    k3 = np.zeros(5)
    k4 = np.zeros(5)
    tmp = np.zeros(5)
    aux = np.zeros(2)
    for i in range(n):
        for stage in range(4):
            if stage == 0:
                for j in range(5):
                    tmp[j] = st[j]
                kk = k1
            elif stage == 1:
                for j in range(5):
                    tmp[j] = st[j] + 0.5 * dt * k1[j]
                kk = k2
            elif stage == 2:
                for j in range(5):
                    tmp[j] = st[j] + 0.5 * dt * k2[j]
                kk = k3
            else:
                for j in range(5):
                    tmp[j] = st[j] + dt * k3[j]
                kk = k4
            x, y, v, integ, z = tmp[0], tmp[1], tmp[2], tmp[3], tmp[4]
            e = z - x
            # a = b + d sat(a); unique because 0 <= d < 1
            b = ku * (-c * v - k * (y - x) + c * g * (kp * e + ki * integ - w * z))
            if abs(b) <= sat * (1.0 - d):
                a = b / (1.0 - d)
                a_s = a
            else:
                a_s = sat if b > 0.0 else -sat
                a = b + d * a_s
            u_c = kp * e + ki * integ + (a_s - w * z)   # eqs 5-27, 5-29, 5-30
            xdot = g * u_c                              # eq 5-25
            kk[0] = xdot
            kk[1] = v
            kk[2] = (-c * (v - xdot) - k * (y - x)) / mass   # eq 5-24
            kk[3] = e
            kk[4] = -w * z + a_s                        # eq 5-28
            if stage == 0:
                aux[0] = a
                aux[1] = a_s
        out[i, 0] = i * dt
        out[i, 1] = st[0]
        out[i, 2] = st[1]
        out[i, 3] = aux[0]
        out[i, 4] = aux[1]
        out[i, 5] = st[4]
        for j in range(5):
            st[j] += dt / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])


@dataclass(frozen=True)
class FixedFootRun:
    """Time history of the fixed-foot simulation; arrays of shape (n,)."""

    time_s: np.ndarray
    actuator_position_m: np.ndarray     # x
    body_position_m: np.ndarray         # y
    saturation_input: np.ndarray        # a = K_u F
    saturation_output: np.ndarray       # a_s


def simulate_fixed_foot(m: SelfExcitedModel, saturation: float, duration_s: float = 40.0,
                        dt_s: float = 2e-4, initial_body_position_m: float = 1e-3
                        ) -> FixedFootRun:
    """Nonlinear time-domain simulation of the simple model with the foot fixed.

    The states are the physical ones of eqs 5-24 to 5-30 (x, y, ẏ, ∫e, x_d),
    not a realisation of H(s), so this also checks the algebra of
    :func:`open_loop_tf`.  The saturation is exact (the algebraic loop
    through the damper is solved in closed form), integration is fixed-step
    RK4.  Starts from rest with the body displaced by
    ``initial_body_position_m``.
    """
    s_lim = _check_saturation(saturation)
    if not (math.isfinite(duration_s) and duration_s > 0.0):
        raise ValueError(f'duration_s must be > 0, got {duration_s!r}')
    if not (math.isfinite(dt_s) and 0.0 < dt_s <= 1e-3):
        raise ValueError(f'dt_s must be in (0, 1e-3] s, got {dt_s!r}')
    n = int(round(duration_s / dt_s))
    out = np.zeros((n, 6))
    _simulate_kernel(m.mass_kg, m.spring_stiffness_n_per_m, m.damping_n_s_per_m,
                     m.velocity_gain_m_per_s, m.high_pass_cutoff_rad_s, m.kp_per_m,
                     m.ki_per_s_m, m.force_gain_m_per_n, s_lim, float(initial_body_position_m),
                     float(dt_s), n, out)
    return FixedFootRun(out[:, 0], out[:, 1], out[:, 2], out[:, 3], out[:, 4])


@dataclass(frozen=True)
class MeasuredCycle:
    frequency_rad_s: float
    amplitude: float            # first harmonic of a
    body_amplitude_m: float     # first harmonic of y


def measure_cycle(run: FixedFootRun, last_s: float = 10.0) -> MeasuredCycle:
    """Frequency (from upward zero crossings of a) and first-harmonic amplitudes over the
    last ``last_s`` seconds of ``run``."""
    sel = run.time_s >= run.time_s[-1] - last_s
    t, a, y = run.time_s[sel], run.saturation_input[sel], run.body_position_m[sel]
    a0 = a - a.mean()
    idx = np.nonzero((a0[:-1] < 0.0) & (a0[1:] >= 0.0))[0]
    if len(idx) < 3:
        raise ValueError('fewer than three oscillation cycles in the analysed window')
    tc = t[idx] - a0[idx] * (t[idx + 1] - t[idx]) / (a0[idx + 1] - a0[idx])
    w = 2.0 * math.pi * (len(tc) - 1) / (tc[-1] - tc[0])
    t, a, y = t[idx[0]:idx[-1]], a[idx[0]:idx[-1]], y[idx[0]:idx[-1]]   # whole cycles
    basis = np.column_stack([np.ones_like(t), np.cos(w * t), np.sin(w * t)])
    amp = []
    for sig in (a, y):
        coef, *_ = np.linalg.lstsq(basis, sig, rcond=None)
        amp.append(math.hypot(coef[1], coef[2]))
    return MeasuredCycle(w, amp[0], amp[1])


@dataclass(frozen=True)
class SelfCheckRow:
    saturation: float
    predicted: LimitCycle
    measured: MeasuredCycle

    @property
    def amplitude_error(self) -> float:
        """Relative error of the simulated A against the DF prediction."""
        return self.measured.amplitude / self.predicted.amplitude - 1.0

    @property
    def body_amplitude_error(self) -> float:
        return self.measured.body_amplitude_m / self.predicted.body_amplitude_m - 1.0

    @property
    def frequency_error(self) -> float:
        return self.measured.frequency_rad_s / self.predicted.frequency_rad_s - 1.0


def self_check(m: SelfExcitedModel = TABLE_5_2,
               saturations: Sequence[float] = (0.005, 0.01, 0.02),
               duration_s: float = 40.0, dt_s: float = 2e-4) -> list[SelfCheckRow]:
    """DF prediction against the fixed-foot nonlinear simulation for each S."""
    rows = []
    for s_lim in saturations:
        run = simulate_fixed_foot(m, s_lim, duration_s, dt_s,
                                  initial_body_position_m=0.1 * s_lim)
        rows.append(SelfCheckRow(float(s_lim), limit_cycle(m, s_lim), measure_cycle(run)))
    return rows


def with_overrides(m: SelfExcitedModel, **overrides) -> SelfExcitedModel:
    """A copy of ``m`` with some fields replaced (validated)."""
    return replace(m, **overrides)
