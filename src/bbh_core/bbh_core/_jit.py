"""Optional numba compilation of the plant kernel.

The kernel functions are plain Python; where numba is installed they are
compiled with ``@njit(cache=True)``.  ``BBH_NO_JIT=1`` forces pure Python
(used by the benchmark to measure the speed-up side by side).
"""
from __future__ import annotations

import os

JIT_ENABLED = False
if os.environ.get('BBH_NO_JIT', '') != '1':
    try:
        import numba as _numba
        JIT_ENABLED = True
    except ImportError:  # plain pip install without numba: pure Python, slower
        _numba = None


def njit(fn):
    """Compile ``fn`` with numba when available, otherwise return it unchanged."""
    if JIT_ENABLED:
        return _numba.njit(cache=True, fastmath=False)(fn)
    return fn


def njit_inline(fn):
    """Like :func:`njit`, but inlined into every caller at numba-IR level.

    For small helpers taking many array arguments: a plain compiled call
    pays reference-count updates for every array argument, which dominates
    the cost of the multibody kernel's inner loops.
    """
    if JIT_ENABLED:
        return _numba.njit(cache=True, fastmath=False, inline='always')(fn)
    return fn
