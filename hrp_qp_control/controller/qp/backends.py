"""The optional QP backends behind `qp.solver` (controller/qp/solver.py has the interface and the
multipliers' convention): DAQP and Goldfarb-Idnani (quadprog), dual active-set methods, and PIQP,
a proximal interior-point method. Each package is an extra of setup.py (`make venv` installs
them); a missing one is a one-line ConfigError when the controller is built.

The active-set methods need a positive definite Hessian, and ours is only semidefinite: the
contact forces' regularisation gamma P leaves out the net wrench on the base (formulation.py), a
direction the equalities (32) fix. They are handed H + c A^T A and g - c A^T b instead, which
equals the cost plus c/2 ||A x - b||^2 minus a constant: the same function wherever A x = b, so
the same minimiser and multipliers, and positive definite because H is on A's null space. c
scales A^T A's largest diagonal entry to the cost's largest curvature (1: formulation.cost
normalises it).
"""

from __future__ import annotations

import importlib
from typing import Any

import numpy as np

from hrp_qp_control.robot.description import ConfigError
from .kernels import kernel
from .problem import QPProblem
from .solver import QPSettings, QPSolver


def _require(module: str, solver: str):
    try:
        return importlib.import_module(module)
    except ImportError:
        raise ConfigError(
            f"qp.solver: '{solver}' needs the Python package '{module}' (pip install {module}, or make venv)"
        ) from None


@kernel
def augment_cost(H, g, A, b, H_out, g_out):
    """H_out = H + c A^T A, g_out = g - c A^T b (the module docstring), over A's nonzero entries."""
    m, n = A.shape
    diag = 1.0
    for j in range(n):
        s = 0.0
        for i in range(m):
            s += A[i, j] * A[i, j]
        diag = max(diag, s)
    c = 1.0 / diag
    H_out[:, :] = H
    g_out[:] = g
    for i in range(m):
        for j in range(n):
            a = c * A[i, j]
            if a != 0.0:
                g_out[j] -= a * b[i]
                for k in range(n):
                    H_out[j, k] += a * A[i, k]


def augmented_cost(p: QPProblem, H_out: np.ndarray | None = None, g_out: np.ndarray | None = None):
    """(H + c A^T A, g - c A^T b): the module docstring's positive definite form of the cost, into
    H_out and g_out when given."""
    if not p.A.shape[0]:
        return p.H, p.g
    H_out = np.empty_like(p.H) if H_out is None else H_out
    g_out = np.empty_like(p.g) if g_out is None else g_out
    augment_cost(p.H, p.g, np.ascontiguousarray(p.A), p.b, H_out, g_out)
    return H_out, g_out


class DAQP(QPSolver):
    """DAQP (Arnstroem et al. 2022): dual active set on the Cholesky factor of H, one workspace per
    equality count, warm-started from its previous working set."""

    name = "daqp"

    def __init__(self, n: int, n_in: int, settings: QPSettings):
        super().__init__(n, n_in, settings)
        self._daqp = _require("daqp", self.name)
        self._models: dict[int, tuple] = {}  # n_eq -> (its model, its stacked rows and bounds, cold sense)
        self._last_n_eq: int | None = None  # the equality count of the last solve: its working set is warm
        self._H, self._g = np.zeros((n, n)), np.zeros(n)
        self.iteration_cap = settings.active_set_max_iter
        # compiled (or loaded from numba's cache) here, not in the first tick (14 ms of CPU time)
        augment_cost(self._H, self._g, np.zeros((1, n)), np.zeros(1), np.zeros((n, n)), np.zeros(n))

    def _solve(self, p: QPProblem) -> tuple[str, np.ndarray]:
        n, n_eq, n_in = self.n, p.A.shape[0], self.n_in
        H, g = augmented_cost(p, self._H, self._g)
        entry = self._models.get(n_eq)
        if entry is None:  # its arrays: the equality rows above C's, the bounds of x first
            m = n_eq + n_in
            sense = np.zeros(n + m, dtype=np.int32)
            sense[n : n + n_eq] = 5  # equality rows
            entry = (None, np.zeros((m, n)), np.zeros(n + m), np.zeros(n + m), sense)
        model, rows, upper, lower, sense = entry
        rows[:n_eq], rows[n_eq:] = p.A, p.C
        upper[:n], upper[n : n + n_eq], upper[n + n_eq :] = p.u_box, p.b, p.u
        lower[:n], lower[n : n + n_eq], lower[n + n_eq :] = p.l_box, p.b, p.l
        if model is None:
            model = self._daqp.Model()
            self._models[n_eq] = (model, rows, upper, lower, sense)
            model.setup(H, g, rows, upper, lower, sense)
            model.settings = {
                "primal_tol": self.settings.eps_abs,
                "iter_limit": self.settings.active_set_max_iter,
                "eps_prox": 0.0,
            }
        elif n_eq == self._last_n_eq:  # the working set of its previous solve is kept (no sense given)
            model.update(H=H, f=g, A=rows, bupper=upper, blower=lower)
        else:  # back to an equality count after others: its old working set is cold (a stale one
            # made NaN solutions at lifting_feet's touch-downs), so none
            model.update(H=H, f=g, A=rows, bupper=upper, blower=lower, sense=sense)
        self._last_n_eq = n_eq
        x, _, flag, info = model.solve()
        x = np.asarray(x)
        if flag > 0 and not np.isfinite(x).all():  # a numerical breakdown of the warm start: once cold
            model.update(H=H, f=g, A=rows, bupper=upper, blower=lower, sense=sense)
            x, _, flag, info = model.solve()
            x = np.asarray(x)
        lam = np.asarray(info["lam"])
        self.z_box[:], self.y, self.z[:] = lam[:n], lam[n : n + n_eq], lam[n + n_eq :]
        self.iterations, self.outer_iterations = int(info["iterations"]), 1
        return _DAQP_STATUS.get(int(flag), f"exitflag {flag}"), x

    def cold_start(self) -> None:
        self._last_n_eq = None

    def _forget(self, n_eq: int) -> None:
        self._models.pop(n_eq, None)
        self._last_n_eq = None


_DAQP_STATUS = {1: "solved", 2: "solved", -1: "primal_infeasible", -2: "cycling", -3: "unbounded", -4: "max_iter"}


class GoldfarbIdnani(QPSolver):
    """Goldfarb and Idnani's dual method (1983), the peers' eiquadprog algorithm, through PyPI's
    quadprog: one-sided rows C^T x >= b after its equality rows, so each finite bound is a row, and
    a variable whose bounds are equal (a released sole's forces, bounded to [0, 0]) an equality
    row; rows on such variables alone (that sole's contact-model rows) are constants, checked and
    left out. The method needs linearly independent active rows: with those rows in, as two
    opposite inequalities or beside the fixed variables' rows, it called feasible QPs
    inconsistent (the recorded lifting_feet ticks). Cold every tick (its Python binding takes no
    starting set)."""

    name = "quadprog"

    def __init__(self, n: int, n_in: int, settings: QPSettings):
        super().__init__(n, n_in, settings)
        self._quadprog = _require("quadprog", self.name)

    def _solve(self, p: QPProblem) -> tuple[str, np.ndarray]:
        n_eq, eye = p.A.shape[0], np.eye(self.n)
        H, g = augmented_cost(p)
        fixed, fixed_box = p.l == p.u, p.l_box == p.u_box
        constant = ~(p.C[:, ~fixed_box] != 0.0).any(axis=1)  # rows on fixed variables alone
        if constant.any():
            value = p.C[constant][:, fixed_box] @ p.l_box[fixed_box]
            tol = self.settings.eps_abs
            if np.any(value < p.l[constant] - tol) or np.any(value > p.u[constant] + tol):
                self.iterations = self.outer_iterations = 0
                return "primal_infeasible", self.x
        fixed &= ~constant
        lo, hi = np.isfinite(p.l) & ~fixed & ~constant, np.isfinite(p.u) & ~fixed & ~constant
        blo, bhi = np.isfinite(p.l_box) & ~fixed_box, np.isfinite(p.u_box) & ~fixed_box
        parts = [
            (p.A, p.b, None, None, 1.0),  # (rows, rhs, into z or z_box, which, sign of the multiplier)
            (p.C[fixed], p.l[fixed], self.z, fixed, -1.0),
            (eye[fixed_box], p.l_box[fixed_box], self.z_box, fixed_box, -1.0),
            (p.C[lo], p.l[lo], self.z, lo, -1.0),
            (-p.C[hi], -p.u[hi], self.z, hi, 1.0),
            (eye[blo], p.l_box[blo], self.z_box, blo, -1.0),
            (-eye[bhi], -p.u_box[bhi], self.z_box, bhi, 1.0),
        ]
        meq = n_eq + int(fixed.sum() + fixed_box.sum())
        rows = np.vstack([r for r, *_ in parts])
        rhs = np.concatenate([b for _, b, *_ in parts])
        try:
            x, _, _, _, lam, _ = self._quadprog.solve_qp(H, -g, rows.T, rhs, meq)
        except ValueError as e:
            if "inconsistent" in str(e):  # its infeasibility answer
                self.iterations = self.outer_iterations = 0
                return "primal_infeasible", self.x
            raise
        self.z[:] = 0.0
        self.z_box[:] = 0.0
        k = 0
        for r, _, into, which, sign in parts:
            m = lam[k : k + r.shape[0]]
            if into is None:
                self.y = -m
            else:
                into[which] += sign * m
            k += r.shape[0]
        self.iterations, self.outer_iterations = int((lam[meq:] > 0).sum()), 1  # its count is not returned
        return "solved", x


class PIQP(QPSolver):
    """PIQP (Schwan et al. 2023), a proximal interior-point method, dense: one solver per equality
    count, set up once and updated (an interior-point method is not warm-started by a solution)."""

    name = "piqp"

    def __init__(self, n: int, n_in: int, settings: QPSettings):
        super().__init__(n, n_in, settings)
        self._piqp = piqp = _require("piqp", self.name)
        self.iteration_cap = piqp.DenseSolver().settings.max_iter  # its own default
        self._solvers: dict[int, Any] = {}  # n_eq -> its piqp.DenseSolver
        self._status = {
            piqp.PIQP_SOLVED: "solved",
            piqp.PIQP_PRIMAL_INFEASIBLE: "primal_infeasible",
            piqp.PIQP_MAX_ITER_REACHED: "max_iter",
        }

    def _solve(self, p: QPProblem) -> tuple[str, np.ndarray]:
        n_eq, piqp = p.A.shape[0], self._piqp
        solver = self._solvers.get(n_eq)
        if solver is None:
            solver = self._solvers[n_eq] = piqp.DenseSolver()
            solver.settings.eps_abs = self.settings.eps_abs
            solver.settings.eps_rel = self.settings.eps_rel
            solver.settings.verbose = False
            solver.setup(*p)
        else:
            solver.update(*p)
        status = solver.solve()
        r = solver.result
        self.y = np.asarray(r.y)
        self.z[:] = np.asarray(r.z_u) - np.asarray(r.z_l)
        self.z_box[:] = np.asarray(r.z_bu) - np.asarray(r.z_bl)
        self.iterations, self.outer_iterations = int(r.info.iter), 1
        return self._status.get(status, str(status).rsplit(".", 1)[-1].lower().removeprefix("piqp_")), np.asarray(r.x)

    def _forget(self, n_eq: int) -> None:
        self._solvers.pop(n_eq, None)


BACKENDS: dict[str, type[QPSolver]] = {"daqp": DAQP, "quadprog": GoldfarbIdnani, "piqp": PIQP}
