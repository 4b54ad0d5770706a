"""The QP of eq. (22) handed to a solver: the common interface and proxsuite's dense ProxQP.

    min_x 1/2 x^T H x + g^T x   s.t.  A x = b,  l <= C x <= u,  l_box <= x <= u_box

Every backend (`qp.solver`: SOLVERS) answers the same way: `solve(problem)` True with `x` the
solution, `status` (solved, primal_infeasible, max_iter: its iteration cap, error: ..., or the
backend's own word), the iteration count, the
solve's wall time, and the multipliers in one convention,

    H x + g + A^T y + C^T z + z_box = 0,   z, z_box > 0 at an upper bound, < 0 at a lower one,

from which the bench measures every solver's residuals the same way. Each keeps its own warm start
(its previous solution or working set) per equality count, dropped after a failure. The others
are in controller/qp/backends.py, each an optional extra: asking for one whose package is missing
is a one-line ConfigError.

proxsuite: one solver object per equality count (the count changes only when the contact set
does), `update`d every tick and warm-started from its previous result. It has no time limit: a
solve is bounded by its iteration caps, outer (`max_iter`, multiplier updates) and inner
(`max_iter_in`, Newton steps per outer one), at most max_iter * (max_iter_in + 1) counted steps.
Its primal infeasibility test runs at every Newton step but does not catch every infeasible QP
(the benchmark's "no joint may move" episode ran to the outer cap on 11 of its 20 ticks with the
pyramid model), and the caps bound counts, not time (docs/safety.md, "Bounded solve").
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from proxsuite import proxqp

from hrp_qp_control.params.controller import CONTROLLER_PARAMS, SOLVERS
from hrp_qp_control.params.schema import FROM_SCHEMA
from hrp_qp_control.robot.description import ConfigError
from .problem import QPProblem

_PROXQP_STATUS = {  # in the backends' common words (QPSolver.status)
    proxqp.QPSolverOutput.PROXQP_SOLVED: "solved",
    proxqp.QPSolverOutput.PROXQP_PRIMAL_INFEASIBLE: "primal_infeasible",
    proxqp.QPSolverOutput.PROXQP_MAX_ITER_REACHED: "max_iter",
}


@dataclass
@CONTROLLER_PARAMS.fill("qp.", exclude=("qp.regularization",))
class QPSettings:
    """The `qp.*` parameters (params/controller.py: their definitions) but qp.regularization."""

    solver: str = FROM_SCHEMA  # one of SOLVERS
    eliminate_equalities: bool = FROM_SCHEMA  # the reduced QP (controller/qp/reduced.py)
    eps_abs: float = FROM_SCHEMA
    eps_rel: float = FROM_SCHEMA
    max_iter: int = FROM_SCHEMA  # proxsuite: outer iterations; the others: their own cap
    max_iter_in: int = FROM_SCHEMA  # proxsuite: inner (Newton) iterations per outer one
    active_set_max_iter: int = FROM_SCHEMA  # daqp: working-set changes per solve
    # proxsuite's default 1e-4 called feasible wrench-model QPs infeasible (checked with HiGHS),
    # and so did 1e-6 in 7 ticks of the wrench model's extreme-task test once gamma was defined
    # on the normalised cost (the first one checked: solved cold, feasible for HiGHS); 1e-7: none
    eps_primal_inf: float = FROM_SCHEMA
    max_task_acceleration: float = FROM_SCHEMA  # |task objective| beyond it fails the tick


class QPSolver:
    """One backend's solves of the tick's QP; subclasses implement `_solve` (and `_forget`)."""

    name = ""

    def __init__(self, n: int, n_in: int, settings: QPSettings):
        # what bounds a solve's work: `iterations` and `outer_iterations` never exceed these
        # (None: the method's own finite bound, no cap of ours)
        self.iteration_cap: int | None = None
        self.outer_cap = 1
        self.n, self.n_in = n, n_in
        self.settings = settings
        self.x = np.zeros(n)
        self.y = np.zeros(0)  # the equality rows' multipliers (the module docstring's convention)
        self.z = np.zeros(n_in)
        self.z_box = np.zeros(n)
        self.status = "not run"
        self.iterations = 0  # the backend's own count (proxsuite: inner Newton steps, all outer ones)
        self.outer_iterations = 0  # proxsuite's outer ones; the others report 1 per solve
        self.solve_time_s = 0.0
        self.problem: QPProblem | None = None  # the last solve's (the caller's arrays: valid until refilled)

    def refuse(self, status: str) -> bool:
        """Fail this tick without solving (the caller found its data beyond what is solvable)."""
        self.status, self.iterations, self.outer_iterations, self.solve_time_s = status, 0, 0, 0.0
        return False

    def solve(self, problem: QPProblem) -> bool:
        """Solve; True when the backend reports a solution within tolerance (x then holds it)."""
        self.problem = problem
        t0 = time.perf_counter()
        try:
            status, x = self._solve(problem)
        except (RuntimeError, ValueError) as e:  # non-finite or mis-shaped data the backend rejects
            self.solve_time_s = time.perf_counter() - t0
            self.status = f"error: {e}"
            self.iterations = self.outer_iterations = 0
            self._forget(problem.A.shape[0])
            return False
        self.solve_time_s = time.perf_counter() - t0
        ok = status == "solved" and math.isfinite(x @ x)  # x @ x: NaN or inf if any entry is
        self.status = status if status != "solved" or ok else "non-finite solution"
        if ok:
            self.x[:] = x
        else:
            self._forget(problem.A.shape[0])  # start the next solve of this shape from scratch
        return ok

    def working_set(self) -> np.ndarray:
        """The last solve's active inequalities and bounds: (n_in + n,) int8, +1 at the upper
        bound, -1 at the lower, 0 free (from the multipliers' signs)."""
        z = np.concatenate([self.z, self.z_box])
        return np.sign(z).astype(np.int8)

    def _solve(self, p: QPProblem) -> tuple[str, np.ndarray]:
        """(status, x) of one solve, the multipliers and iteration counts set."""
        raise NotImplementedError

    def _forget(self, n_eq: int) -> None:
        """Drop the warm start of this equality count."""

    def cold_start(self) -> None:
        """Start the next solve without the previous one's warm start (the caller's problem has
        changed beyond what a warm start is for)."""


class ProxQP(QPSolver):
    """proxsuite's dense ProxQP (`backend`: its dense factorisation, PrimalDualLDLT by default)."""

    name = "proxsuite"

    def __init__(self, n: int, n_in: int, settings: QPSettings, backend: str = "PrimalDualLDLT"):
        super().__init__(n, n_in, settings)
        self._backend = getattr(proxqp.dense.DenseBackend, backend)
        self.iteration_cap = settings.max_iter * (settings.max_iter_in + 1)  # the module docstring
        self.outer_cap = settings.max_iter
        self._solvers: dict[int, proxqp.dense.QP] = {}
        self._initialised: set[int] = set()

    def _solver(self, n_eq: int) -> proxqp.dense.QP:
        qp = self._solvers.get(n_eq)
        if qp is None:
            qp = proxqp.dense.QP(self.n, n_eq, self.n_in, True, proxqp.dense.HessianType.Dense, self._backend)
            s = self.settings
            qp.settings.eps_abs = s.eps_abs
            qp.settings.eps_rel = s.eps_rel
            qp.settings.max_iter = s.max_iter
            qp.settings.max_iter_in = s.max_iter_in
            qp.settings.frequence_infeasibility_check = 1
            qp.settings.eps_primal_inf = s.eps_primal_inf
            qp.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            qp.settings.verbose = False
            self._solvers[n_eq] = qp
        return qp

    def _solve(self, p: QPProblem) -> tuple[str, np.ndarray]:
        n_eq = p.A.shape[0]
        qp = self._solver(n_eq)
        if n_eq in self._initialised:
            qp.update(*p, update_preconditioner=False)
            qp.solve()
        else:  # a first solve, or the one after a failure: from the equality-constrained guess,
            # not from the failed iterates (which made recovering solves 8-10x longer)
            qp.settings.initial_guess = proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
            qp.init(*p)
            qp.solve()
            qp.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            self._initialised.add(n_eq)
        r = qp.results
        self.iterations, self.outer_iterations = int(r.info.iter), int(r.info.iter_ext)
        self.y, self.z[:], self.z_box[:] = r.y, r.z[: self.n_in], r.z[self.n_in :]
        status = r.info.status
        return _PROXQP_STATUS.get(status, str(status).rsplit(".", 1)[-1].lower()), r.x

    def _forget(self, n_eq: int) -> None:
        self._initialised.discard(n_eq)

    def cold_start(self) -> None:
        self._initialised.clear()


def make_solver(n: int, n_in: int, settings: QPSettings) -> QPSolver:
    """The backend `settings.solver` names (SOLVERS), for QPs of n variables and n_in inequality rows.

    Raises:
        ConfigError: an unknown name, or a backend whose package is not installed (one line).
    """
    name = settings.solver
    if name not in SOLVERS:
        raise ConfigError(f"qp.solver: must be one of {list(SOLVERS)}, got {name!r}")
    if settings.eliminate_equalities:
        from dataclasses import replace

        from .reduced import Reduced

        make_solver(1, 0, replace(settings, eliminate_equalities=False))  # a missing package: said now
        return Reduced(
            n, n_in, settings, lambda n_r, n_in_r, s: make_solver(n_r, n_in_r, replace(s, eliminate_equalities=False))
        )
    if name == "proxsuite":
        return ProxQP(n, n_in, settings)
    if name == "proxsuite_primal":
        return ProxQP(n, n_in, settings, "PrimalLDLT")
    from . import backends

    return backends.BACKENDS[name](n, n_in, settings)
