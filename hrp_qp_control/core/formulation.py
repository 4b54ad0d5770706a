"""The QP of one tick (paper eqs. 22, 32-34) over x = [alpha_dot_r; rho], as dense arrays.

    min_x 1/2 s ||W (A alpha_dot_r - b)||^2 + gamma/2 (||alpha_dot_r||^2 + ||P rho||^2)   (22), with
          s: 1 / the task cost's largest curvature, P: the projector onto the forces' internal part
    s.t.  [M_B  -D_B] x = -(C alpha + g)_B - (L s)_B                    (32) underactuation
          -tau - (C alpha + g)_j - (L s)_j <= [M_j  -D_j] x <= tau - ...  (33) torque limits
          J_c alpha_dot_r = Kp e - Kv v - Jdot alpha - J_c M^-1 L s     (34) each sole in contact
          each contact model's rows on rho, joint range and speed as bounds on alpha_dot_r

A and b are the task stack's (core/task_stack.py); D maps the contact variables rho to
generalized forces (D = sum over soles of J_sole^T G_sole); the L s terms are left out when the
QP is not aware of the integral term (core/constraints.py has the sign conventions). Every array
is allocated once and filled in place each tick; `problem()` hands them to the solver
(core/qp.py) in its argument order.
"""

from __future__ import annotations

import numpy as np

from .constraints import ContactSurface, JointLimits
from .dynamics import RobotDynamics
from .task_stack import TaskStack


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
    ):
        """act_v, unact_v: the actuated and unactuated velocity indices (slices where consecutive);
        tau_qp: the torque bounds of (33); n_dense: the task stack's dense rows."""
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
        self.nx = nx = col
        self.rho_in_rho = [slice(c.start - nv, c.stop - nv) for c in self.rho_cols.values()]  # within rho
        # Cost.
        self.H = np.zeros((nx, nx))
        self._H_diag = self.H.reshape(-1)[:: nx + 1]  # a view of H's diagonal
        self.g = np.zeros(nx)
        self._Aw = np.zeros((n_dense, nv))
        self._H_aa = np.zeros((nv, nv))
        self._g_a = np.zeros(nv)
        # Equalities: underactuation (32) on the first n_b rows, then 6 per sole in contact (34).
        self.n_b = nb = np.arange(nv)[unact_v].size
        self.A_eq = np.zeros((nb + 6 * len(soles), nx))
        self.b_eq = np.zeros(nb + 6 * len(soles))
        self.n_eq = nb  # the rows in use this tick
        # Inequalities: torque limits (33) on the first nj rows, then each sole's contact-model
        # rows (constant in the sole frame: written once), C rho <= the sole's inequality_upper.
        nj = self.nj
        self.n_in = n_in = nj + sum(c.inequalities.shape[0] for c in soles.values())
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
        self.l_box = np.full(nx, -np.inf)
        self.u_box = np.full(nx, np.inf)
        self._lo_j = np.zeros(nj)
        self._hi_j = np.zeros(nj)
        self.D = np.zeros((nv, nx - nv))

    def cost(self, stack: TaskStack, gamma: float) -> None:
        """H, g of (22) from the stack's rows and objectives. The task cost is divided by its largest
        curvature (same minimiser; proxsuite's absolute dual tolerance then means the same thing
        whatever the task weights, squared up to 1e6), and gamma regularises that normalised cost:
        relative to the heaviest task, so that a common factor on the weights does not change the
        solution (docs/architecture.md, math notes)."""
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

    def constraints(self, dyn: RobotDynamics, q, v, Ls, MinvLs, aware: bool) -> None:
        """D, (32)-(34), the contact models' rows and bounds, the joint bounds at (q, v) (the
        pinocchio configuration in `dyn`); with L s (and M^-1 L s) when `aware`."""
        nv, nb, nj = self.nv, self.n_b, self.nj
        M, nle = dyn.M, dyn.nle
        A_eq, b_eq, D = self.A_eq, self.b_eq, self.D
        # Contact force map D and the surface constraints (29)/(34).
        row = nb
        for name, c in self.soles.items():
            cols = self.rho_cols[name]
            D[:, cols.start - nv : cols.stop - nv] = c.force_map(dyn)
            c.bounds(self.l_box[cols], self.u_box[cols])
            self.u_in[self._in_rows[name]] = c.inequality_upper
            if c.in_qp:
                J = dyn.jacobian(c.frame_id)
                c.fill(dyn, J, A_eq[row : row + 6, :nv], b_eq[row : row + 6])  # the rho columns stay 0
                if aware:
                    b_eq[row : row + 6] -= J @ MinvLs
                row += 6
        self.n_eq = row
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

    def regularise_forces(self, gamma: float) -> None:
        """The rho block of H: gamma P, P the projector onto the contact forces' internal part
        (the null space of D_B, the net contact wrench on the floating base), after `constraints`
        has filled D. The net wrench is set by the tasks through (32), so regularising it towards
        zero would bias every task (measured: 6.6 mrad of posture error standing with passivity at
        gamma 1e-6); the internal part is what only gamma determines (docs/architecture.md)."""
        H_rho = self.H[self.nv :, self.nv :]
        if not self.n_b or not self.soles:
            H_rho[:] = 0.0
            H_rho[np.diag_indices_from(H_rho)] = gamma
            return
        D_b = self.D[self.unact_v]
        # P = I - D_B^T (D_B D_B^T)^-1 D_B; D_B D_B^T is 6 x 6 and positive definite while any
        # sole's map spans the wrenches (the released soles' columns stay in: bounded to 0).
        K = D_b @ D_b.T
        H_rho[:] = D_b.T @ np.linalg.solve(K, D_b)
        H_rho *= -gamma
        H_rho[np.diag_indices_from(H_rho)] += gamma

    def problem(self) -> tuple:
        """(H, g, A, b, C, l, u, l_box, u_box) of this tick, DenseQP.solve's arguments."""
        n = self.n_eq
        return self.H, self.g, self.A_eq[:n], self.b_eq[:n], self.C_in, self.l_in, self.u_in, self.l_box, self.u_box
