"""One tick's QP as the formulation hands it to a solver: the assembly (formulation.py) and the
solver (solver.py) meet only here, so another solver or formulation can take either side."""

from typing import NamedTuple

import numpy as np


class QPProblem(NamedTuple):
    """min_x 1/2 x^T H x + g^T x  s.t.  A x = b,  l <= C x <= u,  l_box <= x <= u_box.

    x = [alpha_dot_r; rho]: eq. (22) with (32)-(34), the contact models' and the extra constraints'
    rows. The arrays are the formulation's, valid until its next fill; A's row count (the equality
    rows in use) may change from tick to tick.

    Attributes:
        H: (nx, nx) the cost's Hessian.
        g: (nx,) its linear term.
        A: (n_eq, nx) the equality rows in use.
        b: (n_eq,) their right-hand side.
        C: (n_in, nx) the inequality rows.
        l: (n_in,) their lower bounds.
        u: (n_in,) their upper bounds.
        l_box: (nx,) lower bounds on x.
        u_box: (nx,) upper bounds on x.
    """

    H: np.ndarray
    g: np.ndarray
    A: np.ndarray
    b: np.ndarray
    C: np.ndarray
    l: np.ndarray
    u: np.ndarray
    l_box: np.ndarray
    u_box: np.ndarray
