"""The integral term's per-tick arithmetic (core/integral.py) as one compiled kernel.

The same wrapper as the QP fill's (core/kernels.py: numba-compiled when it imports, else the
numpy version in the caller runs; `.py_func` is the plain function). One call instead of the
eight array operations of L s = (C + K) s and its anti-windup ratio, each of which costs about
1 us of dispatch in a tick.
"""

from __future__ import annotations

import numpy as np

from .kernels import COMPILED, kernel

__all__ = ["COMPILED", "passivity_gain"]


@kernel
def passivity_gain(C, M, alpha_r, v, lam, mass_gain, inv_windup, s, Ls):
    """s <- alpha_r - v, Ls <- C s + lam M s (mass_gain) or C s + lam s; returns the anti-windup
    ratio max_j |Ls_j| inv_windup_j (NaN when Ls has a NaN)."""
    n = v.shape[0]
    for i in range(n):
        s[i] = alpha_r[i] - v[i]
    ratio = 0.0
    for i in range(n):
        cs = 0.0
        for j in range(n):
            cs += C[i, j] * s[j]
        if mass_gain:
            ms = 0.0
            for j in range(n):
                ms += M[i, j] * s[j]
            Ls[i] = cs + ms * lam
        else:
            Ls[i] = cs + s[i] * lam
        r = abs(Ls[i]) * inv_windup[i]
        if not r <= ratio:  # r beyond it, or a NaN (which stays)
            if ratio == ratio:
                ratio = r
    return ratio


def warm_up(C: np.ndarray, M: np.ndarray) -> None:
    """Compile (or load from numba's cache) for these arrays' layouts, outside any tick."""
    if COMPILED:
        n = M.shape[0]
        z = np.zeros
        for mass_gain in (True, False):
            passivity_gain(C, M, z(n), z(n), 1.0, mass_gain, z(n), z(n), z(n))
