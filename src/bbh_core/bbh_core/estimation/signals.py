"""Small signal-processing blocks of the estimator: filtered derivative and actuator force."""
from __future__ import annotations

import math

import numpy as np

from .._jit import njit


@njit
def _derivative_step(x, x_prev, v, a, dt_s) -> None:
    """v_i <- a v_i + (1 - a)(x_i - x_prev_i)/dt, then x_prev_i <- x_i, in place,
    element by element (vectors)."""
    b = 1.0 - a
    for i in range(x.shape[0]):
        v[i] = a * v[i] + b * ((x[i] - x_prev[i]) / dt_s)
        x_prev[i] = x[i]


class FilteredDerivative:
    """Backward difference through a first-order low-pass, discretised exactly (ZOH pole).

    v_k = a v_{k-1} + (1 − a) (x_k − x_{k-1}) / dt with a = exp(−2π f_c dt).
    The first sample initialises x_{k-1} and gives v = 0.  Arrays of any shape;
    vectors of a constant length take a compiled step with the same operations.
    """

    def __init__(self, period_s: float, cutoff_hz: float):
        if not (period_s > 0.0 and cutoff_hz > 0.0):
            raise ValueError(f'period_s and cutoff_hz must be > 0, got {period_s}, {cutoff_hz}')
        self.dt_s = period_s
        self.a = math.exp(-2.0 * math.pi * cutoff_hz * period_s)
        self._x = None
        self._v = None

    def reset(self) -> None:
        self._x = None
        self._v = None

    def update(self, x) -> np.ndarray:
        xp = self._x
        if xp is not None and type(x) is np.ndarray and x.dtype == np.float64 \
                and x.ndim == 1 and x.shape == xp.shape:
            _derivative_step(x, xp, self._v, self.a, self.dt_s)    # keeps x in self._x
            return self._v.copy()
        x = np.array(x, dtype=float)
        if xp is None:
            self._x = x
            self._v = np.zeros_like(x)
            return self._v.copy()
        if x.ndim == 1 and x.shape == xp.shape:
            _derivative_step(x, xp, self._v, self.a, self.dt_s)
            return self._v.copy()
        raw = (x - self._x) / self.dt_s
        self._v = self.a * self._v + (1.0 - self.a) * raw
        self._x = x
        return self._v.copy()


def actuator_force_n(piston_pressure_pa, piston_area_m2, supply_pressure_pa, annulus_area_m2):
    """F = P_p A_p − P_s A_a [N] (Paper 3 eq 17; regenerative circuit, rod side at supply).

    Arrays broadcast; + = extending.
    """
    return (np.asarray(piston_pressure_pa, dtype=float) * piston_area_m2
            - supply_pressure_pa * np.asarray(annulus_area_m2, dtype=float))
