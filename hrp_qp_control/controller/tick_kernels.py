"""The integral term's and the torque law's per-tick arithmetic (controller/integral.py,
controller/torque.py) as compiled kernels.

The same wrapper as the QP fill's (controller/qp/kernels.py: numba-compiled when it imports, else the
numpy version in the caller runs; `.py_func` is the plain function). One call each instead of
the eight array operations of L s = (C + K) s and its anti-windup ratio, the five of the torque
law (30) and the four of the clip, each of which costs about 1 us of dispatch in a tick.
"""

from __future__ import annotations

import numpy as np

from .qp.kernels import COMPILED, kernel

__all__ = ["COMPILED", "clip", "passivity_gain", "torque_law"]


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


@kernel
def torque_law(M, a, nle, D, rho, Ls, u):
    """u <- M a + nle - D rho + Ls (eq. 30 with u_e,r = D rho)."""
    n = a.shape[0]
    k = rho.shape[0]
    for i in range(n):
        ma = 0.0
        for j in range(n):
            ma += M[i, j] * a[j]
        dr = 0.0
        for j in range(k):
            dr += D[i, j] * rho[j]
        u[i] = ma + nle[i] - dr + Ls[i]


@kernel
def clip(x, lim, out):
    """out <- x within [-lim, lim] (a NaN stays NaN); returns how many |x_j| > lim_j."""
    count = 0
    for i in range(x.shape[0]):
        xi, li = x[i], lim[i]
        if xi > li:
            out[i] = li
        elif xi < -li:
            out[i] = -li
        else:
            out[i] = xi
        if abs(xi) > li:
            count += 1
    return count


def warm_up(C: np.ndarray, M: np.ndarray) -> None:
    """Compile (or load from numba's cache) for these arrays' layouts, outside any tick."""
    if COMPILED:
        n = M.shape[0]
        z = np.zeros
        for mass_gain in (True, False):
            passivity_gain(C, M, z(n), z(n), 1.0, mass_gain, z(n), z(n), z(n))


def warm_up_torque(M: np.ndarray, D: np.ndarray, nj: int) -> None:
    """The torque law's and the clip's kernels made ready for these layouts, outside any tick."""
    if COMPILED:
        n, z = M.shape[0], np.zeros
        torque_law(M, z(n), z(n), D, z(D.shape[1]), z(n), z(n))
        clip(z(n)[:nj], z(nj), z(nj))
        clip(z(nj), z(nj), z(nj))
