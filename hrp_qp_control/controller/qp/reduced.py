"""The reduced QP: the equality rows (32), (34) eliminated, an inequality-only QP solved by any
backend (`qp.eliminate_equalities`).

With the equality rows A x = b split by columns into basic ones B (as many as rows, A_B
invertible) and the others N,

    x_B = A_B^-1 (b - A_N x_N) = x0_B + Z_B x_N,

and the QP over x_N alone (Z = [Z_B; I], x0 = [x0_B; 0]):

    min 1/2 x_N^T (Z^T H Z) x_N + (Z^T (H x0 + g))^T x_N
    s.t.  l - C x0 <= C Z x_N <= u - C x0,   l_box,B - x0_B <= Z_B x_N <= u_box,B - x0_B,
          l_box,N <= x_N <= u_box,N

(the basic variables' bounds become rows). Z^T H Z is positive definite where H is on A's null
space, as ours is (the active-set backends need no augmented cost here). The basic columns are
chosen by a QR factorisation of A with column pivoting when a contact set (the rows' nonzero
pattern) is first solved, after a failure, and when the eliminated rows stop holding (a basis
gone singular), then kept: the warm start stays one of the same rows. The full problem's solution
and multipliers are recovered: x from x_N; z, z_box from the rows they came from; y from the
basic columns' stationarity, y = -A_B^-T (H x + g + C^T z + z_box)_B (the other columns' holds
by the reduced QP's own).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from .kernels import kernel
from .problem import QPProblem
from .solver import QPSettings, QPSolver


@kernel
def reduce_qp(H, g, A, b, C, l, u, lb, ub, B, N, H_r, g_r, C_r, l_r, u_r, lb_r, ub_r, x0_B, Z_B):
    """The reduced QP's arrays (the module docstring) into the outputs; x0_B, Z_B kept for `expand`."""
    r, nN, n_in = B.size, N.size, C.shape[0]
    A_B = np.empty((r, r))
    rhs = np.empty((r, nN + 1))
    for i in range(r):
        for j in range(r):
            A_B[i, j] = A[i, B[j]]
        rhs[i, 0] = b[i]
        for j in range(nN):
            rhs[i, j + 1] = -A[i, N[j]]
    sol = np.linalg.solve(A_B, rhs)
    x0_B[:] = sol[:, 0]
    Z_B[:, :] = sol[:, 1:]
    H_BB = np.empty((r, r))
    H_BN = np.empty((r, nN))
    for i in range(r):
        for j in range(r):
            H_BB[i, j] = H[B[i], B[j]]
        for j in range(nN):
            H_BN[i, j] = H[B[i], N[j]]
    T = H_BB @ Z_B + H_BN  # (H Z)_B
    HZ_N = H_BN.T @ Z_B  # (H Z)_N without H_NN
    ZtT = Z_B.T @ T
    hx0_B = H_BB @ x0_B
    hx0_N = H_BN.T @ x0_B
    for i in range(nN):
        for j in range(nN):
            H_r[i, j] = H[N[i], N[j]] + HZ_N[i, j] + ZtT[i, j]
    gB = np.empty(r)
    for i in range(r):
        gB[i] = g[B[i]] + hx0_B[i]
    zg = Z_B.T @ gB
    for i in range(nN):
        g_r[i] = g[N[i]] + hx0_N[i] + zg[i]
        lb_r[i] = lb[N[i]]
        ub_r[i] = ub[N[i]]
    C_B = np.empty((n_in, r))
    for i in range(n_in):
        for j in range(r):
            C_B[i, j] = C[i, B[j]]
    CZ = C_B @ Z_B
    Cx0 = C_B @ x0_B
    for i in range(n_in):
        for j in range(nN):
            C_r[i, j] = C[i, N[j]] + CZ[i, j]
        l_r[i] = l[i] - Cx0[i]
        u_r[i] = u[i] - Cx0[i]
    for i in range(r):
        for j in range(nN):
            C_r[n_in + i, j] = Z_B[i, j]
        l_r[n_in + i] = lb[B[i]] - x0_B[i]
        u_r[n_in + i] = ub[B[i]] - x0_B[i]


class _Shape:
    """The reduced QP's arrays and basis for one equality count."""

    def __init__(self, p: QPProblem, B: np.ndarray, N: np.ndarray, solver: QPSolver):
        r, nN, n_in = B.size, N.size, p.C.shape[0]
        self.B, self.N, self.solver = B, N, solver
        self.H, self.g = np.zeros((nN, nN)), np.zeros(nN)
        self.C, self.l, self.u = np.zeros((n_in + r, nN)), np.zeros(n_in + r), np.zeros(n_in + r)
        self.lb, self.ub = np.zeros(nN), np.zeros(nN)
        self.x0_B, self.Z_B = np.zeros(r), np.zeros((r, nN))
        self.problem = QPProblem(
            self.H, self.g, np.zeros((0, nN)), np.zeros(0), self.C, self.l, self.u, self.lb, self.ub
        )


def pattern(A: np.ndarray) -> bytes:
    """Which contact set A's rows are: the columns each sparse row touches (a sole's rows (34): the
    base's and its leg's), entries beyond 1e-8 of the row's largest; the dense rows (the mass
    matrix's of (32), whose rounding, 1e-19 to 1e-16, and small couplings come and go from tick to
    tick) as dense."""
    a = np.abs(A)
    nz = a > 1e-8 * a.max(axis=1, keepdims=True)
    nz[nz.sum(axis=1) > A.shape[1] // 2] = True
    return nz.tobytes()


def basis(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(basic columns, the others) of A: the first rows-many pivots of its QR with column pivoting.

    Raises:
        ValueError: A's rows are dependent.
    """
    R, piv = scipy.linalg.qr(A, pivoting=True, mode="r")
    r = A.shape[0]
    d = np.abs(np.diag(R))
    if r and d[-1] <= 1e-10 * d[0]:
        raise ValueError(f"the {r} equality rows are dependent (QR pivot ratio {d[-1] / d[0]:.1e})")
    return np.sort(piv[:r]).astype(np.int64), np.sort(piv[r:]).astype(np.int64)


class Reduced(QPSolver):
    """A backend (`inner`, a QPSolver factory of (n, n_in, settings)) on the reduced QP."""

    def __init__(self, n: int, n_in: int, settings: QPSettings, inner):
        self._pending: tuple | None = None  # before the base's y is set (the property's setter)
        super().__init__(n, n_in, settings)
        self._inner = inner
        self._shapes: dict[tuple[int, bytes], _Shape] = {}  # (rows, their nonzero pattern) -> its arrays
        self._last_key: tuple[int, bytes] | None = None
        self.name = f"{settings.solver}_reduced"
        caps = inner(1, 0, settings)
        self.iteration_cap, self.outer_cap = caps.iteration_cap, caps.outer_cap
        self._warm_up()

    @staticmethod
    def _warm_up() -> None:
        """reduce_qp compiled (or loaded from numba's cache) here, not in the first tick (28 ms
        of CPU time), on a QP of one equality row over two variables."""
        z = np.zeros
        p = QPProblem(np.eye(2), z(2), np.ones((1, 2)), z(1), np.ones((1, 2)), z(1), z(1), z(2), z(2))
        B, N = np.array([0]), np.array([1])
        reduce_qp(*p, B, N, z((1, 1)), z(1), z((2, 1)), z(2), z(2), z(1), z(1), z(1), z((1, 1)))

    def _solve(self, p: QPProblem) -> tuple[str, np.ndarray]:
        n_eq = p.A.shape[0]
        if not n_eq:  # nothing to eliminate: the inner backend on the problem itself
            return self._direct(p)
        key = (n_eq, pattern(p.A))  # which soles are in contact
        s = self._shapes.get(key)
        if s is not None and key != self._last_key:  # back to a contact set: its warm start is stale
            s.solver.cold_start()
        self._last_key = key
        if s is not None:
            # the eliminated rows hold to rounding unless the kept basis has become singular (a leg
            # stretched straight): then a new basis for this contact set, and the tick solved again
            try:
                status, x = self._reduced_solve(p, s)
                if status != "solved" or np.abs(p.A @ x - p.b).max() <= self._eq_tol(p):
                    return status, x
            except np.linalg.LinAlgError:
                pass
        return self._reduced_solve(p, self._new_shape(key, p))

    def _eq_tol(self, p: QPProblem) -> float:
        return self.settings.eps_abs * (1.0 + float(np.abs(p.b).max()))

    def _new_shape(self, key, p: QPProblem) -> _Shape:
        B, N = basis(p.A)
        s = self._shapes[key] = _Shape(p, B, N, self._inner(N.size, p.C.shape[0] + B.size, self.settings))
        return s

    def _reduced_solve(self, p: QPProblem, s: _Shape) -> tuple[str, np.ndarray]:
        reduce_qp(*p, s.B, s.N, s.H, s.g, s.C, s.l, s.u, s.lb, s.ub, s.x0_B, s.Z_B)
        inner = s.solver
        inner.solve(s.problem)
        self.iterations, self.outer_iterations = inner.iterations, inner.outer_iterations
        status = inner.status
        w = inner.x
        x = np.empty(self.n)
        x[s.N] = w
        x[s.B] = s.x0_B + s.Z_B @ w
        n_in = self.n_in
        self.z[:] = inner.z[:n_in]
        self.z_box[s.N] = inner.z_box
        self.z_box[s.B] = inner.z[n_in:]
        self._pending = (p, x, s.B)  # y when read (the controller reads none)
        return status, x

    @property
    def y(self) -> np.ndarray:
        """The equality rows' multipliers, from the basic columns' stationarity (the module docstring)."""
        if self._pending is not None:
            p, x, B = self._pending
            grad = p.H @ x + p.g + p.C.T @ self.z + self.z_box
            self._y = -np.linalg.solve(p.A[:, B].T, grad[B])
            self._pending = None
        return self._y

    @y.setter
    def y(self, value: np.ndarray) -> None:
        self._y, self._pending = value, None

    def _direct(self, p: QPProblem) -> tuple[str, np.ndarray]:
        shape = self._shapes.get((0, b""))
        if shape is None:
            B, N = np.zeros(0, dtype=np.int64), np.arange(self.n, dtype=np.int64)
            shape = self._shapes[(0, b"")] = _Shape(p, B, N, self._inner(self.n, self.n_in, self.settings))
        inner = shape.solver
        if self._last_key != (0, b""):
            inner.cold_start()
        self._last_key = (0, b"")
        inner.solve(p)
        self.iterations, self.outer_iterations = inner.iterations, inner.outer_iterations
        self.y, self.z[:], self.z_box[:] = inner.y, inner.z, inner.z_box
        return inner.status, inner.x.copy()

    def _forget(self, n_eq: int) -> None:
        for key in [k for k in self._shapes if k[0] == n_eq]:
            del self._shapes[key]
