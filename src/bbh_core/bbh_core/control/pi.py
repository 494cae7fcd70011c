"""PI position control of each actuator with output saturation and anti-windup (eq 3-11, §3.3.1)."""
from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np

from ..daq import MeasuredState
from ..params import ParamSpec, validate
from .demand import Demand, demand_specs, make_demand


def pi_specs(prefix: str = 'pi_position') -> list[ParamSpec]:
    """Parameter schema of :class:`PiPositionController`."""
    return [
        ParamSpec(f'{prefix}.kp_per_m', 'float', 'proportional gain K_p [1/m] (§3.3.1: 200)',
                  minimum=0.0),
        ParamSpec(f'{prefix}.ki_per_s_m', 'float', 'integral gain K_i [1/(s m)] (§3.3.1: 200)',
                  minimum=0.0),
        ParamSpec(f'{prefix}.output_limit', 'float',
                  'saturation of the normalised drive (1 = rated valve current)', default=1.0,
                  minimum=0.0, exclusive_minimum=True),
        ParamSpec(f'{prefix}.anti_windup_time_constant_s', 'float',
                  'while saturated the integral decays to zero with this time constant [s]',
                  default=0.02, minimum=0.0, exclusive_minimum=True),
    ] + demand_specs('demand')


class PiPositionController:
    """u = K_p e + K_i ∫e dt per actuator (eq 3-11), e = demand - position [m].

    The output is the normalised valve drive.  It is saturated at
    ±``output_limit``; while saturated the integral part is driven towards
    zero (§3.3.1: "an anti-windup mechanism is activated to drive the
    integral part towards zero") with time constant τ_aw.

    State: :attr:`integral_m_s`, shape (n_actuators,).
    """

    name = 'pi_position'

    def __init__(self, n_actuators: int, kp_per_m: float, ki_per_s_m: float,
                 output_limit: float, anti_windup_time_constant_s: float,
                 demands: Sequence[Demand], control_period_s: float):
        if len(demands) != n_actuators:
            raise ValueError(f'need one demand per actuator ({n_actuators}), got {len(demands)}')
        self.kp_per_m = kp_per_m
        self.ki_per_s_m = ki_per_s_m
        self.output_limit = output_limit
        self.dt_s = control_period_s
        self._decay = math.exp(-control_period_s / anti_windup_time_constant_s)
        self.demands = tuple(demands)
        self.integral_m_s = np.zeros(n_actuators)
        self.last_demand_m = np.zeros(n_actuators)

    @classmethod
    def specs(cls, prefix: str = 'pi_position') -> list[ParamSpec]:
        """Parameter schema (controller interface, bbh_core.control.base)."""
        return pi_specs(prefix)

    @classmethod
    def from_values(cls, values: Mapping[str, Any], robot,
                    control_period_s: float | None = None) -> 'PiPositionController':
        """Build from flat parameters (``pi_position.*``, ``demand.*``).

        ``robot`` is a RobotParams (controller interface); the older form
        ``from_values(values, n_actuators, control_period_s)`` still works.
        """
        if control_period_s is None:
            n_actuators, control_period_s = len(robot.actuators), robot.control_period_s
        else:
            n_actuators = robot
        sub = {k: v for k, v in values.items() if k.split('.')[0] in ('pi_position', 'demand')}
        v = validate(sub, pi_specs())
        demand = make_demand(v)
        return cls(n_actuators, v['pi_position.kp_per_m'], v['pi_position.ki_per_s_m'],
                   v['pi_position.output_limit'], v['pi_position.anti_windup_time_constant_s'],
                   [demand] * n_actuators, control_period_s)

    def initialise_from(self, last_drive: np.ndarray, state, t_s: float) -> None:
        """Bumpless start: set the integral so that ``update(state, t_s)`` returns ``last_drive``.

        Exact while |last_drive| is inside ``output_limit`` and K_i > 0; with
        K_i = 0 the integral cannot hold an offset and stays zero.
        """
        demand = np.array([d(t_s) for d in self.demands])
        error = demand - np.asarray(state.piston_position_m, dtype=float)
        target = np.clip(np.asarray(last_drive, dtype=float), -self.output_limit,
                         self.output_limit)
        if self.ki_per_s_m > 0.0:
            self.integral_m_s = (target - self.kp_per_m * error) / self.ki_per_s_m
        else:
            self.integral_m_s = np.zeros_like(error)

    def reset(self) -> None:
        self.integral_m_s[:] = 0.0

    def update(self, state: MeasuredState, t_s: float) -> np.ndarray:
        """Drive for this period from the measured state at time ``t_s``; shape (n_actuators,)."""
        demand = np.array([d(t_s) for d in self.demands])
        self.last_demand_m = demand
        error = demand - state.piston_position_m
        u = self.kp_per_m * error + self.ki_per_s_m * self.integral_m_s
        saturated = np.abs(u) > self.output_limit
        # integrate the error where linear, decay the integral where saturated
        self.integral_m_s = np.where(saturated, self.integral_m_s * self._decay,
                                     self.integral_m_s + error * self.dt_s)
        return np.clip(u, -self.output_limit, self.output_limit)
