"""Explicit Runge-Kutta schemes of the full-robot plant (``timing.integration_scheme``).

Each scheme is a Butcher tableau packed for the compiled integrator
(:func:`bbh_core.robots.integrate_period`) as one float64 array of shape
(s + 1, s + 1) for s stages: rows 0..s-1, columns 0..s-1 hold A (strictly
lower triangular); row s holds the weight numerators b·d in columns 0..s-1 and
the common denominator d in column s, so a step is
``y += (h / d) * sum_i (b_i d) k_i`` (for classical RK4, d = 6 and the weights
1, 2, 2, 1, the textbook form bit for bit).

* ``rk4``: classical RK4 (4 stages).  On an undamped oscillation of frequency
  w it loses energy at |R(iwh)|^2 - 1 = -(wh)^6 / 72 per step.
* ``low_dissipation_rk4``: 4th order in 5 stages, with the fifth stage spent
  on the stability function rather than on a fifth order: the z^5 coefficient
  b^T A^3 c = 1/144 (not 1/120) cancels the (wh)^6 term, leaving
  |R(iwh)|^2 - 1 = -(wh)^8 / 1728.  The undamped toe-on-ground chatter of BBH2
  (about 1800 rad/s) is then damped 16x less per second at 3 steps of 333 us
  (15 derivatives per period) than by RK4 at 4 steps of 250 us (16).  The
  coefficients solve the eight order-4 conditions plus that one by least
  squares from random starts (scipy, 2026-12-17), keeping the solution with
  the smallest largest coefficient and every node c_i in [0, 1], then
  Newton-polished; the tests check every condition to 1e-15.
"""
from __future__ import annotations

import numpy as np

MAX_STAGES = 5

_LD_A = np.array([
    [0.0, 0.0, 0.0, 0.0, 0.0],
    [0.305134203883204, 0.0, 0.0, 0.0, 0.0],
    [0.014733323320836935, 0.375668029755713, 0.0, 0.0, 0.0],
    [0.10012882283891451, 0.12433901659806376, 0.3821494592860462, 0.0, 0.0],
    [0.18465102331819297, -0.04558989618106711, 0.29134467640484185, 0.4110713617642432, 0.0],
])
_LD_B = np.array([0.10658697722224995, 0.21591223039821264, 0.31190723014435745,
                  -0.020055169283471896, 0.38564873151865187])


def _pack(a: np.ndarray, b_numerators: np.ndarray, denominator: float) -> np.ndarray:
    s = a.shape[0]
    out = np.zeros((s + 1, s + 1))
    out[:s, :s] = a
    out[s, :s] = b_numerators
    out[s, s] = denominator
    return out


SCHEMES: dict[str, np.ndarray] = {
    'rk4': _pack(np.array([[0.0, 0.0, 0.0, 0.0], [0.5, 0.0, 0.0, 0.0], [0.0, 0.5, 0.0, 0.0],
                           [0.0, 0.0, 1.0, 0.0]]), np.array([1.0, 2.0, 2.0, 1.0]), 6.0),
    'low_dissipation_rk4': _pack(_LD_A, _LD_B, 1.0),
}


def tableau(name: str) -> np.ndarray:
    """The packed tableau (s + 1, s + 1) of scheme ``name``; ValueError naming it if unknown."""
    try:
        return SCHEMES[name].copy()
    except KeyError:
        raise ValueError(f'unknown integration scheme {name!r}; known: '
                         f'{", ".join(SCHEMES)}') from None


def butcher(packed: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A (s, s), b (s,), c (s,)) of a packed tableau."""
    s = packed.shape[0] - 1
    a = packed[:s, :s]
    b = packed[s, :s] / packed[s, s]
    return a, b, a.sum(axis=1)


def stability_function(packed: np.ndarray, z: complex) -> complex:
    """R(z) = 1 + z b^T (I - z A)^-1 1: one step of y' = lambda y is y -> R(lambda h) y."""
    a, b, _ = butcher(packed)
    s = b.size
    return complex(1.0 + z * (b @ np.linalg.solve(np.eye(s) - z * a, np.ones(s))))


def order_conditions(packed: np.ndarray) -> np.ndarray:
    """Residuals of the eight conditions of order 4 (tree by tree), shape (8,)."""
    a, b, c = butcher(packed)
    return np.array([b.sum() - 1.0, b @ c - 1 / 2, b @ c ** 2 - 1 / 3, b @ a @ c - 1 / 6,
                     b @ c ** 3 - 1 / 4, b @ (c * (a @ c)) - 1 / 8, b @ a @ c ** 2 - 1 / 12,
                     b @ a @ a @ c - 1 / 24])
