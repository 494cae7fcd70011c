"""The controller interface shared by every bbh controller, and what a controller reads.

A controller is a plain class (no ROS) with

* ``name`` (str), the name it is registered under in the ``bbh.controllers``
  entry-point group (see :mod:`bbh_core.control.registry`);
* classmethod ``specs(prefix) -> list[ParamSpec]``, its parameter schema, keys
  under ``prefix`` (the registry passes the controller's ``name``); keys that
  several controllers share (e.g. ``demand.*``) must be declared identically;
* classmethod ``from_values(values, robot) -> instance``: ``values`` holds at
  least the validated keys of its specs, ``robot`` is a
  :class:`~bbh_core.params.RobotParams`;
* ``reset()``;
* ``update(state: ControlInput, t_s) -> np.ndarray``: normalised valve drives,
  shape (n_actuators,), each in [-1, 1] (1 = rated 1 A = 10 V at the motor
  controller);
* ``initialise_from(last_drive, state, t_s)``: set the internal state so that
  the first ``update`` at (state, t_s) returns ``last_drive`` (bumpless
  switching).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Protocol, runtime_checkable

import numpy as np

from ..estimation.signals import FilteredDerivative, actuator_force_n
from ..params import ParamSpec, RobotParams


@dataclass
class ControlInput:
    """What a controller sees in one period; arrays have shape (n_actuators,).

    ``piston_position_m`` 0 at mid-stroke, + = extension; ``piston_velocity_m_s``
    filtered derivative of it; ``piston_pressure_pa`` full-piston side;
    ``actuator_force_n`` = P_p A_p − P_s A_a (Paper 3 eq 17); ``hopper`` the
    :class:`~bbh_core.estimation.HopperEstimate` of the period, or None where
    no estimator runs (e.g. the BBH1 bench).
    """

    piston_position_m: np.ndarray
    piston_velocity_m_s: np.ndarray
    piston_pressure_pa: np.ndarray
    actuator_force_n: np.ndarray
    hopper: Any = None


@runtime_checkable
class Controller(Protocol):
    """Structural type of a controller (see the module docstring)."""

    name: str

    @classmethod
    def specs(cls, prefix: str) -> list[ParamSpec]: ...

    @classmethod
    def from_values(cls, values: Mapping[str, Any], robot: RobotParams) -> 'Controller': ...

    def reset(self) -> None: ...

    def update(self, state: ControlInput, t_s: float) -> np.ndarray: ...

    def initialise_from(self, last_drive: np.ndarray, state: ControlInput,
                        t_s: float) -> None: ...


class ControlInputBuilder:
    """Measured positions and pressures -> :class:`ControlInput` (no estimator).

    Velocity: filtered backward difference (cut-off ``velocity_cutoff_hz``);
    force: Paper 3 eq 17 with the robot's areas and supply pressure.
    """

    def __init__(self, robot: RobotParams, velocity_cutoff_hz: float):
        self.piston_area_m2 = np.array([a.piston_area_m2 for a in robot.actuators])
        self.annulus_area_m2 = np.array([a.annulus_area_m2 for a in robot.actuators])
        self.supply_pressure_pa = robot.supply_pressure_pa
        self.n = len(robot.actuators)
        self._d = FilteredDerivative(robot.control_period_s, velocity_cutoff_hz)

    def reset(self) -> None:
        self._d.reset()

    def build(self, piston_position_m, piston_pressure_pa, hopper=None) -> ControlInput:
        """:raises ValueError: when the arrays do not have one entry per actuator."""
        y = np.asarray(piston_position_m, dtype=float)
        p = np.asarray(piston_pressure_pa, dtype=float)
        if y.shape != (self.n,) or p.shape != (self.n,):
            raise ValueError(f'need {self.n} positions and pressures, got {y.shape}, {p.shape}')
        return ControlInput(y, self._d.update(y), p,
                            actuator_force_n(p, self.piston_area_m2, self.supply_pressure_pa,
                                             self.annulus_area_m2), hopper)


def control_input_from_estimate(est) -> ControlInput:
    """:class:`ControlInput` carrying a :class:`~bbh_core.estimation.HopperEstimate`."""
    return ControlInput(est.piston_position_m, est.piston_velocity_m_s, est.piston_pressure_pa,
                        est.actuator_force_n, est)
