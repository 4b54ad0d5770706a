"""Constraints of the QP (paper section III-E, with the integral term of III-F).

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

import numpy as np
import pinocchio as pin

from hrp_qp_control.params.controller import CONTACT_MODELS
from hrp_qp_control.robot.dynamics import RobotDynamics
from .qp.kernels import joint_limit_bounds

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


class ContactSurface:
    """A sole: its friction pyramids and its surface-frame constraint (29)/(34).

    States: 'active' (constraint + forces), 'releasing' (constraint kept, force bound ramping to
    zero), 'released' (no constraint, no force: the foot's pose task takes over).
    """

    def __init__(self, name: str, frame_id: int, vertices: np.ndarray, mu: float, kp, kv, model: str = "pyramid"):
        if model not in CONTACT_MODELS:
            raise ValueError(f"contact model must be one of {CONTACT_MODELS}, got '{model}'")
        self.name = name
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
        self.n_rho = self.G_local.shape[1]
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
        return self.state != "released"

    def anchor(self, dyn: RobotDynamics) -> None:
        """Hold the sole where it is, flat: yaw kept, roll and pitch driven back to zero (Table IV)."""
        oMf = dyn.placement(self.frame_id)
        self.p_d[:] = oMf.translation
        x = oMf.rotation[:, 0]
        yaw = np.arctan2(x[1], x[0])
        self.R_d[:] = pin.utils.rotate("z", yaw)

    def activate(self, dyn: RobotDynamics) -> None:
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

    def fill(self, dyn: RobotDynamics, J: np.ndarray, A: np.ndarray, b: np.ndarray) -> None:
        """Rows of eq. (29): J alpha_dot_r = Kp e - Kv v - Jdot alpha (caller adds -J M^-1 L s), v = J alpha."""
        e = self.error
        np.subtract(self.p_d, dyn.pose(self.frame_id)[1], out=self._e_pos)
        dyn.orientation_error(self.frame_id, self.R_d, self._e_rot)
        A[:] = J
        np.dot(J, dyn.v, out=b)
        b *= self.kv
        np.negative(b, out=b)
        b += np.multiply(self.kp, e, out=self._work6)
        b -= dyn.drift(self.frame_id)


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
