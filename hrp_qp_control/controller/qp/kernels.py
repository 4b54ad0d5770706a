"""The numeric part of the QP's per-tick fill (controller/qp/formulation.py), as a few compiled kernels.

A tick's assembly is hundreds of small array operations whose cost is Python's and numpy's
dispatch (about 1 us each), not arithmetic. Each function here does one phase's arithmetic in one
call: compiled by numba (`numba.njit(cache=True)`: machine code cached on disk beside this file,
compiled once per machine and numba version) when numba imports. numba is an optional dependency
(`pip install .[fast]`); without it (or with `NUMBA_DISABLE_JIT=1`) the formulation runs its numpy
version of the same fill (`COMPILED` says which). Each function also runs as Python (`.py_func`):
test/test_formulation_kernels.py checks compiled, Python and numpy fills against each other and
against the equations on replayed ticks. Written for the compiler: element loops over the
nonzero work and few temporaries (a compiled array operation allocates, which costs more than the
few hundred products a sole's block takes; what scratch a kernel needs is small and made per call).

Integer index arrays stand for the slices the callers may hold (int64, made once).
"""

from __future__ import annotations

import numpy as np


def _numba_njit():
    try:
        import numba
    except ImportError:  # the plain functions
        return None
    return numba.njit


_njit = _numba_njit()


def _jit_enabled() -> bool:
    if _njit is None:
        return False
    from numba.core import config

    return not getattr(config, "DISABLE_JIT", False)


# The kernels run compiled (numba imports, NUMBA_DISABLE_JIT unset). When they do not, the
# formulation fills the QP with its numpy version instead (controller/qp/formulation.py): these functions'
# element loops, written for the compiler, take several ms a tick as Python.
COMPILED = _jit_enabled()


def kernel(fn):
    """fn compiled by numba, cached on disk, when numba imports; fn itself otherwise. The plain
    function is `.py_func` either way."""
    compiled = fn if _njit is None else _njit(cache=True)(fn)
    if not hasattr(compiled, "py_func"):  # numba missing, or NUMBA_DISABLE_JIT
        compiled.py_func = fn
    return compiled


@kernel
def fill_cost(A, w, b, dense, diag_rows, diag_cols, gamma, H, g):
    """H[:nv, :nv], g[:nv] of (22) (Formulation.cost): the stack's rows A, weights w, objectives
    b; `dense` the rows in the product, `diag_rows` the selection rows whose columns are
    `diag_cols`. A^T W^2 A as a sum of each row's outer product over its nonzero entries: a
    task's Jacobian is zero off the joints that move its frame (the bench's stack: 368 nonzeros
    in its 39 x 41 dense rows, 4.4k products instead of a dense product's 34k)."""
    nv = A.shape[1]
    H_aa = np.zeros((nv, nv))
    g_a = np.zeros(nv)
    cols = np.empty(nv, dtype=np.int64)
    vals = np.empty(nv)
    for k in range(dense.size):
        r = dense[k]
        wr = w[r]
        work = wr * b[r]  # g = -A^T W^2 b
        n = 0
        for i in range(nv):
            x = A[r, i] * wr
            if x != 0.0:
                cols[n] = i
                vals[n] = x
                n += 1
        for p in range(n):
            i, x = cols[p], vals[p]
            g_a[i] += x * work
            for q in range(p, n):
                H_aa[i, cols[q]] += x * vals[q]
    for k in range(diag_rows.size):
        c, wd = diag_cols[k], w[diag_rows[k]]
        H_aa[c, c] += wd * wd
        g_a[c] += wd * (wd * b[diag_rows[k]])
    largest = 1.0
    for i in range(nv):
        largest = max(largest, H_aa[i, i])
    scale = 1.0 / largest
    for i in range(nv):
        for j in range(i, nv):
            H[i, j] = H[j, i] = H_aa[i, j] * scale
        H[i, i] += gamma
        g[i] = g_a[i] * -scale


@kernel
def joint_limit_bounds(qj, vj, q_min, q_max, v_max, hp, hv, lo, hi):
    """JointLimits.bounds at the joints' positions qj and speeds vj, into lo, hi."""
    k = 2.0 / (hp * hp)
    pred = vj * hp + qj
    lo[:] = np.maximum((q_min - pred) * k, (vj + v_max) * (-1.0 / hv))
    hi[:] = np.minimum((q_max - pred) * k, (-vj + v_max) * (1.0 / hv))
    lo[:] = np.minimum(lo, hi)


@kernel
def log3(R, out):
    """out = log(R), the rotation vector of the rotation matrix R (as pinocchio.log3): w =
    (R - R^T)^vee = 2 sin(theta) axis, cos(theta) = (tr R - 1) / 2, theta from both by atan2
    (accurate at 0 and at pi, where acos alone is not); below pi - 0.01, theta / (2 sin theta) w
    (Taylor expanded under 1e-4 rad); nearer pi, the axis from the symmetric part (its largest
    diagonal entry) and its sign from w."""
    c = min(max((R[0, 0] + R[1, 1] + R[2, 2] - 1.0) * 0.5, -1.0), 1.0)
    wx, wy, wz = R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]
    theta = np.arctan2(0.5 * np.sqrt(wx * wx + wy * wy + wz * wz), c)
    if theta < np.pi - 1e-2:
        t = theta / np.sin(theta) if theta > 1e-4 else 1.0 + theta * theta / 6.0
        out[0], out[1], out[2] = 0.5 * t * wx, 0.5 * t * wy, 0.5 * t * wz
        return
    i0 = 0
    if R[1, 1] > R[i0, i0]:
        i0 = 1
    if R[2, 2] > R[i0, i0]:
        i0 = 2
    i1, i2 = (i0 + 1) % 3, (i0 + 2) % 3
    d = 1.0 - c
    a0 = np.sqrt(max((R[i0, i0] - c) / d, 0.0))
    w = (wx, wy, wz)
    if w[i0] < 0.0:
        a0 = -a0
    out[i0] = theta * a0
    out[i1] = theta * (R[i0, i1] + R[i1, i0]) / (2.0 * d * a0)
    out[i2] = theta * (R[i0, i2] + R[i2, i0]) / (2.0 * d * a0)


@kernel
def frame_jacobian_drift(J_world, v, cols, c0, c1, joint_start, p, J, drift):
    """A frame's Jacobian J (6 x nv, LOCAL_WORLD_ALIGNED: pinocchio's getFrameJacobian) and its
    classical drift at zero joint acceleration (getFrameClassicalAcceleration), from pinocchio's
    joint Jacobians J_world (data.J: world frame, about the world origin) and the joint velocity
    v. The frame's supporting columns are cols[c0:c1] (increasing, a parent's before its
    child's), joint_start[i] the first column of column i's joint; p the frame's position.

    The drift from the joint Jacobians alone: a joint's world axes S_j move with the body before
    it, dS_j/dt = V_parent(j) x S_j (the spatial cross product; a joint's own motion about its own
    axes adds nothing), so the body's spatial acceleration at zero joint acceleration is
    A = sum_j V_parent(j) x (S_j v_j), V_parent(j) the sum of S_i v_i over the joints before j;
    the frame origin's classical acceleration is A_lin + A_ang x p + w x (V_lin + w x p)."""
    px, py, pz = p[0], p[1], p[2]
    J[:, :] = 0.0
    # V: the body's velocity so far (world, about the origin); Vp: before the current joint
    vx = vy = vz = wx = wy = wz = 0.0
    pvx = pvy = pvz = pwx = pwy = pwz = 0.0
    ax = ay = az = bx = by = bz = 0.0  # A's linear and angular parts
    for c in range(c0, c1):
        i = cols[c]
        if joint_start[i] == i:
            pvx, pvy, pvz, pwx, pwy, pwz = vx, vy, vz, wx, wy, wz
        sx, sy, sz = J_world[0, i], J_world[1, i], J_world[2, i]
        tx, ty, tz = J_world[3, i], J_world[4, i], J_world[5, i]
        # the frame origin's velocity v + w x p, and w
        J[0, i] = sx + (ty * pz - tz * py)
        J[1, i] = sy + (tz * px - tx * pz)
        J[2, i] = sz + (tx * py - ty * px)
        J[3, i], J[4, i], J[5, i] = tx, ty, tz
        qd = v[i]
        sx, sy, sz, tx, ty, tz = sx * qd, sy * qd, sz * qd, tx * qd, ty * qd, tz * qd
        # [pv; pw] x [s; t] = [pw x s + pv x t; pw x t]
        ax += pwy * sz - pwz * sy + pvy * tz - pvz * ty
        ay += pwz * sx - pwx * sz + pvz * tx - pvx * tz
        az += pwx * sy - pwy * sx + pvx * ty - pvy * tx
        bx += pwy * tz - pwz * ty
        by += pwz * tx - pwx * tz
        bz += pwx * ty - pwy * tx
        vx, vy, vz, wx, wy, wz = vx + sx, vy + sy, vz + sz, wx + tx, wy + ty, wz + tz
    # the origin's velocity u = V_lin + w x p; its acceleration A_lin + A_ang x p + w x u
    ux, uy, uz = vx + (wy * pz - wz * py), vy + (wz * px - wx * pz), vz + (wx * py - wy * px)
    drift[0] = ax + (by * pz - bz * py) + (wy * uz - wz * uy)
    drift[1] = ay + (bz * px - bx * pz) + (wz * ux - wx * uz)
    drift[2] = az + (bx * py - by * px) + (wx * uy - wy * ux)
    drift[3], drift[4], drift[5] = bx, by, bz


@kernel
def orientation_error(R_d, R, out):
    """out = log(R_d R^T)^v, the orientation error of (26) and (29) in world axes; NaN when R_d R^T
    is not finite (a non-finite reference stays non-finite: the tick refuses it)."""
    R_err = np.empty((3, 3))
    finite = True
    for a in range(3):
        for b in range(3):
            x = R_d[a, 0] * R[b, 0] + R_d[a, 1] * R[b, 1] + R_d[a, 2] * R[b, 2]
            R_err[a, b] = x
            finite = finite and np.isfinite(x)
    if finite:
        log3(R_err, out)
    else:
        out[:] = np.nan


@kernel
def fill_constraints(
    M,
    nle,
    v,
    Ls,
    MinvLs,
    aware,
    act,
    unact,
    tau_qp,
    J_world,
    cols,
    col_start,
    joint_start,
    R,
    p,
    p_d,
    R_d,
    gains,
    in_qp,
    pyramid,
    fz_max,
    G_T,
    rho_start,
    in_start,
    q,
    v_all,
    q_idx,
    v_idx,
    q_min,
    q_max,
    v_max,
    hp,
    hv,
    D,
    A_eq,
    b_eq,
    C_in,
    l_in,
    u_in,
    l_box,
    u_box,
    lo_j,
    hi_j,
):
    """D and (32)-(34), the soles' bounds and the joint bounds (Formulation.constraints); returns
    the equality rows in use. J_world: the joints' Jacobians (pinocchio's data.J: world frame,
    about the world origin), sole s's Jacobian and drift from it (frame_jacobian_drift, its
    columns cols[col_start[s]:col_start[s + 1]]); per sole s (in the formulation's order): R[s],
    p[s] its rotation and position (world), p_d[s], R_d[s] its anchor (the pose error
    [p_d - p; log3(R_d R^T)]), gains[s] its kp, kv (rows), in_qp[s], pyramid[s] (else the wrench
    model), fz_max[s]; G_T the soles' maps rho -> sole wrench, transposed and stacked, sole s on
    the rows rho_start[s]:rho_start[s + 1] of G_T (its columns of rho), its contact-model rows of
    C_in in_start[s]:in_start[s + 1]. q, v_all: the configuration and velocity of the joint
    limits, q_idx, v_idx: the limited joints' entries (JointLimits)."""
    nv = M.shape[0]
    nb = unact.size
    nj = act.size
    row = nb
    J = np.empty((6, nv))  # a sole's Jacobian, LOCAL_WORLD_ALIGNED
    acc = np.empty(6)  # its classical drift
    e = np.empty(6)
    J_local = np.empty((6, nv))  # and in its own axes (R^T)
    for s in range(R.shape[0]):
        c0, c1 = rho_start[s], rho_start[s + 1]
        Rs, ps = R[s], p[s]
        frame_jacobian_drift(J_world, v, cols, col_start[s], col_start[s + 1], joint_start, ps, J, acc)
        for i in range(nv):
            for a in range(3):
                J_local[a, i] = Rs[0, a] * J[0, i] + Rs[1, a] * J[1, i] + Rs[2, a] * J[2, i]
                J_local[3 + a, i] = Rs[0, a] * J[3, i] + Rs[1, a] * J[4, i] + Rs[2, a] * J[5, i]
        # D's block J^T G: rho -> generalized force (J and the wrench in the sole's axes).
        for i in range(nv):
            for c in range(c0, c1):
                x = 0.0
                for k in range(6):
                    x += J_local[k, i] * G_T[c, k]
                D[i, c] = x
        x0, x1 = nv + c0, nv + c1
        r0, r1 = in_start[s], in_start[s + 1]
        if not in_qp[s]:
            l_box[x0:x1] = 0.0
            u_box[x0:x1] = 0.0
            if pyramid[s]:
                u_in[r0] = np.inf
            else:
                u_in[r0:r1] = 0.0
            continue
        if pyramid[s]:
            l_box[x0:x1] = 0.0
            u_box[x0:x1] = np.inf
            u_in[r0] = fz_max[s]
        else:
            l_box[x0:x1] = -np.inf
            u_box[x0:x1] = np.inf
            l_box[x0 + 2] = 0.0
            u_box[x0 + 2] = fz_max[s]
            u_in[r0:r1] = 0.0
        # (29)/(34): J alpha_dot_r = Kp e - Kv J alpha - Jdot alpha (- J M^-1 L s), e = [p_d - p; log3(R_d R^T)].
        for a in range(3):
            e[a] = p_d[s, a] - ps[a]
        orientation_error(R_d[s], Rs, e[3:])
        for k in range(6):
            r = row + k
            Jv = JM = 0.0
            for i in range(nv):
                x = J[k, i]
                A_eq[r, i] = x
                Jv += x * v[i]
                JM += x * MinvLs[i]
            b_eq[r] = Jv * -gains[s, 1, k] + gains[s, 0, k] * e[k] - acc[k]
            if aware:
                b_eq[r] -= JM
        row += 6
    # Underactuation (32).
    for r in range(nb):
        u = unact[r]
        A_eq[r, :nv] = M[u]
        for c in range(D.shape[1]):
            A_eq[r, nv + c] = -D[u, c]
        b_eq[r] = -nle[u] - Ls[u] if aware else -nle[u]
    # Torque limits (33).
    for r in range(nj):
        j = act[r]
        C_in[r, :nv] = M[j]
        for c in range(D.shape[1]):
            C_in[r, nv + c] = -D[j, c]
        bias = nle[j] + Ls[j] if aware else nle[j]
        l_in[r] = -tau_qp[r] - bias
        u_in[r] = tau_qp[r] - bias
    # Joint range and speed limits as bounds on the joint accelerations.
    joint_limit_bounds(q[q_idx], v_all[v_idx], q_min, q_max, v_max, hp, hv, lo_j, hi_j)
    for r in range(nj):
        l_box[act[r]] = lo_j[r]
        u_box[act[r]] = hi_j[r]
    return row


@kernel
def fill_force_regularisation(D, unact, gamma, H, nv):
    """H[nv:, nv:] = gamma P, P = I - D_B^T (D_B D_B^T)^-1 D_B the projector onto the null space
    of D_B (Formulation.regularise_forces): with D_B D_B^T = L L^T (Cholesky, n_b x n_b) and
    Y = L^-1 D_B, P = I - Y^T Y. H: (nx, nx). Element loops: n_b is 6 and D_B has a few dozen
    columns, where a compiled loop takes well under a microsecond and an array operation's
    allocation more."""
    nb = unact.size
    nr = D.shape[1]
    L = np.zeros((nb, nb))
    Y = np.empty((nb, nr))
    for i in range(nb):
        for c in range(nr):
            Y[i, c] = D[unact[i], c]
    for i in range(nb):
        for j in range(i + 1):
            s = 0.0
            for c in range(nr):
                s += D[unact[i], c] * D[unact[j], c]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            if j < i:
                L[i, j] = s / L[j, j]
            elif s > 0.0:
                L[i, i] = np.sqrt(s)
            else:
                raise ValueError("D_B D_B^T is not positive definite: the soles' maps do not span the base wrenches")
        for k in range(i):
            for c in range(nr):
                Y[i, c] -= L[i, k] * Y[k, c]
        for c in range(nr):
            Y[i, c] /= L[i, i]
    for a in range(nr):
        for b in range(a, nr):
            s = 0.0
            for k in range(nb):
                s += Y[k, a] * Y[k, b]
            H[nv + a, nv + b] = H[nv + b, nv + a] = s * -gamma
        H[nv + a, nv + a] += gamma


@kernel
def fill_frame_tasks(
    J_world, v, cols, col_start, joint_start, R, p, p_d, R_d, active, task_idx, lin_row, ang_row, A, error, drift
):
    """The frame tasks' rows (TaskStack.objective), task k of the stack's frame tasks where
    active[task_idx[k]] (the stack's per-task activity): its Jacobian and classical drift
    (frame_jacobian_drift, its columns cols[col_start[k]:col_start[k + 1]]) and error, the
    position rows from lin_row[k] (p_d - p), the orientation rows from ang_row[k]
    (orientation_error), a row start < 0 for a half the task does not have. R[k], p[k] the
    frame's pose (world: tuples of the views of pinocchio's data.oMf, read in place), p_d[k],
    R_d[k] its reference's; v the joint velocity."""
    J = np.empty((6, A.shape[1]))
    d = np.empty(6)
    for k in range(task_idx.size):
        if active[task_idx[k]] == 0.0:
            continue
        frame_jacobian_drift(J_world, v, cols, col_start[k], col_start[k + 1], joint_start, p[k], J, d)
        lr, ar = lin_row[k], ang_row[k]
        if lr >= 0:
            A[lr : lr + 3, :] = J[:3]
            drift[lr : lr + 3] = d[:3]
            for a in range(3):
                error[lr + a] = p_d[k, a] - p[k][a]
        if ar >= 0:
            A[ar : ar + 3, :] = J[3:]
            drift[ar : ar + 3] = d[3:]
            orientation_error(R_d[k], R[k], error[ar : ar + 3])


@kernel
def independent_rows(A, b, r0, r1, nv, tol, removed):
    """The equality rows r0:r1 of A (J on their first nv columns, zero on the others), b: where some
    are dependent, cut to an independent subset that states the same constraint, written from r0
    on; returns the rows then in use. Nothing is written when every row is independent.

    Rank revealing: a pivoted Cholesky factorisation G = L L^T of the Gram matrix G = J J^T, each
    step taking the row farthest from the span of those taken (its distance, the square root of
    the pivot); it stops at the first row within `tol` of that span. The rows left out (their
    indices from r0, increasing, in `removed`; -1 after them) are then combinations of those kept
    (to within tol), and J alpha_dot = b holds only for b in range(J) = range(L): b is replaced by
    its least-squares projection on that range, b' = L (L^T L)^-1 L^T b (the constraint in the range
    of the contact Jacobian: consistent, whichever rows the pivoting keeps), and the kept rows keep
    theirs of b'. Element loops over each row's nonzero columns: at most 12 rows, a few dozen
    columns."""
    k = r1 - r0
    removed[:] = -1
    if k == 0:
        return 0
    # G over each row's nonzero columns (a sole's row is zero off the joints that support it)
    nz = np.empty((k, nv), dtype=np.int64)
    count = np.zeros(k, dtype=np.int64)
    for i in range(k):
        for c in range(nv):
            if A[r0 + i, c] != 0.0:
                nz[i, count[i]] = c
                count[i] += 1
    G = np.empty((k, k))
    for i in range(k):
        for j in range(i + 1):
            s = 0.0
            for n in range(count[i]):
                c = nz[i, n]
                s += A[r0 + i, c] * A[r0 + j, c]
            G[i, j] = G[j, i] = s
    perm = np.arange(k)
    d = np.empty(k)  # each row's squared distance from the span of the rows taken
    for i in range(k):
        d[i] = G[i, i]
    L = np.zeros((k, k))  # L[i, m]: row i's component along the m-th row taken
    rank = k
    for m in range(k):
        best = m
        for i in range(m + 1, k):
            if d[perm[i]] > d[perm[best]]:
                best = i
        if d[perm[best]] <= tol * tol:
            rank = m
            break
        perm[m], perm[best] = perm[best], perm[m]
        p = perm[m]
        L[p, m] = np.sqrt(d[p])
        for i in range(m + 1, k):
            q = perm[i]
            s = G[q, p]
            for n in range(m):
                s -= L[q, n] * L[p, n]
            L[q, m] = s / L[p, m]
            d[q] -= L[q, m] * L[q, m]
    if rank == k:
        return k
    keep = np.sort(perm[:rank])
    out = np.sort(perm[rank:])
    removed[: k - rank] = out
    # z = (L^T L)^-1 L^T b: N = L^T L = C C^T (Cholesky), C w = L^T b, C^T z = w
    N = np.zeros((rank, rank))
    z = np.zeros(rank)
    for a in range(rank):
        for c in range(k):
            z[a] += L[c, a] * b[r0 + c]
        for e in range(a + 1):
            s = 0.0
            for c in range(k):
                s += L[c, a] * L[c, e]
            N[a, e] = s
    C = np.zeros((rank, rank))
    for a in range(rank):
        for e in range(a + 1):
            s = N[a, e]
            for n in range(e):
                s -= C[a, n] * C[e, n]
            C[a, e] = np.sqrt(s) if a == e else s / C[e, e]
    for a in range(rank):
        s = z[a]
        for n in range(a):
            s -= C[a, n] * z[n]
        z[a] = s / C[a, a]
    for a in range(rank - 1, -1, -1):
        s = z[a]
        for n in range(a + 1, rank):
            s -= C[n, a] * z[n]
        z[a] = s / C[a, a]
    bk = np.empty(rank)  # b' on the kept rows
    for n in range(rank):
        s = 0.0
        for a in range(rank):
            s += L[keep[n], a] * z[a]
        bk[n] = s
    for n in range(rank):  # keep is increasing: each row moves up or stays
        i = keep[n]
        if i != n:
            A[r0 + n, :] = A[r0 + i, :]
        b[r0 + n] = bk[n]
    return rank
