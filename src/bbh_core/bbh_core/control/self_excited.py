"""Self-excited hopping controller (thesis §5.2.2, Fig 5.8; Paper 3 §14 and Fig 18).

Per control period k (period dt):

1. resultant force F = sum of the two leg actuator forces P_p A_p - P_s A_a
   (Paper 3 eq 17, ``state.actuator_force_n``), the force the legs exert on
   the body as in the simple model (eq 5-26), so Table 5.2's K_u applies
   (lever ratios of the articulated leg are not included);
2. positive force feedback a = K_u (F - F_0) and saturation a_s = sat_S(a)
   (eq 5-32); S dictates the hopping height;
3. command filter (eqs 5-27, 5-28): u_v = s/(s+ω_u) a_s is the command velocity
   feed-forward, x_d = a_s/(s+ω_u) the position demand; discretised exactly for
   the held a_s (:class:`~bbh_core.control.filters.CommandFilter`);
4. PI position loop on the average leg position u_p = K_p e + K_i ∫e dt,
   e = x_d - y_a (eq 5-29), inside the modal loop that also holds the roll
   position and the hip (Paper 3 §15: legs synchronised by the modal
   controller, hip held at 45°);
5. valve drive of the average mode u_c = u_p + u_v (eq 5-30).

F_0, the static (weight) part of the force, is the force measured when the
controller engages (first update after :meth:`reset`, or
:meth:`initialise_from`).  With ``engage_s`` > 0 the controller first holds
the legs at ``offset_m`` on the same modal loop (x_d = offset, u_v = 0) and
engages at the first period with t >= ``engage_s``, F_0 then being the mean
force over the last ``bias_window_s`` before it: the full model never stands
still on the position hold (oil compressibility and valve backlash keep the
leg force swinging by several hundred newtons, §5.2.3 / Fig 5.17), so a
single-sample F_0 would put a random bias of up to K_u·400 N ≫ S on the
saturation input.  The thesis removes the weight with the high-pass
filter, but places that filter after the saturation (eq 5-27), where the
weight alone (K_u M g ≈ 0.74 ≫ S) would hold the saturation at its limit and
no force variation could pass.  Subtracting the engagement force keeps the
analysed loop (eq 5-34) unchanged: the describing-function analysis of
:mod:`bbh_core.analysis.describing_function` applies as it stands.  Engage
with the robot standing still, legs at mid-stroke, as in the experiment.

The average-position PI gains are this controller's own (Table 5.2: 320 1/m,
120 1/(s m)); roll, hip, limits and dither come from the ``modal.*`` keys.
"""
from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from .._jit import njit
from ..params import ParamSpec, RobotParams
from .filters import CommandFilter
from .modal import ModalLoop, _sub, modal_specs, modal_update

# SelfExcitedController.state: F_0 set?, F_0 [N], command filter state z (x_d - offset) [m],
# last demand x_d [m], last saturation input a, last command velocity u_v
(SE_BIASED, SE_BIAS_N, SE_Z, SE_DEMAND_M, SE_SATURATION_INPUT, SE_COMMAND_VELOCITY) = range(6)
N_SE = 6
# SelfExcitedController.params: K_u, S, offset, and the command filter's ω, φ, (1 - φ)/ω
(SP_GAIN, SP_LIMIT, SP_OFFSET, SP_OMEGA, SP_PHI, SP_FILTER_GAIN) = range(6)


@njit
def self_excited_command(force_n, prm, st):
    """(x_d [m], u_v, a_s) of an engaged period for the leg force sum ``force_n`` [N], without
    advancing the filter; records a and F_0-relative demand in ``st``."""
    a = prm[SP_GAIN] * (force_n - st[SE_BIAS_N])
    st[SE_SATURATION_INPUT] = a
    a_s = min(prm[SP_LIMIT], max(-prm[SP_LIMIT], a))                   # eq 5-32
    z = st[SE_Z]
    return prm[SP_OFFSET] + z, a_s - prm[SP_OMEGA] * z, a_s            # eqs 5-27, 5-28


@njit
def self_excited_update(force_n, y, leg1, leg2, hip, t_s, prm, st, modal_prm, modal_st,
                        out) -> None:
    """One engaged period (F_0 set) in place: drives (n_actuators,) into ``out``."""
    x_d, u_v, a_s = self_excited_command(force_n, prm, st)
    st[SE_DEMAND_M] = x_d
    st[SE_COMMAND_VELOCITY] = u_v
    modal_update(x_d, u_v, y, leg1, leg2, hip, t_s, modal_prm, modal_st, out)  # eqs 5-29, 5-30
    st[SE_Z] = prm[SP_PHI] * st[SE_Z] + prm[SP_FILTER_GAIN] * a_s      # CommandFilter.advance


class SelfExcitedController:
    """Positive force feedback + saturation + PI position loop + velocity feed-forward.

    State: the command filter state (x_d relative to the offset) :attr:`cmd`,
    the modal loop integrals, and the force bias :attr:`force_bias_n`
    (None until engaged).
    """

    name = 'self_excited'

    def __init__(self, loop: ModalLoop, force_gain_m_per_n: float, saturation_limit: float,
                 high_pass_cutoff_rad_s: float, offset_m: float, engage_s: float = 0.0,
                 bias_window_s: float = 0.0):
        self.loop = loop
        self.force_gain_m_per_n = force_gain_m_per_n
        self.saturation_limit = saturation_limit
        self.offset_m = offset_m
        self.cmd = CommandFilter(high_pass_cutoff_rad_s, loop.dt_s)   # its constants
        self.engage_s = engage_s
        self._bias_n = max(1, int(round(bias_window_s / loop.dt_s))) if bias_window_s > 0 else 0
        self._forces: list[float] = []
        #: explicit state (SE_*), written in place; the attributes below are views of it
        self.state = np.zeros(N_SE)
        self.state[SE_DEMAND_M] = offset_m
        self.params = np.array([force_gain_m_per_n, saturation_limit, offset_m,
                                self.cmd.cutoff_rad_s, self.cmd.phi, self.cmd.gain])
        # Load (or compile) the engaged period's kernels now, on scratch copies of the state:
        # their first call is at engagement, mid-run, where a compile would stall the 1 kHz
        # loop for seconds (a lock-step simulator counts missed commands after 0.5 s).
        self_excited_command(0.0, self.params, self.state.copy())
        self_excited_update(0.0, np.zeros(loop.n), loop.legs[0], loop.legs[1], loop._hip_index,
                            0.0, self.params, self.state.copy(), loop.params,
                            loop.state.copy(), np.zeros(loop.n))

    @property
    def force_bias_n(self) -> float | None:
        """F_0 [N], None until engaged."""
        return float(self.state[SE_BIAS_N]) if self.state[SE_BIASED] else None

    @force_bias_n.setter
    def force_bias_n(self, value: float | None) -> None:
        self.state[SE_BIASED] = 0.0 if value is None else 1.0
        self.state[SE_BIAS_N] = 0.0 if value is None else value

    last_demand_m = property(lambda self: float(self.state[SE_DEMAND_M]))
    last_saturation_input = property(lambda self: float(self.state[SE_SATURATION_INPUT]))
    last_command_velocity = property(lambda self: float(self.state[SE_COMMAND_VELOCITY]))

    @classmethod
    def specs(cls, prefix: str = 'self_excited') -> list[ParamSpec]:
        p = prefix
        f = lambda n, d, **kw: ParamSpec(f'{p}.{n}', 'float', d, **kw)  # noqa: E731
        return [
            f('force_gain_m_per_n', 'positive force feedback gain K_u [m/N] (Table 5.2)',
              minimum=0.0),
            f('saturation_limit', 'saturation limit S on K_u F [normalised drive] (eq 5-32)',
              minimum=0.0),
            f('high_pass_cutoff_rad_s', 'cut-off ω_u of the command filter [rad/s] (Table 5.2)',
              minimum=0.0, exclusive_minimum=True),
            f('kp_per_m', 'average-position proportional gain K_p [1/m] (Table 5.2)',
              minimum=0.0),
            f('ki_per_s_m', 'average-position integral gain K_i [1/(s m)] (Table 5.2)',
              minimum=0.0),
            f('offset_m', 'average position the demand returns to, 0 = mid-stroke [m]'),
            f('engage_s', 'hold at offset_m until this time, then engage [s] (0 = at once)',
              minimum=0.0, default=0.0),
            f('bias_window_s', 'F_0 = mean force over this window before engaging [s] '
              '(0 = the force of the engaging period)', minimum=0.0, default=0.0),
        ] + modal_specs('modal')

    @classmethod
    def from_values(cls, values: Mapping[str, Any],
                    robot: RobotParams) -> 'SelfExcitedController':
        v = _sub(values, cls.specs(cls.name))
        p = cls.name
        loop = ModalLoop.from_values(v, robot, 'modal',
                                     average_gains=(v[f'{p}.kp_per_m'], v[f'{p}.ki_per_s_m']))
        return cls(loop, v[f'{p}.force_gain_m_per_n'], v[f'{p}.saturation_limit'],
                   v[f'{p}.high_pass_cutoff_rad_s'], v[f'{p}.offset_m'],
                   v[f'{p}.engage_s'], v[f'{p}.bias_window_s'])

    def reset(self) -> None:
        self.loop.reset()
        self.state[SE_Z] = 0.0
        self.force_bias_n = None
        self._forces = []

    def _force_n(self, state) -> float:
        f = state.actuator_force_n
        i1, i2 = self.loop.legs
        return float(f[i1]) + float(f[i2])

    def _engage(self, state) -> None:
        """Bias = present force (or the window mean); demand starts at the present position."""
        self.force_bias_n = float(np.mean(self._forces)) if self._forces else \
            self._force_n(state)
        self._forces = []
        self.state[SE_Z] = float(self.loop.modal_positions(state.piston_position_m)[0]
                                 - self.offset_m)

    def _command(self, state) -> tuple[float, float, float]:
        """(x_d [m], u_v [drive], a_s) of this period, without advancing the filter."""
        return self_excited_command(self._force_n(state), self.params, self.state)

    def _holding(self, state, t_s: float) -> bool:
        """Before engage_s: remember the force for the bias window."""
        if self.force_bias_n is not None or t_s >= self.engage_s - 1e-12:
            return False
        if self._bias_n:
            self._forces.append(self._force_n(state))
            del self._forces[:-self._bias_n]
        return True

    def update(self, state, t_s: float) -> np.ndarray:
        if self._holding(state, t_s):
            self.state[SE_DEMAND_M] = self.offset_m
            self.state[SE_COMMAND_VELOCITY] = 0.0
            return self.loop.update(self.offset_m, 0.0, state.piston_position_m, t_s)
        if self.force_bias_n is None:
            self._engage(state)
        y = state.piston_position_m
        if type(y) is not np.ndarray or y.dtype != np.float64:
            y = np.asarray(y, dtype=float)
        loop = self.loop
        if y.shape != (loop.n,):
            raise ValueError(f'need {loop.n} piston positions, got shape {y.shape}')
        out = np.empty(loop.n)
        self_excited_update(self._force_n(state), y, loop.legs[0], loop.legs[1],
                            loop._hip_index, float(t_s), self.params, self.state, loop.params,
                            loop.state, out)
        return out

    def initialise_from(self, last_drive, state, t_s: float) -> None:
        if t_s < self.engage_s - 1e-12:
            self.loop.initialise(last_drive, self.offset_m, 0.0, state.piston_position_m, t_s)
            return
        self._engage(state)
        x_d, u_v, _ = self._command(state)
        self.loop.initialise(last_drive, x_d, u_v, state.piston_position_m, t_s)
