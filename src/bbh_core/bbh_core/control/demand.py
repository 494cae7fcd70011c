"""Position demand generators: constant, square, sine and chirp [m] as functions of time [s]."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from .._jit import njit
from ..params import ParamSpec, ParamsError, validate

DEMAND_KINDS = ('constant', 'square', 'sine', 'chirp')
# Demand.parameters(): the kind's index in DEMAND_KINDS, then the fields in order
(DP_KIND, DP_OFFSET, DP_AMPLITUDE, DP_FREQUENCY, DP_END_FREQUENCY, DP_DURATION, DP_START) = range(7)
N_DP = 7


def demand_specs(prefix: str = 'demand') -> list[ParamSpec]:
    """Parameter schema of a demand generator."""
    return [
        ParamSpec(f'{prefix}.kind', 'str', 'demand waveform', default='constant',
                  choices=DEMAND_KINDS),
        ParamSpec(f'{prefix}.offset_m', 'float', 'mean demand, 0 = mid-stroke [m]', default=0.0),
        ParamSpec(f'{prefix}.amplitude_m', 'float', 'half peak-to-peak amplitude [m]',
                  default=0.0, minimum=0.0),
        ParamSpec(f'{prefix}.frequency_hz', 'float', 'square/sine frequency, chirp start [Hz]',
                  default=0.5, minimum=0.0, exclusive_minimum=True),
        ParamSpec(f'{prefix}.chirp_end_frequency_hz', 'float', 'chirp frequency at duration',
                  default=5.0, minimum=0.0, exclusive_minimum=True),
        ParamSpec(f'{prefix}.chirp_duration_s', 'float', 'chirp sweep time [s]', default=10.0,
                  minimum=0.0, exclusive_minimum=True),
        ParamSpec(f'{prefix}.start_s', 'float', 'hold the offset until this time [s]',
                  default=0.0, minimum=0.0),
    ]


@dataclass(frozen=True)
class Demand:
    """A position demand y_d(t) [m]."""

    kind: str
    offset_m: float
    amplitude_m: float
    frequency_hz: float
    chirp_end_frequency_hz: float
    chirp_duration_s: float
    start_s: float

    def __call__(self, t_s: float) -> float:
        tau = t_s - self.start_s
        if self.kind == 'constant' or tau < 0.0:
            return self.offset_m
        if self.kind == 'square':
            phase = (tau * self.frequency_hz) % 1.0
            return self.offset_m + (self.amplitude_m if phase < 0.5 else -self.amplitude_m)
        if self.kind == 'sine':
            return self.offset_m + self.amplitude_m * math.sin(2.0 * math.pi * self.frequency_hz
                                                               * tau)
        # linear chirp: instantaneous frequency f0 + (f1 - f0) tau / T, held at f1 after T
        f0, f1, dur = self.frequency_hz, self.chirp_end_frequency_hz, self.chirp_duration_s
        tc = min(tau, dur)
        phase = f0 * tc + 0.5 * (f1 - f0) / dur * tc * tc + f1 * max(0.0, tau - dur)
        return self.offset_m + self.amplitude_m * math.sin(2.0 * math.pi * phase)

    def parameters(self) -> np.ndarray:
        """This demand as the vector (N_DP,) :func:`demand_value` evaluates."""
        return np.array([DEMAND_KINDS.index(self.kind), self.offset_m, self.amplitude_m,
                         self.frequency_hz, self.chirp_end_frequency_hz, self.chirp_duration_s,
                         self.start_s], dtype=float)


@njit
def demand_value(prm, t_s):
    """y_d(t_s) [m] of the demand vector ``prm`` (N_DP,): :meth:`Demand.__call__`, the same
    operations in the same order (compiled runs of whole periods use it)."""
    kind = int(prm[DP_KIND])
    tau = t_s - prm[DP_START]
    offset, amplitude = prm[DP_OFFSET], prm[DP_AMPLITUDE]
    if kind == 0 or tau < 0.0:
        return offset
    if kind == 1:
        phase = (tau * prm[DP_FREQUENCY]) % 1.0
        return offset + (amplitude if phase < 0.5 else -amplitude)
    if kind == 2:
        return offset + amplitude * math.sin(2.0 * math.pi * prm[DP_FREQUENCY] * tau)
    f0, f1, dur = prm[DP_FREQUENCY], prm[DP_END_FREQUENCY], prm[DP_DURATION]
    tc = min(tau, dur)
    phase = f0 * tc + 0.5 * (f1 - f0) / dur * tc * tc + f1 * max(0.0, tau - dur)
    return offset + amplitude * math.sin(2.0 * math.pi * phase)


def make_demand(values: Mapping[str, Any], prefix: str = 'demand') -> Demand:
    """Build a :class:`Demand` from flat parameters ``{prefix}.*``.

    :raises ParamsError: naming the offending key.
    """
    sub = {k: v for k, v in values.items() if k.startswith(prefix + '.')}
    v = validate(sub, demand_specs(prefix))
    d = Demand(*(v[f'{prefix}.{f}'] for f in ('kind', 'offset_m', 'amplitude_m', 'frequency_hz',
                                             'chirp_end_frequency_hz', 'chirp_duration_s',
                                             'start_s')))
    if d.kind != 'constant' and d.amplitude_m == 0.0:
        raise ParamsError(f'{prefix}.amplitude_m', f'must be > 0 for a {d.kind} demand')
    return d
