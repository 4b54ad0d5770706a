"""The QP of one tick (paper eqs. 22, 32-34) over x = [alpha_dot_r; rho], as dense arrays.

    min_x 1/2 s ||W (A alpha_dot_r - b)||^2 + gamma/2 (||alpha_dot_r||^2 + ||P rho||^2)   (22), with
          s: 1 / the task cost's largest curvature, P: the projector onto the forces' internal part
    s.t.  [M_B  -D_B] x = -(C alpha + g)_B - (L s)_B                    (32) underactuation
          -tau - (C alpha + g)_j - (L s)_j <= [M_j  -D_j] x <= tau - ...  (33) torque limits
          J_c alpha_dot_r = Kp e - Kv v - Jdot alpha - J_c M^-1 L s     (34) each sole in contact, the
                soles' rows together cut to an independent subset where dependent (contact_rank.py)
          each contact model's rows on rho, joint range and speed as bounds on alpha_dot_r
          the extra constraints' rows (controller/constraints.py: Constraint), after the soles'

A and b are the task stack's (controller/task_stack.py); D maps the contact variables rho to
generalized forces (D = sum over soles of J_sole^T G_sole); the L s terms are left out when the
QP is not aware of the integral term (controller/constraints.py has the sign conventions). Every array
is allocated once and filled in place each tick, by one kernel call per phase (controller/qp/kernels.py:
compiled when numba is installed) after the few pinocchio calls per sole; `problem()` hands them
to the solver (controller/qp/solver.py) as a QPProblem (controller/qp/problem.py).

Constraints through their protocol (`Constraint.fill`, `force_map`, `bounds`): the extra ones
always, and the soles too without numba (the numpy version; with it the kernel fills the soles).
Their rows are their own arrays, copied here each tick: the equality rows after those in use
before them (a constraint's count may change from tick to tick), the inequality rows at fixed
places, their variables' columns of rho after the soles'.
"""

from __future__ import annotations

import numpy as np

from collections.abc import Sequence

from . import kernels
from .contact_rank import DEPENDENT_ROW_TOLERANCE, independent_rows_numpy
from .problem import QPProblem
from ..constraints import Constraint, ConstraintRows, ContactSurface, JointLimits
from hrp_qp_control.robot.dynamics import RobotDynamics
from ..task_stack import TaskStack


def _indices(idx, n: int) -> np.ndarray:
    """A slice or index array over range(n) as an int64 index array (the kernels' form)."""
    return np.ascontiguousarray(np.arange(n)[idx], dtype=np.int64)


def contact_surfaces(desc, jm, dyn: RobotDynamics, contacts) -> dict[str, ContactSurface]:
    """Every sole of the robot description (sole-frame vertices from the model at the state in `dyn`),
    with the settings of `contacts` (ControllerConfig.contacts)."""
    soles: dict[str, ContactSurface] = {}
    for name in desc.soles:
        fid = jm.sole_frame_ids[name]
        oMc = dyn.placement(fid)
        verts = np.array([(oMc.actInv(dyn.placement(v))).translation for v in jm.sole_vertex_frame_ids[name]])
        soles[name] = ContactSurface(
            name, fid, verts, contacts.friction_coefficient, contacts.kp, contacts.kv, contacts.model
        )
    return soles


class Formulation:
    """The cost and constraint arrays of the QP (22) for a robot, its soles and its limits."""

    def __init__(
        self,
        nv: int,
        act_v,
        unact_v,
        soles: dict[str, ContactSurface],
        joint_limits: JointLimits,
        tau_qp: np.ndarray,
        n_dense: int,
        extra: Sequence[Constraint] = (),
    ):
        """act_v, unact_v: the actuated and unactuated velocity indices (slices where consecutive);
        tau_qp: the torque bounds of (33); n_dense: the task stack's dense rows; extra: constraints
        beside the soles and the limits (their setup done)."""
        self.nv, self.nj = nv, len(tau_qp)
        self.act_v, self.unact_v = act_v, unact_v
        self.soles = soles
        self.joint_limits = joint_limits
        self.tau_qp = tau_qp
        self.rho_cols: dict[str, slice] = {}  # each sole's columns of x
        col = nv
        for name, c in soles.items():
            self.rho_cols[name] = slice(col, col + c.n_rho)
            col += c.n_rho
        self.extra = list(extra)
        self.var_cols: dict[str, slice] = {}  # each extra constraint's columns of x (its variables)
        for x in self.extra:
            self.var_cols[x.name] = slice(col, col + x.n_vars)
            col += x.n_vars
        self.nx = nx = col
        self.rho_in_rho = [slice(c.start - nv, c.stop - nv) for c in self.rho_cols.values()]  # within rho
        # Cost.
        self.H = np.zeros((nx, nx))
        self._H_diag = self.H.reshape(-1)[:: nx + 1]  # a view of H's diagonal
        self._H_rho = self.H[nv:, nv:]
        self.g = np.zeros(nx)
        self._n_dense = n_dense
        # Equalities: underactuation (32) on the first n_b rows, then 6 per sole in contact (34).
        self.n_b = nb = np.arange(nv)[unact_v].size
        n_eq = nb + 6 * len(soles) + sum(c.n_eq for c in self.extra)
        self.A_eq = np.zeros((n_eq, nx))
        self.b_eq = np.zeros(n_eq)
        self.n_eq = nb  # the rows in use this tick
        # Inequalities: torque limits (33) on the first nj rows, then each sole's contact-model
        # rows (constant in the sole frame: written once), C rho <= the sole's inequality_upper.
        nj = self.nj
        self.n_in = n_in = nj + sum(c.n_in for c in [*soles.values(), *self.extra])
        self.C_in = np.zeros((n_in, nx))
        self.l_in = np.full(n_in, -np.inf)
        self.u_in = np.zeros(n_in)
        self._in_rows: dict[str, slice] = {}
        row = nj
        for name, c in soles.items():
            k = c.inequalities.shape[0]
            self.C_in[row : row + k, self.rho_cols[name]] = c.inequalities
            self._in_rows[name] = slice(row, row + k)
            row += k
        # The soles' rows (34) left out this tick as dependent on the others (kernels.independent_rows):
        # how many, and which (from the first sole row, -1 after them).
        self.rank_tolerance = DEPENDENT_ROW_TOLERANCE
        self.removed_rows = np.full(6 * len(soles), -1, dtype=np.int64)
        self.released_rows = 0
        # Constraints through their protocol, with their columns of x and rows of C_in, each one's
        # rows its own arrays (bound once): the soles (the numpy version's), then the extra ones.
        self.compiled = kernels.COMPILED  # else the numpy versions below (scratch arrays here)
        protocol: list[tuple[Constraint, slice, slice, ConstraintRows]] = []
        for con in [*soles.values(), *self.extra]:
            is_sole = con.name in soles and soles[con.name] is con
            cols = self.rho_cols[con.name] if is_sole else self.var_cols[con.name]
            if is_sole:
                rows = self._in_rows[con.name]
            else:
                rows = slice(row, row + con.n_in)
                row += con.n_in
            con.bind(ConstraintRows.zeros(con.n_eq, con.n_in, nv, con.n_vars))
            protocol.append((con, cols, rows, con.rows))
        self._protocol_all, self._protocol_extra = protocol, protocol[len(soles) :]
        self.l_box = np.full(nx, -np.inf)
        self.u_box = np.full(nx, np.inf)
        self._lo_j = np.zeros(nj)
        self._hi_j = np.zeros(nj)
        self._S_rho = np.zeros((nx - nv, nx - nv))
        self._Aw = np.zeros((n_dense, nv))
        self._H_aa = np.zeros((nv, nv))
        self._g_a = np.zeros(nv)
        self._K_b = np.zeros((self.n_b, self.n_b))
        self.D = np.zeros((nv, nx - nv))
        # The kernels' inputs: index arrays, and the soles' per-tick terms stacked (sole s in row s),
        # with a view of each row taken once.
        self._act, self._unact = _indices(act_v, nv), _indices(unact_v, nv)
        self._stack_idx: tuple | None = None  # (stack, dense rows, diagonal rows), at the first cost()
        ns = len(soles)
        self._sole_list = list(soles.values())
        # each sole's Jacobian's columns (RobotDynamics.supporting_columns, at bind)
        self._cols = np.zeros(0, dtype=np.int64)
        self._col_start, self._joint_start = np.zeros(ns + 1, dtype=np.int64), np.zeros(nv, dtype=np.int64)
        self._J_world: np.ndarray | None = None  # pinocchio's joint Jacobians (data.J, read in place)
        self._dyn: RobotDynamics | None = None
        self._R = np.zeros((ns, 3, 3))
        self._p = np.zeros((ns, 3))
        self._p_d, self._R_d = np.zeros((ns, 3)), np.zeros((ns, 3, 3))  # the anchors, kept here (share_target)
        self._gains = np.zeros((ns, 2, 6))  # each sole's kp, kv, kept here (ContactSurface.share_gains)
        for s, c in enumerate(self._sole_list):
            c.share_gains(self._gains[s])
            c.share_target(self._p_d[s], self._R_d[s])
        self._in_qp = np.zeros(ns, dtype=bool)
        self._pyramid = np.array([c.model == "pyramid" for c in self._sole_list], dtype=bool)
        self._fz_max = np.zeros(ns)
        self._G_T = np.ascontiguousarray(
            np.concatenate([c.G_local.T for c in self._sole_list]) if ns else np.zeros((0, 6))
        )
        self._rho_start = np.array([0] + [c.stop - nv for c in self.rho_cols.values()], dtype=np.int64)
        self._in_start = np.array([nj] + [r.stop for r in self._in_rows.values()], dtype=np.int64)
        self._sole_views = [(self._R[s], self._p[s]) for s in range(ns)]
        if self.compiled:
            self._warm_up()

    def _warm_up(self) -> None:
        """Each kernel run once on arrays of the tick's types (scratch, or the constraints' own
        outputs, which every tick rewrites): its compilation (or its load from numba's disk
        cache) happens here, at construction, not in the first tick."""
        nv, nx, jl = self.nv, self.nx, self.joint_limits
        z = np.zeros
        m = self._n_dense
        kernels.fill_cost(z((m, nv)), z(m), z(m), np.arange(m), np.arange(0), np.arange(0), 0.0, z((nx, nx)), z(nx))
        D = z((nv, nx - nv))
        if self.n_b and nx - nv >= self.n_b:  # a map that spans the base wrenches: D_B D_B^T = I
            D[self._unact, np.arange(self.n_b)] = 1.0
            kernels.fill_force_regularisation(D, self._unact, 0.0, z((nx, nx)), nv)
        # before any tick: the soles' terms and the outputs are rewritten by every tick's fill
        q = z(int(jl.q_index.max(initial=0)) + 1)
        self._fill_constraints(z((nv, nv)), z(nv), z(nv), z(nv), z(nv), True, np.zeros((6, nv), order="F"), q, z(nv))
        kernels.independent_rows(z((1, nx)), z(1), 0, 1, nv, 1.0, np.zeros(1, dtype=np.int64))

    def _bind(self, dyn: RobotDynamics) -> None:
        """Read the soles' Jacobians from `dyn`'s joint Jacobians (pinocchio's data.J, world frame,
        filled by each update): each sole's columns are those of the joints that support its frame."""
        self._cols, self._col_start, self._joint_start = dyn.supporting_columns(c.frame_id for c in self._sole_list)
        self._J_world = dyn.data.J
        self._dyn = dyn

    def cost(self, stack: TaskStack, gamma: float) -> None:
        """H, g of (22) from the stack's rows and objectives. The task cost is divided by its largest
        curvature (same minimiser; proxsuite's absolute dual tolerance then means the same thing
        whatever the task weights, squared up to 1e6), and gamma regularises that normalised cost:
        relative to the heaviest task, so that a common factor on the weights does not change the
        solution (docs/architecture.md, math notes)."""
        if not self.compiled:
            return self._cost_numpy(stack, gamma)
        idx = self._stack_idx
        if idx is None or idx[0] is not stack:
            idx = self._stack_idx = (stack, _indices(stack.dense_rows, stack.m), _indices(stack.diag_rows, stack.m))
        kernels.fill_cost(stack.A, stack.weight, stack.b, idx[1], idx[2], stack.diag_cols, gamma, self.H, self.g)

    def constraints(self, dyn: RobotDynamics, q, v, Ls, MinvLs, aware: bool, t: float = 0.0) -> None:
        """D, (32)-(34), the contact models' rows and bounds, the joint bounds at (q, v) (the
        pinocchio configuration in `dyn`), the extra constraints' rows at time t; with L s (and
        M^-1 L s) when `aware`."""
        if not self.compiled:
            return self._constraints_numpy(dyn, q, v, Ls, MinvLs, aware, t)
        if dyn is not self._dyn:
            self._bind(dyn)
        extra = self._protocol_extra
        self._protocol_columns(dyn, extra)  # before the kernel: (32) and (33) read all of D
        in_qp, fz_max = self._in_qp, self._fz_max
        for s, (c, (R, p)) in enumerate(zip(self._sole_list, self._sole_views)):
            in_qp[s] = c.in_qp
            fz_max[s] = c.fz_max
            R_s, p_s = dyn.pose(c.frame_id)
            R[:] = R_s
            p[:] = p_s
        row = self._fill_constraints(dyn.M, dyn.nle, dyn.v, Ls, MinvLs, aware, self._J_world, q, v)
        nb = self.n_b
        kept = kernels.independent_rows(self.A_eq, self.b_eq, nb, row, self.nv, self.rank_tolerance, self.removed_rows)
        self.released_rows = row - nb - kept
        row = nb + kept
        self.n_eq = self._protocol_rows(dyn, extra, t, row, MinvLs, aware) if extra else row

    def _protocol_columns(self, dyn: RobotDynamics, protocol: list) -> None:
        """These constraints' columns: their force maps into D, their variables' box."""
        nv = self.nv
        for c, cols, _, _ in protocol:
            if c.n_vars:
                self.D[:, cols.start - nv : cols.stop - nv] = c.force_map(dyn)
                c.bounds(self.l_box[cols], self.u_box[cols])

    def _protocol_rows(self, dyn: RobotDynamics, protocol: list, t: float, row: int, MinvLs, aware: bool) -> int:
        """These constraints' rows (Constraint.fill), the equality rows from `row` on, with the
        substitution (31) when aware; returns the equality rows then in use."""
        nv = self.nv
        for c, cols, in_rows, r in protocol:
            n = c.fill(dyn, t)
            shift = aware and c.through_integral
            if n:
                if not 0 <= n <= c.n_eq:
                    raise ValueError(f"constraint '{c.name}': fill returned {n} equality rows, it has {c.n_eq}")
                A = self.A_eq[row : row + n]
                A[:, :nv] = r.A_eq[:n]
                A[:, nv:] = 0.0
                A[:, cols] = r.F_eq[:n]
                b = self.b_eq[row : row + n]
                b[:] = r.b_eq[:n]
                if shift:
                    b -= r.A_eq[:n] @ MinvLs
                row += n
            if c.n_in:
                C = self.C_in[in_rows]
                C[:, :nv] = r.A_in
                C[:, cols] = r.F_in
                l, u = self.l_in[in_rows], self.u_in[in_rows]
                l[:], u[:] = r.l_in, r.u_in
                if shift:
                    s = r.A_in @ MinvLs
                    l -= s
                    u -= s
        return row

    def _fill_constraints(self, M, nle, v, Ls, MinvLs, aware, J_world, q, v_limits) -> int:
        """kernels.fill_constraints into this formulation's arrays, with the soles' terms as last
        gathered; the equality rows in use."""
        jl = self.joint_limits
        return kernels.fill_constraints(
            M,
            nle,
            v,
            Ls,
            MinvLs,
            aware,
            self._act,
            self._unact,
            self.tau_qp,
            J_world,
            self._cols,
            self._col_start,
            self._joint_start,
            self._R,
            self._p,
            self._p_d,
            self._R_d,
            self._gains,
            self._in_qp,
            self._pyramid,
            self._fz_max,
            self._G_T,
            self._rho_start,
            self._in_start,
            q,
            v_limits,
            jl.q_index,
            jl.v_index,
            jl.q_min,
            jl.q_max,
            jl.v_max,
            jl.hp,
            jl.hv,
            self.D,
            self.A_eq,
            self.b_eq,
            self.C_in,
            self.l_in,
            self.u_in,
            self.l_box,
            self.u_box,
            self._lo_j,
            self._hi_j,
        )

    def regularise_forces(self, gamma: float) -> None:
        """The rho block of H: gamma P, P the projector onto the contact forces' internal part
        (the null space of D_B, the net contact wrench on the floating base), after `constraints`
        has filled D. The net wrench is set by the tasks through (32), so regularising it towards
        zero would bias every task (measured: 6.6 mrad of posture error standing with passivity at
        gamma 1e-6); the internal part is what only gamma determines (docs/architecture.md)."""
        if not self.n_b or not self.soles:
            self._H_rho[:] = 0.0
            self._H_diag[self.nv :] = gamma
            return
        if not self.compiled:
            return self._regularise_forces_numpy(gamma)
        # P = I - D_B^T (D_B D_B^T)^-1 D_B; D_B D_B^T is n_b x n_b and positive definite while any
        # sole's map spans the wrenches (the released soles' columns stay in: bounded to 0).
        kernels.fill_force_regularisation(self.D, self._unact, gamma, self.H, self.nv)

    def _cost_numpy(self, stack: TaskStack, gamma: float) -> None:
        """cost() without numba (main's numpy version, tested against the kernel)."""
        nv = self.nv
        A_t, w, work = stack.A, stack.weight, stack.work
        Aw, H_aa, g_a = self._Aw, self._H_aa, self._g_a
        dense, diag_rows, diag_cols = stack.dense_rows, stack.diag_rows, stack.diag_cols
        np.multiply(A_t[dense], w[dense, None], out=Aw)
        np.dot(Aw.T, Aw, out=H_aa)
        w_diag = w[diag_rows]
        H_flat = H_aa.reshape(-1)
        H_flat[stack.diag_flat] += w_diag * w_diag
        scale = 1.0 / max(1.0, float(H_flat[:: nv + 1].max()))
        np.multiply(H_aa, scale, out=self.H[:nv, :nv])
        self._H_diag[:nv] += gamma
        np.multiply(w, stack.b, out=work)  # g = -A^T W^2 b
        np.dot(Aw.T, work[dense], out=g_a)
        g_a[diag_cols] += w_diag * work[diag_rows]
        np.multiply(g_a, -scale, out=self.g[:nv])

    def _constraints_numpy(self, dyn: RobotDynamics, q, v, Ls, MinvLs, aware: bool, t: float) -> None:
        """constraints() without numba: every sole through the constraint protocol."""
        nv, nb, nj = self.nv, self.n_b, self.nj
        M, nle = dyn.M, dyn.nle
        A_eq, b_eq, D = self.A_eq, self.b_eq, self.D
        # Contact force map D, the soles' constraints (29)/(34) and the extra constraints' rows.
        self._protocol_columns(dyn, self._protocol_all)
        ns = len(self.soles)
        row = self._protocol_rows(dyn, self._protocol_all[:ns], t, nb, MinvLs, aware)
        kept = independent_rows_numpy(self.A_eq, self.b_eq, nb, row, nv, self.rank_tolerance, self.removed_rows)
        self.released_rows = row - nb - kept
        self.n_eq = self._protocol_rows(dyn, self._protocol_all[ns:], t, nb + kept, MinvLs, aware)
        act, unact = self.act_v, self.unact_v
        # Underactuation (32).
        if nb:
            A_eq[:nb, :nv] = M[unact]
            np.negative(D[unact], out=A_eq[:nb, nv:])
            np.negative(nle[unact], out=b_eq[:nb])
            if aware:
                b_eq[:nb] -= Ls[unact]
        # Torque limits (33).
        C_in = self.C_in
        C_in[:nj, :nv] = M[act]
        np.negative(D[act], out=C_in[:nj, nv:])
        bias = nle[act] + Ls[act] if aware else nle[act]
        np.subtract(-self.tau_qp, bias, out=self.l_in[:nj])
        np.subtract(self.tau_qp, bias, out=self.u_in[:nj])
        # Joint range and speed limits as bounds on the joint accelerations.
        self.joint_limits.bounds(q, v, self._lo_j, self._hi_j)
        self.l_box[act] = self._lo_j
        self.u_box[act] = self._hi_j

    def _regularise_forces_numpy(self, gamma: float) -> None:
        """regularise_forces() without numba."""
        H_rho, S = self._H_rho, self._S_rho  # (regularise_forces has handled no base or no sole)
        D_b = self.D[self.unact_v]
        # P = I - D_B^T (D_B D_B^T)^-1 D_B; D_B D_B^T is n_b x n_b and positive definite while any
        # sole's map spans the wrenches (the released soles' columns stay in: bounded to 0).
        np.dot(D_b, D_b.T, out=self._K_b)
        np.dot(D_b.T, np.linalg.solve(self._K_b, D_b), out=S)
        S *= -gamma
        H_rho[:] = S
        self._H_diag[self.nv :] += gamma

    def problem(self) -> QPProblem:
        """This tick's QP (its arrays: valid until the next fill), what QPSolver.solve takes."""
        n = self.n_eq
        return QPProblem(
            self.H, self.g, self.A_eq[:n], self.b_eq[:n], self.C_in, self.l_in, self.u_in, self.l_box, self.u_box
        )
