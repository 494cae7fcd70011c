"""Discrete filters of the controllers, discretised exactly for a zero-order-held input."""
from __future__ import annotations

import math

import numpy as np


class CommandFilter:
    """The pair x_d = a/(s+ω) and u_v = s/(s+ω) a = a - ω x_d (eqs 5-27, 5-28).

    Zero-order-hold exact at period ``dt``: with the input a_k held over
    [t_k, t_k + dt) and state z_k = x_d(t_k),

    * outputs at t_k: ``x_d = z_k``, ``u_v = a_k - ω z_k``;
    * update: z_{k+1} = φ z_k + (1 - φ)/ω a_k, φ = exp(-ω dt).

    The samples are those of the continuous filters driven by the held input
    (e.g. the step response of u_v is exactly e^{-ω t_k}).  Scalar or array
    state (shape of the first input).
    """

    def __init__(self, cutoff_rad_s: float, period_s: float):
        if not (math.isfinite(cutoff_rad_s) and cutoff_rad_s > 0.0):
            raise ValueError(f'cutoff_rad_s must be > 0, got {cutoff_rad_s!r}')
        if not (math.isfinite(period_s) and period_s > 0.0):
            raise ValueError(f'period_s must be > 0, got {period_s!r}')
        self.cutoff_rad_s = cutoff_rad_s
        self.period_s = period_s
        self.phi = math.exp(-cutoff_rad_s * period_s)
        self.gain = (1.0 - self.phi) / cutoff_rad_s
        self.state = 0.0

    def reset(self, x_d=0.0) -> None:
        """Set the state (the low-pass output x_d) [units of a × s]."""
        self.state = np.array(x_d, dtype=float) if np.ndim(x_d) else float(x_d)

    def outputs(self, a):
        """(x_d, u_v) at this sample for input ``a``; does not advance the state."""
        return self.state, a - self.cutoff_rad_s * self.state

    def advance(self, a) -> None:
        """Advance one period with ``a`` held."""
        self.state = self.phi * self.state + self.gain * a

    def step(self, a):
        """``outputs(a)`` then ``advance(a)``."""
        out = self.outputs(a)
        self.advance(a)
        return out
