"""Constraints of the QP (paper section III-E, with the integral term of III-F): the constraint
protocol (`Constraint`, its rows `ConstraintRows`), the contacts and the joint limits.

With x = [alpha_dot_r; rho] and u = M alpha_dot_r + C alpha + g - D rho + L s (eq. 30):
  underactuation (32):  [M_B  -D_B] x = -(C alpha + g)_B - (L s)_B
  torque limits (33):   -tau - (C alpha + g)_j - (L s)_j <= [M_j  -D_j] x <= tau - (C alpha + g)_j - (L s)_j
  surface frame (34):   J alpha_dot_r = Kp e - Kv v - Jdot alpha - J M^-1 L s
The paper prints "+L s" on the right of (32)-(33); substituting (30) in u_B = 0 gives the minus
sign used here (as in mc_rtc's Tasks TorqueFbTermMotionConstr), pinned by test_integral_sign.py.
When the QP is not made aware of the integral term (the decoupled baseline), L s is left out.

Contact models (`contacts.model`), the columns rho of x for one sole and D's block J^T G:
  pyramid  the paper's: 4 generators at each sole vertex, rho >= 0 (16 per rectangular sole), and
           one row bounding the sole's normal force (the sum of the generators' normal parts)
  wrench   one 6D wrench [f; tau] per sole, sole frame, about its centre (G = I, as TSID's Contact6d
           or PlaCo's planar contact): fz >= 0 and the 16 rows of the rectangle's contact wrench
           cone (friction, centre of pressure, yaw torque; `wrench_inequalities`).
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from hrp_qp_control.params.controller import CONTACT_MODELS
from hrp_qp_control.robot.dynamics import RobotDynamics
from .qp.kernels import joint_limit_bounds

if TYPE_CHECKING:
    from hrp_qp_control.robot.description import RobotDescription

__all__ = ["Constraint", "ConstraintRows", "ContactSurface", "JointLimits", "pyramid_wrench_map", "wrench_inequalities"]

GENERATORS_PER_VERTEX = 4
FZ = 2  # the normal force's index in a sole wrench [fx fy fz tx ty tz]


def pyramid_wrench_map(vertices: np.ndarray, mu: float) -> np.ndarray:
    """(6, 4k) map from generator coefficients rho to the wrench at the sole centre, sole frame.

    Each vertex carries 4 unit generators beta = (t + n) / |t + n| with t = +-mu x, +-mu y and n = z:
    the pyramid's edges lie on the friction cone of mu, so any rho >= 0 gives forces inside it (21).
    """
    dirs = np.array([[mu, 0, 1], [-mu, 0, 1], [0, mu, 1], [0, -mu, 1]], dtype=float)
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    G = np.zeros((6, GENERATORS_PER_VERTEX * len(vertices)))
    for i, r in enumerate(vertices):
        cols = slice(GENERATORS_PER_VERTEX * i, GENERATORS_PER_VERTEX * (i + 1))
        G[:3, cols] = dirs.T
        G[3:, cols] = np.cross(r, dirs).T
    return G


def wrench_inequalities(vertices: np.ndarray, mu: float) -> np.ndarray:
    """(16, 6) matrix C with C w <= 0: the contact wrench cone of a rectangular sole (Caron, Pham
    and Nakamura, "Stability of surface contacts for humanoid robots", ICRA 2015), for w = [f; tau]
    in the sole frame about its origin. The rectangle is the vertices' bounding box, half-lengths
    X, Y about its centre c; each vertex force in the square friction pyramid |f_x|, |f_y| <= mu' f_z
    with mu' = mu / sqrt(2) (inscribed in the friction cone of mu). Rows, for the wrench about c:
    friction (4), centre of pressure |tau_x| <= Y f_z, |tau_y| <= X f_z (4), and the yaw torque
    between -mu'(X+Y) f_z + |Y f_x - mu' tau_x| + |X f_y - mu' tau_y| and
    mu'(X+Y) f_z - |Y f_x + mu' tau_x| - |X f_y + mu' tau_y| (8)."""
    lo, hi = vertices[:, :2].min(axis=0), vertices[:, :2].max(axis=0)
    (X, Y), (cx, cy) = (hi - lo) / 2.0, (hi + lo) / 2.0
    m = mu / np.sqrt(2.0)
    rows = []
    for s in (1.0, -1.0):
        rows.append([s, 0, -m, 0, 0, 0])
        rows.append([0, s, -m, 0, 0, 0])
        rows.append([0, 0, -Y, s, 0, 0])
        rows.append([0, 0, -X, 0, s, 0])
    for s1 in (1.0, -1.0):
        for s2 in (1.0, -1.0):
            rows.append([s1 * Y, s2 * X, -m * (X + Y), -s1 * m, -s2 * m, -1.0])
            rows.append([s1 * Y, s2 * X, -m * (X + Y), s1 * m, s2 * m, 1.0])
    # the wrench about c from the one about the origin: tau_c = tau - c x f (c in the sole plane)
    T = np.eye(6)
    T[3:, :3] = -np.array([[0.0, 0.0, cy], [0.0, 0.0, -cx], [-cy, cx, 0.0]])
    return np.array(rows) @ T


@dataclass
class ConstraintRows:
    """A constraint's rows of the QP, its own arrays (the formulation copies them into the QP's).

    With alpha_dot the generalized acceleration and rho_c the constraint's own variables (its
    columns of rho, e.g. a contact's force coefficients):

        equality     A_eq alpha_dot + F_eq rho_c  = b_eq          (n_eq rows at most)
        inequality   l_in <= A_in alpha_dot + F_in rho_c <= u_in  (n_in rows; +-inf: unbounded)

    Attributes:
        A_eq: (n_eq, nv) the equality rows on the acceleration.
        F_eq: (n_eq, n_vars) the equality rows on the constraint's variables.
        b_eq: (n_eq,) their right-hand side.
        A_in: (n_in, nv) the inequality rows on the acceleration.
        F_in: (n_in, n_vars) the inequality rows on the constraint's variables.
        l_in: (n_in,) lower bounds (-inf by default).
        u_in: (n_in,) upper bounds (+inf by default).
    """

    A_eq: np.ndarray
    F_eq: np.ndarray
    b_eq: np.ndarray
    A_in: np.ndarray
    F_in: np.ndarray
    l_in: np.ndarray
    u_in: np.ndarray

    @classmethod
    def zeros(cls, n_eq: int, n_in: int, nv: int, n_vars: int) -> ConstraintRows:
        """Rows of these sizes, all zero, the inequalities unbounded."""
        z = np.zeros
        return cls(
            z((n_eq, nv)),
            z((n_eq, n_vars)),
            z(n_eq),
            z((n_in, nv)),
            z((n_in, n_vars)),
            np.full(n_in, -np.inf),
            np.full(n_in, np.inf),
        )


class Constraint(abc.ABC):
    """Rows of the QP (22) beside the package's own: the protocol every constraint follows.

    x = [alpha_dot_r; rho]. A constraint has up to `n_eq` equality rows and `n_in` inequality rows
    (`ConstraintRows`), and may add `n_vars` variables of its own to rho: force coefficients that
    act on the robot through its force map (nv x n_vars, a block of D), so that they enter the
    underactuation (32) and torque (33) rows and the torque law (30) as the soles' forces do (the
    package's contacts, `ContactSurface`, are such constraints). Each tick the formulation calls
    `force_map` and `bounds` (when n_vars > 0), then `fill`, and copies the rows into the QP.

    Rank decided at run time: `fill` returns how many of its equality rows are in use this tick
    (the first ones of `rows.A_eq`): a released contact uses none, and a constraint whose rows may be
    dependent can keep an independent subset. The QP's equality count follows tick by tick.

    How it takes part in the integral term: with `through_integral` (the default) its rows are on
    the robot's acceleration alpha_dot = alpha_dot_r + M^-1 L s (31), as the surface-frame rows (34)
    are, and when the QP is aware of L s the formulation substitutes (31): the rows enter the QP as
    A alpha_dot_r + F rho_c = b - A M^-1 L s (bounds likewise shifted). Without it the rows are on
    alpha_dot_r itself (as the package's joint limits are: the paper's "already relatively
    conservative" remark after eq. 34). Its variables' forces enter (32)-(33) beside L s, as the
    soles' do.

    Attributes:
        name: the constraint's name (the key of `WholeBodyController.constraints`).
        n_eq: equality rows at most.
        n_in: inequality rows.
        n_vars: variables it adds to rho (0: none).
        through_integral: rows on the robot's acceleration (31), shifted by A M^-1 L s when aware.
        rows: its `ConstraintRows`, bound by the formulation at the controller's construction.
    """

    n_eq: int = 0
    n_in: int = 0
    n_vars: int = 0
    through_integral: bool = True
    rows: ConstraintRows

    def __init__(self, name: str):
        """A constraint named `name` (its sizes: class or instance attributes).

        Args:
            name: the constraint's name.
        """
        self.name = name

    def setup(self, dyn: RobotDynamics, robot: RobotDescription) -> None:
        """Called once by the controller before the rows are bound: resolve frames (`dyn.frame_id`,
        `robot.frames`), set the sizes if they depend on the robot, allocate.

        Args:
            dyn: the controller's model and its per-tick terms.
            robot: the robot description.
        """

    def bind(self, rows: ConstraintRows) -> None:
        """Take the rows the formulation allocated; a subclass overriding it calls this first, then
        writes what never changes (e.g. constant rows on its variables) once."""
        self.rows = rows

    @abc.abstractmethod
    def fill(self, dyn: RobotDynamics, t: float) -> int:
        """Write this tick's rows into `self.rows`.

        Args:
            dyn: the controller's model, updated at this tick's measured (q, alpha).
            t: the controller's time (s).

        Returns:
            the equality rows in use this tick (the first ones of rows.A_eq; 0 when n_eq is 0).
        """

    def force_map(self, dyn: RobotDynamics) -> np.ndarray:
        """(nv, n_vars): the generalized force of the constraint's variables, J^T G (a block of D).

        Needed when n_vars > 0."""
        raise NotImplementedError(f"constraint '{self.name}' has variables but no force_map")

    def bounds(self, lo: np.ndarray, hi: np.ndarray) -> None:
        """Write the box on the constraint's variables into lo, hi (n_vars each; default unbounded)."""
        lo[:], hi[:] = -np.inf, np.inf


class _InBuffer:
    """An array attribute (or one row of it) kept in a buffer that may be swapped for a shared one:
    reading gives the buffer's view, assigning writes into it."""

    def __init__(self, buffer: str, row: int | None = None):
        self.buffer, self.row = buffer, row

    def __get__(self, obj, owner=None) -> np.ndarray:
        b = getattr(obj, self.buffer)
        return b if self.row is None else b[self.row]

    def __set__(self, obj, value) -> None:
        self.__get__(obj)[...] = value


class ContactSurface(Constraint):
    """A sole: its contact model's rows on rho (eq. 21) and its surface-frame constraint (29)/(34).

    A `Constraint` with variables: its rho (pyramid coefficients or a wrench), its force map J^T G,
    6 equality rows (34) while in the QP and none once released, its contact model's inequality
    rows on rho. The package's soles are filled by one compiled kernel (controller/qp/kernels.py)
    when numba is there, and through these methods otherwise (the same arrays, tested).

    States: 'active' (constraint + forces), 'releasing' (constraint kept, force bound ramping to
    zero), 'released' (no constraint, no force: the foot's pose task takes over).
    """

    n_eq = 6

    def __init__(self, name: str, frame_id: int, vertices: np.ndarray, mu: float, kp, kv, model: str = "pyramid"):
        """A sole's contact.

        Args:
            name: the sole's name.
            frame_id: its centre frame in the model (z normal to the sole).
            vertices: (k, 3) the polygon's vertices in the sole frame.
            mu: the friction coefficient.
            kp: (6,) surface-frame stiffness of (34), [x y z roll pitch yaw].
            kv: (6,) surface-frame damping of (34).
            model: "pyramid" (the paper's generators) or "wrench" (a 6D wrench and its cone).
        """
        if model not in CONTACT_MODELS:
            raise ValueError(f"contact model must be one of {CONTACT_MODELS}, got '{model}'")
        super().__init__(name)
        self.frame_id = frame_id
        self.model = model
        self.vertices = np.asarray(vertices, dtype=float)  # in the sole frame
        # G_local: rho -> sole wrench; inequalities: rows C with C rho <= inequality_upper (beside
        # rho's bounds). The pyramid's one row is its normal force fz = G_local[FZ] rho, bounded by
        # fz_max: always there (inactive at +inf) so that the QP keeps its shape when a sole releases.
        if model == "pyramid":
            self.G_local = pyramid_wrench_map(vertices, mu)
            self.inequalities = self.G_local[FZ : FZ + 1].copy()
        else:
            self.G_local = np.eye(6)
            self.inequalities = wrench_inequalities(vertices, mu)
        self.inequality_upper = np.zeros(self.inequalities.shape[0])
        self.n_rho = self.n_vars = self.G_local.shape[1]
        self.n_in = self.inequalities.shape[0]
        self._gains = np.zeros((2, 6))  # rows kp, kv (share_gains: the formulation's buffer)
        self.kp, self.kv = kp, kv
        self.state = "active"
        self._p_d, self._R_d = np.zeros(3), np.eye(3)  # the anchor (share_target: the formulation's buffers)
        self.fz_max = np.inf  # bound on the sole's normal force (ramps to zero on release)
        self._ramp_start = (0.0, 0.0, 1.0)  # (t0, fz bound at t0, duration)
        self.error = np.zeros(6)
        self._e_pos, self._e_rot, self._work6 = self.error[:3], self.error[3:], np.zeros(6)

    # Gains and anchor live in buffers the compiled formulation shares and reads each tick
    # (share_gains, share_target): assigning writes into them.
    kp = _InBuffer("_gains", 0)
    kv = _InBuffer("_gains", 1)
    p_d = _InBuffer("_p_d")
    R_d = _InBuffer("_R_d")

    def share_target(self, p_d: np.ndarray, R_d: np.ndarray) -> None:
        """Keep p_d, R_d in these buffers (the formulation's), from their current values."""
        p_d[:], R_d[:] = self._p_d, self._R_d
        self._p_d, self._R_d = p_d, R_d

    def share_gains(self, buffer: np.ndarray) -> None:
        """Keep kp, kv in `buffer` (2 x 6, rows kp, kv; the formulation's, which reads them each
        tick without a copy), from their current values."""
        buffer[:] = self._gains
        self._gains = buffer

    @property
    def in_qp(self) -> bool:
        """Its rows (34) and forces are in the QP (active or releasing)."""
        return self.state != "released"

    def anchor(self, dyn: RobotDynamics) -> None:
        """Hold the sole where it is, flat: yaw kept, roll and pitch driven back to zero (Table IV)."""
        oMf = dyn.placement(self.frame_id)
        self.p_d[:] = oMf.translation
        x = oMf.rotation[:, 0]
        yaw = np.arctan2(x[1], x[0])
        self.R_d[:] = pin.utils.rotate("z", yaw)

    def activate(self, dyn: RobotDynamics) -> None:
        """In contact from now on, anchored where the sole is (`anchor`), no force bound."""
        self.anchor(dyn)
        self.state = "active"
        self.fz_max = np.inf

    def start_release(self, t: float, rho_now: np.ndarray, duration: float) -> None:
        """Ramp the normal-force bound from the sole's normal force in rho_now to zero over duration."""
        self.state = "releasing"
        start = max(float(self.wrench(rho_now)[FZ]), 0.0)
        self._ramp_start = (t, start, max(duration, 1e-9))
        self.fz_max = start

    def advance_release(self, t: float) -> bool:
        """Lower the normal-force bound linearly in time; True once it reached zero (contact gone)."""
        t0, start, duration = self._ramp_start
        frac = max(0.0, 1.0 - (t - t0) / duration)
        self.fz_max = start * frac
        if frac == 0.0:
            self.state = "released"
        return frac == 0.0

    def force_map(self, dyn: RobotDynamics) -> np.ndarray:
        """(nv, n_rho): rho -> generalized force J^T w, w the sole-centre wrench (J and w in the
        sole's axes: the rotations to world cancel in the product)."""
        J = dyn.local_jacobian(self.frame_id)
        return J.T if self.model == "wrench" else J.T @ self.G_local

    def wrench(self, rho: np.ndarray) -> np.ndarray:
        """The sole-centre wrench [f; tau] (sole frame) of this sole's rho."""
        return rho.copy() if self.model == "wrench" else self.G_local @ rho

    def bounds(self, lo: np.ndarray, hi: np.ndarray) -> None:
        """rho's box and the inequalities' upper side: pyramid 0 <= rho, fz = G_local[FZ] rho <= fz_max
        (no cap per coefficient: every generator's normal part is 1/sqrt(1 + mu^2) > 0, so rho >= 0
        and the fz bound bound each one); wrench 0 <= fz <= fz_max, the rest bounded by the cone's
        rows (<= 0); all zero once released (the pyramid's fz row then at +inf: the box holds rho)."""
        if not self.in_qp:
            lo[:] = hi[:] = 0.0
            if self.model == "pyramid":
                self.inequality_upper[0] = np.inf
        elif self.model == "pyramid":
            lo[:], hi[:] = 0.0, np.inf
            self.inequality_upper[0] = self.fz_max
        else:
            lo[:], hi[:] = -np.inf, np.inf
            lo[FZ], hi[FZ] = 0.0, self.fz_max

    def bind(self, rows: ConstraintRows) -> None:
        """The rows, and the contact model's rows on rho (constant in the sole frame) written once."""
        super().bind(rows)
        rows.F_in[:] = self.inequalities

    def fill(self, dyn: RobotDynamics, t: float) -> int:
        """Rows of eq. (29): J alpha_dot = Kp e - Kv v - Jdot alpha, v = J alpha, e = [p_d - p;
        log(R_d R^T)^v] (the formulation shifts them by -J M^-1 L s when aware: eq. 34), and the
        contact model's upper bounds (as `bounds` set them: call it first).

        Returns:
            6 while the sole is in the QP, 0 once released.
        """
        r = self.rows
        r.u_in[:] = self.inequality_upper
        if not self.in_qp:
            return 0
        e, J, b = self.error, r.A_eq, r.b_eq
        np.subtract(self.p_d, dyn.pose(self.frame_id)[1], out=self._e_pos)
        dyn.orientation_error(self.frame_id, self.R_d, self._e_rot)
        J[:] = dyn.jacobian(self.frame_id)
        np.dot(J, dyn.v, out=b)
        b *= self.kv
        np.negative(b, out=b)
        b += np.multiply(self.kp, e, out=self._work6)
        b -= dyn.drift(self.frame_id)
        return 6


class JointLimits:
    """Range and speed limits as bounds on the joint accelerations over a horizon (paper's ref. [19]).

    q + qdot h_p + 1/2 a h_p^2 in [q_min, q_max] and qdot + a h_v in [-qdot_max, qdot_max].
    When the two disagree (a joint already beyond its range), the lower bound yields to the upper.
    """

    def __init__(self, q_idx, v_idx, q_min, q_max, v_max, position_horizon, velocity_horizon):
        self.q_idx, self.v_idx = q_idx, v_idx  # index arrays or slices into q and v
        self.q_index, self.v_index = _index_array(q_idx), _index_array(v_idx)  # as int64 arrays
        self.q_min, self.q_max = np.asarray(q_min, float), np.asarray(q_max, float)
        self.hp, self.hv = float(position_horizon), float(velocity_horizon)
        self.v_max = v_max

    @property
    def v_max(self) -> np.ndarray:
        return self._v_max

    @v_max.setter
    def v_max(self, value) -> None:
        self._v_max = np.array(np.broadcast_to(np.asarray(value, float), self.q_min.shape))

    def bounds(self, q: np.ndarray, v: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> None:
        """lo = max(k (q_min - pred), (-v_max - vj) / hv), hi = min(k (q_max - pred), (v_max - vj) / hv),
        k = 2 / h_p^2, pred = qj + vj h_p (controller/qp/kernels.py)."""
        joint_limit_bounds(q[self.q_idx], v[self.v_idx], self.q_min, self.q_max, self._v_max, self.hp, self.hv, lo, hi)


def _index_array(idx) -> np.ndarray:
    """A slice (with its stop) or an index array as an int64 index array."""
    if isinstance(idx, slice):
        if idx.stop is None:
            raise ValueError("a joint-limit slice needs its stop")
        return np.arange(idx.start or 0, idx.stop, idx.step or 1, dtype=np.int64)
    return np.ascontiguousarray(idx, dtype=np.int64)
