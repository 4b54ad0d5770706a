"""The soles' rows (34) that are dependent on each other (docs/architecture.md, "Dependent contact
rows"): the tolerance, the numpy version of kernels.independent_rows, and the note a robot gets when
its rows are dependent at its start posture.

With two flat soles and legs of five joints (no ankle roll, say), one combination of the two soles'
motions is out of the legs' reach: the 12 rows of (34) have rank 11. Their right-hand side, drift and
PD terms computed in floating point, is then inconsistent in that combination and the QP infeasible;
the paper's HRP-5P has six-joint legs, where this never happens.
"""

from __future__ import annotations

import numpy as np

from hrp_qp_control.robot.dynamics import RobotDynamics

# A sole row (34) within this distance of the span of the others is dependent on them (units of the
# Jacobian's rows: m for the linear ones, 1 for the angular ones). Measured (docs/architecture.md):
# six-joint legs keep their rows >= 0.129 from the others' span (the smallest singular value of the
# two soles' 12 rows, HRP-5P-like and TALOS through bowing and lifting feet); a five-joint-leg
# humanoid's (Unitree H1) is 1e-17 at its start and up to 2.5e-3 while its CoM task pushes sideways,
# where rows kept at 1e-3 and 3e-3 made its QP infeasible.
DEPENDENT_ROW_TOLERANCE = 1e-2

AXES = ("x", "y", "z", "roll", "pitch", "yaw")  # a sole's rows in its own axes


def independent_rows_numpy(A, b, r0: int, r1: int, nv: int, tol: float, removed: np.ndarray) -> int:
    """kernels.independent_rows in numpy (the formulation without numba): the same pivoted Cholesky
    factorisation of J J^T, the same projection of b on range(J); the rows then in use from r0."""
    k = r1 - r0
    removed[:] = -1
    if k == 0:
        return 0
    J = A[r0:r1, :nv]
    G = J @ J.T
    d = G.diagonal().copy()  # each row's squared distance from the span of the rows taken
    L = np.zeros((k, k))
    perm = np.arange(k)
    rank = k
    for m in range(k):
        best = m + int(np.argmax(d[perm[m:]]))
        if d[perm[best]] <= tol * tol:
            rank = m
            break
        perm[[m, best]] = perm[[best, m]]
        p, rest = perm[m], perm[m + 1 :]
        L[p, m] = np.sqrt(d[p])
        L[rest, m] = (G[rest, p] - L[rest, :m] @ L[p, :m]) / L[p, m]
        d[rest] -= L[rest, m] ** 2
    if rank == k:
        return k
    keep = np.sort(perm[:rank])
    removed[: k - rank] = np.sort(perm[rank:])
    Lr = L[:, :rank]
    b_keep = Lr[keep] @ np.linalg.solve(Lr.T @ Lr, Lr.T @ b[r0:r1])
    A[r0 : r0 + rank] = A[r0 + keep]
    b[r0 : r0 + rank] = b_keep
    return rank


def dependent_soles_note(dyn: RobotDynamics, soles: dict[str, int], tol: float = DEPENDENT_ROW_TOLERANCE) -> str | None:
    """One line naming the combinations of the soles' rows (34) that are dependent at `dyn`'s
    configuration (sole -> frame id; all soles in contact), or None when every row is independent.

    Each combination is a left singular vector of the stacked rows (each sole's in its own axes)
    whose singular value is below tol, given by its components of 0.1 or more (the first positive)."""
    names = list(soles)
    J = np.vstack([dyn.local_jacobian(soles[n]) for n in names])
    U, S, _ = np.linalg.svd(J, full_matrices=False)
    weak = [i for i in range(len(S)) if S[i] < tol]
    if not weak:
        return None
    parts = []
    for i in weak:
        u = U[:, i] * np.sign(U[np.argmax(np.abs(U[:, i]) >= 0.1), i])
        terms = [f"{names[r // 6]} {AXES[r % 6]} {u[r]:+.2f}" for r in range(len(u)) if abs(u[r]) >= 0.1]
        parts.append(f"[{', '.join(terms)}] (singular value {S[i]:.1g})")
    return (
        f"{len(weak)} of the soles' {len(S)} contact rows (34) dependent at the start posture, out of the legs' "
        f"reach: {'; '.join(parts)} (sole axes); the QP leaves that combination to the others' rows"
    )
