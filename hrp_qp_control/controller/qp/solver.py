"""The QP of eq. (22), solved with proxsuite's dense ProxQP.

    min_x 1/2 x^T H x + g^T x   s.t.  A x = b,  l <= C x <= u,  l_box <= x <= u_box

One solver object per equality count (the count changes only when the contact set does), built
on first use and then `update`d every tick and warm-started from its previous result.

Bounded work: proxsuite has no time limit, so a solve is bounded by its iteration caps, outer
(`max_iter`, multiplier updates) and inner (`max_iter_in`, Newton steps per outer iteration): at
most max_iter * max_iter_in Newton steps, which proxsuite counts as up to
max_iter * (max_iter_in + 1) (an outer iteration stopped by the inner cap counts one more).
Primal infeasibility is tested at every Newton step (proxsuite's `eps_primal_inf` test on the
step), but the test does not catch every infeasible QP: the benchmark's (no joint may move) runs
to the outer cap on 11 of its 20 ticks with the pyramid model. The caps bound counts, not time: Newton
steps that change many active constraints, and multiplier (mu) updates, each a rank update of
the factorisation, make a failing solve's outer iteration cost up to 3x a legitimate one's
(docs/safety.md, "Bounded solve").
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from proxsuite import proxqp

from hrp_qp_control.params.controller import CONTROLLER_PARAMS
from hrp_qp_control.params.schema import FROM_SCHEMA

_SOLVED = proxqp.QPSolverOutput.PROXQP_SOLVED


@dataclass
@CONTROLLER_PARAMS.fill("qp.", exclude=("qp.regularization",))
class QPSettings:
    """The `qp.*` parameters (params/controller.py: their definitions) but qp.regularization."""

    eps_abs: float = FROM_SCHEMA
    eps_rel: float = FROM_SCHEMA
    max_iter: int = FROM_SCHEMA  # outer iterations
    max_iter_in: int = FROM_SCHEMA  # inner (Newton) iterations per outer one
    # proxsuite's default 1e-4 called feasible wrench-model QPs infeasible (checked with HiGHS),
    # and so did 1e-6 in 7 ticks of the wrench model's extreme-task test once gamma was defined
    # on the normalised cost (the first one checked: solved cold, feasible for HiGHS); 1e-7: none
    eps_primal_inf: float = FROM_SCHEMA
    max_task_acceleration: float = FROM_SCHEMA  # |task objective| beyond it fails the tick


class DenseQP:
    def __init__(self, n: int, n_in: int, settings: QPSettings):
        self.n, self.n_in = n, n_in
        self.settings = settings
        self._solvers: dict[int, proxqp.dense.QP] = {}
        self._initialised: set[int] = set()
        self.x = np.zeros(n)
        self.status = "not run"
        self.iterations = 0  # inner (Newton) iterations of the last solve, all outer ones together
        self.outer_iterations = 0
        self.solve_time_s = 0.0
        self.problem: tuple | None = None  # the last solve's arrays (the caller's: valid until it refills them)

    def _solver(self, n_eq: int) -> proxqp.dense.QP:
        qp = self._solvers.get(n_eq)
        if qp is None:
            qp = proxqp.dense.QP(self.n, n_eq, self.n_in, True)
            qp.settings.eps_abs = self.settings.eps_abs
            qp.settings.eps_rel = self.settings.eps_rel
            qp.settings.max_iter = self.settings.max_iter
            qp.settings.max_iter_in = self.settings.max_iter_in
            qp.settings.frequence_infeasibility_check = 1
            qp.settings.eps_primal_inf = self.settings.eps_primal_inf
            qp.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            qp.settings.verbose = False
            self._solvers[n_eq] = qp
        return qp

    def refuse(self, status: str) -> bool:
        """Fail this tick without solving (the caller found its data beyond what is solvable)."""
        self.status, self.iterations, self.outer_iterations, self.solve_time_s = status, 0, 0, 0.0
        return False

    def solve(self, H, g, A, b, C, l, u, l_box, u_box) -> bool:
        """Solve; True when proxsuite reports a solution within tolerance (x then holds it)."""
        self.problem = (H, g, A, b, C, l, u, l_box, u_box)
        n_eq = A.shape[0]
        qp = self._solver(n_eq)
        t0 = time.perf_counter()
        try:
            if n_eq in self._initialised:
                qp.update(H=H, g=g, A=A, b=b, C=C, l=l, u=u, l_box=l_box, u_box=u_box, update_preconditioner=False)
                qp.solve()
            else:  # a first solve, or the one after a failure: from the equality-constrained guess,
                # not from the failed iterates (which made recovering solves 8-10x longer)
                qp.settings.initial_guess = proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
                qp.init(H, g, A, b, C, l, u, l_box, u_box)
                qp.solve()
                qp.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
                self._initialised.add(n_eq)
        except (RuntimeError, ValueError) as e:  # proxsuite rejects non-finite or mis-shaped data
            self.solve_time_s = time.perf_counter() - t0
            self.status = f"error: {e}"
            self.iterations = self.outer_iterations = 0
            self._initialised.discard(n_eq)
            return False
        self.solve_time_s = time.perf_counter() - t0
        results = qp.results
        info, x = results.info, results.x
        self.iterations = int(info.iter)
        self.outer_iterations = int(info.iter_ext)
        ok = info.status == _SOLVED and math.isfinite(x @ x)  # x @ x: NaN or inf if any entry is
        self.status = "solved" if ok else str(info.status).rsplit(".", 1)[-1].lower()
        if ok:
            self.x[:] = x
        else:
            self._initialised.discard(n_eq)  # start the next solve of this shape from scratch
        return ok
