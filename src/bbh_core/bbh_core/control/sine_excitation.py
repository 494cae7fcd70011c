"""Sinusoid excited hopping (thesis §4.3.2): a sine on the average leg position through the
modal loop of :mod:`bbh_core.control.modal`.

y_a,d(t) = offset + A sin(2π f (t - t_0)), with t_0 the time the controller
engages (first update after :meth:`reset`, or :meth:`initialise_from`), so the
demand starts at the offset with zero phase.  The thesis excites BBH2 with
A = 2 mm at 1, 2 and 3 Hz (Figs 4.13-4.15); 3 Hz is the robot's resonance.
"""
from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from ..params import ParamSpec, RobotParams
from .demand import Demand
from .modal import ModalLoop, _sub, modal_specs


class SineExcitationController:
    """Sine demand on the average leg position, roll and hip held (§4.3.2)."""

    name = 'sine_excitation'

    def __init__(self, loop: ModalLoop, amplitude_m: float, frequency_hz: float,
                 offset_m: float):
        self.loop = loop
        self.amplitude_m = amplitude_m
        self.frequency_hz = frequency_hz
        self.offset_m = offset_m
        self.t0_s: float | None = None
        self.last_demand_m = offset_m

    @classmethod
    def specs(cls, prefix: str = 'sine_excitation') -> list[ParamSpec]:
        p = prefix
        return [
            ParamSpec(f'{p}.amplitude_m', 'float',
                      'amplitude of the average-position sine [m] (§4.3.2: 2 mm)', minimum=0.0),
            ParamSpec(f'{p}.frequency_hz', 'float',
                      'excitation frequency [Hz] (§4.3.2: 1, 2, 3 Hz)', minimum=0.0,
                      exclusive_minimum=True),
            ParamSpec(f'{p}.offset_m', 'float',
                      'mean average-position demand, 0 = mid-stroke [m]'),
        ] + modal_specs('modal')

    @classmethod
    def from_values(cls, values: Mapping[str, Any],
                    robot: RobotParams) -> 'SineExcitationController':
        v = _sub(values, cls.specs(cls.name))
        p = cls.name
        return cls(ModalLoop.from_values(v, robot, 'modal'), v[f'{p}.amplitude_m'],
                   v[f'{p}.frequency_hz'], v[f'{p}.offset_m'])

    def reset(self) -> None:
        self.loop.reset()
        self.t0_s = None

    def demand_m(self, t_s: float) -> float:
        """Average-position demand [m] at ``t_s``; the first call fixes t_0."""
        if self.t0_s is None:
            self.t0_s = t_s
        return self.offset_m + self.amplitude_m * math.sin(
            2.0 * math.pi * self.frequency_hz * (t_s - self.t0_s))

    def demand_parameters(self) -> np.ndarray:
        """The engaged demand as a sine :class:`~.demand.Demand` vector (N_DP,) from t_0 (set)."""
        if self.t0_s is None:
            raise RuntimeError('sine_excitation has not engaged: t_0 is not set yet')
        return Demand('sine', self.offset_m, self.amplitude_m, self.frequency_hz,
                      self.frequency_hz, 1.0, self.t0_s).parameters()

    def update(self, state, t_s: float) -> np.ndarray:
        self.last_demand_m = self.demand_m(t_s)
        return self.loop.update(self.last_demand_m, 0.0, state.piston_position_m, t_s)

    def initialise_from(self, last_drive, state, t_s: float) -> None:
        self.t0_s = t_s
        self.loop.initialise(last_drive, self.demand_m(t_s), 0.0, state.piston_position_m, t_s)
