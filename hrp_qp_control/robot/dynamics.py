"""Rigid-body quantities the controller needs each tick, from pinocchio.

One `pinocchio.Data` is reused. Frame quantities are in LOCAL_WORLD_ALIGNED: the linear part is
the world-frame velocity of the frame origin and the angular part the world-frame angular
velocity, the convention of the paper's tasks (25), (26) and (29). `drift` is the classical
acceleration at zero joint acceleration, i.e. Jdot*alpha of the task equation g_ddot = J a + Jdot alpha.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
LOCAL = pin.ReferenceFrame.LOCAL
_frame_jacobian = pin.getFrameJacobian
_frame_classical_acceleration = pin.getFrameClassicalAcceleration
_log3 = pin.log3


def has_floating_base(model: pin.Model) -> bool:
    return model.njoints > 1 and model.joints[1].shortname() == "JointModelFreeFlyer"


class RobotDynamics:
    """The model's terms at one state (q, alpha), what a task or a constraint reads each tick.

    M (with rotor inertia), C with Mdot - 2C skew-symmetric (Property 1 of the paper's section II),
    g, C alpha + g, and the kinematics of frames and of the CoM, all at the state of the last
    `update`. Frame quantities are LOCAL_WORLD_ALIGNED (world axes, about the frame's origin): the
    convention of the tasks (25), (26) and the surface-frame rows (29).

    Attributes:
        model: the pinocchio model.
        data: its pinocchio Data, updated in place (read it; compute other terms on a Data of one's own).
        q: (nq,) the configuration of the last update.
        v: (nv,) alpha, the generalized velocity of the last update.
        M: (nv, nv) the mass matrix (a view pinocchio updates).
        nq, nv: the configuration and velocity sizes.
        floating: the model has a free-flyer base.
    """

    def __init__(self, model: pin.Model):
        """Allocate the model's Data and the views read each tick.

        Args:
            model: the controller's pinocchio model (build_controller_model).
        """
        self.model = model
        self.data = model.createData()
        self.nq, self.nv = model.nq, model.nv
        self.floating = has_floating_base(model)
        self.n_unactuated = 6 if self.floating else 0
        # M is data.M itself, a view pinocchio updates in place, taken transposed: data.M is
        # column-major, its transpose row-major like every other matrix here (the same products,
        # in the same order, as with a copy) and, M being symmetric, the same matrix. crba computes
        # the upper triangle; pinocchio's Python binding mirrors it into the lower one (checked
        # here once: if a version did not, update() mirrors it, in place).
        self.M = self.data.M.T
        self._zero_acc = np.zeros(self.nv)
        self._strictly_lower = np.tril(np.ones((self.nv, self.nv), dtype=bool), -1)
        pin.crba(model, self.data, pin.neutral(model), pin.Convention.WORLD)
        self._mirror_M = not np.array_equal(self.M, self.M.T)
        self._poses: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._frame_views: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # fid -> (R^T, p): views of its pose
        self._R_err = np.zeros((3, 3))
        # C and g computed only when read (C: passivity mode; g: safe command). C on the tick's own
        # Data: computeCoriolisMatrix rewrites the kinematics it shares with update() (placements,
        # velocities, joint Jacobians) to the same floats and leaves M, nle, the CoM terms and the
        # drifts alone (checked bit for bit), and one Data touched per tick instead of two; g on
        # its own (its pass at zero velocity would rewrite the velocities).
        self._coriolis_data = self.data
        self._gravity_data = model.createData()
        self.q = pin.neutral(model)
        self.v = np.zeros(self.nv)
        self._factorised = self._coriolis_ready = self._gravity_ready = False
        # Views into data (pinocchio updates them in place), taken once: each attribute read of a
        # Data field is a binding call (data.com[0] would also convert).
        self._com, self._vcom, self._acom = self.data.com[0], self.data.vcom[0], self.data.acom[0]
        self._nle, self._Jcom = self.data.nle, self.data.Jcom
        self._C, self._g = self._coriolis_data.C, self._gravity_data.g

    def frame_id(self, name: str) -> int:
        """The id of a frame (an MJCF body or site) of the model.

        Raises:
            KeyError: no such frame.
        """
        fid = self.model.getFrameId(name)
        if fid >= self.model.nframes:
            raise KeyError(f"frame '{name}' is not in the controller model")
        return fid

    def update(self, q: np.ndarray, v: np.ndarray) -> None:
        """All per-tick terms at (q, v). Call once per tick before reading anything."""
        model, data = self.model, self.data
        self.q, self.v = q, v
        # One pass at zero acceleration: placements, velocities and the classical drifts (Jdot v).
        pin.forwardKinematics(model, data, q, v, self._zero_acc)
        # M (armature included); the WORLD convention also leaves the joint Jacobians.
        pin.crba(model, data, q, pin.Convention.WORLD)
        if self._mirror_M:
            np.copyto(self.M, self.M.T, where=self._strictly_lower)
        pin.nonLinearEffects(model, data, q, v)
        pin.centerOfMass(model, data, pin.KinematicLevel.ACCELERATION, True)  # com, its velocity and drift
        pin.jacobianCenterOfMass(model, data, False)
        pin.updateFramePlacements(model, data)
        self._factorised = self._coriolis_ready = self._gravity_ready = False

    def solve_mass(self, b: np.ndarray) -> np.ndarray:
        """M^-1 b by pinocchio's sparse Cholesky of M (factorised once per update)."""
        if not self._factorised:
            pin.cholesky.decompose(self.model, self.data)
            self._factorised = True
        return pin.cholesky.solve(self.model, self.data, b)

    @property
    def C(self) -> np.ndarray:
        """(nv, nv) the Coriolis matrix C(q, alpha), Mdot - 2C skew-symmetric (computed when read)."""
        if not self._coriolis_ready:
            pin.computeCoriolisMatrix(self.model, self._coriolis_data, self.q, self.v)
            self._coriolis_ready = True
        return self._C

    @property
    def g(self) -> np.ndarray:
        """(nv,) the gravity term g(q) (computed when read)."""
        if not self._gravity_ready:
            pin.computeGeneralizedGravity(self.model, self._gravity_data, self.q)
            self._gravity_ready = True
        return self._g

    @property
    def nle(self) -> np.ndarray:
        """(nv,) C(q, alpha) alpha + g(q), the nonlinear effects."""
        return self._nle

    def placement(self, fid: int) -> pin.SE3:
        """The frame's pose in world (pinocchio's oMf, a reference into data)."""
        return self.data.oMf[fid]

    def pose(self, fid: int) -> tuple[np.ndarray, np.ndarray]:
        """(rotation, translation) of the frame in world: views into data.oMf that every update
        refreshes in place (made once per frame: no binding call per tick), read-only."""
        views = self._poses.get(fid)
        if views is None:
            oMf = self.data.oMf[fid]
            views = self._poses[fid] = (oMf.rotation, oMf.translation)
            for x in views:
                x.flags.writeable = False
        return views

    def _views(self, fid: int) -> tuple[np.ndarray, np.ndarray]:
        views = self._frame_views.get(fid)
        if views is None:
            R, p = self.pose(fid)
            views = self._frame_views[fid] = (R.T, p)
        return views

    def orientation_error(self, fid: int, R_d: np.ndarray, out: np.ndarray) -> None:
        """out <- log(R_d R^T)^v, R the frame's rotation in world: the orientation error of the
        paper's (26) and (29), in world axes (R_d R^T in a preallocated 3 x 3, then pinocchio's log3)."""
        RT = self._views(fid)[0]
        try:
            prod = R_d.dot(RT, out=self._R_err)
        except (AttributeError, TypeError, ValueError):  # R_d not a float (3, 3) array (a nested list, integers)
            prod = np.asarray(R_d, dtype=float) @ RT
        out[:] = _log3(prod)

    def write_pose_rows(
        self,
        fid: int,
        p_d: np.ndarray,
        R_d: np.ndarray,
        e_pos: np.ndarray,
        e_rot: np.ndarray,
        J: np.ndarray,
        drift: np.ndarray,
    ) -> None:
        """A pose task's frame terms in one call (the tick's fast path): e_pos <- p_d - p,
        e_rot <- log(R_d R^T)^v (`orientation_error`), J and drift <- the frame's Jacobian and
        classical drift (`write_jacobian_drift`), all written into the given arrays."""
        model, data = self.model, self.data
        RT, p = self._views(fid)
        np.subtract(p_d, p, out=e_pos)
        try:
            prod = R_d.dot(RT, out=self._R_err)
        except (AttributeError, TypeError, ValueError):  # R_d not a float (3, 3) array (a nested list, integers)
            prod = np.asarray(R_d, dtype=float) @ RT
        e_rot[:] = _log3(prod)
        J[:] = _frame_jacobian(model, data, fid, LWA)
        drift[:] = _frame_classical_acceleration(model, data, fid, LWA).vector

    def supporting_columns(self, fids) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(cols, col_start, joint_start) of kernels.frame_jacobian_drift: the velocity columns of
        the joints that support frame k at cols[col_start[k]:col_start[k + 1]] (a parent's before
        its child's), and each column's joint's first column."""
        model = self.model
        cols: list[int] = []
        col_start = [0]
        for fid in fids:
            for j in model.supports[model.frames[fid].parentJoint]:
                if j:
                    joint = model.joints[j]
                    cols += range(joint.idx_v, joint.idx_v + joint.nv)
            col_start.append(len(cols))
        joint_start = np.zeros(self.nv, dtype=np.int64)
        for joint in model.joints[1:]:
            joint_start[joint.idx_v : joint.idx_v + joint.nv] = joint.idx_v
        return np.array(cols, dtype=np.int64), np.array(col_start, dtype=np.int64), joint_start

    def jacobian(self, fid: int) -> np.ndarray:
        """(6, nv) the frame's Jacobian J, LOCAL_WORLD_ALIGNED: [v; w] = J alpha (a new array)."""
        return _frame_jacobian(self.model, self.data, fid, LWA)

    def write_jacobian_drift(self, fid: int, J: np.ndarray, drift: np.ndarray, rows: slice | None = None) -> None:
        """J <- rows of the frame's Jacobian, drift <- the same rows of its classical drift (both
        LOCAL_WORLD_ALIGNED, as `jacobian` and `drift`), written into the given arrays (e.g. a
        task's rows of the stacked ones): the tick's fast path, one binding call per quantity."""
        model, data = self.model, self.data
        if rows is None:
            J[:] = _frame_jacobian(model, data, fid, LWA)
            drift[:] = _frame_classical_acceleration(model, data, fid, LWA).vector
        else:
            J[:] = _frame_jacobian(model, data, fid, LWA)[rows]
            drift[:] = _frame_classical_acceleration(model, data, fid, LWA).vector[rows]

    def local_jacobian(self, fid: int) -> np.ndarray:
        """The frame Jacobian in the frame's own axes (LOCAL)."""
        return pin.getFrameJacobian(self.model, self.data, fid, LOCAL)

    def velocity(self, fid: int) -> np.ndarray:
        """(6,) the frame's [v; w], LOCAL_WORLD_ALIGNED."""
        return pin.getFrameVelocity(self.model, self.data, fid, LWA).vector

    def drift(self, fid: int) -> np.ndarray:
        """(6,) Jdot alpha: the frame origin's classical acceleration at alpha_dot = 0 (LOCAL_WORLD_ALIGNED)."""
        return _frame_classical_acceleration(self.model, self.data, fid, LWA).vector

    @property
    def com(self) -> np.ndarray:
        """(3,) the centre of mass, world."""
        return self._com

    @property
    def com_velocity(self) -> np.ndarray:
        """(3,) the CoM's velocity, J_com alpha."""
        return self._vcom

    @property
    def com_jacobian(self) -> np.ndarray:
        """(3, nv) J_com."""
        return self._Jcom

    @property
    def com_drift(self) -> np.ndarray:
        """(3,) Jdot_com alpha: the CoM's acceleration at alpha_dot = 0."""
        return self._acom
