"""Small signal-processing blocks of the estimator: filtered derivative and actuator force."""
from __future__ import annotations

import math

import numpy as np


class FilteredDerivative:
    """Backward difference through a first-order low-pass, discretised exactly (ZOH pole).

    v_k = a v_{k-1} + (1 − a) (x_k − x_{k-1}) / dt with a = exp(−2π f_c dt).
    The first sample initialises x_{k-1} and gives v = 0.  Arrays of any shape.
    """

    def __init__(self, period_s: float, cutoff_hz: float):
        if not (period_s > 0.0 and cutoff_hz > 0.0):
            raise ValueError(f'period_s and cutoff_hz must be > 0, got {period_s}, {cutoff_hz}')
        self.dt_s = period_s
        self.a = math.exp(-2.0 * math.pi * cutoff_hz * period_s)
        self.reset()

    def reset(self) -> None:
        self._x = None
        self._v = None
        self._xl: list[float] = []
        self._vl: list[float] = []

    def update(self, x) -> np.ndarray:
        x = np.array(x, dtype=float)
        if x.ndim == 1 and (self._x is None or self._x.shape == x.shape):
            return self._update_1d(x)
        if self._x is None:
            self._x = x
            self._v = np.zeros_like(x)
            return self._v.copy()
        raw = (x - self._x) / self.dt_s
        self._v = self.a * self._v + (1.0 - self.a) * raw
        self._x = x
        if x.ndim == 1:                          # a vector broadcast to a new length
            self._xl, self._vl = x.tolist(), self._v.tolist()
        return self._v.copy()

    def _update_1d(self, x: np.ndarray) -> np.ndarray:
        """:meth:`update` for a vector, element by element in plain floats (same operations)."""
        xs = x.tolist()
        if self._x is None:
            self._x = x
            self._xl = xs
            self._v = np.zeros_like(x)
            self._vl = [0.0] * len(xs)
            return self._v.copy()
        a, b, dt = self.a, 1.0 - self.a, self.dt_s
        v = [a * vi + b * ((xi - pi) / dt) for xi, pi, vi in zip(xs, self._xl, self._vl)]
        self._x, self._xl, self._vl = x, xs, v
        self._v = np.array(v)
        return np.array(v)


def actuator_force_n(piston_pressure_pa, piston_area_m2, supply_pressure_pa, annulus_area_m2):
    """F = P_p A_p − P_s A_a [N] (Paper 3 eq 17; regenerative circuit, rod side at supply).

    Arrays broadcast; + = extending.
    """
    return (np.asarray(piston_pressure_pa, dtype=float) * piston_area_m2
            - supply_pressure_pa * np.asarray(annulus_area_m2, dtype=float))
